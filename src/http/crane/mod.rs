//! The crane family: `POST /v1/crane/plan` (platform trajectories that make the load follow a
//! path, thesis Chapter 7), `POST /v1/crane/shape` (a shaped platform command, verified like a
//! plan) and `POST /v1/crane/compare` (the plan, each shaper and the unshaped command side by
//! side: the thesis's Tables 11-14, computed).
//!
//! [`wire`] holds the request and response types, `convert` turns them into the domain types of
//! [`crate::planning`] and [`crate::shaping`] (and their errors into JSON pointers), `render`
//! builds the responses (one builder and one CSV writer for plan and shape) and draws the charts.

mod convert;
mod render;
pub mod wire;

pub(crate) use convert::{reference_from_wire, turns_ok};

use std::f64::consts::PI;

use super::{compute, AppState, FormatQuery, Problem};
use crate::contract::{violations_of, ApiError, Budget, CsvOptions, Endpoint, Verdict, Violation};
use crate::http::shapers::impulses_wire;
use crate::http::shapers::wire::ShaperKindWire;
use crate::planning::{self, BetaRule};
use crate::shaping::{shaped_plan, ShaperKind};
use convert::{planning_error, sim_error, PlanInputs, ShapeInputs};
use render::{crane_series, CsvColumns, RECONSTRUCTION};
use wire::{
    CompareEntry, CompareRequest, CompareResponse, PlanRequest, PlanResponse, PlanSettings,
    ShapeRequest, ShapeResponse, ShapeSettings, ShaperSpecWire,
};

/// Most shapers in one comparison.
const MAX_COMPARED: usize = 8;

/// `POST /v1/crane/plan`.
pub struct PlanEndpoint;

/// The series columns of a plan or a shape response (the two share these fields).
macro_rules! columns {
    ($r:expr) => {
        CsvColumns {
            t: &$r.t,
            platform: &$r.platform,
            load_reference: &$r.load_reference,
            load_simulated: &$r.load_simulated,
            swing: &$r.swing,
            forces: $r.forces.as_ref(),
            output_step: $r.settings.output_step,
        }
    };
}

/// The validated inputs of a plan request.
fn plan_inputs(req: &PlanRequest) -> Result<PlanInputs, ApiError> {
    convert::plan_inputs(
        &req.crane,
        &req.path,
        &req.timing,
        req.beta,
        req.step,
        req.output_step,
        req.limits,
        req.rk4_margin,
        req.verification_substeps,
        req.nyquist_fraction,
    )
}

impl CompareRequest {
    /// The plan of the comparison as a plan request.
    fn plan(&self) -> PlanRequest {
        PlanRequest {
            crane: self.crane.clone(),
            path: self.path.clone(),
            timing: self.timing.clone(),
            beta: self.beta,
            step: self.step,
            output_step: self.output_step,
            limits: self.limits,
            rk4_margin: self.rk4_margin,
            verification_substeps: self.verification_substeps,
            nyquist_fraction: self.nyquist_fraction,
        }
    }
}

/// The validated inputs of a shape request.
fn shape_inputs(req: &ShapeRequest) -> Result<ShapeInputs, ApiError> {
    convert::shape_inputs(
        &req.crane,
        &req.path,
        &req.timing,
        &req.shaper,
        "/shaper",
        req.step,
        req.output_step,
        req.limits,
        req.verification_substeps,
    )
}

