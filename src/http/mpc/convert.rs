//! Wire -> validated domain types (every violation collected with [`Check`]), domain errors ->
//! JSON pointers, and the settings echo.

use nalgebra::DMatrix;

use super::wire::*;
use crate::contract::{ApiError, Check, Violation};
use crate::http::common::linear_plant_from_wire;
use crate::http::feedforward::model_pointer;
use crate::model::two_link_arm::TwoLinkArm;
use crate::model::Plant;
use crate::motion::{Law, Moves, Segment};
use crate::mpc::Disturbance;
use crate::mpc::{
    Bounds, Formulation, Initial, MpcError, MpcSettings, OutputBounds, ReferenceModelKind, Sensors,
    SimulationSettings, SoftPenalty,
};
use crate::numeric::qp::QpMethod;

/// Most prediction-horizon steps.
pub const MAX_PREDICTION_HORIZON: usize = 2000;
/// Most QP variables (`n_in N_c`).
pub const MAX_VARIABLES: usize = 60;
/// Most degrees of freedom of a linear plant.
pub const MAX_DOFS: usize = 50;
/// Default RK4 substeps per sample.
pub const DEFAULT_SUBSTEPS: usize = 4;
/// Default speed-filter cutoff (Hz); the thesis does not give it (ERRATA item 13).
pub const DEFAULT_SPEED_FILTER_CUTOFF: f64 = 15.0;

/// The validated controller problem of a request.
pub struct Problem {
    /// The true plant.
    pub plant: Box<dyn Plant>,
    /// Whether the plant has gravity (the default initial condition depends on it).
    pub gravity: bool,
    /// Controller settings.
    pub settings: MpcSettings,
    /// The reference.
    pub reference: Moves,
    /// Plant with every parameter (echo).
    pub plant_echo: MpcPlant,
    /// Controller with every default (echo).
    pub controller_echo: MpcController,
}

/// Matrix as rows (for responses).
pub fn matrix_rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// The arm's fields, written once: [`MpcArm`] over defaults, and back (the echo).
macro_rules! arm_fields {
    ($($f:ident),* $(,)?) => {
        impl MpcArm {
            /// The arm with every absent parameter taken from `d`.
            pub(crate) fn or(&self, d: &TwoLinkArm) -> TwoLinkArm {
                TwoLinkArm { $($f: self.$f.unwrap_or(d.$f)),* }
            }
        }
        impl From<&TwoLinkArm> for MpcArm {
            fn from(a: &TwoLinkArm) -> Self {
                MpcArm { $($f: Some(a.$f)),* }
            }
        }
    };
}

arm_fields!(
    link1_length,
    link2_length,
    link1_mass,
    link2_mass,
    link1_inertia,
    link2_inertia,
    motor_inertia,
    coupling_inertia,
    encoder_mass,
    bracket_mass,
    joint_stiffness,
    damping_11,
    damping_12,
    damping_21,
    damping_22,
    gravity,
);

fn plant_from_wire(w: &MpcPlant, c: &mut Check) -> Option<(Box<dyn Plant>, bool, MpcPlant)> {
    match w {
        MpcPlant::TwoLinkArm(a) => {
            let arm = a.or(&TwoLinkArm::default());
            if let Err(e) = arm.validate() {
                c.fail(model_pointer(&e), e.to_string());
                return None;
            }
            let echo = MpcPlant::TwoLinkArm(MpcArm::from(&arm));
            let gravity = arm.gravity > 0.0;
            Some((Box::new(arm), gravity, echo))
        }
        MpcPlant::Linear(l) => linear_plant_from_wire(l, MAX_DOFS, c)
            .map(|p| (Box::new(p) as Box<dyn Plant>, false, w.clone())),
    }
}

