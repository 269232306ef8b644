//! Small dense convex quadratic programs, the problem every MPC step solves:
//!
//! ```text
//! minimise  ½ xᵀ H x + gᵀ x      subject to   l ≤ A x ≤ u
//! ```
//!
//! with `H` (`n x n`) symmetric positive definite, `A` (`m x n`), and per-row bounds that may be
//! `±∞` (a one-sided row) or equal (an equality row).
//!
//! # Public API
//!
//! - [`QpProblem`]: the data `H, g, A, l, u` in dense `nalgebra` storage;
//!   [`QpProblem::new`] allocates an unconstrained problem of a given size to fill in place,
//!   `QpProblem::validate` checks shapes, finiteness and `l ≤ u`,
//!   [`QpProblem::kkt_residual`] measures how far a primal-dual pair is from optimal.
//! - `QpSolution`: primal `x`, multipliers `y` (one per row, `y_i > 0` when the upper bound is
//!   active, `y_i < 0` when the lower one is, so that `H x + g + Aᵀ y = 0`), the active set
//!   ([`Active`]: row and [`Side`]), iterations, KKT residual and objective.
//! - `ActiveSetSolver`: the Goldfarb–Idnani dual active-set method for these small dense QPs,
//!   warm-startable from the previous step's active set (`ActiveSetSolver::solve` takes it as a
//!   slice of [`Active`]); every buffer is allocated once, so a control step does not allocate.
//! - `ClarabelQp`: the same problem solved by the interior-point solver Clarabel; the solver
//!   object is kept and its data updated in place while the problem's structure (sizes and which
//!   bounds are finite) stays the same.
//! - `QpSolver`: either of the two behind one `solve` call; [`QpMethod`] names them.
//! - [`QpError`]: bad data (`Shape`, `NotFinite`, `NotConvex`), `Infeasible` (with the row and
//!   side that could not be satisfied when the active-set method finds it), `MaxIterations`,
//!   `Numerical` (Clarabel gave up).
//!
//! # The active-set method
//!
//! Goldfarb and Idnani (1983), with the primal step `z` and the dual step `r` of a new constraint
//! `p` computed from the Cholesky factor `H = L Lᵀ` and the active normals `V = L⁻¹ N`:
//! `r = (Vᵀ V)⁻¹ Vᵀ v_p`, `z = L⁻ᵀ (v_p − V r)`. Starting from the unconstrained minimum (or from
//! the equality-constrained minimum on the warm-start set, with negative multipliers dropped, which
//! is dual feasible), the method adds the most violated constraint, taking partial steps that drop
//! constraints whose multipliers reach zero, until no constraint is violated. A violated constraint
//! whose normal is a combination of active ones with no multiplier to reduce proves the problem
//! infeasible. Sizes here are tens of variables, so the small Gram system `Vᵀ V` is refactorised
//! at each step instead of updating a QR factorisation.

// Dense numerical kernels index several arrays with one loop variable.
#![allow(clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

/// Which side of a row's bounds is active.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// `a_iᵀ x = l_i`.
    Lower,
    /// `a_iᵀ x = u_i`.
    Upper,
}

/// One active bound: a row of `A` and the side held.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Active {
    /// Row of `A`.
    pub row: usize,
    /// Side of the bound.
    pub side: Side,
}

/// Why a QP has no solution, or was not solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QpError {
    /// A matrix or vector has the wrong size.
    #[error("{name} must have {expected} {what}, has {got}")]
    Shape {
        /// Which datum.
        name: &'static str,
        /// Rows or entries.
        what: &'static str,
        /// Expected count.
        expected: usize,
        /// Actual count.
        got: usize,
    },
    /// A datum is NaN or infinite (bounds may be infinite, not NaN).
    #[error("{name} has a non-finite entry at index {index}")]
    NotFinite {
        /// Which datum.
        name: &'static str,
        /// Flat (column-major for matrices) index.
        index: usize,
    },
    /// `H` is not symmetric positive definite.
    #[error("the Hessian is not positive definite")]
    NotConvex,
    /// No `x` satisfies the constraints. `constraint` names the row and side that could not be
    /// added (the active-set method knows it; Clarabel does not).
    #[error("the constraints are infeasible{}", match .constraint {
        Some(c) => format!(" (row {} {:?} bound)", c.row, c.side),
        None => String::new(),
    })]
    Infeasible {
        /// The constraint that could not be satisfied, when known.
        constraint: Option<Active>,
    },
    /// The iteration limit was reached.
    #[error("no solution after {iterations} iterations")]
    MaxIterations {
        /// Iterations done.
        iterations: usize,
    },
    /// The interior-point solver stopped on a numerical problem.
    #[error("the QP solver failed: {status}")]
    Numerical {
        /// Its status.
        status: String,
    },
}

/// The data of `min ½ xᵀ H x + gᵀ x  s.t.  l ≤ A x ≤ u`.
#[derive(Debug, Clone, PartialEq)]
pub struct QpProblem {
    /// Hessian (`n x n`, symmetric positive definite; only its symmetric part is used).
    pub h: DMatrix<f64>,
    /// Linear term (`n`).
    pub g: DVector<f64>,
    /// Constraint matrix (`m x n`).
    pub a: DMatrix<f64>,
    /// Lower bounds (`m`, `-∞` allowed).
    pub l: DVector<f64>,
    /// Upper bounds (`m`, `+∞` allowed).
    pub u: DVector<f64>,
}

