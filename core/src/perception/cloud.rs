//! The object cloud Γ and the paper's merge `Γ_t = Γ_{t−1} ⊎ segmented(γ)`
//! (Section III, Eq. 1; Algorithm 1).
//!
//! ⊎ is a union on a voxel grid: space is cut into cubes of side `voxel` (1.5 mm
//! by default, the downsampling of Kopicki et al.), and each occupied cube keeps
//! one representative point, the running mean of every point that fell in it.
//! Overlapping views therefore do not duplicate the surface. Each point also
//! remembers which views saw it (a 64-bit view mask) and the mean unit
//! direction from the point toward those cameras, so normals can later be
//! oriented out of the object.
//!
//! Storage is caller-owned: a slice of [`CloudPoint`] (the capacity N) and an
//! open-addressing hash table of `u32` slots (a power of two, at least N; 2N
//! keeps probes short) from voxel key to point. When the cloud is full, points
//! that would open a new voxel are dropped and counted — [`CloudError::Full`] —
//! while points falling in existing voxels still refine them; the cloud stays
//! valid and usable.

use super::backproject::{Scan, is_valid};
use super::segment::Label;
use crate::math::{Aabb, Vec3, is_finite3};
use crate::snapshot::{Reader, SnapshotError, Writer};

const EMPTY_SLOT: u32 = u32::MAX;
/// Voxel coordinates are biased by this and packed in 21 bits per axis.
const KEY_BIAS: i64 = 1 << 20;

/// Identifier of a view (a pose of the candidate set Ξ or any capture). Views
/// 0–63 are tracked individually in [`ViewSet`]; larger ids share bit 63.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct ViewId(pub u16);

/// A set of views, one bit per [`ViewId`] (ids ≥ 63 share the last bit).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
pub struct ViewSet(pub u64);

impl ViewSet {
    /// The bit of `v`.
    pub fn of(v: ViewId) -> ViewSet {
        ViewSet(1u64 << (v.0.min(63) as u32))
    }
    /// True when `v` is in the set.
    pub fn contains(&self, v: ViewId) -> bool {
        self.0 & ViewSet::of(v).0 != 0
    }
    /// Number of distinct view bits set.
    pub fn count(&self) -> u32 {
        self.0.count_ones()
    }
}

/// One point of Γ: the representative of one voxel.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CloudPoint {
    /// Running mean of the points merged into this voxel (world frame, m).
    pub p: Vec3,
    /// Sum of unit vectors from each merged point toward its camera.
    pub toward_camera: Vec3,
    /// Points merged into this voxel.
    pub count: u32,
    /// Views that contributed.
    pub views: ViewSet,
    /// Packed voxel key.
    pub key: u64,
}

impl CloudPoint {
    /// An unused slot.
    pub const EMPTY: CloudPoint = CloudPoint {
        p: Vec3::new(0.0, 0.0, 0.0),
        toward_camera: Vec3::new(0.0, 0.0, 0.0),
        count: 0,
        views: ViewSet(0),
        key: 0,
    };

    /// Mean unit direction from the point toward the cameras that saw it (the
    /// side the surface normal should face); +z if undefined.
    pub fn view_direction(&self) -> Vec3 {
        let l = self.toward_camera.norm();
        if l > 1e-9 {
            self.toward_camera / l
        } else {
            Vec3::z()
        }
    }
}

impl Default for CloudPoint {
    fn default() -> Self {
        CloudPoint::EMPTY
    }
}

/// Errors of the object cloud.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CloudError {
    /// The voxel size is not finite and positive.
    BadVoxelSize,
    /// The hash table's length is not a power of two at least the capacity.
    BadTable {
        /// Table length given.
        len: usize,
        /// Point capacity.
        capacity: usize,
    },
    /// The label slice does not cover the scan.
    LabelsMismatch,
    /// A point is not finite or lies too far from the origin to key.
    BadPoint,
    /// Capacity reached: `dropped` points of this call opened no voxel.
    Full {
        /// Points dropped by this call.
        dropped: u32,
    },
}

impl core::fmt::Display for CloudError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CloudError::BadVoxelSize => f.write_str("voxel size must be finite and positive"),
            CloudError::BadTable { len, capacity } => write!(
                f,
                "hash table of {len} slots must be a power of two ≥ capacity {capacity}"
            ),
            CloudError::LabelsMismatch => f.write_str("labels do not cover the scan"),
            CloudError::BadPoint => f.write_str("point is not finite or out of range"),
            CloudError::Full { dropped } => {
                write!(f, "object cloud is full; {dropped} points dropped")
            }
        }
    }
}

