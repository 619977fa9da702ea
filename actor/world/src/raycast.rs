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
pub fn trace(world: &World, o: [f32; 3], d: [f32; 3], max_t: f32, through_water: bool) -> Option<Hit> {
    Tracer::new(world, o, max_t, through_water).trace(d)
}

/// Casts many rays from one eye (a frame): what depends only on the eye is done once.
pub struct Tracer<'w> {
    world: &'w World,
    o: [f32; 3],
    max_t: f32,
    see_through: Block,
    /// The eye's cell.
    c0: [i32; 3],
    /// The eye is inside the world's x–z box and below its top.
    inside: bool,
    /// One more than the highest block anywhere.
    above_all: f32,
    /// Distances along each axis from the eye to the low and high faces of its cell.
    to_low: [f32; 3],
    to_high: [f32; 3],
}

impl<'w> Tracer<'w> {
    pub fn new(world: &'w World, o: [f32; 3], max_t: f32, through_water: bool) -> Tracer<'w> {
        let c0 = [floor_i(o[0]), floor_i(o[1]), floor_i(o[2])];
        let inside = c0[0] >= 0 && c0[2] >= 0 && c0[0] < world.sx as i32 && c0[2] < world.sz as i32 && c0[1] < world.h as i32;
        Tracer {
            world,
            o,
            max_t,
            see_through: if through_water { blocks::WATER } else { blocks::AIR },
            c0,
            inside,
            above_all: (world.max_top() + 1) as f32,
            to_low: [c0[0] as f32 - o[0], c0[1] as f32 - o[1], c0[2] as f32 - o[2]],
            to_high: [(c0[0] + 1) as f32 - o[0], (c0[1] + 1) as f32 - o[1], (c0[2] + 1) as f32 - o[2]],
        }
    }

    pub fn eye(&self) -> [f32; 3] {
        self.o
    }

    #[inline]
    pub fn trace(&self, d: [f32; 3]) -> Option<Hit> {
        let (world, o, max_t) = (self.world, self.o, self.max_t);
        let step = [sign(d[0]), sign(d[1]), sign(d[2])];
        let [mut cx, cy0, mut cz] = self.c0;
        if !self.inside || (cy0 >= self.above_all as i32 && step[1] >= 0) {
            return None;
        }
        if cy0 < 0 {
            return Some(Hit { t: 0.0, block: blocks::BEDROCK, cell: self.c0, axis: 3, step: step[2] });
        }
        let ray = Ray { o, inv: [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]], falling: step[1] < 0, done_above: if step[1] < 0 { f32::INFINITY } else { self.above_all } };
        let (sx, sz) = (world.sx as i32, world.sz as i32);
        let (cells, tops, gaps, h) = (world.raw(), world.column_tops(), world.column_gaps(), world.h);
        let see_through = self.see_through;
        // Column index steps along x and z.
        let dcol = [step[0] as isize * world.sz as isize, step[2] as isize];
        let dt = [ray.inv[0].abs(), ray.inv[2].abs()];
        let first_exit = |a: usize| {
            let to = if step[a] > 0 { self.to_high[a] } else { self.to_low[a] };
            if step[a] == 0 { f32::INFINITY } else { to * ray.inv[a] }
        };
        let (mut tx, mut tz) = (first_exit(0), first_exit(2));
        let mut col = (cx as usize * world.sz + cz as usize) as isize;
        let mut t = 0.0f32;
        let mut y_enter = o[1];
        // Axis crossed to enter the current column, 3 in the eye's column.
        let mut axis = 3usize;
        // Every column moves the ray on, so this bounds it; it turns any rounding corner case
        // into "sky", never a hang.
        let mut budget = 2 * (sx + sz) + 16;
        loop {
            budget -= 1;
            if budget < 0 {
                return None;
            }
            let via_z = tz < tx;
            let t_exit = fmax(if via_z { tz } else { tx }, t);
            // Nothing past max_t matters; capping also keeps heights finite for vertical rays.
            let y_leave = o[1] + d[1] * fmin(t_exit, max_t);
            let y_low = if ray.falling { y_leave } else { y_enter };
            debug_assert!(col as usize == cx as usize * world.sz + cz as usize && (col as usize) < tops.len());
            // SAFETY: (cx, cz) is inside the world here (checked on entry and after every move)
            // and `col` is its column index.
            let top = unsafe { *tops.get_unchecked(col as usize) };
            // SAFETY: as for `tops`, which has the same length.
            // `&`, not `&&` (here, in `in_gap` and for the group below): LLVM picks the
            // branches, and this form timed faster (docs/world.md, session 29).
            if (y_low < top) & !in_gap(unsafe { *gaps.get_unchecked(col as usize) }, y_low, if ray.falling { y_enter } else { y_leave }) {
                let found = scan(cells, col as usize * h, top, y_enter, y_leave, see_through, &ray, t, axis);
                if let Some((y, t_hit, ax, b)) = found {
                    return (t_hit <= max_t).then_some(Hit { t: t_hit, block: b, cell: [cx, y, cz], axis: ax, step: if ax < 3 { step[ax] } else { 0 } });
                }
            } else if y_low >= ray.done_above {
                // Rising above every block: nothing more to hit.
                return None;
            }
            if t_exit > max_t {
                return None;
            }
            let (ox, oz) = (cx, cz);
            // Written as selects: which axis the ray leaves by is not predictable.
            cx += if via_z { 0 } else { step[0] };
            cz += if via_z { step[2] } else { 0 };
            tx = if via_z { tx } else { tx + dt[0] };
            tz = if via_z { tz + dt[1] } else { tz };
            col += if via_z { dcol[1] } else { dcol[0] };
            if (cx as u32 >= sx as u32) | (cz as u32 >= sz as u32) {
                return None;
            }
            t = t_exit;
            y_enter = y_leave;
            axis = if via_z { 2 } else { 0 };
            // In a new 4×4 group whose top is below the ray: try crossing whole groups.
            if (((cx ^ ox) | (cz ^ oz)) >> LEVEL_SHIFTS[1] != 0) & (y_enter >= world.top_above(1, cx, cz)) {
                // By value, so the walk's state is not forced into memory.
                if let Some((nx, nz, nt, na)) = self.skip_groups(d, ray.inv[0], ray.inv[2], cx, cz, t)? {
                    (cx, cz, t, axis) = (nx, nz, nt, na);
                    y_enter = o[1] + d[1] * t;
                    tx = exit_t(step[0], cx, 1, o[0], ray.inv[0]);
                    tz = exit_t(step[2], cz, 1, o[2], ray.inv[2]);
                    col = (cx as usize * world.sz + cz as usize) as isize;
                }
            }
        }
    }
}

