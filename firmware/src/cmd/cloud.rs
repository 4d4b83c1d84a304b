//! `gazegrasp cloud --scene NAME|FILE.toml --views K1,K2,… [--seed S]
//! [--noise on|off] [--fold N] --out CLOUD.ply`: renders the views of Ξ in
//! order with the simulated Carmine, integrates each into the object cloud Γ
//! (`Γ ← Γ ⊎ segmented(γ)`, `core::perception::integrate_frame`; `--fold`
//! folds points along their rays, `ObjectCloud::set_fold`), computes the
//! surface features, and writes Γ as a binary little-endian PLY with
//! `x y z nx ny nz k1 k2 d1x d1y d1z views` per point (MeshLab and CloudCompare
//! read the normals and show the rest as scalar fields).
//!
//! View `i` of the list (not its index in Ξ) numbers the camera frame, so each
//! view draws fresh noise; segmentation's RANSAC draws from
//! `Prng::derive(seed, &[STREAM_SEGMENT, i])`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use gazegrasp_core::math::{Aabb, Vec3};
use gazegrasp_core::perception::features::build_feature_index;
use gazegrasp_core::perception::{
    CloudPoint, FeatureConfig, IndexEntry, Label, ObjectCloud, PerceptionConfig, Scan,
    SegmentConfig, SpatialIndex, ViewId, compute_features, integrate_frame,
};
use gazegrasp_core::rng::Prng;
use gazegrasp_core::surface::SurfacePoint;
use gazegrasp_core::views::{VIEW_COUNT, ViewSet};
use gazegrasp_sim::camera::{Carmine, CarmineConfig};
use gazegrasp_sim::capture::load_scene;

/// Stream tag under the seed for segmentation's RANSAC.
pub const STREAM_SEGMENT: u64 = 0x5345_474d; // "SEGM"

/// Capacity of Γ (points).
const CLOUD_CAPACITY: usize = 1 << 17;

/// Arguments of `gazegrasp cloud`.
#[derive(clap::Args, Debug)]
pub struct CloudArgs {
    /// Built-in scene name or scene file (*.toml).
    #[arg(long)]
    pub scene: String,
    /// Views of Ξ to take, in order, comma-separated (0 is head(Ξ)).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub views: Vec<usize>,
    /// Seed of the camera noise and the segmentation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Camera noise model.
    #[arg(long, value_enum, default_value_t = Noise::On)]
    pub noise: Noise,
    /// The projector's shadows (as `run --shadows`).
    #[arg(long, value_enum, default_value_t = Noise::Off)]
    pub shadows: Noise,
    /// Voxel steps along a ray that the merge folds a point into an
    /// existing voxel seen from the same side (`ObjectCloud::set_fold`).
    #[arg(long, default_value_t = 0)]
    pub fold: u8,
    /// Output PLY file.
    #[arg(long)]
    pub out: PathBuf,
}

/// `--noise on|off` (and `--shadows on|off`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Noise {
    /// The full Carmine noise model.
    On,
    /// Exact depth.
    Off,
}

/// The simulated VGA Carmine with noise and projector shadows on or off.
pub fn sim_camera(noise: Noise, shadows: Noise) -> CarmineConfig {
    let cfg = match noise {
        Noise::On => CarmineConfig::vga(),
        Noise::Off => CarmineConfig::vga().noise_free(),
    };
    match shadows {
        Noise::On => cfg.with_projector_shadows(),
        Noise::Off => cfg,
    }
}

