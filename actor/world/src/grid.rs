//! Flat voxel storage plus column heights at three scales that the renderer uses to skip air.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::biome::Biome;
use crate::blocks::{self, Block};

/// Source of world revisions: unique across all worlds of the process, so equal revisions mean
/// equal blocks even after one world is cloned from another and both change.
static NEXT_REVISION: AtomicU64 = AtomicU64::new(1);

fn new_revision() -> u64 {
    NEXT_REVISION.fetch_add(1, Ordering::Relaxed)
}

/// log2 of the sides of the square column groups with a stored top height: 1×1, 4×4, 16×16.
pub const LEVEL_SHIFTS: [i32; 3] = [0, 2, 4];

#[derive(Clone)]
pub struct World {
    pub sx: usize,
    pub sz: usize,
    pub h: usize,
    /// Index `(x*sz + z)*h + y`: a column is contiguous, which suits both the generator (fills
    /// columns) and rays (they scan a column's cells in order).
    blocks: Vec<Block>,
    biomes: Vec<Biome>,
    pub sea_level: i32,
    /// Per level of `LEVEL_SHIFTS`: one more than the highest non-air y of each column group
    /// (0 when empty), index `(x >> shift) * tops_nz[level] + (z >> shift)`. Kept as f32 because
    /// rays compare heights along the ray with it. Never lowered when blocks are removed: rays
    /// only need an upper bound, and they check the cells themselves below it.
    tops: [Vec<f32>; 3],
    tops_nz: [usize; 3],
    /// No block above this height (never lowered either).
    max_top: i32,
    /// Per column `[lo, hi)`: the air between the top of the solid run that starts at y = 0
    /// and the next block above it (hi infinite when none), index `x*sz + z`. Rays under tree
    /// crowns and overhangs cross such columns without reading cells. Breaking a block leaves
    /// it as is (the range stays air); placing one recomputes the column.
    gaps: Vec<[f32; 2]>,
    /// Renewed on every change of blocks or heights; copied by `clone`, which copies both.
    revision: u64,
}

impl World {
    pub fn new_empty(sx: usize, sz: usize, h: usize, sea_level: i32) -> World {
        let groups = |shift: i32| (sx.div_ceil(1 << shift), sz.div_ceil(1 << shift));
        let tops = LEVEL_SHIFTS.map(|s| {
            let (nx, nz) = groups(s);
            vec![0.0; nx * nz]
        });
        World {
            sx,
            sz,
            h,
            blocks: vec![blocks::AIR; sx * sz * h],
            biomes: vec![Biome::Plains; sx * sz],
            sea_level,
            max_top: -1,
            tops,
            tops_nz: LEVEL_SHIFTS.map(|s| groups(s).1),
            gaps: vec![[0.0, f32::INFINITY]; sx * sz],
            revision: new_revision(),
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

    /// One more than the highest block of the column group of `level` holding (x, z), which
    /// must be in bounds.
    #[inline]
    pub(crate) fn top_above(&self, level: usize, x: i32, z: i32) -> f32 {
        let shift = LEVEL_SHIFTS[level];
        let i = (x >> shift) as usize * self.tops_nz[level] + (z >> shift) as usize;
        debug_assert!(i < self.tops[level].len());
        // SAFETY: x < sx and z < sz, so (x >> shift, z >> shift) is a group of the grid sized
        // by div_ceil in `new_empty`.
        unsafe { *self.tops[level].get_unchecked(i) }
    }

    /// Level 0 of the heights: one more than the highest block per column, index `x*sz + z`.
    #[inline]
    pub(crate) fn column_tops(&self) -> &[f32] {
        &self.tops[0]
    }

    /// Equal revisions (of this world or any other) mean identical blocks and heights, so
    /// identical renders from the same camera.
    #[inline]
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// The per-column air gaps, index `x*sz + z` (see the field).
    #[inline]
    pub(crate) fn column_gaps(&self) -> &[[f32; 2]] {
        &self.gaps
    }

    fn update_gap(&mut self, x: i32, z: i32) {
        let base = self.index(x, 0, z);
        let col = &self.blocks[base..base + self.h];
        let lo = col.iter().position(|&b| b == blocks::AIR).unwrap_or(self.h);
        let hi = col[lo..].iter().position(|&b| b != blocks::AIR).map_or(f32::INFINITY, |k| (lo + k) as f32);
        self.gaps[x as usize * self.sz + z as usize] = [lo as f32, hi];
    }

    #[inline]
    pub fn max_top(&self) -> i32 {
        self.max_top
    }

    /// Raises the stored heights for a non-air block at (x, y, z).
    fn raise_tops(&mut self, x: i32, y: i32, z: i32) {
        self.max_top = self.max_top.max(y);
        for (level, &shift) in LEVEL_SHIFTS.iter().enumerate() {
            let i = (x >> shift) as usize * self.tops_nz[level] + (z >> shift) as usize;
            let t = &mut self.tops[level][i];
            *t = t.max((y + 1) as f32);
        }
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
        self.revision = new_revision();
        if b != blocks::AIR {
            self.raise_tops(x, y, z);
            self.update_gap(x, z);
        }
    }

    /// Whole column from y = 0 upward, for the generator.
    pub(crate) fn column_mut(&mut self, x: usize, z: usize) -> &mut [Block] {
        let start = (x * self.sz + z) * self.h;
        self.revision = new_revision();
        &mut self.blocks[start..start + self.h]
    }

    /// Recomputes the column heights after bulk column writes.
    pub(crate) fn rebuild_tops(&mut self) {
        self.tops.iter_mut().for_each(|t| t.iter_mut().for_each(|c| *c = 0.0));
        self.max_top = -1;
        self.revision = new_revision();
        for x in 0..self.sx as i32 {
            for z in 0..self.sz as i32 {
                let base = self.index(x, 0, z);
                if let Some(y) = self.blocks[base..base + self.h].iter().rposition(|&b| b != blocks::AIR) {
                    self.raise_tops(x, y as i32, z);
                }
                self.update_gap(x, z);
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
