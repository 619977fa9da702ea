//! The map service: actors send a frame and a task over iceoryx2 request-response and get the U-Net
//! map back at the frame's size. Requests waiting from all actors are answered by one forward pass
//! (up to `serve_max_batch`, the first waiting at most `serve_max_wait_us` for company). Without a
//! trained checkpoint for the task the answer is NOT_READY: the annotation pipeline reads the
//! world's semantic map, which the agent must never see.

use crate::dataset::Layout;
use crate::replicas::Replicas;
use crate::text::tokenize;
use crate::train::{self, Checkpoint};
use crate::unet::{self, Model};
use anyhow::Result;
use common::config::Config;
use common::service::{AffordanceRequest, AffordanceResponse, Ipc, Services, MAX_MAP_BYTES};
use common::shutdown::Shutdown;
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime};
use tch::{Kind, Tensor};
use world::TaskKind;

pub use common::service::affordance_error::{BAD_SIZE, BAD_TASK, FAILED, NOT_READY, OK};

/// One frame to map.
pub struct MapRequest<'a> {
    pub task: TaskKind,
    pub width: usize,
    pub height: usize,
    pub rgb: &'a [u8],
}

/// The request's task, or the error code its answer gets.
pub fn validate(r: &AffordanceRequest) -> Result<TaskKind, u32> {
    let task = *TaskKind::ALL.get(r.task as usize).ok_or(BAD_TASK)?;
    let (w, h) = (r.width as usize, r.height as usize);
    if w == 0 || h == 0 || w * h > MAX_MAP_BYTES {
        return Err(BAD_SIZE);
    }
    Ok(task)
}

/// A trained U-Net and the tasks it knows.
pub struct MapEngine {
    pub model: Model,
    pub checkpoint: Checkpoint,
    tasks: Vec<TaskKind>,
    replicas: Replicas,
}

impl MapEngine {
    /// `workers` forward passes at once for large batches: the caller's thread and `workers − 1`
    /// replicas (`annotator.serve_workers`).
    pub fn new(model: Model, checkpoint: Checkpoint, workers: usize) -> Self {
        let tasks = checkpoint.task_kinds();
        let replicas = Replicas::new(&model, workers.saturating_sub(1), pipeline);
        Self { model, checkpoint, tasks, replicas }
    }

    pub fn knows(&self, task: TaskKind) -> bool {
        self.tasks.contains(&task)
    }

    /// Maps in [0, 1] at each request's size: one batched pipeline, split across the workers
    /// when the batch is large.
    pub fn maps(&self, reqs: &[MapRequest]) -> Vec<Vec<f32>> {
        self.replicas.maps(&self.model, reqs)
    }
}

/// Resize in, one forward pass, resize out, for a batch of frames.
fn pipeline(model: &Model, frames: &[MapRequest]) -> Vec<Vec<f32>> {
    if frames.is_empty() {
        return Vec::new();
    }
    let cfg = &model.net.cfg;
    let sized: Vec<(&[u8], usize, usize)> = frames.iter().map(|f| (&f.rgb[..f.width * f.height * 3], f.width, f.height)).collect();
    let images = unet::resize_frames(&sized, cfg.image_size());
    let ids: Vec<Tensor> = frames.iter().map(|f| Tensor::from_slice(&tokenize(f.task.instruction(), cfg.max_tokens as usize)).view([1, -1])).collect();
    let pred = model.predict(&images, &Tensor::cat(&ids, 0));
    let (w, h) = (frames[0].width, frames[0].height);
    if frames.iter().all(|f| (f.width, f.height) == (w, h)) {
        // One size (the usual case): one resize for the whole batch.
        let m = unet::resize(&pred.unsqueeze(1), h as i64, w as i64).clamp(0.0, 1.0).to_kind(Kind::Float);
        let all = Vec::<f32>::try_from(m.flatten(0, -1)).expect("f32 maps");
        return all.chunks(w * h).map(<[f32]>::to_vec).collect();
    }
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let m = unet::resize(&pred.get(i as i64).view([1, 1, cfg.input, cfg.input]), f.height as i64, f.width as i64);
            Vec::<f32>::try_from(m.clamp(0.0, 1.0).flatten(0, -1).to_kind(Kind::Float)).expect("f32 map")
        })
        .collect()
}

/// Looks for a new checkpoint now and then; the trainer writes it by rename.
struct Reloader {
    dir: PathBuf,
    workers: usize,
    every: Duration,
    last_check: Instant,
    stamp: Option<SystemTime>,
}

impl Reloader {
    fn stamp(&self) -> Option<SystemTime> {
        std::fs::metadata(self.dir.join("unet.json")).and_then(|m| m.modified()).ok()
    }

    fn poll(&mut self, engine: &mut Option<MapEngine>, force: bool) {
        if !force && self.last_check.elapsed() < self.every {
            return;
        }
        self.last_check = Instant::now();
        let stamp = self.stamp();
        if stamp.is_none() || stamp == self.stamp {
            return;
        }
        match train::load_model(&self.dir, tch::Device::Cpu) {
            Ok(Some((model, ck))) => {
                tracing::info!(dir = %self.dir.display(), tasks = ?ck.tasks, epoch = ck.epoch, "serving U-Net maps");
                *engine = Some(MapEngine::new(model, ck, self.workers));
                self.stamp = stamp;
            }
            Ok(None) => {}
            Err(e) => {
                tracing::warn!(error = %format!("{e:#}"), "cannot load the U-Net checkpoint; keeping the previous state")
            }
        }
    }
}

#[derive(Default)]
struct Stats {
    maps: u64,
    errors: u64,
    batches: u64,
    not_ready: u64,
    latency_us: Vec<u64>,
}

