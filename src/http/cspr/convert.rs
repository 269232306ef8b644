//! `/v1/cspr/simulate` wire -> validated domain types (every violation collected), and the
//! solver's errors -> JSON pointers.

use nalgebra::Vector3;

use super::wire::{
    CsprCableModelWire, CsprCablesWire, CsprControllerWire, CsprErdHoldWire, CsprFormulationWire,
    CsprMotorEnvelopeWire, CsprPathWire, CsprQpSolverWire, CsprRequest, CsprRobotWire,
    CsprSensorsWire,
};
use crate::contract::{ApiError, Check};
use crate::cspr::{
    CableModel, CsprError, ErdHold, Formulation, MotorEnvelope, MpcSettings, Path3, Robot, Sensors,
    Trajectory3,
};
use crate::http::crane::turns_ok;
use crate::http::crane::wire::LawWire;
use crate::motion::{Law, SampledReference, SampledSignal};
use crate::numeric::qp::QpMethod;

/// Most control steps a request may simulate (per run), and most runs.
pub(crate) const MAX_STEPS: usize = 200_000;
const MAX_RUNS: usize = 12;
const MAX_VERTICES: usize = 1000;
const MAX_SAMPLES: usize = 200_000;

/// Everything a simulation needs, validated.
#[derive(Debug, Clone)]
pub(crate) struct Inputs {
    pub robot: Robot,
    pub unilateral: bool,
    pub models: Vec<CableModel>,
    pub formulations: Vec<Formulation>,
    pub trajectory: Trajectory3,
    pub mpc: MpcSettings,
    pub sensors: Sensors,
    pub substeps: usize,
}

/// The wire's formulation as the solver's (a function, not a `From`: the wire type stays
/// crate-private).
pub(crate) fn formulation(f: CsprFormulationWire) -> Formulation {
    match f {
        CsprFormulationWire::Ei => Formulation::Ei,
        CsprFormulationWire::Classic => Formulation::Classic,
        CsprFormulationWire::Erd => Formulation::Erd,
    }
}

pub(crate) fn formulation_wire(f: Formulation) -> CsprFormulationWire {
    match f {
        Formulation::Ei => CsprFormulationWire::Ei,
        Formulation::Classic => CsprFormulationWire::Classic,
        Formulation::Erd => CsprFormulationWire::Erd,
    }
}

pub(crate) fn model_wire(m: CableModel) -> CsprCableModelWire {
    match m {
        CableModel::Rigid => CsprCableModelWire::Rigid,
        CableModel::Flexible => CsprCableModelWire::Flexible,
    }
}

fn robot_from_wire(w: &CsprRobotWire, cables: &CsprCablesWire, c: &mut Check) -> Robot {
    let d = Robot::default();
    let mut pos = |ptr: &str, v: Option<f64>, def: f64| -> f64 {
        let v = v.unwrap_or(def);
        c.positive(ptr, v);
        v
    };
    let l = pos("/robot/frame_length", w.frame_length, d.frame_length);
    let wd = pos("/robot/frame_width", w.frame_width, d.frame_width);
    let h = pos("/robot/frame_height", w.frame_height, d.frame_height);
    let mut r = Robot::with_frame(l, wd, h);
    r.end_effector_mass = pos(
        "/robot/end_effector_mass",
        w.end_effector_mass,
        d.end_effector_mass,
    );
    r.motor_inertia = pos("/robot/motor_inertia", w.motor_inertia, d.motor_inertia);
    r.drum_radius = pos("/robot/drum_radius", w.drum_radius, d.drum_radius);
    r.gravity = pos("/robot/gravity", w.gravity, d.gravity);
    r.axial_stiffness = pos(
        "/cables/axial_stiffness",
        cables.axial_stiffness,
        d.axial_stiffness,
    );
    r.motor_friction = w.motor_friction.unwrap_or(d.motor_friction);
    c.non_negative("/robot/motor_friction", r.motor_friction);
    r.cable_density = cables.density.unwrap_or(d.cable_density);
    c.non_negative("/cables/density", r.cable_density);
    r.cable_damping = cables.damping.unwrap_or(d.cable_damping);
    c.non_negative("/cables/damping", r.cable_damping);
    if let Some(a) = &w.anchors {
        let mut ok = true;
        for (i, p) in a.iter().enumerate() {
            ok &= c.all_finite(&format!("/robot/anchors/{i}"), p);
        }
        if ok {
            r.anchors = std::array::from_fn(|i| Vector3::new(a[i][0], a[i][1], a[i][2]));
        }
    }
    if c.is_ok() {
        if let Err(e) = r.validate() {
            c.fail("/robot/anchors", e.to_string());
        }
    }
    r
}

