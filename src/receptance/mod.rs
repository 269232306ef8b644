//! Receptance-based partial pole placement for vibrating systems with delayed measurements, with a
//! robustness margin (thesis Chapter 3).
//!
//! # The problem
//!
//! An N-DOF linear system `M q'' + D q' + K q = B u` (Eq. 50) is controlled by the rank-one state
//! feedback on *delayed* measurements (Eq. 51, sign convention of ERRATA item 2)
//!
//! ```text
//! u(t) = f^T q'(t - tau_f) + g^T q(t - tau_g).
//! ```
//!
//! The closed loop `(s^2 M + s (D - B f^T e^{-s tau_f}) + K - B g^T e^{-s tau_g}) q = 0` (Eq. 52) has
//! 2N primary roots and infinitely many latent ones. With the open-loop receptance
//! `H(s) = (s^2 M + s D + K)^-1` (Eq. 53), Sherman-Morrison (Eq. 55) turns the characteristic
//! equation into the scalar Eq. 56,
//!
//! ```text
//! 1 - (g e^{-s tau_g} + s f e^{-s tau_f})^T H(s) B = 0,
//! ```
//!
//! which is linear in `k = [f; g]`. Requiring it at `N_p` chosen poles gives Eq. 57, `G k = y`, one
//! complex row per pole split into a real row (`= 1`) and an imaginary row (`= 0`); its minimum-norm
//! solution `k0` and a basis `V` of its null space parametrise every gain that assigns the poles:
//! `k = k0 + V k_r` (Eqs. 58-59, [`ReceptancePlacement`]).
//!
//! The free `k_r` is chosen for robustness (Eq. 61): the Nyquist curve of the loop gain
//! `L(jw) = -(g e^{-jw tau_g} + jw f e^{-jw tau_f})^T H(jw) B` (Eq. 60 with the factor `jw` of
//! ERRATA item 3) must stay outside the circle of radius `1/Ms` around `-1` and must not encircle
//! it ([`NyquistCurve`], [`SearchSettings`]).
//!
//! Stability is certified independently of the Nyquist test by the rightmost roots of the
//! delayed closed loop ([`DelayEquation`]: Chebyshev collocation of the infinitesimal generator, then
//! Newton on the characteristic matrix), and the impulse response is obtained by integrating the
//! delay equation with its history ([`impulse_response`]).
//!
//! Only the receptances `H(s) B` enter the design, so the plant may be given as matrices or as a
//! modal model (poles and residue vectors of `H(s) B`), see [`ReceptancePlant`].
#![allow(non_snake_case)]

mod design;
mod model;
mod nyquist;
mod placement;
mod search;
mod simulate;
mod spectrum;

pub use design::{
    analyze, design, Analysis, AnalysisSettings, Design, DesignSettings, DesignStatus, NotMetReason,
};
pub(crate) use design::{DEFAULT_FREQUENCY_FACTOR, DEFAULT_FREQUENCY_POINTS};
pub use model::{ModalSystem, ReceptancePlant, SecondOrderSystem, StateSpace};
pub use nyquist::{FrequencyGrid, NyquistCurve};
pub use placement::ReceptancePlacement;
pub use search::{Objective, SearchOutcome, SearchSettings, Termination};
pub use simulate::{impulse_response, ImpulseResponse, ImpulseSettings};
pub use spectrum::{CharacteristicRoot, DelayEquation, SpectrumSettings};

/// Complex numbers of the receptance method.
pub type C64 = nalgebra::Complex<f64>;

/// Delays of the velocity and displacement measurements (`tau_f`, `tau_g` of Eq. 51), in seconds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Delays {
    /// `tau_f`: delay of the velocity measurement.
    pub velocity: f64,
    /// `tau_g`: delay of the displacement measurement.
    pub displacement: f64,
}

impl Delays {
    /// Both delays; negative or non-finite delays are an error.
    pub fn new(velocity: f64, displacement: f64) -> Result<Self, ReceptanceError> {
        for (which, v) in [("velocity", velocity), ("displacement", displacement)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ReceptanceError::NegativeDelay { which, value: v });
            }
        }
        Ok(Delays {
            velocity,
            displacement,
        })
    }
}

/// Velocity and displacement gains `f` and `g` of Eq. 51 (one entry per coordinate).
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    /// `f`: gains on the delayed velocities.
    pub velocity: nalgebra::DVector<f64>,
    /// `g`: gains on the delayed displacements.
    pub displacement: nalgebra::DVector<f64>,
}

impl Gains {
    /// Split the stacked `k = [f; g]` of Eq. 57.
    pub fn from_stacked(k: &nalgebra::DVector<f64>) -> Self {
        let n = k.len() / 2;
        Gains {
            velocity: k.rows(0, n).into_owned(),
            displacement: k.rows(n, n).into_owned(),
        }
    }

