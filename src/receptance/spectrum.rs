//! Rightmost roots of the delayed closed loop (Eq. 52 / Eq. 56), primary and latent.
//!
//! The closed loop in first-order form is the retarded delay equation
//!
//! ```text
//! z'(t) = A0 z(t) + sum_j A_j z(t - tau_j),   A_f = b f^T Cv (tau_f),   A_g = b g^T Cq (tau_g),
//! ```
//!
//! whose characteristic matrix is `Delta(s) = s I - A0 - sum_j A_j e^{-s tau_j}`; `det Delta(s)` is
//! proportional to `det(s^2 M + s D + K) (1 + L(s))`, so its zeros are exactly the roots of Eq. 56.
//!
//! The roots are found as DDE-Biftool and TDS-CONTROL do (Breda, Maset, Vermiglio): the
//! infinitesimal generator of the solution semigroup, acting on the state `phi` on
//! `[-tau_max, 0]`, is discretised by collocation at the `n + 1` Chebyshev points
//! `theta_i = tau_max (cos(i pi / n) - 1) / 2`. Rows `i >= 1` differentiate the interpolant
//! (`phi'(theta_i)`), row 0 applies the equation (`A0 phi(0) + sum_j A_j phi(-tau_j)`, the delayed
//! values by barycentric Lagrange interpolation). The eigenvalues of that `d (n + 1)` matrix
//! approximate the rightmost roots spectrally fast; each is then refined by Newton's method on
//! `det Delta(s)` (step `-1 / tr(Delta^-1 Delta')`), and reported with the residual
//! `sigma_min(Delta(s)) / sigma_max(Delta(s))`.

use nalgebra::{DMatrix, DVector};

use super::model::{sort_rightmost_first, ReceptancePlant};
use super::{Delays, Gains, ReceptanceError, C64};

/// A root of the characteristic equation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CharacteristicRoot {
    /// The root (one per conjugate pair, `im >= 0`).
    pub value: C64,
    /// `sigma_min(Delta(s)) / sigma_max(Delta(s))` at the root: 0 at an exact root.
    pub residual: f64,
}

impl CharacteristicRoot {
    /// Natural frequency `|s|` in rad/s.
    pub fn natural_frequency(&self) -> f64 {
        self.value.norm()
    }

    /// Damping ratio `-Re(s) / |s|`.
    pub fn damping_ratio(&self) -> f64 {
        -self.value.re / self.value.norm()
    }
}

/// Settings of the spectrum computation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpectrumSettings {
    /// Degree `n` of the Chebyshev collocation (n + 1 nodes). Default 40.
    pub collocation_degree: usize,
    /// How many roots (one per conjugate pair) to report, rightmost first. Default 12.
    pub max_roots: usize,
    /// A refined root is accepted when its residual is below this. Default 1e-9.
    pub residual_tolerance: f64,
}

impl Default for SpectrumSettings {
    fn default() -> Self {
        SpectrumSettings {
            collocation_degree: 40,
            max_roots: 12,
            residual_tolerance: 1e-9,
        }
    }
}

/// Largest collocation matrix of the spectrum, `d (n + 1)` for `d` states and degree `n`: one
/// eigenvalue problem of this size (Hessenberg reduction and QR iteration, which do not check a
/// deadline) takes about a second; 20 coordinates at the default degree 40 would be 1640 states
/// and half a minute, so the degree must come down for large plants.
pub(crate) const MAX_GENERATOR_STATES: usize = 1000;

impl SpectrumSettings {
    /// The collocation matrix for a plant of `states` first-order states must stay within
    /// `MAX_GENERATOR_STATES` (its eigenvalues are computed in one piece, before any deadline
    /// check could stop them).
    pub(crate) fn check_size(&self, states: usize) -> Result<(), ReceptanceError> {
        let size = states.saturating_mul(self.collocation_degree + 1);
        if size > MAX_GENERATOR_STATES {
            return Err(ReceptanceError::Setting {
                setting: "collocation_degree",
                message: format!(
                    "the spectrum's collocation matrix would have {size} rows ({states} states x (degree + 1)), beyond the scale computed in one piece ({MAX_GENERATOR_STATES}); use a degree of at most {} for this plant",
                    (MAX_GENERATOR_STATES / states.max(1)).saturating_sub(1)
                ),
            });
        }
        Ok(())
    }