impl core::error::Error for CloudError {}

/// What one merge did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MergeReport {
    /// Points offered.
    pub offered: u32,
    /// Points that opened a new voxel.
    pub added: u32,
    /// Points averaged into an existing voxel.
    pub merged: u32,
    /// Points dropped because the cloud was full.
    pub dropped: u32,
}

/// How a single insertion ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Inserted {
    /// A new voxel was opened at this index.
    New(u32),
    /// Averaged into the existing voxel at this index.
    Merged(u32),
}

/// The object cloud Γ over caller-owned storage.
#[derive(Debug)]
pub struct ObjectCloud<'a> {
    points: &'a mut [CloudPoint],
    table: &'a mut [u32],
    len: usize,
    voxel: f32,
    inv_voxel: f32,
    dropped: u64,
    bounds: Aabb,
    fold: u8,
}

impl<'a> ObjectCloud<'a> {
    /// Default voxel size of ⊎ (m).
    pub const DEFAULT_VOXEL: f32 = 0.0015;

    /// An empty cloud with capacity `points.len()` and voxel side `voxel` (m).
    /// `table.len()` must be a power of two ≥ `points.len()` (2× recommended).
    pub fn new(
        points: &'a mut [CloudPoint],
        table: &'a mut [u32],
        voxel: f32,
    ) -> Result<Self, CloudError> {
        if !(voxel.is_finite() && voxel > 1e-6) {
            return Err(CloudError::BadVoxelSize);
        }
        if !table.len().is_power_of_two() || table.len() < points.len() || table.len() > 1 << 31 {
            return Err(CloudError::BadTable {
                len: table.len(),
                capacity: points.len(),
            });
        }
        table.fill(EMPTY_SLOT);
        Ok(ObjectCloud {
            points,
            table,
            len: 0,
            voxel,
            inv_voxel: 1.0 / voxel,
            dropped: 0,
            bounds: Aabb::EMPTY,
            fold: 0,
        })
    }

    /// Most voxel steps along a point's ray that ⊎ looks for a voxel to fold
    /// it into before opening a new one (0, the default, folds nothing).
    ///
    /// Depth noise scatters one view's surface along the camera rays over
    /// several voxels (σz ≈ 1.2 mm against 1.5 mm voxels), so plain ⊎ grows a
    /// skin two to four voxels thick. With folding, a point whose own voxel
    /// is empty is averaged into the nearest voxel at ±1, ±2, … ±`steps`
    /// voxel lengths along its ray, if that voxel was seen from the same
    /// side (the mean direction toward its cameras within 60° of this
    /// point's). The opposite face of a thin wall is seen from the other
    /// side and is never folded in.
    pub fn set_fold(&mut self, steps: u8) {
        self.fold = steps;
    }

    /// The fold reach set by [`ObjectCloud::set_fold`].
    pub fn fold(&self) -> u8 {
        self.fold
    }

    /// The voxel that a point at `p`, seen along unit `dir` toward its
    /// camera, folds into (see [`ObjectCloud::set_fold`]).
    fn fold_target(&self, p: &Vec3, dir: &Vec3) -> Option<u32> {
        for k in 1..=self.fold {
            for sign in [1.0f32, -1.0] {
                let q = p + dir * (sign * k as f32 * self.voxel);
                let Some(e) = self.voxel_key(&q).and_then(|key| self.find_key(key)) else {
                    continue;
                };
                // Seen from within 60° of this point's camera direction.
                let seen = self.points[e as usize].toward_camera;
                if seen.dot(dir) >= 0.5 * seen.norm() {
                    return Some(e);
                }
            }
        }
        None
    }

    fn merge_into(&mut self, e: u32, p: &Vec3, dir: &Vec3, view: ViewId) {
        let cp = &mut self.points[e as usize];
        cp.count = cp.count.saturating_add(1);
        let w = 1.0 / cp.count as f32;
        cp.p += (p - cp.p) * w;
        cp.toward_camera += dir;
        cp.views.0 |= ViewSet::of(view).0;
    }

    /// Number of points (occupied voxels).
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the cloud holds no point.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Most points the cloud can hold.
    pub fn capacity(&self) -> usize {
        self.points.len()
    }

    /// Slots of the hash table.
    pub fn table_len(&self) -> usize {
        self.table.len()
    }

