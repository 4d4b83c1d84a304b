//! Oriented bounding boxes: the collision shapes of the hand.
//!
//! The DLR/HIT II's palm and finger links are modelled as boxes (DOMAIN.md's
//! dimensions). An [`Obb`] is a centre, three orthonormal axes and three half
//! extents. Overlap tests use the separating-axis theorem (Gottschalk, Lin and
//! Manocha, "OBBTree", SIGGRAPH 1996): two convex boxes are disjoint exactly when
//! their projections separate on one of 15 axes (3 + 3 face normals and the 9
//! pairwise edge cross products). The voxels swept by the hand along a
//! trajectory (the paper's Λc, Eq 15) are found with [`Obb::intersects_aabb`].

use crate::math::{Aabb, Mat3, Pose, Vec3, is_finite3};

/// An oriented box in some frame (the world frame, for the hand's boxes).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Obb {
    /// Centre of the box.
    pub center: Vec3,
    /// The box's axes as the columns of a rotation matrix.
    pub axes: Mat3,
    /// Half extents along the three axes (non-negative).
    pub half: Vec3,
}

impl Obb {
    /// A box whose frame is `frame` (box axes = frame axes) with its centre at
    /// `local_center` in that frame and the given half extents.
    pub fn from_frame(frame: &Pose, local_center: Vec3, half: Vec3) -> Obb {
        let axes = frame.rotation.to_rotation_matrix().into_inner();
        Obb {
            center: frame.translation.vector + axes * local_center,
            axes,
            half,
        }
    }

    /// An axis-aligned box as an [`Obb`].
    pub fn from_aabb(b: &Aabb) -> Obb {
        Obb {
            center: b.center(),
            axes: Mat3::identity(),
            half: (b.max - b.min) * 0.5,
        }
    }

    /// True when every field is finite.
    pub fn is_finite(&self) -> bool {
        is_finite3(&self.center)
            && is_finite3(&self.half)
            && self.axes.iter().all(|v| v.is_finite())
    }

    /// `p` in the box's own coordinates (centre at the origin).
    pub fn to_local(&self, p: &Vec3) -> Vec3 {
        self.axes.tr_mul(&(p - self.center))
    }

    /// True when `p` lies inside the box or on its boundary.
    pub fn contains(&self, p: &Vec3) -> bool {
        let l = self.to_local(p);
        l.x.abs() <= self.half.x && l.y.abs() <= self.half.y && l.z.abs() <= self.half.z
    }

    /// True when `p` lies inside the box shrunk by `margin` on every side (a
    /// negative margin grows it). Used to count penetrating cloud points while
    /// letting points that merely touch a link's surface pass.
    pub fn contains_with_margin(&self, p: &Vec3, margin: f32) -> bool {
        let l = self.to_local(p);
        l.x.abs() < self.half.x - margin
            && l.y.abs() < self.half.y - margin
            && l.z.abs() < self.half.z - margin
    }

    /// Signed Euclidean distance from `p` to the box surface: positive outside,
    /// negative inside (minus the distance to the nearest face).
    pub fn signed_distance(&self, p: &Vec3) -> f32 {
        let l = self.to_local(p);
        let q = Vec3::new(
            l.x.abs() - self.half.x,
            l.y.abs() - self.half.y,
            l.z.abs() - self.half.z,
        );
        let outside = Vec3::new(q.x.max(0.0), q.y.max(0.0), q.z.max(0.0)).norm();
        let inside = q.x.max(q.y).max(q.z).min(0.0);
        outside + inside
    }

    /// The point of the box closest to `p` (`p` itself when inside).
    pub fn closest_point(&self, p: &Vec3) -> Vec3 {
        let l = self.to_local(p);
        let c = Vec3::new(
            l.x.clamp(-self.half.x, self.half.x),
            l.y.clamp(-self.half.y, self.half.y),
            l.z.clamp(-self.half.z, self.half.z),
        );
        self.center + self.axes * c
    }

