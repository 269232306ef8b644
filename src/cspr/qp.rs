//! Interim QP layer: `min ½ xᵀ H x + gᵀ x  s.t.  l <= A x <= u`, dense data, solved by Clarabel.
//!
//! The crate's QP layer (`numeric::qp`: a warm-started dense active-set solver and Clarabel behind
//! one API) replaces this file when it lands; the controller only calls [`solve`] with a
//! [`QpProblem`], the same problem statement, so the switch is one `use` line.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use nalgebra::{DMatrix, DVector};

/// A dense convex QP with two-sided linear constraints.
#[derive(Debug, Clone)]
pub struct QpProblem {
    /// Hessian `H` (symmetric positive semidefinite).
    pub h: DMatrix<f64>,
    /// Linear term `g`.
    pub g: DVector<f64>,
    /// Constraint matrix `A`.
    pub a: DMatrix<f64>,
    /// Lower bounds `l` (may be `-inf`).
    pub lower: DVector<f64>,
    /// Upper bounds `u` (may be `+inf`).
    pub upper: DVector<f64>,
}

/// Outcome of one solve.
#[derive(Debug, Clone)]
pub struct QpSolution {
    /// The minimiser (best iterate when not solved).
    pub x: DVector<f64>,
    /// Whether the solver reports an optimal (or almost optimal) solution.
    pub solved: bool,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Solve with Clarabel. Constraint rows become `[A; -A] x + s = [u; -l]`, `s >= 0`, infinite
/// bounds dropped.
pub fn solve(qp: &QpProblem) -> QpSolution {
    let n = qp.g.len();
    let mut p = DMatrix::<f64>::zeros(n, n);
    for c in 0..n {
        for r in 0..=c {
            p[(r, c)] = 0.5 * (qp.h[(r, c)] + qp.h[(c, r)]);
        }
    }
    let mut rows: Vec<(Vec<f64>, f64)> = Vec::with_capacity(2 * qp.a.nrows());
    for i in 0..qp.a.nrows() {
        let row: Vec<f64> = qp.a.row(i).iter().copied().collect();
        if qp.upper[i].is_finite() {
            rows.push((row.clone(), qp.upper[i]));
        }
        if qp.lower[i].is_finite() {
            rows.push((row.iter().map(|v| -v).collect(), -qp.lower[i]));
        }
    }
    let m = rows.len();
    let mut a = DMatrix::<f64>::zeros(m, n);
    let mut b = vec![0.0; m];
    for (i, (row, rhs)) in rows.into_iter().enumerate() {
        for (j, v) in row.into_iter().enumerate() {
            a[(i, j)] = v;
        }
        b[i] = rhs;
    }
    let pc = csc_upper(&p);
    let ac = csc(&a);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .unwrap_or_default();
    let q: Vec<f64> = qp.g.iter().copied().collect();
    let cones = [NonnegativeConeT(m)];
    let fail = QpSolution {
        x: DVector::zeros(n),
        solved: false,
        iterations: 0,
    };
    let Ok(mut solver) = DefaultSolver::new(&pc, &q, &ac, &b, &cones, settings) else {
        return fail;
    };
    solver.solve();
    let status = solver.solution.status;
    QpSolution {
        x: DVector::from_column_slice(&solver.solution.x),
        solved: matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved),
        iterations: solver.solution.iterations,
    }
}

fn csc(a: &DMatrix<f64>) -> CscMatrix<f64> {
    let (m, n) = a.shape();
    let mut colptr = vec![0usize; n + 1];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for c in 0..n {
        for r in 0..m {
            let v = a[(r, c)];
            if v != 0.0 {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr[c + 1] = rowval.len();
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

fn csc_upper(p: &DMatrix<f64>) -> CscMatrix<f64> {
    let n = p.nrows();
    let mut colptr = vec![0usize; n + 1];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for c in 0..n {
        for r in 0..=c {
            let v = p[(r, c)];
            if v != 0.0 {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr[c + 1] = rowval.len();
    }
    CscMatrix::new(n, n, colptr, rowval, nzval)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_constrained_quadratic_hits_its_bound() {
        // min (x0 - 2)² + (x1 + 1)², 0 <= x0 <= 1, x0 + x1 >= 0.5.
        let qp = QpProblem {
            h: DMatrix::from_diagonal(&DVector::from_vec(vec![2.0, 2.0])),
            g: DVector::from_vec(vec![-4.0, 2.0]),
            a: DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 1.0, 1.0]),
            lower: DVector::from_vec(vec![0.0, 0.5]),
            upper: DVector::from_vec(vec![1.0, f64::INFINITY]),
        };
        let s = solve(&qp);
        assert!(s.solved);
        assert!(
            (s.x[0] - 1.0).abs() < 1e-7 && (s.x[1] + 0.5).abs() < 1e-7,
            "{}",
            s.x
        );
    }
}
