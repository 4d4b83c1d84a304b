//! `gazegrasp grasp --scene NAME|FILE --views K1,K2,… [--type pinch|power|all]
//! [--seed S] [--json] [--out GRASP.json]`: builds Γ from the views of the
//! simulated Carmine, plans grasps (the paper's findGrasp(Γ, G)), and judges the
//! best on the true geometry.

use anyhow::{Context, anyhow};
use gazegrasp_sim::grasp_plan::{judge_plan, judge_ranked, object_cloud, plan, scene_planner};
use gazegrasp_sim::threads::Threads;
use std::time::Instant;

/// Arguments of `gazegrasp grasp`.
#[derive(clap::Args, Debug)]
pub struct GraspArgs {
    /// Built-in scene name (one of the 14 objects) or a scene file (*.toml).
    #[arg(long)]
    pub scene: String,
    /// Views of Ξ to build Γ from, comma-separated indices (0..33), or `all`.
    #[arg(long, default_value = "0")]
    pub views: String,
    /// Grasp types: pinch, power, all or a comma-separated list (each is
    /// planned; the candidates are ranked together by score).
    #[arg(long = "type", default_value = "all")]
    pub grasp_type: String,
    /// Seed of the camera noise and the planner.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Ranked candidates kept per grasp type.
    #[arg(long, default_value_t = 300)]
    pub candidates: usize,
    /// Threads for the planner (default: every core; the plan is the same).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
    /// Judge every ranked candidate on the true geometry, not only the chosen
    /// one: how many would lift, and the rank of the first that does.
    #[arg(long)]
    pub judge_all: bool,
    /// With the judge on every candidate (implies `--judge-all`), write one
    /// CSV row per ranked candidate: rank, type, score, repair tier, the hold
    /// test's capacity on Γ (kg), the judge's verdict, how many links touch
    /// after its closure, which (space-separated names), which links the
    /// hold test takes contacts on on Γ, and the judge's reason.
    #[arg(long, value_name = "FILE.csv")]
    pub ranked_csv: Option<std::path::PathBuf>,
    /// Write the chosen grasp (pose, configuration, contacts, τ, F_τ) as JSON.
    #[arg(long, value_name = "GRASP.json")]
    pub out: Option<std::path::PathBuf>,
    /// Planner options, as `run`'s `--planner` (`hold_mass=0.3,…`; not
    /// `every_type` or `hold_verdict`, which are the controller's).
    #[arg(long, value_name = "K=V,…")]
    pub planner: Option<String>,
}

fn parse_views(s: &str) -> anyhow::Result<Vec<usize>> {
    if s == "all" {
        return Ok((0..34).collect());
    }
    s.split(',')
        .filter(|x| !x.trim().is_empty())
        .map(|x| {
            x.trim()
                .parse::<usize>()
                .with_context(|| format!("bad view index {x:?}"))
        })
        .collect()
}

/// The rows of `--ranked-csv`, with their header.
fn ranked_csv(
    ranked: &[(
        gazegrasp_core::grasp::GraspType,
        gazegrasp_core::grasp::Candidate,
    )],
    judged: &gazegrasp_sim::grasp_plan::RankedVerdicts,
) -> String {
    let mut s = String::from(
        "rank,type,score,repaired,hold_capacity_kg,verdict,links,judge_links,hold_links,reason\n",
    );
    let names = |ls: &[gazegrasp_core::hand::LinkId]| {
        ls.iter().map(|l| l.name()).collect::<Vec<_>>().join(" ")
    };
    for (i, ((t, c), (v, d))) in ranked
        .iter()
        .zip(judged.verdicts.iter().zip(&judged.details))
        .enumerate()
    {
        s += &format!(
            "{i},{},{},{},{},{v},{},{},{},\"{}\"\n",
            t.name(),
            c.score,
            u8::from(c.repaired),
            d.hold_capacity,
            d.links,
            names(&d.judge_links),
            names(&d.hold_links),
            d.reason.replace('"', "\"\"")
        );
    }
    s
}

