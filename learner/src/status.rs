//! `learner status --run-dir D`: one line about a running or finished run, from its stats files.

use anyhow::Result;
use common::stats::{read_json, ActorStats, LearnerStats};
use std::path::Path;

pub fn print(run_dir: &Path) -> Result<()> {
    let dir = run_dir.join("stats");
    let learner: LearnerStats = read_json(&dir.join("learner.json"))?;
    let mut actors: Vec<ActorStats> = Vec::new();
    if let Ok(entries) = std::fs::read_dir(&dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.starts_with("actor-") && name.ends_with(".json") {
                if let Ok(a) = read_json::<ActorStats>(&e.path()) {
                    actors.push(a);
                }
            }
        }
    }
    actors.sort_by_key(|a| a.actor);
    let steps: u64 = actors.iter().map(|a| a.env_steps).sum();
    let episodes: u64 = actors.iter().map(|a| a.episodes).sum();
    let successes: u64 = actors.iter().map(|a| a.successes).sum();
    let sps: f64 = actors.iter().map(|a| a.steps_per_sec).sum();
    let mut per: std::collections::BTreeMap<u32, u64> = Default::default();
    for f in learner.from.values() {
        *per.entry(f.actor).or_default() += f.short;
    }
    let per: Vec<String> = per.iter().map(|(a, n)| format!("a{a}={n}")).collect();
    println!(
        "env_steps={steps} ({sps:.0}/s) episodes={episodes} successes={successes} tuples/s={:.0} replay={} steps/{} eps updates={} received[{}]",
        learner.tuples_per_sec,
        learner.replay_steps,
        learner.replay_episodes,
        learner.updates,
        per.join(" ")
    );
    Ok(())
}
