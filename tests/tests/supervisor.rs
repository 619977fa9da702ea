//! `deploy/local.sh --actors 4` itself, with the annotator in the loop: it trains a small U-Net the
//! first time, runs annotator + learner + 4 actors on 2 cores, and every actor's short tuples,
//! long-term tuples and label patches reach the learner. One actor is killed with kill -9: the
//! supervisor restarts it, and the restarted actor continues from the saved jump threshold.
//! Episodes are cut to 100 steps with the reference's "keep acting past done until pending pairs
//! resolve", so that path runs too.

use common::stats::{read_json, ActorStats, LearnerStats};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;
use tests::{bin, local_pid, wait_for, workspace_root, LocalSh};

const T: Duration = Duration::from_secs(240);



fn threshold_samples(run: &Path, actor: u32) -> Option<u64> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join(format!("state/actor-{actor}.json"))).ok()?).ok()?;
    v["threshold"]["stats"]["count"].as_u64()
}

#[test]
fn local_sh_runs_four_actors_with_the_annotator_and_restarts_a_killed_one() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let log = std::fs::File::create(tmp.path().join("local.log")).unwrap();
    let bin_dir = bin("actor").parent().unwrap().to_path_buf();
    let child = Command::new(workspace_root().join("deploy/local.sh"))
        .args(["--actors", "4", "--preset", "tiny", "--task", "log", "--run-dir"])
        .arg(&run)
        // The budget from the config rather than --steps (the cpu preset's default budget works so).
        .args(["--", "--set", "run.max_env_steps=2400"])
        // Enough frames that the tiny U-Net's maps have peaks to zoom into.
        .args(["--set", "annotator.frames_per_task=400", "--set", "annotator.epochs=10"])
        .args(["--set", "world.max_steps=100", "--set", "actor.extend_past_done=true"])
        .env("LSI_BIN_DIR", &bin_dir)
        .env("LSI_ANNOTATOR_CACHE", tmp.path().join("cache"))
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    let mut local = LocalSh::new(child, &run);
    let local_log = || std::fs::read_to_string(tmp.path().join("local.log")).unwrap_or_default();

    // Mid-run: actor 1 has a threshold history; kill it.
    let before = wait_for("actor 1 to have a threshold history", T, || threshold_samples(&run, 1).filter(|&n| n >= 150))
        .unwrap_or_else(|e| panic!("{e}\n{}", local_log()));
    let old = local_pid(&run, "actor-1").expect("actor-1 pid");
    // SAFETY: plain kill(2) of a process this test's child started.
    assert_eq!(unsafe { libc::kill(old, libc::SIGKILL) }, 0);
    wait_for("the supervisor to restart actor 1", T, || local_pid(&run, "actor-1").filter(|&p| p != old))
        .unwrap_or_else(|e| panic!("{e}\n{}", local_log()));

    let status = wait_for("local.sh to finish the run", T, || local.child.try_wait().ok().flatten()).unwrap_or_else(|e| panic!("{e}\n{}", local_log()));
    let text = local_log();
    assert!(status.success(), "local.sh failed: {status}\n{text}");
    assert!(text.contains("actor-1 died") && text.contains("restart #1"), "{text}");
    assert!(text.contains("budget 2400 env steps") && text.contains("finished their shares of the run's 2400 env steps"), "{text}");
    assert!(!run.join("pids").exists(), "local.sh left its pid files (processes?) behind");

    let ls: LearnerStats = read_json(&run.join("stats/learner.json")).unwrap();
    for actor in 0..4 {
        let from: Vec<_> = ls.from.values().filter(|f| f.actor == actor).collect();
        let sum = |f: fn(&common::stats::ReceivedFrom) -> u64| from.iter().map(|x| f(x)).sum::<u64>();
        assert!(sum(|f| f.short) >= 550, "actor {actor}: {from:?}");
        assert!(sum(|f| f.long) > 0 && sum(|f| f.patch) > 0, "actor {actor} sent no long-term tuples or patches: {from:?}\n{text}");
        assert!(from.iter().all(|f| f.duplicates == 0 && f.gaps == 0), "actor {actor}: {from:?}");
    }
    assert_eq!(ls.from.values().filter(|f| f.actor == 1).count(), 2, "two incarnations of actor 1: {:?}", ls.from);
    // The restarted incarnation began from the saved threshold, not from scratch.
    let a1: ActorStats = read_json(&run.join("stats/actor-1.json")).unwrap();
    assert!(a1.restored_threshold_samples >= before, "restored {} P_jump samples, {before} were saved before the kill", a1.restored_threshold_samples);
    assert!(threshold_samples(&run, 1).unwrap() > a1.restored_threshold_samples);
    // Some episode ended with pairs pending and went on past done (reference rule).
    let extended: u64 = (0..4).map(|a| read_json::<ActorStats>(&run.join(format!("stats/actor-{a}.json"))).unwrap().extended_steps).sum();
    assert!(extended > 0, "no actor kept acting past done");
    assert_eq!(ls.bad_messages, 0);
    // Every actor logged its P_thresh per episode, and the learner drew them at its last checkpoint.
    for actor in 0..4 {
        let f = common::metrics::actor_metrics_dir(&run, actor).join(common::metrics::JSONL_NAME);
        let text = std::fs::read_to_string(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert!(text.lines().filter(|l| l.contains("\"jump_threshold\"")).count() >= 2, "actor {actor}: {text}");
    }
    let png = image::open(run.join("plots/jump_threshold.png")).expect("the learner draws the actors' thresholds");
    assert_eq!(png.width(), common::metrics::FIGURE_SIZE.0);
}