fn weight(
    w: Option<&MpcWeight>,
    default: &[f64],
    len: usize,
    pointer: &str,
    c: &mut Check,
) -> Vec<f64> {
    match w {
        None => default.to_vec(),
        Some(MpcWeight::Scalar(v)) => {
            c.finite(pointer, *v);
            vec![*v; len]
        }
        Some(MpcWeight::Diagonal(v)) => {
            if c.require(
                v.len() == len,
                pointer,
                format!("needs {len} entries, has {}", v.len()),
            ) {
                c.all_finite(pointer, v);
            }
            v.clone()
        }
    }
}

fn bounds(
    min: &[Option<f64>],
    max: &[Option<f64>],
    len: usize,
    pointer: &str,
    c: &mut Check,
) -> Bounds {
    let side = |v: &[Option<f64>], name: &str, inf: f64, c: &mut Check| -> Vec<f64> {
        let p = format!("{pointer}/{name}");
        if !c.require(
            v.len() == len,
            &p,
            format!("needs {len} entries (null for none), has {}", v.len()),
        ) {
            return vec![inf; len];
        }
        v.iter()
            .enumerate()
            .map(|(i, x)| match x {
                None => inf,
                Some(x) => {
                    c.finite(&format!("{p}/{i}"), *x);
                    *x
                }
            })
            .collect()
    };
    let b = Bounds {
        min: side(min, "min", f64::NEG_INFINITY, c),
        max: side(max, "max", f64::INFINITY, c),
    };
    for i in 0..len.min(b.min.len()).min(b.max.len()) {
        c.require(
            b.min[i] <= b.max[i],
            format!("{pointer}/min/{i}"),
            "must not exceed max",
        );
    }
    b
}

/// The wire form of `b` (`null` for an infinite side), without the output's options.
fn echo_bounds<const OUTPUT: bool>(b: &Bounds) -> MpcBounds<OUTPUT> {
    let f = |v: &[f64]| v.iter().map(|x| x.is_finite().then_some(*x)).collect();
    MpcBounds::new(f(&b.min), f(&b.max))
}

/// Reference from the wire.
pub fn reference_from_wire(w: &MpcReference, c: &mut Check) -> Option<Moves> {
    let MpcReference::Moves { start, segments } = w;
    if !c.all_finite("/reference/start", start) {
        return None;
    }
    let segs: Vec<Segment> = segments
        .iter()
        .map(|s| match s {
            MpcSegment::Move { to, duration, law } => Segment::Move {
                to: to.clone(),
                duration: *duration,
                law: match law.unwrap_or(MpcLaw::Poly5) {
                    MpcLaw::Poly5 => Law::Poly5,
                    MpcLaw::Poly7 => Law::Poly7,
                },
            },
            MpcSegment::Dwell { dwell } => Segment::Dwell(*dwell),
        })
        .collect();
    match Moves::new(start.clone(), &segs) {
        Ok(m) => Some(m),
        Err(e) => {
            let pointer = match &e {
                crate::motion::MotionError::MoveDuration { index, .. } => {
                    format!("/reference/segments/{index}/duration")
                }
                crate::motion::MotionError::DwellDuration { index, .. } => {
                    format!("/reference/segments/{index}/dwell")
                }
                _ => "/reference".into(),
            };
            c.fail(pointer, e.to_string());
            None
        }
    }
}

