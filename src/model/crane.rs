//! The 4-DOF overhead crane of thesis Eq. 126 (Chapters 6 and 7).
//!
//! Coordinates `q = (x_p, y_p, theta_x, theta_y)`: the platform translations are actuated
//! (`q_A`), the swing angles unactuated (`q_U`); `theta_x` is the swing projected on the XZ plane,
//! `theta_y` the angle out of it. The cable of length `h` is taut and not hoisted. The load is at
//! `y = q_A + g(q_U)`, `g(q_U) = h (sin theta_x cos theta_y, sin theta_y)` (Eq. 145).
//!
//! Partitioned form (Eq. 143): `M_AU^T q_A'' + M_UU q_U'' + C_U = F_U` is the unactuated subsystem
//! (Eq. 144), where `M_AU^T = m J_g^T`.
#![allow(non_snake_case)]

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};

/// Platform (trolley) parameters, needed only for the actuator forces (Eq. 153) and the full model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Platform {
    /// Translational masses `M_X, M_Y` (kg).
    pub mass: [f64; 2],
    /// Viscous friction `c_X, c_Y` (N s/m).
    pub damping: [f64; 2],
}

/// Overhead crane parameters (thesis Table 8, Table 10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crane {
    /// Cable (pendulum) length `h` (m).
    pub cable_length: f64,
    /// Load mass `m` (kg).
    pub load_mass: f64,
    /// Swing viscous friction `c_theta` (N m s/rad).
    pub swing_damping: f64,
    /// Gravity acceleration `g` (m/s^2).
    pub gravity: f64,
    /// Platform masses and damping, where known.
    pub platform: Option<Platform>,
}

impl Crane {
    /// The crane of the thesis's Chapter 7 experiments (Table 10), without platform data.
    pub fn table10() -> Self {
        Crane {
            cable_length: 0.9624,
            load_mass: 0.2011,
            swing_damping: 0.001,
            gravity: 9.81,
            platform: None,
        }
    }

    /// The crane of Chapter 6, Table 8.
    pub fn table8() -> Self {
        Crane {
            cable_length: 1.0,
            load_mass: 0.7,
            swing_damping: 0.25,
            gravity: 9.81,
            platform: Some(Platform {
                mass: [30.0, 30.0],
                damping: [0.5, 0.5],
            }),
        }
    }

    /// Natural frequency of the linearised pendulum, `sqrt(g / h)` (rad/s).
    pub fn natural_frequency(&self) -> f64 {
        (self.gravity / self.cable_length).sqrt()
    }

    /// Damping ratio of the linearised pendulum, `c_theta / (2 m h^2 omega_n)`.
    pub fn damping_ratio(&self) -> f64 {
        self.swing_damping
            / (2.0 * self.load_mass * self.cable_length.powi(2) * self.natural_frequency())
    }

    /// Load offset from the platform, `g(q_U)` of Eq. 145.
    pub(crate) fn output_offset(&self, q_u: &Vector2<f64>) -> Vector2<f64> {
        let sx = q_u[0].sin();
        let (sy, cy) = q_u[1].sin_cos();
        self.cable_length * Vector2::new(sx * cy, sy)
    }

    /// Jacobian `J_g(q_U)` of Eq. 147 (from Eq. 146).
    pub(crate) fn output_jacobian(&self, q_u: &Vector2<f64>) -> Matrix2<f64> {
        let (sx, cx) = q_u[0].sin_cos();
        let (sy, cy) = q_u[1].sin_cos();
        self.cable_length * Matrix2::new(cx * cy, -sx * sy, 0.0, cy)
    }

    /// Centripetal terms `gamma_g(q_U, q_U')` of Eq. 147 (from Eq. 146).
    pub(crate) fn output_centripetal(
        &self,
        q_u: &Vector2<f64>,
        qd_u: &Vector2<f64>,
    ) -> Vector2<f64> {
        let (sx, cx) = q_u[0].sin_cos();
        let (sy, cy) = q_u[1].sin_cos();
        let (wx, wy) = (qd_u[0], qd_u[1]);
        self.cable_length
            * Vector2::new(
                -sx * cy * wx * wx - 2.0 * cx * sy * wx * wy - sx * cy * wy * wy,
                -sy * wy * wy,
            )
    }