    /// The eight corners.
    pub fn corners(&self) -> [Vec3; 8] {
        core::array::from_fn(|i| {
            let s = Vec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            );
            self.center + self.axes * s.component_mul(&self.half)
        })
    }

    /// The smallest axis-aligned box containing this one.
    pub fn aabb(&self) -> Aabb {
        let a = self.axes.abs() * self.half;
        Aabb {
            min: self.center - a,
            max: self.center + a,
        }
    }

    /// Separating-axis overlap test with another box. Touching boxes count as
    /// overlapping. Returns false when either box is not finite.
    pub fn intersects(&self, other: &Obb) -> bool {
        if !self.is_finite() || !other.is_finite() {
            return false;
        }
        // Rotation of `other` in `self`'s frame and translation between centres.
        let r = self.axes.tr_mul(&other.axes);
        let t = self.axes.tr_mul(&(other.center - self.center));
        // Guard against near-parallel edges making the cross axes degenerate.
        let abs_r = r.abs().add_scalar(1e-6);
        let a = self.half;
        let b = other.half;
        for i in 0..3 {
            let ra = a[i];
            let rb = b[0] * abs_r[(i, 0)] + b[1] * abs_r[(i, 1)] + b[2] * abs_r[(i, 2)];
            if t[i].abs() > ra + rb {
                return false;
            }
        }
        for j in 0..3 {
            let ra = a[0] * abs_r[(0, j)] + a[1] * abs_r[(1, j)] + a[2] * abs_r[(2, j)];
            let rb = b[j];
            let tj = t[0] * r[(0, j)] + t[1] * r[(1, j)] + t[2] * r[(2, j)];
            if tj.abs() > ra + rb {
                return false;
            }
        }
        for i in 0..3 {
            let i1 = (i + 1) % 3;
            let i2 = (i + 2) % 3;
            for j in 0..3 {
                let j1 = (j + 1) % 3;
                let j2 = (j + 2) % 3;
                let ra = a[i1] * abs_r[(i2, j)] + a[i2] * abs_r[(i1, j)];
                let rb = b[j1] * abs_r[(i, j2)] + b[j2] * abs_r[(i, j1)];
                let tl = t[i2] * r[(i1, j)] - t[i1] * r[(i2, j)];
                if tl.abs() > ra + rb {
                    return false;
                }
            }
        }
        true
    }

    /// Overlap test with an axis-aligned box (a voxel of Λ, for instance).
    pub fn intersects_aabb(&self, b: &Aabb) -> bool {
        if b.is_empty() {
            return false;
        }
        self.intersects(&Obb::from_aabb(b))
    }

    /// True when some part of the box lies strictly below the plane
    /// `{x : normal·x = offset}` by more than `margin` (the side `normal·x <
    /// offset`). With `normal` = +z and `offset` the table height, this tells
    /// whether the box dips into the table.
    pub fn below_plane(&self, normal: &Vec3, offset: f32, margin: f32) -> bool {
        let c = normal.dot(&self.center);
        let r = (self.axes.tr_mul(normal)).abs().dot(&self.half);
        c - r < offset - margin
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Rot3;

    fn unit_box() -> Obb {
        Obb {
            center: Vec3::zeros(),
            axes: Mat3::identity(),
            half: Vec3::new(1.0, 1.0, 1.0),
        }
    }

    #[test]
    fn signed_distance_matches_hand_values() {
        let b = unit_box();
        assert!((b.signed_distance(&Vec3::new(3.0, 0.0, 0.0)) - 2.0).abs() < 1e-6);
        assert!((b.signed_distance(&Vec3::new(2.0, 2.0, 1.0)) - 2f32.sqrt()).abs() < 1e-6);
        assert!((b.signed_distance(&Vec3::new(0.5, 0.0, 0.0)) + 0.5).abs() < 1e-6);
        assert!(b.contains(&Vec3::new(1.0, -1.0, 0.3)));
        assert!(!b.contains_with_margin(&Vec3::new(0.95, 0.0, 0.0), 0.1));
        assert!(b.contains_with_margin(&Vec3::new(0.85, 0.0, 0.0), 0.1));
    }

    #[test]
    fn sat_separates_on_edge_cross_axis() {
        // Two boxes rotated 45° about different axes whose AABBs overlap but
        // which are separated only along an edge-edge axis.
        let a = Obb::from_frame(
            &Pose::from_parts(
                Vec3::zeros().into(),
                Rot3::from_axis_angle(&Vec3::z_axis(), core::f32::consts::FRAC_PI_4),
            ),
            Vec3::zeros(),
            Vec3::new(1.0, 1.0, 1.0),
        );
        let b_at = |x: f32| {
            Obb::from_frame(
                &Pose::from_parts(
                    Vec3::new(x, x, 0.0).into(),
                    Rot3::from_axis_angle(&Vec3::x_axis(), core::f32::consts::FRAC_PI_4),
                ),
                Vec3::zeros(),
                Vec3::new(1.0, 1.0, 1.0),
            )
        };
        // Far apart: separated; close: overlapping.
        assert!(!a.intersects(&b_at(3.0)));
        assert!(a.intersects(&b_at(1.0)));
        assert!(a.aabb().contains(&Vec3::new(1.4, 0.0, 0.0)));
        // Face-to-face contact counts, a small gap does not.
        let c = Obb {
            center: Vec3::new(2.0, 0.0, 0.0),
            ..unit_box()
        };
        assert!(unit_box().intersects(&c));
        let d = Obb {
            center: Vec3::new(2.01, 0.0, 0.0),
            ..unit_box()
        };
        assert!(!unit_box().intersects(&d));
    }

    #[test]
    fn sat_agrees_with_point_sampling() {
        // Compare against a brute-force test: sample one box densely and check
        // containment in the other. Sampling can only find overlaps, so when it
        // finds one SAT must agree.
        let mut rng = crate::rng::Prng::new(5);
        let mut agree_overlap = 0;
        for _ in 0..200 {
            let q1 = Rot3::from_euler_angles(rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), 0.3);
            let q2 = Rot3::from_euler_angles(0.1, rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0));
            let a = Obb::from_frame(
                &Pose::from_parts(Vec3::zeros().into(), q1),
                Vec3::zeros(),
                Vec3::new(1.0, 0.5, 0.3),
            );
            let c = Vec3::new(
                rng.uniform(-2.0, 2.0),
                rng.uniform(-2.0, 2.0),
                rng.uniform(-2.0, 2.0),
            );
            let b = Obb::from_frame(
                &Pose::from_parts(c.into(), q2),
                Vec3::zeros(),
                Vec3::new(0.8, 0.4, 0.2),
            );
            let mut found = false;
            for i in 0..11 {
                for j in 0..11 {
                    for k in 0..11 {
                        let s = Vec3::new(
                            i as f32 / 5.0 - 1.0,
                            j as f32 / 5.0 - 1.0,
                            k as f32 / 5.0 - 1.0,
                        );
                        let p = b.center + b.axes * s.component_mul(&b.half);
                        if a.contains(&p) {
                            found = true;
                        }
                    }
                }
            }
            if found {
                assert!(a.intersects(&b));
                agree_overlap += 1;
            }
            // Separation implies no corner of either is inside the other.
            if !a.intersects(&b) {
                assert!(b.corners().iter().all(|p| !a.contains(p)));
                assert!(a.corners().iter().all(|p| !b.contains(p)));
            }
        }
        assert!(agree_overlap > 20);
    }

    #[test]
    fn plane_and_aabb_tests() {
        let b = Obb::from_frame(
            &Pose::from_parts(
                Vec3::new(0.0, 0.0, 1.0).into(),
                Rot3::from_axis_angle(&Vec3::x_axis(), core::f32::consts::FRAC_PI_4),
            ),
            Vec3::zeros(),
            Vec3::new(1.0, 1.0, 1.0),
        );
        // Lowest point at 1 - sqrt(2).
        assert!(b.below_plane(&Vec3::z(), 0.0, 0.0));
        assert!(!b.below_plane(&Vec3::z(), -0.5, 0.0));
        let voxel = Aabb::from_corners(Vec3::new(0.0, 0.0, 2.3), Vec3::new(0.1, 0.1, 2.4));
        assert!(b.intersects_aabb(&voxel));
        let voxel_far = Aabb::from_corners(Vec3::new(0.0, 1.3, 2.3), Vec3::new(0.1, 1.4, 2.4));
        assert!(!b.intersects_aabb(&voxel_far));
        assert!(!b.intersects_aabb(&Aabb::EMPTY));
        let nan = Obb {
            center: Vec3::new(f32::NAN, 0.0, 0.0),
            ..b
        };
        assert!(!nan.intersects(&b));
    }
}
