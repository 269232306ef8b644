//! `M q'' + C q' + K q = B u` with constant, validated matrices: the one second-order system type
//! of tiptrack, behind both the inversion's [`crate::model::LinearPlant`] (which adds an output
//! map and requires underactuation) and the receptance method's
//! [`crate::receptance::SecondOrderSystem`] (one input column, Eq. 50).

use nalgebra::{DMatrix, DVector};

use super::{check_symmetric, ModelError};

/// Validated matrices of `M q'' + C q' + K q = B u`: `M` symmetric positive definite, `C` and `K`
/// square of the same size (symmetry is not required of them: gyroscopic or circulatory terms
/// are allowed), `B` with one row per coordinate, every entry finite.
#[derive(Debug, Clone, PartialEq)]
pub struct SecondOrder {
    mass: DMatrix<f64>,
    damping: DMatrix<f64>,
    stiffness: DMatrix<f64>,
    input: DMatrix<f64>,
}

impl SecondOrder {
    /// Check shapes, finiteness, and the symmetry and definiteness of `mass` (in that order for
    /// each matrix: mass, damping, stiffness, input).
    pub fn new(
        mass: DMatrix<f64>,
        damping: DMatrix<f64>,
        stiffness: DMatrix<f64>,
        input: DMatrix<f64>,
    ) -> Result<Self, ModelError> {
        let n = mass.nrows();
        for (name, a, cols) in [
            ("mass", &mass, n),
            ("damping", &damping, n),
            ("stiffness", &stiffness, n),
            ("input", &input, input.ncols()),
        ] {
            if a.nrows() != n || a.ncols() != cols {
                return Err(ModelError::Shape {
                    name,
                    rows: n,
                    cols,
                    got_rows: a.nrows(),
                    got_cols: a.ncols(),
                });
            }
            if a.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::NonFinite { name });
            }
        }
        check_symmetric("mass", &mass, n, true)?;
        Ok(SecondOrder {
            mass,
            damping,
            stiffness,
            input,
        })
    }

    /// Number of coordinates `n`.
    pub fn dofs(&self) -> usize {
        self.mass.nrows()
    }
    /// Number of inputs `m` (columns of `B`).
    pub fn inputs(&self) -> usize {
        self.input.ncols()
    }
    /// `M`.
    pub fn mass(&self) -> &DMatrix<f64> {
        &self.mass
    }
    /// `C`.
    pub fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
    /// `K`.
    pub fn stiffness(&self) -> &DMatrix<f64> {
        &self.stiffness
    }
    /// `B` (`n x m`).
    pub fn input(&self) -> &DMatrix<f64> {
        &self.input
    }

    /// The first-order form `x' = A x + E u` of the state `x = [q; q']`:
    /// `A = [0 I; -M^-1 K  -M^-1 C]`, `E = [0; M^-1 B]` (by the Cholesky factor of `M`).
    pub(crate) fn first_order(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let n = self.dofs();
        let m = self.inputs();
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        let mut e = DMatrix::zeros(2 * n, m);
        a.view_mut((0, n), (n, n)).fill_with_identity();
        // `new` checked that M is positive definite, so the factor exists; should rounding
        // ever say otherwise, LU (which also exists for an SPD matrix) takes over.
        let (minv_k, minv_c, minv_b) = match self.mass.clone().cholesky() {
            Some(chol) => (
                chol.solve(&self.stiffness),
                chol.solve(&self.damping),
                chol.solve(&self.input),
            ),
            None => {
                let lu = self.mass.clone().lu();
                let solve = |b: &DMatrix<f64>| lu.solve(b).unwrap_or_else(|| b * f64::NAN);
                (
                    solve(&self.stiffness),
                    solve(&self.damping),
                    solve(&self.input),
                )
            }
        };
        a.view_mut((n, 0), (n, n)).copy_from(&(-minv_k));
        a.view_mut((n, n), (n, n)).copy_from(&(-minv_c));
        e.view_mut((n, 0), (n, m)).copy_from(&minv_b);
        (a, e)
    }

    /// A copy with `M`, `C` and `K` perturbed entry by entry, symmetrically (one call of `factor`
    /// for `(i, j)` and `(j, i)`, nonzero entries only), `B` kept. If the perturbed mass matrix
    /// is not positive definite, the nominal one is kept.
    pub(crate) fn perturbed(&self, factor: &mut dyn FnMut() -> f64) -> SecondOrder {
        let mut p = self.clone();
        for a in [&mut p.mass, &mut p.damping, &mut p.stiffness] {
            let n = a.nrows();
            for i in 0..n {
                for j in i..n {
                    if a[(i, j)] != 0.0 || a[(j, i)] != 0.0 {
                        let f = factor();
                        a[(i, j)] *= f;
                        if j != i {
                            a[(j, i)] *= f;
                        }
                    }
                }
            }
        }
        if p.mass.clone().cholesky().is_none() {
            p.mass = self.mass.clone();
        }
        p
    }

    /// `(s^2 M + s C + K)^-1 B` column `j` at a complex `s`; `None` where the matrix is singular.
    pub fn receptance(
        &self,
        s: nalgebra::Complex<f64>,
        j: usize,
    ) -> Option<DVector<nalgebra::Complex<f64>>> {
        use nalgebra::Complex;
        let n = self.dofs();
        if j >= self.inputs() {
            return None;
        }
        let z = DMatrix::from_fn(n, n, |r, c| {
            s * s * self.mass[(r, c)]
                + s * self.damping[(r, c)]
                + Complex::new(self.stiffness[(r, c)], 0.0)
        });
        let b = DVector::from_fn(n, |r, _| Complex::new(self.input[(r, j)], 0.0));
        z.lu()
            .solve(&b)
            .filter(|r| r.iter().all(|v| v.re.is_finite() && v.im.is_finite()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{dmatrix, Complex};

    fn two_mass() -> SecondOrder {
        SecondOrder::new(
            dmatrix![2.0, 0.5; 0.5, 1.0],
            dmatrix![0.1, 0.0; 0.0, 0.2],
            dmatrix![3.0, -1.0; -1.0, 1.0],
            dmatrix![1.0; 0.0],
        )
        .unwrap()
    }

    #[test]
    fn rejects_each_kind_of_bad_matrix() {
        let s = two_mass();
        let with = |mass: DMatrix<f64>, input: DMatrix<f64>| {
            SecondOrder::new(mass, s.damping.clone(), s.stiffness.clone(), input)
        };
        assert!(matches!(
            with(dmatrix![1.0, 0.2; 0.0, 1.0], s.input.clone()),
            Err(ModelError::NotSymmetric { row: 0, col: 1, .. })
        ));
        assert!(matches!(
            with(dmatrix![1.0, 2.0; 2.0, 1.0], s.input.clone()),
            Err(ModelError::NotPositiveDefinite { name: "mass" })
        ));
        assert!(matches!(
            with(s.mass.clone(), dmatrix![1.0; f64::NAN]),
            Err(ModelError::NonFinite { name: "input" })
        ));
        assert!(matches!(
            with(s.mass.clone(), dmatrix![1.0, 0.0, 1.0]),
            Err(ModelError::Shape { name: "input", .. })
        ));
        assert!(matches!(
            SecondOrder::new(
                s.mass.clone(),
                DMatrix::zeros(3, 3),
                s.stiffness.clone(),
                s.input.clone()
            ),
            Err(ModelError::Shape {
                name: "damping",
                ..
            })
        ));
    }

    #[test]
    fn first_order_form_and_receptance_agree() {
        // (s I - A)^-1 E, top half, is the receptance (s^2 M + s C + K)^-1 B.
        let s = two_mass();
        let (a, e) = s.first_order();
        let p = Complex::new(-0.3, 2.0);
        let si_a = DMatrix::from_fn(4, 4, |i, j| {
            Complex::new(if i == j { 1.0 } else { 0.0 }, 0.0) * p - Complex::new(a[(i, j)], 0.0)
        });
        let x = si_a.lu().solve(&e.map(|v| Complex::new(v, 0.0))).unwrap();
        let r = s.receptance(p, 0).unwrap();
        for i in 0..2 {
            assert!((x[(i, 0)] - r[i]).norm() < 1e-12);
        }
        assert!(s.receptance(p, 1).is_none());
    }

    #[test]
    fn perturbation_is_symmetric_and_keeps_the_input() {
        let s = two_mass();
        let mut k = 0.0;
        let p = s.perturbed(&mut || {
            k += 1.0;
            1.0 + 0.01 * k
        });
        assert_eq!(p.mass[(0, 1)], p.mass[(1, 0)]);
        assert_ne!(p.mass, s.mass);
        assert_eq!(p.input, s.input);
        // A perturbation that makes M indefinite keeps the nominal M.
        let q = s.perturbed(&mut || -1.0);
        assert_eq!(q.mass, s.mass);
        assert_eq!(q.stiffness, -&s.stiffness);
    }
}
