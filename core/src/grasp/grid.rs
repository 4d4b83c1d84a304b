//! A fixed-capacity uniform grid over 3-D positions, for the planner's
//! neighbourhood queries (cloud points inside a hand box; query-density kernels
//! near a link pose).
//!
//! Entries are `(cell key, index)` pairs sorted by key; the cells of a query box
//! are visited row by row (a row of consecutive x cells is one contiguous key
//! range, found by binary search). No heap: the entry storage is a slice lent
//! by the caller, and its length is the capacity.

use crate::math::{Aabb, Vec3, is_finite3};

/// Largest number of cells along one axis (keys must fit in `u32`).
const MAX_DIM: u32 = 1024;

/// A sorted grid of indexed positions over caller-owned entry storage.
#[derive(Debug)]
pub struct SortedGrid<'a> {
    origin: Vec3,
    inv_cell: f32,
    dims: [u32; 3],
    storage: &'a mut [(u32, u32)],
    len: usize,
    bounds: Aabb,
}

impl<'a> SortedGrid<'a> {
    /// An empty grid whose capacity is `storage.len()` entries.
    pub fn new(storage: &'a mut [(u32, u32)]) -> Self {
        SortedGrid {
            origin: Vec3::new(0.0, 0.0, 0.0),
            inv_cell: 1.0,
            dims: [1, 1, 1],
            storage,
            len: 0,
            bounds: Aabb::EMPTY,
        }
    }

    /// Capacity in entries.
    pub fn capacity(&self) -> usize {
        self.storage.len()
    }

    fn entries(&self) -> &[(u32, u32)] {
        &self.storage[..self.len]
    }

    /// Rebuilds the grid over `positions` (index = position in the iterator)
    /// with cells of `cell` metres. Non-finite positions are skipped. Returns
    /// the number of positions that did not fit (capacity), 0 normally.
    pub fn rebuild(&mut self, positions: impl Iterator<Item = Vec3> + Clone, cell: f32) -> usize {
        self.len = 0;
        let mut b = Aabb::EMPTY;
        for p in positions.clone() {
            if is_finite3(&p) {
                b.extend(&p);
            }
        }
        self.bounds = b;
        if b.is_empty() {
            return 0;
        }
        let mut cell = if cell.is_finite() && cell > 1e-4 {
            cell
        } else {
            0.01
        };
        let ext = b.max - b.min;
        let m = ext.x.max(ext.y).max(ext.z);
        if m / cell > (MAX_DIM - 2) as f32 {
            cell = m / (MAX_DIM - 2) as f32;
        }
        self.inv_cell = 1.0 / cell;
        self.origin = b.min;
        self.dims = [
            (ext.x * self.inv_cell) as u32 + 1,
            (ext.y * self.inv_cell) as u32 + 1,
            (ext.z * self.inv_cell) as u32 + 1,
        ];
        let mut dropped = 0;
        for (i, p) in positions.enumerate() {
            if !is_finite3(&p) {
                continue;
            }
            let c = self.cell_of(&p);
            let key = self.key(c[0] as u32, c[1] as u32, c[2] as u32);
            match self.storage.get_mut(self.len) {
                Some(slot) => {
                    *slot = (key, i as u32);
                    self.len += 1;
                }
                None => dropped += 1,
            }
        }
        self.storage[..self.len].sort_unstable();
        dropped
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the grid holds nothing.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bounding box of the entries.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    fn cell_of(&self, p: &Vec3) -> [i64; 3] {
        let l = (p - self.origin) * self.inv_cell;
        [
            (libm::floorf(l.x) as i64).clamp(0, self.dims[0] as i64 - 1),
            (libm::floorf(l.y) as i64).clamp(0, self.dims[1] as i64 - 1),
            (libm::floorf(l.z) as i64).clamp(0, self.dims[2] as i64 - 1),
        ]
    }

    fn key(&self, x: u32, y: u32, z: u32) -> u32 {
        (z * self.dims[1] + y) * self.dims[0] + x
    }

    /// Calls `f(index)` for every entry whose cell overlaps `query` (a superset
    /// of the entries inside it; callers test exactly).
    pub fn for_each_in(&self, query: &Aabb, mut f: impl FnMut(u32)) {
        if self.len == 0 || query.is_empty() {
            return;
        }
        if !is_finite3(&query.min) || !is_finite3(&query.max) {
            return;
        }
        let b = &self.bounds;
        if query.min.x > b.max.x
            || query.min.y > b.max.y
            || query.min.z > b.max.z
            || query.max.x < b.min.x
            || query.max.y < b.min.y
            || query.max.z < b.min.z
        {
            return;
        }
        let lo = self.cell_of(&query.min);
        let hi = self.cell_of(&query.max);
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                let k0 = self.key(lo[0] as u32, y as u32, z as u32);
                let k1 = self.key(hi[0] as u32, y as u32, z as u32);
                let entries = self.entries();
                let start = entries.partition_point(|e| e.0 < k0);
                for e in &entries[start..] {
                    if e.0 > k1 {
                        break;
                    }
                    f(e.1);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_query_finds_exactly_the_inside_points() {
        let mut rng = crate::rng::Prng::new(11);
        let pts: heapless::Vec<Vec3, 2000> = (0..2000)
            .map(|_| {
                Vec3::new(
                    rng.uniform(-0.1, 0.1),
                    rng.uniform(-0.1, 0.1),
                    rng.uniform(0.0, 0.2),
                )
            })
            .collect();
        let mut store = [(0u32, 0u32); 2000];
        let mut g = SortedGrid::new(&mut store);
        assert_eq!(g.rebuild(pts.iter().copied(), 0.013), 0);
        for _ in 0..50 {
            let c = Vec3::new(
                rng.uniform(-0.12, 0.12),
                rng.uniform(-0.12, 0.12),
                rng.uniform(-0.02, 0.22),
            );
            let q = Aabb::from_corners(c, c + Vec3::new(0.03, 0.05, 0.02));
            let mut found = 0;
            g.for_each_in(&q, |i| {
                if q.contains(&pts[i as usize]) {
                    found += 1;
                }
            });
            let want = pts.iter().filter(|p| q.contains(p)).count();
            assert_eq!(found, want);
        }
        let mut store10 = [(0u32, 0u32); 10];
        let mut small = SortedGrid::new(&mut store10);
        assert_eq!(small.rebuild(pts.iter().copied(), 0.01), 1990);
        assert_eq!(small.len(), 10);
    }
}