    /// True when no new voxel can be opened.
    pub fn is_full(&self) -> bool {
        self.len >= self.points.len()
    }

    /// Voxel side (m).
    pub fn voxel_size(&self) -> f32 {
        self.voxel
    }

    /// Points dropped for lack of capacity since creation or the last clear.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// The points, in insertion order.
    pub fn points(&self) -> &[CloudPoint] {
        &self.points[..self.len]
    }

    /// Bounding box of the points (the paper's bmin(Γ), bmax(Γ)); empty when
    /// the cloud is.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Writes the cloud into a checkpoint: voxel size, the points, the hash
    /// table and the counters, so [`ObjectCloud::restore`] rebuilds it bit
    /// for bit.
    pub fn save(&self, w: &mut Writer<'_>) -> Result<(), SnapshotError> {
        w.put(&self.voxel)?;
        w.put(&self.dropped)?;
        w.put(&self.bounds.min)?;
        w.put(&self.bounds.max)?;
        w.put_len(self.len)?;
        for p in self.points() {
            w.put(p)?;
        }
        w.put_len(self.table.len())?;
        for &t in self.table.iter() {
            w.put_u32(t)?;
        }
        Ok(())
    }

    /// Reads back what [`ObjectCloud::save`] wrote; the snapshot must have
    /// this cloud's voxel size, table length and fit its capacity
    /// ([`SnapshotError::Mismatch`] otherwise). On `Err` the cloud is emptied.
    pub fn restore(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        let res = self.try_restore(r);
        if res.is_err() {
            self.clear();
        }
        res
    }

    fn try_restore(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        let voxel: f32 = r.take()?;
        if voxel.to_bits() != self.voxel.to_bits() {
            return Err(SnapshotError::Mismatch);
        }
        let dropped: u64 = r.take()?;
        let min: Vec3 = r.take()?;
        let max: Vec3 = r.take()?;
        let len = r.take_len(self.points.len())?;
        for slot in self.points[..len].iter_mut() {
            *slot = r.take()?;
        }
        let tlen = r.take_len(self.table.len())?;
        if tlen != self.table.len() {
            return Err(SnapshotError::Mismatch);
        }
        let bytes = r.take_bytes(tlen * 4)?;
        for (t, b) in self.table.iter_mut().zip(bytes.chunks_exact(4)) {
            let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            // A slot names a point or is empty; nothing else may enter.
            if v != EMPTY_SLOT && v as usize >= len {
                return Err(SnapshotError::Malformed);
            }
            *t = v;
        }
        self.len = len;
        self.dropped = dropped;
        self.bounds = Aabb { min, max };
        Ok(())
    }

    /// Empties the cloud, keeping its storage and voxel size.
    pub fn clear(&mut self) {
        self.table.fill(EMPTY_SLOT);
        self.len = 0;
        self.dropped = 0;
        self.bounds = Aabb::EMPTY;
    }

    /// Packed key of the voxel containing `p`, `None` if not finite or beyond
    /// ±2²⁰ voxels from the origin.
    pub fn voxel_key(&self, p: &Vec3) -> Option<u64> {
        if !is_finite3(p) {
            return None;
        }
        let mut key = 0u64;
        for c in [p.x, p.y, p.z] {
            let i = libm::floorf(c * self.inv_voxel);
            if !(i >= -(KEY_BIAS as f32) && i < KEY_BIAS as f32) {
                return None;
            }
            key = (key << 21) | ((i as i64 + KEY_BIAS) as u64 & 0x1F_FFFF);
        }
        Some(key)
    }

    #[inline(always)]
    fn slot_of(&self, key: u64) -> usize {
        let h = key.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        (h >> 32) as usize & (self.table.len() - 1)
    }

    /// Index of the point in the voxel with this key, if any.
    pub fn find_key(&self, key: u64) -> Option<u32> {
        if self.table.is_empty() {
            return None;
        }
        let mask = self.table.len() - 1;
        let mut s = self.slot_of(key);
        for _ in 0..self.table.len() {
            let e = self.table[s];
            if e == EMPTY_SLOT {
                return None;
            }
            if self.points[e as usize].key == key {
                return Some(e);
            }
            s = (s + 1) & mask;
        }
        None
    }

    /// Index of the point in the voxel containing `p`, if any.
    pub fn find(&self, p: &Vec3) -> Option<u32> {
        self.find_key(self.voxel_key(p)?)
    }

