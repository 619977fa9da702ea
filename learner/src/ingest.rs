//! From received messages into the replay: sequence checks per actor incarnation (exactly once),
//! then each tuple into the replay: kept in the shared slot it was written into, or copied once.

use crate::replay::{EpisodeId, Incoming, Replay, ReplayError};
use std::time::{Duration, Instant};
use common::stats::{LearnerStats, ReceivedFrom};
use common::tuple::{DecodeError, Received, TupleHeader};

#[derive(Default)]
pub struct Ingest {
    pub stats: LearnerStats,
    warned_bad: u64,
    /// Episodes begun mid-way (after a learner restart).
    pub fragments: u64,
    /// Short and long tuples that came whole (their actor had not seen the slots yet).
    pub whole: u64,
    /// The `stats.from` key of the last message's sender, kept so the hot path neither formats
    /// nor allocates one per tuple.
    key: String,
    key_of: Option<(u32, u64)>,
    /// Episodes left open by an actor that was restarted, and since when: they will get no more
    /// steps once the dead incarnation's queued tuples are in ([`Self::truncate_abandoned`]).
    abandoned: Vec<(Instant, Vec<EpisodeId>)>,
}

/// Longer than the dead incarnation's queue takes to drain (a restarted actor takes seconds to
/// start, its predecessor's queue milliseconds to empty).
const ABANDONED_AFTER: Duration = Duration::from_secs(5);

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
            // A new incarnation of an actor seen before: the old one's open episodes are over.
            if self.stats.from.values().any(|f| f.actor == h.actor) {
                let open: Vec<EpisodeId> = replay.in_progress().filter(|e| e.actor == h.actor).collect();
                self.abandoned.push((Instant::now(), open));
            }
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
                self.whole += 1;
                Self::insert_short(&mut self.fragments, replay, Incoming::Whole(t))
            }
            Ok(Received::ShortInSlot(note)) => {
                from.short += 1;
                Self::insert_short(&mut self.fragments, replay, Incoming::InSlot { actor: h.actor, note })
            }
            Ok(Received::Long(t)) => {
                from.long += 1;
                self.whole += 1;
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

    /// Ends the episodes restarted actors left open, once their queues have drained: otherwise
    /// they would hold their steps (and shared slots) for ever, since only finished episodes are
    /// evicted.
    pub fn truncate_abandoned(&mut self, replay: &mut Replay, now: Instant) {
        self.abandoned.retain(|(since, ids)| {
            let due = now.duration_since(*since) >= ABANDONED_AFTER;
            if due {
                ids.iter().for_each(|&id| replay.truncate(id));
            }
            !due
        });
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

#[cfg(test)]
mod tests {
    use super::*;
    use common::tuple::{checksum, flags, ShortTuple, StepKey, TupleKind};

    fn send(ingest: &mut Ingest, replay: &mut Replay, incarnation: u64, seq: u64, episode: u64, step: u32) {
        let mut t: ShortTuple = bytemuck::Zeroable::zeroed();
        t.key = StepKey { episode, actor: 3, step };
        t.flags = if step == 0 { flags::IS_FIRST } else { 0 };
        let body = bytemuck::bytes_of(&t);
        let h = TupleHeader { kind: TupleKind::Short as u32, actor: 3, seq, incarnation, checksum: checksum(body), body_len: body.len() as u32 };
        ingest.handle(&h, Ok(Received::Short(&t)), replay);
    }

    #[test]
    fn a_restarted_actors_open_episode_is_ended_once_its_queue_has_drained() {
        let (mut ingest, mut replay) = (Ingest::default(), Replay::new(1000));
        (0..5).for_each(|s| send(&mut ingest, &mut replay, 1, s as u64, 10, s));
        send(&mut ingest, &mut replay, 2, 0, 20, 0);
        // The dead incarnation's last queued tuple still arrives after the new one's first.
        send(&mut ingest, &mut replay, 1, 5, 10, 5);
        let now = Instant::now();
        ingest.truncate_abandoned(&mut replay, now);
        assert_eq!(replay.in_progress().count(), 2, "too early: the old queue may still hold tuples");
        ingest.truncate_abandoned(&mut replay, now + ABANDONED_AFTER);
        let open: Vec<u64> = replay.in_progress().map(|e| e.episode).collect();
        assert_eq!(open, vec![20], "the new incarnation's episode goes on");
        assert_eq!(replay.take_finished().iter().map(|e| e.episode).collect::<Vec<_>>(), vec![10]);
        assert_eq!((replay.num_steps(), ingest.stats.rejected_by_replay), (7, 0));
    }
}
