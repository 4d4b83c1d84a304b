//! A heap-free spatial index for radius, box and nearest-point queries on a
//! point set (the object cloud Γ for feature estimation, and the grasp
//! planner's "cloud points within δ of a link" and "nearest point").
//!
//! A uniform grid over the points' bounding box, filled by a counting sort (the
//! "compact grid" of particle neighbour search, e.g. Green, "Particle
//! simulation using CUDA", 2010, and Teschner et al., VMV 2003, without the
//! hash): cells are numbered x-fastest, points are stored sorted by cell in one
//! array, and an offset table of (cells + 1) entries gives each cell's run.
//! Because consecutive x cells are contiguous, a box query visits one
//! contiguous run of (position, index) entries per (y, z) row of cells it
//! overlaps — no hashing, no duplicates, sequential memory. Queries outside the
//! bounding box are clipped away at once.
//!
//! Storage is caller-owned: `starts` (cells + 1 `u32`) and `entries` (one
//! [`IndexEntry`] per point). The requested cell side is a minimum: when the box
//! needs more cells than `starts` provides, cells are enlarged until the grid
//! fits, which keeps every query correct and only makes it slower.

use crate::math::{Aabb, Vec3, is_finite3};

/// One indexed point: its position and its index in the caller's point array.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IndexEntry {
    /// Position.
    pub p: Vec3,
    /// Index of the point in the array the index was built from.
    pub idx: u32,
}

/// Errors building an index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IndexError {
    /// The cell size is not finite and positive.
    BadCellSize,
    /// `starts` has fewer than 2 entries.
    BadStarts,
    /// More finite points than entries.
    EntriesTooSmall {
        /// Finite points offered.
        needed: usize,
        /// Entries available.
        capacity: usize,
    },
}

impl core::fmt::Display for IndexError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            IndexError::BadCellSize => f.write_str("index cell size must be finite and positive"),
            IndexError::BadStarts => f.write_str("index offset table needs at least 2 entries"),
            IndexError::EntriesTooSmall { needed, capacity } => write!(
                f,
                "index has {capacity} entries, {needed} points were offered"
            ),
        }
    }
}

impl core::error::Error for IndexError {}

/// The nearest point found by [`SpatialIndex::nearest`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbour {
    /// Index of the point in the caller's array.
    pub idx: u32,
    /// Its position.
    pub p: Vec3,
    /// Distance from the query (m).
    pub dist: f32,
}

/// A built spatial index (read-only).
#[derive(Clone, Copy, Debug)]
pub struct SpatialIndex<'a> {
    cell: f32,
    inv: f32,
    origin: Vec3,
    dims: [u32; 3],
    starts: &'a [u32],
    entries: &'a [IndexEntry],
    bounds: Aabb,
}

impl<'a> SpatialIndex<'a> {
    /// A reasonable `starts` length for `n` points: 4n + 1 cells, at least 4097.
    pub fn starts_len_for(n: usize) -> usize {
        n.saturating_mul(4).max(4096).saturating_add(1)
    }

