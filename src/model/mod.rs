//! Plant models for model inversion: multibody systems written as the ODEs of thesis Eq. 100,
//!
//! ```text
//! M(z) z'' + b(z, z') = B(z) u,      y = h(z),
//! ```
//!
//! where the *bias* `b = c(z', z) + K(z) z - f(z', z)` collects Coriolis, elastic, dissipative and
//! external forces (gravity, friction), `B` is the `n x m` input matrix (full column rank, `m < n`)
//! and `h` the `m` outputs to be tracked, with Jacobian `H = dh/dz` and the velocity-product term
//! `H'(z, z') z'` of `y'' = H z'' + H' z'`.
//!
//! Every plant implements [`Plant`]; adding a plant is adding one file:
//! [`LinearPlant`] (any size, M, C, K, B and an output matrix), [`FlexibleArm`] (thesis Eq. 131,
//! Table 9, tip output Eq. 134) and [`CranePlant`] (thesis Eq. 126, Table 8, load output Eq. 127); [`VibratoryFeeder`] assembles the
//! thesis's 13-DOF linear test case (Section 6.3.1).
//! Every plant is written so that `z = 0` is a static equilibrium with `u = 0` (the point about which
//! the inversion linearises the output map and the internal dynamics, as the thesis does).

mod crane;
mod crane_plant;
mod feeder;
mod flexible_arm;
mod linear;
mod second_order;
pub mod two_link_arm;

pub use crane::{Crane, Platform};
pub use crane_plant::CranePlant;
pub use feeder::VibratoryFeeder;
pub use flexible_arm::FlexibleArm;
pub use linear::LinearPlant;
pub use second_order::SecondOrder;

use nalgebra::{DMatrix, DVector};

/// Why a plant could not be built from its parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A matrix has the wrong number of rows or columns.
    #[error("{name} must be {rows} x {cols}, is {got_rows} x {got_cols}")]
    Shape {
        /// Which matrix.
        name: &'static str,
        /// Expected rows.
        rows: usize,
        /// Expected columns.
        cols: usize,
        /// Actual rows.
        got_rows: usize,
        /// Actual columns.
        got_cols: usize,
    },
    /// A matrix that must be symmetric is not (largest asymmetry `|a_ij - a_ji|` at `(row, col)`).
    #[error(
        "{name} is not symmetric: entry ({row}, {col}) differs from its transpose by {asymmetry:e}"
    )]
    NotSymmetric {
        /// Which matrix.
        name: &'static str,
        /// Row of the largest asymmetry.
        row: usize,
        /// Column of the largest asymmetry.
        col: usize,
        /// Its size.
        asymmetry: f64,
    },
    /// A matrix holds a NaN or an infinite entry.
    #[error("{name} must hold finite numbers only")]
    NonFinite {
        /// Which matrix.
        name: &'static str,
    },
    /// The mass matrix is not positive definite (Cholesky failed).
    #[error("{name} is not positive definite")]
    NotPositiveDefinite {
        /// Which matrix.
        name: &'static str,
    },
    /// The input matrix does not have full column rank.
    #[error("the input matrix has rank {rank}, it needs full column rank {inputs}")]
    RankDeficientInput {
        /// Numerical rank found.
        rank: usize,
        /// Number of inputs (columns).
        inputs: usize,
    },
    /// The plant is not underactuated or has no input.
    #[error("a plant needs 1 <= inputs < degrees of freedom, has {inputs} inputs and {dofs} degrees of freedom")]
    NotUnderactuated {
        /// Inputs.
        inputs: usize,
        /// Degrees of freedom.
        dofs: usize,
    },
    /// A physical parameter is out of range.
    #[error("parameter {name} = {value} is out of range: {requirement}")]
    Parameter {
        /// Parameter name (wire name).
        name: &'static str,
        /// Value given.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
}

