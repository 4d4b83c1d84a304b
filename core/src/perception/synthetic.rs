//! Analytic depth rendering of primitive shapes (plane, sphere, capped cylinder,
//! box) with a Carmine-like noise model, for tests and benchmarks of the
//! perception pipeline that must not depend on the simulator.
//!
//! Each pixel's undistorted ray is intersected exactly with every primitive; the
//! nearest hit gives the depth along the optical axis and the per-pixel label
//! (primitive index + 1, 0 for no hit). The noise follows Nguyen, Izadi and
//! Lovell (3DIMPVT 2012) as given in DOMAIN.md: axial σz = 0.0012 +
//! 0.0019 (z − 0.4)² m, plus 0.0001/√z · θ²/(π/2 − θ)² beyond 60° incidence,
//! no return beyond `max_incidence` or outside the range, optional disparity
//! quantisation (inverse depth in steps of 2.9e−3 m⁻¹, i.e. depth steps of about
//! 2.9e−3 z²), and the 100 µm units of the depth format. Lateral noise is not
//! modelled. Every draw comes from the caller's [`Prng`].

use crate::camera::Intrinsics;
use crate::depth::metres_to_units;
use crate::math::{Mat3, Pose, Vec3, is_finite3};
use crate::rng::Prng;

/// A primitive shape in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Primitive {
    /// The plane `normal · x = offset` (unit normal), seen from both sides.
    Plane {
        /// Unit normal.
        normal: Vec3,
        /// Offset along the normal.
        offset: f32,
    },
    /// A solid sphere.
    Sphere {
        /// Centre.
        center: Vec3,
        /// Radius.
        radius: f32,
    },
    /// A solid cylinder with flat caps.
    Cylinder {
        /// Centre of the bottom cap.
        base: Vec3,
        /// Unit axis from the bottom cap to the top cap.
        axis: Vec3,
        /// Radius.
        radius: f32,
        /// Length along the axis.
        height: f32,
    },
    /// A solid box.
    Box {
        /// Pose of the box centre, `world_from_box`.
        pose: Pose,
        /// Half extents along the box axes.
        half: Vec3,
    },
}

/// A ray hit: the ray parameter and the outward unit normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter (the hit is at `origin + t · dir`).
    pub t: f32,
    /// Outward unit normal at the hit.
    pub normal: Vec3,
}

