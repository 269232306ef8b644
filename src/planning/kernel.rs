//! Eq. 151 solved for the swing acceleration in closed form: the planner's inner loop.
//!
//! The terms of Eqs. 144 and 147 come from one sine and cosine per angle, and the 2x2 system
//! `[M_UU - beta M_AU^T J_g] q_U'' = F_U - M_AU^T y'' - C_U + beta M_AU^T gamma_g` is solved by
//! the LU factorisation with partial pivoting written out for two unknowns. Every operation is
//! the one nalgebra's generic `Matrix2` products and `LU::new(..).solve(..)` perform, in the same
//! order, so the plan is bit for bit the one of the generic code (checked in the tests against
//! `Crane::internal_dynamics_terms` and nalgebra's LU), at a fraction of the cost.

use crate::model::Crane;

/// The crane's constants of Eq. 151 for one beta.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SwingKernel {
    m: f64,
    h: f64,
    g: f64,
    c: f64,
    beta: f64,
}

impl SwingKernel {
    pub(crate) fn new(crane: &Crane, beta: f64) -> Self {
        SwingKernel {
            m: crane.load_mass,
            h: crane.cable_length,
            g: crane.gravity,
            c: crane.swing_damping,
            beta,
        }
    }

    /// `q_U''` of Eq. 151 at swing `q`, rates `w` and load-reference acceleration `ydd`, with the
    /// sines and cosines `sc = [(sin, cos) of theta_x, (sin, cos) of theta_y]`; NaN where the
    /// system is singular (as the generic solve's `None`).
    #[inline]
    pub(crate) fn swing_acceleration_sc(
        &self,
        sc: [(f64, f64); 2],
        w: [f64; 2],
        ydd: [f64; 2],
    ) -> [f64; 2] {
        let (m, h, g, c, beta) = (self.m, self.h, self.g, self.c, self.beta);
        let [(sx, cx), (sy, cy)] = sc;
        let (wx, wy) = (w[0], w[1]);
        // J = h [cx cy, -sx sy; 0, cy] (row-major), M_AU^T = m J^T.
        let j00 = h * (cx * cy);
        let j01 = h * (-sx * sy);
        let j10 = h * 0.0;
        let j11 = h * cy;
        let (a00, a01, a10, a11) = (m * j00, m * j10, m * j01, m * j11);
        let muu00 = m * h * h * cy * cy;
        let muu11 = m * h * h;
        let cu0 = -2.0 * m * h * h * wx * wy * sy * cy + c * wx;
        let cu1 = m * h * h * wx * wx * sy * cy + c * wy;
        let fu0 = -m * h * g * sx * cy;
        let fu1 = -m * h * g * cx * sy;
        let gm0 = h * (-sx * cy * wx * wx - 2.0 * cx * sy * wx * wy - sx * cy * wy * wy);
        let gm1 = h * (-sy * wy * wy);
        // (beta M_AU^T), then its products (nalgebra: column by column, y = col0 x0 + col1 x1).
        let (b00, b01, b10, b11) = (beta * a00, beta * a01, beta * a10, beta * a11);
        let l00 = muu00 - (b00 * j00 + b01 * j10);
        let l01 = 0.0 - (b00 * j01 + b01 * j11);
        let l10 = 0.0 - (b10 * j00 + b11 * j10);
        let l11 = muu11 - (b10 * j01 + b11 * j11);
        let r0 = fu0 - (a00 * ydd[0] + a01 * ydd[1]) - cu0 + (b00 * gm0 + b01 * gm1);
        let r1 = fu1 - (a10 * ydd[0] + a11 * ydd[1]) - cu1 + (b10 * gm0 + b11 * gm1);
        solve_lu2([[l00, l01], [l10, l11]], [r0, r1])
    }
}

