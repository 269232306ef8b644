//! The condensed, parametric QP of one control step.
//!
//! Prediction (Eqs. 13-16): `y_v = F x + Φ Δu_v`, `F = [CA; ...; CA^{N_p}]`,
//! `Φ_{ij} = C A^{i−j} B` (block `i = 1..N_p`, `j = 1..N_c`, zero above the diagonal); moves past
//! `N_c` are zero, so the input is held.
//!
//! Cost (Eqs. 17-18) with `W_y = diag(Q, ..., Q, S)`, `W_Δu = diag(R, ..., R)` and the horizon
//! reference `r_v = N ρ` (see [`super::reference`]), plus, for soft output bounds, one slack
//! `ε_o ≥ 0` per output with `l1 Σ ε + l2 Σ ε²`. The variables are `v = [Δu_v; ε]` and the QP is
//! `min ½ vᵀ H v + gᵀ v` with
//!
//! ```text
//! H = [ 2 (Φᵀ W_y Φ + W_Δu)   0        ]       g = g_0 + G_x x + G_ρ ρ,
//!     [ 0                     2 l2 I   ]       G_x = [2 Φᵀ W_y F; 0],  G_ρ = [−2 Φᵀ W_y N; 0],  g_0 = [0; l1 1],
//! ```
//!
//! (`J = ½ vᵀ H v + gᵀ v + const`.) The unconstrained law (Eq. 37 for any `W_y`):
//! `Δu(k) = −K_x x + K_ρ ρ` with `K` the first `n_in` rows of `(Φᵀ W_y Φ + W_Δu)⁻¹ Φᵀ W_y`,
//! `K_x = K F`, `K_ρ = K N`.
//!
//! Constraint rows `l ≤ A v ≤ u` with `l = l_0 + s`, `u = u_0 + s`, where the shift
//! `s = S_x x + S_ρ ρ + S_u u(k−1)` is affine in the step's data:
//!
//! - input (Eqs. 40-43): `u(k+j) = u(k−1) + Σ_{i≤j} Δu(k+i)` in `[u_min, u_max]` for `j < N_c`
//!   (past `N_c` the input is held: those rows would repeat the last);
//! - move (Eq. 39): `Δu(k+j)` in `[Δu_min, Δu_max]`, `j < N_c`;
//! - output, every horizon step `i = 1..N_p`: `y(k+i) = (F x + Φ Δu_v)_i` in `[y_min, y_max]`
//!   (plus `r(k+i|k)` when relative to the reference); soft rows are one-sided,
//!   `y + ε ≥ y_min` and `y − ε ≤ y_max`, followed by `ε ≥ 0`.

// Dense numerical kernels index several arrays with one loop variable.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};

use super::model::Augmented;
use super::{MpcError, MpcSettings};

/// What a constraint row bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// `u(k+step)`.
    Input,
    /// `Δu(k+step)`.
    Move,
    /// `y(k+step)` (hard, two-sided).
    Output,
    /// `y(k+step) + ε ≥ y_min` (soft).
    OutputLowerSoft,
    /// `y(k+step) − ε ≤ y_max` (soft).
    OutputUpperSoft,
    /// `ε ≥ 0`.
    Slack,
}

impl RowKind {
    /// Wire-style name.
    pub fn name(self) -> &'static str {
        match self {
            RowKind::Input => "input_bounds",
            RowKind::Move => "move_bounds",
            RowKind::Output => "output_bounds",
            RowKind::OutputLowerSoft => "output_bounds (soft, lower)",
            RowKind::OutputUpperSoft => "output_bounds (soft, upper)",
            RowKind::Slack => "slack",
        }
    }
}

/// One constraint row: kind, horizon step (0 = the current move for inputs and moves, 1 = the
/// first predicted output) and channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowInfo {
    /// Kind.
    pub kind: RowKind,
    /// Horizon step.
    pub step: usize,
    /// Input or output channel.
    pub channel: usize,
}

impl std::fmt::Display for RowInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ch = match self.kind {
            RowKind::Input | RowKind::Move => "input",
            _ => "output",
        };
        write!(
            f,
            "{}, horizon step {}, {ch} {}",
            self.kind.name(),
            self.step,
            self.channel
        )
    }
}

