//! The closed loop: the controller of [`super::design::prepare`] driving the true (nonlinear)
//! plant, integrated by RK4 with `substeps` per sample under a zero-order-hold input.
//!
//! At every sample `k`: the sensors read the plant (encoder quantisation of every coordinate,
//! speed by backward difference through a first-order low pass, the output as the plant's
//! nonlinear output map of the measured coordinates); the controller forms
//! `x(k) = [x_d(k) − x_d(k−1); y(k)]` and `ρ(k)` and solves its QP; the command
//! `u(k) = u(k−1) + Δu(k)` goes through the optional delay (samples) and first-order actuator lag,
//! plus the input disturbances, into the plant until `k + 1`.

// Dense numerical kernels index several arrays with one loop variable.
#![allow(clippy::needless_range_loop)]

use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use super::controller::Controller;
use super::design::{prepare, Prepared};
use super::reference::{Formulation, ReferenceModelKind};
use super::{MpcError, MpcSettings};
use crate::cancel::Cancel;
use crate::model::{linearize, Plant};
use crate::motion::Reference;

/// How the run starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Initial {
    /// At rest where the output equals the reference's start, with the holding input as `u(−1)`.
    StaticEquilibrium,
    /// Zero state, `u(−1) = 0`.
    Rest,
}

/// Encoders and speed estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensors {
    /// Counts per revolution of each coordinate (pulses per revolution times the decoding
    /// factor); the quantum is `2π / counts` (rad, or the coordinate's unit for linear plants).
    pub counts_per_revolution: Vec<f64>,
    /// Cutoff of the first-order low pass after the backward difference (Hz).
    pub speed_filter_cutoff: f64,
}

/// A step of the input disturbance from `time` on (added to the plant input).
#[derive(Debug, Clone, PartialEq)]
pub struct Disturbance {
    /// Start time (s).
    pub time: f64,
    /// Value per input.
    pub value: Vec<f64>,
}

/// Settings of the closed-loop simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationSettings {
    /// Initial condition.
    pub initial: Initial,
    /// RK4 substeps per sample.
    pub substeps: usize,
    /// Sensors (`None`: exact state).
    pub sensors: Option<Sensors>,
    /// First-order actuator lag bandwidth (Hz), `None`: ideal actuator.
    pub actuator_bandwidth: Option<f64>,
    /// Input delay (samples).
    pub delay: usize,
    /// Input disturbance steps.
    pub disturbances: Vec<Disturbance>,
    /// Time simulated after the reference's end (s).
    pub hold: f64,
    /// On a failed QP, hold the input (`Δu = 0`) and count the failure instead of stopping.
    pub hold_on_failure: bool,
    /// Record the controller's data `(x, ρ, u(k−1))` of every step.
    pub record_trace: bool,
}

/// Solve-time statistics of the control steps (µs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SolveTime {
    /// Mean.
    pub mean: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// Metrics of a run (lengths in the output's unit).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Metrics {
    /// `max |y − r|` over the run, true output.
    pub max_tracking_error: f64,
    /// RMS of `y − r` over the run.
    pub rms_tracking_error: f64,
    /// `max |u|` (command).
    pub max_input: f64,
    /// `max |Δu|`.
    pub max_move: f64,
    /// Largest amount by which the command, its moves or the true output (relative to the
    /// reference when the bounds are) left their bounds (0 when all held).
    pub worst_bound_violation: f64,
    /// Steps with at least one active constraint.
    pub active_constraint_steps: usize,
    /// Steps whose QP failed (input held).
    pub qp_failures: usize,
    /// Largest KKT residual of a step.
    pub max_kkt_residual: f64,
    /// Solve times.
    pub solve_time_us: SolveTime,
}

/// The controller's data at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceStep {
    /// Augmented state `x(k)`.
    pub x: Vec<f64>,
    /// Reference parameter `ρ(k)`.
    pub rho: Vec<f64>,
    /// `u(k−1)`.
    pub u_prev: Vec<f64>,
}

/// One closed-loop run.
#[derive(Debug, Clone)]
pub struct Run {
    /// Formulation.
    pub formulation: Formulation,
    /// Reference model (`erd` only).
    pub reference_model: Option<ReferenceModelKind>,
    /// Sample times (s).
    pub t: Vec<f64>,
    /// Reference per output.
    pub reference: Vec<Vec<f64>>,
    /// True output per output.
    pub output: Vec<Vec<f64>>,
    /// Measured output per output.
    pub measured_output: Vec<Vec<f64>>,
    /// Command per input.
    pub input: Vec<Vec<f64>>,
    /// Move per input.
    pub moves: Vec<Vec<f64>>,
    /// Active constraint rows per step.
    pub active_constraints: Vec<usize>,
    /// Metrics.
    pub metrics: Metrics,
    /// Holding input at the start.
    pub initial_input: Vec<f64>,
    /// Controller data per step (when recorded).
    pub trace: Vec<TraceStep>,
}

