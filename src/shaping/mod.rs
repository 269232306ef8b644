//! Input shaping: impulse sequences that, convolved with a command, cancel the residual vibration
//! of a lightly damped mode, and their application to any motion reference.
//!
//! The thesis (Chapter 7, Section 7.3.1) benchmarks its crane planner against the Zero-Vibration
//! (ZV) shaper of Singer and Seering and against the unshaped command (`q_A^ref = y^ref`); Tables
//! 11-14 report the measured errors. This module provides that shaper and its robust relatives so
//! that the comparison can be computed for any crane and path:
//!
//! - a mode is `x'' + 2 zeta omega_n x' + omega_n^2 x = omega_n^2 u`, `omega_d = omega_n sqrt(1 - zeta^2)`;
//! - a shaper is a sequence of impulses `A_i delta(t - t_i)`, `t_1 = 0`, `sum A_i = 1`, so that the
//!   shaped command `sum A_i u(t - t_i)` reaches the same final value as `u`;
//! - its residual vibration (Singer and Seering 1990, Eq. 3) at frequency `omega` and damping `zeta`,
//!   relative to a single unit impulse, is
//!   `V = exp(-zeta omega t_N) sqrt(C^2 + S^2)`, `C = sum A_i exp(zeta omega t_i) cos(omega_d t_i)`,
//!   `S = sum A_i exp(zeta omega t_i) sin(omega_d t_i)` (`residual_vibration`);
//! - the shaped reference is `sum A_i y(t - t_i)`, exact in position, velocity and acceleration
//!   (`ShapedReference`); the crane benchmark sends it to the platform, per axis.
//!
//! Shapers ([`ShaperKind`], designed by [`Shaper::design`]):
//!
//! | kind (wire name) | impulses | source |
//! |---|---|---|
//! | ZV (`zv`) | 2, `[1, K] / (1 + K)` at `[0, T_d/2]`, `K = exp(-zeta pi / sqrt(1 - zeta^2))` | Singer, Seering, *Preshaping command inputs to reduce system vibration*, J. Dyn. Sys. Meas. Control 112 (1990) 76-82 |
//! | ZVD (`zvd`) | 3, `[1, 2K, K^2] / (1 + K)^2` at `[0, T_d/2, T_d]` | same |
//! | MZV (`mzv`) | 3, `[a, (sqrt 2 - 1) K, a K^2]`, `a = 1 - 1/sqrt 2`, at `[0, 3 T_d/8, 3 T_d/4]`, `K = exp(-0.75 zeta pi / sqrt(1 - zeta^2))` | Klipper's `mzv` (`klippy/extras/shaper_defs.py`) |
//! | ZV3 (`zv3`) | 3, `[1, M, M^2] / (1 + M + M^2)` at `[0, T_d/3, 2 T_d/3]`, `M = exp(-2 pi zeta / (3 sqrt(1 - zeta^2)))` | three equal impulses 120 degrees apart when undamped (tiptrack's `mzv` before 0.2) |
//! | EI (`ei`) | 3, Singhose's fits in `V` and `zeta` | Singhose, Seering, Singer, *Input shaping for vibration reduction with specified insensitivity to modeling errors*, Japan-USA Symp. Flexible Automation (1996) |
//! | 2-hump EI (`2hump_ei`, alias `ei2`) | 4 | Singhose, Porter, Tuttle, Singer, *Vibration reduction using multi-hump input shapers*, J. Dyn. Sys. Meas. Control 119 (1997) 320-326: undamped closed form, damped fits for `V` = 5 % |
//! | 3-hump EI (`3hump_ei`, alias `ei3`) | 5 | same |
//!
//! `T_d = 2 pi / omega_d` is the damped period. The names, formulas and damping ranges are
//! Klipper's, and for `V` = 5 % (Klipper's only tolerance) every shaper equals Klipper's to
//! rounding (tested against the output of its `shaper_defs.py`): a shaper tuned for a 3D printer
//! is the same shaper here. ZV3 follows from requiring the three damped impulse vectors
//! `A_i exp(zeta omega_n t_i)` 120 degrees apart to be equal, the only way they sum to zero.
//!
//! Klipper assumes a damping ratio of 0.1 ([`KLIPPER_DAMPING_RATIO`]) when none is measured;
//! tiptrack's endpoints say which damping they default to (the crane endpoints: the crane's
//! linearised pendulum).
//!
//! The EI family trades a small residual vibration at the design frequency for a much wider band of
//! frequencies with vibration below a tolerance `V` (`DEFAULT_TOLERANCE` = 5 %). With damping,
//! their impulses come from curve fits published by Singhose et al.; the fits hold only over a
//! damping range, and the hump fits only for `V` = 5 %, so a design outside them is rejected
//! ([`ShapingError`]) rather than extrapolated. At zero damping and `V` = 5 % the fits are used as
//! Klipper uses them (within 1e-3 of the exact undamped shapers); at zero damping and another `V`
//! the exact undamped closed forms are used.
//!
//! Multi-mode shaping convolves one shaper per mode (`Shaper::convolve`); the residual vibration
//! of the product at each mode is the product of the factors' (`MAX_MODES` modes at most).

mod crane;
#[cfg(test)]
mod properties;
mod sampling;
mod sensitivity;
mod shaped;
mod shaper;

