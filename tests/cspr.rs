//! Cable-suspended parallel robot (thesis Chapters 4 and 5): the golden cases of Section 4.4 and
//! the Chapter 5 claims, simulated in closed loop.

use tiptrack::cancel::Cancel;
use tiptrack::cspr::{
    simulate, CableModel, CsprError, ErdHold, Formulation, MotorEnvelope, MpcSettings, Path3,
    Robot, RunResult, Scenario, Sensors, Trajectory3,
};
use tiptrack::motion::{Law, Timing};

pub fn timing(start: f64, duration: f64, hold: f64) -> Timing {
    Timing {
        law: Law::Poly5,
        start,
        duration,
        hold,
    }
}

/// Test 1: a descending step of 0.4 m at the centre of the workspace.
pub fn step_path() -> (Path3, Timing) {
    (
        Path3::Step {
            from: [0.0, 0.3, -0.8],
            to: [0.0, 0.3, -1.2],
        },
        timing(0.5, 0.0, 2.5),
    )
}

/// Test 2: an equilateral triangle of circumradius 0.3 m at z = -0.5 m, 2 s per side, 1 s rest at
/// each vertex (10 s).
pub fn triangle_path() -> (Path3, Timing) {
    let (c, r) = ([0.0, 0.3], 0.3);
    let pts = (0..3)
        .map(|k| {
            let a = std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::TAU / 3.0;
            [c[0] + r * a.cos(), c[1] + r * a.sin(), -0.5]
        })
        .collect();
    (
        Path3::Polyline {
            points: pts,
            closed: true,
            dwell: 1.0,
            segment_durations: Some(vec![2.0; 3]),
        },
        timing(1.0, 6.0, 1.0),
    )
}

/// Test 3: an Archimedean spiral, 4 turns from 1.57 rad, rising from z = -1.5 to -0.5 m in 12 s
/// (the library's geometry, shared with the benchmark).
pub fn spiral_path() -> (Path3, Timing) {
    tiptrack::cspr::test3_spiral()
}

pub fn scenario(path: (Path3, Timing), model: CableModel, formulation: Formulation) -> Scenario {
    Scenario {
        robot: Robot::default(),
        model,
        unilateral: true,
        trajectory: Trajectory3::new(&path.0, path.1),
        mpc: MpcSettings {
            formulation,
            ..MpcSettings::default()
        },
        sensors: Sensors::default(),
        substeps: 8,
    }
}

pub fn run(path: (Path3, Timing), model: CableModel, formulation: Formulation) -> RunResult {
    simulate(&scenario(path, model, formulation), &Cancel::never()).unwrap()
}

/// Every run: commanded tensions within their bounds to 1e-6 N (and the QP's own solution too,
/// so the final clamp hides nothing), no QP failure.
fn assert_feasible(name: &str, r: &RunResult) {
    let m = &r.metrics;
    assert!(
        m.worst_bound_violation <= 1e-6,
        "{name}: violation {}",
        m.worst_bound_violation
    );
    assert!(
        m.qp_bound_residual <= 1e-6,
        "{name}: QP residual {}",
        m.qp_bound_residual
    );
    assert_eq!(m.qp_failures, 0, "{name}");
    for i in 0..3 {
        for (k, &u) in r.tension_command[i].iter().enumerate() {
            assert!(
                u >= r.tension_lower[i][k] - 1e-6 && u <= r.tension_upper[i][k] + 1e-6,
                "{name}"
            );
            assert!((10.0 - 1e-6..=200.0 + 1e-6).contains(&u), "{name}");
        }
    }
}

fn within(name: &str, got: f64, thesis: f64, lo: f64, hi: f64) {
    assert!(
        got >= lo && got <= hi,
        "{name}: {:.2} mm, thesis {thesis} mm, accepted [{lo}, {hi}]",
        got * 1e3
    );
}

