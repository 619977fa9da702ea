//! The reference's batch (`sample_episodes`, §3.6): B chunks of T consecutive steps.

use common::tuple::{flags, MAP_BYTES, NO_ACTION, OBS_BYTES};

use super::arena::NONE;
use super::{Episode, Replay};

/// The long-term tuples attached to the batch's steps, in (b, t) order.
#[derive(Default, Clone)]
pub struct LongBatch {
    /// (b, t) of the step each tuple is attached to: 2·N values, as `nets::batch` takes them.
    pub index: Vec<i64>,
    /// [N, 64, 64, 3]
    pub obs: Vec<u8>,
    /// [N, 64, 64]
    pub affordance: Vec<u8>,
    pub reward: Vec<f32>,
    pub intrinsic: Vec<f32>,
    /// Δ′ and G′: meaningful where `is_calculated` is 1.
    pub delta: Vec<f32>,
    pub g: Vec<f32>,
    pub is_calculated: Vec<f32>,
    /// c′ = 1 − is_terminal.
    pub is_terminal: Vec<f32>,
    pub flags: Vec<u32>,
}

/// B×T steps, every array row-major over (b, t); booleans are 0.0 or 1.0.
#[derive(Default, Clone)]
pub struct Batch {
    pub batch: usize,
    pub seq_len: usize,
    /// [B, T, 64, 64, 3]
    pub obs: Vec<u8>,
    /// [B, T, 64, 64]
    pub affordance: Vec<u8>,
    /// a_t, or −1 for `NO_ACTION` (an episode's first step), for which the network uses zeros.
    pub action: Vec<i64>,
    pub reward: Vec<f32>,
    pub intrinsic: Vec<f32>,
    /// 1 at the start of every chunk and at every seam between episodes.
    pub is_first: Vec<f32>,
    pub is_last: Vec<f32>,
    pub is_terminal: Vec<f32>,
    pub jump: Vec<f32>,
    /// A long-term tuple is attached: it is in `long`.
    pub is_zoomed: Vec<f32>,
    /// Its Δ′/G′ are known.
    pub is_calculated: Vec<f32>,
    pub long: LongBatch,
    /// (cumulative length, arrival order) of the episodes that can be sampled; kept to reuse.
    weights: Vec<(u64, u64)>,
}

fn bit(f: u32, b: u32) -> f32 {
    if f & b != 0 { 1.0 } else { 0.0 }
}

impl Batch {
    fn reset(&mut self, batch: usize, seq_len: usize) {
        let n = batch * seq_len;
        (self.batch, self.seq_len) = (batch, seq_len);
        self.obs.resize(n * OBS_BYTES, 0);
        self.affordance.resize(n * MAP_BYTES, 0);
        self.action.resize(n, 0);
        for v in [
            &mut self.reward,
            &mut self.intrinsic,
            &mut self.is_first,
            &mut self.is_last,
            &mut self.is_terminal,
            &mut self.jump,
            &mut self.is_zoomed,
            &mut self.is_calculated,
        ] {
            v.resize(n, 0.0);
        }
        let l = &mut self.long;
        l.index.clear();
        l.flags.clear();
        l.obs.clear();
        l.affordance.clear();
        for v in [&mut l.reward, &mut l.intrinsic, &mut l.delta, &mut l.g, &mut l.is_calculated, &mut l.is_terminal] {
            v.clear();
        }
    }
}

impl Replay {
    /// A new batch of `batch` chunks of `seq_len` steps; `None` while no episode has 2 steps.
    pub fn sample(&self, rng: &mut (impl rand::Rng + ?Sized), batch: usize, seq_len: usize) -> Option<Batch> {
        let mut out = Batch::default();
        self.sample_into(rng, batch, seq_len, &mut out).then_some(out)
    }

    /// [`Self::sample_into`] where each chunk, with probability `reward_share`, holds a step with a
    /// task reward (uniform over those steps, at a uniform place in the chunk, after at least one
    /// step of context where the episode has it). 0 is the reference's uniform sampling.
    pub fn sample_rewarded_into(&self, rng: &mut (impl rand::Rng + ?Sized), batch: usize, seq_len: usize, reward_share: f64, out: &mut Batch) -> bool {
        let rewarded = if reward_share > 0.0 { self.rewarded_steps() } else { Vec::new() };
        self.sample_chunks(rng, batch, seq_len, out, |rng| {
            if rewarded.is_empty() || !rng.random_bool(reward_share.min(1.0)) {
                return None;
            }
            let (order, i) = rewarded[rng.random_range(0..rewarded.len())];
            let back = if i == 0 { 0 } else { rng.random_range(1..=i.min(seq_len - 1)) };
            Some((order, i - back))
        })
    }

    /// (arrival order, index) of every stored step whose task reward is not 0, in order.
    fn rewarded_steps(&self) -> Vec<(u64, usize)> {
        let mut v = Vec::new();
        for (&order, ep) in self.episodes.iter().filter(|(_, e)| e.len() >= 2) {
            v.extend(ep.slots.iter().enumerate().filter(|(_, &slot)| self.short.scalars(slot).reward != 0.0).map(|(i, _)| (order, i)));
        }
        v
    }

