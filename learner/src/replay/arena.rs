//! Fixed-size slots for tuples that never move once allocated: in the learner's shared pools,
//! written by the actors (service::slots), or in blocks of this process's memory. A tuple that
//! arrives whole is copied once into its slot ([`stream_copy`]: the slot was last written a
//! replay ago), and never again while it is stored.

use common::service::{SlotPool, SLOT_BYTES};
use common::stream::{stream_copy, LINE};
pub use common::tuple::Scalars;
use common::tuple::{checksum, ShortTuple, SlotNote, StepKey, MAP_BYTES, OBS_BYTES};
use std::collections::VecDeque;

/// Marks "no slot", e.g. a step without a long-term tuple.
pub const NONE: u32 = u32::MAX;
/// A shared slot that no actor has written (or that the learner wrote last).
const NO_WRITER: u16 = u16::MAX;
/// Slots per block: 16 MiB of pixels, allocated zeroed so untouched pages cost nothing.
const BLOCK: usize = 1024;

/// A zeroed byte buffer whose usable part starts on a cache line, so that every slot (a
/// multiple of 64 bytes long) covers whole lines and streaming stores never write part of one.
struct Lines {
    buf: Box<[u8]>,
    start: usize,
}

impl Lines {
    fn zeroed(len: usize) -> Self {
        let buf = vec![0; len + LINE].into_boxed_slice();
        let start = buf.as_ptr().align_offset(LINE);
        Self { buf, start }
    }
    fn slot(&self, i: usize, len: usize) -> &[u8] {
        &self.buf[self.start + i * len..][..len]
    }
    fn slot_mut(&mut self, i: usize, len: usize) -> &mut [u8] {
        &mut self.buf[self.start + i * len..][..len]
    }
}

const _: () = assert!(OBS_BYTES % LINE == 0 && MAP_BYTES % LINE == 0);

struct Block {
    obs: Lines,
    affordance: Lines,
}

impl Block {
    fn new() -> Self {
        Self { obs: Lines::zeroed(BLOCK * OBS_BYTES), affordance: Lines::zeroed(BLOCK * MAP_BYTES) }
    }
}

/// Where the pixels live: blocks of this process's memory, or the learner's shared slots that
/// actors write into (service::slots), with the order each actor was granted slots in.
///
/// A freed shared slot goes back to the actor that wrote it: a process's first touch of each
/// page of the pool is a page fault in its own page tables (4 per slot), so slots passed between
/// actors at random cost every write 4 faults until each actor has touched the whole pool (the
/// transport bench measured 3.3–5.5 faults per tuple with 2 and 4 senders); kept per actor, each
/// one touches its own share once.
enum Pixels {
    Heap(Vec<Block>),
    Shared { pool: SlotPool, granted: Vec<VecDeque<u32>>, writer: Vec<u16>, own_free: Vec<Vec<u32>> },
}

/// Why a slot note was refused; its slot goes back to the free list.
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
pub enum SlotError {
    #[error("slot {slot} was not granted to actor {actor}")]
    NotGranted { actor: u32, slot: u32 },
    #[error("the pixels in slot {slot} do not match their checksum")]
    Checksum { slot: u32 },
    #[error("a note for generation {got:016x}, not this learner's {want:016x}")]
    Generation { got: u64, want: u64 },
    #[error("this replay keeps its pixels in its own memory: a note is not for it")]
    NoSharedSlots,
    #[error("all {0} shared slots are in use")]
    Full(usize),
}

/// Struct-of-arrays storage of tuples without their keys (the owning episode knows them).
/// Long-term tuples are stored in an arena of their own through their short-tuple view.
pub struct Arena {
    pixels: Pixels,
    scalars: Vec<Scalars>,
    /// Free slots of the heap, or free shared slots that no actor wrote last.
    free: Vec<u32>,
    in_use: usize,
}

impl Default for Arena {
    fn default() -> Self {
        Self { pixels: Pixels::Heap(Vec::new()), scalars: Vec::new(), free: Vec::new(), in_use: 0 }
    }
}

fn split(slot: u32) -> (usize, usize) {
    (slot as usize / BLOCK, slot as usize % BLOCK)
}

