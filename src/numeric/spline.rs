//! Cubic interpolation of uniformly sampled data.

/// A not-a-knot-free *clamped* cubic spline through uniformly spaced samples.
///
/// End slopes are given (a rest-to-rest motion has zero end velocity); the spline is then
/// C2 inside and exact for cubic data. Evaluation is O(1) (uniform knots).
#[derive(Debug, Clone)]
pub struct CubicSpline {
    t0: f64,
    h: f64,
    inv_h: f64,
    /// Per interval `i`: `y = c0 + c1 u + c2 u^2 + c3 u^3`, `u = t - t_i` in `[0, h]`.
    coef: Vec<[f64; 4]>,
    first: f64,
    last: f64,
}

impl CubicSpline {
    /// Spline through `y[i]` at `t0 + i h` with end slopes `d0` and `dn`. Needs at least two samples.
    pub fn clamped(t0: f64, h: f64, y: Vec<f64>, d0: f64, dn: f64) -> Self {
        let n = y.len();
        assert!(
            n >= 2 && h > 0.0,
            "spline needs two samples and a positive step"
        );
        // Tridiagonal system for the knot second derivatives (clamped ends), solved by Thomas.
        let mut a = vec![h / 6.0; n];
        let mut b = vec![2.0 * h / 3.0; n];
        let mut c = vec![h / 6.0; n];
        let mut r = vec![0.0; n];
        b[0] = h / 3.0;
        c[0] = h / 6.0;
        r[0] = (y[1] - y[0]) / h - d0;
        b[n - 1] = h / 3.0;
        a[n - 1] = h / 6.0;
        r[n - 1] = dn - (y[n - 1] - y[n - 2]) / h;
        for i in 1..n - 1 {
            r[i] = (y[i + 1] - 2.0 * y[i] + y[i - 1]) / h;
        }
        a[0] = 0.0;
        c[n - 1] = 0.0;
        for i in 1..n {
            let w = a[i] / b[i - 1];
            b[i] -= w * c[i - 1];
            r[i] -= w * r[i - 1];
        }
        let mut m = vec![0.0; n];
        m[n - 1] = r[n - 1] / b[n - 1];
        for i in (0..n - 1).rev() {
            m[i] = (r[i] - c[i] * m[i + 1]) / b[i];
        }
        let coef = (0..n - 1)
            .map(|i| {
                let (y0, y1, m0, m1) = (y[i], y[i + 1], m[i], m[i + 1]);
                [
                    y0,
                    (y1 - y0) / h - h * (2.0 * m0 + m1) / 6.0,
                    m0 / 2.0,
                    (m1 - m0) / (6.0 * h),
                ]
            })
            .collect();
        CubicSpline {
            t0,
            h,
            inv_h: 1.0 / h,
            coef,
            first: y[0],
            last: y[n - 1],
        }
    }

    /// The cubic of each interval `i`, `[c0, c1, c2, c3]` with `y = c0 + c1 u + c2 u^2 + c3 u^3`
    /// and `u = t - t_i` in `[0, step]`.
    pub fn pieces(&self) -> &[[f64; 4]] {
        &self.coef
    }

    /// Knot spacing (s).
    pub fn step(&self) -> f64 {
        self.h
    }

    /// Acceleration only at `t` (zero outside the knots' span).
    #[inline]
    pub fn acceleration(&self, t: f64) -> f64 {
        let s = (t - self.t0) * self.inv_h;
        let n = self.coef.len();
        if s <= 0.0 || s >= n as f64 {
            return 0.0;
        }
        let i = (s as usize).min(n - 1);
        let u = t - (self.t0 + i as f64 * self.h);
        let [_, _, c2, c3] = self.coef[i];
        2.0 * c2 + 6.0 * c3 * u
    }

    /// Position, velocity and acceleration at `t` (held constant outside the knots' span, with zero rates).
    #[inline]
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let s = (t - self.t0) * self.inv_h;
        if s <= 0.0 {
            return (self.first, 0.0, 0.0);
        }
        let n = self.coef.len();
        if s >= n as f64 {
            return (self.last, 0.0, 0.0);
        }
        let i = (s as usize).min(n - 1);
        let u = t - (self.t0 + i as f64 * self.h);
        let [c0, c1, c2, c3] = self.coef[i];
        (
            c0 + u * (c1 + u * (c2 + u * c3)),
            c1 + u * (2.0 * c2 + u * 3.0 * c3),
            2.0 * c2 + 6.0 * c3 * u,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_a_cubic_exactly() {
        let f = |t: f64| 1.0 + 2.0 * t - 0.5 * t * t + 0.3 * t * t * t;
        let df = |t: f64| 2.0 - t + 0.9 * t * t;
        let h = 0.1;
        let y: Vec<f64> = (0..31).map(|i| f(i as f64 * h)).collect();
        let s = CubicSpline::clamped(0.0, h, y, df(0.0), df(3.0));
        for k in 0..300 {
            let t = k as f64 * 0.01 + 0.003;
            let (p, v, a) = s.eval(t);
            assert!((p - f(t)).abs() < 1e-10, "p at {t}");
            assert!((v - df(t)).abs() < 1e-9, "v at {t}");
            assert!((a - (-1.0 + 1.8 * t)).abs() < 1e-8, "a at {t}");
        }
    }
}
