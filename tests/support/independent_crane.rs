//! An overhead-crane simulator written apart from tiptrack's planner, to check its plans.
//!
//! Nothing here uses `tiptrack::model`, `tiptrack::planning` or `tiptrack::crane_sim`: the dynamics are
//! derived again from first principles, the integrator is a different one (adaptive Dormand-Prince
//! 5(4) instead of fixed-step RK4), and the platform motion is rebuilt from the points a client
//! receives, by a different interpolation (not-a-knot cubic spline instead of a clamped one).
//!
//! # The model
//!
//! The platform (cable attachment) moves in the horizontal plane along a prescribed `P(t) =
//! (x_p, y_p, 0)`; it is a motion constraint, so the platform masses do not enter. The load is a
//! point mass `m` at `r = P + d`, on a massless taut cable of constant length `h`: `|d| = h`.
//! In the coordinates of thesis Eq. 126,
//! `d = h (sin(theta_x) cos(theta_y), sin(theta_y), -cos(theta_x) cos(theta_y))`, but the
//! simulator does not integrate the angles: it integrates `d` and `w = d'` in Cartesian
//! coordinates, with the cable tension as the Lagrange multiplier of the constraint:
//!
//! ```text
//! m (P'' + d'') = -m g e_z - lambda d + F_c,      d . d = h^2
//! ```
//!
//! Differentiating the constraint twice, `d . d'' + w . w = 0`, gives the multiplier
//! `lambda / m = (w . w - d . (P'' + g e_z)) / (d . d)` (the swing damping force `F_c` is
//! tangential, `F_c . d = 0`, so it does not enter), and hence
//! `d'' = -P'' - g e_z - (lambda / m) d + F_c / m`.
//!
//! The swing damping is that of Eq. 126: generalized forces `-c_theta theta_x'` and
//! `-c_theta theta_y'` on the two angles (dissipation `c_theta (theta_x'^2 + theta_y'^2)`). The
//! Cartesian force at the load with those generalized forces is `F_c = alpha e_x + beta e_y`
//! with the tangent vectors `e_x = d d/d theta_x = (-d_z, 0, d_x)` (length `rho = h cos theta_y`)
//! and `e_y = d d/d theta_y = (-d_x d_y / rho, rho, -d_z d_y / rho)` (length `h`), which are
//! orthogonal, so that `F_c . e_x = -c theta_x'` gives `alpha = -c theta_x' / rho^2` and
//! `F_c . e_y = -c theta_y'` gives `beta = -c theta_y' / h^2`, with the angle rates
//! `theta_x' = (e_x . w) / rho^2` and `theta_y' = (e_y . w) / h^2`.
//!
//! The small-angle limit is the damped pendulum `m h^2 theta'' + c theta' + m g h theta =
//! -m h x_p''`, which the tests check against its analytic solution.
//!
//! Nothing enforces `|d| = h` but the acceleration-level constraint; the drift is measured and
//! reported (`max_constraint_violation`), and it stays near the integrator tolerance.

#![allow(dead_code)]

/// The crane's load side (thesis Eq. 126, Table 10 for the values of the thesis).
#[derive(Debug, Clone, Copy)]
pub struct CraneParams {
    /// Cable length h [m].
    pub cable_length: f64,
    /// Load mass m [kg].
    pub load_mass: f64,
    /// Swing damping c_theta [N m s/rad].
    pub swing_damping: f64,
    /// Gravity g [m/s^2].
    pub gravity: f64,
}

impl CraneParams {
    /// Natural frequency of the linearised pendulum [rad/s].
    pub fn omega_n(&self) -> f64 {
        (self.gravity / self.cable_length).sqrt()
    }

    /// Damping ratio of the linearised pendulum: `c / (2 m h^2 omega_n)`.
    pub fn damping_ratio(&self) -> f64 {
        self.swing_damping
            / (2.0 * self.load_mass * self.cable_length * self.cable_length * self.omega_n())
    }

    /// The swing damping that gives damping ratio `zeta`.
    pub fn damping_for_ratio(cable_length: f64, load_mass: f64, gravity: f64, zeta: f64) -> f64 {
        2.0 * zeta * load_mass * cable_length * cable_length * (gravity / cable_length).sqrt()
    }
}

/// Platform position, velocity and acceleration in the plane.
#[derive(Debug, Clone, Copy, Default)]
pub struct PlatformState {
    /// Position [m].
    pub p: [f64; 2],
    /// Velocity [m/s].
    pub v: [f64; 2],
    /// Acceleration [m/s^2].
    pub a: [f64; 2],
}

