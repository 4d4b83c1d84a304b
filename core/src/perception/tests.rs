//! End-to-end tests of the perception pipeline on analytic scenes rendered with
//! Carmine-like noise ([`super::synthetic`]).

extern crate std;

use super::synthetic::{Primitive, SensorModel, render};
use super::*;
use crate::camera::Intrinsics;
use crate::depth::{DepthFrame, DepthImage};
use crate::math::{Aabb, Pose, Vec3, look_at};
use crate::surface::SurfacePoint;
use std::vec;
use std::vec::Vec;

const TABLE: Primitive = Primitive::Plane {
    normal: Vec3::new(0.0, 0.0, 1.0),
    offset: 0.0,
};

fn crop() -> Aabb {
    Aabb::from_corners(Vec3::new(-0.25, -0.25, -0.03), Vec3::new(0.25, 0.25, 0.35))
}

fn config() -> PerceptionConfig {
    PerceptionConfig {
        backproject: BackprojectConfig::default(),
        segment: SegmentConfig::new(crop()),
    }
}

/// A camera `dist` from `target` at elevation `elev` and azimuth `az` (rad).
fn view(target: Vec3, dist: f32, elev: f32, az: f32) -> Pose {
    let dir = Vec3::new(elev.cos() * az.cos(), elev.cos() * az.sin(), elev.sin());
    look_at(target + dir * dist, target, Vec3::z())
}

/// Storage for the whole pipeline at 640×480.
struct Rig {
    k: Intrinsics,
    depth: Vec<u16>,
    truth: Vec<u8>,
    scan: Vec<Vec3>,
    labels: Vec<Label>,
    scratch: Vec<f32>,
    cloud: Vec<CloudPoint>,
    table: Vec<u32>,
    starts: Vec<u32>,
    entries: Vec<IndexEntry>,
    features: Vec<SurfacePoint>,
}

impl Rig {
    fn new(capacity: usize) -> Rig {
        let k = Intrinsics::CARMINE_1_09;
        let n = k.pixel_count();
        Rig {
            k,
            depth: vec![0; n],
            truth: vec![0; n],
            scan: vec![Vec3::zeros(); n],
            labels: vec![Label::NoReturn; n],
            scratch: vec![0.0; SegmentConfig::new(crop()).scratch_len(640, 480)],
            cloud: vec![CloudPoint::EMPTY; capacity],
            table: vec![0; (2 * capacity).next_power_of_two()],
            starts: vec![0; SpatialIndex::starts_len_for(capacity)],
            entries: vec![IndexEntry::default(); capacity],
            features: vec![SurfacePoint::flat(Vec3::zeros(), Vec3::z()); capacity],
        }
    }
}

struct Outcome {
    points: Vec<SurfacePoint>,
    views: Vec<Vec3>,
    segs: Vec<(Segmentation, Vec<Label>, Vec<u8>, u16)>,
    dropped: u64,
    report: FeatureReport,
}

/// Renders `prims` from every pose, integrates each view, computes features.
fn run(
    rig: &mut Rig,
    prims: &[Primitive],
    poses: &[Pose],
    seed: u64,
    model: &SensorModel,
) -> Outcome {
    run_with(
        rig,
        prims,
        poses,
        seed,
        model,
        &config(),
        &FeatureConfig::default(),
    )
}

