//! The hardware path (feature `hw`): a grasp trial on the hal's drivers
//! instead of the simulated camera and hand.
//!
//! [`run_hw_trial`] builds the same controller and backend as
//! [`crate::trial::run_trial`] and runs the same loop, with
//! - the **PrimeSense Carmine 1.09 driver** ([`gazegrasp_hal::carmine::Carmine`])
//!   decoding a recorded PS1080 stream, one frame per capture chosen by the
//!   arm's current view ([`camera::ViewReplayCamera`], [`capture`]);
//! - the **DLR/HIT II driver** ([`gazegrasp_hal::dlr::DlrHand`]) talking UDP
//!   ([`gazegrasp_hal::dlr::udp::UdpTransport`]) to the hand's controller box
//!   (or [`fake_hand::FakeHand`]), its `cycle(now)` called every millisecond of
//!   the trial's clock, i.e. at 1 kHz, between the runner's 10 ms ticks;
//! - the **simulated arm** ([`gazegrasp_sim::arm::SimArm`]): the paper's arm
//!   is outside this project, so camera and hand motion are simulated, and
//!   time is the simulator's virtual clock. [`lockstep::Lockstep`] ties the
//!   hand's replies to that clock.
//!
//! When the trial is over the hand is left holding: after a successful
//! execution the loop keeps cycling until the fingers have reached the last
//! commanded configuration (or [`HandLink::settle`] has passed), then calls
//! `hold()`, which commands the measured position at the hold speed.
//!
//! [`record_trial`] runs the simulated trial while recording its camera's
//! frames into a [`capture::Capture`] for the replay.

pub mod camera;
pub mod capture;
pub mod fake_hand;
pub mod lockstep;

use std::net::SocketAddr;
use std::time::Duration;

use anyhow::{Context, anyhow};
use gazegrasp_core::controller::{Device, DeviceFault, Phase, TraceEvent};
use gazegrasp_hal::carmine::calib::Calibration;
use gazegrasp_hal::carmine::shift::ShiftToDepthParams;
use gazegrasp_hal::dlr::udp::UdpTransport;
use gazegrasp_hal::dlr::{DlrConfig, DlrHand, DlrStats};
use gazegrasp_hal::hand::{Error as _, ErrorKind as HandErrorKind, Hand};
use gazegrasp_sim::arm::{SimClock, Wrist};
use gazegrasp_sim::camera_device::SimDepthCamera;
use gazegrasp_sim::hand_device::SimHand;

use crate::runner::{Executable, Runner};
use crate::trial::{Devices, Model, Rig, TICK, TrialArm, TrialReport, TrialSetup, run_trial_with};
use camera::{RecordingCamera, ReplayStats, ViewReplayCamera};
use capture::{Capture, CaptureMeta, CaptureRecorder};
use lockstep::Lockstep;

/// How to reach the hand's controller box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandLink {
    /// The controller's address.
    pub peer: SocketAddr,
    /// The local address to bind (port 0: any).
    pub local: SocketAddr,
    /// Longest wall-clock wait for the reply to one command
    /// ([`lockstep::Lockstep`]).
    pub reply_wait: Duration,
    /// The driver's configuration (period, watchdog, impedance).
    pub driver: DlrConfig,
    /// Longest time, on the trial's clock, given to the fingers to reach the
    /// final configuration before the hold.
    pub settle: Duration,
}

impl HandLink {
    /// The defaults for a controller at `peer`: bind any port on the
    /// matching loopback or unspecified address, wait up to 200 ms for each
    /// reply, the driver's default configuration, settle for up to 3 s.
    pub fn new(peer: SocketAddr) -> HandLink {
        let local = if peer.ip().is_loopback() {
            SocketAddr::new(peer.ip(), 0)
        } else if peer.is_ipv4() {
            SocketAddr::from(([0, 0, 0, 0], 0))
        } else {
            SocketAddr::from(([0u16; 8], 0))
        };
        HandLink {
            peer,
            local,
            reply_wait: Duration::from_millis(200),
            driver: DlrConfig::default(),
            settle: Duration::from_secs(3),
        }
    }
}

/// What the hardware path saw, besides the trial's report.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HwReport {
    /// The hand driver's counters.
    pub hand: DlrStats,
    /// Replies that came later than [`HandLink::reply_wait`].
    pub late_replies: u32,
    /// Hand faults reported to the controller.
    pub hand_faults: u32,
    /// The replay camera's counters.
    pub camera: ReplayStats,
    /// Time the fingers took to reach the final configuration after the
    /// trial (`None`: they did not within [`HandLink::settle`], or nothing
    /// was executed).
    pub settled_after: Option<Duration>,
    /// Whether the hand was left holding.
    pub holding: bool,
}

/// The hardware hand over UDP, tied to the virtual clock.
pub type HwHand = DlrHand<Lockstep<UdpTransport>>;

/// The replay camera over a capture, posed by the simulated arm's wrist.
pub type HwCamera<'a> = ViewReplayCamera<'a, Wrist, SimClock>;

