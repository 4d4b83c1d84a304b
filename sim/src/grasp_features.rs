//! Curvature estimation for the demonstration clouds.
//!
//! The analytic samples of [`gazegrasp_core::grasp::synthetic`] carry exact
//! normals but, at the creases of a box, the curvature of their own face (0),
//! whereas a cloud seen by a camera gets its features from a neighbourhood
//! (≈ 1.5 cm, DOMAIN.md), where a crease reads as strongly curved. So the
//! demonstration cloud's curvatures are re-estimated from neighbourhoods: for
//! each point the 2 × 2 shape operator S of the tangent plane is fitted by least
//! squares to the normal differences of its neighbours, `n_j − n ≈ S (q_j − p)`
//! (the Weingarten map; a discrete version of Rusinkiewicz, "Estimating
//! curvatures and their derivatives on triangle meshes", 2004). Its eigenvalues
//! are k1 ≥ k2 (positive on convex surfaces, as in
//! [`gazegrasp_core::surface`]) and the eigenvector of k1 is d1.

use gazegrasp_core::math::Vec3;
use gazegrasp_core::surface::{SurfacePoint, any_perpendicular};
use std::collections::HashMap;

/// Re-estimates k1, k2 and d1 of every point from its neighbours within
/// `radius` (normals are kept).
pub fn estimate_curvatures(cloud: &mut [SurfacePoint], radius: f32) {
    let cell = radius.max(1e-3);
    let key = |p: &Vec3| {
        (
            (p.x / cell).floor() as i32,
            (p.y / cell).floor() as i32,
            (p.z / cell).floor() as i32,
        )
    };
    let mut grid: HashMap<(i32, i32, i32), Vec<usize>> = HashMap::new();
    for (i, p) in cloud.iter().enumerate() {
        grid.entry(key(&p.p)).or_default().push(i);
    }
    let src: Vec<SurfacePoint> = cloud.to_vec();
    for (i, out) in cloud.iter_mut().enumerate() {
        let p = &src[i];
        let t1 = any_perpendicular(&p.n);
        let t2 = p.n.cross(&t1);
        // Normal equations of [u1 u2 0; 0 u1 u2] (s11 s12 s22)ᵀ = dn.
        let mut ata = nalgebra::Matrix3::<f64>::zeros();
        let mut atb = nalgebra::Vector3::<f64>::zeros();
        let mut count = 0;
        let (kx, ky, kz) = key(&p.p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = grid.get(&(kx + dx, ky + dy, kz + dz)) else {
                        continue;
                    };
                    for &j in list {
                        if j == i {
                            continue;
                        }
                        let q = &src[j];
                        let d = q.p - p.p;
                        if d.norm() > radius || q.n.dot(&p.n) < -0.5 {
                            continue;
                        }
                        let (u1, u2) = (d.dot(&t1) as f64, d.dot(&t2) as f64);
                        let dn = q.n - p.n;
                        let (b1, b2) = (dn.dot(&t1) as f64, dn.dot(&t2) as f64);
                        let r1 = nalgebra::Vector3::new(u1, u2, 0.0);
                        let r2 = nalgebra::Vector3::new(0.0, u1, u2);
                        ata += r1 * r1.transpose() + r2 * r2.transpose();
                        atb += r1 * b1 + r2 * b2;
                        count += 1;
                    }
                }
            }
        }
        if count < 3 {
            continue;
        }
        let Some(s) = ata.try_inverse().map(|inv| inv * atb) else {
            continue;
        };
        let m = nalgebra::Matrix2::new(s[0], s[1], s[1], s[2]);
        let e = m.symmetric_eigen();
        let (i1, i2) = if e.eigenvalues[0] >= e.eigenvalues[1] {
            (0, 1)
        } else {
            (1, 0)
        };
        let v = e.eigenvectors.column(i1);
        let d1 = (t1 * v[0] as f32 + t2 * v[1] as f32).normalize();
        out.k1 = e.eigenvalues[i1] as f32;
        out.k2 = e.eigenvalues[i2] as f32;
        out.d1 = if gazegrasp_core::math::is_finite3(&d1) {
            d1
        } else {
            t1
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazegrasp_core::grasp::synthetic;

    #[test]
    fn sphere_and_cylinder_curvatures_are_recovered() {
        let mut s = Vec::new();
        synthetic::sphere_surface(Vec3::zeros(), 0.04, 0.003, |p| s.push(p));
        estimate_curvatures(&mut s, 0.015);
        for p in &s {
            assert!(
                (p.k1 - 25.0).abs() < 2.0 && (p.k2 - 25.0).abs() < 2.0,
                "{} {}",
                p.k1,
                p.k2
            );
        }
        let mut c = Vec::new();
        synthetic::cylinder_surface(Vec3::zeros(), 0.035, 0.2, 0.003, false, |p| c.push(p));
        estimate_curvatures(&mut c, 0.015);
        // Side points away from the rim: k1 = 1/r around, k2 = 0 along the axis.
        let mut n = 0;
        for p in c
            .iter()
            .filter(|p| p.n.z.abs() < 0.1 && p.p.z > 0.03 && p.p.z < 0.17)
        {
            assert!(
                (p.k1 - 1.0 / 0.035).abs() < 2.0 && p.k2.abs() < 2.0,
                "{} {}",
                p.k1,
                p.k2
            );
            assert!(p.d1.z.abs() < 0.2);
            n += 1;
        }
        assert!(n > 100);
    }

    #[test]
    fn box_creases_read_as_curved() {
        let mut b = Vec::new();
        synthetic::box_surface(
            Vec3::zeros(),
            Vec3::new(0.03, 0.03, 0.03),
            0.003,
            true,
            |p| b.push(p),
        );
        estimate_curvatures(&mut b, 0.015);
        let centre = b
            .iter()
            .find(|p| p.p.x.abs() < 0.003 && p.p.y.abs() < 0.003 && p.p.z > 0.0)
            .unwrap();
        assert!(centre.k1.abs() < 1.0);
        let edge = b
            .iter()
            .find(|p| p.p.z > 0.029 && p.p.x > 0.027 && p.p.y.abs() < 0.003)
            .unwrap();
        assert!(edge.k1 > 20.0, "{}", edge.k1);
    }
}
