//! Bad input gets one clear line naming what is wrong and a non-zero exit, never a panic.

use std::process::Command;
use tests::{workspace_root, Run};

fn fails_with(run: &Run, name: &str, args: &[&str], needles: &[&str]) {
    let out = run.output(name, args).unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{name} {args:?} succeeded");
    assert!(!err.contains("panicked"), "panic: {err}");
    let last = err.lines().rfind(|l| l.starts_with("error")).unwrap_or_else(|| panic!("no error line in: {err}"));
    for n in needles {
        assert!(last.contains(n), "{n:?} not in {last:?}");
    }
}

/// `bin command --run-dir <a dir that does not exist>` fails with an error line naming the dir
/// and `what` it lacks.
fn refuses_missing_run_dir(run: &Run, bin: &str, command: &str, what: &str) {
    let missing = run.path().join("no-such-run");
    let out = Command::new(tests::bin(bin)).args([command, "--run-dir"]).arg(&missing).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && !err.contains("panicked"), "{err}");
    assert!(err.lines().any(|l| l.starts_with("error") && l.contains("no-such-run") && l.contains(what)), "{err}");
}

fn config_file(run: &Run, text: &str) -> String {
    let p = run.path().join("bad.toml");
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn unknown_key() {
    let run = Run::new("badkey", 1);
    let f = config_file(&run, "[replay]\nbatchsize = 4\n");
    fails_with(&run, "learner", &["--config", &f], &["batchsize", "replay"]);
    fails_with(&run, "actor", &["--id", "0", "--config", &f], &["batchsize"]);
}

#[test]
fn wrong_type() {
    let run = Run::new("badtype", 1);
    let f = config_file(&run, "[learner]\ntrain_ratio = \"lots\"\n");
    fails_with(&run, "learner", &["--config", &f], &["learner.train_ratio", "lots"]);
}

#[test]
fn impossible_value() {
    let run = Run::new("badval", 1);
    fails_with(&run, "learner", &["--set", "replay.seq_len=1"], &["replay.seq_len = 1"]);
    fails_with(&run, "actor", &["--id", "0", "--set", "world.task=\"diamonds\""], &["world.task", "diamonds"]);
    fails_with(&run, "annotator", &["--set", "actor.count=0"], &["actor.count = 0"]);
}

#[test]
fn too_little_shared_memory() {
    let run = Run::new("shm", 1);
    // A queue this deep needs far more than any /dev/shm has: the check must refuse before mapping.
    fails_with(&run, "learner", &["--set", "transport.subscriber_buffer=1000000"], &["too little shared memory", "MiB"]);
}

#[test]
fn missing_libtorch() {
    let out = Command::new(workspace_root().join("deploy/setup.sh"))
        .arg("--check")
        .env("LSI_LIBTORCH", "/nonexistent/libtorch")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("libtorch not found at /nonexistent/libtorch"), "{err}");
}

#[test]
fn actor_modes_name_what_is_missing() {
    let run = Run::new("badactor", 1);
    fails_with(&run, "actor", &[], &["--id"]);
    fails_with(&run, "actor", &["--id", "0", "--set", "actor.zoom_rule=\"sometimes\""], &["actor.zoom_rule", "sometimes"]);
    refuses_missing_run_dir(&run, "actor", "eval", "config");
}

#[test]
fn learner_plots_names_a_dir_without_metrics() {
    refuses_missing_run_dir(&Run::new("badplots", 1), "learner", "plots", "metrics");
}

#[test]
fn learner_compare_names_the_run_without_the_metric() {
    let run = Run::new("badcompare", 1);
    let out = run.path().join("cmp.png").display().to_string();
    let missing = format!("lost={}", run.path().join("no-such-run").display());
    fails_with(&run, "learner", &["compare", "--run", &missing, "--out", &out], &["no-such-run", "metrics.jsonl"]);
    fails_with(&run, "learner", &["compare", "--run", "nolabel", "--out", &out], &["LABEL=RUN_DIR"]);
}

