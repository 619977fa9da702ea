//! Behaviour learning (paper §3.4, Eq. 9–10; reference §6): a categorical actor, a two-hot
//! critic with a slow EMA copy, trained on mixed imagination.

use crate::dist::{categorical_entropy, sample_index, unimix_logits, TwoHot, BINS};
use crate::heads::Head;
use crate::imagination::{imagine, ImagineSettings, Imagined};
use crate::parallel::imagine_parallel;
use crate::layers::OutInit;
use crate::optim::Adam;
use crate::returns::{lambda_return, lambda_return_cut, sequence_weights, trajectory_weights, PercentileEma};
use crate::rssm::LatentState;
use crate::world_model::WorldModel;
use common::config::{BehaviourConfig, ModelConfig};
use common::tuple::NUM_ACTIONS;
use tch::{nn::{Path, VarStore}, Device, Kind, Tensor};

pub const ACTIONS: i64 = NUM_ACTIONS as i64;

#[derive(Debug)]
pub struct Actor {
    pub head: Head,
    unimix: f64,
}

impl Actor {
    pub fn new(p: &Path, m: &ModelConfig, feat: i64) -> Self {
        Self { head: Head::new(p, feat, m.units as i64, m.layers, ACTIONS, OutInit::Uniform(1.0)), unimix: m.unimix }
    }

    /// Unimixed log π(·|s) [.., 12].
    pub fn log_probs(&self, feat: &Tensor) -> Tensor {
        unimix_logits(&self.head.forward(feat), self.unimix)
    }

    /// a ~ π(·|s), i64 [..].
    pub fn sample(&self, feat: &Tensor) -> Tensor {
        Self::sample_from(&self.log_probs(feat))
    }

    /// a ~ exp(log_probs) for log-probs [.., 12] already computed.
    pub fn sample_from(log_probs: &Tensor) -> Tensor {
        let shape = log_probs.size();
        sample_index(&log_probs.exp().reshape([-1, ACTIONS])).reshape(&shape[..shape.len() - 1])
    }

    /// argmax π(·|s) (greedy evaluation).
    pub fn mode(&self, feat: &Tensor) -> Tensor {
        self.head.forward(feat).argmax(-1, false)
    }
}

#[derive(Debug)]
pub struct Critic {
    pub head: Head,
}

impl Critic {
    pub fn new(p: &Path, m: &ModelConfig, feat: i64) -> Self {
        Self { head: Head::new(p, feat, m.units as i64, m.critic_layers, BINS, OutInit::Zero) }
    }
}

/// Eq. 10: −sg[(1−ĵ_t)·w_t·A_t]·log π(a_t|ŝ_t) − η·H[π(ŝ_t)], averaged over t and trajectories.
/// `log_probs` [H, M, A] (with grad), `action` [H, M] i64, `adv` the (normalised) advantage,
/// `jump`, `weight` [H, M]. The entropy is neither masked nor weighted (reference §6).
pub fn actor_loss(log_probs: &Tensor, action: &Tensor, adv: &Tensor, jump: &Tensor, weight: &Tensor, entropy: f64) -> (Tensor, Tensor) {
    actor_loss_live(log_probs, action, adv, jump, weight, entropy, None)
}

/// [`actor_loss`] where only the positions with `live` [H, M] = 1 belong to a sequence (the
/// parallel pathway's branch rows before their start): the others add no entropy bonus either.
pub fn actor_loss_live(log_probs: &Tensor, action: &Tensor, adv: &Tensor, jump: &Tensor, weight: &Tensor, entropy: f64, live: Option<&Tensor>) -> (Tensor, Tensor) {
    let logp = log_probs.gather(-1, &action.unsqueeze(-1), false).squeeze_dim(-1);
    let coef = ((-jump + 1.0) * weight * adv).detach();
    let ent = categorical_entropy(log_probs);
    let loss = match live {
        None => (-(coef * logp) - &ent * entropy).mean(Kind::Float),
        Some(l) => (-(coef * logp) - &ent * l * entropy).mean(Kind::Float),
    };
    (loss, live_mean(&ent, live))
}

