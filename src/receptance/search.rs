//! The robust search over `k = k0 + V k_r` (Eq. 61).
//!
//! A candidate `k_r` is judged on a fixed frequency grid by two numbers: its *violation* and its
//! *objective*. The violation is positive when the Nyquist curve, counted on the grid, predicts a
//! closed-loop root in the right half-plane (`Z = P + N != 0`), or, for the objectives with an Ms
//! constraint, when `min |1 + L|` falls short of `1 / Ms`. Candidates are ranked by Deb's rules
//! (lower violation first, then lower objective), so every feasible candidate beats every
//! infeasible one and no penalty weight has to be tuned.
//!
//! Objectives ([`Objective`]):
//!
//! - `MinimumGain` (default): the smallest `|k_r| = |k - k0|` with `Ms <= target`: the most
//!   economical robust gains; the optimum lies on the Ms circle, as the thesis's designs do
//!   (ERRATA item 6: Ms = 1.749 for a target of 1.75, 1.999 for 2).
//! - `MinimumSensitivity`: the smallest Ms (most robust) among the stabilising gains.
//! - `Thesis`: Eq. 61 literally, `(min |1 + L| - 1 / Ms)^2` subject to no encirclement.
//!
//! The global stage is seeded differential evolution (DE/rand/1/bin with dithered `F`, the thesis
//! used a genetic algorithm, 100 generations), started in a box scaled so that each null-space
//! direction can move the loop gain by `span` at most, with `k0` itself in the first population;
//! the local stage is a Nelder-Mead simplex on the same ranking (Nelder-Mead needs only
//! comparisons). The outcome says how the search ended ([`Termination`]).
//!
//! A candidate costs one pass over the samples (`|1 + L|^2` and the signed crossings of the ray
//! from -1, [`WindingCounter`]), and a DE trial stops as soon as lower bounds from the samples
//! seen so far prove that its target is better: every selection is the one the full score makes.

use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::nyquist::{LoopGain, WindingCounter};
use super::placement::ReceptancePlacement;
use super::{ReceptanceError, C64};
use crate::cancel::Cancel;

/// What the robust search minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Objective {
    /// Smallest departure `|k - k0|` from the minimum-norm gains that meets the Ms target.
    #[default]
    MinimumGain,
    /// Smallest Ms among the stabilising gains.
    MinimumSensitivity,
    /// Eq. 61: `(min |1 + L| - 1/Ms)^2`, no encirclement.
    Thesis,
}

/// Settings of the robust search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchSettings {
    /// What to minimise.
    pub objective: Objective,
    /// Seed of the random generator: a design is reproducible.
    pub seed: u64,
    /// Population size; 0 chooses `max(24, 12 m)` for `m` free parameters.
    pub population: usize,
    /// Generations of the global stage (the thesis: 100).
    pub generations: usize,
    /// Change of the loop gain (dimensionless) that bounds the initial box per direction. Default 4.
    pub span: f64,
    /// Relative spread of the population's objective at which the global stage stops. Default 1e-10.
    pub tolerance: f64,
    /// Iterations of the local Nelder-Mead stage. Default 400.
    pub local_iterations: usize,
}

impl Default for SearchSettings {
    fn default() -> Self {
        SearchSettings {
            objective: Objective::MinimumGain,
            seed: 1,
            population: 0,
            generations: 100,
            span: 4.0,
            tolerance: 1e-10,
            local_iterations: 400,
        }
    }
}

impl SearchSettings {
    /// Checks the ranges.
    pub(crate) fn validate(&self) -> Result<(), ReceptanceError> {
        if self.population != 0 && !(4..=2000).contains(&self.population) {
            return Err(ReceptanceError::Setting {
                setting: "population",
                message: "must be 0 (automatic) or lie between 4 and 2000".into(),
            });
        }
        if self.generations > 100_000 {
            return Err(ReceptanceError::Setting {
                setting: "generations",
                message: "must be at most 100000".into(),
            });
        }
        if !(self.span.is_finite() && self.span > 0.0) {
            return Err(ReceptanceError::Setting {
                setting: "span",
                message: "must be positive".into(),
            });
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(ReceptanceError::Setting {
                setting: "tolerance",
                message: "must be zero or positive".into(),
            });
        }
        if self.local_iterations > 100_000 {
            return Err(ReceptanceError::Setting {
                setting: "local_iterations",
                message: "must be at most 100000".into(),
            });
        }
        Ok(())
    }
}

