//! `gazegrasp compare`: two evaluations of the same trials, paired trial by
//! trial. How a change to the planner or the controller is judged: a
//! strategy's total moves by a few trials from any change, and only the
//! pairing says how many trials it gained and lost, whether that split is
//! more uneven than chance (the sign test), and how far nbv's gap over
//! random moved seed by seed.
//!
//! A trial is the same in both evaluations when its object, trial index,
//! strategy, trial seed, α and β are; each side's `trials.csv` files are its
//! groups (one a base seed, as `eval --seeds` writes them), and the gap is
//! compared group by group, on the paired trials only.

use std::collections::{BTreeMap, HashMap};

use serde::Serialize;

use crate::eval::{EvalStrategy, Paired, TrialRecord, TrialSpec, sign_test_p};

/// One `trials.csv`: a base seed's trials (or any set of them).
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    /// Where it came from (a path, or a seed directory's name).
    pub label: String,
    /// Its rows.
    pub records: Vec<TrialRecord>,
}

/// Why two evaluations cannot be compared.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CompareError {
    /// One side has the same trial twice, so pairing would be ambiguous.
    Duplicate {
        /// `before` or `after`.
        side: &'static str,
        /// The trial, as `object#trial strategy seed`.
        trial: String,
        /// The groups holding it.
        groups: (String, String),
    },
    /// No trial is in both.
    NothingPaired,
}

impl core::fmt::Display for CompareError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CompareError::Duplicate {
                side,
                trial,
                groups,
            } => write!(
                f,
                "the {side} side has trial {trial} twice ({} and {}): pairing is ambiguous",
                groups.0, groups.1
            ),
            CompareError::NothingPaired => {
                write!(
                    f,
                    "no trial is in both evaluations (object, trial, strategy, seed, α, β; \
                     `--across-settings` pairs them without α and β)"
                )
            }
        }
    }
}

impl std::error::Error for CompareError {}

/// One strategy's trials, before and after.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StrategyDelta {
    /// The strategy's name.
    pub strategy: &'static str,
    /// Its paired trials.
    pub trials: usize,
    /// Successes before.
    pub before: usize,
    /// Successes after.
    pub after: usize,
    /// Rows that differ in any column but `trial_ms`.
    pub rows_changed: usize,
    /// Rows whose verdict differs.
    pub verdicts_changed: usize,
    /// Trials that lift after and not before.
    pub gained: usize,
    /// Trials that lift before and not after.
    pub lost: usize,
    /// The exact two-sided sign test of gained against lost.
    pub sign_test_p: f64,
    /// Verdict counts before.
    pub verdicts_before: BTreeMap<String, usize>,
    /// Verdict counts after.
    pub verdicts_after: BTreeMap<String, usize>,
}

/// Mean, sample s.d. and s.e. of the mean (the s.d. and s.e. are NaN for
/// fewer than two values).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Spread {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation.
    pub sd: f64,
    /// Standard error of the mean.
    pub se: f64,
}

impl Spread {
    /// The spread of `xs` (NaN mean when empty), as `eval --seeds` pools
    /// its per-seed gaps.
    pub fn of(xs: &[f64]) -> Spread {
        let (mean, sd, se) = crate::eval::spread_of(xs);
        Spread { mean, sd, se }
    }
}

/// nbv's gap over random (points), group by group, before and after.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GapDelta {
    /// The groups (of the before side) with paired nbv and random trials.
    pub groups: Vec<GroupGap>,
    /// The per-group gaps before.
    pub before: Spread,
    /// The per-group gaps after.
    pub after: Spread,
    /// After minus before, per group.
    pub change: Spread,
}

/// One group's gap.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GroupGap {
    /// The before side's group.
    pub label: String,
    /// nbv minus random, points, before.
    pub before: f64,
    /// The same after.
    pub after: f64,
}

/// A paired trial whose verdict changed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Flip {
    /// Object.
    pub object: String,
    /// Trial index.
    pub trial: u32,
    /// Strategy.
    pub strategy: &'static str,
    /// Trial seed.
    pub seed: u64,
    /// Verdict before.
    pub before: String,
    /// Verdict after.
    pub after: String,
}

