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
use gazegrasp_core::controller::{
    Config, Controller, GraspId, Phase, Strategy, Summary, TraceEvent,
};
use gazegrasp_core::grasp::{
    Candidate, Demonstration, GraspModel, GraspPlan, GraspType, LearnConfig, Planner,
    PlannerConfig, QueryKernel,
};
use gazegrasp_core::hand::Waypoint;
use gazegrasp_core::math::Vec3;
use gazegrasp_core::math::{Pose, pose_is_finite};
use gazegrasp_core::nbv::grid::{Cell, ZEntry};
use gazegrasp_core::octree::{Node, ProjectiveIntegrator};
use gazegrasp_core::perception::{CloudPoint, IndexEntry, Label, SpatialIndex};
use gazegrasp_core::rng::Prng;
use gazegrasp_core::snapshot::{Reader, SnapshotError, Writer};
use gazegrasp_core::surface::SurfacePoint;
use gazegrasp_core::views::ViewSet;
use gazegrasp_hal::camera::DepthCamera;
use gazegrasp_hal::hand::Hand;
use gazegrasp_sim::arm::{ArmConfig, SimArm, SimClock, Wrist};
use gazegrasp_sim::camera::CarmineConfig;
use gazegrasp_sim::camera_device::SimDepthCamera;
use gazegrasp_sim::faults::{FaultPlan, FaultyArm, FaultyCamera, FaultyHand, Injected};
use gazegrasp_sim::hand_device::SimHand;
use gazegrasp_sim::judge::{Judge, JudgeConfig, Judgement};
use gazegrasp_sim::scene::{PoseJitter, Scene};
use gazegrasp_sim::threads::Threads;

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
    /// Γ points. 150 000 by default: camera noise makes Γ's shell two to
    /// four voxels thick, and a trial's Γ reaches 70 000–86 000 points on
    /// the large objects (bucket, dustpan, jug); the 60 000 of earlier
    /// versions filled, and new surface was dropped (firmware/EVALUATION.md,
    /// "Γ's store"). About 150 bytes a point across Γ's buffers.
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
            cloud: 150_000,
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
    occupancy: Vec<u32>,
    candidates: Vec<Candidate>,
    block: Vec<Cell>,
    zbuffer: Vec<ZEntry>,
    grasps: Vec<Option<GraspPlan>>,
    threads: Threads,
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
            occupancy: vec![0; gazegrasp_core::grasp::OCCUPANCY_WORDS],
            candidates: vec![Candidate::ZERO; caps.candidates],
            block: vec![Cell::EMPTY; caps.block],
            zbuffer: vec![ZEntry::EMPTY; caps.virtual_pixels],
            grasps: vec![None; caps.grasps],
            threads: Threads::default(),
        }
    }

    /// Plans on up to `n` threads from now on (one by default; the plans are
    /// the same whatever the number, only the wall time changes).
    pub fn set_threads(&mut self, n: usize) {
        self.threads = Threads::new(n);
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
            occupancy: &mut self.occupancy,
            candidates: &mut self.candidates,
            block: &mut self.block,
            zbuffer: &mut self.zbuffer,
            grasps: &mut self.grasps,
            fork: &self.threads,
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
    /// The camera's projector shadows on or off (off by default:
    /// [`gazegrasp_sim::camera::CarmineConfig::with_projector_shadows`];
    /// firmware/EVALUATION.md, "Projector shadows").
    pub shadows: bool,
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
    /// Threads the grasp planner may use (1 by default). Only the wall time
    /// depends on it: the trace is the same, bit for bit.
    pub threads: usize,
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
            shadows: false,
            capacities: Capacities::default(),
            max_sim_time: Duration::from_secs(900),
            camera: CameraMode::Vga,
            planner: PlannerConfig::default(),
            faults: None,
            threads: 1,
        }
    }
}

impl TrialSetup {
    /// Whether `other` sets up the same trial: every field equal, the scenes
    /// the same objects (the same shared meshes, poses and masses) on the
    /// same table.
    fn same_as(&self, other: &TrialSetup) -> bool {
        // Destructured so that a new field cannot be forgotten here.
        let TrialSetup {
            scene,
            seed,
            jitter,
            controller,
            active,
            noise,
            shadows,
            capacities,
            max_sim_time,
            camera,
            planner,
            faults,
            threads,
        } = self;
        let same_scene = scene.name == other.scene.name
            && scene.table == other.scene.table
            && scene.objects.len() == other.scene.objects.len()
            && scene
                .objects
                .iter()
                .zip(&other.scene.objects)
                .all(|(a, b)| {
                    a.name == b.name
                        && Arc::ptr_eq(&a.mesh, &b.mesh)
                        && a.pose() == b.pose()
                        && a.mass_kg == b.mass_kg
                        && a.com == b.com
                });
        same_scene
            && *seed == other.seed
            && *jitter == other.jitter
            && *controller == other.controller
            && *active == other.active
            && *noise == other.noise
            && *shadows == other.shadows
            && *capacities == other.capacities
            && *max_sim_time == other.max_sim_time
            && *camera == other.camera
            && *planner == other.planner
            && *faults == other.faults
            && *threads == other.threads
    }
}

