//! The agent the learner trains and the policy the actors run (Algorithm 1's two loops).

use crate::batch::TrainBatch;
use crate::behaviour::{Actor, Behaviour, BEH_TERMS};
use crate::encoder::{image_channels, Encoder};
use crate::optim::Adam;
use crate::rssm::{action_vector, LatentState, Rssm};
use crate::weights;
use crate::world_model::{WorldModel, WM_TERMS};
use anyhow::{bail, ensure, Context, Result};
use common::config::{BehaviourConfig, Config, ModelConfig};
use common::tuple::{MAP_BYTES, OBS_BYTES, OBS_H, OBS_W};
use serde::Serialize;
use std::path::Path;
use tch::{nn::VarStore, Device, Kind, Tensor};

/// Which parts of the world model the actors need (besides the actor head).
const POLICY_PREFIXES: [&str; 2] = ["enc.", "rssm."];

/// Defines `Metrics` from one list of names, in the order `Agent::update` stacks the values
/// (world-model terms, model grad norm, behaviour terms, n_long), so the struct, its decoding and
/// its named view cannot drift apart.
macro_rules! metrics {
    ($($name:ident),* $(,)?) => {
        /// One update's figures, as plain numbers (names follow the loss terms).
        #[derive(Clone, Debug, Default, Serialize, PartialEq)]
        pub struct Metrics {
            $(pub $name: f64,)*
        }

        impl Metrics {
            const NAMES: &'static [&'static str] = &[$(stringify!($name)),*];

            fn from_values(v: &[f64]) -> Self {
                let mut it = v.iter().copied();
                Self { $($name: it.next().expect("one value per metric"),)* }
            }

            /// Every value with its name, for the metrics log.
            pub fn named(&self) -> Vec<(&'static str, f64)> {
                vec![$((stringify!($name), self.$name)),*]
            }
        }
    };
}

metrics!(
    model_loss,
    image_loss,
    map_loss,
    reward_loss,
    intrinsic_loss,
    end_loss,
    jump_loss,
    kl_dyn,
    kl_rep,
    long_loss,
    delta_loss,
    g_loss,
    // Mean |Δ̂′ − Δ′| over the calculated long-term pairs of the batch.
    delta_abs_err,
    model_grad_norm,
    actor_loss,
    critic_loss,
    actor_entropy,
    return_mean,
    value_mean,
    return_scale,
    imag_reward_mean,
    // Fraction of imagined transitions that were long-term (parallel pathway: fraction of main
    // transitions that started a branch sequence).
    jump_rate,
    imag_delta_mean,
    actor_grad_norm,
    critic_grad_norm,
    n_long,
);

// The world-model terms lead the stacked values, in WM_TERMS order.
const _: () = {
    let mut i = 0;
    while i < WM_TERMS.len() {
        let (a, b) = (WM_TERMS[i].as_bytes(), Metrics::NAMES[i].as_bytes());
        assert!(a.len() == b.len());
        let mut k = 0;
        while k < a.len() {
            assert!(a[k] == b[k]);
            k += 1;
        }
        i += 1;
    }
};

const _: () = assert!(WM_TERMS.len() + 1 + BEH_TERMS.len() + 1 == 26);

/// What the policy sees of E environments at one step.
#[derive(Debug)]
pub struct PolicyInput {
    /// u8 [E,64,64,3]
    pub obs: Tensor,
    /// u8 [E,64,64]
    pub map: Tensor,
    /// f32 [E]: the env reward of this step (the encoder's `obs_reward`).
    pub reward: Tensor,
    /// f32 [E]: 1 on an episode's first step (the state is reset there).
    pub is_first: Tensor,
    /// i64 [E]: the action that led here (−1 none).
    pub prev_action: Tensor,
}

