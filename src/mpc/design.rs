//! The controller's design, for running it elsewhere: discrete and augmented models, gains, the
//! parametric QP, the reference model, closed-loop poles and disk margins.
//!
//! Disk margins (Blight, Dailey and Gangsaas 1994; Seiler, Packard and Gahinet 2020), balanced
//! (`σ = 0`) form, evaluated on the unit circle `z = e^{jωT}`, `ω` up to the Nyquist frequency:
//!
//! - *input loop*: the loop broken at the plant input, `L(z) = K_x (zI − A)⁻¹ B` in augmented
//!   coordinates (the integrator `u = Δu / (1 − z⁻¹)` is inside), `α = 1 / max_ω σ̄(S − I/2)`,
//!   `S = (I + L)⁻¹` (exact for one input);
//! - *multiloop on the measured channels*: the loop broken at the `2n` measured states
//!   `x_d = [θ; θ']`, `L_m(z) = G(z) K_c(z)` with `G = (zI − A_d)⁻¹ B_d` and
//!   `K_c = K_Δ + K_y C_d z / (z − 1)` (`K_x = [K_Δ K_y]`), perturbed simultaneously by
//!   independent complex gains: `α = 1 / μ(S_m − I/2)`, with `μ` bounded above by
//!   `σ̄(D (S_m − I/2) D⁻¹)` for an Osborne-balanced diagonal `D`, so the reported `α` is a lower
//!   bound (guaranteed) of the multiloop margin.
//!
//! A disk margin `α` guarantees stability for every simultaneous gain and phase change in the
//! disk; its pure gain margin is `±20 log10((2 + α)/(2 − α))` dB and its pure phase margin
//! `2 atan(α / 2)`. The current loop's low pass that the thesis adds (1 kHz) is not included.

// Dense numerical kernels index several arrays with one loop variable.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Complex, DMatrix};

use super::condense::Condensed;
use super::model::{sorted, Augmented, DiscreteModel};
use super::reference::{PredictionError, ReferencePlan};
use super::{MpcError, MpcSettings};
use crate::cancel::Cancel;
use crate::model::{linearize, Plant};
use crate::motion::Reference;

/// A disk margin and the pure gain and phase margins it guarantees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiskMargin {
    /// Disk size `α` (`0 < α ≤ 2`; infinite gain margin when `α ≥ 2`).
    pub alpha: f64,
    /// Symmetric gain margin (dB).
    pub gain_margin_db: f64,
    /// Phase margin (degrees).
    pub phase_margin_deg: f64,
    /// Frequency of the worst point (rad/s).
    pub frequency: f64,
}

impl DiskMargin {
    fn from_peak(peak: f64, frequency: f64) -> Self {
        let alpha = 1.0 / peak.max(f64::MIN_POSITIVE);
        let gain = if alpha >= 2.0 {
            f64::INFINITY
        } else {
            20.0 * ((2.0 + alpha) / (2.0 - alpha)).log10()
        };
        DiskMargin {
            alpha,
            gain_margin_db: gain,
            phase_margin_deg: (2.0 * (alpha / 2.0).atan()).to_degrees(),
            frequency,
        }
    }
}

/// Everything computed offline for one formulation.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The discrete model.
    pub model: DiscreteModel,
    /// The augmented model.
    pub augmented: Augmented,
    /// The reference plan of the run.
    pub plan: ReferencePlan,
    /// The parametric QP and gains.
    pub condensed: Condensed,
    /// Closed-loop poles of the unconstrained law (discrete).
    pub closed_loop_poles: Vec<Complex<f64>>,
    /// Their largest magnitude.
    pub spectral_radius: f64,
}

/// Build the controller of `settings` for `plant` and `reference` over `steps` control steps.
pub fn prepare(
    plant: &dyn Plant,
    settings: &MpcSettings,
    reference: &dyn Reference,
    steps: usize,
    cancel: &Cancel,
) -> Result<Prepared, MpcError> {
    let outputs = plant.inputs();
    settings.validate(plant.inputs(), outputs)?;
    if reference.dim() != outputs {
        return Err(MpcError::setting(
            "reference.start",
            format!(
                "needs {outputs} entries (one per output), has {}",
                reference.dim()
            ),
        ));
    }
    let lin = linearize(plant);
    let model = DiscreteModel::from_linearization(&lin, settings.sample_time)?;
    let augmented = model.augmented();
    cancel.check()?;
    let plan = ReferencePlan::new(
        reference,
        settings.formulation,
        settings.reference_model,
        settings.rank,
        settings.sample_time,
        settings.prediction_horizon,
        steps,
        cancel,
    )?;
    cancel.check()?;
    let condensed = Condensed::new(&augmented, settings, &plan.map)?;
    let cl = condensed.closed_loop(&augmented);
    let closed_loop_poles = sorted(crate::numeric::eigenvalues_or_nan(cl.clone()));
    let spectral_radius = closed_loop_poles
        .iter()
        .map(|p| p.norm())
        .fold(0.0, f64::max);
    if spectral_radius.is_nan() || spectral_radius >= 1.0 - 1e-12 {
        return Err(MpcError::Unstable { spectral_radius });
    }
    Ok(Prepared {
        model,
        augmented,
        plan,
        condensed,
        closed_loop_poles,
        spectral_radius,
    })
}

