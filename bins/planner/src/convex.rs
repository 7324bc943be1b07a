//! The one gateway to clarabel: a small sparse QP (or LP) in the form the planner writes,
//! `min ½ xᵀ diag(p) x + qᵀx  s.t.  E x = f,  G x ≤ h`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// A sparse row: (column, coefficient) pairs and the right-hand side.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Row {
    pub terms: Vec<(usize, f64)>,
    pub rhs: f64,
}

impl Row {
    pub fn new(terms: &[(usize, f64)], rhs: f64) -> Row {
        Row { terms: terms.to_vec(), rhs }
    }
}

#[derive(Clone, Debug, Default)]
pub struct Program {
    pub n: usize,
    /// The diagonal of the quadratic term (empty or zeros: an LP).
    pub p_diag: Vec<f64>,
    pub q: Vec<f64>,
    pub equalities: Vec<Row>,
    pub inequalities: Vec<Row>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SolveError {
    #[error("the constraints cannot all hold")]
    Infeasible,
    #[error("the solver did not converge ({0})")]
    Numerical(&'static str),
}

impl Program {
    pub fn new(n: usize) -> Program {
        Program { n, p_diag: vec![0.0; n], q: vec![0.0; n], ..Program::default() }
    }

    /// Solves the program; the answer is the optimum `x`.
    pub fn solve(&self) -> Result<Vec<f64>, SolveError> {
        let n = self.n;
        let mut pi = Vec::new();
        let mut pv = Vec::new();
        for (j, &v) in self.p_diag.iter().enumerate() {
            if v != 0.0 {
                pi.push(j);
                pv.push(v);
            }
        }
        let p = CscMatrix::new_from_triplets(n, n, pi.clone(), pi, pv);
        let m = self.equalities.len() + self.inequalities.len();
        let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
        let mut b = Vec::with_capacity(m);
        for (r, row) in self.equalities.iter().chain(&self.inequalities).enumerate() {
            for &(j, v) in &row.terms {
                ai.push(r);
                aj.push(j);
                av.push(v);
            }
            b.push(row.rhs);
        }
        let a = CscMatrix::new_from_triplets(m, n, ai, aj, av);
        let mut cones: Vec<SupportedConeT<f64>> = Vec::with_capacity(2);
        if !self.equalities.is_empty() {
            cones.push(SupportedConeT::ZeroConeT(self.equalities.len()));
        }
        if !self.inequalities.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(self.inequalities.len()));
        }
        let settings =
            DefaultSettings::<f64> { verbose: false, max_iter: 100, presolve_enable: false, ..Default::default() };
        let mut solver = DefaultSolver::new(&p, &self.q, &a, &b, &cones, settings)
            .map_err(|_| SolveError::Numerical("the problem data was refused"))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(solver.solution.x.clone()),
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Err(SolveError::Infeasible),
            SolverStatus::MaxIterations => Err(SolveError::Numerical("iteration limit")),
            _ => Err(SolveError::Numerical("numerical trouble")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_box_constrained_qp_and_reports_infeasibility() {
        // min (x-1)² + (y-2)²  s.t. x + y ≤ 1  →  x = 0, y = 1.
        let mut prog = Program::new(2);
        prog.p_diag = vec![2.0, 2.0];
        prog.q = vec![-2.0, -4.0];
        prog.inequalities.push(Row::new(&[(0, 1.0), (1, 1.0)], 1.0));
        let x = prog.solve().unwrap();
        assert!((x[0] - 0.0).abs() < 1e-6 && (x[1] - 1.0).abs() < 1e-6, "{x:?}");
        prog.inequalities.push(Row::new(&[(0, -1.0)], -5.0));
        prog.inequalities.push(Row::new(&[(1, -1.0)], -5.0));
        assert_eq!(prog.solve(), Err(SolveError::Infeasible));
    }
}
