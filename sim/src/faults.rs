//! Fault-injecting wrappers for the simulated devices, in the manner of
//! smoltcp's `phy::FaultInjector`: a wrapper generic over a hal device trait
//! that forwards every call to the device it wraps, except where a seeded
//! schedule says something goes wrong.
//!
//! - [`FaultyCamera`] wraps any [`DepthCamera`]: frames that never complete
//!   (the controller's capture timeout), all-zero frames, frames with garbage
//!   pixels, frames whose intrinsics make back-projection non-finite, frames of
//!   the wrong size, frames cut short, frames delivered late, and captures that
//!   are refused or fail;
//! - [`FaultyArm`] wraps any [`Arm`]: moves and trajectories that are refused,
//!   fail part-way, stall (never arrive), views that are unreachable, and a
//!   camera pose read back as NaN or as a huge finite pose;
//! - [`FaultyHand`] wraps any [`Hand`]: communication lost part-way through a
//!   trajectory, and a joint (drive) fault; both latch until `reset`.
//!
//! A schedule ([`FaultSpec`]) decides per *operation* — a camera capture
//! request, an arm motion, a hand set-point — from a fixed script (operation
//! index → fault) and per-kind probabilities drawn from a [`Prng`]. Exactly
//! one draw is made per operation whatever the outcome, so a plan is
//! deterministic and independent of the other devices: same [`FaultPlan`],
//! same faults, bit for bit. Every injected fault is logged
//! ([`Injected`]) and the arm wrapper records every trajectory it was asked
//! to execute, so tests can check what the robot was really commanded.

use std::time::Duration;

use gazegrasp_core::camera::Intrinsics;
use gazegrasp_core::clock::Instant;
use gazegrasp_core::math::{Pose, Vec3};
use gazegrasp_core::rng::Prng;
use gazegrasp_hal::arm::{self as hal_arm, Arm, Waypoint};
use gazegrasp_hal::camera::{self as hal_camera, DepthCamera, FrameMeta};
use gazegrasp_hal::hand::{self as hal_hand, Hand, HandFeedback, JointTargets};
use gazegrasp_hal::time::Clock;

/// Sub-streams under [`FaultPlan::seed`].
const STREAM_CAMERA: u64 = 0xca;
const STREAM_ARM: u64 = 0xa7;
const STREAM_HAND: u64 = 0x4a;
const STREAM_PIXELS: u64 = 0x91;

/// What goes wrong with one capture request.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraFault {
    /// The frame never completes: `poll_capture` answers `Ok(None)` until the
    /// next `start_capture` (the controller's capture deadline passes).
    Drop,
    /// The frame is delivered with every pixel 0 (no return).
    Zero,
    /// About a third of the pixels are replaced by random depths, half of
    /// them saturated (0xFFFF, 6.55 m).
    Garbage,
    /// The frame's intrinsics are finite and pass `Intrinsics::validate` but
    /// make back-projection non-finite: a focal length of `f32::MIN_POSITIVE`
    /// (rays of length ~1e38 and more) and radial distortion of ±1e30.
    NonFiniteIntrinsics,
    /// The frame's intrinsics have a NaN principal point.
    NanIntrinsics,
    /// The frame's metadata claims a 2× decimated size while the buffer
    /// holds the full frame.
    WrongSize,
    /// The bottom half of the frame is lost (0) and the frame is marked
    /// incomplete.
    Truncated,
    /// The frame arrives this much later than the device would deliver it.
    Late(Duration),
    /// `start_capture` is refused with this kind.
    Refused(hal_camera::ErrorKind),
    /// `poll_capture` reports this error when the frame would have arrived.
    Failed(hal_camera::ErrorKind),
}

/// What goes wrong with one arm motion (a move to a view or a trajectory).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ArmFault {
    /// The start call is refused with this kind; the arm does not move.
    Refused(hal_arm::ErrorKind),
    /// The target is unreachable (refused with `ErrorKind::Unreachable`).
    Unreachable,
    /// The motion starts, then stops and reports this kind at the
    /// `after`-th poll (1 = the first).
    FailMidway {
        /// What is reported.
        kind: hal_arm::ErrorKind,
        /// At which poll of `poll_arrived`.
        after: u32,
    },
    /// The arm never arrives: `poll_arrived` answers `Ok(false)` until the
    /// next motion or `stop` (the controller's deadline passes).
    Stall,
    /// The motion completes but the camera pose reads back as NaN until the
    /// next motion.
    NanPose,
    /// The motion completes but the camera pose reads back as a finite pose
    /// 1e30 m away (coordinates overflow once multiplied) until the next
    /// motion.
    WildPose,
}

