//! One control step: the gradient and the bounds of the parametric QP from the step's data
//! `(x, ρ, u(k−1))`, the QP solved for real, the first move returned (receding horizon).
//!
//! With a single variable (one input, `N_c = 1`, no slack) the QP is minimising a convex parabola
//! over an interval, the intersection of every row's interval: the clamp of the unconstrained
//! minimiser is then its exact solution (and infeasibility is an empty interval). Otherwise the
//! QP goes to [`crate::numeric::qp`], warm-started from the previous step's active set. Every
//! buffer is allocated when the controller is built; a step does not allocate.

// Dense numerical kernels index several arrays with one loop variable.
#![allow(clippy::needless_range_loop)]

use nalgebra::DVector;

use super::condense::{Condensed, RowInfo, RowKind};
use crate::numeric::qp::{Active, QpError, QpMethod, QpProblem, QpSolver, Side};

/// What a step reports besides the move.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepReport {
    /// Active constraint rows at the solution (slack rows `ε ≥ 0` not counted).
    pub active: usize,
    /// QP iterations (0 for the clamp).
    pub iterations: usize,
    /// KKT residual of the solution.
    pub kkt_residual: f64,
}

/// Why a step failed.
#[derive(Debug, Clone, PartialEq)]
pub struct StepFailure {
    /// The solver's error.
    pub error: QpError,
    /// The row that could not be satisfied, when known.
    pub row: Option<RowInfo>,
    /// The rows that, held at their bounds, exclude it (when known).
    pub conflict: Vec<RowInfo>,
}

impl StepFailure {
    /// The failed row and its conflict in words (`None` when the solver did not name a row).
    pub fn describe(&self) -> Option<String> {
        let row = self.row?;
        let mut s = row.to_string();
        if !self.conflict.is_empty() {
            s.push_str("; conflicts with ");
            let parts: Vec<String> = self
                .conflict
                .iter()
                .take(4)
                .map(|r| r.to_string())
                .collect();
            s.push_str(&parts.join(" and "));
        }
        Some(s)
    }
}

/// The online part of the controller.
#[derive(Debug)]
pub struct Controller<'a> {
    c: &'a Condensed,
    qp: QpProblem,
    solver: QpSolver,
    warm: Vec<Active>,
    /// Scratch: the step's bound shift.
    shift: DVector<f64>,
    /// Rows whose shift depends on `x` / on `ρ` / on `u(k−1)`.
    row_x: Vec<bool>,
    row_rho: Vec<bool>,
    row_u: Vec<bool>,
    scalar: bool,
}

impl<'a> Controller<'a> {
    /// A controller for `c`, solving with `method`.
    pub fn new(c: &'a Condensed, method: QpMethod) -> Self {
        let nv = c.variables();
        let nr = c.constraint_rows();
        let mut qp = QpProblem::new(nv, nr);
        qp.h.copy_from(&c.hessian);
        qp.a.copy_from(&c.rows);
        let nz = |m: &nalgebra::DMatrix<f64>| -> Vec<bool> {
            (0..nr)
                .map(|r| m.row(r).iter().any(|v| *v != 0.0))
                .collect()
        };
        Controller {
            c,
            row_x: nz(&c.shift_state),
            row_rho: nz(&c.shift_reference),
            row_u: nz(&c.shift_input),
            qp,
            solver: QpSolver::new(method, nv, nr),
            warm: Vec::with_capacity(nv),
            shift: DVector::zeros(nr),
            scalar: nv == 1 && method == QpMethod::ActiveSet,
        }
    }

    /// The condensed problem this controller solves.
    pub fn condensed(&self) -> &Condensed {
        self.c
    }

    /// The QP of the last step (gradient and bounds filled in).
    pub fn problem(&self) -> &QpProblem {
        &self.qp
    }

