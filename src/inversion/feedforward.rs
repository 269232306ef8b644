//! The stable-inversion feedforward itself (thesis Eqs. 109-116): RK4 of the stabilised internal
//! dynamics, then the exact (or, for the benchmark, linearly combined) algebraic inversion of the
//! actuated sub-system at every step.

use nalgebra::{Complex, DMatrix, DVector};

use super::internal::IdMatrices;
use super::linear::LinearInversion;
use super::scratch::{solve_ha, Scratch};
use super::{AlphaChoice, InternalDynamics, InversionError, Partition, PartitionedPlant};
use crate::cancel::Cancel;
use crate::model::{linearize, LinearPlant, Plant};
use crate::motion::{Kinematics, Reference};
use crate::numeric::{rk4_step_array, solve_in_place, Rk4};

/// How the actuated references are computed from `y_des` and `q_U` (Eqs. 113-115).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InversionMode {
    /// The true output map, its Jacobian and rate term (the thesis's method).
    Exact,
    /// The redefined linear combination of Eq. 109 also in the algebraic part ("benchmark I").
    Benchmark,
}

/// Settings of one feedforward computation.
#[derive(Debug, Clone)]
pub struct Settings {
    /// `alpha` of `Gamma_U~ = alpha Gamma_U` (Eq. 111); `None` chooses it (see the module docs).
    pub alpha: Option<f64>,
    /// Relative margin of the automatic alpha below its stability limit (default 0.01: the
    /// thesis's 0.99).
    pub alpha_margin: f64,
    /// Bound on `step |lambda|` of the internal-dynamics poles for the automatic alpha (default 0.5,
    /// as the crane planner's).
    pub rk4_margin: f64,
    /// RK4 step of the internal dynamics (s).
    pub step: f64,
    /// Sampling of the returned series (s), a whole multiple of `step`.
    pub output_step: f64,
    /// Exact inversion or benchmark I.
    pub mode: InversionMode,
}

impl Settings {
    /// Automatic alpha, exact inversion.
    pub fn new(step: f64, output_step: f64) -> Self {
        Settings {
            alpha: None,
            alpha_margin: 0.01,
            rk4_margin: 0.5,
            step,
            output_step,
            mode: InversionMode::Exact,
        }
    }
}

/// The computed feedforward and everything needed to reproduce and verify it.
#[derive(Debug, Clone)]
pub struct Feedforward {
    /// Times of the returned samples (every `output_step`).
    pub t: Vec<f64>,
    /// `u(t)`, one series per input.
    pub forces: Vec<Vec<f64>>,
    /// `q_A(t)`, one series per actuated coordinate.
    pub actuated: Vec<Vec<f64>>,
    /// `q_U(t)`, one series per unactuated coordinate.
    pub unactuated: Vec<Vec<f64>>,
    /// `z(t) = Q q(t)` in the plant's own coordinates.
    pub original: Vec<Vec<f64>>,
    /// The alpha used and its limits.
    pub alpha: AlphaChoice,
    /// Poles of the (linearised) stabilised internal dynamics at that alpha.
    pub poles: Vec<Complex<f64>>,
    /// `Q` of Eq. 102.
    pub q: DMatrix<f64>,
    /// `Gamma_A` of Eq. 108.
    pub gamma_a: DMatrix<f64>,
    /// `Gamma_U` of Eq. 108 (before redefinition).
    pub gamma_u: DMatrix<f64>,
    /// The RK4 step.
    pub step: f64,
    /// The output step.
    pub output_step: f64,
    /// The mode.
    pub mode: InversionMode,
    /// Initial state `z(0)` (a static equilibrium with output `y_des(0)`; `z'(0) = 0`).
    pub initial_state: DVector<f64>,
    /// `u` at every step (`inputs` values per step), for the verification.
    pub samples: Vec<f64>,
    /// Number of inputs.
    pub inputs: usize,
}

impl Feedforward {
    /// `u` at time `t`, linearly interpolated between the steps (held after the end).
    pub fn force_at(&self, t: f64, out: &mut DVector<f64>) {
        self.force_into(t, out.as_mut_slice());
    }

    /// [`Feedforward::force_at`] into a slice of `inputs` values.
    #[inline]
    pub(crate) fn force_into(&self, t: f64, out: &mut [f64]) {
        let m = self.inputs;
        let last = self.samples.len() / m - 1;
        let s = (t / self.step).max(0.0);
        // Truncation is the floor for `s >= 0` (and cheaper than `f64::floor`, a library call).
        let i = (s as usize).min(last);
        let frac = if i == last { 0.0 } else { s - i as f64 };
        let j = (i + 1).min(last);
        for (r, o) in out[..m].iter_mut().enumerate() {
            *o = self.samples[i * m + r] * (1.0 - frac) + self.samples[j * m + r] * frac;
        }
    }
}

