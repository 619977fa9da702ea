//! The renderer against a plain per-pixel reference, bit for bit: the same ray directions, the
//! public `trace` per pixel, and shading written out in floats (texture sample × face shade,
//! fog mixed with the sky, cast to u8). The renderer takes shortcuts — a table of shaded
//! texels, one tracer per frame, integer texel indices, a reused frame when neither the blocks
//! nor the camera changed — and none of them may change a single bit of RGB, class or depth.

mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use world::render::{basis, trace, Camera, Renderer};
use world::scripted::{RandomPolicy, ScriptedPolicy};
use world::texture::{Textures, FACE_BOTTOM, FACE_SIDE, FACE_TOP, LEVELS, TEX};
use world::{blocks, semantic, Frame, TaskKind, World, WorldConfig};

const SKY_HORIZON: [f32; 3] = [182.0, 208.0, 255.0];
const SKY_ZENITH: [f32; 3] = [112.0, 160.0, 250.0];
const WATER_FOG: [f32; 3] = [28.0, 55.0, 140.0];
const UNDERWATER_VIEW: f32 = 14.0;

fn mix(a: [f32; 3], b: [f32; 3], k: f32) -> [f32; 3] {
    [a[0] + (b[0] - a[0]) * k, a[1] + (b[1] - a[1]) * k, a[2] + (b[2] - a[2]) * k]
}

fn frac(x: f32) -> f32 {
    x - x.floor()
}

/// The terrain (no sheep) as the renderer must draw it, one pixel at a time.
fn reference(world: &World, tex: &Textures, cfg: &WorldConfig, cam: &Camera) -> Frame {
    let (w, h) = (cfg.render_width, cfg.render_height);
    let tan_y = (cfg.fov_deg.to_radians() * 0.5).tan();
    let tan_x = tan_y * cfg.frustum_aspect();
    let pixel_angle = 2.0 * tan_y / h as f32;
    let mip_dist: Vec<f32> = (0..LEVELS - 1).map(|l| (1u32 << l) as f32 / TEX as f32 / pixel_angle).collect();
    let (f, r, u) = basis(cam.yaw, cam.pitch);
    let e = cam.eye;
    let in_water = world.get(e[0].floor() as i32, e[1].floor() as i32, e[2].floor() as i32) == blocks::WATER;
    let max_t = if in_water { UNDERWATER_VIEW } else { cfg.view_distance };
    let fog_start = if in_water { 0.0 } else { 0.4 * max_t };
    let fog_scale = 1.0 / (max_t - fog_start);
    let mut out = Frame::new(w, h);
    for j in 0..h {
        let cv = (1.0 - (j as f32 + 0.5) / h as f32 * 2.0) * tan_y;
        for i in 0..w {
            let cu = ((i as f32 + 0.5) / w as f32 * 2.0 - 1.0) * tan_x;
            let il = 1.0 / (1.0 + cu * cu + cv * cv).sqrt();
            let ray = [cu * il, cv * il, il];
            let d: [f32; 3] = std::array::from_fn(|k| r[k] * ray[0] + u[k] * ray[1] + f[k] * ray[2]);
            let sky = if in_water { WATER_FOG } else { mix(SKY_HORIZON, SKY_ZENITH, d[1].clamp(0.0, 1.0)) };
            let (colour, class, depth) = match trace(world, e, d, max_t, in_water) {
                None => (sky, semantic::SKY, max_t),
                Some(hit) => {
                    let p = [e[0] + d[0] * hit.t, e[1] + d[1] * hit.t, e[2] + d[2] * hit.t];
                    let face = match hit.axis {
                        0 => Some((FACE_SIDE, frac(p[2]), 1.0 - frac(p[1]), 0.8)),
                        2 => Some((FACE_SIDE, frac(p[0]), 1.0 - frac(p[1]), 0.65)),
                        1 if hit.step < 0 => Some((FACE_TOP, frac(p[0]), frac(p[2]), 1.0)),
                        1 => Some((FACE_BOTTOM, frac(p[0]), frac(p[2]), 0.5)),
                        _ => None,
                    };
                    let texel = face.map_or([20.0; 3], |(face, fu, fv, shade)| {
                        let level = mip_dist.iter().filter(|&&m| hit.t > m).count();
                        tex.sample(hit.block, face, fu, fv, level)[..3].iter().map(|&c| c as f32 * shade).collect::<Vec<_>>().try_into().unwrap()
                    });
                    let k = ((hit.t - fog_start) * fog_scale).clamp(0.0, 1.0);
                    (if k > 0.0 { mix(texel, sky, k) } else { texel }, hit.block, hit.t)
                }
            };
            let p = j * w + i;
            for (o, c) in out.rgb[p * 3..p * 3 + 3].iter_mut().zip(colour) {
                *o = c as i32 as u8;
            }
            out.semantic[p] = class;
            out.depth[p] = depth;
        }
    }
    out
}

