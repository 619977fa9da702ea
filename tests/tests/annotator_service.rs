//! Actors and the annotator as real processes: the actor asks for a map every step, and an
//! annotator killed with kill -9 makes actors wait (with a clear log line) until it is back.

use common::stats::{read_json, LearnerStats};
use std::time::Duration;
use tests::{wait_for, Run};

const T: Duration = Duration::from_secs(180);

fn received(run: &Run) -> u64 {
    read_json::<LearnerStats>(&run.stats_path("learner")).map(|s| s.from.values().map(|f| f.short).sum()).unwrap_or(0)
}

#[test]
fn actors_wait_for_a_restarted_annotator() {
    let mut run = Run::new("annsvc", 1);
    run.extra.retain(|e| !e.starts_with("actor.use_annotator"));
    run.extra.push("learner.max_ahead_steps=1000000000".into());
    run.spawn_learner().unwrap();
    run.spawn("annotator", "annotator", &[]).unwrap();
    run.spawn_actor(0, &[]).unwrap();
    wait_for("tuples while the annotator answers", T, || (received(&run) > 50).then_some(())).unwrap_or_else(|e| panic!("{e}\n{}", run.log("actor-0")));
    assert!(run.log("actor-0").contains("no trained U-Net"), "untrained annotator → NOT_READY is reported once:\n{}", run.log("actor-0"));

    run.signal("annotator", libc::SIGKILL).unwrap();
    run.wait("annotator", T).unwrap();
    wait_for("the actor to say it waits", T, || run.log("actor-0").contains("no answer from the annotator").then_some(())).unwrap();
    // The learner's stats file lags by up to a second; let it catch up with what was sent.
    std::thread::sleep(Duration::from_millis(2500));
    let paused = received(&run);
    std::thread::sleep(Duration::from_secs(2));
    assert!(received(&run) <= paused + 2, "the actor must wait, not act without maps");
    assert!(run.is_running("actor-0"));

    run.spawn("annotator", "annotator", &[]).unwrap();
    wait_for("the actor to continue", T, || (received(&run) > paused + 50).then_some(())).unwrap_or_else(|e| panic!("{e}\n{}", run.log("actor-0")));
    run.stop("actor-0", T).unwrap();
    run.stop("annotator", T).unwrap();
    run.stop("learner", T).unwrap();
}
