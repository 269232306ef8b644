//! Noncausal stable inversion (Devasia, Chen and Paden, 1996) of a linear plant: exact tracking of
//! the true output (`alpha = 1`) with pre- and post-actuation, and its finite-preview variant.
//!
//! The causal method of the thesis (Section 6.2) redefines the output (`alpha < 1`) so that the
//! internal dynamics can be integrated forward. Here the output is the true one, and the internal
//! dynamics of Eq. 112 at `alpha = 1` (the zero dynamics of the plant, `x = [q_U; q_U']`,
//! `x' = A x + E w`, `w = [y; y'; y'']`, see `linear.rs`) is split by its spectral projectors into a
//! stable and an unstable part:
//!
//! ```text
//! S = sign(A)   (Newton's iteration S <- (c S + (c S)^{-1}) / 2, c = |det S|^{-1/n})
//! P_u = (I + S) / 2,  P_s = (I - S) / 2,  V = [V_s, V_u] (orthonormal bases of their ranges)
//! V^{-1} A V = diag(A_s, A_u),  V^{-1} E = [E_s; E_u],  x = V_s xi_s + V_u xi_u
//! ```
//!
//! `xi_s` is integrated forward from the rest state of `y(0)`, `xi_u` backward from the rest state
//! of `y(T)`, both by the same precomputed RK4 as the causal method (`LtiRk4`: the backward
//! integration is RK4 of `d xi_u / d tau = -A_u xi_u - E_u w(T - tau)`). Before the reference starts
//! `w` is constant, so `xi_s` rests and `xi_u` decays backward with the unstable zeros; after it ends
//! `xi_u` rests and `xi_s` decays forward. The **pre-actuation** (the span before `t = 0`) and the
//! **post-actuation** (after the end of the reference) are the shortest whole numbers of output
//! steps after which the neglected tail is below `tail_tolerance`, relative: both
//! `max |du| / range(u)` and `max |dx| / range(x)`, where `du` is the input the remaining deviation
//! `dx` of the internal state from its rest state would still command and `range` is the
//! peak-to-peak value over the reference's own span. The actuated coordinates and the input come from
//! the same equations as the causal method (Eqs. 113-116 with the true output map: `LinearInversion`
//! at `alpha = 1`, exact mode). The plant starts at rest, in the static equilibrium of `y(0)`, at the
//! first sample.
//!
//! **Finite preview** (`preview`, s): at time `t` only `w` on `[t, t + T_p]` is known. The unstable
//! part is then integrated backward over the window only, from the *quasi-static* value
//! `xi_u = -A_u^{-1} E_u w(t + T_p)` at its end (the correction: the truncation of Zou and Devasia
//! without correction starts from zero; the frozen-time rest state is exact for a slowly varying
//! reference and removes the offset of a held position). By linearity this is the full solution plus
//! `P^N (b(t + T_p) - xi_u(t + T_p))`, with `P` the backward RK4 step and `N = T_p / step`, and the
//! pre-actuation is at most `T_p`. The tracking error the preview costs is predicted from the linear
//! model: the plant driven by the input difference, from the difference of the initial states.

use nalgebra::{Complex, DMatrix, DVector};

use super::linear::LinearInversion;
pub use super::noncausal_nonlinear::IterationReport;
use super::{
    AlphaChoice, Feedforward, InternalDynamics, InversionError, InversionMode, MassRank, Partition,
};
use crate::cancel::{Cancel, Stopped};
use crate::model::{LinearPlant, ModelError, Plant};
use crate::motion::{Kinematics, Reference};
use crate::numeric::{eigenvalues, matvec, rk4_amplification, LtiRk4};

/// Settings of one noncausal inversion.
#[derive(Debug, Clone)]
pub struct NoncausalSettings {
    /// RK4 step of both parts of the internal dynamics (s).
    pub step: f64,
    /// Sampling of the returned series (s), a whole multiple of `step`.
    pub output_step: f64,
    /// Relative size of the neglected tails that ends the pre- and post-actuation (default 1e-5;
    /// see the module docs for the measure).
    pub tail_tolerance: f64,
    /// Bound on the pre-actuation (s); `None`: as long as the tail tolerance asks.
    pub preview: Option<f64>,
    /// Longest pre- or post-actuation searched (s, default 600).
    pub max_span: f64,
    /// Nonlinear plants: the iteration ends when the largest change of the internal state
    /// between two iterates, relative to its range, is at most this (default 1e-8).
    pub iteration_tolerance: f64,
    /// Nonlinear plants: the most iterations (default 50; the first is the linear solution).
    pub max_iterations: usize,
}

impl NoncausalSettings {
    /// Default tail tolerance, unbounded preview.
    pub fn new(step: f64, output_step: f64) -> Self {
        NoncausalSettings {
            step,
            output_step,
            tail_tolerance: DEFAULT_TAIL_TOLERANCE,
            preview: None,
            max_span: 600.0,
            iteration_tolerance: DEFAULT_ITERATION_TOLERANCE,
            max_iterations: DEFAULT_MAX_ITERATIONS,
        }
    }
}

/// Default relative tail tolerance.
pub const DEFAULT_TAIL_TOLERANCE: f64 = 1e-5;
/// Default relative tolerance of the iteration for nonlinear plants.
pub const DEFAULT_ITERATION_TOLERANCE: f64 = 1e-8;
/// Default iteration budget for nonlinear plants.
pub const DEFAULT_MAX_ITERATIONS: usize = 50;

