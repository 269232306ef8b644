//! `POST /v1/feedforward` and `POST /v1/feedforward/robustness`: stable-inversion feedforward for
//! any underactuated plant (thesis Chapter 6), verified by simulating the plant open-loop, and its
//! Monte Carlo robustness study (Section 6.5.4).
//!
//! `wire.rs` holds the request and response types, `convert.rs` turns them into validated domain
//! types (and solver errors into JSON pointers), `render.rs` draws CSV and SVG; this file holds the
//! endpoints and builds their responses.

mod convert;
pub(crate) use convert::model_pointer;
pub(crate) mod render;
mod wire;

pub(crate) use convert::MAX_OUTPUT_SAMPLES;
pub use wire::*;

use convert::{
    inversion_error, noncausal_error, noncausal_from_wire, study_from_wire, validate, Validated,
};

use super::{compute, AppState, FormatQuery, Problem};
use crate::cancel::Cancel;
use crate::contract::{ApiError, Budget, Check, CsvOptions, Endpoint, Verdict};
use crate::http::common::ComplexWire;
use crate::inversion::noncausal::{self, NoncausalSettings};
use crate::inversion::robustness::{monte_carlo, verification_refinement, Study};
use crate::inversion::verify::{simulate, SimOptions, Verification};
use crate::inversion::{solve, Feedforward, InversionMode, Settings};
use crate::model::Plant;
use crate::motion::Reference;

// ---------------------------------------------------------------- responses

fn settings_wire(
    ff: &Feedforward,
    settings: &Settings,
    verification_step: f64,
) -> FeedforwardSettings {
    FeedforwardSettings {
        alpha: ff.alpha.alpha,
        alpha_rule: if ff.alpha.automatic {
            "automatic"
        } else {
            "given"
        }
        .into(),
        alpha_margin: settings.alpha_margin,
        alpha_stability_limit: ff.alpha.stability_limit,
        alpha_integrator_limit: ff.alpha.integrator_limit,
        mode: match ff.mode {
            InversionMode::Exact => FeedforwardMode::Exact,
            InversionMode::Benchmark => FeedforwardMode::Benchmark,
        },
        step: ff.step,
        output_step: ff.output_step,
        verification_step,
        method: None,
        pre_actuation: None,
        post_actuation: None,
        tail_tolerance: None,
        preview: None,
        warnings: aliasing_warning(&ff.poles, ff.output_step)
            .into_iter()
            .collect(),
        iteration_tolerance: None,
        max_iterations: None,
    }
}

/// A warning when the fastest internal-dynamics pole lies above the Nyquist frequency of
/// `output_step` (as the crane planner's, docs/errata.md item 23): the verification drives the
/// plant with the force at every `step`, but a controller receives the points at `output_step`,
/// which alias that oscillation.
fn aliasing_warning(poles: &[nalgebra::Complex<f64>], output_step: f64) -> Option<String> {
    let fastest = poles.iter().map(|p| p.norm()).fold(0.0, f64::max);
    let nyquist = crate::planning::nyquist_frequency(output_step);
    (fastest > nyquist).then(|| {
        format!(
            "aliasing: the fastest internal-dynamics pole ({fastest:.1} rad/s) lies above the Nyquist frequency of output_step ({nyquist:.1} rad/s at {output_step} s); the forces sampled at output_step alias it, and the verification, which applies the force at every step, does not see what a controller executes from the points (a smaller output_step or alpha avoids it)"
        )
    })
}

/// Validate `limits` (`/limits`) for a plant with `inputs` inputs (unknown: the count is not
/// checked).
fn limits_from_wire(
    w: Option<&FeedforwardLimits>,
    inputs: Option<usize>,
    c: &mut Check,
) -> FeedforwardLimits {
    let Some(w) = w else {
        return FeedforwardLimits::default();
    };
    if let Some(e) = w.max_tracking_error {
        c.positive("/limits/max_tracking_error", e);
    }
    if let Some(f) = &w.max_force {
        if let Some(n) = inputs.filter(|&n| n != f.len()) {
            c.fail(
                "/limits/max_force",
                format!("needs one bound per input: {n}, not {}", f.len()),
            );
        }
        for (i, &v) in f.iter().enumerate() {
            c.positive(&format!("/limits/max_force/{i}"), v);
        }
    }
    w.clone()
}

