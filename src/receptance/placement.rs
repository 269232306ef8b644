//! Eq. 57-59: the linear equations that assign the requested poles, their minimum-norm solution
//! `k0` and a basis `V` of their null space.
//!
//! For each requested pole `p` (standing for its conjugate pair) with `r = H(p) B`, Eq. 56 at `p`
//! reads `[p e^{-p tau_f} r^T, e^{-p tau_g} r^T] k = 1` with `k = [f; g]`. Its real part gives a
//! row `= 1` and its imaginary part a row `= 0` (ERRATA item 2; the conjugate pole gives the same
//! two rows). A real pole gives one row. `G` is `N_p x 2N`; `k0 = G^+ y` (minimum norm, as
//! Matlab's `pinv`), and the columns of `V` (orthonormal, from the SVD of `G`) span `null(G)`,
//! so every `k = k0 + V k_r` assigns the poles (Eq. 59). `V` is unique only up to rotation and sign.

use nalgebra::{DMatrix, DVector};

use super::model::ReceptancePlant;
use super::{Delays, Gains, ReceptanceError, C64};

/// Relative tolerance for repeated poles and poles that coincide with open-loop poles.
const COINCIDE_TOL: f64 = 1e-6;

/// The solved assignment problem of Eqs. 57-59.
#[derive(Debug, Clone)]
pub struct ReceptancePlacement {
    /// The requested poles, one per conjugate pair, with `im >= 0`.
    pub poles: Vec<C64>,
    /// `r_i = H(p_i) B`, one per requested pole.
    pub receptances: Vec<DVector<C64>>,
    /// `G` of Eq. 57 split into real rows (`N_p x 2N`).
    pub g: DMatrix<f64>,
    /// Right-hand side `y` (1 for real rows, 0 for imaginary rows).
    pub y: DVector<f64>,
    /// Minimum-norm solution `k0 = [f0; g0]`.
    pub k0: DVector<f64>,
    /// Orthonormal basis of `null(G)` (`2N x (2N - rank G)`).
    pub null_space: DMatrix<f64>,
    /// Singular values of `G`, largest first.
    pub singular_values: Vec<f64>,
}

/// Number of real equations (poles counting conjugates) of a request.
pub(crate) fn pole_count(poles: &[C64]) -> usize {
    poles.iter().map(|p| if p.im == 0.0 { 1 } else { 2 }).sum()
}

