//! Pinhole camera intrinsics with Brown–Conrady distortion.
//!
//! The model is OpenCV's (and Golem's calibration of the Carmine): a point
//! (X, Y, Z) in the optical frame projects to normalised coordinates
//! x = X/Z, y = Y/Z, which are distorted radially (k1, k2, k3) and tangentially
//! (p1, p2) and then mapped to pixels by (fx, fy, cx, cy). Pixel centres sit at
//! integer coordinates. [`Intrinsics::unproject`] inverts the distortion by
//! fixed-point iteration, which converges in a few steps for the Carmine's mild
//! lens.

use crate::math::Vec3;

/// Brown–Conrady distortion coefficients (OpenCV order k1, k2, p1, p2, k3).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Distortion {
    /// Radial r² coefficient.
    pub k1: f32,
    /// Radial r⁴ coefficient.
    pub k2: f32,
    /// Radial r⁶ coefficient.
    pub k3: f32,
    /// Tangential coefficient p1.
    pub p1: f32,
    /// Tangential coefficient p2.
    pub p2: f32,
}

impl Distortion {
    /// No distortion.
    pub const NONE: Distortion = Distortion {
        k1: 0.0,
        k2: 0.0,
        k3: 0.0,
        p1: 0.0,
        p2: 0.0,
    };

    /// True when every coefficient is zero.
    pub fn is_none(&self) -> bool {
        *self == Distortion::NONE
    }

    /// Distorts normalised coordinates.
    pub fn apply(&self, x: f32, y: f32) -> (f32, f32) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// Undistorts normalised coordinates by fixed-point iteration (OpenCV's
    /// `undistortPoints` scheme).
    pub fn remove(&self, xd: f32, yd: f32) -> (f32, f32) {
        if self.is_none() {
            return (xd, yd);
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            if !(radial.abs() > 1e-6) {
                break;
            }
            let nx = (xd - dx) / radial;
            let ny = (yd - dy) / radial;
            let done = (nx - x).abs() < 1e-7 && (ny - y).abs() < 1e-7;
            x = nx;
            y = ny;
            if done {
                break;
            }
        }
        (x, y)
    }
}

/// Errors in camera parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraError {
    /// Width or height is zero.
    ZeroSize,
    /// A focal length is not finite and positive, or a parameter is not finite.
    BadParameter,
}

impl core::fmt::Display for CameraError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CameraError::ZeroSize => f.write_str("camera image size is zero"),
            CameraError::BadParameter => {
                f.write_str("camera parameter is not finite or focal length not positive")
            }
        }
    }
}

impl core::error::Error for CameraError {}

/// Pinhole intrinsics of a depth camera.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width: u16,
    /// Image height in pixels.
    pub height: u16,
    /// Focal length in x, pixels.
    pub fx: f32,
    /// Focal length in y, pixels.
    pub fy: f32,
    /// Principal point x, pixels.
    pub cx: f32,
    /// Principal point y, pixels.
    pub cy: f32,
    /// Lens distortion.
    pub distortion: Distortion,
}

impl Intrinsics {
    /// The calibrated PrimeSense Carmine 1.09 of Golem (DOMAIN.md), 640×480.
    pub const CARMINE_1_09: Intrinsics = Intrinsics {
        width: 640,
        height: 480,
        fx: 573.831,
        fy: 574.803,
        cx: 322.76,
        cy: 244.195,
        distortion: Distortion {
            k1: -0.0648,
            k2: 0.3395,
            k3: -0.7568,
            p1: 1.8e-4,
            p2: -9.1e-5,
        },
    };

    /// An ideal pinhole with the Carmine's focal lengths and a centred principal
    /// point, for hand-checkable tests.
    pub fn ideal(width: u16, height: u16, f: f32) -> Intrinsics {
        Intrinsics {
            width,
            height,
            fx: f,
            fy: f,
            cx: (width as f32 - 1.0) * 0.5,
            cy: (height as f32 - 1.0) * 0.5,
            distortion: Distortion::NONE,
        }
    }

