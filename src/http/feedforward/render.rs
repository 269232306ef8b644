//! CSV and SVG of the feedforward family's responses.

use std::fmt::Write;

use super::wire::{FeedforwardResponse, RobustnessResponse};
use crate::http::common::ComplexWire;
use crate::plot::{self, Chart, LegendAt, Series, Style};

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

/// Outputs (desired and simulated), tracking error (mm), forces and the internal-dynamics poles.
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
    let forces = r
        .forces
        .iter()
        .enumerate()
        .map(|(i, f)| Series::new(format!("u{i}"), r.t.clone(), f.clone(), Style::Line))
        .collect();
    plot::render_grid(
        &[
            time_chart(
                &format!(
                    "Outputs: stable-inversion feedforward, open loop (alpha {:.4})",
                    r.settings.alpha
                ),
                "output y (m; a linear plant: its units)",
                outputs,
            ),
            time_chart(
                "Output tracking error, simulated - desired",
                "error (mm; a linear plant: 1e-3 units)",
                errors,
            ),
            time_chart("Feedforward inputs", "input u (N, N m)", forces),
            poles_chart(&r.internal_dynamics_poles),
        ],
        2,
        480.0,
        340.0,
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
