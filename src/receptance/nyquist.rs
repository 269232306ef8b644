//! The loop gain of the delayed feedback and its Nyquist test (Eqs. 60-61).
//!
//! With the factor `jw` on `f` that Eq. 60 drops (ERRATA item 3, Eq. 61 has it),
//!
//! ```text
//! L(jw) = -(g e^{-jw tau_g} + jw f e^{-jw tau_f})^T H(jw) B,
//! ```
//!
//! so that `1 + L(s)` is the left-hand side of Eq. 56 and `det(s^2 M + s D + K) (1 + L(s))` is the
//! closed-loop characteristic function. The maximum sensitivity is `Ms = 1 / min_w |1 + L(jw)|`;
//! by the argument principle the closed loop has `Z = P + N` roots in the right half-plane, `P` the
//! open-loop ones and `N` the clockwise encirclements of `-1` by `L(jw)`, `w` from `-inf` to `inf`
//! (`L(-jw)` is the conjugate of `L(jw)`, and `L -> 0` as `w -> inf` for a retarded loop).
//!
//! `L` is linear in `k = [f; g]`: [`LoopGain`] stores, per frequency, the row `c(w)` with
//! `L(jw) = c(w) k`, so that the robust search evaluates a candidate with one small product per
//! frequency and no receptance solve.

use crate::cancel::Cancel;
use nalgebra::{DMatrix, DVector};

use super::model::ReceptancePlant;
use super::{Delays, Gains, ReceptanceError, C64};

/// The frequencies (rad/s) on which Ms is evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrequencyGrid {
    /// Lowest frequency (rad/s); 0 includes the static gain.
    pub min_frequency: f64,
    /// Highest frequency (rad/s).
    pub max_frequency: f64,
    /// Number of samples (logarithmically spaced; with `min_frequency = 0` the first is 0 and the
    /// others are spaced from `1e-4 max_frequency`).
    pub points: usize,
}

impl FrequencyGrid {
    /// Checks `0 <= min < max` and `16 <= points <= 200000`.
    pub(crate) fn validate(&self) -> Result<(), ReceptanceError> {
        if !(self.min_frequency.is_finite() && self.min_frequency >= 0.0) {
            return Err(ReceptanceError::Setting {
                setting: "min_frequency",
                message: "must be zero or positive".into(),
            });
        }
        if !(self.max_frequency.is_finite() && self.max_frequency > self.min_frequency) {
            return Err(ReceptanceError::Setting {
                setting: "max_frequency",
                message: "must be greater than min_frequency".into(),
            });
        }
        if !(16..=200_000).contains(&self.points) {
            return Err(ReceptanceError::Setting {
                setting: "points",
                message: "must lie between 16 and 200000".into(),
            });
        }
        Ok(())
    }

    /// The sample frequencies, increasing.
    pub(crate) fn frequencies(&self) -> Vec<f64> {
        let (mut out, lo, n) = if self.min_frequency == 0.0 {
            (vec![0.0], 1e-4 * self.max_frequency, self.points - 1)
        } else {
            (Vec::new(), self.min_frequency, self.points)
        };
        out.reserve(n);
        let (llo, lhi) = (lo.ln(), self.max_frequency.ln());
        for i in 0..n {
            out.push((llo + (lhi - llo) * i as f64 / (n - 1) as f64).exp());
        }
        out
    }
}

/// `L(jw) = c(w) k` precomputed on a set of frequencies.
#[derive(Debug, Clone)]
pub(crate) struct LoopGain {
    /// The frequencies (rad/s).
    pub frequencies: Vec<f64>,
    /// `c(w)` per row: `[-jw e^{-jw tau_f} r^T, -e^{-jw tau_g} r^T]`.
    pub coefficients: DMatrix<C64>,
}

