//! The contract of the whole system: zooming into the centre of a frame looks like walking
//! toward what is there. For targets of all five kinds over many seeds, the camera faces the
//! target from distance d and renders; then it moves along the view ray (same yaw and pitch) to
//! 0.4·d and renders again. The centre 40% crop of the far frame, resized back, must match the
//! near frame much better than a 40% crop of an off-centre region does — in semantic overlap of
//! the target class and in pixel MSE.

mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use world::render::trace;
use world::zoom::{class_iou, crop_resize_labels, crop_resize_rgb, crop_resize_semantic, instance_mask, mse, Rect};
use world::{blocks, semantic, Env, Frame, TaskKind, WorldConfig};

const SHARE: f32 = 0.4;
const SEEDS: u64 = 8;
/// Relative depth band that counts as the target object.
const BAND: f32 = 0.35;

struct Sample {
    /// Overlap of the target object (target class at the target's depth).
    inst_centre: f32,
    inst_random: f32,
    /// Overlap of every pixel of the target class.
    iou_centre: f32,
    iou_random: f32,
    mse_centre: f32,
    mse_random: f32,
}

fn cfg() -> WorldConfig {
    WorldConfig { render_width: 128, render_height: 80, obs_width: 32, obs_height: 32, render: false, ..Default::default() }
}

fn look_angles(eye: [f32; 3], p: [f32; 3]) -> (f32, f32) {
    let (dx, dy, dz) = (p[0] - eye[0], p[1] - eye[1], p[2] - eye[2]);
    ((-dx).atan2(dz).to_degrees(), (-dy).atan2((dx * dx + dz * dz).sqrt()).to_degrees())
}

fn add(a: [f32; 3], v: [f32; 3], k: f32) -> [f32; 3] {
    [a[0] + v[0] * k, a[1] + v[1] * k, a[2] + v[2] * k]
}

fn normalize(v: [f32; 3]) -> [f32; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / l, v[1] / l, v[2] / l]
}

/// Renders the pair and measures; None when the target does not show in the far frame's centre.
fn measure(env: &Env, aim: [f32; 3], towards_cam: [f32; 3], d: f32, class: u8, rng: &mut ChaCha8Rng) -> Option<Sample> {
    let far_eye = add(aim, towards_cam, d);
    let near_eye = add(aim, towards_cam, 0.4 * d);
    let back = [-towards_cam[0], -towards_cam[1], -towards_cam[2]];
    // The view from the far eye to the target must be open (besides the target itself).
    let blocked = trace(env.world(), far_eye, back, d - 1.0, false).is_some();
    if blocked || !env.world().in_bounds(far_eye[0] as i32, far_eye[1] as i32, far_eye[2] as i32) {
        return None;
    }
    let (yaw, pitch) = look_angles(far_eye, aim);
    let far: Frame = env.render_at(far_eye, yaw, pitch);
    let near: Frame = env.render_at(near_eye, yaw, pitch);
    let centre = Rect::centred(far.width, far.height, SHARE);
    let centre_sem = crop_resize_semantic(&far, centre);
    if centre_sem.iter().filter(|&&c| c == class).count() < centre_sem.len() / 20 {
        return None;
    }
    // An off-centre box: its centre at least a quarter of the frame away from the frame centre.
    let (w, h) = (far.width, far.height);
    let rect = loop {
        let x = rng.random_range(0..=w - centre.w);
        let y = rng.random_range(0..=h - centre.h);
        let (cx, cy) = ((x + centre.w / 2) as f32 / w as f32 - 0.5, (y + centre.h / 2) as f32 / h as f32 - 0.5);
        if cx.abs().max(cy.abs()) >= 0.25 {
            break Rect { x, y, ..centre };
        }
    };
    let (far_mask, near_mask) = (instance_mask(&far, class, d, BAND), instance_mask(&near, class, 0.4 * d, BAND));
    Some(Sample {
        inst_centre: class_iou(&crop_resize_labels(&far_mask, w, h, centre), &near_mask, 1),
        inst_random: class_iou(&crop_resize_labels(&far_mask, w, h, rect), &near_mask, 1),
        iou_centre: class_iou(&centre_sem, &near.semantic, class),
        iou_random: class_iou(&crop_resize_semantic(&far, rect), &near.semantic, class),
        mse_centre: mse(&crop_resize_rgb(&far, centre), &near.rgb),
        mse_random: mse(&crop_resize_rgb(&far, rect), &near.rgb),
    })
}

