//! `gazegrasp grasp --planner`: the planner options reach the plan, and
//! refused options are errors.
use gazegrasp_core::grasp::HOLD_PENALTY;
use std::process::Command;

fn grasp(extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gazegrasp"))
        .args(["grasp", "--scene", "coke", "--views", "0", "--json"])
        .args(extra)
        .output()
        .unwrap()
}

fn summary(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout.clone()).unwrap();
    serde_json::from_str(text.lines().last().unwrap()).unwrap()
}

#[test]
fn planner_options_reach_the_plan_and_bad_ones_are_refused() {
    let plain = summary(&grasp(&[]));
    // The hold test only reranks: the same number of candidates.
    let held = summary(&grasp(&["--planner", "hold_mass=0.3"]));
    assert_eq!(plain["candidates"], held["candidates"]);
    // Fewer annealing steps through the same planner: a different plan.
    let short = summary(&grasp(&["--planner", "stage1_steps=2,stage2_steps=2"]));
    assert_ne!(plain["score"], short["score"]);
    for (bad, key) in [
        ("every_type=on", "every_type"),
        ("hold_verdict=on", "hold_verdict"),
        ("hold_touch=-1", "hold_touch"),
        ("warp=9", "warp"),
    ] {
        let out = grasp(&["--planner", bad]);
        assert!(!out.status.success(), "{bad} was taken");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(key), "{bad}: {err}");
    }
}

#[test]
fn ranked_csv_has_a_row_per_candidate_agreeing_with_the_summary() {
    let dir = std::env::temp_dir().join(format!("gazegrasp-ranked-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ranked.csv");
    let out = grasp(&[
        "--type",
        "pinch",
        "--candidates",
        "60",
        "--ranked-csv",
        path.to_str().unwrap(),
    ]);
    let s = summary(&out);
    let text = std::fs::read_to_string(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(
            "rank,type,score,repaired,hold_capacity_kg,verdict,links,judge_links,hold_links,reason"
        )
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.splitn(10, ',').collect()).collect();
    // `--ranked-csv` judges every candidate (as `--judge-all`): one row each,
    // in ranking order, whose verdicts add up to the summary's counts.
    assert_eq!(rows.len() as u64, s["candidates"].as_u64().unwrap());
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), 10, "{r:?}");
        assert_eq!(r[0], i.to_string());
        assert_eq!(r[1], "pinch");
        let cap: f32 = r[4].parse().unwrap();
        assert!((0.0..=2.2).contains(&cap), "{r:?}");
        // The judge's links, by name, as many as the count, and named in
        // its reason; the hold test's, on Γ, by name.
        let judge: Vec<&str> = r[7].split_whitespace().collect();
        assert_eq!(judge.len().to_string(), r[6], "{r:?}");
        if !judge.is_empty() {
            assert!(r[9].contains(&format!("[{}]", judge.join(", "))), "{r:?}");
        }
        assert!(
            r[8].split_whitespace().all(|n| n.starts_with("thumb.")
                || n.starts_with("index.")
                || n.starts_with("middle.")
                || n.starts_with("ring.")
                || n.starts_with("little.")
                || n == "palm"),
            "{r:?}"
        );
        assert!(r[9].starts_with('"') && r[9].ends_with('"'), "{r:?}");
    }
    // The summary's agreement is the rows' own: rows that reached the
    // object whose two link lists are equal.
    let reached: Vec<_> = rows.iter().filter(|r| r[5] != "collision").collect();
    assert_eq!(
        reached.len() as u64,
        s["judged"]["reached"].as_u64().unwrap()
    );
    let agree = reached.iter().filter(|r| r[7] == r[8]).count() as u64;
    assert_eq!(agree, s["judged"]["links_agree"].as_u64().unwrap());
    let judged = &s["judged"];
    for v in ["success", "slip", "collision", "no_contact"] {
        let n = rows.iter().filter(|r| r[5] == v).count() as u64;
        assert_eq!(n, judged[v].as_u64().unwrap(), "{v}");
    }
    let repaired = rows.iter().filter(|r| r[3] == "1").count() as u64;
    assert_eq!(repaired, s["repaired"].as_u64().unwrap());
    // The chosen grasp is the first not of the repair tier.
    let chosen = rows.iter().find(|r| r[3] == "0").unwrap();
    assert_eq!(chosen[5], s["verdict"].as_str().unwrap());
    // The planner's hold test judged it as it planned (0.3 kg, the
    // default): it kept its score if and only if its capacity on Γ reaches
    // that (measured 2026-12-25: 1.7 kg on the can's first view).
    let score: f32 = chosen[2].parse().unwrap();
    let cap: f32 = chosen[4].parse().unwrap();
    assert_eq!(score > -0.5 * HOLD_PENALTY, cap >= 0.3, "{chosen:?}");
    assert!(cap > 0.0, "{chosen:?}");
}
