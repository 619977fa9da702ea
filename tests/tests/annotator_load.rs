//! The map service under load, as real processes: an annotator serving a (randomly initialised,
//! tiny) U-Net and 4 client processes (`annotator probe`, each one actor).
//! - 4 processes with 3 requests in flight each: every request answered exactly once with its own
//!   seq, each map equal to one-at-a-time inference of the same frame (`probe --mode offline`);
//! - 4 processes on common's AffordanceClient (the actors' path) while the annotator is killed
//!   with SIGKILL and restarted: they block with a clear log line, then continue, and every map
//!   still equals one-at-a-time inference;
//! - malformed requests get error answers and the annotator keeps serving.

use serde_json::Value;
use std::path::Path;
use std::time::Duration;
use tests::{wait_for, Run};

const T: Duration = Duration::from_secs(60);
const ACTORS: usize = 4;
const FRAMES: &str = "60";
/// `affordance_error` codes (common::service), as the probe reports them.
const OK: u64 = 0;
const BAD_TASK: u64 = 2;
const BAD_SIZE: u64 = 3;

fn summary(out: &Path) -> Value {
    let mut p = out.as_os_str().to_owned();
    p.push(".json");
    serde_json::from_slice(&std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", Path::new(&p).display()))).unwrap()
}

/// Served u8 maps against one-at-a-time ones: batching may move a float map by ~1e-6, which can
/// flip the rounding of a pixel sitting on a quantisation boundary, never more than one level.
fn assert_same_maps(what: &str, served: &[u8], reference: &[u8]) {
    assert_eq!(served.len(), reference.len(), "{what}: map bytes");
    let mut differ = 0;
    for (i, (&a, &b)) in served.iter().zip(reference).enumerate() {
        assert!(a.abs_diff(b) <= 1, "{what}: byte {i} is {a}, one-at-a-time {b}");
        differ += (a != b) as usize;
    }
    assert!(differ * 10_000 <= served.len(), "{what}: {differ} of {} bytes off by one level", served.len());
}

fn probe(run: &mut Run, label: &str, actor: usize, mode: &str, extra: &[&str]) -> std::path::PathBuf {
    let out = run.path().join(format!("{label}.bin"));
    let mut args = vec!["probe", "--mode", mode, "--frames", FRAMES, "--tasks", "log,water", "--timeout-s", "90"];
    let (a, o) = (actor.to_string(), out.display().to_string());
    args.extend(["--actor", a.as_str(), "--out", o.as_str()]);
    args.extend(extra);
    run.spawn(label, "annotator", &args).unwrap();
    out
}

fn wait_ok(run: &mut Run, label: &str) {
    let code = run.wait(label, T).unwrap();
    assert_eq!(code, Some(0), "{label} failed:\n{}", run.log(label));
}

#[test]
fn four_processes_get_one_at_a_time_maps_across_an_annotator_restart() {
    let mut run = Run::new("annload", ACTORS);
    run.extra.retain(|e| !e.starts_with("actor.use_annotator"));
    let init = run.output("annotator", &["init", "--tasks", "log,water"]).unwrap();
    assert!(init.status.success(), "init: {}", String::from_utf8_lossy(&init.stderr));
    run.spawn("annotator", "annotator", &[]).unwrap();

    // One-at-a-time references, computed while the annotator starts.
    let refs: Vec<_> = (0..ACTORS).map(|i| probe(&mut run, &format!("ref-{i}"), i, "offline", &[])).collect();
    for i in 0..ACTORS {
        wait_ok(&mut run, &format!("ref-{i}"));
    }
    let refs: Vec<Vec<u8>> = refs.iter().map(|p| std::fs::read(p).unwrap()).collect();
    wait_for("the annotator to serve the U-Net", T, || run.log("annotator").contains("serving U-Net maps").then_some(()))
        .unwrap_or_else(|e| panic!("{e}\n{}", run.log("annotator")));

    // 1. Concurrent, pipelined: exactly one answer per request, equal to one-at-a-time maps.
    let outs: Vec<_> = (0..ACTORS).map(|i| probe(&mut run, &format!("load-{i}"), i, "pipelined", &["--in-flight", "3"])).collect();
    for (i, out) in outs.iter().enumerate() {
        wait_ok(&mut run, &format!("load-{i}"));
        let s = summary(out);
        assert_eq!(s["answered"], 60, "load-{i}: {s}");
        assert_eq!(s["duplicates"], 0, "load-{i}: {s}");
        assert_eq!(s["mismatched_seq"], 0, "load-{i}: {s}");
        assert_eq!(s["errors"], Value::Array(vec![]), "load-{i}: {s}");
        assert_same_maps(&format!("load-{i}"), &std::fs::read(out).unwrap(), &refs[i]);
    }

    // 2. Actors' client across a SIGKILL and restart of the annotator.
    let outs: Vec<_> = (0..ACTORS).map(|i| probe(&mut run, &format!("client-{i}"), i, "client", &["--pause-ms", "50"])).collect();
    let labels: Vec<String> = (0..ACTORS).map(|i| format!("client-{i}")).collect();
    wait_for("every client to get its first maps", T, || labels.iter().all(|l| run.log(l).contains("probe progress")).then_some(())).unwrap();
    run.signal("annotator", libc::SIGKILL).unwrap();
    run.wait("annotator", T).unwrap();
    wait_for("every client to say it waits", T, || labels.iter().all(|l| run.log(l).contains("no answer from the annotator")).then_some(()))
        .unwrap_or_else(|e| panic!("{e}\n{}", run.log("client-0")));
    for l in &labels {
        assert!(run.is_running(l), "{l} must block while no annotator answers:\n{}", run.log(l));
    }
    run.spawn("annotator", "annotator", &[]).unwrap();
    for (i, out) in outs.iter().enumerate() {
        wait_ok(&mut run, &labels[i]);
        let s = summary(out);
        assert_eq!(s["answered"], 60, "{}: {s}", labels[i]);
        assert_same_maps(&labels[i], &std::fs::read(out).unwrap(), &refs[i]);
    }

    // 3. Malformed requests: error answers, then a good request is still served.
    let out = probe(&mut run, "bad", 0, "bad", &[]);
    wait_ok(&mut run, "bad");
    let codes: Vec<u64> = summary(&out)["errors"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert_eq!(codes, [BAD_TASK, BAD_SIZE, BAD_SIZE, OK], "bad task, zero width, 300×200, then a good frame");
    assert!(run.is_running("annotator"), "a malformed request must not stop the annotator:\n{}", run.log("annotator"));
    run.stop("annotator", T).unwrap();
}
