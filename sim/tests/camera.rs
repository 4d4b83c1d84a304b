//! The simulated Carmine against its noise model, determinism, thin walls, and
//! visibility of every built-in scene from Ξ.

use gazegrasp_core::camera::Intrinsics;
use gazegrasp_core::depth::units_to_metres;
use gazegrasp_core::math::{Point3, Pose, Vec3, look_at};
use gazegrasp_core::views::ViewSet;
use gazegrasp_sim::camera::{
    Carmine, CarmineConfig, NoiseModel, axial_sigma_m, lateral_sigma_px, render,
};
use gazegrasp_sim::mesh::Mesh;
use gazegrasp_sim::scene::{
    LABEL_NONE, LABEL_TABLE, Scene, SceneObject, builtin_scene, builtin_scene_names, object_label,
};

/// A scene holding only a 4 × 4 m plane through (0, 0, z0) whose normal is
/// tilted by `theta` about the camera's y axis (camera at the origin looking
/// along +z).
fn tilted_plane(z0: f32, theta: f32) -> Scene {
    let mut m = Mesh::new();
    let h = 2.0;
    for (x, y) in [(-h, -h), (h, -h), (h, h), (-h, h)] {
        m.vertices.push(Point3::new(x, y, 0.0));
    }
    m.triangles = vec![[0, 1, 2], [0, 2, 3]];
    // Plane z = 0 in its frame, rotated so its normal is tilted by theta.
    let rot = nalgebra::UnitQuaternion::from_axis_angle(&Vec3::y_axis(), theta);
    let pose = Pose::from_parts(Vec3::new(0.0, 0.0, z0).into(), rot);
    let mut s = Scene::new("plane");
    s.table = None;
    s.add(SceneObject::from_mesh("plane", &m, pose, 1.0).unwrap());
    s
}

/// The true (noise-free) depth and incidence angle of pixel (u, v).
fn truth(s: &Scene, k: &Intrinsics, u: f32, v: f32) -> (f32, f32) {
    let r = k.ray(u, v);
    let d = r.normalize();
    let hit = s.cast_ray(&Point3::origin(), &d, 10.0).unwrap();
    (hit.t / r.norm(), hit.normal.dot(&d).abs().acos())
}

/// Pixels of a centred window of half-size `half`.
fn window(k: &Intrinsics, half: i32) -> impl Iterator<Item = (usize, usize)> {
    let (cu, cv) = (k.cx.round() as i32, k.cy.round() as i32);
    (-half..half)
        .flat_map(move |dv| (-half..half).map(move |du| ((cu + du) as usize, (cv + dv) as usize)))
}

#[test]
fn axial_noise_matches_nguyen_within_10_percent() {
    let mut cfg = CarmineConfig::vga();
    cfg.noise = NoiseModel {
        axial: true,
        lateral: false,
        quantisation: false,
        ..NoiseModel::CARMINE
    };
    cfg.max_incidence_rad = 85f32.to_radians();
    let k = cfg.intrinsics;
    for &z0 in &[0.5f32, 0.9, 1.3] {
        for &deg in &[0.0f32, 40.0, 70.0] {
            let s = tilted_plane(z0, deg.to_radians());
            let f = render(&s, &cfg, &Pose::identity(), 11, 0, false).unwrap();
            let (mut n, mut e2, mut s2, mut norm2) = (0usize, 0.0f64, 0.0f64, 0.0f64);
            for (u, v) in window(&k, 50) {
                let d = f.depth[v * k.width as usize + u];
                let (zt, th) = truth(&s, &k, u as f32, v as f32);
                if d == 0 || !(0.35..=1.4).contains(&zt) {
                    continue;
                }
                let e = (units_to_metres(d) - zt) as f64;
                let sig = axial_sigma_m(zt, th) as f64;
                n += 1;
                e2 += e * e;
                s2 += sig * sig;
                norm2 += (e / sig) * (e / sig);
            }
            assert!(n > 5000, "z {z0} θ {deg}: only {n} pixels");
            let measured = (e2 / n as f64).sqrt();
            let model = (s2 / n as f64).sqrt();
            let ratio = measured / model;
            let nstd = (norm2 / n as f64).sqrt();
            assert!(
                (ratio - 1.0).abs() < 0.10 && (nstd - 1.0).abs() < 0.10,
                "z {z0} θ {deg}: σ measured {measured:.5} model {model:.5} (normalised {nstd:.3})"
            );
        }
    }
}

