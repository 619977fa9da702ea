//! Data collection (paper §3.2.2): a uniformly random agent in the built-in world, one frame kept
//! every `collect_every` steps, at render resolution, with the world's semantic map beside it.
//! Held-out frames come from a disjoint range of world seeds. With `collect_face_target` > 0, that
//! share of the kept frames turns the camera toward the nearest target first (privileged
//! positions, like the scripted policy), with a random offset inside the view.

use crate::dataset::{self, FrameMeta, Layout, Sample, Split};
use crate::progress;
use anyhow::{Context, Result};
use common::config::Config;
use rand::{Rng, SeedableRng};
use world::{TaskKind, WorldConfig};

pub fn world_config(cfg: &Config) -> WorldConfig {
    WorldConfig {
        size_x: cfg.world.size_x,
        size_z: cfg.world.size_z,
        height: cfg.world.height,
        render_width: cfg.world.render_width,
        render_height: cfg.world.render_height,
        fov_deg: cfg.world.fov_deg,
        // Only kept frames are rendered (render_at); the steps between are physics only.
        render: false,
        ..WorldConfig::default()
    }
}

fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// Seed of everything in one part: a function of the run seed, task, split and part only, so a
/// resumed collection makes the same files.
pub fn part_seed(run_seed: u64, task: TaskKind, split: Split, part: usize) -> u64 {
    mix(mix(mix(run_seed ^ (task as u64) << 56) ^ (split as u64 + 1) << 48) ^ part as u64)
}

/// Frames `[part·part_frames, ...)` of `split`, made from scratch.
pub fn collect_part(cfg: &Config, task: TaskKind, split: Split, part: usize, frames: usize, mut tick: impl FnMut()) -> Result<Vec<Sample>> {
    let a = &cfg.annotator;
    let seed = part_seed(cfg.run.seed, task, split, part);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut env = world::Env::new(task, world_config(cfg)).context("cannot build the world")?;
    let mut out = Vec::with_capacity(frames);
    let mut episode = 0u64;
    while out.len() < frames {
        let world_seed = mix(seed ^ episode);
        episode += 1;
        env.reset(world_seed);
        for step in 1..=a.collect_episode_steps {
            let done = env.step(rng.random_range(0..world::NUM_ACTIONS))?.done;
            if step % a.collect_every == 0 {
                let ag = env.agent();
                // A non-finite pose would send the renderer's rays nowhere (seen: a hang in
                // world::render::trace); drop the episode instead.
                if !(ag.eye().iter().all(|v| v.is_finite()) && ag.yaw.is_finite() && ag.pitch.is_finite()) {
                    tracing::warn!(seed = world_seed, step, eye = ?ag.eye(), "non-finite agent pose: episode dropped");
                    break;
                }
                let (yaw, pitch) = if rng.random_bool(a.collect_face_target) {
                    face_target(&env, &mut rng, cfg.world.fov_deg, cfg.world.render_width, cfg.world.render_height)
                } else {
                    (ag.yaw, ag.pitch)
                };
                let f = env.render_at(ag.eye(), yaw, pitch);
                let meta = FrameMeta {
                    task: task.name().into(),
                    split,
                    part: part as u32,
                    index: (part * a.part_frames + out.len()) as u32,
                    seed: world_seed,
                    step: step as u32,
                    width: f.width as u32,
                    height: f.height as u32,
                };
                out.push(Sample { meta, rgb: f.rgb, semantic: f.semantic });
                tick();
                if out.len() == frames {
                    break;
                }
            }
            if done {
                break;
            }
        }
    }
    Ok(out)
}

/// The camera angles (degrees) that put the nearest target (an unsheared sheep for wool, else a
/// target block found at reset) at a uniformly random place of the central 80 % of the view; the
/// agent's own angles when there is none.
fn face_target(env: &world::Env, rng: &mut impl Rng, fov_deg: f32, width: usize, height: usize) -> (f32, f32) {
    let ag = env.agent();
    let eye = ag.eye();
    let points: Vec<[f32; 3]> = if env.task() == TaskKind::Wool {
        env.sheep().iter().filter(|s| !s.sheared).map(|s| [s.body.pos[0], s.body.pos[1] + 0.6, s.body.pos[2]]).collect()
    } else {
        env.target_blocks().iter().map(|b| [b[0] as f32 + 0.5, b[1] as f32 + 0.5, b[2] as f32 + 0.5]).collect()
    };
    let d2 = |p: &[f32; 3]| (0..3).map(|i| (p[i] - eye[i]).powi(2)).sum::<f32>();
    let Some(p) = points.iter().min_by(|a, b| d2(a).total_cmp(&d2(b))) else {
        return (ag.yaw, ag.pitch);
    };
    let (yaw, pitch) = world::scripted::look_angles(eye, *p);
    let half_v = 0.8 * 0.5 * fov_deg;
    let aspect = width as f32 / height.max(1) as f32;
    let half_h = 0.8 * ((0.5 * fov_deg).to_radians().tan() * aspect).atan().to_degrees();
    let yaw = yaw + rng.random_range(-half_h..=half_h);
    let pitch = (pitch + rng.random_range(-half_v..=half_v)).clamp(-world::env::PITCH_LIMIT, world::env::PITCH_LIMIT);
    (yaw.rem_euclid(360.0), pitch)
}

pub fn frames_of(cfg: &Config, split: Split) -> usize {
    match split {
        Split::Train => cfg.annotator.frames_per_task,
        Split::Heldout => cfg.annotator.heldout_frames_per_task,
    }
}

/// Collects the missing parts of every split of `tasks`.
pub fn collect(cfg: &Config, tasks: &[TaskKind]) -> Result<()> {
    let layout = Layout::new(&cfg.run.dir);
    let pf = cfg.annotator.part_frames;
    for &task in tasks {
        for split in [Split::Train, Split::Heldout] {
            let total = frames_of(cfg, split);
            let parts = total.div_ceil(pf);
            let done: usize = (0..parts).filter(|&p| layout.frames(task, split, p).is_file()).map(|p| pf.min(total - p * pf)).sum();
            let bar = progress::bar(total as u64, &format!("collect {task}/{}", split.name()));
            bar.set_position(done as u64);
            for p in 0..parts {
                let path = layout.frames(task, split, p);
                if path.is_file() {
                    continue;
                }
                let samples = collect_part(cfg, task, split, p, pf.min(total - p * pf), || bar.inc(1))?;
                dataset::write_frames(&path, &samples)?;
                tracing::info!(%task, split = split.name(), part = p, "part collected");
            }
            bar.finish();
            tracing::info!(%task, split = split.name(), frames = total, dir = %layout.split_dir(task, split).display(), "collected");
        }
    }
    Ok(())
}
