//! `gazegrasp eval`: every object × trial × strategy (× α, β) on the
//! simulator, in parallel, written as `trials.csv`, `table1.md` (the paper's
//! Table I), `success.svg` (its Fig. 8) and `summary.json`; with several α or
//! β values also `calibration.md`/`calibration.json` and one sub-directory of
//! outputs per setting; with `--seeds`, one such set per base seed in
//! `seed-S/` and the pooled figures in `seeds.md`/`seeds.json`. The harness
//! (seeds, plan order, reports) is [`gazegrasp_firmware::eval`].

use std::collections::HashMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use gazegrasp_core::controller::{Config, Strategy, ViewBudget};
use gazegrasp_firmware::eval::{
    EvalStrategy, SeedRun, Thresholds, TrialOutcome, TrialRecord, TrialSpec, calibration_json,
    calibration_md, pooled_gap, records_of, run_plan, seeds_json, seeds_md, success_svg, summarise,
    summary_json, table1_md, trials_csv,
};
use gazegrasp_firmware::trial::{
    CameraMode, FirstView, Model, TrialSetup, learn_models, run_trial, run_trial_from,
    run_trial_keeping_first_view,
};
use gazegrasp_sim::capture::load_scene;
use gazegrasp_sim::objects::BUILTIN_OBJECTS;
use gazegrasp_sim::scene::Scene;
use gazegrasp_sim::scene_file::load_scene_file;
use indicatif::{ProgressBar, ProgressStyle};

/// Arguments of `gazegrasp eval`.
#[derive(Args, Debug, Clone)]
pub struct EvalArgs {
    /// `all` (the 14 built-in objects), or a comma-separated list of built-in
    /// names and scene files. Default: all, unless --scene-dir is given.
    #[arg(long)]
    pub objects: Option<String>,
    /// Also evaluate every scene file (*.toml) in this folder; a malformed one
    /// is reported and skipped.
    #[arg(long)]
    pub scene_dir: Option<PathBuf>,
    /// Trials per object (each with its own object pose).
    #[arg(long, default_value_t = 4)]
    pub trials: u32,
    /// Comma-separated strategies: nbv, random, full, single, safety_only
    /// (the ablation of the contact phase: uniform phase-1 views, nbv's
    /// safety phase).
    #[arg(long, default_value = "nbv,random")]
    pub strategies: String,
    /// Base seed: a trial's seed is derived from (seed, object, trial).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Base seeds, e.g. `1-5`, `1,2,7` or `4`: the evaluation of each goes
    /// to DIR/seed-S/ (its files as with `--seed S`, but summary.json's
    /// elapsed_s counts that seed's trials only), and DIR/seeds.md and
    /// DIR/seeds.json give each seed's figures and the pooled ones (nbv's
    /// gap over random with its spread, and the paired counts), rewritten
    /// as each seed ends. DIR/skipped.txt lists skipped scene files once.
    /// One α/β setting only.
    #[arg(long, conflicts_with = "seed")]
    pub seeds: Option<String>,
    /// Worker threads (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Comma-separated α values (execute when p_collision < α).
    #[arg(long)]
    pub alpha: Option<String>,
    /// Comma-separated β values (stop safety exploration when u2 ≤ β).
    #[arg(long)]
    pub beta: Option<String>,
    /// Simulated camera: vga (640×480, the paper's) or qvga (decimated 320×240).
    #[arg(long, default_value = "vga")]
    pub camera: String,
    /// The Carmine's projector shadows on or off in every trial (as `run
    /// --shadows`). Rows are paired with `compare` as the same trials
    /// whatever the setting, like `--planner`'s.
    #[arg(long, default_value = "off")]
    pub shadows: String,
    /// Fastest configuration, for smoke tests: qvga camera, a 5 mm map, a
    /// smaller grasp planner (fewer candidates and annealing steps), at most
    /// 3 views in phase 1 and 2 per safety phase. Not the method's settings:
    /// do not report its figures.
    #[arg(long)]
    pub quick: bool,
    /// Planner options for every trial, comma-separated key=value (as
    /// `run --planner`), e.g. com_sigma=0 or seat_hand=on.
    #[arg(long)]
    pub planner: Option<String>,
    /// Grasp types every trial plans with, in order (as `run --type`):
    /// pinch, power, all (pinch then power) or e.g. power,pinch.
    #[arg(long = "type", default_value = "all")]
    pub grasp_type: String,
    /// Output directory. DIR/settings.json records what the run was made
    /// with (objects, trials, strategies, seeds, α, β, camera, noise,
    /// shadows, quick, planner options, grasp types, the setup's `rig_id`).
    #[arg(long)]
    pub out: PathBuf,
}

