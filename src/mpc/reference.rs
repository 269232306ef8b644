//! The reference over the prediction horizon, `r_v = N ρ(k)`, for the three formulations:
//!
//! - `ei` (Eq. 19): `ρ = r(k)`, `N = N_std = [I; I; ...; I]`: the reference held constant;
//! - `erd` (Eqs. 20-36): `ρ = x_r(k)`, the reference's position and speed (Eq. 21) or position,
//!   speed and acceleration (Eq. 27) at `k`, `N = N_erd = [C_r A_r; ...; C_r A_r^{N_p}]` (Eq. 36),
//!   with `A_r` fitted by Dynamic Mode Decomposition (Eq. 25, or the truncated SVD of Eq. 32) on the
//!   designed reference sampled at the sample time over the whole task;
//! - `preview`: `ρ = [r(k+1); ...; r(k+N_p)]`, the true future samples, `N = I`. A benchmark, not
//!   ERD.

// Dense numerical kernels index several arrays with one loop variable.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Complex, DMatrix, DVector};

use super::MpcError;
use crate::cancel::Cancel;
use crate::motion::{Kinematics, Reference};

/// How the reference enters the prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Formulation {
    /// Embedded integrator, reference held over the horizon (Eq. 19).
    Ei,
    /// Embedded reference dynamics (Eqs. 20-36).
    Erd,
    /// The true future reference samples.
    Preview,
}

impl Formulation {
    /// Wire name.
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Ei => "ei",
            Formulation::Erd => "erd",
            Formulation::Preview => "preview",
        }
    }
}

/// The state of the ERD reference model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ReferenceModelKind {
    /// `x_r = [p; s]` (Eq. 21).
    PositionVelocity,
    /// `x_r = [p; s; a]` (Eq. 27).
    PositionVelocityAcceleration,
}

impl ReferenceModelKind {
    /// Wire name.
    pub fn name(self) -> &'static str {
        match self {
            ReferenceModelKind::PositionVelocity => "position_velocity",
            ReferenceModelKind::PositionVelocityAcceleration => "position_velocity_acceleration",
        }
    }

    /// Entries of `x_r` per output (2 or 3).
    pub fn states_per_output(self) -> usize {
        match self {
            ReferenceModelKind::PositionVelocity => 2,
            ReferenceModelKind::PositionVelocityAcceleration => 3,
        }
    }
}

/// An autonomous reference model fitted by DMD.
#[derive(Debug, Clone, PartialEq)]
pub struct Dmd {
    /// `A_r` (`n_r x n_r`).
    pub a_r: DMatrix<f64>,
    /// `C_r = [I 0 (0)]` (`n_out x n_r`, Eq. 26).
    pub c_r: DMatrix<f64>,
    /// Singular values of the snapshot matrix `X_r` (Eq. 30).
    pub singular_values: Vec<f64>,
    /// Rank used in the pseudoinverse.
    pub rank: usize,
    /// Eigenvalues of `A_r`.
    pub eigenvalues: Vec<Complex<f64>>,
}

/// `x_r` at one instant from the reference's kinematics (outputs stacked by derivative, Eq. 21/27).
pub fn reference_state(kind: ReferenceModelKind, k: &[Kinematics], out: &mut [f64]) {
    let p = k.len();
    for (i, ki) in k.iter().enumerate() {
        out[i] = ki.p;
        out[p + i] = ki.v;
        if kind == ReferenceModelKind::PositionVelocityAcceleration {
            out[2 * p + i] = ki.a;
        }
    }
}

impl Dmd {
    /// Fit `A_r = X_r^1 V Σ⁻¹ Uᵀ` (Eq. 32; with every singular value above `1e-12 σ_max`, this
    /// is the pseudoinverse of Eq. 25) on the snapshots `X_r` (columns `1..N_s−1`) and `X_r^1`
    /// (columns `2..N_s`), where `snapshots` holds `x_r(k)` in its columns.
    pub fn fit(
        snapshots: &DMatrix<f64>,
        outputs: usize,
        rank: Option<usize>,
    ) -> Result<Self, MpcError> {
        let nr = snapshots.nrows();
        let ns = snapshots.ncols();
        if ns < 3 {
            return Err(MpcError::setting(
                "reference",
                "the reference needs at least 3 samples for the reference model",
            ));
        }
        let x = snapshots.columns(0, ns - 1);
        let x1 = snapshots.columns(1, ns - 1);
        // SVD of the n_r x n_r Gram matrix X Xᵀ = U Σ² Uᵀ gives U and Σ without the long V;
        // X⁺ = Xᵀ U Σ⁻² Uᵀ, so A_r = (X1 Xᵀ) U_r Σ_r⁻² U_rᵀ.
        let gram = x * x.transpose();
        let cross = x1 * x.transpose();
        let svd = gram.svd(true, false);
        let Some(u) = svd.u else {
            return Err(MpcError::setting(
                "reference",
                "the DMD decomposition failed",
            ));
        };
        let sigma2 = svd.singular_values;
        let singular_values: Vec<f64> = sigma2.iter().map(|s| s.max(0.0).sqrt()).collect();
        let smax = singular_values.first().copied().unwrap_or(0.0);
        let auto = singular_values.iter().filter(|s| **s > 1e-9 * smax).count();
        let r = rank.unwrap_or(auto).min(auto).min(nr);
        if r == 0 {
            return Err(MpcError::setting(
                "reference",
                "the reference is identically zero: nothing to fit",
            ));
        }
        let ur = u.columns(0, r);
        let mut inv = DMatrix::zeros(r, r);
        for i in 0..r {
            inv[(i, i)] = 1.0 / sigma2[i];
        }
        let a_r = &cross * ur * inv * ur.transpose();
        let mut c_r = DMatrix::zeros(outputs, nr);
        c_r.view_mut((0, 0), (outputs, outputs))
            .fill_with_identity();
        let eigenvalues = super::model::sorted(crate::numeric::eigenvalues_or_nan(a_r.clone()));
        Ok(Dmd {
            a_r,
            c_r,
            singular_values,
            rank: r,
            eigenvalues,
        })
    }