/// The cells a ray meets between heights `y_low` and `y_high` in a column are all in its air
/// gap: for a falling ray they are floor(y_leave)..=floor(y_enter) (see `scan`), for a rising
/// one floor(y_enter)..=floor(y_leave), and the gap's bounds are integers.
#[inline]
fn in_gap(gap: [f32; 2], y_low: f32, y_high: f32) -> bool {
    (y_low >= gap[0]) & (y_high < gap[1])
}

/// Cells of one column (index of y = 0: `base`) in ray order between the heights where the ray
/// enters and leaves it, skipping the air above the column's top (`top` is one more than its
/// highest block). Returns the first that stops the ray: y, distance, axis crossed, block.
#[allow(clippy::too_many_arguments)]
#[inline]
fn scan(cells: &[Block], base: usize, top: f32, y_enter: f32, y_leave: f32, see_through: Block, ray: &Ray, t: f32, axis: usize) -> Option<(i32, f32, usize, Block)> {
    let top_cell = trunc_i(top) - 1;
    let solid = |y: i32| -> Option<Block> {
        let b = if y < 0 {
            blocks::BEDROCK
        } else {
            debug_assert!(base + (y as usize) < cells.len());
            // SAFETY: callers keep 0 <= y <= top_cell < world height; `base` is a column.
            unsafe { *cells.get_unchecked(base + y as usize) }
        };
        (b != blocks::AIR && b != see_through).then_some(b)
    };
    // The cell the ray enters the column in was entered through its side (or holds the eye);
    // the others through a horizontal face. Cell y is on the ray while y + 1 > y_leave
    // (falling) or y <= y_leave (rising), the float form of comparing with floor(y_leave).
    if ray.falling {
        // Entering above the top, the first cell met is the top one, through its top face.
        let (mut y, cy_in) = if y_enter >= top { (top_cell, i32::MAX) } else { (floor_i(y_enter), floor_i(y_enter)) };
        // Below the world is bedrock, which stops every ray, so this ends by y = -1.
        while (y + 1) as f32 > y_leave {
            if let Some(b) = solid(y) {
                return Some(if y == cy_in { (y, t, axis, b) } else { (y, ((y + 1) as f32 - ray.o[1]) * ray.inv[1], 1, b) });
            }
            y -= 1;
        }
    } else {
        let cy_in = floor_i(y_enter);
        let mut y = cy_in;
        while y <= top_cell && y as f32 <= y_leave {
            if let Some(b) = solid(y) {
                return Some(if y == cy_in { (y, t, axis, b) } else { (y, (y as f32 - ray.o[1]) * ray.inv[1], 1, b) });
            }
            y += 1;
        }
    }
    None
}

/// Per-ray constants.
struct Ray {
    o: [f32; 3],
    inv: [f32; 3],
    falling: bool,
    /// A rising ray that gets this high is done (every block is below it); never for a
    /// falling one.
    done_above: f32,
}

