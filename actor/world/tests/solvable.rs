//! Every task is solvable by the privileged scripted policy; a uniform random policy rarely is.

mod common;

use world::scripted::{RandomPolicy, ScriptedPolicy};
use world::{Env, Item, TaskKind};

const SEEDS: u64 = 50;

fn run_scripted(env: &mut Env, seed: u64) -> (bool, u32) {
    env.reset(seed);
    let mut p = ScriptedPolicy::new();
    loop {
        let out = env.step(p.act(env)).expect("scripted actions are valid");
        if out.done {
            return (out.info.success, out.info.step);
        }
    }
}

fn rate(task: TaskKind) -> f32 {
    let mut env = common::env(task, common::headless());
    let wins = (0..SEEDS).filter(|&s| run_scripted(&mut env, s).0).count();
    wins as f32 / SEEDS as f32
}

#[test]
fn scripted_solves_log() {
    let r = rate(TaskKind::Log);
    assert!(r >= 0.9, "log success {r}");
}

#[test]
fn scripted_solves_water() {
    let r = rate(TaskKind::Water);
    assert!(r >= 0.9, "water success {r}");
}

#[test]
fn scripted_solves_sand() {
    let r = rate(TaskKind::Sand);
    assert!(r >= 0.9, "sand success {r}");
}

#[test]
fn scripted_solves_wool() {
    let r = rate(TaskKind::Wool);
    assert!(r >= 0.9, "wool success {r}");
}

#[test]
fn scripted_solves_iron() {
    let r = rate(TaskKind::Iron);
    assert!(r >= 0.7, "iron success {r}");
}

/// The success bookkeeping: reward 1 exactly on the success step, inventory shows the item.
#[test]
fn success_gives_reward_and_item() {
    let mut env = common::env(TaskKind::Wool, common::headless());
    env.reset(0);
    let mut p = ScriptedPolicy::new();
    let mut total = 0.0;
    loop {
        let out = env.step(p.act(&env)).unwrap();
        total += out.reward;
        if out.done {
            assert!(out.info.success, "seed 0 wool should be solved");
            assert_eq!(out.reward, 1.0);
            assert!(out.info.inventory.count(Item::Wool) >= 1);
            assert!(out.info.inventory.has(Item::Shears));
            break;
        }
    }
    assert_eq!(total, 1.0);
    assert!(env.sheep().iter().any(|s| s.sheared));
}

/// Spawns put the target out of arm's reach but within walking distance.
#[test]
fn spawn_targets_not_at_arms_length() {
    for task in [TaskKind::Log, TaskKind::Water, TaskKind::Sand, TaskKind::Iron] {
        let mut env = common::env(task, common::headless());
        let mut near = 0;
        for seed in 0..10 {
            env.reset(seed);
            let p = env.agent().pos();
            let d = env
                .target_blocks()
                .iter()
                .map(|t| ((t[0] as f32 + 0.5 - p[0]).powi(2) + (t[2] as f32 + 0.5 - p[2]).powi(2)).sqrt())
                .fold(f32::INFINITY, f32::min);
            assert!(d < 60.0, "{task:?} seed {seed}: nearest target {d}");
            near += (d < 5.0) as u32;
        }
        assert!(near <= 2, "{task:?}: targets at arm's length in {near}/10 spawns");
    }
    let mut env = common::env(TaskKind::Wool, common::headless());
    for seed in 0..10 {
        env.reset(seed);
        let p = env.agent().pos();
        let d = env.sheep().iter().map(|s| ((s.pos()[0] - p[0]).powi(2) + (s.pos()[2] - p[2]).powi(2)).sqrt()).fold(f32::INFINITY, f32::min);
        assert!((10.0..=18.0).contains(&d), "wool seed {seed}: nearest sheep {d}");
    }
}

/// The random-agent baseline: much worse than scripted (rates are reported in docs/world.md).
#[test]
fn random_policy_rarely_succeeds() {
    let mut total = 0;
    let mut wins = 0;
    for task in TaskKind::ALL {
        let mut env = common::env(task, common::headless());
        for seed in 0..10 {
            env.reset(seed);
            let mut p = RandomPolicy::new(seed);
            loop {
                let out = env.step(p.act(&env)).unwrap();
                if out.done {
                    wins += out.info.success as u32;
                    break;
                }
            }
            total += 1;
        }
    }
    assert!(wins * 4 <= total, "random policy succeeded {wins}/{total}");
}