impl LoopGain {
    /// Precompute the receptances on `frequencies` (none may be an open-loop pole: the plant has
    /// none on the imaginary axis).
    pub fn new(plant: &ReceptancePlant, delays: Delays, frequencies: Vec<f64>) -> Self {
        let n = plant.coordinates();
        let mut coefficients = DMatrix::zeros(frequencies.len(), 2 * n);
        for (i, w) in frequencies.iter().enumerate() {
            let row = coefficient_row(plant, delays, *w);
            coefficients.row_mut(i).copy_from(&row.transpose());
        }
        LoopGain {
            frequencies,
            coefficients,
        }
    }

    /// `L(jw_i)` for the gains `k = [f; g]`.
    pub fn eval(&self, k: &DVector<f64>) -> Vec<C64> {
        let kc = k.map(|v| C64::new(v, 0.0));
        (&self.coefficients * kc).iter().copied().collect()
    }
}

/// The row of `L(jw)`'s coefficients; NaN where the receptance does not exist (the callers that
/// trace the curve turn a non-finite value into [`ReceptanceError::ReceptanceNotFinite`]).
fn coefficient_row(plant: &ReceptancePlant, delays: Delays, w: f64) -> DVector<C64> {
    let n = plant.coordinates();
    let s = C64::new(0.0, w);
    let Some(r) = plant.receptance(s) else {
        return DVector::from_element(2 * n, C64::new(f64::NAN, f64::NAN));
    };
    let ef = -s * (-s * delays.velocity).exp();
    let eg = -(-s * delays.displacement).exp();
    let mut row = DVector::zeros(2 * n);
    for c in 0..n {
        row[c] = ef * r[c];
        row[n + c] = eg * r[c];
    }
    row
}

/// `L(jw)` evaluated directly from the receptance (Eq. 61).
pub(crate) fn loop_gain(plant: &ReceptancePlant, gains: &Gains, delays: Delays, w: f64) -> C64 {
    let row = coefficient_row(plant, delays, w);
    let k = gains.stacked();
    row.iter().zip(k.iter()).map(|(c, v)| c * *v).sum()
}

/// Samples of the Nyquist curve.
#[derive(Debug, Clone, PartialEq)]
pub struct NyquistCurve {
    /// Frequencies (rad/s).
    pub frequencies: Vec<f64>,
    /// `L(jw)` at each frequency.
    pub values: Vec<C64>,
}

/// `min_i |1 + L_i|` and its index.
pub(crate) fn min_distance(values: &[C64]) -> (f64, usize) {
    let mut best = (f64::INFINITY, 0);
    for (i, l) in values.iter().enumerate() {
        let d = (l + 1.0).norm();
        if d < best.0 {
            best = (d, i);
        }
    }
    best
}

/// Phase change of `1 + L` along the samples, in turns (counter-clockwise positive), by summing
/// the principal phase increments (one `atan2` per step). [`WindingCounter`] gives the same number
/// without the `atan2`; this form is kept as its reference.
#[cfg(test)]
pub(crate) fn winding_turns(values: &[C64]) -> f64 {
    let mut total = 0.0;
    for w in values.windows(2) {
        total += ((w[1] + 1.0) / (w[0] + 1.0)).arg();
    }
    total / std::f64::consts::TAU
}

/// A chord between two samples that passes the point `-1` closer than this fraction of its own
/// length makes the side on which the curve passes `-1` uncertain: [`WindingCounter::ambiguous`].
pub(crate) const CHORD_GUARD: f64 = 0.5;

