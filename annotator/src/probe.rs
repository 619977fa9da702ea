//! `annotator init` and `annotator probe`: tools to check the map service from outside, as the
//! multi-process test (tests/tests/annotator_load.rs) and an operator do.
//!
//! - `init` writes a randomly initialised U-Net checkpoint (epoch 0 of `annotator.epochs`), so the
//!   service can be exercised without collecting and training; `train` continues from it.
//! - `probe` plays one actor: deterministic frames from `--actor`, sent to the running service (or
//!   mapped one at a time in-process with `--offline`), the u8 maps written to `--out` in frame
//!   order, and a JSON summary on stdout.

use crate::dataset::Layout;
use crate::serve::{MapEngine, MapRequest, NOT_READY, OK};
use crate::train::{self, Checkpoint};
use crate::unet::{Model, UNetConfig};
use anyhow::{bail, Context, Result};
use common::config::Config;
use common::service::{AffordanceRequest, MapReply, Services, MAX_FRAME_BYTES};
use common::shutdown::Shutdown;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use world::TaskKind;

#[derive(Debug, Clone, clap::Args)]
pub struct ProbeArgs {
    /// Actor id: the seed of its frames and its iceoryx2 node name.
    #[arg(long, default_value_t = 0)]
    pub actor: u32,
    /// Frames to send.
    #[arg(long, default_value_t = 16)]
    pub frames: usize,
    /// Tasks the frames cycle through (comma-separated).
    #[arg(long, default_value = "log,water")]
    pub tasks: String,
    /// How to get the maps: `pipelined` (a raw client with up to --in-flight requests
    /// outstanding, every answer checked against its request), `client` (common's
    /// AffordanceClient, one request at a time, waiting while no annotator answers, as an actor
    /// does), `offline` (no service: the checkpoint, one frame per forward pass), `bad`
    /// (malformed requests, then one good one; prints the error codes).
    #[arg(long, default_value = "pipelined")]
    pub mode: String,
    #[arg(long, default_value_t = 3)]
    pub in_flight: usize,
    /// Pause between frames in `client` mode, in milliseconds.
    #[arg(long, default_value_t = 0)]
    pub pause_ms: u64,
    /// Give up after this many seconds without finishing.
    #[arg(long, default_value_t = 60.0)]
    pub timeout_s: f64,
    /// Where the maps go (u8, W·H per frame, in frame order); the summary also goes to <out>.json.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Frame `i` of actor `actor`: its task, size and RGB bytes. Two sizes alternate so one batch
/// mixes sizes and tasks.
pub fn probe_frame(actor: u32, i: usize, tasks: &[TaskKind]) -> (TaskKind, usize, usize, Vec<u8>) {
    let (w, h) = if i % 2 == 0 { (128, 80) } else { (96, 60) };
    let mut rng = rand::rngs::StdRng::seed_from_u64(((actor as u64) << 32) ^ i as u64);
    // Blocky noise: 8×8 cells of one colour, so the maps have structure at the U-Net's scale.
    let cells: Vec<[u8; 3]> = (0..(w / 8 + 1) * (h / 8 + 1)).map(|_| rng.random()).collect();
    let mut rgb = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            rgb.extend_from_slice(&cells[(y / 8) * (w / 8 + 1) + x / 8]);
        }
    }
    (tasks[(actor as usize + i) % tasks.len()], w, h, rgb)
}

#[derive(Debug, Default, Serialize)]
pub struct ProbeSummary {
    pub mode: String,
    pub actor: u32,
    pub frames: usize,
    pub answered: usize,
    /// Answers beyond the first to one request, and answers carrying another request's seq.
    pub duplicates: usize,
    pub mismatched_seq: usize,
    /// Answers that were not OK (pipelined, offline) or the codes of the `bad` requests in order.
    pub errors: Vec<u32>,
    pub secs: f64,
}

/// The `init` command: a random U-Net checkpoint for `tasks`, unless one exists.
pub fn init(cfg: &Config, tasks: &[TaskKind]) -> Result<()> {
    let dir = Layout::new(&cfg.run.dir).unet_dir();
    if let Some(ck) = Checkpoint::load(&dir)? {
        tracing::info!(dir = %dir.display(), tasks = ?ck.tasks, epoch = ck.epoch, "a checkpoint exists: left as it is");
        return Ok(());
    }
    tch::manual_seed(cfg.annotator.train_seed as i64);
    let ucfg = UNetConfig::new(cfg);
    let model = Model::new(&ucfg, tch::Device::Cpu);
    let ck = Checkpoint { unet: ucfg, tasks: tasks.iter().map(|t| t.name().to_string()).collect(), epoch: 0, epochs: cfg.annotator.epochs, losses: vec![] };
    train::save(&dir, &model, &ck)?;
    tracing::info!(dir = %dir.display(), tasks = ?ck.tasks, "wrote a randomly initialised U-Net checkpoint");
    Ok(())
}

