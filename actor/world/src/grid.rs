//! Flat voxel storage plus a coarse occupancy grid the renderer uses to skip empty space.

use crate::biome::Biome;
use crate::blocks::{self, Block};

/// Side of the cubic bricks of the occupancy grid.
pub const BRICK: i32 = 4;
pub const BRICK_SHIFT: i32 = 2;
/// Side of the coarse columns (16×16 blocks) whose top height lets sky rays skip far.
pub const COARSE: i32 = 16;
pub const COARSE_SHIFT: i32 = 4;

#[derive(Clone)]
pub struct World {
    pub sx: usize,
    pub sz: usize,
    pub h: usize,
    /// Index `(x*sz + z)*h + y`: a column is contiguous, which suits both the generator (fills
    /// columns) and rays (most rays cross few columns but many heights near the ground).
    blocks: Vec<Block>,
    /// Non-air block count per brick, index `(bx*bsz + bz)*bh + by`.
    bricks: Vec<u8>,
    pub(crate) bsz: usize,
    pub(crate) bh: usize,
    biomes: Vec<Biome>,
    pub sea_level: i32,
    /// Highest non-air y per 4×4 column of bricks, index `bx*bsz + bz` (never lowered either).
    col_top: Vec<i32>,
    /// Highest non-air y per 16×16 column, index `cx*csz + cz` (never lowered either).
    coarse_top: Vec<i32>,
    csz: usize,
    /// No block above this height (never lowered when blocks are removed; rays only need a bound).
    max_top: i32,
}

impl World {
    pub fn new_empty(sx: usize, sz: usize, h: usize, sea_level: i32) -> World {
        let bsx = sx.div_ceil(BRICK as usize);
        let bsz = sz.div_ceil(BRICK as usize);
        let bh = h.div_ceil(BRICK as usize);
        let (csx, csz) = (sx.div_ceil(COARSE as usize), sz.div_ceil(COARSE as usize));
        World {
            sx,
            sz,
            h,
            blocks: vec![blocks::AIR; sx * sz * h],
            bricks: vec![0; bsx * bsz * bh],
            bsz,
            bh,
            biomes: vec![Biome::Plains; sx * sz],
            sea_level,
            max_top: -1,
            col_top: vec![-1; bsx * bsz],
            coarse_top: vec![-1; csx * csz],
            csz,
        }
    }

    #[inline]
    pub fn in_bounds(&self, x: i32, y: i32, z: i32) -> bool {
        x >= 0 && z >= 0 && y >= 0 && (x as usize) < self.sx && (z as usize) < self.sz && (y as usize) < self.h
    }

    #[inline]
    pub(crate) fn index(&self, x: i32, y: i32, z: i32) -> usize {
        (x as usize * self.sz + z as usize) * self.h + y as usize
    }

    /// Index distance between neighbouring cells along x.
    #[inline]
    pub(crate) fn stride_x(&self) -> usize {
        self.sz * self.h
    }

    #[inline]
    pub(crate) fn brick_index(&self, x: i32, y: i32, z: i32) -> usize {
        ((x >> BRICK_SHIFT) as usize * self.bsz + (z >> BRICK_SHIFT) as usize) * self.bh + (y >> BRICK_SHIFT) as usize
    }

    /// Air outside the world (above, and beyond the edges), bedrock below it.
    #[inline]
    pub fn get(&self, x: i32, y: i32, z: i32) -> Block {
        if y < 0 {
            return blocks::BEDROCK;
        }
        if !self.in_bounds(x, y, z) {
            return blocks::AIR;
        }
        self.blocks[self.index(x, y, z)]
    }

    /// Highest block of the 4×4 brick column holding (x, z); cells must be in bounds.
    #[inline]
    pub(crate) fn column_top(&self, x: i32, z: i32) -> i32 {
        self.col_top[(x >> BRICK_SHIFT) as usize * self.bsz + (z >> BRICK_SHIFT) as usize]
    }

    /// Highest block of the 16×16 column holding (x, z); cells must be in bounds.
    #[inline]
    pub(crate) fn coarse_top(&self, x: i32, z: i32) -> i32 {
        self.coarse_top[(x >> COARSE_SHIFT) as usize * self.csz + (z >> COARSE_SHIFT) as usize]
    }

    #[inline]
    pub fn max_top(&self) -> i32 {
        self.max_top
    }