/// The largest `query_samples` [`TrialSetup::apply_planner_options`] takes
/// (each sample costs 2 × 16 slots of workspace).
pub const MAX_QUERY_SAMPLES: usize = 1 << 16;

impl TrialSetup {
    /// Applies comma-separated `key=value` planner options (`run` and
    /// `eval`'s `--planner`): `com_sigma=M`, `back_reach=M` (metres, finite,
    /// ≥ 0), `seat_hand=on|off`, `settle_fingers=on|off`,
    /// `touch_fingers=on|off`, `stage1_steps=N`,
    /// `stage2_steps=N` (0 … 10 000), `stage2_fill=N` (0 … 10⁶),
    /// `hold_mass=KG` (0 … 100), `hold_touch=M`, `hold_top=N` (0 … 10⁶),
    /// `hold_expert=W` and `level_approach=W` (0 … 1000), `repair=on|off`, `repair_reserve=N`
    /// (0 … 10⁶), `execute_repaired=on|off`
    /// ([`ActiveConfig::execute_repaired`]), `query_samples=N` (1 …
    /// [`MAX_QUERY_SAMPLES`]; the workspace grows to hold them) and
    /// `every_type=on|off` (plan every grasp type and keep the best-scoring
    /// grasp: [`ActiveConfig::every_grasp_type`]) and `hold_verdict=on|off`
    /// (the controller's use of the planner's hold verdict:
    /// [`Config::hold_verdict`]). Nothing is changed when any item is
    /// refused.
    pub fn apply_planner_options(&mut self, list: &str) -> anyhow::Result<()> {
        let mut planner = self.planner;
        let mut caps = self.capacities;
        let mut every_type = self.active.every_grasp_type;
        let mut execute_repaired = self.active.execute_repaired;
        let mut hold_verdict = self.controller.hold_verdict;
        for item in list.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| anyhow!("planner option {item:?} is not key=value"))?;
            let (key, value) = (key.trim(), value.trim());
            let metres = || -> anyhow::Result<f32> {
                let v: f32 = value
                    .parse()
                    .map_err(|_| anyhow!("{key} wants a distance in m, got {value:?}"))?;
                if v.is_finite() && v >= 0.0 {
                    Ok(v)
                } else {
                    Err(anyhow!(
                        "{key} wants a finite distance ≥ 0 m, got {value:?}"
                    ))
                }
            };
            let on_off = || match value {
                "on" | "true" => Ok(true),
                "off" | "false" => Ok(false),
                _ => Err(anyhow!("{key} wants on or off, got {value:?}")),
            };
            // A finite number 0 … max, described as `what`.
            let within = |what: &str, max: f32| -> anyhow::Result<f32> {
                let v: f32 = value
                    .parse()
                    .map_err(|_| anyhow!("{key} wants {what}, got {value:?}"))?;
                if v.is_finite() && (0.0..=max).contains(&v) {
                    Ok(v)
                } else {
                    Err(anyhow!("{key} wants {what} 0 … {max}, got {value:?}"))
                }
            };
            let count = |max: usize| -> anyhow::Result<usize> {
                match value.parse::<usize>() {
                    Ok(n) if n <= max => Ok(n),
                    _ => Err(anyhow!(
                        "{key} wants a whole number 0 … {max}, got {value:?}"
                    )),
                }
            };
            match key {
                "com_sigma" => planner.com_sigma = metres()?,
                "back_reach" => planner.back_reach = metres()?,
                "seat_hand" => planner.seat_hand = on_off()?,
                "settle_fingers" => planner.settle_fingers = on_off()?,
                "touch_fingers" => planner.touch_fingers = on_off()?,
                "repair" => planner.repair = on_off()?,
                "repair_reserve" => planner.repair_reserve = count(1_000_000)?,
                "execute_repaired" => execute_repaired = on_off()?,
                "stage1_steps" => planner.stage1_steps = count(10_000)?,
                "stage2_steps" => planner.stage2_steps = count(10_000)?,
                "stage2_fill" => planner.stage2_fill = count(1_000_000)?,
                "hold_mass" => planner.hold_mass = within("a mass in kg", 100.0)?,
                "hold_touch" => planner.hold_touch = metres()?,
                "hold_top" => planner.hold_top = count(1_000_000)?,
                "hold_expert" => planner.hold_expert = within("a weight", 1000.0)?,
                "level_approach" => planner.level_approach = within("a weight", 1000.0)?,
                "query_samples" => {
                    let n = count(MAX_QUERY_SAMPLES)?;
                    if n == 0 {
                        anyhow::bail!("query_samples wants at least 1");
                    }
                    planner.query_samples = n;
                    caps.query_per_link = caps.query_per_link.max(n);
                }
                "every_type" => every_type = on_off()?,
                "hold_verdict" => hold_verdict = on_off()?,
                other => anyhow::bail!(
                    "unknown planner option {other:?} (com_sigma, back_reach, seat_hand, settle_fingers, touch_fingers, repair, repair_reserve, execute_repaired, stage1_steps, stage2_steps, stage2_fill, hold_mass, hold_touch, hold_top, hold_expert, level_approach, query_samples, every_type, hold_verdict)"
                ),
            }
        }
        self.planner = planner;
        self.capacities = caps;
        self.active.every_grasp_type = every_type;
        self.active.execute_repaired = execute_repaired;
        self.controller.hold_verdict = hold_verdict;
        Ok(())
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
pub struct SimDevices<'o, O> {
    plan: FaultPlan,
    observer: &'o std::cell::RefCell<O>,
    injected: Vec<Injected>,
}

