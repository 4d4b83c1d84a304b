//! The hand trait and the joint layout of the DLR/HIT II hand.
//!
//! The hand has five identical fingers, each with four joints and three
//! degrees of freedom (DOMAIN.md, after Liu et al. 2008 and Golem's model):
//! J1 abduction, J2 proximal flexion, J3 middle flexion, and J4 distal
//! flexion coupled 1:1 to J3. The trait speaks in the 15 controllable DOF,
//! a [`Joints`] vector in radians ordered finger by finger — thumb, index,
//! middle, ring, little — and within a finger (J1, J2, J3): the order of the
//! core's `HandConfig::to_flat` (the layout constants are the core's). [`couple`] and
//! [`uncouple`] convert from and to the full 20-joint configuration (with J4),
//! enforcing the coupling J4 = J3.
//!
//! Like every trait here the calls are non-blocking: [`Hand::set_targets`]
//! hands the driver new set points that its control cycle sends;
//! [`Hand::feedback`] returns the latest state it received.

pub use gazegrasp_core::hand::kinematics::{
    DOF, DOF_PER_FINGER, FINGERS, Finger, HandConfig, JOINTS_PER_FINGER,
};
use gazegrasp_core::hand::kinematics::{JOINT_MAX, JOINT_MIN, JOINT_VELOCITY_MAX};

/// The 15 controllable joint angles (or velocities, torques) of the hand,
/// index `finger * 3 + j` with `finger` in [`Finger`] order and `j` 0 = J1
/// abduction, 1 = J2 proximal, 2 = J3 middle (J4 follows J3).
pub type Joints = [f32; DOF];

/// The full configuration: per finger (J1, J2, J3, J4).
pub type FullJoints = [[f32; JOINTS_PER_FINGER]; FINGERS];

/// Lower and upper limit of each of the three DOF of a finger, radians
/// (DOMAIN.md: J1 ±15°, J2 0…85°, J3 = J4 0…65°).
pub const JOINT_LIMITS: [(f32, f32); DOF_PER_FINGER] = [
    (JOINT_MIN[0], JOINT_MAX[0]),
    (JOINT_MIN[1], JOINT_MAX[1]),
    (JOINT_MIN[2], JOINT_MAX[2]),
];

/// Largest joint speed, rad/s (DOMAIN.md: 360°/s).
pub const MAX_VELOCITY: f32 = JOINT_VELOCITY_MAX;

/// The limits of DOF `i` of [`Joints`].
pub fn limits(i: usize) -> (f32, f32) {
    JOINT_LIMITS[i % DOF_PER_FINGER]
}

/// The 15-DOF vector of a full configuration. The coupling is enforced by
/// taking J3 and ignoring J4 (the hand cannot hold J4 ≠ J3).
pub fn couple(full: &FullJoints) -> Joints {
    let mut j = [0.0; DOF];
    for (f, finger) in full.iter().enumerate() {
        j[f * DOF_PER_FINGER..(f + 1) * DOF_PER_FINGER].copy_from_slice(&finger[..DOF_PER_FINGER]);
    }
    j
}

/// The full configuration of a 15-DOF vector, J4 = J3.
pub fn uncouple(j: &Joints) -> FullJoints {
    let mut full = [[0.0; JOINTS_PER_FINGER]; FINGERS];
    for (f, finger) in full.iter_mut().enumerate() {
        let d = &j[f * DOF_PER_FINGER..(f + 1) * DOF_PER_FINGER];
        *finger = [d[0], d[1], d[2], d[2]];
    }
    full
}

/// Kinds of hand failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// A target is not finite.
    InvalidTarget,
    /// Feedback stopped for longer than the watchdog allows; the hand is
    /// holding and refuses motion until reset.
    Watchdog,
    /// The controller reports that no hand is connected.
    NoHand,
    /// The controller reports commands arriving on the wrong port.
    WrongPort,
    /// The controller reports another fault (brake, emergency stop, drive).
    Fault,
    /// The link to the controller failed (socket error).
    Communication,
    /// No feedback has been received yet.
    NoFeedback,
    /// Any other failure.
    Other,
}

