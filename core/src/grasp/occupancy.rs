//! A coarse occupancy bitmap of the cloud Γ over caller-owned words: is there
//! anything observed behind a surface point? With
//! [`super::PlannerConfig::back_reach`] set, the planner asks it before it
//! places a link on the unseen back of a surface (Kopicki's thin-surface
//! assumption, [`super::QueryConfig::both_sides`]): where Γ shows the far
//! side of a solid behind the surface, within the hand's reach, the back is
//! not unseen.

use crate::math::{Aabb, Vec3, is_finite3};

/// Default voxel edge, m.
pub const DEFAULT_VOXEL: f32 = 0.004;

/// One bit per voxel of Γ's bounding box, set where a point of Γ falls.
#[derive(Debug)]
pub struct Occupancy<'a> {
    words: &'a mut [u32],
    origin: Vec3,
    voxel: f32,
    inv_voxel: f32,
    dims: [u32; 3],
    empty: bool,
}

impl<'a> Occupancy<'a> {
    /// An empty bitmap over `words` (32 voxels a word).
    pub fn new(words: &'a mut [u32]) -> Self {
        Occupancy {
            words,
            origin: Vec3::zeros(),
            voxel: DEFAULT_VOXEL,
            inv_voxel: 1.0 / DEFAULT_VOXEL,
            dims: [0, 0, 0],
            empty: true,
        }
    }

    /// Capacity in voxels.
    pub fn capacity(&self) -> usize {
        self.words.len().saturating_mul(32)
    }

    /// The voxel edge of the last rebuild, m (grown past the requested one
    /// when the bounding box needs more voxels than the capacity).
    pub fn voxel(&self) -> f32 {
        self.voxel
    }

    /// Rebuilds over `points` with voxels of `voxel` metres or, if the
    /// bounding box needs more voxels than the capacity, the smallest larger
    /// edge (×1.25 steps) that fits. Non-finite points are skipped. With no
    /// storage or no finite point the bitmap is empty.
    pub fn rebuild(&mut self, points: impl Iterator<Item = Vec3> + Clone, voxel: f32) {
        self.empty = true;
        self.dims = [0, 0, 0];
        let mut b = Aabb::EMPTY;
        for p in points.clone().filter(is_finite3) {
            b.extend(&p);
        }
        let cap = self.capacity() as u64;
        if b.is_empty() || cap == 0 {
            return;
        }
        let ext = b.max - b.min;
        if !is_finite3(&ext) {
            return;
        }
        let v = if voxel.is_finite() && voxel > 1e-4 {
            voxel
        } else {
            DEFAULT_VOXEL
        };
        let (v, dims) = super::grid::fit_cells(&ext, v, cap);
        self.voxel = v;
        self.inv_voxel = 1.0 / v;
        self.origin = b.min;
        self.dims = [dims[0] as u32, dims[1] as u32, dims[2] as u32];
        let n = (dims[0] * dims[1] * dims[2]) as usize;
        for w in self.words[..n.div_ceil(32)].iter_mut() {
            *w = 0;
        }
        for p in points.filter(is_finite3) {
            if let Some(i) = self.index(&p) {
                if let Some(w) = self.words.get_mut(i / 32) {
                    *w |= 1 << (i % 32);
                }
            }
        }
        self.empty = false;
    }

    fn index(&self, p: &Vec3) -> Option<usize> {
        let l = (p - self.origin) * self.inv_voxel;
        if !(l.x >= 0.0 && l.y >= 0.0 && l.z >= 0.0) {
            return None;
        }
        let (x, y, z) = (l.x as u32, l.y as u32, l.z as u32);
        if x >= self.dims[0] || y >= self.dims[1] || z >= self.dims[2] {
            return None;
        }
        Some(
            ((z as usize * self.dims[1] as usize) + y as usize) * self.dims[0] as usize
                + x as usize,
        )
    }

    /// Whether the voxel holding `p` holds a point (false outside the box).
    pub fn occupied(&self, p: &Vec3) -> bool {
        if self.empty {
            return false;
        }
        match self.index(p) {
            Some(i) => self
                .words
                .get(i / 32)
                .is_some_and(|w| w & (1 << (i % 32)) != 0),
            None => false,
        }
    }

    /// Whether the segment `from + t·dir`, t in `[start, end]`, sampled every
    /// half voxel, passes an occupied voxel. `start` is raised to three voxels
    /// so that the voxels of the point's own surface never count. `dir` must be
    /// a unit vector; false for non-finite input.
    pub fn ray_hits(&self, from: &Vec3, dir: &Vec3, start: f32, end: f32) -> bool {
        self.first_hit(from, dir, start, end).is_some()
    }