impl QpProblem {
    /// An `n`-variable problem with `m` rows, all zero and unbounded, to be filled in place.
    pub fn new(n: usize, m: usize) -> Self {
        QpProblem {
            h: DMatrix::identity(n, n),
            g: DVector::zeros(n),
            a: DMatrix::zeros(m, n),
            l: DVector::from_element(m, f64::NEG_INFINITY),
            u: DVector::from_element(m, f64::INFINITY),
        }
    }

    /// Number of variables `n`.
    pub fn variables(&self) -> usize {
        self.g.len()
    }

    /// Number of constraint rows `m`.
    pub fn rows(&self) -> usize {
        self.a.nrows()
    }

    /// Check sizes and finiteness, and that `l ≤ u` (an inverted row is [`QpError::Infeasible`]).
    pub(crate) fn validate(&self) -> Result<(), QpError> {
        let n = self.g.len();
        let m = self.a.nrows();
        let shape = |name, what, expected, got| {
            if expected == got {
                Ok(())
            } else {
                Err(QpError::Shape {
                    name,
                    what,
                    expected,
                    got,
                })
            }
        };
        shape("h", "rows", n, self.h.nrows())?;
        shape("h", "columns", n, self.h.ncols())?;
        shape("a", "columns", n, self.a.ncols())?;
        shape("l", "entries", m, self.l.len())?;
        shape("u", "entries", m, self.u.len())?;
        for (name, data) in [
            ("h", self.h.as_slice()),
            ("g", self.g.as_slice()),
            ("a", self.a.as_slice()),
        ] {
            if let Some(index) = data.iter().position(|v| !v.is_finite()) {
                return Err(QpError::NotFinite { name, index });
            }
        }
        for i in 0..m {
            if self.l[i].is_nan() || self.l[i] == f64::INFINITY {
                return Err(QpError::NotFinite {
                    name: "l",
                    index: i,
                });
            }
            if self.u[i].is_nan() || self.u[i] == f64::NEG_INFINITY {
                return Err(QpError::NotFinite {
                    name: "u",
                    index: i,
                });
            }
            if self.l[i] > self.u[i] {
                return Err(QpError::Infeasible {
                    constraint: Some(Active {
                        row: i,
                        side: Side::Lower,
                    }),
                });
            }
        }
        Ok(())
    }

    /// `½ xᵀ H x + gᵀ x`.
    pub fn objective(&self, x: &DVector<f64>) -> f64 {
        0.5 * x.dot(&(&self.h * x)) + self.g.dot(x)
    }

    /// The largest of: stationarity `‖H x + g + Aᵀ y‖∞`, bound violation, wrong-signed
    /// multipliers and complementarity `|y_i| · (distance of a_iᵀ x to the bound y_i holds)`.
    /// Zero at the exact optimum. Allocates; for checks, not the hot path.
    pub fn kkt_residual(&self, x: &DVector<f64>, y: &DVector<f64>) -> f64 {
        let ax = &self.a * x;
        let stat = (&self.h * x + &self.g + self.a.transpose() * y).amax();
        let mut worst = stat;
        for i in 0..self.rows() {
            let (l, u, v, yi) = (self.l[i], self.u[i], ax[i], y[i]);
            worst = worst.max(l - v).max(v - u);
            if yi > 0.0 {
                // holds the upper bound
                let gap = if u.is_finite() { (u - v).abs() } else { 1.0 };
                worst = worst.max(yi * gap);
            } else if yi < 0.0 {
                let gap = if l.is_finite() { (v - l).abs() } else { 1.0 };
                worst = worst.max(-yi * gap);
            }
        }
        worst
    }
}

/// The result of a solve. Solvers own one and hand out a reference, so that repeated solves do
/// not allocate.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct QpSolution {
    /// Minimiser (`n`).
    pub x: DVector<f64>,
    /// Multipliers (`m`): `H x + g + Aᵀ y = 0`, `y_i ≥ 0` at an upper bound, `≤ 0` at a lower.
    pub y: DVector<f64>,
    /// Rows held at a bound.
    pub active: Vec<Active>,
    /// Iterations of the solver (constraint additions and drops, or interior-point iterations).
    pub iterations: usize,
    /// [`QpProblem::kkt_residual`] of `(x, y)`.
    pub kkt_residual: f64,
    /// Objective value.
    pub objective: f64,
}

impl QpSolution {
    fn resize(&mut self, n: usize, m: usize) {
        if self.x.len() != n {
            self.x = DVector::zeros(n);
        }
        if self.y.len() != m {
            self.y = DVector::zeros(m);
        }
        self.active.clear();
        if self.active.capacity() < n {
            self.active.reserve(n);
        }
    }