/// A prescribed platform motion, smooth (at least C2 and polynomial) between the sample times the
/// simulation is asked for.
pub trait PlatformMotion {
    /// Platform state at `t`.
    fn at(&self, t: f64) -> PlatformState;
}

/// A platform moving with constant acceleration from rest at the origin.
#[derive(Debug, Clone, Copy)]
pub struct ConstantAcceleration(pub [f64; 2]);

impl PlatformMotion for ConstantAcceleration {
    fn at(&self, t: f64) -> PlatformState {
        let a = self.0;
        PlatformState {
            p: [0.5 * a[0] * t * t, 0.5 * a[1] * t * t],
            v: [a[0] * t, a[1] * t],
            a,
        }
    }
}

// ------------------------------------------------------------------ interpolation

/// A not-a-knot C2 cubic spline through samples at a uniform step: the cubic on the first two
/// intervals is one polynomial, and so is the one on the last two (third derivative continuous at
/// the second and the second-to-last knot). It reproduces any cubic exactly.
#[derive(Debug, Clone)]
pub struct NotAKnotSpline {
    t0: f64,
    dt: f64,
    /// Per interval: `p(s) = c0 + c1 s + c2 s^2 + c3 s^3`, `s = t - t_i`.
    coeffs: Vec<[f64; 4]>,
}

impl NotAKnotSpline {
    /// The spline through `y[k]` at `t0 + k dt`; needs at least four samples.
    pub fn new(t0: f64, dt: f64, y: &[f64]) -> Self {
        assert!(y.len() >= 4, "a not-a-knot spline needs four samples");
        assert!(dt > 0.0);
        let n = y.len() - 1; // intervals
                             // Second derivatives m[0..=n]. Interior rows i = 1..n-1:
                             // m[i-1] + 4 m[i] + m[i+1] = 6 (y[i-1] - 2 y[i] + y[i+1]) / dt^2.
                             // Not-a-knot: m[0] = 2 m[1] - m[2] and m[n] = 2 m[n-1] - m[n-2]; substituted into the first
                             // and last interior rows they become 6 m[1] = r[1] and 6 m[n-1] = r[n-1].
        let k = n - 1; // unknowns m[1..=n-1]
        let rhs: Vec<f64> = (1..n)
            .map(|i| 6.0 * (y[i - 1] - 2.0 * y[i] + y[i + 1]) / (dt * dt))
            .collect();
        let mut sub = vec![1.0; k];
        let mut diag = vec![4.0; k];
        let mut sup = vec![1.0; k];
        diag[0] = 6.0;
        sup[0] = 0.0;
        diag[k - 1] = 6.0;
        sub[k - 1] = 0.0;
        let inner = thomas(&sub, &diag, &sup, &rhs);
        let mut m = vec![0.0; n + 1];
        m[1..n].copy_from_slice(&inner);
        m[0] = 2.0 * m[1] - m[2];
        m[n] = 2.0 * m[n - 1] - m[n - 2];
        let coeffs = (0..n)
            .map(|i| {
                let c1 = (y[i + 1] - y[i]) / dt - dt * (2.0 * m[i] + m[i + 1]) / 6.0;
                [y[i], c1, 0.5 * m[i], (m[i + 1] - m[i]) / (6.0 * dt)]
            })
            .collect();
        NotAKnotSpline { t0, dt, coeffs }
    }

    /// `(p, p', p'')` at `t` (the end cubics extend beyond the samples).
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let u = (t - self.t0) / self.dt;
        let i = (u.floor().max(0.0) as usize).min(self.coeffs.len() - 1);
        let s = t - (self.t0 + i as f64 * self.dt);
        let c = &self.coeffs[i];
        (
            c[0] + s * (c[1] + s * (c[2] + s * c[3])),
            c[1] + s * (2.0 * c[2] + 3.0 * s * c[3]),
            2.0 * c[2] + 6.0 * s * c[3],
        )
    }
}

