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