#[test]
fn lateral_noise_matches_nguyen_within_10_percent() {
    // An undistorted camera so that on a plane tilted about y the depth depends
    // on u only: a lateral offset du shows up as dz = (∂z/∂u)·du.
    let mut cfg = CarmineConfig::vga();
    cfg.intrinsics = Intrinsics::ideal(640, 480, 574.0);
    cfg.noise = NoiseModel {
        axial: false,
        lateral: true,
        quantisation: false,
        ..NoiseModel::CARMINE
    };
    let k = cfg.intrinsics;
    let z0 = 0.8;
    for &deg in &[30.0f32, 50.0, 65.0] {
        let s = tilted_plane(z0, deg.to_radians());
        let f = render(&s, &cfg, &Pose::identity(), 5, 0, false).unwrap();
        let (mut n, mut du2, mut s2) = (0usize, 0.0f64, 0.0f64);
        for (u, v) in window(&k, 40) {
            let d = f.depth[v * k.width as usize + u];
            if d == 0 {
                continue;
            }
            let (zt, th) = truth(&s, &k, u as f32, v as f32);
            let (zl, _) = truth(&s, &k, u as f32 - 0.5, v as f32);
            let (zr, _) = truth(&s, &k, u as f32 + 0.5, v as f32);
            let g = (zr - zl) as f64; // ∂z/∂u per pixel
            let du = (units_to_metres(d) - zt) as f64 / g;
            let sig = lateral_sigma_px(th) as f64;
            n += 1;
            du2 += du * du;
            s2 += sig * sig;
        }
        assert!(n > 5000);
        let measured = (du2 / n as f64).sqrt();
        let model = (s2 / n as f64).sqrt();
        assert!(
            (measured / model - 1.0).abs() < 0.10,
            "θ {deg}: σL measured {measured:.3} px, model {model:.3} px"
        );
    }
}

#[test]
fn no_return_beyond_max_incidence_or_range() {
    let cfg = CarmineConfig::vga().noise_free();
    let k = cfg.intrinsics;
    // A plane at 80° incidence: no returns at the centre.
    let s = tilted_plane(0.8, 80f32.to_radians());
    let f = render(&s, &cfg, &Pose::identity(), 0, 0, true).unwrap();
    for (u, v) in window(&k, 10) {
        assert_eq!(f.depth[v * 640 + u], 0);
        assert_eq!(f.label(u, v), LABEL_NONE);
    }
    // Head-on planes: inside the range a return, outside none.
    for (z0, want) in [(0.3f32, false), (0.5, true), (1.35, true), (1.5, false)] {
        let s = tilted_plane(z0, 0.0);
        let f = render(&s, &cfg, &Pose::identity(), 0, 0, false).unwrap();
        let d = f.depth[244 * 640 + 322];
        assert_eq!(d != 0, want, "z {z0}: {d}");
        if want {
            assert!((units_to_metres(d) - z0).abs() < 1.5e-4);
        }
    }
}

#[test]
fn frames_are_deterministic_per_seed_and_thread_count() {
    let s = builtin_scene("mug1").unwrap();
    let xi = ViewSet::standard();
    let pose = *xi.get(5).unwrap();
    let cfg = CarmineConfig::vga();
    let a = render(&s, &cfg, &pose, 7, 0, true).unwrap();
    let b = render(&s, &cfg, &pose, 7, 0, true).unwrap();
    assert_eq!(a, b);
    let c = render(&s, &cfg, &pose, 8, 0, true).unwrap();
    assert_ne!(a.depth, c.depth);
    let d = render(&s, &cfg, &pose, 7, 1, true).unwrap();
    assert_ne!(a.depth, d.depth, "a new frame draws new noise");
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let t = pool.install(|| render(&s, &cfg, &pose, 7, 0, true).unwrap());
        assert_eq!(a, t, "{threads} threads");
    }
}

#[test]
fn noise_free_frame_matches_the_ray_cast_exactly() {
    let s = builtin_scene("coke").unwrap();
    let xi = ViewSet::standard();
    let pose = *xi.head();
    let cfg = CarmineConfig::vga().noise_free();
    let f = render(&s, &cfg, &pose, 1, 0, true).unwrap();
    let k = cfg.intrinsics;
    let o = Point3::from(pose.translation.vector);
    let mut checked = 0;
    for v in (0..480).step_by(7) {
        for u in (0..640).step_by(7) {
            let r = k.ray(u as f32, v as f32);
            let hit = s.cast_ray(&o, &(pose.rotation * r.normalize()), 5.0);
            let d = f.depth[v * 640 + u];
            if let (Some(h), true) = (hit, d != 0) {
                assert!((units_to_metres(d) - h.t / r.norm()).abs() <= 0.5e-4 + 1e-6);
                assert_eq!(f.label(u, v), h.label);
                checked += 1;
            }
        }
    }
    assert!(checked > 3000);
}

