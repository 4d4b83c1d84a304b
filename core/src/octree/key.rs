//! Voxel keys and the mapping between metric coordinates and keys.
//!
//! A key names one voxel of the finest level by three 16-bit integers. The
//! mapping is OctoMap's `coordToKey`, computed in `f64` exactly as OctoMap
//! computes it, so that a key from gazegrasp and a key from OctoMap name the same
//! voxel at the same resolution:
//!
//! `key = floor(coord · (1/res)) + 32768`, valid when it lies in `0..65536`,
//!
//! where `1/res` is itself rounded to `f64` once (OctoMap's
//! `resolution_factor`). The centre of voxel `k` is `(k − 32768 + 0.5) · res`.
//! A node at depth `d` (0 = root, 16 = voxel) covers `2^(16−d)` voxels per axis;
//! gazegrasp names it by the key of its minimum corner (low `16 − d` bits zero).
//! OctoMap names inner nodes by a "centred" key instead; [`Key::octomap_at_depth`]
//! converts.

use crate::math::Vec3;

/// Number of levels below the root (OctoMap's `tree_depth`).
pub const TREE_DEPTH: u8 = 16;
/// OctoMap's `tree_max_val`: the key of the voxel whose minimum corner is 0.
pub const KEY_OFFSET: i32 = 32_768;

/// Key of one finest-level voxel (or, with low bits zero, of a node's minimum
/// corner). Component order x, y, z.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Key(pub [u16; 3]);

impl Key {
    /// A key from its three components.
    pub const fn new(x: u16, y: u16, z: u16) -> Key {
        Key([x, y, z])
    }

    /// The key of the minimum corner of the depth-`depth` node that contains
    /// this voxel (depth 16 returns the key unchanged).
    pub fn at_depth(self, depth: u8) -> Key {
        let shift = u32::from(TREE_DEPTH - depth.min(TREE_DEPTH));
        let mask = if shift >= 16 { 0 } else { u16::MAX << shift };
        Key([self.0[0] & mask, self.0[1] & mask, self.0[2] & mask])
    }

    /// OctoMap's key for the depth-`depth` node containing this voxel
    /// (`adjustKeyAtDepth`: minimum corner plus half the node size in voxels).
    pub fn octomap_at_depth(self, depth: u8) -> Key {
        let d = depth.min(TREE_DEPTH);
        if d == TREE_DEPTH {
            return self;
        }
        let half = 1u16 << (TREE_DEPTH - d - 1);
        let m = self.at_depth(d);
        Key([m.0[0] | half, m.0[1] | half, m.0[2] | half])
    }

    /// Index (0..8) of the child of a depth-`depth` node (depth < 16) that
    /// contains this key: bit 0 from x, bit 1 from y, bit 2 from z (OctoMap's
    /// `computeChildIdx`).
    #[inline]
    pub fn child_index(self, depth: u8) -> usize {
        let bit = 15u32.saturating_sub(u32::from(depth));
        (((self.0[0] >> bit) & 1)
            | (((self.0[1] >> bit) & 1) << 1)
            | (((self.0[2] >> bit) & 1) << 2)) as usize
    }

    /// The minimum-corner key of child `j` of the depth-`depth` node whose
    /// minimum corner is `self`.
    #[inline]
    pub fn child(self, j: usize, depth: u8) -> Key {
        let half = 1u16 << 15u32.saturating_sub(u32::from(depth));
        let k = self.0;
        Key([
            k[0] | if j & 1 != 0 { half } else { 0 },
            k[1] | if j & 2 != 0 { half } else { 0 },
            k[2] | if j & 4 != 0 { half } else { 0 },
        ])
    }
}

/// Voxels per axis covered by a node at `depth` (1 at depth 16).
#[inline]
pub fn cells_per_axis(depth: u8) -> u32 {
    1u32 << (TREE_DEPTH - depth.min(TREE_DEPTH))
}

/// Errors in the grid definition.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridError {
    /// The resolution is not finite and positive (or is absurdly small).
    BadResolution,
}

impl core::fmt::Display for GridError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            GridError::BadResolution => {
                f.write_str("octree resolution must be finite and > 1e-9 m")
            }
        }
    }
}

impl core::error::Error for GridError {}

/// The metric grid of an octree: resolution and its reciprocal, both `f64` as
/// in OctoMap.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    res: f64,
    inv: f64,
}

