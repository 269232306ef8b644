//! Noncausal stable inversion of a nonlinear plant: a Picard iteration around the linear solution
//! over the whole trajectory (Devasia, Chen and Paden, 1996, Section IV).
//!
//! The exact zero dynamics of the true output (`alpha = 1`) in the partitioned coordinates,
//! `x = [q_U; q_U']`, `w = [y; y'; y'']`, is `x' = f(x, w)`: `q_A` from the output map
//! (`h(q_A, q_U) = y`, Eq. 113), `q_A'` and `q_A''` from its Jacobian (Eqs. 114-115) and the
//! unactuated rows of the plant,
//!
//! ```text
//! (M_UU - M_UA H_A^{-1} H_U) q_U'' = -b_U - M_UA H_A^{-1} (y'' - H' q')
//! ```
//!
//! With `A = df/dx` at the rest state of `y(0)` (the linearisation about the reference's operating
//! point, central differences), the iteration solves
//!
//! ```text
//! x_{j+1}' = A x_{j+1} + g_j(t),   g_j = f(x_j, w) - A x_j
//! ```
//!
//! (the linear part plus the nonlinear remainder `f - A x` along the current solution as a known
//! forcing) noncausally on the whole grid `[-pre_actuation, T + post_actuation]`: the stable part
//! of `A` forward from its rest state at the first sample, the unstable part backward from its rest
//! state at the last, both by the precomputed RK4 ([`LtiRk4`]) with `g_j` at the grid points and at
//! the half steps (`x_j` there by cubic Hermite interpolation). `x_0 = 0`, so the first iterate is
//! the linear solution. The spans are those of the linear solution of the plant linearised about
//! `z = 0` ([`super::noncausal::solve_linear`]). The iteration ends when the largest change of `x` between
//! two iterates, relative to the range of `x`, is below `iteration_tolerance`; it fails (and says
//! why) when that residual grows past twice its smallest value (the nonlinearity is too strong for
//! the linearisation), when `max_iterations` pass, or when the zero dynamics linearised along the
//! converged path is not hyperbolic (a zero on the imaginary axis) or changes its number of
//! unstable zeros. The input follows from Eq. 116 along the converged solution; the plant starts at
//! rest at the first sample.

use nalgebra::{DMatrix, DVector};

use super::noncausal::{
    self, check_output_count, hyperbolic_zeros, on_axis, split, zeros_of, Noncausal,
    NoncausalError, NoncausalSettings,
};
use super::scratch::Scratch;
use super::{InversionError, Partition};
use crate::cancel::Cancel;
use crate::model::{linearize, LinearPlant, ModelError, Plant};
use crate::motion::{Kinematics, Reference};
use crate::numeric::{matvec, solve_in_place, LtiRk4};

/// What the iteration did: its residual after every iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationReport {
    /// Iterations run (the first is the linear solution).
    pub iterations: usize,
    /// Largest change of the internal state between two iterates, relative to its range, after
    /// each iteration.
    pub residuals: Vec<f64>,
    /// The tolerance used.
    pub tolerance: f64,
}

/// The exact zero dynamics `x' = f(x, w)` of the true output and Eq. 116, with their buffers.
struct ZeroDynamics<'a> {
    s: Scratch<'a>,
    y: DVector<f64>,
    /// `H_A^{-1} H_U` (`m x k`).
    g: DMatrix<f64>,
}

impl<'a> ZeroDynamics<'a> {
    fn new(plant: &'a dyn Plant, partition: &'a Partition) -> Self {
        let s = Scratch::new(plant, partition);
        let (m, k) = (s.m, s.k);
        ZeroDynamics {
            s,
            y: DVector::zeros(m),
            g: DMatrix::zeros(m, k),
        }
    }