/// Compute the feedforward of `plant` for `reference` (thesis Section 6.2).
///
/// Linear plants take the precomputed path of `inversion/linear.rs` (the same RK4 at `step` and
/// the same algebraic inversion, to round-off, in a fraction of the time); nonlinear plants
/// integrate the internal dynamics with the generic RK4. `cancel` is checked (and told the
/// progress) every few thousand steps; the computation ends with [`InversionError::Stopped`] when
/// it says stop.
pub fn solve(
    plant: &dyn Plant,
    reference: &dyn Reference,
    settings: &Settings,
    cancel: &Cancel,
) -> Result<Feedforward, InversionError> {
    solve_with(plant, reference, settings, Path::Auto, cancel)
}

/// Which integration path [`solve_with`] takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Path {
    /// The precomputed linear path where the plant is linear, the generic one otherwise.
    Auto,
    /// The generic RK4 of the internal dynamics and the generic algebraic part, for every plant
    /// (to cross-check the linear path).
    #[cfg_attr(not(test), allow(dead_code))]
    Generic,
}

/// [`solve`] along the given path.
pub(crate) fn solve_with(
    plant: &dyn Plant,
    reference: &dyn Reference,
    settings: &Settings,
    path: Path,
    cancel: &Cancel,
) -> Result<Feedforward, InversionError> {
    let n = plant.dofs();
    let m = plant.inputs();
    if reference.dim() != m {
        return Err(InversionError::OutputCount {
            reference: reference.dim(),
            inputs: m,
        });
    }
    let k = n - m;
    let zero = DVector::zeros(n);
    let mut b0 = DMatrix::zeros(n, m);
    plant.input_matrix(&zero, &mut b0);
    let partition = Partition::new(&b0)?;

    // Linear plants are transformed once, so that the loops below never multiply by Q.
    let transformed: Option<LinearPlant> = match plant.as_linear() {
        Some(lin) if !partition.identity => {
            let q = &partition.q;
            let qt = q.transpose();
            Some(LinearPlant::new(
                symmetrize(&qt * lin.mass() * q),
                &qt * lin.damping() * q,
                &qt * lin.stiffness() * q,
                &qt * lin.input(),
                lin.output_matrix() * q,
            )?)
        }
        _ => None,
    };
    let identity = Partition {
        q: DMatrix::identity(n, n),
        identity: true,
    };
    let (work_plant, work_partition): (&dyn Plant, &Partition) = match &transformed {
        Some(t) => (t, &identity),
        None => (plant, &partition),
    };

    let lin = linearize(plant);
    let qm = &partition.q;
    let internal = InternalDynamics::new(
        qm.transpose() * &lin.mass * qm,
        qm.transpose() * &lin.damping * qm,
        qm.transpose() * &lin.stiffness * qm,
        &(&lin.output * qm),
    )?;
    // The setup below is matrix work of the plant's size (eigenvalue problems of `2 (n - m)`
    // states in the alpha search, Newton with `n`-column Jacobians, RK4 maps of `2 (n - m)`
    // states): each stage checks the deadline with the clock.
    cancel.check_now()?;

    let (alpha, poles) = match settings.alpha {
        Some(a) => {
            let poles = internal.check_alpha(a, settings.step)?;
            let (stability_limit, integrator_limit) =
                internal.limits_within(settings.step, settings.rk4_margin, cancel)?;
            let choice = AlphaChoice {
                alpha: a,
                automatic: false,
                stability_limit,
                integrator_limit,
            };
            (choice, poles)
        }
        None => {
            let choice = internal.choose_alpha(
                settings.step,
                settings.alpha_margin,
                settings.rk4_margin,
                cancel,
            )?;
            let poles = internal.check_alpha(choice.alpha, settings.step)?;
            (choice, poles)
        }
    };

    let mut work = Work::new(
        work_plant,
        work_partition,
        reference,
        &internal,
        alpha.alpha,
        settings.mode,
    );
    let mut y0 = vec![Kinematics::default(); m];
    reference.eval(0.0, &mut y0);
    let y0 = DVector::from_iterator(m, y0.iter().map(|x| x.p));
    let q0 = equilibrium(&mut work.s.pp, &y0)?;
    cancel.check_now()?;

    let step = settings.step;
    let ratio = ((settings.output_step / step).round() as usize).max(1);
    let steps = (reference.end_time() / step - 1e-9).ceil().max(1.0) as usize;
    let records = steps / ratio + 1;
    let mut out = Output::new(records, m, k, n);
    let mut samples = Vec::with_capacity((steps + 1) * m);
    // The internal dynamics starts at its own equilibrium for `y(0)` (not at the plant's: with a
    // redefined output they differ, and starting at the plant's rings the torque at the poles of
    // the internal dynamics from the first sample); the true equilibrium `q0` is its first guess.
    let mut x = DVector::zeros(2 * k);
    x.rows_mut(0, k).copy_from(&q0.rows(m, k));
    internal_equilibrium(&mut work, &mut x)?;
    cancel.check_now()?;
    work.s.q.rows_mut(0, m).copy_from(&q0.rows(0, m));
    let to_original = |work: &Work, z: &mut DVector<f64>| match &transformed {
        Some(_) => z.gemv(1.0, &partition.q, &work.s.q, 0.0),
        None => work.s.pp.to_original(&work.s.q, z),
    };
    let fast = match path {
        Path::Auto => transformed
            .as_ref()
            .or(plant.as_linear())
            .and_then(|lp| LinearInversion::new(lp, &internal, alpha.alpha, settings.mode, step)),
        Path::Generic => None,
    };
    cancel.check_now()?;
    let mut z = DVector::zeros(n);
    if let Some(mut fast) = fast {
        // Linear plant: the precomputed maps of [`LinearInversion`], the reference sampled at
        // `t_i` (shared by the end of one step and the start of the next) and `t_i + step / 2`.
        let mut kin = vec![Kinematics::default(); m];
        let pack = |kin: &[Kinematics], w: &mut [f64]| {
            for (j, kj) in kin.iter().enumerate() {
                w[j] = kj.p;
                w[m + j] = kj.v;
                w[2 * m + j] = kj.a;
            }
        };
        reference.eval(0.0, &mut kin);
        pack(&kin, fast.lti.inputs_mut().0);
        let mut w = vec![0.0; 3 * m];
        for i in 0..=steps {
            let t = i as f64 * step;
            w.copy_from_slice(fast.lti.inputs_mut().0);
            fast.force(&x, &w, &mut work.u);
            if !work.u.iter().chain(x.iter()).all(|v| v.is_finite()) {
                return Err(InversionError::Diverged { time: t });
            }
            samples.extend(work.u.iter().copied());
            if i % ratio == 0 {
                fast.coordinates(&x, &w[..m], &mut work.s.q);
                to_original(&work, &mut z);
                out.push(t, work.u.as_slice(), work.s.q.as_slice(), m, z.as_slice());
            }
            if i < steps {
                let (_, wh, w1) = fast.lti.inputs_mut();
                reference.eval(t + 0.5 * step, &mut kin);
                pack(&kin, wh);
                reference.eval((i + 1) as f64 * step, &mut kin);
                pack(&kin, w1);
                fast.lti.step(&mut x);
                fast.lti.shift_inputs();
                if i % 4096 == 0 {
                    cancel.check_now()?;
                    cancel.report(i as f64 / steps as f64);
                }
            }
        }
    } else if let Some(small) = work.small.filter(|_| {
        settings.mode == InversionMode::Exact
            && work_plant.invert4(&[[0.0; 2]; 3], &[[0.0; 2]; 3]).is_some()
    }) {
        let x = [x[0], x[1], x[2], x[3]];
        let run = Run { steps, step, ratio };
        small.run(
            work_plant,
            reference,
            x,
            run,
            &mut out,
            &mut samples,
            cancel,
        )?;
    } else {
        let mut rk = Rk4::new(2 * k);
        let mut acc = DVector::zeros(k);
        for i in 0..=steps {
            let t = i as f64 * step;
            if !work.rhs(t, &x, rk.k1_mut()) {
                return Err(InversionError::Diverged { time: t });
            }
            acc.copy_from(&rk.k1_mut().rows(k, k));
            work.algebraic(t, &x, &acc)?;
            samples.extend(work.u.iter().copied());
            if i % ratio == 0 {
                to_original(&work, &mut z);
                out.push(t, work.u.as_slice(), work.s.q.as_slice(), m, z.as_slice());
            }
            if i < steps {
                if !rk.step_with_k1(&mut |t, x, o| work.rhs(t, x, o), t, &mut x, step) {
                    return Err(InversionError::Diverged { time: t });
                }
                if i % 4096 == 0 {
                    cancel.check_now()?;
                    cancel.report(i as f64 / steps as f64);
                }
            }
        }
    }
    let mut initial_state = DVector::zeros(n);
    match &transformed {
        Some(_) => initial_state.gemv(1.0, &partition.q, &q0, 0.0),
        None => work.s.pp.to_original(&q0, &mut initial_state),
    }
    Ok(Feedforward {
        t: out.t,
        forces: out.forces,
        actuated: out.actuated,
        unactuated: out.unactuated,
        original: out.original,
        alpha,
        poles,
        q: partition.q.clone(),
        gamma_a: internal.gamma_a.clone(),
        gamma_u: internal.gamma_u.clone(),
        step,
        output_step: ratio as f64 * step,
        mode: settings.mode,
        initial_state,
        samples,
        inputs: m,
    })
}