impl Stats {
    fn log(&mut self, secs: f64) {
        if self.maps + self.errors == 0 {
            return;
        }
        self.latency_us.sort_unstable();
        let q = |p: f64| self.latency_us.get(((self.latency_us.len() as f64 - 1.0) * p) as usize).copied().unwrap_or(0);
        tracing::info!(
            maps_per_s = format!("{:.1}", self.maps as f64 / secs),
            mean_batch = format!("{:.2}", self.maps as f64 / self.batches.max(1) as f64),
            queue_p50_us = q(0.5),
            queue_p99_us = q(0.99),
            errors = self.errors,
            not_ready = self.not_ready,
            "affordance service"
        );
        *self = Stats::default();
    }
}

type Active = iceoryx2::active_request::ActiveRequest<Ipc, AffordanceRequest, (), AffordanceResponse, ()>;

fn respond(req: Active, error: u32, map: Option<&[f32]>) -> Result<()> {
    let p = req.payload();
    let (seq, w, h) = (p.seq, p.width, p.height);
    let mut resp = AffordanceResponse { seq, error, width: 0, height: 0, _pad: 0, map: [0; MAX_MAP_BYTES] };
    if let Some(m) = map {
        resp.width = w;
        resp.height = h;
        for (o, &v) in resp.map.iter_mut().zip(m) {
            *o = (v * 255.0).round() as u8;
        }
    }
    let out = req.loan_uninit().map_err(|e| anyhow::anyhow!("cannot loan a response: {e:?}"))?;
    out.write_payload(resp).send().map_err(|e| anyhow::anyhow!("cannot send a response: {e:?}"))?;
    Ok(())
}

/// Serves until `shutdown`. `ready` is called once the server port exists (tests wait for it).
pub fn serve(cfg: &Config, shutdown: &Shutdown, ready: impl FnOnce()) -> Result<()> {
    let a = &cfg.annotator;
    tch::set_num_threads(a.torch_threads as i32);
    let mut services = Services::new("annotator", &cfg.service_prefix(), cfg.actor.count, &cfg.transport)?;
    let port = services.affordance_service()?;
    let server = port.server_builder().create().map_err(|e| anyhow::anyhow!("cannot create the affordance server: {e:?}"))?;
    let layout = Layout::new(&cfg.run.dir);
    let mut reloader = Reloader { dir: layout.unet_dir(), workers: a.serve_workers, every: Duration::from_secs_f64(a.serve_reload_s), last_check: Instant::now(), stamp: None };
    let mut engine: Option<MapEngine> = None;
    reloader.poll(&mut engine, true);
    if engine.is_none() {
        tracing::warn!(dir = %layout.unet_dir().display(), "no trained U-Net checkpoint: answering NOT_READY until `annotator train` writes one");
    }
    tracing::info!(prefix = services.prefix(), max_batch = a.serve_max_batch, max_wait_us = a.serve_max_wait_us, workers = a.serve_workers, "annotator serving");
    ready();
    let max_wait = Duration::from_micros(a.serve_max_wait_us);
    let mut pending: Vec<(Active, Instant)> = Vec::with_capacity(a.serve_max_batch);
    let mut stats = Stats::default();
    let mut last_log = Instant::now();
    let mut warned: Vec<TaskKind> = Vec::new();
    while !shutdown.requested() {
        while pending.len() < a.serve_max_batch {
            match server.receive().map_err(|e| anyhow::anyhow!("cannot receive requests: {e:?}"))? {
                Some(r) => pending.push((r, Instant::now())),
                None => break,
            }
        }
        let due = pending.first().is_some_and(|(_, t)| t.elapsed() >= max_wait) || pending.len() >= a.serve_max_batch;
        if !due {
            reloader.poll(&mut engine, false);
            services.maybe_cleanup();
            if last_log.elapsed() >= Duration::from_secs(10) {
                stats.log(last_log.elapsed().as_secs_f64());
                last_log = Instant::now();
            }
            std::thread::sleep(Duration::from_micros(if pending.is_empty() { 200 } else { 20 }));
            continue;
        }
        let mut batch = Vec::new();
        for (req, t) in pending.drain(..) {
            match validate(req.payload()) {
                Err(code) => {
                    stats.errors += 1;
                    respond(req, code, None)?;
                }
                Ok(task) if !engine.as_ref().is_some_and(|e| e.knows(task)) => {
                    if !warned.contains(&task) {
                        tracing::warn!(%task, "no trained U-Net for this task: answering NOT_READY");
                        warned.push(task);
                    }
                    stats.not_ready += 1;
                    respond(req, NOT_READY, None)?;
                }
                Ok(task) => batch.push((req, t, task)),
            }
        }
        if let (Some(e), false) = (&engine, batch.is_empty()) {
            let reqs: Vec<MapRequest> = batch
                .iter()
                .map(|(r, _, task)| {
                    let p = r.payload();
                    MapRequest { task: *task, width: p.width as usize, height: p.height as usize, rgb: &p.frame[..] }
                })
                .collect();
            let maps = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| e.maps(&reqs)));
            drop(reqs);
            stats.batches += 1;
            match maps {
                Ok(maps) => {
                    for ((req, t, _), m) in batch.into_iter().zip(maps) {
                        stats.maps += 1;
                        stats.latency_us.push(t.elapsed().as_micros() as u64);
                        respond(req, OK, Some(&m))?;
                    }
                }
                Err(_) => {
                    tracing::error!(n = batch.len(), "the U-Net forward pass failed: answering FAILED");
                    for (req, _, _) in batch {
                        stats.errors += 1;
                        respond(req, FAILED, None)?;
                    }
                }
            }
        }
    }
    stats.log(last_log.elapsed().as_secs_f64());
    tracing::info!("annotator stopped");
    Ok(())
}