impl Primitive {
    /// Nearest hit with `t > 1e-6` along `o + t d` (d need not be unit).
    pub fn intersect(&self, o: &Vec3, d: &Vec3) -> Option<Hit> {
        match *self {
            Primitive::Plane { normal, offset } => {
                let den = normal.dot(d);
                if den.abs() < 1e-12 {
                    return None;
                }
                let t = (offset - normal.dot(o)) / den;
                (t > 1e-6).then_some(Hit {
                    t,
                    normal: if den < 0.0 { normal } else { -normal },
                })
            }
            Primitive::Sphere { center, radius } => {
                let oc = o - center;
                let a = d.dot(d);
                let b = oc.dot(d);
                let c = oc.dot(&oc) - radius * radius;
                let disc = b * b - a * c;
                if !(disc >= 0.0) {
                    return None;
                }
                let s = libm::sqrtf(disc);
                let t = if (-b - s) / a > 1e-6 {
                    (-b - s) / a
                } else {
                    (-b + s) / a
                };
                if !(t > 1e-6) {
                    return None;
                }
                let p = o + d * t;
                Some(Hit {
                    t,
                    normal: (p - center) / radius,
                })
            }
            Primitive::Cylinder {
                base,
                axis,
                radius,
                height,
            } => {
                let mut best: Option<Hit> = None;
                let mut take = |h: Hit| {
                    if h.t > 1e-6 && best.is_none_or(|b| h.t < b.t) {
                        best = Some(h);
                    }
                };
                // Side: |(o + t d − base)⊥|² = r².
                let ob = o - base;
                let dp = d - axis * axis.dot(d);
                let op = ob - axis * axis.dot(&ob);
                let a = dp.dot(&dp);
                if a > 1e-12 {
                    let b = op.dot(&dp);
                    let c = op.dot(&op) - radius * radius;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        let s = libm::sqrtf(disc);
                        for t in [(-b - s) / a, (-b + s) / a] {
                            let p = o + d * t;
                            let h = axis.dot(&(p - base));
                            if (0.0..=height).contains(&h) {
                                let radial = (p - base) - axis * h;
                                take(Hit {
                                    t,
                                    normal: radial / radius,
                                });
                            }
                        }
                    }
                }
                // Caps.
                let den = axis.dot(d);
                if den.abs() > 1e-12 {
                    for (h, nrm) in [(0.0f32, -axis), (height, axis)] {
                        let t = (h - axis.dot(&ob)) / den;
                        let p = o + d * t;
                        let q = (p - base) - axis * h;
                        if q.norm_squared() <= radius * radius {
                            take(Hit { t, normal: nrm });
                        }
                    }
                }
                best
            }
            Primitive::Box { pose, half } => {
                let ol = pose.inverse_transform_point(&(*o).into()).coords;
                let dl = pose.inverse_transform_vector(d);
                let mut t0 = f32::NEG_INFINITY;
                let mut t1 = f32::INFINITY;
                let mut ax0 = 0usize;
                let mut s0 = 0.0f32;
                for k in 0..3 {
                    if dl[k].abs() < 1e-12 {
                        if ol[k].abs() > half[k] {
                            return None;
                        }
                        continue;
                    }
                    let ta = (-half[k] - ol[k]) / dl[k];
                    let tb = (half[k] - ol[k]) / dl[k];
                    let (tn, tf, sn) = if ta < tb {
                        (ta, tb, -1.0)
                    } else {
                        (tb, ta, 1.0)
                    };
                    if tn > t0 {
                        t0 = tn;
                        ax0 = k;
                        s0 = sn;
                    }
                    t1 = t1.min(tf);
                }
                if !(t0 <= t1) || !(t0 > 1e-6) {
                    return None;
                }
                let mut nl = Vec3::zeros();
                nl[ax0] = s0;
                Some(Hit {
                    t: t0,
                    normal: pose.rotation * nl,
                })
            }
        }
    }

    /// Distance from `p` to the primitive's surface and the outward normal of
    /// the nearest surface point (for scoring estimated normals).
    pub fn nearest_surface(&self, p: &Vec3) -> (f32, Vec3) {
        match *self {
            Primitive::Plane { normal, offset } => ((normal.dot(p) - offset).abs(), normal),
            Primitive::Sphere { center, radius } => {
                let d = p - center;
                let l = d.norm().max(1e-12);
                ((l - radius).abs(), d / l)
            }
            Primitive::Cylinder {
                base,
                axis,
                radius,
                height,
            } => {
                let d = p - base;
                let h = axis.dot(&d);
                let radial = d - axis * h;
                let rl = radial.norm();
                let side_dir = if rl > 1e-9 { radial / rl } else { Vec3::x() };
                // Distances to the side (clamped to its height) and to each cap.
                let hs = h.clamp(0.0, height);
                let side = libm::hypotf((rl - radius).abs(), h - hs);
                let cap = |hc: f32| {
                    let over = (rl - radius).max(0.0);
                    libm::hypotf(h - hc, over)
                };
                let bot = cap(0.0);
                let top = cap(height);
                if side <= bot && side <= top {
                    (side, side_dir)
                } else if top <= bot {
                    (top, axis)
                } else {
                    (bot, -axis)
                }
            }
            Primitive::Box { pose, half } => {
                let l = pose.inverse_transform_point(&(*p).into()).coords;
                let mut best = (f32::INFINITY, Vec3::z());
                for k in 0..3 {
                    for s in [-1.0f32, 1.0] {
                        let mut q = l;
                        q[k] = s * half[k];
                        for j in 0..3 {
                            if j != k {
                                q[j] = q[j].clamp(-half[j], half[j]);
                            }
                        }
                        let dist = (q - l).norm();
                        if dist < best.0 {
                            let mut nl = Vec3::zeros();
                            nl[k] = s;
                            best = (dist, pose.rotation * nl);
                        }
                    }
                }
                best
            }
        }
    }
}

