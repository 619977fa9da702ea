//! Annotation quality on frames rendered by the built-in world: with the target in view the map
//! peaks on a target pixel; without it the map is flat and low.

use annotator::annotate::Annotator;
use annotator::collect::collect_part;
use annotator::dataset::Split;
use annotator::fuse::peak;
use common::config::Config;
use world::TaskKind;

/// Target "in view": at least this share of the frame's pixels (a handful of distant pixels is
/// below what a 15 % window can localise).
const IN_VIEW: f32 = 0.01;

fn cfg(extra: &[&str]) -> Config {
    let mut set: Vec<String> =
        vec!["world.render_width=128".into(), "world.render_height=80".into(), "annotator.collect_every=3".into(), "annotator.collect_episode_steps=30".into()];
    set.extend(extra.iter().map(|s| s.to_string()));
    // ANN_SET="annotator.blur_scale=0.5;..." tries other settings without a rebuild.
    set.extend(std::env::var("ANN_SET").unwrap_or_default().split(';').filter(|s| !s.is_empty()).map(String::from));
    Config::load(Some("tiny"), None, &set).unwrap()
}

/// Frames with the target in view and those among them whose map peaks on a target pixel or
/// within 3 px of one (`tally` asserts that frames without a target get a flat, low map).
struct Tally {
    with: usize,
    on: usize,
    near: usize,
    clips_per_frame: f64,
}

#[test]
fn map_peaks_on_the_target_and_is_flat_without_it() {
    let t = tally(&cfg(&[]));
    // Measured with the defaults (the 15 % level and the 7.5 % fine level, even positions):
    // 121/128 exactly on a target pixel, 128/128 within 3 px; 468/493 and 493/493 over
    // ANN_PART=0..3, 416/437 on the held-out parts 4..7 (session 22). The paper's single 9×9 level
    // (annotator.fine_window_frac=0, annotator.even_positions=false) gives 93/128 here.
    assert!(t.on as f64 >= 0.9 * t.with as f64, "peak on target in {}/{}", t.on, t.with);
    assert!((t.on + t.near) as f64 >= 0.97 * t.with as f64, "peak within 3 px of the target in {}/{}", t.on + t.near, t.with);
    assert_eq!(t.clips_per_frame, 370.0);
}

/// Coarse to fine (annotator.fine_top_k) keeps the fine level's accuracy for far fewer clips.
#[test]
fn coarse_to_fine_scores_fewer_clips_and_still_peaks_on_the_target() {
    let t = tally(&cfg(&["annotator.fine_top_k=4"]));
    // Measured: the same 121/128 on a target pixel as both levels whole (128/128 within 3 px),
    // 469/493 over ANN_PART=0..3 and 416/437 over 4..7, for ≈ 110 clips a frame instead of 370
    // (docs/annotator.md).
    assert!(t.on as f64 >= 0.9 * t.with as f64, "peak on target in {}/{}", t.on, t.with);
    assert!((t.on + t.near) as f64 >= 0.97 * t.with as f64, "peak within 3 px of the target in {}/{}", t.on + t.near, t.with);
    assert!(t.clips_per_frame < 0.5 * 370.0, "{} clips a frame", t.clips_per_frame);
}

fn tally(cfg: &Config) -> Tally {
    let mut ann = Annotator::new(&cfg.annotator).unwrap();
    let mut frames = 0;
    let (mut with, mut on, mut without) = (0, 0, 0);
    let mut misses = Vec::new();
    for task in [TaskKind::Log, TaskKind::Water, TaskKind::Sand] {
        // ANN_PART=n scores other frames (other world seeds), to check a setting away from the
        // frames it was chosen on.
        let part = std::env::var("ANN_PART").ok().and_then(|p| p.parse().ok()).unwrap_or(0);
        let samples = collect_part(cfg, task, Split::Train, part, 150, || {}).unwrap();
        frames += samples.len();
        for s in &samples {
            let (w, h) = (s.meta.width as usize, s.meta.height as usize);
            let map = ann.annotate_sample(task, s).unwrap();
            let fill = s.semantic.iter().filter(|&&c| c == task.target_class()).count() as f32 / (w * h) as f32;
            let (lo, hi) = map.iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
            if fill == 0.0 {
                without += 1;
                assert!(hi - lo < 1e-4 && hi < 0.05, "{task} frame {} without target: map {lo}..{hi}", s.meta.index);
            } else if fill >= IN_VIEW {
                with += 1;
                let (x, y) = peak(&map, w);
                if s.semantic[y * w + x] == task.target_class() {
                    on += 1;
                } else {
                    let d = (0..w * h)
                        .filter(|&i| s.semantic[i] == task.target_class())
                        .map(|i| ((i % w) as i64 - x as i64).abs().max(((i / w) as i64 - y as i64).abs()))
                        .min()
                        .unwrap();
                    misses.push((task, s.meta.index, fill, d));
                    if std::env::var("ANN_DUMP").is_ok() {
                        let mut img = image::RgbImage::new(w as u32 * 2, h as u32);
                        for i in 0..w * h {
                            img.put_pixel((i % w) as u32, (i / w) as u32, image::Rgb([s.rgb[3 * i], s.rgb[3 * i + 1], s.rgb[3 * i + 2]]));
                            let g = (map[i] * 255.0) as u8;
                            let t = if s.semantic[i] == task.target_class() { 255 } else { 0 };
                            img.put_pixel((w + i % w) as u32, (i / w) as u32, image::Rgb([g, g, t]));
                        }
                        img.put_pixel((w + x) as u32, y as u32, image::Rgb([255, 0, 0]));
                        img.save(format!("/tmp/ann-miss-{task}-{}.png", s.meta.index)).unwrap();
                    }
                }
            }
        }
    }
    let near = misses.iter().filter(|m| m.3 <= 3).count();
    eprintln!("within 3 px: {}", on + near);
    eprintln!("target in view: {with} frames, peak on target {on}; no target: {without}; misses {misses:?}");
    assert!(with >= 15 && without >= 5, "too few frames of each kind: {with} with, {without} without");
    let clips_per_frame = ann.clips_scored() as f64 / frames as f64;
    eprintln!("{clips_per_frame} clips a frame");
    Tally { with, on, near, clips_per_frame }
}

/// With every first-level window among the best, every fine window is scored: the maps are the
/// two levels' whole, bit for bit.
#[test]
fn coarse_to_fine_with_every_window_refined_is_the_whole_map() {
    let (whole, all) = (cfg(&[]), cfg(&["annotator.fine_top_k=81"]));
    let (mut a, mut b) = (Annotator::new(&whole.annotator).unwrap(), Annotator::new(&all.annotator).unwrap());
    for s in &collect_part(&whole, TaskKind::Log, Split::Train, 0, 20, || {}).unwrap() {
        assert_eq!(a.annotate_sample(TaskKind::Log, s).unwrap(), b.annotate_sample(TaskKind::Log, s).unwrap());
    }
    assert_eq!(a.clips_scored(), b.clips_scored());
}