    /// `N_erd` (Eq. 36) for `N_p` steps.
    pub fn prediction_map(&self, np: usize) -> DMatrix<f64> {
        let p = self.c_r.nrows();
        let nr = self.a_r.nrows();
        let mut n = DMatrix::zeros(p * np, nr);
        let mut ca = &self.c_r * &self.a_r;
        for i in 0..np {
            n.view_mut((i * p, 0), (p, nr)).copy_from(&ca);
            ca = &ca * &self.a_r;
        }
        n
    }
}

/// Prediction error of a reference model over the horizon: RMS and max over every sample `k` of
/// the task and every horizon step, against the true reference (held after its end).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PredictionError {
    /// Largest `|r(k+i|k) − r(k+i)|`.
    pub max: f64,
    /// RMS over all `k, i` and outputs.
    pub rms: f64,
}

/// The reference of one run: samples of `r, r', r''` at every step of the run plus the horizon,
/// the formulation's map `N` and the reference model.
#[derive(Debug, Clone)]
pub struct ReferencePlan {
    /// The formulation.
    pub formulation: Formulation,
    /// The ERD state used (meaningful for `erd`).
    pub kind: ReferenceModelKind,
    /// Number of outputs.
    pub outputs: usize,
    /// Prediction horizon.
    pub np: usize,
    /// Samples `k = 0, ..., steps + N_p` of each output: `(p, v, a)`.
    pub samples: Vec<Vec<Kinematics>>,
    /// Number of samples of the task itself (the DMD's `N_s`).
    pub task_samples: usize,
    /// `N` of `r_v = N ρ`.
    pub map: DMatrix<f64>,
    /// The DMD model (`erd` only).
    pub dmd: Option<Dmd>,
}

