//! Sheep: a random-walk AI on a physics body, and the box model the renderer and the
//! agent's reach both intersect.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::blocks;
use crate::grid::World;
use crate::physics::Body;
use crate::semantic;

pub const SHEEP_HALF_WIDTH: f32 = 0.45;
pub const SHEEP_HEIGHT: f32 = 1.3;
const SHEEP_SPEED: f32 = 0.08;

#[derive(Clone, Debug, PartialEq)]
pub struct Sheep {
    pub body: Body,
    /// Degrees; the sheep faces (-sin yaw, 0, cos yaw) like the agent.
    pub yaw: f32,
    pub sheared: bool,
    walking: bool,
    timer: u32,
}

/// One box of a model in the model's frame (x across, y up from the feet, z forward).
#[derive(Clone, Copy, Debug)]
pub struct ModelBox {
    pub min: [f32; 3],
    pub max: [f32; 3],
    pub colour: [u8; 3],
    /// Wool gets a fluffy texel pattern; skin and face are flat.
    pub textured: bool,
}

const WOOL: [u8; 3] = [232, 232, 226];
const SKIN: [u8; 3] = [214, 160, 140];
const FACE: [u8; 3] = [200, 150, 130];
const LEG: [u8; 3] = [205, 200, 190];

const fn mb(min: [f32; 3], max: [f32; 3], colour: [u8; 3], textured: bool) -> ModelBox {
    ModelBox { min, max, colour, textured }
}

const LEGS: [ModelBox; 4] = [
    mb([-0.32, 0.0, 0.22], [-0.1, 0.55, 0.44], LEG, false),
    mb([0.1, 0.0, 0.22], [0.32, 0.55, 0.44], LEG, false),
    mb([-0.32, 0.0, -0.44], [-0.1, 0.55, -0.22], LEG, false),
    mb([0.1, 0.0, -0.44], [0.32, 0.55, -0.22], LEG, false),
];

/// Woolly sheep: wide white body, woolly head with a skin-coloured face.
pub const SHEEP_MODEL: [ModelBox; 7] = [
    mb([-0.42, 0.5, -0.6], [0.42, 1.15, 0.55], WOOL, true),
    mb([-0.24, 0.75, 0.5], [0.24, 1.25, 0.92], WOOL, true),
    mb([-0.18, 0.8, 0.9], [0.18, 1.15, 0.96], FACE, false),
    LEGS[0],
    LEGS[1],
    LEGS[2],
    LEGS[3],
];

/// Sheared: a thin pink-beige body and bare head.
pub const SHEARED_MODEL: [ModelBox; 7] = [
    mb([-0.3, 0.58, -0.5], [0.3, 1.02, 0.5], SKIN, false),
    mb([-0.2, 0.78, 0.48], [0.2, 1.18, 0.9], SKIN, false),
    mb([-0.16, 0.82, 0.88], [0.16, 1.1, 0.93], FACE, false),
    LEGS[0],
    LEGS[1],
    LEGS[2],
    LEGS[3],
];

/// Box around both models, tested first.
const MODEL_BOUNDS: ModelBox = mb([-0.45, 0.0, -0.65], [0.45, 1.3, 1.0], WOOL, false);

/// Half the diagonal of `MODEL_BOUNDS` (sqrt(0.45² + 0.65² + 0.825²) ≈ 1.144), with a margin
/// for rounding: the radius of `Sheep::bounding_sphere`.
const BOUNDS_RADIUS: f32 = 1.15;

/// Ray (origin, inverse direction) against a box: entry distance and entry axis, if the ray
/// enters it before `limit`.
#[inline]
fn slab(b: &ModelBox, lo: [f32; 3], inv: [f32; 3], limit: f32) -> Option<(f32, usize)> {
    let mut t0 = 0.0f32;
    let mut t1 = limit;
    let mut axis = 0;
    for a in 0..3 {
        let ta = (b.min[a] - lo[a]) * inv[a];
        let tb = (b.max[a] - lo[a]) * inv[a];
        let (tn, tf) = if ta < tb { (ta, tb) } else { (tb, ta) };
        if tn > t0 {
            t0 = tn;
            axis = a;
        }
        t1 = t1.min(tf);
    }
    (t0 <= t1 && t0 < limit && !t0.is_nan()).then_some((t0, axis))
}

impl Sheep {
    pub fn new(pos: [f32; 3], yaw: f32) -> Sheep {
        Sheep { body: Body::new(pos, SHEEP_HALF_WIDTH, SHEEP_HEIGHT), yaw, sheared: false, walking: false, timer: 0 }
    }

    pub fn pos(&self) -> [f32; 3] {
        self.body.pos
    }

