//! The reference integrator: per-ray 3D DDA (Amanatides & Woo 1987), voxel
//! for voxel OctoMap 1.9's `insertPointCloud(scan, origin, maxrange)`.
//!
//! For every point, [`ray_keys`] walks the voxels from the sensor origin to
//! the point with OctoMap's `computeRayKeys` arithmetic (float direction,
//! double `tMax`/`tDelta`, the same tie-breaking and stop rules), so it visits
//! exactly OctoMap's keys: the origin's voxel, then every voxel the ray leaves
//! before reaching the endpoint's voxel, which is not included. The endpoint
//! voxel is occupied; a point beyond `max_range` only marks free space up to
//! the cut (see [`super::scan::segment`]).
//!
//! As in OctoMap, every voxel is updated at most once per scan and an
//! occupied voxel is never also marked free. OctoMap deduplicates with hash
//! sets that grow with the scan; here the deduplication is two bitmaps over
//! the scan's bounding box in caller-owned scratch (one bit per voxel for
//! "crossed", one for "endpoint"), laid out in 4×4×4 bricks of one `u64`
//! each (bit = Morton order inside the brick). When the box does not fit,
//! the scan is processed in slabs along z, re-walking the rays for each slab.
//! The marked voxels are then written into the tree by one top-down sweep
//! that turns whole bricks (and larger aligned cubes) of free voxels into one
//! update of a coarse node. Because every voxel's update is independent and
//! the tree is kept canonical, the result equals OctoMap's voxel by voxel and
//! node by node. No heap, no per-scan allocation.

use super::key::{Grid, Key, cells_per_axis};
use super::scan::{
    FramePoints, IntegrateError, PointSource, ScanOptions, ScanReport, check_frame, check_options,
    segment,
};
use super::tree::{Node, Octree, Sweep, SweepCount, Verdict};
use crate::depth::DepthFrame;
use crate::math::Vec3;

/// OctoMap's `computeRayKeys(origin, end)`: calls `visit` on the keys of the
/// voxels a ray passes through, origin voxel first, endpoint voxel excluded.
/// Returns false (visiting nothing) when either end is outside the
/// addressable range or not finite, as OctoMap does. The walk is capped at
/// the voxel distance between the ends plus a few steps, which only matters
/// for degenerate rays on which OctoMap itself would not terminate.
#[inline]
pub fn ray_keys<F: FnMut(Key)>(grid: &Grid, origin: &Vec3, end: &Vec3, mut visit: F) -> bool {
    let (Some(ko), Some(ke)) = (grid.point_to_key(origin), grid.point_to_key(end)) else {
        return false;
    };
    if ko == ke {
        return true;
    }
    visit(ko);
    let raw = [end.x - origin.x, end.y - origin.y, end.z - origin.z];
    let nsq = raw[0] * raw[0] + raw[1] * raw[1] + raw[2] * raw[2];
    let length = libm::sqrt(f64::from(nsq)) as f32;
    let dir = [raw[0] / length, raw[1] / length, raw[2] / length];
    let o = [origin.x, origin.y, origin.z];
    let res = grid.resolution();
    let mut step = [0i32; 3];
    let mut tmax = [f64::MAX; 3];
    let mut tdelta = [f64::MAX; 3];
    let cur = ko.0;
    for i in 0..3 {
        step[i] = if dir[i] > 0.0 {
            1
        } else if dir[i] < 0.0 {
            -1
        } else {
            0
        };
        if step[i] != 0 {
            let mut border = grid.key_to_coord(cur[i]);
            border += ((f64::from(step[i]) * res) * 0.5) as f32 as f64;
            tmax[i] = (border - f64::from(o[i])) / f64::from(dir[i]);
            tdelta[i] = res / f64::from(dir[i]).abs();
        }
    }
    let len = f64::from(length);
    let manhattan: u32 = (0..3)
        .map(|i| (i32::from(ke.0[i]) - i32::from(ko.0[i])).unsigned_abs())
        .sum();
    // OctoMap's loop in scalar registers, without data-dependent branches:
    // the axis of the next step is the arg-min of tMax with OctoMap's
    // tie-breaking (`t0 < t1 ? (t0 < t2 ? 0 : 2) : (t1 < t2 ? 1 : 2)`), and
    // the distance tested after a step is that same minimum.
    let (mut t0, mut t1, mut t2) = (tmax[0], tmax[1], tmax[2]);
    let (d0, d1, d2) = (tdelta[0], tdelta[1], tdelta[2]);
    let (s0, s1, s2) = (step[0] as u16, step[1] as u16, step[2] as u16);
    let (mut x, mut y, mut z) = (cur[0], cur[1], cur[2]);
    let [ex, ey, ez] = ke.0;
    let mut a = t0 < t1;
    let mut c = (if a { t0 } else { t1 }) < t2;
    for _ in 0..manhattan + 8 {
        let (is0, is1, is2) = (a & c, !a & c, !c);
        x = x.wrapping_add(if is0 { s0 } else { 0 });
        y = y.wrapping_add(if is1 { s1 } else { 0 });
        z = z.wrapping_add(if is2 { s2 } else { 0 });
        t0 += if is0 { d0 } else { 0.0 };
        t1 += if is1 { d1 } else { 0.0 };
        t2 += if is2 { d2 } else { 0.0 };
        if (x == ex) & (y == ey) & (z == ez) {
            break;
        }
        a = t0 < t1;
        let m01 = if a { t0 } else { t1 };
        c = m01 < t2;
        let dist = if c { m01 } else { t2 };
        if dist > len {
            break;
        }
        visit(Key([x, y, z]));
    }
    true
}