fn symmetrize(a: DMatrix<f64>) -> DMatrix<f64> {
    (&a + a.transpose()) * 0.5
}

struct Output {
    t: Vec<f64>,
    forces: Vec<Vec<f64>>,
    actuated: Vec<Vec<f64>>,
    unactuated: Vec<Vec<f64>>,
    original: Vec<Vec<f64>>,
}

impl Output {
    fn new(records: usize, m: usize, k: usize, n: usize) -> Self {
        let series = |count: usize| {
            (0..count)
                .map(|_| Vec::with_capacity(records))
                .collect::<Vec<_>>()
        };
        Output {
            t: Vec::with_capacity(records),
            forces: series(m),
            actuated: series(m),
            unactuated: series(k),
            original: series(n),
        }
    }

    fn push(&mut self, t: f64, u: &[f64], q: &[f64], m: usize, z: &[f64]) {
        self.t.push(t);
        for (s, v) in self.forces.iter_mut().zip(u.iter()) {
            s.push(*v);
        }
        for (i, s) in self.actuated.iter_mut().enumerate() {
            s.push(q[i]);
        }
        for (i, s) in self.unactuated.iter_mut().enumerate() {
            s.push(q[m + i]);
        }
        for (i, s) in self.original.iter_mut().enumerate() {
            s.push(z[i]);
        }
    }
}

