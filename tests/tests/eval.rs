//! `actor eval` sharded over processes gives the table of one process: every episode is seeded
//! by its index, so K shards run the same episodes, and `actor eval-merge` adds them up exactly.
use std::process::{Command, Output};
use tests::Run;

fn actor(args: &[&str]) -> Output {
    Command::new(tests::bin("actor"))
        .args(args)
        .env("OMP_NUM_THREADS", "1")
        .output()
        .unwrap()
}

fn summary(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(
        &std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

#[test]
fn sharded_evaluation_equals_one_process() {
    let mut run = Run::new("eval", 1);
    // Short episodes on the water task, where the random policy succeeds now and then, so the
    // counts compared below are not all zero or all max steps.
    run.extra
        .extend(["world.task=\"water\"".into(), "world.max_steps=300".into()]);
    let cfg = run.output("learner", &["check-config"]).unwrap();
    assert!(
        cfg.status.success(),
        "{}",
        String::from_utf8_lossy(&cfg.stderr)
    );
    std::fs::write(run.path().join("config.toml"), &cfg.stdout).unwrap();
    let dir = run.path().display().to_string();
    let eval = |out: &str, extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--run-dir",
            &dir,
            "--policy",
            "random",
            "--episodes",
            "5",
            "--label",
            "random",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        let o = actor(&args);
        assert!(
            o.status.success(),
            "actor {args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    let one = format!("{dir}/one");
    let two = format!("{dir}/two");
    eval(&one, &[]);
    eval(&two, &["--shard", "1", "--shards", "2"]);

    // One shard missing: a clear error naming it, no table.
    let merge = |out: &str| {
        actor(&[
            "eval-merge",
            "--out",
            out,
            "--label",
            "random",
            "--shards",
            "2",
        ])
    };
    let o = merge(&two);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("shard 0 of 2"), "{err}");
    assert!(!run.path().join("two/random.json").exists());

    eval(&two, &["--shard", "0", "--shards", "2"]);
    let o = merge(&two);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (
        summary(&run.path().join("one/random.json")),
        summary(&run.path().join("two/random.json")),
    );
    for key in [
        "episodes",
        "successes",
        "success_rate",
        "mean_steps",
        "mean_return",
        "seed_base",
    ] {
        assert_eq!(
            a[key], b[key],
            "{key}: one process {a} against two shards {b}"
        );
    }
    assert_eq!(a["episodes"], 5);
    assert!(run.path().join("two/results.md").exists());
    assert!(
        std::fs::read_dir(run.path().join("two/shards"))
            .unwrap()
            .next()
            .is_none(),
        "the merged shard files are removed"
    );
    // A shard index outside the shards is refused before any episode runs.
    let o = actor(&[
        "eval",
        "--run-dir",
        &dir,
        "--policy",
        "random",
        "--shard",
        "2",
        "--shards",
        "2",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--shard 2 --shards 2"),
        "{err}"
    );
}