impl PolicyInput {
    pub fn from_slices(obs: &[u8], map: &[u8], reward: &[f32], is_first: &[bool], prev_action: &[i64], device: Device) -> Result<Self> {
        let e = reward.len();
        ensure!(obs.len() == e * OBS_BYTES && map.len() == e * MAP_BYTES, "obs/map sizes do not match {e} envs");
        ensure!(is_first.len() == e && prev_action.len() == e, "is_first/prev_action sizes do not match {e} envs");
        let (e, h, w) = (e as i64, OBS_H as i64, OBS_W as i64);
        let first: Vec<f32> = is_first.iter().map(|&f| f as u8 as f32).collect();
        Ok(Self {
            obs: Tensor::from_slice(obs).reshape([e, h, w, 3]).to_device(device),
            map: Tensor::from_slice(map).reshape([e, h, w]).to_device(device),
            reward: Tensor::from_slice(reward).to_device(device),
            is_first: Tensor::from_slice(&first).to_device(device),
            prev_action: Tensor::from_slice(prev_action).to_device(device),
        })
    }
}

/// One acting step: filter the latent with the new observation, then act. `greedy` takes the
/// argmax (evaluation), otherwise samples (training). Returns actions i64 [E] and the new state.
pub fn policy_step(encoder: &Encoder, rssm: &Rssm, actor: &Actor, input: &PolicyInput, state: Option<&LatentState>, greedy: bool) -> (Tensor, LatentState) {
    tch::no_grad(|| {
        let e = input.reward.size()[0];
        let init = rssm.initial(e);
        let prev = match state {
            Some(s) => s.select(&input.is_first, &init),
            None => init,
        };
        let act = action_vector(&input.prev_action) * (-&input.is_first + 1.0).unsqueeze(-1);
        let embed = encoder.forward(&image_channels(&input.obs, &input.map), &input.reward);
        let prior = rssm.img_step(&prev, &act);
        let post = rssm.obs_step(&prior.deter, &embed);
        let feat = post.feat();
        let a = if greedy { actor.mode(&feat) } else { actor.sample(&feat) };
        (a, post)
    })
}

fn check_pathway(b: &BehaviourConfig) -> Result<()> {
    match b.pathway.as_str() {
        "series" | "parallel" => Ok(()),
        other => bail!("behaviour.pathway = {other:?} is unknown; allowed: series, parallel"),
    }
}

/// World model + behaviour + optimisers: everything one learner update touches.
pub struct Agent {
    pub model_cfg: ModelConfig,
    pub device: Device,
    pub wm_vs: VarStore,
    pub wm: WorldModel,
    wm_opt: Adam,
    pub beh: Behaviour,
    pub updates: u64,
}

impl Agent {
    pub fn new(cfg: &Config, device: Device) -> Result<Self> {
        check_pathway(&cfg.behaviour)?;
        let wm_vs = VarStore::new(device);
        let wm = WorldModel::new(&wm_vs.root(), &cfg.model);
        let m = &cfg.model;
        let wm_opt = Adam::new(&wm_vs, m.lr, m.eps, m.grad_clip)?;
        let beh = Behaviour::new(m, &cfg.behaviour, wm.rssm.feat_dim(), device)?;
        Ok(Self { model_cfg: m.clone(), device, wm_vs, wm, wm_opt, beh, updates: 0 })
    }

    /// One world-model update, then one actor-critic update on imagination started from this
    /// batch's posteriors (and post-jump posteriors). One host transfer, for the metrics.
    pub fn update(&mut self, batch: &TrainBatch) -> Metrics {
        let out = self.wm.loss(batch);
        let wm_norm = self.wm_opt.step(&out.loss);
        let start = match &out.long_post {
            Some(lp) => LatentState::cat(&[&out.post.detach(), &lp.detach()]),
            None => out.post.detach(),
        };
        let beh = self.beh.update(&self.wm, &start);
        self.updates += 1;
        let n_long = Tensor::full([], batch.n_long() as f64, (Kind::Float, self.device));
        let mut all = out.terms;
        all.push(wm_norm);
        all.extend(beh);
        all.push(n_long);
        let v: Vec<f64> = Vec::try_from(Tensor::stack(&all, 0).to_kind(Kind::Double).to_device(Device::Cpu)).expect("metrics tensor");
        Metrics::from_values(&v)
    }