    /// The first sample of the segment of [`Occupancy::ray_hits`] in an
    /// occupied voxel (`None` when it passes none). Only the part of the
    /// segment inside the bitmap's box is walked, so the work is bounded by
    /// the box (a few times its voxels along the longest path), however long
    /// the segment or far away its origin.
    pub fn first_hit(&self, from: &Vec3, dir: &Vec3, start: f32, end: f32) -> Option<Vec3> {
        if self.empty || !is_finite3(from) || !is_finite3(dir) || !end.is_finite() {
            return None;
        }
        let step = 0.5 * self.voxel;
        let base = start.max(3.0 * self.voxel);
        // Clip [base, end] to the box (slabs).
        let (mut t0, mut t1) = (base, end);
        for a in 0..3 {
            let lo = self.origin[a];
            let hi = lo + self.dims[a] as f32 * self.voxel;
            let (o, d) = (from[a], dir[a]);
            if d.abs() < 1e-12 {
                if o < lo || o > hi {
                    return None;
                }
            } else {
                let (ta, tb) = ((lo - o) / d, (hi - o) / d);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
        }
        if !(t0 <= t1) {
            return None;
        }
        // Samples stay on the grid base + k·step whatever the clipping.
        let k0 = libm::ceilf((t0 - base) / step).max(0.0) as u64;
        let k1 = libm::floorf((t1 - base) / step).max(0.0) as u64;
        if k0 > k1 {
            return None;
        }
        let bound = 2 * (self.dims[0] as u64 + self.dims[1] as u64 + self.dims[2] as u64) + 2;
        let n = k1.saturating_sub(k0).min(bound);
        for k in k0..=k0.saturating_add(n) {
            let p = from + dir * (base + k as f32 * step);
            if self.occupied(&p) {
                return Some(p);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plate(z: f32, out: &mut heapless::Vec<Vec3, 2048>) {
        for i in 0..30 {
            for j in 0..30 {
                let _ = out.push(Vec3::new(i as f32 * 0.002, j as f32 * 0.002, z));
            }
        }
    }

    #[test]
    fn a_seen_back_is_found_and_an_open_one_is_not() {
        // Two parallel plates 40 mm apart: from the lower plate, looking
        // down (its outward normal is +z, into the surface is −z) finds
        // nothing; from the upper plate, looking down finds the lower one.
        let mut pts = heapless::Vec::<Vec3, 2048>::new();
        plate(0.0, &mut pts);
        plate(0.04, &mut pts);
        let mut words = [0u32; 4096];
        let mut occ = Occupancy::new(&mut words);
        occ.rebuild(pts.iter().copied(), DEFAULT_VOXEL);
        let down = -Vec3::z();
        assert!(occ.ray_hits(&Vec3::new(0.03, 0.03, 0.04), &down, 0.006, 0.1));
        assert!(!occ.ray_hits(&Vec3::new(0.03, 0.03, 0.0), &down, 0.006, 0.1));
        // The plate's own voxels never count, however short the start.
        assert!(!occ.ray_hits(&Vec3::new(0.03, 0.03, 0.04), &Vec3::z(), 0.0, 0.1));
        // Beyond the reach, the lower plate is not seen.
        assert!(!occ.ray_hits(&Vec3::new(0.03, 0.03, 0.04), &down, 0.006, 0.03));
    }

    #[test]
    fn far_origins_long_rays_and_odd_input_end_without_panic() {
        let mut pts = heapless::Vec::<Vec3, 2048>::new();
        plate(0.0, &mut pts);
        let _ = pts.push(Vec3::new(f32::NAN, 0.0, 0.0));
        let _ = pts.push(Vec3::new(f32::INFINITY, 0.0, 0.0));
        let mut words = [0u32; 256];
        let mut occ = Occupancy::new(&mut words);
        occ.rebuild(pts.iter().copied(), DEFAULT_VOXEL);
        let down = -Vec3::z();
        // A ray from a kilometre up, kilometres long: it reaches the plate
        // (the walk covers only the box), and one that misses it ends.
        assert!(occ.ray_hits(&Vec3::new(0.03, 0.03, 1000.0), &down, 0.0, 2000.0));
        assert!(!occ.ray_hits(&Vec3::new(5.0, 0.03, 1000.0), &down, 0.0, 1e30));
        assert!(!occ.ray_hits(&Vec3::new(0.03, 0.03, 1e30), &down, 0.0, f32::MAX));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert!(!occ.ray_hits(&Vec3::new(bad, 0.0, 0.0), &down, 0.0, 1.0));
            assert!(!occ.ray_hits(&Vec3::new(0.03, 0.03, 0.04), &down, 0.0, bad));
            let _ = occ.ray_hits(&Vec3::new(0.03, 0.03, 0.04), &down, bad, 1.0);
        }
        // Points spread over kilometres still fit (coarse voxels).
        let spread = [Vec3::new(-1e4, 0.0, 0.0), Vec3::new(1e4, 1e4, 1e4)];
        occ.rebuild(spread.iter().copied(), 0.0);
        assert!(occ.occupied(&spread[0]));
        let _ = occ.ray_hits(&Vec3::new(0.0, 0.0, 0.0), &Vec3::x(), 0.0, 1e5);
    }

    #[test]
    fn small_storage_grows_the_voxel_and_empty_storage_sees_nothing() {
        let mut pts = heapless::Vec::<Vec3, 2048>::new();
        plate(0.0, &mut pts);
        plate(0.04, &mut pts);
        let mut words = [0u32; 8];
        let mut occ = Occupancy::new(&mut words);
        occ.rebuild(pts.iter().copied(), DEFAULT_VOXEL);
        assert!(occ.voxel() > DEFAULT_VOXEL);
        assert!(occ.occupied(&Vec3::new(0.0, 0.0, 0.0)));
        let mut none: [u32; 0] = [];
        let mut occ = Occupancy::new(&mut none);
        occ.rebuild(pts.iter().copied(), DEFAULT_VOXEL);
        assert!(!occ.occupied(&Vec3::new(0.0, 0.0, 0.0)));
        assert!(!occ.ray_hits(&Vec3::new(0.03, 0.03, 0.04), &-Vec3::z(), 0.006, 0.1));
    }
}
