//! Unit tests of `convert.rs`: validation with pointers, defaults, and the solver's errors as
//! pointers.
use super::*;
use crate::cancel::Stopped;

fn request(v: serde_json::Value) -> CsprRequest {
    serde_json::from_value(v).unwrap()
}

fn step() -> serde_json::Value {
    serde_json::json!({
        "path": {"kind": "step", "from": [0.0, 0.3, -0.8], "to": [0.0, 0.3, -0.9]},
        "timing": {"start": 0.1, "duration": 0.0, "hold": 0.3}
    })
}

fn pointers(e: ApiError) -> Vec<String> {
    match e {
        ApiError::Invalid(v) => v.into_iter().map(|x| x.pointer).collect(),
        other => panic!("expected 422 with pointers, got {other:?}"),
    }
}

#[test]
fn defaults_are_both_cable_models_one_formulation_and_eight_substeps() {
    let inputs = inputs_from_wire(&request(step())).unwrap();
    assert_eq!(inputs.models, vec![CableModel::Rigid, CableModel::Flexible]);
    assert_eq!(inputs.formulations, vec![inputs.mpc.formulation]);
    assert_eq!(inputs.substeps, 8);
    assert!(inputs.unilateral);
}

#[test]
fn compare_adds_each_formulation_once_after_the_controllers() {
    let mut v = step();
    v["controller"] = serde_json::json!({"formulation": "ei"});
    v["compare"] = serde_json::json!(["erd", "ei", "classic", "erd"]);
    let inputs = inputs_from_wire(&request(v)).unwrap();
    assert_eq!(
        inputs.formulations,
        vec![Formulation::Ei, Formulation::Erd, Formulation::Classic]
    );
    for f in [Formulation::Ei, Formulation::Classic, Formulation::Erd] {
        assert_eq!(formulation(formulation_wire(f)), f);
    }
}

#[test]
fn bad_input_points_at_the_fields() {
    let ptrs = pointers(
        inputs_from_wire(&request(serde_json::json!({
            "robot": {"end_effector_mass": -1.0},
            "path": {"kind": "polyline", "points": [[0.0, 0.3, -0.5]]},
            "timing": {"duration": 1.0},
            "controller": {"tension_bounds": [50.0, 20.0], "control_horizon": 0},
            "substeps": 0
        })))
        .unwrap_err(),
    );
    for p in [
        "/robot/end_effector_mass",
        "/path/points",
        "/controller/tension_bounds",
        "/controller/control_horizon",
        "/substeps",
    ] {
        assert!(ptrs.iter().any(|x| x == p), "{p} missing from {ptrs:?}");
    }
    let mut v = step();
    v["robot"] =
        serde_json::json!({"anchors": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]});
    let ptrs = pointers(inputs_from_wire(&request(v)).unwrap_err());
    assert_eq!(ptrs[0], "/robot/anchors");
    let mut v = step();
    v["cables"] = serde_json::json!({"models": []});
    assert!(pointers(inputs_from_wire(&request(v)).unwrap_err()).contains(&"/cables/models".into()));
}

#[test]
fn more_runs_than_a_request_may_point_at_compare() {
    // Models are run as listed: 2 x 3 formulations = 6 runs pass, 5 x 3 = 15 do not.
    let mut v = step();
    v["compare"] = serde_json::json!(["ei", "classic", "erd"]);
    let inputs = inputs_from_wire(&request(v.clone())).unwrap();
    assert_eq!(inputs.models.len() * inputs.formulations.len(), 6);
    v["cables"] =
        serde_json::json!({"models": ["rigid", "flexible", "rigid", "flexible", "rigid"]});
    assert_eq!(
        pointers(inputs_from_wire(&request(v)).unwrap_err()),
        vec!["/compare"]
    );
}

#[test]
fn solver_errors_point_at_the_field_that_causes_them() {
    let cases = [
        (
            CsprError::Parameter {
                name: "prediction_horizon",
                message: "too long".into(),
            },
            "/controller/prediction_horizon",
        ),
        (
            CsprError::Anchors {
                message: "collinear".into(),
            },
            "/robot/anchors",
        ),
        (CsprError::Workspace { time: 1.25 }, "/path"),
        (
            CsprError::Tension {
                time: 0.0,
                cable: 2,
                tension: 400.0,
                min: 10.0,
                max: 300.0,
            },
            "/path",
        ),
        (CsprError::Equilibrium, "/path"),
        (CsprError::ReferenceModel, "/path"),
        (CsprError::Diverged { time: 2.0 }, "/path"),
    ];
    for (e, pointer) in cases {
        let text = e.to_string();
        let ApiError::Invalid(v) = cspr_error(e) else {
            panic!("expected 422 for {text}");
        };
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].pointer, pointer, "{text}");
    }
    let ApiError::Invalid(v) = cspr_error(CsprError::Workspace { time: 1.25 }) else {
        unreachable!()
    };
    assert!(v[0].message.contains("t = 1.250 s"), "{}", v[0].message);
    assert!(matches!(
        cspr_error(CsprError::Stopped(Stopped::Cancelled)),
        ApiError::Cancelled
    ));
}
