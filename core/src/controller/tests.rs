//! Transition tests of Algorithm 5 against a scripted backend.

extern crate std;

use std::vec::Vec;

use super::*;
use crate::camera::Intrinsics;
use crate::clock::Instant;
use crate::depth::{DepthFrame, DepthImage};
use crate::math::Pose;
use crate::rng::Prng;
use crate::snapshot::SnapshotError;
use core::time::Duration;

/// A scripted backend: grasps appear after given numbers of views, utilities
/// are fixed tables, and p_collision of a grasp falls by `p_step` with every
/// safety view integrated after it was found.
struct Fake {
    n_views: usize,
    /// findGrasp succeeds when |V| (after integrating) is in this list.
    grasp_after: Vec<usize>,
    /// p_collision of each grasp when found (by id).
    p_initial: Vec<f32>,
    p_step: f32,
    u1: [f32; MAX_VIEWS],
    u2: [f32; MAX_VIEWS],
    /// Safety values per safety-view count (last repeats).
    safety: Vec<f32>,
    views_seen: usize,
    safety_seen: usize,
    /// (grasp id, views integrated at creation).
    grasps: Vec<(u16, usize, bool)>,
    released: Vec<u16>,
    bad_frames: usize,
    utility_calls: Vec<Utility>,
    /// Every `utilities` call fails with this.
    utility_error: Option<BackendError>,
    /// Every `p_collision` call fails with this.
    p_error: Option<BackendError>,
    /// κ of each grasp (by id) where given; else derived from p.
    kappa: Vec<f64>,
    /// The planner's hold verdict of each grasp (by id) where given.
    holds: Vec<Option<bool>>,
}

impl Fake {
    fn new(n_views: usize) -> Fake {
        let mut u1 = [0.0; MAX_VIEWS];
        let mut u2 = [0.0; MAX_VIEWS];
        for v in 0..MAX_VIEWS {
            // Distinct, deterministic utilities with a known argmax.
            u1[v] = ((v * 7) % 11) as f32;
            u2[v] = ((v * 5) % 13) as f32 * 0.01;
        }
        Fake {
            n_views,
            grasp_after: std::vec![1, 2, 3, 4, 5, 6, 7, 8, 9, 10],
            p_initial: std::vec![0.5; 64],
            p_step: 0.2,
            u1,
            u2,
            safety: std::vec![0.3, 0.1, 0.01],
            views_seen: 0,
            safety_seen: 0,
            grasps: Vec::new(),
            released: Vec::new(),
            bad_frames: 0,
            utility_calls: Vec::new(),
            utility_error: None,
            p_error: None,
            kappa: Vec::new(),
            holds: Vec::new(),
        }
    }

    fn p_of(&self, id: u16) -> f32 {
        let (_, at, _) = self.grasps[id as usize];
        let later = self.views_seen.saturating_sub(at);
        (self.p_initial[id as usize] - self.p_step * later as f32).max(0.0)
    }
}

impl Backend for Fake {
    fn view_count(&self) -> usize {
        self.n_views
    }
    fn view_pose(&self, v: ViewId) -> Option<Pose> {
        ((v as usize) < self.n_views).then(|| Pose::translation(v as f32, 0.0, 1.0))
    }
    fn integrate(
        &mut self,
        _v: ViewId,
        _f: &DepthFrame<'_>,
        _rng: &mut Prng,
    ) -> Result<FrameReport, BackendError> {
        if self.bad_frames > 0 {
            self.bad_frames -= 1;
            return Err(BackendError::BadFrame);
        }
        self.views_seen += 1;
        Ok(FrameReport {
            object_points: 100,
            cloud_points: 100 * self.views_seen as u32,
            map_nodes: 10,
            degraded: false,
        })
    }
    fn find_grasp(&mut self, _rng: &mut Prng) -> Result<Option<GraspReport>, BackendError> {
        if !self.grasp_after.contains(&self.views_seen) {
            return Ok(None);
        }
        let id = self.grasps.len() as u16;
        self.grasps.push((id, self.views_seen, true));
        Ok(Some(GraspReport {
            id: GraspId(id),
            score: -(id as f32),
            contacts: 12,
            candidates: 300,
        }))
    }
    fn release_grasp(&mut self, id: GraspId) {
        self.released.push(id.0);
        if let Some(g) = self.grasps.get_mut(id.0 as usize) {
            g.2 = false;
        }
    }
    fn utilities(
        &mut self,
        which: Utility,
        candidates: ViewMask,
        _visited: ViewMask,
        out: &mut [f32; MAX_VIEWS],
    ) -> Result<(), BackendError> {
        self.utility_calls.push(which);
        if let Some(e) = self.utility_error {
            return Err(e);
        }
        for v in candidates.iter() {
            out[v as usize] = match which {
                Utility::Contact(_) => self.u1[v as usize],
                Utility::ObjectGain => self.u2[v as usize],
                Utility::SafetyGain(_) => {
                    let i = self.safety_seen.min(self.safety.len() - 1);
                    // The best view carries the scripted value; others less.
                    if v as usize == best_of(&self.u2, candidates) as usize {
                        self.safety[i]
                    } else {
                        self.safety[i] * 0.5
                    }
                }
            };
        }
        if matches!(which, Utility::SafetyGain(_)) {
            self.safety_seen += 1;
        }
        Ok(())
    }
    fn p_collision(&mut self, id: GraspId) -> Result<f32, BackendError> {
        if (id.0 as usize) >= self.grasps.len() {
            return Err(BackendError::UnknownGrasp);
        }
        if let Some(e) = self.p_error {
            return Err(e);
        }
        Ok(self.p_of(id.0))
    }
    fn collision_log(&mut self, id: GraspId) -> Result<f64, BackendError> {
        let p = self.p_collision(id)?;
        Ok(match self.kappa.get(id.0 as usize) {
            Some(&k) => k,
            None => libm::log(1.0 - p as f64),
        })
    }
    fn predicted_to_hold(&self, id: GraspId) -> Option<bool> {
        self.holds.get(id.0 as usize).copied().flatten()
    }
    fn map_stats(&self) -> MapStats {
        MapStats::default()
    }
    fn reset(&mut self) {
        self.views_seen = 0;
        self.safety_seen = 0;
        self.grasps.clear();
    }
}

