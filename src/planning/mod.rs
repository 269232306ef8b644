//! Crane motion planning by stable inversion of the internal dynamics (thesis Chapter 7).
//!
//! The load of an overhead crane is at `y = q_A + g(q_U)` (Eq. 145). With
//! `y'' = q_A'' + J_g q_U'' + gamma_g` (Eq. 147) the unactuated subsystem (Eq. 144) becomes the
//! internal dynamics (Eq. 148),
//! which is unstable for the load itself. Redefining the output at `beta h` along the cable
//! (Eqs. 149-150) gives the stabilised internal dynamics, Eq. 151:
//!
//! `[M_UU - beta M_AU^T J_g] q_U'' + [C_U - beta M_AU^T gamma_g] = F_U - M_AU^T y_ref''`
//!
//! stable for `0 < beta < 1`, integrated here by RK4 at `step` from rest. The platform reference
//! follows from Eq. 152 (`q_A = y_ref - g(q_U*)`, ...) and, when the platform masses are known, the
//! actuator forces from Eq. 153.
//!
//! Linearised about the hanging equilibrium, Eq. 151 is per axis
//! `(1 - beta) m h^2 theta'' + c_theta theta' + m g h theta = 0`: its poles move out along a
//! circle-like locus as beta approaches 1 (the mode stiffens as `1 / sqrt(1 - beta)`), which is what
//! limits beta for a fixed-step integrator.
#![allow(non_snake_case)]

mod beta;
mod error;
mod kernel;
mod peaks;
mod verify;

use beta::MAX_LIMIT_PLANS;
pub use beta::{
    choose_beta, integrator_bound, rk4_ratio, BetaBounds, BetaChoice, BetaRule, DEFAULT_RK4_MARGIN,
};
pub use error::PlanningError;
pub use peaks::{LimitViolation, Limits, Peaks};
pub use verify::{
    check_integrable, plan_and_verify, verify_positions, Grid, PlanSpec, Verified, VerifiedPlan,
};

use nalgebra::{Complex, Vector2, Vector4};

use crate::cancel::{Cancel, Stopped};
use crate::model::Crane;
use crate::motion::{Kinematics, Reference, ReferenceTable};

/// A platform motion at the integration step, every series with one entry per step (at
/// `k * step`): what the planner returns, and what `shaping` returns for a shaped command, so
/// that both are verified and rendered alike.
#[derive(Debug, Clone, Default)]
pub struct CranePlan {
    /// Integration step (s).
    pub step: f64,
    /// Platform position, velocity and acceleration (Eq. 152), x and y.
    pub platform: [Vec<Kinematics>; 2],
    /// Load reference position, x and y.
    pub load_reference: [Vec<f64>; 2],
    /// Swing angles `q_U*` (rad): planned (Eq. 151), or simulated for a shaped command.
    pub swing: [Vec<f64>; 2],
    /// Platform forces of Eq. 153 (N), where the platform is known.
    pub forces: Option<[Vec<f64>; 2]>,
    /// Peak platform speed (norm of the planar velocity) (m/s).
    pub peak_speed: f64,
    /// Peak platform acceleration (norm) (m/s^2).
    pub peak_acceleration: f64,
    /// Peak force (norm) (N), where computed.
    pub peak_force: Option<f64>,
}

/// Poles of the linearised zero dynamics of Eq. 151 at `beta` (both swing axes: two equal pairs).
pub fn internal_dynamics_poles(crane: &Crane, beta: f64) -> Vec<Complex<f64>> {
    let (m, h, c, g) = (
        crane.load_mass,
        crane.cable_length,
        crane.swing_damping,
        crane.gravity,
    );
    let a = (1.0 - beta) * m * h * h;
    let (b, k) = (c, m * g * h);
    let disc = b * b - 4.0 * a * k;
    let pair = if disc >= 0.0 {
        [
            Complex::new((-b + disc.sqrt()) / (2.0 * a), 0.0),
            Complex::new((-b - disc.sqrt()) / (2.0 * a), 0.0),
        ]
    } else {
        let im = (-disc).sqrt() / (2.0 * a);
        [
            Complex::new(-b / (2.0 * a), im),
            Complex::new(-b / (2.0 * a), -im),
        ]
    };
    vec![pair[0], pair[1], pair[0], pair[1]]
}