/// The design of one formulation (see the module docs).
#[derive(Debug, Clone)]
pub struct MpcDesign {
    /// Models, reference plan, QP and closed loop.
    pub prepared: Prepared,
    /// Continuous poles of the linearised plant (rad/s).
    pub poles: Vec<Complex<f64>>,
    /// Continuous transmission zeros (rad/s).
    pub zeros: Vec<Complex<f64>>,
    /// Horizon prediction error of the formulation's reference.
    pub prediction_error: PredictionError,
    /// Horizon prediction error of the held reference (Eq. 19), for comparison.
    pub held_prediction_error: PredictionError,
    /// Input-loop disk margin.
    pub input_margin: DiskMargin,
    /// Multiloop disk margin on the measured channels (a guaranteed lower bound).
    pub multiloop_margin: DiskMargin,
}

/// Design the controller of `settings` for `plant` and `reference`.
pub fn design(
    plant: &dyn Plant,
    settings: &MpcSettings,
    reference: &dyn Reference,
    cancel: &Cancel,
) -> Result<MpcDesign, MpcError> {
    let steps = (reference.end_time() / settings.sample_time).round() as usize;
    let prepared = prepare(plant, settings, reference, steps, cancel)?;
    let prediction_error = prepared.plan.prediction_error(cancel)?;
    let held = if settings.formulation == super::Formulation::Ei {
        prediction_error
    } else {
        let mut s = settings.clone();
        s.formulation = super::Formulation::Ei;
        ReferencePlan::new(
            reference,
            s.formulation,
            s.reference_model,
            None,
            s.sample_time,
            s.prediction_horizon,
            steps,
            cancel,
        )?
        .prediction_error(cancel)?
    };
    let (input_margin, multiloop_margin) = disk_margins(&prepared, cancel)?;
    Ok(MpcDesign {
        poles: prepared.model.continuous_poles(),
        zeros: prepared.model.continuous_zeros(),
        prepared,
        prediction_error,
        held_prediction_error: held,
        input_margin,
        multiloop_margin,
    })
}

type CMat = DMatrix<Complex<f64>>;

fn complex(m: &DMatrix<f64>) -> CMat {
    m.map(|v| Complex::new(v, 0.0))
}

/// Largest singular value of a small complex matrix.
fn sigma_max(m: &CMat) -> f64 {
    m.clone().svd(false, false).singular_values.max()
}

/// `σ̄(D M D⁻¹)` for an Osborne-balanced positive diagonal `D`: an upper bound of `μ(M)` for
/// diagonal complex perturbations.
fn mu_upper(m: &CMat) -> f64 {
    let n = m.nrows();
    let mut d = vec![1.0; n];
    let abs = m.map(|v| v.norm());
    for _ in 0..30 {
        for i in 0..n {
            let mut row = 0.0;
            let mut col = 0.0;
            for j in 0..n {
                if j != i {
                    row += abs[(i, j)] * d[i] / d[j];
                    col += abs[(j, i)] * d[j] / d[i];
                }
            }
            if row > 0.0 && col > 0.0 {
                d[i] *= (col / row).sqrt();
            }
        }
    }
    let scaled = CMat::from_fn(n, n, |i, j| m[(i, j)] * (d[i] / d[j]));
    sigma_max(&scaled).min(sigma_max(m))
}

