//! Verification: the feedforward applied open-loop to a plant (the true, nonlinear model), simulated
//! by RK4 with a step finer than the inversion's, from the same initial state; the measured output
//! is compared with the reference.

use nalgebra::{DMatrix, DVector};

use super::feedforward::{equilibrium, Path};
use super::{Feedforward, InversionError, Partition, PartitionedPlant};
use crate::cancel::Cancel;
use crate::crane_sim::reference_path;
use crate::model::{LinearPlant, Plant};
use crate::motion::{Kinematics, Reference};
use crate::numeric::matvec;
use crate::numeric::{rk4_step_array, solve_in_place, Rk4};
use crate::numeric::{LtiRk4, LtiRk4Block};

/// Options of the open-loop simulation.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// The simulation step is the inversion step divided by this (default 2).
    pub refinement: usize,
    /// Bandwidth (Hz) of a first-order actuator lag between command and force; `None`: ideal actuator.
    pub actuator_bandwidth: Option<f64>,
    /// Start from the simulated plant's own equilibrium at `y_des(0)` (for perturbed plants) instead
    /// of the feedforward's initial state.
    pub own_equilibrium: bool,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            refinement: 2,
            actuator_bandwidth: None,
            own_equilibrium: false,
        }
    }
}

/// Contour error of a planar (two-output) path: distance of the output to the reference curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contour {
    /// Largest distance (m).
    pub max: f64,
    /// RMS distance over the trajectory (m).
    pub rms: f64,
    /// Largest distance after the motion (m).
    pub residual: f64,
}

/// What the open-loop simulation measured.
#[derive(Debug, Clone)]
pub struct Verification {
    /// Times of `outputs` (the feedforward's output grid).
    pub t: Vec<f64>,
    /// Simulated outputs, one series per output.
    pub outputs: Vec<Vec<f64>>,
    /// Largest `|y - y_des|` per output.
    pub max_tracking_error: Vec<f64>,
    /// RMS of `y - y_des` per output over the whole trajectory.
    pub rms_tracking_error: Vec<f64>,
    /// Largest `|y - y_des|` per output after the motion has ended.
    pub residual: Vec<f64>,
    /// RMS of the error vector's norm over the trajectory (one number for all outputs).
    pub rms_total: f64,
    /// Contour error, for two outputs.
    pub contour: Option<Contour>,
    /// Simulation step (s).
    pub step: f64,
}

/// Simulate `plant` under `ff` and measure its tracking of `reference`.
///
/// A linear plant `M z'' + C z' + K z = B u` is stepped by the precomputed RK4 of `LtiRk4` in
/// its state `[z; z']`, in blocks of `LtiRk4Block` (the force, piecewise linear or through the
/// actuator lag, is a known function of time: the input of the LTI system), the same method as
/// the generic RK4 to round-off; other plants by the generic RK4 of their nonlinear model.
/// `cancel` is checked (and told the progress) every few thousand steps.
pub fn simulate(
    plant: &dyn Plant,
    reference: &dyn Reference,
    ff: &Feedforward,
    options: &SimOptions,
    cancel: &Cancel,
) -> Result<Verification, InversionError> {
    simulate_with(plant, reference, ff, options, Path::Auto, cancel)
}