    /// Merges one point seen from camera centre `eye` in view `view`.
    pub fn insert(&mut self, p: &Vec3, eye: &Vec3, view: ViewId) -> Result<Inserted, CloudError> {
        let key = self.voxel_key(p).ok_or(CloudError::BadPoint)?;
        let mut dir = eye - p;
        let dl = dir.norm();
        if !(dl.is_finite()) {
            return Err(CloudError::BadPoint);
        }
        if dl > 1e-9 {
            dir /= dl;
        }
        if self.table.is_empty() {
            self.dropped += 1;
            return Err(CloudError::Full { dropped: 1 });
        }
        let mask = self.table.len() - 1;
        let mut s = self.slot_of(key);
        for _ in 0..self.table.len() {
            let e = self.table[s];
            if e == EMPTY_SLOT {
                if self.fold > 0
                    && dl > 1e-9
                    && let Some(f) = self.fold_target(p, &dir)
                {
                    self.merge_into(f, p, &dir, view);
                    // A folded mean may leave its voxel; bbox(Γ) follows it.
                    let q = self.points[f as usize].p;
                    self.bounds.extend(&q);
                    return Ok(Inserted::Merged(f));
                }
                if self.len >= self.points.len() {
                    self.dropped += 1;
                    return Err(CloudError::Full { dropped: 1 });
                }
                let idx = self.len as u32;
                self.points[self.len] = CloudPoint {
                    p: *p,
                    toward_camera: dir,
                    count: 1,
                    views: ViewSet::of(view),
                    key,
                };
                self.table[s] = idx;
                self.len += 1;
                self.bounds.extend(p);
                return Ok(Inserted::New(idx));
            }
            if self.points[e as usize].key == key {
                self.merge_into(e, p, &dir, view);
                return Ok(Inserted::Merged(e));
            }
            s = (s + 1) & mask;
        }
        // Unreachable while table.len() ≥ capacity, but never panic.
        self.dropped += 1;
        Err(CloudError::Full { dropped: 1 })
    }

