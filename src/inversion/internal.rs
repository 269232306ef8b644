//! The internal dynamics of the linearly combined, redefined output (thesis Eqs. 108-112, 124,
//! 129, 137), linearised about the equilibrium for its poles and for the choice of `alpha`.
//!
//! With `G = Gamma_A^{-1} alpha Gamma_U` and `q_A = Gamma_A^{-1} y - G q_U` (Eq. 109 with the
//! redefined output, Eq. 111), the unactuated rows `M_UA q_A'' + M_UU q_U'' + b_U = 0` become
//!
//! ```text
//! M_ID q_U'' + C_ID q_U' + K_ID q_U = -K_UA Gamma_A^{-1} y - C_UA Gamma_A^{-1} y' - M_UA Gamma_A^{-1} y''
//! M_ID = M_UU - M_UA G,   C_ID = C_UU - C_UA G,   K_ID = K_UU - K_UA G
//! ```
//!
//! (Eq. 124; with the blocks of the plant linearised about `z = 0` for nonlinear plants, Eqs. 129
//! and 137, which this general form reproduces without the sign slips of ERRATA 7).

use std::cell::RefCell;
use std::collections::HashMap;

use nalgebra::{Complex, DMatrix};

use super::InversionError;
use crate::cancel::{Cancel, Stopped};
use crate::numeric::rk4_amplification;

/// The linearised partitioned plant and its linearly combined output (Eq. 108).
#[derive(Debug, Clone)]
pub(crate) struct InternalDynamics {
    m: usize,
    mass: DMatrix<f64>,
    damping: DMatrix<f64>,
    stiffness: DMatrix<f64>,
    /// `Gamma_A` (`m x m`).
    pub(crate) gamma_a: DMatrix<f64>,
    /// `Gamma_U` (`m x (n - m)`).
    pub(crate) gamma_u: DMatrix<f64>,
    gamma_a_inv: DMatrix<f64>,
}

/// The matrices of the linear internal dynamics at one `alpha`, solved for `q_U''`:
/// `q_U'' = a_q q_U + a_v q_U' + e_p y + e_v y' + e_a y''`.
#[derive(Debug, Clone)]
pub(crate) struct IdMatrices {
    /// `-M_ID^{-1} K_ID`.
    pub(crate) a_q: DMatrix<f64>,
    /// `-M_ID^{-1} C_ID`.
    pub(crate) a_v: DMatrix<f64>,
    /// `-M_ID^{-1} K_UA Gamma_A^{-1}`.
    pub(crate) e_p: DMatrix<f64>,
    /// `-M_ID^{-1} C_UA Gamma_A^{-1}`.
    pub(crate) e_v: DMatrix<f64>,
    /// `-M_ID^{-1} M_UA Gamma_A^{-1}`.
    pub(crate) e_a: DMatrix<f64>,
}

/// Singular values of `M_ID` at most this fraction of the scale of its terms count as zero
/// ([`InternalDynamics::mass_rank`]; the same bound as the reciprocal condition of `Gamma_A`).
pub(crate) const MASS_RANK_TOLERANCE: f64 = 1e-10;

/// The numerical rank of `M_ID` ([`InternalDynamics::mass_rank`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MassRank {
    /// Singular values above the tolerance.
    pub(crate) rank: usize,
    /// `n - m`, the size of `M_ID`.
    pub(crate) dofs: usize,
    /// The smallest singular value.
    pub(crate) smallest: f64,
    /// The larger spectral norm of `M_UU` and `M_UA G`.
    pub(crate) scale: f64,
}

/// How `alpha` was chosen, and the limits found.
#[derive(Debug, Clone, PartialEq)]
pub struct AlphaChoice {
    /// The alpha used.
    pub alpha: f64,
    /// Whether it was chosen automatically.
    pub automatic: bool,
    /// The largest alpha in `[0, 1]` below which the internal dynamics is stable (`None`: stable up to 1).
    pub stability_limit: Option<f64>,
    /// The largest alpha below which, in addition, RK4 at `step` integrates it without growth.
    pub integrator_limit: Option<f64>,
}

