//! Axis-aligned bodies moving through the voxel grid, with Minecraft-like constants per step
//! (20 steps/s): gravity 0.08 with drag 0.98, jump impulse 0.42 (peak ≈1.25 blocks: one block
//! is cleared, two are not), walking 0.215 blocks/step (≈4.3 blocks/s).

use crate::blocks::{self, is_solid};
use crate::grid::World;

pub const GRAVITY: f32 = 0.08;
pub const DRAG: f32 = 0.98;
pub const JUMP_VELOCITY: f32 = 0.42;
pub const WALK_SPEED: f32 = 0.215;
/// Moving in water is slower, as in Minecraft.
pub const WATER_SPEED_FACTOR: f32 = 0.5;
const EPS: f32 = 1e-4;
/// Longest move resolved in one collision pass; faster moves are split so nothing tunnels.
const MAX_SUBSTEP: f32 = 0.45;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// Feet centre.
    pub pos: [f32; 3],
    pub vy: f32,
    pub half_width: f32,
    pub height: f32,
    pub on_ground: bool,
    pub in_water: bool,
    /// Set when the last horizontal move was blocked.
    pub collided_horizontally: bool,
    /// Highest feet y since leaving the ground, for fall damage.
    fall_start: f32,
}

/// What one physics tick did to a body that the game logic cares about.
#[derive(Clone, Copy, Debug, Default)]
pub struct TickResult {
    /// Blocks fallen when it landed this tick (0 otherwise).
    pub landed_after_fall: f32,
}

impl Body {
    pub fn new(pos: [f32; 3], half_width: f32, height: f32) -> Body {
        Body {
            pos,
            vy: 0.0,
            half_width,
            height,
            on_ground: false,
            in_water: false,
            collided_horizontally: false,
            fall_start: pos[1],
        }
    }

    /// True when the box at `pos` overlaps a solid block or leaves the world's sides.
    pub fn collides_at(&self, world: &World, pos: [f32; 3]) -> bool {
        let (x0, x1) = (pos[0] - self.half_width, pos[0] + self.half_width);
        let (z0, z1) = (pos[2] - self.half_width, pos[2] + self.half_width);
        let (y0, y1) = (pos[1], pos[1] + self.height);
        if x0 < 0.0 || z0 < 0.0 || x1 > world.sx as f32 || z1 > world.sz as f32 {
            return true;
        }
        for x in x0.floor() as i32..=(x1 - EPS).floor() as i32 {
            for z in z0.floor() as i32..=(z1 - EPS).floor() as i32 {
                for y in y0.floor() as i32..=(y1 - EPS).floor() as i32 {
                    if is_solid(world.get(x, y, z)) {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Moves along one axis; returns false when blocked (the body stops flush with the block).
    fn move_axis(&mut self, world: &World, axis: usize, d: f32) -> bool {
        if d == 0.0 {
            return true;
        }
        let mut p = self.pos;
        p[axis] += d;
        if !self.collides_at(world, p) {
            self.pos = p;
            return true;
        }
        // Blocked: snap to the grid boundary the box touches, if that spot is free.
        let ext = if axis == 1 { if d > 0.0 { self.height } else { 0.0 } } else { self.half_width.copysign(d) };
        let edge = self.pos[axis] + ext + d;
        let snapped = if d > 0.0 { edge.floor() - ext - EPS } else { edge.ceil() - ext + EPS };
        let mut q = self.pos;
        q[axis] = snapped;
        if (snapped - self.pos[axis]) * d > 0.0 && !self.collides_at(world, q) {
            self.pos = q;
        }
        false
    }

    /// One step: horizontal displacement `wish` (blocks), optional jump, gravity, water.
    pub fn tick(&mut self, world: &World, wish: [f32; 2], jump: bool) -> TickResult {
        let feet_block = world.get(self.pos[0].floor() as i32, (self.pos[1] + 0.4).floor() as i32, self.pos[2].floor() as i32);
        self.in_water = feet_block == blocks::WATER;
        let mut wish = wish;
        if self.in_water {
            wish = [wish[0] * WATER_SPEED_FACTOR, wish[1] * WATER_SPEED_FACTOR];
            // Swimming up, and climbing out at a bank when pushing against it.
            if jump {
                self.vy = if self.collided_horizontally { 0.3 } else { 0.12 };
            }
        } else if jump && self.on_ground {
            self.vy = JUMP_VELOCITY;
        }
        let dist = (wish[0] * wish[0] + wish[1] * wish[1]).sqrt().max(self.vy.abs());
        let n = ((dist / MAX_SUBSTEP).ceil() as usize).max(1);
        let mut blocked_h = false;
        let mut blocked_y = false;
        for _ in 0..n {
            blocked_h |= !self.move_axis(world, 0, wish[0] / n as f32);
            blocked_h |= !self.move_axis(world, 2, wish[1] / n as f32);
            if !self.move_axis(world, 1, self.vy / n as f32) {
                blocked_y = true;
                break;
            }
        }
        self.collided_horizontally = blocked_h;
        let falling = self.vy < 0.0;
        let was_on_ground = self.on_ground;
        self.on_ground = blocked_y && falling;
        if blocked_y {
            self.vy = 0.0;
        }
        if self.in_water {
            self.vy = self.vy * 0.8 - 0.02;
        } else {
            self.vy = (self.vy - GRAVITY) * DRAG;
        }
        let mut res = TickResult::default();
        if self.on_ground || self.in_water {
            if self.on_ground && !was_on_ground && !self.in_water {
                res.landed_after_fall = (self.fall_start - self.pos[1]).max(0.0);
            }
            self.fall_start = self.pos[1];
        } else {
            self.fall_start = self.fall_start.max(self.pos[1]);
        }
        res
    }
}
