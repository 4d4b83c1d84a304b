//! Planner tests on the committed demonstrations and analytic clouds.
extern crate std;
use std::vec;
use std::vec::Vec;

use super::*;
use crate::hand::{Finger, LINKS};
use crate::math::{Pose, Rot3, Vec3};
use crate::rng::Prng;
use crate::surface::SurfacePoint;
use query::NEGLIGIBLE_EXPONENT;

pub(crate) const PINCH: &[u8] = include_bytes!("../../../sim/demos/pinch.ggd");
pub(crate) const POWER: &[u8] = include_bytes!("../../../sim/demos/power.ggd");

pub(crate) struct Buffers {
    cloud: Vec<(u32, u32)>,
    qk: Vec<QueryKernel>,
    qe: Vec<(u32, u32)>,
    stage1: Vec<Candidate>,
    occupancy: Vec<u32>,
}

impl Buffers {
    pub(crate) fn new(points: usize, per_link: usize, stage1: usize) -> Buffers {
        Buffers {
            cloud: vec![(0, 0); points],
            qk: vec![QueryKernel::ZERO; per_link * LINKS],
            qe: vec![(0, 0); per_link * LINKS],
            stage1: vec![Candidate::ZERO; stage1],
            occupancy: vec![0; super::OCCUPANCY_WORDS],
        }
    }
    pub(crate) fn ws(&mut self) -> PlannerWorkspace<'_> {
        PlannerWorkspace::new(
            &mut self.cloud,
            &mut self.qk,
            &mut self.qe,
            &mut self.stage1,
            &mut self.occupancy,
        )
    }
}

fn learn(bytes: &[u8]) -> (GraspModel, Vec<SurfacePoint>, Pose) {
    let d = Demonstration::parse(bytes).unwrap();
    let m: GraspModel = GraspModel::learn(&d, &LearnConfig::default()).unwrap();
    (m, d.points().collect(), d.header.world_from_hand)
}

fn plan(
    m: &GraspModel,
    cloud: &[SurfacePoint],
    seed: u64,
    n: usize,
) -> (Vec<Candidate>, PlanStats) {
    let mut b = Buffers::new(cloud.len(), 4096, 10 * n);
    let mut ws = b.ws();
    let mut out = vec![Candidate::ZERO; n];
    let planner = Planner::new(PlannerConfig {
        table: Some(Plane {
            normal: Vec3::z(),
            offset: 0.0,
        }),
        ..PlannerConfig::default()
    });
    let stats = planner
        .plan(m, cloud, &mut ws, &mut out, &mut Prng::new(seed))
        .unwrap();
    out.truncate(stats.candidates);
    (out, stats)
}

/// Three independent N(0, σ²) draws, x then y then z.
fn gaussian3(rng: &mut Prng, sigma: f32) -> Vec3 {
    let x = rng.gaussian(0.0, sigma);
    let y = rng.gaussian(0.0, sigma);
    let z = rng.gaussian(0.0, sigma);
    Vec3::new(x, y, z)
}

/// Position (m) and angle (rad) between two hand poses.
fn pose_error(a: &Pose, b: &Pose) -> (f32, f32) {
    let d = (a.translation.vector - b.translation.vector).norm();
    let r = a.rotation.angle_to(&b.rotation);
    (d, r)
}

#[test]
fn demonstrations_learn_expected_links() {
    let (pinch, _, _) = learn(PINCH);
    let links: Vec<&str> = pinch.involved_links().map(|l| l.name()).collect();
    for want in ["thumb.distal", "index.distal", "middle.distal"] {
        assert!(links.contains(&want), "{links:?}");
    }
    assert!(!links.contains(&"little.distal"));
    let (power, _, _) = learn(POWER);
    assert!(power.involved_links().count() >= 5);
    // Contact kernels reproduce the demonstrated link poses: the point frame
    // composed with the relative pose gives back the link.
    let d = Demonstration::parse(PINCH).unwrap();
    let hand = crate::hand::HandModel::default();
    let links = hand.link_poses_world(&d.header.world_from_hand, &d.header.grasp);
    let l = crate::hand::LinkId(3);
    let k = pinch.contacts[l.index()].kernels[0];
    let pt = d.points().find(|p| {
        (point_frame(p) * k.point_from_link)
            .translation
            .vector
            .metric_distance(&links[3].translation.vector)
            < 1e-5
    });
    assert!(pt.is_some());
}

#[test]
fn top_pinch_grasp_reproduces_the_demonstration() {
    let (m, cloud, demo) = learn(PINCH);
    let (c, stats) = plan(&m, &cloud, 1, 300);
    assert!(stats.candidates > 50, "{stats:?}");
    // The box is symmetric under a half turn about its vertical axis.
    let flip = Pose::from_parts(
        Vec3::zeros().into(),
        Rot3::from_axis_angle(&Vec3::z_axis(), core::f32::consts::PI),
    );
    let top = c[0].world_from_hand;
    let (d0, r0) = pose_error(&top, &demo);
    let (d1, r1) = pose_error(&top, &(flip * demo));
    let (d, r) = if d0 + r0 * 0.05 < d1 + r1 * 0.05 {
        (d0, r0)
    } else {
        (d1, r1)
    };
    std::println!(
        "pinch top score {} err {d} m {} deg; stats {stats:?}",
        c[0].score,
        r.to_degrees()
    );
    assert!(
        d < 0.01 && r < 15f32.to_radians(),
        "{d} m {} deg",
        r.to_degrees()
    );
}

#[test]
fn same_seed_same_ranking() {
    let (m, cloud, _) = learn(PINCH);
    let (a, _) = plan(&m, &cloud, 7, 60);
    let (b, _) = plan(&m, &cloud, 7, 60);
    assert_eq!(a, b);
    let (c, _) = plan(&m, &cloud, 8, 60);
    assert_ne!(a, c);
}

#[test]
fn a_plan_takes_exactly_one_draw_from_its_rng() {
    // The backend keeps the stream of a grasp type it does not plan by
    // taking that one draw itself (`ActiveConfig::every_grasp_type`).
    let (m, cloud, _) = learn(PINCH);
    for pts in [&cloud[..], &[][..], &cloud[..40]] {
        let mut b = Buffers::new(cloud.len(), 4096, 200);
        let mut ws = b.ws();
        let mut out = vec![Candidate::ZERO; 20];
        let mut rng = Prng::new(5);
        let mut expect = rng.clone();
        let _ = expect.next_u64();
        Planner::new(PlannerConfig::default())
            .plan(&m, pts, &mut ws, &mut out, &mut rng)
            .unwrap();
        assert_eq!(rng, expect, "{} points", pts.len());
    }
}

#[test]
fn empty_cloud_is_no_grasp() {
    let (m, _, _) = learn(PINCH);
    let (c, stats) = plan(&m, &[], 1, 10);
    assert!(c.is_empty());
    assert_eq!(stats.candidates, 0);
}

#[test]
#[ignore]
fn diagnose_demo_pose() {
    let (m, cloud, demo) = learn(PINCH);
    let d = Demonstration::parse(PINCH).unwrap();
    let mut b = Buffers::new(cloud.len(), 4096, 10);
    let mut ws = b.ws();
    let planner = Planner::new(PlannerConfig {
        table: Some(Plane {
            normal: Vec3::z(),
            offset: 0.0,
        }),
        ..PlannerConfig::default()
    });
    planner.prepare(&m, &cloud, &mut ws, 1).unwrap();
    std::println!(
        "demo eval {:?}",
        planner.evaluate(&m, &cloud, &ws, &demo, &d.header.grasp)
    );
    for l in m.involved_links() {
        std::println!(
            "  {} lnQ {} kernels {} model kernels {}",
            l.name(),
            planner.link_log_density::<96, 24>(&ws, &demo, &d.header.grasp, l),
            ws.query(l).unwrap().len(),
            m.contacts[l.index()].kernels.len()
        );
    }
    let (c, stats) = plan(&m, &cloud, 1, 300);
    std::println!("{stats:?}");
    for k in c.iter().take(5) {
        let (dd, r) = pose_error(&k.world_from_hand, &demo);
        std::println!(
            "score {} contact {} cfg {} pen {} app {} touch {} err {dd} {}",
            k.score,
            k.contact,
            k.config_ll,
            k.penetrations,
            k.approach_hits,
            k.touching,
            r.to_degrees()
        );
    }
}

