//! `gazegrasp run`: one complete grasp trial on the simulator.

use anyhow::{Context, anyhow};
use clap::Args;
use gazegrasp_core::controller::{Config, Event, Strategy, TraceEvent, ViewBudget};
use gazegrasp_core::grasp::GraspType;
use gazegrasp_firmware::trial::{TrialReport, TrialSetup, learn_models, run_trial};
use gazegrasp_sim::capture::load_scene;
use gazegrasp_sim::threads::Threads;

/// Arguments of `gazegrasp run`.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// A built-in scene (see `gazegrasp scenes`) or a scene file (*.toml).
    #[arg(long, default_value = "mug1")]
    pub scene: String,
    /// The trial's seed (object pose jitter, camera noise, planner, RANSAC).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// View selection: nbv (the paper's), random, full (7 views), single,
    /// safety_only (uniform phase-1 views, then nbv's safety phase).
    #[arg(long, default_value = "nbv")]
    pub strategy: String,
    /// Random strategy only: phase-1 and phase-2 view budget, e.g. 3,2.
    #[arg(long)]
    pub budget: Option<String>,
    /// α: execute only when p_collision < α.
    #[arg(long)]
    pub alpha: Option<f32>,
    /// β: stop safety exploration when the view's u2 ≤ β.
    #[arg(long)]
    pub beta: Option<f32>,
    /// Grasp types to plan with, in order: pinch, power, all (pinch then
    /// power) or a comma-separated order such as power,pinch.
    #[arg(long = "type", default_value = "all")]
    pub grasp_type: String,
    /// Camera noise on or off.
    #[arg(long, default_value = "on")]
    pub noise: String,
    /// The Carmine's projector shadows (no depth where the pattern projector,
    /// 7.5 cm beside the camera, does not see the surface) on or off.
    #[arg(long, default_value = "off")]
    pub shadows: String,
    /// Keep the scene's object pose (no per-trial jitter).
    #[arg(long)]
    pub no_jitter: bool,
    /// Planner options, comma-separated key=value: com_sigma=M,
    /// back_reach=M, seat_hand=on|off, settle_fingers=on|off,
    /// touch_fingers=on|off, stage1_steps=N, stage2_steps=N, stage2_fill=N,
    /// hold_mass=KG, hold_touch=M, hold_top=N, hold_expert=W, level_approach=W, query_samples=N, every_type=on|off.
    #[arg(long)]
    pub planner: Option<String>,
    /// Threads for the grasp planner (default: every core). The trial is the
    /// same whatever the number; only its wall time changes.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the trace as JSON lines and a final summary object.
    #[arg(long)]
    pub json: bool,
}

impl Default for RunArgs {
    fn default() -> Self {
        RunArgs {
            scene: "mug1".into(),
            seed: 1,
            strategy: "nbv".into(),
            budget: None,
            alpha: None,
            beta: None,
            grasp_type: "all".into(),
            noise: "on".into(),
            shadows: "off".into(),
            no_jitter: false,
            planner: None,
            threads: None,
            json: false,
        }
    }
}

/// Parses a strategy name (and an optional `P1,P2` budget for random).
pub fn parse_strategy(name: &str, budget: Option<&str>) -> anyhow::Result<Strategy> {
    if budget.is_some() && name != "random" {
        return Err(anyhow!(
            "--budget is the random strategy's view budget; strategy {name:?} takes none"
        ));
    }
    Ok(match name {
        "nbv" => Strategy::Nbv,
        "random" => {
            let budget = match budget {
                None => None,
                Some(b) => {
                    let (a, c) = b
                        .split_once(',')
                        .ok_or_else(|| anyhow!("--budget wants P1,P2, got {b:?}"))?;
                    Some(ViewBudget {
                        phase1: a
                            .trim()
                            .parse()
                            .with_context(|| format!("--budget phase 1 {a:?}"))?,
                        phase2: c
                            .trim()
                            .parse()
                            .with_context(|| format!("--budget phase 2 {c:?}"))?,
                    })
                }
            };
            Strategy::Random { budget }
        }
        "full" => Strategy::Full { views: 7 },
        "single" => Strategy::Single,
        "safety_only" => Strategy::SafetyOnly,
        other => {
            return Err(anyhow!(
                "unknown strategy {other:?}: use nbv, random, full, single or safety_only"
            ));
        }
    })
}

