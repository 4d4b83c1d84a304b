//! The firmware's runner loop: devices → `handle_*` → `poll_*` → devices.
//!
//! A thin loop in the manner of embassy-net's `Runner::run`: it owns the
//! devices and the controller, and each [`Runner::tick`] makes progress on
//! whatever the devices are doing, feeds the results to the controller,
//! drains the controller's trace events and starts its next command. It never
//! blocks; callers decide how ticks are paced (a real-time loop on hardware,
//! a virtual clock in the simulator).

use gazegrasp_core::clock::Instant;
use gazegrasp_core::controller::{
    Backend, Command, Controller, Device, DeviceFault, GraspId, TraceEvent, ViewId,
};
use gazegrasp_core::depth::{DepthFrame, DepthImage};
use gazegrasp_hal::arm::{self, Arm, Error as _, Waypoint};
use gazegrasp_hal::camera::{self, DepthCamera, Error as _};
use gazegrasp_hal::hand::{Error as _, Hand, JointTargets};
use gazegrasp_hal::time::Clock;

/// Joint speed the runner asks of the hand while following τ, rad/s.
pub const HAND_SPEED: f32 = 2.0;

/// A backend that can hand out the trajectory of a grasp for execution.
pub trait Executable: Backend {
    /// τ of grasp `g` as timed waypoints for the arm and hand; `None` when
    /// the grasp is not held.
    fn trajectory(&self, g: GraspId) -> Option<Vec<Waypoint>>;
}

/// What a device is busy with on behalf of the controller.
#[derive(Clone, Debug, PartialEq)]
enum Busy {
    Idle,
    Moving { view: ViewId },
    Capturing { view: ViewId },
    Executing { grasp: GraspId, tau: Vec<Waypoint> },
}

/// Counters of what the runner saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RunnerStats {
    /// Ticks run.
    pub ticks: u64,
    /// Commands started.
    pub commands: u64,
    /// Device errors seen.
    pub device_errors: u64,
}

/// The runner. See the module docs.
pub struct Runner<B: Executable, C, A, H, K> {
    controller: Controller<B>,
    camera: C,
    arm: A,
    hand: H,
    clock: K,
    frame: Vec<u16>,
    busy: Busy,
    stats: RunnerStats,
    last_command: Option<Command>,
}

fn arm_fault(k: arm::ErrorKind) -> DeviceFault {
    match k {
        arm::ErrorKind::Unreachable => DeviceFault::Unreachable,
        arm::ErrorKind::Timeout => DeviceFault::Timeout,
        _ => DeviceFault::Error,
    }
}

fn camera_fault(k: camera::ErrorKind) -> DeviceFault {
    match k {
        camera::ErrorKind::Timeout => DeviceFault::Timeout,
        _ => DeviceFault::Error,
    }
}

