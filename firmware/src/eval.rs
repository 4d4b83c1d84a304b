//! The evaluation harness behind `gazegrasp eval`: many trials over objects,
//! trials, strategies and (α, β) settings, run in parallel, reported like the
//! paper's Table I (per-object view counts, success and collision
//! probability) and Fig. 8 (per-object success bars).
//!
//! Determinism: every trial's seed is a pure function of (base seed, object
//! name, trial index) — so every strategy and every (α, β) sees the same
//! object pose and camera noise — results are stored by their position in the
//! plan, and the random baseline of a trial is run after — and with the
//! per-phase view budget of — the nbv run of the same object, trial and
//! (α, β), as in the paper's Sec. IV-A. So `trials.csv` is the same whatever
//! the number of worker threads.

use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::Serialize;

/// Strategies the evaluation can compare.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum EvalStrategy {
    /// The paper's method.
    Nbv,
    /// Uniform views under nbv's per-phase budget.
    Random,
    /// 7 fixed views, then grasp.
    Full,
    /// One view, then grasp.
    Single,
    /// The ablation of the contact phase: uniform phase-1 views, nbv's
    /// safety phase ([`gazegrasp_core::controller::Strategy::SafetyOnly`]).
    SafetyOnly,
}

impl EvalStrategy {
    /// Command-line name.
    pub fn name(self) -> &'static str {
        match self {
            EvalStrategy::Nbv => "nbv",
            EvalStrategy::Random => "random",
            EvalStrategy::Full => "full",
            EvalStrategy::Single => "single",
            EvalStrategy::SafetyOnly => "safety_only",
        }
    }

    /// Parses a command-line name.
    pub fn parse(s: &str) -> Option<EvalStrategy> {
        match s {
            "nbv" => Some(EvalStrategy::Nbv),
            "random" => Some(EvalStrategy::Random),
            "full" => Some(EvalStrategy::Full),
            "single" => Some(EvalStrategy::Single),
            "safety_only" => Some(EvalStrategy::SafetyOnly),
            _ => None,
        }
    }
}

/// The controller's two thresholds: execute when p_collision < α (Alg 5),
/// stop safety exploration when u2 ≤ β (Alg 3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Thresholds {
    /// α.
    pub alpha: f32,
    /// β.
    pub beta: f32,
}

impl Thresholds {
    /// A short label for directory names: `a0.1_b0.02`.
    pub fn label(&self) -> String {
        format!("a{}_b{}", self.alpha, self.beta)
    }
}

/// One planned trial.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrialSpec {
    /// Object (scene) name.
    pub object: String,
    /// Trial index for this object.
    pub trial: u32,
    /// Strategy.
    pub strategy: EvalStrategy,
    /// The trial's seed (scene pose, camera noise, controller).
    pub seed: u64,
    /// α and β of the trial.
    pub thresholds: Thresholds,
    /// For the random baseline: nbv's (phase 1, phase 2) view counts.
    pub budget: Option<(u8, u8)>,
}

/// What a trial produced.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrialOutcome {
    /// The judge accepted the executed grasp.
    pub success: bool,
    /// Phase-1 views.
    pub views_phase1: u8,
    /// Phase-2 views.
    pub views_phase2: u8,
    /// |V| when the grasp was fixed.
    pub grasp_views: u8,
    /// p_collision of the final decision (NaN when none was made).
    pub p_collision: f32,
    /// Reject cycles.
    pub rejections: u8,
    /// Verdict (`success`, `collision`, `no_contact`, `slip`, `no_grasp`, or
    /// a failure reason of the controller).
    pub verdict: String,
    /// Free-text reason.
    pub reason: String,
    /// Simulated duration of the trial, s (deterministic).
    pub sim_s: f64,
    /// Wall-clock time of the trial, ms (not part of the determinism).
    pub trial_ms: f64,
}

impl TrialOutcome {
    /// The row of a trial that could not run: verdict `error`, `reason`
    /// saying why, no views and no decision.
    pub fn error(reason: String, trial_ms: f64) -> TrialOutcome {
        TrialOutcome {
            success: false,
            views_phase1: 0,
            views_phase2: 0,
            grasp_views: 0,
            p_collision: f32::NAN,
            rejections: 0,
            verdict: "error".into(),
            reason,
            sim_s: 0.0,
            trial_ms,
        }
    }
}

/// A trial and its outcome.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrialRecord {
    /// The plan.
    pub spec: TrialSpec,
    /// The result.
    pub outcome: TrialOutcome,
}

/// The seed of (object, trial) under `base`: FNV-1a of the name mixed with
/// the trial index and the base seed.
pub fn trial_seed(base: u64, object: &str, trial: u32) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in object.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    let mut r = gazegrasp_core::rng::Prng::derive(base, &[h, trial as u64]);
    r.next_u64()
}

