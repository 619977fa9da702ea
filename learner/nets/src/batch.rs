//! One training batch as device tensors: B×T short-term steps plus the N long-term pairs that
//! ride inline on steps with `is_zoomed` (reference §3.2–3.3).

use anyhow::{ensure, Result};
use crate::toy::Synthetic;
use common::tuple::{MAP_BYTES, OBS_BYTES, OBS_H, OBS_W};
use tch::{Device, Tensor};

#[derive(Debug)]
pub struct TrainBatch {
    /// u8 [B,T,64,64,3]
    pub obs: Tensor,
    /// u8 [B,T,64,64]
    pub map: Tensor,
    /// i64 [B,T]: a_{t−1}; −1 (NO_ACTION) → zero vector.
    pub action: Tensor,
    /// f32 [B,T] each.
    pub reward: Tensor,
    pub intrinsic: Tensor,
    pub is_first: Tensor,
    pub is_terminal: Tensor,
    pub jump: Tensor,
    /// i64 [N,2]: (b, t) of the step each long-term pair starts from.
    pub long_idx: Tensor,
    /// u8 [N,64,64,3] / [N,64,64]
    pub long_obs: Tensor,
    pub long_map: Tensor,
    /// f32 [N] each.
    pub long_reward: Tensor,
    pub long_intrinsic: Tensor,
    pub long_delta: Tensor,
    pub long_g: Tensor,
    pub long_calculated: Tensor,
}

/// The batch as flat host slices, row-major, in the shapes of [`TrainBatch`].
#[derive(Clone, Copy, Debug)]
pub struct BatchSlices<'a> {
    pub b: usize,
    pub t: usize,
    pub obs: &'a [u8],
    pub map: &'a [u8],
    pub action: &'a [i64],
    pub reward: &'a [f32],
    pub intrinsic: &'a [f32],
    pub is_first: &'a [f32],
    pub is_terminal: &'a [f32],
    pub jump: &'a [f32],
    /// (b, t) pairs, 2·N values.
    pub long_idx: &'a [i64],
    pub long_obs: &'a [u8],
    pub long_map: &'a [u8],
    pub long_reward: &'a [f32],
    pub long_intrinsic: &'a [f32],
    pub long_delta: &'a [f32],
    pub long_g: &'a [f32],
    pub long_calculated: &'a [f32],
}

const H: i64 = OBS_H as i64;
const W: i64 = OBS_W as i64;

impl TrainBatch {
    pub fn b(&self) -> i64 {
        self.action.size()[0]
    }
    pub fn t(&self) -> i64 {
        self.action.size()[1]
    }
    pub fn n_long(&self) -> i64 {
        self.long_idx.size()[0]
    }

    pub fn from_slices(s: &BatchSlices, device: Device) -> Result<Self> {
        let (b, t) = (s.b as i64, s.t as i64);
        let bt = s.b * s.t;
        let n = s.long_idx.len() / 2;
        ensure!(s.long_idx.len() == 2 * n, "long_idx must hold (b, t) pairs");
        ensure!(s.obs.len() == bt * OBS_BYTES, "obs: {} bytes, expected {}", s.obs.len(), bt * OBS_BYTES);
        ensure!(s.map.len() == bt * MAP_BYTES, "map: {} bytes, expected {}", s.map.len(), bt * MAP_BYTES);
        for (name, v) in [("reward", s.reward), ("intrinsic", s.intrinsic), ("is_first", s.is_first), ("is_terminal", s.is_terminal), ("jump", s.jump)] {
            ensure!(v.len() == bt, "{name}: {} values, expected {bt}", v.len());
        }
        ensure!(s.action.len() == bt, "action: {} values, expected {bt}", s.action.len());
        ensure!(s.long_obs.len() == n * OBS_BYTES && s.long_map.len() == n * MAP_BYTES, "long obs/map sizes");
        for (name, v) in [("long_reward", s.long_reward), ("long_intrinsic", s.long_intrinsic), ("long_delta", s.long_delta), ("long_g", s.long_g), ("long_calculated", s.long_calculated)] {
            ensure!(v.len() == n, "{name}: {} values, expected {n}", v.len());
        }
        for p in s.long_idx.chunks(2) {
            ensure!((0..b).contains(&p[0]) && (0..t).contains(&p[1]), "long_idx ({}, {}) outside {b}×{t}", p[0], p[1]);
        }
        let f = |v: &[f32], shape: &[i64]| Tensor::from_slice(v).reshape(shape).to_device(device);
        let n = n as i64;
        Ok(Self {
            obs: Tensor::from_slice(s.obs).reshape([b, t, H, W, 3]).to_device(device),
            map: Tensor::from_slice(s.map).reshape([b, t, H, W]).to_device(device),
            action: Tensor::from_slice(s.action).reshape([b, t]).to_device(device),
            reward: f(s.reward, &[b, t]),
            intrinsic: f(s.intrinsic, &[b, t]),
            is_first: f(s.is_first, &[b, t]),
            is_terminal: f(s.is_terminal, &[b, t]),
            jump: f(s.jump, &[b, t]),
            long_idx: Tensor::from_slice(s.long_idx).reshape([n, 2]).to_device(device),
            long_obs: Tensor::from_slice(s.long_obs).reshape([n, H, W, 3]).to_device(device),
            long_map: Tensor::from_slice(s.long_map).reshape([n, H, W]).to_device(device),
            long_reward: f(s.long_reward, &[n]),
            long_intrinsic: f(s.long_intrinsic, &[n]),
            long_delta: f(s.long_delta, &[n]),
            long_g: f(s.long_g, &[n]),
            long_calculated: f(s.long_calculated, &[n]),
        })
    }

    /// Structured synthetic data for tests and benches (see [`Synthetic`]).
    pub fn synthetic(b: usize, t: usize, n_long: usize, seed: u64) -> Self {
        Synthetic::generate(b, t, n_long, seed).to_batch(Device::Cpu)
    }

    pub fn to_device(&self, device: Device) -> Self {
        let d = |x: &Tensor| x.to_device(device);
        Self {
            obs: d(&self.obs),
            map: d(&self.map),
            action: d(&self.action),
            reward: d(&self.reward),
            intrinsic: d(&self.intrinsic),
            is_first: d(&self.is_first),
            is_terminal: d(&self.is_terminal),
            jump: d(&self.jump),
            long_idx: d(&self.long_idx),
            long_obs: d(&self.long_obs),
            long_map: d(&self.long_map),
            long_reward: d(&self.long_reward),
            long_intrinsic: d(&self.long_intrinsic),
            long_delta: d(&self.long_delta),
            long_g: d(&self.long_g),
            long_calculated: d(&self.long_calculated),
        }
    }
}