/// A static equilibrium `q` with `h(q) = y0` and `b_U(q, 0) = 0` (Newton, finite-difference Jacobian).
pub(crate) fn equilibrium(
    pp: &mut PartitionedPlant,
    y0: &DVector<f64>,
) -> Result<DVector<f64>, InversionError> {
    let n = pp.dofs();
    let m = pp.inputs();
    let zero = DVector::zeros(n);
    let residual = |pp: &mut PartitionedPlant, q: &DVector<f64>, out: &mut DVector<f64>| {
        let mut y = DVector::zeros(m);
        let mut b = DVector::zeros(n);
        pp.output(q, &mut y);
        pp.bias(q, &zero, &mut b);
        out.rows_mut(0, m).copy_from(&(y - y0));
        out.rows_mut(m, n - m).copy_from(&b.rows(m, n - m));
    };
    let mut q = DVector::zeros(n);
    let mut r = DVector::zeros(n);
    let mut rp = DVector::zeros(n);
    let scale = 1.0 + y0.amax();
    for _ in 0..50 {
        residual(pp, &q, &mut r);
        if !r.iter().all(|v| v.is_finite()) {
            return Err(InversionError::NoEquilibrium);
        }
        if r.amax() <= 1e-13 * scale {
            return Ok(q);
        }
        let mut jac = DMatrix::zeros(n, n);
        for j in 0..n {
            let eps = 1e-7 * (1.0 + q[j].abs());
            let mut qp = q.clone();
            qp[j] += eps;
            residual(pp, &qp, &mut rp);
            jac.set_column(j, &((&rp - &r) / eps));
        }
        let mut delta = r.clone();
        if !solve_in_place(&mut jac, &mut delta) {
            return Err(InversionError::NoEquilibrium);
        }
        q -= delta;
    }
    residual(pp, &q, &mut r);
    if r.amax() <= 1e-9 * scale {
        Ok(q)
    } else {
        Err(InversionError::NoEquilibrium)
    }
}

