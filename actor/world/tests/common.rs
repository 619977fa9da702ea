// Shared helpers for the integration tests (each test file includes this module).
#![allow(dead_code)]

use world::{Env, TaskKind, WorldConfig};

/// Physics-only config for fast episode tests.
pub fn headless() -> WorldConfig {
    WorldConfig { render: false, ..Default::default() }
}

/// A small render for tests that look at frames.
pub fn small_render() -> WorldConfig {
    WorldConfig { render_width: 96, render_height: 60, obs_width: 32, obs_height: 32, ..Default::default() }
}

pub fn env(task: TaskKind, cfg: WorldConfig) -> Env {
    Env::new(task, cfg).expect("valid config")
}