impl Tracer<'_> {
    /// From column (cx, cz) at distance t, crosses 4×4 and 16×16 column groups that lie wholly
    /// below the ray `d` (with `inv_x`, `inv_z` its reciprocals). Returns the new column,
    /// distance and axis crossed when it moved, or None when the ray is done (past max_t, out
    /// of the world, above every block). The ray comes by value, not as a `&Ray`, which made
    /// every ray store its whole struct though few rays come here.
    #[allow(clippy::option_option, clippy::too_many_arguments)]
    fn skip_groups(&self, [dx, dy, dz]: [f32; 3], inv_x: f32, inv_z: f32, cx: i32, cz: i32, t: f32) -> Option<Option<(i32, i32, f32, usize)>> {
        let (world, o, d, inv) = (self.world, self.o, [dx, dy, dz], [inv_x, 0.0, inv_z]);
        let falling = dy < 0.0;
        let step = [sign(d[0]), 0, sign(d[2])];
        let mut level = 1usize;
        let mut moved = false;
        let (mut cx, mut cz, mut t, mut axis) = (cx, cz, t, 0usize);
        let (cx, cz, t, axis) = (&mut cx, &mut cz, &mut t, &mut axis);
        loop {
            let size = 1i32 << LEVEL_SHIFTS[level];
            let (kx, kz) = (*cx & !(size - 1), *cz & !(size - 1));
            let top = world.top_above(level, *cx, *cz);
            let y_enter = o[1] + d[1] * *t;
            let clear = y_enter >= top && {
                let tex = exit_t(step[0], kx, size, o[0], inv[0]);
                let tez = exit_t(step[2], kz, size, o[2], inv[2]);
                let t_exit = fmax(fmin(tex, tez), *t);
                !falling || o[1] + d[1] * fmin(t_exit, self.max_t) >= top
            };
            if !clear {
                if level == 2 {
                    level = 1;
                    continue;
                }
                return Some(moved.then_some((*cx, *cz, *t, *axis)));
            }
            if !falling && y_enter >= self.above_all {
                return None;
            }
            let tex = exit_t(step[0], kx, size, o[0], inv[0]);
            let tez = exit_t(step[2], kz, size, o[2], inv[2]);
            let (t_exit, exit_axis) = if tez < tex { (tez, 2) } else { (tex, 0) };
            let t_exit = fmax(t_exit, *t);
            if t_exit > self.max_t {
                return None;
            }
            let (ox, oz) = (*cx, *cz);
            if exit_axis == 0 {
                *cx = if step[0] > 0 { kx + size } else { kx - 1 };
                *cz = cross(o[2], d[2], t_exit, step[2], *cz, kz, size);
            } else {
                *cz = if step[2] > 0 { kz + size } else { kz - 1 };
                *cx = cross(o[0], d[0], t_exit, step[0], *cx, kx, size);
            }
            if *cx < 0 || *cz < 0 || *cx >= world.sx as i32 || *cz >= world.sz as i32 {
                return None;
            }
            *t = t_exit;
            *axis = exit_axis;
            moved = true;
            level = if ((*cx ^ ox) | (*cz ^ oz)) >> LEVEL_SHIFTS[2] != 0 { 2 } else { 1 };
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

/// `max` without NaN handling: distances here are never NaN (a zero direction component gives
/// an infinite exit distance, never 0·∞).
#[inline]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

#[inline]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// `floor` without a libm call (the x86-64 baseline has no rounding instruction). Exact for
/// |x| < 2^31; beyond that, and for NaN, some value, never a panic (see `trunc_i`).
#[inline]
pub(crate) fn floor_i(x: f32) -> i32 {
    let i = trunc_i(x);
    i.wrapping_sub(((i as f32) > x) as i32)
}

/// `x` truncated toward zero, for |x| < 2^31; beyond that, and for NaN, i32::MIN on x86-64.
/// There it is one `cvttss2si`, where `as` adds four instructions to saturate and to map NaN
/// to 0: the renderer converts several values a pixel, all bounded by the world and the view
/// distance, and no caller indexes memory unchecked with a result it has not range-checked.
#[inline]
pub(crate) fn trunc_i(x: f32) -> i32 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_cvttss_si32, _mm_set_ss};
        // SAFETY: SSE is part of the x86-64 baseline, so these instructions always exist; the
        // conversion itself is defined for every input.
        unsafe { _mm_cvttss_si32(_mm_set_ss(x)) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        x as i32
    }
}

#[inline]
fn sign(x: f32) -> i32 {
    (x > 0.0) as i32 - (x < 0.0) as i32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_i_is_floor_where_it_is_used_and_never_panics_elsewhere() {
        let mut xs: Vec<f32> = (-40_000..40_000).map(|i| i as f32 / 64.0).collect();
        xs.extend([-0.0, 1e-30, -1e-30, 0.999_999_94, -0.999_999_94, 8_388_607.5, -8_388_607.5, 2.1e9, -2.1e9]);
        for x in xs {
            assert_eq!(floor_i(x), x.floor() as i32, "floor of {x}");
            assert_eq!(trunc_i(x), x as i32, "truncation of {x}");
        }
        // Out of range: some value (checked callers discard it), but no overflow panic.
        for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 3e9, -3e9, -1e30] {
            let _ = (floor_i(x), trunc_i(x));
        }
    }
}
