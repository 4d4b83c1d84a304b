//! `gazegrasp eval` end to end, through the built binary, on small plans in
//! the `--quick` configuration (2 objects × 2 trials): the CSV does not depend
//! on the number of threads, the random baseline gets nbv's per-phase views,
//! the table and the summary agree with the CSV, a malformed scene file in
//! `--scene-dir` is reported and skipped, an α sweep writes one set of
//! outputs per setting, and `--seeds` writes each seed's outputs as `--seed`
//! would and pools them (`seeds.json`) as the per-seed figures add up.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use gazegrasp_firmware::eval::trial_seed;

fn scratch(name: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("eval-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn eval(args: &[&str], out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gazegrasp"))
        .arg("eval")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Splits one CSV line (fields with commas or quotes are quoted, `""`
/// inside).
fn split_csv(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            (c, _) => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// Rows of a trials.csv as column → value maps.
fn rows(csv: &str) -> Vec<BTreeMap<String, String>> {
    let mut lines = csv.lines();
    let head = split_csv(lines.next().unwrap());
    lines
        .map(|l| {
            let f = split_csv(l);
            assert_eq!(f.len(), head.len(), "{l}");
            head.iter().cloned().zip(f).collect()
        })
        .collect()
}

/// The CSV without its last column (`trial_ms`, wall clock).
fn without_times(csv: &str) -> String {
    csv.lines()
        .map(|l| {
            let mut f = split_csv(l);
            f.pop();
            f.join("|")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

const SMALL: &[&str] = &[
    "--objects",
    "rennie,coke",
    "--trials",
    "2",
    "--strategies",
    "nbv,random",
    "--seed",
    "5",
    "--quick",
];

/// The small evaluation on one thread, run once for the tests that read it.
fn small_one_job() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = scratch("small-j1");
        let mut args = SMALL.to_vec();
        args.extend(["--jobs", "1"]);
        let o = eval(&args, &d);
        assert!(o.status.success(), "{}", stderr(&o));
        d
    })
}

#[test]
fn eval_csv_is_identical_across_job_counts() {
    let a = small_one_job();
    let b = scratch("small-j2");
    let mut args = SMALL.to_vec();
    args.extend(["--jobs", "2"]);
    let o = eval(&args, &b);
    assert!(o.status.success(), "{}", stderr(&o));
    let ca = std::fs::read_to_string(a.join("trials.csv")).unwrap();
    let cb = std::fs::read_to_string(b.join("trials.csv")).unwrap();
    assert!(ca.lines().next().unwrap().ends_with(",trial_ms"));
    assert_eq!(without_times(&ca), without_times(&cb));
    // Plan order: objects as given, trials ascending, strategies as given.
    let r = rows(&ca);
    let keys: Vec<(String, String, String)> = r
        .iter()
        .map(|x| {
            (
                x["object"].clone(),
                x["trial"].clone(),
                x["strategy"].clone(),
            )
        })
        .collect();
    let mut want = Vec::new();
    for o in ["rennie", "coke"] {
        for t in ["0", "1"] {
            for s in ["nbv", "random"] {
                want.push((o.to_string(), t.to_string(), s.to_string()));
            }
        }
    }
    assert_eq!(keys, want);
}

#[test]
fn eval_seeds_and_random_budget_follow_nbv() {
    let d = small_one_job();
    let r = rows(&std::fs::read_to_string(d.join("trials.csv")).unwrap());
    for pair in r.chunks(2) {
        let (nbv, rnd) = (&pair[0], &pair[1]);
        assert_eq!(nbv["strategy"], "nbv");
        assert_eq!(rnd["strategy"], "random");
        // Both strategies see the same object pose: the seed of (5, object, trial).
        let t: u32 = nbv["trial"].parse().unwrap();
        let seed = trial_seed(5, &nbv["object"], t).to_string();
        assert_eq!(nbv["seed"], seed);
        assert_eq!(rnd["seed"], seed);
        // Random is held to nbv's views per phase on the same object and trial.
        assert_eq!(nbv["budget_phase1"], "");
        assert_eq!(rnd["budget_phase1"], nbv["views_phase1"]);
        assert_eq!(rnd["budget_phase2"], nbv["views_phase2"]);
        if !rnd["p_collision"].is_empty() {
            // It reached a decision: phase 2 exactly the budget, phase 1 at least.
            assert_eq!(rnd["views_phase2"], rnd["budget_phase2"], "{rnd:?}");
            let v1: u32 = rnd["views_phase1"].parse().unwrap();
            let b1: u32 = rnd["budget_phase1"].parse().unwrap();
            assert!(v1 >= b1, "{rnd:?}");
        }
    }
}

fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

#[test]
fn eval_table_and_summary_agree_with_the_csv() {
    let d = small_one_job();
    let r = rows(&std::fs::read_to_string(d.join("trials.csv")).unwrap());
    let js: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    let top: Vec<&String> = js.as_object().unwrap().keys().collect();
    assert_eq!(top, ["elapsed_s", "strategies"]);
    assert!(js["elapsed_s"].as_f64().unwrap() > 0.0);
    let table = std::fs::read_to_string(d.join("table1.md")).unwrap();
    for st in ["nbv", "random"] {
        let mine: Vec<_> = r.iter().filter(|x| x["strategy"] == st).collect();
        let s = &js["strategies"][st];
        assert_eq!(s["trials"].as_u64().unwrap() as usize, mine.len());
        let succ: Vec<f64> = mine.iter().map(|x| x["success"].parse().unwrap()).collect();
        let rate = mean(&succ).unwrap();
        assert!((s["success_rate"].as_f64().unwrap() - rate).abs() < 1e-12);
        // Grasp views average over the trials that fixed a grasp.
        let gv: Vec<f64> = mine
            .iter()
            .map(|x| x["grasp_views"].parse().unwrap())
            .filter(|&v: &f64| v > 0.0)
            .collect();
        match mean(&gv) {
            Some(m) => assert!((s["grasp_views"].as_f64().unwrap() - m).abs() < 1e-12),
            None => assert!(s["grasp_views"].is_null()),
        }
        let pc: Vec<f64> = mine
            .iter()
            .filter(|x| !x["p_collision"].is_empty())
            .map(|x| x["p_collision"].parse().unwrap())
            .collect();
        match mean(&pc) {
            Some(m) => assert!((s["mean_p_collision"].as_f64().unwrap() - m).abs() < 1e-5),
            None => assert!(s["mean_p_collision"].is_null()),
        }
        // The overall row of the table carries the same rate.
        let overall = table
            .lines()
            .find(|l| l.starts_with("| **overall**"))
            .unwrap();
        assert!(overall.contains(&format!("**{rate:.2}**")), "{overall}");
    }
    // One table row per object, with that object's rates and phase-1 views.
    for obj in ["rennie", "coke"] {
        let line = table
            .lines()
            .find(|l| l.starts_with(&format!("| {obj} |")))
            .unwrap_or_else(|| panic!("no row for {obj}: {table}"));
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let of = |st: &str| -> Vec<&BTreeMap<String, String>> {
            r.iter()
                .filter(|x| x["object"] == obj && x["strategy"] == st)
                .collect()
        };
        let v1: Vec<f64> = of("nbv")
            .iter()
            .map(|x| x["views_phase1"].parse().unwrap())
            .collect();
        assert_eq!(cells[2], format!("{:.2}", mean(&v1).unwrap()), "{line}");
        for (i, st) in ["nbv", "random"].iter().enumerate() {
            let s: Vec<f64> = of(st)
                .iter()
                .map(|x| x["success"].parse().unwrap())
                .collect();
            assert_eq!(cells[4 + i], format!("{:.2}", mean(&s).unwrap()), "{line}");
        }
    }
    let svg = std::fs::read_to_string(d.join("success.svg")).unwrap();
    assert!(svg.starts_with("<svg"));
    for word in ["rennie", "coke", "nbv", "random"] {
        assert!(svg.contains(word), "success.svg lacks {word}");
    }
    // settings.json says what the run was made with.
    let set: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("settings.json")).unwrap()).unwrap();
    assert_eq!(set["objects"], serde_json::json!(["rennie", "coke"]));
    assert_eq!(set["strategies"], serde_json::json!(["nbv", "random"]));
    assert_eq!(set["trials"], 2);
    assert_eq!(set["seeds"], serde_json::json!([5]));
    assert_eq!(set["alpha"], serde_json::json!([0.1]));
    assert_eq!(set["beta"], serde_json::json!([0.01]));
    // --quick is the decimated camera, and no shadows were asked for.
    assert_eq!(set["camera"], "qvga");
    assert_eq!(
        (&set["quick"], &set["shadows"]),
        (&true.into(), &false.into())
    );
    assert!(set["planner"].is_null());
    assert_eq!(set["rig_id"].as_str().unwrap().len(), 16);
}

