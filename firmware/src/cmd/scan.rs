//! `gazegrasp scan`: renders one exact depth image of a built-in analytic
//! scene and writes it as a scan directory, plus the file formats of a scan
//! directory shared with `map` and `bench`:
//!
//! - `depth.png`: 16-bit greyscale PNG, one sample per pixel in 100 µm units
//!   (0 = no return), as the Carmine's `DEPTH_100_UM` stream;
//! - `camera.json`: `width`, `height`, `fx`, `fy`, `cx`, `cy`, `distortion`
//!   (`k1`, `k2`, `k3`, `p1`, `p2`), `depth_unit_m`, `world_from_camera`
//!   (16 numbers, row-major 4×4), plus `scene` and `seed`;
//! - `points.ply`: the world points of every pixel with a return, back-projected
//!   from the quantised image with the pose read back from `camera.json`
//!   exactly as `map` will do it (binary little-endian `float x y z`, header
//!   comment `sensor_origin X Y Z`), so OctoMap's `insertPointCloud` on this
//!   file and `gazegrasp map` see the same measurements bit for bit.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail, ensure};
use gazegrasp_core::camera::{Distortion, Intrinsics};
use gazegrasp_core::depth::{DEPTH_UNIT_M, DepthFrame, DepthImage};
use gazegrasp_core::math::{Mat3, Pose, Rot3, Vec3};
use gazegrasp_core::octree::pixel_point;
use gazegrasp_sim::analytic::AnalyticScene;
use serde::{Deserialize, Serialize};

/// Arguments of `gazegrasp scan`.
#[derive(clap::Args, Debug, Clone)]
pub struct ScanArgs {
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Scene to render: the analytic `box-on-table`, a built-in simulated
    /// scene (`gazegrasp scenes` lists them) or a scene file (*.toml).
    #[arg(long, default_value = "box-on-table")]
    pub scene: String,
    /// Seed of the simulated camera's noise (the analytic scene is exact and
    /// draws no random numbers); recorded in camera.json.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Decimate the image by this factor (2 = the Carmine's 320×240 mode).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub decimate: u16,
    /// View of Ξ to render, for simulated scenes (default 0, head(Ξ)).
    #[arg(long)]
    pub view: Option<usize>,
    /// Carmine noise model, for simulated scenes (default on).
    #[arg(long, value_enum)]
    pub noise: Option<crate::cmd::cloud::Noise>,
    /// The projector's shadows, for simulated scenes (as `run --shadows`;
    /// default off).
    #[arg(long, value_enum)]
    pub shadows: Option<crate::cmd::cloud::Noise>,
}

/// Lens distortion as stored in camera.json.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct DistortionJson {
    /// Radial r².
    pub k1: f32,
    /// Radial r⁴.
    pub k2: f32,
    /// Radial r⁶.
    pub k3: f32,
    /// Tangential p1.
    pub p1: f32,
    /// Tangential p2.
    pub p2: f32,
}

/// The contents of camera.json.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct CameraJson {
    /// Image width, pixels.
    pub width: u16,
    /// Image height, pixels.
    pub height: u16,
    /// Focal length x, pixels.
    pub fx: f32,
    /// Focal length y, pixels.
    pub fy: f32,
    /// Principal point x.
    pub cx: f32,
    /// Principal point y.
    pub cy: f32,
    /// Lens distortion.
    pub distortion: DistortionJson,
    /// Metres per depth unit (1e-4).
    pub depth_unit_m: f64,
    /// Row-major 4×4 `world_from_camera` (optical frame).
    pub world_from_camera: Vec<f32>,
    /// Scene name, if rendered.
    #[serde(default)]
    pub scene: Option<String>,
    /// Seed, if rendered.
    #[serde(default)]
    pub seed: Option<u64>,
}

impl CameraJson {
    /// camera.json for a camera and pose.
    pub fn new(k: &Intrinsics, pose: &Pose) -> CameraJson {
        let m = pose.to_homogeneous();
        let mut rows = Vec::with_capacity(16);
        for r in 0..4 {
            for c in 0..4 {
                rows.push(m[(r, c)]);
            }
        }
        let d = k.distortion;
        CameraJson {
            width: k.width,
            height: k.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            distortion: DistortionJson {
                k1: d.k1,
                k2: d.k2,
                k3: d.k3,
                p1: d.p1,
                p2: d.p2,
            },
            depth_unit_m: 1e-4,
            world_from_camera: rows,
            scene: None,
            seed: None,
        }
    }

