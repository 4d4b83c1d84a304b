//! The sans-IO controller: Algorithms 1, 3 and 5 of the paper as an explicit
//! state machine.
//!
//! ## Driving it
//!
//! The firmware feeds device events in through the `handle_*` methods and
//! drains, in this order, after every input and whenever it is idle:
//!
//! 1. [`Controller::poll_event`] until `None` — the trace;
//! 2. [`Controller::poll_command`] — at most one device command.
//!
//! and calls [`Controller::handle_timeout`] when the instant returned by
//! [`Controller::poll_timeout`] has passed. No method reads a clock: `now` is
//! always an argument. Each call does a bounded amount of work: at most one
//! decision (a view selection over Ξ, a frame integration with one
//! `findGrasp`, or a p_collision evaluation over T).
//!
//! ## The algorithm
//!
//! Phase 1 (Alg 1): choose a view (Alg 2: head(Ξ) when V = ∅; Eq 6 when a grasp
//! is known; Eq 14 otherwise), capture, Γ ← Γ ⊎ segmented(γ), update Λ,
//! τ, Ω ← findGrasp(Γ, G), T ← T + τ, until CHECKSTOP = (|V| ≥ 2 ∧ |T| ≥ 1) ∨
//! |V| ≥ 7. Then τ* = argmin_{τ∈T} p(τ|Λ).
//!
//! With [`Config::hold_verdict`] (off by default) the planner's hold verdict
//! ([`Backend::predicted_to_hold`]) refines both: a grasp predicted to slip
//! joins T but is no Ω (the next view is Eq 14's, as with no grasp), and
//! τ* is the argmin of p among the grasps of T predicted to hold, among all
//! of T only when none is.
//!
//! Phase 2 (Alg 3/4): choose ξ, value = argmax/max u2 over the visible part of
//! Λc(τ*), capture, integrate; stop when value ≤ β. Then p = p(τ*|Λ).
//!
//! Alg 5: execute τ* when p < α; otherwise T ← T − {τ*} and cycle back to
//! phase 1 (with Ω = ∅, as Alg 1 starts).
//!
//! The evaluation baselines that do not keep the α guarantee: the budgeted
//! random strategy executes τ* whatever p once both its budgets are spent
//! (the paper's Sec. IV-A), and the planner-alone `Full` and `Single` plan
//! once, on Γ of all their views, and execute that plan whatever p.

use super::backend::{
    Backend, BackendError, GraspId, GraspReport, MAX_VIEWS, Utility, ViewId, ViewMask,
};
use super::command::{Command, DeviceFault};
use super::config::{Config, ConfigError, Strategy};
use super::phase::{FailReason, Phase};
use super::trace::{Device, Event, TraceEvent, ViewRule};
use crate::clock::Instant;
use crate::depth::DepthFrame;
use crate::rng::Prng;
use crate::snapshot::{Reader, SnapshotError, Writer};

/// Capacity of the trace queue between drains.
pub const TRACE_QUEUE: usize = 16;

/// Tags of the controller's and the backend's sections of a snapshot.
const SECTION_CONTROLLER: u32 = 0x4354_524c;
const SECTION_BACKEND: u32 = 0x4241_434b;

/// Capacity of T.
pub const MAX_TRAJECTORIES: usize = MAX_VIEWS;

/// Sub-stream ids under the controller's seed.
const STREAM_SELECT: u64 = 1;
const STREAM_PERCEPTION: u64 = 2;
const STREAM_PLANNER: u64 = 3;

/// What the controller is waiting for.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Wait {
    /// Nothing: the next poll makes a decision.
    Idle,
    /// The arm to reach `view`.
    Arrival {
        /// The view.
        view: ViewId,
        /// Give up (and retry) after this.
        deadline: Instant,
    },
    /// A frame from `view`.
    Frame {
        /// The view.
        view: ViewId,
        /// Give up (and retry) after this.
        deadline: Instant,
    },
    /// The trajectory of `grasp` to finish.
    Execution {
        /// τ*.
        grasp: GraspId,
        /// Stop after this.
        deadline: Instant,
    },
}

/// Inputs that were not expected in the current state (ignored, counted).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputError {
    /// The input does not match what the controller waits for.
    Unexpected,
    /// The trial is over; `reset` starts a new one.
    Finished,
}

impl core::fmt::Display for InputError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            InputError::Unexpected => f.write_str("input not expected in this state"),
            InputError::Finished => f.write_str("trial is over"),
        }
    }
}

impl core::error::Error for InputError {}