/// Test 1 (Section 4.4.2.1): the descending step drives the tensions to their lower bound, which
/// holds; the rigid model settles on the target (no static error), EI beats classic with both
/// cable models.
#[test]
fn thesis_test1_step_lower_bound_active_and_respected() {
    for model in [CableModel::Rigid, CableModel::Flexible] {
        let ei = run(step_path(), model, Formulation::Ei);
        let classic = run(step_path(), model, Formulation::Classic);
        show(&format!("step {}", model.name()), &ei);
        assert_feasible("step ei", &ei);
        assert_feasible("step classic", &classic);
        assert!(
            ei.metrics.lower_bound_active_time >= 0.02,
            "{model:?}: lower bound never active"
        );
        assert!(ei.metrics.rms_contour_error < classic.metrics.rms_contour_error);
        assert!(ei.metrics.max_contour_error < classic.metrics.max_contour_error);
        let n = ei.t.len() - 1;
        let final_err =
            ((ei.position[2][n] - (-1.2)).powi(2) + (ei.position[1][n] - 0.3).powi(2)).sqrt();
        match model {
            CableModel::Rigid => assert!(final_err < 2e-4, "rigid final error {final_err}"),
            // The static sag of the flexible cables stays: the encoders cannot see it.
            CableModel::Flexible => {
                assert!(final_err < 1e-2 && ei.metrics.static_deflection > 1e-3)
            }
        }
    }
}

/// Test 2 (Section 4.4.2.3): the triangle. Thesis: rigid 3.7 / 1.0 mm, flexible 4.1 / 1.4 mm
/// (max / RMS), static deflection 0.6 mm; our geometry (documented in docs/cspr.md) gives the
/// same magnitudes.
#[test]
fn thesis_test2_triangle_contour_errors() {
    let rigid = run(triangle_path(), CableModel::Rigid, Formulation::Ei);
    let flexible = run(triangle_path(), CableModel::Flexible, Formulation::Ei);
    let classic = run(triangle_path(), CableModel::Rigid, Formulation::Classic);
    let classic_flexible = run(triangle_path(), CableModel::Flexible, Formulation::Classic);
    show("triangle rigid", &rigid);
    show("triangle flexible", &flexible);
    show("triangle rigid classic", &classic);
    show("triangle flexible classic", &classic_flexible);
    for r in [&rigid, &flexible, &classic, &classic_flexible] {
        assert_feasible("triangle", r);
        assert!(r.metrics.planar_contour);
    }
    within(
        "rigid max",
        rigid.metrics.max_contour_error,
        3.7,
        1.5e-3,
        5.5e-3,
    );
    within(
        "rigid rms",
        rigid.metrics.rms_contour_error,
        1.0,
        0.3e-3,
        1.5e-3,
    );
    within(
        "flexible max",
        flexible.metrics.max_contour_error,
        4.1,
        2.0e-3,
        6.2e-3,
    );
    within(
        "flexible rms",
        flexible.metrics.rms_contour_error,
        1.4,
        0.7e-3,
        2.1e-3,
    );
    assert!(flexible.metrics.rms_contour_error > rigid.metrics.rms_contour_error);
    assert!(flexible.metrics.max_contour_error > rigid.metrics.max_contour_error);
    assert!(flexible.metrics.static_deflection < 1e-3 && rigid.metrics.static_deflection < 1e-5);
    // MPC-EI beats the classic benchmark (no integrator, `R_u = 5e-6`, no tension-rate bound:
    // ERRATA item 20) with both cable models, by about an order of magnitude as the thesis says.
    for (ei, classic) in [(&rigid, &classic), (&flexible, &classic_flexible)] {
        assert!(ei.metrics.rms_contour_error < 0.2 * classic.metrics.rms_contour_error);
        assert!(ei.metrics.max_contour_error < 0.2 * classic.metrics.max_contour_error);
    }
}

/// Test 3 (Section 4.4.2.4): the rising spiral, 3-D contour error. Thesis: rigid 8.2 / 2.8 mm,
/// flexible 12.6 / 7.2 mm; classic MPC much worse.
#[test]
fn thesis_test3_spiral_contour_errors() {
    let rigid = run(spiral_path(), CableModel::Rigid, Formulation::Ei);
    let flexible = run(spiral_path(), CableModel::Flexible, Formulation::Ei);
    show("spiral rigid", &rigid);
    show("spiral flexible", &flexible);
    for r in [&rigid, &flexible] {
        assert_feasible("spiral", r);
        assert!(!r.metrics.planar_contour);
    }
    within(
        "rigid max",
        rigid.metrics.max_contour_error,
        8.2,
        4.0e-3,
        12.3e-3,
    );
    within(
        "rigid rms",
        rigid.metrics.rms_contour_error,
        2.8,
        1.4e-3,
        4.2e-3,
    );
    within(
        "flexible max",
        flexible.metrics.max_contour_error,
        12.6,
        6.3e-3,
        19.0e-3,
    );
    within(
        "flexible rms",
        flexible.metrics.rms_contour_error,
        7.2,
        3.6e-3,
        10.8e-3,
    );
    for model in [CableModel::Rigid, CableModel::Flexible] {
        let classic = run(spiral_path(), model, Formulation::Classic);
        assert_feasible("spiral classic", &classic);
        let ei = if model == CableModel::Rigid {
            &rigid
        } else {
            &flexible
        };
        assert!(ei.metrics.rms_contour_error < 0.5 * classic.metrics.rms_contour_error);
        assert!(ei.metrics.max_contour_error < classic.metrics.max_contour_error);
    }
}

