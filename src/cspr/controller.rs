//! The collocated MPC on the cable tensions (thesis Section 4.3, Eqs. 74-96), in three
//! formulations:
//!
//! - `ei` (Chapter 4): state `[p'; p]`, Euler discretisation (Eq. 83), embedded integrator on the
//!   difference variables (Eqs. 84-88), cost on the tracking error and the tension variations
//!   (Eq. 91), reference held constant over the horizon (Eq. 92).
//! - `classic`: the benchmark of Section 4.4.2.3.2: the Euler model of Eq. 83 with the tensions
//!   themselves as decision variables, gravity as a known input, an input weight `R_u`, and the
//!   tension bounds (the tension-rate bound only with `classic_rate_bound`).
//! - `erd` (Chapter 5): the `ei` model with the reference over the horizon predicted by an
//!   autonomous model `x_r(k+1) = A_r x_r(k)` of `x_r = [p; p'; p'']` fitted by DMD (Eqs. 20-36).
//!
//! The input matrix depends on the pose only through the cable unit vectors: `B(p) = B_0 V(p)`.
//! With `V` frozen over the horizon, the condensed prediction matrix is exactly
//! `Theta(p) = Theta_0 (I_Nc ⊗ V(p))` (Eq. 90), so `Theta_0^T Theta_0`, `Theta_0^T F` and
//! `Theta_0^T F_des` are computed once and each control step costs a few 9 x 9 products.
//!
//! Constraints on every step of the control horizon: tension bounds `T_min <= u <= T_max`
//! (optionally tightened by the motor envelope, Chapter 5's time-varying bounds) and tension-rate
//! bounds `|u(k) - u(k-1)| <= rate dt`. The step-0 rate row has the same coefficients as the
//! step-0 tension row (`Delta u(k)` resp. `u(k)` itself), so the two are one row with the
//! intersection of their bounds: `6 N_c - 3` rows (15 for `N_c = 3`). Moves past `N_c` are zero and
//! the input is held, so no rows are built past the control horizon.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::robot::Robot;
use crate::mpc::Dmd;
use crate::numeric::qp::{Active, QpMethod, QpProblem, QpSolver};

/// MPC formulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formulation {
    /// Embedded integrator (Chapter 4).
    Ei,
    /// No integrator, tensions as decision variables, input weight (the Chapter 4 benchmark).
    Classic,
    /// Embedded integrator with embedded reference dynamics (Chapter 5).
    Erd,
}

impl Formulation {
    /// The wire name.
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Ei => "ei",
            Formulation::Classic => "classic",
            Formulation::Erd => "erd",
        }
    }
}

/// erd: what the move blocking holds past the control horizon `N_c`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ErdHold {
    /// The tensions (the increments `Delta u` past `N_c` are zero, Eqs. 37 and 40 of Chapter 2, as
    /// in `ei`): every predicted motion past `N_c` is an arc of constant tension. Chapter 2's
    /// reading; on the spiral it loses to MPC-EI (ERRATA item 22).
    Tension,
    /// The deviation `u - u_ref` from the tensions that make the prediction model follow the
    /// reference, `u_ref(k+j) = m V(p)^-1 (g - a_ref(k+j))` with `a_ref` from the DMD model
    /// (`V(p)` frozen as in the prediction): the increments of that deviation are the decision
    /// variables and are zero past `N_c`, so a held input still follows the previewed curve.
    /// The thesis does not print this (Chapter 5 is unpublished; ERRATA item 22); the default,
    /// since it is the reading under which Chapter 5's claim holds (ERD cuts MPC-EI's contour
    /// error on the spiral).
    #[default]
    ReferenceDeviation,
}

impl ErdHold {
    /// The wire name.
    pub fn name(self) -> &'static str {
        match self {
            ErdHold::Tension => "tension",
            ErdHold::ReferenceDeviation => "reference_deviation",
        }
    }
}

/// Motor torque envelope: `tau_peak` up to `base_speed`, then linear to zero at `max_speed`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorEnvelope {
    /// Peak torque (N m).
    pub peak_torque: f64,
    /// Speed up to which the peak torque is available (rad/s).
    pub base_speed: f64,
    /// Speed at which no torque is left (rad/s).
    pub max_speed: f64,
}

impl MotorEnvelope {
    /// Available torque magnitude at motor speed `w`.
    pub fn torque(&self, w: f64) -> f64 {
        let w = w.abs();
        if w <= self.base_speed {
            self.peak_torque
        } else if w >= self.max_speed {
            0.0
        } else {
            self.peak_torque * (self.max_speed - w) / (self.max_speed - self.base_speed)
        }
    }
}

