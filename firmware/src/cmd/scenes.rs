//! `gazegrasp scenes`: lists the built-in scenes — the paper's 14 test objects,
//! each resting alone at the workspace centre, with their sizes and masses,
//! and the analytic scenes of `sim::analytic`.

use anyhow::Result;
use gazegrasp_sim::analytic::SCENES;
use gazegrasp_sim::objects::BUILTIN_OBJECTS;

/// Arguments of `gazegrasp scenes`.
#[derive(clap::Args, Debug)]
pub struct ScenesArgs {}

/// Prints the table of built-in scenes.
pub fn run(_a: &ScenesArgs) -> Result<()> {
    outln!(
        "{:<12} {:>17}  {:>9}  {:>9}  description",
        "name",
        "size x×y×z (mm)",
        "wall (mm)",
        "mass (kg)"
    );
    for o in &BUILTIN_OBJECTS {
        let [x, y, z] = o.dims_mm;
        let wall = o.wall_mm.map_or("solid".to_string(), |w| format!("{w:.1}"));
        outln!(
            "{:<12} {:>17}  {:>9}  {:>9.2}  {}",
            o.name,
            format!("{x:.0} × {y:.0} × {z:.0}"),
            wall,
            o.mass_kg,
            o.description
        );
    }
    for name in SCENES {
        outln!("{name:<12} analytic, exact (no noise), one fixed view: the octree benchmark scene");
    }
    outln!(
        "\nScene files (*.toml, sim/src/scene_file.rs) place OBJ/STL meshes or built-ins on the table; \
         e.g. sim/scenes/sample.toml."
    );
    Ok(())
}

/// Renders view `view` of Ξ of a simulated scene (a built-in name or a scene
/// file) for `gazegrasp scan`: the intrinsics, the camera pose and the depth
/// image (100 µm units), rendered by the simulated camera `camera`.
pub fn render_sim_scan(
    scene: &str,
    view: usize,
    seed: u64,
    camera: gazegrasp_sim::camera::CarmineConfig,
) -> Result<(
    gazegrasp_core::camera::Intrinsics,
    gazegrasp_core::math::Pose,
    Vec<u16>,
)> {
    use anyhow::anyhow;
    use gazegrasp_sim::capture::CaptureError;
    let s = gazegrasp_sim::capture::load_scene(scene).map_err(|e| match e {
        CaptureError::UnknownScene(_) => anyhow!("{e}; analytic scenes: {}", SCENES.join(", ")),
        e => anyhow!("{e}"),
    })?;
    let f = gazegrasp_sim::capture::capture_view_with(&s, view, seed, &camera)
        .map_err(|e| anyhow!("{e}"))?;
    Ok((f.intrinsics, f.world_from_camera, f.depth))
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazegrasp_sim::camera::CarmineConfig;

    fn exact() -> CarmineConfig {
        CarmineConfig::vga().noise_free()
    }

    #[test]
    fn sim_scan_renders_views_and_rejects_bad_ones() {
        let (k, pose, depth) = render_sim_scan("coke", 3, 1, exact()).unwrap();
        assert_eq!(depth.len(), k.pixel_count());
        assert_eq!(
            pose,
            *gazegrasp_core::views::ViewSet::standard().get(3).unwrap()
        );
        assert!(depth.iter().filter(|&&d| d != 0).count() > 100_000);
        let e = render_sim_scan("coke", 34, 1, exact())
            .unwrap_err()
            .to_string();
        assert!(e.contains("view 34"), "{e}");
        let e = render_sim_scan("teapot", 0, 1, exact())
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown scene"), "{e}");
    }

    #[test]
    fn scan_writes_view_k_of_a_simulated_scene() {
        use crate::cmd::cloud::Noise;
        use crate::cmd::scan::{ScanArgs, ScanDir, run};
        let out = std::env::temp_dir().join(format!("gazegrasp-simscan-{}", std::process::id()));
        let args = ScanArgs {
            out: out.clone(),
            scene: "mug1".into(),
            seed: 5,
            view: Some(7),
            noise: Some(Noise::On),
            shadows: None,
            decimate: 1,
        };
        run(&args).unwrap();
        let dir = ScanDir::load(&out).unwrap();
        let frame = dir.frame().unwrap();
        let want = *gazegrasp_core::views::ViewSet::standard().get(7).unwrap();
        let got = frame.world_from_camera;
        assert!((got.translation.vector - want.translation.vector).norm() < 1e-5);
        // The written image is the rendered frame, bit for bit.
        let (_, _, depth) = render_sim_scan("mug1", 7, 5, CarmineConfig::vga()).unwrap();
        assert_eq!(frame.image.data(), &depth[..]);
        // The analytic scene has no views or noise.
        let bad = ScanArgs {
            scene: "box-on-table".into(),
            view: Some(1),
            noise: None,
            ..args.clone()
        };
        assert!(run(&bad).unwrap_err().to_string().contains("analytic"));
        let bad = ScanArgs {
            scene: "box-on-table".into(),
            view: None,
            noise: None,
            shadows: Some(Noise::On),
            ..args.clone()
        };
        assert!(run(&bad).unwrap_err().to_string().contains("--shadows on"));
        // With the projector's shadows (and no noise, so that the pixels
        // left draw the same): the exact frame less the shadowed pixels.
        let shadowed = ScanArgs {
            noise: Some(Noise::Off),
            shadows: Some(Noise::On),
            ..args
        };
        run(&shadowed).unwrap();
        let dir = ScanDir::load(&out).unwrap();
        let dark = dir.frame().unwrap();
        let (_, _, lit) = render_sim_scan("mug1", 7, 5, exact()).unwrap();
        let dark = dark.image.data();
        let lost = lit
            .iter()
            .zip(dark)
            .filter(|(a, b)| **a != 0 && **b == 0)
            .count();
        assert!(lost > 300, "{lost} pixels shadowed");
        assert!(lit.iter().zip(dark).all(|(a, b)| *b == 0 || a == b));
        let _ = std::fs::remove_dir_all(&out);
    }
}
