//! Host-side glue for grasp planning on the simulator: Γ from views of a scene,
//! heap-allocated planner storage, the committed demonstrations, and one
//! plan-then-judge run (what `gazegrasp grasp` and the evaluation tests do).

use crate::capture::{CaptureError, capture_view};
use crate::judge::{Judge, Judgement};
use crate::scene::Scene;
use gazegrasp_core::grasp::hold::HoldTarget;
use gazegrasp_core::grasp::{
    Candidate, ContactConfig, Demonstration, Fork, GraspModel, GraspPlan, GraspType, LearnConfig,
    OCCUPANCY_WORDS, PlanStats, Plane, Planner, PlannerConfig, PlannerWorkspace, QueryKernel,
};
use gazegrasp_core::hand::{LINKS, LinkId};
use gazegrasp_core::math::{Aabb, Vec3};
use gazegrasp_core::perception::{
    BackprojectConfig, CloudPoint, FeatureConfig, IndexEntry, Label, ObjectCloud, PerceptionConfig,
    Scan, SegmentConfig, SpatialIndex, ViewId, compute_features, features::build_feature_index,
    integrate_frame,
};
use gazegrasp_core::rng::Prng;
use gazegrasp_core::surface::SurfacePoint;
use std::collections::HashMap;

/// The committed pinch demonstration.
pub const PINCH_DEMO: &[u8] = include_bytes!("../demos/pinch.ggd");
/// The committed power demonstration.
pub const POWER_DEMO: &[u8] = include_bytes!("../demos/power.ggd");

/// The learned model of a grasp type from the committed demonstration.
pub fn builtin_model(t: GraspType) -> Result<GraspModel, String> {
    let bytes = match t {
        GraspType::Pinch => PINCH_DEMO,
        GraspType::Power => POWER_DEMO,
    };
    let d = Demonstration::parse(bytes).map_err(|e| e.to_string())?;
    GraspModel::learn(&d, &LearnConfig::default()).map_err(|e| e.to_string())
}

/// Heap storage for a [`PlannerWorkspace`].
pub struct PlannerBuffers {
    cloud: Vec<(u32, u32)>,
    query_kernels: Vec<QueryKernel>,
    query_entries: Vec<(u32, u32)>,
    stage1: Vec<Candidate>,
    occupancy: Vec<u32>,
}

impl PlannerBuffers {
    /// Room for `points` cloud points, `per_link` query kernels per link and
    /// `stage1` stage-one candidates.
    pub fn new(points: usize, per_link: usize, stage1: usize) -> PlannerBuffers {
        PlannerBuffers {
            cloud: vec![(0, 0); points],
            query_kernels: vec![QueryKernel::ZERO; per_link * LINKS],
            query_entries: vec![(0, 0); per_link * LINKS],
            stage1: vec![Candidate::ZERO; stage1],
            occupancy: vec![0; OCCUPANCY_WORDS],
        }
    }

    /// The workspace over these buffers.
    pub fn workspace(&mut self) -> PlannerWorkspace<'_> {
        PlannerWorkspace::new(
            &mut self.cloud,
            &mut self.query_kernels,
            &mut self.query_entries,
            &mut self.stage1,
            &mut self.occupancy,
        )
    }
}

/// Thins a cloud to one point per cube of side `cell` (the first in order).
pub fn thin(cloud: &[SurfacePoint], cell: f32) -> Vec<SurfacePoint> {
    let mut seen: HashMap<(i32, i32, i32), ()> = HashMap::new();
    let mut out = Vec::new();
    for p in cloud {
        let k = (
            (p.p.x / cell).floor() as i32,
            (p.p.y / cell).floor() as i32,
            (p.p.z / cell).floor() as i32,
        );
        if seen.insert(k, ()).is_none() {
            out.push(*p);
        }
    }
    out
}

