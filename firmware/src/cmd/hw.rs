//! `gazegrasp hw …` (feature `hw`): a grasp trial on the hardware drivers —
//! the Carmine replaying a capture, the DLR/HIT II hand over UDP, the
//! simulated arm — plus recording a capture and a stand-alone fake hand.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, anyhow};
use clap::{Args, Subcommand};
use gazegrasp_firmware::hw::capture::Capture;
use gazegrasp_firmware::hw::fake_hand::FakeHand;
use gazegrasp_firmware::hw::{HandLink, HwReport, check_capture, record_trial, run_hw_trial};
use gazegrasp_firmware::trial::learn_models;

use super::run::{RunArgs, describe, parse_types, setup_from, summary_json};

/// The committed capture (mug1, seed 1, nbv) in the source tree.
pub const DEFAULT_CAPTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/captures/mug1-seed1.ggcap");

/// The `hw` subcommands.
#[derive(Subcommand, Debug)]
pub enum HwCommand {
    /// Run one trial on the Carmine driver (replaying a capture) and the
    /// DLR/HIT II driver over UDP; the arm is simulated.
    Run(HwRunArgs),
    /// Run the simulated trial and record its camera frames as a capture.
    Record(HwRecordArgs),
    /// Serve a fake DLR/HIT II controller box on a UDP port.
    FakeHand(FakeHandArgs),
}

/// Arguments of `gazegrasp hw run`.
#[derive(Args, Debug)]
pub struct HwRunArgs {
    /// The capture to replay (from `gazegrasp hw record`).
    #[arg(long, default_value = DEFAULT_CAPTURE)]
    pub camera_replay: PathBuf,
    /// The hand controller's address, or `fake` for a fake hand on
    /// 127.0.0.1 in this process.
    #[arg(long, default_value = "fake")]
    pub hand: String,
    /// Local address to bind for the hand (default: any port).
    #[arg(long)]
    pub hand_local: Option<SocketAddr>,
    /// Longest wait for each of the hand's replies, ms of wall time.
    #[arg(long, default_value_t = 200)]
    pub hand_wait_ms: u64,
    /// The hand driver's feedback watchdog, ms of the trial's clock.
    #[arg(long, default_value_t = 50)]
    pub watchdog_ms: u64,
    /// The trial (must match the capture's scene, seed, strategy, noise,
    /// jitter and shadows).
    #[command(flatten)]
    pub trial: RunArgs,
}

/// Arguments of `gazegrasp hw record`.
#[derive(Args, Debug)]
pub struct HwRecordArgs {
    /// Where to write the capture (*.ggcap).
    #[arg(long)]
    pub out: PathBuf,
    /// The trial to record.
    #[command(flatten)]
    pub trial: RunArgs,
}

/// Arguments of `gazegrasp hw fake-hand`.
#[derive(Args, Debug)]
pub struct FakeHandArgs {
    /// Address to serve on.
    #[arg(long, default_value = "127.0.0.1:30000")]
    pub listen: SocketAddr,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    pub seconds: Option<f64>,
}

/// Runs a `gazegrasp hw` subcommand.
pub fn run(cmd: &HwCommand) -> anyhow::Result<()> {
    match cmd {
        HwCommand::Run(a) => run_hw(a),
        HwCommand::Record(a) => record(a),
        HwCommand::FakeHand(a) => fake_hand(a),
    }
}

fn print_event(json: bool) -> impl FnMut(&gazegrasp_core::controller::TraceEvent) {
    move |e| {
        if json {
            if let Ok(s) = serde_json::to_string(e) {
                outln!("{s}");
            }
        } else {
            outln!("{}", describe(e));
        }
    }
}

