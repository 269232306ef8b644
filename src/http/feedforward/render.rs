//! CSV and SVG of the feedforward family's responses.

use super::wire::{FeedforwardResponse, RobustnessResponse, SeriesUnits};
use crate::contract::CsvOptions;
use crate::http::common::ComplexWire;
use crate::http::csv::{Quantity, Table};
use crate::plot::{self, Chart, LegendAt, Series, Style};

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

fn time_chart(title: &str, y_label: &str, series: Vec<Series>) -> Chart {
    Chart {
        title: title.into(),
        x_label: "time (s)".into(),
        y_label: y_label.into(),
        series,
        ..Default::default()
    }
}

/// The internal-dynamics poles in the s-plane, the right half-plane ones marked.
fn poles_chart(poles: &[ComplexWire]) -> Chart {
    let (stable, unstable): (Vec<&ComplexWire>, Vec<&ComplexWire>) =
        poles.iter().partition(|p| p.re < 0.0);
    let xy = |v: &[&ComplexWire]| {
        (
            v.iter().map(|p| p.re).collect::<Vec<_>>(),
            v.iter().map(|p| p.im).collect::<Vec<_>>(),
        )
    };
    let ((sx, sy), (ux, uy)) = (xy(&stable), xy(&unstable));
    Chart {
        title: format!(
            "Internal-dynamics poles ({} in the right half-plane)",
            unstable.len()
        ),
        x_label: "Re s (1/s)".into(),
        y_label: "Im s (rad/s)".into(),
        series: vec![
            Series::vlines("imaginary axis", vec![0.0]).color(7),
            Series::new("stable", sx, sy, Style::Points).color(0),
            Series::new("unstable", ux, uy, Style::Crosses).color(1),
        ],
        legend: LegendAt::TopLeft,
        ..Default::default()
    }
}

