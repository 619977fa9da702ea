//! The faults a long run meets, through `deploy/local.sh` itself: a random actor is killed with
//! kill -9 several times (the supervisor restarts it each time), then the learner once (the run
//! stops); `local.sh --resume` finishes the run, and the learner's step counter and replay hold
//! every episode that was written to disk.

use common::stats::{read_json, LearnerStats};
use std::path::Path;
use std::process::{Command, ExitStatus, Stdio};
use std::time::Duration;
use tests::{bin, local_pid, wait_for, workspace_root, LocalSh};

const T: Duration = Duration::from_secs(180);
/// The faults run's budget: 1,500 env steps an actor, of which the first launch takes ≈ 700.
const STEPS: &str = "3000";


/// local.sh on a tiny run of `steps` env steps, in a process group of its own (as a terminal's
/// foreground job is), its output appended to `tmp/local.log`.
fn local(tmp: &Path, run: &Path, resume: bool, steps: &str, extra: &[&str]) -> LocalSh {
    let log = std::fs::OpenOptions::new().create(true).append(true).open(tmp.join("local.log")).unwrap();
    let mut cmd = Command::new(workspace_root().join("deploy/local.sh"));
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    // A test run started under nohup or as a background job inherits SIGHUP or SIGINT ignored,
    // and bash cannot trap a signal ignored at its start: give local.sh a terminal's defaults.
    // SAFETY: signal(2) is async-signal-safe, as code between fork and exec must be.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(&mut cmd, || {
            for s in [libc::SIGINT, libc::SIGHUP, libc::SIGTERM] {
                libc::signal(s, libc::SIG_DFL);
            }
            Ok(())
        });
    }
    cmd.args(["--actors", "2", "--preset", "tiny", "--task", "log", "--no-annotator", "--steps", steps, "--run-dir"]).arg(run);
    if resume {
        cmd.arg("--resume");
    }
    // Short episodes, so that many are on disk when the learner is killed.
    cmd.args(["--", "--set", "world.max_steps=200"]).args(extra);
    let child = cmd
        .env("LSI_BIN_DIR", bin("actor").parent().unwrap())
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    LocalSh::new(child, run)
}


fn kill9(p: i32) {
    // SAFETY: plain kill(2) of a process this test's child started.
    assert_eq!(unsafe { libc::kill(p, libc::SIGKILL) }, 0, "kill -9 {p}");
}

fn finish(l: &mut LocalSh, what: &str, log: impl Fn() -> String) -> ExitStatus {
    wait_for(what, T, || l.child.try_wait().ok().flatten()).unwrap_or_else(|e| panic!("{e}\n{}", log()))
}