/// The parametric QP and the unconstrained gains of one controller.
#[derive(Debug, Clone)]
pub struct Condensed {
    /// Inputs `n_in`.
    pub inputs: usize,
    /// Outputs `n_out`.
    pub outputs: usize,
    /// Augmented states.
    pub states: usize,
    /// `N_p`.
    pub np: usize,
    /// `N_c`.
    pub nc: usize,
    /// Size of `ρ`.
    pub reference_len: usize,
    /// Slack variables (0 or `n_out`).
    pub slacks: usize,
    /// `F` (Eq. 15).
    pub f: DMatrix<f64>,
    /// `Φ` (Eq. 16).
    pub phi: DMatrix<f64>,
    /// `N` of `r_v = N ρ`.
    pub reference_map: DMatrix<f64>,
    /// Diagonal of `W_y`.
    pub w_y: DVector<f64>,
    /// Diagonal of `W_Δu`.
    pub w_du: DVector<f64>,
    /// `H`.
    pub hessian: DMatrix<f64>,
    /// `g_0`.
    pub gradient_constant: DVector<f64>,
    /// `G_x`.
    pub gradient_state: DMatrix<f64>,
    /// `G_ρ`.
    pub gradient_reference: DMatrix<f64>,
    /// `A`.
    pub rows: DMatrix<f64>,
    /// `l_0`.
    pub lower: DVector<f64>,
    /// `u_0`.
    pub upper: DVector<f64>,
    /// `S_x`.
    pub shift_state: DMatrix<f64>,
    /// `S_ρ`.
    pub shift_reference: DMatrix<f64>,
    /// `S_u`.
    pub shift_input: DMatrix<f64>,
    /// What each row is.
    pub row_info: Vec<RowInfo>,
    /// `K` (first `n_in` rows of `(Φᵀ W_y Φ + W_Δu)⁻¹ Φᵀ W_y`).
    pub gain: DMatrix<f64>,
    /// `K_x = K F`.
    pub state_gain: DMatrix<f64>,
    /// `K_ρ = K N`.
    pub reference_gain: DMatrix<f64>,
}

