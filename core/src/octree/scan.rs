//! What both integrators share: turning depth pixels into world points and
//! rays exactly as OctoMap's `insertPointCloud` sees them, the scan options,
//! the report and the errors.
//!
//! A pixel `(u, v)` with depth `d` (100 µm units) becomes the camera-frame
//! point `ray(u, v) · z` (`z = d · 10⁻⁴`, [`crate::camera::Intrinsics::unproject`])
//! and the world point `world_from_camera · p`, in `f32`. `gazegrasp scan`
//! writes these same points to `points.ply`, so OctoMap and gazegrasp integrate
//! bit-identical measurements. OctoMap's max-range rule (`computeUpdate`):
//! a point farther than `max_range` from the sensor origin is not an
//! endpoint; its ray is cut to `origin + normalised(p − origin) · max_range`
//! and only marks free space.

use crate::camera::{CameraError, Intrinsics};
use crate::depth::{DepthError, DepthFrame, units_to_metres};
use crate::math::{Point3, Pose, Vec3, pose_is_finite};

use super::tree::{OctreeError, SweepCount};

/// Options of one scan integration.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ScanOptions {
    /// OctoMap's `maxrange` in metres: `None` (OctoMap's −1) for no limit.
    pub max_range: Option<f64>,
    /// Treat pixels with no return as rays that saw nothing up to
    /// `max_range` (free space only). Ignored without a `max_range`. Off by
    /// default: a pixel with no return says nothing.
    pub no_return_as_free: bool,
}

/// How much of a scan went into the map.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ScanReport {
    /// Finest-level voxels given one miss.
    pub free_voxels: u64,
    /// Voxels given one hit.
    pub occupied_voxels: u64,
    /// Rays (points or pixels) taken from the scan.
    pub rays: u64,
}

impl ScanReport {
    pub(crate) fn with(mut self, c: SweepCount) -> ScanReport {
        self.free_voxels += c.free_voxels;
        self.occupied_voxels += c.occupied_voxels;
        self
    }
}

/// Errors of scan integration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntegrateError {
    /// The node pool ran out. The map is valid; `integrated` says which
    /// updates went in before it stopped (whole voxels only, each at most once).
    OutOfNodes {
        /// Updates applied before the pool ran out.
        integrated: ScanReport,
    },
    /// The scratch buffer cannot hold even one pass; `needed` is the
    /// smallest size that works, in the buffer's units.
    ScratchTooSmall {
        /// Words (u64 for the ray caster, u32 for the projective integrator).
        needed: usize,
    },
    /// The depth image does not match the camera, or is empty.
    Depth(DepthError),
    /// The camera parameters are unusable.
    Camera(CameraError),
    /// The camera pose is not finite.
    BadPose,
    /// `max_range` is not finite and positive.
    BadOptions,
}

impl core::fmt::Display for IntegrateError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            IntegrateError::OutOfNodes { integrated } => write!(
                f,
                "octree node pool exhausted after {} free and {} occupied voxel updates",
                integrated.free_voxels, integrated.occupied_voxels
            ),
            IntegrateError::ScratchTooSmall { needed } => {
                write!(
                    f,
                    "integrator scratch too small (needs at least {needed} words)"
                )
            }
            IntegrateError::Depth(e) => write!(f, "{e}"),
            IntegrateError::Camera(e) => write!(f, "{e}"),
            IntegrateError::BadPose => f.write_str("camera pose is not finite"),
            IntegrateError::BadOptions => f.write_str("max range must be finite and positive"),
        }
    }
}

impl core::error::Error for IntegrateError {}

impl IntegrateError {
    pub(crate) fn from_tree(e: OctreeError, done: ScanReport) -> IntegrateError {
        match e {
            OctreeError::OutOfNodes => IntegrateError::OutOfNodes { integrated: done },
            _ => IntegrateError::BadOptions,
        }
    }
}

/// The world point of a pixel with depth `d` units, or `None` for no return.
/// `ray` is `intrinsics.ray(u, v)` (pass it in when cached).
#[inline]
pub fn pixel_point_with_ray(pose: &Pose, ray: &Vec3, d: u16) -> Option<Vec3> {
    if d == 0 {
        return None;
    }
    let p_cam = ray * units_to_metres(d);
    Some(world_point(pose, &p_cam))
}

/// The world point of pixel `(u, v)` of a frame, `None` for no return or a
/// pixel outside the image. Identical, bit for bit, to the points of
/// `gazegrasp scan`'s `points.ply`.
pub fn pixel_point(frame: &DepthFrame<'_>, u: usize, v: usize) -> Option<Vec3> {
    let d = frame.image.get(u, v);
    if d == 0 {
        return None;
    }
    let ray = frame.intrinsics.ray(u as f32, v as f32);
    pixel_point_with_ray(&frame.world_from_camera, &ray, d)
}