impl InternalDynamics {
    /// From the linearised partitioned plant (`mass`, `damping`, `stiffness` in `q` coordinates,
    /// `n x n`) and the output Jacobian `h` at the equilibrium in `q` coordinates (`m x n`).
    pub(crate) fn new(
        mass: DMatrix<f64>,
        damping: DMatrix<f64>,
        stiffness: DMatrix<f64>,
        h: &DMatrix<f64>,
    ) -> Result<Self, InversionError> {
        let (m, n) = h.shape();
        let gamma_a = h.view((0, 0), (m, m)).clone_owned();
        let gamma_u = h.view((0, m), (m, n - m)).clone_owned();
        let svd = gamma_a.clone().svd(false, false);
        let smax = svd.singular_values.max();
        let smin = svd.singular_values.min();
        let rcond = if smax > 0.0 { smin / smax } else { 0.0 };
        if rcond.is_nan() || rcond <= 1e-10 {
            return Err(InversionError::GammaANotInvertible { rcond });
        }
        let gamma_a_inv = gamma_a
            .clone()
            .try_inverse()
            .ok_or(InversionError::GammaANotInvertible { rcond })?;
        Ok(InternalDynamics {
            m,
            mass,
            damping,
            stiffness,
            gamma_a,
            gamma_u,
            gamma_a_inv,
        })
    }

    /// `Gamma_A^{-1}`.
    pub(crate) fn gamma_a_inv(&self) -> &DMatrix<f64> {
        &self.gamma_a_inv
    }

    /// `G = Gamma_A^{-1} alpha Gamma_U`.
    pub(crate) fn g(&self, alpha: f64) -> DMatrix<f64> {
        &self.gamma_a_inv * &self.gamma_u * alpha
    }

    /// `X_UU - X_UA G` and `X_UA` of one of the plant's matrices `x` (Eq. 124).
    fn block(&self, x: &DMatrix<f64>, g: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
        let m = self.m;
        let k = x.nrows() - m;
        let ua = x.view((m, 0), (k, m)).clone_owned();
        let uu = x.view((m, m), (k, k)).clone_owned();
        (uu - &ua * g, ua)
    }

    /// The numerical rank of `M_ID = M_UU - M_UA G` at `alpha` (Eq. 124): its singular values
    /// above [`MASS_RANK_TOLERANCE`] times the larger of its two terms' spectral norms, so that a
    /// difference that cancels to round-off counts as zero (the crane's `m h^2 (1 - alpha)` at
    /// `alpha = 1`, Eq. 130, is exactly zero or a few ulps depending on `h`).
    pub(crate) fn mass_rank(&self, alpha: f64) -> MassRank {
        let g = self.g(alpha);
        let (m_id, m_ua) = self.block(&self.mass, &g);
        let dofs = m_id.nrows();
        if dofs == 0 {
            return MassRank {
                rank: 0,
                dofs,
                smallest: 0.0,
                scale: 0.0,
            };
        }
        let norm = |a: DMatrix<f64>| a.svd(false, false).singular_values.max();
        let uu = self.mass.view((self.m, self.m), (dofs, dofs)).clone_owned();
        let scale = norm(uu).max(norm(&m_ua * &g));
        let singular = m_id.svd(false, false).singular_values;
        let smallest = singular.min();
        let rank = singular
            .iter()
            .filter(|s| **s > MASS_RANK_TOLERANCE * scale)
            .count();
        MassRank {
            rank,
            dofs,
            smallest,
            scale,
        }
    }

    /// The linear internal dynamics at `alpha`; `None` if `M_ID` is singular.
    pub(crate) fn matrices(&self, alpha: f64) -> Option<IdMatrices> {
        let g = self.g(alpha);
        let (m_id, m_ua) = self.block(&self.mass, &g);
        let (c_id, c_ua) = self.block(&self.damping, &g);
        let (k_id, k_ua) = self.block(&self.stiffness, &g);
        let lu = m_id.lu();
        if !lu.is_invertible() {
            return None;
        }
        let solve = |b: DMatrix<f64>| lu.solve(&(-b)).filter(|x| x.iter().all(|v| v.is_finite()));
        Some(IdMatrices {
            a_q: solve(k_id)?,
            a_v: solve(c_id)?,
            e_p: solve(&k_ua * &self.gamma_a_inv)?,
            e_v: solve(&c_ua * &self.gamma_a_inv)?,
            e_a: solve(&m_ua * &self.gamma_a_inv)?,
        })
    }