impl Grid {
    /// A grid with voxels of `resolution` metres.
    pub fn new(resolution: f64) -> Result<Grid, GridError> {
        if !(resolution.is_finite() && resolution > 1e-9) {
            return Err(GridError::BadResolution);
        }
        Ok(Grid {
            res: resolution,
            inv: 1.0 / resolution,
        })
    }

    /// Voxel edge length in metres.
    #[inline]
    pub fn resolution(&self) -> f64 {
        self.res
    }

    /// OctoMap's `resolution_factor`, `1 / res` rounded to `f64`.
    #[inline]
    pub fn resolution_factor(&self) -> f64 {
        self.inv
    }

    /// Edge length in metres of a node at `depth`.
    pub fn node_size(&self, depth: u8) -> f64 {
        self.res * f64::from(cells_per_axis(depth))
    }

    /// One coordinate to its key component (`coordToKeyChecked`): `None` when
    /// the coordinate is not finite or falls outside the addressable range.
    #[inline]
    pub fn coord_to_key(&self, coord: f64) -> Option<u16> {
        let s = self.inv * coord;
        // floor(s) is in [-32768, 32768) exactly when s is; this also rejects
        // NaN / inf / huge values (where OctoMap's int cast would be UB).
        if !(s >= -(KEY_OFFSET as f64)) || !(s < KEY_OFFSET as f64) {
            return None;
        }
        // floor without libm: truncate, then step down for negative fractions.
        let t = s as i32;
        let f = if f64::from(t) > s { t - 1 } else { t };
        Some((f + KEY_OFFSET) as u16)
    }

    /// A point to its key, each coordinate widened from `f32` to `f64` as OctoMap
    /// does for its `point3d`. `None` when any coordinate is out of range or
    /// not finite.
    #[inline]
    pub fn point_to_key(&self, p: &Vec3) -> Option<Key> {
        Some(Key([
            self.coord_to_key(f64::from(p.x))?,
            self.coord_to_key(f64::from(p.y))?,
            self.coord_to_key(f64::from(p.z))?,
        ]))
    }

    /// Centre coordinate of key component `k` (`keyToCoord`).
    #[inline]
    pub fn key_to_coord(&self, k: u16) -> f64 {
        (f64::from(i32::from(k) - KEY_OFFSET) + 0.5) * self.res
    }

    /// Minimum-corner coordinate of key component `k`.
    #[inline]
    pub fn key_to_min_coord(&self, k: u16) -> f64 {
        f64::from(i32::from(k) - KEY_OFFSET) * self.res
    }

    /// Centre of a voxel as an `f32` point (OctoMap's `keyToCoord(OcTreeKey)`).
    pub fn key_to_point(&self, key: Key) -> Vec3 {
        Vec3::new(
            self.key_to_coord(key.0[0]) as f32,
            self.key_to_coord(key.0[1]) as f32,
            self.key_to_coord(key.0[2]) as f32,
        )
    }

    /// Centre of the depth-`depth` node whose minimum-corner key is `key`.
    pub fn node_center(&self, key: Key, depth: u8) -> Vec3 {
        let k = key.at_depth(depth);
        let h = 0.5 * self.node_size(depth);
        Vec3::new(
            (self.key_to_min_coord(k.0[0]) + h) as f32,
            (self.key_to_min_coord(k.0[1]) + h) as f32,
            (self.key_to_min_coord(k.0[2]) + h) as f32,
        )
    }

    /// Minimum and maximum corners (metres, `f64`) of the depth-`depth` node
    /// containing `key`.
    pub fn node_bounds(&self, key: Key, depth: u8) -> ([f64; 3], [f64; 3]) {
        let k = key.at_depth(depth);
        let s = self.node_size(depth);
        let lo = [
            self.key_to_min_coord(k.0[0]),
            self.key_to_min_coord(k.0[1]),
            self.key_to_min_coord(k.0[2]),
        ];
        (lo, [lo[0] + s, lo[1] + s, lo[2] + s])
    }

