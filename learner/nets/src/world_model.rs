//! The long short-term world model (paper §3.3, Eq. 3–5; reference §2) and its loss.

use crate::batch::TrainBatch;
use crate::decoder::Decoder;
use crate::dist::{bernoulli_log_prob, categorical_kl, TwoHot, BINS};
use crate::encoder::{image_channels, Encoder};
use crate::heads::Head;
use crate::layers::OutInit;
use crate::rssm::{action_vector, jump_token, LatentState, Rssm};
use common::config::ModelConfig;
use tch::{nn::Path, Device, Kind, Tensor};

#[derive(Debug)]
pub struct WorldModel {
    pub encoder: Encoder,
    pub rssm: Rssm,
    pub decoder: Decoder,
    pub reward: Head,
    pub intrinsic: Head,
    pub end: Head,
    /// Absent under `no_long_term` (pure DreamerV3), as are the interval heads.
    pub jump: Option<Head>,
    pub delta: Option<Head>,
    pub g: Option<Head>,
    pub twohot: TwoHot,
    pub cfg: ModelConfig,
}

/// Everything one loss evaluation produces that later stages reuse.
#[derive(Debug)]
pub struct WmOutput {
    /// The scalar model loss (Eq. 5).
    pub loss: Tensor,
    /// Posteriors of all B·T short steps, flat [B·T, ..].
    pub post: LatentState,
    /// Post-jump posteriors post′ [N, ..] (None without long-term pairs or under no_long_term).
    pub long_post: Option<LatentState>,
    /// Predicted Δ′ per long-term pair [N].
    pub delta_pred: Option<Tensor>,
    /// 0-d loss terms, named by [`WM_TERMS`].
    pub terms: Vec<Tensor>,
}

pub const WM_TERMS: [&str; 13] = [
    "model_loss", "image_loss", "map_loss", "reward_loss", "intrinsic_loss", "end_loss", "jump_loss",
    "kl_dyn", "kl_rep", "long_loss", "delta_loss", "g_loss", "delta_abs_err",
];

/// L_dyn + L_enc of Eq. 4 with the free-nats clip after summing over latents: dyn_scale·max(free,
/// KL[sg(q)‖p]) + rep_scale·max(free, KL[q‖sg(p)]). Returns (loss, KL_dyn, KL_rep), each [..].
pub fn kl_loss(post: &Tensor, prior: &Tensor, free: f64, dyn_scale: f64, rep_scale: f64) -> (Tensor, Tensor, Tensor) {
    let dyn_kl = categorical_kl(&post.detach(), prior);
    let rep_kl = categorical_kl(post, &prior.detach());
    let loss = dyn_kl.clamp_min(free) * dyn_scale + rep_kl.clamp_min(free) * rep_scale;
    (loss, dyn_kl, rep_kl)
}

/// Σ over H, W of (pred − target)² per sample and channel: [N, C, H, W] → [N, C].
fn channel_sq_err(pred: &Tensor, target: &Tensor) -> Tensor {
    (pred - target).square().sum_dim_intlist(&[-1i64, -2][..], false, Kind::Float)
}

impl WorldModel {
    pub fn new(p: &Path, m: &ModelConfig) -> Self {
        let encoder = Encoder::new(&(p / "enc"), m);
        let rssm = Rssm::new(&(p / "rssm"), m, encoder.embed_dim);
        let feat = rssm.feat_dim();
        let (u, l) = (m.units as i64, m.layers);
        let decoder = Decoder::new(&(p / "dec"), m, feat);
        let two = |name: &str, inp: i64| Head::new(&(p / name), inp, u, l, BINS, OutInit::Zero);
        let flag = |name: &str| Head::new(&(p / name), feat, u, l, 1, OutInit::Uniform(1.0));
        let long = !m.no_long_term;
        Self {
            reward: two("reward", feat),
            intrinsic: two("intrinsic", feat),
            end: flag("end"),
            jump: long.then(|| flag("jump")),
            delta: long.then(|| two("delta", 2 * feat)),
            g: long.then(|| two("g", 2 * feat)),
            encoder,
            rssm,
            decoder,
            twohot: TwoHot::new(p.device()),
            cfg: m.clone(),
        }
    }

