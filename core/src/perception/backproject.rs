//! Back-projection of one depth frame to world-frame points: the raw point cloud
//! γ of a view, before `segmented(γ)` (paper, Section III, Eq. 1).
//!
//! Each pixel (u, v) with depth z along the optical axis becomes the optical-frame
//! point z · (x, y, 1), where (x, y) is the *undistorted* normalised ray of the
//! pixel (Brown–Conrady, [`Intrinsics::unproject`]), and is then mapped to the
//! world by the frame's `world_from_camera`. The result is an *organised* scan: a
//! grid with one slot per sampled pixel, in raster order, so that segmentation
//! can use image neighbourhoods and the simulator's per-pixel labels line up.
//! Pixels with no return (0), or outside the configured depth range, hold the
//! [`INVALID`] point.
//!
//! Undistorting a ray takes a few fixed-point iterations; a [`RayTable`] built
//! once per camera caches them so that a full 640×480 frame costs one table
//! lookup and one rigid transform per pixel.

use crate::camera::Intrinsics;
use crate::depth::{DEPTH_UNIT_M, DepthFrame};
use crate::math::{Mat3, Pose, Vec3, pose_is_finite};

/// The point stored for a pixel without a usable depth (all components NaN).
pub const INVALID: Vec3 = Vec3::new(f32::NAN, f32::NAN, f32::NAN);

/// True when a scan slot holds a real point (not [`INVALID`]).
#[inline(always)]
pub fn is_valid(p: &Vec3) -> bool {
    !p.x.is_nan()
}

/// Errors of back-projection. On any error the scan is left unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackprojectError {
    /// The depth image size does not match the frame's intrinsics.
    SizeMismatch,
    /// The intrinsics are not usable (zero size, non-finite, focal length ≤ 0).
    BadIntrinsics,
    /// The camera pose has a non-finite component or a non-unit rotation.
    NonFinitePose,
    /// No pixel (at the chosen stride, within the depth range) has a return.
    NoValidPixels,
    /// The caller's point buffer cannot hold the sampled grid.
    BufferTooSmall {
        /// Slots the grid needs.
        needed: usize,
        /// Slots the buffer has.
        capacity: usize,
    },
    /// Stride is 0 or the depth range is empty or not finite.
    BadConfig,
    /// The ray table was built for different intrinsics.
    RayTableMismatch,
}

impl core::fmt::Display for BackprojectError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BackprojectError::SizeMismatch => {
                f.write_str("depth image size does not match the camera")
            }
            BackprojectError::BadIntrinsics => f.write_str("camera intrinsics are not usable"),
            BackprojectError::NonFinitePose => {
                f.write_str("camera pose is not finite or not a rigid transform")
            }
            BackprojectError::NoValidPixels => f.write_str("depth frame has no valid pixel"),
            BackprojectError::BufferTooSmall { needed, capacity } => write!(
                f,
                "scan buffer holds {capacity} points, the frame needs {needed}"
            ),
            BackprojectError::BadConfig => {
                f.write_str("back-projection stride is 0 or depth range is invalid")
            }
            BackprojectError::RayTableMismatch => {
                f.write_str("ray table was built for another camera")
            }
        }
    }
}

impl core::error::Error for BackprojectError {}

/// Options of back-projection.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BackprojectConfig {
    /// Sample every `stride`-th pixel in both directions (1 = every pixel). The
    /// grid is `ceil(w / stride) × ceil(h / stride)`.
    pub stride: u16,
    /// Depths below this (metres) are treated as no return.
    pub min_depth: f32,
    /// Depths above this (metres) are treated as no return.
    pub max_depth: f32,
}

impl Default for BackprojectConfig {
    fn default() -> Self {
        BackprojectConfig {
            stride: 1,
            min_depth: 0.1,
            max_depth: 6.5,
        }
    }
}

impl BackprojectConfig {
    fn validate(&self) -> Result<(), BackprojectError> {
        if self.stride == 0
            || !self.min_depth.is_finite()
            || !self.max_depth.is_finite()
            || !(self.min_depth >= 0.0)
            || !(self.max_depth > self.min_depth)
        {
            return Err(BackprojectError::BadConfig);
        }
        Ok(())
    }

    /// Grid columns and rows for an image of the given size.
    pub fn grid(&self, width: u16, height: u16) -> (u16, u16) {
        let s = self.stride.max(1) as u32;
        (
            (width as u32).div_ceil(s) as u16,
            (height as u32).div_ceil(s) as u16,
        )
    }
}

/// Cached undistorted rays (x, y) of every pixel of one camera.
#[derive(Clone, Copy, Debug)]
pub struct RayTable<'a> {
    intrinsics: Intrinsics,
    rays: &'a [[f32; 2]],
}

