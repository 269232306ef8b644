//! A shaped crane command (thesis Section 7.3.1, the benchmark of Tables 11-14): the load reference
//! convolved with a shaper's impulses, sent to the platform per axis, verified like a plan, with the
//! platform forces of Eq. 153 from the commanded motion and the simulated swing.

use nalgebra::{Vector2, Vector4};

use super::ShapedReference;
use crate::cancel::Cancel;
use crate::crane_sim::SimError;
use crate::model::Crane;
use crate::motion::{Kinematics, Reference, ReferenceTable};
use crate::planning::{verify_positions, CranePlan, Grid, Verified};

/// The unshaped load reference, but "in motion" until the shaped command ends: the residual is
/// measured once the platform has stopped.
struct MotionUntil<'a> {
    inner: &'a dyn Reference,
    motion_end: f64,
}

impl Reference for MotionUntil<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn motion_end(&self) -> f64 {
        self.motion_end
    }
    fn end_time(&self) -> f64 {
        self.inner.end_time()
    }
    fn eval(&self, t: f64, out: &mut [Kinematics]) {
        self.inner.eval(t, out)
    }
}

/// The shaped command on `grid` and its verification against the *unshaped* reference.
///
/// The returned plan has the planner's layout (one entry per `grid.step`): the platform command
/// (exact in position, velocity and acceleration), the unshaped load reference, the *simulated*
/// swing of the decimated motion, and, where the platform is known, the forces of Eq. 153 with the
/// commanded platform motion and that swing (its rates by central differences of the simulation at
/// its own step). The peaks are those of the output samples (every `grid.ratio`-th).
pub fn shaped_plan(
    crane: &Crane,
    shaped: &ShapedReference,
    grid: &Grid,
    cancel: &Cancel,
) -> Result<(CranePlan, Verified), SimError> {
    let n = grid.n_steps + 1;
    let mut plan = CranePlan {
        step: grid.step,
        ..Default::default()
    };
    let measured = MotionUntil {
        inner: shaped.inner(),
        motion_end: shaped.motion_end(),
    };
    // The unshaped reference once at the half steps: the load reference of the response, and the
    // verification's measurements and contour polyline.
    let table =
        ReferenceTable::sample_checked(&measured, 0.5 * grid.step, 2 * grid.n_steps, cancel)?;
    let mut k2 = [Kinematics::default(); 2];
    for i in 0..2 {
        plan.platform[i].reserve(n);
        plan.load_reference[i].reserve(n);
    }
    for (k, lr) in table.samples().iter().step_by(2).enumerate().take(n) {
        if k % 8192 == 0 {
            cancel.check()?;
        }
        let t = k as f64 * grid.step;
        shaped.eval(t, &mut k2);
        plan.peak_speed = plan.peak_speed.max(k2[0].v.hypot(k2[1].v));
        plan.peak_acceleration = plan.peak_acceleration.max(k2[0].a.hypot(k2[1].a));
        for i in 0..2 {
            plan.platform[i].push(k2[i]);
            plan.load_reference[i].push(lr[i].p);
        }
    }
    let x: Vec<f64> = plan.platform[0].iter().map(|k| k.p).collect();
    let y: Vec<f64> = plan.platform[1].iter().map(|k| k.p).collect();
    let v = verify_positions(crane, &measured, Some(&table), grid, &x, &y, cancel)?;

    let theta = &v.simulated.theta;
    let sub = grid.substeps;
    plan.swing = [
        theta[0].iter().step_by(sub).copied().collect(),
        theta[1].iter().step_by(sub).copied().collect(),
    ];
    if let Some(p) = crane.platform {
        let h_sim = grid.verification_step();
        let last = theta[0].len() - 1;
        let mut f = [Vec::with_capacity(n), Vec::with_capacity(n)];
        let mut peak = 0.0f64;
        for k in 0..n.min(plan.swing[0].len()) {
            let i = (k * sub).min(last);
            let (im, ip) = (i.saturating_sub(1), (i + 1).min(last));
            let span = (ip - im) as f64 * h_sim;
            let d = |a: &Vec<f64>| (a[ip] - a[im]) / span;
            let dd = |a: &Vec<f64>| {
                if ip - im == 2 {
                    (a[ip] - 2.0 * a[i] + a[im]) / (h_sim * h_sim)
                } else {
                    0.0
                }
            };
            let q_u = Vector2::new(theta[0][i], theta[1][i]);
            let pk = (&plan.platform[0][k], &plan.platform[1][k]);
            let qd = Vector4::new(pk.0.v, pk.1.v, d(&theta[0]), d(&theta[1]));
            let qdd = Vector4::new(pk.0.a, pk.1.a, dd(&theta[0]), dd(&theta[1]));
            let u = crane.platform_forces(&p, &q_u, &qd, &qdd);
            if k % grid.ratio == 0 {
                peak = peak.max(u[0].hypot(u[1]));
            }
            f[0].push(u[0]);
            f[1].push(u[1]);
        }
        plan.forces = Some(f);
        plan.peak_force = Some(peak);
    }
    Ok((plan, v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::PlanarTrajectory;
    use crate::shaping::{Mode, Shaper, ShaperKind};

    #[test]
    fn zv_command_leaves_little_residual_swing_and_keeps_the_layout() {
        let crane = Crane::table10();
        let traj = PlanarTrajectory::thesis_circle(1.0, 6.0, 3.0);
        let mode = Mode::new(crane.natural_frequency(), crane.damping_ratio());
        let zv = Shaper::design(ShaperKind::Zv, mode, 0.05).unwrap();
        let unshaped = Shaper::unshaped();
        let residual = |s: Shaper| {
            let shaped = ShapedReference::new(Box::new(traj.clone()) as Box<dyn Reference>, s);
            let end = shaped.end_time();
            let n_out = (end / 0.01 - 1e-9).ceil() as usize;
            let grid = Grid {
                step: 1e-3,
                output_step: 0.01,
                ratio: 10,
                substeps: 2,
                n_steps: n_out * 10,
                end_time: n_out as f64 * 0.01,
            };
            let (plan, v) = shaped_plan(&crane, &shaped, &grid, &Cancel::never()).unwrap();
            assert_eq!(plan.platform[0].len(), grid.n_steps + 1);
            assert_eq!(plan.swing[0].len(), grid.n_steps + 1);
            v.metrics_at_step.residual_swing
        };
        let (with_zv, without) = (residual(zv), residual(unshaped));
        assert!(
            with_zv < 0.05 * without,
            "ZV residual {with_zv:e} vs unshaped {without:e}"
        );
    }
}