impl ReceptancePlacement {
    /// Validates the requested poles (open left half-plane, distinct, at most 2N counting
    /// conjugates, none an open-loop pole) and solves Eq. 57.
    pub fn new(
        plant: &ReceptancePlant,
        poles: &[C64],
        delays: Delays,
    ) -> Result<Self, ReceptanceError> {
        let n = plant.coordinates();
        if poles.is_empty() {
            return Err(ReceptanceError::NoPoles);
        }
        let mut upper: Vec<C64> = Vec::with_capacity(poles.len());
        for (index, p) in poles.iter().enumerate() {
            if !(p.re.is_finite() && p.im.is_finite()) {
                return Err(ReceptanceError::NonFinite { what: "poles" });
            }
            if p.re >= 0.0 {
                return Err(ReceptanceError::PoleNotStable {
                    index,
                    re: p.re,
                    im: p.im,
                });
            }
            let q = C64::new(p.re, p.im.abs());
            if let Some(first) = upper
                .iter()
                .position(|u| (u - q).norm() <= COINCIDE_TOL * q.norm())
            {
                return Err(ReceptanceError::RepeatedPole { index, first });
            }
            if let Some(o) = plant
                .open_loop_poles()
                .iter()
                .find(|o| (*o - q).norm() <= COINCIDE_TOL * q.norm())
            {
                return Err(ReceptanceError::PoleIsOpenLoopPole {
                    index,
                    re: o.re,
                    im: o.im,
                });
            }
            upper.push(q);
        }
        let count = pole_count(&upper);
        if count > 2 * n {
            return Err(ReceptanceError::TooManyPoles { count, max: 2 * n });
        }

        let mut g = DMatrix::zeros(count, 2 * n);
        let mut y = DVector::zeros(count);
        let mut receptances = Vec::with_capacity(upper.len());
        let mut row = 0;
        for (index, p) in upper.iter().enumerate() {
            let r = plant.receptance(*p).ok_or_else(|| {
                let o = plant
                    .open_loop_poles()
                    .iter()
                    .min_by(|a, b| (*a - p).norm().total_cmp(&(*b - p).norm()))
                    .copied()
                    .unwrap_or(*p);
                ReceptanceError::PoleIsOpenLoopPole {
                    index,
                    re: o.re,
                    im: o.im,
                }
            })?;
            let ef = *p * (-*p * delays.velocity).exp();
            let eg = (-*p * delays.displacement).exp();
            for c in 0..n {
                let a = ef * r[c];
                let b = eg * r[c];
                g[(row, c)] = a.re;
                g[(row, n + c)] = b.re;
                if p.im != 0.0 {
                    g[(row + 1, c)] = a.im;
                    g[(row + 1, n + c)] = b.im;
                }
            }
            y[row] = 1.0;
            row += if p.im != 0.0 { 2 } else { 1 };
            receptances.push(r);
        }

        // Full SVD through a square padding, so that V^T holds the null-space directions too.
        let mut padded = DMatrix::zeros(2 * n, 2 * n);
        padded.view_mut((0, 0), (count, 2 * n)).copy_from(&g);
        let svd = padded.svd(true, true);
        // Both factors were asked for (`svd(true, true)`), so nalgebra always returns them; the
        // `else` only keeps this path free of a panic.
        let (Some(u), Some(v_t)) = (svd.u.as_ref(), svd.v_t.as_ref()) else {
            return Err(ReceptanceError::EigenvaluesFailed);
        };
        let mut order: Vec<usize> = (0..2 * n).collect();
        order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
        let sigma_max = svd.singular_values[order[0]];
        let tol = sigma_max * 2.0 * n as f64 * f64::EPSILON * 16.0;
        let rank = order
            .iter()
            .filter(|&&i| svd.singular_values[i] > tol)
            .count();
        let mut padded_y = DVector::zeros(2 * n);
        padded_y.rows_mut(0, count).copy_from(&y);
        let mut k0 = DVector::zeros(2 * n);
        for &i in order.iter().take(rank) {
            let coef = u.column(i).dot(&padded_y) / svd.singular_values[i];
            k0.axpy(coef, &v_t.row(i).transpose(), 1.0);
        }
        if rank < count {
            let residual = (&g * &k0 - &y).norm();
            if residual > 1e-8 * (count as f64).sqrt() {
                return Err(ReceptanceError::NotAssignable {
                    rank,
                    equations: count,
                });
            }
        }
        let mut null_space = DMatrix::zeros(2 * n, 2 * n - rank);
        for (j, &i) in order.iter().skip(rank).enumerate() {
            null_space.set_column(j, &v_t.row(i).transpose());
        }
        let singular_values = order
            .iter()
            .take(count)
            .map(|&i| svd.singular_values[i])
            .collect();
        Ok(ReceptancePlacement {
            poles: upper,
            receptances,
            g,
            y,
            k0,
            null_space,
            singular_values,
        })
    }

    /// `k0` as gains.
    pub(crate) fn k0_gains(&self) -> Gains {
        Gains::from_stacked(&self.k0)
    }

    /// `k = k0 + V k_r` (Eq. 59).
    pub fn gains(&self, k_r: &DVector<f64>) -> DVector<f64> {
        &self.k0 + &self.null_space * k_r
    }

    /// Number of free parameters, `2N - rank G`.
    pub fn freedom(&self) -> usize {
        self.null_space.ncols()
    }
}