/// Runs the command.
pub fn run(args: &GraspArgs) -> anyhow::Result<()> {
    let types = super::run::parse_types(&args.grasp_type)?;
    let views = parse_views(&args.views)?;
    let scene = gazegrasp_sim::capture::load_scene(&args.scene).map_err(|e| anyhow!("{e}"))?;
    let t0 = Instant::now();
    let cloud = object_cloud(&scene, &views, args.seed, 0.003).map_err(anyhow::Error::msg)?;
    let cloud_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut planner = scene_planner(&scene);
    if let Some(list) = &args.planner {
        let mut setup = gazegrasp_firmware::trial::TrialSetup::new(scene.clone(), args.seed);
        let every_type = setup.active.every_grasp_type;
        let hold_verdict = setup.controller.hold_verdict;
        setup.apply_planner_options(list)?;
        if setup.active.every_grasp_type != every_type {
            anyhow::bail!("every_type is a controller option; `grasp` plans the types of --type");
        }
        if setup.controller.hold_verdict != hold_verdict {
            anyhow::bail!("hold_verdict is a controller option; `grasp` runs no controller");
        }
        planner.cfg = gazegrasp_core::grasp::PlannerConfig {
            table: planner.cfg.table,
            ..setup.planner
        };
    }
    let t1 = Instant::now();
    let threads = args.threads.map_or_else(Threads::available, Threads::new);
    let run = plan(
        &planner,
        &cloud,
        &types,
        args.candidates.max(1),
        args.seed,
        &threads,
    )
    .map_err(anyhow::Error::msg)?;
    let plan_ms = t1.elapsed().as_secs_f64() * 1e3;
    let judgement = run.chosen.as_ref().and_then(|(_, p)| judge_plan(&scene, p));
    let (verdict, reason) = match (&run.chosen, &judgement) {
        (None, _) => (
            "no_grasp".to_string(),
            "the planner found no grasp".to_string(),
        ),
        (Some(_), Some(j)) => (j.verdict.name().to_string(), j.reason.clone()),
        (Some(_), None) => (
            "no_grasp".to_string(),
            "the scene has no object to judge".to_string(),
        ),
    };
    let score = run.chosen.as_ref().map(|(_, p)| p.candidate.score);
    let ranked = if args.judge_all || args.ranked_csv.is_some() {
        Some(judge_ranked(&planner, &scene, &cloud, &run.ranked).map_err(anyhow::Error::msg)?)
    } else {
        None
    };
    // The repair tier's candidates (ranked last, never chosen) and how many
    // of them the judge lifts.
    let repaired = run.ranked.iter().filter(|(_, c)| c.repaired).count();
    let repaired_lift = ranked.as_ref().map(|r| {
        run.ranked
            .iter()
            .zip(&r.verdicts)
            .filter(|((_, c), v)| c.repaired && **v == "success")
            .count()
    });
    if !args.json {
        outln!(
            "scene {} views {:?}: Γ has {} points ({:.0} ms)",
            scene.name,
            views,
            cloud.len(),
            cloud_ms
        );
        for (t, s) in &run.stats {
            outln!(
                "  {}: {} ranked candidates (stage one {}, stage two {}, rejected {}: penetration {}, table {}, too few links touching {})",
                t.name(),
                s.candidates,
                s.stage1,
                s.stage2,
                s.rejected,
                s.rejected_penetration,
                s.rejected_table,
                s.rejected_touch
            );
        }
        outln!(
            "  planning {:.0} ms, {} candidates in all ({} of the repair tier, ranked last)",
            plan_ms,
            run.ranked.len(),
            repaired
        );
        let top: Vec<String> = run
            .ranked
            .iter()
            .take(5)
            .map(|(t, c)| format!("{}:{:.2}", t.name(), c.score))
            .collect();
        outln!("  top scores: {}", top.join(" "));
        if let Some((t, p)) = &run.chosen {
            let tr = p.candidate.world_from_hand.translation.vector;
            outln!(
                "  chosen: {} grasp, hand at ({:.3}, {:.3}, {:.3}), {} contacts:",
                t.name(),
                tr.x,
                tr.y,
                tr.z,
                p.contacts.len()
            );
            let mut per: Vec<(String, usize, f32)> = Vec::new();
            for c in &p.contacts {
                match per.iter_mut().find(|x| x.0 == c.link.name()) {
                    Some(e) => {
                        e.1 += 1;
                        e.2 += c.weight;
                    }
                    None => per.push((c.link.name().to_string(), 1, c.weight)),
                }
            }
            for (l, n, w) in &per {
                outln!("    {l:<16} {n:3} points, weight {w:.3}");
            }
        }
        outln!("  judge: {verdict}: {reason}");
        if let Some(r) = &ranked {
            let n = r.verdicts.len();
            outln!(
                "  every candidate judged: {} of {} lift ({:.0} %), {} slip, {} collision, {} no contact; first that lifts at rank {}; {} of the best 10 lift",
                r.count("success"),
                n,
                100.0 * r.count("success") as f64 / n.max(1) as f64,
                r.count("slip"),
                r.count("collision"),
                r.count("no_contact"),
                r.first_success()
                    .map_or_else(|| "none".to_string(), |i| i.to_string()),
                r.success_in_top(10)
            );
            outln!(
                "  of them valid as annealed: {} of {} lift; repaired: {} of {}",
                r.count("success") - repaired_lift.unwrap_or(0),
                n - repaired,
                repaired_lift.unwrap_or(0),
                repaired
            );
            let (agree, reached) = r.links_agree();
            outln!(
                "  links touching: the hold test's on Γ are the judge's on {} of the {} that reach the object",
                agree,
                reached
            );
        }
    }
    if let (Some(path), Some(r)) = (&args.ranked_csv, &ranked) {
        std::fs::write(path, ranked_csv(&run.ranked, r))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let (Some(path), Some((t, p))) = (&args.out, &run.chosen) {
        let doc = serde_json::json!({
            "scene": scene.name,
            "views": views,
            "grasp_type": t.name(),
            "candidate": p.candidate,
            "contacts": p.contacts.as_slice(),
            "finger_normals": p.finger_normals.as_slice(),
            "trajectory": p.trajectory.waypoints(),
            "closure_start": p.trajectory.closure_start(),
            "verdict": verdict,
            "reason": reason,
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if args.json {
        let mut summary = serde_json::json!({
            "scene": scene.name,
            "views": views,
            "cloud_points": cloud.len(),
            "candidates": run.ranked.len(),
            "repaired": repaired,
            "plan_ms": plan_ms,
            "cloud_ms": cloud_ms,
            "score": score,
            "grasp_type": run.chosen.as_ref().map(|(t, _)| t.name()),
            "contacts": run.chosen.as_ref().map(|(_, p)| p.contacts.len()),
            "verdict": verdict,
            "reason": reason,
        });
        if let (Some(r), Some(m)) = (&ranked, summary.as_object_mut()) {
            let (agree, reached) = r.links_agree();
            m.insert(
                "judged".into(),
                serde_json::json!({
                    "success": r.count("success"),
                    "slip": r.count("slip"),
                    "collision": r.count("collision"),
                    "no_contact": r.count("no_contact"),
                    "first_success_rank": r.first_success(),
                    "top10_success": r.success_in_top(10),
                    "repaired_success": repaired_lift,
                    "reached": reached,
                    "links_agree": agree,
                }),
            );
        }
        outln!("{summary}");
    }
    Ok(())
}
