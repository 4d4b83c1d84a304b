//! The arm trait: the robot arm that carries the wrist camera and the hand.
//!
//! Two kinds of motion, both started by one call and then polled so a sans-IO
//! runner never waits: a point-to-point move that brings the *camera* to a
//! view pose ξ (`world_from_camera`, the pose the core's view selection
//! outputs), and the reach-to-grasp trajectory τ, a timed sequence of
//! [`Waypoint`]s for the *hand* frame. Which kinematic chain, hand–eye
//! calibration and planner connect them is the implementation's business.

use crate::hand::Joints;
use gazegrasp_core::math::Pose;

/// Kinds of arm failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// A target is not finite or otherwise malformed (e.g. waypoint times not
    /// increasing, empty trajectory).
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

/// One point of a reach-to-grasp trajectory τ.
///
/// The arm follows `world_from_hand`; `joints` is the hand configuration τ
/// calls for at the same time. A runner streams `joints` (interpolated with
/// [`interpolate`]) to the [`crate::hand::Hand`] as the arm moves; a simulated
/// arm that owns its hand may use them directly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Waypoint {
    /// Seconds from the start of the trajectory; strictly increasing along τ.
    pub t: f32,
    /// Pose of the hand (palm) frame in the world.
    pub world_from_hand: Pose,
    /// Hand joint angles at this point, radians (see [`crate::hand`]).
    pub joints: Joints,
}

/// The state of τ at time `t` seconds: wrist pose interpolated linearly in
/// translation and by slerp in rotation, joints linearly. Before the first
/// waypoint it is the first, after the last the last; `None` for an empty
/// trajectory or a non-finite `t`.
pub fn interpolate(tau: &[Waypoint], t: f32) -> Option<Waypoint> {
    let first = tau.first()?;
    if !t.is_finite() {
        return None;
    }
    if t <= first.t {
        return Some(Waypoint { t, ..*first });
    }
    for pair in tau.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        if t <= b.t {
            let span = b.t - a.t;
            let s = if span > 0.0 { (t - a.t) / span } else { 1.0 };
            let tr = a
                .world_from_hand
                .translation
                .vector
                .lerp(&b.world_from_hand.translation.vector, s);
            let rot = a
                .world_from_hand
                .rotation
                .try_slerp(&b.world_from_hand.rotation, s, 1e-6)
                .unwrap_or(if s < 0.5 {
                    a.world_from_hand.rotation
                } else {
                    b.world_from_hand.rotation
                });
            let mut joints = a.joints;
            for (j, (ja, jb)) in joints.iter_mut().zip(a.joints.iter().zip(b.joints.iter())) {
                *j = ja + (jb - ja) * s;
            }
            return Some(Waypoint {
                t,
                world_from_hand: Pose::from_parts(tr.into(), rot),
                joints,
            });
        }
    }
    let last = tau.last()?;
    Some(Waypoint { t, ..*last })
}

/// Checks a trajectory: non-empty, every number finite, times strictly
/// increasing. Implementations call it before moving.
pub fn validate_trajectory(tau: &[Waypoint]) -> Result<(), ErrorKind> {
    if tau.is_empty() {
        return Err(ErrorKind::InvalidTarget);
    }
    let mut last_t = f32::NEG_INFINITY;
    for w in tau {
        let finite = w.t.is_finite()
            && gazegrasp_core::math::pose_is_finite(&w.world_from_hand)
            && w.joints.iter().all(|j| j.is_finite());
        if !finite || !(w.t > last_t) {
            return Err(ErrorKind::InvalidTarget);
        }
        last_t = w.t;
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
    /// waypoints, see [`Waypoint`]). Returns at once; poll
    /// [`Arm::poll_arrived`].
    fn start_trajectory(&mut self, tau: &[Waypoint]) -> Result<(), Self::Error>;

    /// `Ok(true)` once the last started motion (move or trajectory) has
    /// finished and the arm is still; `Ok(false)` while it is under way.
    /// An arm that was never commanded has arrived. A motion that failed
    /// reports its error here.
    fn poll_arrived(&mut self) -> Result<bool, Self::Error>;

    /// The measured pose of the camera in the world, for tagging depth frames.
    fn camera_pose(&mut self) -> Result<Pose, Self::Error>;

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
    fn stop(&mut self) -> Result<(), Self::Error> {
        T::stop(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazegrasp_core::math::{Rot3, Vec3};

    fn wp(t: f32, x: f32, angle: f32, j: f32) -> Waypoint {
        Waypoint {
            t,
            world_from_hand: Pose::from_parts(
                Vec3::new(x, 0.0, 0.0).into(),
                Rot3::from_axis_angle(&Vec3::z_axis(), angle),
            ),
            joints: [j; 15],
        }
    }

    #[test]
    fn interpolate_midpoint_and_ends() {
        let tau = [wp(0.0, 0.0, 0.0, 0.0), wp(2.0, 1.0, 1.0, 0.5)];
        let m = interpolate(&tau, 1.0).unwrap();
        assert!((m.world_from_hand.translation.vector.x - 0.5).abs() < 1e-6);
        assert!((m.world_from_hand.rotation.angle() - 0.5).abs() < 1e-5);
        assert!(m.joints.iter().all(|&j| (j - 0.25).abs() < 1e-6));
        assert_eq!(interpolate(&tau, -1.0).unwrap().joints, [0.0; 15]);
        assert_eq!(interpolate(&tau, 9.0).unwrap().joints, [0.5; 15]);
        assert!(interpolate(&tau, f32::NAN).is_none());
        assert!(interpolate(&[], 0.0).is_none());
    }

    #[test]
    fn validate_rejects_bad_trajectories() {
        assert!(validate_trajectory(&[wp(0.0, 0.0, 0.0, 0.0), wp(1.0, 1.0, 0.0, 0.0)]).is_ok());
        assert_eq!(validate_trajectory(&[]), Err(ErrorKind::InvalidTarget));
        let repeated = [wp(1.0, 0.0, 0.0, 0.0), wp(1.0, 1.0, 0.0, 0.0)];
        assert_eq!(
            validate_trajectory(&repeated),
            Err(ErrorKind::InvalidTarget)
        );
        let nan = [wp(0.0, f32::NAN, 0.0, 0.0)];
        assert_eq!(validate_trajectory(&nan), Err(ErrorKind::InvalidTarget));
        let mut j = wp(0.0, 0.0, 0.0, 0.0);
        j.joints[7] = f32::INFINITY;
        assert_eq!(validate_trajectory(&[j]), Err(ErrorKind::InvalidTarget));
    }
}
