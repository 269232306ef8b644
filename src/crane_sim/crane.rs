//! Verification of crane plans: the true unactuated dynamics (thesis Eq. 144, no beta) driven by a
//! prescribed platform motion, and the load tracking and contour errors it produces.
//!
//! The platform is prescribed through its *positions*: a clamped cubic spline (zero end
//! velocity, the platform starts and ends at rest) through the planned positions, so that velocity
//! and acceleration are consistent with them (ERRATA item 10). A controller that receives points
//! every `output_step` is modelled the same way, with the spline through the decimated points.

use std::ops::{Add, Div, Mul, Sub};

use nalgebra::Vector2;

use crate::cancel::{Cancel, Stopped};
use crate::model::Crane;
use crate::motion::{Kinematics, Reference, ReferenceTable};
use crate::numeric::trig::small_sin_cos;
use crate::numeric::ContourIndex;
use crate::numeric::CubicSpline;

/// Platform motion through uniformly sampled positions (x and y), as a controller would execute it.
///
/// The two axes' clamped cubic splines ([`CubicSpline::clamped`]) on the same knots, their
/// coefficients side by side so that one lookup serves both; every value is the one of
/// [`CubicSpline::eval`], operation for operation.
#[derive(Debug, Clone)]
pub struct PlatformSpline {
    t0: f64,
    h: f64,
    inv_h: f64,
    /// Per interval `i`: `[c0, c1, c2, c3]` of x, then of y (`p = c0 + c1 u + c2 u^2 + c3 u^3`,
    /// `u = t - t_i`).
    coef: Vec<[[f64; 4]; 2]>,
    first: [f64; 2],
    last: [f64; 2],
}

impl PlatformSpline {
    /// Clamped cubic splines (zero end slopes) through positions `x(i), y(i)` at `t0 + i * step`.
    pub fn through(t0: f64, step: f64, x: &[f64], y: &[f64]) -> Self {
        let sx = CubicSpline::clamped(t0, step, x.to_vec(), 0.0, 0.0);
        let sy = CubicSpline::clamped(t0, step, y.to_vec(), 0.0, 0.0);
        PlatformSpline {
            t0,
            h: step,
            inv_h: 1.0 / step,
            coef: sx
                .pieces()
                .iter()
                .zip(sy.pieces())
                .map(|(a, b)| [*a, *b])
                .collect(),
            first: [x[0], y[0]],
            last: [x[x.len() - 1], y[y.len() - 1]],
        }
    }

    /// The interval holding `t` and the offset `u` in it; `None` outside the knots' span (with
    /// `Some(true)` before it).
    #[inline]
    fn locate(&self, t: f64) -> Result<(usize, f64), bool> {
        let s = (t - self.t0) * self.inv_h;
        let n = self.coef.len();
        if s <= 0.0 {
            return Err(true);
        }
        if s >= n as f64 {
            return Err(false);
        }
        let i = (s as usize).min(n - 1);
        Ok((i, t - (self.t0 + i as f64 * self.h)))
    }

    /// Acceleration of the platform at `t` (zero outside the knots' span).
    #[inline]
    pub fn acceleration(&self, t: f64) -> [f64; 2] {
        match self.locate(t) {
            Ok((i, u)) => self.coef[i].map(|[_, _, c2, c3]| 2.0 * c2 + 6.0 * c3 * u),
            Err(_) => [0.0; 2],
        }
    }

    /// Position and acceleration of the platform at `t` (the end positions, at rest, outside the
    /// knots' span).
    #[inline]
    pub(crate) fn position_and_acceleration(&self, t: f64) -> ([f64; 2], [f64; 2]) {
        match self.locate(t) {
            Ok((i, u)) => {
                let [x, y] = self.coef[i];
                let p = |[c0, c1, c2, c3]: [f64; 4]| c0 + u * (c1 + u * (c2 + u * c3));
                let a = |[_, _, c2, c3]: [f64; 4]| 2.0 * c2 + 6.0 * c3 * u;
                ([p(x), p(y)], [a(x), a(y)])
            }
            Err(before) => (if before { self.first } else { self.last }, [0.0; 2]),
        }
    }