/// A multibody plant `M(z) z'' + b(z, z') = B(z) u`, `y = h(z)` (thesis Eqs. 100-101).
///
/// Methods write into caller-owned buffers so that integrators do not allocate per step.
pub trait Plant: Send + Sync {
    /// Number of degrees of freedom `n`.
    fn dofs(&self) -> usize;
    /// Number of inputs (= number of outputs) `m`.
    fn inputs(&self) -> usize;
    /// Mass matrix `M(z)` (`n x n`, symmetric positive definite).
    fn mass(&self, z: &DVector<f64>, out: &mut DMatrix<f64>);
    /// Bias forces `b(z, z') = c + K z - f` (everything but `M z''` and `B u`).
    fn bias(&self, z: &DVector<f64>, zd: &DVector<f64>, out: &mut DVector<f64>);
    /// [`Plant::mass`] and [`Plant::bias`] at once (a plant overrides it to share the work of
    /// both, e.g. the sines and cosines of its angles).
    fn mass_and_bias(
        &self,
        z: &DVector<f64>,
        zd: &DVector<f64>,
        mass: &mut DMatrix<f64>,
        bias: &mut DVector<f64>,
    ) {
        self.mass(z, mass);
        self.bias(z, zd, bias);
    }
    /// The unactuated rows (2 and 3) of [`Plant::mass_and_bias`] in fixed-size form for a plant of
    /// 4 coordinates partitioned as `z = [q_A; q_U]` (the crane): `[M_UA M_UU]` and `b_U`, all
    /// that Eq. 112 needs, for the internal dynamics' inner loop; `None` (the default) where the
    /// plant has no such form.
    #[allow(clippy::type_complexity)]
    fn unactuated_rows4(&self, _z: &[f64; 4], _zd: &[f64; 4]) -> Option<([[f64; 4]; 2], [f64; 2])> {
        None
    }
    /// The algebraic part of the inversion (thesis Eqs. 113-116) in closed, fixed-size form for a
    /// plant of 4 coordinates and 2 inputs that is already partitioned (`z = [q_A; q_U]`,
    /// `B = [B_A; 0]`): from the reference `y, y', y''` (`y[0..3]`) and the internal state
    /// `q_U, q_U', q_U''` (`qu[0..3]`), the actuated `q_A, q_A', q_A''` and the inputs `u`, from
    /// one sine and cosine per angle. `None` (the default) where the plant has no such form.
    #[allow(clippy::type_complexity)]
    fn invert4(
        &self,
        _y: &[[f64; 2]; 3],
        _qu: &[[f64; 2]; 3],
    ) -> Option<([[f64; 2]; 3], [f64; 2])> {
        None
    }
    /// Input matrix `B(z)` (`n x m`).
    fn input_matrix(&self, z: &DVector<f64>, out: &mut DMatrix<f64>);
    /// Output map `y = h(z)` (`m`).
    fn output(&self, z: &DVector<f64>, out: &mut DVector<f64>);
    /// Output Jacobian `H(z) = dh/dz` (`m x n`).
    fn output_jacobian(&self, z: &DVector<f64>, out: &mut DMatrix<f64>);
    /// The velocity-product term `H'(z, z') z'` of `y'' = H z'' + H' z'` (`m`).
    fn output_jacobian_rate(&self, z: &DVector<f64>, zd: &DVector<f64>, out: &mut DVector<f64>);
    /// Closed-form inverse output map (thesis Eq. 113) for plants whose actuated coordinates are
    /// `z[..m]` already: given `y` and the unactuated entries `z[m..]`, overwrite `z[..m]` (whose
    /// entries on entry are a guess, e.g. the previous solution) so that `h(z) = y`. Returns `false`
    /// when the plant has no closed form or `y` is out of reach; the caller then uses Newton.
    fn inverse_output(&self, _y: &DVector<f64>, _z: &mut DVector<f64>) -> bool {
        false
    }
    /// The constant matrices of a linear plant, which lets solvers precompute everything.
    fn as_linear(&self) -> Option<&LinearPlant> {
        None
    }
    /// Closed-form forward dynamics `z'' = M(z)^{-1} (B(z) u - b(z, z'))`, written into `zdd`
    /// (`n`), for plants whose mass matrix is small enough to invert by formula: the hot path of
    /// the verification and Monte Carlo simulations. Slices, so that a caller can pass the halves
    /// of a state vector without copying them. Returns `false` when the plant has no closed form
    /// (the default): callers then assemble `M`, `b` and `B` and solve. A singular `M` shows as
    /// non-finite values in `zdd`.
    fn acceleration(&self, _z: &[f64], _zd: &[f64], _u: &[f64], _zdd: &mut [f64]) -> bool {
        false
    }
    /// A copy of the plant with its uncertain physical parameters multiplied by factors drawn from
    /// `factor` (one call per parameter, e.g. `1 + 0.05 N(0, 1)`), for the Monte Carlo study of
    /// thesis Section 6.5.4.
    fn perturbed(&self, factor: &mut dyn FnMut() -> f64) -> Box<dyn Plant>;
    /// The parameters that [`Plant::perturbed`] multiplies, in the order in which it calls
    /// `factor`, each with whether the study perturbs it unless told otherwise. Empty (the
    /// default): the parameters are not named and every factor is applied.
    fn uncertain_parameters(&self) -> &'static [UncertainParameter] {
        &[]
    }
}