impl<'o, O: TrialObserver> SimDevices<'o, O> {
    /// The simulated devices with the faults of `plan` (none:
    /// [`FaultPlan::none`]), reporting to `observer`.
    pub fn new(plan: FaultPlan, observer: &'o std::cell::RefCell<O>) -> Self {
        SimDevices {
            plan,
            observer,
            injected: Vec::new(),
        }
    }
}

/// An observer that watches nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoObserver;

impl TrialObserver for NoObserver {}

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

/// A trial's state right after its first view: the head view integrated
/// and planned on, the next view not yet chosen. Up to here a trial does
/// not depend on its strategy — nbv and the random baseline first part at the
/// choice of the second view — so a trial of another strategy (same scene,
/// seed and everything else) can go on from it ([`run_trial_from`]) instead
/// of repeating the first capture, integration and plan. `gazegrasp eval`
/// does so for the random trial of each object and trial.
pub struct FirstView {
    /// [`Trial::checkpoint`] at that point.
    checkpoint: Vec<u8>,
    /// The trace up to it.
    trace: Vec<TraceEvent>,
    /// The setup it was taken with.
    setup: TrialSetup,
}

/// [`run_trial`] (nothing printed) that also keeps the trial's
/// [`FirstView`], when it reached one: still in phase 1 with one view, the
/// controller's first frame handled.
pub fn run_trial_keeping_first_view(
    setup: &TrialSetup,
    models: &[Model],
) -> anyhow::Result<(TrialReport, Option<FirstView>)> {
    let observer = std::cell::RefCell::new(NoObserver);
    let mut devices = SimDevices::new(setup.faults.clone().unwrap_or_default(), &observer);
    let mut storage = HostStorage::new(&setup.capacities, setup.pixels());
    let mut trial = Trial::new(setup, models, &mut storage, &mut devices)?;
    let mut first = None;
    loop {
        let progress = trial.advance(&mut |_| {})?;
        if progress == Progress::Ended {
            break;
        }
        if first.is_none() && !trial.faulty {
            let s = trial.controller().summary();
            let integrated = trial.trace().iter().any(|e| {
                matches!(
                    e.event,
                    gazegrasp_core::controller::Event::Integrated { .. }
                )
            });
            if s.views == 1 && s.phase.is_phase1() && integrated {
                let t0 = WallInstant::now();
                let checkpoint = trial.checkpoint()?;
                log::debug!(
                    "first view: {} bytes of checkpoint in {:.1} ms, trial at {:.1} ms",
                    checkpoint.len(),
                    t0.elapsed().as_secs_f64() * 1e3,
                    trial.wall.elapsed().as_secs_f64() * 1e3
                );
                first = Some(FirstView {
                    checkpoint,
                    trace: trial.trace().to_vec(),
                    setup: setup.clone(),
                });
            }
        }
    }
    Ok((trial.finish()?, first))
}