/// Re-encodes the pinch demo with its header and points changed by `edit`.
fn edited_pinch(edit: impl Fn(&mut DemoHeader, &mut Vec<SurfacePoint>)) -> Vec<u8> {
    let d = Demonstration::parse(PINCH).unwrap();
    let mut h = d.header.clone();
    let mut pts: Vec<SurfacePoint> = d.points().collect();
    edit(&mut h, &mut pts);
    let mut out = vec![0u8; PINCH.len() + 1024];
    let n = demo::encode(&h, &pts, &mut out).unwrap();
    out.truncate(n);
    out
}

fn model_is_finite(m: &GraspModel) -> bool {
    let unit = |p: &Pose| (p.rotation.coords.norm() - 1.0).abs() < 1e-3;
    m.contacts
        .iter()
        .flat_map(|c| c.kernels.iter())
        .all(|k| crate::math::pose_is_finite(&k.point_from_link) && unit(&k.point_from_link))
        && crate::math::is_finite3(&m.approach)
        && (m.approach.norm() - 1.0).abs() < 1e-4
}

#[test]
fn bad_principal_directions_do_not_poison_the_model() {
    // Found by fuzzing: a cloud point with a NaN or huge `d1` (which `learn`
    // did not check) gave contact kernels with NaN poses.
    for d1 in [
        Vec3::new(f32::NAN, 0.0, 0.0),
        Vec3::new(0.0, -1.7e38, -2.9e38),
        Vec3::new(f32::INFINITY, 1.0, 0.0),
    ] {
        let bytes = edited_pinch(|_, pts| pts.iter_mut().for_each(|p| p.d1 = d1));
        let d = Demonstration::parse(&bytes).unwrap();
        let m: GraspModel = GraspModel::learn(&d, &LearnConfig::default()).unwrap();
        assert!(model_is_finite(&m), "d1 = {d1:?}");
        // The frame falls back to a perpendicular of the normal.
        let f = point_frame(&d.points().next().unwrap());
        assert!(crate::math::pose_is_finite(&f), "d1 = {d1:?}");
    }
}

#[test]
fn huge_approach_normalises_and_bad_rotation_is_refused() {
    // Found by fuzzing: an approach of finite but huge components overflowed
    // its norm and came out as a zero vector.
    let bytes = edited_pinch(|h, _| h.approach = Vec3::new(0.0, 3e38, 0.0));
    let d = Demonstration::parse(&bytes).unwrap();
    let m: GraspModel = GraspModel::learn(&d, &LearnConfig::default()).unwrap();
    assert!((m.approach - Vec3::y()).norm() < 1e-6, "{:?}", m.approach);
    // A quaternion that is not unit is not a rotation.
    let bytes = edited_pinch(|h, _| {
        let q = h.world_from_hand.rotation.into_inner() * 0.7;
        h.world_from_hand.rotation = Rot3::new_unchecked(q);
    });
    let d = Demonstration::parse(&bytes).unwrap();
    assert_eq!(
        GraspModel::<96, 24>::learn(&d, &LearnConfig::default()).unwrap_err(),
        LearnError::NonFinite
    );
}

#[test]
fn query_density_matches_a_direct_sum_and_stays_under_its_bound() {
    let (m, cloud, _) = learn(PINCH);
    // 1003 slots per link: capacity 1000 kernels, the last block partial.
    let mut b = Buffers::new(cloud.len(), 1003, 10);
    let mut ws = b.ws();
    let planner = Planner::new(PlannerConfig {
        query_samples: 997,
        ..PlannerConfig::default()
    });
    planner.prepare(&m, &cloud, &mut ws, 5).unwrap();
    let cfg = planner.cfg.query;
    let r = 2.5 * cfg.sigma_pos;
    let inv2s2 = 1.0 / (2.0 * cfg.sigma_pos * cfg.sigma_pos);
    let mut checked = 0;
    for l in m.involved_links() {
        let d = ws.query(l).unwrap();
        assert!(d.len() > 900 && d.len() <= 997, "{}", d.len());
        let ks: Vec<_> = (0..d.len()).map(|i| d.kernel(i).unwrap()).collect();
        assert!(d.kernel(d.len()).is_none());
        let wsum: f64 = ks.iter().map(|k| k.weight as f64).sum();
        assert!((wsum - 1.0).abs() < 1e-4, "{wsum}");
        let mut rng = Prng::new(9);
        for _ in 0..400 {
            let k = ks[rng.below(ks.len() as u32) as usize];
            let pos = k.pos + gaussian3(&mut rng, 0.006);
            let rot = Rot3::from_scaled_axis(gaussian3(&mut rng, 0.3)) * k.rot;
            let pose = Pose::from_parts(pos.into(), rot);
            let got = d.density(&pose, &cfg) as f64;
            // The same terms, summed over every kernel.
            let q = rot.coords;
            let want: f64 = ks
                .iter()
                .map(|k| {
                    let (dx, dy, dz) = (k.pos.x - pos.x, k.pos.y - pos.y, k.pos.z - pos.z);
                    let d2 = dx * dx + dy * dy + dz * dz;
                    let c = k.rot.coords;
                    let dot = (q.x * c.x + q.y * c.y + q.z * c.z + q.w * c.w).abs();
                    let ex = cfg.kappa * (dot - 1.0) - d2 * inv2s2;
                    if d2 < r * r && ex > NEGLIGIBLE_EXPONENT {
                        k.weight as f64 * (ex as f64).exp()
                    } else {
                        0.0
                    }
                })
                .sum();
            assert!((got - want).abs() <= 1e-5 * want + 1e-12, "{got} {want}");
            assert!(got <= d.bound() as f64, "{got} > bound {}", d.bound());
            checked += (want > 0.0) as usize;
        }
        // Sampling follows the weights: the weight below the median x against
        // the fraction of draws there.
        let mut xs: Vec<f32> = ks.iter().map(|k| k.pos.x).collect();
        xs.sort_by(f32::total_cmp);
        let t = xs[xs.len() / 2];
        let w_below: f64 = ks
            .iter()
            .filter(|k| k.pos.x < t)
            .map(|k| k.weight as f64)
            .sum();
        let draws = 20_000;
        let below = (0..draws)
            .filter(|_| d.sample(&mut rng).unwrap().pos.x < t)
            .count();
        let f = below as f64 / draws as f64;
        assert!((f - w_below).abs() < 0.015, "{f} vs {w_below}");
    }
    assert!(checked > 1000, "{checked}");
}