    /// Checks the ranges: `2 <= collocation_degree <= 200`, `1 <= max_roots <= 200`.
    pub(crate) fn validate(&self) -> Result<(), ReceptanceError> {
        if !(2..=200).contains(&self.collocation_degree) {
            return Err(ReceptanceError::Setting {
                setting: "collocation_degree",
                message: "must lie between 2 and 200".into(),
            });
        }
        if !(1..=200).contains(&self.max_roots) {
            return Err(ReceptanceError::Setting {
                setting: "max_roots",
                message: "must lie between 1 and 200".into(),
            });
        }
        if !(self.residual_tolerance > 0.0 && self.residual_tolerance < 1.0) {
            return Err(ReceptanceError::Setting {
                setting: "residual_tolerance",
                message: "must lie strictly between 0 and 1".into(),
            });
        }
        Ok(())
    }
}

/// `z' = A0 z + sum_j A_j z(t - tau_j)` with `tau_j > 0` (zero delays are merged into `A0`).
#[derive(Debug, Clone)]
pub struct DelayEquation {
    /// Undelayed part.
    pub a0: DMatrix<f64>,
    /// Delayed parts `(tau_j, A_j)`, distinct positive delays.
    pub terms: Vec<(f64, DMatrix<f64>)>,
}

impl DelayEquation {
    /// The closed loop of `plant` under `u = f^T q'(t - tau_f) + g^T q(t - tau_g)` (Eq. 51).
    pub fn closed_loop(plant: &ReceptancePlant, gains: &Gains, delays: Delays) -> Self {
        let ss = plant.state_space();
        let af = &ss.b * (gains.velocity.transpose() * &ss.cv);
        let ag = &ss.b * (gains.displacement.transpose() * &ss.cq);
        let mut eq = DelayEquation {
            a0: ss.a.clone(),
            terms: Vec::new(),
        };
        eq.add(delays.velocity, af);
        eq.add(delays.displacement, ag);
        eq
    }

    fn add(&mut self, tau: f64, a: DMatrix<f64>) {
        if tau == 0.0 {
            self.a0 += a;
        } else if let Some((_, m)) = self.terms.iter_mut().find(|(t, _)| *t == tau) {
            *m += a;
        } else {
            self.terms.push((tau, a));
        }
    }

    /// State dimension d.
    pub(crate) fn dim(&self) -> usize {
        self.a0.nrows()
    }

    /// The largest delay (0 without delay).
    pub(crate) fn max_delay(&self) -> f64 {
        self.terms.iter().map(|(t, _)| *t).fold(0.0, f64::max)
    }

    /// `Delta(s) = s I - A0 - sum_j A_j e^{-s tau_j}` and its derivative `I + sum_j tau_j A_j e^{-s tau_j}`.
    pub(crate) fn characteristic_matrix(&self, s: C64) -> (DMatrix<C64>, DMatrix<C64>) {
        let d = self.dim();
        let mut delta = DMatrix::from_fn(d, d, |i, j| {
            C64::new(-self.a0[(i, j)], 0.0) + if i == j { s } else { C64::new(0.0, 0.0) }
        });
        let mut ddelta = DMatrix::<C64>::identity(d, d);
        for (tau, a) in &self.terms {
            let e = (-s * *tau).exp();
            for j in 0..d {
                for i in 0..d {
                    let v = e * a[(i, j)];
                    delta[(i, j)] -= v;
                    ddelta[(i, j)] += v * *tau;
                }
            }
        }
        (delta, ddelta)
    }

    /// `|det Delta(s)| / prod_i (|s| + |row_i A0| + sum_j |e^{-s tau_j}| |row_i A_j|)`: 0 at an exact
    /// root, at most 1 (Hadamard's bound), and independent of the scaling of the equations.
    pub fn residual(&self, s: C64) -> f64 {
        let (delta, _) = self.characteristic_matrix(s);
        let mut scale = 1.0;
        for i in 0..self.dim() {
            let mut r = s.norm() + self.a0.row(i).norm();
            for (tau, a) in &self.terms {
                r += (-s * *tau).exp().norm() * a.row(i).norm();
            }
            scale *= r;
        }
        if scale == 0.0 {
            0.0
        } else {
            delta.lu().determinant().norm() / scale
        }
    }

