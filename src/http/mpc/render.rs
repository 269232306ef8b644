//! CSV and SVG of the MPC responses.

use std::fmt::Write;

use super::wire::{MpcComplex, MpcDesignResponse, MpcFormulation, MpcRun, MpcSimulateResponse};
use crate::plot::{self, Chart, Circle, LegendAt, Series, Style};

fn run_name(r: &MpcRun) -> String {
    match (r.formulation, r.reference_model) {
        (MpcFormulation::Ei, _) => "ei".into(),
        (MpcFormulation::Preview, _) => "preview".into(),
        (MpcFormulation::Erd, Some(k)) => match k {
            super::wire::MpcReferenceModel::PositionVelocity => "erd_ps".into(),
            super::wire::MpcReferenceModel::PositionVelocityAcceleration => "erd_psa".into(),
        },
        (MpcFormulation::Erd, None) => "erd".into(),
    }
}

/// `t`, then per run: reference, output, measured output per output; input and move per input.
pub fn simulate_csv(r: &MpcSimulateResponse) -> String {
    let mut s = String::from("t");
    for run in &r.runs {
        let n = run_name(run);
        for i in 0..run.output.len() {
            let _ = write!(
                s,
                ",{n}_reference_{i},{n}_output_{i},{n}_measured_output_{i}"
            );
        }
        for i in 0..run.input.len() {
            let _ = write!(s, ",{n}_input_{i},{n}_move_{i}");
        }
    }
    s.push('\n');
    let len = r.runs.first().map_or(0, |x| x.t.len());
    for k in 0..len {
        let _ = write!(s, "{}", r.runs[0].t[k]);
        for run in &r.runs {
            for i in 0..run.output.len() {
                let _ = write!(
                    s,
                    ",{},{},{}",
                    run.reference[i][k], run.output[i][k], run.measured_output[i][k]
                );
            }
            for i in 0..run.input.len() {
                let _ = write!(s, ",{},{}", run.input[i][k], run.moves[i][k]);
            }
        }
        s.push('\n');
    }
    s
}

/// Units of the plant's output and input, for the axis labels.
fn units(plant: &super::wire::MpcPlant) -> (&'static str, &'static str, &'static str) {
    match plant {
        super::wire::MpcPlant::TwoLinkArm(_) => {
            ("tip position y (m)", "error y - r (mm)", "torque u (N m)")
        }
        _ => (
            "output y (plant units)",
            "error y - r (1e-3 plant units)",
            "input u (plant units)",
        ),
    }
}

/// Horizontal lines at the finite entries of bounds (`min` and `max` of every channel).
fn bound_lines(name: &str, min: &[Option<f64>], max: &[Option<f64>]) -> Option<Series> {
    let v: Vec<f64> = min
        .iter()
        .chain(max)
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    (!v.is_empty()).then(|| Series::hlines(name, v).color(7))
}

/// Output against reference, tracking error and input of every run, with the bounds.
pub fn simulate_svg(r: &MpcSimulateResponse) -> String {
    let (mut outputs, mut errors, mut inputs) = (Vec::new(), Vec::new(), Vec::new());
    if let Some(first) = r.runs.first() {
        for (i, y) in first.reference.iter().enumerate() {
            outputs.push(
                Series::new(
                    format!("reference r{i}"),
                    first.t.clone(),
                    y.clone(),
                    Style::Dashed,
                )
                .color(0),
            );
        }
    }
    for (k, run) in r.runs.iter().enumerate() {
        let n = run_name(run);
        for (i, (y, rf)) in run.output.iter().zip(&run.reference).enumerate() {
            outputs.push(
                Series::new(format!("{n} y{i}"), run.t.clone(), y.clone(), Style::Line)
                    .color(k + 1),
            );
            let e = y.iter().zip(rf).map(|(a, b)| 1e3 * (a - b)).collect();
            errors
                .push(Series::new(format!("{n} y{i}"), run.t.clone(), e, Style::Line).color(k + 1));
        }
        for (i, u) in run.input.iter().enumerate() {
            inputs.push(
                Series::new(format!("{n} u{i}"), run.t.clone(), u.clone(), Style::Line)
                    .color(k + 1),
            );
        }
    }
    let c = &r.settings.controller;
    if let Some(b) = &c.input_bounds {
        inputs.extend(bound_lines("input bounds", &b.min, &b.max));
    }
    if let Some(b) = &c.output_bounds {
        let target = if b.relative_to_reference == Some(true) {
            None
        } else {
            Some(&mut outputs)
        };
        if let Some(t) = target {
            t.extend(bound_lines("output bounds", &b.min, &b.max));
        }
    }
    let (yl, el, ul) = units(&r.settings.plant);
    let chart = |title: &str, y: &str, series| Chart {
        title: title.into(),
        x_label: "time (s)".into(),
        y_label: y.into(),
        series,
        ..Default::default()
    };
    plot::render(
        &[
            chart(
                "Output and reference (MPC closed loop on the true plant)",
                yl,
                outputs,
            ),
            chart("Tracking error, output - reference", el, errors),
            chart("Plant input (the controller's command)", ul, inputs),
        ],
        720.0,
        300.0,
    )
}