    pub fn device(&self) -> Device {
        self.twohot.bins().device()
    }

    /// Embed observations: obs u8 [N,64,64,3], map u8 [N,64,64], obs_reward [N] → [N, E].
    pub fn embed(&self, obs: &Tensor, map: &Tensor, obs_reward: &Tensor) -> Tensor {
        self.encoder.forward(&image_channels(obs, map), obs_reward)
    }

    /// r̂ of imagined states: the task reward head, plus the intrinsic head unless the
    /// `no_intrinsic` ablation drops it.
    pub fn imagined_reward(&self, feat: &Tensor, intrinsic: bool) -> Tensor {
        let r = self.twohot.mean(&self.reward.forward(feat));
        if intrinsic {
            r + self.twohot.mean(&self.intrinsic.forward(feat))
        } else {
            r
        }
    }

    /// Point predictions of the interval predictor (Δ̂′, Ĝ′) for pre/post-jump features.
    pub fn interval(&self, feat_before: &Tensor, feat_after: &Tensor) -> Option<(Tensor, Tensor)> {
        let (d, g) = (self.delta.as_ref()?, self.g.as_ref()?);
        let x = Tensor::cat(&[feat_before, feat_after], -1);
        Some((self.twohot.mean(&d.forward(&x)), self.twohot.mean(&g.forward(&x))))
    }

