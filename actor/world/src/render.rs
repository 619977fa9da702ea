//! CPU first-person renderer: one ray per pixel (`raycast::Tracer`, which skips the air above
//! the terrain column by column) that stops at the view distance, except rising rays that a
//! per-frame horizon (module `horizon`) proves reach the sky; procedural textures with
//! distance-picked mips, face shading, sky gradient and distance fog; then sheep box models
//! over the pixels their screen box covers.
//! Writes RGB, semantic class and depth for the same pixels into a reused [`Frame`].

use crate::blocks;
use crate::entities::Sheep;
use crate::grid::World;
use crate::horizon::Horizon;
use crate::raycast::{floor_i, trunc_i};
pub use crate::raycast::{trace, Hit, Tracer};
use crate::semantic;
use crate::texture::{self, Textures, FACE_BOTTOM, FACE_SIDE, FACE_TOP, LEVELS};

/// One rendered view. `rgb` is H×W×3 row-major, `semantic` and `depth` H×W. Depth is the
/// distance along the ray in blocks; sky and anything past the view distance get the view distance.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    pub semantic: Vec<u8>,
    pub depth: Vec<f32>,
}

impl Frame {
    pub fn new(width: usize, height: usize) -> Frame {
        let n = width * height;
        Frame { width, height, rgb: vec![0; n * 3], semantic: vec![0; n], depth: vec![0.0; n] }
    }

    /// Share of pixels of one class.
    pub fn class_fraction(&self, class: u8) -> f32 {
        if self.semantic.is_empty() {
            return 0.0;
        }
        self.semantic.iter().filter(|&&c| c == class).count() as f32 / self.semantic.len() as f32
    }

    /// The semantic map in false colour, H×W×3.
    pub fn semantic_rgb(&self) -> Vec<u8> {
        self.semantic.iter().flat_map(|&c| semantic::false_colour(c)).collect()
    }
}

/// Eye position and view angles in degrees. Yaw 0 looks along +z, positive yaw turns right
/// (towards −x); positive pitch looks down.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: [f32; 3],
    pub yaw: f32,
    pub pitch: f32,
}

/// Forward, right and up unit vectors of a view.
pub fn basis(yaw: f32, pitch: f32) -> ([f32; 3], [f32; 3], [f32; 3]) {
    let (sy, cy) = yaw.to_radians().sin_cos();
    let (sp, cp) = pitch.to_radians().sin_cos();
    let f = [-sy * cp, -sp, cy * cp];
    let r = [-cy, 0.0, -sy];
    let u = [-sy * sp, cp, cy * sp];
    (f, r, u)
}

#[inline]
fn frac(x: f32) -> f32 {
    x - floor_i(x) as f32
}

const SKY_HORIZON: [f32; 3] = [182.0, 208.0, 255.0];
const SKY_ZENITH: [f32; 3] = [112.0, 160.0, 250.0];
const WATER_FOG: [f32; 3] = [28.0, 55.0, 140.0];
const UNDERWATER_VIEW: f32 = 14.0;

/// Per-resolution precomputation: camera-space unit ray per pixel and the mip distances.
pub struct Renderer {
    pub width: usize,
    pub height: usize,
    pub view_distance: f32,
    /// (x right, y up, z forward) unit direction per pixel.
    rays: Vec<[f32; 3]>,
    /// Distance from which mip level l+1 is used instead of l.
    mip_dist: [f32; LEVELS - 1],
    tan_x: f32,
    tan_y: f32,
    textures: Textures,
}

impl Renderer {
    /// `fov_deg` is the vertical field of view; `aspect` the frustum's width/height.
    pub fn new(width: usize, height: usize, fov_deg: f32, aspect: f32, view_distance: f32) -> Renderer {
        let tan_y = (fov_deg.to_radians() * 0.5).tan();
        let tan_x = tan_y * aspect;
        let mut rays = Vec::with_capacity(width * height);
        for j in 0..height {
            let v = (1.0 - (j as f32 + 0.5) / height as f32 * 2.0) * tan_y;
            for i in 0..width {
                let u = ((i as f32 + 0.5) / width as f32 * 2.0 - 1.0) * tan_x;
                let il = 1.0 / (1.0 + u * u + v * v).sqrt();
                rays.push([u * il, v * il, il]);
            }
        }
        // A texel of level l covers 2^l/16 blocks; use it once a pixel spans more than that.
        let pixel_angle = 2.0 * tan_y / height as f32;
        let mut mip_dist = [0.0; LEVELS - 1];
        for (l, m) in mip_dist.iter_mut().enumerate() {
            *m = (1u32 << l) as f32 / texture::TEX as f32 / pixel_angle;
        }
        Renderer { width, height, view_distance, rays, mip_dist, tan_x, tan_y, textures: Textures::new() }
    }