/// Controller settings (Table 7 defaults; ERRATA item 18 for the weight sizes).
#[derive(Debug, Clone, PartialEq)]
pub struct MpcSettings {
    /// Formulation.
    pub formulation: Formulation,
    /// Sample time `dt` (s).
    pub sample_time: f64,
    /// Prediction horizon `N_p`.
    pub prediction_horizon: usize,
    /// Control horizon `N_c`.
    pub control_horizon: usize,
    /// Tension bounds `[T_min, T_max]` (N).
    pub tension_bounds: [f64; 2],
    /// Tension rate bound (N/s).
    pub tension_rate: f64,
    /// `R_Y = output_weight I_(3 N_p)`.
    pub output_weight: f64,
    /// `R_du = rate_weight I_(3 N_c)` (ei, erd).
    pub rate_weight: f64,
    /// `R_u = input_weight I_(3 N_c)` (classic).
    pub input_weight: f64,
    /// Motor envelope for the time-varying tension bounds (Chapter 5), if any.
    pub motor_envelope: Option<MotorEnvelope>,
    /// erd: samples of the reference each DMD fit sees, from the current step on (0: the whole
    /// path, one model).
    pub erd_window: usize,
    /// erd: singular values of the DMD snapshots below this fraction of the largest are cut
    /// (truncated DMD, Eqs. 22-32 with rank `r`), so that a short window's nearly dependent
    /// directions do not make the model extrapolate unstably.
    pub erd_rank_tolerance: f64,
    /// erd: what is held past the control horizon (default the tensions, as the thesis prints).
    pub erd_hold: ErdHold,
    /// classic: whether the tension-rate bound `|u(k) - u(k-1)| <= rate dt` applies; default false:
    /// the thesis presents that bound as a feature of the `Delta u` formulation (Section 4.3.3.4)
    /// and gives its benchmark the same horizons and a tuned `R_u` only (ERRATA item 20).
    pub classic_rate_bound: bool,
    /// QP solver: the dense active-set method (warm-started) or Clarabel.
    pub qp_method: QpMethod,
}

impl Default for MpcSettings {
    fn default() -> Self {
        MpcSettings {
            formulation: Formulation::Ei,
            sample_time: 2e-3,
            prediction_horizon: 120,
            control_horizon: 3,
            tension_bounds: [10.0, 200.0],
            tension_rate: 1000.0,
            output_weight: 1.0,
            rate_weight: 1e-3,
            input_weight: 5e-6,
            motor_envelope: None,
            erd_window: 0,
            erd_rank_tolerance: 1e-6,
            erd_hold: ErdHold::ReferenceDeviation,
            classic_rate_bound: false,
            qp_method: QpMethod::ActiveSet,
        }
    }
}

/// The autonomous reference model `x_r(k+1) = A_r x_r(k)`, `r = C_r x_r` with `x_r = [p; p'; p'']`.
#[derive(Debug, Clone)]
pub struct ReferenceModel {
    /// `A_r` (9 x 9), acting on the deviation `x_r - mean`.
    pub a: DMatrix<f64>,
    /// Mean of the snapshots' positions (speeds and accelerations have mean zero in the model).
    pub mean: [f64; 3],
}

impl ReferenceModel {
    /// The reference held at `p` over the horizon (`A_r = 0` on the deviation from `p`): what a
    /// window without motion (a rest) predicts.
    pub fn hold(p: [f64; 3]) -> Self {
        ReferenceModel {
            a: DMatrix::zeros(9, 9),
            mean: p,
        }
    }
}

/// DMD fit of the snapshots `x_r(k)` (Eqs. 22-32, by the mpc core's [`Dmd`]), truncated to the
/// singular values above `tolerance` times the largest.
///
/// The positions are fitted as deviations from their mean (mean-subtracted DMD): a linear map
/// cannot carry the constant offset of a path that is not centred on the origin. Snapshots without
/// motion (all equal) give the hold model.
pub fn fit_dmd(snapshots: &[[f64; 9]], tolerance: f64) -> Option<ReferenceModel> {
    let n = snapshots.len();
    if n < 3 {
        return None;
    }
    let mut mean = [0.0; 3];
    for s in snapshots {
        for i in 0..3 {
            mean[i] += s[i] / n as f64;
        }
    }
    let x = DMatrix::from_fn(9, n, |r, c| {
        snapshots[c][r] - if r < 3 { mean[r] } else { 0.0 }
    });
    if x.amax() < 1e-12 {
        return Some(ReferenceModel::hold(mean));
    }
    let dmd = Dmd::fit(&x, 3, None).ok()?;
    let smax = dmd.singular_values.first().copied().unwrap_or(0.0);
    let rank = dmd
        .singular_values
        .iter()
        .filter(|s| **s > tolerance * smax)
        .count()
        .max(1);
    let dmd = if rank < dmd.rank {
        Dmd::fit(&x, 3, Some(rank)).ok()?
    } else {
        dmd
    };
    let a = dmd.a_r;
    a.iter()
        .all(|v| v.is_finite())
        .then_some(ReferenceModel { a, mean })
}

