//! Render time of one 640×480 mug1 frame from head(Ξ) on one thread with each
//! part of the noise model switched on alone (best of 8): where the time goes.
//! Run with `cargo bench -p gazegrasp-sim --bench render_parts`.

use gazegrasp_core::views::ViewSet;
use gazegrasp_sim::camera::{Carmine, CarmineConfig, NoiseModel};
use gazegrasp_sim::scene::builtin_scene;
use std::time::Instant;
fn main() {
    let scene = builtin_scene("mug1").expect("render");
    let pose = *ViewSet::standard().head();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("render");
    for (name, noise) in [
        ("none", NoiseModel::NONE),
        (
            "axial",
            NoiseModel {
                axial: true,
                ..NoiseModel::NONE
            },
        ),
        (
            "quant",
            NoiseModel {
                quantisation: true,
                ..NoiseModel::NONE
            },
        ),
        (
            "lateral",
            NoiseModel {
                lateral: true,
                ..NoiseModel::NONE
            },
        ),
        ("all", NoiseModel::CARMINE),
    ] {
        let mut cfg = CarmineConfig::vga();
        cfg.noise = noise;
        let cam = Carmine::new(cfg).expect("render");
        let mut best = f64::INFINITY;
        for _ in 0..8 {
            let t = Instant::now();
            let f = pool.install(|| cam.render(&scene, &pose, 1, 0, true).expect("render"));
            std::hint::black_box(f);
            best = best.min(t.elapsed().as_secs_f64() * 1e3);
        }
        println!("{name}: {best:.1} ms");
    }
}
