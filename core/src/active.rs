//! The production [`Backend`]: the paper's Γ, Λ, findGrasp, u1, u2 and
//! p_collision over caller-owned storage.
//!
//! [`ActiveVision`] composes the modules of the core:
//!
//! - `integrate` — Λ ← updateOcTree(Λ, γ, ξ) with the hierarchical projective
//!   integrator ([`crate::octree`]), then Γ ← Γ ⊎ segmented(γ)
//!   ([`crate::perception`]) and the surface features of Γ;
//! - `find_grasp` — findGrasp(Γ, G): the one-shot planner ([`crate::grasp`])
//!   for each learned grasp type, the best-scoring candidate described with
//!   its contacts Ω, τ and F_τ;
//! - `utilities` — u1 of Eq 5 ([`crate::nbv::contact`]); u2 of Eq 13 over
//!   Λ_object or Λc with the visibility pass of Fig. 5
//!   ([`crate::nbv::grid`]);
//! - `p_collision` — Eqs 15–16 over Λc ([`crate::nbv::safety`]).
//!
//! Λ_object is the bounding box of Γ grown by `object_margin` (the paper's
//! voxelised cube of Fig. 3; a partial cloud's box is shallow, so the margin
//! lets the information-gain views "sculpt" beyond the seen surface). Λc is
//! the set of voxels whose centres lie in one of the hand's collision boxes at
//! some pose along τ (sampled at most `sweep_step` apart), less the voxels of
//! the links that are meant to touch the object at the final pose and those
//! within `contact_clearance` of a planned contact — but never the voxels
//! the other links sweep, near a contact or not (they are not meant to touch
//! anything; the judge counts their touch as a collision). On the approach
//! (τ up to the grasp pose with the fingers open) it also holds the
//! occupied cells within half a cell of those links' boxes: a link skimming
//! the seen surface by less than that contains no cell centre, and the
//! judge counts a skim as a collision too.
//!
//! Storage: every buffer comes from [`ActiveStorage`]; the sizes bound the
//! map, the cloud, the candidates and the grasps held for T. Running out is a
//! typed error or a degraded but valid result, never a panic.

use crate::camera::Intrinsics;
use crate::controller::{
    Backend, BackendError, FrameReport, GraspId, GraspReport, MAX_VIEWS, MapStats, PlannedFrame,
    Utility, ViewId, ViewMask,
};
use crate::depth::DepthFrame;
use crate::grasp::{
    Candidate, ContactConfig, Fork, GraspModel, GraspPlan, Planner, PlannerWorkspace, QueryKernel,
};
use crate::hand::{HandConfig, LINK_BOXES, LINKS, Obb, Waypoint};
use crate::math::{Aabb, Pose, Vec3, pose_is_finite};
use crate::nbv::contact;
use crate::nbv::gain::{GainTable, SensorModel};
use crate::nbv::grid::{Cell, UNKNOWN, VirtualCamera, VoxelBlock, ZEntry, quantise};
use crate::nbv::safety::{CollisionModel, Kappa};
use crate::octree::{Node, Octree, OctreeConfig, ProjectiveIntegrator, ScanOptions};
use crate::perception::{
    self, CloudPoint, ClusterConfig, FeatureConfig, IndexEntry, Label, ObjectCloud,
    PerceptionConfig, PerceptionError, Scan,
};
use crate::rng::Prng;
use crate::snapshot::{Reader, SnapshotError, Writer};
use crate::surface::SurfacePoint;
use crate::views::ViewSet;

/// Parameters of the backend.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActiveConfig {
    /// Map resolution, metres (the paper: 2.5 mm).
    pub resolution: f64,
    /// Occupancy map integration options.
    pub scan: ScanOptions,
    /// Back-projection and segmentation.
    pub perception: PerceptionConfig,
    /// Surface features of Γ.
    pub features: FeatureConfig,
    /// Contact extraction of the chosen grasp.
    pub contacts: ContactConfig,
    /// Which clusters of Γ are kept (stray specks are dropped).
    pub clusters: ClusterConfig,
    /// The virtual camera of the visibility passes.
    pub gain_camera: VirtualCamera,
    /// Edge of the cells u2 is evaluated on, in map voxels (1 = the map's
    /// own voxels; 2 = cubes of 8 voxels, eight times cheaper). p_collision
    /// always uses the map's voxels.
    pub gain_cell_voxels: u32,
    /// Growth of bbox(Γ) to Λ_object, metres.
    pub object_margin: f32,
    /// How voxel probabilities enter κ.
    pub collision: CollisionModel,
    /// Voxels this close to a planned contact are not in Λc, metres.
    pub contact_clearance: f32,
    /// Largest hand displacement between swept poses, metres.
    pub sweep_step: f32,
    /// With several grasp models, plan every one and keep the best-scoring
    /// grasp. Off by default: the models are planned in their order and the
    /// first that yields a grasp is taken. A score is a sum over the involved
    /// links' experts, so a model with more links scores lower: the power
    /// grasp (15 links) never outscored the pinch in the trials measured
    /// (README, "Grasp types"), and planning it anyway cost more than the
    /// pinch's own plan (1.8 times on the bench box). Either way the same
    /// draws are taken from the PRNG, so
    /// the two settings give the same trial whenever a later model would not
    /// have won.
    pub every_grasp_type: bool,
    /// Execute a candidate of the planner's repair tier
    /// ([`crate::grasp::PlannerConfig::repair`]) when no grasp type yields
    /// one valid as annealed. Off by default: such a grasp is no grasp, and
    /// the controller goes on looking (firmware/EVALUATION.md, "The repair
    /// tier": executed, they lost nbv trials).
    pub execute_repaired: bool,
    /// Voxel steps along a point's ray that Γ's merge folds a point into an
    /// existing voxel seen from the same side before opening a new one
    /// ([`ObjectCloud::set_fold`]; 0 folds nothing). 0 by default: folding
    /// two steps thins Γ to about one voxel (bucket, 6 views: 49 704 points
    /// against 68 022) but lost trials over five seeds (firmware/EVALUATION.md,
    /// "A thinner Γ").
    pub cloud_fold: u8,
}