fn run_hw(a: &HwRunArgs) -> anyhow::Result<()> {
    let setup = setup_from(&a.trial)?;
    let bytes = std::fs::read(&a.camera_replay)
        .with_context(|| format!("reading {}", a.camera_replay.display()))?;
    let capture =
        Capture::parse(&bytes).with_context(|| format!("parsing {}", a.camera_replay.display()))?;
    check_capture(&capture, &setup)?;
    let models = learn_models(&parse_types(&a.trial.grasp_type)?)?;
    let fake = if a.hand == "fake" {
        Some(
            FakeHand::spawn(
                SocketAddr::from(([127, 0, 0, 1], 0)),
                Duration::from_millis(1),
            )
            .context("starting the fake hand")?,
        )
    } else {
        None
    };
    let peer = match &fake {
        Some(f) => f.addr(),
        None => a
            .hand
            .parse()
            .map_err(|e| anyhow!("--hand wants ADDR:PORT or fake, got {:?}: {e}", a.hand))?,
    };
    let mut link = HandLink::new(peer);
    if let Some(l) = a.hand_local {
        link.local = l;
    }
    link.reply_wait = Duration::from_millis(a.hand_wait_ms);
    link.driver.watchdog = Duration::from_millis(a.watchdog_ms);
    let json = a.trial.json;
    if !json {
        outln!(
            "gazegrasp hw: scene {}, seed {}, strategy {}; camera: Carmine driver replaying {} ({} frames); hand: DLR/HIT II at {}{}; arm: simulated",
            setup.scene.name,
            setup.seed,
            setup.controller.strategy.name(),
            a.camera_replay.display(),
            capture.frames.len(),
            peer,
            if fake.is_some() { " (fake)" } else { "" }
        );
    }
    let (report, hw) = run_hw_trial(&setup, &models, &capture, &link, print_event(json))?;
    let commands = fake.as_ref().map(|f| f.log().commands());
    if json {
        let mut s = summary_json(&report);
        s["hw"] = hw_json(&hw, commands);
        outln!("{s}");
    } else {
        let s = &report.summary;
        outln!(
            "result: {} ({}) — views {} + {}, p_collision {}, {:.1} s on the trial clock, {:.0} ms",
            report.verdict,
            report.reason,
            s.views_phase1,
            s.views_phase2,
            s.p_collision
                .map_or("none".to_string(), |p| format!("{p:.4}")),
            report.sim_time.as_secs_f64(),
            report.trial_ms
        );
        outln!(
            "camera: {} frames replayed ({} incomplete, {} missing, {} depth packets, {} sequence gaps)",
            hw.camera.delivered,
            hw.camera.incomplete,
            hw.camera.missing,
            hw.camera.depth_packets,
            hw.camera.sequence_gaps
        );
        outln!(
            "hand: {} commands sent, {} feedback received, {} late, {} bad, {} watchdog trips; settled {}; {}",
            hw.hand.sent,
            hw.hand.received,
            hw.late_replies,
            hw.hand.short_or_long + hw.hand.corrupt,
            hw.hand.watchdog_trips,
            hw.settled_after
                .map_or("—".to_string(), |d| format!("after {} ms", d.as_millis())),
            if hw.holding { "holding" } else { "not holding" }
        );
    }
    Ok(())
}

fn hw_json(hw: &HwReport, fake_commands: Option<u64>) -> serde_json::Value {
    serde_json::json!({
        "frames_replayed": hw.camera.delivered,
        "frames_incomplete": hw.camera.incomplete,
        "frames_missing": hw.camera.missing,
        "sequence_gaps": hw.camera.sequence_gaps,
        "hand_sent": hw.hand.sent,
        "hand_received": hw.hand.received,
        "hand_late": hw.late_replies,
        "hand_watchdog_trips": hw.hand.watchdog_trips,
        "hand_faults": hw.hand_faults,
        "fake_commands": fake_commands,
        "settled_after_s": hw.settled_after.map(|d| d.as_secs_f64()),
        "holding": hw.holding,
    })
}

fn record(a: &HwRecordArgs) -> anyhow::Result<()> {
    let setup = setup_from(&a.trial)?;
    let models = learn_models(&parse_types(&a.trial.grasp_type)?)?;
    let (report, capture) = record_trial(&setup, &models, print_event(a.trial.json))?;
    let bytes = capture.to_bytes();
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&a.out, &bytes).with_context(|| format!("writing {}", a.out.display()))?;
    let views: Vec<String> = capture.frames.iter().map(|f| f.view.to_string()).collect();
    eprintln!(
        "wrote {}: {} frames (views {}), {} bytes; trial {} ({})",
        a.out.display(),
        capture.frames.len(),
        views.join(","),
        bytes.len(),
        report.verdict,
        report.summary.phase
    );
    Ok(())
}

fn fake_hand(a: &FakeHandArgs) -> anyhow::Result<()> {
    let fake = FakeHand::spawn(a.listen, Duration::from_millis(1))
        .with_context(|| format!("binding {}", a.listen))?;
    eprintln!("fake DLR/HIT II hand on {}", fake.addr());
    let start = std::time::Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(200));
        if a.seconds
            .is_some_and(|s| start.elapsed().as_secs_f64() >= s)
        {
            break;
        }
    }
    let log = fake.log();
    eprintln!(
        "fake hand: {} datagrams, {} commands, {} of the wrong length, {} packet-number gaps",
        log.datagrams,
        log.commands(),
        log.bad_length,
        log.packet_gaps
    );
    Ok(())
}