/// Parses `pinch`, `power`, `all` (pinch then power) or a comma-separated
/// order of grasp types (`power,pinch`); an unknown or repeated name is an
/// error.
pub fn parse_types(s: &str) -> anyhow::Result<Vec<GraspType>> {
    if s.trim() == "all" {
        return Ok(GraspType::ALL.to_vec());
    }
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim) {
        let t = GraspType::from_name(name).ok_or_else(|| {
            anyhow!(
                "unknown grasp type {name:?}: use pinch, power, all or an order such as power,pinch"
            )
        })?;
        if out.contains(&t) {
            anyhow::bail!("grasp type {name:?} is given twice in {s:?}");
        }
        out.push(t);
    }
    Ok(out)
}

/// Parses `on`/`off`.
pub fn parse_on_off(flag: &str, s: &str) -> anyhow::Result<bool> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        other => Err(anyhow!("--{flag} wants on or off, got {other:?}")),
    }
}

/// Builds the trial setup the arguments describe.
pub fn setup_from(args: &RunArgs) -> anyhow::Result<TrialSetup> {
    let scene = load_scene(&args.scene).map_err(|e| anyhow!("{e}"))?;
    let mut setup = TrialSetup::new(scene, args.seed);
    let mut cfg = Config {
        strategy: parse_strategy(&args.strategy, args.budget.as_deref())?,
        ..setup.controller
    };
    if let Some(a) = args.alpha {
        cfg.alpha = a;
    }
    if let Some(b) = args.beta {
        cfg.beta = b;
    }
    cfg.validate().map_err(|e| anyhow!("{e}"))?;
    setup.controller = cfg;
    setup.noise = parse_on_off("noise", &args.noise)?;
    setup.shadows = parse_on_off("shadows", &args.shadows)?;
    if args.no_jitter {
        setup.jitter = None;
    }
    if let Some(p) = &args.planner {
        setup.apply_planner_options(p)?;
    }
    setup.threads = args
        .threads
        .unwrap_or_else(|| Threads::available().count())
        .max(1);
    Ok(setup)
}

/// One line describing a trace event.
pub fn describe(e: &TraceEvent) -> String {
    let head = format!("[{:>8.2}s] {:<10}", e.t_us as f64 * 1e-6, e.phase.name());
    let body = match e.event {
        Event::Started { seed } => format!("trial started, seed {seed}"),
        Event::ViewChosen {
            view,
            rule,
            utility,
        } => {
            format!(
                "view {view:>2} chosen by {:<7} utility {utility:.5}",
                rule.as_str()
            )
        }
        Event::Integrated {
            view,
            object_points,
            cloud_points,
            degraded,
        } => format!(
            "view {view:>2} integrated: {object_points} object points, |Γ| = {cloud_points}{}",
            if degraded {
                " (degraded: a store is full)"
            } else {
                ""
            }
        ),
        Event::GraspFound {
            grasp,
            score,
            contacts,
        } => {
            format!(
                "grasp {} found, score {score:.2}, {contacts} contacts; |T| = {}",
                grasp.0, e.trajectories
            )
        }
        Event::NoGrasp => "no grasp on the current cloud".into(),
        Event::Chosen { grasp, p_collision } => {
            format!(
                "phase 1 stopped at |V| = {}; τ* = grasp {} (p_collision {p_collision:.4})",
                e.views, grasp.0
            )
        }
        Event::SafetyStopped { value } => format!("safety exploration stopped (u2 = {value:.5})"),
        Event::Decision {
            grasp,
            p_collision,
            execute,
        } => format!(
            "grasp {}: p_collision {p_collision:.4} → {}",
            grasp.0,
            if execute { "execute" } else { "reject" }
        ),
        Event::Rejected { grasp, rejections } => {
            format!("grasp {} rejected (rejections: {rejections})", grasp.0)
        }
        Event::Fault { device, retry } => {
            format!("{device:?} fault{}", if retry { ", retrying" } else { "" })
        }
        Event::ViewUnreachable { view } => format!("view {view} unreachable, excluded"),
        Event::Executed { grasp } => format!("grasp {} executed", grasp.0),
        Event::Failed { reason } => format!("trial failed: {reason}"),
    };
    format!("{head} {body}")
}

/// The final summary object of `--json`.
pub fn summary_json(r: &TrialReport) -> serde_json::Value {
    let s = &r.summary;
    serde_json::json!({
        "success": r.verdict == "success",
        "verdict": r.verdict,
        "reason": r.reason,
        "phase": s.phase.to_string(),
        "views_phase1": s.views_phase1,
        "views_phase2": s.views_phase2,
        "grasp_views": s.grasp_views,
        "p_collision": s.p_collision,
        "rejections": s.rejections,
        "sim_time_s": r.sim_time.as_secs_f64(),
        "trial_ms": r.trial_ms,
    })
}