/// Runs every (thresholds, object, trial) unit with the given strategies,
/// `jobs` threads in parallel. `run` runs one trial; `progress` is called
/// after each trial. Records come back in plan order: thresholds as given,
/// then objects as given, trials ascending, strategies in the order given.
/// Within a unit nbv runs first, so that random (if asked for) gets nbv's
/// per-phase view counts as its budget; without nbv, random has none.
#[allow(clippy::too_many_arguments)]
pub fn run_plan<F, P>(
    objects: &[String],
    trials: u32,
    strategies: &[EvalStrategy],
    thresholds: &[Thresholds],
    base_seed: u64,
    jobs: usize,
    run: F,
    progress: P,
) -> Vec<TrialRecord>
where
    F: Fn(&TrialSpec) -> TrialOutcome + Sync,
    P: Fn(&TrialRecord) + Sync,
{
    let units: Vec<(usize, usize, u32)> = (0..thresholds.len())
        .flat_map(|c| (0..objects.len()).flat_map(move |o| (0..trials).map(move |t| (c, o, t))))
        .collect();
    let slots: Vec<Mutex<Vec<TrialRecord>>> =
        units.iter().map(|_| Mutex::new(Vec::new())).collect();
    let next = AtomicUsize::new(0);
    let jobs = jobs.max(1).min(units.len().max(1));
    // Strategies without repeats, nbv first.
    let mut order: Vec<EvalStrategy> = Vec::new();
    for s in strategies {
        if !order.contains(s) {
            order.push(*s);
        }
    }
    order.sort_by_key(|s| (*s != EvalStrategy::Nbv) as u8);
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(c, o, t)) = units.get(i) else {
                        break;
                    };
                    let object = &objects[o];
                    let seed = trial_seed(base_seed, object, t);
                    let mut nbv_budget: Option<(u8, u8)> = None;
                    let mut out = Vec::new();
                    for &strategy in &order {
                        let budget = if strategy == EvalStrategy::Random {
                            nbv_budget
                        } else {
                            None
                        };
                        let spec = TrialSpec {
                            object: object.clone(),
                            trial: t,
                            strategy,
                            seed,
                            thresholds: thresholds[c],
                            budget,
                        };
                        let outcome = run(&spec);
                        if strategy == EvalStrategy::Nbv {
                            nbv_budget = Some((outcome.views_phase1, outcome.views_phase2));
                        }
                        let rec = TrialRecord { spec, outcome };
                        progress(&rec);
                        out.push(rec);
                    }
                    // Back to the caller's strategy order.
                    out.sort_by_key(|r| order_in(strategies, r.spec.strategy));
                    if let Ok(mut slot) = slots[i].lock() {
                        *slot = out;
                    }
                }
            });
        }
    });
    slots
        .into_iter()
        .flat_map(|m| m.into_inner().unwrap_or_default())
        .collect()
}

fn order_in(strategies: &[EvalStrategy], s: EvalStrategy) -> usize {
    strategies
        .iter()
        .position(|x| *x == s)
        .unwrap_or(usize::MAX)
}

/// The records of one (α, β) setting, in plan order.
pub fn records_of(records: &[TrialRecord], t: Thresholds) -> Vec<TrialRecord> {
    records
        .iter()
        .filter(|r| r.spec.thresholds == t)
        .cloned()
        .collect()
}

/// The columns of `trials.csv`, in order. `trial_ms` (wall clock) is the
/// only non-deterministic one and comes last.
pub const CSV_COLUMNS: [&str; 17] = [
    "object",
    "trial",
    "strategy",
    "seed",
    "alpha",
    "beta",
    "budget_phase1",
    "budget_phase2",
    "views_phase1",
    "views_phase2",
    "grasp_views",
    "p_collision",
    "rejections",
    "success",
    "verdict",
    "reason",
    "sim_s",
];

/// `trials.csv`: one row a trial ([`CSV_COLUMNS`], then `trial_ms` when
/// `with_times`). An empty `p_collision` means no decision was made; empty
/// budgets mean none was imposed.
pub fn trials_csv(records: &[TrialRecord], with_times: bool) -> String {
    let mut s = CSV_COLUMNS.join(",");
    if with_times {
        s.push_str(",trial_ms");
    }
    s.push('\n');
    for r in records {
        let o = &r.outcome;
        let p = if o.p_collision.is_finite() {
            format!("{:.6}", o.p_collision)
        } else {
            String::new()
        };
        let (b1, b2) = match r.spec.budget {
            Some((a, b)) => (a.to_string(), b.to_string()),
            None => (String::new(), String::new()),
        };
        let _ = write!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.2}",
            csv_field(&r.spec.object),
            r.spec.trial,
            r.spec.strategy.name(),
            r.spec.seed,
            r.spec.thresholds.alpha,
            r.spec.thresholds.beta,
            b1,
            b2,
            o.views_phase1,
            o.views_phase2,
            o.grasp_views,
            p,
            o.rejections,
            o.success as u8,
            csv_field(&o.verdict),
            csv_field(&o.reason),
            o.sim_s
        );
        if with_times {
            let _ = write!(s, ",{:.1}", o.trial_ms);
        }
        s.push('\n');
    }
    s
}

/// Why a `trials.csv` could not be read back ([`read_trials_csv`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CsvError {
    /// 1-based line of the file (1 is the header).
    pub line: u64,
    /// What is wrong there.
    pub what: String,
}

impl core::fmt::Display for CsvError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "line {}: {}", self.line, self.what)
    }
}

impl std::error::Error for CsvError {}