/// Mean of `x` over the live positions (all of them without a mask).
fn live_mean(x: &Tensor, live: Option<&Tensor>) -> Tensor {
    match live {
        None => x.mean(Kind::Float),
        Some(l) => (x * l).sum(Kind::Float) / l.sum(Kind::Float).clamp_min(1.0),
    }
}

/// Eq. 9 plus the slow-critic regulariser: mean of w_t·[−ln p(R_t|ŝ_t) − ln p(v_slow(ŝ_t)|ŝ_t)].
pub fn critic_loss(twohot: &TwoHot, logits: &Tensor, returns: &Tensor, slow_mode: &Tensor, weight: &Tensor) -> Tensor {
    let nll = -(twohot.log_prob(logits, &returns.detach()) + twohot.log_prob(logits, &slow_mode.detach()));
    (nll * weight.detach()).mean(Kind::Float)
}

pub const BEH_TERMS: [&str; 11] = [
    "actor_loss", "critic_loss", "actor_entropy", "return_mean", "value_mean", "return_scale",
    "imag_reward_mean", "jump_rate", "imag_delta_mean", "actor_grad_norm", "critic_grad_norm",
];

pub struct Behaviour {
    pub actor_vs: VarStore,
    pub critic_vs: VarStore,
    pub slow_vs: VarStore,
    pub actor: Actor,
    pub critic: Critic,
    pub slow: Critic,
    pub actor_opt: Adam,
    pub critic_opt: Adam,
    pub norm: PercentileEma,
    pub cfg: BehaviourConfig,
    pub allow_jumps: bool,
    /// The parallel imagination pathway (`behaviour.pathway = "parallel"`) instead of the series.
    pub parallel: bool,
}

impl Behaviour {
    pub fn new(m: &ModelConfig, b: &BehaviourConfig, feat: i64, device: Device) -> anyhow::Result<Self> {
        let actor_vs = VarStore::new(device);
        let critic_vs = VarStore::new(device);
        let mut slow_vs = VarStore::new(device);
        let actor = Actor::new(&(actor_vs.root() / "actor"), m, feat);
        let critic = Critic::new(&(critic_vs.root() / "critic"), m, feat);
        let slow = Critic::new(&(slow_vs.root() / "critic"), m, feat);
        slow_vs.copy(&critic_vs)?;
        slow_vs.freeze();
        let actor_opt = Adam::new(&actor_vs, b.actor_lr, b.eps, b.grad_clip)?;
        let critic_opt = Adam::new(&critic_vs, b.critic_lr, b.eps, b.grad_clip)?;
        Ok(Self {
            actor_vs,
            critic_vs,
            slow_vs,
            actor,
            critic,
            slow,
            actor_opt,
            critic_opt,
            norm: PercentileEma::new(device),
            cfg: b.clone(),
            allow_jumps: !m.no_long_term,
            parallel: b.pathway == "parallel",
        })
    }

    pub fn settings(&self) -> ImagineSettings {
        ImagineSettings {
            horizon: self.cfg.horizon,
            gamma: self.cfg.gamma,
            jump_prob: self.cfg.jump_prob,
            allow_jumps: self.allow_jumps,
            intrinsic: !self.cfg.no_intrinsic,
        }
    }

    /// slow ← (1−τ)·slow + τ·critic.
    fn update_slow(&mut self) {
        let tau = self.cfg.slow_critic_tau;
        tch::no_grad(|| {
            let src = self.critic_vs.variables();
            for (name, mut dst) in self.slow_vs.variables() {
                let _ = dst.lerp_(&src[&name], tau);
            }
        });
    }

    /// Targets of one imagined batch: (returns [H,M], values [L,M], weights [L,M]).
    pub fn targets(&self, twohot: &TwoHot, im: &Imagined) -> (Tensor, Tensor, Tensor) {
        self.targets_from(twohot.mean(&self.critic.head.forward(&im.feat)), im)
    }

