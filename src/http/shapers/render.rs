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

/// The sensitivity curve and the impulses.
pub(crate) fn shapers_svg(r: &ShapersResponse) -> String {
    let s = &r.sensitivity;
    let name = ShaperKind::from(r.kind).name().to_uppercase();
    plot::render(
        &[
            Chart {
                title: format!(
                    "{name} shaper: residual vibration (plant damping {})",
                    s.damping_ratio
                ),
                x_label: "frequency / design frequency".into(),
                y_label: "residual vibration [%]".into(),
                series: vec![Series::new(
                    name.clone(),
                    s.ratio.clone(),
                    s.vibration_percent.clone(),
                    Style::Line,
                )],
                circles: vec![],
                equal_aspect: false,
            },
            Chart {
                title: "Impulses".into(),
                x_label: "t [s]".into(),
                y_label: "amplitude".into(),
                series: vec![Series::new(
                    "impulses",
                    r.impulses.iter().map(|i| i.time).collect(),
                    r.impulses.iter().map(|i| i.amplitude).collect(),
                    Style::Points,
                )],
                circles: vec![],
                equal_aspect: false,
            },
        ],
        720.0,
        400.0,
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
