//! A simulated PrimeSense Carmine 1.09 (short range) that ray-casts a [`Scene`].
//!
//! Each pixel's ray is cast through [`Intrinsics::ray`], so the lens distortion
//! of the calibrated [`Intrinsics::CARMINE_1_09`] is reproduced. The sensor model
//! follows Nguyen, Izadi and Lovell, "Modeling Kinect sensor noise for improved
//! 3D reconstruction and tracking" (3DIMPVT 2012), for structured light:
//!
//! - **lateral noise**: the pixel samples the surface through a ray displaced by
//!   a Gaussian offset of σL(θ) = 0.8 + 0.035·θ/(π/2 − θ) pixels per image axis
//!   ([`lateral_sigma_px`]; scaled by `width / 640` in decimated modes), θ the
//!   incidence angle between the ray and the surface normal;
//! - **axial noise**: the depth gets a Gaussian error of
//!   σz(z, θ) = 0.0012 + 0.0019·(z − 0.4)² m, plus (0.0001/√z)·θ²/(π/2 − θ)² m
//!   for θ > 60° ([`axial_sigma_m`]);
//! - **quantisation**: structured light measures disparity, so depth is
//!   quantised uniformly in 1/z, with step `c` in 1/m: a depth step of
//!   Δz ≈ c·z² (c = 2.9·10⁻³, i.e. 2.9 mm at 1 m; [`quantise_depth`]);
//! - **dropouts**: no return beyond the maximum incidence angle (75° by
//!   default) or outside the range 0.35–1.4 m;
//! - **projector shadows** (optional, off by default:
//!   [`CarmineConfig::with_projector_shadows`]): no return where the pattern
//!   projector, 7.5 cm along the camera's +x axis, does not see the surface
//!   point — the strip of table beside an object on the side away from the
//!   projector, and surfaces facing away from it.
//!
//! The result is the core's depth format (`u16`, 100 µm, 0 = no return) plus an
//! optional per-pixel ground-truth label buffer ([`crate::scene`] labels; 0
//! wherever the depth is 0). Rendering runs in parallel over rows with rayon;
//! row `v` of frame `f` draws its noise from
//! `Prng::derive(seed, &[STREAM_CAMERA, f, v])`, so a frame is bit-identical for
//! any thread count.

use gazegrasp_core::camera::{CameraError, Intrinsics};
use gazegrasp_core::depth::{DepthError, DepthFrame, DepthImage, metres_to_units};
use gazegrasp_core::math::{Point3, Pose, Vec3, pose_is_finite};
use gazegrasp_core::rng::Prng;
use rayon::prelude::*;

use crate::scene::{LABEL_NONE, Scene};

/// Stream tag under the camera seed for depth noise.
pub const STREAM_CAMERA: u64 = 0x4341_4d45; // "CAME"

/// The distance between the PS1080's pattern emitter and its depth CMOS,
/// metres: OpenNI2's `fEmitterDCmosDistance`, 7.5 cm in the reference
/// shift-to-depth constants (DOMAIN.md, DCL). Which side of the camera the
/// projector is on only mirrors the shadows; here it is +x (image right), so
/// shadows fall on the image-left side of objects, as in Kinect-class frames.
pub const CARMINE_PROJECTOR_BASELINE_M: f32 = 0.075;

/// How far short of a surface point the projector's ray may meet something
/// without shadowing it, metres (the surface itself, hit at a slightly
/// different place through its triangles' tolerance).
const SHADOW_TOLERANCE_M: f32 = 0.002;

/// Which parts of the sensor model are on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseModel {
    /// Axial (depth) Gaussian noise σz(z, θ).
    pub axial: bool,
    /// Lateral (pixel-position) Gaussian noise σL(θ).
    pub lateral: bool,
    /// Quantisation in inverse depth.
    pub quantisation: bool,
    /// The quantisation step in 1/z, 1/m (depth step ≈ `quant_coeff`·z²).
    pub quant_coeff: f32,
}

