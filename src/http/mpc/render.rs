//! CSV and SVG of the MPC responses.

use std::fmt::Write;

use super::wire::{MpcDesignResponse, MpcFormulation, MpcRun, MpcSimulateResponse};
use crate::plot::{self, Chart, Circle, Series, Style};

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

/// Output against reference, tracking error and input of every run.
pub fn simulate_svg(r: &MpcSimulateResponse) -> String {
    let (mut outputs, mut errors, mut inputs) = (Vec::new(), Vec::new(), Vec::new());
    if let Some(first) = r.runs.first() {
        for (i, y) in first.reference.iter().enumerate() {
            outputs.push(Series::new(
                format!("r{i}"),
                first.t.clone(),
                y.clone(),
                Style::Dashed,
            ));
        }
    }
    for run in &r.runs {
        let n = run_name(run);
        for (i, (y, rf)) in run.output.iter().zip(&run.reference).enumerate() {
            outputs.push(Series::new(
                format!("{n} y{i}"),
                run.t.clone(),
                y.clone(),
                Style::Line,
            ));
            let e = y.iter().zip(rf).map(|(a, b)| 1e3 * (a - b)).collect();
            errors.push(Series::new(
                format!("{n} y{i}"),
                run.t.clone(),
                e,
                Style::Line,
            ));
        }
        for (i, u) in run.input.iter().enumerate() {
            inputs.push(Series::new(
                format!("{n} u{i}"),
                run.t.clone(),
                u.clone(),
                Style::Line,
            ));
        }
    }
    let chart = |title: &str, y: &str, series| Chart {
        title: title.into(),
        x_label: "t (s)".into(),
        y_label: y.into(),
        series,
        circles: vec![],
        equal_aspect: false,
    };
    plot::render(
        &[
            chart(
                "Output and reference (MPC closed loop, true plant)",
                "y",
                outputs,
            ),
            chart("Tracking error", "y - r (x 1e-3)", errors),
            chart("Input", "u", inputs),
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
    let poles = Series::new(
        "closed-loop poles",
        r.closed_loop.poles.iter().map(|p| p.re).collect(),
        r.closed_loop.poles.iter().map(|p| p.im).collect(),
        Style::Points,
    );
    let mut fan = Vec::new();
    for (i, y) in r.fan.reference.iter().enumerate() {
        fan.push(Series::new(
            format!("r{i}"),
            r.fan.t.clone(),
            y.clone(),
            Style::Dashed,
        ));
    }
    let dt = r.settings.sample_time;
    for (start, pred) in r.fan.starts.iter().zip(&r.fan.predictions) {
        for (i, y) in pred.iter().enumerate() {
            let t = (1..=y.len()).map(|k| start + k as f64 * dt).collect();
            fan.push(Series::new(
                format!("prediction y{i} at {start:.2} s"),
                t,
                y.clone(),
                Style::Line,
            ));
        }
    }
    plot::render(
        &[
            Chart {
                title: "Closed-loop poles (z-plane)".into(),
                x_label: "Re z".into(),
                y_label: "Im z".into(),
                series: vec![poles],
                circles: vec![Circle {
                    center: [0.0, 0.0],
                    radius: 1.0,
                }],
                equal_aspect: true,
            },
            Chart {
                title: "Predicted reference over the horizon (Fig. 3)".into(),
                x_label: "t (s)".into(),
                y_label: "r".into(),
                series: fan,
                circles: vec![],
                equal_aspect: false,
            },
        ],
        720.0,
        360.0,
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
                plant: MpcPlant::from(MpcArm::default()),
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
