//! The closed loop of Figure 25: encoders -> forward kinematics (Eq. 97) and filtered speeds ->
//! MPC on the tensions -> motor torques (Eq. 95) -> first-order current loop -> the robot
//! (rigid or flexible cables), integrated by RK4 with sub-steps of the control period.

use std::time::Instant;

use nalgebra::{Matrix3, Vector3};

use super::controller::{fit_dmd, Formulation, MpcSettings, StepInput, TensionMpc};
use super::path::Trajectory3;
use super::plant::{assemble, parts, CableModel, CablePlant, State};
use super::robot::{motor_kinematics, Robot};
use super::CsprError;
use crate::cancel::Cancel;
use crate::motion::Reference;
use crate::numeric::rk4_step;

/// Sensors and actuators (Section 4.4.1; defaults where the thesis gives none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensors {
    /// Encoder counts per motor revolution (14 400).
    pub encoder_counts: u32,
    /// Cut-off of the first-order low pass after the backward difference of the angles (Hz).
    pub speed_filter_cutoff: f64,
    /// Bandwidth of the first-order current loop (Hz; 2 kHz).
    pub current_bandwidth: f64,
    /// Motor torque constant (N m/A), for the currents of Eq. 96.
    pub torque_constant: Option<f64>,
}

impl Default for Sensors {
    fn default() -> Self {
        Sensors {
            encoder_counts: 14_400,
            speed_filter_cutoff: 20.0,
            current_bandwidth: 2000.0,
            torque_constant: None,
        }
    }
}

/// One closed-loop simulation.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Robot.
    pub robot: Robot,
    /// Cable model of the simulated plant.
    pub model: CableModel,
    /// Unilateral cables.
    pub unilateral: bool,
    /// Reference.
    pub trajectory: Trajectory3,
    /// Controller.
    pub mpc: MpcSettings,
    /// Sensors and current loop.
    pub sensors: Sensors,
    /// RK4 sub-steps per control period.
    pub substeps: usize,
}

/// Per-run series and metrics.
#[derive(Debug, Clone, Default)]
pub struct RunResult {
    /// Control instants (s).
    pub t: Vec<f64>,
    /// Reference position.
    pub reference: [Vec<f64>; 3],
    /// True end-effector position.
    pub position: [Vec<f64>; 3],
    /// Position estimated from the encoders.
    pub estimated_position: [Vec<f64>; 3],
    /// Commanded tensions (MPC output), per cable.
    pub tension_command: [Vec<f64>; 3],
    /// Lower tension bound of each step, per cable (the envelope may tighten it).
    pub tension_lower: [Vec<f64>; 3],
    /// Upper tension bound of each step, per cable.
    pub tension_upper: [Vec<f64>; 3],
    /// Actual cable tensions, per cable.
    pub tension: [Vec<f64>; 3],
    /// Commanded motor torques (Eq. 95), per motor.
    pub torque: [Vec<f64>; 3],
    /// Commanded currents (Eq. 96) when a torque constant is given.
    pub current: Option<[Vec<f64>; 3]>,
    /// Contour error of each sample (m).
    pub contour_error: Vec<f64>,
    /// Metrics.
    pub metrics: Metrics,
}

/// What the simulation measured.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Metrics {
    /// Largest contour error (m).
    pub max_contour_error: f64,
    /// RMS contour error (m).
    pub rms_contour_error: f64,
    /// Contour distance between the true and the estimated pose at the start (m): the static
    /// deflection the encoders cannot see.
    pub static_deflection: f64,
    /// Smallest actual tension (N).
    pub min_tension: f64,
    /// Largest actual tension (N).
    pub max_tension: f64,
    /// Largest amount by which a commanded tension left its bounds (N).
    pub worst_bound_violation: f64,
    /// Largest amount by which the QP's own solution left the bounds before it was clamped (N).
    pub qp_bound_residual: f64,
    /// Time with at least one cable slack (s).
    pub slack_time: f64,
    /// Control steps whose QP failed (the previous tensions were held).
    pub qp_failures: usize,
    /// Time with a commanded tension on its lower bound (s).
    pub lower_bound_active_time: f64,
    /// Time with a commanded tension on its upper bound (s).
    pub upper_bound_active_time: f64,
    /// Time with a commanded tension on a bound tightened by the motor envelope (s).
    pub envelope_active_time: f64,
    /// Whether the contour error is measured in the plane (planar path) or in 3-D.
    pub planar_contour: bool,
    /// Condensing and QP time per control step (µs): mean, 99th percentile, max.
    pub solve_time_us: [f64; 3],
}

