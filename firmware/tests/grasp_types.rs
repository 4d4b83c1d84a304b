//! How the backend plans with several grasp types: in their order, the first
//! type that yields a grasp is taken (the default), or every type is planned
//! and the best-scoring grasp kept (`ActiveConfig::every_grasp_type`). Both
//! take the same draws from the PRNG.

use gazegrasp_core::active::{ActiveConfig, ActiveVision};
use gazegrasp_core::controller::{Backend, GraspReport};
use gazegrasp_core::grasp::{GraspType, Planner, PlannerConfig};
use gazegrasp_core::rng::Prng;
use gazegrasp_core::views::ViewSet;
use gazegrasp_firmware::trial::{Capacities, HostStorage, learn_models};
use gazegrasp_sim::capture::{capture_view, load_scene};

/// The report of one `find_grasp` on mug1 after views 0, 5 and 20, with the
/// grasp types in `types`' order, and the PRNG after it.
fn plan_on_mug(types: &[GraspType], every: bool) -> (Option<GraspReport>, Prng) {
    let scene = load_scene("mug1").unwrap();
    let models = learn_models(types).unwrap();
    let mut storage = HostStorage::new(&Capacities::default(), 640 * 480);
    let cfg = ActiveConfig {
        every_grasp_type: every,
        ..ActiveConfig::standard()
    };
    let mut backend = ActiveVision::new(
        cfg,
        ViewSet::standard(),
        &models,
        Planner::new(PlannerConfig::default()),
        storage.lend(),
    )
    .unwrap();
    let mut rng = Prng::new(7);
    for v in [0u8, 5, 20] {
        let f = capture_view(&scene, v as usize, 7, true).unwrap();
        backend.integrate(v, &f.frame().unwrap(), &mut rng).unwrap();
    }
    let report = backend.find_grasp(&mut rng).unwrap();
    (report, rng)
}

#[test]
fn the_first_type_that_finds_a_grasp_is_taken_with_the_same_draws() {
    // Power first: it finds grasps on this cloud, and by default it is taken
    // even though the pinch, planned too when asked to, scores higher.
    let (first, rng_first) = plan_on_mug(&[GraspType::Power, GraspType::Pinch], false);
    let (every, rng_every) = plan_on_mug(&[GraspType::Power, GraspType::Pinch], true);
    let (first, every) = (first.unwrap(), every.unwrap());
    assert!(
        first.score < every.score,
        "power {} against the best of both {}",
        first.score,
        every.score
    );
    assert_eq!(rng_first, rng_every);
    // The pinch first (the built-in order): it wins either way, and the two
    // settings give the same grasp.
    let (first, rng_first) = plan_on_mug(&GraspType::ALL, false);
    let (every, rng_every) = plan_on_mug(&GraspType::ALL, true);
    assert_eq!(first, every);
    assert!(first.is_some());
    assert_eq!(rng_first, rng_every);
}