/// [`simulate`] along the given path ([`Path::Generic`]: the generic RK4 for every plant).
pub(crate) fn simulate_with(
    plant: &dyn Plant,
    reference: &dyn Reference,
    ff: &Feedforward,
    options: &SimOptions,
    path: Path,
    cancel: &Cancel,
) -> Result<Verification, InversionError> {
    let n = plant.dofs();
    let m = plant.inputs();
    let lag = options
        .actuator_bandwidth
        .map(|f| std::f64::consts::TAU * f);
    let dim = 2 * n;
    let z0 = if options.own_equilibrium {
        let zero = DVector::zeros(n);
        let mut b0 = DMatrix::zeros(n, m);
        plant.input_matrix(&zero, &mut b0);
        let partition = Partition::new(&b0)?;
        let mut pp = PartitionedPlant::new(plant, &partition);
        let mut k0 = vec![Kinematics::default(); m];
        reference.eval(0.0, &mut k0);
        let y0 = DVector::from_iterator(m, k0.iter().map(|k| k.p));
        let q0 = equilibrium(&mut pp, &y0)?;
        let mut z = DVector::zeros(n);
        pp.to_original(&q0, &mut z);
        z
    } else {
        ff.initial_state.clone()
    };
    let mut x = DVector::zeros(dim);
    x.rows_mut(0, n).copy_from(&z0);

    let refinement = options.refinement.max(1);
    let lag = lag.map(|w| Lag::new(w, ff, refinement));
    let force = |t: f64, out: &mut [f64]| match &lag {
        Some(lag) => lag.force_at(ff, t, out),
        None => ff.force_into(t, out),
    };
    let h = ff.step / refinement as f64;
    let steps = ((ff.samples.len() / m - 1) * refinement).max(1);
    let record_every = ((ff.output_step / h).round() as usize).max(1);
    let records = steps / record_every + 1;
    let mut stats = Stats::new(reference, records, record_every);
    let linear = match path {
        Path::Auto => plant
            .as_linear()
            .and_then(|lin| Some((lin, linear_step(lin, h)?))),
        Path::Generic => None,
    };
    // The RK4 map of a linear plant is matrix work of its size (`2 n` states): check the
    // deadline before stepping.
    cancel.check_now()?;
    if let Some((lin, mut single)) = linear {
        // Blocks of LTI_BLOCK steps give the outputs at every step without forming the states
        // in between; the last `steps % LTI_BLOCK` steps are single steps.
        let mut c = DMatrix::zeros(m, dim);
        c.view_mut((0, 0), (m, n)).copy_from(lin.output_matrix());
        let mut block = LtiRk4Block::new(&single, &c, LTI_BLOCK);
        let mut y = vec![0.0; m];
        matvec(c.as_slice(), m, x.as_slice(), &mut y);
        stats.observe(0, 0.0, &y)?;
        let mut i = 0;
        while i + LTI_BLOCK <= steps {
            let w = block.inputs_mut();
            for l in 0..=2 * LTI_BLOCK {
                force((2 * i + l) as f64 * 0.5 * h, &mut w[l * m..(l + 1) * m]);
            }
            let ys = block.step(&mut x);
            if !x.iter().all(|v| v.is_finite()) {
                return Err(InversionError::Diverged { time: i as f64 * h });
            }
            for j in 0..LTI_BLOCK {
                let k = i + j + 1;
                stats.observe(k, k as f64 * h, &ys[j * m..(j + 1) * m])?;
            }
            if (i / LTI_BLOCK).is_multiple_of(2048) {
                cancel.check_now()?;
                cancel.report(i as f64 / steps as f64);
            }
            i += LTI_BLOCK;
        }
        while i < steps {
            let t = i as f64 * h;
            let (w0, wh, w1) = single.inputs_mut();
            for (time, w) in [(t, w0), (t + 0.5 * h, wh), ((i + 1) as f64 * h, w1)] {
                force(time, w);
            }
            single.step(&mut x);
            matvec(c.as_slice(), m, x.as_slice(), &mut y);
            i += 1;
            stats.observe(i, i as f64 * h, &y)?;
        }
    } else if let Some(run) = closed_form(plant, path) {
        run(plant, &force, &mut x, steps, h, &mut stats, cancel)?;
    } else {
        let mut sim = Sim::new(plant, ff, &lag);
        let mut rk = Rk4::new(dim);
        let mut y = DVector::zeros(m);
        let mut z = DVector::zeros(n);
        for i in 0..=steps {
            let t = i as f64 * h;
            z.copy_from(&x.rows(0, n));
            plant.output(&z, &mut y);
            stats.observe(i, t, y.as_slice())?;
            if i < steps {
                if !rk.step(&mut |t, x, o| sim.rhs(t, x, o), t, &mut x, h) {
                    return Err(InversionError::Diverged { time: t });
                }
                if i % 8192 == 0 {
                    cancel.check_now()?;
                    cancel.report(i as f64 / steps as f64);
                }
            }
        }
    }
    let count = (steps + 1) as f64;
    let Stats {
        max,
        sq,
        residual,
        total_sq,
        t_rec,
        outputs,
        motion_end,
        ..
    } = stats;
    let contour = (m == 2).then(|| contour(reference, h, &t_rec, &outputs, motion_end));
    Ok(Verification {
        t: t_rec,
        outputs,
        max_tracking_error: max,
        rms_tracking_error: sq.iter().map(|s| (s / count).sqrt()).collect(),
        residual,
        rms_total: (total_sq / count).sqrt(),
        contour,
        step: h,
    })
}