    /// Load position for platform position `q_a` and swing `q_u` (Eq. 142).
    pub fn load_position(&self, q_a: &Vector2<f64>, q_u: &Vector2<f64>) -> Vector2<f64> {
        q_a + self.output_offset(q_u)
    }

    /// Load velocity (first derivative of Eq. 145).
    pub fn load_velocity(
        &self,
        qd_a: &Vector2<f64>,
        q_u: &Vector2<f64>,
        qd_u: &Vector2<f64>,
    ) -> Vector2<f64> {
        qd_a + self.output_jacobian(q_u) * qd_u
    }

    /// The unactuated rows of Eq. 126: `(M_AU^T, M_UU, C_U, F_U)` of Eq. 144.
    pub fn unactuated_terms(
        &self,
        q_u: &Vector2<f64>,
        qd_u: &Vector2<f64>,
    ) -> (Matrix2<f64>, Matrix2<f64>, Vector2<f64>, Vector2<f64>) {
        let (m, h) = (self.load_mass, self.cable_length);
        let ((sx, cx), (sy, cy)) = (q_u[0].sin_cos(), q_u[1].sin_cos());
        let M_AUt = Matrix2::new(m * h * cx * cy, 0.0, -m * h * sx * sy, m * h * cy);
        let (M_UU, C_U, F_U) = self.swing_rows_sc([(sx, cx), (sy, cy)], qd_u);
        (M_AUt, M_UU, C_U, F_U)
    }

    /// `(M_UU, C_U, F_U)` of Eq. 144 from `sc = [(sin, cos) of theta_x, (sin, cos) of theta_y]`.
    fn swing_rows_sc(
        &self,
        sc: [(f64, f64); 2],
        qd_u: &Vector2<f64>,
    ) -> (Matrix2<f64>, Vector2<f64>, Vector2<f64>) {
        let (m, h, g, c) = (
            self.load_mass,
            self.cable_length,
            self.gravity,
            self.swing_damping,
        );
        let [(sx, cx), (sy, cy)] = sc;
        let (wx, wy) = (qd_u[0], qd_u[1]);
        let M_UU = Matrix2::new(m * h * h * cy * cy, 0.0, 0.0, m * h * h);
        let C_U = Vector2::new(
            -2.0 * m * h * h * wx * wy * sy * cy + c * wx,
            m * h * h * wx * wx * sy * cy + c * wy,
        );
        let F_U = Vector2::new(-m * h * g * sx * cy, -m * h * g * cx * sy);
        (M_UU, C_U, F_U)
    }

    /// Every term of the stabilised internal dynamics at once, with one sine and cosine per angle:
    /// `(M_AU^T, M_UU, C_U, F_U, J_g, gamma_g)` (Eqs. 144, 147).
    #[allow(clippy::type_complexity)]
    pub fn internal_dynamics_terms(
        &self,
        q_u: &Vector2<f64>,
        qd_u: &Vector2<f64>,
    ) -> (
        Matrix2<f64>,
        Matrix2<f64>,
        Vector2<f64>,
        Vector2<f64>,
        Matrix2<f64>,
        Vector2<f64>,
    ) {
        let (m, h) = (self.load_mass, self.cable_length);
        let (sx, cx) = q_u[0].sin_cos();
        let (sy, cy) = q_u[1].sin_cos();
        let (wx, wy) = (qd_u[0], qd_u[1]);
        let J = h * Matrix2::new(cx * cy, -sx * sy, 0.0, cy);
        let M_AUt = m * J.transpose();
        let (M_UU, C_U, F_U) = self.swing_rows_sc([(sx, cx), (sy, cy)], qd_u);
        let gamma = h * Vector2::new(
            -sx * cy * wx * wx - 2.0 * cx * sy * wx * wy - sx * cy * wy * wy,
            -sy * wy * wy,
        );
        (M_AUt, M_UU, C_U, F_U, J, gamma)
    }

