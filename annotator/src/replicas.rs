//! U-Net replicas on their own OS threads, so that a large batch uses every core.
//!
//! libtorch's own intra-op threads lose at the U-Net's small tensors: two of them are 4× slower
//! than one at batch 1 and only 1.2× faster at batch 64 (docs/annotator.md, Benchmarks). Whole
//! forward passes over parts of the batch, each on one libtorch thread, scale instead.

use crate::unet::Model;
use std::cell::Cell;
use std::sync::mpsc;
use std::thread::JoinHandle;
use tch::Tensor;

/// The smallest part of a batch worth a thread of its own.
pub const MIN_PART: i64 = 8;

type Job = (u64, Tensor, Tensor);

struct Replica {
    job: Option<mpsc::Sender<Job>>,
    done: mpsc::Receiver<(u64, Tensor)>,
    handle: Option<JoinHandle<()>>,
}

/// `main` runs on the caller's thread; the replicas (copies of its weights) on threads of their own.
pub struct Replicas {
    replicas: Vec<Replica>,
    /// Tags each call's jobs, so that a result left over from a call that unwound is never taken
    /// for this call's.
    call: Cell<u64>,
}

impl Replicas {
    /// `extra` more copies of `main`'s weights, each on its own thread (0: the caller's thread only).
    pub fn new(main: &Model, extra: usize) -> Self {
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
                        for (call, images, ids) in job_rx {
                            if done_tx.send((call, copy.predict(&images, &ids))).is_err() {
                                break;
                            }
                        }
                    })
                    .expect("cannot start a U-Net thread");
                Replica { job: Some(job_tx), done: done_rx, handle: Some(handle) }
            })
            .collect();
        Self { replicas, call: Cell::new(0) }
    }

    /// `model.predict` over the batch, split into parts of at least [`MIN_PART`] frames across the
    /// caller and the replicas; the same maps as one pass, in the same order.
    pub fn predict(&self, main: &Model, images: &Tensor, ids: &Tensor) -> Tensor {
        let n = images.size()[0];
        let parts = (n / MIN_PART).clamp(1, self.replicas.len() as i64 + 1);
        if parts == 1 {
            return main.predict(images, ids);
        }
        let call = self.call.get() + 1;
        self.call.set(call);
        let len = (n + parts - 1) / parts;
        let part = |k: i64| {
            let (start, l) = (k * len, len.min(n - k * len));
            (images.narrow(0, start, l).contiguous(), ids.narrow(0, start, l).contiguous())
        };
        // A replica whose thread died (a panic in its forward pass) hands its part back to the
        // caller's model, so one failure costs speed, not answers.
        let sent: Vec<Option<&Replica>> = (1..parts)
            .map(|k| {
                let r = &self.replicas[k as usize - 1];
                let (x, i) = part(k);
                r.job.as_ref().and_then(|tx| tx.send((call, x, i)).ok()).map(|_| r)
            })
            .collect();
        let (first, first_ids) = part(0);
        let mut out = vec![main.predict(&first, &first_ids)];
        for (k, r) in sent.into_iter().enumerate() {
            let local = || {
                let (x, i) = part(k as i64 + 1);
                main.predict(&x, &i)
            };
            let result = r.and_then(|r| r.done.iter().find(|(c, _)| *c == call).map(|(_, t)| t));
            out.push(result.unwrap_or_else(local));
        }
        Tensor::cat(&out, 0)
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