/// `deploy/local.sh ARGS` with no binaries to start: its exit code and stderr.
fn local_sh(args: &[&std::ffi::OsStr]) -> (Option<i32>, String) {
    let (code, _, err) = deploy_script("local.sh", args);
    (code, err)
}

/// `deploy/SCRIPT ARGS` with no binaries to start: its exit code, stdout and stderr.
fn deploy_script(script: &str, args: &[&std::ffi::OsStr]) -> (Option<i32>, String, String) {
    let out = Command::new(workspace_root().join("deploy").join(script)).args(args).env("LSI_BIN_DIR", "/nonexistent").output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn os<'a>(args: &[&'a str]) -> Vec<&'a std::ffi::OsStr> {
    args.iter().map(|a| std::ffi::OsStr::new(*a)).collect()
}

#[test]
fn local_sh_refuses_bad_flags() {
    for (args, needle) in [
        (vec!["--actors", "zero"], "--actors"),
        (vec!["--resume"], "--resume"),
        (vec!["--continue"], "--continue"),
        (vec!["--bogus"], "--bogus"),
    ] {
        let (code, err) = local_sh(&os(&args));
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn local_sh_refuses_to_start_a_new_run_over_an_earlier_one() {
    // What a stopped run leaves: a checkpoint, or episodes written before its first checkpoint.
    let tmp = tempfile::tempdir().unwrap();
    let with_checkpoint = tmp.path().join("a");
    std::fs::create_dir_all(with_checkpoint.join("checkpoint")).unwrap();
    std::fs::write(with_checkpoint.join("checkpoint/state.json"), "{}").unwrap();
    let with_episodes = tmp.path().join("b");
    std::fs::create_dir_all(with_episodes.join("episodes")).unwrap();
    std::fs::write(with_episodes.join("episodes/a000-e1-00010.mcap"), b"").unwrap();
    for run in [&with_checkpoint, &with_episodes] {
        let (code, err) = local_sh(&["--run-dir".as_ref(), run.as_os_str()]);
        assert_eq!(code, Some(2), "{}: {err}", run.display());
        assert!(err.contains("already holds a run") && err.contains("--resume"), "{}: {err}", run.display());
        // --continue (experiment.sh's) resumes it instead and goes on to start the binaries.
        let (_, err) = local_sh(&["--continue".as_ref(), "--run-dir".as_ref(), run.as_os_str()]);
        assert!(err.contains("continuing the run") && err.contains("/nonexistent/"), "{}: {err}", run.display());
    }
    // A dir with neither (an annotator pipeline stopped early) gets past the check: local.sh goes
    // on to start the binaries, which are not there.
    let fresh = tmp.path().join("c");
    std::fs::create_dir_all(fresh.join("episodes")).unwrap();
    let (_, err) = local_sh(&["--run-dir".as_ref(), fresh.as_os_str()]);
    assert!(!err.contains("already holds a run") && err.contains("/nonexistent/"), "{err}");
}

#[test]
fn local_sh_resume_refuses_another_task() {
    // A run dir as a stopped run leaves it: its config.toml and a checkpoint dir.
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    std::fs::create_dir_all(run.join("checkpoint")).unwrap();
    std::fs::write(run.join("config.toml"), "preset = \"cpu\"\n\n[run]\nseed = 0\n\n[world]\ntask = \"wool\"\n").unwrap();
    for (args, needle) in [(["--task", "log"], "task wool, not log"), (["--preset", "tiny"], "preset cpu, not tiny")] {
        let mut all = os(&["--resume", "--run-dir"]);
        all.push(run.as_os_str());
        all.extend(os(&args));
        let (code, err) = local_sh(&all);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn cpu_share_sh_names_bad_input_and_measures_a_run_s_processes() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    for (args, needle) in [
        (os(&["--seconds", "1"]), "--run-dir is required".to_owned()),
        (vec![std::ffi::OsStr::new("--run-dir"), run.as_os_str()], format!("{}/logs/learner.log not found", run.display())),
        (vec![std::ffi::OsStr::new("--run-dir"), run.as_os_str(), "--seconds".as_ref(), "0".as_ref()], "--seconds must be".to_owned()),
        (os(&["--bogus"]), "--bogus".to_owned()),
    ] {
        let (code, _, err) = deploy_script("cpu-share.sh", &args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(&needle), "{args:?}: {err}");
    }
    std::fs::create_dir_all(run.join("logs")).unwrap();
    std::fs::write(run.join("logs/learner.log"), "x INFO tuples received\n").unwrap();
    let (code, _, err) = deploy_script("cpu-share.sh", &[std::ffi::OsStr::new("--run-dir"), run.as_os_str()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("has not trained yet"), "{err}");
    // A busy process started with the run dir, as the run's processes are: it is found and its CPU counted.
    std::fs::write(run.join("logs/learner.log"), "2026-12-18T00:00:00Z  INFO trained updates=5 env_steps=80 model_loss=\"1\"\n").unwrap();
    let mut busy = Command::new("python3").args(["-c", "while True: pass", "--run-dir"]).arg(&run).spawn().unwrap();
    // A python3 shim (pyenv) is a chain of shell scripts before the interpreter: measure that.
    let exe = format!("/proc/{}/exe", busy.id());
    let is_python = || std::fs::read_link(&exe).ok().filter(|p| p.to_string_lossy().contains("python")).map(|_| ());
    tests::wait_for("python3 to start", std::time::Duration::from_secs(30), is_python).unwrap();
    let (code, out, err) = deploy_script("cpu-share.sh", &[std::ffi::OsStr::new("--run-dir"), run.as_os_str(), "--seconds".as_ref(), "2".as_ref()]);
    busy.kill().unwrap();
    busy.wait().unwrap();
    assert_eq!(code, Some(0), "{err}");
    // One row for it (named after its program, which a python3 shim may rename), then the total.
    let rows: Vec<&str> = out.lines().skip(3).collect();
    assert!(rows.len() == 2 && rows[1].starts_with("| all |"), "{out}");
    let row = rows[0];
    let cpu: f64 = row.split('|').nth(2).unwrap().trim().parse().unwrap();
    assert!(cpu > 0.05 && cpu < 2.5, "busy process measured at {cpu} CPU s in 2 s: {out}");
    assert!(out.starts_with("window ") && out.contains(" s: 0 updates"), "{out}");
}

#[test]
fn experiment_sh_does_not_evaluate_a_run_stopped_before_its_budget() {
    // local.sh exits 0 when a signal stops it; what tells a finished run is its `finished` mark.
    let tmp = tempfile::tempdir().unwrap();
    let stopped = tmp.path().join("stopped-local.sh");
    std::fs::write(&stopped, "#!/bin/sh\necho \"stopped early: $*\"\nexit 0\n").unwrap();
    std::fs::set_permissions(&stopped, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let out_dir = tmp.path().join("exp");
    let out = Command::new(workspace_root().join("deploy/experiment.sh"))
        .args(["--tasks", "log", "--seeds", "0", "--steps", "100", "--out"])
        .arg(&out_dir)
        .env("LSI_LOCAL_SH", &stopped)
        .env("LSI_BIN_DIR", "/nonexistent")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("log-ls-imagine-s0 stopped before its 100 env steps") && err.contains("run the same command again"), "{err}");
    assert!(!out_dir.join("log-ls-imagine-s0/eval.done").exists() && !out_dir.join("eval").exists(), "an unfinished run was evaluated");
    let log = std::fs::read_to_string(out_dir.join("log-ls-imagine-s0.log")).unwrap();
    assert!(log.contains("--continue") && log.contains("run.seed=0"), "{log}");
}
