//! `gazegrasp bench grasp [--json] [--threads N] [--back-reach M] [--settle] [--seat] [--touch-fingers] [--fill N]`: planning
//! time for ≥ 300 ranked candidates on a 20 000-point cloud (an analytic box,
//! curvatures estimated from 1.5 cm neighbourhoods), for each grasp type.
//! Target: under 1 s (release build).

use cpu_time::ProcessTime;
use gazegrasp_core::grasp::{Candidate, GraspType, Plane, Planner, PlannerConfig, synthetic};
use gazegrasp_core::math::Vec3;
use gazegrasp_core::rng::Prng;
use gazegrasp_sim::grasp_plan::{PlannerBuffers, builtin_model};
use gazegrasp_sim::threads::Threads;
use std::time::Instant;

/// One measurement.
#[derive(serde::Serialize, Debug)]
pub struct GraspBench {
    /// Grasp type.
    pub grasp_type: &'static str,
    /// Points in the cloud.
    pub cloud_points: usize,
    /// Ranked candidates returned.
    pub candidates: usize,
    /// Stage-one candidates.
    pub stage1: usize,
    /// Energy evaluations.
    pub evaluations: usize,
    /// Median planning time over the runs (wall clock), ms.
    pub plan_ms: f64,
    /// Median CPU time of the process over the runs, ms (every planning
    /// thread's; what a loaded shared machine disturbs least, and the wall
    /// time times the threads kept busy on an idle one).
    pub cpu_ms: f64,
    /// Threads the plan ran on (`--threads`; the plans are the same whatever
    /// the number).
    pub threads: usize,
    /// Candidates ranked valid (no penetration, table or touch failure), in
    /// the last run.
    pub valid: usize,
    /// Valid candidates of each run, in run order (run r plans with seed r;
    /// the count varies with the seed).
    pub valid_per_run: Vec<usize>,
    /// Of each run's valid candidates, those of the planner's repair tier
    /// (seated, ranked after the rest; `PlannerConfig::repair`).
    pub repaired_per_run: Vec<usize>,
    /// Fastest run, ms.
    pub min_ms: f64,
    /// Runs.
    pub runs: usize,
    /// The planner's statistics of the last run.
    pub stats: gazegrasp_core::grasp::PlanStats,
}

/// The benchmark cloud: a 100 × 60 × 150 mm box on the table, ≈ 20 000 points.
pub fn bench_cloud() -> Vec<gazegrasp_core::surface::SurfacePoint> {
    let mut c = Vec::new();
    let h = Vec3::new(0.05, 0.03, 0.075);
    synthetic::box_surface(Vec3::new(0.0, 0.0, h.z), h, 0.00165, false, |p| c.push(p));
    gazegrasp_sim::grasp_features::estimate_curvatures(&mut c, 0.015);
    c
}

/// The planner options the benchmark can change (all false or 0: the defaults).
#[derive(Clone, Copy, Debug, Default)]
pub struct Options {
    /// `PlannerConfig::back_reach`, m.
    pub back_reach: f32,
    /// `PlannerConfig::settle_fingers`.
    pub settle: bool,
    /// `PlannerConfig::seat_hand`.
    pub seat: bool,
    /// `PlannerConfig::touch_fingers`.
    pub touch_fingers: bool,
    /// Threads for the plan's stages (0 or 1: the calling thread only).
    pub threads: usize,
    /// `PlannerConfig::stage2_fill` (0: the best tenth only).
    pub stage2_fill: usize,
    /// `PlannerConfig::repair` off (it is on by default).
    pub no_repair: bool,
}

/// Measures each grasp type `runs` times, with the default planner but for
/// `opt`.
pub fn measure(runs: usize, opt: Options) -> anyhow::Result<Vec<GraspBench>> {
    let cloud = bench_cloud();
    let planner = Planner::new(PlannerConfig {
        table: Some(Plane {
            normal: Vec3::z(),
            offset: 0.0,
        }),
        back_reach: opt.back_reach,
        settle_fingers: opt.settle,
        seat_hand: opt.seat,
        touch_fingers: opt.touch_fingers,
        stage2_fill: opt.stage2_fill,
        repair: !opt.no_repair,
        ..PlannerConfig::default()
    });
    let threads = Threads::new(opt.threads);
    let mut out = Vec::new();
    for t in GraspType::ALL {
        let m = builtin_model(t).map_err(anyhow::Error::msg)?;
        let mut bufs = PlannerBuffers::new(cloud.len(), planner.cfg.query_samples, 3000);
        let mut times = Vec::new();
        let mut cpu = Vec::new();
        let mut last = None;
        let mut valid_per_run = Vec::new();
        let mut repaired_per_run = Vec::new();
        for r in 0..runs.max(1) {
            let mut ws = bufs.workspace();
            let mut cands = vec![Candidate::ZERO; 300];
            let c0 = ProcessTime::now();
            let t0 = Instant::now();
            let s = planner.plan_forked(
                &m,
                &cloud,
                &mut ws,
                &mut cands,
                &mut Prng::new(r as u64),
                &threads,
            )?;
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            cpu.push(c0.elapsed().as_secs_f64() * 1e3);
            valid_per_run.push(s.valid);
            repaired_per_run.push(cands[..s.candidates].iter().filter(|c| c.repaired).count());
            last = Some(s);
        }
        times.sort_by(f64::total_cmp);
        cpu.sort_by(f64::total_cmp);
        let s = last.unwrap_or_default();
        out.push(GraspBench {
            grasp_type: t.name(),
            cloud_points: cloud.len(),
            candidates: s.candidates,
            stage1: s.stage1,
            evaluations: s.evaluations,
            plan_ms: times[times.len() / 2],
            cpu_ms: cpu[cpu.len() / 2],
            threads: threads.count(),
            valid: s.valid,
            valid_per_run,
            repaired_per_run,
            stats: s,
            min_ms: times[0],
            runs: times.len(),
        });
    }
    Ok(out)
}

/// Prints the benchmark.
pub fn run(runs: usize, json: bool, opt: Options) -> anyhow::Result<()> {
    if !(opt.back_reach >= 0.0 && opt.back_reach.is_finite()) {
        anyhow::bail!(
            "--back-reach must be a finite distance ≥ 0 m, got {}",
            opt.back_reach
        );
    }
    let b = measure(runs, opt)?;
    for r in &b {
        if json {
            outln!("{}", serde_json::to_string(r)?);
        } else {
            outln!(
                "grasp planning ({}): {} points, {} ranked candidates ({} valid; valid per seed {:?}, of them repaired {:?}; {} in stage one, {} evaluations): median {:.1} ms wall, {:.1} ms CPU on {} thread(s), min {:.1} ms wall over {} runs (target < 1000 ms)",
                r.grasp_type,
                r.cloud_points,
                r.candidates,
                r.valid,
                r.valid_per_run,
                r.repaired_per_run,
                r.stage1,
                r.evaluations,
                r.plan_ms,
                r.cpu_ms,
                r.threads,
                r.min_ms,
                r.runs
            );
            let s = &r.stats;
            outln!(
                "  stage two {} and the repair tier's reserve {}: invalid {} (penetration {}, table {}, too few links touching {}; fingers settled on the cloud {}, hands re-seated {}, repaired {}); moves accepted {}, link densities evaluated {}",
                s.stage2,
                s.reserve,
                s.rejected,
                s.rejected_penetration,
                s.rejected_table,
                s.rejected_touch,
                s.settled,
                s.seated,
                s.repaired,
                s.accepted,
                s.link_evaluations
            );
        }
    }
    Ok(())
}