    pub fn render(&self, world: &World, sheep: &[Sheep], cam: &Camera, out: &mut Frame) {
        self.render_terrain(world, cam, out);
        self.draw_entities(world, sheep, cam, out);
    }

    /// The blocks alone: a function of the world's blocks (its revision) and the camera only,
    /// so a caller may keep it and skip tracing when neither changed.
    pub fn render_terrain(&self, world: &World, cam: &Camera, out: &mut Frame) {
        let (w, h) = (self.width, self.height);
        if out.width != w || out.height != h || out.rgb.len() != w * h * 3 {
            *out = Frame::new(w, h);
        }
        let view = self.view(world, cam);
        let tracer = Tracer::new(world, cam.eye, view.fog.max_t, view.fog.in_water);
        // Under water the walk sees through water, which the proof does not model.
        let horizon = if view.fog.in_water { None } else { Horizon::build(world, cam.eye, view.basis, (self.tan_x, self.tan_y), w, view.fog.max_t) };
        self.pixels(&tracer, horizon.as_ref(), view.basis, &view.fog, out);
    }

    /// Draws the sheep over a frame of [`Renderer::render_terrain`] from the same camera.
    pub fn draw_entities(&self, world: &World, sheep: &[Sheep], cam: &Camera, out: &mut Frame) {
        let view = self.view(world, cam);
        for s in sheep {
            self.draw_sheep(s, cam, view.basis, view.fog.in_water, view.fog.max_t, view.fog.start, out);
        }
    }

    fn view(&self, world: &World, cam: &Camera) -> View {
        let eye = cam.eye;
        let in_water = world.get(eye[0].floor() as i32, eye[1].floor() as i32, eye[2].floor() as i32) == blocks::WATER;
        let max_t = if in_water { UNDERWATER_VIEW } else { self.view_distance };
        let fog_start = if in_water { 0.0 } else { 0.4 * max_t };
        let fog_scale = 1.0 / (max_t - fog_start);
        View { basis: basis(cam.yaw, cam.pitch), fog: Fog { max_t, start: fog_start, scale: fog_scale, in_water } }
    }

    /// Traces and shades every pixel (sheep come after).
    fn pixels(&self, tracer: &Tracer, horizon: Option<&Horizon>, (f, r, u): ([f32; 3], [f32; 3], [f32; 3]), fog: &Fog, out: &mut Frame) {
        let eye = tracer.eye();
        let pixels = self.rays.iter().zip(out.rgb.chunks_exact_mut(3)).zip(out.semantic.iter_mut().zip(out.depth.iter_mut()));
        for ((ray, rgb), (class, depth)) in pixels {
            let d = to_world(*ray, f, r, u);
            let sky = horizon.is_some_and(|h| h.clears(d));
            let (colour, c, t) = match if sky { None } else { tracer.trace(d) } {
                None => (to_u8(sky_colour(d[1], fog.in_water)), semantic::SKY, fog.max_t),
                Some(hit) => (self.shade_block(&hit, eye, d, fog), hit.block, hit.t),
            };
            rgb.copy_from_slice(&colour);
            *class = c;
            *depth = t;
        }
    }