/// Whether the controller takes a grasp type's top candidate `top` over the
/// best one so far: a candidate valid as annealed beats a repaired one (the
/// planner ranks its repair tier last, so a repaired top means the type has
/// none valid as annealed), which is taken only with `execute_repaired`;
/// within a tier the higher score wins, the earlier type on a tie.
pub fn takes_grasp(top: &Candidate, best: Option<&Candidate>, execute_repaired: bool) -> bool {
    if top.repaired && !execute_repaired {
        return false;
    }
    best.is_none_or(|b| {
        (!top.repaired && b.repaired) || (top.repaired == b.repaired && top.score > b.score)
    })
}

impl ActiveConfig {
    /// Defaults for the standard workspace (table at z = 0, the crop box of
    /// the view set's centre).
    pub fn standard() -> ActiveConfig {
        let crop = Aabb::from_corners(Vec3::new(-0.25, -0.25, -0.05), Vec3::new(0.25, 0.25, 0.4));
        ActiveConfig {
            resolution: 0.0025,
            scan: ScanOptions {
                max_range: Some(1.5),
                no_return_as_free: false,
            },
            perception: PerceptionConfig {
                backproject: perception::BackprojectConfig::default(),
                segment: perception::SegmentConfig::new(crop),
            },
            features: FeatureConfig::default(),
            contacts: ContactConfig::default(),
            clusters: ClusterConfig::default(),
            gain_camera: VirtualCamera::carmine(160, 120),
            gain_cell_voxels: 2,
            object_margin: 0.03,
            collision: CollisionModel::default(),
            contact_clearance: 0.01,
            sweep_step: 0.01,
            every_grasp_type: false,
            execute_repaired: false,
            cloud_fold: 0,
        }
    }
}

/// Caller-owned buffers of an [`ActiveVision`]. Their lengths are the
/// capacities (see [`ActiveStorage`]'s fields).
pub struct ActiveStorage<'s> {
    /// Octree node pool (8 bytes a node).
    pub nodes: &'s mut [Node],
    /// Projective integrator scratch (`ProjectiveIntegrator::scratch_words`).
    pub integrator: &'s mut [u32],
    /// One back-projected frame (width × height slots).
    pub scan: &'s mut [Vec3],
    /// One frame's segmentation labels (as many as `scan`).
    pub labels: &'s mut [Label],
    /// Segmentation scratch (`SegmentConfig::scratch_len` of the frame grid).
    pub segment_scratch: &'s mut [f32],
    /// Γ's points (the cloud capacity).
    pub cloud: &'s mut [CloudPoint],
    /// Γ's voxel hash table (a power of two ≥ 2 × cloud).
    pub cloud_table: &'s mut [u32],
    /// Spatial index cell starts for the features
    /// (`SpatialIndex::starts_len_for(cloud)`).
    pub index_starts: &'s mut [u32],
    /// Spatial index entries (as many as `cloud`).
    pub index_entries: &'s mut [IndexEntry],
    /// Γ with features (as many as `cloud`).
    pub surface: &'s mut [SurfacePoint],
    /// Cluster labels (as many as `cloud`).
    pub cluster_labels: &'s mut [u32],
    /// Cluster flood-fill queue (as many as `cloud`).
    pub cluster_queue: &'s mut [u32],
    /// Planner: one entry per cloud point.
    pub planner_cloud: &'s mut [(u32, u32)],
    /// Planner: query kernels, `LINKS` equal chunks.
    pub query_kernels: &'s mut [QueryKernel],
    /// Planner: query kernel index, `LINKS` equal chunks.
    pub query_entries: &'s mut [(u32, u32)],
    /// Planner: stage-one candidates.
    pub stage1: &'s mut [Candidate],
    /// Planner: occupancy bitmap of Γ ([`crate::grasp::OCCUPANCY_WORDS`]
    /// for 4 mm voxels over a 0.32 m cube).
    pub occupancy: &'s mut [u32],
    /// Planner: ranked output (several hundred).
    pub candidates: &'s mut [Candidate],
    /// Dense voxel block of the utilities.
    pub block: &'s mut [Cell],
    /// Z-buffer of the visibility pass (one entry per virtual-image pixel).
    pub zbuffer: &'s mut [ZEntry],
    /// Grasps held for T (one slot each).
    pub grasps: &'s mut [Option<GraspPlan>],
    /// Runs the planner's stages (`&Sequential` on a single core; a host's
    /// threads otherwise: the plans are the same, bit for bit).
    pub fork: &'s (dyn Fork + Sync),
}

