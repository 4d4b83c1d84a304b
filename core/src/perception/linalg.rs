//! Small dense linear algebra for perception: the symmetric 3×3 eigenproblem
//! (cyclic Jacobi rotations, Golub & Van Loan §8.5) behind every PCA fit, and a
//! Cholesky solve for the 6×6 normal equations of the quadric fit.
//!
//! Both run in `f32`, allocate nothing, take a bounded number of steps and never
//! panic; they report failure instead of returning garbage.

// Index loops mirror the textbook formulas here.
#![allow(clippy::needless_range_loop)]

use crate::math::Vec3;

/// Accumulated first and second moments of a set of 3-D offsets.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Moments {
    pub n: f32,
    pub s: [f32; 3],
    /// Upper triangle: xx, xy, xz, yy, yz, zz.
    pub ss: [f32; 6],
}

impl Moments {
    #[inline(always)]
    pub fn add(&mut self, d: &Vec3) {
        self.n += 1.0;
        self.s[0] += d.x;
        self.s[1] += d.y;
        self.s[2] += d.z;
        self.ss[0] += d.x * d.x;
        self.ss[1] += d.x * d.y;
        self.ss[2] += d.x * d.z;
        self.ss[3] += d.y * d.y;
        self.ss[4] += d.y * d.z;
        self.ss[5] += d.z * d.z;
    }

    pub fn merge(&mut self, o: &Moments) {
        self.n += o.n;
        for i in 0..3 {
            self.s[i] += o.s[i];
        }
        for i in 0..6 {
            self.ss[i] += o.ss[i];
        }
    }

    /// Mean offset.
    pub fn mean(&self) -> Vec3 {
        if !(self.n > 0.0) {
            return Vec3::zeros();
        }
        Vec3::new(self.s[0], self.s[1], self.s[2]) / self.n
    }

    /// Covariance about the mean (biased, divided by n).
    pub fn covariance(&self) -> [[f32; 3]; 3] {
        let m = self.mean();
        let inv = if self.n > 0.0 { 1.0 / self.n } else { 0.0 };
        let xx = self.ss[0] * inv - m.x * m.x;
        let xy = self.ss[1] * inv - m.x * m.y;
        let xz = self.ss[2] * inv - m.x * m.z;
        let yy = self.ss[3] * inv - m.y * m.y;
        let yz = self.ss[4] * inv - m.y * m.z;
        let zz = self.ss[5] * inv - m.z * m.z;
        [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]
    }
}