/// The phase change of `z = 1 + L` along a polyline of samples, counted by the signed crossings of
/// the negative real axis (the ray from `-1` to the left in the `L` plane) instead of by summing
/// phase increments.
///
/// Between two samples `a`, `b` the principal phase increment `arg(b / a)` is the angle that the
/// chord from `a` to `b` subtends at 0, so the sum of the increments is
/// `Arg(z_last) - Arg(z_first) + 2 pi C`, with `C` the signed number of times the chords cross the
/// negative real axis (`+1` from the upper half-plane to the lower one, counter-clockwise). The
/// half-plane of a sample is the sign bit of `Im z`, as `atan2` has it, and a chord from `a` to `b`
/// crosses the axis left of 0 exactly when `Im(conj(a) b)` has the sign of the turn. The result
/// equals `winding_turns` (the per-sample `atan2` sum the tests compare with) up to rounding, with one `atan2` per curve instead of one per sample.
///
/// The count is only as good as the sampling: a chord that passes 0 closer than [`CHORD_GUARD`]
/// times its length sets [`WindingCounter::ambiguous`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct WindingCounter {
    first: C64,
    last: C64,
    crossings: i64,
    samples: usize,
    ambiguous: bool,
}

impl Default for WindingCounter {
    fn default() -> Self {
        WindingCounter {
            first: C64::new(1.0, 0.0),
            last: C64::new(1.0, 0.0),
            crossings: 0,
            samples: 0,
            ambiguous: false,
        }
    }
}

/// The chord from `a = (ar, ai)` to `b = (br, bi)`: its signed crossing of the negative real axis,
/// and whether it may pass 0 closer than [`CHORD_GUARD`] times its length (its line does; the
/// segment itself is checked by [`chord_is_ambiguous`]). Branch-free, so that loops of it vectorise.
#[inline(always)]
fn chord(ar: f64, ai: f64, br: f64, bi: f64) -> (i64, bool) {
    let cross = ar * bi - ai * br;
    let (ua, ub) = (ai.is_sign_positive(), bi.is_sign_positive());
    // `cross == 0` without passing through 0: both samples on the real axis, on either side of
    // its signed zero, which `atan2` tells apart.
    let on_ray = (cross == 0.0) & (ar < 0.0);
    let down = ua & !ub & ((cross > 0.0) | on_ray);
    let up = !ua & ub & ((cross < 0.0) | on_ray);
    // The segment is at least as far from 0 as its line (`|cross| / len`) and at least
    // `|a| - len`; it can be ambiguous only when both are below `CHORD_GUARD len`.
    let (dr, di) = (br - ar, bi - ai);
    let len2 = dr * dr + di * di;
    let near = (cross * cross < CHORD_GUARD * CHORD_GUARD * len2 * len2)
        & (ar * ar + ai * ai <= (1.0 + CHORD_GUARD) * (1.0 + CHORD_GUARD) * len2);
    (i64::from(down) - i64::from(up), near)
}

/// Whether the segment from `a` to `b` passes 0 closer than [`CHORD_GUARD`] times its length.
fn chord_is_ambiguous(a: C64, b: C64) -> bool {
    let d = b - a;
    let len2 = d.norm_sqr();
    let dist2 = if len2 == 0.0 {
        a.norm_sqr()
    } else {
        let t = (-(a.re * d.re + a.im * d.im) / len2).clamp(0.0, 1.0);
        (a + d * t).norm_sqr()
    };
    dist2 < CHORD_GUARD * CHORD_GUARD * len2
}

impl WindingCounter {
    /// Appends the next sample `z = 1 + L`.
    #[cfg(test)]
    pub fn push(&mut self, z: C64) {
        self.push_block(&[z.re], &[z.im]);
    }

    /// Appends the samples `z_i = re_i + j im_i` (`1 + L`), in order.
    #[inline]
    pub(crate) fn push_block(&mut self, re: &[f64], im: &[f64]) {
        let n = re.len().min(im.len());
        if n == 0 {
            return;
        }
        let (re, im) = (&re[..n], &im[..n]);
        let mut prev = self.last;
        let mut near = false;
        if self.samples == 0 {
            self.first = C64::new(re[0], im[0]);
        } else {
            let (c, x) = chord(prev.re, prev.im, re[0], im[0]);
            self.crossings += c;
            near |= x;
        }
        let mut crossings = 0;
        for t in 1..n {
            let (c, x) = chord(re[t - 1], im[t - 1], re[t], im[t]);
            crossings += c;
            near |= x;
        }
        self.crossings += crossings;
        if near && !self.ambiguous {
            // Rare: only chords that are long compared with their distance from 0 get here.
            for t in 0..n {
                let z = C64::new(re[t], im[t]);
                if (t > 0 || self.samples > 0) && chord_is_ambiguous(prev, z) {
                    self.ambiguous = true;
                    break;
                }
                prev = z;
            }
        }
        self.last = C64::new(re[n - 1], im[n - 1]);
        self.samples += n;
    }