/// Validate plant, controller and reference; collect every violation.
pub fn problem_from_wire(
    plant: &MpcPlant,
    sample_time: f64,
    controller: &MpcController,
    reference: &MpcReference,
) -> Result<Problem, ApiError> {
    let mut c = Check::new();
    c.positive("/sample_time", sample_time);
    let plant = plant_from_wire(plant, &mut c);
    let reference = reference_from_wire(reference, &mut c);
    let Some((plant, gravity, plant_echo)) = plant else {
        c.finish()?;
        return Err(ApiError::invalid("/plant", "invalid plant"));
    };
    let m = plant.inputs();
    let p = m;
    if let Some(r) = &reference {
        use crate::motion::Reference;
        c.require(
            r.dim() == p,
            "/reference/start",
            format!("needs {p} entries (one per output), has {}", r.dim()),
        );
    }
    let w = controller;
    let np = w.prediction_horizon;
    let nc = w.control_horizon.unwrap_or(1);
    c.require(
        (1..=MAX_PREDICTION_HORIZON).contains(&np),
        "/controller/prediction_horizon",
        format!("must be between 1 and {MAX_PREDICTION_HORIZON}"),
    );
    c.require(
        nc >= 1 && nc <= np,
        "/controller/control_horizon",
        format!("must be between 1 and the prediction horizon ({np})"),
    );
    c.require(
        nc * m <= MAX_VARIABLES,
        "/controller/control_horizon",
        format!("control horizon x inputs must be at most {MAX_VARIABLES}"),
    );
    let q = weight(
        w.output_weight.as_ref(),
        &vec![1.0; p],
        p,
        "/controller/output_weight",
        &mut c,
    );
    let s = weight(
        w.terminal_weight.as_ref(),
        &q,
        p,
        "/controller/terminal_weight",
        &mut c,
    );
    let r = weight(
        w.move_weight.as_ref(),
        &vec![1.0; m],
        m,
        "/controller/move_weight",
        &mut c,
    );
    for (name, v) in [("output_weight", &q), ("terminal_weight", &s)] {
        c.require(
            v.iter().all(|x| *x >= 0.0),
            format!("/controller/{name}"),
            "entries must be zero or positive",
        );
    }
    c.require(
        r.iter().all(|x| *x > 0.0),
        "/controller/move_weight",
        "entries must be positive",
    );
    let input_bounds = w
        .input_bounds
        .as_ref()
        .map(|b| bounds(&b.min, &b.max, m, "/controller/input_bounds", &mut c));
    let move_bounds = w
        .move_bounds
        .as_ref()
        .map(|b| bounds(&b.min, &b.max, m, "/controller/move_bounds", &mut c));
    if let Some(b) = &move_bounds {
        for i in 0..m.min(b.min.len()) {
            c.require(
                b.min[i] <= 0.0 && b.max[i] >= 0.0,
                format!("/controller/move_bounds/min/{i}"),
                "the range must contain 0 (holding the input)",
            );
        }
    }
    let output_bounds = w.output_bounds.as_ref().map(|o| {
        if let Some(s) = o.soft {
            c.non_negative("/controller/output_bounds/soft/l1", s.l1);
            c.positive("/controller/output_bounds/soft/l2", s.l2);
        }
        OutputBounds {
            bounds: bounds(&o.min, &o.max, p, "/controller/output_bounds", &mut c),
            relative_to_reference: o.relative_to_reference.unwrap_or(false),
            soft: o.soft.map(|s| SoftPenalty { l1: s.l1, l2: s.l2 }),
        }
    });
    let kind = w
        .reference_model
        .unwrap_or(MpcReferenceModel::PositionVelocityAcceleration);
    if let Some(rank) = w.rank {
        let nr = p * if kind == MpcReferenceModel::PositionVelocity {
            2
        } else {
            3
        };
        c.require(
            rank >= 1 && rank <= nr,
            "/controller/rank",
            format!("must be between 1 and {nr}"),
        );
    }
    c.finish()?;
    let Some(reference) = reference else {
        return Err(ApiError::invalid("/reference", "invalid reference"));
    };
    let formulation = w.formulation.unwrap_or(MpcFormulation::Erd);
    let qp = w.qp_solver.unwrap_or(MpcQpSolver::ActiveSet);
    let settings = MpcSettings {
        sample_time,
        formulation: formulation_from(formulation),
        reference_model: kind_from(kind),
        rank: w.rank,
        prediction_horizon: np,
        control_horizon: nc,
        output_weight: q.clone(),
        terminal_weight: s.clone(),
        move_weight: r.clone(),
        input_bounds,
        move_bounds,
        output_bounds,
        qp_solver: match qp {
            MpcQpSolver::ActiveSet => QpMethod::ActiveSet,
            MpcQpSolver::Clarabel => QpMethod::Clarabel,
        },
    };
    let controller_echo = MpcController {
        formulation: Some(formulation),
        reference_model: Some(kind),
        rank: w.rank,
        prediction_horizon: np,
        control_horizon: Some(nc),
        output_weight: Some(MpcWeight::Diagonal(q)),
        terminal_weight: Some(MpcWeight::Diagonal(s)),
        move_weight: Some(MpcWeight::Diagonal(r)),
        input_bounds: settings.input_bounds.as_ref().map(echo_bounds),
        move_bounds: settings.move_bounds.as_ref().map(echo_bounds),
        output_bounds: settings.output_bounds.as_ref().map(|o| MpcOutputBounds {
            relative_to_reference: Some(o.relative_to_reference),
            soft: o.soft.map(|s| MpcSoft { l1: s.l1, l2: s.l2 }),
            ..echo_bounds(&o.bounds)
        }),
        qp_solver: Some(qp),
    };
    Ok(Problem {
        plant,
        gravity,
        settings,
        reference,
        plant_echo,
        controller_echo,
    })
}