/// Static equilibrium with `h(z) = r`: solve `b(z, 0) = B(z) u`, `h(z) = r` for `(z, u)` by
/// Newton from the linearised solution.
pub fn static_equilibrium(plant: &dyn Plant, r: &[f64]) -> Result<(Vec<f64>, Vec<f64>), MpcError> {
    let n = plant.dofs();
    let m = plant.inputs();
    let lin = linearize(plant);
    let mut big = DMatrix::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&lin.stiffness);
    big.view_mut((0, n), (n, m)).copy_from(&(-&lin.input));
    big.view_mut((n, 0), (m, n)).copy_from(&lin.output);
    let mut rhs = DVector::zeros(n + m);
    for i in 0..m {
        rhs[n + i] = r[i];
    }
    let fail = || {
        MpcError::setting(
            "simulation.initial",
            "no static equilibrium at the reference's start",
        )
    };
    let mut w = big.clone().lu().solve(&rhs).ok_or_else(fail)?;
    let zero = DVector::zeros(n);
    let residual = |w: &DVector<f64>| {
        let z = w.rows(0, n).into_owned();
        let u = w.rows(n, m).into_owned();
        let mut b = DVector::zeros(n);
        plant.bias(&z, &zero, &mut b);
        let mut bm = DMatrix::zeros(n, m);
        plant.input_matrix(&z, &mut bm);
        let mut y = DVector::zeros(m);
        plant.output(&z, &mut y);
        let mut f = DVector::zeros(n + m);
        f.rows_mut(0, n).copy_from(&(b - bm * u));
        for i in 0..m {
            f[n + i] = y[i] - r[i];
        }
        f
    };
    for _ in 0..50 {
        let f = residual(&w);
        if f.amax() < 1e-14 {
            break;
        }
        let mut jac = DMatrix::zeros(n + m, n + m);
        for j in 0..n + m {
            let mut wp = w.clone();
            let mut wm = w.clone();
            let h = 1e-7 * (1.0 + w[j].abs());
            wp[j] += h;
            wm[j] -= h;
            jac.set_column(j, &((residual(&wp) - residual(&wm)) / (2.0 * h)));
        }
        let step = jac.lu().solve(&f).ok_or_else(fail)?;
        w -= step;
    }
    if residual(&w).amax() > 1e-9 || w.iter().any(|v| !v.is_finite()) {
        return Err(fail());
    }
    Ok((
        w.rows(0, n).iter().copied().collect(),
        w.rows(n, m).iter().copied().collect(),
    ))
}

/// The plant's accelerations without allocating: the closed form when the plant has one, else
/// its (exact for linear plants) linearisation `M⁻¹ (B u − D z' − K z)`.
struct Dynamics<'a> {
    plant: &'a dyn Plant,
    closed_form: bool,
    minv_k: DMatrix<f64>,
    minv_d: DMatrix<f64>,
    minv_b: DMatrix<f64>,
}

impl<'a> Dynamics<'a> {
    fn new(plant: &'a dyn Plant) -> Result<Self, MpcError> {
        let n = plant.dofs();
        let m = plant.inputs();
        let mut probe = vec![0.0; n];
        let closed_form =
            plant.acceleration(&vec![0.0; n], &vec![0.0; n], &vec![0.0; m], &mut probe);
        let lin = linearize(plant);
        let minv = lin
            .mass
            .clone()
            .try_inverse()
            .ok_or_else(|| MpcError::setting("plant", "the mass matrix is singular"))?;
        Ok(Dynamics {
            plant,
            closed_form,
            minv_k: &minv * &lin.stiffness,
            minv_d: &minv * &lin.damping,
            minv_b: &minv * &lin.input,
        })
    }

    fn accel(&self, z: &[f64], zd: &[f64], u: &[f64], out: &mut [f64]) {
        if self.closed_form && self.plant.acceleration(z, zd, u, out) {
            return;
        }
        let n = z.len();
        for i in 0..n {
            let mut s = 0.0;
            for j in 0..n {
                s -= self.minv_k[(i, j)] * z[j] + self.minv_d[(i, j)] * zd[j];
            }
            for (j, uj) in u.iter().enumerate() {
                s += self.minv_b[(i, j)] * uj;
            }
            out[i] = s;
        }
    }
}

