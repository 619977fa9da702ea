//! A per-frame proof that a rising ray reaches the sky, so that the renderer need not walk it.
//! Sky rays are few (≈ 9 % at the bench's views) but the dearest: they cross the terrain all
//! the way to the view distance, passing over tree crowns and hills that stop the group skip.
//! The proof: for each bin of horizontal direction, the least slope (height over horizontal
//! distance) that clears every column that could lie under a ray of that bin. A ray rising
//! more steeply meets no block, and the walk would return None for it; sky pixels do not
//! depend on how the walk ended, so skipping it changes no bit.
//!
//! Directions are binned by τ = λ/φ, their offset to the right (λ) over their distance ahead
//! (φ) along the camera's horizontal axes: uniform in τ is uniform across the screen at level
//! pitch, and the τ range of a square of columns is that of its corners (λ/φ is monotone along
//! any segment where φ > 0), with no trigonometry.

use crate::grid::{World, LEVEL_SHIFTS};
use crate::raycast::trunc_i;

/// Most bins in a frame (four per pixel column of a 256-wide frame).
const MAX_BINS: usize = 1024;
/// Bins per pixel column of the frame.
const BINS_PER_COLUMN: usize = 4;
/// Height (blocks) by which a proven ray clears every block, and by which distances are
/// shortened: far above the walk's float error (≈ 1e-4 blocks over the view distance), so a
/// proven ray is one the walk cannot see hit anything.
const MARGIN: f32 = 0.01;
/// Relative widening of each square's τ range, against rounding in a ray's τ.
const TAU_SLACK: f32 = 1e-4;
/// Beyond this horizontal distance a 4×4 group counts as one column as high as its highest.
const COARSE_FROM: f32 = 12.0;
/// Blocks beyond the view distance that the horizon still covers, against rounding in the
/// walk's distances.
const REACH_SLACK: f32 = 1.0;
/// Widest |τ| binned (≈ 83° off the camera's heading).
const TAU_CAP: f32 = 8.0;

pub(crate) struct Horizon {
    /// Per bin, the least slope (height over horizontal distance) of a rising ray that passes
    /// over every column under the bin; +∞ where nothing is proven.
    need: [f32; MAX_BINS],
    bins: usize,
    eye: [f32; 3],
    /// The camera's horizontal heading (φ axis) and right (λ axis), unit x–z vectors from
    /// the renderer's basis.
    ahead: [f32; 2],
    right: [f32; 2],
    tau_lo: f32,
    /// Bins per unit of τ.
    scale: f32,
}

impl Horizon {
    /// None when no ray of the frame can be proven: none rises, or a block above the eye
    /// stands in its own column (under a tree crown; proving the rays that pass beneath it
    /// cost more to build than it saved). `(f, r, u)` is the camera's basis
    /// ([`crate::render::basis`]), `tan_x`, `tan_y` the frustum's half extents, `width` its
    /// pixel columns.
    pub(crate) fn build(world: &World, eye: [f32; 3], (f, r, u): ([f32; 3], [f32; 3], [f32; 3]), (tan_x, tan_y): (f32, f32), width: usize, max_t: f32) -> Option<Horizon> {
        // The right vector is level, (−cos yaw, 0, −sin yaw); sin and cos of the pitch are
        // −f_y and u_y.
        let (sp, cp) = (-f[1], u[1]);
        // The top row rises most; camera-space (a, b, c) has φ = b·sin(pitch) + c·cos(pitch)
        // and height b·cos(pitch) − c·sin(pitch).
        if cp * tan_y - sp <= 0.0 {
            return None;
        }
        let (cx, cz) = (eye[0].floor() as i32, eye[2].floor() as i32);
        if cx < 0 || cz < 0 || cx >= world.sx as i32 || cz >= world.sz as i32 || world.top_above(0, cx, cz) > eye[1] - MARGIN {
            return None;
        }
        // τ of the frame's corners bounds that of every ray (where φ > 0 at all four).
        let tau_max = [-tan_y, tan_y]
            .iter()
            .map(|&v| {
                let phi = v * sp + cp;
                if phi > 0.0 { tan_x / phi } else { TAU_CAP }
            })
            .fold(0.0f32, f32::max)
            .min(TAU_CAP);
        let bins = (BINS_PER_COLUMN * width).min(MAX_BINS);
        let mut h = Horizon {
            need: [0.0; MAX_BINS],
            bins,
            eye,
            ahead: [r[2], -r[0]],
            right: [r[0], r[2]],
            tau_lo: -tau_max,
            scale: bins as f32 / (2.0 * tau_max),
        };
        // The walk enters a column while its (rounded) distance is within max_t; a block
        // further on is more than rounding away.
        h.cover(world, max_t + REACH_SLACK);
        Some(h)
    }

