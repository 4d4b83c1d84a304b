//! One complete grasp trial on the simulator: the scene, the simulated
//! devices, the production backend over host-allocated storage, the runner
//! loop on a virtual clock, and the judge's verdict on the true geometry.
//!
//! Everything but the `*_ms` timings is a pure function of the scene, the seed
//! and the configuration: the simulated clock advances in fixed ticks, every
//! random draw comes from the seed, and nothing depends on thread count.

use std::sync::Arc;
use std::time::{Duration, Instant as WallInstant};

use anyhow::{Context, anyhow};
use gazegrasp_core::active::{ActiveConfig, ActiveStorage, ActiveVision};
use gazegrasp_core::clock::Instant;
use gazegrasp_core::controller::{Config, Controller, GraspId, Phase, Summary, TraceEvent};
use gazegrasp_core::grasp::{
    Candidate, Demonstration, GraspModel, GraspPlan, GraspType, LearnConfig, Planner,
    PlannerConfig, QueryKernel,
};
use gazegrasp_core::hand::{LinkId, Waypoint};
use gazegrasp_core::math::Vec3;
use gazegrasp_core::nbv::grid::{Cell, ZEntry};
use gazegrasp_core::octree::{Node, ProjectiveIntegrator};
use gazegrasp_core::perception::{CloudPoint, IndexEntry, Label, SpatialIndex};
use gazegrasp_core::rng::Prng;
use gazegrasp_core::surface::SurfacePoint;
use gazegrasp_core::views::ViewSet;
use gazegrasp_sim::arm::{ArmConfig, SimArm, SimClock};
use gazegrasp_sim::camera::CarmineConfig;
use gazegrasp_sim::camera_device::SimDepthCamera;
use gazegrasp_sim::hand_device::SimHand;
use gazegrasp_sim::judge::{Judge, JudgeConfig, JudgeWorld, Judgement};
use gazegrasp_sim::scene::{PoseJitter, Scene};

use crate::runner::{Executable, Runner};

/// The demonstrations every trial learns from, built into the binary so a
/// fresh checkout needs no files at run time.
pub const PINCH_DEMO: &[u8] = include_bytes!("../../sim/demos/pinch.ggd");
/// See [`PINCH_DEMO`].
pub const POWER_DEMO: &[u8] = include_bytes!("../../sim/demos/power.ggd");

/// The grasp model type every trial uses.
pub type Model = GraspModel;

/// Learns the grasp models of the given types from the built-in
/// demonstrations.
pub fn learn_models(types: &[GraspType]) -> anyhow::Result<Vec<Model>> {
    let mut out = Vec::new();
    for t in types {
        let bytes = match t {
            GraspType::Pinch => PINCH_DEMO,
            GraspType::Power => POWER_DEMO,
        };
        let demo =
            Demonstration::parse(bytes).map_err(|e| anyhow!("demonstration {}: {e}", t.name()))?;
        let model = GraspModel::learn(&demo, &LearnConfig::default())
            .map_err(|e| anyhow!("learning {}: {e}", t.name()))?;
        out.push(model);
    }
    Ok(out)
}

/// Capacities of a trial's storage.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Capacities {
    /// Octree nodes (8 bytes each).
    pub nodes: usize,
    /// Γ points.
    pub cloud: usize,
    /// Ranked grasp candidates per plan.
    pub candidates: usize,
    /// Stage-one candidates per plan.
    pub stage1: usize,
    /// Query kernels per link.
    pub query_per_link: usize,
    /// Cells of the utilities' voxel block (6 bytes each).
    pub block: usize,
    /// Grasps held for T.
    pub grasps: usize,
    /// Pixels of the visibility pass's virtual image (at least the
    /// configured virtual camera's).
    pub virtual_pixels: usize,
}

impl Default for Capacities {
    fn default() -> Self {
        Capacities {
            nodes: 4 << 20,
            cloud: 60_000,
            candidates: 120,
            stage1: 1200,
            query_per_link: 4096,
            block: 2 << 20,
            grasps: 64,
            virtual_pixels: 160 * 120,
        }
    }
}

/// Host-allocated buffers lent to an [`ActiveVision`].
pub struct HostStorage {
    nodes: Vec<Node>,
    integrator: Vec<u32>,
    scan: Vec<Vec3>,
    labels: Vec<Label>,
    segment_scratch: Vec<f32>,
    cloud: Vec<CloudPoint>,
    cloud_table: Vec<u32>,
    index_starts: Vec<u32>,
    index_entries: Vec<IndexEntry>,
    surface: Vec<SurfacePoint>,
    cluster_labels: Vec<u32>,
    cluster_queue: Vec<u32>,
    planner_cloud: Vec<(u32, u32)>,
    query_kernels: Vec<QueryKernel>,
    query_entries: Vec<(u32, u32)>,
    stage1: Vec<Candidate>,
    candidates: Vec<Candidate>,
    block: Vec<Cell>,
    zbuffer: Vec<ZEntry>,
    grasps: Vec<Option<GraspPlan>>,
}

