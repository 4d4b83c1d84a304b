//! Grasp generation on a new cloud: the paper's `findGrasp(Γ, G)` after
//! Kopicki et al. (IJRR 2015, §5.2–5.3).
//!
//! 1. A query density Q_L per involved link ([`super::query`]).
//! 2. Each candidate starts from a link pose drawn from one Q_L and a
//!    configuration drawn from the configuration model; the hand pose follows by
//!    kinematics, `world_from_hand = world_from_link ∘ hand_from_link(q)⁻¹`.
//! 3. Simulated annealing on the product of experts, in log form
//!    `E = Σ_L ln Q_L(pose_L) + ln C(q) − collision`, where C is the
//!    configuration model and the collision expert counts cloud points inside
//!    the hand's boxes (and boxes under the table plane). Two stages, as in
//!    Kopicki's planner: a cheap pass without the cloud-collision expert on many
//!    candidates, then the full pass on the best tenth.
//! 4. Ranking by the final E, minus a penalty for cloud points the hand sweeps
//!    on its approach along τ and one for the grasp's distance from Γ's
//!    centroid across gravity (`com_sigma`; ours, not Kopicki's), and, with
//!    `level_approach` (ours, off by default), a term for how steeply the
//!    approach comes down from above. Candidates
//!    that penetrate the cloud, dip under the table, or touch the cloud with
//!    fewer than half their involved links are dropped: an empty result (no
//!    grasp) is a normal outcome.
//! 5. The repair tier (ours; [`PlannerConfig::repair`], on by default): the
//!    dropped candidates seated as the hand would reach them, and while the
//!    output is not full, further stage-one candidates seated as they
//!    stand, kept when clear with every involved finger on Γ, and ranked
//!    after all of step 4's.
//!
//! Every random draw comes from the [`Prng`] passed in; each candidate uses its
//! own derived stream, so results do not depend on evaluation order.
// Parallel per-link arrays are indexed together; index loops read clearer.
#![allow(clippy::needless_range_loop)]

use core::ops::ControlFlow;

use super::fork::{Chunk, FORK_CHUNKS, Fork, Sequential, run_chunks};
use super::grid::SortedGrid;
use super::model::GraspModel;
use super::occupancy::Occupancy;
use super::query::{QueryConfig, QueryDensity, QueryKernel};
use crate::hand::{
    FINGERS, Finger, HAND_BOXES, HandConfig, HandModel, LINK_BOXES, LINKS, LinkId, Trajectory,
    Waypoint,
};
use crate::math::{Aabb, Pose, Rot3, Vec3, is_finite3};
use crate::rng::Prng;
use crate::surface::SurfacePoint;

/// The back-of-surface test of [`Planner::back_seen`] starts at least this
/// deep, m (past the point's own surface and its noise; the bitmap raises it
/// to three voxels).
const BACK_START: f32 = 0.012;

/// Occupancy words that hold a 0.32 m cube at the default 4 mm voxels.
pub const OCCUPANCY_WORDS: usize = 16_384;

/// Bisection steps of [`Planner::settle_fingers`] (1/256 of the closure line).
const SETTLE_BISECTIONS: usize = 8;

/// How far past the planned configuration [`Planner::seat_hand`] closes a
/// finger that has not yet touched Γ, as a multiple of its closure line.
pub const SEAT_OVERCLOSE: f32 = 2.0;

/// Steps of [`Planner::seat_hand`]'s march along a finger's closure line to
/// its first contact, and bisections of the step that finds it.
const SEAT_MARCH: usize = 8;
const SEAT_BISECTIONS: usize = 5;

/// What a candidate's score loses when its contacts are not predicted to
/// hold the object ([`PlannerConfig::hold_mass`]): more than the scores of
/// one plan spread, so the test decides the ranking first.
pub const HOLD_PENALTY: f32 = 1000.0;

/// The least mass the graded hold expert ([`PlannerConfig::hold_expert`])
/// credits a grasp with, kg: half the hold test's lightest rung, so that a
/// grasp that holds nothing still has a finite score, below every grasp
/// that holds something.
pub const HOLD_FLOOR_KG: f32 = super::hold::HOLD_LADDER[0] * 0.5;

/// Errors of planning (running out of storage; no grasp is not an error).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GraspError {
    /// The cloud has more points than the workspace can index.
    CloudTooLarge,
    /// A fixed-capacity output is full.
    Capacity,
    /// The candidate or configuration is not finite.
    NonFinite,
}

impl core::fmt::Display for GraspError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            GraspError::CloudTooLarge => "cloud larger than the planner workspace",
            GraspError::Capacity => "capacity exhausted",
            GraspError::NonFinite => "non-finite grasp",
        })
    }
}

impl core::error::Error for GraspError {}

/// A horizontal support plane `{x : normal·x = offset}`; the hand must stay on
/// the side `normal·x ≥ offset`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plane {
    /// Unit normal pointing into the free half-space.
    pub normal: Vec3,
    /// Offset along the normal, m.
    pub offset: f32,
}