    /// The model loss of Eq. 5 as the reference computes it (§2.6): per-sample losses of the B·T
    /// short steps and the N long-term pairs, concatenated, then averaged.
    pub fn loss(&self, batch: &TrainBatch) -> WmOutput {
        let m = &self.cfg;
        let (b, t) = (batch.b(), batch.t());
        let bt = b * t;
        let long = !m.no_long_term && batch.n_long() > 0;
        let n = if long { batch.n_long() } else { 0 };

        // One encoder pass over short and long frames together.
        let mut obs = batch.obs.flatten(0, 1);
        let mut map = batch.map.flatten(0, 1);
        let mut obs_reward = batch.reward.flatten(0, 1);
        if long {
            obs = Tensor::cat(&[&obs, &batch.long_obs], 0);
            map = Tensor::cat(&[&map, &batch.long_map], 0);
            obs_reward = Tensor::cat(&[&obs_reward, &batch.long_reward], 0);
        }
        let centered = image_channels(&obs, &map) - 0.5;
        let embed_all = self.encoder.forward_centered(&centered, &obs_reward);
        let embed = embed_all.narrow(0, 0, bt).reshape([b, t, -1]);

        let (post_bt, prior_bt) = self.rssm.observe(&embed, &action_vector(&batch.action), &batch.is_first);
        let post = post_bt.flatten_bt();
        let prior_logits = prior_bt.flatten(0, 1);

        let end_short = batch.is_terminal.flatten(0, 1);
        let mut feat = post.feat();
        let mut post_logits = post.logits.shallow_clone();
        let mut prior_all = prior_logits;
        let mut reward_t = batch.reward.flatten(0, 1);
        let mut intr_t = batch.intrinsic.flatten(0, 1);
        let mut end_t = end_short.shallow_clone();
        let mut jump_t = batch.jump.flatten(0, 1);
        let mut long_post = None;
        let mut interval_lp = None;
        let mut delta_pred = None;
        let mut delta_err = Tensor::zeros([], (Kind::Float, self.device()));
        if long {
            // Long-term transition (§2.5): prior′ = img_step(post(b,t), jump token), post′ from
            // prior′'s deter and the zoomed embedding.
            let flat_idx = batch.long_idx.select(1, 0) * t + batch.long_idx.select(1, 1);
            let before = post.index_select(&flat_idx);
            let prior_long = self.rssm.img_step(&before, &jump_token(n, self.device()));
            let post_long = self.rssm.obs_step(&prior_long.deter, &embed_all.narrow(0, bt, n));
            let feat_before = before.feat();
            let feat_after = post_long.feat();
            let x = Tensor::cat(&[&feat_before, &feat_after], -1);
            let (dh, gh) = (self.delta.as_ref().unwrap(), self.g.as_ref().unwrap());
            let dlogits = dh.forward(&x);
            let calc = &batch.long_calculated;
            let d_lp = self.twohot.log_prob(&dlogits, &batch.long_delta) * calc;
            let g_lp = self.twohot.log_prob(&gh.forward(&x), &batch.long_g) * calc;
            let dp = self.twohot.mean(&dlogits);
            delta_err = ((&dp - &batch.long_delta).abs() * calc).sum(Kind::Float) / calc.sum(Kind::Float).clamp_min(1.0);
            delta_pred = Some(dp);
            interval_lp = Some((d_lp, g_lp));

            feat = Tensor::cat(&[&feat, &feat_after], 0);
            post_logits = Tensor::cat(&[&post_logits, &post_long.logits], 0);
            prior_all = Tensor::cat(&[&prior_all, &prior_long.logits], 0);
            reward_t = Tensor::cat(&[&reward_t, &batch.long_reward], 0);
            intr_t = Tensor::cat(&[&intr_t, &batch.long_intrinsic], 0);
            end_t = Tensor::cat(&[&end_t, &end_short.index_select(0, &flat_idx)], 0);
            // Post-jump states are never labelled as jump states (reference §2.4).
            jump_t = Tensor::cat(&[&jump_t, &Tensor::zeros([n], (Kind::Float, self.device()))], 0);
            long_post = Some(post_long);
        }

        // Heads and decoder over short and long samples at once.
        // Both sides shifted by −0.5, so the error is the same; one pass over all 4 channels, then
        // per-channel sums split into the frame's (3) and the map's (1).
        let sq = channel_sq_err(&self.decoder.forward_centered(&feat), &centered);
        let image_lp = -sq.narrow(1, 0, 3).sum_dim_intlist(-1, false, Kind::Float);
        let map_lp = -sq.select(1, 3);
        let reward_lp = self.twohot.log_prob(&self.reward.forward(&feat), &reward_t);
        let intr_lp = self.twohot.log_prob(&self.intrinsic.forward(&feat), &intr_t);
        let end_lp = bernoulli_log_prob(&self.end.forward_flag(&feat), &end_t);
        let jump_lp = match &self.jump {
            Some(j) => bernoulli_log_prob(&j.forward_flag(&feat), &jump_t),
            None => Tensor::zeros_like(&end_lp),
        };
        let (kl, kl_dyn, kl_rep) = kl_loss(&post_logits, &prior_all, m.free_nats, m.dyn_scale, m.rep_scale);
        let mut heads = -(&image_lp + &map_lp + &reward_lp + &intr_lp + &end_lp + &jump_lp);
        let zero = Tensor::zeros([], (Kind::Float, self.device()));
        let (mut d_loss, mut g_loss, mut long_loss) = (zero.shallow_clone(), zero.shallow_clone(), zero.shallow_clone());
        if let Some((d_lp, g_lp)) = &interval_lp {
            let long_heads = (heads.narrow(0, bt, n) - d_lp - g_lp) * m.long_term_weight;
            heads = Tensor::cat(&[&heads.narrow(0, 0, bt), &long_heads], 0);
            d_loss = -d_lp.mean(Kind::Float);
            g_loss = -g_lp.mean(Kind::Float);
            long_loss = (&long_heads + kl.narrow(0, bt, n)).mean(Kind::Float);
        }
        let per_sample = heads + &kl;
        let loss = per_sample.mean(Kind::Float);

        let short_mean = |x: &Tensor| x.narrow(0, 0, bt).mean(Kind::Float);
        let terms = vec![
            loss.detach(),
            -short_mean(&image_lp),
            -short_mean(&map_lp),
            -short_mean(&reward_lp),
            -short_mean(&intr_lp),
            -short_mean(&end_lp),
            -short_mean(&jump_lp),
            short_mean(&kl_dyn),
            short_mean(&kl_rep),
            long_loss,
            d_loss,
            g_loss,
            delta_err,
        ]
        .into_iter()
        .map(|x| x.detach())
        .collect();
        WmOutput { loss, post, long_post, delta_pred: delta_pred.map(|d| d.detach()), terms }
    }
}