/// Reads a `trials.csv` written by [`trials_csv`] back into records, by
/// column name (the order may differ; columns it does not know are
/// ignored; `trial_ms` may be missing, and is then 0). Every column of
/// [`CSV_COLUMNS`] must be there and every value must parse: an empty
/// `p_collision` is NaN (no decision), empty budgets are none.
pub fn read_trials_csv(text: &str) -> Result<Vec<TrialRecord>, CsvError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(text.as_bytes());
    let at = |e: &csv::Error| e.position().map_or(0, |p| p.line());
    let headers = rdr
        .headers()
        .map_err(|e| CsvError {
            line: 1,
            what: e.to_string(),
        })?
        .clone();
    let mut col = [0usize; CSV_COLUMNS.len()];
    for (i, name) in CSV_COLUMNS.iter().enumerate() {
        col[i] = headers
            .iter()
            .position(|h| h.trim() == *name)
            .ok_or_else(|| CsvError {
                line: 1,
                what: format!("no column {name:?}"),
            })?;
    }
    let ms_col = headers.iter().position(|h| h.trim() == "trial_ms");
    let mut out = Vec::new();
    for row in rdr.records() {
        let row = row.map_err(|e| CsvError {
            line: at(&e),
            what: e.to_string(),
        })?;
        let line = row.position().map_or(0, |p| p.line());
        let bad = |name: &str, v: &str| CsvError {
            line,
            what: format!("{name} {v:?} does not parse"),
        };
        // The raw field of a column of CSV_COLUMNS, and the trimmed one.
        let raw = |name: &str| -> &str {
            CSV_COLUMNS
                .iter()
                .position(|c| *c == name)
                .and_then(|i| row.get(col[i]))
                .unwrap_or("")
        };
        let get = |name: &str| raw(name).trim();
        fn num<T: core::str::FromStr>(
            v: &str,
            e: impl FnOnce() -> CsvError,
        ) -> Result<T, CsvError> {
            v.parse().map_err(|_| e())
        }
        let strategy_name = get("strategy");
        let strategy =
            EvalStrategy::parse(strategy_name).ok_or_else(|| bad("strategy", strategy_name))?;
        let budget = match (get("budget_phase1"), get("budget_phase2")) {
            ("", "") => None,
            (a, b) => Some((
                num(a, || bad("budget_phase1", a))?,
                num(b, || bad("budget_phase2", b))?,
            )),
        };
        let p = get("p_collision");
        let p_collision = if p.is_empty() {
            f32::NAN
        } else {
            num(p, || bad("p_collision", p))?
        };
        let success = match get("success") {
            "1" => true,
            "0" => false,
            v => return Err(bad("success", v)),
        };
        let trial_ms = match ms_col.and_then(|i| row.get(i)).map(str::trim) {
            None | Some("") => 0.0,
            Some(v) => num(v, || bad("trial_ms", v))?,
        };
        let u8_of = |name: &str| -> Result<u8, CsvError> {
            let v = get(name);
            num(v, || bad(name, v))
        };
        out.push(TrialRecord {
            spec: TrialSpec {
                object: get("object").to_string(),
                trial: num(get("trial"), || bad("trial", get("trial")))?,
                strategy,
                seed: num(get("seed"), || bad("seed", get("seed")))?,
                thresholds: Thresholds {
                    alpha: num(get("alpha"), || bad("alpha", get("alpha")))?,
                    beta: num(get("beta"), || bad("beta", get("beta")))?,
                },
                budget,
            },
            outcome: TrialOutcome {
                success,
                views_phase1: u8_of("views_phase1")?,
                views_phase2: u8_of("views_phase2")?,
                grasp_views: u8_of("grasp_views")?,
                p_collision,
                rejections: u8_of("rejections")?,
                verdict: get("verdict").to_string(),
                reason: raw("reason").to_string(),
                sim_s: num(get("sim_s"), || bad("sim_s", get("sim_s")))?,
                trial_ms,
            },
        });
    }
    Ok(out)
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Per-strategy aggregate.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StrategySummary {
    /// Trials run.
    pub trials: usize,
    /// Fraction judged successful.
    pub success_rate: f64,
    /// Mean |V| when the grasp was fixed (t of Γ_t in Table I), over the
    /// trials that fixed one (a trial that never found a grasp has none).
    pub grasp_views: f64,
    /// Mean p_collision over trials that reached a decision.
    pub mean_p_collision: f64,
    /// Mean phase-1 views.
    pub views_phase1: f64,
    /// Mean phase-2 views.
    pub views_phase2: f64,
    /// Mean views of the whole trial (phase 1 + phase 2).
    pub views_total: f64,
    /// Mean reject cycles.
    pub rejections: f64,
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        s += x;
        n += 1;
    }
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// Aggregates the records of one strategy (optionally one object).
pub fn summarise(
    records: &[TrialRecord],
    strategy: EvalStrategy,
    object: Option<&str>,
) -> StrategySummary {
    let rs: Vec<&TrialRecord> = records
        .iter()
        .filter(|r| r.spec.strategy == strategy && object.is_none_or(|o| r.spec.object == o))
        .collect();
    StrategySummary {
        trials: rs.len(),
        success_rate: mean(rs.iter().map(|r| r.outcome.success as u8 as f64)),
        grasp_views: mean(
            rs.iter()
                .filter(|r| r.outcome.grasp_views > 0)
                .map(|r| r.outcome.grasp_views as f64),
        ),
        mean_p_collision: mean(
            rs.iter()
                .filter(|r| r.outcome.p_collision.is_finite())
                .map(|r| r.outcome.p_collision as f64),
        ),
        views_phase1: mean(rs.iter().map(|r| r.outcome.views_phase1 as f64)),
        views_phase2: mean(rs.iter().map(|r| r.outcome.views_phase2 as f64)),
        views_total: mean(
            rs.iter()
                .map(|r| r.outcome.views_phase1 as f64 + r.outcome.views_phase2 as f64),
        ),
        rejections: mean(rs.iter().map(|r| r.outcome.rejections as f64)),
    }
}

/// The objects in plan order, without repeats.
pub fn objects_of(records: &[TrialRecord]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for r in records {
        if !v.contains(&r.spec.object) {
            v.push(r.spec.object.clone());
        }
    }
    v
}

/// `x` with `decimals` decimals, or "–" for NaN (nothing to average).
fn fmt_or_dash(x: f64, decimals: usize) -> String {
    if x.is_nan() {
        "–".into()
    } else {
        format!("{x:.decimals$}")
    }
}

fn fmt_rate(x: f64) -> String {
    fmt_or_dash(x, 2)
}

fn fmt_p(x: f64) -> String {
    fmt_or_dash(x, 4)
}