impl NoiseModel {
    /// The full Carmine model.
    pub const CARMINE: NoiseModel = NoiseModel {
        axial: true,
        lateral: true,
        quantisation: true,
        quant_coeff: 2.9e-3,
    };
    /// Exact depth (only the 100 µm output unit remains).
    pub const NONE: NoiseModel = NoiseModel {
        axial: false,
        lateral: false,
        quantisation: false,
        quant_coeff: 2.9e-3,
    };
}

/// The simulated camera's configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarmineConfig {
    /// Intrinsics (with distortion) of the depth image.
    pub intrinsics: Intrinsics,
    /// Nearest depth returned, metres.
    pub min_range_m: f32,
    /// Farthest depth returned, metres.
    pub max_range_m: f32,
    /// No return where the incidence angle exceeds this, radians.
    pub max_incidence_rad: f32,
    /// The noise model.
    pub noise: NoiseModel,
    /// Distance from the IR camera to the pattern projector along the
    /// camera's +x axis, metres (0 = no projector shadows; negative puts the
    /// projector on the −x side). A structured-light camera measures only
    /// surfaces both its camera and its projector see: a point the
    /// projector's ray meets something before is in shadow and gives no
    /// depth (Kinect-class frames' occlusion shadows beside objects). Off in
    /// [`CarmineConfig::vga`]; see [`CarmineConfig::with_projector_shadows`].
    pub projector_baseline_m: f32,
}

impl CarmineConfig {
    /// 640×480 with the calibrated intrinsics and full noise.
    pub fn vga() -> CarmineConfig {
        CarmineConfig {
            intrinsics: Intrinsics::CARMINE_1_09,
            min_range_m: 0.35,
            max_range_m: 1.4,
            max_incidence_rad: 75f32.to_radians(),
            noise: NoiseModel::CARMINE,
            projector_baseline_m: 0.0,
        }
    }

    /// The decimated 320×240 mode.
    pub fn qvga() -> CarmineConfig {
        CarmineConfig {
            intrinsics: Intrinsics::CARMINE_1_09.decimated(2),
            ..CarmineConfig::vga()
        }
    }

    /// The same camera with its projector's shadows: the pattern projector
    /// [`CARMINE_PROJECTOR_BASELINE_M`] along the camera's +x axis.
    pub fn with_projector_shadows(self) -> CarmineConfig {
        CarmineConfig {
            projector_baseline_m: CARMINE_PROJECTOR_BASELINE_M,
            ..self
        }
    }

    /// The same camera without noise.
    pub fn noise_free(self) -> CarmineConfig {
        CarmineConfig {
            noise: NoiseModel::NONE,
            ..self
        }
    }
}

impl Default for CarmineConfig {
    fn default() -> CarmineConfig {
        CarmineConfig::vga()
    }
}

/// Why a frame cannot be rendered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RenderError {
    /// The intrinsics are invalid.
    Camera(CameraError),
    /// The camera pose has a NaN or infinite component.
    NonFinitePose,
    /// Range, incidence or projector limits are not finite, or min ≥ max.
    BadLimits,
}

impl core::fmt::Display for RenderError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RenderError::Camera(e) => write!(f, "camera: {e}"),
            RenderError::NonFinitePose => f.write_str("camera pose is not finite"),
            RenderError::BadLimits => {
                f.write_str("camera range, incidence or projector limits are invalid")
            }
        }
    }
}

impl std::error::Error for RenderError {}

/// Axial standard deviation σz(z, θ) of Nguyen et al. (2012), metres, for depth
/// `z` (m) and incidence angle `theta` (rad).
pub fn axial_sigma_m(z: f32, theta: f32) -> f32 {
    let base = 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4);
    let sixty = core::f32::consts::FRAC_PI_3;
    if theta > sixty {
        let h = core::f32::consts::FRAC_PI_2 - theta;
        let h = h.max(1e-3);
        base + 0.0001 / z.max(1e-3).sqrt() * theta * theta / (h * h)
    } else {
        base
    }
}

