//! Render time of one 640×480 mug1 frame from head(Ξ) on one thread with each
//! part of the noise model switched on alone (best of 20): where the time goes.
//! Run with `cargo bench -p gazegrasp-sim --bench render_parts`. Besides the
//! best wall time it prints the process CPU time per frame (from
//! `/proc/self/stat`, 10 ms ticks over all repetitions), which a loaded shared
//! machine disturbs much less than wall time.

use gazegrasp_core::views::ViewSet;
use gazegrasp_sim::camera::{Carmine, CarmineConfig, NoiseModel};
use gazegrasp_sim::scene::builtin_scene;
use std::time::Instant;

/// CPU time (user + system) of this process so far, ms; 0 where unavailable.
fn cpu_ms() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the parenthesised command name; utime and stime are the
    // 14th and 15th fields overall, in clock ticks (100 per second).
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) * 10.0
}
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
        let reps = 20;
        let c0 = cpu_ms();
        for _ in 0..reps {
            let t = Instant::now();
            let f = pool.install(|| cam.render(&scene, &pose, 1, 0, true).expect("render"));
            std::hint::black_box(f);
            best = best.min(t.elapsed().as_secs_f64() * 1e3);
        }
        let cpu = (cpu_ms() - c0) / reps as f64;
        println!("{name}: best wall {best:.1} ms, CPU {cpu:.1} ms per frame");
    }
}