/// Check `metrics` and `forces` against `limits` (`metrics.within_limits` and the reasons).
fn check_limits(metrics: &mut FeedforwardMetrics, forces: &[Vec<f64>], limits: &FeedforwardLimits) {
    let mut missed: Vec<(&str, String)> = Vec::new();
    if let Some(lim) = limits.max_tracking_error {
        let e = metrics.max_tracking_error;
        if e.is_nan() || e > lim {
            missed.push((
                "max_tracking_error",
                format!("max tracking error {e:.4e} exceeds {lim:.4e}"),
            ));
        }
    }
    if let Some(bounds) = &limits.max_force {
        let over: Vec<String> = forces
            .iter()
            .zip(bounds)
            .enumerate()
            .filter_map(|(i, (u, &b))| {
                let peak = u.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
                (peak.is_nan() || peak > b)
                    .then(|| format!("input {i}: peak |u| {peak:.4e} exceeds {b:.4e}"))
            })
            .collect();
        if !over.is_empty() {
            missed.push(("max_force", over.join(", ")));
        }
    }
    metrics.within_limits = missed.is_empty();
    metrics.violated_limits = missed.iter().map(|(n, _)| n.to_string()).collect();
    metrics.limit_violations = missed.into_iter().map(|(_, d)| d).collect();
}

fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

fn reference_series(reference: &dyn Reference, t: &[f64]) -> Vec<Vec<f64>> {
    let m = reference.dim();
    let mut out: Vec<Vec<f64>> = (0..m).map(|_| Vec::with_capacity(t.len())).collect();
    let mut kin = vec![crate::motion::Kinematics::default(); m];
    for &ti in t {
        reference.eval(ti, &mut kin);
        for j in 0..m {
            out[j].push(kin[j].p);
        }
    }
    out
}

fn response(
    plant: &dyn Plant,
    reference: &dyn Reference,
    ff: Feedforward,
    v: Verification,
    settings: &Settings,
) -> FeedforwardResponse {
    let len = ff.t.len();
    let mut simulated = v.outputs;
    for s in &mut simulated {
        s.truncate(len);
    }
    FeedforwardResponse {
        outputs: OutputSeries {
            reference: reference_series(reference, &ff.t),
            simulated,
        },
        settings: settings_wire(&ff, settings, v.step),
        partition: PartitionWire {
            q: rows(&ff.q),
            gamma_a: rows(&ff.gamma_a),
            gamma_u: rows(&ff.gamma_u),
        },
        internal_dynamics_poles: ff
            .poles
            .iter()
            .map(|p| ComplexWire { re: p.re, im: p.im })
            .collect(),
        metrics: FeedforwardMetrics {
            max_tracking_error: v
                .max_tracking_error
                .iter()
                .fold(0.0, |a, &b| f64::max(a, b)),
            max_tracking_error_per_output: v.max_tracking_error,
            rms_tracking_error: v.rms_total,
            rms_tracking_error_per_output: v.rms_tracking_error,
            residual: v.residual.iter().fold(0.0, |a, &b| f64::max(a, b)),
            residual_per_output: v.residual,
            max_contour_error: v.contour.map(|c| c.max),
            rms_contour_error: v.contour.map(|c| c.rms),
            within_limits: true,
            limit_violations: Vec::new(),
            violated_limits: Vec::new(),
        },
        original: plant.as_linear().map(|_| ff.original.clone()),
        t: ff.t,
        forces: ff.forces,
        actuated: ff.actuated,
        unactuated: ff.unactuated,
        noncausal: None,
        comparison: None,
        units: units_of(plant),
    }
}

/// Units of the CSV columns for `plant` (linear plants: the client's own, unnamed).
fn units_of(plant: &dyn Plant) -> SeriesUnits {
    if plant.as_linear().is_some() {
        SeriesUnits::Linear
    } else if plant.inputs() == 2 {
        SeriesUnits::Crane
    } else {
        SeriesUnits::Arm
    }
}

