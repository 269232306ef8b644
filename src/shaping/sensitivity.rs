//! Residual vibration of an impulse sequence and its sensitivity curve.

use super::{Shaper, ShapingError};

/// Residual vibration of a mode `(omega, zeta)` after `shaper`, relative to one unit impulse
/// (Singer and Seering 1990): `exp(-zeta omega t_N) |sum A_i exp(zeta omega t_i) exp(j omega_d t_i)|`.
///
/// The factor `exp(-zeta omega t_N)` compares the shaped residual with that of a unit impulse at
/// the *last* impulse time `t_N` (the normalisation the EI tolerances are defined in); against an
/// unshaped command started at `t = 0` the ratio is `exp(zeta omega t_N)` times smaller.
///
/// A fraction: 0 means no residual vibration, 1 as much as the unshaped command; multiply by 100
/// for percent. Needs `omega > 0` and `0 <= zeta < 1` (the caller validates).
pub fn residual_vibration(shaper: &Shaper, omega: f64, zeta: f64) -> f64 {
    let wd = omega * (1.0 - zeta * zeta).sqrt();
    let tn = shaper.duration();
    let (mut c, mut s) = (0.0, 0.0);
    for imp in shaper.impulses() {
        // exp(zeta omega (t_i - t_N)) keeps the terms bounded for long shapers.
        let g = imp.amplitude * (zeta * omega * (imp.time - tn)).exp();
        let (sin, cos) = (wd * imp.time).sin_cos();
        c += g * cos;
        s += g * sin;
    }
    c.hypot(s)
}

/// Residual vibration against frequency, for a plant damping ratio.
#[derive(Debug, Clone, PartialEq)]
pub struct SensitivityCurve {
    /// Frequency over the reference (design) frequency.
    pub ratio: Vec<f64>,
    /// Frequency, rad/s.
    pub frequency: Vec<f64>,
    /// Residual vibration, percent of the unshaped command's.
    pub vibration_percent: Vec<f64>,
}

/// Sample `residual_vibration` at `points` frequencies `ratio * reference_frequency`, ratio
/// evenly spaced over `[ratio_min, ratio_max]` (`points >= 2`, `0 < ratio_min < ratio_max`).
pub fn sensitivity_curve(
    shaper: &Shaper,
    reference_frequency: f64,
    zeta: f64,
    ratio_min: f64,
    ratio_max: f64,
    points: usize,
) -> Result<SensitivityCurve, ShapingError> {
    if !(reference_frequency.is_finite() && reference_frequency > 0.0) {
        return Err(ShapingError::FrequencyNotPositive {
            frequency: reference_frequency,
        });
    }
    if !(zeta.is_finite() && (0.0..1.0).contains(&zeta)) {
        return Err(ShapingError::DampingOutOfRange {
            kind: "sensitivity",
            damping_ratio: zeta,
            min: 0.0,
            max: 1.0,
        });
    }
    let n = points.max(2);
    let mut curve = SensitivityCurve {
        ratio: Vec::with_capacity(n),
        frequency: Vec::with_capacity(n),
        vibration_percent: Vec::with_capacity(n),
    };
    for k in 0..n {
        let r = ratio_min + (ratio_max - ratio_min) * k as f64 / (n - 1) as f64;
        let w = r * reference_frequency;
        curve.ratio.push(r);
        curve.frequency.push(w);
        curve
            .vibration_percent
            .push(100.0 * residual_vibration(shaper, w, zeta));
    }
    Ok(curve)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shaping::testkit::simulated_residual;
    use crate::shaping::{Mode, ShaperKind};

    #[test]
    fn curve_agrees_with_simulation_off_the_design_frequency() {
        let w = 2.5;
        for kind in ShaperKind::ALL
            .into_iter()
            .filter(|k| *k != ShaperKind::Unshaped)
        {
            for z_design in [0.0, 0.08] {
                let s = Shaper::design(kind, Mode::new(w, z_design), 0.05).unwrap();
                for (r, z_plant) in [(0.6, 0.0), (0.8, 0.08), (1.25, 0.02), (1.7, 0.15)] {
                    let formula = residual_vibration(&s, r * w, z_plant);
                    let sim = simulated_residual(&s, r * w, z_plant, 3000);
                    assert!(
                        (formula - sim).abs() < 1e-8,
                        "{kind:?} r={r} z={z_plant}: {formula} vs {sim}"
                    );
                }
            }
        }
    }

    #[test]
    fn known_shapes_of_the_curves() {
        // Undamped ZV: V(r) = |cos(pi r / 2)|; ZVD: cos^2(pi r / 2).
        let zv = Shaper::design(ShaperKind::Zv, Mode::new(1.0, 0.0), 0.05).unwrap();
        let zvd = Shaper::design(ShaperKind::Zvd, Mode::new(1.0, 0.0), 0.05).unwrap();
        let c = sensitivity_curve(&zv, 1.0, 0.0, 0.2, 2.0, 91).unwrap();
        let d = sensitivity_curve(&zvd, 1.0, 0.0, 0.2, 2.0, 91).unwrap();
        for k in 0..91 {
            let x = (std::f64::consts::FRAC_PI_2 * c.ratio[k]).cos();
            assert!((c.vibration_percent[k] - 100.0 * x.abs()).abs() < 1e-10);
            assert!((d.vibration_percent[k] - 100.0 * x * x).abs() < 1e-10);
        }
        // Robustness ordering at a 20 % frequency error: EI < ZVD < MZV < ZV.
        let v = |k| {
            residual_vibration(
                &Shaper::design(k, Mode::new(1.0, 0.0), 0.05).unwrap(),
                0.8,
                0.0,
            )
        };
        assert!(v(ShaperKind::Ei) < v(ShaperKind::Zvd));
        assert!(v(ShaperKind::Zvd) < v(ShaperKind::Mzv));
        assert!(v(ShaperKind::Mzv) < v(ShaperKind::Zv));
        assert!(v(ShaperKind::Zv3) < v(ShaperKind::Zv));
        assert!(sensitivity_curve(&zv, -1.0, 0.0, 0.5, 1.5, 10).is_err());
        assert!(sensitivity_curve(&zv, 1.0, 1.0, 0.5, 1.5, 10).is_err());
    }

    #[test]
    fn multi_mode_vibration_is_the_product_of_the_factors() {
        let a = Shaper::design(ShaperKind::Zv, Mode::new(2.0, 0.0), 0.05).unwrap();
        let b = Shaper::design(ShaperKind::Ei, Mode::new(5.0, 0.0), 0.05).unwrap();
        let ab = a.convolve(&b);
        for w in [0.7, 1.9, 3.3, 5.2, 9.0] {
            for z in [0.0, 0.05] {
                let p = residual_vibration(&a, w, z) * residual_vibration(&b, w, z);
                assert!((residual_vibration(&ab, w, z) - p).abs() < 1e-12);
            }
        }
    }
}
