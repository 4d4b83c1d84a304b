//! The grasp judge: would this reach-to-grasp trajectory lift the object, on the
//! true geometry?
//!
//! 1. **Approach.** The hand's collision boxes are swept along τ up to and
//!    including the first waypoint of the closure (fingers still open), with
//!    sub-steps between waypoints. Any box touching the object mesh, another
//!    object of the scene ([`JudgeWorld::others`]) or dipping under the table
//!    top is an unexpected collision (the paper's failure mode of Figs. 2 and
//!    6); the verdict names the link, the waypoint and what it hit.
//! 2. **Closure.** From the open configuration at the final pose, each finger
//!    closes along the straight joint-space line through its planned grasp
//!    configuration, and on to the joint limits, until one of its links touches
//!    the true mesh (or the table, or another object); the touch is found by
//!    bisection. With [`JudgeConfig::wrap`] (off by default) a finger stopped
//!    by its proximal link alone closes its middle joint on, as joint
//!    impedance control would drive it.
//! 3. **Lift.** Every link (and the palm) within a small tolerance of the mesh
//!    gives a point contact with Coulomb friction μ (0.5), its cone linearised
//!    with 8 edges, pushing along the surface's normal there (a box corner
//!    resting on a face pushes along the face's normal, not along the
//!    corner's own faces). The grasp lifts when the contacts can balance the
//!    object's weight, −mg through the centre of mass, with every normal force
//!    at most the fingertip force (10 N) — checked as a linear program, for
//!    gravity scaled by a lift margin and tilted by a few degrees each way (the
//!    object accelerates and the hand tilts while lifting). Force closure (the origin
//!    strictly inside the convex hull of the primitive wrenches, also an LP) and
//!    an estimate of the Ferrari–Canny ε (the minimum of the hull's support
//!    function over a fixed set of directions; an upper bound of the true ε)
//!    are reported alongside.
//!
//! Wrenches are `w = [f; (p − c) × f / ρ]` with c the centre of mass and ρ the
//! object's radius about it (DOMAIN.md, after GraspIt! and Dex-Net).
// Parallel per-link arrays are indexed together; index loops read clearer.
#![allow(clippy::needless_range_loop)]

use crate::grasp_lp::{LpResult, solve};
use crate::scene::Scene;
use gazegrasp_core::grasp::GraspPlan;
use gazegrasp_core::hand::{
    Finger, HandConfig, HandModel, JOINT_MAX, JOINT_MIN, LINK_BOXES, LinkId, Obb, Trajectory,
};
use gazegrasp_core::math::{Point3, Pose, Vec3};
use parry3d::query;
use parry3d::shape::{Cuboid, Shape};

/// Judge parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JudgeConfig {
    /// Coulomb friction coefficient.
    pub mu: f32,
    /// Edges of each linearised friction cone.
    pub cone_edges: usize,
    /// Largest normal force per link, N (the DLR/HIT II fingertip force).
    pub max_normal_force: f32,
    /// Gravity, m/s².
    pub gravity: f32,
    /// The weight is scaled by this for the lift test (acceleration margin).
    pub lift_margin: f32,
    /// Gravity is also tilted by this angle about x and y, both ways, rad.
    pub tilt: f32,
    /// Sub-steps between consecutive approach waypoints.
    pub substeps: usize,
    /// A link within this distance of the mesh after closure is in contact, m.
    pub contact_tolerance: f32,
    /// Coarse closure step, rad (refined by bisection).
    pub closure_step: f32,
    /// Fewer links touching the object than this is "no contact".
    pub min_contacts: usize,
    /// A finger whose proximal link alone meets the object goes on closing
    /// its middle joint (J3, with J4 coupled to it), as the hand's joint
    /// impedance control drives J3 on toward its target once J2 is blocked.
    pub wrap: bool,
}

impl Default for JudgeConfig {
    fn default() -> Self {
        JudgeConfig {
            mu: 0.5,
            cone_edges: 8,
            max_normal_force: 10.0,
            gravity: 9.81,
            lift_margin: 1.5,
            tilt: 10f32.to_radians(),
            substeps: 4,
            contact_tolerance: 0.0015,
            closure_step: 0.03,
            min_contacts: 2,
            wrap: false,
        }
    }
}

/// The object and its surroundings as the judge sees them.
pub struct JudgeWorld<'a> {
    /// The object's true mesh (or any parry shape), in its own frame.
    pub object: &'a dyn Shape,
    /// Where the object is.
    pub world_from_object: Pose,
    /// Mass, kg.
    pub mass: f32,
    /// Centre of mass, world frame.
    pub com: Point3,
    /// Height of the table top (world z), if there is a table.
    pub table_z: Option<f32>,
    /// The scene's other objects: solid, not to be touched on the way in,
    /// and in the fingers' way as they close; not lifted.
    pub others: &'a [JudgeBody<'a>],
}

/// A body of the scene other than the object being grasped.
#[derive(Clone, Copy)]
pub struct JudgeBody<'a> {
    /// Its name, for the verdict's reason.
    pub name: &'a str,
    /// Its true shape, in its own frame.
    pub shape: &'a dyn Shape,
    /// Where it is.
    pub world_from_body: Pose,
}

/// What an unexpected collision hit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Obstacle {
    /// The object.
    Object,
    /// The table.
    Table,
    /// Another object of the scene (its index in [`JudgeWorld::others`];
    /// the reason names it).
    Other(usize),
}

/// The judge's verdict.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict {
    /// The object would be lifted.
    Success,
    /// A link touched something before the closure.
    Collision {
        /// The link.
        link: LinkId,
        /// The waypoint index (the segment ending there, for sub-steps).
        waypoint: usize,
        /// What it touched.
        with: Obstacle,
    },
    /// Fewer than the minimum number of links touched the object.
    NoContact,
    /// The contacts cannot hold the weight.
    Slip,
}

impl Verdict {
    /// The verdict's name as printed in JSON: `success`, `collision`,
    /// `no_contact` or `slip`.
    pub fn name(&self) -> &'static str {
        match self {
            Verdict::Success => "success",
            Verdict::Collision { .. } => "collision",
            Verdict::NoContact => "no_contact",
            Verdict::Slip => "slip",
        }
    }
}

