//! Procedural 16×16 texel patterns per block type and face, with a mip chain so distant faces
//! show their average colour (no shimmer) while close-ups show the pattern. Fixed hash, no seed:
//! a block looks the same in every world.

use crate::blocks::{self, Block, NUM_BLOCKS};
use crate::raycast::trunc_i;

pub const TEX: usize = 16;
pub const LEVELS: usize = 5;
const LEVEL_OFFSET: [usize; LEVELS] = [0, 256, 320, 336, 340];
const PER_FACE: usize = 341;
pub const FACE_TOP: usize = 0;
pub const FACE_SIDE: usize = 1;
pub const FACE_BOTTOM: usize = 2;

/// Face shading per `Lit` variant: top, side facing x, side facing z, bottom.
pub const LIT_SHADE: [f32; 4] = [1.0, 0.8, 0.65, 0.5];
const LIT_FACE: [usize; 4] = [FACE_TOP, FACE_SIDE, FACE_SIDE, FACE_BOTTOM];
const MISSING: [u8; 4] = [255, 0, 255, 0];

pub struct Textures {
    texels: Vec<[u8; 4]>,
    /// Per block and `LIT_SHADE` variant: each texel times its shade, as the renderer writes an
    /// unfogged pixel (`(c as f32 * shade) as i32 as u8`), so near pixels skip the arithmetic.
    lit: Vec<[u8; 4]>,
}

#[inline]
fn lit_texel(c: [u8; 4], shade: f32) -> [u8; 4] {
    let f = |v: u8| (v as f32 * shade) as i32 as u8;
    [f(c[0]), f(c[1]), f(c[2]), 0]
}

fn hash(a: u32, b: u32, c: u32, d: u32) -> u32 {
    let mut h = a.wrapping_mul(0x9E37_79B9) ^ b.wrapping_mul(0x85EB_CA6B) ^ c.wrapping_mul(0xC2B2_AE35) ^ d.wrapping_mul(0x27D4_EB2F);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297A_2D39);
    h ^ (h >> 15)
}

/// Uniform in [-1, 1).
fn noise(b: u32, f: u32, u: u32, v: u32) -> f32 {
    (hash(b, f, u, v) & 0xFFFF) as f32 / 32768.0 - 1.0
}

fn vary(c: [f32; 3], amount: f32, n: f32) -> [f32; 3] {
    [c[0] + amount * n, c[1] + amount * n, c[2] + amount * n]
}

fn texel(b: Block, face: usize, u: usize, v: usize) -> [f32; 3] {
    let n = noise(b as u32, face as u32, u as u32, v as u32);
    let n2 = noise(b as u32 + 100, face as u32, u as u32 / 2, v as u32 / 2);
    let dirt = [134.0, 96.0, 67.0];
    let stone = [125.0, 125.0, 125.0];
    match b {
        blocks::GRASS if face == FACE_TOP => vary([95.0, 159.0, 53.0], 20.0, n),
        blocks::GRASS if face == FACE_SIDE => {
            let fringe = 3 + (hash(7, 7, u as u32, 0) % 3) as usize;
            if v < fringe { vary([95.0, 159.0, 53.0], 18.0, n) } else { vary(dirt, 16.0, n) }
        }
        blocks::GRASS | blocks::DIRT => vary(dirt, 16.0, n + 0.5 * n2),
        blocks::STONE => vary(stone, 12.0, n + 0.8 * n2),
        blocks::LOG if face == FACE_SIDE => {
            let stripe = if (u + (hash(3, 3, u as u32, 0) % 2) as usize).is_multiple_of(4) { -28.0 } else { 0.0 };
            vary([110.0, 84.0, 52.0], 10.0, n).map(|c| c + stripe)
        }
        blocks::LOG => {
            let (du, dv) = (u as f32 - 7.5, v as f32 - 7.5);
            let r = (du * du + dv * dv).sqrt();
            if r > 6.8 {
                [100.0, 78.0, 48.0]
            } else if (r as usize).is_multiple_of(2) {
                vary([176.0, 142.0, 90.0], 8.0, n)
            } else {
                vary([150.0, 118.0, 72.0], 8.0, n)
            }
        }
        blocks::LEAVES => {
            if hash(5, face as u32, u as u32, v as u32).is_multiple_of(7) { [28.0, 62.0, 18.0] } else { vary([58.0, 126.0, 38.0], 28.0, n) }
        }
        blocks::WATER => {
            let wave = if (u + 2 * v) % 9 < 2 { 22.0 } else { 0.0 };
            let c = vary([44.0, 84.0, 205.0], 8.0, n);
            [c[0] + wave, c[1] + wave, c[2] + wave * 0.5]
        }
        blocks::SAND => vary([219.0, 207.0, 160.0], 10.0, n),
        blocks::IRON_ORE => {
            // A few tan/orange clusters on stone, the recognisable Minecraft look.
            let cluster = [(3usize, 3usize), (10, 4), (5, 11), (12, 12), (8, 7)]
                .iter()
                .any(|&(cu, cv)| (u as i32 - cu as i32).abs() + (v as i32 - cv as i32).abs() <= 1);
            if cluster { vary([216.0, 160.0, 120.0], 16.0, n) } else { vary(stone, 12.0, n + 0.8 * n2) }
        }
        blocks::BEDROCK => vary([62.0, 62.0, 62.0], 40.0, n),
        _ => [255.0, 0.0, 255.0],
    }
}

