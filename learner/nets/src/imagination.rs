//! Mixed long/short imagination, "series" pathway (paper §3.4, Algorithm 1; reference §5.5).

use crate::behaviour::Actor;
use crate::rssm::{action_vector, jump_token, LatentState};
use crate::world_model::WorldModel;
use tch::{Kind, Tensor};

/// One imagined batch: L states, H = L − 1 transitions, M trajectories.
#[derive(Debug)]
pub struct Imagined {
    /// feat of ŝ_0..ŝ_{L−1} [L, M, F]
    pub feat: Tensor,
    /// log π(·|ŝ_t) [H, M, A] that `action` was sampled from; it carries the actor's graph when
    /// [`imagine`] runs with gradients enabled, so the actor loss needs no second actor pass.
    pub log_probs: Tensor,
    /// a_t sampled at ŝ_t [H, M] (unused, and masked, where the transition is a jump)
    pub action: Tensor,
    /// ĵ_t: 1 where ŝ_t → ŝ_{t+1} is a long-term transition [H, M]
    pub jump: Tensor,
    /// Δ̂_{t+1} [H, M] (1 for short steps)
    pub delta: Tensor,
    /// Ĝ_{t+1} [H, M] (r̂_{t+1} for short steps)
    pub g: Tensor,
    /// r̂ at ŝ_{t+1} [H, M]
    pub reward: Tensor,
    /// e(ŝ_t), the end (death) probability [L, M]
    pub end: Tensor,
    /// Where each row's independent sequences lie (parallel pathway only; None for series,
    /// whose every row is one sequence from position 0).
    pub sequences: Option<Sequences>,
}

/// The sequence layout of a parallel imagination ([`crate::parallel::imagine_parallel`]): rows
/// 0..M are the main (short-term) sequences, rows M..2M the branch sequences, row M + m holding
/// the sequence started from the post-jump state of main row m's first jump.
#[derive(Debug)]
pub struct Sequences {
    /// M, the number of main rows.
    pub main: i64,
    /// 1 where position t of a row belongs to a live sequence [L, 2M] (main rows: always; branch
    /// rows: from the post-jump state on).
    pub live: Tensor,
    /// 1 where ŝ_{t+1} is a main row's jump state, at which the λ-return of the states before it
    /// ends (it bootstraps from v(ŝ_{t+1}) and nothing later) [H, 2M].
    pub cut: Tensor,
    /// 1 where main row m spawned its branch at state ŝ_t (the branch starts at t + 1) [H, M].
    pub spawn: Tensor,
}

/// Settings of one imagination (from `BehaviourConfig`).
#[derive(Clone, Copy, Debug)]
pub struct ImagineSettings {
    pub horizon: usize,
    pub gamma: f64,
    pub jump_prob: f64,
    pub allow_jumps: bool,
    pub intrinsic: bool,
}

/// What one imagined transition ŝ_t → ŝ_{t+1} produces.
struct Step {
    next: LatentState,
    jump: Tensor,
    delta: Tensor,
    g: Tensor,
    /// e(ŝ_t), when the jump rule needed it (so it is not computed twice).
    end: Option<Tensor>,
}

/// The jump rule at states with features `feat` [M, F]: ĵ = [p·(1−e) > 0.5] ∧ [U < jump_prob],
/// with p the jump head's and e the end head's mean. Returns (ĵ as bool [M], e [M]).
pub(crate) fn jump_rule(wm: &WorldModel, feat: &Tensor, jump_prob: f64) -> (Tensor, Tensor) {
    let m = feat.size()[0];
    let p = wm.jump.as_ref().expect("jump head exists").forward_flag(feat).sigmoid();
    let e = wm.end.forward_flag(feat).sigmoid();
    let u = Tensor::rand([m], (Kind::Float, feat.device()));
    let cond = (p * (-&e + 1.0)).gt(0.5).logical_and(&u.lt(jump_prob));
    (cond, e)
}