/// Solve a tridiagonal system (`sub[0]` and `sup[n-1]` unused).
fn thomas(sub: &[f64], diag: &[f64], sup: &[f64], rhs: &[f64]) -> Vec<f64> {
    let n = diag.len();
    let mut c = vec![0.0; n];
    let mut d = vec![0.0; n];
    c[0] = sup[0] / diag[0];
    d[0] = rhs[0] / diag[0];
    for i in 1..n {
        let den = diag[i] - sub[i] * c[i - 1];
        c[i] = sup[i] / den;
        d[i] = (rhs[i] - sub[i] * d[i - 1]) / den;
    }
    let mut x = vec![0.0; n];
    x[n - 1] = d[n - 1];
    for i in (0..n - 1).rev() {
        x[i] = d[i] - c[i] * x[i + 1];
    }
    x
}

/// Platform motion rebuilt from position samples at a uniform step by a not-a-knot spline per axis.
#[derive(Debug, Clone)]
pub struct SplinePlatform {
    x: NotAKnotSpline,
    y: NotAKnotSpline,
}

impl SplinePlatform {
    /// Through `(x[k], y[k])` at `t0 + k dt`.
    pub fn through(t0: f64, dt: f64, x: &[f64], y: &[f64]) -> Self {
        SplinePlatform {
            x: NotAKnotSpline::new(t0, dt, x),
            y: NotAKnotSpline::new(t0, dt, y),
        }
    }
}

impl PlatformMotion for SplinePlatform {
    fn at(&self, t: f64) -> PlatformState {
        let (px, vx, ax) = self.x.eval(t);
        let (py, vy, ay) = self.y.eval(t);
        PlatformState {
            p: [px, py],
            v: [vx, vy],
            a: [ax, ay],
        }
    }
}

// ------------------------------------------------------------------ dynamics

/// State: `d` (load minus attachment) and `w = d'`, in metres and m/s.
pub type State = [f64; 6];

/// The load hanging at rest below the attachment.
pub fn hanging(crane: &CraneParams) -> State {
    [0.0, 0.0, -crane.cable_length, 0.0, 0.0, 0.0]
}

/// The state for swing angles and rates in the coordinates of Eq. 126.
pub fn from_angles(crane: &CraneParams, theta: [f64; 2], rate: [f64; 2]) -> State {
    let h = crane.cable_length;
    let (sx, cx) = theta[0].sin_cos();
    let (sy, cy) = theta[1].sin_cos();
    let d = [h * sx * cy, h * sy, -h * cx * cy];
    // w = e_x theta_x' + e_y theta_y'.
    let ex = [h * cx * cy, 0.0, h * sx * cy];
    let ey = [-h * sx * sy, h * cy, h * cx * sy];
    [
        d[0],
        d[1],
        d[2],
        ex[0] * rate[0] + ey[0] * rate[1],
        ex[1] * rate[0] + ey[1] * rate[1],
        ex[2] * rate[0] + ey[2] * rate[1],
    ]
}

/// Swing angles of Eq. 126 from `d`: `theta_x = atan2(d_x, -d_z)`, `theta_y = asin(d_y / |d|)`.
pub fn angles(s: &State) -> [f64; 2] {
    let r = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
    [s[0].atan2(-s[2]), (s[1] / r).asin()]
}

/// Energy of the load relative to the attachment at rest: `m |w|^2 / 2 + m g d_z`.
pub fn energy(crane: &CraneParams, s: &State) -> f64 {
    let m = crane.load_mass;
    0.5 * m * (s[3] * s[3] + s[4] * s[4] + s[5] * s[5]) + m * crane.gravity * s[2]
}

/// `d/dt` of the state under platform acceleration `pa`.
#[inline]
fn rhs(crane: &CraneParams, pa: [f64; 2], s: &State) -> State {
    let (dx, dy, dz) = (s[0], s[1], s[2]);
    let (wx, wy, wz) = (s[3], s[4], s[5]);
    let dd = dx * dx + dy * dy + dz * dz;
    let g = crane.gravity;
    // Swing damping of Eq. 126 as a tangential force at the load (see the module docs), per unit mass.
    let (mut fx, mut fy, mut fz) = (0.0, 0.0, 0.0);
    if crane.swing_damping > 0.0 {
        let rho2 = dx * dx + dz * dz;
        let rho = rho2.sqrt();
        let c_m = crane.swing_damping / crane.load_mass;
        // e_x = (-dz, 0, dx)
        let rate_x = (-dz * wx + dx * wz) / rho2;
        let alpha = -c_m * rate_x / rho2;
        // e_y = (-dx dy / rho, rho, -dz dy / rho)
        let ey = [-dx * dy / rho, rho, -dz * dy / rho];
        let rate_y = (ey[0] * wx + ey[1] * wy + ey[2] * wz) / dd;
        let beta = -c_m * rate_y / dd;
        fx = -alpha * dz + beta * ey[0];
        fy = beta * ey[1];
        fz = alpha * dx + beta * ey[2];
    }
    // Tension per unit mass and per unit length of d.
    let lambda = (wx * wx + wy * wy + wz * wz - (dx * pa[0] + dy * pa[1] + dz * g)) / dd;
    [
        wx,
        wy,
        wz,
        -pa[0] - lambda * dx + fx,
        -pa[1] - lambda * dy + fy,
        -g - lambda * dz + fz,
    ]
}

