//! Linear second-order plant `M z'' + C z' + K z = B u`, `y = H z` (thesis Eq. 118), any size.

use nalgebra::{DMatrix, DVector};

use super::{ModelError, Plant, SecondOrder};

/// A linear plant of any size with constant matrices (the thesis's vibratory feeder is one): a
/// [`SecondOrder`] system with an output map `y = H z`.
#[derive(Debug, Clone)]
pub struct LinearPlant {
    system: SecondOrder,
    output: DMatrix<f64>,
}

impl LinearPlant {
    /// Validates the matrices: those of [`SecondOrder::new`] (`M` symmetric positive definite,
    /// `C` and `K` square, everything finite), `B` `n x m` with full column rank and
    /// `1 <= m < n`, `H` `m x n`.
    pub fn new(
        mass: DMatrix<f64>,
        damping: DMatrix<f64>,
        stiffness: DMatrix<f64>,
        input: DMatrix<f64>,
        output: DMatrix<f64>,
    ) -> Result<Self, ModelError> {
        LinearPlant::from_system(SecondOrder::new(mass, damping, stiffness, input)?, output)
    }

    /// A plant from a validated system and its output matrix.
    pub(crate) fn from_system(
        system: SecondOrder,
        output: DMatrix<f64>,
    ) -> Result<Self, ModelError> {
        let (n, m) = (system.dofs(), system.inputs());
        if m == 0 || m >= n {
            return Err(ModelError::NotUnderactuated { inputs: m, dofs: n });
        }
        let input = system.input();
        let rank = input.rank(1e-10 * input.amax().max(f64::MIN_POSITIVE));
        if rank < m {
            return Err(ModelError::RankDeficientInput { rank, inputs: m });
        }
        if output.nrows() != m || output.ncols() != n {
            return Err(ModelError::Shape {
                name: "output",
                rows: m,
                cols: n,
                got_rows: output.nrows(),
                got_cols: output.ncols(),
            });
        }
        if output.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::NonFinite { name: "output" });
        }
        Ok(LinearPlant { system, output })
    }

    /// The second-order system `M z'' + C z' + K z = B u`.
    pub fn system(&self) -> &SecondOrder {
        &self.system
    }
    /// `M`.
    pub fn mass(&self) -> &DMatrix<f64> {
        self.system.mass()
    }
    /// `C`.
    pub fn damping(&self) -> &DMatrix<f64> {
        self.system.damping()
    }
    /// `K`.
    pub fn stiffness(&self) -> &DMatrix<f64> {
        self.system.stiffness()
    }
    /// `B`.
    pub fn input(&self) -> &DMatrix<f64> {
        self.system.input()
    }
    /// `H` of `y = H z`.
    pub fn output_matrix(&self) -> &DMatrix<f64> {
        &self.output
    }
}

impl Plant for LinearPlant {
    fn dofs(&self) -> usize {
        self.system.dofs()
    }
    fn inputs(&self) -> usize {
        self.system.inputs()
    }
    fn mass(&self, _z: &DVector<f64>, out: &mut DMatrix<f64>) {
        out.copy_from(self.system.mass());
    }
    fn bias(&self, z: &DVector<f64>, zd: &DVector<f64>, out: &mut DVector<f64>) {
        out.gemv(1.0, self.system.stiffness(), z, 0.0);
        out.gemv(1.0, self.system.damping(), zd, 1.0);
    }
    fn input_matrix(&self, _z: &DVector<f64>, out: &mut DMatrix<f64>) {
        out.copy_from(self.system.input());
    }
    fn output(&self, z: &DVector<f64>, out: &mut DVector<f64>) {
        out.gemv(1.0, &self.output, z, 0.0);
    }
    fn output_jacobian(&self, _z: &DVector<f64>, out: &mut DMatrix<f64>) {
        out.copy_from(&self.output);
    }
    fn output_jacobian_rate(&self, _z: &DVector<f64>, _zd: &DVector<f64>, out: &mut DVector<f64>) {
        out.fill(0.0);
    }
    fn as_linear(&self) -> Option<&LinearPlant> {
        Some(self)
    }
    /// Perturbs `M`, `C` and `K` entry by entry, symmetrically (the same factor for `(i, j)` and
    /// `(j, i)`), and keeps `B` and `H` (they describe where actuators and sensors are, not physics).
    /// If the perturbed mass matrix is not positive definite, the nominal one is kept.
    fn perturbed(&self, factor: &mut dyn FnMut() -> f64) -> Box<dyn Plant> {
        Box::new(LinearPlant {
            system: self.system.perturbed(factor),
            output: self.output.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[allow(clippy::type_complexity)]
    fn two_mass() -> (
        DMatrix<f64>,
        DMatrix<f64>,
        DMatrix<f64>,
        DMatrix<f64>,
        DMatrix<f64>,
    ) {
        (
            DMatrix::identity(2, 2),
            DMatrix::from_row_slice(2, 2, &[0.1, 0.0, 0.0, 0.1]),
            DMatrix::from_row_slice(2, 2, &[2.0, -1.0, -1.0, 1.0]),
            DMatrix::from_row_slice(2, 1, &[1.0, 0.0]),
            DMatrix::from_row_slice(1, 2, &[0.0, 1.0]),
        )
    }

    #[test]
    fn rejects_bad_matrices() {
        let (m, c, k, b, h) = two_mass();
        assert!(LinearPlant::new(m.clone(), c.clone(), k.clone(), b.clone(), h.clone()).is_ok());
        let asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
        assert!(matches!(
            LinearPlant::new(asym, c.clone(), k.clone(), b.clone(), h.clone()),
            Err(ModelError::NotSymmetric { row: 0, col: 1, .. })
        ));
        let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(matches!(
            LinearPlant::new(indefinite, c.clone(), k.clone(), b.clone(), h.clone()),
            Err(ModelError::NotPositiveDefinite { .. })
        ));
        assert!(matches!(
            LinearPlant::new(
                m.clone(),
                c.clone(),
                k.clone(),
                DMatrix::zeros(2, 1),
                h.clone()
            ),
            Err(ModelError::RankDeficientInput { rank: 0, inputs: 1 })
        ));
        assert!(matches!(
            LinearPlant::new(
                m.clone(),
                c.clone(),
                k.clone(),
                b.clone(),
                DMatrix::zeros(2, 2)
            ),
            Err(ModelError::Shape { name: "output", .. })
        ));
        assert!(matches!(
            LinearPlant::new(m, c, k, DMatrix::identity(2, 2), h),
            Err(ModelError::NotUnderactuated { .. })
        ));
    }

    #[test]
    fn bias_is_cz_plus_kz() {
        let (m, c, k, b, h) = two_mass();
        let p = LinearPlant::new(m, c.clone(), k.clone(), b, h).unwrap();
        let z = DVector::from_vec(vec![0.3, -0.2]);
        let zd = DVector::from_vec(vec![1.0, 2.0]);
        let mut out = DVector::zeros(2);
        p.bias(&z, &zd, &mut out);
        assert!((out - (&k * &z + &c * &zd)).norm() < 1e-14);
        super::super::testing::check_output_derivatives(&p, &z, &zd);
    }
}