/// How the search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// Full assignment: `k0` is the only solution, nothing to search.
    NoFreedom,
    /// The population's objective spread fell below the tolerance.
    Converged,
    /// The generation limit was reached.
    MaxGenerations,
}

/// The result of the search (judged on the search grid; the caller verifies it independently).
#[derive(Debug, Clone)]
pub struct SearchOutcome {
    /// Best `k_r`.
    pub k_r: DVector<f64>,
    /// `k = k0 + V k_r`.
    pub k: DVector<f64>,
    /// Whether the best candidate is feasible on the search grid.
    pub feasible: bool,
    /// Its `min |1 + L|` on the grid.
    pub min_distance: f64,
    /// Its predicted number of right-half-plane roots (`P + N` on the grid).
    pub unstable_roots: i64,
    /// Generations run.
    pub generations: usize,
    /// Candidates evaluated.
    pub evaluations: usize,
    /// Why the global stage stopped.
    pub termination: Termination,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Score {
    violation: f64,
    objective: f64,
    min_distance: f64,
    unstable: i64,
    /// Sample of `min |1 + L|`: where a challenger is probed first.
    argmin: usize,
}

impl Score {
    fn better_than(&self, o: &Score) -> bool {
        if self.violation != o.violation {
            self.violation < o.violation
        } else {
            self.objective < o.objective
        }
    }

    /// Whether `self` is certainly better than a candidate whose violation is at least `violation`
    /// and whose objective is at least `objective` (lower bounds from part of its samples).
    fn certainly_beats(&self, violation: f64, objective: f64) -> bool {
        violation > self.violation || (violation >= self.violation && self.objective < objective)
    }
}

/// Samples on each side of an incumbent's `min |1 + L|` that a challenger is probed at first.
const PROBE: usize = 8;
/// Samples evaluated together (into a stack buffer) between two checks against the incumbent.
const BLOCK: usize = 128;

/// The precomputed problem: `L_i(k_r) = L0_i + sum_m W_im k_r,m`, stored by component and
/// column so that a block of samples is evaluated with vector instructions.
struct Problem {
    l0_re: Vec<f64>,
    l0_im: Vec<f64>,
    /// Column `j` of `W`, real and imaginary parts.
    w_re: Vec<Vec<f64>>,
    w_im: Vec<Vec<f64>>,
    /// 0 where sample i counts for Ms, `+inf` where it counts only for the encirclements.
    mask: Vec<f64>,
    /// 1/Ms target, sharpened by the caller's margin.
    inv_ms: f64,
    open_loop_unstable: i64,
    objective: Objective,
}

impl Problem {
    fn new(
        l0: &[C64],
        w: &DMatrix<C64>,
        in_range: &[bool],
        inv_ms: f64,
        open_loop_unstable: i64,
        objective: Objective,
    ) -> Self {
        let cols = |f: fn(&C64) -> f64| -> Vec<Vec<f64>> {
            w.column_iter().map(|c| c.iter().map(f).collect()).collect()
        };
        Problem {
            l0_re: l0.iter().map(|l| l.re).collect(),
            l0_im: l0.iter().map(|l| l.im).collect(),
            w_re: cols(|c| c.re),
            w_im: cols(|c| c.im),
            mask: in_range
                .iter()
                .map(|r| if *r { 0.0 } else { f64::INFINITY })
                .collect(),
            inv_ms,
            open_loop_unstable,
            objective,
        }
    }

    fn samples(&self) -> usize {
        self.l0_re.len()
    }

