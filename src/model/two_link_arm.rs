//! The underactuated two-link arm of thesis Chapter 2 (Section 2.3, Table 1, Eqs. 44-48): joint A
//! driven by a DC motor, joint B passive with a torsional spring `k_s`, moving in the vertical
//! plane under gravity.
//!
//! Coordinates `z = [theta_1, theta_2]` are the *absolute* angles of the two links from the
//! downward vertical (Eq. 44; not the relative angle of the Chapter 6 [`super::FlexibleArm`]).
//! The encoder of joint B (`m_enc`) and its bracket (`m_b`) sit at the end of link 1; link 2's
//! centre of mass is at `l2 / 2` from joint B, `J2` is about joint B. Lagrange's equations give
//!
//! ```text
//! M(z) = [ J_m + J_d + J_1 + (m2 + m_enc + m_b) l1^2     a cos(theta_1 - theta_2) ]
//!        [ a cos(theta_1 - theta_2)                      J_2                      ],  a = m2 l1 l2 / 2
//! b(z, z') = [ a sin(theta_1 - theta_2) theta_2'^2 + G1 sin theta_1 + k_s (theta_1 - theta_2) ]  + D z'
//!            [ -a sin(theta_1 - theta_2) theta_1'^2 + G2 sin theta_2 + k_s (theta_2 - theta_1) ]
//! G1 = (m1 / 2 + m_enc + m_b + m2) g l1,   G2 = m2 g l2 / 2,   B = [1, 0]ᵀ (Eq. 48)
//! ```
//!
//! whose linearisation at the hanging equilibrium `z = 0` is exactly Eqs. 45-47. The output is the
//! tip's horizontal position `y = l1 sin theta_1 + l2 sin theta_2` (m).

use nalgebra::{DMatrix, DVector};

use super::{check_parameters, ModelError, Plant, UncertainParameter};