#[test]
fn the_vector_path_gives_the_same_densities_bit_for_bit() {
    // Where the processor has AVX2, `density` takes the AVX2 build of the
    // lane loops; the baseline build must agree with it exactly, near the
    // kernels (every term inside the cut-offs) and anywhere in the box.
    let (m, cloud, _) = learn(POWER);
    let mut b = Buffers::new(cloud.len(), 4096, 10);
    let mut ws = b.ws();
    let planner = Planner::new(PlannerConfig::default());
    planner.prepare(&m, &cloud, &mut ws, 3).unwrap();
    let cfg = planner.cfg.query;
    let mut rng = Prng::new(21);
    let (mut compared, mut positive) = (0, 0);
    for l in m.involved_links() {
        let d = ws.query(l).unwrap();
        for i in 0..2000 {
            let pose = if i % 2 == 0 {
                let k = d.sample(&mut rng).unwrap();
                let dp = gaussian3(&mut rng, 0.005);
                let dr = Rot3::from_scaled_axis(gaussian3(&mut rng, 0.2));
                Pose::from_parts((k.pos + dp).into(), dr * k.rot)
            } else {
                let b = d.kernel(0).unwrap().pos;
                let p = b + Vec3::new(
                    rng.uniform(-0.1, 0.1),
                    rng.uniform(-0.1, 0.1),
                    rng.uniform(-0.1, 0.1),
                );
                let r = Rot3::from_scaled_axis(Vec3::new(
                    rng.uniform(-3.0, 3.0),
                    rng.uniform(-3.0, 3.0),
                    rng.uniform(-3.0, 3.0),
                ));
                Pose::from_parts(p.into(), r)
            };
            let wide = d.density(&pose, &cfg);
            let narrow = d.density_lanes(&pose, &cfg);
            assert_eq!(wide.to_bits(), narrow.to_bits(), "{wide} {narrow}");
            compared += 1;
            positive += (narrow > 0.0) as usize;
        }
    }
    assert!(compared >= 10_000, "{compared}");
    assert!(positive > compared / 3, "{positive} of {compared}");
}

/// Query kernels of `m`'s involved links on `cloud` whose link origin lies
/// inside `inner` (and all of them), with the back-of-surface test reaching
/// `back_reach`.
fn kernels_inside(
    m: &GraspModel,
    cloud: &[SurfacePoint],
    inner: &crate::math::Aabb,
    back_reach: f32,
) -> (usize, usize) {
    let mut b = Buffers::new(cloud.len(), 2048, 10);
    let mut ws = b.ws();
    let planner = Planner::new(PlannerConfig {
        query_samples: 2048,
        back_reach,
        ..PlannerConfig::default()
    });
    planner.prepare(m, cloud, &mut ws, 3).unwrap();
    let (mut inside, mut all) = (0, 0);
    for l in m.involved_links() {
        let d = ws.query(l).unwrap();
        for i in 0..d.len() {
            let p = d.kernel(i).unwrap().pos;
            all += 1;
            inside += inner.contains(&p) as usize;
        }
    }
    (inside, all)
}

#[test]
fn links_go_behind_a_surface_only_where_its_back_is_unseen() {
    let (m, _, _) = learn(PINCH);
    // Every side shorter than the test's 0.1 m reach.
    let half = Vec3::new(0.045, 0.03, 0.045);
    let c = Vec3::new(0.0, 0.0, 0.1);
    let margin = Vec3::new(0.004, 0.004, 0.004);
    let inner = crate::math::Aabb {
        min: c - half + margin,
        max: c + half - margin,
    };
    // A closed box, every face observed: links should not go inside it.
    let mut closed = Vec::new();
    synthetic::box_surface(c, half, 0.004, true, |p| closed.push(p));
    let (inside_kept, all) = kernels_inside(&m, &closed, &inner, 0.1);
    let (inside_assumed, _) = kernels_inside(&m, &closed, &inner, 0.0);
    assert!(all > 1000, "{all}");
    // Without the test, Kopicki's assumption puts a third of the kernels or
    // so on the backs of the faces, inside the box; with it, few remain
    // (points at a face's rim, whose ray runs along the next face).
    assert!(inside_assumed > all / 5, "{inside_assumed} of {all}");
    assert!(
        inside_kept * 8 < inside_assumed,
        "{inside_kept} vs {inside_assumed}"
    );
    // The same box seen from one side only (its +y face): the back of that
    // face is unseen, so links still go behind it.
    let front: Vec<SurfacePoint> = closed.iter().filter(|p| p.n.y > 0.5).copied().collect();
    let behind = crate::math::Aabb {
        min: c - half,
        max: Vec3::new(c.x + half.x, c.y + half.y - 0.004, c.z + half.z),
    };
    let (behind_kept, all) = kernels_inside(&m, &front, &behind, 0.1);
    assert!(behind_kept > all / 4, "{behind_kept} of {all}");
}

#[test]
fn penetrations_count_exactly_the_cloud_points_inside_the_shrunk_boxes() {
    // The collision expert's count against a brute-force count over every
    // cloud point and hand box, for hands pushed into the demonstration's
    // box at random (the boxes' world poses may round differently by an ulp,
    // hence the two margins either side).
    let (m, cloud, demo) = learn(POWER);
    let mut b = Buffers::new(cloud.len(), 1024, 10);
    let mut ws = b.ws();
    let planner = Planner::new(PlannerConfig::default());
    planner.prepare(&m, &cloud, &mut ws, 1).unwrap();
    let hand = crate::hand::HandModel::default();
    let margin = planner.cfg.collision_margin;
    let brute = |pose: &Pose, q: &crate::hand::HandConfig, margin: f32| {
        points_in(&cloud, &hand.collision_boxes(pose, q), margin)
    };
    let mut rng = Prng::new(4);
    let mut hits = 0;
    for _ in 0..60 {
        let dp = gaussian3(&mut rng, 0.02);
        let dr = Rot3::from_scaled_axis(gaussian3(&mut rng, 0.3));
        let pose = Pose::from_parts((demo.translation.vector + dp).into(), dr * demo.rotation);
        let q = m.config.at(rng.next_f32());
        let got = planner.evaluate(&m, &cloud, &ws, &pose, &q).3 as usize;
        let (lo, hi) = (
            brute(&pose, &q, margin + 1e-5),
            brute(&pose, &q, margin - 1e-5),
        );
        assert!(lo <= got && got <= hi, "{lo} <= {got} <= {hi}");
        hits += (got > 0) as usize;
    }
    assert!(hits > 10, "{hits}");
}

#[test]
fn a_finger_closed_into_the_cloud_settles_at_its_surface() {
    let (m, cloud, demo) = learn(PINCH);
    let d = Demonstration::parse(PINCH).unwrap();
    let mut b = Buffers::new(cloud.len(), 1024, 10);
    let mut ws = b.ws();
    let planner = Planner::new(PlannerConfig::default());
    planner.prepare(&m, &cloud, &mut ws, 1).unwrap();
    let hand = crate::hand::HandModel::default();
    let finger_pen = |q: &crate::hand::HandConfig, f: crate::hand::Finger| {
        let boxes = hand.finger_boxes(&demo, q, f);
        let mut n = 0;
        for b in &boxes {
            n += cloud
                .iter()
                .filter(|p| b.contains_with_margin(&p.p, planner.cfg.collision_margin))
                .count();
        }
        n
    };
    // The demonstrated grasp with the index finger driven half way to its
    // joint limits, into the box (all the way, it curls past it).
    let index = crate::hand::Finger::ALL[1];
    let mut q = d.header.grasp;
    q.q[1][1] = 0.5 * crate::hand::JOINT_MAX[1];
    q.q[1][2] = 0.5 * crate::hand::JOINT_MAX[2];
    assert!(finger_pen(&q, index) > 10, "{}", finger_pen(&q, index));
    let s = planner.settle_fingers(&m, &ws, &cloud, &demo, &q);
    assert_eq!(finger_pen(&s, index), 0);
    // Opened along its closure line, not past the pre-grasp configuration,
    // and to within a bisection step of the surface (closing it a little
    // more goes in).
    let open = planner::pre_grasp_for(&m.pre_grasp, &q);
    for dof in 1..3 {
        assert!(s.q[1][dof] <= q.q[1][dof] + 1e-6);
        assert!(s.q[1][dof] >= open.q[1][dof] - 1e-6);
    }
    let mut deeper = s;
    for dof in 1..3 {
        deeper.q[1][dof] += (q.q[1][dof] - open.q[1][dof]) * 0.02;
    }
    assert!(finger_pen(&deeper, index) > 0);
    // Fingers that did not go in are untouched.
    for f in [0, 2, 3, 4] {
        if finger_pen(&q, crate::hand::Finger::ALL[f]) == 0 {
            assert_eq!(s.q[f], q.q[f]);
        }
    }
}