/// The comparison ([`compare`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// Trials in both.
    pub paired: usize,
    /// Trials only the before side has.
    pub only_before: usize,
    /// Trials only the after side has.
    pub only_after: usize,
    /// Per strategy, in the order of [`EvalStrategy`].
    pub strategies: Vec<StrategyDelta>,
    /// The gap, when both sides paired nbv and random trials.
    pub gap: Option<GapDelta>,
    /// The paired trials whose verdict changed, in the before side's order.
    pub flips: Vec<Flip>,
}

/// What makes a trial of one side the same trial as one of the other.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Pairing {
    /// Object, trial, strategy, trial seed, α and β: a change of code
    /// under the same settings (the default).
    #[default]
    Settings,
    /// Object, trial, strategy and trial seed only: the same trials under
    /// other α or β (a calibration point against the reference). Each side
    /// must then hold each trial under one setting only.
    Trial,
}

type Key = (String, u32, EvalStrategy, u64, u32, u32);

fn key(r: &TrialRecord, by: Pairing) -> Key {
    let (alpha, beta) = match by {
        Pairing::Settings => (
            r.spec.thresholds.alpha.to_bits(),
            r.spec.thresholds.beta.to_bits(),
        ),
        Pairing::Trial => (0, 0),
    };
    (
        r.spec.object.clone(),
        r.spec.trial,
        r.spec.strategy,
        r.spec.seed,
        alpha,
        beta,
    )
}

fn index<'a>(
    side: &'static str,
    groups: &'a [Group],
    by: Pairing,
) -> Result<HashMap<Key, (usize, &'a TrialRecord)>, CompareError> {
    let mut m: HashMap<Key, (usize, &TrialRecord)> = HashMap::new();
    for (g, group) in groups.iter().enumerate() {
        for r in &group.records {
            if let Some((h, _)) = m.insert(key(r, by), (g, r)) {
                return Err(CompareError::Duplicate {
                    side,
                    trial: format!(
                        "{}#{} {} {}",
                        r.spec.object,
                        r.spec.trial,
                        r.spec.strategy.name(),
                        r.spec.seed
                    ),
                    groups: (groups[h].label.clone(), group.label.clone()),
                });
            }
        }
    }
    Ok(m)
}

/// The same row in every column but `trial_ms` (NaN p_collision equal to
/// NaN), and but α and β when paired across settings.
fn same_row(a: &TrialRecord, b: &TrialRecord, by: Pairing) -> bool {
    let (x, y) = (&a.outcome, &b.outcome);
    let spec = match by {
        Pairing::Settings => a.spec == b.spec,
        Pairing::Trial => {
            a.spec
                == TrialSpec {
                    thresholds: a.spec.thresholds,
                    ..b.spec.clone()
                }
        }
    };
    spec && x.success == y.success
        && x.views_phase1 == y.views_phase1
        && x.views_phase2 == y.views_phase2
        && x.grasp_views == y.grasp_views
        && (x.p_collision == y.p_collision || (x.p_collision.is_nan() && y.p_collision.is_nan()))
        && x.rejections == y.rejections
        && x.verdict == y.verdict
        && x.reason == y.reason
        && x.sim_s == y.sim_s
}

const ORDER: [EvalStrategy; 5] = [
    EvalStrategy::Nbv,
    EvalStrategy::Random,
    EvalStrategy::SafetyOnly,
    EvalStrategy::Full,
    EvalStrategy::Single,
];

/// Pairs `after`'s trials with `before`'s under the same α and β and
/// reports what changed.
pub fn compare(before: &[Group], after: &[Group]) -> Result<Comparison, CompareError> {
    compare_by(before, after, Pairing::Settings)
}

