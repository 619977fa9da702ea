//! Fixed-size slots for tuples, in blocks that never move once allocated: a tuple is copied
//! once, from the shared-memory body into its slot, and never again while it is stored.
//!
//! That copy goes to a slot last written a whole replay ago, long out of every cache. A plain
//! copy first reads each destination line from memory (read-for-ownership) only to overwrite
//! it, so it moves twice the bytes; [`stream_copy`] writes around the cache instead, which made
//! the copy of a short tuple 2–2.4× faster on the development machine (see
//! docs/transport.md, "Benchmark").

use common::tuple::{ShortTuple, StepKey, MAP_BYTES, OBS_BYTES};

/// Marks "no slot", e.g. a step without a long-term tuple.
pub const NONE: u32 = u32::MAX;
/// Slots per block: 16 MiB of pixels, allocated zeroed so untouched pages cost nothing.
const BLOCK: usize = 1024;

/// The scalars of a tuple, kept together because the sampler reads them together.
#[derive(Clone, Copy, Default)]
pub struct Scalars {
    pub action: u32,
    pub flags: u32,
    pub reward: f32,
    pub intrinsic: f32,
    pub score: f32,
    pub delta: f32,
    pub g: f32,
}

impl Scalars {
    fn of(t: &ShortTuple) -> Self {
        let ShortTuple { action, flags, reward, intrinsic, score, delta, g, .. } = *t;
        Self { action, flags, reward, intrinsic, score, delta, g }
    }
}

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
    scalars: Box<[Scalars]>,
}

impl Block {
    fn new() -> Self {
        Self {
            obs: Lines::zeroed(BLOCK * OBS_BYTES),
            affordance: Lines::zeroed(BLOCK * MAP_BYTES),
            scalars: vec![Scalars::default(); BLOCK].into_boxed_slice(),
        }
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

/// Struct-of-arrays storage of tuples without their keys (the owning episode knows them).
/// Long-term tuples are stored in an arena of their own through their short-tuple view.
#[derive(Default)]
pub struct Arena {
    blocks: Vec<Block>,
    free: Vec<u32>,
    in_use: usize,
}

fn split(slot: u32) -> (usize, usize) {
    (slot as usize / BLOCK, slot as usize % BLOCK)
}

impl Arena {
    /// Copies `t` into a free slot and returns it.
    pub fn put(&mut self, t: &ShortTuple) -> u32 {
        let slot = self.free.pop().unwrap_or_else(|| {
            let next = (self.blocks.len() * BLOCK) as u32;
            self.blocks.push(Block::new());
            self.free.extend((next + 1..next + BLOCK as u32).rev());
            next
        });
        self.in_use += 1;
        let (b, i) = split(slot);
        let block = &mut self.blocks[b];
        stream_copy(block.obs.slot_mut(i, OBS_BYTES), &t.obs);
        stream_copy(block.affordance.slot_mut(i, MAP_BYTES), &t.affordance);
        block.scalars[i] = Scalars::of(t);
        slot
    }

    pub fn release(&mut self, slot: u32) {
        self.in_use -= 1;
        self.free.push(slot);
    }

    pub fn obs(&self, slot: u32) -> &[u8] {
        let (b, i) = split(slot);
        self.blocks[b].obs.slot(i, OBS_BYTES)
    }

    pub fn affordance(&self, slot: u32) -> &[u8] {
        let (b, i) = split(slot);
        self.blocks[b].affordance.slot(i, MAP_BYTES)
    }

    pub fn scalars(&self, slot: u32) -> &Scalars {
        let (b, i) = split(slot);
        &self.blocks[b].scalars[i]
    }

    pub fn scalars_mut(&mut self, slot: u32) -> &mut Scalars {
        let (b, i) = split(slot);
        &mut self.blocks[b].scalars[i]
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
