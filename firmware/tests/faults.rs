//! Fault injection on whole simulated trials (issue 8): random device-fault
//! schedules and random console input must never make the controller panic,
//! must end every trial in `Done` or `Failed(reason)` within a bounded
//! simulated time, and must never command a trajectory whose p_collision is
//! ≥ α. Capacity exhaustion must end in `Failed(capacity)` or a degraded but
//! safe trial.
//!
//! Whole trials take seconds, so the trials here use a small configuration:
//! the 320×240 camera, a 5 mm map, a small planner (few candidates, short
//! annealing), at most three phase-1 views and the `coke` scene. The number of random
//! cases is `PROPTEST_CASES` (default 16).

use std::time::Duration;

use gazegrasp_core::console::{self, Action, ConsoleCommand};
use gazegrasp_core::controller::{Command, Event, FailReason, Phase, TraceEvent};
use gazegrasp_core::grasp::{GraspType, PlannerConfig};
use gazegrasp_core::rng::Prng;
use gazegrasp_firmware::runner::Executable;
use gazegrasp_firmware::trial::{
    CameraMode, Capacities, Model, SimRunner, TrialObserver, TrialReport, TrialSetup, learn_models,
    run_trial_observed,
};
use gazegrasp_hal::arm::ErrorKind as ArmKind;
use gazegrasp_hal::camera::ErrorKind as CamKind;
use gazegrasp_sim::faults::{ArmFault, CameraFault, FaultPlan, FaultSpec, HandFault};
use gazegrasp_sim::scene::builtin_scene;
use proptest::prelude::*;
use proptest::test_runner::{Config as PropConfig, RngAlgorithm, TestRng, TestRunner};

/// The small configuration every trial here uses.
fn small_setup(scene: &str, seed: u64) -> TrialSetup {
    let mut s = TrialSetup::new(builtin_scene(scene).expect("built-in scene"), seed);
    s.camera = CameraMode::Qvga;
    // 320×240 pixels are ~2.8 mm apart at the views' range: a 5 mm map keeps
    // the carving of free space dense enough for p_collision to clear.
    s.active.resolution = 0.005;
    s.controller.max_views = 3;
    s.controller.max_safety_views = 2;
    s.controller.max_rejections = 2;
    s.controller.move_timeout = Duration::from_secs(8);
    s.controller.capture_timeout = Duration::from_millis(500);
    s.controller.execute_timeout = Duration::from_secs(30);
    s.capacities = Capacities {
        nodes: 1 << 20,
        cloud: 20_000,
        candidates: 12,
        stage1: 96,
        query_per_link: 512,
        block: 1 << 20,
        grasps: 16,
        ..Capacities::default()
    };
    s.planner = PlannerConfig {
        query_samples: 512,
        stage1_steps: 12,
        stage2_steps: 12,
        ..PlannerConfig::default()
    };
    s.max_sim_time = Duration::from_secs(4 * 3600);
    s
}

fn models() -> Vec<Model> {
    learn_models(&[GraspType::Pinch]).expect("built-in demonstrations")
}

/// An upper bound on the simulated time of one trial (one `reset` to the
/// end) under `setup`: every view of Ξ visited at most once, each with every
/// move and capture retry timing out, plus one execution.
fn time_bound(setup: &TrialSetup) -> Duration {
    let c = &setup.controller;
    let views = gazegrasp_core::views::ViewSet::standard().len() as u32;
    let tries = c.device_retries as u32 + 1;
    let tick = gazegrasp_firmware::trial::TICK;
    let per_view = (c.move_timeout + c.capture_timeout + 4 * tick) * tries;
    per_view * views + c.execute_timeout + tick * 400
}