/// Runs `gazegrasp run`.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    let setup = setup_from(args)?;
    let models = learn_models(&parse_types(&args.grasp_type)?)?;
    if !args.json {
        outln!(
            "gazegrasp: scene {}, seed {}, strategy {}, α = {}, β = {}",
            setup.scene.name,
            setup.seed,
            setup.controller.strategy.name(),
            setup.controller.alpha,
            setup.controller.beta
        );
    }
    let json = args.json;
    let report = run_trial(&setup, &models, |e| {
        if json {
            if let Ok(s) = serde_json::to_string(e) {
                outln!("{s}");
            }
        } else {
            outln!("{}", describe(e));
        }
    })?;
    if json {
        outln!("{}", summary_json(&report));
    } else {
        if let Some(g) = &report.grasp {
            outln!(
                "grasp: {} contacts on {} links, palm at ({:.3}, {:.3}, {:.3}), score {:.2}",
                g.contacts.len(),
                g.finger_normals.len(),
                g.candidate.world_from_hand.translation.x,
                g.candidate.world_from_hand.translation.y,
                g.candidate.world_from_hand.translation.z,
                g.candidate.score
            );
        }
        let s = &report.summary;
        outln!(
            "result: {} ({}) — views {} + {} (grasp fixed after {}), p_collision {}, rejections {}, {:.1} s simulated, {:.0} ms",
            report.verdict,
            report.reason,
            s.views_phase1,
            s.views_phase2,
            s.grasp_views,
            s.p_collision
                .map_or("none".to_string(), |p| format!("{p:.4}")),
            s.rejections,
            report.sim_time.as_secs_f64(),
            report.trial_ms
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{parse_strategy, parse_types};
    use gazegrasp_core::controller::{Strategy, ViewBudget};
    use gazegrasp_core::grasp::GraspType;

    #[test]
    fn strategies_parse_and_a_budget_goes_with_random_only() {
        assert_eq!(parse_strategy("nbv", None).unwrap(), Strategy::Nbv);
        assert_eq!(
            parse_strategy("safety_only", None).unwrap(),
            Strategy::SafetyOnly
        );
        assert_eq!(parse_strategy("single", None).unwrap(), Strategy::Single);
        assert_eq!(
            parse_strategy("random", Some("3, 2")).unwrap(),
            Strategy::Random {
                budget: Some(ViewBudget {
                    phase1: 3,
                    phase2: 2
                })
            }
        );
        for (name, budget) in [
            ("nbv", Some("3,2")),
            ("safety_only", Some("3,2")),
            ("random", Some("3")),
            ("random", Some("3,x")),
            ("greedy", None),
        ] {
            assert!(parse_strategy(name, budget).is_err(), "{name} {budget:?}");
        }
        // Every strategy's own name parses back to it.
        for s in [
            Strategy::Nbv,
            Strategy::Random { budget: None },
            Strategy::Full { views: 7 },
            Strategy::Single,
            Strategy::SafetyOnly,
        ] {
            assert_eq!(parse_strategy(s.name(), None).unwrap(), s);
        }
    }

    #[test]
    fn shadows_reach_the_trials_camera_only_when_asked_for() {
        use gazegrasp_sim::camera::CARMINE_PROJECTOR_BASELINE_M;
        let setup = |s: &str| {
            super::setup_from(&super::RunArgs {
                shadows: s.into(),
                ..Default::default()
            })
        };
        let off = setup("off").unwrap();
        assert!(!off.shadows);
        assert_eq!(off.camera_config().projector_baseline_m, 0.0);
        let on = setup("on").unwrap();
        assert!(on.shadows);
        assert_eq!(
            on.camera_config().projector_baseline_m,
            CARMINE_PROJECTOR_BASELINE_M
        );
        let err = setup("maybe").unwrap_err().to_string();
        assert!(err.contains("shadows"), "{err}");
    }

    #[test]
    fn grasp_types_parse_in_the_order_given() {
        assert_eq!(parse_types("all").unwrap(), GraspType::ALL.to_vec());
        assert_eq!(parse_types("pinch").unwrap(), vec![GraspType::Pinch]);
        assert_eq!(
            parse_types("power, pinch").unwrap(),
            vec![GraspType::Power, GraspType::Pinch]
        );
        for bad in ["", "grip", "pinch,", "pinch,pinch", "all,power"] {
            assert!(parse_types(bad).is_err(), "{bad:?}");
        }
    }
}
