//! Perception: from a depth frame to the object cloud Γ with surface features
//! (paper, Section III: Γ_t = Γ_{t−1} ⊎ segmented(γ), Eq. 1 and Algorithm 1).
//!
//! The pipeline per view, each stage over caller-owned storage:
//!
//! 1. [`backproject`]: the depth frame becomes an organised grid of world-frame
//!    points γ ([`Scan`]), with lens distortion removed.
//! 2. [`mod@segment`]: `segmented(γ)` — RANSAC + least-squares table plane, points
//!    above it inside the workspace crop box ([`Label`] per grid slot).
//! 3. [`cloud`]: `Γ ⊎ segmented(γ)` — voxel-grid union into the fixed-capacity
//!    [`ObjectCloud`], remembering the views that saw each point.
//! 4. [`spatial`] + [`features`]: a heap-free spatial index over Γ, then a
//!    [`SurfacePoint`](crate::surface::SurfacePoint) (normal, k1, k2, d1) per
//!    point for the grasp planner.
//!
//! [`integrate_frame`] runs stages 1–3 for one view; features are recomputed
//! over the whole cloud when the planner needs them ([`compute_features`]).
//! [`synthetic`] renders analytic scenes with Carmine-like noise for tests and
//! benchmarks.

pub mod backproject;
pub mod cloud;
pub mod cluster;
pub mod features;
mod linalg;
pub mod segment;
pub mod spatial;
pub mod synthetic;

pub use backproject::{BackprojectConfig, BackprojectError, RayTable, Scan};
pub use cloud::{CloudError, CloudPoint, MergeReport, ObjectCloud, ViewId, ViewSet};
pub use cluster::{ClusterConfig, ClusterError, ClusterReport, filter_clusters};
pub use features::{FeatureConfig, FeatureError, FeatureReport, compute_features};
pub use segment::{Label, Plane, SegmentConfig, SegmentError, Segmentation, TablePlane, segment};
pub use spatial::{IndexEntry, IndexError, Neighbour, SpatialIndex};

use crate::depth::DepthFrame;
use crate::rng::Prng;

/// Configuration of one view's integration (stages 1–3).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PerceptionConfig {
    /// Back-projection options.
    pub backproject: BackprojectConfig,
    /// Segmentation options (including the workspace crop box).
    pub segment: SegmentConfig,
}

/// Any error of [`integrate_frame`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PerceptionError {
    /// The frame was rejected; nothing changed.
    Backproject(BackprojectError),
    /// No table plane; the cloud is unchanged.
    Segment(SegmentError),
    /// The merge failed or ran out of capacity (see [`CloudError`]).
    Cloud(CloudError),
}

impl core::fmt::Display for PerceptionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PerceptionError::Backproject(e) => write!(f, "back-projection: {e}"),
            PerceptionError::Segment(e) => write!(f, "segmentation: {e}"),
            PerceptionError::Cloud(e) => write!(f, "object cloud: {e}"),
        }
    }
}

impl core::error::Error for PerceptionError {}

impl From<BackprojectError> for PerceptionError {
    fn from(e: BackprojectError) -> Self {
        PerceptionError::Backproject(e)
    }
}
impl From<SegmentError> for PerceptionError {
    fn from(e: SegmentError) -> Self {
        PerceptionError::Segment(e)
    }
}
impl From<CloudError> for PerceptionError {
    fn from(e: CloudError) -> Self {
        PerceptionError::Cloud(e)
    }
}

/// What [`integrate_frame`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameReport {
    /// Valid points of the scan.
    pub scan_points: usize,
    /// The segmentation.
    pub segmentation: Segmentation,
    /// The merge.
    pub merge: MergeReport,
}

/// `Γ ← Γ ⊎ segmented(γ)` for one frame seen from view `view`: back-projects
/// into `scan`, segments into `labels` (drawing RANSAC samples from `rng`;
/// `scratch` of [`SegmentConfig::scratch_len`] values, 38 400 at 640×480) and
/// merges the object points into `cloud`. A rejected frame or a failed
/// segmentation leaves `cloud` untouched; running out of capacity returns
/// [`CloudError::Full`] with the cloud valid and holding what fitted.
#[allow(clippy::too_many_arguments)]
pub fn integrate_frame(
    frame: &DepthFrame<'_>,
    view: ViewId,
    cfg: &PerceptionConfig,
    rays: Option<&RayTable<'_>>,
    rng: &mut Prng,
    scan: &mut Scan<'_>,
    labels: &mut [Label],
    scratch: &mut [f32],
    cloud: &mut ObjectCloud<'_>,
) -> Result<FrameReport, PerceptionError> {
    let scan_points = scan.backproject(frame, &cfg.backproject, rays)?;
    let segmentation = segment(scan, &cfg.segment, rng, labels, scratch)?;
    let merge = cloud.merge_scan(scan, labels, view)?;
    Ok(FrameReport {
        scan_points,
        segmentation,
        merge,
    })
}

#[cfg(test)]
mod tests;