/// What goes wrong with one hand set-point. Both faults latch: every later
/// call fails the same way until [`Hand::reset`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HandFault {
    /// The link to the hand is lost (`ErrorKind::Communication`; `hold` fails
    /// too).
    CommLoss,
    /// A joint drive faults (`ErrorKind::Fault`); the hand still holds.
    JointFault,
}

/// A device's schedule: a script of faults by operation index (0-based,
/// taking precedence) and per-kind probabilities per operation.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultSpec<F> {
    /// `(probability, fault)`: each operation suffers the first fault whose
    /// cumulative probability exceeds one uniform draw (so the
    /// probabilities should sum to at most 1).
    pub rates: Vec<(f32, F)>,
    /// `(operation index, fault)`: that operation suffers that fault.
    pub script: Vec<(u32, F)>,
}

impl<F> Default for FaultSpec<F> {
    fn default() -> Self {
        FaultSpec {
            rates: Vec::new(),
            script: Vec::new(),
        }
    }
}

impl<F> FaultSpec<F> {
    /// True when the spec can never inject anything.
    pub fn is_inert(&self) -> bool {
        self.script.is_empty() && self.rates.iter().all(|(p, _)| !(*p > 0.0))
    }
}

/// The schedules of every device, under one seed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FaultPlan {
    /// Seed of the probability draws (sub-streams per device).
    pub seed: u64,
    /// Per capture request.
    pub camera: FaultSpec<CameraFault>,
    /// Per arm motion (moves and trajectories share one operation count).
    pub arm: FaultSpec<ArmFault>,
    /// Per hand `set_targets` call.
    pub hand: FaultSpec<HandFault>,
}

impl FaultPlan {
    /// A plan that injects nothing.
    pub fn none() -> FaultPlan {
        FaultPlan::default()
    }

    /// True when no device can suffer a fault.
    pub fn is_inert(&self) -> bool {
        self.camera.is_inert() && self.arm.is_inert() && self.hand.is_inert()
    }
}

/// The run-time side of a [`FaultSpec`].
#[derive(Clone, Debug)]
struct Schedule<F> {
    spec: FaultSpec<F>,
    rng: Prng,
    op: u32,
}

impl<F: Copy> Schedule<F> {
    fn new(spec: FaultSpec<F>, rng: Prng) -> Self {
        Schedule { spec, rng, op: 0 }
    }

    /// The fault of the next operation, with that operation's index.
    fn next(&mut self) -> (u32, Option<F>) {
        let op = self.op;
        self.op = self.op.saturating_add(1);
        // One draw per operation, whatever the script says.
        let u = self.rng.next_f32();
        if let Some((_, f)) = self.spec.script.iter().find(|(i, _)| *i == op) {
            return (op, Some(*f));
        }
        let mut acc = 0.0f32;
        for (p, f) in &self.spec.rates {
            if p.is_finite() && *p > 0.0 {
                acc += *p;
                if u < acc {
                    return (op, Some(*f));
                }
            }
        }
        (op, None)
    }
}

/// One injected fault, for logs and test assertions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Injected {
    /// Capture request `op` suffered `fault`.
    Camera {
        /// Operation index.
        op: u32,
        /// The fault.
        fault: CameraFault,
    },
    /// Arm motion `op` suffered `fault`.
    Arm {
        /// Operation index.
        op: u32,
        /// The fault.
        fault: ArmFault,
    },
    /// Hand set-point `op` suffered `fault`.
    Hand {
        /// Operation index.
        op: u32,
        /// The fault.
        fault: HandFault,
    },
}

/// The error of a wrapped device: the device's own, or an injected kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultError<E, K> {
    /// The wrapped device failed by itself.
    Device(E),
    /// The schedule injected a failure of this kind.
    Injected(K),
}

impl<E: core::fmt::Display, K: core::fmt::Display> core::fmt::Display for FaultError<E, K> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FaultError::Device(e) => e.fmt(f),
            FaultError::Injected(k) => write!(f, "injected fault: {k}"),
        }
    }
}

impl<E, K> std::error::Error for FaultError<E, K>
where
    E: core::fmt::Debug + core::fmt::Display,
    K: core::fmt::Debug + core::fmt::Display,
{
}

impl<E: hal_camera::Error> hal_camera::Error for FaultError<E, hal_camera::ErrorKind> {
    fn kind(&self) -> hal_camera::ErrorKind {
        match self {
            FaultError::Device(e) => e.kind(),
            FaultError::Injected(k) => *k,
        }
    }
}

