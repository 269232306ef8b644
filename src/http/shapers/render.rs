//! `POST /v1/shapers` as CSV (the sensitivity curve) and SVG (the curve and the impulses).

use super::wire::ShapersResponse;
use crate::contract::CsvOptions;
use crate::http::csv::{Quantity, Table};
use crate::plot::{self, Chart, Series, Style};
use crate::shaping::ShaperKind;

/// The sensitivity curve, one row per frequency: `ratio,frequency_hz,vibration_percent`, the
/// names of the JSON's `sensitivity` fields.
pub(crate) fn shapers_csv(r: &ShapersResponse, options: &CsvOptions) -> String {
    let s = &r.sensitivity;
    let mut t = Table::indexed(*options, "ratio", &s.ratio);
    t.command("frequency", Quantity::Frequency, &s.frequency)
        .command(
            "vibration_percent",
            Quantity::Dimensionless,
            &s.vibration_percent,
        );
    t.finish()
}

/// Vibration tolerance drawn when the shaper has none of its own: the common 5 % criterion (the
/// level at which the kinds are compared, see the module `shapers::wire`).
const DEFAULT_TOLERANCE_PERCENT: f64 = 5.0;

/// The sensitivity curve with the tolerance line and the design modes, and the impulses.
pub(crate) fn shapers_svg(r: &ShapersResponse) -> String {
    let s = &r.sensitivity;
    let name = ShaperKind::from(r.kind).name().to_uppercase();
    let tolerance = match r.tolerance {
        Some(t) => Series::hlines(format!("tolerance {} %", 100.0 * t), vec![100.0 * t]),
        None => Series::hlines(
            format!("{DEFAULT_TOLERANCE_PERCENT} % reference level"),
            vec![DEFAULT_TOLERANCE_PERCENT],
        ),
    };
    let first = r.modes.first().map_or(f64::NAN, |m| m.frequency);
    let modes: Vec<f64> = r.modes.iter().map(|m| m.frequency / first).collect();
    plot::render(
        &[
            Chart {
                title: format!(
                    "{name} shaper: residual vibration against frequency (plant damping {})",
                    s.damping_ratio
                ),
                x_label: "frequency / design frequency (-)".into(),
                y_label: "residual vibration (% of unshaped)".into(),
                series: vec![
                    Series::new(
                        name.clone(),
                        s.ratio.clone(),
                        s.vibration_percent.clone(),
                        Style::Line,
                    ),
                    tolerance.color(1),
                    Series::vlines("design modes", modes).color(2),
                ],
                ..Default::default()
            },
            Chart {
                title: format!(
                    "{name} shaper: {} impulses over {:.4} s",
                    r.impulses.len(),
                    r.duration
                ),
                x_label: "time (s)".into(),
                y_label: "impulse amplitude (-)".into(),
                series: vec![Series::new(
                    "impulses",
                    r.impulses.iter().map(|i| i.time).collect(),
                    r.impulses.iter().map(|i| i.amplitude).collect(),
                    Style::Stems,
                )],
                ..Default::default()
            },
        ],
        720.0,
        380.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::http::shapers::wire::{
        SensitivityCurveWire, ShaperImpulse, ShaperKindWire, ShapersResponse,
    };

    fn response() -> ShapersResponse {
        ShapersResponse {
            kind: ShaperKindWire::Zv,
            tolerance: None,
            modes: vec![],
            impulses: vec![
                ShaperImpulse {
                    time: 0.0,
                    amplitude: 0.5,
                },
                ShaperImpulse {
                    time: 1.0,
                    amplitude: 0.5,
                },
            ],
            duration: 1.0,
            sensitivity: SensitivityCurveWire {
                damping_ratio: 0.0,
                ratio: vec![0.5, 1.0],
                frequency: vec![0.25, 0.5],
                vibration_percent: vec![70.0, 0.0],
            },
        }
    }

    #[test]
    fn csv_has_a_header_and_one_row_per_point() {
        let csv = shapers_csv(&response(), &CsvOptions::default());
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "ratio,frequency_hz,vibration_percent");
        assert_eq!(&lines[1..], ["0.5,0.25,70", "1,0.5,0"]);
    }

    #[test]
    fn svg_names_the_shaper() {
        let svg = shapers_svg(&response());
        assert!(svg.starts_with("<svg") && svg.contains("ZV shaper"));
    }
}
