//! Impulse response of the delayed closed loop (thesis Figures 16-22), by integrating the delay
//! equation with its history.
//!
//! The system rests for `t < 0`; an input impulse of `magnitude` (N m s for a torque) at `t = 0`
//! sets `z(0+) = b magnitude` (a velocity jump `M^-1 B magnitude`), and for `t > 0`
//! `z' = A0 z + sum_j A_j z(t - tau_j)` with `z = 0` before 0. Classical RK4 with a step no longer
//! than the shortest delay (so every delayed stage value lies in the computed past), the delayed
//! values from the cubic Hermite interpolant of the stored states and derivatives (fourth order,
//! as the method of steps needs). The control `u(t) = f^T q'(t - tau_f) + g^T q(t - tau_g)` is
//! reported with the displacements.

use nalgebra::DMatrix;

use super::model::ReceptancePlant;
use super::spectrum::DelayEquation;
use super::{Delays, Gains, ReceptanceError};
use crate::cancel::Cancel;

/// Settings of the impulse response.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpulseSettings {
    /// Simulated time after the impulse (s). Default 3.
    pub duration: f64,
    /// Largest integration step (s); reduced to the shortest nonzero delay. Default 1e-3.
    pub step: f64,
    /// Size of the input impulse (N m s for a torque input). Default 1e-3.
    pub magnitude: f64,
}

impl Default for ImpulseSettings {
    fn default() -> Self {
        ImpulseSettings {
            duration: 3.0,
            step: 1e-3,
            magnitude: 1e-3,
        }
    }
}

impl ImpulseSettings {
    /// Checks positivity and finiteness.
    pub(crate) fn validate(&self) -> Result<(), ReceptanceError> {
        for (setting, v) in [("duration", self.duration), ("step", self.step)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ReceptanceError::Setting {
                    setting,
                    message: "must be positive".into(),
                });
            }
        }
        if self.step > self.duration {
            return Err(ReceptanceError::Setting {
                setting: "step",
                message: "must not exceed the duration".into(),
            });
        }
        if !self.magnitude.is_finite() {
            return Err(ReceptanceError::Setting {
                setting: "magnitude",
                message: "must be a finite number".into(),
            });
        }
        Ok(())
    }

    /// Integration steps this request needs for `delays` (for the caller's budget).
    pub fn steps(&self, delays: Delays) -> f64 {
        (self.duration / self.effective_step_bound(delays)).ceil()
    }

    fn effective_step_bound(&self, delays: Delays) -> f64 {
        [delays.velocity, delays.displacement]
            .into_iter()
            .filter(|t| *t > 0.0)
            .fold(self.step, f64::min)
    }
}

/// The simulated impulse response.
#[derive(Debug, Clone, PartialEq)]
pub struct ImpulseResponse {
    /// Sample times (s), step `step`.
    pub t: Vec<f64>,
    /// Displacements, one series per coordinate.
    pub displacement: Vec<Vec<f64>>,
    /// The control input `u(t)`.
    pub control: Vec<f64>,
    /// The step used (s).
    pub step: f64,
}