/// `N_erd` (Eq. 36): block `i` is `C_r A_r^(i+1)`, `C_r = [I 0 0]`.
fn erd_matrix(model: &ReferenceModel, np: usize) -> DMatrix<f64> {
    let mut nerd = DMatrix::zeros(3 * np, 9);
    let mut pw = model.a.clone();
    for i in 0..np {
        nerd.view_mut((3 * i, 0), (3, 9))
            .copy_from(&pw.view((0, 0), (3, 9)));
        pw = &model.a * pw;
    }
    nerd
}

/// `ErdHold::ReferenceDeviation`: the reference-consistent tensions change the predicted
/// accelerations by `a_ref(k+j) - a_ref(k-1)` (the frozen `V(p)` cancels, and gravity with it),
/// which Eq. 90's embedded-integrator prediction turns into outputs through `Theta_acc`, the
/// condensing of acceleration increments over all `N_p` steps. With `a_ref(k+j) = C_a A_r^j x_r`
/// (`C_a = [0 0 I]`) that is `Y_ff = M x_r - Theta_acc,0 a_ref(k-1)`; this returns
/// `Theta_0^T M` from `Theta_0^T Theta_acc` (`t0acc`, 3 N_c x 3 N_p).
fn feedforward_matrix(t0acc: &DMatrix<f64>, model: &ReferenceModel, np: usize) -> DMatrix<f64> {
    let rows = t0acc.nrows();
    let mut out = DMatrix::zeros(rows, 9);
    // C_a A_r^(j-1) and C_a A_r^j, starting at j = 0 with C_a A_r^0 = C_a.
    let mut last = DMatrix::<f64>::zeros(3, 9);
    let mut now = DMatrix::<f64>::zeros(3, 9);
    for i in 0..3 {
        now[(i, 6 + i)] = 1.0;
    }
    for j in 0..np {
        let delta = &now - &last;
        out += t0acc.columns(3 * j, 3) * delta;
        last = now.clone();
        now = &now * &model.a;
    }
    out
}

/// `C_a A_r^j` for `j < count`: the model's reference accelerations over the control horizon.
fn acceleration_rows(model: &ReferenceModel, count: usize) -> Vec<DMatrix<f64>> {
    let mut now = DMatrix::<f64>::zeros(3, 9);
    for i in 0..3 {
        now[(i, 6 + i)] = 1.0;
    }
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        out.push(now.clone());
        now = &now * &model.a;
    }
    out
}

/// Precomputed prediction matrices and the per-step QP.
#[derive(Debug)]
pub struct TensionMpc {
    settings: MpcSettings,
    /// `Theta_0^T Theta_0` (3 N_c square).
    g0: DMatrix<f64>,
    /// `Theta_0^T F` (3 N_c x states).
    tf: DMatrix<f64>,
    /// `Theta_0^T F_des` (3 N_c x 3) or `Theta_0^T N_erd` (3 N_c x 9).
    tr: DMatrix<f64>,
    /// Classic: `Theta_0^T Gamma` (gravity over the horizon).
    tg: DVector<f64>,
    /// Constraint matrix (fixed): cumulative sums or differences, then identities.
    a: DMatrix<f64>,
    /// `Theta_0^T`, kept to re-project a new reference model.
    theta0t: DMatrix<f64>,
    /// `Theta_0^T F_des` (the mean position of an erd model is held over the horizon).
    tdes: DMatrix<f64>,
    /// erd: the model's mean position.
    mean: [f64; 3],
    /// End-effector mass (kg).
    mass: f64,
    /// `ErdHold::ReferenceDeviation`: `Theta_0^T Theta_acc` (3 N_c x 3 N_p), kept to re-project a
    /// new reference model (empty otherwise).
    t0acc: DMatrix<f64>,
    /// `ErdHold::ReferenceDeviation`: `Theta_0^T Theta_acc,0` (3 N_c x 3), the weight of
    /// `a_ref(k-1)`.
    tprev: DMatrix<f64>,
    /// `ErdHold::ReferenceDeviation`: `C_a A_r^j`, `j < N_c`.
    acc_rows: Vec<DMatrix<f64>>,
    /// The QP solver, its workspace and the last active set (warm start).
    solver: QpSolver,
    warm: Vec<Active>,
    qp: QpProblem,
}