    /// KKT residual and objective, without allocating (the problem's own method allocates).
    fn finish(&mut self, p: &QpProblem, scratch: &mut [f64]) {
        let n = p.variables();
        let m = p.rows();
        let x = self.x.as_slice();
        let y = self.y.as_slice();
        // stationarity: H x + g + Aᵀ y
        let r = &mut scratch[..n];
        let mut obj = 0.0;
        for i in 0..n {
            let mut hx = 0.0;
            for j in 0..n {
                hx += p.h[(i, j)] * x[j];
            }
            obj += x[i] * (0.5 * hx + p.g[i]);
            r[i] = hx + p.g[i];
        }
        let mut worst: f64 = 0.0;
        for k in 0..m {
            let mut ax = 0.0;
            for j in 0..n {
                let a = p.a[(k, j)];
                ax += a * x[j];
                r[j] += a * y[k];
            }
            let (l, u, yk) = (p.l[k], p.u[k], y[k]);
            worst = worst.max(l - ax).max(ax - u);
            if yk > 0.0 {
                let gap = if u.is_finite() { (u - ax).abs() } else { 1.0 };
                worst = worst.max(yk * gap);
            } else if yk < 0.0 {
                let gap = if l.is_finite() { (ax - l).abs() } else { 1.0 };
                worst = worst.max(-yk * gap);
            }
        }
        for v in r.iter() {
            worst = worst.max(v.abs());
        }
        self.kkt_residual = worst;
        self.objective = obj;
    }
}

/// Tolerances and limits of [`ActiveSetSolver`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ActiveSetSettings {
    /// Iteration limit (additions plus drops).
    pub max_iterations: usize,
    /// A row counts as violated when it is off its bound by more than this, relative to
    /// `1 + |bound|` and measured along the unit normal.
    pub feasibility_tolerance: f64,
}

impl Default for ActiveSetSettings {
    fn default() -> Self {
        ActiveSetSettings {
            max_iterations: 500,
            feasibility_tolerance: 1e-10,
        }
    }
}

/// Goldfarb–Idnani dual active-set solver with preallocated workspace (see the module docs).
#[derive(Debug, Clone, Default)]
pub(crate) struct ActiveSetSolver {
    /// Tolerances and limits.
    pub settings: ActiveSetSettings,
    n: usize,
    /// Cholesky factor `L` of `H`, row-major `n x n`.
    chol: Vec<f64>,
    /// `L⁻¹ g`.
    w: Vec<f64>,
    /// Active normals `L⁻¹ n_k`, one contiguous column of `n` per active constraint.
    v: Vec<f64>,
    /// Their multipliers (`≥ 0`).
    lam: Vec<f64>,
    /// Active constraints, in the order of `v`.
    set: Vec<Active>,
    /// Gram matrix `Vᵀ V` and its factor, `n x n` (only the leading `k x k` used).
    gram: Vec<f64>,
    vp: Vec<f64>,
    r: Vec<f64>,
    q: Vec<f64>,
    z: Vec<f64>,
    t: Vec<f64>,
    rownorm: Vec<f64>,
    /// The active set when the last solve proved infeasibility.
    conflict: Vec<Active>,
    solution: QpSolution,
}

/// In-place Cholesky of the leading `k x k` block of the row-major `ld x ld` array `a`
/// (lower triangle). Returns `false` when not positive definite.
fn cholesky(a: &mut [f64], k: usize, ld: usize) -> bool {
    for j in 0..k {
        let mut d = a[j * ld + j];
        for p in 0..j {
            d -= a[j * ld + p] * a[j * ld + p];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * ld + j] = d;
        for i in j + 1..k {
            let mut s = a[i * ld + j];
            for p in 0..j {
                s -= a[i * ld + p] * a[j * ld + p];
            }
            a[i * ld + j] = s / d;
        }
    }
    true
}

/// Solve `L y = b` in place (`L` lower, leading `k x k` of row-major `ld x ld`).
fn forward(l: &[f64], k: usize, ld: usize, b: &mut [f64]) {
    for i in 0..k {
        let mut s = b[i];
        for p in 0..i {
            s -= l[i * ld + p] * b[p];
        }
        b[i] = s / l[i * ld + i];
    }
}

/// Solve `Lᵀ x = b` in place.
fn backward(l: &[f64], k: usize, ld: usize, b: &mut [f64]) {
    for i in (0..k).rev() {
        let mut s = b[i];
        for p in i + 1..k {
            s -= l[p * ld + i] * b[p];
        }
        b[i] = s / l[i * ld + i];
    }
}

impl ActiveSetSolver {
    /// A solver with workspace for `n` variables and `m` rows (it grows if a larger problem comes).
    pub fn new(n: usize, m: usize) -> Self {
        let mut s = ActiveSetSolver::default();
        s.reserve(n, m);
        s
    }

    fn reserve(&mut self, n: usize, m: usize) {
        self.n = n;
        let grow = |v: &mut Vec<f64>, len: usize| {
            if v.len() != len {
                v.resize(len, 0.0);
            }
        };
        grow(&mut self.chol, n * n);
        grow(&mut self.w, n);
        grow(&mut self.v, n * n);
        grow(&mut self.lam, n);
        grow(&mut self.gram, n * n);
        grow(&mut self.vp, n);
        grow(&mut self.r, n);
        grow(&mut self.q, n);
        grow(&mut self.z, n);
        grow(&mut self.t, n.max(1));
        grow(&mut self.rownorm, m);
        if self.set.capacity() < n {
            self.set.reserve(n - self.set.capacity());
        }
        self.solution.resize(n, m);
    }

    /// When the last solve returned [`QpError::Infeasible`]: the active constraints that, with the
    /// reported one, cannot hold together (empty otherwise).
    pub(crate) fn conflict(&self) -> &[Active] {
        &self.conflict
    }