    /// Indexes `points` (iterated twice; non-finite points are skipped) with
    /// cells of side at least `cell` (m). Query cost is lowest when `cell` is
    /// about half the typical query radius.
    pub fn build<I>(
        points: I,
        cell: f32,
        starts: &'a mut [u32],
        entries: &'a mut [IndexEntry],
    ) -> Result<Self, IndexError>
    where
        I: IntoIterator<Item = Vec3>,
        I::IntoIter: Clone,
    {
        if !(cell.is_finite() && cell > 1e-6) {
            return Err(IndexError::BadCellSize);
        }
        if starts.len() < 2 || starts.len() > u32::MAX as usize {
            return Err(IndexError::BadStarts);
        }
        let max_cells = (starts.len() - 1) as f64;
        let it = points.into_iter();
        // Pass 0: bounds and count.
        let mut n = 0usize;
        let mut bounds = Aabb::EMPTY;
        for p in it.clone() {
            if is_finite3(&p) {
                n += 1;
                bounds.extend(&p);
            }
        }
        if n > entries.len() || n >= u32::MAX as usize {
            return Err(IndexError::EntriesTooSmall {
                needed: n,
                capacity: entries.len(),
            });
        }
        let origin = if n == 0 { Vec3::zeros() } else { bounds.min };
        let ext = if n == 0 {
            Vec3::zeros()
        } else {
            bounds.max - bounds.min
        };
        // Grid dimensions; enlarge cells until the grid fits.
        let mut c = cell as f64;
        let mut dims = [1u32; 3];
        for _ in 0..64 {
            let d: [f64; 3] = core::array::from_fn(|k| libm::floor(ext[k] as f64 / c) + 1.0);
            let total = d[0] * d[1] * d[2];
            if total <= max_cells {
                dims = [d[0] as u32, d[1] as u32, d[2] as u32];
                break;
            }
            c *= libm::cbrt(total / max_cells) * 1.01 + 1e-9;
            dims = [0; 3];
        }
        if dims[0] == 0 {
            // Pathological extents: one cell holding everything.
            c = (ext.x.max(ext.y).max(ext.z) as f64 + 1.0) * 2.0;
            dims = [1, 1, 1];
        }
        let cell = c as f32;
        let inv = 1.0 / cell;
        let ncells = dims[0] as usize * dims[1] as usize * dims[2] as usize;
        let starts = &mut starts[..ncells + 1];
        let cell_index = |p: &Vec3| -> usize {
            let q = (p - origin) * inv;
            let ix = (libm::floorf(q.x).max(0.0) as u32).min(dims[0] - 1) as usize;
            let iy = (libm::floorf(q.y).max(0.0) as u32).min(dims[1] - 1) as usize;
            let iz = (libm::floorf(q.z).max(0.0) as u32).min(dims[2] - 1) as usize;
            (iz * dims[1] as usize + iy) * dims[0] as usize + ix
        };
        // Pass 1: count per cell into starts[c + 1].
        starts.fill(0);
        for p in it.clone() {
            if is_finite3(&p) {
                starts[cell_index(&p) + 1] += 1;
            }
        }
        for b in 0..ncells {
            starts[b + 1] += starts[b];
        }
        // Pass 2: scatter; starts[c] walks from the begin to the end of cell c.
        for (i, p) in it.enumerate() {
            if !is_finite3(&p) {
                continue;
            }
            let b = cell_index(&p);
            entries[starts[b] as usize] = IndexEntry { p, idx: i as u32 };
            starts[b] += 1;
        }
        for b in (1..=ncells).rev() {
            starts[b] = starts[b - 1];
        }
        starts[0] = 0;
        let starts: &'a [u32] = starts;
        let entries: &'a [IndexEntry] = &entries[..n];
        Ok(SpatialIndex {
            cell,
            inv,
            origin,
            dims,
            starts,
            entries,
            bounds,
        })
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when no point is indexed.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Cell side actually used (m), ≥ the requested one.
    pub fn cell_size(&self) -> f32 {
        self.cell
    }

    /// Grid dimensions in cells.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Bounding box of the indexed points.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// The entries in storage order (sorted by cell: spatially coherent).
    pub fn entries(&self) -> &'a [IndexEntry] {
        self.entries
    }

