//! Seeded procedural world generation: height and climate from `noise` Perlin/fBm fields,
//! biomes, water, beaches, trees, iron veins and sheep herds. Same seed → same world, bit for bit.

use noise::{Fbm, MultiFractal, NoiseFn, Perlin};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::biome::{land_biome, Biome, Climate};
use crate::blocks::{self, Block};
use crate::entities::Sheep;
use crate::grid::World;

pub struct Generated {
    pub world: World,
    pub sheep: Vec<Sheep>,
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn fbm(seed: u32, octaves: usize) -> Fbm<Perlin> {
    Fbm::<Perlin>::new(seed).set_octaves(octaves)
}

struct Fields {
    continent: Fbm<Perlin>,
    mountain: Fbm<Perlin>,
    ridge: Perlin,
    detail: Perlin,
    temperature: Perlin,
    moisture: Perlin,
    river: Fbm<Perlin>,
}

impl Fields {
    fn new(rng: &mut ChaCha8Rng) -> Fields {
        Fields {
            continent: fbm(rng.random(), 4),
            mountain: fbm(rng.random(), 3),
            ridge: Perlin::new(rng.random()),
            detail: Perlin::new(rng.random()),
            temperature: Perlin::new(rng.random()),
            moisture: Perlin::new(rng.random()),
            river: fbm(rng.random(), 3),
        }
    }