/// Why a noncausal inversion could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoncausalError {
    /// An error shared with the causal method (plant, partition, `Gamma_A`, divergence).
    #[error(transparent)]
    Inversion(#[from] InversionError),
    /// A preview was given for a nonlinear plant (the truncation is linear only).
    #[error("a finite preview applies to linear plants only (kind: linear); omit preview for this plant")]
    PreviewNonlinear,
    /// Nonlinear plant: the residual of the iteration around the linear solution grew.
    #[error("the iteration around the linear solution diverges at iteration {iteration}: {reason}; the nonlinearity along this reference is too strong for the linearisation: use a slower or smaller motion, or method causal")]
    IterationDiverged {
        /// The iteration (1 is the linear solution).
        iteration: usize,
        /// What grew: the residual, or the iterate out of the plant's reach.
        reason: String,
    },
    /// Nonlinear plant: the iteration did not reach its tolerance within its budget.
    #[error("the iteration around the linear solution did not converge in {iterations} iterations: residual {residual:e} above iteration_tolerance {tolerance:e}; raise max_iterations or iteration_tolerance")]
    IterationBudget {
        /// Iterations run.
        iterations: usize,
        /// The last residual.
        residual: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// Nonlinear plant: the zero dynamics linearised along the path is not hyperbolic, or its
    /// number of unstable zeros changes (a zero crosses the imaginary axis).
    #[error("the zero dynamics at alpha = 1 is not hyperbolic along the path: at t = {time} s its linearisation has the zeros {} ({unstable} unstable at the start)", list(.zeros))]
    NotHyperbolicAlongPath {
        /// Time on the reference's axis (s).
        time: f64,
        /// The zeros there.
        zeros: Vec<Complex<f64>>,
        /// Unstable zeros at the reference's start.
        unstable: usize,
    },
    /// `M_ID = M_UU - M_UA Gamma_A^{-1} Gamma_U` at `alpha = 1` (Eq. 124) is rank deficient: the
    /// output and its derivatives fix `dofs - rank` combinations of the unactuated accelerations,
    /// so the zero dynamics has fewer states than the `2 (n - m)` the method integrates (the
    /// crane's load position: `M_ID = m h^2 (1 - alpha)` vanishes at `alpha = 1`, Eq. 130).
    /// Found before any eigenvalue is computed.
    #[error("the zero dynamics of this output has fewer than 2 (n - m) = {} states: M_ID = M_UU - M_UA Gamma_A^-1 Gamma_U at alpha = 1 (Eq. 124) has rank {rank} of {dofs} (smallest singular value {smallest:.3e} against {scale:.3e}, the size of its terms), so the output fixes {} combinations of the unactuated accelerations; the noncausal inversion does not apply to this output: use method causal", twice(.dofs), fixed(.dofs, .rank))]
    SingularZeroDynamics {
        /// The numerical rank of `M_ID`.
        rank: usize,
        /// `n - m`, its size.
        dofs: usize,
        /// Its smallest singular value.
        smallest: f64,
        /// The larger spectral norm of `M_UU` and `M_UA Gamma_A^{-1} Gamma_U`.
        scale: f64,
    },
    /// The eigenvalue iteration on the zero dynamics did not converge.
    #[error("the zeros of the plant (the eigenvalues of its zero dynamics) could not be computed: the eigenvalue iteration did not converge")]
    ZerosNotComputed,
    /// Zeros on (or numerically at) the imaginary axis: the inverse is not bounded.
    #[error("the zero dynamics is not hyperbolic: zeros on the imaginary axis {}", list(.zeros))]
    NotHyperbolic {
        /// The zeros with (nearly) zero real part.
        zeros: Vec<Complex<f64>>,
    },
    /// The spectral projectors did not separate the stable and the unstable zeros accurately.
    #[error("the stable and unstable parts of the zero dynamics could not be separated accurately (zeros {})", list(.zeros))]
    SplitFailed {
        /// All zeros.
        zeros: Vec<Complex<f64>>,
    },
    /// RK4 at `step` cannot integrate a part of the zero dynamics.
    #[error("RK4 at step {step} s cannot integrate the zeros {}; use a smaller step", list(.zeros))]
    StepTooLarge {
        /// The step.
        step: f64,
        /// The zeros `lambda` (forward: stable ones; backward: `-lambda` of unstable ones) out of
        /// RK4's stability region.
        zeros: Vec<Complex<f64>>,
    },
    /// The tails do not decay below the tolerance within `max_span`.
    #[error("the {which}-actuation needs more than {max_span} s to bring the tail below {tolerance} (slowest zero {slowest}); give a preview or a larger tail_tolerance")]
    SpanTooLong {
        /// `"pre"` or `"post"`.
        which: &'static str,
        /// The limit.
        max_span: f64,
        /// The tolerance.
        tolerance: f64,
        /// The slowest zero of that part.
        slowest: Complex<f64>,
    },
    /// The computation was stopped.
    #[error(transparent)]
    Stopped(#[from] Stopped),
}

fn twice(dofs: &usize) -> usize {
    2 * dofs
}

fn fixed(dofs: &usize, rank: &usize) -> usize {
    dofs.saturating_sub(*rank)
}

fn list(z: &[Complex<f64>]) -> String {
    z.iter()
        .map(|p| format!("{:.6}{:+.6}i", p.re, p.im))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The noncausal feedforward.
///
/// `feedforward` is on the time axis of the first sample: its `t = 0` is `-pre_actuation` on the
/// reference's axis ([`Noncausal::reference`] shifts a reference onto it, for the verification).
#[derive(Debug, Clone)]
pub struct Noncausal {
    /// The input and the coordinates, from the first sample (`t = 0` is `-pre_actuation`).
    pub feedforward: Feedforward,
    /// Span of the input before the reference starts (s).
    pub pre_actuation: f64,
    /// Span of the input after the reference ends (s).
    pub post_actuation: f64,
    /// The pre-actuation the tail tolerance asks for, without preview bound (s).
    pub required_pre_actuation: f64,
    /// Whether the preview is shorter than the required pre-actuation (the truncation applies).
    pub preview_binds: bool,
    /// The preview used (s), when given.
    pub preview: Option<f64>,
    /// Zeros of the plant (poles of the internal dynamics at `alpha = 1`), the unstable first.
    pub zeros: Vec<Complex<f64>>,
    /// Number of zeros with positive real part.
    pub unstable_zeros: usize,
    /// The relative tails reached at the first and at the last sample.
    pub tails: (f64, f64),
    /// Largest tracking error per output that the preview costs, predicted from the linear model
    /// (`None` without a binding preview).
    pub predicted_preview_error: Option<Vec<f64>>,
    /// The tail tolerance used.
    pub tail_tolerance: f64,
    /// Nonlinear plants: the iteration around the linear solution (`None` for a linear plant).
    pub iteration: Option<IterationReport>,
}

impl Noncausal {
    /// `reference` on the time axis of [`Noncausal::feedforward`] (held before its start and after
    /// its end).
    pub fn reference<'a>(&self, reference: &'a dyn Reference) -> Shifted<'a> {
        Shifted {
            inner: reference,
            pre: self.pre_actuation,
            post: self.post_actuation,
        }
    }
}

/// A reference delayed by the pre-actuation and held over the post-actuation.
pub struct Shifted<'a> {
    inner: &'a dyn Reference,
    pre: f64,
    post: f64,
}