impl Condensed {
    /// Build the QP of `settings` for the augmented model and the reference map `n_map`.
    pub fn new(
        aug: &Augmented,
        settings: &MpcSettings,
        n_map: &DMatrix<f64>,
    ) -> Result<Self, MpcError> {
        let m = aug.b.ncols();
        let p = aug.c.nrows();
        let na = aug.a.nrows();
        let np = settings.prediction_horizon;
        let nc = settings.control_horizon;
        // F and Φ (Eqs. 15-16) from the Markov parameters C A^k B.
        let mut f = DMatrix::zeros(p * np, na);
        let mut markov = Vec::with_capacity(np);
        let mut ca = aug.c.clone();
        for i in 0..np {
            markov.push(&ca * &aug.b); // C A^i B
            ca = &ca * &aug.a;
            f.view_mut((i * p, 0), (p, na)).copy_from(&ca);
        }
        let mut phi = DMatrix::zeros(p * np, m * nc);
        for i in 0..np {
            for j in 0..nc.min(i + 1) {
                phi.view_mut((i * p, j * m), (p, m))
                    .copy_from(&markov[i - j]);
            }
        }
        let mut w_y = DVector::zeros(p * np);
        for i in 0..np {
            for o in 0..p {
                w_y[i * p + o] = if i + 1 == np {
                    settings.terminal_weight[o]
                } else {
                    settings.output_weight[o]
                };
            }
        }
        let mut w_du = DVector::zeros(m * nc);
        for j in 0..nc {
            for i in 0..m {
                w_du[j * m + i] = settings.move_weight[i];
            }
        }
        // Φᵀ W_y
        let mut phit_w = phi.transpose();
        for c in 0..p * np {
            let w = w_y[c];
            phit_w.column_mut(c).scale_mut(w);
        }
        let mut huu = &phit_w * &phi;
        for i in 0..m * nc {
            huu[(i, i)] += w_du[i];
        }
        let Some(chol) = huu.clone().cholesky() else {
            return Err(MpcError::setting(
                "controller.move_weight",
                "the QP Hessian is not positive definite",
            ));
        };
        let kfull = chol.solve(&phit_w);
        let gain = kfull.rows(0, m).into_owned();
        let state_gain = &gain * &f;
        let reference_gain = &gain * n_map;

        let soft = settings.output_bounds.as_ref().and_then(|o| o.soft);
        let slacks = if soft.is_some() { p } else { 0 };
        let nv = m * nc + slacks;
        let nrho = n_map.ncols();
        let mut hessian = DMatrix::zeros(nv, nv);
        hessian
            .view_mut((0, 0), (m * nc, m * nc))
            .copy_from(&(&huu * 2.0));
        let mut gradient_constant = DVector::zeros(nv);
        if let Some(s) = soft {
            for o in 0..p {
                hessian[(m * nc + o, m * nc + o)] = 2.0 * s.l2;
                gradient_constant[m * nc + o] = s.l1;
            }
        }
        let mut gradient_state = DMatrix::zeros(nv, na);
        gradient_state
            .view_mut((0, 0), (m * nc, na))
            .copy_from(&(&phit_w * &f * 2.0));
        let mut gradient_reference = DMatrix::zeros(nv, nrho);
        gradient_reference
            .view_mut((0, 0), (m * nc, nrho))
            .copy_from(&(&phit_w * n_map * -2.0));

        // Constraint rows.
        struct Row {
            a: Vec<f64>,
            l: f64,
            u: f64,
            sx: Option<Vec<f64>>,
            srho: Option<Vec<f64>>,
            su: Option<usize>,
            info: RowInfo,
        }
        let mut list: Vec<Row> = Vec::new();
        // Input bounds (Eq. 43) on `u(k+j) = u(k-1) + sum_(l<=j) Δu(k+l)`, move bounds (Eq. 39) on
        // `Δu(k+j)`: one row per step and bounded channel.
        let bounds = [
            (&settings.input_bounds, RowKind::Input),
            (&settings.move_bounds, RowKind::Move),
        ];
        for (b, kind) in bounds {
            let Some(b) = b else { continue };
            let cumulative = kind == RowKind::Input;
            for j in 0..nc {
                for i in 0..m {
                    if b.min[i] == f64::NEG_INFINITY && b.max[i] == f64::INFINITY {
                        continue;
                    }
                    let mut a = vec![0.0; nv];
                    for l in (if cumulative { 0 } else { j })..=j {
                        a[l * m + i] = 1.0;
                    }
                    list.push(Row {
                        a,
                        l: b.min[i],
                        u: b.max[i],
                        sx: None,
                        srho: None,
                        su: cumulative.then_some(i),
                        info: RowInfo {
                            kind,
                            step: j,
                            channel: i,
                        },
                    });
                }
            }
        }
        if let Some(ob) = &settings.output_bounds {
            for i in 0..np {
                for o in 0..p {
                    let r = i * p + o;
                    let (lo, hi) = (ob.bounds.min[o], ob.bounds.max[o]);
                    if lo == f64::NEG_INFINITY && hi == f64::INFINITY {
                        continue;
                    }
                    let base: Vec<f64> = (0..nv)
                        .map(|c| if c < m * nc { phi[(r, c)] } else { 0.0 })
                        .collect();
                    let sx: Vec<f64> = (0..na).map(|c| -f[(r, c)]).collect();
                    let srho = ob
                        .relative_to_reference
                        .then(|| (0..nrho).map(|c| n_map[(r, c)]).collect::<Vec<f64>>());
                    let info = |kind| RowInfo {
                        kind,
                        step: i + 1,
                        channel: o,
                    };
                    if soft.is_some() {
                        if lo.is_finite() {
                            let mut a = base.clone();
                            a[m * nc + o] = 1.0;
                            list.push(Row {
                                a,
                                l: lo,
                                u: f64::INFINITY,
                                sx: Some(sx.clone()),
                                srho: srho.clone(),
                                su: None,
                                info: info(RowKind::OutputLowerSoft),
                            });
                        }
                        if hi.is_finite() {
                            let mut a = base.clone();
                            a[m * nc + o] = -1.0;
                            list.push(Row {
                                a,
                                l: f64::NEG_INFINITY,
                                u: hi,
                                sx: Some(sx.clone()),
                                srho: srho.clone(),
                                su: None,
                                info: info(RowKind::OutputUpperSoft),
                            });
                        }
                    } else {
                        list.push(Row {
                            a: base,
                            l: lo,
                            u: hi,
                            sx: Some(sx),
                            srho,
                            su: None,
                            info: info(RowKind::Output),
                        });
                    }
                }
            }
            if soft.is_some() {
                for o in 0..p {
                    let mut a = vec![0.0; nv];
                    a[m * nc + o] = 1.0;
                    list.push(Row {
                        a,
                        l: 0.0,
                        u: f64::INFINITY,
                        sx: None,
                        srho: None,
                        su: None,
                        info: RowInfo {
                            kind: RowKind::Slack,
                            step: 0,
                            channel: o,
                        },
                    });
                }
            }
        }
        let nr = list.len();
        let mut rows = DMatrix::zeros(nr, nv);
        let mut lower = DVector::zeros(nr);
        let mut upper = DVector::zeros(nr);
        let mut shift_state = DMatrix::zeros(nr, na);
        let mut shift_reference = DMatrix::zeros(nr, nrho);
        let mut shift_input = DMatrix::zeros(nr, m);
        let mut row_info = Vec::with_capacity(nr);
        for (k, r) in list.into_iter().enumerate() {
            for (c, v) in r.a.iter().enumerate() {
                rows[(k, c)] = *v;
            }
            lower[k] = r.l;
            upper[k] = r.u;
            if let Some(sx) = r.sx {
                for (c, v) in sx.iter().enumerate() {
                    shift_state[(k, c)] = *v;
                }
            }
            if let Some(sr) = r.srho {
                for (c, v) in sr.iter().enumerate() {
                    shift_reference[(k, c)] = *v;
                }
            }
            if let Some(i) = r.su {
                shift_input[(k, i)] = -1.0;
            }
            row_info.push(r.info);
        }
        Ok(Condensed {
            inputs: m,
            outputs: p,
            states: na,
            np,
            nc,
            reference_len: nrho,
            slacks,
            f,
            phi,
            reference_map: n_map.clone(),
            w_y,
            w_du,
            hessian,
            gradient_constant,
            gradient_state,
            gradient_reference,
            rows,
            lower,
            upper,
            shift_state,
            shift_reference,
            shift_input,
            row_info,
            gain,
            state_gain,
            reference_gain,
        })
    }

