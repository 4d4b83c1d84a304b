//! The judge on the planner's top grasp with the full cloud (all 34 views) of
//! each of the paper's 14 objects.
use gazegrasp_core::grasp::GraspType;
use gazegrasp_sim::grasp_plan::{judge_plan, object_cloud, plan, scene_planner};
use gazegrasp_sim::judge::Verdict;
use gazegrasp_sim::objects::BUILTIN_OBJECTS;
use gazegrasp_sim::scene::object_scene;
use gazegrasp_sim::threads::Threads;

fn evaluate(name: &str) -> (String, String, usize, usize) {
    let obj = BUILTIN_OBJECTS.iter().find(|o| o.name == name).unwrap();
    let scene = object_scene(obj);
    let views: Vec<usize> = (0..34).collect();
    let cloud = object_cloud(&scene, &views, 1, 0.003).unwrap();
    let planner = scene_planner(&scene);
    let run = plan(&planner, &cloud, &GraspType::ALL, 300, 1, &Threads::new(2)).unwrap();
    match &run.chosen {
        None => ("no_grasp".into(), "no grasp".into(), cloud.len(), 0),
        Some((t, p)) => {
            let j = judge_plan(&scene, p).unwrap();
            (
                j.verdict.name().into(),
                format!("{} {}", t.name(), j.reason),
                cloud.len(),
                run.ranked.len(),
            )
        }
    }
}

/// Objects (of the 14) on whose full cloud the planner's top-ranked grasp
/// must lift: what was measured on 2026-12-22 with the hold test choosing
/// between the two best (8: bowl_small, bucket, coke, cup1, glass2,
/// guttering, mug1, toothpaste; 7, without guttering, before it;
/// firmware/EVALUATION.md; `gazegrasp grasp --scene S --views all` per object).
const TOP_LIFTS_FLOOR: usize = 8;

#[test]
fn full_clouds_top_ranked_grasp_lifts_at_least_the_measured_floor() {
    let mut ok = Vec::new();
    for o in BUILTIN_OBJECTS.iter() {
        let (v, r, n, c) = evaluate(o.name);
        println!("| {} | {} | {} | {} | {} |", o.name, n, c, v, r);
        if v == Verdict::Success.name() {
            ok.push(o.name);
        }
    }
    println!("success {}/14: {ok:?}", ok.len());
    assert!(
        ok.len() >= TOP_LIFTS_FLOOR,
        "the top-ranked grasp lifts on {} of 14 objects ({ok:?}), below the floor of {TOP_LIFTS_FLOOR}",
        ok.len()
    );
}