impl HostStorage {
    /// Buffers for `caps` and frames of `pixels` pixels.
    pub fn new(caps: &Capacities, pixels: usize) -> HostStorage {
        let k = gazegrasp_core::camera::Intrinsics::CARMINE_1_09;
        let links = gazegrasp_core::hand::LINKS;
        HostStorage {
            nodes: vec![Node::EMPTY; caps.nodes],
            integrator: vec![0; ProjectiveIntegrator::<Vec<u32>>::scratch_words(&k)],
            scan: vec![Vec3::zeros(); pixels],
            labels: vec![Label::default(); pixels],
            // Two values per segmentation block: enough for any block size.
            segment_scratch: vec![0.0; 2 * pixels],
            cloud: vec![CloudPoint::EMPTY; caps.cloud],
            cloud_table: vec![0; (2 * caps.cloud).next_power_of_two()],
            index_starts: vec![0; SpatialIndex::starts_len_for(caps.cloud)],
            index_entries: vec![IndexEntry::default(); caps.cloud],
            surface: vec![SurfacePoint::flat(Vec3::zeros(), Vec3::z()); caps.cloud],
            cluster_labels: vec![0; caps.cloud],
            cluster_queue: vec![0; caps.cloud],
            planner_cloud: vec![(0, 0); caps.cloud],
            query_kernels: vec![QueryKernel::ZERO; caps.query_per_link * links],
            query_entries: vec![(0, 0); caps.query_per_link * links],
            stage1: vec![Candidate::ZERO; caps.stage1],
            candidates: vec![Candidate::ZERO; caps.candidates],
            block: vec![Cell::EMPTY; caps.block],
            zbuffer: vec![ZEntry::EMPTY; caps.virtual_pixels],
            grasps: vec![None; caps.grasps],
        }
    }

    /// Lends every buffer.
    pub fn lend(&mut self) -> ActiveStorage<'_> {
        ActiveStorage {
            nodes: &mut self.nodes,
            integrator: &mut self.integrator,
            scan: &mut self.scan,
            labels: &mut self.labels,
            segment_scratch: &mut self.segment_scratch,
            cloud: &mut self.cloud,
            cloud_table: &mut self.cloud_table,
            index_starts: &mut self.index_starts,
            index_entries: &mut self.index_entries,
            surface: &mut self.surface,
            cluster_labels: &mut self.cluster_labels,
            cluster_queue: &mut self.cluster_queue,
            planner_cloud: &mut self.planner_cloud,
            query_kernels: &mut self.query_kernels,
            query_entries: &mut self.query_entries,
            stage1: &mut self.stage1,
            candidates: &mut self.candidates,
            block: &mut self.block,
            zbuffer: &mut self.zbuffer,
            grasps: &mut self.grasps,
        }
    }
}

impl<const K: usize, const C: usize> Executable for ActiveVision<'_, K, C> {
    fn trajectory(&self, g: GraspId) -> Option<Vec<Waypoint>> {
        self.grasp(g).map(|p| p.trajectory.waypoints().to_vec())
    }
}

/// Everything a trial depends on.
#[derive(Clone, Debug)]
pub struct TrialSetup {
    /// The scene as built (before the trial's pose jitter).
    pub scene: Scene,
    /// The trial's seed.
    pub seed: u64,
    /// Pose jitter of the objects, from the seed (`None`: as built).
    pub jitter: Option<PoseJitter>,
    /// Controller configuration (α, β, strategy, …).
    pub controller: Config,
    /// Backend configuration.
    pub active: ActiveConfig,
    /// Camera noise on or off.
    pub noise: bool,
    /// Storage capacities.
    pub capacities: Capacities,
    /// Give up after this much simulated time.
    pub max_sim_time: Duration,
}

impl TrialSetup {
    /// The defaults for `scene` and `seed`.
    pub fn new(scene: Scene, seed: u64) -> TrialSetup {
        TrialSetup {
            scene,
            seed,
            jitter: Some(PoseJitter::default()),
            controller: Config::default(),
            active: ActiveConfig::standard(),
            noise: true,
            capacities: Capacities::default(),
            max_sim_time: Duration::from_secs(900),
        }
    }
}

/// What a trial produced.
#[derive(Clone, Debug)]
pub struct TrialReport {
    /// Every trace event, in order.
    pub trace: Vec<TraceEvent>,
    /// The controller's summary.
    pub summary: Summary,
    /// `success`, `collision`, `no_contact`, `slip`, `no_grasp`, or the
    /// controller's failure reason when it did not execute.
    pub verdict: String,
    /// One line on why.
    pub reason: String,
    /// The judge's full report when a grasp was executed.
    pub judgement: Option<Judgement>,
    /// The executed grasp (τ, Ω, F_τ), when there was one.
    pub grasp: Option<GraspPlan>,
    /// Simulated duration of the trial.
    pub sim_time: Duration,
    /// Wall-clock time of the whole trial, ms.
    pub trial_ms: f64,
}