    /// Checks that the parameters describe a usable camera.
    pub fn validate(&self) -> Result<(), CameraError> {
        if self.width == 0 || self.height == 0 {
            return Err(CameraError::ZeroSize);
        }
        let d = &self.distortion;
        let all_finite = [
            self.fx, self.fy, self.cx, self.cy, d.k1, d.k2, d.k3, d.p1, d.p2,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !all_finite || !(self.fx > 0.0) || !(self.fy > 0.0) {
            return Err(CameraError::BadParameter);
        }
        Ok(())
    }

    /// The same camera with the image decimated by an integer `factor` (2 gives
    /// the Carmine's 320×240 mode). A factor of 0 is treated as 1.
    pub fn decimated(&self, factor: u16) -> Intrinsics {
        let f = factor.max(1);
        let s = 1.0 / f as f32;
        Intrinsics {
            width: self.width / f,
            height: self.height / f,
            fx: self.fx * s,
            fy: self.fy * s,
            // Pixel centres at integers: the centre of a block of f pixels.
            cx: (self.cx - (f as f32 - 1.0) * 0.5) * s,
            cy: (self.cy - (f as f32 - 1.0) * 0.5) * s,
            distortion: self.distortion,
        }
    }

    /// Projects a point in the optical frame to pixel coordinates (with
    /// distortion). `None` when the point is not in front of the camera.
    pub fn project(&self, p: &Vec3) -> Option<(f32, f32)> {
        if !(p.z > 1e-6) {
            return None;
        }
        let (xd, yd) = self.distortion.apply(p.x / p.z, p.y / p.z);
        Some((self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    /// Projects without distortion (the ideal pinhole part only).
    pub fn project_ideal(&self, p: &Vec3) -> Option<(f32, f32)> {
        if !(p.z > 1e-6) {
            return None;
        }
        Some((self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// The undistorted normalised ray (x, y, 1) through pixel `(u, v)`: the
    /// optical-frame point at depth `z` along it is `z · ray`.
    pub fn ray(&self, u: f32, v: f32) -> Vec3 {
        let xd = (u - self.cx) / self.fx;
        let yd = (v - self.cy) / self.fy;
        let (x, y) = self.distortion.remove(xd, yd);
        Vec3::new(x, y, 1.0)
    }

    /// Back-projects pixel `(u, v)` with depth `z` (metres along the optical
    /// axis) to a point in the optical frame.
    pub fn unproject(&self, u: f32, v: f32, z: f32) -> Vec3 {
        self.ray(u, v) * z
    }

    /// True when pixel coordinates fall inside the image (pixel centres at
    /// integers, so the valid range is `[-0.5, width - 0.5)`).
    pub fn in_image(&self, u: f32, v: f32) -> bool {
        u >= -0.5 && v >= -0.5 && u < self.width as f32 - 0.5 && v < self.height as f32 - 0.5
    }

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_unproject_round_trip_with_distortion() {
        let k = Intrinsics::CARMINE_1_09;
        for &(u, v) in &[(0.0, 0.0), (639.0, 479.0), (320.0, 240.0), (100.0, 400.0)] {
            let p = k.unproject(u, v, 0.8);
            let (u2, v2) = k.project(&p).unwrap();
            assert!(
                (u - u2).abs() < 1e-2 && (v - v2).abs() < 1e-2,
                "{u},{v} -> {u2},{v2}"
            );
            assert!((p.z - 0.8).abs() < 1e-6);
        }
    }

    #[test]
    fn principal_point_projects_on_axis() {
        let k = Intrinsics::CARMINE_1_09;
        let r = k.ray(k.cx, k.cy);
        assert!(r.x.abs() < 1e-6 && r.y.abs() < 1e-6);
    }

    #[test]
    fn decimated_keeps_field_of_view() {
        let k = Intrinsics::CARMINE_1_09;
        let d = k.decimated(2);
        assert_eq!((d.width, d.height), (320, 240));
        // The same 3D point lands at half the coordinates (up to the half-pixel shift).
        let p = Vec3::new(0.1, -0.05, 0.9);
        let (u, v) = k.project(&p).unwrap();
        let (ud, vd) = d.project(&p).unwrap();
        assert!(((u - 0.5) / 2.0 - ud).abs() < 1e-3);
        assert!(((v - 0.5) / 2.0 - vd).abs() < 1e-3);
    }

    #[test]
    fn validate_rejects_bad_cameras() {
        let mut k = Intrinsics::CARMINE_1_09;
        assert!(k.validate().is_ok());
        k.fx = f32::NAN;
        assert_eq!(k.validate(), Err(CameraError::BadParameter));
        let mut z = Intrinsics::CARMINE_1_09;
        z.width = 0;
        assert_eq!(z.validate(), Err(CameraError::ZeroSize));
    }

    #[test]
    fn behind_camera_does_not_project() {
        let k = Intrinsics::CARMINE_1_09;
        assert!(k.project(&Vec3::new(0.0, 0.0, -1.0)).is_none());
        assert!(k.project(&Vec3::new(0.0, 0.0, f32::NAN)).is_none());
    }
}