impl<'a> RayTable<'a> {
    /// Fills `buf` (at least `width · height` entries) with the rays of `k`.
    pub fn build(k: &Intrinsics, buf: &'a mut [[f32; 2]]) -> Result<Self, BackprojectError> {
        k.validate().map_err(|_| BackprojectError::BadIntrinsics)?;
        let n = k.pixel_count();
        if buf.len() < n {
            return Err(BackprojectError::BufferTooSmall {
                needed: n,
                capacity: buf.len(),
            });
        }
        let w = k.width as usize;
        for (i, slot) in buf.iter_mut().take(n).enumerate() {
            let r = k.ray((i % w) as f32, (i / w) as f32);
            *slot = [r.x, r.y];
        }
        Ok(RayTable {
            intrinsics: *k,
            rays: &buf[..n],
        })
    }

    /// The camera the table was built for.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }
}

/// An organised, back-projected depth frame in the world frame.
#[derive(Debug)]
pub struct Scan<'a> {
    points: &'a mut [Vec3],
    cols: u16,
    rows: u16,
    stride: u16,
    image_width: u16,
    image_height: u16,
    world_from_camera: Pose,
    valid: usize,
}

impl<'a> Scan<'a> {
    /// An empty scan over caller-owned storage; it needs
    /// `ceil(w/stride) · ceil(h/stride)` slots for a frame (640·480 = 307 200 at
    /// stride 1).
    pub fn new(points: &'a mut [Vec3]) -> Self {
        Scan {
            points,
            cols: 0,
            rows: 0,
            stride: 1,
            image_width: 0,
            image_height: 0,
            world_from_camera: Pose::identity(),
            valid: 0,
        }
    }

    /// Slots of storage.
    pub fn capacity(&self) -> usize {
        self.points.len()
    }

    /// Back-projects `frame` into this scan, replacing its content. The frame
    /// is checked completely first: on error the scan keeps its old content.
    /// Returns the number of valid points.
    pub fn backproject(
        &mut self,
        frame: &DepthFrame<'_>,
        cfg: &BackprojectConfig,
        rays: Option<&RayTable<'_>>,
    ) -> Result<usize, BackprojectError> {
        cfg.validate()?;
        let k = &frame.intrinsics;
        k.validate().map_err(|_| BackprojectError::BadIntrinsics)?;
        let img = &frame.image;
        if img.width() != k.width || img.height() != k.height {
            return Err(BackprojectError::SizeMismatch);
        }
        let pose = &frame.world_from_camera;
        if !pose_is_finite(pose) || !((pose.rotation.coords.norm() - 1.0).abs() < 1e-3) {
            return Err(BackprojectError::NonFinitePose);
        }
        if let Some(t) = rays {
            if t.intrinsics != *k {
                return Err(BackprojectError::RayTableMismatch);
            }
        }
        let (cols, rows) = cfg.grid(k.width, k.height);
        let needed = cols as usize * rows as usize;
        if self.points.len() < needed {
            return Err(BackprojectError::BufferTooSmall {
                needed,
                capacity: self.points.len(),
            });
        }
        let lo = depth_to_units_ceil(cfg.min_depth);
        let hi = depth_to_units_floor(cfg.max_depth);
        let w = k.width as usize;
        let s = cfg.stride as usize;
        let data = img.data();
        let in_range = |d: u16| d != 0 && d >= lo && d <= hi;
        // Check for at least one usable pixel before touching the scan.
        let any = (0..rows as usize).any(|r| {
            data[r * s * w..]
                .iter()
                .step_by(s)
                .take(cols as usize)
                .any(|&d| in_range(d))
        });
        if !any {
            return Err(BackprojectError::NoValidPixels);
        }

        let rot: Mat3 = pose.rotation.to_rotation_matrix().into_inner();
        let t = pose.translation.vector;
        let mut valid = 0usize;
        for r in 0..rows as usize {
            let v = r * s;
            let row = &data[v * w..(v + 1) * w];
            let out = &mut self.points[r * cols as usize..(r + 1) * cols as usize];
            for (c, slot) in out.iter_mut().enumerate() {
                let u = c * s;
                let d = row[u];
                if !in_range(d) {
                    *slot = INVALID;
                    continue;
                }
                let z = d as f32 * DEPTH_UNIT_M;
                let (x, y) = match rays {
                    Some(tab) => {
                        let q = tab.rays[v * w + u];
                        (q[0], q[1])
                    }
                    None => {
                        let q = k.ray(u as f32, v as f32);
                        (q.x, q.y)
                    }
                };
                let pc = Vec3::new(x * z, y * z, z);
                *slot = rot * pc + t;
                valid += 1;
            }
        }
        self.cols = cols;
        self.rows = rows;
        self.stride = cfg.stride;
        self.image_width = k.width;
        self.image_height = k.height;
        self.world_from_camera = *pose;
        self.valid = valid;
        Ok(valid)
    }

