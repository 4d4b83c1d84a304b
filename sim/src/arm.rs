//! The simulated arm carrying the wrist camera, and the simulator's virtual
//! clock.
//!
//! [`SimClock`] is a shared virtual time (microseconds) that the test or
//! evaluation loop advances; every simulated device reads the same clock, so a
//! trial is deterministic and runs as fast as the host allows. [`SimArm`]
//! moves the camera to a requested `world_from_camera` pose along a straight
//! line with a slerped orientation; the motion takes
//! max(distance / linear speed, angle / angular speed) plus a settling time,
//! and the arm reports arrival once the clock has passed that time. Poses can
//! be marked unreachable (one by one, or everything outside a reach sphere):
//! asking for one is a typed error and the arm stays where it is. It
//! implements the hal's [`gazegrasp_hal::arm::Arm`] trait: a reach-to-grasp
//! trajectory τ moves the hand through its waypoints with the camera fixed
//! in the hand frame ([`ArmConfig::hand_from_camera`]).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use gazegrasp_core::clock::Instant;
use gazegrasp_core::math::{Pose, Vec3, pose_is_finite};
use gazegrasp_hal::arm::{self as hal_arm, Waypoint};
use gazegrasp_hal::time as hal_time;

/// Shared virtual time. Clones share the same clock.
#[derive(Clone, Debug, Default)]
pub struct SimClock(Arc<AtomicU64>);

impl SimClock {
    /// A clock at `start`.
    pub fn new(start: Instant) -> SimClock {
        SimClock(Arc::new(AtomicU64::new(start.as_micros())))
    }

    /// The current virtual time.
    pub fn now(&self) -> Instant {
        Instant::from_micros(self.0.load(Ordering::SeqCst))
    }

    /// Advances the clock by `d`.
    pub fn advance(&self, d: Duration) {
        let us = d.as_micros().min(u64::MAX as u128) as u64;
        let _ = self
            .0
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |t| {
                Some(t.saturating_add(us))
            });
    }

    /// Moves the clock forward to `t` (never backward).
    pub fn set(&self, t: Instant) {
        self.0.fetch_max(t.as_micros(), Ordering::SeqCst);
    }

    /// Puts the clock at `t`, backward too: only for resuming a whole
    /// simulated rig from a checkpoint, when every device is idle.
    pub fn rewind(&self, t: Instant) {
        self.0.store(t.as_micros(), Ordering::SeqCst);
    }
}

impl hal_time::ErrorType for SimClock {
    type Error = core::convert::Infallible;
}

impl hal_time::Clock for SimClock {
    fn now(&mut self) -> Result<Instant, Self::Error> {
        Ok(SimClock::now(self))
    }
}

/// How the simulated arm moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmConfig {
    /// Camera speed along the straight line, m/s.
    pub linear_speed_mps: f32,
    /// Rotation speed, rad/s.
    pub angular_speed_radps: f32,
    /// Settling time added to every motion, s.
    pub settle_s: f32,
    /// When set, `(centre, radius)`: camera positions farther than `radius`
    /// from `centre` are unreachable.
    pub reach: Option<(Vec3, f32)>,
    /// The camera's pose in the hand frame, used while following τ. The hal
    /// does not fix it; the default puts the camera 10 cm behind the palm
    /// (−y, against the fingers' +y) and 6 cm above it (+z), looking along +y.
    pub hand_from_camera: Pose,
}

impl Default for ArmConfig {
    /// 0.25 m/s, 1 rad/s, 0.3 s settling, unlimited reach.
    fn default() -> ArmConfig {
        ArmConfig {
            linear_speed_mps: 0.25,
            angular_speed_radps: 1.0,
            settle_s: 0.3,
            reach: None,
            hand_from_camera: gazegrasp_core::math::look_at(
                Vec3::new(0.0, -0.10, 0.06),
                Vec3::new(0.0, 0.5, 0.06),
                Vec3::z(),
            ),
        }
    }
}

/// Errors of the simulated arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmError {
    /// The target was marked unreachable or lies outside the reach sphere.
    Unreachable,
    /// The target or a waypoint is not finite, or τ is empty.
    InvalidTarget,
}

impl core::fmt::Display for ArmError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ArmError::Unreachable => "simulated arm: target is unreachable",
            ArmError::InvalidTarget => "simulated arm: target is not finite (or τ is empty)",
        })
    }
}