    pub fn policy_step(&self, input: &PolicyInput, state: Option<&LatentState>, greedy: bool) -> (Tensor, LatentState) {
        policy_step(&self.wm.encoder, &self.wm.rssm, &self.beh.actor, input, state, greedy)
    }

    /// Encoder, RSSM and actor head as a blob for the actors ([`Policy::load_weights`]).
    pub fn policy_weights(&self) -> Result<Vec<u8>> {
        let mut named = weights::select(&self.wm_vs.variables(), &POLICY_PREFIXES, "");
        named.extend(weights::select(&self.beh.actor_vs.variables(), &["actor."], ""));
        weights::to_bytes(named)
    }

    pub fn load_policy_weights(&mut self, bytes: &[u8]) -> Result<()> {
        let src = weights::from_bytes(bytes, self.device)?;
        let wm_vars: std::collections::HashMap<_, _> =
            weights::select(&self.wm_vs.variables(), &POLICY_PREFIXES, "").into_iter().collect();
        weights::copy_into(&wm_vars, "", &src)?;
        weights::copy_into(&self.beh.actor_vs.variables(), "", &src)
    }

    /// All weights plus the return-normaliser state (optimiser moments are not saved).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut named = weights::select(&self.wm_vs.variables(), &[""], "wm/");
        named.extend(weights::select(&self.beh.actor_vs.variables(), &[""], "actor/"));
        named.extend(weights::select(&self.beh.critic_vs.variables(), &[""], "critic/"));
        named.extend(weights::select(&self.beh.slow_vs.variables(), &[""], "slow/"));
        named.push(("norm/state".into(), self.beh.norm.state.shallow_clone()));
        named.push(("meta/updates".into(), Tensor::from_slice(&[self.updates as i64])));
        let bytes = weights::to_bytes(named)?;
        std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
    }

    pub fn load(&mut self, path: &Path) -> Result<()> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let src = weights::from_bytes(&bytes, self.device)?;
        weights::copy_into(&self.wm_vs.variables(), "wm/", &src)?;
        weights::copy_into(&self.beh.actor_vs.variables(), "actor/", &src)?;
        weights::copy_into(&self.beh.critic_vs.variables(), "critic/", &src)?;
        weights::copy_into(&self.beh.slow_vs.variables(), "slow/", &src)?;
        let norm = src.get("norm/state").context("checkpoint lacks norm/state")?;
        self.beh.norm.state = norm.to_device(self.device);
        if let Some(u) = src.get("meta/updates") {
            self.updates = u.int64_value(&[0]) as u64;
        }
        Ok(())
    }
}

/// What an actor process holds: encoder, RSSM and actor head only (no decoder, heads, critic).
pub struct Policy {
    pub vs: VarStore,
    pub encoder: Encoder,
    pub rssm: Rssm,
    pub actor: Actor,
}

impl Policy {
    pub fn new(m: &ModelConfig, device: Device) -> Self {
        let vs = VarStore::new(device);
        let root = vs.root();
        let encoder = Encoder::new(&(&root / "enc"), m);
        let rssm = Rssm::new(&(&root / "rssm"), m, encoder.embed_dim);
        let actor = Actor::new(&(&root / "actor"), m, rssm.feat_dim());
        Self { vs, encoder, rssm, actor }
    }

    pub fn load_weights(&mut self, bytes: &[u8]) -> Result<()> {
        let src = weights::from_bytes(bytes, self.vs.device())?;
        weights::copy_into(&self.vs.variables(), "", &src)
    }

    pub fn step(&self, input: &PolicyInput, state: Option<&LatentState>, greedy: bool) -> (Tensor, LatentState) {
        policy_step(&self.encoder, &self.rssm, &self.actor, input, state, greedy)
    }
}