    /// Poles of the internal dynamics at `alpha`; `None` if `M_ID` is singular (poles at infinity).
    pub(crate) fn poles(&self, alpha: f64) -> Option<Vec<Complex<f64>>> {
        let id = self.matrices(alpha)?;
        let k = id.a_q.nrows();
        let mut a = DMatrix::zeros(2 * k, 2 * k);
        a.view_mut((0, k), (k, k)).fill_with_identity();
        a.view_mut((k, 0), (k, k)).copy_from(&id.a_q);
        a.view_mut((k, k), (k, k)).copy_from(&id.a_v);
        // A (numerically) singular a_q means a pole at the origin: the internal dynamics drifts.
        // Detect it before the eigenvalue solver, which converges slowly on such defective matrices.
        let svd = id.a_q.clone().svd(false, false);
        let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
        if smin.is_nan() || smin <= 1e-10 * smax {
            return Some(vec![Complex::new(0.0, 0.0)]);
        }
        let mut poles = crate::numeric::eigenvalues(a)?;
        poles.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
        Some(poles)
    }

    /// Check a given alpha: stable, and integrable by RK4 at `step`.
    pub(crate) fn check_alpha(
        &self,
        alpha: f64,
        step: f64,
    ) -> Result<Vec<Complex<f64>>, InversionError> {
        let poles = self.poles(alpha).ok_or(InversionError::Unstable {
            alpha,
            poles: Vec::new(),
        })?;
        let unstable: Vec<_> = poles.iter().copied().filter(|p| is_unstable(*p)).collect();
        if !unstable.is_empty() {
            return Err(InversionError::Unstable {
                alpha,
                poles: unstable,
            });
        }
        let growing: Vec<_> = poles
            .iter()
            .copied()
            .filter(|p| !rk4_ok(step, *p))
            .collect();
        if !growing.is_empty() {
            return Err(InversionError::StepTooLarge {
                step,
                alpha,
                poles: growing,
            });
        }
        Ok(poles)
    }

    /// The automatic alpha: the smaller of `(1 - margin)` times the stability limit (the largest
    /// alpha in `[0, 1]` up to which the internal dynamics is stable) and the integrator limit (the
    /// largest alpha with `step |lambda| <= rk4_margin` for every pole, so that RK4 integrates it
    /// accurately even where the nonlinear poles move), or 1 if neither binds on `[0, 1]`.
    pub(crate) fn choose_alpha(
        &self,
        step: f64,
        margin: f64,
        rk4_margin: f64,
        cancel: &Cancel,
    ) -> Result<AlphaChoice, InversionError> {
        let (stability_limit, integrator_limit) = self.limits_within(step, rk4_margin, cancel)?;
        if integrator_limit == Some(0.0) {
            return Err(InversionError::NoStableAlpha { step });
        }
        let alpha = stability_limit
            .map_or(1.0, |l| (1.0 - margin) * l)
            .min(integrator_limit.unwrap_or(1.0));
        Ok(AlphaChoice {
            alpha,
            automatic: true,
            stability_limit,
            integrator_limit,
        })
    }

    /// The stability limit and the integrator limit (`None`: not binding on `[0, 1]`), without a
    /// deadline (see [`InternalDynamics::limits_within`]).
    pub(crate) fn limits(&self, step: f64, rk4_margin: f64) -> (Option<f64>, Option<f64>) {
        // `Cancel::never()` is never stopped, so the `Err` arm is unreachable; it answers "no
        // stable alpha" rather than panic.
        self.limits_within(step, rk4_margin, &Cancel::never())
            .unwrap_or((Some(0.0), Some(0.0)))
    }