/// Key bounding box, inclusive.
#[derive(Clone, Copy, Debug)]
struct KeyBox {
    lo: [u16; 3],
    hi: [u16; 3],
    empty: bool,
}

impl KeyBox {
    fn new() -> KeyBox {
        KeyBox {
            lo: [u16::MAX; 3],
            hi: [0; 3],
            empty: true,
        }
    }

    #[inline]
    fn add(&mut self, k: Key) {
        for i in 0..3 {
            self.lo[i] = self.lo[i].min(k.0[i]);
            self.hi[i] = self.hi[i].max(k.0[i]);
        }
        self.empty = false;
    }
}

/// Brick-layout geometry of the bitmaps for one slab.
#[derive(Clone, Copy, Debug)]
struct Layout {
    /// Minimum key of the box (multiple of 4).
    lo: [u32; 3],
    /// Cells per axis (multiples of 4); z is the slab's.
    n: [u32; 3],
    /// Bricks per axis.
    b: [u32; 3],
}

impl Layout {
    #[inline(always)]
    fn words(&self) -> usize {
        (self.b[0] * self.b[1] * self.b[2]) as usize
    }

    /// Word and bit of cell `(x, y, z)` relative to `lo`.
    #[inline(always)]
    fn index(&self, x: u32, y: u32, z: u32) -> (usize, u32) {
        let w = ((z >> 2) * self.b[1] + (y >> 2)) * self.b[0] + (x >> 2);
        let bit = (x & 1)
            | ((y & 1) << 1)
            | ((z & 1) << 2)
            | ((x & 2) << 2)
            | ((y & 2) << 3)
            | ((z & 2) << 4);
        (w as usize, bit)
    }

    /// Relative coordinates of `k`, if inside the box.
    #[inline(always)]
    fn rel(&self, k: Key) -> Option<(u32, u32, u32)> {
        let x = u32::from(k.0[0]).wrapping_sub(self.lo[0]);
        let y = u32::from(k.0[1]).wrapping_sub(self.lo[1]);
        let z = u32::from(k.0[2]).wrapping_sub(self.lo[2]);
        if x < self.n[0] && y < self.n[1] && z < self.n[2] {
            Some((x, y, z))
        } else {
            None
        }
    }
}

/// The sweep classifier over the two bitmaps.
struct BitmapSweep<'w> {
    lay: Layout,
    free: &'w [u64],
    occ: &'w [u64],
}

