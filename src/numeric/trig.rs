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

use super::lanes::F64x2;

/// Largest `|x|` served by the polynomials (rad); beyond it, `f64::sin_cos`.
pub(crate) const SMALL_ANGLE: f64 = 0.75;

/// `2^-27`: below it `x^3 / 6` and `x^2 / 2` are under half an ulp of `x` and of 1.
const TINY: f64 = 7.450_580_596_923_828e-9;

const S1: f64 = f64::from_bits(0xbfc55555_55555549); // -1.66666666666666324348e-1
const S2: f64 = f64::from_bits(0x3f811111_1110f8a6); // 8.33333333332248946124e-3
const S3: f64 = f64::from_bits(0xbf2a01a0_19c161d5); // -1.98412698298579493134e-4
const S4: f64 = f64::from_bits(0x3ec71de3_57b1fe7d); // 2.75573137070700676789e-6
const S5: f64 = f64::from_bits(0xbe5ae5e6_8a2b9ceb); // -2.50507602534068634195e-8
const S6: f64 = f64::from_bits(0x3de5d93a_5acfd57c); // 1.58969099521155010221e-10

const C1: f64 = f64::from_bits(0x3fa55555_5555554c); // 4.16666666666666019037e-2
const C2: f64 = f64::from_bits(0xbf56c16c_16c15177); // -1.38888888888741095749e-3
const C3: f64 = f64::from_bits(0x3efa01a0_19cb1590); // 2.48015872894767294178e-5
const C4: f64 = f64::from_bits(0xbe927e4f_809c52ad); // -2.75573143513906633035e-7
const C5: f64 = f64::from_bits(0x3e21ee9e_bdb4b1c4); // 2.08757232129817482790e-9
const C6: f64 = f64::from_bits(0xbda8fae9_be8838d4); // -1.13596475577881948265e-11

/// `(sin x, cos x)`, each within one ulp of the correctly rounded value.
#[inline]
pub(crate) fn small_sin_cos(x: f64) -> (f64, f64) {
    // NaN takes the polynomial path and gives NaN, as `f64::sin_cos`.
    if x.abs() > SMALL_ANGLE {
        return x.sin_cos();
    }
    if x.abs() < TINY {
        // sin x rounds to x and cos x to 1 (as fdlibm's, which also keeps the sign of -0).
        return (x, 1.0);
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

/// [`small_sin_cos`] of two angles at once, in the two lanes of [`F64x2`]: each lane's sine and
/// cosine are `small_sin_cos`'s to the bit (the same polynomials, operation for operation, on both
/// lanes, and the same tiny-angle values; a lane beyond the polynomials' range sends both lanes
/// through the scalar function).
#[inline(always)]
pub(crate) fn small_sin_cos_x2(x: F64x2) -> (F64x2, F64x2) {
    let [a, b] = [x.0[0].abs(), x.0[1].abs()];
    // NaN takes the polynomial path, as in `small_sin_cos`.
    if a > SMALL_ANGLE || b > SMALL_ANGLE {
        let [(s0, c0), (s1, c1)] = [small_sin_cos(x.0[0]), small_sin_cos(x.0[1])];
        return (F64x2([s0, s1]), F64x2([c0, c1]));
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
    // The tiny-angle branch of `small_sin_cos`, lane by lane.
    let tiny = |i: usize, v: f64| if [a, b][i] < TINY { x.0[i] } else { v };
    let one = |i: usize, v: f64| if [a, b][i] < TINY { 1.0 } else { v };
    (
        F64x2([tiny(0, s.0[0]), tiny(1, s.0[1])]),
        F64x2([one(0, c.0[0]), one(1, c.0[1])]),
    )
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

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(5_000))]

        /// Each lane of the paired function is the scalar function's to the bit, on the
        /// polynomials' range, at its edges and beyond.
        #[test]
        fn the_pair_is_the_scalar_function_per_lane(
            x in -SMALL_ANGLE..SMALL_ANGLE,
            y in -1.0..1.0f64,
            pick in 0usize..8,
        ) {
            let special = [0.0, -0.0, 1e-9, TINY, SMALL_ANGLE, 0.8, f64::NAN, y];
            for pair in [[x, y], [y, x], [x, special[pick]], [special[pick], x]] {
                let (s, c) = small_sin_cos_x2(F64x2(pair));
                for (l, &v) in pair.iter().enumerate() {
                    let (s0, c0) = small_sin_cos(v);
                    // A NaN is a NaN (its payload is not a result).
                    let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
                    prop_assert!(same(s.0[l], s0), "sin {}: {} vs {}", v, s.0[l], s0);
                    prop_assert!(same(c.0[l], c0), "cos {}: {} vs {}", v, c.0[l], c0);
                }
            }
        }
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