impl core::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ErrorKind::InvalidTarget => "hand target is not finite",
            ErrorKind::Watchdog => "hand feedback timed out; holding",
            ErrorKind::NoHand => "hand controller reports no hand",
            ErrorKind::WrongPort => "hand controller reports the wrong port",
            ErrorKind::Fault => "hand controller fault",
            ErrorKind::Communication => "hand link failed",
            ErrorKind::NoFeedback => "no hand feedback yet",
            ErrorKind::Other => "hand failure",
        })
    }
}

impl core::error::Error for ErrorKind {}

device_error_type!(ErrorKind, "a hand");

/// Set points for the 15 DOF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointTargets {
    /// Target angles, radians. Clamped by the driver to [`JOINT_LIMITS`].
    pub position: Joints,
    /// Largest speed towards each target, rad/s (≥ 0). Clamped by the driver
    /// to [`MAX_VELOCITY`].
    pub velocity: Joints,
}

impl JointTargets {
    /// Position targets approached at `speed` rad/s on every joint.
    pub fn new(position: Joints, speed: f32) -> JointTargets {
        JointTargets {
            position,
            velocity: [speed; DOF],
        }
    }

    /// True when every number is finite and no speed is negative.
    pub fn is_valid(&self) -> bool {
        self.position.iter().all(|p| p.is_finite())
            && self.velocity.iter().all(|v| v.is_finite() && *v >= 0.0)
    }
}

/// The latest measured state of the hand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandFeedback {
    /// Joint angles, radians.
    pub position: Joints,
    /// Joint speeds, rad/s.
    pub velocity: Joints,
    /// Joint torques, N·m.
    pub torque: Joints,
    /// Which fingers' drives are enabled.
    pub enabled: [bool; FINGERS],
}

/// A dexterous hand.
pub trait Hand: ErrorType {
    /// Sets new joint targets. Rejects non-finite targets
    /// ([`ErrorKind::InvalidTarget`]) and refuses while faulted; clamping to
    /// the joint and speed limits is the driver's job.
    fn set_targets(&mut self, targets: &JointTargets) -> Result<(), Self::Error>;

    /// Holds the current position (stop), whatever the state.
    fn hold(&mut self) -> Result<(), Self::Error>;

    /// The latest feedback; an error when the hand is faulted or has sent none.
    fn feedback(&mut self) -> Result<HandFeedback, Self::Error>;

    /// Clears a fault (watchdog, controller fault) so that motion is accepted
    /// again; the hand keeps holding until the next [`Hand::set_targets`].
    fn reset(&mut self) -> Result<(), Self::Error>;
}

impl<T: Hand + ?Sized> Hand for &mut T {
    fn set_targets(&mut self, targets: &JointTargets) -> Result<(), Self::Error> {
        T::set_targets(self, targets)
    }
    fn hold(&mut self) -> Result<(), Self::Error> {
        T::hold(self)
    }
    fn feedback(&mut self) -> Result<HandFeedback, Self::Error> {
        T::feedback(self)
    }
    fn reset(&mut self) -> Result<(), Self::Error> {
        T::reset(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn couple_enforces_distal_equals_middle() {
        let mut full = [[0.0; 4]; 5];
        for (f, finger) in full.iter_mut().enumerate() {
            *finger = [0.1 * f as f32, 0.2, 0.3, 0.9];
        }
        let j = couple(&full);
        assert_eq!(j[3 * 2..3 * 2 + 3], [0.2, 0.2, 0.3]);
        let back = uncouple(&j);
        for finger in &back {
            assert_eq!(finger[3], finger[2]);
        }
        assert_eq!(back[4][0], 0.4);
    }

    #[test]
    fn limits_repeat_per_finger() {
        assert_eq!(limits(0), limits(12));
        assert_eq!(limits(4), (0.0, 1.4835));
        assert_eq!(limits(14), (0.0, 1.1345));
    }

    #[test]
    fn targets_validity() {
        assert!(JointTargets::new([0.1; 15], 1.0).is_valid());
        assert!(!JointTargets::new([0.1; 15], -1.0).is_valid());
        let mut t = JointTargets::new([0.0; 15], 1.0);
        t.position[3] = f32::NAN;
        assert!(!t.is_valid());
    }
}