/// The rest state `x = [q_U; 0]` of the stabilised internal dynamics (Eq. 112) at `t = 0`, where
/// `q_U'' = 0` (Newton with a finite-difference Jacobian from the guess in `x`; one step for a
/// linear plant).
fn internal_equilibrium(work: &mut Work, x: &mut DVector<f64>) -> Result<(), InversionError> {
    let k = work.s.k;
    if k == 0 {
        return Ok(());
    }
    x.rows_mut(k, k).fill(0.0);
    let mut out = DVector::zeros(2 * k);
    let mut probe = DVector::zeros(2 * k);
    let mut jac = DMatrix::zeros(k, k);
    let mut r = DVector::zeros(k);
    let mut scale = 0.0f64;
    for iteration in 0..50 {
        if !work.rhs(0.0, x, &mut out) {
            return Err(InversionError::NoEquilibrium);
        }
        r.copy_from(&out.rows(k, k));
        if iteration == 0 {
            // The size of the accelerations the equilibrium removes sets the tolerance.
            scale = r.amax();
        }
        if r.amax() <= 1e-13 * (1.0 + scale) {
            return Ok(());
        }
        for j in 0..k {
            let eps = 1e-7 * (1.0 + x[j].abs());
            probe.copy_from(x);
            probe[j] += eps;
            if !work.rhs(0.0, &probe, &mut out) {
                return Err(InversionError::NoEquilibrium);
            }
            for i in 0..k {
                jac[(i, j)] = (out[k + i] - r[i]) / eps;
            }
        }
        if !solve_in_place(&mut jac, &mut r) {
            return Err(InversionError::NoEquilibrium);
        }
        let mut head = x.rows_mut(0, k);
        head -= &r;
    }
    if !work.rhs(0.0, x, &mut out) {
        return Err(InversionError::NoEquilibrium);
    }
    if out.rows(k, k).amax() <= 1e-9 * (1.0 + scale) {
        Ok(())
    } else {
        Err(InversionError::NoEquilibrium)
    }
}

/// Eq. 112 for a plant of 4 coordinates and 2 inputs in its own coordinates (the crane), with
/// stack arrays and [`Plant::unactuated_rows4`]: the generic path's operations on 2 x 2 blocks,
/// without its dynamic matrices.
#[derive(Debug, Clone, Copy)]
struct Small {
    /// `Gamma_A^{-1}` (rows).
    ga_inv: [[f64; 2]; 2],
    /// `G = Gamma_A^{-1} Gamma_U~` (rows).
    g: [[f64; 2]; 2],
}

impl Small {
    /// `q_A = Gamma_A^{-1} y - G q_U` (Eq. 109 with the redefined output).
    #[inline]
    fn combine(&self, y: [f64; 2], qu: [f64; 2]) -> [f64; 2] {
        let (a, g) = (&self.ga_inv, &self.g);
        std::array::from_fn(|i| {
            (a[i][0] * y[0] + a[i][1] * y[1]) - (g[i][0] * qu[0] + g[i][1] * qu[1])
        })
    }

    /// `q_U''` of Eq. 112 at the reference `y, y', y''` and the internal state
    /// `x = [q_U; q_U']`: `M_ID q_U'' = -b_U - M_UA Gamma_A^{-1} y''`, `M_ID = M_UU - M_UA G`,
    /// solved with partial pivoting as [`solve_in_place`]; `None` where it is singular.
    fn acceleration(
        &self,
        plant: &dyn Plant,
        y: [f64; 2],
        yd: [f64; 2],
        ydd: [f64; 2],
        x: [f64; 4],
    ) -> Option<[f64; 2]> {
        let (qu, qud) = ([x[0], x[1]], [x[2], x[3]]);
        let (qa, qad) = (self.combine(y, qu), self.combine(yd, qud));
        let (mm, b) = plant.unactuated_rows4(
            &[qa[0], qa[1], qu[0], qu[1]],
            &[qad[0], qad[1], qud[0], qud[1]],
        )?;
        let (g, ai) = (&self.g, &self.ga_inv);
        let a: [[f64; 2]; 2] = std::array::from_fn(|i| {
            std::array::from_fn(|j| mm[i][2 + j] - (mm[i][0] * g[0][j] + mm[i][1] * g[1][j]))
        });
        let tmp: [f64; 2] = std::array::from_fn(|i| ai[i][0] * ydd[0] + ai[i][1] * ydd[1]);
        let r: [f64; 2] = std::array::from_fn(|i| -b[i] - (mm[i][0] * tmp[0] + mm[i][1] * tmp[1]));
        solve2(a, r)
    }
}

/// The grid of the main loop: `steps` steps of `step`, a record every `ratio` steps.
#[derive(Debug, Clone, Copy)]
struct Run {
    steps: usize,
    step: f64,
    ratio: usize,
}

impl Small {
    /// `[q_U', q_U'']` at the reference rows `y = [y, y', y'']` and the state `x`: Eq. 112's
    /// right-hand side; `None` where it is singular or not finite.
    #[inline]
    fn rhs(&self, plant: &dyn Plant, y: &[[f64; 2]; 3], x: &[f64; 4]) -> Option<[f64; 4]> {
        let acc = self.acceleration(plant, y[0], y[1], y[2], *x)?;
        let out = [x[2], x[3], acc[0], acc[1]];
        out.iter().all(|v| v.is_finite()).then_some(out)
    }

