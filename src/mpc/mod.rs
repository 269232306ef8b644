//! Model predictive control with embedded reference dynamics (thesis Chapter 2, Eqs. 1-43).
//!
//! The method, step by step, and where each step lives:
//!
//! 1. [`DiscreteModel`], [`Augmented`] (module `model`): the plant linearised at its static equilibrium (Eqs. 2-4), discretised at the
//!    sample time by zero-order hold, with the exact matrix exponential of `[A B; 0 0]` (Eq. 5);
//!    the embedded integrator (Eqs. 6-11): augmented state `x = [Δx_d; y_d]`, input moves `Δu`.
//! 2. [`Condensed`] (module `condense`): prediction matrices `F`, `Φ` (Eqs. 13-16) for horizons `N_p`, `N_c`; the cost
//!    (Eqs. 17-18) with any diagonal `W_y = diag(Q, ..., Q, S)` and `W_Δu`; the reference over the
//!    horizon written as `r_v = N ρ` for the formulation's reference parameter `ρ`; the
//!    unconstrained law (Eq. 37 generalised to any `W_y`): `Δu_v = (Φᵀ W_y Φ + W_Δu)⁻¹ Φᵀ W_y
//!    (N ρ − F x)`; constraint rows (Eqs. 38-43, plus move and output bounds, soft output bounds
//!    with one slack per output and L1/L2 penalties) as a parametric QP whose gradient and bounds
//!    are affine in `(x, ρ, u(k−1))`.
//! 3. [`ReferencePlan`], [`Dmd`] (module `reference`): the three formulations: `ei` holds `r(k)` (Eq. 19), `erd` predicts the
//!    reference by an autonomous model `A_r, C_r` (Eqs. 20-36) fitted by Dynamic Mode
//!    Decomposition (Eq. 25, truncated SVD Eq. 32), `preview` uses the true future samples.
//! 4. [`Controller`]: one control step: gradient and bounds from the measurement, the QP solved
//!    for real (a 1-variable QP is an exact clamp; otherwise [`crate::numeric::qp`]), warm-started.
//! 5. [`simulate()`]: the closed loop on the true nonlinear plant (RK4 with substeps, ZOH input),
//!    encoders, filtered speed estimate, actuator lag, delay and input disturbances.
//! 6. [`design()`]: what a user needs to run the controller elsewhere: discrete and augmented
//!    models, gains, the parametric QP, the reference model, closed-loop poles and disk margins.

mod condense;
mod controller;
mod design;
mod model;
mod reference;
mod simulate;

pub use condense::{Condensed, RowInfo, RowKind};
pub use controller::{Controller, StepFailure, StepReport};
pub use design::{design, prepare, DiskMargin, MpcDesign, Prepared};
pub use model::{Augmented, DiscreteModel};
pub use reference::{Dmd, Formulation, PredictionError, ReferenceModelKind, ReferencePlan};
pub use simulate::{
    run, simulate, Disturbance, Initial, Metrics, Run, Sensors, SimulationSettings, SolveTime,
    TraceStep,
};

use crate::cancel::Stopped;
use crate::model::ModelError;
use crate::motion::{Law, Moves, Segment};
use crate::numeric::qp::{QpError, QpMethod};

/// Lower and upper bounds per channel (`±∞` allowed for a missing side).
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    /// Lower bound per channel.
    pub min: Vec<f64>,
    /// Upper bound per channel.
    pub max: Vec<f64>,
}

/// Penalties of the slack of soft output bounds: `l1 Σ ε + l2 Σ ε²`, one slack `ε ≥ 0` per output
/// shared by the whole horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftPenalty {
    /// Linear (exact-penalty) weight.
    pub l1: f64,
    /// Quadratic weight (positive: it keeps the QP strictly convex).
    pub l2: f64,
}

/// Bounds on the predicted outputs over the whole prediction horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputBounds {
    /// The bounds.
    pub bounds: Bounds,
    /// Bounds on `y − r` (the tracking error against the predicted reference) instead of `y`.
    pub relative_to_reference: bool,
    /// Soft bounds (slack penalties) or hard (`None`).
    pub soft: Option<SoftPenalty>,
}