    /// Raises the bins under every column that stands above the eye within `max_t`,
    /// descending from 16×16 groups to 4×4 groups to columns and skipping any group whose top
    /// cannot stop a rising ray.
    fn cover(&mut self, world: &World, max_t: f32) {
        let low = self.eye[1] - MARGIN;
        let reach = |e: f32, n: usize| ((e - max_t).floor().max(0.0) as i32, ((e + max_t).floor() as i32).min(n as i32 - 1));
        let (x_lo, x_hi) = reach(self.eye[0], world.sx);
        let (z_lo, z_hi) = reach(self.eye[2], world.sz);
        let [_, s1, s2] = LEVEL_SHIFTS;
        for gx in (x_lo >> s2)..=(x_hi >> s2) {
            for gz in (z_lo >> s2)..=(z_hi >> s2) {
                let (x2, z2) = (gx << s2, gz << s2);
                if world.top_above(2, x2, z2) <= low || self.square(x2, z2, 1 << s2, max_t).is_none() {
                    continue;
                }
                for x1 in (x2..x2 + (1 << s2)).step_by(1 << s1) {
                    for z1 in (z2..z2 + (1 << s2)).step_by(1 << s1) {
                        if x1 >= world.sx as i32 || z1 >= world.sz as i32 || world.top_above(1, x1, z1) <= low {
                            continue;
                        }
                        let Some((rho, b0, b1)) = self.square(x1, z1, 1 << s1, max_t) else { continue };
                        if rho > COARSE_FROM {
                            self.raise(world.top_above(1, x1, z1), rho, b0, b1);
                            continue;
                        }
                        for x in x1..(x1 + (1 << s1)).min(world.sx as i32) {
                            for z in z1..(z1 + (1 << s1)).min(world.sz as i32) {
                                let top = world.top_above(0, x, z);
                                if top > low {
                                    if let Some((rho, b0, b1)) = self.square(x, z, 1, max_t) {
                                        self.raise(top, rho, b0, b1);
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// Raises bins b0..=b1 to the least slope that passes over a top `top` at horizontal
    /// distance `rho` (shortened by MARGIN; the top raised by it).
    #[inline]
    fn raise(&mut self, top: f32, rho: f32, b0: usize, b1: usize) {
        let slope = if rho > MARGIN { (top - self.eye[1] + MARGIN) / (rho - MARGIN) } else { f32::INFINITY };
        for n in &mut self.need[b0..=b1] {
            *n = n.max(slope);
        }
    }

    /// For the square of columns [x, x + size) × [z, z + size): its least horizontal distance
    /// from the eye and the bins a ray over it may fall in; None when no binned ray passes
    /// over it within `max_t`.
    fn square(&self, x: i32, z: i32, size: i32, max_t: f32) -> Option<(f32, usize, usize)> {
        let (x0, x1) = (x as f32 - self.eye[0], (x + size) as f32 - self.eye[0]);
        let (z0, z1) = (z as f32 - self.eye[2], (z + size) as f32 - self.eye[2]);
        let dx = (x0.max(0.0)).max(-x1);
        let dz = (z0.max(0.0)).max(-z1);
        let rho = (dx * dx + dz * dz).sqrt();
        if rho > max_t {
            return None;
        }
        if rho <= MARGIN {
            return Some((rho, 0, self.bins - 1));
        }
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        let (mut pos, mut neg, mut behind) = (false, false, false);
        for (qx, qz) in [(x0, z0), (x1, z0), (x0, z1), (x1, z1)] {
            let phi = qx * self.ahead[0] + qz * self.ahead[1];
            let lambda = qx * self.right[0] + qz * self.right[1];
            pos |= lambda > 0.0;
            neg |= lambda <= 0.0;
            if phi > 0.0 {
                let tau = lambda / phi;
                lo = lo.min(tau);
                hi = hi.max(tau);
            } else {
                behind = true;
            }
        }
        if lo > hi {
            // Wholly behind the eye's plane (its distance rules out the sliver at φ ≈ 0).
            return None;
        }
        if behind {
            // Reaching round beside the eye, the range opens toward the side(s) it reaches.
            if pos {
                hi = f32::INFINITY;
            }
            if neg {
                lo = f32::NEG_INFINITY;
            }
        }
        let lo = lo - TAU_SLACK * (1.0 + lo.abs());
        let hi = hi + TAU_SLACK * (1.0 + hi.abs());
        let last = self.bins as f32 - 1.0;
        let b0 = ((lo - self.tau_lo) * self.scale).floor();
        let b1 = ((hi - self.tau_lo) * self.scale).floor();
        if b1 < 0.0 || b0 > last {
            return None;
        }
        Some((rho, b0.max(0.0) as usize, b1.min(last) as usize))
    }

    /// Whether the ray of world direction `d` from the eye provably meets no block.
    #[inline]
    pub(crate) fn clears(&self, d: [f32; 3]) -> bool {
        if d[1] <= 0.0 {
            return false;
        }
        let phi = d[0] * self.ahead[0] + d[2] * self.ahead[1];
        if phi <= 0.0 {
            return false;
        }
        let lambda = d[0] * self.right[0] + d[2] * self.right[1];
        let b = (lambda / phi - self.tau_lo) * self.scale;
        if !(b >= 0.0 && b < self.bins as f32) {
            return false;
        }
        // SAFETY: 0 <= b < bins <= MAX_BINS.
        let need = unsafe { *self.need.get_unchecked(trunc_i(b) as usize) };
        d[1] > need * (d[0] * d[0] + d[2] * d[2]).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks;
    use crate::raycast::trace;
    use crate::render::{basis, Camera, Renderer};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const VIEW: f32 = 48.0;

    /// A `w`×`w` renderer at a 70° field of view, and its tangent.
    fn renderer(w: usize) -> (Renderer, f32) {
        (Renderer::new(w, w, 70.0, 1.0, VIEW), 35f32.to_radians().tan())
    }

    #[test]
    fn a_proven_ray_meets_no_block() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut proven, mut sky) = (0usize, 0usize);
        let (r, tan) = renderer(48);
        for seed in 0..3 {
            let world = crate::gen::generate(seed, 96, 96, 48).world;
            for _ in 0..120 {
                // Eyes on the ground and in the air, over land and water, near edges too.
                let (x, z) = (rng.random_range(0.0..96.0f32), rng.random_range(0.0..96.0f32));
                // Above the solid run from y = 0: under tree crowns too.
                let ground = world.column_gaps()[x as usize * world.sz + z as usize][0];
                let eye = [x, ground + rng.random_range(0.0..6.0f32), z];
                let (yaw, pitch) = (rng.random_range(-180.0..180.0f32), rng.random_range(-70.0..70.0f32));
                let in_water = world.get(eye[0].floor() as i32, eye[1].floor() as i32, eye[2].floor() as i32) == blocks::WATER;
                let cam = Camera { eye, yaw, pitch };
                let Some(h) = Horizon::build(&world, eye, basis(yaw, pitch), (tan, tan), 48, VIEW) else { continue };
                for d in r.world_rays(&cam) {
                    let hit = trace(&world, eye, d, VIEW, in_water);
                    sky += hit.is_none() as usize;
                    if h.clears(d) {
                        assert!(hit.is_none(), "proven sky but hit {hit:?}: eye {eye:?}, yaw {yaw}, pitch {pitch}, d {d:?}");
                        proven += 1;
                    }
                }
            }
        }
        // Not vacuous: most of the sky is proven.
        assert!(proven * 2 > sky, "{proven} of {sky} sky rays proven");
    }

    #[test]
    fn the_view_distance_is_covered_with_a_margin() {
        // A wall exactly the view distance away along −x (found in review): the walk's
        // distance to it is 48.0, within max_t, so it hits, and the horizon must cover it.
        let mut world = World::new_empty(96, 96, 32, 2);
        for x in 0..96 {
            for z in 0..96 {
                world.set(x, 0, z, blocks::STONE);
                if x == 15 {
                    for y in 1..20 {
                        world.set(x, y, z, blocks::STONE);
                    }
                }
            }
        }
        let eye = [64.0, 10.0, 48.5];
        let d = [-1.0, 1e-4, 0.0];
        assert!(trace(&world, eye, d, VIEW, false).is_some_and(|h| h.t == VIEW));
        let (_, tan) = renderer(8);
        let h = Horizon::build(&world, eye, basis(90.0, 0.0), (tan, tan), 64, VIEW).expect("rays rise");
        assert!(!h.clears(d));
        assert!(h.clears([-0.8, 0.6, 0.0]));
    }

    #[test]
    fn a_pillar_blocks_the_bins_behind_it_and_no_others() {
        let mut world = World::new_empty(64, 64, 32, 4);
        for x in 0..64 {
            for z in 0..64 {
                for y in 0..5 {
                    world.set(x, y, z, blocks::STONE);
                }
            }
        }
        // A pillar 10 blocks ahead (+z at yaw 0), 6 blocks above the eye.
        for y in 5..13 {
            world.set(32, y, 42, blocks::STONE);
        }
        let eye = [32.5, 6.62, 32.5];
        let tan = 35f32.to_radians().tan();
        let h = Horizon::build(&world, eye, basis(0.0, 0.0), (tan, tan), 64, VIEW).expect("rays rise");
        let toward = |dx: f32, dy: f32| {
            let n = (dx * dx + dy * dy + 1.0).sqrt();
            [dx / n, dy / n, 1.0 / n]
        };
        // At the pillar: hits, unproven. Just over its top (6.38 above the eye at ≤ 9.5
        // blocks): proven. Beside it at the same slope: proven. Level or falling: never.
        assert!(trace(&world, eye, toward(0.0, 0.3), VIEW, false).is_some());
        assert!(!h.clears(toward(0.0, 0.3)));
        assert!(h.clears(toward(0.0, 0.7)));
        assert!(h.clears(toward(0.3, 0.3)));
        assert!(!h.clears(toward(0.3, 0.0)) && !h.clears(toward(0.3, -0.2)));
        // With a block over the eye's head (a tree crown) there is no horizon.
        let mut roofed = world.clone();
        roofed.set(32, 9, 32, blocks::STONE);
        assert!(Horizon::build(&roofed, eye, basis(0.0, 0.0), (tan, tan), 64, VIEW).is_none());
    }
}