impl Reference for Shifted<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn motion_end(&self) -> f64 {
        self.pre + self.inner.motion_end()
    }
    fn end_time(&self) -> f64 {
        self.pre + self.inner.end_time() + self.post
    }
    fn eval(&self, t: f64, out: &mut [Kinematics]) {
        let end = self.inner.end_time();
        let s = t - self.pre;
        let clamped = s.clamp(0.0, end);
        self.inner.eval(clamped, out);
        if clamped != s {
            for o in out.iter_mut() {
                o.v = 0.0;
                o.a = 0.0;
            }
        }
    }
}

/// The spectral split of `x' = A x + E w` into stable and unstable parts.
pub(crate) struct Split {
    /// `[V_s, V_u]`.
    pub(crate) v: DMatrix<f64>,
    /// Stable states.
    pub(crate) ns: usize,
    /// `A_s`.
    pub(crate) a_s: DMatrix<f64>,
    /// `E_s`.
    pub(crate) e_s: DMatrix<f64>,
    /// `A_u`.
    pub(crate) a_u: DMatrix<f64>,
    /// `E_u`.
    pub(crate) e_u: DMatrix<f64>,
}

/// `sign(A)` by Newton's iteration with determinant scaling (Higham, Functions of Matrices, 5.3),
/// until the update stops shrinking; `None` if the result is not an involution (`S^2 = I`: the
/// eigenvalues are too near the imaginary axis).
fn matrix_sign(a: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let mut s = a.clone();
    let mut previous = f64::INFINITY;
    let mut scaled = true;
    for _ in 0..100 {
        let lu = s.clone().lu();
        let det = lu.determinant();
        let inv = lu.try_inverse()?;
        // Scaling speeds up the first iterations; near convergence it only adds round-off.
        let c = if scaled && det.is_finite() && det != 0.0 {
            det.abs().powf(-1.0 / n as f64)
        } else {
            1.0
        };
        let next = (&s * c + inv / c) * 0.5;
        if !next.iter().all(|v| v.is_finite()) {
            return None;
        }
        let change = (&next - &s).amax() / next.amax().max(1.0);
        s = next;
        if change <= 1e-14 || (!scaled && change < 1e-9 && change >= previous) {
            break;
        }
        if scaled && change < 1e-2 {
            scaled = false;
            previous = f64::INFINITY;
        } else {
            previous = change;
        }
    }
    let check = (&s * &s - DMatrix::identity(n, n)).amax() / s.amax().max(1.0).powi(2);
    (check <= 1e-8).then_some(s)
}

/// An orthonormal basis of the range of the projector `p` of rank `rank`: the first `rank`
/// columns of `Q` of its column-pivoted QR decomposition.
fn range_basis(p: &DMatrix<f64>, rank: usize) -> Option<DMatrix<f64>> {
    let n = p.nrows();
    if rank == 0 {
        return Some(DMatrix::zeros(n, 0));
    }
    let qr = p.clone().col_piv_qr();
    let r = qr.r();
    // The rank must show in R's diagonal: `rank` entries of the order of `|P|`, then round-off.
    let scale = p.amax().max(1.0);
    if r[(rank - 1, rank - 1)].abs() <= 1e-8 * scale
        || (rank < n.min(p.ncols()) && r[(rank, rank)].abs() > 1e-6 * scale)
    {
        return None;
    }
    Some(qr.q().columns(0, rank).clone_owned())
}

/// The split of `x' = A x + E w` with `unstable` unstable eigenvalues; `None` if the projectors
/// do not separate them accurately.
pub(crate) fn split(a: &DMatrix<f64>, e: &DMatrix<f64>, unstable: usize) -> Option<Split> {
    let n = a.nrows();
    let sign = matrix_sign(a)?;
    let id = DMatrix::<f64>::identity(n, n);
    let p_u = (&id + &sign) * 0.5;
    let p_s = (&id - &sign) * 0.5;
    let ns = n - unstable;
    let v_s = range_basis(&p_s, ns)?;
    let v_u = range_basis(&p_u, unstable)?;
    let mut v = DMatrix::zeros(n, n);
    v.columns_mut(0, ns).copy_from(&v_s);
    v.columns_mut(ns, unstable).copy_from(&v_u);
    let w = v.clone().try_inverse()?;
    let t = &w * a * &v;
    let f = &w * e;
    let split = Split {
        a_s: t.view((0, 0), (ns, ns)).clone_owned(),
        a_u: t.view((ns, ns), (unstable, unstable)).clone_owned(),
        e_s: f.rows(0, ns).clone_owned(),
        e_u: f.rows(ns, unstable).clone_owned(),
        ns,
        v,
    };
    // The off-diagonal blocks vanish (both ranges are invariant) up to round-off.
    let coupling = t
        .view((0, ns), (ns, unstable))
        .amax()
        .max(t.view((ns, 0), (unstable, ns)).amax());
    (coupling <= 1e-7 * t.amax().max(1.0)).then_some(split)
}

