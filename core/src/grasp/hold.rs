//! Whether a grasp's contacts, as Γ shows them, could hold the object up: the
//! lift test of the judge (DOMAIN.md, "Grasp quality and the lift test"), on
//! the planner's own estimate instead of the true geometry. Ours, not
//! Kopicki's: his planner ranks by contact likelihood alone.
//!
//! The fingers are first closed on Γ from the pre-grasp
//! ([`Planner::close_fingers`]), as the closure on the object would close
//! them. Each involved link whose pad is then within the touch distance of Γ
//! contributes
//! up to [`CONTACTS_PER_LINK`] point contacts — the cloud point nearest its pad
//! and the one farthest from that, so that a pad lying on a surface resists
//! torsion as a patch does — at the cloud points, pushing along the surface
//! normal on the pad's side, in friction cones of [`EDGES`] edges (inscribed:
//! a little stricter than a circular cone). The contacts must cancel the
//! weight, acting down through Γ's centroid (the centre-of-mass estimate),
//! with no link pushing harder than the hand can. That is a linear
//! feasibility problem, solved by phase one of the simplex method on a small
//! dense tableau (Bland's rule: no cycling), in `f32` on the stack (≈ 13 KB).

use super::model::GraspModel;
use super::planner::{Candidate, Planner, PlannerWorkspace};
use crate::hand::LINKS;
use crate::math::{Aabb, Vec3, is_finite3};
use crate::surface::{SurfacePoint, any_perpendicular};

/// The masses [`Planner::hold_capacity`] tells apart, kg: roughly
/// logarithmic, from 50 g (the lightest test objects weigh 20–40 g) to well
/// past the heaviest (0.55 kg, 0.83 kg with the judge's lift margin).
pub const HOLD_LADDER: [f32; 11] = [0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.3, 1.7, 2.2];

/// Gravity, m/s².
const GRAVITY: f32 = 9.81;

/// Point contacts taken per touching link.
pub const CONTACTS_PER_LINK: usize = 2;

/// Edges of each linearised friction cone.
pub const EDGES: usize = 4;

/// Friction coefficient of the test (DOMAIN.md's usual 0.5, the judge's).
pub const MU: f32 = 0.5;

/// Largest normal force per link, N (the DLR/HIT II fingertip's ≈ 10 N).
pub const MAX_LINK_FORCE: f32 = 10.0;

/// A cloud point counts as a contact of a pad only if the pad faces it: the
/// least cosine between the pad's normal and the push into the surface
/// (60°: a distal pad of the demonstrated pinch meets its box face at 52°,
/// and the judge takes any link on the surface as a contact).
const MIN_FACING: f32 = 0.5;

/// How far behind its pad's plane a point may lie and still be a contact, m.
const BEHIND: f32 = 0.002;

/// Two contacts of one pad closer than this are one, m.
const MIN_SPREAD: f32 = 0.002;

const MAX_CONTACTS: usize = LINKS * CONTACTS_PER_LINK;
const MAX_VARS: usize = MAX_CONTACTS * EDGES;
const ROWS: usize = 6 + LINKS;
const COLS: usize = MAX_VARS + LINKS + 6 + 1;
/// Simplex iterations before giving up (counted as not holding).
const MAX_PIVOTS: usize = 400;

/// The object as the test sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoldTarget {
    /// Where the weight acts (Γ's centroid).
    pub com: Vec3,
    /// Unit vector against gravity (the table's normal).
    pub up: Vec3,
    /// Torque scale: the object's radius about `com`, m.
    pub radius: f32,
    /// The weight to hold, N.
    pub weight: f32,
}

