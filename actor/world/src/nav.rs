//! Column-level walkability and breadth-first paths over it. Used by the spawn rule (is the
//! target reachable on foot?) and by the scripted policy (privileged path following).

use std::collections::VecDeque;

use crate::blocks::{self, is_solid};
use crate::grid::World;

/// Feet height of the standing spot of each column, or -1. The spot is the highest one on a
/// solid, non-tree block with two free cells above and no water at the feet.
pub struct NavGrid {
    pub sx: usize,
    pub sz: usize,
    pub feet: Vec<i16>,
}

pub const NO_SPOT: i16 = -1;

impl NavGrid {
    pub fn build(world: &World) -> NavGrid {
        let mut feet = vec![NO_SPOT; world.sx * world.sz];
        for x in 0..world.sx as i32 {
            for z in 0..world.sz as i32 {
                feet[x as usize * world.sz + z as usize] = standing_spot(world, x, z);
            }
        }
        NavGrid { sx: world.sx, sz: world.sz, feet }
    }

    #[inline]
    pub fn feet_at(&self, x: i32, z: i32) -> i16 {
        if x < 0 || z < 0 || x as usize >= self.sx || z as usize >= self.sz {
            return NO_SPOT;
        }
        self.feet[x as usize * self.sz + z as usize]
    }

    /// Can a body step from column a to the neighbouring column b?
    fn passable(&self, world: &World, a: (i32, i32), b: (i32, i32)) -> bool {
        let (fa, fb) = (self.feet_at(a.0, a.1), self.feet_at(b.0, b.1));
        if fa == NO_SPOT || fb == NO_SPOT || fb > fa + 1 || fb < fa - 3 {
            return false;
        }
        // Jumping up needs head room above the take-off column.
        // Jumping up needs head room above both columns (the head rises to fb + 2).
        if fb == fa + 1 && (is_solid(world.get(a.0, fa as i32 + 2, a.1)) || is_solid(world.get(b.0, fb as i32 + 2, b.1))) {
            return false;
        }
        if a.0 != b.0 && a.1 != b.1 {
            // No corner cutting: both side columns must be no higher than the higher end.
            let top = fa.max(fb);
            for side in [(a.0, b.1), (b.0, a.1)] {
                let fs = self.feet_at(side.0, side.1);
                if fs == NO_SPOT || fs > top {
                    return false;
                }
            }
        }
        true
    }

    /// Shortest column path (inclusive of both ends) from `start` to the nearest column with
    /// `goal(x, z)` true, exploring at most `max_nodes` columns.
    pub fn path(&self, world: &World, start: (i32, i32), max_nodes: usize, goal: impl Fn(i32, i32) -> bool) -> Option<Vec<(i32, i32)>> {
        if self.feet_at(start.0, start.1) == NO_SPOT {
            return None;
        }
        let idx = |x: i32, z: i32| x as usize * self.sz + z as usize;
        let mut prev = vec![u32::MAX; self.sx * self.sz];
        let mut queue = VecDeque::new();
        prev[idx(start.0, start.1)] = idx(start.0, start.1) as u32;
        queue.push_back(start);
        let mut seen = 0;
        while let Some((x, z)) = queue.pop_front() {
            if goal(x, z) {
                let mut out = vec![(x, z)];
                let mut i = idx(x, z);
                while i != idx(start.0, start.1) {
                    i = prev[i] as usize;
                    out.push(((i / self.sz) as i32, (i % self.sz) as i32));
                }
                out.reverse();
                return Some(out);
            }
            seen += 1;
            if seen > max_nodes {
                return None;
            }
            // Orthogonal first so equal-length paths prefer straight moves.
            for (dx, dz) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let n = (x + dx, z + dz);
                if self.feet_at(n.0, n.1) == NO_SPOT || prev[idx(n.0, n.1)] != u32::MAX {
                    continue;
                }
                if self.passable(world, (x, z), n) {
                    prev[idx(n.0, n.1)] = idx(x, z) as u32;
                    queue.push_back(n);
                }
            }
        }
        None
    }
}

fn standing_spot(world: &World, x: i32, z: i32) -> i16 {
    let top = world.top(x, z);
    let mut y = top + 1;
    while y >= 1 {
        let below = world.get(x, y - 1, z);
        if is_solid(below) && below != blocks::LEAVES && below != blocks::LOG {
            let free = |b| !is_solid(b) && b != blocks::WATER;
            return if free(world.get(x, y, z)) && free(world.get(x, y + 1, z)) { y as i16 } else { NO_SPOT };
        }
        y -= 1;
    }
    NO_SPOT
}
