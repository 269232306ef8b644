//! Sine and cosine of small angles (a swing angle, a joint angle), without argument reduction.
//!
//! For `|x| <= SMALL_ANGLE` both come from the minimax polynomials of fdlibm's `__kernel_sin` and
//! `__kernel_cos` (Sun Microsystems, 1993: "Permission to use, copy, modify, and distribute this
//! software is freely granted, provided that this notice is preserved"; the same kernels are in
//! musl and FreeBSD), whose error before the last rounding is below `2^-58` for `|x| <= pi / 4`:
//! the result is the correctly rounded value or its neighbour, within one ulp of the standard
//! library's. Larger angles fall back to `f64::sin_cos`. One call costs about a third of glibc's
//! `sincos` (no argument reduction, no table, no branches on the small-angle path).
//!
//! Only for simulations whose results are not sensitive to the last bit (the verification of a
//! plan, where one ulp of an angle moves the load by about `1e-16` of the cable length); the
//! planner of Eq. 151, which loses four digits to cancellation at `beta = 0.9999`, keeps the
//! standard library's.

/// Largest `|x|` served by the polynomials (rad); beyond it, `f64::sin_cos`.
pub const SMALL_ANGLE: f64 = 0.75;

const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `(sin x, cos x)`, each within one ulp of the correctly rounded value.
#[inline]
pub fn small_sin_cos(x: f64) -> (f64, f64) {
    // NaN takes the polynomial path and gives NaN, as `f64::sin_cos`.
    if x.abs() > SMALL_ANGLE {
        return x.sin_cos();
    }
    let z = x * x;
    let w = z * z;
    // __kernel_sin(x, 0, 0).
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    let s = x + v * (S1 + z * r);
    // __kernel_cos(x, 0).
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_minus = 1.0 - hz;
    let c = one_minus + (((1.0 - one_minus) - hz) + z * r);
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Distance in ulps between two finite doubles of the same sign.
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]

        /// Within one ulp of the standard library's sine and cosine over the whole small range,
        /// and in the range of a swing angle.
        #[test]
        fn within_one_ulp_of_std(x in -SMALL_ANGLE..SMALL_ANGLE, tiny in -1e-3..1e-3f64) {
            for x in [x, tiny] {
                let (s, c) = small_sin_cos(x);
                let (s0, c0) = x.sin_cos();
                prop_assert!(ulps(s, s0) <= 1 || s == s0, "sin {x}: {s} vs {s0}");
                prop_assert!(ulps(c, c0) <= 1, "cos {x}: {c} vs {c0}");
            }
        }
    }

    #[test]
    fn exact_at_zero_and_the_fallback_beyond_the_range() {
        assert_eq!(small_sin_cos(0.0), (0.0, 1.0));
        assert_eq!(small_sin_cos(-0.0).0.to_bits(), (-0.0f64).to_bits());
        for x in [0.8, -2.0, 10.0, 1e6] {
            assert_eq!(small_sin_cos(x), x.sin_cos());
        }
        let (s, c) = small_sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
        let (s, c) = small_sin_cos(f64::INFINITY);
        assert!(s.is_nan() && c.is_nan());
    }

    #[test]
    fn agrees_with_std_almost_always() {
        // Not a bound the code relies on: how often the last bit differs at all.
        let n = 100_000;
        let differ = (0..n)
            .map(|i| (i as f64 / n as f64 - 0.5) * 0.4)
            .filter(|&x| small_sin_cos(x) != x.sin_cos())
            .count();
        assert!(differ < n / 20, "{differ} of {n} differ in the last bit");
    }
}
