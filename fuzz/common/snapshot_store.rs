//! The controller the `snapshot` fuzz target restores into, shared with the
//! seed generator (`examples/make_corpus.rs`) so that its seeds fit the
//! target's capacities: a `Controller` over `ActiveVision` with small host
//! buffers, the pinch model and the default configurations.

use std::sync::OnceLock;

use gazegrasp_core::active::{ActiveConfig, ActiveStorage, ActiveVision};
use gazegrasp_core::camera::Intrinsics;
use gazegrasp_core::controller::{Config, Controller};
use gazegrasp_core::grasp::demo::Demonstration;
use gazegrasp_core::grasp::model::{GraspModel, LearnConfig};
use gazegrasp_core::grasp::{Candidate, GraspPlan, Planner, PlannerConfig, QueryKernel};
use gazegrasp_core::hand::LINKS;
use gazegrasp_core::math::Vec3;
use gazegrasp_core::nbv::grid::{Cell, ZEntry};
use gazegrasp_core::octree::{Node, ProjectiveIntegrator};
use gazegrasp_core::perception::{CloudPoint, IndexEntry, Label, SpatialIndex};
use gazegrasp_core::surface::SurfacePoint;
use gazegrasp_core::views::ViewSet;

/// The committed pinch demonstration (the models G).
const PINCH: &[u8] = include_bytes!("../../sim/demos/pinch.ggd");

/// Octree nodes.
pub const NODES: usize = 4096;
/// Γ points.
pub const CLOUD: usize = 256;
/// The controller's seed.
pub const SEED: u64 = 7;
/// Grasps held for T.
pub const GRASPS: usize = 4;
/// The camera: the Carmine decimated 8 times (80 × 60).
pub fn intrinsics() -> Intrinsics {
    Intrinsics::CARMINE_1_09.decimated(8)
}

/// The learned grasp types G (the pinch demonstration), learned once.
pub fn models() -> &'static [GraspModel] {
    static M: OnceLock<Vec<GraspModel>> = OnceLock::new();
    M.get_or_init(|| {
        let d = Demonstration::parse(PINCH).expect("the committed demo parses");
        vec![GraspModel::learn(&d, &LearnConfig::default()).expect("the committed demo learns")]
    })
}

/// A fresh controller ([`SEED`]) over new buffers for frames of
/// [`intrinsics`]. The buffers are leaked (`Vec::leak`): the controller holds
/// the only pointers to them, so a leak checker sees nothing lost.
pub fn controller() -> Controller<ActiveVision<'static>> {
    fn lend<T: Clone>(n: usize, v: T) -> &'static mut [T] {
        vec![v; n].leak()
    }
    let k = intrinsics();
    let pixels = k.pixel_count();
    let storage = ActiveStorage {
        nodes: lend(NODES, Node::EMPTY),
        integrator: lend(ProjectiveIntegrator::<Vec<u32>>::scratch_words(&k), 0),
        scan: lend(pixels, Vec3::zeros()),
        labels: lend(pixels, Label::default()),
        segment_scratch: lend(2 * pixels, 0.0),
        cloud: lend(CLOUD, CloudPoint::EMPTY),
        cloud_table: lend((2 * CLOUD).next_power_of_two(), 0),
        index_starts: lend(SpatialIndex::starts_len_for(CLOUD), 0),
        index_entries: lend(CLOUD, IndexEntry::default()),
        surface: lend(CLOUD, SurfacePoint::flat(Vec3::zeros(), Vec3::z())),
        cluster_labels: lend(CLOUD, 0),
        cluster_queue: lend(CLOUD, 0),
        planner_cloud: lend(CLOUD, (0, 0)),
        query_kernels: lend(64 * LINKS, QueryKernel::ZERO),
        query_entries: lend(64 * LINKS, (0, 0)),
        stage1: lend(64, Candidate::ZERO),
        occupancy: lend(1024, 0),
        candidates: lend(16, Candidate::ZERO),
        block: lend(8192, Cell::EMPTY),
        zbuffer: lend(40 * 30, ZEntry::EMPTY),
        grasps: lend(GRASPS, None::<GraspPlan>),
        fork: &gazegrasp_core::grasp::Sequential,
    };
    let backend = ActiveVision::new(
        ActiveConfig::standard(),
        ViewSet::standard(),
        models(),
        Planner::new(PlannerConfig::default()),
        storage,
    )
    .expect("backend over the fuzz storage");
    Controller::new(backend, Config::default(), SEED).expect("default configuration")
}