    /// The collocation matrix of the infinitesimal generator (size `d (n + 1)`), or `A0 + sum A_j`
    /// without delay.
    pub(crate) fn generator_matrix(&self, degree: usize) -> DMatrix<f64> {
        let d = self.dim();
        let tau = self.max_delay();
        if tau == 0.0 {
            let mut a = self.a0.clone();
            for (_, m) in &self.terms {
                a += m;
            }
            return a;
        }
        let n = degree;
        let x: Vec<f64> = (0..=n)
            .map(|i| (std::f64::consts::PI * i as f64 / n as f64).cos())
            .collect();
        let cheb = chebyshev_differentiation(&x);
        let mut big = DMatrix::zeros(d * (n + 1), d * (n + 1));
        big.view_mut((0, 0), (d, d)).copy_from(&self.a0);
        for (tj, aj) in &self.terms {
            let xj = 1.0 - 2.0 * tj / tau;
            let l = lagrange_weights(&x, xj);
            for (k, lk) in l.iter().enumerate() {
                if *lk != 0.0 {
                    let mut blk = big.view_mut((0, k * d), (d, d));
                    blk += aj * *lk;
                }
            }
        }
        let scale = 2.0 / tau;
        for i in 1..=n {
            for k in 0..=n {
                let v = scale * cheb[(i, k)];
                for c in 0..d {
                    big[(i * d + c, k * d + c)] = v;
                }
            }
        }
        big
    }

    /// Newton's method on `det Delta(s)` from `s`; `None` if it does not converge.
    pub fn refine(&self, mut s: C64) -> Option<C64> {
        for _ in 0..60 {
            let (delta, ddelta) = self.characteristic_matrix(s);
            let Some(x) = delta.lu().solve(&ddelta) else {
                return Some(s); // exactly singular: s is a root
            };
            let trace = x.trace();
            if !(trace.re.is_finite() && trace.im.is_finite()) || trace.norm() == 0.0 {
                return None;
            }
            let step = C64::new(1.0, 0.0) / trace;
            s -= step;
            if !(s.re.is_finite() && s.im.is_finite()) {
                return None;
            }
            if step.norm() <= 1e-13 * s.norm().max(1.0) {
                return Some(s);
            }
        }
        // Rounding may keep the last steps just above the threshold: accept a root that is one.
        (self.residual(s) < 1e-10).then_some(s)
    }

    /// The rightmost roots (one per conjugate pair), rightmost first, each refined and checked.
    pub fn rightmost_roots(&self, settings: &SpectrumSettings) -> Vec<CharacteristicRoot> {
        // A degree that does not converge in the QR iteration is retried one higher.
        let Some(eig) = (0..3).find_map(|i| {
            crate::numeric::eigenvalues(self.generator_matrix(settings.collocation_degree + i))
        }) else {
            return Vec::new();
        };
        let mut eig: Vec<C64> = eig
            .into_iter()
            .filter(|e| e.im >= -1e-9 * e.norm().max(1.0))
            .collect();
        sort_rightmost_first(&mut eig);
        let mut roots: Vec<CharacteristicRoot> = Vec::with_capacity(settings.max_roots);
        // Candidates well beyond the number asked for, because a few may refine onto the same root.
        for e in eig.into_iter().take(3 * settings.max_roots + 4) {
            let Some(mut s) = self.refine(e) else {
                continue;
            };
            if s.im.abs() <= 1e-9 * s.norm().max(1.0) {
                s.im = 0.0;
            }
            if s.im < 0.0 {
                s = s.conj();
            }
            let residual = self.residual(s);
            if residual > settings.residual_tolerance {
                continue;
            }
            if roots
                .iter()
                .any(|r| (r.value - s).norm() <= 1e-7 * s.norm().max(1.0))
            {
                continue;
            }
            roots.push(CharacteristicRoot { value: s, residual });
        }
        roots.sort_by(|a, b| {
            b.value
                .re
                .total_cmp(&a.value.re)
                .then(b.value.im.total_cmp(&a.value.im))
        });
        roots.truncate(settings.max_roots);
        roots
    }
}

/// Chebyshev differentiation matrix on the nodes `x_i = cos(i pi / n)` (Trefethen, *Spectral
/// Methods in MATLAB*, `cheb`).
fn chebyshev_differentiation(x: &[f64]) -> DMatrix<f64> {
    let n = x.len() - 1;
    let c = |i: usize| {
        (if i == 0 || i == n { 2.0 } else { 1.0 }) * if i.is_multiple_of(2) { 1.0 } else { -1.0 }
    };
    let mut d = DMatrix::zeros(n + 1, n + 1);
    for i in 0..=n {
        let mut row_sum = 0.0;
        for j in 0..=n {
            if i != j {
                let v = c(i) / c(j) / (x[i] - x[j]);
                d[(i, j)] = v;
                row_sum += v;
            }
        }
        d[(i, i)] = -row_sum;
    }
    d
}