/// Nyquist frequency of sampling at `output_step` (rad/s): `pi / output_step`.
pub fn nyquist_frequency(output_step: f64) -> f64 {
    std::f64::consts::PI / output_step
}

/// A warning when the fastest internal-dynamics pole at `beta` lies above the Nyquist frequency
/// of `output_step` (its natural frequency `|lambda|` against `pi / output_step`): the points a
/// controller receives then alias the internal dynamics (consecutive acceleration samples jump),
/// and the motion it executes from them is not the one planned at `step`.
pub fn aliasing_warning(crane: &Crane, beta: f64, output_step: f64) -> Option<String> {
    let fastest = internal_dynamics_poles(crane, beta)
        .iter()
        .map(|p| p.norm())
        .fold(0.0, f64::max);
    let nyquist = nyquist_frequency(output_step);
    (fastest > nyquist).then(|| {
        format!(
            "aliasing: the fastest internal-dynamics pole ({fastest:.1} rad/s at beta = {beta}) lies above the Nyquist frequency of output_step ({nyquist:.1} rad/s at {output_step} s); the sampled platform acceleration is aliased and the executed motion differs from the plan at step (see metrics against metrics_at_step; nyquist_fraction lowers the automatic beta)"
        )
    })
}

/// Integrate Eq. 151 by RK4 at `step` over `n_steps` steps and build the platform plan (Eq. 152-153).
pub fn plan(
    crane: &Crane,
    reference: &dyn Reference,
    beta: f64,
    step: f64,
    n_steps: usize,
    cancel: &Cancel,
) -> Result<CranePlan, PlanningError> {
    let table = reference_table(reference, step, n_steps, cancel)?;
    plan_on(crane, reference, &table, beta, step, n_steps, cancel)
}

/// The reference at every half step `j * step / 2`, `j = 0..=2 n_steps`: the instants at which
/// the planner's RK4 evaluates it (and, at the default two substeps, the verification's).
/// Stops at `cancel` (a long move's table is millions of samples).
pub fn reference_table(
    reference: &dyn Reference,
    step: f64,
    n_steps: usize,
    cancel: &Cancel,
) -> Result<ReferenceTable, Stopped> {
    ReferenceTable::sample_checked(reference, 0.5 * step, 2 * n_steps, cancel)
}

