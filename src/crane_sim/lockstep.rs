//! The two verification simulations of a crane plan (Eq. 144 under the platform as planned and as
//! executed from the decimated points) advanced together, one in each lane of [`F64x2`].
//!
//! Both integrate the same equation from rest with the same step over the same span; only their
//! platform splines differ. Each lane's arithmetic is [`simulate_swing`]'s, operation for
//! operation and in the same order (no fused multiply-add, no reassociation), so each lane's
//! series are the scalar simulation's to the bit; the compiler pairs the lanes' operations into
//! SSE2 instructions (`mulpd`, `divpd`, ...). On one core the pair costs about 30 % fewer
//! instructions than the two simulations one after the other (SSE2's two-operand form adds
//! register copies, and the platform splines are still evaluated one lane at a time).
//!
//! [`simulate_swing`]: super::simulate_swing

use super::crane::Eq144;
use super::{PlatformSpline, SimError, SwingSimulation};
use crate::cancel::Cancel;
use crate::model::Crane;
use crate::numeric::lanes::F64x2;
use crate::numeric::trig::small_sin_cos_x2;

/// [`super::simulate_swing`] under two platform motions at once: lane `i` is the simulation under
/// `platforms[i]`, with the scalar function's results and errors.
///
/// A lane that diverges stops recording and returns [`SimError::Diverged`] at the instant the
/// scalar simulation would; the other lane carries on (the stopped lane then follows its state, so
/// that both stay on the polynomial sines). A cancellation stops both lanes, as it would stop two
/// scalar simulations; progress is reported on the whole of `cancel`'s slice.
pub fn simulate_swing_pair(
    crane: &Crane,
    platforms: [&PlatformSpline; 2],
    t_end: f64,
    h: f64,
    cancel: &Cancel,
) -> [Result<SwingSimulation, SimError>; 2] {
    let n = (t_end / h).round() as usize;
    let new_out = || SwingSimulation {
        t: Vec::with_capacity(n + 1),
        load: [Vec::with_capacity(n + 1), Vec::with_capacity(n + 1)],
        theta: [Vec::with_capacity(n + 1), Vec::with_capacity(n + 1)],
    };
    let mut out = [new_out(), new_out()];
    let mut err: [Option<SimError>; 2] = [None, None];
    let eq = Eq144::of(crane);
    let l = eq.l;
    // The platform's acceleration per axis, the lanes side by side.
    let pair = |a: [[f64; 2]; 2]| [F64x2([a[0][0], a[1][0]]), F64x2([a[0][1], a[1][1]])];
    let accel = |t: f64| pair([platforms[0].acceleration(t), platforms[1].acceleration(t)]);
    // State [theta_x, theta_y, theta_x', theta_y'], each the two lanes.
    let mut x = [F64x2::splat(0.0); 4];
    let (half, sixth) = (0.5 * h, h / 6.0);
    for k in 0..=n {
        let t = k as f64 * h;
        let (p0, a0) = platforms[0].position_and_acceleration(t);
        let (p1, a1) = platforms[1].position_and_acceleration(t);
        let (sx, cx) = small_sin_cos_x2(x[0]);
        let (sy, cy) = small_sin_cos_x2(x[1]);
        // The load position of Eq. 142.
        let load = [
            pair([p0, p1])[0] + l * (sx * cy),
            pair([p0, p1])[1] + l * sy,
        ];
        for (lane, o) in out.iter_mut().enumerate() {
            if err[lane].is_none() {
                o.t.push(t);
                o.load[0].push(load[0].0[lane]);
                o.load[1].push(load[1].0[lane]);
                o.theta[0].push(x[0].0[lane]);
                o.theta[1].push(x[1].0[lane]);
            }
        }
        if k == n {
            break;
        }
        if k % 8192 == 0 {
            if let Err(stopped) = cancel.check() {
                for e in err.iter_mut().filter(|e| e.is_none()) {
                    *e = Some(stopped.into());
                }
                break;
            }
            cancel.report(k as f64 / n as f64);
        }
        // RK4 (as `numeric::rk4_step`, operation for operation).
        let qdd = eq.acc([(sx, cx), (sy, cy)], x[2], x[3], pair([a0, a1]));
        let k1 = [x[2], x[3], qdd[0], qdd[1]];
        let mid = accel(t + half);
        let x2: [F64x2; 4] = std::array::from_fn(|i| x[i] + k1[i] * half);
        let k2 = eq.f(&x2, mid);
        let x3: [F64x2; 4] = std::array::from_fn(|i| x[i] + k2[i] * half);
        let k3 = eq.f(&x3, mid);
        let x4: [F64x2; 4] = std::array::from_fn(|i| x[i] + k3[i] * h);
        let k4 = eq.f(&x4, accel(t + h));
        x = std::array::from_fn(|i| x[i] + (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * sixth);
        for (lane, e) in err.iter_mut().enumerate() {
            if e.is_none() && !x.iter().all(|v| v.0[lane].is_finite()) {
                *e = Some(SimError::Diverged { t });
            }
        }
        match err {
            [Some(_), Some(_)] => break,
            // The stopped lane follows the running one (its values are not recorded).
            [Some(_), None] => x.iter_mut().for_each(|v| v.0[0] = v.0[1]),
            [None, Some(_)] => x.iter_mut().for_each(|v| v.0[1] = v.0[0]),
            [None, None] => {}
        }
    }
    let [o0, o1] = out;
    let result = |e: Option<SimError>, o| e.map_or(Ok(o), Err);
    [result(err[0], o0), result(err[1], o1)]
}

/// The paired state derivative.
trait PairedDerivative {
    fn f(&self, x: &[F64x2; 4], a: [F64x2; 2]) -> [F64x2; 4];
}

impl PairedDerivative for Eq144 {
    /// The state's derivative (`simulate_swing`'s `f`).
    #[inline(always)]
    fn f(&self, x: &[F64x2; 4], a: [F64x2; 2]) -> [F64x2; 4] {
        let q = self.acc(
            [small_sin_cos_x2(x[0]), small_sin_cos_x2(x[1])],
            x[2],
            x[3],
            a,
        );
        [x[2], x[3], q[0], q[1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crane_sim::simulate_swing;

    fn assert_same(a: &SwingSimulation, b: &SwingSimulation) {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.t), bits(&b.t));
        for i in 0..2 {
            assert_eq!(bits(&a.load[i]), bits(&b.load[i]), "load {i}");
            assert_eq!(bits(&a.theta[i]), bits(&b.theta[i]), "theta {i}");
        }
    }

    /// A fast circle of radius 0.2 m sampled at `step`, the platform at rest after `t_move`;
    /// `jump`: from that instant on, the platform 1e300 m away (the simulation diverges).
    fn positions(step: f64, n: usize, t_move: f64, jump: Option<f64>) -> (Vec<f64>, Vec<f64>) {
        (0..=n)
            .map(|i| {
                let t = i as f64 * step;
                if jump.is_some_and(|tj| t >= tj) {
                    return (1e300, -1e300);
                }
                let s = (t.min(t_move) / t_move).powi(2) * (3.0 - 2.0 * (t.min(t_move) / t_move));
                let a = 2.0 * std::f64::consts::PI * s;
                (0.2 * a.cos() - 0.2, 0.2 * a.sin())
            })
            .unzip()
    }

    #[test]
    fn each_lane_is_the_scalar_simulation_to_the_bit() {
        let crane = Crane::table10();
        let cancel = Cancel::never();
        let (step, n) = (1e-3, 3000);
        let (x, y) = positions(step, n, 2.5, None);
        let fine = PlatformSpline::through(0.0, step, &x, &y);
        let xd: Vec<f64> = x.iter().step_by(16).copied().collect();
        let yd: Vec<f64> = y.iter().step_by(16).copied().collect();
        let coarse = PlatformSpline::through(0.0, 16.0 * step, &xd, &yd);
        let t_end = n as f64 * step;
        let [a, b] = simulate_swing_pair(&crane, [&fine, &coarse], t_end, step / 2.0, &cancel);
        let (a, b) = (a.unwrap(), b.unwrap());
        let a0 = simulate_swing(&crane, &fine, t_end, step / 2.0, &cancel).unwrap();
        let b0 = simulate_swing(&crane, &coarse, t_end, step / 2.0, &cancel).unwrap();
        assert_same(&a, &a0);
        assert_same(&b, &b0);
        // The two lanes did differ (the case tests the pairing, not one motion twice), and the
        // load swung out of the polynomials' tiny-angle branch.
        assert_ne!(a.load[0], b.load[0]);
        assert!(a.theta[0].iter().any(|th| th.abs() > 1e-3));
    }

    #[test]
    fn the_chapter7_test1_plan_and_its_decimation_to_the_bit() {
        // The verification of Chapter 7 test 1 (circle, 8 s, beta 0.9999, RK4 at 1 ms, 16 ms
        // output, verification at 0.5 ms over 14 s), as `verify_positions` runs it.
        let crane = Crane::table10();
        let cancel = Cancel::never();
        let traj = crate::motion::PlanarTrajectory::thesis_circle(2.0, 8.0, 4.0);
        let plan = crate::planning::plan(&crane, &traj, 0.9999, 1e-3, 14_000, &cancel).unwrap();
        let [x, y] = plan
            .platform
            .map(|k| k.iter().map(|k| k.p).collect::<Vec<f64>>());
        let decimate = |v: &[f64]| v.iter().step_by(16).copied().collect::<Vec<f64>>();
        let fine = PlatformSpline::through(0.0, 1e-3, &x, &y);
        let coarse = PlatformSpline::through(0.0, 0.016, &decimate(&x), &decimate(&y));
        let [a, b] = simulate_swing_pair(&crane, [&fine, &coarse], 14.0, 5e-4, &cancel);
        assert_same(
            &a.unwrap(),
            &simulate_swing(&crane, &fine, 14.0, 5e-4, &cancel).unwrap(),
        );
        assert_same(
            &b.unwrap(),
            &simulate_swing(&crane, &coarse, 14.0, 5e-4, &cancel).unwrap(),
        );
    }

    #[test]
    fn a_lane_that_diverges_stops_alone_where_the_scalar_simulation_does() {
        let crane = Crane::table10();
        let cancel = Cancel::never();
        let (step, n) = (1e-3, 2000);
        let (x, y) = positions(step, n, 1.5, None);
        let (xj, yj) = positions(step, n, 1.5, Some(0.7));
        let good = PlatformSpline::through(0.0, step, &x, &y);
        let bad = PlatformSpline::through(0.0, step, &xj, &yj);
        let t_end = n as f64 * step;
        let h = step / 2.0;
        let scalar_bad = simulate_swing(&crane, &bad, t_end, h, &cancel);
        let Err(SimError::Diverged { t: t_bad }) = scalar_bad else {
            panic!("the jump must make the scalar simulation diverge: {scalar_bad:?}");
        };
        // (The clamped spline spreads the jump back over earlier intervals: it diverges before
        // 0.7 s, but well after the start, so that the other lane runs on alone for most of it.)
        assert!(t_bad > 0.05 && t_bad < 0.7, "diverged at {t_bad}");
        let scalar_good = simulate_swing(&crane, &good, t_end, h, &cancel).unwrap();
        for order in [[&good, &bad], [&bad, &good]] {
            let results = simulate_swing_pair(&crane, order, t_end, h, &cancel);
            for (platform, result) in order.iter().zip(results) {
                if std::ptr::eq(*platform, &bad) {
                    assert_eq!(result.unwrap_err(), SimError::Diverged { t: t_bad });
                } else {
                    assert_same(&result.unwrap(), &scalar_good);
                }
            }
        }
        // Both lanes diverging: both errors, each at its own instant.
        let (xk, yk) = positions(step, n, 1.5, Some(0.3));
        let worse = PlatformSpline::through(0.0, step, &xk, &yk);
        let Err(SimError::Diverged { t: t_worse }) =
            simulate_swing(&crane, &worse, t_end, h, &cancel)
        else {
            panic!("the earlier jump must diverge too");
        };
        let [a, b] = simulate_swing_pair(&crane, [&bad, &worse], t_end, h, &cancel);
        assert_eq!(a.unwrap_err(), SimError::Diverged { t: t_bad });
        assert_eq!(b.unwrap_err(), SimError::Diverged { t: t_worse });
    }

    #[test]
    fn a_cancelled_pair_stops_both_lanes() {
        let crane = Crane::table10();
        let cancel = Cancel::never();
        let (x, y) = positions(1e-3, 1000, 0.8, None);
        let p = PlatformSpline::through(0.0, 1e-3, &x, &y);
        cancel.cancel();
        let [a, b] = simulate_swing_pair(&crane, [&p, &p], 1.0, 5e-4, &cancel);
        let scalar = simulate_swing(&crane, &p, 1.0, 5e-4, &cancel).unwrap_err();
        assert_eq!(a.unwrap_err(), scalar);
        assert_eq!(b.unwrap_err(), scalar);
    }
}
