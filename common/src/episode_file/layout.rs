//! [`ShortTuple`] and [`LongTuple`] have the same fields in the same order, so code that handles
//! one handles the other through these views instead of being written twice. The offsets are
//! checked at compile time, so a change to either type that breaks the views does not build.

use std::mem::{offset_of, size_of};

use crate::tuple::{LongTuple, ShortTuple};

macro_rules! same_offset {
    ($($f:ident),*) => { $(const _: () = assert!(offset_of!(ShortTuple, $f) == offset_of!(LongTuple, $f));)* };
}
same_offset!(key, obs, affordance, action, flags, reward, intrinsic, score, delta, g, _pad);
const _: () = assert!(size_of::<ShortTuple>() == size_of::<LongTuple>());

/// A long-term tuple seen through the fields it shares with a short one.
pub fn long_as_short(t: &LongTuple) -> &ShortTuple {
    bytemuck::cast_ref(t)
}

pub fn long_as_short_mut(t: &mut LongTuple) -> &mut ShortTuple {
    bytemuck::cast_mut(t)
}
