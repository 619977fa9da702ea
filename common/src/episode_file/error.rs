use std::path::PathBuf;

/// Why an episode file could not be written or read; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeFileError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: not an MCAP file (no MCAP magic at the start)", path.display())]
    NotMcap { path: PathBuf },
    #[error("{}: corrupt or truncated MCAP: {source}", path.display())]
    Mcap { path: PathBuf, source: mcap::McapError },
    #[error("{}: no messages on required channel {topic}", path.display())]
    MissingChannel { path: PathBuf, topic: &'static str },
    #[error("{}: {topic} message for step {step}: {what}", path.display())]
    BadMessage { path: PathBuf, topic: String, step: u32, what: String },
    #[error("{}: {topic} step {step}: bad PNG: {what}", path.display())]
    BadPng { path: PathBuf, topic: &'static str, step: u32, what: String },
    #[error("{}: step out of order on {topic}: expected step {expected}, got {got}", path.display())]
    StepOutOfOrder { path: PathBuf, topic: &'static str, expected: u32, got: u32 },
    #[error("{}: step {step} has no {topic} message", path.display())]
    MissingPart { path: PathBuf, topic: &'static str, step: u32 },
    #[error("{}: invalid episode: {what}", path.display())]
    Invalid { path: PathBuf, what: String },
}
