//! A dense block of voxels for visibility and gain: the working set of Eqs
//! 13–17.
//!
//! View selection looks at a small part of the map — Λ_object, the voxels in
//! the bounding box of Γ, or Λc, the voxels the hand sweeps along τ. Copying
//! that part of the octree into a dense block once per decision makes the 34
//! visibility passes of a decision plain array walks. The block is aligned to
//! the map's voxel lattice (its lower corner is a voxel corner), lives in
//! caller-owned storage, and may use cells of 2ⁿ voxels when the region is
//! larger than the storage.
//!
//! Visibility (Fig. 5): from a virtual camera at the candidate view, rays are
//! cast through a virtual image; along each ray, free cells are transparent
//! and visible, and the first unknown or occupied cell is visible and stops
//! the ray. A cell reached by several rays counts once. Only cells marked as
//! members of the set (Λ_object or Λc) count toward u2; all cells occlude.

use crate::camera::Intrinsics;
use crate::hand::Obb;
use crate::math::{Aabb, Pose, Vec3};

use super::gain::GainTable;

/// Quantised log-odds per unit.
pub const L_SCALE: f32 = 2048.0;
/// The quantised log-odds value meaning "unknown".
pub const UNKNOWN: i16 = i16::MIN;

/// One cell of a block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cell {
    /// Log-odds × [`L_SCALE`], or [`UNKNOWN`].
    pub l: i16,
    /// Bit 0: member of the set under evaluation.
    pub mark: u8,
    /// Visit stamp for de-duplication within one view.
    pub stamp: u8,
}

impl Cell {
    /// An unknown, unmarked cell.
    pub const EMPTY: Cell = Cell {
        l: UNKNOWN,
        mark: 0,
        stamp: 0,
    };

    /// Log-odds, `None` when unknown.
    pub fn logodds(&self) -> Option<f32> {
        (self.l != UNKNOWN).then(|| self.l as f32 / L_SCALE)
    }
}

/// Quantises a log-odds value for a cell (saturating, never [`UNKNOWN`]).
pub fn quantise(l: f32) -> i16 {
    let q = libm::roundf(l * L_SCALE);
    if !(q > (i16::MIN + 1) as f32) {
        i16::MIN + 1
    } else if q > i16::MAX as f32 {
        i16::MAX
    } else {
        q as i16
    }
}

/// Errors building a block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridError {
    /// The region is empty or not finite.
    BadRegion,
    /// The region needs more cells than the storage holds even at the
    /// coarsest allowed cell size.
    Capacity,
}

impl core::fmt::Display for GridError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            GridError::BadRegion => "region empty or not finite",
            GridError::Capacity => "region too large for the block storage",
        })
    }
}

impl core::error::Error for GridError {}

/// Coarsest cell edge, in voxels.
pub const MAX_CELL_VOXELS: u32 = 16;

/// A dense block of cells over a region of the map.
pub struct VoxelBlock<'a> {
    cells: &'a mut [Cell],
    /// Lower corner of cell (0, 0, 0), world frame.
    origin: Vec3,
    /// Edge of one cell, metres (map resolution × cell voxels).
    cell: f32,
    /// Map voxels per cell edge (1, 2, 4, …).
    cell_voxels: u32,
    dims: [u32; 3],
    stamp: u8,
}

/// What one visibility pass found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Visibility {
    /// D = |Λ_visible|: marked cells visible from the view.
    pub visible: u32,
    /// Σ I over them.
    pub gain: f32,
}

impl Visibility {
    /// u2 of Eq 13: the average gain per visible voxel (0 when none).
    pub fn u2(&self) -> f32 {
        if self.visible == 0 {
            0.0
        } else {
            self.gain / self.visible as f32
        }
    }
}

/// A virtual camera for visibility passes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VirtualCamera {
    /// Intrinsics of the virtual image (no distortion needed).
    pub intrinsics: Intrinsics,
    /// Rays stop at this range, metres.
    pub max_range: f32,
}