impl<E: hal_arm::Error> hal_arm::Error for FaultError<E, hal_arm::ErrorKind> {
    fn kind(&self) -> hal_arm::ErrorKind {
        match self {
            FaultError::Device(e) => e.kind(),
            FaultError::Injected(k) => *k,
        }
    }
}

impl<E: hal_hand::Error> hal_hand::Error for FaultError<E, hal_hand::ErrorKind> {
    fn kind(&self) -> hal_hand::ErrorKind {
        match self {
            FaultError::Device(e) => e.kind(),
            FaultError::Injected(k) => *k,
        }
    }
}

// ----- camera ---------------------------------------------------------------

/// The request in progress.
#[derive(Clone, Debug)]
enum CaptureState {
    /// Nothing requested (or the request was consumed).
    Idle,
    /// Waiting for the wrapped camera; `fault` applies on delivery.
    Pending { op: u32, fault: Option<CameraFault> },
    /// A late frame held back until `release`.
    Held {
        release: Instant,
        frame: Vec<u16>,
        meta: FrameMeta,
    },
}

/// A [`DepthCamera`] that injects the faults of a [`FaultSpec`]. See the
/// module docs. `K` is the clock late frames are timed on.
#[derive(Debug)]
pub struct FaultyCamera<C, K> {
    inner: C,
    clock: K,
    schedule: Schedule<CameraFault>,
    seed: u64,
    state: CaptureState,
    scratch: Vec<u16>,
    log: Vec<Injected>,
}

impl<C: DepthCamera, K: Clock> FaultyCamera<C, K> {
    /// Wraps `inner` with the camera schedule of `plan`.
    pub fn new(inner: C, plan: &FaultPlan, clock: K) -> Self {
        FaultyCamera {
            inner,
            clock,
            schedule: Schedule::new(
                plan.camera.clone(),
                Prng::derive(plan.seed, &[STREAM_CAMERA]),
            ),
            seed: plan.seed,
            state: CaptureState::Idle,
            scratch: Vec::new(),
            log: Vec::new(),
        }
    }

    /// The wrapped camera.
    pub fn inner(&self) -> &C {
        &self.inner
    }

    /// The wrapped camera, mutably.
    pub fn inner_mut(&mut self) -> &mut C {
        &mut self.inner
    }

    /// Every fault injected so far.
    pub fn injected(&self) -> &[Injected] {
        &self.log
    }

    fn now(&mut self) -> Instant {
        // A clock that cannot be read releases held frames at once.
        self.clock.now().unwrap_or(Instant::from_micros(u64::MAX))
    }

    fn corrupt(&self, op: u32, fault: CameraFault, buf: &mut [u16], meta: &mut FrameMeta) {
        match fault {
            CameraFault::Zero => buf.iter_mut().for_each(|d| *d = 0),
            CameraFault::Garbage => {
                let mut rng = Prng::derive(self.seed, &[STREAM_PIXELS, op as u64]);
                for d in buf.iter_mut() {
                    let r = rng.next_u32();
                    if r % 3 == 0 {
                        *d = if r & 8 == 0 { 0xFFFF } else { (r >> 16) as u16 };
                    }
                }
            }
            CameraFault::NonFiniteIntrinsics => {
                meta.intrinsics.fx = f32::MIN_POSITIVE;
                meta.intrinsics.fy = f32::MIN_POSITIVE;
                meta.intrinsics.distortion.k1 = 1e30;
                meta.intrinsics.distortion.k3 = -1e30;
            }
            CameraFault::NanIntrinsics => meta.intrinsics.cx = f32::NAN,
            CameraFault::WrongSize => meta.intrinsics = meta.intrinsics.decimated(2),
            CameraFault::Truncated => {
                let half = buf.len() / 2;
                if let Some(tail) = buf.get_mut(half..) {
                    tail.iter_mut().for_each(|d| *d = 0);
                }
                meta.complete = false;
            }
            CameraFault::Drop
            | CameraFault::Late(_)
            | CameraFault::Refused(_)
            | CameraFault::Failed(_) => {}
        }
    }
}

impl<C: DepthCamera, K> hal_camera::ErrorType for FaultyCamera<C, K> {
    type Error = FaultError<C::Error, hal_camera::ErrorKind>;
}

impl<C: DepthCamera, K: Clock> DepthCamera for FaultyCamera<C, K> {
    fn intrinsics(&mut self) -> Result<Intrinsics, Self::Error> {
        self.inner.intrinsics().map_err(FaultError::Device)
    }