fn trajectory_from_wire(
    path: &CsprPathWire,
    timing: &crate::http::crane::wire::TimingWire,
    c: &mut Check,
) -> Option<Trajectory3> {
    let ok_t = timing.idle_ok(c);
    let law: Law = timing.law.unwrap_or(LawWire::Poly5).into();
    let duration = timing.duration.unwrap_or(0.0);
    let point = |c: &mut Check, ptr: &str, p: &[f64]| c.all_finite(ptr, p);
    let t = |d: f64| timing.with(law, d);
    match path {
        CsprPathWire::Step { from, to } => {
            let ok = point(c, "/path/from", from)
                & point(c, "/path/to", to)
                & c.non_negative("/timing/duration", duration);
            (ok && ok_t).then(|| {
                Trajectory3::new(
                    &Path3::Step {
                        from: *from,
                        to: *to,
                    },
                    t(duration),
                )
            })
        }
        CsprPathWire::Polyline {
            points,
            closed,
            dwell,
            segment_durations,
        } => {
            let mut ok = c.require(
                points.len() >= 2,
                "/path/points",
                "needs at least two vertices",
            ) & c.require(
                points.len() <= MAX_VERTICES,
                "/path/points",
                format!("at most {MAX_VERTICES} vertices"),
            ) & c.non_negative("/path/dwell", *dwell);
            for (i, p) in points.iter().enumerate() {
                ok &= point(c, &format!("/path/points/{i}"), p);
            }
            let segments =
                points.len().saturating_sub(1) + usize::from(*closed && points.len() > 1);
            let total = match segment_durations {
                Some(d) => {
                    ok &= c.require(
                        d.len() == segments,
                        "/path/segment_durations",
                        format!("needs one duration per segment ({segments})"),
                    );
                    for (i, v) in d.iter().enumerate() {
                        ok &= c.positive(&format!("/path/segment_durations/{i}"), *v);
                    }
                    d.iter().sum()
                }
                None => {
                    ok &= c.positive("/timing/duration", duration);
                    duration
                }
            };
            if ok {
                let mut pts = points.clone();
                if *closed {
                    pts.push(points[0]);
                }
                for (i, w) in pts.windows(2).enumerate() {
                    let d = ((w[1][0] - w[0][0]).powi(2)
                        + (w[1][1] - w[0][1]).powi(2)
                        + (w[1][2] - w[0][2]).powi(2))
                    .sqrt();
                    ok &= c.require(
                        d > 1e-9,
                        format!("/path/points/{}", (i + 1) % points.len()),
                        "repeats the previous vertex",
                    );
                }
            }
            (ok && ok_t).then(|| {
                Trajectory3::new(
                    &Path3::Polyline {
                        points: points.clone(),
                        closed: *closed,
                        dwell: *dwell,
                        segment_durations: segment_durations.clone(),
                    },
                    t(total),
                )
            })
        }
        CsprPathWire::Spiral {
            center,
            radius_start,
            radius_end,
            start_angle,
            turns,
            z_start,
            z_end,
            clockwise,
        } => {
            let ok = point(c, "/path/center", center)
                & c.non_negative("/path/radius_start", *radius_start)
                & c.non_negative("/path/radius_end", *radius_end)
                & c.finite("/path/start_angle", *start_angle)
                & turns_ok(c, *turns)
                & c.finite("/path/z_start", *z_start)
                & c.finite("/path/z_end", *z_end)
                & c.positive("/timing/duration", duration);
            (ok && ok_t).then(|| {
                Trajectory3::new(
                    &Path3::Spiral {
                        center: *center,
                        radius_start: *radius_start,
                        radius_end: *radius_end,
                        start_angle: *start_angle,
                        turns: *turns,
                        z_start: *z_start,
                        z_end: *z_end,
                        clockwise: *clockwise,
                    },
                    t(duration),
                )
            })
        }
        CsprPathWire::Samples { step, x, y, z } => {
            let n = x.len();
            let ok = c.positive("/path/step", *step)
                & c.require(n >= 2, "/path/x", "needs at least two samples")
                & c.require(
                    n <= MAX_SAMPLES,
                    "/path/x",
                    format!("at most {MAX_SAMPLES} samples"),
                )
                & c.require(
                    y.len() == n,
                    "/path/y",
                    format!("must have the length of x ({n})"),
                )
                & c.require(
                    z.len() == n,
                    "/path/z",
                    format!("must have the length of x ({n})"),
                )
                & c.all_finite("/path/x", x)
                & c.all_finite("/path/y", y)
                & c.all_finite("/path/z", z);
            (ok && ok_t).then(|| {
                let sig = |p: &Vec<f64>| SampledSignal {
                    p: p.clone(),
                    v: None,
                    a: None,
                };
                Trajectory3::samples(SampledReference::new(
                    timing.start,
                    *step,
                    timing.hold,
                    vec![sig(x), sig(y), sig(z)],
                    0.0,
                ))
            })
        }
    }
}

