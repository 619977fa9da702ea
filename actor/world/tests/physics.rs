//! Physics on a hand-built course: a flat stone floor at y = 20 with air above.

mod common;

use world::{Env, TaskKind, PITCH_LIMIT};

const FLOOR: i32 = 20;

fn course() -> Env {
    let mut env = common::env(TaskKind::Log, common::headless());
    env.reset(3);
    for x in 70..120 {
        for z in 70..120 {
            env.set_block([x, FLOOR, z], 3);
            for y in FLOOR + 1..40 {
                env.set_block([x, y, z], 0);
            }
        }
    }
    env
}

fn wall(env: &mut Env, z: i32, height: i32) {
    for x in 70..120 {
        for y in FLOOR + 1..=FLOOR + height {
            env.set_block([x, y, z], 3);
        }
    }
}

fn run(env: &mut Env, action: usize, n: usize) {
    for _ in 0..n {
        env.step(action).unwrap();
    }
}

#[test]
fn falling_stops_on_the_ground() {
    let mut env = course();
    env.set_agent_pose([95.5, 30.0, 95.5], 0.0, 0.0);
    run(&mut env, 0, 60);
    let a = env.agent();
    assert!((a.pos()[1] - (FLOOR + 1) as f32).abs() < 0.01, "feet at {}", a.pos()[1]);
    assert!(a.body.on_ground);
    // A 9-block fall hurts (Minecraft: 1 damage per block beyond 3).
    assert!(a.health < 20.0 && a.health > 0.0, "health {}", a.health);
}

#[test]
fn walls_stop_walking() {
    let mut env = course();
    wall(&mut env, 100, 2);
    env.set_agent_pose([95.5, (FLOOR + 1) as f32, 96.5], 0.0, 0.0);
    run(&mut env, 6, 60);
    let z = env.agent().pos()[2];
    assert!(z < 100.0 - 0.29 && z > 99.0, "walked to z = {z}");
    // Backing off works, strafing moves sideways along the wall.
    let x0 = env.agent().pos()[0];
    run(&mut env, 8, 10);
    assert!((env.agent().pos()[0] - x0).abs() > 1.5);
    run(&mut env, 7, 10);
    assert!(env.agent().pos()[2] < 98.5);
}

#[test]
fn walking_speed_is_minecraft_like() {
    let mut env = course();
    env.set_agent_pose([95.5, (FLOOR + 1) as f32, 75.5], 0.0, 0.0);
    run(&mut env, 0, 2);
    let z0 = env.agent().pos()[2];
    run(&mut env, 6, 20);
    let d = env.agent().pos()[2] - z0;
    assert!((d - 4.3).abs() < 0.05, "20 steps walked {d} blocks");
}

#[test]
fn jump_clears_one_block_not_two() {
    let mut env = course();
    wall(&mut env, 100, 1);
    env.set_agent_pose([95.5, (FLOOR + 1) as f32, 98.5], 0.0, 0.0);
    run(&mut env, 10, 1);
    let mut peak: f32 = 0.0;
    for _ in 0..15 {
        env.step(0).unwrap();
        peak = peak.max(env.agent().pos()[1]);
    }
    let p = env.agent().pos();
    assert!(p[2] > 100.0 && (p[1] - (FLOOR + 2) as f32).abs() < 0.01, "on top of the 1-block step: {p:?}");
    assert!(peak - (FLOOR + 1) as f32 > 1.0 && peak - ((FLOOR + 1) as f32) < 1.5, "jump peak {peak}");

    let mut env = course();
    wall(&mut env, 100, 2);
    env.set_agent_pose([95.5, (FLOOR + 1) as f32, 98.5], 0.0, 0.0);
    for _ in 0..3 {
        run(&mut env, 10, 12);
    }
    run(&mut env, 0, 15);
    let p = env.agent().pos();
    assert!(p[2] < 100.0 && p[1] < FLOOR as f32 + 1.01, "a 2-block wall must stop the agent: {p:?}");
}

#[test]
fn pitch_is_clamped_and_yaw_turns_by_ten() {
    let mut env = course();
    env.set_agent_pose([95.5, (FLOOR + 1) as f32, 95.5], 0.0, 0.0);
    run(&mut env, 3, 20);
    assert_eq!(env.agent().pitch, PITCH_LIMIT);
    run(&mut env, 2, 30);
    assert_eq!(env.agent().pitch, -PITCH_LIMIT);
    run(&mut env, 5, 3);
    assert!((env.agent().yaw - 30.0).abs() < 1e-3);
    run(&mut env, 4, 4);
    assert!((env.agent().yaw - 350.0).abs() < 1e-3);
}

#[test]
fn attack_breaks_blocks_after_hits_and_collects() {
    let mut env = course();
    // A log right in front of the eye.
    env.set_block([95, FLOOR + 2, 97], 4);
    env.set_agent_pose([95.5, (FLOOR + 1) as f32, 95.5], 0.0, 0.0);
    env.step(1).unwrap();
    env.step(1).unwrap();
    assert_eq!(env.world().get(95, FLOOR + 2, 97), 4, "a log takes 3 hits");
    let out = env.step(1).unwrap();
    assert_eq!(env.world().get(95, FLOOR + 2, 97), 0);
    assert!(out.info.success && out.done && out.reward == 1.0);
}

#[test]
fn reach_is_limited() {
    let mut env = course();
    env.set_block([95, FLOOR + 2, 101], 4);
    env.set_agent_pose([95.5, (FLOOR + 1) as f32, 95.5], 0.0, 0.0);
    assert_eq!(env.look_target(), world::LookTarget::Nothing, "5 blocks is beyond the 4.5 reach");
    run(&mut env, 6, 6);
    assert!(matches!(env.look_target(), world::LookTarget::Block { block: 4, .. }));
}
