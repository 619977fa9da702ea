//! Checkpoints: the agent (weights + normaliser state) and the counters, saved atomically (a fresh
//! directory renamed over the old one). The replay is not copied: it is reloaded from the run's MCAP
//! episodes, which are written as episodes finish.

use anyhow::{Context, Result};
use nets::Agent;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::atomic::AtomicU64;

#[derive(Default)]
pub struct Counters {
    pub env_steps: AtomicU64,
    pub updates: AtomicU64,
}

#[derive(Debug, Default, Serialize, Deserialize)]
pub struct State {
    pub updates: u64,
    pub env_steps: u64,
}

pub fn exists(dir: &Path) -> bool {
    dir.join("agent.bin").exists() && dir.join("state.json").exists()
}

pub fn save(dir: &Path, agent: &Agent, env_steps: u64) -> Result<()> {
    let parent = dir.parent().context("checkpoint dir has no parent")?;
    std::fs::create_dir_all(parent)?;
    let tmp = parent.join(format!(".{}.tmp", dir.file_name().and_then(|n| n.to_str()).unwrap_or("checkpoint")));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp)?;
    agent.save(&tmp.join("agent.bin"))?;
    // The policy alone (the blob the actors are sent), for evaluation without the learner.
    std::fs::write(tmp.join(common::config::POLICY_FILE), agent.policy_weights()?)?;
    common::stats::write_json(&tmp.join("state.json"), &State { updates: agent.updates, env_steps })?;
    let old = parent.join(".checkpoint.old");
    let _ = std::fs::remove_dir_all(&old);
    if dir.exists() {
        std::fs::rename(dir, &old)?;
    }
    std::fs::rename(&tmp, dir)?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

pub fn load_state(dir: &Path) -> Result<State> {
    common::stats::read_json(&dir.join("state.json"))
}

pub fn load_agent(dir: &Path, agent: &mut Agent) -> Result<()> {
    agent.load(&dir.join("agent.bin")).with_context(|| format!("cannot restore the agent from {}", dir.display()))
}
