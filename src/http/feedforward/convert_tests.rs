//! Unit tests of `convert.rs`.

use super::*;
use crate::cancel::Stopped;
use crate::http::common::LinearPlantWire;

fn linear(mass: Vec<Vec<f64>>, input: Vec<Vec<f64>>) -> PlantWire {
    PlantWire::Linear(LinearPlantWire {
        mass,
        damping: vec![vec![0.1, 0.0], vec![0.0, 0.1]],
        stiffness: vec![vec![2.0, -1.0], vec![-1.0, 1.0]],
        input,
        output: vec![vec![0.0, 1.0]],
    })
}

fn pointers(c: Check) -> Vec<String> {
    match c.finish() {
        Err(ApiError::Invalid(v)) => v.into_iter().map(|v| v.pointer).collect(),
        other => panic!("expected violations, got {other:?}"),
    }
}

#[test]
fn a_valid_linear_plant_converts() {
    let mut c = Check::new();
    let w = linear(
        vec![vec![1.0, 0.0], vec![0.0, 1.0]],
        vec![vec![1.0], vec![0.0]],
    );
    let p = plant_from_wire(&w, &mut c).expect("valid");
    assert!(c.finish().is_ok());
    assert_eq!((p.dofs(), p.inputs()), (2, 1));
}

#[test]
fn every_bad_matrix_is_reported_at_its_field() {
    let mut c = Check::new();
    let w = linear(
        vec![vec![1.0, 0.0], vec![0.0, -1.0]],
        vec![vec![1.0], vec![0.0]],
    );
    assert!(plant_from_wire(&w, &mut c).is_none());
    assert_eq!(pointers(c), ["/plant/mass"]);
    // Too many inputs for two degrees of freedom.
    let mut c = Check::new();
    let w = linear(
        vec![vec![1.0, 0.0], vec![0.0, 1.0]],
        vec![vec![1.0, 0.0], vec![0.0, 1.0]],
    );
    assert!(plant_from_wire(&w, &mut c).is_none());
    assert_eq!(pointers(c), ["/plant/input"]);
}

#[test]
fn steps_must_divide_the_output_step() {
    let mut c = Check::new();
    assert_eq!(
        steps_from_wire(1e-3, Some(1e-2), None, None, None, None, &mut c),
        Some((1e-3, 1e-2, 2))
    );
    let mut c = Check::new();
    assert!(steps_from_wire(1e-3, Some(1.5e-3), Some(0), Some(2.0), None, None, &mut c).is_none());
    assert_eq!(
        pointers(c),
        ["/output_step", "/verification_substeps", "/alpha"]
    );
}

#[test]
fn solver_errors_point_at_what_the_client_can_change() {
    let e = inversion_error(InversionError::StepTooLarge {
        step: 0.1,
        alpha: 0.5,
        poles: vec![nalgebra::Complex::new(-100.0, 0.0)],
    });
    match e {
        ApiError::Invalid(v) => {
            assert_eq!(v[0].pointer, "/step");
            assert!(v[0].message.contains("-100.0000"), "{}", v[0].message);
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        inversion_error(InversionError::Stopped(Stopped::Deadline { limit_seconds: 2.0 })),
        ApiError::Deadline { limit_seconds } if limit_seconds == 2.0
    ));
    assert!(matches!(
        inversion_error(InversionError::Stopped(Stopped::Cancelled)),
        ApiError::Cancelled
    ));
}

#[test]
fn the_study_is_checked_field_by_field() {
    let mut c = Check::new();
    let s = StudyWire {
        runs: 0,
        relative_std: 0.7,
        actuator_bandwidth: Some([10.0, 1.0]),
        seed: 3,
        perturbed_parameters: None,
        shard: None,
    };
    let settings = study_from_wire(&s, None, &mut c);
    assert_eq!(settings.seed, 3);
    assert_eq!(
        pointers(c),
        [
            "/study/runs",
            "/study/relative_std",
            "/study/actuator_bandwidth"
        ]
    );
}