/// [`plan`] on a reference already tabulated by [`reference_table`] (shared by the plans of the
/// automatic beta and by the verification).
///
/// RK4's stages read the table where it holds their instant bit for bit: the first at
/// `t_k = k step` (shared with the outputs of Eq. 152, which need the same `q_U''`), the middle
/// two at `t_k + step / 2` (one evaluation for both), the last at `t_k + step`; where the table's
/// `j step / 2` rounds differently, `reference` is evaluated at the stage's own instant, so the
/// plan is the one of the textbook loop to the last bit. The terms of Eq. 151 come from one sine
/// and cosine per angle and a closed-form 2x2 solve (`kernel`).
pub fn plan_on(
    crane: &Crane,
    reference: &dyn Reference,
    table: &ReferenceTable,
    beta: f64,
    step: f64,
    n_steps: usize,
    cancel: &Cancel,
) -> Result<CranePlan, PlanningError> {
    let n = n_steps + 1;
    let samples = table.samples();
    if table.step() != 0.5 * step || samples.len() < 2 * n_steps + 1 {
        return Err(PlanningError::TableMismatch);
    }
    let kern = kernel::SwingKernel::new(crane, beta);
    let h = crane.cable_length;
    let th = table.step();
    // The reference acceleration at `t`, from table row `j` if the row is at `t` exactly.
    let acc = |j: usize, t: f64| {
        if (j as f64 * th).to_bits() == t.to_bits() {
            [samples[j][0].a, samples[j][1].a]
        } else {
            let mut r = [Kinematics::default(); 2];
            reference.eval(t, &mut r);
            [r[0].a, r[1].a]
        }
    };
    // State [theta_x, theta_y, theta_x', theta_y'] and its derivative of Eq. 151.
    let f = |x: &[f64; 4], ydd: [f64; 2]| -> [f64; 4] {
        let a = kern.swing_acceleration_sc([x[0].sin_cos(), x[1].sin_cos()], [x[2], x[3]], ydd);
        [x[2], x[3], a[0], a[1]]
    };

    let mut out = CranePlan {
        step,
        ..Default::default()
    };
    for i in 0..2 {
        out.platform[i].reserve(n);
        out.load_reference[i].reserve(n);
        out.swing[i].reserve(n);
    }
    let platform = crane.platform;
    let mut forces = platform.map(|_| [Vec::with_capacity(n), Vec::with_capacity(n)]);
    let mut x = [0.0f64; 4];
    // Peak load-reference acceleration so far, for the diagnosis of a divergence.
    let mut peak_reference_acceleration = 0.0f64;
    let (half, sixth) = (0.5 * step, step / 6.0);
    for k in 0..n {
        let t = k as f64 * step;
        let mut own = [Kinematics::default(); 2];
        let r = if ((2 * k) as f64 * th).to_bits() == t.to_bits() {
            &samples[2 * k]
        } else {
            reference.eval(t, &mut own);
            &own
        };
        let (sx, cx) = x[0].sin_cos();
        let (sy, cy) = x[1].sin_cos();
        let (wx, wy) = (x[2], x[3]);
        // RK4's first stage is Eq. 151 at (t_k, x_k): the q_U'' that Eq. 152 needs.
        let qdd_u = kern.swing_acceleration_sc([(sx, cx), (sy, cy)], [wx, wy], [r[0].a, r[1].a]);
        peak_reference_acceleration = peak_reference_acceleration.max(r[0].a.hypot(r[1].a));
        // Eq. 152, with g, J_g and gamma_g of Eqs. 145-147.
        let q_a = [r[0].p - h * (sx * cy), r[1].p - h * sy];
        let (j00, j01, j10, j11) = (h * (cx * cy), h * (-sx * sy), h * 0.0, h * cy);
        let gamma = [
            h * (-sx * cy * wx * wx - 2.0 * cx * sy * wx * wy - sx * cy * wy * wy),
            h * (-sy * wy * wy),
        ];
        let qd_a = [
            r[0].v - (j00 * wx + j01 * wy),
            r[1].v - (j10 * wx + j11 * wy),
        ];
        let qdd_a = [
            r[0].a - (j00 * qdd_u[0] + j01 * qdd_u[1]) - gamma[0],
            r[1].a - (j10 * qdd_u[0] + j11 * qdd_u[1]) - gamma[1],
        ];
        if !(q_a.iter().chain(&qd_a).chain(&qdd_a).all(|v| v.is_finite())) {
            return Err(diverged(crane, t, peak_reference_acceleration));
        }
        for i in 0..2 {
            out.platform[i].push(Kinematics {
                p: q_a[i],
                v: qd_a[i],
                a: qdd_a[i],
            });
            out.load_reference[i].push(r[i].p);
            out.swing[i].push(x[i]);
        }
        out.peak_speed = out
            .peak_speed
            .max((qd_a[0] * qd_a[0] + qd_a[1] * qd_a[1]).sqrt());
        out.peak_acceleration = out
            .peak_acceleration
            .max((qdd_a[0] * qdd_a[0] + qdd_a[1] * qdd_a[1]).sqrt());
        if let (Some(p), Some(fs)) = (platform.as_ref(), forces.as_mut()) {
            // Eq. 153.
            let u = crane.platform_forces(
                p,
                &Vector2::new(x[0], x[1]),
                &Vector4::new(qd_a[0], qd_a[1], wx, wy),
                &Vector4::new(qdd_a[0], qdd_a[1], qdd_u[0], qdd_u[1]),
            );
            fs[0].push(u[0]);
            fs[1].push(u[1]);
            out.peak_force = Some(out.peak_force.unwrap_or(0.0).max(u.norm()));
        }
        if k + 1 == n {
            break;
        }
        if k % 8192 == 0 {
            cancel.check()?;
            cancel.report(k as f64 / n as f64);
        }
        // RK4 (as `numeric::rk4_step`, operation for operation).
        let k1 = [wx, wy, qdd_u[0], qdd_u[1]];
        let mid = acc(2 * k + 1, t + 0.5 * step);
        let x2: [f64; 4] = std::array::from_fn(|i| x[i] + k1[i] * half);
        let k2 = f(&x2, mid);
        let x3: [f64; 4] = std::array::from_fn(|i| x[i] + k2[i] * half);
        let k3 = f(&x3, mid);
        let x4: [f64; 4] = std::array::from_fn(|i| x[i] + k3[i] * step);
        let k4 = f(&x4, acc(2 * k + 2, t + step));
        x = std::array::from_fn(|i| x[i] + (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * sixth);
    }
    out.forces = forces;
    Ok(out)
}

fn diverged(crane: &Crane, t: f64, peak_acceleration: f64) -> PlanningError {
    PlanningError::Diverged {
        t,
        peak_reference_acceleration: peak_acceleration,
        gravity: crane.gravity,
        cable_length: crane.cable_length,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chapter6_crane_internal_dynamics_poles_at_0_99() {
        // Thesis Section 6.4: -17.86 +/- 25.73i for the Table 8 crane at alpha (here beta) = 0.99.
        let p = internal_dynamics_poles(&Crane::table8(), 0.99);
        assert!((p[0].re + 17.86).abs() < 0.005, "{}", p[0]);
        assert!((p[0].im.abs() - 25.73).abs() < 0.005, "{}", p[0]);
    }

    #[test]
    fn poles_are_stable_exactly_inside_the_unit_interval() {
        let crane = Crane::table10();
        for beta in [0.1, 0.5, 0.9, 0.9999] {
            assert!(internal_dynamics_poles(&crane, beta)
                .iter()
                .all(|p| p.re < 0.0));
        }
        assert!(internal_dynamics_poles(&crane, 1.0001)
            .iter()
            .any(|p| p.re > 0.0));
    }
}

#[cfg(test)]
mod golden {
    use super::*;
    use crate::crane_sim::{reference_path, verify_crane, PlatformSpline};
    use crate::motion::PlanarTrajectory;

    /// Thesis Section 7.3.2.1 (test case 1, numerical): beta 0.9999, RK4 at 1 ms; the thesis reports
    /// a max load tracking error of 0.008 mm and RMS 0.004 mm.
    #[test]
    fn chapter7_test1_circle_8s() {
        let crane = Crane::table10();
        let traj = PlanarTrajectory::thesis_circle(2.0, 8.0, 4.0);
        let step = 1e-3;
        let n = 14_000;
        let cancel = Cancel::never();
        let p = plan(&crane, &traj, 0.9999, step, n, &cancel).unwrap();
        let x: Vec<f64> = p.platform[0].iter().map(|k| k.p).collect();
        let y: Vec<f64> = p.platform[1].iter().map(|k| k.p).collect();
        let spline = PlatformSpline::through(0.0, step, &x, &y);
        let index = reference_path(&traj, None, step);
        let verify = |spline: &PlatformSpline| {
            let run = verify_crane(
                &crane,
                &traj,
                None,
                &index,
                spline,
                14.0,
                step / 2.0,
                2,
                &cancel,
            );
            run.unwrap().0
        };
        let m = verify(&spline);
        eprintln!("{m:?}");
        assert!(m.max_tracking_error < 1e-5, "max {}", m.max_tracking_error);
        assert!(m.rms_tracking_error < 5e-6, "rms {}", m.rms_tracking_error);
        assert!(
            m.rms_tracking_error_xy.iter().all(|&e| e < 5e-6),
            "rms {:?}",
            m.rms_tracking_error_xy
        );
        // Decimated to 16 ms, as uploaded to the controller.
        let xd: Vec<f64> = x.iter().step_by(16).copied().collect();
        let yd: Vec<f64> = y.iter().step_by(16).copied().collect();
        let spline = PlatformSpline::through(0.0, 0.016, &xd, &yd);
        let m16 = verify(&spline);
        eprintln!("{m16:?}");
    }
}