#[test]
fn thin_walled_glass_seen_from_one_side_shows_only_the_near_wall() {
    let s = builtin_scene("glass2").unwrap();
    let outer_r = |z: f32| 0.031 + (0.0375 - 0.031) * z / 0.120;
    // A horizontal view from +x at mid height: nothing inside is visible.
    let pose = look_at(
        Vec3::new(0.6, 0.0, 0.06),
        Vec3::new(0.0, 0.0, 0.06),
        Vec3::z(),
    );
    for noise in [false, true] {
        let cfg = if noise {
            CarmineConfig::vga()
        } else {
            CarmineConfig::vga().noise_free()
        };
        let f = render(&s, &cfg, &pose, 3, 0, true).unwrap();
        let k = cfg.intrinsics;
        let mut n = 0;
        for v in 0..480 {
            for u in 0..640 {
                if f.label(u, v) != object_label(0) {
                    continue;
                }
                let z = units_to_metres(f.depth[v * 640 + u]);
                let p = pose * Point3::from(k.unproject(u as f32, v as f32, z));
                n += 1;
                // Near side only: incidence ≤ 75° keeps x ≥ r·cos 75° ≈ 8 mm;
                // with noise (σz ≈ 3 mm at grazing incidence) the far wall
                // (x ≤ −8 mm) must still never appear.
                let min_x = if noise { -0.008 } else { 0.005 };
                assert!(p.x > min_x, "point from the far side: {p:?}");
                if !noise {
                    let r = p.coords.xy().norm();
                    assert!(
                        (r - outer_r(p.z)).abs() < 4e-4,
                        "point not on the outer wall: r {r} at z {}",
                        p.z
                    );
                }
            }
        }
        assert!(n > 1000, "glass barely visible: {n}");
    }
    // From head(Ξ), above: the outer surface of the far wall stays hidden —
    // every object point is the near wall's outside, the rim, or the inside.
    let xi = ViewSet::standard();
    let pose = *xi.head();
    let cam = pose.translation.vector;
    let cfg = CarmineConfig::vga().noise_free();
    let f = render(&s, &cfg, &pose, 3, 0, true).unwrap();
    let k = cfg.intrinsics;
    for v in 0..480 {
        for u in 0..640 {
            if f.label(u, v) != object_label(0) {
                continue;
            }
            let z = units_to_metres(f.depth[v * 640 + u]);
            let p = pose * Point3::from(k.unproject(u as f32, v as f32, z));
            let radial = Vec3::new(p.x, p.y, 0.0);
            let on_outer = (radial.norm() - outer_r(p.z)).abs() < 4e-4 && p.z < 0.1195;
            let toward_cam = radial.dot(&(cam - p.coords)) > 0.0;
            assert!(!on_outer || toward_cam, "far outer wall visible at {p:?}");
        }
    }
}

#[test]
fn every_builtin_is_visible_from_head_and_most_views() {
    let xi = ViewSet::standard();
    // Half resolution keeps this test quick; visibility does not depend on it.
    let cam = Carmine::new(CarmineConfig::qvga()).unwrap();
    let mut names = 0;
    for name in builtin_scene_names() {
        names += 1;
        let s = builtin_scene(name).unwrap();
        let mut seen = 0;
        for (k, pose) in xi.poses().iter().enumerate() {
            let f = cam.render(&s, pose, 2, k as u64, true).unwrap();
            let labels = f.labels.as_ref().unwrap();
            let obj = labels.iter().filter(|&&l| l == object_label(0)).count();
            let table = labels.iter().filter(|&&l| l == LABEL_TABLE).count();
            if k == 0 {
                assert!(obj > 100, "{name}: only {obj} object pixels from head(Ξ)");
                assert!(table > 10_000, "{name}: table barely visible from head");
            }
            if obj > 100 {
                seen += 1;
            }
        }
        assert!(seen >= 32, "{name}: visible from only {seen} of 34 views");
    }
    assert_eq!(names, 14);
}

/// A 0.1 m cube whose top is 0.6 m in front of a camera at `camera`,
/// standing on a plane 0.7 m away (in the camera's frame: the camera looks
/// along +z, the plane faces it).
fn cube_on_plane(camera: &Pose) -> Scene {
    let mut s = Scene::new("cube on plane");
    s.table = None;
    let plane = gazegrasp_sim::mesh::cuboid(Vec3::new(-1.0, -1.0, 0.7), Vec3::new(1.0, 1.0, 0.72));
    let cube =
        gazegrasp_sim::mesh::cuboid(Vec3::new(-0.05, -0.05, 0.6), Vec3::new(0.05, 0.05, 0.7));
    s.add(SceneObject::from_mesh("plane", &plane, *camera, 1.0).unwrap());
    s.add(SceneObject::from_mesh("cube", &cube, *camera, 1.0).unwrap());
    s
}