    /// The main loop of [`solve_with`] for a plant with [`Plant::invert4`] (the crane), exact
    /// inversion: the internal state `x = [q_U; q_U']`, the RK4 stages
    /// ([`crate::numeric::rk4_step_array`]) and the algebraic part (Eqs. 113-116) on the stack,
    /// no allocation per step; the reference is evaluated at `t_i` (shared by the end of one step
    /// and the start of the next) and at `t_i + step / 2` (shared by the two middle stages).
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        plant: &dyn Plant,
        reference: &dyn Reference,
        mut x: [f64; 4],
        run: Run,
        out: &mut Output,
        samples: &mut Vec<f64>,
        cancel: &Cancel,
    ) -> Result<(), InversionError> {
        let Run { steps, step, ratio } = run;
        let mut kin = [Kinematics::default(); 2];
        let mut rows = |t: f64| {
            reference.eval(t, &mut kin);
            [
                [kin[0].p, kin[1].p],
                [kin[0].v, kin[1].v],
                [kin[0].a, kin[1].a],
            ]
        };
        let mut y0 = rows(0.0);
        for i in 0..=steps {
            let t = i as f64 * step;
            let Some(k1) = self.rhs(plant, &y0, &x) else {
                return Err(InversionError::Diverged { time: t });
            };
            let qu = [[x[0], x[1]], [x[2], x[3]], [k1[2], k1[3]]];
            let ([qa, _, _], u) = plant
                .invert4(&y0, &qu)
                .ok_or(InversionError::InverseOutput { time: t })?;
            let q = [qa[0], qa[1], x[0], x[1]];
            if !u.iter().chain(q.iter()).all(|v| v.is_finite()) {
                return Err(InversionError::Diverged { time: t });
            }
            samples.extend_from_slice(&u);
            if i % ratio == 0 {
                out.push(t, &u, &q, 2, &q);
            }
            if i < steps {
                let (yh, y1) = (rows(t + 0.5 * step), rows((i + 1) as f64 * step));
                let t_half = t + 0.5 * step;
                let mut f =
                    |s: f64, x: &[f64; 4]| self.rhs(plant, if s == t_half { &yh } else { &y1 }, x);
                if !rk4_step_array(&mut f, t, &mut x, &k1, step) {
                    return Err(InversionError::Diverged { time: t });
                }
                y0 = y1;
                if i % 4096 == 0 {
                    cancel.check_now()?;
                    cancel.report(i as f64 / steps as f64);
                }
            }
        }
        Ok(())
    }
}

/// `a x = r` for a 2 x 2 `a` (rows) by elimination with partial pivoting, as
/// [`solve_in_place`] (the same singularity test: a pivot at most `1e-14` of the largest entry).
#[inline]
fn solve2(a: [[f64; 2]; 2], r: [f64; 2]) -> Option<[f64; 2]> {
    let scale = a[0][0]
        .abs()
        .max(a[1][0].abs())
        .max(a[0][1].abs())
        .max(a[1][1].abs());
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let (u, l, r0, r1) = if a[1][0].abs() > a[0][0].abs() {
        (a[1], a[0], r[1], r[0])
    } else {
        (a[0], a[1], r[0], r[1])
    };
    if u[0].abs() <= 1e-14 * scale {
        return None;
    }
    let f = l[0] / u[0];
    let (l1, r1) = if f != 0.0 {
        (l[1] - f * u[1], r1 - f * r0)
    } else {
        (l[1], r1)
    };
    if l1.abs() <= 1e-14 * scale {
        return None;
    }
    let x1 = r1 / l1;
    let x0 = (r0 - u[1] * x1) / u[0];
    Some([x0, x1])
}

/// Buffers and the two halves of the method: the internal-dynamics right-hand side and the
/// algebraic inversion.
struct Work<'a> {
    /// The partitioned plant and the buffers shared with the noncausal iteration.
    s: Scratch<'a>,
    reference: &'a dyn Reference,
    mode: InversionMode,
    linear: Option<IdMatrices>,
    small: Option<Small>,
    ga_inv: DMatrix<f64>,
    gamma_u: DMatrix<f64>,
    g: DMatrix<f64>,
    kin: Vec<Kinematics>,
    /// The instant (bits) at which `kin`, `y`, `yd` and `ydd` hold the reference.
    kin_at: Option<u64>,
    y: DVector<f64>,
    yd: DVector<f64>,
    ydd: DVector<f64>,
    qu: DVector<f64>,
    qud: DVector<f64>,
    u: DVector<f64>,
    started: bool,
}