    /// The phase change so far in half turns (`2 x` `winding_turns`).
    pub(crate) fn half_turns(&self) -> f64 {
        if self.samples < 2 {
            return 0.0;
        }
        2.0 * self.crossings as f64 + (self.last.arg() - self.first.arg()) / std::f64::consts::PI
    }

    /// Whether a chord passed 0 closer than [`CHORD_GUARD`] times its length.
    pub(crate) fn ambiguous(&self) -> bool {
        self.ambiguous
    }
}

/// `min |1 + L(jw)|` over `[w_lo, w_hi]` near a sampled minimum, by golden-section search.
fn refine_minimum(
    plant: &ReceptancePlant,
    gains: &Gains,
    delays: Delays,
    mut a: f64,
    mut b: f64,
) -> (f64, f64) {
    let f = |w: f64| (loop_gain(plant, gains, delays, w) + 1.0).norm();
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - phi * (b - a);
    let mut d = a + phi * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..60 {
        if (b - a) <= 1e-12 * b.max(1e-300) {
            break;
        }
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - phi * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + phi * (b - a);
            fd = f(d);
        }
    }
    let (fa, fb) = (f(a), f(b));
    [(fc, c), (fd, d), (fa, a), (fb, b)]
        .into_iter()
        .fold((f64::INFINITY, 0.0), |m, x| if x.0 < m.0 { x } else { m })
}

/// The maximum sensitivity over the samples, sharpened at every local minimum of `|1 + L|` that
/// comes within 20 % of the smallest one: `(Ms, frequency of the peak)`.
pub(crate) fn max_sensitivity(
    plant: &ReceptancePlant,
    gains: &Gains,
    delays: Delays,
    curve: &NyquistCurve,
) -> (f64, f64) {
    let d: Vec<f64> = curve.values.iter().map(|l| (l + 1.0).norm()).collect();
    let (dmin, imin) = min_distance(&curve.values);
    let mut best = (dmin, curve.frequencies[imin]);
    let n = d.len();
    for i in 0..n {
        let left = if i > 0 { d[i - 1] } else { f64::INFINITY };
        let right = if i + 1 < n { d[i + 1] } else { f64::INFINITY };
        if d[i] <= left && d[i] <= right && d[i] <= 1.2 * dmin {
            let a = curve.frequencies[i.saturating_sub(1)];
            let b = curve.frequencies[(i + 1).min(n - 1)];
            if b > a {
                let m = refine_minimum(plant, gains, delays, a, b);
                if m.0 < best.0 {
                    best = m;
                }
            }
        }
    }
    (1.0 / best.0, best.1)
}