/// One contact after closure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JudgeContact {
    /// The hand link.
    pub link: LinkId,
    /// Contact point on the object, world frame.
    pub point: Vec3,
    /// Unit normal along which the link pushes the object.
    pub normal: Vec3,
}

/// The judge's full report.
#[derive(Clone, Debug, PartialEq)]
pub struct Judgement {
    /// The verdict.
    pub verdict: Verdict,
    /// A one-line human-readable reason.
    pub reason: String,
    /// Configuration after the closure (the planned final one if the closure
    /// never ran).
    pub final_config: HandConfig,
    /// Contacts with the object after the closure.
    pub contacts: Vec<JudgeContact>,
    /// True when the contact wrenches are in force closure.
    pub force_closure: bool,
    /// Estimated Ferrari–Canny ε (≤ 0 when not in force closure).
    pub epsilon: f32,
    /// Largest normal force the nominal lift needs, N (NaN when infeasible).
    pub max_force: f32,
}

/// The judge: a hand model and parameters.
#[derive(Clone, Copy, Debug, Default)]
pub struct Judge {
    /// The hand.
    pub hand: HandModel,
    /// Parameters.
    pub cfg: JudgeConfig,
}

/// Below this gap between a box sample and the mesh, m, the contact normal is
/// the mesh's own (the gap's direction is lost in rounding).
const NORMAL_FROM_GAP: f32 = 2e-4;

/// How far a touching sample is moved into its box to read the surface's
/// normal, m.
const NORMAL_PROBE: f32 = 1e-3;

/// The direction a box pushes the object at a sample `p` that touches it:
/// from a probe point [`NORMAL_PROBE`] inside the box (towards its `center`)
/// to the probe's nearest point of the object. Only the surface's shape
/// decides it, not which of the box's faces the sample is on. `None` when the
/// probe is itself on the surface (a box thinner than the probe).
fn push_normal(world: &JudgeWorld<'_>, inv: &Pose, p: &Vec3, center: &Vec3) -> Option<Vec3> {
    let back = center - p;
    let len = back.norm();
    if !(len > 1e-6) {
        return None;
    }
    let probe = p + back * (NORMAL_PROBE.min(len) / len);
    let d = nearest_surface_point(world, inv, &probe) - probe;
    let dist = d.norm();
    (dist > NORMAL_FROM_GAP).then(|| d / dist)
}

/// The object's surface point nearest world point `p` (`inv` =
/// object_from_world).
fn nearest_surface_point(world: &JudgeWorld<'_>, inv: &Pose, p: &Vec3) -> Vec3 {
    let local = inv * Point3::from(*p);
    (world.world_from_object * world.object.project_local_point(&local, false).point).coords
}

fn obb_iso(b: &Obb) -> (parry3d::math::Isometry<f32>, Cuboid) {
    let rot = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(b.axes),
    );
    (Pose::from_parts(b.center.into(), rot), Cuboid::new(b.half))
}

