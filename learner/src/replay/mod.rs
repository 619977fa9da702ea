//! The learner's replay (reference §3.6): episodes in arrival order, in-progress ones included,
//! with a capacity in steps enforced by dropping whole finished episodes, oldest first. A tuple's
//! pixels stay in the shared slot its actor wrote (service::slots), or a whole tuple is copied
//! once into an [`arena`] slot; a long-term tuple sits in a side arena and is found from the step
//! it is attached to.

mod arena;
mod error;
mod sample;
#[cfg(test)]
mod tests;

use std::collections::{BTreeMap, HashMap};
use std::hash::{Hash, Hasher};

use common::episode_file::layout::{long_as_short, long_as_short_mut};
use common::episode_file::EpisodeData;
use common::tuple::{flags, LabelPatch, LongTuple, ShortTuple, StepKey};

use arena::{Arena, NONE};
pub use arena::SlotError;
pub use error::ReplayError;
use common::service::{ArenaInfo, SlotPool};
use common::tuple::SlotNote;

/// How a tuple's pixels reach the replay: whole in the message (or from disk), or already in a
/// shared slot the sending actor wrote (service::slots).
#[derive(Clone, Copy)]
pub enum Incoming<'a> {
    Whole(&'a ShortTuple),
    InSlot { actor: u32, note: &'a SlotNote },
}

impl Incoming<'_> {
    fn key(&self) -> StepKey {
        match self {
            Self::Whole(t) => t.key,
            Self::InSlot { note, .. } => note.key,
        }
    }
    fn flags(&self) -> u32 {
        match self {
            Self::Whole(t) => t.flags,
            Self::InSlot { note, .. } => note.scalars.flags,
        }
    }
    pub fn is_first(&self) -> bool {
        self.flags() & flags::IS_FIRST != 0
    }
    fn is_last(&self) -> bool {
        self.flags() & flags::IS_LAST != 0
    }
    fn store(self, arena: &mut Arena) -> Result<u32, ReplayError> {
        match self {
            Self::Whole(t) => arena.put(t),
            Self::InSlot { actor, note } => arena.adopt(actor, note),
        }
        .map_err(ReplayError::Slot)
    }
}
pub use sample::{Batch, LongBatch};

/// An episode: unique across actors and actor restarts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EpisodeId {
    pub actor: u32,
    pub episode: u64,
}

impl EpisodeId {
    pub fn of(key: StepKey) -> Self {
        Self { actor: key.actor, episode: key.episode }
    }
}

impl std::fmt::Display for EpisodeId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "a{}/e{:016x}", self.actor, self.episode)
    }
}

struct Episode {
    id: EpisodeId,
    first_step: u32,
    /// Short-arena slot of each step, in step order.
    slots: Vec<u32>,
    /// Long-arena slot of each step's long-term tuple, or [`NONE`].
    long: Vec<u32>,
    finished: bool,
}

impl Episode {
    fn len(&self) -> usize {
        self.slots.len()
    }

    fn index(&self, key: StepKey) -> Option<usize> {
        let i = key.step.checked_sub(self.first_step)? as usize;
        (i < self.len()).then_some(i)
    }

    fn key(&self, i: usize) -> StepKey {
        StepKey { episode: self.id.episode, actor: self.id.actor, step: self.first_step + i as u32 }
    }
}

pub struct Replay {
    capacity: usize,
    short: Arena,
    long: Arena,
    /// By arrival order: the eviction order, and a deterministic order for seeded sampling.
    episodes: BTreeMap<u64, Episode>,
    by_id: HashMap<EpisodeId, u64>,
    next_order: u64,
    finished: Vec<EpisodeId>,
}

impl Replay {
    /// A replay holding about `capacity_steps` steps. It holds more only while every stored
    /// episode is still in progress, since only finished episodes are evicted.
    pub fn new(capacity_steps: usize) -> Self {
        Self {
            capacity: capacity_steps,
            short: Arena::default(),
            long: Arena::default(),
            episodes: BTreeMap::new(),
            by_id: HashMap::new(),
            next_order: 0,
            finished: Vec::new(),
        }
    }

    /// A replay whose pixels live in shared slots that `actors` actors fill: `slots` for short
    /// and as many for long tuples (memory is used only for slots ever written).
    pub fn with_shared_slots(capacity_steps: usize, slots: usize, actors: usize, generation: u64) -> anyhow::Result<Self> {
        let mut r = Self::new(capacity_steps);
        r.short = Arena::shared(SlotPool::create("lsi-replay-short", slots, actors, generation)?);
        r.long = Arena::shared(SlotPool::create("lsi-replay-long", slots, actors, generation)?);
        Ok(r)
    }

    /// What actors need to find the shared slots, if this replay has them.
    pub fn arena_info(&self) -> Option<ArenaInfo> {
        let (s, l) = (self.short.pool()?, self.long.pool()?);
        Some(ArenaInfo {
            pid: std::process::id(),
            actors: s.actors() as u32,
            generation: s.generation(),
            short_fd: s.fd(),
            long_fd: l.fd(),
            short_slots: s.slots() as u64,
            long_slots: l.slots() as u64,
        })
    }

