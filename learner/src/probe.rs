//! `learner probe`: what the checkpoint's agent believes at the moments that decide a task.
//! Successful episodes on disk are filtered through the world model; at the success step it
//! reports the predicted reward and end probability, and one step before it, for every action,
//! the reward, end probability and value the model imagines, beside the actor's own probabilities.
//! A model that predicts the end of the episode but not its reward teaches the actor to avoid
//! success; this shows it in numbers instead of in a flat learning curve.

use anyhow::{bail, Result};
use common::config::Config;
use common::episode_file::{list_episodes, read_episode};
use common::tuple::{flags, ShortTuple, NUM_ACTIONS};
use nets::rssm::{action_vector, LatentState};
use nets::world_model::WorldModel;
use nets::Agent;
use tch::{Device, Kind, Tensor};

/// Steps filtered before the success step.
const CONTEXT: usize = 48;

/// The posterior states [T, ..] of consecutive recorded steps (the first one starts the filter).
pub fn filter(wm: &WorldModel, steps: &[ShortTuple]) -> LatentState {
    use common::tuple::{NO_ACTION, OBS_H, OBS_W};
    let t = steps.len() as i64;
    let obs = Tensor::from_slice(&steps.iter().flat_map(|s| s.obs).collect::<Vec<u8>>()).reshape([t, OBS_H as i64, OBS_W as i64, 3]);
    let map = Tensor::from_slice(&steps.iter().flat_map(|s| s.affordance).collect::<Vec<u8>>()).reshape([t, OBS_H as i64, OBS_W as i64]);
    let reward = Tensor::from_slice(&steps.iter().map(|s| s.reward).collect::<Vec<f32>>());
    let action: Vec<i64> = steps.iter().enumerate().map(|(k, s)| if k == 0 || s.action == NO_ACTION { -1 } else { i64::from(s.action) }).collect();
    let first = Tensor::from_slice(&(0..t).map(|k| f32::from(u8::from(k == 0))).collect::<Vec<f32>>()).reshape([1, t]);
    let embed = wm.embed(&obs, &map, &reward).reshape([1, t, -1]);
    wm.rssm.observe(&embed, &action_vector(&Tensor::from_slice(&action).reshape([1, t])), &first).0.flatten_bt()
}

fn mean_of(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

pub fn run(cfg: &Config, max_episodes: usize) -> Result<()> {
    tch::set_num_threads(1);
    let mut agent = Agent::new(cfg, Device::Cpu)?;
    crate::checkpoint::load_agent(&cfg.run.checkpoint_dir(), &mut agent)?;
    let (wm, beh) = (&agent.wm, &agent.beh);
    let _guard = tch::no_grad_guard();
    let mut files = list_episodes(&cfg.run.dir.join("episodes"))?;
    files.reverse();
    let n_act = NUM_ACTIONS as usize;
    let (mut r_success, mut e_success, mut r_other, mut e_other) = (vec![], vec![], vec![], vec![]);
    let (mut r_a, mut e_a, mut v_a, mut p_a) = (vec![vec![]; n_act], vec![vec![]; n_act], vec![vec![]; n_act], vec![vec![]; n_act]);
    let mut success_action = vec![0usize; n_act];
    let mut used = 0;
    for f in files {
        if used == max_episodes {
            break;
        }
        let ep = read_episode(&f)?;
        let Some(last) = ep.steps.iter().rposition(|s| s.flags & flags::SUCCESS != 0 && s.reward > 0.0) else { continue };
        if last < 2 {
            continue;
        }
        used += 1;
        let steps = &ep.steps[last.saturating_sub(CONTEXT)..=last];
        let post = filter(wm, steps);
        let feat = post.feat();
        let t = steps.len() as i64;
        let reward = wm.twohot.mean(&wm.reward.forward(&feat));
        let end = wm.end.forward_flag(&feat).sigmoid();
        r_success.push(reward.double_value(&[t - 1]));
        e_success.push(end.double_value(&[t - 1]));
        r_other.push(reward.narrow(0, 0, t - 1).mean(Kind::Float).double_value(&[]));
        e_other.push(end.narrow(0, 0, t - 1).mean(Kind::Float).double_value(&[]));
        success_action[steps[steps.len() - 1].action as usize % n_act] += 1;
        // One step before success: every action imagined from the same state.
        let before = post.index_select(&Tensor::from_slice(&[t - 2]));
        let probs = beh.actor.log_probs(&before.feat()).exp();
        let rows = before.index_select(&Tensor::zeros([n_act as i64], (Kind::Int64, Device::Cpu)));
        let next = wm.rssm.img_step(&rows, &action_vector(&Tensor::arange(n_act as i64, (Kind::Int64, Device::Cpu))));
        let nf = next.feat();
        let r = wm.imagined_reward(&nf, !cfg.behaviour.no_intrinsic);
        let e = wm.end.forward_flag(&nf).sigmoid();
        let v = wm.twohot.mean(&beh.critic.head.forward(&nf));
        for a in 0..n_act {
            r_a[a].push(r.double_value(&[a as i64]));
            e_a[a].push(e.double_value(&[a as i64]));
            v_a[a].push(v.double_value(&[a as i64]));
            p_a[a].push(probs.double_value(&[0, a as i64]));
        }
    }
    if used == 0 {
        bail!("no successful episode in {}/episodes to probe", cfg.run.dir.display());
    }
    let per_action: Vec<_> = (0..n_act)
        .map(|a| {
            serde_json::json!({
                "action": world::Action::ALL[a].name(),
                "reward": mean_of(&r_a[a]), "end": mean_of(&e_a[a]), "value": mean_of(&v_a[a]), "actor_prob": mean_of(&p_a[a]),
                "success_steps": success_action[a],
            })
        })
        .collect();
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "updates": agent.updates,
            "episodes": used,
            "at_success": {"reward": mean_of(&r_success), "end": mean_of(&e_success)},
            "before_success": {"reward": mean_of(&r_other), "end": mean_of(&e_other)},
            "one_step_before_success": per_action,
        }))?
    );
    Ok(())
}