pub(crate) use crane::shaped_plan;
pub(crate) use sampling::sampling_warnings;
pub(crate) use sensitivity::residual_vibration;
pub use sensitivity::{sensitivity_curve, SensitivityCurve};
pub(crate) use shaped::ShapedReference;
pub use shaper::{Impulse, Mode, Shaper, ShaperKind, KLIPPER_DAMPING_RATIO, MAX_TOLERANCE};
pub(crate) use shaper::{DEFAULT_TOLERANCE, MAX_MODES};

/// Why a shaper cannot be designed or applied. Every variant says which value is wrong and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapingError {
    /// The natural frequency must be finite and positive.
    #[error("natural frequency {frequency} rad/s must be finite and positive")]
    FrequencyNotPositive {
        /// The rejected value, rad/s.
        frequency: f64,
    },
    /// The damping ratio is outside the range where the shaper's closed form (or fit) holds.
    #[error("damping ratio {damping_ratio} is outside [{min}, {max}] for the {kind} shaper")]
    DampingOutOfRange {
        /// Shaper name.
        kind: &'static str,
        /// The rejected value.
        damping_ratio: f64,
        /// Smallest admitted value.
        min: f64,
        /// Largest admitted value (exclusive for the underdamped bound 1).
        max: f64,
    },
    /// The vibration tolerance of an EI-family shaper is outside the fitted range.
    #[error("vibration tolerance {tolerance} is outside (0, {max}] for the {kind} shaper")]
    ToleranceOutOfRange {
        /// Shaper name.
        kind: &'static str,
        /// The rejected value (a fraction, 0.05 = 5 %).
        tolerance: f64,
        /// Largest admitted value.
        max: f64,
    },
    /// The damped hump-EI fits are published for a 5 % tolerance only.
    #[error(
        "the {kind} shaper with damping ({damping_ratio}) is only available for a 5 % tolerance \
         (Singhose's fits), not {tolerance}; use zero damping or tolerance 0.05"
    )]
    ToleranceNeedsUndamped {
        /// Shaper name.
        kind: &'static str,
        /// Requested tolerance.
        tolerance: f64,
        /// Requested damping ratio.
        damping_ratio: f64,
    },
    /// Too many modes for a convolved shaper.
    #[error("{count} modes requested; at most {max} are supported")]
    TooManyModes {
        /// Number requested.
        count: usize,
        /// Maximum.
        max: usize,
    },
    /// No mode given for a multi-mode design.
    #[error("at least one mode is needed")]
    NoModes,
}

#[cfg(test)]
pub(crate) mod testkit {
    //! An independent check of shapers: RK4 simulation of a damped oscillator under a shaped step.
    use super::Shaper;
    use crate::numeric::rk4_step;
    use nalgebra::Vector2;

    /// Residual vibration amplitude of `x'' + 2 zeta w x' + w^2 x = w^2 u` after the shaped unit
    /// step, relative to a plain unit step applied at the time of the last impulse (Singer and
    /// Seering's normalisation), both measured one period after the last impulse.
    ///
    /// The input is piecewise constant between impulses, so each segment is integrated with steps
    /// that land exactly on the impulse times.
    pub(crate) fn simulated_residual(
        shaper: &Shaper,
        w: f64,
        zeta: f64,
        steps_per_period: usize,
    ) -> f64 {
        let t_end = shaper.duration() + 2.0 * std::f64::consts::PI / w;
        let steps: Vec<(f64, f64)> = shaper
            .impulses()
            .iter()
            .map(|i| (i.time, i.amplitude))
            .collect();
        let shaped = simulate_steps(&steps, w, zeta, t_end, steps_per_period);
        let plain = simulate_steps(
            &[(shaper.duration(), 1.0)],
            w,
            zeta,
            t_end,
            steps_per_period,
        );
        envelope(shaped, w, zeta) / envelope(plain, w, zeta)
    }

    fn envelope(x: Vector2<f64>, w: f64, zeta: f64) -> f64 {
        // Free response e = x - 1 of a damped oscillator: e = R exp(-zeta w t) cos(w_d t + phi).
        let wd = w * (1.0 - zeta * zeta).sqrt();
        let e = x[0] - 1.0;
        let de = x[1];
        (e * e + ((de + zeta * w * e) / wd).powi(2)).sqrt()
    }

    /// Steps of height `a` at times `t` (sorted), integrated from rest up to `t_end`.
    fn simulate_steps(
        steps: &[(f64, f64)],
        w: f64,
        zeta: f64,
        t_end: f64,
        steps_per_period: usize,
    ) -> Vector2<f64> {
        let h_max = 2.0 * std::f64::consts::PI / w / steps_per_period as f64;
        let mut x = Vector2::zeros();
        let mut u = 0.0;
        let mut breaks = steps.to_vec();
        breaks.push((t_end, 0.0));
        let mut t = 0.0;
        for &(tb, a) in &breaks {
            let span = tb - t;
            if span > 0.0 {
                let n = (span / h_max).ceil() as usize;
                let h = span / n as f64;
                for k in 0..n {
                    let mut f = |_t: f64, x: &Vector2<f64>| {
                        Vector2::new(x[1], w * w * (u - x[0]) - 2.0 * zeta * w * x[1])
                    };
                    x = rk4_step(&mut f, t + k as f64 * h, &x, h);
                }
                t = tb;
            }
            u += a;
        }
        x
    }
}