/// What one control step needs.
#[derive(Debug, Clone)]
pub struct StepInput<'a> {
    /// Estimated position `p(k)`.
    pub p: Vector3<f64>,
    /// Estimated velocity `p'(k)`.
    pub v: Vector3<f64>,
    /// Estimated position and velocity at `k - 1`.
    pub p_prev: Vector3<f64>,
    /// Estimated velocity at `k - 1`.
    pub v_prev: Vector3<f64>,
    /// Tensions applied at `k - 1`.
    pub u_prev: Vector3<f64>,
    /// Reference state `[p; p'; p'']` at `k`.
    pub reference: [f64; 9],
    /// Reference acceleration at `k - 1` (erd with `ErdHold::ReferenceDeviation`).
    pub reference_acc_prev: Vector3<f64>,
    /// Tension bounds `[lo, hi]` on each of the `N_c` control steps.
    pub bounds: &'a [([f64; 3], [f64; 3])],
}

/// What one control step gives.
#[derive(Debug, Clone, Copy)]
pub struct StepOutput {
    /// Commanded tensions `u(k)` (N), within the step's bounds.
    pub tension: Vector3<f64>,
    /// Whether the QP was solved (otherwise the previous tensions, clamped to the bounds).
    pub solved: bool,
    /// Largest amount by which the solver's tension left its bounds before clamping (N).
    pub raw_violation: f64,
}

/// Constraint rows of the QP: `3 N_c` tension rows and `3 (N_c - 1)` rate rows (the step-0 rate
/// row coincides with the step-0 tension row and is merged into it).
fn constraint_rows(nc: usize) -> usize {
    6 * nc - 3
}

/// `A^k` products for the model, built once.
fn powers(a: &DMatrix<f64>, count: usize) -> Vec<DMatrix<f64>> {
    let mut out = Vec::with_capacity(count + 1);
    out.push(DMatrix::identity(a.nrows(), a.ncols()));
    for k in 1..=count {
        let next = &out[k - 1] * a;
        out.push(next);
    }
    out
}

/// The model matrices `(A, B_0, C)` of a formulation: Eq. 83 for classic, Eq. 88 for ei and erd,
/// with `B(p) = B_0 V(p)`.
pub fn model_matrices(
    formulation: Formulation,
    dt: f64,
    mass: f64,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    // Eq. 83: chi_d = [p'; p], A_d = I + dt A_c, B_d = dt B_c = [-dt/m V; 0], C_d = [0 I].
    let mut ad = DMatrix::<f64>::identity(6, 6);
    for i in 0..3 {
        ad[(3 + i, i)] = dt;
    }
    let mut bd0 = DMatrix::<f64>::zeros(6, 3);
    for i in 0..3 {
        bd0[(i, i)] = -dt / mass;
    }
    let mut cd = DMatrix::<f64>::zeros(3, 6);
    for i in 0..3 {
        cd[(i, 3 + i)] = 1.0;
    }
    if formulation == Formulation::Classic {
        return (ad, bd0, cd);
    }
    // Eq. 88: A = [A_d 0; C_d A_d I], B = [B_d; C_d B_d], C = [0 I].
    let mut a = DMatrix::<f64>::zeros(9, 9);
    a.view_mut((0, 0), (6, 6)).copy_from(&ad);
    a.view_mut((6, 0), (3, 6)).copy_from(&(&cd * &ad));
    for i in 0..3 {
        a[(6 + i, 6 + i)] = 1.0;
    }
    let mut b0 = DMatrix::<f64>::zeros(9, 3);
    b0.view_mut((0, 0), (6, 3)).copy_from(&bd0);
    b0.view_mut((6, 0), (3, 3)).copy_from(&(&cd * &bd0));
    let mut c = DMatrix::<f64>::zeros(3, 9);
    for i in 0..3 {
        c[(i, 6 + i)] = 1.0;
    }
    (a, b0, c)
}

/// Condensed prediction `Theta` (Eq. 90) of the input matrix `b`: block `(i, j)` is
/// `C A^(i-j) B` for `j < N_c - 1`; the last column sums the tail when the input is held
/// (`hold_last`, classic) and is `C A^(i-j) B` with the increments (ei, erd).
pub fn condense(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    np: usize,
    nc: usize,
    hold_last: bool,
) -> DMatrix<f64> {
    let pw = powers(a, np);
    let m = b.ncols();
    let mut theta = DMatrix::zeros(3 * np, m * nc);
    let cab: Vec<DMatrix<f64>> = (0..np).map(|k| c * &pw[k] * b).collect();
    for i in 0..np {
        for j in 0..nc.min(i + 1) {
            let block = if hold_last && j == nc - 1 {
                let mut s = DMatrix::zeros(3, m);
                for st in j..=i {
                    s += &cab[i - st];
                }
                s
            } else {
                cab[i - j].clone()
            };
            theta.view_mut((3 * i, m * j), (3, m)).copy_from(&block);
        }
    }
    theta
}

