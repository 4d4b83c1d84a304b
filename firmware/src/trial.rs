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
use gazegrasp_hal::camera::DepthCamera;
use gazegrasp_hal::hand::Hand;
use gazegrasp_sim::arm::{ArmConfig, SimArm, SimClock, Wrist};
use gazegrasp_sim::camera::CarmineConfig;
use gazegrasp_sim::camera_device::SimDepthCamera;
use gazegrasp_sim::faults::{FaultPlan, FaultyArm, FaultyCamera, FaultyHand, Injected};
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
    /// The camera's image size.
    pub camera: CameraMode,
    /// The grasp planner's configuration.
    pub planner: PlannerConfig,
    /// Device faults to inject (`None`: the devices behave). The arm's apply
    /// to every trial; the camera's and the hand's to the simulated camera
    /// and hand of [`run_trial`] and [`run_trial_observed`].
    pub faults: Option<FaultPlan>,
}

/// The simulated Carmine's image size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CameraMode {
    /// 640×480, the paper's.
    #[default]
    Vga,
    /// 320×240, the Carmine's decimated mode (four times fewer pixels).
    Qvga,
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
            camera: CameraMode::Vga,
            planner: PlannerConfig::default(),
            faults: None,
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
    /// Every fault the devices injected (the devices' own, then the arm's).
    pub injected: Vec<Injected>,
    /// Runner ticks until the trial ended.
    pub ticks: u64,
}

/// Simulated time per runner tick.
pub const TICK: Duration = Duration::from_millis(10);

/// Sub-stream of the camera noise under the trial seed.
const STREAM_NOISE: u64 = 0x4e4f_4953;

/// The pieces of the simulated rig that a trial's devices are built from.
pub struct Rig {
    /// The scene, with the trial's pose jitter applied.
    pub scene: Arc<Scene>,
    /// Ξ, the candidate views.
    pub views: ViewSet,
    /// The simulated camera's model (intrinsics, noise).
    pub camera: CarmineConfig,
    /// The camera-noise seed derived from the trial seed.
    pub noise_seed: u64,
    /// The simulated arm's wrist (the camera pose now).
    pub wrist: Wrist,
    /// The trial's virtual clock.
    pub clock: SimClock,
}

/// The arm of every trial: the simulated arm behind the fault injector of
/// [`TrialSetup::faults`] (which passes everything through when no arm fault
/// is planned).
pub type TrialArm = FaultyArm<SimArm>;

/// The camera and hand of a trial and how its loop advances time. The arm is
/// always the simulated [`TrialArm`] and the clock the virtual [`SimClock`];
/// [`run_trial`] uses the simulated camera and hand, the firmware's `hw`
/// module the hardware drivers.
pub trait Devices {
    /// The depth camera.
    type Camera: DepthCamera;
    /// The hand.
    type Hand: Hand;

    /// Builds the camera and the hand.
    fn build(&mut self, rig: &Rig) -> anyhow::Result<(Self::Camera, Self::Hand)>;

    /// Called after every runner tick: moves the clock on by [`TICK`] (and
    /// does the devices' periodic work on the way).
    fn advance<B: Executable>(
        &mut self,
        _runner: &mut Runner<B, Self::Camera, TrialArm, Self::Hand, SimClock>,
        clock: &SimClock,
    ) -> anyhow::Result<()> {
        clock.advance(TICK);
        Ok(())
    }

    /// Called once when the trial is over, before the verdict.
    fn finish<B: Executable>(
        &mut self,
        _runner: &mut Runner<B, Self::Camera, TrialArm, Self::Hand, SimClock>,
        _clock: &SimClock,
    ) -> anyhow::Result<()> {
        Ok(())
    }

    /// The faults the camera and hand injected (after [`Devices::finish`]).
    fn injected(&self) -> Vec<Injected> {
        Vec::new()
    }
}

/// The simulated camera of [`run_trial`], behind its fault injector.
pub type SimCamera = FaultyCamera<SimDepthCamera, SimClock>;

/// The simulated hand of [`run_trial`], behind its fault injector.
pub type TrialHand = FaultyHand<SimHand>;

/// The runner of a simulated trial, as [`TrialObserver::after_tick`] sees it.
pub type SimRunner<B> = Runner<B, SimCamera, TrialArm, TrialHand, SimClock>;

/// Watches (and may steer) a simulated trial from outside: the hooks of
/// [`run_trial_observed`].
pub trait TrialObserver {
    /// Every trace event, as it happens.
    fn on_event(&mut self, _event: &TraceEvent) {}
    /// After every runner tick (before the clock advances) and once at the
    /// end: the runner with its controller and devices, e.g. to type
    /// console commands or to inspect what the arm was commanded.
    fn after_tick<B: Executable>(&mut self, _runner: &mut SimRunner<B>) {}
}

impl<O: TrialObserver> TrialObserver for &mut O {
    fn on_event(&mut self, event: &TraceEvent) {
        (**self).on_event(event)
    }
    fn after_tick<B: Executable>(&mut self, runner: &mut SimRunner<B>) {
        (**self).after_tick(runner)
    }
}

/// The simulated camera and hand of [`run_trial`], with the camera and hand
/// faults of the plan, and an observer.
struct SimDevices<'o, O> {
    plan: FaultPlan,
    observer: &'o std::cell::RefCell<O>,
    injected: Vec<Injected>,
}