/// Largest node (voxels per axis) whose bricks the sweep scans; larger nodes
/// are split.
const SCAN_LIMIT: u32 = 64;

impl Sweep for BitmapSweep<'_> {
    fn classify(&mut self, key: Key, depth: u8, _hint: u8) -> Verdict {
        let side = cells_per_axis(depth);
        let mut lo = [0u32; 3];
        let mut hi = [0u32; 3];
        let mut inside = true;
        for i in 0..3 {
            let k = u32::from(key.0[i]);
            let b0 = self.lay.lo[i];
            let b1 = b0 + self.lay.n[i];
            if k + side <= b0 || k >= b1 {
                return Verdict::Skip;
            }
            inside &= k >= b0 && k + side <= b1;
            lo[i] = k.max(b0) - b0;
            hi[i] = (k + side).min(b1) - b0;
        }
        if side > SCAN_LIMIT {
            return Verdict::Split(0);
        }
        if side == 1 {
            let (w, bit) = self.lay.index(lo[0], lo[1], lo[2]);
            if (self.occ[w] >> bit) & 1 != 0 {
                return Verdict::Hit;
            }
            if (self.free[w] >> bit) & 1 != 0 {
                return Verdict::Miss;
            }
            return Verdict::Skip;
        }
        if side == 2 {
            let (w, bit) = self.lay.index(lo[0], lo[1], lo[2]);
            let sh = bit & !7;
            let f = (self.free[w] >> sh) & 0xFF;
            let o = (self.occ[w] >> sh) & 0xFF;
            return if f | o == 0 {
                Verdict::Skip
            } else if o == 0 && f == 0xFF {
                Verdict::Miss
            } else {
                Verdict::Split(0)
            };
        }
        let mut any = false;
        let mut all = inside;
        for bz in (lo[2] >> 2)..(hi[2] >> 2) {
            for by in (lo[1] >> 2)..(hi[1] >> 2) {
                let row = ((bz * self.lay.b[1] + by) * self.lay.b[0]) as usize;
                for bx in (lo[0] >> 2)..(hi[0] >> 2) {
                    let f = self.free[row + bx as usize];
                    let o = self.occ[row + bx as usize];
                    any |= (f | o) != 0;
                    all &= o == 0 && f == u64::MAX;
                    if any && !all {
                        return Verdict::Split(0);
                    }
                }
            }
        }
        if !any {
            Verdict::Skip
        } else if all {
            Verdict::Miss
        } else {
            Verdict::Split(0)
        }
    }
}

/// The reference integrator over caller-owned scratch of `u64` words
/// (`&mut [u64]`, `Vec<u64>`, …).
pub struct RaycastIntegrator<W> {
    words: W,
    passes: u32,
}

impl<W: AsMut<[u64]>> RaycastIntegrator<W> {
    /// An integrator whose voxel bitmaps live in `words`. Two bits per voxel
    /// of the scan's bounding box make a single pass; less makes several.
    pub fn new(words: W) -> RaycastIntegrator<W> {
        RaycastIntegrator { words, passes: 0 }
    }

    /// Gives the scratch back.
    pub fn into_inner(self) -> W {
        self.words
    }

    /// Passes (slabs) the last integration needed.
    pub fn last_passes(&self) -> u32 {
        self.passes
    }

    /// Integrates a depth frame: every pixel with a return is a point (see
    /// [`super::scan::pixel_point`]); pixels without one are skipped unless
    /// `opts.no_return_as_free`.
    pub fn integrate_frame<S: AsRef<[Node]> + AsMut<[Node]>>(
        &mut self,
        tree: &mut Octree<S>,
        frame: &DepthFrame<'_>,
        opts: &ScanOptions,
    ) -> Result<ScanReport, IntegrateError> {
        check_frame(frame, opts)?;
        let origin = frame.world_from_camera.translation.vector;
        let src = FramePoints { frame, opts: *opts };
        self.run(tree, &origin, &src, opts.max_range)
    }

