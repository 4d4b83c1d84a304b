//! Render time of one 640×480 frame of the mug scene from head(Ξ) (and the
//! 320×240 mode), with and without noise, on the default rayon pool and on one
//! thread. Run with `cargo bench -p gazegrasp-sim --bench render`.

use std::time::Instant;

use gazegrasp_core::views::ViewSet;
use gazegrasp_sim::camera::{Carmine, CarmineConfig};
use gazegrasp_sim::scene::builtin_scene;

fn time_ms(reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    f(); // warm-up
    let mut best = f64::INFINITY;
    let mut sum = 0.0;
    for _ in 0..reps {
        let t = Instant::now();
        f();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        best = best.min(ms);
        sum += ms;
    }
    (best, sum / reps as f64)
}

fn main() {
    let scene = builtin_scene("mug1").expect("mug1 is built in");
    let xi = ViewSet::standard();
    let pose = *xi.head();
    let cases = [
        ("640x480 noise on ", CarmineConfig::vga()),
        ("640x480 noise off", CarmineConfig::vga().noise_free()),
        ("320x240 noise on ", CarmineConfig::qvga()),
    ];
    for threads in [0usize, 1] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool");
        let n = pool.current_num_threads();
        for (name, cfg) in &cases {
            let (tb, _) = time_ms(3, || {
                std::hint::black_box(Carmine::new(*cfg).expect("camera"));
            });
            let cam = Carmine::new(*cfg).expect("camera");
            let (best, mean) = pool.install(|| {
                time_ms(10, || {
                    let f = cam.render(&scene, &pose, 1, 0, true).expect("render");
                    std::hint::black_box(f);
                })
            });
            println!(
                "render mug1 head(Ξ) {name} threads {n}: best {best:.1} ms, mean {mean:.1} ms \
                 (ray table, built once per camera: {tb:.1} ms)"
            );
        }
    }
}