/// Clockwise encirclements of `-1` by `L(jw)`, `w` over the whole axis, traced adaptively: the
/// frequency range is extended until `|L| < 1/2` and every step is bisected until the phase of
/// `1 + L` turns by less than `pi / 8` per step. Returns `(N, tail frequency)`.
///
/// Every evaluation checks `cancel`; past [`MAX_EVALUATIONS`] evaluations (a curve that turns
/// too fast to trace) the answer is [`ReceptanceError::NyquistUnresolved`], and a non-finite
/// value of the loop gain is [`ReceptanceError::ReceptanceNotFinite`].
pub(crate) fn encirclements(
    plant: &ReceptancePlant,
    gains: &Gains,
    delays: Delays,
    start_max: f64,
    cancel: &Cancel,
) -> Result<(i64, f64), ReceptanceError> {
    let evaluations = std::cell::Cell::new(0usize);
    let lg = |w: f64| -> Result<C64, ReceptanceError> {
        cancel.check()?;
        let n = evaluations.get() + 1;
        evaluations.set(n);
        if n > MAX_EVALUATIONS {
            return Err(ReceptanceError::NyquistUnresolved { evaluations: n });
        }
        let v = loop_gain(plant, gains, delays, w);
        if !(v.re.is_finite() && v.im.is_finite()) {
            return Err(ReceptanceError::ReceptanceNotFinite { frequency: w });
        }
        Ok(v)
    };
    let mut w_hi = start_max.max(1e-6);
    for _ in 0..60 {
        if lg(w_hi)?.norm() < 0.5 && lg(2.0 * w_hi)?.norm() < 0.5 && lg(4.0 * w_hi)?.norm() < 0.5 {
            break;
        }
        w_hi *= 2.0;
    }
    let base = FrequencyGrid {
        min_frequency: 0.0,
        max_frequency: w_hi,
        points: 2000,
    }
    .frequencies();
    let mut total = 0.0;
    let mut prev_w = base[0];
    let mut prev = lg(prev_w)? + 1.0;
    for &w in &base[1..] {
        let next = lg(w)? + 1.0;
        total += phase_step(&lg, prev_w, prev, w, next, 0)?;
        prev_w = w;
        prev = next;
    }
    // Over the whole axis the phase change doubles (conjugate symmetry); counter-clockwise turns
    // of 1 + L are anti-clockwise encirclements of -1 by L.
    let turns = 2.0 * total / std::f64::consts::TAU;
    Ok((-(turns.round() as i64), w_hi))
}

/// Most loop-gain evaluations [`encirclements`] spends (the thesis's cases need a few thousand).
pub(crate) const MAX_EVALUATIONS: usize = 2_000_000;

/// The phase change of `1 + L` from `wa` to `wb`, bisected until each step turns by less than
/// `pi / 8` (at most 30 levels deep; every evaluation goes through `lg`, which checks the
/// cancellation and the evaluation cap).
fn phase_step(
    lg: &impl Fn(f64) -> Result<C64, ReceptanceError>,
    wa: f64,
    a: C64,
    wb: f64,
    b: C64,
    depth: u32,
) -> Result<f64, ReceptanceError> {
    let step = (b / a).arg();
    if step.abs() < std::f64::consts::PI / 8.0 || depth > 30 {
        return Ok(step);
    }
    let wm = 0.5 * (wa + wb);
    let m = lg(wm)? + 1.0;
    Ok(phase_step(lg, wa, a, wm, m, depth + 1)? + phase_step(lg, wm, m, wb, b, depth + 1)?)
}

#[cfg(test)]
#[allow(clippy::approx_constant)] // -0.3180 is a thesis gain, not 1/pi
mod tests {
    use super::*;
    use crate::receptance::model::tests::errata_arm;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// The arm of ERRATA item 1 with the thesis's delays and its robust gains of Table 3.
    fn thesis_loop() -> (ReceptancePlant, Delays, Gains) {
        (
            ReceptancePlant::second_order(errata_arm()).unwrap(),
            Delays::new(0.04, 0.05).unwrap(),
            Gains::from_stacked(&DVector::from_vec(vec![-0.0388, -0.0071, 0.2311, -0.3180])),
        )
    }

    #[test]
    fn precomputed_loop_gain_equals_direct_evaluation() {
        let (plant, delays, gains) = thesis_loop();
        let grid = FrequencyGrid {
            min_frequency: 0.0,
            max_frequency: 400.0,
            points: 64,
        };
        let lg = LoopGain::new(&plant, delays, grid.frequencies());
        let vals = lg.eval(&gains.stacked());
        for (w, v) in lg.frequencies.iter().zip(&vals) {
            assert!((loop_gain(&plant, &gains, delays, *w) - v).norm() < 1e-13);
        }
        // 1 + L is Eq. 56 on the imaginary axis.
        let w = 17.0;
        let chi = crate::receptance::placement::characteristic_value(
            &plant,
            &gains,
            delays,
            C64::new(0.0, w),
        )
        .unwrap();
        assert!((chi - (loop_gain(&plant, &gains, delays, w) + 1.0)).norm() < 1e-13);
    }

