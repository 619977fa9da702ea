//! One training batch as device tensors: B×T short-term steps plus the N long-term pairs that
//! ride inline on steps with `is_zoomed` (reference §3.2–3.3).

use anyhow::{ensure, Result};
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

/// A learnable toy world: a coloured 12×12 square on a dark background moves by actions 4–7
/// (left/right/up/down, 4 px); the reward is 1 when it is near the centre; the affordance map
/// is a blob on it; the long-term pair zooms onto the centred square, and Δ′ is the number of
/// moves the square needs to reach the centre, which is a function of the pre-jump frame.
#[derive(Clone, Debug)]
pub struct Synthetic {
    pub b: usize,
    pub t: usize,
    pub obs: Vec<u8>,
    pub map: Vec<u8>,
    pub action: Vec<i64>,
    pub reward: Vec<f32>,
    pub intrinsic: Vec<f32>,
    pub is_first: Vec<f32>,
    pub is_terminal: Vec<f32>,
    pub jump: Vec<f32>,
    pub long_idx: Vec<i64>,
    pub long_obs: Vec<u8>,
    pub long_map: Vec<u8>,
    pub long_reward: Vec<f32>,
    pub long_intrinsic: Vec<f32>,
    pub long_delta: Vec<f32>,
    pub long_g: Vec<f32>,
    pub long_calculated: Vec<f32>,
}

/// SplitMix64: a tiny deterministic generator, so the nets crate needs no rand dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

const SQ: i64 = 12;
const CENTRE: i64 = (OBS_W as i64 - SQ) / 2;
const MOVE: i64 = 4;

fn draw(obs: &mut [u8], map: &mut [u8], x: i64, y: i64, size: i64, colour: [u8; 3]) {
    for py in 0..H {
        for px in 0..W {
            let inside = px >= x && px < x + size && py >= y && py < y + size;
            let o = ((py * W + px) * 3) as usize;
            let c = if inside { colour } else { [20, 30, 40] };
            obs[o..o + 3].copy_from_slice(&c);
            let (cx, cy) = (x + size / 2, y + size / 2);
            let d2 = ((px - cx).pow(2) + (py - cy).pow(2)) as f32;
            map[(py * W + px) as usize] = (255.0 * (-d2 / (2.0 * (size as f32).powi(2))).exp()) as u8;
        }
    }
}

impl Synthetic {
    pub fn generate(b: usize, t: usize, n_long: usize, seed: u64) -> Self {
        let mut rng = Rng(seed ^ 0x5EED);
        let bt = b * t;
        let mut s = Synthetic {
            b,
            t,
            obs: vec![0; bt * OBS_BYTES],
            map: vec![0; bt * MAP_BYTES],
            action: vec![-1; bt],
            reward: vec![0.0; bt],
            intrinsic: vec![0.0; bt],
            is_first: vec![0.0; bt],
            is_terminal: vec![0.0; bt],
            jump: vec![0.0; bt],
            long_idx: Vec::new(),
            long_obs: vec![0; n_long * OBS_BYTES],
            long_map: vec![0; n_long * MAP_BYTES],
            long_reward: vec![0.0; n_long],
            long_intrinsic: vec![0.0; n_long],
            long_delta: vec![0.0; n_long],
            long_g: vec![0.0; n_long],
            long_calculated: vec![0.0; n_long],
        };
        let mut pos = vec![(0i64, 0i64); bt];
        let mut colours = vec![[0u8; 3]; b];
        for bi in 0..b {
            let colour = [rng.below(200) as u8 + 55, rng.below(200) as u8 + 55, rng.below(200) as u8 + 55];
            colours[bi] = colour;
            let (mut x, mut y) = (rng.below((W - SQ) as u64) as i64, rng.below((H - SQ) as u64) as i64);
            for ti in 0..t {
                let i = bi * t + ti;
                if ti == 0 {
                    s.is_first[i] = 1.0;
                } else {
                    let a = rng.below(12) as i64;
                    s.action[i] = a;
                    match a {
                        4 => x -= MOVE,
                        5 => x += MOVE,
                        6 => y -= MOVE,
                        7 => y += MOVE,
                        _ => {}
                    }
                    x = x.clamp(0, W - SQ);
                    y = y.clamp(0, H - SQ);
                }
                pos[i] = (x, y);
                draw(&mut s.obs[i * OBS_BYTES..(i + 1) * OBS_BYTES], &mut s.map[i * MAP_BYTES..(i + 1) * MAP_BYTES], x, y, SQ, colour);
                let dist = ((x - CENTRE).abs() + (y - CENTRE).abs()) as f32;
                s.reward[i] = if dist <= 8.0 { 1.0 } else { 0.0 };
                s.intrinsic[i] = 0.1 * (1.0 - dist / 104.0);
                s.jump[i] = if dist > 24.0 { 1.0 } else { 0.0 };
            }
        }
        for n in 0..n_long {
            let i = rng.below(bt as u64) as usize;
            s.long_idx.extend([(i / t) as i64, (i % t) as i64]);
            let (x, y) = pos[i];
            // The zoomed view: the square, twice as large, at the centre.
            draw(&mut s.long_obs[n * OBS_BYTES..(n + 1) * OBS_BYTES], &mut s.long_map[n * MAP_BYTES..(n + 1) * MAP_BYTES], CENTRE - SQ / 2, CENTRE - SQ / 2, 2 * SQ, colours[i / t]);
            let moves = (((x - CENTRE).abs() + (y - CENTRE).abs()) as f32 / MOVE as f32).ceil();
            s.long_delta[n] = moves.max(1.0);
            s.long_g[n] = 1.0;
            s.long_reward[n] = s.reward[i];
            s.long_intrinsic[n] = 0.1;
            s.long_calculated[n] = if rng.below(8) == 0 { 0.0 } else { 1.0 };
        }
        s
    }

    pub fn slices(&self) -> BatchSlices<'_> {
        BatchSlices {
            b: self.b,
            t: self.t,
            obs: &self.obs,
            map: &self.map,
            action: &self.action,
            reward: &self.reward,
            intrinsic: &self.intrinsic,
            is_first: &self.is_first,
            is_terminal: &self.is_terminal,
            jump: &self.jump,
            long_idx: &self.long_idx,
            long_obs: &self.long_obs,
            long_map: &self.long_map,
            long_reward: &self.long_reward,
            long_intrinsic: &self.long_intrinsic,
            long_delta: &self.long_delta,
            long_g: &self.long_g,
            long_calculated: &self.long_calculated,
        }
    }

    pub fn to_batch(&self, device: Device) -> TrainBatch {
        TrainBatch::from_slices(&self.slices(), device).expect("synthetic batch is consistent")
    }
}
