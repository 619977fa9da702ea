//! The tuples of the paper as fixed-size, `#[repr(C)]`, padding-free types that live directly in
//! shared memory. Normally the actor writes a tuple's pixels into a replay slot of the learner and
//! sends a [`SlotNote`] with the rest (service::slots); a tuple can also travel whole, written in
//! place in a loaned iceoryx2 sample and copied once into the replay on arrival.
//!
//! - [`ShortTuple`] is D_t = (o_t, a_t, M_t, r_t, c_t, j_t, Δ_t, G_t) (paper §3.3, reference §3.2);
//! - [`LongTuple`] is D′_{t+1} = (o′, a′, M′, r′, c′, j′, Δ′, G′), attached to step t (reference §3.3);
//! - [`LabelPatch`] carries Δ′/G′ once the actor's look-ahead resolves them, to be written into the
//!   already-sent step t (the reference writes them into past steps in place, §3.5).
//!
//! All three travel on one service, in order, so a patch never overtakes the step it patches.

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

pub const OBS_H: usize = 64;
pub const OBS_W: usize = 64;
/// o_t: 64×64×3 RGB, row-major, u8.
pub const OBS_BYTES: usize = OBS_H * OBS_W * 3;
/// M_t: 64×64 affordance map quantised to u8 (×255), as the reference stores it.
pub const MAP_BYTES: usize = OBS_H * OBS_W;
/// Number of environment actions (reference §6).
pub const NUM_ACTIONS: u32 = 12;
/// a′ of every long-term tuple: the 13th "jump" slot of the world model's action input.
pub const JUMP_ACTION: u32 = NUM_ACTIONS;
/// a_t of the first step of an episode (no action led to it; the reference stores zeros).
pub const NO_ACTION: u32 = u32::MAX;

/// Which body a message carries.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TupleKind {
    Short = 1,
    Long = 2,
    Patch = 3,
    /// A short tuple whose pixels lie in a learner slot ([`SlotNote`]).
    ShortInSlot = 4,
    /// A long tuple whose pixels lie in a learner slot ([`SlotNote`]).
    LongInSlot = 5,
}

impl TupleKind {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::Short),
            2 => Some(Self::Long),
            3 => Some(Self::Patch),
            4 => Some(Self::ShortInSlot),
            5 => Some(Self::LongInSlot),
            _ => None,
        }
    }
    /// Size of the body in bytes.
    pub fn body_len(self) -> usize {
        match self {
            Self::Short => std::mem::size_of::<ShortTuple>(),
            Self::Long => std::mem::size_of::<LongTuple>(),
            Self::Patch => std::mem::size_of::<LabelPatch>(),
            Self::ShortInSlot | Self::LongInSlot => std::mem::size_of::<SlotNote>(),
        }
    }
}

/// Identifies one real environment step: actor, episode (unique across actor restarts) and step.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Pod, Zeroable)]
pub struct StepKey {
    pub episode: u64,
    pub actor: u32,
    pub step: u32,
}

/// Per-step boolean flags, one bit each.
pub mod flags {
    pub const IS_FIRST: u32 = 1 << 0;
    pub const IS_LAST: u32 = 1 << 1;
    /// Death: c_t = 0. Success and time-outs end an episode without it (reference §3.1).
    pub const IS_TERMINAL: u32 = 1 << 2;
    /// j_t: the jump-predictor label of this step.
    pub const JUMP: u32 = 1 << 3;
    /// A long-term tuple is attached to this step (reference `is_zoomed`).
    pub const IS_ZOOMED: u32 = 1 << 4;
    /// Δ′/G′ of the attached long-term tuple are known (reference `is_calculated`).
    pub const IS_CALCULATED: u32 = 1 << 5;
    /// The pair never resolved (episode ended first): the learner masks Δ′/G′.
    pub const UNRESOLVED: u32 = 1 << 6;
    /// Episode success was reached at this step.
    pub const SUCCESS: u32 = 1 << 7;
}