#[test]
fn settings_name_the_shadows_and_planner_options_of_the_run() {
    let d = scratch("settings");
    let o = eval(
        &[
            "--objects",
            "rennie",
            "--trials",
            "1",
            "--strategies",
            "nbv",
            "--quick",
            "--shadows",
            "on",
            "--planner",
            "com_sigma=0",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let set: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("settings.json")).unwrap()).unwrap();
    assert_eq!(set["shadows"], true);
    assert_eq!(set["planner"], "com_sigma=0");
    // Another setup, another fingerprint.
    let base: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(small_one_job().join("settings.json")).unwrap(),
    )
    .unwrap();
    assert_ne!(set["rig_id"], base["rig_id"]);
    let bad = eval(&["--objects", "rennie", "--quick", "--shadows", "yes"], &d);
    assert!(
        !bad.status.success() && stderr(&bad).contains("shadows"),
        "{}",
        stderr(&bad)
    );
}

#[test]
fn eval_scene_dir_skips_a_malformed_scene_and_sweeps_alpha() {
    let d = scratch("scenes");
    let scenes = d.join("scenes");
    std::fs::create_dir_all(&scenes).unwrap();
    std::fs::write(
        scenes.join("a_box.toml"),
        "[[object]]\nbuiltin = \"rennie\"\nposition = [0.0, 0.0]\n",
    )
    .unwrap();
    std::fs::write(scenes.join("b_broken.toml"), "[[object]\nbuiltin = \n").unwrap();
    std::fs::write(
        scenes.join("c_unknown_key.toml"),
        "[[object]]\nbuiltin = \"coke\"\ncolour = \"red\"\n",
    )
    .unwrap();
    std::fs::write(scenes.join("notes.txt"), "not a scene").unwrap();
    let out = d.join("out");
    let o = eval(
        &[
            "--scene-dir",
            scenes.to_str().unwrap(),
            "--trials",
            "1",
            "--strategies",
            "single",
            "--alpha",
            "0.1,0.5",
            "--quick",
            "--jobs",
            "2",
        ],
        &out,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("b_broken.toml"), "{e}");
    assert!(e.contains("c_unknown_key.toml"), "{e}");
    assert!(!e.contains("notes.txt"), "{e}");
    let skipped = std::fs::read_to_string(out.join("skipped.txt")).unwrap();
    assert_eq!(skipped.lines().count(), 2, "{skipped}");
    // The good scene was evaluated under both α values, and only it.
    let r = rows(&std::fs::read_to_string(out.join("trials.csv")).unwrap());
    let got: Vec<(String, String)> = r
        .iter()
        .map(|x| (x["object"].clone(), x["alpha"].clone()))
        .collect();
    assert_eq!(
        got,
        [
            ("a_box".to_string(), "0.1".to_string()),
            ("a_box".into(), "0.5".into())
        ]
    );
    assert!(r.iter().all(|x| x["verdict"] != "error"), "{r:?}");
    let cal = std::fs::read_to_string(out.join("calibration.md")).unwrap();
    assert_eq!(
        cal.lines().filter(|l| l.starts_with("| 0.")).count(),
        2,
        "{cal}"
    );
    // β is the default (0.01).
    for sub in ["a0.1_b0.01", "a0.5_b0.01"] {
        for f in ["trials.csv", "table1.md", "success.svg", "summary.json"] {
            assert!(out.join(sub).join(f).is_file(), "{sub}/{f}");
        }
    }
}

