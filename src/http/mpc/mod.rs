//! `POST /v1/mpc/design` and `POST /v1/mpc/simulate`: model predictive control with embedded
//! reference dynamics (thesis Chapter 2). The solver is [`crate::mpc`]; this module converts the
//! wire types, admits the work, runs the solver and builds the responses.

mod bounds;
mod convert;
mod render;
mod wire;

use nalgebra::Complex;

use super::{compute, AppState, FormatQuery, Problem};
use crate::contract::{ApiError, Budget, CsvOptions, Endpoint};
use crate::motion::Reference;
use crate::mpc::{design, DiskMargin};
use crate::mpc::{simulate, Run};
use crate::mpc::{Formulation, RowKind};
use convert::{
    error_to_api, formulation_from, formulation_to, kind_to, matrix_rows, problem_from_wire,
    simulation_from_wire,
};
use wire::*;

/// Work units of one run: control steps times (substeps + the step's QP size / 64).
fn admit_runs(
    budget: &Budget,
    steps: usize,
    runs: usize,
    substeps: usize,
    problem: &convert::Problem,
) -> Result<(), ApiError> {
    let s = &problem.settings;
    let rows = s.prediction_horizon as f64 * problem.plant.inputs() as f64;
    let vars = (s.control_horizon * problem.plant.inputs()) as f64;
    let per_step = substeps as f64 + (rows * (vars + 8.0)) / 64.0;
    budget.admit(
        runs as f64 * steps as f64 * per_step,
        "/reference",
        "simulation work units (steps x (substeps + QP size))",
    )
}

fn complex(v: &[Complex<f64>]) -> Vec<MpcComplex> {
    v.iter()
        .map(|c| MpcComplex { re: c.re, im: c.im })
        .collect()
}

fn run_to_wire(r: Run) -> MpcRun {
    let m = r.metrics;
    MpcRun {
        formulation: formulation_to(r.formulation),
        reference_model: r.reference_model.map(kind_to),
        t: r.t,
        reference: r.reference,
        output: r.output,
        measured_output: r.measured_output,
        input: r.input,
        moves: r.moves,
        active_constraints: r.active_constraints,
        metrics: MpcMetrics {
            max_tracking_error: m.max_tracking_error,
            rms_tracking_error: m.rms_tracking_error,
            max_input: m.max_input,
            max_move: m.max_move,
            worst_bound_violation: m.worst_bound_violation,
            active_constraint_steps: m.active_constraint_steps,
            qp_failures: m.qp_failures,
            max_kkt_residual: m.max_kkt_residual,
            solve_time_us: MpcSolveTime {
                mean: m.solve_time_us.mean,
                p99: m.solve_time_us.p99,
                max: m.solve_time_us.max,
            },
        },
    }
}

/// `mpc/simulate`.
pub struct SimulateEndpoint;

impl Endpoint for SimulateEndpoint {
    const NAME: &'static str = "mpc/simulate";
    type Request = MpcSimulateRequest;
    type Response = MpcSimulateResponse;

    fn compute(req: MpcSimulateRequest, budget: &Budget) -> Result<MpcSimulateResponse, ApiError> {
        let problem =
            problem_from_wire(&req.plant, req.sample_time, &req.controller, &req.reference)?;
        let (sim, sim_echo) = simulation_from_wire(req.simulation.as_ref(), &problem)?;
        let formulations: Vec<Formulation> = match &req.compare {
            Some(list) if list.is_empty() => {
                return Err(ApiError::invalid(
                    "/compare",
                    "needs at least one formulation",
                ))
            }
            Some(list) => list.iter().map(|f| formulation_from(*f)).collect(),
            None => vec![problem.settings.formulation],
        };
        let end = problem.reference.end_time() + sim.hold;
        let steps_f = end / req.sample_time;
        budget.admit(steps_f, "/sample_time", "control steps")?;
        let steps = steps_f.round() as usize;
        admit_runs(budget, steps, formulations.len(), sim.substeps, &problem)?;
        let mut runs = Vec::with_capacity(formulations.len());
        let n = formulations.len() as f64;
        for (i, f) in formulations.iter().enumerate() {
            let mut s = problem.settings.clone();
            s.formulation = *f;
            let cancel = budget.cancel().stage(i as f64 / n, (i + 1) as f64 / n);
            let run = simulate(
                problem.plant.as_ref(),
                &s,
                &sim,
                &problem.reference,
                &cancel,
            )
            .map_err(error_to_api)?;
            runs.push(run_to_wire(run));
        }
        Ok(MpcSimulateResponse {
            runs,
            settings: MpcSettingsEcho {
                plant: problem.plant_echo,
                sample_time: req.sample_time,
                controller: problem.controller_echo,
                simulation: Some(sim_echo),
                steps,
            },
        })
    }

