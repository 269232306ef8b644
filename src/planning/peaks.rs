//! Peaks of the platform motion a controller executes, and the limits they are held to.
//!
//! A controller that receives platform positions every `output_step` is modelled, as in the
//! verification, by the clamped cubic spline through them (zero end velocity, ERRATA item 10).
//! On each interval of that spline the velocity is a quadratic, the acceleration linear and the
//! jerk constant, so the peaks are found interval by interval: per axis exactly (the velocity at
//! the ends and at the vertex of its quadratic, the acceleration at the knots, the jerk as the
//! interval's constant); for the norm of the planar velocity, at nine equally spaced instants and
//! the two axes' vertices of each interval (the norm of a quadratic curve; the samples miss its
//! maximum by `O((output_step / 8)^2 jerk)`, below 1e-6 m/s for the thesis's cases), the norms of the
//! acceleration and the jerk exactly (convex on a segment, constant).
//!
//! Limits follow Ruckig's convention for the per-axis bounds (`max_velocity`, `max_acceleration`,
//! `max_jerk`, one entry per axis, symmetric: `|v_x| <= max_velocity[0]`) and keep tiptrack's norms
//! of the planar motion (`platform_speed`, `platform_acceleration`, `platform_jerk`).

use super::CranePlan;
use crate::numeric::CubicSpline;

/// Peaks of a planar platform motion (m/s, m/s^2, m/s^3): norms and per axis (x, y).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Peaks {
    /// Peak speed (norm of the planar velocity).
    pub speed: f64,
    /// Peak acceleration (norm).
    pub acceleration: f64,
    /// Peak jerk (norm).
    pub jerk: f64,
    /// Peak `|v|` per axis.
    pub velocity_xy: [f64; 2],
    /// Peak `|a|` per axis.
    pub acceleration_xy: [f64; 2],
    /// Peak `|j|` per axis.
    pub jerk_xy: [f64; 2],
}

impl Peaks {
    /// Peaks of the clamped cubic splines through positions `x(i), y(i)` at `i * step` (the
    /// motion the verification simulates). Zero for fewer than two samples.
    pub fn of_positions(x: &[f64], y: &[f64], step: f64) -> Peaks {
        if x.len() < 2 || x.len() != y.len() || step.is_nan() || step <= 0.0 {
            return Peaks::default();
        }
        let sx = CubicSpline::clamped(0.0, step, x.to_vec(), 0.0, 0.0);
        let sy = CubicSpline::clamped(0.0, step, y.to_vec(), 0.0, 0.0);
        let h = sx.step();
        let mut p = Peaks::default();
        let (mut speed, mut acceleration, mut jerk) =
            (NormMax::default(), NormMax::default(), NormMax::default());
        for (cx, cy) in sx.pieces().iter().zip(sy.pieces()) {
            let vel = |c: &[f64; 4], u: f64| c[1] + u * (2.0 * c[2] + u * 3.0 * c[3]);
            let acc = |c: &[f64; 4], u: f64| 2.0 * c[2] + 6.0 * c[3] * u;
            // The vertex of each axis's velocity quadratic, where it lies inside the interval.
            let vertex = |c: &[f64; 4]| {
                (c[3] != 0.0)
                    .then(|| -c[2] / (3.0 * c[3]))
                    .filter(|u| *u > 0.0 && *u < h)
            };
            let mut instants = [0.0; 11];
            let mut n = 0;
            for k in 0..=8 {
                instants[n] = h * k as f64 / 8.0;
                n += 1;
            }
            for u in [vertex(cx), vertex(cy)].into_iter().flatten() {
                instants[n] = u;
                n += 1;
            }
            for &u in &instants[..n] {
                let (vx, vy) = (vel(cx, u), vel(cy, u));
                speed.add(vx, vy);
                p.velocity_xy[0] = p.velocity_xy[0].max(vx.abs());
                p.velocity_xy[1] = p.velocity_xy[1].max(vy.abs());
            }
            for u in [0.0, h] {
                let (ax, ay) = (acc(cx, u), acc(cy, u));
                acceleration.add(ax, ay);
                p.acceleration_xy[0] = p.acceleration_xy[0].max(ax.abs());
                p.acceleration_xy[1] = p.acceleration_xy[1].max(ay.abs());
            }
            let (jx, jy) = (6.0 * cx[3], 6.0 * cy[3]);
            jerk.add(jx, jy);
            p.jerk_xy[0] = p.jerk_xy[0].max(jx.abs());
            p.jerk_xy[1] = p.jerk_xy[1].max(jy.abs());
        }
        (p.speed, p.acceleration, p.jerk) = (speed.max(), acceleration.max(), jerk.max());
        p
    }