    /// The stability limit and the integrator limit (`None`: not binding on `[0, 1]`).
    ///
    /// Both boundaries are searched on the same grid (and, while they share an interval, with the
    /// same bisection points), so the poles at each alpha are computed once and both predicates
    /// are read from them: for the feeder this halves the eigenvalue problems (from 166 to 83).
    /// At most `2 (64 + 18)` eigenvalue problems of size `2 (n - m)`; `cancel` is checked (with
    /// the clock) before each, since one takes a good fraction of a second for a 200-DOF plant.
    pub(crate) fn limits_within(
        &self,
        step: f64,
        rk4_margin: f64,
        cancel: &Cancel,
    ) -> Result<(Option<f64>, Option<f64>), Stopped> {
        let seen = RefCell::new(HashMap::<u64, (bool, bool)>::new());
        let classify = |a: f64| -> Result<(bool, bool), Stopped> {
            if let Some(&c) = seen.borrow().get(&a.to_bits()) {
                return Ok(c);
            }
            cancel.check_now()?;
            let c = self.poles(a).map_or((false, false), |p| {
                let stable = p.iter().all(|x| !is_unstable(*x));
                let accurate = stable && p.iter().all(|x| rk4_accurate(step, rk4_margin, *x));
                (stable, accurate)
            });
            seen.borrow_mut().insert(a.to_bits(), c);
            Ok(c)
        };
        let stable = |a: f64| classify(a).map(|c| c.0);
        let accurate = |a: f64| classify(a).map(|c| c.1);
        if !stable(0.0)? {
            return Ok((Some(0.0), Some(0.0)));
        }
        Ok((
            boundary(&stable)?,
            if accurate(0.0)? {
                boundary(&accurate)?
            } else {
                Some(0.0)
            },
        ))
    }
}

/// A pole counts as unstable when its real part is positive beyond round-off (undamped modes of a
/// conservative plant sit on the imaginary axis and count as stable, as RK4 damps them slightly).
/// A pole at the origin counts as unstable too (the internal dynamics drifts: the thesis's
/// feeder at alpha = 1, Figure 42).
fn is_unstable(p: Complex<f64>) -> bool {
    p.re > 1e-9 * (1.0 + p.norm()) || p.norm() < 1e-9
}

fn rk4_ok(step: f64, p: Complex<f64>) -> bool {
    rk4_amplification(step, p.re, p.im) <= 1.0 + 1e-12
}

/// Within the accuracy margin of the automatic choice: `step |lambda| <= rk4_margin`.
fn rk4_accurate(step: f64, margin: f64, p: Complex<f64>) -> bool {
    rk4_ok(step, p) && step * p.norm() <= margin
}

