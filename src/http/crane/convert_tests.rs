//! Unit tests of `convert.rs`.

use super::*;
use crate::cancel::Stopped;

fn crane_wire() -> CraneWire {
    serde_json::from_value(serde_json::json!({"cable_length": 0.9624, "load_mass": 0.2011}))
        .unwrap()
}

fn pointers(e: ApiError) -> Vec<String> {
    match e {
        ApiError::Invalid(v) => v.into_iter().map(|v| v.pointer).collect(),
        other => panic!("not invalid: {other:?}"),
    }
}

#[test]
fn crane_violations_point_below_the_prefix() {
    let mut w = crane_wire();
    w.cable_length = -1.0;
    w.platform_damping = Some([0.1, -0.2]);
    let mut c = Check::new();
    assert!(crane_from_wire(&w, "/x", &mut c).is_none());
    assert_eq!(
        pointers(c.finish().unwrap_err()),
        [
            "/x/cable_length",
            "/x/platform_damping/1",
            "/x/platform_mass"
        ]
    );
    let mut c = Check::new();
    let crane = crane_from_wire(&crane_wire(), "/crane", &mut c).unwrap();
    assert_eq!(crane.gravity, 9.81);
    assert!(crane.platform.is_none());
}

#[test]
fn plan_inputs_collect_every_violation_and_grid_counts_steps() {
    let path: PathWire = serde_json::from_value(serde_json::json!(
        {"kind": "circle", "center": [0.0, 0.0], "radius": 0.2}
    ))
    .unwrap();
    let timing: TimingWire =
        serde_json::from_value(serde_json::json!({"start": 2.0, "duration": 8.0, "hold": 4.0}))
            .unwrap();
    let ok = plan_inputs(
        &crane_wire(),
        &path,
        &timing,
        Some(0.9999),
        1e-3,
        Some(0.016),
        None,
        None,
        None,
        None,
    )
    .unwrap();
    let g = ok.spec.grid;
    assert_eq!((g.ratio, g.substeps, g.n_steps), (16, 2, 875 * 16));
    assert!((g.end_time - 14.0).abs() < 1e-12);
    let bad = plan_inputs(
        &crane_wire(),
        &path,
        &timing,
        Some(1.0),
        1e-3,
        Some(0.0165),
        Some(LimitsWire {
            platform_speed: Some(-1.0),
            max_jerk: Some([1.0, 0.0]),
            ..Default::default()
        }),
        Some(3.0),
        Some(0),
        Some(0.5),
    );
    let p = pointers(bad.err().unwrap());
    for want in [
        "/verification_substeps",
        "/rk4_margin",
        "/limits/platform_speed",
        "/limits/max_jerk/1",
        "/nyquist_fraction",
        "/beta",
    ] {
        assert!(p.iter().any(|x| x == want), "{want} missing from {p:?}");
    }
}

#[test]
fn domain_errors_map_to_the_field_at_fault() {
    let diverged = |a: f64| PlanningError::Diverged {
        t: 1.0,
        peak_reference_acceleration: a,
        gravity: 9.81,
        cable_length: 1.0,
    };
    assert_eq!(pointers(planning_error(diverged(5.0))), ["/timing"]);
    assert_eq!(pointers(planning_error(diverged(0.01))), ["/beta"]);
    assert_eq!(
        pointers(planning_error(PlanningError::StepTooLarge)),
        ["/step"]
    );
    assert_eq!(
        pointers(planning_error(PlanningError::Simulation(
            SimError::Diverged { t: 2.0 }
        ))),
        [""]
    );
    assert!(matches!(
        planning_error(PlanningError::Stopped(Stopped::Cancelled)),
        ApiError::Cancelled
    ));
}
