//! The feedforward of a linear plant, precomputed: for `M q'' + C q' + K q = [B_A; 0] u`,
//! `y = H q` (in the partitioned coordinates) every part of the method is linear, so one request
//! builds its matrices once and then steps with matrix-vector products.
//!
//! - **Internal dynamics** (Eq. 112): with `x = [q_U; q_U']` and `w = [y; y'; y'']` it is the LTI
//!   system `x' = A x + E w(t)`,
//!
//!   ```text
//!   A = [0, I; a_q, a_v],   E = [0, 0, 0; e_p, e_v, e_a]
//!   ```
//!
//!   ([`IdMatrices`]), integrated by the precomputed RK4 step of [`LtiRk4`], the same method at
//!   `step` as the generic path, to round-off.
//! - **Algebraic part** (Eqs. 113-116): the output map is linear, so its exact inverse is
//!   `q_A = G_y y - G_U q_U` with `G_y = Gamma_A^{-1}`, `G_U = Gamma_A^{-1} Gamma_U` (and likewise
//!   for the derivatives); [`InversionMode::Benchmark`] uses the redefined `G_U = alpha Gamma_A^{-1} Gamma_U`.
//!   With `S = [-G_U, G_y; I, 0]`, `q = S [q_U; y]`, `q' = S [q_U'; y']`, `q'' = S [q_U''; y'']` and
//!   `q_U'' = a_q q_U + a_v q_U' + e_p y + e_v y' + e_a y''`, Eq. 116
//!   `u = B_A^{-1} (M_A q'' + C_A q' + K_A q)` (rows `A` of the matrices) is one matrix `U` acting
//!   on `[x; w]`.

use nalgebra::{DMatrix, DVector};

use super::internal::IdMatrices;
use super::{InternalDynamics, InversionMode};
use crate::model::LinearPlant;
use crate::numeric::matvec;
use crate::numeric::LtiRk4;

/// The precomputed maps of one feedforward request on a linear plant.
pub(super) struct LinearInversion {
    /// RK4 at `step` of the internal dynamics.
    pub(crate) lti: LtiRk4,
    /// `U` of `u = U [x; w]` (`m x (2k + 3m)`), column-major.
    u_map: DMatrix<f64>,
    /// `[G_y, -G_U]` of `q_A = G_y y - G_U q_U` (`m x (m + k)`), column-major.
    qa_map: DMatrix<f64>,
    /// `[x; w]`.
    operand: Vec<f64>,
    m: usize,
    k: usize,
}

impl LinearInversion {
    /// From the plant in partitioned coordinates (`B = [B_A; 0]`), its internal dynamics, the
    /// alpha used, the mode and the RK4 step. `None` if `M_ID` or `B_A` is singular (the generic
    /// path then reports the error).
    pub(crate) fn new(
        plant: &LinearPlant,
        internal: &InternalDynamics,
        alpha: f64,
        mode: InversionMode,
        step: f64,
    ) -> Option<Self> {
        let n = plant.mass().nrows();
        let m = plant.input().ncols();
        let k = n - m;
        let id: IdMatrices = internal.matrices(alpha)?;
        let mut a = DMatrix::zeros(2 * k, 2 * k);
        a.view_mut((0, k), (k, k)).fill_with_identity();
        a.view_mut((k, 0), (k, k)).copy_from(&id.a_q);
        a.view_mut((k, k), (k, k)).copy_from(&id.a_v);
        let mut e = DMatrix::zeros(2 * k, 3 * m);
        e.view_mut((k, 0), (k, m)).copy_from(&id.e_p);
        e.view_mut((k, m), (k, m)).copy_from(&id.e_v);
        e.view_mut((k, 2 * m), (k, m)).copy_from(&id.e_a);
        let lti = LtiRk4::new(&a, &e, step);

        let g_y = internal.gamma_a_inv();
        let g_u = match mode {
            InversionMode::Exact => internal.g(1.0),
            InversionMode::Benchmark => internal.g(alpha),
        };
        let mut s = DMatrix::zeros(n, k + m);
        s.view_mut((0, 0), (m, k)).copy_from(&(-&g_u));
        s.view_mut((0, k), (m, m)).copy_from(g_y);
        s.view_mut((m, 0), (k, k)).fill_with_identity();
        let ba_lu = plant.input().view((0, 0), (m, m)).clone_owned().lu();
        let rows = |a: &DMatrix<f64>| ba_lu.solve(&(a.rows(0, m) * &s));
        let (w_m, w_c, w_k) = (
            rows(plant.mass())?,
            rows(plant.damping())?,
            rows(plant.stiffness())?,
        );
        let wm_u = w_m.columns(0, k);
        let mut u_map = DMatrix::zeros(m, 2 * k + 3 * m);
        u_map
            .columns_mut(0, k)
            .copy_from(&(w_k.columns(0, k) + wm_u * &id.a_q));
        u_map
            .columns_mut(k, k)
            .copy_from(&(w_c.columns(0, k) + wm_u * &id.a_v));
        u_map
            .columns_mut(2 * k, m)
            .copy_from(&(w_k.columns(k, m) + wm_u * &id.e_p));
        u_map
            .columns_mut(2 * k + m, m)
            .copy_from(&(w_c.columns(k, m) + wm_u * &id.e_v));
        u_map
            .columns_mut(2 * k + 2 * m, m)
            .copy_from(&(w_m.columns(k, m) + wm_u * &id.e_a));
        if !u_map.iter().all(|v| v.is_finite()) {
            return None;
        }
        let mut qa_map = DMatrix::zeros(m, m + k);
        qa_map.columns_mut(0, m).copy_from(g_y);
        qa_map.columns_mut(m, k).copy_from(&(-g_u));
        Some(LinearInversion {
            lti,
            u_map,
            qa_map,
            operand: vec![0.0; 2 * k + 3 * m],
            m,
            k,
        })
    }