/// Chapter 5: the reference model (DMD on `[p; p'; p'']`) cuts the contour error of the step and
/// of the triangle against EI (rigid cables).
#[test]
fn chapter5_erd_cuts_the_contour_error_of_step_and_triangle() {
    for path in [step_path(), triangle_path()] {
        let ei = run(path.clone(), CableModel::Rigid, Formulation::Ei);
        let erd = run(path, CableModel::Rigid, Formulation::Erd);
        assert_feasible("erd", &erd);
        assert!(erd.metrics.rms_contour_error < 0.7 * ei.metrics.rms_contour_error);
        assert!(erd.metrics.max_contour_error < ei.metrics.max_contour_error);
    }
}

/// Chapter 5 on the spiral (rigid cables, as Chapter 5 has them): with the deviation from the
/// reference's tensions held past `N_c` (`erd_hold: reference_deviation`, the default, ERRATA
/// item 22) MPC-ERD cuts MPC-EI's contour error in the maximum and the RMS (measured 3.40 /
/// 1.50 mm against 6.4 / 2.6 mm). The tensions held as Chapter 2 prints it (`tension`) do not
/// (9.8 / 4.2 mm): a constant-tension arc past `N_c = 3` cannot follow the turning spiral.
#[test]
fn chapter5_erd_cuts_the_contour_error_of_the_spiral() {
    let ei = run(spiral_path(), CableModel::Rigid, Formulation::Ei);
    let erd = run(spiral_path(), CableModel::Rigid, Formulation::Erd);
    show("spiral rigid erd (reference deviation)", &erd);
    assert_feasible("spiral erd", &erd);
    assert!(erd.metrics.max_contour_error < 0.8 * ei.metrics.max_contour_error);
    assert!(erd.metrics.rms_contour_error < 0.8 * ei.metrics.rms_contour_error);
    let mut s = scenario(spiral_path(), CableModel::Rigid, Formulation::Erd);
    s.mpc.erd_hold = ErdHold::Tension;
    let held = simulate(&s, &Cancel::never()).unwrap();
    show("spiral rigid erd (tension held)", &held);
    assert_feasible("spiral erd, tension held", &held);
    assert!(held.metrics.max_contour_error > ei.metrics.max_contour_error);
}

/// Chapter 5: with a motor envelope that binds on the spiral (peak 3 N m up to 20 rad/s, zero at
/// 60 rad/s), the time-varying bound is active and every commanded tension respects it.
#[test]
fn chapter5_motor_envelope_bound_is_active_and_respected() {
    let mut s = scenario(spiral_path(), CableModel::Rigid, Formulation::Ei);
    s.mpc.motor_envelope = Some(MotorEnvelope {
        peak_torque: 3.0,
        base_speed: 20.0,
        max_speed: 60.0,
    });
    let r = simulate(&s, &Cancel::never()).unwrap();
    show("spiral envelope", &r);
    assert_feasible("envelope", &r);
    assert!(
        r.metrics.envelope_active_time > 0.05,
        "envelope never binds"
    );
    let tight = (0..3).any(|i| r.tension_upper[i].iter().any(|&u| u < 199.0));
    assert!(tight);
    // Torque within the envelope where it binds: tau = J a + f_v w + r T <= tau_env(w).
}