/// Watches a trial: checks every executed trajectory against α and types
/// the scripted console lines.
#[derive(Default)]
struct Watch {
    /// Console lines by runner tick.
    console: Vec<(u64, String)>,
    tick: u64,
    /// α in force for the events of the current tick.
    alpha: f32,
    /// `Decision { execute: true }` not yet matched with a trajectory.
    approved: Vec<(u16, f32)>,
    /// Trajectories the arm has been handed so far (checked).
    seen_trajectories: usize,
    /// Safety violations (must stay empty).
    violations: Vec<String>,
    resets: u32,
    stops: u32,
    replies: usize,
    decisions: usize,
    executions: usize,
}

impl Watch {
    fn new(alpha: f32, console: Vec<(u64, String)>) -> Watch {
        Watch {
            console,
            alpha,
            ..Watch::default()
        }
    }
}

impl TrialObserver for Watch {
    fn on_event(&mut self, e: &TraceEvent) {
        if let Event::Decision {
            grasp,
            p_collision,
            execute,
        } = e.event
        {
            self.decisions += 1;
            if execute != (p_collision < self.alpha) {
                self.violations.push(format!(
                    "decision execute={execute} with p={p_collision} and alpha={}",
                    self.alpha
                ));
            }
            if execute {
                self.approved.push((grasp.0, p_collision));
            }
        }
        if let Event::Started { .. } = e.event {
            // A new trial: approvals of the old one no longer count.
            self.approved.clear();
        }
    }

    fn after_tick<B: Executable>(&mut self, runner: &mut SimRunner<B>) {
        self.tick += 1;
        // Every trajectory handed to the arm must be τ* of an approval of
        // this trial, and p(τ*|Λ) recomputed now must still be < α.
        let n = runner.arm_mut().trajectories().len();
        while self.seen_trajectories < n {
            let i = self.seen_trajectories;
            self.seen_trajectories += 1;
            self.executions += 1;
            let grasp = match runner.last_command() {
                Some(Command::Execute { grasp }) => *grasp,
                other => {
                    self.violations
                        .push(format!("trajectory {i} started after command {other:?}"));
                    continue;
                }
            };
            let Some(pos) = self.approved.iter().position(|(g, _)| *g == grasp.0) else {
                self.violations.push(format!(
                    "trajectory of grasp {} was never approved",
                    grasp.0
                ));
                continue;
            };
            let (_, p_decided) = self.approved.remove(pos);
            let tau = runner.arm_mut().trajectories()[i].clone();
            let backend = runner.controller_mut().backend_mut();
            if backend.trajectory(grasp) != Some(tau) {
                self.violations.push(format!(
                    "arm got a trajectory other than grasp {}'s",
                    grasp.0
                ));
            }
            match backend.p_collision(grasp) {
                Ok(p) if p < self.alpha && p == p_decided => {}
                other => self.violations.push(format!(
                    "executed grasp {}: p now {other:?}, decided {p_decided}, alpha {}",
                    grasp.0, self.alpha
                )),
            }
        }
        // Console lines typed after this tick.
        let now = runner.clock_mut().now();
        let lines: Vec<String> = self
            .console
            .iter()
            .filter(|(t, _)| *t == self.tick)
            .map(|(_, l)| l.clone())
            .collect();
        for line in lines {
            let mut reply = String::new();
            match console::parse(&line) {
                Ok(cmd) => {
                    if matches!(cmd, ConsoleCommand::Reset(_)) {
                        self.resets += 1;
                    }
                    if matches!(cmd, ConsoleCommand::Stop)
                        && !runner.controller().phase().is_terminal()
                    {
                        self.stops += 1;
                    }
                    let c = runner.controller_mut();
                    match console::apply(c, now, cmd, &mut reply) {
                        Ok(Action::Done | Action::Trace(_)) => {}
                        // Stepping and files are the firmware's to answer
                        // (the runner keeps ticking either way); the core
                        // writes nothing for them.
                        Ok(Action::Step(_) | Action::Run | Action::Save(_) | Action::Load(_)) => {
                            if !reply.is_empty() {
                                self.violations
                                    .push(format!("core replied to {line:?}: {reply:?}"));
                            }
                            continue;
                        }
                        Err(e) => self.violations.push(format!("console reply failed: {e}")),
                    }
                }
                Err(e) => {
                    let _ = console::write_error(e, &mut reply);
                }
            }
            if !reply.ends_with('\n') {
                self.violations
                    .push(format!("console reply to {line:?} not a line: {reply:?}"));
            }
            self.replies += 1;
            self.alpha = runner.controller().config().alpha;
        }
    }
}