    pub fn model(&self) -> &'static [ModelBox] {
        if self.sheared { &SHEARED_MODEL } else { &SHEEP_MODEL }
    }

    pub fn class(&self) -> u8 {
        if self.sheared { semantic::SHEEP_SHEARED } else { semantic::SHEEP }
    }

    /// Centre of the body, where the agent aims.
    pub fn centre(&self) -> [f32; 3] {
        let p = self.body.pos;
        [p[0], p[1] + 0.85, p[2]]
    }

    /// Random walk: idle or walk straight for a while, turn at water and walls, hop 1-block steps.
    pub fn tick(&mut self, world: &World, rng: &mut ChaCha8Rng) {
        if self.timer == 0 {
            self.walking = rng.random_bool(0.5);
            self.timer = rng.random_range(20..80);
            if self.walking {
                self.yaw = rng.random_range(0.0..360.0);
            }
        }
        self.timer -= 1;
        let (s, c) = self.yaw.to_radians().sin_cos();
        let mut wish = [0.0, 0.0];
        if self.walking {
            let ahead = [self.body.pos[0] - s * 0.9, self.body.pos[2] + c * 0.9];
            let (ax, az) = (ahead[0].floor() as i32, ahead[1].floor() as i32);
            let fy = self.body.pos[1].floor() as i32;
            // Sheep keep out of water and away from drops, like Minecraft's pathing does.
            let water_ahead = world.get(ax, fy, az) == blocks::WATER || world.get(ax, fy - 1, az) == blocks::WATER;
            let drop_ahead = (1..=3).all(|d| !blocks::is_solid(world.get(ax, fy - d, az)));
            if water_ahead || drop_ahead {
                self.yaw = (self.yaw + 180.0) % 360.0;
                self.timer = self.timer.min(20);
            } else {
                wish = [-s * SHEEP_SPEED, c * SHEEP_SPEED];
            }
        }
        let jump = self.walking && self.body.collided_horizontally && self.body.on_ground;
        self.body.tick(world, wish, jump);
    }

    /// World position of a point given in the model's frame, for the sheep's (sin, cos) yaw.
    fn to_world(&self, (s, c): (f32, f32), m: [f32; 3]) -> [f32; 3] {
        let p = self.body.pos;
        [p[0] - c * m[0] - s * m[2], p[1] + m[1], p[2] - s * m[0] + c * m[2]]
    }

    /// The eight corners of the box around the model (either model), in world space.
    pub fn bounds_corners(&self, rot: (f32, f32)) -> [[f32; 3]; 8] {
        let (lo, hi) = (MODEL_BOUNDS.min, MODEL_BOUNDS.max);
        std::array::from_fn(|k| self.to_world(rot, [if k & 1 == 0 { lo[0] } else { hi[0] }, if k & 2 == 0 { lo[1] } else { hi[1] }, if k & 4 == 0 { lo[2] } else { hi[2] }]))
    }

    /// A sphere holding the model: its centre in world space and its radius.
    pub fn bounding_sphere(&self, rot: (f32, f32)) -> ([f32; 3], f32) {
        let (lo, hi) = (MODEL_BOUNDS.min, MODEL_BOUNDS.max);
        (self.to_world(rot, std::array::from_fn(|a| 0.5 * (lo[a] + hi[a]))), BOUNDS_RADIUS)
    }

    /// Ray against the model: nearest hit distance (in units of `dir`), box index and local
    /// hit point, if within `t_max`.
    pub fn intersect(&self, origin: [f32; 3], dir: [f32; 3], t_max: f32) -> Option<(f32, usize, [f32; 3], usize)> {
        self.intersect_rot(self.rotation(), origin, dir, t_max)
    }

    /// (sin, cos) of the yaw, computed once per frame by the renderer.
    pub fn rotation(&self) -> (f32, f32) {
        self.yaw.to_radians().sin_cos()
    }

    pub fn intersect_rot(&self, (s, c): (f32, f32), origin: [f32; 3], dir: [f32; 3], t_max: f32) -> Option<(f32, usize, [f32; 3], usize)> {
        // Model axes in world space: right = (-c, 0, -s), forward = (-s, 0, c).
        let p = self.body.pos;
        let d0 = [origin[0] - p[0], origin[1] - p[1], origin[2] - p[2]];
        let lo = [-c * d0[0] - s * d0[2], d0[1], -s * d0[0] + c * d0[2]];
        let ld = [-c * dir[0] - s * dir[2], dir[1], -s * dir[0] + c * dir[2]];
        let inv = [1.0 / ld[0], 1.0 / ld[1], 1.0 / ld[2]];
        slab(&MODEL_BOUNDS, lo, inv, t_max)?;
        let mut best: Option<(f32, usize, [f32; 3], usize)> = None;
        let mut limit = t_max;
        for (bi, b) in self.model().iter().enumerate() {
            if let Some((t0, axis)) = slab(b, lo, inv, limit) {
                limit = t0;
                let hit = [lo[0] + ld[0] * t0, lo[1] + ld[1] * t0, lo[2] + ld[2] * t0];
                best = Some((t0, bi, hit, axis));
            }
        }
        best
    }
}
