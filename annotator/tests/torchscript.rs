//! The `torchscript` scorer: a committed TorchScript fixture (tests/fixtures/green_scorer.pt, made
//! by `examples/make_scorer_fixture.rs`) scores zoom clips by their greenness; the fused map must
//! peak on the green patch of a synthetic frame, and a wrong model is a clear error.

use annotator::annotate::Annotator;
use annotator::fuse::peak;
use annotator::scorer::ScoreInput;
use common::config::Config;
use world::TaskKind;

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/green_scorer.pt");

fn cfg(path: &str) -> Config {
    cfg_with(path, &[])
}

fn cfg_with(path: &str, extra: &[&str]) -> Config {
    let mut sets = vec!["annotator.scorer=\"torchscript\"".to_string(), format!("annotator.torchscript_path={path:?}")];
    sets.extend(extra.iter().map(|s| s.to_string()));
    Config::load(Some("tiny"), None, &sets).unwrap()
}

/// The fused map of a synthetic 48×30 frame with a green patch at x 30..40, y 18..26; asserts
/// that it peaks on the patch and is not flat, and returns the clips scored.
fn map_of_green_patch(cfg: &Config) -> usize {
    tch::set_num_threads(1);
    let (w, h) = (48, 30);
    let mut rgb = vec![40u8; w * h * 3];
    for y in 18..26 {
        for x in 30..40 {
            rgb[(y * w + x) * 3 + 1] = 230;
        }
    }
    let mut ann = Annotator::new(&cfg.annotator).unwrap();
    let map = ann.annotate(&ScoreInput { width: w, height: h, rgb: &rgb, semantic: &[], task: TaskKind::Log }).unwrap();
    let (x, y) = peak(&map, w);
    assert!((30..40).contains(&x) && (18..26).contains(&y), "peak at {x},{y}");
    let (lo, hi) = map.iter().fold((1f32, 0f32), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(hi - lo > 0.1, "map is flat: {lo}..{hi}");
    ann.clips_scored()
}

#[test]
fn torchscript_scorer_map_peaks_on_the_green_patch() {
    map_of_green_patch(&cfg(FIXTURE));
}

#[test]
fn torchscript_scorer_coarse_to_fine_peaks_on_the_patch_with_fewer_clips() {
    let whole = map_of_green_patch(&cfg(FIXTURE));
    let refined = map_of_green_patch(&cfg_with(FIXTURE, &["annotator.fine_top_k=4"]));
    assert!(refined * 2 < whole, "{refined} clips coarse to fine against {whole}");
}

#[test]
fn a_missing_or_wrong_model_is_a_clear_error() {
    let e = Annotator::new(&cfg("/nonexistent/model.pt").annotator).err().unwrap();
    assert!(format!("{e:#}").contains("cannot load the TorchScript scorer"), "{e:#}");
}