/// Simulate the impulse response of the closed loop. `cancel` is checked (and told the progress)
/// every few thousand steps.
pub fn impulse_response(
    plant: &ReceptancePlant,
    gains: &Gains,
    delays: Delays,
    settings: &ImpulseSettings,
    cancel: &Cancel,
) -> Result<ImpulseResponse, ReceptanceError> {
    let eq = DelayEquation::closed_loop(plant, gains, delays);
    let ss = plant.state_space();
    let d = eq.dim();
    let n_steps = settings.steps(delays) as usize;
    let h = settings.duration / n_steps as f64;
    let mut hist = History {
        h,
        d,
        z: Vec::with_capacity((n_steps + 1) * d),
        f: Vec::with_capacity((n_steps + 1) * d),
        fl: vec![0.0; d],
    };
    let z0: Vec<f64> = ss.b.iter().map(|b| b * settings.magnitude).collect();
    let mut z = z0;
    let mut k = [vec![0.0; d], vec![0.0; d], vec![0.0; d], vec![0.0; d]];
    let mut stage = vec![0.0; d];
    let mut scratch = vec![0.0; d];
    // Output rows: u = f^T Cv z(t - tau_f) + g^T Cq z(t - tau_g).
    let uf: Vec<f64> = (gains.velocity.transpose() * &ss.cv)
        .iter()
        .copied()
        .collect();
    let ug: Vec<f64> = (gains.displacement.transpose() * &ss.cq)
        .iter()
        .copied()
        .collect();
    let mut t_out = Vec::with_capacity(n_steps + 1);
    let mut q_out = vec![Vec::with_capacity(n_steps + 1); plant.coordinates()];
    let mut u_out = Vec::with_capacity(n_steps + 1);
    for i in 0..=n_steps {
        let t = i as f64 * h;
        derivative(&eq, &hist, t, Side::Right, &z, &mut k[0], &mut scratch);
        hist.z.extend_from_slice(&z);
        hist.f.extend_from_slice(&k[0]);
        t_out.push(t);
        for (c, q) in q_out.iter_mut().enumerate() {
            q.push(ss.cq.row(c).iter().zip(&z).map(|(a, b)| a * b).sum());
        }
        let mut u = 0.0;
        if hist.at(t - delays.velocity, Side::Right, &mut scratch) {
            u += dot(&uf, &scratch);
        }
        if hist.at(t - delays.displacement, Side::Right, &mut scratch) {
            u += dot(&ug, &scratch);
        }
        u_out.push(u);
        if i == n_steps {
            break;
        }
        if i % 4096 == 0 {
            cancel.check_now()?;
            cancel.report(i as f64 / n_steps as f64);
        }
        for (s, (zi, k0)) in stage.iter_mut().zip(z.iter().zip(&k[0])) {
            *s = zi + 0.5 * h * k0;
        }
        let (_, rest) = k.split_at_mut(1);
        derivative(
            &eq,
            &hist,
            t + 0.5 * h,
            Side::Right,
            &stage,
            &mut rest[0],
            &mut scratch,
        );
        for (s, (zi, k1)) in stage.iter_mut().zip(z.iter().zip(&rest[0])) {
            *s = zi + 0.5 * h * k1;
        }
        derivative(
            &eq,
            &hist,
            t + 0.5 * h,
            Side::Right,
            &stage,
            &mut rest[1],
            &mut scratch,
        );
        for (s, (zi, k2)) in stage.iter_mut().zip(z.iter().zip(&rest[1])) {
            *s = zi + h * k2;
        }
        // The last stage belongs to the step [t, t + h]: a delayed time landing on the start of
        // the history (t + h - tau = 0) takes the rest state before the impulse.
        derivative(
            &eq,
            &hist,
            t + h,
            Side::Left,
            &stage,
            &mut rest[2],
            &mut scratch,
        );
        for j in 0..d {
            z[j] += h / 6.0 * (k[0][j] + 2.0 * k[1][j] + 2.0 * k[2][j] + k[3][j]);
        }
        // The derivative from the left at t + h: it differs from the one from the right at a
        // breakpoint (t + h = tau), and the Hermite interpolant of this step needs the left one.
        derivative(&eq, &hist, t + h, Side::Left, &z, &mut stage, &mut scratch);
        hist.fl.extend_from_slice(&stage);
    }
    Ok(ImpulseResponse {
        t: t_out,
        displacement: q_out,
        control: u_out,
        step: h,
    })
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn mat_vec_add(a: &DMatrix<f64>, x: &[f64], out: &mut [f64]) {
    for (j, xj) in x.iter().enumerate() {
        if *xj != 0.0 {
            for (i, o) in out.iter_mut().enumerate() {
                *o += a[(i, j)] * xj;
            }
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Left,
    Right,
}

fn derivative(
    eq: &DelayEquation,
    hist: &History,
    t: f64,
    side: Side,
    z: &[f64],
    out: &mut [f64],
    scratch: &mut [f64],
) {
    out.iter_mut().for_each(|o| *o = 0.0);
    mat_vec_add(&eq.a0, z, out);
    for (tau, a) in &eq.terms {
        if hist.at(t - tau, side, scratch) {
            mat_vec_add(a, scratch, out);
        }
    }
}

/// Stored states and derivatives on the grid `t_k = k h`; zero before 0.
struct History {
    h: f64,
    d: usize,
    z: Vec<f64>,
    /// Derivatives from the right at the grid points.
    f: Vec<f64>,
    /// Derivatives from the left at the grid points (entry 0 unused).
    fl: Vec<f64>,
}

impl History {
    /// The state at `t` into `out`; `false` (and `out` untouched) when `t < 0` (rest). At `t = 0`
    /// (up to rounding) the state jumps: `Left` is the rest before the impulse.
    fn at(&self, t: f64, side: Side, out: &mut [f64]) -> bool {
        let tol = 1e-9 * self.h;
        if t < -tol || (t <= tol && side == Side::Left) {
            return false;
        }
        let t = t.max(0.0);
        let stored = self.z.len() / self.d;
        let x = t / self.h;
        let mut k = x.floor() as usize;
        let mut theta = x - k as f64;
        if k + 1 >= stored {
            // At (or, by rounding, a hair beyond) the newest stored point.
            k = stored - 1;
            theta = 0.0;
        }
        let d = self.d;
        if theta <= 1e-12 {
            out.copy_from_slice(&self.z[k * d..(k + 1) * d]);
            return true;
        }
        let (h00, h10, h01, h11) = {
            let t2 = theta * theta;
            let t3 = t2 * theta;
            (
                2.0 * t3 - 3.0 * t2 + 1.0,
                t3 - 2.0 * t2 + theta,
                -2.0 * t3 + 3.0 * t2,
                t3 - t2,
            )
        };
        for (i, o) in out.iter_mut().enumerate() {
            let (za, zb) = (self.z[k * d + i], self.z[(k + 1) * d + i]);
            let (fa, fb) = (self.f[k * d + i], self.fl[(k + 1) * d + i]);
            *o = h00 * za + h10 * self.h * fa + h01 * zb + h11 * self.h * fb;
        }
        true
    }
}

#[cfg(test)]
#[allow(clippy::approx_constant)] // -0.3180 is a thesis gain, not 1/pi
mod tests {
    use super::*;
    use crate::receptance::model::tests::errata_arm;
    use nalgebra::DVector;

    #[test]
    fn without_delay_the_response_is_the_matrix_exponential() {
        let plant = ReceptancePlant::second_order(errata_arm()).unwrap();
        let gains =
            Gains::from_stacked(&DVector::from_vec(vec![-0.0388, -0.0071, 0.2311, -0.3180]));
        let delays = Delays::default();
        let settings = ImpulseSettings {
            duration: 1.0,
            step: 1e-3,
            magnitude: 1e-3,
        };
        let r = impulse_response(&plant, &gains, delays, &settings, &Cancel::never()).unwrap();
        let eq = DelayEquation::closed_loop(&plant, &gains, delays);
        let z0 = &plant.state_space().b * settings.magnitude;
        for &i in &[100usize, 500, 1000] {
            let exact = (&eq.a0 * r.t[i]).exp() * &z0;
            for c in 0..2 {
                // RK4 at h |s| = 0.04 for the fastest root: about 1e-8 relative after 1000 steps.
                assert!(
                    (r.displacement[c][i] - exact[c]).abs() < 1e-7 * z0.amax(),
                    "t={} c={c}",
                    r.t[i]
                );
            }
        }
    }

    #[test]
    fn delayed_response_converges_at_fourth_order() {
        let plant = ReceptancePlant::second_order(errata_arm()).unwrap();
        let gains =
            Gains::from_stacked(&DVector::from_vec(vec![-0.0388, -0.0071, 0.2311, -0.3180]));
        let delays = Delays::new(0.04, 0.05).unwrap();
        let run = |h: f64| {
            impulse_response(
                &plant,
                &gains,
                delays,
                &ImpulseSettings {
                    duration: 0.4,
                    step: h,
                    magnitude: 1.0,
                },
                &Cancel::never(),
            )
            .unwrap()
        };
        // Steps that divide both delays, so the breakpoints t = tau lie on the grid.
        let (a, b, c) = (run(2e-3), run(1e-3), run(5e-4));
        let last = |r: &ImpulseResponse| r.displacement[1][r.t.len() - 1];
        let e1 = (last(&a) - last(&c)).abs();
        let e2 = (last(&b) - last(&c)).abs();
        // (e1 / e2) = (16 - 1)/(1 - 1/16)... about 17 for fourth order against the finest run.
        assert!(e1 / e2 > 12.0, "ratio {}", e1 / e2);
    }
}