/// The production backend. See the module docs.
pub struct ActiveVision<'s, const K: usize = 96, const C: usize = 24> {
    cfg: ActiveConfig,
    views: ViewSet,
    octree: Octree<&'s mut [Node]>,
    integrator: ProjectiveIntegrator<&'s mut [u32]>,
    scan: Scan<'s>,
    labels: &'s mut [Label],
    segment_scratch: &'s mut [f32],
    cloud: ObjectCloud<'s>,
    index_starts: &'s mut [u32],
    index_entries: &'s mut [IndexEntry],
    surface: &'s mut [SurfacePoint],
    surface_len: usize,
    /// Γ has changed since `surface` was computed (frames integrated
    /// without a plan); the next reader recomputes it.
    surface_stale: bool,
    cluster_labels: &'s mut [u32],
    cluster_queue: &'s mut [u32],
    planner: Planner,
    models: &'s [GraspModel<K, C>],
    workspace: PlannerWorkspace<'s>,
    candidates: &'s mut [Candidate],
    block: &'s mut [Cell],
    zbuffer: &'s mut [ZEntry],
    grasps: &'s mut [Option<GraspPlan>],
    fork: &'s (dyn Fork + Sync),
    gain: GainTable,
    sensor: SensorModel,
    occupied_l: f32,
    table: Option<perception::Plane>,
    eyes: heapless::Vec<(ViewId, Vec3), MAX_VIEWS>,
    integrated_frames: u32,
    degraded_frames: u32,
}

/// Errors building an [`ActiveVision`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActiveError {
    /// The octree could not be built on the node pool (too small, or a bad
    /// resolution or sensor model).
    Octree,
    /// The cloud could not be built on its storage (bad table length or
    /// voxel size).
    Cloud,
    /// No grasp model was given.
    NoModel,
}

impl core::fmt::Display for ActiveError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ActiveError::Octree => "octree storage or parameters unusable",
            ActiveError::Cloud => "cloud storage unusable",
            ActiveError::NoModel => "no grasp model",
        })
    }
}

impl core::error::Error for ActiveError {}