/// The first alpha in `(0, 1]` where `ok` fails (scan on a grid, then bisection), given `ok(0)`:
/// at most 64 grid points and 18 bisection steps (the interval halves from `1/64` to `1e-7`).
fn boundary(ok: &dyn Fn(f64) -> Result<bool, Stopped>) -> Result<Option<f64>, Stopped> {
    const GRID: usize = 64;
    let mut lo = 0.0;
    let mut hi = None;
    for k in 1..=GRID {
        let a = k as f64 / GRID as f64;
        if ok(a)? {
            lo = a;
        } else {
            hi = Some(a);
            break;
        }
    }
    let Some(mut hi) = hi else {
        return Ok(None);
    };
    while hi - lo > 1e-7 {
        let mid = 0.5 * (lo + hi);
        if ok(mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(Some(lo))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Linearised crane of Section 6.4 (Eq. 130): M_ID = m h^2 (1 - alpha), C_ID = c_theta,
    /// K_ID = m h g, per axis.
    fn crane() -> InternalDynamics {
        let crate::model::Linearization {
            mass,
            damping,
            stiffness,
            output,
            ..
        } = crate::model::linearize(&crate::model::CranePlant::default());
        InternalDynamics::new(mass, damping, stiffness, &output).unwrap()
    }

    #[test]
    fn crane_poles_match_section_6_4_2() {
        let id = crane();
        assert!(
            (&id.gamma_u - DMatrix::identity(2, 2)).amax() < 1e-9,
            "Gamma_U = h I with h = 1"
        );
        let poles = id.poles(0.99).unwrap();
        assert_eq!(poles.len(), 4);
        for p in &poles {
            // Thesis: -17.86 +/- 25.73i (double).
            assert!(
                (p.re + 17.86).abs() < 0.01 && (p.im.abs() - 25.73).abs() < 0.01,
                "{p}"
            );
        }
        // Closed form of Eq. 130.
        let (m, h, g, c): (f64, f64, f64, f64) = (0.7, 1.0, 9.81, 0.25);
        let mid = m * h * h * 0.01;
        let re = -c / (2.0 * mid);
        let im = (m * h * g / mid - re * re).sqrt();
        assert!((poles[0].re - re).abs() < 1e-6 && (poles[0].im.abs() - im).abs() < 1e-5);
    }

    #[test]
    fn crane_m_id_loses_its_rank_at_alpha_one() {
        // Eq. 130: M_ID = m h^2 (1 - alpha) I, against the scale m h^2 of its terms.
        let id = crane();
        let mh2 = 0.7;
        let r = id.mass_rank(0.99);
        assert_eq!((r.rank, r.dofs), (2, 2));
        assert!((r.scale - mh2).abs() < 1e-12 && (r.smallest - 0.01 * mh2).abs() < 1e-12);
        let r = id.mass_rank(1.0);
        assert_eq!((r.rank, r.dofs), (0, 2), "{r:?}");
        assert!(r.smallest <= 1e-15);
    }

    #[test]
    fn the_rank_test_sees_a_cancellation_that_the_lu_accepts() {
        // M_ID = M_UU - M_UA G = diag(1 - 49 (1/49), 0.44): 1.1e-16 where the exact value is 0.
        let mass =
            DMatrix::from_row_slice(3, 3, &[2500.0, 49.0, 0.0, 49.0, 1.0, 0.0, 0.0, 0.0, 0.44]);
        let stiffness =
            DMatrix::from_row_slice(3, 3, &[16.6, -13.6, 0.0, -13.6, 19.6, -6.0, 0.0, -6.0, 6.0]);
        let h = DMatrix::from_row_slice(1, 3, &[49.0, 1.0, 0.0]);
        let id = InternalDynamics::new(mass, DMatrix::zeros(3, 3), stiffness, &h).unwrap();
        assert!(
            id.matrices(1.0).is_some(),
            "the LU takes the round-off as a pivot"
        );
        let r = id.mass_rank(1.0);
        assert_eq!((r.rank, r.dofs), (1, 2), "{r:?}");
        assert!(r.smallest > 0.0 && r.smallest < 1e-15 && (r.scale - 1.0).abs() < 1e-15);
        assert_eq!(id.mass_rank(0.5).rank, 2);
    }

    #[test]
    fn crane_alpha_limit_is_one_and_automatic_alpha_is_0_99() {
        let id = crane();
        assert!(id.check_alpha(1.0, 1e-5).is_err());
        assert!(matches!(
            id.check_alpha(1.01, 1e-5),
            Err(InversionError::Unstable { .. })
        ));
        let choice = id.choose_alpha(1e-5, 0.01, 0.5, &Cancel::never()).unwrap();
        let limit = choice.stability_limit.unwrap();
        assert!((limit - 1.0).abs() < 1e-6, "limit {limit}");
        // At 10 us RK4 handles alpha up to ~1 - 1e-5: the stability margin decides.
        assert!((choice.alpha - 0.99).abs() < 1e-6, "alpha {}", choice.alpha);
        // A coarse step: RK4 decides, and the chosen alpha integrates without growth.
        let coarse = id.choose_alpha(0.1, 0.01, 0.5, &Cancel::never()).unwrap();
        let rk4_limit = coarse.integrator_limit.unwrap();
        assert!(rk4_limit < 0.98, "integrator limit {rk4_limit}");
        assert!((coarse.alpha - rk4_limit).abs() < 1e-9);
        for p in id.poles(coarse.alpha).unwrap() {
            assert!(0.1 * p.norm() <= 0.5 + 1e-6);
        }
        assert!(id.check_alpha(coarse.alpha, 0.1).is_ok());
        let (_, hard_limit) = id.limits(0.1, 10.0);
        assert!(matches!(
            id.check_alpha(hard_limit.unwrap() + 1e-3, 0.1),
            Err(InversionError::StepTooLarge { .. })
        ));
    }
}