/// `table1.md`, laid out like the paper's Table I.
pub fn table1_md(records: &[TrialRecord], strategies: &[EvalStrategy]) -> String {
    let mut s = String::from("# Trial results (laid out like Table I of Arruda et al. 2016)\n\n");
    let _ = write!(s, "| object | phase 1 views | phase 2 views |");
    for st in strategies {
        let _ = write!(s, " success {} |", st.name());
    }
    for st in strategies {
        let _ = write!(s, " p_collision {} |", st.name());
    }
    s.push_str(" grasp views (t of Γ_t) |\n|---|---|---|");
    for _ in 0..2 * strategies.len() {
        s.push_str("---|");
    }
    s.push_str("---|\n");
    let lead = strategies.first().copied().unwrap_or(EvalStrategy::Nbv);
    for obj in objects_of(records) {
        let l = summarise(records, lead, Some(&obj));
        let _ = write!(
            s,
            "| {obj} | {} | {} |",
            fmt_rate(l.views_phase1),
            fmt_rate(l.views_phase2)
        );
        for st in strategies {
            let _ = write!(
                s,
                " {} |",
                fmt_rate(summarise(records, *st, Some(&obj)).success_rate)
            );
        }
        for st in strategies {
            let _ = write!(
                s,
                " {} |",
                fmt_p(summarise(records, *st, Some(&obj)).mean_p_collision)
            );
        }
        let _ = writeln!(s, " {} |", fmt_rate(l.grasp_views));
    }
    let _ = write!(s, "| **overall** | | |");
    for st in strategies {
        let _ = write!(
            s,
            " **{}** |",
            fmt_rate(summarise(records, *st, None).success_rate)
        );
    }
    for st in strategies {
        let _ = write!(
            s,
            " {} |",
            fmt_p(summarise(records, *st, None).mean_p_collision)
        );
    }
    let _ = writeln!(
        s,
        " **{}** |",
        fmt_rate(summarise(records, lead, None).grasp_views)
    );
    s.push_str(
        "\nPhase view counts and grasp views are those of the first strategy listed; the random \
         baseline is held to nbv's per-phase view counts on the same object and trial.\n\
         Paper (real robot): nbv 0.804, random 0.643, 4.92 grasp views.\n",
    );
    s
}

/// `summary.json`.
pub fn summary_json(
    records: &[TrialRecord],
    strategies: &[EvalStrategy],
    elapsed_s: f64,
) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for st in strategies {
        let sm = summarise(records, *st, None);
        m.insert(
            st.name().into(),
            serde_json::json!({
                "trials": sm.trials,
                "success_rate": finite_or_null(sm.success_rate),
                "grasp_views": finite_or_null(sm.grasp_views),
                "mean_p_collision": finite_or_null(sm.mean_p_collision),
                "views_phase1": finite_or_null(sm.views_phase1),
                "views_phase2": finite_or_null(sm.views_phase2),
            }),
        );
    }
    serde_json::json!({ "strategies": m, "elapsed_s": elapsed_s })
}

fn finite_or_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else {
        serde_json::Value::Null
    }
}

/// The calibration curve of an (α, β) sweep: per setting and strategy, the
/// success rate against the views spent (`calibration.md`).
pub fn calibration_md(
    records: &[TrialRecord],
    thresholds: &[Thresholds],
    strategies: &[EvalStrategy],
) -> String {
    let mut s = String::from(
        "# α/β calibration: success against views\n\n\
         | α | β | strategy | trials | success | grasp views | phase 1 views | phase 2 views | all views | rejections | mean p_collision |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for t in thresholds {
        let rs = records_of(records, *t);
        for st in strategies {
            let m = summarise(&rs, *st, None);
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                t.alpha,
                t.beta,
                st.name(),
                m.trials,
                fmt_rate(m.success_rate),
                fmt_rate(m.grasp_views),
                fmt_rate(m.views_phase1),
                fmt_rate(m.views_phase2),
                fmt_rate(m.views_total),
                fmt_rate(m.rejections),
                fmt_p(m.mean_p_collision)
            );
        }
    }
    s
}

/// `calibration.json`: one object per (α, β) and strategy.
pub fn calibration_json(
    records: &[TrialRecord],
    thresholds: &[Thresholds],
    strategies: &[EvalStrategy],
) -> serde_json::Value {
    let mut rows = Vec::new();
    for t in thresholds {
        let rs = records_of(records, *t);
        for st in strategies {
            let m = summarise(&rs, *st, None);
            rows.push(serde_json::json!({
                "alpha": t.alpha,
                "beta": t.beta,
                "strategy": st.name(),
                "trials": m.trials,
                "success_rate": finite_or_null(m.success_rate),
                "grasp_views": finite_or_null(m.grasp_views),
                "views_phase1": finite_or_null(m.views_phase1),
                "views_phase2": finite_or_null(m.views_phase2),
                "views_total": finite_or_null(m.views_total),
                "rejections": finite_or_null(m.rejections),
                "mean_p_collision": finite_or_null(m.mean_p_collision),
            }));
        }
    }
    serde_json::Value::Array(rows)
}

/// One base seed's records, for an evaluation over several seeds (`eval
/// --seeds`).
#[derive(Clone, Debug, PartialEq)]
pub struct SeedRun {
    /// The base seed.
    pub seed: u64,
    /// Its records, in plan order.
    pub records: Vec<TrialRecord>,
}

/// Two strategies on the same trials (object, trial, trial seed and α, β):
/// how many each lifted alone, both, neither. Trials only one of them ran
/// are not counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Paired {
    /// Lifted by the first strategy only.
    pub only_first: usize,
    /// Lifted by the second strategy only.
    pub only_second: usize,
    /// Lifted by both.
    pub both: usize,
    /// Lifted by neither.
    pub neither: usize,
}

