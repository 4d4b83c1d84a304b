//! Analytic surface clouds: points with exact normals and principal curvatures
//! sampled on boxes, cylinders and spheres.
//!
//! The demonstrations are recorded on such clouds (the training objects are
//! primitives), and tests use them where the simulator's perception is not
//! needed. Curvatures follow [`crate::surface`]: a cylinder of radius r has
//! k1 = 1/r along its circumference (d1) and k2 = 0; a sphere k1 = k2 = 1/r;
//! faces of a box 0. Every generator calls `f` once per point, deterministically.

use crate::math::Vec3;
use crate::surface::{SurfacePoint, any_perpendicular};

/// Samples the faces of an axis-aligned box centred at `center` with half
/// extents `half` on a grid of about `spacing`; the bottom face (−z) only when
/// `bottom` (a box standing on a table shows no bottom).
pub fn box_surface(
    center: Vec3,
    half: Vec3,
    spacing: f32,
    bottom: bool,
    mut f: impl FnMut(SurfacePoint),
) {
    let spacing = if spacing.is_finite() && spacing > 1e-4 {
        spacing
    } else {
        0.005
    };
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            if axis == 2 && sign < 0.0 && !bottom {
                continue;
            }
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let nu = ((2.0 * half[u] / spacing) as usize).max(1);
            let nv = ((2.0 * half[v] / spacing) as usize).max(1);
            let mut n = Vec3::zeros();
            n[axis] = sign;
            for i in 0..nu {
                for j in 0..nv {
                    let mut p = center;
                    p[axis] += sign * half[axis];
                    p[u] += -half[u] + (i as f32 + 0.5) * 2.0 * half[u] / nu as f32;
                    p[v] += -half[v] + (j as f32 + 0.5) * 2.0 * half[v] / nv as f32;
                    let mut d1 = Vec3::zeros();
                    d1[u] = 1.0;
                    f(SurfacePoint {
                        p,
                        n,
                        k1: 0.0,
                        k2: 0.0,
                        d1,
                    });
                }
            }
        }
    }
}

/// Samples a vertical cylinder with its base centre at `base`, radius `r` and
/// height `h`: the side, the top cap, and the bottom cap when `bottom`.
pub fn cylinder_surface(
    base: Vec3,
    r: f32,
    h: f32,
    spacing: f32,
    bottom: bool,
    mut f: impl FnMut(SurfacePoint),
) {
    let spacing = if spacing.is_finite() && spacing > 1e-4 {
        spacing
    } else {
        0.005
    };
    let na = ((core::f32::consts::TAU * r / spacing) as usize).max(3);
    let nh = ((h / spacing) as usize).max(1);
    for i in 0..na {
        let a = (i as f32 + 0.5) * core::f32::consts::TAU / na as f32;
        let (s, c) = (libm::sinf(a), libm::cosf(a));
        let n = Vec3::new(c, s, 0.0);
        for j in 0..nh {
            let z = (j as f32 + 0.5) * h / nh as f32;
            f(SurfacePoint {
                p: base + Vec3::new(r * c, r * s, z),
                n,
                k1: 1.0 / r,
                k2: 0.0,
                d1: Vec3::new(-s, c, 0.0),
            });
        }
    }
    let caps: &[(f32, f32)] = if bottom {
        &[(1.0, 1.0), (-1.0, 0.0)]
    } else {
        &[(1.0, 1.0)]
    };
    for &(sign, at) in caps {
        let nr = ((r / spacing) as usize).max(1);
        for k in 0..nr {
            let rr = (k as f32 + 0.5) * r / nr as f32;
            let m = ((core::f32::consts::TAU * rr / spacing) as usize).max(1);
            for i in 0..m {
                let a = (i as f32 + 0.5) * core::f32::consts::TAU / m as f32;
                let n = Vec3::new(0.0, 0.0, sign);
                f(SurfacePoint {
                    p: base + Vec3::new(rr * libm::cosf(a), rr * libm::sinf(a), at * h),
                    n,
                    k1: 0.0,
                    k2: 0.0,
                    d1: any_perpendicular(&n),
                });
            }
        }
    }
}

/// Samples a sphere (Fibonacci lattice) of radius `r` at `center` with about
/// `spacing` between points.
pub fn sphere_surface(center: Vec3, r: f32, spacing: f32, mut f: impl FnMut(SurfacePoint)) {
    let spacing = if spacing.is_finite() && spacing > 1e-4 {
        spacing
    } else {
        0.005
    };
    let n = ((4.0 * core::f32::consts::PI * r * r / (spacing * spacing)) as usize).max(4);
    let golden = core::f32::consts::PI * (3.0 - libm::sqrtf(5.0));
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
        let rho = libm::sqrtf((1.0 - z * z).max(0.0));
        let a = golden * i as f32;
        let dir = Vec3::new(rho * libm::cosf(a), rho * libm::sinf(a), z);
        f(SurfacePoint {
            p: center + dir * r,
            n: dir,
            k1: 1.0 / r,
            k2: 1.0 / r,
            d1: any_perpendicular(&dir),
        });
    }
}