/// Lateral standard deviation σL(θ) of Nguyen et al. (2012) in 640×480 pixels.
pub fn lateral_sigma_px(theta: f32) -> f32 {
    let h = (core::f32::consts::FRAC_PI_2 - theta).max(1e-3);
    0.8 + 0.035 * theta.max(0.0) / h
}

/// Quantises a depth uniformly in inverse depth with step `coeff` (1/m), the
/// disparity quantisation of a structured-light sensor: the depth step at z is
/// about `coeff`·z².
pub fn quantise_depth(z: f32, coeff: f32) -> f32 {
    if !(z > 0.0) || !(coeff > 0.0) {
        return z;
    }
    let w = (1.0 / z / coeff).round() * coeff;
    if w > 0.0 { 1.0 / w } else { z }
}

/// acos of `x` ∈ [0, 1] to within 7·10⁻⁵ rad (Abramowitz and Stegun 4.4.45),
/// several times faster than `f32::acos`, which dominated the render time.
fn acos_unit(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    (1.0 - x).sqrt() * (1.570_728_8 + x * (-0.212_114_4 + x * (0.074_261 - 0.018_729_3 * x)))
}

/// Two independent standard normal draws from one Box–Muller step, in `f32`
/// (the uniform has 24 bits, so draws are cut off at ±5.8σ).
fn normal_pair(rng: &mut Prng) -> (f32, f32) {
    let u1 = 1.0 - rng.next_f32(); // (0, 1]: the logarithm is finite
    let u2 = rng.next_f32();
    let r = (-2.0 * u1.ln()).sqrt();
    let (s, c) = (core::f32::consts::TAU * u2).sin_cos();
    (r * c, r * s)
}

/// One standard normal draw (the first of a Box–Muller pair).
fn normal_one(rng: &mut Prng) -> f32 {
    let u1 = 1.0 - rng.next_f32();
    let u2 = rng.next_f32();
    (-2.0 * u1.ln()).sqrt() * (core::f32::consts::TAU * u2).cos()
}

/// One rendered frame: depth in the core's format, optional labels, and the
/// camera it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderedFrame {
    /// The camera's intrinsics.
    pub intrinsics: Intrinsics,
    /// The camera pose, `world_from_camera` (optical frame).
    pub world_from_camera: Pose,
    /// Depth, row-major, 100 µm units, 0 = no return.
    pub depth: Vec<u16>,
    /// Per-pixel ground-truth surface labels (see [`crate::scene`]); 0 where the
    /// depth is 0. `None` when not requested.
    pub labels: Option<Vec<u16>>,
}

impl RenderedFrame {
    /// The depth as the core's image type.
    pub fn image(&self) -> Result<DepthImage<'_>, DepthError> {
        DepthImage::new(self.intrinsics.width, self.intrinsics.height, &self.depth)
    }

    /// The depth, camera and pose as the core's frame type.
    pub fn frame(&self) -> Result<DepthFrame<'_>, DepthError> {
        DepthFrame::new(self.image()?, self.intrinsics, self.world_from_camera)
    }

    /// The label at `(u, v)`, [`LABEL_NONE`] outside the image or without labels.
    pub fn label(&self, u: usize, v: usize) -> u16 {
        let w = self.intrinsics.width as usize;
        if u >= w {
            return LABEL_NONE;
        }
        self.labels
            .as_ref()
            .and_then(|l| l.get(v * w + u).copied())
            .unwrap_or(LABEL_NONE)
    }
}

/// What one pixel's ray meets.
struct Sample {
    /// Depth along the optical axis, metres.
    z: f32,
    /// Incidence angle, radians.
    theta: f32,
    /// The surface's label.
    label: u16,
    /// The surface point, world frame.
    point: Point3,
    /// The surface normal, turned toward the camera.
    normal: Vec3,
}