    fn start_capture(&mut self) -> Result<(), Self::Error> {
        let (op, fault) = self.schedule.next();
        if let Some(f) = fault {
            self.log.push(Injected::Camera { op, fault: f });
        }
        self.state = CaptureState::Idle;
        if let Some(CameraFault::Refused(k)) = fault {
            return Err(FaultError::Injected(k));
        }
        self.inner.start_capture().map_err(FaultError::Device)?;
        self.state = CaptureState::Pending { op, fault };
        Ok(())
    }

    fn poll_capture(&mut self, buf: &mut [u16]) -> Result<Option<FrameMeta>, Self::Error> {
        match core::mem::replace(&mut self.state, CaptureState::Idle) {
            CaptureState::Idle => self.inner.poll_capture(buf).map_err(FaultError::Device),
            CaptureState::Pending { op, fault } => match fault {
                Some(CameraFault::Drop) => {
                    self.state = CaptureState::Pending { op, fault };
                    Ok(None)
                }
                Some(CameraFault::Late(delay)) => {
                    let mut frame = core::mem::take(&mut self.scratch);
                    frame.resize(buf.len(), 0);
                    match self.inner.poll_capture(&mut frame) {
                        Ok(None) => {
                            self.scratch = frame;
                            self.state = CaptureState::Pending { op, fault };
                            Ok(None)
                        }
                        Ok(Some(meta)) => {
                            let release = self.now().saturating_add(delay);
                            self.state = CaptureState::Held {
                                release,
                                frame,
                                meta,
                            };
                            // A zero delay delivers in the same poll.
                            self.poll_capture(buf)
                        }
                        Err(e) => {
                            self.scratch = frame;
                            Err(FaultError::Device(e))
                        }
                    }
                }
                Some(CameraFault::Failed(k)) => {
                    let mut frame = core::mem::take(&mut self.scratch);
                    frame.resize(buf.len(), 0);
                    let r = self.inner.poll_capture(&mut frame);
                    self.scratch = frame;
                    match r {
                        Ok(None) => {
                            self.state = CaptureState::Pending { op, fault };
                            Ok(None)
                        }
                        Ok(Some(_)) => Err(FaultError::Injected(k)),
                        Err(e) => Err(FaultError::Device(e)),
                    }
                }
                other => match self.inner.poll_capture(buf) {
                    Ok(None) => {
                        self.state = CaptureState::Pending { op, fault };
                        Ok(None)
                    }
                    Ok(Some(mut meta)) => {
                        if let Some(f) = other {
                            self.corrupt(op, f, buf, &mut meta);
                        }
                        Ok(Some(meta))
                    }
                    Err(e) => Err(FaultError::Device(e)),
                },
            },
            CaptureState::Held {
                release,
                frame,
                meta,
            } => {
                if self.now() < release {
                    self.state = CaptureState::Held {
                        release,
                        frame,
                        meta,
                    };
                    return Ok(None);
                }
                if frame.len() != buf.len() {
                    self.scratch = frame;
                    return Err(FaultError::Injected(hal_camera::ErrorKind::BufferSize));
                }
                buf.copy_from_slice(&frame);
                self.scratch = frame;
                Ok(Some(meta))
            }
        }
    }
}

// ----- arm ------------------------------------------------------------------

/// A [`Arm`] that injects the faults of a [`FaultSpec`] and records every
/// trajectory it is asked to execute. See the module docs.
#[derive(Debug)]
pub struct FaultyArm<A> {
    inner: A,
    schedule: Schedule<ArmFault>,
    /// The fault of the motion in progress and the polls it has seen.
    motion: Option<(ArmFault, u32)>,
    trajectories: Vec<Vec<Waypoint>>,
    log: Vec<Injected>,
}

impl<A: Arm> FaultyArm<A> {
    /// Wraps `inner` with the arm schedule of `plan`.
    pub fn new(inner: A, plan: &FaultPlan) -> Self {
        FaultyArm {
            inner,
            schedule: Schedule::new(plan.arm.clone(), Prng::derive(plan.seed, &[STREAM_ARM])),
            motion: None,
            trajectories: Vec::new(),
            log: Vec::new(),
        }
    }

    /// The wrapped arm.
    pub fn inner(&self) -> &A {
        &self.inner
    }

    /// The wrapped arm, mutably.
    pub fn inner_mut(&mut self) -> &mut A {
        &mut self.inner
    }

    /// Every fault injected so far.
    pub fn injected(&self) -> &[Injected] {
        &self.log
    }

    /// Every trajectory passed to `start_trajectory`, in order (whether or
    /// not the arm accepted it).
    pub fn trajectories(&self) -> &[Vec<Waypoint>] {
        &self.trajectories
    }