/// The sensor model of [`render`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorModel {
    /// Draw axial noise.
    pub noise: bool,
    /// Quantise inverse depth in steps of `disparity_step` (m⁻¹).
    pub quantise: bool,
    /// Inverse-depth step (m⁻¹); 2.9e−3 for the Carmine.
    pub disparity_step: f32,
    /// Largest incidence angle with a return (rad).
    pub max_incidence: f32,
    /// Shortest range with a return (m).
    pub min_range: f32,
    /// Longest range with a return (m).
    pub max_range: f32,
}

impl SensorModel {
    /// The Carmine 1.09 short-range model with noise on.
    pub const CARMINE: SensorModel = SensorModel {
        noise: true,
        quantise: false,
        disparity_step: 2.9e-3,
        max_incidence: 1.35,
        min_range: 0.35,
        max_range: 1.4,
    };

    /// The same without noise or quantisation.
    pub const IDEAL: SensorModel = SensorModel {
        noise: false,
        quantise: false,
        ..SensorModel::CARMINE
    };

    /// Axial standard deviation (m) at depth `z` and incidence `theta`.
    pub fn sigma_z(z: f32, theta: f32) -> f32 {
        let base = 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4);
        let lim = core::f32::consts::FRAC_PI_3;
        if theta > lim {
            let q = core::f32::consts::FRAC_PI_2 - theta;
            base + 0.0001 / libm::sqrtf(z.max(1e-3)) * theta * theta / (q * q).max(1e-6)
        } else {
            base
        }
    }
}

/// Errors of [`render`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RenderError {
    /// A buffer is shorter than the image.
    BufferTooSmall,
    /// The intrinsics or pose are not usable.
    BadCamera,
}

impl core::fmt::Display for RenderError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RenderError::BufferTooSmall => f.write_str("render buffer shorter than the image"),
            RenderError::BadCamera => f.write_str("camera intrinsics or pose not usable"),
        }
    }
}

impl core::error::Error for RenderError {}