/// A physical parameter that [`Plant::perturbed`] may perturb.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UncertainParameter {
    /// Its name (the plant's wire field name).
    pub name: &'static str,
    /// Whether a study perturbs it when the caller does not list the parameters itself.
    pub perturbed_by_default: bool,
}

/// The linearisation of a plant about `z = 0, z' = 0` (its static equilibrium):
/// `M0 z'' + C0 z' + K0 z = B0 u`, `y ~ H0 z`.
#[derive(Debug, Clone)]
pub struct Linearization {
    /// Mass matrix at the equilibrium.
    pub mass: DMatrix<f64>,
    /// `db/dz'` at the equilibrium.
    pub damping: DMatrix<f64>,
    /// `db/dz` at the equilibrium.
    pub stiffness: DMatrix<f64>,
    /// Input matrix at the equilibrium.
    pub input: DMatrix<f64>,
    /// Output Jacobian at the equilibrium.
    pub output: DMatrix<f64>,
}

/// Linearise `plant` about `z = 0` (exact for linear plants, central differences otherwise).
pub(crate) fn linearize(plant: &dyn Plant) -> Linearization {
    if let Some(lin) = plant.as_linear() {
        return Linearization {
            mass: lin.mass().clone(),
            damping: lin.damping().clone(),
            stiffness: lin.stiffness().clone(),
            input: lin.input().clone(),
            output: lin.output_matrix().clone(),
        };
    }
    let n = plant.dofs();
    let m = plant.inputs();
    let zero = DVector::zeros(n);
    let mut mass = DMatrix::zeros(n, n);
    plant.mass(&zero, &mut mass);
    let mut input = DMatrix::zeros(n, m);
    plant.input_matrix(&zero, &mut input);
    let mut output = DMatrix::zeros(m, n);
    plant.output_jacobian(&zero, &mut output);
    let mut damping = DMatrix::zeros(n, n);
    let mut stiffness = DMatrix::zeros(n, n);
    let (mut bp, mut bm) = (DVector::zeros(n), DVector::zeros(n));
    let eps = 1e-6;
    for j in 0..n {
        let mut d = DVector::zeros(n);
        d[j] = eps;
        let dm = -d.clone();
        plant.bias(&d, &zero, &mut bp);
        plant.bias(&dm, &zero, &mut bm);
        stiffness.set_column(j, &((&bp - &bm) / (2.0 * eps)));
        plant.bias(&zero, &d, &mut bp);
        plant.bias(&zero, &dm, &mut bm);
        damping.set_column(j, &((&bp - &bm) / (2.0 * eps)));
    }
    Linearization {
        mass,
        damping,
        stiffness,
        input,
        output,
    }
}

