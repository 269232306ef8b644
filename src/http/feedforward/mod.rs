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

pub use convert::{MAX_DOFS, MAX_OUTPUT_SAMPLES, MAX_RUNS};
pub use wire::*;

use convert::{inversion_error, study_from_wire, validate, Validated};

use super::{compute, AppState, FormatQuery, Problem};
use crate::contract::{ApiError, Budget, Check, Endpoint};
use crate::http::common::ComplexWire;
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
    }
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
            max_tracking_error: v.max_tracking_error,
            rms_tracking_error: v.rms_tracking_error,
            residual: v.residual,
            max_contour_error: v.contour.map(|c| c.max),
            rms_contour_error: v.contour.map(|c| c.rms),
        },
        original: plant.as_linear().map(|_| ff.original.clone()),
        t: ff.t,
        forces: ff.forces,
        actuated: ff.actuated,
        unactuated: ff.unactuated,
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
        c.finish()?;
        let Validated {
            plant,
            reference,
            settings,
            substeps,
        } = v.ok_or_else(|| ApiError::Internal("validation passed without a result".into()))?;
        let cancel = budget.cancel();
        let steps = reference.end_time() / settings.step;
        budget.admit(
            steps * (1.0 + substeps as f64),
            "/step",
            "integration steps",
        )?;
        let ff = solve(
            plant.as_ref(),
            reference.as_ref(),
            &settings,
            &cancel.stage(0.0, 0.5),
        )
        .map_err(inversion_error)?;
        let options = SimOptions {
            refinement: substeps,
            ..SimOptions::default()
        };
        let verification = simulate(
            plant.as_ref(),
            reference.as_ref(),
            &ff,
            &options,
            &cancel.stage(0.5, 1.0),
        )
        .map_err(inversion_error)?;
        Ok(response(
            plant.as_ref(),
            reference.as_ref(),
            ff,
            verification,
            &settings,
        ))
    }

    fn csv(r: &FeedforwardResponse) -> Option<String> {
        Some(render::feedforward_csv(r))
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

    fn csv(r: &RobustnessResponse) -> Option<String> {
        Some(render::robustness_csv(r))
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