/// Outputs (desired and simulated), tracking error (mm), forces and the internal-dynamics poles;
/// with pre-actuation, the reference's start is marked by a vertical line at `t = 0`.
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
        outputs.push(
            Series::new(
                format!("y{i} desired"),
                r.t.clone(),
                a.clone(),
                Style::Dashed,
            )
            .color(i),
        );
        outputs.push(
            Series::new(
                format!("y{i} simulated"),
                r.t.clone(),
                b.clone(),
                Style::Line,
            )
            .color(i),
        );
        let e: Vec<f64> = a.iter().zip(b).map(|(x, y)| 1e3 * (y - x)).collect();
        errors.push(Series::new(format!("y{i}"), r.t.clone(), e, Style::Line).color(i));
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
            panel.push(Series::vlines("reference starts (t = 0)", vec![0.0]).color(7));
        }
        (
            "Outputs: noncausal inversion, open loop (pre-actuation before t = 0)".to_string(),
            "Feedforward inputs (the input starts before the reference)",
        )
    } else {
        (
            format!(
                "Outputs: stable-inversion feedforward, open loop (alpha {:.4})",
                r.settings.alpha
            ),
            "Feedforward inputs",
        )
    };
    plot::render_grid(
        &[
            time_chart(&title, "output y (m; a linear plant: its units)", outputs),
            time_chart(
                "Output tracking error, simulated - desired",
                "error (mm; a linear plant: 1e-3 units)",
                errors,
            ),
            time_chart(forces_title, "input u (N, N m)", forces),
            poles_chart(&r.internal_dynamics_poles),
        ],
        2,
        480.0,
        340.0,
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

/// Bins of a histogram of `v`: centres and counts (`bins` equal bins over the range).
fn histogram(v: &[f64], bins: usize) -> (Vec<f64>, Vec<f64>) {
    let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    let (lo, hi) = finite
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if finite.is_empty() || bins == 0 {
        return (vec![], vec![]);
    }
    let w = if hi > lo {
        (hi - lo) / bins as f64
    } else {
        lo.abs().max(1e-12) * 1e-3
    };
    let mut counts = vec![0.0; bins];
    for x in finite {
        let k = (((x - lo) / w) as usize).min(bins - 1);
        counts[k] += 1.0;
    }
    let centres = (0..bins).map(|k| lo + (k as f64 + 0.5) * w).collect();
    (centres, counts)
}

/// The band of the simulated outputs around the reference, and the histogram of the runs' RMS
/// errors with the study's percentiles and the nominal plant's error.
pub(super) fn robustness_svg(r: &RobustnessResponse) -> String {
    let mut series = Vec::new();
    for i in 0..r.reference.len() {
        series.push(
            Series::band(
                format!("y{i} band of the runs (lowest to highest)"),
                &r.t,
                &r.band.lower[i],
                &r.band.upper[i],
            )
            .color(i),
        );
        series.push(
            Series::new(
                format!("y{i} desired"),
                r.t.clone(),
                r.reference[i].clone(),
                Style::Dashed,
            )
            .color(i),
        );
    }
    let bins = ((r.study.rms_errors.len() as f64).sqrt().round() as usize).clamp(5, 40);
    let (centres, counts) = histogram(&r.study.rms_errors, bins);
    let mut hist = vec![
        Series::new("runs", centres, counts, Style::Bars).color(0),
        Series::vlines("nominal plant", vec![r.study.nominal_rms_error]).color(2),
    ];
    for (k, p) in r.study.percentiles.iter().enumerate() {
        hist.push(Series::vlines(format!("p{}", p.percent), vec![p.value]).color(3 + k));
    }
    plot::render(
        &[
            Chart {
                title: format!("Monte Carlo band of the outputs, {} runs", r.study.runs),
                x_label: "time (s)".into(),
                y_label: "output y (m; a linear plant: its units)".into(),
                series,
                ..Default::default()
            },
            Chart {
                title: format!(
                    "RMS tracking error of the runs (mean {:.3e}, max {:.3e})",
                    r.study.mean_rms_error, r.study.max_rms_error
                ),
                x_label: "RMS tracking error (output units: m)".into(),
                y_label: "runs (count)".into(),
                series: hist,
                ..Default::default()
            },
        ],
        720.0,
        380.0,
    )
}

/// Bars of a merged study's log-spaced histogram over its occupied bins, regrouped to at most
/// `MERGE_BARS`: centres in log10 of the RMS error, and counts.
const MERGE_BARS: usize = 60;

/// The merged study's histogram of RMS errors (log-spaced bins) with its percentiles.
pub(crate) fn merge_svg(r: &crate::http::studies::MergeResponse) -> String {
    let h = &r.statistics.histogram;
    let n = h.counts.len();
    let first = h.counts.iter().position(|&c| c > 0);
    let last = h.counts.iter().rposition(|&c| c > 0);
    let (lo, hi) = (h.low.log10(), h.high.log10());
    let mut centres = Vec::new();
    let mut counts = Vec::new();
    if let (Some(a), Some(b)) = (first, last) {
        let group = (b + 1 - a).div_ceil(MERGE_BARS).max(1);
        let width = (hi - lo) / n.max(1) as f64;
        for start in (a..=b).step_by(group) {
            let end = (start + group).min(b + 1);
            centres.push(lo + width * (start + end) as f64 / 2.0);
            counts.push(h.counts[start..end].iter().sum::<u64>() as f64);
        }
    }
    let mut series = vec![Series::new("runs", centres, counts, Style::Bars).color(0)];
    for (k, p) in r.percentiles.iter().enumerate() {
        if let Some(v) = p.value.filter(|v| *v > 0.0) {
            series.push(Series::vlines(format!("p{}", p.percent), vec![v.log10()]).color(3 + k));
        }
    }
    plot::render(
        &[Chart {
            title: format!(
                "Merged study: RMS tracking errors of {} runs ({} of {} shards{})",
                r.statistics.runs,
                r.statistics.shards.len(),
                r.statistics.shard_count,
                if r.complete { "" } else { ", incomplete" }
            ),
            x_label: "RMS tracking error, log10 (log10 of output units: m)".into(),
            y_label: "runs (count)".into(),
            series,
            ..Default::default()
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
    fn histogram_counts_every_finite_value_once() {
        let (c, n) = histogram(&[0.0, 1.0, 1.0, 2.0, f64::NAN], 2);
        assert_eq!(c, [0.5, 1.5]);
        assert_eq!(n, [1.0, 3.0]);
    }

    #[test]
    fn svg_draws_four_charts() {
        let svg = feedforward_svg(&response());
        assert!(svg.starts_with("<svg"));
        for title in [
            "Outputs",
            "tracking error",
            "Feedforward inputs",
            "Internal-dynamics poles",
        ] {
            assert!(svg.contains(title), "{title}");
        }
    }
}
