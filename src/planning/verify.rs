//! A crane plan, verified: the planner (or a shaped command) at the integration step, then the true
//! crane (Eq. 144, no beta) simulated under the platform positions twice, as planned (at `step`) and
//! as a controller executes them from the points at `output_step`.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

use super::{
    choose_beta, integrator_bound, internal_dynamics_poles, plan_on, reference_table, BetaBounds,
    BetaRule, CranePlan, Limits, PlanningError, DEFAULT_RK4_MARGIN,
};
use crate::cancel::Cancel;
use crate::crane_sim::{self, CraneMetrics, PlatformSpline, SimError, SwingSimulation};
use crate::model::Crane;
use crate::motion::{Reference, ReferenceTable};
use crate::numeric::rk4_amplification;

/// The time grid of a crane computation (validated by the caller).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// RK4 step of the plan (s).
    pub step: f64,
    /// Step of the returned series (s), `ratio * step`.
    pub output_step: f64,
    /// `output_step / step`.
    pub ratio: usize,
    /// Verification substeps per step.
    pub substeps: usize,
    /// Steps of the plan (a whole number of output steps).
    pub n_steps: usize,
    /// End of the series (s): the trajectory's end rounded up to a whole output step.
    pub end_time: f64,
}

impl Grid {
    /// Step of the verification simulation (s).
    pub fn verification_step(&self) -> f64 {
        self.step / self.substeps as f64
    }

    /// Samples of the returned series.
    pub fn output_samples(&self) -> usize {
        self.n_steps / self.ratio + 1
    }
}

/// What the verification of a planned or shaped platform motion measured.
#[derive(Debug, Clone)]
pub struct Verified {
    /// Metrics of the motion executed from the decimated points.
    pub metrics: CraneMetrics,
    /// Metrics of the motion at `step`.
    pub metrics_at_step: CraneMetrics,
    /// The simulated load under the decimated motion.
    pub simulated: SwingSimulation,
}

/// Verifications running now in this process: a verification that is alone runs its two
/// simulations on two threads, one that is not leaves the other cores to the other requests.
static RUNNING: AtomicUsize = AtomicUsize::new(0);

/// Counts a verification in [`RUNNING`] while it lives.
struct Running;

impl Running {
    /// Register a verification; true if no other was running.
    fn enter() -> (Running, bool) {
        let before = RUNNING.fetch_add(1, Ordering::AcqRel);
        (Running, before == 0)
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        RUNNING.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Whether this machine has a second core for the second simulation.
fn has_spare_core() -> bool {
    static CORES: OnceLock<usize> = OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get())) > 1
}

/// Verify platform positions at `grid.step` (as planned) and decimated (as executed).
///
/// `table` is the reference tabulated at the half steps ([`super::reference_table`]), shared
/// with the planner; without it the reference is evaluated where needed. The two simulations are
/// independent: when no other verification is running, they run on two threads; otherwise (or on
/// one core) they run on one thread in lockstep ([`crane_sim::verify_crane_pair`]), with the
/// same results to the bit.
pub fn verify_positions(
    crane: &Crane,
    reference: &dyn Reference,
    table: Option<&ReferenceTable>,
    grid: &Grid,
    x: &[f64],
    y: &[f64],
    cancel: &Cancel,
) -> Result<Verified, SimError> {
    let h = grid.verification_step();
    let index = crane_sim::reference_path(reference, table, grid.step);
    let run = |spline: &PlatformSpline, cancel: &Cancel| {
        crane_sim::verify_crane(
            crane,
            reference,
            table,
            &index,
            spline,
            grid.end_time,
            h,
            grid.substeps,
            cancel,
        )
    };
    let fine_spline = || PlatformSpline::through(0.0, grid.step, x, y);
    let coarse_spline = || {
        let xd: Vec<f64> = x.iter().step_by(grid.ratio).copied().collect();
        let yd: Vec<f64> = y.iter().step_by(grid.ratio).copied().collect();
        PlatformSpline::through(0.0, grid.output_step, &xd, &yd)
    };
    let (_running, alone) = Running::enter();
    // Progress: both simulations report on the whole slice (side by side, the overall progress is
    // the further of the two).
    let (fine, coarse) = if alone && has_spare_core() {
        std::thread::scope(|s| {
            let fine = s.spawn(|| run(&fine_spline(), cancel));
            let coarse = run(&coarse_spline(), cancel);
            let fine = fine
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            (fine, coarse)
        })
    } else {
        // On one thread, the two simulations in lockstep: one in each SIMD lane, each lane the
        // scalar simulation's to the bit.
        let (fine, coarse) = (fine_spline(), coarse_spline());
        let [fine, coarse] = crane_sim::verify_crane_pair(
            crane,
            reference,
            table,
            &index,
            [&fine, &coarse],
            grid.end_time,
            h,
            grid.substeps,
            cancel,
        );
        (fine, coarse)
    };
    let (metrics_at_step, _) = fine?;
    let (metrics, simulated) = coarse?;
    Ok(Verified {
        metrics,
        metrics_at_step,
        simulated,
    })
}