    /// Fill the QP's gradient and bounds for `(x, ρ, u(k−1))`.
    pub fn load(&mut self, x: &[f64], rho: &[f64], u_prev: &[f64]) {
        let c = self.c;
        let nv = c.variables();
        for i in 0..nv {
            let mut g = c.gradient_constant[i];
            for (j, xj) in x.iter().enumerate() {
                g += c.gradient_state[(i, j)] * xj;
            }
            for (j, rj) in rho.iter().enumerate() {
                g += c.gradient_reference[(i, j)] * rj;
            }
            self.qp.g[i] = g;
        }
        for r in 0..c.constraint_rows() {
            let mut s = 0.0;
            if self.row_x[r] {
                for (j, xj) in x.iter().enumerate() {
                    s += c.shift_state[(r, j)] * xj;
                }
            }
            if self.row_rho[r] {
                for (j, rj) in rho.iter().enumerate() {
                    s += c.shift_reference[(r, j)] * rj;
                }
            }
            if self.row_u[r] {
                for (j, uj) in u_prev.iter().enumerate() {
                    s += c.shift_input[(r, j)] * uj;
                }
            }
            self.shift[r] = s;
            self.qp.l[r] = c.lower[r] + s;
            self.qp.u[r] = c.upper[r] + s;
        }
    }

    /// One step: the moves `Δu(k)` (`n_in` entries) into `du`.
    pub fn step(
        &mut self,
        x: &[f64],
        rho: &[f64],
        u_prev: &[f64],
        du: &mut [f64],
    ) -> Result<StepReport, StepFailure> {
        self.load(x, rho, u_prev);
        if self.scalar {
            return self.clamp(du);
        }
        let info = &self.c.row_info;
        let result = self.solver.solve(&self.qp, &self.warm);
        match result {
            Ok(sol) => {
                for (d, v) in du.iter_mut().zip(sol.x.iter()) {
                    *d = *v;
                }
                self.warm.clear();
                self.warm.extend_from_slice(&sol.active);
                // `ε ≥ 0` held means no output bound is violated: not an active constraint
                let active = sol
                    .active
                    .iter()
                    .filter(|a| info.get(a.row).is_some_and(|r| r.kind != RowKind::Slack))
                    .count();
                Ok(StepReport {
                    active,
                    iterations: sol.iterations,
                    kkt_residual: sol.kkt_residual,
                })
            }
            Err(error) => {
                self.warm.clear();
                let row = match &error {
                    QpError::Infeasible {
                        constraint: Some(a),
                    } => info.get(a.row).copied(),
                    _ => None,
                };
                let conflict = self
                    .solver
                    .conflict()
                    .iter()
                    .filter_map(|a| info.get(a.row).copied())
                    .collect();
                Err(StepFailure {
                    error,
                    row,
                    conflict,
                })
            }
        }
    }