/// The first of `parameters` whose value fails `ok`, as a [`ModelError::Parameter`] saying `requirement`.
pub(crate) fn check_parameters(
    parameters: &[(&'static str, f64)],
    ok: impl Fn(f64) -> bool,
    requirement: &'static str,
) -> Result<(), ModelError> {
    match parameters.iter().find(|(_, value)| !ok(*value)) {
        Some(&(name, value)) => Err(ModelError::Parameter {
            name,
            value,
            requirement,
        }),
        None => Ok(()),
    }
}

/// Check that `name` is square `n x n`, symmetric (relative tolerance) and, if `definite`, positive definite.
pub(crate) fn check_symmetric(
    name: &'static str,
    a: &DMatrix<f64>,
    n: usize,
    definite: bool,
) -> Result<(), ModelError> {
    if a.nrows() != n || a.ncols() != n {
        return Err(ModelError::Shape {
            name,
            rows: n,
            cols: n,
            got_rows: a.nrows(),
            got_cols: a.ncols(),
        });
    }
    let scale = a.amax().max(f64::MIN_POSITIVE);
    let mut worst = (0, 0, 0.0);
    for i in 0..n {
        for j in i + 1..n {
            let d = (a[(i, j)] - a[(j, i)]).abs();
            if d > worst.2 {
                worst = (i, j, d);
            }
        }
    }
    if worst.2 > 1e-9 * scale {
        return Err(ModelError::NotSymmetric {
            name,
            row: worst.0,
            col: worst.1,
            asymmetry: worst.2,
        });
    }
    if definite && a.clone().cholesky().is_none() {
        return Err(ModelError::NotPositiveDefinite { name });
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod testing {
    //! Shared checks of the plant contract.
    use super::*;

    /// The unforced plant's state derivative `[z'; -M^{-1} b]` for `x = [z; z']`, by the generic
    /// solve (the reference of the energy tests).
    pub(crate) fn free_motion(plant: &dyn Plant, x: &DVector<f64>) -> DVector<f64> {
        let n = plant.dofs();
        let z: DVector<f64> = x.rows(0, n).into();
        let zd: DVector<f64> = x.rows(n, n).into();
        let mut m = DMatrix::zeros(n, n);
        let mut b = DVector::zeros(n);
        plant.mass(&z, &mut m);
        plant.bias(&z, &zd, &mut b);
        let acc = m.lu().solve(&(-b)).unwrap();
        DVector::from_iterator(2 * n, zd.iter().chain(acc.iter()).copied())
    }

    /// `H` and `H' z'` agree with central differences of `h` along a random-ish state.
    pub(crate) fn check_output_derivatives(plant: &dyn Plant, z: &DVector<f64>, zd: &DVector<f64>) {
        let n = plant.dofs();
        let m = plant.inputs();
        let mut hj = DMatrix::zeros(m, n);
        plant.output_jacobian(z, &mut hj);
        let (mut yp, mut ym) = (DVector::zeros(m), DVector::zeros(m));
        let eps = 1e-6;
        for j in 0..n {
            let mut d = DVector::zeros(n);
            d[j] = eps;
            plant.output(&(z + &d), &mut yp);
            plant.output(&(z - &d), &mut ym);
            let fd = (&yp - &ym) / (2.0 * eps);
            for i in 0..m {
                assert!(
                    (fd[i] - hj[(i, j)]).abs() < 1e-6,
                    "H[{i},{j}] = {} vs {}",
                    hj[(i, j)],
                    fd[i]
                );
            }
        }
        // d/dt (H z') with z'' = 0 is H' z'.
        let (mut hp, mut hm) = (DMatrix::zeros(m, n), DMatrix::zeros(m, n));
        plant.output_jacobian(&(z + zd * eps), &mut hp);
        plant.output_jacobian(&(z - zd * eps), &mut hm);
        let fd = (&hp - &hm) / (2.0 * eps) * zd;
        let mut rate = DVector::zeros(m);
        plant.output_jacobian_rate(z, zd, &mut rate);
        for i in 0..m {
            assert!(
                (fd[i] - rate[i]).abs() < 1e-6 * (1.0 + fd[i].abs()),
                "H'z'[{i}] = {} vs {}",
                rate[i],
                fd[i]
            );
        }
    }

    /// The closed-form inverse output map reproduces `y`.
    pub(crate) fn check_inverse_output(plant: &dyn Plant, z: &DVector<f64>) {
        let m = plant.inputs();
        let mut y = DVector::zeros(m);
        plant.output(z, &mut y);
        let mut w = z.clone();
        for i in 0..m {
            w[i] += 0.05;
        }
        assert!(plant.inverse_output(&y, &mut w), "closed form expected");
        for i in 0..m {
            assert!(
                (w[i] - z[i]).abs() < 1e-9,
                "actuated coordinate {i}: {} vs {}",
                w[i],
                z[i]
            );
        }
    }
}