/// A given beta must be integrable by RK4 at the step (Section 7.2.2: numerical stability).
pub fn check_integrable(crane: &Crane, beta: f64, step: f64) -> Result<(), PlanningError> {
    let poles = internal_dynamics_poles(crane, beta);
    let worst = poles
        .iter()
        .map(|p| rk4_amplification(step, p.re, p.im))
        .fold(0.0, f64::max);
    if worst > 1.0 {
        return Err(PlanningError::NotIntegrable {
            beta,
            step,
            pole: poles[0],
            amplification: worst,
            bound: integrator_bound(crane, step, DEFAULT_RK4_MARGIN),
        });
    }
    Ok(())
}

/// How to plan: beta (given, or chosen by the rule of [`choose_beta`]) on a grid.
#[derive(Debug, Clone, Copy)]
pub struct PlanSpec {
    /// Given beta, else automatic.
    pub beta: Option<f64>,
    /// Bound on `step |lambda|` of the automatic beta.
    pub rk4_margin: f64,
    /// Platform limits of the automatic beta.
    pub limits: Limits,
    /// Fraction of the Nyquist frequency of `output_step` that the automatic beta keeps the
    /// fastest internal-dynamics pole below; `None`: no such bound.
    pub nyquist_fraction: Option<f64>,
    /// The grid.
    pub grid: Grid,
}

impl PlanSpec {
    /// Plans the beta choice may compute (1, or the limit search's worst case).
    pub fn plans(&self) -> usize {
        if self.beta.is_none() && self.limits.any() {
            super::MAX_LIMIT_PLANS
        } else {
            1
        }
    }
}

/// A plan with its beta and its verification.
#[derive(Debug, Clone)]
pub struct VerifiedPlan {
    /// The plan.
    pub plan: CranePlan,
    /// beta used.
    pub beta: f64,
    /// How beta was set.
    pub rule: BetaRule,
    /// Largest beta within the RK4 margin at this step.
    pub integrator_bound: Option<f64>,
    /// The verification.
    pub verified: Verified,
}

/// Plan by [`PlanSpec`] and verify the plan.
pub fn plan_and_verify(
    crane: &Crane,
    reference: &dyn Reference,
    spec: &PlanSpec,
    cancel: &Cancel,
) -> Result<VerifiedPlan, PlanningError> {
    let grid = &spec.grid;
    if let Some(beta) = spec.beta {
        check_integrable(crane, beta, grid.step)?;
    }
    // The reference once, at the planner's half steps, for every plan and the verification.
    let table = reference_table(reference, grid.step, grid.n_steps, cancel)?;
    // Progress: the plans, then the two verifying simulations (each `substeps` times the plan's
    // steps), in proportion to their integration steps.
    let plans = spec.plans() as f64;
    let share = plans / (plans + 2.0 * grid.substeps as f64);
    let planning = cancel.stage(0.0, share);
    let verifying = cancel.stage(share, 1.0);
    let (plan, beta, rule, bound) = match spec.beta {
        Some(beta) => {
            let p = plan_on(
                crane,
                reference,
                &table,
                beta,
                grid.step,
                grid.n_steps,
                &planning,
            )?;
            (
                p,
                beta,
                BetaRule::Given,
                integrator_bound(crane, grid.step, spec.rk4_margin),
            )
        }
        None => {
            let c = choose_beta(
                crane,
                reference,
                &table,
                grid.step,
                grid.n_steps,
                spec.rk4_margin,
                &BetaBounds {
                    limits: spec.limits,
                    ratio: grid.ratio,
                    nyquist_fraction: spec.nyquist_fraction,
                },
                &planning,
            )?;
            (c.plan, c.beta, c.rule, Some(c.integrator_bound))
        }
    };
    let x: Vec<f64> = plan.platform[0].iter().map(|k| k.p).collect();
    let y: Vec<f64> = plan.platform[1].iter().map(|k| k.p).collect();
    let verified = verify_positions(crane, reference, Some(&table), grid, &x, &y, &verifying)?;
    Ok(VerifiedPlan {
        plan,
        beta,
        rule,
        integrator_bound: bound,
        verified,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_beta_too_close_to_one_for_the_step_is_not_integrable() {
        let crane = Crane::table10();
        assert!(check_integrable(&crane, 0.9999, 1e-3).is_ok());
        let Err(PlanningError::NotIntegrable {
            amplification,
            bound,
            ..
        }) = check_integrable(&crane, 1.0 - 1e-9, 1e-2)
        else {
            panic!("beta 1 - 1e-9 at 10 ms must not be integrable");
        };
        assert!(amplification > 1.0);
        let b = bound.expect("a smaller beta is integrable at 10 ms");
        assert!(check_integrable(&crane, b, 1e-2).is_ok());
    }

    #[test]
    fn grid_counts() {
        let g = Grid {
            step: 1e-3,
            output_step: 0.016,
            ratio: 16,
            substeps: 2,
            n_steps: 875 * 16,
            end_time: 14.0,
        };
        assert_eq!(g.output_samples(), 876);
        assert_eq!(g.verification_step(), 5e-4);
    }
}