    /// Normal `n_c` of constraint `c` (written as `n_cᵀ x ≥ b_c`) into `out`, returns `b_c`.
    fn normal(p: &QpProblem, c: Active, out: &mut [f64]) -> f64 {
        let sign = match c.side {
            Side::Lower => 1.0,
            Side::Upper => -1.0,
        };
        for (j, o) in out.iter_mut().enumerate() {
            *o = sign * p.a[(c.row, j)];
        }
        match c.side {
            Side::Lower => p.l[c.row],
            Side::Upper => -p.u[c.row],
        }
    }

    /// `v = L⁻¹ n_c` into `self.vp`, returns `b_c`.
    fn load(&mut self, p: &QpProblem, c: Active) -> f64 {
        let n = self.n;
        let b = Self::normal(p, c, &mut self.vp);
        forward(&self.chol, n, n, &mut self.vp);
        b
    }

    /// Factor the Gram matrix of the `k` active columns. `false` if singular.
    fn factor_gram(&mut self) -> bool {
        let n = self.n;
        let k = self.set.len();
        for i in 0..k {
            for j in 0..=i {
                let mut s = 0.0;
                for t in 0..n {
                    s += self.v[i * n + t] * self.v[j * n + t];
                }
                self.gram[i * n + j] = s;
            }
        }
        cholesky(&mut self.gram, k, n)
    }

    /// With the Gram factor current: `r = (VᵀV)⁻¹ Vᵀ vp`, `q = vp − V r`, `z = L⁻ᵀ q`; returns `qᵀq`.
    fn directions(&mut self) -> f64 {
        let n = self.n;
        let k = self.set.len();
        for i in 0..k {
            let mut s = 0.0;
            for t in 0..n {
                s += self.v[i * n + t] * self.vp[t];
            }
            self.r[i] = s;
        }
        forward(&self.gram, k, n, &mut self.r);
        backward(&self.gram, k, n, &mut self.r);
        self.q[..n].copy_from_slice(&self.vp[..n]);
        for i in 0..k {
            let ri = self.r[i];
            for t in 0..n {
                self.q[t] -= self.v[i * n + t] * ri;
            }
        }
        let qq = self.q[..n].iter().map(|v| v * v).sum();
        self.z[..n].copy_from_slice(&self.q[..n]);
        backward(&self.chol, n, n, &mut self.z);
        qq
    }

    fn remove(&mut self, idx: usize) {
        let n = self.n;
        let k = self.set.len();
        self.set.remove(idx);
        for i in idx..k - 1 {
            self.lam[i] = self.lam[i + 1];
            for t in 0..n {
                self.v[i * n + t] = self.v[(i + 1) * n + t];
            }
        }
    }

    fn push(&mut self, c: Active, lam: f64) {
        let n = self.n;
        let k = self.set.len();
        self.v[k * n..(k + 1) * n].copy_from_slice(&self.vp[..n]);
        self.lam[k] = lam;
        self.set.push(c);
    }

    /// Multipliers and `x` of the equality-constrained minimum on the current set:
    /// `(VᵀV) λ = b + Vᵀ w`, `x = L⁻ᵀ (V λ − w)`. Requires the Gram factor current.
    fn equality_point(&mut self, p: &QpProblem) {
        let n = self.n;
        let k = self.set.len();
        for i in 0..k {
            let b = Self::normal(p, self.set[i], &mut self.t[..0]);
            let mut s = b;
            for t in 0..n {
                s += self.v[i * n + t] * self.w[t];
            }
            self.lam[i] = s;
        }
        forward(&self.gram, k, n, &mut self.lam);
        backward(&self.gram, k, n, &mut self.lam);
        self.set_x_from_lambda();
    }

    fn set_x_from_lambda(&mut self) {
        let n = self.n;
        let k = self.set.len();
        let x = self.solution.x.as_mut_slice();
        for t in 0..n {
            x[t] = -self.w[t];
        }
        for i in 0..k {
            for t in 0..n {
                x[t] += self.v[i * n + t] * self.lam[i];
            }
        }
        backward(&self.chol, n, n, x);
    }

