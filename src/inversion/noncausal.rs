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
//! first sample. Outside the reference's span the input is `u_rest + F d` with `F = U_x V_s` or
//! `U_x V_u`, the input a deviation `d` of a part commands.
//!
//! The span takes two passes, on the kernels of `numeric::series`: the reference sampled
//! at every half step with the stable part forward, then the unstable part backward a chunk at a
//! time, with `x`, `u` and their ranges formed from the chunk; each tail takes one.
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
use crate::numeric::series::{self, Entries, EntriesMut};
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

/// Steps per call of a series kernel ([`series`]): a [`Cancel::check`] between calls.
const CHUNK: usize = 4096;

/// `f(start, len)` over `0..count` in chunks of [`CHUNK`], each followed by a cancel check and a
/// progress report between `span.0` and `span.1`.
fn in_chunks(
    count: usize,
    cancel: &Cancel,
    span: (f64, f64),
    mut f: impl FnMut(usize, usize),
) -> Result<(), Stopped> {
    let mut start = 0;
    while start < count {
        let len = CHUNK.min(count - start);
        f(start, len);
        start += len;
        cancel.check()?;
        cancel.report(span.0 + (span.1 - span.0) * start as f64 / count as f64);
    }
    Ok(())
}

/// `dst = src`.
#[inline(always)]
fn copy(dst: &mut [f64], src: &[f64]) {
    dst.copy_from_slice(src);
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

/// One tail: a part's deviation `d` from its rest state outside the reference's span, and the
/// input it commands.
struct Decay<'a> {
    /// `P`, the RK4 transition of the part (forward, or backward for the unstable part).
    p: DMatrix<f64>,
    /// The part's basis `V_s` or `V_u` in `x`.
    basis: &'a DMatrix<f64>,
    /// `F_s` or `F_u`: the input is `rest_input + F d`.
    input: &'a DMatrix<f64>,
    /// The input at the rest state.
    rest_input: &'a [f64],
    /// Keep every `d_j` (the truncation of a preview looks them up).
    keep: bool,
    /// Entries of `m` values to reserve in `inputs` beyond the tail's own (what follows it there).
    reserve: usize,
    /// Output step in steps: the tail is measured every `ratio` steps.
    ratio: usize,
    /// `d_j` is kept for the returned series where `(j + phase) % ratio == 0`.
    phase: usize,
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

/// How a tail ended: after `steps` steps with the tail `reached`, cut by the preview or not, with
/// what it computed.
struct TailEnd {
    steps: usize,
    reached: f64,
    cut: bool,
    /// `d_j` at the output steps, `j = first, first + ratio, ...` ([`TailEnd::at_output`]).
    outputs: Vec<f64>,
    /// The first `j` of `outputs`.
    first: usize,
    /// Every `d_j`, `j = 1..=steps`, when kept.
    all: Vec<f64>,
}

impl TailEnd {
    /// `d_j` at an output step within the part computed.
    fn at_output(&self, j: usize, ratio: usize, len: usize) -> Option<&[f64]> {
        let k = (j.checked_sub(self.first)?) / ratio;
        (j <= self.steps).then(|| &self.outputs[k * len..(k + 1) * len])
    }

    /// `d_j`, `j >= 1`, within the part computed (kept only).
    fn at(&self, j: usize, len: usize) -> Option<&[f64]> {
        (j <= self.steps && j * len <= self.all.len()).then(|| &self.all[(j - 1) * len..j * len])
    }
}

/// `d_{j+1} = P d_j` from `d0`, one output step (`ratio` steps) per kernel call, with the input
/// `u_j = rest_input + F d_j` (`j = 1..=steps`, `m` values each) appended to `inputs`, until
/// `tail(basis d_j)` (measured every output step) is at most the tolerance, or the preview cuts.
fn decay(
    s: &Decay,
    d0: &[f64],
    inputs: &mut Vec<f64>,
    tail: &mut dyn FnMut(&[f64]) -> f64,
    dx: &mut [f64],
    cancel: &Cancel,
) -> Result<TailEnd, NoncausalError> {
    let len = d0.len();
    let (nx, m) = (dx.len(), s.rest_input.len());
    let first = (s.ratio - s.phase % s.ratio) % s.ratio;
    let mut end = TailEnd {
        steps: 0,
        reached: 0.0,
        cut: false,
        outputs: Vec::new(),
        first,
        all: Vec::new(),
    };
    let mut d = d0.to_vec();
    let mut chunk = vec![0.0; s.ratio * len];
    let mut j = 0;
    loop {
        if first == 0 {
            end.outputs.extend_from_slice(&d);
        }
        matvec(s.basis.as_slice(), nx, &d, dx);
        let reached = tail(dx);
        if j == 0 {
            let limit = s.stop_at.map_or(s.max_steps, |p| p.min(s.max_steps));
            let capacity = estimated_steps(reached, s.tol, s.rate, s.step, limit, s.ratio);
            inputs.reserve((capacity + s.reserve) * m);
            if s.keep {
                end.all.reserve(capacity * len);
            }
        }
        let cut = s.stop_at.is_some_and(|p| j >= p);
        if reached <= s.tol || cut {
            // A binding preview: the truncation sets the rest.
            end.steps = j;
            end.reached = reached;
            end.cut = cut && reached > s.tol;
            return Ok(end);
        }
        if j >= s.max_steps {
            return Err(s.too_long.clone());
        }
        let out = EntriesMut::new(&mut chunk, len, s.ratio).map(|o| ([] as [&[f64]; 0], o));
        series::recurrence(&s.p, &mut d, out);
        let at = inputs.len();
        inputs.resize(at + s.ratio * m, 0.0);
        let out = EntriesMut::new(&mut inputs[at..], m, s.ratio);
        let chunk_d = Entries::new(&chunk, len, s.ratio);
        series::map(
            s.input,
            Some(s.rest_input),
            chunk_d.zip(out).map(|(d, o)| ([d], o)),
        );
        if first > 0 {
            end.outputs
                .extend_from_slice(&chunk[(first - 1) * len..first * len]);
        }
        if s.keep {
            end.all.extend_from_slice(&chunk);
        }
        j += s.ratio;
        if (j / s.ratio).is_multiple_of(16) {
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
    // The RK4 steps of both parts (the unstable part's is that of
    // `d xi_u / d tau = -A_u xi_u - E_u w(T - tau)`), the parts' bases in `x = V [xi_s; xi_u]`,
    // Eq. 116 as `u = U [x; w] = U_x x + U_w w`, and `F = U_x V`, the input a deviation of a part
    // commands.
    let nw = 3 * m;
    let fwd = LtiRk4::new(&sp.a_s, &sp.e_s, step);
    let bwd = LtiRk4::new(&(-&sp.a_u), &(-&sp.e_u), step);
    let v_s = sp.v.columns(0, ns).clone_owned();
    let v_u = sp.v.columns(ns, nu).clone_owned();
    let u_map = inversion.u_map().clone();
    let u_x = u_map.columns(0, nx).clone_owned();
    let f_s = &u_x * &v_s;
    let f_u = &u_x * &v_u;

    // Pass 1, forward over the reference's span, a chunk of steps at a time: the reference at
    // every half step (entry 2i of `w_fine` is t_i = i step, 2i + 1 the half step after it, so
    // that the three samples of a forward RK4 step are one piece), and the stable part forward
    // from its rest state at 0.
    let ratio = ((settings.output_step / step).round() as usize).max(1);
    let steps = (reference.end_time() / step - 1e-9).ceil().max(1.0) as usize;
    let mut kin = vec![Kinematics::default(); m];
    let mut w_fine = vec![0.0; (2 * steps + 1) * nw];
    pack(reference, 0.0, &mut kin, &mut w_fine[..nw]);
    let w0 = w_fine[..nw].to_vec();
    let rest_s0 = rest(&as_lu, &sp.e_s, &w0);
    let rest_u0 = rest(&au_lu, &sp.e_u, &w0);
    let mut xi_s = vec![0.0; (steps + 1) * ns];
    copy(&mut xi_s[..ns], rest_s0.as_slice());
    let mut state = rest_s0.as_slice().to_vec();
    in_chunks(steps, cancel, (0.0, 0.4), |start, len| {
        let fine = &mut w_fine[(2 * start + 1) * nw..(2 * (start + len) + 1) * nw];
        for (s, pair) in fine.chunks_exact_mut(2 * nw).enumerate() {
            let i = start + s;
            let t = i as f64 * step;
            let (half, next) = pair.split_at_mut(nw);
            pack(reference, t + 0.5 * step, &mut kin, half);
            pack(reference, (i + 1) as f64 * step, &mut kin, next);
        }
        let pieces = Entries::strided(&w_fine[2 * start * nw..], 3 * nw, 2 * nw, len);
        let out = EntriesMut::new(&mut xi_s[(start + 1) * ns..], ns, len);
        let fwd_steps = pieces.zip(out).map(|(w, o)| ([w], o));
        series::recurrence(fwd.coefficients(), &mut state, fwd_steps);
    })?;
    let wf = w_fine.as_slice();
    // `len` grid samples (two half steps apart) from half step `at`.
    let samples_at = |at: usize, len: usize| Entries::strided(&wf[at * nw..], nw, 2 * nw, len);
    let w_i = |i: usize| &wf[2 * i * nw..(2 * i + 1) * nw];
    let w_end = w_i(steps).to_vec();
    let rest_s_end = rest(&as_lu, &sp.e_s, &w_end);
    let rest_u_end = rest(&au_lu, &sp.e_u, &w_end);

    // Pass 2, backward over the span: the unstable part backward from its rest state at T (its
    // step samples t_{i+1}, t_i + step / 2, t_i), then x = V [xi_s; xi_u] and u = U [x; w]
    // (Eq. 116) at those points, the ranges of x and of u (the scale of the tails), u, and x at
    // the output steps (and with a preview, xi_u for the truncation).
    let keep = settings.preview.is_some();
    let mut xi_u = vec![0.0; if keep { (steps + 1) * nu } else { 0 }];
    let mut u_span = vec![0.0; (steps + 1) * m];
    let mut x_span = vec![0.0; (steps / ratio + 1) * nx];
    let mut y_span = vec![0.0; (steps / ratio + 1) * m];
    let mut block = vec![0.0; CHUNK * nx];
    let mut lo = vec![f64::INFINITY; nx + m];
    let mut hi = vec![f64::NEG_INFINITY; nx + m];
    // The extremes of `len` values `width` apart (a NaN is not a bound, as in `f64::min`).
    let extremes = |data: &[f64], width: usize, len: usize, l: &mut f64, h: &mut f64| {
        for &v in data.iter().step_by(width).take(len) {
            if v < *l {
                *l = v;
            }
            if v > *h {
                *h = v;
            }
        }
    };
    // The grid points `first..first + len`, their xi_u in `xu`.
    let mut finish = |first: usize, len: usize, xu: &[f64]| {
        let xs = Entries::new(&xi_s[first * ns..], ns, len);
        let us = Entries::new(xu, nu, len);
        let out = EntriesMut::new(&mut block, nx, len);
        series::map(
            &sp.v,
            None,
            xs.zip(us).zip(out).map(|((a, b), o)| ([a, b], o)),
        );
        let xs = Entries::new(&block, nx, len);
        let ws = samples_at(2 * first, len);
        let out = EntriesMut::new(&mut u_span[first * m..], m, len);
        series::map(
            &u_map,
            None,
            xs.zip(ws).zip(out).map(|((a, b), o)| ([a, b], o)),
        );
        let (lx, lu) = lo.split_at_mut(nx);
        let (hx, hu) = hi.split_at_mut(nx);
        for (c, (l, h)) in lx.iter_mut().zip(hx.iter_mut()).enumerate() {
            extremes(&block[c..], nx, len, l, h);
        }
        for (c, (l, h)) in lu.iter_mut().zip(hu.iter_mut()).enumerate() {
            extremes(&u_span[first * m + c..], m, len, l, h);
        }
        for i in (first.div_ceil(ratio) * ratio..first + len).step_by(ratio) {
            let (j, o) = (i - first, i / ratio);
            copy(
                &mut x_span[o * nx..(o + 1) * nx],
                &block[j * nx..(j + 1) * nx],
            );
            copy(&mut y_span[o * m..(o + 1) * m], &w_i(i)[..m]);
        }
        if keep {
            copy(&mut xi_u[first * nu..(first + len) * nu], &xu[..len * nu]);
        }
    };
    finish(steps, 1, rest_u_end.as_slice());
    let mut state = rest_u_end.as_slice().to_vec();
    let mut xu_chunk = vec![0.0; CHUNK * nu];
    in_chunks(steps, cancel, (0.4, 0.6), |start, len| {
        // Steps start..start + len from the end: from t_{i+1} to t_i for i in first..first + len.
        let first = steps - start - len;
        let w1 = samples_at(2 * first + 2, len).rev();
        let wh = samples_at(2 * first + 1, len).rev();
        let w0 = samples_at(2 * first, len).rev();
        let out = EntriesMut::new(&mut xu_chunk, nu, len).rev();
        let bwd_steps = w1.zip(wh).zip(w0).zip(out);
        series::recurrence(
            bwd.coefficients(),
            &mut state,
            bwd_steps.map(|(((a, b), c), o)| ([a, b, c], o)),
        );
        finish(first, len, &xu_chunk);
    })?;
    let xi_u0 = state;
    let spread = |lo: &[f64], hi: &[f64]| {
        let r = lo.iter().zip(hi).fold(0.0f64, |s, (a, b)| s.max(b - a));
        if r.is_finite() && r > 0.0 {
            r
        } else {
            1.0
        }
    };
    let range_x = spread(&lo[..nx], &hi[..nx]);
    let range_u = spread(&lo[nx..], &hi[nx..]);
    let zero_w = vec![0.0; nw];
    let mut dx = vec![0.0; nx];
    let mut tail_du = vec![0.0; m];
    let mut operand = vec![0.0; nx + nw];
    let mut tail = |dxv: &[f64]| {
        copy(&mut operand[..nx], dxv);
        copy(&mut operand[nx..], &zero_w);
        matvec(u_map.as_slice(), m, &operand, &mut tail_du);
        (amax(&tail_du) / range_u).max(amax(dxv) / range_x)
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
    // `A [a; b]` once (column-major `A`, the operand in two pieces).
    let apply = |a: &DMatrix<f64>, p: &[f64], q: &[f64]| -> Vec<f64> {
        let mut out = vec![0.0; a.nrows()];
        series::map(a, None, std::iter::once(([p, q], &mut out[..])));
        out
    };
    // The plant at rest in the equilibrium of y(0) and of y(T), and its input there.
    let x_rest = DVector::from_vec(apply(&sp.v, rest_s0.as_slice(), rest_u0.as_slice()));
    let u_rest0 = apply(&u_map, x_rest.as_slice(), &w0);
    let x_rest_end = apply(&sp.v, rest_s_end.as_slice(), rest_u_end.as_slice());
    let u_rest_end = apply(&u_map, &x_rest_end, &w_end);

    // The input at every step of the whole grid (index g = pre_steps + i is t_i = i step on the
    // reference's axis) goes to `samples`: the pre-actuation's as its tail computes it (backward
    // in time, reversed below), the span's, the post-actuation's. Without a preview the reference's
    // samples are no longer needed: their buffer, already in memory, takes the input.
    let (mut samples, w_fine) = if keep {
        (Vec::new(), w_fine)
    } else {
        let mut reuse = w_fine;
        reuse.clear();
        (reuse, Vec::new())
    };
    let wf = w_fine.as_slice();
    let w_i = |i: usize| &wf[2 * i * nw..(2 * i + 1) * nw];
    let samples_at = |at: usize, len: usize| Entries::strided(&wf[at * nw..], nw, 2 * nw, len);

    // Pre-actuation: the unstable part backward with w(0) held; xi_u(-j step) = rest + d_j.
    let preview_steps = settings.preview.map(|p| (p / step + 1e-9).floor() as usize);
    // The deviation from the rest state evolves by the transition matrix alone (RK4's fixed point
    // under a constant input is the exact rest state); the tail is checked every output step.
    let deviation = |a: &[f64], b: &DVector<f64>| -> Vec<f64> {
        a.iter().zip(b.iter()).map(|(a, b)| a - b).collect()
    };
    let post_d0 = deviation(&xi_s[steps * ns..], &rest_s_end);
    matvec(v_s.as_slice(), nx, &post_d0, &mut dx);
    let post_estimate = estimated_steps(tail(&dx), tol, -slowest(false).re, step, max_steps, ratio);
    let pre = decay(
        &Decay {
            p: bwd.transition().clone_owned(),
            basis: &v_u,
            input: &f_u,
            rest_input: &u_rest0,
            keep,
            // The span and the post-actuation follow (at the decay rate of the slowest stable zero).
            reserve: steps + 1 + post_estimate,
            ratio,
            phase: 0,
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
        &deviation(&xi_u0, &rest_u0),
        &mut samples,
        &mut tail,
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
    // The pre-actuation's inputs in time order, at rest before the part computed.
    let pre_len = pre.steps.min(pre_steps);
    samples.truncate(pre_len * m);
    samples.reverse();
    if m > 1 {
        for u in samples.chunks_exact_mut(m) {
            u.reverse();
        }
    }
    if pre_len < pre_steps {
        let at_rest: Vec<f64> = (pre_len..pre_steps)
            .flat_map(|_| u_rest0.iter().copied())
            .collect();
        samples.splice(0..0, at_rest);
    }
    samples.extend_from_slice(&u_span);
    // Post-actuation: the stable part forward with w(T) held, its inputs after the span's.
    let post = decay(
        &Decay {
            p: fwd.transition().clone_owned(),
            basis: &v_s,
            input: &f_s,
            rest_input: &u_rest_end,
            keep: false,
            reserve: 0,
            ratio,
            phase: steps % ratio,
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
        &post_d0,
        &mut samples,
        &mut tail,
        &mut dx,
        cancel,
    )?;
    let (post_steps, post_tail) = (post.steps, post.reached);
    let total = pre_steps + steps + post_steps;
    debug_assert_eq!(samples.len(), (total + 1) * m);

    cancel.check()?;

    // The grid's reference (kept with a preview; held outside the span) and the full
    // (unbounded-preview) solution's xi_u at any grid index, with a preview.
    let w_at = |g: usize| -> &[f64] {
        if g < pre_steps {
            &w0
        } else if g - pre_steps <= steps {
            w_i(g - pre_steps)
        } else {
            &w_end
        }
    };
    let y_at = |g: usize| -> &[f64] {
        if g < pre_steps {
            &w0[..m]
        } else if g - pre_steps <= steps {
            let o = (g - pre_steps) / ratio;
            &y_span[o * m..(o + 1) * m]
        } else {
            &w_end[..m]
        }
    };
    let xu_full = |g: usize, bu: &mut [f64]| {
        if g < pre_steps {
            match pre.at(pre_steps - g, nu) {
                Some(dev) => {
                    for ((x, r), d) in bu.iter_mut().zip(rest_u0.iter()).zip(dev) {
                        *x = *r + *d;
                    }
                }
                None => copy(bu, rest_u0.as_slice()),
            }
        } else if g - pre_steps <= steps {
            let i = g - pre_steps;
            copy(bu, &xi_u[i * nu..(i + 1) * nu]);
        } else {
            copy(bu, rest_u_end.as_slice());
        }
    };
    // [xi_s; xi_u] of the full solution at an output step outside the span, into `buf`.
    let tails_into = |g: usize, buf: &mut [f64]| {
        let (bs, bu) = buf.split_at_mut(ns);
        let add = |x: &mut [f64], r: &DVector<f64>, d: Option<&[f64]>| match d {
            Some(d) => {
                for ((x, r), d) in x.iter_mut().zip(r.iter()).zip(d) {
                    *x = *r + *d;
                }
            }
            None => copy(x, r.as_slice()),
        };
        if g < pre_steps {
            copy(bs, rest_s0.as_slice());
            add(bu, &rest_u0, pre.at_output(pre_steps - g, ratio, nu));
        } else {
            let j = g - pre_steps - steps;
            add(bs, &rest_s_end, post.at_output(j, ratio, ns));
            copy(bu, rest_u_end.as_slice());
        }
    };

    // The truncation of a binding preview: xi_u(t) += c(t) = -P^N (xi_u(t + T_p) - b(t + T_p)),
    // b = -A_u^{-1} E_u w the rest state, i.e. c = C_x xi_u(t + T_p) + C_w w(t + T_p); the input by
    // F_u c (beyond the end the reference is held and the correction vanishes).
    let records = total / ratio + 1;
    let mut delta_u: Vec<f64> = Vec::new();
    let mut correction = None;
    if preview_binds {
        let np = preview_steps.unwrap_or(0);
        let mut pn = DMatrix::<f64>::identity(nu, nu);
        let mut base = bwd.transition().clone_owned();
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
        let mut c_map = DMatrix::zeros(nu, nu + nw);
        c_map.columns_mut(0, nu).copy_from(&(-&pn));
        c_map.columns_mut(nu, nw).copy_from(&(&pn * &rest_map));
        let du_map = &f_u * &c_map;
        let du_x = du_map.columns(0, nu).clone_owned();
        delta_u = vec![0.0; (total + 1) * m];
        // g + np below pre_steps: xi_u = rest + d_j and w = w(0); in the span: xi_u and w there;
        // beyond it, the rest state of y(T).
        let du_pre = apply(&du_map, rest_u0.as_slice(), &w0);
        let du_post = apply(&du_map, rest_u_end.as_slice(), &w_end);
        let corrected = (total + 1).saturating_sub(np);
        let in_pre = pre_steps.saturating_sub(np).min(corrected);
        let in_span = (pre_steps + steps + 1).saturating_sub(np).min(corrected);
        // Below `computed` the tail of g + np was neglected (at rest).
        let computed = pre_steps
            .saturating_sub(np)
            .saturating_sub(pre.all.len() / nu.max(1))
            .min(in_pre);
        for du in delta_u[..computed * m].chunks_exact_mut(m) {
            copy(du, &du_pre);
        }
        in_chunks(in_pre - computed, cancel, (0.8, 0.85), |start, len| {
            // g = computed + start + s: j = pre_steps - g - np, d_j at (j - 1) nu.
            let top = pre_steps - np - computed - start;
            let d = Entries::new(&pre.all[(top - len) * nu..], nu, len).rev();
            let out = EntriesMut::new(&mut delta_u[(computed + start) * m..], m, len);
            series::map(&du_x, Some(&du_pre), d.zip(out).map(|(d, o)| ([d], o)));
        })?;
        in_chunks(in_span - in_pre, cancel, (0.85, 0.9), |start, len| {
            // g = in_pre + start + s: i = g + np - pre_steps on the reference's grid.
            let i = in_pre + start + np - pre_steps;
            let xu = Entries::new(&xi_u[i * nu..], nu, len);
            let w = samples_at(2 * i, len);
            let out = EntriesMut::new(&mut delta_u[(in_pre + start) * m..], m, len);
            series::map(
                &du_map,
                None,
                xu.zip(w).zip(out).map(|((a, b), o)| ([a, b], o)),
            );
        })?;
        for du in delta_u[in_span * m..corrected * m].chunks_exact_mut(m) {
            copy(du, &du_post);
        }
        for (s, d) in samples.iter_mut().zip(&delta_u) {
            *s += *d;
        }
        correction = Some((np, c_map));
    }
    cancel.check()?;

    // The returned series, every output step.
    let mut out_t = Vec::with_capacity(records);
    let series_of = |count: usize| {
        (0..count)
            .map(|_| Vec::with_capacity(records))
            .collect::<Vec<Vec<f64>>>()
    };
    let (mut forces, mut actuated, mut unactuated, mut original) =
        (series_of(m), series_of(m), series_of(k), series_of(n));
    let mut qv = DVector::zeros(n);
    let mut z = DVector::zeros(n);
    let mut xo = DVector::zeros(nx);
    let mut xbuf = vec![0.0; nx];
    let mut ahead = vec![0.0; nu];
    let mut first_full = DVector::zeros(nx);
    // The first grid index where the input or x is not finite.
    let mut diverged = samples
        .chunks_exact(m)
        .position(|u| !u.iter().all(|v| v.is_finite()));
    for o in 0..records {
        let g = o * ratio;
        let in_span = g >= pre_steps && g - pre_steps <= steps;
        match &correction {
            None if in_span => {
                let i = (g - pre_steps) / ratio;
                copy(xo.as_mut_slice(), &x_span[i * nx..(i + 1) * nx]);
            }
            None => {
                tails_into(g, &mut xbuf);
                matvec(sp.v.as_slice(), nx, &xbuf, xo.as_mut_slice());
            }
            Some((np, c_map)) => {
                if in_span {
                    let i = g - pre_steps;
                    copy(&mut xbuf[..ns], &xi_s[i * ns..(i + 1) * ns]);
                    copy(&mut xbuf[ns..], &xi_u[i * nu..(i + 1) * nu]);
                } else {
                    tails_into(g, &mut xbuf);
                }
                if g == 0 {
                    matvec(sp.v.as_slice(), nx, &xbuf, first_full.as_mut_slice());
                }
                if g + np <= total {
                    xu_full(g + np, &mut ahead);
                    let c = apply(c_map, &ahead, w_at(g + np));
                    for (x, c) in xbuf[ns..].iter_mut().zip(&c) {
                        *x += *c;
                    }
                }
                matvec(sp.v.as_slice(), nx, &xbuf, xo.as_mut_slice());
            }
        }
        if diverged.is_none_or(|d| d > g) && !xo.iter().all(|v| v.is_finite()) {
            diverged = Some(g);
        }
        inversion.coordinates(&xo, y_at(g), &mut qv);
        z.gemv(1.0, q, &qv, 0.0);
        out_t.push(g as f64 * step);
        for (s, v) in forces.iter_mut().zip(&samples[g * m..(g + 1) * m]) {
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
    if let Some(g) = diverged {
        return Err(InversionError::Diverged {
            time: g as f64 * step - pre_steps as f64 * step,
        }
        .into());
    }
    let tails = (if preview_binds { 0.0 } else { pre_tail }, post_tail);

    // The plant at rest in the equilibrium of y(0) (the rest state of the zero dynamics at alpha = 1
    // is the plant's static equilibrium).
    inversion.coordinates(&x_rest, &w0[..m], &mut qv);
    let mut initial_state = DVector::zeros(n);
    initial_state.gemv(1.0, q, &qv, 0.0);

    let predicted_preview_error = if preview_binds {
        Some(predict(
            lin,
            &mut inversion,
            q,
            &first_full,
            &x_rest,
            &w0,
            &delta_u,
            step,
            cancel,
        )?)
    } else {
        None
    };
    cancel.report(1.0);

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
    // RK4 of the plant with the inputs linear between the samples: with w½ = (w0 + w1) / 2 the
    // step is [P, G0 + G1 / 2, G1 / 2 + G2] [x; u_i; u_{i+1}], the two samples one piece.
    let rk = LtiRk4::new(&a, &e, step);
    let mut linear = DMatrix::zeros(2 * n, 2 * n + 2 * m);
    linear.columns_mut(0, 2 * n).copy_from(&rk.transition());
    linear
        .columns_mut(2 * n, m)
        .copy_from(&(rk.input_gain(0) + rk.input_gain(1) * 0.5));
    linear
        .columns_mut(2 * n + m, m)
        .copy_from(&(rk.input_gain(1) * 0.5 + rk.input_gain(2)));
    // y = [C, 0] x.
    let ny = lin.output_matrix().nrows();
    let mut c = DMatrix::zeros(ny, 2 * n);
    c.columns_mut(0, n).copy_from(lin.output_matrix());
    let mut worst = vec![0.0f64; ny];
    let mut y = vec![0.0; CHUNK * ny];
    let mut observe = |states: &[f64], len: usize, y: &mut [f64]| {
        let out = EntriesMut::new(y, ny, len);
        series::map(
            &c,
            None,
            Entries::new(states, 2 * n, len)
                .zip(out)
                .map(|(x, o)| ([x], o)),
        );
        for (r, w) in worst.iter_mut().enumerate() {
            for &v in y[r..].iter().step_by(ny).take(len) {
                *w = w.max(v.abs());
            }
        }
    };
    let mut x = state.as_slice().to_vec();
    observe(&x, 1, &mut y);
    let count = (delta_u.len() / m.max(1)).saturating_sub(1);
    let mut states = vec![0.0; CHUNK * 2 * n];
    in_chunks(count, cancel, (0.9, 1.0), |start, len| {
        let inputs = Entries::strided(&delta_u[start * m..], 2 * m, m, len);
        let out = EntriesMut::new(&mut states, 2 * n, len);
        let steps = inputs.zip(out).map(|(u, o)| ([u], o));
        series::recurrence(&linear, &mut x, steps);
        observe(&states, len, &mut y);
    })?;
    Ok(worst)
}

#[cfg(test)]
#[path = "noncausal_tests.rs"]
mod tests;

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
