//! `gazegrasp grasp --planner`: the planner options reach the plan, and
//! refused options are errors.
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