fn best_of(u: &[f32; MAX_VIEWS], cands: ViewMask) -> ViewId {
    let mut best = (0u8, f32::NEG_INFINITY);
    for v in cands.iter() {
        if u[v as usize] > best.1 {
            best = (v, u[v as usize]);
        }
    }
    best.0
}

/// Device behaviour for the drive loop.
#[derive(Default)]
struct Faults {
    move_fail: usize,
    capture_fail: usize,
    unreachable: Vec<ViewId>,
    execute_fail: bool,
    silent_execute: bool,
}

const PIX: [u16; 1] = [7500];

fn frame() -> DepthFrame<'static> {
    let img = DepthImage::new(1, 1, &PIX).unwrap();
    DepthFrame {
        image: img,
        intrinsics: Intrinsics::ideal(1, 1, 1.0),
        world_from_camera: Pose::identity(),
    }
}

/// Runs until the trial ends; returns the trace.
fn drive(c: &mut Controller<Fake>, faults: &mut Faults) -> Vec<TraceEvent> {
    let mut trace = Vec::new();
    let mut now = Instant::ZERO;
    for _ in 0..10_000 {
        while let Some(e) = c.poll_event() {
            trace.push(e);
        }
        if c.phase().is_terminal() && c.poll_timeout().is_none() {
            // Drain a final Stop if one is pending.
            let _ = c.poll_command(now);
            while let Some(e) = c.poll_event() {
                trace.push(e);
            }
            return trace;
        }
        now = now.saturating_add(Duration::from_millis(100));
        match c.poll_command(now) {
            Some(Command::MoveCamera { view, .. }) => {
                let r = if faults.unreachable.contains(&view) {
                    Err(DeviceFault::Unreachable)
                } else if faults.move_fail > 0 {
                    faults.move_fail -= 1;
                    Err(DeviceFault::Error)
                } else {
                    Ok(())
                };
                c.handle_camera_arrived(now, view, r).unwrap();
            }
            Some(Command::Capture { view }) => {
                if faults.capture_fail > 0 {
                    faults.capture_fail -= 1;
                    c.handle_capture_failed(now, view, DeviceFault::Error)
                        .unwrap();
                } else {
                    c.handle_frame(now, view, &frame()).unwrap();
                }
            }
            Some(Command::Execute { .. }) => {
                if faults.silent_execute {
                    // The hand never answers: let the deadline pass.
                    let t = c.poll_timeout().unwrap();
                    now = t;
                    c.handle_timeout(now);
                } else if faults.execute_fail {
                    c.handle_execution_done(now, Err(DeviceFault::Error))
                        .unwrap();
                } else {
                    c.handle_execution_done(now, Ok(())).unwrap();
                }
            }
            Some(Command::Stop) => {}
            None => {
                if let Some(t) = c.poll_timeout() {
                    now = t;
                    c.handle_timeout(now);
                }
            }
        }
    }
    panic!("controller did not terminate");
}

fn events(trace: &[TraceEvent]) -> Vec<Event> {
    trace.iter().map(|e| e.event).collect()
}

fn chosen_views(trace: &[TraceEvent]) -> Vec<(ViewId, ViewRule)> {
    trace
        .iter()
        .filter_map(|e| match e.event {
            Event::ViewChosen { view, rule, .. } => Some((view, rule)),
            _ => None,
        })
        .collect()
}

/// Some grasp was executed with p_collision at or above `alpha`.
fn executed_at_or_above(ev: &[Event], alpha: f32) -> bool {
    ev.iter().any(|e| {
        matches!(
            e,
            Event::Decision {
                execute: true,
                p_collision,
                ..
            } if *p_collision >= alpha
        )
    })
}

/// The rule of the first view chosen after the trace's first rejection.
fn rule_after_first_rejection(ev: &[Event]) -> ViewRule {
    let idx = ev
        .iter()
        .position(|e| matches!(e, Event::Rejected { .. }))
        .expect("a rejection");
    ev[idx..]
        .iter()
        .find_map(|e| match e {
            Event::ViewChosen { rule, .. } => Some(*rule),
            _ => None,
        })
        .expect("a view after the rejection")
}

fn ctrl(fake: Fake, config: Config) -> Controller<Fake> {
    Controller::new(fake, config, 42).unwrap()
}