fn push_matrix(s: &mut String, name: &str, m: &[Vec<f64>]) {
    for (i, row) in m.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            let _ = writeln!(s, "{name},{i},{j},{v}");
        }
    }
}

fn push_vector(s: &mut String, name: &str, v: &[f64]) {
    for (i, x) in v.iter().enumerate() {
        let _ = writeln!(s, "{name},{i},0,{x}");
    }
}

fn push_optional(s: &mut String, name: &str, v: &[Option<f64>]) {
    for (i, x) in v.iter().enumerate() {
        match x {
            Some(x) => {
                let _ = writeln!(s, "{name},{i},0,{x}");
            }
            None => {
                let _ = writeln!(s, "{name},{i},0,");
            }
        }
    }
}

/// Every matrix and vector of the design as `name,row,col,value` (empty value: unbounded).
pub fn design_csv(r: &MpcDesignResponse) -> String {
    let mut s = String::from("name,row,col,value\n");
    let m = &r.model;
    for (name, x) in [
        ("a_d", &m.a_d),
        ("b_d", &m.b_d),
        ("c_d", &m.c_d),
        ("a_c", &m.a_c),
        ("b_c", &m.b_c),
        ("a", &r.augmented.a),
        ("b", &r.augmented.b),
        ("c", &r.augmented.c),
        ("state_gain", &r.gains.state_gain),
        ("reference_gain", &r.gains.reference_gain),
        ("hessian", &r.qp.hessian),
        ("gradient_state", &r.qp.gradient_state),
        ("gradient_reference", &r.qp.gradient_reference),
        ("constraints", &r.qp.constraints),
        ("shift_state", &r.qp.shift_state),
        ("shift_reference", &r.qp.shift_reference),
        ("shift_input", &r.qp.shift_input),
    ] {
        push_matrix(&mut s, name, x);
    }
    push_vector(&mut s, "gradient_constant", &r.qp.gradient_constant);
    push_optional(&mut s, "lower", &r.qp.lower);
    push_optional(&mut s, "upper", &r.qp.upper);
    if let Some(a) = &r.reference.a_r {
        push_matrix(&mut s, "a_r", a);
    }
    if let Some(c) = &r.reference.c_r {
        push_matrix(&mut s, "c_r", c);
    }
    if let Some(v) = &r.reference.singular_values {
        push_vector(&mut s, "singular_values", v);
    }
    for (name, poles) in [
        ("pole", &m.poles),
        ("zero", &m.zeros),
        ("closed_loop_pole", &r.closed_loop.poles),
    ] {
        for (i, p) in poles.iter().enumerate() {
            let _ = writeln!(s, "{name},{i},0,{}", p.re);
            let _ = writeln!(s, "{name},{i},1,{}", p.im);
        }
    }
    s
}