fn run_with(
    rig: &mut Rig,
    prims: &[Primitive],
    poses: &[Pose],
    seed: u64,
    model: &SensorModel,
    cfg: &PerceptionConfig,
    fcfg: &FeatureConfig,
) -> Outcome {
    let mut cloud =
        ObjectCloud::new(&mut rig.cloud, &mut rig.table, ObjectCloud::DEFAULT_VOXEL).unwrap();
    let mut scan = Scan::new(&mut rig.scan);
    let mut segs = Vec::new();
    for (vi, pose) in poses.iter().enumerate() {
        let mut noise = crate::rng::Prng::derive(seed, &[vi as u64, 1]);
        render(
            prims,
            &rig.k,
            pose,
            model,
            &mut noise,
            &mut rig.depth,
            &mut rig.truth,
        )
        .unwrap();
        let frame = DepthFrame::new(
            DepthImage::new(rig.k.width, rig.k.height, &rig.depth).unwrap(),
            rig.k,
            *pose,
        )
        .unwrap();
        let mut rng = crate::rng::Prng::derive(seed, &[vi as u64, 2]);
        let rep = integrate_frame(
            &frame,
            ViewId(vi as u16),
            cfg,
            None,
            &mut rng,
            &mut scan,
            &mut rig.labels,
            &mut rig.scratch,
            &mut cloud,
        );
        let rep = match rep {
            Ok(r) => r.segmentation,
            Err(PerceptionError::Cloud(CloudError::Full { .. })) => segment::classify(
                &scan,
                &cfg.segment,
                &segment::fit_table_plane(&scan, &cfg.segment, &mut rng.clone()).unwrap(),
                &mut rig.labels,
                &mut rig.scratch,
            )
            .unwrap(),
            Err(e) => panic!("{e}"),
        };
        segs.push((rep, rig.labels.clone(), rig.truth.clone(), scan.stride()));
    }
    let idx =
        features::build_feature_index(&cloud, fcfg, &mut rig.starts, &mut rig.entries).unwrap();
    let report = compute_features(&cloud, &idx, fcfg, &mut rig.features).unwrap();
    Outcome {
        points: rig.features[..cloud.len()].to_vec(),
        views: cloud.points().iter().map(|c| c.view_direction()).collect(),
        segs,
        dropped: cloud.dropped(),
        report,
    }
}

fn angle_deg(a: &Vec3, b: &Vec3) -> f32 {
    a.dot(b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Mean angular error (degrees) of the estimated normals against the nearest
/// object primitive's true normal, over points within `band` of some object.
/// On a box, a point within 3 mm (the noise) of two faces may belong to
/// either: it is scored against the better of them.
fn mean_normal_error(out: &Outcome, objects: &[Primitive], band: f32) -> (f32, usize) {
    let mut sum = 0.0;
    let mut n = 0;
    for sp in &out.points {
        let mut best: Option<(f32, f32)> = None; // (distance, error)
        for o in objects {
            let (d, nrm) = o.nearest_surface(&sp.p);
            let mut err = angle_deg(&sp.n, &nrm);
            if let Primitive::Box { pose, half } = o {
                let l = pose.inverse_transform_point(&sp.p.into()).coords;
                let nl = pose.inverse_transform_vector(&sp.n);
                for k in 0..3 {
                    for sgn in [-1.0f32, 1.0] {
                        let mut q = l;
                        q[k] = sgn * half[k];
                        for j in 0..3 {
                            if j != k {
                                q[j] = q[j].clamp(-half[j], half[j]);
                            }
                        }
                        if (q - l).norm() <= d + 0.003 {
                            let mut f = Vec3::zeros();
                            f[k] = sgn;
                            err = err.min(angle_deg(&nl, &f));
                        }
                    }
                }
            }
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, err));
            }
        }
        if let Some((d, err)) = best {
            if d < band {
                sum += err;
                n += 1;
            }
        }
    }
    (sum / n.max(1) as f32, n)
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn head_views() -> Vec<Pose> {
    vec![view(Vec3::new(0.0, 0.0, 0.05), 0.6, 0.75, 0.3)]
}

fn three_views() -> Vec<Pose> {
    let t = Vec3::new(0.0, 0.0, 0.05);
    vec![
        view(t, 0.6, 0.75, 0.3),
        view(t, 0.55, 0.5, 2.3),
        view(t, 0.65, 0.9, -1.9),
    ]
}