/// One transition from `state` (feat `feat`) given the action `a` sampled at it. No graph.
fn transition(wm: &WorldModel, actor: &Actor, state: &LatentState, feat: &Tensor, a: &Tensor, jumps_on: bool, s: &ImagineSettings) -> Step {
    let device = wm.device();
    let m = state.batch();
    let mut act13 = action_vector(a);
    let mut base = state.clone();
    let mut jump = Tensor::zeros([m], (Kind::Float, device));
    let mut delta = Tensor::ones([m], (Kind::Float, device));
    let mut g = Tensor::zeros([m], (Kind::Float, device));
    let mut end = None;
    if jumps_on {
        let (cond, e) = jump_rule(wm, feat, s.jump_prob);
        end = Some(e);
        let idx = cond.nonzero().squeeze_dim(1);
        let k = idx.size()[0];
        if k > 0 {
            let before = state.index_select(&idx);
            let after = wm.rssm.img_step(&before, &jump_token(k, device));
            let feat_after = after.feat();
            let (d, gg) = wm.interval(&before.feat(), &feat_after).expect("jump heads exist");
            let a2 = actor.sample(&feat_after);
            base = base.index_copy(&idx, &after);
            act13 = act13.index_copy(0, &idx, &action_vector(&a2));
            jump = cond.to_kind(Kind::Float);
            delta = delta.index_copy(0, &idx, &d.clamp_min(1.0).trunc());
            g = g.index_copy(0, &idx, &gg);
        }
    }
    Step { next: wm.rssm.img_step(&base, &act13), jump, delta, g, end }
}

/// Roll the world model forward from `start` (flat [M, ..]). The world model always runs without
/// a graph: the actor is trained by REINFORCE on the imagined features, so only the actor's
/// log-probs ([`Imagined::log_probs`]) record one, and only if the caller has gradients enabled.
///
/// At each state, with p = jump-head mean and e = end mean: jump iff p·(1−e) > 0.5 and
/// U(0,1) < jump_prob. A jump is img_step(ŝ, jump token) with Δ̂ = max(1, ⌊mean Δ head⌋) and
/// Ĝ′ = mode of the G head, followed by one short step with an action sampled at the post-jump
/// state (reference §5.5); the reward of that reached state is added as γ^{Δ̂−1}·r̂, since Ĝ′
/// covers the steps in between. Jumping rows are computed on their subset only.
pub fn imagine(wm: &WorldModel, actor: &Actor, start: &LatentState, s: ImagineSettings) -> Imagined {
    let jumps_on = s.allow_jumps && wm.jump.is_some();
    let mut state = start.detach();
    let mut feats = vec![tch::no_grad(|| state.feat())];
    let (mut log_probs, mut actions, mut jumps, mut deltas, mut gs, mut ends) = (vec![], vec![], vec![], vec![], vec![], vec![]);
    for _ in 1..s.horizon {
        let feat = feats.last().unwrap().shallow_clone();
        let lp = actor.log_probs(&feat);
        let (a, step) = tch::no_grad(|| {
            let a = Actor::sample_from(&lp.detach());
            let step = transition(wm, actor, &state, &feat, &a, jumps_on, &s);
            (a, step)
        });
        state = step.next;
        feats.push(tch::no_grad(|| state.feat()));
        log_probs.push(lp);
        actions.push(a);
        jumps.push(step.jump);
        deltas.push(step.delta);
        gs.push(step.g);
        ends.extend(step.end.map(|e| e.unsqueeze(0)));
    }
    // Stacked outside `no_grad` so the actor's graph survives.
    let log_probs = Tensor::stack(&log_probs, 0);
    tch::no_grad(|| {
        let feat = Tensor::stack(&feats, 0);
        let h = feat.size()[0] - 1;
        let next = feat.narrow(0, 1, h);
        let reward = wm.imagined_reward(&next, s.intrinsic);
        // e(ŝ_t) of the states the jump rule already scored, plus the rest.
        let scored = ends.len() as i64;
        ends.push(wm.end.forward_flag(&feat.narrow(0, scored, feat.size()[0] - scored)).sigmoid());
        let end = Tensor::cat(&ends, 0);
        let jump = Tensor::stack(&jumps, 0);
        let delta = Tensor::stack(&deltas, 0);
        let g_jump = Tensor::stack(&gs, 0);
        let g_short = &reward;
        let g_long = &g_jump + (((&delta - 1.0) * s.gamma.ln()).exp() * &reward);
        let g = g_long.where_self(&jump.to_kind(Kind::Bool), g_short);
        Imagined { feat, log_probs, action: Tensor::stack(&actions, 0), jump, delta, g, reward, end, sequences: None }
    })
}