/// Eigen-decomposition of a symmetric 3×3 matrix: eigenvalues ascending and
/// their unit eigenvectors (a right-handed orthonormal basis). `None` when the
/// input is not finite.
pub(crate) fn sym_eigen3(m: [[f32; 3]; 3]) -> Option<([f32; 3], [Vec3; 3])> {
    for row in &m {
        for v in row {
            if !v.is_finite() {
                return None;
            }
        }
    }
    let mut a = m;
    // Columns of v are the eigenvectors.
    let mut v = [[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let scale = a[0][0].abs() + a[1][1].abs() + a[2][2].abs() + 1e-30;
    for _sweep in 0..16 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off <= scale * 1e-9 {
            break;
        }
        for &(p, q) in &[(0usize, 1usize), (0, 2), (1, 2)] {
            let apq = a[p][q];
            if apq.abs() <= scale * 1e-12 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
            let t = {
                let s = if theta >= 0.0 { 1.0 } else { -1.0 };
                s / (theta.abs() + libm::sqrtf(theta * theta + 1.0))
            };
            let c = 1.0 / libm::sqrtf(t * t + 1.0);
            let s = t * c;
            // A' = Jᵀ A J with J the rotation in the (p, q) plane.
            for k in 0..3 {
                let akp = a[k][p];
                let akq = a[k][q];
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let apk = a[p][k];
                let aqk = a[q][k];
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let vkp = row[p];
                let vkq = row[q];
                row[p] = c * vkp - s * vkq;
                row[q] = s * vkp + c * vkq;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    let ev = [a[0][0], a[1][1], a[2][2]];
    // Sort ascending (three elements; stable and deterministic).
    if ev[idx[1]] < ev[idx[0]] {
        idx.swap(0, 1);
    }
    if ev[idx[2]] < ev[idx[1]] {
        idx.swap(1, 2);
    }
    if ev[idx[1]] < ev[idx[0]] {
        idx.swap(0, 1);
    }
    let col = |j: usize| Vec3::new(v[0][j], v[1][j], v[2][j]);
    let e0 = col(idx[0]);
    let e2 = col(idx[2]);
    // Rebuild the middle vector so the basis is exactly right-handed.
    let e1 = e2.cross(&e0);
    let vals = [ev[idx[0]], ev[idx[1]], ev[idx[2]]];
    if !vals.iter().all(|x| x.is_finite()) {
        return None;
    }
    Some((vals, [e0, e1, e2]))
}

/// The unit eigenvector of the smallest eigenvalue of a symmetric positive
/// semi-definite 3×3 matrix, by power iteration on its adjugate: for
/// eigenvalues λ0 ≤ λ1 ≤ λ2, adj(C) = Σ (product of the other two) v vᵀ, so it
/// maps any vector mostly onto v0 and each step shrinks the error by λ0/λ1.
/// Unlike an explicit inverse it stays defined when C is singular (a noise-free
/// plane). Starts from `hint` if given (e.g. the previous estimate) or from the
/// adjugate's largest column. `None` when C has rank ≤ 1 (collinear points) or
/// is not finite.
pub(crate) fn smallest_eigvec3(c: &[[f32; 3]; 3], hint: Option<&Vec3>, steps: u32) -> Option<Vec3> {
    let [[a, b, d], [_, e, f], [_, _, g]] = *c;
    // Adjugate (cofactor matrix) of the symmetric [[a b d] [b e f] [d f g]].
    let a00 = e * g - f * f;
    let a01 = d * f - b * g;
    let a02 = b * f - d * e;
    let a11 = a * g - d * d;
    let a12 = b * d - a * f;
    let a22 = a * e - b * b;
    let mul = |v: &Vec3| {
        Vec3::new(
            a00 * v.x + a01 * v.y + a02 * v.z,
            a01 * v.x + a11 * v.y + a12 * v.z,
            a02 * v.x + a12 * v.y + a22 * v.z,
        )
    };
    let scale = a00.abs() + a11.abs() + a22.abs();
    if !(scale.is_finite()) || !(scale > 0.0) {
        return None;
    }
    let mut v = match hint {
        Some(h) => mul(h),
        None => {
            let c0 = Vec3::new(a00, a01, a02);
            let c1 = Vec3::new(a01, a11, a12);
            let c2 = Vec3::new(a02, a12, a22);
            let (n0, n1, n2) = (c0.norm_squared(), c1.norm_squared(), c2.norm_squared());
            if n0 >= n1 && n0 >= n2 {
                c0
            } else if n1 >= n2 {
                c1
            } else {
                c2
            }
        }
    };
    for _ in 0..=steps {
        let l = v.norm();
        if !(l > scale * 1e-12) {
            return None;
        }
        v /= l;
        v = mul(&v);
    }
    let l = v.norm();
    if !(l > scale * 1e-12) || !l.is_finite() {
        return None;
    }
    Some(v / l)
}

/// Solves the symmetric positive-definite system `A x = b` (A given by its
/// lower triangle, row-major `N×N`) by Cholesky factorisation in place.
/// `None` when A is not numerically positive definite.
pub(crate) fn cholesky_solve<const N: usize>(
    a: &mut [[f32; N]; N],
    b: &mut [f32; N],
) -> Option<[f32; N]> {
    for j in 0..N {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        if !(d > 1e-20) {
            return None;
        }
        let l = libm::sqrtf(d);
        a[j][j] = l;
        let inv = 1.0 / l;
        for i in (j + 1)..N {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s * inv;
        }
    }
    // Forward: L y = b.
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i][k] * b[k];
        }
        b[i] = s / a[i][i];
    }
    // Backward: Lᵀ x = y.
    let mut x = [0.0f32; N];
    for i in (0..N).rev() {
        let mut s = b[i];
        for k in (i + 1)..N {
            s -= a[k][i] * x[k];
        }
        x[i] = s / a[i][i];
    }
    if x.iter().all(|v| v.is_finite()) {
        Some(x)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Mat3;
    use crate::rng::Prng;

    #[test]
    fn jacobi_matches_reconstruction_on_random_matrices() {
        let mut r = Prng::new(5);
        for _ in 0..200 {
            let b = Mat3::from_fn(|_, _| r.uniform(-1.0, 1.0));
            let s = b * b.transpose();
            let m = [
                [s[(0, 0)], s[(0, 1)], s[(0, 2)]],
                [s[(1, 0)], s[(1, 1)], s[(1, 2)]],
                [s[(2, 0)], s[(2, 1)], s[(2, 2)]],
            ];
            let (vals, vecs) = sym_eigen3(m).unwrap();
            assert!(vals[0] <= vals[1] && vals[1] <= vals[2]);
            for k in 0..3 {
                let av = s * vecs[k];
                assert!((av - vecs[k] * vals[k]).norm() < 1e-4 * (1.0 + vals[2]));
                assert!((vecs[k].norm() - 1.0).abs() < 1e-4);
            }
            assert!((vecs[0].cross(&vecs[1]) - vecs[2]).norm() < 1e-4);
        }
    }

    #[test]
    fn jacobi_rejects_nan_and_handles_diagonal() {
        assert!(sym_eigen3([[f32::NAN, 0.0, 0.0], [0.0; 3], [0.0; 3]]).is_none());
        let (vals, vecs) = sym_eigen3([[3.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]]).unwrap();
        assert_eq!(vals, [1.0, 2.0, 3.0]);
        assert!((vecs[0].y.abs() - 1.0).abs() < 1e-6);
        assert!((vecs[2].x.abs() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn adjugate_power_iteration_finds_the_smallest_eigenvector() {
        let mut r = Prng::new(8);
        for _ in 0..200 {
            // A plane-like covariance: two large, one small eigenvalue.
            let q = crate::math::Rot3::from_euler_angles(
                r.uniform(-3.0, 3.0),
                r.uniform(-3.0, 3.0),
                r.uniform(-3.0, 3.0),
            );
            let l = [
                r.uniform(0.0, 0.05),
                r.uniform(0.5, 1.0),
                r.uniform(0.5, 2.0),
            ];
            let m = q.to_rotation_matrix().into_inner();
            let c = m * Mat3::from_diagonal(&Vec3::new(l[0], l[1], l[2])) * m.transpose();
            let arr = [
                [c[(0, 0)], c[(0, 1)], c[(0, 2)]],
                [c[(1, 0)], c[(1, 1)], c[(1, 2)]],
                [c[(2, 0)], c[(2, 1)], c[(2, 2)]],
            ];
            let v = smallest_eigvec3(&arr, None, 2).unwrap();
            let want = m.column(0).into_owned();
            assert!(v.dot(&want).abs() > 0.999, "{v:?} vs {want:?}");
        }
        // Singular (noise-free plane z = 0) still works; rank 1 does not.
        let plane = [[1.0, 0.2, 0.0], [0.2, 0.5, 0.0], [0.0, 0.0, 0.0]];
        let v = smallest_eigvec3(&plane, None, 1).unwrap();
        assert!(v.z.abs() > 0.9999);
        let line = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
        assert!(smallest_eigvec3(&line, None, 1).is_none());
        assert!(smallest_eigvec3(&[[f32::NAN; 3]; 3], None, 1).is_none());
    }

    #[test]
    fn cholesky_solves_and_rejects_indefinite() {
        let mut a = [[4.0f32, 0.0, 0.0], [2.0, 5.0, 0.0], [0.4, 1.0, 3.0]];
        let full = [[4.0f32, 2.0, 0.4], [2.0, 5.0, 1.0], [0.4, 1.0, 3.0]];
        let xs = [1.0f32, -2.0, 0.5];
        let mut b = [0.0f32; 3];
        for i in 0..3 {
            for j in 0..3 {
                b[i] += full[i][j] * xs[j];
            }
        }
        let x = cholesky_solve(&mut a, &mut b).unwrap();
        for i in 0..3 {
            assert!((x[i] - xs[i]).abs() < 1e-5);
        }
        let mut bad = [[1.0f32, 0.0], [2.0, 1.0]];
        assert!(cholesky_solve(&mut bad, &mut [1.0, 1.0]).is_none());
    }
}