/// [`Paired`] counts of strategy `a` against `b` over `records`.
pub fn paired(records: &[TrialRecord], a: EvalStrategy, b: EvalStrategy) -> Paired {
    let mut p = Paired::default();
    for ra in records.iter().filter(|r| r.spec.strategy == a) {
        let rb = records.iter().find(|r| {
            r.spec.strategy == b
                && r.spec.seed == ra.spec.seed
                && r.spec.object == ra.spec.object
                && r.spec.trial == ra.spec.trial
                && r.spec.thresholds == ra.spec.thresholds
        });
        let Some(rb) = rb else { continue };
        match (ra.outcome.success, rb.outcome.success) {
            (true, false) => p.only_first += 1,
            (false, true) => p.only_second += 1,
            (true, true) => p.both += 1,
            (false, false) => p.neither += 1,
        }
    }
    p
}

/// The exact two-sided sign test of a paired comparison: the probability,
/// were either strategy as likely to be the one that lifts a discordant
/// trial, of a split of the `only_first + only_second` discordant trials at
/// least as uneven as this one (1 with none).
pub fn sign_test_p(p: &Paired) -> f64 {
    let n = p.only_first + p.only_second;
    let k = p.only_first.min(p.only_second);
    if n == 0 {
        return 1.0;
    }
    // ln of Binomial(n, ½)'s pmf at 0, 1, …, k, summed from the tail.
    let mut ln_pmf = -(n as f64) * core::f64::consts::LN_2;
    let mut tail = 0.0;
    for i in 0..=k {
        tail += ln_pmf.exp();
        ln_pmf += ((n - i) as f64 / (i + 1) as f64).ln();
    }
    (2.0 * tail).min(1.0)
}

/// The strategies other than nbv, each paired against nbv, when nbv ran.
fn against_nbv(strategies: &[EvalStrategy]) -> Vec<EvalStrategy> {
    if !strategies.contains(&EvalStrategy::Nbv) {
        return Vec::new();
    }
    strategies
        .iter()
        .copied()
        .filter(|s| *s != EvalStrategy::Nbv)
        .collect()
}

/// nbv's success minus random's, in percentage points (NaN without both).
fn gap_points(records: &[TrialRecord]) -> f64 {
    let n = summarise(records, EvalStrategy::Nbv, None).success_rate;
    let r = summarise(records, EvalStrategy::Random, None).success_rate;
    100.0 * (n - r)
}

/// The spread of the per-seed gaps (or of any values): (mean, sample s.d.,
/// s.e. of the mean); the mean is NaN without values, the s.d. and s.e. for
/// fewer than two.
pub fn spread_of(gaps: &[f64]) -> (f64, f64, f64) {
    let k = gaps.len() as f64;
    let m = mean(gaps.iter().copied());
    if gaps.len() < 2 {
        return (m, f64::NAN, f64::NAN);
    }
    let var = gaps.iter().map(|g| (g - m) * (g - m)).sum::<f64>() / (k - 1.0);
    let sd = var.sqrt();
    (m, sd, sd / k.sqrt())
}

/// nbv's gap over random pooled over the seeds: the mean of the per-seed
/// gaps in points, their sample s.d. and the s.e. of the mean
/// ([`spread_of`]).
pub fn pooled_gap(runs: &[SeedRun]) -> (f64, f64, f64) {
    let gaps: Vec<f64> = runs.iter().map(|r| gap_points(&r.records)).collect();
    spread_of(&gaps)
}

fn successes(records: &[TrialRecord], st: EvalStrategy) -> (usize, usize) {
    let rs = records.iter().filter(|r| r.spec.strategy == st);
    let n = rs.clone().count();
    (rs.filter(|r| r.outcome.success).count(), n)
}

fn fmt_count(records: &[TrialRecord], st: EvalStrategy) -> String {
    let (k, n) = successes(records, st);
    if n == 0 {
        "–".into()
    } else {
        format!("{k}/{n} ({:.1} %)", 100.0 * k as f64 / n as f64)
    }
}

fn fmt_pts(x: f64) -> String {
    fmt_or_dash(x, 1)
}

/// `seeds.md`: per base seed and pooled, each strategy's successes and
/// grasp views; with nbv and random, the gap in points (pooled: the mean of
/// the per-seed gaps, with their s.d. and the s.e. of the mean) and the
/// paired counts (trials lifted by only nbv, only random, both, neither);
/// with nbv, every other strategy paired against it over all seeds, with
/// the sign test's p ([`sign_test_p`]).
pub fn seeds_md(runs: &[SeedRun], strategies: &[EvalStrategy]) -> String {
    let both =
        strategies.contains(&EvalStrategy::Nbv) && strategies.contains(&EvalStrategy::Random);
    let seeds: Vec<String> = runs.iter().map(|r| r.seed.to_string()).collect();
    let mut s = format!(
        "# Evaluation over base seeds {}\n\n| seed |",
        seeds.join(", ")
    );
    let mut cols = 1;
    for st in strategies {
        let _ = write!(s, " success {} |", st.name());
        cols += 1;
    }
    for st in strategies {
        let _ = write!(s, " grasp views {} |", st.name());
        cols += 1;
    }
    if both {
        s.push_str(" gap, points | only nbv | only random | both | neither |");
        cols += 5;
    }
    s.push_str("\n|");
    for _ in 0..cols {
        s.push_str("---|");
    }
    s.push('\n');
    let row = |s: &mut String, label: &str, rs: &[TrialRecord], gap: String| {
        let _ = write!(s, "| {label} |");
        for st in strategies {
            let _ = write!(s, " {} |", fmt_count(rs, *st));
        }
        for st in strategies {
            let _ = write!(s, " {} |", fmt_rate(summarise(rs, *st, None).grasp_views));
        }
        if both {
            let p = paired(rs, EvalStrategy::Nbv, EvalStrategy::Random);
            let _ = write!(
                s,
                " {gap} | {} | {} | {} | {} |",
                p.only_first, p.only_second, p.both, p.neither
            );
        }
        s.push('\n');
    };
    for r in runs {
        let g = gap_points(&r.records);
        row(&mut s, &r.seed.to_string(), &r.records, fmt_pts(g));
    }
    let all: Vec<TrialRecord> = runs
        .iter()
        .flat_map(|r| r.records.iter().cloned())
        .collect();
    let (m, sd, se) = pooled_gap(runs);
    let gap = format!(
        "**{}** (s.d. {}, s.e. {})",
        fmt_pts(m),
        fmt_pts(sd),
        fmt_pts(se)
    );
    row(&mut s, "**all**", &all, gap);
    s.push('\n');
    if both {
        s.push_str(
            "The pooled gap is the mean of the per-seed gaps (every seed runs the same \
             objects and trials); s.d. is their sample standard deviation and s.e. the \
             standard error of the mean. Paired counts compare nbv and random on the same \
             object, trial and seed. ",
        );
    }
    s.push_str(
        "Paper (real robot): nbv 80.4 %, random 64.3 % (16.1 points), 4.92 grasp \
         views.\n",
    );
    let others = against_nbv(strategies);
    if !others.is_empty() {
        s.push_str(
            "\n## Paired against nbv, all seeds\n\n| strategy | only nbv | only it | both | \
             neither | sign test p |\n|---|---|---|---|---|---|\n",
        );
        for st in others {
            let p = paired(&all, EvalStrategy::Nbv, st);
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {:.3} |",
                st.name(),
                p.only_first,
                p.only_second,
                p.both,
                p.neither,
                sign_test_p(&p)
            );
        }
        s.push_str(
            "\nThe sign test is exact and two-sided, over the trials only one of the \
             two lifted.\n",
        );
    }
    s
}

