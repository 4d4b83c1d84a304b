//! `gazegrasp bench perception [--json]`: times the perception pipeline of the
//! core on one 640×480 frame — back-projection, segmentation (`segmented(γ)`),
//! the merge into Γ (⊎), the spatial index and the surface features — and
//! reports the time per stage (median over the repetitions).
//!
//! The frame is the built-in `mug1` scene seen from head(Ξ), rendered by the
//! simulated Carmine with its full noise model (`--scene analytic` uses an
//! analytic cylinder-with-handle rendered by `core::perception::synthetic`
//! instead, seen from 0.6 m).

use std::time::Instant;

use gazegrasp_core::camera::Intrinsics;
use gazegrasp_core::depth::{DepthFrame, DepthImage};
use gazegrasp_core::math::{Aabb, Pose, Vec3, look_at};
use gazegrasp_core::perception::synthetic::{Primitive, SensorModel, render};
use gazegrasp_core::perception::{
    BackprojectConfig, CloudPoint, FeatureConfig, IndexEntry, Label, ObjectCloud, RayTable, Scan,
    SegmentConfig, SpatialIndex, ViewId, compute_features, features::build_feature_index, segment,
};
use gazegrasp_core::rng::Prng;
use gazegrasp_core::surface::SurfacePoint;
use gazegrasp_core::views::ViewSet;
use gazegrasp_sim::camera::{Carmine, CarmineConfig};
use gazegrasp_sim::scene::builtin_scene;

/// Per-stage timings (wall-clock milliseconds over the runs) and sizes.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PerceptionBench {
    /// Scene rendered.
    pub scene: String,
    /// Repetitions timed.
    pub runs: usize,
    /// Valid points of the frame.
    pub scan_points: usize,
    /// Object points kept by segmentation.
    pub object_points: usize,
    /// Points of Γ after the merge.
    pub cloud_points: usize,
    /// Mean neighbours per point in the feature pass.
    pub mean_neighbours: f32,
    /// Back-projection with a cached ray table.
    pub backproject: Stage,
    /// Back-projection undistorting every ray, for reference; not in the total.
    pub backproject_uncached: Stage,
    /// RANSAC plane, refinement and labelling.
    pub segment: Stage,
    /// Voxel merge into an empty Γ.
    pub merge: Stage,
    /// Building the spatial index over Γ.
    pub index: Stage,
    /// Normals and curvatures of every point.
    pub features: Stage,
    /// Sum of the stages' medians (cached back-projection, segmentation, merge,
    /// index, features).
    pub total: Stage,
}

/// The median and the minimum of the samples. The minimum is the better figure
/// on a shared machine: it is the run least disturbed by other processes.
fn stats(v: &mut [f64]) -> Stage {
    v.sort_by(|a, b| a.total_cmp(b));
    Stage {
        median_ms: v[v.len() / 2],
        min_ms: v[0],
    }
}

/// Timing of one stage over the runs.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Stage {
    /// Median wall time (ms).
    pub median_ms: f64,
    /// Fastest run (ms).
    pub min_ms: f64,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The analytic mug-like scene: table, cylinder body, box handle.
pub fn mug_scene() -> Vec<Primitive> {
    vec![
        Primitive::Plane {
            normal: Vec3::z(),
            offset: 0.0,
        },
        Primitive::Cylinder {
            base: Vec3::zeros(),
            axis: Vec3::z(),
            radius: 0.041,
            height: 0.095,
        },
        Primitive::Box {
            pose: Pose::translation(0.055, 0.0, 0.05),
            half: Vec3::new(0.016, 0.006, 0.032),
        },
    ]
}

/// The frame benchmarked: its description, depth and pose.
fn bench_frame(scene: &str) -> anyhow::Result<(String, Vec<u16>, Pose)> {
    let k = Intrinsics::CARMINE_1_09;
    if scene == "analytic" {
        let dir = Vec3::new(
            0.7f32.cos() * 0.4f32.cos(),
            0.7f32.cos() * 0.4f32.sin(),
            0.7f32.sin(),
        );
        let target = Vec3::new(0.0, 0.0, 0.05);
        let pose = look_at(target + dir * 0.6, target, Vec3::z());
        let mut depth = vec![0u16; k.pixel_count()];
        let mut rng = Prng::derive(1, &[0]);
        render(
            &mug_scene(),
            &k,
            &pose,
            &SensorModel::CARMINE,
            &mut rng,
            &mut depth,
            &mut [],
        )
        .map_err(|e| anyhow::anyhow!("render: {e}"))?;
        let what = "analytic mug (cylinder r 41 mm, h 95 mm, box handle) at 0.6 m".to_string();
        return Ok((what, depth, pose));
    }
    let s = builtin_scene(scene).ok_or_else(|| anyhow::anyhow!("no built-in scene {scene}"))?;
    let pose = *ViewSet::standard().head();
    let f = Carmine::new(CarmineConfig::vga())
        .and_then(|c| c.render(&s, &pose, 1, 0, false))
        .map_err(|e| anyhow::anyhow!("render: {e}"))?;
    Ok((
        format!("{scene} from head(Ξ), simulated Carmine"),
        f.depth,
        pose,
    ))
}