#[test]
fn nbv_happy_path_follows_algorithm_5() {
    let config = Config {
        alpha: 0.2,
        beta: 0.05,
        ..Config::default()
    };
    let mut c = ctrl(Fake::new(34), config);
    let trace = drive(&mut c, &mut Faults::default());
    let views = chosen_views(&trace);
    // head(Ξ) first, then a contact view (grasp known after view 1): the
    // argmax of u1 = (7v mod 11) over 1..34 with lowest-index ties is v = 3.
    assert_eq!(views[0], (0, ViewRule::Head));
    assert_eq!(views[1], (3, ViewRule::Contact));
    // CHECKSTOP after two views with |T| = 2; then safety views while u2 > β:
    // scripted values 0.3, 0.1, 0.01 → three safety views.
    let safety: Vec<_> = views.iter().filter(|v| v.1 == ViewRule::Safety).collect();
    assert_eq!(safety.len(), 3);
    assert_eq!(views.len(), 5);
    // τ* is the grasp with the lowest p at CHECKSTOP: grasp 0 (found one view
    // earlier) has p = 0.5 − 0.2 = 0.3 < grasp 1's 0.5.
    let chosen = events(&trace)
        .into_iter()
        .find_map(|e| match e {
            Event::Chosen { grasp, p_collision } => Some((grasp, p_collision)),
            _ => None,
        })
        .unwrap();
    assert_eq!(chosen.0, GraspId(0));
    assert!((chosen.1 - 0.3).abs() < 1e-6);
    // After three safety views p = max(0, 0.5 − 0.2·4) = 0 < α → execute.
    assert_eq!(c.phase(), Phase::Done);
    let s = c.summary();
    assert_eq!(
        (s.views, s.views_phase1, s.views_phase2, s.grasp_views),
        (5, 2, 3, 2)
    );
    assert_eq!(s.p_collision, Some(0.0));
    // Every event carries consecutive sequence numbers.
    for (i, e) in trace.iter().enumerate() {
        assert_eq!(e.seq as usize, i);
    }
}

/// τ* = argmin p(τ|Λ) is taken as argmax κ = ln(1 − p): two paths whose p
/// both round to 1.0 in f32 (the first plans of a trial, through unseen
/// space) are told apart by κ, and equal κ goes to the earlier plan.
#[test]
fn paths_whose_p_rounds_to_one_are_ranked_by_kappa() {
    let first_chosen = |kappa: Vec<f64>| {
        let mut fake = Fake::new(34);
        fake.p_initial = std::vec![1.0; 64];
        fake.p_step = 0.0;
        fake.kappa = kappa;
        let config = Config {
            alpha: 0.2,
            beta: 0.05,
            ..Config::default()
        };
        let mut c = ctrl(fake, config);
        let trace = drive(&mut c, &mut Faults::default());
        events(&trace)
            .into_iter()
            .find_map(|e| match e {
                Event::Chosen { grasp, p_collision } => Some((grasp, p_collision)),
                _ => None,
            })
            .unwrap()
    };
    // Grasp 1 (found a view later) has fewer unseen voxels on its path.
    assert_eq!(first_chosen(std::vec![-80.0, -30.0]), (GraspId(1), 1.0));
    assert_eq!(first_chosen(std::vec![-30.0, -80.0]), (GraspId(0), 1.0));
    // A tie keeps the earlier plan, as p's own order did.
    assert_eq!(first_chosen(std::vec![-30.0, -30.0]), (GraspId(0), 1.0));
    assert_eq!(first_chosen(Vec::new()), (GraspId(0), 1.0));
}

/// With [`Config::hold_verdict`], a grasp the planner predicts to slip is no
/// Ω (the next view is chosen by information gain, as with no grasp) and
/// ranks after the grasps predicted to hold when τ* is chosen, whatever its
/// κ; when every grasp of T is predicted to slip, κ alone decides. Without
/// it the verdict is ignored (Alg 1 as written).
#[test]
fn grasps_predicted_to_slip_are_no_omega_and_rank_after_those_that_hold() {
    let run = |holds: Vec<Option<bool>>, hold_verdict: bool| {
        let mut fake = Fake::new(34);
        fake.holds = holds;
        let config = Config {
            alpha: 0.2,
            beta: 0.05,
            hold_verdict,
            ..Config::default()
        };
        let mut c = ctrl(fake, config);
        let trace = drive(&mut c, &mut Faults::default());
        let chosen = events(&trace)
            .into_iter()
            .find_map(|e| match e {
                Event::Chosen { grasp, .. } => Some(grasp),
                _ => None,
            })
            .unwrap();
        (chosen_views(&trace)[1].1, chosen)
    };
    // Grasp 0 (after view 1) has the lower p at CHECKSTOP (0.3 against 0.5).
    let slip_then_hold = std::vec![Some(false), Some(true)];
    assert_eq!(
        run(slip_then_hold.clone(), true),
        (ViewRule::Gain, GraspId(1))
    );
    assert_eq!(run(slip_then_hold, false), (ViewRule::Contact, GraspId(0)));
    // Both predicted to slip: information gain, then κ alone.
    assert_eq!(
        run(std::vec![Some(false), Some(false)], true),
        (ViewRule::Gain, GraspId(0))
    );
    // No verdict counts as holding.
    assert_eq!(
        run(std::vec![None, Some(true)], true),
        (ViewRule::Contact, GraspId(0))
    );
    assert_eq!(
        run(std::vec![Some(true), Some(false)], true),
        (ViewRule::Contact, GraspId(0))
    );
}

#[test]
fn no_grasp_explores_by_information_gain_until_the_view_limit() {
    let mut fake = Fake::new(34);
    fake.grasp_after.clear();
    let mut c = ctrl(fake, Config::default());
    let trace = drive(&mut c, &mut Faults::default());
    let views = chosen_views(&trace);
    assert_eq!(views.len(), 7, "CHECKSTOP's |V| ≥ 7");
    assert_eq!(views[0].1, ViewRule::Head);
    assert!(views[1..].iter().all(|v| v.1 == ViewRule::Gain));
    // Gain argmax: (5v mod 13) is maximal (12) at v = 5 among 1..34.
    assert_eq!(views[1].0, 5);
    assert_eq!(c.phase(), Phase::Failed(FailReason::NoGrasp));
}