/// A scene to evaluate and its name in the reports.
struct Named {
    name: String,
    scene: Scene,
}

fn parse_list<T: std::str::FromStr>(flag: &str, s: &str) -> Result<Vec<T>>
where
    T::Err: std::fmt::Display,
{
    s.split(',')
        .map(|x| x.trim())
        .filter(|x| !x.is_empty())
        .map(|x| x.parse::<T>().map_err(|e| anyhow!("--{flag} {x:?}: {e}")))
        .collect()
}

/// Parses `1-5`, `1,2,7` or a mix (`1-3,9`): ascending ranges, no repeats.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    let mut out: Vec<u64> = Vec::new();
    for part in s.split(',').map(str::trim).filter(|x| !x.is_empty()) {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let lo: u64 = lo.parse().map_err(|e| anyhow!("--seeds {part:?}: {e}"))?;
        let hi: u64 = hi.parse().map_err(|e| anyhow!("--seeds {part:?}: {e}"))?;
        if hi < lo {
            bail!("--seeds {part:?}: the range runs backwards");
        }
        if hi - lo >= 1000 {
            bail!("--seeds {part:?}: more than 1000 seeds");
        }
        for x in lo..=hi {
            if out.contains(&x) {
                bail!("--seeds: seed {x} is given twice");
            }
            out.push(x);
        }
    }
    if out.is_empty() {
        bail!("--seeds is empty");
    }
    if out.len() > 1000 {
        bail!("--seeds: more than 1000 seeds");
    }
    Ok(out)
}

/// Parses `nbv,random,…`.
pub fn parse_strategies(s: &str) -> Result<Vec<EvalStrategy>> {
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim).filter(|x| !x.is_empty()) {
        let st = EvalStrategy::parse(name).ok_or_else(|| {
            anyhow!("unknown strategy {name:?}: use nbv, random, full, single or safety_only")
        })?;
        if !out.contains(&st) {
            out.push(st);
        }
    }
    if out.is_empty() {
        bail!("--strategies is empty");
    }
    Ok(out)
}

/// Scene files that could not be used: (path, why).
type Skipped = Vec<(PathBuf, String)>;

/// Every scene file (*.toml) in `dir`, by file name; the malformed ones come
/// back as (path, error).
fn scenes_in_dir(dir: &Path) -> Result<(Vec<Named>, Skipped)> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading --scene-dir {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
        })
        .collect();
    paths.sort();
    let mut ok = Vec::new();
    let mut bad = Vec::new();
    for p in paths {
        let name = p
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("scene")
            .to_string();
        match load_scene_file(&p) {
            Ok(scene) if scene.objects.is_empty() => {
                bad.push((p, "the scene has no object".to_string()));
            }
            Ok(scene) => ok.push(Named { name, scene }),
            Err(e) => bad.push((p, e.to_string())),
        }
    }
    Ok((ok, bad))
}

fn strategy_of(spec: &TrialSpec) -> Strategy {
    match spec.strategy {
        EvalStrategy::Nbv => Strategy::Nbv,
        EvalStrategy::Random => Strategy::Random {
            budget: spec
                .budget
                .map(|(phase1, phase2)| ViewBudget { phase1, phase2 }),
        },
        EvalStrategy::Full => Strategy::Full { views: 7 },
        EvalStrategy::Single => Strategy::Single,
        EvalStrategy::SafetyOnly => Strategy::SafetyOnly,
    }
}

/// The quick profile: see `--quick`.
fn make_quick(setup: &mut TrialSetup) {
    setup.camera = CameraMode::Qvga;
    setup.active.resolution = 0.005;
    setup.active.gain_cell_voxels = 1;
    setup.capacities.candidates = 40;
    setup.capacities.stage1 = 400;
    setup.planner.query_samples = 2048;
    setup.planner.stage1_steps = 12;
    setup.planner.stage2_steps = 12;
    setup.controller.max_views = 3;
    setup.controller.max_safety_views = 2;
}

/// The first views of the nbv trials kept for the random trials of the same
/// object, trial and (α, β) ([`FirstView`]).
type FirstViews = Mutex<HashMap<(String, u32, u32, u32), FirstView>>;