/// The trial of `setup` (nothing printed), going on from `first` when it was
/// taken with the same setup but for the controller's strategy: the same
/// report as [`run_trial`]'s but for `trial_ms` and `ticks`, which then
/// count only what was run from `first` on (tested:
/// `firmware/tests/first_view.rs`). Otherwise (another scene, seed or
/// setting, or a checkpoint that does not load) the trial runs from its
/// start. Also returns whether it went on from `first`.
pub fn run_trial_from(
    setup: &TrialSetup,
    models: &[Model],
    first: Option<&FirstView>,
) -> anyhow::Result<(TrialReport, bool)> {
    let observer = std::cell::RefCell::new(NoObserver);
    let mut devices = SimDevices::new(setup.faults.clone().unwrap_or_default(), &observer);
    let mut storage = HostStorage::new(&setup.capacities, setup.pixels());
    let mut trial = Trial::new(setup, models, &mut storage, &mut devices)?;
    let mut prefix = Vec::new();
    let t0 = WallInstant::now();
    if let Some(f) = first.filter(|f| f.shares_prefix_with(setup))
        && trial.resume(&f.checkpoint).is_ok()
    {
        log::debug!("resumed in {:.1} ms", t0.elapsed().as_secs_f64() * 1e3);
        match trial
            .runner_mut()
            .controller_mut()
            .set_config(setup.controller)
        {
            Ok(()) => {
                log::debug!(
                    "{} seed {}: going on from the first view",
                    setup.scene.name,
                    setup.seed
                );
                prefix = f.trace.clone();
            }
            Err(_) => trial.restart(),
        }
    }
    while trial.advance(&mut |_| {})? != Progress::Ended {}
    let mut report = trial.finish()?;
    let resumed = !prefix.is_empty();
    if resumed {
        prefix.append(&mut report.trace);
        report.trace = prefix;
    }
    Ok((report, resumed))
}

impl FirstView {
    /// Whether a trial of `setup` goes the same way as this one's up to the
    /// first view: the same setup in every field but the strategy, and both
    /// strategies nbv or the random baseline. Those two take the head view
    /// first and, at one view, stop phase 1 only when CHECKSTOP holds (the
    /// random baseline's budget can only keep it going longer), and no
    /// first view is kept once phase 1 has stopped. The full-reconstruction
    /// and single-view baselines stop by their own rules, so they do not
    /// share it.
    fn shares_prefix_with(&self, setup: &TrialSetup) -> bool {
        let shares = |s: Strategy| matches!(s, Strategy::Nbv | Strategy::Random { .. });
        if !(shares(setup.controller.strategy) && shares(self.setup.controller.strategy)) {
            return false;
        }
        let mut other = setup.clone();
        other.controller.strategy = self.setup.controller.strategy;
        other.same_as(&self.setup)
    }
}

/// [`run_trial`] with the camera and hand of `devices`.
pub fn run_trial_with<D: Devices>(
    setup: &TrialSetup,
    models: &[Model],
    devices: &mut D,
    mut on_event: impl FnMut(&TraceEvent),
) -> anyhow::Result<TrialReport> {
    let mut storage = HostStorage::new(&setup.capacities, setup.pixels());
    let mut trial = Trial::new(setup, models, &mut storage, devices)?;
    while trial.advance(&mut on_event)? != Progress::Ended {}
    trial.finish()
}

/// Where [`Trial::advance`] stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    /// The controller handled an input (a device result or a passed
    /// deadline) and emitted trace events; no device is busy. The console
    /// stops here, and checkpoints are taken here.
    Handled,
    /// The trial is over (or hit the simulated-time limit).
    Ended,
}

/// A trial in progress: the runner over the production backend and the
/// devices of `D` on the virtual clock, advanced one controller input at a
/// time ([`Trial::advance`]) or to the end. [`run_trial`] and the console
/// both drive it, so a stepped trial is the same trial.
pub struct Trial<'s, 'd, D: Devices> {
    runner: Runner<ActiveVision<'s>, D::Camera, TrialArm, D::Hand, SimClock>,
    devices: &'d mut D,
    scene: Arc<Scene>,
    clock: SimClock,
    limit: Instant,
    trace: Vec<TraceEvent>,
    fresh: Vec<TraceEvent>,
    /// The runner has made progress and not yet dispatched.
    half: bool,
    ended: bool,
    sim_time: Option<Duration>,
    wall: WallInstant,
    /// Faults are planned (such trials cannot be checkpointed).
    faulty: bool,
    /// [`TrialSetup::rig_id`] of the setup the trial was built from.
    rig_id: u64,
}