impl Arena {
    /// An arena whose pixels are `pool`'s slots, all free.
    pub fn shared(pool: SlotPool) -> Self {
        let n = pool.slots();
        let granted = (0..pool.actors()).map(|_| VecDeque::new()).collect();
        let own_free = (0..pool.actors()).map(|_| Vec::new()).collect();
        let pixels = Pixels::Shared { pool, granted, writer: vec![NO_WRITER; n], own_free };
        // Lowest slots first, so the pages in use stay together.
        Self { pixels, scalars: vec![Scalars::default(); n], free: (0..n as u32).rev().collect(), in_use: 0 }
    }

    pub fn pool(&self) -> Option<&SlotPool> {
        match &self.pixels {
            Pixels::Shared { pool, .. } => Some(pool),
            Pixels::Heap(_) => None,
        }
    }

    fn take_free(&mut self) -> Result<u32, SlotError> {
        if let Some(s) = self.free.pop() {
            return Ok(s);
        }
        if let Pixels::Shared { own_free, .. } = &mut self.pixels {
            if let Some(s) = steal(own_free, usize::MAX) {
                return Ok(s);
            }
        }
        match &mut self.pixels {
            Pixels::Heap(blocks) => {
                let next = (blocks.len() * BLOCK) as u32;
                blocks.push(Block::new());
                self.scalars.resize(self.scalars.len() + BLOCK, Scalars::default());
                self.free.extend((next + 1..next + BLOCK as u32).rev());
                Ok(next)
            }
            Pixels::Shared { pool, .. } => Err(SlotError::Full(pool.slots())),
        }
    }

    /// Copies `t` into a free slot and returns it (a tuple that came whole, or from disk).
    pub fn put(&mut self, t: &ShortTuple) -> Result<u32, SlotError> {
        let slot = self.take_free()?;
        self.in_use += 1;
        if let Pixels::Shared { writer, .. } = &mut self.pixels {
            writer[slot as usize] = NO_WRITER;
        }
        stream_copy(self.obs_mut(slot), &t.obs);
        stream_copy(self.affordance_mut(slot), &t.affordance);
        self.scalars[slot as usize] = Scalars::of(t);
        Ok(slot)
    }

    /// Keeps the slot an actor wrote and announced with `note`, once its pixels check out. Slots
    /// granted to `actor` before it were taken by a dead incarnation and never announced: freed.
    pub fn adopt(&mut self, actor: u32, note: &SlotNote) -> Result<u32, SlotError> {
        let Pixels::Shared { pool, granted, writer, own_free } = &mut self.pixels else { return Err(SlotError::NoSharedSlots) };
        if note.generation != pool.generation() {
            return Err(SlotError::Generation { got: note.generation, want: pool.generation() });
        }
        let slot = note.slot;
        let queue = granted.get_mut(actor as usize).ok_or(SlotError::NotGranted { actor, slot })?;
        let at = queue.iter().position(|&s| s == slot).ok_or(SlotError::NotGranted { actor, slot })?;
        for gap in queue.drain(..at) {
            push_free(&mut self.free, own_free, writer, gap);
        }
        queue.pop_front();
        writer[slot as usize] = actor as u16;
        self.in_use += 1;
        // SAFETY: granted to this actor, which wrote it before its note and never touches it again.
        let bytes = unsafe { std::slice::from_raw_parts(pool.slot_ptr(slot), SLOT_BYTES) };
        if checksum(bytes) != note.pixels_crc {
            self.release(slot);
            return Err(SlotError::Checksum { slot });
        }
        // Kept together beside the slot, because the sampler reads them together.
        self.scalars[slot as usize] = note.scalars;
        Ok(slot)
    }

    /// Fills every actor's grant ring from the free slots; returns how many it granted.
    pub fn grant(&mut self) -> usize {
        let Pixels::Shared { pool, granted, own_free, .. } = &mut self.pixels else { return 0 };
        let mut n = 0;
        for (actor, queue) in granted.iter_mut().enumerate() {
            for _ in 0..pool.room(actor) {
                // Its own slots first, then unwritten ones, then another actor's.
                let Some(slot) = own_free[actor].pop().or_else(|| self.free.pop()).or_else(|| steal(own_free, actor)) else { return n };
                pool.give(actor, slot);
                queue.push_back(slot);
                n += 1;
            }
        }
        n
    }

