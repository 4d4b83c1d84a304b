//! Golden traces: whole trials on three scenes, and on one clutter scene of
//! three objects (`sim/scenes/clutter/clutter_a.toml`), whose trace (every
//! event, with its simulated time, view, utility and p_collision) must match
//! a committed file, and which must end `Done` with a grasp the judge
//! accepts.
//!
//! The files are `tests/golden/<scene>-<seed>.jsonl`: one JSON trace event a
//! line, then the verdict. They change only deliberately: after a change that
//! is meant to change trials, regenerate them with
//!
//! ```text
//! GAZEGRASP_BLESS=1 cargo test -p gazegrasp-firmware --test golden
//! ```
//!
//! and say in the commit why the traces changed.

use std::path::PathBuf;

use gazegrasp_core::controller::Phase;
use gazegrasp_core::grasp::GraspType;
use gazegrasp_firmware::trial::{TrialReport, TrialSetup, learn_models, run_trial};
use gazegrasp_sim::scene::{Scene, builtin_scene};
use gazegrasp_sim::scene_file::load_scene_file;

/// The scenes and seeds of the golden trials.
pub const CASES: [(&str, u64); 3] = [("mug1", 2), ("coke", 1), ("mrmuscle", 3)];

/// The clutter scene and seed of the multi-object golden trial.
pub const CLUTTER: (&str, u64) = ("clutter_a", 1);

/// A built-in scene, or a clutter scene by its file's name.
fn scene_named(name: &str) -> Scene {
    if name.starts_with("clutter_") {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../sim/scenes/clutter")
            .join(format!("{name}.toml"));
        load_scene_file(&path).unwrap_or_else(|e| panic!("{e}"))
    } else {
        builtin_scene(name).unwrap()
    }
}

fn golden_path(scene: &str, seed: u64) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{scene}-{seed}.jsonl"))
}

/// The trace as committed: JSON lines, then `{"verdict":…,"reason":…}`.
fn render(r: &TrialReport) -> String {
    let mut s = String::new();
    for e in &r.trace {
        s.push_str(&serde_json::to_string(e).unwrap());
        s.push('\n');
    }
    s.push_str(
        &serde_json::json!({
            "phase": r.summary.phase.to_string(),
            "verdict": r.verdict,
            "reason": r.reason,
            "sim_time_us": r.sim_time.as_micros() as u64,
        })
        .to_string(),
    );
    s.push('\n');
    s
}

fn check(scene: &str, seed: u64) {
    check_on(scene, seed, 1);
}

/// The trial with its planner on `threads` threads (the files are blessed
/// from one thread only).
fn check_on(scene: &str, seed: u64, threads: usize) {
    check_with(scene, seed, threads, false);
}

/// The trial on `threads` threads, planning every grasp type when `every`
/// (`ActiveConfig::every_grasp_type`; the files are blessed with the default).
fn check_with(scene: &str, seed: u64, threads: usize, every: bool) {
    let models = learn_models(&GraspType::ALL).unwrap();
    let mut setup = TrialSetup::new(scene_named(scene), seed);
    setup.threads = threads;
    setup.active.every_grasp_type = every;
    let report = run_trial(&setup, &models, |_| {}).unwrap();
    let got = render(&report);
    let path = golden_path(scene, seed);
    if threads == 1 && !every && std::env::var_os("GAZEGRASP_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &got).unwrap();
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; create it with GAZEGRASP_BLESS=1 cargo test -p gazegrasp-firmware --test golden",
            path.display()
        )
    });
    if got != want {
        let (g, w): (Vec<&str>, Vec<&str>) = (got.lines().collect(), want.lines().collect());
        let k = g.iter().zip(&w).take_while(|(a, b)| a == b).count();
        panic!(
            "{scene} seed {seed}: trace differs from {} at line {}:\n  got:  {}\n  want: {}\n\
             (if the change is meant, regenerate with GAZEGRASP_BLESS=1 and say why in the commit)",
            path.display(),
            k + 1,
            g.get(k).unwrap_or(&"<end>"),
            w.get(k).unwrap_or(&"<end>")
        );
    }
    assert_eq!(
        report.summary.phase,
        Phase::Done,
        "{scene}: {}",
        report.reason
    );
    assert_eq!(
        report.verdict, "success",
        "{scene} seed {seed}: {}",
        report.reason
    );
}

#[test]
fn golden_trace_0() {
    check(CASES[0].0, CASES[0].1);
}

#[test]
fn golden_trace_1() {
    check(CASES[1].0, CASES[1].1);
}

#[test]
fn golden_trace_2() {
    check(CASES[2].0, CASES[2].1);
}

/// The same trace, bit for bit, with the planner's stages on three threads.
#[test]
fn golden_trace_0_on_three_threads() {
    check_on(CASES[0].0, CASES[0].1, 3);
}

/// The same trace with every grasp type planned at every plan: the power
/// grasp never outscores the pinch on this trial, and the plan it is spared
/// by default leaves the PRNG streams as they were.
#[test]
fn golden_trace_1_planning_every_grasp_type() {
    check_with(CASES[1].0, CASES[1].1, 1, true);
}

/// Three objects close together: Γ holds them all, the judge takes the
/// others as obstacles, and the jitter keeps them apart.
#[test]
fn golden_trace_clutter() {
    check(CLUTTER.0, CLUTTER.1);
}

/// The clutter trial, bit for bit, with the planner on two threads.
#[test]
fn golden_trace_clutter_on_two_threads() {
    check_on(CLUTTER.0, CLUTTER.1, 2);
}
