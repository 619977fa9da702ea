//! Finished episodes go to disk as MCAP on a thread of their own, so PNG encoding never stalls the
//! receive loop.

use anyhow::Result;
use common::episode_file::{episode_file_name, write_episode, EpisodeData};
use std::path::PathBuf;
use std::sync::mpsc;
use std::thread::JoinHandle;

pub struct EpisodeWriter {
    tx: Option<mpsc::Sender<EpisodeData>>,
    handle: Option<JoinHandle<Result<u64>>>,
}

impl EpisodeWriter {
    pub fn start(dir: PathBuf) -> Result<Self> {
        std::fs::create_dir_all(&dir).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
        let (tx, rx) = mpsc::channel::<EpisodeData>();
        let handle = std::thread::Builder::new().name("episode-writer".into()).spawn(move || {
            let mut written = 0;
            for ep in rx {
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

    pub fn submit(&self, ep: EpisodeData) -> Result<()> {
        self.tx.as_ref().expect("writer open").send(ep).map_err(|_| anyhow::anyhow!("the episode writer stopped"))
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