    /// Keys of the voxels containing the corners of an axis-aligned box,
    /// clamped to the addressable range; `None` when the box is empty, not
    /// finite or lies wholly outside the range.
    pub fn box_keys(&self, min: &Vec3, max: &Vec3) -> Option<(Key, Key)> {
        let mut lo = [0u16; 3];
        let mut hi = [0u16; 3];
        for i in 0..3 {
            let a = f64::from(min[i]);
            let b = f64::from(max[i]);
            if !(a <= b) {
                return None;
            }
            let sa = libm::floor(self.inv * a);
            let sb = libm::floor(self.inv * b);
            let lo_lim = -(KEY_OFFSET as f64);
            let hi_lim = KEY_OFFSET as f64 - 1.0;
            if !(sb >= lo_lim) || !(sa <= hi_lim) {
                return None;
            }
            lo[i] = (sa.max(lo_lim) as i32 + KEY_OFFSET) as u16;
            hi[i] = (sb.min(hi_lim) as i32 + KEY_OFFSET) as u16;
        }
        Some((Key(lo), Key(hi)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// OctoMap's formula written out literally (double, floor, int cast, +32768).
    fn octomap_key(res: f64, c: f32) -> Option<u16> {
        let rf = 1.0 / res;
        let scaled = (rf * f64::from(c)).floor() as i64 + 32768;
        if (0..65536).contains(&scaled) {
            Some(scaled as u16)
        } else {
            None
        }
    }

    #[test]
    fn key_mapping_matches_octomap_formula_at_several_resolutions() {
        let mut rng = crate::rng::Prng::new(7);
        for &res in &[0.001, 0.0025, 0.005, 0.01, 0.02, 0.05, 0.1, 0.3] {
            let g = Grid::new(res).unwrap();
            for _ in 0..20_000 {
                let c = (rng.next_f64() * 2.0 - 1.0) * 40.0 * res * 32768.0 / 32.0;
                let c = c as f32;
                assert_eq!(
                    g.coord_to_key(f64::from(c)),
                    octomap_key(res, c),
                    "res {res} c {c}"
                );
            }
            // Exact voxel boundaries and the edges of the addressable range.
            for i in -40i32..40 {
                let c = (f64::from(i) * res) as f32;
                assert_eq!(g.coord_to_key(f64::from(c)), octomap_key(res, c));
            }
            let edge = (32768.0 * res) as f32;
            for c in [edge, -edge, edge * 0.999_999, -edge * 1.000_001, 0.0, -0.0] {
                assert_eq!(
                    g.coord_to_key(f64::from(c)),
                    octomap_key(res, c),
                    "edge {c}"
                );
            }
        }
    }

    #[test]
    fn key_to_coord_is_voxel_centre_and_round_trips() {
        let g = Grid::new(0.0025).unwrap();
        assert_eq!(g.key_to_coord(32768), 0.00125);
        assert_eq!(g.key_to_coord(32767), -0.00125);
        for k in [0u16, 1, 32767, 32768, 40000, 65535] {
            assert_eq!(g.coord_to_key(g.key_to_coord(k)), Some(k));
        }
    }

    #[test]
    fn non_finite_and_out_of_range_coordinates_have_no_key() {
        let g = Grid::new(0.01).unwrap();
        assert_eq!(g.coord_to_key(f64::NAN), None);
        assert_eq!(g.coord_to_key(f64::INFINITY), None);
        assert_eq!(g.coord_to_key(f64::NEG_INFINITY), None);
        assert_eq!(g.coord_to_key(1e300), None);
        assert_eq!(g.coord_to_key(327.68), None);
        assert_eq!(g.coord_to_key(327.67), Some(65535));
        assert_eq!(g.coord_to_key(-327.68), Some(0));
        assert_eq!(g.coord_to_key(-327.69), None);
        assert!(Grid::new(0.0).is_err());
        assert!(Grid::new(f64::NAN).is_err());
        assert!(Grid::new(-1.0).is_err());
    }

    #[test]
    fn child_indices_follow_octomap_bit_order() {
        let k = Key::new(0b1000_0000_0000_0001, 0, 0xFFFF);
        assert_eq!(k.child_index(0), 1 | 4);
        assert_eq!(k.child_index(15), 1 | 4);
        assert_eq!(k.child_index(14), 4);
        let base = Key::new(0, 0, 0);
        for j in 0..8 {
            assert_eq!(base.child(j, 0).child_index(0), j);
            assert_eq!(base.child(j, 15).child_index(15), j);
        }
        assert_eq!(Key::new(7, 9, 65535).at_depth(14), Key::new(4, 8, 65532));
        assert_eq!(
            Key::new(7, 9, 65535).octomap_at_depth(14),
            Key::new(6, 10, 65534)
        );
        assert_eq!(Key::new(7, 9, 5).at_depth(0), Key::new(0, 0, 0));
        assert_eq!(
            Key::new(7, 9, 5).octomap_at_depth(0),
            Key::new(32768, 32768, 32768)
        );
    }
}