/// `A x = b` for a 2x2 `A` (rows), by LU with partial pivoting exactly as nalgebra's `LU`:
/// pivot on the larger `|a_i0|` (the first on a tie), multipliers times the reciprocal of the
/// pivot, forward then backward substitution; NaN where a pivot is zero.
#[inline]
fn solve_lu2(a: [[f64; 2]; 2], b: [f64; 2]) -> [f64; 2] {
    let swap = a[1][0].abs() > a[0][0].abs();
    let (u, lo, b0, b1) = if swap {
        (a[1], a[0], b[1], b[0])
    } else {
        (a[0], a[1], b[0], b[1])
    };
    let d0 = u[0];
    if d0 == 0.0 {
        // nalgebra skips a zero column and the triangular solve then fails.
        return [f64::NAN; 2];
    }
    let l = lo[0] * (1.0 / d0);
    let u11 = -u[1] * l + lo[1];
    if u11 == 0.0 {
        return [f64::NAN; 2];
    }
    let y1 = -b0 * l + b1;
    let x1 = y1 / u11;
    let x0 = (-x1 * u[1] + b0) / d0;
    [x0, x1]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use proptest::prelude::*;

    /// The generic code the kernel replaces (what `plan` computed before).
    fn generic(crane: &Crane, beta: f64, q: [f64; 2], w: [f64; 2], ydd: [f64; 2]) -> [f64; 2] {
        let (q, w) = (Vector2::new(q[0], q[1]), Vector2::new(w[0], w[1]));
        let ydd = Vector2::new(ydd[0], ydd[1]);
        let (m_aut, m_uu, c_u, f_u, j, gamma) = crane.internal_dynamics_terms(&q, &w);
        let lhs = m_uu - beta * m_aut * j;
        let rhs = f_u - m_aut * ydd - c_u + beta * m_aut * gamma;
        let x = lhs
            .lu()
            .solve(&rhs)
            .unwrap_or_else(|| Vector2::new(f64::NAN, f64::NAN));
        [x[0], x[1]]
    }

    fn kernel(crane: &Crane, beta: f64, q: [f64; 2], w: [f64; 2], ydd: [f64; 2]) -> [f64; 2] {
        let sc = [q[0].sin_cos(), q[1].sin_cos()];
        SwingKernel::new(crane, beta).swing_acceleration_sc(sc, w, ydd)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// Bit for bit the generic terms and nalgebra's LU, over swing angles up to 80 degrees,
        /// both pivot choices, and betas from 0.5 to 1 - 1e-9.
        #[test]
        fn equals_the_generic_solve_bit_for_bit(
            qx in -1.4..1.4f64, qy in -1.4..1.4f64, wx in -5.0..5.0f64, wy in -5.0..5.0f64,
            ax in -20.0..20.0f64, ay in -20.0..20.0f64, s in 0.3..9.0f64,
            h in 0.1..20.0f64, m in 0.01..100.0f64, c in 0.0..1.0f64,
        ) {
            let crane = Crane { cable_length: h, load_mass: m, swing_damping: c, ..Crane::table10() };
            let beta = 1.0 - 10f64.powf(-s);
            let (q, w, a) = ([qx, qy], [wx, wy], [ax, ay]);
            let (k, g) = (kernel(&crane, beta, q, w, a), generic(&crane, beta, q, w, a));
            prop_assert_eq!(k[0].to_bits(), g[0].to_bits(), "x {:?} vs {:?}", k, g);
            prop_assert_eq!(k[1].to_bits(), g[1].to_bits(), "y {:?} vs {:?}", k, g);
        }
    }

    #[test]
    fn small_angles_and_the_hanging_rest_match_too() {
        let crane = Crane::table10();
        for (q, w, a) in [
            ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]),
            ([1e-3, -2e-3], [1e-2, 3e-3], [0.3, -0.1]),
            ([2e-2, 1e-6], [-0.1, 0.2], [-1.0, 2.0]),
        ] {
            for beta in [0.9, 0.9999, 0.99996] {
                let (k, g) = (
                    kernel(&crane, beta, q, w, a),
                    generic(&crane, beta, q, w, a),
                );
                assert_eq!(k.map(f64::to_bits), g.map(f64::to_bits), "{q:?} {beta}");
            }
        }
    }
}