#[test]
fn sphere_normals_and_curvatures() {
    let r = 0.045;
    let sphere = Primitive::Sphere {
        center: Vec3::new(0.0, 0.0, r),
        radius: r,
    };
    let mut rig = Rig::new(60_000);
    for poses in [head_views(), three_views()] {
        let out = run(&mut rig, &[TABLE, sphere], &poses, 7, &SensorModel::CARMINE);
        let (err, n) = mean_normal_error(&out, &[sphere], 0.01);
        assert!(n > 1000, "only {n} sphere points");
        assert!(err < 8.0, "mean normal error {err}°");
        // Normals face the cameras that saw the points.
        for (sp, v) in out.points.iter().zip(&out.views) {
            assert!(sp.n.dot(v) > 0.0);
        }
        // Curvature away from the contact with the table (z > 2 cm).
        let pts: Vec<&SurfacePoint> = out.points.iter().filter(|s| s.p.z > 0.02).collect();
        let k1 = median(pts.iter().map(|s| s.k1).collect());
        let k2 = median(pts.iter().map(|s| s.k2).collect());
        let want = 1.0 / r;
        assert!((k1 / want - 1.0).abs() < 0.25, "k1 {k1} want {want}");
        assert!((k2 / want - 1.0).abs() < 0.25, "k2 {k2} want {want}");
        assert!(out.points.iter().all(|s| s.k1 >= s.k2));
    }
}

#[test]
fn cylinder_normals_and_curvatures() {
    let r = 0.035;
    let h = 0.12;
    let cyl = Primitive::Cylinder {
        base: Vec3::zeros(),
        axis: Vec3::z(),
        radius: r,
        height: h,
    };
    let mut rig = Rig::new(60_000);
    for poses in [head_views(), three_views()] {
        let out = run(&mut rig, &[TABLE, cyl], &poses, 11, &SensorModel::CARMINE);
        let (err, n) = mean_normal_error(&out, &[cyl], 0.01);
        assert!(n > 1000, "only {n} cylinder points");
        assert!(err < 8.0, "mean normal error {err}°");
        // Side points whose neighbourhood lies on the side.
        let side: Vec<&SurfacePoint> = out
            .points
            .iter()
            .filter(|s| s.p.z > 0.02 && s.p.z < h - 0.02)
            .collect();
        assert!(side.len() > 500);
        let k1 = median(side.iter().map(|s| s.k1).collect());
        let k2 = median(side.iter().map(|s| s.k2).collect());
        let want = 1.0 / r;
        assert!((k1 / want - 1.0).abs() < 0.25, "k1 {k1} want {want}");
        assert!(k2.abs() < 0.25 * want, "k2 {k2}");
        // d1 goes around the cylinder, perpendicular to its axis.
        let along = median(side.iter().map(|s| s.d1.z.abs()).collect());
        assert!(along < 0.3, "median |d1·axis| {along}");
    }
}

#[test]
fn box_normals() {
    let bx = Primitive::Box {
        pose: Pose::from_parts(
            Vec3::new(0.0, 0.0, 0.05).into(),
            crate::math::Rot3::from_euler_angles(0.0, 0.0, 0.4),
        ),
        half: Vec3::new(0.05, 0.035, 0.05),
    };
    let mut rig = Rig::new(60_000);
    for poses in [head_views(), three_views()] {
        let out = run(&mut rig, &[TABLE, bx], &poses, 13, &SensorModel::CARMINE);
        let (err, n) = mean_normal_error(&out, &[bx], 0.01);
        assert!(n > 1000, "only {n} box points");
        assert!(err < 8.0, "mean normal error {err}°");
        // Face centres are flat.
        let top: Vec<&SurfacePoint> = out
            .points
            .iter()
            .filter(|s| s.p.z > 0.095 && s.p.xy().norm() < 0.015)
            .collect();
        assert!(!top.is_empty());
        let k1 = median(top.iter().map(|s| s.k1.abs()).collect());
        assert!(k1 < 5.0, "flat face |k1| {k1}");
    }
}

#[test]
fn ransac_recovers_a_tilted_table() {
    let n = Vec3::new(0.05, -0.03, 1.0).normalize();
    let table = Primitive::Plane {
        normal: n,
        offset: 0.02,
    };
    let bx = Primitive::Box {
        pose: Pose::translation(0.0, 0.0, 0.06),
        half: Vec3::new(0.04, 0.04, 0.05),
    };
    let mut rig = Rig::new(60_000);
    let out = run(
        &mut rig,
        &[table, bx],
        &head_views(),
        3,
        &SensorModel::CARMINE,
    );
    let pl = out.segs[0].0.table.plane;
    assert!(angle_deg(&pl.normal, &n) < 0.3, "normal {:?}", pl.normal);
    assert!((pl.offset - 0.02).abs() < 0.001, "offset {}", pl.offset);
    assert!(out.segs[0].0.table.rms < 0.003);
}