/// Planner parameters.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlannerConfig {
    /// Query-density bandwidths.
    pub query: QueryConfig,
    /// Query kernels drawn per involved link (bounded by the workspace).
    pub query_samples: usize,
    /// Stage-one candidates; 0 means ten times the output capacity.
    pub stage1_candidates: usize,
    /// Annealing steps per candidate in stage one.
    pub stage1_steps: usize,
    /// Annealing steps per candidate in stage two.
    pub stage2_steps: usize,
    /// Stage two goes on down stage one's ranking, in rounds, until the
    /// output can be filled with valid candidates or this many candidates
    /// have been through stage two; 0 (the default) stops after the first
    /// round, the best tenth (at least the output size), as Kopicki's does.
    pub stage2_fill: usize,
    /// Rank the output's candidates whose contacts on Γ are predicted to
    /// hold this mass (kg; weight through Γ's centroid, μ = 0.5, ≤ 10 N a
    /// link: [`super::hold`]) before those that are not (their scores lose
    /// [`HOLD_PENALTY`]); 0 skips the test. 0.3 kg, the default since
    /// 2026-12-22 with `hold_top` = 2 (firmware/EVALUATION.md).
    pub hold_mass: f32,
    /// How close to a cloud point, m, a link's pad centre must be after the
    /// closure on Γ for the hold test to take the point as one of its
    /// contacts ([`super::hold`]); 10 mm, the default, is the planner's
    /// `touch_distance`.
    pub hold_touch: f32,
    /// How many of the output's best candidates the hold test judges; the
    /// holding ones of them rank first, then the rest by score (the
    /// untested ones lose [`HOLD_PENALTY`] too); 0 tests them all. The
    /// default, 2, lets the test choose between the two best: on a partial
    /// Γ it misjudges too often to rerank the whole list (the test of every
    /// candidate lost trials), while between the top two it lifts the full
    /// clouds' top-ranked grasp on 8 of the 14 objects, against 7 without
    /// it, and nbv's trials from 84 to 86 of 168 (firmware/EVALUATION.md).
    pub hold_top: usize,
    /// Weight of the graded hold expert: each judged candidate's score gains
    /// `hold_expert · ln m`, m the largest mass of the hold test's ladder its
    /// contacts on Γ could hold ([`Planner::hold_capacity`], at least
    /// [`HOLD_FLOOR_KG`]; the untested ones get the floor). 0 keeps the
    /// binary test of `hold_mass` instead; with it on, `hold_mass` only
    /// counts the candidates that hold that much ([`PlanStats::holding`]).
    /// Off by default: 4 on the best ten lifted fewer trials on seed 1 at
    /// β = 0.05 (nbv 29 against 32 of 56, random 20 against 24;
    /// firmware/EVALUATION.md, "Where we stood at β = 0.05").
    pub hold_expert: f32,
    /// Configuration-model bandwidth, rad.
    pub sigma_config: f32,
    /// Cloud points closer than this to a box face do not count as inside, m.
    pub collision_margin: f32,
    /// Energy per cloud point inside the hand.
    pub collision_weight: f32,
    /// Energy per hand box under the table.
    pub table_weight: f32,
    /// Energy per cloud point swept by the hand on its approach.
    pub approach_weight: f32,
    /// Candidates with more penetrating points than this are dropped.
    pub max_penetrations: u16,
    /// The support plane (the table), if known.
    pub table: Option<Plane>,
    /// Clearance kept above the table, m.
    pub table_margin: f32,
    /// Floor of each link's contact density (keeps logs finite).
    pub density_floor: f32,
    /// A link touches the cloud when its pad is this close to a point, m.
    pub touch_distance: f32,
    /// Pre-grasp back-off along the approach, m.
    pub backoff: f32,
    /// Approach steps of τ.
    pub approach_steps: usize,
    /// Closure steps of τ.
    pub closure_steps: usize,
    /// Cell size of the cloud grid, m.
    pub grid_cell: f32,
    /// How deep behind a surface point the back-of-surface test looks, m
    /// (see [`Planner::prepare`]): Kopicki's thin-surface assumption holds
    /// only where the back was not seen, so that seeing the back changes the
    /// plan (no finger inside a solid whose far side was seen). 0.1 (the
    /// hand's span) is the default since 2026-12-21; over three evaluation
    /// seeds it left nbv's lead over random views as it was
    /// (firmware/EVALUATION.md). 0 keeps the assumption everywhere.
    pub back_reach: f32,
    /// After stage two, open each finger that penetrates Γ along its closure
    /// line to where it touches ([`Planner::settle_fingers`]) instead of
    /// dropping the candidate. Off by default (no gain measured in trials).
    pub settle_fingers: bool,
    /// After stage two, seat each invalid candidate the way the hand would
    /// reach it ([`Planner::seat_hand`]): back the open hand off along its
    /// approach until it is clear of Γ and the table, then close each finger
    /// until it touches. Off by default (more valid candidates on the bench,
    /// no gain in trials: firmware/EVALUATION.md).
    pub seat_hand: bool,
    /// Rank grasps near Γ's centroid (a stand-in for the object's centre of
    /// mass) first: the final score loses `d² / (2 com_sigma²)`, d the
    /// distance of the grasp centre from the centroid across gravity (the
    /// table's normal; in 3-D without a table), m; 0 turns it off. Point
    /// contacts cannot resist the weight's torque about the line through a
    /// pinch, so grasps far from the centre of mass slip (firmware/
    /// EVALUATION.md: 0.012, 0.02 and 0.03 each lifted nbv from 22 to 23–24 of 56).
    pub com_sigma: f32,
    /// Rank grasps approached level before those approached from above:
    /// the final score gains `level_approach × (a · up)`, a the unit
    /// direction the hand moves in on its approach and up the world's +z
    /// (against gravity, as the judge's); 0 turns it off. Off by default.
    /// Over 187 plans on partial clouds, a lifting candidate outranked a
    /// slipping one on a · up in 63 % of pairs, on the score in 59 %
    /// (firmware/EVALUATION.md, "A ranking study"); at 10, over twenty
    /// evaluation seeds, nbv lifted 571 of 1 120 trials against 559 and
    /// took 4.90 grasp views against 4.73, so it stays off.
    pub level_approach: f32,
    /// Judge touching per finger: a candidate is valid when every involved
    /// finger touches Γ with one of its involved links, rather than when half
    /// the involved links do (the default). Suits seated grasps, whose
    /// fingers stop at their first contact with one link on the surface.
    /// Off by default (with `seat_hand`, bench pinch ≈ 230 valid of 300; in
    /// trials no gain: firmware/EVALUATION.md).
    pub touch_fingers: bool,
    /// Repair tier: a stage-two candidate that is invalid as annealed is
    /// seated the way the hand would reach it ([`Planner::seat_hand`]) and
    /// kept, marked [`Candidate::repaired`], when the seated hand is clear
    /// of Γ and the table and every involved finger touches Γ (else its
    /// stage-one pose is seated and kept so); while the
    /// output is still not full, so are the candidates further down stage
    /// one's ranking (`repair_reserve`), seated as they stand. Repaired
    /// candidates rank after every candidate valid as annealed (by score
    /// within each tier), so the tier only lengthens the list: the
    /// candidates valid as annealed, and their order, are those without it.
    /// On by default since 2026-12-23: it fills the bench box's output
    /// (issue 4's 300 valid candidates); the controller does not execute a
    /// repaired candidate unless told to
    /// ([`crate::active::ActiveConfig::execute_repaired`]). Ignored with
    /// `seat_hand` (which seats every invalid candidate, in one tier).
    pub repair: bool,
    /// How many candidates past stage two (down stage one's ranking) the
    /// repair tier's reserve may seat directly, without stage two's
    /// annealing, while the output is not full of valid candidates; 0
    /// keeps the tier to stage two's candidates.
    pub repair_reserve: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            query: QueryConfig::default(),
            query_samples: 4096,
            stage1_candidates: 0,
            stage1_steps: 24,
            stage2_steps: 24,
            stage2_fill: 0,
            hold_mass: 0.3,
            hold_touch: 0.01,
            hold_top: 2,
            hold_expert: 0.0,
            sigma_config: 0.12,
            collision_margin: 0.002,
            collision_weight: 0.5,
            table_weight: 4.0,
            approach_weight: 0.25,
            max_penetrations: 2,
            table: None,
            table_margin: 0.003,
            density_floor: 1e-6,
            touch_distance: 0.01,
            backoff: crate::hand::trajectory::DEFAULT_BACKOFF,
            approach_steps: crate::hand::trajectory::DEFAULT_APPROACH_STEPS,
            closure_steps: crate::hand::trajectory::DEFAULT_CLOSURE_STEPS,
            grid_cell: 0.015,
            back_reach: 0.1,
            settle_fingers: false,
            seat_hand: false,
            com_sigma: 0.02,
            level_approach: 0.0,
            touch_fingers: false,
            repair: true,
            repair_reserve: 3000,
        }
    }
}

/// A ranked grasp candidate.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Candidate {
    /// Hand pose at the grasp.
    pub world_from_hand: Pose,
    /// Joint configuration at the grasp.
    pub config: HandConfig,
    /// Ranking score (higher is better): E minus the approach penalty.
    pub score: f32,
    /// Σ_L ln Q_L over involved links.
    pub contact: f32,
    /// ln C(q) (up to a constant).
    pub config_ll: f32,
    /// Cloud points inside the hand at the grasp: the closed hand's, and
    /// those inside the open hand's links not planned to touch (the closure's
    /// first waypoint).
    pub penetrations: u16,
    /// Cloud points swept on the approach (before the closure).
    pub approach_hits: u16,
    /// Hand boxes under the table at the grasp or on the approach.
    pub table_hits: u16,
    /// Involved links whose pad touches the cloud (with
    /// `PlannerConfig::touch_fingers`: involved fingers touching it).
    pub touching: u8,
    /// Index of the candidate in stage one (tie-breaker, provenance).
    pub origin: u32,
    /// Seated by the repair tier (`PlannerConfig::repair`): it ranks after
    /// every unrepaired candidate, and `touching` counts fingers.
    pub repaired: bool,
}

impl Candidate {
    /// A zero candidate, to fill caller-owned storage.
    pub const ZERO: Candidate = Candidate {
        world_from_hand: Pose::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 0.0),
            Rot3::new_unchecked(nalgebra::Quaternion::new(1.0, 0.0, 0.0, 0.0)),
        ),
        config: HandConfig::OPEN,
        score: f32::NEG_INFINITY,
        contact: 0.0,
        config_ll: 0.0,
        penetrations: 0,
        approach_hits: 0,
        table_hits: 0,
        touching: 0,
        origin: 0,
        repaired: false,
    };

    /// The grasp as a waypoint.
    pub fn waypoint(&self) -> Waypoint {
        Waypoint {
            world_from_hand: self.world_from_hand,
            config: self.config,
        }
    }
}

/// Caller-owned storage of the planner.
///
/// - `cloud_entries`: one entry per cloud point (its length bounds |Γ|);
/// - `query_kernels`, `query_entries`: [`LINKS`] equal chunks, one query
///   density per link (chunk length = kernels per link);
/// - `stage1`: stage-one candidates (its length bounds their number);
/// - `occupancy_words`: a bitmap of Γ for the back-of-surface test of
///   [`PlannerConfig::back_reach`] (32 voxels a word; [`OCCUPANCY_WORDS`]
///   covers a 0.32 m cube at 4 mm; fewer words coarsen the voxels, none
///   disables the test).
#[derive(Debug)]
pub struct PlannerWorkspace<'a> {
    cloud: SortedGrid<'a>,
    query: [QueryDensity<'a>; LINKS],
    stage1: &'a mut [Candidate],
    occupancy: Occupancy<'a>,
    /// Per link, an upper bound of its contact term ln(Q_L + floor) (0 for
    /// links not involved), from the last [`Planner::prepare`].
    term_max: [f32; LINKS],
}

