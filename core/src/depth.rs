//! Depth images in the Carmine's `DEPTH_100_UM` format.
//!
//! One `u16` per pixel holding the depth along the optical axis in units of
//! 100 µm (so 65 535 is 6.5535 m); 0 means the sensor saw nothing there. The
//! simulated camera and the hardware driver both produce exactly this, so the
//! core cannot tell them apart. Pixels are stored row-major, top row first.

use crate::camera::Intrinsics;
use crate::math::Pose;

/// Metres per depth unit.
pub const DEPTH_UNIT_M: f32 = 1.0e-4;

/// Converts a depth in metres to the nearest depth unit; values that do not fit
/// (negative, non-finite, beyond 6.5535 m) become 0, "no return".
pub fn metres_to_units(z: f32) -> u16 {
    let u = z / DEPTH_UNIT_M;
    if !(u >= 0.5) || !(u < 65_535.5) {
        return 0;
    }
    libm::roundf(u) as u16
}

/// Converts depth units to metres.
pub fn units_to_metres(d: u16) -> f32 {
    d as f32 * DEPTH_UNIT_M
}

/// Errors constructing a depth image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DepthError {
    /// Width or height is zero.
    ZeroSize,
    /// The buffer length is not `width · height`.
    LengthMismatch {
        /// Pixels the size calls for.
        expected: usize,
        /// Pixels the buffer holds.
        actual: usize,
    },
    /// The image size does not match the camera's.
    SizeMismatch,
}

impl core::fmt::Display for DepthError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DepthError::ZeroSize => f.write_str("depth image has zero size"),
            DepthError::LengthMismatch { expected, actual } => {
                write!(
                    f,
                    "depth buffer holds {actual} pixels, size calls for {expected}"
                )
            }
            DepthError::SizeMismatch => f.write_str("depth image size does not match the camera"),
        }
    }
}

impl core::error::Error for DepthError {}

/// A borrowed depth image.
#[derive(Clone, Copy, Debug)]
pub struct DepthImage<'a> {
    width: u16,
    height: u16,
    data: &'a [u16],
}

impl<'a> DepthImage<'a> {
    /// Wraps a row-major buffer of `width · height` pixels.
    pub fn new(width: u16, height: u16, data: &'a [u16]) -> Result<Self, DepthError> {
        if width == 0 || height == 0 {
            return Err(DepthError::ZeroSize);
        }
        let expected = width as usize * height as usize;
        if data.len() != expected {
            return Err(DepthError::LengthMismatch {
                expected,
                actual: data.len(),
            });
        }
        Ok(DepthImage {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u16 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u16 {
        self.height
    }

    /// The raw pixels, row-major.
    pub fn data(&self) -> &'a [u16] {
        self.data
    }

    /// The raw value at `(u, v)`, or 0 outside the image.
    pub fn get(&self, u: usize, v: usize) -> u16 {
        if u >= self.width as usize || v >= self.height as usize {
            return 0;
        }
        self.data
            .get(v * self.width as usize + u)
            .copied()
            .unwrap_or(0)
    }

    /// Depth in metres at `(u, v)`, `None` for no return or outside the image.
    pub fn depth_m(&self, u: usize, v: usize) -> Option<f32> {
        match self.get(u, v) {
            0 => None,
            d => Some(units_to_metres(d)),
        }
    }

    /// Checks that the image matches the camera's size.
    pub fn check_matches(&self, k: &Intrinsics) -> Result<(), DepthError> {
        if self.width != k.width || self.height != k.height {
            return Err(DepthError::SizeMismatch);
        }
        Ok(())
    }

    /// Number of pixels with a return.
    pub fn valid_count(&self) -> usize {
        self.data.iter().filter(|&&d| d != 0).count()
    }
}

/// One captured view: a depth image, the camera that took it and where it was.
#[derive(Clone, Copy, Debug)]
pub struct DepthFrame<'a> {
    /// The depth image.
    pub image: DepthImage<'a>,
    /// The camera's intrinsics.
    pub intrinsics: Intrinsics,
    /// The camera's pose at capture, `world_from_camera` (optical frame).
    pub world_from_camera: Pose,
}

impl<'a> DepthFrame<'a> {
    /// Bundles a frame, checking that the image matches the camera.
    pub fn new(
        image: DepthImage<'a>,
        intrinsics: Intrinsics,
        world_from_camera: Pose,
    ) -> Result<Self, DepthError> {
        image.check_matches(&intrinsics)?;
        Ok(DepthFrame {
            image,
            intrinsics,
            world_from_camera,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_conversion_round_trips_and_rejects_out_of_range() {
        assert_eq!(metres_to_units(0.75), 7500);
        assert_eq!(metres_to_units(0.0), 0);
        assert_eq!(metres_to_units(-1.0), 0);
        assert_eq!(metres_to_units(f32::NAN), 0);
        assert_eq!(metres_to_units(7.0), 0);
        assert!((units_to_metres(7500) - 0.75).abs() < 1e-6);
    }

    #[test]
    fn image_checks_length_and_size() {
        let buf = [0u16; 12];
        assert!(DepthImage::new(4, 3, &buf).is_ok());
        assert_eq!(
            DepthImage::new(4, 4, &buf).unwrap_err(),
            DepthError::LengthMismatch {
                expected: 16,
                actual: 12
            }
        );
        assert_eq!(
            DepthImage::new(0, 3, &buf).unwrap_err(),
            DepthError::ZeroSize
        );
        let img = DepthImage::new(4, 3, &buf).unwrap();
        assert_eq!(img.get(10, 10), 0);
        assert_eq!(
            img.check_matches(&Intrinsics::CARMINE_1_09),
            Err(DepthError::SizeMismatch)
        );
    }
}
