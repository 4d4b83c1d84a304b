//! End-to-end test of the hardware path (feature `hw`): a whole grasp trial on
//! the Carmine driver replaying a capture and the DLR/HIT II
//! driver talking UDP to a fake hand on 127.0.0.1, with the simulated arm.
//!
//! The reference is the same trial on the pure simulator with identical
//! inputs: `record_trial` runs the simulated camera and hand and gives the
//! controller each frame quantised to the Carmine's shift table — the frame
//! the driver decodes from the capture. The hardware trial must reproduce the
//! simulated trace event for event. The committed capture (what `gazegrasp
//! hw run` replays by default) is a recording of the same trial: its head
//! view, taken before any decision, must match this build's byte for byte;
//! its later views follow the controller's choices and are regenerated with
//! `REGENERATE` when view selection changes.
//!
//! Part of `cargo test --workspace` (feature `hw`, on by default).

use std::net::SocketAddr;
use std::time::Duration;

use gazegrasp_core::controller::Phase;
use gazegrasp_core::grasp::GraspType;
use gazegrasp_core::math::Pose;
use gazegrasp_firmware::hw::camera::{PoseSource, ReplayError, ViewReplayCamera};
use gazegrasp_firmware::hw::capture::Capture;
use gazegrasp_firmware::hw::fake_hand::{CommandRun, FakeHand, is_abduction_slot};
use gazegrasp_firmware::hw::{HandLink, record_trial, run_hw_trial};
use gazegrasp_firmware::runner::HAND_SPEED;
use gazegrasp_firmware::trial::{TrialSetup, learn_models};
use gazegrasp_hal::camera::{DepthCamera, Error as _, ErrorKind};
use gazegrasp_hal::hand::limits;
use gazegrasp_hal::time::Instant;
use gazegrasp_sim::arm::SimClock;
use gazegrasp_sim::scene::builtin_scene;

const CAPTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/captures/mug1-seed1.ggcap");
const REGENERATE: &str = "cargo run -p gazegrasp-firmware -- hw record --scene mug1 --seed 1 --out firmware/captures/mug1-seed1.ggcap";

/// The trial the capture was recorded from: `gazegrasp hw record`'s defaults.
fn setup() -> TrialSetup {
    TrialSetup::new(builtin_scene("mug1").expect("built-in scene"), 1)
}

fn committed() -> (Vec<u8>, Capture) {
    let bytes = std::fs::read(CAPTURE).expect("the committed capture");
    let cap = Capture::parse(&bytes).expect("a valid capture");
    (bytes, cap)
}

/// The wire encoding of 15 joint angles (rad), written here from DOMAIN.md:
/// degrees, each finger's (J1, J2, J3) sent as (J3, J2, J1), the commanded
/// abduction J1 negated, after clamping to the joint limits.
fn wire_positions(q: &[f32; 15]) -> [f32; 15] {
    let mut w = [0.0; 15];
    for (i, &v) in q.iter().enumerate() {
        let (f, j) = (i / 3, i % 3);
        let (lo, hi) = limits(i);
        let deg = v.clamp(lo, hi).to_degrees();
        w[f * 3 + (2 - j)] = if j == 0 { -deg } else { deg };
    }
    w
}

fn close(a: &[f32; 15], b: &[f32; 15], tol: f32) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

fn speeds(r: &CommandRun) -> Option<f32> {
    let v = r.command.velocity[0];
    r.command.velocity.iter().all(|&x| x == v).then_some(v)
}