    /// `1 + L_i(k_r)` for the samples `start..start + re.len()`, into `re`, `im`.
    #[inline(always)]
    fn one_plus_l(&self, start: usize, kr: &[f64], re: &mut [f64], im: &mut [f64]) {
        let n = re.len();
        let end = start + n;
        let im = &mut im[..n];
        re.copy_from_slice(&self.l0_re[start..end]);
        im.copy_from_slice(&self.l0_im[start..end]);
        for ((wr, wi), k) in self.w_re.iter().zip(&self.w_im).zip(kr) {
            let (wr, wi) = (&wr[start..end], &wi[start..end]);
            for t in 0..n {
                re[t] += wr[t] * *k;
                im[t] += wi[t] * *k;
            }
        }
        for r in re.iter_mut() {
            *r += 1.0;
        }
    }

    /// `min |1 + L_i|^2` over the samples of `start..` in range (`+inf` if none) and its offset.
    #[inline(always)]
    fn block_min(&self, start: usize, re: &[f64], im: &[f64]) -> (f64, usize) {
        let n = re.len();
        let mask = &self.mask[start..start + n];
        let im = &im[..n];
        // Four independent minima (a vector register), not one serial chain.
        let mut lanes = [f64::INFINITY; 4];
        let whole = n - n % 4;
        for t in (0..whole).step_by(4) {
            for (l, lane) in lanes.iter_mut().enumerate() {
                let r2 = re[t + l] * re[t + l] + im[t + l] * im[t + l] + mask[t + l];
                *lane = if r2 < *lane { r2 } else { *lane };
            }
        }
        for t in whole..n {
            let r2 = re[t] * re[t] + im[t] * im[t] + mask[t];
            lanes[0] = if r2 < lanes[0] { r2 } else { lanes[0] };
        }
        let best = lanes.into_iter().fold(f64::INFINITY, f64::min);
        let at = if best < f64::INFINITY {
            (0..n)
                .position(|t| re[t] * re[t] + im[t] * im[t] + mask[t] == best)
                .unwrap_or(0)
        } else {
            0
        };
        (best, at)
    }

    /// Lower bounds of (violation, objective) from `min |1 + L|^2 <= d2` and the guard flag, all
    /// but the instability term; with `exact` (`d2` is the minimum), the objective itself.
    fn bounds(&self, kr: &[f64], d2: f64, ambiguous: bool, exact: bool) -> (f64, f64) {
        let dmin = d2.sqrt();
        let base = if ambiguous { 1.0 } else { 0.0 };
        match self.objective {
            Objective::MinimumGain => (
                base + (self.inv_ms - dmin).max(0.0),
                kr.iter().map(|v| v * v).sum::<f64>().sqrt(),
            ),
            Objective::MinimumSensitivity => (base, -dmin),
            Objective::Thesis => (
                base,
                if exact || dmin < self.inv_ms {
                    (dmin - self.inv_ms).powi(2)
                } else {
                    0.0
                },
            ),
        }
    }

    /// The score of `kr`.
    fn score(&self, kr: &[f64]) -> Score {
        // Without an incumbent `challenge` has nobody to lose to and always returns a score; the
        // fallback (infinitely bad) only keeps this path free of a panic.
        self.challenge(kr, None).unwrap_or(Score {
            violation: f64::INFINITY,
            objective: f64::INFINITY,
            min_distance: 0.0,
            unstable: 0,
            argmin: 0,
        })
    }