/// D_t, one real step.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct ShortTuple {
    pub key: StepKey,
    /// o_t
    pub obs: [u8; OBS_BYTES],
    /// M_t
    pub affordance: [u8; MAP_BYTES],
    /// a_t: the action that led to o_t ([`NO_ACTION`] on the first step).
    pub action: u32,
    /// Bits of [`flags`]; c_t = 1 − IS_TERMINAL, j_t = JUMP.
    pub flags: u32,
    /// r_t of the environment (sparse task reward).
    pub reward: f32,
    /// The shaping reward of the step: the clip stand-in plus α·the affordance reward.
    pub intrinsic: f32,
    /// The ungated score of o_t that pending long-term pairs are compared with (reference `score`).
    pub score: f32,
    /// Δ_t: always 1 for a short step.
    pub delta: f32,
    /// G_t: for a short step the step's own reward.
    pub g: f32,
    pub _pad: u32,
}

/// D′_{t+1}, the long-term (jumpy) transition made by zooming into o_t.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct LongTuple {
    /// The real step t this tuple starts from.
    pub key: StepKey,
    /// o′_{t+1}
    pub obs: [u8; OBS_BYTES],
    /// M′_{t+1}
    pub affordance: [u8; MAP_BYTES],
    /// a′: always [`JUMP_ACTION`].
    pub action: u32,
    /// Bits of [`flags`]: IS_TERMINAL is c′, JUMP is j′ (0 for post-jump states in the reference).
    pub flags: u32,
    /// r′ (reference `reward_on_zoomed`: the env reward of step t).
    pub reward: f32,
    /// intrinsic reward of o′ (reference `intrinsic_on_zoomed`).
    pub intrinsic: f32,
    /// The score of o′ that later real steps must reach to resolve the pair (`score_on_zoomed`).
    pub score: f32,
    /// Δ′: set by a later [`LabelPatch`]; max steps until then.
    pub delta: f32,
    /// G′: set by a later [`LabelPatch`]; 0 until then.
    pub g: f32,
    pub _pad: u32,
}

/// Δ′/G′ of the long-term tuple attached to `key`, resolved by the actor's look-ahead.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct LabelPatch {
    pub key: StepKey,
    pub delta: f32,
    pub g: f32,
    /// IS_CALCULATED, or UNRESOLVED when the episode ended first.
    pub flags: u32,
    pub _pad: u32,
}

/// A tuple's scalars, all but its key and pixels: what a [`SlotNote`] carries and what the replay
/// keeps beside each slot.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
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
    /// Those of `t` (a short tuple, or a long one through its short view).
    pub fn of(t: &ShortTuple) -> Self {
        let ShortTuple { action, flags, reward, intrinsic, score, delta, g, .. } = *t;
        Self { action, flags, reward, intrinsic, score, delta, g }
    }
}

/// A short or long tuple without its pixels, which the actor wrote into a replay slot the learner
/// granted it (service::slots): the scalars, the slot and the CRC-32 of the slot's bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct SlotNote {
    pub key: StepKey,
    /// The learner start whose slots these are ([`crate::service::ArenaInfo::generation`]).
    pub generation: u64,
    pub slot: u32,
    /// CRC-32 of the slot: o_t then M_t.
    pub pixels_crc: u32,
    pub scalars: Scalars,
    pub _pad: u32,
}

impl SlotNote {
    /// The note of `t` (a short tuple, or a long one through its short view) in `slot`.
    pub fn of(t: &ShortTuple, generation: u64, slot: u32, pixels_crc: u32) -> Self {
        Self { key: t.key, generation, slot, pixels_crc, scalars: Scalars::of(t), _pad: 0 }
    }
}

/// The iceoryx2 user header of every tuple message.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, ZeroCopySend)]
#[type_name("lsi::TupleHeader")]
pub struct TupleHeader {
    /// A [`TupleKind`] as u32.
    pub kind: u32,
    pub actor: u32,
    /// Per-actor-incarnation message counter, from 0: gaps and duplicates are visible at once.
    pub seq: u64,
    /// Identifies one run of an actor process, so a restarted actor's `seq` starting again at 0 is
    /// not taken for duplicates.
    pub incarnation: u64,
    /// CRC-32 of the body bytes.
    pub checksum: u32,
    pub body_len: u32,
}

/// CRC-32 of a body; cheap next to the copy of the body itself.
pub fn checksum(body: &[u8]) -> u32 {
    crc32fast::hash(body)
}

/// A body type that may travel in a tuple message.
pub trait Body: Pod {
    const KIND: TupleKind;
    fn key(&self) -> StepKey;
}

