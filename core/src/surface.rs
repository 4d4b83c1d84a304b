//! Surface points: the elements of the object cloud Γ that the grasp planner
//! reads.
//!
//! Each point carries its position, its unit normal (oriented toward the camera
//! that saw it, i.e. out of the object), and its two principal curvatures with
//! the principal direction of the first — the surface feature (k1, k2) of
//! Kopicki et al.'s contact models.
//!
//! Curvature convention: positive where the surface bends away from its normal,
//! as on the outside of a convex body. A sphere of radius r seen from outside has
//! k1 = k2 = 1/r; a cylinder of radius r has k1 = 1/r, k2 = 0; a plane has both
//! 0. Always k1 ≥ k2.

use crate::math::Vec3;

/// One point of the object cloud Γ with its surface features.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SurfacePoint {
    /// Position in the world frame, metres.
    pub p: Vec3,
    /// Unit surface normal, pointing out of the object (toward the observer).
    pub n: Vec3,
    /// First principal curvature, 1/m (k1 ≥ k2).
    pub k1: f32,
    /// Second principal curvature, 1/m.
    pub k2: f32,
    /// Unit principal direction of `k1`, perpendicular to `n`.
    pub d1: Vec3,
}

impl SurfacePoint {
    /// A point with a normal and no curvature information (flat, with an
    /// arbitrary principal direction perpendicular to `n`).
    pub fn flat(p: Vec3, n: Vec3) -> SurfacePoint {
        SurfacePoint {
            p,
            n,
            k1: 0.0,
            k2: 0.0,
            d1: any_perpendicular(&n),
        }
    }

    /// The point's local frame as a rotation whose columns are (d1, n × d1, n):
    /// z along the normal, x along the first principal direction.
    pub fn frame(&self) -> crate::math::Mat3 {
        let z = self.n;
        let x = self.d1;
        let y = z.cross(&x);
        crate::math::Mat3::from_columns(&[x, y, z])
    }
}

/// A unit vector perpendicular to `n` (deterministic; `n` need not be unit).
pub fn any_perpendicular(n: &Vec3) -> Vec3 {
    let a = if n.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    let v = n.cross(&a);
    let l = v.norm();
    if l > 1e-12 { v / l } else { Vec3::x() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_is_orthonormal_with_z_on_normal() {
        let n = Vec3::new(0.3, -0.4, 0.866).normalize();
        let s = SurfacePoint::flat(Vec3::zeros(), n);
        let f = s.frame();
        assert!((f * f.transpose() - crate::math::Mat3::identity()).norm() < 1e-5);
        assert!((f.column(2) - n).norm() < 1e-6);
        assert!(f.determinant() > 0.0);
    }
}