#[test]
fn the_projector_shadows_the_plane_beside_the_cube_on_the_side_away_from_it() {
    // At the origin, and moved and turned (rolled half a turn about its
    // optical axis, so its +x, where the projector is, points along world −x).
    let moved = Pose::from_parts(
        Vec3::new(0.3, -0.2, 0.1).into(),
        nalgebra::UnitQuaternion::from_euler_angles(0.2, -0.1, core::f32::consts::PI),
    );
    for camera in [Pose::identity(), moved] {
        let s = cube_on_plane(&camera);
        let cfg = CarmineConfig::vga().noise_free();
        let lit = render(&s, &cfg, &camera, 1, 0, false).unwrap();
        let shadowed = render(&s, &cfg.with_projector_shadows(), &camera, 1, 0, false).unwrap();
        let k = cfg.intrinsics;
        // In the camera's frame: the projector at x = 0.075 m sees past the
        // cube's −x top edge (x −0.05 at z 0.6) onto the plane from
        // x = 0.075 − 0.125 · 0.7/0.6 ≈ −0.0708 m outward; the camera sees the
        // plane from −0.05 · 0.7/0.6 ≈ −0.0583 m outward. Between the two the
        // plane is seen but not lit. On the +x side the projector sees all
        // the camera sees.
        let (mut near_side, mut far_side, mut elsewhere) = ([0usize; 2], [0usize; 2], 0usize);
        let o = Point3::from(camera.translation.vector);
        for v in 0..k.height as usize {
            for u in 0..k.width as usize {
                let r = k.ray(u as f32, v as f32).normalize();
                let Some(hit) = s.cast_ray(&o, &(camera.rotation * r), 5.0) else {
                    continue;
                };
                let p = r * hit.t;
                let i = v * k.width as usize + u;
                let (a, b) = (lit.depth[i] != 0, shadowed.depth[i] != 0);
                let on_plane = (p.z - 0.7).abs() < 1e-3;
                if on_plane && p.y.abs() < 0.04 {
                    if (-0.069..-0.060).contains(&p.x) {
                        near_side[0] += a as usize;
                        near_side[1] += b as usize;
                        continue;
                    }
                    if (0.060..0.069).contains(&p.x) {
                        far_side[0] += a as usize;
                        far_side[1] += b as usize;
                        continue;
                    }
                }
                // Nowhere else does the projector's shadow fall (its edges
                // and the strip's ends are left out above).
                if a && !b && !(on_plane && (-0.072..-0.057).contains(&p.x)) {
                    elsewhere += 1;
                }
            }
        }
        assert!(
            near_side[0] > 200,
            "the strip is seen without shadows: {near_side:?}"
        );
        assert_eq!(near_side[1], 0, "the strip beside the cube is in shadow");
        assert!(
            far_side[0] > 200 && far_side[1] == far_side[0],
            "{far_side:?}"
        );
        assert_eq!(elsewhere, 0);
        // Nothing is returned with shadows that was not returned without.
        assert!(
            lit.depth
                .iter()
                .zip(&shadowed.depth)
                .all(|(a, b)| *b == 0 || a == b)
        );
    }
}

#[test]
fn a_surface_facing_away_from_the_projector_is_dark() {
    // A plane through (0, 0, 0.8) tilted 80° about the camera's y axis: the
    // camera sees it at about 80° incidence (under an 85° limit). It crosses
    // z = 0 at x ≈ −0.14 m, so a projector 0.3 m along −x sees its back —
    // its own ray meets the plane only at the point itself, so only the
    // facing test can darken it — and one 0.3 m along +x lights it.
    let s = tilted_plane(0.8, -80f32.to_radians());
    let mut cfg = CarmineConfig::vga().noise_free();
    cfg.max_incidence_rad = 85f32.to_radians();
    let count = |b: f32| {
        let c = CarmineConfig {
            projector_baseline_m: b,
            ..cfg
        };
        let f = render(&s, &c, &Pose::identity(), 1, 0, false).unwrap();
        f.depth.iter().filter(|d| **d != 0).count()
    };
    let (none, plus, minus) = (count(0.0), count(0.3), count(-0.3));
    assert!(none > 10_000, "{none}");
    assert_eq!(minus, 0, "seen from behind by the projector");
    assert!(plus > none / 2, "{plus} of {none}");
    // A baseline that is not a number is refused.
    assert!(
        Carmine::new(CarmineConfig {
            projector_baseline_m: f32::NAN,
            ..cfg
        })
        .is_err()
    );
}
