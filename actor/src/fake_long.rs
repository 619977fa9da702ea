//! Test hook (`--fake-long-every K`, only without the annotator): a centre zoom of o_t every K steps,
//! resolved K/2 steps later or marked unresolved when the episode ends first. It drives the
//! long-term path of the transport and the learner without affordance maps.

use common::tuple::{flags, LabelPatch, LongTuple, StepKey, JUMP_ACTION, OBS_H, OBS_W};

pub struct FakeLong {
    every: u32,
    pending: Option<(StepKey, u32)>,
}

impl FakeLong {
    pub fn new(every: u32) -> Self {
        Self { every, pending: None }
    }
    pub fn attach_at(&mut self, step: u32) -> bool {
        self.every > 0 && self.pending.is_none() && step % self.every == self.every / 2
    }
    pub fn make_long(&mut self, key: StepKey, obs: &[u8], reward: f32) -> LongTuple {
        let mut t: LongTuple = bytemuck::Zeroable::zeroed();
        t.key = key;
        centre_zoom(obs, &mut t.obs);
        t.action = JUMP_ACTION;
        t.reward = reward;
        t.delta = 1000.0;
        self.pending = Some((key, key.step + (self.every / 2).max(1)));
        t
    }
    pub fn due_patch(&mut self, step: u32, is_last: bool) -> Option<LabelPatch> {
        let (key, due) = self.pending?;
        if step < due && !is_last {
            return None;
        }
        self.pending = None;
        let resolved = step >= due;
        Some(LabelPatch {
            key,
            delta: if resolved { (due - key.step) as f32 } else { 1000.0 },
            g: 0.0,
            flags: if resolved { flags::IS_CALCULATED } else { flags::UNRESOLVED },
            _pad: 0,
        })
    }
}

/// Crop the centre 50 % of a 64×64 RGB image and resize it back (nearest).
fn centre_zoom(src: &[u8], dst: &mut [u8]) {
    for y in 0..OBS_H {
        for x in 0..OBS_W {
            let (sy, sx) = (OBS_H / 4 + y / 2, OBS_W / 4 + x / 2);
            let (d, s) = ((y * OBS_W + x) * 3, (sy * OBS_W + sx) * 3);
            dst[d..d + 3].copy_from_slice(&src[s..s + 3]);
        }
    }
}