/// Fractions (table removed, object kept) against the renderer's labels.
fn score(seg: &(Segmentation, Vec<Label>, Vec<u8>, u16), width: usize) -> (f32, f32) {
    let (_, labels, truth, stride) = seg;
    let s = *stride as usize;
    let cols = width.div_ceil(s);
    let (mut tab, mut tab_kept, mut obj, mut obj_kept) = (0, 0, 0, 0);
    for (i, l) in labels
        .iter()
        .enumerate()
        .take(cols * (480usize.div_ceil(s)))
    {
        let (u, v) = ((i % cols) * s, (i / cols) * s);
        let t = truth[v * width + u];
        let kept = *l == Label::Object;
        match t {
            0 => {}
            1 => {
                tab += 1;
                tab_kept += kept as usize;
            }
            _ => {
                obj += 1;
                obj_kept += kept as usize;
            }
        }
    }
    (
        1.0 - tab_kept as f32 / tab.max(1) as f32,
        obj_kept as f32 / obj.max(1) as f32,
    )
}

#[test]
fn segmentation_removes_the_table_and_keeps_the_objects() {
    let prims = [
        TABLE,
        Primitive::Sphere {
            center: Vec3::new(-0.08, 0.05, 0.03),
            radius: 0.03,
        },
        Primitive::Cylinder {
            base: Vec3::new(0.06, -0.04, 0.0),
            axis: Vec3::z(),
            radius: 0.033,
            height: 0.115,
        },
        Primitive::Box {
            pose: Pose::translation(0.02, 0.09, 0.01),
            half: Vec3::new(0.05, 0.015, 0.01),
        },
    ];
    let mut rig = Rig::new(80_000);
    let out = run(&mut rig, &prims, &three_views(), 5, &SensorModel::CARMINE);
    for seg in &out.segs {
        let (removed, kept) = score(seg, 640);
        assert!(removed >= 0.99, "table removed {removed}");
        assert!(kept >= 0.98, "object kept {kept}");
    }
}

#[test]
fn merging_overlapping_views_does_not_duplicate_the_surface() {
    let bx = Primitive::Box {
        pose: Pose::translation(0.0, 0.0, 0.05),
        half: Vec3::new(0.05, 0.05, 0.05),
    };
    let t = Vec3::new(0.0, 0.0, 0.05);
    let a = view(t, 0.6, 0.8, 0.3);
    let b = view(t, 0.62, 0.78, 0.33);
    let mut rig = Rig::new(60_000);
    let one = run(&mut rig, &[TABLE, bx], &[a], 1, &SensorModel::IDEAL)
        .points
        .len();
    let same = run(&mut rig, &[TABLE, bx], &[a, a], 1, &SensorModel::IDEAL)
        .points
        .len();
    let near = run(&mut rig, &[TABLE, bx], &[a, b], 1, &SensorModel::IDEAL)
        .points
        .len();
    assert_eq!(one, same);
    assert!(near > one, "a second pose adds some new voxels");
    assert!((near as f32) < 1.3 * one as f32, "{near} vs {one}");
    // With noise the merged cloud stays within the same bound.
    let noisy1 = run(&mut rig, &[TABLE, bx], &[a], 2, &SensorModel::CARMINE)
        .points
        .len();
    let noisy2 = run(&mut rig, &[TABLE, bx], &[a, b], 2, &SensorModel::CARMINE)
        .points
        .len();
    assert!(
        (noisy2 as f32) < 1.6 * noisy1 as f32,
        "{noisy2} vs {noisy1}"
    );
}

#[test]
fn full_cloud_reports_drops_and_stays_usable() {
    let sphere = Primitive::Sphere {
        center: Vec3::new(0.0, 0.0, 0.05),
        radius: 0.05,
    };
    let cap = 500;
    let mut rig = Rig::new(cap);
    let out = run(
        &mut rig,
        &[TABLE, sphere],
        &head_views(),
        1,
        &SensorModel::CARMINE,
    );
    assert_eq!(out.points.len(), cap);
    assert!(out.dropped > 0);
    assert_eq!(out.report.points, cap);
    assert!(out.points.iter().all(|s| crate::math::is_finite3(&s.n)
        && (s.n.norm() - 1.0).abs() < 1e-3
        && s.k1.is_finite()));
}

