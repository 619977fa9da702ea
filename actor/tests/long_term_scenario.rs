//! The long-term tuple on a scripted approach (issue: "with the scripted approach policy of the
//! world, in a deterministic scenario with a tree far in view: a long-term tuple is created, o′ is
//! a crop that contains the tree, and Δ′ is within ±30 % of the number of steps the agent really
//! needed to bring the tree to the same size in view").
//!
//! The agent stands on open flat ground facing a tree trunk and walks straight at it. A crop
//! zoomed k× shows the tree as it looks from k× nearer (pinhole camera), so "the same size in
//! view" is reached at the first step whose distance to the trunk is ≤ d₀/k. Maps come from the
//! annotator's virtual exploration with the semantic scorer — the labels the U-Net is trained to
//! reproduce — so the test needs no trained network.

use actor::affordance::{intrinsic_reward, jump_probability, zoom_crop, zoom_image, GForm, Gaussian, JumpThreshold, Kurtosis, Map, PendingPairs};
use annotator::annotate::Annotator;
use annotator::scorer::ScoreInput;
use common::config::Config;
use image::RgbImage;
use world::scripted::RandomPolicy;
use world::zoom::{crop_resize_labels, Rect};
use world::{blocks, Action, Env, TaskKind, WorldConfig};

const DISTANCE: i32 = 14;

#[derive(Debug)]
struct Outcome {
    zoom: f64,
    delta: Option<u32>,
    true_steps: Option<u32>,
    crop_fill: f64,
    frame_fill: f64,
    trunk_in_crop: f64,
}

fn fill(sem: &[u8], class: u8) -> f64 {
    sem.iter().filter(|&&c| c == class).count() as f64 / sem.len() as f64
}

/// A trunk base with open flat ground for `DISTANCE` blocks along one of the 4 axes, and that axis.
fn open_approach(env: &Env) -> Option<([i32; 3], (i32, i32))> {
    let w = env.world();
    let air = |x, y, z| w.get(x, y, z) == blocks::AIR;
    for &[x, y, z] in env.target_blocks() {
        if w.get(x, y - 1, z) == blocks::LOG {
            continue;
        }
        for (dx, dz) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let open = (1..=DISTANCE + 1).all(|k| {
                let (cx, cz) = (x + k * dx, z + k * dz);
                // Flat ground on the lane, nothing up to 3 blocks high (leaves may hang over near it).
                blocks::is_solid(w.get(cx, y - 1, cz)) && w.get(cx, y - 1, cz) != blocks::LEAVES && (0..3).all(|h| air(cx, y + h, cz))
            });
            if open {
                return Some(([x, y, z], (dx, dz)));
            }
        }
    }
    None
}