    /// [`Behaviour::targets`] from critic values [L, M] already computed (any values: tests
    /// use it to see which values reach which returns).
    pub fn targets_from(&self, value: Tensor, im: &Imagined) -> (Tensor, Tensor, Tensor) {
        let h = im.g.size()[0];
        let cont = 1.0 - im.end.narrow(0, 1, h);
        let (gamma, lambda) = (self.cfg.gamma, self.cfg.lambda);
        let (ret, w) = match &im.sequences {
            None => (lambda_return(&im.g, &im.delta, &cont, &value, gamma, lambda), trajectory_weights(&im.end, gamma)),
            Some(sq) => (lambda_return_cut(&im.g, &im.delta, &cont, &value, gamma, lambda, &sq.cut), sequence_weights(&im.end, &sq.live, gamma)),
        };
        (ret, value, w)
    }

    /// Imagination by the configured pathway.
    pub fn imagine(&self, wm: &WorldModel, start: &LatentState) -> Imagined {
        if self.parallel {
            imagine_parallel(wm, &self.actor, start, self.settings())
        } else {
            imagine(wm, &self.actor, start, self.settings())
        }
    }

    /// One actor-critic update from the (detached) start states. Returns [`BEH_TERMS`] as 0-d tensors.
    pub fn update(&mut self, wm: &WorldModel, start: &LatentState) -> Vec<Tensor> {
        self.update_slow();
        // Only the actor's log-probs keep a graph through imagination (the world model runs
        // without one): the actor loss reuses them instead of a second actor pass.
        let im = self.imagine(wm, start);
        // One critic pass over all L states, with grad: detached it gives the values of the
        // targets, its first H rows the critic loss (the critic is unchanged in between).
        let c_logits = self.critic.head.forward(&im.feat);
        let (ret, value, w) = tch::no_grad(|| self.targets_from(wm.twohot.mean(&c_logits.detach()), &im));
        let h = ret.size()[0];
        let feat = im.feat.narrow(0, 0, h);
        let base = value.narrow(0, 0, h);
        let w = w.narrow(0, 0, h);
        // Parallel pathway: only live positions count (branch rows before their start do not).
        let live = im.sequences.as_ref().map(|sq| sq.live.narrow(0, 0, h));
        let scale = match (&live, self.cfg.return_norm) {
            (_, false) => Tensor::ones([], (Kind::Float, ret.device())),
            (None, true) => self.norm.update(&ret),
            (Some(l), true) => self.norm.update(&ret.masked_select(&l.to_kind(Kind::Bool))),
        };
        let adv = (&ret - &base) / &scale;
        let (a_loss, ent) = actor_loss_live(&im.log_probs, &im.action, &adv, &im.jump, &w, self.cfg.entropy, live.as_ref());
        let a_norm = self.actor_opt.step(&a_loss);
        let slow_mode = tch::no_grad(|| wm.twohot.mean(&self.slow.head.forward(&feat)));
        let c_loss = critic_loss(&wm.twohot, &c_logits.narrow(0, 0, h), &ret, &slow_mode, &w);
        let c_norm = self.critic_opt.step(&c_loss);
        // r̂ is read at the reached state ŝ_{t+1}; the parallel jump rate is the fraction of main
        // transitions that spawned a branch.
        let reached = im.sequences.as_ref().map(|sq| sq.live.narrow(0, 1, h));
        let jump_rate = match &im.sequences {
            None => im.jump.mean(Kind::Float),
            Some(sq) => sq.spawn.mean(Kind::Float),
        };
        vec![
            a_loss.detach(),
            c_loss.detach(),
            ent.detach(),
            live_mean(&ret, live.as_ref()),
            live_mean(&base, live.as_ref()),
            scale,
            live_mean(&im.reward, reached.as_ref()),
            jump_rate,
            live_mean(&im.delta, live.as_ref()),
            a_norm,
            c_norm,
        ]
    }
}