#[test]
fn a_surface_facing_back_across_a_cavity_does_not_hide_the_back() {
    let (m, _, _) = learn(PINCH);
    // The front plate (y = 0, facing +y) and, 50 mm behind it, a far plate
    // that faces either away (the far side of a solid) or back towards the
    // front one (the inside of a cup across its opening).
    let plates = |far_normal: f32| {
        let mut c = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let (x, z) = (-0.04 + i as f32 * 0.002, 0.02 + j as f32 * 0.002);
                c.push(SurfacePoint::flat(Vec3::new(x, 0.0, z), Vec3::y()));
                c.push(SurfacePoint::flat(
                    Vec3::new(x, -0.05, z),
                    Vec3::new(0.0, far_normal, 0.0),
                ));
            }
        }
        c
    };
    // Links against the back of the front plate (its flipped samples) have
    // their origins here.
    let behind_front = crate::math::Aabb {
        min: Vec3::new(-0.04, -0.025, 0.02),
        max: Vec3::new(0.04, -0.004, 0.1),
    };
    let (solid, all) = kernels_inside(&m, &plates(-1.0), &behind_front, 0.1);
    let (cavity, _) = kernels_inside(&m, &plates(1.0), &behind_front, 0.1);
    let (assumed, _) = kernels_inside(&m, &plates(-1.0), &behind_front, 0.0);
    assert!(assumed > all / 8, "{assumed} of {all}");
    assert!(solid * 8 < assumed, "{solid} vs {assumed} of {all}");
    assert!(2 * cavity > assumed, "{cavity} vs {assumed} of {all}");
}

/// Cloud points inside any of `boxes` (by more than the planner's margin).
fn points_in(cloud: &[SurfacePoint], boxes: &[crate::hand::Obb], margin: f32) -> usize {
    boxes
        .iter()
        .map(|b| {
            cloud
                .iter()
                .filter(|p| b.contains_with_margin(&p.p, margin))
                .count()
        })
        .sum()
}

#[test]
fn a_hand_driven_into_the_cloud_is_seated_on_it_as_it_would_reach_it() {
    let (m, cloud, demo) = learn(PINCH);
    let d = Demonstration::parse(PINCH).unwrap();
    let mut b = Buffers::new(cloud.len(), 1024, 10);
    let mut ws = b.ws();
    let planner = Planner::new(PlannerConfig::default());
    planner.prepare(&m, &cloud, &mut ws, 1).unwrap();
    let hand = crate::hand::HandModel::default();
    let margin = planner.cfg.collision_margin;
    let max = planner.cfg.max_penetrations as usize;
    // The demonstrated grasp (from above) pushed 70 mm on along its approach,
    // into the box. Where the open hand first meets it, found by stepping
    // along the approach a millimetre at a time:
    let approach = demo.rotation * m.approach;
    let q = d.header.grasp;
    let mut deep = demo;
    deep.translation.vector += approach * 0.07;
    let open = planner::pre_grasp_for(&m.pre_grasp, &q);
    assert!(points_in(&cloud, &hand.collision_boxes(&deep, &open), margin) > 20);
    let meets = (0..=70)
        .map(|mm| mm as f32 * 1e-3)
        .find(|t| {
            let mut at = demo;
            at.translation.vector += approach * *t;
            points_in(&cloud, &hand.collision_boxes(&at, &open), margin) > max
        })
        .unwrap();
    let (seated, sq) = planner.seat_hand(&m, &ws, &cloud, &deep, &q).unwrap();
    // Backed off along the approach only, to where the open hand meets the
    // box, and no further than it had to: 1 mm less and the open hand is in.
    assert_eq!(seated.rotation, deep.rotation);
    let back = deep.translation.vector - seated.translation.vector;
    let s = back.dot(&approach);
    assert!((back - approach * s).norm() < 1e-5, "{back:?}");
    assert!(
        (s - (0.07 - meets)).abs() < 1.5e-3,
        "backed off {s} m; the open hand meets the box {meets} m on"
    );
    assert!(points_in(&cloud, &hand.collision_boxes(&seated, &open), margin) <= max);
    let mut short = seated;
    short.translation.vector += approach * 0.001;
    assert!(points_in(&cloud, &hand.collision_boxes(&short, &open), margin) > max);
    // Every finger closed from open until it touches, and no further: its own
    // boxes hold no point (a finger already touching when open stays open,
    // within the hand's allowance), and the involved ones that stopped short
    // of the planned configuration would go in a little further on.
    for f in crate::hand::Finger::ALL {
        let fi = f.index();
        let inside = points_in(&cloud, &hand.finger_boxes(&seated, &sq, f), margin);
        if sq.q[fi] == open.q[fi] {
            assert!(inside <= max, "finger {fi}: {inside} points, open");
        } else {
            assert_eq!(inside, 0, "finger {fi}: {:?}", sq.q[fi]);
        }
        let involved = (0..3).any(|k| m.involved[1 + 3 * fi + k]);
        if involved && sq.q[fi] != q.q[fi] {
            let mut further = sq;
            for dof in 1..3 {
                further.q[fi][dof] += (q.q[fi][dof] - open.q[fi][dof]) * 0.05;
            }
            let further = further.clamped();
            assert!(
                points_in(&cloud, &hand.finger_boxes(&seated, &further, f), margin) > 0,
                "finger {fi} stopped short of the cloud"
            );
        }
    }
    // The thumb and the index finger (the pinch's) touch the box again.
    let pads = hand.pads(&seated, &sq);
    for l in [
        crate::hand::LinkId::finger(crate::hand::Finger::ALL[0], crate::hand::Phalanx::Distal),
        crate::hand::LinkId::finger(crate::hand::Finger::ALL[1], crate::hand::Phalanx::Distal),
    ] {
        let near = cloud
            .iter()
            .map(|p| (p.p - pads[l.index()].point).norm())
            .fold(f32::INFINITY, f32::min);
        assert!(near < 0.015, "{l:?} pad {near} m from the cloud");
    }
}

#[test]
fn a_hand_buried_in_a_solid_cannot_be_seated() {
    let (m, _, demo) = learn(PINCH);
    // A solid block of points, 0.3 m a side, around the demonstrated hand.
    let c = demo.translation.vector;
    let mut cloud = Vec::new();
    for i in 0..30 {
        for j in 0..30 {
            for k in 0..30 {
                let o =
                    Vec3::new(i as f32, j as f32, k as f32) * 0.01 - Vec3::new(0.145, 0.145, 0.145);
                cloud.push(SurfacePoint::flat(c + o, Vec3::z()));
            }
        }
    }
    let mut b = Buffers::new(cloud.len(), 1024, 10);
    let mut ws = b.ws();
    let planner = Planner::new(PlannerConfig::default());
    planner.prepare(&m, &cloud, &mut ws, 1).unwrap();
    let d = Demonstration::parse(PINCH).unwrap();
    assert!(
        planner
            .seat_hand(&m, &ws, &cloud, &demo, &d.header.grasp)
            .is_none()
    );
}