impl TensionMpc {
    /// Precompute for the robot's mass; `reference_model` is needed by `erd`.
    pub fn new(
        robot: &Robot,
        settings: MpcSettings,
        reference_model: Option<&ReferenceModel>,
    ) -> Self {
        let (np, nc, dt) = (
            settings.prediction_horizon,
            settings.control_horizon,
            settings.sample_time,
        );
        let classic = settings.formulation == Formulation::Classic;
        let (a, b0, c) = model_matrices(settings.formulation, dt, robot.end_effector_mass);
        let theta0 = condense(&a, &b0, &c, np, nc, classic);
        let pw = powers(&a, np);
        let n = a.nrows();
        let mut f = DMatrix::zeros(3 * np, n);
        for i in 0..np {
            f.view_mut((3 * i, 0), (3, n)).copy_from(&(&c * &pw[i + 1]));
        }
        let t0t = theta0.transpose();
        let g0 = &t0t * &theta0;
        let tf = &t0t * &f;
        // F_des (Eq. 92): the reference held over the horizon.
        let mut fdes = DMatrix::zeros(3 * np, 3);
        for i in 0..np {
            for k in 0..3 {
                fdes[(3 * i + k, k)] = 1.0;
            }
        }
        let tdes = &t0t * fdes;
        let deviation = settings.formulation == Formulation::Erd
            && settings.erd_hold == ErdHold::ReferenceDeviation;
        let (t0acc, tprev) = if deviation {
            // Acceleration increments enter the velocity rows as dt I: B_acc = -m B_0.
            let theta_acc = condense(&a, &(&b0 * -robot.end_effector_mass), &c, np, np, false);
            let t0acc = &t0t * &theta_acc;
            let tprev = t0acc.columns(0, 3).into_owned();
            (t0acc, tprev)
        } else {
            (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0))
        };
        let (tr, mean, acc_rows) = match (settings.formulation, reference_model) {
            (Formulation::Erd, Some(rm)) if deviation => (
                &t0t * erd_matrix(rm, np) - feedforward_matrix(&t0acc, rm, np),
                rm.mean,
                acceleration_rows(rm, nc),
            ),
            (Formulation::Erd, Some(rm)) => (&t0t * erd_matrix(rm, np), rm.mean, Vec::new()),
            _ => (tdes.clone(), [0.0; 3], Vec::new()),
        };
        let tg = if classic {
            // Gamma: gravity through B_gd = dt [I; 0] accumulated over the horizon.
            let mut bg = DMatrix::zeros(6, 3);
            for i in 0..3 {
                bg[(i, i)] = dt;
            }
            let g = DVector::from_vec(vec![0.0, 0.0, -robot.gravity]);
            let cabg: Vec<DVector<f64>> = (0..np).map(|k| &c * &pw[k] * &bg * &g).collect();
            let mut gamma = DVector::zeros(3 * np);
            let mut acc = DVector::zeros(3);
            for i in 0..np {
                acc += &cabg[i];
                // Y(i+1) gets sum_{s=0..i} C A^(i-s) B_g g = sum_{k=0..i} cabg[k].
                gamma.rows_mut(3 * i, 3).copy_from(&acc);
            }
            &t0t * gamma
        } else {
            DVector::zeros(3 * nc)
        };
        // Rows: the tensions of steps 0..N_c, then the rates of steps 1..N_c. The rate row of
        // step 0 is the unit row `e_k` of the step-0 tension row (in both variable sets), so it is
        // folded into that row's bounds (their intersection) instead of repeating it.
        let rows = constraint_rows(nc);
        let mut a_con = DMatrix::zeros(rows, 3 * nc);
        for j in 0..nc {
            for k in 0..3 {
                if classic {
                    a_con[(3 * j + k, 3 * j + k)] = 1.0;
                } else {
                    for i in 0..=j {
                        a_con[(3 * j + k, 3 * i + k)] = 1.0;
                    }
                }
                if j > 0 {
                    let r = 3 * nc + 3 * (j - 1) + k;
                    a_con[(r, 3 * j + k)] = 1.0;
                    if classic {
                        a_con[(r, 3 * (j - 1) + k)] = -1.0;
                    }
                }
            }
        }
        let method = settings.qp_method;
        TensionMpc {
            settings,
            g0,
            tf,
            tr,
            tg,
            a: a_con,
            theta0t: t0t,
            tdes,
            mean,
            mass: robot.end_effector_mass,
            t0acc,
            tprev,
            acc_rows,
            solver: QpSolver::new(method, 3 * nc, rows),
            warm: Vec::new(),
            qp: QpProblem::new(3 * nc, rows),
        }
    }

    /// Replace the reference model (erd with a moving DMD window): `Theta_0^T N_erd` again.
    pub fn set_reference_model(&mut self, model: &ReferenceModel) {
        let np = self.settings.prediction_horizon;
        self.tr = &self.theta0t * erd_matrix(model, np);
        if self.deviation() {
            self.tr -= feedforward_matrix(&self.t0acc, model, np);
            self.acc_rows = acceleration_rows(model, self.settings.control_horizon);
        }
        self.mean = model.mean;
    }

    /// The settings.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// Whether the decision variables are the increments of the deviation from the reference's
    /// tensions (erd with `ErdHold::ReferenceDeviation`).
    fn deviation(&self) -> bool {
        self.t0acc.nrows() > 0
    }

    /// `ErdHold::ReferenceDeviation`: the change `u_ref(k+j) - u_ref(k-1) =
    /// -m V^-1 (a_ref(k+j) - a_ref(k-1))` of the reference's tensions on each control step (zero
    /// otherwise, and where `V` is singular).
    fn feedforward(&self, v_mat: &Matrix3<f64>, input: &StepInput<'_>) -> Vec<Vector3<f64>> {
        let nc = self.settings.control_horizon;
        if !self.deviation() || self.acc_rows.len() != nc {
            return vec![Vector3::zeros(); nc];
        }
        let mut dev = DVector::from_column_slice(&input.reference);
        for i in 0..3 {
            dev[i] -= self.mean[i];
        }
        let lu = v_mat.lu();
        let m = self.mass;
        self.acc_rows
            .iter()
            .map(|row| {
                let a = row * &dev;
                let da = Vector3::new(a[0], a[1], a[2]) - input.reference_acc_prev;
                lu.solve(&(-m * da)).unwrap_or_else(Vector3::zeros)
            })
            .collect()
    }

    /// The QP of one step: Hessian and gradient with `Theta = Theta_0 (I ⊗ V)`.
    pub fn build_qp(&self, v_mat: &Matrix3<f64>, input: &StepInput<'_>) -> QpProblem {
        let ff = self.feedforward(v_mat, input);
        self.build_qp_with(v_mat, input, &ff)
    }

    /// [`Self::build_qp`] with the reference's tension changes `ff` of [`Self::feedforward`].
    fn build_qp_with(
        &self,
        v_mat: &Matrix3<f64>,
        input: &StepInput<'_>,
        ff: &[Vector3<f64>],
    ) -> QpProblem {
        let s = &self.settings;
        let nc = s.control_horizon;
        let classic = s.formulation == Formulation::Classic;
        let n = 3 * nc;
        let x: DVector<f64> = if classic {
            DVector::from_vec(vec![
                input.v.x, input.v.y, input.v.z, input.p.x, input.p.y, input.p.z,
            ])
        } else {
            let dv = input.v - input.v_prev;
            let dp = input.p - input.p_prev;
            DVector::from_vec(vec![
                dv.x, dv.y, dv.z, dp.x, dp.y, dp.z, input.p.x, input.p.y, input.p.z,
            ])
        };
        // Theta_0^T (Y_des - F x - Gamma); erd: Y_des = N_erd (x_r - mean) + F_des mean.
        let e = if s.formulation == Formulation::Erd && self.tr.ncols() == 9 {
            let mut dev = DVector::from_column_slice(&input.reference);
            for i in 0..3 {
                dev[i] -= self.mean[i];
            }
            let mean = DVector::from_column_slice(&self.mean);
            let e = &self.tr * dev + &self.tdes * mean - &self.tf * x - &self.tg;
            if self.deviation() {
                // Y_ff = M x_r - Theta_acc,0 a_ref(k-1), M folded into `tr`.
                e + &self.tprev * input.reference_acc_prev
            } else {
                e
            }
        } else {
            &self.tr * DVector::from_column_slice(&input.reference[..3]) - &self.tf * x - &self.tg
        };
        let mut h = DMatrix::zeros(n, n);
        let mut g = DVector::zeros(n);
        let vt = v_mat.transpose();
        for i in 0..nc {
            let ei = Vector3::new(e[3 * i], e[3 * i + 1], e[3 * i + 2]);
            let gi = -2.0 * s.output_weight * (vt * ei);
            g.rows_mut(3 * i, 3).copy_from(&gi);
            for j in 0..nc {
                let blk: Matrix3<f64> = self.g0.fixed_view::<3, 3>(3 * i, 3 * j).into_owned();
                let kb = vt * blk * v_mat * (2.0 * s.output_weight);
                h.view_mut((3 * i, 3 * j), (3, 3)).copy_from(&kb);
            }
        }
        let reg = if classic {
            s.input_weight
        } else {
            s.rate_weight
        };
        for i in 0..n {
            h[(i, i)] += 2.0 * reg;
        }
        let du = s.tension_rate * s.sample_time;
        let rows = constraint_rows(nc);
        let mut lower = DVector::zeros(rows);
        let mut upper = DVector::zeros(rows);
        for j in 0..nc {
            let (lo, hi) = input.bounds[j.min(input.bounds.len() - 1)];
            for k in 0..3 {
                let row = 3 * j + k;
                // Row 3j + k is u(k+j) - u(k-1) - ff_j (ei, erd; ff = 0 unless the deviation
                // from the reference's tensions is the variable), u(k+j) itself for classic.
                let shift = if classic {
                    0.0
                } else {
                    input.u_prev[k] + ff[j][k]
                };
                lower[row] = lo[k] - shift;
                upper[row] = hi[k] - shift;
                let rate_shift = if classic && j == 0 {
                    input.u_prev[k]
                } else if j == 0 {
                    -ff[0][k]
                } else {
                    // u(k+j) - u(k+j-1) = Delta u~(k+j) + ff_j - ff_(j-1).
                    ff[j - 1][k] - ff[j][k]
                };
                let (rate_lo, rate_hi) = if classic && !s.classic_rate_bound {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (-du + rate_shift, du + rate_shift)
                };
                if j == 0 {
                    // Same row as the tension row: intersect the bounds.
                    lower[row] = lower[row].max(rate_lo);
                    upper[row] = upper[row].min(rate_hi);
                } else {
                    lower[n + row - 3] = rate_lo;
                    upper[n + row - 3] = rate_hi;
                }
            }
        }
        QpProblem {
            h,
            g,
            a: self.a.clone(),
            l: lower,
            u: upper,
        }
    }

    /// One control step: solve the QP for the estimated pose and apply the first move.
    pub fn step(&mut self, v_mat: &Matrix3<f64>, input: &StepInput<'_>) -> StepOutput {
        let ff = self.feedforward(v_mat, input);
        self.qp = self.build_qp_with(v_mat, input, &ff);
        let (solved, x) = match self.solver.solve(&self.qp, &self.warm) {
            Ok(sol) => {
                self.warm.clone_from(&sol.active);
                (true, sol.x.clone())
            }
            Err(_) => {
                self.warm.clear();
                (false, DVector::zeros(3 * self.settings.control_horizon))
            }
        };
        let (lo, hi) = input.bounds[0];
        let classic = self.settings.formulation == Formulation::Classic;
        let du = if classic && !self.settings.classic_rate_bound {
            f64::INFINITY
        } else {
            self.settings.tension_rate * self.settings.sample_time
        };
        let mut raw = Vector3::zeros();
        for k in 0..3 {
            raw[k] = if classic {
                x[k]
            } else {
                input.u_prev[k] + ff[0][k] + x[k]
            };
        }
        let ok = solved && raw.iter().all(|v| v.is_finite());
        let mut out = Vector3::zeros();
        let mut violation: f64 = 0.0;
        for k in 0..3 {
            let target = if ok { raw[k] } else { input.u_prev[k] };
            // Rate bound first, then the tension bounds (which win when both cannot hold).
            let limited = target.clamp(input.u_prev[k] - du, input.u_prev[k] + du);
            let clamped = if lo[k] <= hi[k] {
                limited.clamp(lo[k], hi[k])
            } else {
                0.5 * (lo[k] + hi[k])
            };
            if ok {
                violation = violation.max((raw[k] - clamped).abs());
            }
            out[k] = clamped;
        }
        StepOutput {
            tension: out,
            solved: ok,
            raw_violation: violation,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cspr::robot::Robot;
    use crate::motion::Reference;

    /// `Theta(p) = Theta_0 (I ⊗ V(p))` against condensing `A`, `B(p) = B_0 V(p)` directly.
    #[test]
    fn condensing_once_equals_naive_condensing() {
        let robot = Robot::default();
        for formulation in [Formulation::Ei, Formulation::Classic] {
            let (a, b0, c) = model_matrices(formulation, 2e-3, robot.end_effector_mass);
            let classic = formulation == Formulation::Classic;
            let theta0 = condense(&a, &b0, &c, 40, 3, classic);
            for p in [Vector3::new(0.1, 0.2, -1.0), Vector3::new(-0.5, -0.3, -0.4)] {
                let v = robot.cables(&p).v;
                let vd = DMatrix::from_fn(3, 3, |r, c| v[(r, c)]);
                let b = &b0 * &vd;
                let naive = condense(&a, &b, &c, 40, 3, classic);
                let mut k = DMatrix::zeros(9, 9);
                for j in 0..3 {
                    k.view_mut((3 * j, 3 * j), (3, 3)).copy_from(&vd);
                }
                let fast = &theta0 * k;
                let err = (&naive - &fast).amax();
                assert!(err < 1e-15 * naive.amax().max(1e-12) + 1e-18, "{err}");
            }
        }
    }

    /// The DMD reference model's prediction over one horizon (Eq. 33, 120 steps of 2 ms) on the
    /// spiral of Test 3, against the true reference and against the held reference of `ei`
    /// (Eq. 92): one model of the whole path, and one fitted on the horizon ahead (`erd_window`
    /// 121). Printed with `--nocapture`.
    #[test]
    fn dmd_predicts_the_spiral_over_the_horizon() {
        let (path, timing) = crate::cspr::test3_spiral();
        let tr = crate::cspr::Trajectory3::new(&path, timing);
        let (dt, np) = (2e-3, 120);
        let steps = (tr.end_time() / dt).round() as usize + 1;
        let snaps: Vec<[f64; 9]> = (0..steps + np)
            .map(|k| {
                let [p, v, a] = tr.at((k as f64 * dt).min(tr.end_time()));
                [p.x, p.y, p.z, v.x, v.y, v.z, a.x, a.y, a.z]
            })
            .collect();
        let whole = fit_dmd(&snaps[..steps], 1e-6).unwrap();
        let predict = |m: &ReferenceModel, k: usize| -> f64 {
            let mut dev = DVector::from_column_slice(&snaps[k]);
            for i in 0..3 {
                dev[i] -= m.mean[i];
            }
            let mut worst: f64 = 0.0;
            for i in 1..=np {
                dev = &m.a * dev;
                let e = (0..3)
                    .map(|c| (dev[c] + m.mean[c] - snaps[k + i][c]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                worst = worst.max(e);
            }
            worst
        };
        let hold = |k: usize| -> f64 {
            (1..=np)
                .map(|i| {
                    (0..3)
                        .map(|c| (snaps[k][c] - snaps[k + i][c]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .fold(0.0, f64::max)
        };
        let (mut e_whole, mut e_window, mut e_hold): (f64, f64, f64) = (0.0, 0.0, 0.0);
        // Every 50 ms through the motion (1 s .. 13 s).
        for k in (500..6500).step_by(25) {
            e_whole = e_whole.max(predict(&whole, k));
            let window = fit_dmd(&snaps[k..k + np + 1], 1e-6).unwrap();
            e_window = e_window.max(predict(&window, k));
            e_hold = e_hold.max(hold(k));
        }
        println!(
            "spiral, worst position error over 120 steps: whole-path DMD {:.3} mm, \
             horizon DMD {:.3} mm, held reference {:.1} mm",
            e_whole * 1e3,
            e_window * 1e3,
            e_hold * 1e3
        );
        assert!(e_hold > 0.1, "{e_hold}");
        assert!(e_whole < 0.05 * e_hold, "{e_whole} vs {e_hold}");
        assert!(e_window < 1e-3, "{e_window}");
    }

    /// The embedded-integrator model of Eq. 88 predicts what Eq. 83 simulated step by step gives.
    #[test]
    fn embedded_integrator_prediction_matches_the_euler_model() {
        let robot = Robot::default();
        let (dt, m) = (2e-3, robot.end_effector_mass);
        let (a, b0, c) = model_matrices(Formulation::Ei, dt, m);
        let p = Vector3::new(0.0, 0.3, -1.0);
        let v = robot.cables(&p).v;
        let vd = DMatrix::from_fn(3, 3, |r, c| v[(r, c)]);
        let theta = condense(&a, &(&b0 * &vd), &c, 30, 3, false);
        let u_eq = robot.tensions_for(&p, &Vector3::zeros()).unwrap();
        // Previous step at rest, then increments du0, du1, du2.
        let du = [
            Vector3::new(1.0, -0.5, 0.3),
            Vector3::new(0.2, 0.1, -0.4),
            Vector3::new(-0.3, 0.0, 0.2),
        ];
        let mut pos = p;
        let mut vel = Vector3::new(0.1, 0.0, -0.05);
        let mut u = u_eq;
        let g = robot.gravity_vector();
        let x0 = DVector::from_vec(vec![
            0.0,
            0.0,
            0.0,
            vel.x * dt,
            vel.y * dt,
            vel.z * dt,
            p.x,
            p.y,
            p.z,
        ]);
        // chi_d(k-1) = [vel; p - vel dt] so that Delta chi_d = [0; vel dt].
        let mut f = DMatrix::zeros(90, 9);
        let pw = powers(&a, 30);
        for i in 0..30 {
            f.view_mut((3 * i, 0), (3, 9)).copy_from(&(&c * &pw[i + 1]));
        }
        let mut dus = DVector::zeros(9);
        for j in 0..3 {
            dus.rows_mut(3 * j, 3).copy_from(&du[j]);
        }
        let y = &f * x0 + &theta * dus;
        for i in 0..30 {
            if i < 3 {
                u += du[i];
            }
            let acc = g - v * u / m;
            pos += vel * dt;
            vel += acc * dt;
            let yi = Vector3::new(y[3 * i], y[3 * i + 1], y[3 * i + 2]);
            assert!((yi - pos).norm() < 1e-12, "step {i}: {yi} vs {pos}");
        }
    }
}
