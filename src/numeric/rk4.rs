//! The classical fourth-order Runge-Kutta method: every RK4 of tiptrack.
//!
//! - [`rk4_step`]: one step for any state that is a vector space (static or dynamic vectors).
//! - [`Rk4`]: the same step in place, with preallocated stage buffers, for the inner loops of the
//!   inversion and its verification.
//! - [`rk4_amplification`]: the stability polynomial, to check that a linear mode is integrated
//!   without growth.
//! - [`crate::numeric::lti`]: RK4 of a linear time-invariant system precomputed as matrices
//!   ([`crate::numeric::LtiRk4`]); the same method to round-off.

use std::ops::{Add, Mul};

use nalgebra::DVector;

/// One RK4 step of `x' = f(t, x)` from `(t, x)` with step `h`.
///
/// Works for nalgebra's static and dynamic vectors alike (any `Clone` type with `+` and `* f64`).
pub fn rk4_step<X, F>(f: &mut F, t: f64, x: &X, h: f64) -> X
where
    X: Clone + Add<Output = X> + Mul<f64, Output = X>,
    F: FnMut(f64, &X) -> X,
{
    let k1 = f(t, x);
    let k2 = f(t + 0.5 * h, &(x.clone() + k1.clone() * (0.5 * h)));
    let k3 = f(t + 0.5 * h, &(x.clone() + k2.clone() * (0.5 * h)));
    let k4 = f(t + h, &(x.clone() + k3.clone() * h));
    x.clone() + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// [`Rk4::step_with_k1`] for a state of `N` numbers on the stack (no buffers, no allocation): the
/// same operations in the same order, so the same numbers. `f(t, x)` is the derivative (`None`
/// stops the step), `k1` is `f(t, x)` already evaluated; `false` if a stage returned `None`.
#[inline]
pub fn rk4_step_array<const N: usize, F>(
    f: &mut F,
    t: f64,
    x: &mut [f64; N],
    k1: &[f64; N],
    h: f64,
) -> bool
where
    F: FnMut(f64, &[f64; N]) -> Option<[f64; N]>,
{
    let stage = |a: f64, k: &[f64; N]| -> [f64; N] { std::array::from_fn(|i| a * k[i] + x[i]) };
    let Some(k2) = f(t + 0.5 * h, &stage(0.5 * h, k1)) else {
        return false;
    };
    let Some(k3) = f(t + 0.5 * h, &stage(0.5 * h, &k2)) else {
        return false;
    };
    let Some(k4) = f(t + h, &stage(h, &k3)) else {
        return false;
    };
    for (a, k) in [
        (h / 6.0, k1),
        (h / 3.0, &k2),
        (h / 3.0, &k3),
        (h / 6.0, &k4),
    ] {
        for (xi, ki) in x.iter_mut().zip(k) {
            *xi += a * ki;
        }
    }
    true
}

/// Whether the RK4 stability polynomial `R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24` has `|R| <= bound`
/// at `z = h * lambda`: the test that a linear mode `lambda` is integrated without growth.
pub fn rk4_amplification(h: f64, re: f64, im: f64) -> f64 {
    use nalgebra::Complex;
    let z = Complex::new(h * re, h * im);
    let r = Complex::new(1.0, 0.0) + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0;
    r.norm()
}

/// Buffers of an RK4 step for a state of fixed size.
pub struct Rk4 {
    k1: DVector<f64>,
    k2: DVector<f64>,
    k3: DVector<f64>,
    k4: DVector<f64>,
    tmp: DVector<f64>,
}

impl Rk4 {
    /// Buffers for states of size `n`.
    pub fn new(n: usize) -> Self {
        Rk4 {
            k1: DVector::zeros(n),
            k2: DVector::zeros(n),
            k3: DVector::zeros(n),
            k4: DVector::zeros(n),
            tmp: DVector::zeros(n),
        }
    }

    /// The slope buffer of the first stage: fill it with `f(t, x)` and call [`Rk4::step_with_k1`]
    /// to reuse a derivative that the caller needed anyway.
    pub(crate) fn k1_mut(&mut self) -> &mut DVector<f64> {
        &mut self.k1
    }

    /// One step of `x' = f(t, x)` from `(t, x)`, in place; `f(t, x, out)` writes the derivative.
    pub fn step<F>(&mut self, f: &mut F, t: f64, x: &mut DVector<f64>, h: f64) -> bool
    where
        F: FnMut(f64, &DVector<f64>, &mut DVector<f64>) -> bool,
    {
        if !f(t, x, &mut self.k1) {
            return false;
        }
        self.step_with_k1(f, t, x, h)
    }

    /// As [`Rk4::step`], with `k1` already holding `f(t, x)`.
    pub(crate) fn step_with_k1<F>(
        &mut self,
        f: &mut F,
        t: f64,
        x: &mut DVector<f64>,
        h: f64,
    ) -> bool
    where
        F: FnMut(f64, &DVector<f64>, &mut DVector<f64>) -> bool,
    {
        self.tmp.copy_from(x);
        self.tmp.axpy(0.5 * h, &self.k1, 1.0);
        if !f(t + 0.5 * h, &self.tmp, &mut self.k2) {
            return false;
        }
        self.tmp.copy_from(x);
        self.tmp.axpy(0.5 * h, &self.k2, 1.0);
        if !f(t + 0.5 * h, &self.tmp, &mut self.k3) {
            return false;
        }
        self.tmp.copy_from(x);
        self.tmp.axpy(h, &self.k3, 1.0);
        if !f(t + h, &self.tmp, &mut self.k4) {
            return false;
        }
        x.axpy(h / 6.0, &self.k1, 1.0);
        x.axpy(h / 3.0, &self.k2, 1.0);
        x.axpy(h / 3.0, &self.k3, 1.0);
        x.axpy(h / 6.0, &self.k4, 1.0);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn harmonic_oscillator_fourth_order() {
        // x'' = -x, exact solution cos t; the global error of RK4 falls as h^4.
        let err = |h: f64| {
            let mut x = Vector2::new(1.0, 0.0);
            let n = (1.0 / h).round() as usize;
            for i in 0..n {
                x = rk4_step(
                    &mut |_t, x: &Vector2<f64>| Vector2::new(x[1], -x[0]),
                    i as f64 * h,
                    &x,
                    h,
                );
            }
            (x[0] - 1.0f64.cos()).abs()
        };
        let ratio = err(0.02) / err(0.01);
        assert!((ratio - 16.0).abs() < 1.0, "order ratio {ratio}");
    }

    #[test]
    fn amplification_matches_stability_boundary() {
        // On the real axis RK4 is stable for h*lambda in [-2.785, 0].
        assert!(rk4_amplification(1.0, -2.78, 0.0) <= 1.0);
        assert!(rk4_amplification(1.0, -2.80, 0.0) > 1.0);
    }

    #[test]
    fn rk4_matches_the_generic_step() {
        fn f(_t: f64, x: &DVector<f64>, out: &mut DVector<f64>) -> bool {
            out[0] = x[1];
            out[1] = -x[0] - 0.1 * x[1];
            true
        }
        let mut g = |t: f64, x: &DVector<f64>| {
            let mut o = DVector::zeros(2);
            f(t, x, &mut o);
            o
        };
        let mut f = f;
        let mut x = DVector::from_vec(vec![1.0, 0.0]);
        let mut y = x.clone();
        let mut rk = Rk4::new(2);
        for i in 0..100 {
            let t = i as f64 * 0.01;
            rk.step(&mut f, t, &mut x, 0.01);
            y = rk4_step(&mut g, t, &y, 0.01);
        }
        assert!((x - y).norm() < 1e-14);
    }

    #[test]
    fn the_array_step_is_the_buffered_step() {
        // Same operations in the same order: the same bits.
        let mut f = |t: f64, x: &DVector<f64>, out: &mut DVector<f64>| {
            out[0] = x[1];
            out[1] = -x[0].sin() - 0.1 * x[1] + t.cos();
            true
        };
        let mut g = |t: f64, x: &[f64; 2]| Some([x[1], -x[0].sin() - 0.1 * x[1] + t.cos()]);
        let mut x = DVector::from_vec(vec![1.0, 0.0]);
        let mut y = [1.0, 0.0];
        let mut rk = Rk4::new(2);
        for i in 0..100 {
            let t = i as f64 * 0.01;
            assert!(rk.step(&mut f, t, &mut x, 0.01));
            let k1 = g(t, &y).unwrap();
            assert!(rk4_step_array(&mut g, t, &mut y, &k1, 0.01));
        }
        assert_eq!(x.as_slice(), &y);
        assert!(!rk4_step_array(
            &mut |_, _| None,
            0.0,
            &mut y,
            &[0.0; 2],
            0.01
        ));
    }
}