impl std::error::Error for ArmError {}

impl hal_arm::Error for ArmError {
    fn kind(&self) -> hal_arm::ErrorKind {
        match self {
            ArmError::Unreachable => hal_arm::ErrorKind::Unreachable,
            ArmError::InvalidTarget => hal_arm::ErrorKind::InvalidTarget,
        }
    }
}

/// One timed segment of camera motion.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    from: Pose,
    to: Pose,
    start: Instant,
    end: Instant,
}

#[derive(Clone, Debug)]
struct ArmState {
    rest: Pose,
    segments: Vec<Segment>,
    settle_until: Instant,
}

impl ArmState {
    fn pose_at(&self, now: Instant) -> Pose {
        for s in &self.segments {
            if now < s.end {
                if now <= s.start {
                    return s.from;
                }
                let span = s.end.saturating_duration_since(s.start).as_secs_f32();
                let f = now.saturating_duration_since(s.start).as_secs_f32() / span.max(1e-9);
                return s.from.lerp_slerp(&s.to, f.clamp(0.0, 1.0));
            }
        }
        self.rest
    }

    fn segment_index_at(&self, now: Instant) -> usize {
        self.segments.iter().take_while(|s| now >= s.end).count()
    }
}

/// A handle on the arm's wrist: reads the camera pose at the clock's time.
/// Used by the simulated camera to render from wherever the arm is.
#[derive(Clone, Debug)]
pub struct Wrist {
    state: Arc<Mutex<ArmState>>,
    clock: SimClock,
}

impl Wrist {
    /// The camera pose now, `world_from_camera`.
    pub fn camera_pose(&self) -> Pose {
        let now = self.clock.now();
        match self.state.lock() {
            Ok(s) => s.pose_at(now),
            Err(p) => p.into_inner().pose_at(now),
        }
    }
}

/// The simulated arm. See the module docs.
#[derive(Debug)]
pub struct SimArm {
    config: ArmConfig,
    clock: SimClock,
    state: Arc<Mutex<ArmState>>,
    unreachable: Vec<Pose>,
    last_error: Option<ArmError>,
}

impl SimArm {
    /// An arm at rest with the camera at `start`, reading `clock`.
    pub fn new(config: ArmConfig, clock: SimClock, start: Pose) -> SimArm {
        SimArm {
            config,
            clock,
            state: Arc::new(Mutex::new(ArmState {
                rest: start,
                segments: Vec::new(),
                settle_until: Instant::ZERO,
            })),
            unreachable: Vec::new(),
            last_error: None,
        }
    }