/// A Carmine ready to render: its configuration plus the table of undistorted
/// pixel rays, computed once with [`Intrinsics::ray`] at every pixel centre.
/// Rays at fractional pixel positions (lateral noise) are interpolated
/// bilinearly in that table; the lens distortion is smooth, so the error is far
/// below a micro-radian.
#[derive(Clone, Debug, PartialEq)]
pub struct Carmine {
    config: CarmineConfig,
    rays: Vec<Vec3>,
}

impl Carmine {
    /// Validates `config` and precomputes its ray table.
    pub fn new(config: CarmineConfig) -> Result<Carmine, RenderError> {
        config.intrinsics.validate().map_err(RenderError::Camera)?;
        let limits_ok = config.min_range_m.is_finite()
            && config.max_range_m.is_finite()
            && config.min_range_m < config.max_range_m
            && config.max_incidence_rad.is_finite()
            && config.noise.quant_coeff.is_finite()
            && config.projector_baseline_m.is_finite();
        if !limits_ok {
            return Err(RenderError::BadLimits);
        }
        let k = config.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let mut rays = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                rays.push(k.ray(u as f32, v as f32));
            }
        }
        Ok(Carmine { config, rays })
    }

    /// The configuration.
    pub fn config(&self) -> &CarmineConfig {
        &self.config
    }

    /// The undistorted ray (x, y, 1) through pixel position `(u, v)`: exact at
    /// pixel centres, bilinear in between (extrapolated past the border).
    pub fn ray(&self, u: f32, v: f32) -> Vec3 {
        let k = &self.config.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        if w < 2 || h < 2 || !u.is_finite() || !v.is_finite() {
            return k.ray(u, v);
        }
        let u0 = (u.floor().max(0.0) as usize).min(w - 2);
        let v0 = (v.floor().max(0.0) as usize).min(h - 2);
        let (fu, fv) = (u - u0 as f32, v - v0 as f32);
        let r = |uu: usize, vv: usize| self.rays[vv * w + uu];
        let top = r(u0, v0) * (1.0 - fu) + r(u0 + 1, v0) * fu;
        let bot = r(u0, v0 + 1) * (1.0 - fu) + r(u0 + 1, v0 + 1) * fu;
        top * (1.0 - fv) + bot * fv
    }

    /// Depth along the optical axis, incidence angle and label of the surface
    /// seen through pixel position `(u, v)`, with the surface point and its
    /// normal turned toward the camera.
    fn measure(
        &self,
        scene: &Scene,
        pose: &Pose,
        origin: &Point3,
        u: f32,
        v: f32,
    ) -> Option<Sample> {
        let r = self.ray(u, v);
        let len = r.norm();
        if !(len > 0.0) || !len.is_finite() {
            return None;
        }
        let dir = pose.rotation * (r / len);
        // Cast somewhat beyond max range so noise can bring a far point back in.
        let max_t = (self.config.max_range_m * 1.1 + 0.05) * len;
        let hit = scene.cast_ray(origin, &dir, max_t)?;
        let along = hit.normal.dot(&dir);
        let cos = along.abs().min(1.0);
        Some(Sample {
            z: hit.t / len,
            theta: acos_unit(cos),
            label: hit.label,
            point: origin + dir * hit.t,
            normal: if along > 0.0 { -hit.normal } else { hit.normal },
        })
    }

    /// Whether the projector, `projector_baseline_m` along the camera's +x
    /// axis, lights the sample's surface point: the surface faces it and its
    /// ray meets nothing up to [`SHADOW_TOLERANCE_M`] short of the point.
    fn lit(&self, scene: &Scene, pose: &Pose, origin: &Point3, s: &Sample) -> bool {
        let b = self.config.projector_baseline_m;
        if b == 0.0 {
            return true;
        }
        let projector = origin + pose.rotation * Vec3::new(b, 0.0, 0.0);
        let to = s.point - projector;
        let dist = to.norm();
        if !(dist > SHADOW_TOLERANCE_M) || s.normal.dot(&to) >= 0.0 {
            // The projector behind the surface (or at it) lights nothing.
            return false;
        }
        scene
            .cast_ray(&projector, &(to / dist), dist - SHADOW_TOLERANCE_M)
            .is_none()
    }

    /// Renders one frame of `scene` from `world_from_camera`. The noise of
    /// frame number `frame` comes from
    /// `Prng::derive(seed, &[STREAM_CAMERA, frame, row])`.
    pub fn render(
        &self,
        scene: &Scene,
        world_from_camera: &Pose,
        seed: u64,
        frame: u64,
        with_labels: bool,
    ) -> Result<RenderedFrame, RenderError> {
        if !pose_is_finite(world_from_camera) {
            return Err(RenderError::NonFinitePose);
        }
        let cfg = &self.config;
        let k = cfg.intrinsics;
        let w = k.width as usize;
        let mut depth = vec![0u16; self.rays.len()];
        let mut labels = vec![LABEL_NONE; self.rays.len()];
        let origin = Point3::from(world_from_camera.translation.vector);
        let lateral_scale = k.width as f32 / 640.0;
        let noise = cfg.noise;
        depth
            .par_chunks_mut(w)
            .zip(labels.par_chunks_mut(w))
            .enumerate()
            .for_each(|(row, (drow, lrow))| {
                let mut rng = Prng::derive(seed, &[STREAM_CAMERA, frame, row as u64]);
                let vf = row as f32;
                for (col, (d, l)) in drow.iter_mut().zip(lrow.iter_mut()).enumerate() {
                    let uf = col as f32;
                    let mut m = self.measure(scene, world_from_camera, &origin, uf, vf);
                    if noise.lateral {
                        let theta = m.map_or(0.0, |x| x.theta);
                        let s = lateral_sigma_px(theta) * lateral_scale;
                        let (du, dv) = normal_pair(&mut rng);
                        m = self.measure(
                            scene,
                            world_from_camera,
                            &origin,
                            uf + du * s,
                            vf + dv * s,
                        );
                    }
                    let Some(sample) = m else {
                        continue;
                    };
                    let (mut z, theta, label) = (sample.z, sample.theta, sample.label);
                    if theta > cfg.max_incidence_rad
                        || !self.lit(scene, world_from_camera, &origin, &sample)
                    {
                        continue;
                    }
                    if noise.axial {
                        z += axial_sigma_m(z, theta) * normal_one(&mut rng);
                    }
                    if noise.quantisation {
                        z = quantise_depth(z, noise.quant_coeff);
                    }
                    if !(z >= cfg.min_range_m && z <= cfg.max_range_m) {
                        continue;
                    }
                    let units = metres_to_units(z);
                    if units != 0 {
                        *d = units;
                        *l = label;
                    }
                }
            });
        Ok(RenderedFrame {
            intrinsics: k,
            world_from_camera: *world_from_camera,
            depth,
            labels: with_labels.then_some(labels),
        })
    }
}

