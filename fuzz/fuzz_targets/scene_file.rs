//! Scene files (`gazegrasp_sim::scene_file::parse_scene`: TOML, with OBJ and
//! STL meshes) on arbitrary text.
//!
//! The input is the TOML text, optionally followed by a NUL byte and the
//! bytes of a mesh, written to `m.obj` and `m.stl` beside the scene file.
//! The sample scene's meshes (`meshes/wedge.obj`, `meshes/pyramid.stl`) are
//! there too. A scene naming any other mesh path is skipped, so the fuzzer
//! never makes the loader read arbitrary files (`/dev/zero`, …).
//!
//! Oracles: no panic (parsing, building the objects' BVHs, and casting rays
//! into the scene); an accepted scene has a finite table of positive size
//! and at least one object, each with a finite pose, a positive finite mass
//! and a finite world box; rays cast into it report finite hits with unit
//! normals; every error formats.
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use gazegrasp_core::math::{Point3, Vec3};
use gazegrasp_sim::scene_file::parse_scene;
use libfuzzer_sys::fuzz_target;

const MESHES: [&str; 4] = ["m.obj", "m.stl", "meshes/wedge.obj", "meshes/pyramid.stl"];
/// Objects per scene at most (each builds a BVH).
const MAX_OBJECTS: usize = 6;

fn dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("gazegrasp-fuzz-scene-{}", std::process::id()));
        std::fs::create_dir_all(d.join("meshes")).expect("temp dir");
        std::fs::write(
            d.join("meshes/wedge.obj"),
            include_bytes!("../../sim/scenes/meshes/wedge.obj"),
        )
        .expect("fixture");
        std::fs::write(
            d.join("meshes/pyramid.stl"),
            include_bytes!("../../sim/scenes/meshes/pyramid.stl"),
        )
        .expect("fixture");
        d
    })
}

/// True when every object names a fixture mesh (or none) and there are few.
fn safe(text: &str) -> bool {
    let Ok(doc) = toml::from_str::<toml::Table>(text) else {
        // parse_scene fails on the syntax before it reads any file.
        return true;
    };
    let Some(objects) = doc.get("object") else {
        return true;
    };
    let Some(objects) = objects.as_array() else {
        return true;
    };
    objects.len() <= MAX_OBJECTS
        && objects.iter().all(|o| match o.get("mesh") {
            None => true,
            Some(m) => m.as_str().is_some_and(|m| MESHES.contains(&m)),
        })
}

fuzz_target!(|data: &[u8]| {
    let (text, mesh) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], Some(&data[i + 1..])),
        None => (data, None),
    };
    let Ok(text) = std::str::from_utf8(text) else {
        return;
    };
    if !safe(text) {
        return;
    }
    let d = dir();
    let mesh = mesh.unwrap_or(b"");
    std::fs::write(d.join("m.obj"), mesh).expect("write m.obj");
    std::fs::write(d.join("m.stl"), mesh).expect("write m.stl");
    let scene = match parse_scene(&d.join("scene.toml"), text) {
        Ok(s) => s,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    let t = scene.table.expect("scene files always have a table");
    assert!(t.height.is_finite() && t.centre.iter().all(|c| c.is_finite()));
    assert!(t.size.iter().all(|s| s.is_finite() && *s > 0.0), "{t:?}");
    assert!(!scene.objects.is_empty());
    for o in &scene.objects {
        let p = o.pose();
        assert!(
            p.translation.vector.iter().all(|v| v.is_finite())
                && p.rotation.coords.iter().all(|v| v.is_finite()),
            "{o:?}"
        );
        assert!(o.mass_kg.is_finite() && o.mass_kg > 0.0, "{o:?}");
        let b = o.world_aabb();
        assert!(
            b.min.iter().chain(b.max.iter()).all(|v| v.is_finite()),
            "{o:?}: world box {b:?}"
        );
        // Rays down through the box centre and sideways through it.
        let c = (b.min + b.max) * 0.5;
        for (origin, dir) in [
            (Point3::new(c.x, c.y, b.max.z + 1.0), -Vec3::z()),
            (Point3::new(b.min.x - 1.0, c.y, c.z), Vec3::x()),
        ] {
            if let Some(h) = scene.cast_ray(&origin, &dir, 1.0e3) {
                assert!(h.t.is_finite() && h.t >= 0.0, "{h:?}");
                assert!((h.normal.norm() - 1.0).abs() < 1e-3, "{h:?}");
            }
        }
    }
});