/// The simulation loop of a plant with a closed-form [`Plant::acceleration`] and a state of `D`
/// numbers.
type ClosedFormRun = fn(
    &dyn Plant,
    &dyn Fn(f64, &mut [f64]),
    &mut DVector<f64>,
    usize,
    f64,
    &mut Stats<'_>,
    &Cancel,
) -> Result<(), InversionError>;

/// The fixed-size loop for `plant` where it has a closed-form [`Plant::acceleration`] and is not
/// linear: the crane (8 states) and the arms (4 states).
fn closed_form(plant: &dyn Plant, path: Path) -> Option<ClosedFormRun> {
    let (n, m) = (plant.dofs(), plant.inputs());
    let closed = plant.as_linear().is_none()
        && m <= n
        && plant.acceleration(
            &vec![0.0; n],
            &vec![0.0; n],
            &vec![0.0; m],
            &mut vec![0.0; n],
        );
    match (closed && path == Path::Auto, 2 * n) {
        (true, 4) => Some(run_closed_form::<4>),
        (true, 8) => Some(run_closed_form::<8>),
        _ => None,
    }
}

/// RK4 of `[z; z']' = [z'; a(z, z', u(t))]` with the state and the stages on the stack
/// ([`crate::numeric::rk4_step_array`], the same operations as the generic [`Rk4`]), observing the
/// output at every step.
fn run_closed_form<const D: usize>(
    plant: &dyn Plant,
    force: &dyn Fn(f64, &mut [f64]),
    state: &mut DVector<f64>,
    steps: usize,
    h: f64,
    stats: &mut Stats<'_>,
    cancel: &Cancel,
) -> Result<(), InversionError> {
    let (n, m) = (D / 2, plant.inputs());
    let mut u = [0.0; D];
    let mut f = |t: f64, x: &[f64; D]| -> Option<[f64; D]> {
        force(t, &mut u[..m]);
        let mut out = [0.0; D];
        let (velocity, acceleration) = out.split_at_mut(n);
        velocity.copy_from_slice(&x[n..]);
        plant.acceleration(&x[..n], &x[n..], &u[..m], acceleration);
        acceleration.iter().all(|v| v.is_finite()).then_some(out)
    };
    let mut x: [f64; D] = std::array::from_fn(|i| state[i]);
    let (mut z, mut y) = (DVector::zeros(n), DVector::zeros(m));
    for i in 0..=steps {
        let t = i as f64 * h;
        z.copy_from_slice(&x[..n]);
        plant.output(&z, &mut y);
        stats.observe(i, t, y.as_slice())?;
        if i < steps {
            let Some(k1) = f(t, &x) else {
                return Err(InversionError::Diverged { time: t });
            };
            if !rk4_step_array(&mut f, t, &mut x, &k1, h) {
                return Err(InversionError::Diverged { time: t });
            }
            if i % 8192 == 0 {
                cancel.check_now()?;
                cancel.report(i as f64 / steps as f64);
            }
        }
    }
    state.copy_from_slice(&x);
    Ok(())
}

