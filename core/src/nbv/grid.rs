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
//! Visibility (Fig. 5) is the paper's frustum culling: the cells are
//! projected into a virtual image of the candidate view; free cells are
//! transparent, and many may project onto the same pixel, while unknown and
//! occupied cells may not be projected on top of one another — per pixel only
//! the nearest of them is seen (a z-buffer). A cell counts once however many
//! pixels it covers. Only cells marked as members of the set (Λ_object or Λc)
//! count toward u2; all cells occlude. Two linear passes over the block per
//! view, so the cost is proportional to its cells and cache-friendly.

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
    /// Bit 0: member of the set under evaluation (bit 1 is scratch of the
    /// visibility pass).
    pub mark: u8,
}

impl Cell {
    /// An unknown, unmarked cell.
    pub const EMPTY: Cell = Cell {
        l: UNKNOWN,
        mark: 0,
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
    /// log2 of `cell_voxels`.
    cell_shift: u32,
    /// Lattice index of the map voxel at the block's lower corner.
    origin_voxel: [i64; 3],
    dims: [u32; 3],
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
        Self::with_min_cell(cells, region, resolution, 1)
    }

    /// Like [`VoxelBlock::new`] with cells of at least `min_cell_voxels` map
    /// voxels a side (rounded up to a power of two): a coarser evaluation grid
    /// for the utilities (see [`VoxelBlock::settle`]).
    pub fn with_min_cell(
        cells: &'a mut [Cell],
        region: &Aabb,
        resolution: f32,
        min_cell_voxels: u32,
    ) -> Result<Self, GridError> {
        if region.is_empty()
            || !crate::math::is_finite3(&region.min)
            || !crate::math::is_finite3(&region.max)
            || !(resolution > 0.0)
        {
            return Err(GridError::BadRegion);
        }
        let mut cell_voxels = min_cell_voxels
            .clamp(1, MAX_CELL_VOXELS)
            .next_power_of_two();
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
                let cv = cell_voxels as i64;
                return Ok(VoxelBlock {
                    cells,
                    origin: Vec3::new(lo[0] * cell, lo[1] * cell, lo[2] * cell),
                    cell,
                    cell_voxels,
                    cell_shift: cell_voxels.trailing_zeros(),
                    origin_voxel: [lo[0] as i64 * cv, lo[1] as i64 * cv, lo[2] as i64 * cv],
                    dims,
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

    /// Merges a known map region into the block: the cells overlapping the
    /// axis-aligned cube [`min`, `min` + `size`)³ (a leaf of the map, aligned
    /// to the voxel lattice) take log-odds `l`. A fine cell is covered by one
    /// leaf. A coarse cell keeps the maximum of its known voxels, like an
    /// octree's inner node, and counts how many of its voxels are known (in
    /// `mark`'s upper bits) for [`VoxelBlock::settle`].
    pub fn merge_region(&mut self, min: &Vec3, size: f32, l: f32) {
        let q = quantise(l);
        let eps = self.cell * 1e-3;
        let lo = self.cell_of(&(min + Vec3::new(eps, eps, eps)));
        let hi = self.cell_of(&(min + Vec3::new(size - eps, size - eps, size - eps)));
        let [nx, ny, nz] = self.dims;
        let (x0, x1) = (lo[0].max(0), hi[0].min(nx as i64 - 1));
        let (y0, y1) = (lo[1].max(0), hi[1].min(ny as i64 - 1));
        let (z0, z1) = (lo[2].max(0), hi[2].min(nz as i64 - 1));
        if self.cell_voxels == 1 {
            for k in z0..=z1 {
                for j in y0..=y1 {
                    for i in x0..=x1 {
                        if let Some(idx) = self.index(i, j, k) {
                            self.cells[idx].l = q;
                        }
                    }
                }
            }
            return;
        }
        // Voxels of the leaf inside coarse cell index `c` along one axis.
        let res = self.cell / self.cell_voxels as f32;
        let overlap = |ax: usize, c: i64| -> u32 {
            let c0 = self.origin[ax] + c as f32 * self.cell;
            let a = min[ax].max(c0);
            let b = (min[ax] + size).min(c0 + self.cell);
            let v = libm::roundf((b - a) / res);
            if v > 0.0 { v as u32 } else { 0 }
        };
        for k in z0..=z1 {
            let oz = overlap(2, k);
            for j in y0..=y1 {
                let oy = overlap(1, j);
                for i in x0..=x1 {
                    let known = overlap(0, i) * oy * oz;
                    if let Some(idx) = self.index(i, j, k) {
                        let c = &mut self.cells[idx];
                        if c.l == UNKNOWN || q > c.l {
                            c.l = q;
                        }
                        let count = ((c.mark >> 2) as u32 + known).min(63) as u8;
                        c.mark = (c.mark & 3) | (count << 2);
                    }
                }
            }
        }
    }

    /// Merges one map voxel, named by its lattice index (the voxel whose lower
    /// corner is at `index × resolution`; OctoMap's key minus 32768), with
    /// log-odds `l`: the fast path of [`VoxelBlock::merge_region`] for
    /// finest-level leaves.
    pub fn merge_voxel(&mut self, index: [i64; 3], l: f32) {
        let q = quantise(l);
        let rel = [
            index[0] - self.origin_voxel[0],
            index[1] - self.origin_voxel[1],
            index[2] - self.origin_voxel[2],
        ];
        if rel.iter().any(|&r| r < 0) {
            return;
        }
        let sh = self.cell_shift;
        let Some(idx) = self.index(rel[0] >> sh, rel[1] >> sh, rel[2] >> sh) else {
            return;
        };
        let c = &mut self.cells[idx];
        if self.cell_voxels == 1 {
            c.l = q;
            return;
        }
        if c.l == UNKNOWN || q > c.l {
            c.l = q;
        }
        let count = ((c.mark >> 2) + 1).min(63);
        c.mark = (c.mark & 3) | (count << 2);
    }

    /// Finishes filling a coarse block: a coarse cell that is not occupied
    /// and has fewer than half of its voxels known is unknown (it would
    /// otherwise look transparent because one known child was free). Clears
    /// the counts. Nothing to do for a fine block.
    pub fn settle(&mut self, occupied_l: f32) {
        if self.cell_voxels == 1 {
            return;
        }
        let occ_q = quantise(occupied_l);
        let v = self.cell_voxels;
        let half = ((v * v * v) / 2).min(63) as u8;
        for c in self.cells.iter_mut() {
            let known = c.mark >> 2;
            if c.l != UNKNOWN && c.l < occ_q && known < half {
                c.l = UNKNOWN;
            }
            c.mark &= 3;
        }
    }

    /// Marks (or unmarks) every cell whose centre lies in the oriented box
    /// `b` (a hand collision box, say). Scanline fill: for each row of cells
    /// the centres inside the box form one interval along x, found from the
    /// three slabs of the box.
    pub fn mark_obb(&mut self, b: &Obb, on: bool) {
        self.mark_obb_if(b, on, |_| true);
    }

    /// [`VoxelBlock::mark_obb`] for the cells `keep` accepts only.
    pub fn mark_obb_if(&mut self, b: &Obb, on: bool, keep: impl Fn(&Cell) -> bool) {
        if !b.is_finite() {
            return;
        }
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
        let (x0, x1) = (lo[0].max(0), hi[0].min(nx as i64 - 1));
        if x0 > x1 {
            return;
        }
        // Box axis i (column i of `axes`): a_i · (p − c) ∈ [−h_i, h_i].
        let axes = [
            m.column(0).into_owned(),
            m.column(1).into_owned(),
            m.column(2).into_owned(),
        ];
        let half = [h.x, h.y, h.z];
        for k in lo[2].max(0)..=hi[2].min(nz as i64 - 1) {
            for j in lo[1].max(0)..=hi[1].min(ny as i64 - 1) {
                let row0 = self.center(0, j as u32, k as u32) - b.center;
                // Centre of cell i along this row: row0 + i·cell·x̂.
                let (mut t_lo, mut t_hi) = (x0 as f32, x1 as f32);
                for ax in 0..3 {
                    let a = &axes[ax];
                    let base = a.dot(&row0);
                    let slope = a.x * self.cell;
                    if slope.abs() < 1e-12 {
                        if base.abs() > half[ax] {
                            t_hi = -1.0;
                        }
                        continue;
                    }
                    let (mut u, mut v) = ((-half[ax] - base) / slope, (half[ax] - base) / slope);
                    if u > v {
                        core::mem::swap(&mut u, &mut v);
                    }
                    t_lo = t_lo.max(u);
                    t_hi = t_hi.min(v);
                }
                if !(t_lo <= t_hi) {
                    continue;
                }
                let i0 = libm::ceilf(t_lo) as i64;
                let i1 = libm::floorf(t_hi) as i64;
                if i0 > i1 {
                    continue;
                }
                let (Some(a), Some(z)) = (self.index(i0, j, k), self.index(i1, j, k)) else {
                    continue;
                };
                for c in &mut self.cells[a..=z] {
                    if !keep(c) {
                        continue;
                    }
                    if on {
                        c.mark |= 1;
                    } else {
                        c.mark &= !1;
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

    /// The visibility pass of Fig. 5 from a camera at `world_from_camera`:
    /// Σ I and D over the marked cells it sees. `occupied_l` is the map's
    /// occupancy threshold in log-odds; `zbuf` needs one entry per pixel of
    /// the virtual image (a shorter buffer sees nothing).
    ///
    /// It is the paper's frustum culling with a z-buffer: every unknown or
    /// occupied cell in the frustum is splatted over the pixels its cube
    /// covers, keeping the nearest per pixel (they may not be projected on top
    /// of one another); then a marked cell is visible when it is in front of
    /// the nearest such cell at its centre's pixel (free cells — many may
    /// share a pixel) or is that nearest cell itself.
    pub fn visible_gain(
        &mut self,
        camera: &VirtualCamera,
        world_from_camera: &Pose,
        table: &GainTable,
        occupied_l: f32,
        zbuf: &mut [ZEntry],
    ) -> Visibility {
        let mut vis = Visibility::default();
        let k = &camera.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        if zbuf.len() < w * h || w == 0 || h == 0 {
            return vis;
        }
        let zbuf = &mut zbuf[..w * h];
        zbuf.fill(ZEntry::EMPTY);
        let occ_q = quantise(occupied_l);
        let cam_from_world = world_from_camera.inverse();
        let r = cam_from_world.rotation.to_rotation_matrix();
        let m = r.matrix();
        // Camera-frame position of cell (0, 0, 0)'s centre and the steps.
        let c000 = cam_from_world
            .transform_point(&(self.center(0, 0, 0)).into())
            .coords;
        let dx = m.column(0) * self.cell;
        let dy = m.column(1) * self.cell;
        let dz = m.column(2) * self.cell;
        let (fx, fy, cx, cy) = (k.fx, k.fy, k.cx, k.cy);
        let max_range = camera.max_range;
        // Splat footprint: the cube's projected half-size (at least the
        // centre pixel), so neighbouring cells tile the image.
        let half = 0.5 * self.cell;
        let [nx, ny, nz] = self.dims;
        let wf = w as f32 - 0.5;
        let hf = h as f32 - 0.5;
        // Pass 1: splat the occluders (unknown and occupied cells).
        let mut idx = 0usize;
        for kz in 0..nz {
            for jy in 0..ny {
                let mut p = c000 + dy * jy as f32 + dz * kz as f32;
                for _ in 0..nx {
                    let c = self.cells[idx];
                    if (c.l == UNKNOWN || c.l >= occ_q) && p.z > 1e-3 && p.z <= max_range {
                        let iz = 1.0 / p.z;
                        let u = fx * p.x * iz + cx;
                        let v = fy * p.y * iz + cy;
                        let ru = half * fx * iz;
                        let rv = half * fy * iz;
                        if u + ru >= -0.5 && v + rv >= -0.5 && u - ru < wf && v - rv < hf {
                            let u0 = libm::roundf(u - ru).max(0.0) as usize;
                            let u1 = (libm::roundf(u + ru).max(0.0) as usize).min(w - 1);
                            let v0 = libm::roundf(v - rv).max(0.0) as usize;
                            let v1 = (libm::roundf(v + rv).max(0.0) as usize).min(h - 1);
                            for row in zbuf[v0 * w..=v1 * w + u1].chunks_mut(w) {
                                for e in row.iter_mut().take(u1 + 1).skip(u0) {
                                    if p.z < e.depth {
                                        *e = ZEntry {
                                            depth: p.z,
                                            cell: idx as u32,
                                        };
                                    }
                                }
                            }
                        }
                    }
                    p += dx;
                    idx += 1;
                }
            }
        }
        // The occluders seen: those nearest at one pixel or more (each once;
        // bit 1 of `mark` flags a counted cell until the pass ends).
        for e in zbuf.iter() {
            if let Some(c) = self.cells.get_mut(e.cell as usize) {
                if c.mark & 3 == 1 {
                    c.mark |= 2;
                    vis.visible += 1;
                    vis.gain += if c.l == UNKNOWN {
                        table.unknown()
                    } else {
                        table.gain(c.l as f32 / L_SCALE)
                    };
                }
            }
        }
        for e in zbuf.iter() {
            if let Some(c) = self.cells.get_mut(e.cell as usize) {
                c.mark &= !2;
            }
        }
        // Pass 2: the marked free cells in front of the nearest occluder.
        let mut idx = 0usize;
        for kz in 0..nz {
            for jy in 0..ny {
                let mut p = c000 + dy * jy as f32 + dz * kz as f32;
                for _ in 0..nx {
                    let c = self.cells[idx];
                    let free = c.l != UNKNOWN && c.l < occ_q;
                    if free && c.mark & 1 != 0 && p.z > 1e-3 && p.z <= max_range {
                        let iz = 1.0 / p.z;
                        let u = fx * p.x * iz + cx;
                        let v = fy * p.y * iz + cy;
                        if u >= -0.5 && v >= -0.5 && u < wf && v < hf {
                            let pix = (v + 0.5) as usize * w + (u + 0.5) as usize;
                            if p.z < zbuf[pix.min(w * h - 1)].depth {
                                vis.visible += 1;
                                vis.gain += table.gain(c.l as f32 / L_SCALE);
                            }
                        }
                    }
                    p += dx;
                    idx += 1;
                }
            }
        }
        vis
    }
}

/// One pixel of the visibility pass's z-buffer: the nearest occluding cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZEntry {
    /// Its depth along the optical axis, metres (∞ when none).
    pub depth: f32,
    /// Its index in the block.
    pub cell: u32,
}

impl ZEntry {
    /// No occluder.
    pub const EMPTY: ZEntry = ZEntry {
        depth: f32::INFINITY,
        cell: u32::MAX,
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::look_at;
    use crate::nbv::gain::SensorModel;

    extern crate std;

    fn zbuf(cam: &VirtualCamera) -> std::vec::Vec<ZEntry> {
        std::vec![ZEntry::EMPTY; cam.intrinsics.pixel_count()]
    }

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

    #[test]
    fn mark_obb_marks_exactly_the_centres_inside() {
        let region =
            Aabb::from_corners(Vec3::new(-0.05, -0.05, -0.05), Vec3::new(0.05, 0.05, 0.05));
        let mut r = crate::rng::Prng::new(5);
        for _ in 0..20 {
            let mut s = std::vec![Cell::EMPTY; 100_000];
            let mut blk = VoxelBlock::new(&mut s, &region, 0.0025).unwrap();
            let rot = crate::math::Rot3::from_euler_angles(
                r.uniform(-3.0, 3.0),
                r.uniform(-3.0, 3.0),
                r.uniform(-3.0, 3.0),
            );
            let pose = Pose::from_parts(Vec3::new(r.uniform(-0.02, 0.02), 0.0, 0.01).into(), rot);
            let obb = Obb::from_frame(&pose, Vec3::zeros(), Vec3::new(0.03, 0.01, 0.012));
            blk.mark_obb(&obb, true);
            let [nx, ny, nz] = blk.dims();
            let mut want = 0;
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        let inside = obb.contains(&blk.center(i, j, k));
                        let marked =
                            blk.cells()[blk.index(i as i64, j as i64, k as i64).unwrap()].mark & 1
                                == 1;
                        // Centres within float rounding of a face may go either way.
                        let l = obb.to_local(&blk.center(i, j, k));
                        let edge = (l.x.abs() - 0.03).abs() < 1e-5
                            || (l.y.abs() - 0.01).abs() < 1e-5
                            || (l.z.abs() - 0.012).abs() < 1e-5;
                        if !edge {
                            assert_eq!(inside, marked, "cell {i},{j},{k}");
                        }
                        want += inside as usize;
                    }
                }
            }
            assert!((blk.marked() as i64 - want as i64).abs() <= 4);
            blk.mark_obb(&obb, false);
            assert_eq!(blk.marked(), 0);
        }
    }

    #[test]
    fn mark_obb_if_marks_only_the_kept_cells_inside() {
        let region =
            Aabb::from_corners(Vec3::new(-0.02, -0.02, -0.02), Vec3::new(0.02, 0.02, 0.02));
        let mut s = std::vec![Cell::EMPTY; 10_000];
        let mut blk = VoxelBlock::new(&mut s, &region, 0.0025).unwrap();
        // Occupied voxels on the plane z = 0 (lattice index 0 along z).
        for i in -8..8 {
            for j in -8..8 {
                blk.merge_voxel([i, j, 0], 2.0);
            }
        }
        let b = Obb::from_aabb(&Aabb::from_corners(
            Vec3::new(-0.01, -0.01, -0.005),
            Vec3::new(0.01, 0.01, 0.005),
        ));
        blk.mark_obb_if(&b, true, |c| c.l != UNKNOWN && c.l > 0);
        // The box's centres on that plane: 8 × 8 (z = 1.25 mm is inside).
        assert_eq!(blk.marked(), 64);
        assert!(blk.marked_logodds().all(|l| l.is_some_and(|l| l > 1.9)));
        // Unkept cells are left as they were, marked or not.
        blk.mark_obb(&b, true);
        let all = blk.marked();
        assert!(all > 64);
        blk.mark_obb_if(&b, false, |c| c.l == UNKNOWN);
        assert_eq!(blk.marked(), 64);
    }

    #[test]
    fn merge_voxel_matches_merge_region() {
        let region = Aabb::from_corners(
            Vec3::new(-0.0195, 0.0105, -0.0095),
            Vec3::new(0.0395, 0.0595, 0.0295),
        );
        for cv in [1, 2, 4] {
            let mut s1 = std::vec![Cell::EMPTY; 20_000];
            let mut s2 = std::vec![Cell::EMPTY; 20_000];
            let mut a = VoxelBlock::with_min_cell(&mut s1, &region, 0.0025, cv).unwrap();
            let mut b = VoxelBlock::with_min_cell(&mut s2, &region, 0.0025, cv).unwrap();
            let mut r = crate::rng::Prng::new(cv as u64);
            for _ in 0..500 {
                let ix = [
                    -10 + r.below(30) as i64,
                    3 + r.below(22) as i64,
                    -5 + r.below(18) as i64,
                ];
                let l = r.uniform(-2.0, 3.0);
                a.merge_voxel(ix, l);
                let min = Vec3::new(ix[0] as f32, ix[1] as f32, ix[2] as f32) * 0.0025;
                b.merge_region(&min, 0.0025, l);
            }
            assert_eq!(a.cells(), b.cells(), "cell voxels {cv}");
        }
    }

    #[test]
    fn coarse_cells_with_few_known_voxels_stay_unknown() {
        let mut s = std::vec![Cell::EMPTY; 1000];
        let region = Aabb::from_corners(
            Vec3::new(0.0005, 0.0005, 0.0005),
            Vec3::new(0.0395, 0.0395, 0.0395),
        );
        // 1 cm map voxels, 2 cm cells: 2 × 2 × 2 cells of 8 voxels.
        let mut b = VoxelBlock::with_min_cell(&mut s, &region, 0.01, 2).unwrap();
        assert_eq!((b.dims(), b.cell_voxels()), ([2, 2, 2], 2));
        let free = -2.0;
        // Cell (0,0,0): one free voxel of 8 → unknown after settling.
        b.merge_region(&Vec3::zeros(), 0.01, free);
        // Cell (1,0,0): a free 2 cm leaf covering it → free.
        b.merge_region(&Vec3::new(0.02, 0.0, 0.0), 0.02, free);
        // Cell (0,1,0): five free voxels and one occupied → occupied.
        for i in 0..5 {
            let (x, y, z) = (i % 2, 2 + (i / 2) % 2, i / 4);
            b.merge_region(
                &Vec3::new(x as f32 * 0.01, y as f32 * 0.01, z as f32 * 0.01),
                0.01,
                free,
            );
        }
        b.merge_region(&Vec3::new(0.01, 0.03, 0.01), 0.01, 1.0);
        // A 4 cm leaf over everything would make every cell fully known.
        b.settle(0.0);
        let l = |i, j, k| b.cells()[b.index(i, j, k).unwrap()].logodds();
        assert_eq!(l(0, 0, 0), None);
        assert!((l(1, 0, 0).unwrap() - free).abs() < 1e-3);
        assert!(l(0, 1, 0).unwrap() > 0.0);
        assert_eq!(l(1, 1, 1), None);
        assert!(b.cells().iter().all(|c| c.mark >> 2 == 0));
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
        let vis = b.visible_gain(&cam, &pose, &t, 0.0, &mut zbuf(&cam));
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
        let vis = b.visible_gain(&cam, &pose, &t, 0.0, &mut zbuf(&cam));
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
        let vis = b.visible_gain(&cam, &pose, &t, 0.0, &mut zbuf(&cam));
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
        assert_eq!(
            b.visible_gain(&cam, &pose, &t, 0.0, &mut zbuf(&cam))
                .visible,
            0
        );
    }
}