/// The properties every trial must have, whatever was injected.
fn check_trial(setup: &TrialSetup, report: &TrialReport, watch: &Watch) -> Result<(), String> {
    if !watch.violations.is_empty() {
        return Err(format!("safety violations: {:?}", watch.violations));
    }
    let phase = report.summary.phase;
    if !phase.is_terminal() {
        return Err(format!("trial ended in {phase}"));
    }
    if phase == Phase::Failed(FailReason::Stopped) && watch.stops == 0 {
        return Err(format!(
            "stopped without a console stop: hit the {:?} limit",
            setup.max_sim_time
        ));
    }
    let bound = time_bound(setup) * (watch.resets + 1);
    if report.sim_time > bound {
        return Err(format!(
            "trial took {:?} simulated, bound {bound:?}",
            report.sim_time
        ));
    }
    // The trace ends with the terminal event.
    match report.trace.last().map(|e| e.event) {
        Some(Event::Executed { .. }) if phase == Phase::Done => {}
        Some(Event::Failed { reason }) if phase == Phase::Failed(reason) => {}
        other => return Err(format!("last event {other:?} for phase {phase}")),
    }
    // Done means exactly one approved trajectory reached the arm.
    if phase == Phase::Done && watch.executions == 0 {
        return Err("Done without a trajectory".into());
    }
    Ok(())
}

fn camera_fault() -> impl Strategy<Value = CameraFault> + Clone {
    prop_oneof![
        Just(CameraFault::Drop),
        Just(CameraFault::Zero),
        Just(CameraFault::Garbage),
        Just(CameraFault::NonFiniteIntrinsics),
        Just(CameraFault::NanIntrinsics),
        Just(CameraFault::WrongSize),
        Just(CameraFault::Truncated),
        (0u64..1500).prop_map(|ms| CameraFault::Late(Duration::from_millis(ms))),
        Just(CameraFault::Refused(CamKind::Disconnected)),
        Just(CameraFault::Failed(CamKind::FrameLost)),
        Just(CameraFault::Failed(CamKind::Timeout)),
    ]
}

fn arm_fault() -> impl Strategy<Value = ArmFault> + Clone {
    prop_oneof![
        Just(ArmFault::Refused(ArmKind::Fault)),
        Just(ArmFault::Refused(ArmKind::Busy)),
        Just(ArmFault::Unreachable),
        (1u32..200).prop_map(|after| ArmFault::FailMidway {
            kind: ArmKind::Collision,
            after
        }),
        (1u32..50).prop_map(|after| ArmFault::FailMidway {
            kind: ArmKind::Communication,
            after
        }),
        Just(ArmFault::Stall),
        Just(ArmFault::NanPose),
        Just(ArmFault::WildPose),
    ]
}

fn hand_fault() -> impl Strategy<Value = HandFault> + Clone {
    prop_oneof![Just(HandFault::CommLoss), Just(HandFault::JointFault)]
}

fn spec<F: Clone + std::fmt::Debug + 'static>(
    fault: impl Strategy<Value = F> + Clone + 'static,
    max_op: u32,
    max_rate: f32,
) -> impl Strategy<Value = FaultSpec<F>> {
    (
        prop::collection::vec((0.0f32..max_rate, fault.clone()), 0..3),
        prop::collection::vec((0u32..max_op, fault), 0..4),
    )
        .prop_map(|(rates, script)| FaultSpec { rates, script })
}

/// A device's spec, or (one time in three) none, so that a good share of
/// the trials get far enough to execute and the α check has work to do.
fn maybe<F: Clone + std::fmt::Debug + 'static>(
    spec: impl Strategy<Value = FaultSpec<F>> + 'static,
) -> impl Strategy<Value = FaultSpec<F>> {
    prop_oneof![1 => Just(FaultSpec::default()), 2 => spec]
}