impl HoldTarget {
    /// The target for `cloud`: its centroid, its bounding box's farthest
    /// corner from it as the radius, and `mass` kg under gravity against
    /// `up`. `None` for an empty cloud or non-finite input.
    pub fn of_cloud(cloud: &[SurfacePoint], up: Vec3, mass: f32) -> Option<HoldTarget> {
        let mut b = Aabb::EMPTY;
        for p in cloud.iter().filter(|p| is_finite3(&p.p)) {
            b.extend(&p.p);
        }
        let len = up.norm();
        if b.is_empty() || !(len > 1e-6) || !len.is_finite() || !(mass > 0.0) || !mass.is_finite() {
            return None;
        }
        let com = super::planner::centroid(cloud);
        let mut radius: f32 = 0.0;
        for i in 0..8 {
            let c = Vec3::new(
                if i & 1 == 0 { b.min.x } else { b.max.x },
                if i & 2 == 0 { b.min.y } else { b.max.y },
                if i & 4 == 0 { b.min.z } else { b.max.z },
            );
            radius = radius.max((c - com).norm());
        }
        Some(HoldTarget {
            com,
            up: up / len,
            radius: radius.max(0.01),
            weight: mass * GRAVITY,
        })
    }
}

/// One point contact: where, and the unit push into the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PointContact {
    p: Vec3,
    push: Vec3,
    slot: u8,
    /// The link the contact is on.
    link: u8,
}