    fn csv_with(r: &MpcSimulateResponse, _options: &CsvOptions) -> Option<String> {
        Some(render::simulate_csv(r))
    }

    fn svg(r: &MpcSimulateResponse) -> Option<String> {
        Some(render::simulate_svg(r))
    }
}

fn margin(m: DiskMargin, definition: &str) -> MpcDiskMargin {
    MpcDiskMargin {
        alpha: m.alpha,
        gain_margin_db: m.gain_margin_db.is_finite().then_some(m.gain_margin_db),
        phase_margin_deg: m.phase_margin_deg,
        frequency: m.frequency,
        definition: definition.into(),
    }
}

/// `mpc/design`.
pub struct DesignEndpoint;

/// Predictions in the fan (Fig. 3).
const FAN_PREDICTIONS: usize = 12;

impl Endpoint for DesignEndpoint {
    const NAME: &'static str = "mpc/design";
    type Request = MpcDesignRequest;
    type Response = MpcDesignResponse;

    fn compute(req: MpcDesignRequest, budget: &Budget) -> Result<MpcDesignResponse, ApiError> {
        let problem =
            problem_from_wire(&req.plant, req.sample_time, &req.controller, &req.reference)?;
        let s = &problem.settings;
        let steps_f = problem.reference.end_time() / req.sample_time;
        budget.admit(
            steps_f * (s.prediction_horizon as f64 + 16.0),
            "/sample_time",
            "reference samples x prediction horizon",
        )?;
        let d = design(
            problem.plant.as_ref(),
            s,
            &problem.reference,
            budget.cancel(),
        )
        .map_err(error_to_api)?;
        let p = &d.prepared;
        let c = &p.condensed;
        let plan = &p.plan;
        let opt = |v: &nalgebra::DVector<f64>| -> Vec<Option<f64>> {
            v.iter().map(|x| x.is_finite().then_some(*x)).collect()
        };
        let parameter = match s.formulation {
            Formulation::Ei => "r(k), the reference now (held over the horizon, Eq. 19)",
            Formulation::Erd => {
                "x_r(k) = [p; s] or [p; s; a] of the reference now (Eqs. 21, 27), outputs stacked per derivative"
            }
            Formulation::Preview => "[r(k+1); ...; r(k+N_p)], the true future reference samples",
        };
        // the fan
        let np = s.prediction_horizon;
        let outputs = plan.outputs;
        let task = plan.task_samples;
        let stride = (task / FAN_PREDICTIONS).max(1);
        let mut rho = vec![0.0; plan.parameter_len()];
        let mut starts = Vec::new();
        let mut predictions = Vec::new();
        for k in (0..task).step_by(stride).take(FAN_PREDICTIONS) {
            plan.parameter(k, &mut rho);
            let pred = &plan.map * nalgebra::DVector::from_column_slice(&rho);
            starts.push(k as f64 * s.sample_time);
            predictions.push(
                (0..outputs)
                    .map(|o| (0..np).map(|i| pred[i * outputs + o]).collect())
                    .collect(),
            );
        }
        let fan = MpcFan {
            t: (0..task).map(|k| k as f64 * s.sample_time).collect(),
            reference: (0..outputs)
                .map(|o| (0..task).map(|k| plan.at(k)[o].p).collect())
                .collect(),
            starts,
            predictions,
        };
        let row_kind = |k: RowKind| match k {
            RowKind::Input => "input_bounds",
            RowKind::Move => "move_bounds",
            RowKind::Output => "output_bounds",
            RowKind::OutputLowerSoft => "output_lower_soft",
            RowKind::OutputUpperSoft => "output_upper_soft",
            RowKind::Slack => "slack",
        };
        Ok(MpcDesignResponse {
            formulation: formulation_to(s.formulation),
            reference_model: (s.formulation == Formulation::Erd).then(|| kind_to(s.reference_model)),
            model: MpcModel {
                a_d: matrix_rows(&p.model.a_d),
                b_d: matrix_rows(&p.model.b_d),
                c_d: matrix_rows(&p.model.c_d),
                a_c: matrix_rows(&p.model.a_c),
                b_c: matrix_rows(&p.model.b_c),
                poles: complex(&d.poles),
                zeros: complex(&d.zeros),
            },
            augmented: MpcAugmented {
                a: matrix_rows(&p.augmented.a),
                b: matrix_rows(&p.augmented.b),
                c: matrix_rows(&p.augmented.c),
            },
            gains: MpcGains {
                state_gain: matrix_rows(&c.state_gain),
                reference_gain: matrix_rows(&c.reference_gain),
                reference_parameter: parameter.into(),
            },
            qp: MpcQp {
                hessian: matrix_rows(&c.hessian),
                gradient_constant: c.gradient_constant.iter().copied().collect(),
                gradient_state: matrix_rows(&c.gradient_state),
                gradient_reference: matrix_rows(&c.gradient_reference),
                constraints: matrix_rows(&c.rows),
                lower: opt(&c.lower),
                upper: opt(&c.upper),
                shift_state: matrix_rows(&c.shift_state),
                shift_reference: matrix_rows(&c.shift_reference),
                shift_input: matrix_rows(&c.shift_input),
                rows: c
                    .row_info
                    .iter()
                    .map(|r| MpcRow {
                        kind: row_kind(r.kind).into(),
                        step: r.step,
                        channel: r.channel,
                    })
                    .collect(),
            },
            reference: MpcReferenceModelDesign {
                a_r: plan.dmd.as_ref().map(|m| matrix_rows(&m.a_r)),
                c_r: plan.dmd.as_ref().map(|m| matrix_rows(&m.c_r)),
                singular_values: plan.dmd.as_ref().map(|m| m.singular_values.clone()),
                eigenvalues: plan.dmd.as_ref().map(|m| complex(&m.eigenvalues)),
                rank: plan.dmd.as_ref().map(|m| m.rank),
                prediction_error: MpcPredictionError {
                    max: d.prediction_error.max,
                    rms: d.prediction_error.rms,
                },
                held_prediction_error: MpcPredictionError {
                    max: d.held_prediction_error.max,
                    rms: d.held_prediction_error.rms,
                },
            },
            closed_loop: MpcClosedLoop {
                poles: complex(&p.closed_loop_poles),
                spectral_radius: p.spectral_radius,
                input_margin: margin(
                    d.input_margin,
                    "balanced disk margin (sigma = 0) with the loop broken at the plant input: L(z) = K_x (zI - A)^-1 B, alpha = 1 / max over the unit circle of |S - 1/2|, S = 1/(1 + L)",
                ),
                multiloop_margin: margin(
                    d.multiloop_margin,
                    "balanced multiloop disk margin with the loop broken at the measured states [theta; theta'] perturbed simultaneously: alpha >= 1 / max over the unit circle of sigma_max(D (S - I/2) D^-1), D an Osborne-balanced diagonal scaling (an upper bound of mu), so alpha is a guaranteed lower bound",
                ),
                note: "The thesis reports +-8.2 dB / 48 deg (with a 1 kHz current-loop low pass, loop-breaking points not stated); an independent check could not reproduce them. These are the margins computed here, without that low pass (ERRATA item 16).".into(),
            },
            fan,
            settings: MpcSettingsEcho {
                plant: problem.plant_echo,
                sample_time: req.sample_time,
                controller: problem.controller_echo,
                simulation: None,
                steps: steps_f.round() as usize,
            },
        })
    }