fn fault_of(k: HandErrorKind) -> DeviceFault {
    match k {
        HandErrorKind::Watchdog | HandErrorKind::Communication => DeviceFault::Timeout,
        _ => DeviceFault::Error,
    }
}

/// Cycles `hand` once per driver period over `span` of `clock`; a fault
/// the cycle raises goes to the controller (once until a cycle succeeds).
fn cycle_hand<B: Executable, C>(
    runner: &mut Runner<B, C, TrialArm, HwHand, SimClock>,
    clock: &SimClock,
    period: Duration,
    span: Duration,
    faulted: &mut bool,
    faults: &mut u32,
) where
    C: gazegrasp_hal::camera::DepthCamera,
{
    let period = period.max(Duration::from_micros(1));
    let mut done = Duration::ZERO;
    while done < span {
        let step = period.min(span - done);
        clock.advance(step);
        done += step;
        let now = clock.now();
        match runner.hand_mut().cycle(now) {
            Ok(()) => *faulted = false,
            Err(e) => {
                if !*faulted {
                    *faulted = true;
                    *faults += 1;
                    log::warn!("hand: {e}");
                    let _ = runner.controller_mut().handle_device_fault(
                        now,
                        Device::Hand,
                        fault_of(e.kind()),
                    );
                }
            }
        }
    }
}

struct HwDevices<'a> {
    capture: &'a Capture,
    link: HandLink,
    hand: Option<HwHand>,
    faulted: bool,
    report: HwReport,
}

impl<'a> Devices for HwDevices<'a> {
    type Camera = HwCamera<'a>;
    type Hand = HwHand;

    fn build(&mut self, rig: &Rig) -> anyhow::Result<(HwCamera<'a>, HwHand)> {
        let camera = ViewReplayCamera::new(self.capture, rig.wrist.clone(), rig.clock.clone());
        let hand = self
            .hand
            .take()
            .ok_or_else(|| anyhow!("the hand was already used"))?;
        Ok((camera, hand))
    }

    fn advance<B: Executable>(
        &mut self,
        runner: &mut Runner<B, HwCamera<'a>, TrialArm, HwHand, SimClock>,
        clock: &SimClock,
    ) -> anyhow::Result<()> {
        cycle_hand(
            runner,
            clock,
            self.link.driver.period,
            TICK,
            &mut self.faulted,
            &mut self.report.hand_faults,
        );
        Ok(())
    }

    fn finish<B: Executable>(
        &mut self,
        runner: &mut Runner<B, HwCamera<'a>, TrialArm, HwHand, SimClock>,
        clock: &SimClock,
    ) -> anyhow::Result<()> {
        let start = clock.now();
        if runner.controller().phase() == Phase::Done {
            let period = self.link.driver.period;
            let limit = start.saturating_add(self.link.settle);
            while clock.now() < limit {
                let hand = runner.hand_mut();
                let target = hand.commanded().position;
                let arrived = hand.feedback().is_ok_and(|f| {
                    f.position
                        .iter()
                        .zip(&target)
                        .all(|(m, t)| (m - t).abs() < 1e-3)
                });
                if arrived {
                    self.report.settled_after = Some(clock.now().saturating_duration_since(start));
                    break;
                }
                cycle_hand(
                    runner,
                    clock,
                    period,
                    period,
                    &mut self.faulted,
                    &mut self.report.hand_faults,
                );
            }
        }
        let _ = runner.hand_mut().hold();
        // Let the hold go out for a few periods.
        let period = self.link.driver.period;
        cycle_hand(
            runner,
            clock,
            period,
            period * 20,
            &mut self.faulted,
            &mut self.report.hand_faults,
        );
        let hand = runner.hand_mut();
        self.report.holding = hand.is_holding();
        self.report.hand = hand.stats();
        self.report.late_replies = hand.transport_mut().late();
        self.report.camera = runner.camera_mut().stats();
        Ok(())
    }
}

/// Runs one trial on the hardware drivers: the Carmine over `capture`, the
/// DLR/HIT II hand at `link`, the simulated arm. See the module docs.
pub fn run_hw_trial(
    setup: &TrialSetup,
    models: &[Model],
    capture: &Capture,
    link: &HandLink,
    on_event: impl FnMut(&TraceEvent),
) -> anyhow::Result<(TrialReport, HwReport)> {
    let transport = UdpTransport::bind(link.local, link.peer)
        .with_context(|| format!("binding {} for the hand at {}", link.local, link.peer))?;
    let hand = DlrHand::new(Lockstep::new(transport, link.reply_wait), link.driver);
    let mut devices = HwDevices {
        capture,
        link: *link,
        hand: Some(hand),
        faulted: false,
        report: HwReport::default(),
    };
    let report = run_trial_with(setup, models, &mut devices, on_event)?;
    Ok((report, devices.report))
}

struct RecordDevices {
    recorder: Option<CaptureRecorder>,
    capture: Option<Capture>,
}

impl Devices for RecordDevices {
    type Camera = RecordingCamera<SimDepthCamera, Wrist>;
    type Hand = SimHand;