impl<'s, const K: usize, const C: usize> ActiveVision<'s, K, C> {
    /// A backend over `storage` with the views Ξ, the learned grasp types
    /// `models` (G) and the planner.
    pub fn new(
        cfg: ActiveConfig,
        views: ViewSet,
        models: &'s [GraspModel<K, C>],
        planner: Planner,
        storage: ActiveStorage<'s>,
    ) -> Result<Self, ActiveError> {
        if models.is_empty() {
            return Err(ActiveError::NoModel);
        }
        let octree = Octree::new(storage.nodes, OctreeConfig::new(cfg.resolution))
            .map_err(|_| ActiveError::Octree)?;
        let mut cloud = ObjectCloud::new(
            storage.cloud,
            storage.cloud_table,
            ObjectCloud::DEFAULT_VOXEL,
        )
        .map_err(|_| ActiveError::Cloud)?;
        cloud.set_fold(cfg.cloud_fold);
        let lo = octree.log_odds_model();
        let sensor = SensorModel {
            l_occ: lo.hit,
            l_miss: lo.miss,
            l_min: lo.min,
            l_max: lo.max,
        };
        let occupied_l = lo.occupied;
        let mut collision = cfg.collision;
        collision.occupied_l = occupied_l;
        let cfg = ActiveConfig { collision, ..cfg };
        Ok(ActiveVision {
            cfg,
            views,
            octree,
            integrator: ProjectiveIntegrator::new(storage.integrator),
            scan: Scan::new(storage.scan),
            labels: storage.labels,
            segment_scratch: storage.segment_scratch,
            cloud,
            index_starts: storage.index_starts,
            index_entries: storage.index_entries,
            surface: storage.surface,
            surface_len: 0,
            surface_stale: false,
            cluster_labels: storage.cluster_labels,
            cluster_queue: storage.cluster_queue,
            planner,
            models,
            workspace: PlannerWorkspace::new(
                storage.planner_cloud,
                storage.query_kernels,
                storage.query_entries,
                storage.stage1,
                storage.occupancy,
            ),
            candidates: storage.candidates,
            block: storage.block,
            zbuffer: storage.zbuffer,
            grasps: storage.grasps,
            fork: storage.fork,
            gain: GainTable::new(&sensor),
            sensor,
            occupied_l,
            table: None,
            eyes: heapless::Vec::new(),
            integrated_frames: 0,
            degraded_frames: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ActiveConfig {
        &self.cfg
    }

    /// The occupancy map Λ.
    pub fn octree(&self) -> &Octree<&'s mut [Node]> {
        &self.octree
    }

    /// The object cloud Γ (positions and views).
    pub fn cloud(&self) -> &ObjectCloud<'s> {
        &self.cloud
    }

    /// Γ with surface features, as the planner last saw it. Frames
    /// integrated without a plan leave it behind Γ until something needs it
    /// (a plan, the object-gain utility) or [`Self::refresh_surface`].
    pub fn surface(&self) -> &[SurfacePoint] {
        &self.surface[..self.surface_len]
    }

    /// Brings [`Self::surface`] up to date with Γ. False when the features
    /// could not be computed (Γ then has no surface to plan on).
    pub fn refresh_surface(&mut self) -> bool {
        if !self.surface_stale {
            return true;
        }
        self.surface_stale = false;
        self.update_surface()
    }

    /// The table plane of the last segmented frame.
    pub fn table(&self) -> Option<perception::Plane> {
        self.table
    }

    /// The views Ξ.
    pub fn views(&self) -> &ViewSet {
        &self.views
    }

    /// The sensor model of u2's prediction.
    pub fn sensor_model(&self) -> &SensorModel {
        &self.sensor
    }

    /// A held grasp (τ, Ω, F_τ).
    pub fn grasp(&self, id: GraspId) -> Option<&GraspPlan> {
        self.grasps.get(id.0 as usize).and_then(|g| g.as_ref())
    }

    /// Frames that lost part of their content to a full store.
    pub fn degraded_frames(&self) -> u32 {
        self.degraded_frames
    }

    /// Integrates a frame (Γ, then Λ) and, with `planner_rng`, computes the
    /// features of Γ and plans on them beside Λ's update: the map is neither
    /// read nor written by the features or the plan, so the two run through
    /// [`Fork::join`] (at once where the host has threads) with the result
    /// of running them in turn. Without `planner_rng` the plan's outcome is
    /// `Ok(None)` and the features wait for their next reader (a frame is
    /// then marked degraded for its stores only; a later failure of the
    /// features is logged where they are computed). `Err` only before
    /// anything changed.
    fn integrate_frame(
        &mut self,
        v: ViewId,
        frame: &DepthFrame<'_>,
        rng: &mut Prng,
        planner_rng: Option<&mut Prng>,
    ) -> Result<PlannedFrame, BackendError> {
        // Check everything first: a rejected frame changes nothing.
        if !frame_is_usable(frame) || self.view_pose(v).is_none() {
            return Err(BackendError::BadFrame);
        }
        let mut degraded = false;
        // Γ ← Γ ⊎ segmented(γ).
        let view = perception::ViewId(v as u16);
        let report = perception::integrate_frame(
            frame,
            view,
            &self.cfg.perception,
            None,
            rng,
            &mut self.scan,
            self.labels,
            self.segment_scratch,
            &mut self.cloud,
        );
        let object_points = match report {
            Ok(r) => {
                self.table = Some(r.segmentation.table.plane);
                r.merge.added.saturating_add(r.merge.merged)
            }
            Err(PerceptionError::Cloud(_)) => {
                degraded = true;
                0
            }
            Err(PerceptionError::Segment(_)) => 0,
            Err(PerceptionError::Backproject(_)) => return Err(BackendError::BadFrame),
        };
        // Λ ← updateOcTree(Λ, γ, ξ) on one side; the features of Γ (and the
        // plan) on the other. The map and its integrator are moved out for
        // the while, so each side holds its own `&mut`.
        let mut octree = self.octree.take();
        let mut integrator =
            core::mem::replace(&mut self.integrator, ProjectiveIntegrator::new(&mut []));
        let scan_cfg = self.cfg.scan;
        let fork = self.fork;
        let mut map_degraded = false;
        let mut surface_degraded = false;
        let mut planned = Ok(None);
        let mut planner_rng = planner_rng;
        fork.join(
            &mut || {
                map_degraded = integrator.integrate(&mut octree, frame, &scan_cfg).is_err();
            },
            &mut || {
                // The features are a function of Γ alone, so they wait for
                // the next reader when this frame does not plan (Safety's
                // frames): computing them later gives the same surface.
                if let Some(r) = planner_rng.as_deref_mut() {
                    surface_degraded = !self.update_surface();
                    self.surface_stale = false;
                    planned = self.find_grasp(r);
                } else {
                    self.surface_stale = true;
                }
            },
        );
        self.octree = octree;
        self.integrator = integrator;
        degraded |= map_degraded | surface_degraded;
        let eye = frame.world_from_camera.translation.vector;
        if !self.eyes.iter().any(|(w, _)| *w == v) {
            let _ = self.eyes.push((v, eye));
        }
        self.integrated_frames += 1;
        if degraded {
            self.degraded_frames += 1;
        }
        let report = FrameReport {
            object_points,
            cloud_points: self.cloud.len() as u32,
            map_nodes: self.octree.num_nodes() as u32,
            degraded,
        };
        Ok((report, planned))
    }

    /// The surface features of the whole Γ, without the specks the cluster
    /// filter drops. False when they could not be computed (the frame is
    /// then degraded and Γ has no surface to plan on).
    fn update_surface(&mut self) -> bool {
        self.surface_len = 0;
        let mut ok = false;
        if let Ok(index) = perception::features::build_feature_index(
            &self.cloud,
            &self.cfg.features,
            self.index_starts,
            self.index_entries,
        ) {
            if perception::compute_features(&self.cloud, &index, &self.cfg.features, self.surface)
                .is_ok()
            {
                self.surface_len = self.cloud.len();
                ok = true;
            }
        }
        self.drop_specks();
        ok
    }

    /// Keeps only the points of Γ's significant clusters in the planner's
    /// view of Γ (see [`crate::perception::cluster`]). On a storage error Γ
    /// is left whole.
    fn drop_specks(&mut self) {
        let n = self.surface_len;
        let surface = &self.surface[..n];
        let index = match perception::SpatialIndex::build(
            surface.iter().map(|p| p.p),
            self.cfg.clusters.radius * 0.5,
            self.index_starts,
            self.index_entries,
        ) {
            Ok(i) => i,
            Err(e) => {
                log::warn!("cluster filter skipped: {e}");
                return;
            }
        };
        let pos = |i: usize| surface.get(i).map_or(Vec3::zeros(), |p| p.p);
        match perception::filter_clusters(
            n,
            &pos,
            &index,
            &self.cfg.clusters,
            self.cluster_labels,
            self.cluster_queue,
        ) {
            Ok(r) => log::debug!("clusters of Γ: {r:?}"),
            Err(e) => {
                log::warn!("cluster filter skipped: {e}");
                return;
            }
        }
        let mut w = 0;
        for r in 0..n {
            if self.cluster_labels[r] == 1 {
                self.surface[w] = self.surface[r];
                w += 1;
            }
        }
        self.surface_len = w;
    }

    fn slot(&self, id: GraspId) -> Result<&GraspPlan, BackendError> {
        self.grasp(id).ok_or(BackendError::UnknownGrasp)
    }

    /// Λ_object: bbox(Γ) (of its kept clusters) grown by the margin, clipped
    /// above the table.
    fn object_region(&self) -> Option<Aabb> {
        let mut b = Aabb::EMPTY;
        for p in self.surface() {
            b.extend(&p.p);
        }
        if b.is_empty() {
            return None;
        }
        let mut r = b.inflated(self.cfg.object_margin);
        if let Some(t) = self.table {
            // Keep the region on the object's side of the table (z-up tables).
            if t.normal.z > 0.9 {
                r.min.z = r
                    .min
                    .z
                    .max(t.offset / t.normal.z - self.cfg.resolution as f32);
            }
        }
        Some(r)
    }

    /// Copies the map's leaves overlapping the block into it.
    fn fill_block(octree: &Octree<&'s mut [Node]>, block: &mut VoxelBlock<'_>, occupied_l: f32) {
        let bounds = block.bounds();
        let res = octree.resolution();
        let grid = *octree.grid();
        for leaf in octree.leaves_in_aabb(&bounds) {
            if leaf.depth == crate::octree::TREE_DEPTH {
                let k = leaf.key.0;
                let off = crate::octree::KEY_OFFSET as i64;
                block.merge_voxel(
                    [k[0] as i64 - off, k[1] as i64 - off, k[2] as i64 - off],
                    leaf.log_odds,
                );
                continue;
            }
            let min = Vec3::new(
                grid.key_to_min_coord(leaf.key.0[0]) as f32,
                grid.key_to_min_coord(leaf.key.0[1]) as f32,
                grid.key_to_min_coord(leaf.key.0[2]) as f32,
            );
            let size = (res * leaf.cells_per_axis() as f64) as f32;
            block.merge_region(&min, size, leaf.log_odds);
        }
        block.settle(occupied_l);
    }

    /// The hand's poses along τ, at most `sweep_step` apart, with the
    /// configuration interpolated alongside.
    fn for_each_swept_pose(&self, plan: &GraspPlan, f: impl FnMut(&Pose, &HandConfig)) {
        self.for_each_swept_pose_in(plan.trajectory.waypoints(), f);
    }

    /// [`Self::for_each_swept_pose`] over a run of waypoints.
    fn for_each_swept_pose_in(&self, wps: &[Waypoint], mut f: impl FnMut(&Pose, &HandConfig)) {
        let Some(first) = wps.first() else {
            return;
        };
        f(&first.world_from_hand, &first.config);
        for pair in wps.windows(2) {
            let (a, b) = (&pair[0], &pair[1]);
            let d = (b.world_from_hand.translation.vector - a.world_from_hand.translation.vector)
                .norm();
            let angle = a
                .world_from_hand
                .rotation
                .angle_to(&b.world_from_hand.rotation);
            // Fingers reach ~0.17 m from the wrist: rotation moves them too.
            let travel = d + angle * 0.17 + a.config.max_abs_difference(&b.config) * 0.08;
            let steps =
                libm::ceilf(travel / self.cfg.sweep_step.max(1e-4)).clamp(1.0, 256.0) as usize;
            for s in 1..=steps {
                let t = s as f32 / steps as f32;
                let pose = a.world_from_hand.lerp_slerp(&b.world_from_hand, t);
                let q = HandConfig::lerp(&a.config, &b.config, t);
                f(&pose, &q);
            }
        }
    }

    /// Builds Λc for `plan` in the block (cells of at least
    /// `min_cell_voxels` voxels): region, map content and marks.
    fn build_swept_block<'b>(
        &self,
        plan: &GraspPlan,
        cells: &'b mut [Cell],
        min_cell_voxels: u32,
    ) -> Result<VoxelBlock<'b>, BackendError> {
        let hand = &self.planner.hand;
        let mut region = Aabb::EMPTY;
        self.for_each_swept_pose(plan, |pose, q| {
            for b in hand.collision_boxes(pose, q).iter() {
                extend_obb(&mut region, b);
            }
        });
        if region.is_empty() {
            return Err(BackendError::Internal);
        }
        let mut block =
            VoxelBlock::with_min_cell(cells, &region, self.cfg.resolution as f32, min_cell_voxels)
                .map_err(|_| BackendError::Capacity)?;
        Self::fill_block(&self.octree, &mut block, self.occupied_l);
        // The links in contact at the final pose are meant to touch; the
        // others are not meant to touch anything.
        let mut in_contact = [false; LINKS];
        for c in plan.contacts.iter() {
            if let Some(f) = in_contact.get_mut(c.link.index()) {
                *f = true;
            }
        }
        let planned = |i: usize| {
            LINK_BOXES
                .get(i)
                .and_then(|lb| in_contact.get(lb.link.index()))
                .copied()
                .unwrap_or(false)
        };
        // What the planned links sweep, less their boxes at the final pose
        // and the voxels around each contact ...
        self.for_each_swept_pose(plan, |pose, q| {
            for (i, b) in hand.collision_boxes(pose, q).iter().enumerate() {
                if planned(i) {
                    block.mark_obb(b, true);
                }
            }
        });
        if let Some(last) = plan.trajectory.waypoints().last() {
            let boxes = hand.collision_boxes(&last.world_from_hand, &last.config);
            for (i, b) in boxes.iter().enumerate() {
                if planned(i) {
                    block.mark_obb(b, false);
                }
            }
        }
        let r = self.cfg.contact_clearance;
        for c in plan.contacts.iter() {
            let cube = Obb::from_aabb(&Aabb::from_corners(
                c.p - Vec3::new(r, r, r),
                c.p + Vec3::new(r, r, r),
            ));
            block.mark_obb(&cube, false);
        }
        // ... and everything the other links sweep, near a contact or not;
        // on the approach (τ up to and including the grasp pose with the
        // fingers open, where the judge counts any touch) also the occupied
        // cells within half a cell of their boxes: a link skimming the seen
        // surface contains no cell centre.
        let wps = plan.trajectory.waypoints();
        let split = plan.trajectory.closure_start().min(wps.len());
        let (approach, closure) = (
            wps.get(..(split + 1).min(wps.len())).unwrap_or(wps),
            wps.get(split..).unwrap_or(&[]),
        );
        let grow = Vec3::repeat(0.5 * block.cell_size());
        let occ = quantise(self.occupied_l);
        let occupied = |c: &Cell| c.l != UNKNOWN && c.l >= occ;
        for (run, skims) in [(approach, true), (closure, false)] {
            self.for_each_swept_pose_in(run, |pose, q| {
                for (i, b) in hand.collision_boxes(pose, q).iter().enumerate() {
                    if planned(i) {
                        continue;
                    }
                    block.mark_obb(b, true);
                    if skims {
                        let grown = Obb {
                            half: b.half + grow,
                            ..*b
                        };
                        block.mark_obb_if(&grown, true, occupied);
                    }
                }
            });
        }
        Ok(block)
    }
}