    /// Draws the next motion's fault; `Err` when the start is refused.
    fn begin(&mut self) -> Result<Option<ArmFault>, FaultError<A::Error, hal_arm::ErrorKind>> {
        let (op, fault) = self.schedule.next();
        self.motion = None;
        if let Some(f) = fault {
            self.log.push(Injected::Arm { op, fault: f });
        }
        match fault {
            Some(ArmFault::Refused(k)) => Err(FaultError::Injected(k)),
            Some(ArmFault::Unreachable) => {
                Err(FaultError::Injected(hal_arm::ErrorKind::Unreachable))
            }
            other => Ok(other),
        }
    }

    /// Starts the motion's fault after the wrapped arm accepted it.
    fn started(&mut self, fault: Option<ArmFault>) {
        if let Some(f) = fault {
            if f == ArmFault::Stall {
                // The arm seizes where it is.
                let _ = self.inner.stop();
            }
            self.motion = Some((f, 0));
        }
    }
}

impl<A: Arm> hal_arm::ErrorType for FaultyArm<A> {
    type Error = FaultError<A::Error, hal_arm::ErrorKind>;
}

impl<A: Arm> Arm for FaultyArm<A> {
    fn start_move(&mut self, world_from_camera: &Pose) -> Result<(), Self::Error> {
        let fault = self.begin()?;
        self.inner
            .start_move(world_from_camera)
            .map_err(FaultError::Device)?;
        self.started(fault);
        Ok(())
    }

    fn start_trajectory(&mut self, tau: &[Waypoint]) -> Result<(), Self::Error> {
        self.trajectories.push(tau.to_vec());
        let fault = self.begin()?;
        self.inner
            .start_trajectory(tau)
            .map_err(FaultError::Device)?;
        self.started(fault);
        Ok(())
    }

    fn poll_arrived(&mut self) -> Result<bool, Self::Error> {
        match &mut self.motion {
            Some((ArmFault::Stall, _)) => Ok(false),
            Some((ArmFault::FailMidway { kind, after }, polls)) => {
                *polls = polls.saturating_add(1);
                if *polls >= *after {
                    let kind = *kind;
                    self.motion = None;
                    let _ = self.inner.stop();
                    return Err(FaultError::Injected(kind));
                }
                self.inner.poll_arrived().map_err(FaultError::Device)
            }
            _ => self.inner.poll_arrived().map_err(FaultError::Device),
        }
    }

    fn camera_pose(&mut self) -> Result<Pose, Self::Error> {
        let pose = self.inner.camera_pose().map_err(FaultError::Device)?;
        Ok(match self.motion {
            Some((ArmFault::NanPose, _)) => {
                let mut p = pose;
                p.translation.vector = Vec3::new(f32::NAN, 0.0, 0.0);
                p
            }
            Some((ArmFault::WildPose, _)) => {
                let mut p = pose;
                p.translation.vector = Vec3::new(1e30, -1e30, 1e30);
                p
            }
            _ => pose,
        })
    }

    fn waypoint_index(&mut self) -> Result<usize, Self::Error> {
        self.inner.waypoint_index().map_err(FaultError::Device)
    }

    fn stop(&mut self) -> Result<(), Self::Error> {
        if matches!(self.motion, Some((ArmFault::Stall, _))) {
            self.motion = None;
        }
        self.inner.stop().map_err(FaultError::Device)
    }
}

// ----- hand -----------------------------------------------------------------

/// A [`Hand`] that injects the faults of a [`FaultSpec`]. See the module
/// docs.
#[derive(Debug)]
pub struct FaultyHand<H> {
    inner: H,
    schedule: Schedule<HandFault>,
    latched: Option<HandFault>,
    log: Vec<Injected>,
}

impl<H: Hand> FaultyHand<H> {
    /// Wraps `inner` with the hand schedule of `plan`.
    pub fn new(inner: H, plan: &FaultPlan) -> Self {
        FaultyHand {
            inner,
            schedule: Schedule::new(plan.hand.clone(), Prng::derive(plan.seed, &[STREAM_HAND])),
            latched: None,
            log: Vec::new(),
        }
    }

    /// The wrapped hand.
    pub fn inner(&self) -> &H {
        &self.inner
    }

    /// Every fault injected so far.
    pub fn injected(&self) -> &[Injected] {
        &self.log
    }

    /// The latched fault, if any.
    pub fn latched(&self) -> Option<HandFault> {
        self.latched
    }