    /// Grid columns.
    pub fn cols(&self) -> u16 {
        self.cols
    }

    /// Grid rows.
    pub fn rows(&self) -> u16 {
        self.rows
    }

    /// Grid slots (`cols · rows`); 0 before the first frame.
    pub fn len(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    /// True before the first successful back-projection.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Pixel stride of the grid.
    pub fn stride(&self) -> u16 {
        self.stride
    }

    /// Size of the source image.
    pub fn image_size(&self) -> (u16, u16) {
        (self.image_width, self.image_height)
    }

    /// Number of valid points.
    pub fn valid_count(&self) -> usize {
        self.valid
    }

    /// The grid's points in raster order (invalid slots hold [`INVALID`]).
    pub fn points(&self) -> &[Vec3] {
        &self.points[..self.len()]
    }

    /// The point at grid cell (col, row), if valid.
    pub fn get(&self, col: usize, row: usize) -> Option<Vec3> {
        if col >= self.cols as usize || row >= self.rows as usize {
            return None;
        }
        let p = self.points[row * self.cols as usize + col];
        is_valid(&p).then_some(p)
    }

    /// Source-image pixel (u, v) of grid slot `i`.
    pub fn pixel(&self, i: usize) -> (usize, usize) {
        let c = self.cols.max(1) as usize;
        let s = self.stride as usize;
        ((i % c) * s, (i / c) * s)
    }

    /// The camera pose of the frame, `world_from_camera`.
    pub fn world_from_camera(&self) -> &Pose {
        &self.world_from_camera
    }

    /// The camera centre in the world frame.
    pub fn eye(&self) -> Vec3 {
        self.world_from_camera.translation.vector
    }
}

fn depth_to_units_ceil(m: f32) -> u16 {
    let u = libm::ceilf(m / DEPTH_UNIT_M);
    if !(u >= 1.0) {
        1
    } else if u >= 65535.0 {
        65535
    } else {
        u as u16
    }
}

fn depth_to_units_floor(m: f32) -> u16 {
    let u = libm::floorf(m / DEPTH_UNIT_M);
    if !(u >= 1.0) {
        0
    } else if u >= 65535.0 {
        65535
    } else {
        u as u16
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::depth::{DepthImage, metres_to_units};
    use crate::math::look_at;
    use std::vec;

    fn frame_of(data: &[u16], k: Intrinsics, pose: Pose) -> DepthFrame<'_> {
        DepthFrame {
            image: DepthImage::new(k.width, k.height, data).unwrap(),
            intrinsics: k,
            world_from_camera: pose,
        }
    }

    #[test]
    fn points_reproject_to_their_pixels_with_distortion() {
        let k = Intrinsics::CARMINE_1_09;
        let pose = look_at(Vec3::new(0.5, -0.3, 0.7), Vec3::zeros(), Vec3::z());
        let mut data = vec![0u16; k.pixel_count()];
        for (i, d) in data.iter_mut().enumerate() {
            *d = 6000 + (i % 97) as u16 * 10;
        }
        let f = frame_of(&data, k, pose);
        let mut buf = vec![Vec3::zeros(); k.pixel_count()];
        let mut scan = Scan::new(&mut buf);
        let n = scan
            .backproject(&f, &BackprojectConfig::default(), None)
            .unwrap();
        assert_eq!(n, k.pixel_count());
        for &i in &[0usize, 639, 320 * 240 + 17, 479 * 640, 307_199] {
            let p = scan.points()[i];
            let pc = pose.inverse_transform_point(&p.into()).coords;
            let (u, v) = k.project(&pc).unwrap();
            let (pu, pv) = scan.pixel(i);
            assert!((u - pu as f32).abs() < 0.02 && (v - pv as f32).abs() < 0.02);
            assert!((pc.z - data[i] as f32 * 1e-4).abs() < 1e-5);
        }
    }

    #[test]
    fn ray_table_gives_same_points_as_direct_undistortion() {
        let k = Intrinsics::CARMINE_1_09;
        let pose = look_at(Vec3::new(0.0, -0.5, 0.6), Vec3::zeros(), Vec3::z());
        let data = vec![metres_to_units(0.8); k.pixel_count()];
        let f = frame_of(&data, k, pose);
        let mut rays = vec![[0.0f32; 2]; k.pixel_count()];
        let table = RayTable::build(&k, &mut rays).unwrap();
        let mut a = vec![Vec3::zeros(); k.pixel_count()];
        let mut b = vec![Vec3::zeros(); k.pixel_count()];
        let mut sa = Scan::new(&mut a);
        let mut sb = Scan::new(&mut b);
        sa.backproject(&f, &BackprojectConfig::default(), None)
            .unwrap();
        sb.backproject(&f, &BackprojectConfig::default(), Some(&table))
            .unwrap();
        assert_eq!(sa.points(), sb.points());
        let other = Intrinsics::ideal(640, 480, 500.0);
        assert_eq!(
            Scan::new(&mut a).backproject(
                &frame_of(&data, other, pose),
                &BackprojectConfig::default(),
                Some(&table)
            ),
            Err(BackprojectError::RayTableMismatch)
        );
    }

    #[test]
    fn stride_skips_pixels_and_zero_pixels_are_invalid() {
        let k = Intrinsics::ideal(10, 7, 10.0);
        let mut data = vec![5000u16; 70];
        data[0] = 0;
        data[3 * 10 + 3] = 0;
        let f = frame_of(&data, k, Pose::identity());
        let mut buf = vec![Vec3::zeros(); 70];
        let mut scan = Scan::new(&mut buf);
        let cfg = BackprojectConfig {
            stride: 3,
            ..Default::default()
        };
        let n = scan.backproject(&f, &cfg, None).unwrap();
        assert_eq!((scan.cols(), scan.rows()), (4, 3));
        // 12 slots, (0,0) and (3,3) hold zeros.
        assert_eq!(n, 10);
        assert!(scan.get(0, 0).is_none());
        assert!(scan.get(1, 1).is_none());
        assert!(scan.get(2, 1).is_some());
        assert_eq!(scan.pixel(5), (3, 3));
    }

    #[test]
    fn depth_range_filters_pixels() {
        let k = Intrinsics::ideal(4, 1, 10.0);
        let data = [3000u16, 5000, 15000, 20000];
        let f = frame_of(&data, k, Pose::identity());
        let mut buf = [Vec3::zeros(); 4];
        let mut scan = Scan::new(&mut buf);
        let cfg = BackprojectConfig {
            min_depth: 0.35,
            max_depth: 1.5,
            ..Default::default()
        };
        assert_eq!(scan.backproject(&f, &cfg, None), Ok(2));
        assert!(scan.get(0, 0).is_none() && scan.get(3, 0).is_none());
    }

    #[test]
    fn bad_input_is_rejected_and_leaves_scan_untouched() {
        let k = Intrinsics::ideal(4, 3, 10.0);
        let good = [5000u16; 12];
        let zero = [0u16; 12];
        let mut buf = [Vec3::zeros(); 12];
        let mut scan = Scan::new(&mut buf);
        let cfg = BackprojectConfig::default();
        scan.backproject(&frame_of(&good, k, Pose::identity()), &cfg, None)
            .unwrap();
        let before: std::vec::Vec<Vec3> = scan.points().to_vec();

        assert_eq!(
            scan.backproject(&frame_of(&zero, k, Pose::identity()), &cfg, None),
            Err(BackprojectError::NoValidPixels)
        );
        let mut nan_pose = Pose::identity();
        nan_pose.translation.vector.x = f32::NAN;
        assert_eq!(
            scan.backproject(&frame_of(&good, k, nan_pose), &cfg, None),
            Err(BackprojectError::NonFinitePose)
        );
        let mut inf_rot = Pose::identity();
        inf_rot.rotation =
            nalgebra::Unit::new_unchecked(nalgebra::Quaternion::new(f32::INFINITY, 0.0, 0.0, 0.0));
        assert_eq!(
            scan.backproject(&frame_of(&good, k, inf_rot), &cfg, None),
            Err(BackprojectError::NonFinitePose)
        );
        // Image and intrinsics disagree (the fields are public, so this can be
        // built without DepthFrame::new's check).
        let wrong = DepthFrame {
            image: DepthImage::new(3, 4, &good).unwrap(),
            intrinsics: k,
            world_from_camera: Pose::identity(),
        };
        assert_eq!(
            scan.backproject(&wrong, &cfg, None),
            Err(BackprojectError::SizeMismatch)
        );
        let mut bad_k = k;
        bad_k.fx = f32::NAN;
        assert_eq!(
            scan.backproject(&frame_of(&good, bad_k, Pose::identity()), &cfg, None),
            Err(BackprojectError::BadIntrinsics)
        );
        let zero_stride = BackprojectConfig { stride: 0, ..cfg };
        assert_eq!(
            scan.backproject(&frame_of(&good, k, Pose::identity()), &zero_stride, None),
            Err(BackprojectError::BadConfig)
        );
        assert_eq!(scan.points(), &before[..]);
        let mut small = [Vec3::zeros(); 5];
        assert_eq!(
            Scan::new(&mut small).backproject(&frame_of(&good, k, Pose::identity()), &cfg, None),
            Err(BackprojectError::BufferTooSmall {
                needed: 12,
                capacity: 5
            })
        );
    }
}