    fn build(&mut self, rig: &Rig) -> anyhow::Result<(Self::Camera, SimHand)> {
        let sim = SimDepthCamera::new(
            rig.scene.clone(),
            rig.camera,
            rig.noise_seed,
            rig.wrist.clone(),
            rig.clock.clone(),
        )
        .map_err(|e| anyhow!("camera: {e}"))?;
        let recorder = self
            .recorder
            .take()
            .ok_or_else(|| anyhow!("the recorder was already used"))?;
        Ok((
            RecordingCamera::new(sim, rig.wrist.clone(), recorder),
            SimHand::new(),
        ))
    }

    fn finish<B: Executable>(
        &mut self,
        runner: &mut Runner<B, Self::Camera, TrialArm, SimHand, SimClock>,
        _clock: &SimClock,
    ) -> anyhow::Result<()> {
        let (recorder, error) = runner.camera_mut().take();
        if let Some(e) = error {
            return Err(anyhow!("recording the capture: {e}"));
        }
        self.capture = recorder.map(CaptureRecorder::finish);
        Ok(())
    }
}

/// The shift-to-depth constants of the captures: the reference
/// (Kinect-class) constants with the shift scale for 100 µm output.
///
/// OpenNI2's formula gives depth in units of `10 / shift_scale` mm when the
/// zero-plane distance is the device's 120 (its table with scale 10 is in
/// mm: OpenNI2 pairs it with a 10 000 mm maximum depth). The 100 µm table
/// the core consumes therefore needs scale 100. With scale 100 the table
/// puts 0.35 m at shift 109, 0.7 m at 598 and 1.4 m at 843, one shift step
/// being 1.4 mm at 0.7 m ≈ 2.9·10⁻³·z² (DOMAIN.md's quantisation); with
/// the hal's `ShiftToDepthParams::REFERENCE` (scale 10) the whole 0.35–1.4 m
/// range falls on shifts 989–1063, 14 mm a step at 0.7 m, which the
/// table-plane segmentation does not survive.
pub const CAPTURE_SHIFT_TO_DEPTH: ShiftToDepthParams = ShiftToDepthParams {
    shift_scale: 100,
    ..ShiftToDepthParams::REFERENCE
};

/// The calibration a capture of the simulated VGA Carmine carries.
pub fn sim_calibration(setup: &TrialSetup) -> Calibration {
    let cam = if setup.noise {
        gazegrasp_sim::camera::CarmineConfig::vga()
    } else {
        gazegrasp_sim::camera::CarmineConfig::vga().noise_free()
    };
    Calibration {
        intrinsics: cam.intrinsics,
        shift_to_depth: CAPTURE_SHIFT_TO_DEPTH,
    }
}

/// Runs the simulated trial of `setup`, recording every frame its camera
/// delivers into a capture; the controller sees each frame quantised to the
/// Carmine's shift table, exactly as [`run_hw_trial`] will decode it from
/// the capture. So the trace returned here is the one a replay of the
/// capture must reproduce.
pub fn record_trial(
    setup: &TrialSetup,
    models: &[Model],
    on_event: impl FnMut(&TraceEvent),
) -> anyhow::Result<(TrialReport, Capture)> {
    let meta = CaptureMeta {
        scene: setup.scene.name.clone(),
        seed: setup.seed,
        strategy: setup.controller.strategy.name().to_string(),
        noise: setup.noise,
        jitter: setup.jitter.is_some(),
        shadows: setup.shadows,
    };
    let recorder = CaptureRecorder::new(
        meta,
        sim_calibration(setup),
        gazegrasp_core::views::ViewSet::standard(),
    )?;
    let mut devices = RecordDevices {
        recorder: Some(recorder),
        capture: None,
    };
    let report = run_trial_with(setup, models, &mut devices, on_event)?;
    let capture = devices
        .capture
        .ok_or_else(|| anyhow!("the trial ended without a capture"))?;
    Ok((report, capture))
}

/// Checks that `capture` was recorded for the trial of `setup`.
pub fn check_capture(capture: &Capture, setup: &TrialSetup) -> anyhow::Result<()> {
    let m = &capture.meta;
    let want = (
        setup.scene.name.as_str(),
        setup.seed,
        setup.controller.strategy.name(),
        setup.noise,
        setup.jitter.is_some(),
        setup.shadows,
    );
    let got = (
        m.scene.as_str(),
        m.seed,
        m.strategy.as_str(),
        m.noise,
        m.jitter,
        m.shadows,
    );
    if want != got {
        return Err(anyhow!(
            "the capture was recorded for scene {}, seed {}, strategy {}, noise {}, jitter {}, \
             shadows {}; this trial is scene {}, seed {}, strategy {}, noise {}, jitter {}, \
             shadows {} (the replay holds only the views that trial visited)",
            got.0,
            got.1,
            got.2,
            got.3,
            got.4,
            got.5,
            want.0,
            want.1,
            want.2,
            want.3,
            want.4,
            want.5
        ));
    }
    Ok(())
}