    /// A random loop gain `k e^{-s tau} sum_i r_i / (s - p_i) + c.c.` (strictly proper, so that
    /// `L -> 0`), lightly damped and with gains that make it wind around -1 up to several times.
    fn random_loop(rng: &mut StdRng) -> impl Fn(f64) -> C64 {
        let modes: Vec<(C64, C64)> = (0..rng.random_range(1..=4))
            .map(|_| {
                let wn: f64 = rng.random_range(1.0..100.0);
                let zeta: f64 = rng.random_range(0.005..0.3);
                // One mode in eight unstable, so that anti-clockwise encirclements occur too.
                let sigma = if rng.random_range(0..8) == 0 {
                    1.0
                } else {
                    -1.0
                };
                let p = C64::new(sigma * zeta * wn, wn * (1.0 - zeta * zeta).sqrt());
                let r =
                    C64::from_polar(wn * rng.random_range(0.1..1.0), rng.random_range(-3.2..3.2));
                (p, r)
            })
            .collect();
        let k =
            10f64.powf(rng.random_range(-1.0..1.5)) * if rng.random::<bool>() { 1.0 } else { -1.0 };
        let tau = rng.random_range(0.0..0.1);
        move |w: f64| {
            let s = C64::new(0.0, w);
            let sum: C64 = modes
                .iter()
                .map(|(p, r)| r / (s - p) + r.conj() / (s - p.conj()))
                .sum();
            sum * (-s * tau).exp() * k
        }
    }

    /// The counter fed one sample at a time, and in blocks of several sizes: the same count and
    /// flag (returned) either way.
    fn crossing_half_turns(values: &[C64]) -> (f64, bool) {
        let mut c = WindingCounter::default();
        for v in values {
            c.push(v + 1.0);
        }
        let z: Vec<C64> = values.iter().map(|v| v + 1.0).collect();
        let (re, im): (Vec<f64>, Vec<f64>) = z.iter().map(|z| (z.re, z.im)).unzip();
        for block in [2, 3, 7, 128] {
            let mut b = WindingCounter::default();
            for (r, i) in re.chunks(block).zip(im.chunks(block)) {
                b.push_block(r, i);
            }
            assert_eq!(b.half_turns(), c.half_turns());
            assert_eq!(b.ambiguous(), c.ambiguous());
        }
        (c.half_turns(), c.ambiguous())
    }

    #[test]
    fn crossing_count_equals_phase_accumulation_on_random_loop_curves() {
        let mut rng = StdRng::seed_from_u64(11);
        let mut seen = std::collections::BTreeMap::new();
        for case in 0..3000 {
            let l = random_loop(&mut rng);
            let points = rng.random_range(50..3000);
            let w_max = rng.random_range(100.0..5000.0);
            let grid = FrequencyGrid {
                min_frequency: if case % 4 == 0 { 0.5 } else { 0.0 },
                max_frequency: w_max,
                points,
            };
            let values: Vec<C64> = grid.frequencies().into_iter().map(&l).collect();
            let old = 2.0 * winding_turns(&values);
            let (new, _) = crossing_half_turns(&values);
            assert!((new - old).abs() < 1e-9, "case {case}: {new} vs {old}");
            assert_eq!(new.round(), old.round(), "case {case}");
            *seen.entry(-(new.round() as i64)).or_insert(0) += 1;
        }
        // Clockwise and anti-clockwise encirclements, several of them, and none.
        assert!(
            seen.keys().any(|n| *n >= 4) && seen.keys().any(|n| *n <= -2),
            "{seen:?}"
        );
        assert!(seen.get(&0).is_some_and(|c| *c > 100), "{seen:?}");
    }