    /// The intrinsics, validated.
    pub fn intrinsics(&self) -> Result<Intrinsics> {
        let d = self.distortion;
        let k = Intrinsics {
            width: self.width,
            height: self.height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            distortion: Distortion {
                k1: d.k1,
                k2: d.k2,
                k3: d.k3,
                p1: d.p1,
                p2: d.p2,
            },
        };
        k.validate()
            .map_err(|e| anyhow!("bad camera intrinsics: {e}"))?;
        Ok(k)
    }

    /// The pose, from the 16 numbers: a rigid transform is required (rotation
    /// orthonormal to 1e-4, bottom row 0 0 0 1).
    pub fn pose(&self) -> Result<Pose> {
        let m = &self.world_from_camera;
        ensure!(
            m.len() == 16,
            "world_from_camera must hold 16 numbers, not {}",
            m.len()
        );
        ensure!(
            m.iter().all(|v| v.is_finite()),
            "world_from_camera holds a non-finite number"
        );
        ensure!(
            m[12].abs() < 1e-6
                && m[13].abs() < 1e-6
                && m[14].abs() < 1e-6
                && (m[15] - 1.0).abs() < 1e-6,
            "world_from_camera's bottom row must be 0 0 0 1"
        );
        let r = Mat3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
        let err = (r.transpose() * r - Mat3::identity()).abs().max();
        ensure!(
            err < 1e-4 && r.determinant() > 0.0,
            "world_from_camera's rotation is not a rotation"
        );
        let q = Rot3::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(r));
        Ok(Pose::from_parts(Vec3::new(m[3], m[7], m[11]).into(), q))
    }
}

/// A scan read from a directory.
pub struct ScanDir {
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// `world_from_camera`.
    pub pose: Pose,
    /// Depth pixels, row-major, 100 µm units.
    pub depth: Vec<u16>,
}

impl ScanDir {
    /// Reads camera.json and depth.png from `dir`.
    pub fn load(dir: &Path) -> Result<ScanDir> {
        ensure!(
            dir.is_dir(),
            "scan directory {} does not exist",
            dir.display()
        );
        let cam_path = dir.join("camera.json");
        let text = fs::read_to_string(&cam_path)
            .with_context(|| format!("cannot read {}", cam_path.display()))?;
        let camera: CameraJson = serde_json::from_str(&text)
            .with_context(|| format!("malformed {}", cam_path.display()))?;
        let intrinsics = camera
            .intrinsics()
            .with_context(|| format!("in {}", cam_path.display()))?;
        let pose = camera
            .pose()
            .with_context(|| format!("in {}", cam_path.display()))?;
        if !((camera.depth_unit_m - 1e-4).abs() < 1e-10) {
            bail!(
                "{}: depth_unit_m is {}, only {} (100 µm) is supported",
                cam_path.display(),
                camera.depth_unit_m,
                DEPTH_UNIT_M
            );
        }
        let png_path = dir.join("depth.png");
        let (w, h, depth) = read_depth_png(&png_path)?;
        ensure!(
            w == u32::from(intrinsics.width) && h == u32::from(intrinsics.height),
            "{} is {w}×{h} but camera.json says {}×{}",
            png_path.display(),
            intrinsics.width,
            intrinsics.height
        );
        Ok(ScanDir {
            intrinsics,
            pose,
            depth,
        })
    }

    /// The scan as a core depth frame.
    pub fn frame(&self) -> Result<DepthFrame<'_>> {
        let img = DepthImage::new(self.intrinsics.width, self.intrinsics.height, &self.depth)
            .map_err(|e| anyhow!("{e}"))?;
        DepthFrame::new(img, self.intrinsics, self.pose).map_err(|e| anyhow!("{e}"))
    }
}

/// Writes a 16-bit greyscale PNG.
pub fn write_depth_png(path: &Path, width: u32, height: u32, depth: &[u16]) -> Result<()> {
    let f = fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut enc = png::Encoder::new(BufWriter::new(f), width, height);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Sixteen);
    let mut w = enc.write_header()?;
    let bytes: Vec<u8> = depth.iter().flat_map(|d| d.to_be_bytes()).collect();
    w.write_image_data(&bytes)?;
    w.finish()?;
    Ok(())
}

