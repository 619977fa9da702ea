//! Fixed-size slots for tuples, in blocks that never move once allocated: a tuple is copied
//! once, from the shared-memory body into its slot, and never again while it is stored.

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

struct Block {
    obs: Box<[u8]>,
    affordance: Box<[u8]>,
    scalars: Box<[Scalars]>,
}

impl Block {
    fn new() -> Self {
        Self {
            obs: vec![0; BLOCK * OBS_BYTES].into_boxed_slice(),
            affordance: vec![0; BLOCK * MAP_BYTES].into_boxed_slice(),
            scalars: vec![Scalars::default(); BLOCK].into_boxed_slice(),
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
        block.obs[i * OBS_BYTES..][..OBS_BYTES].copy_from_slice(&t.obs);
        block.affordance[i * MAP_BYTES..][..MAP_BYTES].copy_from_slice(&t.affordance);
        block.scalars[i] = Scalars::of(t);
        slot
    }

    pub fn release(&mut self, slot: u32) {
        self.in_use -= 1;
        self.free.push(slot);
    }

    pub fn obs(&self, slot: u32) -> &[u8] {
        let (b, i) = split(slot);
        &self.blocks[b].obs[i * OBS_BYTES..][..OBS_BYTES]
    }

    pub fn affordance(&self, slot: u32) -> &[u8] {
        let (b, i) = split(slot);
        &self.blocks[b].affordance[i * MAP_BYTES..][..MAP_BYTES]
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
