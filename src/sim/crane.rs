//! Verification of crane plans: the true unactuated dynamics (thesis Eq. 144, no beta) driven by a
//! prescribed platform motion, and the load tracking and contour errors it produces.
//!
//! The platform is prescribed through its *positions*: a clamped cubic spline (zero end
//! velocity, the platform starts and ends at rest) through the planned positions, so that velocity
//! and acceleration are consistent with them (ERRATA item 10). A controller that receives points
//! every `output_step` is modelled the same way, with the spline through the decimated points.

use nalgebra::{Vector2, Vector4};

use super::ContourIndex;
use crate::cancel::{Cancel, Stopped};
use crate::model::Crane;
use crate::motion::{Kinematics, Reference};
use crate::numeric::{rk4_step, CubicSpline};

/// Platform motion through uniformly sampled positions (x and y), as a controller would execute it.
#[derive(Debug, Clone)]
pub struct PlatformSpline {
    axes: [CubicSpline; 2],
}

impl PlatformSpline {
    /// Clamped cubic splines (zero end slopes) through positions `x(i), y(i)` at `t0 + i * step`.
    pub fn through(t0: f64, step: f64, x: &[f64], y: &[f64]) -> Self {
        PlatformSpline {
            axes: [
                CubicSpline::clamped(t0, step, x.to_vec(), 0.0, 0.0),
                CubicSpline::clamped(t0, step, y.to_vec(), 0.0, 0.0),
            ],
        }
    }

    /// Acceleration of the platform at `t`.
    #[inline]
    pub fn acceleration(&self, t: f64) -> Vector2<f64> {
        Vector2::new(self.axes[0].acceleration(t), self.axes[1].acceleration(t))
    }

    /// Position, velocity and acceleration of the platform at `t`.
    #[inline]
    pub fn eval(&self, t: f64) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let (px, vx, ax) = self.axes[0].eval(t);
        let (py, vy, ay) = self.axes[1].eval(t);
        (
            Vector2::new(px, py),
            Vector2::new(vx, vy),
            Vector2::new(ax, ay),
        )
    }
}

/// Why a crane simulation stopped before its end.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The state became non-finite (a platform motion far outside the crane's range).
    #[error("the crane simulation diverged at t = {t:.4} s")]
    Diverged {
        /// Time of the last finite state (s).
        t: f64,
    },
    /// Deadline or cancellation.
    #[error(transparent)]
    Stopped(#[from] Stopped),
}

/// Load and swing time histories of a simulation, at every simulation step.
#[derive(Debug, Clone, Default)]
pub struct SwingSimulation {
    /// Times (s).
    pub t: Vec<f64>,
    /// Load position (m), x and y.
    pub load: [Vec<f64>; 2],
    /// Swing angles (rad).
    pub theta: [Vec<f64>; 2],
}

/// Simulate Eq. 144 under `platform` from rest, by RK4 at `h` over `[0, t_end]`.
pub fn simulate_swing(
    crane: &Crane,
    platform: &PlatformSpline,
    t_end: f64,
    h: f64,
    cancel: &Cancel,
) -> Result<SwingSimulation, SimError> {
    let n = (t_end / h).round() as usize;
    let mut out = SwingSimulation {
        t: Vec::with_capacity(n + 1),
        load: [Vec::with_capacity(n + 1), Vec::with_capacity(n + 1)],
        theta: [Vec::with_capacity(n + 1), Vec::with_capacity(n + 1)],
    };
    // State [theta_x, theta_y, theta_x', theta_y'].
    let mut x = Vector4::zeros();
    let mut f = |t: f64, x: &Vector4<f64>| {
        let a = platform.acceleration(t);
        let q = Vector2::new(x[0], x[1]);
        let w = Vector2::new(x[2], x[3]);
        let acc = crane.swing_acceleration(&q, &w, &a);
        Vector4::new(w[0], w[1], acc[0], acc[1])
    };
    for k in 0..=n {
        let t = k as f64 * h;
        let q_u = Vector2::new(x[0], x[1]);
        let (p, _, _) = platform.eval(t);
        let load = crane.load_position(&p, &q_u);
        out.t.push(t);
        for i in 0..2 {
            out.load[i].push(load[i]);
            out.theta[i].push(q_u[i]);
        }
        if k == n {
            break;
        }
        if k % 8192 == 0 {
            cancel.check()?;
        }
        x = rk4_step(&mut f, t, &x, h);
        if !x.iter().all(|v| v.is_finite()) {
            return Err(SimError::Diverged { t });
        }
    }
    Ok(out)
}