impl<'s, const K: usize, const C: usize> ActiveVision<'s, K, C> {
    /// κ (Eq 16) over Λc, the voxels grasp `id`'s path sweeps.
    fn path_kappa(&mut self, id: GraspId) -> Result<Kappa, BackendError> {
        let cells = core::mem::take(&mut self.block);
        let result = self.slot(id).and_then(|plan| {
            self.build_swept_block(plan, &mut *cells, 1)
                .map(|block| self.cfg.collision.kappa(block.marked_logodds()))
        });
        self.block = cells;
        result
    }

    /// u2 over the visible part of Λc(τ) for every candidate view (Eq 17).
    fn safety_gains(
        &self,
        g: GraspId,
        cells: &mut [Cell],
        zbuf: &mut [ZEntry],
        candidates: ViewMask,
        out: &mut [f32; MAX_VIEWS],
    ) -> Result<(), BackendError> {
        let plan = self.slot(g)?;
        let mut block = self.build_swept_block(plan, cells, self.cfg.gain_cell_voxels)?;
        for v in candidates.iter() {
            let pose = self
                .views
                .get(v as usize)
                .map_err(|_| BackendError::UnknownView)?;
            out[v as usize] = block
                .visible_gain(
                    &self.cfg.gain_camera,
                    pose,
                    &self.gain,
                    self.occupied_l,
                    zbuf,
                )
                .u2();
        }
        Ok(())
    }
}

