//! Λc keeps what the links not planned to touch sweep, near the contacts too.
//!
//! Λc leaves out the voxels within `contact_clearance` of a planned contact,
//! where the planned links are meant to touch. Until 2026-12-22 it left out
//! every link's voxels there, so a path whose thumb's proximal link went
//! through the glass beside the thumb's contacts had p(τ|Λ) = 0 and was
//! executed: the judge found `thumb.proximal hit the object on the approach
//! at waypoint 8` (glass2, this seed, nbv). Now those voxels count, the path
//! is rejected, and the trial plans again.

use gazegrasp_core::grasp::GraspType;
use gazegrasp_firmware::trial::{TrialReport, TrialSetup, learn_models, run_trial};
use gazegrasp_sim::scene::builtin_scene;

/// The nbv trial of `scene` with the trial seed `eval`'s `trials.csv`
/// lists, at β = 0.05: the default when these trials were found (0.01
/// since; with it the glass2 trial takes other views and lifts after
/// two rejections, so it no longer passes the path this test is about).
fn nbv_trial(scene: &str, seed: u64) -> TrialReport {
    let models = learn_models(&GraspType::ALL).unwrap();
    let mut setup = TrialSetup::new(builtin_scene(scene).unwrap(), seed);
    setup.controller.beta = 0.05;
    run_trial(&setup, &models, |_| {}).unwrap()
}

#[test]
fn a_path_whose_unplanned_link_sweeps_the_object_near_a_contact_is_not_executed() {
    // `eval`'s glass2 trial 2 (seed 1).
    let r = nbv_trial("glass2", 11_227_328_789_806_494_808);
    assert_ne!(r.verdict, "collision", "{}", r.reason);
    assert_eq!(r.verdict, "success", "{}", r.reason);
    // The old rule executed after two rejections; the path it took is now
    // one more.
    assert!(r.summary.rejections >= 3, "{:?}", r.summary);
}

/// A link that skims the seen surface by less than half a voxel contains no
/// voxel centre: before Λc took in, on the approach, the occupied voxels
/// within half a voxel of the unplanned links' boxes, this trial (dustpan,
/// eval's trial 3 of seed 1, nbv) executed a path at p(τ|Λ) = 0 whose palm
/// the judge found on the object (`palm hit the object on the approach at
/// waypoint 8`). Now that near-miss is seen and the trial ends without a
/// collision (its last plan slips: the reach is safe, the grasp is not good).
#[test]
fn a_path_whose_unplanned_link_skims_the_seen_surface_is_not_executed() {
    let r = nbv_trial("dustpan", 5_280_403_429_507_056_722);
    assert_ne!(r.verdict, "collision", "{}", r.reason);
    assert!(!r.reason.contains("hit the object"), "{}", r.reason);
}

/// τ* = argmin p(τ|Λ) is taken as argmax κ = ln(1 − p), which does not
/// saturate. `eval`'s coke trial 0 of seed 3 (nbv) chooses between plans
/// whose paths cross thousands of unseen voxels: p = 1.0 in f32 for all of
/// them, so each tie went to the earliest plan (at the first choice that is
/// also the one with the larger κ; at later ones it was not), and all five
/// chosen paths were rejected (all_rejected). Now the plan with the largest
/// κ is chosen, and the trial executes a path. It is run with the four
/// reject cycles it was found with (seven since), where the old rule ran
/// out of them.
#[test]
fn plans_whose_p_rounds_to_one_are_told_apart_by_kappa() {
    use gazegrasp_core::controller::{Backend, Event};
    use gazegrasp_firmware::trial::{HostStorage, NoObserver, Progress, SimDevices, Trial};

    let models = learn_models(&GraspType::ALL).unwrap();
    let mut setup = TrialSetup::new(builtin_scene("coke").unwrap(), 7_614_722_893_971_551_043);
    setup.controller.max_rejections = 4;
    let mut storage = HostStorage::new(&setup.capacities, setup.pixels());
    let observer = std::cell::RefCell::new(NoObserver);
    let mut devices = SimDevices::new(Default::default(), &observer);
    let mut trial = Trial::new(&setup, &models, &mut storage, &mut devices).unwrap();
    let mut chosen = None;
    while chosen.is_none() {
        let progress = trial
            .advance(&mut |e| {
                if let Event::Chosen { grasp, p_collision } = e.event {
                    chosen = Some((grasp, p_collision));
                }
            })
            .unwrap();
        assert_ne!(progress, Progress::Ended, "the trial ended before a choice");
    }
    let (grasp, p_chosen) = chosen.unwrap();
    let plans: Vec<_> = trial.controller().state().trajectories.to_vec();
    assert!(plans.len() >= 2, "{plans:?}");
    let backend = trial.runner_mut().controller_mut().backend_mut();
    let mut kappas = Vec::new();
    for &g in &plans {
        let k = backend.collision_log(g).unwrap();
        let p = backend.p_collision(g).unwrap();
        // The same κ as p's, unrounded.
        assert_eq!(p, (1.0 - k.exp()) as f32, "{g:?}: κ {k}, p {p}");
        assert!(k.is_finite() && k < -17.0, "{g:?}: κ {k}");
        assert_eq!(p, 1.0);
        kappas.push((g, k));
    }
    assert_eq!(p_chosen, 1.0);
    let best = kappas.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert_eq!(grasp, best.0, "{kappas:?}");
    assert!(
        kappas.iter().filter(|(_, k)| *k == best.1).count() == 1,
        "{kappas:?}"
    );
    while trial.advance(&mut |_| {}).unwrap() != Progress::Ended {}
    let report = trial.finish().unwrap();
    assert_ne!(report.verdict, "all_rejected", "{}", report.reason);
}

/// A trial may cycle back seven times (`Config::max_rejections`; four until
/// 2026-12-23). `eval`'s coke trial 1 of seed 4 (nbv) ran out of cycles at
/// four — all five chosen paths rejected — and lifts on its sixth plan.
#[test]
fn a_trial_that_needs_five_rejections_still_executes() {
    let models = learn_models(&GraspType::ALL).unwrap();
    let setup = TrialSetup::new(builtin_scene("coke").unwrap(), 33_819_905_691_889_319);
    let r = run_trial(&setup, &models, |_| {}).unwrap();
    assert_ne!(r.verdict, "all_rejected", "{}", r.reason);
    assert!(r.summary.rejections > 4, "{:?}", r.summary);
    assert!(r.summary.rejections <= setup.controller.max_rejections);
}