    fn latched_error(&self) -> Option<FaultError<H::Error, hal_hand::ErrorKind>> {
        self.latched.map(|f| {
            FaultError::Injected(match f {
                HandFault::CommLoss => hal_hand::ErrorKind::Communication,
                HandFault::JointFault => hal_hand::ErrorKind::Fault,
            })
        })
    }
}

impl<H: Hand> hal_hand::ErrorType for FaultyHand<H> {
    type Error = FaultError<H::Error, hal_hand::ErrorKind>;
}

impl<H: Hand> Hand for FaultyHand<H> {
    fn set_targets(&mut self, targets: &JointTargets) -> Result<(), Self::Error> {
        if let Some(e) = self.latched_error() {
            return Err(e);
        }
        let (op, fault) = self.schedule.next();
        if let Some(f) = fault {
            self.log.push(Injected::Hand { op, fault: f });
            self.latched = Some(f);
            if let Some(e) = self.latched_error() {
                return Err(e);
            }
        }
        self.inner.set_targets(targets).map_err(FaultError::Device)
    }

    fn hold(&mut self) -> Result<(), Self::Error> {
        if self.latched == Some(HandFault::CommLoss) {
            return Err(FaultError::Injected(hal_hand::ErrorKind::Communication));
        }
        self.inner.hold().map_err(FaultError::Device)
    }

    fn feedback(&mut self) -> Result<HandFeedback, Self::Error> {
        if let Some(e) = self.latched_error() {
            return Err(e);
        }
        self.inner.feedback().map_err(FaultError::Device)
    }

