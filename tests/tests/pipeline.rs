//! The actor → learner tuple pipeline over real iceoryx2 services, with real OS processes.

use common::stats::{read_json, ActorStats, LearnerStats};
use std::time::Duration;
use tests::{bin, wait_for, Run};

/// These tests are about transport, not training: the train-ratio limiter must not hold actors.
fn transport_run(test: &str, actors: usize) -> Run {
    let mut run = Run::new(test, actors);
    run.extra.push("learner.max_ahead_steps=1000000000".into());
    run
}

const T: Duration = Duration::from_secs(120);

fn actor_stats(run: &Run, id: usize) -> ActorStats {
    read_json(&run.stats_path(&format!("actor-{id}"))).expect("actor stats")
}

fn learner_stats(run: &Run) -> Option<LearnerStats> {
    read_json(&run.stats_path("learner")).ok()
}

/// N actors run a fixed number of steps; every tuple they sent reaches the learner exactly once,
/// intact, and the replay reloaded from the MCAP episodes equals what the learner held in memory.
fn exactly_once(n: usize, test: &str) {
    let mut run = transport_run(test, n);
    run.spawn_learner().unwrap();
    for id in 0..n {
        run.spawn_actor(id, &["--max-steps", "300", "--fake-long-every", "10"]).unwrap();
    }
    for id in 0..n {
        assert_eq!(run.wait(&format!("actor-{id}"), T).unwrap(), Some(0), "{}", run.log(&format!("actor-{id}")));
    }
    // Everything sent is queued in the learner's subscriber by now; let it drain, then stop it.
    let sent: u64 = (0..n).map(|id| { let s = actor_stats(&run, id); s.sent_short + s.sent_long + s.sent_patch }).sum();
    wait_for("the learner to count every tuple", T, || {
        learner_stats(&run).filter(|s| s.from.values().map(|f| f.short + f.long + f.patch).sum::<u64>() == sent)
    })
    .unwrap_or_else(|e| panic!("{e}\n{}", run.log("learner")));
    run.stop("learner", T).unwrap();

    let ls = learner_stats(&run).unwrap();
    assert_eq!(ls.from.len(), n, "one entry per actor incarnation: {:?}", ls.from.keys());
    for id in 0..n {
        let a = actor_stats(&run, id);
        let key = format!("{}-{:016x}", id, a.incarnation);
        let r = &ls.from[&key];
        assert_eq!((r.short, r.long, r.patch), (a.sent_short, a.sent_long, a.sent_patch), "actor {id}");
        assert_eq!((r.duplicates, r.gaps), (0, 0), "actor {id}");
        assert!(a.sent_short > 300 && a.sent_long > 0 && a.sent_patch > 0, "{a:?}");
        // The system's path: pixels into the learner's shared slots, all but the few tuples
        // sent before the learner's announcement reached the actor.
        assert!(a.sent_in_slots * 10 > (a.sent_short + a.sent_long) * 9, "{a:?}");
    }
    assert_eq!(ls.bad_messages, 0, "checksums");
    assert_eq!(ls.rejected_by_replay, 0, "{}", run.log("learner"));
    let steps: u64 = (0..n).map(|id| actor_stats(&run, id).sent_short).sum();
    assert_eq!(ls.replay_steps, steps);

    // Reload the run's MCAP episodes into a fresh replay: the same content, bit for bit.
    let out = std::process::Command::new(bin("learner"))
        .args(["digest", &run.path().join("episodes").display().to_string()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let d: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(d["steps"].as_u64(), Some(steps));
    assert_eq!(d["digest"].as_u64(), Some(ls.replay_digest), "reloaded replay differs from memory");
}

#[test]
fn exactly_once_one_actor() {
    exactly_once(1, "once1");
}

#[test]
fn exactly_once_four_actors() {
    exactly_once(4, "once4");
}

/// kill -9 of one actor mid-stream: the learner keeps running, the others keep flowing, and a
/// restarted actor with the same id reconnects.
#[test]
fn killed_actor_does_not_stop_the_others_and_reconnects() {
    let mut run = transport_run("kill9", 3);
    run.spawn_learner().unwrap();
    for id in 0..3 {
        run.spawn_actor(id, &[]).unwrap();
    }
    let count = |run: &Run, actor: u32| -> u64 {
        learner_stats(run).map(|s| s.from.values().filter(|f| f.actor == actor).map(|f| f.short).sum()).unwrap_or(0)
    };
    wait_for("all three actors flowing", T, || ((0..3).all(|a| count(&run, a) > 50)).then_some(())).unwrap();
    run.signal("actor-1", libc::SIGKILL).unwrap();
    assert_eq!(run.wait("actor-1", T).unwrap(), None, "killed by a signal");
    let (a0, a2) = (count(&run, 0), count(&run, 2));
    wait_for("the others to keep flowing", T, || (count(&run, 0) > a0 + 50 && count(&run, 2) > a2 + 50).then_some(())).unwrap();
    assert!(run.is_running("learner"), "{}", run.log("learner"));

    run.spawn_actor(1, &[]).unwrap();
    wait_for("the restarted actor to reach the learner", T, || {
        learner_stats(&run).filter(|s| s.from.values().filter(|f| f.actor == 1 && f.short > 20).count() == 2)
    })
    .unwrap_or_else(|e| panic!("{e}\n{}", run.log("actor-1")));
    for id in 0..3 {
        run.stop(&format!("actor-{id}"), T).unwrap();
    }
    run.stop("learner", T).unwrap();
    let ls = learner_stats(&run).unwrap();
    assert!(ls.from.values().all(|f| f.duplicates == 0 && f.gaps == 0), "{:?}", ls.from);
    assert_eq!(ls.bad_messages, 0);
    // The restarted actor went on taking the dead one's grants: every note was accepted.
    assert_eq!(ls.rejected_by_replay, 0, "{}", run.log("learner"));
    assert!(actor_stats(&run, 1).sent_in_slots > 0, "{:?}", actor_stats(&run, 1));
}