impl ReferencePlan {
    /// Sample `reference` at `sample_time` over `steps` steps plus the horizon and build the
    /// formulation's map. `steps` is the number of control steps of the run.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        reference: &dyn Reference,
        formulation: Formulation,
        kind: ReferenceModelKind,
        rank: Option<usize>,
        sample_time: f64,
        np: usize,
        steps: usize,
        cancel: &Cancel,
    ) -> Result<Self, MpcError> {
        let p = reference.dim();
        let total = steps + np + 1;
        let mut samples = Vec::with_capacity(total);
        let mut buf = vec![Kinematics::default(); p];
        for k in 0..total {
            if k % 4096 == 0 {
                cancel.check()?;
            }
            reference.eval(k as f64 * sample_time, &mut buf);
            samples.push(buf.clone());
        }
        let task_samples = ((reference.end_time() / sample_time).round() as usize + 1).max(3);
        let (map, dmd) = match formulation {
            Formulation::Ei => {
                let mut n = DMatrix::zeros(p * np, p);
                for i in 0..np {
                    n.view_mut((i * p, 0), (p, p)).fill_with_identity();
                }
                (n, None)
            }
            Formulation::Preview => (DMatrix::identity(p * np, p * np), None),
            Formulation::Erd => {
                let nr = kind.states_per_output() * p;
                let mut snaps = DMatrix::zeros(nr, task_samples);
                let mut col = vec![0.0; nr];
                for k in 0..task_samples {
                    let s = match samples.get(k) {
                        Some(s) => s.clone(),
                        None => {
                            reference.eval(k as f64 * sample_time, &mut buf);
                            buf.clone()
                        }
                    };
                    reference_state(kind, &s, &mut col);
                    for (i, v) in col.iter().enumerate() {
                        snaps[(i, k)] = *v;
                    }
                }
                cancel.check()?;
                let dmd = Dmd::fit(&snaps, p, rank)?;
                (dmd.prediction_map(np), Some(dmd))
            }
        };
        Ok(ReferencePlan {
            formulation,
            kind,
            outputs: p,
            np,
            samples,
            task_samples,
            map,
            dmd,
        })
    }

    /// Size of `ρ`.
    pub fn parameter_len(&self) -> usize {
        self.map.ncols()
    }

    /// The sample at step `k` (held past the end).
    pub fn at(&self, k: usize) -> &[Kinematics] {
        let last = self.samples.len() - 1;
        &self.samples[k.min(last)]
    }

    /// `ρ(k)` into `out` (`parameter_len()` entries).
    pub fn parameter(&self, k: usize, out: &mut [f64]) {
        let p = self.outputs;
        match self.formulation {
            Formulation::Ei => {
                for (o, s) in out.iter_mut().zip(self.at(k)) {
                    *o = s.p;
                }
            }
            Formulation::Erd => reference_state(self.kind, self.at(k), out),
            Formulation::Preview => {
                for i in 0..self.np {
                    for (j, s) in self.at(k + 1 + i).iter().enumerate() {
                        out[i * p + j] = s.p;
                    }
                }
            }
        }
    }

    /// Horizon prediction error of this plan's `N ρ(k)` over the task's samples.
    pub fn prediction_error(&self, cancel: &Cancel) -> Result<PredictionError, MpcError> {
        let p = self.outputs;
        let mut rho = vec![0.0; self.parameter_len()];
        let mut max: f64 = 0.0;
        let mut sum = 0.0;
        let mut count = 0usize;
        let mut pred = DVector::zeros(self.map.nrows());
        for k in 0..self.task_samples {
            if k % 256 == 0 {
                cancel.check()?;
            }
            self.parameter(k, &mut rho);
            pred.gemv(1.0, &self.map, &DVector::from_column_slice(&rho), 0.0);
            for i in 0..self.np {
                for (j, s) in self.at(k + 1 + i).iter().enumerate() {
                    let e = pred[i * p + j] - s.p;
                    max = max.max(e.abs());
                    sum += e * e;
                    count += 1;
                }
            }
        }
        Ok(PredictionError {
            max,
            rms: (sum / count.max(1) as f64).sqrt(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::Moves;

    fn cycle(task: f64) -> Moves {
        crate::mpc::pick_place_cycle(task)
    }

    /// DMD on an exactly linear autonomous signal recovers its operator (a sampled harmonic
    /// oscillator: `A_r` is the rotation by `ω T`).
    #[test]
    fn dmd_recovers_a_rotation() {
        let (w, t) = (2.0, 0.01);
        let mut x = DMatrix::zeros(2, 400);
        for k in 0..400 {
            let th = w * t * k as f64;
            x[(0, k)] = th.cos();
            x[(1, k)] = -w * th.sin();
        }
        let d = Dmd::fit(&x, 1, None).unwrap();
        let exact = nalgebra::Matrix2::new(
            (w * t).cos(),
            (w * t).sin() / w,
            -w * (w * t).sin(),
            (w * t).cos(),
        );
        for i in 0..2 {
            for j in 0..2 {
                assert!((d.a_r[(i, j)] - exact[(i, j)]).abs() < 1e-9);
            }
        }
    }

    /// Golden case: DMD of the 3 s pick-place-pick cycle has eigenvalues on (within 1e-3 of) the
    /// unit circle, the dominant pair at about the cycle's frequency `1 / (2 T_task)`; the ERD
    /// horizon prediction error is a small fraction of the held reference's.
    #[test]
    fn dmd_of_the_3s_cycle() {
        let r = cycle(3.0);
        let t = 1e-3;
        let cancel = Cancel::never();
        for kind in [
            ReferenceModelKind::PositionVelocity,
            ReferenceModelKind::PositionVelocityAcceleration,
        ] {
            let erd = ReferencePlan::new(&r, Formulation::Erd, kind, None, t, 140, 6000, &cancel)
                .unwrap();
            let dmd = erd.dmd.as_ref().unwrap();
            for e in &dmd.eigenvalues {
                assert!((e.norm() - 1.0).abs() < 2e-3, "{:?}", dmd.eigenvalues);
            }
            let f = dmd
                .eigenvalues
                .iter()
                .map(|e| e.im.atan2(e.re).abs() / (2.0 * std::f64::consts::PI * t))
                .fold(0.0, f64::max);
            let f_cycle = 1.0 / 6.0;
            assert!(f > 0.5 * f_cycle && f < 3.5 * f_cycle, "frequency {f} Hz");
            let held =
                ReferencePlan::new(&r, Formulation::Ei, kind, None, t, 140, 6000, &cancel).unwrap();
            let e_erd = erd.prediction_error(&cancel).unwrap();
            let e_held = held.prediction_error(&cancel).unwrap();
            assert!(e_erd.rms < 0.1 * e_held.rms, "{e_erd:?} vs {e_held:?}");
        }
    }

    #[test]
    fn preview_is_the_true_future() {
        let r = cycle(1.0);
        let plan = ReferencePlan::new(
            &r,
            Formulation::Preview,
            ReferenceModelKind::PositionVelocity,
            None,
            1e-3,
            10,
            2000,
            &Cancel::never(),
        )
        .unwrap();
        let e = plan.prediction_error(&Cancel::never()).unwrap();
        assert_eq!(e.max, 0.0);
    }
}
