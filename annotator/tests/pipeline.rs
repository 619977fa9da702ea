//! The commands end to end on the tiny preset (the short version of the documented cpu-preset
//! experiment): collect → annotate → train → eval, each resumable, with a loose bound on the
//! held-out MSE.

use annotator::dataset::{Layout, Split};
use common::config::Config;
use world::TaskKind;

#[test]
fn collect_annotate_train_eval_and_resume() {
    tch::set_num_threads(1);
    let dir = tempfile::tempdir().unwrap();
    let cfg = Config::load(Some("tiny"), None, &[format!("run.dir={:?}", dir.path().display().to_string()), "annotator.epochs=6".into()]).unwrap();
    let tasks = [TaskKind::Log];
    annotator::collect::collect(&cfg, &tasks).unwrap();
    annotator::annotate::annotate(&cfg, &tasks).unwrap();
    let layout = Layout::new(dir.path());
    assert_eq!(layout.labelled_parts(TaskKind::Log, Split::Train).len(), 3);
    let stamp = |p: std::path::PathBuf| std::fs::metadata(p).unwrap().modified().unwrap();
    let before = stamp(layout.labels(TaskKind::Log, Split::Train, 0));
    // Resuming does nothing when everything is there.
    annotator::collect::collect(&cfg, &tasks).unwrap();
    annotator::annotate::annotate(&cfg, &tasks).unwrap();
    assert_eq!(before, stamp(layout.labels(TaskKind::Log, Split::Train, 0)));

    let ck = annotator::train::train(&cfg, &tasks).unwrap();
    assert_eq!((ck.epoch, ck.losses.len()), (6, 6));
    assert!(ck.losses[5] < ck.losses[0], "loss did not fall: {:?}", ck.losses);
    let again = annotator::train::train(&cfg, &tasks).unwrap();
    assert_eq!(again.losses, ck.losses, "a finished training resumes as done");

    let m = annotator::eval::eval(&cfg, &[], annotator::dataset::Split::Heldout).unwrap();
    assert_eq!(m.len(), 1);
    eprintln!("{m:?}");
    assert!(m[0].frames == 16 && m[0].mse < 0.05, "{m:?}");
    assert!(layout.eval_dir().join("strip-log.png").is_file() && layout.eval_dir().join("metrics.json").is_file());
}