/// Everything that defines the controller.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcSettings {
    /// Sample time `T_s` (s).
    pub sample_time: f64,
    /// How the reference enters the prediction.
    pub formulation: Formulation,
    /// State of the ERD reference model (used by `erd` only).
    pub reference_model: ReferenceModelKind,
    /// Truncation rank of the DMD (Eq. 32); `None`: the full pseudoinverse of Eq. 25.
    pub rank: Option<usize>,
    /// `N_p`.
    pub prediction_horizon: usize,
    /// `N_c` (`1 ≤ N_c ≤ N_p`).
    pub control_horizon: usize,
    /// Diagonal of `Q`, one entry per output.
    pub output_weight: Vec<f64>,
    /// Diagonal of the terminal weight `S`; Eq. 17 (default: `Q`).
    pub terminal_weight: Vec<f64>,
    /// Diagonal of `R`, one entry per input (positive).
    pub move_weight: Vec<f64>,
    /// Bounds on `u` (Eq. 38).
    pub input_bounds: Option<Bounds>,
    /// Bounds on `Δu` (Eq. 39).
    pub move_bounds: Option<Bounds>,
    /// Bounds on the predicted output.
    pub output_bounds: Option<OutputBounds>,
    /// QP solver of the constrained steps.
    pub qp_solver: QpMethod,
}

/// The arm task of Chapter 2's Figs. 4 and 10: one pick-place-pick cycle of the tip between
/// `∓(l1 + l2) sin 20°` (`l1 + l2` = 0.31 m), `task` seconds per move under the poly5 law, back
/// to back with no dwell (ERRATA item 14).
pub fn pick_place_cycle(task: f64) -> Moves {
    let x = 0.31 * 20f64.to_radians().sin();
    let mv = |to: f64| Segment::Move {
        to: vec![to],
        duration: task,
        law: Law::Poly5,
    };
    // Two moves of one coordinate from a finite start: always a valid reference.
    Moves::new(vec![-x], &[mv(x), mv(-x)]).expect("a valid two-move cycle")
}