/// Domain formulation.
pub fn formulation_from(f: MpcFormulation) -> Formulation {
    match f {
        MpcFormulation::Ei => Formulation::Ei,
        MpcFormulation::Erd => Formulation::Erd,
        MpcFormulation::Preview => Formulation::Preview,
    }
}

/// Wire formulation.
pub fn formulation_to(f: Formulation) -> MpcFormulation {
    match f {
        Formulation::Ei => MpcFormulation::Ei,
        Formulation::Erd => MpcFormulation::Erd,
        Formulation::Preview => MpcFormulation::Preview,
    }
}

fn kind_from(k: MpcReferenceModel) -> ReferenceModelKind {
    match k {
        MpcReferenceModel::PositionVelocity => ReferenceModelKind::PositionVelocity,
        MpcReferenceModel::PositionVelocityAcceleration => {
            ReferenceModelKind::PositionVelocityAcceleration
        }
    }
}

/// Wire reference model.
pub fn kind_to(k: ReferenceModelKind) -> MpcReferenceModel {
    match k {
        ReferenceModelKind::PositionVelocity => MpcReferenceModel::PositionVelocity,
        ReferenceModelKind::PositionVelocityAcceleration => {
            MpcReferenceModel::PositionVelocityAcceleration
        }
    }
}