fn extend_obb(region: &mut Aabb, b: &Obb) {
    if !b.is_finite() {
        return;
    }
    let m = &b.axes;
    let h = &b.half;
    let ext = Vec3::new(
        m[(0, 0)].abs() * h.x + m[(0, 1)].abs() * h.y + m[(0, 2)].abs() * h.z,
        m[(1, 0)].abs() * h.x + m[(1, 1)].abs() * h.y + m[(1, 2)].abs() * h.z,
        m[(2, 0)].abs() * h.x + m[(2, 1)].abs() * h.y + m[(2, 2)].abs() * h.z,
    );
    region.extend(&(b.center - ext));
    region.extend(&(b.center + ext));
}

fn frame_is_usable(frame: &DepthFrame<'_>) -> bool {
    let k: &Intrinsics = &frame.intrinsics;
    k.validate().is_ok()
        && frame.image.check_matches(k).is_ok()
        && pose_is_finite(&frame.world_from_camera)
        && frame.image.data().iter().any(|&d| d != 0)
}

impl<const K: usize, const C: usize> ActiveVision<'_, K, C> {
    fn try_restore(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        self.octree.restore(r)?;
        self.cloud.restore(r)?;
        let n = r.take_len(self.surface.len())?;
        for slot in self.surface[..n].iter_mut() {
            *slot = r.take()?;
        }
        self.surface_len = n;
        // Recomputed from the restored Γ when next needed: the same surface
        // the saved run has or would compute.
        self.surface_stale = true;
        self.table = r.take()?;
        self.eyes = r.take()?;
        if r.take_len(self.grasps.len())? != self.grasps.len() {
            return Err(SnapshotError::Mismatch);
        }
        for slot in self.grasps.iter_mut() {
            *slot = r.take()?;
        }
        self.integrated_frames = r.take()?;
        self.degraded_frames = r.take()?;
        Ok(())
    }
}