impl VirtualCamera {
    /// The Carmine's field of view on an image of `width` × `height`
    /// pixels, with its 1.4 m range.
    pub fn carmine(width: u16, height: u16) -> VirtualCamera {
        let k = Intrinsics::CARMINE_1_09;
        let sx = width as f32 / k.width as f32;
        let sy = height as f32 / k.height as f32;
        VirtualCamera {
            intrinsics: Intrinsics {
                width,
                height,
                fx: k.fx * sx,
                fy: k.fy * sy,
                cx: (k.cx + 0.5) * sx - 0.5,
                cy: (k.cy + 0.5) * sy - 0.5,
                distortion: crate::camera::Distortion::NONE,
            },
            max_range: 1.4,
        }
    }
}

impl<'a> VoxelBlock<'a> {
    /// A block covering `region` on the lattice of voxels of edge
    /// `resolution` whose corners sit at integer multiples of `resolution`
    /// (OctoMap's lattice). Uses the finest cell size (1, 2, 4, … up to
    /// [`MAX_CELL_VOXELS`] voxels) whose cells fit in `cells`. Every cell starts
    /// unknown and unmarked.
    pub fn new(cells: &'a mut [Cell], region: &Aabb, resolution: f32) -> Result<Self, GridError> {
        if region.is_empty()
            || !crate::math::is_finite3(&region.min)
            || !crate::math::is_finite3(&region.max)
            || !(resolution > 0.0)
        {
            return Err(GridError::BadRegion);
        }
        let mut cell_voxels = 1u32;
        loop {
            let cell = resolution * cell_voxels as f32;
            let lo = [
                libm::floorf(region.min.x / cell),
                libm::floorf(region.min.y / cell),
                libm::floorf(region.min.z / cell),
            ];
            let hi = [
                libm::floorf(region.max.x / cell),
                libm::floorf(region.max.y / cell),
                libm::floorf(region.max.z / cell),
            ];
            let d = [
                hi[0] - lo[0] + 1.0,
                hi[1] - lo[1] + 1.0,
                hi[2] - lo[2] + 1.0,
            ];
            let n = d[0] as f64 * d[1] as f64 * d[2] as f64;
            if n <= cells.len() as f64 && d.iter().all(|&x| x < 65_536.0) {
                let dims = [d[0] as u32, d[1] as u32, d[2] as u32];
                let used = (dims[0] * dims[1] * dims[2]) as usize;
                let cells = &mut cells[..used];
                cells.fill(Cell::EMPTY);
                return Ok(VoxelBlock {
                    cells,
                    origin: Vec3::new(lo[0] * cell, lo[1] * cell, lo[2] * cell),
                    cell,
                    cell_voxels,
                    dims,
                    stamp: 0,
                });
            }
            if cell_voxels >= MAX_CELL_VOXELS {
                return Err(GridError::Capacity);
            }
            cell_voxels *= 2;
        }
    }

    /// Cells per axis.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Map voxels per cell edge.
    pub fn cell_voxels(&self) -> u32 {
        self.cell_voxels
    }

    /// Cell edge in metres.
    pub fn cell_size(&self) -> f32 {
        self.cell
    }

    /// Lower corner of the block.
    pub fn origin(&self) -> Vec3 {
        self.origin
    }

    /// The block's extent.
    pub fn bounds(&self) -> Aabb {
        Aabb {
            min: self.origin,
            max: self.origin
                + Vec3::new(
                    self.dims[0] as f32 * self.cell,
                    self.dims[1] as f32 * self.cell,
                    self.dims[2] as f32 * self.cell,
                ),
        }
    }

    /// All cells, x fastest then y then z.
    pub fn cells(&self) -> &[Cell] {
        self.cells
    }

    /// The index of cell (i, j, k), if inside.
    pub fn index(&self, i: i64, j: i64, k: i64) -> Option<usize> {
        let [nx, ny, nz] = self.dims;
        if i < 0 || j < 0 || k < 0 || i >= nx as i64 || j >= ny as i64 || k >= nz as i64 {
            return None;
        }
        Some((i as usize) + nx as usize * ((j as usize) + ny as usize * k as usize))
    }

    /// The cell coordinates of a world point (may be outside the block).
    pub fn cell_of(&self, p: &Vec3) -> [i64; 3] {
        let q = (p - self.origin) / self.cell;
        [
            libm::floorf(q.x) as i64,
            libm::floorf(q.y) as i64,
            libm::floorf(q.z) as i64,
        ]
    }

    /// Centre of cell (i, j, k).
    pub fn center(&self, i: u32, j: u32, k: u32) -> Vec3 {
        self.origin + Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * self.cell
    }

