//! An exact solver for the planner's position problems, exploiting their structure: a
//! separable quadratic objective (a diagonal Hessian) and a few dozen inequality constraints,
//! each bounding the difference of two coordinates.
//!
//! It is Goldfarb and Idnani's dual active-set method ("A numerically stable dual method for
//! solving strictly convex quadratic programs", Math. Programming 27, 1983): start at the
//! unconstrained minimum, add the most violated constraint, step until it holds or a
//! multiplier would turn negative, and drop that constraint. It ends in finitely many steps
//! with the exact optimum, or proves the constraints infeasible. On these problems (up to a
//! few dozen variables) it takes microseconds, where a general interior-point solve takes
//! tens; the benchmark compares it with clarabel in the same run, and the tests check that
//! both give the same optimum.

use nalgebra::{DMatrix, DVector};

/// `min Σ hᵢ/2 · xᵢ² + cᵢ xᵢ  s.t.  x_i − x_j ≤ b` for each `(i, j, b)`.
#[derive(Clone, Debug, PartialEq)]
pub struct DiffQp {
    /// The Hessian's diagonal; every entry positive.
    pub h: Vec<f64>,
    pub c: Vec<f64>,
    pub constraints: Vec<(usize, usize, f64)>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ActiveSetError {
    #[error("the constraints cannot all hold")]
    Infeasible,
    #[error("no convergence within the iteration limit")]
    IterationLimit,
    #[error("rounding left a constraint violated")]
    Numerical,
}

/// A constraint counts as violated beyond this (m).
const FEASIBILITY_TOLERANCE: f64 = 1e-10;

impl DiffQp {
    /// `aₖᵀx` for constraint `k`.
    fn value(&self, k: usize, x: &[f64]) -> f64 {
        let (i, j, _) = self.constraints[k];
        x[i] - x[j]
    }