    /// The world direction of every pixel's ray from `cam`, in pixel order.
    #[cfg(test)]
    pub(crate) fn world_rays<'a>(&'a self, cam: &Camera) -> impl Iterator<Item = [f32; 3]> + 'a {
        let (f, r, u) = basis(cam.yaw, cam.pitch);
        self.rays.iter().map(move |&ray| to_world(ray, f, r, u))
    }

    fn mip_level(&self, t: f32) -> usize {
        // The distances rise, so this counts the ones passed without a branch per level.
        self.mip_dist.iter().map(|&d| (t > d) as usize).sum()
    }

    fn shade_block(&self, hit: &Hit, eye: [f32; 3], d: [f32; 3], fog: &Fog) -> [u8; 3] {
        let k = ((hit.t - fog.start) * fog.scale).clamp(0.0, 1.0);
        let p = [eye[0] + d[0] * hit.t, eye[1] + d[1] * hit.t, eye[2] + d[2] * hit.t];
        // Variants index `texture::LIT_SHADE`.
        let (face, variant, u, v) = match hit.axis {
            0 => (FACE_SIDE, 1, frac(p[2]), 1.0 - frac(p[1])),
            2 => (FACE_SIDE, 2, frac(p[0]), 1.0 - frac(p[1])),
            1 if hit.step < 0 => (FACE_TOP, 0, frac(p[0]), frac(p[2])),
            1 => (FACE_BOTTOM, 3, frac(p[0]), frac(p[2])),
            _ => return to_u8(self.fogged([20.0, 20.0, 20.0], k, d, fog)),
        };
        let offset = texture::texel_offset(u, v, self.mip_level(hit.t));
        if k > 0.0 {
            let tx = self.textures.texel(hit.block, face, offset);
            let shade = texture::LIT_SHADE[variant];
            to_u8(self.fogged([tx[0] as f32 * shade, tx[1] as f32 * shade, tx[2] as f32 * shade], k, d, fog))
        } else {
            // Unfogged: the shaded texel as `to_u8` writes it, from the table.
            let c = self.textures.lit(hit.block, variant, offset);
            [c[0], c[1], c[2]]
        }
    }

    /// A block colour in fog of weight `k` (mixing with weight 0 returns it exactly).
    #[inline]
    fn fogged(&self, colour: [f32; 3], k: f32, d: [f32; 3], fog: &Fog) -> [f32; 3] {
        if k > 0.0 { mix(colour, sky_colour(d[1], fog.in_water), k) } else { colour }
    }

    /// Screen rectangle [x0, x1) × [y0, y1) that may show the sheep; None when off screen.
    fn screen_rect(&self, s: &Sheep, rot: (f32, f32), cam: &Camera, (f, r, u): ([f32; 3], [f32; 3], [f32; 3])) -> Option<[usize; 4]> {
        let (mut x0, mut x1, mut y0, mut y1) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
        let (mut near, mut behind) = (0, 0);
        // The model's own (turned) box: the pixels a pixel-centre ray could hit it from lie
        // within its corners' projections, and the rounding below keeps half a pixel spare.
        for q in s.bounds_corners(rot) {
            let rel = [q[0] - cam.eye[0], q[1] - cam.eye[1], q[2] - cam.eye[2]];
            let z = dot(rel, f);
            if z < 0.05 {
                near += 1;
                // Only a box wholly behind the eye's plane is out of every ray's way.
                behind += (z < -1e-3) as usize;
                continue;
            }
            let sx = dot(rel, r) / z / self.tan_x;
            let sy = dot(rel, u) / z / self.tan_y;
            x0 = x0.min(sx);
            x1 = x1.max(sx);
            y0 = y0.min(sy);
            y1 = y1.max(sy);
        }
        if behind == 8 {
            return None;
        }
        if near > 0 {
            // At or across the eye plane: the projection is unbounded, test the whole screen.
            return Some([0, self.width, 0, self.height]);
        }
        let to_px = |v: f32, n: usize| (((v + 1.0) * 0.5 * n as f32).floor().max(0.0) as usize).min(n);
        let (px0, px1) = (to_px(x0, self.width), (to_px(x1, self.width) + 1).min(self.width));
        // Screen y grows downward.
        let (py0, py1) = (to_px(-y1, self.height), (to_px(-y0, self.height) + 1).min(self.height));
        (px0 < px1 && py0 < py1).then_some([px0, px1, py0, py1])
    }

    #[allow(clippy::too_many_arguments)]
    fn draw_sheep(&self, s: &Sheep, cam: &Camera, b: ([f32; 3], [f32; 3], [f32; 3]), in_water: bool, max_t: f32, fog_start: f32, out: &mut Frame) {
        // The sphere round the model's box: no ray meets the model nearer than `near`, so
        // pixels whose terrain is nearer skip the box tests (most of the rectangle when the
        // sheep is behind a hill or trunk), and a ray that misses the sphere misses the box.
        let rot = s.rotation();
        let (centre, radius) = s.bounding_sphere(rot);
        let m = [centre[0] - cam.eye[0], centre[1] - cam.eye[1], centre[2] - cam.eye[2]];
        let m2 = dot(m, m);
        let near = m2.sqrt() - radius;
        if near > max_t {
            return;
        }
        let outside = m2 - radius * radius;
        let Some([x0, x1, y0, y1]) = self.screen_rect(s, rot, cam, b) else { return };
        let (f, r, u) = b;
        let fog_scale = 1.0 / (max_t - fog_start);
        for j in y0..y1 {
            for i in x0..x1 {
                let pi = j * self.width + i;
                if out.depth[pi] <= near {
                    continue;
                }
                let ray = self.rays[pi];
                let d = to_world(ray, f, r, u);
                let along = dot(m, d);
                if outside > 0.0 && (along <= 0.0 || along * along < outside) {
                    continue;
                }
                let Some((t, bi, local, axis)) = s.intersect_rot(rot, cam.eye, d, out.depth[pi].min(max_t)) else { continue };
                let mb = s.model()[bi];
                let shade = [0.8, 1.0, 0.65][axis];
                let mut c = mb.colour.map(|v| v as f32 * shade);
                if mb.textured {
                    // Fluffy wool: a fixed speckle pattern in model space.
                    let q = [(local[0] * 16.0) as i32, (local[1] * 16.0) as i32, (local[2] * 16.0) as i32];
                    let n = ((q[0].wrapping_mul(73) ^ q[1].wrapping_mul(151) ^ q[2].wrapping_mul(31)) & 7) as f32;
                    c = c.map(|v| v - n * 3.0);
                }
                let fog = ((t - fog_start) * fog_scale).clamp(0.0, 1.0);
                let colour = mix(c, sky_colour(d[1], in_water), fog);
                out.rgb[pi * 3] = colour[0] as u8;
                out.rgb[pi * 3 + 1] = colour[1] as u8;
                out.rgb[pi * 3 + 2] = colour[2] as u8;
                out.semantic[pi] = s.class();
                out.depth[pi] = t;
            }
        }
    }
}

