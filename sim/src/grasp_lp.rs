//! A small dense linear-programming solver for the grasp judge.
//!
//! The textbook two-phase simplex method on a tableau (Dantzig; the phase-one
//! auxiliary problem with one artificial variable per row), with Bland's
//! smallest-index rule so it cannot cycle. The judge's problems are tiny — a few
//! dozen rows and at most a few hundred columns (eight friction-cone edges per
//! contact) — so a dense tableau in `f64` is the simplest correct tool.
//!
//! Problem form: minimise `cᵀx` subject to `A_eq x = b_eq`, `A_le x ≤ b_le`,
//! `x ≥ 0`.
// Parallel per-link arrays are indexed together; index loops read clearer.
#![allow(clippy::needless_range_loop)]

/// Outcome of [`solve`].
#[derive(Clone, Debug, PartialEq)]
pub enum LpResult {
    /// An optimal solution and its objective value.
    Optimal {
        /// The optimal point.
        x: Vec<f64>,
        /// `cᵀx` at the optimum.
        objective: f64,
    },
    /// No point satisfies the constraints.
    Infeasible,
    /// The objective decreases without bound.
    Unbounded,
}

const EPS: f64 = 1e-9;

/// Solves the LP described in the module doc. `a_eq` and `a_le` are row-major,
/// each row of length `c.len()`.
pub fn solve(
    c: &[f64],
    a_eq: &[Vec<f64>],
    b_eq: &[f64],
    a_le: &[Vec<f64>],
    b_le: &[f64],
) -> LpResult {
    let n = c.len();
    let m_eq = a_eq.len().min(b_eq.len());
    let m_le = a_le.len().min(b_le.len());
    let m = m_eq + m_le;
    // Columns: n originals, m_le slacks, m artificials, then the right-hand side.
    let cols = n + m_le + m + 1;
    let rhs = cols - 1;
    let mut t = vec![vec![0.0f64; cols]; m];
    for i in 0..m {
        let (row, b) = if i < m_eq {
            (&a_eq[i], b_eq[i])
        } else {
            (&a_le[i - m_eq], b_le[i - m_eq])
        };
        for j in 0..n {
            t[i][j] = row.get(j).copied().unwrap_or(0.0);
        }
        if i >= m_eq {
            t[i][n + (i - m_eq)] = 1.0;
        }
        t[i][rhs] = b;
        if b < 0.0 {
            for v in t[i].iter_mut() {
                *v = -*v;
            }
        }
        t[i][n + m_le + i] = 1.0;
    }
    let mut basis: Vec<usize> = (0..m).map(|i| n + m_le + i).collect();
    // Phase one: minimise the sum of artificials.
    let mut cost1 = vec![0.0; cols - 1];
    for v in cost1.iter_mut().skip(n + m_le) {
        *v = 1.0;
    }
    if !run(&mut t, &mut basis, &cost1, n + m_le + m) {
        return LpResult::Unbounded; // cannot happen in phase one; kept total
    }
    let infeas: f64 = basis
        .iter()
        .enumerate()
        .filter(|&(_, &b)| b >= n + m_le)
        .map(|(i, _)| t[i][rhs])
        .sum();
    let scale = 1.0
        + b_eq
            .iter()
            .chain(b_le.iter())
            .fold(0.0f64, |a, b| a.max(b.abs()));
    if infeas > 1e-7 * scale {
        return LpResult::Infeasible;
    }
    // Drive remaining (zero-level) artificials out of the basis.
    for i in 0..m {
        if basis[i] >= n + m_le {
            if let Some(j) = (0..n + m_le).find(|&j| t[i][j].abs() > 1e-7) {
                pivot(&mut t, &mut basis, i, j);
            }
        }
    }
    // Phase two on the original objective, artificials barred from entering.
    let mut cost2 = vec![0.0; cols - 1];
    cost2[..n].copy_from_slice(c);
    if !run(&mut t, &mut basis, &cost2, n + m_le) {
        return LpResult::Unbounded;
    }
    let mut x = vec![0.0; n];
    for (i, &b) in basis.iter().enumerate() {
        if b < n {
            x[b] = t[i][rhs];
        }
    }
    let objective = x.iter().zip(c).map(|(a, b)| a * b).sum();
    LpResult::Optimal { x, objective }
}