/// `w = [y; y'; y'']` of `reference` at `t`.
fn pack(reference: &dyn Reference, t: f64, kin: &mut [Kinematics], w: &mut [f64]) {
    let m = kin.len();
    reference.eval(t, kin);
    for (j, kj) in kin.iter().enumerate() {
        w[j] = kj.p;
        w[m + j] = kj.v;
        w[2 * m + j] = kj.a;
    }
}

/// The rest state `-A^{-1} E w` of a part.
fn rest(
    a_lu: &nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    e: &DMatrix<f64>,
    w: &[f64],
) -> DVector<f64> {
    if e.nrows() == 0 {
        return DVector::zeros(0);
    }
    let ew = e * DVector::from_column_slice(w);
    a_lu.solve(&(-ew))
        .unwrap_or_else(|| DVector::zeros(e.nrows()))
}

/// Steps between two [`Cancel::check`]s in the per-step loops.
const CHECK_EVERY: usize = 256;

/// `dst = src` entry by entry (the slices are a few entries long: no `memcpy` call).
#[inline(always)]
fn copy(dst: &mut [f64], src: &[f64]) {
    debug_assert_eq!(dst.len(), src.len());
    for (d, s) in dst.iter_mut().zip(src) {
        *d = *s;
    }
}

/// A capacity hint for the pre- or post-actuation: the steps after which a tail `first` decays to
/// `tol` at `rate` (1/s), rounded up to whole output steps, with a margin, at most `limit`.
fn estimated_steps(
    first: f64,
    tol: f64,
    rate: f64,
    step: f64,
    limit: usize,
    ratio: usize,
) -> usize {
    let span = (first / tol).ln().max(0.0) / rate;
    if !(span.is_finite() && span >= 0.0) {
        return 0;
    }
    ((1.05 * span / step) as usize + 2 * ratio).min(limit.saturating_add(ratio))
}

/// One tail: a part's deviation from its rest state outside the reference's span.
struct Decay<'a> {
    /// `P`, the RK4 transition of the part (forward, or backward for the unstable part).
    p: DMatrix<f64>,
    /// The part's basis `V_s` or `V_u` in `x`.
    basis: &'a DMatrix<f64>,
    /// Output step in steps: the tail is measured every `ratio` steps.
    ratio: usize,
    /// The preview in steps: the tail is cut there.
    stop_at: Option<usize>,
    max_steps: usize,
    tol: f64,
    /// Decay rate of the slowest zero (1/s), for the capacity.
    rate: f64,
    step: f64,
    /// The error when `max_steps` pass.
    too_long: NoncausalError,
}

/// How a tail ended: after `steps` steps with the tail `reached`, cut by the preview or not.
struct TailEnd {
    steps: usize,
    reached: f64,
    cut: bool,
}

/// `d_{j+1} = P d_j` from `d0`, written in place into `dev` (`d_j` at `(j - 1) * len` for `j >= 1`,
/// from the previous entry into the next, the capacity estimated from the slowest zero), until
/// `tail(basis d_j)` (measured every output step) is at most the tolerance, or the preview cuts.
fn decay(
    s: &Decay,
    d0: &[f64],
    dev: &mut Vec<f64>,
    tail: &mut dyn FnMut(&DVector<f64>) -> f64,
    dx: &mut DVector<f64>,
    cancel: &Cancel,
) -> Result<TailEnd, NoncausalError> {
    let len = d0.len();
    let nx = dx.len();
    let mut j = 0;
    loop {
        if j % s.ratio == 0 {
            let d = if j == 0 {
                d0
            } else {
                &dev[(j - 1) * len..j * len]
            };
            matvec(s.basis.as_slice(), nx, d, dx.as_mut_slice());
            let reached = tail(dx);
            if j == 0 {
                let limit = s.stop_at.map_or(s.max_steps, |p| p.min(s.max_steps));
                dev.reserve(estimated_steps(reached, s.tol, s.rate, s.step, limit, s.ratio) * len);
            }
            let cut = s.stop_at.is_some_and(|p| j >= p);
            if reached <= s.tol || cut {
                // A binding preview: the truncation sets the rest.
                return Ok(TailEnd {
                    steps: j,
                    reached,
                    cut: cut && reached > s.tol,
                });
            }
            if j >= s.max_steps {
                return Err(s.too_long.clone());
            }
        }
        dev.resize((j + 1) * len, 0.0);
        let (done, next) = dev.split_at_mut(j * len);
        let d = if j == 0 { d0 } else { &done[(j - 1) * len..] };
        matvec(s.p.as_slice(), len, d, next);
        j += 1;
        if j % CHECK_EVERY == 0 {
            cancel.check()?;
        }
    }
}

/// Largest entry of `v` in absolute value (0 for an empty vector).
fn amax(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |s, x| s.max(x.abs()))
}

/// Compute the noncausal feedforward of `plant` for `reference`: for a linear plant as the module
/// docs say, for a nonlinear one by the iteration around the linear solution
/// (`noncausal_nonlinear.rs`; Devasia, Chen and Paden, Section IV).
pub fn solve(
    plant: &dyn Plant,
    reference: &dyn Reference,
    settings: &NoncausalSettings,
    cancel: &Cancel,
) -> Result<Noncausal, NoncausalError> {
    match plant.as_linear() {
        Some(lin) => solve_linear(lin, reference, settings, cancel),
        None => super::noncausal_nonlinear::solve(plant, reference, settings, cancel),
    }
}

