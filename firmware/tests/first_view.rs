//! A trial going on from another trial's first view (`gazegrasp eval` runs
//! each random trial from the first view of nbv's): the same trial as a fresh
//! run, trace and verdict included, and a first view of a different setup is
//! not used.

use gazegrasp_core::controller::{Strategy, ViewBudget};
use gazegrasp_core::grasp::GraspType;
use gazegrasp_firmware::trial::{
    TrialReport, TrialSetup, learn_models, run_trial, run_trial_from, run_trial_keeping_first_view,
};
use gazegrasp_sim::scene::builtin_scene;

fn same_trial(a: &TrialReport, b: &TrialReport) {
    assert_eq!(a.trace, b.trace);
    assert_eq!(a.summary, b.summary);
    assert_eq!((&a.verdict, &a.reason), (&b.verdict, &b.reason));
    assert_eq!(a.sim_time, b.sim_time);
}

#[test]
fn the_random_trial_from_nbvs_first_view_is_the_fresh_random_trial() {
    let models = learn_models(&GraspType::ALL).unwrap();
    let nbv = TrialSetup::new(builtin_scene("mug1").unwrap(), 3);
    let (nbv_report, first) = run_trial_keeping_first_view(&nbv, &models).unwrap();
    // Keeping the first view does not change the nbv trial.
    same_trial(&nbv_report, &run_trial(&nbv, &models, |_| {}).unwrap());
    let first = first.expect("the nbv trial integrated a first view in phase 1");

    let mut random = nbv.clone();
    random.controller.strategy = Strategy::Random {
        budget: Some(ViewBudget {
            phase1: nbv_report.summary.views_phase1,
            phase2: nbv_report.summary.views_phase2,
        }),
    };
    let fresh = run_trial(&random, &models, |_| {}).unwrap();
    let (shared, resumed) = run_trial_from(&random, &models, Some(&first)).unwrap();
    assert!(resumed);
    same_trial(&fresh, &shared);
    // The two strategies did part after the first view.
    assert_ne!(fresh.trace, nbv_report.trace);

    // Another setting changes the first view too (fewer annealing steps):
    // its trial runs from the start, not from nbv's first view.
    let mut other = random.clone();
    other.planner.stage1_steps = 12;
    let fresh = run_trial(&other, &models, |_| {}).unwrap();
    let (shared, resumed) = run_trial_from(&other, &models, Some(&first)).unwrap();
    assert!(!resumed);
    same_trial(&fresh, &shared);

    // The single-view baseline stops after the head view, where nbv went
    // on: it does not share nbv's first view either.
    let mut single = nbv.clone();
    single.controller.strategy = Strategy::Single;
    let fresh = run_trial(&single, &models, |_| {}).unwrap();
    let (shared, resumed) = run_trial_from(&single, &models, Some(&first)).unwrap();
    assert!(!resumed);
    same_trial(&fresh, &shared);
}