    /// [`Self::sample`] into the buffers of `out`, which only grow. Episodes are drawn with
    /// probability ∝ length (in-progress ones too, those under 2 steps never), the first at a
    /// uniform start in [0, len − 2], the rest from their start when a chunk runs past an end.
    pub fn sample_into(&self, rng: &mut (impl rand::Rng + ?Sized), batch: usize, seq_len: usize, out: &mut Batch) -> bool {
        self.sample_chunks(rng, batch, seq_len, out, |_| None)
    }

    /// The chunks of a batch; `forced` may name the (episode, start) of a chunk's first part.
    fn sample_chunks<R: rand::Rng + ?Sized>(&self, rng: &mut R, batch: usize, seq_len: usize, out: &mut Batch, mut forced: impl FnMut(&mut R) -> Option<(u64, usize)>) -> bool {
        let mut weights = std::mem::take(&mut out.weights);
        weights.clear();
        let mut total = 0u64;
        for (&order, ep) in self.episodes.iter().filter(|(_, e)| e.len() >= 2) {
            total += ep.len() as u64;
            weights.push((total, order));
        }
        if total == 0 {
            out.weights = weights;
            return false;
        }
        out.reset(batch, seq_len);
        let pick = |rng: &mut _| {
            let x = rand::Rng::random_range(rng, 0..total);
            let i = weights.partition_point(|&(cum, _)| cum <= x);
            &self.episodes[&weights[i].1]
        };
        for b in 0..batch {
            let mut t = 0;
            let mut first = true;
            let mut chosen = forced(&mut *rng);
            while t < seq_len {
                let (ep, start) = match chosen.take() {
                    Some((order, start)) => (&self.episodes[&order], start),
                    None => {
                        let ep = pick(&mut *rng);
                        (ep, if first { rng.random_range(0..ep.len() - 1) } else { 0 })
                    }
                };
                let n = (ep.len() - start).min(seq_len - t);
                for k in 0..n {
                    self.copy_step(ep, start + k, b * seq_len + t + k, out);
                }
                out.is_first[b * seq_len + t] = 1.0;
                (t, first) = (t + n, false);
            }
        }
        out.weights = weights;
        true
    }

    fn copy_step(&self, ep: &Episode, i: usize, at: usize, out: &mut Batch) {
        let slot = ep.slots[i];
        out.obs[at * OBS_BYTES..][..OBS_BYTES].copy_from_slice(self.short.obs(slot));
        out.affordance[at * MAP_BYTES..][..MAP_BYTES].copy_from_slice(self.short.affordance(slot));
        let s = self.short.scalars(slot);
        out.action[at] = if s.action == NO_ACTION { -1 } else { s.action as i64 };
        (out.reward[at], out.intrinsic[at]) = (s.reward, s.intrinsic);
        out.is_first[at] = bit(s.flags, flags::IS_FIRST);
        out.is_last[at] = bit(s.flags, flags::IS_LAST);
        out.is_terminal[at] = bit(s.flags, flags::IS_TERMINAL);
        out.jump[at] = bit(s.flags, flags::JUMP);
        let long = ep.long[i];
        out.is_zoomed[at] = bit((long != NONE) as u32, 1);
        out.is_calculated[at] = 0.0;
        if long == NONE {
            return;
        }
        let l = self.long.scalars(long);
        out.is_calculated[at] = bit(l.flags, flags::IS_CALCULATED);
        let lb = &mut out.long;
        lb.index.extend([(at / out.seq_len) as i64, (at % out.seq_len) as i64]);
        lb.obs.extend_from_slice(self.long.obs(long));
        lb.affordance.extend_from_slice(self.long.affordance(long));
        lb.reward.push(l.reward);
        lb.intrinsic.push(l.intrinsic);
        lb.delta.push(l.delta);
        lb.g.push(l.g);
        lb.is_calculated.push(out.is_calculated[at]);
        lb.is_terminal.push(bit(l.flags, flags::IS_TERMINAL));
        lb.flags.push(l.flags);
    }
}

impl Batch {
    /// The batch as the networks take it (flat host slices in [`nets::TrainBatch`]'s shapes).
    pub fn slices(&self) -> nets::BatchSlices<'_> {
        nets::BatchSlices {
            b: self.batch,
            t: self.seq_len,
            obs: &self.obs,
            map: &self.affordance,
            action: &self.action,
            reward: &self.reward,
            intrinsic: &self.intrinsic,
            is_first: &self.is_first,
            is_terminal: &self.is_terminal,
            jump: &self.jump,
            long_idx: &self.long.index,
            long_obs: &self.long.obs,
            long_map: &self.long.affordance,
            long_reward: &self.long.reward,
            long_intrinsic: &self.long.intrinsic,
            long_delta: &self.long.delta,
            long_g: &self.long.g,
            long_calculated: &self.long.is_calculated,
        }
    }
}