impl Planner {
    /// Whether the candidate's contacts on Γ could hold `target` (see the
    /// module doc). Needs [`Planner::prepare`] to have indexed `cloud` in
    /// `ws`.
    pub fn holds<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        cand: &Candidate,
        target: &HoldTarget,
    ) -> bool {
        let (contacts, links) = self.hold_contacts(model, ws, cloud, cand);
        !contacts.is_empty() && lift_feasible(&contacts, links, target)
    }

    /// The largest mass of [`HOLD_LADDER`] the candidate's contacts on Γ
    /// could hold (the weight through `target.com`; `target.weight` is not
    /// used), kg; 0 when they cannot hold its first rung. Holding is
    /// monotone in the weight (a force that holds a weight, scaled down,
    /// holds a lighter one within the same limits), so a bisection over the
    /// rungs finds it with four feasibility tests.
    pub fn hold_capacity<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        cand: &Candidate,
        target: &HoldTarget,
    ) -> f32 {
        let (contacts, links) = self.hold_contacts(model, ws, cloud, cand);
        if contacts.is_empty() {
            return 0.0;
        }
        let holds = |mass: f32| {
            lift_feasible(
                &contacts,
                links,
                &HoldTarget {
                    weight: mass * GRAVITY,
                    ..*target
                },
            )
        };
        // Rungs [0, lo) hold, [hi, len) do not.
        let (mut lo, mut hi) = (0, HOLD_LADDER.len());
        while lo < hi {
            let mid = (lo + hi) / 2;
            if holds(HOLD_LADDER[mid]) {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo.checked_sub(1).map_or(0.0, |i| HOLD_LADDER[i])
    }

    /// The links the hold test takes contacts on for `cand`: `mask[l]` is
    /// true for each involved link whose pad, after the closure on Γ, faces
    /// a cloud point within the touch distance (see the module doc). Beside
    /// the links touching after the judge's closure on the true geometry,
    /// this tells how well Γ predicts the contacts a grasp will make.
    pub fn hold_links<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        cand: &Candidate,
    ) -> [bool; LINKS] {
        let mut mask = [false; LINKS];
        for c in self.hold_contacts(model, ws, cloud, cand).0.iter() {
            if let Some(m) = mask.get_mut(c.link as usize) {
                *m = true;
            }
        }
        mask
    }

    /// The hold test's point contacts of a candidate, and the number of
    /// links they belong to.
    fn hold_contacts<const K: usize, const C: usize>(
        &self,
        model: &GraspModel<K, C>,
        ws: &PlannerWorkspace<'_>,
        cloud: &[SurfacePoint],
        cand: &Candidate,
    ) -> (heapless::Vec<PointContact, MAX_CONTACTS>, usize) {
        // Where the closure would put the fingers: closed on Γ from the
        // pre-grasp, not where the plan left them.
        let open = super::planner::pre_grasp_for(&model.pre_grasp, &cand.config);
        let closed =
            self.close_fingers(model, ws, cloud, &cand.world_from_hand, &open, &cand.config);
        let pads = self.hand.pads(&cand.world_from_hand, &closed);
        let r = self.cfg.hold_touch;
        let mut contacts: heapless::Vec<PointContact, MAX_CONTACTS> = heapless::Vec::new();
        let mut slots = 0u8;
        for (l, pad) in pads.iter().enumerate() {
            if !model.involved[l] {
                continue;
            }
            let c = pad.point;
            let d = Vec3::new(r, r, r);
            let query = Aabb {
                min: c - d,
                max: c + d,
            };
            // The push into the surface at a cloud point, if the pad faces it.
            let push_at = |s: &SurfacePoint| -> Option<Vec3> {
                if !is_finite3(&s.p) || !is_finite3(&s.n) || (s.p - c).norm_squared() > r * r {
                    return None;
                }
                // Only points in front of the pad (not beside or behind the
                // link: the closure moves the pad forward onto them).
                if (s.p - c).dot(&pad.normal) < -BEHIND {
                    return None;
                }
                // The normal on the pad's side of the surface, reversed. The
                // side is the one the pad faces, not the one the pad's centre
                // lies on: after the closure a pad may sit a little inside
                // the surface.
                let out = if s.n.dot(&pad.normal) <= 0.0 {
                    s.n
                } else {
                    -s.n
                };
                let push = -out;
                (push.dot(&pad.normal) >= MIN_FACING).then_some(push)
            };
            let mut nearest: Option<(f32, usize)> = None;
            ws.cloud_grid().for_each_in(&query, |i| {
                if let Some(s) = cloud.get(i as usize)
                    && push_at(s).is_some()
                {
                    let d2 = (s.p - c).norm_squared();
                    if nearest.is_none_or(|(b, j)| d2 < b || (d2 == b && (i as usize) < j)) {
                        nearest = Some((d2, i as usize));
                    }
                }
            });
            let Some((_, first)) = nearest else {
                continue;
            };
            let mut far: Option<(f32, usize)> = None;
            let p0 = cloud[first].p;
            ws.cloud_grid().for_each_in(&query, |i| {
                if let Some(s) = cloud.get(i as usize)
                    && push_at(s).is_some()
                {
                    let d2 = (s.p - p0).norm_squared();
                    if d2 >= MIN_SPREAD * MIN_SPREAD
                        && far.is_none_or(|(b, j)| d2 > b || (d2 == b && (i as usize) < j))
                    {
                        far = Some((d2, i as usize));
                    }
                }
            });
            for i in [Some(first), far.map(|f| f.1)].into_iter().flatten() {
                let s = &cloud[i];
                if let Some(push) = push_at(s) {
                    let _ = contacts.push(PointContact {
                        p: s.p,
                        push,
                        slot: slots,
                        link: l as u8,
                    });
                }
            }
            slots += 1;
        }
        (contacts, slots as usize)
    }
}

