//! Two-link arm in the vertical plane with a flexible passive joint (thesis Section 6.5, Eq. 131,
//! Table 9): joint A is driven by a DC motor, joint B is passive with a torsional spring `k_s`.
//!
//! Coordinates `z = [theta_1, theta_2]`: the absolute rotation of the actuated link from the
//! downward vertical and the rotation of the passive link relative to it. Output (Eq. 134, in
//! metres rather than normalised by `l1 + l2`): the tip's horizontal displacement
//! `y = l1 sin(theta_1) + l2 sin(theta_1 + theta_2)`.
//!
//! Table 9 leaves out the viscous coefficients `c_m` (joint A) and `c_s` (joint B); the defaults
//! are those of an independent implementation that reproduces the chapter's behaviour (ERRATA 8).
//! An optional Coulomb friction `F_c sign(theta_1')` at joint A (Section 6.5.5) is smoothed as
//! `F_c tanh(theta_1' / v_c)` so that the model stays an ODE with a well-defined Jacobian.

use nalgebra::{DMatrix, DVector};

use super::two_link_arm::two_link_parameters;
use super::{check_parameters, ModelError, Plant, UncertainParameter};

two_link_parameters! {
/// Parameters of the flexible arm (SI units). [`Default`] is Table 9 with the documented damping.
#[derive(Debug, Clone, PartialEq)]
pub struct FlexibleArm {
    /// `m_B`, encoder mass lumped at joint B (kg).
    pub joint_mass: f64,
    /// `k_s`, torsional stiffness of joint B (N m/rad).
    pub joint_stiffness: f64,
    /// `c_m`, viscous friction at joint A (N m s/rad); not in Table 9, default 6.3e-3.
    pub motor_damping: f64,
    /// `c_s`, viscous friction at joint B (N m s/rad); not in Table 9, default 3e-4.
    pub joint_damping: f64,
    /// `g` (m/s^2).
    pub gravity: f64,
    /// Coulomb friction torque at joint A (N m); Section 6.5.5 uses 0.01. Default 0.
    pub coulomb_friction: f64,
    /// Velocity scale `v_c` of the smoothed sign (rad/s). Default 1e-3.
    pub coulomb_velocity: f64,
}
}

impl Default for FlexibleArm {
    fn default() -> Self {
        FlexibleArm {
            link1_length: 0.17,
            link2_length: 0.155,
            link1_mass: 0.05,
            link2_mass: 0.021,
            link1_inertia: 4.82e-4,
            link2_inertia: 1.68e-4,
            motor_inertia: 2.7e-5,
            coupling_inertia: 2.3e-5,
            joint_mass: 0.178,
            joint_stiffness: 0.177,
            motor_damping: 6.3e-3,
            joint_damping: 3e-4,
            gravity: 9.81,
            coulomb_friction: 0.0,
            coulomb_velocity: 1e-3,
        }
    }
}

impl FlexibleArm {
    /// Checks the parameters: lengths, masses, inertias, stiffness and `v_c` positive; damping,
    /// gravity and friction non-negative.
    pub(crate) fn validate(&self) -> Result<(), ModelError> {
        let positive = [
            ("link1_length", self.link1_length),
            ("link2_length", self.link2_length),
            ("link1_mass", self.link1_mass),
            ("link2_mass", self.link2_mass),
            ("link1_inertia", self.link1_inertia),
            ("link2_inertia", self.link2_inertia),
            ("joint_stiffness", self.joint_stiffness),
            ("coulomb_velocity", self.coulomb_velocity),
        ];
        check_parameters(&positive, |v| v.is_finite() && v > 0.0, "must be positive")?;
        let non_negative = [
            ("motor_inertia", self.motor_inertia),
            ("coupling_inertia", self.coupling_inertia),
            ("joint_mass", self.joint_mass),
            ("motor_damping", self.motor_damping),
            ("joint_damping", self.joint_damping),
            ("gravity", self.gravity),
            ("coulomb_friction", self.coulomb_friction),
        ];
        check_parameters(
            &non_negative,
            |v| v.is_finite() && v >= 0.0,
            "must be zero or positive",
        )
    }

    /// `(1/2) m2 l1 l2`, the coupling coefficient of Eq. 131.
    fn coupling(&self) -> f64 {
        0.5 * self.link2_mass * self.link1_length * self.link2_length
    }