impl TrialSetup {
    /// A fingerprint of what shapes a trial's rig and backend beyond its
    /// scene name and seed: the jitter, the camera (image size, noise,
    /// shadows), the backend's and the planner's configurations, the
    /// capacities and the time limit (not the controller's configuration,
    /// which a checkpoint carries itself, nor the planner's thread count,
    /// which changes no trace). FNV-1a over their `Debug` text, which is
    /// the same on every build of this code.
    pub fn rig_id(&self) -> u64 {
        // Destructured so that a new field cannot be forgotten here.
        let TrialSetup {
            scene: _,
            seed: _,
            jitter,
            controller: _,
            active,
            noise,
            shadows,
            capacities,
            max_sim_time,
            camera,
            planner,
            faults: _,
            threads: _,
        } = self;
        let text = format!(
            "{:?}",
            (
                jitter,
                camera,
                noise,
                shadows,
                active,
                planner,
                capacities,
                max_sim_time
            )
        );
        text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
            (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
        })
    }

    /// The camera model of the trial (image size, noise and projector
    /// shadows on or off).
    pub fn camera_config(&self) -> CarmineConfig {
        let base = match self.camera {
            CameraMode::Vga => CarmineConfig::vga(),
            CameraMode::Qvga => CarmineConfig::qvga(),
        };
        let base = if self.shadows {
            base.with_projector_shadows()
        } else {
            base
        };
        if self.noise { base } else { base.noise_free() }
    }

    /// Pixels of the trial's frames.
    pub fn pixels(&self) -> usize {
        self.camera_config().intrinsics.pixel_count()
    }

    /// The scene with the trial's pose jitter applied.
    pub fn jittered_scene(&self) -> Scene {
        let mut scene = self.scene.clone();
        if let Some(j) = self.jitter {
            scene.randomise_poses(self.seed, 0, j);
        }
        scene
    }
}

impl<'s, 'd, D: Devices> Trial<'s, 'd, D> {
    /// Sets up a trial over `storage` (sized for `setup`: see
    /// [`TrialSetup::pixels`]) with the devices of `devices`.
    pub fn new(
        setup: &TrialSetup,
        models: &'s [Model],
        storage: &'s mut HostStorage,
        devices: &'d mut D,
    ) -> anyhow::Result<Self> {
        let wall = WallInstant::now();
        let scene = Arc::new(setup.jittered_scene());
        let views = ViewSet::standard();
        let cam_cfg = setup.camera_config();
        if storage.scan.len() != cam_cfg.intrinsics.pixel_count() {
            return Err(anyhow!(
                "trial storage sized for {} pixels, the camera has {}",
                storage.scan.len(),
                cam_cfg.intrinsics.pixel_count()
            ));
        }
        let planner = Planner::new(setup.planner);
        storage.set_threads(setup.threads);
        let backend =
            ActiveVision::new(setup.active, views.clone(), models, planner, storage.lend())
                .map_err(|e| anyhow!("backend: {e}"))?;
        let controller = Controller::new(backend, setup.controller, setup.seed)
            .map_err(|e| anyhow!("configuration: {e}"))?;

        let clock = SimClock::new(Instant::ZERO);
        let arm = SimArm::new(ArmConfig::default(), clock.clone(), *views.head());
        let wrist = arm.wrist();
        let plan = setup.faults.clone().unwrap_or_default();
        let faulty = !plan.is_inert();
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
        // The controller's `Started`: reported by the first `advance`, not
        // taken for a step.
        let mut fresh = Vec::new();
        while let Some(e) = runner.controller_mut().poll_event() {
            fresh.push(e);
        }
        Ok(Trial {
            runner,
            devices,
            scene,
            clock,
            limit: Instant::ZERO.saturating_add(setup.max_sim_time),
            trace: Vec::new(),
            fresh,
            half: false,
            ended: false,
            sim_time: None,
            wall,
            faulty,
            rig_id: setup.rig_id(),
        })
    }

