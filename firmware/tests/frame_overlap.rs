//! A phase-1 frame through `Backend::integrate_and_plan`: the backend updates
//! the occupancy map beside the features of Γ and the plan (through
//! `Fork::join`), and the outcome must be what `integrate` then `find_grasp`
//! give — whichever side runs first, and on threads.

use gazegrasp_core::active::{ActiveConfig, ActiveVision};
use gazegrasp_core::controller::{Backend, MAX_VIEWS, MapStats, PlannedFrame, Utility, ViewMask};
use gazegrasp_core::grasp::GraspType;
use gazegrasp_core::grasp::{Chunk, Fork, Planner, PlannerConfig, Sequential};
use gazegrasp_core::rng::Prng;
use gazegrasp_core::views::ViewSet;
use gazegrasp_firmware::trial::{Capacities, HostStorage, Model, learn_models};
use gazegrasp_sim::capture::{capture_view, load_scene};
use gazegrasp_sim::threads::Threads;

/// Runs the two sides of a join in the other order: `b`, then `a`.
struct Reversed;

impl Fork for Reversed {
    fn fork(&self, chunks: &mut [Chunk<'_>], job: &(dyn Fn(&mut Chunk<'_>) + Sync)) {
        Sequential.fork(chunks, job);
    }

    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        b();
        a();
    }
}

/// What a backend's frames gave: per frame its report and plan, then the map's
/// statistics and the object gain of every view.
type Outcome = (Vec<PlannedFrame>, MapStats, Vec<u32>);

/// Mug1's views 0, 5 and 20 with a plan after each, through `fork`; with
/// `combined` by `integrate_and_plan`, otherwise by the two calls in turn.
fn frames(models: &[Model], fork: &(dyn Fork + Sync), combined: bool) -> Outcome {
    let scene = load_scene("mug1").unwrap();
    let mut storage = HostStorage::new(&Capacities::default(), 640 * 480);
    let mut lent = storage.lend();
    lent.fork = fork;
    let mut backend = ActiveVision::new(
        ActiveConfig::standard(),
        ViewSet::standard(),
        models,
        Planner::new(PlannerConfig::default()),
        lent,
    )
    .unwrap();
    let (mut rng, mut planner_rng) = (Prng::new(7), Prng::new(8));
    let mut out = Vec::new();
    for v in [0u8, 5, 20] {
        let f = capture_view(&scene, v as usize, 7, true).unwrap();
        let f = f.frame().unwrap();
        out.push(if combined {
            backend
                .integrate_and_plan(v, &f, &mut rng, &mut planner_rng)
                .unwrap()
        } else {
            let r = backend.integrate(v, &f, &mut rng).unwrap();
            (r, backend.find_grasp(&mut planner_rng))
        });
    }
    let mut all = ViewMask::EMPTY;
    for v in 0..backend.view_count() {
        all.insert(v as u8);
    }
    let mut u = [f32::NAN; MAX_VIEWS];
    backend
        .utilities(Utility::ObjectGain, all, ViewMask::EMPTY, &mut u)
        .unwrap();
    let gains = u[..backend.view_count()]
        .iter()
        .map(|x| x.to_bits())
        .collect();
    (out, backend.map_stats(), gains)
}

#[test]
fn a_frame_planned_beside_the_map_update_gives_what_the_calls_in_turn_give() {
    let models = learn_models(&GraspType::ALL).unwrap();
    let want = frames(&models, &Sequential, false);
    // Something was planned and mapped, so the comparison means something.
    assert!(want.0.iter().any(|(_, p)| matches!(p, Ok(Some(_)))));
    assert!(want.1.nodes > 1000, "{:?}", want.1);
    assert!(want.2.iter().any(|&g| f32::from_bits(g) != 0.0));
    for (name, fork) in [
        ("sequential", &Sequential as &(dyn Fork + Sync)),
        ("reversed", &Reversed),
        ("two threads", &Threads::new(2)),
    ] {
        let got = frames(&models, fork, true);
        assert_eq!(got.0, want.0, "{name}: frame reports and plans");
        assert_eq!(got.1, want.1, "{name}: map statistics");
        assert_eq!(got.2, want.2, "{name}: object gains");
    }
}

/// Mug1's views 0, 5 and 20, each integrated without a plan (as Safety's
/// frames are), then one plan; `eager` plans after every frame instead, so
/// the features of Γ are computed at each. The surface and the last plan.
fn lazy_surface(models: &[Model], eager: bool) -> (Vec<[u32; 3]>, PlannedFrame) {
    let scene = load_scene("mug1").unwrap();
    let mut storage = HostStorage::new(&Capacities::default(), 640 * 480);
    let mut backend = ActiveVision::new(
        ActiveConfig::standard(),
        ViewSet::standard(),
        models,
        Planner::new(PlannerConfig::default()),
        storage.lend(),
    )
    .unwrap();
    let mut rng = Prng::new(7);
    let mut last = None;
    for v in [0u8, 5, 20] {
        let f = capture_view(&scene, v as usize, 7, true).unwrap();
        let f = f.frame().unwrap();
        last = Some(if eager {
            // A fresh planner stream each time: only the last plan is compared.
            backend
                .integrate_and_plan(v, &f, &mut rng, &mut Prng::new(8))
                .unwrap()
        } else {
            let r = backend.integrate(v, &f, &mut rng).unwrap();
            (r, Ok(None))
        });
    }
    let (report, eager_plan) = last.unwrap();
    let plan = if eager {
        eager_plan
    } else {
        backend.find_grasp(&mut Prng::new(8))
    };
    let surface = backend
        .surface()
        .iter()
        .map(|s| [s.p.x.to_bits(), s.n.y.to_bits(), s.k1.to_bits()])
        .collect();
    (surface, (report, plan))
}

#[test]
fn frames_without_a_plan_leave_the_features_to_the_next_plan_which_sees_all_of_gamma() {
    let models = learn_models(&GraspType::ALL).unwrap();
    let (want_surface, want) = lazy_surface(&models, true);
    let (got_surface, got) = lazy_surface(&models, false);
    assert!(matches!(want.1, Ok(Some(_))), "the eager run plans a grasp");
    assert!(
        want_surface.len() > 1000,
        "{} surface points",
        want_surface.len()
    );
    assert_eq!(
        got_surface, want_surface,
        "the surface of Γ after three views"
    );
    assert_eq!(got.0, want.0, "the last frame's report");
    // The eager run holds its earlier plans too, so only the slot differs.
    let plan = |p: &PlannedFrame| {
        p.1.map(|g| g.map(|g| (g.score.to_bits(), g.contacts, g.candidates)))
    };
    assert_eq!(plan(&got), plan(&want), "the plan on it");
}
