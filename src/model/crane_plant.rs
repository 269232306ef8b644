//! The overhead Cartesian crane of thesis Section 6.4 as a [`Plant`]: Eq. 126 (Table 8), output
//! the load position (Eq. 127).
//!
//! Coordinates `z = [x_p, y_p, theta_x, theta_y]`: the platform translations (actuated, forces
//! `u_x, u_y`) and the swing angles, `theta_x` projected on the XZ plane and `theta_y` measured
//! from it. The load is at `(x_p + h sin(theta_x) cos(theta_y), y_p + h sin(theta_y))`.
//!
//! The equations are those of [`super::crane::Crane`]: this type only adapts them to the
//! [`Plant`] trait of the inversion (dynamic vectors, the gravity forces on the left-hand side).

use nalgebra::{DMatrix, DVector, Matrix4, Vector2, Vector4};

use super::crane::{Crane, Platform};
use super::{ModelError, Plant};
use crate::numeric::trig::small_sin_cos;

/// The swing angles `q_U = [theta_x, theta_y]` of a state `z`.
fn swing(z: &DVector<f64>) -> Vector2<f64> {
    Vector2::new(z[2], z[3])
}

/// The crane (SI units): its [`Crane`] parameters and its [`Platform`], kept as the planner's
/// model uses them (no per-call rebuilding). [`Default`] is Table 8 with `g = 9.81`.
#[derive(Debug, Clone, PartialEq)]
pub struct CranePlant {
    crane: Crane,
    platform: Platform,
}

impl Default for CranePlant {
    fn default() -> Self {
        let crane = Crane::table8();
        let platform = crane.platform.unwrap_or(Platform {
            mass: [30.0, 30.0],
            damping: [0.5, 0.5],
        });
        CranePlant { crane, platform }
    }
}

impl CranePlant {
    /// A crane with its platform, checked: length and masses positive, damping and gravity
    /// non-negative (`crane.platform` is replaced by `platform`).
    pub fn new(crane: Crane, platform: Platform) -> Result<Self, ModelError> {
        let p = CranePlant {
            crane: Crane {
                platform: Some(platform),
                ..crane
            },
            platform,
        };
        p.validate()?;
        Ok(p)
    }

    /// The pendulum's parameters (with `platform` set).
    pub fn crane(&self) -> &Crane {
        &self.crane
    }

    /// The platform's masses and damping.
    pub fn platform(&self) -> &Platform {
        &self.platform
    }

    /// Eq. 126's bias with the gravity forces moved to the left-hand side, from `sc`.
    fn bias_sc(&self, sc: [(f64, f64); 2], zd: &DVector<f64>, out: &mut DVector<f64>) {
        let (crane, platform) = (&self.crane, &self.platform);
        let qd = Vector4::new(zd[0], zd[1], zd[2], zd[3]);
        out.copy_from(&(crane.bias_sc(sc, &qd, platform) - crane.gravity_forces_sc(sc)));
    }

    fn validate(&self) -> Result<(), ModelError> {
        let (c, p) = (&self.crane, &self.platform);
        for (name, value) in [
            ("cable_length", c.cable_length),
            ("load_mass", c.load_mass),
            ("platform_mass", p.mass[0]),
            ("platform_mass", p.mass[1]),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ModelError::Parameter {
                    name,
                    value,
                    requirement: "must be positive",
                });
            }
        }
        for (name, value) in [
            ("platform_damping", p.damping[0]),
            ("platform_damping", p.damping[1]),
            ("swing_damping", c.swing_damping),
            ("gravity", c.gravity),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ModelError::Parameter {
                    name,
                    value,
                    requirement: "must be zero or positive",
                });
            }
        }
        Ok(())
    }

    /// Kinetic plus potential energy (for tests of the model's consistency).
    pub fn energy(&self, z: &DVector<f64>, zd: &DVector<f64>) -> f64 {
        let mut m = DMatrix::zeros(4, 4);
        self.mass(z, &mut m);
        0.5 * zd.dot(&(&m * zd))
            - self.crane.load_mass
                * self.crane.gravity
                * self.crane.cable_length
                * z[2].cos()
                * z[3].cos()
    }
}