/// Up to `want` samples for one task kind in one seed.
fn samples(task: TaskKind, seed: u64, want: usize) -> Vec<Sample> {
    let mut env = common::env(task, cfg());
    env.reset(seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed * 31 + task as u64);
    let mut out = Vec::new();
    let class = task.target_class();
    for _ in 0..400 {
        if out.len() >= want {
            break;
        }
        let (aim, dir, d) = if task == TaskKind::Wool {
            let sheep = env.sheep();
            let s = &sheep[rng.random_range(0..sheep.len())];
            let a = rng.random_range(0.0..std::f32::consts::TAU);
            (s.centre(), normalize([a.cos(), rng.random_range(0.1..0.4), a.sin()]), rng.random_range(6.0..10.0))
        } else {
            let targets = env.target_blocks();
            if targets.is_empty() {
                break;
            }
            let c = targets[rng.random_range(0..targets.len())];
            // Look at an open face from outside, a little from above.
            let faces: Vec<[i32; 3]> = [[1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1], [0, 1, 0]]
                .into_iter()
                .filter(|n| env.world().get(c[0] + n[0], c[1] + n[1], c[2] + n[2]) == blocks::AIR)
                .collect();
            if faces.is_empty() {
                continue;
            }
            let n = faces[rng.random_range(0..faces.len())];
            let side = if n[1] == 1 {
                let a = rng.random_range(0.0..std::f32::consts::TAU);
                [a.cos(), 1.2, a.sin()]
            } else {
                [n[0] as f32 + rng.random_range(-0.4..0.4), rng.random_range(0.1..0.5), n[2] as f32 + rng.random_range(-0.4..0.4)]
            };
            let centre = [c[0] as f32 + 0.5, c[1] as f32 + 0.5, c[2] as f32 + 0.5];
            let aim = add(centre, [n[0] as f32, n[1] as f32, n[2] as f32], 0.5);
            (aim, normalize(side), rng.random_range(7.0..14.0))
        };
        if let Some(s) = measure(&env, aim, dir, d, class, &mut rng) {
            out.push(s);
        }
    }
    out
}

#[test]
fn zooming_into_the_centre_looks_like_walking_toward_it() {
    let mut report = String::new();
    let mut all = Vec::new();
    for task in TaskKind::ALL {
        let got: Vec<Sample> = (0..SEEDS).flat_map(|s| samples(task, s, 3)).collect();
        assert!(got.len() >= 12, "{task:?}: only {} usable views", got.len());
        let n = got.len() as f32;
        let mean = |f: fn(&Sample) -> f32| got.iter().map(f).sum::<f32>() / n;
        let (jc, jr) = (mean(|s| s.inst_centre), mean(|s| s.inst_random));
        let (ic, ir) = (mean(|s| s.iou_centre), mean(|s| s.iou_random));
        let (mc, mr) = (mean(|s| s.mse_centre), mean(|s| s.mse_random));
        let frac = |f: fn(&Sample) -> bool| got.iter().filter(|s| f(s)).count() as f32 / n;
        let inst_wins = frac(|s| s.inst_centre > s.inst_random);
        let mse_wins = frac(|s| s.mse_centre < s.mse_random);
        report += &format!(
            "{:>8} ({} views): target IoU centre {jc:.2} vs random {jr:.2} (centre better in {:.0}%); class IoU {ic:.2} vs {ir:.2}; MSE {mc:.0} vs {mr:.0} (centre better in {:.0}%)\n",
            semantic::name(task.target_class()),
            got.len(),
            inst_wins * 100.0,
            mse_wins * 100.0
        );
        all.push((task, jc, jr, ic, ir, mc, mr, inst_wins, mse_wins));
    }
    println!("{report}");
    for (task, jc, jr, ic, ir, mc, mr, inst_wins, mse_wins) in all {
        assert!(jc >= 0.5 && jc > jr + 0.25 && inst_wins >= 0.85, "{task:?}: target IoU\n{report}");
        assert!(ic > ir + 0.25, "{task:?}: class IoU\n{report}");
        assert!(mc < 0.75 * mr && mse_wins >= 0.85, "{task:?}: MSE\n{report}");
    }
}