/// Plan, verify and build the response (admitting the work first).
fn plan_response(inputs: PlanInputs, budget: &Budget) -> Result<PlanResponse, ApiError> {
    let PlanInputs {
        crane,
        reference,
        spec,
    } = inputs;
    let grid = spec.grid;
    let work = grid.n_steps as f64 * (spec.plans() as f64 + 2.0 * grid.substeps as f64);
    budget.admit(work, "/step", "integration steps")?;
    let vp = planning::plan_and_verify(&crane, reference.as_ref(), &spec, budget.cancel())
        .map_err(planning_error)?;
    let s = crane_series(&vp.plan, &vp.verified, &grid, &spec.limits);
    Ok(PlanResponse {
        t: s.t,
        platform: s.platform,
        load_reference: s.load_reference,
        load_simulated: s.load_simulated,
        swing: s.swing,
        forces: s.forces,
        settings: PlanSettings {
            beta: vp.beta,
            beta_rule: match vp.rule {
                BetaRule::Given => "given",
                BetaRule::Integrator => "integrator",
                BetaRule::Limits => "limits",
                BetaRule::LimitsUnmet => "limits_unmet",
                BetaRule::Nyquist => "nyquist",
            }
            .into(),
            beta_integrator_bound: vp.integrator_bound,
            rk4_ratio: planning::rk4_ratio(&crane, vp.beta, grid.step),
            rk4_margin: spec.rk4_margin,
            step: grid.step,
            output_step: grid.output_step,
            verification_step: grid.verification_step(),
            reconstruction: RECONSTRUCTION.into(),
            end_time: grid.end_time,
            nyquist_frequency_rad_s: planning::nyquist_frequency(grid.output_step),
            nyquist_fraction: spec.nyquist_fraction,
            warnings: planning::aliasing_warning(&crane, vp.beta, grid.output_step)
                .into_iter()
                .collect(),
        },
        metrics: s.metrics,
        metrics_at_step: s.metrics_at_step,
        internal_dynamics_poles: planning::internal_dynamics_poles(&crane, vp.beta)
            .into_iter()
            .map(Into::into)
            .collect(),
    })
}

impl Endpoint for PlanEndpoint {
    const NAME: &'static str = "crane/plan";
    type Request = PlanRequest;
    type Response = PlanResponse;

    fn validate(req: &PlanRequest) -> Vec<Violation> {
        violations_of(plan_inputs(req))
    }

    fn compute(req: PlanRequest, budget: &Budget) -> Result<PlanResponse, ApiError> {
        plan_response(plan_inputs(&req)?, budget)
    }

    fn csv_with(r: &PlanResponse, options: &CsvOptions) -> Option<String> {
        let columns = columns!(r);
        Some(render::series_csv(columns, options))
    }

    fn verdict(r: &PlanResponse) -> Option<Verdict> {
        Some(render::verdict(&r.metrics, &r.settings.warnings))
    }

    fn svg(r: &PlanResponse) -> Option<String> {
        let columns = columns!(r);
        let title = format!("Crane plan, stable inversion (beta {:.6})", r.settings.beta);
        Some(render::crane_svg(&title, "platform", columns, &r.metrics))
    }
}

/// `POST /v1/crane/shape`.
pub struct ShapeEndpoint;

/// Shape, verify and build the response (admitting the work first).
fn shape_response(
    inputs: ShapeInputs,
    kind: ShaperKindWire,
    budget: &Budget,
) -> Result<ShapeResponse, ApiError> {
    let ShapeInputs {
        crane,
        shaped,
        design,
        grid,
        limits,
    } = inputs;
    budget.admit(
        grid.n_steps as f64 * (1.0 + 2.0 * grid.substeps as f64),
        "/step",
        "integration steps",
    )?;
    let (plan, v) = shaped_plan(&crane, &shaped, &grid, budget.cancel()).map_err(sim_error)?;
    let s = crane_series(&plan, &v, &grid, &limits);
    Ok(ShapeResponse {
        t: s.t,
        platform: s.platform,
        load_reference: s.load_reference,
        load_simulated: s.load_simulated,
        swing: s.swing,
        forces: s.forces,
        settings: ShapeSettings {
            shaper: kind,
            frequency: design.mode.natural_frequency / (2.0 * PI),
            damping_ratio: design.mode.damping_ratio,
            design_source: design.source.into(),
            tolerance: design.tolerance,
            impulses: impulses_wire(&design.shaper),
            delay: design.shaper.duration(),
            step: grid.step,
            output_step: grid.output_step,
            verification_step: grid.verification_step(),
            reconstruction: RECONSTRUCTION.into(),
            end_time: grid.end_time,
            warnings: crate::shaping::sampling_warnings(
                &design.shaper,
                &design.mode,
                &crate::shaping::Mode::new(crane.natural_frequency(), crane.damping_ratio()),
                grid.output_step,
            ),
        },
        metrics: s.metrics,
        metrics_at_step: s.metrics_at_step,
    })
}

