//! The column-walking ray caster against a plain cell-by-cell 3-D DDA on random terrain with
//! floating blocks (overhangs), and its edge cases.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use world::raycast::trace;
use world::{blocks, World};

/// Reference: Amanatides–Woo over every cell, no empty-space skipping.
fn reference(w: &World, o: [f32; 3], d: [f32; 3], max_t: f32) -> Option<([i32; 3], f32)> {
    let mut c = [o[0].floor() as i32, o[1].floor() as i32, o[2].floor() as i32];
    let step = d.map(|v| if v > 0.0 { 1 } else if v < 0.0 { -1 } else { 0 });
    let mut tmax = [0.0f32; 3];
    let mut tdelta = [f32::INFINITY; 3];
    for a in 0..3 {
        if step[a] != 0 {
            let next = if step[a] > 0 { c[a] + 1 } else { c[a] } as f32;
            tmax[a] = (next - o[a]) / d[a];
            tdelta[a] = 1.0 / d[a].abs();
        } else {
            tmax[a] = f32::INFINITY;
        }
    }
    let mut t = 0.0;
    loop {
        if c[0] < 0 || c[2] < 0 || c[0] >= w.sx as i32 || c[2] >= w.sz as i32 || c[1] >= w.h as i32 {
            return None;
        }
        if w.get(c[0], c[1], c[2]) != blocks::AIR {
            return Some((c, t));
        }
        let a = (0..3).min_by(|&i, &j| tmax[i].partial_cmp(&tmax[j]).unwrap()).unwrap();
        t = tmax[a];
        if t > max_t {
            return None;
        }
        c[a] += step[a];
        tmax[a] += tdelta[a];
    }
}

fn random_world(rng: &mut ChaCha8Rng) -> World {
    let (sx, sz, h) = (70, 66, 40);
    let mut w = World::new_empty(sx, sz, h, 10);
    for x in 0..sx as i32 {
        for z in 0..sz as i32 {
            let ground = 8 + ((x as f32 * 0.3).sin() * 3.0 + (z as f32 * 0.2).cos() * 4.0) as i32 + rng.random_range(0..2);
            for y in 0..=ground {
                w.set(x, y, z, blocks::STONE);
            }
            // Floating leaves and holes down to bedrock.
            if rng.random_range(0..20) == 0 {
                w.set(x, ground + rng.random_range(3..10), z, blocks::LEAVES);
            }
            if rng.random_range(0..200) == 0 {
                for y in 0..=ground {
                    w.set(x, y, z, blocks::AIR);
                }
            }
        }
    }
    w
}

#[test]
fn matches_a_cell_by_cell_dda_on_random_rays() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let w = random_world(&mut rng);
    let (mut hits, mut differ) = (0, 0);
    for _ in 0..20_000 {
        let o = [rng.random_range(1.0..69.0f32), rng.random_range(12.0..30.0f32), rng.random_range(1.0..65.0f32)];
        let v: [f32; 3] = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if n < 1e-3 {
            continue;
        }
        let d = v.map(|c| c / n);
        let got = trace(&w, o, d, 48.0, false).map(|h| (h.cell, h.t));
        let want = reference(&w, o, d, 48.0);
        match (got, want) {
            (Some((gc, gt)), Some((wc, wt))) if gc == wc => {
                assert!((gt - wt).abs() < 1e-3 * wt.max(1.0), "distance {gt} vs {wt} at {gc:?}");
                hits += 1;
            }
            (None, None) => {}
            _ => differ += 1,
        }
    }
    assert!(hits > 5_000, "too few hits to mean anything: {hits}");
    // Only rays through an exact edge or corner may round to the neighbouring cell.
    assert!(differ <= 10, "{differ} of 20000 rays disagree with the reference");
}

#[test]
fn edge_cases_end_cleanly() {
    let mut w = World::new_empty(64, 64, 32, 10);
    for x in 0..64 {
        for z in 0..64 {
            w.set(x, 5, z, blocks::GRASS);
        }
    }
    w.set(10, 6, 12, blocks::LOG);
    // Straight down onto a top face; straight up into the sky; axis-aligned into a side.
    let h = trace(&w, [10.5, 9.5, 10.5], [0.0, -1.0, 0.0], 48.0, false).expect("ground below");
    assert_eq!((h.cell, h.axis, h.step), ([10, 5, 10], 1, -1));
    assert!((h.t - 3.5).abs() < 1e-5);
    assert!(trace(&w, [10.5, 9.5, 10.5], [0.0, 1.0, 0.0], 48.0, false).is_none());
    let h = trace(&w, [10.5, 6.5, 3.5], [0.0, 0.0, 1.0], 48.0, false).expect("log ahead");
    assert_eq!((h.cell, h.axis, h.step), ([10, 6, 12], 2, 1));
    assert!((h.t - 8.5).abs() < 1e-5);
    // Horizontal ray over empty ground leaves the world; a short one stops at max_t.
    assert!(trace(&w, [1.5, 7.5, 1.5], [1.0, 0.0, 0.0], 500.0, false).is_none());
    assert!(trace(&w, [10.5, 6.5, 3.5], [0.0, 0.0, 1.0], 8.0, false).is_none());
    // Eye outside the world, or inside a block.
    assert!(trace(&w, [-3.0, 9.5, 10.5], [1.0, 0.0, 0.0], 48.0, false).is_none());
    let h = trace(&w, [10.5, 6.5, 12.5], [1.0, 0.0, 0.0], 48.0, false).expect("inside the log");
    assert_eq!((h.t, h.axis), (0.0, 3));
    // Through a hole in the ground to the bedrock below the world.
    w.set(20, 5, 20, blocks::AIR);
    let h = trace(&w, [20.5, 9.5, 20.5], [0.0, -1.0, 0.0], 48.0, false).expect("bedrock");
    assert_eq!((h.block, h.cell[1], h.axis), (blocks::BEDROCK, -1, 1));
}