/// The causal inversion (thesis Section 6.2), verified.
fn causal(
    v: &Validated,
    budget: &Budget,
    cancel: &Cancel,
) -> Result<FeedforwardResponse, ApiError> {
    let steps = v.reference.end_time() / v.settings.step;
    budget.admit(
        steps * (1.0 + v.substeps as f64),
        "/step",
        "integration steps",
    )?;
    let ff = solve(
        v.plant.as_ref(),
        v.reference.as_ref(),
        &v.settings,
        &cancel.stage(0.0, 0.5),
    )
    .map_err(inversion_error)?;
    let options = SimOptions {
        refinement: v.substeps,
        ..SimOptions::default()
    };
    let verification = simulate(
        v.plant.as_ref(),
        v.reference.as_ref(),
        &ff,
        &options,
        &cancel.stage(0.5, 1.0),
    )
    .map_err(inversion_error)?;
    Ok(response(
        v.plant.as_ref(),
        v.reference.as_ref(),
        ff,
        verification,
        &v.settings,
    ))
}

/// The noncausal inversion (Devasia, Chen and Paden, 1996), verified by simulating the plant from
/// rest at the first sample (`t = -pre_actuation`) to the last (`T + post_actuation`).
fn noncausal(
    v: &Validated,
    nc_settings: &NoncausalSettings,
    budget: &Budget,
    cancel: &Cancel,
) -> Result<FeedforwardResponse, ApiError> {
    let step = nc_settings.step;
    let per_step = 1.0 + v.substeps as f64;
    let steps = v.reference.end_time() / step;
    budget.admit(steps * per_step, "/step", "integration steps")?;
    // The pre- and post-actuation share what the step cap leaves (each at most 600 s).
    let spare = (budget.max_steps as f64 / per_step - steps).max(0.0) * step;
    let samples_left = (MAX_OUTPUT_SAMPLES - steps * step / nc_settings.output_step).max(0.0)
        * nc_settings.output_step;
    let mut settings = nc_settings.clone();
    settings.max_span = settings.max_span.min(0.5 * spare.min(samples_left));
    let nc = noncausal::solve(
        v.plant.as_ref(),
        v.reference.as_ref(),
        &settings,
        &cancel.stage(0.0, 0.5),
    )
    .map_err(noncausal_error)?;
    let total = (nc.pre_actuation + v.reference.end_time() + nc.post_actuation) / step;
    budget.admit(total * per_step, "/tail_tolerance", "integration steps")?;
    let shifted = nc.reference(v.reference.as_ref());
    let options = SimOptions {
        refinement: v.substeps,
        ..SimOptions::default()
    };
    let verification = simulate(
        v.plant.as_ref(),
        &shifted,
        &nc.feedforward,
        &options,
        &cancel.stage(0.5, 1.0),
    )
    .map_err(inversion_error)?;
    let mut r = response(
        v.plant.as_ref(),
        &shifted,
        nc.feedforward.clone(),
        verification,
        &v.settings,
    );
    // The reference's axis: t = 0 where the reference starts (exact multiples of output_step).
    let dt = nc.feedforward.output_step;
    let first = (nc.pre_actuation / dt).round();
    for (i, t) in r.t.iter_mut().enumerate() {
        *t = (i as f64 - first) * dt;
    }
    r.settings.alpha_rule = "noncausal".into();
    r.settings.alpha_margin = 0.0;
    r.settings.mode = FeedforwardMode::Exact;
    r.settings.method = Some(FeedforwardMethod::Noncausal);
    r.settings.pre_actuation = Some(nc.pre_actuation);
    r.settings.post_actuation = Some(nc.post_actuation);
    r.settings.tail_tolerance = Some(nc.tail_tolerance);
    r.settings.preview = nc.preview;
    if let Some(it) = &nc.iteration {
        r.settings.iteration_tolerance = Some(it.tolerance);
        r.settings.max_iterations = Some(nc_settings.max_iterations as u32);
    }
    r.noncausal = Some(NoncausalWire {
        zeros: nc
            .zeros
            .iter()
            .map(|z| ZeroWire {
                re: z.re,
                im: z.im,
                unstable: z.re > 0.0,
            })
            .collect(),
        unstable_zeros: nc.unstable_zeros,
        required_pre_actuation: nc.required_pre_actuation,
        preview_binds: nc.preview_binds,
        tails: [nc.tails.0, nc.tails.1],
        predicted_preview_error: nc.predicted_preview_error.clone(),
        iteration_residuals: nc.iteration.as_ref().map(|it| it.residuals.clone()),
    });
    Ok(r)
}