impl<'s, const K: usize, const C: usize> Backend for ActiveVision<'s, K, C> {
    fn view_count(&self) -> usize {
        self.views.len()
    }

    fn view_pose(&self, v: ViewId) -> Option<Pose> {
        self.views.get(v as usize).ok().copied()
    }

    fn integrate(
        &mut self,
        v: ViewId,
        frame: &DepthFrame<'_>,
        rng: &mut Prng,
    ) -> Result<FrameReport, BackendError> {
        self.integrate_frame(v, frame, rng, None).map(|(r, _)| r)
    }

    fn integrate_and_plan(
        &mut self,
        v: ViewId,
        frame: &DepthFrame<'_>,
        rng: &mut Prng,
        planner_rng: &mut Prng,
    ) -> Result<PlannedFrame, BackendError> {
        self.integrate_frame(v, frame, rng, Some(planner_rng))
    }

    fn find_grasp(&mut self, rng: &mut Prng) -> Result<Option<GraspReport>, BackendError> {
        if !self.refresh_surface() {
            log::warn!("surface features of Γ could not be computed; no surface to plan on");
        }
        let cloud = &self.surface[..self.surface_len];
        if cloud.is_empty() {
            return Ok(None);
        }
        let mut planner = self.planner;
        if let Some(t) = self.table {
            planner.cfg.table = Some(crate::grasp::Plane {
                normal: t.normal,
                offset: t.offset,
            });
        }
        // Plan the grasp types in order, each until one yields a grasp (or
        // every type, keeping the best-scoring candidate).
        let mut best: Option<(usize, Candidate, usize)> = None;
        for (mi, model) in self.models.iter().enumerate() {
            if best.as_ref().is_some_and(|(_, b, _)| !b.repaired) && !self.cfg.every_grasp_type {
                // The draw the plan would have taken (`Planner::plan_forked`
                // takes exactly one), so the stream goes on as it would.
                let _ = rng.next_u64();
                continue;
            }
            let n = match planner.plan_forked(
                model,
                cloud,
                &mut self.workspace,
                self.candidates,
                rng,
                self.fork,
            ) {
                Ok(stats) => stats.candidates,
                Err(_) => return Err(BackendError::Capacity),
            };
            if n == 0 {
                continue;
            }
            let top = self.candidates[0];
            if takes_grasp(
                &top,
                best.as_ref().map(|(_, b, _)| b),
                self.cfg.execute_repaired,
            ) {
                best = Some((mi, top, n));
            }
        }
        let Some((mi, cand, n)) = best else {
            return Ok(None);
        };
        let plan: GraspPlan = planner
            .describe(&self.models[mi], cloud, &cand, &self.cfg.contacts)
            .map_err(|_| BackendError::Internal)?;
        if plan.contacts.is_empty() {
            return Ok(None);
        }
        let contacts = plan.contacts.len() as u16;
        let Some(slot) = self.grasps.iter().position(|g| g.is_none()) else {
            return Err(BackendError::Capacity);
        };
        self.grasps[slot] = Some(plan);
        Ok(Some(GraspReport {
            id: GraspId(slot as u16),
            score: cand.score,
            contacts,
            candidates: n.min(u16::MAX as usize) as u16,
        }))
    }

    fn predicted_to_hold(&self, id: GraspId) -> Option<bool> {
        let g = self.grasps.get(id.0 as usize)?.as_ref()?;
        self.planner.hold_verdict(&g.candidate)
    }

    fn release_grasp(&mut self, id: GraspId) {
        if let Some(g) = self.grasps.get_mut(id.0 as usize) {
            *g = None;
        }
    }