impl<'a> Work<'a> {
    fn new(
        plant: &'a dyn Plant,
        partition: &'a Partition,
        reference: &'a dyn Reference,
        internal: &InternalDynamics,
        alpha: f64,
        mode: InversionMode,
    ) -> Self {
        let n = plant.dofs();
        let m = plant.inputs();
        let k = n - m;
        let g = internal.g(alpha);
        let ga_inv = internal.gamma_a_inv().clone();
        let small = (n == 4
            && m == 2
            && partition.identity
            && plant.as_linear().is_none()
            && plant.unactuated_rows4(&[0.0; 4], &[0.0; 4]).is_some())
        .then(|| Small {
            ga_inv: [
                [ga_inv[(0, 0)], ga_inv[(0, 1)]],
                [ga_inv[(1, 0)], ga_inv[(1, 1)]],
            ],
            g: [[g[(0, 0)], g[(0, 1)]], [g[(1, 0)], g[(1, 1)]]],
        });
        Work {
            small,
            s: Scratch::new(plant, partition),
            reference,
            mode,
            linear: plant.as_linear().and_then(|_| internal.matrices(alpha)),
            ga_inv,
            gamma_u: internal.gamma_u.clone(),
            g,
            kin: vec![Kinematics::default(); m],
            kin_at: None,
            y: DVector::zeros(m),
            yd: DVector::zeros(m),
            ydd: DVector::zeros(m),
            qu: DVector::zeros(k),
            qud: DVector::zeros(k),
            u: DVector::zeros(m),
            started: false,
        }
    }

    fn set_reference(&mut self, t: f64) {
        // RK4's middle stages share their instant, and the algebraic part reads the first
        // stage's: the reference is evaluated once per instant.
        if self.kin_at == Some(t.to_bits()) {
            return;
        }
        self.kin_at = Some(t.to_bits());
        self.reference.eval(t, &mut self.kin);
        for (i, kin) in self.kin.iter().enumerate() {
            self.y[i] = kin.p;
            self.yd[i] = kin.v;
            self.ydd[i] = kin.a;
        }
    }

    /// `q_A = Gamma_A^{-1} y - G q_U` (Eq. 109 with the redefined output) into `dst[..m]`.
    fn combine(
        ga_inv: &DMatrix<f64>,
        g: &DMatrix<f64>,
        y: &DVector<f64>,
        qu: &DVector<f64>,
        m: usize,
        dst: &mut DVector<f64>,
    ) {
        let mut head = dst.rows_mut(0, m);
        head.gemv(1.0, ga_inv, y, 0.0);
        head.gemv(-1.0, g, qu, 1.0);
    }

    /// Right-hand side of the stabilised internal dynamics (Eq. 112), state `x = [q_U; q_U']`.
    fn rhs(&mut self, t: f64, x: &DVector<f64>, out: &mut DVector<f64>) -> bool {
        let (m, k) = (self.s.m, self.s.k);
        self.set_reference(t);
        self.qu.copy_from(&x.rows(0, k));
        self.qud.copy_from(&x.rows(k, k));
        let (qu, qud) = (&self.qu, &self.qud);
        out.rows_mut(0, k).copy_from(qud);
        if let Some(id) = &self.linear {
            let mut acc = out.rows_mut(k, k);
            acc.gemv(1.0, &id.a_q, qu, 0.0);
            acc.gemv(1.0, &id.a_v, qud, 1.0);
            acc.gemv(1.0, &id.e_p, &self.y, 1.0);
            acc.gemv(1.0, &id.e_v, &self.yd, 1.0);
            acc.gemv(1.0, &id.e_a, &self.ydd, 1.0);
        } else if let Some(small) = &self.small {
            let (y, yd, ydd) = (&self.y, &self.yd, &self.ydd);
            let Some(acc) = small.acceleration(
                self.s.pp.plant(),
                [y[0], y[1]],
                [yd[0], yd[1]],
                [ydd[0], ydd[1]],
                [x[0], x[1], x[2], x[3]],
            ) else {
                return false;
            };
            out[2] = acc[0];
            out[3] = acc[1];
        } else {
            Self::combine(&self.ga_inv, &self.g, &self.y, qu, m, &mut self.s.q);
            self.s.q.rows_mut(m, k).copy_from(qu);
            Self::combine(&self.ga_inv, &self.g, &self.yd, qud, m, &mut self.s.qd);
            self.s.qd.rows_mut(m, k).copy_from(qud);
            self.s
                .pp
                .mass_and_bias(&self.s.q, &self.s.qd, &mut self.s.mass, &mut self.s.bias);
            // M_ID = M_UU - M_UA G; rhs = -b_U - M_UA Gamma_A^{-1} y''.
            self.s.a_kk.copy_from(&self.s.mass.view((m, m), (k, k)));
            self.s
                .a_kk
                .gemm(-1.0, &self.s.mass.view((m, 0), (k, m)), &self.g, 1.0);
            self.s.tmp_m.gemv(1.0, &self.ga_inv, &self.ydd, 0.0);
            self.s.r_k.copy_from(&self.s.bias.rows(m, k));
            self.s.r_k.neg_mut();
            self.s
                .r_k
                .gemv(-1.0, &self.s.mass.view((m, 0), (k, m)), &self.s.tmp_m, 1.0);
            if !solve_in_place(&mut self.s.a_kk, &mut self.s.r_k) {
                return false;
            }
            out.rows_mut(k, k).copy_from(&self.s.r_k);
        }
        out.iter().all(|v| v.is_finite())
    }

