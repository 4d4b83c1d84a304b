//! Judging a whole ranking: one verdict per candidate, the first the chosen
//! grasp's, each candidate judged on its own.
use gazegrasp_core::grasp::GraspType;
use gazegrasp_core::grasp::hold::HOLD_LADDER;
use gazegrasp_sim::grasp_plan::{
    builtin_model, judge_plan, judge_ranked, object_cloud, plan, scene_planner,
};
use gazegrasp_sim::objects::BUILTIN_OBJECTS;
use gazegrasp_sim::scene::object_scene;
use gazegrasp_sim::threads::Threads;

#[test]
fn every_ranked_candidate_gets_its_own_verdict() {
    let obj = BUILTIN_OBJECTS.iter().find(|o| o.name == "coke").unwrap();
    let scene = object_scene(obj);
    let cloud = object_cloud(&scene, &[0, 20], 1, 0.003).unwrap();
    let planner = scene_planner(&scene);
    let run = plan(
        &planner,
        &cloud,
        &[GraspType::Pinch],
        100,
        1,
        &Threads::new(2),
    )
    .unwrap();
    assert!(run.ranked.len() >= 10, "{} candidates", run.ranked.len());
    let r = judge_ranked(&planner, &scene, &cloud, &run.ranked).unwrap();
    assert_eq!(r.verdicts.len(), run.ranked.len());
    // The first is the planner's choice, as `judge_plan` judges it.
    let (_, chosen) = run.chosen.as_ref().unwrap();
    assert_eq!(
        r.verdicts[0],
        judge_plan(&scene, chosen).unwrap().verdict.name()
    );
    let names = ["success", "slip", "collision", "no_contact"];
    assert_eq!(
        names.iter().map(|n| r.count(n)).sum::<usize>(),
        r.verdicts.len()
    );
    // On two views of the can some candidates lift and some do not (measured
    // 2026-12-22, since the judge's contact normals were fixed: 2 of 30 lift,
    // the first at rank 22; with the earlier judge 5 of 28, the first at 0).
    assert!(r.count("success") > 0 && r.count("success") < r.verdicts.len());
    let first = r.first_success().unwrap();
    assert_eq!(r.verdicts[first], "success");
    assert!(r.verdicts[..first].iter().all(|v| *v != "success"));
    assert_eq!(r.success_in_top(first), 0);
    assert_eq!(r.success_in_top(first + 1), 1);
    assert_eq!(r.success_in_top(usize::MAX), r.count("success"));
    // Beside each verdict, what the judge's closure touched and what the
    // planner's hold test made of the candidate on Γ.
    assert_eq!(r.details.len(), r.verdicts.len());
    let pinch = builtin_model(GraspType::Pinch).unwrap();
    for (v, d) in r.verdicts.iter().zip(&r.details) {
        match *v {
            "collision" => assert_eq!(d.links, 0, "{d:?}"),
            "success" => assert!(d.links >= 2 && d.reason.starts_with("lifts"), "{d:?}"),
            "slip" => assert!(d.links >= 2 && d.reason.starts_with("slips"), "{d:?}"),
            _ => assert!(d.links < 2, "{d:?}"),
        }
        assert!(
            d.hold_capacity == 0.0 || HOLD_LADDER.contains(&d.hold_capacity),
            "{d:?}"
        );
        // The judge's links are the ones its reason names, in order.
        assert_eq!(d.judge_links.len(), d.links, "{d:?}");
        if matches!(*v, "success" | "slip") {
            let names: Vec<&str> = d.judge_links.iter().map(|l| l.name()).collect();
            assert!(
                d.reason.contains(&format!("[{}]", names.join(", "))),
                "{d:?}"
            );
        }
        // Contacts that hold something are on some link; the hold test
        // takes them on the planned (involved) links only.
        if d.hold_capacity > 0.0 {
            assert!(!d.hold_links.is_empty(), "{d:?}");
        }
        assert!(d.hold_links.windows(2).all(|w| w[0] < w[1]), "{d:?}");
        assert!(
            d.hold_links.iter().all(|l| pinch.involved[l.index()]),
            "{d:?}"
        );
    }
    // Measured 2026-12-25: Γ's links and the judge's agree on some of the
    // candidates that reach the can, and not on all of them.
    let (agree, reached) = r.links_agree();
    assert!(reached > 0 && agree <= reached, "{agree} of {reached}");
    assert_eq!(
        reached,
        r.verdicts.iter().filter(|v| **v != "collision").count()
    );
    // Measured 2026-12-25: the best candidate's contacts on Γ hold 0.2 kg
    // (so it ranks as not holding 0.3 kg), most others' nothing.
    assert!(r.details.iter().any(|d| d.hold_capacity > 0.0));
    // The capacity is the planner's own test: on the candidates it judged
    // while planning (the best `hold_top`), it holds the test's mass exactly
    // when the planner said it would.
    let mass = planner.cfg.hold_mass;
    assert!(mass > 0.0 && planner.cfg.hold_top >= 2);
    let judged: Vec<_> = run
        .ranked
        .iter()
        .zip(&r.details)
        .filter(|((_, c), _)| !c.repaired)
        .take(planner.cfg.hold_top)
        .collect();
    assert!(!judged.is_empty());
    for ((_, c), d) in judged {
        assert_eq!(
            planner.hold_verdict(c),
            Some(d.hold_capacity >= mass),
            "score {} capacity {}",
            c.score,
            d.hold_capacity
        );
    }
    // Each candidate is judged on its own: the reversed ranking gets the
    // reversed verdicts.
    let mut rev = run.ranked.clone();
    rev.reverse();
    let mut back = judge_ranked(&planner, &scene, &cloud, &rev)
        .unwrap()
        .verdicts;
    back.reverse();
    assert_eq!(back, r.verdicts);
}