/// The controller's bookkeeping (everything but the backend), serialisable for
/// checkpoints.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct State {
    /// The phase.
    pub phase: Phase,
    /// What the controller waits for.
    pub wait: Wait,
    /// V as a set.
    pub visited: ViewMask,
    /// V in visiting order.
    pub order: heapless::Vec<ViewId, MAX_VIEWS>,
    /// Views excluded because the arm cannot reach them.
    pub unreachable: ViewMask,
    /// T.
    pub trajectories: heapless::Vec<GraspId, MAX_TRAJECTORIES>,
    /// The grasp of the most recent findGrasp (τ, Ω); `None` is Ω = ∅.
    pub latest: Option<GraspId>,
    /// τ* once phase 1 has stopped.
    pub chosen: Option<GraspId>,
    /// The last safety value (u2 of the chosen safety view).
    pub safety_value: Option<f32>,
    /// The last p_collision computed for τ*.
    pub p_collision: Option<f32>,
    /// Phase-1 views over the trial.
    pub views_phase1: u8,
    /// Phase-2 views over the trial.
    pub views_phase2: u8,
    /// Safety views in the current safety phase.
    pub safety_views_now: u8,
    /// |V| when the grasp was last fixed (the paper's "grasp views", t of Γ_t).
    pub grasp_views: u8,
    /// Reject cycles.
    pub rejections: u8,
    /// Retries used for the current device action.
    pub retries: u8,
    /// Inputs ignored as unexpected.
    pub ignored_inputs: u32,
    /// Next trace sequence number.
    pub seq: u32,
    /// A pending command.
    pub pending: Option<Command>,
    /// The rule and utility of the view being visited.
    pub current_rule: Option<(ViewRule, f32)>,
}

impl State {
    fn new() -> State {
        State {
            phase: Phase::Explore,
            wait: Wait::Idle,
            visited: ViewMask::EMPTY,
            order: heapless::Vec::new(),
            unreachable: ViewMask::EMPTY,
            trajectories: heapless::Vec::new(),
            latest: None,
            chosen: None,
            safety_value: None,
            p_collision: None,
            views_phase1: 0,
            views_phase2: 0,
            safety_views_now: 0,
            grasp_views: 0,
            rejections: 0,
            retries: 0,
            ignored_inputs: 0,
            seq: 0,
            pending: None,
            current_rule: None,
        }
    }
}

/// A summary of a trial for reports.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    /// The phase (Done or Failed when the trial is over).
    pub phase: Phase,
    /// |V|.
    pub views: u8,
    /// Phase-1 views.
    pub views_phase1: u8,
    /// Phase-2 views.
    pub views_phase2: u8,
    /// |V| when the grasp was last fixed.
    pub grasp_views: u8,
    /// p_collision of the last decision (`None` before the first).
    pub p_collision: Option<f32>,
    /// Reject cycles.
    pub rejections: u8,
    /// The executed (or last chosen) grasp.
    pub grasp: Option<GraspId>,
}

/// The active-vision grasp controller. See the module docs.
pub struct Controller<B: Backend> {
    backend: B,
    config: Config,
    seed: u64,
    rng_select: Prng,
    rng_perception: Prng,
    rng_planner: Prng,
    state: State,
    trace: heapless::Deque<TraceEvent, TRACE_QUEUE>,
    now: Instant,
}

impl<B: Backend> Controller<B> {
    /// A controller at the start of a trial. Fails on an invalid configuration.
    pub fn new(backend: B, config: Config, seed: u64) -> Result<Self, ConfigError> {
        config.validate()?;
        let mut c = Controller {
            backend,
            config,
            seed,
            rng_select: Prng::derive(seed, &[STREAM_SELECT]),
            rng_perception: Prng::derive(seed, &[STREAM_PERCEPTION]),
            rng_planner: Prng::derive(seed, &[STREAM_PLANNER]),
            state: State::new(),
            trace: heapless::Deque::new(),
            now: Instant::ZERO,
        };
        c.emit(Event::Started { seed });
        Ok(c)
    }

    /// Starts a new trial with `seed`: Γ, Λ, V, T forgotten.
    pub fn reset(&mut self, now: Instant, seed: u64) {
        self.now = now;
        self.backend.reset();
        self.seed = seed;
        self.rng_select = Prng::derive(seed, &[STREAM_SELECT]);
        self.rng_perception = Prng::derive(seed, &[STREAM_PERCEPTION]);
        self.rng_planner = Prng::derive(seed, &[STREAM_PLANNER]);
        self.state = State::new();
        self.trace.clear();
        self.emit(Event::Started { seed });
    }