impl Body for ShortTuple {
    const KIND: TupleKind = TupleKind::Short;
    fn key(&self) -> StepKey {
        self.key
    }
}
impl Body for LongTuple {
    const KIND: TupleKind = TupleKind::Long;
    fn key(&self) -> StepKey {
        self.key
    }
}
impl Body for LabelPatch {
    const KIND: TupleKind = TupleKind::Patch;
    fn key(&self) -> StepKey {
        self.key
    }
}

/// Words (u64) of the largest body: the slice length every tuple publisher reserves.
pub const MAX_BODY_WORDS: usize = {
    let s = std::mem::size_of::<ShortTuple>();
    let l = std::mem::size_of::<LongTuple>();
    let m = if s > l { s } else { l };
    m.div_ceil(8)
};

impl ShortTuple {
    pub fn is_first(&self) -> bool {
        self.flags & flags::IS_FIRST != 0
    }
    pub fn is_last(&self) -> bool {
        self.flags & flags::IS_LAST != 0
    }
}

/// A body decoded from a received message, borrowed from shared memory.
pub enum Received<'a> {
    Short(&'a ShortTuple),
    Long(&'a LongTuple),
    Patch(&'a LabelPatch),
    ShortInSlot(&'a SlotNote),
    LongInSlot(&'a SlotNote),
}

/// Why a received message was rejected; the learner counts these and never crashes on them.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum DecodeError {
    #[error("unknown tuple kind {0}")]
    UnknownKind(u32),
    #[error("body of {got} bytes where a {kind:?} needs {want}")]
    BadLength { kind: TupleKind, got: usize, want: usize },
    #[error("checksum mismatch for {kind:?} from actor {actor} seq {seq}")]
    Checksum { kind: TupleKind, actor: u32, seq: u64 },
}

/// Interpret a message body (in place) according to its header.
pub fn decode<'a>(header: &TupleHeader, body: &'a [u8], verify: bool) -> Result<Received<'a>, DecodeError> {
    let kind = TupleKind::from_u32(header.kind).ok_or(DecodeError::UnknownKind(header.kind))?;
    let want = kind.body_len();
    if (header.body_len as usize) != want || body.len() < want {
        return Err(DecodeError::BadLength { kind, got: header.body_len as usize, want });
    }
    let body = &body[..want];
    if verify && checksum(body) != header.checksum {
        return Err(DecodeError::Checksum { kind, actor: header.actor, seq: header.seq });
    }
    // Bodies are u64-aligned slices, so the cast cannot fail on alignment.
    Ok(match kind {
        TupleKind::Short => Received::Short(bytemuck::from_bytes(body)),
        TupleKind::Long => Received::Long(bytemuck::from_bytes(body)),
        TupleKind::Patch => Received::Patch(bytemuck::from_bytes(body)),
        TupleKind::ShortInSlot => Received::ShortInSlot(bytemuck::from_bytes(body)),
        TupleKind::LongInSlot => Received::LongInSlot(bytemuck::from_bytes(body)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_multiples_of_eight_and_padding_free() {
        // Pod derive already proves there is no padding; alignment to 8 keeps bodies castable.
        assert_eq!(std::mem::size_of::<ShortTuple>() % 8, 0);
        assert_eq!(std::mem::size_of::<LongTuple>() % 8, 0);
        assert_eq!(std::mem::size_of::<LabelPatch>() % 8, 0);
        assert!(MAX_BODY_WORDS * 8 >= std::mem::size_of::<ShortTuple>());
    }

    #[test]
    fn decode_rejects_bad_input() {
        let body = bytemuck::bytes_of(&LabelPatch::default()).to_vec();
        let mut h = TupleHeader { kind: 3, body_len: body.len() as u32, checksum: checksum(&body), ..Default::default() };
        assert!(matches!(decode(&h, &body, true), Ok(Received::Patch(_))));
        h.kind = 9;
        assert_eq!(decode(&h, &body, true).err(), Some(DecodeError::UnknownKind(9)));
        h.kind = 1;
        assert!(matches!(decode(&h, &body, true), Err(DecodeError::BadLength { .. })));
        h.kind = 3;
        h.checksum ^= 1;
        assert!(matches!(decode(&h, &body, true), Err(DecodeError::Checksum { .. })));
    }
}
