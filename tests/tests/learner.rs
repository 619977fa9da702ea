//! The learner as a service: it trains at the train ratio, broadcasts policy weights, and a
//! learner killed with kill -9 resumes from its last checkpoint with its replay reloaded.

use common::stats::{read_json, ActorStats, LearnerStats};
use std::time::Duration;
use tests::{wait_for, Run};

const T: Duration = Duration::from_secs(240);

fn learner_stats(run: &Run) -> Option<LearnerStats> {
    read_json(&run.stats_path("learner")).ok()
}

/// ... and the actors act with them once their share of the prefill is done.
#[test]
fn trains_and_broadcasts_weights_to_actors() {
    let mut run = Run::new("train", 2);
    run.spawn_learner().unwrap();
    run.spawn_actor(0, &[]).unwrap();
    run.spawn_actor(1, &[]).unwrap();
    wait_for("updates and a weights version reaching both actors", T, || {
        let l = learner_stats(&run)?;
        let a: Vec<ActorStats> = (0..2).filter_map(|k| read_json(&run.stats_path(&format!("actor-{k}"))).ok()).collect();
        (l.updates >= 4 && a.len() == 2 && a.iter().all(|a| a.weights_version >= 2 && a.policy_steps > 0)).then_some(())
    })
    .unwrap_or_else(|e| panic!("{e}\n{}", run.log("learner")));
    let metrics = std::fs::read_to_string(run.path().join("metrics/metrics.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(metrics.lines().next().unwrap()).unwrap();
    assert!(first["model_loss"].as_f64().is_some_and(f64::is_finite), "{first}");
    for k in 0..2 {
        run.stop(&format!("actor-{k}"), T).unwrap();
    }
    run.stop("learner", T).unwrap();
}

#[test]
fn killed_learner_resumes_from_its_checkpoint() {
    let mut run = Run::new("resume", 1);
    // Short episodes, so several are on disk before the kill.
    run.extra.push("world.render_width=64".into());
    run.spawn_learner().unwrap();
    run.spawn_actor(0, &["--max-steps", "100000"]).unwrap();
    let ckpt = run.path().join("checkpoint/state.json");
    wait_for("a checkpoint and an episode on disk", T, || {
        let s: serde_json::Value = read_json(&ckpt).ok()?;
        let eps = std::fs::read_dir(run.path().join("episodes")).ok()?.count();
        (s["updates"].as_u64()? >= 5 && eps >= 1).then_some(())
    })
    .unwrap_or_else(|e| panic!("{e}\n{}", run.log("learner")));
    run.signal("learner", libc::SIGKILL).unwrap();
    run.wait("learner", T).unwrap();
    let state: serde_json::Value = read_json(&ckpt).unwrap();
    let (updates, env_steps) = (state["updates"].as_u64().unwrap(), state["env_steps"].as_u64().unwrap());

    run.spawn("learner", "learner", &["--resume"]).unwrap();
    let log = wait_for("the resumed learner to report", T, || {
        let log = run.log("learner");
        log.contains("resuming").then_some(log)
    })
    .unwrap();
    assert!(log.contains(&format!("updates={updates}")), "{log}");
    assert!(log.contains("replay reloaded from MCAP"), "{log}");
    wait_for("training to continue past the checkpoint", T, || {
        let s = learner_stats(&run)?;
        (s.updates > updates && s.env_steps > env_steps && s.replay_steps > 0).then_some(())
    })
    .unwrap_or_else(|e| panic!("{e}\n{}", run.log("learner")));
    run.stop("actor-0", T).unwrap();
    run.stop("learner", T).unwrap();
    let png = image::open(run.path().join("plots/world_model.png")).expect("the learner draws its curves");
    assert_eq!((png.width(), png.height()), (1024, 640));
    // The same run twice under two labels: `learner compare` reads a run dir's training log.
    let dir = run.path().display().to_string();
    let cmp = run.path().join("compare.png");
    let out = run
        .output("learner", &["compare", "--run", &format!("a={dir}"), "--run", &format!("b={dir}"), "--metric", "train/image_loss", "--out", &cmp.display().to_string()])
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(image::open(&cmp).expect("learner compare writes its PNG").width(), 1024);
}