/// Marches `s` from `from` to `to` in steps of `step` until `blocked`, then
/// bisects the first blocked step: `(lo, hi)` with `lo` free and `hi`
/// blocked, or `None` when nothing blocks up to `to`.
fn first_block(from: f32, to: f32, step: f32, blocked: impl Fn(f32) -> bool) -> Option<(f32, f32)> {
    let mut s = from;
    while s < to {
        let next = (s + step).min(to);
        if blocked(next) {
            let (mut lo, mut hi) = (s, next);
            for _ in 0..8 {
                let mid = 0.5 * (lo + hi);
                if blocked(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return Some((lo, hi));
        }
        s = next;
    }
    None
}

impl Judge {
    /// A judge with the given parameters.
    pub fn new(cfg: JudgeConfig) -> Judge {
        Judge {
            hand: HandModel::dlr_hit_ii(),
            cfg,
        }
    }

    fn touches_object(&self, w: &JudgeWorld<'_>, b: &Obb) -> bool {
        let (iso, cub) = obb_iso(b);
        query::intersection_test(&iso, &cub, &w.world_from_object, w.object).unwrap_or(false)
    }

    /// The first of the other objects `b` touches.
    fn touches_other(&self, w: &JudgeWorld<'_>, b: &Obb) -> Option<usize> {
        let (iso, cub) = obb_iso(b);
        w.others.iter().position(|o| {
            query::intersection_test(&iso, &cub, &o.world_from_body, o.shape).unwrap_or(false)
        })
    }

    fn touches_table(&self, w: &JudgeWorld<'_>, b: &Obb) -> bool {
        match w.table_z {
            Some(z) => b.below_plane(&Vec3::z(), z, 0.0),
            None => false,
        }
    }

    /// Executes τ and judges the grasp (see the module doc). `planned` are the
    /// links planned to touch the object at the end of the approach (the links
    /// of F_τ); they may touch it at the first closure waypoint, but not before.
    pub fn judge(
        &self,
        traj: &Trajectory,
        world: &JudgeWorld<'_>,
        planned: &[LinkId],
    ) -> Judgement {
        let wps = traj.waypoints();
        let Some(last) = wps.last() else {
            return self.fail(
                Verdict::NoContact,
                "empty trajectory".into(),
                HandConfig::OPEN,
            );
        };
        let cs = traj.closure_start().min(wps.len() - 1);
        // 1. Approach, through the first closure waypoint.
        for i in 0..=cs {
            let subs = if i == 0 { 1 } else { self.cfg.substeps.max(1) };
            for k in 1..=subs {
                let s = if i == 0 {
                    0.0
                } else {
                    (i - 1) as f32 + k as f32 / subs as f32
                };
                let Some(st) = traj.sample(s) else { continue };
                let boxes = self.hand.collision_boxes(&st.world_from_hand, &st.config);
                let at_final = i == cs && k == subs;
                for (bi, b) in boxes.iter().enumerate() {
                    let link = LINK_BOXES[bi].link;
                    let exempt = at_final && planned.contains(&link);
                    let with = if !exempt && self.touches_object(world, b) {
                        Some(Obstacle::Object)
                    } else if self.touches_table(world, b) {
                        Some(Obstacle::Table)
                    } else {
                        self.touches_other(world, b).map(Obstacle::Other)
                    };
                    if let Some(with) = with {
                        let v = Verdict::Collision {
                            link,
                            waypoint: i,
                            with,
                        };
                        let what = match with {
                            Obstacle::Object => "the object".to_string(),
                            Obstacle::Table => "the table".to_string(),
                            Obstacle::Other(k) => match world.others.get(k) {
                                Some(o) => format!("another object ({})", o.name),
                                None => "another object".to_string(),
                            },
                        };
                        return self.fail(
                            v,
                            format!("{} hit {what} on the approach at waypoint {i}", link.name()),
                            last.config,
                        );
                    }
                }
            }
        }
        // 2. Closure at the final pose.
        let pose = last.world_from_hand;
        let fin = self.close(world, &pose, &wps[cs].config, &last.config);
        // 3. Contacts and the lift test.
        let contacts = self.contacts(world, &pose, &fin);
        let touching = Judge::contact_links(&contacts);
        let names: Vec<&str> = touching.iter().map(|l| l.name()).collect();
        if touching.len() < self.cfg.min_contacts {
            return Judgement {
                verdict: Verdict::NoContact,
                reason: format!(
                    "only {} link(s) touch the object after closure [{}]",
                    touching.len(),
                    names.join(", ")
                ),
                final_config: fin,
                contacts,
                force_closure: false,
                epsilon: 0.0,
                max_force: f32::NAN,
            };
        }
        let q = self.quality(world, &contacts);
        let (verdict, reason) = if q.lifts {
            (
                Verdict::Success,
                format!(
                    "lifts: {} links [{}], max normal force {:.2} N, force closure {}, eps {:.3}",
                    touching.len(),
                    names.join(", "),
                    q.max_force,
                    q.force_closure,
                    q.epsilon
                ),
            )
        } else {
            (
                Verdict::Slip,
                format!(
                    "slips: {} links [{}] cannot hold {:.2} kg within {:.0} N per link ({})",
                    touching.len(),
                    names.join(", "),
                    world.mass,
                    self.cfg.max_normal_force,
                    q.failed
                ),
            )
        };
        Judgement {
            verdict,
            reason,
            final_config: fin,
            contacts,
            force_closure: q.force_closure,
            epsilon: q.epsilon,
            max_force: q.max_force,
        }
    }

    fn fail(&self, verdict: Verdict, reason: String, cfg: HandConfig) -> Judgement {
        Judgement {
            verdict,
            reason,
            final_config: cfg,
            contacts: Vec::new(),
            force_closure: false,
            epsilon: 0.0,
            max_force: f32::NAN,
        }
    }

    /// Closes every finger from `open` along the line through `target` (and on
    /// to the limits) until it touches the object or the table; returns the
    /// configuration reached.
    pub fn close(
        &self,
        world: &JudgeWorld<'_>,
        pose: &Pose,
        open: &HandConfig,
        target: &HandConfig,
    ) -> HandConfig {
        let mut fin = *open;
        for f in Finger::ALL {
            fin.q[f.index()] = self.close_finger(world, pose, &fin, open, target, f);
        }
        fin
    }

    /// Closes one finger from `open` along the line through `target` until a
    /// link touches the object or the table; returns its `[J1, J2, J3]`.
    fn close_finger(
        &self,
        world: &JudgeWorld<'_>,
        pose: &Pose,
        base: &HandConfig,
        open: &HandConfig,
        target: &HandConfig,
        f: Finger,
    ) -> [f32; 3] {
        let i = f.index();
        let o = open.q[i];
        let mut d = [
            target.q[i][0] - o[0],
            target.q[i][1] - o[1],
            target.q[i][2] - o[2],
        ];
        let norm = (d[1] * d[1] + d[2] * d[2]).sqrt();
        if norm < 1e-4 {
            // No planned motion: close both flexion joints equally.
            d = [0.0, 1.0, 1.0];
        } else {
            d = [d[0] / norm, d[1] / norm, d[2] / norm];
        }
        let at = |s: f32| -> [f32; 3] {
            core::array::from_fn(|k| (o[k] + d[k] * s).clamp(JOINT_MIN[k], JOINT_MAX[k]))
        };
        // The finger's boxes (proximal, middle, distal) at `q`, and whether
        // one touches something.
        let boxes_at = |q: [f32; 3]| {
            let mut c = *base;
            c.q[i] = q;
            self.hand.finger_boxes(pose, &c, f)
        };
        let hits = |b: &Obb| {
            self.touches_object(world, b)
                || self.touches_table(world, b)
                || self.touches_other(world, b).is_some()
        };
        let touching = |q: [f32; 3]| -> [bool; 3] { boxes_at(q).map(|b| hits(&b)) };
        let blocked = |s: f32| -> bool { boxes_at(at(s)).iter().any(hits) };
        // Longest useful travel: until every joint stops at a limit.
        let mut s_max: f32 = 0.0;
        for k in 1..3 {
            if d[k] > 1e-6 {
                s_max = s_max.max((JOINT_MAX[k] - o[k]) / d[k]);
            } else if d[k] < -1e-6 {
                s_max = s_max.max((JOINT_MIN[k] - o[k]) / d[k]);
            }
        }
        if blocked(0.0) {
            return at(0.0);
        }
        let step = self.cfg.closure_step.max(1e-3);
        let Some((lo, hi)) = first_block(0.0, s_max, step, blocked) else {
            return at(s_max);
        };
        let stop = at(lo);
        if !self.cfg.wrap || touching(at(hi)) != [true, false, false] {
            return stop;
        }
        // The proximal link alone is blocked: J2 stays, J3 (and J4) close
        // on until the middle or distal link meets the object or J3 its
        // limit.
        let wrapped = |t: f32| -> [f32; 3] {
            [
                stop[0],
                stop[1],
                (stop[2] + t).clamp(JOINT_MIN[2], JOINT_MAX[2]),
            ]
        };
        let t_max = (JOINT_MAX[2] - stop[2]).max(0.0);
        let outer = |t: f32| -> bool {
            let h = touching(wrapped(t));
            h[1] || h[2]
        };
        match first_block(0.0, t_max, step, outer) {
            Some((lo, _)) => wrapped(lo),
            None => wrapped(t_max),
        }
    }

    /// Contact points after the closure: each box's surface is sampled on a
    /// 3 × 3 grid per face, and every sample within the contact tolerance of the
    /// object becomes a point contact whose normal points from the hand to the
    /// object: along the gap to the nearest surface point, or, for a sample on
    /// the surface (the closure stops boxes touching), from a probe inside the
    /// box to the surface (1 mm in). A pad lying flat on a face thus
    /// gives a patch of contacts, which (unlike a single point) resists
    /// torsion, as a real finger pad does.
    pub fn contacts(
        &self,
        world: &JudgeWorld<'_>,
        pose: &Pose,
        cfg: &HandConfig,
    ) -> Vec<JudgeContact> {
        let boxes = self.hand.collision_boxes(pose, cfg);
        let inv = world.world_from_object.inverse();
        let mut out: Vec<JudgeContact> = Vec::new();
        let tol = self.cfg.contact_tolerance;
        for (bi, b) in boxes.iter().enumerate() {
            let link = LINK_BOXES[bi].link;
            let (iso, _) = obb_iso(b);
            // Quick reject: the box grown by the tolerance must reach the object.
            let grown = Cuboid::new(b.half + Vec3::repeat(tol));
            if !query::intersection_test(&iso, &grown, &world.world_from_object, world.object)
                .unwrap_or(false)
            {
                continue;
            }
            for axis in 0..3 {
                for sign in [-1.0f32, 1.0] {
                    for i in 0..3 {
                        for j in 0..3 {
                            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                            let mut l = Vec3::zeros();
                            l[axis] = sign * b.half[axis];
                            l[u] = (i as f32 - 1.0) * b.half[u];
                            l[v] = (j as f32 - 1.0) * b.half[v];
                            let p = b.center + b.axes * l;
                            let q = nearest_surface_point(world, &inv, &p);
                            let d = q - p;
                            let dist = d.norm();
                            if dist > tol {
                                continue;
                            }
                            let mut face_n = Vec3::zeros();
                            face_n[axis] = sign;
                            let outward = b.axes * face_n;
                            let n = if dist > NORMAL_FROM_GAP {
                                d / dist
                            } else {
                                // Touching: the gap's direction is noise, so
                                // the push is along the surface's own normal
                                // (into the object). The closure stops a
                                // box's corner on the surface, and the box's
                                // face normal there would be any of three.
                                match push_normal(world, &inv, &p, &b.center) {
                                    Some(n) => n,
                                    None => outward,
                                }
                            };
                            // A contact pushes out of the hand's face.
                            if n.dot(&outward) < 0.0 {
                                continue;
                            }
                            out.push(JudgeContact {
                                link,
                                point: q,
                                normal: n,
                            });
                        }
                    }
                }
            }
        }
        out
    }

    /// The links among `contacts`, ascending, without repeats.
    pub fn contact_links(contacts: &[JudgeContact]) -> Vec<LinkId> {
        let mut v: Vec<LinkId> = contacts.iter().map(|c| c.link).collect();
        v.sort();
        v.dedup();
        v
    }

    /// The lift test and the quality measures for a set of contacts.
    pub fn quality(&self, world: &JudgeWorld<'_>, contacts: &[JudgeContact]) -> Quality {
        let c = world.com.coords;
        let rho = self.object_radius(world).max(0.01);
        let edges = self.cfg.cone_edges.max(3);
        // Primitive forces (normal component 1) and wrenches.
        let links = Judge::contact_links(contacts);
        let mut forces: Vec<(usize, Vec3, Vec3)> = Vec::new(); // (link slot, force, point)
        for k in contacts.iter() {
            let ci = links.iter().position(|l| *l == k.link).unwrap_or(0);
            let n = k.normal.normalize();
            let t1 = gazegrasp_core::surface::any_perpendicular(&n);
            let t2 = n.cross(&t1);
            for e in 0..edges {
                let a = std::f32::consts::TAU * e as f32 / edges as f32;
                let f = n + (t1 * a.cos() + t2 * a.sin()) * self.cfg.mu;
                forces.push((ci, f, k.point));
            }
        }
        let wrench = |f: &Vec3, p: &Vec3| -> [f64; 6] {
            let tau = (p - c).cross(f) / rho;
            [
                f.x as f64,
                f.y as f64,
                f.z as f64,
                tau.x as f64,
                tau.y as f64,
                tau.z as f64,
            ]
        };
        let ws: Vec<[f64; 6]> = forces.iter().map(|(_, f, p)| wrench(f, p)).collect();
        let nv = ws.len();
        // Lift: Σλ w = [m g_up; 0] (the contacts cancel the weight), per-contact
        // normal force ≤ F_max, minimise the total normal force.
        let lift = |g_dir: Vec3, scale: f32| -> Option<(f64, f64)> {
            let weight = -g_dir * (world.mass * self.cfg.gravity * scale);
            let b = [
                weight.x as f64,
                weight.y as f64,
                weight.z as f64,
                0.0,
                0.0,
                0.0,
            ];
            let a_eq: Vec<Vec<f64>> = (0..6).map(|r| ws.iter().map(|w| w[r]).collect()).collect();
            let a_le: Vec<Vec<f64>> = (0..links.len())
                .map(|ci| {
                    forces
                        .iter()
                        .map(|(k, _, _)| if *k == ci { 1.0 } else { 0.0 })
                        .collect()
                })
                .collect();
            let b_le = vec![self.cfg.max_normal_force as f64; links.len()];
            match solve(&vec![1.0; nv], &a_eq, &b, &a_le, &b_le) {
                LpResult::Optimal { x, objective } => {
                    let mut maxf: f64 = 0.0;
                    for ci in 0..links.len() {
                        let s: f64 = forces
                            .iter()
                            .zip(&x)
                            .filter(|((k, _, _), _)| *k == ci)
                            .map(|(_, v)| *v)
                            .sum();
                        maxf = maxf.max(s);
                    }
                    Some((objective, maxf))
                }
                _ => None,
            }
        };
        let down = -Vec3::z();
        let nominal = lift(down, 1.0);
        let mut lifts = nominal.is_some();
        let mut failed = String::new();
        if nominal.is_none() {
            failed = "weight".into();
        }
        if lifts {
            let t = self.cfg.tilt;
            let tilts = [
                (Vec3::x_axis(), t),
                (Vec3::x_axis(), -t),
                (Vec3::y_axis(), t),
                (Vec3::y_axis(), -t),
            ];
            if lift(down, self.cfg.lift_margin).is_none() {
                lifts = false;
                failed = format!("weight x{:.1}", self.cfg.lift_margin);
            }
            for (axis, ang) in tilts {
                if !lifts {
                    break;
                }
                let g = nalgebra::UnitQuaternion::from_axis_angle(&axis, ang) * down;
                if lift(g, 1.0).is_none() {
                    lifts = false;
                    failed = format!("gravity tilted {:.0} deg", ang.to_degrees());
                }
            }
        }
        let force_closure = force_closure(&ws);
        let epsilon = if force_closure {
            epsilon_estimate(&ws)
        } else {
            0.0
        };
        Quality {
            lifts,
            force_closure,
            epsilon,
            max_force: nominal.map(|(_, m)| m as f32).unwrap_or(f32::NAN),
            failed,
        }
    }

    fn object_radius(&self, world: &JudgeWorld<'_>) -> f32 {
        let b = world.object.compute_aabb(&world.world_from_object);
        let c = world.com.coords;
        let mut r: f32 = 0.0;
        for i in 0..8 {
            let p = Vec3::new(
                if i & 1 == 0 { b.mins.x } else { b.maxs.x },
                if i & 2 == 0 { b.mins.y } else { b.maxs.y },
                if i & 4 == 0 { b.mins.z } else { b.maxs.z },
            );
            r = r.max((p - c).norm());
        }
        r
    }
}

/// The result of [`Judge::quality`].
#[derive(Clone, Debug, PartialEq)]
pub struct Quality {
    /// The lift test passed (nominal, margin and tilts).
    pub lifts: bool,
    /// The primitive wrenches are in force closure.
    pub force_closure: bool,
    /// Estimated Ferrari–Canny ε.
    pub epsilon: f32,
    /// Largest normal force of the nominal lift, N.
    pub max_force: f32,
    /// Which lift case failed (empty when none).
    pub failed: String,
}

/// Force closure: the origin strictly inside the convex hull of `ws`, i.e. the
/// wrenches positively span R⁶. That holds exactly when they have rank 6 and
/// −Σ_j w_j is a non-negative combination of them (then Σ_j (1 + μ_j) w_j = 0
/// with every coefficient positive) — one LP feasibility problem.
pub fn force_closure(ws: &[[f64; 6]]) -> bool {
    let n = ws.len();
    if n < 7 || rank6(ws) < 6 {
        return false;
    }
    let a_eq: Vec<Vec<f64>> = (0..6).map(|r| ws.iter().map(|w| w[r]).collect()).collect();
    let b_eq: Vec<f64> = (0..6)
        .map(|r| -ws.iter().map(|w| w[r]).sum::<f64>())
        .collect();
    matches!(
        solve(&vec![0.0; n], &a_eq, &b_eq, &[], &[]),
        LpResult::Optimal { .. }
    )
}

fn rank6(ws: &[[f64; 6]]) -> usize {
    let mut m = nalgebra::DMatrix::<f64>::zeros(6, ws.len());
    for (j, w) in ws.iter().enumerate() {
        for r in 0..6 {
            m[(r, j)] = w[r];
        }
    }
    m.rank(1e-9)
}

/// min over a fixed set of unit directions u of max_j u·w_j: an upper bound of
/// the Ferrari–Canny ε (the distance from the origin to the hull's boundary).
pub fn epsilon_estimate(ws: &[[f64; 6]]) -> f32 {
    let mut rng = gazegrasp_core::rng::Prng::new(0x6570_7369);
    let mut best = f64::INFINITY;
    let mut dirs: Vec<[f64; 6]> = Vec::with_capacity(2060);
    for k in 0..6 {
        for s in [-1.0, 1.0] {
            let mut u = [0.0; 6];
            u[k] = s;
            dirs.push(u);
        }
    }
    for _ in 0..2048 {
        let mut u: [f64; 6] = core::array::from_fn(|_| rng.normal() as f64);
        let n = u.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
        for v in u.iter_mut() {
            *v /= n;
        }
        dirs.push(u);
    }
    for u in &dirs {
        let h = ws
            .iter()
            .map(|w| (0..6).map(|r| u[r] * w[r]).sum::<f64>())
            .fold(f64::NEG_INFINITY, f64::max);
        best = best.min(h);
    }
    best as f32
}

/// The index of the object of `scene` whose surface is nearest `p`
/// (`None` when the scene has no object).
pub fn nearest_object(scene: &Scene, p: &Vec3) -> Option<usize> {
    use parry3d::query::PointQuery;
    let at = Point3::from(*p);
    scene
        .objects
        .iter()
        .map(|o| o.mesh.distance_to_point(o.pose(), &at, false))
        .enumerate()
        .min_by(|(_, a), (_, b)| a.total_cmp(b))
        .map(|(i, _)| i)
}

/// Judges `plan` in `scene`: the object grasped is the one nearest the
/// planned contacts (the hand, when there are none), the scene's other
/// objects are obstacles, and its table is the table. `None` when the
/// scene has no object.
pub fn judge_in_scene(judge: &Judge, scene: &Scene, plan: &GraspPlan) -> Option<Judgement> {
    let centre = if plan.contacts.is_empty() {
        plan.candidate.world_from_hand.translation.vector
    } else {
        plan.contacts.iter().map(|c| c.p).sum::<Vec3>() / plan.contacts.len() as f32
    };
    let target = nearest_object(scene, &centre)?;
    let obj = scene.objects.get(target)?;
    let others: Vec<JudgeBody<'_>> = scene
        .objects
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != target)
        .map(|(_, o)| JudgeBody {
            name: &o.name,
            shape: o.mesh.as_ref(),
            world_from_body: *o.pose(),
        })
        .collect();
    let world = JudgeWorld {
        object: obj.mesh.as_ref(),
        world_from_object: *obj.pose(),
        mass: obj.mass_kg,
        com: obj.pose() * obj.com,
        table_z: scene.table.as_ref().map(|t| t.height),
        others: &others,
    };
    let planned: Vec<LinkId> = plan.finger_normals.iter().map(|p| p.link).collect();
    Some(judge.judge(&plan.trajectory, &world, &planned))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::{demo_setup, record, training_object};
    use gazegrasp_core::grasp::GraspType;
    use gazegrasp_core::hand::Waypoint;
    use parry3d::shape::Ball;

    fn demo_trajectory(t: GraspType) -> Trajectory {
        let rec = record(t).unwrap();
        let s = demo_setup(t);
        Trajectory::reach_to_grasp(
            &Waypoint {
                world_from_hand: s.world_from_hand,
                config: rec.header.grasp,
            },
            &s.pre_grasp,
            &(s.world_from_hand.rotation * s.approach),
            0.1,
            8,
            4,
        )
        .unwrap()
    }

    /// The index finger closing from open along J2 = J3 (to 1 rad each)
    /// against a small block placed inside one of its links (0 proximal, 2
    /// distal) as that link is half way: which config each closure reaches,
    /// and which of the finger's links then touch the block.
    fn close_on_block(link: usize, wrap: bool) -> ([f32; 3], [bool; 3]) {
        let judge = Judge::new(JudgeConfig {
            wrap,
            ..JudgeConfig::default()
        });
        let pose = Pose::identity();
        let open = HandConfig::OPEN;
        let mut target = HandConfig::OPEN;
        target.q[Finger::Index.index()] = [0.0, 1.0, 1.0];
        let mid = HandConfig::lerp(&open, &target, 0.5);
        let b = judge.hand.finger_boxes(&pose, &mid, Finger::Index)[link];
        // Towards the link's tip end, clear of the open finger.
        let (mut iso, _) = obb_iso(&b);
        iso.translation.vector += b.axes * Vec3::new(0.0, 0.4 * b.half.y, 0.0);
        let block = Cuboid::new(Vec3::repeat(0.003));
        let world = JudgeWorld {
            object: &block,
            world_from_object: iso,
            mass: 0.1,
            com: Point3::from(b.center),
            table_z: None,
            others: &[],
        };
        let fin = judge.close(&world, &pose, &open, &target);
        let mut at = open;
        at.q[Finger::Index.index()] = fin.q[Finger::Index.index()];
        let touch = judge
            .hand
            .finger_boxes(&pose, &at, Finger::Index)
            .map(|bx| {
                let (i, c) = obb_iso(&bx);
                let grown = Cuboid::new(c.half_extents + Vec3::repeat(1e-4));
                query::intersection_test(&i, &grown, &world.world_from_object, world.object)
                    .unwrap_or(false)
            });
        (fin.q[Finger::Index.index()], touch)
    }

    #[test]
    fn wrapping_closes_the_middle_joint_on_only_when_the_proximal_link_alone_is_blocked() {
        // The block meets the proximal link first. Stopped at that touch, the
        // finger keeps J2 = J3 (its line); wrapped, J2 stays and J3 goes on,
        // to its limit here (the block is behind the curling middle and
        // distal links).
        let (stop, touch) = close_on_block(0, false);
        assert!(touch[0] && !touch[1] && !touch[2], "{touch:?}");
        assert!(stop[1] > 0.05 && stop[1] < 0.5, "{stop:?}");
        assert!((stop[1] - stop[2]).abs() < 1e-5, "{stop:?}");
        let (wrapped, wtouch) = close_on_block(0, true);
        assert_eq!(wrapped[0], stop[0]);
        assert_eq!(wrapped[1], stop[1]);
        assert_eq!(wrapped[2], JOINT_MAX[2], "{wrapped:?} against {stop:?}");
        assert!(wtouch[0], "{wtouch:?}");
        // Met first by the distal link, both closures stop there alike.
        let (stop, touch) = close_on_block(2, false);
        assert!(touch[2], "{touch:?}");
        assert_eq!(close_on_block(2, true).0, stop);
    }

    #[test]
    fn hand_built_force_closure_grasps_pass() {
        for t in GraspType::ALL {
            let obj = training_object(t);
            let j = Judge::default().judge(&demo_trajectory(t), &obj.world(), &[]);
            assert_eq!(j.verdict, Verdict::Success, "{t:?}: {}", j.reason);
            assert!(j.force_closure && j.epsilon > 0.0);
            assert!(j.max_force > 0.0 && j.max_force <= 10.0);
        }
    }

    #[test]
    fn collision_on_the_approach_is_reported_with_link_and_waypoint() {
        // The pinch trajectory against a box 8 cm thick instead of 3: the
        // thumb, coming down on the thumb side, lands on its top on the way.
        let mut obj = training_object(GraspType::Pinch);
        obj.shape = parry3d::shape::SharedShape::new(Cuboid::new(Vec3::new(0.04, 0.025, 0.04)));
        let traj = demo_trajectory(GraspType::Pinch);
        let j = Judge::default().judge(&traj, &obj.world(), &[]);
        match j.verdict {
            Verdict::Collision {
                link,
                waypoint,
                with,
            } => {
                assert_eq!(with, Obstacle::Object);
                assert!(waypoint > 0 && waypoint <= 8, "{waypoint}");
                let (finger, _) = link.finger_phalanx().unwrap();
                assert_eq!(
                    finger,
                    gazegrasp_core::hand::Finger::Thumb,
                    "{}",
                    link.name()
                );
                // The named link is in the box at that waypoint, and the hand
                // was clear of it at the waypoint before.
                let judge = Judge::default();
                let w = obj.world();
                let at = |i: usize| traj.sample(i as f32).unwrap();
                let s = at(waypoint);
                let b = judge.hand.collision_boxes(&s.world_from_hand, &s.config);
                let bi = LINK_BOXES.iter().position(|lb| lb.link == link).unwrap();
                assert!(judge.touches_object(&w, &b[bi]));
                let p = at(waypoint - 1);
                let before = judge.hand.collision_boxes(&p.world_from_hand, &p.config);
                assert!(!before.iter().any(|b| judge.touches_object(&w, b)));
            }
            other => panic!("expected a collision, got {other:?}: {}", j.reason),
        }
        // The same box lowered under the table plane: the table is hit.
        let mut low = training_object(GraspType::Pinch);
        low.world_from_object = Pose::translation(0.0, 0.0, -1.0);
        let mut t = demo_trajectory(GraspType::Pinch);
        let wps: Vec<Waypoint> = t
            .waypoints()
            .iter()
            .map(|w| Waypoint {
                world_from_hand: Pose::translation(0.0, 0.0, -0.2) * w.world_from_hand,
                config: w.config,
            })
            .collect();
        t = Trajectory::from_waypoints(&wps, t.closure_start(), t.approach()).unwrap();
        let j = Judge::default().judge(&t, &low.world(), &[]);
        assert!(
            matches!(
                j.verdict,
                Verdict::Collision {
                    with: Obstacle::Table,
                    ..
                }
            ),
            "{:?}",
            j.verdict
        );
    }

    /// Where the palm box's centre is at `s` along `traj`.
    fn palm_centre(judge: &Judge, traj: &Trajectory, s: f32) -> Vec3 {
        let palm = LINK_BOXES
            .iter()
            .position(|lb| lb.link == LinkId::PALM)
            .unwrap();
        let w = traj.sample(s).unwrap();
        judge.hand.collision_boxes(&w.world_from_hand, &w.config)[palm].center
    }

    #[test]
    fn another_object_on_the_approach_is_a_collision_and_blocks_a_closing_finger() {
        // A 2 cm cube where the palm passes early on the pinch's approach,
        // far above the grasped box: the palm hits it.
        let obj = training_object(GraspType::Pinch);
        let traj = demo_trajectory(GraspType::Pinch);
        let judge = Judge::default();
        let at = palm_centre(&judge, &traj, 1.0);
        let cube = Cuboid::new(Vec3::repeat(0.01));
        let others = [JudgeBody {
            name: "cube",
            shape: &cube,
            world_from_body: Pose::translation(at.x, at.y, at.z),
        }];
        let world = JudgeWorld {
            others: &others,
            ..obj.world()
        };
        let j = judge.judge(&traj, &world, &[]);
        match j.verdict {
            Verdict::Collision { with, waypoint, .. } => {
                assert_eq!(with, Obstacle::Other(0));
                assert!(waypoint <= 1, "{waypoint}");
                assert!(j.reason.contains("another object (cube)"), "{}", j.reason);
            }
            other => panic!(
                "expected a collision with the cube, got {other:?}: {}",
                j.reason
            ),
        }
        // Moved aside, the cube is nothing to the grasp.
        let aside = [JudgeBody {
            name: "cube",
            shape: &cube,
            world_from_body: Pose::translation(0.5, 0.5, 0.0),
        }];
        let clear = JudgeWorld {
            others: &aside,
            ..obj.world()
        };
        assert_eq!(judge.judge(&traj, &clear, &[]).verdict, Verdict::Success);

        // A closing finger stops on another object as on the grasped one.
        let pose = Pose::identity();
        let open = HandConfig::OPEN;
        let mut target = HandConfig::OPEN;
        target.q[Finger::Index.index()] = [0.0, 1.0, 1.0];
        let mid = HandConfig::lerp(&open, &target, 0.5);
        let b = judge.hand.finger_boxes(&pose, &mid, Finger::Index)[2];
        let (iso, _) = obb_iso(&b);
        let block = Cuboid::new(Vec3::repeat(0.003));
        let far = Ball::new(0.01);
        let blocked = [JudgeBody {
            name: "block",
            shape: &block,
            world_from_body: iso,
        }];
        let mut world = JudgeWorld {
            object: &far,
            world_from_object: Pose::translation(1.0, 1.0, 1.0),
            mass: 0.1,
            com: Point3::new(1.0, 1.0, 1.0),
            table_z: None,
            others: &[],
        };
        let free = judge.close(&world, &pose, &open, &target).q[Finger::Index.index()];
        world.others = &blocked;
        let stop = judge.close(&world, &pose, &open, &target).q[Finger::Index.index()];
        assert!(
            free[1] >= 1.0 - 1e-5,
            "nothing in the way: closes to or past q, {free:?}"
        );
        assert!(stop[1] < 0.5, "stopped by the block half way: {stop:?}");
    }

    #[test]
    fn in_a_scene_the_object_nearest_the_contacts_is_grasped_and_the_rest_are_obstacles() {
        use crate::mesh::cuboid;
        use crate::scene::SceneObject;
        use gazegrasp_core::grasp::{Candidate, Contact};
        let obj = training_object(GraspType::Pinch);
        let traj = demo_trajectory(GraspType::Pinch);
        let judge = Judge::default();
        let h = crate::demo::PINCH_BOX_HALF;
        let target =
            SceneObject::from_mesh("box", &cuboid(-h, h), obj.world_from_object, obj.mass).unwrap();
        let at = palm_centre(&judge, &traj, 1.0);
        let c = Vec3::repeat(0.01);
        let cube = |p: Vec3| {
            SceneObject::from_mesh(
                "cube",
                &cuboid(-c, c),
                Pose::translation(p.x, p.y, p.z),
                0.05,
            )
            .unwrap()
        };
        let last = traj.waypoints().last().unwrap();
        let plan = GraspPlan {
            candidate: Candidate {
                world_from_hand: last.world_from_hand,
                config: last.config,
                ..Candidate::ZERO
            },
            trajectory: traj.clone(),
            contacts: heapless::Vec::from_slice(&[Contact {
                weight: 1.0,
                p: obj.world_from_object.translation.vector,
                n: Vec3::z(),
                link: LinkId::PALM,
            }])
            .unwrap(),
            finger_normals: heapless::Vec::new(),
        };
        // The cube listed first, on the palm's way: the box is still the
        // object grasped, and the cube, object 0 of the others, is hit.
        let mut scene = Scene::new("two");
        scene.add(cube(at));
        scene.add(target.clone());
        assert_eq!(nearest_object(&scene, &plan.contacts[0].p), Some(1));
        let j = judge_in_scene(&judge, &scene, &plan).unwrap();
        assert!(
            matches!(
                j.verdict,
                Verdict::Collision {
                    with: Obstacle::Other(0),
                    ..
                }
            ),
            "{:?}: {}",
            j.verdict,
            j.reason
        );
        assert!(j.reason.contains("another object (cube)"), "{}", j.reason);
        // Aside, the cube changes nothing: the same judgement as the box's
        // alone.
        let mut aside = Scene::new("aside");
        aside.add(target.clone());
        aside.add(cube(Vec3::new(0.4, 0.4, 0.01)));
        let alone = judge.judge(&traj, &obj.world(), &[]);
        let j = judge_in_scene(&judge, &aside, &plan).unwrap();
        assert_eq!(j.verdict, Verdict::Success, "{}", j.reason);
        assert_eq!(j.verdict, alone.verdict);
        assert_eq!(
            Judge::contact_links(&j.contacts),
            Judge::contact_links(&alone.contacts)
        );
        assert!(judge_in_scene(&judge, &Scene::new("empty"), &plan).is_none());
        // Nearest by surface, not by box centre: a point on a wide slab's
        // top near its edge is the slab's, though a small cube's centre
        // beside it is nearer than the slab's.
        let mut two = Scene::new("slab");
        let slab = Vec3::new(0.1, 0.1, 0.01);
        two.add(
            SceneObject::from_mesh(
                "slab",
                &cuboid(-slab, slab),
                Pose::translation(0.0, 0.0, 0.01),
                0.5,
            )
            .unwrap(),
        );
        two.add(cube(Vec3::new(0.13, 0.0, 0.01)));
        assert_eq!(nearest_object(&two, &Vec3::new(0.09, 0.0, 0.02)), Some(0));
        assert_eq!(nearest_object(&two, &Vec3::new(0.13, 0.0, 0.025)), Some(1));
    }

    fn sphere_world(ball: &Ball) -> JudgeWorld<'_> {
        JudgeWorld {
            object: ball,
            world_from_object: Pose::translation(0.0, 0.0, 0.1),
            mass: 0.2,
            com: Point3::new(0.0, 0.0, 0.1),
            table_z: None,
            others: &[],
        }
    }

    #[test]
    fn two_finger_sphere_grasps_need_antipodal_contacts() {
        let ball = Ball::new(0.04);
        let w = sphere_world(&ball);
        let c = Vec3::new(0.0, 0.0, 0.1);
        let contact = |link: u8, dir: Vec3| JudgeContact {
            link: LinkId(link),
            point: c + dir * 0.04,
            normal: -dir,
        };
        let judge = Judge::default();
        let anti = [contact(3, Vec3::x()), contact(6, -Vec3::x())];
        let q = judge.quality(&w, &anti);
        assert!(q.lifts, "{}", q.failed);
        assert!(
            !q.force_closure,
            "two point contacts never resist torsion about their axis"
        );
        for deg in [150.0f32, 120.0, 90.0] {
            let a = deg.to_radians();
            let non = [
                contact(3, Vec3::x()),
                contact(6, Vec3::new(a.cos(), a.sin(), 0.0)),
            ];
            assert!(!judge.quality(&w, &non).lifts, "{deg} deg apart lifts");
        }
        // Antipodal but too weak: a 5 kg ball needs more than 10 N per finger.
        let heavy = JudgeWorld {
            mass: 5.0,
            ..sphere_world(&ball)
        };
        assert!(!judge.quality(&heavy, &anti).lifts);
    }

    #[test]
    fn a_corner_touching_a_face_pushes_along_the_face_normal() {
        // A tilted hand over a slab whose top is raised to the lowest corner
        // of all the hand's boxes: that corner alone touches, and it pushes
        // straight down, whichever of its three box faces the samples are on.
        let judge = Judge::default();
        let rot = nalgebra::UnitQuaternion::from_euler_angles(0.4, -0.3, 0.7);
        let pose = Pose::from_parts(Point3::new(0.0, 0.0, 0.3).into(), rot);
        let cfg = HandConfig::new([[0.1, 0.4, 0.3]; 5]);
        let boxes = judge.hand.collision_boxes(&pose, &cfg);
        let low = boxes
            .iter()
            .flat_map(|b| b.corners())
            .min_by(|a, b| a.z.total_cmp(&b.z))
            .unwrap();
        let slab = Cuboid::new(Vec3::new(0.5, 0.5, 0.05));
        let world = JudgeWorld {
            object: &slab,
            world_from_object: Pose::translation(low.x, low.y, low.z - 0.05),
            mass: 0.1,
            com: Point3::new(low.x, low.y, low.z - 0.05),
            table_z: None,
            others: &[],
        };
        let cs = judge.contacts(&world, &pose, &cfg);
        assert!(!cs.is_empty(), "the lowest corner touches");
        for c in &cs {
            assert!(
                (c.point - low).norm() < 2e-3,
                "{:?} is not the corner",
                c.point
            );
            assert!(
                c.normal.dot(&-Vec3::z()) > 0.999,
                "{}: pushes along {:?}",
                c.link.name(),
                c.normal
            );
        }
    }

    #[test]
    fn force_closure_lp_matches_known_cases() {
        // The 12 signed unit wrenches positively span R^6; without one of them
        // they do not.
        let mut ws: Vec<[f64; 6]> = Vec::new();
        for k in 0..6 {
            for s in [-1.0, 1.0] {
                let mut w = [0.0; 6];
                w[k] = s;
                ws.push(w);
            }
        }
        assert!(force_closure(&ws));
        // ε of the cross-polytope is 1/√6; the estimate is an upper bound.
        let e = epsilon_estimate(&ws);
        assert!(e >= 1.0 / 6f32.sqrt() - 1e-4 && e < 0.55, "{e}");
        ws.pop();
        assert!(!force_closure(&ws));
    }
}