#[test]
fn empty_candidate_set_fails_with_no_views_left() {
    let mut fake = Fake::new(3);
    fake.grasp_after.clear();
    let mut c = ctrl(fake, Config::default());
    let trace = drive(&mut c, &mut Faults::default());
    assert_eq!(chosen_views(&trace).len(), 3);
    assert_eq!(c.phase(), Phase::Failed(FailReason::NoViewsLeft));
}

#[test]
fn every_trajectory_rejected_cycles_back_then_fails() {
    let mut fake = Fake::new(34);
    fake.p_initial = std::vec![1.0; 64];
    fake.p_step = 0.0;
    let config = Config {
        max_rejections: 2,
        ..Config::default()
    };
    let mut c = ctrl(fake, config);
    let trace = drive(&mut c, &mut Faults::default());
    let ev = events(&trace);
    let rejections = ev
        .iter()
        .filter(|e| matches!(e, Event::Rejected { .. }))
        .count();
    assert_eq!(rejections, 3, "max_rejections + 1 cycles");
    assert_eq!(c.phase(), Phase::Failed(FailReason::AllRejected));
    // No Execute decision was ever taken.
    assert!(
        !ev.iter()
            .any(|e| matches!(e, Event::Decision { execute: true, .. }))
    );
    // A rejected grasp was released and is no longer in T.
    assert!(!c.backend().released.is_empty());
    for r in &c.backend().released {
        assert!(!c.state().trajectories.contains(&GraspId(*r)));
    }
    // After a reject, phase 1 restarts with Ω = ∅: the next view is by gain.
    let next = rule_after_first_rejection(&ev);
    assert_eq!(next, ViewRule::Gain);
}

#[test]
fn camera_fault_is_retried_then_fails() {
    let config = Config {
        device_retries: 2,
        ..Config::default()
    };
    // Two failures: retried, the trial goes on.
    let mut c = ctrl(Fake::new(34), config);
    let mut f = Faults {
        capture_fail: 2,
        ..Faults::default()
    };
    let trace = drive(&mut c, &mut f);
    assert_eq!(c.phase(), Phase::Done);
    let faults = events(&trace)
        .iter()
        .filter(|e| {
            matches!(
                e,
                Event::Fault {
                    device: Device::Camera,
                    retry: true
                }
            )
        })
        .count();
    assert_eq!(faults, 2);
    // Three failures in a row: fail.
    let mut c = ctrl(Fake::new(34), config);
    let mut f = Faults {
        capture_fail: 3,
        ..Faults::default()
    };
    drive(&mut c, &mut f);
    assert_eq!(c.phase(), Phase::Failed(FailReason::CameraFault));
}

#[test]
fn bad_frames_count_as_capture_failures() {
    let mut fake = Fake::new(34);
    fake.bad_frames = 3;
    let mut c = ctrl(fake, Config::default());
    drive(&mut c, &mut Faults::default());
    assert_eq!(c.phase(), Phase::Failed(FailReason::CameraFault));
    assert_eq!(c.state().visited.len(), 0, "nothing integrated");
}

#[test]
fn arm_timeout_is_retried_then_fails() {
    let mut c = ctrl(Fake::new(34), Config::default());
    let now = Instant::ZERO;
    let cmd = c.poll_command(now);
    assert!(matches!(cmd, Some(Command::MoveCamera { view: 0, .. })));
    // The arm never answers: each deadline re-issues the move, then fails.
    for attempt in 0..=c.config().device_retries {
        let t = c.poll_timeout().unwrap();
        c.handle_timeout(t);
        if attempt < c.config().device_retries {
            assert!(matches!(
                c.poll_command(t),
                Some(Command::MoveCamera { view: 0, .. })
            ));
        }
    }
    assert_eq!(c.phase(), Phase::Failed(FailReason::ArmFault));
    // A late arrival after the failure is refused.
    assert_eq!(
        c.handle_camera_arrived(Instant(u64::MAX), 0, Ok(())),
        Err(InputError::Finished)
    );
}

#[test]
fn fault_during_execution_stops_the_hand() {
    let mut c = ctrl(Fake::new(34), Config::default());
    let mut f = Faults {
        execute_fail: true,
        ..Faults::default()
    };
    drive(&mut c, &mut f);
    assert_eq!(c.phase(), Phase::Failed(FailReason::ExecutionFault));

    // A watchdog fault reported while executing also stops.
    let mut c = ctrl(Fake::new(34), Config::default());
    let mut now = Instant::ZERO;
    loop {
        now = now.saturating_add(Duration::from_millis(10));
        while c.poll_event().is_some() {}
        match c.poll_command(now) {
            Some(Command::MoveCamera { view, .. }) => {
                c.handle_camera_arrived(now, view, Ok(())).unwrap()
            }
            Some(Command::Capture { view }) => c.handle_frame(now, view, &frame()).unwrap(),
            Some(Command::Execute { .. }) => break,
            other => panic!("unexpected {other:?}"),
        }
    }
    c.handle_device_fault(now, Device::Hand, DeviceFault::Error)
        .unwrap();
    assert_eq!(c.poll_command(now), Some(Command::Stop));
    assert_eq!(c.phase(), Phase::Failed(FailReason::ExecutionFault));
}

