//! Whether a small system of linear equations has a nonnegative solution, `A λ = b, λ ≥ 0`:
//! phase one of the simplex method, on a dense tableau.
//!
//! The exact static check ([`crate::stability`]) asks this of the contact forces of every
//! structure that vertical pushes alone cannot hold. An interior-point solver answers it too
//! (clarabel, through [`crate::convex`], did), but for the few dozen equations of a structure
//! of a handful of bodies most of its time goes to setting up and factoring its system a
//! dozen times over; a tableau of that size takes a few dozen pivots.
//!
//! The method: one artificial unknown per equation makes a first basis, and pivoting
//! minimises their sum. The system has a nonnegative solution exactly when that sum can reach
//! zero. An artificial unknown that leaves the basis is dropped (it need never come back), so
//! the tableau holds only the system's own columns. The entering column is the one of most
//! negative reduced cost, and after a run of pivots that do not lower the sum, the first of
//! negative reduced cost (Bland's rule, which cannot cycle); of the rows that tie in the
//! ratio test, the one whose basic unknown has the lowest index leaves.

/// A pivot smaller than this is none (the tableau's coefficients are forces' directions and
/// lever arms, of order 0.01 to 1).
const PIVOT_TOL: f64 = 1e-9;
/// A column whose reduced cost is above this cannot lower the sum.
const REDUCED_COST_TOL: f64 = 1e-10;
/// The system counts as solved when the artificial unknowns' sum is at most this, relative
/// to `1 + Σ|b|`: for the static check, forces within a hundred-millionth of a newton of
/// balance (a centre of mass some tens of nanometres past its support), as the
/// interior-point solver's own tolerances did.
const FEASIBILITY_TOL: f64 = 1e-8;

/// `rows` linear equations in `cols` unknowns, each unknown nonnegative.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Equations {
    cols: usize,
    /// Row-major coefficients, `cols` per row.
    a: Vec<f64>,
    b: Vec<f64>,
}

impl Equations {
    /// No equations yet, in `cols` unknowns.
    pub fn new(cols: usize) -> Equations {
        Equations { cols, a: Vec::new(), b: Vec::new() }
    }

    /// Adds the equation `Σ coefficient · λ[column] = rhs`; terms of one column add up.
    pub fn push(&mut self, terms: impl IntoIterator<Item = (usize, f64)>, rhs: f64) {
        let start = self.a.len();
        self.a.resize(start + self.cols, 0.0);
        for (column, coefficient) in terms {
            self.a[start + column] += coefficient;
        }
        self.b.push(rhs);
    }

    /// Whether some `λ ≥ 0` satisfies every equation (to within [`FEASIBILITY_TOL`]).
    pub fn solvable(&self) -> bool {
        let (m, n) = (self.b.len(), self.cols);
        if m == 0 {
            return true;
        }
        // Row i of the tableau: the equation (signed so that its right-hand side is not
        // negative) in the unknowns, then the right-hand side. Row m: the reduced costs of
        // the artificial unknowns' sum, then minus the sum.
        let w = n + 1;
        let mut t = vec![0.0; (m + 1) * w];
        for i in 0..m {
            let sign = if self.b[i] < 0.0 { -1.0 } else { 1.0 };
            for j in 0..n {
                t[i * w + j] = sign * self.a[i * n + j];
            }
            t[i * w + n] = sign * self.b[i];
        }
        for j in 0..w {
            t[m * w + j] = -(0..m).map(|i| t[i * w + j]).sum::<f64>();
        }
        let scale = 1.0 + self.b.iter().map(|b| b.abs()).sum::<f64>();
        // The unknown basic in each row: `None` while its artificial one is.
        let mut basis: Vec<Option<usize>> = vec![None; m];
        let mut stalled = 0;
        let max_pivots = 50 * (m + n);
        for _ in 0..max_pivots {
            let costs = &t[m * w..m * w + n];
            let bland = stalled > m;
            let mut entering = None;
            let mut lowest = -REDUCED_COST_TOL;
            for (j, &cost) in costs.iter().enumerate() {
                if cost < lowest {
                    entering = Some(j);
                    if bland {
                        break;
                    }
                    lowest = cost;
                }
            }
            let Some(j) = entering else { break };
            let mut leaving: Option<(usize, f64)> = None;
            for i in 0..m {
                let p = t[i * w + j];
                if p <= PIVOT_TOL {
                    continue;
                }
                let ratio = t[i * w + n] / p;
                // Artificial unknowns (`None`) rank below every real one, so they leave first.
                let better = match leaving {
                    None => true,
                    Some((l, best)) => ratio < best || (ratio == best && basis[i] < basis[l]),
                };
                if better {
                    leaving = Some((i, ratio));
                }
            }
            // No row limits the column: impossible while the sum is bounded below by zero,
            // but a tableau worn by rounding is trusted no further.
            let Some((r, _)) = leaving else { break };
            let before = -t[m * w + n];
            pivot(&mut t, w, r, j);
            basis[r] = Some(j);
            let after = -t[m * w + n];
            stalled = if after < before - f64::EPSILON * scale { 0 } else { stalled + 1 };
            if after <= FEASIBILITY_TOL * scale * 1e-3 {
                break;
            }
        }
        -t[m * w + n] <= FEASIBILITY_TOL * scale
    }
}

