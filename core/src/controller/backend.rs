//! What the state machine asks of the maths: the [`Backend`] trait.
//!
//! The controller ([`super::Controller`]) holds the paper's bookkeeping — the
//! visited views V, the trajectory list T, the latest grasp (τ, Ω), the phase
//! and its stop rules — and nothing else. Everything numeric lives behind this
//! trait: merging a frame into Γ and Λ, `findGrasp(Γ, G)`, the utilities u1 and
//! u2, and p(τ | Λ). The production implementation composes the octree, the
//! object cloud, the grasp planner and the view-selection modules over
//! caller-owned storage; tests substitute scripted fakes so each transition of
//! Algorithm 5 can be checked from a fixture state.
//!
//! Grasps are stored by the backend and named by [`GraspId`]; the controller
//! tells the backend when one leaves T so its slot can be reused.

use crate::depth::DepthFrame;
use crate::math::Pose;
use crate::rng::Prng;
use crate::snapshot::{Reader, SnapshotError, Writer};

/// Index of a view in the candidate set Ξ.
pub type ViewId = u8;

/// Largest supported |Ξ|.
pub const MAX_VIEWS: usize = 64;

/// A set of views of Ξ (bit k set ⇔ view k in the set).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
pub struct ViewMask(pub u64);

impl ViewMask {
    /// The empty set.
    pub const EMPTY: ViewMask = ViewMask(0);

    /// All of the first `n` views (n clamped to [`MAX_VIEWS`]).
    pub fn first(n: usize) -> ViewMask {
        if n >= MAX_VIEWS {
            ViewMask(u64::MAX)
        } else {
            ViewMask((1u64 << n) - 1)
        }
    }

    /// True when `v` is in the set.
    pub fn contains(self, v: ViewId) -> bool {
        (v as usize) < MAX_VIEWS && self.0 & (1u64 << v) != 0
    }

    /// Adds `v` (ignored when out of range).
    pub fn insert(&mut self, v: ViewId) {
        if (v as usize) < MAX_VIEWS {
            self.0 |= 1u64 << v;
        }
    }

    /// Number of views in the set.
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// True when the set is empty.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Set difference `self − other`.
    pub fn minus(self, other: ViewMask) -> ViewMask {
        ViewMask(self.0 & !other.0)
    }

    /// The views in the set, ascending.
    pub fn iter(self) -> impl Iterator<Item = ViewId> {
        (0..MAX_VIEWS as u8).filter(move |&v| self.contains(v))
    }

    /// The `k`-th view of the set in ascending order.
    pub fn nth(self, k: usize) -> Option<ViewId> {
        self.iter().nth(k)
    }
}

/// A grasp held by the backend: a trajectory τ with its contacts Ω and finger
/// normals F_τ.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct GraspId(pub u16);

/// Which utility to evaluate over the candidate views.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Utility {
    /// u1(ξ, Ω, τ) of Eq 5 for the grasp's contacts and finger normals; z_i
    /// (Eq 3) is taken over the visited views.
    Contact(GraspId),
    /// u2 of Eq 13 over the visible part of Λ_object (the voxels in the bounding
    /// box of Γ).
    ObjectGain,
    /// u2 over the visible part of Λc, the voxels swept by the grasp's hand
    /// along τ (Eq 17).
    SafetyGain(GraspId),
}

/// What one integrated frame did.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameReport {
    /// Object points segmented from the frame.
    pub object_points: u32,
    /// Points in Γ after the merge.
    pub cloud_points: u32,
    /// Octree nodes in use after the update.
    pub map_nodes: u32,
    /// True when some store was full and part of the frame was dropped (the
    /// stores stay valid; the trial continues degraded).
    pub degraded: bool,
}

/// A grasp the planner found.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GraspReport {
    /// Its handle.
    pub id: GraspId,
    /// The planner's score (log-likelihood; higher is better).
    pub score: f32,
    /// Number of contacts in Ω.
    pub contacts: u16,
    /// Ranked candidates the planner produced (of the chosen type; the
    /// repair tier's included, `Candidate::repaired`).
    pub candidates: u16,
}

/// Errors a backend reports. The controller maps each to a [`super::FailReason`]
/// or, for frame errors, treats the frame as a failed capture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendError {
    /// The frame is unusable (wrong size, no valid pixel, bad pose); nothing
    /// was integrated.
    BadFrame,
    /// A store is full and nothing useful could be done.
    Capacity,
    /// The grasp id is not held.
    UnknownGrasp,
    /// The view id is outside Ξ.
    UnknownView,
    /// Any other failure.
    Internal,
}

impl core::fmt::Display for BackendError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            BackendError::BadFrame => "frame unusable",
            BackendError::Capacity => "store full",
            BackendError::UnknownGrasp => "unknown grasp",
            BackendError::UnknownView => "unknown view",
            BackendError::Internal => "internal failure",
        })
    }
}

impl core::error::Error for BackendError {}

/// Map statistics for the console's `map` command.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapStats {
    /// Octree nodes in use.
    pub nodes: u32,
    /// Bytes of the nodes in use.
    pub bytes: u32,
    /// Node capacity of the pool.
    pub capacity: u32,
    /// Points in Γ.
    pub cloud_points: u32,
    /// Map resolution in metres.
    pub resolution: f32,
}