fn controller_from_wire(w: &CsprControllerWire, c: &mut Check) -> MpcSettings {
    let d = MpcSettings::default();
    let mut s = MpcSettings {
        formulation: w.formulation.map(formulation).unwrap_or(d.formulation),
        sample_time: w.sample_time.unwrap_or(d.sample_time),
        prediction_horizon: w.prediction_horizon.unwrap_or(d.prediction_horizon),
        control_horizon: w.control_horizon.unwrap_or(d.control_horizon),
        tension_bounds: w.tension_bounds.unwrap_or(d.tension_bounds),
        tension_rate: w.tension_rate.unwrap_or(d.tension_rate),
        output_weight: w.output_weight.unwrap_or(d.output_weight),
        rate_weight: w.rate_weight.unwrap_or(d.rate_weight),
        input_weight: w.input_weight.unwrap_or(d.input_weight),
        motor_envelope: None,
        erd_window: w.erd_window.unwrap_or(d.erd_window),
        erd_rank_tolerance: w.erd_rank_tolerance.unwrap_or(d.erd_rank_tolerance),
        erd_hold: match w.erd_hold {
            Some(CsprErdHoldWire::Tension) => ErdHold::Tension,
            Some(CsprErdHoldWire::ReferenceDeviation) => ErdHold::ReferenceDeviation,
            None => d.erd_hold,
        },
        classic_rate_bound: w.classic_rate_bound.unwrap_or(d.classic_rate_bound),
        qp_method: match w.qp_solver {
            Some(CsprQpSolverWire::Clarabel) => QpMethod::Clarabel,
            _ => QpMethod::ActiveSet,
        },
    };
    c.positive("/controller/sample_time", s.sample_time);
    c.require(
        s.sample_time <= 0.1,
        "/controller/sample_time",
        "must be at most 0.1 s",
    );
    c.require(
        (1..=2000).contains(&s.prediction_horizon),
        "/controller/prediction_horizon",
        "must be in 1..=2000",
    );
    c.require(
        s.control_horizon >= 1
            && s.control_horizon <= s.prediction_horizon
            && s.control_horizon <= 50,
        "/controller/control_horizon",
        "must be at least 1, at most 50 and at most the prediction horizon",
    );
    let [lo, hi] = s.tension_bounds;
    c.require(
        lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi,
        "/controller/tension_bounds",
        "must be finite with 0 <= min < max",
    );
    c.positive("/controller/tension_rate", s.tension_rate);
    c.positive("/controller/output_weight", s.output_weight);
    c.positive("/controller/rate_weight", s.rate_weight);
    c.positive("/controller/input_weight", s.input_weight);
    c.require(
        s.erd_rank_tolerance.is_finite() && (0.0..1.0).contains(&s.erd_rank_tolerance),
        "/controller/erd_rank_tolerance",
        "must be in [0, 1)",
    );
    c.require(
        s.erd_window == 0 || s.erd_window >= 3,
        "/controller/erd_window",
        "must be 0 or at least 3",
    );
    if let Some(CsprMotorEnvelopeWire {
        peak_torque,
        base_speed,
        max_speed,
    }) = w.motor_envelope
    {
        let ok = c.positive("/controller/motor_envelope/peak_torque", peak_torque)
            & c.positive("/controller/motor_envelope/base_speed", base_speed)
            & c.require(
                max_speed.is_finite() && max_speed > base_speed,
                "/controller/motor_envelope/max_speed",
                "must be finite and above base_speed",
            );
        if ok {
            s.motor_envelope = Some(MotorEnvelope {
                peak_torque,
                base_speed,
                max_speed,
            });
        }
    }
    s
}

