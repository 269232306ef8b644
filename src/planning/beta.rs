//! The automatic choice of beta (thesis Section 7.2.2: "as close as possible to the unitary value
//! ... while assuring stable integration").
//!
//! Rule: beta is the largest value in (0, 1) for which every pole `lambda` of the linearised
//! stabilised internal dynamics satisfies `step * |lambda| <= rk4_margin` (default 0.5, about a fifth
//! of RK4's stability boundary of 2.8 on the imaginary axis, so that the fast mode is also integrated
//! *accurately*); `|lambda|` grows monotonically with beta, so the bound is found by bisection. For the
//! Table 10 crane at 1 ms this gives beta = 0.99996 (the thesis uses 0.9999, `step |lambda| = 0.32`).
//! With `nyquist_fraction` the bound is also `output_step |lambda| <= nyquist_fraction pi`, so that
//! the internal dynamics is resolved by the points a controller receives (see `docs/api.md`).
//! When `limits` are given and the motion executed from the plan's points at `output_step`
//! ([`Peaks::executed`]) exceeds them at that bound, beta is lowered: a scan down a
//! grid in `-log10(1 - beta)` (steps of 0.1) finds the largest grid value whose plan respects the
//! peak platform speed and acceleration (the peaks are not monotone in beta: on the rhombus of
//! test 3 they are 5.9, 17, 8.0, 17 and 44 m/s^2 at beta = 0.9, 0.95, 0.99, 0.999, 0.9999), refined
//! by five bisections. If no beta >= 0.9 does, beta = 0.9 is used and the response says which
//! limits are exceeded (the tracking error grows roughly as `1 - beta`).

use super::{internal_dynamics_poles, plan_on, CranePlan, Limits, Peaks, PlanningError};
use crate::cancel::Cancel;
use crate::model::Crane;
use crate::motion::{Reference, ReferenceTable};

/// Default bound on `step * |lambda|` for the automatic beta.
pub const DEFAULT_RK4_MARGIN: f64 = 0.5;
/// Lowest beta the limit search goes down to.
const BETA_FLOOR: f64 = 0.9;
/// Grid step of the limit scan in `-log10(1 - beta)`.
const LIMIT_SCAN_STEP: f64 = 0.1;
/// Bisections after the scan.
const LIMIT_BISECTIONS: usize = 5;
/// Plans the limit search may compute at most (for the budget): the scan from beta = 1 - 1e-9
/// down to 0.9, the bisections and the first plan.
pub(crate) const MAX_LIMIT_PLANS: usize = 88;
/// Highest beta ever chosen automatically (beyond it the redefined output is the load itself to
/// within a micrometre per metre of cable and roundoff dominates).
const BETA_CEILING: f64 = 1.0 - 1e-9;

/// How beta was set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BetaRule {
    /// Given by the client.
    Given,
    /// Largest beta within the RK4 margin.
    Integrator,
    /// Lowered from the integrator's bound to respect the platform limits.
    Limits,
    /// The limits could not be met for any beta >= 0.9; beta = 0.9.
    LimitsUnmet,
    /// Lowered from the integrator's bound so that the fastest internal-dynamics pole stays
    /// below the requested fraction of the Nyquist frequency of `output_step`.
    Nyquist,
}

/// The limits and sampling of the automatic beta: the platform limits, held by the motion
/// executed from every `ratio`-th point, and an optional bound relative to the Nyquist frequency
/// of that output step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BetaBounds {
    /// Platform limits.
    pub limits: Limits,
    /// `output_step / step` (the limits are checked on the motion executed at `output_step`).
    pub ratio: usize,
    /// When given, `|lambda| <= nyquist_fraction * pi / output_step` for every pole.
    pub nyquist_fraction: Option<f64>,
}

/// The outcome of the beta choice, with the plan computed at that beta.
#[derive(Debug, Clone)]
pub struct BetaChoice {
    /// The plan at the chosen beta.
    pub plan: CranePlan,
    /// The chosen beta.
    pub beta: f64,
    /// How beta was chosen.
    pub rule: BetaRule,
    /// The integrator's bound (largest beta within the RK4 margin).
    pub integrator_bound: f64,
}

/// `step * max |lambda|` of the linearised internal dynamics at `beta`.
pub fn rk4_ratio(crane: &Crane, beta: f64, step: f64) -> f64 {
    step * internal_dynamics_poles(crane, beta)
        .iter()
        .map(|p| p.norm())
        .fold(0.0, f64::max)
}

