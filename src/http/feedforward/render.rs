//! CSV and SVG of the feedforward family's responses.

use std::fmt::Write;

use super::wire::{FeedforwardResponse, RobustnessResponse};
use crate::plot::{self, Chart, Series, Style};

/// One row per sample: time, forces, `q_A`, `q_U`, then each output's reference and simulation.
pub(super) fn feedforward_csv(r: &FeedforwardResponse) -> String {
    let mut s =
        String::with_capacity(r.t.len() * 24 * (1 + r.forces.len() * 3 + r.unactuated.len()));
    s.push('t');
    for i in 0..r.forces.len() {
        let _ = write!(s, ",force_{i}");
    }
    for i in 0..r.actuated.len() {
        let _ = write!(s, ",q_a_{i}");
    }
    for i in 0..r.unactuated.len() {
        let _ = write!(s, ",q_u_{i}");
    }
    for i in 0..r.outputs.reference.len() {
        let _ = write!(s, ",y_ref_{i},y_sim_{i}");
    }
    s.push('\n');
    for k in 0..r.t.len() {
        let _ = write!(s, "{}", r.t[k]);
        for series in r.forces.iter().chain(&r.actuated).chain(&r.unactuated) {
            let _ = write!(s, ",{}", series[k]);
        }
        for (a, b) in r.outputs.reference.iter().zip(&r.outputs.simulated) {
            let _ = write!(s, ",{},{}", a[k], b.get(k).copied().unwrap_or(f64::NAN));
        }
        s.push('\n');
    }
    s
}

/// Outputs (desired and simulated), tracking error (x 1e-3) and forces.
pub(super) fn feedforward_svg(r: &FeedforwardResponse) -> String {
    let mut outputs = Vec::new();
    let mut errors = Vec::new();
    for (i, (a, b)) in r
        .outputs
        .reference
        .iter()
        .zip(&r.outputs.simulated)
        .enumerate()
    {
        outputs.push(Series::new(
            format!("y{i} desired"),
            r.t.clone(),
            a.clone(),
            Style::Dashed,
        ));
        outputs.push(Series::new(
            format!("y{i} simulated"),
            r.t.clone(),
            b.clone(),
            Style::Line,
        ));
        let e: Vec<f64> = a.iter().zip(b).map(|(x, y)| 1e3 * (y - x)).collect();
        errors.push(Series::new(format!("y{i}"), r.t.clone(), e, Style::Line));
    }
    let forces = r
        .forces
        .iter()
        .enumerate()
        .map(|(i, f)| Series::new(format!("u{i}"), r.t.clone(), f.clone(), Style::Line))
        .collect();
    plot::render(
        &[
            Chart {
                title: "Outputs (stable-inversion feedforward, open loop)".into(),
                x_label: "t [s]".into(),
                y_label: "y".into(),
                series: outputs,
                circles: vec![],
                equal_aspect: false,
            },
            Chart {
                title: "Tracking error".into(),
                x_label: "t [s]".into(),
                y_label: "y - y_des [x 1e-3]".into(),
                series: errors,
                circles: vec![],
                equal_aspect: false,
            },
            Chart {
                title: "Feedforward forces".into(),
                x_label: "t [s]".into(),
                y_label: "u".into(),
                series: forces,
                circles: vec![],
                equal_aspect: false,
            },
        ],
        720.0,
        320.0,
    )
}

/// One row per sample: time, then each output's reference and the band's bounds.
pub(super) fn robustness_csv(r: &RobustnessResponse) -> String {
    let mut s = String::from("t");
    for i in 0..r.reference.len() {
        let _ = write!(s, ",y_ref_{i},y_lower_{i},y_upper_{i}");
    }
    s.push('\n');
    for k in 0..r.t.len() {
        let _ = write!(s, "{}", r.t[k]);
        for i in 0..r.reference.len() {
            let _ = write!(
                s,
                ",{},{},{}",
                r.reference[i][k], r.band.lower[i][k], r.band.upper[i][k]
            );
        }
        s.push('\n');
    }
    s
}

/// The band of the simulated outputs around the reference.
pub(super) fn robustness_svg(r: &RobustnessResponse) -> String {
    let mut series = Vec::new();
    for i in 0..r.reference.len() {
        series.push(Series::new(
            format!("y{i} desired"),
            r.t.clone(),
            r.reference[i].clone(),
            Style::Dashed,
        ));
        series.push(Series::new(
            format!("y{i} lowest"),
            r.t.clone(),
            r.band.lower[i].clone(),
            Style::Line,
        ));
        series.push(Series::new(
            format!("y{i} highest"),
            r.t.clone(),
            r.band.upper[i].clone(),
            Style::Line,
        ));
    }
    plot::render(
        &[Chart {
            title: format!(
                "Monte Carlo band, {} runs (mean RMS error {:.3e})",
                r.study.runs, r.study.mean_rms_error
            ),
            x_label: "t [s]".into(),
            y_label: "y".into(),
            series,
            circles: vec![],
            equal_aspect: false,
        }],
        720.0,
        400.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::{Budget, Endpoint};
    use crate::http::feedforward::{FeedforwardEndpoint, FeedforwardRequest};

    fn response() -> FeedforwardResponse {
        let body = serde_json::json!({
            "plant": {"kind": "linear", "mass": [[1.0, 0.0], [0.0, 1.0]],
                      "damping": [[0.1, 0.0], [0.0, 0.1]],
                      "stiffness": [[2.0, -1.0], [-1.0, 1.0]],
                      "input": [[1.0], [0.0]], "output": [[0.5, 0.5]]},
            "reference": {"kind": "moves", "start": [0.0],
                          "segments": [{"to": [0.01], "duration": 1.0}, {"dwell": 0.5}]},
            "step": 0.001, "output_step": 0.01
        });
        let req: FeedforwardRequest = serde_json::from_value(body).unwrap();
        FeedforwardEndpoint::compute(req, &Budget::unlimited()).unwrap()
    }

    #[test]
    fn csv_has_a_header_and_one_row_per_sample() {
        let r = response();
        let csv = feedforward_csv(&r);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "t,force_0,q_a_0,q_u_0,y_ref_0,y_sim_0");
        assert_eq!(lines.len(), r.t.len() + 1);
        let last: Vec<f64> = lines[lines.len() - 1]
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(last.len(), 6);
        assert_eq!(last[0], *r.t.last().unwrap());
        assert_eq!(last[1], *r.forces[0].last().unwrap());
    }

    #[test]
    fn svg_draws_three_charts() {
        let svg = feedforward_svg(&response());
        assert!(svg.starts_with("<svg"));
        for title in ["Outputs", "Tracking error", "Feedforward forces"] {
            assert!(svg.contains(title), "{title}");
        }
    }
}