/// [`solve`] for a linear plant.
pub(crate) fn solve_linear(
    lin: &LinearPlant,
    reference: &dyn Reference,
    settings: &NoncausalSettings,
    cancel: &Cancel,
) -> Result<Noncausal, NoncausalError> {
    let n = lin.mass().nrows();
    let m = lin.input().ncols();
    check_output_count(reference, m)?;
    let k = n - m;
    let nx = 2 * k;
    let partition = Partition::new(lin.input())?;
    let q = &partition.q;
    let qt = q.transpose();
    let work = LinearPlant::new(
        (&qt * lin.mass() * q + (&qt * lin.mass() * q).transpose()) * 0.5,
        &qt * lin.damping() * q,
        &qt * lin.stiffness() * q,
        &qt * lin.input(),
        lin.output_matrix() * q,
    )
    .map_err(|e: ModelError| NoncausalError::Inversion(e.into()))?;
    let internal = InternalDynamics::new(
        work.mass().clone(),
        work.damping().clone(),
        work.stiffness().clone(),
        work.output_matrix(),
    )?;
    let step = settings.step;
    // The structural check before any eigenvalue: M_ID of full rank (Eq. 124 at alpha = 1).
    let rank = internal.mass_rank(1.0);
    let singular = || singular_zero_dynamics(rank);
    if rank.rank < rank.dofs {
        return Err(singular());
    }
    let id = internal.matrices(1.0).ok_or_else(singular)?;
    let mut inversion = LinearInversion::new(&work, &internal, 1.0, InversionMode::Exact, step)
        .ok_or_else(singular)?;

    // The zero dynamics x' = A x + E w (Eq. 112 at alpha = 1).
    let mut a = DMatrix::zeros(nx, nx);
    a.view_mut((0, k), (k, k)).fill_with_identity();
    a.view_mut((k, 0), (k, k)).copy_from(&id.a_q);
    a.view_mut((k, k), (k, k)).copy_from(&id.a_v);
    let mut e = DMatrix::zeros(nx, 3 * m);
    e.view_mut((k, 0), (k, m)).copy_from(&id.e_p);
    e.view_mut((k, m), (k, m)).copy_from(&id.e_v);
    e.view_mut((k, 2 * m), (k, m)).copy_from(&id.e_a);
    let zeros = hyperbolic_zeros(&a)?;
    let unstable_zeros = zeros.iter().filter(|z| z.re > 0.0).count();
    let forward_bad: Vec<_> = zeros
        .iter()
        .copied()
        .filter(|z| rk4_amplification(step, -z.re.abs(), z.im) > 1.0 + 1e-12)
        .collect();
    if !forward_bad.is_empty() {
        return Err(NoncausalError::StepTooLarge {
            step,
            zeros: forward_bad,
        });
    }
    let sp = split(&a, &e, unstable_zeros).ok_or(NoncausalError::SplitFailed {
        zeros: zeros.clone(),
    })?;
    let (ns, nu) = (sp.ns, unstable_zeros);
    let as_lu = sp.a_s.clone().lu();
    let au_lu = sp.a_u.clone().lu();
    let mut fwd = LtiRk4::new(&sp.a_s, &sp.e_s, step);
    let mut bwd = LtiRk4::new(&(-&sp.a_u), &(-&sp.e_u), step);
    let v_s = sp.v.columns(0, ns).clone_owned();
    let v_u = sp.v.columns(ns, nu).clone_owned();

    // The reference's own span, sampled at the grid and at the half steps.
    let ratio = ((settings.output_step / step).round() as usize).max(1);
    let steps = (reference.end_time() / step - 1e-9).ceil().max(1.0) as usize;
    let nw = 3 * m;
    let mut kin = vec![Kinematics::default(); m];
    let mut w_grid = vec![0.0; (steps + 1) * nw];
    let mut w_half = vec![0.0; steps * nw];
    for i in 0..=steps {
        let t = i as f64 * step;
        pack(reference, t, &mut kin, &mut w_grid[i * nw..(i + 1) * nw]);
        if i < steps {
            pack(
                reference,
                t + 0.5 * step,
                &mut kin,
                &mut w_half[i * nw..(i + 1) * nw],
            );
        }
        if i % CHECK_EVERY == 0 {
            cancel.check()?;
        }
    }
    let w0 = w_grid[..nw].to_vec();
    let w_end = w_grid[steps * nw..].to_vec();
    let rest_s0 = rest(&as_lu, &sp.e_s, &w0);
    let rest_u0 = rest(&au_lu, &sp.e_u, &w0);
    let rest_s_end = rest(&as_lu, &sp.e_s, &w_end);
    let rest_u_end = rest(&au_lu, &sp.e_u, &w_end);

    // The unstable part backward over [0, T] from its rest state at T.
    let mut xi_u = vec![0.0; (steps + 1) * nu];
    let mut state = rest_u_end.clone();
    xi_u[steps * nu..].copy_from_slice(state.as_slice());
    for i in (0..steps).rev() {
        let (b0, bh, b1) = bwd.inputs_mut();
        copy(b0, &w_grid[(i + 1) * nw..(i + 2) * nw]);
        copy(bh, &w_half[i * nw..(i + 1) * nw]);
        copy(b1, &w_grid[i * nw..(i + 1) * nw]);
        bwd.step(&mut state);
        copy(&mut xi_u[i * nu..(i + 1) * nu], state.as_slice());
        if i % CHECK_EVERY == 0 {
            cancel.check()?;
            cancel.report(0.3 * (steps - i) as f64 / steps as f64);
        }
    }
    // The stable part forward over [0, T] from its rest state at 0.
    let mut xi_s = vec![0.0; (steps + 1) * ns];
    let mut state = rest_s0.clone();
    xi_s[..ns].copy_from_slice(state.as_slice());
    for i in 0..steps {
        let (b0, bh, b1) = fwd.inputs_mut();
        copy(b0, &w_grid[i * nw..(i + 1) * nw]);
        copy(bh, &w_half[i * nw..(i + 1) * nw]);
        copy(b1, &w_grid[(i + 1) * nw..(i + 2) * nw]);
        fwd.step(&mut state);
        copy(&mut xi_s[(i + 1) * ns..(i + 2) * ns], state.as_slice());
        if i % CHECK_EVERY == 0 {
            cancel.check()?;
            cancel.report(0.3 + 0.3 * (i + 1) as f64 / steps as f64);
        }
    }

    // Ranges of x and u over the reference's span set the scale of the tails.
    // x = V [xi_s; xi_u], one matrix-vector product (V column-major).
    let v_all = sp.v.clone();
    let compose = |s: &[f64], u: &[f64], buf: &mut [f64], x: &mut DVector<f64>| {
        copy(&mut buf[..ns], s);
        copy(&mut buf[ns..], u);
        matvec(v_all.as_slice(), nx, buf, x.as_mut_slice());
    };
    let mut xbuf = vec![0.0; nx];
    let mut x = DVector::zeros(nx);
    let mut u = DVector::zeros(m);
    let mut lo = (vec![f64::INFINITY; nx], vec![f64::INFINITY; m]);
    let mut hi = (vec![f64::NEG_INFINITY; nx], vec![f64::NEG_INFINITY; m]);
    for i in 0..=steps {
        compose(
            &xi_s[i * ns..(i + 1) * ns],
            &xi_u[i * nu..(i + 1) * nu],
            &mut xbuf,
            &mut x,
        );
        inversion.force(&x, &w_grid[i * nw..(i + 1) * nw], &mut u);
        for (j, v) in x.iter().enumerate() {
            lo.0[j] = lo.0[j].min(*v);
            hi.0[j] = hi.0[j].max(*v);
        }
        for (j, v) in u.iter().enumerate() {
            lo.1[j] = lo.1[j].min(*v);
            hi.1[j] = hi.1[j].max(*v);
        }
    }
    let spread = |lo: &[f64], hi: &[f64]| {
        let r = lo.iter().zip(hi).fold(0.0f64, |s, (a, b)| s.max(b - a));
        if r.is_finite() && r > 0.0 {
            r
        } else {
            1.0
        }
    };
    let range_x = spread(&lo.0, &hi.0);
    let range_u = spread(&lo.1, &hi.1);
    let zero_w = vec![0.0; nw];
    let mut dx = DVector::zeros(nx);
    let mut du = DVector::zeros(m);
    let mut tail_du = DVector::zeros(m);
    let mut tail = |dxv: &DVector<f64>, inv: &mut LinearInversion| {
        inv.force(dxv, &zero_w, &mut tail_du);
        (amax(tail_du.as_slice()) / range_u).max(amax(dxv.as_slice()) / range_x)
    };
    let tol = settings.tail_tolerance;
    let max_steps = (settings.max_span / step).ceil() as usize;
    let slowest = |unstable: bool| {
        zeros
            .iter()
            .copied()
            .filter(|z| (z.re > 0.0) == unstable)
            .min_by(|a, b| a.re.abs().total_cmp(&b.re.abs()))
            .unwrap_or_default()
    };

    // Pre-actuation: the unstable part backward with w(0) held; xi_u(-j step) = rest + d_j.
    let preview_steps = settings.preview.map(|p| (p / step + 1e-9).floor() as usize);
    // The deviation from the rest state evolves by the transition matrix alone (RK4's fixed point
    // under a constant input is the exact rest state); the tail is checked every output step.
    let deviation = |a: &[f64], b: &DVector<f64>| -> Vec<f64> {
        a.iter().zip(b.iter()).map(|(a, b)| a - b).collect()
    };
    let mut pre_dev: Vec<f64> = Vec::new();
    let pre = decay(
        &Decay {
            p: bwd.transition().clone_owned(),
            basis: &v_u,
            ratio,
            stop_at: preview_steps,
            max_steps,
            tol,
            rate: slowest(true).re,
            step,
            too_long: NoncausalError::SpanTooLong {
                which: "pre",
                max_span: settings.max_span,
                tolerance: tol,
                slowest: slowest(true),
            },
        },
        &deviation(&xi_u[..nu], &rest_u0),
        &mut pre_dev,
        &mut |d| tail(d, &mut inversion),
        &mut dx,
        cancel,
    )?;
    let (needed_pre, cut) = (pre.steps, pre.cut.then_some(pre.reached));
    let pre_tail = if pre.cut { 0.0 } else { pre.reached };
    let preview_binds = cut.is_some();
    let pre_steps = match preview_steps {
        Some(p) if preview_binds => p.div_ceil(ratio) * ratio,
        _ => needed_pre.div_ceil(ratio) * ratio,
    };
    // Post-actuation: the stable part forward with w(T) held.
    let mut post_dev: Vec<f64> = Vec::new();
    let post = decay(
        &Decay {
            p: fwd.transition().clone_owned(),
            basis: &v_s,
            ratio,
            stop_at: None,
            max_steps,
            tol,
            rate: -slowest(false).re,
            step,
            too_long: NoncausalError::SpanTooLong {
                which: "post",
                max_span: settings.max_span,
                tolerance: tol,
                slowest: slowest(false),
            },
        },
        &deviation(&xi_s[steps * ns..], &rest_s_end),
        &mut post_dev,
        &mut |d| tail(d, &mut inversion),
        &mut dx,
        cancel,
    )?;
    let (post_steps, post_tail) = (post.steps, post.reached);

    // The whole grid: index g = pre_steps + i is t_i = i step on the reference's axis.
    let total = pre_steps + steps + post_steps;
    let w_at = |g: usize| -> &[f64] {
        if g < pre_steps {
            &w0
        } else if g - pre_steps <= steps {
            &w_grid[(g - pre_steps) * nw..(g - pre_steps + 1) * nw]
        } else {
            &w_end
        }
    };
    // [xi_s; xi_u] of the full (unbounded-preview) solution at grid index g, into `buf`.
    let full_into = |g: usize, buf: &mut [f64]| {
        let (bs, bu) = buf.split_at_mut(ns);
        if g < pre_steps {
            copy(bs, rest_s0.as_slice());
            let j = pre_steps - g;
            if j * nu <= pre_dev.len() {
                let dev = &pre_dev[(j - 1) * nu..j * nu];
                for ((x, r), d) in bu.iter_mut().zip(rest_u0.iter()).zip(dev) {
                    *x = *r + *d;
                }
            } else {
                copy(bu, rest_u0.as_slice());
            }
        } else if g - pre_steps <= steps {
            let i = g - pre_steps;
            copy(bs, &xi_s[i * ns..(i + 1) * ns]);
            copy(bu, &xi_u[i * nu..(i + 1) * nu]);
        } else {
            let j = g - pre_steps - steps;
            if j * ns <= post_dev.len() {
                let dev = &post_dev[(j - 1) * ns..j * ns];
                for ((x, r), d) in bs.iter_mut().zip(rest_s_end.iter()).zip(dev) {
                    *x = *r + *d;
                }
            } else {
                copy(bs, rest_s_end.as_slice());
            }
            copy(bu, rest_u_end.as_slice());
        }
    };
    // The truncation of a binding preview: xi_u(t) += P^N (b(t + T_p) - xi_u(t + T_p)).
    let truncation = if preview_binds {
        let np = preview_steps.unwrap_or(0);
        let p = bwd.transition().clone_owned();
        let mut pn = DMatrix::<f64>::identity(nu, nu);
        let mut base = p;
        let mut e = np;
        while e > 0 {
            if e & 1 == 1 {
                pn = &pn * &base;
            }
            base = &base * &base;
            e >>= 1;
        }
        // b = -A_u^{-1} E_u w as one map.
        // A_u is regular: its eigenvalues are the unstable zeros, off the imaginary axis.
        let rest_map = au_lu
            .solve(&(-&sp.e_u))
            .ok_or_else(|| NoncausalError::SplitFailed {
                zeros: zeros.clone(),
            })?;
        Some((np, pn, rest_map))
    } else {
        None
    };

    let records = total / ratio + 1;
    let mut out_t = Vec::with_capacity(records);
    let series = |count: usize| {
        (0..count)
            .map(|_| Vec::with_capacity(records))
            .collect::<Vec<Vec<f64>>>()
    };
    let (mut forces, mut actuated, mut unactuated, mut original) =
        (series(m), series(m), series(k), series(n));
    let mut samples = Vec::with_capacity((total + 1) * m);
    let mut delta_u: Vec<f64> = Vec::new();
    let mut qv = DVector::zeros(n);
    let mut z = DVector::zeros(n);
    let mut x_ahead = vec![0.0; nx];
    let mut xu_ahead = DVector::zeros(nu);
    let mut first_full = DVector::zeros(nx);
    let mut x_full = vec![0.0; nx];
    let mut corr = DVector::zeros(nu);
    let mut wbuf = DVector::zeros(nw);
    for g in 0..=total {
        full_into(g, &mut x_full);
        if let Some((np, pn, rest_map)) = &truncation {
            // x_full = V [xi_s; xi_u] first, then xi_u += the correction.
            matvec(v_all.as_slice(), nx, &x_full, dx.as_mut_slice());
            if g == 0 {
                first_full.copy_from(&dx);
            }
            // Beyond the end the reference is held and the correction vanishes.
            let ahead = g + np;
            if ahead <= total {
                full_into(ahead, &mut x_ahead);
                xu_ahead.copy_from_slice(&x_ahead[ns..]);
                wbuf.copy_from_slice(w_at(ahead));
                xu_ahead.gemv(-1.0, rest_map, &wbuf, 1.0);
                corr.gemv(-1.0, pn, &xu_ahead, 0.0);
                for (x, c) in x_full[ns..].iter_mut().zip(corr.iter()) {
                    *x += *c;
                }
            }
        }
        matvec(v_all.as_slice(), nx, &x_full, x.as_mut_slice());
        let w = w_at(g);
        inversion.force(&x, w, &mut u);
        if !(u.iter().all(|v| v.is_finite()) && x.iter().all(|v| v.is_finite())) {
            return Err(InversionError::Diverged {
                time: g as f64 * step - pre_steps as f64 * step,
            }
            .into());
        }
        for v in u.iter() {
            samples.push(*v);
        }
        if truncation.is_some() {
            // dx = x_truncated - x_full.
            dx.neg_mut();
            dx += &x;
            inversion.force(&dx, &zero_w, &mut du);
            delta_u.extend(du.iter().copied());
        }
        if g % ratio == 0 {
            inversion.coordinates(&x, &w[..m], &mut qv);
            z.gemv(1.0, q, &qv, 0.0);
            out_t.push(g as f64 * step);
            for (s, v) in forces.iter_mut().zip(u.iter()) {
                s.push(*v);
            }
            for (i, s) in actuated.iter_mut().enumerate() {
                s.push(qv[i]);
            }
            for (i, s) in unactuated.iter_mut().enumerate() {
                s.push(qv[m + i]);
            }
            for (i, s) in original.iter_mut().enumerate() {
                s.push(z[i]);
            }
        }
        if g % CHECK_EVERY == 0 {
            cancel.check()?;
            cancel.report(0.6 + 0.4 * g as f64 / total.max(1) as f64);
        }
    }
    let tails = (if preview_binds { 0.0 } else { pre_tail }, post_tail);

    // The plant at rest in the equilibrium of y(0) (the rest state of the zero dynamics at alpha = 1
    // is the plant's static equilibrium).
    let mut x_rest = DVector::zeros(nx);
    compose(
        rest_s0.as_slice(),
        rest_u0.as_slice(),
        &mut xbuf,
        &mut x_rest,
    );
    inversion.coordinates(&x_rest, &w0[..m], &mut qv);
    let mut initial_state = DVector::zeros(n);
    initial_state.gemv(1.0, q, &qv, 0.0);

    let predicted_preview_error = match &truncation {
        Some(_) => Some(predict(
            lin,
            &mut inversion,
            q,
            &first_full,
            &x_rest,
            &w0,
            &delta_u,
            step,
            cancel,
        )?),
        None => None,
    };

    let (stability_limit, integrator_limit) = internal.limits(step, 0.5);
    let pre_actuation = pre_steps as f64 * step;
    Ok(Noncausal {
        feedforward: Feedforward {
            t: out_t,
            forces,
            actuated,
            unactuated,
            original,
            alpha: AlphaChoice {
                alpha: 1.0,
                automatic: false,
                stability_limit,
                integrator_limit,
            },
            poles: zeros.clone(),
            q: partition.q.clone(),
            gamma_a: internal.gamma_a.clone(),
            gamma_u: internal.gamma_u.clone(),
            step,
            output_step: ratio as f64 * step,
            mode: InversionMode::Exact,
            initial_state,
            samples,
            inputs: m,
        },
        pre_actuation,
        post_actuation: post_steps as f64 * step,
        required_pre_actuation: match cut {
            Some(reached) => {
                let rate = slowest(true).re.max(f64::MIN_POSITIVE);
                needed_pre as f64 * step + (reached / tol).ln().max(0.0) / rate
            }
            None => needed_pre as f64 * step,
        },
        preview_binds,
        preview: settings.preview,
        zeros,
        unstable_zeros,
        tails,
        predicted_preview_error,
        tail_tolerance: tol,
        iteration: None,
    })
}