    /// The runner (controller and devices).
    pub fn runner(&self) -> &Runner<ActiveVision<'s>, D::Camera, TrialArm, D::Hand, SimClock> {
        &self.runner
    }

    /// The runner, mutably (console commands).
    pub fn runner_mut(
        &mut self,
    ) -> &mut Runner<ActiveVision<'s>, D::Camera, TrialArm, D::Hand, SimClock> {
        &mut self.runner
    }

    /// The controller.
    pub fn controller(&self) -> &Controller<ActiveVision<'s>> {
        self.runner.controller()
    }

    /// The scene as simulated (with the trial's jitter).
    pub fn scene(&self) -> &Arc<Scene> {
        &self.scene
    }

    /// The virtual clock.
    pub fn clock(&self) -> &SimClock {
        &self.clock
    }

    /// Every trace event so far.
    pub fn trace(&self) -> &[TraceEvent] {
        &self.trace
    }

    /// True once [`Trial::advance`] has returned [`Progress::Ended`].
    pub fn is_over(&self) -> bool {
        self.ended
    }

    fn drain(&mut self, on_event: &mut impl FnMut(&TraceEvent)) {
        for e in self.fresh.drain(..) {
            on_event(&e);
            self.trace.push(e);
        }
    }

    /// Runs the loop until the controller has handled the next input (and
    /// emitted its trace events) or the trial ends. `on_event` sees every
    /// trace event as it happens.
    pub fn advance(&mut self, on_event: &mut impl FnMut(&TraceEvent)) -> anyhow::Result<Progress> {
        if self.ended {
            return Ok(Progress::Ended);
        }
        self.drain(on_event);
        loop {
            if !self.half {
                if self.runner.finished() {
                    self.end()?;
                    return Ok(Progress::Ended);
                }
                self.runner.progress(&mut self.fresh);
                self.half = true;
                if !self.fresh.is_empty() {
                    self.drain(on_event);
                    return Ok(Progress::Handled);
                }
            }
            self.runner.dispatch(&mut self.fresh);
            self.half = false;
            self.drain(on_event);
            if self.clock.now() >= self.limit {
                self.runner.controller_mut().stop(self.clock.now());
                self.runner.tick(&mut self.fresh);
                self.drain(on_event);
                self.end()?;
                return Ok(Progress::Ended);
            }
            self.devices.advance(&mut self.runner, &self.clock)?;
        }
    }

    /// Stops the trial now (the console's `stop` at the end of a session).
    pub fn stop(&mut self, on_event: &mut impl FnMut(&TraceEvent)) -> anyhow::Result<()> {
        if !self.ended {
            self.runner.controller_mut().stop(self.clock.now());
            self.runner.tick(&mut self.fresh);
            self.drain(on_event);
        }
        Ok(())
    }

    fn end(&mut self) -> anyhow::Result<()> {
        self.ended = true;
        self.sim_time = Some(self.clock.now().saturating_duration_since(Instant::ZERO));
        self.devices.finish(&mut self.runner, &self.clock)
    }

    /// The report of the trial (run it to the end first; a trial cut short
    /// is reported in the phase it reached).
    pub fn finish(mut self) -> anyhow::Result<TrialReport> {
        let (summary, grasp, verdict, reason, judgement) = self.outcome()?;
        let mut injected = self.devices.injected();
        injected.extend_from_slice(self.runner.arm_mut().injected());
        let ticks = self.runner.stats().ticks;
        let sim_time = self
            .sim_time
            .unwrap_or_else(|| self.clock.now().saturating_duration_since(Instant::ZERO));
        Ok(TrialReport {
            trace: self.trace,
            summary,
            verdict,
            reason,
            judgement,
            grasp,
            sim_time,
            trial_ms: self.wall.elapsed().as_secs_f64() * 1e3,
            injected,
            ticks,
        })
    }

    /// The verdict and its reason as the trial stands (the judge's, when a
    /// grasp was executed).
    pub fn verdict(&self) -> anyhow::Result<(String, String)> {
        let (_, _, v, r, _) = self.outcome()?;
        Ok((v, r))
    }

    #[allow(clippy::type_complexity)]
    fn outcome(
        &self,
    ) -> anyhow::Result<(
        Summary,
        Option<GraspPlan>,
        String,
        String,
        Option<Judgement>,
    )> {
        let c = self.runner.controller();
        let summary = c.summary();
        let grasp = summary.grasp.and_then(|g| c.backend().grasp(g).cloned());
        let (verdict, reason, judgement) = match (summary.phase, &grasp) {
            (Phase::Done, Some(plan)) => {
                let j = judge(&self.scene, plan).context("judging the executed grasp")?;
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
        Ok((summary, grasp, verdict, reason, judgement))
    }
}

/// Tag of the simulated rig's section of a trial checkpoint.
const SECTION_RIG: u32 = 0x5249_4753;

/// What a trial checkpoint says about itself before anything is restored.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CheckpointInfo {
    /// The scene's name.
    pub scene: String,
    /// The trial seed.
    pub seed: u64,
}

