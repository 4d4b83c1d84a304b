//! The arm trait: the robot arm that carries the wrist camera and the hand.
//!
//! Two kinds of motion, both started by one call and then polled so a sans-IO
//! runner never waits: a point-to-point move that brings the *camera* to a
//! view pose ξ (`world_from_camera`, the pose the core's view selection
//! outputs), and the reach-to-grasp trajectory τ, the core's sequence of
//! [`Waypoint`]s for the *hand* frame (`Trajectory::waypoints()`). Which kinematic chain, hand–eye
//! calibration and planner connect them is the implementation's business.

use gazegrasp_core::math::Pose;

/// Kinds of arm failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// A target is not finite or otherwise malformed (e.g. an empty
    /// trajectory).
    InvalidTarget,
    /// The target cannot be reached (outside the workspace, no IK solution).
    Unreachable,
    /// A motion is in progress and the request needs the arm idle.
    Busy,
    /// The arm stopped because it touched something.
    Collision,
    /// The motion did not finish within the implementation's time limit.
    Timeout,
    /// The arm's controller reports a fault (emergency stop, drive error).
    Fault,
    /// The link to the arm's controller failed.
    Communication,
    /// Any other failure.
    Other,
}

impl core::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ErrorKind::InvalidTarget => "arm target is invalid",
            ErrorKind::Unreachable => "arm target is unreachable",
            ErrorKind::Busy => "arm is busy",
            ErrorKind::Collision => "arm collided",
            ErrorKind::Timeout => "arm motion timed out",
            ErrorKind::Fault => "arm controller fault",
            ErrorKind::Communication => "arm link failed",
            ErrorKind::Other => "arm failure",
        })
    }
}

impl core::error::Error for ErrorKind {}

device_error_type!(ErrorKind, "an arm");

/// One point of the reach-to-grasp trajectory τ: the core's waypoint, the
/// hand (palm) pose in the world and the hand configuration there. The arm
/// follows `world_from_hand`; a runner sends `config` to the
/// [`crate::hand::Hand`] as the arm passes each waypoint (a simulated arm
/// that owns its hand may use it directly). Timing is the arm's business.
pub use gazegrasp_core::hand::Waypoint;

/// Checks a trajectory: non-empty and every number finite. Implementations
/// call it before moving.
pub fn validate_trajectory(tau: &[Waypoint]) -> Result<(), ErrorKind> {
    if tau.is_empty() {
        return Err(ErrorKind::InvalidTarget);
    }
    for w in tau {
        let finite = gazegrasp_core::math::pose_is_finite(&w.world_from_hand)
            && w.config.q.iter().flatten().all(|j| j.is_finite());
        if !finite {
            return Err(ErrorKind::InvalidTarget);
        }
    }
    Ok(())
}

/// An arm carrying the wrist camera and the hand.
pub trait Arm: ErrorType {
    /// Starts a move that brings the camera to `world_from_camera`, abandoning
    /// any motion in progress. Returns at once; poll
    /// [`Arm::poll_arrived`].
    fn start_move(&mut self, world_from_camera: &Pose) -> Result<(), Self::Error>;

    /// Starts executing the reach-to-grasp trajectory τ (hand-frame
    /// waypoints, see [`Waypoint`]), reporting a non-finite one as
    /// [`ErrorKind::InvalidTarget`]. Returns at once; poll
    /// [`Arm::poll_arrived`].
    fn start_trajectory(&mut self, tau: &[Waypoint]) -> Result<(), Self::Error>;

    /// `Ok(true)` once the last started motion (move or trajectory) has
    /// finished and the arm is still; `Ok(false)` while it is under way.
    /// An arm that was never commanded has arrived. A motion that failed
    /// reports its error here.
    fn poll_arrived(&mut self) -> Result<bool, Self::Error>;

    /// The measured pose of the camera in the world, for tagging depth frames.
    fn camera_pose(&mut self) -> Result<Pose, Self::Error>;

    /// While a trajectory runs: the index of the waypoint of τ the arm has
    /// most recently passed, so the runner can send that waypoint's hand
    /// configuration. The default reports 0 (the start) until the motion
    /// ends; arms that know their progress override it.
    fn waypoint_index(&mut self) -> Result<usize, Self::Error> {
        Ok(0)
    }

    /// Stops any motion as fast as is safe and holds position.
    fn stop(&mut self) -> Result<(), Self::Error>;
}

impl<T: Arm + ?Sized> Arm for &mut T {
    fn start_move(&mut self, world_from_camera: &Pose) -> Result<(), Self::Error> {
        T::start_move(self, world_from_camera)
    }
    fn start_trajectory(&mut self, tau: &[Waypoint]) -> Result<(), Self::Error> {
        T::start_trajectory(self, tau)
    }
    fn poll_arrived(&mut self) -> Result<bool, Self::Error> {
        T::poll_arrived(self)
    }
    fn camera_pose(&mut self) -> Result<Pose, Self::Error> {
        T::camera_pose(self)
    }
    fn waypoint_index(&mut self) -> Result<usize, Self::Error> {
        T::waypoint_index(self)
    }
    fn stop(&mut self) -> Result<(), Self::Error> {
        T::stop(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazegrasp_core::hand::HandConfig;
    use gazegrasp_core::math::{Rot3, Vec3};

    fn wp(x: f32) -> Waypoint {
        Waypoint {
            world_from_hand: Pose::from_parts(Vec3::new(x, 0.0, 0.0).into(), Rot3::identity()),
            config: HandConfig::OPEN,
        }
    }

    #[test]
    fn validate_rejects_bad_trajectories() {
        assert!(validate_trajectory(&[wp(0.0), wp(1.0)]).is_ok());
        assert_eq!(validate_trajectory(&[]), Err(ErrorKind::InvalidTarget));
        assert_eq!(
            validate_trajectory(&[wp(f32::NAN)]),
            Err(ErrorKind::InvalidTarget)
        );
        let mut j = wp(0.0);
        j.config.q[3][1] = f32::INFINITY;
        assert_eq!(
            validate_trajectory(&[wp(0.0), j]),
            Err(ErrorKind::InvalidTarget)
        );
    }
}