/// The tracking error a binding preview costs, from the linear model: the plant from the difference
/// of its initial state (at rest) and the full solution's state at the first sample, driven by the
/// difference `delta_u` of the inputs (RK4 at `step`, inputs linear between the samples).
#[allow(clippy::too_many_arguments)]
fn predict(
    lin: &LinearPlant,
    inversion: &mut LinearInversion,
    q: &DMatrix<f64>,
    first_full: &DVector<f64>,
    x_rest: &DVector<f64>,
    w0: &[f64],
    delta_u: &[f64],
    step: f64,
    cancel: &Cancel,
) -> Result<Vec<f64>, NoncausalError> {
    let n = lin.mass().nrows();
    let m = lin.input().ncols();
    let k = n - m;
    // Positions and velocities of both states in q, then z = Q q. At rest y' = 0.
    let mut q_full = DVector::zeros(n);
    let mut q_rest = DVector::zeros(n);
    inversion.coordinates(first_full, &w0[..m], &mut q_full);
    inversion.coordinates(x_rest, &w0[..m], &mut q_rest);
    let mut vel = DVector::zeros(2 * k);
    vel.rows_mut(0, k).copy_from(&first_full.rows(k, k));
    let mut qd_full = DVector::zeros(n);
    inversion.coordinates(&vel, &vec![0.0; m], &mut qd_full);
    let mut state = DVector::zeros(2 * n);
    state.rows_mut(0, n).copy_from(&(q * (&q_rest - &q_full)));
    state.rows_mut(n, n).copy_from(&(q * (-qd_full)));
    let lu = lin.mass().clone().lu();
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, n), (n, n)).fill_with_identity();
    let (Some(mk), Some(mc), Some(mb)) = (
        lu.solve(lin.stiffness()),
        lu.solve(lin.damping()),
        lu.solve(lin.input()),
    ) else {
        return Err(InversionError::Model(ModelError::NotPositiveDefinite { name: "mass" }).into());
    };
    a.view_mut((n, 0), (n, n)).copy_from(&-mk);
    a.view_mut((n, n), (n, n)).copy_from(&-mc);
    let mut e = DMatrix::zeros(2 * n, m);
    e.view_mut((n, 0), (n, m)).copy_from(&mb);
    let mut rk = LtiRk4::new(&a, &e, step);
    let c = lin.output_matrix();
    let mut worst = vec![0.0f64; m];
    let observe = |state: &DVector<f64>, worst: &mut Vec<f64>| {
        let y = c * state.rows(0, n);
        for (w, v) in worst.iter_mut().zip(y.iter()) {
            *w = w.max(v.abs());
        }
    };
    observe(&state, &mut worst);
    let count = delta_u.len() / m.max(1);
    for i in 0..count.saturating_sub(1) {
        let (w0, wh, w1) = rk.inputs_mut();
        for r in 0..m {
            let a0 = delta_u[i * m + r];
            let a1 = delta_u[(i + 1) * m + r];
            w0[r] = a0;
            wh[r] = 0.5 * (a0 + a1);
            w1[r] = a1;
        }
        rk.step(&mut state);
        observe(&state, &mut worst);
        cancel.check()?;
    }
    Ok(worst)
}