fn episodes_on_disk(run: &Path) -> serde_json::Value {
    let out = Command::new(bin("learner")).arg("digest").arg(run.join("episodes")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn repeated_actor_kills_and_a_learner_kill_then_resume_lose_no_episode() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let log = || std::fs::read_to_string(tmp.path().join("local.log")).unwrap_or_default();
    let received = |run: &Path| read_json::<LearnerStats>(&run.join("stats/learner.json")).map(|s| s.env_steps).unwrap_or(0);

    // A setting given only at the first launch: the resumed run must keep it (its config.toml).
    // The first launch keeps the actors close behind the trainer (a small max_ahead_steps): else
    // the actor not being killed runs through its whole share of the budget while the other
    // restarts, and is no longer there to kill, or has nothing left to do after the resume.
    let first_args = ["--set", "behaviour.entropy=0.0004", "--set", "learner.max_ahead_steps=200"];
    let mut first = local(tmp.path(), &run, false, STEPS, &first_args);
    // An actor's env steps over all its incarnations (what a resumed actor starts from).
    let steps_of = |id: u32| {
        read_json::<serde_json::Value>(&run.join(format!("state/actor-{id}.json"))).ok().and_then(|v| v["env_steps"].as_u64()).unwrap_or(0)
    };
    // Past its share of the random prefill (32), so the resumed actor must not redo any of it.
    let past_prefill = |id: u32| (steps_of(id) >= 48).then_some(());
    for k in 1..=3 {
        wait_for("the run to make progress", T, || (received(&run) > 200 * k).then_some(())).unwrap_or_else(|e| panic!("{e}\n{}", log()));
        // Each actor is killed at least once; deterministic so that a failure can be replayed.
        let id = k as u32 % 2;
        wait_for("the victim to pass its prefill share", T, || past_prefill(id)).unwrap_or_else(|e| panic!("{e}\n{}", log()));
        let name = format!("actor-{id}");
        let old = local_pid(&run, &name).expect("pid file");
        kill9(old);
        wait_for("the supervisor to restart the actor", T, || local_pid(&run, &name).filter(|&p| p != old)).unwrap_or_else(|e| panic!("{e}\n{}", log()));
    }
    wait_for("a learner checkpoint", T, || run.join("checkpoint/state.json").exists().then_some(())).unwrap();
    for id in 0..2 {
        wait_for("both actors past their prefill share", T, || past_prefill(id)).unwrap_or_else(|e| panic!("{e}\n{}", log()));
    }
    kill9(local_pid(&run, "learner").expect("learner pid"));
    let status = finish(&mut first, "local.sh to stop after the learner died", log);
    assert!(!status.success(), "the run must stop when the learner dies\n{}", log());
    assert!(!run.join("finished").exists(), "a run stopped short of its budget is marked finished");
    let on_disk_before = episodes_on_disk(&run);
    // Before the second launch, which writes its own pids/ into the same run.
    drop(first);

    let mut second = local(tmp.path(), &run, true, STEPS, &["--set", "learner.max_ahead_steps=2048"]);
    let status = finish(&mut second, "the resumed run to finish", log);
    let text = log();
    assert!(status.success(), "{text}");
    assert!(run.join("finished").exists(), "the run went to its budget but is not marked finished\n{text}");
    assert_eq!(text.matches("restart #").count(), 3, "{text}");

    let ls: LearnerStats = read_json(&run.join("stats/learner.json")).unwrap();
    let on_disk = episodes_on_disk(&run);
    // Every episode on disk is in the replay, and nothing else is: the digests agree.
    assert_eq!(ls.replay_digest, on_disk["digest"].as_u64().unwrap(), "replay vs disk: {on_disk}");
    assert_eq!(ls.replay_steps, on_disk["steps"].as_u64().unwrap());
    assert!(on_disk["episodes"].as_u64() > on_disk_before["episodes"].as_u64(), "the resumed run added episodes");
    assert!(ls.env_steps >= ls.replay_steps, "step counter {} < steps on disk {}", ls.env_steps, ls.replay_steps);
    assert!(!run.join("pids").exists());
    // The resumed actors' earlier incarnations made their share of the random prefill: they act
    // with the policy as soon as weights arrive, instead of feeding the replay random steps again.
    for id in 0..2 {
        let a: common::stats::ActorStats = read_json(&run.join(format!("stats/actor-{id}.json"))).unwrap();
        assert_eq!(a.prefill_steps, 0, "actor {id} redid the prefill after the resume: {a:?}");
        assert!(a.policy_steps > 0, "actor {id} never acted with the policy: {a:?}");
    }
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(config.contains("entropy = 0.0004"), "the resumed run lost the first launch's --set:\n{config}");
}

/// Starts a run, waits until the learner trains, sends `signal` to local.sh's process group (as a
/// terminal does to its foreground group) and checks that the learner still saw one signal only
/// (the supervisor's): it drains, writes its episodes and checkpoints its last update, and no
/// process of the run is left.
fn stop_by_signal_to_the_group(signal: i32) {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let log = || std::fs::read_to_string(tmp.path().join("local.log")).unwrap_or_default();
    let mut l = local(tmp.path(), &run, false, "100000", &[]);
    let trained = || read_json::<LearnerStats>(&run.join("stats/learner.json")).map(|s| s.updates).unwrap_or(0);
    wait_for("the learner to train", T, || (trained() >= 5).then_some(())).unwrap_or_else(|e| panic!("{e}\n{}", log()));
    let learner = local_pid(&run, "learner").expect("learner pid");
    // SAFETY: kill(2) of the process group this test's child leads.
    assert_eq!(unsafe { libc::kill(-(l.child.id() as i32), signal) }, 0);
    let status = finish(&mut l, "local.sh to stop", log);
    assert!(status.success(), "{status}\n{}", log());
    let learner_log = std::fs::read_to_string(run.join("logs/learner.log")).unwrap();
    assert!(learner_log.contains("learner stopped"), "the learner did not stop in order:\n{learner_log}");
    let saved: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint/state.json")).unwrap()).unwrap();
    let last = read_json::<LearnerStats>(&run.join("stats/learner.json")).unwrap();
    assert_eq!(saved["updates"].as_u64(), Some(last.updates), "the last checkpoint is not the learner's last update: {saved}");
    // SAFETY: signal 0 only asks whether the process exists.
    assert_ne!(unsafe { libc::kill(learner, 0) }, 0, "the learner outlived local.sh");
    assert!(!run.join("finished").exists(), "a run stopped by a signal is marked finished");
}

#[test]
fn ctrl_c_to_local_sh_s_process_group_stops_the_learner_in_order() {
    stop_by_signal_to_the_group(libc::SIGINT);
}

#[test]
fn a_closed_terminal_stops_the_run_in_order() {
    stop_by_signal_to_the_group(libc::SIGHUP);
}
