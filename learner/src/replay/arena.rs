//! Fixed-size slots for tuples, in blocks that never move once allocated: a tuple is copied
//! once, from the shared-memory body into its slot, and never again while it is stored.
//!
//! That copy goes to a slot last written a whole replay ago, long out of every cache. A plain
//! copy first reads each destination line from memory (read-for-ownership) only to overwrite
//! it, so it moves twice the bytes; [`stream_copy`] writes around the cache instead, which made
//! the copy of a short tuple 2–2.4× faster on the development machine (see
//! docs/transport.md, "Benchmark").

use common::service::{SlotPool, SLOT_BYTES};
pub use common::tuple::Scalars;
use common::tuple::{checksum, ShortTuple, SlotNote, StepKey, MAP_BYTES, OBS_BYTES};
use std::collections::VecDeque;

/// Marks "no slot", e.g. a step without a long-term tuple.
pub const NONE: u32 = u32::MAX;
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

const LINE: usize = 64;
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

/// `dst.copy_from_slice(src)` with non-temporal stores where the target has them: whole 64-byte
/// lines with AVX-512 (measured the fastest, ~1.4–2× a 16-byte SSE2 streaming loop), else SSE2,
/// which every x86-64 has. The fence at the end orders the stores before whatever follows, e.g.
/// the release of the replay lock that lets the trainer read the slot.
fn stream_copy(dst: &mut [u8], src: &[u8]) {
    assert_eq!(dst.len(), src.len(), "stream_copy of unequal lengths");
    #[cfg(target_arch = "x86_64")]
    {
        let head = dst.as_ptr().align_offset(LINE).min(dst.len());
        let (d_head, d_rest) = dst.split_at_mut(head);
        let (s_head, s_rest) = src.split_at(head);
        d_head.copy_from_slice(s_head);
        let body = d_rest.len() / LINE * LINE;
        let (d_body, d_tail) = d_rest.split_at_mut(body);
        let (s_body, s_tail) = s_rest.split_at(body);
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: AVX-512F is present (checked above).
            unsafe { x86::stream_lines_avx512(d_body, s_body) };
        } else {
            x86::stream_lines_sse2(d_body, s_body);
        }
        d_tail.copy_from_slice(s_tail);
        // SAFETY: a plain store fence (SSE, part of x86-64).
        unsafe { std::arch::x86_64::_mm_sfence() };
    }
    #[cfg(not(target_arch = "x86_64"))]
    dst.copy_from_slice(src);
}

/// The streaming loops of [`stream_copy`]: `d` starts on a 64-byte line and both slices are a
/// whole number of lines long (the caller splits off the rest).
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::LINE;
    use std::arch::x86_64::*;

    /// # Safety
    /// The CPU must support AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn stream_lines_avx512(d: &mut [u8], s: &[u8]) {
        for (d, s) in d.chunks_exact_mut(LINE).zip(s.chunks_exact(LINE)) {
            // SAFETY: `d` is one 64-aligned line, `s` 64 readable bytes, loaded unaligned.
            unsafe { _mm512_stream_si512(d.as_mut_ptr() as *mut __m512i, _mm512_loadu_si512(s.as_ptr() as *const __m512i)) };
        }
    }

    pub fn stream_lines_sse2(d: &mut [u8], s: &[u8]) {
        for (d, s) in d.chunks_exact_mut(16).zip(s.chunks_exact(16)) {
            // SAFETY: SSE2 is part of x86-64; `d` is 16 bytes at a 16-aligned address (lines are
            // 64-aligned), `s` 16 readable bytes, loaded unaligned.
            unsafe { _mm_stream_si128(d.as_mut_ptr() as *mut __m128i, _mm_loadu_si128(s.as_ptr() as *const __m128i)) };
        }
    }
}

/// Where the pixels live: blocks of this process's memory, or the learner's shared slots that
/// actors write into (service::slots), with the order each actor was granted slots in.
enum Pixels {
    Heap(Vec<Block>),
    Shared { pool: SlotPool, granted: Vec<VecDeque<u32>> },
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
        // Lowest slots first, so the pages in use stay together.
        Self { pixels: Pixels::Shared { pool, granted }, scalars: vec![Scalars::default(); n], free: (0..n as u32).rev().collect(), in_use: 0 }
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
        stream_copy(self.obs_mut(slot), &t.obs);
        stream_copy(self.affordance_mut(slot), &t.affordance);
        self.scalars[slot as usize] = Scalars::of(t);
        Ok(slot)
    }

    /// Keeps the slot an actor wrote and announced with `note`, once its pixels check out. Slots
    /// granted to `actor` before it were taken by a dead incarnation and never announced: freed.
    pub fn adopt(&mut self, actor: u32, note: &SlotNote) -> Result<u32, SlotError> {
        let Pixels::Shared { pool, granted } = &mut self.pixels else { return Err(SlotError::NoSharedSlots) };
        if note.generation != pool.generation() {
            return Err(SlotError::Generation { got: note.generation, want: pool.generation() });
        }
        let slot = note.slot;
        let queue = granted.get_mut(actor as usize).ok_or(SlotError::NotGranted { actor, slot })?;
        let at = queue.iter().position(|&s| s == slot).ok_or(SlotError::NotGranted { actor, slot })?;
        self.free.extend(queue.drain(..at));
        queue.pop_front();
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
        let Pixels::Shared { pool, granted } = &mut self.pixels else { return 0 };
        let mut n = 0;
        for (actor, queue) in granted.iter_mut().enumerate() {
            for _ in 0..pool.room(actor) {
                let Some(slot) = self.free.pop() else { return n };
                pool.give(actor, slot);
                queue.push_back(slot);
                n += 1;
            }
        }
        n
    }

    pub fn release(&mut self, slot: u32) {
        self.in_use -= 1;
        self.free.push(slot);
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
        self.free.len()
    }
}

#[cfg(test)]
mod tests {
    use super::{stream_copy, LINE};

    #[test]
    fn stream_copy_equals_a_plain_copy_at_any_alignment() {
        let src: Vec<u8> = (0..300u32).map(|i| (i * 7 + 3) as u8).collect();
        for len in [0, 1, 15, 16, 17, 63, 64, 65, 200, 2 * LINE + 5] {
            for s_off in 0..17 {
                for d_off in 0..17 {
                    let mut dst = vec![0xAAu8; 300];
                    stream_copy(&mut dst[d_off..d_off + len], &src[s_off..s_off + len]);
                    assert_eq!(&dst[d_off..d_off + len], &src[s_off..s_off + len], "len {len} src+{s_off} dst+{d_off}");
                    assert!(dst[..d_off].iter().chain(&dst[d_off + len..]).all(|&b| b == 0xAA), "wrote outside the slot");
                }
            }
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod x86_tests {
    use super::{x86, Lines, LINE};

    /// The SSE2 loop is the fallback on CPUs without AVX-512, so test it wherever it runs.
    #[test]
    fn sse2_loop_copies_whole_lines() {
        let src: Vec<u8> = (0..3 * LINE + 1).map(|i| (i * 13 + 1) as u8).collect();
        let mut dst = Lines::zeroed(3 * LINE);
        x86::stream_lines_sse2(dst.slot_mut(0, 3 * LINE), &src[1..]);
        assert_eq!(dst.slot(0, 3 * LINE), &src[1..]);
    }
}