// ------------------------------------------------------------------ integrator

/// Tolerances of the Dormand-Prince integrator (per component: `atol + rtol |y|`).
#[derive(Debug, Clone, Copy)]
pub struct Tolerances {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance [m, m/s].
    pub atol: f64,
}

impl Default for Tolerances {
    /// Tight: far below the micrometre errors the tests measure.
    fn default() -> Self {
        Tolerances {
            rtol: 1e-11,
            atol: 1e-13,
        }
    }
}

/// Integrator statistics.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stats {
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps.
    pub rejected: usize,
    /// Right-hand-side evaluations.
    pub evaluations: usize,
}

/// The result of a simulation at the requested times.
#[derive(Debug, Clone)]
pub struct Simulation {
    /// Sample times [s].
    pub t: Vec<f64>,
    /// State at each sample time.
    pub states: Vec<State>,
    /// Absolute load position in the plane [m], `P + d`.
    pub load: Vec<[f64; 2]>,
    /// Max `| |d| - h |` over the samples [m].
    pub max_constraint_violation: f64,
    /// Integrator statistics.
    pub stats: Stats,
}

// Dormand-Prince 5(4) tableau.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Error weights: 5th-order minus embedded 4th-order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

#[inline]
fn comb(y: &State, h: f64, terms: &[(f64, &State)]) -> State {
    let mut out = *y;
    for (c, k) in terms {
        for i in 0..6 {
            out[i] += h * c * k[i];
        }
    }
    out
}

/// [`simulate`] from the load hanging at rest ([`hanging`]) with the default tolerances.
pub fn simulate_from_rest(
    crane: &CraneParams,
    platform: &dyn PlatformMotion,
    times: &[f64],
) -> Simulation {
    simulate(
        crane,
        platform,
        times,
        hanging(crane),
        Tolerances::default(),
    )
}

