//! The overhead Cartesian crane of thesis Section 6.4 as a [`Plant`]: Eq. 126 (Table 8), output
//! the load position (Eq. 127).
//!
//! Coordinates `z = [x_p, y_p, theta_x, theta_y]`: the platform translations (actuated, forces
//! `u_x, u_y`) and the swing angles, `theta_x` projected on the XZ plane and `theta_y` measured
//! from it. The load is at `(x_p + h sin(theta_x) cos(theta_y), y_p + h sin(theta_y))`.
//!
//! The equations are those of [`super::crane::Crane`]: this type only adapts them to the
//! [`Plant`] trait of the inversion (dynamic vectors, the gravity forces on the left-hand side).

use nalgebra::{DMatrix, DVector, Vector2, Vector4};

use super::crane::{Crane, Platform};
use super::{check_parameters, ModelError, Plant};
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
        let positive = [
            ("cable_length", c.cable_length),
            ("load_mass", c.load_mass),
            ("platform_mass", p.mass[0]),
            ("platform_mass", p.mass[1]),
        ];
        check_parameters(&positive, |v| v.is_finite() && v > 0.0, "must be positive")?;
        let non_negative = [
            ("platform_damping", p.damping[0]),
            ("platform_damping", p.damping[1]),
            ("swing_damping", c.swing_damping),
            ("gravity", c.gravity),
        ];
        check_parameters(
            &non_negative,
            |v| v.is_finite() && v >= 0.0,
            "must be zero or positive",
        )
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
    /// The swing rows of Eq. 126 (`Crane::swing_mass_rows_sc`, `C_U - F_U` from
    /// `Crane::swing_bias_sc` and `Crane::swing_gravity_sc`), without the platform rows that
    /// Eq. 112 does not read; the same functions build the full model, so the same bits.
    fn unactuated_rows4(&self, z: &[f64; 4], zd: &[f64; 4]) -> Option<([[f64; 4]; 2], [f64; 2])> {
        let crane = &self.crane;
        let sc = [small_sin_cos(z[2]), small_sin_cos(z[3])];
        let c = crane.swing_bias_sc(sc, zd[2], zd[3]);
        let f = crane.swing_gravity_sc(sc);
        Some((crane.swing_mass_rows_sc(sc), [c[0] - f[0], c[1] - f[1]]))
    }
    /// Eqs. 113-116 for the crane, whose output is `y = q_A + g(q_U)` (Eq. 145) and `B_A = I`:
    /// `q_A = y - g(q_U)`, `q_A' = y' - J_g q_U'`, `q_A'' = y'' - J_g q_U'' - gamma_g` (Eq. 147),
    /// `u = M_A q'' + b_A` (Eq. 153), from one `small_sin_cos` per swing angle.
    #[allow(clippy::type_complexity)]
    fn invert4(&self, y: &[[f64; 2]; 3], qu: &[[f64; 2]; 3]) -> Option<([[f64; 2]; 3], [f64; 2])> {
        let (crane, platform) = (&self.crane, &self.platform);
        let h = crane.cable_length;
        let sc @ [(sx, cx), (sy, cy)] = [small_sin_cos(qu[0][0]), small_sin_cos(qu[0][1])];
        let [_, [wx, wy], acc] = *qu;
        // J_g = h [[cx cy, -sx sy], [0, cy]]; gamma_g = J_g' q_U'.
        let j = [[h * (cx * cy), h * (-sx * sy)], [0.0, h * cy]];
        let gamma = [
            h * (-sx * cy * wx * wx - 2.0 * cx * sy * wx * wy - sx * cy * wy * wy),
            h * (-sy * wy * wy),
        ];
        let jv = |v: [f64; 2]| {
            [
                j[0][0] * v[0] + j[0][1] * v[1],
                j[1][0] * v[0] + j[1][1] * v[1],
            ]
        };
        let (jw, ja) = (jv([wx, wy]), jv(acc));
        let qa = [y[0][0] - h * (sx * cy), y[0][1] - h * sy];
        let qad = [y[1][0] - jw[0], y[1][1] - jw[1]];
        let qadd = [(y[2][0] - gamma[0]) - ja[0], (y[2][1] - gamma[1]) - ja[1]];
        let qd = Vector4::new(qad[0], qad[1], wx, wy);
        let mm = crane.mass_matrix_sc(sc, platform);
        let b = crane.bias_sc(sc, &qd, platform);
        let qdd = [qadd[0], qadd[1], acc[0], acc[1]];
        let u = std::array::from_fn(|i| {
            b[i] + (mm[(i, 0)] * qdd[0]
                + mm[(i, 1)] * qdd[1]
                + mm[(i, 2)] * qdd[2]
                + mm[(i, 3)] * qdd[3])
        });
        Some(([qa, qad, qadd], u))
    }
    /// Eq. 126 solved for the accelerations in closed form, for the verification's hot path:
    /// the swing rows eliminated (`M_UU` is diagonal), then the platform's 2 x 2 Schur complement
    /// `M_AA - M_AU M_UU^{-1} M_UA` solved by Cramer's rule; the terms from one sine and cosine
    /// per swing angle (`small_sin_cos`: within one ulp of the standard library's). A cable at
    /// `theta_y = 90 deg` (`M` singular) gives non-finite values.
    fn acceleration(&self, z: &[f64], zd: &[f64], u: &[f64], zdd: &mut [f64]) -> bool {
        let (crane, platform) = (&self.crane, &self.platform);
        let (m, h) = (crane.load_mass, crane.cable_length);
        let sc @ [(sx, cx), (sy, cy)] = [small_sin_cos(z[2]), small_sin_cos(z[3])];
        let qd = Vector4::new(zd[0], zd[1], zd[2], zd[3]);
        let r = crane.gravity_forces_sc(sc) - crane.bias_sc(sc, &qd, platform);
        let r = [u[0] + r[0], u[1] + r[1], r[2], r[3]];
        // M = [[mx, 0, a, b], [0, my, 0, c], [a, 0, d, 0], [b, c, 0, e]] (Eq. 126).
        let (a, b, c) = (m * h * cx * cy, -m * h * sx * sy, m * h * cy);
        // Three divisions: 1 / d, 1 / e and 1 / det.
        let (inv_d, inv_e) = (1.0 / (m * h * h * cy * cy), 1.0 / (m * h * h));
        let (ad, be, ce) = (a * inv_d, b * inv_e, c * inv_e);
        let s00 = platform.mass[0] + m - a * ad - b * be;
        let s01 = -b * ce;
        let s11 = platform.mass[1] + m - c * ce;
        let g0 = r[0] - ad * r[2] - be * r[3];
        let g1 = r[1] - ce * r[3];
        let inv_det = 1.0 / (s00 * s11 - s01 * s01);
        let x0 = (g0 * s11 - s01 * g1) * inv_det;
        let x1 = (s00 * g1 - s01 * g0) * inv_det;
        zdd[0] = x0;
        zdd[1] = x1;
        zdd[2] = (r[2] - a * x0) * inv_d;
        zdd[3] = (r[3] - b * x0 - c * x1) * inv_e;
        true
    }
    fn input_matrix(&self, _z: &DVector<f64>, out: &mut DMatrix<f64>) {
        out.fill(0.0);
        out[(0, 0)] = 1.0;
        out[(1, 1)] = 1.0;
    }
    /// The load position (Eq. 142) from one `small_sin_cos` per swing angle (the verification
    /// measures it at every step).
    fn output(&self, z: &DVector<f64>, out: &mut DVector<f64>) {
        let h = self.crane.cable_length;
        let ((sx, _), (sy, cy)) = (small_sin_cos(z[2]), small_sin_cos(z[3]));
        out[0] = z[0] + h * (sx * cy);
        out[1] = z[1] + h * sy;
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

    /// The swing rows written out are the full model's rows, to the bit, over a grid of states
    /// (the feedforward's results must not move when the inner loop reads only these rows).
    #[test]
    fn unactuated_rows_are_the_full_models_rows_to_the_bit() {
        let plant = CranePlant::default();
        let (crane, platform) = (plant.crane(), &plant.platform);
        for (k, &(tx, ty)) in [(0.0, 0.0), (0.3, -0.2), (-0.71, 0.74), (1e-9, -3e-5)]
            .iter()
            .enumerate()
        {
            let z = [0.4, -0.1, tx, ty];
            let zd = [0.5, -0.7, 1.2 - k as f64, 0.8 * k as f64];
            let sc = [small_sin_cos(z[2]), small_sin_cos(z[3])];
            let qd = Vector4::new(zd[0], zd[1], zd[2], zd[3]);
            let mm = crane.mass_matrix_sc(sc, platform);
            let b = crane.bias_sc(sc, &qd, platform) - crane.gravity_forces_sc(sc);
            let (rows, bias) = plant.unactuated_rows4(&z, &zd).unwrap();
            for i in 0..2 {
                for j in 0..4 {
                    assert_eq!(
                        rows[i][j].to_bits(),
                        mm[(2 + i, j)].to_bits(),
                        "M[{i}][{j}]"
                    );
                }
                assert_eq!(bias[i].to_bits(), b[2 + i].to_bits(), "b[{i}]");
            }
        }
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
        let mut f = |_t: f64, x: &DVector<f64>| testing::free_motion(&crane, x);
        for i in 0..20_000 {
            x = crate::numeric::rk4_step(&mut f, i as f64 * 1e-4, &x, 1e-4);
        }
        let e1 = energy(&x);
        assert!((e1 - e0).abs() < 1e-8 * e0.abs(), "energy {e0} -> {e1}");
    }
}
