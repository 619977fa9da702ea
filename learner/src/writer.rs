//! Finished episodes go to disk as MCAP on a thread of their own, so PNG encoding never stalls the
//! receive loop.

use anyhow::Result;
use common::episode_file::{episode_file_name, write_episode, EpisodeData};
use common::metrics::MetricsLog;
use common::tuple::flags;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;

/// Where the episode curves (success, return, jump frequency, Δ′ labels) are logged.
pub fn episode_metrics_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("metrics").join("episodes")
}

/// A finished episode's record in the episode metrics, against the env steps received so far.
fn log_episode(log: &mut MetricsLog, ep: &EpisodeData, env_steps: u64) -> Result<()> {
    let Some(last) = ep.steps.last() else { return Ok(()) };
    if last.flags & flags::IS_LAST == 0 {
        return Ok(()); // flushed in progress at shutdown: not an episode outcome
    }
    let n = ep.steps.len() as f64;
    let ret: f64 = ep.steps.iter().map(|s| f64::from(s.reward)).sum();
    let shaping: f64 = ep.steps.iter().map(|s| f64::from(s.intrinsic)).sum();
    let success = ep.steps.iter().any(|s| s.flags & flags::SUCCESS != 0);
    let jumps = ep.steps.iter().filter(|s| s.flags & flags::JUMP != 0).count() as f64;
    let resolved: Vec<f64> = ep.long.iter().filter(|l| l.flags & flags::IS_CALCULATED != 0).map(|l| f64::from(l.delta)).collect();
    let delta = if resolved.is_empty() { f64::NAN } else { resolved.iter().sum::<f64>() / resolved.len() as f64 };
    let values = [
        ("success", f64::from(u8::from(success))),
        ("return", ret),
        ("shaping_return", shaping),
        ("length", n - 1.0),
        ("jump_frequency", jumps / n),
        ("long_tuples", ep.long.len() as f64),
        ("delta_label_mean", delta),
    ];
    log.log("episode", env_steps, &values)?;
    log.flush()
}

pub struct EpisodeWriter {
    tx: Option<mpsc::Sender<(EpisodeData, u64)>>,
    handle: Option<JoinHandle<Result<u64>>>,
}

impl EpisodeWriter {
    pub fn start(dir: PathBuf, metrics_dir: PathBuf) -> Result<Self> {
        std::fs::create_dir_all(&dir).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
        let mut metrics = MetricsLog::open(&metrics_dir)?;
        let (tx, rx) = mpsc::channel::<(EpisodeData, u64)>();
        let handle = std::thread::Builder::new().name("episode-writer".into()).spawn(move || {
            let mut written = 0;
            for (ep, env_steps) in rx {
                log_episode(&mut metrics, &ep, env_steps)?;
                let Some(first) = ep.steps.first() else { continue };
                let path = dir.join(episode_file_name(first.key.actor, first.key.episode, ep.steps.len()));
                // A failed write is reported and stops the run: losing episodes silently is worse.
                write_episode(&path, &ep).map_err(|e| anyhow::anyhow!("cannot write episode {}: {e}", path.display()))?;
                remove_older_versions(&dir, &path);
                written += 1;
            }
            Ok(written)
        })?;
        Ok(Self { tx: Some(tx), handle: Some(handle) })
    }

    /// Queue an episode; `env_steps` (received so far) places it on the curves.
    pub fn submit(&self, ep: EpisodeData, env_steps: u64) -> Result<()> {
        self.tx.as_ref().expect("writer open").send((ep, env_steps)).map_err(|_| anyhow::anyhow!("the episode writer stopped"))
    }

    /// Write what is queued and return how many episodes were written in all.
    pub fn finish(mut self) -> Result<u64> {
        drop(self.tx.take());
        self.handle.take().expect("joined once").join().map_err(|_| anyhow::anyhow!("the episode writer panicked"))?
    }
}

/// An episode flushed while in progress (at shutdown) and written again later must not be loaded
/// twice: keep only the newest file of each (actor, episode).
fn remove_older_versions(dir: &std::path::Path, keep: &std::path::Path) {
    let Some(name) = keep.file_name().and_then(|n| n.to_str()) else { return };
    let Some(stem) = name.rsplit_once('-').map(|(s, _)| format!("{s}-")) else { return };
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            let n = e.file_name();
            let n = n.to_string_lossy();
            if p != keep && n.starts_with(&stem) && n.ends_with(".mcap") {
                let _ = std::fs::remove_file(p);
            }
        }
    }
}