    /// OctoMap's `insertPointCloud(points, origin, max_range)`.
    pub fn insert_point_cloud<S: AsRef<[Node]> + AsMut<[Node]>>(
        &mut self,
        tree: &mut Octree<S>,
        origin: &Vec3,
        points: &[Vec3],
        max_range: Option<f64>,
    ) -> Result<ScanReport, IntegrateError> {
        check_options(&ScanOptions {
            max_range,
            no_return_as_free: false,
        })?;
        self.run(tree, origin, points, max_range)
    }

    fn run<S: AsRef<[Node]> + AsMut<[Node]>, P: PointSource + ?Sized>(
        &mut self,
        tree: &mut Octree<S>,
        origin: &Vec3,
        src: &P,
        max_range: Option<f64>,
    ) -> Result<ScanReport, IntegrateError> {
        self.passes = 0;
        let grid = *tree.grid();
        let ko = grid.point_to_key(origin);
        let mut report = ScanReport::default();
        // Pass 1: the bounding box of everything that will be marked.
        let mut bb = KeyBox::new();
        src.for_each_point(|p| {
            report.rays += 1;
            let seg = segment(origin, &p, max_range);
            if let (Some(ko), Some(ke)) = (ko, grid.point_to_key(&seg.end)) {
                if ko != ke {
                    bb.add(ko);
                    bb.add(ke);
                }
            }
            if seg.endpoint {
                if let Some(kp) = grid.point_to_key(&p) {
                    bb.add(kp);
                }
            }
        });
        if bb.empty {
            return Ok(report);
        }
        // One voxel of slack for rounding in the walk, then align to bricks.
        let mut lo = [0u32; 3];
        let mut n = [0u32; 3];
        let mut b = [0u32; 3];
        for i in 0..3 {
            let l = u32::from(bb.lo[i]).saturating_sub(1) & !3;
            let h = (u32::from(bb.hi[i]) + 1).min(65535) | 3;
            lo[i] = l;
            n[i] = h + 1 - l;
            b[i] = n[i] / 4;
        }
        let layer = 2 * (b[0] * b[1]) as usize;
        let scratch = self.words.as_mut();
        let layers = (scratch.len() / layer.max(1)).min(b[2] as usize);
        if layers == 0 {
            return Err(IntegrateError::ScratchTooSmall { needed: layer });
        }
        let mut z0 = 0u32;
        while z0 < b[2] {
            let z1 = (z0 + layers as u32).min(b[2]);
            let lay = Layout {
                lo: [lo[0], lo[1], lo[2] + 4 * z0],
                n: [n[0], n[1], 4 * (z1 - z0)],
                b: [b[0], b[1], z1 - z0],
            };
            let words = lay.words();
            let (free, rest) = scratch.split_at_mut(words);
            let occ = &mut rest[..words];
            free.fill(0);
            occ.fill(0);
            let (zlo, zhi) = (lay.lo[2], lay.lo[2] + lay.n[2]);
            src.for_each_point(|p| {
                let seg = segment(origin, &p, max_range);
                if seg.endpoint {
                    if let Some((x, y, z)) = grid.point_to_key(&p).and_then(|k| lay.rel(k)) {
                        let (w, bit) = lay.index(x, y, z);
                        occ[w] |= 1u64 << bit;
                    }
                }
                if let (Some(ko), Some(ke)) = (ko, grid.point_to_key(&seg.end)) {
                    let (a, c) = (u32::from(ko.0[2]), u32::from(ke.0[2]));
                    if a.max(c) + 1 < zlo || a.min(c) > zhi {
                        return;
                    }
                    ray_keys(&grid, origin, &seg.end, |k| {
                        if let Some((x, y, z)) = lay.rel(k) {
                            let (w, bit) = lay.index(x, y, z);
                            free[w] |= 1u64 << bit;
                        }
                    });
                }
            });
            let mut sw = BitmapSweep { lay, free, occ };
            let mut count = SweepCount::default();
            let r = tree.sweep(&mut sw, &mut count);
            report = report.with(count);
            self.passes += 1;
            if let Err(e) = r {
                return Err(IntegrateError::from_tree(e, report));
            }
            z0 = z1;
        }
        Ok(report)
    }
}