    /// Solve `p`, starting from the active set `warm` (e.g. the previous step's
    /// `solution().active`; rows out of range, unbounded sides and dependent rows are skipped).
    pub fn solve(&mut self, p: &QpProblem, warm: &[Active]) -> Result<&QpSolution, QpError> {
        p.validate()?;
        let n = p.variables();
        let m = p.rows();
        self.reserve(n, m);
        self.set.clear();
        self.conflict.clear();
        // H = L Lᵀ (symmetric part)
        for i in 0..n {
            for j in 0..n {
                self.chol[i * n + j] = 0.5 * (p.h[(i, j)] + p.h[(j, i)]);
            }
        }
        if !cholesky(&mut self.chol, n, n) {
            return Err(QpError::NotConvex);
        }
        for i in 0..n {
            self.w[i] = p.g[i];
        }
        forward(&self.chol, n, n, &mut self.w);
        for k in 0..m {
            let mut s = 0.0;
            for j in 0..n {
                s += p.a[(k, j)] * p.a[(k, j)];
            }
            self.rownorm[k] = s.sqrt();
        }
        let tol = self.settings.feasibility_tolerance;
        let mut iterations = 0;

        // Warm start: add the guessed constraints that are independent, then drop negative
        // multipliers until the equality-constrained minimum is dual feasible.
        for &c in warm {
            if self.set.len() >= n || c.row >= m || self.rownorm[c.row] == 0.0 {
                continue;
            }
            let bound = match c.side {
                Side::Lower => p.l[c.row],
                Side::Upper => p.u[c.row],
            };
            if !bound.is_finite() || self.set.iter().any(|s| s.row == c.row) {
                continue;
            }
            self.load(p, c);
            if !self.factor_gram() {
                continue;
            }
            let qq = self.directions();
            let vv: f64 = self.vp[..n].iter().map(|v| v * v).sum();
            if qq > 1e-12 * vv {
                self.push(c, 0.0);
            }
        }
        loop {
            if !self.factor_gram() {
                // cannot happen for independent columns; restart cold
                self.set.clear();
                continue;
            }
            self.equality_point(p);
            let k = self.set.len();
            let worst = (0..k).min_by(|&a, &b| self.lam[a].total_cmp(&self.lam[b]));
            match worst {
                Some(i) if self.lam[i] < 0.0 => {
                    self.remove(i);
                    iterations += 1;
                }
                _ => break,
            }
        }

        loop {
            // most violated constraint, along the unit normal
            let x = self.solution.x.as_slice();
            let mut pick: Option<(Active, f64)> = None;
            for i in 0..m {
                if self.set.iter().any(|s| s.row == i) {
                    continue;
                }
                let mut ax = 0.0;
                for j in 0..n {
                    ax += p.a[(i, j)] * x[j];
                }
                let norm = self.rownorm[i];
                let (l, u) = (p.l[i], p.u[i]);
                if norm == 0.0 {
                    if l > tol * (1.0 + l.abs()) || u < -tol * (1.0 + u.abs()) {
                        return Err(QpError::Infeasible {
                            constraint: Some(Active {
                                row: i,
                                side: if l > 0.0 { Side::Lower } else { Side::Upper },
                            }),
                        });
                    }
                    continue;
                }
                let lo = (l - ax) / norm;
                let hi = (ax - u) / norm;
                let (viol, side, bound) = if lo > hi {
                    (lo, Side::Lower, l)
                } else {
                    (hi, Side::Upper, u)
                };
                if viol > tol * (1.0 + bound.abs() / norm) && pick.is_none_or(|(_, v)| viol > v) {
                    pick = Some((Active { row: i, side }, viol));
                }
            }
            let Some((c, _)) = pick else { break };
            let b = self.load(p, c);
            let vv: f64 = self.vp[..n].iter().map(|v| v * v).sum();
            let mut lam_p = 0.0;
            loop {
                iterations += 1;
                if iterations > self.settings.max_iterations {
                    return Err(QpError::MaxIterations { iterations });
                }
                if !self.factor_gram() {
                    return Err(QpError::Numerical {
                        status: "singular active set".into(),
                    });
                }
                let qq = self.directions();
                let k = self.set.len();
                // partial step: the first active multiplier to reach zero
                let mut t1 = f64::INFINITY;
                let mut drop = None;
                for i in 0..k {
                    if self.r[i] > 1e-14 {
                        let ti = self.lam[i] / self.r[i];
                        if ti < t1 {
                            t1 = ti;
                            drop = Some(i);
                        }
                    }
                }
                if qq <= 1e-12 * vv {
                    // n_p depends on the active normals
                    let Some(d) = drop else {
                        self.conflict.extend_from_slice(&self.set);
                        return Err(QpError::Infeasible {
                            constraint: Some(c),
                        });
                    };
                    for i in 0..k {
                        self.lam[i] -= t1 * self.r[i];
                    }
                    lam_p += t1;
                    self.remove(d);
                    continue;
                }
                // s_p = n_pᵀ x − b_p = (L v_p)ᵀ x − b_p ; n_pᵀ z = qᵀ q
                let mut np_x = 0.0;
                {
                    let sign = if c.side == Side::Lower { 1.0 } else { -1.0 };
                    let x = self.solution.x.as_slice();
                    for j in 0..n {
                        np_x += sign * p.a[(c.row, j)] * x[j];
                    }
                }
                let sp = np_x - b;
                let t2 = (-sp / qq).max(0.0);
                let t = t1.min(t2);
                {
                    let x = self.solution.x.as_mut_slice();
                    for j in 0..n {
                        x[j] += t * self.z[j];
                    }
                }
                for i in 0..k {
                    self.lam[i] -= t * self.r[i];
                }
                lam_p += t;
                if t2 <= t1 {
                    self.push(c, lam_p);
                    break;
                }
                if let Some(d) = drop {
                    self.remove(d);
                }
            }
        }

        // multipliers per row, active set
        let sol = &mut self.solution;
        sol.y.fill(0.0);
        sol.active.clear();
        for (i, c) in self.set.iter().enumerate() {
            let lam = self.lam[i].max(0.0);
            sol.y[c.row] = match c.side {
                Side::Lower => -lam,
                Side::Upper => lam,
            };
            sol.active.push(*c);
        }
        sol.iterations = iterations;
        sol.finish(p, &mut self.t);
        Ok(&self.solution)
    }
}

/// How each row of a problem is passed to Clarabel: structure that, when unchanged, allows an
/// in-place data update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RowKind {
    Free,
    Equality,
    Upper,
    Lower,
    Both,
}