/// First-order speed filter after a backward difference.
#[derive(Debug, Clone, Copy)]
struct SpeedFilter {
    alpha: f64,
    last: Vector3<f64>,
    speed: Vector3<f64>,
}

impl SpeedFilter {
    fn update(&mut self, theta: &Vector3<f64>, dt: f64) -> Vector3<f64> {
        let raw = (theta - self.last) / dt;
        self.last = *theta;
        self.speed += (raw - self.speed) * self.alpha;
        self.speed
    }
}

fn quantise(theta: f64, counts: u32) -> f64 {
    let q = std::f64::consts::TAU / counts as f64;
    (theta / q).round() * q
}

/// Validate a scenario's numbers the solver depends on.
fn check(s: &Scenario) -> Result<(), CsprError> {
    s.robot.validate()?;
    let m = &s.mpc;
    let param = |name: &'static str, message: &str| CsprError::Parameter {
        name,
        message: message.into(),
    };
    if !(m.sample_time.is_finite() && m.sample_time > 0.0) {
        return Err(param("sample_time", "must be positive"));
    }
    if m.control_horizon == 0 || m.prediction_horizon < m.control_horizon {
        return Err(param(
            "control_horizon",
            "must be at least 1 and at most the prediction horizon",
        ));
    }
    let [lo, hi] = m.tension_bounds;
    if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi) {
        return Err(param(
            "tension_bounds",
            "must be finite with 0 <= min < max",
        ));
    }
    if s.substeps == 0 {
        return Err(param("substeps", "must be at least 1"));
    }
    Ok(())
}