/// Γ with features from views `views` of `scene` (noise on, seed `seed`):
/// capture, back-project, segment, merge (⊎), then features; thinned to
/// `thin_cell` (0 keeps all).
pub fn object_cloud(
    scene: &Scene,
    views: &[usize],
    seed: u64,
    thin_cell: f32,
) -> Result<Vec<SurfacePoint>, String> {
    let mut crop = Aabb::EMPTY;
    for o in &scene.objects {
        let b = o.world_aabb();
        crop.extend(&b.min);
        crop.extend(&b.max);
    }
    if crop.is_empty() {
        return Ok(Vec::new());
    }
    let table_z = scene.table.map(|t| t.height).unwrap_or(crop.min.z);
    let crop = Aabb::from_corners(
        Vec3::new(crop.min.x - 0.08, crop.min.y - 0.08, table_z - 0.03),
        Vec3::new(crop.max.x + 0.08, crop.max.y + 0.08, crop.max.z + 0.08),
    );
    let pcfg = PerceptionConfig {
        backproject: BackprojectConfig::default(),
        segment: SegmentConfig::new(crop),
    };
    let cap = 400_000;
    let mut cloud_buf = vec![CloudPoint::EMPTY; cap];
    let mut hash = vec![0u32; (2 * cap).next_power_of_two()];
    let mut cloud = ObjectCloud::new(&mut cloud_buf, &mut hash, ObjectCloud::DEFAULT_VOXEL)
        .map_err(|e| e.to_string())?;
    for (i, &v) in views.iter().enumerate() {
        let f = capture_view(scene, v, seed.wrapping_add(v as u64), true)
            .map_err(|e: CaptureError| e.to_string())?;
        let frame = f.frame().map_err(|e| e.to_string())?;
        let n = frame.image.width() as usize * frame.image.height() as usize;
        let mut scan_buf = vec![Vec3::zeros(); n];
        let mut scan = Scan::new(&mut scan_buf);
        let mut labels = vec![Label::NoReturn; n];
        let (cols, rows) = pcfg
            .backproject
            .grid(frame.image.width(), frame.image.height());
        let mut scratch = vec![0.0f32; pcfg.segment.scratch_len(cols, rows)];
        let mut rng = Prng::derive(seed, &[0x4741_4d4d, i as u64]);
        integrate_frame(
            &frame,
            ViewId(v as u16),
            &pcfg,
            None,
            &mut rng,
            &mut scan,
            &mut labels,
            &mut scratch,
            &mut cloud,
        )
        .map_err(|e| e.to_string())?;
    }
    let fcfg = FeatureConfig::default();
    let n = cloud.len();
    let mut starts = vec![0u32; SpatialIndex::starts_len_for(n)];
    let mut entries = vec![IndexEntry::default(); n.max(1)];
    let idx =
        build_feature_index(&cloud, &fcfg, &mut starts, &mut entries).map_err(|e| e.to_string())?;
    let mut feats = vec![SurfacePoint::flat(Vec3::zeros(), Vec3::z()); n];
    compute_features(&cloud, &idx, &fcfg, &mut feats).map_err(|e| e.to_string())?;
    Ok(if thin_cell > 0.0 {
        thin(&feats, thin_cell)
    } else {
        feats
    })
}

/// The planner used on scenes: default parameters with the scene's table.
pub fn scene_planner(scene: &Scene) -> Planner {
    Planner::new(PlannerConfig {
        table: scene.table.map(|t| Plane {
            normal: Vec3::z(),
            offset: t.height,
        }),
        ..PlannerConfig::default()
    })
}

/// One planning run over several grasp types.
pub struct GraspRun {
    /// Ranked candidates of every type, best first, with their type.
    pub ranked: Vec<(GraspType, Candidate)>,
    /// Per-type planner statistics.
    pub stats: Vec<(GraspType, PlanStats)>,
    /// The best grasp's contacts, τ and F_τ.
    pub chosen: Option<(GraspType, GraspPlan)>,
}