fn scenario(seed: u64) -> Option<Outcome> {
    let cfg = Config::default();
    let mut ann = Annotator::new(&cfg.annotator).expect("annotator");
    let mut env = Env::new(TaskKind::Log, WorldConfig::default()).expect("world");
    let class = TaskKind::Log.target_class();
    let mut map_of = |rgb: &[u8], sem: &[u8], w: usize, h: usize| {
        let input = ScoreInput { width: w, height: h, rgb, semantic: sem, task: TaskKind::Log };
        Map::new(w, h, ann.annotate(&input).expect("annotate"))
    };
    // The actor's dynamic threshold, from a random-policy stretch of the same world first.
    env.reset(seed);
    let (w, h) = (env.obs().frame.width, env.obs().frame.height);
    let mut threshold = JumpThreshold::default();
    let mut random = RandomPolicy::new(seed);
    for _ in 0..60 {
        let f = &env.obs().frame;
        threshold.observe(jump_probability(&map_of(&f.rgb, &f.semantic, w, h), Kurtosis::Raw));
        if env.step(random.act(&env)).expect("step").done {
            break;
        }
    }
    env.reset(seed);
    let ([tx, ty, tz], (dx, dz)) = open_approach(&env)?;
    let trunk = [tx as f32 + 0.5, tz as f32 + 0.5];
    let feet = [trunk[0] + (DISTANCE * dx) as f32, ty as f32, trunk[1] + (DISTANCE * dz) as f32];
    // Forward is (−sin yaw, cos yaw) in (x, z): face the trunk.
    let yaw = (dx as f32).atan2(-(dz as f32)).to_degrees();
    env.set_agent_pose(feet, yaw, 0.0);
    let dist = |env: &Env| {
        let p = env.agent().pos();
        ((p[0] - trunk[0]).powi(2) + (p[2] - trunk[1]).powi(2)).sqrt() as f64
    };
    let g = Gaussian::new(w, h);
    let f = env.obs().frame.clone();
    let m = map_of(&f.rgb, &f.semantic, w, h);
    // "Far": the trunks fill under 5 % of the view. The jump flag must fire there.
    if fill(&f.semantic, class) >= 0.05 || !threshold.observe(jump_probability(&m, Kurtosis::Raw)) {
        return None;
    }
    let crop = zoom_crop(&m, &g).expect("a high-affordance blob");
    let rgb = RgbImage::from_raw(w as u32, h as u32, f.rgb.clone()).unwrap();
    let z = zoom_image(&rgb, &crop, w, h, w as u32, h as u32);
    let rect = Rect { x: crop.x, y: crop.y, w: crop.w, h: crop.h };
    let zsem = crop_resize_labels(&f.semantic, w, h, rect);
    let zscore = intrinsic_reward(&map_of(z.as_raw(), &zsem, w, h), &g, false);
    let trunk_px = |x0: usize, y0: usize, x1: usize, y1: usize| (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).filter(|&(x, y)| f.semantic[y * w + x] == class).count();
    let trunk_in_crop = trunk_px(crop.x, crop.y, crop.x + crop.w, crop.y + crop.h) as f64 / trunk_px(0, 0, w, h).max(1) as f64;
    let zoom = w as f64 / crop.w as f64;
    let (d0, step0) = (dist(&env), env.step_count());
    let mut pairs = PendingPairs::new(cfg.behaviour.gamma, GForm::DiscountedSum);
    pairs.add(step0, zscore);
    let mut out = Outcome { zoom, delta: None, true_steps: None, crop_fill: fill(&zsem, class), frame_fill: fill(&f.semantic, class), trunk_in_crop };
    // Walk at the trunk until both the look-ahead and the geometry have answered.
    for _ in 0..200 {
        let done = env.step(Action::Forward as usize).expect("step").done;
        let step = env.step_count() - step0;
        let fr = &env.obs().frame;
        let score = intrinsic_reward(&map_of(&fr.rgb, &fr.semantic, w, h), &g, false);
        if let Some(r) = pairs.on_step(env.step_count(), score, 0.0).first() {
            out.delta = Some(r.delta as u32);
        }
        if out.true_steps.is_none() && dist(&env) <= d0 / zoom {
            out.true_steps = Some(step);
        }
        if done || (out.delta.is_some() && out.true_steps.is_some()) {
            break;
        }
    }
    Some(out)
}

#[test]
fn delta_matches_the_steps_of_a_real_approach() {
    let mut checked = 0;
    for seed in 0..10u64 {
        let Some(o) = scenario(seed) else { continue };
        eprintln!("seed {seed}: {o:?}");
        // o′ is a crop that holds the tree: a good share of its trunk pixels, magnified.
        assert!(o.zoom > 1.5 && o.trunk_in_crop > 0.1 && o.crop_fill > 5.0 * o.frame_fill, "seed {seed}: the crop misses the tree: {o:?}");
        let (delta, truth) = (o.delta.expect("Δ′ resolved") as f64, o.true_steps.expect("reached the zoomed size") as f64);
        assert!((delta - truth).abs() <= 0.3 * truth, "seed {seed}: Δ′ {delta} vs {truth} steps really needed: {o:?}");
        checked += 1;
    }
    assert!(checked >= 3, "only {checked} far-tree scenarios fired a jump");
}