/// 3-D (or planar) distance from points to a polyline, searching the segments near each
/// sample's own time first (the reference is sampled at the same instants).
fn contour_errors(reference: &[Vector3<f64>], points: &[Vector3<f64>], planar: bool) -> Vec<f64> {
    let flat = |v: &Vector3<f64>| {
        if planar {
            Vector3::new(v.x, v.y, 0.0)
        } else {
            *v
        }
    };
    let refs: Vec<Vector3<f64>> = reference.iter().map(flat).collect();
    let n = refs.len();
    let seg = |k: usize, q: &Vector3<f64>| -> f64 {
        let (a, b) = (refs[k], refs[(k + 1).min(n - 1)]);
        let d = b - a;
        let l2 = d.norm_squared();
        let s = if l2 > 0.0 {
            ((q - a).dot(&d) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (a + d * s - q).norm()
    };
    // Window of +-1000 samples (2 s at 2 ms), then the whole path if the window's best point is
    // farther than the nearest vertex outside it could possibly be... the whole path is scanned
    // only when the windowed distance exceeds 1 cm.
    points
        .iter()
        .enumerate()
        .map(|(k, q)| {
            let q = flat(q);
            let (lo, hi) = (k.saturating_sub(1000), (k + 1000).min(n.saturating_sub(1)));
            let mut best = (lo..=hi).map(|j| seg(j, &q)).fold(f64::INFINITY, f64::min);
            if best > 0.01 {
                best = (0..n).map(|j| seg(j, &q)).fold(best, f64::min);
            }
            best
        })
        .collect()
}

/// Run one closed-loop simulation.
pub fn simulate(s: &Scenario, cancel: &Cancel) -> Result<RunResult, CsprError> {
    check(s)?;
    let rb = &s.robot;
    let dt = s.mpc.sample_time;
    let end = s.trajectory.end_time();
    let steps = (end / dt).round() as usize + 1;
    let [p0, _, _] = s.trajectory.at(0.0);
    if !rb.in_workspace(&p0) {
        return Err(CsprError::Workspace { time: 0.0 });
    }
    // Encoder zero at the unloaded length: l_i0 = |p_ref(0) - a_i|, theta = 0 at the start.
    let l0 = rb.cables(&p0).lengths;
    let plant = CablePlant {
        robot: rb.clone(),
        model: s.model,
        unilateral: s.unilateral,
        l0,
    };
    let p_true = plant
        .equilibrium(&Vector3::zeros(), &p0)
        .ok_or(CsprError::Equilibrium)?;
    let t_true = rb
        .tensions_for(&p_true, &Vector3::zeros())
        .ok_or(CsprError::Equilibrium)?;
    let t_est = rb
        .tensions_for(&p0, &Vector3::zeros())
        .ok_or(CsprError::Equilibrium)?;
    let mut x: State = assemble(
        &p_true,
        &Vector3::zeros(),
        &Vector3::zeros(),
        &Vector3::zeros(),
    );
    let mut tau_act = t_true * rb.drum_radius;

    // Reference samples at the control instants (and over the horizon past the end).
    let horizon = s.mpc.prediction_horizon;
    let refs: Vec<[Vector3<f64>; 3]> = (0..steps + horizon)
        .map(|k| s.trajectory.at((k as f64 * dt).min(end)))
        .collect();
    let erd = s.mpc.formulation == Formulation::Erd;
    let window = s.mpc.erd_window;
    let snaps: Vec<[f64; 9]> = if erd {
        refs.iter().map(stack).collect()
    } else {
        Vec::new()
    };
    // The reference must stay in the workspace, and every rest point must be holdable statically
    // within the tension bounds.
    if let Some(k) = refs[..steps].iter().position(|r| !rb.in_workspace(&r[0])) {
        return Err(CsprError::Workspace {
            time: k as f64 * dt,
        });
    }
    let [tmin_b, tmax_b] = s.mpc.tension_bounds;
    for (time, p) in s.trajectory.rest_points() {
        let t = rb
            .tensions_for(&p, &Vector3::zeros())
            .ok_or(CsprError::Workspace { time })?;
        if let Some(i) = (0..3).find(|&i| !(t[i] >= tmin_b && t[i] <= tmax_b)) {
            return Err(CsprError::Tension {
                time,
                cable: i + 1,
                tension: t[i],
                min: tmin_b,
                max: tmax_b,
            });
        }
    }
    let reference_model = if erd {
        let fit = if window == 0 {
            &snaps[..steps]
        } else {
            &snaps[..window.max(3).min(snaps.len())]
        };
        Some(fit_dmd(fit, s.mpc.erd_rank_tolerance).ok_or(CsprError::ReferenceModel)?)
    } else {
        None
    };
    let mut mpc = TensionMpc::new(rb, s.mpc.clone(), reference_model.as_ref());
    let nc = s.mpc.control_horizon;
    let [tmin, tmax] = s.mpc.tension_bounds;
    let bounds_at = |k: usize| -> ([f64; 3], [f64; 3], [bool; 3], [bool; 3]) {
        let mut lo = [tmin; 3];
        let mut hi = [tmax; 3];
        let (mut lo_env, mut hi_env) = ([false; 3], [false; 3]);
        if let Some(env) = &s.mpc.motor_envelope {
            let [p, v, a] = &refs[k.min(refs.len() - 1)];
            let mk = motor_kinematics(rb, &l0, p, v, a);
            for i in 0..3 {
                let (_, w, al) = mk[i];
                let avail = env.torque(w);
                let inertial = rb.motor_inertia * al + rb.motor_friction * w;
                let up = (avail - inertial) / rb.drum_radius;
                let dn = (-avail - inertial) / rb.drum_radius;
                if up < hi[i] {
                    hi[i] = up;
                    hi_env[i] = true;
                }
                if dn > lo[i] {
                    lo[i] = dn;
                    lo_env[i] = true;
                }
            }
        }
        (lo, hi, lo_env, hi_env)
    };

    let counts = s.sensors.encoder_counts.max(1);
    let mut filter = SpeedFilter {
        alpha: 1.0 - (-std::f64::consts::TAU * s.sensors.speed_filter_cutoff * dt).exp(),
        last: Vector3::zeros(),
        speed: Vector3::zeros(),
    };
    let mut u_prev = t_est;
    let (mut p_prev, mut v_prev) = (p0, Vector3::zeros());
    let wc = std::f64::consts::TAU * s.sensors.current_bandwidth;
    let h = dt / s.substeps as f64;

    let mut out = RunResult {
        current: s.sensors.torque_constant.map(|_| Default::default()),
        ..Default::default()
    };
    let mut times_us = Vec::with_capacity(steps);
    let mut est_points = Vec::with_capacity(steps);
    let mut metrics = Metrics {
        min_tension: f64::INFINITY,
        max_tension: f64::NEG_INFINITY,
        ..Default::default()
    };
    let mut true_points = Vec::with_capacity(steps);
    for k in 0..steps {
        cancel.check().map_err(CsprError::Stopped)?;
        if k % 256 == 0 {
            cancel.report(k as f64 / steps as f64);
        }
        let t = k as f64 * dt;
        // Sensing: quantised encoders, forward kinematics, filtered speeds.
        let [_, _, th, _] = parts(&x);
        let thm = Vector3::from_fn(|i, _| quantise(th[i], counts));
        let w_est = filter.update(&thm, dt);
        let rho: [f64; 3] = std::array::from_fn(|i| l0[i] - rb.drum_radius * thm[i]);
        let p_est = rb.forward_kinematics(&rho).unwrap_or(p_prev);
        let vmat: Matrix3<f64> = rb.cables(&p_est).v;
        let v_est = vmat
            .transpose()
            .lu()
            .solve(&(-w_est * rb.drum_radius))
            .unwrap_or(v_prev);

        let bounds: Vec<([f64; 3], [f64; 3])> = (0..nc)
            .map(|j| {
                let (lo, hi, _, _) = bounds_at(k + j);
                (lo, hi)
            })
            .collect();
        let (lo0, hi0, lo_env, hi_env) = bounds_at(k);
        let clock = Instant::now();
        if erd && window > 0 && k > 0 {
            // The DMD window moves with the step (Eqs. 22-25 on the samples k .. k + window).
            let hi = (k + window.max(3)).min(snaps.len());
            let model = fit_dmd(&snaps[k.min(hi - 3)..hi], s.mpc.erd_rank_tolerance)
                .ok_or(CsprError::ReferenceModel)?;
            mpc.set_reference_model(&model);
        }
        let vmat_now = rb.cables(&p_est).v;
        let step = mpc.step(
            &vmat_now,
            &StepInput {
                p: p_est,
                v: v_est,
                p_prev,
                v_prev,
                u_prev,
                reference: stack(&refs[k]),
                reference_acc_prev: refs[k.saturating_sub(1)][2],
                bounds: &bounds,
            },
        );
        times_us.push(clock.elapsed().as_secs_f64() * 1e6);
        if !step.solved {
            metrics.qp_failures += 1;
        }
        metrics.qp_bound_residual = metrics.qp_bound_residual.max(step.raw_violation);
        let u = step.tension;
        let mut on_lower = false;
        let mut on_upper = false;
        let mut on_env = false;
        for i in 0..3 {
            let viol = (lo0[i] - u[i]).max(u[i] - hi0[i]).max(0.0);
            metrics.worst_bound_violation = metrics.worst_bound_violation.max(viol);
            if (u[i] - lo0[i]).abs() < 1e-6 {
                on_lower = true;
                on_env |= lo_env[i];
            }
            if (u[i] - hi0[i]).abs() < 1e-6 {
                on_upper = true;
                on_env |= hi_env[i];
            }
        }
        metrics.lower_bound_active_time += if on_lower { dt } else { 0.0 };
        metrics.upper_bound_active_time += if on_upper { dt } else { 0.0 };
        metrics.envelope_active_time += if on_env { dt } else { 0.0 };

        // Eq. 95: tau = J theta''_ref + f_v theta'_ref + r T_mpc.
        let [pr, vr, ar] = &refs[k];
        let mk = motor_kinematics(rb, &l0, pr, vr, ar);
        let tau_cmd = Vector3::from_fn(|i, _| {
            rb.motor_inertia * mk[i].2 + rb.motor_friction * mk[i].1 + rb.drum_radius * u[i]
        });

        // Record this instant.
        let e = plant.evaluate(&x, &tau_act);
        let [pt, _, _, _] = parts(&x);
        out.t.push(t);
        for i in 0..3 {
            out.reference[i].push(pr[i]);
            out.position[i].push(pt[i]);
            out.estimated_position[i].push(p_est[i]);
            out.tension_command[i].push(u[i]);
            out.tension_lower[i].push(lo0[i]);
            out.tension_upper[i].push(hi0[i]);
            out.tension[i].push(e.tension[i]);
            out.torque[i].push(tau_cmd[i]);
            if let (Some(cur), Some(kt)) = (out.current.as_mut(), s.sensors.torque_constant) {
                cur[i].push(tau_cmd[i] / kt);
            }
            metrics.min_tension = metrics.min_tension.min(e.tension[i]);
            metrics.max_tension = metrics.max_tension.max(e.tension[i]);
        }
        true_points.push(pt);
        est_points.push(p_est);

        // Plant over one control period, the current loop exact: tau(t) = tau_cmd +
        // (tau(t_k) - tau_cmd) exp(-wc (t - t_k)).
        let tau0 = tau_act;
        let torque_at = |tl: f64| tau_cmd + (tau0 - tau_cmd) * (-wc * tl).exp();
        for j in 0..s.substeps {
            let tl = j as f64 * h;
            if plant.evaluate(&x, &torque_at(tl)).slack.iter().any(|&b| b) {
                metrics.slack_time += h;
            }
            let mut f = |tt: f64, xs: &State| plant.evaluate(xs, &torque_at(tt)).derivative;
            x = rk4_step(&mut f, tl, &x, h);
            plant.impact(&mut x);
        }
        if !x.iter().all(|v| v.is_finite()) {
            return Err(CsprError::Diverged { time: t });
        }
        tau_act = torque_at(dt);
        u_prev = u;
        p_prev = p_est;
        v_prev = v_est;
    }

    let ref_points: Vec<Vector3<f64>> = refs[..steps].iter().map(|r| r[0]).collect();
    let planar = {
        let z0 = ref_points[0].z;
        ref_points.iter().all(|p| (p.z - z0).abs() < 1e-9)
    };
    metrics.planar_contour = planar;
    let ce = contour_errors(&ref_points, &true_points, planar);
    metrics.max_contour_error = ce.iter().copied().fold(0.0, f64::max);
    metrics.rms_contour_error = (ce.iter().map(|e| e * e).sum::<f64>() / ce.len() as f64).sqrt();
    let d0 = true_points[0] - est_points[0];
    metrics.static_deflection = if planar {
        (d0.x * d0.x + d0.y * d0.y).sqrt()
    } else {
        d0.norm()
    };
    let mut sorted = times_us.clone();
    sorted.sort_by(f64::total_cmp);
    let mean = times_us.iter().sum::<f64>() / times_us.len().max(1) as f64;
    let p99 = sorted[((sorted.len() as f64 * 0.99) as usize).min(sorted.len() - 1)];
    metrics.solve_time_us = [mean, p99, sorted.last().copied().unwrap_or(0.0)];
    out.contour_error = ce;
    out.metrics = metrics;
    Ok(out)
}

fn stack(r: &[Vector3<f64>; 3]) -> [f64; 9] {
    std::array::from_fn(|i| r[i / 3][i % 3])
}