fn configs() -> [WorldConfig; 2] {
    [WorldConfig::fast(64), common::small_render()]
}

fn renderer(cfg: &WorldConfig) -> Renderer {
    Renderer::new(cfg.render_width, cfg.render_height, cfg.fov_deg, cfg.frustum_aspect(), cfg.view_distance)
}

fn assert_same(got: &Frame, want: &Frame, what: &str) {
    let bad = (0..want.semantic.len()).find(|&p| {
        got.rgb[p * 3..p * 3 + 3] != want.rgb[p * 3..p * 3 + 3] || got.semantic[p] != want.semantic[p] || got.depth[p].to_bits() != want.depth[p].to_bits()
    });
    if let Some(p) = bad {
        panic!(
            "{what}: pixel {p} differs: rgb {:?} vs {:?}, class {} vs {}, depth {} vs {}",
            &got.rgb[p * 3..p * 3 + 3],
            &want.rgb[p * 3..p * 3 + 3],
            got.semantic[p],
            want.semantic[p],
            got.depth[p],
            want.depth[p]
        );
    }
}

/// Free cameras over every task's worlds: above the ground, inside blocks, under water, all
/// yaws and pitches.
#[test]
fn terrain_matches_per_pixel_reference() {
    let tex = Textures::new();
    let mut underwater = 0;
    for cfg in configs() {
        let r = renderer(&cfg);
        for (n, task) in [TaskKind::Log, TaskKind::Water, TaskKind::Iron].into_iter().enumerate() {
            let mut env = common::env(task, WorldConfig { render: false, ..cfg.clone() });
            env.reset(n as u64 + 11);
            let world = env.world();
            let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
            let mut frame = Frame::default();
            for k in 0..40 {
                let x = rng.random_range(1.0..world.sx as f32 - 1.0);
                let z = rng.random_range(1.0..world.sz as f32 - 1.0);
                // Mostly above the ground; some inside the column (in stone, leaves or water).
                let y = world.top(x as i32, z as i32) as f32 + rng.random_range(-3.0..6.0);
                let cam = Camera { eye: [x, y, z], yaw: rng.random_range(0.0..360.0), pitch: rng.random_range(-70.0..70.0) };
                underwater += (world.get(x as i32, y.floor() as i32, z as i32) == blocks::WATER) as u32;
                r.render(world, &[], &cam, &mut frame);
                assert_same(&frame, &reference(world, &tex, &cfg, &cam), &format!("{task:?} {}x{} pose {k}", cfg.render_width, cfg.render_height));
            }
        }
    }
    assert!(underwater > 0, "no pose under water: the water fog path went untested");
}

/// Episodes where the camera often stands still (noops, walking into walls, turning past the
/// pitch limit) while sheep move, blocks break and sheep get sheared: every observed frame
/// equals a fresh render from the agent's camera.
#[test]
fn reused_frames_equal_fresh_renders() {
    let mut still = 0;
    for task in [TaskKind::Wool, TaskKind::Log] {
        for scripted in [false, true] {
            let mut env = common::env(task, WorldConfig::fast(48));
            env.reset(5);
            let mut random = RandomPolicy::new(3);
            let mut policy = ScriptedPolicy::new();
            let mut last = env.agent().camera();
            for step in 0..300 {
                let a = if scripted { policy.act(&env) } else { random.act(&env) };
                let done = env.step(a).map(|o| o.done).unwrap_or(true);
                let cam = env.agent().camera();
                still += (cam == last) as u32;
                last = cam;
                let fresh = env.render_at(cam.eye, cam.yaw, cam.pitch);
                assert_same(&env.obs().frame, &fresh, &format!("{task:?} scripted={scripted} step {step}"));
                if done {
                    break;
                }
            }
        }
    }
    assert!(still > 20, "only {still} steps kept the camera: frame reuse went untested");
}
