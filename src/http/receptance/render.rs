//! CSV and SVG of the receptance family's responses.

use super::wire::{ImpulseResponseWire, NyquistWire, RootWire};
use crate::contract::{CsvOptions, TableChoice};
use crate::http::common::ComplexWire;
use crate::http::csv::{Quantity, Table};
use crate::plot::{self, Chart, Circle, Series, Style};

/// CSV of the Nyquist samples: `frequency_rad_s,re,im,distance` (distance = |1 + L|), the
/// names of the JSON's `nyquist` fields.
pub(super) fn nyquist_csv(n: &NyquistWire, options: &CsvOptions) -> String {
    let distance: Vec<f64> = (0..n.frequency.len())
        .map(|i| (n.re[i] + 1.0).hypot(n.im[i]))
        .collect();
    let mut t = Table::indexed(*options, "frequency_rad_s", &n.frequency);
    t.command("re", Quantity::Dimensionless, &n.re)
        .command("im", Quantity::Dimensionless, &n.im)
        .command("distance", Quantity::Dimensionless, &distance);
    t.finish()
}

/// CSV of the rightmost roots: `root,re_1_s,im_rad_s,residual,natural_frequency_rad_s,
/// natural_frequency_hz,damping_ratio`, one row per root (one per conjugate pair).
pub(super) fn roots_csv(roots: &[RootWire], options: &CsvOptions) -> String {
    let index: Vec<f64> = (0..roots.len()).map(|i| i as f64).collect();
    let col = |f: fn(&RootWire) -> f64| roots.iter().map(f).collect::<Vec<f64>>();
    let (re, im, res, wn, hz, z) = (
        col(|r| r.re),
        col(|r| r.im),
        col(|r| r.residual),
        col(|r| r.natural_frequency),
        col(|r| r.natural_frequency_hz),
        col(|r| r.damping_ratio),
    );
    let mut t = Table::indexed(*options, "root", &index);
    t.command("re", Quantity::Unit("1_s"), &re)
        .command("im", Quantity::AngularFrequency, &im)
        .command("residual", Quantity::Dimensionless, &res)
        .command("natural_frequency", Quantity::AngularFrequency, &wn)
        .command("natural_frequency", Quantity::Frequency, &hz)
        .command("damping_ratio", Quantity::Dimensionless, &z);
    t.finish()
}

/// CSV of the impulse response: `t_s,displacement_0,...,control`, the names of the JSON's
/// `impulse_response` fields (coordinates in the system's own units, m or rad).
pub(super) fn impulse_csv(ir: &ImpulseResponseWire, options: &CsvOptions) -> String {
    let names: Vec<String> = (0..ir.displacement.len())
        .map(|i| format!("displacement_{i}"))
        .collect();
    let mut t = Table::new(*options, "t", &ir.t, None);
    for (name, q) in names.iter().zip(&ir.displacement) {
        t.command(name, Quantity::Dimensionless, q);
    }
    t.command("control", Quantity::Dimensionless, &ir.control);
    t.finish()
}

/// The table `options.table` names: `nyquist` (default), `roots`, or (with an impulse
/// response) `impulse`; `None` for a table the response does not have.
pub(super) fn receptance_csv(
    nyquist: &NyquistWire,
    roots: &[RootWire],
    impulse: Option<&ImpulseResponseWire>,
    options: &CsvOptions,
) -> Option<String> {
    match options.table.unwrap_or(TableChoice::Nyquist) {
        TableChoice::Nyquist => Some(nyquist_csv(nyquist, options)),
        TableChoice::Roots => Some(roots_csv(roots, options)),
        TableChoice::Impulse => impulse.map(|ir| impulse_csv(ir, options)),
    }
}

fn with_conjugates(v: &[(f64, f64)]) -> (Vec<f64>, Vec<f64>) {
    let mut x = Vec::with_capacity(2 * v.len());
    let mut y = Vec::with_capacity(2 * v.len());
    for (re, im) in v {
        x.push(*re);
        y.push(*im);
        if *im != 0.0 {
            x.push(*re);
            y.push(-im);
        }
    }
    (x, y)
}