/// Renders `prims` from `world_from_camera` into `depth` (100 µm units) and
/// `labels` (primitive index + 1; 0 for no return), both row-major of the
/// camera's size (`labels` may be empty). Returns the pixels with a return.
pub fn render(
    prims: &[Primitive],
    k: &Intrinsics,
    world_from_camera: &Pose,
    model: &SensorModel,
    rng: &mut Prng,
    depth: &mut [u16],
    labels: &mut [u8],
) -> Result<usize, RenderError> {
    k.validate().map_err(|_| RenderError::BadCamera)?;
    if !crate::math::pose_is_finite(world_from_camera) {
        return Err(RenderError::BadCamera);
    }
    let n = k.pixel_count();
    if depth.len() < n || (!labels.is_empty() && labels.len() < n) {
        return Err(RenderError::BufferTooSmall);
    }
    let rot: Mat3 = world_from_camera.rotation.to_rotation_matrix().into_inner();
    let o = world_from_camera.translation.vector;
    let w = k.width as usize;
    let mut count = 0;
    for i in 0..n {
        let ray = k.ray((i % w) as f32, (i / w) as f32);
        let d = rot * ray;
        let mut best: Option<(Hit, usize)> = None;
        for (j, pr) in prims.iter().enumerate() {
            if let Some(h) = pr.intersect(&o, &d) {
                if best.is_none_or(|(b, _)| h.t < b.t) {
                    best = Some((h, j));
                }
            }
        }
        let mut out_d = 0u16;
        let mut out_l = 0u8;
        if let Some((h, j)) = best {
            // With ray = (x, y, 1) in the camera frame, t is the optical depth.
            let mut z = h.t;
            let cos_inc = (-h.normal.dot(&d) / d.norm()).clamp(-1.0, 1.0);
            let theta = libm::acosf(cos_inc.abs());
            if theta <= model.max_incidence && z >= model.min_range && z <= model.max_range {
                if model.noise {
                    z += rng.normal() * SensorModel::sigma_z(z, theta);
                }
                if model.quantise && model.disparity_step > 0.0 && z > 0.0 {
                    let q = libm::roundf((1.0 / z) / model.disparity_step);
                    if q > 0.0 {
                        z = 1.0 / (q * model.disparity_step);
                    }
                }
                if is_finite3(&Vec3::new(z, 0.0, 0.0)) {
                    out_d = metres_to_units(z);
                    if out_d != 0 {
                        out_l = (j + 1).min(255) as u8;
                        count += 1;
                    }
                }
            }
        }
        depth[i] = out_d;
        if !labels.is_empty() {
            labels[i] = out_l;
        }
    }
    Ok(count)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::look_at;

    #[test]
    fn rays_hit_primitives_where_expected() {
        let o = Vec3::new(0.0, 0.0, 1.0);
        let d = Vec3::new(0.0, 0.0, -2.0);
        let s = Primitive::Sphere {
            center: Vec3::zeros(),
            radius: 0.1,
        };
        let h = s.intersect(&o, &d).unwrap();
        assert!((h.t - 0.45).abs() < 1e-6 && (h.normal - Vec3::z()).norm() < 1e-6);
        let c = Primitive::Cylinder {
            base: Vec3::zeros(),
            axis: Vec3::z(),
            radius: 0.05,
            height: 0.2,
        };
        let h = c.intersect(&o, &d).unwrap();
        assert!((h.t - 0.4).abs() < 1e-6 && (h.normal - Vec3::z()).norm() < 1e-6);
        let h = c
            .intersect(&Vec3::new(1.0, 0.0, 0.1), &Vec3::new(-1.0, 0.0, 0.0))
            .unwrap();
        assert!((h.t - 0.95).abs() < 1e-6 && (h.normal - Vec3::x()).norm() < 1e-6);
        let b = Primitive::Box {
            pose: Pose::translation(0.0, 0.0, 0.1),
            half: Vec3::new(0.05, 0.05, 0.1),
        };
        let h = b.intersect(&o, &d).unwrap();
        assert!((h.t - 0.4).abs() < 1e-6 && (h.normal - Vec3::z()).norm() < 1e-6);
        let p = Primitive::Plane {
            normal: Vec3::z(),
            offset: 0.0,
        };
        assert!((p.intersect(&o, &d).unwrap().t - 0.5).abs() < 1e-6);
        assert!(p.intersect(&o, &-d).is_none());
    }

    #[test]
    fn noise_free_render_is_exact_and_noise_has_the_model_sigma() {
        let k = Intrinsics::ideal(64, 48, 60.0);
        let pose = look_at(Vec3::new(0.0, 0.0, 0.8), Vec3::zeros(), Vec3::y());
        let plane = [Primitive::Plane {
            normal: Vec3::z(),
            offset: 0.0,
        }];
        let mut d = [0u16; 64 * 48];
        let mut l = [0u8; 64 * 48];
        let mut rng = Prng::new(1);
        let n = render(
            &plane,
            &k,
            &pose,
            &SensorModel::IDEAL,
            &mut rng,
            &mut d,
            &mut l,
        )
        .unwrap();
        assert_eq!(n, 64 * 48);
        assert!(d.iter().all(|&v| v == 8000) && l.iter().all(|&v| v == 1));
        render(
            &plane,
            &k,
            &pose,
            &SensorModel::CARMINE,
            &mut rng,
            &mut d,
            &mut l,
        )
        .unwrap();
        let (mut s, mut s2) = (0.0f64, 0.0f64);
        for &v in &d {
            let e = v as f64 * 1e-4 - 0.8;
            s += e;
            s2 += e * e;
        }
        let nn = d.len() as f64;
        let sd = (s2 / nn - (s / nn) * (s / nn)).sqrt();
        let want = SensorModel::sigma_z(0.8, 0.0) as f64;
        assert!((sd / want - 1.0).abs() < 0.1, "sd {sd} want {want}");
    }
}