fn sensors_from_wire(w: &CsprSensorsWire, c: &mut Check) -> Sensors {
    let d = Sensors::default();
    let s = Sensors {
        encoder_counts: w.encoder_counts.unwrap_or(d.encoder_counts),
        speed_filter_cutoff: w.speed_filter_cutoff.unwrap_or(d.speed_filter_cutoff),
        current_bandwidth: w.current_bandwidth.unwrap_or(d.current_bandwidth),
        torque_constant: w.torque_constant,
    };
    c.require(
        s.encoder_counts >= 4,
        "/sensors/encoder_counts",
        "must be at least 4",
    );
    c.positive("/sensors/speed_filter_cutoff", s.speed_filter_cutoff);
    c.positive("/sensors/current_bandwidth", s.current_bandwidth);
    if let Some(k) = s.torque_constant {
        c.positive("/sensors/torque_constant", k);
    }
    s
}

/// Validate a request.
pub(crate) fn inputs_from_wire(req: &CsprRequest) -> Result<Inputs, ApiError> {
    let mut c = Check::new();
    let robot = robot_from_wire(&req.robot, &req.cables, &mut c);
    let trajectory = trajectory_from_wire(&req.path, &req.timing, &mut c);
    let mpc = controller_from_wire(&req.controller, &mut c);
    let sensors = sensors_from_wire(&req.sensors, &mut c);
    let substeps = req.substeps.unwrap_or(8);
    c.require(
        (1..=100).contains(&substeps),
        "/substeps",
        "must be in 1..=100",
    );
    let models: Vec<CableModel> = match &req.cables.models {
        Some(m) => {
            c.require(!m.is_empty(), "/cables/models", "needs at least one model");
            m.iter()
                .map(|m| match m {
                    CsprCableModelWire::Rigid => CableModel::Rigid,
                    CsprCableModelWire::Flexible => CableModel::Flexible,
                })
                .collect()
        }
        None => vec![CableModel::Rigid, CableModel::Flexible],
    };
    let mut formulations = vec![mpc.formulation];
    for f in &req.compare {
        let f = formulation(*f);
        if !formulations.contains(&f) {
            formulations.push(f);
        }
    }
    c.require(
        models.len() * formulations.len() <= MAX_RUNS,
        "/compare",
        format!("at most {MAX_RUNS} runs per request"),
    );
    c.finish()?;
    let trajectory = trajectory.ok_or_else(|| ApiError::invalid("/path", "invalid path"))?;
    Ok(Inputs {
        robot,
        unilateral: req.cables.unilateral.unwrap_or(true),
        models,
        formulations,
        trajectory,
        mpc,
        sensors,
        substeps,
    })
}

/// A solver error as a pointer into the request.
pub(crate) fn cspr_error(e: CsprError) -> ApiError {
    match e {
        CsprError::Stopped(s) => ApiError::from(s),
        CsprError::Parameter { name, message } => ApiError::invalid(format!("/controller/{name}"), message),
        CsprError::Anchors { message } => ApiError::invalid("/robot/anchors", message),
        CsprError::Workspace { time } => ApiError::invalid(
            "/path",
            format!("the path leaves the workspace (the frame below the exit points) at t = {time:.3} s"),
        ),
        e @ CsprError::Tension { .. } => ApiError::invalid("/path", e.to_string()),
        e @ (CsprError::Equilibrium | CsprError::ReferenceModel | CsprError::Diverged { .. }) => {
            ApiError::invalid("/path", e.to_string())
        }
    }
}

#[cfg(test)]
#[path = "convert_tests.rs"]
mod tests;