#[test]
fn trial_on_the_carmine_replay_and_the_udp_hand_matches_the_simulator() {
    let models = learn_models(&GraspType::ALL).unwrap();
    let setup = setup();

    // The pure simulator with the inputs the replay will give.
    let (sim, fresh) = record_trial(&setup, &models, |_| {}).unwrap();
    // Through the capture's byte format, as `hw run` reads it from a file.
    // (The recording follows the controller's view choices, so it is made
    // fresh here; the committed file is checked for what does not depend on
    // them below.)
    let capture = Capture::parse(&fresh.to_bytes()).expect("a valid capture");
    let (_, committed) = committed();
    assert_eq!(committed.calibration, capture.calibration);
    assert_eq!(committed.frames[0].view, capture.frames[0].view);
    assert!(
        committed.frames[0] == capture.frames[0],
        "the committed capture's head frame differs from this build's: \
         regenerate it with `{REGENERATE}`"
    );

    // The hardware path.
    let fake = FakeHand::spawn(
        SocketAddr::from(([127, 0, 0, 1], 0)),
        Duration::from_millis(1),
    )
    .unwrap();
    let mut link = HandLink::new(fake.addr());
    link.reply_wait = Duration::from_secs(5);
    let (hw, stats) = run_hw_trial(&setup, &models, &capture, &link, |_| {}).unwrap();

    // Same trial, event for event (times, views, utilities, p_collision).
    assert!(hw.summary.phase.is_terminal(), "{:?}", hw.summary.phase);
    assert_eq!(hw.summary.phase, Phase::Done, "{}", hw.reason);
    assert_eq!(hw.trace.len(), sim.trace.len());
    for (k, (a, b)) in hw.trace.iter().zip(&sim.trace).enumerate() {
        assert_eq!(a, b, "trace event {k}");
    }
    assert_eq!(hw.summary, sim.summary);
    assert_eq!(hw.verdict, sim.verdict);
    assert_eq!(hw.sim_time, sim.sim_time);

    // Camera: every capture was a complete frame of the recording.
    let integrated = hw
        .trace
        .iter()
        .filter(|e| {
            matches!(
                e.event,
                gazegrasp_core::controller::Event::Integrated { .. }
            )
        })
        .count();
    assert_eq!(stats.camera.delivered as usize, capture.frames.len());
    assert_eq!(integrated, capture.frames.len());
    assert_eq!(stats.camera.incomplete, 0);
    assert_eq!(stats.camera.missing, 0);
    assert_eq!(stats.camera.sequence_gaps, 0);

    // Hand link: one command per millisecond of the trial clock, each
    // answered, none lost, no watchdog trip.
    let log = fake.log();
    let sent = stats.hand.sent as u64;
    assert_eq!(log.commands(), sent, "every command reached the fake");
    assert_eq!(log.bad_length, 0);
    assert_eq!(log.packet_gaps, 0);
    assert_eq!(log.datagrams, sent);
    assert_eq!(stats.late_replies, 0);
    assert_eq!(stats.hand.watchdog_trips, 0);
    assert_eq!(stats.hand_faults, 0);
    assert!(stats.hand.received + 1 >= stats.hand.sent);
    let trial_ms = hw.sim_time.as_millis() as u64;
    let settle_ms = stats
        .settled_after
        .expect("the fingers settled")
        .as_millis() as u64;
    assert_eq!(
        sent,
        trial_ms + settle_ms + 20,
        "1 kHz: trial {trial_ms} ms, settling {settle_ms} ms, 20 ms of hold"
    );

    // Every command: position control, all fingers enabled, the driver's
    // impedance, no emergency stop.
    for r in &log.runs {
        let c = &r.command;
        assert_eq!(c.mode, 1.0);
        assert_eq!(c.enable, [1.0; 5]);
        assert_eq!(c.stiffness, [500.0; 15]);
        assert_eq!(c.damping, [0.7; 15]);
        assert_eq!(c.kp, [1.0; 15]);
        assert_eq!(c.emergency, 0.0);
    }

    let hold_deg = 0.5f32.to_degrees();
    let move_deg = HAND_SPEED.to_degrees();
    // Before execution the driver holds the open hand.
    let first = &log.runs[0];
    assert_eq!(first.first_packet, 0);
    assert_eq!(speeds(first), Some(hold_deg));
    assert_eq!(first.command.position, [0.0; 15]);

    // During execution: the configurations of τ's waypoints, in order, in
    // wire encoding, at the runner's hand speed.
    let plan = hw.grasp.as_ref().expect("the executed grasp");
    let tau: Vec<[f32; 15]> = plan
        .trajectory
        .waypoints()
        .iter()
        .map(|w| wire_positions(&w.config.to_flat()))
        .collect();
    let moving: Vec<&CommandRun> = log
        .runs
        .iter()
        .filter(|r| speeds(r) == Some(move_deg))
        .collect();
    assert!(!moving.is_empty(), "no trajectory command reached the hand");
    let mut k = 0;
    for r in &moving {
        while k < tau.len() && !close(&r.command.position, &tau[k], 1e-3) {
            k += 1;
        }
        assert!(
            k < tau.len(),
            "a command that is no waypoint of τ (in order)"
        );
    }
    let last_move = moving.last().unwrap();
    let final_cfg = tau.last().unwrap();
    assert!(
        close(&last_move.command.position, final_cfg, 1e-3),
        "the last trajectory command is τ's final configuration"
    );
    // The final configuration has abduction and flexion on the wire.
    assert!((0..15).any(|w| is_abduction_slot(w) && final_cfg[w] != 0.0));

    // At the end: a hold at the final configuration (measured = reached),
    // at the hold speed, after the trajectory.
    let last = log.runs.last().unwrap();
    assert!(stats.holding);
    assert_eq!(speeds(last), Some(hold_deg));
    assert!(
        close(&last.command.position, final_cfg, 1e-3),
        "hold at {:?}, final {:?}",
        last.command.position,
        final_cfg
    );
    assert!(last.first_packet > last_move.first_packet);
    assert_eq!(
        last.first_packet as u64 + last.count as u64,
        sent,
        "the hold is what the hand got last"
    );
}