/// Runs the pipeline `runs` times on one frame of `scene` (a built-in scene or
/// `analytic`) and returns the per-stage timings.
pub fn measure(scene: &str, runs: usize) -> anyhow::Result<PerceptionBench> {
    let runs = runs.max(1);
    let k = Intrinsics::CARMINE_1_09;
    let n = k.pixel_count();
    let (what, depth, pose) = bench_frame(scene)?;
    let frame = DepthFrame::new(DepthImage::new(k.width, k.height, &depth)?, k, pose)?;

    let mut rays = vec![[0.0f32; 2]; n];
    let table = RayTable::build(&k, &mut rays)?;
    let mut scan_buf = vec![Vec3::zeros(); n];
    let mut labels = vec![Label::NoReturn; n];
    let cap = 65_536;
    let mut cloud_buf = vec![CloudPoint::EMPTY; cap];
    let mut hash = vec![0u32; 2 * cap];
    let mut starts = vec![0u32; SpatialIndex::starts_len_for(cap)];
    let mut entries = vec![IndexEntry::default(); cap];
    let mut feats = vec![SurfacePoint::flat(Vec3::zeros(), Vec3::z()); cap];
    let bcfg = BackprojectConfig::default();
    let scfg = SegmentConfig::new(Aabb::from_corners(
        Vec3::new(-0.25, -0.25, -0.03),
        Vec3::new(0.25, 0.25, 0.35),
    ));
    let fcfg = FeatureConfig::default();
    let mut scratch = vec![0.0f32; scfg.scratch_len(k.width, k.height)];

    let mut t_bp = Vec::new();
    let mut t_bpu = Vec::new();
    let mut t_seg = Vec::new();
    let mut t_merge = Vec::new();
    let mut t_idx = Vec::new();
    let mut t_feat = Vec::new();
    let (mut scan_points, mut object_points, mut cloud_points, mut mean_nb) = (0, 0, 0, 0.0);
    for run in 0..runs {
        let mut scan = Scan::new(&mut scan_buf);
        let t = Instant::now();
        scan.backproject(&frame, &bcfg, None)?;
        t_bpu.push(ms(t));
        let t = Instant::now();
        scan_points = scan.backproject(&frame, &bcfg, Some(&table))?;
        t_bp.push(ms(t));

        let mut rs = Prng::derive(1, &[run as u64, 1]);
        let t = Instant::now();
        let seg = segment(&scan, &scfg, &mut rs, &mut labels, &mut scratch)?;
        t_seg.push(ms(t));
        object_points = seg.object;

        let mut cloud = ObjectCloud::new(&mut cloud_buf, &mut hash, ObjectCloud::DEFAULT_VOXEL)?;
        let t = Instant::now();
        cloud.merge_scan(&scan, &labels, ViewId(0))?;
        t_merge.push(ms(t));
        cloud_points = cloud.len();

        let t = Instant::now();
        let idx = build_feature_index(&cloud, &fcfg, &mut starts, &mut entries)?;
        t_idx.push(ms(t));

        let t = Instant::now();
        let rep = compute_features(&cloud, &idx, &fcfg, &mut feats)?;
        t_feat.push(ms(t));
        mean_nb = rep.mean_neighbours;
    }
    let backproject = stats(&mut t_bp);
    let segment = stats(&mut t_seg);
    let merge = stats(&mut t_merge);
    let index = stats(&mut t_idx);
    let features = stats(&mut t_feat);
    let stages = [backproject, segment, merge, index, features];
    Ok(PerceptionBench {
        scene: what,
        runs,
        scan_points,
        object_points,
        cloud_points,
        mean_neighbours: mean_nb,
        backproject,
        backproject_uncached: stats(&mut t_bpu),
        segment,
        merge,
        index,
        features,
        total: Stage {
            median_ms: stages.iter().map(|s| s.median_ms).sum(),
            min_ms: stages.iter().map(|s| s.min_ms).sum(),
        },
    })
}

/// Prints the benchmark as a table or as JSON.
pub fn run(scene: &str, runs: usize, json: bool) -> anyhow::Result<()> {
    let b = measure(scene, runs)?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&b)?);
        return Ok(());
    }
    outln!("perception, one 640x480 frame: {}", b.scene);
    outln!(
        "  {} valid points, {} object points, {} in Γ, {:.0} neighbours/point; median of {} runs",
        b.scan_points,
        b.object_points,
        b.cloud_points,
        b.mean_neighbours,
        b.runs
    );
    outln!("  {:<26} {:>9} {:>9}", "stage", "median ms", "min ms");
    let row = |name: &str, s: &Stage| outln!("  {name:<26} {:9.2} {:9.2}", s.median_ms, s.min_ms);
    row("back-projection", &b.backproject);
    row("  (rays not cached)", &b.backproject_uncached);
    row("segmentation", &b.segment);
    row("merge (⊎)", &b.merge);
    row("spatial index", &b.index);
    row("features", &b.features);
    row("total (target < 50 ms)", &b.total);
    Ok(())
}