/// Runs one planned trial; errors become a row with verdict `error`. With
/// `firsts`, an nbv trial leaves its first view there and the random trial
/// of the same object, trial and (α, β) takes it and goes on from it rather
/// than repeat it (the same trial but for `trial_ms`, which then counts from
/// the shared first view on).
fn run_one(
    spec: &TrialSpec,
    scene: &Scene,
    models: &[Model],
    base: &TrialSetup,
    firsts: Option<&FirstViews>,
) -> TrialOutcome {
    let mut setup = base.clone();
    setup.scene = scene.clone();
    setup.seed = spec.seed;
    setup.controller = Config {
        strategy: strategy_of(spec),
        alpha: spec.thresholds.alpha,
        beta: spec.thresholds.beta,
        ..base.controller
    };
    let wall = Instant::now();
    let key = (
        spec.object.clone(),
        spec.trial,
        spec.thresholds.alpha.to_bits(),
        spec.thresholds.beta.to_bits(),
    );
    let result = match (firsts, spec.strategy) {
        (Some(f), EvalStrategy::Nbv) => {
            run_trial_keeping_first_view(&setup, models).map(|(report, first)| {
                if let (Some(first), Ok(mut map)) = (first, f.lock()) {
                    map.insert(key, first);
                }
                report
            })
        }
        (Some(f), EvalStrategy::Random) => {
            let first = f.lock().ok().and_then(|mut map| map.remove(&key));
            run_trial_from(&setup, models, first.as_ref()).map(|(report, _)| report)
        }
        _ => run_trial(&setup, models, |_| {}),
    };
    match result {
        Ok(r) => TrialOutcome {
            success: r.verdict == "success",
            views_phase1: r.summary.views_phase1,
            views_phase2: r.summary.views_phase2,
            grasp_views: r.summary.grasp_views,
            p_collision: r.summary.p_collision.unwrap_or(f32::NAN),
            rejections: r.summary.rejections,
            verdict: r.verdict,
            reason: r.reason,
            sim_s: r.sim_time.as_secs_f64(),
            trial_ms: r.trial_ms,
        },
        Err(e) => TrialOutcome::error(format!("{e:#}"), wall.elapsed().as_secs_f64() * 1e3),
    }
}

fn write(dir: &Path, name: &str, text: &str) -> Result<()> {
    let p = dir.join(name);
    std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
}

/// Writes trials.csv, table1.md, success.svg and summary.json of `records`.
fn write_reports(
    dir: &Path,
    records: &[TrialRecord],
    strategies: &[EvalStrategy],
    elapsed_s: f64,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write(dir, "trials.csv", &trials_csv(records, true))?;
    write(dir, "table1.md", &table1_md(records, strategies))?;
    let svg = success_svg(records, strategies).map_err(|e| anyhow!("success.svg: {e}"))?;
    write(dir, "success.svg", &svg)?;
    let js = serde_json::to_string_pretty(&summary_json(records, strategies, elapsed_s))?;
    write(dir, "summary.json", &(js + "\n"))
}

/// What one base seed's evaluation runs and where it writes.
struct SeedPlan<'a> {
    dir: &'a Path,
    seed: u64,
    names: &'a [String],
    scenes: &'a [Named],
    trials: u32,
    strategies: &'a [EvalStrategy],
    thresholds: &'a [Thresholds],
    jobs: usize,
    models: &'a [Model],
    base: &'a TrialSetup,
    /// Prefix of the progress bar's message.
    label: String,
}

