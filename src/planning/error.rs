//! Why a crane plan cannot be computed, with the values a client needs to fix the request. The
//! HTTP layer maps each variant to the JSON pointer of the field at fault.

use nalgebra::Complex;

use crate::cancel::Stopped;
use crate::crane_sim::SimError;

/// Peak load acceleration (in g) above which a divergence is blamed on the motion, not the step.
pub(crate) const AGGRESSIVE_ACCELERATION: f64 = 0.05;

/// Why planning (or its verification) stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanningError {
    /// The stabilised internal dynamics (Eq. 151) blew up. Away from the vertical, the fast swing
    /// mode of Eq. 151 is slow (its effective mass `m h^2 (sin^2 theta + (1 - beta) cos^2 theta)`
    /// grows with the swing angle that the load's acceleration demands, about `atan(a / g)`), so
    /// an aggressive motion excites it, and the next pass through the vertical, where that mass
    /// collapses (ERRATA 11), whips it up. Lengthening the motion lowers `a / g`; a smaller step
    /// helps only where the integrator was the limit ([`PlanningError::blames_motion`]).
    #[error("the internal dynamics diverged at t = {t:.4} s; {}", diverged_advice(*.peak_reference_acceleration, *.gravity, *.cable_length))]
    Diverged {
        /// Time of the last finite state (s).
        t: f64,
        /// Peak load-reference acceleration up to then (m/s^2).
        peak_reference_acceleration: f64,
        /// Gravity of the crane (m/s^2).
        gravity: f64,
        /// Cable length of the crane (m).
        cable_length: f64,
    },
    /// A given beta is stable, but RK4 at the step cannot integrate its internal dynamics
    /// (Section 7.2.2: numerical stability).
    #[error("beta = {beta} is stable, but RK4 at step {step} s cannot integrate its internal dynamics (pole {:.1}{:+.1}i, amplification {amplification:.3} > 1); {}", .pole.re, .pole.im, match .bound {
        Some(b) => format!("choose beta <= {b:.6} or a smaller step"),
        None => "choose a smaller step".into(),
    })]
    NotIntegrable {
        /// The given beta.
        beta: f64,
        /// The RK4 step (s).
        step: f64,
        /// The first pole of the linearised internal dynamics.
        pole: Complex<f64>,
        /// RK4's amplification factor of the worst pole.
        amplification: f64,
        /// The largest beta within the default RK4 margin, if any.
        bound: Option<f64>,
    },
    /// No beta in (0, 1) is integrated stably at this step.
    #[error("the step is too large for the swing dynamics of this crane: no beta in (0, 1) is integrated stably")]
    StepTooLarge,
    /// The verification simulation failed.
    #[error(transparent)]
    Simulation(#[from] SimError),
    /// Deadline or cancellation.
    #[error(transparent)]
    Stopped(#[from] Stopped),
    /// A reference table that does not cover the plan's half steps (a defect of the caller).
    #[error("the reference table does not match the plan's step and length")]
    TableMismatch,
}

impl PlanningError {
    /// For [`PlanningError::Diverged`]: whether the motion is too aggressive (the timing is at
    /// fault) rather than beta or the step.
    pub fn blames_motion(&self) -> bool {
        match self {
            PlanningError::Diverged {
                peak_reference_acceleration,
                gravity,
                ..
            } => peak_reference_acceleration / gravity > AGGRESSIVE_ACCELERATION,
            _ => false,
        }
    }
}

fn diverged_advice(peak_acceleration: f64, gravity: f64, cable_length: f64) -> String {
    let ratio = peak_acceleration / gravity;
    if ratio > AGGRESSIVE_ACCELERATION {
        format!(
            "the load reference accelerates up to {peak_acceleration:.3} m/s^2 ({ratio:.2} g) \
             before then, too fast for the stabilised swing dynamics of a {cable_length:.3} m cable: \
             lengthen the motion (1.4 times as long halves the acceleration)"
        )
    } else {
        "choose a smaller beta or a smaller step".to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn divergence_blames_the_motion_only_when_it_is_aggressive() {
        let e = |a: f64| PlanningError::Diverged {
            t: 1.25,
            peak_reference_acceleration: a,
            gravity: 9.81,
            cable_length: 0.5,
        };
        assert!(e(2.0).blames_motion());
        assert!(e(2.0).to_string().contains("lengthen the motion"));
        assert!(!e(0.1).blames_motion());
        assert!(e(0.1)
            .to_string()
            .ends_with("choose a smaller beta or a smaller step"));
        assert!(e(0.1)
            .to_string()
            .starts_with("the internal dynamics diverged at t = 1.2500 s"));
    }

    #[test]
    fn not_integrable_states_the_bound() {
        let e = PlanningError::NotIntegrable {
            beta: 0.999999,
            step: 0.01,
            pole: Complex::new(-1.0, 300.0),
            amplification: 1.5,
            bound: Some(0.99),
        };
        let s = e.to_string();
        assert!(
            s.contains("pole -1.0+300.0i") && s.contains("choose beta <= 0.990000"),
            "{s}"
        );
    }
}