/// Phase one of the simplex method: is there λ ≥ 0 with Σ λ_j w_j = the
/// wrench that cancels the weight, and Σ λ over each link's edges ≤
/// [`MAX_LINK_FORCE`] (the normal force, each edge having normal component 1)?
fn lift_feasible(contacts: &[PointContact], links: usize, t: &HoldTarget) -> bool {
    let n = contacts.len().min(MAX_CONTACTS) * EDGES;
    let links = links.min(LINKS);
    let m = 6 + links;
    let (slack0, art0) = (n, n + links);
    let rhs = COLS - 1;
    let mut tab = [[0.0f32; COLS]; ROWS];
    let mut basis = [0usize; ROWS];
    // The contacts' wrench must be [weight · up; 0].
    let want = t.up * t.weight;
    let b = [want.x, want.y, want.z, 0.0, 0.0, 0.0];
    let inv_r = 1.0 / t.radius;
    for (ci, c) in contacts.iter().take(MAX_CONTACTS).enumerate() {
        let t1 = any_perpendicular(&c.push);
        let t2 = c.push.cross(&t1);
        for e in 0..EDGES {
            let a = core::f32::consts::TAU * e as f32 / EDGES as f32;
            let f = c.push + (t1 * libm::cosf(a) + t2 * libm::sinf(a)) * MU;
            let tau = (c.p - t.com).cross(&f) * inv_r;
            let j = ci * EDGES + e;
            let w = [f.x, f.y, f.z, tau.x, tau.y, tau.z];
            for r in 0..6 {
                tab[r][j] = w[r];
            }
            if let Some(row) = tab.get_mut(6 + c.slot as usize) {
                row[j] = 1.0;
            }
        }
    }
    for r in 0..6 {
        if b[r] < 0.0 {
            for v in tab[r][..n].iter_mut() {
                *v = -*v;
            }
        }
        tab[r][rhs] = b[r].abs();
        tab[r][art0 + r] = 1.0;
        basis[r] = art0 + r;
    }
    for k in 0..links {
        tab[6 + k][slack0 + k] = 1.0;
        tab[6 + k][rhs] = MAX_LINK_FORCE;
        basis[6 + k] = slack0 + k;
    }
    // Reduced costs of min Σ artificials, and minus its value.
    let mut obj = [0.0f32; COLS];
    for row in &tab[..6] {
        for j in 0..art0 {
            obj[j] -= row[j];
        }
        obj[rhs] -= row[rhs];
    }
    let cols = art0 + 6;
    let scale = 1.0 + t.weight;
    let eps = 1e-6 * scale;
    for _ in 0..MAX_PIVOTS {
        // Bland: the first improving column, the first row of the least ratio.
        let Some(pc) = (0..cols).find(|&j| obj[j] < -1e-6) else {
            break;
        };
        let mut pr: Option<(f32, usize)> = None;
        for i in 0..m {
            let a = tab[i][pc];
            if a > 1e-7 {
                let ratio = tab[i][rhs] / a;
                let better = match pr {
                    None => true,
                    Some((best, bi)) => {
                        ratio < best - 1e-9 || (ratio <= best + 1e-9 && basis[i] < basis[bi])
                    }
                };
                if better {
                    pr = Some((ratio, i));
                }
            }
        }
        let Some((_, pr)) = pr else {
            // Unbounded below cannot happen (the objective is ≥ 0).
            break;
        };
        let piv = tab[pr][pc];
        for v in tab[pr][..cols].iter_mut() {
            *v /= piv;
        }
        tab[pr][rhs] /= piv;
        let prow = tab[pr];
        for (i, row) in tab[..m].iter_mut().enumerate() {
            let f = row[pc];
            if i != pr && f != 0.0 {
                for j in 0..cols {
                    row[j] -= f * prow[j];
                }
                row[rhs] -= f * prow[rhs];
            }
        }
        let f = obj[pc];
        for j in 0..cols {
            obj[j] -= f * prow[j];
        }
        obj[rhs] -= f * prow[rhs];
        basis[pr] = pc;
    }
    -obj[rhs] <= 1e-4 * scale + eps
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target(up: Vec3, weight: f32) -> HoldTarget {
        HoldTarget {
            com: Vec3::zeros(),
            up,
            radius: 0.05,
            weight,
        }
    }

    fn pc(p: Vec3, push: Vec3, slot: u8) -> PointContact {
        PointContact {
            p,
            push: push.normalize(),
            slot,
            link: slot,
        }
    }

    #[test]
    fn an_antipodal_pair_of_pads_holds_a_light_object_and_not_a_heavy_one() {
        // Two pads squeezing along x, each a pair of points 10 mm apart
        // (torsion about x), at the height of the centre of mass.
        let c = [
            pc(Vec3::new(-0.03, 0.0, 0.005), Vec3::x(), 0),
            pc(Vec3::new(-0.03, 0.0, -0.005), Vec3::x(), 0),
            pc(Vec3::new(0.03, 0.0, 0.005), -Vec3::x(), 1),
            pc(Vec3::new(0.03, 0.0, -0.005), -Vec3::x(), 1),
        ];
        // Friction carries the weight: up to 2 links × 10 N × μ · cos 45°
        // (the inscribed pyramid's worst direction is along an edge here:
        // the edges include ±z, so 2 × 10 × 0.5 = 10 N).
        assert!(lift_feasible(&c, 2, &target(Vec3::z(), 3.0)));
        assert!(lift_feasible(&c, 2, &target(Vec3::z(), 9.5)));
        assert!(!lift_feasible(&c, 2, &target(Vec3::z(), 10.5)));
    }

    #[test]
    fn single_points_in_line_cannot_resist_the_torque_of_an_offset_weight() {
        // One point per pad, on the x axis; the centre of mass 40 mm off it
        // along y: the weight's torque about x has nothing to push against.
        let c = [
            pc(Vec3::new(-0.03, 0.04, 0.0), Vec3::x(), 0),
            pc(Vec3::new(0.03, 0.04, 0.0), -Vec3::x(), 1),
        ];
        assert!(!lift_feasible(&c, 2, &target(Vec3::z(), 1.0)));
        // Through the centre of mass, the same pair holds it.
        let c = [
            pc(Vec3::new(-0.03, 0.0, 0.0), Vec3::x(), 0),
            pc(Vec3::new(0.03, 0.0, 0.0), -Vec3::x(), 1),
        ];
        assert!(lift_feasible(&c, 2, &target(Vec3::z(), 1.0)));
    }

    #[test]
    fn one_sided_pushes_hold_nothing_and_a_palm_under_the_object_holds_it() {
        // Both pads push the same way: no balance.
        let c = [
            pc(Vec3::new(-0.03, 0.0, 0.0), Vec3::x(), 0),
            pc(Vec3::new(0.0, 0.0, 0.0), Vec3::x(), 1),
        ];
        assert!(!lift_feasible(&c, 2, &target(Vec3::z(), 1.0)));
        // A pad under the centre of mass pushing up carries up to 10 N.
        let c = [
            pc(Vec3::new(0.0, 0.01, -0.02), Vec3::z(), 0),
            pc(Vec3::new(0.0, -0.01, -0.02), Vec3::z(), 0),
        ];
        assert!(lift_feasible(&c, 1, &target(Vec3::z(), 9.0)));
        assert!(!lift_feasible(&c, 1, &target(Vec3::z(), 11.0)));
        // Upside down, the same pad cannot pull.
        assert!(!lift_feasible(&c, 1, &target(-Vec3::z(), 1.0)));
    }

    #[test]
    fn the_target_of_a_cloud_is_its_centroid_and_extent() {
        let pts = [
            SurfacePoint::flat(Vec3::new(0.0, 0.0, 0.0), Vec3::z()),
            SurfacePoint::flat(Vec3::new(0.1, 0.0, 0.0), Vec3::z()),
        ];
        let t = HoldTarget::of_cloud(&pts, Vec3::new(0.0, 0.0, 2.0), 0.5).unwrap();
        assert!((t.com - Vec3::new(0.05, 0.0, 0.0)).norm() < 1e-6);
        assert!((t.up - Vec3::z()).norm() < 1e-6);
        assert!((t.radius - 0.05).abs() < 1e-6);
        assert!((t.weight - 4.905).abs() < 1e-4);
        assert!(HoldTarget::of_cloud(&[], Vec3::z(), 0.5).is_none());
        assert!(HoldTarget::of_cloud(&pts, Vec3::zeros(), 0.5).is_none());
        assert!(HoldTarget::of_cloud(&pts, Vec3::z(), 0.0).is_none());
    }
}
