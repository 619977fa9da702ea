//! The recurrent state-space model (reference §2.3, §2.5): a LayerNorm GRU over deter h, 32×32
//! categorical stoch z, and a 13-d action input whose last slot is the jump token, so the
//! long-term transition h′ = f(h, z) is the same `img_step` fed [0…0, 1].

use crate::dist::{onehot_mode_st, onehot_sample_st, unimix_logits};
use crate::layers::{Linear, NormLinear, OutInit, LN_EPS};
use common::config::ModelConfig;
use common::tuple::NUM_ACTIONS;
use tch::{nn::Path, Kind, Tensor};

/// 12 env actions plus the jump slot.
pub const ACTION_DIM: i64 = NUM_ACTIONS as i64 + 1;

/// A batch of latent states s = (h, z). `logits` are unimixed log-probabilities.
#[derive(Debug)]
pub struct LatentState {
    pub deter: Tensor,
    pub logits: Tensor,
    pub stoch: Tensor,
}

impl Clone for LatentState {
    fn clone(&self) -> Self {
        Self { deter: self.deter.shallow_clone(), logits: self.logits.shallow_clone(), stoch: self.stoch.shallow_clone() }
    }
}

impl LatentState {
    /// feat = [z (flattened), h] (the reference's `get_feat` order).
    pub fn feat(&self) -> Tensor {
        let z = self.stoch.flatten(-2, -1);
        Tensor::cat(&[&z, &self.deter], -1)
    }

    pub fn detach(&self) -> Self {
        Self { deter: self.deter.detach(), logits: self.logits.detach(), stoch: self.stoch.detach() }
    }

    pub fn batch(&self) -> i64 {
        self.deter.size()[0]
    }

    /// Rows `idx` of a flat [N, ..] state.
    pub fn index_select(&self, idx: &Tensor) -> Self {
        Self {
            deter: self.deter.index_select(0, idx),
            logits: self.logits.index_select(0, idx),
            stoch: self.stoch.index_select(0, idx),
        }
    }

    /// Replace rows `idx` by `src`'s rows.
    pub fn index_copy(&self, idx: &Tensor, src: &Self) -> Self {
        Self {
            deter: self.deter.index_copy(0, idx, &src.deter),
            logits: self.logits.index_copy(0, idx, &src.logits),
            stoch: self.stoch.index_copy(0, idx, &src.stoch),
        }
    }

    pub fn cat(states: &[&Self]) -> Self {
        let d: Vec<&Tensor> = states.iter().map(|s| &s.deter).collect();
        let l: Vec<&Tensor> = states.iter().map(|s| &s.logits).collect();
        let z: Vec<&Tensor> = states.iter().map(|s| &s.stoch).collect();
        Self { deter: Tensor::cat(&d, 0), logits: Tensor::cat(&l, 0), stoch: Tensor::cat(&z, 0) }
    }

    /// Per row: `other` where mask [N] is 1, else self.
    pub fn select(&self, mask: &Tensor, other: &Self) -> Self {
        let m2 = mask.to_kind(Kind::Bool).unsqueeze(-1);
        let m3 = m2.unsqueeze(-1);
        Self {
            deter: other.deter.where_self(&m2, &self.deter),
            logits: other.logits.where_self(&m3, &self.logits),
            stoch: other.stoch.where_self(&m3, &self.stoch),
        }
    }

    /// Flatten a [B, T, ..] state to [B·T, ..].
    pub fn flatten_bt(&self) -> Self {
        Self { deter: self.deter.flatten(0, 1), logits: self.logits.flatten(0, 1), stoch: self.stoch.flatten(0, 1) }
    }
}

/// Action ids (i64 [..]: −1 none → zeros, 0..11 one-hot, 12 the jump token) → f32 [.., 13].
pub fn action_vector(action: &Tensor) -> Tensor {
    // Shift by one so "none" becomes class 0, which is then dropped.
    (action + 1).one_hot(ACTION_DIM + 1).narrow(-1, 1, ACTION_DIM).to_kind(Kind::Float)
}

/// The jump token [0…0, 1] for `n` rows.
pub fn jump_token(n: i64, device: tch::Device) -> Tensor {
    action_vector(&Tensor::full([n], ACTION_DIM - 1, (Kind::Int64, device)))
}

