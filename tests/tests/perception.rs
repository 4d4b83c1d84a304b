//! Perception on the simulator: segmentation scored against the simulated
//! Carmine's per-pixel labels on all 14 built-in scenes, normals and curvatures
//! on sim-rendered analytic shapes, and the one-sidedness of a thin-walled
//! object's cloud.

use gazegrasp_core::math::{Aabb, Pose, Vec3};
use gazegrasp_core::perception::synthetic::Primitive;
use gazegrasp_core::perception::{
    BackprojectConfig, CloudPoint, FeatureConfig, IndexEntry, Label, ObjectCloud, PerceptionConfig,
    RayTable, Scan, SegmentConfig, SpatialIndex, ViewId, compute_features,
    features::build_feature_index, integrate_frame,
};
use gazegrasp_core::rng::Prng;
use gazegrasp_core::surface::SurfacePoint;
use gazegrasp_core::views::ViewSet;
use gazegrasp_sim::camera::{Carmine, CarmineConfig, RenderedFrame};
use gazegrasp_sim::mesh::{Mesh, cuboid, revolve};
use gazegrasp_sim::scene::{LABEL_TABLE, Scene, SceneObject, builtin_scene, builtin_scene_names};

fn crop() -> Aabb {
    Aabb::from_corners(Vec3::new(-0.25, -0.25, -0.03), Vec3::new(0.25, 0.25, 0.35))
}

fn config() -> PerceptionConfig {
    PerceptionConfig {
        backproject: BackprojectConfig::default(),
        segment: SegmentConfig::new(crop()),
    }
}

/// Storage for the pipeline at 640×480.
struct Rig {
    rays: Vec<[f32; 2]>,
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
    fn new() -> Rig {
        let n = 640 * 480;
        let cap = 200_000;
        Rig {
            rays: vec![[0.0; 2]; n],
            scan: vec![Vec3::zeros(); n],
            labels: vec![Label::NoReturn; n],
            scratch: vec![0.0; config().segment.scratch_len(640, 480)],
            cloud: vec![CloudPoint::EMPTY; cap],
            table: vec![0; (2 * cap).next_power_of_two()],
            starts: vec![0; SpatialIndex::starts_len_for(cap)],
            entries: vec![IndexEntry::default(); cap],
            features: vec![SurfacePoint::flat(Vec3::zeros(), Vec3::z()); cap],
        }
    }
}

/// Γ after the given frames, with features, plus each frame's labels.
struct Outcome {
    cloud: Vec<CloudPoint>,
    features: Vec<SurfacePoint>,
    labels: Vec<Vec<Label>>,
}

fn perceive(rig: &mut Rig, frames: &[RenderedFrame], seed: u64) -> Outcome {
    let cfg = config();
    let k = frames[0].intrinsics;
    let table = RayTable::build(&k, &mut rig.rays).unwrap();
    let mut cloud =
        ObjectCloud::new(&mut rig.cloud, &mut rig.table, ObjectCloud::DEFAULT_VOXEL).unwrap();
    let mut scan = Scan::new(&mut rig.scan);
    let mut labels = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        let mut rng = Prng::derive(seed, &[i as u64]);
        integrate_frame(
            &f.frame().unwrap(),
            ViewId(i as u16),
            &cfg,
            Some(&table),
            &mut rng,
            &mut scan,
            &mut rig.labels,
            &mut rig.scratch,
            &mut cloud,
        )
        .unwrap();
        labels.push(rig.labels[..scan.len()].to_vec());
    }
    let fcfg = FeatureConfig::default();
    let idx = build_feature_index(&cloud, &fcfg, &mut rig.starts, &mut rig.entries).unwrap();
    compute_features(&cloud, &idx, &fcfg, &mut rig.features).unwrap();
    Outcome {
        cloud: cloud.points().to_vec(),
        features: rig.features[..cloud.len()].to_vec(),
        labels,
    }
}