    /// Tops up every actor's grants of free shared slots; returns how many were granted.
    pub fn grant(&mut self) -> usize {
        self.short.grant() + self.long.grant()
    }

    /// Stores a real step. IS_FIRST starts an episode; any other step must be the next one of an
    /// in-progress episode; IS_LAST finishes it.
    pub fn insert_short(&mut self, t: &ShortTuple) -> Result<(), ReplayError> {
        self.insert(Incoming::Whole(t))
    }

    /// [`Self::insert_short`] of a tuple whose pixels `actor` wrote into a shared slot.
    pub fn insert(&mut self, t: Incoming<'_>) -> Result<(), ReplayError> {
        let key = t.key();
        let id = EpisodeId::of(key);
        if t.is_first() {
            if self.by_id.contains_key(&id) {
                return Err(ReplayError::DuplicateEpisode(id));
            }
            self.make_room(1);
            let slot = t.store(&mut self.short)?;
            self.open(id, key.step);
            return self.push_step(id, slot, t.is_last());
        }
        let ep = self.episode(key)?;
        if ep.finished {
            return Err(ReplayError::EpisodeFinished(key));
        }
        let expected = ep.first_step as u64 + ep.len() as u64;
        if key.step as u64 != expected {
            return Err(ReplayError::OutOfOrder { key, expected });
        }
        self.make_room(1);
        let slot = t.store(&mut self.short)?;
        self.push_step(id, slot, t.is_last())
    }

    /// Stores a step of an episode this replay never saw begin (the learner was restarted while
    /// the actor went on): it starts a fragment at this step, so no received step is dropped. The
    /// sampler marks the fragment's first step `is_first`, as at any seam.
    pub fn insert_short_fragment(&mut self, t: &ShortTuple) -> Result<(), ReplayError> {
        self.insert_fragment(Incoming::Whole(t))
    }

    pub fn insert_fragment(&mut self, t: Incoming<'_>) -> Result<(), ReplayError> {
        let key = t.key();
        let id = EpisodeId::of(key);
        if self.by_id.contains_key(&id) {
            return self.insert(t);
        }
        self.make_room(1);
        let slot = t.store(&mut self.short)?;
        self.open(id, key.step);
        self.push_step(id, slot, t.is_last())
    }

    /// Attaches D′ to the stored step `key.step` and marks that step IS_ZOOMED.
    pub fn insert_long(&mut self, t: &LongTuple) -> Result<(), ReplayError> {
        self.insert_long_from(Incoming::Whole(long_as_short(t)))
    }

    /// [`Self::insert_long`] of a long tuple given through its short view.
    pub fn insert_long_from(&mut self, t: Incoming<'_>) -> Result<(), ReplayError> {
        let key = t.key();
        let ep = self.episode(key)?;
        let i = ep.index(key).ok_or(ReplayError::UnknownStep(key))?;
        if ep.long[i] != NONE {
            return Err(ReplayError::DuplicateLong(key));
        }
        let step_slot = ep.slots[i];
        let slot = t.store(&mut self.long)?;
        self.episode_mut(key)?.long[i] = slot;
        self.short.scalars_mut(step_slot).flags |= flags::IS_ZOOMED;
        Ok(())
    }

    /// Writes the resolved Δ′/G′ and IS_CALCULATED or UNRESOLVED into the long-term tuple of
    /// step `key.step`, where later samples see them.
    pub fn apply_patch(&mut self, p: &LabelPatch) -> Result<(), ReplayError> {
        const RESOLVED: u32 = flags::IS_CALCULATED | flags::UNRESOLVED;
        let ep = self.episode(p.key)?;
        let i = ep.index(p.key).ok_or(ReplayError::UnknownStep(p.key))?;
        let slot = ep.long[i];
        if slot == NONE {
            return Err(ReplayError::NoLongTuple(p.key));
        }
        let bits = p.flags & RESOLVED;
        if bits == 0 || bits == RESOLVED {
            return Err(ReplayError::BadPatchFlags(p.key, p.flags));
        }
        let s = self.long.scalars_mut(slot);
        if s.flags & RESOLVED != 0 {
            return Err(ReplayError::AlreadyPatched(p.key));
        }
        (s.delta, s.g, s.flags) = (p.delta, p.g, s.flags | bits);
        Ok(())
    }

    /// Episodes whose IS_LAST step arrived since the last call, to be written to disk. Export
    /// them before the next insert: a tiny capacity may evict them on that insert.
    pub fn take_finished(&mut self) -> Vec<EpisodeId> {
        std::mem::take(&mut self.finished)
    }

    /// A copy of a stored episode, finished or not.
    pub fn export_episode(&self, id: EpisodeId) -> Option<EpisodeData> {
        let ep = &self.episodes[self.by_id.get(&id)?];
        let mut out = EpisodeData::default();
        let mut t: ShortTuple = bytemuck::Zeroable::zeroed();
        for (i, (&slot, &long)) in ep.slots.iter().zip(&ep.long).enumerate() {
            self.short.get(slot, ep.key(i), &mut t);
            out.steps.push(t);
            if long != NONE {
                let mut l: LongTuple = bytemuck::Zeroable::zeroed();
                self.long.get(long, ep.key(i), long_as_short_mut(&mut l));
                out.long.push(l);
            }
        }
        Some(out)
    }