/// Simulate the closed loop of `settings` on `plant` tracking `reference`.
pub fn simulate(
    plant: &dyn Plant,
    settings: &MpcSettings,
    sim: &SimulationSettings,
    reference: &dyn Reference,
    cancel: &Cancel,
) -> Result<Run, MpcError> {
    validate_simulation(sim, plant)?;
    let t_s = settings.sample_time;
    let steps = ((reference.end_time() + sim.hold) / t_s).round() as usize;
    let prepared = prepare(plant, settings, reference, steps, cancel)?;
    run(plant, settings, sim, &prepared, steps, cancel)
}

fn validate_simulation(sim: &SimulationSettings, plant: &dyn Plant) -> Result<(), MpcError> {
    if sim.substeps == 0 || sim.substeps > 1000 {
        return Err(e("simulation.substeps", "must be between 1 and 1000"));
    }
    if !(sim.hold.is_finite() && sim.hold >= 0.0) {
        return Err(e("simulation.hold", "must be non-negative and finite"));
    }
    if let Some(s) = &sim.sensors {
        if s.counts_per_revolution.len() != plant.dofs() {
            return Err(e(
                "simulation.sensors.counts_per_revolution",
                format!("needs {} entries (one per coordinate)", plant.dofs()),
            ));
        }
        if s.counts_per_revolution
            .iter()
            .any(|c| !(c.is_finite() && *c >= 1.0))
        {
            return Err(e(
                "simulation.sensors.counts_per_revolution",
                "entries must be at least 1",
            ));
        }
        if !(s.speed_filter_cutoff.is_finite() && s.speed_filter_cutoff > 0.0) {
            return Err(e(
                "simulation.sensors.speed_filter_cutoff",
                "must be positive and finite",
            ));
        }
    }
    if let Some(b) = sim.actuator_bandwidth {
        if !(b.is_finite() && b > 0.0) {
            return Err(e(
                "simulation.actuator.bandwidth",
                "must be positive and finite",
            ));
        }
    }
    if sim.delay > 10_000 {
        return Err(e("simulation.delay", "must be at most 10000 samples"));
    }
    for (i, d) in sim.disturbances.iter().enumerate() {
        if !d.time.is_finite()
            || d.value.len() != plant.inputs()
            || d.value.iter().any(|v| !v.is_finite())
        {
            return Err(e(
                format!("simulation.disturbances.{i}"),
                format!("needs a finite time and {} finite values", plant.inputs()),
            ));
        }
    }
    Ok(())
}

