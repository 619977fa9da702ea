//! Counters each process writes as JSON (atomically) beside the run, for the supervisor's status
//! line and for tests that check every tuple arrived exactly once.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct ActorStats {
    pub actor: u32,
    pub incarnation: u64,
    pub env_steps: u64,
    pub episodes: u64,
    pub successes: u64,
    pub sent_short: u64,
    pub sent_long: u64,
    pub sent_patch: u64,
    /// Short and long tuples whose pixels went into the learner's shared replay slots (the rest
    /// of them travelled whole, e.g. before the learner's announcement arrived).
    pub sent_in_slots: u64,
    /// Sends that had to be repeated (no subscriber yet, or the learner's queue full).
    pub send_retries: u64,
    pub weights_version: u64,
    pub steps_per_sec: f64,
    /// Steps with a jump flag (a long-term tuple attached), and real long-term tuples sent.
    pub jump_steps: u64,
    pub long_tuples: u64,
    /// Actions taken by the learned policy; the rest were random: the actor's share of the
    /// learner's prefill (`prefill_steps`, counted over all its incarnations, so a restarted
    /// actor owes none) or steps before the first weights arrived.
    pub policy_steps: u64,
    #[serde(default)]
    pub prefill_steps: u64,
    /// The dynamic threshold P_thresh now, and how many P_jump values this incarnation restored
    /// from the actor's saved state (0 on a first start).
    pub jump_threshold: f64,
    pub restored_threshold_samples: u64,
    /// Steps taken past done so that pending pairs resolve (`actor.extend_past_done`).
    pub extended_steps: u64,
    /// Where the time goes, in seconds: stepping and rendering the world, annotator round trips
    /// (maps of o_t and o′), the policy's forward pass, and sending tuples (backpressure included).
    pub secs_world: f64,
    pub secs_annotator: f64,
    pub secs_policy: f64,
    pub secs_send: f64,
}

/// What the learner got from one actor incarnation.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct ReceivedFrom {
    pub actor: u32,
    pub short: u64,
    pub long: u64,
    pub patch: u64,
    /// Messages whose seq was lower than expected (would be duplicates).
    pub duplicates: u64,
    /// Messages missing between two received seqs.
    pub gaps: u64,
    pub next_seq: u64,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct LearnerStats {
    /// Keyed by "actor-incarnation" (hex) so restarts are visible.
    pub from: BTreeMap<String, ReceivedFrom>,
    pub bad_messages: u64,
    pub rejected_by_replay: u64,
    pub replay_steps: u64,
    pub replay_episodes: u64,
    pub episodes_written: u64,
    pub updates: u64,
    /// Short tuples received in all (env steps), including those of a resumed run.
    pub env_steps: u64,
    pub weights_version: u64,
    pub tuples_per_sec: f64,
    /// Order-independent digest of the replay's content (equal after a reload from MCAP).
    pub replay_digest: u64,
}

/// Write JSON atomically (temp file + rename), so a reader never sees half a file.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_vec_pretty(value).map_err(std::io::Error::other)?)?;
    std::fs::rename(tmp, path)
}

pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read(path).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    serde_json::from_slice(&text).map_err(|e| anyhow::anyhow!("{} is not valid stats JSON: {e}", path.display()))
}