    /// The entries of cell `(x, y, z)` (empty outside the grid).
    pub(crate) fn cell_entries(&self, x: u32, y: u32, z: u32) -> &'a [IndexEntry] {
        let [nx, ny, nz] = self.dims;
        if x >= nx || y >= ny || z >= nz {
            return &[];
        }
        let k = (z as usize * ny as usize + y as usize) * nx as usize + x as usize;
        match (self.starts.get(k), self.starts.get(k + 1)) {
            (Some(&s), Some(&e)) => self.entries.get(s as usize..e as usize).unwrap_or(&[]),
            _ => &[],
        }
    }

    /// Calls `f(run)` for each contiguous run of entries that may lie in the
    /// box `[bmin, bmax]`, until `f` returns `false` (then returns `false`).
    #[inline(always)]
    fn visit_box<F: FnMut(&'a [IndexEntry]) -> bool>(
        &self,
        bmin: &Vec3,
        bmax: &Vec3,
        mut f: F,
    ) -> bool {
        if self.entries.is_empty() {
            return true;
        }
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for k in 0..3 {
            let a = (bmin[k] - self.origin[k]) * self.inv;
            let b = (bmax[k] - self.origin[k]) * self.inv;
            let top = (self.dims[k] - 1) as f32;
            if !(a <= b) || b < 0.0 || a >= top + 1.0 {
                return true;
            }
            lo[k] = libm::floorf(a.max(0.0)).min(top) as usize;
            hi[k] = libm::floorf(b.min(top)) as usize;
        }
        let nx = self.dims[0] as usize;
        let ny = self.dims[1] as usize;
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                let base = (z * ny + y) * nx;
                let s = self.starts[base + lo[0]] as usize;
                let e = self.starts[base + hi[0] + 1] as usize;
                if let Some(run) = self.entries.get(s..e) {
                    if !run.is_empty() && !f(run) {
                        return false;
                    }
                }
            }
        }
        true
    }

    /// Calls `f(idx, position, squared distance)` for every point within `r` of
    /// `q` (inclusive), each once, in storage order. Non-finite queries visit
    /// nothing.
    #[inline]
    pub fn for_each_within<F: FnMut(u32, &Vec3, f32)>(&self, q: &Vec3, r: f32, mut f: F) {
        if !is_finite3(q) || !(r >= 0.0) {
            return;
        }
        let r2 = r * r;
        let d = Vec3::new(r, r, r);
        self.visit_box(&(q - d), &(q + d), |run| {
            for e in run {
                let dx = e.p.x - q.x;
                let dy = e.p.y - q.y;
                let dz = e.p.z - q.z;
                let d2 = dx * dx + dy * dy + dz * dz;
                if d2 <= r2 {
                    f(e.idx, &e.p, d2);
                }
            }
            true
        });
    }

    /// True when some point lies within `r` of `q` (stops at the first).
    pub fn any_within(&self, q: &Vec3, r: f32) -> bool {
        if !is_finite3(q) || !(r >= 0.0) {
            return false;
        }
        let r2 = r * r;
        let d = Vec3::new(r, r, r);
        !self.visit_box(&(q - d), &(q + d), |run| {
            run.iter().all(|e| (e.p - q).norm_squared() > r2)
        })
    }

    /// Number of points within `r` of `q`.
    pub fn count_within(&self, q: &Vec3, r: f32) -> usize {
        let mut n = 0;
        self.for_each_within(q, r, |_, _, _| n += 1);
        n
    }

    /// Writes the indices of points within `r` of `q` into `out`; returns
    /// (written, total found). `written < total` means `out` was too short.
    pub fn collect_within(&self, q: &Vec3, r: f32, out: &mut [u32]) -> (usize, usize) {
        let mut n = 0usize;
        self.for_each_within(q, r, |i, _, _| {
            if let Some(slot) = out.get_mut(n) {
                *slot = i;
            }
            n += 1;
        });
        (n.min(out.len()), n)
    }

    /// Calls `f(idx, position)` for every point inside the box (inclusive).
    pub fn for_each_in_box<F: FnMut(u32, &Vec3)>(&self, b: &Aabb, mut f: F) {
        if !is_finite3(&b.min) || !is_finite3(&b.max) || b.is_empty() {
            return;
        }
        self.visit_box(&b.min, &b.max, |run| {
            for e in run {
                if b.contains(&e.p) {
                    f(e.idx, &e.p);
                }
            }
            true
        });
    }

    /// The point nearest to `q` within `max_dist` (ties: the first in storage
    /// order). Searches growing radii, so the cost follows the true distance.
    pub fn nearest(&self, q: &Vec3, max_dist: f32) -> Option<Neighbour> {
        if !is_finite3(q) || !(max_dist >= 0.0) || self.entries.is_empty() {
            return None;
        }
        let b = &self.bounds;
        // No point is nearer than the box, none farther than its far corner.
        let gap = (q.sup(&b.min).inf(&b.max) - q).norm();
        if gap > max_dist {
            return None;
        }
        let far = {
            let dx = (q.x - b.min.x).abs().max((q.x - b.max.x).abs());
            let dy = (q.y - b.min.y).abs().max((q.y - b.max.y).abs());
            let dz = (q.z - b.min.z).abs().max((q.z - b.max.z).abs());
            libm::sqrtf(dx * dx + dy * dy + dz * dz)
        };
        let limit = max_dist.min(far * 1.001 + 1e-6);
        let mut r = (self.cell * 0.5).max(gap * 1.001).min(limit);
        loop {
            let mut best: Option<(u32, Vec3)> = None;
            let mut best2 = f32::INFINITY;
            self.for_each_within(q, r, |idx, p, d2| {
                if d2 < best2 {
                    best2 = d2;
                    best = Some((idx, *p));
                }
            });
            if let Some((idx, p)) = best {
                return Some(Neighbour {
                    idx,
                    p,
                    dist: libm::sqrtf(best2),
                });
            }
            if r >= limit {
                return None;
            }
            r = (r * 2.0).min(limit);
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::rng::Prng;
    use std::vec;
    use std::vec::Vec;

    #[test]
    fn starts_len_saturates_instead_of_overflowing() {
        assert_eq!(SpatialIndex::starts_len_for(0), 4097);
        assert_eq!(SpatialIndex::starts_len_for(2000), 8001);
        assert_eq!(SpatialIndex::starts_len_for(usize::MAX / 4 + 1), usize::MAX);
        assert_eq!(SpatialIndex::starts_len_for(usize::MAX), usize::MAX);
    }

    fn random_points(n: usize, seed: u64) -> Vec<Vec3> {
        let mut r = Prng::new(seed);
        (0..n)
            .map(|_| {
                Vec3::new(
                    r.uniform(-0.1, 0.1),
                    r.uniform(-0.1, 0.1),
                    r.uniform(0.0, 0.05),
                )
            })
            .collect()
    }

    #[test]
    fn radius_queries_match_brute_force() {
        let pts = random_points(3000, 1);
        // Small tables force coarser cells than asked: still exact.
        for &(nb, cell) in &[
            (65usize, 0.01f32),
            (4097, 0.01),
            (100_001, 0.003),
            (2, 0.05),
        ] {
            let mut starts = vec![0u32; nb];
            let mut entries = vec![IndexEntry::default(); pts.len()];
            let idx =
                SpatialIndex::build(pts.iter().copied(), cell, &mut starts, &mut entries).unwrap();
            assert_eq!(idx.len(), pts.len());
            let mut r = Prng::new(2);
            for _ in 0..200 {
                let q = Vec3::new(
                    r.uniform(-0.12, 0.12),
                    r.uniform(-0.12, 0.12),
                    r.uniform(-0.02, 0.07),
                );
                let rad = r.uniform(0.0, 0.06);
                let mut got = Vec::new();
                idx.for_each_within(&q, rad, |i, p, d2| {
                    assert_eq!(*p, pts[i as usize]);
                    assert!((d2 - (p - q).norm_squared()).abs() < 1e-9);
                    got.push(i)
                });
                got.sort_unstable();
                let want: Vec<u32> = (0..pts.len() as u32)
                    .filter(|&i| (pts[i as usize] - q).norm_squared() <= rad * rad)
                    .collect();
                assert_eq!(got, want);
                assert_eq!(idx.any_within(&q, rad), !want.is_empty());

                let nn = idx.nearest(&q, 1.0).unwrap();
                let best = pts
                    .iter()
                    .map(|p| (p - q).norm())
                    .fold(f32::INFINITY, f32::min);
                assert!((nn.dist - best).abs() < 1e-6);
                assert!(((pts[nn.idx as usize] - q).norm() - best).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn box_queries_and_collect_match_brute_force() {
        let pts = random_points(2000, 3);
        let mut starts = vec![0u32; SpatialIndex::starts_len_for(pts.len())];
        let mut entries = vec![IndexEntry::default(); pts.len()];
        let idx =
            SpatialIndex::build(pts.iter().copied(), 0.01, &mut starts, &mut entries).unwrap();
        let b = Aabb::from_corners(Vec3::new(-0.03, 0.0, 0.01), Vec3::new(0.02, 0.05, 0.03));
        let mut got = Vec::new();
        idx.for_each_in_box(&b, |i, _| got.push(i));
        got.sort_unstable();
        let want: Vec<u32> = (0..pts.len() as u32)
            .filter(|&i| b.contains(&pts[i as usize]))
            .collect();
        assert_eq!(got, want);

        let q = Vec3::new(0.0, 0.0, 0.02);
        let total = idx.count_within(&q, 0.03);
        let mut out = [0u32; 5];
        let (w, t) = idx.collect_within(&q, 0.03, &mut out);
        assert_eq!((w, t), (5.min(total), total));
    }

    #[test]
    fn nearest_respects_max_distance_and_bad_queries() {
        let pts = [Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0)];
        let mut starts = vec![0u32; 9];
        let mut entries = vec![IndexEntry::default(); 2];
        let idx =
            SpatialIndex::build(pts.iter().copied(), 0.01, &mut starts, &mut entries).unwrap();
        assert!(idx.nearest(&Vec3::new(0.5, 0.3, 0.0), 0.2).is_none());
        let n = idx.nearest(&Vec3::new(0.7, 0.0, 0.0), 10.0).unwrap();
        assert_eq!(n.idx, 1);
        assert!((n.dist - 0.3).abs() < 1e-6);
        // Far outside the bounds.
        let n = idx
            .nearest(&Vec3::new(-50.0, 0.0, 0.0), f32::INFINITY)
            .unwrap();
        assert_eq!(n.idx, 0);
        assert!(idx.nearest(&Vec3::new(f32::NAN, 0.0, 0.0), 1.0).is_none());
        assert!(idx.nearest(&Vec3::zeros(), f32::NAN).is_none());
        assert_eq!(idx.count_within(&Vec3::zeros(), f32::INFINITY), 2);
        assert_eq!(idx.count_within(&Vec3::zeros(), -1.0), 0);
    }

    #[test]
    fn build_rejects_bad_storage_and_skips_non_finite_points() {
        let pts = [Vec3::zeros(), Vec3::new(f32::NAN, 0.0, 0.0), Vec3::x()];
        let mut entries = vec![IndexEntry::default(); 2];
        let mut s = vec![0u32; 1];
        assert_eq!(
            SpatialIndex::build(pts.iter().copied(), 0.01, &mut s, &mut entries).unwrap_err(),
            IndexError::BadStarts
        );
        let mut s = vec![0u32; 5];
        assert_eq!(
            SpatialIndex::build(pts.iter().copied(), 0.0, &mut s, &mut entries).unwrap_err(),
            IndexError::BadCellSize
        );
        let mut small = vec![IndexEntry::default(); 1];
        assert_eq!(
            SpatialIndex::build(pts.iter().copied(), 0.01, &mut s, &mut small).unwrap_err(),
            IndexError::EntriesTooSmall {
                needed: 2,
                capacity: 1
            }
        );
        let idx = SpatialIndex::build(pts.iter().copied(), 0.01, &mut s, &mut entries).unwrap();
        assert_eq!(idx.len(), 2);
        let n = idx.nearest(&Vec3::new(0.9, 0.0, 0.0), 1.0).unwrap();
        assert_eq!(n.idx, 2);
    }
}