/// Runs one base seed's plan and writes its outputs into `plan.dir`:
/// progress.csv as trials finish, then trials.csv and the reports (with
/// several α/β settings, calibration.md/.json and one sub-directory each).
/// `summary.json`'s `elapsed_s` counts from `started`.
fn run_seed(plan: &SeedPlan<'_>, bar: &ProgressBar, started: Instant) -> Result<Vec<TrialRecord>> {
    let dir = plan.dir;
    // Rows are also appended to DIR/progress.csv as trials finish (in
    // completion order, which depends on the threads), so a run that is
    // stopped early still leaves its data; trials.csv is written in plan
    // order at the end.
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let progress_path = dir.join("progress.csv");
    let progress_file = std::sync::Mutex::new(
        std::fs::File::create(&progress_path)
            .with_context(|| format!("creating {}", progress_path.display()))?,
    );
    if let Ok(mut f) = progress_file.lock() {
        let head = trials_csv(&[], true);
        let _ = f.write_all(head.as_bytes());
    }
    // Random goes on from nbv's first view when both run (nbv runs first
    // in each object and trial: `run_plan`).
    let firsts: Option<FirstViews> = (plan.strategies.contains(&EvalStrategy::Nbv)
        && plan.strategies.contains(&EvalStrategy::Random))
    .then(|| Mutex::new(HashMap::new()));
    let records = run_plan(
        plan.names,
        plan.trials,
        plan.strategies,
        plan.thresholds,
        plan.seed,
        plan.jobs,
        |spec| {
            let scene = plan
                .scenes
                .iter()
                .find(|s| s.name == spec.object)
                .map(|s| &s.scene);
            match scene {
                Some(scene) => run_one(spec, scene, plan.models, plan.base, firsts.as_ref()),
                None => TrialOutcome::error("unknown object".into(), 0.0),
            }
        },
        |r| {
            bar.set_message(format!(
                "{}{} #{} {}: {}",
                plan.label,
                r.spec.object,
                r.spec.trial,
                r.spec.strategy.name(),
                r.outcome.verdict
            ));
            bar.inc(1);
            let line = trials_csv(std::slice::from_ref(r), true);
            if let Ok(mut f) = progress_file.lock() {
                let _ = f.write_all(line.lines().nth(1).unwrap_or_default().as_bytes());
                let _ = f.write_all(b"\n");
                let _ = f.flush();
            }
        },
    );
    let elapsed_s = started.elapsed().as_secs_f64();
    if plan.thresholds.len() == 1 {
        write_reports(dir, &records, plan.strategies, elapsed_s)?;
    } else {
        write(dir, "trials.csv", &trials_csv(&records, true))?;
        write(
            dir,
            "calibration.md",
            &calibration_md(&records, plan.thresholds, plan.strategies),
        )?;
        let cj = serde_json::to_string_pretty(&calibration_json(
            &records,
            plan.thresholds,
            plan.strategies,
        ))?;
        write(dir, "calibration.json", &(cj + "\n"))?;
        for t in plan.thresholds {
            write_reports(
                &dir.join(t.label()),
                &records_of(&records, *t),
                plan.strategies,
                elapsed_s,
            )?;
        }
    }
    Ok(records)
}