/// Camera basis and fog of one frame.
struct View {
    basis: ([f32; 3], [f32; 3], [f32; 3]),
    fog: Fog,
}

/// View-distance fog of one frame.
struct Fog {
    max_t: f32,
    start: f32,
    scale: f32,
    in_water: bool,
}

/// Camera-space direction (x right, y up, z forward) in world space.
#[inline]
fn to_world(ray: [f32; 3], f: [f32; 3], r: [f32; 3], u: [f32; 3]) -> [f32; 3] {
    [
        r[0] * ray[0] + u[0] * ray[1] + f[0] * ray[2],
        r[1] * ray[0] + u[1] * ray[1] + f[1] * ray[2],
        r[2] * ray[0] + u[2] * ray[1] + f[2] * ray[2],
    ]
}

#[inline]
fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn mix(a: [f32; 3], b: [f32; 3], k: f32) -> [f32; 3] {
    [a[0] + (b[0] - a[0]) * k, a[1] + (b[1] - a[1]) * k, a[2] + (b[2] - a[2]) * k]
}

/// Colours are in 0..=255 by construction, so truncating is exact (`trunc_i`: without the
/// saturating cast's checks).
#[inline]
fn to_u8(c: [f32; 3]) -> [u8; 3] {
    [trunc_i(c[0]) as u8, trunc_i(c[1]) as u8, trunc_i(c[2]) as u8]
}

#[inline]
fn sky_colour(dy: f32, in_water: bool) -> [f32; 3] {
    if in_water {
        return WATER_FOG;
    }
    mix(SKY_HORIZON, SKY_ZENITH, dy.clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sheep_at_the_eye_is_drawn() {
        // Found in review: the eye inside the sheep's face box, so every corner of the model
        // box is within 0.05 of the eye's plane or behind it; the sheep must still fill the view.
        let mut world = World::new_empty(32, 32, 16, 2);
        for x in 0..32 {
            for z in 0..32 {
                world.set(x, 4, z, blocks::STONE);
            }
        }
        let sheep = [Sheep::new([10.5, 5.0, 10.5], 0.0)];
        let r = Renderer::new(16, 16, 70.0, 1.0, 48.0);
        let mut out = Frame::new(16, 16);
        r.render(&world, &sheep, &Camera { eye: [10.5, 5.9, 11.455], yaw: 0.0, pitch: 0.0 }, &mut out);
        assert!(out.semantic.iter().all(|&c| c == semantic::SHEEP), "{:?}", out.semantic);
        // A step back, the face is ahead and the screen rectangle is used.
        r.render(&world, &sheep, &Camera { eye: [10.5, 5.9, 13.0], yaw: 180.0, pitch: 0.0 }, &mut out);
        assert_eq!(out.semantic[8 * 16 + 8], semantic::SHEEP);
    }
}