/// Simplex iterations minimising `cost` with entering columns `< allowed`.
/// Returns false when unbounded.
fn run(t: &mut [Vec<f64>], basis: &mut [usize], cost: &[f64], allowed: usize) -> bool {
    let m = t.len();
    let rhs = cost.len();
    for _ in 0..50_000 {
        // Reduced costs r_j = c_j − c_Bᵀ B⁻¹ A_j (the tableau holds B⁻¹A).
        let mut enter = None;
        for j in 0..allowed {
            if basis.contains(&j) {
                continue;
            }
            let mut r = cost[j];
            for i in 0..m {
                r -= cost[basis[i]] * t[i][j];
            }
            if r < -EPS {
                enter = Some(j);
                break; // Bland: smallest index
            }
        }
        let Some(j) = enter else {
            return true;
        };
        let mut leave: Option<(usize, f64)> = None;
        for i in 0..m {
            if t[i][j] > EPS {
                let ratio = t[i][rhs] / t[i][j];
                match leave {
                    None => leave = Some((i, ratio)),
                    Some((li, lr)) => {
                        if ratio < lr - EPS || (ratio <= lr + EPS && basis[i] < basis[li]) {
                            leave = Some((i, ratio));
                        }
                    }
                }
            }
        }
        let Some((i, _)) = leave else {
            return false;
        };
        pivot(t, basis, i, j);
    }
    true
}

fn pivot(t: &mut [Vec<f64>], basis: &mut [usize], r: usize, c: usize) {
    let p = t[r][c];
    for v in t[r].iter_mut() {
        *v /= p;
    }
    let row = t[r].clone();
    for (i, ti) in t.iter_mut().enumerate() {
        if i != r {
            let f = ti[c];
            if f != 0.0 {
                for (v, rv) in ti.iter_mut().zip(row.iter()) {
                    *v -= f * rv;
                }
            }
        }
    }
    basis[r] = c;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn optimal(r: &LpResult) -> (Vec<f64>, f64) {
        match r {
            LpResult::Optimal { x, objective } => (x.clone(), *objective),
            other => panic!("not optimal: {other:?}"),
        }
    }

    #[test]
    fn textbook_problem() {
        // max 3x + 5y s.t. x ≤ 4, 2y ≤ 12, 3x + 2y ≤ 18 → (2, 6), 36.
        let r = solve(
            &[-3.0, -5.0],
            &[],
            &[],
            &[vec![1.0, 0.0], vec![0.0, 2.0], vec![3.0, 2.0]],
            &[4.0, 12.0, 18.0],
        );
        let (x, obj) = optimal(&r);
        assert!((x[0] - 2.0).abs() < 1e-9 && (x[1] - 6.0).abs() < 1e-9);
        assert!((obj + 36.0).abs() < 1e-9);
    }

    #[test]
    fn equalities_infeasible_and_unbounded() {
        // min x + y s.t. x + 2y = 4, x − y = 1 → (2, 1).
        let (x, obj) = optimal(&solve(
            &[1.0, 1.0],
            &[vec![1.0, 2.0], vec![1.0, -1.0]],
            &[4.0, 1.0],
            &[],
            &[],
        ));
        assert!((x[0] - 2.0).abs() < 1e-9 && (x[1] - 1.0).abs() < 1e-9 && (obj - 3.0).abs() < 1e-9);
        // x + y = −1 with x, y ≥ 0 is infeasible.
        assert_eq!(
            solve(&[1.0, 1.0], &[vec![1.0, 1.0]], &[-1.0], &[], &[]),
            LpResult::Infeasible
        );
        // min −x s.t. x − y ≤ 1 is unbounded (y grows with x).
        assert_eq!(
            solve(&[-1.0, 0.0], &[], &[], &[vec![1.0, -1.0]], &[1.0]),
            LpResult::Unbounded
        );
        // Negative right-hand side of an inequality: −x ≤ −2 means x ≥ 2.
        let (x, _) = optimal(&solve(&[1.0], &[], &[], &[vec![-1.0]], &[-2.0]));
        assert!((x[0] - 2.0).abs() < 1e-9);
    }
}