    /// Merges a known map region into the block: every cell overlapping the
    /// axis-aligned cube [`min`, `min` + `size`)³ takes log-odds `l` (for
    /// coarse cells: occupied wins over unknown wins over free, and among
    /// known values the maximum, like an octree's inner nodes).
    pub fn merge_region(&mut self, min: &Vec3, size: f32, l: f32) {
        let q = quantise(l);
        let eps = self.cell * 1e-3;
        let lo = self.cell_of(&(min + Vec3::new(eps, eps, eps)));
        let hi = self.cell_of(&(min + Vec3::new(size - eps, size - eps, size - eps)));
        let [nx, ny, nz] = self.dims;
        let (x0, x1) = (lo[0].max(0), hi[0].min(nx as i64 - 1));
        let (y0, y1) = (lo[1].max(0), hi[1].min(ny as i64 - 1));
        let (z0, z1) = (lo[2].max(0), hi[2].min(nz as i64 - 1));
        let coarse = self.cell_voxels > 1;
        for k in z0..=z1 {
            for j in y0..=y1 {
                for i in x0..=x1 {
                    if let Some(idx) = self.index(i, j, k) {
                        let c = &mut self.cells[idx];
                        if !coarse || c.l == UNKNOWN {
                            // A fine cell is covered by exactly one leaf; a
                            // coarse cell takes the first value and then the
                            // maximum.
                            c.l = q;
                        } else if q > c.l {
                            c.l = q;
                        }
                    }
                }
            }
        }
    }

    /// Marks (or unmarks) every cell whose centre lies in the oriented box
    /// `b` (a hand collision box, say).
    pub fn mark_obb(&mut self, b: &Obb, on: bool) {
        if !b.is_finite() {
            return;
        }
        // World-axis half extents of the box.
        let m = &b.axes;
        let h = &b.half;
        let ext = Vec3::new(
            m[(0, 0)].abs() * h.x + m[(0, 1)].abs() * h.y + m[(0, 2)].abs() * h.z,
            m[(1, 0)].abs() * h.x + m[(1, 1)].abs() * h.y + m[(1, 2)].abs() * h.z,
            m[(2, 0)].abs() * h.x + m[(2, 1)].abs() * h.y + m[(2, 2)].abs() * h.z,
        );
        let lo = self.cell_of(&(b.center - ext));
        let hi = self.cell_of(&(b.center + ext));
        let [nx, ny, nz] = self.dims;
        for k in lo[2].max(0)..=hi[2].min(nz as i64 - 1) {
            for j in lo[1].max(0)..=hi[1].min(ny as i64 - 1) {
                for i in lo[0].max(0)..=hi[0].min(nx as i64 - 1) {
                    let p = self.center(i as u32, j as u32, k as u32);
                    if b.contains(&p) {
                        if let Some(idx) = self.index(i, j, k) {
                            if on {
                                self.cells[idx].mark |= 1;
                            } else {
                                self.cells[idx].mark &= !1;
                            }
                        }
                    }
                }
            }
        }
    }

    /// Marks every cell (Λ_object: the whole block is the set).
    pub fn mark_all(&mut self) {
        self.cells.iter_mut().for_each(|c| c.mark |= 1);
    }

    /// Number of marked cells.
    pub fn marked(&self) -> usize {
        self.cells.iter().filter(|c| c.mark & 1 != 0).count()
    }