#[test]
fn bad_frames_change_nothing() {
    let mut rig = Rig::new(10_000);
    let k = rig.k;
    let pose = head_views()[0];
    let sphere = Primitive::Sphere {
        center: Vec3::new(0.0, 0.0, 0.05),
        radius: 0.05,
    };
    let mut rng = crate::rng::Prng::new(1);
    render(
        &[TABLE, sphere],
        &k,
        &pose,
        &SensorModel::CARMINE,
        &mut rng,
        &mut rig.depth,
        &mut [],
    )
    .unwrap();
    let cfg = config();
    let mut cloud = ObjectCloud::new(&mut rig.cloud, &mut rig.table, 0.0015).unwrap();
    let mut scan = Scan::new(&mut rig.scan);
    let good = DepthFrame::new(DepthImage::new(640, 480, &rig.depth).unwrap(), k, pose).unwrap();
    integrate_frame(
        &good,
        ViewId(0),
        &cfg,
        None,
        &mut rng,
        &mut scan,
        &mut rig.labels,
        &mut rig.scratch,
        &mut cloud,
    )
    .unwrap();
    let before: Vec<CloudPoint> = cloud.points().to_vec();

    let zeros = vec![0u16; k.pixel_count()];
    let zero_frame = DepthFrame::new(DepthImage::new(640, 480, &zeros).unwrap(), k, pose).unwrap();
    let mut nan_pose = pose;
    nan_pose.translation.vector.z = f32::NAN;
    let nan_frame = DepthFrame {
        world_from_camera: nan_pose,
        ..good
    };
    let small = vec![5000u16; 320 * 240];
    let wrong_size = DepthFrame {
        image: DepthImage::new(320, 240, &small).unwrap(),
        ..good
    };
    // A frame whose points all lie outside the crop box: no table to find.
    let far = vec![13_000u16; k.pixel_count()];
    let up = look_at(
        Vec3::new(0.0, 0.0, 0.5),
        Vec3::new(0.0, 0.0, 2.0),
        Vec3::y(),
    );
    let far_frame = DepthFrame::new(DepthImage::new(640, 480, &far).unwrap(), k, up).unwrap();
    let cases = [
        (
            zero_frame,
            PerceptionError::Backproject(BackprojectError::NoValidPixels),
        ),
        (
            nan_frame,
            PerceptionError::Backproject(BackprojectError::NonFinitePose),
        ),
        (
            wrong_size,
            PerceptionError::Backproject(BackprojectError::SizeMismatch),
        ),
        (
            far_frame,
            PerceptionError::Segment(SegmentError::TooFewPoints),
        ),
    ];
    for (f, want) in cases {
        let e = integrate_frame(
            &f,
            ViewId(1),
            &cfg,
            None,
            &mut rng,
            &mut scan,
            &mut rig.labels,
            &mut rig.scratch,
            &mut cloud,
        );
        assert_eq!(e.unwrap_err(), want);
        assert_eq!(cloud.points(), &before[..]);
    }
}

#[test]
fn same_seed_same_cloud_bit_for_bit() {
    let prims = [
        TABLE,
        Primitive::Cylinder {
            base: Vec3::zeros(),
            axis: Vec3::z(),
            radius: 0.04,
            height: 0.1,
        },
    ];
    let mut rig = Rig::new(60_000);
    let a = run(&mut rig, &prims, &three_views(), 21, &SensorModel::CARMINE);
    let b = run(&mut rig, &prims, &three_views(), 21, &SensorModel::CARMINE);
    let c = run(&mut rig, &prims, &three_views(), 22, &SensorModel::CARMINE);
    assert_eq!(a.points, b.points);
    assert_eq!(
        a.segs.iter().map(|s| s.0).collect::<Vec<_>>(),
        b.segs.iter().map(|s| s.0).collect::<Vec<_>>()
    );
    assert_ne!(a.points, c.points);
}
