//! Scalar and geometry types shared by every module.
//!
//! The core computes in `f32` (the Cortex-M4F has a single-precision FPU); the
//! few places that must agree bit for bit with OctoMap's `double` arithmetic (key
//! computation) use `f64` explicitly.
//!
//! Frames: the world frame has +z up, the table top at the height given by the
//! scene. Camera frames follow the optical convention of OpenNI and OpenCV: +x
//! right, +y down, +z along the viewing direction. A pose named `a_from_b` maps
//! coordinates in frame `b` to frame `a`.

/// 3-vector.
pub type Vec3 = nalgebra::Vector3<f32>;
/// 3-point.
pub type Point3 = nalgebra::Point3<f32>;
/// Unit quaternion.
pub type Rot3 = nalgebra::UnitQuaternion<f32>;
/// Rigid transform in SE(3).
pub type Pose = nalgebra::Isometry3<f32>;
/// 3×3 matrix.
pub type Mat3 = nalgebra::Matrix3<f32>;

/// An axis-aligned box, `min ≤ max` component-wise when non-empty.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box: extending it by a point gives that point.
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::new(f32::INFINITY, f32::INFINITY, f32::INFINITY),
        max: Vec3::new(f32::NEG_INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY),
    };

    /// A box from two corners, in any order.
    pub fn from_corners(a: Vec3, b: Vec3) -> Aabb {
        Aabb {
            min: a.inf(&b),
            max: a.sup(&b),
        }
    }

    /// True when the box contains no point.
    pub fn is_empty(&self) -> bool {
        !(self.min.x <= self.max.x && self.min.y <= self.max.y && self.min.z <= self.max.z)
    }

    /// Grows the box to contain `p`.
    pub fn extend(&mut self, p: &Vec3) {
        self.min = self.min.inf(p);
        self.max = self.max.sup(p);
    }

    /// True when `p` lies inside or on the boundary.
    pub fn contains(&self, p: &Vec3) -> bool {
        p.x >= self.min.x
            && p.y >= self.min.y
            && p.z >= self.min.z
            && p.x <= self.max.x
            && p.y <= self.max.y
            && p.z <= self.max.z
    }

    /// The box grown by `m` on every side.
    pub fn inflated(&self, m: f32) -> Aabb {
        let d = Vec3::new(m, m, m);
        Aabb {
            min: self.min - d,
            max: self.max + d,
        }
    }

    /// Centre of the box.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
}

/// True when every component of `v` is finite.
pub fn is_finite3(v: &Vec3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// True when every component of a pose (translation and rotation) is finite.
pub fn pose_is_finite(p: &Pose) -> bool {
    let q = p.rotation.coords;
    is_finite3(&p.translation.vector)
        && q.x.is_finite()
        && q.y.is_finite()
        && q.z.is_finite()
        && q.w.is_finite()
}

/// A camera pose looking from `eye` at `target`, optical convention (+z forward,
/// +y down in the image). `up` is the world direction that should appear upward
/// in the image; when it is parallel to the viewing direction a fixed fallback is
/// used so the result is always a valid rotation. Returns `world_from_camera`.
pub fn look_at(eye: Vec3, target: Vec3, up: Vec3) -> Pose {
    let mut z = target - eye;
    let n = z.norm();
    if !(n > 1e-9) {
        z = Vec3::new(0.0, 0.0, -1.0);
    } else {
        z /= n;
    }
    // Image +x is right: forward × up. Then +y = forward × right points down.
    let mut x = z.cross(&up);
    if x.norm() < 1e-6 {
        x = z.cross(&Vec3::new(0.0, 1.0, 0.0));
        if x.norm() < 1e-6 {
            x = z.cross(&Vec3::new(1.0, 0.0, 0.0));
        }
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let m = Mat3::from_columns(&[x, y, z]);
    let rot = Rot3::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m));
    Pose::from_parts(eye.into(), rot)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_points_z_at_target_and_y_down() {
        let eye = Vec3::new(0.3, -0.2, 0.8);
        let target = Vec3::new(0.0, 0.0, 0.1);
        let pose = look_at(eye, target, Vec3::z());
        let fwd = pose.rotation * Vec3::z();
        let want = (target - eye).normalize();
        assert!((fwd - want).norm() < 1e-5);
        // Image down (+y) has a negative world-z component.
        let down = pose.rotation * Vec3::y();
        assert!(down.z < 0.0);
        // Camera origin maps to the eye.
        let o = pose * Point3::origin();
        assert!((o.coords - eye).norm() < 1e-6);
    }

    #[test]
    fn look_at_straight_down_is_valid() {
        let pose = look_at(Vec3::new(0.0, 0.0, 1.0), Vec3::zeros(), Vec3::z());
        let fwd = pose.rotation * Vec3::z();
        assert!((fwd + Vec3::z()).norm() < 1e-5);
        assert!(pose_is_finite(&pose));
    }

    #[test]
    fn aabb_extend_and_contains() {
        let mut b = Aabb::EMPTY;
        assert!(b.is_empty());
        b.extend(&Vec3::new(1.0, 2.0, 3.0));
        b.extend(&Vec3::new(-1.0, 0.0, 5.0));
        assert!(!b.is_empty());
        assert!(b.contains(&Vec3::new(0.0, 1.0, 4.0)));
        assert!(!b.contains(&Vec3::new(0.0, 3.0, 4.0)));
    }
}