impl<'a> PlannerWorkspace<'a> {
    /// A workspace over the given buffers (see the type's doc).
    pub fn new(
        cloud_entries: &'a mut [(u32, u32)],
        query_kernels: &'a mut [QueryKernel],
        query_entries: &'a mut [(u32, u32)],
        stage1: &'a mut [Candidate],
        occupancy_words: &'a mut [u32],
    ) -> Self {
        let per = (query_kernels.len() / LINKS).min(query_entries.len() / LINKS);
        let mut ks = query_kernels.chunks_mut(per.max(1));
        let mut es = query_entries.chunks_mut(per.max(1));
        let query = core::array::from_fn(|_| {
            let k: &'a mut [QueryKernel] = if per > 0 {
                ks.next().unwrap_or(&mut [])
            } else {
                &mut []
            };
            let e: &'a mut [(u32, u32)] = if per > 0 {
                es.next().unwrap_or(&mut [])
            } else {
                &mut []
            };
            QueryDensity::new(k, e)
        });
        PlannerWorkspace {
            cloud: SortedGrid::new(cloud_entries),
            query,
            stage1,
            occupancy: Occupancy::new(occupancy_words),
            term_max: [0.0; LINKS],
        }
    }

    /// The cloud's grid from the last [`Planner::prepare`] (indices into the
    /// cloud).
    pub(super) fn cloud_grid(&self) -> &SortedGrid<'a> {
        &self.cloud
    }

    /// The query density of `link` from the last plan.
    pub fn query(&self, link: LinkId) -> Option<&QueryDensity<'a>> {
        self.query.get(link.index())
    }
}

/// What a plan did.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanStats {
    /// Ranked candidates written to the output.
    pub candidates: usize,
    /// … of which valid (all of them unless invalid ones are ranked too).
    pub valid: usize,
    /// Candidates run through stage one.
    pub stage1: usize,
    /// Candidates run through stage two.
    pub stage2: usize,
    /// Candidates dropped as invalid after stage two.
    pub rejected: usize,
    /// … of which for penetrating the cloud.
    pub rejected_penetration: usize,
    /// … of which for touching the table.
    pub rejected_table: usize,
    /// … of which for too few links touching the cloud.
    pub rejected_touch: usize,
    /// Stage-two candidates whose fingers were opened to stop at the cloud.
    pub settled: usize,
    /// Invalid stage-two candidates re-seated (backed off, closed to contact).
    pub seated: usize,
    /// Candidates the repair tier made valid ([`PlannerConfig::repair`]),
    /// in stage two and in the reserve.
    pub repaired: usize,
    /// Candidates past stage two seated directly by the repair tier's
    /// reserve (`PlannerConfig::repair_reserve`).
    pub reserve: usize,
    /// Energy evaluations.
    pub evaluations: usize,
    /// Annealing moves accepted (the others were rejected, most of them
    /// before every expert was evaluated).
    pub accepted: usize,
    /// Link query densities evaluated (of `evaluations` × involved links at
    /// most; early rejection saves the rest).
    pub link_evaluations: usize,
    /// Output candidates predicted to hold the object
    /// ([`PlannerConfig::hold_mass`]; 0 when the test is off).
    pub holding: usize,
}

/// The grasp planner: the hand model and the parameters.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Planner {
    /// The hand.
    pub hand: HandModel,
    /// Parameters.
    pub cfg: PlannerConfig,
}