/// Values at `xi` of the Lagrange basis on the Chebyshev nodes `x` (barycentric form).
fn lagrange_weights(x: &[f64], xi: f64) -> DVector<f64> {
    let n = x.len() - 1;
    let mut l = DVector::zeros(n + 1);
    if let Some(k) = x.iter().position(|xk| (xk - xi).abs() <= 1e-15) {
        l[k] = 1.0;
        return l;
    }
    let mut denom = 0.0;
    for k in 0..=n {
        let w = (if k == 0 || k == n { 0.5 } else { 1.0 }) * if k % 2 == 0 { 1.0 } else { -1.0 };
        l[k] = w / (xi - x[k]);
        denom += l[k];
    }
    l / denom
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_delay_equation_matches_the_lambert_w_root() {
        // z' = -z(t - 1): rightmost roots solve s = -e^{-s}, s = W_0(-1) = -0.31813 + 1.33724j.
        let eq = DelayEquation {
            a0: DMatrix::zeros(1, 1),
            terms: vec![(1.0, DMatrix::from_element(1, 1, -1.0))],
        };
        let roots = eq.rightmost_roots(&SpectrumSettings::default());
        let s = roots[0].value;
        assert!(
            (s - C64::new(-0.318_131_505_2, 1.337_235_701_4)).norm() < 1e-9,
            "{s}"
        );
        assert!((s + (-s).exp()).norm() < 1e-12);
        // Next branch W_{-1}... every reported root satisfies the equation.
        for r in &roots {
            assert!(
                (r.value + (-r.value).exp()).norm() < 1e-9 * r.value.norm().max(1.0),
                "{:?}",
                r
            );
        }
        assert!(roots.len() >= 6);
    }

    #[test]
    fn without_delay_the_roots_are_the_eigenvalues() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -4.0, -0.4]);
        let eq = DelayEquation {
            a0: a,
            terms: vec![],
        };
        let roots = eq.rightmost_roots(&SpectrumSettings::default());
        assert_eq!(roots.len(), 1);
        assert!((roots[0].value - C64::new(-0.2, (4.0f64 - 0.04).sqrt())).norm() < 1e-12);
    }

    #[test]
    fn collocation_eigenvalues_match_the_schur_form() {
        // The collocation matrix of the thesis's test 2 loop under its k0 (d (n + 1) = 164).
        let plant = crate::receptance::ReceptancePlant::second_order(
            crate::receptance::model::tests::errata_arm(),
        )
        .unwrap();
        let gains =
            Gains::from_stacked(&DVector::from_vec(vec![-0.0883, 0.0114, -0.0011, -0.0098]));
        let eq = DelayEquation::closed_loop(&plant, &gains, Delays::new(0.04, 0.05).unwrap());
        let mut g = eq.generator_matrix(40);
        let got = crate::numeric::eigenvalues(g.clone()).unwrap();
        nalgebra::linalg::balancing::balance_parlett_reinsch(&mut g);
        let schur: Vec<C64> = nalgebra::Schur::new(g)
            .complex_eigenvalues()
            .iter()
            .copied()
            .collect();
        // The far-left collocation eigenvalues are ill-conditioned; compare the rightmost 40.
        let mut got = got;
        let mut schur = schur;
        sort_rightmost_first(&mut got);
        sort_rightmost_first(&mut schur);
        crate::numeric::eigen::same_spectrum(&got[..40], &schur[..44], 1e-8);
    }

    #[test]
    fn chebyshev_differentiation_is_exact_for_polynomials() {
        let n = 8;
        let x: Vec<f64> = (0..=n)
            .map(|i| (std::f64::consts::PI * i as f64 / n as f64).cos())
            .collect();
        let d = chebyshev_differentiation(&x);
        let f = DVector::from_iterator(n + 1, x.iter().map(|v| v.powi(5)));
        let df = d * f;
        for (i, v) in x.iter().enumerate() {
            assert!((df[i] - 5.0 * v.powi(4)).abs() < 1e-11);
        }
        let l = lagrange_weights(&x, 0.3);
        let p: f64 = l.iter().zip(&x).map(|(li, xi)| li * xi.powi(7)).sum();
        assert!((p - 0.3f64.powi(7)).abs() < 1e-13);
    }
}
