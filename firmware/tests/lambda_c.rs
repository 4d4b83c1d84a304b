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
use gazegrasp_firmware::trial::{TrialSetup, learn_models, run_trial};
use gazegrasp_sim::scene::builtin_scene;

#[test]
fn a_path_whose_unplanned_link_sweeps_the_object_near_a_contact_is_not_executed() {
    let models = learn_models(&GraspType::ALL).unwrap();
    // The seed of `eval`'s glass2 trial 2 (seed 1), as `trials.csv` lists it.
    let setup = TrialSetup::new(builtin_scene("glass2").unwrap(), 11_227_328_789_806_494_808);
    let r = run_trial(&setup, &models, |_| {}).unwrap();
    assert_ne!(r.verdict, "collision", "{}", r.reason);
    assert_eq!(r.verdict, "success", "{}", r.reason);
    // The old rule executed after two rejections; the path it took is now
    // one more.
    assert!(r.summary.rejections >= 3, "{:?}", r.summary);
}