/// `world_from_camera · p`.
#[inline]
pub fn world_point(pose: &Pose, p_cam: &Vec3) -> Vec3 {
    pose.transform_point(&Point3::from(*p_cam)).coords
}

/// A ray as OctoMap's `computeUpdate` treats it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Where free-space marking stops (the point, or the cut at max range).
    pub end: Vec3,
    /// True when `end` is a measured endpoint (marked occupied).
    pub endpoint: bool,
}

/// OctoMap's max-range rule for one point.
#[inline]
pub fn segment(origin: &Vec3, p: &Vec3, max_range: Option<f64>) -> Segment {
    let Some(maxr) = max_range else {
        return Segment {
            end: *p,
            endpoint: true,
        };
    };
    let d = p - origin;
    // (p - origin).norm(): float squares summed in float, sqrt in double.
    let nsq = d.x * d.x + d.y * d.y + d.z * d.z;
    let norm = libm::sqrt(f64::from(nsq));
    if norm <= maxr {
        return Segment {
            end: *p,
            endpoint: true,
        };
    }
    // normalized(): divide each component by (float) norm; then
    // origin + direction * (float) maxrange.
    let len = norm as f32;
    let dir = if norm > 0.0 {
        Vec3::new(d.x / len, d.y / len, d.z / len)
    } else {
        d
    };
    let m = maxr as f32;
    Segment {
        end: Vec3::new(
            origin.x + dir.x * m,
            origin.y + dir.y * m,
            origin.z + dir.z * m,
        ),
        endpoint: false,
    }
}

/// Checks a frame and the options before integration.
pub(crate) fn check_frame(
    frame: &DepthFrame<'_>,
    opts: &ScanOptions,
) -> Result<(), IntegrateError> {
    frame
        .intrinsics
        .validate()
        .map_err(IntegrateError::Camera)?;
    frame
        .image
        .check_matches(&frame.intrinsics)
        .map_err(IntegrateError::Depth)?;
    if !pose_is_finite(&frame.world_from_camera) {
        return Err(IntegrateError::BadPose);
    }
    check_options(opts)
}

pub(crate) fn check_options(opts: &ScanOptions) -> Result<(), IntegrateError> {
    if let Some(r) = opts.max_range {
        if !(r.is_finite() && r > 0.0) {
            return Err(IntegrateError::BadOptions);
        }
    }
    Ok(())
}

/// The point a no-return pixel stands for when `no_return_as_free` is set: a
/// point along its ray beyond the max range, which the max-range rule cuts.
#[inline]
pub(crate) fn no_return_point(pose: &Pose, ray: &Vec3, max_range: f64) -> Vec3 {
    let t = (2.0 * max_range) as f32;
    world_point(pose, &(ray * t))
}

/// A source of points for the ray caster: a slice, or the pixels of a frame.
pub trait PointSource {
    /// Calls `f` on every point in a fixed order.
    fn for_each_point<F: FnMut(Vec3)>(&self, f: F);
}

impl PointSource for [Vec3] {
    fn for_each_point<F: FnMut(Vec3)>(&self, mut f: F) {
        for p in self {
            f(*p);
        }
    }
}

/// The points of a depth frame in row-major pixel order, with the
/// no-return rule of [`ScanOptions`].
pub struct FramePoints<'f, 'a> {
    /// The frame.
    pub frame: &'f DepthFrame<'a>,
    /// The options (max range, no-return rule).
    pub opts: ScanOptions,
}

impl PointSource for FramePoints<'_, '_> {
    fn for_each_point<F: FnMut(Vec3)>(&self, mut f: F) {
        let k: &Intrinsics = &self.frame.intrinsics;
        let pose = &self.frame.world_from_camera;
        let free_rays = match self.opts.max_range {
            Some(r) if self.opts.no_return_as_free => Some(r),
            _ => None,
        };
        let w = self.frame.image.width() as usize;
        for (i, &d) in self.frame.image.data().iter().enumerate() {
            let (u, v) = (i % w, i / w);
            if d == 0 && free_rays.is_none() {
                continue;
            }
            let ray = k.ray(u as f32, v as f32);
            match (pixel_point_with_ray(pose, &ray, d), free_rays) {
                (Some(p), _) => f(p),
                (None, Some(r)) => f(no_return_point(pose, &ray, r)),
                (None, None) => {}
            }
        }
    }
}