/// Simulated time per runner tick.
pub const TICK: Duration = Duration::from_millis(10);

/// Sub-stream of the camera noise under the trial seed.
const STREAM_NOISE: u64 = 0x4e4f_4953;

/// Runs one trial. `on_event` sees every trace event as it happens (for
/// printing), with the controller's backend for context.
pub fn run_trial(
    setup: &TrialSetup,
    models: &[Model],
    mut on_event: impl FnMut(&TraceEvent),
) -> anyhow::Result<TrialReport> {
    let wall = WallInstant::now();
    let mut scene = setup.scene.clone();
    if let Some(j) = setup.jitter {
        scene.randomise_poses(setup.seed, 0, j);
    }
    let scene = Arc::new(scene);
    let views = ViewSet::standard();
    let cam_cfg = if setup.noise {
        CarmineConfig::vga()
    } else {
        CarmineConfig::vga().noise_free()
    };
    let pixels = cam_cfg.intrinsics.pixel_count();
    let mut storage = HostStorage::new(&setup.capacities, pixels);
    let planner = Planner::new(PlannerConfig::default());
    let backend = ActiveVision::new(setup.active, views.clone(), models, planner, storage.lend())
        .map_err(|e| anyhow!("backend: {e}"))?;
    let controller = Controller::new(backend, setup.controller, setup.seed)
        .map_err(|e| anyhow!("configuration: {e}"))?;

    let clock = SimClock::new(Instant::ZERO);
    let arm = SimArm::new(ArmConfig::default(), clock.clone(), *views.head());
    let noise_seed = Prng::derive(setup.seed, &[STREAM_NOISE]).next_u64();
    let camera = SimDepthCamera::new(
        scene.clone(),
        cam_cfg,
        noise_seed,
        arm.wrist(),
        clock.clone(),
    )
    .map_err(|e| anyhow!("camera: {e}"))?;
    let mut runner = Runner::new(controller, camera, arm, SimHand::new(), clock.clone());

    let mut trace = Vec::new();
    let mut fresh = Vec::new();
    let limit = Instant::ZERO.saturating_add(setup.max_sim_time);
    while !runner.finished() {
        runner.tick(&mut fresh);
        for e in fresh.drain(..) {
            on_event(&e);
            trace.push(e);
        }
        if clock.now() >= limit {
            runner.controller_mut().stop(clock.now());
            runner.tick(&mut fresh);
            for e in fresh.drain(..) {
                on_event(&e);
                trace.push(e);
            }
            break;
        }
        clock.advance(TICK);
    }
    let c = runner.controller();
    let summary = c.summary();
    let grasp = summary.grasp.and_then(|g| c.backend().grasp(g).cloned());
    let (verdict, reason, judgement) = match (summary.phase, &grasp) {
        (Phase::Done, Some(plan)) => {
            let j = judge(&scene, plan).context("judging the executed grasp")?;
            (j.verdict.name().to_string(), j.reason.clone(), Some(j))
        }
        (Phase::Failed(r), _) => {
            let v = match r {
                gazegrasp_core::controller::FailReason::NoGrasp => "no_grasp",
                other => other.as_str(),
            };
            (v.to_string(), format!("controller failed: {r}"), None)
        }
        (p, _) => (
            "no_grasp".to_string(),
            format!("trial ended in phase {p}"),
            None,
        ),
    };
    Ok(TrialReport {
        trace,
        summary,
        verdict,
        reason,
        judgement,
        grasp,
        sim_time: clock.now().saturating_duration_since(Instant::ZERO),
        trial_ms: wall.elapsed().as_secs_f64() * 1e3,
    })
}

/// The judge's verdict on `plan` against the object of `scene` nearest to the
/// planned contacts.
pub fn judge(scene: &Scene, plan: &GraspPlan) -> anyhow::Result<Judgement> {
    let centre = if plan.contacts.is_empty() {
        plan.candidate.world_from_hand.translation.vector
    } else {
        plan.contacts.iter().map(|c| c.p).sum::<Vec3>() / plan.contacts.len() as f32
    };
    let obj = scene
        .objects
        .iter()
        .min_by(|a, b| {
            let da = (a.world_aabb().center() - centre).norm();
            let db = (b.world_aabb().center() - centre).norm();
            da.total_cmp(&db)
        })
        .ok_or_else(|| anyhow!("the scene has no object"))?;
    let world = JudgeWorld {
        object: obj.mesh.as_ref(),
        world_from_object: *obj.pose(),
        mass: obj.mass_kg,
        com: obj.pose() * obj.com,
        table_z: scene.table.as_ref().map(|t| t.height),
    };
    let planned: Vec<LinkId> = plan.finger_normals.iter().map(|p| p.link).collect();
    Ok(Judge::new(JudgeConfig::default()).judge(&plan.trajectory, &world, &planned))
}