/// Simulate from `initial` at `times[0]` and return the state at every time in `times`
/// (increasing). The platform motion must be smooth between consecutive times: steps never cross
/// a sample time, so that the knots of a spline are never stepped over.
pub fn simulate(
    crane: &CraneParams,
    platform: &dyn PlatformMotion,
    times: &[f64],
    initial: State,
    tol: Tolerances,
) -> Simulation {
    let h_len = crane.cable_length;
    let f = |t: f64, y: &State| rhs(crane, platform.at(t).a, y);
    let mut stats = Stats::default();
    let mut y = initial;
    let mut t = times[0];
    let mut k1 = f(t, &y);
    stats.evaluations += 1;
    let mut h = (times.get(1).map_or(1e-3, |t1| t1 - t)).min(1e-3);
    let mut states = Vec::with_capacity(times.len());
    let mut load = Vec::with_capacity(times.len());
    let mut max_violation: f64 = 0.0;
    let mut record = |t: f64, y: &State, states: &mut Vec<State>, load: &mut Vec<[f64; 2]>| {
        let p = platform.at(t).p;
        states.push(*y);
        load.push([p[0] + y[0], p[1] + y[1]]);
        let r = (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt();
        max_violation = max_violation.max((r - h_len).abs());
    };
    record(t, &y, &mut states, &mut load);
    for &t_next in &times[1..] {
        assert!(t_next > t, "times must increase");
        while t < t_next {
            // Land on the sample exactly; stretch a step by up to 1 % rather than leave a sliver.
            let last = t + 1.01 * h >= t_next;
            let step = if last { t_next - t } else { h };
            let k2 = f(t + C2 * step, &comb(&y, step, &[(A21, &k1)]));
            let k3 = f(t + C3 * step, &comb(&y, step, &[(A31, &k1), (A32, &k2)]));
            let k4 = f(
                t + C4 * step,
                &comb(&y, step, &[(A41, &k1), (A42, &k2), (A43, &k3)]),
            );
            let k5 = f(
                t + C5 * step,
                &comb(&y, step, &[(A51, &k1), (A52, &k2), (A53, &k3), (A54, &k4)]),
            );
            let k6 = f(
                t + step,
                &comb(
                    &y,
                    step,
                    &[(A61, &k1), (A62, &k2), (A63, &k3), (A64, &k4), (A65, &k5)],
                ),
            );
            let y_new = comb(
                &y,
                step,
                &[(B1, &k1), (B3, &k3), (B4, &k4), (B5, &k5), (B6, &k6)],
            );
            let t_new = if last { t_next } else { t + step };
            let k7 = f(t_new, &y_new);
            stats.evaluations += 6;
            let mut err2 = 0.0;
            for i in 0..6 {
                let e = step
                    * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
                let sc = tol.atol + tol.rtol * y[i].abs().max(y_new[i].abs());
                err2 += (e / sc) * (e / sc);
            }
            let err = (err2 / 6.0).sqrt();
            let factor = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if err <= 1.0 {
                stats.accepted += 1;
                t = t_new;
                y = y_new;
                k1 = k7; // first same as last
                         // A step cut short to land on a sample says nothing about the next one's size.
                if !last || factor < 1.0 {
                    h = step * factor;
                }
            } else {
                stats.rejected += 1;
                h = step * factor.min(1.0);
            }
            assert!(h > 1e-12, "step size underflow at t = {t}");
        }
        record(t, &y, &mut states, &mut load);
    }
    Simulation {
        t: times.to_vec(),
        states,
        load,
        max_constraint_violation: max_violation,
        stats,
    }
}

// ------------------------------------------------------------------ measures

/// Tracking and contour errors of a simulated load against a reference sampled at the same times.
#[derive(Debug, Clone, Copy)]
pub struct Errors {
    /// Max |load - reference| [m].
    pub max_tracking: f64,
    /// Max |load - reference| per axis [m].
    pub max_tracking_xy: [f64; 2],
    /// RMS of the tracking error per axis [m].
    pub rms_tracking_xy: [f64; 2],
    /// `sqrt(mean(e_x^2 + e_y^2))` [m].
    pub rms_tracking_norm: f64,
    /// Max distance of the load from the reference path [m].
    pub max_contour: f64,
    /// RMS of that distance [m].
    pub rms_contour: f64,
    /// Max |load - reference| after `motion_end` [m].
    pub residual: f64,
}

/// Errors of `load` against `reference` (both at the same times `t`). The contour error is the
/// distance to the path traced by the reference, rebuilt by not-a-knot splines through the
/// reference samples and refined `refine` times (the chord of a 16 ms polyline would be coarser
/// than the errors measured).
pub fn errors(
    t: &[f64],
    load: &[[f64; 2]],
    reference: &[[f64; 2]],
    motion_end: f64,
    refine: usize,
) -> Errors {
    let n = t.len();
    assert_eq!(load.len(), n);
    assert_eq!(reference.len(), n);
    let mut max_tracking: f64 = 0.0;
    let mut max_xy = [0.0f64; 2];
    let mut sum_xy = [0.0f64; 2];
    let mut residual: f64 = 0.0;
    for k in 0..n {
        let ex = load[k][0] - reference[k][0];
        let ey = load[k][1] - reference[k][1];
        let e = ex.hypot(ey);
        max_tracking = max_tracking.max(e);
        max_xy[0] = max_xy[0].max(ex.abs());
        max_xy[1] = max_xy[1].max(ey.abs());
        sum_xy[0] += ex * ex;
        sum_xy[1] += ey * ey;
        if t[k] > motion_end {
            residual = residual.max(e);
        }
    }
    let rms_xy = [(sum_xy[0] / n as f64).sqrt(), (sum_xy[1] / n as f64).sqrt()];
    let path = dense_path(t, reference, refine);
    let index = SegmentGrid::new(&path, 2.0 * max_tracking);
    let mut max_contour: f64 = 0.0;
    let mut sum_contour = 0.0;
    for (p, r) in load.iter().zip(reference) {
        // The reference point at the same time lies on the path: its distance bounds the search.
        let bound = (p[0] - r[0]).hypot(p[1] - r[1]);
        let c = index.distance(*p, bound);
        max_contour = max_contour.max(c);
        sum_contour += c * c;
    }
    Errors {
        max_tracking,
        max_tracking_xy: max_xy,
        rms_tracking_xy: rms_xy,
        rms_tracking_norm: ((sum_xy[0] + sum_xy[1]) / n as f64).sqrt(),
        max_contour,
        rms_contour: (sum_contour / n as f64).sqrt(),
        residual,
    }
}

/// The reference path as a dense polyline without repeated points.
pub fn dense_path(t: &[f64], reference: &[[f64; 2]], refine: usize) -> Vec<[f64; 2]> {
    let dt = t[1] - t[0];
    let xs: Vec<f64> = reference.iter().map(|p| p[0]).collect();
    let ys: Vec<f64> = reference.iter().map(|p| p[1]).collect();
    let sx = NotAKnotSpline::new(t[0], dt, &xs);
    let sy = NotAKnotSpline::new(t[0], dt, &ys);
    let mut out: Vec<[f64; 2]> = Vec::with_capacity(t.len() * refine);
    let m = (t.len() - 1) * refine;
    for j in 0..=m {
        let tj = t[0] + dt * j as f64 / refine as f64;
        let p = [sx.eval(tj).0, sy.eval(tj).0];
        if out
            .last()
            .is_none_or(|q| (p[0] - q[0]).hypot(p[1] - q[1]) > 1e-12)
        {
            out.push(p);
        }
    }
    out
}

/// Squared distance from `p` to the segment `a b`.
#[inline]
fn segment_distance2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
    let (vx, vy) = (p[0] - a[0], p[1] - a[1]);
    let uu = ux * ux + uy * uy;
    let s = if uu > 0.0 {
        ((vx * ux + vy * uy) / uu).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (dx, dy) = (vx - s * ux, vy - s * uy);
    dx * dx + dy * dy
}

/// Distance from `p` to the polyline `path` (brute force).
pub fn distance_to_polyline(p: [f64; 2], path: &[[f64; 2]]) -> f64 {
    if path.len() == 1 {
        return (p[0] - path[0][0]).hypot(p[1] - path[0][1]);
    }
    path.windows(2)
        .map(|w| segment_distance2(p, w[0], w[1]))
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

/// The segments of a polyline bucketed in square cells, for exact nearest-segment queries within
/// a known bound: a segment within `bound` of `p` touches a cell within `ceil(bound / cell)` of
/// the cell of `p`.
struct SegmentGrid<'a> {
    path: &'a [[f64; 2]],
    cell: f64,
    buckets: std::collections::HashMap<(i64, i64), Vec<usize>>,
}

impl<'a> SegmentGrid<'a> {
    /// Cells no smaller than `min_cell` nor than the longest segment.
    fn new(path: &'a [[f64; 2]], min_cell: f64) -> Self {
        let longest = path
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .fold(0.0, f64::max);
        let cell = min_cell.max(longest).max(1e-9);
        let mut buckets: std::collections::HashMap<(i64, i64), Vec<usize>> =
            std::collections::HashMap::new();
        for (i, w) in path.windows(2).enumerate() {
            let (x0, x1) = (w[0][0].min(w[1][0]), w[0][0].max(w[1][0]));
            let (y0, y1) = (w[0][1].min(w[1][1]), w[0][1].max(w[1][1]));
            for cx in (x0 / cell).floor() as i64..=(x1 / cell).floor() as i64 {
                for cy in (y0 / cell).floor() as i64..=(y1 / cell).floor() as i64 {
                    buckets.entry((cx, cy)).or_default().push(i);
                }
            }
        }
        SegmentGrid {
            path,
            cell,
            buckets,
        }
    }

    /// Distance from `p` to the polyline, given that it is at most `bound`.
    fn distance(&self, p: [f64; 2], bound: f64) -> f64 {
        if self.path.len() == 1 {
            return (p[0] - self.path[0][0]).hypot(p[1] - self.path[0][1]);
        }
        let reach = (bound / self.cell).ceil() as i64;
        if reach > 64 {
            return distance_to_polyline(p, self.path);
        }
        let (cx, cy) = (
            (p[0] / self.cell).floor() as i64,
            (p[1] / self.cell).floor() as i64,
        );
        let mut best2 = bound * bound * (1.0 + 1e-12) + 1e-300;
        for i in cx - reach..=cx + reach {
            for j in cy - reach..=cy + reach {
                if let Some(segs) = self.buckets.get(&(i, j)) {
                    for &k in segs {
                        best2 = best2.min(segment_distance2(p, self.path[k], self.path[k + 1]));
                    }
                }
            }
        }
        best2.sqrt()
    }
}