/// Plans each type in `types` on `cloud` with up to `capacity` candidates per
/// type, merges the rankings by score (the planner's repair tier after the
/// rest), and describes the best that is not repaired. `fork` runs the
/// planner's stages ([`crate::threads::Threads`] for the host's cores; the
/// result does not depend on it).
pub fn plan(
    planner: &Planner,
    cloud: &[SurfacePoint],
    types: &[GraspType],
    capacity: usize,
    seed: u64,
    fork: &dyn Fork,
) -> Result<GraspRun, String> {
    let mut ranked = Vec::new();
    let mut stats = Vec::new();
    let mut models = Vec::new();
    for &t in types {
        let m = builtin_model(t)?;
        let mut b = PlannerBuffers::new(cloud.len(), planner.cfg.query_samples, 10 * capacity);
        let mut ws = b.workspace();
        let mut out = vec![Candidate::ZERO; capacity];
        let mut rng = Prng::derive(seed, &[0x4752_5350, t as u64]);
        let s = planner
            .plan_forked(&m, cloud, &mut ws, &mut out, &mut rng, fork)
            .map_err(|e| e.to_string())?;
        ranked.extend(out[..s.candidates].iter().map(|c| (t, *c)));
        stats.push((t, s));
        models.push((t, m));
    }
    ranked.sort_by(|a, b| {
        a.1.repaired
            .cmp(&b.1.repaired)
            .then(b.1.score.total_cmp(&a.1.score))
            .then(a.0.cmp(&b.0))
            .then(a.1.origin.cmp(&b.1.origin))
    });
    // The repair tier's candidates are listed, not chosen (as the
    // controller's default, `ActiveConfig::execute_repaired`).
    let chosen = match ranked.iter().find(|(_, c)| !c.repaired) {
        None => None,
        Some((t, c)) => {
            let m = &models.iter().find(|(mt, _)| mt == t).ok_or("model")?.1;
            Some((
                *t,
                planner
                    .describe(m, cloud, c, &ContactConfig::default())
                    .map_err(|e| e.to_string())?,
            ))
        }
    };
    Ok(GraspRun {
        ranked,
        stats,
        chosen,
    })
}

/// Judges a grasp plan in the scene: against the object nearest its
/// contacts, the other objects in the way ([`crate::judge::judge_in_scene`]).
pub fn judge_plan(scene: &Scene, plan: &GraspPlan) -> Option<Judgement> {
    crate::judge::judge_in_scene(&Judge::default(), scene, plan)
}

/// The judge's verdicts on a whole ranking, best first.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RankedVerdicts {
    /// One verdict name per ranked candidate (`success`, `slip`, `collision`,
    /// `no_contact`), in ranking order.
    pub verdicts: Vec<&'static str>,
    /// What else is known of each candidate, in the same order.
    pub details: Vec<JudgedCandidate>,
}

/// One ranked candidate as the judge saw it, beside what the planner's hold
/// test predicted for it on Γ.
#[derive(Clone, Debug, PartialEq)]
pub struct JudgedCandidate {
    /// Links touching the object after the judge's closure (0 when the
    /// approach collided).
    pub links: usize,
    /// Those links, ascending.
    pub judge_links: Vec<LinkId>,
    /// The links the planner's hold test takes contacts on, on Γ
    /// ([`Planner::hold_links`]), ascending: where Γ predicts the grasp
    /// touches, beside `judge_links`, where it does.
    pub hold_links: Vec<LinkId>,
    /// The judge's one-line reason (for a slip it names the lift case that
    /// failed).
    pub reason: String,
    /// The largest mass of the hold test's ladder its contacts on Γ could
    /// hold, kg ([`Planner::hold_capacity`]; weight through Γ's centroid,
    /// against the table's normal), 0 when not even the first rung.
    pub hold_capacity: f32,
}

impl RankedVerdicts {
    /// Candidates with this verdict.
    pub fn count(&self, verdict: &str) -> usize {
        self.verdicts.iter().filter(|v| **v == verdict).count()
    }