/// `u64` words the ray caster needs to integrate a scan whose marked voxels
/// span `dims` voxels per axis in one pass.
pub fn raycast_words_for(dims: [u32; 3]) -> usize {
    let b = |d: u32| (d + 2).div_ceil(4) as usize + 1;
    2 * b(dims[0]) * b(dims[1]) * b(dims[2])
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::super::{Occupancy, OctreeConfig};
    use super::*;
    use std::collections::BTreeSet;
    use std::vec;
    use std::vec::Vec;

    /// OctoMap's computeUpdate with ordered sets: the literal reference.
    fn octomap_sets(
        grid: &Grid,
        origin: &Vec3,
        pts: &[Vec3],
        max_range: Option<f64>,
    ) -> (BTreeSet<Key>, BTreeSet<Key>) {
        let mut free = BTreeSet::new();
        let mut occ = BTreeSet::new();
        for p in pts {
            let seg = segment(origin, p, max_range);
            let mut ray = Vec::new();
            if ray_keys(grid, origin, &seg.end, |k| ray.push(k)) {
                free.extend(ray);
            }
            if seg.endpoint {
                if let Some(k) = grid.point_to_key(p) {
                    occ.insert(k);
                }
            }
        }
        let free = free.difference(&occ).copied().collect();
        (free, occ)
    }

    fn check_against_sets(
        res: f64,
        origin: Vec3,
        pts: &[Vec3],
        max_range: Option<f64>,
        scratch_words: usize,
    ) -> u32 {
        let mut t = Octree::new(vec![Node::EMPTY; 2_000_000], OctreeConfig::new(res)).unwrap();
        let mut words = vec![0u64; scratch_words];
        let mut rc = RaycastIntegrator::new(&mut words);
        let rep = rc
            .insert_point_cloud(&mut t, &origin, pts, max_range)
            .unwrap();
        let passes = rc.last_passes();
        let (free, occ) = octomap_sets(t.grid(), &origin, pts, max_range);
        assert_eq!(rep.free_voxels, free.len() as u64);
        assert_eq!(rep.occupied_voxels, occ.len() as u64);
        for k in &free {
            assert_eq!(t.occupancy(*k), Occupancy::Free, "{k:?}");
        }
        for k in &occ {
            assert_eq!(t.occupancy(*k), Occupancy::Occupied, "{k:?}");
        }
        let total: u64 = t.leaves().map(|l| l.voxel_count()).sum();
        assert_eq!(
            total,
            (free.len() + occ.len()) as u64,
            "no other voxel touched"
        );
        passes
    }

    #[test]
    fn ray_keys_walk_an_axis_aligned_ray() {
        let g = Grid::new(0.1).unwrap();
        let mut keys = Vec::new();
        assert!(ray_keys(
            &g,
            &Vec3::new(0.05, 0.05, 0.05),
            &Vec3::new(0.55, 0.05, 0.05),
            |k| keys.push(k)
        ));
        let xs: Vec<u16> = keys.iter().map(|k| k.0[0]).collect();
        assert_eq!(xs, vec![32768, 32769, 32770, 32771, 32772]);
        assert!(keys.iter().all(|k| k.0[1] == 32768 && k.0[2] == 32768));
        // Same voxel: nothing; out of range: false.
        keys.clear();
        assert!(ray_keys(
            &g,
            &Vec3::new(0.01, 0.0, 0.0),
            &Vec3::new(0.02, 0.0, 0.0),
            |k| keys.push(k)
        ));
        assert!(keys.is_empty());
        assert!(!ray_keys(
            &g,
            &Vec3::zeros(),
            &Vec3::new(1e6, 0.0, 0.0),
            |k| keys.push(k)
        ));
        assert!(!ray_keys(
            &g,
            &Vec3::zeros(),
            &Vec3::new(f32::NAN, 0.0, 0.0),
            |k| keys.push(k)
        ));
        // A degenerate ray ends.
        assert!(ray_keys(
            &g,
            &Vec3::new(0.0, 0.0, 0.0),
            &Vec3::new(-1e-30, 0.0, 0.0),
            |k| keys.push(k)
        ));
        assert!(keys.len() <= 9);
    }

    #[test]
    fn diagonal_rays_visit_face_connected_voxels() {
        let g = Grid::new(0.01).unwrap();
        let mut rng = crate::rng::Prng::new(5);
        for _ in 0..200 {
            let o = Vec3::new(
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
            );
            let e = Vec3::new(
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
            );
            let mut keys: Vec<Key> = Vec::new();
            ray_keys(&g, &o, &e, |k| keys.push(k));
            let ke = g.point_to_key(&e).unwrap();
            if let Some(last) = keys.last() {
                let d: i32 = (0..3)
                    .map(|i| (i32::from(last.0[i]) - i32::from(ke.0[i])).abs())
                    .sum();
                assert!(d <= 2, "walk ends next to the endpoint voxel");
            }
            for w in keys.windows(2) {
                let d: i32 = (0..3)
                    .map(|i| (i32::from(w[0].0[i]) - i32::from(w[1].0[i])).abs())
                    .sum();
                assert_eq!(d, 1);
            }
            assert!(!keys.contains(&ke));
        }
    }

    #[test]
    fn random_clouds_match_the_literal_octomap_update() {
        let mut rng = crate::rng::Prng::new(9);
        let origin = Vec3::new(0.013, -0.021, 0.4);
        let pts: Vec<Vec3> = (0..400)
            .map(|_| {
                Vec3::new(
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-0.1, 0.1),
                )
            })
            .collect();
        assert_eq!(check_against_sets(0.01, origin, &pts, None, 1 << 20), 1);
        check_against_sets(0.01, origin, &pts, Some(0.45), 1 << 20);
        // Tiny scratch: many slabs, same answer.
        let passes = check_against_sets(0.01, origin, &pts, None, 2 * 20 * 20);
        assert!(passes > 5, "{passes}");
        check_against_sets(0.0025, origin, &pts[..60], None, 1 << 22);
    }

    #[test]
    fn scratch_too_small_is_an_error() {
        let mut t = Octree::new(vec![Node::EMPTY; 10_000], OctreeConfig::new(0.01)).unwrap();
        let mut words = vec![0u64; 4];
        let mut rc = RaycastIntegrator::new(&mut words);
        let r = rc.insert_point_cloud(&mut t, &Vec3::zeros(), &[Vec3::new(1.0, 1.0, 1.0)], None);
        assert!(matches!(r, Err(IntegrateError::ScratchTooSmall { .. })));
        assert!(t.is_empty());
        let r = rc.insert_point_cloud(&mut t, &Vec3::zeros(), &[], Some(f64::NAN));
        assert_eq!(r, Err(IntegrateError::BadOptions));
    }

    #[test]
    fn non_finite_and_far_points_do_not_panic() {
        let mut t = Octree::new(vec![Node::EMPTY; 100_000], OctreeConfig::new(0.01)).unwrap();
        let mut words = vec![0u64; 1 << 16];
        let mut rc = RaycastIntegrator::new(&mut words);
        let pts = [
            Vec3::new(f32::NAN, 0.0, 0.0),
            Vec3::new(f32::INFINITY, 1.0, 0.0),
            Vec3::new(1e9, 0.0, 0.0),
            Vec3::new(0.1, 0.0, 0.0),
        ];
        let rep = rc
            .insert_point_cloud(&mut t, &Vec3::zeros(), &pts, None)
            .unwrap();
        assert_eq!(rep.occupied_voxels, 1);
        assert_eq!(rep.free_voxels, 10);
        // A NaN origin: no rays, endpoints still occupied (as in OctoMap).
        t.clear();
        let rep = rc
            .insert_point_cloud(&mut t, &Vec3::new(f32::NAN, 0.0, 0.0), &pts, None)
            .unwrap();
        assert_eq!((rep.free_voxels, rep.occupied_voxels), (0, 1));
    }
}