impl PlanStats {
    /// Adds every counter of `o` to this one's (saturating): the statistics
    /// of a plan are the sums over its chunks ([`super::fork`]).
    pub fn absorb(&mut self, o: &PlanStats) {
        let PlanStats {
            candidates,
            valid,
            stage1,
            stage2,
            rejected,
            rejected_penetration,
            rejected_table,
            rejected_touch,
            settled,
            seated,
            repaired,
            reserve,
            evaluations,
            accepted,
            link_evaluations,
            holding,
        } = *o;
        let add = |a: &mut usize, b: usize| *a = a.saturating_add(b);
        add(&mut self.candidates, candidates);
        add(&mut self.valid, valid);
        add(&mut self.stage1, stage1);
        add(&mut self.stage2, stage2);
        add(&mut self.rejected, rejected);
        add(&mut self.rejected_penetration, rejected_penetration);
        add(&mut self.rejected_table, rejected_table);
        add(&mut self.rejected_touch, rejected_touch);
        add(&mut self.settled, settled);
        add(&mut self.seated, seated);
        add(&mut self.repaired, repaired);
        add(&mut self.reserve, reserve);
        add(&mut self.evaluations, evaluations);
        add(&mut self.accepted, accepted);
        add(&mut self.link_evaluations, link_evaluations);
        add(&mut self.holding, holding);
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Energy {
    total: f32,
    contact: f32,
    config: f32,
    penetrations: u16,
    table: u16,
}

impl Planner {
    /// A planner with the DLR/HIT II and the given parameters.
    pub fn new(cfg: PlannerConfig) -> Planner {
        Planner {
            hand: HandModel::dlr_hit_ii(),
            cfg,
        }
    }

    /// The hold test's verdict on a candidate this planner ranked: `true`
    /// when its contacts on Γ were predicted to hold
    /// [`PlannerConfig::hold_mass`], `false` when they were not or the test
    /// did not judge it (it then lost [`HOLD_PENALTY`]); `None` when the
    /// test was off (`hold_mass` = 0) or graded (`hold_expert` > 0: no
    /// pass or fail). A candidate's score without the penalty lies far
    /// above −[`HOLD_PENALTY`]/2 (−24 to −103 over every plan of the seed-1
    /// and seed-2 evaluations; the penalised ones −1024 to −1103), so the
    /// score tells the two apart.
    pub fn hold_verdict(&self, c: &Candidate) -> Option<bool> {
        if self.hold_graded() || !(self.cfg.hold_mass > 0.0) {
            return None;
        }
        Some(c.score > -0.5 * HOLD_PENALTY)
    }

    /// The graded hold expert is on ([`PlannerConfig::hold_expert`] > 0):
    /// judged candidates gain `hold_expert · ln kg` instead of passing or
    /// failing.
    fn hold_graded(&self) -> bool {
        self.cfg.hold_expert > 0.0 && self.cfg.hold_expert.is_finite()
    }

    /// Plans grasps of the learned type `model` on `cloud`, writing up to
    /// `out.len()` ranked candidates (best first) and returning how many.
    ///
    /// Stage one runs `cfg.stage1_candidates` candidates (default ten times
    /// `out.len()`, bounded by the workspace), stage two the best tenth of them
    /// (at least `out.len()`, if there are that many; with
    /// `cfg.stage2_fill`, more rounds down the ranking until the valid ones
    /// fill the output). With `cfg.hold_mass` the output is reranked by the
    /// hold test ([`super::hold`]). Zero candidates is a normal outcome
    /// (empty cloud, nothing graspable). Errors only when the cloud does not
    /// fit the workspace.
    ///
    /// The plan takes exactly one draw from `rng`, its seed, before anything
    /// else: every random choice of the plan derives from that seed.
    pub fn plan<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        cloud: &[SurfacePoint],
        ws: &mut PlannerWorkspace<'_>,
        out: &mut [Candidate],
        rng: &mut Prng,
    ) -> Result<PlanStats, GraspError> {
        self.plan_forked(model, cloud, ws, out, rng, &Sequential)
    }

    /// [`Planner::plan`] with its two stages split into chunks run by `fork`
    /// (on a host's threads, say). The result is the same as `plan`'s, bit
    /// for bit, whatever the fork does with the chunks as long as it runs
    /// each once ([`super::fork`]).
    pub fn plan_forked<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        cloud: &[SurfacePoint],
        ws: &mut PlannerWorkspace<'_>,
        out: &mut [Candidate],
        rng: &mut Prng,
        fork: &dyn Fork,
    ) -> Result<PlanStats, GraspError> {
        let mut stats = PlanStats::default();
        let seed = rng.next_u64();
        let any = self.prepare_forked(model, cloud, ws, seed, fork)?;
        if !any || out.is_empty() {
            return Ok(stats);
        }
        let seeds: heapless::Vec<usize, LINKS> = (0..LINKS)
            .filter(|&l| model.involved[l] && !ws.query[l].is_empty())
            .collect();
        // Stage one: many candidates, no cloud collisions.
        let n1 = if self.cfg.stage1_candidates == 0 {
            out.len().saturating_mul(10)
        } else {
            self.cfg.stage1_candidates
        }
        .min(ws.stage1.len());
        let need = Need {
            links: self.touch_needed(model),
            // A model without an involved finger repairs nothing.
            fingers: fingers_needed(model).max(1),
        };
        let centroid = centroid(cloud);
        // The candidates' storage is lent to the chunks while the rest of the
        // workspace is shared between them.
        let slots = core::mem::take(&mut ws.stage1);
        let (filled, n2, n3) = {
            let shared: &PlannerWorkspace<'_> = ws;
            let filled = run_chunks(
                fork,
                &mut slots[..n1],
                true,
                &|c: &mut Chunk<'_>| {
                    for j in 0..c.slots.len() {
                        let i = c.first + j;
                        if let Some(cand) =
                            self.stage_one(model, shared, cloud, &seeds, seed, i, &mut c.stats)
                            && let Some(slot) = c.slots.get_mut(c.filled)
                        {
                            *slot = cand;
                            c.filled += 1;
                        }
                    }
                },
                &mut stats,
            );
            sort_candidates(&mut slots[..filled]);
            // Stage two: the best tenth (at least the output size), with
            // collisions, each candidate in its slot; then, with
            // `stage2_fill`, further rounds down the ranking while the valid
            // ones cannot fill the output.
            let first = (filled / 10).max(out.len()).min(filled);
            let cap = self.cfg.stage2_fill.max(first).min(filled);
            let mut n2 = 0;
            let mut valid = 0;
            let mut next = first;
            while next > n2 {
                run_chunks(
                    fork,
                    &mut slots[n2..next],
                    false,
                    &|c: &mut Chunk<'_>| {
                        for slot in c.slots.iter_mut() {
                            *slot = self.stage_two(
                                model,
                                shared,
                                cloud,
                                seed,
                                slot,
                                need,
                                &centroid,
                                &mut c.stats,
                            );
                        }
                    },
                    &mut stats,
                );
                valid += slots[n2..next]
                    .iter()
                    .filter(|c| self.is_valid(c, need))
                    .count();
                n2 = next;
                if valid >= out.len() {
                    break;
                }
                // As many more as the valid share so far says are missing,
                // and a few more (at least a chunk's worth per chunk).
                let missing = out.len() - valid;
                let more = (missing * n2).div_ceil(valid.max(1)) + FORK_CHUNKS;
                next = n2.saturating_add(more).min(cap);
            }
            // The repair tier's reserve: while the output is not full, the
            // candidates further down stage one's ranking, each seated as
            // it stands (no stage-two annealing), in rounds sized by the
            // reserve's valid share so far.
            let mut n3 = n2;
            if self.cfg.repair && !self.cfg.seat_hand && valid < out.len() {
                let cap = n2.saturating_add(self.cfg.repair_reserve).min(filled);
                let mut found = 0;
                let mut next = n2.saturating_add(out.len() - valid + FORK_CHUNKS).min(cap);
                while next > n3 {
                    run_chunks(
                        fork,
                        &mut slots[n3..next],
                        false,
                        &|c: &mut Chunk<'_>| {
                            for slot in c.slots.iter_mut() {
                                *slot = self.reserve(
                                    model,
                                    shared,
                                    cloud,
                                    slot,
                                    need,
                                    &centroid,
                                    &mut c.stats,
                                );
                            }
                        },
                        &mut stats,
                    );
                    found += slots[n3..next]
                        .iter()
                        .filter(|c| self.is_valid(c, need))
                        .count();
                    n3 = next;
                    if valid + found >= out.len() {
                        break;
                    }
                    let missing = out.len() - valid - found;
                    let more = (missing * (n3 - n2)).div_ceil(found.max(1)) + FORK_CHUNKS;
                    next = n3.saturating_add(more).min(cap);
                }
            }
            (filled, n2, n3)
        };
        ws.stage1 = slots;
        stats.stage1 = filled;
        stats.stage2 = n2;
        stats.reserve = n3 - n2;
        let mut kept = 0;
        for i in 0..n3 {
            let c = ws.stage1[i];
            if self.is_valid(&c, need) {
                ws.stage1[kept] = c;
                kept += 1;
            } else {
                stats.rejected += 1;
                if c.penetrations > self.cfg.max_penetrations {
                    stats.rejected_penetration += 1;
                } else if c.table_hits > 0 {
                    stats.rejected_table += 1;
                } else if c.touching < need.of(&c) {
                    stats.rejected_touch += 1;
                }
            }
        }
        sort_candidates(&mut ws.stage1[..kept]);
        let n = kept.min(out.len());
        let tested = match self.cfg.hold_top {
            0 => n,
            k => k.min(n),
        };
        let up = self.cfg.table.map_or(Vec3::z(), |t| t.normal);
        let graded = self.hold_graded();
        let mass = if graded { 1.0 } else { self.cfg.hold_mass };
        if (graded || self.cfg.hold_mass > 0.0)
            && let Some(target) = super::hold::HoldTarget::of_cloud(cloud, up, mass)
        {
            // The hold test on the output's best candidates, in chunks.
            let floor = self.cfg.hold_expert * libm::logf(HOLD_FLOOR_KG);
            let slots = core::mem::take(&mut ws.stage1);
            {
                let shared: &PlannerWorkspace<'_> = ws;
                run_chunks(
                    fork,
                    &mut slots[..tested],
                    false,
                    &|c: &mut Chunk<'_>| {
                        for slot in c.slots.iter_mut() {
                            if graded {
                                let kg = self.hold_capacity(model, shared, cloud, slot, &target);
                                if self.cfg.hold_mass > 0.0 && kg >= self.cfg.hold_mass {
                                    c.stats.holding += 1;
                                }
                                slot.score +=
                                    self.cfg.hold_expert * libm::logf(kg.max(HOLD_FLOOR_KG));
                            } else if self.holds(model, shared, cloud, slot, &target) {
                                c.stats.holding += 1;
                            } else {
                                slot.score -= HOLD_PENALTY;
                            }
                        }
                    },
                    &mut stats,
                );
            }
            // The untested ones cannot be said to hold.
            for slot in slots.get_mut(tested..n).unwrap_or(&mut []) {
                slot.score += if graded { floor } else { -HOLD_PENALTY };
            }
            ws.stage1 = slots;
            sort_candidates(&mut ws.stage1[..n]);
        }
        out[..n].copy_from_slice(&ws.stage1[..n]);
        stats.candidates = n;
        stats.valid = n;
        Ok(stats)
    }

    /// Whether a stage-two candidate is kept: no more penetrations than
    /// allowed, nothing under the table, touching Γ as `need` says, finite.
    fn is_valid(&self, c: &Candidate, need: Need) -> bool {
        c.penetrations <= self.cfg.max_penetrations
            && c.table_hits == 0
            && c.touching >= need.of(c)
            && c.score.is_finite()
            && crate::math::pose_is_finite(&c.world_from_hand)
    }

    /// Stage one of candidate `i`: a link pose drawn from one query density
    /// and a configuration from the configuration model, the hand placed by
    /// kinematics, annealed without the cloud-collision expert. `None` when
    /// the draw yields nothing.
    #[allow(clippy::too_many_arguments)]
    fn stage_one<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        seeds: &[usize],
        seed: u64,
        i: usize,
        stats: &mut PlanStats,
    ) -> Option<Candidate> {
        let mut r = Prng::derive(seed, &[2, i as u64]);
        let &link = seeds.get(r.below(seeds.len() as u32) as usize)?;
        let k = ws.query[link].sample(&mut r)?;
        let world_from_link = Pose::from_parts(k.pos.into(), k.rot);
        let u = 0.55 + 0.6 * r.next_f32();
        let mut q = model.config.at(u / (1.0 + 0.15));
        for f in q.q.iter_mut() {
            for v in f.iter_mut().skip(1) {
                *v += r.gaussian(0.0, 0.05);
            }
        }
        let q = q.clamped();
        let hand_from_link = self.hand.link_pose(&q, LinkId(link as u8));
        let pose = world_from_link * hand_from_link.inverse();
        let (pose, q, e) = self.anneal(
            model,
            ws,
            cloud,
            pose,
            q,
            false,
            self.cfg.stage1_steps,
            &mut r,
            stats,
        );
        Some(Candidate {
            world_from_hand: pose,
            config: q,
            score: e.total,
            contact: e.contact,
            config_ll: e.config,
            penetrations: 0,
            approach_hits: 0,
            table_hits: e.table,
            touching: 0,
            origin: i as u32,
            repaired: false,
        })
    }

    /// Stage two of a stage-one candidate: annealed with every expert, then
    /// (as configured) settled or seated, and scored for the ranking.
    #[allow(clippy::too_many_arguments)]
    fn stage_two<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        seed: u64,
        c: &Candidate,
        need: Need,
        centroid: &Vec3,
        stats: &mut PlanStats,
    ) -> Candidate {
        let mut r = Prng::derive(seed, &[3, c.origin as u64]);
        let (pose, q, e) = self.anneal(
            model,
            ws,
            cloud,
            c.world_from_hand,
            c.config,
            true,
            self.cfg.stage2_steps,
            &mut r,
            stats,
        );
        let (q, e) = if self.cfg.settle_fingers && e.penetrations > self.cfg.max_penetrations {
            // Fingers closed into Γ: close them only until they touch it,
            // as the closure on the object would.
            let settled = self.settle_fingers(model, ws, cloud, &pose, &q);
            let se = self.energy(model, ws, cloud, &pose, &settled, true);
            stats.evaluations += 1;
            if se.penetrations < e.penetrations {
                stats.settled += 1;
                (settled, se)
            } else {
                (q, e)
            }
        } else {
            (q, e)
        };
        let (pose, q, e) = if self.cfg.seat_hand
            && (e.penetrations > self.cfg.max_penetrations
                || self.touch_count(model, ws, cloud, &pose, &q) < need.links)
        {
            match self.seat_hand(model, ws, cloud, &pose, &q) {
                Some((sp, sq)) => {
                    stats.seated += 1;
                    stats.evaluations += 1;
                    let se = self.energy(model, ws, cloud, &sp, &sq, true);
                    (sp, sq, se)
                }
                None => (pose, q, e),
            }
        } else {
            (pose, q, e)
        };
        let cand = self.finish(model, ws, cloud, &pose, &q, &e, centroid, c.origin, false);
        if !self.cfg.repair || self.cfg.seat_hand || self.is_valid(&cand, need) {
            return cand;
        }
        // The repair tier: seat the hand as it would reach the grasp, else
        // from its stage-one pose, as the reserve would seat it.
        self.seat_repaired(model, ws, cloud, &pose, &q, c.origin, need, centroid, stats)
            .filter(|s| self.is_valid(s, need))
            .or_else(|| {
                Some(self.reserve(model, ws, cloud, c, need, centroid, stats))
                    .filter(|s| self.is_valid(s, need))
            })
            .unwrap_or(cand)
    }

    /// A reserve candidate of the repair tier: stage-one candidate `c`
    /// seated as it stands ([`Planner::seat_repaired`]); when the hand
    /// cannot be seated, `c` marked repaired and invalid (buried).
    #[allow(clippy::too_many_arguments)]
    fn reserve<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        c: &Candidate,
        need: Need,
        centroid: &Vec3,
        stats: &mut PlanStats,
    ) -> Candidate {
        let seated = self.seat_repaired(
            model,
            ws,
            cloud,
            &c.world_from_hand,
            &c.config,
            c.origin,
            need,
            centroid,
            stats,
        );
        seated.unwrap_or(Candidate {
            penetrations: u16::MAX,
            repaired: true,
            ..*c
        })
    }

    /// The hand at `pose`, `q` seated as it would reach it
    /// ([`Planner::seat_hand`]) and scored with every expert, marked
    /// repaired (valid or not; the valid ones counted in `stats.repaired`);
    /// `None` when it cannot be seated.
    #[allow(clippy::too_many_arguments)]
    fn seat_repaired<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        pose: &Pose,
        q: &HandConfig,
        origin: u32,
        need: Need,
        centroid: &Vec3,
        stats: &mut PlanStats,
    ) -> Option<Candidate> {
        let (sp, sq) = self.seat_hand(model, ws, cloud, pose, q)?;
        stats.seated += 1;
        stats.evaluations += 1;
        let se = self.energy(model, ws, cloud, &sp, &sq, true);
        let seated = self.finish(model, ws, cloud, &sp, &sq, &se, centroid, origin, true);
        if self.is_valid(&seated, need) {
            stats.repaired += 1;
        }
        Some(seated)
    }

    /// The stage-two candidate at `pose`, `q` with energy `e`: the approach
    /// and open-hand checks, the touch count (of fingers when `repaired`)
    /// and the ranking score.
    #[allow(clippy::too_many_arguments)]
    fn finish<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        pose: &Pose,
        q: &HandConfig,
        e: &Energy,
        centroid: &Vec3,
        origin: u32,
        repaired: bool,
    ) -> Candidate {
        let (approach_hits, approach_table, open_hits) =
            self.approach_hits(model, ws, cloud, pose, q);
        let (links, fingers) = self.touch_counts(model, ws, cloud, pose, q);
        let touching = if repaired || self.cfg.touch_fingers {
            fingers
        } else {
            links
        };
        Candidate {
            world_from_hand: *pose,
            config: *q,
            // Links inside Γ at the grasp pose before the closure count as
            // penetrations, as the closed hand's do.
            score: e.total
                - self.cfg.collision_weight * open_hits as f32
                - self.cfg.approach_weight * approach_hits as f32
                - self.cfg.table_weight * approach_table as f32
                - self.com_penalty(model, pose, centroid)
                + self.level_bonus(model, pose),
            contact: e.contact,
            config_ll: e.config,
            penetrations: e.penetrations.saturating_add(open_hits),
            approach_hits,
            table_hits: e.table + approach_table,
            touching,
            origin,
            repaired,
        }
    }

    /// Indexes `cloud` and builds the query densities of the involved links
    /// (the first step of [`Planner::plan`]). Returns whether any density is
    /// non-empty.
    ///
    /// With `cfg.back_reach` > 0, a link sample drawn for the back of a point
    /// (Kopicki's thin-surface assumption, [`QueryConfig::both_sides`]) is
    /// placed on its front instead when the back was seen: the first surface
    /// of Γ on the ray into the point, within the reach, faces away from it
    /// (the far side of a solid) rather than back at it (a cavity).
    pub fn prepare<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        cloud: &[SurfacePoint],
        ws: &mut PlannerWorkspace<'_>,
        seed: u64,
    ) -> Result<bool, GraspError> {
        self.prepare_forked(model, cloud, ws, seed, &Sequential)
    }

    /// [`Planner::prepare`] with the involved links' densities built in two
    /// halves through [`Fork::join`] (each link draws from its own stream
    /// and fills its own density, so the halves are independent).
    fn prepare_forked<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        cloud: &[SurfacePoint],
        ws: &mut PlannerWorkspace<'_>,
        seed: u64,
        fork: &dyn Fork,
    ) -> Result<bool, GraspError> {
        if cloud.len() > ws.cloud.capacity() || cloud.len() > u32::MAX as usize {
            return Err(GraspError::CloudTooLarge);
        }
        ws.cloud
            .rebuild(cloud.iter().map(|p| p.p), self.cfg.grid_cell);
        if self.cfg.query.both_sides && self.cfg.back_reach > 0.0 {
            ws.occupancy
                .rebuild(cloud.iter().map(|p| p.p), super::occupancy::DEFAULT_VOXEL);
        } else {
            ws.occupancy.rebuild(core::iter::empty(), 1.0);
        }
        // The involved links, dealt alternately to the two halves.
        let any = {
            let mut halves: [heapless::Vec<(usize, &mut QueryDensity<'_>), LINKS>; 2] =
                [heapless::Vec::new(), heapless::Vec::new()];
            let mut dealt = 0;
            for (l, q) in ws.query.iter_mut().enumerate() {
                if model.involved[l] {
                    // At most LINKS entries in all: a push cannot fail.
                    let _ = halves[dealt % 2].push((l, q));
                    dealt += 1;
                } else {
                    q.clear();
                }
            }
            let (occupancy, grid) = (&ws.occupancy, &ws.cloud);
            let build = |half: &mut heapless::Vec<(usize, &mut QueryDensity<'_>), LINKS>| {
                let mut any = false;
                for (l, q) in half.iter_mut() {
                    let mut r = Prng::derive(seed, &[1, *l as u64]);
                    let n = q.build(
                        &model.contacts[*l],
                        cloud,
                        self.cfg.query_samples,
                        &self.cfg.query,
                        |s| self.back_seen(occupancy, grid, cloud, s),
                        &mut r,
                    );
                    any |= n > 0;
                }
                any
            };
            let [mut a, mut b] = halves;
            let (mut any_a, mut any_b) = (false, false);
            fork.join(&mut || any_a = build(&mut a), &mut || any_b = build(&mut b));
            any_a | any_b
        };
        for l in 0..LINKS {
            // Q_L ≤ its bound, so ln(Q_L + floor) ≤ ln(bound + floor); a hair
            // of slack for the rounding of logf.
            ws.term_max[l] = if model.involved[l] {
                libm::logf(ws.query[l].bound() + self.cfg.density_floor) + 1e-4
            } else {
                0.0
            };
        }
        Ok(any)
    }

    /// The experts at a hand state after [`Planner::prepare`]: returns
    /// (total, Σ ln Q_L, ln C, cloud points inside the hand, boxes under the
    /// table). For diagnostics and re-scoring.
    pub fn evaluate<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        cloud: &[SurfacePoint],
        ws: &PlannerWorkspace<'_>,
        pose: &Pose,
        q: &HandConfig,
    ) -> (f32, f32, f32, u16, u16) {
        let e = self.energy(model, ws, cloud, pose, q, true);
        (e.total, e.contact, e.config, e.penetrations, e.table)
    }

    /// ln Q_L of one link at a hand state (after [`Planner::prepare`]).
    pub fn link_log_density<const K: usize, const C: usize>(
        &self,
        ws: &PlannerWorkspace<'_>,
        pose: &Pose,
        q: &HandConfig,
        link: LinkId,
    ) -> f32 {
        let w = pose * self.hand.link_pose(q, link);
        match ws.query.get(link.index()) {
            Some(d) => libm::logf(d.density(&w, &self.cfg.query) + self.cfg.density_floor),
            None => libm::logf(self.cfg.density_floor),
        }
    }

    /// The log-likelihood experts at a hand state.
    fn energy<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        pose: &Pose,
        q: &HandConfig,
        collisions: bool,
    ) -> Energy {
        self.energy_above(
            model,
            ws,
            cloud,
            pose,
            q,
            collisions,
            f32::NEG_INFINITY,
            &mut 0,
        )
        .unwrap_or_default()
    }

    /// The experts at a hand state, or `None` as soon as the total is certain
    /// to fall below `threshold` (early rejection of an annealing move: every
    /// contact term is at most `ln(1 + floor)` and the table and collision
    /// terms only subtract, so a partial sum plus the bound on the terms still
    /// to come that is below the threshold decides the move without them).
    #[allow(clippy::too_many_arguments)]
    fn energy_above<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        pose: &Pose,
        q: &HandConfig,
        collisions: bool,
        threshold: f32,
        link_evaluations: &mut usize,
    ) -> Option<Energy> {
        let sc = self.cfg.sigma_config;
        let config = -model.config.min_distance2(q) / (2.0 * sc * sc);
        let links = self.hand.link_poses(q);
        let boxes = self.boxes_from_links(pose, &links);
        let table = self.table_hits(&boxes);
        let base = config - self.cfg.table_weight * table as f32;
        // The bound of the contact terms still to come (see
        // `PlannerWorkspace::term_max`).
        let mut remaining: f32 = (0..LINKS)
            .filter(|&l| model.involved[l])
            .map(|l| ws.term_max[l])
            .sum();
        let mut contact = 0.0;
        for l in 0..LINKS {
            if model.involved[l] {
                if base + contact + remaining < threshold {
                    return None;
                }
                let w = pose * links[l];
                let d = ws.query[l].density(&w, &self.cfg.query);
                *link_evaluations += 1;
                contact += libm::logf(d + self.cfg.density_floor);
                remaining -= ws.term_max[l];
            }
        }
        if base + contact < threshold {
            return None;
        }
        let penetrations = if collisions {
            // Only as many points as can still keep the move above the
            // threshold are worth counting.
            let slack = (base + contact - threshold) / self.cfg.collision_weight.max(1e-9);
            let cap = if slack.is_finite() && slack < u16::MAX as f32 {
                slack as u16 + 1
            } else {
                u16::MAX
            };
            let n = self.penetrations(ws, cloud, &boxes, cap);
            if n >= cap && cap < u16::MAX {
                return None;
            }
            n
        } else {
            0
        };
        let total = contact + config
            - self.cfg.table_weight * table as f32
            - self.cfg.collision_weight * penetrations as f32;
        if total < threshold {
            return None;
        }
        Some(Energy {
            total,
            contact,
            config,
            penetrations,
            table,
        })
    }

    fn boxes_from_links(
        &self,
        pose: &Pose,
        links: &[Pose; LINKS],
    ) -> [crate::hand::Obb; HAND_BOXES] {
        core::array::from_fn(|i| {
            let b = &LINK_BOXES[i];
            crate::hand::Obb::from_frame(&(pose * links[b.link.index()]), b.center, b.half)
        })
    }

    fn table_hits(&self, boxes: &[crate::hand::Obb]) -> u16 {
        match &self.cfg.table {
            None => 0,
            Some(t) => boxes
                .iter()
                .filter(|b| b.below_plane(&t.normal, t.offset + self.cfg.table_margin, 0.0))
                .count() as u16,
        }
    }

    /// Cloud points strictly inside the boxes (by more than the margin), up to
    /// `cap`.
    fn penetrations(
        &self,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        boxes: &[crate::hand::Obb],
        cap: u16,
    ) -> u16 {
        let mut n: u32 = 0;
        let bounds = ws.cloud.bounds();
        let m = self.cfg.collision_margin;
        for b in boxes {
            // Only points inside the box shrunk by the margin count: query
            // that box's bounds, and none when the margin leaves nothing.
            let half = b.half - Vec3::new(m, m, m);
            if !(half.x > 0.0 && half.y > 0.0 && half.z > 0.0) {
                continue;
            }
            let a = crate::hand::Obb { half, ..*b }.aabb();
            if a.min.x > bounds.max.x
                || a.min.y > bounds.max.y
                || a.min.z > bounds.max.z
                || a.max.x < bounds.min.x
                || a.max.y < bounds.min.y
                || a.max.z < bounds.min.z
            {
                continue;
            }
            // Counting stops at the cap (the answer is then the cap).
            let flow = ws.cloud.try_for_each_in(&a, |i| {
                if let Some(p) = cloud.get(i as usize) {
                    if b.contains_with_margin(&p.p, m) {
                        n += 1;
                        if n >= cap as u32 {
                            return ControlFlow::Break(());
                        }
                    }
                }
                ControlFlow::Continue(())
            });
            if flow.is_break() {
                break;
            }
        }
        n.min(cap as u32) as u16
    }

    /// Whether the back of the surface at `s` was seen: the first observed
    /// surface on the ray from `s` into it (along −n, between [`BACK_START`]
    /// and `cfg.back_reach`, in the workspace's occupancy bitmap) faces away
    /// from `s`, i.e. it is the far side of a solid. A surface facing back at
    /// `s` is the inside of a cavity (a cup seen across its opening), and the
    /// back counts as unseen, as it does when the ray meets nothing. Walls
    /// thinner than the start are thin surfaces, as Kopicki assumes.
    fn back_seen(
        &self,
        occupancy: &Occupancy<'_>,
        grid: &SortedGrid<'_>,
        cloud: &[SurfacePoint],
        s: &SurfacePoint,
    ) -> bool {
        let reach = self.cfg.back_reach;
        if !(reach > BACK_START) || !reach.is_finite() || !is_finite3(&s.n) {
            return false;
        }
        let n2 = s.n.norm_squared();
        if !(n2 > 0.5) {
            return false;
        }
        let dir = -s.n / libm::sqrtf(n2);
        let Some(hit) = occupancy.first_hit(&s.p, &dir, BACK_START, reach) else {
            return false;
        };
        // The points about the hit vote with their normals.
        let h = occupancy.voxel();
        let half = Vec3::new(h, h, h);
        let mut facing = 0.0f32;
        grid.for_each_in(
            &Aabb {
                min: hit - half,
                max: hit + half,
            },
            |i| {
                if let Some(p) = cloud.get(i as usize) {
                    if (p.p - hit).norm_squared() <= 3.0 * h * h && is_finite3(&p.n) {
                        facing += p.n.dot(&dir);
                    }
                }
            },
        );
        facing > 0.0
    }

    /// The configuration with each finger that penetrates Γ opened along its
    /// closure line (from the pre-grasp configuration to `q`) to the last
    /// point before it does, found by bisection: the grasp the fingers reach
    /// when they close on the cloud and stop at contact. Fingers already in
    /// the cloud when open are left as they are. Needs the workspace of a
    /// [`Planner::prepare`] on `cloud`.
    pub fn settle_fingers<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        pose: &Pose,
        q: &HandConfig,
    ) -> HandConfig {
        let open = pre_grasp_for(&model.pre_grasp, q);
        let mut out = *q;
        for f in Finger::ALL {
            let fi = f.index();
            // Only finger f's joints matter to its boxes.
            let at = |t: f32| HandConfig::lerp(&open, q, t);
            let hits = |c: &HandConfig| {
                let boxes = self.hand.finger_boxes(pose, c, f);
                self.penetrations(ws, cloud, &boxes, 1)
            };
            if hits(q) == 0 || hits(&open) > 0 {
                continue;
            }
            let (lo, _) = bisect(0.0, 1.0, SETTLE_BISECTIONS, |t| hits(&at(t)) == 0);
            out.q[fi] = at(lo).q[fi];
        }
        out.clamped()
    }

    /// The ranking term of `cfg.level_approach` for a grasp at `pose`:
    /// `level_approach × (a · up)`, a the approach direction in the world.
    fn level_bonus<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        pose: &Pose,
    ) -> f32 {
        let w = self.cfg.level_approach;
        if !(w > 0.0) || !w.is_finite() {
            return 0.0;
        }
        let b = w * (pose.rotation * model.approach).z;
        if b.is_finite() { b } else { 0.0 }
    }

    /// The ranking penalty of `cfg.com_sigma` for a grasp at `pose`.
    fn com_penalty<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        pose: &Pose,
        centroid: &Vec3,
    ) -> f32 {
        let sigma = self.cfg.com_sigma;
        if !(sigma > 0.0) || !sigma.is_finite() || !is_finite3(centroid) {
            return 0.0;
        }
        let mut d = (pose * nalgebra::Point3::from(model.grasp_center)).coords - centroid;
        if let Some(t) = &self.cfg.table {
            let n2 = t.normal.norm_squared();
            if n2 > 0.5 && n2.is_finite() {
                d -= t.normal * (d.dot(&t.normal) / n2);
            }
        }
        let p = d.norm_squared() / (2.0 * sigma * sigma);
        if p.is_finite() { p } else { f32::MAX }
    }

    /// How much of the hand must touch Γ for a candidate to be valid, in the
    /// unit of [`Planner::touch_count`]: half the involved links, at least
    /// two (or all, if fewer); with `cfg.touch_fingers`, every involved
    /// finger.
    pub fn touch_needed<const K: usize, const C: usize>(&self, model: &GraspModel<K, C>) -> u8 {
        if self.cfg.touch_fingers {
            return fingers_needed(model);
        }
        let n_involved = model.involved.iter().filter(|&&b| b).count() as u8;
        n_involved.div_ceil(2).max(2).min(n_involved)
    }

    /// The grasp the hand reaches when it executes a candidate on Γ as a hand
    /// does: the open hand (pre-grasp configuration) comes in along the
    /// approach and stops short of Γ — backed off from `pose` by the least
    /// distance (bisection, within `cfg.backoff`) at which it penetrates no
    /// more than `cfg.max_penetrations` points and stays above the table —
    /// then each finger closes along its closure line (open → `q`; for the
    /// involved fingers continued up to [`SEAT_OVERCLOSE`] times as far)
    /// until it touches Γ or the table, or to `q` when it touches nothing.
    /// `None` when even the fully backed-off open hand is not clear. Needs
    /// the workspace of a [`Planner::prepare`] on `cloud`.
    pub fn seat_hand<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        pose: &Pose,
        q: &HandConfig,
    ) -> Option<(Pose, HandConfig)> {
        let open = pre_grasp_for(&model.pre_grasp, q);
        let approach = pose.rotation * model.approach;
        let n2 = approach.norm_squared();
        if !(n2 > 0.5) || !n2.is_finite() {
            return None;
        }
        let approach = approach / libm::sqrtf(n2);
        let max = self.cfg.max_penetrations;
        let at = |s: f32| {
            let mut p = *pose;
            p.translation.vector -= approach * s;
            p
        };
        let clear = |s: f32| {
            let boxes = self.hand.collision_boxes(&at(s), &open);
            self.table_hits(&boxes) == 0
                && self.penetrations(ws, cloud, &boxes, max.saturating_add(1)) <= max
        };
        let back = if clear(0.0) {
            0.0
        } else {
            let reach = self.cfg.backoff.max(0.0);
            if !reach.is_finite() || !clear(reach) {
                return None;
            }
            bisect(reach, 0.0, SETTLE_BISECTIONS, clear).0
        };
        let seated = at(back);
        Some((
            seated,
            self.close_fingers(model, ws, cloud, &seated, &open, q),
        ))
    }

    /// The fingers of a hand at `pose` closed from `open` along the lines
    /// through `q` until they touch Γ or the table, as the closure on the
    /// object would close them: each finger marched along its line (the
    /// involved ones on to [`SEAT_OVERCLOSE`]-times its length), its first
    /// contact bisected; a finger that touches nothing stops at `q`.
    pub fn close_fingers<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        pose: &Pose,
        open: &HandConfig,
        q: &HandConfig,
    ) -> HandConfig {
        let mut out = *open;
        for f in Finger::ALL {
            let fi = f.index();
            let involved = finger_involved(model, fi);
            let line = |t: f32| HandConfig::lerp(open, q, t);
            let hits = |t: f32| {
                let boxes = self.hand.finger_boxes(pose, &line(t), f);
                self.table_hits(&boxes) > 0 || self.penetrations(ws, cloud, &boxes, 1) > 0
            };
            let end = if involved { SEAT_OVERCLOSE } else { 1.0 };
            // March along the line to the first contact, then bisect it.
            let step = end / SEAT_MARCH as f32;
            let first = (1..=SEAT_MARCH).find(|&k| hits(k as f32 * step));
            let t = match first {
                None => 1.0,
                Some(k) => {
                    let (lo, hi) = ((k - 1) as f32 * step, k as f32 * step);
                    bisect(lo, hi, SEAT_BISECTIONS, |t| !hits(t)).0
                }
            };
            out.q[fi] = line(t).q[fi];
        }
        out.clamped()
    }

    /// The approach of τ against Γ and the table: cloud points swept and
    /// table hits on the waypoints before the closure, with the table hits
    /// of the open hand at the grasp pose (the closure's first waypoint,
    /// which the judge checks too; the open fingers reach lower and wider
    /// than the closed ones), and — third — the cloud points inside the open
    /// hand's links there that are not planned to touch (the involved links
    /// may touch Γ at the grasp pose, no other link may).
    pub(crate) fn approach_hits<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        pose: &Pose,
        q: &HandConfig,
    ) -> (u16, u16, u16) {
        let Ok(t) = self.trajectory(model, pose, q) else {
            return (u16::MAX, 0, 0);
        };
        let mut hits: u32 = 0;
        let mut table: u32 = 0;
        for w in &t.waypoints()[..t.closure_start()] {
            let boxes = self.hand.collision_boxes(&w.world_from_hand, &w.config);
            hits += self.penetrations(ws, cloud, &boxes, 1000) as u32;
            table += self.table_hits(&boxes) as u32;
        }
        let mut open = 0;
        if let Some(w) = t.waypoints().get(t.closure_start()) {
            let boxes = self.hand.collision_boxes(&w.world_from_hand, &w.config);
            table += self.table_hits(&boxes) as u32;
            let mut others: heapless::Vec<crate::hand::Obb, HAND_BOXES> = heapless::Vec::new();
            for (b, lb) in boxes.iter().zip(LINK_BOXES.iter()) {
                if !model.involved[lb.link.index()] {
                    // At most HAND_BOXES: a push cannot fail.
                    let _ = others.push(*b);
                }
            }
            open = self.penetrations(ws, cloud, &others, 1000);
        }
        (
            hits.min(u16::MAX as u32) as u16,
            table.min(u16::MAX as u32) as u16,
            open,
        )
    }

    /// How much of the hand touches Γ (after [`Planner::prepare`] on
    /// `cloud`): the involved links whose pad is within the touch distance of
    /// a cloud point, or with `cfg.touch_fingers` the involved fingers with
    /// such a link. Compare with [`Planner::touch_needed`].
    pub fn touch_count<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        pose: &Pose,
        q: &HandConfig,
    ) -> u8 {
        let (links, fingers) = self.touch_counts(model, ws, cloud, pose, q);
        if self.cfg.touch_fingers {
            fingers
        } else {
            links
        }
    }

    /// The involved links whose pad touches Γ, and the fingers with one
    /// of them: [`Planner::touch_count`]'s two units.
    fn touch_counts<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        pose: &Pose,
        q: &HandConfig,
    ) -> (u8, u8) {
        let pads = self.hand.pads(pose, q);
        let r = self.cfg.touch_distance;
        let mut n = 0;
        let mut fingers = [false; FINGERS];
        for l in 0..LINKS {
            if !model.involved[l] {
                continue;
            }
            let c = pads[l].point;
            let d = Vec3::new(r, r, r);
            let mut hit = false;
            ws.cloud.for_each_in(
                &Aabb {
                    min: c - d,
                    max: c + d,
                },
                |i| {
                    if let Some(p) = cloud.get(i as usize) {
                        if (p.p - c).norm_squared() <= r * r {
                            hit = true;
                        }
                    }
                },
            );
            n += hit as u8;
            if hit && l > 0 {
                if let Some(f) = fingers.get_mut((l - 1) / 3) {
                    *f = true;
                }
            }
        }
        (n, fingers.iter().filter(|&&b| b).count() as u8)
    }

    /// The reach-to-grasp trajectory τ of a grasp: approach along the model's
    /// approach direction (hand frame) from the configured back-off with the
    /// demonstrated pre-grasp configuration, then closure.
    pub fn trajectory<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        pose: &Pose,
        q: &HandConfig,
    ) -> Result<Trajectory, crate::hand::HandError> {
        let approach = pose.rotation * model.approach;
        Trajectory::reach_to_grasp(
            &Waypoint {
                world_from_hand: *pose,
                config: *q,
            },
            &pre_grasp_for(&model.pre_grasp, q),
            &approach,
            self.cfg.backoff,
            self.cfg.approach_steps,
            self.cfg.closure_steps,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn anneal<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        mut pose: Pose,
        mut q: HandConfig,
        collisions: bool,
        steps: usize,
        rng: &mut Prng,
        stats: &mut PlanStats,
    ) -> (Pose, HandConfig, Energy) {
        let mut e = self.energy(model, ws, cloud, &pose, &q, collisions);
        stats.evaluations += 1;
        let (t0, t1, s_t, s_r, s_q) = if collisions {
            (0.5f32, 0.02f32, 0.003f32, 0.05f32, 0.04f32)
        } else {
            (2.0, 0.1, 0.006, 0.10, 0.08)
        };
        let mut best = (pose, q, e);
        for s in 0..steps {
            let f = if steps > 1 {
                s as f32 / (steps - 1) as f32
            } else {
                1.0
            };
            let temp = t0 * libm::powf(t1 / t0, f);
            let scale = 1.0 - 0.75 * f;
            let pivot = pose * nalgebra::Point3::from(model.grasp_center);
            let axis = Vec3::new(rng.normal(), rng.normal(), rng.normal());
            let angle = rng.gaussian(0.0, s_r * scale);
            let dr = match nalgebra::Unit::try_new(axis, 1e-6) {
                Some(a) => Rot3::from_axis_angle(&a, angle),
                None => Rot3::identity(),
            };
            let dt = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * (s_t * scale);
            let t_new = pivot.coords + dr * (pose.translation.vector - pivot.coords) + dt;
            let cand_pose = Pose::from_parts(t_new.into(), dr * pose.rotation);
            let mut cq = q;
            for (fi, fq) in cq.q.iter_mut().enumerate() {
                let _ = fi;
                fq[0] += rng.gaussian(0.0, 0.3 * s_q * scale);
                fq[1] += rng.gaussian(0.0, s_q * scale);
                fq[2] += rng.gaussian(0.0, s_q * scale);
            }
            let cq = cq.clamped();
            if !is_finite3(&cand_pose.translation.vector) {
                continue;
            }
            // Metropolis: accept when ce ≥ e + T ln u, u uniform in (0, 1].
            let u = 1.0 - rng.next_f32();
            let threshold = e.total + temp * libm::logf(u);
            let ce = self.energy_above(
                model,
                ws,
                cloud,
                &cand_pose,
                &cq,
                collisions,
                threshold,
                &mut stats.link_evaluations,
            );
            stats.evaluations += 1;
            if let Some(ce) = ce {
                stats.accepted += 1;
                pose = cand_pose;
                q = cq;
                e = ce;
                if e.total > best.2.total {
                    best = (pose, q, e);
                }
            }
        }
        best
    }
}

