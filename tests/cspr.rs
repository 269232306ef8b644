//! Cable-suspended parallel robot (thesis Chapters 4 and 5): the golden cases of Section 4.4 and
//! the Chapter 5 claims, simulated in closed loop.

use tiptrack::cancel::Cancel;
use tiptrack::cspr::{
    simulate, CableModel, Formulation, MpcSettings, Path3, Robot, RunResult, Scenario, Sensors,
    Trajectory3,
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

/// Test 3: an Archimedean spiral, 4 turns from 1.57 rad, rising from z = -1.5 to -0.5 m in 12 s.
pub fn spiral_path() -> (Path3, Timing) {
    (
        Path3::Spiral {
            center: [0.0, 0.3],
            radius_start: 0.05,
            radius_end: 0.4,
            start_angle: 1.57,
            turns: 4.0,
            z_start: -1.5,
            z_end: -0.5,
            clockwise: false,
        },
        timing(1.0, 12.0, 1.0),
    )
}

pub fn run(path: (Path3, Timing), model: CableModel, formulation: Formulation) -> RunResult {
    let scenario = Scenario {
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
    };
    simulate(&scenario, &Cancel::never()).unwrap()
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
                    erd_window: env("CSPR_WIN", 120.0) as usize,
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