    fn utilities(
        &mut self,
        which: Utility,
        candidates: ViewMask,
        visited: ViewMask,
        out: &mut [f32; MAX_VIEWS],
    ) -> Result<(), BackendError> {
        match which {
            Utility::Contact(g) => {
                let plan = self.slot(g)?;
                let normals: heapless::Vec<Vec3, LINKS> =
                    plan.finger_normals.iter().map(|p| p.normal).collect();
                let mut z = [core::f32::consts::FRAC_PI_2; crate::grasp::CONTACT_CAPACITY];
                for (i, c) in plan.contacts.iter().enumerate() {
                    let eyes = self
                        .eyes
                        .iter()
                        .filter(|(v, _)| visited.contains(*v))
                        .map(|(_, e)| e);
                    if let Some(zi) = z.get_mut(i) {
                        *zi = contact::best_quality(eyes, c);
                    }
                }
                for v in candidates.iter() {
                    let eye = self
                        .views
                        .get(v as usize)
                        .map_err(|_| BackendError::UnknownView)?
                        .translation
                        .vector;
                    out[v as usize] = contact::u1(&eye, &plan.contacts, &normals, &z);
                }
                Ok(())
            }
            Utility::ObjectGain => {
                if !self.refresh_surface() {
                    log::warn!("surface features of Γ could not be computed; no object region");
                }
                let Some(region) = self.object_region() else {
                    // No object seen yet: nothing to gain on.
                    for v in candidates.iter() {
                        out[v as usize] = 0.0;
                    }
                    return Ok(());
                };
                let mut block = VoxelBlock::with_min_cell(
                    self.block,
                    &region,
                    self.cfg.resolution as f32,
                    self.cfg.gain_cell_voxels,
                )
                .map_err(|_| BackendError::Capacity)?;
                Self::fill_block(&self.octree, &mut block, self.occupied_l);
                block.mark_all();
                log::debug!(
                    "Λ_object block: region {:?}..{:?}, dims {:?}, cell voxels {}",
                    region.min,
                    region.max,
                    block.dims(),
                    block.cell_voxels()
                );
                for v in candidates.iter() {
                    let pose = self
                        .views
                        .get(v as usize)
                        .map_err(|_| BackendError::UnknownView)?;
                    out[v as usize] = block
                        .visible_gain(
                            &self.cfg.gain_camera,
                            pose,
                            &self.gain,
                            self.occupied_l,
                            self.zbuffer,
                        )
                        .u2();
                }
                Ok(())
            }
            Utility::SafetyGain(g) => {
                let cells = core::mem::take(&mut self.block);
                let zbuf = core::mem::take(&mut self.zbuffer);
                let result = self.safety_gains(g, &mut *cells, &mut *zbuf, candidates, out);
                self.block = cells;
                self.zbuffer = zbuf;
                result
            }
        }
    }

    fn p_collision(&mut self, id: GraspId) -> Result<f32, BackendError> {
        self.path_kappa(id).map(|k| k.p_collision())
    }

    fn collision_log(&mut self, id: GraspId) -> Result<f64, BackendError> {
        self.path_kappa(id).map(|k| k.kappa)
    }

    fn map_stats(&self) -> MapStats {
        MapStats {
            nodes: self.octree.num_nodes() as u32,
            bytes: self.octree.bytes_used() as u32,
            capacity: (self.octree.capacity_bytes() / core::mem::size_of::<Node>()) as u32,
            cloud_points: self.cloud.len() as u32,
            resolution: self.cfg.resolution as f32,
        }
    }

    fn snapshot_bound(&self) -> usize {
        use core::mem::size_of;
        let nodes = self.octree.capacity_bytes() / 8;
        let cloud = self.cloud.capacity();
        // Raw blocks (nodes, table) at their size; postcard values at most
        // twice theirs (see `Controller::snapshot_bound`).
        256 + 8 * nodes
            + 28
            + 4 * self.cloud.table_len()
            + 2 * cloud * size_of::<CloudPoint>()
            + 2 * self.surface.len() * size_of::<SurfacePoint>()
            + 2 * self.grasps.len() * size_of::<Option<GraspPlan>>()
            + 2 * size_of::<Option<perception::Plane>>()
            + 2 * size_of::<heapless::Vec<(ViewId, Vec3), MAX_VIEWS>>()
    }

    fn save(&self, w: &mut Writer<'_>) -> Result<(), SnapshotError> {
        self.octree.save(w)?;
        self.cloud.save(w)?;
        w.put_len(self.surface_len)?;
        for p in self.surface.get(..self.surface_len).unwrap_or(&[]) {
            w.put(p)?;
        }
        w.put(&self.table)?;
        w.put(&self.eyes)?;
        w.put_len(self.grasps.len())?;
        for g in self.grasps.iter() {
            w.put(g)?;
        }
        w.put(&self.integrated_frames)?;
        w.put(&self.degraded_frames)?;
        Ok(())
    }

    fn restore(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        let res = self.try_restore(r);
        if res.is_err() {
            self.reset();
        }
        res
    }

    fn reset(&mut self) {
        self.octree.clear();
        self.cloud.clear();
        self.surface_len = 0;
        self.surface_stale = false;
        self.table = None;
        self.eyes.clear();
        for g in self.grasps.iter_mut() {
            *g = None;
        }
        self.integrated_frames = 0;
        self.degraded_frames = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::takes_grasp;
    use crate::grasp::Candidate;

    fn cand(score: f32, repaired: bool) -> Candidate {
        Candidate {
            score,
            repaired,
            ..Candidate::ZERO
        }
    }

    #[test]
    fn a_repaired_grasp_is_taken_only_when_told_and_never_over_an_annealed_one() {
        let (clean, repaired) = (cand(-40.0, false), cand(-10.0, true));
        // The first type's top.
        assert!(takes_grasp(&clean, None, false));
        assert!(!takes_grasp(&repaired, None, false));
        assert!(takes_grasp(&repaired, None, true));
        // A valid-as-annealed candidate beats a repaired one whatever the
        // scores, and a repaired one never displaces it.
        assert!(takes_grasp(&clean, Some(&repaired), true));
        assert!(!takes_grasp(&repaired, Some(&clean), true));
        // Within a tier the higher score wins; a tie keeps the earlier type.
        assert!(takes_grasp(&cand(-30.0, false), Some(&clean), false));
        assert!(!takes_grasp(&cand(-50.0, false), Some(&clean), false));
        assert!(!takes_grasp(&cand(-40.0, false), Some(&clean), false));
        assert!(takes_grasp(&cand(-5.0, true), Some(&repaired), true));
        assert!(!takes_grasp(&cand(-20.0, true), Some(&repaired), true));
    }
}