/// The pinch's training box stretched to a bar along y, on the table: grasps
/// along it all match the pinch alike, and fewer are valid than an output of
/// 60 holds.
fn bar_cloud() -> Vec<SurfacePoint> {
    let mut cloud = Vec::new();
    synthetic::box_surface(
        Vec3::new(0.01, 0.02, 0.04),
        Vec3::new(0.015, 0.12, 0.04),
        0.004,
        false,
        |p| cloud.push(p),
    );
    cloud
}

/// The planner of the bar tests: the table at z = 0, 2048 query samples.
fn bar_config() -> PlannerConfig {
    PlannerConfig {
        table: Some(Plane {
            normal: Vec3::z(),
            offset: 0.0,
        }),
        query_samples: 2048,
        // The options' tests compare rankings without the hold test; the
        // hold test's own sets its mass.
        hold_mass: 0.0,
        hold_top: 0,
        // Nor the repair tier: its own test turns it on.
        repair: false,
        ..PlannerConfig::default()
    }
}

/// Plans 60 outputs from 600 stage-one candidates (seed 5) and hands the
/// planner, its workspace, the ranked candidates and the statistics to `then`.
fn plan_on_bar<R>(
    m: &GraspModel,
    cloud: &[SurfacePoint],
    cfg: PlannerConfig,
    then: impl FnOnce(&Planner, &PlannerWorkspace<'_>, Vec<Candidate>, PlanStats) -> R,
) -> R {
    let mut b = Buffers::new(cloud.len(), 2048, 600);
    let mut ws = b.ws();
    let mut out = vec![Candidate::ZERO; 60];
    let planner = Planner::new(cfg);
    let s = planner
        .plan(m, cloud, &mut ws, &mut out, &mut Prng::new(5))
        .unwrap();
    out.truncate(s.candidates);
    then(&planner, &ws, out, s)
}

/// Plans on the bar with `plain` and with `changed` (the same but for one
/// ranking option), and checks that the option only re-ranks: the same
/// candidates, each scored `term` higher, in order of the new score.
/// Returns the two rankings, best first.
fn assert_only_rescored(
    m: &GraspModel,
    plain: PlannerConfig,
    changed: PlannerConfig,
    term: impl Fn(&Candidate) -> f32,
) -> (Vec<Candidate>, Vec<Candidate>) {
    let cloud = bar_cloud();
    let a = plan_on_bar(m, &cloud, plain, |_, _, out, _| out);
    let b = plan_on_bar(m, &cloud, changed, |_, _, out, _| out);
    // Fewer valid candidates than the output holds: both hold them all.
    assert!(a.len() >= 3 && a.len() < 60, "{}", a.len());
    assert_eq!(a.len(), b.len());
    for c in &b {
        let p = a.iter().find(|p| p.origin == c.origin).unwrap();
        assert_eq!(p.world_from_hand, c.world_from_hand);
        let want = p.score + term(p);
        assert!(
            (c.score - want).abs() <= 1e-3 * want.abs().max(1.0),
            "{} vs {want}",
            c.score
        );
    }
    assert!(b.windows(2).all(|w| w[0].score >= w[1].score));
    // The ranking moved something.
    assert!(b.iter().zip(&a).any(|(x, y)| x.origin != y.origin));
    (a, b)
}

#[test]
fn the_centre_of_mass_option_only_reranks_by_the_distance_across_gravity() {
    let (m, _, _) = learn(PINCH);
    let cloud = bar_cloud();
    let n = cloud.len() as f32;
    let centroid = cloud.iter().fold(Vec3::zeros(), |a, p| a + p.p) / n;
    let sigma = 0.02;
    let penalty = |c: &Candidate| {
        let g = (c.world_from_hand * nalgebra::Point3::from(m.grasp_center)).coords - centroid;
        (g.x * g.x + g.y * g.y) / (2.0 * sigma * sigma)
    };
    let (plain, near) = assert_only_rescored(
        &m,
        PlannerConfig {
            com_sigma: 0.0,
            ..bar_config()
        },
        PlannerConfig {
            com_sigma: sigma,
            ..bar_config()
        },
        |c| -penalty(c),
    );
    // The best grasp is no further from the centroid than the plain best.
    assert!(penalty(&near[0]) <= penalty(&plain[0]));
}

#[test]
fn the_level_approach_option_only_reranks_by_the_approach_direction() {
    let (m, _, _) = learn(PINCH);
    let w = 10.0;
    let up = |c: &Candidate| (c.world_from_hand.rotation * m.approach).z;
    let (plain, level) = assert_only_rescored(
        &m,
        PlannerConfig {
            level_approach: 0.0,
            ..bar_config()
        },
        PlannerConfig {
            level_approach: w,
            ..bar_config()
        },
        |c| w * up(c),
    );
    // The best grasp approaches no more steeply from above than the plain
    // best.
    assert!(up(&level[0]) >= up(&plain[0]));
}

#[test]
fn touching_per_finger_needs_every_involved_finger_on_the_cloud() {
    let (m, cloud, demo) = learn(PINCH);
    let d = Demonstration::parse(PINCH).unwrap();
    let mut b = Buffers::new(cloud.len(), 1024, 10);
    let mut ws = b.ws();
    let links = Planner::new(PlannerConfig::default());
    let fingers = Planner::new(PlannerConfig {
        touch_fingers: true,
        ..PlannerConfig::default()
    });
    links.prepare(&m, &cloud, &mut ws, 1).unwrap();
    let involved_fingers = crate::hand::Finger::ALL
        .iter()
        .filter(|f| (0..3).any(|k| m.involved[1 + 3 * f.index() + k]))
        .count() as u8;
    assert_eq!(fingers.touch_needed(&m), involved_fingers);
    assert!(involved_fingers >= 2);
    let n_links = m.involved.iter().filter(|&&b| b).count() as u8;
    assert_eq!(
        links.touch_needed(&m),
        n_links.div_ceil(2).max(2).min(n_links)
    );
    // The demonstration touches with every involved finger.
    let q = d.header.grasp;
    assert_eq!(
        fingers.touch_count(&m, &ws, &cloud, &demo, &q),
        involved_fingers
    );
    let on_links = links.touch_count(&m, &ws, &cloud, &demo, &q);
    assert!(on_links >= links.touch_needed(&m));
    // Swing the middle finger wide open, off the box: one finger fewer, and
    // the link count drops by what that finger had touching.
    let mut off = q;
    off.q[2] = [-0.26, 0.0, 0.0];
    let c = fingers.touch_count(&m, &ws, &cloud, &demo, &off);
    assert_eq!(c, involved_fingers - 1);
    assert!(links.touch_count(&m, &ws, &cloud, &demo, &off) < on_links);
}

#[test]
fn stage_two_fill_goes_down_the_ranking_until_the_output_is_valid_or_the_cap() {
    let (m, _, _) = learn(PINCH);
    let cloud = bar_cloud();
    let run = |stage2_fill: usize| {
        plan_on_bar(
            &m,
            &cloud,
            PlannerConfig {
                stage2_fill,
                ..bar_config()
            },
            |_, _, out, s| (out, s),
        )
    };
    let (first, s0) = run(0);
    assert_eq!(s0.stage1, 600);
    // The best tenth, at least the output's 60.
    assert_eq!(s0.stage2, 60);
    assert!(s0.valid < 60, "{}", s0.valid);
    // A cap below the first round changes nothing.
    let (same, s_same) = run(30);
    assert_eq!(same, first);
    assert_eq!(s_same, s0);
    // Capped at 150: more rounds, stopping at the cap unless the output filled.
    let (more, s1) = run(150);
    assert!(s1.stage2 > 60 && s1.stage2 <= 150, "{}", s1.stage2);
    assert!(s1.valid == 60 || s1.stage2 == 150, "{s1:?}");
    assert!(s1.valid > s0.valid, "{} vs {}", s1.valid, s0.valid);
    // Later rounds only add candidates: every first-round survivor is kept,
    // unchanged, unless the output filled with better ones.
    if s1.valid < 60 {
        for c in &first {
            assert!(more.contains(c), "{} lost", c.origin);
        }
    }
    assert!(more.windows(2).all(|w| w[0].score >= w[1].score));
    // Uncapped (all 600): the output fills or stage one runs out.
    let (_, s2) = run(usize::MAX);
    assert!(s2.valid == 60 || s2.stage2 == 600, "{s2:?}");
    assert!(s2.valid >= s1.valid);
}

#[test]
fn the_hold_test_reranks_without_changing_the_candidates() {
    let (m, _, _) = learn(PINCH);
    let cloud = bar_cloud();
    let run = |hold_mass: f32| {
        let cfg = PlannerConfig {
            hold_mass,
            ..bar_config()
        };
        plan_on_bar(&m, &cloud, cfg, |planner, ws, out, s| {
            // The test once more, candidate by candidate, on the same workspace.
            let target = hold::HoldTarget::of_cloud(&cloud, Vec3::z(), hold_mass.max(0.1)).unwrap();
            let holds: Vec<bool> = out
                .iter()
                .map(|c| planner.holds(&m, ws, &cloud, c, &target))
                .collect();
            let verdicts: Vec<Option<bool>> = out.iter().map(|c| planner.hold_verdict(c)).collect();
            (out, s, holds, verdicts)
        })
    };
    let (plain, s0, _, plain_verdicts) = run(0.0);
    let (tested, s1, holds, verdicts) = run(0.1);
    assert_eq!(s0.holding, 0);
    // The verdict the controller reads back from a ranked candidate: none
    // without the test, the test's own otherwise.
    assert!(plain_verdicts.iter().all(|v| v.is_none()));
    let want: Vec<Option<bool>> = holds.iter().map(|&h| Some(h)).collect();
    assert_eq!(verdicts, want);
    assert_eq!(plain.len(), tested.len());
    assert_eq!(s1.holding, holds.iter().filter(|&&h| h).count());
    // Some hold and some do not: the test separates them.
    assert!(
        s1.holding > 0 && s1.holding < tested.len(),
        "{}",
        s1.holding
    );
    // The holding ones come first; each score is the plain one, less the
    // penalty exactly when it does not hold.
    assert!(holds.windows(2).all(|w| w[0] >= w[1]));
    for (c, &h) in tested.iter().zip(&holds) {
        let p = plain.iter().find(|p| p.origin == c.origin).unwrap();
        assert_eq!(p.world_from_hand, c.world_from_hand);
        let want = if h { p.score } else { p.score - HOLD_PENALTY };
        assert_eq!(c.score, want);
    }
    assert!(tested.windows(2).all(|w| w[0].score >= w[1].score));
    // A heavier object: no more candidates hold than for a lighter one.
    let (_, s2, _, _) = run(2.0);
    assert!(s2.holding <= s1.holding);
    // The test takes its contacts within `hold_touch` of the pads: with none
    // in reach nothing holds, and every score loses the penalty.
    let cfg = PlannerConfig {
        hold_mass: 0.1,
        hold_touch: 0.0,
        ..bar_config()
    };
    let (none, s3) = plan_on_bar(&m, &cloud, cfg, |_, _, out, s| (out, s));
    assert_eq!(s3.holding, 0);
    for c in &none {
        let p = plain.iter().find(|p| p.origin == c.origin).unwrap();
        assert_eq!(c.score, p.score - HOLD_PENALTY);
    }
}

#[test]
fn hold_top_judges_only_the_best_candidates_and_ranks_the_rest_by_score() {
    let (m, _, _) = learn(PINCH);
    let cloud = bar_cloud();
    let run = |hold_mass: f32, hold_top: usize| {
        let cfg = PlannerConfig {
            hold_mass,
            hold_top,
            ..bar_config()
        };
        plan_on_bar(&m, &cloud, cfg, |planner, ws, out, s| {
            let target = hold::HoldTarget::of_cloud(&cloud, Vec3::z(), 0.1).unwrap();
            let holds: Vec<bool> = out
                .iter()
                .map(|c| planner.holds(&m, ws, &cloud, c, &target))
                .collect();
            (out, s, holds)
        })
    };
    let (plain, _, plain_holds) = run(0.0, 0);
    // The k where the plain ranking's best k hold some but not all.
    let k = (2..plain.len())
        .find(|&k| {
            let h = plain_holds[..k].iter().filter(|&&h| h).count();
            h > 0 && h < k
        })
        .expect("a mixed head of the ranking");
    let (top, s, _) = run(0.1, k);
    assert_eq!(top.len(), plain.len());
    let held: Vec<u32> = plain[..k]
        .iter()
        .zip(&plain_holds)
        .filter(|(_, h)| **h)
        .map(|(c, _)| c.origin)
        .collect();
    assert_eq!(s.holding, held.len());
    // First the holding ones of the plain best k, in their order, then all
    // the others in the plain order, each less the penalty.
    let want: Vec<u32> = held
        .iter()
        .copied()
        .chain(plain.iter().map(|c| c.origin).filter(|o| !held.contains(o)))
        .collect();
    let got: Vec<u32> = top.iter().map(|c| c.origin).collect();
    assert_eq!(got, want);
    for c in &top {
        let p = plain.iter().find(|p| p.origin == c.origin).unwrap();
        let penalty = if held.contains(&c.origin) {
            0.0
        } else {
            HOLD_PENALTY
        };
        assert_eq!(c.score, p.score - penalty);
    }
    // 0 judges them all: the holding ones of the whole list come first.
    let (all, s_all, _) = run(0.1, 0);
    assert!(s_all.holding >= s.holding);
    assert_eq!(all.len(), plain.len());
}

#[test]
fn an_open_hand_dipping_under_the_table_at_the_grasp_pose_is_a_table_hit() {
    let (m, _, _) = learn(PINCH);
    let planner = Planner::new(bar_config());
    let hand = crate::hand::HandModel::default();
    let q = m.config.at(1.0).clamped();
    let open = planner::pre_grasp_for(&m.pre_grasp, &q);
    let low = |pose: &Pose, c: &crate::hand::HandConfig| {
        hand.collision_boxes(pose, c)
            .iter()
            .flat_map(|b| b.corners())
            .map(|p| p.z)
            .fold(f32::INFINITY, f32::min)
    };
    // A hand coming down onto the table (its back-off rises, so every
    // earlier waypoint is higher) in which the open fingers reach lower than
    // the closed ones, set with the open hand 1 mm into the table (the closed
    // one then clears the table's 3 mm margin).
    let found = (0..36 * 36).find_map(|k| {
        let step = core::f32::consts::TAU / 36.0;
        let r = Rot3::from_axis_angle(&Vec3::y_axis(), (k / 36) as f32 * step)
            * Rot3::from_axis_angle(&Vec3::x_axis(), (k % 36) as f32 * step);
        let pose = Pose::from_parts(Vec3::zeros().into(), r);
        let (lc, lo) = (low(&pose, &q), low(&pose, &open));
        ((r * m.approach).z < -0.7 && lo < lc - 0.01)
            .then(|| Pose::from_parts(Vec3::new(0.0, 0.0, -0.001 - lo).into(), r))
    });
    let pose = found.expect("some orientation puts the open fingers lowest");
    assert!(low(&pose, &q) > 0.005 && low(&pose, &open) < 0.0);
    let mut b = Buffers::new(16, 64, 16);
    let mut ws = b.ws();
    // A cloud far from the hand: only the table can be hit.
    let cloud = [SurfacePoint::flat(Vec3::new(1.0, 1.0, 1.0), Vec3::z())];
    planner.prepare(&m, &cloud, &mut ws, 1).unwrap();
    let (hits, table, open) = planner.approach_hits(&m, &ws, &cloud, &pose, &q);
    assert_eq!((hits, open), (0, 0));
    assert!(
        table > 0,
        "the open hand at the grasp pose is under the table"
    );
    // The same grasp raised clear of the table: no hit.
    let up = Pose::from_parts(
        (pose.translation.vector + Vec3::new(0.0, 0.0, 0.03)).into(),
        pose.rotation,
    );
    assert_eq!(planner.approach_hits(&m, &ws, &cloud, &up, &q), (0, 0, 0));
}

#[test]
fn at_the_grasp_pose_only_the_involved_links_of_the_open_hand_may_touch_the_cloud() {
    let (m, _, _) = learn(PINCH);
    let planner = Planner::new(bar_config());
    let hand = crate::hand::HandModel::default();
    let q = m.config.at(1.0).clamped();
    let margin = bar_config().collision_margin;
    // High above the table: only the cloud can be hit.
    let pose = Pose::from_parts(
        Vec3::new(0.0, 0.0, 0.5).into(),
        Rot3::from_axis_angle(&Vec3::x_axis(), 2.0),
    );
    let t = planner.trajectory(&m, &pose, &q).unwrap();
    let cs = t.closure_start();
    let at = |k: usize| {
        let w = &t.waypoints()[k];
        hand.collision_boxes(&w.world_from_hand, &w.config)
    };
    // A point inside box `i` of the open hand at the grasp pose (by more
    // than the collision margin) and inside no box before it nor any other
    // box there: a lattice search through the box.
    let only_in = |i: usize| {
        let b = at(cs)[i];
        let lattice = (0..7 * 7 * 7).map(|k| {
            let f = |j: usize| (j as f32 - 3.0) / 3.5;
            let l = Vec3::new(
                f(k % 7) * (b.half.x - margin),
                f(k / 7 % 7) * (b.half.y - margin),
                f(k / 49) * (b.half.z - margin),
            );
            b.center + b.axes * l
        });
        let mut found = None;
        for p in lattice {
            let n_before: usize = (0..cs)
                .map(|k| {
                    at(k)
                        .iter()
                        .filter(|o| o.contains_with_margin(&p, margin))
                        .count()
                })
                .sum();
            let here = at(cs)
                .iter()
                .filter(|o| o.contains_with_margin(&p, margin))
                .count();
            if n_before == 0 && here == 1 {
                found = Some(p);
                break;
            }
        }
        found
    };
    let hits_with = |p: Vec3| {
        let cloud = [SurfacePoint::flat(p, Vec3::z())];
        let mut b = Buffers::new(16, 64, 16);
        let mut ws = b.ws();
        planner.prepare(&m, &cloud, &mut ws, 1).unwrap();
        planner.approach_hits(&m, &ws, &cloud, &pose, &q)
    };
    let involved = |i: usize| m.involved[crate::hand::LINK_BOXES[i].link.index()];
    let boxes = crate::hand::HAND_BOXES;
    let other = (0..boxes)
        .filter(|&i| !involved(i))
        .find_map(only_in)
        .expect("a point only a link not planned to touch reaches, only at the grasp pose");
    let planned = (0..boxes)
        .filter(|&i| involved(i))
        .find_map(only_in)
        .expect("a point only a planned link reaches, only at the grasp pose");
    assert_eq!(hits_with(other), (0, 0, 1));
    assert_eq!(hits_with(planned), (0, 0, 0));
}

#[test]
fn the_demonstrated_pinch_holds_its_own_box_at_every_contact_radius() {
    // The demonstration lifts its box in the judge, so the hold test on the
    // box's own cloud must say it holds. Two ways it did not (before
    // 2026-12-22): after the closure on Γ the thumb's distal pad sits 1.1 mm
    // inside the box face, and the side of the surface was taken from the
    // pad's position (so the push pointed out of the box, away from the
    // pad); and the middle finger's distal pad meets its face at 52°, beyond
    // the 45° the test allowed. Each lost a link: from 3 to 8 mm the grasp
    // failed the test.
    let (m, cloud, demo) = learn(PINCH);
    let d = Demonstration::parse(PINCH).unwrap();
    let up = Vec3::z();
    let target = hold::HoldTarget::of_cloud(&cloud, up, 0.3).unwrap();
    let mut c = Candidate::ZERO;
    c.world_from_hand = demo;
    c.config = d.header.grasp;
    for r in [0.003f32, 0.004, 0.005, 0.006, 0.008, 0.01] {
        let planner = Planner::new(PlannerConfig {
            table: Some(Plane {
                normal: up,
                offset: 0.0,
            }),
            hold_touch: r,
            ..PlannerConfig::default()
        });
        let mut b = Buffers::new(cloud.len(), 4096, 3000);
        let mut ws = b.ws();
        planner.prepare(&m, &cloud, &mut ws, 1).unwrap();
        assert!(planner.holds(&m, &ws, &cloud, &c, &target), "{r} m");
        // 3 kg (29 N) is more than friction can carry: the pushes are
        // across the box, at most 4 links × 10 N × μ 0.5 = 20 N along it.
        let heavy = hold::HoldTarget::of_cloud(&cloud, up, 3.0).unwrap();
        assert!(!planner.holds(&m, &ws, &cloud, &c, &heavy), "{r} m");
    }
}

/// The pinch's model and training cloud, a planner with the table at z = 0,
/// and the demonstrated grasp as a candidate.
fn the_demonstrated_pinch() -> (GraspModel, Vec<SurfacePoint>, Planner, Candidate) {
    let (m, cloud, demo) = learn(PINCH);
    let d = Demonstration::parse(PINCH).unwrap();
    let planner = Planner::new(PlannerConfig {
        table: Some(Plane {
            normal: Vec3::z(),
            offset: 0.0,
        }),
        ..PlannerConfig::default()
    });
    let mut c = Candidate::ZERO;
    c.world_from_hand = demo;
    c.config = d.header.grasp;
    (m, cloud, planner, c)
}

#[test]
fn hold_capacity_is_the_largest_rung_the_contacts_hold() {
    let (m, cloud, planner, c) = the_demonstrated_pinch();
    let up = Vec3::z();
    let mut b = Buffers::new(cloud.len(), 4096, 3000);
    let mut ws = b.ws();
    planner.prepare(&m, &cloud, &mut ws, 1).unwrap();
    let target = hold::HoldTarget::of_cloud(&cloud, up, 1.0).unwrap();
    let kg = planner.hold_capacity(&m, &ws, &cloud, &c, &target);
    let at = |mass: f32| hold::HoldTarget::of_cloud(&cloud, up, mass).unwrap();
    // The demonstration holds its box (0.3 kg is the hold test's mass),
    // and not the 3 kg friction cannot carry (see the test above).
    assert!(kg >= 0.3, "{kg} kg");
    assert!(kg < 3.0, "{kg} kg");
    let i = hold::HOLD_LADDER.iter().position(|&r| r == kg).unwrap();
    // Every rung up to the capacity holds, the next does not.
    for &r in &hold::HOLD_LADDER[..=i] {
        assert!(planner.holds(&m, &ws, &cloud, &c, &at(r)), "{r} kg");
    }
    if let Some(&next) = hold::HOLD_LADDER.get(i + 1) {
        assert!(!planner.holds(&m, &ws, &cloud, &c, &at(next)), "{next} kg");
    }
    // The target's own weight plays no part.
    assert_eq!(planner.hold_capacity(&m, &ws, &cloud, &c, &at(0.05)), kg);
    // A hand 0.5 m away touches nothing and holds nothing.
    let mut far = c;
    far.world_from_hand.translation.vector += Vec3::new(0.5, 0.0, 0.0);
    assert_eq!(planner.hold_capacity(&m, &ws, &cloud, &far, &target), 0.0);
    assert_eq!(planner.hold_links(&m, &ws, &cloud, &far), [false; LINKS]);
}

#[test]
fn the_hold_links_of_the_demonstrated_pinch_oppose_the_thumb_to_a_finger() {
    let (m, cloud, planner, c) = the_demonstrated_pinch();
    let mut b = Buffers::new(cloud.len(), 4096, 3000);
    let mut ws = b.ws();
    planner.prepare(&m, &cloud, &mut ws, 1).unwrap();
    let links = planner.hold_links(&m, &ws, &cloud, &c);
    // Only involved links carry contacts, and the pinch holds its box
    // (the test above) by a thumb link against a finger link.
    for (l, &on) in links.iter().enumerate() {
        assert!(!on || m.involved[l], "link {l} is not involved");
    }
    let of = |f: Finger| (0..3).any(|k| links[1 + 3 * f.index() + k]);
    assert!(of(Finger::Thumb), "{links:?}");
    assert!(
        [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little]
            .into_iter()
            .any(of),
        "{links:?}"
    );
    // Fewer links than the hand has: the palm and the uninvolved fingers
    // carry none.
    assert!(!links[0], "{links:?}");
    assert!(links.iter().filter(|&&on| on).count() < LINKS);
}

#[test]
fn the_graded_hold_expert_adds_its_weight_times_ln_capacity_to_the_judged_candidates() {
    let (m, _, _) = learn(PINCH);
    let cloud = bar_cloud();
    let w = 4.0f32;
    let run = |hold_expert: f32, hold_mass: f32, hold_top: usize| {
        let cfg = PlannerConfig {
            hold_expert,
            hold_mass,
            hold_top,
            ..bar_config()
        };
        plan_on_bar(&m, &cloud, cfg, |planner, ws, out, s| {
            let target = hold::HoldTarget::of_cloud(&cloud, Vec3::z(), 1.0).unwrap();
            let kg: Vec<f32> = out
                .iter()
                .map(|c| planner.hold_capacity(&m, ws, &cloud, c, &target))
                .collect();
            // A graded score is no pass or fail.
            if hold_expert > 0.0 {
                assert!(out.iter().all(|c| planner.hold_verdict(c).is_none()));
            }
            (out, s, kg)
        })
    };
    let (plain, _, plain_kg) = run(0.0, 0.0, 0);
    let k = 10;
    // hold_mass only counts the judged candidates holding 0.1 kg.
    let (graded, s, _) = run(w, 0.1, k);
    assert_eq!(graded.len(), plain.len());
    // The capacities of the plain ranking's best k (the ones judged).
    let sorted_plain: Vec<(Candidate, f32)> = plain.iter().copied().zip(plain_kg).collect();
    let judged: Vec<(u32, f32)> = sorted_plain[..k]
        .iter()
        .map(|(c, kg)| (c.origin, *kg))
        .collect();
    assert!(
        judged.iter().any(|j| j.1 != judged[0].1),
        "the judged capacities should differ: {judged:?}"
    );
    assert_eq!(s.holding, judged.iter().filter(|j| j.1 >= 0.1).count());
    for c in &graded {
        let (p, _) = sorted_plain
            .iter()
            .find(|(p, _)| p.origin == c.origin)
            .unwrap();
        let kg = judged.iter().find(|j| j.0 == c.origin).map_or(0.0, |j| j.1);
        let want = p.score + w * libm::logf(kg.max(HOLD_FLOOR_KG));
        assert!((c.score - want).abs() < 1e-4, "{} against {want}", c.score);
    }
    // Ranked by the new scores.
    assert!(graded.windows(2).all(|p| p[0].score >= p[1].score));
}

#[test]
fn the_repair_tier_only_adds_seated_valid_candidates_after_the_annealed_ones() {
    let (m, _, _) = learn(PINCH);
    let cloud = bar_cloud();
    let hand = crate::hand::HandModel::default();
    let fingers = Planner::new(PlannerConfig {
        touch_fingers: true,
        ..bar_config()
    });
    let (plain, s0) = plan_on_bar(&m, &cloud, bar_config(), |_, _, out, s| (out, s));
    assert!(!bar_config().repair && PlannerConfig::default().repair);
    assert!(plain.iter().all(|c| !c.repaired));
    assert_eq!(s0.repaired, 0);
    assert!(s0.valid < 60, "{}", s0.valid);
    // The tier on stage two's candidates only, then with the reserve.
    let (stage_two_only, s_two) = plan_on_bar(
        &m,
        &cloud,
        PlannerConfig {
            repair: true,
            repair_reserve: 0,
            ..bar_config()
        },
        |_, _, out, s| (out, s),
    );
    assert_eq!(s_two.reserve, 0);
    let cfg = PlannerConfig {
        repair: true,
        ..bar_config()
    };
    let margin = cfg.collision_margin;
    let max = cfg.max_penetrations as usize;
    let (tiered, s1) = plan_on_bar(&m, &cloud, cfg, |_, ws, out, s| {
        // Every repaired candidate is valid by the finger rule, checked
        // afresh on the cloud: each involved finger touches it, the closed
        // hand holds no more points than allowed, nothing under the table.
        for c in out.iter().filter(|c| c.repaired) {
            assert_eq!(
                fingers.touch_count(&m, ws, &cloud, &c.world_from_hand, &c.config),
                c.touching
            );
            assert!(c.touching >= fingers.touch_needed(&m), "{c:?}");
            let boxes = hand.collision_boxes(&c.world_from_hand, &c.config);
            assert!(points_in(&cloud, &boxes, margin) <= max, "{c:?}");
            assert!(c.penetrations as usize <= max && c.table_hits == 0);
        }
        (out, s)
    });
    // The repairs are more candidates, not other ones: the candidates valid
    // as annealed come first, exactly as without the tier, then the
    // repaired ones, each tier by score.
    assert!(s1.repaired > 0, "{s1:?}");
    assert_eq!(s1.stage2, s0.stage2);
    assert!(s_two.valid > s0.valid, "{s_two:?}");
    // The reserve goes on down stage one's ranking while the output is not
    // full (or stage one runs out), and lengthens the list further.
    assert!(s1.reserve > 0, "{s1:?}");
    assert!(
        s1.valid == 60 || s1.stage2 + s1.reserve == s1.stage1,
        "{s1:?}"
    );
    assert!(s1.valid > s_two.valid, "{} vs {}", s1.valid, s_two.valid);
    // Reserve candidates rank among the repaired ones by score: the list
    // with the reserve holds every candidate of the one without it that
    // scores above its own last repaired one.
    let last = tiered.last().map_or(f32::INFINITY, |c| c.score);
    for c in stage_two_only
        .iter()
        .filter(|c| !c.repaired || c.score > last)
    {
        assert!(tiered.contains(c), "{} lost", c.origin);
    }
    assert!(
        tiered.len() > plain.len(),
        "{} vs {}",
        tiered.len(),
        plain.len()
    );
    assert_eq!(&tiered[..plain.len()], &plain[..]);
    assert!(tiered[plain.len()..].iter().all(|c| c.repaired));
    assert!(
        tiered
            .windows(2)
            .all(|w| w[0].repaired != w[1].repaired || w[0].score >= w[1].score)
    );
    // With the hand seated for every invalid candidate (`seat_hand`) the tier
    // is off: one tier, as before.
    let (seated, _) = plan_on_bar(
        &m,
        &cloud,
        PlannerConfig {
            repair: true,
            seat_hand: true,
            ..bar_config()
        },
        |_, _, out, s| (out, s),
    );
    assert!(seated.iter().all(|c| !c.repaired));
}