    /// `xdot = f(x, w)`; afterwards `q`, `qd`, `qdd` hold the plant's coordinates.
    fn eval(
        &mut self,
        x: &[f64],
        w: &[f64],
        time: f64,
        xdot: &mut [f64],
    ) -> Result<(), InversionError> {
        let (m, k) = (self.s.m, self.s.k);
        self.y.copy_from_slice(&w[..m]);
        self.s.q.as_mut_slice()[m..].copy_from_slice(&x[..k]);
        self.s.qd.as_mut_slice()[m..].copy_from_slice(&x[k..]);
        self.s.inverse_output(&self.y, time)?;
        self.s.pp.output_jacobian(&self.s.q, &mut self.s.hmat);
        // G = H_A^{-1} H_U, column by column.
        for j in 0..k {
            let mut col = self.s.hmat.column(m + j).clone_owned();
            if !self.s.solve_ha(&mut col) {
                return Err(InversionError::InverseOutput { time });
            }
            self.g.set_column(j, &col);
        }
        // Eq. 114: q_A' = H_A^{-1} y' - G q_U'.
        let mut qad = DVector::from_column_slice(&w[m..2 * m]);
        if !self.s.solve_ha(&mut qad) {
            return Err(InversionError::InverseOutput { time });
        }
        qad.gemv(-1.0, &self.g, &self.s.qd.rows(m, k), 1.0);
        self.s.qd.rows_mut(0, m).copy_from(&qad);
        // s = H_A^{-1} (y'' - H' q'), then q_A'' = s - G q_U'' (Eq. 115).
        self.s
            .pp
            .output_jacobian_rate(&self.s.q, &self.s.qd, &mut self.s.tmp_m);
        let mut s = DVector::from_column_slice(&w[2 * m..3 * m]);
        s -= &self.s.tmp_m;
        if !self.s.solve_ha(&mut s) {
            return Err(InversionError::InverseOutput { time });
        }
        self.s
            .pp
            .mass_and_bias(&self.s.q, &self.s.qd, &mut self.s.mass, &mut self.s.bias);
        // (M_UU - M_UA G) q_U'' = -b_U - M_UA s.
        let m_ua = self.s.mass.view((m, 0), (k, m));
        self.s.a_kk.copy_from(&self.s.mass.view((m, m), (k, k)));
        self.s.a_kk.gemm(-1.0, &m_ua, &self.g, 1.0);
        self.s.r_k.copy_from(&self.s.bias.rows(m, k));
        self.s.r_k.neg_mut();
        self.s.r_k.gemv(-1.0, &m_ua, &s, 1.0);
        if !solve_in_place(&mut self.s.a_kk, &mut self.s.r_k) {
            return Err(InversionError::Diverged { time });
        }
        self.s.qdd.rows_mut(m, k).copy_from(&self.s.r_k);
        s.gemv(-1.0, &self.g, &self.s.r_k, 1.0);
        self.s.qdd.rows_mut(0, m).copy_from(&s);
        xdot[..k].copy_from_slice(&x[k..]);
        xdot[k..].copy_from_slice(self.s.r_k.as_slice());
        if xdot.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(InversionError::Diverged { time })
        }
    }

    /// Eq. 116 at the coordinates of the last [`ZeroDynamics::eval`].
    fn force(&mut self, u: &mut DVector<f64>, time: f64) -> Result<(), InversionError> {
        self.s.force(u, time)
    }

    /// `df/dx` at `(x, w)` by central differences.
    fn jacobian(
        &mut self,
        x: &[f64],
        w: &[f64],
        time: f64,
    ) -> Result<DMatrix<f64>, InversionError> {
        let nx = x.len();
        let mut jac = DMatrix::zeros(nx, nx);
        let (mut probe, mut fp, mut fm) = (x.to_vec(), vec![0.0; nx], vec![0.0; nx]);
        for j in 0..nx {
            let eps = 1e-6 * (1.0 + x[j].abs());
            probe[j] = x[j] + eps;
            self.eval(&probe, w, time, &mut fp)?;
            probe[j] = x[j] - eps;
            self.eval(&probe, w, time, &mut fm)?;
            probe[j] = x[j];
            for i in 0..nx {
                jac[(i, j)] = (fp[i] - fm[i]) / (2.0 * eps);
            }
        }
        Ok(jac)
    }

    /// The rest state `[q_U; 0]` with `f = 0` for the output `w` (Newton from `x`).
    fn rest(&mut self, x: &mut [f64], w: &[f64]) -> Result<(), InversionError> {
        let k = self.s.k;
        let nx = 2 * k;
        x[k..].fill(0.0);
        let mut f = vec![0.0; nx];
        for _ in 0..50 {
            self.eval(x, w, 0.0, &mut f)?;
            if f[k..].iter().all(|v| v.abs() <= 1e-12) {
                return Ok(());
            }
            let jac = self.jacobian(x, w, 0.0)?;
            let mut a = jac.view((k, 0), (k, k)).clone_owned();
            let mut r = DVector::from_column_slice(&f[k..]);
            if !solve_in_place(&mut a, &mut r) {
                break;
            }
            for (xi, ri) in x[..k].iter_mut().zip(r.iter()) {
                *xi -= ri;
            }
        }
        self.eval(x, w, 0.0, &mut f)?;
        if f[k..].iter().all(|v| v.abs() <= 1e-8) {
            Ok(())
        } else {
            Err(InversionError::NoEquilibrium)
        }
    }
}