/// Steps per block of the linear verification ([`LtiRk4Block`]): 4 halves the work per step for
/// a state much larger than the output (the feeder: 26 states, 3 outputs and inputs).
const LTI_BLOCK: usize = 4;

/// The tracking statistics, accumulated step by step.
struct Stats<'a> {
    reference: &'a dyn Reference,
    kin: Vec<Kinematics>,
    record_every: usize,
    motion_end: f64,
    max: Vec<f64>,
    sq: Vec<f64>,
    residual: Vec<f64>,
    total_sq: f64,
    t_rec: Vec<f64>,
    outputs: Vec<Vec<f64>>,
}

impl<'a> Stats<'a> {
    fn new(reference: &'a dyn Reference, records: usize, record_every: usize) -> Self {
        let m = reference.dim();
        Stats {
            reference,
            kin: vec![Kinematics::default(); m],
            record_every,
            motion_end: reference.motion_end(),
            max: vec![0.0; m],
            sq: vec![0.0; m],
            residual: vec![0.0; m],
            total_sq: 0.0,
            t_rec: Vec::with_capacity(records),
            outputs: (0..m).map(|_| Vec::with_capacity(records)).collect(),
        }
    }

    /// The output `y` of step `i` at time `t`.
    fn observe(&mut self, i: usize, t: f64, y: &[f64]) -> Result<(), InversionError> {
        self.reference.eval(t, &mut self.kin);
        let mut e2 = 0.0;
        for (j, kin) in self.kin.iter().enumerate() {
            let e = y[j] - kin.p;
            if !e.is_finite() {
                return Err(InversionError::Diverged { time: t });
            }
            self.max[j] = self.max[j].max(e.abs());
            self.sq[j] += e * e;
            e2 += e * e;
            if t >= self.motion_end - 1e-12 {
                self.residual[j] = self.residual[j].max(e.abs());
            }
        }
        self.total_sq += e2;
        if i.is_multiple_of(self.record_every) {
            self.t_rec.push(t);
            for (j, o) in self.outputs.iter_mut().enumerate() {
                o.push(y[j]);
            }
        }
        Ok(())
    }
}

/// Distance of each recorded output point to the reference path: the path is the reference
/// sampled at the simulation step `h`, indexed by [`crate::numeric::ContourIndex`], the same exact nearest-segment
/// search the crane planner reports (not a window of samples around the same time).
fn contour(
    reference: &dyn Reference,
    h: f64,
    t: &[f64],
    out: &[Vec<f64>],
    motion_end: f64,
) -> Contour {
    let path = reference_path(reference, None, h);
    let len = t.len();
    let (mut max, mut sum, mut residual) = (0.0f64, 0.0, 0.0f64);
    let mut tracker = path.tracker();
    for i in 0..len {
        let d = tracker.distance([out[0][i], out[1][i]]);
        max = max.max(d);
        sum += d * d;
        if t[i] >= motion_end - 1e-12 {
            residual = residual.max(d);
        }
    }
    Contour {
        max,
        rms: (sum / len.max(1) as f64).sqrt(),
        residual,
    }
}

/// The force of a first-order actuator `a' = w (u - a)` driven by the piecewise-linear command,
/// solved exactly on each step (so that a fast actuator does not limit the simulation step).
struct Lag {
    w: f64,
    /// `a` at every command sample.
    at_samples: Vec<f64>,
    /// Half the simulation step: RK4 asks for the force at whole multiples of it.
    half: f64,
    /// `exp(-w j half)` for `j = 0..=2 refinement`.
    decay: Vec<f64>,
}

