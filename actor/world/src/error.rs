use thiserror::Error;

/// Every way a caller can misuse the world. Messages name the bad value and what is allowed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WorldError {
    #[error("unknown task {name:?}; allowed tasks are: {allowed}")]
    UnknownTask { name: String, allowed: String },
    #[error("invalid action {action}; actions are integers 0..{max} (0 noop .. 11 use)", max = crate::NUM_ACTIONS - 1)]
    InvalidAction { action: usize },
    #[error("bad config value {field} = {value}: {allowed}")]
    BadConfig { field: &'static str, value: String, allowed: String },
    #[error("the episode is over (success, death or timeout); call reset() before step()")]
    EpisodeOver,
    #[error("unknown policy {name:?}; allowed policies are: random, scripted")]
    UnknownPolicy { name: String },
}

impl WorldError {
    pub(crate) fn bad_config(field: &'static str, value: impl ToString, allowed: impl ToString) -> Self {
        WorldError::BadConfig { field, value: value.to_string(), allowed: allowed.to_string() }
    }
}