impl Endpoint for ShapeEndpoint {
    const NAME: &'static str = "crane/shape";
    type Request = ShapeRequest;
    type Response = ShapeResponse;

    fn validate(req: &ShapeRequest) -> Vec<Violation> {
        violations_of(shape_inputs(req))
    }

    fn compute(req: ShapeRequest, budget: &Budget) -> Result<ShapeResponse, ApiError> {
        shape_response(shape_inputs(&req)?, req.shaper.kind, budget)
    }

    fn csv_with(r: &ShapeResponse, options: &CsvOptions) -> Option<String> {
        let columns = columns!(r);
        Some(render::series_csv(columns, options))
    }

    fn verdict(r: &ShapeResponse) -> Option<Verdict> {
        Some(render::verdict(&r.metrics, &r.settings.warnings))
    }

    fn svg(r: &ShapeResponse) -> Option<String> {
        let name = ShaperKind::from(r.settings.shaper).name().to_uppercase();
        let columns = columns!(r);
        let title = if name == "UNSHAPED" {
            "Crane, unshaped command".to_string()
        } else {
            format!(
                "Crane, {name}-shaped command (delay {:.3} s)",
                r.settings.delay
            )
        };
        Some(render::crane_svg(&title, "platform", columns, &r.metrics))
    }
}

/// `POST /v1/crane/compare`.
pub struct CompareEndpoint;

impl Endpoint for CompareEndpoint {
    const NAME: &'static str = "crane/compare";
    type Request = CompareRequest;
    type Response = CompareResponse;

    fn validate(req: &CompareRequest) -> Vec<Violation> {
        let mut v = violations_of(plan_inputs(&req.plan()));
        let mut c = crate::contract::Check::new();
        if let Some(crane) = convert::crane_from_wire(&req.crane, "/crane", &mut c) {
            for (i, s) in req.shapers.iter().flatten().enumerate().take(MAX_COMPARED) {
                convert::crane_shaper(s, &crane, &format!("/shapers/{i}"), &mut c);
            }
        }
        for x in violations_of(c.finish()) {
            if !v.contains(&x) {
                v.push(x);
            }
        }
        v
    }

    fn compute(req: CompareRequest, budget: &Budget) -> Result<CompareResponse, ApiError> {
        let spec_of = |kind| ShaperSpecWire {
            kind,
            frequency: None,
            damping_ratio: None,
            tolerance: None,
        };
        let mut specs = req
            .shapers
            .clone()
            .unwrap_or_else(|| vec![spec_of(ShaperKindWire::Zv)]);
        if specs.len() > MAX_COMPARED {
            return Err(ApiError::invalid(
                "/shapers",
                format!("{} shapers given; at most {MAX_COMPARED}", specs.len()),
            ));
        }
        let explicit = specs.len();
        if !specs.iter().any(|s| s.kind == ShaperKindWire::Unshaped) {
            specs.push(spec_of(ShaperKindWire::Unshaped));
        }
        // Validate every shaper before computing anything, so a client sees all its mistakes at once.
        let mut c = crate::contract::Check::new();
        if let Some(crane) = convert::crane_from_wire(&req.crane, "/crane", &mut c) {
            for (i, s) in specs.iter().enumerate().take(explicit) {
                convert::crane_shaper(s, &crane, &format!("/shapers/{i}"), &mut c);
            }
        }
        c.finish()?;
        // Admit the whole comparison: a plan is worth at most a dozen trajectory passes, each
        // shaped command three (sample, verify twice); checked again per method below.
        let probe = {
            let mut c = crate::contract::Check::new();
            let r = reference_from_wire(&req.path, &req.timing, &mut c);
            c.finish()?;
            r.map(|r| r.end_time()).unwrap_or(0.0)
        };
        let substeps = req.verification_substeps.unwrap_or(2).clamp(1, 64) as f64;
        if req.step.is_finite() && req.step > 0.0 {
            let steps = probe / req.step;
            budget.admit(
                steps * (12.0 + 2.0 * substeps + specs.len() as f64 * (1.0 + 2.0 * substeps)),
                "/step",
                "integration steps in all",
            )?;
        }

        let inputs = plan_inputs(&req.plan())?;
        // Progress: each method's slice in proportion to its admitted work (above).
        let weights: Vec<f64> = std::iter::once(12.0 + 2.0 * substeps)
            .chain(specs.iter().map(|_| 1.0 + 2.0 * substeps))
            .collect();
        let total: f64 = weights.iter().sum();
        let stage = |i: usize| {
            let from: f64 = weights.iter().take(i).sum::<f64>() / total;
            let to = from + weights.get(i).copied().unwrap_or(0.0) / total;
            Budget::with_cancel(budget.max_steps, budget.cancel().stage(from, to))
        };
        let plan = plan_response(inputs, &stage(0))?;
        let mut methods = vec![CompareEntry {
            method: "plan".into(),
            delay: 0.0,
            beta: Some(plan.settings.beta),
            impulses: vec![],
            metrics: plan.metrics,
            t: plan.t.clone(),
            load_simulated: plan.load_simulated,
        }];
        for (i, spec) in specs.iter().enumerate() {
            let inputs = convert::shape_inputs(
                &req.crane,
                &req.path,
                &req.timing,
                spec,
                &format!("/shapers/{i}"),
                req.step,
                req.output_step,
                req.limits,
                req.verification_substeps,
            )?;
            let shaped = shape_response(inputs, spec.kind, &stage(i + 1))?;
            methods.push(CompareEntry {
                method: ShaperKind::from(spec.kind).name().into(),
                delay: shaped.settings.delay,
                beta: None,
                impulses: shaped.settings.impulses,
                metrics: shaped.metrics,
                t: shaped.t,
                load_simulated: shaped.load_simulated,
            });
        }
        Ok(CompareResponse {
            t: plan.t,
            load_reference: plan.load_reference,
            methods,
        })
    }