impl<O: TrialObserver> Devices for SimDevices<'_, O> {
    type Camera = SimCamera;
    type Hand = TrialHand;

    fn build(&mut self, rig: &Rig) -> anyhow::Result<(SimCamera, TrialHand)> {
        let camera = SimDepthCamera::new(
            rig.scene.clone(),
            rig.camera,
            rig.noise_seed,
            rig.wrist.clone(),
            rig.clock.clone(),
        )
        .map_err(|e| anyhow!("camera: {e}"))?;
        Ok((
            FaultyCamera::new(camera, &self.plan, rig.clock.clone()),
            FaultyHand::new(SimHand::new(), &self.plan),
        ))
    }

    fn advance<B: Executable>(
        &mut self,
        runner: &mut SimRunner<B>,
        clock: &SimClock,
    ) -> anyhow::Result<()> {
        self.observer.borrow_mut().after_tick(runner);
        clock.advance(TICK);
        Ok(())
    }

    fn finish<B: Executable>(
        &mut self,
        runner: &mut SimRunner<B>,
        _clock: &SimClock,
    ) -> anyhow::Result<()> {
        self.observer.borrow_mut().after_tick(runner);
        self.injected = runner.camera_mut().injected().to_vec();
        self.injected
            .extend_from_slice(runner.hand_mut().injected());
        Ok(())
    }

    fn injected(&self) -> Vec<Injected> {
        self.injected.clone()
    }
}

/// Runs one trial. `on_event` sees every trace event as it happens (for
/// printing), with the controller's backend for context.
pub fn run_trial(
    setup: &TrialSetup,
    models: &[Model],
    mut on_event: impl FnMut(&TraceEvent),
) -> anyhow::Result<TrialReport> {
    /// Forwards events to a closure.
    struct Events<F>(F);
    impl<F: FnMut(&TraceEvent)> TrialObserver for Events<F> {
        fn on_event(&mut self, event: &TraceEvent) {
            (self.0)(event)
        }
    }
    run_trial_observed(setup, models, &mut Events(&mut on_event))
}

/// [`run_trial`] with an observer that also sees the runner after every
/// tick.
pub fn run_trial_observed<O: TrialObserver>(
    setup: &TrialSetup,
    models: &[Model],
    observer: &mut O,
) -> anyhow::Result<TrialReport> {
    let observer = std::cell::RefCell::new(observer);
    let mut devices = SimDevices {
        plan: setup.faults.clone().unwrap_or_default(),
        observer: &observer,
        injected: Vec::new(),
    };
    run_trial_with(setup, models, &mut devices, |e| {
        observer.borrow_mut().on_event(e)
    })
}

/// [`run_trial`] with the camera and hand of `devices`.
pub fn run_trial_with<D: Devices>(
    setup: &TrialSetup,
    models: &[Model],
    devices: &mut D,
    mut on_event: impl FnMut(&TraceEvent),
) -> anyhow::Result<TrialReport> {
    let wall = WallInstant::now();
    let mut scene = setup.scene.clone();
    if let Some(j) = setup.jitter {
        scene.randomise_poses(setup.seed, 0, j);
    }
    let scene = Arc::new(scene);
    let views = ViewSet::standard();
    let cam_base = match setup.camera {
        CameraMode::Vga => CarmineConfig::vga(),
        CameraMode::Qvga => CarmineConfig::qvga(),
    };
    let cam_cfg = if setup.noise {
        cam_base
    } else {
        cam_base.noise_free()
    };
    let pixels = cam_cfg.intrinsics.pixel_count();
    let mut storage = HostStorage::new(&setup.capacities, pixels);
    let planner = Planner::new(setup.planner);
    let backend = ActiveVision::new(setup.active, views.clone(), models, planner, storage.lend())
        .map_err(|e| anyhow!("backend: {e}"))?;
    let controller = Controller::new(backend, setup.controller, setup.seed)
        .map_err(|e| anyhow!("configuration: {e}"))?;

    let clock = SimClock::new(Instant::ZERO);
    let arm = SimArm::new(ArmConfig::default(), clock.clone(), *views.head());
    let wrist = arm.wrist();
    let plan = setup.faults.clone().unwrap_or_default();
    let arm: TrialArm = FaultyArm::new(arm, &plan);
    let noise_seed = Prng::derive(setup.seed, &[STREAM_NOISE]).next_u64();
    let rig = Rig {
        scene: scene.clone(),
        views: views.clone(),
        camera: cam_cfg,
        noise_seed,
        wrist,
        clock: clock.clone(),
    };
    let (camera, hand) = devices.build(&rig)?;
    let mut runner = Runner::new(controller, camera, arm, hand, clock.clone());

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
        devices.advance(&mut runner, &clock)?;
    }
    let sim_time = clock.now().saturating_duration_since(Instant::ZERO);
    devices.finish(&mut runner, &clock)?;
    let mut injected = devices.injected();
    injected.extend_from_slice(runner.arm_mut().injected());
    let ticks = runner.stats().ticks;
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
        sim_time,
        trial_ms: wall.elapsed().as_secs_f64() * 1e3,
        injected,
        ticks,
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