    /// `Γ ← Γ ⊎ segmented(γ)`: merges every [`Label::Object`] slot of `scan`.
    /// When capacity runs out the remaining points still refine existing voxels;
    /// the call then returns [`CloudError::Full`] with this call's drop count.
    pub fn merge_scan(
        &mut self,
        scan: &Scan<'_>,
        labels: &[Label],
        view: ViewId,
    ) -> Result<MergeReport, CloudError> {
        if labels.len() < scan.len() {
            return Err(CloudError::LabelsMismatch);
        }
        let eye = scan.eye();
        if !is_finite3(&eye) {
            return Err(CloudError::BadPoint);
        }
        let mut rep = MergeReport::default();
        for (p, l) in scan.points().iter().zip(labels) {
            if *l != Label::Object || !is_valid(p) {
                continue;
            }
            rep.offered += 1;
            match self.insert(p, &eye, view) {
                Ok(Inserted::New(_)) => rep.added += 1,
                Ok(Inserted::Merged(_)) => rep.merged += 1,
                Err(CloudError::Full { .. }) => rep.dropped += 1,
                Err(_) => {}
            }
        }
        if rep.dropped > 0 {
            return Err(CloudError::Full {
                dropped: rep.dropped,
            });
        }
        Ok(rep)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec;

    #[test]
    fn points_in_one_voxel_merge_to_their_mean() {
        let mut pts = vec![CloudPoint::EMPTY; 8];
        let mut tab = vec![0u32; 16];
        let mut c = ObjectCloud::new(&mut pts, &mut tab, 0.01).unwrap();
        let eye = Vec3::new(0.0, 0.0, 1.0);
        assert_eq!(
            c.insert(&Vec3::new(0.001, 0.002, 0.003), &eye, ViewId(0)),
            Ok(Inserted::New(0))
        );
        assert_eq!(
            c.insert(&Vec3::new(0.009, 0.004, 0.005), &eye, ViewId(3)),
            Ok(Inserted::Merged(0))
        );
        assert_eq!(
            c.insert(&Vec3::new(0.011, 0.004, 0.005), &eye, ViewId(3)),
            Ok(Inserted::New(1))
        );
        assert_eq!(c.len(), 2);
        let p = c.points()[0];
        assert!((p.p - Vec3::new(0.005, 0.003, 0.004)).norm() < 1e-6);
        assert_eq!(p.count, 2);
        assert!(p.views.contains(ViewId(0)) && p.views.contains(ViewId(3)));
        assert!(!p.views.contains(ViewId(1)));
        assert!(p.view_direction().z > 0.99);
        // Negative coordinates key to their own voxels (floor, not truncation).
        assert!(matches!(
            c.insert(&Vec3::new(-0.001, 0.002, 0.003), &eye, ViewId(0)),
            Ok(Inserted::New(2))
        ));
        assert_eq!(c.find(&Vec3::new(0.0005, 0.0005, 0.0005)), Some(0));
        assert_eq!(c.find(&Vec3::new(-0.0005, 0.0005, 0.0005)), Some(2));
    }

    #[test]
    fn full_cloud_counts_drops_and_keeps_merging_existing_voxels() {
        let mut pts = vec![CloudPoint::EMPTY; 3];
        let mut tab = vec![0u32; 4];
        let mut c = ObjectCloud::new(&mut pts, &mut tab, 0.01).unwrap();
        let eye = Vec3::new(0.0, 0.0, 1.0);
        for i in 0..3 {
            c.insert(&Vec3::new(0.015 * i as f32, 0.0, 0.0), &eye, ViewId(0))
                .unwrap();
        }
        assert!(c.is_full());
        assert_eq!(
            c.insert(&Vec3::new(0.5, 0.0, 0.0), &eye, ViewId(0)),
            Err(CloudError::Full { dropped: 1 })
        );
        assert_eq!(c.dropped(), 1);
        // Existing voxels still accept points.
        assert_eq!(
            c.insert(&Vec3::new(0.016, 0.0, 0.0), &eye, ViewId(1)),
            Ok(Inserted::Merged(1))
        );
        assert_eq!(c.len(), 3);
        assert_eq!(c.points()[1].count, 2);
        assert!(c.find(&Vec3::new(0.5, 0.0, 0.0)).is_none());
        c.clear();
        assert!(c.is_empty() && c.dropped() == 0);
        assert!(c.insert(&Vec3::new(0.5, 0.0, 0.0), &eye, ViewId(0)).is_ok());
    }

    #[test]
    fn bad_construction_and_points_are_rejected() {
        let mut pts = vec![CloudPoint::EMPTY; 8];
        let mut tab = vec![0u32; 12];
        assert_eq!(
            ObjectCloud::new(&mut pts, &mut tab, 0.01).unwrap_err(),
            CloudError::BadTable {
                len: 12,
                capacity: 8
            }
        );
        let mut tab = vec![0u32; 4];
        assert!(ObjectCloud::new(&mut pts, &mut tab, 0.01).is_err());
        let mut tab = vec![0u32; 16];
        assert_eq!(
            ObjectCloud::new(&mut pts, &mut tab, f32::NAN).unwrap_err(),
            CloudError::BadVoxelSize
        );
        let mut c = ObjectCloud::new(&mut pts, &mut tab, 0.01).unwrap();
        let eye = Vec3::zeros();
        assert_eq!(
            c.insert(&Vec3::new(f32::NAN, 0.0, 0.0), &eye, ViewId(0)),
            Err(CloudError::BadPoint)
        );
        assert_eq!(
            c.insert(&Vec3::new(1.0e5, 0.0, 0.0), &eye, ViewId(0)),
            Err(CloudError::BadPoint)
        );
        assert_eq!(
            c.insert(
                &Vec3::zeros(),
                &Vec3::new(f32::INFINITY, 0.0, 0.0),
                ViewId(0)
            ),
            Err(CloudError::BadPoint)
        );
        assert!(c.is_empty());
    }

    #[test]
    fn fold_averages_a_point_into_the_voxel_along_its_ray_seen_from_its_side() {
        let eye = Vec3::new(0.0051, 0.0052, 1.0);
        let below = Vec3::new(0.0051, 0.0052, -1.0);
        let first = Vec3::new(0.005, 0.005, 0.005);
        // 1.2 voxels further from the camera, straight down its ray.
        let deeper = Vec3::new(0.005, 0.005, -0.007);
        let mut pts = vec![CloudPoint::EMPTY; 8];
        let mut tab = vec![0u32; 16];
        let mut c = ObjectCloud::new(&mut pts, &mut tab, 0.01).unwrap();
        assert_eq!(c.fold(), 0);
        c.insert(&first, &eye, ViewId(0)).unwrap();
        // Without folding the deeper point opens its own voxel.
        assert_eq!(c.insert(&deeper, &eye, ViewId(1)), Ok(Inserted::New(1)));
        c.clear();
        c.set_fold(1);
        assert_eq!(c.fold(), 1);
        c.insert(&first, &eye, ViewId(0)).unwrap();
        assert_eq!(c.insert(&deeper, &eye, ViewId(1)), Ok(Inserted::Merged(0)));
        assert_eq!(c.len(), 1);
        let p = c.points()[0];
        assert_eq!(p.count, 2);
        assert!((p.p - (first + deeper) * 0.5).norm() < 1e-6);
        assert!(p.views.contains(ViewId(1)));
        // The folded mean left its voxel; bbox(Γ) covers it.
        assert!(c.bounds().min.z <= p.p.z);
        // A point seen from below (the other face of a thin wall) is not
        // folded into a voxel seen from above.
        assert!(matches!(
            c.insert(&deeper, &below, ViewId(2)),
            Ok(Inserted::New(_))
        ));
        assert_eq!(c.len(), 2);
        // Nor is a point beyond the reach: 2.5 voxels up the ray.
        let far = Vec3::new(0.005, 0.005, 0.03);
        assert!(matches!(
            c.insert(&far, &eye, ViewId(3)),
            Ok(Inserted::New(_))
        ));
        c.clear();
        c.set_fold(3);
        c.insert(&first, &eye, ViewId(0)).unwrap();
        assert_eq!(c.insert(&far, &eye, ViewId(3)), Ok(Inserted::Merged(0)));
        // A full cloud still folds what it can and drops only the rest.
        let mut pts = vec![CloudPoint::EMPTY; 1];
        let mut tab = vec![0u32; 2];
        let mut c = ObjectCloud::new(&mut pts, &mut tab, 0.01).unwrap();
        c.set_fold(1);
        c.insert(&first, &eye, ViewId(0)).unwrap();
        assert!(c.is_full());
        assert_eq!(c.insert(&deeper, &eye, ViewId(1)), Ok(Inserted::Merged(0)));
        assert_eq!(
            c.insert(&far, &eye, ViewId(1)),
            Err(CloudError::Full { dropped: 1 })
        );
    }

    #[test]
    fn fold_thins_a_noisy_plane_without_moving_it() {
        // A 6 cm square of the plane z = 0 seen from 0.5 m above through a
        // pixel grid, depth noise σ = 1.2 mm along each ray (the Carmine's
        // σz at that range), 1.5 mm voxels: plain ⊎ grows a skin three voxels
        // thick, and folding two steps along the rays thins it to about one
        // while the points stay on the plane.
        let eye = Vec3::new(0.0, 0.0, 0.5);
        let run = |fold: u8| {
            let mut rng = crate::rng::Prng::new(7);
            let mut pts = vec![CloudPoint::EMPTY; 8192];
            let mut tab = vec![0u32; 16384];
            let mut c = ObjectCloud::new(&mut pts, &mut tab, 0.0015).unwrap();
            c.set_fold(fold);
            for view in 0..4u16 {
                for i in 0..60 {
                    for j in 0..60 {
                        let q = Vec3::new(-0.03 + 0.001 * i as f32, -0.03 + 0.001 * j as f32, 0.0);
                        let ray = (q - eye).normalize();
                        let p = q + ray * rng.gaussian(0.0, 0.0012);
                        c.insert(&p, &eye, ViewId(view)).unwrap();
                    }
                }
            }
            let n = c.len();
            let mean_abs_z = c.points().iter().map(|p| libm::fabsf(p.p.z)).sum::<f32>() / n as f32;
            (n, mean_abs_z)
        };
        let (plain, plain_z) = run(0);
        let (folded, folded_z) = run(2);
        // About 3 600 voxels make one layer of the square.
        // One layer of the square is 40 × 40 = 1 600 voxels.
        assert!(plain > 4000, "plain ⊎ gave {plain} voxels");
        assert!(folded < 2500, "folded gave {folded} voxels");
        // Folded voxels average more points, so they sit nearer the plane.
        assert!(folded_z < 0.8 * plain_z, "|z| {folded_z} against {plain_z}");
    }

    #[test]
    fn view_ids_beyond_63_share_the_last_bit() {
        assert_eq!(ViewSet::of(ViewId(63)), ViewSet::of(ViewId(200)));
        assert_ne!(ViewSet::of(ViewId(62)), ViewSet::of(ViewId(63)));
    }
}