    /// Position, velocity and acceleration of the platform at `t`.
    #[inline]
    pub fn eval(&self, t: f64) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        match self.locate(t) {
            Ok((i, u)) => {
                let [x, y] = self.coef[i];
                let p = |[c0, c1, c2, c3]: [f64; 4]| c0 + u * (c1 + u * (c2 + u * c3));
                let v = |[_, c1, c2, c3]: [f64; 4]| c1 + u * (2.0 * c2 + u * 3.0 * c3);
                let a = |[_, _, c2, c3]: [f64; 4]| 2.0 * c2 + 6.0 * c3 * u;
                (
                    Vector2::new(p(x), p(y)),
                    Vector2::new(v(x), v(y)),
                    Vector2::new(a(x), a(y)),
                )
            }
            Err(before) => {
                let p = if before { self.first } else { self.last };
                (Vector2::new(p[0], p[1]), Vector2::zeros(), Vector2::zeros())
            }
        }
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
///
/// The swing acceleration is `Crane::swing_acceleration` written out with one sine and cosine per
/// angle, shared with the load position of the same step; the platform spline is evaluated once
/// per RK4 stage time (the two middle stages share theirs). The arithmetic is the generic code's,
/// operation for operation, except the sines and cosines: the small-angle polynomials of
/// `small_sin_cos`, within one ulp of the standard library's (the metrics of every crane
/// example move by less than 1e-9 relative, `tests/crane_metrics.rs`).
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
    let eq = Eq144::of(crane);
    let l = eq.l;
    let f = |x: &[f64; 4], a: [f64; 2]| -> [f64; 4] {
        let q = eq.acc([small_sin_cos(x[0]), small_sin_cos(x[1])], x[2], x[3], a);
        [x[2], x[3], q[0], q[1]]
    };
    let accel = |t: f64| platform.acceleration(t);
    // State [theta_x, theta_y, theta_x', theta_y'].
    let mut x = [0.0f64; 4];
    let (half, sixth) = (0.5 * h, h / 6.0);
    for k in 0..=n {
        let t = k as f64 * h;
        let ([px, py], [ax, ay]) = platform.position_and_acceleration(t);
        let (sx, cx) = small_sin_cos(x[0]);
        let (sy, cy) = small_sin_cos(x[1]);
        out.t.push(t);
        // The load position of Eq. 142.
        out.load[0].push(px + l * (sx * cy));
        out.load[1].push(py + l * sy);
        out.theta[0].push(x[0]);
        out.theta[1].push(x[1]);
        if k == n {
            break;
        }
        if k % 8192 == 0 {
            cancel.check()?;
            cancel.report(k as f64 / n as f64);
        }
        // RK4 (as `numeric::rk4_step`, operation for operation).
        let qdd = eq.acc([(sx, cx), (sy, cy)], x[2], x[3], [ax, ay]);
        let k1 = [x[2], x[3], qdd[0], qdd[1]];
        let mid = accel(t + half);
        let x2: [f64; 4] = std::array::from_fn(|i| x[i] + k1[i] * half);
        let k2 = f(&x2, mid);
        let x3: [f64; 4] = std::array::from_fn(|i| x[i] + k2[i] * half);
        let k3 = f(&x3, mid);
        let x4: [f64; 4] = std::array::from_fn(|i| x[i] + k3[i] * h);
        let k4 = f(&x4, accel(t + h));
        x = std::array::from_fn(|i| x[i] + (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * sixth);
        if !x.iter().all(|v| v.is_finite()) {
            return Err(SimError::Diverged { t });
        }
    }
    Ok(out)
}

/// The crane's parameters in Eq. 144 (no beta: the true crane).
#[derive(Clone, Copy)]
pub(super) struct Eq144 {
    pub(super) m: f64,
    pub(super) l: f64,
    pub(super) g: f64,
    pub(super) c: f64,
}

impl Eq144 {
    pub(super) fn of(crane: &Crane) -> Self {
        Eq144 {
            m: crane.load_mass,
            l: crane.cable_length,
            g: crane.gravity,
            c: crane.swing_damping,
        }
    }

    /// The scalar prefixes of Eq. 144's terms, each the left-to-right product the terms start
    /// with: `m l`, `-m l`, `m l l`, `-2 m l l`, `-m l g`.
    #[inline(always)]
    fn prefixes(&self) -> [f64; 5] {
        let Eq144 { m, l, g, .. } = *self;
        [m * l, -m * l, m * l * l, -2.0 * m * l * l, -m * l * g]
    }