    /// The exact optimum.
    pub fn solve(&self) -> Result<Vec<f64>, ActiveSetError> {
        let n = self.h.len();
        let hinv: Vec<f64> = self.h.iter().map(|h| 1.0 / h).collect();
        let mut x: Vec<f64> = (0..n).map(|i| -self.c[i] * hinv[i]).collect();
        // Active constraints and their multipliers (for a_kᵀx ≤ b_k, λ ≥ 0).
        let mut active: Vec<usize> = Vec::new();
        let mut lambda: Vec<f64> = Vec::new();
        let max_iterations = 10 * (self.constraints.len() + n) + 20;
        let normal = |k: usize| {
            let (i, j, _) = self.constraints[k];
            (i, j)
        };
        for _ in 0..max_iterations {
            // The most violated constraint.
            let mut p = None;
            let mut worst = FEASIBILITY_TOLERANCE;
            for k in 0..self.constraints.len() {
                let s = self.value(k, &x) - self.constraints[k].2;
                if s > worst && !active.contains(&k) {
                    worst = s;
                    p = Some(k);
                }
            }
            let Some(p) = p else {
                // Active constraints hold with equality by construction; check them all anyway,
                // so that rounding can never pass off an infeasible point as the optimum.
                let holds = (0..self.constraints.len())
                    .all(|k| self.value(k, &x) - self.constraints[k].2 <= 1e3 * FEASIBILITY_TOLERANCE);
                return if holds { Ok(x) } else { Err(ActiveSetError::Numerical) };
            };
            let mut lambda_p = 0.0;
            // Step until constraint p holds, dropping blocking constraints on the way.
            loop {
                let q = active.len();
                let (pi, pj) = normal(p);
                // r = (Nᵀ H⁻¹ N)⁻¹ Nᵀ H⁻¹ a_p ; z = H⁻¹ (a_p − N r): the primal direction that
                // raises a_pᵀx while keeping the active constraints' values.
                let r: DVector<f64> = if q == 0 {
                    DVector::zeros(0)
                } else {
                    let mut m = DMatrix::zeros(q, q);
                    let mut rhs = DVector::zeros(q);
                    for (u, &ku) in active.iter().enumerate() {
                        let (ui, uj) = normal(ku);
                        rhs[u] = dot_hinv(&hinv, (ui, uj), (pi, pj));
                        for (v, &kv) in active.iter().enumerate() {
                            m[(u, v)] = dot_hinv(&hinv, (ui, uj), normal(kv));
                        }
                    }
                    match m.lu().solve(&rhs) {
                        Some(r) => r,
                        None => return Err(ActiveSetError::IterationLimit),
                    }
                };
                let mut z = vec![0.0; n];
                z[pi] += hinv[pi];
                z[pj] -= hinv[pj];
                for (u, &ku) in active.iter().enumerate() {
                    let (ui, uj) = normal(ku);
                    z[ui] -= hinv[ui] * r[u];
                    z[uj] += hinv[uj] * r[u];
                }
                let az = z[pi] - z[pj];
                let dependent = az.abs() <= 1e-9 * (hinv[pi] + hinv[pj]);
                // The largest dual step before an active multiplier reaches zero.
                let mut t_dual = f64::INFINITY;
                let mut blocking = None;
                for u in 0..q {
                    if r[u] > 1e-12 {
                        let t = lambda[u] / r[u];
                        if t < t_dual {
                            t_dual = t;
                            blocking = Some(u);
                        }
                    }
                }
                let violation = self.value(p, &x) - self.constraints[p].2;
                let t_primal = if dependent { f64::INFINITY } else { violation / az };
                if t_primal.is_infinite() && t_dual.is_infinite() {
                    return Err(ActiveSetError::Infeasible);
                }
                let t = t_primal.min(t_dual);
                if !dependent {
                    for (xi, zi) in x.iter_mut().zip(&z) {
                        *xi -= t * zi;
                    }
                }
                for u in 0..q {
                    lambda[u] -= t * r[u];
                }
                lambda_p += t;
                if t_primal <= t_dual {
                    active.push(p);
                    lambda.push(lambda_p);
                    break;
                }
                if let Some(u) = blocking {
                    active.remove(u);
                    lambda.remove(u);
                }
            }
        }
        Err(ActiveSetError::IterationLimit)
    }
}

/// `aᵀ H⁻¹ b` for difference normals a = e_ai − e_aj, b = e_bi − e_bj.
fn dot_hinv(hinv: &[f64], (ai, aj): (usize, usize), (bi, bj): (usize, usize)) -> f64 {
    let coef = |k: usize| -> f64 {
        let mut v = 0.0;
        if k == bi {
            v += 1.0;
        }
        if k == bj {
            v -= 1.0;
        }
        v
    };
    hinv[ai] * coef(ai) - hinv[aj] * coef(aj)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convex::{Program, Row};

    fn with_clarabel(qp: &DiffQp) -> Option<Vec<f64>> {
        let mut prog = Program::new(qp.h.len());
        prog.p_diag = qp.h.clone();
        prog.q = qp.c.clone();
        for &(i, j, b) in &qp.constraints {
            prog.inequalities.push(Row::new(&[(i, 1.0), (j, -1.0)], b));
        }
        prog.solve().ok()
    }

    #[test]
    fn matches_the_clarabel_optimum_on_a_chain() {
        // Pull 0 to 0 and 1 to 1 and 2 to −1 with x1 − x0 ≤ 0.2, x1 − x2 ≤ 0.1, x0 − x1 ≤ 0.05.
        let qp = DiffQp {
            h: vec![2.0, 2.0, 2e-4],
            c: vec![0.0, -2.0, 2e-4],
            constraints: vec![(1, 0, 0.2), (1, 2, 0.1), (0, 1, 0.05)],
        };
        let ours = qp.solve().unwrap();
        let theirs = with_clarabel(&qp).unwrap();
        for (a, b) in ours.iter().zip(&theirs) {
            assert!((a - b).abs() < 1e-6, "{ours:?} vs {theirs:?}");
        }
    }

    #[test]
    fn proves_a_negative_cycle_infeasible() {
        let qp = DiffQp { h: vec![1.0; 2], c: vec![0.0; 2], constraints: vec![(0, 1, -0.1), (1, 0, -0.1)] };
        assert_eq!(qp.solve(), Err(ActiveSetError::Infeasible));
    }
}