/// Renders, integrates and writes Γ.
pub fn run(a: &CloudArgs) -> Result<()> {
    let scene = load_scene(&a.scene).map_err(|e| anyhow!("{e}"))?;
    if a.views.is_empty() {
        bail!("--views is empty");
    }
    if let Some(&k) = a.views.iter().find(|&&k| k >= VIEW_COUNT) {
        bail!(
            "view {k} is outside the {VIEW_COUNT} candidate views (0..{})",
            VIEW_COUNT - 1
        );
    }
    let xi = ViewSet::standard();
    let cfg = sim_camera(a.noise, a.shadows);
    let cam = Carmine::new(cfg).map_err(|e| anyhow!("{e}"))?;
    let n = cfg.intrinsics.pixel_count();
    // The workspace crop: the table around the scene's objects.
    let mut crop = Aabb::EMPTY;
    for o in &scene.objects {
        let b = o.world_aabb();
        crop.extend(&b.min);
        crop.extend(&b.max);
    }
    let table_z = scene.table.map_or(0.0, |t| t.height);
    crop.extend(&Vec3::new(crop.min.x, crop.min.y, table_z - 0.03));
    let crop = crop.inflated(0.08);
    let pcfg = PerceptionConfig {
        backproject: Default::default(),
        segment: SegmentConfig::new(crop),
    };
    let mut scan_buf = vec![Vec3::zeros(); n];
    let mut labels = vec![Label::NoReturn; n];
    let mut scratch = vec![
        0.0f32;
        pcfg.segment
            .scratch_len(cfg.intrinsics.width, cfg.intrinsics.height)
    ];
    let mut cloud_buf = vec![CloudPoint::EMPTY; CLOUD_CAPACITY];
    let mut hash = vec![0u32; 2 * CLOUD_CAPACITY];
    let mut cloud = ObjectCloud::new(&mut cloud_buf, &mut hash, ObjectCloud::DEFAULT_VOXEL)
        .map_err(|e| anyhow!("{e}"))?;
    cloud.set_fold(a.fold);
    for (i, &k) in a.views.iter().enumerate() {
        let pose = xi.get(k).map_err(|e| anyhow!("{e}"))?;
        let f = cam
            .render(&scene, pose, a.seed, i as u64, false)
            .map_err(|e| anyhow!("view {k}: {e}"))?;
        let frame = f.frame().map_err(|e| anyhow!("{e}"))?;
        let mut rng = Prng::derive(a.seed, &[STREAM_SEGMENT, i as u64]);
        let mut scan = Scan::new(&mut scan_buf);
        let rep = integrate_frame(
            &frame,
            ViewId(k as u16),
            &pcfg,
            None,
            &mut rng,
            &mut scan,
            &mut labels,
            &mut scratch,
            &mut cloud,
        )
        .map_err(|e| anyhow!("view {k}: {e}"))?;
        outln!(
            "view {k}: {} points, {} on the object, Γ now {}",
            rep.scan_points,
            rep.segmentation.object,
            cloud.len()
        );
    }
    let fcfg = FeatureConfig::default();
    let mut starts = vec![0u32; SpatialIndex::starts_len_for(CLOUD_CAPACITY)];
    let mut entries = vec![IndexEntry::default(); CLOUD_CAPACITY];
    let idx = build_feature_index(&cloud, &fcfg, &mut starts, &mut entries)
        .map_err(|e| anyhow!("spatial index: {e}"))?;
    let mut feats = vec![SurfacePoint::flat(Vec3::zeros(), Vec3::z()); cloud.len()];
    let rep =
        compute_features(&cloud, &idx, &fcfg, &mut feats).map_err(|e| anyhow!("features: {e}"))?;
    write_cloud_ply(&a.out, cloud.points(), &feats)?;
    outln!(
        "cloud: {} points ({} sparse), {:.0} neighbours/point -> {}",
        rep.points,
        rep.sparse,
        rep.mean_neighbours,
        a.out.display()
    );
    Ok(())
}

