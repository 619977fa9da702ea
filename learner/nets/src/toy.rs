//! A learnable toy world for tests and benches, small enough to train on in seconds: a coloured
//! 12×12 square on a dark background moves by actions 4–7 (left/right/up/down, 4 px), and the
//! reward is 1 while it is near the centre. [`SquareWorld`] steps it closed-loop (an agent acts
//! in it); [`Synthetic`] is a batch of it under a uniform random policy, with long-term pairs.

use crate::batch::{BatchSlices, TrainBatch};
use common::tuple::{MAP_BYTES, OBS_BYTES, OBS_H, OBS_W};
use tch::Device;

const H: i64 = OBS_H as i64;
const W: i64 = OBS_W as i64;
const SQ: i64 = 12;
const CENTRE: i64 = (W - SQ) / 2;
const MOVE: i64 = 4;
/// Manhattan distance (px) from the centre within which the reward is paid.
const NEAR: i64 = 8;

/// SplitMix64: a tiny deterministic generator, so the nets crate needs no rand dependency.
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn draw(obs: &mut [u8], map: &mut [u8], x: i64, y: i64, size: i64, colour: [u8; 3]) {
    for py in 0..H {
        for px in 0..W {
            let inside = px >= x && px < x + size && py >= y && py < y + size;
            let o = ((py * W + px) * 3) as usize;
            let c = if inside { colour } else { [20, 30, 40] };
            obs[o..o + 3].copy_from_slice(&c);
            let (cx, cy) = (x + size / 2, y + size / 2);
            let d2 = ((px - cx).pow(2) + (py - cy).pow(2)) as f32;
            map[(py * W + px) as usize] =
                (255.0 * (-d2 / (2.0 * (size as f32).powi(2))).exp()) as u8;
        }
    }
}

/// One episode of the square world. No step is terminal; episodes end by a time limit.
#[derive(Clone, Debug)]
pub struct SquareWorld {
    x: i64,
    y: i64,
    colour: [u8; 3],
}

impl SquareWorld {
    /// A random colour and start position.
    pub fn reset(rng: &mut Rng) -> Self {
        let colour = [
            rng.below(200) as u8 + 55,
            rng.below(200) as u8 + 55,
            rng.below(200) as u8 + 55,
        ];
        let (x, y) = (
            rng.below((W - SQ) as u64) as i64,
            rng.below((H - SQ) as u64) as i64,
        );
        Self { x, y, colour }
    }

    pub fn step(&mut self, action: i64) {
        match action {
            4 => self.x -= MOVE,
            5 => self.x += MOVE,
            6 => self.y -= MOVE,
            7 => self.y += MOVE,
            _ => {}
        }
        self.x = self.x.clamp(0, W - SQ);
        self.y = self.y.clamp(0, H - SQ);
    }

    pub fn position(&self) -> (i64, i64) {
        (self.x, self.y)
    }

    /// Manhattan distance of the square from the centre, px.
    pub fn distance(&self) -> i64 {
        (self.x - CENTRE).abs() + (self.y - CENTRE).abs()
    }

    /// The reward of being where the square is now.
    pub fn reward(&self) -> f32 {
        if self.distance() <= NEAR {
            1.0
        } else {
            0.0
        }
    }

    /// A small shaping signal in [0, 0.1], standing in for the affordance reward.
    pub fn intrinsic(&self) -> f32 {
        0.1 * (1.0 - self.distance() as f32 / 104.0)
    }

    /// Renders the frame (`OBS_BYTES`) and the affordance map (`MAP_BYTES`, a blob on the square).
    pub fn render(&self, obs: &mut [u8], map: &mut [u8]) {
        draw(obs, map, self.x, self.y, SQ, self.colour);
    }

    /// The zoomed view a long-term pair starts from: the square, twice as large, at the centre.
    fn render_zoomed(&self, obs: &mut [u8], map: &mut [u8]) {
        draw(
            obs,
            map,
            CENTRE - SQ / 2,
            CENTRE - SQ / 2,
            2 * SQ,
            self.colour,
        );
    }

    /// Moves the square needs to reach the centre: Δ′ of a jump from here.
    fn moves_to_centre(&self) -> f32 {
        (self.distance() as f32 / MOVE as f32).ceil()
    }
}

/// B×T steps of [`SquareWorld`] under a uniform random policy, as a training batch: the map is a
/// blob on the square; the long-term pair zooms onto the centred square, and Δ′ is the number of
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
        let mut states = Vec::with_capacity(bt);
        for bi in 0..b {
            let mut world = SquareWorld::reset(&mut rng);
            for ti in 0..t {
                let i = bi * t + ti;
                if ti == 0 {
                    s.is_first[i] = 1.0;
                } else {
                    let a = rng.below(12) as i64;
                    s.action[i] = a;
                    world.step(a);
                }
                world.render(
                    &mut s.obs[i * OBS_BYTES..(i + 1) * OBS_BYTES],
                    &mut s.map[i * MAP_BYTES..(i + 1) * MAP_BYTES],
                );
                s.reward[i] = world.reward();
                s.intrinsic[i] = world.intrinsic();
                s.jump[i] = if world.distance() > 24 { 1.0 } else { 0.0 };
                states.push(world.clone());
            }
        }
        for n in 0..n_long {
            let i = rng.below(bt as u64) as usize;
            s.long_idx.extend([(i / t) as i64, (i % t) as i64]);
            let world = &states[i];
            world.render_zoomed(
                &mut s.long_obs[n * OBS_BYTES..(n + 1) * OBS_BYTES],
                &mut s.long_map[n * MAP_BYTES..(n + 1) * MAP_BYTES],
            );
            s.long_delta[n] = world.moves_to_centre().max(1.0);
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