    pub fn release(&mut self, slot: u32) {
        self.in_use -= 1;
        match &mut self.pixels {
            Pixels::Heap(_) => self.free.push(slot),
            Pixels::Shared { writer, own_free, .. } => push_free(&mut self.free, own_free, writer, slot),
        }
    }

    fn bytes(&self, slot: u32, at: usize, len: usize) -> &[u8] {
        match &self.pixels {
            Pixels::Heap(blocks) => {
                let (b, i) = split(slot);
                if at == 0 { blocks[b].obs.slot(i, len) } else { blocks[b].affordance.slot(i, len) }
            }
            // SAFETY: a slot in use is written by nobody (see `adopt`); in bounds of the pool.
            Pixels::Shared { pool, .. } => unsafe { std::slice::from_raw_parts(pool.slot_ptr(slot).add(at), len) },
        }
    }

    fn bytes_mut(&mut self, slot: u32, at: usize, len: usize) -> &mut [u8] {
        match &mut self.pixels {
            Pixels::Heap(blocks) => {
                let (b, i) = split(slot);
                if at == 0 { blocks[b].obs.slot_mut(i, len) } else { blocks[b].affordance.slot_mut(i, len) }
            }
            // SAFETY: a free slot is granted to no actor, so this process alone writes it.
            Pixels::Shared { pool, .. } => unsafe { std::slice::from_raw_parts_mut(pool.slot_ptr(slot).add(at), len) },
        }
    }

    pub fn obs(&self, slot: u32) -> &[u8] {
        self.bytes(slot, 0, OBS_BYTES)
    }

    pub fn affordance(&self, slot: u32) -> &[u8] {
        self.bytes(slot, OBS_BYTES, MAP_BYTES)
    }

    fn obs_mut(&mut self, slot: u32) -> &mut [u8] {
        self.bytes_mut(slot, 0, OBS_BYTES)
    }

    fn affordance_mut(&mut self, slot: u32) -> &mut [u8] {
        self.bytes_mut(slot, OBS_BYTES, MAP_BYTES)
    }

    pub fn scalars(&self, slot: u32) -> &Scalars {
        &self.scalars[slot as usize]
    }

    pub fn scalars_mut(&mut self, slot: u32) -> &mut Scalars {
        &mut self.scalars[slot as usize]
    }

    /// The stored tuple as it arrived; `_pad` is not kept and comes back as 0.
    pub fn get(&self, slot: u32, key: StepKey, out: &mut ShortTuple) {
        let s = *self.scalars(slot);
        out.key = key;
        out.obs.copy_from_slice(self.obs(slot));
        out.affordance.copy_from_slice(self.affordance(slot));
        (out.action, out.flags, out.reward, out.intrinsic) = (s.action, s.flags, s.reward, s.intrinsic);
        (out.score, out.delta, out.g, out._pad) = (s.score, s.delta, s.g, 0);
    }

    pub fn in_use(&self) -> usize {
        self.in_use
    }

    /// Slots neither stored nor granted.
    #[cfg(test)]
    pub fn free(&self) -> usize {
        self.free.len() + if let Pixels::Shared { own_free, .. } = &self.pixels { own_free.iter().map(Vec::len).sum() } else { 0 }
    }

    /// The actor that wrote a shared slot last, if one did.
    #[cfg(test)]
    pub fn writer(&self, slot: u32) -> Option<u32> {
        match &self.pixels {
            Pixels::Shared { writer, .. } => Some(writer[slot as usize]).filter(|&w| w != NO_WRITER).map(u32::from),
            Pixels::Heap(_) => None,
        }
    }
}

/// A free shared slot goes to the list of the actor that wrote it last, or to the unwritten ones.
fn push_free(free: &mut Vec<u32>, own_free: &mut [Vec<u32>], writer: &[u16], slot: u32) {
    match writer[slot as usize] {
        NO_WRITER => free.push(slot),
        w => own_free[w as usize].push(slot),
    }
}

/// A free slot from the longest list of an actor other than `not`.
fn steal(own_free: &mut [Vec<u32>], not: usize) -> Option<u32> {
    let (_, list) = own_free.iter_mut().enumerate().filter(|(a, l)| *a != not && !l.is_empty()).max_by_key(|(_, l)| l.len())?;
    list.pop()
}
