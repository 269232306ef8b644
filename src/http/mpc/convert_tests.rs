//! Unit tests of `convert.rs`.
use super::*;

fn arm_controller() -> MpcController {
    MpcController {
        formulation: None,
        reference_model: None,
        rank: None,
        prediction_horizon: 140,
        control_horizon: None,
        output_weight: None,
        terminal_weight: None,
        move_weight: Some(MpcWeight::Scalar(50.0)),
        input_bounds: None,
        move_bounds: None,
        output_bounds: None,
        qp_solver: None,
    }
}

fn reference() -> MpcReference {
    MpcReference::Moves {
        start: vec![-0.1],
        segments: vec![MpcSegment::Move {
            to: vec![0.1],
            duration: 1.0,
            law: None,
        }],
    }
}

#[test]
fn defaults_are_filled_and_echoed() {
    let p = problem_from_wire(
        &MpcPlant::TwoLinkArm(MpcArm::default()),
        1e-3,
        &arm_controller(),
        &reference(),
    )
    .unwrap();
    assert_eq!(p.settings.control_horizon, 1);
    assert_eq!(p.settings.move_weight, vec![50.0]);
    assert_eq!(p.controller_echo.formulation, Some(MpcFormulation::Erd));
    let MpcPlant::TwoLinkArm(a) = p.plant_echo else {
        panic!()
    };
    assert_eq!(a.link2_length, Some(0.15));
    let (s, echo) = simulation_from_wire(None, &p).unwrap();
    assert_eq!(s.initial, Initial::StaticEquilibrium);
    assert_eq!(echo.substeps, Some(4));
}

#[test]
fn every_violation_is_reported() {
    let mut c = arm_controller();
    c.control_horizon = Some(200);
    c.move_weight = Some(MpcWeight::Diagonal(vec![1.0, 2.0]));
    c.input_bounds = Some(MpcBounds::new(vec![Some(1.0)], vec![Some(-1.0)]));
    let err = problem_from_wire(
        &MpcPlant::TwoLinkArm(MpcArm {
            link2_length: Some(-1.0),
            ..MpcArm::default()
        }),
        -1e-3,
        &c,
        &reference(),
    )
    .err()
    .unwrap();
    let ApiError::Invalid(v) = err else { panic!() };
    let ptrs: Vec<&str> = v.iter().map(|v| v.pointer.as_str()).collect();
    assert!(ptrs.contains(&"/sample_time"), "{ptrs:?}");
    assert!(ptrs.contains(&"/plant/link2_length"), "{ptrs:?}");
    let p = problem_from_wire(
        &MpcPlant::TwoLinkArm(MpcArm::default()),
        1e-3,
        &c,
        &reference(),
    )
    .err()
    .unwrap();
    let ApiError::Invalid(v) = p else { panic!() };
    let ptrs: Vec<&str> = v.iter().map(|v| v.pointer.as_str()).collect();
    for want in [
        "/controller/control_horizon",
        "/controller/move_weight",
        "/controller/input_bounds/min/0",
    ] {
        assert!(ptrs.contains(&want), "{want} missing from {ptrs:?}");
    }
}

#[test]
fn errors_point_at_fields() {
    let e = error_to_api(MpcError::Infeasible {
        step: 12,
        time: 0.012,
        constraint: "move_bounds, horizon step 0, input 0".into(),
    });
    let ApiError::Invalid(v) = e else { panic!() };
    assert_eq!(v[0].pointer, "/controller/move_bounds");
    assert!(v[0].message.contains("step 12"));
    let e = error_to_api(MpcError::setting(
        "simulation.sensors.speed_filter_cutoff",
        "x",
    ));
    let ApiError::Invalid(v) = e else { panic!() };
    assert_eq!(v[0].pointer, "/simulation/sensors/speed_filter_cutoff");
}