/// [`compare`], pairing the trials as `by` says.
pub fn compare_by(
    before: &[Group],
    after: &[Group],
    by: Pairing,
) -> Result<Comparison, CompareError> {
    let b = index("before", before, by)?;
    let a = index("after", after, by)?;
    // The paired trials in the before side's order: (group, before, after).
    let mut pairs: Vec<(usize, &TrialRecord, &TrialRecord)> = Vec::new();
    for (g, group) in before.iter().enumerate() {
        for r in &group.records {
            if let Some((_, ra)) = a.get(&key(r, by)) {
                pairs.push((g, r, ra));
            }
        }
    }
    if pairs.is_empty() {
        return Err(CompareError::NothingPaired);
    }
    let paired = pairs.len();
    let mut strategies = Vec::new();
    for st in ORDER {
        let ps: Vec<_> = pairs
            .iter()
            .filter(|(_, r, _)| r.spec.strategy == st)
            .collect();
        if ps.is_empty() {
            continue;
        }
        let mut d = StrategyDelta {
            strategy: st.name(),
            trials: ps.len(),
            before: 0,
            after: 0,
            rows_changed: 0,
            verdicts_changed: 0,
            gained: 0,
            lost: 0,
            sign_test_p: 1.0,
            verdicts_before: BTreeMap::new(),
            verdicts_after: BTreeMap::new(),
        };
        for (_, rb, ra) in ps {
            let (sb, sa) = (rb.outcome.success, ra.outcome.success);
            d.before += sb as usize;
            d.after += sa as usize;
            d.rows_changed += !same_row(rb, ra, by) as usize;
            d.verdicts_changed += (rb.outcome.verdict != ra.outcome.verdict) as usize;
            d.gained += (sa && !sb) as usize;
            d.lost += (sb && !sa) as usize;
            *d.verdicts_before
                .entry(rb.outcome.verdict.clone())
                .or_default() += 1;
            *d.verdicts_after
                .entry(ra.outcome.verdict.clone())
                .or_default() += 1;
        }
        d.sign_test_p = sign_test_p(&Paired {
            only_first: d.gained,
            only_second: d.lost,
            both: 0,
            neither: 0,
        });
        strategies.push(d);
    }
    // The gap, group by group, on the paired trials.
    let mut groups = Vec::new();
    for (g, group) in before.iter().enumerate() {
        let mut n = [[0usize; 2]; 2]; // [nbv, random] × [trials, successes before]
        let mut after_succ = [0usize; 2];
        for (_, rb, ra) in pairs.iter().filter(|(h, _, _)| *h == g) {
            let i = match rb.spec.strategy {
                EvalStrategy::Nbv => 0,
                EvalStrategy::Random => 1,
                _ => continue,
            };
            n[i][0] += 1;
            n[i][1] += rb.outcome.success as usize;
            after_succ[i] += ra.outcome.success as usize;
        }
        if n[0][0] == 0 || n[1][0] == 0 {
            continue;
        }
        let rate = |k: usize, t: usize| 100.0 * k as f64 / t as f64;
        groups.push(GroupGap {
            label: group.label.clone(),
            before: rate(n[0][1], n[0][0]) - rate(n[1][1], n[1][0]),
            after: rate(after_succ[0], n[0][0]) - rate(after_succ[1], n[1][0]),
        });
    }
    let gap = (!groups.is_empty()).then(|| {
        let bs: Vec<f64> = groups.iter().map(|g| g.before).collect();
        let as_: Vec<f64> = groups.iter().map(|g| g.after).collect();
        let ds: Vec<f64> = groups.iter().map(|g| g.after - g.before).collect();
        GapDelta {
            before: Spread::of(&bs),
            after: Spread::of(&as_),
            change: Spread::of(&ds),
            groups,
        }
    });
    let flips = pairs
        .iter()
        .filter(|(_, rb, ra)| rb.outcome.verdict != ra.outcome.verdict)
        .map(|(_, rb, ra)| Flip {
            object: rb.spec.object.clone(),
            trial: rb.spec.trial,
            strategy: rb.spec.strategy.name(),
            seed: rb.spec.seed,
            before: rb.outcome.verdict.clone(),
            after: ra.outcome.verdict.clone(),
        })
        .collect();
    Ok(Comparison {
        paired,
        only_before: b.len() - paired,
        only_after: a.len() - paired,
        strategies,
        gap,
        flips,
    })
}

