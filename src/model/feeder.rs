//! The linear vibratory feeder of thesis Section 6.3.1 (Figure 40, Eqs. 117-122), assembled as a
//! [`LinearPlant`]: a beam of four Euler-Bernoulli elements on two springs, three actuators
//! modelled as lumped masses on springs, each pushing a pair of opposite forces between its mass and
//! the beam.
//!
//! `z = [eta_1, phi_1, ..., eta_5, phi_5, eta_a1, eta_a2, eta_a3]` (Eq. 117); outputs the beam's
//! transversal displacements at the three actuator nodes `[eta_2, eta_3, eta_4]` (Eq. 122).
//! The thesis gives no damping ("Rayleigh model, low viscous friction coefficients", ERRATA 9):
//! `C = a M + b K` with the named coefficients below.

use nalgebra::DMatrix;

use super::{LinearPlant, ModelError};
use crate::motion::{Law, MotionError, PeriodicWave};

/// Parameters of the feeder (SI units); [`Default`] is Section 6.3.1.
#[derive(Debug, Clone, PartialEq)]
pub struct VibratoryFeeder {
    /// Length of each of the four elements (m).
    pub element_length: f64,
    /// Flexural rigidity `EJ` (N m^2).
    pub flexural_rigidity: f64,
    /// Linear mass density `rho A` (kg/m).
    pub mass_per_length: f64,
    /// Stiffness of the end springs `k_l = k_r` (N/m).
    pub support_stiffness: f64,
    /// Actuator masses `m_a` (kg).
    pub actuator_mass: f64,
    /// Actuator spring stiffness `k_a` (N/m).
    pub actuator_stiffness: f64,
    /// Rayleigh coefficient `a` of `C = a M + b K` (1/s); not in the thesis, default 0.5.
    pub rayleigh_mass: f64,
    /// Rayleigh coefficient `b` (s); not in the thesis, default 2e-4.
    pub rayleigh_stiffness: f64,
}

impl Default for VibratoryFeeder {
    fn default() -> Self {
        VibratoryFeeder {
            element_length: 0.75,
            flexural_rigidity: 1.93e5,
            mass_per_length: 22.87,
            support_stiffness: 1.5e5,
            actuator_mass: 23.0,
            actuator_stiffness: 4.6e5,
            rayleigh_mass: 0.5,
            rayleigh_stiffness: 2e-4,
        }
    }
}

impl VibratoryFeeder {
    /// The feeder's reference of Section 6.3.1: per output a 25 ms poly5 rise from -5 mm to +5 mm
    /// and a 5 ms drop, the three outputs 40 degrees apart, `cycles` periods, zero-mean with a
    /// lead-in from and a lead-out to rest, then 0.2 s at rest. Fails only for `cycles = 0`.
    pub fn thesis_wave(cycles: usize) -> Result<PeriodicWave, MotionError> {
        let phase = 40f64.to_radians();
        PeriodicWave::new(
            vec![0.0; 3],
            vec![5e-3; 3],
            vec![0.0, phase, 2.0 * phase],
            &[1.0, -1.0],
            &[0.025, 0.005],
            Law::Poly5,
            cycles,
            0.2,
        )
    }

    /// Assemble `M, C, K, B` (Eq. 119) and the output matrix (Eq. 122).
    pub fn assemble(&self) -> Result<LinearPlant, ModelError> {
        let n = 13;
        let l = self.element_length;
        let mut mass = DMatrix::zeros(n, n);
        let mut stiffness = DMatrix::zeros(n, n);
        let me = DMatrix::from_row_slice(
            4,
            4,
            &[
                156.0,
                22.0 * l,
                54.0,
                -13.0 * l,
                22.0 * l,
                4.0 * l * l,
                13.0 * l,
                -3.0 * l * l,
                54.0,
                13.0 * l,
                156.0,
                -22.0 * l,
                -13.0 * l,
                -3.0 * l * l,
                -22.0 * l,
                4.0 * l * l,
            ],
        ) * (self.mass_per_length * l / 420.0);
        let ke = DMatrix::from_row_slice(
            4,
            4,
            &[
                12.0,
                6.0 * l,
                -12.0,
                6.0 * l,
                6.0 * l,
                4.0 * l * l,
                -6.0 * l,
                2.0 * l * l,
                -12.0,
                -6.0 * l,
                12.0,
                -6.0 * l,
                6.0 * l,
                2.0 * l * l,
                -6.0 * l,
                4.0 * l * l,
            ],
        ) * (self.flexural_rigidity / (l * l * l));
        for e in 0..4 {
            let base = 2 * e;
            for i in 0..4 {
                for j in 0..4 {
                    mass[(base + i, base + j)] += me[(i, j)];
                    stiffness[(base + i, base + j)] += ke[(i, j)];
                }
            }
        }
        stiffness[(0, 0)] += self.support_stiffness;
        stiffness[(8, 8)] += self.support_stiffness;
        let mut input = DMatrix::zeros(n, 3);
        let mut output = DMatrix::zeros(3, n);
        for i in 0..3 {
            let beam = 2 * (i + 1);
            let act = 10 + i;
            mass[(act, act)] = self.actuator_mass;
            stiffness[(beam, beam)] += self.actuator_stiffness;
            stiffness[(act, act)] += self.actuator_stiffness;
            stiffness[(beam, act)] -= self.actuator_stiffness;
            stiffness[(act, beam)] -= self.actuator_stiffness;
            input[(beam, i)] = 1.0;
            input[(act, i)] = -1.0;
            output[(i, beam)] = 1.0;
        }
        let damping = &mass * self.rayleigh_mass + &stiffness * self.rayleigh_stiffness;
        LinearPlant::new(mass, damping, stiffness, input, output)
    }
}