#[derive(Debug)]
pub struct Rssm {
    img_in: NormLinear,
    gru_w: Tensor,
    gru_ln_w: Tensor,
    gru_ln_b: Tensor,
    img_out: NormLinear,
    img_stat: Linear,
    obs_out: NormLinear,
    obs_stat: Linear,
    init_w: Tensor,
    pub deter: i64,
    pub stoch: i64,
    pub classes: i64,
    pub embed: i64,
    unimix: f64,
}

impl Rssm {
    pub fn new(p: &Path, m: &ModelConfig, embed: i64) -> Self {
        let (deter, hidden, stoch, classes) = (m.deter as i64, m.hidden as i64, m.stoch as i64, m.classes as i64);
        let sc = stoch * classes;
        let gru_in = hidden + deter;
        Self {
            img_in: NormLinear::new(&(p / "img_in"), sc + ACTION_DIM, hidden),
            gru_w: crate::layers::trunc_normal(&(p / "gru"), "w", &[3 * deter, gru_in], gru_in, 3 * deter),
            gru_ln_w: (p / "gru").ones("ln_w", &[3 * deter]),
            gru_ln_b: (p / "gru").zeros("ln_b", &[3 * deter]),
            img_out: NormLinear::new(&(p / "img_out"), deter, hidden),
            img_stat: Linear::new(&(p / "img_stat"), hidden, sc, OutInit::Uniform(1.0)),
            obs_out: NormLinear::new(&(p / "obs_out"), deter + embed, hidden),
            obs_stat: Linear::new(&(p / "obs_stat"), hidden, sc, OutInit::Uniform(1.0)),
            init_w: p.zeros("init_w", &[1, deter]),
            deter,
            stoch,
            classes,
            embed,
            unimix: m.unimix,
        }
    }

    pub fn feat_dim(&self) -> i64 {
        self.stoch * self.classes + self.deter
    }

    fn stat(&self, x: &Tensor, head: &Linear) -> Tensor {
        let mut shape = x.size();
        shape.pop();
        shape.extend([self.stoch, self.classes]);
        unimix_logits(&head.forward(x).reshape(&shape), self.unimix)
    }

    /// Unimixed prior log-probs p(ẑ | h) for deter [.., D].
    pub fn prior_logits(&self, deter: &Tensor) -> Tensor {
        self.stat(&self.img_out.forward(deter), &self.img_stat)
    }

    /// The learned initial state: h = tanh(W), z = mode of its prior (reference §2.3).
    pub fn initial(&self, n: i64) -> LatentState {
        let deter = self.init_w.tanh().expand([n, self.deter], false);
        let logits = self.prior_logits(&deter);
        let stoch = onehot_mode_st(&logits);
        LatentState { deter, logits, stoch }
    }

    /// The LayerNorm GRU: reset/candidate/update split, update = σ(u − 1).
    fn gru(&self, x: &Tensor, h: &Tensor) -> Tensor {
        let parts = Tensor::cat(&[x, h], -1).linear::<Tensor>(&self.gru_w, None).layer_norm(
            [3 * self.deter],
            Some(&self.gru_ln_w),
            Some(&self.gru_ln_b),
            LN_EPS,
            true,
        );
        let g = parts.chunk(3, -1);
        let reset = g[0].sigmoid();
        let cand = (reset * &g[1]).tanh();
        let update = (&g[2] - 1.0).sigmoid();
        // update·cand + (1 − update)·h in one op.
        h.lerp_tensor(&cand, &update)
    }

    /// Projection of 13-d actions through the input layer's action columns; linear, so a whole
    /// sequence is projected in one matmul before the recurrence.
    pub fn project_action(&self, action13: &Tensor) -> Tensor {
        let sc = self.stoch * self.classes;
        action13.linear::<Tensor>(&self.img_in.w.narrow(1, sc, ACTION_DIM), None)
    }

    /// The input layer's stoch columns and the posterior layer's deter columns. Taken once per
    /// sequence in `observe`: a view made per step would cost, in the backward pass, one
    /// full-size zero weight gradient per step (NarrowBackward) instead of one in all.
    fn step_weights(&self) -> (Tensor, Tensor) {
        let sc = self.stoch * self.classes;
        (self.img_in.w.narrow(1, 0, sc), self.obs_out.w.narrow(1, 0, self.deter))
    }

