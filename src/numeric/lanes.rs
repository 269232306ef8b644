//! Two `f64` lanes that the compiler keeps in one SSE2 register: the arithmetic of two independent
//! computations written once, each lane computing exactly what the scalar code computes.
//!
//! Every operation is the IEEE operation of each lane (`addpd` is `addsd` twice): no fused
//! multiply-add, no reassociation, so a lane's result is the scalar expression's to the bit as long
//! as the expression is written in the same order.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Two `f64` lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(16))]
pub(crate) struct F64x2(pub [f64; 2]);

impl F64x2 {
    /// Both lanes `v`.
    #[inline(always)]
    pub(crate) const fn splat(v: f64) -> Self {
        F64x2([v, v])
    }
}

macro_rules! lanewise {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for F64x2 {
            type Output = F64x2;
            #[inline(always)]
            fn $method(self, rhs: F64x2) -> F64x2 {
                F64x2([self.0[0] $op rhs.0[0], self.0[1] $op rhs.0[1]])
            }
        }
        impl $trait<f64> for F64x2 {
            type Output = F64x2;
            #[inline(always)]
            fn $method(self, rhs: f64) -> F64x2 {
                F64x2([self.0[0] $op rhs, self.0[1] $op rhs])
            }
        }
        impl $trait<F64x2> for f64 {
            type Output = F64x2;
            #[inline(always)]
            fn $method(self, rhs: F64x2) -> F64x2 {
                F64x2([self $op rhs.0[0], self $op rhs.0[1]])
            }
        }
    };
}

lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl Neg for F64x2 {
    type Output = F64x2;
    #[inline(always)]
    fn neg(self) -> F64x2 {
        F64x2([-self.0[0], -self.0[1]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_lane_is_the_scalar_operation() {
        let (a, b) = (F64x2([0.1, -3.5e-300]), F64x2([0.7, 1e10]));
        let bits = |v: F64x2| v.0.map(f64::to_bits);
        for l in 0..2 {
            let (x, y) = (a.0[l], b.0[l]);
            assert_eq!(bits(a + b)[l], (x + y).to_bits());
            assert_eq!(bits(a - b)[l], (x - y).to_bits());
            assert_eq!(bits(a * b)[l], (x * y).to_bits());
            assert_eq!(bits(a / b)[l], (x / y).to_bits());
            assert_eq!(bits(-a)[l], (-x).to_bits());
            assert_eq!(bits(a * 3.0)[l], (x * 3.0).to_bits());
            assert_eq!(bits(3.0 - a)[l], (3.0 - x).to_bits());
        }
        assert_eq!(F64x2::splat(2.0), F64x2([2.0, 2.0]));
    }
}
