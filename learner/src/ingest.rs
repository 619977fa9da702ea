//! From received messages into the replay: sequence checks per actor incarnation (exactly once),
//! then each tuple into the replay: kept in the shared slot it was written into, or copied once.

use crate::replay::{Incoming, Replay, ReplayError};
use common::stats::{LearnerStats, ReceivedFrom};
use common::tuple::{DecodeError, Received, TupleHeader};

#[derive(Default)]
pub struct Ingest {
    pub stats: LearnerStats,
    warned_bad: u64,
    /// Episodes begun mid-way (after a learner restart).
    pub fragments: u64,
    /// The `stats.from` key of the last message's sender, kept so the hot path neither formats
    /// nor allocates one per tuple.
    key: String,
    key_of: Option<(u32, u64)>,
}

impl Ingest {
    /// Short-term tuples received so far, from every actor.
    pub fn short_tuples(&self) -> u64 {
        self.stats.from.values().map(|f| f.short).sum()
    }

    pub fn handle(&mut self, h: &TupleHeader, msg: Result<Received<'_>, DecodeError>, replay: &mut Replay) {
        if self.key_of != Some((h.actor, h.incarnation)) {
            use std::fmt::Write;
            self.key.clear();
            let _ = write!(self.key, "{}-{:016x}", h.actor, h.incarnation);
            self.key_of = Some((h.actor, h.incarnation));
        }
        if !self.stats.from.contains_key(&self.key) {
            self.stats.from.insert(self.key.clone(), ReceivedFrom { actor: h.actor, ..Default::default() });
        }
        let from = self.stats.from.get_mut(&self.key).expect("inserted above");
        // One publisher's messages arrive in order, so a seq below the expected one is a repeat.
        if h.seq < from.next_seq {
            from.duplicates += 1;
            return;
        }
        from.gaps += h.seq - from.next_seq;
        from.next_seq = h.seq + 1;
        let res = match msg {
            Err(e) => {
                self.stats.bad_messages += 1;
                if self.warned_bad < 10 {
                    tracing::warn!(actor = h.actor, seq = h.seq, "rejected a message: {e}");
                    self.warned_bad += 1;
                }
                return;
            }
            Ok(Received::Short(t)) => {
                from.short += 1;
                Self::insert_short(&mut self.fragments, replay, Incoming::Whole(t))
            }
            Ok(Received::ShortInSlot(note)) => {
                from.short += 1;
                Self::insert_short(&mut self.fragments, replay, Incoming::InSlot { actor: h.actor, note })
            }
            Ok(Received::Long(t)) => {
                from.long += 1;
                replay.insert_long(t)
            }
            Ok(Received::LongInSlot(note)) => {
                from.long += 1;
                replay.insert_long_from(Incoming::InSlot { actor: h.actor, note })
            }
            Ok(Received::Patch(p)) => {
                from.patch += 1;
                replay.apply_patch(p)
            }
        };
        if let Err(e) = res {
            self.stats.rejected_by_replay += 1;
            if self.stats.rejected_by_replay <= 10 {
                tracing::warn!(actor = h.actor, seq = h.seq, "replay refused a tuple: {e}");
            }
        }
    }

    fn insert_short(fragments: &mut u64, replay: &mut Replay, t: Incoming<'_>) -> Result<(), ReplayError> {
        match replay.insert(t) {
            // A learner restarted mid-episode: keep the rest of that episode as a fragment.
            Err(ReplayError::UnknownEpisode(_)) if !t.is_first() => {
                *fragments += 1;
                replay.insert_fragment(t)
            }
            r => r,
        }
    }

    /// "a0=120 a1=118 …": tuples per actor id (all incarnations), for the log.
    pub fn per_actor_summary(&self) -> String {
        let mut per: std::collections::BTreeMap<u32, u64> = Default::default();
        for f in self.stats.from.values() {
            *per.entry(f.actor).or_default() += f.short + f.long + f.patch;
        }
        per.iter().map(|(a, n)| format!("a{a}={n}")).collect::<Vec<_>>().join(" ")
    }

    pub fn total(&self) -> u64 {
        self.stats.from.values().map(|f| f.short + f.long + f.patch).sum()
    }
}