/// Largest beta in (0, 1) with `rk4_ratio <= margin` (`None` if even a tiny beta exceeds it).
pub fn integrator_bound(crane: &Crane, step: f64, margin: f64) -> Option<f64> {
    let ok = |b: f64| rk4_ratio(crane, b, step) <= margin;
    if !ok(1e-6) {
        return None;
    }
    if ok(BETA_CEILING) {
        return Some(BETA_CEILING);
    }
    // Bisection on s = -log10(1 - beta), where |lambda| is monotone.
    let (mut lo, mut hi) = (-(1.0f64 - 1e-6).log10(), -(1.0 - BETA_CEILING).log10());
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if ok(1.0 - 10f64.powf(-mid)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(1.0 - 10f64.powf(-lo))
}

/// Choose beta by the rule in the module docs and plan with it, on the reference tabulated by
/// [`super::reference_table`] (once for every plan of the search).
#[allow(clippy::too_many_arguments)]
pub fn choose_beta(
    crane: &Crane,
    reference: &dyn Reference,
    table: &ReferenceTable,
    step: f64,
    n_steps: usize,
    margin: f64,
    bounds: &BetaBounds,
    cancel: &Cancel,
) -> Result<BetaChoice, PlanningError> {
    let integrator = integrator_bound(crane, step, margin).ok_or(PlanningError::StepTooLarge)?;
    // The Nyquist bound is the integrator's rule at the output step: `output_step |lambda| <=
    // fraction pi` (`None`, a pole above it for every beta, is the smallest beta tried).
    let ratio = bounds.ratio.max(1);
    let output_step = step * ratio as f64;
    let nyquist = bounds.nyquist_fraction.map(|f| {
        integrator_bound(crane, output_step, f * std::f64::consts::PI)
            .map_or(BETA_FLOOR, |b| b.max(BETA_FLOOR))
    });
    let (bound, top_rule) = match nyquist {
        Some(n) if n < integrator => (n, BetaRule::Nyquist),
        _ => (integrator, BetaRule::Integrator),
    };
    let limits = &bounds.limits;
    let respected = |p: &CranePlan| limits.respected(&Peaks::executed(p, ratio));
    // Progress: plan `i` of the search covers slice `i` of `MAX_LIMIT_PLANS` (the search's worst
    // case; a search that ends sooner jumps to the end); without limits the one plan covers all.
    let slices = if limits.any() {
        MAX_LIMIT_PLANS as f64
    } else {
        1.0
    };
    let mut planned = 0.0;
    let mut next_stage = || {
        let stage = cancel.stage(planned / slices, (planned + 1.0) / slices);
        planned += 1.0;
        stage
    };
    let top = plan_on(crane, reference, table, bound, step, n_steps, &next_stage())?;
    if respected(&top) {
        return Ok(BetaChoice {
            plan: top,
            beta: bound,
            rule: top_rule,
            integrator_bound: integrator,
        });
    }
    // The peaks are not monotone in beta (see the module docs): scan down a grid in
    // s = -log10(1 - beta) for the largest beta that meets the limits, then bisect between it and
    // the infeasible grid point above it.
    let s_of = |b: f64| -(1.0 - b).log10();
    let beta_of = |s: f64| 1.0 - 10f64.powf(-s);
    let (s_floor, s_top) = (s_of(BETA_FLOOR), s_of(bound));
    let (mut hi, mut s) = (s_top, s_top);
    let found = loop {
        if s <= s_floor {
            break None;
        }
        s = (s - LIMIT_SCAN_STEP).max(s_floor);
        let p = plan_on(
            crane,
            reference,
            table,
            beta_of(s),
            step,
            n_steps,
            &next_stage(),
        )?;
        if respected(&p) {
            break Some((s, p));
        }
        hi = s;
    };
    let Some((mut lo, mut best)) = found else {
        let floor = plan_on(
            crane,
            reference,
            table,
            BETA_FLOOR,
            step,
            n_steps,
            &next_stage(),
        )?;
        return Ok(BetaChoice {
            plan: floor,
            beta: BETA_FLOOR,
            rule: BetaRule::LimitsUnmet,
            integrator_bound: integrator,
        });
    };
    for _ in 0..LIMIT_BISECTIONS {
        let mid = 0.5 * (lo + hi);
        let p = plan_on(
            crane,
            reference,
            table,
            beta_of(mid),
            step,
            n_steps,
            &next_stage(),
        )?;
        if respected(&p) {
            lo = mid;
            best = p;
        } else {
            hi = mid;
        }
    }
    Ok(BetaChoice {
        plan: best,
        beta: beta_of(lo),
        rule: BetaRule::Limits,
        integrator_bound: integrator,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrator_bound_meets_the_margin() {
        let crane = Crane::table10();
        let b = integrator_bound(&crane, 1e-3, DEFAULT_RK4_MARGIN).unwrap();
        assert!((rk4_ratio(&crane, b, 1e-3) - DEFAULT_RK4_MARGIN).abs() < 1e-6);
        assert!(b > 0.9999 && b < 1.0, "{b}");
    }
}