#[test]
fn execution_timeout_stops() {
    let mut c = ctrl(Fake::new(34), Config::default());
    let mut f = Faults {
        silent_execute: true,
        ..Faults::default()
    };
    let trace = drive(&mut c, &mut f);
    assert_eq!(c.phase(), Phase::Failed(FailReason::ExecutionTimeout));
    assert!(matches!(trace.last().unwrap().event, Event::Failed { .. }));
}

#[test]
fn unreachable_views_are_excluded() {
    let mut c = ctrl(Fake::new(34), Config::default());
    let mut f = Faults {
        unreachable: std::vec![3],
        ..Faults::default()
    };
    let trace = drive(&mut c, &mut f);
    assert!(events(&trace).contains(&Event::ViewUnreachable { view: 3 }));
    assert!(c.state().unreachable.contains(3));
    assert!(!c.state().visited.contains(3));
    // The next-best contact view after 3 is chosen instead: u1 = 7v mod 11
    // equals 10 at v = 3 and next at v = 14.
    let views = chosen_views(&trace);
    assert_eq!(views[2], (14, ViewRule::Contact));
    assert_eq!(c.phase(), Phase::Done);
}

#[test]
fn random_strategy_respects_the_budget() {
    let config = Config {
        strategy: Strategy::Random {
            budget: Some(ViewBudget {
                phase1: 3,
                phase2: 2,
            }),
        },
        ..Config::default()
    };
    let mut c = ctrl(Fake::new(34), config);
    let trace = drive(&mut c, &mut Faults::default());
    let s = c.summary();
    assert_eq!((s.views_phase1, s.views_phase2), (3, 2));
    let views = chosen_views(&trace);
    assert_eq!(views[0].1, ViewRule::Head);
    assert!(views[1..].iter().all(|v| v.1 == ViewRule::Random));
    // Never contact or gain utilities for choosing.
    assert!(
        !c.backend()
            .utility_calls
            .iter()
            .any(|u| matches!(u, Utility::Contact(_) | Utility::ObjectGain))
    );
    // Same seed, same random views.
    let mut c2 = ctrl(Fake::new(34), config);
    assert_eq!(chosen_views(&drive(&mut c2, &mut Faults::default())), views);
}

#[test]
fn budgeted_random_executes_when_the_budget_is_spent() {
    // Every grasp stays unsafe (p = 0.9 ≥ α whatever is seen).
    let mut fake = Fake::new(34);
    fake.p_initial = std::vec![0.9; 64];
    fake.p_step = 0.0;
    let budget = ViewBudget {
        phase1: 3,
        phase2: 2,
    };
    let config = Config {
        strategy: Strategy::Random {
            budget: Some(budget),
        },
        ..Config::default()
    };
    let mut c = ctrl(fake, config);
    let trace = drive(&mut c, &mut Faults::default());
    let s = c.summary();
    // No reject cycle: exactly the budget, then τ* executes.
    assert_eq!(s.phase, Phase::Done);
    assert_eq!(s.rejections, 0);
    assert_eq!((s.views_phase1, s.views_phase2), (3, 2));
    assert_eq!(s.p_collision, Some(0.9));
    assert!(trace.iter().any(|e| matches!(
        e.event,
        Event::Decision { execute: true, p_collision, .. } if p_collision == 0.9
    )));

    // Without a budget the same unsafe grasps are rejected (α applies).
    let mut fake = Fake::new(34);
    fake.p_initial = std::vec![0.9; 64];
    fake.p_step = 0.0;
    let mut c = ctrl(
        fake,
        Config {
            strategy: Strategy::Random { budget: None },
            ..Config::default()
        },
    );
    drive(&mut c, &mut Faults::default());
    let s = c.summary();
    assert!(s.rejections >= 1);
    assert!(!matches!(s.phase, Phase::Done));
}

#[test]
fn budgeted_random_takes_a_phase_two_budget_above_the_per_phase_guard() {
    // nbv's 3 phase-2 views came over a reject cycle, each safety phase under
    // a guard of 2: random spends all 3 in its one safety phase.
    let budget = ViewBudget {
        phase1: 2,
        phase2: 3,
    };
    let config = Config {
        strategy: Strategy::Random {
            budget: Some(budget),
        },
        max_safety_views: 2,
        ..Config::default()
    };
    let mut c = ctrl(Fake::new(34), config);
    drive(&mut c, &mut Faults::default());
    let s = c.summary();
    assert_eq!(s.phase, Phase::Done);
    assert_eq!(s.rejections, 0);
    assert_eq!((s.views_phase1, s.views_phase2), (2, 3));
    // nbv keeps the guard: at most 2 safety views a phase.
    let mut fake = Fake::new(34);
    fake.p_initial = std::vec![0.9; 64];
    fake.p_step = 0.0;
    let mut c = ctrl(
        fake,
        Config {
            max_safety_views: 2,
            max_rejections: 0,
            ..Config::default()
        },
    );
    drive(&mut c, &mut Faults::default());
    assert!(c.summary().views_phase2 <= 2, "{:?}", c.summary());
}

