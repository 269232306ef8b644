//! CSV and SVG of the receptance family's responses.

use std::fmt::Write;

use super::wire::{AnalyzeResponse, ComplexNumber, ImpulseResponseWire, NyquistWire, RootWire};
use crate::plot::{self, Chart, Circle, Series, Style};

/// CSV of the Nyquist samples: `frequency,re,im,distance` (distance = |1 + L|).
pub(super) fn nyquist_csv(n: &NyquistWire) -> String {
    let mut s = String::with_capacity(64 * n.frequency.len());
    s.push_str("frequency,re,im,distance\n");
    for i in 0..n.frequency.len() {
        let d = ((n.re[i] + 1.0).powi(2) + n.im[i].powi(2)).sqrt();
        let _ = writeln!(s, "{},{},{},{}", n.frequency[i], n.re[i], n.im[i], d);
    }
    s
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
    open_loop: &[ComplexNumber],
    assigned: &[ComplexNumber],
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

/// Two tables separated by a blank line: the Nyquist samples, then the impulse response.
pub(super) fn analysis_csv(r: &AnalyzeResponse) -> String {
    let mut s = nyquist_csv(&r.nyquist);
    s.push('\n');
    s.push('t');
    for i in 0..r.impulse_response.displacement.len() {
        let _ = write!(s, ",q{}", i + 1);
    }
    s.push_str(",u\n");
    for (k, t) in r.impulse_response.t.iter().enumerate() {
        let _ = write!(s, "{t}");
        for q in &r.impulse_response.displacement {
            let _ = write!(s, ",{}", q[k]);
        }
        let _ = writeln!(s, ",{}", r.impulse_response.control[k]);
    }
    s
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
        let csv = nyquist_csv(&curve());
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "frequency,re,im,distance");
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
        let pole = ComplexNumber { re: -1.0, im: 7.0 };
        let svg = receptance_svg("N", &curve(), 2.0, &[], &[pole], &[pole], Some(&ir));
        assert!(svg.starts_with("<svg"));
        for text in ["Pole map", "Impulse response", "assigned poles"] {
            assert!(svg.contains(text), "{text}");
        }
        let without = receptance_svg("N", &curve(), 2.0, &[], &[pole], &[], None);
        assert!(!without.contains("Impulse response") && !without.contains("assigned poles"));
    }
}