/// The QP solved by Clarabel (interior point), with the solver object kept between solves of
/// problems of the same structure and constraint sparsity pattern (data updated in place:
/// `presolve_enable = false`; `A` is passed by its nonzeros only).
pub(crate) struct ClarabelQp {
    settings: DefaultSettings<f64>,
    structure: Vec<RowKind>,
    n: usize,
    solver: Option<DefaultSolver<f64>>,
    // scratch, same pattern as the solver's matrices
    p_vals: Vec<f64>,
    /// The constraint matrix's nonzeros in CSC order (its pattern is part of the structure: a
    /// dense pattern would make every factorisation and product dense).
    a_vals: Vec<f64>,
    a_rows: Vec<usize>,
    a_colptr: Vec<usize>,
    /// The pattern of the solver's matrix `A`: `(colptr, rowval)`.
    a_pattern: (Vec<usize>, Vec<usize>),
    b: Vec<f64>,
    /// For each Clarabel row: (problem row, sign, is equality).
    map: Vec<(usize, f64, bool)>,
    solution: QpSolution,
    scratch: Vec<f64>,
}

impl std::fmt::Debug for ClarabelQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelQp")
            .field("n", &self.n)
            .field("rows", &self.structure.len())
            .finish()
    }
}

impl Default for ClarabelQp {
    fn default() -> Self {
        Self::new()
    }
}

impl ClarabelQp {
    /// A solver with tight tolerances (`1e-10` gap and feasibility) and presolve off.
    pub fn new() -> Self {
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .tol_gap_abs(1e-10)
            .tol_gap_rel(1e-10)
            .tol_feas(1e-10)
            .max_iter(200)
            .build()
            .unwrap_or_default();
        ClarabelQp {
            settings,
            structure: Vec::new(),
            n: 0,
            solver: None,
            p_vals: Vec::new(),
            a_vals: Vec::new(),
            a_rows: Vec::new(),
            a_colptr: Vec::new(),
            a_pattern: (Vec::new(), Vec::new()),
            b: Vec::new(),
            map: Vec::new(),
            solution: QpSolution::default(),
            scratch: Vec::new(),
        }
    }

    /// Solve `p`. Clarabel reports infeasibility without naming a row.
    pub fn solve(&mut self, p: &QpProblem) -> Result<&QpSolution, QpError> {
        p.validate()?;
        let n = p.variables();
        let m = p.rows();
        // H must be positive definite for the two solvers to agree on a unique x.
        let sym = (&p.h + p.h.transpose()) * 0.5;
        if sym.clone().cholesky().is_none() {
            return Err(QpError::NotConvex);
        }
        let structure: Vec<RowKind> = (0..m)
            .map(|i| {
                let (l, u) = (p.l[i], p.u[i]);
                match (l.is_finite(), u.is_finite()) {
                    (true, true) if l == u => RowKind::Equality,
                    (true, true) => RowKind::Both,
                    (true, false) => RowKind::Lower,
                    (false, true) => RowKind::Upper,
                    (false, false) => RowKind::Free,
                }
            })
            .collect();
        // Clarabel rows: equalities first, then inequalities `sign a_i x + s = sign bound`.
        self.map.clear();
        for (i, k) in structure.iter().enumerate() {
            if *k == RowKind::Equality {
                self.map.push((i, 1.0, true));
            }
        }
        let n_eq = self.map.len();
        for (i, k) in structure.iter().enumerate() {
            match k {
                RowKind::Upper => self.map.push((i, 1.0, false)),
                RowKind::Lower => self.map.push((i, -1.0, false)),
                RowKind::Both => {
                    self.map.push((i, 1.0, false));
                    self.map.push((i, -1.0, false));
                }
                _ => {}
            }
        }
        let mc = self.map.len();
        // values in CSC order: P upper triangle column by column, A's nonzeros column by column
        self.p_vals.clear();
        for j in 0..n {
            for i in 0..=j {
                self.p_vals.push(sym[(i, j)]);
            }
        }
        self.a_vals.clear();
        self.a_rows.clear();
        self.a_colptr.clear();
        self.a_colptr.push(0);
        for j in 0..n {
            for (r, &(row, sign, _)) in self.map.iter().enumerate() {
                let v = sign * p.a[(row, j)];
                if v != 0.0 {
                    self.a_vals.push(v);
                    self.a_rows.push(r);
                }
            }
            self.a_colptr.push(self.a_vals.len());
        }
        self.b.clear();
        for &(row, sign, eq) in &self.map {
            self.b.push(if eq || sign > 0.0 {
                p.u[row]
            } else {
                -p.l[row]
            });
        }
        let reuse = self
            .solver
            .as_ref()
            .is_some_and(|s| s.is_data_update_allowed())
            && self.n == n
            && self.structure == structure
            && self.a_pattern.0 == self.a_colptr
            && self.a_pattern.1 == self.a_rows;
        let updated = reuse
            && self.solver.as_mut().is_some_and(|s| {
                s.update_P(&self.p_vals).is_ok()
                    && s.update_A(&self.a_vals).is_ok()
                    && s.update_q(&p.g.as_slice().to_vec()).is_ok()
                    && s.update_b(&self.b).is_ok()
            });
        if !updated {
            let mut colptr = Vec::with_capacity(n + 1);
            let mut rowval = Vec::with_capacity(n * (n + 1) / 2);
            colptr.push(0);
            for j in 0..n {
                for i in 0..=j {
                    rowval.push(i);
                }
                colptr.push(rowval.len());
            }
            let pm = CscMatrix::new(n, n, colptr, rowval, self.p_vals.clone());
            let am = CscMatrix::new(
                mc,
                n,
                self.a_colptr.clone(),
                self.a_rows.clone(),
                self.a_vals.clone(),
            );
            let mut cones = Vec::new();
            if n_eq > 0 {
                cones.push(SupportedConeT::ZeroConeT(n_eq));
            }
            if mc > n_eq {
                cones.push(SupportedConeT::NonnegativeConeT(mc - n_eq));
            }
            let solver = DefaultSolver::new(
                &pm,
                p.g.as_slice(),
                &am,
                &self.b,
                &cones,
                self.settings.clone(),
            )
            .map_err(|e| QpError::Numerical {
                status: e.to_string(),
            })?;
            self.solver = Some(solver);
            self.structure = structure;
            self.n = n;
            self.a_pattern = (self.a_colptr.clone(), self.a_rows.clone());
        }
        let Some(solver) = self.solver.as_mut() else {
            return Err(QpError::Numerical {
                status: "no solver".into(),
            });
        };
        solver.solve();
        let status = solver.solution.status;
        match status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(QpError::Infeasible { constraint: None })
            }
            SolverStatus::MaxIterations => {
                return Err(QpError::MaxIterations {
                    iterations: solver.solution.iterations as usize,
                })
            }
            other => {
                return Err(QpError::Numerical {
                    status: format!("{other:?}"),
                })
            }
        }
        let sol = &mut self.solution;
        sol.resize(n, m);
        sol.x.as_mut_slice().copy_from_slice(&solver.solution.x);
        sol.y.fill(0.0);
        for (k, &(row, sign, _)) in self.map.iter().enumerate() {
            sol.y[row] += sign * solver.solution.z[k];
        }
        let ymax = sol.y.amax();
        for i in 0..m {
            let yi = sol.y[i];
            if yi.abs() > 1e-7 * (1.0 + ymax) {
                sol.active.push(Active {
                    row: i,
                    side: if yi > 0.0 { Side::Upper } else { Side::Lower },
                });
            }
        }
        sol.iterations = solver.solution.iterations as usize;
        self.scratch.resize(n.max(1), 0.0);
        sol.finish(p, &mut self.scratch);
        Ok(&self.solution)
    }
}