    /// `M_11` of Eq. 131 without its `theta_2`-dependent part `2 k cos(theta_2)`.
    fn m11_constant(&self) -> f64 {
        self.motor_inertia
            + self.coupling_inertia
            + self.link1_inertia
            + (self.link2_mass + self.joint_mass) * self.link1_length * self.link1_length
            + self.link2_inertia
    }

    /// The bias of Eq. 131 (everything but `M z''` and `B u`, gravity moved to the left-hand side)
    /// from the sines `s1 = sin(theta_1)`, `s2 = sin(theta_2)`, `s12 = sin(theta_1 + theta_2)`.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn bias_terms(&self, t2: f64, w1: f64, w2: f64, s1: f64, s2: f64, s12: f64) -> (f64, f64) {
        let k = self.coupling();
        let g = self.gravity;
        let grav2 = 0.5 * self.link2_mass * g * self.link2_length * s12;
        let grav1 = (0.5 * self.link1_mass + self.link2_mass + self.joint_mass)
            * g
            * self.link1_length
            * s1
            + grav2;
        let coulomb = if self.coulomb_friction > 0.0 {
            self.coulomb_friction * (w1 / self.coulomb_velocity).tanh()
        } else {
            0.0
        };
        (
            -k * s2 * w2 * (2.0 * w1 + w2) + self.motor_damping * w1 + coulomb + grav1,
            k * s2 * w1 * w1 + self.joint_damping * w2 + self.joint_stiffness * t2 + grav2,
        )
    }

    /// Kinetic plus potential energy (for tests of the model's consistency).
    pub fn energy(&self, z: &DVector<f64>, zd: &DVector<f64>) -> f64 {
        let mut m = DMatrix::zeros(2, 2);
        self.mass(z, &mut m);
        let kinetic = 0.5 * zd.dot(&(&m * zd));
        let g = self.gravity;
        let potential = -(0.5 * self.link1_mass + self.link2_mass + self.joint_mass)
            * g
            * self.link1_length
            * z[0].cos()
            - 0.5 * self.link2_mass * g * self.link2_length * (z[0] + z[1]).cos()
            + 0.5 * self.joint_stiffness * z[1] * z[1];
        kinetic + potential
    }
}