/// Eq. 56 at `s`: `1 - (g e^{-s tau_g} + s f e^{-s tau_f})^T H(s) B`; zero at every closed-loop root.
pub(crate) fn characteristic_value(
    plant: &ReceptancePlant,
    gains: &Gains,
    delays: Delays,
    s: C64,
) -> Option<C64> {
    let r = plant.receptance(s)?;
    let ef = s * (-s * delays.velocity).exp();
    let eg = (-s * delays.displacement).exp();
    let mut acc = C64::new(0.0, 0.0);
    for c in 0..r.len() {
        acc += (ef * gains.velocity[c] + eg * gains.displacement[c]) * r[c];
    }
    Some(C64::new(1.0, 0.0) - acc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::receptance::model::tests::errata_arm;
    use approx::assert_relative_eq;

    fn thesis_delays() -> Delays {
        Delays::new(0.04, 0.05).unwrap()
    }

    fn assert_3_digits(x: f64, expected: f64) {
        assert!(
            (x - expected).abs() <= 0.5e-4_f64.max(5e-3 * expected.abs()),
            "{x} vs {expected}"
        );
    }

    #[test]
    fn k0_of_test_1_matches_section_3_4_2_1() {
        // Section 3.4.2.1: f0 = [-0.1346, -0.0129], g0 = [0.0060, -0.0422] (3 significant digits).
        let plant = ReceptancePlant::second_order(errata_arm()).unwrap();
        let pl =
            ReceptancePlacement::new(&plant, &[C64::new(-5.0, 38.177)], thesis_delays()).unwrap();
        let k0 = pl.k0_gains();
        for (x, e) in k0.velocity.iter().zip([-0.1346, -0.0129]) {
            assert_3_digits(*x, e);
        }
        for (x, e) in k0.displacement.iter().zip([0.0060, -0.0422]) {
            assert_3_digits(*x, e);
        }
    }

    #[test]
    fn k0_of_test_2_matches_section_3_4_2_2() {
        // Section 3.4.2.2: f0 = [-0.0883, 0.0114], g0 = [-0.0011, -0.0098].
        let plant = ReceptancePlant::second_order(errata_arm()).unwrap();
        let pl =
            ReceptancePlacement::new(&plant, &[C64::new(-10.0, 20.0)], thesis_delays()).unwrap();
        let k0 = pl.k0_gains();
        for (x, e) in k0.velocity.iter().zip([-0.0883, 0.0114]) {
            assert_3_digits(*x, e);
        }
        for (x, e) in k0.displacement.iter().zip([-0.0011, -0.0098]) {
            assert_3_digits(*x, e);
        }
    }

    #[test]
    fn null_space_is_orthonormal_and_keeps_the_poles() {
        let plant = ReceptancePlant::second_order(errata_arm()).unwrap();
        let pl =
            ReceptancePlacement::new(&plant, &[C64::new(-5.0, 38.177)], thesis_delays()).unwrap();
        assert_eq!(pl.freedom(), 2);
        let v = &pl.null_space;
        assert_relative_eq!(v.transpose() * v, DMatrix::identity(2, 2), epsilon = 1e-12);
        assert!((&pl.g * v).norm() < 1e-12 * pl.g.norm());
        assert!((&pl.g * &pl.k0 - &pl.y).norm() < 1e-12);
        // k0 is orthogonal to null(G): the minimum-norm solution.
        assert!((v.transpose() * &pl.k0).norm() < 1e-12);
        // Any k = k0 + V k_r makes the pole a root of Eq. 56.
        let k = pl.gains(&DVector::from_vec(vec![0.3, -0.7]));
        let chi = characteristic_value(
            &plant,
            &Gains::from_stacked(&k),
            thesis_delays(),
            pl.poles[0],
        )
        .unwrap();
        assert!(chi.norm() < 1e-12, "{chi}");
    }

    #[test]
    fn bad_pole_requests_are_rejected() {
        let plant = ReceptancePlant::second_order(errata_arm()).unwrap();
        let d = thesis_delays();
        let e = ReceptancePlacement::new(&plant, &[C64::new(1.0, 3.0)], d).unwrap_err();
        assert!(matches!(e, ReceptanceError::PoleNotStable { index: 0, .. }));
        let e = ReceptancePlacement::new(&plant, &[C64::new(-1.0, 3.0), C64::new(-1.0, -3.0)], d)
            .unwrap_err();
        assert_eq!(e, ReceptanceError::RepeatedPole { index: 1, first: 0 });
        let many = [
            C64::new(-1.0, 3.0),
            C64::new(-2.0, 3.0),
            C64::new(-3.0, 0.0),
        ];
        assert_eq!(
            ReceptancePlacement::new(&plant, &many, d).unwrap_err(),
            ReceptanceError::TooManyPoles { count: 5, max: 4 }
        );
        let ol = plant.open_loop_poles()[0];
        let e = ReceptancePlacement::new(&plant, &[ol], d).unwrap_err();
        assert!(matches!(
            e,
            ReceptanceError::PoleIsOpenLoopPole { index: 0, .. }
        ));
        assert_eq!(
            ReceptancePlacement::new(&plant, &[], d).unwrap_err(),
            ReceptanceError::NoPoles
        );
    }
}