    fn with_state<R>(&self, f: impl FnOnce(&mut ArmState) -> R) -> R {
        match self.state.lock() {
            Ok(mut s) => f(&mut s),
            Err(p) => f(&mut p.into_inner()),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &ArmConfig {
        &self.config
    }

    /// A handle the simulated camera reads its pose from.
    pub fn wrist(&self) -> Wrist {
        Wrist {
            state: self.state.clone(),
            clock: self.clock.clone(),
        }
    }

    /// Marks a camera pose unreachable: any target within 1 mm and 0.01 rad
    /// of it is refused.
    pub fn mark_unreachable(&mut self, pose: Pose) {
        self.unreachable.push(pose);
    }

    /// True when the arm can bring the camera to `target`.
    pub fn is_reachable(&self, target: &Pose) -> bool {
        if self.unreachable.iter().any(|p| {
            (p.translation.vector - target.translation.vector).norm() < 1e-3
                && p.rotation.angle_to(&target.rotation) < 0.01
        }) {
            return false;
        }
        match self.config.reach {
            Some((c, r)) => (target.translation.vector - c).norm() <= r,
            None => true,
        }
    }

    /// How long a motion from `from` to `to` takes, settling included.
    pub fn motion_duration(&self, from: &Pose, to: &Pose) -> Duration {
        Duration::from_secs_f32(self.travel_s(from, to) + self.config.settle_s.max(0.0))
    }

    fn travel_s(&self, from: &Pose, to: &Pose) -> f32 {
        let d = (to.translation.vector - from.translation.vector).norm();
        let a = from.rotation.angle_to(&to.rotation);
        let lin = d / self.config.linear_speed_mps.max(1e-6);
        let ang = a / self.config.angular_speed_radps.max(1e-6);
        lin.max(ang)
    }

    /// Starts moving the camera to `target` from wherever it is now; returns
    /// the arrival time. An unreachable or non-finite target is refused and
    /// the arm keeps doing what it did.
    pub fn move_to(&mut self, target: &Pose) -> Result<Instant, ArmError> {
        if !pose_is_finite(target) {
            return Err(ArmError::InvalidTarget);
        }
        if !self.is_reachable(target) {
            return Err(ArmError::Unreachable);
        }
        let now = self.clock.now();
        let from = self.camera_pose();
        let end = now.saturating_add(Duration::from_secs_f32(self.travel_s(&from, target)));
        let settle = end.saturating_add(Duration::from_secs_f32(self.config.settle_s.max(0.0)));
        self.with_state(|s| {
            s.segments = vec![Segment {
                from,
                to: *target,
                start: now,
                end,
            }];
            s.rest = *target;
            s.settle_until = settle;
        });
        self.last_error = None;
        Ok(settle)
    }

    /// Starts following τ: the hand through each waypoint in turn, the camera
    /// carried at [`ArmConfig::hand_from_camera`]. Returns the arrival time.
    pub fn follow(&mut self, tau: &[Waypoint]) -> Result<Instant, ArmError> {
        hal_arm::validate_trajectory(tau).map_err(|_| ArmError::InvalidTarget)?;
        let now = self.clock.now();
        let mut from = self.camera_pose();
        let mut t = now;
        let mut segs = Vec::with_capacity(tau.len());
        for w in tau {
            let to = w.world_from_hand * self.config.hand_from_camera;
            let end = t.saturating_add(Duration::from_secs_f32(self.travel_s(&from, &to)));
            segs.push(Segment {
                from,
                to,
                start: t,
                end,
            });
            from = to;
            t = end;
        }
        let settle = t.saturating_add(Duration::from_secs_f32(self.config.settle_s.max(0.0)));
        self.with_state(|s| {
            s.segments = segs;
            s.rest = from;
            s.settle_until = settle;
        });
        self.last_error = None;
        Ok(settle)
    }

    /// True once the last motion has ended and settled.
    pub fn has_arrived(&self) -> bool {
        let now = self.clock.now();
        self.with_state(|s| now >= s.settle_until)
    }

    /// The camera pose now (interpolated during a motion).
    pub fn camera_pose(&self) -> Pose {
        let now = self.clock.now();
        self.with_state(|s| s.pose_at(now))
    }

    /// True while a motion is planned or has not settled.
    pub fn is_moving(&self) -> bool {
        !self.has_arrived()
    }

    /// Puts the arm at rest with the camera at `pose` now (resuming from a
    /// checkpoint).
    pub fn place(&mut self, pose: Pose) {
        let now = self.clock.now();
        self.with_state(|s| {
            s.rest = pose;
            s.segments.clear();
            s.settle_until = now;
        });
    }

    /// Stops at the current pose.
    pub fn halt(&mut self) {
        let now = self.clock.now();
        self.with_state(|s| {
            let p = s.pose_at(now);
            s.rest = p;
            s.segments.clear();
            s.settle_until = now;
        });
    }
}

impl hal_arm::ErrorType for SimArm {
    type Error = ArmError;
}

impl hal_arm::Arm for SimArm {
    fn start_move(&mut self, world_from_camera: &Pose) -> Result<(), ArmError> {
        self.move_to(world_from_camera)
            .map(|_| ())
            .inspect_err(|e| {
                self.last_error = Some(*e);
            })
    }

    fn start_trajectory(&mut self, tau: &[Waypoint]) -> Result<(), ArmError> {
        self.follow(tau).map(|_| ())
    }

    fn poll_arrived(&mut self) -> Result<bool, ArmError> {
        if let Some(e) = self.last_error.take() {
            return Err(e);
        }
        Ok(self.has_arrived())
    }

    fn camera_pose(&mut self) -> Result<Pose, ArmError> {
        Ok(SimArm::camera_pose(self))
    }

    fn waypoint_index(&mut self) -> Result<usize, ArmError> {
        let now = self.clock.now();
        Ok(self.with_state(|s| s.segment_index_at(now).saturating_sub(1)))
    }

    fn stop(&mut self) -> Result<(), ArmError> {
        self.halt();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazegrasp_core::views::ViewSet;
    use gazegrasp_hal::arm::Arm;

    #[test]
    fn move_takes_the_simulated_time_then_arrives() {
        let clock = SimClock::new(Instant::ZERO);
        let xi = ViewSet::standard();
        let mut arm = SimArm::new(ArmConfig::default(), clock.clone(), *xi.head());
        let target = *xi.get(20).unwrap();
        let expect = arm.motion_duration(xi.head(), &target);
        let arrive = arm.move_to(&target).unwrap();
        assert_eq!(arrive.as_micros(), expect.as_micros() as u64);
        assert!(expect.as_secs_f32() > 0.3);
        assert!(!arm.has_arrived());
        // Half way: between the two poses.
        clock.advance(Duration::from_micros(arrive.as_micros() / 2));
        let mid = arm.camera_pose().translation.vector;
        assert!((mid - target.translation.vector).norm() > 0.01);
        assert!(!arm.poll_arrived().unwrap());
        clock.set(arrive);
        assert!(arm.poll_arrived().unwrap());
        assert_eq!(Arm::camera_pose(&mut arm).unwrap(), target);
        // The wrist handle sees the same pose.
        assert_eq!(arm.wrist().camera_pose(), target);
    }

    #[test]
    fn unreachable_poses_are_typed_errors_and_leave_the_arm_in_place() {
        let clock = SimClock::new(Instant::ZERO);
        let xi = ViewSet::standard();
        let cfg = ArmConfig {
            reach: Some((Vec3::new(0.0, 0.0, 0.07), 0.7)),
            ..Default::default()
        };
        let mut arm = SimArm::new(cfg, clock.clone(), *xi.get(20).unwrap());
        // Outer shell (0.8 m) is beyond a 0.7 m reach.
        assert_eq!(arm.move_to(xi.head()), Err(ArmError::Unreachable));
        arm.mark_unreachable(*xi.get(21).unwrap());
        assert_eq!(
            arm.start_move(xi.get(21).unwrap()).map_err(|e| {
                use gazegrasp_hal::arm::Error;
                e.kind()
            }),
            Err(gazegrasp_hal::arm::ErrorKind::Unreachable)
        );
        assert_eq!(arm.poll_arrived(), Err(ArmError::Unreachable));
        assert_eq!(arm.camera_pose(), *xi.get(20).unwrap());
        assert!(arm.move_to(xi.get(22).unwrap()).is_ok());
        let mut bad = *xi.get(22).unwrap();
        bad.translation.vector.x = f32::NAN;
        assert_eq!(arm.move_to(&bad), Err(ArmError::InvalidTarget));
    }

    #[test]
    fn trajectory_passes_waypoints_in_order_and_stop_holds() {
        use gazegrasp_core::hand::HandConfig;
        let clock = SimClock::new(Instant::ZERO);
        let mut arm = SimArm::new(ArmConfig::default(), clock.clone(), Pose::identity());
        let wp = |x: f32| Waypoint {
            world_from_hand: Pose::translation(x, 0.0, 0.3),
            config: HandConfig::OPEN,
        };
        let tau = [wp(0.0), wp(0.1), wp(0.2)];
        let arrive = arm.follow(&tau).unwrap();
        assert_eq!(arm.waypoint_index().unwrap(), 0);
        clock.set(arrive);
        assert!(arm.has_arrived());
        assert_eq!(arm.waypoint_index().unwrap(), 2);
        let want = tau[2].world_from_hand * arm.config().hand_from_camera;
        assert!((arm.camera_pose().translation.vector - want.translation.vector).norm() < 1e-6);
        assert_eq!(arm.start_trajectory(&[]), Err(ArmError::InvalidTarget));
        // Stop mid-way holds the pose reached.
        let t0 = clock.now();
        arm.move_to(&Pose::translation(1.0, 0.0, 0.3)).unwrap();
        clock.advance(Duration::from_millis(500));
        arm.stop().unwrap();
        let held = arm.camera_pose();
        clock.advance(Duration::from_secs(10));
        assert_eq!(arm.camera_pose(), held);
        assert!(clock.now() > t0 && arm.has_arrived());
    }
}
