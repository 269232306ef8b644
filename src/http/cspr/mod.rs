//! `POST /v1/cspr/simulate`: the cable-suspended robot of thesis Chapters 4-5 in closed loop,
//! one run per cable model (and per formulation in `compare`).

mod convert;
mod render;
pub mod wire;

use super::{compute, AppState, FormatQuery, Problem};
use crate::contract::{ApiError, Budget, CsvOptions, Endpoint};
use crate::cspr::{simulate, RunResult, Scenario};
use convert::{cspr_error, formulation_wire, inputs_from_wire, model_wire, MAX_STEPS};
use wire::{
    CsprCablesWire, CsprControllerWire, CsprErdHoldWire, CsprMetrics, CsprMotorEnvelopeWire,
    CsprQpSolverWire, CsprRequest, CsprResponse, CsprRobotWire, CsprRun, CsprSensorsWire,
    CsprSettings, CsprSolveTime, CsprXyz,
};

/// `POST /v1/cspr/simulate`.
pub struct CsprSimulateEndpoint;

fn xyz(s: &[Vec<f64>; 3]) -> CsprXyz {
    CsprXyz {
        x: s[0].clone(),
        y: s[1].clone(),
        z: s[2].clone(),
    }
}

fn run_wire(model: crate::cspr::CableModel, f: crate::cspr::Formulation, r: RunResult) -> CsprRun {
    let m = &r.metrics;
    CsprRun {
        cable_model: model_wire(model),
        formulation: formulation_wire(f),
        t: r.t,
        reference: xyz(&r.reference),
        position: xyz(&r.position),
        estimated_position: xyz(&r.estimated_position),
        tension_command: r.tension_command.to_vec(),
        tension_lower: r.tension_lower.to_vec(),
        tension_upper: r.tension_upper.to_vec(),
        tension: r.tension.to_vec(),
        torque: r.torque.to_vec(),
        current: r.current.map(|c| c.to_vec()),
        contour_error: r.contour_error,
        metrics: CsprMetrics {
            max_contour_error: m.max_contour_error,
            rms_contour_error: m.rms_contour_error,
            static_deflection: m.static_deflection,
            min_tension: m.min_tension,
            max_tension: m.max_tension,
            worst_bound_violation: m.worst_bound_violation,
            qp_bound_residual: m.qp_bound_residual,
            slack_time: m.slack_time,
            qp_failures: m.qp_failures,
            lower_bound_active_time: m.lower_bound_active_time,
            upper_bound_active_time: m.upper_bound_active_time,
            envelope_active_time: m.envelope_active_time,
            contour: if m.planar_contour {
                "planar".into()
            } else {
                "3d".into()
            },
            solve_time_us: CsprSolveTime {
                mean: m.solve_time_us[0],
                p99: m.solve_time_us[1],
                max: m.solve_time_us[2],
            },
        },
    }
}

impl Endpoint for CsprSimulateEndpoint {
    const NAME: &'static str = "cspr/simulate";
    type Request = CsprRequest;
    type Response = CsprResponse;