/// Why a controller could not be designed or run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    /// The plant's parameters are invalid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A setting is out of range; `field` is its dotted request path (e.g. `controller.control_horizon`).
    #[error("{field}: {reason}")]
    Setting {
        /// Dotted path of the field.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// The unconstrained closed loop is not asymptotically stable.
    #[error("the unconstrained closed loop is unstable: spectral radius {spectral_radius:.6} >= 1; increase the prediction horizon or the move weight")]
    Unstable {
        /// Largest closed-loop pole magnitude.
        spectral_radius: f64,
    },
    /// A hard-constrained QP had no solution at a step.
    #[error("step {step} (t = {time} s): the hard constraints are infeasible ({constraint})")]
    Infeasible {
        /// Control step.
        step: usize,
        /// Its time (s).
        time: f64,
        /// Which constraint, in words (kind, horizon step, channel).
        constraint: String,
    },
    /// The QP solver failed at a step (iteration limit, numerical trouble).
    #[error("step {step} (t = {time} s): {error}")]
    Qp {
        /// Control step.
        step: usize,
        /// Its time (s).
        time: f64,
        /// The solver's error.
        error: QpError,
    },
    /// The simulated plant left the range of finite numbers.
    #[error("the simulation diverged at t = {time} s")]
    Diverged {
        /// Time (s).
        time: f64,
    },
    /// Deadline or cancellation.
    #[error(transparent)]
    Stopped(#[from] Stopped),
}

impl MpcError {
    /// A [`MpcError::Setting`].
    pub fn setting(field: impl Into<String>, reason: impl Into<String>) -> Self {
        MpcError::Setting {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl MpcSettings {
    /// Table 2 of thesis Chapter 2 (the arm): `T_s` 1 ms, `N_p` 140, `N_c` 1, `Q = S = 1`,
    /// `R = 50`, `|u| <= 0.4` N m, no move or output bounds, the dense active-set solver.
    pub fn table2(formulation: Formulation, reference_model: ReferenceModelKind) -> Self {
        MpcSettings {
            sample_time: 1e-3,
            formulation,
            reference_model,
            rank: None,
            prediction_horizon: 140,
            control_horizon: 1,
            output_weight: vec![1.0],
            terminal_weight: vec![1.0],
            move_weight: vec![50.0],
            input_bounds: Some(Bounds {
                min: vec![-0.4],
                max: vec![0.4],
            }),
            move_bounds: None,
            output_bounds: None,
            qp_solver: QpMethod::ActiveSet,
        }
    }

    /// Checks every setting against the plant's numbers of inputs and outputs.
    pub fn validate(&self, inputs: usize, outputs: usize) -> Result<(), MpcError> {
        if !(self.sample_time.is_finite() && self.sample_time > 0.0) {
            return Err(e("sample_time", "must be positive and finite"));
        }
        if self.prediction_horizon == 0 {
            return Err(e("controller.prediction_horizon", "must be at least 1"));
        }
        if self.control_horizon == 0 || self.control_horizon > self.prediction_horizon {
            return Err(e(
                "controller.control_horizon",
                format!(
                    "must be between 1 and the prediction horizon {}",
                    self.prediction_horizon
                ),
            ));
        }
        let weights = [
            (
                "controller.output_weight",
                &self.output_weight,
                outputs,
                false,
            ),
            (
                "controller.terminal_weight",
                &self.terminal_weight,
                outputs,
                false,
            ),
            ("controller.move_weight", &self.move_weight, inputs, true),
        ];
        for (field, w, len, positive) in weights {
            if w.len() != len {
                return Err(e(field, format!("needs {len} entries, has {}", w.len())));
            }
            if w.iter()
                .any(|v| !v.is_finite() || *v < 0.0 || (positive && *v == 0.0))
            {
                return Err(e(
                    field,
                    if positive {
                        "entries must be positive and finite"
                    } else {
                        "entries must be non-negative and finite"
                    },
                ));
            }
        }
        if self.output_weight.iter().all(|w| *w == 0.0)
            && self.terminal_weight.iter().all(|w| *w == 0.0)
        {
            return Err(e(
                "controller.output_weight",
                "at least one output weight must be positive",
            ));
        }
        let check_bounds = |field: &str, b: &Bounds, len: usize, contain_zero: bool| {
            for (name, v) in [("min", &b.min), ("max", &b.max)] {
                if v.len() != len {
                    return Err(e(
                        format!("{field}.{name}"),
                        format!("needs {len} entries, has {}", v.len()),
                    ));
                }
                if v.iter().any(|x| x.is_nan()) {
                    return Err(e(format!("{field}.{name}"), "entries must be numbers"));
                }
            }
            for i in 0..len {
                if b.min[i] > b.max[i] || b.min[i] == f64::INFINITY || b.max[i] == f64::NEG_INFINITY
                {
                    return Err(e(format!("{field}.min"), format!("entry {i} exceeds max")));
                }
                if contain_zero && !(b.min[i] <= 0.0 && b.max[i] >= 0.0) {
                    return Err(e(
                        format!("{field}.min"),
                        format!("entry {i}: the range must contain 0 (holding the input)"),
                    ));
                }
            }
            Ok(())
        };
        if let Some(b) = &self.input_bounds {
            check_bounds("controller.input_bounds", b, inputs, false)?;
        }
        if let Some(b) = &self.move_bounds {
            check_bounds("controller.move_bounds", b, inputs, true)?;
        }
        if let Some(o) = &self.output_bounds {
            check_bounds("controller.output_bounds", &o.bounds, outputs, false)?;
            if let Some(s) = o.soft {
                if !(s.l1.is_finite() && s.l1 >= 0.0) {
                    return Err(e(
                        "controller.output_bounds.soft.l1",
                        "must be non-negative and finite",
                    ));
                }
                if !(s.l2.is_finite() && s.l2 > 0.0) {
                    return Err(e(
                        "controller.output_bounds.soft.l2",
                        "must be positive and finite",
                    ));
                }
            }
        }
        if let Some(r) = self.rank {
            let nr = self.reference_model.states_per_output() * outputs;
            if r == 0 || r > nr {
                return Err(e("controller.rank", format!("must be between 1 and {nr}")));
            }
        }
        Ok(())
    }
}

/// Shorthand for [`MpcError::setting`].
fn e(field: impl Into<String>, reason: impl Into<String>) -> MpcError {
    MpcError::setting(field, reason)
}