#[test]
fn bad_geometry_and_infeasible_paths_are_errors() {
    let mut s = scenario(triangle_path(), CableModel::Rigid, Formulation::Ei);
    s.robot.anchors[2] = nalgebra::Vector3::new(0.0, 0.845, 0.0);
    assert!(matches!(
        simulate(&s, &Cancel::never()),
        Err(CsprError::Anchors { .. })
    ));
    // A step that leaves the frame (below the floor).
    let s = scenario(
        (
            Path3::Step {
                from: [0.0, 0.3, -0.8],
                to: [0.0, 0.3, -2.5],
            },
            timing(0.5, 0.0, 1.0),
        ),
        CableModel::Rigid,
        Formulation::Ei,
    );
    assert!(
        matches!(simulate(&s, &Cancel::never()), Err(CsprError::Workspace { time }) if (time - 0.5).abs() < 1e-9)
    );
    // Holding the end effector near the top edge needs more than 200 N.
    let s = scenario(
        (
            Path3::Step {
                from: [0.0, 0.3, -0.8],
                to: [0.0, 0.8, -0.02],
            },
            timing(0.5, 0.0, 1.0),
        ),
        CableModel::Rigid,
        Formulation::Ei,
    );
    assert!(
        matches!(
            simulate(&s, &Cancel::never()),
            Err(CsprError::Tension { .. })
        ),
        "{:?}",
        simulate(&s, &Cancel::never()).err()
    );
}

fn show(name: &str, r: &RunResult) {
    let m = &r.metrics;
    eprintln!(
        "{name}: max {:.2} mm rms {:.2} mm static {:.2} mm T [{:.1}, {:.1}] viol {:.1e} resid {:.1e} slack {:.3} s fails {} lower {:.2} s solve {:.0}/{:.0}/{:.0} us",
        m.max_contour_error * 1e3, m.rms_contour_error * 1e3, m.static_deflection * 1e3,
        m.min_tension, m.max_tension, m.worst_bound_violation, m.qp_bound_residual, m.slack_time,
        m.qp_failures, m.lower_bound_active_time, m.solve_time_us[0], m.solve_time_us[1], m.solve_time_us[2]
    );
}

fn env(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Exploration of the free parameters (not a check): `CSPR_EXPLORE=1 cargo test explore`.
#[test]
fn explore() {
    if std::env::var("CSPR_EXPLORE").is_err() {
        return;
    }
    let paths = std::env::var("CSPR_PATHS").unwrap_or("step,triangle,spiral".into());
    let models = std::env::var("CSPR_MODELS").unwrap_or("rigid,flexible".into());
    let forms = std::env::var("CSPR_FORMS").unwrap_or("ei,classic,erd".into());
    for (name, path) in [
        ("step", step_path()),
        ("triangle", triangle_path()),
        ("spiral", spiral_path()),
    ] {
        if !paths.contains(name) {
            continue;
        }
        for model in [CableModel::Rigid, CableModel::Flexible] {
            if !models.contains(model.name()) {
                continue;
            }
            for f in [Formulation::Ei, Formulation::Classic, Formulation::Erd] {
                if !forms.contains(f.name()) {
                    continue;
                }
                let mut robot = Robot::default();
                robot.cable_damping = env("CSPR_DAMP", robot.cable_damping);
                let mpc = MpcSettings {
                    formulation: f,
                    tension_rate: env("CSPR_RATE", 1000.0),
                    rate_weight: env("CSPR_RDU", 1e-3),
                    input_weight: env("CSPR_RU", 5e-6),
                    prediction_horizon: env("CSPR_NP", 120.0) as usize,
                    erd_window: env("CSPR_WIN", 0.0) as usize,
                    erd_rank_tolerance: env("CSPR_TOL", 1e-6),
                    classic_rate_bound: env("CSPR_CLASSIC_RATE", 0.0) > 0.5,
                    erd_hold: if env("CSPR_DEV", 1.0) > 0.5 {
                        ErdHold::ReferenceDeviation
                    } else {
                        ErdHold::Tension
                    },
                    ..MpcSettings::default()
                };
                let sensors = Sensors {
                    speed_filter_cutoff: env("CSPR_FC", 20.0),
                    encoder_counts: env("CSPR_COUNTS", 14400.0) as u32,
                    ..Sensors::default()
                };
                let scenario = Scenario {
                    robot,
                    model,
                    unilateral: true,
                    trajectory: Trajectory3::new(&path.0, path.1),
                    mpc,
                    sensors,
                    substeps: env("CSPR_SUB", 8.0) as usize,
                };
                let r = simulate(&scenario, &Cancel::never()).unwrap();
                show(&format!("{name} {} {}", model.name(), f.name()), &r);
            }
        }
    }
}