/// Writes Γ with its features as binary little-endian PLY; `views` is the
/// number of views that saw each point.
pub fn write_cloud_ply(path: &Path, pts: &[CloudPoint], feats: &[SurfacePoint]) -> Result<()> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = BufWriter::new(file);
    let n = pts.len().min(feats.len());
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\n\
         comment gazegrasp object cloud (world frame, m; curvatures 1/m)\n\
         element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         property float k1\nproperty float k2\n\
         property float d1x\nproperty float d1y\nproperty float d1z\n\
         property uint views\nend_header\n"
    )?;
    for (c, s) in pts.iter().zip(feats).take(n) {
        for v in [
            s.p.x, s.p.y, s.p.z, s.n.x, s.n.y, s.n.z, s.k1, s.k2, s.d1.x, s.d1.y, s.d1.z,
        ] {
            w.write_all(&v.to_le_bytes())?;
        }
        w.write_all(&c.views.count().to_le_bytes())?;
    }
    w.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `cloud` on the toothpaste carton (190 × 45 × 38 mm at the origin)
    /// and returns, per point of the PLY, its position and normal.
    fn carton_cloud(noise: Noise, out: &Path) -> Vec<(Vec3, Vec3)> {
        let args = CloudArgs {
            scene: "toothpaste".into(),
            views: vec![0, 20],
            seed: 2,
            noise,
            shadows: Noise::Off,
            fold: 0,
            out: out.to_path_buf(),
        };
        run(&args).unwrap();
        let bytes = std::fs::read(out).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        let hdr_end = text.find("end_header\n").unwrap() + "end_header\n".len();
        let n: usize = text
            .lines()
            .find_map(|l| l.strip_prefix("element vertex "))
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(bytes.len() - hdr_end, n * 48);
        bytes[hdr_end..]
            .chunks_exact(48)
            .map(|r| {
                let f = |i: usize| {
                    f32::from_le_bytes([r[4 * i], r[4 * i + 1], r[4 * i + 2], r[4 * i + 3]])
                };
                (Vec3::new(f(0), f(1), f(2)), Vec3::new(f(3), f(4), f(5)))
            })
            .collect()
    }

    /// Within `m` metres of the carton's box.
    fn near_carton(p: &Vec3, m: f32) -> bool {
        p.x.abs() < 0.095 + m && p.y.abs() < 0.0225 + m && p.z > -m && p.z < 0.038 + m
    }

    #[test]
    fn cloud_of_a_box_lies_on_the_box_and_bad_views_fail() {
        let out = std::env::temp_dir().join(format!("gazegrasp-cloud-{}.ply", std::process::id()));
        // Exact depth: Γ on the carton (voxel 1.5 mm). Segmentation keeps some
        // table points (z = 0) at the carton's foot — about 3% here — so the
        // bound is 95%, not all. Normals point out of the carton.
        let exact = carton_cloud(Noise::Off, &out);
        assert!(exact.len() > 1000, "only {} points", exact.len());
        let centre = Vec3::new(0.0, 0.0, 0.019);
        let on = exact.iter().filter(|(p, _)| near_carton(p, 0.002)).count();
        assert!(
            on as f32 > 0.95 * exact.len() as f32,
            "{on} of {} on the carton",
            exact.len()
        );
        assert!(exact.iter().all(|(p, _)| near_carton(p, 0.02)));
        let outward = exact
            .iter()
            .filter(|(p, n)| n.dot(&(p - centre)) > 0.0)
            .count();
        assert!(
            outward as f32 > 0.95 * exact.len() as f32,
            "{outward} of {} outward",
            exact.len()
        );
        // With noise: lateral noise at the silhouettes makes flying pixels (as
        // on the real sensor) that segmentation may keep; most points still lie
        // within 1 cm of the carton.
        let noisy = carton_cloud(Noise::On, &out);
        let near = noisy.iter().filter(|(p, _)| near_carton(p, 0.01)).count();
        assert!(
            near as f32 > 0.95 * noisy.len() as f32,
            "{near} of {} near",
            noisy.len()
        );
        let _ = std::fs::remove_file(&out);
        let bad = CloudArgs {
            scene: "toothpaste".into(),
            views: vec![34],
            seed: 0,
            noise: Noise::On,
            shadows: Noise::Off,
            fold: 0,
            out,
        };
        assert!(
            run(&bad)
                .unwrap_err()
                .to_string()
                .contains("outside the 34")
        );
    }
}