impl Lag {
    fn new(w: f64, ff: &Feedforward, refinement: usize) -> Self {
        let m = ff.inputs;
        let count = ff.samples.len() / m;
        let h = ff.step;
        let decay_h = (-w * h).exp();
        let mut at = Vec::with_capacity(ff.samples.len());
        at.extend_from_slice(&ff.samples[..m]);
        for k in 0..count - 1 {
            for r in 0..m {
                let a = at[k * m + r];
                let value = Self::advance(
                    w,
                    a,
                    ff.samples[k * m + r],
                    ff.samples[(k + 1) * m + r],
                    h,
                    h,
                    decay_h,
                );
                at.push(value);
            }
        }
        let half = h / (2 * refinement) as f64;
        let decay = (0..=2 * refinement)
            .map(|j| (-w * j as f64 * half).exp())
            .collect();
        Lag {
            w,
            at_samples: at,
            half,
            decay,
        }
    }

    /// `a(tau)` from `a(0) = a0` under `u = u0 + (u1 - u0) tau / h`; `decay = exp(-w tau)`.
    fn advance(w: f64, a0: f64, u0: f64, u1: f64, h: f64, tau: f64, decay: f64) -> f64 {
        let s = (u1 - u0) / h;
        u0 + s * tau - s / w + (a0 - u0 + s / w) * decay
    }

    /// `exp(-w tau)`, from the table when `tau` is a multiple of half a simulation step.
    fn decay(&self, tau: f64) -> f64 {
        // `tau >= 0`: truncation rounds (cheaper than `f64::round`, a library call).
        let j = (tau / self.half + 0.5) as usize;
        match self.decay.get(j) {
            Some(&d) if (tau - j as f64 * self.half).abs() <= 1e-9 * self.half => d,
            _ => (-self.w * tau).exp(),
        }
    }

    fn force_at(&self, ff: &Feedforward, t: f64, out: &mut [f64]) {
        let m = ff.inputs;
        let last = ff.samples.len() / m - 1;
        // Truncation is the floor for `t >= 0`.
        let k = ((t / ff.step).max(0.0) as usize).min(last);
        let tau = t - k as f64 * ff.step;
        let decay = self.decay(tau);
        for (r, o) in out[..m].iter_mut().enumerate() {
            let a0 = self.at_samples[k * m + r];
            let u0 = ff.samples[k * m + r];
            let u1 = if k < last {
                ff.samples[(k + 1) * m + r]
            } else {
                u0
            };
            *o = Self::advance(self.w, a0, u0, u1, ff.step, tau, decay);
        }
    }
}

/// The RK4 step `h` of `[z; z']' = [0, I; -M^{-1} K, -M^{-1} C] [z; z'] + [0; M^{-1} B] u(t)`;
/// `None` if `M` is singular.
fn linear_step(lin: &LinearPlant, h: f64) -> Option<LtiRk4> {
    let n = lin.mass().nrows();
    let m = lin.input().ncols();
    let lu = lin.mass().clone().lu();
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, n), (n, n)).fill_with_identity();
    a.view_mut((n, 0), (n, n))
        .copy_from(&-lu.solve(lin.stiffness())?);
    a.view_mut((n, n), (n, n))
        .copy_from(&-lu.solve(lin.damping())?);
    let mut e = DMatrix::zeros(2 * n, m);
    e.view_mut((n, 0), (n, m))
        .copy_from(&lu.solve(lin.input())?);
    (a.iter().chain(e.iter()).all(|v| v.is_finite())).then(|| LtiRk4::new(&a, &e, h))
}

/// Right-hand side of the plant under the commanded forces: `z'' = M^{-1} (B u - b)`.
struct Sim<'a> {
    plant: &'a dyn Plant,
    ff: &'a Feedforward,
    lag: &'a Option<Lag>,
    n: usize,
    /// For linear plants: `M^{-1} [K, C, B]`.
    linear: Option<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)>,
    /// The plant has a closed-form [`Plant::acceleration`].
    closed_form: bool,
    z: DVector<f64>,
    zd: DVector<f64>,
    u: DVector<f64>,
    mass: DMatrix<f64>,
    bias: DVector<f64>,
    bmat: DMatrix<f64>,
    rhs: DVector<f64>,
}