#[test]
fn segmentation_of_all_14_scenes_from_head_view_matches_sim_labels() {
    let cam = Carmine::new(CarmineConfig::vga()).unwrap();
    let head = *ViewSet::standard().head();
    let mut rig = Rig::new();
    let mut worst = (1.0f32, 1.0f32);
    let mut report = String::new();
    for (i, name) in builtin_scene_names().enumerate() {
        let scene = builtin_scene(name).unwrap();
        let f = cam.render(&scene, &head, 100 + i as u64, 0, true).unwrap();
        let out = perceive(&mut rig, std::slice::from_ref(&f), i as u64);
        let truth = f.labels.as_ref().unwrap();
        let (mut tab, mut tab_kept, mut obj, mut obj_kept) = (0usize, 0usize, 0usize, 0usize);
        for (l, &t) in out.labels[0].iter().zip(truth) {
            let kept = *l == Label::Object;
            if t == LABEL_TABLE {
                tab += 1;
                tab_kept += kept as usize;
            } else if t > LABEL_TABLE {
                obj += 1;
                obj_kept += kept as usize;
            }
        }
        assert!(obj > 500, "{name}: only {obj} object pixels in view");
        let removed = 1.0 - tab_kept as f32 / tab as f32;
        let kept = obj_kept as f32 / obj as f32;
        report += &format!(
            "{name}: table removed {removed:.4} ({tab_kept}/{tab} kept), object kept {kept:.4} ({obj_kept}/{obj})\n"
        );
        worst = (worst.0.min(removed), worst.1.min(kept));
        assert!(!out.cloud.is_empty());
    }
    println!("{report}");
    assert!(worst.0 >= 0.99, "table removal below 99%:\n{report}");
    assert!(worst.1 >= 0.98, "object points kept below 98%:\n{report}");
}

/// A sphere of radius r resting on the table, as a mesh of revolution.
fn sphere_mesh(r: f32) -> Mesh {
    let n = 64;
    let profile: Vec<[f32; 2]> = (0..=n)
        .map(|i| {
            let a = core::f32::consts::PI * i as f32 / n as f32;
            [r * a.sin(), r - r * a.cos()]
        })
        .collect();
    revolve(&profile, 128)
}

fn scene_of(name: &str, mesh: &Mesh) -> Scene {
    let mut s = Scene::new(name);
    s.add(SceneObject::from_mesh(name, mesh, Pose::identity(), 0.1).unwrap());
    s
}

fn mean_normal_error_deg(out: &Outcome, shape: &Primitive) -> (f32, usize) {
    let mut sum = 0.0;
    let mut n = 0;
    for sp in &out.features {
        let (d, nrm) = shape.nearest_surface(&sp.p);
        if d < 0.01 {
            sum += sp.n.dot(&nrm).clamp(-1.0, 1.0).acos().to_degrees();
            n += 1;
        }
    }
    (sum / n.max(1) as f32, n)
}