impl CheckpointInfo {
    /// Reads the header of a checkpoint written by [`Trial::checkpoint`]
    /// (checking its checksum).
    pub fn read(bytes: &[u8]) -> Result<CheckpointInfo, SnapshotError> {
        let mut r = Reader::open(bytes)?;
        if r.take::<u32>()? != SECTION_RIG {
            return Err(SnapshotError::Malformed);
        }
        let scene: &str = r.take()?;
        let seed: u64 = r.take()?;
        Ok(CheckpointInfo {
            scene: scene.to_string(),
            seed,
        })
    }
}

impl<O: TrialObserver> Trial<'_, '_, SimDevices<'_, O>> {
    /// A checkpoint of the whole trial: the controller (phase, V, T, the
    /// chosen grasp, the PRNG streams), the backend (Γ, Λ, Ω, the held
    /// grasps) and the simulated rig (clock, arm pose, camera counters), in
    /// the framed, checksummed format of [`gazegrasp_core::snapshot`]. Taken
    /// where [`Trial::advance`] stops (no device busy); resuming it with
    /// [`Trial::resume`] on a trial of the same scene and seed continues
    /// with the same trace as the uninterrupted run; one of another setup
    /// ([`TrialSetup::rig_id`]: camera noise or shadows, jitter, planner, …)
    /// is refused.
    pub fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        if self.faulty {
            return Err(anyhow!(
                "a trial with injected faults cannot be checkpointed"
            ));
        }
        if !self.runner.devices_idle() {
            return Err(anyhow!(
                "a device is busy: checkpoints are taken between steps"
            ));
        }
        let c = self.runner.controller();
        let mut buf = vec![0u8; c.snapshot_bound() + 256 + self.scene.name.len()];
        let mut w = Writer::new(&mut buf).map_err(|e| anyhow!("checkpoint: {e}"))?;
        let pose = self.runner.arm().inner().camera_pose();
        let (rendered, delivered) = self.runner.camera().inner().counters();
        let rig = (
            SECTION_RIG,
            self.scene.name.as_str(),
            c.seed(),
            self.half,
            self.ended,
            self.clock.now(),
            pose,
            rendered,
            delivered,
            self.rig_id,
        );
        w.put(&rig)
            .and_then(|()| c.save_into(&mut w))
            .map_err(|e| anyhow!("checkpoint: {e}"))?;
        let n = w.finish().map_err(|e| anyhow!("checkpoint: {e}"))?;
        buf.truncate(n);
        Ok(buf)
    }

    /// Resumes from a checkpoint of [`Trial::checkpoint`]. It must be of
    /// this trial's scene, seed and [`TrialSetup::rig_id`]. A corrupted,
    /// truncated or foreign checkpoint is refused with the reason, and the
    /// trial starts fresh from its beginning (the same seed).
    pub fn resume(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let res = self.try_resume(bytes);
        if res.is_err() {
            self.restart();
        }
        res
    }

    fn try_resume(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = Reader::open(bytes)?;
        type Rig<'a> = (u32, &'a str, u64, bool, bool, Instant, Pose, u64, u32, u64);
        let (tag, scene, seed, half, ended, now, pose, rendered, delivered, rig_id): Rig<'_> =
            r.take()?;
        if tag != SECTION_RIG {
            return Err(SnapshotError::Malformed);
        }
        if scene != self.scene.name
            || seed != self.runner.controller().seed()
            || rig_id != self.rig_id
        {
            return Err(SnapshotError::Mismatch);
        }
        if !pose_is_finite(&pose) {
            return Err(SnapshotError::Malformed);
        }
        self.runner.controller_mut().restore_from(&mut r)?;
        r.finish()?;
        self.clock.rewind(now);
        self.runner.arm_mut().inner_mut().place(pose);
        self.runner
            .camera_mut()
            .inner_mut()
            .restore_counters(rendered, delivered);
        self.runner.forget_devices();
        self.half = half;
        self.ended = ended;
        self.sim_time = None;
        self.fresh.clear();
        self.trace.clear();
        Ok(())
    }

    /// Back to the start of the trial with its seed: the controller and the
    /// backend reset, the rig at the head view at time zero.
    fn restart(&mut self) {
        let seed = self.runner.controller().seed();
        self.clock.rewind(Instant::ZERO);
        let head = *ViewSet::standard().head();
        self.runner.arm_mut().inner_mut().place(head);
        self.runner.camera_mut().inner_mut().restore_counters(0, 0);
        self.runner.forget_devices();
        self.runner.controller_mut().reset(Instant::ZERO, seed);
        self.half = false;
        self.ended = false;
        self.sim_time = None;
        self.fresh.clear();
        while let Some(e) = self.runner.controller_mut().poll_event() {
            self.fresh.push(e);
        }
        self.trace.clear();
    }
}