/// What the verification measured, in metres and radians.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CraneMetrics {
    /// Max of |load - reference| over the whole trajectory.
    pub max_tracking_error: f64,
    /// RMS tracking error pooled over both axes, `sqrt(mean((e_x^2 + e_y^2) / 2))`: the quadratic mean
    /// of the per-axis RMS values the thesis reports ("0.004 mm along both the X and Y directions").
    pub rms_tracking_error: f64,
    /// Max tracking error per axis, x and y.
    pub max_tracking_error_xy: [f64; 2],
    /// RMS tracking error per axis, x and y.
    pub rms_tracking_error_xy: [f64; 2],
    /// Max distance of the load from the reference path.
    pub max_contour_error: f64,
    /// RMS distance of the load from the reference path.
    pub rms_contour_error: f64,
    /// Max |load - reference| after the motion has ended.
    pub residual_swing: f64,
    /// Max swing angle (norm of both components) after the motion has ended.
    pub residual_swing_angle: f64,
}

/// Simulate the crane under the platform spline and measure the load against `reference`;
/// returns the metrics and the simulation itself.
///
/// `path` is the reference path indexed for contour distances (see [`reference_path`]). Tracking
/// errors are measured at every simulation step, contour errors at every `contour_stride`-th (the
/// plan's own step: the contour search is the costly part).
#[allow(clippy::too_many_arguments)]
pub fn verify_crane(
    crane: &Crane,
    reference: &dyn Reference,
    path: &ContourIndex,
    platform: &PlatformSpline,
    t_end: f64,
    h: f64,
    contour_stride: usize,
    cancel: &Cancel,
) -> Result<(CraneMetrics, SwingSimulation), SimError> {
    let sim = simulate_swing(crane, platform, t_end, h, cancel)?;
    let m = measure(reference, path, &sim, contour_stride);
    Ok((m, sim))
}

/// Tracking, contour and residual errors of a simulated load against `reference` (contour errors
/// at every `contour_stride`-th sample).
pub fn measure(
    reference: &dyn Reference,
    path: &ContourIndex,
    sim: &SwingSimulation,
    contour_stride: usize,
) -> CraneMetrics {
    let contour_stride = contour_stride.max(1);
    let motion_end = reference.motion_end();
    let mut m = CraneMetrics::default();
    let (mut sq, mut sq_xy, mut sq_c, mut n_c) = (0.0, [0.0; 2], 0.0, 0usize);
    let mut r = [Kinematics::default(); 2];
    let mut hint = 0;
    for k in 0..sim.t.len() {
        let t = sim.t[k];
        reference.eval(t, &mut r);
        let load = [sim.load[0][k], sim.load[1][k]];
        let e = [load[0] - r[0].p, load[1] - r[1].p];
        let en = (e[0] * e[0] + e[1] * e[1]).sqrt();
        m.max_tracking_error = m.max_tracking_error.max(en);
        sq += en * en;
        for i in 0..2 {
            m.max_tracking_error_xy[i] = m.max_tracking_error_xy[i].max(e[i].abs());
            sq_xy[i] += e[i] * e[i];
        }
        if k % contour_stride == 0 {
            let c = path.distance_from(load, &mut hint);
            m.max_contour_error = m.max_contour_error.max(c);
            sq_c += c * c;
            n_c += 1;
        }
        if t >= motion_end - 1e-12 {
            m.residual_swing = m.residual_swing.max(en);
            let th = (sim.theta[0][k].powi(2) + sim.theta[1][k].powi(2)).sqrt();
            m.residual_swing_angle = m.residual_swing_angle.max(th);
        }
    }
    let n = sim.t.len() as f64;
    m.rms_tracking_error = (sq / (2.0 * n)).sqrt();
    m.rms_tracking_error_xy = [(sq_xy[0] / n).sqrt(), (sq_xy[1] / n).sqrt()];
    m.rms_contour_error = (sq_c / n_c.max(1) as f64).sqrt();
    m
}

/// The reference path as a polyline through the reference sampled at `h`, indexed for contour errors.
pub fn reference_path(reference: &dyn Reference, h: f64) -> ContourIndex {
    let n = (reference.end_time() / h).ceil() as usize;
    let mut r = [Kinematics::default(); 2];
    let mut pts = Vec::with_capacity(n + 1);
    for k in 0..=n {
        reference.eval(k as f64 * h, &mut r);
        let p = [r[0].p, r[1].p];
        if pts.last() != Some(&p) {
            pts.push(p);
        }
    }
    ContourIndex::new(pts)
}
