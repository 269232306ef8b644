//! The linear model of the controller: the plant linearised at its static equilibrium (thesis
//! Eqs. 2-4), discretised by zero-order hold (Eq. 5), and the embedded integrator (Eqs. 6-11).

use nalgebra::{Complex, DMatrix};

use super::MpcError;
use crate::model::Linearization;

/// Continuous (Eq. 3-4) and zero-order-hold discrete (Eq. 5) state-space model of the plant,
/// state `x = [theta; theta']`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteModel {
    /// `A_c` (`2n x 2n`).
    pub a_c: DMatrix<f64>,
    /// `B_c` (`2n x n_in`).
    pub b_c: DMatrix<f64>,
    /// `C_c` (`n_out x 2n`).
    pub c_c: DMatrix<f64>,
    /// `A_d = e^{A_c T}`.
    pub a_d: DMatrix<f64>,
    /// `B_d = ∫_0^T e^{A_c s} ds B_c`.
    pub b_d: DMatrix<f64>,
    /// `C_d = C_c`.
    pub c_d: DMatrix<f64>,
    /// Sample time `T` (s).
    pub sample_time: f64,
}

/// The augmented model of Eq. 10-11: state `[Δx_d; y_d]`, input `Δu`, output `y_d`.
#[derive(Debug, Clone, PartialEq)]
pub struct Augmented {
    /// `A = [A_d 0; C_d A_d I]`.
    pub a: DMatrix<f64>,
    /// `B = [B_d; C_d B_d]`.
    pub b: DMatrix<f64>,
    /// `C = [0 I]`.
    pub c: DMatrix<f64>,
}

impl DiscreteModel {
    /// Eq. 4 from `M_e, D_e, K_e, P` and the output Jacobian, then the exact ZOH: the matrix
    /// exponential of `[A_c B_c; 0 0] T` is `[A_d B_d; 0 I]`.
    pub fn from_linearization(lin: &Linearization, sample_time: f64) -> Result<Self, MpcError> {
        let n = lin.mass.nrows();
        let m = lin.input.ncols();
        let p = lin.output.nrows();
        let minv = lin
            .mass
            .clone()
            .try_inverse()
            .ok_or_else(|| MpcError::setting("plant", "the mass matrix is singular"))?;
        let mut a_c = DMatrix::zeros(2 * n, 2 * n);
        a_c.view_mut((0, n), (n, n)).fill_with_identity();
        a_c.view_mut((n, 0), (n, n))
            .copy_from(&(-&minv * &lin.stiffness));
        a_c.view_mut((n, n), (n, n))
            .copy_from(&(-&minv * &lin.damping));
        let mut b_c = DMatrix::zeros(2 * n, m);
        b_c.view_mut((n, 0), (n, m))
            .copy_from(&(&minv * &lin.input));
        let mut c_c = DMatrix::zeros(p, 2 * n);
        c_c.view_mut((0, 0), (p, n)).copy_from(&lin.output);
        Self::from_continuous(a_c, b_c, c_c, sample_time)
    }

    /// ZOH discretisation of a continuous model.
    pub fn from_continuous(
        a_c: DMatrix<f64>,
        b_c: DMatrix<f64>,
        c_c: DMatrix<f64>,
        sample_time: f64,
    ) -> Result<Self, MpcError> {
        let ns = a_c.nrows();
        let m = b_c.ncols();
        let mut big = DMatrix::zeros(ns + m, ns + m);
        big.view_mut((0, 0), (ns, ns))
            .copy_from(&(&a_c * sample_time));
        big.view_mut((0, ns), (ns, m))
            .copy_from(&(&b_c * sample_time));
        let e = big.exp();
        if e.iter().any(|v| !v.is_finite()) {
            return Err(MpcError::setting(
                "sample_time",
                "the discretisation overflows (sample time too long for the plant)",
            ));
        }
        let a_d = e.view((0, 0), (ns, ns)).into_owned();
        let b_d = e.view((0, ns), (ns, m)).into_owned();
        Ok(DiscreteModel {
            c_d: c_c.clone(),
            a_c,
            b_c,
            c_c,
            a_d,
            b_d,
            sample_time,
        })
    }

    /// Number of states `2n`.
    pub fn states(&self) -> usize {
        self.a_d.nrows()
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.b_d.ncols()
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.c_d.nrows()
    }

    /// Eigenvalues of `A_c` (rad/s).
    pub fn continuous_poles(&self) -> Vec<Complex<f64>> {
        sorted(crate::numeric::eigenvalues_or_nan(self.a_c.clone()))
    }

    /// Transmission zeros of `(A_c, B_c, C_c)` for square plants with a uniform relative degree
    /// `r` (`D_r = C A^{r-1} B` invertible): the eigenvalues of `A − B D_r⁻¹ C A^r` without the
    /// `r · n_out` eigenvalues at the origin that the output chain contributes. Empty when the
    /// plant is not square or has no uniform relative degree.
    pub fn continuous_zeros(&self) -> Vec<Complex<f64>> {
        let (a, b, c) = (&self.a_c, &self.b_c, &self.c_c);
        let ns = a.nrows();
        let m = b.ncols();
        if c.nrows() != m {
            return Vec::new();
        }
        let mut ca = c.clone(); // C A^{r-1}
        for r in 1..=ns {
            let d = &ca * b;
            let scale = (ca.amax() * b.amax()).max(f64::MIN_POSITIVE);
            let svd = d.clone().svd(false, false);
            let smin = svd.singular_values.min();
            if smin > 1e-9 * scale {
                let Some(dinv) = d.try_inverse() else {
                    return Vec::new();
                };
                let car = &ca * a;
                let az = a - b * dinv * car;
                let mut eig: Vec<Complex<f64>> = crate::numeric::eigenvalues_or_nan(az);
                eig.sort_by(|x, y| x.norm().total_cmp(&y.norm()));
                let drop = (r * m).min(eig.len());
                return sorted(eig.split_off(drop));
            }
            ca = &ca * a;
        }
        Vec::new()
    }