    /// Eq. 144 solved for `q_U''` (`M_UU` is diagonal: `m l^2 cos^2(theta_y)` and `m l^2`), from
    /// the sines and cosines of the swing angles, the swing rates and the platform's
    /// acceleration. Written once for `f64` (`simulate_swing`) and for the lanes of
    /// `simulate_swing_pair`: the same operations in the same order, so each lane is the scalar
    /// result to the bit.
    #[inline(always)]
    pub(super) fn acc<T>(&self, sc: [(T, T); 2], wx: T, wy: T, a: [T; 2]) -> [T; 2]
    where
        T: Copy + Add<Output = T> + Sub<Output = T> + Mul<Output = T> + Div<Output = T>,
        T: Div<f64, Output = T>,
        f64: Mul<T, Output = T>,
    {
        let [ml, neg_ml, mll, neg_2mll, neg_mlg] = self.prefixes();
        let c = self.c;
        let [(sx, cx), (sy, cy)] = sc;
        let (m00, m01, m10, m11) = (ml * cx * cy, 0.0, neg_ml * sx * sy, ml * cy);
        let (u00, u11) = (mll * cy * cy, mll);
        let c0 = neg_2mll * wx * wy * sy * cy + c * wx;
        let c1 = mll * wx * wx * sy * cy + c * wy;
        let (f0, f1) = (neg_mlg * sx * cy, neg_mlg * cx * sy);
        let r0 = f0 - c0 - (m00 * a[0] + m01 * a[1]);
        let r1 = f1 - c1 - (m10 * a[0] + m11 * a[1]);
        [r0 / u00, r1 / u11]
    }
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
///
/// `table`, when given, holds the reference's positions at the simulation's instants where it can
/// (see [`ReferenceTable::stride_for`]); elsewhere `reference` is evaluated.
#[allow(clippy::too_many_arguments)]
pub fn verify_crane(
    crane: &Crane,
    reference: &dyn Reference,
    table: Option<&ReferenceTable>,
    path: &ContourIndex,
    platform: &PlatformSpline,
    t_end: f64,
    h: f64,
    contour_stride: usize,
    cancel: &Cancel,
) -> Result<(CraneMetrics, SwingSimulation), SimError> {
    let sim = simulate_swing(crane, platform, t_end, h, cancel)?;
    let table = table.and_then(|t| Some((t, t.stride_for(h)?)));
    let m = measure_on(reference, table, path, &sim, contour_stride);
    Ok((m, sim))
}

/// [`verify_crane`] under two platform motions over the same span and step, their
/// simulations advanced together ([`super::simulate_swing_pair`]): element `i` is
/// `verify_crane` under `platforms[i]`, to the bit.
#[allow(clippy::too_many_arguments)]
pub fn verify_crane_pair(
    crane: &Crane,
    reference: &dyn Reference,
    table: Option<&ReferenceTable>,
    path: &ContourIndex,
    platforms: [&PlatformSpline; 2],
    t_end: f64,
    h: f64,
    contour_stride: usize,
    cancel: &Cancel,
) -> [Result<(CraneMetrics, SwingSimulation), SimError>; 2] {
    let sims = super::simulate_swing_pair(crane, platforms, t_end, h, cancel);
    let table = table.and_then(|t| Some((t, t.stride_for(h)?)));
    sims.map(|sim| {
        let sim = sim?;
        Ok((
            measure_on(reference, table, path, &sim, contour_stride),
            sim,
        ))
    })
}

/// [`measure`], with the reference at sample `k` read from `table` at `k * stride` where the
/// table holds it.
fn measure_on(
    reference: &dyn Reference,
    table: Option<(&ReferenceTable, usize)>,
    path: &ContourIndex,
    sim: &SwingSimulation,
    contour_stride: usize,
) -> CraneMetrics {
    let contour_stride = contour_stride.max(1);
    let motion_end = reference.motion_end();
    let mut m = CraneMetrics::default();
    let (mut sq, mut sq_xy, mut sq_c, mut n_c) = (0.0, [0.0; 2], 0.0, 0usize);
    let mut r = [Kinematics::default(); 2];
    let mut path = path.tracker();
    for k in 0..sim.t.len() {
        let t = sim.t[k];
        match table.and_then(|(tab, stride)| tab.get(k * stride)) {
            Some(row) => r = *row,
            None => reference.eval(t, &mut r),
        }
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
            let c = path.distance(load);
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

/// The reference path as a polyline through the reference sampled at `h`, indexed for contour
/// errors; the samples read from `table` where it holds them.
pub fn reference_path(
    reference: &dyn Reference,
    table: Option<&ReferenceTable>,
    h: f64,
) -> ContourIndex {
    let n = (reference.end_time() / h).ceil() as usize;
    let table = table.and_then(|t| Some((t, t.stride_for(h)?)));
    let mut r = [Kinematics::default(); 2];
    let mut pts = Vec::with_capacity(n + 1);
    for k in 0..=n {
        match table.and_then(|(tab, stride)| tab.get(k * stride)) {
            Some(row) => r = *row,
            None => reference.eval(k as f64 * h, &mut r),
        }
        let p = [r[0].p, r[1].p];
        if pts.last() != Some(&p) {
            pts.push(p);
        }
    }
    ContourIndex::new(pts)
}