    /// `U` of `u = U [x; w]` (Eq. 116), `m x (2k + 3m)`.
    pub(crate) fn u_map(&self) -> &DMatrix<f64> {
        &self.u_map
    }

    /// `u` (Eq. 116) at the state `x` and the reference `w = [y; y'; y'']` at the same instant.
    pub(crate) fn force(&mut self, x: &DVector<f64>, w: &[f64], u: &mut DVector<f64>) {
        let nx = 2 * self.k;
        // Entry by entry: the slices are a few entries long (no `memcpy` call per step).
        let (ox, ow) = self.operand.split_at_mut(nx);
        assert_eq!(ow.len(), w.len(), "force: reference size");
        for (o, v) in ox.iter_mut().zip(x.iter()) {
            *o = *v;
        }
        for (o, v) in ow.iter_mut().zip(w) {
            *o = *v;
        }
        matvec(
            self.u_map.as_slice(),
            self.m,
            &self.operand,
            u.as_mut_slice(),
        );
    }

    /// `q = [q_A; q_U]` with `q_A` from Eq. 113 at the state `x` and the output `y`.
    pub(crate) fn coordinates(&mut self, x: &DVector<f64>, y: &[f64], q: &mut DVector<f64>) {
        let (m, k) = (self.m, self.k);
        self.operand[..m].copy_from_slice(y);
        self.operand[m..m + k].copy_from_slice(&x.as_slice()[..k]);
        matvec(
            self.qa_map.as_slice(),
            m,
            &self.operand[..m + k],
            &mut q.as_mut_slice()[..m],
        );
        q.as_mut_slice()[m..].copy_from_slice(&x.as_slice()[..k]);
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::DMatrix;

    use super::super::feedforward::{solve_with, Path};
    use super::super::golden::{feeder_wave, random_plant};
    use super::super::verify::{simulate_with, SimOptions, Verification};
    use super::super::{Feedforward, InversionError, InversionMode, Settings};
    use crate::cancel::Cancel;
    use crate::model::{LinearPlant, Plant, VibratoryFeeder};
    use crate::motion::{Law, Moves, Reference, Segment};

    /// `a` and `b` agree entry by entry within `tol` relative to the largest entry of `b`.
    fn close(what: &str, a: &[f64], b: &[f64], tol: f64) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        let scale = b
            .iter()
            .fold(0.0f64, |s, v| s.max(v.abs()))
            .max(f64::MIN_POSITIVE);
        let worst = a
            .iter()
            .zip(b)
            .fold(0.0f64, |s, (x, y)| s.max((x - y).abs()));
        assert!(
            worst <= tol * scale,
            "{what}: largest difference {worst:e}, scale {scale:e}"
        );
    }