/// The pre-grasp configuration for a grasp: the demonstrated pre-grasp joints,
/// but no more closed than the grasp itself (so the closure only closes).
pub fn pre_grasp_for(pre: &HandConfig, grasp: &HandConfig) -> HandConfig {
    let mut p = *pre;
    for (pf, gf) in p.q.iter_mut().zip(grasp.q.iter()) {
        pf[0] = gf[0];
        pf[1] = pf[1].min(gf[1]);
        pf[2] = pf[2].min(gf[2]);
    }
    p.clamped()
}

/// How much of the hand must touch Γ: `links` in the unit of
/// [`Planner::touch_count`] for a candidate valid as annealed, `fingers` (every
/// involved finger) for a repaired one.
#[derive(Clone, Copy, Debug)]
struct Need {
    links: u8,
    fingers: u8,
}

impl Need {
    /// The count `c.touching` must reach.
    fn of(&self, c: &Candidate) -> u8 {
        if c.repaired { self.fingers } else { self.links }
    }
}

/// The fingers with an involved link.
fn fingers_needed<const K: usize, const C: usize>(model: &GraspModel<K, C>) -> u8 {
    Finger::ALL
        .iter()
        .filter(|f| finger_involved(model, f.index()))
        .count() as u8
}

/// Whether any link of finger `fi` is involved in the grasp type.
fn finger_involved<const K: usize, const C: usize>(model: &GraspModel<K, C>, fi: usize) -> bool {
    (0..3).any(|k| model.involved.get(1 + 3 * fi + k).copied().unwrap_or(false))
}