    /// Climate and terrain height of a column. Scales are in blocks; heights are relative to
    /// the world height so taller worlds get taller hills.
    fn climate(&self, x: f64, z: f64, sea: i32, h: i32) -> (Climate, f64) {
        let cont = self.continent.get([x / 110.0, z / 110.0]);
        let mnt = smoothstep(0.12, 0.5, self.mountain.get([x / 75.0 + 31.7, z / 75.0 - 12.3]));
        let ridge = 1.0 - self.ridge.get([x / 28.0, z / 28.0]).abs();
        let det = self.detail.get([x / 14.0, z / 14.0]);
        let scale = h as f64 / 48.0;
        let mut height = sea as f64 + 2.5 + cont * 6.0 * scale + det * 1.3 + mnt * (9.0 + 11.0 * ridge) * scale;
        if cont < -0.2 {
            height -= (-0.2 - cont) * 14.0 * scale;
        }
        let r = self.river.get([x / 95.0 - 50.0, z / 95.0 + 20.0]).abs();
        let river_k = smoothstep(0.075, 0.02, r) * (1.0 - smoothstep(0.2, 0.5, mnt));
        height = height * (1.0 - river_k) + (sea as f64 - 2.0) * river_k;
        let height = height.round().clamp(2.0, (h - 8) as f64) as i32;
        let c = Climate {
            height,
            temperature: self.temperature.get([x / 140.0 + 7.1, z / 140.0 + 3.3]),
            moisture: self.moisture.get([x / 55.0 - 9.4, z / 55.0 + 1.9]),
            mountain: mnt,
            river: river_k > 0.5,
        };
        (c, river_k)
    }
}

pub fn sea_level(h: usize) -> i32 {
    (h as f32 * 0.3) as i32
}

pub fn generate(seed: u64, sx: usize, sz: usize, h: usize) -> Generated {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sea = sea_level(h);
    let fields = Fields::new(&mut rng);
    let mut world = World::new_empty(sx, sz, h, sea);

    let n = sx * sz;
    let mut heights = vec![0i32; n];
    let mut climates = Vec::with_capacity(n);
    for x in 0..sx {
        for z in 0..sz {
            let (c, _) = fields.climate(x as f64, z as f64, sea, h as i32);
            heights[x * sz + z] = c.height;
            climates.push(c);
        }
    }
    let hat = |x: i32, z: i32| heights[x.clamp(0, sx as i32 - 1) as usize * sz + z.clamp(0, sz as i32 - 1) as usize];

    for x in 0..sx {
        for z in 0..sz {
            let (xi, zi) = (x as i32, z as i32);
            let c = &climates[x * sz + z];
            let g = c.height;
            let near_water = (-3..=3).any(|dx| (-3..=3).any(|dz| hat(xi + dx, zi + dz) < sea));
            let slope = [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().map(|&(dx, dz)| (hat(xi + dx, zi + dz) - g).abs()).max().unwrap_or(0);
            let biome = if g < sea {
                if c.river { Biome::River } else { Biome::Lake }
            } else if near_water && g <= sea + 1 && c.mountain < 0.35 {
                Biome::Beach
            } else {
                land_biome(c, sea)
            };
            world.set_biome(x, z, biome);
            let (top, under, depth): (Block, Block, i32) = match biome {
                Biome::Lake | Biome::River => {
                    if g >= sea - 3 { (blocks::SAND, blocks::SAND, 2) } else { (blocks::DIRT, blocks::DIRT, 2) }
                }
                Biome::Beach | Biome::Desert => (blocks::SAND, blocks::SAND, 4),
                // Steep or high ground is bare stone: that is where cliffs show ore.
                Biome::Hills if slope >= 2 || g > sea + 13 => (blocks::STONE, blocks::STONE, 0),
                _ => (blocks::GRASS, blocks::DIRT, 3),
            };
            let col = world.column_mut(x, z);
            col[0] = blocks::BEDROCK;
            for (y, b) in col.iter_mut().enumerate().take(g as usize + 1).skip(1) {
                let y = y as i32;
                *b = if y == g {
                    top
                } else if y >= g - depth {
                    under
                } else {
                    blocks::STONE
                };
            }
            for b in col.iter_mut().take(sea as usize + 1).skip(g as usize + 1) {
                *b = blocks::WATER;
            }
        }
    }

    place_iron(&mut world, &heights, &mut rng);
    place_trees(&mut world, &heights, &mut rng);
    world.rebuild_tops();
    let sheep = place_sheep(&world, &heights, &mut rng);
    Generated { world, sheep }
}

/// Veins of 3–8 ore blocks replacing stone. Most are buried; those that land near the surface
/// of bare-stone hills end up exposed in cliffs, and a share is placed there on purpose.
fn place_iron(world: &mut World, heights: &[i32], rng: &mut ChaCha8Rng) {
    let (sx, sz) = (world.sx as i32, world.sz as i32);
    let veins = (world.sx * world.sz) / 80;
    for v in 0..veins {
        let x = rng.random_range(0..sx);
        let z = rng.random_range(0..sz);
        let g = heights[(x * sz + z) as usize];
        let shallow = v % 4 == 0 && world.biome(x, z) == Biome::Hills;
        let y = if shallow { rng.random_range((g - 3).max(1)..=g) } else { rng.random_range(1..=g.max(1)) };
        let size = rng.random_range(3..=8);
        let (mut px, mut py, mut pz) = (x, y, z);
        for _ in 0..size {
            if world.get(px, py, pz) == blocks::STONE {
                world.set(px, py, pz, blocks::IRON_ORE);
            }
            match rng.random_range(0..6) {
                0 => px += 1,
                1 => px -= 1,
                2 => py += 1,
                3 => py -= 1,
                4 => pz += 1,
                _ => pz -= 1,
            }
        }
    }
}

/// Oak-like trees: a 4–6 log trunk under a leaf crown, at least 3 columns apart.
fn place_trees(world: &mut World, heights: &[i32], rng: &mut ChaCha8Rng) {
    let (sx, sz, h) = (world.sx as i32, world.sz as i32, world.h as i32);
    let mut trunks: Vec<(i32, i32)> = Vec::new();
    let mut occupied = vec![false; world.sx * world.sz];
    for x in 2..sx - 2 {
        for z in 2..sz - 2 {
            let chance = world.biome(x, z).tree_chance();
            if chance == 0.0 || !rng.random_bool(chance) {
                continue;
            }
            let g = heights[(x * sz + z) as usize];
            let th = rng.random_range(4..=6);
            if world.get(x, g, z) != blocks::GRASS || g + th + 2 >= h {
                continue;
            }
            let clear = (-2..=2).all(|dx: i32| (-2..=2).all(|dz: i32| !occupied[((x + dx) * sz + z + dz) as usize]));
            if !clear {
                continue;
            }
            occupied[(x * sz + z) as usize] = true;
            for dx in -1..=1 {
                for dz in -1..=1 {
                    occupied[((x + dx) * sz + z + dz) as usize] = true;
                }
            }
            trunks.push((x, z));
            for dy in (th - 2)..=(th + 1) {
                let r: i32 = if dy < th { 2 } else { 1 };
                for dx in -r..=r {
                    for dz in -r..=r {
                        let corner = dx.abs() == r && dz.abs() == r;
                        if corner && (r == 1 && dy == th + 1 || r == 2 && rng.random_bool(0.6)) {
                            continue;
                        }
                        if world.get(x + dx, g + dy, z + dz) == blocks::AIR {
                            world.set(x + dx, g + dy, z + dz, blocks::LEAVES);
                        }
                    }
                }
            }
            for dy in 1..=th {
                world.set(x, g + dy, z, blocks::LOG);
            }
        }
    }
}

/// Herds of 2–4 sheep on grass in plains and forest.
fn place_sheep(world: &World, heights: &[i32], rng: &mut ChaCha8Rng) -> Vec<Sheep> {
    let (sx, sz) = (world.sx as i32, world.sz as i32);
    let herds = (world.sx * world.sz / 4000).max(2);
    let mut sheep = Vec::new();
    for _ in 0..herds {
        for _attempt in 0..50 {
            let x = rng.random_range(4..sx - 4);
            let z = rng.random_range(4..sz - 4);
            if !matches!(world.biome(x, z), Biome::Plains | Biome::Forest) {
                continue;
            }
            for _ in 0..rng.random_range(2..=4) {
                let px = x + rng.random_range(-3..=3);
                let pz = z + rng.random_range(-3..=3);
                if let Some(y) = standable(world, heights, px, pz) {
                    sheep.push(Sheep::new([px as f32 + 0.5, y as f32, pz as f32 + 0.5], rng.random_range(0.0..360.0)));
                }
            }
            break;
        }
    }
    sheep
}

/// Feet height on the ground of a grass column with 2 free blocks above, if any.
pub(crate) fn standable(world: &World, heights: &[i32], x: i32, z: i32) -> Option<i32> {
    if !world.in_bounds(x, 0, z) {
        return None;
    }
    let g = heights[(x * world.sz as i32 + z) as usize];
    let ok = world.get(x, g, z) == blocks::GRASS && world.get(x, g + 1, z) == blocks::AIR && world.get(x, g + 2, z) == blocks::AIR;
    ok.then_some(g + 1)
}
