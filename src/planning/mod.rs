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
mod verify;

pub use beta::{
    choose_beta, integrator_bound, rk4_ratio, BetaChoice, BetaRule, Limits, DEFAULT_RK4_MARGIN,
    MAX_LIMIT_PLANS,
};
pub use error::PlanningError;
pub use verify::{
    check_integrable, plan_and_verify, verify_positions, Grid, PlanSpec, Verified, VerifiedPlan,
};

use nalgebra::{Complex, Vector2, Vector4};

use crate::cancel::Cancel;
use crate::model::Crane;
use crate::motion::{Kinematics, Reference};
use crate::numeric::rk4_step;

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

/// Integrate Eq. 151 by RK4 at `step` over `n_steps` steps and build the platform plan (Eq. 152-153).
pub fn plan(
    crane: &Crane,
    reference: &dyn Reference,
    beta: f64,
    step: f64,
    n_steps: usize,
    cancel: &Cancel,
) -> Result<CranePlan, PlanningError> {
    let yref = |t: f64| {
        let mut r = [Kinematics::default(); 2];
        reference.eval(t, &mut r);
        r
    };
    // Eq. 151 solved for q_U''.
    let swing_acc = |t: f64, q: &Vector2<f64>, w: &Vector2<f64>| -> Vector2<f64> {
        let r = yref(t);
        let ydd = Vector2::new(r[0].a, r[1].a);
        let (M_AUt, M_UU, C_U, F_U, J, gamma) = crane.internal_dynamics_terms(q, w);
        let lhs = M_UU - beta * M_AUt * J;
        let rhs = F_U - M_AUt * ydd - C_U + beta * M_AUt * gamma;
        lhs.lu()
            .solve(&rhs)
            .unwrap_or_else(|| Vector2::new(f64::NAN, f64::NAN))
    };
    let mut f = |t: f64, x: &Vector4<f64>| {
        let (q, w) = (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]));
        let a = swing_acc(t, &q, &w);
        Vector4::new(w[0], w[1], a[0], a[1])
    };

    let n = n_steps + 1;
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
    let mut x = Vector4::zeros();
    // Peak load-reference acceleration so far, for the diagnosis of a divergence.
    let mut peak_reference_acceleration = 0.0f64;
    for k in 0..n {
        let t = k as f64 * step;
        let (q, w) = (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]));
        let qdd_u = swing_acc(t, &q, &w);
        let r = yref(t);
        peak_reference_acceleration = peak_reference_acceleration.max(r[0].a.hypot(r[1].a));
        // Eq. 152.
        let q_a = Vector2::new(r[0].p, r[1].p) - crane.output_offset(&q);
        let J = crane.output_jacobian(&q);
        let qd_a = Vector2::new(r[0].v, r[1].v) - J * w;
        let qdd_a = Vector2::new(r[0].a, r[1].a) - J * qdd_u - crane.output_centripetal(&q, &w);
        if !(q_a
            .iter()
            .chain(qd_a.iter())
            .chain(qdd_a.iter())
            .all(|v| v.is_finite()))
        {
            return Err(diverged(crane, t, peak_reference_acceleration));
        }
        for i in 0..2 {
            out.platform[i].push(Kinematics {
                p: q_a[i],
                v: qd_a[i],
                a: qdd_a[i],
            });
            out.load_reference[i].push(r[i].p);
            out.swing[i].push(q[i]);
        }
        out.peak_speed = out.peak_speed.max(qd_a.norm());
        out.peak_acceleration = out.peak_acceleration.max(qdd_a.norm());
        if let (Some(p), Some(fs)) = (platform.as_ref(), forces.as_mut()) {
            // Eq. 153.
            let u = crane.platform_forces(
                p,
                &q,
                &Vector4::new(qd_a[0], qd_a[1], w[0], w[1]),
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
        }
        x = rk4_step(&mut f, t, &x, step);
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
    use crate::motion::{Law, Path, PlanarTrajectory, Timing};
    use crate::sim::{reference_path, verify_crane, PlatformSpline};

    /// Thesis Section 7.3.2.1 (test case 1, numerical): beta 0.9999, RK4 at 1 ms; the thesis reports
    /// a max load tracking error of 0.008 mm and RMS 0.004 mm.
    #[test]
    fn chapter7_test1_circle_8s() {
        let crane = Crane::table10();
        let path = Path::Circle {
            center: [0.0, 0.0],
            radius: 0.2,
            start_angle: 0.0,
            turns: 1.0,
            clockwise: false,
        };
        let traj = PlanarTrajectory::new(
            &path,
            Timing {
                law: Law::Poly7,
                start: 2.0,
                duration: 8.0,
                hold: 4.0,
            },
        );
        let step = 1e-3;
        let n = 14_000;
        let cancel = Cancel::never();
        let p = plan(&crane, &traj, 0.9999, step, n, &cancel).unwrap();
        let x: Vec<f64> = p.platform[0].iter().map(|k| k.p).collect();
        let y: Vec<f64> = p.platform[1].iter().map(|k| k.p).collect();
        let spline = PlatformSpline::through(0.0, step, &x, &y);
        let index = reference_path(&traj, step);
        let (m, _) =
            verify_crane(&crane, &traj, &index, &spline, 14.0, step / 2.0, 2, &cancel).unwrap();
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
        let (m16, _) =
            verify_crane(&crane, &traj, &index, &spline, 14.0, step / 2.0, 2, &cancel).unwrap();
        eprintln!("{m16:?}");
    }
}
