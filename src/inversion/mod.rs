//! Stable-inversion feedforward for underactuated, possibly nonminimum-phase plants (thesis
//! Chapter 6).
//!
//! Given a plant `M(z) z'' + b(z, z') = B(z) u` with `m < n` inputs and `m` outputs `y = h(z)`
//! ([`crate::model::Plant`], thesis Eqs. 100-101) and a twice-differentiable reference `y_des(t)`,
//! find `u(t)` that makes `y` track `y_des` causally, without pre-actuation:
//!
//! 1. **Partitioning** (`partition.rs`, Eqs. 102-105): `B_z = Q [B_A; 0]`, `q = Q^T z = [q_A; q_U]`.
//! 2. **Linearly combined output** (Eq. 108): `y ~ Gamma_A q_A + Gamma_U q_U`, from the output
//!    matrix of a linear plant (exact) or the output Jacobian at the equilibrium `z = 0`.
//! 3. **Internal dynamics** (Eqs. 110, 124, 129, 137): eliminating `q_A` with Eq. 109 from the
//!    unactuated rows gives `M_ID q_U'' + ... = ...`; its poles come from the linearisation about
//!    the equilibrium (`internal.rs`).
//! 4. **Output redefinition** (Eqs. 111-112): `Gamma_U` is replaced by `alpha Gamma_U` so that the
//!    internal dynamics is stable. `alpha` is given, or chosen as `(1 - alpha_margin)` times the
//!    largest value below which the internal dynamics is stable *and* RK4 at `step` integrates all of
//!    its poles without growth (`crate::numeric::rk4_amplification`). The thesis's `alpha = 0.99`
//!    for the feeder and the crane is this rule with the default margin 0.01. (For the arm the
//!    thesis scales its stability limit `Gamma_lim` instead of `Gamma_U`; its `alpha` is ours times
//!    `Gamma_U / Gamma_lim`, and [`AlphaChoice::stability_limit`] (in [`Feedforward::alpha`])
//!    reports the limit.)
//! 5. **Forward integration** of the stabilised, nonlinear internal dynamics (Eq. 112) by RK4 at `step`.
//!    For a linear plant the whole method is linear and is precomputed once per request
//!    (`linear.rs`: the RK4 step of the LTI internal dynamics as one matrix, `crate::numeric::LtiRk4`,
//!    and the algebraic part as another), the same numbers to round-off in milliseconds.
//! 6. **Exact algebraic inversion** (Eqs. 113-116): `q_A` from the true output map (closed form where
//!    the plant has one, Newton otherwise), `q_A'` and `q_A''` from its Jacobian (Eqs. 114-115), then
//!    `u = B_A^{-1} (M_AA q_A'' + M_AU q_U'' + b_A)`. [`InversionMode::Benchmark`] uses the linear
//!    combination (Eq. 109 with the redefined output) here too: the thesis's "benchmark I", the
//!    method of its references \[2\] and \[3\].
//! 7. **Verification** ([`verify`]): `u(t)` applied open-loop to the plant (the nonlinear model),
//!    simulated by RK4 with a finer step; max and RMS tracking error per output, the residual after
//!    the motion and, for two outputs, the contour error.
//!    Linear plants are stepped by the precomputed RK4 of their state `[z; z']`, in blocks.
//! 8. **Robustness** ([`robustness`]): the Monte Carlo study of Section 6.5.4.

mod feedforward;
mod internal;
mod linear;
pub mod noncausal;
mod noncausal_nonlinear;
mod partition;
pub mod robustness;
mod scratch;
pub mod verify;

#[cfg(test)]
mod golden;

pub use feedforward::{solve, Feedforward, InversionMode, Settings};
pub use internal::AlphaChoice;
pub(crate) use internal::{InternalDynamics, MassRank};
pub(crate) use partition::{Partition, PartitionedPlant};

use nalgebra::Complex;

use crate::model::ModelError;

/// Why a feedforward could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InversionError {
    /// The plant itself is invalid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The reference has a different number of outputs than the plant has inputs.
    #[error(
        "the reference has {reference} outputs, the plant has {inputs} inputs (they must be equal)"
    )]
    OutputCount {
        /// Outputs of the reference.
        reference: usize,
        /// Inputs of the plant.
        inputs: usize,
    },
    /// The input matrix does not have full column rank.
    #[error("the input matrix does not have full column rank")]
    RankDeficientInput,
    /// `Gamma_A` of the linearly combined output (Eq. 108) is singular.
    #[error("Gamma_A (the output's dependence on the actuated coordinates) is not invertible (reciprocal condition {rcond:e})")]
    GammaANotInvertible {
        /// Estimated reciprocal condition number.
        rcond: f64,
    },
    /// The given alpha leaves the internal dynamics unstable (or its mass matrix singular).
    #[error("alpha = {alpha} leaves the internal dynamics unstable: {} poles with positive real part", poles.len())]
    Unstable {
        /// The alpha given.
        alpha: f64,
        /// The unstable poles (empty if `M_ID` is singular: poles at infinity).
        poles: Vec<Complex<f64>>,
    },
    /// RK4 at `step` cannot integrate the internal dynamics for the given alpha.
    #[error("RK4 at step {step} s amplifies {} internal-dynamics poles at alpha = {alpha}; use a smaller step or alpha", poles.len())]
    StepTooLarge {
        /// The step.
        step: f64,
        /// The alpha.
        alpha: f64,
        /// The poles `lambda` with `|R(step lambda)| > 1`.
        poles: Vec<Complex<f64>>,
    },
    /// Even `alpha = 0` does not give stable internal dynamics integrable at `step`.
    #[error("no alpha in [0, 1] gives internal dynamics that are stable and integrable by RK4 at step {step} s")]
    NoStableAlpha {
        /// The step.
        step: f64,
    },
    /// No static equilibrium with the reference's initial output was found.
    #[error("no static equilibrium of the plant has the reference's initial output")]
    NoEquilibrium,
    /// The inverse output map (Eq. 113) has no solution at `time`.
    #[error("the output map cannot be inverted at t = {time} s (the reference is out of reach)")]
    InverseOutput {
        /// Time.
        time: f64,
    },
    /// The computation produced non-finite values at `time`.
    #[error("the computation diverged at t = {time} s")]
    Diverged {
        /// Time.
        time: f64,
    },
    /// The computation was stopped: its deadline passed or it was cancelled.
    #[error(transparent)]
    Stopped(#[from] crate::cancel::Stopped),
}