/// Reads a 16-bit greyscale PNG: (width, height, pixels).
pub fn read_depth_png(path: &Path) -> Result<(u32, u32, Vec<u16>)> {
    let f = fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let dec = png::Decoder::new(std::io::BufReader::new(f));
    let mut reader = dec
        .read_info()
        .with_context(|| format!("{} is not a valid PNG", path.display()))?;
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .with_context(|| format!("{} is not a valid PNG", path.display()))?;
    ensure!(
        info.color_type == png::ColorType::Grayscale && info.bit_depth == png::BitDepth::Sixteen,
        "{} must be a 16-bit greyscale PNG (found {:?} {:?})",
        path.display(),
        info.color_type,
        info.bit_depth
    );
    let n = (info.width as usize) * (info.height as usize);
    ensure!(
        info.buffer_size() >= 2 * n,
        "{}: truncated image data",
        path.display()
    );
    let depth = buf[..2 * n]
        .chunks_exact(2)
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .collect();
    Ok((info.width, info.height, depth))
}

/// Writes points as a binary little-endian PLY with the sensor origin in a
/// header comment.
pub fn write_ply(path: &Path, origin: &Vec3, pts: &[Vec3]) -> Result<()> {
    let f = fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = BufWriter::new(f);
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\ncomment sensor_origin {} {} {}\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nend_header\n",
        origin.x,
        origin.y,
        origin.z,
        pts.len()
    )?;
    for p in pts {
        for c in [p.x, p.y, p.z] {
            w.write_all(&c.to_le_bytes())?;
        }
    }
    w.flush()?;
    Ok(())
}

/// Renders `scene` and writes the scan directory.
pub fn run(a: &ScanArgs) -> Result<()> {
    use crate::cmd::cloud::Noise;
    let (k, pose, depth) = if let Some(scene) = AnalyticScene::by_name(&a.scene) {
        if a.view.is_some() || a.noise == Some(Noise::On) || a.shadows == Some(Noise::On) {
            bail!(
                "scene {:?} is analytic: exact, with one fixed view (--view, --noise on and \
                 --shadows on apply to simulated scenes)",
                a.scene
            );
        }
        let (k, pose) = AnalyticScene::box_on_table_view();
        let k = k.decimated(a.decimate);
        let mut depth = vec![0u16; k.pixel_count()];
        scene.render(&k, &pose, &mut depth);
        (k, pose, depth)
    } else {
        if a.decimate != 1 {
            bail!("--decimate applies to the analytic scenes only");
        }
        crate::cmd::scenes::render_sim_scan(
            &a.scene,
            a.view.unwrap_or(0),
            a.seed,
            crate::cmd::cloud::sim_camera(
                a.noise.unwrap_or(Noise::On),
                a.shadows.unwrap_or(Noise::Off),
            ),
        )?
    };
    fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let mut cam = CameraJson::new(&k, &pose);
    cam.scene = Some(a.scene.clone());
    cam.seed = Some(a.seed);
    let text = serde_json::to_string_pretty(&cam)?;
    // Back-project with the pose exactly as `map` will read it back.
    let cam_back: CameraJson = serde_json::from_str(&text)?;
    let pose_back = cam_back.pose()?;
    fs::write(a.out.join("camera.json"), text + "\n")?;
    write_depth_png(
        &a.out.join("depth.png"),
        u32::from(k.width),
        u32::from(k.height),
        &depth,
    )?;
    let img = DepthImage::new(k.width, k.height, &depth).map_err(|e| anyhow!("{e}"))?;
    let frame = DepthFrame::new(img, k, pose_back).map_err(|e| anyhow!("{e}"))?;
    let pts = frame_points(&frame);
    write_ply(
        &a.out.join("points.ply"),
        &pose_back.translation.vector,
        &pts,
    )?;
    outln!(
        "scan: {} {}x{}, {} points -> {}",
        a.scene,
        k.width,
        k.height,
        pts.len(),
        a.out.display()
    );
    Ok(())
}

/// The world points of every pixel with a return, row-major.
pub fn frame_points(frame: &DepthFrame<'_>) -> Vec<Vec3> {
    let (w, h) = (frame.image.width() as usize, frame.image.height() as usize);
    let mut pts = Vec::with_capacity(w * h);
    for v in 0..h {
        for u in 0..w {
            if let Some(p) = pixel_point(frame, u, v) {
                pts.push(p);
            }
        }
    }
    pts
}