/// Input-loop and multiloop disk margins of the unconstrained law.
pub fn disk_margins(p: &Prepared, cancel: &Cancel) -> Result<(DiskMargin, DiskMargin), MpcError> {
    let t = p.model.sample_time;
    let aug = &p.augmented;
    let kx = &p.condensed.state_gain;
    let ns = p.model.states();
    let m = p.model.inputs();
    let k_delta = kx.columns(0, ns).into_owned();
    let k_y = kx.columns(ns, p.model.outputs()).into_owned();
    let (a, b) = (complex(&aug.a), complex(&aug.b));
    let (ad, bd) = (complex(&p.model.a_d), complex(&p.model.b_d));
    let (ckx, ckd, cky, ccd) = (
        complex(kx),
        complex(&k_delta),
        complex(&k_y),
        complex(&p.model.c_d),
    );
    let na = aug.a.nrows();
    let nyq = std::f64::consts::PI / t;
    let points = 1500;
    let w0: f64 = 1e-2;
    let mut input = (0.0, 0.0);
    let mut multi = (0.0, 0.0);
    let half = Complex::new(0.5, 0.0);
    for i in 0..points {
        if i % 64 == 0 {
            cancel.check()?;
        }
        let w = w0 * (nyq * 0.999 / w0).powf(i as f64 / (points - 1) as f64);
        let z = Complex::from_polar(1.0, w * t);
        // input loop
        let zi_a = CMat::identity(na, na) * z - &a;
        let Some(res) = zi_a.try_inverse() else {
            continue;
        };
        let l = &ckx * res * &b;
        let Some(s) = (CMat::identity(m, m) + &l).try_inverse() else {
            continue;
        };
        let peak = sigma_max(&(s - CMat::identity(m, m) * half));
        if peak > input.0 {
            input = (peak, w);
        }
        // multiloop at the measured states
        let Some(g) = (CMat::identity(ns, ns) * z - &ad)
            .try_inverse()
            .map(|r| r * &bd)
        else {
            continue;
        };
        let kc = &ckd + &cky * &ccd * (z / (z - Complex::new(1.0, 0.0)));
        let lm = &g * kc;
        let Some(sm) = (CMat::identity(ns, ns) + lm).try_inverse() else {
            continue;
        };
        let peak = mu_upper(&(sm - CMat::identity(ns, ns) * half));
        if peak > multi.0 {
            multi = (peak, w);
        }
    }
    Ok((
        DiskMargin::from_peak(input.0, input.1),
        DiskMargin::from_peak(multi.0, multi.1),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::two_link_arm::TwoLinkArm;
    use crate::mpc::{Formulation, ReferenceModelKind};

    fn table2(formulation: Formulation) -> MpcSettings {
        MpcSettings::table2(
            formulation,
            ReferenceModelKind::PositionVelocityAcceleration,
        )
    }

    /// Golden case (ERRATA item 17): `K_x` is the same for `ei` and `erd`, and so are the
    /// closed-loop poles and the margins; only the reference gain differs.
    #[test]
    fn ei_and_erd_share_the_state_gain() {
        let arm = TwoLinkArm::default();
        let r = crate::mpc::pick_place_cycle(3.0);
        let c = Cancel::never();
        let ei = design(&arm, &table2(Formulation::Ei), &r, &c).unwrap();
        let erd = design(&arm, &table2(Formulation::Erd), &r, &c).unwrap();
        let (a, b) = (
            &ei.prepared.condensed.state_gain,
            &erd.prepared.condensed.state_gain,
        );
        assert!((a - b).amax() <= 1e-12 * a.amax());
        assert!((ei.prepared.spectral_radius - erd.prepared.spectral_radius).abs() < 1e-12);
        assert!(ei.prepared.spectral_radius < 1.0);
        assert!((ei.input_margin.alpha - erd.input_margin.alpha).abs() < 1e-9);
        assert!((ei.multiloop_margin.alpha - erd.multiloop_margin.alpha).abs() < 1e-9);
        assert_ne!(
            ei.prepared.condensed.reference_gain.ncols(),
            erd.prepared.condensed.reference_gain.ncols()
        );
        // ERD predicts the reference far better than the held reference (Fig. 3).
        assert!(erd.prediction_error.rms < 0.1 * erd.held_prediction_error.rms);
    }

    /// The input-loop disk margin of one input matches the Nyquist distance: at the worst
    /// frequency `|S − 1/2| = 1/α` (cross-check of the definition by a direct evaluation).
    #[test]
    fn input_margin_is_consistent() {
        let arm = TwoLinkArm::default();
        let r = crate::mpc::pick_place_cycle(3.0);
        let d = design(&arm, &table2(Formulation::Ei), &r, &Cancel::never()).unwrap();
        let m = d.input_margin;
        assert!(m.alpha > 0.0 && m.alpha <= 2.0, "{m:?}");
        assert!(m.gain_margin_db > 0.0 && m.phase_margin_deg > 0.0);
        let p = &d.prepared;
        let z = Complex::from_polar(1.0, m.frequency * 1e-3);
        let na = p.augmented.a.nrows();
        let res = (CMat::identity(na, na) * z - complex(&p.augmented.a))
            .try_inverse()
            .unwrap();
        let l = (complex(&p.condensed.state_gain) * res * complex(&p.augmented.b))[(0, 0)];
        let s = Complex::new(1.0, 0.0) / (Complex::new(1.0, 0.0) + l);
        assert!(((s - 0.5).norm() - 1.0 / m.alpha).abs() < 1e-9);
        assert!(d.multiloop_margin.alpha <= 2.0 && d.multiloop_margin.alpha > 0.0);
    }
}