impl<'a> Sim<'a> {
    fn new(plant: &'a dyn Plant, ff: &'a Feedforward, lag: &'a Option<Lag>) -> Self {
        let n = plant.dofs();
        let m = plant.inputs();
        let closed_form = plant.acceleration(
            &vec![0.0; n],
            &vec![0.0; n],
            &vec![0.0; m],
            &mut vec![0.0; n],
        );
        let linear = plant.as_linear().and_then(|lin| {
            let lu = lin.mass().clone().lu();
            Some((
                lu.solve(lin.stiffness())?,
                lu.solve(lin.damping())?,
                lu.solve(lin.input())?,
            ))
        });
        Sim {
            plant,
            ff,
            lag,
            n,
            linear,
            closed_form,
            z: DVector::zeros(n),
            zd: DVector::zeros(n),
            u: DVector::zeros(m),
            mass: DMatrix::zeros(n, n),
            bias: DVector::zeros(n),
            bmat: DMatrix::zeros(n, m),
            rhs: DVector::zeros(n),
        }
    }

    fn rhs(&mut self, t: f64, x: &DVector<f64>, out: &mut DVector<f64>) -> bool {
        let n = self.n;
        match self.lag {
            Some(lag) => lag.force_at(self.ff, t, self.u.as_mut_slice()),
            None => self.ff.force_into(t, self.u.as_mut_slice()),
        }
        if self.closed_form && self.linear.is_none() {
            let (z, zd) = x.as_slice().split_at(n);
            let (velocity, acceleration) = out.as_mut_slice().split_at_mut(n);
            velocity.copy_from_slice(zd);
            self.plant
                .acceleration(z, zd, self.u.as_slice(), acceleration);
            return acceleration.iter().all(|v| v.is_finite());
        }
        self.z.copy_from(&x.rows(0, n));
        self.zd.copy_from(&x.rows(n, n));
        out.rows_mut(0, n).copy_from(&self.zd);
        if let Some((ak, ac, ab)) = &self.linear {
            let mut acc = out.rows_mut(n, n);
            acc.gemv(1.0, ab, &self.u, 0.0);
            acc.gemv(-1.0, ak, &self.z, 1.0);
            acc.gemv(-1.0, ac, &self.zd, 1.0);
        } else {
            self.plant.mass(&self.z, &mut self.mass);
            self.plant.bias(&self.z, &self.zd, &mut self.bias);
            self.plant.input_matrix(&self.z, &mut self.bmat);
            self.rhs.gemv(1.0, &self.bmat, &self.u, 0.0);
            self.rhs -= &self.bias;
            if !solve_in_place(&mut self.mass, &mut self.rhs) {
                return false;
            }
            out.rows_mut(n, n).copy_from(&self.rhs);
        }
        out.iter().all(|v| v.is_finite())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::inversion::{solve, InversionMode, Settings};
    use crate::model::CranePlant;
    use crate::motion::{Law, PlanarTrajectory, Timing};

    fn segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let s = if l2 > 0.0 {
            (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        ((p[0] - a[0] - s * dx).powi(2) + (p[1] - a[1] - s * dy).powi(2)).sqrt()
    }

    /// The positions of `reference` at the instants `t`, one series per output.
    pub(crate) fn positions_at(reference: &dyn Reference, t: &[f64]) -> Vec<Vec<f64>> {
        let mut kin = vec![Kinematics::default(); reference.dim()];
        let mut out = vec![Vec::with_capacity(t.len()); reference.dim()];
        for &ti in t {
            reference.eval(ti, &mut kin);
            for (o, k) in out.iter_mut().zip(&kin) {
                o.push(k.p);
            }
        }
        out
    }

    /// The window search this module used before the contour index: the reference polyline at
    /// the output samples, searched 200 samples either side of the same time.
    pub(crate) fn windowed(out: &[Vec<f64>], refs: &[Vec<f64>]) -> f64 {
        let len = out[0].len();
        (0..len)
            .map(|i| {
                let p = [out[0][i], out[1][i]];
                let (lo, hi) = (i.saturating_sub(200), (i + 200).min(len - 1));
                (lo..hi.max(lo + 1).min(len))
                    .map(|j| {
                        let a = [refs[0][j], refs[1][j]];
                        let b = if j + 1 < len {
                            [refs[0][j + 1], refs[1][j + 1]]
                        } else {
                            a
                        };
                        segment(p, a, b)
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_contour_error_is_the_exact_distance_to_the_reference_path() {
        // A crane load on a circle of 0.2 m (the planner's path type), exact and benchmark I.
        let plant = CranePlant::default();
        let path = crate::motion::Path::Circle {
            center: [0.0, 0.0],
            radius: 0.2,
            start_angle: 0.0,
            turns: 1.0,
            clockwise: false,
        };
        let timing = Timing {
            law: Law::Poly7,
            start: 1.0,
            duration: 6.0,
            hold: 2.0,
        };
        let reference = PlanarTrajectory::new(&path, timing);
        for mode in [InversionMode::Exact, InversionMode::Benchmark] {
            let mut settings = Settings::new(1e-3, 1e-2);
            settings.mode = mode;
            let ff = solve(&plant, &reference, &settings, &Cancel::never()).unwrap();
            let v = simulate(
                &plant,
                &reference,
                &ff,
                &SimOptions::default(),
                &Cancel::never(),
            )
            .unwrap();
            let c = v.contour.unwrap();
            // Brute force over every segment of the same polyline (the reference at the
            // simulation step); the index simplifies it by at most 10 nm per metre.
            let n = (reference.end_time() / v.step).ceil() as usize;
            let mut kin = [Kinematics::default(); 2];
            let pts: Vec<[f64; 2]> = (0..=n)
                .map(|k| {
                    reference.eval(k as f64 * v.step, &mut kin);
                    [kin[0].p, kin[1].p]
                })
                .collect();
            let brute = (0..v.t.len())
                .map(|i| {
                    let p = [v.outputs[0][i], v.outputs[1][i]];
                    pts.windows(2)
                        .map(|w| segment(p, w[0], w[1]))
                        .fold(f64::INFINITY, f64::min)
                })
                .fold(0.0, f64::max);
            assert!(
                (c.max - brute).abs() <= 1e-8,
                "{} vs brute force {brute}",
                c.max
            );
            // The old window search on the output samples' polyline differs from the exact
            // distance by at most the (Hausdorff) distance between the two polylines: the chords
            // of the coarser one.
            let refs = positions_at(&reference, &v.t);
            let old = windowed(&v.outputs, &refs);
            let coarse: Vec<[f64; 2]> = (0..v.t.len()).map(|i| [refs[0][i], refs[1][i]]).collect();
            let one_sided = |a: &[[f64; 2]], b: &[[f64; 2]]| {
                a.iter()
                    .map(|p| {
                        b.windows(2)
                            .map(|w| segment(*p, w[0], w[1]))
                            .fold(f64::INFINITY, f64::min)
                    })
                    .fold(0.0, f64::max)
            };
            let hausdorff = one_sided(&pts, &coarse).max(one_sided(&coarse, &pts));
            eprintln!(
                "{mode:?}: max contour {:e} m (exact index) vs {old:e} m (window search; chords {hausdorff:e} m), max tracking {:e} m",
                c.max,
                v.max_tracking_error.iter().cloned().fold(0.0, f64::max)
            );
            assert!(
                (c.max - old).abs() <= hausdorff + 1e-9,
                "{} vs {old}, chords {hausdorff}",
                c.max
            );
            assert!(c.rms <= c.max && c.residual <= c.max);
        }
    }
}