/// The ablation of the contact phase: phase-1 views uniform after head(Ξ)
/// (never Alg 2's u1 nor Eq 14), then nbv's own safety phase: Alg 4's argmax
/// while u2 > β, α's test, and reject cycles that restart phase 1.
#[test]
fn safety_only_draws_phase_one_views_and_keeps_the_safety_phase() {
    let config = Config {
        strategy: Strategy::SafetyOnly,
        alpha: 0.2,
        beta: 0.05,
        ..Config::default()
    };
    let mut c = ctrl(Fake::new(34), config);
    let trace = drive(&mut c, &mut Faults::default());
    let views = chosen_views(&trace);
    assert_eq!(views[0], (0, ViewRule::Head));
    // CHECKSTOP as nbv's (two views, |T| ≥ 1): one drawn view.
    assert_eq!(views[1].1, ViewRule::Random);
    // Safety views as in nbv_happy_path_follows_algorithm_5: three, each
    // Alg 4's argmax (the fake's best view has the scripted value).
    let safety: Vec<_> = views[2..].to_vec();
    assert_eq!(safety.len(), 3);
    assert!(safety.iter().all(|v| v.1 == ViewRule::Safety), "{views:?}");
    let u = c.backend().utility_calls.clone();
    assert!(
        !u.iter()
            .any(|w| matches!(w, Utility::Contact(_) | Utility::ObjectGain)),
        "{u:?}"
    );
    assert_eq!(
        u.iter()
            .filter(|w| matches!(w, Utility::SafetyGain(_)))
            .count(),
        3
    );
    assert_eq!(c.phase(), Phase::Done);
    assert_eq!(c.summary().p_collision, Some(0.0));
    // Its views are drawn from the controller's seeded stream.
    let mut c2 = ctrl(Fake::new(34), config);
    assert_eq!(chosen_views(&drive(&mut c2, &mut Faults::default())), views);

    // Unsafe paths are rejected (no budget makes it execute, unlike the
    // random baseline) and phase 1 restarts with a drawn view.
    let mut fake = Fake::new(34);
    fake.p_initial = std::vec![0.9; 64];
    fake.p_step = 0.0;
    let mut c = ctrl(
        fake,
        Config {
            strategy: Strategy::SafetyOnly,
            max_rejections: 1,
            ..Config::default()
        },
    );
    let trace = drive(&mut c, &mut Faults::default());
    let ev = events(&trace);
    assert_eq!(c.phase(), Phase::Failed(FailReason::AllRejected));
    assert!(
        !ev.iter()
            .any(|e| matches!(e, Event::Decision { execute: true, .. }))
    );
    let next = rule_after_first_rejection(&ev);
    assert_eq!(next, ViewRule::Random);
}

#[test]
fn full_and_single_strategies_skip_the_safety_phase_and_full_plans_once() {
    let mut c = ctrl(
        Fake::new(34),
        Config {
            strategy: Strategy::Full { views: 7 },
            alpha: 0.9,
            ..Config::default()
        },
    );
    let trace = drive(&mut c, &mut Faults::default());
    let views = chosen_views(&trace);
    assert_eq!(views.len(), 7);
    assert_eq!(
        views.iter().map(|v| v.0).collect::<Vec<_>>(),
        std::vec![0, 4, 9, 14, 19, 24, 29]
    );
    assert_eq!(c.summary().views_phase2, 0);
    assert_eq!(c.phase(), Phase::Done);
    // One plan, on Γ of all seven views, and that plan is the one executed.
    let ev = events(&trace);
    let found: Vec<usize> = (0..ev.len())
        .filter(|&i| matches!(ev[i], Event::GraspFound { .. }))
        .collect();
    assert_eq!(found.len(), 1);
    let integrated = ev[..found[0]]
        .iter()
        .filter(|e| matches!(e, Event::Integrated { .. }))
        .count();
    assert_eq!(integrated, 7);
    assert!(!ev.iter().any(|e| matches!(e, Event::NoGrasp)));
    assert_eq!(c.backend().grasps.len(), 1);
    assert_eq!(c.backend().grasps[0].1, 7);
    assert!(ev.iter().any(|e| matches!(
        e,
        Event::Decision {
            grasp: GraspId(0),
            execute: true,
            ..
        }
    )));

    // Its one plan executed even at p = 0.5 ≥ α (the planner alone has no
    // collision test), and no second plan.
    let mut c = ctrl(
        Fake::new(34),
        Config {
            strategy: Strategy::Full { views: 7 },
            alpha: 0.2,
            ..Config::default()
        },
    );
    let trace = drive(&mut c, &mut Faults::default());
    let ev = events(&trace);
    assert_eq!(c.phase(), Phase::Done);
    assert_eq!(
        ev.iter()
            .filter(|e| matches!(e, Event::GraspFound { .. }))
            .count(),
        1
    );
    assert!(executed_at_or_above(&ev, 0.2));
    assert!(!ev.iter().any(|e| matches!(e, Event::Rejected { .. })));
    assert_eq!(chosen_views(&trace).len(), 7);

    let mut c = ctrl(
        Fake::new(34),
        Config {
            strategy: Strategy::Single,
            alpha: 0.2,
            ..Config::default()
        },
    );
    let trace = drive(&mut c, &mut Faults::default());
    assert_eq!(chosen_views(&trace).len(), 1);
    assert_eq!(c.phase(), Phase::Done);
    // Its one plan, on head(Ξ), executed at p = 0.5 ≥ α.
    assert!(executed_at_or_above(&events(&trace), 0.2));
}

#[test]
fn never_executes_at_or_above_alpha() {
    for seed in 0..20u64 {
        let mut fake = Fake::new(34);
        let mut r = Prng::new(seed);
        fake.p_initial = (0..64).map(|_| r.next_f32()).collect();
        fake.p_step = r.uniform(0.0, 0.2);
        let config = Config {
            alpha: 0.15,
            ..Config::default()
        };
        let mut c = Controller::new(fake, config, seed).unwrap();
        let trace = drive(&mut c, &mut Faults::default());
        for e in &trace {
            if let Event::Decision {
                p_collision,
                execute,
                ..
            } = e.event
            {
                assert_eq!(execute, p_collision < 0.15);
            }
        }
        assert!(c.phase().is_terminal());
    }
}