/// As many outputs in the reference as the plant has inputs (`OutputCount` otherwise).
pub(crate) fn check_output_count(
    reference: &dyn Reference,
    inputs: usize,
) -> Result<(), NoncausalError> {
    if reference.dim() != inputs {
        return Err(InversionError::OutputCount {
            reference: reference.dim(),
            inputs,
        }
        .into());
    }
    Ok(())
}

/// [`NoncausalError::SingularZeroDynamics`] of a rank-deficient `M_ID`.
fn singular_zero_dynamics(rank: MassRank) -> NoncausalError {
    NoncausalError::SingularZeroDynamics {
        rank: rank.rank,
        dofs: rank.dofs,
        smallest: rank.smallest,
        scale: rank.scale,
    }
}

/// A zero on the imaginary axis to round-off (the test of [`hyperbolic_zeros`]).
pub(crate) fn on_axis(z: Complex<f64>) -> bool {
    z.re.abs() <= 1e-8 * (1.0 + z.norm())
}

/// The zeros (eigenvalues of the zero dynamics `a`, [`crate::numeric::eigenvalues`]), the
/// unstable first: `NotHyperbolic` with those on the imaginary axis, `ZerosNotComputed` if the
/// eigenvalue iteration does not converge.
pub(crate) fn hyperbolic_zeros(a: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, NoncausalError> {
    let zeros = zeros_of(a)?;
    let on_axis: Vec<_> = zeros.iter().copied().filter(|z| on_axis(*z)).collect();
    if !on_axis.is_empty() {
        return Err(NoncausalError::NotHyperbolic { zeros: on_axis });
    }
    Ok(zeros)
}

/// Eigenvalues of `a` ([`crate::numeric::eigenvalues`]: balanced, always terminates), the
/// unstable first; `ZerosNotComputed` if they do not converge.
pub(crate) fn zeros_of(a: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, NoncausalError> {
    let mut z = eigenvalues(a.clone()).ok_or(NoncausalError::ZerosNotComputed)?;
    z.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    Ok(z)
}