    /// The backend.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// The backend, mutably (for the firmware to fetch τ for execution).
    pub fn backend_mut(&mut self) -> &mut B {
        &mut self.backend
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Replaces the configuration (validated). Takes effect at the next
    /// decision.
    pub fn set_config(&mut self, config: Config) -> Result<(), ConfigError> {
        config.validate()?;
        self.config = config;
        Ok(())
    }

    /// Writes the controller's whole state — configuration, seed, the three
    /// PRNG streams, the bookkeeping (phase, V, T, the chosen grasp…), the
    /// clock, the undrained trace events — and then the backend's (Γ, Λ, Ω,
    /// the held grasps) into `w`.
    pub fn save_into(&self, w: &mut Writer<'_>) -> Result<(), SnapshotError> {
        w.put(&SECTION_CONTROLLER)?;
        w.put(&self.config)?;
        w.put(&self.seed)?;
        w.put(&self.rng_select)?;
        w.put(&self.rng_perception)?;
        w.put(&self.rng_planner)?;
        w.put(&self.state)?;
        w.put(&self.now)?;
        w.put_len(self.trace.len())?;
        for e in self.trace.iter() {
            w.put(e)?;
        }
        w.put(&SECTION_BACKEND)?;
        self.backend.save(w)
    }

    /// An upper bound of the bytes [`Controller::save`] writes: a buffer of
    /// this size always holds the snapshot, whatever the state.
    pub fn snapshot_bound(&self) -> usize {
        use core::mem::size_of;
        // postcard never needs more than twice the in-memory size of plain
        // data (varints of u32/u64 take at most 5/10 bytes), plus tags.
        let own = size_of::<Config>()
            + size_of::<u64>()
            + 3 * size_of::<Prng>()
            + size_of::<State>()
            + size_of::<Instant>()
            + TRACE_QUEUE * size_of::<TraceEvent>();
        crate::snapshot::HEADER_LEN + 2 * own + 64 + self.backend.snapshot_bound()
    }

    /// A complete snapshot of the controller in `buf`; returns its length.
    pub fn save(&self, buf: &mut [u8]) -> Result<usize, SnapshotError> {
        let mut w = Writer::new(buf)?;
        self.save_into(&mut w)?;
        w.finish()
    }

    /// Reads back what [`Controller::save_into`] wrote. On `Err` the
    /// controller starts fresh: it is reset to the start of a trial with its
    /// current seed (nothing of a bad snapshot survives).
    pub fn restore_from(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        let res = self.try_restore(r);
        if res.is_err() {
            let (now, seed) = (self.now, self.seed);
            self.reset(now, seed);
        }
        res
    }

    fn try_restore(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        if r.take::<u32>()? != SECTION_CONTROLLER {
            return Err(SnapshotError::Malformed);
        }
        let config: Config = r.take()?;
        config.validate().map_err(|_| SnapshotError::Malformed)?;
        let seed: u64 = r.take()?;
        let rng_select: Prng = r.take()?;
        let rng_perception: Prng = r.take()?;
        let rng_planner: Prng = r.take()?;
        let state: State = r.take()?;
        let now: Instant = r.take()?;
        let n = r.take_len(TRACE_QUEUE)?;
        let mut trace = heapless::Deque::new();
        for _ in 0..n {
            let e: TraceEvent = r.take()?;
            trace.push_back(e).map_err(|_| SnapshotError::Mismatch)?;
        }
        if state
            .order
            .iter()
            .any(|&v| v as usize >= self.backend.view_count())
        {
            return Err(SnapshotError::Mismatch);
        }
        if r.take::<u32>()? != SECTION_BACKEND {
            return Err(SnapshotError::Malformed);
        }
        self.backend.restore(r)?;
        self.config = config;
        self.seed = seed;
        self.rng_select = rng_select;
        self.rng_perception = rng_perception;
        self.rng_planner = rng_planner;
        self.state = state;
        self.now = now;
        self.trace = trace;
        Ok(())
    }

    /// Resumes from a snapshot written by [`Controller::save`]. On `Err` the
    /// controller starts fresh (see [`Controller::restore_from`]).
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = match Reader::open(bytes) {
            Ok(r) => r,
            Err(e) => {
                let (now, seed) = (self.now, self.seed);
                self.reset(now, seed);
                return Err(e);
            }
        };
        self.restore_from(&mut r)?;
        if let Err(e) = r.finish() {
            let (now, seed) = (self.now, self.seed);
            self.reset(now, seed);
            return Err(e);
        }
        Ok(())
    }