/// Renders one frame with a camera built for this call (see
/// [`Carmine::render`]); build a [`Carmine`] once to render many frames.
pub fn render(
    scene: &Scene,
    cfg: &CarmineConfig,
    world_from_camera: &Pose,
    seed: u64,
    frame: u64,
    with_labels: bool,
) -> Result<RenderedFrame, RenderError> {
    Carmine::new(*cfg)?.render(scene, world_from_camera, seed, frame, with_labels)
}

/// The simulated camera as a device: a configuration, a seed, and a frame
/// counter so consecutive captures draw fresh noise.
#[derive(Clone, Debug)]
pub struct SimCamera {
    camera: Carmine,
    /// The noise seed (e.g. derived from the trial seed).
    pub seed: u64,
    frames: u64,
}

impl SimCamera {
    /// A camera with `config` and noise seed `seed`; the first capture is frame 0.
    pub fn new(config: CarmineConfig, seed: u64) -> Result<SimCamera, RenderError> {
        Ok(SimCamera {
            camera: Carmine::new(config)?,
            seed,
            frames: 0,
        })
    }

    /// The camera model.
    pub fn config(&self) -> &CarmineConfig {
        self.camera.config()
    }

    /// Frames captured so far.
    pub fn frame_count(&self) -> u64 {
        self.frames
    }