fn verdicts(m: &BTreeMap<String, usize>) -> String {
    m.iter()
        .map(|(v, n)| format!("{v} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn pct(k: usize, n: usize) -> String {
    format!("{k}/{n} ({:.1} %)", 100.0 * k as f64 / n.max(1) as f64)
}

/// `x` to one decimal with its sign, without a "-0.0" for a float's noise.
fn signed(x: f64) -> String {
    let x = if x.abs() < 0.05 { 0.0 } else { x };
    format!("{x:+.1}")
}

fn spread(s: &Spread) -> String {
    if s.sd.is_nan() {
        signed(s.mean)
    } else {
        format!("{} (s.d. {:.1}, s.e. {:.1})", signed(s.mean), s.sd, s.se)
    }
}

/// The comparison as Markdown; with `list`, every flipped verdict too.
pub fn comparison_md(c: &Comparison, list: bool) -> String {
    let mut s = format!(
        "# Before and after, paired trial by trial\n\n{} trials paired; {} only before, {} only after.\n\n",
        c.paired, c.only_before, c.only_after
    );
    s.push_str("| strategy | before | after | gained | lost | sign test p | rows changed | verdicts changed |\n");
    s.push_str("|---|---|---|---|---|---|---|---|\n");
    for d in &c.strategies {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.3} | {} | {} |\n",
            d.strategy,
            pct(d.before, d.trials),
            pct(d.after, d.trials),
            d.gained,
            d.lost,
            d.sign_test_p,
            d.rows_changed,
            d.verdicts_changed
        ));
    }
    s.push('\n');
    for d in &c.strategies {
        s.push_str(&format!(
            "- {} verdicts: before {}; after {}\n",
            d.strategy,
            verdicts(&d.verdicts_before),
            verdicts(&d.verdicts_after)
        ));
    }
    if let Some(g) = &c.gap {
        s.push_str(&format!(
            "\nnbv's gap over random, points, over {} group(s): before {}, after {}; change {}\n\n",
            g.groups.len(),
            spread(&g.before),
            spread(&g.after),
            spread(&g.change)
        ));
        s.push_str("| group | gap before | gap after | change |\n|---|---|---|---|\n");
        for x in &g.groups {
            s.push_str(&format!(
                "| {} | {:.1} | {:.1} | {} |\n",
                x.label,
                x.before,
                x.after,
                signed(x.after - x.before)
            ));
        }
    }
    if list && !c.flips.is_empty() {
        s.push_str(
            "\n| object | trial | strategy | seed | before | after |\n|---|---|---|---|---|---|\n",
        );
        for f in &c.flips {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                f.object, f.trial, f.strategy, f.seed, f.before, f.after
            ));
        }
    }
    s
}

/// The `settings.json` keys that say how an evaluation was made, in the
/// order `eval` writes them. Which objects, trials, strategies and seeds
/// it ran are left out: the pairing itself reports what only one side has.
pub const SETTING_KEYS: [&str; 10] = [
    "alpha", "beta", "camera", "noise", "shadows", "quick", "planner", "types", "rig_id", "version",
];

/// One setting in which the two sides of a comparison differ.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct SettingDiff {
    /// Its `settings.json` key.
    pub key: &'static str,
    /// The before side's value (values, joined by ` / `, when its files
    /// disagree; `not recorded` when none has the key).
    pub before: String,
    /// The after side's value, likewise.
    pub after: String,
}

/// How the two sides' `settings.json` files compare.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct SettingsDelta {
    /// How many settings files the before side has.
    pub before_files: usize,
    /// How many settings files the after side has.
    pub after_files: usize,
    /// The settings that differ (none when a side has no file).
    pub differ: Vec<SettingDiff>,
}

/// A side's value of `key` over its settings files.
fn side_setting(files: &[serde_json::Value], key: &str) -> String {
    let mut values: Vec<String> = Vec::new();
    for f in files {
        let v = match f.get(key) {
            None => "not recorded".to_string(),
            Some(serde_json::Value::Null) => "none".to_string(),
            Some(serde_json::Value::String(s)) => s.clone(),
            Some(v) => v.to_string(),
        };
        if !values.contains(&v) {
            values.push(v);
        }
    }
    values.join(" / ")
}

/// The settings ([`SETTING_KEYS`]) in which the before side's settings
/// files and the after side's differ. When either side has none (runs
/// from before `eval` wrote them), nothing is compared.
pub fn settings_delta(before: &[serde_json::Value], after: &[serde_json::Value]) -> SettingsDelta {
    let mut differ = Vec::new();
    if !before.is_empty() && !after.is_empty() {
        for key in SETTING_KEYS {
            let (b, a) = (side_setting(before, key), side_setting(after, key));
            if b != a {
                differ.push(SettingDiff {
                    key,
                    before: b,
                    after: a,
                });
            }
        }
    }
    SettingsDelta {
        before_files: before.len(),
        after_files: after.len(),
        differ,
    }
}

