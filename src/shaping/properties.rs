//! Property tests of the shapers' defining invariants over random modes (frequency, damping,
//! tolerance), where the unit tests of `shaper` check chosen grids and closed forms.

use proptest::prelude::*;

use super::{residual_vibration, Mode, Shaper, ShaperKind};

const ZERO_VIBRATION: [ShaperKind; 3] = [ShaperKind::Zv, ShaperKind::Zvd, ShaperKind::Mzv];
const EI_FAMILY: [ShaperKind; 3] = [ShaperKind::Ei, ShaperKind::Ei2, ShaperKind::Ei3];

/// A random kind with a damping ratio inside its design range.
fn kind_and_damping() -> impl Strategy<Value = (ShaperKind, f64)> {
    (0..ShaperKind::ALL.len(), 0.0..0.999f64).prop_map(|(i, u)| {
        let kind = ShaperKind::ALL[i];
        let (lo, hi) = kind.damping_range();
        (kind, lo + u * (hi.min(0.95) - lo))
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// ZV, ZVD and MZV leave no vibration at their design mode, whatever the mode.
    #[test]
    fn zero_vibration_shapers_cancel_their_design_mode(
        i in 0..3usize, w in 0.05..500.0f64, z in 0.0..0.9f64
    ) {
        let kind = ZERO_VIBRATION[i];
        let s = Shaper::design(kind, Mode::new(w, z), 0.05).unwrap();
        let v = residual_vibration(&s, w, z);
        prop_assert!(v < 1e-12, "{kind:?} w={w} z={z}: {v:e}");
        // ZVD also has zero slope there (derivative with respect to frequency).
        if kind == ShaperKind::Zvd {
            let dw = 1e-4 * w;
            let slope = (residual_vibration(&s, w + dw, z) - residual_vibration(&s, w - dw, z)) / (2.0 * dw);
            prop_assert!(slope.abs() * w < 1e-5, "ZVD slope {slope:e}");
        }
    }

    /// The EI family stays within its tolerance (plus the fits' few tenths of a percent) at the
    /// design frequency, and the shaped motion vibrates less than the unshaped one there.
    #[test]
    fn ei_family_meets_its_tolerance_at_the_design_mode(
        i in 0..3usize, w in 0.05..500.0f64, u in 0.0..1.0f64
    ) {
        let kind = EI_FAMILY[i];
        let z = u * kind.damping_range().1;
        let s = Shaper::design(kind, Mode::new(w, z), 0.05).unwrap();
        let v = residual_vibration(&s, w, z);
        prop_assert!(v <= 0.05 + 2.5e-3, "{kind:?} w={w} z={z}: {v}");
    }

    /// Every shaper: amplitudes positive and summing to one, the first at t = 0, times increasing,
    /// and the duration a fixed fraction of the damped period (scale invariance in frequency).
    #[test]
    fn causal_form_and_scaling((kind, z) in kind_and_damping(), w in 0.05..500.0f64, k in 0.1..10.0f64) {
        let s = Shaper::design(kind, Mode::new(w, z), 0.05).unwrap();
        let imp = s.impulses();
        let sum: f64 = imp.iter().map(|i| i.amplitude).sum();
        prop_assert!((sum - 1.0).abs() < 1e-13, "{kind:?} sum {sum}");
        prop_assert_eq!(imp[0].time, 0.0);
        prop_assert!(imp.windows(2).all(|p| p[1].time > p[0].time));
        prop_assert!(imp.iter().all(|i| i.amplitude > 0.0));
        // The same mode k times faster: the same amplitudes, times divided by k.
        let f = Shaper::design(kind, Mode::new(k * w, z), 0.05).unwrap();
        prop_assert_eq!(f.impulses().len(), imp.len());
        for (a, b) in imp.iter().zip(f.impulses()) {
            prop_assert!((a.amplitude - b.amplitude).abs() < 1e-12);
            prop_assert!((a.time - k * b.time).abs() < 1e-9 * a.time.max(1.0));
        }
    }

    /// Residual vibration of a convolution is the product of the factors' at every frequency.
    #[test]
    fn convolution_multiplies_residuals(
        i in 0..3usize, w1 in 0.1..50.0f64, w2 in 0.1..50.0f64, z in 0.0..0.3f64, r in 0.3..3.0f64
    ) {
        let kind = ZERO_VIBRATION[i];
        let a = Shaper::design(kind, Mode::new(w1, z), 0.05).unwrap();
        let b = Shaper::design(kind, Mode::new(w2, z), 0.05).unwrap();
        let ab = a.convolve(&b);
        let w = r * w1;
        let product = residual_vibration(&a, w, z) * residual_vibration(&b, w, z);
        prop_assert!((residual_vibration(&ab, w, z) - product).abs() < 1e-9, "{kind:?}");
        let sum: f64 = ab.impulses().iter().map(|i| i.amplitude).sum();
        prop_assert!((sum - 1.0).abs() < 1e-13);
    }
}