    /// Iterates the log-odds of marked cells (`None` = unknown).
    pub fn marked_logodds(&self) -> impl Iterator<Item = Option<f32>> + '_ {
        self.cells
            .iter()
            .filter(|c| c.mark & 1 != 0)
            .map(|c| c.logodds())
    }

    fn next_stamp(&mut self) -> u8 {
        if self.stamp == u8::MAX {
            self.cells.iter_mut().for_each(|c| c.stamp = 0);
            self.stamp = 0;
        }
        self.stamp += 1;
        self.stamp
    }

    /// The visibility pass of Fig. 5 from a camera at `world_from_camera`:
    /// Σ I and D over the marked cells it sees. `occupied_l` is the map's
    /// occupancy threshold in log-odds.
    pub fn visible_gain(
        &mut self,
        camera: &VirtualCamera,
        world_from_camera: &Pose,
        table: &GainTable,
        occupied_l: f32,
    ) -> Visibility {
        let stamp = self.next_stamp();
        let occ_q = quantise(occupied_l);
        let eye = world_from_camera.translation.vector;
        let rot = world_from_camera.rotation;
        let bounds = self.bounds();
        let k = &camera.intrinsics;
        let mut vis = Visibility::default();
        // Only pixels whose rays can meet the block: project its corners.
        let Some((u0, u1, v0, v1)) = self.pixel_window(camera, world_from_camera) else {
            return vis;
        };
        for v in v0..=v1 {
            for u in u0..=u1 {
                let d_cam = k.ray(u as f32, v as f32);
                let d = rot * d_cam.normalize();
                let Some((t0, t1)) = ray_box(&eye, &d, &bounds) else {
                    continue;
                };
                let t1 = t1.min(camera.max_range);
                if t0 >= t1 {
                    continue;
                }
                self.march(&eye, &d, t0, t1, stamp, occ_q, table, &mut vis);
            }
        }
        vis
    }

    /// The pixel rectangle covering the block's projection (None when the
    /// block is wholly behind the camera or outside the image).
    fn pixel_window(
        &self,
        camera: &VirtualCamera,
        world_from_camera: &Pose,
    ) -> Option<(u32, u32, u32, u32)> {
        let k = &camera.intrinsics;
        let b = self.bounds();
        let cam_from_world = world_from_camera.inverse();
        let eye = world_from_camera.translation.vector;
        if b.contains(&eye) {
            return Some((0, k.width as u32 - 1, 0, k.height as u32 - 1));
        }
        let (mut umin, mut umax, mut vmin, mut vmax) = (
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
        );
        let mut any_front = false;
        for c in 0..8 {
            let p = Vec3::new(
                if c & 1 == 0 { b.min.x } else { b.max.x },
                if c & 2 == 0 { b.min.y } else { b.max.y },
                if c & 4 == 0 { b.min.z } else { b.max.z },
            );
            let q = cam_from_world.transform_point(&p.into()).coords;
            if q.z <= 1e-4 {
                // A corner behind the camera: the projection is unbounded.
                return Some((0, k.width as u32 - 1, 0, k.height as u32 - 1));
            }
            any_front = true;
            if let Some((u, v)) = k.project_ideal(&q) {
                umin = umin.min(u);
                umax = umax.max(u);
                vmin = vmin.min(v);
                vmax = vmax.max(v);
            }
        }
        if !any_front {
            return None;
        }
        let w = k.width as f32 - 1.0;
        let h = k.height as f32 - 1.0;
        if umax < 0.0 || vmax < 0.0 || umin > w || vmin > h {
            return None;
        }
        Some((
            libm::floorf(umin.max(0.0)) as u32,
            libm::ceilf(umax.min(w)) as u32,
            libm::floorf(vmin.max(0.0)) as u32,
            libm::ceilf(vmax.min(h)) as u32,
        ))
    }

    /// 3D-DDA (Amanatides and Woo) from `t0` to `t1` along `eye + t d`.
    #[allow(clippy::too_many_arguments)]
    fn march(
        &mut self,
        eye: &Vec3,
        d: &Vec3,
        t0: f32,
        t1: f32,
        stamp: u8,
        occ_q: i16,
        table: &GainTable,
        vis: &mut Visibility,
    ) {
        let start = eye + d * (t0 + self.cell * 1e-4);
        let mut c = self.cell_of(&start);
        let [nx, ny, nz] = self.dims;
        for (a, n) in c.iter_mut().zip([nx, ny, nz]) {
            *a = (*a).clamp(0, n as i64 - 1);
        }
        let mut step = [0i64; 3];
        let mut t_max = [f32::INFINITY; 3];
        let mut t_delta = [f32::INFINITY; 3];
        for ax in 0..3 {
            let da = d[ax];
            if da > 0.0 {
                step[ax] = 1;
                let boundary = self.origin[ax] + (c[ax] + 1) as f32 * self.cell;
                t_max[ax] = (boundary - eye[ax]) / da;
                t_delta[ax] = self.cell / da;
            } else if da < 0.0 {
                step[ax] = -1;
                let boundary = self.origin[ax] + c[ax] as f32 * self.cell;
                t_max[ax] = (boundary - eye[ax]) / da;
                t_delta[ax] = -self.cell / da;
            }
        }
        let max_steps = (nx + ny + nz) as usize + 3;
        for _ in 0..max_steps {
            let Some(idx) = self.index(c[0], c[1], c[2]) else {
                return;
            };
            let cell = &mut self.cells[idx];
            let stops = cell.l == UNKNOWN || cell.l >= occ_q;
            if cell.stamp != stamp {
                cell.stamp = stamp;
                if cell.mark & 1 != 0 {
                    vis.visible += 1;
                    vis.gain += if cell.l == UNKNOWN {
                        table.unknown()
                    } else {
                        table.gain(cell.l as f32 / L_SCALE)
                    };
                }
            }
            if stops {
                return;
            }
            // Advance along the axis whose boundary is nearest.
            let ax = if t_max[0] < t_max[1] {
                if t_max[0] < t_max[2] { 0 } else { 2 }
            } else if t_max[1] < t_max[2] {
                1
            } else {
                2
            };
            if t_max[ax] > t1 {
                return;
            }
            c[ax] += step[ax];
            t_max[ax] += t_delta[ax];
        }
    }
}