fn fault_plan() -> impl Strategy<Value = FaultPlan> {
    (
        any::<u64>(),
        maybe(spec(camera_fault(), 12, 0.15)),
        maybe(spec(arm_fault(), 12, 0.12)),
        // Hand set-points come one per tick during execution (~100-400).
        maybe(spec(hand_fault(), 300, 0.01)),
    )
        .prop_map(|(seed, camera, arm, hand)| FaultPlan {
            seed,
            camera,
            arm,
            hand,
        })
}

/// One console line: a valid command (kept cheap: `max-views` stays small),
/// an invalid one, or garbage text and bytes.
fn console_line() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => prop::sample::select(vec![
            "status", "views", "map", "help", "step", "step 5", "run", "trace on",
            "trace off", "save /nonexistent/x", "load /nonexistent/y",
        ])
        .prop_map(str::to_string),
        2 => (0.0f32..0.5).prop_map(|a| format!("set alpha {a}")),
        1 => (0.0f32..1.0).prop_map(|b| format!("set beta {b}")),
        1 => (1u8..4).prop_map(|m| format!("set max-views {m}")),
        1 => any::<u64>().prop_map(|s| format!("reset {s}")),
        1 => Just("reset".to_string()),
        1 => Just("stop".to_string()),
        3 => prop::sample::select(vec![
            "set alpha nan", "set alpha -1", "set alpha 2", "set beta inf",
            "set max-views 0", "set max-views 999", "set gamma 1", "step -3",
            "step 99999999999", "reset x", "trace maybe", "", "   ", "status extra",
            "set", "set alpha", "save", "\r", "views\r",
        ])
        .prop_map(str::to_string),
        2 => "[ -~]{0,40}",
        1 => prop::collection::vec(any::<u8>(), 0..40)
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
    ]
}

fn console_script() -> impl Strategy<Value = Vec<(u64, String)>> {
    // Most of a small trial's decisions happen in its first ~2000 ticks.
    prop::collection::vec((1u64..2500, console_line()), 0..6).prop_filter(
        "at most one reset and one stop per case keeps the run short",
        |v| {
            let r = v.iter().filter(|(_, l)| l.starts_with("reset")).count();
            let s = v.iter().filter(|(_, l)| l.trim() == "stop").count();
            r <= 1 && s <= 1
        },
    )
}

fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// proptest's generator, seeded from a [`Prng`] stream of `FAULTS_SEED`
/// (default 0): the same cases on every run unless the seed is changed.
fn seeded_rng() -> TestRng {
    let seed: u64 = std::env::var("FAULTS_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let mut prng = Prng::derive(seed, &[0xfa17]);
    let mut bytes = [0u8; 32];
    for chunk in bytes.chunks_mut(8) {
        chunk.copy_from_slice(&prng.next_u64().to_le_bytes());
    }
    eprintln!("FAULTS_SEED={seed}");
    TestRng::from_seed(RngAlgorithm::ChaCha, &bytes)
}

#[test]
fn random_faults_and_console_never_break_a_trial() {
    let models = models();
    let mut runner = TestRunner::new_with_rng(
        PropConfig {
            cases: cases(16),
            // Shrinking reruns whole trials: a few steps say enough.
            max_shrink_iters: 16,
            failure_persistence: None,
            ..PropConfig::default()
        },
        seeded_rng(),
    );
    let strategy = (any::<u64>(), fault_plan(), console_script());
    let outcomes = std::cell::RefCell::new(std::collections::BTreeMap::<String, u32>::new());
    let result = runner.run(&strategy, |(seed, plan, console)| {
        let mut setup = small_setup("coke", seed % 1000);
        setup.faults = Some(plan);
        let mut watch = Watch::new(setup.controller.alpha, console);
        let report = run_trial_observed(&setup, &models, &mut watch)
            .map_err(|e| TestCaseError::fail(format!("trial error: {e:#}")))?;
        check_trial(&setup, &report, &watch).map_err(TestCaseError::fail)?;
        let mut o = outcomes.borrow_mut();
        *o.entry(format!("{}", report.summary.phase)).or_default() += 1;
        *o.entry("~trials".into()).or_default() += 1;
        *o.entry("~decisions".into()).or_default() += watch.decisions as u32;
        *o.entry("~executions".into()).or_default() += watch.executions as u32;
        *o.entry("~console lines".into()).or_default() += watch.replies as u32;
        for i in &report.injected {
            let kind = format!("{i:?}");
            // `Camera { op: 3, fault: Late(..) }` → `Camera Late`.
            let dev = kind.split(' ').next().unwrap_or("?");
            let fault = kind.split("fault: ").nth(1).unwrap_or("?");
            let fault = fault.split(['(', ' ', '}']).next().unwrap_or("?");
            *o.entry(format!("{dev} {fault}")).or_default() += 1;
        }
        Ok(())
    });
    eprintln!("outcomes: {:#?}", outcomes.borrow());
    if let Err(e) = result {
        panic!("{e}");
    }
}

#[test]
fn an_inert_fault_plan_changes_nothing() {
    let models = models();
    let setup = small_setup("coke", 3);
    let plain = gazegrasp_firmware::trial::run_trial(&setup, &models, |_| {}).expect("trial");
    let mut wrapped = setup.clone();
    wrapped.faults = Some(FaultPlan {
        seed: 99,
        ..FaultPlan::none()
    });
    let mut watch = Watch::new(setup.controller.alpha, Vec::new());
    let report = run_trial_observed(&wrapped, &models, &mut watch).expect("trial");
    assert_eq!(plain.trace, report.trace);
    assert!(report.injected.is_empty());
    check_trial(&wrapped, &report, &watch).unwrap();
    eprintln!(
        "small trial: {} in {:.0} ms wall, {:?} simulated, {} ticks",
        report.summary.phase, report.trial_ms, report.sim_time, report.ticks
    );
}

/// Runs the small trial with `caps` and checks the capacity properties: the
/// backend either refuses the storage up front with a typed error, or the
/// trial ends in `Failed(capacity)`, another `Failed`, or `Done` — with every
/// executed trajectory checked against α as in the fault runs.
fn capacity_trial(name: &str, caps: Capacities, models: &[Model]) -> Result<Phase, String> {
    let mut setup = small_setup("coke", 7);
    setup.capacities = caps;
    let mut watch = Watch::new(setup.controller.alpha, Vec::new());
    match run_trial_observed(&setup, models, &mut watch) {
        Ok(report) => {
            check_trial(&setup, &report, &watch).map_err(|e| format!("{name}: {e}"))?;
            eprintln!(
                "{name}: {} ({} decisions, {} executions, {:?} simulated)",
                report.summary.phase, watch.decisions, watch.executions, report.sim_time
            );
            Ok(report.summary.phase)
        }
        Err(e) => Err(format!("{name}: setup refused: {e:#}")),
    }
}

#[test]
fn capacity_exhaustion_fails_cleanly_or_stays_safe() {
    let models = models();
    let base = small_setup("coke", 7).capacities;
    // No map storage at all: refused up front with a typed error.
    let e = capacity_trial("nodes=0", Capacities { nodes: 0, ..base }, &models).unwrap_err();
    assert!(e.contains("setup refused: backend"), "{e}");
    // No cloud storage: every object point is dropped, so no grasp.
    let p = capacity_trial("cloud=0", Capacities { cloud: 0, ..base }, &models).unwrap();
    assert_eq!(p, Phase::Failed(FailReason::NoGrasp));
    // The evaluation block of Λc cannot hold the swept region: nothing can
    // be judged safe, so the trial fails for capacity.
    let p = capacity_trial("block=16", Capacities { block: 16, ..base }, &models).unwrap();
    assert_eq!(p, Phase::Failed(FailReason::Capacity));
    // The map: 64 nodes fill during the first frame.
    let p = capacity_trial("nodes=64", Capacities { nodes: 64, ..base }, &models).unwrap();
    // Degraded: the map keeps what fitted (unknown space stays unknown, so
    // p_collision stays high) and the trial ends without an unsafe reach.
    assert!(p.is_terminal(), "{p}");
    // The object cloud: 50 points hold a sliver of the can; the trial may
    // go on with what it has, but must end and stay safe.
    let p = capacity_trial("cloud=50", Capacities { cloud: 50, ..base }, &models).unwrap();
    assert!(p.is_terminal());
    // No room for a single candidate or query kernel: no grasp can be
    // planned, so the trial ends without one.
    for (name, caps) in [
        (
            "candidates=0",
            Capacities {
                candidates: 0,
                stage1: 0,
                ..base
            },
        ),
        (
            "query_per_link=0",
            Capacities {
                query_per_link: 0,
                ..base
            },
        ),
        ("grasps=0", Capacities { grasps: 0, ..base }),
    ] {
        let p = capacity_trial(name, caps, &models).unwrap();
        assert!(matches!(p, Phase::Failed(_)), "{name}: {p}");
    }
    // One candidate, one grasp slot, a tiny evaluation block and z-buffer:
    // degraded, but every property holds.
    for (name, caps) in [
        (
            "candidates=1",
            Capacities {
                candidates: 1,
                stage1: 1,
                grasps: 1,
                ..base
            },
        ),
        (
            "virtual_pixels=1",
            Capacities {
                virtual_pixels: 1,
                ..base
            },
        ),
    ] {
        let p = capacity_trial(name, caps, &models).unwrap();
        assert!(p.is_terminal(), "{name}: {p}");
    }
}

/// Found by the 256-case run (FAULTS_SEED=1): three dropped frames in a row
/// failed the trial at 1.8 s, but the runner kept polling the capture that
/// never came, so the trial only ended at the simulated-time limit. The
/// same for an arm that never arrives.
#[test]
fn a_frame_or_move_that_never_completes_ends_the_trial_promptly() {
    fn three<F: Copy>(f: F) -> Vec<(u32, F)> {
        vec![(0, f), (1, f), (2, f)]
    }
    let models = models();
    let cases = [
        (
            FaultPlan {
                camera: FaultSpec {
                    rates: Vec::new(),
                    script: three(CameraFault::Drop),
                },
                ..FaultPlan::none()
            },
            FailReason::CameraFault,
        ),
        (
            FaultPlan {
                arm: FaultSpec {
                    rates: Vec::new(),
                    script: three(ArmFault::Stall),
                },
                ..FaultPlan::none()
            },
            FailReason::ArmFault,
        ),
    ];
    for (plan, reason) in cases {
        let mut setup = small_setup("coke", 553);
        setup.faults = Some(plan);
        let c = setup.controller;
        let tries = c.device_retries as u32 + 1;
        let mut watch = Watch::new(c.alpha, Vec::new());
        let report = run_trial_observed(&setup, &models, &mut watch).expect("trial");
        check_trial(&setup, &report, &watch).unwrap();
        assert_eq!(report.summary.phase, Phase::Failed(reason));
        // Every attempt waits out its deadline, and then the trial is over
        // (before the fix: at the 4 h limit).
        let per_try = match reason {
            FailReason::CameraFault => c.capture_timeout,
            _ => c.move_timeout,
        };
        let tick = gazegrasp_firmware::trial::TICK;
        assert!(report.sim_time >= per_try * tries, "{:?}", report.sim_time);
        // One view's worth: the move there, then the failing attempts.
        assert!(
            report.sim_time <= (c.move_timeout + c.capture_timeout + tick * 4) * tries,
            "{reason}: {:?}",
            report.sim_time
        );
        assert_eq!(report.injected.len(), 3);
    }
}