/// One method's result, for the comparison.
fn run_of(r: &FeedforwardResponse) -> FeedforwardRun {
    FeedforwardRun {
        t: r.t.clone(),
        forces: r.forces.clone(),
        outputs: r.outputs.clone(),
        settings: r.settings.clone(),
        metrics: r.metrics.clone(),
    }
}

// ---------------------------------------------------------------- endpoints

/// `POST /v1/feedforward`.
pub struct FeedforwardEndpoint;

impl Endpoint for FeedforwardEndpoint {
    const NAME: &'static str = "feedforward";
    type Request = FeedforwardRequest;
    type Response = FeedforwardResponse;

    fn compute(req: FeedforwardRequest, budget: &Budget) -> Result<FeedforwardResponse, ApiError> {
        let mut c = Check::new();
        let v = validate(
            &req.plant,
            &req.reference,
            req.alpha,
            req.alpha_margin,
            req.step,
            req.output_step,
            req.mode,
            req.verification_substeps,
            &mut c,
        );
        let method = req.method.unwrap_or_default();
        let nc_settings = noncausal_from_wire(&req, v.as_ref(), &mut c);
        let limits = limits_from_wire(
            req.limits.as_ref(),
            v.as_ref().map(|v| v.plant.inputs()),
            &mut c,
        );
        c.finish()?;
        let v = v.ok_or_else(|| ApiError::Internal("validation passed without a result".into()))?;
        let cancel = budget.cancel();
        let explicit = req.method.is_some() || req.compare;
        let (first, second) = if req.compare {
            ((0.0, 0.5), (0.5, 1.0))
        } else {
            ((0.0, 1.0), (1.0, 1.0))
        };
        let run = |m: FeedforwardMethod, (a, b): (f64, f64)| -> Result<_, ApiError> {
            let cancel = cancel.stage(a, b);
            let mut r = match m {
                FeedforwardMethod::Causal => {
                    let mut r = causal(&v, budget, &cancel)?;
                    if explicit {
                        r.settings.method = Some(FeedforwardMethod::Causal);
                        r.settings.pre_actuation = Some(0.0);
                        r.settings.post_actuation = Some(0.0);
                    }
                    r
                }
                FeedforwardMethod::Noncausal => {
                    let s = nc_settings
                        .as_ref()
                        .ok_or_else(|| ApiError::Internal("noncausal settings missing".into()))?;
                    noncausal(&v, s, budget, &cancel)?
                }
            };
            check_limits(&mut r.metrics, &r.forces, &limits);
            Ok(r)
        };
        let mut r = run(method, first)?;
        if req.compare {
            let other = match method {
                FeedforwardMethod::Causal => FeedforwardMethod::Noncausal,
                FeedforwardMethod::Noncausal => FeedforwardMethod::Causal,
            };
            let o = run(other, second)?;
            let (causal, noncausal) = match method {
                FeedforwardMethod::Causal => (run_of(&r), run_of(&o)),
                FeedforwardMethod::Noncausal => (run_of(&o), run_of(&r)),
            };
            r.comparison = Some(FeedforwardComparison { causal, noncausal });
        }
        Ok(r)
    }

    fn csv_with(r: &FeedforwardResponse, options: &CsvOptions) -> Option<String> {
        Some(render::feedforward_csv(r, options))
    }

    fn verdict(r: &FeedforwardResponse) -> Option<Verdict> {
        Some(Verdict {
            within_limits: r.metrics.within_limits,
            max_tracking_error: Some(r.metrics.max_tracking_error),
            violations: r.metrics.violated_limits.clone(),
            violation_details: r.metrics.limit_violations.clone(),
            warnings: r.settings.warnings.clone(),
        })
    }

    fn svg(r: &FeedforwardResponse) -> Option<String> {
        Some(render::feedforward_svg(r))
    }
}

/// `POST /v1/feedforward/robustness`.
pub struct RobustnessEndpoint;

impl Endpoint for RobustnessEndpoint {
    const NAME: &'static str = "feedforward/robustness";
    type Request = RobustnessRequest;
    type Response = RobustnessResponse;