/// Run the prepared controller for `steps` steps.
pub fn run(
    plant: &dyn Plant,
    settings: &MpcSettings,
    sim: &SimulationSettings,
    prepared: &Prepared,
    steps: usize,
    cancel: &Cancel,
) -> Result<Run, MpcError> {
    let n = plant.dofs();
    let m = plant.inputs();
    let p = m;
    let t_s = settings.sample_time;
    let plan = &prepared.plan;
    let cond = &prepared.condensed;
    let dynamics = Dynamics::new(plant)?;

    // initial state
    let r0: Vec<f64> = plan.at(0).iter().map(|k| k.p).collect();
    let (z0, u0) = match sim.initial {
        Initial::StaticEquilibrium => static_equilibrium(plant, &r0)?,
        Initial::Rest => (vec![0.0; n], vec![0.0; m]),
    };
    let lag = sim
        .actuator_bandwidth
        .map(|b| 2.0 * std::f64::consts::PI * b);
    let nx = 2 * n + if lag.is_some() { m } else { 0 };
    let mut state = vec![0.0; nx];
    state[..n].copy_from_slice(&z0);
    if lag.is_some() {
        state[2 * n..].copy_from_slice(&u0);
    }

    let mut controller = Controller::new(cond, settings.qp_solver);
    let samples = steps + 1;
    let mut out = Run {
        formulation: settings.formulation,
        reference_model: (settings.formulation == Formulation::Erd)
            .then_some(settings.reference_model),
        t: Vec::with_capacity(samples),
        reference: vec![Vec::with_capacity(samples); p],
        output: vec![Vec::with_capacity(samples); p],
        measured_output: vec![Vec::with_capacity(samples); p],
        input: vec![Vec::with_capacity(samples); m],
        moves: vec![Vec::with_capacity(samples); m],
        active_constraints: Vec::with_capacity(samples),
        metrics: Metrics::default(),
        initial_input: u0.clone(),
        trace: Vec::new(),
    };

    // sensors
    let quantum: Option<Vec<f64>> = sim.sensors.as_ref().map(|s| {
        s.counts_per_revolution
            .iter()
            .map(|c| 2.0 * std::f64::consts::PI / c)
            .collect()
    });
    let alpha = sim.sensors.as_ref().map_or(0.0, |s| {
        (-2.0 * std::f64::consts::PI * s.speed_filter_cutoff * t_s).exp()
    });
    let quantise = |z: &[f64], o: &mut [f64]| match &quantum {
        Some(q) => {
            for i in 0..n {
                o[i] = (z[i] / q[i]).round() * q[i];
            }
        }
        None => o.copy_from_slice(&z[..n]),
    };
    let mut zm = vec![0.0; n];
    let mut zm_prev = vec![0.0; n];
    quantise(&state[..n], &mut zm_prev);
    let mut speed = vec![0.0; n];
    let mut xd = vec![0.0; 2 * n];
    let mut xd_prev = vec![0.0; 2 * n];
    xd_prev[..n].copy_from_slice(&zm_prev);
    let mut zvec = DVector::zeros(n);
    let mut yvec = DVector::zeros(p);
    let mut x_aug = vec![0.0; cond.states];
    let mut rho = vec![0.0; cond.reference_len];
    let mut u_prev = u0.clone();
    let mut du = vec![0.0; m];
    let mut delay_line: std::collections::VecDeque<Vec<f64>> =
        (0..sim.delay).map(|_| u0.clone()).collect();
    let mut times = Vec::with_capacity(samples);
    // RK4 scratch
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) = (
        vec![0.0; nx],
        vec![0.0; nx],
        vec![0.0; nx],
        vec![0.0; nx],
        vec![0.0; nx],
    );
    let mut torque = vec![0.0; m];
    let mut dist = vec![0.0; m];
    let mut disturbances = sim.disturbances.clone();
    disturbances.sort_by(|a, b| a.time.total_cmp(&b.time));
    let kkt_tol = 1e-6;
    let (mut sum_sq, mut max_err) = (0.0, 0.0f64);
    let mut worst_violation = 0.0f64;
    let ib = settings.input_bounds.as_ref();
    let mb = settings.move_bounds.as_ref();
    let ob = settings.output_bounds.as_ref();

    for k in 0..samples {
        cancel.check()?;
        cancel.report(k as f64 / samples as f64);
        let t = k as f64 * t_s;
        // true output
        zvec.as_mut_slice().copy_from_slice(&state[..n]);
        plant.output(&zvec, &mut yvec);
        let y_true: Vec<f64> = yvec.iter().copied().collect();
        // sensors
        if sim.sensors.is_some() {
            quantise(&state[..n], &mut zm);
            for i in 0..n {
                let raw = (zm[i] - zm_prev[i]) / t_s;
                speed[i] = alpha * speed[i] + (1.0 - alpha) * raw;
            }
        } else {
            zm.copy_from_slice(&state[..n]);
            speed.copy_from_slice(&state[n..2 * n]);
        }
        xd[..n].copy_from_slice(&zm);
        xd[n..].copy_from_slice(&speed);
        zvec.as_mut_slice().copy_from_slice(&zm);
        plant.output(&zvec, &mut yvec);
        for i in 0..2 * n {
            x_aug[i] = xd[i] - xd_prev[i];
        }
        for i in 0..p {
            x_aug[2 * n + i] = yvec[i];
        }
        // controller
        let started = Instant::now();
        plan.parameter(k, &mut rho);
        let result = controller.step(&x_aug, &rho, &u_prev, &mut du);
        times.push(started.elapsed().as_secs_f64() * 1e6);
        if sim.record_trace {
            out.trace.push(TraceStep {
                x: x_aug.clone(),
                rho: rho.clone(),
                u_prev: u_prev.clone(),
            });
        }
        let active = match result {
            Ok(rep) if rep.kkt_residual <= kkt_tol * (1.0 + controller.problem().g.amax()) => {
                out.metrics.max_kkt_residual = out.metrics.max_kkt_residual.max(rep.kkt_residual);
                rep.active
            }
            Ok(rep) => {
                if !sim.hold_on_failure {
                    return Err(MpcError::Qp {
                        step: k,
                        time: t,
                        error: crate::numeric::qp::QpError::Numerical {
                            status: format!("KKT residual {:e} above tolerance", rep.kkt_residual),
                        },
                    });
                }
                out.metrics.qp_failures += 1;
                du.fill(0.0);
                0
            }
            Err(f) => {
                if !sim.hold_on_failure {
                    return Err(match f.describe() {
                        Some(constraint) => MpcError::Infeasible {
                            step: k,
                            time: t,
                            constraint,
                        },
                        None => MpcError::Qp {
                            step: k,
                            time: t,
                            error: f.error,
                        },
                    });
                }
                out.metrics.qp_failures += 1;
                du.fill(0.0);
                0
            }
        };
        let u: Vec<f64> = u_prev.iter().zip(&du).map(|(a, b)| a + b).collect();
        // record
        out.t.push(t);
        let rk = plan.at(k);
        for i in 0..p {
            let e = y_true[i] - rk[i].p;
            sum_sq += e * e;
            max_err = max_err.max(e.abs());
            out.reference[i].push(rk[i].p);
            out.output[i].push(y_true[i]);
            out.measured_output[i].push(yvec[i]);
            if let Some(o) = ob {
                let v = if o.relative_to_reference {
                    e
                } else {
                    y_true[i]
                };
                worst_violation = worst_violation
                    .max(o.bounds.min[i] - v)
                    .max(v - o.bounds.max[i]);
            }
        }
        for i in 0..m {
            out.input[i].push(u[i]);
            out.moves[i].push(du[i]);
            out.metrics.max_input = out.metrics.max_input.max(u[i].abs());
            out.metrics.max_move = out.metrics.max_move.max(du[i].abs());
            if let Some(b) = ib {
                worst_violation = worst_violation.max(b.min[i] - u[i]).max(u[i] - b.max[i]);
            }
            if let Some(b) = mb {
                worst_violation = worst_violation.max(b.min[i] - du[i]).max(du[i] - b.max[i]);
            }
        }
        out.active_constraints.push(active);
        if active > 0 {
            out.metrics.active_constraint_steps += 1;
        }
        xd_prev.copy_from_slice(&xd);
        zm_prev.copy_from_slice(&zm);
        u_prev.copy_from_slice(&u);
        if k + 1 == samples {
            break;
        }
        // actuator: delay, then lag (in the ODE), plus disturbances
        let applied = if sim.delay > 0 {
            delay_line.push_back(u.clone());
            delay_line.pop_front().unwrap_or_else(|| u.clone())
        } else {
            u
        };
        let h = t_s / sim.substeps as f64;
        for s in 0..sim.substeps {
            let ts = t + s as f64 * h;
            dist.fill(0.0);
            for d in disturbances
                .iter()
                .take_while(|d| d.time <= ts + 1e-12 * t_s)
            {
                for i in 0..m {
                    dist[i] += d.value[i];
                }
            }
            let f = |x: &[f64], dx: &mut [f64], torque: &mut [f64]| {
                dx[..n].copy_from_slice(&x[n..2 * n]);
                match lag {
                    Some(w) => {
                        for i in 0..m {
                            torque[i] = x[2 * n + i] + dist[i];
                            dx[2 * n + i] = w * (applied[i] - x[2 * n + i]);
                        }
                    }
                    None => {
                        for i in 0..m {
                            torque[i] = applied[i] + dist[i];
                        }
                    }
                }
                let (acc, _) = dx[n..].split_at_mut(n);
                dynamics.accel(&x[..n], &x[n..2 * n], torque, acc);
            };
            f(&state, &mut k1, &mut torque);
            for i in 0..nx {
                tmp[i] = state[i] + 0.5 * h * k1[i];
            }
            f(&tmp, &mut k2, &mut torque);
            for i in 0..nx {
                tmp[i] = state[i] + 0.5 * h * k2[i];
            }
            f(&tmp, &mut k3, &mut torque);
            for i in 0..nx {
                tmp[i] = state[i] + h * k3[i];
            }
            f(&tmp, &mut k4, &mut torque);
            for i in 0..nx {
                state[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        if state.iter().any(|v| !v.is_finite() || v.abs() > 1e9) {
            return Err(MpcError::Diverged { time: t + t_s });
        }
    }
    let count = (samples * p).max(1) as f64;
    out.metrics.max_tracking_error = max_err;
    out.metrics.rms_tracking_error = (sum_sq / count).sqrt();
    out.metrics.worst_bound_violation = worst_violation.max(0.0);
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    times.sort_by(|a, b| a.total_cmp(b));
    let pick = |q: f64| {
        times
            .get(((times.len() as f64 * q).ceil() as usize).saturating_sub(1))
            .copied()
            .unwrap_or(0.0)
    };
    out.metrics.solve_time_us = super::simulate::SolveTime {
        mean,
        p99: pick(0.99),
        max: times.last().copied().unwrap_or(0.0),
    };
    Ok(out)
}

/// Shorthand for [`MpcError::setting`].
fn e(field: impl Into<String>, reason: impl Into<String>) -> MpcError {
    MpcError::setting(field, reason)
}