/// `seeds.json`: the figures of [`seeds_md`].
pub fn seeds_json(
    runs: &[SeedRun],
    strategies: &[EvalStrategy],
    elapsed_s: f64,
) -> serde_json::Value {
    let both =
        strategies.contains(&EvalStrategy::Nbv) && strategies.contains(&EvalStrategy::Random);
    let figures = |rs: &[TrialRecord]| {
        let mut m = serde_json::Map::new();
        for st in strategies {
            let (k, n) = successes(rs, *st);
            let sm = summarise(rs, *st, None);
            m.insert(
                st.name().into(),
                serde_json::json!({
                    "trials": n,
                    "successes": k,
                    "success_rate": finite_or_null(sm.success_rate),
                    "grasp_views": finite_or_null(sm.grasp_views),
                    "mean_p_collision": finite_or_null(sm.mean_p_collision),
                }),
            );
        }
        m
    };
    let mut per_seed = Vec::new();
    for r in runs {
        let mut o = serde_json::json!({ "seed": r.seed, "strategies": figures(&r.records) });
        if both {
            o["gap_points"] = finite_or_null(gap_points(&r.records));
            o["paired"] =
                serde_json::json!(paired(&r.records, EvalStrategy::Nbv, EvalStrategy::Random));
        }
        per_seed.push(o);
    }
    let all: Vec<TrialRecord> = runs
        .iter()
        .flat_map(|r| r.records.iter().cloned())
        .collect();
    let mut pooled = serde_json::json!({ "strategies": figures(&all) });
    if both {
        let (m, sd, se) = pooled_gap(runs);
        let p = paired(&all, EvalStrategy::Nbv, EvalStrategy::Random);
        pooled["gap_points"] = finite_or_null(m);
        pooled["gap_sd"] = finite_or_null(sd);
        pooled["gap_se"] = finite_or_null(se);
        pooled["paired"] = serde_json::json!(p);
    }
    let others = against_nbv(strategies);
    if !others.is_empty() {
        let mut m = serde_json::Map::new();
        for st in others {
            let p = paired(&all, EvalStrategy::Nbv, st);
            m.insert(
                st.name().into(),
                serde_json::json!({ "paired": p, "sign_test_p": sign_test_p(&p) }),
            );
        }
        pooled["against_nbv"] = serde_json::Value::Object(m);
    }
    serde_json::json!({
        "seeds": runs.iter().map(|r| r.seed).collect::<Vec<_>>(),
        "per_seed": per_seed,
        "pooled": pooled,
        "elapsed_s": elapsed_s,
    })
}

