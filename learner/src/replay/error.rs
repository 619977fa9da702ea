use common::tuple::StepKey;

use super::EpisodeId;

/// Why a tuple was not stored. The caller counts these; the replay is left as it was.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ReplayError {
    /// A step, long tuple or patch of an episode that was never started (or was evicted).
    UnknownEpisode(StepKey),
    /// IS_FIRST for an episode that is already stored.
    DuplicateEpisode(EpisodeId),
    /// A step that is not the next one of its episode: a gap, a duplicate or a reordering.
    OutOfOrder { key: StepKey, expected: u64 },
    /// A step after the episode's IS_LAST step.
    EpisodeFinished(StepKey),
    /// A long tuple or patch for a step the episode does not hold.
    UnknownStep(StepKey),
    /// A second long tuple for the same step.
    DuplicateLong(StepKey),
    /// A patch for a step without a long tuple.
    NoLongTuple(StepKey),
    /// A patch carrying neither or both of IS_CALCULATED and UNRESOLVED.
    BadPatchFlags(StepKey, u32),
    /// A second patch for the same long tuple.
    AlreadyPatched(StepKey),
    /// An imported episode that breaks [`common::episode_file::EpisodeData::check`].
    InvalidEpisode(String),
    /// A tuple's shared slot could not be taken (service::slots).
    Slot(super::SlotError),
}

impl std::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let at = |k: &StepKey| format!("a{}/e{:016x} step {}", k.actor, k.episode, k.step);
        match self {
            Self::UnknownEpisode(k) => write!(f, "{}: unknown episode", at(k)),
            Self::DuplicateEpisode(id) => write!(f, "{id}: episode started twice"),
            Self::OutOfOrder { key, expected } => write!(f, "{}: out of order, expected step {expected}", at(key)),
            Self::EpisodeFinished(k) => write!(f, "{}: episode already finished", at(k)),
            Self::UnknownStep(k) => write!(f, "{}: no such step stored", at(k)),
            Self::DuplicateLong(k) => write!(f, "{}: second long-term tuple", at(k)),
            Self::NoLongTuple(k) => write!(f, "{}: patch for a step without a long-term tuple", at(k)),
            Self::BadPatchFlags(k, fl) => write!(f, "{}: patch flags {fl:#x} carry neither or both resolutions", at(k)),
            Self::AlreadyPatched(k) => write!(f, "{}: long-term tuple already patched", at(k)),
            Self::InvalidEpisode(what) => write!(f, "invalid episode: {what}"),
            Self::Slot(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for ReplayError {}