/// Slab test: the parameter interval where `o + t d` (t ≥ 0) is inside `b`.
pub fn ray_box(o: &Vec3, d: &Vec3, b: &Aabb) -> Option<(f32, f32)> {
    let mut t0 = 0.0f32;
    let mut t1 = f32::INFINITY;
    for ax in 0..3 {
        if d[ax].abs() < 1e-12 {
            if o[ax] < b.min[ax] || o[ax] > b.max[ax] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[ax];
        let (mut a, mut c) = ((b.min[ax] - o[ax]) * inv, (b.max[ax] - o[ax]) * inv);
        if a > c {
            core::mem::swap(&mut a, &mut c);
        }
        t0 = t0.max(a);
        t1 = t1.min(c);
        if t0 > t1 {
            return None;
        }
    }
    Some((t0, t1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::look_at;
    use crate::nbv::gain::SensorModel;

    extern crate std;

    fn block(storage: &mut [Cell]) -> VoxelBlock<'_> {
        // 10 × 10 × 10 cells of 1 cm over [0, 0.1)³.
        let region = Aabb::from_corners(
            Vec3::new(0.0005, 0.0005, 0.0005),
            Vec3::new(0.0995, 0.0995, 0.0995),
        );
        VoxelBlock::new(storage, &region, 0.01).unwrap()
    }

    #[test]
    fn block_is_lattice_aligned_and_coarsens_when_storage_is_small() {
        let mut s = std::vec![Cell::EMPTY; 1000];
        let b = block(&mut s);
        assert_eq!(b.dims(), [10, 10, 10]);
        assert_eq!(b.cell_voxels(), 1);
        assert!((b.origin() - Vec3::zeros()).norm() < 1e-7);
        let mut small = std::vec![Cell::EMPTY; 200];
        let region = Aabb::from_corners(
            Vec3::new(0.0005, 0.0005, 0.0005),
            Vec3::new(0.0995, 0.0995, 0.0995),
        );
        let b = VoxelBlock::new(&mut small, &region, 0.01).unwrap();
        assert_eq!(b.cell_voxels(), 2);
        assert_eq!(b.dims(), [5, 5, 5]);
        let mut tiny = std::vec![Cell::EMPTY; 0];
        assert!(matches!(
            VoxelBlock::new(&mut tiny, &region, 0.01),
            Err(GridError::Capacity)
        ));
        assert!(matches!(
            VoxelBlock::new(&mut small, &Aabb::EMPTY, 0.01),
            Err(GridError::BadRegion)
        ));
    }

    /// A camera on the +z axis looking down at the block.
    fn top_camera() -> (VirtualCamera, Pose) {
        let cam = VirtualCamera::carmine(64, 48);
        let pose = look_at(
            Vec3::new(0.05, 0.05, 0.6),
            Vec3::new(0.05, 0.05, 0.0),
            Vec3::y(),
        );
        (cam, pose)
    }

    #[test]
    fn all_unknown_block_shows_only_its_top_layer() {
        let mut s = std::vec![Cell::EMPTY; 1000];
        let mut b = block(&mut s);
        b.mark_all();
        let (cam, pose) = top_camera();
        let m = SensorModel::default();
        let t = GainTable::new(&m);
        let vis = b.visible_gain(&cam, &pose, &t, 0.0);
        // Unknown cells occlude: from above only the 100 top cells are seen
        // (rays slanted toward the rim may catch a few side cells).
        assert!(vis.visible >= 100 && vis.visible <= 136, "{}", vis.visible);
        assert!((vis.u2() - t.unknown()).abs() < 1e-6);
    }

    #[test]
    fn free_cells_are_transparent() {
        let mut s = std::vec![Cell::EMPTY; 1000];
        let mut b = block(&mut s);
        b.mark_all();
        // Everything above z = 5 cm is known free; below unknown.
        let free_l = SensorModel::default().l_min;
        for k in 5..10 {
            for j in 0..10 {
                for i in 0..10 {
                    b.merge_region(
                        &Vec3::new(i as f32 * 0.01, j as f32 * 0.01, k as f32 * 0.01),
                        0.01,
                        free_l,
                    );
                }
            }
        }
        // A virtual image dense enough that every column is crossed by a ray.
        let (_, pose) = top_camera();
        let cam = VirtualCamera::carmine(320, 240);
        let m = SensorModel::default();
        let t = GainTable::new(&m);
        let vis = b.visible_gain(&cam, &pose, &t, 0.0);
        // Seen: all 500 free cells above (each ray crosses its column) plus the
        // unknown layer at k = 4 (100 cells, a few side cells more).
        assert!(vis.visible >= 600, "{}", vis.visible);
        assert!(vis.visible <= 650, "{}", vis.visible);
        let side = (vis.visible - 600) as f32;
        let want = 500.0 * t.gain(free_l) + (100.0 + side) * t.unknown();
        assert!(
            (vis.gain - want).abs() < 1e-3 * want.abs(),
            "{} vs {want}",
            vis.gain
        );
        // Under Eqs 11–12 a clamped free voxel has negative gain (an imaginary
        // hit would raise its entropy), so seeing known space lowers u2.
        assert!(t.gain(free_l) < 0.0);
        // u2 is the average: between the free gain and the unknown gain.
        assert!(vis.u2() < t.unknown() && vis.u2() > t.gain(free_l));
    }

    #[test]
    fn occupied_cells_occlude_and_unmarked_cells_do_not_count() {
        let mut s = std::vec![Cell::EMPTY; 1000];
        let mut b = block(&mut s);
        let occ_l = SensorModel::default().l_max;
        // A full occupied layer at k = 9 (the top).
        for j in 0..10 {
            for i in 0..10 {
                b.merge_region(
                    &Vec3::new(i as f32 * 0.01, j as f32 * 0.01, 0.09),
                    0.01,
                    occ_l,
                );
            }
        }
        // Mark only the bottom half: hidden behind the occupied layer.
        let bottom = Aabb::from_corners(Vec3::zeros(), Vec3::new(0.1, 0.1, 0.05));
        b.mark_obb(&Obb::from_aabb(&bottom), true);
        assert_eq!(b.marked(), 500);
        let (cam, pose) = top_camera();
        let t = GainTable::new(&SensorModel::default());
        let vis = b.visible_gain(&cam, &pose, &t, 0.0);
        assert_eq!(vis.visible, 0);
        assert_eq!(vis.u2(), 0.0);
    }

    #[test]
    fn camera_facing_away_sees_nothing() {
        let mut s = std::vec![Cell::EMPTY; 1000];
        let mut b = block(&mut s);
        b.mark_all();
        let cam = VirtualCamera::carmine(64, 48);
        let pose = look_at(
            Vec3::new(0.05, 0.05, 0.6),
            Vec3::new(0.05, 0.05, 1.0),
            Vec3::y(),
        );
        let t = GainTable::new(&SensorModel::default());
        assert_eq!(b.visible_gain(&cam, &pose, &t, 0.0).visible, 0);
    }

    #[test]
    fn ray_box_slab() {
        let b = Aabb::from_corners(Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0));
        let (t0, t1) = ray_box(&Vec3::new(-1.0, 0.5, 0.5), &Vec3::x(), &b).unwrap();
        assert!((t0 - 1.0).abs() < 1e-6 && (t1 - 2.0).abs() < 1e-6);
        assert!(ray_box(&Vec3::new(-1.0, 2.0, 0.5), &Vec3::x(), &b).is_none());
        assert!(ray_box(&Vec3::new(2.0, 0.5, 0.5), &Vec3::x(), &b).is_none());
    }
}