    /// Stores an episode read back from disk, as finished (it takes no further steps) and
    /// without reporting it from [`Self::take_finished`].
    pub fn import_episode(&mut self, data: &EpisodeData) -> Result<EpisodeId, ReplayError> {
        data.check().map_err(ReplayError::InvalidEpisode)?;
        let first = data.steps[0].key;
        let id = EpisodeId::of(first);
        if self.by_id.contains_key(&id) {
            return Err(ReplayError::DuplicateEpisode(id));
        }
        self.make_room(data.steps.len());
        self.open(id, first.step);
        for t in &data.steps {
            let slot = self.short.put(t).map_err(ReplayError::Slot)?;
            let ep = self.episode_mut(first)?;
            ep.slots.push(slot);
            ep.long.push(NONE);
        }
        for l in &data.long {
            let slot = self.long.put(long_as_short(l)).map_err(ReplayError::Slot)?;
            let ep = self.episode_mut(first)?;
            let i = ep.index(l.key).ok_or(ReplayError::UnknownStep(l.key))?;
            ep.long[i] = slot;
        }
        self.episode_mut(first)?.finished = true;
        Ok(id)
    }

    pub fn num_steps(&self) -> usize {
        self.short.in_use()
    }

    pub fn num_episodes(&self) -> usize {
        self.episodes.len()
    }

    /// The stored episodes in arrival order.
    pub fn episode_ids(&self) -> impl Iterator<Item = EpisodeId> + '_ {
        self.episodes.values().map(|e| e.id)
    }

    /// Ends an episode that will get no more steps (its actor died mid-episode): it is reported
    /// by [`Self::take_finished`] and may be evicted like any finished one.
    pub fn truncate(&mut self, id: EpisodeId) {
        let Some(order) = self.by_id.get(&id) else { return };
        let ep = self.episodes.get_mut(order).expect("by_id and episodes agree");
        if !ep.finished {
            ep.finished = true;
            self.finished.push(id);
        }
    }

    /// The episodes still waiting for their IS_LAST step, in arrival order.
    pub fn in_progress(&self) -> impl Iterator<Item = EpisodeId> + '_ {
        self.episodes.values().filter(|e| !e.finished).map(|e| e.id)
    }

    /// A hash of every stored episode's full content, independent of arrival order, so a replay
    /// reloaded from disk can be compared with the one that wrote it.
    pub fn digest(&self) -> u64 {
        let mut sum = 0u64;
        for ep in self.episodes.values() {
            let data = self.export_episode(ep.id).expect("stored episode");
            let mut h = std::hash::DefaultHasher::new();
            ep.id.hash(&mut h);
            h.write(bytemuck::cast_slice(&data.steps));
            h.write(bytemuck::cast_slice(&data.long));
            sum = sum.wrapping_add(h.finish());
        }
        sum
    }

    /// Append the stored `slot` as the next step of the (open) episode `id`.
    fn push_step(&mut self, id: EpisodeId, slot: u32, last: bool) -> Result<(), ReplayError> {
        let order = self.by_id[&id];
        let ep = self.episodes.get_mut(&order).expect("by_id and episodes agree");
        ep.slots.push(slot);
        ep.long.push(NONE);
        if last {
            ep.finished = true;
            self.finished.push(id);
        }
        Ok(())
    }

    fn open(&mut self, id: EpisodeId, first_step: u32) {
        let order = self.next_order;
        self.next_order += 1;
        self.by_id.insert(id, order);
        let ep = Episode { id, first_step, slots: Vec::new(), long: Vec::new(), finished: false };
        self.episodes.insert(order, ep);
    }

    /// Evicts the oldest finished episodes until `extra` more steps fit, or none is left.
    fn make_room(&mut self, extra: usize) {
        while self.num_steps() + extra > self.capacity {
            let Some(order) = self.episodes.iter().find(|(_, e)| e.finished).map(|(&o, _)| o) else { break };
            let ep = self.episodes.remove(&order).expect("found above");
            self.by_id.remove(&ep.id);
            ep.slots.iter().for_each(|&s| self.short.release(s));
            ep.long.iter().filter(|&&s| s != NONE).for_each(|&s| self.long.release(s));
        }
    }

    fn episode(&self, key: StepKey) -> Result<&Episode, ReplayError> {
        let order = self.by_id.get(&EpisodeId::of(key)).ok_or(ReplayError::UnknownEpisode(key))?;
        Ok(&self.episodes[order])
    }

    fn episode_mut(&mut self, key: StepKey) -> Result<&mut Episode, ReplayError> {
        let order = self.by_id.get(&EpisodeId::of(key)).ok_or(ReplayError::UnknownEpisode(key))?;
        Ok(self.episodes.get_mut(order).expect("by_id and episodes agree"))
    }
}