/// Which QP solver a controller uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum QpMethod {
    /// `ActiveSetSolver` (the default: exact, warm-started, allocation-free).
    #[default]
    ActiveSet,
    /// `ClarabelQp`.
    Clarabel,
}

/// Either solver behind one call (the active-set workspace is inline: it is the hot path).
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub(crate) enum QpSolver {
    /// The dual active-set method.
    ActiveSet(ActiveSetSolver),
    /// Clarabel.
    Clarabel(Box<ClarabelQp>),
}

impl QpSolver {
    /// A solver of the given kind with workspace for `n` variables and `m` rows.
    pub fn new(method: QpMethod, n: usize, m: usize) -> Self {
        match method {
            QpMethod::ActiveSet => QpSolver::ActiveSet(ActiveSetSolver::new(n, m)),
            QpMethod::Clarabel => QpSolver::Clarabel(Box::default()),
        }
    }

    /// See [`ActiveSetSolver::conflict`] (always empty for Clarabel).
    pub(crate) fn conflict(&self) -> &[Active] {
        match self {
            QpSolver::ActiveSet(s) => s.conflict(),
            QpSolver::Clarabel(_) => &[],
        }
    }

    /// Solve `p`; `warm` is used by the active-set method only.
    pub fn solve(&mut self, p: &QpProblem, warm: &[Active]) -> Result<&QpSolution, QpError> {
        match self {
            QpSolver::ActiveSet(s) => s.solve(p, warm),
            QpSolver::Clarabel(s) => s.solve(p),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A random strictly convex QP with bounds around a known feasible point `x0`.
    fn random_qp(n: usize, m: usize, data: &[f64]) -> QpProblem {
        let mut it = data.iter().copied().cycle();
        let mut next = || it.next().unwrap_or(0.0);
        let mut p = QpProblem::new(n, m);
        let r = DMatrix::from_fn(n, n, |_, _| next());
        p.h = r.transpose() * &r + DMatrix::identity(n, n) * 0.1;
        p.g = DVector::from_fn(n, |_, _| 3.0 * next());
        p.a = DMatrix::from_fn(m, n, |_, _| next());
        let x0 = DVector::from_fn(n, |_, _| 0.5 * next());
        let ax0 = &p.a * &x0;
        for i in 0..m {
            let kind = next();
            let (w1, w2) = (next().abs() * 0.5, next().abs() * 0.5);
            if kind < -0.6 {
                p.l[i] = ax0[i] - w1;
            } else if kind < -0.2 {
                p.u[i] = ax0[i] + w2;
            } else if kind < 0.8 {
                p.l[i] = ax0[i] - w1;
                p.u[i] = ax0[i] + w2;
            } else {
                p.l[i] = ax0[i];
                p.u[i] = ax0[i];
            }
        }
        p
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        /// Both solvers find the same minimiser of random feasible QPs, with small KKT residuals,
        /// and the warm-started active-set solve agrees with the cold one.
        #[test]
        fn active_set_and_clarabel_agree(
            n in 1usize..8, m in 0usize..16,
            data in proptest::collection::vec(-1.0f64..1.0, 64..200),
        ) {
            let p = random_qp(n, m, &data);
            let mut asx = ActiveSetSolver::new(n, m);
            let a = asx.solve(&p, &[]).expect("feasible by construction").clone();
            let mut cl = ClarabelQp::new();
            let c = cl.solve(&p).expect("feasible by construction").clone();
            let scale = 1.0 + a.x.amax();
            prop_assert!((&a.x - &c.x).amax() < 1e-6 * scale, "x {} vs {}", a.x, c.x);
            prop_assert!(a.kkt_residual < 1e-8 * (1.0 + a.y.amax()), "active-set KKT {}", a.kkt_residual);
            prop_assert!(c.kkt_residual < 1e-6 * (1.0 + c.y.amax()), "Clarabel KKT {}", c.kkt_residual);
            prop_assert!((p.kkt_residual(&a.x, &a.y) - a.kkt_residual).abs() < 1e-9 * (1.0 + a.kkt_residual));
            prop_assert!((a.objective - c.objective).abs() < 1e-6 * (1.0 + a.objective.abs()));
            // warm start from the solution's own set, and from Clarabel's
            let own = a.active.clone();
            let w = asx.solve(&p, &own).expect("warm");
            prop_assert!((&w.x - &a.x).amax() < 1e-9 * scale);
            prop_assert!(w.iterations <= a.iterations);
            let w = asx.solve(&p, &c.active).expect("warm from Clarabel");
            prop_assert!((&w.x - &a.x).amax() < 1e-9 * scale);
        }
    }

    #[test]
    fn unconstrained_is_newton_step() {
        let mut p = QpProblem::new(2, 0);
        p.h = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 3.0]);
        p.g = DVector::from_row_slice(&[1.0, 2.0]);
        let x = p.h.clone().lu().solve(&(-&p.g)).unwrap();
        let mut s = ActiveSetSolver::new(2, 0);
        let sol = s.solve(&p, &[]).unwrap();
        assert!((&sol.x - &x).amax() < 1e-14);
    }