/// Pivots the tableau `t`, `w` columns wide, on row `r`, column `j`.
fn pivot(t: &mut [f64], w: usize, r: usize, j: usize) {
    let p = t[r * w + j];
    for x in &mut t[r * w..(r + 1) * w] {
        *x /= p;
    }
    let (before, rest) = t.split_at_mut(r * w);
    let (row, after) = rest.split_at_mut(w);
    for other in before.chunks_exact_mut(w).chain(after.chunks_exact_mut(w)) {
        let f = other[j];
        if f == 0.0 {
            continue;
        }
        for (x, &y) in other.iter_mut().zip(row.iter()) {
            *x -= f * y;
        }
        other[j] = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn system(rows: &[(&[f64], f64)]) -> Equations {
        let mut e = Equations::new(rows[0].0.len());
        for (a, b) in rows {
            e.push(a.iter().copied().enumerate(), *b);
        }
        e
    }

    #[test]
    fn a_system_with_a_nonnegative_solution_is_solvable_and_one_without_is_not() {
        // x + y = 1, x − y = 0.2: x = 0.6, y = 0.4.
        assert!(system(&[(&[1.0, 1.0], 1.0), (&[1.0, -1.0], 0.2)]).solvable());
        // x + y = 1, x − y = 2: x = 1.5, y = −0.5.
        assert!(!system(&[(&[1.0, 1.0], 1.0), (&[1.0, -1.0], 2.0)]).solvable());
        // x − y = −3 (a negative right-hand side): y = x + 3.
        assert!(system(&[(&[1.0, -1.0], -3.0)]).solvable());
        // x + y = −1: no.
        assert!(!system(&[(&[1.0, 1.0], -1.0)]).solvable());
        // The same equation twice, and a zero row: redundant, still solvable.
        assert!(system(&[(&[1.0, 2.0, 0.0], 4.0), (&[1.0, 2.0, 0.0], 4.0), (&[0.0, 0.0, 0.0], 0.0)]).solvable());
        // x = 1 and x = 1 + 1e-3: inconsistent.
        assert!(!system(&[(&[1.0], 1.0), (&[1.0], 1.001)]).solvable());
    }

    /// A weight on a plank on two supports: solvable exactly when the weight lies between
    /// them, however degenerate the tableau (four supports, two of them at one place).
    #[test]
    fn a_plank_stands_exactly_when_its_load_lies_between_its_supports() {
        for (at, stands) in [(0.5, true), (0.0, true), (1.0, true), (1.0 + 1e-6, false), (-0.2, false)] {
            // Forces f0..f3 at 0, 0, 1, 1: Σf = 1, Σ f·x = at.
            let e = system(&[(&[1.0, 1.0, 1.0, 1.0], 1.0), (&[0.0, 0.0, 1.0, 1.0], at)]);
            assert_eq!(e.solvable(), stands, "load at {at}");
        }
    }
}