impl<B, C, A, H, K> Runner<B, C, A, H, K>
where
    B: Executable,
    C: DepthCamera,
    A: Arm,
    H: Hand,
    K: Clock,
{
    /// A runner over a controller and its devices.
    pub fn new(controller: Controller<B>, camera: C, arm: A, hand: H, clock: K) -> Self {
        Runner {
            controller,
            camera,
            arm,
            hand,
            clock,
            frame: Vec::new(),
            busy: Busy::Idle,
            stats: RunnerStats::default(),
            last_command: None,
        }
    }

    /// The controller.
    pub fn controller(&self) -> &Controller<B> {
        &self.controller
    }

    /// The controller, mutably (console commands).
    pub fn controller_mut(&mut self) -> &mut Controller<B> {
        &mut self.controller
    }

    /// The camera.
    pub fn camera(&self) -> &C {
        &self.camera
    }

    /// The arm.
    pub fn arm(&self) -> &A {
        &self.arm
    }

    /// The camera, mutably.
    pub fn camera_mut(&mut self) -> &mut C {
        &mut self.camera
    }

    /// The arm.
    pub fn arm_mut(&mut self) -> &mut A {
        &mut self.arm
    }

    /// The hand.
    pub fn hand_mut(&mut self) -> &mut H {
        &mut self.hand
    }

    /// The clock.
    pub fn clock_mut(&mut self) -> &mut K {
        &mut self.clock
    }

    /// Counters.
    pub fn stats(&self) -> RunnerStats {
        self.stats
    }

    /// The most recent command started.
    pub fn last_command(&self) -> Option<&Command> {
        self.last_command.as_ref()
    }

    /// Forgets what the devices were doing (after a controller reset or a
    /// resume from a checkpoint).
    pub fn forget_devices(&mut self) {
        self.busy = Busy::Idle;
    }

    /// True when the trial is over and every command has been carried out.
    pub fn finished(&self) -> bool {
        self.controller.phase().is_terminal() && self.busy == Busy::Idle
    }

    fn now(&mut self) -> Instant {
        // A clock that fails to read is treated as standing still; the
        // controller's deadlines then never pass, but nothing moves either.
        match self.clock.now() {
            Ok(t) => Instant::from_micros(t.as_micros()),
            Err(_) => Instant::ZERO,
        }
    }

    /// One turn of the loop: [`Runner::progress`] then [`Runner::dispatch`].
    /// Appends the trace events it produced to `events`.
    pub fn tick(&mut self, events: &mut Vec<TraceEvent>) {
        self.progress(events);
        self.dispatch(events);
    }

    /// The first half of a tick: makes progress on what the devices are
    /// doing and feeds any result (or a passed deadline) to the controller.
    /// Between this and [`Runner::dispatch`] no device is busy on the
    /// controller's behalf whenever this fed it an input: the point where the
    /// console steps stop and checkpoints are taken.
    pub fn progress(&mut self, events: &mut Vec<TraceEvent>) {
        self.stats.ticks += 1;
        let now = self.now();
        self.progress_devices(now);
        if let Some(t) = self.controller.poll_timeout() {
            if now >= t {
                self.controller.handle_timeout(now);
            }
        }
        while let Some(e) = self.controller.poll_event() {
            events.push(e);
        }
        // A timeout or a fault may have abandoned the device's task.
        self.follow_wait();
    }

    /// The second half of a tick: starts the controller's next command, if
    /// any, on the devices.
    pub fn dispatch(&mut self, events: &mut Vec<TraceEvent>) {
        // So may a console stop or reset since `progress`.
        self.follow_wait();
        let now = self.now();
        if let Some(cmd) = self.controller.poll_command(now) {
            self.start(now, cmd);
        }
        while let Some(e) = self.controller.poll_event() {
            events.push(e);
        }
    }

    /// True when no device is busy on the controller's behalf.
    pub fn devices_idle(&self) -> bool {
        self.busy == Busy::Idle
    }

    /// Drops the device task the controller no longer waits for (its
    /// deadline passed, the trial failed, was stopped or reset): a move or a
    /// trajectory is stopped (and the hand holds), a capture forgotten.
    /// Without this a frame that never comes, or an arm that never arrives,
    /// would keep the runner busy — and [`Runner::finished`] false — for
    /// ever after the controller gave up.
    fn follow_wait(&mut self) {
        use gazegrasp_core::controller::Wait;
        let wanted = match (&self.busy, self.controller.state().wait) {
            (Busy::Idle, _) => true,
            (Busy::Moving { view }, Wait::Arrival { view: w, .. }) => *view == w,
            (Busy::Capturing { view }, Wait::Frame { view: w, .. }) => *view == w,
            (Busy::Executing { grasp, .. }, Wait::Execution { grasp: g, .. }) => *grasp == g,
            _ => false,
        };
        if wanted {
            return;
        }
        match core::mem::replace(&mut self.busy, Busy::Idle) {
            Busy::Moving { .. } => {
                let _ = self.arm.stop();
            }
            Busy::Executing { .. } => {
                let _ = self.arm.stop();
                let _ = self.hand.hold();
            }
            Busy::Idle | Busy::Capturing { .. } => {}
        }
    }

    fn progress_devices(&mut self, now: Instant) {
        match core::mem::replace(&mut self.busy, Busy::Idle) {
            Busy::Idle => {}
            Busy::Moving { view } => match self.arm.poll_arrived() {
                Ok(false) => self.busy = Busy::Moving { view },
                Ok(true) => {
                    let _ = self.controller.handle_camera_arrived(now, view, Ok(()));
                }
                Err(e) => {
                    self.stats.device_errors += 1;
                    let _ =
                        self.controller
                            .handle_camera_arrived(now, view, Err(arm_fault(e.kind())));
                }
            },
            Busy::Capturing { view } => self.progress_capture(now, view),
            Busy::Executing { grasp, tau } => self.progress_execution(now, grasp, tau),
        }
    }

    fn progress_capture(&mut self, now: Instant, view: ViewId) {
        match self.camera.poll_capture(&mut self.frame) {
            Ok(None) => self.busy = Busy::Capturing { view },
            Ok(Some(meta)) => {
                let pose = match self.arm.camera_pose() {
                    Ok(p) => p,
                    Err(_) => {
                        self.stats.device_errors += 1;
                        let _ =
                            self.controller
                                .handle_capture_failed(now, view, DeviceFault::Error);
                        return;
                    }
                };
                let k = meta.intrinsics;
                let frame = DepthImage::new(k.width, k.height, &self.frame)
                    .ok()
                    .and_then(|img| DepthFrame::new(img, k, pose).ok());
                match frame {
                    Some(f) => {
                        let _ = self.controller.handle_frame(now, view, &f);
                    }
                    None => {
                        let _ =
                            self.controller
                                .handle_capture_failed(now, view, DeviceFault::Error);
                    }
                }
            }
            Err(e) => {
                self.stats.device_errors += 1;
                let _ = self
                    .controller
                    .handle_capture_failed(now, view, camera_fault(e.kind()));
            }
        }
    }

    fn progress_execution(&mut self, now: Instant, grasp: GraspId, tau: Vec<Waypoint>) {
        // Send the hand the configuration of the waypoint the arm has passed.
        let idx = self.arm.waypoint_index().unwrap_or(0);
        if let Some(w) = tau.get(idx.min(tau.len().saturating_sub(1))) {
            if let Err(e) = self
                .hand
                .set_targets(&JointTargets::new(w.config.to_flat(), HAND_SPEED))
            {
                self.stats.device_errors += 1;
                let _ = self.hand.hold();
                let _ = self.arm.stop();
                let _ =
                    self.controller
                        .handle_device_fault(now, Device::Hand, hand_fault(e.kind()));
                return;
            }
        }
        match self.arm.poll_arrived() {
            Ok(false) => self.busy = Busy::Executing { grasp, tau },
            Ok(true) => {
                let _ = self.controller.handle_execution_done(now, Ok(()));
            }
            Err(e) => {
                self.stats.device_errors += 1;
                let _ = self.hand.hold();
                let _ = self
                    .controller
                    .handle_execution_done(now, Err(arm_fault(e.kind())));
            }
        }
    }

    fn start(&mut self, now: Instant, cmd: Command) {
        self.stats.commands += 1;
        self.last_command = Some(cmd);
        match cmd {
            Command::MoveCamera { view, pose } => match self.arm.start_move(&pose) {
                Ok(()) => self.busy = Busy::Moving { view },
                Err(e) => {
                    self.stats.device_errors += 1;
                    let _ =
                        self.controller
                            .handle_camera_arrived(now, view, Err(arm_fault(e.kind())));
                }
            },
            Command::Capture { view } => {
                let size = match self.camera.intrinsics() {
                    Ok(k) => k.pixel_count(),
                    Err(e) => {
                        self.stats.device_errors += 1;
                        let _ = self.controller.handle_capture_failed(
                            now,
                            view,
                            camera_fault(e.kind()),
                        );
                        return;
                    }
                };
                self.frame.resize(size, 0);
                match self.camera.start_capture() {
                    Ok(()) => self.busy = Busy::Capturing { view },
                    Err(e) => {
                        self.stats.device_errors += 1;
                        let _ = self.controller.handle_capture_failed(
                            now,
                            view,
                            camera_fault(e.kind()),
                        );
                    }
                }
            }
            Command::Execute { grasp } => {
                let Some(tau) = self.controller.backend().trajectory(grasp) else {
                    let _ = self
                        .controller
                        .handle_execution_done(now, Err(DeviceFault::Error));
                    return;
                };
                match self.arm.start_trajectory(&tau) {
                    Ok(()) => self.busy = Busy::Executing { grasp, tau },
                    Err(e) => {
                        self.stats.device_errors += 1;
                        let _ = self
                            .controller
                            .handle_execution_done(now, Err(arm_fault(e.kind())));
                    }
                }
            }
            Command::Stop => {
                let _ = self.arm.stop();
                let _ = self.hand.hold();
                self.busy = Busy::Idle;
            }
        }
    }
}

fn hand_fault(k: gazegrasp_hal::hand::ErrorKind) -> DeviceFault {
    match k {
        gazegrasp_hal::hand::ErrorKind::Watchdog
        | gazegrasp_hal::hand::ErrorKind::Communication => DeviceFault::Timeout,
        _ => DeviceFault::Error,
    }
}
