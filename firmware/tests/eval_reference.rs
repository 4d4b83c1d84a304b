//! The committed reference evaluation, `firmware/eval-reference/seed-S/
//! trials.csv`: the rows of `gazegrasp eval --seeds 1-20` under the defaults
//! (nbv and random, the 14 objects × 4 trials), without the machine's
//! `trial_ms`. A change is judged by pairing its own run against them
//! (`gazegrasp compare --before firmware/eval-reference --after DIR`), so
//! they must be whole and must be what the code does now:
//!
//! - every seed holds each object × trial once per strategy, under the trial
//!   seed `eval` derives from (base seed, object, trial), and random is held
//!   to nbv's views per phase on the same trial;
//! - one of them, run again through the binary and paired by `compare`, is
//!   the same row for row, and the reference's `settings.json` names the
//!   settings that run was made with (the defaults) and the trials it holds.
//!
//! After a change that is meant to change trials, regenerate them as
//! `firmware/eval-reference/README.md` says, and say in the commit why.

use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use gazegrasp_firmware::eval::{EvalStrategy, read_trials_csv, trial_seed};

const SEEDS: std::ops::RangeInclusive<u64> = 1..=20;
const OBJECTS: usize = 14;
const TRIALS: u32 = 4;

fn reference() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("eval-reference")
}

/// Runs the binary with `args`; it must exit 0 (its stderr otherwise).
fn gazegrasp(args: &[&OsStr]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_gazegrasp"))
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

#[test]
fn every_reference_seed_is_whole_and_random_is_held_to_nbvs_views() {
    let mut objects = std::collections::BTreeSet::new();
    for s in SEEDS {
        let path = reference().join(format!("seed-{s}/trials.csv"));
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            !text.lines().next().unwrap_or("").contains("trial_ms"),
            "{}: the reference keeps no machine times",
            path.display()
        );
        let rows = read_trials_csv(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(rows.len(), OBJECTS * TRIALS as usize * 2, "seed {s}");
        let mut by_trial: BTreeMap<(String, u32), BTreeMap<&'static str, _>> = BTreeMap::new();
        for r in &rows {
            assert_eq!(
                r.spec.seed,
                trial_seed(s, &r.spec.object, r.spec.trial),
                "seed {s}: {}#{}",
                r.spec.object,
                r.spec.trial
            );
            assert!(r.spec.trial < TRIALS);
            assert_ne!(r.outcome.verdict, "error", "seed {s}: {}", r.outcome.reason);
            assert_eq!(r.outcome.success, r.outcome.verdict == "success");
            let prev = by_trial
                .entry((r.spec.object.clone(), r.spec.trial))
                .or_default()
                .insert(r.spec.strategy.name(), r);
            assert!(
                prev.is_none(),
                "seed {s}: {}#{} twice",
                r.spec.object,
                r.spec.trial
            );
        }
        assert_eq!(by_trial.len(), OBJECTS * TRIALS as usize, "seed {s}");
        objects.extend(by_trial.keys().map(|(o, _)| o.clone()));
        for ((object, trial), m) in &by_trial {
            let (nbv, random) = (m["nbv"], m["random"]);
            assert_eq!(nbv.spec.strategy, EvalStrategy::Nbv);
            assert_eq!(nbv.spec.budget, None);
            assert_eq!(
                random.spec.budget,
                Some((nbv.outcome.views_phase1, nbv.outcome.views_phase2)),
                "seed {s}: {object}#{trial}"
            );
        }
    }
    // settings.json names the trials the seeds hold.
    let set = reference_settings();
    let names: Vec<&str> = objects.iter().map(String::as_str).collect();
    let listed: Vec<&str> = set["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o.as_str().unwrap())
        .collect();
    assert_eq!(listed, names);
    assert_eq!(set["trials"], TRIALS);
    assert_eq!(set["strategies"], serde_json::json!(["nbv", "random"]));
    let seeds: Vec<u64> = SEEDS.collect();
    assert_eq!(set["seeds"], serde_json::json!(seeds));
}

/// The reference's `settings.json`.
fn reference_settings() -> serde_json::Value {
    let path = reference().join("settings.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_reference_trial_run_again_is_the_same_row() {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("eval-reference-rerun");
    let _ = std::fs::remove_dir_all(&out);
    // glass2 trial 0 of seed 1: the shortest pair of the reference (two views
    // and one safety view each).
    gazegrasp(&[
        "eval".as_ref(),
        "--objects".as_ref(),
        "glass2".as_ref(),
        "--trials".as_ref(),
        "1".as_ref(),
        "--seed".as_ref(),
        "1".as_ref(),
        "--jobs".as_ref(),
        "1".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let seed1 = reference().join("seed-1");
    let cmp = gazegrasp(&[
        "compare".as_ref(),
        "--json".as_ref(),
        "--before".as_ref(),
        seed1.as_os_str(),
        "--after".as_ref(),
        out.as_os_str(),
    ]);
    let c: serde_json::Value = serde_json::from_slice(&cmp.stdout).unwrap();
    assert_eq!(c["paired"], 2, "{c}");
    assert_eq!(c["only_after"], 0, "{c}");
    for s in c["strategies"].as_array().unwrap() {
        assert_eq!(
            s["rows_changed"], 0,
            "the reference is stale: regenerate it (firmware/eval-reference/README.md); {s}"
        );
    }
    // The reference was made under the defaults this run used. The rig's
    // fingerprint is left out: a new option of the setup changes it and no
    // row (the rows above are what checks those).
    assert_eq!(c["settings"]["before_files"], 1, "{c}");
    let differ: Vec<&serde_json::Value> = c["settings"]["differ"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|d| d["key"] != "rig_id")
        .collect();
    assert!(
        differ.is_empty(),
        "the reference's settings.json differs from the defaults: {differ:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}