#[test]
fn unexpected_inputs_change_nothing() {
    let mut c = ctrl(Fake::new(34), Config::default());
    let before = c.state().clone();
    assert_eq!(
        c.handle_frame(Instant(5), 0, &frame()),
        Err(InputError::Unexpected)
    );
    assert_eq!(
        c.handle_camera_arrived(Instant(5), 9, Ok(())),
        Err(InputError::Unexpected)
    );
    assert_eq!(
        c.handle_execution_done(Instant(5), Ok(())),
        Err(InputError::Unexpected)
    );
    let mut after = c.state().clone();
    assert_eq!(after.ignored_inputs, 3);
    after.ignored_inputs = 0;
    assert_eq!(after, before);
}

#[test]
fn stop_from_console_fails_and_commands_stop() {
    let mut c = ctrl(Fake::new(34), Config::default());
    let _ = c.poll_command(Instant::ZERO);
    c.stop(Instant(1));
    assert_eq!(c.poll_command(Instant(2)), Some(Command::Stop));
    assert_eq!(c.phase(), Phase::Failed(FailReason::Stopped));
    assert_eq!(c.poll_command(Instant(3)), None);
}

#[test]
fn reset_replays_the_same_trace() {
    let mut c = ctrl(Fake::new(34), Config::default());
    let a = drive(&mut c, &mut Faults::default());
    c.reset(Instant::ZERO, 42);
    let b = drive(&mut c, &mut Faults::default());
    assert_eq!(a, b);
}

#[test]
fn trace_events_encode_within_the_fixed_size() {
    let mut c = ctrl(Fake::new(34), Config::default());
    let mut trace = drive(&mut c, &mut Faults::default());
    trace.push(TraceEvent {
        seq: u32::MAX,
        t_us: u64::MAX,
        phase: Phase::Failed(FailReason::ExecutionTimeout),
        views: 255,
        trajectories: 255,
        event: Event::Decision {
            grasp: GraspId(u16::MAX),
            p_collision: 1.0,
            execute: false,
        },
    });
    for e in trace {
        let mut buf = [0u8; TraceEvent::MAX_ENCODED];
        let bytes = e.encode(&mut buf).unwrap();
        assert_eq!(TraceEvent::decode(bytes).unwrap(), e);
    }
}

#[test]
fn invalid_config_is_rejected() {
    let bad = Config {
        alpha: 0.0,
        ..Config::default()
    };
    assert_eq!(
        Controller::new(Fake::new(34), bad, 1).err(),
        Some(ConfigError::Alpha)
    );
    let bad = Config {
        beta: f32::NAN,
        ..Config::default()
    };
    assert_eq!(Config::validate(&bad), Err(ConfigError::Beta));
    let bad = Config {
        min_views: 8,
        ..Config::default()
    };
    assert_eq!(Config::validate(&bad), Err(ConfigError::ViewLimits));
}

impl Fake {
    fn save_state(&self, w: &mut crate::snapshot::Writer<'_>) -> Result<(), SnapshotError> {
        w.put(&(self.views_seen as u32, self.safety_seen as u32))?;
        w.put_len(self.grasps.len())?;
        for &(id, at, live) in &self.grasps {
            w.put(&(id, at as u32, live))?;
        }
        w.put_len(self.released.len())?;
        for &id in &self.released {
            w.put(&id)?;
        }
        Ok(())
    }

    fn restore_state(&mut self, r: &mut crate::snapshot::Reader<'_>) -> Result<(), SnapshotError> {
        let (v, s): (u32, u32) = r.take()?;
        self.views_seen = v as usize;
        self.safety_seen = s as usize;
        self.grasps.clear();
        for _ in 0..r.take_len(64)? {
            let (id, at, live): (u16, u32, bool) = r.take()?;
            self.grasps.push((id, at as usize, live));
        }
        self.released.clear();
        for _ in 0..r.take_len(64)? {
            self.released.push(r.take()?);
        }
        Ok(())
    }
}

/// A [`Fake`] that can be checkpointed.
struct SavingFake(Fake);

impl Backend for SavingFake {
    fn view_count(&self) -> usize {
        self.0.view_count()
    }
    fn view_pose(&self, v: ViewId) -> Option<Pose> {
        self.0.view_pose(v)
    }
    fn integrate(
        &mut self,
        v: ViewId,
        frame: &DepthFrame<'_>,
        rng: &mut Prng,
    ) -> Result<crate::controller::FrameReport, BackendError> {
        self.0.integrate(v, frame, rng)
    }
    fn find_grasp(&mut self, rng: &mut Prng) -> Result<Option<GraspReport>, BackendError> {
        self.0.find_grasp(rng)
    }
    fn release_grasp(&mut self, id: GraspId) {
        self.0.release_grasp(id)
    }
    fn utilities(
        &mut self,
        which: Utility,
        candidates: ViewMask,
        visited: ViewMask,
        out: &mut [f32; MAX_VIEWS],
    ) -> Result<(), BackendError> {
        self.0.utilities(which, candidates, visited, out)
    }
    fn p_collision(&mut self, id: GraspId) -> Result<f32, BackendError> {
        self.0.p_collision(id)
    }
    fn map_stats(&self) -> MapStats {
        self.0.map_stats()
    }
    fn reset(&mut self) {
        self.0.reset()
    }
    fn snapshot_bound(&self) -> usize {
        1024
    }
    fn save(&self, w: &mut crate::snapshot::Writer<'_>) -> Result<(), SnapshotError> {
        self.0.save_state(w)
    }
    fn restore(&mut self, r: &mut crate::snapshot::Reader<'_>) -> Result<(), SnapshotError> {
        self.0.restore_state(r)
    }
}

