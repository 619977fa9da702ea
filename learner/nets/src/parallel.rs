//! Mixed imagination, "parallel" pathway (paper §4, "Alternative pathways of mixed imaginations",
//! and its figure): short-term imagination within each sequence; where the jump flag is set at a
//! predicted state, a new sequence starts from the post-jump state; no gradient or value passes
//! between sequences. Layout and choices: docs/world-model.md ("Parallel pathway").

use crate::behaviour::Actor;
use crate::imagination::{imagine, jump_rule, ImagineSettings, Imagined, Sequences};
use crate::rssm::{action_vector, jump_token, LatentState};
use crate::world_model::WorldModel;
use tch::{Kind, Tensor};

/// Imagine M main sequences from `start` (flat [M, ..]) and up to M branch sequences, batched as
/// 2M rows of one horizon. Every transition inside a sequence is a short step (Δ = 1, G = r̂).
///
/// Main row m runs short steps for the whole horizon. At its first state ŝ_t where the jump rule
/// of the series pathway fires, row M + m is overwritten at position t + 1 by the post-jump state
/// img_step(ŝ_t, jump token) and from there runs short steps of its own; before that it is dead
/// (its positions carry no weight). A main row spawns one branch (its first jump; later flags
/// are not taken), so the budget is fixed at M branch rows and no host loop runs per trajectory.
/// The λ-return of the states before a main row's jump state ends there ([`Sequences::cut`]).
///
/// Without jumps (`no_long_term`, or `allow_jumps` off) this is exactly the series pathway's
/// plain short imagination (same draws, same tensors) and adds no rows.
pub fn imagine_parallel(wm: &WorldModel, actor: &Actor, start: &LatentState, s: ImagineSettings) -> Imagined {
    if !(s.allow_jumps && wm.jump.is_some()) {
        return imagine(wm, actor, start, s);
    }
    let device = wm.device();
    let m = start.batch();
    let main = start.detach();
    // The branch rows start as copies of the main rows: dead until their row's first jump.
    let mut state = LatentState::cat(&[&main, &main]);
    let ones = Tensor::ones([m], (Kind::Float, device));
    let mut spawned = Tensor::zeros([m], (Kind::Bool, device));
    let mut feats = vec![tch::no_grad(|| state.feat())];
    let mut lives = vec![Tensor::cat(&[&ones, &ones.zeros_like()], 0)];
    let (mut log_probs, mut actions, mut spawns, mut ends) = (vec![], vec![], vec![], vec![]);
    for _ in 1..s.horizon {
        let feat = feats.last().unwrap().shallow_clone();
        let lp = actor.log_probs(&feat);
        let (a, next, first) = tch::no_grad(|| {
            let a = Actor::sample_from(&lp.detach());
            let (cond, e) = jump_rule(wm, &feat.narrow(0, 0, m), s.jump_prob);
            ends.push(e.unsqueeze(0));
            let first = cond.logical_and(&spawned.logical_not());
            let mut next = wm.rssm.img_step(&state, &action_vector(&a));
            let idx = first.nonzero().squeeze_dim(1);
            let k = idx.size()[0];
            if k > 0 {
                let after = wm.rssm.img_step(&state.index_select(&idx), &jump_token(k, device));
                next = next.index_copy(&(&idx + m), &after);
            }
            (a, next, first)
        });
        spawned = spawned.logical_or(&first);
        state = next;
        feats.push(tch::no_grad(|| state.feat()));
        lives.push(Tensor::cat(&[&ones, &spawned.to_kind(Kind::Float)], 0));
        spawns.push(first.to_kind(Kind::Float));
        log_probs.push(lp);
        actions.push(a);
    }
    // Stacked outside `no_grad` so the actor's graph survives.
    let log_probs = Tensor::stack(&log_probs, 0);
    tch::no_grad(|| {
        let feat = Tensor::stack(&feats, 0);
        let (l, h) = (feat.size()[0], feat.size()[0] - 1);
        let next = feat.narrow(0, 1, h);
        let reward = wm.imagined_reward(&next, s.intrinsic);
        // e(ŝ_t): the jump rule scored the main rows' first H states; the rest here.
        let main_last = wm.end.forward_flag(&feat.narrow(0, h, 1).narrow(1, 0, m)).sigmoid();
        let branch_end = wm.end.forward_flag(&feat.narrow(1, m, m)).sigmoid();
        ends.push(main_last);
        let end = Tensor::cat(&[Tensor::cat(&ends, 0), branch_end], 1);
        let spawn = Tensor::stack(&spawns, 0);
        // ŝ_{t+1} is row m's jump state where row m spawned at t + 1.
        let main_cut = Tensor::cat(&[spawn.narrow(0, 1, h - 1), spawn.narrow(0, 0, 1).zeros_like()], 0);
        let cut = Tensor::cat(&[&main_cut, &main_cut.zeros_like()], 1);
        let live = Tensor::stack(&lives, 0);
        debug_assert_eq!(live.size()[0], l);
        let zeros = reward.zeros_like();
        Imagined {
            feat,
            log_probs,
            action: Tensor::stack(&actions, 0),
            jump: zeros.shallow_clone(),
            delta: zeros.ones_like(),
            g: reward.shallow_clone(),
            reward,
            end,
            sequences: Some(Sequences { main: m, live, cut, spawn }),
        }
    })
}