/// What [`Backend::integrate_and_plan`] gives: the frame's report and the
/// plan's outcome (as [`Backend::find_grasp`] gives it).
pub type PlannedFrame = (FrameReport, Result<Option<GraspReport>, BackendError>);

/// The numeric side of the controller. See the module docs.
pub trait Backend {
    /// |Ξ| (at most [`MAX_VIEWS`]).
    fn view_count(&self) -> usize;

    /// The camera pose of view `v` (`world_from_camera`).
    fn view_pose(&self, v: ViewId) -> Option<Pose>;

    /// Γ ← Γ ⊎ segmented(γ) and Λ ← updateOcTree(Λ, γ, ξ): integrates a frame
    /// captured from view `v`. On `Err` nothing was integrated.
    fn integrate(
        &mut self,
        v: ViewId,
        frame: &DepthFrame<'_>,
        rng: &mut Prng,
    ) -> Result<FrameReport, BackendError>;

    /// findGrasp(Γ, G) on the current Γ. `Ok(None)` when no grasp is found
    /// (a normal outcome). A found grasp occupies a slot until released.
    fn find_grasp(&mut self, rng: &mut Prng) -> Result<Option<GraspReport>, BackendError>;

    /// [`Backend::integrate`] and then, when it succeeded, [`Backend::find_grasp`]
    /// with `planner_rng`: what a phase-1 frame asks for. The result is the
    /// frame's report and the plan's outcome; on `Err` nothing was
    /// integrated and nothing planned. A backend may run parts of the two at
    /// once where they are independent (the occupancy map's update and the
    /// plan on Γ), provided the result is what the two calls in turn give;
    /// the default makes the two calls in turn.
    fn integrate_and_plan(
        &mut self,
        v: ViewId,
        frame: &DepthFrame<'_>,
        rng: &mut Prng,
        planner_rng: &mut Prng,
    ) -> Result<PlannedFrame, BackendError> {
        let report = self.integrate(v, frame, rng)?;
        Ok((report, self.find_grasp(planner_rng)))
    }

    /// The grasp left T (or was superseded); its slot may be reused.
    fn release_grasp(&mut self, id: GraspId);

    /// Writes the utility of every view in `candidates` into `out[view]`
    /// (other entries are left alone). `visited` is V, for z_i of Eq 3.
    fn utilities(
        &mut self,
        which: Utility,
        candidates: ViewMask,
        visited: ViewMask,
        out: &mut [f32; MAX_VIEWS],
    ) -> Result<(), BackendError>;

    /// p(τ | Λ) = p_collision of Eq 15 for the grasp's trajectory.
    fn p_collision(&mut self, id: GraspId) -> Result<f32, BackendError>;

    /// κ of Eq 16, ln(1 − p(τ | Λ)) ≤ 0, for the grasp's trajectory: the
    /// order of [`Backend::p_collision`] without its saturation, so that
    /// trajectories whose p rounds to 1.0 in `f32` (κ below ≈ −17: a few
    /// dozen unseen voxels on the path) still compare. By default derived
    /// from `p_collision` (−∞ at p = 1, so those all tie).
    fn collision_log(&mut self, id: GraspId) -> Result<f64, BackendError> {
        let p = self.p_collision(id)?;
        Ok(if p.is_finite() {
            libm::log(1.0 - (p as f64).clamp(0.0, 1.0))
        } else {
            f64::NEG_INFINITY
        })
    }

    /// The grasp planner's verdict, made when it planned the grasp, on
    /// whether the grasp's contacts hold the object (the planner's hold
    /// test); `None` when it made none (no test, or no such grasp). The
    /// controller uses it with [`super::Config::hold_verdict`].
    fn predicted_to_hold(&self, _id: GraspId) -> Option<bool> {
        None
    }

    /// Map and cloud statistics.
    fn map_stats(&self) -> MapStats;

    /// Forgets Γ, Λ and every grasp (a new trial).
    fn reset(&mut self);

    /// An upper bound of the bytes [`Backend::save`] writes with this
    /// backend's capacities (0 when it cannot be checkpointed).
    fn snapshot_bound(&self) -> usize {
        0
    }

    /// Writes Γ, Λ, Ω and every held grasp into a checkpoint (see
    /// [`crate::snapshot`]). The default refuses: a backend that cannot be
    /// checkpointed says so.
    fn save(&self, w: &mut Writer<'_>) -> Result<(), SnapshotError> {
        let _ = w;
        Err(SnapshotError::Unsupported)
    }

    /// Reads back what [`Backend::save`] wrote. On `Err` the backend's state
    /// is unspecified but valid; the controller then resets it.
    fn restore(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        let _ = r;
        Err(SnapshotError::Unsupported)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_mask_set_operations() {
        let all = ViewMask::first(34);
        assert_eq!(all.len(), 34);
        let mut v = ViewMask::EMPTY;
        v.insert(0);
        v.insert(5);
        v.insert(200); // ignored
        assert_eq!(v.len(), 2);
        let rest = all.minus(v);
        assert_eq!(rest.len(), 32);
        assert!(!rest.contains(5) && rest.contains(6));
        assert_eq!(rest.nth(0), Some(1));
        assert_eq!(ViewMask::first(64).len(), 64);
        assert!(!v.contains(63));
    }
}