    #[test]
    fn crossing_count_equals_phase_accumulation_on_random_polylines() {
        // Large jumps, points on the axes, the curve starting on the negative real axis (L(0) < -1)
        // with either sign of zero: the identity holds for every chord that misses -1.
        let mut rng = StdRng::seed_from_u64(13);
        for case in 0..20000 {
            let n = rng.random_range(2..40);
            let mut values: Vec<C64> = (0..n)
                .map(|_| {
                    let mut z = C64::new(rng.random_range(-4.0..2.0), rng.random_range(-3.0..3.0));
                    match rng.random_range(0..6) {
                        0 => z.im = 0.0,
                        1 => z.im = -0.0,
                        2 => z.re = -1.0,
                        _ => {}
                    }
                    z
                })
                .collect();
            if case % 3 == 0 {
                values[0] = C64::new(rng.random_range(-5.0..1.0), 0.0);
            }
            // A chord through -1 itself has no defined turn (half a turn either way); the
            // guard must flag it, and the identity is checked on all other polylines.
            let through = values.windows(2).any(|w| {
                let (a, b) = (w[0] + 1.0, w[1] + 1.0);
                a.re * b.im - a.im * b.re == 0.0 && a.re * b.re + a.im * b.im <= 0.0
            });
            let old = 2.0 * winding_turns(&values);
            let (new, ambiguous) = crossing_half_turns(&values);
            if through {
                assert!(ambiguous, "case {case}: {values:?}");
                continue;
            }
            assert!(
                (new - old).abs() < 1e-9,
                "case {case}: {new} vs {old}: {values:?}"
            );
        }
    }

    #[test]
    fn a_chord_that_passes_close_to_minus_one_is_ambiguous() {
        // A circle of radius 1/2 around -1, well sampled: one anti-clockwise turn, no doubt.
        let circle: Vec<C64> = (0..=64)
            .map(|i| {
                C64::new(-1.0, 0.0) + C64::from_polar(0.5, std::f64::consts::TAU * i as f64 / 64.0)
            })
            .collect();
        let (turns, ambiguous) = crossing_half_turns(&circle);
        assert!((turns - 2.0).abs() < 1e-12 && !ambiguous);
        // The same circle with 3 samples: the chords pass -1 at a quarter of their length.
        let coarse: Vec<C64> = (0..=3)
            .map(|i| {
                C64::new(-1.0, 0.0) + C64::from_polar(0.5, std::f64::consts::TAU * i as f64 / 3.0)
            })
            .collect();
        assert!(crossing_half_turns(&coarse).1);
        // A jump across -1 that misses it by 1 % of its length.
        let jump = [C64::new(-0.5, 0.0), C64::new(-1.5, 0.01)];
        assert!(crossing_half_turns(&jump).1);
        // The thesis's loop with its robust gains, on the default design grid: no doubt.
        let (plant, delays, gains) = thesis_loop();
        let grid = FrequencyGrid {
            min_frequency: 0.0,
            max_frequency: 4000.0,
            points: 3000,
        };
        let vals = LoopGain::new(&plant, delays, grid.frequencies()).eval(&gains.stacked());
        let (turns, ambiguous) = crossing_half_turns(&vals);
        assert!(!ambiguous);
        assert!((turns - 2.0 * winding_turns(&vals)).abs() < 1e-9);
        assert_eq!(turns.round(), 0.0);
    }

    #[test]
    fn grid_is_increasing_and_spans_the_range() {
        let f = FrequencyGrid {
            min_frequency: 0.0,
            max_frequency: 100.0,
            points: 100,
        }
        .frequencies();
        assert_eq!(f.len(), 100);
        assert_eq!(f[0], 0.0);
        assert!((f[99] - 100.0).abs() < 1e-9);
        assert!(f.windows(2).all(|w| w[1] > w[0]));
    }
}