/// [`SettingsDelta`] as Markdown: a line when the settings agree or cannot
/// be compared, a table of the differences otherwise.
pub fn settings_md(d: &SettingsDelta) -> String {
    let missing = |side: &str| {
        format!(
            "Settings: the {side} side has no settings.json (a run from before `eval` wrote one), \
             so its settings cannot be compared.\n"
        )
    };
    if d.before_files == 0 {
        return missing("before");
    }
    if d.after_files == 0 {
        return missing("after");
    }
    if d.differ.is_empty() {
        return "Settings: the same on both sides (settings.json).\n".to_string();
    }
    let mut s = String::from(
        "Settings that differ (settings.json): a row may change for them alone.\n\n\
         | setting | before | after |\n|---|---|---|\n",
    );
    for x in &d.differ {
        s.push_str(&format!("| {} | {} | {} |\n", x.key, x.before, x.after));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{Thresholds, TrialOutcome, TrialSpec, read_trials_csv, trials_csv};

    fn rec(object: &str, trial: u32, st: EvalStrategy, seed: u64, verdict: &str) -> TrialRecord {
        TrialRecord {
            spec: TrialSpec {
                object: object.into(),
                trial,
                strategy: st,
                seed,
                thresholds: Thresholds {
                    alpha: 0.1,
                    beta: 0.01,
                },
                budget: (st == EvalStrategy::Random).then_some((2, 3)),
            },
            outcome: TrialOutcome {
                success: verdict == "success",
                views_phase1: 2,
                views_phase2: 3,
                grasp_views: 2,
                p_collision: if verdict == "no_grasp" { f32::NAN } else { 0.0 },
                rejections: 0,
                verdict: verdict.into(),
                reason: format!("{verdict}, \"why\""),
                sim_s: 12.5,
                trial_ms: 900.0,
            },
        }
    }

    /// Two seeds of two objects, nbv and random; `flip` turns the listed
    /// (seed, object, strategy) rows' verdicts into the given ones.
    fn groups(flip: &[(u64, &str, EvalStrategy, &str)]) -> Vec<Group> {
        (1..=2u64)
            .map(|s| {
                let mut records = Vec::new();
                for (o, base) in [
                    ("mug1", ["success", "slip"]),
                    ("coke", ["success", "collision"]),
                ] {
                    for (st, v) in [EvalStrategy::Nbv, EvalStrategy::Random]
                        .into_iter()
                        .zip(base)
                    {
                        let v = flip
                            .iter()
                            .find(|f| f.0 == s && f.1 == o && f.2 == st)
                            .map_or(v, |f| f.3);
                        records.push(rec(o, 0, st, 100 * s + o.len() as u64, v));
                    }
                }
                Group {
                    label: format!("seed-{s}"),
                    records,
                }
            })
            .collect()
    }

    #[test]
    fn trials_under_other_settings_pair_only_across_settings() {
        let before = groups(&[]);
        // The same trials at α = 0.9, mug1's random trial of seed 1 lifting.
        let mut after = groups(&[(1, "mug1", EvalStrategy::Random, "success")]);
        for r in after.iter_mut().flat_map(|g| g.records.iter_mut()) {
            r.spec.thresholds.alpha = 0.9;
        }
        assert_eq!(compare(&before, &after), Err(CompareError::NothingPaired));
        let c = compare_by(&before, &after, Pairing::Trial).unwrap();
        assert_eq!((c.paired, c.only_before, c.only_after), (8, 0, 0));
        // α alone does not make a row changed; the flipped trial does.
        let rows: usize = c.strategies.iter().map(|d| d.rows_changed).sum();
        assert_eq!(rows, 1);
        let random = c
            .strategies
            .iter()
            .find(|d| d.strategy == "random")
            .unwrap();
        assert_eq!((random.gained, random.lost), (1, 0));
        assert_eq!(c.flips.len(), 1);
        // A side holding one trial under two settings cannot pair across them.
        let mut both = before.clone();
        both.extend(after.iter().cloned().map(|mut g| {
            g.label.push_str("-a0.9");
            g
        }));
        assert!(matches!(
            compare_by(&both, &after, Pairing::Trial),
            Err(CompareError::Duplicate { .. })
        ));
        assert!(compare_by(&both, &after, Pairing::Settings).is_ok());
    }

    #[test]
    fn an_evaluation_against_itself_changes_nothing() {
        let g = groups(&[]);
        let c = compare(&g, &g).unwrap();
        assert_eq!((c.paired, c.only_before, c.only_after), (8, 0, 0));
        for d in &c.strategies {
            assert_eq!(
                (d.gained, d.lost, d.rows_changed, d.verdicts_changed),
                (0, 0, 0, 0)
            );
            assert_eq!(d.sign_test_p, 1.0);
        }
        let gap = c.gap.unwrap();
        // nbv 2/2, random 0/2 in each seed: 100 points, no change.
        assert_eq!(gap.before.mean, 100.0);
        assert_eq!(gap.change.mean, 0.0);
        assert_eq!(gap.change.sd, 0.0);
        assert!(c.flips.is_empty());
    }

    #[test]
    fn gains_losses_and_the_gap_are_counted_per_pair_and_per_group() {
        let before = groups(&[]);
        let after = groups(&[
            (1, "mug1", EvalStrategy::Random, "success"),
            (2, "coke", EvalStrategy::Nbv, "slip"),
            (2, "coke", EvalStrategy::Random, "slip"),
        ]);
        let c = compare(&before, &after).unwrap();
        let nbv = &c.strategies[0];
        assert_eq!((nbv.strategy, nbv.before, nbv.after), ("nbv", 4, 3));
        assert_eq!((nbv.gained, nbv.lost, nbv.verdicts_changed), (0, 1, 1));
        let rnd = &c.strategies[1];
        assert_eq!((rnd.before, rnd.after, rnd.gained, rnd.lost), (0, 1, 1, 0));
        // A collision that became a slip changes a row, not a success.
        assert_eq!((rnd.rows_changed, rnd.verdicts_changed), (2, 2));
        assert_eq!(rnd.verdicts_after.get("slip"), Some(&2));
        let gap = c.gap.as_ref().unwrap();
        assert_eq!(gap.groups[0].after, 50.0); // seed 1: nbv 2/2, random 1/2
        assert_eq!(gap.groups[1].after, 50.0); // seed 2: nbv 1/2, random 0/2
        assert_eq!(gap.change.mean, -50.0);
        assert_eq!(c.flips.len(), 3);
        assert_eq!(c.flips[0].before, "slip");
        assert_eq!(c.flips[0].after, "success");
        let md = comparison_md(&c, true);
        assert!(
            md.contains("| nbv | 4/4 (100.0 %) | 3/4 (75.0 %) | 0 | 1 |"),
            "{md}"
        );
        assert!(md.contains("| seed-2 | 100.0 | 50.0 | -50.0 |"), "{md}");
    }

    #[test]
    fn unpaired_trials_are_counted_and_duplicates_refused() {
        let before = groups(&[]);
        let mut after = groups(&[]);
        after[1].records.truncate(1);
        let c = compare(&before, &after).unwrap();
        assert_eq!((c.paired, c.only_before, c.only_after), (5, 3, 0));
        // The same trial in two files of one side cannot be paired.
        let dup = vec![before[0].clone(), before[0].clone()];
        match compare(&dup, &after) {
            Err(CompareError::Duplicate { side, .. }) => assert_eq!(side, "before"),
            other => panic!("expected a duplicate, got {other:?}"),
        }
        let none: Vec<Group> = vec![Group {
            label: "x".into(),
            records: vec![rec("jug", 3, EvalStrategy::Nbv, 1, "slip")],
        }];
        assert_eq!(compare(&before, &none), Err(CompareError::NothingPaired));
    }

    #[test]
    fn the_csv_reads_back_as_it_was_written() {
        let recs = groups(&[])[0].records.clone();
        for with_times in [false, true] {
            let back = read_trials_csv(&trials_csv(&recs, with_times)).unwrap();
            assert_eq!(back.len(), recs.len());
            for (a, b) in recs.iter().zip(&back) {
                assert!(same_row(a, b, Pairing::Settings), "{a:?} != {b:?}");
                assert_eq!(b.outcome.trial_ms, if with_times { 900.0 } else { 0.0 });
            }
        }
        // CRLF line ends and reordered columns read the same.
        let text = trials_csv(&recs, false).replace('\n', "\r\n");
        assert_eq!(read_trials_csv(&text).unwrap().len(), recs.len());
        let mut lines: Vec<String> = trials_csv(&recs[..1], false)
            .lines()
            .map(String::from)
            .collect();
        let swap = |l: &str| {
            let (a, b) = l.split_once(',').unwrap();
            format!("{},{a}", b)
        };
        lines = lines.iter().map(|l| swap(l)).collect();
        // Only the first column moved (the reason's comma is further on).
        let back = read_trials_csv(&lines.join("\n")).unwrap();
        assert_eq!(back[0].spec.object, "mug1");
    }

    #[test]
    fn a_malformed_csv_names_its_line() {
        let recs = groups(&[])[0].records.clone();
        let good = trials_csv(&recs, false);
        let no_col = good.replacen("verdict,", "verdikt,", 1);
        let e = read_trials_csv(&no_col).unwrap_err();
        assert_eq!(e.line, 1);
        assert!(e.what.contains("verdict"), "{e}");
        let mut lines: Vec<&str> = good.lines().collect();
        let bad = lines[3]
            .replacen(",nbv,", ",nvb,", 1)
            .replacen(",random,", ",rnd,", 1);
        lines[3] = &bad;
        let e = read_trials_csv(&lines.join("\n")).unwrap_err();
        assert_eq!(e.line, 4, "{e}");
        assert!(e.to_string().starts_with("line 4: strategy"), "{e}");
        let short: String = good
            .lines()
            .take(2)
            .map(|l| format!("{l}\n"))
            .collect::<String>()
            + "mug1,0\n";
        assert!(read_trials_csv(&short).is_err());
    }

    #[test]
    fn settings_differences_are_the_recorded_settings_that_changed() {
        let base = serde_json::json!({
            "objects": ["mug1"], "trials": 4, "strategies": ["nbv", "random"],
            "seeds": [1], "alpha": [0.1], "beta": [0.01], "camera": "vga",
            "noise": true, "shadows": false, "quick": false, "planner": null,
            "types": "all", "rig_id": "00aa", "version": "0.1.0"
        });
        // Other objects or seeds are the pairing's business, not a setting.
        let mut other_seed = base.clone();
        other_seed["seeds"] = serde_json::json!([2, 3]);
        other_seed["objects"] = serde_json::json!(["glass2"]);
        let d = settings_delta(std::slice::from_ref(&base), &[other_seed.clone()]);
        assert!(d.differ.is_empty(), "{d:?}");
        assert!(settings_md(&d).contains("the same on both sides"));

        let mut shadows = base.clone();
        shadows["shadows"] = serde_json::json!(true);
        shadows["planner"] = serde_json::json!("com_sigma=0");
        shadows["rig_id"] = serde_json::json!("00bb");
        let d = settings_delta(std::slice::from_ref(&base), std::slice::from_ref(&shadows));
        let keys: Vec<&str> = d.differ.iter().map(|x| x.key).collect();
        assert_eq!(keys, ["shadows", "planner", "rig_id"]);
        assert_eq!(
            (d.differ[1].before.as_str(), d.differ[1].after.as_str()),
            ("none", "com_sigma=0")
        );
        let md = settings_md(&d);
        assert!(md.contains("| shadows | false | true |"), "{md}");

        // A side whose files disagree shows each value; a key a file lacks
        // is not recorded.
        let mut alpha = base.clone();
        alpha["alpha"] = serde_json::json!([0.9]);
        let mut old = base.clone();
        old.as_object_mut().unwrap().remove("shadows");
        let d = settings_delta(&[base.clone(), other_seed], &[alpha, old]);
        let alpha_diff = d.differ.iter().find(|x| x.key == "alpha").unwrap();
        assert_eq!(
            (alpha_diff.before.as_str(), alpha_diff.after.as_str()),
            ("[0.1]", "[0.9] / [0.1]")
        );
        let sh = d.differ.iter().find(|x| x.key == "shadows").unwrap();
        assert_eq!(sh.after, "false / not recorded");

        // Nothing to compare with a side that records no settings.
        let d = settings_delta(&[], std::slice::from_ref(&base));
        assert!(d.differ.is_empty());
        assert_eq!((d.before_files, d.after_files), (0, 1));
        assert!(settings_md(&d).contains("the before side has no settings.json"));
        let d = settings_delta(std::slice::from_ref(&base), &[]);
        assert!(settings_md(&d).contains("the after side has no settings.json"));
    }
}