    fn compute(req: RobustnessRequest, budget: &Budget) -> Result<RobustnessResponse, ApiError> {
        let mut c = Check::new();
        let v = validate(
            &req.plant,
            &req.reference,
            req.alpha,
            req.alpha_margin,
            req.step,
            req.output_step,
            req.mode,
            req.verification_substeps,
            &mut c,
        );
        let mut study_settings = study_from_wire(&req.study, v.as_ref(), &mut c);
        let s = &req.study;
        c.finish()?;
        let Validated {
            plant,
            reference,
            settings,
            substeps,
        } = v.ok_or_else(|| ApiError::Internal("validation passed without a result".into()))?;
        let substeps = match req.verification_substeps {
            Some(_) => substeps,
            None => verification_refinement(plant.as_ref(), settings.step),
        };
        let cancel = budget.cancel();
        let steps = reference.end_time() / settings.step;
        budget.admit(
            steps * (1.0 + substeps as f64 * (1.0 + study_settings.runs as f64)),
            "/study/runs",
            "integration steps",
        )?;
        let ff = solve(
            plant.as_ref(),
            reference.as_ref(),
            &settings,
            &cancel.stage(0.0, 0.1),
        )
        .map_err(inversion_error)?;
        study_settings.refinement = Some(substeps);
        let study: Study = monte_carlo(
            plant.as_ref(),
            reference.as_ref(),
            &ff,
            &study_settings,
            &cancel.stage(0.1, 1.0),
        )
        .map_err(inversion_error)?;
        let len = ff.t.len();
        let trim = |v: Vec<Vec<f64>>| {
            v.into_iter()
                .map(|mut s| {
                    s.truncate(len);
                    s
                })
                .collect::<Vec<_>>()
        };
        Ok(RobustnessResponse {
            reference: reference_series(reference.as_ref(), &ff.t),
            band: BandWire {
                lower: trim(study.lower),
                upper: trim(study.upper),
            },
            study: StudyResult {
                runs: study.rms.len() as u32,
                shard: s.shard,
                first_run: study_settings.first_run as u64,
                statistics: {
                    let mut summary = crate::http::studies::rms_summary();
                    for &v in &study.rms {
                        summary
                            .add(v)
                            .map_err(|e| ApiError::Internal(e.to_string()))?;
                    }
                    let (count, index) = s.shard.map_or((1, 0), |sh| (sh.count, sh.index));
                    crate::http::studies::StudyStatistics::from_summary(
                        &summary,
                        u64::from(s.runs),
                        s.seed,
                        count,
                        vec![index],
                    )
                },
                nominal_rms_error: study.nominal_rms,
                mean_rms_error: study.mean_rms,
                max_rms_error: study.max_rms,
                percentiles: study
                    .percentiles
                    .iter()
                    .map(|&(percent, value)| PercentileWire { percent, value })
                    .collect(),
                rms_errors: study.rms,
                perturbed_parameters: study
                    .perturbed_parameters
                    .iter()
                    .map(|p| p.to_string())
                    .collect(),
            },
            settings: settings_wire(&ff, &settings, study.step),
            forces: ff.forces,
            t: ff.t,
        })
    }

    fn csv_with(r: &RobustnessResponse, options: &CsvOptions) -> Option<String> {
        Some(render::robustness_csv(r, options))
    }

    fn svg(r: &RobustnessResponse) -> Option<String> {
        Some(render::robustness_svg(r))
    }
}

post_endpoint! {
    /// Stable-inversion feedforward (thesis Chapter 6): forces that make the outputs of an
    /// underactuated, possibly nonminimum-phase plant follow the reference without pre-actuation,
    /// verified by an open-loop simulation of the plant.
    feedforward: FeedforwardEndpoint, "/v1/feedforward", tag "feedforward",
    FeedforwardRequest => FeedforwardResponse,
    ok "The feedforward, verified by simulation",
    invalid "Invalid request (bad matrices, unstable alpha with its poles, ...) or too large"
}

post_endpoint! {
    /// Monte Carlo robustness of a stable-inversion feedforward (thesis Section 6.5.4): the nominal
    /// forces drive perturbed plants, optionally through a first-order actuator lag.
    robustness: RobustnessEndpoint, "/v1/feedforward/robustness", tag "feedforward",
    RobustnessRequest => RobustnessResponse,
    ok "The study",
    invalid "Invalid request or too large"
}