    /// The exact solution of a one-variable QP.
    fn clamp(&mut self, du: &mut [f64]) -> Result<StepReport, StepFailure> {
        let h = self.qp.h[(0, 0)];
        let g = self.qp.g[0];
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let (mut lo_row, mut hi_row) = (None, None);
        for r in 0..self.qp.rows() {
            let a = self.qp.a[(r, 0)];
            if a == 0.0 {
                continue;
            }
            let (l, u) = (self.qp.l[r] / a, self.qp.u[r] / a);
            let (l, u) = if a > 0.0 { (l, u) } else { (u, l) };
            if l > lo {
                lo = l;
                lo_row = Some(r);
            }
            if u < hi {
                hi = u;
                hi_row = Some(r);
            }
        }
        if lo > hi {
            let r = hi_row.or(lo_row).unwrap_or(0);
            return Err(StepFailure {
                error: QpError::Infeasible {
                    constraint: Some(Active {
                        row: r,
                        side: Side::Upper,
                    }),
                },
                row: self.c.row_info.get(r).copied(),
                conflict: lo_row
                    .filter(|l| *l != r)
                    .and_then(|l| self.c.row_info.get(l).copied())
                    .into_iter()
                    .collect(),
            });
        }
        let free = -g / h;
        let x = free.clamp(lo, hi);
        du[0] = x;
        // KKT: the multiplier of the binding row balances the gradient.
        let grad = h * x + g;
        let (active, kkt) = if x == free {
            (0, grad.abs())
        } else {
            // The binding row's multiplier balances the gradient; it has the right sign when
            // the gradient pushes against the bound (grad >= 0 at the lower end, <= 0 at the upper).
            let wrong_sign = if x == lo {
                (-grad).max(0.0)
            } else {
                grad.max(0.0)
            };
            (1, wrong_sign)
        };
        Ok(StepReport {
            active,
            iterations: 0,
            kkt_residual: kkt,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{linearize, two_link_arm::TwoLinkArm};
    use crate::mpc::model::DiscreteModel;
    use crate::mpc::{Bounds, MpcSettings, OutputBounds, SoftPenalty};
    use crate::numeric::qp::{ActiveSetSolver, ClarabelQp};
    use nalgebra::DMatrix;
    use proptest::prelude::*;

    fn arm_condensed(nc: usize, bounds: bool, outputs: Option<Option<SoftPenalty>>) -> Condensed {
        let model =
            DiscreteModel::from_linearization(&linearize(&TwoLinkArm::default()), 1e-3).unwrap();
        let aug = model.augmented();
        let np = 40;
        let mut n = DMatrix::zeros(np, 1);
        n.fill(1.0);
        let s = MpcSettings {
            input_bounds: bounds.then(|| Bounds {
                min: vec![-0.4],
                max: vec![0.4],
            }),
            move_bounds: bounds.then(|| Bounds {
                min: vec![-0.01],
                max: vec![0.01],
            }),
            output_bounds: outputs.map(|soft| OutputBounds {
                bounds: Bounds {
                    min: vec![-0.012],
                    max: vec![0.012],
                },
                relative_to_reference: true,
                soft,
            }),
            ..crate::mpc::condense::tests::settings(np, nc)
        };
        Condensed::new(&aug, &s, &n).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The clamp of a one-variable step equals the general active-set and Clarabel solutions.
        #[test]
        fn scalar_clamp_is_the_qp_solution(
            x in proptest::collection::vec(-0.05f64..0.05, 5),
            r in -0.1f64..0.1, u_prev in -0.39f64..0.39,
        ) {
            let c = arm_condensed(1, true, None);
            let mut fast = Controller::new(&c, QpMethod::ActiveSet);
            let mut du = [0.0];
            let rep = fast.step(&x, &[r], &[u_prev], &mut du).unwrap();
            prop_assert!(rep.kkt_residual < 1e-9);
            let mut a = ActiveSetSolver::new(1, c.constraint_rows());
            let s = a.solve(fast.problem(), &[]).unwrap();
            prop_assert!((s.x[0] - du[0]).abs() < 1e-12);
            let mut cl = ClarabelQp::new();
            let s = cl.solve(fast.problem()).unwrap();
            prop_assert!((s.x[0] - du[0]).abs() < 1e-6);
        }

        /// N_c > 1 with active input, move and (soft, relative) output bounds: the active-set
        /// step agrees with Clarabel to 1e-6 and its KKT residual is small.
        #[test]
        fn general_steps_agree_with_clarabel(
            x in proptest::collection::vec(-0.05f64..0.05, 5),
            r in -0.1f64..0.1, u_prev in -0.39f64..0.39, soft in proptest::bool::ANY,
        ) {
            let c = arm_condensed(5, true, Some(soft.then_some(SoftPenalty { l1: 1e3, l2: 1e4 })));
            let mut ctl = Controller::new(&c, QpMethod::ActiveSet);
            let mut du = [0.0];
            let mut cl = Controller::new(&c, QpMethod::Clarabel);
            let mut du2 = [0.0];
            let a = ctl.step(&x, &[r], &[u_prev], &mut du);
            let b = cl.step(&x, &[r], &[u_prev], &mut du2);
            match (a, b) {
                (Ok(ra), Ok(_)) => {
                    prop_assert!((du[0] - du2[0]).abs() < 1e-6, "{} vs {}", du[0], du2[0]);
                    prop_assert!(ra.kkt_residual < 1e-7, "kkt {}", ra.kkt_residual);
                }
                (Err(e), Err(_)) => prop_assert!(!soft, "a soft problem failed: {e:?}"),
                (a, b) => prop_assert!(false, "solvers disagree on feasibility: {a:?} / {b:?}"),
            }
        }
    }
}