    /// Peaks of `plan` as a controller executes it from every `ratio`-th position (at
    /// `ratio * plan.step`); `ratio` 1 gives the motion at the integration step.
    pub fn executed(plan: &CranePlan, ratio: usize) -> Peaks {
        let ratio = ratio.max(1);
        let x: Vec<f64> = plan.platform[0]
            .iter()
            .step_by(ratio)
            .map(|k| k.p)
            .collect();
        let y: Vec<f64> = plan.platform[1]
            .iter()
            .step_by(ratio)
            .map(|k| k.p)
            .collect();
        Peaks::of_positions(&x, &y, plan.step * ratio as f64)
    }
}

/// The largest `hypot(a, b)` of a sequence, calling `hypot` at the end only for the pairs whose
/// `a^2 + b^2` comes within a relative `1e-9` of the largest: the others are smaller by far more
/// than the roundoff of either, so the maximum is the one of every `hypot`, to the bit.
#[derive(Debug, Default)]
struct NormMax {
    max2: f64,
    /// The pairs that may hold the maximum, with their squares.
    candidates: Vec<[f64; 3]>,
    /// The largest `hypot` of the pairs whose squares underflow (below 1e-200) or are NaN, taken
    /// directly (zeros are skipped: their `hypot` is zero).
    direct: f64,
}

impl NormMax {
    const CLOSE: f64 = 1.0 - 1e-9;

    #[inline]
    fn add(&mut self, a: f64, b: f64) {
        let s = a * a + b * b;
        if s >= 1e-200 {
            if s >= self.max2 * Self::CLOSE {
                if s > self.max2 {
                    self.max2 = s;
                    if self.candidates.len() >= 64 {
                        let floor = s * Self::CLOSE;
                        self.candidates.retain(|c| c[2] >= floor);
                    }
                }
                self.candidates.push([a, b, s]);
            }
        } else if s.is_nan() || a != 0.0 || b != 0.0 {
            self.direct = self.direct.max(a.hypot(b));
        }
    }

    /// The largest `hypot` (zero for none, NaNs ignored as by `f64::max`).
    fn max(&self) -> f64 {
        self.candidates
            .iter()
            .fold(self.direct, |m: f64, c| m.max(c[0].hypot(c[1])))
    }
}

/// Platform limits: norms of the planar motion and Ruckig-style per-axis bounds. `None` is no
/// limit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Limits {
    /// Max speed, norm of the planar velocity (m/s).
    pub platform_speed: Option<f64>,
    /// Max acceleration (norm) (m/s^2).
    pub platform_acceleration: Option<f64>,
    /// Max jerk (norm) (m/s^3).
    pub platform_jerk: Option<f64>,
    /// Max `|v|` per axis, x and y (m/s).
    pub max_velocity: Option<[f64; 2]>,
    /// Max `|a|` per axis (m/s^2).
    pub max_acceleration: Option<[f64; 2]>,
    /// Max `|j|` per axis (m/s^3).
    pub max_jerk: Option<[f64; 2]>,
}