/// One command of the scripted devices (no faults); `false` once the trial
/// is over.
fn step_once<B: Backend>(
    c: &mut Controller<B>,
    now: &mut Instant,
    trace: &mut Vec<TraceEvent>,
) -> bool {
    while let Some(e) = c.poll_event() {
        trace.push(e);
    }
    if c.phase().is_terminal() && c.poll_timeout().is_none() {
        let _ = c.poll_command(*now);
        while let Some(e) = c.poll_event() {
            trace.push(e);
        }
        return false;
    }
    *now = now.saturating_add(Duration::from_millis(100));
    match c.poll_command(*now) {
        Some(Command::MoveCamera { view, .. }) => {
            c.handle_camera_arrived(*now, view, Ok(())).unwrap()
        }
        Some(Command::Capture { view }) => c.handle_frame(*now, view, &frame()).unwrap(),
        Some(Command::Execute { .. }) => c.handle_execution_done(*now, Ok(())).unwrap(),
        Some(Command::Stop) => {}
        None => {
            if let Some(t) = c.poll_timeout() {
                *now = t;
                c.handle_timeout(*now);
            }
        }
    }
    true
}

fn saving_fake() -> SavingFake {
    let mut f = Fake::new(12);
    // One rejection on the way: the first grasp stays unsafe for longer.
    f.p_initial[0] = 0.99;
    f.p_initial[1] = 0.99;
    SavingFake(f)
}

fn saving(config: Config) -> Controller<SavingFake> {
    Controller::new(saving_fake(), config, 42).unwrap()
}

#[test]
fn a_snapshot_at_any_step_resumes_the_same_trace() {
    let config = Config::default();
    let mut whole = Vec::new();
    let mut a = saving(config);
    let mut now = Instant::ZERO;
    let mut steps = 0;
    while step_once(&mut a, &mut now, &mut whole) {
        steps += 1;
    }
    assert!(a.phase().is_terminal());
    assert!(
        events(&whole)
            .iter()
            .any(|e| matches!(e, Event::Rejected { .. }))
    );
    let mut buf = std::vec![0u8; a.snapshot_bound()];
    for cut in 0..=steps {
        let mut b = saving(config);
        let mut now = Instant::ZERO;
        let mut trace = Vec::new();
        for _ in 0..cut {
            step_once(&mut b, &mut now, &mut trace);
        }
        let n = b.save(&mut buf).unwrap();
        // A controller of another seed and state takes the snapshot over.
        let mut c = Controller::new(saving_fake(), Config::default(), 7).unwrap();
        c.restore(&buf[..n]).unwrap();
        assert_eq!(c.state(), b.state());
        assert_eq!(c.seed(), 42);
        while step_once(&mut c, &mut now, &mut trace) {}
        assert_eq!(trace, whole, "resumed after {cut} steps");
    }
}

#[test]
fn a_bad_snapshot_leaves_a_fresh_controller() {
    let mut b = saving(Config::default());
    let mut now = Instant::ZERO;
    let mut trace = Vec::new();
    for _ in 0..6 {
        step_once(&mut b, &mut now, &mut trace);
    }
    let mut buf = std::vec![0u8; b.snapshot_bound()];
    let n = b.save(&mut buf).unwrap();
    let mut c = saving(Config::default());
    for _ in 0..3 {
        step_once(&mut c, &mut now, &mut trace);
    }
    let mut bad = buf[..n].to_vec();
    bad[n - 1] ^= 1;
    assert_eq!(c.restore(&bad), Err(SnapshotError::Checksum));
    assert_eq!(c.phase(), Phase::Explore);
    assert!(c.state().visited.is_empty());
    assert!(matches!(
        c.poll_event().map(|e| e.event),
        Some(Event::Started { seed: 42 })
    ));
    assert_eq!(c.restore(&buf[..n - 1]), Err(SnapshotError::Truncated));
    // The scripted Fake cannot be checkpointed: a typed refusal.
    let plain = ctrl(Fake::new(4), Config::default());
    assert_eq!(plain.save(&mut buf), Err(SnapshotError::Unsupported));
    // Too small a buffer: a typed error, not a panic.
    assert_eq!(b.save(&mut buf[..40]), Err(SnapshotError::BufferTooSmall));
}

#[test]
fn backend_capacity_errors_fail_with_capacity_others_with_backend() {
    // (utilities fail, p_collision fails) → the failure reason.
    let cases = [
        (Some(BackendError::Capacity), None, FailReason::Capacity),
        (Some(BackendError::Internal), None, FailReason::Backend),
        (None, Some(BackendError::Capacity), FailReason::Capacity),
        (None, Some(BackendError::Internal), FailReason::Backend),
    ];
    for (utility_error, p_error, reason) in cases {
        let mut fake = Fake::new(34);
        fake.utility_error = utility_error;
        fake.p_error = p_error;
        let mut c = ctrl(fake, Config::default());
        let trace = drive(&mut c, &mut Faults::default());
        assert_eq!(
            c.phase(),
            Phase::Failed(reason),
            "{utility_error:?} {p_error:?}"
        );
        assert_eq!(
            events(&trace).last(),
            Some(&Event::Failed { reason }),
            "{utility_error:?} {p_error:?}"
        );
        // A p_collision that cannot be computed is never a go.
        assert!(
            !events(&trace)
                .iter()
                .any(|e| matches!(e, Event::Decision { execute: true, .. }))
        );
    }
}