/// An iterate the zero dynamics cannot evaluate (out of the output map's reach, a singular mass
/// term): the iteration left the plant's workspace. The first iterate is the linear solution: its
/// failure is the reference's.
fn diverged(iteration: usize, e: InversionError) -> NoncausalError {
    match e {
        InversionError::Stopped(s) => NoncausalError::Stopped(s),
        e if iteration > 0 => NoncausalError::IterationDiverged {
            iteration: iteration + 1,
            reason: format!("its iterate left the plant's reach ({e})"),
        },
        e => e.into(),
    }
}

/// Sample `i` of `v` (`nx` values per sample).
fn gi(v: &[f64], i: usize, nx: usize) -> &[f64] {
    &v[i * nx..(i + 1) * nx]
}

/// Largest peak-to-peak value of the components of `x` (`nx` per sample), 1 where it vanishes.
fn range(x: &[f64], nx: usize) -> f64 {
    let mut r = 0.0f64;
    for j in 0..nx {
        let (lo, hi) = x
            .iter()
            .skip(j)
            .step_by(nx)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(*v), h.max(*v))
            });
        r = r.max(hi - lo);
    }
    if r.is_finite() && r > 0.0 {
        r
    } else {
        1.0
    }
}

/// Compute the noncausal feedforward of the nonlinear `plant` (see the module docs).
pub fn solve(
    plant: &dyn Plant,
    reference: &dyn Reference,
    settings: &NoncausalSettings,
    cancel: &Cancel,
) -> Result<Noncausal, NoncausalError> {
    if settings.preview.is_some() {
        return Err(NoncausalError::PreviewNonlinear);
    }
    let n = plant.dofs();
    let m = plant.inputs();
    check_output_count(reference, m)?;
    let k = n - m;
    let nx = 2 * k;
    // The linear solution of the plant linearised about z = 0: the spans, and the checks of the
    // linear method (singular or non-hyperbolic zero dynamics, RK4 step).
    let lin = linearize(plant);
    let lp = LinearPlant::new(lin.mass, lin.damping, lin.stiffness, lin.input, lin.output)
        .map_err(|e: ModelError| NoncausalError::Inversion(e.into()))?;
    let base = noncausal::solve_linear(&lp, reference, settings, &cancel.stage(0.0, 0.1))?;
    let step = settings.step;
    let total = base.feedforward.samples.len() / m - 1;
    let ratio = ((base.feedforward.output_step / step).round() as usize).max(1);
    let pre_steps = (base.pre_actuation / step).round() as usize;
    let shifted = base.reference(reference);

    let mut b0 = DMatrix::zeros(n, m);
    plant.input_matrix(&DVector::zeros(n), &mut b0);
    let partition = Partition::new(&b0)?;
    let mut zd = ZeroDynamics::new(plant, &partition);

    // The reference on the whole grid and at the half steps.
    let nw = 3 * m;
    let mut kin = vec![Kinematics::default(); m];
    let mut pack = |t: f64, w: &mut [f64]| {
        shifted.eval(t, &mut kin);
        for (j, kj) in kin.iter().enumerate() {
            w[j] = kj.p;
            w[m + j] = kj.v;
            w[2 * m + j] = kj.a;
        }
    };
    let mut w_grid = vec![0.0; (total + 1) * nw];
    let mut w_half = vec![0.0; total * nw];
    for i in 0..=total {
        let t = i as f64 * step;
        pack(t, &mut w_grid[i * nw..(i + 1) * nw]);
        if i < total {
            pack(t + 0.5 * step, &mut w_half[i * nw..(i + 1) * nw]);
        }
    }
    cancel.check_now()?;
    let time = |g: usize| g as f64 * step - pre_steps as f64 * step;

    // The linearisation about the rest state of y(0).
    let mut x_rest = vec![0.0; nx];
    zd.rest(&mut x_rest, &w_grid[..nw])?;
    let a = zd.jacobian(&x_rest, &w_grid[..nw], time(0))?;
    let zeros = hyperbolic_zeros(&a)?;
    let nu = zeros.iter().filter(|z| z.re > 0.0).count();
    let sp = split(&a, &DMatrix::identity(nx, nx), nu).ok_or(NoncausalError::SplitFailed {
        zeros: zeros.clone(),
    })?;
    let ns = sp.ns;
    let mut fwd = LtiRk4::new(&sp.a_s, &sp.e_s, step);
    let mut bwd = LtiRk4::new(&(-&sp.a_u), &(-&sp.e_u), step);
    let as_lu = sp.a_s.clone().lu();
    let au_lu = sp.a_u.clone().lu();
    let a_cm = a.clone();

    let tol = settings.iteration_tolerance;
    let mut x_cur = vec![0.0; (total + 1) * nx];
    let mut x_new = vec![0.0; (total + 1) * nx];
    let mut f_grid = vec![0.0; (total + 1) * nx];
    let mut g_grid = vec![0.0; (total + 1) * nx];
    let mut g_half = vec![0.0; total * nx];
    let mut xh = vec![0.0; nx];
    let mut fh = vec![0.0; nx];
    let mut ax = vec![0.0; nx];
    let mut residuals: Vec<f64> = Vec::new();
    let mut xi_s = DVector::zeros(ns);
    let mut xi_u = DVector::zeros(nu);
    let mut xi = vec![0.0; nx];
    let fraction = |iteration: usize| 0.1 + 0.8 * iteration as f64 / settings.max_iterations as f64;
    let converged = loop {
        let iteration = residuals.len();
        if iteration >= settings.max_iterations {
            break false;
        }
        // The forcing g = f(x_j, w) - A x_j at the grid points and the half steps.
        for g in 0..=total {
            let (x, f) = (
                &x_cur[g * nx..(g + 1) * nx],
                &mut f_grid[g * nx..(g + 1) * nx],
            );
            zd.eval(x, &w_grid[g * nw..(g + 1) * nw], time(g), f)
                .map_err(|e| diverged(iteration, e))?;
            matvec(a_cm.as_slice(), nx, x, &mut ax);
            for ((o, fv), av) in g_grid[g * nx..(g + 1) * nx]
                .iter_mut()
                .zip(f.iter())
                .zip(&ax)
            {
                *o = fv - av;
            }
            if g % 256 == 0 {
                cancel.check()?;
            }
        }
        for i in 0..total {
            for j in 0..nx {
                let (x0, x1) = (x_cur[i * nx + j], x_cur[(i + 1) * nx + j]);
                let (f0, f1) = (f_grid[i * nx + j], f_grid[(i + 1) * nx + j]);
                xh[j] = 0.5 * (x0 + x1) + step / 8.0 * (f0 - f1);
            }
            zd.eval(
                &xh,
                &w_half[i * nw..(i + 1) * nw],
                time(i) + 0.5 * step,
                &mut fh,
            )
            .map_err(|e| diverged(iteration, e))?;
            matvec(a_cm.as_slice(), nx, &xh, &mut ax);
            for ((o, fv), av) in g_half[i * nx..(i + 1) * nx].iter_mut().zip(&fh).zip(&ax) {
                *o = fv - av;
            }
            if i % 256 == 0 {
                cancel.check()?;
            }
        }
        // The stable part forward from its rest state at the first sample, the unstable part
        // backward from its rest state at the last; x = V [xi_s; xi_u].
        let rest_of =
            |lu: &nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>, e: &DMatrix<f64>, g: &[f64]| {
                let eg = e * DVector::from_column_slice(g);
                lu.solve(&(-eg))
                    .unwrap_or_else(|| DVector::zeros(e.nrows()))
            };
        xi_s.copy_from(&rest_of(&as_lu, &sp.e_s, gi(&g_grid, 0, nx)));
        x_new[..ns].copy_from_slice(xi_s.as_slice());
        for i in 0..total {
            let (b0, bh, b1) = fwd.inputs_mut();
            b0.copy_from_slice(gi(&g_grid, i, nx));
            bh.copy_from_slice(gi(&g_half, i, nx));
            b1.copy_from_slice(gi(&g_grid, i + 1, nx));
            fwd.step(&mut xi_s);
            x_new[(i + 1) * nx..(i + 1) * nx + ns].copy_from_slice(xi_s.as_slice());
            if i % 256 == 0 {
                cancel.check()?;
            }
        }
        xi_u.copy_from(&rest_of(&au_lu, &sp.e_u, gi(&g_grid, total, nx)));
        x_new[total * nx + ns..(total + 1) * nx].copy_from_slice(xi_u.as_slice());
        for i in (0..total).rev() {
            let (b0, bh, b1) = bwd.inputs_mut();
            b0.copy_from_slice(gi(&g_grid, i + 1, nx));
            bh.copy_from_slice(gi(&g_half, i, nx));
            b1.copy_from_slice(gi(&g_grid, i, nx));
            bwd.step(&mut xi_u);
            x_new[i * nx + ns..(i + 1) * nx].copy_from_slice(xi_u.as_slice());
            if i % 256 == 0 {
                cancel.check()?;
            }
        }
        for g in 0..=total {
            xi.copy_from_slice(&x_new[g * nx..(g + 1) * nx]);
            matvec(sp.v.as_slice(), nx, &xi, &mut x_new[g * nx..(g + 1) * nx]);
        }
        let scale = range(&x_new, nx);
        let change = x_new
            .iter()
            .zip(&x_cur)
            .fold(0.0f64, |s, (a, b)| s.max((a - b).abs()))
            / scale;
        std::mem::swap(&mut x_cur, &mut x_new);
        let best = residuals.iter().copied().fold(f64::INFINITY, f64::min);
        residuals.push(change);
        cancel.report(fraction(iteration + 1));
        if !change.is_finite() || change > 2.0 * best {
            return Err(NoncausalError::IterationDiverged {
                iteration: iteration + 1,
                reason: format!("its residual grew to {change:e} (best {best:e})"),
            });
        }
        // The first iterate is the linear solution: its change from x_0 = 0 is no residual.
        if iteration > 0 && change <= tol {
            break true;
        }
    };
    if !converged {
        return Err(NoncausalError::IterationBudget {
            iterations: residuals.len(),
            residual: residuals.last().copied().unwrap_or(f64::INFINITY),
            tolerance: tol,
        });
    }

    // The zero dynamics linearised along the converged path: hyperbolic, as many unstable zeros.
    let mut fx = vec![0.0; nx];
    for j in 0..=10 {
        let g = pre_steps + (total - pre_steps) * j / 10;
        let x = &x_cur[g * nx..(g + 1) * nx];
        let jac = zd.jacobian(x, &w_grid[g * nw..(g + 1) * nw], time(g))?;
        let z = zeros_of(&jac)?;
        let unstable = z.iter().filter(|p| p.re > 0.0).count();
        if z.iter().any(|p| on_axis(*p)) || unstable != nu {
            return Err(NoncausalError::NotHyperbolicAlongPath {
                time: time(g),
                zeros: z,
                unstable: nu,
            });
        }
    }
    cancel.check_now()?;

    // Eq. 116 along the converged solution.
    let records = total / ratio + 1;
    let series = |count: usize| {
        (0..count)
            .map(|_| Vec::with_capacity(records))
            .collect::<Vec<Vec<f64>>>()
    };
    let (mut t_out, mut forces, mut actuated, mut unactuated, mut original) = (
        Vec::with_capacity(records),
        series(m),
        series(m),
        series(k),
        series(n),
    );
    let mut samples = Vec::with_capacity((total + 1) * m);
    let mut u = DVector::zeros(m);
    let mut z = DVector::zeros(n);
    let mut initial_state = DVector::zeros(n);
    for g in 0..=total {
        zd.eval(
            &x_cur[g * nx..(g + 1) * nx],
            &w_grid[g * nw..(g + 1) * nw],
            time(g),
            &mut fx,
        )?;
        zd.force(&mut u, time(g))?;
        samples.extend(u.iter().copied());
        if g == 0 {
            zd.s.pp.to_original(&zd.s.q, &mut initial_state);
        }
        if g % ratio == 0 {
            zd.s.pp.to_original(&zd.s.q, &mut z);
            t_out.push(g as f64 * step);
            for (s, v) in forces.iter_mut().zip(u.iter()) {
                s.push(*v);
            }
            for (i, s) in actuated.iter_mut().enumerate() {
                s.push(zd.s.q[i]);
            }
            for (i, s) in unactuated.iter_mut().enumerate() {
                s.push(zd.s.q[m + i]);
            }
            for (i, s) in original.iter_mut().enumerate() {
                s.push(z[i]);
            }
        }
        if g % 256 == 0 {
            cancel.check()?;
        }
    }
    cancel.report(1.0);
    let mut nc = base;
    let ff = &mut nc.feedforward;
    ff.t = t_out;
    ff.forces = forces;
    ff.actuated = actuated;
    ff.unactuated = unactuated;
    ff.original = original;
    ff.samples = samples;
    ff.initial_state = initial_state;
    ff.poles = zeros.clone();
    nc.zeros = zeros;
    nc.unstable_zeros = nu;
    nc.iteration = Some(IterationReport {
        iterations: residuals.len(),
        residuals,
        tolerance: tol,
    });
    Ok(nc)
}
