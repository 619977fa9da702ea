//! Targets of a task in a world, where the agent can act on them from, and the spawn rule.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::blocks;
use crate::entities::Sheep;
use crate::grid::World;
use crate::nav::{NavGrid, NO_SPOT};
use crate::render::trace;
use crate::tasks::{Target, TaskSpec};
use crate::{EYE_HEIGHT, REACH};

/// Blocks of the task's target that can be seen without digging: exposed ones, and for water
/// the surface (air above).
pub fn target_blocks(world: &World, target: Target) -> Vec<[i32; 3]> {
    match target {
        Target::Sheep => Vec::new(),
        Target::Block(blocks::WATER) => {
            world.find_blocks(blocks::WATER, false).into_iter().filter(|&[x, y, z]| world.get(x, y + 1, z) == blocks::AIR).collect()
        }
        Target::Block(b) => world.find_blocks(b, true),
    }
}

/// The point the agent looks at to act on a block: the centre, or just under the surface for water.
pub fn aim_point(block: u8, [x, y, z]: [i32; 3]) -> [f32; 3] {
    let dy = if block == blocks::WATER { 0.9 } else { 0.5 };
    [x as f32 + 0.5, y as f32 + dy, z as f32 + 0.5]
}

/// Acting distance the planners aim for; short of the reach so that a few degrees of aiming
/// error and standing off-centre still land inside it.
pub const ACT_DIST: f32 = REACH - 0.8;

/// Can an agent standing in column (x, z) see and reach the aim point in a straight line?
pub fn can_act_from(world: &World, nav: &NavGrid, x: i32, z: i32, cell: [i32; 3], aim: [f32; 3]) -> bool {
    let feet = nav.feet_at(x, z);
    if feet == NO_SPOT || (x == cell[0] && z == cell[2]) {
        return false;
    }
    let eye = [x as f32 + 0.5, feet as f32 + EYE_HEIGHT, z as f32 + 0.5];
    let d = [aim[0] - eye[0], aim[1] - eye[1], aim[2] - eye[2]];
    let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let horiz = (d[0] * d[0] + d[2] * d[2]).sqrt();
    // The agent cannot look further down than 70°.
    if dist > ACT_DIST || horiz < 0.5 || (-d[1]).atan2(horiz).to_degrees() > 65.0 {
        return false;
    }
    let dir = [d[0] / dist, d[1] / dist, d[2] / dist];
    matches!(trace(world, eye, dir, dist + 0.5, false), Some(h) if h.cell == cell)
}

/// Per column: 1 + index of a target it can act on (0 = none). Only targets within `radius`
/// (horizontal) of `around` are considered, which bounds the work.
pub fn goal_map(world: &World, nav: &NavGrid, targets: &[[i32; 3]], block: u8, around: [f32; 3], radius: f32) -> Vec<u32> {
    let mut map = vec![0u32; world.sx * world.sz];
    for (i, &cell) in targets.iter().enumerate() {
        let (dx, dz) = (cell[0] as f32 + 0.5 - around[0], cell[2] as f32 + 0.5 - around[2]);
        if dx * dx + dz * dz > radius * radius {
            continue;
        }
        let aim = aim_point(block, cell);
        for x in cell[0] - 3..=cell[0] + 3 {
            for z in cell[2] - 3..=cell[2] + 3 {
                if !world.in_bounds(x, 0, z) {
                    continue;
                }
                let m = &mut map[x as usize * world.sz + z as usize];
                if *m == 0 && can_act_from(world, nav, x, z, cell, aim) {
                    *m = i as u32 + 1;
                }
            }
        }
    }
    map
}

fn nearest_dist(targets: &[[i32; 3]], x: f32, z: f32) -> f32 {
    targets
        .iter()
        .map(|t| ((t[0] as f32 + 0.5 - x).powi(2) + (t[2] as f32 + 0.5 - z).powi(2)).sqrt())
        .fold(f32::INFINITY, f32::min)
}

/// Spawn position (feet) and yaw per the task's rule. Tries random columns in the preferred
/// biomes first, then anywhere; wool places its sheep. Falls back to any walkable column so a
/// reset always succeeds.
pub fn choose_spawn(world: &World, nav: &NavGrid, sheep: &mut Vec<Sheep>, spec: &TaskSpec, targets: &[[i32; 3]], rng: &mut ChaCha8Rng) -> ([f32; 3], f32) {
    let rule = spec.spawn;
    let (sx, sz) = (world.sx as i32, world.sz as i32);
    let yaw = rng.random_range(0..36) as f32 * 10.0 + rng.random_range(-5.0..5.0);
    let mut fallback = None;
    for attempt in 0..600 {
        let x = rng.random_range(8..sx - 8);
        let z = rng.random_range(8..sz - 8);
        let feet = nav.feet_at(x, z);
        if feet == NO_SPOT {
            continue;
        }
        let (px, pz) = (x as f32 + 0.5, z as f32 + 0.5);
        let pos = [px, feet as f32, pz];
        fallback.get_or_insert(pos);
        if attempt < 400 && !rule.biomes.contains(&world.biome(x, z)) {
            continue;
        }
        let relax = if attempt < 400 { 1.0 } else { 2.0 };
        if let Some(d) = rule.place_sheep_at {
            // The placed sheep must be the nearest: no herd grazing next to the spawn.
            let crowded = sheep.iter().any(|s| (s.pos()[0] - px).powi(2) + (s.pos()[2] - pz).powi(2) < (d - 3.0).powi(2));
            if crowded && attempt < 500 {
                continue;
            }
            let a = rng.random_range(0.0..std::f32::consts::TAU);
            let r = d + rng.random_range(-2.0..2.0);
            let (tx, tz) = ((px + a.cos() * r).floor() as i32, (pz + a.sin() * r).floor() as i32);
            let tf = nav.feet_at(tx, tz);
            if tf == NO_SPOT || world.get(tx, tf as i32 - 1, tz) != blocks::GRASS {
                continue;
            }
            let reach = nav.path(world, (x, z), 4000, |cx, cz| (cx - tx).abs() <= 1 && (cz - tz).abs() <= 1);
            if reach.is_some() {
                sheep.push(Sheep::new([tx as f32 + 0.5, tf as f32, tz as f32 + 0.5], rng.random_range(0.0..360.0)));
                return (pos, yaw);
            }
            continue;
        }
        let d = nearest_dist(targets, px, pz);
        if d < rule.min_dist || d > rule.max_dist * relax {
            continue;
        }
        let Target::Block(block) = spec.target else { continue };
        let goals = goal_map(world, nav, targets, block, pos, rule.max_dist * relax + 8.0);
        if nav.path(world, (x, z), 6000, |cx, cz| goals[cx as usize * world.sz + cz as usize] != 0).is_some() {
            return (pos, yaw);
        }
    }
    (fallback.unwrap_or([sx as f32 * 0.5, world.h as f32 - 1.0, sz as f32 * 0.5]), yaw)
}