    fn csv_with(r: &CompareResponse, options: &CsvOptions) -> Option<String> {
        Some(render::compare_csv(r, options))
    }

    fn svg(r: &CompareResponse) -> Option<String> {
        Some(render::compare_svg(r))
    }
}

post_endpoint! {
    /// Plan platform motion for an overhead crane (thesis Chapter 7).
    ///
    /// Stable inversion of the crane's internal dynamics with output redefinition (beta, Eq. 151):
    /// returns the platform reference (Eq. 152) at `output_step` for upload to the controller, the
    /// platform forces (Eq. 153) when the platform masses are given, and `metrics` from simulating the
    /// true crane under the motion as executed from the decimated points. `Accept: text/csv` (or
    /// `?format=csv`) gives the point table; `image/svg+xml` a plot.
    plan: PlanEndpoint, "/v1/crane/plan", tag "crane",
    PlanRequest => PlanResponse,
    ok "The plan, verified by simulation",
    invalid "Invalid request, or too large to compute"
}

post_endpoint! {
    /// Shaped benchmark for an overhead crane: the load path convolved with an input shaper's impulses.
    ///
    /// Takes the crane/plan request with a `shaper` instead of `beta`; the design frequency and damping
    /// default to the crane's linearised pendulum. The response has the crane/plan shape, with the
    /// impulses and the delay in `settings` and `metrics` from the same verification simulation, so a
    /// plan and its benchmark compare field by field. `unshaped` sends the load reference itself.
    shape: ShapeEndpoint, "/v1/crane/shape", tag "crane",
    ShapeRequest => ShapeResponse,
    ok "The shaped command, verified by simulation",
    invalid "Invalid request, or too large to compute"
}

post_endpoint! {
    /// Compare the stable-inversion plan with input-shaped and unshaped commands (thesis Tables 11-14).
    ///
    /// One crane, one path: the plan, each requested shaper (default ZV) and the unshaped command,
    /// each verified by the same simulation, with their metrics side by side. `Accept: text/csv` gives
    /// the metrics table (mm); `image/svg+xml` the simulated load paths in the plane.
    compare: CompareEndpoint, "/v1/crane/compare", tag "crane",
    CompareRequest => CompareResponse,
    ok "Metrics of every method",
    invalid "Invalid request, or too large to compute"
}
