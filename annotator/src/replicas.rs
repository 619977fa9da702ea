//! U-Net replicas on their own OS threads, so that a large batch uses every core.
//!
//! libtorch's own intra-op threads lose at the U-Net's small tensors: two of them are 4× slower
//! than one at batch 1 and only 1.2× faster at batch 64 (docs/annotator.md, Benchmarks). Whole
//! parts of the batch, each on one libtorch thread, scale instead. A part is the whole pipeline
//! (resize in, forward, resize out), since the resizes cost as much as the forward pass.

use crate::serve::MapRequest;
use crate::unet::Model;
use std::cell::Cell;
use std::sync::mpsc;
use std::thread::JoinHandle;
use world::TaskKind;

/// The smallest part of a batch worth a thread of its own.
pub const MIN_PART: usize = 8;

/// A frame owned, so that it can go to another thread; only the parts that do are copied.
struct Frame {
    task: TaskKind,
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Frame {
    fn of(r: &MapRequest) -> Self {
        Self { task: r.task, width: r.width, height: r.height, rgb: r.rgb[..r.width * r.height * 3].to_vec() }
    }
    fn request(&self) -> MapRequest<'_> {
        MapRequest { task: self.task, width: self.width, height: self.height, rgb: &self.rgb }
    }
}

/// Maps in [0, 1] at each request's size, in order, from one model.
pub type Pipeline = fn(&Model, &[MapRequest]) -> Vec<Vec<f32>>;

type Job = (u64, Vec<Frame>);

struct Replica {
    job: Option<mpsc::Sender<Job>>,
    done: mpsc::Receiver<(u64, Vec<Vec<f32>>)>,
    handle: Option<JoinHandle<()>>,
}

/// The caller's model runs the first part on the caller's thread; the replicas (copies of its
/// weights) the others on threads of their own.
pub struct Replicas {
    replicas: Vec<Replica>,
    pipeline: Pipeline,
    /// Tags each call's jobs, so that a result left over from a call that unwound is never taken
    /// for this call's.
    call: Cell<u64>,
}

impl Replicas {
    /// `extra` more copies of `main`'s weights, each on its own thread (0: the caller's thread only).
    pub fn new(main: &Model, extra: usize, pipeline: Pipeline) -> Self {
        let replicas = (0..extra)
            .map(|k| {
                let mut copy = Model::new(&main.net.cfg, main.vs.device());
                copy.vs.copy(&main.vs).expect("a U-Net of the same config has the same variables");
                let (job_tx, job_rx) = mpsc::channel::<Job>();
                let (done_tx, done_rx) = mpsc::channel();
                let handle = std::thread::Builder::new()
                    .name(format!("unet-{}", k + 1))
                    .spawn(move || {
                        // OpenMP's thread count is per thread: a new thread would start at the
                        // process default, not at the caller's one.
                        tch::set_num_threads(1);
                        for (call, frames) in job_rx {
                            let reqs: Vec<MapRequest> = frames.iter().map(Frame::request).collect();
                            if done_tx.send((call, pipeline(&copy, &reqs))).is_err() {
                                break;
                            }
                        }
                    })
                    .expect("cannot start a U-Net thread");
                Replica { job: Some(job_tx), done: done_rx, handle: Some(handle) }
            })
            .collect();
        Self { replicas, pipeline, call: Cell::new(0) }
    }

    /// The pipeline over `reqs`, split into parts of at least [`MIN_PART`] frames across the
    /// caller and the replicas; the same maps as one part, in the same order.
    pub fn maps(&self, main: &Model, reqs: &[MapRequest]) -> Vec<Vec<f32>> {
        let n = reqs.len();
        let parts = (n / MIN_PART).clamp(1, self.replicas.len() + 1);
        if parts == 1 {
            return (self.pipeline)(main, reqs);
        }
        let call = self.call.get() + 1;
        self.call.set(call);
        let mut chunks = reqs.chunks(n.div_ceil(parts));
        let first = chunks.next().expect("at least one part");
        // A replica whose thread has died (a panic in its pipeline) refuses the job, and the
        // caller's model does that part: one failure costs that batch's answers (the server
        // catches the panic and answers FAILED), not the later ones.
        let sent: Vec<(&[MapRequest], Option<&Replica>)> = chunks
            .zip(&self.replicas)
            .map(|(c, r)| {
                let job = (call, c.iter().map(Frame::of).collect());
                (c, r.job.as_ref().and_then(|tx| tx.send(job).ok()).map(|_| r))
            })
            .collect();
        let mut out = (self.pipeline)(main, first);
        for (c, r) in sent {
            match r {
                Some(r) => {
                    let (_, m) = r.done.iter().find(|(k, _)| *k == call).expect("a U-Net thread stopped with its part of the batch");
                    out.extend(m);
                }
                None => out.extend((self.pipeline)(main, c)),
            }
        }
        out
    }
}

impl Drop for Replicas {
    fn drop(&mut self) {
        for r in &mut self.replicas {
            r.job.take();
            if let Some(h) = r.handle.take() {
                let _ = h.join();
            }
        }
    }
}