fn quantise(m: &[f32]) -> Vec<u8> {
    // As the service's response: round(255·m).
    m.iter().map(|&v| (v * 255.0).round() as u8).collect()
}

/// The `probe` command.
pub fn probe(cfg: &Config, a: &ProbeArgs) -> Result<ProbeSummary> {
    let tasks: Vec<TaskKind> = a.tasks.split(',').map(|t| t.parse::<TaskKind>().map_err(|e| anyhow::anyhow!("--tasks: {e}"))).collect::<Result<_>>()?;
    anyhow::ensure!(!tasks.is_empty() && a.in_flight >= 1, "--tasks needs a task and --in-flight at least 1");
    let t0 = Instant::now();
    let deadline = t0 + Duration::from_secs_f64(a.timeout_s);
    let mut s = ProbeSummary { mode: a.mode.clone(), actor: a.actor, frames: a.frames, ..Default::default() };
    let maps = match a.mode.as_str() {
        "offline" => offline(cfg, a, &tasks, &mut s)?,
        "pipelined" => pipelined(cfg, a, &tasks, deadline, &mut s)?,
        "client" => via_client(cfg, a, &tasks, deadline, &mut s)?,
        "bad" => {
            bad(cfg, a, &tasks, deadline, &mut s)?;
            Vec::new()
        }
        other => bail!("--mode {other:?}: one of pipelined, client, offline, bad"),
    };
    if let Some(out) = &a.out {
        let tmp = out.with_extension("part");
        std::fs::write(&tmp, maps.concat()).with_context(|| format!("cannot write {}", tmp.display()))?;
        std::fs::rename(&tmp, out)?;
    }
    s.secs = t0.elapsed().as_secs_f64();
    if let Some(out) = &a.out {
        let mut p = out.clone().into_os_string();
        p.push(".json");
        std::fs::write(&p, serde_json::to_vec(&s)?)?;
    }
    Ok(s)
}

fn offline(cfg: &Config, a: &ProbeArgs, tasks: &[TaskKind], s: &mut ProbeSummary) -> Result<Vec<Vec<u8>>> {
    tch::set_num_threads(cfg.annotator.torch_threads as i32);
    let dir = Layout::new(&cfg.run.dir).unet_dir();
    let (model, ck) = train::load_model(&dir, tch::Device::Cpu)?.with_context(|| format!("no U-Net checkpoint under {}", dir.display()))?;
    let engine = MapEngine::new(model, ck, 1);
    let mut maps = Vec::with_capacity(a.frames);
    for i in 0..a.frames {
        let (task, w, h, rgb) = probe_frame(a.actor, i, tasks);
        if !engine.knows(task) {
            s.errors.push(NOT_READY);
            maps.push(vec![0; w * h]);
            continue;
        }
        let m = engine.maps(&[MapRequest { task, width: w, height: h, rgb: &rgb }]);
        maps.push(quantise(&m[0]));
        s.answered += 1;
    }
    Ok(maps)
}

fn request(actor: u32, seq: u64, task: u32, w: usize, h: usize, rgb: &[u8]) -> AffordanceRequest {
    let mut r = AffordanceRequest { actor, task, width: w as u32, height: h as u32, seq, frame: [0; MAX_FRAME_BYTES] };
    r.frame[..rgb.len()].copy_from_slice(rgb);
    r
}

fn task_index(t: TaskKind) -> u32 {
    TaskKind::ALL.iter().position(|&k| k == t).expect("a task of the table") as u32
}