impl Plant for FlexibleArm {
    fn dofs(&self) -> usize {
        2
    }
    fn inputs(&self) -> usize {
        1
    }
    fn mass(&self, z: &DVector<f64>, out: &mut DMatrix<f64>) {
        let c2 = z[1].cos();
        let k = self.coupling();
        let j2 = self.link2_inertia;
        let m12 = k * c2 + j2;
        out[(0, 0)] = self.m11_constant() + 2.0 * k * c2;
        out[(0, 1)] = m12;
        out[(1, 0)] = m12;
        out[(1, 1)] = j2;
    }
    fn bias(&self, z: &DVector<f64>, zd: &DVector<f64>, out: &mut DVector<f64>) {
        let (t1, t2) = (z[0], z[1]);
        let (b0, b1) = self.bias_terms(t2, zd[0], zd[1], t1.sin(), t2.sin(), (t1 + t2).sin());
        out[0] = b0;
        out[1] = b1;
    }
    /// Eq. 131 solved for the accelerations with the closed-form inverse of the 2 x 2 mass matrix,
    /// the trigonometric terms evaluated once.
    fn acceleration(&self, z: &[f64], zd: &[f64], u: &[f64], zdd: &mut [f64]) -> bool {
        let (s1, c1) = z[0].sin_cos();
        let (s2, c2) = z[1].sin_cos();
        let s12 = s1 * c2 + c1 * s2;
        let (b0, b1) = self.bias_terms(z[1], zd[0], zd[1], s1, s2, s12);
        let k = self.coupling();
        let j2 = self.link2_inertia;
        let m11 = self.m11_constant() + 2.0 * k * c2;
        let m12 = k * c2 + j2;
        // B = [1, 0]^T.
        let (r0, r1) = (u[0] - b0, -b1);
        let det = m11 * j2 - m12 * m12;
        zdd[0] = (j2 * r0 - m12 * r1) / det;
        zdd[1] = (m11 * r1 - m12 * r0) / det;
        true
    }
    fn input_matrix(&self, _z: &DVector<f64>, out: &mut DMatrix<f64>) {
        out[(0, 0)] = 1.0;
        out[(1, 0)] = 0.0;
    }
    fn output(&self, z: &DVector<f64>, out: &mut DVector<f64>) {
        out[0] = self.link1_length * z[0].sin() + self.link2_length * (z[0] + z[1]).sin();
    }
    fn output_jacobian(&self, z: &DVector<f64>, out: &mut DMatrix<f64>) {
        let c12 = self.link2_length * (z[0] + z[1]).cos();
        out[(0, 0)] = self.link1_length * z[0].cos() + c12;
        out[(0, 1)] = c12;
    }
    fn output_jacobian_rate(&self, z: &DVector<f64>, zd: &DVector<f64>, out: &mut DVector<f64>) {
        let w12 = zd[0] + zd[1];
        out[0] = -self.link1_length * z[0].sin() * zd[0] * zd[0]
            - self.link2_length * (z[0] + z[1]).sin() * w12 * w12;
    }
    /// `A sin(theta_1) + B cos(theta_1) = y` with `A = l1 + l2 cos(theta_2)`, `B = l2 sin(theta_2)`;
    /// of the two solutions, the one nearer the guess.
    fn inverse_output(&self, y: &DVector<f64>, z: &mut DVector<f64>) -> bool {
        let a = self.link1_length + self.link2_length * z[1].cos();
        let b = self.link2_length * z[1].sin();
        let r = a.hypot(b);
        if y[0].is_nan() || y[0].abs() > r || r == 0.0 {
            return false;
        }
        let phi = b.atan2(a);
        let s = (y[0] / r).asin();
        let guess = z[0];
        let near = |x: f64| {
            let turns = ((guess - x) / std::f64::consts::TAU).round();
            x + turns * std::f64::consts::TAU
        };
        let c1 = near(s - phi);
        let c2 = near(std::f64::consts::PI - s - phi);
        z[0] = if (c1 - guess).abs() <= (c2 - guess).abs() {
            c1
        } else {
            c2
        };
        true
    }
    /// Section 6.5.4: "the motor moment of inertia, the masses and lengths of the links (and hence
    /// the related moment of inertia), the stiffness of the rotational spring and the entries of
    /// the damping matrix". The link inertias follow as `m l^2` (Table 9's `J1`, `J2` are
    /// `m l^2 / 3`, uniform rods about their joints). The encoder mass `m_B` and the coupling
    /// inertia `J_d` are not in the thesis's list: they are drawn but held at nominal unless
    /// asked for (see [`Plant::uncertain_parameters`]). `m_B` is the largest mass of the arm and
    /// dominates its gravity torque, so perturbing it roughly doubles the spread of the errors.
    fn perturbed(&self, factor: &mut dyn FnMut() -> f64) -> Box<dyn Plant> {
        let mut p = self.clone();
        let (fm1, fl1, fm2, fl2) = (factor(), factor(), factor(), factor());
        p.link1_mass *= fm1;
        p.link1_length *= fl1;
        p.link1_inertia *= fm1 * fl1 * fl1;
        p.link2_mass *= fm2;
        p.link2_length *= fl2;
        p.link2_inertia *= fm2 * fl2 * fl2;
        p.motor_inertia *= factor();
        p.joint_mass *= factor();
        p.joint_stiffness *= factor();
        p.motor_damping *= factor();
        p.joint_damping *= factor();
        p.coupling_inertia *= factor();
        Box::new(p)
    }
    fn uncertain_parameters(&self) -> &'static [UncertainParameter] {
        const fn p(name: &'static str, perturbed_by_default: bool) -> UncertainParameter {
            UncertainParameter {
                name,
                perturbed_by_default,
            }
        }
        const LIST: [UncertainParameter; 10] = [
            p("link1_mass", true),
            p("link1_length", true),
            p("link2_mass", true),
            p("link2_length", true),
            p("motor_inertia", true),
            p("joint_mass", false),
            p("joint_stiffness", true),
            p("motor_damping", true),
            p("joint_damping", true),
            p("coupling_inertia", false),
        ];
        &LIST
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::testing;

    #[test]
    fn output_derivatives_and_inverse() {
        let arm = FlexibleArm::default();
        let z = DVector::from_vec(vec![0.4, -0.3]);
        let zd = DVector::from_vec(vec![1.5, -2.0]);
        testing::check_output_derivatives(&arm, &z, &zd);
        testing::check_inverse_output(&arm, &z);
    }