    fn compute(req: CsprRequest, budget: &Budget) -> Result<CsprResponse, ApiError> {
        use crate::motion::Reference;
        let inp = inputs_from_wire(&req)?;
        let dt = inp.mpc.sample_time;
        let steps = inp.trajectory.end_time() / dt + 1.0;
        if steps > MAX_STEPS as f64 {
            return Err(ApiError::invalid(
                "/timing",
                format!("the run needs {steps:.0} control steps; at most {MAX_STEPS}"),
            ));
        }
        let runs_count = (inp.models.len() * inp.formulations.len()) as f64;
        budget.admit(
            steps * runs_count * (inp.substeps as f64 + inp.mpc.prediction_horizon as f64 / 8.0),
            "/timing",
            "simulation steps",
        )?;
        let total = inp.models.len() * inp.formulations.len();
        let mut runs = Vec::with_capacity(total);
        for (i, &model) in inp.models.iter().enumerate() {
            for (j, &f) in inp.formulations.iter().enumerate() {
                let k = i * inp.formulations.len() + j;
                let stage = budget
                    .cancel()
                    .stage(k as f64 / total as f64, (k + 1) as f64 / total as f64);
                let scenario = Scenario {
                    robot: inp.robot.clone(),
                    model,
                    unilateral: inp.unilateral,
                    trajectory: inp.trajectory.clone(),
                    mpc: crate::cspr::MpcSettings {
                        formulation: f,
                        ..inp.mpc.clone()
                    },
                    sensors: inp.sensors,
                    substeps: inp.substeps,
                };
                let r = simulate(&scenario, &stage).map_err(cspr_error)?;
                runs.push(run_wire(model, f, r));
            }
        }
        let rb = &inp.robot;
        let p0 = inp.trajectory.at(0.0)[0];
        let m = &inp.mpc;
        Ok(CsprResponse {
            runs,
            settings: CsprSettings {
                robot: CsprRobotWire {
                    frame_length: Some(rb.frame_length),
                    frame_width: Some(rb.frame_width),
                    frame_height: Some(rb.frame_height),
                    anchors: Some(std::array::from_fn(|i| {
                        [rb.anchors[i].x, rb.anchors[i].y, rb.anchors[i].z]
                    })),
                    end_effector_mass: Some(rb.end_effector_mass),
                    motor_inertia: Some(rb.motor_inertia),
                    motor_friction: Some(rb.motor_friction),
                    drum_radius: Some(rb.drum_radius),
                    gravity: Some(rb.gravity),
                },
                cables: CsprCablesWire {
                    models: Some(inp.models.iter().map(|&m| model_wire(m)).collect()),
                    axial_stiffness: Some(rb.axial_stiffness),
                    density: Some(rb.cable_density),
                    damping: Some(rb.cable_damping),
                    unilateral: Some(inp.unilateral),
                },
                controller: CsprControllerWire {
                    formulation: Some(formulation_wire(m.formulation)),
                    sample_time: Some(m.sample_time),
                    prediction_horizon: Some(m.prediction_horizon),
                    control_horizon: Some(m.control_horizon),
                    tension_bounds: Some(m.tension_bounds),
                    tension_rate: Some(m.tension_rate),
                    output_weight: Some(m.output_weight),
                    rate_weight: Some(m.rate_weight),
                    input_weight: Some(m.input_weight),
                    motor_envelope: m.motor_envelope.map(|e| CsprMotorEnvelopeWire {
                        peak_torque: e.peak_torque,
                        base_speed: e.base_speed,
                        max_speed: e.max_speed,
                    }),
                    erd_window: Some(m.erd_window),
                    erd_rank_tolerance: Some(m.erd_rank_tolerance),
                    erd_hold: Some(match m.erd_hold {
                        crate::cspr::ErdHold::Tension => CsprErdHoldWire::Tension,
                        crate::cspr::ErdHold::ReferenceDeviation => {
                            CsprErdHoldWire::ReferenceDeviation
                        }
                    }),
                    classic_rate_bound: Some(m.classic_rate_bound),
                    qp_solver: Some(match m.qp_method {
                        crate::numeric::qp::QpMethod::ActiveSet => CsprQpSolverWire::ActiveSet,
                        crate::numeric::qp::QpMethod::Clarabel => CsprQpSolverWire::Clarabel,
                    }),
                },
                sensors: CsprSensorsWire {
                    encoder_counts: Some(inp.sensors.encoder_counts),
                    speed_filter_cutoff: Some(inp.sensors.speed_filter_cutoff),
                    current_bandwidth: Some(inp.sensors.current_bandwidth),
                    torque_constant: inp.sensors.torque_constant,
                },
                substeps: inp.substeps,
                unloaded_lengths: rb.cables(&p0).lengths,
            },
        })
    }

    fn csv_with(r: &CsprResponse, _options: &CsvOptions) -> Option<String> {
        Some(render::cspr_csv(r))
    }

    fn svg(r: &CsprResponse) -> Option<String> {
        Some(render::cspr_svg(r))
    }
}

post_endpoint! {
    /// Simulate the three-cable suspended robot of thesis Chapter 4 under the collocated MPC on the
    /// cable tensions (`ei`, `classic` or `erd`), with rigid and/or penalty-flexible cables, quantised
    /// motor encoders, a first-order current loop and unilateral cables.
    ///
    /// Returns, per run, the reference, true and estimated positions, commanded and actual tensions,
    /// motor torques and the contour-error and tension metrics. `Accept: text/csv` gives one row per
    /// sample; `image/svg+xml` the path in three projections and the tensions against their bounds.
    /// The thesis's three tests are the named request examples `cspr-simulate-test{1,2,3}-*`.
    simulate_cspr: CsprSimulateEndpoint, "/v1/cspr/simulate", tag "cspr",
    CsprRequest => CsprResponse,
    ok "One run per cable model and formulation, with metrics",
    invalid "Invalid request (anchors that do not span the workspace, a path outside it, a rest point needing a tension outside the bounds, out-of-range settings)"
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(v: serde_json::Value) -> CsprRequest {
        serde_json::from_value(v).unwrap()
    }

    #[test]
    fn short_step_runs_and_reports_every_field() {
        let req = request(serde_json::json!({
            "cables": {"models": ["rigid"]},
            "path": {"kind": "step", "from": [0.0, 0.3, -0.8], "to": [0.0, 0.3, -0.9]},
            "timing": {"start": 0.1, "duration": 0.0, "hold": 0.3},
            "controller": {"prediction_horizon": 40}
        }));
        let r = CsprSimulateEndpoint::compute(req, &Budget::unlimited()).unwrap();
        assert_eq!(r.runs.len(), 1);
        let run = &r.runs[0];
        assert_eq!(run.t.len(), run.position.z.len());
        assert!(run.metrics.worst_bound_violation <= 1e-6);
        let csv = CsprSimulateEndpoint::csv_with(&r, &CsvOptions::default()).unwrap();
        assert_eq!(csv.lines().count(), run.t.len() + 1);
        assert!(CsprSimulateEndpoint::svg(&r).unwrap().starts_with("<svg"));
    }
}
