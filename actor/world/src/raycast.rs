//! Ray casting through the voxel grid. The terrain is nearly a height field, so a ray walks
//! columns in x–z (a 2-D DDA) and only looks at cells where it dips below a column's stored
//! top: above the top of a 16×16 or 4×4 group of columns it crosses the whole group in one
//! jump, and in a single column it reads the few cells of its height range, which are
//! contiguous in memory. Cells are still visited in ray order, so overhangs (leaf crowns) and
//! see-through water are exact.

use crate::blocks::{self, Block};
use crate::grid::{World, LEVEL_SHIFTS};

#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f32,
    pub block: Block,
    pub cell: [i32; 3],
    /// Axis crossed to enter the cell (0 x, 1 y, 2 z); 3 when the ray starts inside it.
    pub axis: usize,
    /// Sign of the ray on that axis; the face hit is on the opposite side.
    pub step: i32,
}

/// First non-air cell along `o + t·d` (unit `d` for distances in blocks). Water is transparent
/// when `through_water` (the eye is under water). Returns None when the ray leaves the world or
/// passes `max_t`; cells below the world are bedrock.
pub static ST: [std::sync::atomic::AtomicU64; 10] = [const { std::sync::atomic::AtomicU64::new(0) }; 10];
#[inline(always)] fn st(i: usize) { ST[i].fetch_add(1, std::sync::atomic::Ordering::Relaxed); }
pub fn trace(world: &World, o: [f32; 3], d: [f32; 3], max_t: f32, through_water: bool) -> Option<Hit> {
    let (sx, sz, sh) = (world.sx as i32, world.sz as i32, world.h as i32);
    let step = [sign(d[0]), sign(d[1]), sign(d[2])];
    let (mut cx, cy0, mut cz) = (floor_i(o[0]), floor_i(o[1]), floor_i(o[2]));
    let top_all = world.max_top();
    if cx < 0 || cz < 0 || cx >= sx || cz >= sz || cy0 >= sh || (cy0 > top_all && step[1] >= 0) {
        return None;
    }
    if cy0 < 0 {
        return Some(Hit { t: 0.0, block: blocks::BEDROCK, cell: [cx, cy0, cz], axis: 3, step: step[2] });
    }
    let inv = [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]];
    let see_through = if through_water { blocks::WATER } else { blocks::AIR };
    let above_all = (top_all + 1) as f32;
    let cells = world.raw();
    let mut t = 0.0f32;
    // Axis crossed to enter the current column, 3 in the eye's column.
    let mut axis = 3usize;
    let mut level = 0usize;
    // Every pass moves to the next column group or one level finer (at most twice per group),
    // so this bounds a ray; it turns any rounding corner case into "sky", never a hang.
    let mut budget = 3 * (sx + sz) + 16;
    st(0);
    loop {
        budget -= 1;
        if budget < 0 {
            return None;
        }
        let size = 1i32 << LEVEL_SHIFTS[level];
        let (kx, kz) = (cx & !(size - 1), cz & !(size - 1));
        let tex = exit_t(step[0], kx, size, o[0], inv[0]);
        let tez = exit_t(step[2], kz, size, o[2], inv[2]);
        let (t_exit, exit_axis) = if tez < tex { (tez, 2) } else { (tex, 0) };
        let t_exit = t_exit.max(t);
        // Nothing past max_t matters; capping also keeps heights finite for vertical rays.
        let t_end = t_exit.min(max_t);
        let y_enter = o[1] + d[1] * t;
        let y_leave = o[1] + d[1] * t_end;
        let y_low = if step[1] < 0 { y_leave } else { y_enter };
        let top = world.top_above(level, cx, cz);
        st(1 + level);
        if y_low < top {
            if level > 0 {
                level -= 1;
                continue;
            }
            // One column, cells in ray order between the heights where the ray enters and
            // leaves it, skipping the air above the column's top.
            let base = world.index(cx, 0, cz); st(4);
            let cy_in = floor_i(y_enter);
            let top_cell = top as i32 - 1;
            let hit = |y: i32, plane: f32| -> Option<Hit> {
                st(5); let b = if y < 0 {
                    blocks::BEDROCK
                } else {
                    debug_assert!(y < sh && base + (y as usize) < cells.len());
                    // SAFETY: 0 <= y <= top_cell < sh and (cx, cz) is in the world, so the
                    // index is inside the column.
                    unsafe { *cells.get_unchecked(base + y as usize) }
                };
                if b == blocks::AIR || b == see_through {
                    return None;
                }
                let (th, ax) = if y == cy_in { (t, axis) } else { ((plane - o[1]) * inv[1], 1) };
                Some(Hit { t: th, block: b, cell: [cx, y, cz], axis: ax, step: if ax < 3 { step[ax] } else { 0 } })
            };
            let found = if step[1] < 0 {
                let y_end = floor_i(y_leave).max(-1);
                let mut y = cy_in.min(top_cell);
                loop {
                    if y < y_end {
                        break None;
                    }
                    if let Some(h) = hit(y, (y + 1) as f32) {
                        break Some(h);
                    }
                    y -= 1;
                }
            } else {
                let y_end = floor_i(y_leave).min(top_cell);
                let mut y = cy_in;
                loop {
                    if y > y_end {
                        break None;
                    }
                    if let Some(h) = hit(y, y as f32) {
                        break Some(h);
                    }
                    y += 1;
                }
            };
            if let Some(h) = found { st(6);
                return (h.t <= max_t).then_some(h);
            }
        } else if step[1] >= 0 && y_low >= above_all {
            // Rising above every block: nothing more to hit.
            return None;
        }
        // Nothing in this group along the ray: go to the next one.
        if t_exit > max_t {
            return None;
        }
        let (ox, oz) = (cx, cz);
        if exit_axis == 0 {
            cx = if step[0] > 0 { kx + size } else { kx - 1 };
            cz = cross(o[2], d[2], t_exit, step[2], cz, kz, size);
            if cx < 0 || cx >= sx {
                return None;
            }
        } else {
            cz = if step[2] > 0 { kz + size } else { kz - 1 };
            cx = cross(o[0], d[0], t_exit, step[0], cx, kx, size);
            if cz < 0 || cz >= sz {
                return None;
            }
        }
        if cx >= sx || cz >= sz {
            return None;
        }
        t = t_exit;
        axis = exit_axis;
        // A coarser level is worth a look only once the ray is in a new group of it (the one
        // just left had blocks in the ray's way).
        while level < 2 && ((cx ^ ox) | (cz ^ oz)) >> LEVEL_SHIFTS[level + 1] != 0 {
            level += 1;
        }
    }
}

/// Distance along the ray to where it leaves the group `[k, k + size)` on one axis.
#[inline]
fn exit_t(step: i32, k: i32, size: i32, o: f32, inv: f32) -> f32 {
    if step > 0 {
        ((k + size) as f32 - o) * inv
    } else if step < 0 {
        (k as f32 - o) * inv
    } else {
        f32::INFINITY
    }
}

/// Cell on the axis the ray did not leave by, at the exit distance `t`: inside the group it
/// leaves, and never behind the current cell `c` (where the ray grazes a corner, rounding could
/// otherwise send it back to the group it came from, forever).
#[inline]
fn cross(o: f32, d: f32, t: f32, step: i32, c: i32, k: i32, size: i32) -> i32 {
    let f = floor_i(o + d * t).clamp(k, k + size - 1);
    if step > 0 {
        f.max(c)
    } else if step < 0 {
        f.min(c)
    } else {
        c
    }
}

/// `floor` without a libm call (the x86-64 baseline has no rounding instruction).
#[inline]
pub(crate) fn floor_i(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) > x { i - 1 } else { i }
}

#[inline]
fn sign(x: f32) -> i32 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}