    /// The score of `kr`, or `None` as soon as it is certain that `incumbent` is better (then
    /// `incumbent.better_than(score(kr))` holds, so a selection made on the result is the one made
    /// on the full score).
    ///
    /// One pass over the samples: `|1 + L|^2` for Ms and the signed crossings of the ray from -1
    /// for the encirclements ([`WindingCounter`]); no square root, division or `atan2` per sample.
    fn challenge(&self, kr: &[f64], incumbent: Option<&Score>) -> Option<Score> {
        debug_assert_eq!(kr.len(), self.w_re.len());
        let n = self.samples();
        let (mut re, mut im) = ([0.0; BLOCK], [0.0; BLOCK]);
        if let Some(inc) = incumbent {
            let (v, o) = self.bounds(kr, f64::INFINITY, false, false);
            if inc.certainly_beats(v, o) {
                return None;
            }
            // The challenger's Ms peak is most likely where the incumbent's is.
            let lo = inc.argmin.saturating_sub(PROBE);
            let len = (inc.argmin + PROBE + 1).min(n) - lo;
            self.one_plus_l(lo, kr, &mut re[..len], &mut im[..len]);
            let (d2, _) = self.block_min(lo, &re[..len], &im[..len]);
            let (v, o) = self.bounds(kr, d2, false, false);
            if inc.certainly_beats(v, o) {
                return None;
            }
        }
        let mut d2 = f64::INFINITY;
        let mut argmin = 0;
        let mut winding = WindingCounter::default();
        let mut start = 0;
        while start < n {
            let len = BLOCK.min(n - start);
            let (re, im) = (&mut re[..len], &mut im[..len]);
            self.one_plus_l(start, kr, re, im);
            let (b2, at) = self.block_min(start, re, im);
            if b2 < d2 {
                d2 = b2;
                argmin = start + at;
            }
            winding.push_block(re, im);
            if let Some(inc) = incumbent {
                let (v, o) = self.bounds(kr, d2, winding.ambiguous(), false);
                if inc.certainly_beats(v, o) {
                    return None;
                }
            }
            start += len;
        }
        let encirclements = -(winding.half_turns().round() as i64);
        let unstable = self.open_loop_unstable + encirclements;
        let instability = if unstable != 0 {
            1.0 + unstable.unsigned_abs() as f64
        } else {
            0.0
        };
        let (bound, objective) = self.bounds(kr, d2, winding.ambiguous(), true);
        // `bounds` holds everything but the instability term; adding it last keeps the final
        // violation at or above every partial bound (rounding is monotone).
        let violation = instability + bound;
        Some(Score {
            violation,
            objective,
            min_distance: d2.sqrt(),
            unstable,
            argmin,
        })
    }
}

/// Search `k_r` for the placement on the precomputed loop gain `lg` (which must cover the whole
/// frequency range that decides encirclements, from 0 to where `|L|` is small); `in_range` marks
/// the samples on which Ms is required.
///
/// `inv_ms_target` is `1 / Ms` (already sharpened by any margin the caller wants); `cancel` is
/// checked once per generation (the search ends with [`ReceptanceError::Stopped`]) and told the
/// fraction of the generations done.
pub(crate) fn robust_search(
    placement: &ReceptancePlacement,
    lg: &LoopGain,
    in_range: &[bool],
    inv_ms_target: f64,
    open_loop_unstable: usize,
    settings: &SearchSettings,
    cancel: &Cancel,
) -> Result<SearchOutcome, ReceptanceError> {
    let m = placement.freedom();
    let v_c = placement.null_space.map(|v| C64::new(v, 0.0));
    let w = &lg.coefficients * v_c;
    let problem = Problem::new(
        &lg.eval(&placement.k0),
        &w,
        in_range,
        inv_ms_target,
        open_loop_unstable as i64,
        settings.objective,
    );
    if m == 0 {
        let s = problem.score(&[]);
        return Ok(SearchOutcome {
            k_r: DVector::zeros(0),
            k: placement.k0.clone(),
            feasible: s.violation == 0.0,
            min_distance: s.min_distance,
            unstable_roots: s.unstable,
            generations: 0,
            evaluations: 1,
            termination: Termination::NoFreedom,
        });
    }
    // Box: direction j may move |L| by `span` at most.
    let radius: Vec<f64> = (0..m)
        .map(|j| {
            let peak = w.column(j).iter().map(|c| c.norm()).fold(0.0, f64::max);
            if peak > 0.0 {
                settings.span / peak
            } else {
                1.0
            }
        })
        .collect();
    let limit: Vec<f64> = radius.iter().map(|r| 4.0 * r).collect();
    let np = if settings.population == 0 {
        (12 * m).max(24)
    } else {
        settings.population
    };
    let mut rng = StdRng::seed_from_u64(settings.seed);
    let mut pop: Vec<Vec<f64>> = Vec::with_capacity(np);
    pop.push(vec![0.0; m]);
    while pop.len() < np {
        pop.push(radius.iter().map(|r| rng.random_range(-*r..=*r)).collect());
    }
    let mut scores: Vec<Score> = pop.iter().map(|x| problem.score(x)).collect();
    let mut evaluations = np;
    let mut generations = 0;
    let mut termination = Termination::MaxGenerations;
    let mut trial = vec![0.0; m];
    for _ in 0..settings.generations {
        cancel.check_now()?;
        cancel.report(generations as f64 / settings.generations as f64);
        generations += 1;
        for i in 0..np {
            let (a, b, c) = distinct3(&mut rng, np, i);
            let f = rng.random_range(0.5..1.0);
            let jr = rng.random_range(0..m);
            for j in 0..m {
                trial[j] = if j == jr || rng.random::<f64>() < 0.9 {
                    (pop[a][j] + f * (pop[b][j] - pop[c][j])).clamp(-limit[j], limit[j])
                } else {
                    pop[i][j]
                };
            }
            evaluations += 1;
            // DE selection: the trial replaces its target unless the target is better.
            if let Some(s) = problem.challenge(&trial, Some(&scores[i])) {
                if !scores[i].better_than(&s) {
                    pop[i].copy_from_slice(&trial);
                    scores[i] = s;
                }
            }
        }
        if scores.iter().all(|s| s.violation == 0.0) {
            let (lo, hi) = scores
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
                    (lo.min(s.objective), hi.max(s.objective))
                });
            if hi - lo <= settings.tolerance * (1.0 + lo.abs()) {
                termination = Termination::Converged;
                break;
            }
        }
    }
    let ib = (0..np).fold(0, |b, i| {
        if scores[i].better_than(&scores[b]) {
            i
        } else {
            b
        }
    });
    let (best, best_score, extra) = nelder_mead(
        &problem,
        &pop[ib],
        scores[ib],
        &radius,
        settings.local_iterations,
        cancel,
    )?;
    evaluations += extra;
    let k_r = DVector::from_vec(best);
    let k = placement.gains(&k_r);
    Ok(SearchOutcome {
        k_r,
        k,
        feasible: best_score.violation == 0.0,
        min_distance: best_score.min_distance,
        unstable_roots: best_score.unstable,
        generations,
        evaluations,
        termination,
    })
}