/// The judge's verdict on `plan` against the object of `scene` nearest to the
/// planned contacts, the scene's other objects in the way
/// ([`gazegrasp_sim::judge::judge_in_scene`]).
pub fn judge(scene: &Scene, plan: &GraspPlan) -> anyhow::Result<Judgement> {
    gazegrasp_sim::judge::judge_in_scene(&Judge::new(JudgeConfig::default()), scene, plan)
        .ok_or_else(|| anyhow!("the scene has no object"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> TrialSetup {
        TrialSetup::new(gazegrasp_sim::scene::builtin_scene("mug1").unwrap(), 1)
    }

    #[test]
    fn planner_options_set_what_they_name_and_grow_the_workspace() {
        let mut s = setup();
        s.apply_planner_options(
            "com_sigma=0, seat_hand=on,settle_fingers=off,touch_fingers=on,back_reach=0.05,stage1_steps=12,query_samples=8192",
        )
        .unwrap();
        assert_eq!(s.planner.com_sigma, 0.0);
        assert!(s.planner.seat_hand && !s.planner.settle_fingers && s.planner.touch_fingers);
        assert_eq!(s.planner.back_reach, 0.05);
        assert_eq!(s.planner.stage1_steps, 12);
        assert_eq!(s.planner.query_samples, 8192);
        assert_eq!(s.capacities.query_per_link, 8192);
        s.apply_planner_options(
            "stage2_fill=900,hold_mass=0.3,hold_touch=0.005,hold_top=2,hold_expert=4,level_approach=10",
        )
        .unwrap();
        assert_eq!(s.planner.level_approach, 10.0);
        assert_eq!(s.planner.stage2_fill, 900);
        assert_eq!(s.planner.hold_mass, 0.3);
        assert_eq!(s.planner.hold_touch, 0.005);
        assert_eq!(s.planner.hold_top, 2);
        assert_eq!(s.planner.hold_expert, 4.0);
        assert!(!s.active.every_grasp_type);
        s.apply_planner_options("every_type=on").unwrap();
        assert!(s.active.every_grasp_type);
        assert!(!s.controller.hold_verdict);
        s.apply_planner_options("hold_verdict=on").unwrap();
        assert!(s.controller.hold_verdict);
        s.apply_planner_options("hold_verdict=off").unwrap();
        assert!(!s.controller.hold_verdict);
        assert!(s.planner.repair && !s.active.execute_repaired);
        s.apply_planner_options("repair=off,repair_reserve=50,execute_repaired=on")
            .unwrap();
        assert!(!s.planner.repair && s.active.execute_repaired);
        assert_eq!(s.planner.repair_reserve, 50);
        assert!(s.apply_planner_options("execute_repaired=yes").is_err());
        assert!(s.active.execute_repaired);
        // Fewer samples leave the workspace as it was; nothing is a no-op.
        s.apply_planner_options("query_samples=100,").unwrap();
        assert_eq!(s.capacities.query_per_link, 8192);
        let before = (s.planner, s.capacities);
        s.apply_planner_options("").unwrap();
        assert_eq!((s.planner, s.capacities), before);
    }

    #[test]
    fn a_refused_planner_option_changes_nothing() {
        for bad in [
            "com_sigma=-1",
            "com_sigma=nan",
            "back_reach=inf",
            "seat_hand=maybe",
            "stage2_steps=-3",
            "query_samples=0",
            "query_samples=1000000",
            "hold_mass=-0.1",
            "hold_mass=nan",
            "hold_mass=1000",
            "hold_touch=-0.001",
            "hold_top=-1",
            "hold_top=2000000",
            "hold_expert=-1",
            "hold_expert=inf",
            "hold_expert=1e4",
            "stage2_fill=-1",
            "every_type=both",
            "bogus=1",
            "com_sigma",
            // A good item before a bad one is not applied either.
            "com_sigma=0.5,seat_hand=2",
            "every_type=on,bogus=1",
            "hold_verdict=1",
            "hold_verdict=on,hold_top=x",
        ] {
            let mut s = setup();
            let before = (s.planner, s.capacities, s.active, s.controller);
            let e = s.apply_planner_options(bad).unwrap_err().to_string();
            assert!(!e.is_empty());
            assert_eq!(
                (s.planner, s.capacities, s.active, s.controller),
                before,
                "{bad}: {e}"
            );
        }
    }
}