    fn csv_with(r: &MpcDesignResponse, _options: &CsvOptions) -> Option<String> {
        Some(render::design_csv(r))
    }

    fn svg(r: &MpcDesignResponse) -> Option<String> {
        Some(render::design_svg(r))
    }
}

post_endpoint! {
    /// Simulate the MPC closed loop on the true (nonlinear) plant: standard MPC with embedded
    /// integrator (`ei`), MPC with embedded reference dynamics (`erd`, thesis Chapter 2) or the
    /// true-future `preview` benchmark; `compare` runs several. Every step's QP is solved and its
    /// KKT residual checked.
    simulate_handler: SimulateEndpoint, "/v1/mpc/simulate", tag "mpc",
    MpcSimulateRequest => MpcSimulateResponse,
    ok "One run per formulation: series, metrics, and every default used",
    invalid "Invalid request, unstable tuning, or infeasible hard constraints (the step and the constraint are named)"
}

post_endpoint! {
    /// Design the MPC for running it elsewhere: discrete and augmented models, unconstrained gains,
    /// the parametric QP, the DMD reference model with its horizon prediction error, closed-loop
    /// poles and disk margins.
    design_handler: DesignEndpoint, "/v1/mpc/design", tag "mpc",
    MpcDesignRequest => MpcDesignResponse,
    ok "Models, gains, parametric QP, reference model, closed loop and margins",
    invalid "Invalid request or an unstable tuning"
}