fn distinct3(rng: &mut StdRng, n: usize, exclude: usize) -> (usize, usize, usize) {
    let mut pick = |taken: &[usize]| loop {
        let r = rng.random_range(0..n);
        if !taken.contains(&r) {
            return r;
        }
    };
    let a = pick(&[exclude]);
    let b = pick(&[exclude, a]);
    let c = pick(&[exclude, a, b]);
    (a, b, c)
}

/// Nelder-Mead on the Deb ranking, from `x0` with an initial simplex of 2 % of the box; `cancel`
/// is checked every iteration (each scores the loop gain on every frequency sample).
fn nelder_mead(
    problem: &Problem,
    x0: &[f64],
    s0: Score,
    radius: &[f64],
    iterations: usize,
    cancel: &Cancel,
) -> Result<(Vec<f64>, Score, usize), crate::cancel::Stopped> {
    let m = x0.len();
    let mut simplex: Vec<(Vec<f64>, Score)> = vec![(x0.to_vec(), s0)];
    let mut evals = 0;
    for j in 0..m {
        let mut x = x0.to_vec();
        x[j] += 0.02 * radius[j];
        let s = problem.score(&x);
        evals += 1;
        simplex.push((x, s));
    }
    let order = |s: &mut Vec<(Vec<f64>, Score)>| {
        s.sort_by(|a, b| {
            if a.1.better_than(&b.1) {
                std::cmp::Ordering::Less
            } else if b.1.better_than(&a.1) {
                std::cmp::Ordering::Greater
            } else {
                std::cmp::Ordering::Equal
            }
        })
    };
    let mut centroid = vec![0.0; m];
    let point = |c: &[f64], w: &[f64], t: f64| -> Vec<f64> {
        c.iter().zip(w).map(|(ci, wi)| ci + t * (wi - ci)).collect()
    };
    for _ in 0..iterations {
        cancel.check()?;
        order(&mut simplex);
        let size: f64 = simplex[1..]
            .iter()
            .map(|(x, _)| {
                x.iter()
                    .zip(&simplex[0].0)
                    .zip(radius)
                    .map(|((a, b), r)| ((a - b) / r).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        if size < 1e-12 {
            break;
        }
        centroid.iter_mut().for_each(|c| *c = 0.0);
        for (x, _) in &simplex[..m] {
            for (c, xi) in centroid.iter_mut().zip(x) {
                *c += xi / m as f64;
            }
        }
        let worst = simplex[m].clone();
        let xr = point(&centroid, &worst.0, -1.0);
        let sr = problem.score(&xr);
        evals += 1;
        if sr.better_than(&simplex[0].1) {
            let xe = point(&centroid, &worst.0, -2.0);
            let se = problem.score(&xe);
            evals += 1;
            simplex[m] = if se.better_than(&sr) {
                (xe, se)
            } else {
                (xr, sr)
            };
        } else if sr.better_than(&simplex[m - 1].1) {
            simplex[m] = (xr, sr);
        } else {
            let (xc, sc) = if sr.better_than(&worst.1) {
                let x = point(&centroid, &worst.0, -0.5);
                let s = problem.score(&x);
                (x, s)
            } else {
                let x = point(&centroid, &worst.0, 0.5);
                let s = problem.score(&x);
                (x, s)
            };
            evals += 1;
            if sc.better_than(&worst.1) || sc.better_than(&sr) {
                simplex[m] = (xc, sc);
            } else {
                let best = simplex[0].0.clone();
                for item in simplex.iter_mut().skip(1) {
                    let x = point(&best, &item.0, 0.5);
                    let s = problem.score(&x);
                    evals += 1;
                    *item = (x, s);
                }
            }
        }
    }
    order(&mut simplex);
    let (x, s) = simplex.swap_remove(0);
    Ok((x, s, evals))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::receptance::model::tests::errata_arm;
    use crate::receptance::model::ReceptancePlant;
    use crate::receptance::nyquist::FrequencyGrid;
    use crate::receptance::Delays;

    /// The score as it was computed before the crossing count: one `hypot` and one `atan2` of a
    /// complex quotient per sample (the oracle of the tests below).
    fn reference_score(p: &Problem, kr: &[f64]) -> (f64, f64, f64, i64) {
        let mut dmin = f64::INFINITY;
        let mut phase = 0.0;
        let mut prev = C64::new(0.0, 0.0);
        for i in 0..p.samples() {
            let z = one_plus_l(p, i, kr);
            if p.mask[i] == 0.0 {
                dmin = dmin.min(z.norm());
            }
            if i > 0 {
                phase += (z / prev).arg();
            }
            prev = z;
        }
        let encirclements = -((2.0 * phase / std::f64::consts::TAU).round() as i64);
        let unstable = p.open_loop_unstable + encirclements;
        let mut violation = if unstable != 0 {
            1.0 + unstable.unsigned_abs() as f64
        } else {
            0.0
        };
        let deficiency = (p.inv_ms - dmin).max(0.0);
        let objective = match p.objective {
            Objective::MinimumGain => {
                violation += deficiency;
                kr.iter().map(|v| v * v).sum::<f64>().sqrt()
            }
            Objective::MinimumSensitivity => -dmin,
            Objective::Thesis => (dmin - p.inv_ms).powi(2),
        };
        (violation, objective, dmin, unstable)
    }

    fn one_plus_l(p: &Problem, i: usize, kr: &[f64]) -> C64 {
        let (mut re, mut im) = ([0.0], [0.0]);
        p.one_plus_l(i, kr, &mut re, &mut im);
        C64::new(re[0], im[0])
    }

    /// Test 1 or 2 of the thesis on a search grid like the design's, and the box radius.
    fn thesis_problem(pole: C64, ms: f64, objective: Objective) -> (Problem, Vec<f64>) {
        let plant = ReceptancePlant::second_order(errata_arm()).unwrap();
        let delays = Delays::new(0.04, 0.05).unwrap();
        let placement = ReceptancePlacement::new(&plant, &[pole], delays).unwrap();
        let freqs = FrequencyGrid {
            min_frequency: 0.0,
            max_frequency: 4000.0,
            points: 5000,
        }
        .frequencies();
        let in_range: Vec<bool> = freqs.iter().map(|w| *w <= 385.0).collect();
        let lg = LoopGain::new(&plant, delays, freqs);
        let w = &lg.coefficients * placement.null_space.map(|v| C64::new(v, 0.0));
        let radius = (0..w.ncols())
            .map(|j| 4.0 / w.column(j).iter().map(|c| c.norm()).fold(0.0, f64::max))
            .collect();
        let p = Problem::new(
            &lg.eval(&placement.k0),
            &w,
            &in_range,
            1.0 / ms,
            0,
            objective,
        );
        (p, radius)
    }

    fn random_point(rng: &mut StdRng, radius: &[f64], scale: f64) -> Vec<f64> {
        radius
            .iter()
            .map(|r| scale * rng.random_range(-*r..=*r))
            .collect()
    }

    const CASES: [(f64, f64, f64); 2] = [(-5.0, 38.177, 1.75), (-10.0, 20.0, 2.0)];
    const OBJECTIVES: [Objective; 3] = [
        Objective::MinimumGain,
        Objective::MinimumSensitivity,
        Objective::Thesis,
    ];

    #[test]
    fn crossing_score_equals_the_phase_accumulation_oracle() {
        let mut rng = StdRng::seed_from_u64(3);
        let mut unstable_counts = std::collections::BTreeSet::new();
        let mut ambiguous = 0;
        for (re, im, ms) in CASES {
            for objective in OBJECTIVES {
                let (p, radius) = thesis_problem(C64::new(re, im), ms, objective);
                for i in 0..300 {
                    // Up to 4 x the search box (its clamp), so that unstable gains are met too.
                    let kr = random_point(&mut rng, &radius, [0.25, 1.0, 4.0][i % 3]);
                    let s = p.score(&kr);
                    let (v, o, d, u) = reference_score(&p, &kr);
                    unstable_counts.insert(u);
                    assert_eq!(s.unstable, u, "{kr:?}");
                    assert!((s.min_distance - d).abs() <= 1e-14 * d.max(1.0), "{kr:?}");
                    let guard = if s.violation - v > 0.5 {
                        ambiguous += 1;
                        // Only loops that pass close to -1 (Ms far beyond any target,
                        // typically L(0) near -1, a real root near s = 0) are guarded.
                        assert!(s.min_distance < 0.2, "{kr:?} {objective:?} {s:?}");
                        1.0
                    } else {
                        0.0
                    };
                    assert!(
                        (s.violation - guard - v).abs() <= 1e-14,
                        "{kr:?} {objective:?} {s:?} {v} {o} {d} {u}"
                    );
                    assert!(
                        (s.objective - o).abs() <= 1e-14 * o.abs().max(1.0),
                        "{kr:?} {objective:?} {s:?} {o}"
                    );
                }
            }
        }
        // The sample covers stable and unstable loops; the guard fires on a few near -1.
        assert!(unstable_counts.len() >= 3, "{unstable_counts:?}");
        assert!(unstable_counts.contains(&0));
        assert!(ambiguous <= 90, "{ambiguous} of 1800 guarded");
    }

    #[test]
    fn early_exit_never_changes_a_selection() {
        let mut rng = StdRng::seed_from_u64(5);
        let (mut exits, mut full) = (0, 0);
        for (re, im, ms) in CASES {
            for objective in OBJECTIVES {
                let (p, radius) = thesis_problem(C64::new(re, im), ms, objective);
                for i in 0..200 {
                    let a = random_point(&mut rng, &radius, [0.1, 0.5, 2.0][i % 3]);
                    // Challengers near the incumbent as well as far from it, as in DE.
                    let b: Vec<f64> = if i % 2 == 0 {
                        a.iter()
                            .zip(&radius)
                            .map(|(x, r)| x + 0.05 * r * rng.random_range(-1.0..1.0))
                            .collect()
                    } else {
                        random_point(&mut rng, &radius, 1.0)
                    };
                    let incumbent = p.score(&a);
                    let exact = p.score(&b);
                    match p.challenge(&b, Some(&incumbent)) {
                        None => {
                            exits += 1;
                            assert!(incumbent.better_than(&exact), "{a:?} {b:?}");
                        }
                        Some(s) => {
                            full += 1;
                            assert_eq!(s, exact);
                        }
                    }
                }
            }
        }
        assert!(exits > 100 && full > 100, "{exits} exits, {full} full");
    }
}