/// SVG: the Nyquist plot with the Ms circle, the pole map, and (analysis) the impulse response.
pub(super) fn receptance_svg(
    title: &str,
    n: &NyquistWire,
    ms: f64,
    roots: &[RootWire],
    open_loop: &[ComplexWire],
    assigned: &[ComplexWire],
    impulse: Option<&ImpulseResponseWire>,
) -> String {
    // The curve near -1 is what matters: clip the samples to a window around the unit circle.
    let keep: Vec<usize> = (0..n.re.len())
        .filter(|&i| n.re[i].abs() <= 4.0 && n.im[i].abs() <= 4.0)
        .collect();
    let re: Vec<f64> = keep.iter().map(|&i| n.re[i]).collect();
    let im: Vec<f64> = keep.iter().map(|&i| n.im[i]).collect();
    let im_neg: Vec<f64> = im.iter().map(|v| -v).collect();
    let mut charts = vec![Chart {
        title: title.into(),
        x_label: "Re L".into(),
        y_label: "Im L".into(),
        series: vec![
            Series::new("L(jw), w > 0", re.clone(), im, Style::Line),
            Series::new("L(jw), w < 0", re, im_neg, Style::Dashed),
            Series::new("-1", vec![-1.0], vec![0.0], Style::Points),
        ],
        circles: if ms.is_finite() && ms > 0.0 {
            vec![Circle {
                center: [-1.0, 0.0],
                radius: 1.0 / ms,
            }]
        } else {
            vec![]
        },
        equal_aspect: true,
    }];
    let (rx, ry) = with_conjugates(&roots.iter().map(|r| (r.re, r.im)).collect::<Vec<_>>());
    let (ox, oy) = with_conjugates(
        &open_loop
            .iter()
            .filter(|p| p.im >= 0.0)
            .map(|p| (p.re, p.im))
            .collect::<Vec<_>>(),
    );
    let mut series = vec![
        Series::new("closed-loop roots", rx, ry, Style::Points),
        Series::new("open-loop poles", ox, oy, Style::Points),
    ];
    if !assigned.is_empty() {
        let (ax, ay) = with_conjugates(&assigned.iter().map(|p| (p.re, p.im)).collect::<Vec<_>>());
        series.push(Series::new("assigned poles", ax, ay, Style::Points));
    }
    charts.push(Chart {
        title: "Pole map".into(),
        x_label: "Re s [1/s]".into(),
        y_label: "Im s [rad/s]".into(),
        series,
        circles: vec![],
        equal_aspect: false,
    });
    if let Some(ir) = impulse {
        charts.push(Chart {
            title: "Impulse response".into(),
            x_label: "t [s]".into(),
            y_label: "q".into(),
            series: ir
                .displacement
                .iter()
                .enumerate()
                .map(|(i, q)| {
                    Series::new(format!("q{}", i + 1), ir.t.clone(), q.clone(), Style::Line)
                })
                .collect(),
            circles: vec![],
            equal_aspect: false,
        });
    }
    plot::render(&charts, 720.0, 480.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve() -> NyquistWire {
        NyquistWire {
            frequency: vec![0.0, 1.0, 2.0],
            re: vec![-1.0, -0.5, 0.0],
            im: vec![0.0, 0.5, -3.0],
            encirclements: 0,
            open_loop_unstable_poles: 0,
            unstable_roots: 0,
            traced_to_frequency: 2.0,
        }
    }

    #[test]
    fn nyquist_csv_holds_the_distance_to_minus_one() {
        let csv = nyquist_csv(&curve(), &CsvOptions::default());
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "frequency_rad_s,re,im,distance");
        assert_eq!(lines.len(), 4);
        let d: Vec<f64> = lines[1..]
            .iter()
            .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
            .collect();
        assert_eq!(d[0], 0.0);
        assert!((d[1] - 0.5f64.sqrt()).abs() < 1e-15);
        assert!((d[2] - 10f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn conjugates_are_added_for_complex_values_only() {
        let (x, y) = with_conjugates(&[(-1.0, 2.0), (-3.0, 0.0)]);
        assert_eq!(x, [-1.0, -1.0, -3.0]);
        assert_eq!(y, [2.0, -2.0, 0.0]);
    }

    #[test]
    fn the_svg_has_the_nyquist_plot_the_pole_map_and_the_impulse_response() {
        let ir = ImpulseResponseWire {
            t: vec![0.0, 0.1],
            displacement: vec![vec![0.0, 1e-3]],
            control: vec![0.0, 0.0],
        };
        let pole = ComplexWire { re: -1.0, im: 7.0 };
        let svg = receptance_svg("N", &curve(), 2.0, &[], &[pole], &[pole], Some(&ir));
        assert!(svg.starts_with("<svg"));
        for text in ["Pole map", "Impulse response", "assigned poles"] {
            assert!(svg.contains(text), "{text}");
        }
        let without = receptance_svg("N", &curve(), 2.0, &[], &[pole], &[], None);
        assert!(!without.contains("Impulse response") && !without.contains("assigned poles"));
    }
}