/// Angular error (degrees) of `n` at `p` against a box: near an edge, where
/// within the noise the point may belong to either face, the better of the
/// faces within 3 mm of the nearest one.
fn box_normal_error_deg(p: &Vec3, n: &Vec3, pose: &Pose, half: &Vec3) -> Option<f32> {
    let l = pose.inverse_transform_point(&(*p).into()).coords;
    let nl = pose.inverse_transform_vector(n);
    let mut faces = Vec::new();
    for k in 0..3 {
        for s in [-1.0f32, 1.0] {
            let mut q = l;
            q[k] = s * half[k];
            for j in 0..3 {
                if j != k {
                    q[j] = q[j].clamp(-half[j], half[j]);
                }
            }
            let mut fnrm = Vec3::zeros();
            fnrm[k] = s;
            faces.push(((q - l).norm(), fnrm));
        }
    }
    let dmin = faces.iter().map(|f| f.0).fold(f32::INFINITY, f32::min);
    if dmin > 0.01 {
        return None;
    }
    faces
        .iter()
        .filter(|f| f.0 <= dmin + 0.003)
        .map(|f| nl.dot(&f.1).clamp(-1.0, 1.0).acos().to_degrees())
        .reduce(f32::min)
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Frames of `scene` from views `ks` of Ξ with the full Carmine noise model.
fn frames(scene: &Scene, ks: &[usize], seed: u64) -> Vec<RenderedFrame> {
    let cam = Carmine::new(CarmineConfig::vga()).unwrap();
    let xi = ViewSet::standard();
    ks.iter()
        .enumerate()
        .map(|(i, &k)| {
            cam.render(scene, xi.get(k).unwrap(), seed, i as u64, false)
                .unwrap()
        })
        .collect()
}

const VIEWS: [&[usize]; 2] = [&[0], &[0, 20, 26]];

#[test]
fn normals_and_curvatures_on_sim_rendered_sphere() {
    let r = 0.045;
    let scene = scene_of("sphere", &sphere_mesh(r));
    let truth = Primitive::Sphere {
        center: Vec3::new(0.0, 0.0, r),
        radius: r,
    };
    let mut rig = Rig::new();
    for ks in VIEWS {
        let out = perceive(&mut rig, &frames(&scene, ks, 5), 5);
        let (err, n) = mean_normal_error_deg(&out, &truth);
        assert!(n > 1000, "{ks:?}: {n} points");
        assert!(err < 8.0, "{ks:?}: mean normal error {err}°");
        let upper: Vec<&SurfacePoint> = out.features.iter().filter(|s| s.p.z > 0.02).collect();
        let k1 = median(upper.iter().map(|s| s.k1).collect());
        let k2 = median(upper.iter().map(|s| s.k2).collect());
        let want = 1.0 / r;
        println!(
            "sphere {ks:?}: normal error {err:.2}°, median k1 {k1:.1} k2 {k2:.1}, want {want:.1}"
        );
        assert!(
            (k1 / want - 1.0).abs() < 0.25,
            "{ks:?}: k1 {k1} want {want}"
        );
        assert!(
            (k2 / want - 1.0).abs() < 0.25,
            "{ks:?}: k2 {k2} want {want}"
        );
    }
}

#[test]
fn normals_and_curvatures_on_sim_rendered_cylinder() {
    let (r, h) = (0.035, 0.12);
    let mesh = revolve(&[[0.0, 0.0], [r, 0.0], [r, h], [0.0, h]], 128);
    let scene = scene_of("cylinder", &mesh);
    let truth = Primitive::Cylinder {
        base: Vec3::zeros(),
        axis: Vec3::z(),
        radius: r,
        height: h,
    };
    let mut rig = Rig::new();
    for ks in VIEWS {
        let out = perceive(&mut rig, &frames(&scene, ks, 6), 6);
        let (err, n) = mean_normal_error_deg(&out, &truth);
        assert!(n > 1000, "{ks:?}: {n} points");
        assert!(err < 8.0, "{ks:?}: mean normal error {err}°");
        // head(Ξ) looks almost straight down: the side is past the maximum
        // incidence there; curvature is checked where the side is seen.
        if ks.len() == 1 {
            continue;
        }
        let side: Vec<&SurfacePoint> = out
            .features
            .iter()
            .filter(|s| s.p.z > 0.02 && s.p.z < h - 0.02 && s.p.xy().norm() > r - 0.005)
            .collect();
        assert!(side.len() > 300, "{ks:?}: {} side points", side.len());
        let k1 = median(side.iter().map(|s| s.k1).collect());
        let k2 = median(side.iter().map(|s| s.k2).collect());
        let want = 1.0 / r;
        println!(
            "cylinder {ks:?}: normal error {err:.2}°, side median k1 {k1:.1} k2 {k2:.1}, want {want:.1}, 0"
        );
        assert!(
            (k1 / want - 1.0).abs() < 0.25,
            "{ks:?}: k1 {k1} want {want}"
        );
        assert!(k2.abs() < 0.25 * want, "{ks:?}: k2 {k2}");
    }
}

#[test]
fn normals_on_sim_rendered_box() {
    let half = Vec3::new(0.05, 0.035, 0.04);
    let mesh = cuboid(
        Vec3::new(-half.x, -half.y, 0.0),
        Vec3::new(half.x, half.y, 2.0 * half.z),
    );
    let scene = scene_of("box", &mesh);
    let truth_pose = Pose::translation(0.0, 0.0, half.z);
    let mut rig = Rig::new();
    for ks in VIEWS {
        let out = perceive(&mut rig, &frames(&scene, ks, 7), 7);
        let errs: Vec<f32> = out
            .features
            .iter()
            .filter_map(|s| box_normal_error_deg(&s.p, &s.n, &truth_pose, &half))
            .collect();
        let err = errs.iter().sum::<f32>() / errs.len().max(1) as f32;
        println!(
            "box {ks:?}: normal error {err:.2}° over {} points",
            errs.len()
        );
        assert!(errs.len() > 1000, "{ks:?}: {} points", errs.len());
        assert!(err < 8.0, "{ks:?}: mean normal error {err}°");
    }
}

/// The glass2 tumbler: outer radius 31 → 37.5 mm over 120 mm, 1.6 mm wall.
fn glass_outer_radius(z: f32) -> f32 {
    0.031 + (0.0375 - 0.031) * z / 0.12
}

#[test]
fn thin_walled_glass_seen_from_one_side_gives_a_one_sided_cloud() {
    let scene = builtin_scene("glass2").unwrap();
    // One side: views whose cameras all lie on the same side of the glass.
    let xi = ViewSet::standard();
    let side: Vec<usize> = (0..xi.len())
        .filter(|&k| {
            let e = xi.get(k).unwrap().translation.vector;
            e.x > 0.2 && e.y.abs() < 0.5 * e.x && e.z < 0.6
        })
        .take(3)
        .collect();
    assert!(!side.is_empty());
    let toward = {
        let e = xi.get(side[0]).unwrap().translation.vector;
        Vec3::new(e.x, e.y, 0.0).normalize()
    };
    // Radial wall thickness: 1.6 mm normal to a wall sloping 6.5 mm per 120 mm.
    let wall = 0.0016 * (1.0f32 + (0.0065f32 / 0.12).powi(2)).sqrt();
    let cam = Carmine::new(CarmineConfig::vga().noise_free()).unwrap();
    let clean: Vec<RenderedFrame> = side
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            cam.render(&scene, xi.get(k).unwrap(), 1, i as u64, false)
                .unwrap()
        })
        .collect();
    let mut rig = Rig::new();
    let out = perceive(&mut rig, &clean, 1);
    let (mut near_outer, mut near_inner, mut far_outer, mut far_inner) = (0, 0, 0, 0);
    for c in &out.cloud {
        if c.p.z < 0.012 || c.p.z > 0.115 {
            continue; // base and rim
        }
        let radial = Vec3::new(c.p.x, c.p.y, 0.0);
        let off = radial.norm() - glass_outer_radius(c.p.z);
        let outer = off.abs() < 0.5 * wall;
        let inner = (off + wall).abs() < 0.5 * wall;
        if radial.dot(&toward) > 0.0 {
            near_outer += outer as usize;
            near_inner += inner as usize;
        } else {
            far_outer += outer as usize;
            far_inner += inner as usize;
        }
    }
    println!(
        "near: outer {near_outer} inner {near_inner}; far: outer {far_outer} inner {far_inner}"
    );
    // The near wall is seen from outside, the far wall from inside, through the
    // opening; the back of either wall never appears.
    assert!(near_outer > 1000 && far_inner > 500);
    assert!(near_inner * 100 < near_outer, "near wall has a back side");
    assert!(far_outer * 100 < far_inner, "far wall has a back side");
    // Normals face the cameras: out of the glass on the near wall, into it on
    // the far wall.
    let (mut ok, mut total) = (0, 0);
    for s in &out.features {
        if s.p.z < 0.02 || s.p.z > 0.1 {
            continue;
        }
        let radial = Vec3::new(s.p.x, s.p.y, 0.0).normalize();
        let sign = if radial.dot(&toward) > 0.0 { 1.0 } else { -1.0 };
        total += 1;
        ok += (sign * s.n.dot(&radial) > 0.5) as usize;
    }
    assert!(
        ok as f32 > 0.95 * total as f32,
        "{ok}/{total} normals face the cameras"
    );

    // With the full noise model the far wall is still the inner surface: its
    // mean radial offset sits a wall thickness inside the outer surface.
    let noisy = frames(&scene, &side, 2);
    let out = perceive(&mut rig, &noisy, 2);
    let (mut near, mut nn, mut far, mut nf) = (0.0f64, 0, 0.0f64, 0);
    for c in &out.cloud {
        if c.p.z < 0.02 || c.p.z > 0.11 {
            continue;
        }
        let radial = Vec3::new(c.p.x, c.p.y, 0.0);
        let off = (radial.norm() - glass_outer_radius(c.p.z)) as f64;
        if off.abs() > 0.006 {
            continue;
        }
        if radial.dot(&toward) > 0.0 {
            near += off;
            nn += 1;
        } else {
            far += off;
            nf += 1;
        }
    }
    let (near, far) = (near / nn as f64, far / nf as f64);
    println!("noisy mean radial offset: near {near:.5} m, far {far:.5} m");
    assert!(near.abs() < 0.5 * wall as f64, "near wall offset {near}");
    assert!(
        (far + wall as f64).abs() < 0.5 * wall as f64,
        "far wall offset {far}"
    );
}