/// A struct of the two arms' parameters: the links and the drive that both have (lengths, masses,
/// inertias, motor and coupling), then the given fields.
macro_rules! two_link_parameters {
    ($(#[$meta:meta])* pub struct $name:ident { $($rest:tt)* }) => {
        $(#[$meta])*
        pub struct $name {
            /// `l1`, length of the actuated link (m).
            pub link1_length: f64,
            /// `l2`, length of the passive link (m).
            pub link2_length: f64,
            /// `m1` (kg).
            pub link1_mass: f64,
            /// `m2` (kg).
            pub link2_mass: f64,
            /// `J1`, about joint A (kg m^2).
            pub link1_inertia: f64,
            /// `J2`, about joint B (kg m^2).
            pub link2_inertia: f64,
            /// `J_m`, motor rotor (kg m^2).
            pub motor_inertia: f64,
            /// `J_d`, rigid coupling (kg m^2).
            pub coupling_inertia: f64,
            $($rest)*
        }
    };
}
pub(super) use two_link_parameters;

two_link_parameters! {
/// Parameters of the Chapter 2 arm (SI units). [`Default`] is Table 1.
#[derive(Debug, Clone, PartialEq)]
pub struct TwoLinkArm {
    /// `m_enc`, the encoder of joint B, at the end of link 1 (kg).
    pub encoder_mass: f64,
    /// `m_b`, its mounting bracket (kg).
    pub bracket_mass: f64,
    /// `k_s`, torsional stiffness of joint B (N m/rad).
    pub joint_stiffness: f64,
    /// `d11` (N m s/rad).
    pub damping_11: f64,
    /// `d12` (N m s/rad).
    pub damping_12: f64,
    /// `d21` (N m s/rad).
    pub damping_21: f64,
    /// `d22` (N m s/rad).
    pub damping_22: f64,
    /// `g` (m/s^2).
    pub gravity: f64,
}
}

impl Default for TwoLinkArm {
    fn default() -> Self {
        TwoLinkArm {
            link1_length: 0.16,
            link2_length: 0.15,
            link1_mass: 0.05,
            link2_mass: 0.021,
            link1_inertia: 4.27e-4,
            link2_inertia: 1.58e-4,
            motor_inertia: 2.70e-5,
            coupling_inertia: 1.08e-5,
            encoder_mass: 0.10,
            bracket_mass: 0.025,
            joint_stiffness: 0.1772,
            damping_11: 6.30e-3,
            damping_12: 4.00e-4,
            damping_21: 4.00e-4,
            damping_22: 3.00e-4,
            gravity: 9.81,
        }
    }
}

impl TwoLinkArm {
    /// The wire names and values of every parameter, in declaration order.
    pub fn parameters(&self) -> [(&'static str, f64); 16] {
        [
            ("link1_length", self.link1_length),
            ("link2_length", self.link2_length),
            ("link1_mass", self.link1_mass),
            ("link2_mass", self.link2_mass),
            ("link1_inertia", self.link1_inertia),
            ("link2_inertia", self.link2_inertia),
            ("motor_inertia", self.motor_inertia),
            ("coupling_inertia", self.coupling_inertia),
            ("encoder_mass", self.encoder_mass),
            ("bracket_mass", self.bracket_mass),
            ("joint_stiffness", self.joint_stiffness),
            ("damping_11", self.damping_11),
            ("damping_12", self.damping_12),
            ("damping_21", self.damping_21),
            ("damping_22", self.damping_22),
            ("gravity", self.gravity),
        ]
    }

    /// Checks the parameters: finite; lengths, link masses, inertias and stiffness positive; the
    /// other masses, gravity and the diagonal damping non-negative; the mass matrix positive
    /// definite in every configuration (`J2 (J_m + J_d + J1 + ...) > a^2`).
    pub(crate) fn validate(&self) -> Result<(), ModelError> {
        let all = self.parameters();
        let only = |names: &[&str]| -> Vec<(&'static str, f64)> {
            all.iter()
                .filter(|(n, _)| names.contains(n))
                .copied()
                .collect()
        };
        check_parameters(&all, f64::is_finite, "must be finite")?;
        let positive = only(&[
            "link1_length",
            "link2_length",
            "link1_mass",
            "link2_mass",
            "link1_inertia",
            "link2_inertia",
            "joint_stiffness",
        ]);
        check_parameters(&positive, |value| value > 0.0, "must be positive")?;
        let non_negative = only(&[
            "motor_inertia",
            "coupling_inertia",
            "encoder_mass",
            "bracket_mass",
            "damping_11",
            "damping_22",
            "gravity",
        ]);
        check_parameters(&non_negative, |value| value >= 0.0, "must not be negative")?;
        let a = self.coupling();
        if self.m11() * self.link2_inertia <= a * a {
            return Err(ModelError::Parameter {
                name: "link2_inertia",
                value: self.link2_inertia,
                requirement: "must exceed (m2 l1 l2 / 2)^2 / M11 (a positive definite mass matrix)",
            });
        }
        Ok(())
    }

    fn m11(&self) -> f64 {
        self.motor_inertia
            + self.coupling_inertia
            + self.link1_inertia
            + (self.link2_mass + self.encoder_mass + self.bracket_mass) * self.link1_length.powi(2)
    }

    fn coupling(&self) -> f64 {
        0.5 * self.link2_mass * self.link1_length * self.link2_length
    }

    fn g1(&self) -> f64 {
        (0.5 * self.link1_mass + self.encoder_mass + self.bracket_mass + self.link2_mass)
            * self.gravity
            * self.link1_length
    }

    fn g2(&self) -> f64 {
        0.5 * self.link2_mass * self.gravity * self.link2_length
    }

    fn bias_into(&self, z: &[f64], zd: &[f64], out: &mut [f64]) {
        let a = self.coupling();
        let s = (z[0] - z[1]).sin();
        let k = self.joint_stiffness;
        out[0] = a * s * zd[1] * zd[1]
            + self.g1() * z[0].sin()
            + k * (z[0] - z[1])
            + self.damping_11 * zd[0]
            + self.damping_12 * zd[1];
        out[1] = -a * s * zd[0] * zd[0]
            + self.g2() * z[1].sin()
            + k * (z[1] - z[0])
            + self.damping_21 * zd[0]
            + self.damping_22 * zd[1];
    }
}

const UNCERTAIN: &[UncertainParameter] = &[
    UncertainParameter {
        name: "link2_mass",
        perturbed_by_default: true,
    },
    UncertainParameter {
        name: "link2_inertia",
        perturbed_by_default: true,
    },
    UncertainParameter {
        name: "joint_stiffness",
        perturbed_by_default: true,
    },
];

impl Plant for TwoLinkArm {
    fn dofs(&self) -> usize {
        2
    }
    fn inputs(&self) -> usize {
        1
    }
    fn mass(&self, z: &DVector<f64>, out: &mut DMatrix<f64>) {
        let c = self.coupling() * (z[0] - z[1]).cos();
        out[(0, 0)] = self.m11();
        out[(0, 1)] = c;
        out[(1, 0)] = c;
        out[(1, 1)] = self.link2_inertia;
    }
    fn bias(&self, z: &DVector<f64>, zd: &DVector<f64>, out: &mut DVector<f64>) {
        self.bias_into(z.as_slice(), zd.as_slice(), out.as_mut_slice());
    }
    fn input_matrix(&self, _z: &DVector<f64>, out: &mut DMatrix<f64>) {
        out[(0, 0)] = 1.0;
        out[(1, 0)] = 0.0;
    }
    fn output(&self, z: &DVector<f64>, out: &mut DVector<f64>) {
        out[0] = self.link1_length * z[0].sin() + self.link2_length * z[1].sin();
    }
    fn output_jacobian(&self, z: &DVector<f64>, out: &mut DMatrix<f64>) {
        out[(0, 0)] = self.link1_length * z[0].cos();
        out[(0, 1)] = self.link2_length * z[1].cos();
    }
    fn output_jacobian_rate(&self, z: &DVector<f64>, zd: &DVector<f64>, out: &mut DVector<f64>) {
        out[0] = -self.link1_length * z[0].sin() * zd[0] * zd[0]
            - self.link2_length * z[1].sin() * zd[1] * zd[1];
    }
    fn acceleration(&self, z: &[f64], zd: &[f64], u: &[f64], zdd: &mut [f64]) -> bool {
        let mut b = [0.0; 2];
        self.bias_into(z, zd, &mut b);
        let f0 = u[0] - b[0];
        let f1 = -b[1];
        let m11 = self.m11();
        let m12 = self.coupling() * (z[0] - z[1]).cos();
        let m22 = self.link2_inertia;
        let det = m11 * m22 - m12 * m12;
        zdd[0] = (m22 * f0 - m12 * f1) / det;
        zdd[1] = (m11 * f1 - m12 * f0) / det;
        true
    }
    fn perturbed(&self, factor: &mut dyn FnMut() -> f64) -> Box<dyn Plant> {
        let mut p = self.clone();
        p.link2_mass *= factor();
        p.link2_inertia *= factor();
        p.joint_stiffness *= factor();
        Box::new(p)
    }
    fn uncertain_parameters(&self) -> &'static [UncertainParameter] {
        UNCERTAIN
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{linearize, testing};

    /// The linearisation at the hanging equilibrium is Eqs. 45-47 of the thesis.
    #[test]
    fn linearisation_is_eqs_45_to_47() {
        let p = TwoLinkArm::default();
        p.validate().unwrap();
        let lin = linearize(&p);
        let (l1, l2, m1, m2) = (0.16, 0.15, 0.05, 0.021);
        let (menc, mb, g, ks) = (0.10, 0.025, 9.81, 0.1772);
        let m11 = 2.7e-5 + 1.08e-5 + 4.27e-4 + (m2 + menc + mb) * l1 * l1;
        let m = [[m11, 0.5 * m2 * l1 * l2], [0.5 * m2 * l1 * l2, 1.58e-4]];
        let k = [
            [ks + (0.5 * m1 + menc + mb + m2) * g * l1, -ks],
            [-ks, ks + 0.5 * m2 * g * l2],
        ];
        let d = [[6.3e-3, 4e-4], [4e-4, 3e-4]];
        for i in 0..2 {
            for j in 0..2 {
                assert!((lin.mass[(i, j)] - m[i][j]).abs() < 1e-15);
                assert!((lin.stiffness[(i, j)] - k[i][j]).abs() < 1e-8);
                assert!((lin.damping[(i, j)] - d[i][j]).abs() < 1e-9);
            }
        }
        assert_eq!(lin.input.as_slice(), &[1.0, 0.0]);
        assert!((lin.output[(0, 0)] - l1).abs() < 1e-15 && (lin.output[(0, 1)] - l2).abs() < 1e-15);
    }

    #[test]
    fn output_derivatives_and_closed_form_acceleration() {
        let p = TwoLinkArm::default();
        let z = DVector::from_row_slice(&[0.3, -0.2]);
        let zd = DVector::from_row_slice(&[1.1, -2.0]);
        testing::check_output_derivatives(&p, &z, &zd);
        let mut m = DMatrix::zeros(2, 2);
        let mut b = DVector::zeros(2);
        p.mass(&z, &mut m);
        p.bias(&z, &zd, &mut b);
        let rhs = DVector::from_row_slice(&[0.07, 0.0]) - b;
        let expect = m.lu().solve(&rhs).unwrap();
        let mut zdd = [0.0; 2];
        assert!(p.acceleration(z.as_slice(), zd.as_slice(), &[0.07], &mut zdd));
        assert!((zdd[0] - expect[0]).abs() < 1e-10 && (zdd[1] - expect[1]).abs() < 1e-10);
    }

    /// Energy balance of the conservative arm (no damping, no input): the Lagrangian model's total
    /// energy is constant along an RK4 trajectory.
    #[test]
    fn conservative_arm_keeps_its_energy() {
        let p = TwoLinkArm {
            damping_11: 0.0,
            damping_12: 0.0,
            damping_21: 0.0,
            damping_22: 0.0,
            ..TwoLinkArm::default()
        };
        let energy = |x: &[f64; 4]| {
            let c = p.coupling() * (x[0] - x[1]).cos();
            let t = 0.5
                * (p.m11() * x[2] * x[2] + 2.0 * c * x[2] * x[3] + p.link2_inertia * x[3] * x[3]);
            let v = -p.g1() * x[0].cos() - p.g2() * x[1].cos()
                + 0.5 * p.joint_stiffness * (x[1] - x[0]).powi(2);
            t + v
        };
        let f = |x: &[f64; 4]| {
            let mut a = [0.0; 2];
            p.acceleration(&x[..2], &x[2..], &[0.0], &mut a);
            [x[2], x[3], a[0], a[1]]
        };
        let mut x = [0.8, -0.5, 0.0, 0.0];
        let e0 = energy(&x);
        let h = 1e-4;
        for _ in 0..20000 {
            let add = |a: &[f64; 4], b: &[f64; 4], s: f64| {
                [
                    a[0] + s * b[0],
                    a[1] + s * b[1],
                    a[2] + s * b[2],
                    a[3] + s * b[3],
                ]
            };
            let k1 = f(&x);
            let k2 = f(&add(&x, &k1, h / 2.0));
            let k3 = f(&add(&x, &k2, h / 2.0));
            let k4 = f(&add(&x, &k3, h));
            for i in 0..4 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        assert!(
            (energy(&x) - e0).abs() < 1e-9 * e0.abs().max(1e-3),
            "{} vs {}",
            energy(&x),
            e0
        );
    }

    #[test]
    fn bad_parameters_are_named() {
        let p = TwoLinkArm {
            link2_length: -0.1,
            ..TwoLinkArm::default()
        };
        assert!(matches!(
            p.validate(),
            Err(ModelError::Parameter {
                name: "link2_length",
                ..
            })
        ));
        let p = TwoLinkArm {
            gravity: f64::NAN,
            ..TwoLinkArm::default()
        };
        assert!(p.validate().is_err());
    }
}