    /// The stacked `k = [f; g]` of Eq. 57.
    pub(crate) fn stacked(&self) -> nalgebra::DVector<f64> {
        let n = self.velocity.len();
        let mut k = nalgebra::DVector::zeros(2 * n);
        k.rows_mut(0, n).copy_from(&self.velocity);
        k.rows_mut(n, n).copy_from(&self.displacement);
        k
    }
}

/// Why a receptance problem cannot be set up. Each variant names the offending input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReceptanceError {
    /// A matrix of the plant has the wrong shape.
    #[error("{matrix} must be {expected}x{expected}, is {rows}x{cols}")]
    Shape {
        /// `mass`, `damping` or `stiffness`.
        matrix: &'static str,
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
        /// N, the number of coordinates.
        expected: usize,
    },
    /// The input column does not have one entry per coordinate.
    #[error("input must have {expected} entries (one per coordinate), has {len}")]
    InputLength {
        /// Entries given.
        len: usize,
        /// N.
        expected: usize,
    },
    /// The input column is zero: nothing can be controlled.
    #[error("input must not be zero")]
    ZeroInput,
    /// A plant entry is NaN or infinite.
    #[error("{what} must be finite")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// The mass matrix differs from its transpose.
    #[error("mass must be symmetric: entry ({row}, {col}) differs from ({col}, {row}) by {difference:e}")]
    MassNotSymmetric {
        /// Row of the worst entry.
        row: usize,
        /// Column of the worst entry.
        col: usize,
        /// The difference.
        difference: f64,
    },
    /// The mass matrix is not positive definite.
    #[error("mass must be positive definite")]
    MassNotPositiveDefinite,
    /// An open-loop pole on the imaginary axis: the Nyquist test of the loop gain is undefined.
    #[error("the open-loop system has a pole on the imaginary axis ({re} + {im}j); the Nyquist test needs none")]
    OpenLoopPoleOnImaginaryAxis {
        /// Real part.
        re: f64,
        /// Imaginary part.
        im: f64,
    },
    /// A modal model whose residue vectors do not sum to zero is not a second-order receptance.
    #[error("the residue vectors must sum to zero (H(s)B of a second-order system falls as 1/s^2); their sum has norm {norm:e}")]
    ResiduesDoNotSumToZero {
        /// Norm of the sum relative to the sum of norms.
        norm: f64,
    },
    /// A modal model with a real pole whose residue is not real.
    #[error("modal pole {index} is real, so its residue vector must be real")]
    ComplexResidueOfRealPole {
        /// Index of the pole.
        index: usize,
    },
    /// A modal model's residue vector has the wrong length.
    #[error("residue {index} must have {expected} entries, has {len}")]
    ResidueLength {
        /// Index of the residue.
        index: usize,
        /// Entries given.
        len: usize,
        /// N.
        expected: usize,
    },
    /// A modal model without poles.
    #[error("a modal model needs at least one pole")]
    NoModes,
    /// A delay is negative or not finite.
    #[error("the {which} delay must be zero or positive, is {value}")]
    NegativeDelay {
        /// `velocity` or `displacement`.
        which: &'static str,
        /// The value given.
        value: f64,
    },
    /// No pole to assign.
    #[error("at least one pole must be requested")]
    NoPoles,
    /// A requested pole is not in the open left half-plane.
    #[error("requested pole {index} ({re} + {im}j) must have a negative real part")]
    PoleNotStable {
        /// Index of the pole.
        index: usize,
        /// Real part.
        re: f64,
        /// Imaginary part.
        im: f64,
    },
    /// A requested pole (or its conjugate) is requested twice.
    #[error(
        "requested pole {index} repeats pole {first} (each pole stands for its conjugate pair)"
    )]
    RepeatedPole {
        /// Index of the repetition.
        index: usize,
        /// Index of the first occurrence.
        first: usize,
    },
    /// More poles (counting conjugates) than the 2N gains can assign.
    #[error("{count} poles (counting conjugates) requested; at most 2N = {max} can be assigned")]
    TooManyPoles {
        /// Poles requested, conjugates counted.
        count: usize,
        /// 2N.
        max: usize,
    },
    /// A requested pole is an open-loop pole: the receptance does not exist there.
    #[error("requested pole {index} is the open-loop pole {re} + {im}j, where the receptance H(s)B does not exist")]
    PoleIsOpenLoopPole {
        /// Index of the requested pole.
        index: usize,
        /// Real part of the open-loop pole.
        re: f64,
        /// Imaginary part of the open-loop pole.
        im: f64,
    },
    /// The equations of Eq. 57 are dependent and inconsistent: the poles cannot be assigned.
    #[error("the requested poles cannot be assigned: Eq. 57 has rank {rank} for {equations} equations and no solution")]
    NotAssignable {
        /// Numerical rank of G.
        rank: usize,
        /// Number of real equations.
        equations: usize,
    },
    /// The target Ms is not above 1.
    #[error("the maximum sensitivity must be greater than 1, is {value}")]
    InvalidMaxSensitivity {
        /// The value given.
        value: f64,
    },
    /// A gain vector has the wrong length.
    #[error("{which} gains must have {expected} entries, have {len}")]
    GainLength {
        /// `velocity` or `displacement`.
        which: &'static str,
        /// Entries given.
        len: usize,
        /// N.
        expected: usize,
    },
    /// A setting is out of its range.
    #[error("{setting}: {message}")]
    Setting {
        /// Name of the setting.
        setting: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The QR iteration for the open-loop poles did not converge (a matrix too ill-conditioned).
    #[error("the eigenvalues of the plant's first-order form could not be computed (the QR iteration did not converge)")]
    EigenvaluesFailed,
    /// A delay so long against the plant's frequencies that the delayed loop's phase turns more
    /// than `MAX_DELAY_PHASE` over them: the Nyquist curve cannot be traced nor the spectrum
    /// resolved, and the method says nothing useful.
    #[error("a {which} delay of {value} s against frequencies up to {frequency} rad/s turns the loop's phase by {phase:.3e} rad, more than {MAX_DELAY_PHASE:e}: the receptance method is meaningless at that scale (at most {max:.4e} s here; check the units)")]
    DelayTooLong {
        /// `velocity` or `displacement`.
        which: &'static str,
        /// The delay (s).
        value: f64,
        /// The largest frequency of the problem (rad/s).
        frequency: f64,
        /// `value * frequency`.
        phase: f64,
        /// The longest delay accepted here (s).
        max: f64,
    },
    /// The plant's modes are faster than `MAX_FREQUENCY`.
    #[error("the plant has modes at {frequency:.4e} rad/s, above {MAX_FREQUENCY:e} rad/s: outside the scale the receptance method is computed at (check the units)")]
    FrequencyOutOfScale {
        /// The largest open-loop pole modulus (rad/s).
        frequency: f64,
    },
    /// The receptance `H(jw)B` is not finite at a frequency (values out of floating-point range).
    #[error("the receptance H(jw)B is not finite at w = {frequency} rad/s: the system's numbers are out of floating-point range")]
    ReceptanceNotFinite {
        /// The frequency (rad/s).
        frequency: f64,
    },
    /// The Nyquist curve turns too fast to trace within `nyquist::MAX_EVALUATIONS` evaluations.
    #[error("the Nyquist curve turns too fast to trace (more than {evaluations} evaluations): the delays are too long for the plant's frequencies")]
    NyquistUnresolved {
        /// Evaluations spent.
        evaluations: usize,
    },
    /// The computation was stopped: its deadline passed or it was cancelled.
    #[error(transparent)]
    Stopped(#[from] crate::cancel::Stopped),
}

/// Largest phase (rad) a delay may add over the problem's frequencies: `tau * w_max`.
pub(crate) const MAX_DELAY_PHASE: f64 = 1e4;
/// Largest open-loop pole modulus (rad/s) the method is computed for.
pub(crate) const MAX_FREQUENCY: f64 = 1e6;

impl Delays {
    /// Refuse delays whose phase `tau * frequency` over the problem's largest frequency exceeds
    /// [`MAX_DELAY_PHASE`] (before any work: such a problem cannot be traced nor meaningful).
    pub(crate) fn check_scale(&self, frequency: f64) -> Result<(), ReceptanceError> {
        let frequency = if frequency.is_finite() && frequency > 0.0 {
            frequency
        } else {
            return Ok(());
        };
        for (which, value) in [
            ("velocity", self.velocity),
            ("displacement", self.displacement),
        ] {
            let phase = value * frequency;
            if phase > MAX_DELAY_PHASE {
                return Err(ReceptanceError::DelayTooLong {
                    which,
                    value,
                    frequency,
                    phase,
                    max: MAX_DELAY_PHASE / frequency,
                });
            }
        }
        Ok(())
    }
}

/// Refuse plants whose modes are faster than [`MAX_FREQUENCY`] (or not finite).
pub(crate) fn check_frequency_scale(plant: &ReceptancePlant) -> Result<(), ReceptanceError> {
    let frequency = plant.frequency_scale();
    if !(frequency.is_finite() && frequency <= MAX_FREQUENCY) {
        return Err(ReceptanceError::FrequencyOutOfScale { frequency });
    }
    Ok(())
}

#[cfg(test)]
mod golden;