/// One limit a motion exceeds.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitViolation {
    /// The limit's field name (`platform_speed`, `max_jerk`, ...).
    pub limit: &'static str,
    /// What is exceeded, with the values.
    pub message: String,
}

const AXES: [&str; 2] = ["x", "y"];

impl Limits {
    /// Whether any limit is set.
    pub fn any(&self) -> bool {
        *self != Limits::default()
    }

    /// Whether `peaks` respect every limit.
    pub fn respected(&self, peaks: &Peaks) -> bool {
        self.violations(peaks).is_empty()
    }

    /// The limits `peaks` exceed, in words with the values (empty when all are respected).
    pub fn violations(&self, peaks: &Peaks) -> Vec<LimitViolation> {
        let mut out = Vec::new();
        let norms = [
            (
                "platform_speed",
                "speed",
                self.platform_speed,
                peaks.speed,
                "m/s",
            ),
            (
                "platform_acceleration",
                "acceleration",
                self.platform_acceleration,
                peaks.acceleration,
                "m/s^2",
            ),
            (
                "platform_jerk",
                "jerk",
                self.platform_jerk,
                peaks.jerk,
                "m/s^3",
            ),
        ];
        for (limit, what, bound, peak, unit) in norms {
            if let Some(b) = bound.filter(|b| peak > *b) {
                out.push(LimitViolation {
                    limit,
                    message: format!(
                        "peak platform {what} {peak:.4} {unit} exceeds the limit {b} {unit}"
                    ),
                });
            }
        }
        let axes = [
            (
                "max_velocity",
                "velocity",
                self.max_velocity,
                peaks.velocity_xy,
                "m/s",
            ),
            (
                "max_acceleration",
                "acceleration",
                self.max_acceleration,
                peaks.acceleration_xy,
                "m/s^2",
            ),
            ("max_jerk", "jerk", self.max_jerk, peaks.jerk_xy, "m/s^3"),
        ];
        for (limit, what, bound, peak, unit) in axes {
            let Some(b) = bound else { continue };
            for i in 0..2 {
                if peak[i] > b[i] {
                    out.push(LimitViolation {
                        limit,
                        message: format!(
                            "peak platform {what} along {} {:.4} {unit} exceeds the limit {} {unit}",
                            AXES[i], peak[i], b[i]
                        ),
                    });
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::Kinematics;
    use proptest::prelude::*;

    proptest! {
        /// The largest norm is the largest `hypot` of all the pairs, to the bit: rising and
        /// falling sequences, ties to 1e-12, zeros and tiny values among them.
        #[test]
        fn norm_max_equals_every_hypot(
            pairs in proptest::collection::vec((-10.0f64..10.0, -10.0f64..10.0, 0usize..5), 0..400),
        ) {
            let mut m = NormMax::default();
            let mut all = 0.0f64;
            for (k, &(a, b, kind)) in pairs.iter().enumerate() {
                let (a, b) = match kind {
                    0 => (a, b),
                    1 => (a * k as f64, b * k as f64),
                    2 => (a * (1.0 + 1e-12 * b), b),
                    3 => (a * 1e-160, b * 1e-170),
                    _ => (0.0, 0.0),
                };
                m.add(a, b);
                all = all.max(a.hypot(b));
            }
            prop_assert_eq!(m.max().to_bits(), all.to_bits());
        }
    }

    #[test]
    fn violations_name_each_exceeded_limit_with_its_value() {
        let none = Limits::default();
        let big = Peaks {
            speed: 1e9,
            acceleration: 1e9,
            jerk: 1e9,
            velocity_xy: [1e9; 2],
            acceleration_xy: [1e9; 2],
            jerk_xy: [1e9; 2],
        };
        assert!(none.violations(&big).is_empty() && !none.any());
        let l = Limits {
            platform_speed: Some(1.0),
            platform_acceleration: Some(2.0),
            platform_jerk: Some(50.0),
            max_velocity: Some([0.8, 0.9]),
            max_acceleration: None,
            max_jerk: Some([30.0, 40.0]),
        };
        let ok = Peaks {
            speed: 1.0,
            acceleration: 2.0,
            jerk: 50.0,
            velocity_xy: [0.8, 0.9],
            acceleration_xy: [1e9; 2],
            jerk_xy: [30.0, 40.0],
        };
        assert!(l.respected(&ok));
        let bad = Peaks {
            speed: 1.5,
            jerk: 60.0,
            velocity_xy: [0.5, 0.95],
            jerk_xy: [31.0, 41.0],
            ..ok
        };
        let v = l.violations(&bad);
        let names: Vec<&str> = v.iter().map(|v| v.limit).collect();
        assert_eq!(
            names,
            [
                "platform_speed",
                "platform_jerk",
                "max_velocity",
                "max_jerk",
                "max_jerk"
            ]
        );
        assert!(v[0]
            .message
            .contains("speed 1.5000 m/s exceeds the limit 1 m/s"));
        assert!(v[2]
            .message
            .contains("along y 0.9500 m/s exceeds the limit 0.9 m/s"));
        assert!(v[4].message.contains("jerk along y 41.0000 m/s^3"));
    }

    /// Peaks of a cubic motion, which the spline reproduces exactly, against the closed form.
    #[test]
    fn peaks_of_a_cubic_are_exact() {
        // x(t) = t^2 (3 - 2 t) on [0, 1]: rest to rest, v = 6 t (1 - t), a = 6 - 12 t, j = -12.
        // y(t) = 0.5 x(t).
        let n = 41;
        let h = 1.0 / (n - 1) as f64;
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 * h;
                t * t * (3.0 - 2.0 * t)
            })
            .collect();
        let y: Vec<f64> = x.iter().map(|v| 0.5 * v).collect();
        let p = Peaks::of_positions(&x, &y, h);
        let r = 1.25f64.sqrt();
        assert!((p.velocity_xy[0] - 1.5).abs() < 1e-9, "{p:?}");
        assert!((p.velocity_xy[1] - 0.75).abs() < 1e-9);
        assert!((p.speed - 1.5 * r).abs() < 1e-9);
        assert!((p.acceleration_xy[0] - 6.0).abs() < 1e-9);
        assert!((p.acceleration - 6.0 * r).abs() < 1e-9);
        assert!((p.jerk_xy[0] - 12.0).abs() < 1e-6, "{p:?}");
        assert!((p.jerk_xy[1] - 6.0).abs() < 1e-6);
        assert!((p.jerk - 12.0 * r).abs() < 1e-6);
    }

    /// The executed motion is the spline through every `ratio`-th point: decimating a sine
    /// lowers nothing that the coarse samples still show, and a ratio of one is the plan itself.
    #[test]
    fn executed_peaks_decimate_the_plan() {
        let step = 1e-3;
        let n = 4001;
        let w = std::f64::consts::PI / 4.0;
        let k = |i: usize| {
            let t = i as f64 * step;
            // A rest-to-rest move 0.1 (1 - cos w t) over 4 s.
            Kinematics {
                p: 0.1 * (1.0 - (w * t).cos()),
                v: 0.1 * w * (w * t).sin(),
                a: 0.1 * w * w * (w * t).cos(),
            }
        };
        let plan = CranePlan {
            step,
            platform: [(0..n).map(k).collect(), vec![Kinematics::default(); n]],
            ..Default::default()
        };
        for ratio in [1, 16] {
            let p = Peaks::executed(&plan, ratio);
            assert!((p.velocity_xy[0] - 0.1 * w).abs() < 1e-4, "{ratio}: {p:?}");
            assert!(
                (p.jerk_xy[0] - 0.1 * w * w * w).abs() < 2e-3,
                "{ratio}: {p:?}"
            );
            assert_eq!(p.velocity_xy[1], 0.0);
        }
    }
}