impl Plant for CranePlant {
    fn dofs(&self) -> usize {
        4
    }
    fn inputs(&self) -> usize {
        2
    }
    fn mass(&self, z: &DVector<f64>, out: &mut DMatrix<f64>) {
        out.copy_from(&self.crane.mass_matrix(&swing(z), &self.platform));
    }
    fn bias(&self, z: &DVector<f64>, zd: &DVector<f64>, out: &mut DVector<f64>) {
        let sc = [z[2].sin_cos(), z[3].sin_cos()];
        self.bias_sc(sc, zd, out);
    }
    /// The mass matrix and the bias from one sine and cosine per swing angle.
    fn mass_and_bias(
        &self,
        z: &DVector<f64>,
        zd: &DVector<f64>,
        mass: &mut DMatrix<f64>,
        bias: &mut DVector<f64>,
    ) {
        let sc = [z[2].sin_cos(), z[3].sin_cos()];
        mass.copy_from(&self.crane.mass_matrix_sc(sc, &self.platform));
        self.bias_sc(sc, zd, bias);
    }
    fn mass_and_bias4(&self, z: &[f64; 4], zd: &[f64; 4]) -> Option<(Matrix4<f64>, Vector4<f64>)> {
        let (crane, platform) = (&self.crane, &self.platform);
        let sc = [z[2].sin_cos(), z[3].sin_cos()];
        let qd = Vector4::new(zd[0], zd[1], zd[2], zd[3]);
        Some((
            crane.mass_matrix_sc(sc, platform),
            crane.bias_sc(sc, &qd, platform) - crane.gravity_forces_sc(sc),
        ))
    }
    /// Eq. 126 solved for the accelerations with fixed-size matrices (the mass matrix is positive
    /// definite: Cholesky), for the verification's hot path; the terms from one sine and cosine per
    /// swing angle ([`small_sin_cos`]: within one ulp of the standard library's).
    fn acceleration(&self, z: &[f64], zd: &[f64], u: &[f64], zdd: &mut [f64]) -> bool {
        let (crane, platform) = (&self.crane, &self.platform);
        let sc = [small_sin_cos(z[2]), small_sin_cos(z[3])];
        let qd = Vector4::new(zd[0], zd[1], zd[2], zd[3]);
        let rhs = Vector4::new(u[0], u[1], 0.0, 0.0) - crane.bias_sc(sc, &qd, platform)
            + crane.gravity_forces_sc(sc);
        match crane.mass_matrix_sc(sc, platform).cholesky() {
            Some(m) => zdd.copy_from_slice(m.solve(&rhs).as_slice()),
            None => zdd.fill(f64::NAN),
        }
        true
    }
    fn input_matrix(&self, _z: &DVector<f64>, out: &mut DMatrix<f64>) {
        out.fill(0.0);
        out[(0, 0)] = 1.0;
        out[(1, 1)] = 1.0;
    }
    fn output(&self, z: &DVector<f64>, out: &mut DVector<f64>) {
        let load = self
            .crane
            .load_position(&Vector2::new(z[0], z[1]), &swing(z));
        out.copy_from(&load);
    }
    fn output_jacobian(&self, z: &DVector<f64>, out: &mut DMatrix<f64>) {
        // y = q_A + g(q_U) (Eq. 145): [I, J_g].
        out.fill(0.0);
        out[(0, 0)] = 1.0;
        out[(1, 1)] = 1.0;
        out.view_mut((0, 2), (2, 2))
            .copy_from(&self.crane.output_jacobian(&swing(z)));
    }
    fn output_jacobian_rate(&self, z: &DVector<f64>, zd: &DVector<f64>, out: &mut DVector<f64>) {
        let gamma = self
            .crane
            .output_centripetal(&swing(z), &Vector2::new(zd[2], zd[3]));
        out.copy_from(&gamma);
    }
    fn inverse_output(&self, y: &DVector<f64>, z: &mut DVector<f64>) -> bool {
        let offset = self.crane.output_offset(&swing(z));
        z[0] = y[0] - offset[0];
        z[1] = y[1] - offset[1];
        true
    }
    /// Load mass, cable length, platform masses and all damping coefficients.
    fn perturbed(&self, factor: &mut dyn FnMut() -> f64) -> Box<dyn Plant> {
        let (mut c, mut p) = (self.crane, self.platform);
        c.load_mass *= factor();
        c.cable_length *= factor();
        p.mass[0] *= factor();
        p.mass[1] *= factor();
        p.damping[0] *= factor();
        p.damping[1] *= factor();
        c.swing_damping *= factor();
        c.platform = Some(p);
        Box::new(CranePlant {
            crane: c,
            platform: p,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::testing;

    #[test]
    fn output_derivatives_and_inverse() {
        let crane = CranePlant::default();
        let z = DVector::from_vec(vec![0.3, -0.2, 0.25, -0.4]);
        let zd = DVector::from_vec(vec![0.5, -0.7, 1.2, 0.8]);
        testing::check_output_derivatives(&crane, &z, &zd);
        testing::check_inverse_output(&crane, &z);
    }

    #[test]
    fn closed_form_acceleration_matches_the_generic_solve() {
        let crane = CranePlant::default();
        let z = DVector::from_vec(vec![0.3, -0.2, 0.25, -0.4]);
        let zd = DVector::from_vec(vec![0.5, -0.7, 1.2, 0.8]);
        let u = [3.0, -2.0];
        let (mut m, mut b) = (DMatrix::zeros(4, 4), DVector::zeros(4));
        crane.mass(&z, &mut m);
        crane.bias(&z, &zd, &mut b);
        let expected = m
            .lu()
            .solve(&(DVector::from_vec(vec![u[0], u[1], 0.0, 0.0]) - b))
            .unwrap();
        let mut zdd = [0.0; 4];
        assert!(crane.acceleration(z.as_slice(), zd.as_slice(), &u, &mut zdd));
        let got = DVector::from_column_slice(&zdd);
        assert!(
            (got - &expected).norm() < 1e-12 * expected.norm(),
            "{expected}"
        );
    }

    #[test]
    fn conserves_energy_without_damping() {
        let d = CranePlant::default();
        let crane = CranePlant::new(
            Crane {
                swing_damping: 0.0,
                ..*d.crane()
            },
            Platform {
                damping: [0.0, 0.0],
                ..*d.platform()
            },
        )
        .unwrap();
        let mut x = DVector::from_vec(vec![0.0, 0.0, 0.5, -0.3, 0.2, -0.1, 0.0, 1.0]);
        let energy = |x: &DVector<f64>| crane.energy(&x.rows(0, 4).into(), &x.rows(4, 4).into());
        let e0 = energy(&x);
        let mut f = |_t: f64, x: &DVector<f64>| {
            let z: DVector<f64> = x.rows(0, 4).into();
            let zd: DVector<f64> = x.rows(4, 4).into();
            let mut m = DMatrix::zeros(4, 4);
            let mut b = DVector::zeros(4);
            crane.mass(&z, &mut m);
            crane.bias(&z, &zd, &mut b);
            let acc = m.lu().solve(&(-b)).unwrap();
            DVector::from_iterator(8, zd.iter().chain(acc.iter()).copied())
        };
        for i in 0..20_000 {
            x = crate::numeric::rk4_step(&mut f, i as f64 * 1e-4, &x, 1e-4);
        }
        let e1 = energy(&x);
        assert!((e1 - e0).abs() < 1e-8 * e0.abs(), "energy {e0} -> {e1}");
    }
}