    #[inline]
    pub(crate) fn brick_occupied(&self, bi: usize) -> bool {
        self.bricks[bi] != 0
    }

    pub fn set(&mut self, x: i32, y: i32, z: i32, b: Block) {
        if !self.in_bounds(x, y, z) {
            return;
        }
        let i = self.index(x, y, z);
        let old = self.blocks[i];
        if old == b {
            return;
        }
        self.blocks[i] = b;
        if b != blocks::AIR {
            self.max_top = self.max_top.max(y);
            let ci = (x >> BRICK_SHIFT) as usize * self.bsz + (z >> BRICK_SHIFT) as usize;
            self.col_top[ci] = self.col_top[ci].max(y);
            let ki = (x >> COARSE_SHIFT) as usize * self.csz + (z >> COARSE_SHIFT) as usize;
            self.coarse_top[ki] = self.coarse_top[ki].max(y);
        }
        let bi = self.brick_index(x, y, z);
        if old == blocks::AIR {
            self.bricks[bi] += 1;
        } else if b == blocks::AIR {
            self.bricks[bi] -= 1;
        }
    }

    /// Whole column from y = 0 upward, for the generator.
    pub(crate) fn column_mut(&mut self, x: usize, z: usize) -> &mut [Block] {
        let start = (x * self.sz + z) * self.h;
        &mut self.blocks[start..start + self.h]
    }

    /// Rebuilds the occupancy grid after bulk column writes.
    pub(crate) fn rebuild_bricks(&mut self) {
        self.bricks.iter_mut().for_each(|c| *c = 0);
        self.col_top.iter_mut().for_each(|c| *c = -1);
        self.coarse_top.iter_mut().for_each(|c| *c = -1);
        self.max_top = -1;
        for x in 0..self.sx as i32 {
            for z in 0..self.sz as i32 {
                let base = self.index(x, 0, z);
                for y in 0..self.h as i32 {
                    if self.blocks[base + y as usize] != blocks::AIR {
                        let bi = self.brick_index(x, y, z);
                        self.bricks[bi] += 1;
                        self.max_top = self.max_top.max(y);
                        let ci = (x >> BRICK_SHIFT) as usize * self.bsz + (z >> BRICK_SHIFT) as usize;
                        self.col_top[ci] = self.col_top[ci].max(y);
                        let ki = (x >> COARSE_SHIFT) as usize * self.csz + (z >> COARSE_SHIFT) as usize;
                        self.coarse_top[ki] = self.coarse_top[ki].max(y);
                    }
                }
            }
        }
    }

    pub fn biome(&self, x: i32, z: i32) -> Biome {
        if x < 0 || z < 0 || x as usize >= self.sx || z as usize >= self.sz {
            return Biome::Plains;
        }
        self.biomes[x as usize * self.sz + z as usize]
    }

    pub(crate) fn set_biome(&mut self, x: usize, z: usize, b: Biome) {
        self.biomes[x * self.sz + z] = b;
    }

    /// Highest non-air y of a column, -1 when empty.
    pub fn top(&self, x: i32, z: i32) -> i32 {
        if !self.in_bounds(x, 0, z) {
            return -1;
        }
        let base = self.index(x, 0, z);
        (0..self.h).rev().find(|&y| self.blocks[base + y] != blocks::AIR).map_or(-1, |y| y as i32)
    }

    /// True when some face of the block touches air (it can be seen and reached without digging).
    pub fn exposed(&self, x: i32, y: i32, z: i32) -> bool {
        const N: [(i32, i32, i32); 6] = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)];
        N.iter().any(|&(dx, dy, dz)| self.get(x + dx, y + dy, z + dz) == blocks::AIR)
    }

    /// All blocks of one id, in a fixed order (x, z, y).
    pub fn find_blocks(&self, b: Block, exposed_only: bool) -> Vec<[i32; 3]> {
        let mut out = Vec::new();
        for x in 0..self.sx as i32 {
            for z in 0..self.sz as i32 {
                let base = self.index(x, 0, z);
                for y in 0..self.h as i32 {
                    if self.blocks[base + y as usize] == b && (!exposed_only || self.exposed(x, y, z)) {
                        out.push([x, y, z]);
                    }
                }
            }
        }
        out
    }

    /// Raw blocks, for determinism checks and hashing.
    pub fn raw(&self) -> &[Block] {
        &self.blocks
    }
}