impl Textures {
    pub fn new() -> Textures {
        let mut texels = vec![[0u8; 4]; NUM_BLOCKS * 3 * PER_FACE];
        for b in 0..NUM_BLOCKS {
            for face in 0..3 {
                let base = (b * 3 + face) * PER_FACE;
                let mut level: Vec<[f32; 3]> = (0..TEX * TEX).map(|i| texel(b as Block, face, i % TEX, i / TEX)).collect();
                let mut size = TEX;
                for (l, &off) in LEVEL_OFFSET.iter().enumerate() {
                    for (i, c) in level.iter().enumerate() {
                        texels[base + off + i] = [c[0].clamp(0.0, 255.0) as u8, c[1].clamp(0.0, 255.0) as u8, c[2].clamp(0.0, 255.0) as u8, 0];
                    }
                    if l + 1 < LEVELS {
                        let half = size / 2;
                        level = (0..half * half)
                            .map(|i| {
                                let (x, y) = (i % half * 2, i / half * 2);
                                let mut s = [0.0; 3];
                                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                                    let c = level[(y + dy) * size + x + dx];
                                    for k in 0..3 {
                                        s[k] += c[k] * 0.25;
                                    }
                                }
                                s
                            })
                            .collect();
                        size = half;
                    }
                }
            }
        }
        let mut lit = vec![[0u8; 4]; NUM_BLOCKS * 4 * PER_FACE];
        for b in 0..NUM_BLOCKS {
            for (variant, (&face, &shade)) in LIT_FACE.iter().zip(&LIT_SHADE).enumerate() {
                for i in 0..PER_FACE {
                    lit[(b * 4 + variant) * PER_FACE + i] = lit_texel(texels[(b * 3 + face) * PER_FACE + i], shade);
                }
            }
        }
        Textures { texels, lit }
    }

    /// Texel at face coordinates `u, v` in [0, 1) for mip `level` (0 = 16×16 … 4 = 1×1).
    #[inline]
    pub fn sample(&self, b: Block, face: usize, u: f32, v: f32, level: usize) -> [u8; 4] {
        self.texel(b, face, texel_offset(u, v, level))
    }

    /// Texel `offset` (from [`texel_offset`]) of a block face.
    #[inline]
    pub fn texel(&self, b: Block, face: usize, offset: usize) -> [u8; 4] {
        self.texels.get((b as usize * 3 + face) * PER_FACE + offset).copied().unwrap_or(MISSING)
    }

    /// The same texel shaded for `LIT_SHADE[variant]`, as `lit_texel` writes it.
    #[inline]
    pub fn lit(&self, b: Block, variant: usize, offset: usize) -> [u8; 4] {
        match self.lit.get((b as usize * 4 + variant) * PER_FACE + offset) {
            Some(&c) => c,
            None => lit_texel(MISSING, LIT_SHADE[variant]),
        }
    }
}

/// Index of the texel at face coordinates `u, v` in [0, 1) for mip `level` within a face.
#[inline]
pub fn texel_offset(u: f32, v: f32, level: usize) -> usize {
    let size = (TEX >> level) as i32;
    // Through `trunc_i`, one instruction on x86-64 (`as usize` needs a range fix-up, `as i32`
    // a saturation); the clamp gives what `as usize` then `min` gave for every finite input
    // below 2^27 in size and for NaN, negatives included.
    let tu = trunc_i(u * size as f32).clamp(0, size - 1) as usize;
    let tv = trunc_i(v * size as f32).clamp(0, size - 1) as usize;
    LEVEL_OFFSET[level] + tv * size as usize + tu
}

impl Default for Textures {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The texel index as it was computed through `as usize` and `min`.
    fn offset_via_usize(u: f32, v: f32, level: usize) -> usize {
        let size = TEX >> level;
        let tu = ((u * size as f32) as usize).min(size - 1);
        let tv = ((v * size as f32) as usize).min(size - 1);
        LEVEL_OFFSET[level] + tv * size + tu
    }

    #[test]
    fn texel_offset_matches_usize_form_on_every_input_kind() {
        // The renderer gives values in [0, 1]; far beyond that (±2^27, ±∞) `trunc_i` leaves i32.
        let mut xs = vec![0.0, -0.0, 1.0, -1e-7, 1.0 - 1e-7, 0.999_999_94, 1e-30, -5.0, 3.0, 1e7, -1e7, f32::NAN];
        xs.extend((0..=2000).map(|i| i as f32 / 2000.0));
        for level in 0..LEVELS {
            for &u in &xs {
                for &v in xs.iter().step_by(7) {
                    assert_eq!(texel_offset(u, v, level), offset_via_usize(u, v, level), "u {u} v {v} level {level}");
                }
            }
        }
    }

    #[test]
    fn lit_table_is_texel_times_shade() {
        let t = Textures::new();
        for b in 0..NUM_BLOCKS as Block + 2 {
            for (variant, (&face, &shade)) in LIT_FACE.iter().zip(&LIT_SHADE).enumerate() {
                for i in 0..PER_FACE {
                    let c = t.texel(b, face, i);
                    let want: Vec<u8> = c[..3].iter().map(|&x| (x as f32 * shade) as i32 as u8).collect();
                    assert_eq!(t.lit(b, variant, i)[..3], want[..], "block {b} variant {variant} texel {i}");
                }
            }
        }
    }
}