    /// Rank (0 = the planner's choice) of the first candidate that lifts.
    pub fn first_success(&self) -> Option<usize> {
        self.verdicts.iter().position(|v| *v == "success")
    }

    /// Of the candidates whose approach did not collide (the judge closed
    /// the hand on them), how many the hold test touches on Γ with exactly
    /// the links the judge's closure touches on the true geometry: `(agree,
    /// reached)`.
    pub fn links_agree(&self) -> (usize, usize) {
        let reached: Vec<&JudgedCandidate> = self
            .verdicts
            .iter()
            .zip(&self.details)
            .filter(|(v, _)| **v != "collision")
            .map(|(_, d)| d)
            .collect();
        let agree = reached
            .iter()
            .filter(|d| d.hold_links == d.judge_links)
            .count();
        (agree, reached.len())
    }

    /// Candidates among the best `n` that lift.
    pub fn success_in_top(&self, n: usize) -> usize {
        self.verdicts
            .iter()
            .take(n)
            .filter(|v| **v == "success")
            .count()
    }
}

/// Judges every candidate of a ranking (as [`plan`] returns it for `cloud`)
/// on the scene's true geometry, as if each were the one executed: how many
/// of the candidates would lift, and how far down the ranking the first is —
/// the headroom a better ranking has over the planner's choice. Each
/// candidate's hold capacity on Γ is given beside its verdict, to tell how
/// well the planner's own test predicts the judge's.
pub fn judge_ranked(
    planner: &Planner,
    scene: &Scene,
    cloud: &[SurfacePoint],
    ranked: &[(GraspType, Candidate)],
) -> Result<RankedVerdicts, String> {
    let up = planner.cfg.table.map_or(Vec3::z(), |t| t.normal);
    let target = HoldTarget::of_cloud(cloud, up, 1.0).ok_or("the cloud is empty")?;
    // The hold test needs Γ indexed as the planner indexed it: one
    // workspace per grasp type, prepared once for all its candidates.
    let mut capacity = vec![0.0f32; ranked.len()];
    let mut hold_links: Vec<Vec<LinkId>> = vec![Vec::new(); ranked.len()];
    let mut types: Vec<GraspType> = ranked.iter().map(|(t, _)| *t).collect();
    types.sort();
    types.dedup();
    let mut models: Vec<(GraspType, GraspModel)> = Vec::new();
    for t in types {
        let m = builtin_model(t)?;
        let mut b = PlannerBuffers::new(cloud.len(), planner.cfg.query_samples, 1);
        let mut ws = b.workspace();
        planner
            .prepare(&m, cloud, &mut ws, 0)
            .map_err(|e| e.to_string())?;
        for (i, (ct, c)) in ranked.iter().enumerate() {
            if *ct == t {
                capacity[i] = planner.hold_capacity(&m, &ws, cloud, c, &target);
                let mask = planner.hold_links(&m, &ws, cloud, c);
                hold_links[i] = (0..LINKS)
                    .filter(|&l| mask[l])
                    .map(|l| LinkId(l as u8))
                    .collect();
            }
        }
        models.push((t, m));
    }
    let mut out = RankedVerdicts::default();
    for (((t, c), hold_capacity), hold_links) in ranked.iter().zip(capacity).zip(hold_links) {
        let m = &models.iter().find(|(mt, _)| mt == t).ok_or("model")?.1;
        let p: GraspPlan = planner
            .describe(m, cloud, c, &ContactConfig::default())
            .map_err(|e| e.to_string())?;
        let j = judge_plan(scene, &p).ok_or("the scene has no object to judge")?;
        out.verdicts.push(j.verdict.name());
        let judge_links = Judge::contact_links(&j.contacts);
        out.details.push(JudgedCandidate {
            links: judge_links.len(),
            judge_links,
            hold_links,
            reason: j.reason,
            hold_capacity,
        });
    }
    Ok(out)
}