    /// Number of QP variables.
    pub fn variables(&self) -> usize {
        self.hessian.nrows()
    }

    /// Number of constraint rows.
    pub fn constraint_rows(&self) -> usize {
        self.rows.nrows()
    }

    /// Closed-loop matrix of the unconstrained law, `A − B K_x` (augmented coordinates).
    pub fn closed_loop(&self, aug: &Augmented) -> DMatrix<f64> {
        &aug.a - &aug.b * &self.state_gain
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::{linearize, two_link_arm::TwoLinkArm};
    use crate::mpc::model::DiscreteModel;
    use crate::mpc::reference::{Formulation, ReferenceModelKind};

    /// The arm's settings of Table 2 with other horizons, `ei`, and no bounds.
    pub(crate) fn settings(np: usize, nc: usize) -> MpcSettings {
        MpcSettings {
            prediction_horizon: np,
            control_horizon: nc,
            input_bounds: None,
            ..MpcSettings::table2(Formulation::Ei, ReferenceModelKind::PositionVelocity)
        }
    }

    /// `F` and `Φ` predict exactly what propagating the augmented model with the moves gives
    /// (Eq. 13 against Eq. 14), including the held input past `N_c`.
    #[test]
    fn prediction_matches_propagation() {
        let model =
            DiscreteModel::from_linearization(&linearize(&TwoLinkArm::default()), 1e-3).unwrap();
        let aug = model.augmented();
        let (np, nc) = (12, 3);
        let n = DMatrix::zeros(np, 1);
        let c = Condensed::new(&aug, &settings(np, nc), &n).unwrap();
        let x0 = DVector::from_row_slice(&[1e-3, -2e-3, 0.1, 0.05, 0.02]);
        let du = DVector::from_row_slice(&[0.01, -0.02, 0.005]);
        let yv = &c.f * &x0 + &c.phi * &du;
        let mut x = x0.clone();
        for i in 0..np {
            let d = if i < nc { du[i] } else { 0.0 };
            x = &aug.a * &x + &aug.b * d;
            assert!(((&aug.c * &x)[0] - yv[i]).abs() < 1e-14, "step {i}");
        }
    }

    /// The unconstrained law minimises the cost of Eq. 18: its gradient vanishes, and with
    /// `W_y = I` it is Eq. 37.
    #[test]
    fn gain_is_the_minimiser_of_eq_18() {
        let model =
            DiscreteModel::from_linearization(&linearize(&TwoLinkArm::default()), 1e-3).unwrap();
        let aug = model.augmented();
        let (np, nc) = (30, 4);
        let mut n = DMatrix::zeros(np, 1);
        n.fill(1.0);
        let mut s = settings(np, nc);
        s.terminal_weight = vec![7.0];
        let c = Condensed::new(&aug, &s, &n).unwrap();
        let x = DVector::from_row_slice(&[1e-3, -2e-3, 0.1, 0.05, 0.02]);
        let rho = DVector::from_row_slice(&[0.05]);
        let g = &c.gradient_state * &x + &c.gradient_reference * &rho;
        let v = c.hessian.clone().cholesky().unwrap().solve(&(-&g));
        let first = -&c.state_gain * &x + &c.reference_gain * &rho;
        assert!((v[0] - first[0]).abs() < 1e-12 * (1.0 + v[0].abs()));
        // the cost J(v) = (r - y)ᵀ W (r - y) + vᵀ R v is stationary at v
        let cost = |v: &DVector<f64>| {
            let e = &n * &rho - (&c.f * &x + &c.phi * v);
            let mut j = 0.0;
            for i in 0..np {
                j += c.w_y[i] * e[i] * e[i];
            }
            j + 50.0 * v.dot(v)
        };
        let j0 = cost(&v);
        for k in 0..nc {
            let mut dv = DVector::zeros(nc);
            dv[k] = 1e-4;
            assert!(cost(&(&v + &dv)) > j0 && cost(&(&v - &dv)) > j0);
        }
    }
}