/// Bisection between a parameter `ok` where `test` holds and one, `bad`,
/// where it does not (in either order): `steps` halvings, then the final
/// pair `(ok, bad)`.
fn bisect(mut ok: f32, mut bad: f32, steps: usize, test: impl Fn(f32) -> bool) -> (f32, f32) {
    for _ in 0..steps {
        let mid = 0.5 * (ok + bad);
        if test(mid) {
            ok = mid;
        } else {
            bad = mid;
        }
    }
    (ok, bad)
}

/// The mean of the points' positions (zero for none; non-finite points are
/// skipped).
pub(super) fn centroid(cloud: &[SurfacePoint]) -> Vec3 {
    let mut sum = Vec3::zeros();
    let mut n = 0u32;
    for p in cloud {
        if is_finite3(&p.p) {
            sum += p.p;
            n += 1;
        }
    }
    if n == 0 { sum } else { sum / n as f32 }
}

/// Sorts by score, best first; ties by stage-one index (a total order, so the
/// result is deterministic).
fn sort_candidates(c: &mut [Candidate]) {
    c.sort_unstable_by(|a, b| {
        a.repaired
            .cmp(&b.repaired)
            .then(b.score.total_cmp(&a.score))
            .then(a.origin.cmp(&b.origin))
    });
}