#[test]
fn eval_over_seeds_keeps_each_seed_and_pools_them() {
    let single = small_one_job();
    let d = scratch("seeds");
    // SMALL without its `--seed 5`.
    let mut args: Vec<&str> = Vec::new();
    let mut it = SMALL.iter();
    while let Some(a) = it.next() {
        if *a == "--seed" {
            it.next();
        } else {
            args.push(a);
        }
    }
    args.extend(["--seeds", "5-6", "--jobs", "2"]);
    let o = eval(&args, &d);
    assert!(o.status.success(), "{}", stderr(&o));
    // Seed 5's outputs are those of `--seed 5` alone.
    let one = std::fs::read_to_string(single.join("trials.csv")).unwrap();
    let five = std::fs::read_to_string(d.join("seed-5/trials.csv")).unwrap();
    assert_eq!(without_times(&one), without_times(&five));
    let six = std::fs::read_to_string(d.join("seed-6/trials.csv")).unwrap();
    assert_ne!(without_times(&five), without_times(&six));
    for s in ["seed-5", "seed-6"] {
        for f in ["table1.md", "summary.json", "success.svg", "progress.csv"] {
            assert!(d.join(s).join(f).is_file(), "{s}/{f}");
        }
    }
    // The pooled figures are the per-seed ones added up.
    let js: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("seeds.json")).unwrap()).unwrap();
    assert_eq!(js["seeds"], serde_json::json!([5, 6]));
    let mut won = BTreeMap::new();
    let mut gaps = Vec::new();
    for (i, csv) in [&five, &six].iter().enumerate() {
        let r = rows(csv);
        let per = &js["per_seed"][i];
        let mut k = BTreeMap::new();
        for st in ["nbv", "random"] {
            let n = r.iter().filter(|x| x["strategy"] == st).count();
            let s = r
                .iter()
                .filter(|x| x["strategy"] == st && x["success"] == "1")
                .count();
            assert_eq!(
                per["strategies"][st]["trials"].as_u64().unwrap() as usize,
                n
            );
            assert_eq!(
                per["strategies"][st]["successes"].as_u64().unwrap() as usize,
                s
            );
            k.insert(st, (s, n));
            *won.entry(st).or_insert(0) += s;
        }
        // Paired: only nbv − only random = nbv's successes − random's.
        let p = &per["paired"];
        let (a, b) = (
            p["only_first"].as_i64().unwrap(),
            p["only_second"].as_i64().unwrap(),
        );
        assert_eq!(a - b, k["nbv"].0 as i64 - k["random"].0 as i64);
        let all = p["only_first"].as_u64().unwrap()
            + p["only_second"].as_u64().unwrap()
            + p["both"].as_u64().unwrap()
            + p["neither"].as_u64().unwrap();
        assert_eq!(all as usize, k["nbv"].1);
        let g = 100.0 * (k["nbv"].0 as f64 - k["random"].0 as f64) / k["nbv"].1 as f64;
        assert!((per["gap_points"].as_f64().unwrap() - g).abs() < 1e-9);
        gaps.push(g);
    }
    let pooled = &js["pooled"];
    for st in ["nbv", "random"] {
        assert_eq!(
            pooled["strategies"][st]["successes"].as_u64().unwrap() as usize,
            won[st]
        );
    }
    let m = (gaps[0] + gaps[1]) / 2.0;
    assert!((pooled["gap_points"].as_f64().unwrap() - m).abs() < 1e-9);
    let sd = ((gaps[0] - m).powi(2) + (gaps[1] - m).powi(2)).sqrt();
    assert!((pooled["gap_sd"].as_f64().unwrap() - sd).abs() < 1e-9);
    assert!((pooled["gap_se"].as_f64().unwrap() - sd / 2f64.sqrt()).abs() < 1e-9);
    let p = &pooled["paired"];
    for f in ["only_first", "only_second", "both", "neither"] {
        let sum: u64 = (0..2)
            .map(|i| js["per_seed"][i]["paired"][f].as_u64().unwrap())
            .sum();
        assert_eq!(p[f].as_u64().unwrap(), sum, "{f}");
    }
    let md = std::fs::read_to_string(d.join("seeds.md")).unwrap();
    assert!(
        md.contains("| 5 |") && md.contains("| 6 |") && md.contains("| **all** |"),
        "{md}"
    );
}

#[test]
fn eval_rejects_bad_seed_lists() {
    let d = scratch("bad-seeds");
    for (args, want) in [
        (&["--seeds", "3-1"][..], "backwards"),
        (&["--seeds", "1,2,1"][..], "twice"),
        (&["--seeds", "x"][..], "invalid digit"),
        (
            &["--seeds", "1-2", "--seed", "4"][..],
            "cannot be used with",
        ),
        (
            &["--seeds", "1-2", "--alpha", "0.1,0.5"][..],
            "one α/β setting",
        ),
    ] {
        let o = eval(args, &d);
        assert!(!o.status.success(), "{args:?}");
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn a_one_seed_list_keeps_the_seeds_layout() {
    let d = scratch("one-seed");
    let o = eval(
        &[
            "--objects",
            "coke",
            "--trials",
            "1",
            "--quick",
            "--seeds",
            "4",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(d.join("seed-4/trials.csv").is_file());
    assert!(!d.join("trials.csv").exists());
    let js: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("seeds.json")).unwrap()).unwrap();
    assert_eq!(js["seeds"], serde_json::json!([4]));
    // One seed: a gap, but no spread.
    assert!(js["pooled"]["gap_points"].is_number());
    assert!(js["pooled"]["gap_sd"].is_null());
}