/// Sends `reqs` with up to `in_flight` outstanding; returns (seq, error, map) in answer order.
fn send_all(cfg: &Config, a: &ProbeArgs, reqs: Vec<AffordanceRequest>, deadline: Instant, s: &mut ProbeSummary) -> Result<Vec<(u64, u32, Vec<u8>)>> {
    let services = Services::new(&format!("probe-{}", a.actor), &cfg.service_prefix(), cfg.actor.count, &cfg.transport)?;
    let port = services.affordance_service()?;
    let client = port.client_builder().create().map_err(|e| anyhow::anyhow!("cannot create an affordance client: {e:?}"))?;
    let mut queue = reqs.into_iter();
    let mut pending = Vec::new();
    let mut got = Vec::new();
    loop {
        while pending.len() < a.in_flight {
            let Some(r) = queue.next() else { break };
            let seq = r.seq;
            let req = client.loan_uninit().map_err(|e| anyhow::anyhow!("cannot loan a request: {e:?}"))?.write_payload(r);
            pending.push((seq, req.send().map_err(|e| anyhow::anyhow!("cannot send a request: {e:?}"))?));
        }
        if pending.is_empty() {
            return Ok(got);
        }
        let mut answered = Vec::new();
        for (k, (seq, p)) in pending.iter().enumerate() {
            let mut n = 0;
            while let Some(resp) = p.receive().map_err(|e| anyhow::anyhow!("cannot receive: {e:?}"))? {
                let r = resp.payload();
                n += 1;
                if r.seq != *seq {
                    s.mismatched_seq += 1;
                }
                if n == 1 {
                    got.push((*seq, r.error, r.map[..(r.width * r.height) as usize].to_vec()));
                } else {
                    s.duplicates += 1;
                }
            }
            if n > 0 {
                answered.push(k);
            }
        }
        for k in answered.into_iter().rev() {
            pending.swap_remove(k);
        }
        if Instant::now() > deadline {
            bail!("requests unanswered after --timeout-s: seqs {:?}", pending.iter().map(|p| p.0).collect::<Vec<_>>());
        }
        std::thread::sleep(Duration::from_micros(100));
    }
}

fn pipelined(cfg: &Config, a: &ProbeArgs, tasks: &[TaskKind], deadline: Instant, s: &mut ProbeSummary) -> Result<Vec<Vec<u8>>> {
    let reqs: Vec<AffordanceRequest> = (0..a.frames)
        .map(|i| {
            let (task, w, h, rgb) = probe_frame(a.actor, i, tasks);
            request(a.actor, i as u64, task_index(task), w, h, &rgb)
        })
        .collect();
    let got = send_all(cfg, a, reqs, deadline, s)?;
    let mut maps: Vec<Option<Vec<u8>>> = vec![None; a.frames];
    for (seq, err, map) in got {
        if err != OK {
            s.errors.push(err);
        }
        match maps.get_mut(seq as usize) {
            Some(slot @ None) => {
                *slot = Some(map);
                s.answered += 1;
            }
            _ => s.duplicates += 1,
        }
    }
    Ok(maps.into_iter().map(Option::unwrap_or_default).collect())
}

fn via_client(cfg: &Config, a: &ProbeArgs, tasks: &[TaskKind], deadline: Instant, s: &mut ProbeSummary) -> Result<Vec<Vec<u8>>> {
    let services = Services::new(&format!("probe-{}", a.actor), &cfg.service_prefix(), cfg.actor.count, &cfg.transport)?;
    let stop = Shutdown::install()?;
    let mut maps = Vec::with_capacity(a.frames);
    // One client per task, as each actor has one for its own task.
    let mut clients = Vec::new();
    for &t in tasks {
        clients.push(services.affordance_client(a.actor, task_index(t))?);
    }
    for i in 0..a.frames {
        if Instant::now() > deadline {
            bail!("{} of {} frames mapped within --timeout-s", i, a.frames);
        }
        let (task, w, h, rgb) = probe_frame(a.actor, i, tasks);
        let c = &mut clients[tasks.iter().position(|&t| t == task).expect("a probe task")];
        match c.map(&rgb, w, h, &stop)? {
            MapReply::Map(m) => {
                maps.push(m);
                s.answered += 1;
            }
            MapReply::NotReady => {
                s.errors.push(NOT_READY);
                maps.push(vec![0; w * h]);
            }
        }
        if (i + 1) % 10 == 0 {
            tracing::info!(actor = a.actor, maps = i + 1, "probe progress");
        }
        std::thread::sleep(Duration::from_millis(a.pause_ms));
    }
    Ok(maps)
}

/// Malformed requests (bad task, zero size, too large), then one good request: prints their codes.
fn bad(cfg: &Config, a: &ProbeArgs, tasks: &[TaskKind], deadline: Instant, s: &mut ProbeSummary) -> Result<()> {
    let (task, w, h, rgb) = probe_frame(a.actor, 0, tasks);
    let t = task_index(task);
    let mut reqs = vec![request(a.actor, 0, 99, w, h, &rgb), request(a.actor, 1, t, 0, h, &[]), request(a.actor, 2, t, 300, 200, &[])];
    reqs.push(request(a.actor, 3, t, w, h, &rgb));
    let mut got = send_all(cfg, &ProbeArgs { in_flight: 1, ..a.clone() }, reqs, deadline, s)?;
    got.sort_by_key(|g| g.0);
    s.errors = got.iter().map(|g| g.1).collect();
    s.answered = got.len();
    Ok(())
}