    /// Swing acceleration `q_U''` from Eq. 144 for a prescribed platform acceleration `qdd_a`:
    /// the true unactuated dynamics, as used by the verification simulation.
    pub fn swing_acceleration(
        &self,
        q_u: &Vector2<f64>,
        qd_u: &Vector2<f64>,
        qdd_a: &Vector2<f64>,
    ) -> Vector2<f64> {
        let (M_AUt, M_UU, C_U, F_U) = self.unactuated_terms(q_u, qd_u);
        let rhs = F_U - C_U - M_AUt * qdd_a;
        // M_UU is diagonal: m h^2 cos^2(theta_y) and m h^2 (the cable never reaches theta_y = 90 deg).
        Vector2::new(rhs[0] / M_UU[(0, 0)], rhs[1] / M_UU[(1, 1)])
    }

    /// Full mass matrix `M(q_U)` of Eq. 126 (needs the platform masses).
    pub(crate) fn mass_matrix(&self, q_u: &Vector2<f64>, platform: &Platform) -> Matrix4<f64> {
        self.mass_matrix_sc([q_u[0].sin_cos(), q_u[1].sin_cos()], platform)
    }

    /// [`Crane::mass_matrix`] from `sc = [(sin, cos) of theta_x, (sin, cos) of theta_y]`.
    pub(crate) fn mass_matrix_sc(&self, sc: [(f64, f64); 2], platform: &Platform) -> Matrix4<f64> {
        let m = self.load_mass;
        let rows = self.swing_mass_rows_sc(sc);
        let mut M = Matrix4::zeros();
        M[(0, 0)] = platform.mass[0] + m;
        M[(1, 1)] = platform.mass[1] + m;
        for (i, row) in rows.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                M[(2 + i, j)] = v;
            }
        }
        // M is symmetric: the platform rows' coupling terms are the swing rows' first columns.
        for (i, j) in [(0, 2), (0, 3), (1, 3)] {
            M[(i, j)] = M[(j, i)];
        }
        M
    }

    /// The swing rows `[M_UA | M_UU]` of Eq. 126 (2 x 4) from the sines and cosines of the swing
    /// angles: the one place they are written (the full matrix and the feedforward's Eq. 112 both
    /// read them).
    #[inline]
    pub(crate) fn swing_mass_rows_sc(&self, sc: [(f64, f64); 2]) -> [[f64; 4]; 2] {
        let (m, h) = (self.load_mass, self.cable_length);
        let [(sx, cx), (sy, cy)] = sc;
        [
            [m * h * cx * cy, 0.0, m * h * h * cy * cy, 0.0],
            [-m * h * sx * sy, m * h * cy, 0.0, m * h * h],
        ]
    }

    /// Speed-dependent terms `C(q_U, q')` of Eq. 126 (left-hand side; inertial and viscous).
    pub fn bias(&self, q_u: &Vector2<f64>, qd: &Vector4<f64>, platform: &Platform) -> Vector4<f64> {
        self.bias_sc([q_u[0].sin_cos(), q_u[1].sin_cos()], qd, platform)
    }

    /// [`Crane::bias`] from the sines and cosines of the swing angles (as [`Crane::mass_matrix_sc`]).
    pub(crate) fn bias_sc(
        &self,
        sc: [(f64, f64); 2],
        qd: &Vector4<f64>,
        platform: &Platform,
    ) -> Vector4<f64> {
        let (m, h) = (self.load_mass, self.cable_length);
        let [(sx, cx), (sy, cy)] = sc;
        let (vx, vy, wx, wy) = (qd[0], qd[1], qd[2], qd[3]);
        let swing = self.swing_bias_sc(sc, wx, wy);
        Vector4::new(
            -m * h * (wx * wx + wy * wy) * sx * cy - 2.0 * m * h * wx * wy * cx * sy
                + platform.damping[0] * vx,
            -m * h * wy * wy * sy + platform.damping[1] * vy,
            swing[0],
            swing[1],
        )
    }

    /// The swing rows `C_U` of [`Crane::bias_sc`], with `(wx, wy)` the swing rates.
    #[inline]
    pub(crate) fn swing_bias_sc(&self, sc: [(f64, f64); 2], wx: f64, wy: f64) -> [f64; 2] {
        let (m, h, c) = (self.load_mass, self.cable_length, self.swing_damping);
        let [_, (sy, cy)] = sc;
        [
            -2.0 * m * h * h * wx * wy * sy * cy + c * wx,
            m * h * h * wx * wx * sy * cy + c * wy,
        ]
    }

    /// Gravity forces `F(q_U)` of Eq. 126 (right-hand side).
    pub(crate) fn gravity_forces(&self, q_u: &Vector2<f64>) -> Vector4<f64> {
        self.gravity_forces_sc([q_u[0].sin_cos(), q_u[1].sin_cos()])
    }

    /// [`Crane::gravity_forces`] from the sines and cosines of the swing angles.
    pub(crate) fn gravity_forces_sc(&self, sc: [(f64, f64); 2]) -> Vector4<f64> {
        let [fx, fy] = self.swing_gravity_sc(sc);
        Vector4::new(0.0, 0.0, fx, fy)
    }

    /// The swing rows `F_U` of [`Crane::gravity_forces_sc`] (the platform rows are zero).
    #[inline]
    pub(crate) fn swing_gravity_sc(&self, sc: [(f64, f64); 2]) -> [f64; 2] {
        let (m, h, g) = (self.load_mass, self.cable_length, self.gravity);
        let [(sx, cx), (sy, cy)] = sc;
        [-m * h * g * sx * cy, -m * h * g * cx * sy]
    }

    /// Platform forces of Eq. 153 (`B_A = I`): the actuated rows of Eq. 143 solved for `u`.
    pub(crate) fn platform_forces(
        &self,
        platform: &Platform,
        q_u: &Vector2<f64>,
        qd: &Vector4<f64>,
        qdd: &Vector4<f64>,
    ) -> Vector2<f64> {
        let M = self.mass_matrix(q_u, platform);
        let r = M * qdd + self.bias(q_u, qd, platform) - self.gravity_forces(q_u);
        Vector2::new(r[0], r[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unactuated_rows_agree_with_full_model_and_m_au_is_m_jg_transpose() {
        let crane = Crane::table8();
        let p = crane.platform.unwrap();
        let q_u = Vector2::new(0.3, -0.2);
        let qd = Vector4::new(0.1, -0.4, 0.7, 0.5);
        let qd_u = Vector2::new(qd[2], qd[3]);
        let M = crane.mass_matrix(&q_u, &p);
        let (M_AUt, M_UU, C_U, F_U) = crane.unactuated_terms(&q_u, &qd_u);
        let C = crane.bias(&q_u, &qd, &p);
        let F = crane.gravity_forces(&q_u);
        for i in 0..2 {
            for j in 0..2 {
                assert!((M[(2 + i, j)] - M_AUt[(i, j)]).abs() < 1e-14);
                assert!((M[(2 + i, 2 + j)] - M_UU[(i, j)]).abs() < 1e-14);
            }
            assert!((C[2 + i] - C_U[i]).abs() < 1e-14);
            assert!((F[2 + i] - F_U[i]).abs() < 1e-14);
        }
        let mjt = crane.load_mass * crane.output_jacobian(&q_u).transpose();
        assert!((mjt - M_AUt).norm() < 1e-14);
        let (a, b, c, d, j, g) = crane.internal_dynamics_terms(&q_u, &qd_u);
        assert!(
            (a - M_AUt).norm() + (b - M_UU).norm() + (c - C_U).norm() + (d - F_U).norm() < 1e-14
        );
        assert!(
            (j - crane.output_jacobian(&q_u)).norm()
                + (g - crane.output_centripetal(&q_u, &qd_u)).norm()
                < 1e-14
        );
    }

    #[test]
    fn jacobian_and_centripetal_terms_match_finite_differences_of_the_output() {
        let crane = Crane::table10();
        // Along q_U(t) = a + b t + c t^2, y'' = J q_U'' + gamma.
        let (a, b, c) = (
            Vector2::new(0.2, 0.4),
            Vector2::new(-0.3, 0.8),
            Vector2::new(0.5, -0.25),
        );
        let q = |t: f64| a + b * t + c * t * t;
        let (t, h) = (0.3, 1e-4);
        let fd = (crane.output_offset(&q(t + h)) - 2.0 * crane.output_offset(&q(t))
            + crane.output_offset(&q(t - h)))
            / (h * h);
        let qd = b + 2.0 * t * c;
        let an = crane.output_jacobian(&q(t)) * (2.0 * c) + crane.output_centripetal(&q(t), &qd);
        assert!((fd - an).norm() < 1e-6, "{fd} vs {an}");
    }
}