    /// Makes the next capture frame `n` (resuming from a checkpoint).
    pub fn set_frame_count(&mut self, n: u64) {
        self.frames = n;
    }

    /// Captures the next frame of `scene` from `world_from_camera`.
    pub fn capture(
        &mut self,
        scene: &Scene,
        world_from_camera: &Pose,
        with_labels: bool,
    ) -> Result<RenderedFrame, RenderError> {
        let f = self.camera.render(
            scene,
            world_from_camera,
            self.seed,
            self.frames,
            with_labels,
        )?;
        self.frames += 1;
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigma_formulae_at_reference_points() {
        assert!((axial_sigma_m(0.4, 0.0) - 0.0012).abs() < 1e-7);
        assert!((axial_sigma_m(1.4, 0.3) - (0.0012 + 0.0019)).abs() < 1e-6);
        // Beyond 60° the angular term adds; at 70°: θ²/(π/2−θ)² = 12.25... · 1e-4/√z.
        let t = 70f32.to_radians();
        let extra = 1e-4 / 1.0f32.sqrt() * t * t / ((core::f32::consts::FRAC_PI_2 - t).powi(2));
        assert!((axial_sigma_m(1.0, t) - (0.0012 + 0.0019 * 0.36 + extra)).abs() < 1e-6);
        assert!((lateral_sigma_px(0.0) - 0.8).abs() < 1e-6);
        assert!(lateral_sigma_px(1.2) > lateral_sigma_px(0.6));
    }

    #[test]
    fn fast_acos_is_within_1e_4_rad() {
        for i in 0..=1000 {
            let x = i as f32 / 1000.0;
            assert!((acos_unit(x) - x.acos()).abs() < 1e-4, "x {x}");
        }
    }

    #[test]
    fn quantisation_step_grows_with_z_squared() {
        for &z in &[0.5f32, 0.8, 1.2] {
            // Two depths one step apart in 1/z quantise to values c·z² apart.
            let q = quantise_depth(z, 2.9e-3);
            let w = 1.0 / q;
            let next = 1.0 / (w - 2.9e-3);
            let step = next - q;
            assert!(
                (step - 2.9e-3 * z * z).abs() / (2.9e-3 * z * z) < 0.02,
                "z {z}"
            );
            assert!((q - z).abs() <= 0.5 * 2.9e-3 * z * z * 1.05);
        }
        assert_eq!(quantise_depth(0.0, 2.9e-3), 0.0);
        assert!(quantise_depth(f32::NAN, 2.9e-3).is_nan());
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let s = crate::scene::builtin_scene("coke").unwrap();
        let mut pose = Pose::identity();
        pose.translation.vector.x = f32::NAN;
        let cfg = CarmineConfig::vga();
        assert_eq!(
            render(&s, &cfg, &pose, 0, 0, false).unwrap_err(),
            RenderError::NonFinitePose
        );
        let mut bad = cfg;
        bad.intrinsics.width = 0;
        assert!(matches!(
            render(&s, &bad, &Pose::identity(), 0, 0, false),
            Err(RenderError::Camera(_))
        ));
        let mut bad = cfg;
        bad.min_range_m = 2.0;
        assert_eq!(
            render(&s, &bad, &Pose::identity(), 0, 0, false).unwrap_err(),
            RenderError::BadLimits
        );
    }
}