/// `success.svg`: per-object success rate per strategy, grouped bars like the
/// paper's Fig. 8. Text is drawn by the SVG viewer, so no font files are
/// needed.
pub fn success_svg(records: &[TrialRecord], strategies: &[EvalStrategy]) -> Result<String, String> {
    use plotters::prelude::*;
    let objects = objects_of(records);
    let mut out = String::new();
    {
        let width = (120 + 60 * objects.len().max(1)) as u32;
        let root = SVGBackend::with_string(&mut out, (width, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let n = objects.len().max(1) as u32;
        let mut chart = ChartBuilder::on(&root)
            .caption("Grasp success rate per object", ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(90)
            .y_label_area_size(50)
            .build_cartesian_2d((0u32..n).into_segmented(), 0f64..1.05f64)
            .map_err(|e| e.to_string())?;
        let names = objects.clone();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .y_desc("success rate")
            .x_labels(objects.len().max(1))
            .x_label_formatter(&|v| match v {
                SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => {
                    names.get(*i as usize).cloned().unwrap_or_default()
                }
                SegmentValue::Last => String::new(),
            })
            .x_label_style(
                ("sans-serif", 12)
                    .into_font()
                    .transform(FontTransform::Rotate90),
            )
            .draw()
            .map_err(|e| e.to_string())?;
        let palette = [
            RGBColor(84, 39, 143),
            RGBColor(230, 97, 1),
            RGBColor(27, 158, 119),
            RGBColor(117, 112, 179),
        ];
        let k = strategies.len().max(1) as f64;
        for (si, st) in strategies.iter().enumerate() {
            let color = palette[si % palette.len()];
            let bars: Vec<_> = objects
                .iter()
                .enumerate()
                .map(|(oi, obj)| {
                    let rate = summarise(records, *st, Some(obj)).success_rate;
                    let rate = if rate.is_finite() { rate } else { 0.0 };
                    (oi as u32, rate)
                })
                .collect();
            chart
                .draw_series(bars.iter().map(|&(oi, rate)| {
                    let x0 = SegmentValue::Exact(oi);
                    let x1 = SegmentValue::Exact(oi + 1);
                    // Split each segment into one slot per strategy.
                    let mut r = Rectangle::new([(x0, 0.0), (x1, rate)], color.filled());
                    r.set_margin(
                        0,
                        0,
                        (4.0 + 50.0 * si as f64 / k) as u32,
                        (4.0 + 50.0 * (k - 1.0 - si as f64) / k) as u32,
                    );
                    r
                }))
                .map_err(|e| e.to_string())?
                .label(st.name())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 10, y + 5)], color.filled())
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: Thresholds = Thresholds {
        alpha: 0.1,
        beta: 0.02,
    };

    fn fake(spec: &TrialSpec) -> TrialOutcome {
        // A deterministic outcome from the seed; random "fails" more.
        let mut r = gazegrasp_core::rng::Prng::new(spec.seed ^ spec.strategy as u64);
        let p1 = 2 + r.below(3) as u8;
        let (v1, v2) = match (spec.strategy, spec.budget) {
            (EvalStrategy::Random, Some(b)) => b,
            _ => (p1, 1 + r.below(3) as u8),
        };
        TrialOutcome {
            success: r.next_f32()
                < if spec.strategy == EvalStrategy::Nbv {
                    0.8
                } else {
                    0.6
                },
            views_phase1: v1,
            views_phase2: v2,
            grasp_views: v1,
            p_collision: r.next_f32(),
            rejections: 0,
            verdict: "success".into(),
            reason: "a, \"quoted\"".into(),
            sim_s: 2.0,
            trial_ms: 1.0,
        }
    }

    #[test]
    fn plan_is_identical_for_any_job_count() {
        let objs: Vec<String> = ["mug1", "coke", "rennie"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let st = [EvalStrategy::Random, EvalStrategy::Nbv];
        let a = run_plan(&objs, 3, &st, &[T], 7, 1, fake, |_| {});
        let b = run_plan(&objs, 3, &st, &[T], 7, 4, fake, |_| {});
        assert_eq!(trials_csv(&a, false), trials_csv(&b, false));
        assert_eq!(a.len(), 18);
        // Caller's strategy order is kept; random carries nbv's budget.
        assert_eq!(a[0].spec.strategy, EvalStrategy::Random);
        assert_eq!(
            a[0].spec.budget,
            Some((a[1].outcome.views_phase1, a[1].outcome.views_phase2))
        );
        assert_eq!(
            (a[0].outcome.views_phase1, a[0].outcome.views_phase2),
            (a[1].outcome.views_phase1, a[1].outcome.views_phase2)
        );
    }

    #[test]
    fn seeds_depend_on_object_and_trial_only() {
        assert_eq!(trial_seed(1, "mug1", 0), trial_seed(1, "mug1", 0));
        assert_ne!(trial_seed(1, "mug1", 0), trial_seed(1, "mug1", 1));
        assert_ne!(trial_seed(1, "mug1", 0), trial_seed(1, "coke", 0));
        assert_ne!(trial_seed(1, "mug1", 0), trial_seed(2, "mug1", 0));
    }

    #[test]
    fn table_and_summary_agree_with_the_csv() {
        let objs: Vec<String> = ["mug1", "coke"].iter().map(|s| s.to_string()).collect();
        let st = [EvalStrategy::Nbv, EvalStrategy::Random];
        let recs = run_plan(&objs, 4, &st, &[T], 3, 2, fake, |_| {});
        let csv = trials_csv(&recs, false);
        // Recount the successes from the CSV text.
        let mut succ = [0usize; 2];
        let mut n = [0usize; 2];
        let mut rdr = csv.lines().skip(1);
        for line in &mut rdr {
            let cols: Vec<&str> = line.split(',').collect();
            let i = if cols[2] == "nbv" { 0 } else { 1 };
            n[i] += 1;
            succ[i] += (cols[13] == "1") as usize;
        }
        let js = summary_json(&recs, &st, 1.0);
        for (i, name) in ["nbv", "random"].iter().enumerate() {
            let rate = js["strategies"][name]["success_rate"].as_f64().unwrap();
            assert!((rate - succ[i] as f64 / n[i] as f64).abs() < 1e-12);
            assert_eq!(
                js["strategies"][name]["trials"].as_u64().unwrap() as usize,
                n[i]
            );
        }
        let md = table1_md(&recs, &st);
        let overall = format!("**{:.2}**", succ[0] as f64 / n[0] as f64);
        assert!(md.contains(&overall), "{md}");
        assert!(md.contains("| mug1 |") && md.contains("| coke |"));
        // The quoted reason survives as one CSV field.
        assert!(csv.contains("\"a, \"\"quoted\"\"\""));
        let svg = success_svg(&recs, &st).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("mug1") && svg.contains("random"));
    }

    #[test]
    fn seed_runs_pool_their_counts_and_pair_within_a_seed() {
        let objs: Vec<String> = ["mug1", "coke", "rennie"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let st = [EvalStrategy::Nbv, EvalStrategy::Random];
        let runs: Vec<SeedRun> = [3u64, 4, 9]
            .iter()
            .map(|&seed| SeedRun {
                seed,
                records: run_plan(&objs, 4, &st, &[T], seed, 2, fake, |_| {}),
            })
            .collect();
        let js = seeds_json(&runs, &st, 1.0);
        let mut gaps = Vec::new();
        let mut sum = Paired::default();
        for (i, r) in runs.iter().enumerate() {
            let p = paired(&r.records, EvalStrategy::Nbv, EvalStrategy::Random);
            let (kn, n) = successes(&r.records, EvalStrategy::Nbv);
            let (kr, _) = successes(&r.records, EvalStrategy::Random);
            assert_eq!(p.only_first + p.only_second + p.both + p.neither, n);
            assert_eq!(p.only_first + p.both, kn);
            assert_eq!(p.only_second + p.both, kr);
            let g = 100.0 * (kn as f64 - kr as f64) / n as f64;
            assert!((js["per_seed"][i]["gap_points"].as_f64().unwrap() - g).abs() < 1e-9);
            gaps.push(g);
            sum.only_first += p.only_first;
            sum.only_second += p.only_second;
            sum.both += p.both;
            sum.neither += p.neither;
        }
        // Pooled pairs stay within their seed: the sum of the per-seed ones.
        assert_eq!(js["pooled"]["paired"], serde_json::json!(sum));
        // The spread by hand: sample s.d. over the three seeds, s.e. = s.d./√3.
        let m = gaps.iter().sum::<f64>() / 3.0;
        let sd = (gaps.iter().map(|g| (g - m).powi(2)).sum::<f64>() / 2.0).sqrt();
        assert!((js["pooled"]["gap_points"].as_f64().unwrap() - m).abs() < 1e-9);
        assert!((js["pooled"]["gap_sd"].as_f64().unwrap() - sd).abs() < 1e-9);
        assert!((js["pooled"]["gap_se"].as_f64().unwrap() - sd / 3f64.sqrt()).abs() < 1e-9);
        let md = seeds_md(&runs, &st);
        for r in &runs {
            assert!(md.contains(&format!("| {} |", r.seed)), "{md}");
        }
        let (k, n) = successes(
            &runs
                .iter()
                .flat_map(|r| r.records.clone())
                .collect::<Vec<_>>(),
            EvalStrategy::Nbv,
        );
        assert!(md.contains(&format!("| **all** | {k}/{n} (")), "{md}");
    }

    #[test]
    fn sign_test_of_known_splits() {
        let p = |a, b| {
            sign_test_p(&Paired {
                only_first: a,
                only_second: b,
                both: 7,
                neither: 3,
            })
        };
        // Exact values: 2·Σ_{i≤k} C(n, i)/2ⁿ.
        assert_eq!(p(0, 0), 1.0);
        assert_eq!(p(1, 1), 1.0);
        assert!((p(5, 0) - 0.0625).abs() < 1e-12);
        assert!((p(3, 10) - 0.092_285_156_25).abs() < 1e-12);
        assert!((p(30, 21) - 0.262_437_535_711).abs() < 1e-9);
        // Large n stays finite (no 2⁻ⁿ underflow at the start of the sum).
        assert!((p(600, 500) - 0.002_819_544_991).abs() < 1e-9);
        assert_eq!(p(30, 21), p(21, 30));
    }

    #[test]
    fn seeds_pair_every_other_strategy_against_nbv() {
        let objs: Vec<String> = ["mug1", "coke"].iter().map(|s| s.to_string()).collect();
        let st = [
            EvalStrategy::Nbv,
            EvalStrategy::SafetyOnly,
            EvalStrategy::Random,
        ];
        let runs: Vec<SeedRun> = [3u64, 4]
            .iter()
            .map(|&seed| SeedRun {
                seed,
                records: run_plan(&objs, 3, &st, &[T], seed, 2, fake, |_| {}),
            })
            .collect();
        let js = seeds_json(&runs, &st, 1.0);
        let all: Vec<TrialRecord> = runs.iter().flat_map(|r| r.records.clone()).collect();
        let md = seeds_md(&runs, &st);
        for other in [EvalStrategy::SafetyOnly, EvalStrategy::Random] {
            let p = paired(&all, EvalStrategy::Nbv, other);
            assert_eq!(p.only_first + p.only_second + p.both + p.neither, 12);
            let o = &js["pooled"]["against_nbv"][other.name()];
            assert_eq!(o["paired"], serde_json::json!(p));
            assert_eq!(o["sign_test_p"].as_f64().unwrap(), sign_test_p(&p));
            let line = format!(
                "| {} | {} | {} | {} | {} |",
                other.name(),
                p.only_first,
                p.only_second,
                p.both,
                p.neither
            );
            assert!(md.contains(&line), "{md}");
        }
        assert!(js["pooled"]["against_nbv"].get("nbv").is_none());
        // Without nbv there is nothing to pair against.
        let st2 = [EvalStrategy::Random, EvalStrategy::SafetyOnly];
        assert!(
            seeds_json(&runs, &st2, 1.0)["pooled"]
                .get("against_nbv")
                .is_none()
        );
        let md2 = seeds_md(&runs, &st2);
        assert!(!md2.contains("Paired against nbv"), "{md2}");
        // Nor a note on a gap it did not compute.
        assert!(!md2.contains("pooled gap"), "{md2}");
        assert!(md2.contains("\n\nPaper (real robot)"), "{md2}");
        assert!(md.contains("pooled gap"), "{md}");
    }

    #[test]
    fn gap_spread_of_known_values() {
        let (m, sd, se) = spread_of(&[10.0, 20.0]);
        assert_eq!(m, 15.0);
        assert!((sd - 50f64.sqrt()).abs() < 1e-12);
        assert!((se - 5.0).abs() < 1e-12);
        let (m, sd, se) = spread_of(&[7.0]);
        assert_eq!(m, 7.0);
        assert!(sd.is_nan() && se.is_nan());
    }
}