    #[test]
    fn closed_form_acceleration_solves_the_mass_matrix() {
        let arm = FlexibleArm {
            coulomb_friction: 0.01,
            ..FlexibleArm::default()
        };
        for (i, (z, zd, u)) in [
            ([0.0, 0.0], [0.0, 0.0], 0.0),
            ([0.4, -0.3], [1.5, -2.0], 0.2),
            ([-1.2, 0.9], [-0.3, 4.0], -0.5),
            ([2.5, -1.4], [2e-4, 0.1], 1.0),
        ]
        .into_iter()
        .enumerate()
        {
            let (zv, zdv) = (DVector::from_row_slice(&z), DVector::from_row_slice(&zd));
            let mut m = DMatrix::zeros(2, 2);
            let mut b = DVector::zeros(2);
            arm.mass(&zv, &mut m);
            arm.bias(&zv, &zdv, &mut b);
            let expected = m
                .lu()
                .solve(&(DVector::from_vec(vec![u, 0.0]) - b))
                .unwrap();
            let mut zdd = [0.0; 2];
            assert!(arm.acceleration(&z, &zd, &[u], &mut zdd));
            for j in 0..2 {
                assert!(
                    (zdd[j] - expected[j]).abs() <= 1e-12 * (1.0 + expected[j].abs()),
                    "case {i}, z''[{j}] = {} vs {}",
                    zdd[j],
                    expected[j]
                );
            }
        }
    }

    #[test]
    fn perturbs_the_thesis_parameters_in_the_listed_order() {
        let arm = FlexibleArm::default();
        let list = arm.uncertain_parameters();
        let mut calls = 0;
        let p = arm.perturbed(&mut || {
            calls += 1;
            1.0
        });
        assert_eq!(calls, list.len(), "one factor per listed parameter");
        let mut y = DVector::zeros(1);
        p.output(&DVector::from_vec(vec![0.3, 0.1]), &mut y);
        let mut y0 = DVector::zeros(1);
        arm.output(&DVector::from_vec(vec![0.3, 0.1]), &mut y0);
        assert_eq!(y, y0, "unit factors leave the arm unchanged");
        // Doubling only the k-th factor changes the parameter named k-th.
        for (k, param) in list.iter().enumerate() {
            let mut i = 0;
            let p = arm.perturbed(&mut || {
                i += 1;
                if i == k + 1 {
                    2.0
                } else {
                    1.0
                }
            });
            let mut m = DMatrix::zeros(2, 2);
            let mut b = DVector::zeros(2);
            let mut m0 = DMatrix::zeros(2, 2);
            let mut b0 = DVector::zeros(2);
            let z = DVector::from_vec(vec![0.3, 0.1]);
            let zd = DVector::from_vec(vec![0.5, 0.7]);
            p.mass(&z, &mut m);
            p.bias(&z, &zd, &mut b);
            arm.mass(&z, &mut m0);
            arm.bias(&z, &zd, &mut b0);
            assert!(m != m0 || b != b0, "{} has no effect", param.name);
        }
        let held: Vec<_> = list
            .iter()
            .filter(|p| !p.perturbed_by_default)
            .map(|p| p.name)
            .collect();
        assert_eq!(held, ["joint_mass", "coupling_inertia"]);
    }

    #[test]
    fn conserves_energy_without_damping() {
        // Eq. 131's Coriolis terms must come from its mass matrix: without dissipation, the
        // energy of a free swing stays constant (to RK4 accuracy).
        let arm = FlexibleArm {
            motor_damping: 0.0,
            joint_damping: 0.0,
            ..FlexibleArm::default()
        };
        let mut x = DVector::from_vec(vec![0.8, -0.5, 0.0, 3.0]);
        let e0 = arm.energy(&x.rows(0, 2).into(), &x.rows(2, 2).into());
        let mut f = |_t: f64, x: &DVector<f64>| crate::model::testing::free_motion(&arm, x);
        for i in 0..20_000 {
            x = crate::numeric::rk4_step(&mut f, i as f64 * 1e-4, &x, 1e-4);
        }
        let e1 = arm.energy(&x.rows(0, 2).into(), &x.rows(2, 2).into());
        assert!(
            (e1 - e0).abs() < 1e-8 * e0.abs().max(1e-3),
            "energy {e0} -> {e1}"
        );
    }
}