/// Simulation settings with every default, and their echo.
pub fn simulation_from_wire(
    w: Option<&MpcSimulation>,
    problem: &Problem,
) -> Result<(SimulationSettings, MpcSimulation), ApiError> {
    let d = MpcSimulation::default();
    let w = w.unwrap_or(&d);
    let n = problem.plant.dofs();
    let m = problem.plant.inputs();
    let mut c = Check::new();
    let initial = w.initial.unwrap_or(if problem.gravity {
        MpcInitial::StaticEquilibrium
    } else {
        MpcInitial::Rest
    });
    let substeps = w.substeps.unwrap_or(DEFAULT_SUBSTEPS);
    c.require(
        (1..=1000).contains(&substeps),
        "/simulation/substeps",
        "must be between 1 and 1000",
    );
    let sensors = w.sensors.as_ref().map(|s| {
        let cutoff = s.speed_filter_cutoff.unwrap_or(DEFAULT_SPEED_FILTER_CUTOFF);
        let p = "/simulation/sensors/counts_per_revolution";
        if c.require(
            s.counts_per_revolution.len() == n,
            p,
            format!("needs {n} entries (one per coordinate)"),
        ) {
            for (i, v) in s.counts_per_revolution.iter().enumerate() {
                c.require(
                    v.is_finite() && *v >= 1.0,
                    format!("{p}/{i}"),
                    "must be at least 1",
                );
            }
        }
        c.positive("/simulation/sensors/speed_filter_cutoff", cutoff);
        Sensors {
            counts_per_revolution: s.counts_per_revolution.clone(),
            speed_filter_cutoff: cutoff,
        }
    });
    if let Some(a) = w.actuator {
        c.positive("/simulation/actuator/bandwidth", a.bandwidth);
    }
    let delay = w.delay.unwrap_or(0);
    c.require(
        delay <= 10_000,
        "/simulation/delay",
        "must be at most 10000 samples",
    );
    let hold = w.hold.unwrap_or(0.0);
    c.non_negative("/simulation/hold", hold);
    let disturbances = w.disturbances.clone().unwrap_or_default();
    for (i, d) in disturbances.iter().enumerate() {
        c.finite(&format!("/simulation/disturbances/{i}/time"), d.time);
        if c.require(
            d.value.len() == m,
            format!("/simulation/disturbances/{i}/value"),
            format!("needs {m} entries (one per input)"),
        ) {
            c.all_finite(&format!("/simulation/disturbances/{i}/value"), &d.value);
        }
    }
    c.finish()?;
    let on_failure = w.on_qp_failure.unwrap_or(MpcOnFailure::Error);
    let settings = SimulationSettings {
        initial: match initial {
            MpcInitial::StaticEquilibrium => Initial::StaticEquilibrium,
            MpcInitial::Rest => Initial::Rest,
        },
        substeps,
        sensors: sensors.clone(),
        actuator_bandwidth: w.actuator.map(|a| a.bandwidth),
        delay,
        disturbances: disturbances
            .iter()
            .map(|d| Disturbance {
                time: d.time,
                value: d.value.clone(),
            })
            .collect(),
        hold,
        hold_on_failure: on_failure == MpcOnFailure::Hold,
        record_trace: false,
    };
    let echo = MpcSimulation {
        initial: Some(initial),
        substeps: Some(substeps),
        sensors: sensors.map(|s| MpcSensors {
            counts_per_revolution: s.counts_per_revolution,
            speed_filter_cutoff: Some(s.speed_filter_cutoff),
        }),
        actuator: w.actuator,
        delay: Some(delay),
        disturbances: Some(disturbances),
        hold: Some(hold),
        on_qp_failure: Some(on_failure),
    };
    Ok((settings, echo))
}

/// A domain error as an API error with a pointer to the field at fault.
pub fn error_to_api(e: MpcError) -> ApiError {
    match e {
        MpcError::Model(m) => ApiError::invalid(model_pointer(&m), m.to_string()),
        MpcError::Setting { field, reason } => {
            ApiError::invalid(format!("/{}", field.replace('.', "/")), reason)
        }
        e @ MpcError::Unstable { .. } => ApiError::invalid("/controller", e.to_string()),
        MpcError::Infeasible {
            step,
            time,
            ref constraint,
        } => {
            // the output bounds are the ones to relax when they take part
            let field = if constraint.contains("output_bounds") {
                "output_bounds"
            } else {
                constraint
                    .split([' ', ','])
                    .next()
                    .filter(|f| f.ends_with("_bounds"))
                    .unwrap_or("input_bounds")
            };
            ApiError::Invalid(vec![Violation::new(
                format!("/controller/{field}"),
                format!(
                    "infeasible hard constraint at step {step} (t = {time} s): {constraint}; make the bounds soft or wider"
                ),
            )])
        }
        e @ MpcError::Qp { .. } => ApiError::invalid("/controller/qp_solver", e.to_string()),
        e @ MpcError::Diverged { .. } => ApiError::invalid("/simulation", e.to_string()),
        MpcError::Stopped(s) => s.into(),
    }
}

#[cfg(test)]
#[path = "convert_tests.rs"]
mod tests;
