//! `gazegrasp bench nbv`: the cost of one view-selection decision, and of a
//! whole trial (a benchmark that reports figures; never run by tests).
//!
//! The backend of a trial integrates three views of the mug scene; then one
//! information-gain decision — u2 over Λ_object for every candidate of Ξ
//! (Eq 14) — is timed, and the safety decision (u2 over Λc, Eq 17) and
//! p_collision (Eq 15) for the grasp found on that cloud. OctoMap's ray-cast
//! gain from one view with 19 200 rays takes about 1.7 s on this kind of
//! machine (DOMAIN.md), ≈ 58 s for 34 views; our virtual image has the same
//! 160 × 120 = 19 200 rays.

use std::time::Instant;

use anyhow::{Result, anyhow};
use gazegrasp_core::active::ActiveVision;
use gazegrasp_core::controller::{Backend, MAX_VIEWS, Utility, ViewMask};
use gazegrasp_core::grasp::{GraspType, Planner, PlannerConfig};
use gazegrasp_core::rng::Prng;
use gazegrasp_core::views::ViewSet;
use gazegrasp_firmware::trial::{HostStorage, TrialSetup, learn_models, run_trial};
use gazegrasp_sim::capture::{capture_view, load_scene};

/// Arguments of `gazegrasp bench nbv`.
#[derive(clap::Args, Debug)]
pub struct BenchNbvArgs {
    /// Scene.
    #[arg(long, default_value = "mug1")]
    pub scene: String,
    /// Views integrated before the decision.
    #[arg(long, default_value = "0,5,20", value_delimiter = ',')]
    pub views: Vec<u8>,
    /// Timed repetitions of each decision (the median is reported).
    #[arg(long, default_value_t = 7)]
    pub repeat: usize,
    /// Also time one complete trial (nbv, default configuration).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub trial: bool,
    /// Threads for the trial's grasp planner (default: every core; the
    /// trial is the same whatever the number).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// Median and best wall time of `f`, ms; the median thread CPU time goes to
/// `cpu` (the machine is shared: CPU time is the steadier figure).
fn time_cpu<F: FnMut()>(repeat: usize, cpu: &mut f64, mut f: F) -> (f64, f64) {
    let mut t = Vec::new();
    let mut c = Vec::new();
    for _ in 0..repeat.max(1) {
        let s = Instant::now();
        let sc = cpu_time::ThreadTime::now();
        f();
        c.push(sc.elapsed().as_secs_f64() * 1e3);
        t.push(s.elapsed().as_secs_f64() * 1e3);
    }
    *cpu = median(c);
    let best = t.iter().copied().fold(f64::INFINITY, f64::min);
    (median(t), best)
}

fn time<F: FnMut()>(repeat: usize, f: F) -> (f64, f64) {
    let mut cpu = 0.0;
    time_cpu(repeat, &mut cpu, f)
}

/// Runs `gazegrasp bench nbv`.
pub fn run(a: &BenchNbvArgs) -> Result<()> {
    let scene = load_scene(&a.scene).map_err(|e| anyhow!("{e}"))?;
    let seed = 7;
    let setup = TrialSetup::new(scene.clone(), seed);
    let models = learn_models(&GraspType::ALL)?;
    let mut storage = HostStorage::new(&setup.capacities, 640 * 480);
    let views = ViewSet::standard();
    let mut backend = ActiveVision::new(
        setup.active,
        views,
        &models,
        Planner::new(PlannerConfig::default()),
        storage.lend(),
    )
    .map_err(|e| anyhow!("backend: {e}"))?;
    let mut rng = Prng::new(seed);
    let mut visited = ViewMask::EMPTY;
    for &v in &a.views {
        let f = capture_view(&scene, v as usize, seed, true).map_err(|e| anyhow!("{e}"))?;
        let frame = f.frame().map_err(|e| anyhow!("{e}"))?;
        backend
            .integrate(v, &frame, &mut rng)
            .map_err(|e| anyhow!("integrating view {v}: {e}"))?;
        visited.insert(v);
    }
    let all = ViewMask::first(backend.view_count());
    // Frames integrated without a plan leave Γ's features for their next
    // reader; compute them here so the decision timed below is the decision.
    if !backend.refresh_surface() {
        return Err(anyhow!("surface features of Γ could not be computed"));
    }
    if log::log_enabled!(log::Level::Debug) {
        let pts = backend.surface();
        let far: Vec<_> = pts
            .iter()
            .filter(|p| p.p.x.abs() > 0.08 || p.p.y.abs() > 0.08)
            .collect();
        log::debug!("Γ {} points, {} beyond 8 cm", pts.len(), far.len());
        for p in far.iter().take(40) {
            log::debug!("  stray {:.3} {:.3} {:.4}", p.p.x, p.p.y, p.p.z);
        }
    }
    if log::log_enabled!(log::Level::Debug) {
        let mut one = ViewMask::EMPTY;
        one.insert(1);
        let mut u1 = [f32::NAN; MAX_VIEWS];
        let (m1, _) = time(a.repeat, || {
            let _ = backend.utilities(Utility::ObjectGain, one, visited, &mut u1);
        });
        log::debug!("one-candidate decision (block fill + one pass): {m1:.1} ms");
    }
    let mut u = [f32::NAN; MAX_VIEWS];
    let mut err = None;
    let mut gain_cpu = f64::NAN;
    let (gain_med, gain_best) = time_cpu(a.repeat, &mut gain_cpu, || {
        if let Err(e) = backend.utilities(Utility::ObjectGain, all, visited, &mut u) {
            err = Some(e);
        }
    });
    if let Some(e) = err {
        return Err(anyhow!("object gain: {e}"));
    }
    let best_view = (0..backend.view_count())
        .max_by(|&i, &j| u[i].total_cmp(&u[j]))
        .unwrap_or(0);
    let grasp = backend
        .find_grasp(&mut rng)
        .map_err(|e| anyhow!("planning: {e}"))?;
    let (mut safety, mut pcoll) = (None, None);
    if let Some(g) = grasp {
        let mut us = [f32::NAN; MAX_VIEWS];
        safety = Some(time(a.repeat, || {
            let _ = backend.utilities(Utility::SafetyGain(g.id), all, visited, &mut us);
        }));
        let mut p = f32::NAN;
        let t = time(a.repeat, || {
            p = backend.p_collision(g.id).unwrap_or(f32::NAN);
        });
        pcoll = Some((t, p));
    }
    let threads = a
        .threads
        .unwrap_or_else(|| gazegrasp_sim::threads::Threads::available().count())
        .max(1);
    let trial_ms = if a.trial {
        let mut setup = TrialSetup::new(scene, seed);
        setup.threads = threads;
        let c = cpu_time::ProcessTime::now();
        let r = run_trial(&setup, &models, |_| {})?;
        let cpu = c.elapsed().as_secs_f64() * 1e3;
        Some((
            r.trial_ms,
            r.summary.views_phase1 + r.summary.views_phase2,
            cpu,
        ))
    } else {
        None
    };
    if a.json {
        let j = serde_json::json!({
            "scene": a.scene,
            "views_integrated": a.views,
            "candidates": backend.view_count(),
            "rays_per_view": 160 * 120,
            "decision_ms": gain_med,
            "decision_best_ms": gain_best,
            "decision_cpu_ms": gain_cpu,
            "best_view": best_view,
            "best_u2": u[best_view],
            "safety_decision_ms": safety.map(|s| s.0),
            "p_collision_ms": pcoll.map(|p| p.0.0),
            "p_collision": pcoll.map(|p| p.1),
            "trial_ms": trial_ms.map(|t| t.0),
            "trial_views": trial_ms.map(|t| t.1),
            "trial_cpu_ms": trial_ms.map(|t| t.2),
            "trial_threads": threads,
            "octomap_decision_ms": 58_000.0,
        });
        outln!("{j}");
    } else {
        outln!(
            "scene {}, views {:?} integrated, {} candidates, 160×120 rays each",
            a.scene,
            a.views,
            backend.view_count()
        );
        outln!(
            "information-gain decision (Eq 14): median {gain_med:.1} ms, best {gain_best:.1} ms, CPU {gain_cpu:.1} ms (OctoMap ray casting: ≈ 58 000 ms)"
        );
        outln!("  best view {best_view}, u2 = {:.5}", u[best_view]);
        match (safety, pcoll) {
            (Some(s), Some((t, p))) => {
                outln!(
                    "safety decision (Eq 17): median {:.1} ms, best {:.1} ms",
                    s.0,
                    s.1
                );
                outln!("p_collision (Eq 15): median {:.1} ms, p = {p:.4}", t.0);
            }
            _ => outln!("no grasp on this cloud: safety decision not timed"),
        }
        if let Some((t, n, c)) = trial_ms {
            outln!(
                "complete trial (nbv, simulator included): {t:.0} ms wall, {c:.0} ms CPU on {threads} thread(s), {n} views"
            );
        }
    }
    Ok(())
}