    fn reset(&mut self) -> Result<(), Self::Error> {
        self.latched = None;
        self.inner.reset().map_err(FaultError::Device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::{ArmConfig, SimArm, SimClock};
    use crate::hand_device::SimHand;
    use gazegrasp_core::hand::HandConfig;
    use gazegrasp_hal::arm::Error as _;
    use gazegrasp_hal::camera::Error as _;
    use gazegrasp_hal::hand::Error as _;

    /// A camera that delivers a constant 8×6 frame at the second poll.
    struct FakeCamera {
        polls: Option<u32>,
    }

    const K: Intrinsics = Intrinsics {
        width: 8,
        height: 6,
        fx: 10.0,
        fy: 10.0,
        cx: 3.5,
        cy: 2.5,
        distortion: gazegrasp_core::camera::Distortion::NONE,
    };

    impl hal_camera::ErrorType for FakeCamera {
        type Error = hal_camera::ErrorKind;
    }

    impl DepthCamera for FakeCamera {
        fn intrinsics(&mut self) -> Result<Intrinsics, hal_camera::ErrorKind> {
            Ok(K)
        }
        fn start_capture(&mut self) -> Result<(), hal_camera::ErrorKind> {
            self.polls = Some(0);
            Ok(())
        }
        fn poll_capture(
            &mut self,
            buf: &mut [u16],
        ) -> Result<Option<FrameMeta>, hal_camera::ErrorKind> {
            let Some(n) = self.polls.as_mut() else {
                return Ok(None);
            };
            *n += 1;
            if *n < 2 {
                return Ok(None);
            }
            self.polls = None;
            buf.iter_mut().for_each(|d| *d = 7000);
            Ok(Some(FrameMeta {
                intrinsics: K,
                frame_id: 0,
                device_time_us: 0,
                complete: true,
            }))
        }
    }

    fn spec_of<F>(script: Vec<(u32, F)>) -> FaultSpec<F> {
        FaultSpec {
            rates: Vec::new(),
            script,
        }
    }

    /// Polls until a frame, an error, or `limit` polls (advancing the clock
    /// 10 ms a poll).
    fn capture(
        cam: &mut FaultyCamera<FakeCamera, SimClock>,
        clock: &SimClock,
        buf: &mut [u16],
        limit: u32,
    ) -> Result<Option<FrameMeta>, hal_camera::ErrorKind> {
        cam.start_capture().map_err(|e| e.kind())?;
        for _ in 0..limit {
            if let Some(m) = cam.poll_capture(buf).map_err(|e| e.kind())? {
                return Ok(Some(m));
            }
            clock.advance(Duration::from_millis(10));
        }
        Ok(None)
    }

    #[test]
    fn schedules_are_deterministic_scripts_win_and_rates_hold() {
        let spec = FaultSpec {
            rates: vec![(0.2, 1u8), (0.1, 2u8)],
            script: vec![(3, 9u8)],
        };
        let run = |seed| {
            let mut s = Schedule::new(spec.clone(), Prng::derive(seed, &[1]));
            (0..4000).map(|_| s.next().1).collect::<Vec<_>>()
        };
        let a = run(5);
        assert_eq!(a, run(5));
        assert_ne!(a, run(6));
        assert_eq!(a[3], Some(9));
        let ones = a.iter().filter(|f| **f == Some(1)).count();
        let twos = a.iter().filter(|f| **f == Some(2)).count();
        // Binomial(4000, 0.2) and (4000, 0.1): well inside ±5 σ.
        assert!((640..=960).contains(&ones), "{ones}");
        assert!((300..=500).contains(&twos), "{twos}");
        assert!(spec_of::<u8>(Vec::new()).is_inert());
        assert!(!spec.is_inert());
    }

    #[test]
    fn camera_faults_do_what_they_say() {
        let clock = SimClock::new(Instant::ZERO);
        let plan = FaultPlan {
            seed: 1,
            camera: spec_of(vec![
                (0, CameraFault::Drop),
                (1, CameraFault::Zero),
                (2, CameraFault::Garbage),
                (3, CameraFault::NonFiniteIntrinsics),
                (4, CameraFault::NanIntrinsics),
                (5, CameraFault::WrongSize),
                (6, CameraFault::Truncated),
                (7, CameraFault::Late(Duration::from_millis(500))),
                (8, CameraFault::Refused(hal_camera::ErrorKind::Disconnected)),
                (9, CameraFault::Failed(hal_camera::ErrorKind::FrameLost)),
            ]),
            ..FaultPlan::none()
        };
        let mut cam = FaultyCamera::new(FakeCamera { polls: None }, &plan, clock.clone());
        let mut buf = vec![1u16; 48];
        // Dropped: nothing after many polls.
        assert_eq!(capture(&mut cam, &clock, &mut buf, 100), Ok(None));
        // Zero.
        let m = capture(&mut cam, &clock, &mut buf, 5).unwrap().unwrap();
        assert!(buf.iter().all(|&d| d == 0) && m.complete);
        // Garbage: some pixels changed, some kept.
        capture(&mut cam, &clock, &mut buf, 5).unwrap().unwrap();
        let kept = buf.iter().filter(|&&d| d == 7000).count();
        assert!(kept > 10 && kept < 48, "{kept}");
        // Non-finite back-projection with intrinsics that still validate.
        let m = capture(&mut cam, &clock, &mut buf, 5).unwrap().unwrap();
        assert!(m.intrinsics.validate().is_ok());
        assert!(
            !m.intrinsics
                .unproject(0.0, 0.0, 1.0)
                .iter()
                .all(|c| c.is_finite())
        );
        let m = capture(&mut cam, &clock, &mut buf, 5).unwrap().unwrap();
        assert!(m.intrinsics.cx.is_nan() && m.intrinsics.validate().is_err());
        let m = capture(&mut cam, &clock, &mut buf, 5).unwrap().unwrap();
        assert_eq!((m.intrinsics.width, m.intrinsics.height), (4, 3));
        let m = capture(&mut cam, &clock, &mut buf, 5).unwrap().unwrap();
        assert!(!m.complete);
        assert!(buf[..24].iter().all(|&d| d == 7000) && buf[24..].iter().all(|&d| d == 0));
        // Late: 500 ms after the device had it (10 ms a poll).
        let t0 = clock.now();
        let m = capture(&mut cam, &clock, &mut buf, 100).unwrap();
        assert!(m.is_some() && buf.iter().all(|&d| d == 7000));
        let late = clock.now().saturating_duration_since(t0);
        assert!(late >= Duration::from_millis(500) && late < Duration::from_millis(600));
        assert_eq!(
            capture(&mut cam, &clock, &mut buf, 5),
            Err(hal_camera::ErrorKind::Disconnected)
        );
        assert_eq!(
            capture(&mut cam, &clock, &mut buf, 5),
            Err(hal_camera::ErrorKind::FrameLost)
        );
        // Past the script: the camera behaves.
        let m = capture(&mut cam, &clock, &mut buf, 5).unwrap().unwrap();
        assert!(m.complete && m.intrinsics == K && buf.iter().all(|&d| d == 7000));
        assert_eq!(cam.injected().len(), 10);
    }

    #[test]
    fn arm_faults_do_what_they_say_and_trajectories_are_recorded() {
        let clock = SimClock::new(Instant::ZERO);
        let start = Pose::translation(0.0, 0.0, 0.5);
        let target = Pose::translation(0.2, 0.0, 0.5);
        let plan = FaultPlan {
            seed: 2,
            arm: spec_of(vec![
                (0, ArmFault::Refused(hal_arm::ErrorKind::Fault)),
                (1, ArmFault::Unreachable),
                (
                    2,
                    ArmFault::FailMidway {
                        kind: hal_arm::ErrorKind::Collision,
                        after: 3,
                    },
                ),
                (3, ArmFault::Stall),
                (4, ArmFault::NanPose),
                (5, ArmFault::WildPose),
            ]),
            ..FaultPlan::none()
        };
        let inner = SimArm::new(ArmConfig::default(), clock.clone(), start);
        let mut arm = FaultyArm::new(inner, &plan);
        let kind = |r: Result<(), FaultError<_, hal_arm::ErrorKind>>| {
            r.map_err(|e| hal_arm::Error::kind(&e))
        };
        assert_eq!(
            kind(arm.start_move(&target)),
            Err(hal_arm::ErrorKind::Fault)
        );
        assert_eq!(arm.camera_pose().unwrap(), start);
        assert_eq!(
            kind(arm.start_move(&target)),
            Err(hal_arm::ErrorKind::Unreachable)
        );
        // Fails at the third poll and stops where it was.
        arm.start_move(&target).unwrap();
        assert_eq!(arm.poll_arrived().ok(), Some(false));
        clock.advance(Duration::from_millis(300));
        assert_eq!(arm.poll_arrived().ok(), Some(false));
        assert_eq!(
            arm.poll_arrived().map_err(|e| e.kind()),
            Err(hal_arm::ErrorKind::Collision)
        );
        let held = arm.camera_pose().unwrap();
        clock.advance(Duration::from_secs(5));
        assert_eq!(arm.camera_pose().unwrap(), held);
        assert!(held.translation.x > 0.0 && held.translation.x < 0.2);
        // Stalls until stopped.
        arm.start_move(&target).unwrap();
        clock.advance(Duration::from_secs(30));
        assert_eq!(arm.poll_arrived().ok(), Some(false));
        arm.stop().unwrap();
        assert_eq!(arm.poll_arrived().ok(), Some(true));
        // Arrives, but the pose reads back wrong.
        arm.start_move(&target).unwrap();
        clock.advance(Duration::from_secs(5));
        assert_eq!(arm.poll_arrived().ok(), Some(true));
        assert!(!gazegrasp_core::math::pose_is_finite(
            &arm.camera_pose().unwrap()
        ));
        arm.start_move(&start).unwrap();
        clock.advance(Duration::from_secs(5));
        let wild = arm.camera_pose().unwrap();
        assert!(gazegrasp_core::math::pose_is_finite(&wild) && wild.translation.x > 1e29);
        // Behaves again; trajectories are recorded even when refused.
        let tau = [Waypoint {
            world_from_hand: Pose::translation(0.1, 0.0, 0.3),
            config: HandConfig::OPEN,
        }];
        arm.start_trajectory(&tau).unwrap();
        assert!(arm.start_trajectory(&[]).is_err());
        assert_eq!(arm.trajectories().len(), 2);
        assert_eq!(arm.trajectories()[0], tau.to_vec());
        assert_eq!(arm.injected().len(), 6);
    }

    #[test]
    fn hand_faults_latch_until_reset() {
        let plan = FaultPlan {
            seed: 3,
            hand: spec_of(vec![(2, HandFault::CommLoss), (4, HandFault::JointFault)]),
            ..FaultPlan::none()
        };
        let mut hand = FaultyHand::new(SimHand::new(), &plan);
        let t = JointTargets::new([0.1; hal_hand::DOF], 1.0);
        assert!(hand.set_targets(&t).is_ok());
        assert!(hand.set_targets(&t).is_ok());
        for _ in 0..3 {
            assert_eq!(
                hand.set_targets(&t).map_err(|e| e.kind()),
                Err(hal_hand::ErrorKind::Communication)
            );
        }
        assert!(hand.hold().is_err() && hand.feedback().is_err());
        assert_eq!(hand.latched(), Some(HandFault::CommLoss));
        hand.reset().unwrap();
        // Operation 3 was never drawn while latched; 3 is fine, 4 faults.
        assert!(hand.set_targets(&t).is_ok());
        assert_eq!(
            hand.set_targets(&t).map_err(|e| e.kind()),
            Err(hal_hand::ErrorKind::Fault)
        );
        assert!(hand.hold().is_ok());
        assert_eq!(
            hand.feedback().map_err(|e| e.kind()),
            Err(hal_hand::ErrorKind::Fault)
        );
        assert_eq!(hand.inner().commands(), 3);
        assert_eq!(hand.injected().len(), 2);
    }
}