    fn same_feedforward(fast: &Feedforward, generic: &Feedforward, tol: f64) {
        assert_eq!(fast.t, generic.t);
        close("samples", &fast.samples, &generic.samples, tol);
        close(
            "initial state",
            fast.initial_state.as_slice(),
            generic.initial_state.as_slice(),
            tol,
        );
        for (name, a, b) in [
            ("forces", &fast.forces, &generic.forces),
            ("actuated", &fast.actuated, &generic.actuated),
            ("unactuated", &fast.unactuated, &generic.unactuated),
            ("original", &fast.original, &generic.original),
        ] {
            assert_eq!(a.len(), b.len());
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                close(&format!("{name}[{i}]"), x, y, tol);
            }
        }
    }

    fn same_verification(fast: &Verification, generic: &Verification, tol: f64) {
        assert_eq!(fast.t, generic.t);
        for (i, (x, y)) in fast.outputs.iter().zip(&generic.outputs).enumerate() {
            close(&format!("outputs[{i}]"), x, y, tol);
        }
        // The errors are differences of nearly equal numbers: compare them on the outputs' scale.
        let scale = generic
            .outputs
            .iter()
            .flatten()
            .fold(0.0f64, |s, v| s.max(v.abs()));
        for (a, b) in [
            (&fast.max_tracking_error, &generic.max_tracking_error),
            (&fast.rms_tracking_error, &generic.rms_tracking_error),
            (&fast.residual, &generic.residual),
        ] {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() <= tol * scale, "{x:e} vs {y:e}");
            }
        }
    }

    fn moves(m: usize) -> Moves {
        let to: Vec<f64> = (0..m).map(|i| 0.5 * (1.0 + i as f64)).collect();
        let back: Vec<f64> = (0..m).map(|i| -0.2 * i as f64).collect();
        Moves::new(
            vec![0.0; m],
            &[
                Segment::Move {
                    to,
                    duration: 0.8,
                    law: Law::Poly5,
                },
                Segment::Dwell(0.2),
                Segment::Move {
                    to: back,
                    duration: 0.5,
                    law: Law::Poly7,
                },
                Segment::Dwell(0.5),
            ],
        )
        .unwrap()
    }

    /// Both paths of the inversion and of the verification, compared (relative 1e-10).
    fn compare(plant: &LinearPlant, reference: &dyn Reference, settings: &Settings) -> bool {
        let fast = match solve_with(plant, reference, settings, Path::Auto, &Cancel::never()) {
            Ok(ff) => ff,
            Err(
                InversionError::GammaANotInvertible { .. } | InversionError::NoStableAlpha { .. },
            ) => return false,
            Err(e) => panic!("{e}"),
        };
        let generic =
            solve_with(plant, reference, settings, Path::Generic, &Cancel::never()).unwrap();
        same_feedforward(&fast, &generic, 1e-10);
        for options in [
            SimOptions::default(),
            SimOptions {
                actuator_bandwidth: Some(30.0),
                refinement: 3,
                ..SimOptions::default()
            },
        ] {
            let a = simulate_with(
                plant,
                reference,
                &fast,
                &options,
                Path::Auto,
                &Cancel::never(),
            )
            .unwrap();
            let b = simulate_with(
                plant,
                reference,
                &fast,
                &options,
                Path::Generic,
                &Cancel::never(),
            )
            .unwrap();
            same_verification(&a, &b, 1e-10);
        }
        true
    }

    #[test]
    fn precomputed_path_matches_the_generic_one_on_random_linear_plants() {
        let mut checked = 0;
        for seed in 0..12u64 {
            let n = 3 + (seed % 5) as usize;
            let m = 1 + (seed % 3) as usize % (n - 1);
            let plant = random_plant(100 + seed, n, m);
            let reference = moves(m);
            let mut settings = Settings::new(1e-3, 5e-3);
            if seed % 2 == 1 {
                settings.mode = InversionMode::Benchmark;
            }
            if compare(&plant, &reference, &settings) {
                checked += 1;
            }
        }
        assert!(
            checked >= 6,
            "only {checked} random plants could be inverted"
        );
    }

    /// An input matrix that is already `[B_A; 0]` (no transformation, `Q = I`).
    #[test]
    fn precomputed_path_matches_the_generic_one_without_transformation() {
        let base = random_plant(5, 4, 2);
        let mut input = DMatrix::zeros(4, 2);
        input[(0, 0)] = 2.0;
        input[(1, 1)] = 1.5;
        input[(0, 1)] = 0.3;
        let plant = LinearPlant::new(
            base.mass().clone(),
            base.damping().clone(),
            base.stiffness().clone(),
            input,
            base.output_matrix().clone(),
        )
        .unwrap();
        let reference = moves(2);
        let mut settings = Settings::new(1e-3, 1e-2);
        let ff = solve_with(&plant, &reference, &settings, Path::Auto, &Cancel::never()).unwrap();
        assert_eq!(ff.q, DMatrix::identity(4, 4));
        assert!(compare(&plant, &reference, &settings));
        settings.mode = InversionMode::Benchmark;
        assert!(compare(&plant, &reference, &settings));
    }

    /// The thesis's feeder (Section 6.3.1) at its 10 us, one wave cycle.
    #[test]
    fn precomputed_path_matches_the_generic_one_on_the_feeder() {
        let plant = VibratoryFeeder::default().assemble().unwrap();
        let wave = feeder_wave(1);
        let mut settings = Settings::new(1e-5, 1e-4);
        settings.alpha = Some(0.99);
        assert!(plant.as_linear().is_some());
        assert!(compare(&plant, &wave, &settings));
    }
}