    /// The seed of the current trial.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The bookkeeping state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.state.phase
    }

    /// A summary of the trial so far.
    pub fn summary(&self) -> Summary {
        Summary {
            phase: self.state.phase,
            views: self.state.visited.len() as u8,
            views_phase1: self.state.views_phase1,
            views_phase2: self.state.views_phase2,
            grasp_views: self.state.grasp_views,
            p_collision: self.state.p_collision,
            rejections: self.state.rejections,
            grasp: self.state.chosen,
        }
    }

    /// The candidate views Ξ − V (minus unreachable ones).
    pub fn candidates(&self) -> ViewMask {
        ViewMask::first(self.backend.view_count().min(MAX_VIEWS))
            .minus(self.state.visited)
            .minus(self.state.unreachable)
    }

    /// The next trace event, oldest first.
    #[must_use]
    pub fn poll_event(&mut self) -> Option<TraceEvent> {
        self.trace.pop_front()
    }

    /// When [`Controller::handle_timeout`] should next be called.
    #[must_use]
    pub fn poll_timeout(&self) -> Option<Instant> {
        match self.state.wait {
            Wait::Idle => None,
            Wait::Arrival { deadline, .. }
            | Wait::Frame { deadline, .. }
            | Wait::Execution { deadline, .. } => Some(deadline),
        }
    }

    /// The next device command. When the controller is idle this makes one
    /// decision (bounded work) and may return its command. Returns `None` when
    /// waiting for a device, when the trial is over, or when the trace queue
    /// must be drained first.
    #[must_use]
    pub fn poll_command(&mut self, now: Instant) -> Option<Command> {
        self.now = now;
        if let Some(c) = self.state.pending.take() {
            return Some(c);
        }
        if self.state.wait != Wait::Idle || self.state.phase.is_terminal() {
            return None;
        }
        // Back-pressure: one decision emits at most four events.
        if self.trace.capacity() - self.trace.len() < 4 {
            return None;
        }
        self.advance();
        self.state.pending.take()
    }

    /// True when the controller will make a decision at the next
    /// `poll_command` (it is not waiting for a device and not finished).
    pub fn is_idle(&self) -> bool {
        self.state.wait == Wait::Idle && !self.state.phase.is_terminal()
    }

    /// The arm reached (or failed to reach) the view it was sent to.
    pub fn handle_camera_arrived(
        &mut self,
        now: Instant,
        view: ViewId,
        result: Result<(), DeviceFault>,
    ) -> Result<(), InputError> {
        self.now = now;
        self.check_live()?;
        match self.state.wait {
            Wait::Arrival { view: v, .. } if v == view => {}
            _ => return self.unexpected(),
        }
        match result {
            Ok(()) => {
                self.state.retries = 0;
                self.state.pending = Some(Command::Capture { view });
                self.state.wait = Wait::Frame {
                    view,
                    deadline: now.saturating_add(self.config.capture_timeout),
                };
            }
            Err(DeviceFault::Unreachable) => {
                self.state.unreachable.insert(view);
                self.state.retries = 0;
                self.state.wait = Wait::Idle;
                self.emit(Event::ViewUnreachable { view });
            }
            Err(_) => self.arm_failed(view),
        }
        Ok(())
    }

    /// A frame captured at `view`. Integrates it and, in phase 1, plans.
    pub fn handle_frame(
        &mut self,
        now: Instant,
        view: ViewId,
        frame: &DepthFrame<'_>,
    ) -> Result<(), InputError> {
        self.now = now;
        self.check_live()?;
        match self.state.wait {
            Wait::Frame { view: v, .. } if v == view => {}
            _ => return self.unexpected(),
        }
        let phase1 = self.state.phase.is_phase1();
        // The full-reconstruction baseline plans once, on the whole of Γ,
        // when its views are taken (in `finish_phase1`), not after each.
        let plans_now = phase1 && !self.plans_once_at_the_end();
        let integrated = if plans_now {
            self.backend.integrate_and_plan(
                view,
                frame,
                &mut self.rng_perception,
                &mut self.rng_planner,
            )
        } else {
            self.backend
                .integrate(view, frame, &mut self.rng_perception)
                .map(|r| (r, Ok(None)))
        };
        let (report, planned) = match integrated {
            Ok(r) => r,
            Err(BackendError::BadFrame) => {
                self.capture_failed(view);
                return Ok(());
            }
            Err(BackendError::Capacity) => {
                self.fail(FailReason::Capacity);
                return Ok(());
            }
            Err(e) => {
                self.fail_backend(e);
                return Ok(());
            }
        };
        self.state.retries = 0;
        self.state.wait = Wait::Idle;
        self.state.visited.insert(view);
        // |V| ≤ MAX_VIEWS = capacity of `order`; a failed push cannot happen.
        let _ = self.state.order.push(view);
        if phase1 {
            self.state.views_phase1 = self.state.views_phase1.saturating_add(1);
        } else {
            self.state.views_phase2 = self.state.views_phase2.saturating_add(1);
            self.state.safety_views_now = self.state.safety_views_now.saturating_add(1);
        }
        self.emit(Event::Integrated {
            view,
            object_points: report.object_points,
            cloud_points: report.cloud_points,
            degraded: report.degraded,
        });
        if phase1 {
            if plans_now {
                self.plan(planned);
            }
            if self.phase1_should_stop() {
                self.finish_phase1();
            }
        } else if self.state.phase == Phase::Safety && self.safety_should_stop() {
            self.emit(Event::SafetyStopped {
                value: self.state.safety_value.unwrap_or(0.0),
            });
            self.decide();
        }
        Ok(())
    }

    /// The camera reported an error instead of a frame.
    pub fn handle_capture_failed(
        &mut self,
        now: Instant,
        view: ViewId,
        _fault: DeviceFault,
    ) -> Result<(), InputError> {
        self.now = now;
        self.check_live()?;
        match self.state.wait {
            Wait::Frame { view: v, .. } if v == view => {}
            _ => return self.unexpected(),
        }
        self.capture_failed(view);
        Ok(())
    }

    /// The trajectory finished (`Ok`) or a device reported an error during it.
    pub fn handle_execution_done(
        &mut self,
        now: Instant,
        result: Result<(), DeviceFault>,
    ) -> Result<(), InputError> {
        self.now = now;
        self.check_live()?;
        let grasp = match self.state.wait {
            Wait::Execution { grasp, .. } => grasp,
            _ => return self.unexpected(),
        };
        self.state.wait = Wait::Idle;
        match result {
            Ok(()) => {
                self.state.phase = Phase::Done;
                self.emit(Event::Executed { grasp });
            }
            Err(_) => {
                self.state.pending = Some(Command::Stop);
                self.emit(Event::Fault {
                    device: Device::Hand,
                    retry: false,
                });
                self.fail(FailReason::ExecutionFault);
            }
        }
        Ok(())
    }

    /// A device reports a fault outside a command's answer (e.g. the hand's
    /// watchdog). During execution this stops the trial; otherwise it is
    /// recorded and the trial continues.
    pub fn handle_device_fault(
        &mut self,
        now: Instant,
        device: Device,
        _fault: DeviceFault,
    ) -> Result<(), InputError> {
        self.now = now;
        self.check_live()?;
        if let Wait::Execution { .. } = self.state.wait {
            self.state.wait = Wait::Idle;
            self.state.pending = Some(Command::Stop);
            self.emit(Event::Fault {
                device,
                retry: false,
            });
            self.fail(FailReason::ExecutionFault);
        } else {
            self.emit(Event::Fault {
                device,
                retry: true,
            });
        }
        Ok(())
    }

    /// Call when `now` has passed the instant of [`Controller::poll_timeout`].
    pub fn handle_timeout(&mut self, now: Instant) {
        self.now = now;
        match self.state.wait {
            Wait::Arrival { view, deadline } if now >= deadline => self.arm_failed(view),
            Wait::Frame { view, deadline } if now >= deadline => self.capture_failed(view),
            Wait::Execution { deadline, .. } if now >= deadline => {
                self.state.wait = Wait::Idle;
                self.state.pending = Some(Command::Stop);
                self.fail(FailReason::ExecutionTimeout);
            }
            _ => {}
        }
    }

    /// An operator stops the trial: every motion stops, the trial fails with
    /// [`FailReason::Stopped`].
    pub fn stop(&mut self, now: Instant) {
        self.now = now;
        if self.state.phase.is_terminal() {
            return;
        }
        self.state.wait = Wait::Idle;
        self.state.pending = Some(Command::Stop);
        self.fail(FailReason::Stopped);
    }

    /// Utilities of every candidate view under the rule the controller would
    /// use next (for the console's `views`). Entries of non-candidates are NaN.
    /// Returns the rule, or `None` when no utility-driven choice is pending.
    pub fn view_utilities(
        &mut self,
        out: &mut [f32; MAX_VIEWS],
    ) -> Result<Option<ViewRule>, BackendError> {
        out.iter_mut().for_each(|u| *u = f32::NAN);
        let which = match self.state.phase {
            Phase::Explore | Phase::ContactNbv => match self.state.latest {
                Some(g) => (Utility::Contact(g), ViewRule::Contact),
                None => (Utility::ObjectGain, ViewRule::Gain),
            },
            Phase::Safety => match self.state.chosen {
                Some(g) => (Utility::SafetyGain(g), ViewRule::Safety),
                None => return Ok(None),
            },
            _ => return Ok(None),
        };
        let cands = self.candidates();
        self.backend
            .utilities(which.0, cands, self.state.visited, out)?;
        Ok(Some(which.1))
    }

    // ----- internals -------------------------------------------------------

    fn check_live(&self) -> Result<(), InputError> {
        if self.state.phase.is_terminal() {
            Err(InputError::Finished)
        } else {
            Ok(())
        }
    }

    fn unexpected(&mut self) -> Result<(), InputError> {
        self.state.ignored_inputs = self.state.ignored_inputs.saturating_add(1);
        Err(InputError::Unexpected)
    }

    fn emit(&mut self, event: Event) {
        let ev = TraceEvent {
            seq: self.state.seq,
            t_us: self.now.as_micros(),
            phase: self.state.phase,
            views: self.state.visited.len() as u8,
            trajectories: self.state.trajectories.len() as u8,
            event,
        };
        self.state.seq = self.state.seq.wrapping_add(1);
        if self.trace.is_full() {
            // Only reachable if the caller ignores the documented drain
            // order; keep the newest information (the oldest is dropped).
            let _ = self.trace.pop_front();
        }
        let _ = self.trace.push_back(ev);
    }

    fn fail(&mut self, reason: FailReason) {
        self.state.phase = Phase::Failed(reason);
        self.emit(Event::Failed { reason });
    }

    /// Fails on a backend error: `Failed(capacity)` when a store ran out,
    /// `Failed(backend)` otherwise.
    fn fail_backend(&mut self, e: BackendError) {
        self.fail(match e {
            BackendError::Capacity => FailReason::Capacity,
            _ => FailReason::Backend,
        });
    }

    fn arm_failed(&mut self, view: ViewId) {
        let retry = self.state.retries < self.config.device_retries;
        self.emit(Event::Fault {
            device: Device::Arm,
            retry,
        });
        if retry {
            self.state.retries += 1;
            self.send_to(view);
        } else {
            self.state.wait = Wait::Idle;
            self.fail(FailReason::ArmFault);
        }
    }

    fn capture_failed(&mut self, view: ViewId) {
        let retry = self.state.retries < self.config.device_retries;
        self.emit(Event::Fault {
            device: Device::Camera,
            retry,
        });
        if retry {
            self.state.retries += 1;
            self.state.pending = Some(Command::Capture { view });
            self.state.wait = Wait::Frame {
                view,
                deadline: self.now.saturating_add(self.config.capture_timeout),
            };
        } else {
            self.state.wait = Wait::Idle;
            self.fail(FailReason::CameraFault);
        }
    }

    fn send_to(&mut self, view: ViewId) {
        match self.backend.view_pose(view) {
            Some(pose) => {
                self.state.pending = Some(Command::MoveCamera { view, pose });
                self.state.wait = Wait::Arrival {
                    view,
                    deadline: self.now.saturating_add(self.config.move_timeout),
                };
            }
            None => {
                self.state.wait = Wait::Idle;
                self.fail(FailReason::Backend);
            }
        }
    }

    /// One decision in the current phase.
    fn advance(&mut self) {
        match self.state.phase {
            Phase::Explore | Phase::ContactNbv => self.select_phase1(),
            Phase::Safety => self.select_safety(),
            Phase::Reject => self.reject(),
            Phase::Execute => {
                // Entered with a pending Execute; reaching here means the
                // command was consumed without a wait, which cannot happen.
                if let Some(g) = self.state.chosen {
                    self.start_execution(g);
                }
            }
            Phase::Done | Phase::Failed(_) => {}
        }
    }

    fn has_safety_phase(&self) -> bool {
        matches!(
            self.config.strategy,
            Strategy::Nbv | Strategy::Random { .. } | Strategy::SafetyOnly
        )
    }

    /// The full-reconstruction baseline: phase-1 frames are integrated
    /// without planning, and Γ of them all is planned on once.
    fn plans_once_at_the_end(&self) -> bool {
        matches!(self.config.strategy, Strategy::Full { .. })
    }

    /// Alg 2 (or its baseline substitutes): picks the next phase-1 view.
    fn select_phase1(&mut self) {
        let cands = self.candidates();
        if cands.is_empty() {
            self.finish_phase1();
            return;
        }
        let n_views = self.backend.view_count().min(MAX_VIEWS);
        let choice = if self.state.visited.is_empty() && !self.state.unreachable.contains(0) {
            Some((0, ViewRule::Head, 0.0))
        } else {
            match self.config.strategy {
                Strategy::Nbv => {
                    let which = match self.state.latest {
                        Some(g) => (Utility::Contact(g), ViewRule::Contact),
                        None => (Utility::ObjectGain, ViewRule::Gain),
                    };
                    match self.argmax(which.0, cands) {
                        Ok(Some((v, u))) => Some((v, which.1, u)),
                        Ok(None) => None,
                        Err(e) => {
                            self.fail_backend(e);
                            return;
                        }
                    }
                }
                Strategy::Random { .. } | Strategy::SafetyOnly => {
                    self.random_view(cands).map(|v| (v, ViewRule::Random, 0.0))
                }
                Strategy::Full { views } => {
                    fixed_spread(n_views, views as usize, cands).map(|v| (v, ViewRule::Fixed, 0.0))
                }
                Strategy::Single => cands.nth(0).map(|v| (v, ViewRule::Fixed, 0.0)),
            }
        };
        match choice {
            Some((v, rule, u)) => {
                self.state.current_rule = Some((rule, u));
                self.emit(Event::ViewChosen {
                    view: v,
                    rule,
                    utility: u,
                });
                self.send_to(v);
            }
            None => self.finish_phase1(),
        }
    }

    fn random_view(&mut self, cands: ViewMask) -> Option<ViewId> {
        let n = cands.len() as u32;
        if n == 0 {
            return None;
        }
        let k = self.rng_select.below(n);
        cands.nth(k as usize)
    }

    /// argmax of a utility over `cands`; ties go to the lowest view index;
    /// NaN counts as −∞.
    fn argmax(
        &mut self,
        which: Utility,
        cands: ViewMask,
    ) -> Result<Option<(ViewId, f32)>, BackendError> {
        let mut u = [f32::NAN; MAX_VIEWS];
        self.backend
            .utilities(which, cands, self.state.visited, &mut u)?;
        let mut best: Option<(ViewId, f32)> = None;
        for v in cands.iter() {
            let val = u[v as usize];
            let val = if val.is_nan() { f32::NEG_INFINITY } else { val };
            match best {
                Some((_, b)) if val <= b => {}
                _ => best = Some((v, val)),
            }
        }
        Ok(best)
    }

    /// T = append(T, τ) for the outcome of τ, Ω = findGrasp(Γ, G) (planned
    /// with the frame, [`Backend::integrate_and_plan`]).
    fn plan(&mut self, planned: Result<Option<GraspReport>, BackendError>) {
        match planned {
            Ok(Some(r)) => {
                if self.state.trajectories.push(r.id).is_err() {
                    // T is full: the new grasp cannot be remembered.
                    self.backend.release_grasp(r.id);
                    self.emit(Event::NoGrasp);
                    return;
                }
                if self.predicted_to_slip(r.id) {
                    // Ω = ∅: the next view is chosen by information gain.
                    self.state.latest = None;
                    self.state.phase = Phase::Explore;
                } else {
                    self.state.latest = Some(r.id);
                    self.state.phase = Phase::ContactNbv;
                }
                self.emit(Event::GraspFound {
                    grasp: r.id,
                    score: r.score,
                    contacts: r.contacts,
                });
            }
            Ok(None) | Err(BackendError::Capacity) => {
                self.state.latest = None;
                self.state.phase = Phase::Explore;
                self.emit(Event::NoGrasp);
            }
            Err(_) => self.fail(FailReason::Backend),
        }
    }

    /// The planner predicted grasp `g` to slip, and the controller is told
    /// to use that ([`Config::hold_verdict`]).
    fn predicted_to_slip(&self, g: GraspId) -> bool {
        self.config.hold_verdict && self.backend.predicted_to_hold(g) == Some(false)
    }

    /// CHECKSTOP (Alg 1) and its baseline variants.
    fn phase1_should_stop(&self) -> bool {
        if self.state.phase.is_terminal() {
            return false;
        }
        let v = self.state.visited.len();
        let t = self.state.trajectories.len();
        let min = self.config.min_views as usize;
        let max = self.config.max_views as usize;
        let checkstop = (v >= min && t >= 1) || v >= max;
        let exhausted = self.candidates().is_empty();
        match self.config.strategy {
            Strategy::Nbv | Strategy::Random { budget: None } | Strategy::SafetyOnly => {
                checkstop || exhausted
            }
            Strategy::Random { budget: Some(b) } => {
                (checkstop && self.state.views_phase1 >= b.phase1) || exhausted
            }
            Strategy::Full { views } => v >= views as usize || exhausted,
            Strategy::Single => v >= 1 || exhausted,
        }
    }

    /// τ* = argmin_{τ∈T} p(τ|Λ), then safety exploration or the decision.
    fn finish_phase1(&mut self) {
        if self.plans_once_at_the_end()
            && self.state.trajectories.is_empty()
            && !self.state.visited.is_empty()
        {
            // The full-reconstruction baseline's one plan, on Γ of all its
            // views (Kopicki et al. plan once on the merged cloud). It is
            // executed whatever its p (`decide`), so this runs once a trial.
            let planned = self.backend.find_grasp(&mut self.rng_planner);
            self.plan(planned);
            if self.state.phase.is_terminal() {
                return;
            }
        }
        if self.state.trajectories.is_empty() {
            let reason = if self.candidates().is_empty()
                && self.state.visited.len() < self.config.max_views as usize
            {
                FailReason::NoViewsLeft
            } else {
                FailReason::NoGrasp
            };
            self.fail(reason);
            return;
        }
        // argmin p ⇔ argmax κ = ln(1 − p). κ does not saturate where p
        // rounds to 1.0 in f32, so paths that are all but certain to collide
        // still rank, by how many of their voxels are unseen or occupied;
        // ties (p = 0 most often) go to the earliest plan. With the hold
        // verdict, the plans predicted to hold rank first.
        let mut best: Option<(GraspId, (bool, f64))> = None;
        for i in 0..self.state.trajectories.len() {
            let g = self.state.trajectories[i];
            let k = match self.backend.collision_log(g) {
                Ok(k) if !k.is_nan() => k,
                Ok(_) => f64::NEG_INFINITY,
                Err(e) => {
                    self.fail_backend(e);
                    return;
                }
            };
            let key = (!self.predicted_to_slip(g), k);
            match best {
                Some((_, b)) if key <= b => {}
                _ => best = Some((g, key)),
            }
        }
        let Some((g, _)) = best else {
            self.fail(FailReason::NoGrasp);
            return;
        };
        let Some(p) = self.p_collision_of(g) else {
            return;
        };
        self.state.chosen = Some(g);
        self.state.p_collision = Some(p);
        self.state.grasp_views = self.state.visited.len() as u8;
        self.state.safety_views_now = 0;
        self.state.safety_value = None;
        if self.has_safety_phase() {
            self.state.phase = Phase::Safety;
            self.emit(Event::Chosen {
                grasp: g,
                p_collision: p,
            });
        } else {
            self.emit(Event::Chosen {
                grasp: g,
                p_collision: p,
            });
            self.decide();
        }
    }

    fn safety_should_stop(&self) -> bool {
        // The per-phase guard; a budgeted random baseline takes its whole
        // phase-2 budget in its one safety phase (nbv may have spent it over
        // several, between reject cycles).
        let cap = match self.config.strategy {
            Strategy::Random { budget: Some(b) } => self.config.max_safety_views.max(b.phase2),
            _ => self.config.max_safety_views,
        };
        if self.candidates().is_empty() || self.state.safety_views_now >= cap {
            return true;
        }
        match self.config.strategy {
            Strategy::Random { budget: Some(b) } => self.state.views_phase2 >= b.phase2,
            _ => !(self.state.safety_value.unwrap_or(0.0) > self.config.beta),
        }
    }

    /// Alg 4 (or uniform for the baseline): the next safety view.
    fn select_safety(&mut self) {
        let Some(g) = self.state.chosen else {
            self.fail(FailReason::Backend);
            return;
        };
        let cands = self.candidates();
        let budget_spent = matches!(self.config.strategy, Strategy::Random { budget: Some(b) } if self.state.views_phase2 >= b.phase2);
        if cands.is_empty() || budget_spent {
            self.emit(Event::SafetyStopped {
                value: self.state.safety_value.unwrap_or(0.0),
            });
            self.decide();
            return;
        }
        let pick = match self.config.strategy {
            Strategy::Random { .. } => match self.random_view(cands) {
                Some(v) => {
                    let mut u = [f32::NAN; MAX_VIEWS];
                    let mut one = ViewMask::EMPTY;
                    one.insert(v);
                    match self.backend.utilities(
                        Utility::SafetyGain(g),
                        one,
                        self.state.visited,
                        &mut u,
                    ) {
                        Ok(()) => Some((v, ViewRule::Random, u[v as usize])),
                        Err(e) => {
                            self.fail_backend(e);
                            return;
                        }
                    }
                }
                None => None,
            },
            _ => match self.argmax(Utility::SafetyGain(g), cands) {
                Ok(Some((v, u))) => Some((v, ViewRule::Safety, u)),
                Ok(None) => None,
                Err(e) => {
                    self.fail_backend(e);
                    return;
                }
            },
        };
        match pick {
            Some((v, rule, u)) => {
                let u = if u.is_finite() { u } else { 0.0 };
                self.state.safety_value = Some(u);
                self.state.current_rule = Some((rule, u));
                self.emit(Event::ViewChosen {
                    view: v,
                    rule,
                    utility: u,
                });
                self.send_to(v);
            }
            None => {
                self.emit(Event::SafetyStopped {
                    value: self.state.safety_value.unwrap_or(0.0),
                });
                self.decide();
            }
        }
    }

    /// p(τ|Λ) of grasp `g` (1 when not finite); on a backend error the
    /// trial fails and `None` is returned.
    fn p_collision_of(&mut self, g: GraspId) -> Option<f32> {
        match self.backend.p_collision(g) {
            Ok(p) if p.is_finite() => Some(p),
            Ok(_) => Some(1.0),
            Err(e) => {
                self.fail_backend(e);
                None
            }
        }
    }

    /// Alg 5 lines 9–12: execute when p(τ*|Λ) < α, else reject.
    fn decide(&mut self) {
        let Some(g) = self.state.chosen else {
            self.fail(FailReason::Backend);
            return;
        };
        let Some(p) = self.p_collision_of(g) else {
            return;
        };
        self.state.p_collision = Some(p);
        // The budgeted random baseline (the paper's Sec. IV-A) has no views
        // left to cycle back with once both phases' budgets are spent: τ* is
        // executed whatever its p_collision, as in the paper's trials (it
        // executed trajectories with p_collision 1.0, Sec. IV-B).
        let budget_spent = matches!(
            self.config.strategy,
            Strategy::Random { budget: Some(b) }
                if self.state.views_phase1 >= b.phase1 && self.state.views_phase2 >= b.phase2
        );
        // The planner-alone baselines (Kopicki et al.'s one and seven views)
        // have no collision test of their own: their one plan is executed
        // whatever its p_collision, which is reported.
        let planner_alone = !self.has_safety_phase();
        let execute = p < self.config.alpha || budget_spent || planner_alone;
        if execute {
            self.state.phase = Phase::Execute;
            self.emit(Event::Decision {
                grasp: g,
                p_collision: p,
                execute,
            });
            self.start_execution(g);
        } else {
            self.state.phase = Phase::Reject;
            self.emit(Event::Decision {
                grasp: g,
                p_collision: p,
                execute,
            });
        }
    }

    fn start_execution(&mut self, g: GraspId) {
        self.state.pending = Some(Command::Execute { grasp: g });
        self.state.wait = Wait::Execution {
            grasp: g,
            deadline: self.now.saturating_add(self.config.execute_timeout),
        };
    }

    /// T ← T − {τ*}; back to phase 1 with Ω = ∅.
    fn reject(&mut self) {
        let Some(g) = self.state.chosen.take() else {
            self.fail(FailReason::Backend);
            return;
        };
        if let Some(i) = self.state.trajectories.iter().position(|&t| t == g) {
            self.state.trajectories.remove(i);
        }
        self.backend.release_grasp(g);
        if self.state.latest == Some(g) {
            self.state.latest = None;
        }
        self.state.rejections = self.state.rejections.saturating_add(1);
        self.state.latest = None;
        self.state.phase = Phase::Explore;
        self.emit(Event::Rejected {
            grasp: g,
            rejections: self.state.rejections,
        });
        if self.state.rejections > self.config.max_rejections {
            self.fail(FailReason::AllRejected);
            return;
        }
        let more_views = self.has_safety_phase() && !self.candidates().is_empty();
        if !more_views {
            if self.state.trajectories.is_empty() {
                self.fail(FailReason::AllRejected);
            } else {
                // No view left to take: choose the next τ* from what T holds.
                self.finish_phase1();
            }
        }
    }
}

/// The full-reconstruction baseline's views: `k` views spread evenly over Ξ
/// (indices 0, n/k, 2n/k, …); returns the first of them still in `cands`,
/// else the lowest candidate.
fn fixed_spread(n: usize, k: usize, cands: ViewMask) -> Option<ViewId> {
    let k = k.max(1);
    for i in 0..k {
        let v = (i * n / k) as u8;
        if cands.contains(v) {
            return Some(v);
        }
    }
    cands.nth(0)
}
