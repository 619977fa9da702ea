//! Finished episodes on disk: one MCAP file per episode, readable by Foxglove and the `mcap` CLI
//! and reloadable bit-exactly into the learner's replay. The channel layout is documented in
//! `docs/episode-format.md`.

mod error;
mod json;
pub mod layout;
mod read;
mod write;
#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

pub use error::EpisodeFileError;
pub use read::read_episode;
pub use write::write_episode;

use crate::tuple::{LongTuple, ShortTuple};

/// Topics of the file, one per kind of message.
pub mod topic {
    pub const OBS: &str = "/obs";
    pub const AFFORDANCE: &str = "/affordance";
    pub const STEP: &str = "/step";
    pub const LONG_OBS: &str = "/long/obs";
    pub const LONG_AFFORDANCE: &str = "/long/affordance";
    pub const LONG_STEP: &str = "/long/step";
}

/// Log time of step 0 (2025-01-01T00:00:00Z): a fixed epoch so every file scrubs the same way.
pub const EPOCH_NS: u64 = 1_735_689_600 * 1_000_000_000;
/// 20 environment steps per second of log time.
pub const STEP_NS: u64 = 50_000_000;

/// One episode: its real steps in order and the long-term tuples attached to some of them.
#[derive(Clone, Default)]
pub struct EpisodeData {
    pub steps: Vec<ShortTuple>,
    /// Sorted by `key.step`, at most one per step.
    pub long: Vec<LongTuple>,
}

impl EpisodeData {
    /// What every episode must satisfy to be written, read or imported: one actor and episode,
    /// consecutive steps, long tuples sorted, unique and attached to steps of the episode.
    pub fn check(&self) -> Result<(), String> {
        write::validate(self)
    }

    /// Byte equality of every tuple: the tuples hold arrays too large for a derived `PartialEq`.
    pub fn bytes_eq(&self, other: &Self) -> bool {
        bytemuck::cast_slice::<_, u8>(&self.steps) == bytemuck::cast_slice::<_, u8>(&other.steps)
            && bytemuck::cast_slice::<_, u8>(&self.long) == bytemuck::cast_slice::<_, u8>(&other.long)
    }
}

/// The log time of step `step`.
pub fn log_time(step: u32) -> u64 {
    EPOCH_NS + step as u64 * STEP_NS
}

/// `a003-e00000000deadbeef-00512.mcap`: sorts by actor, then episode.
pub fn episode_file_name(actor: u32, episode: u64, len: usize) -> String {
    format!("a{actor:03}-e{episode:016x}-{len:05}.mcap")
}

/// The `*.mcap` files of `dir`, sorted by name; temporary files of unfinished writes are skipped.
pub fn list_episodes(dir: &Path) -> Result<Vec<PathBuf>, EpisodeFileError> {
    let io = |source| EpisodeFileError::Io { path: dir.to_path_buf(), source };
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.extension().is_some_and(|e| e == "mcap") && path.is_file() {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}
