//! A motion reference convolved with a shaper.

use super::Shaper;
use crate::motion::{Kinematics, Reference};

/// Outputs evaluated on the stack; references of higher dimension fall back to a heap buffer.
const STACK_DIM: usize = 8;

/// `sum_i A_i y(t - t_i)`: the reference `y` convolved with the impulses of a shaper, per output.
///
/// Exact in position, velocity and acceleration (the sum of shifted, scaled copies of `y, y', y''`).
/// Before its start the inner reference must hold its initial value (every tiptrack reference
/// does), so the shaped one starts at rest too. The motion ends, and the whole trajectory ends, one
/// shaper duration later than the inner reference's.
///
/// The inner reference is boxed so that a `Box<dyn Reference>` from a request can be shaped as is.
pub struct ShapedReference<R: ?Sized = dyn Reference> {
    shaper: Shaper,
    inner: Box<R>,
}

impl<R: Reference + ?Sized> ShapedReference<R> {
    /// Shape `inner` with `shaper`.
    pub fn new(inner: Box<R>, shaper: Shaper) -> Self {
        ShapedReference { inner, shaper }
    }

    /// The unshaped reference.
    pub fn inner(&self) -> &R {
        &self.inner
    }

    fn accumulate(&self, t: f64, out: &mut [Kinematics], buf: &mut [Kinematics]) {
        out.fill(Kinematics::default());
        for imp in self.shaper.impulses() {
            self.inner.eval(t - imp.time, buf);
            for (o, b) in out.iter_mut().zip(buf.iter()) {
                o.p += imp.amplitude * b.p;
                o.v += imp.amplitude * b.v;
                o.a += imp.amplitude * b.a;
            }
        }
    }
}

impl<R: Reference + ?Sized> Reference for ShapedReference<R> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn motion_end(&self) -> f64 {
        self.inner.motion_end() + self.shaper.duration()
    }

    fn end_time(&self) -> f64 {
        self.inner.end_time() + self.shaper.duration()
    }

    fn eval(&self, t: f64, out: &mut [Kinematics]) {
        let dim = out.len();
        if dim <= STACK_DIM {
            let mut buf = [Kinematics::default(); STACK_DIM];
            self.accumulate(t, out, &mut buf[..dim]);
        } else {
            let mut buf = vec![Kinematics::default(); dim];
            self.accumulate(t, out, &mut buf);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::Law;
    use crate::numeric::rk4_step;
    use crate::shaping::{residual_vibration, Mode, ShaperKind};
    use nalgebra::Vector2;

    /// A two-axis rest-to-rest move with `Law`, starting at `start`.
    struct Move {
        law: Law,
        start: f64,
        duration: f64,
        hold: f64,
        to: [f64; 2],
    }

    impl Reference for Move {
        fn dim(&self) -> usize {
            2
        }
        fn motion_end(&self) -> f64 {
            self.start + self.duration
        }
        fn end_time(&self) -> f64 {
            self.motion_end() + self.hold
        }
        fn eval(&self, t: f64, out: &mut [Kinematics]) {
            let (s, v, a) = self.law.eval(t - self.start, self.duration);
            for (o, to) in out.iter_mut().zip(self.to) {
                *o = Kinematics {
                    p: to * s,
                    v: to * v,
                    a: to * a,
                };
            }
        }
    }

    fn sample_move() -> Move {
        Move {
            law: Law::Poly7,
            start: 0.5,
            duration: 2.0,
            hold: 1.0,
            to: [0.3, -0.2],
        }
    }

    #[test]
    fn is_the_sum_of_shifted_copies_with_consistent_derivatives() {
        let shaper = Shaper::design(ShaperKind::Zvd, Mode::new(3.2, 0.01), 0.05).unwrap();
        let r = ShapedReference::new(Box::new(sample_move()), shaper.clone());
        assert_eq!(r.motion_end(), 2.5 + shaper.duration());
        assert_eq!(r.end_time(), 3.5 + shaper.duration());
        let mut o = [Kinematics::default(); 2];
        let mut lo = [Kinematics::default(); 2];
        let mut hi = [Kinematics::default(); 2];
        let h = 1e-5;
        for k in 0..200 {
            let t = k as f64 * r.end_time() / 199.0;
            r.eval(t, &mut o);
            // Direct sum, written out independently of `accumulate`.
            let m = sample_move();
            let mut p0 = 0.0;
            for imp in shaper.impulses() {
                p0 += imp.amplitude * 0.3 * m.law.eval(t - imp.time - m.start, m.duration).0;
            }
            assert!((o[0].p - p0).abs() < 1e-14);
            r.eval(t - h, &mut lo);
            r.eval(t + h, &mut hi);
            for i in 0..2 {
                assert!(
                    (o[i].v - (hi[i].p - lo[i].p) / (2.0 * h)).abs() < 1e-7,
                    "v at {t}"
                );
                assert!(
                    (o[i].a - (hi[i].v - lo[i].v) / (2.0 * h)).abs() < 1e-6,
                    "a at {t}"
                );
            }
        }
        // At rest before the start and after the shaped motion, at the target.
        r.eval(0.0, &mut o);
        assert_eq!(o[0], Kinematics::default());
        r.eval(r.motion_end() + 1e-9, &mut o);
        assert!((o[0].p - 0.3).abs() < 1e-12 && (o[1].p + 0.2).abs() < 1e-12);
        assert!(o[0].v.abs() < 1e-9 && o[0].a.abs() < 1e-6);
    }

    /// A linear pendulum driven by the shaped platform acceleration is at rest after the move; the
    /// unshaped one swings. (x'' + 2 zeta w x' + w^2 x = -a_platform, the small-angle crane.)
    #[test]
    fn shaped_move_leaves_a_driven_pendulum_at_rest() {
        let (w, z) = (3.19, 0.001);
        let residual = |r: &dyn Reference| {
            let mut x = Vector2::zeros();
            let h = 1e-3;
            let n = (r.end_time() / h).ceil() as usize;
            let mut k = [Kinematics::default(); 2];
            for i in 0..n {
                let mut f = |t: f64, x: &Vector2<f64>| {
                    r.eval(t, &mut k);
                    Vector2::new(x[1], -w * w * x[0] - 2.0 * z * w * x[1] - k[0].a)
                };
                x = rk4_step(&mut f, i as f64 * h, &x, h);
            }
            (x[0] * x[0] + (x[1] / w).powi(2)).sqrt()
        };
        let plain = residual(&sample_move());
        for kind in [
            ShaperKind::Zv,
            ShaperKind::Zvd,
            ShaperKind::Mzv,
            ShaperKind::Zv3,
        ] {
            let shaper = Shaper::design(kind, Mode::new(w, z), 0.05).unwrap();
            let shaped = residual(&ShapedReference::new(Box::new(sample_move()), shaper));
            assert!(
                shaped < 1e-9 * plain.max(1e-3) + 1e-10,
                "{kind:?}: {shaped:e} vs unshaped {plain:e}"
            );
        }
        let ei = Shaper::design(ShaperKind::Ei, Mode::new(w, z), 0.05).unwrap();
        let shaped = residual(&ShapedReference::new(Box::new(sample_move()), ei.clone()));
        let bound = residual_vibration(&ei, w, z) * plain;
        assert!(shaped <= 1.01 * bound + 1e-9, "EI: {shaped:e} > {bound:e}");
        assert!(
            plain > 1e-3,
            "the unshaped move must excite the pendulum: {plain:e}"
        );
    }
}
