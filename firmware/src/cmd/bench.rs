//! `gazegrasp bench map`: a benchmark that reports figures (never run by tests).
//!
//! It renders the `box-on-table` scan in memory and times the
//! integration call alone (no PNG decoding) of both octree integrators at
//! 2.5 mm on one thread, then compares the maps voxel by voxel and sets the
//! figures against OctoMap 1.9.7's published ones for the same kind of scan
//! (`insertPointCloud` ≈ 7 s, `memoryUsage()` ≈ 12 MB; DOMAIN.md).

use anyhow::{Result, anyhow};
use gazegrasp_core::depth::{DepthFrame, DepthImage};
use gazegrasp_core::octree::{ScanOptions, compare};
use gazegrasp_sim::analytic::AnalyticScene;

use super::map::{IntegratorKind, Mapper};

/// Arguments of `gazegrasp bench map`.
#[derive(clap::Args, Debug)]
pub struct BenchMapArgs {
    /// Voxel edge, metres.
    #[arg(long, default_value_t = 0.0025)]
    pub resolution: f64,
    /// Timed runs of the projective integrator (each on an empty map).
    #[arg(long, default_value_t = 7)]
    pub repeat: usize,
    /// Timed runs of the ray caster.
    #[arg(long, default_value_t = 3)]
    pub repeat_raycast: usize,
    /// OctoMap's insertPointCloud time on this scan, ms (DOMAIN.md: about 7 s).
    #[arg(long, default_value_t = 7000.0)]
    pub octomap_ms: f64,
    /// OctoMap's memoryUsage() after this scan, bytes (DOMAIN.md: about 12 MB).
    #[arg(long, default_value_t = 12.0e6)]
    pub octomap_bytes: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs `gazegrasp bench map`.
pub fn run_map(a: &BenchMapArgs) -> Result<()> {
    bench_map(a)
}

struct Timing {
    first_ms: f64,
    best_ms: f64,
    median_ms: f64,
    median_wall_ms: f64,
    nodes: usize,
    bytes: usize,
    free: u64,
    occupied: u64,
}

fn time_integrator(
    m: &mut Mapper,
    frame: &DepthFrame<'_>,
    kind: IntegratorKind,
    runs: usize,
) -> Result<Timing> {
    let opts = ScanOptions::default();
    let mut cpu = Vec::new();
    let mut wall = Vec::new();
    let mut last = None;
    for _ in 0..runs.max(1) {
        m.tree.clear();
        let t = m
            .integrate(frame, kind, &opts)
            .map_err(|e| anyhow!("{kind:?} integration failed: {e}"))?;
        cpu.push(t.cpu_ms);
        wall.push(t.wall_ms);
        last = Some(t.report);
    }
    let first_ms = cpu[0];
    // The first run builds the camera's ray table; report it apart.
    let skip = usize::from(cpu.len() > 1);
    let mut rest = cpu[skip..].to_vec();
    rest.sort_by(|x, y| x.total_cmp(y));
    let mut rest_wall = wall[skip..].to_vec();
    rest_wall.sort_by(|x, y| x.total_cmp(y));
    let r = last.ok_or_else(|| anyhow!("no run"))?;
    Ok(Timing {
        first_ms,
        best_ms: rest[0],
        median_ms: rest[rest.len() / 2],
        median_wall_ms: rest_wall[rest_wall.len() / 2],
        nodes: m.tree.num_nodes(),
        bytes: m.tree.bytes_used(),
        free: r.free_voxels,
        occupied: r.occupied_voxels,
    })
}

fn bench_map(a: &BenchMapArgs) -> Result<()> {
    let scene = AnalyticScene::box_on_table();
    let (k, pose) = AnalyticScene::box_on_table_view();
    let mut depth = vec![0u16; k.pixel_count()];
    scene.render(&k, &pose, &mut depth);
    let img = DepthImage::new(k.width, k.height, &depth).map_err(|e| anyhow!("{e}"))?;
    let frame = DepthFrame::new(img, k, pose).map_err(|e| anyhow!("{e}"))?;

    let mut proj = Mapper::new(a.resolution, 64, 1)?;
    let p = time_integrator(&mut proj, &frame, IntegratorKind::Projective, a.repeat + 1)?;
    let mut ray = Mapper::new(a.resolution, 64, 64)?;
    let r = time_integrator(&mut ray, &frame, IntegratorKind::Raycast, a.repeat_raycast)?;
    let agree = compare(&proj.tree, &ray.tree).ok_or_else(|| anyhow!("resolutions differ"))?;
    let occ_agree = if agree.occupied_either() == 0 {
        1.0
    } else {
        agree.both_occupied as f64 / agree.occupied_either() as f64
    };
    let node_size = std::mem::size_of::<gazegrasp_core::octree::Node>();
    if a.json {
        let t = |x: &Timing| {
            serde_json::json!({
                "first_cpu_ms": x.first_ms, "best_cpu_ms": x.best_ms, "median_cpu_ms": x.median_ms,
                "median_wall_ms": x.median_wall_ms,
                "nodes": x.nodes, "bytes": x.bytes,
                "free_voxel_updates": x.free, "occupied_voxel_updates": x.occupied,
                "speedup_vs_octomap": a.octomap_ms / x.median_ms,
                "memory_vs_octomap": x.bytes as f64 / a.octomap_bytes,
            })
        };
        outln!(
            "{}",
            serde_json::json!({
                "bench": "map",
                "scene": "box-on-table",
                "pixels": k.pixel_count(),
                "resolution": a.resolution,
                "node_bytes": node_size,
                "projective": t(&p),
                "raycast": t(&r),
                "agreement": {
                    "fraction": agree.fraction(),
                    "touched_voxels": agree.touched(),
                    "agreeing_voxels": agree.agreeing(),
                    "projective_only": agree.free_unknown + agree.occupied_unknown,
                    "raycast_only": agree.unknown_free + agree.unknown_occupied,
                    "class_differs": agree.free_occupied + agree.occupied_free,
                    "occupied_fraction": occ_agree,
                },
                "octomap": {"ms": a.octomap_ms, "bytes": a.octomap_bytes},
                "targets": {
                    "projective_speedup_min": 50.0,
                    "raycast_speedup_min": 5.0,
                    "memory_ratio_max": 0.3,
                    "agreement_min": 0.99,
                },
            })
        );
        return Ok(());
    }
    outln!(
        "bench map: box-on-table, {}x{} ({} rays), {} mm voxels, one thread, integration call only; \
         times are this thread's CPU time (wall time in brackets; the machine may be shared)",
        k.width,
        k.height,
        k.pixel_count(),
        a.resolution * 1e3
    );
    outln!("  node size {node_size} bytes; gazegrasp-core has no allocator: no heap use per scan");
    let line = |name: &str, x: &Timing| {
        outln!(
            "  {name:<11} median {:>8.1} ms [{:>8.1}] (best {:>8.1}, first {:>8.1})  {:>6.1}x OctoMap  \
             {:>8} nodes  {:>9} bytes = {:.3}x OctoMap  ({} free + {} occupied voxel updates)",
            x.median_ms,
            x.median_wall_ms,
            x.best_ms,
            x.first_ms,
            a.octomap_ms / x.median_ms,
            x.nodes,
            x.bytes,
            x.bytes as f64 / a.octomap_bytes,
            x.free,
            x.occupied
        );
    };
    line("projective", &p);
    line("raycast", &r);
    outln!(
        "  OctoMap 1.9.7 reference: {:.0} ms, {:.1} MB (DOMAIN.md; pass --octomap-ms/--octomap-bytes to use a measurement)",
        a.octomap_ms,
        a.octomap_bytes / 1e6
    );
    outln!(
        "  agreement projective vs raycast: {:.5} of {} touched voxels ({} projective-only, {} raycast-only, \
         {} free/occupied swaps); occupied voxels {:.5}",
        agree.fraction(),
        agree.touched(),
        agree.free_unknown + agree.occupied_unknown,
        agree.unknown_free + agree.unknown_occupied,
        agree.free_occupied + agree.occupied_free,
        occ_agree
    );
    let verdict = |ok: bool| if ok { "met" } else { "NOT met" };
    outln!(
        "  targets: projective >= 50x OctoMap: {}; raycast >= 5x: {}; memory <= 0.3x: {}; agreement >= 99%: {}",
        verdict(a.octomap_ms / p.median_ms >= 50.0),
        verdict(a.octomap_ms / r.median_ms >= 5.0),
        verdict((p.bytes.max(r.bytes) as f64) <= 0.3 * a.octomap_bytes),
        verdict(agree.fraction() >= 0.99)
    );
    Ok(())
}