    /// Eqs. 113-116 at `t` for the internal state `x` and `q_U'' = acc`; the result is in `self.u`
    /// and `self.s.q` holds `q_des`.
    fn algebraic(
        &mut self,
        t: f64,
        x: &DVector<f64>,
        acc: &DVector<f64>,
    ) -> Result<(), InversionError> {
        let (m, k) = (self.s.m, self.s.k);
        self.set_reference(t);
        self.qu.copy_from(&x.rows(0, k));
        self.qud.copy_from(&x.rows(k, k));
        let (qu, qud) = (&self.qu, &self.qud);
        self.s.q.rows_mut(m, k).copy_from(qu);
        self.s.qd.rows_mut(m, k).copy_from(qud);
        self.s.qdd.rows_mut(m, k).copy_from(acc);
        match self.mode {
            InversionMode::Benchmark => {
                Self::combine(&self.ga_inv, &self.g, &self.y, qu, m, &mut self.s.q);
                Self::combine(&self.ga_inv, &self.g, &self.yd, qud, m, &mut self.s.qd);
                Self::combine(&self.ga_inv, &self.g, &self.ydd, acc, m, &mut self.s.qdd);
            }
            InversionMode::Exact => {
                if !self.started {
                    // Initial guess: the exact linear combination (Eq. 108, alpha = 1).
                    self.s.tmp_m.copy_from(&self.y);
                    self.s.tmp_m.gemv(-1.0, &self.gamma_u, qu, 1.0);
                    let mut head = self.s.q.rows_mut(0, m);
                    head.gemv(1.0, &self.ga_inv, &self.s.tmp_m, 0.0);
                    self.started = true;
                }
                self.s.inverse_output(&self.y, t)?;
                // Eq. 114: H_A q_A' = y' - H_U q_U'.
                self.s.pp.output_jacobian(&self.s.q, &mut self.s.hmat);
                self.s.r_m.copy_from(&self.yd);
                self.s
                    .r_m
                    .gemv(-1.0, &self.s.hmat.view((0, m), (m, k)), &self.qud, 1.0);
                if !solve_ha(&self.s.hmat, &mut self.s.a_mm, &mut self.s.r_m) {
                    return Err(InversionError::InverseOutput { time: t });
                }
                self.s.qd.rows_mut(0, m).copy_from(&self.s.r_m);
                // Eq. 115: H_A q_A'' = y'' - H_U q_U'' - H' q'.
                self.s
                    .pp
                    .output_jacobian_rate(&self.s.q, &self.s.qd, &mut self.s.tmp_m);
                self.s.r_m.copy_from(&self.ydd);
                self.s.r_m -= &self.s.tmp_m;
                self.s
                    .r_m
                    .gemv(-1.0, &self.s.hmat.view((0, m), (m, k)), acc, 1.0);
                if !solve_ha(&self.s.hmat, &mut self.s.a_mm, &mut self.s.r_m) {
                    return Err(InversionError::InverseOutput { time: t });
                }
                self.s.qdd.rows_mut(0, m).copy_from(&self.s.r_m);
            }
        }
        // Eq. 116: u = B_A^{-1} (M_AA q_A'' + M_AU q_U'' + b_A).
        self.s
            .pp
            .mass_and_bias(&self.s.q, &self.s.qd, &mut self.s.mass, &mut self.s.bias);
        self.s.force(&mut self.u, t)?;
        if !self.s.q.iter().all(|v| v.is_finite()) {
            return Err(InversionError::Diverged { time: t });
        }
        Ok(())
    }
}