    #[test]
    fn one_variable_is_a_clamp() {
        let mut p = QpProblem::new(1, 1);
        p.h[(0, 0)] = 2.0;
        p.a[(0, 0)] = 1.0;
        p.l[0] = -0.4;
        p.u[0] = 0.4;
        let mut s = ActiveSetSolver::new(1, 1);
        for g in [-3.0, -0.5, 0.0, 0.3, 1.0, 5.0] {
            p.g[0] = g;
            let sol = s.solve(&p, &[]).unwrap();
            assert!((sol.x[0] - (-g / 2.0).clamp(-0.4, 0.4)).abs() < 1e-15);
        }
    }

    #[test]
    fn infeasible_rows_are_named() {
        let mut p = QpProblem::new(2, 2);
        p.a = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, -1.0, -1.0]);
        p.l = DVector::from_row_slice(&[1.0, 0.0]); // x1 + x2 >= 1 and x1 + x2 <= 0
        p.u = DVector::from_row_slice(&[f64::INFINITY, f64::INFINITY]);
        let mut s = ActiveSetSolver::new(2, 2);
        match s.solve(&p, &[]) {
            Err(QpError::Infeasible {
                constraint: Some(c),
            }) => assert!(c.row < 2),
            other => panic!("expected infeasible, got {other:?}"),
        }
        let mut c = ClarabelQp::new();
        assert!(matches!(
            c.solve(&p),
            Err(QpError::Infeasible { constraint: None })
        ));
        // an inverted row
        let mut q = QpProblem::new(1, 1);
        q.l[0] = 1.0;
        q.u[0] = 0.0;
        assert!(matches!(s.solve(&q, &[]), Err(QpError::Infeasible { .. })));
    }

    #[test]
    fn bad_data_is_rejected() {
        let mut p = QpProblem::new(2, 1);
        p.g[1] = f64::NAN;
        let mut s = ActiveSetSolver::new(2, 1);
        assert!(matches!(
            s.solve(&p, &[]),
            Err(QpError::NotFinite { name: "g", .. })
        ));
        let mut p = QpProblem::new(2, 1);
        p.h[(1, 1)] = -1.0;
        assert!(matches!(s.solve(&p, &[]), Err(QpError::NotConvex)));
        let mut p = QpProblem::new(2, 1);
        p.l = DVector::zeros(3);
        assert!(matches!(s.solve(&p, &[]), Err(QpError::Shape { .. })));
    }

    #[test]
    fn clarabel_reuses_its_solver_for_the_same_structure() {
        let data: Vec<f64> = (0..150)
            .map(|i| ((i * 37 % 101) as f64 / 50.0) - 1.0)
            .collect();
        let p = random_qp(4, 6, &data);
        let mut c = ClarabelQp::new();
        let x1 = c.solve(&p).unwrap().x.clone();
        let mut p2 = p.clone();
        p2.g *= -1.0;
        let x2 = c.solve(&p2).unwrap().x.clone();
        let mut fresh = ClarabelQp::new();
        assert!((&fresh.solve(&p2).unwrap().x - &x2).amax() < 1e-8);
        assert!((&fresh.solve(&p).unwrap().x - &x1).amax() < 1e-8);
    }
}