/// Closed-loop pole map (z-plane, unit circle) and the predicted-reference fan (Fig. 3).
pub fn design_svg(r: &MpcDesignResponse) -> String {
    let (inside, outside): (Vec<&MpcComplex>, Vec<&MpcComplex>) = r
        .closed_loop
        .poles
        .iter()
        .partition(|p| p.re.hypot(p.im) < 1.0);
    let poles = Series::new(
        "closed-loop poles",
        inside.iter().map(|p| p.re).collect(),
        inside.iter().map(|p| p.im).collect(),
        Style::Points,
    )
    .color(0);
    let unstable = Series::new(
        "UNSTABLE poles (|z| >= 1)",
        outside.iter().map(|p| p.re).collect(),
        outside.iter().map(|p| p.im).collect(),
        Style::Crosses,
    )
    .color(1);
    let mut fan = Vec::new();
    for (i, y) in r.fan.reference.iter().enumerate() {
        fan.push(Series::new(format!("r{i}"), r.fan.t.clone(), y.clone(), Style::Dashed).color(0));
    }
    let dt = r.settings.sample_time;
    for (k, (start, pred)) in r.fan.starts.iter().zip(&r.fan.predictions).enumerate() {
        for (i, y) in pred.iter().enumerate() {
            let t = (1..=y.len()).map(|k| start + k as f64 * dt).collect();
            // One legend entry per output: every prediction of it is drawn alike.
            let name = if k == 0 {
                format!("predicted r{i} over the horizon, from each start")
            } else {
                String::new()
            };
            fan.push(Series::new(name, t, y.clone(), Style::Line).color(i + 1));
        }
    }
    // The poles of a fast sample time crowd z = 1: a second panel zooms on them.
    let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for p in r
        .closed_loop
        .poles
        .iter()
        .filter(|p| p.re.is_finite() && p.im.is_finite())
    {
        x0 = x0.min(p.re);
        x1 = x1.max(p.re);
        y1 = y1.max(p.im.abs());
    }
    let span = (x1 - x0).max(2.0 * y1).max(1e-6);
    let zoom = Chart {
        title: "Closed-loop poles, zoomed on the poles".into(),
        x_label: "Re z (-)".into(),
        y_label: "Im z (-)".into(),
        series: vec![poles.clone(), unstable.clone()],
        circles: vec![Circle {
            center: [0.0, 0.0],
            radius: 1.0,
            label: "unit circle".into(),
        }],
        x_range: x0.is_finite().then_some((x0 - 0.2 * span, x1 + 0.2 * span)),
        y_range: x0.is_finite().then_some((-0.7 * span, 0.7 * span)),
        equal_aspect: true,
        legend: LegendAt::TopLeft,
        ..Default::default()
    };
    plot::render_grid(
        &[
            Chart {
                title: format!(
                    "Closed-loop poles, z-plane (sample time {} s)",
                    r.settings.sample_time
                ),
                x_label: "Re z (-)".into(),
                y_label: "Im z (-)".into(),
                series: vec![poles, unstable],
                circles: vec![Circle {
                    center: [0.0, 0.0],
                    radius: 1.0,
                    label: "unit circle (stability boundary)".into(),
                }],
                equal_aspect: true,
                legend: LegendAt::TopLeft,
                ..Default::default()
            },
            zoom,
            Chart {
                title: "Predicted reference over the horizon (Fig. 3)".into(),
                x_label: "time (s)".into(),
                y_label: units(&r.settings.plant)
                    .0
                    .replace("tip position y", "reference r")
                    .replace("output y", "reference r"),
                series: fan,
                ..Default::default()
            },
        ],
        2,
        480.0,
        400.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::http::mpc::wire::*;

    fn response() -> MpcSimulateResponse {
        let run = MpcRun {
            formulation: MpcFormulation::Erd,
            reference_model: Some(MpcReferenceModel::PositionVelocity),
            t: vec![0.0, 0.001],
            reference: vec![vec![0.0, 0.1]],
            output: vec![vec![0.0, 0.09]],
            measured_output: vec![vec![0.0, 0.091]],
            input: vec![vec![0.0, 0.2]],
            moves: vec![vec![0.0, 0.2]],
            active_constraints: vec![0, 1],
            metrics: MpcMetrics {
                max_tracking_error: 0.01,
                rms_tracking_error: 0.007,
                max_input: 0.2,
                max_move: 0.2,
                worst_bound_violation: 0.0,
                active_constraint_steps: 1,
                qp_failures: 0,
                max_kkt_residual: 0.0,
                solve_time_us: MpcSolveTime {
                    mean: 0.1,
                    p99: 0.2,
                    max: 0.3,
                },
            },
        };
        MpcSimulateResponse {
            runs: vec![run],
            settings: MpcSettingsEcho {
                plant: MpcPlant::TwoLinkArm(MpcArm::default()),
                sample_time: 0.001,
                controller: MpcController {
                    formulation: None,
                    reference_model: None,
                    rank: None,
                    prediction_horizon: 10,
                    control_horizon: None,
                    output_weight: None,
                    terminal_weight: None,
                    move_weight: None,
                    input_bounds: None,
                    move_bounds: None,
                    output_bounds: None,
                    qp_solver: None,
                },
                simulation: None,
                steps: 1,
            },
        }
    }

    #[test]
    fn csv_has_one_row_per_sample() {
        let csv = simulate_csv(&response());
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(
            lines[0],
            "t,erd_ps_reference_0,erd_ps_output_0,erd_ps_measured_output_0,erd_ps_input_0,erd_ps_move_0"
        );
        assert_eq!(lines[2], "0.001,0.1,0.09,0.091,0.2,0.2");
    }

    #[test]
    fn svg_is_svg() {
        let svg = simulate_svg(&response());
        assert!(svg.starts_with("<svg") && svg.contains("Tracking error"));
    }
}
