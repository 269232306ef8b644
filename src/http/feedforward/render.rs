//! CSV and SVG of the feedforward family's responses.

use super::wire::{FeedforwardResponse, RobustnessResponse, SeriesUnits};
use crate::http::csv::{CsvOptions, Quantity, Table};
use crate::plot::{self, Chart, Series, Style};

/// One row per sample (from `t = -pre_actuation` for the noncausal method): time, the forces and
/// the actuated coordinates (the command columns), the unactuated coordinates, then each output's
/// reference and simulation. Headers are the JSON fields with the series index and the unit
/// (`t_s`, `forces_0_n`, `actuated_0_m`, `unactuated_0_rad`, `outputs_reference_0_m`,
/// `outputs_simulated_0_m`); a linear plant's columns carry no unit (they are the client's).
pub(super) fn feedforward_csv(r: &FeedforwardResponse, options: &CsvOptions) -> String {
    let (force, actuated, unactuated, output) = match r.units {
        SeriesUnits::Linear => (
            Quantity::Dimensionless,
            Quantity::Dimensionless,
            Quantity::Dimensionless,
            Quantity::Dimensionless,
        ),
        SeriesUnits::Crane => (
            Quantity::Force,
            Quantity::Length,
            Quantity::Angle,
            Quantity::Length,
        ),
        SeriesUnits::Arm => (
            Quantity::Torque,
            Quantity::Angle,
            Quantity::Angle,
            Quantity::Length,
        ),
    };
    let mut t = Table::new(*options, "t", &r.t, Some(r.settings.output_step));
    for (i, f) in r.forces.iter().enumerate() {
        t.command(&format!("forces_{i}"), force, f);
    }
    for (i, q) in r.actuated.iter().enumerate() {
        t.command(&format!("actuated_{i}"), actuated, q);
    }
    for (i, q) in r.unactuated.iter().enumerate() {
        t.column(&format!("unactuated_{i}"), unactuated, q);
    }
    for (i, (a, b)) in r
        .outputs
        .reference
        .iter()
        .zip(&r.outputs.simulated)
        .enumerate()
    {
        t.column(&format!("outputs_reference_{i}"), output, a)
            .column(&format!("outputs_simulated_{i}"), output, b);
    }
    t.finish()
}

/// A dashed vertical line at `t = 0` spanning `series`' values: where the reference starts, after
/// the pre-actuation.
fn start_marker(series: &[Series]) -> Option<Series> {
    let (lo, hi) = series
        .iter()
        .flat_map(|s| s.y.iter().copied())
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    (lo <= hi).then(|| {
        Series::new(
            "reference starts (t = 0)",
            vec![0.0, 0.0],
            vec![lo, hi],
            Style::Dashed,
        )
    })
}

/// Outputs (desired and simulated), tracking error (x 1e-3) and forces; with pre-actuation, the
/// reference's start is marked by a vertical line at `t = 0` in every panel.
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
    let mut forces: Vec<Series> = r
        .forces
        .iter()
        .enumerate()
        .map(|(i, f)| Series::new(format!("u{i}"), r.t.clone(), f.clone(), Style::Line))
        .collect();
    let pre = r.settings.pre_actuation.unwrap_or(0.0) > 0.0;
    let (title, forces_title) = if pre {
        for panel in [&mut outputs, &mut errors, &mut forces] {
            if let Some(m) = start_marker(panel) {
                panel.push(m);
            }
        }
        (
            "Outputs (noncausal inversion, open loop; pre-actuation before t = 0)",
            "Feedforward forces (the input starts before the reference)",
        )
    } else {
        (
            "Outputs (stable-inversion feedforward, open loop)",
            "Feedforward forces",
        )
    };
    plot::render(
        &[
            Chart {
                title: title.into(),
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
                title: forces_title.into(),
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

/// One row per sample: time, then each output's reference and the band's bounds (`t_s`,
/// `reference_0`, `band_lower_0`, `band_upper_0`: the JSON fields with the series index).
pub(super) fn robustness_csv(r: &RobustnessResponse, options: &CsvOptions) -> String {
    let mut t = Table::new(*options, "t", &r.t, Some(r.settings.output_step));
    for (i, ((a, lo), hi)) in r
        .reference
        .iter()
        .zip(&r.band.lower)
        .zip(&r.band.upper)
        .enumerate()
    {
        t.column(&format!("reference_{i}"), Quantity::Dimensionless, a)
            .column(&format!("band_lower_{i}"), Quantity::Dimensionless, lo)
            .column(&format!("band_upper_{i}"), Quantity::Dimensionless, hi);
    }
    t.finish()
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
    use crate::contract::{Budget, Endpoint};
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
        let csv = feedforward_csv(&r, &CsvOptions::default());
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(
            lines[0],
            "t_s,forces_0,actuated_0,unactuated_0,outputs_reference_0,outputs_simulated_0"
        );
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