/// A pose source standing at one pose.
struct At(Pose);

impl PoseSource for At {
    fn camera_pose(&mut self) -> Pose {
        self.0
    }
}

#[test]
fn replay_camera_serves_the_frame_recorded_at_the_current_view() {
    let (_, capture) = committed();
    let k = capture.calibration.intrinsics;
    let n = k.pixel_count();
    let mut buf = vec![0u16; n];
    let mut firsts = Vec::new();
    for f in &capture.frames {
        let clock = SimClock::new(Instant::ZERO);
        let mut cam = ViewReplayCamera::new(&capture, At(f.world_from_camera), clock.clone());
        cam.start_capture().unwrap();
        clock.advance(Duration::from_millis(33));
        assert_eq!(
            cam.poll_capture(&mut buf).unwrap(),
            None,
            "not before 33.3 ms"
        );
        clock.advance(Duration::from_millis(1));
        let meta = cam.poll_capture(&mut buf).unwrap().expect("a frame");
        assert!(meta.complete);
        assert_eq!(meta.intrinsics, k);
        let valid = buf.iter().filter(|&&d| d != 0).count();
        assert!(valid > n / 4, "{valid} of {n} pixels have depth");
        // Depths within the simulated camera's range 0.35–1.4 m (quantised
        // up to the next shift: at most a few mm more).
        assert!(buf.iter().all(|&d| d == 0 || (3500..=14200).contains(&d)));
        assert_eq!(cam.stats().delivered, 1);
        firsts.push(buf.clone());
    }
    // Different views, different frames.
    for i in 0..firsts.len() {
        for j in i + 1..firsts.len() {
            assert_ne!(firsts[i], firsts[j], "frames {i} and {j}");
        }
    }
    // A pose where nothing was recorded: an error, counted.
    let visited: Vec<usize> = capture.frames.iter().map(|f| f.view).collect();
    let views = gazegrasp_core::views::ViewSet::standard();
    let other = (0..views.len()).find(|v| !visited.contains(v)).unwrap();
    let mut cam = ViewReplayCamera::new(
        &capture,
        At(*views.get(other).unwrap()),
        SimClock::new(Instant::ZERO),
    );
    let e = cam.start_capture().unwrap_err();
    assert_eq!(e, ReplayError::NoFrameHere);
    assert_eq!(e.kind(), ErrorKind::Other);
    assert_eq!(cam.stats().missing, 1);
    assert_eq!(cam.poll_capture(&mut buf).unwrap(), None);
}

#[test]
fn a_capture_replays_only_for_the_camera_settings_it_was_recorded_with() {
    use gazegrasp_firmware::hw::check_capture;
    let (_, cap) = committed();
    assert!(check_capture(&cap, &setup()).is_ok());
    let mut shadows = setup();
    shadows.shadows = true;
    let e = check_capture(&cap, &shadows).unwrap_err().to_string();
    assert!(
        e.contains("shadows false") && e.contains("shadows true"),
        "{e}"
    );
    let mut noise = setup();
    noise.noise = false;
    assert!(check_capture(&cap, &noise).is_err());
}