    /// Deter after one transition, with the action already projected; `w_z` from [`Rssm::step_weights`].
    fn step_deter(&self, prev: &LatentState, action_proj: &Tensor, w_z: &Tensor) -> Tensor {
        let z = prev.stoch.flatten(-2, -1).linear::<Tensor>(w_z, None);
        let x = self.img_in.norm_act(&(z + action_proj));
        self.gru(&x, &prev.deter)
    }

    /// Prior step ŝ′ = (h′ = f(h, z, a), ẑ′ ~ p(ẑ′ | h′)); `action13` [N, 13] (the jump token for
    /// the long-term transition).
    pub fn img_step(&self, prev: &LatentState, action13: &Tensor) -> LatentState {
        let deter = self.step_deter(prev, &self.project_action(action13), &self.step_weights().0);
        let logits = self.prior_logits(&deter);
        let stoch = onehot_sample_st(&logits);
        LatentState { deter, logits, stoch }
    }

    /// Projection of the embedding through the posterior layer's embedding columns.
    pub fn project_embed(&self, embed: &Tensor) -> Tensor {
        embed.linear::<Tensor>(&self.obs_out.w.narrow(1, self.deter, self.embed), None)
    }

    fn posterior(&self, deter: &Tensor, embed_proj: &Tensor, w_d: &Tensor) -> (Tensor, Tensor) {
        let d = deter.linear::<Tensor>(w_d, None);
        let logits = self.stat(&self.obs_out.norm_act(&(d + embed_proj)), &self.obs_stat);
        let stoch = onehot_sample_st(&logits);
        (logits, stoch)
    }

    /// Posterior z ~ q(z | h, e) from the prior's deter and the embedding (reference obs_step).
    pub fn obs_step(&self, deter: &Tensor, embed: &Tensor) -> LatentState {
        let (logits, stoch) = self.posterior(deter, &self.project_embed(embed), &self.step_weights().1);
        LatentState { deter: deter.shallow_clone(), logits, stoch }
    }

    /// Filter a batch of sequences: embed [B,T,E], action13 [B,T,13] (a_{t−1}), is_first [B,T].
    /// Returns the posteriors [B,T,..] and the prior log-probs [B,T,S,C]. The priors' heads are
    /// run once after the loop: only the GRU and the posterior are inherently sequential.
    pub fn observe(&self, embed: &Tensor, action13: &Tensor, is_first: &Tensor) -> (LatentState, Tensor) {
        let (b, t) = (embed.size()[0], embed.size()[1]);
        let first = is_first.to_kind(Kind::Float);
        // Unbound once (not `select`ed per step), so the backward stacks the per-step gradients
        // once instead of scattering each into a zero tensor of the whole sequence.
        let act_proj = self.project_action(&(action13 * (-&first + 1.0).unsqueeze(-1))).unbind(1);
        let emb_proj = self.project_embed(embed).unbind(1);
        let (w_z, w_d) = self.step_weights();
        let init = self.initial(b);
        let mut prev = init.clone();
        // Which steps reset any row (one small host read): the others skip the select, which
        // would be the identity there.
        let resets: Vec<f32> = Vec::try_from(first.sum_dim_intlist(0, false, Kind::Float).to_device(tch::Device::Cpu)).expect("is_first is [B, T] float");
        let (mut deters, mut logits, mut stochs) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..t {
            if k > 0 && resets[k as usize] > 0.0 {
                // Only deter and stoch feed the next step; prev's logits are never read.
                let f = first.select(1, k).to_kind(Kind::Bool).unsqueeze(-1);
                prev.deter = init.deter.where_self(&f, &prev.deter);
                prev.stoch = init.stoch.where_self(&f.unsqueeze(-1), &prev.stoch);
            }
            let deter = self.step_deter(&prev, &act_proj[k as usize], &w_z);
            let (l, z) = self.posterior(&deter, &emb_proj[k as usize], &w_d);
            prev = LatentState { deter: deter.shallow_clone(), logits: l.shallow_clone(), stoch: z.shallow_clone() };
            deters.push(deter);
            logits.push(l);
            stochs.push(z);
        }
        let deter = Tensor::stack(&deters, 1);
        let prior = self.prior_logits(&deter);
        let post = LatentState { deter, logits: Tensor::stack(&logits, 1), stoch: Tensor::stack(&stochs, 1) };
        (post, prior)
    }
}