    /// The embedded-integrator model of Eq. 10.
    pub fn augmented(&self) -> Augmented {
        let ns = self.states();
        let m = self.inputs();
        let p = self.outputs();
        let na = ns + p;
        let mut a = DMatrix::zeros(na, na);
        a.view_mut((0, 0), (ns, ns)).copy_from(&self.a_d);
        a.view_mut((ns, 0), (p, ns))
            .copy_from(&(&self.c_d * &self.a_d));
        a.view_mut((ns, ns), (p, p)).fill_with_identity();
        let mut b = DMatrix::zeros(na, m);
        b.view_mut((0, 0), (ns, m)).copy_from(&self.b_d);
        b.view_mut((ns, 0), (p, m))
            .copy_from(&(&self.c_d * &self.b_d));
        let mut c = DMatrix::zeros(p, na);
        c.view_mut((0, ns), (p, p)).fill_with_identity();
        Augmented { a, b, c }
    }
}

/// Sort by real part, then imaginary part (stable output for responses and tests).
pub(crate) fn sorted(mut v: Vec<Complex<f64>>) -> Vec<Complex<f64>> {
    v.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{linearize, two_link_arm::TwoLinkArm};

    fn arm_model() -> DiscreteModel {
        DiscreteModel::from_linearization(&linearize(&TwoLinkArm::default()), 1e-3).unwrap()
    }

    /// Golden case of Section 2.4 (Fig. 2): poles -0.761 ± 7.596j and -0.949 ± 39.434j, the tip
    /// zero in the right half-plane near +67.2 rad/s.
    #[test]
    fn arm_poles_and_zeros_fig_2() {
        let m = arm_model();
        let poles = m.continuous_poles();
        let want = [(-0.949, 39.434), (-0.761, 7.596)];
        for (re, im) in want {
            assert!(
                poles
                    .iter()
                    .any(|p| (p.re - re).abs() < 5e-3 && (p.im.abs() - im).abs() < 5e-3),
                "pole {re} ± {im}j missing from {poles:?}"
            );
        }
        let zeros = m.continuous_zeros();
        assert_eq!(zeros.len(), 2, "{zeros:?}");
        let rhp: Vec<_> = zeros.iter().filter(|z| z.re > 0.0).collect();
        assert_eq!(rhp.len(), 1, "{zeros:?}");
        assert!(
            (rhp[0].re - 67.2).abs() < 0.2 && rhp[0].im.abs() < 1e-6,
            "{zeros:?}"
        );
    }

    /// The ZOH model reproduces the continuous step response at the samples (independent check by
    /// fine RK4 integration of `x' = A_c x + B_c u`).
    #[test]
    fn zoh_matches_integration() {
        let m = arm_model();
        let mut xd = nalgebra::DVector::zeros(4);
        let mut xc = nalgebra::DVector::zeros(4);
        let u = nalgebra::DVector::from_element(1, 0.05);
        let h = 1e-5;
        for _ in 0..50 {
            xd = &m.a_d * &xd + &m.b_d * &u;
            for _ in 0..100 {
                let f = |x: &nalgebra::DVector<f64>| &m.a_c * x + &m.b_c * &u;
                let k1 = f(&xc);
                let k2 = f(&(&xc + &k1 * (h / 2.0)));
                let k3 = f(&(&xc + &k2 * (h / 2.0)));
                let k4 = f(&(&xc + &k3 * h));
                xc += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            }
        }
        assert!(
            (&xd - &xc).amax() < 1e-12 * (1.0 + xc.amax()) + 1e-13,
            "{xd} vs {xc}"
        );
    }

    /// The augmented model of Eq. 10 propagates `[Δx_d; y]` consistently with the plain model.
    #[test]
    fn augmented_model_is_eq_10() {
        let m = arm_model();
        let aug = m.augmented();
        let x0 = nalgebra::DVector::from_row_slice(&[0.01, -0.02, 0.3, 0.1]);
        let u0 = 0.02;
        let du = -0.01;
        let x1 = &m.a_d * &x0 + &m.b_d * u0;
        let x2 = &m.a_d * &x1 + &m.b_d * (u0 + du);
        let mut xa = nalgebra::DVector::zeros(5);
        xa.rows_mut(0, 4).copy_from(&(&x1 - &x0));
        xa[4] = (&m.c_d * &x1)[0];
        let next = &aug.a * &xa + &aug.b * du;
        assert!((next.rows(0, 4) - (&x2 - &x1)).amax() < 1e-15);
        assert!((next[4] - (&m.c_d * &x2)[0]).abs() < 1e-15);
        assert!(((&aug.c * &next)[0] - next[4]).abs() == 0.0);
    }
}