/// Runs `gazegrasp eval`.
pub fn run(a: &EvalArgs) -> Result<()> {
    let wall = Instant::now();
    let strategies = parse_strategies(&a.strategies)?;
    if a.trials == 0 {
        bail!("--trials must be at least 1");
    }
    let defaults = Config::default();
    let alphas: Vec<f32> = match &a.alpha {
        Some(s) => parse_list("alpha", s)?,
        None => vec![defaults.alpha],
    };
    let betas: Vec<f32> = match &a.beta {
        Some(s) => parse_list("beta", s)?,
        None => vec![defaults.beta],
    };
    let mut thresholds = Vec::new();
    for &alpha in &alphas {
        for &beta in &betas {
            let c = Config {
                alpha,
                beta,
                ..defaults
            };
            c.validate()
                .map_err(|e| anyhow!("α = {alpha}, β = {beta}: {e}"))?;
            thresholds.push(Thresholds { alpha, beta });
        }
    }
    if thresholds.is_empty() {
        bail!("no α/β setting to run");
    }

    let seeds = match &a.seeds {
        Some(list) => parse_seeds(list)?,
        None => vec![a.seed],
    };
    // With --seeds (even one seed) the outputs go to DIR/seed-S/ and the
    // pooled figures to DIR/seeds.md: the layout follows the flag.
    let seeds_layout = a.seeds.is_some();
    if seeds_layout && thresholds.len() > 1 {
        bail!("--seeds takes one α/β setting: sweep α and β on one seed at a time");
    }

    // The scenes.
    let mut scenes: Vec<Named> = Vec::new();
    let objects = match (&a.objects, &a.scene_dir) {
        (Some(o), _) => Some(o.as_str()),
        (None, None) => Some("all"),
        (None, Some(_)) => None,
    };
    if let Some(list) = objects {
        if list.trim() == "all" {
            for o in &BUILTIN_OBJECTS {
                let scene = load_scene(o.name).map_err(|e| anyhow!("{e}"))?;
                scenes.push(Named {
                    name: o.name.to_string(),
                    scene,
                });
            }
        } else {
            for name in list.split(',').map(str::trim).filter(|x| !x.is_empty()) {
                let scene = load_scene(name).map_err(|e| anyhow!("{e}"))?;
                let name = Path::new(name)
                    .file_stem()
                    .and_then(|s| s.to_str())
                    .unwrap_or(name)
                    .to_string();
                scenes.push(Named { name, scene });
            }
        }
    }
    let mut skipped = Vec::new();
    if let Some(dir) = &a.scene_dir {
        let (ok, bad) = scenes_in_dir(dir)?;
        for (p, e) in &bad {
            eprintln!("skipping scene {}: {e}", p.display());
        }
        skipped = bad;
        scenes.extend(ok);
    }
    for (i, s) in scenes.iter().enumerate() {
        if scenes[..i].iter().any(|t| t.name == s.name) {
            bail!("two scenes are named {:?}", s.name);
        }
    }
    if scenes.is_empty() {
        bail!("no scene to evaluate");
    }
    let names: Vec<String> = scenes.iter().map(|s| s.name.clone()).collect();

    // The trial configuration shared by every trial.
    let mut base = TrialSetup::new(scenes[0].scene.clone(), 0);
    base.camera = match a.camera.as_str() {
        "vga" => CameraMode::Vga,
        "qvga" => CameraMode::Qvga,
        other => bail!("--camera wants vga or qvga, got {other:?}"),
    };
    base.shadows = crate::cmd::run::parse_on_off("shadows", &a.shadows)?;
    if a.quick {
        make_quick(&mut base);
    }
    if let Some(p) = &a.planner {
        base.apply_planner_options(p)?;
    }
    let models = learn_models(&crate::cmd::run::parse_types(&a.grasp_type)?)?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = a.jobs.unwrap_or(cores).max(1);
    // Cores the trials leave idle go to each trial's planner (the results
    // are the same whatever the split).
    base.threads = (cores / jobs).max(1);

    let per_seed = thresholds.len() * scenes.len() * a.trials as usize * strategies.len();
    let total = per_seed * seeds.len();
    eprintln!(
        "gazegrasp eval: {} objects × {} trials × {} strategies × {} α/β settings{} = {total} trials on {jobs} threads",
        scenes.len(),
        a.trials,
        strategies.len(),
        thresholds.len(),
        if seeds_layout {
            format!(" × {} seed(s)", seeds.len())
        } else {
            String::new()
        }
    );
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    // What the run was made with, so that its directory says so itself.
    // f32 thresholds as written (0.1, not 0.10000000149011612).
    let decimal = |xs: &[f32]| -> Vec<f64> {
        xs.iter()
            .map(|x| x.to_string().parse().unwrap_or(f64::from(*x)))
            .collect()
    };
    let settings = serde_json::json!({
        "objects": names,
        "trials": a.trials,
        "strategies": strategies.iter().map(|s| s.name()).collect::<Vec<_>>(),
        "seeds": seeds,
        "alpha": decimal(&alphas),
        "beta": decimal(&betas),
        "camera": match base.camera {
            CameraMode::Vga => "vga",
            CameraMode::Qvga => "qvga",
        },
        "noise": base.noise,
        "shadows": base.shadows,
        "quick": a.quick,
        "planner": a.planner,
        "types": a.grasp_type,
        "rig_id": format!("{:016x}", base.rig_id()),
        "version": env!("CARGO_PKG_VERSION"),
    });
    let text = serde_json::to_string_pretty(&settings)?;
    write(&a.out, "settings.json", &(text + "\n"))?;
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} trials, eta {eta} {msg}",
        )
        .map_err(|e| anyhow!("progress bar: {e}"))?
        .progress_chars("=> "),
    );
    let mut runs: Vec<SeedRun> = Vec::new();
    for &seed in &seeds {
        let dir = if seeds_layout {
            a.out.join(format!("seed-{seed}"))
        } else {
            a.out.clone()
        };
        let plan = SeedPlan {
            dir: &dir,
            seed,
            names: &names,
            scenes: &scenes,
            trials: a.trials,
            strategies: &strategies,
            thresholds: &thresholds,
            jobs,
            models: &models,
            base: &base,
            label: if seeds_layout {
                format!("seed {seed} ")
            } else {
                String::new()
            },
        };
        // With --seed, summary.json counts the whole run, as it always has;
        // with --seeds, each seed's counts its own.
        let started = if seeds_layout { Instant::now() } else { wall };
        let records = run_seed(&plan, &bar, started)?;
        runs.push(SeedRun { seed, records });
        if seeds_layout {
            // After every seed, so that a run stopped early keeps the
            // pooled figures of the seeds it finished.
            write(&a.out, "seeds.md", &seeds_md(&runs, &strategies))?;
            let js = seeds_json(&runs, &strategies, wall.elapsed().as_secs_f64());
            let text = serde_json::to_string_pretty(&js)?;
            write(&a.out, "seeds.json", &(text + "\n"))?;
        }
    }
    bar.finish_and_clear();
    let elapsed_s = wall.elapsed().as_secs_f64();
    if !skipped.is_empty() {
        let mut s = String::new();
        for (p, e) in &skipped {
            s.push_str(&format!("{}: {e}\n", p.display()));
        }
        write(&a.out, "skipped.txt", &s)?;
    }

    // The clean summary.
    let records: Vec<TrialRecord> = runs
        .iter()
        .flat_map(|r| r.records.iter().cloned())
        .collect();
    outln!(
        "{} trials of {} objects in {elapsed_s:.1} s ({jobs} threads){}",
        records.len(),
        scenes.len(),
        if skipped.is_empty() {
            String::new()
        } else {
            format!("; {} scene file(s) skipped", skipped.len())
        }
    );
    if seeds_layout {
        for r in &runs {
            let mut line = format!("seed {:<4}", r.seed);
            for st in &strategies {
                let m = summarise(&r.records, *st, None);
                line.push_str(&format!(
                    " {} {:>5.1} % ({:.2} grasp views)",
                    st.name(),
                    100.0 * m.success_rate,
                    m.grasp_views
                ));
            }
            outln!("{line}");
        }
        let both =
            strategies.contains(&EvalStrategy::Nbv) && strategies.contains(&EvalStrategy::Random);
        let (gap, sd, se) = pooled_gap(&runs);
        let gap = if !both || !gap.is_finite() {
            String::new()
        } else if sd.is_finite() && se.is_finite() {
            format!(": nbv − random {gap:.1} points (s.d. {sd:.1}, s.e. {se:.1} over the seeds)")
        } else {
            format!(": nbv − random {gap:.1} points")
        };
        outln!("pooled over {} seed(s) (seeds.md){gap}:", runs.len());
    }
    for t in &thresholds {
        let rs = records_of(&records, *t);
        for st in &strategies {
            let m = summarise(&rs, *st, None);
            outln!(
                "α = {:<5} β = {:<6} {:<7} success {:>5.1} % of {:>3}, grasp views {:.2}, views {:.2} + {:.2}, rejections {:.2}, mean p_collision {:.4}",
                t.alpha,
                t.beta,
                st.name(),
                100.0 * m.success_rate,
                m.trials,
                m.grasp_views,
                m.views_phase1,
                m.views_phase2,
                m.rejections,
                m.mean_p_collision
            );
        }
    }
    outln!(
        "paper (real robot): nbv 80.4 %, random 64.3 %, 4.92 grasp views; outputs in {}",
        a.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{parse_seeds, parse_strategies, strategy_of};
    use gazegrasp_firmware::eval::{EvalStrategy, Thresholds, TrialSpec};

    #[test]
    fn strategy_lists_parse_in_order_and_map_to_the_controller() {
        assert_eq!(
            parse_strategies("nbv, safety_only,random,nbv").unwrap(),
            vec![
                EvalStrategy::Nbv,
                EvalStrategy::SafetyOnly,
                EvalStrategy::Random
            ]
        );
        for bad in ["", ",", "nbv,greedy", "safety"] {
            assert!(parse_strategies(bad).is_err(), "{bad:?}");
        }
        for st in [
            EvalStrategy::Nbv,
            EvalStrategy::Random,
            EvalStrategy::Full,
            EvalStrategy::Single,
            EvalStrategy::SafetyOnly,
        ] {
            assert_eq!(EvalStrategy::parse(st.name()), Some(st));
            let spec = TrialSpec {
                object: "mug1".into(),
                trial: 0,
                strategy: st,
                seed: 1,
                thresholds: Thresholds {
                    alpha: 0.1,
                    beta: 0.01,
                },
                budget: None,
            };
            // The controller's strategy carries the same name.
            assert_eq!(strategy_of(&spec).name(), st.name());
        }
    }

    #[test]
    fn seed_lists_take_ranges_and_single_seeds() {
        assert_eq!(parse_seeds("1-3,9").unwrap(), vec![1, 2, 3, 9]);
        assert_eq!(parse_seeds(" 7 ").unwrap(), vec![7]);
        assert_eq!(parse_seeds("4-4").unwrap(), vec![4]);
        for bad in [
            "",
            ",",
            "3-1",
            "1,1",
            "1-3,2",
            "a",
            "1-",
            "-2",
            "0-1000",
            "1-600,601-1200",
        ] {
            assert!(parse_seeds(bad).is_err(), "{bad:?}");
        }
    }
}
