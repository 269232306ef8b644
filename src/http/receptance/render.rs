//! CSV and SVG of the receptance family's responses.

use super::wire::{ImpulseResponseWire, NyquistWire, RootWire};
use crate::contract::{CsvOptions, TableChoice};
use crate::http::common::ComplexWire;
use crate::http::csv::{Quantity, Table};
use crate::plot::{self, Chart, Circle, LegendAt, Series, Style};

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

/// Half-width of the Nyquist viewport at most: the curve near -1 is what matters, and parts of
/// it beyond are clipped at the frame (never dropped and joined by a chord).
const NYQUIST_VIEW: f64 = 4.0;

/// The Nyquist viewport: the samples' bounding box within `[-4, 4]^2`, grown to hold -1, the
/// origin and the Ms circle.
fn nyquist_view(n: &NyquistWire, ms: f64) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (-1.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (&re, &im) in n.re.iter().zip(&n.im) {
        if re.is_finite() && im.is_finite() {
            x0 = x0.min(re.max(-NYQUIST_VIEW));
            x1 = x1.max(re.min(NYQUIST_VIEW));
            let a = im.abs().min(NYQUIST_VIEW);
            y0 = y0.min(-a);
            y1 = y1.max(a);
        }
    }
    if ms.is_finite() && ms > 0.0 {
        let r = (1.0 / ms).min(NYQUIST_VIEW);
        (x0, x1) = (x0.min(-1.0 - r), x1.max(-1.0 + r));
        (y0, y1) = (y0.min(-r), y1.max(r));
    }
    let (px, py) = (0.05 * (x1 - x0), 0.05 * (y1 - y0));
    ((x0 - px, x1 + px), (y0 - py, y1 + py))
}

/// How far beyond the open-loop and assigned poles (in `|s|`) a root still counts as dominant.
const DOMINANT_RADIUS: f64 = 3.0;

/// The window of the dominant roots: those within `DOMINANT_RADIUS` times the largest `|s|` of
/// the open-loop and assigned poles (`anchors`), together with the anchors and the origin; the
/// roots outside it are the latent ones. `None` when nothing is finite.
fn dominant_view(anchors: &[(f64, f64)], roots: &[(f64, f64)]) -> Option<((f64, f64), (f64, f64))> {
    let finite = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let mut radius = anchors
        .iter()
        .filter(finite)
        .map(|p| p.0.hypot(p.1))
        .fold(0.0f64, f64::max);
    if radius == 0.0 {
        // No anchors: the slowest root sets the scale.
        radius = roots
            .iter()
            .filter(finite)
            .map(|p| p.0.hypot(p.1))
            .fold(f64::INFINITY, f64::min);
    }
    if !radius.is_finite() || radius == 0.0 {
        return None;
    }
    let (mut x0, mut x1, mut h) = (0.0f64, 0.0f64, 0.0f64);
    let inside = roots
        .iter()
        .filter(finite)
        .filter(|p| p.0.hypot(p.1) <= DOMINANT_RADIUS * radius);
    for p in anchors.iter().filter(finite).chain(inside) {
        x0 = x0.min(p.0);
        x1 = x1.max(p.0);
        h = h.max(p.1.abs());
    }
    let w = (x1 - x0).max(0.1 * h).max(1e-6);
    let h = h.max(0.1 * w);
    Some(((x0 - 0.15 * w, x1 + 0.15 * w), (-1.15 * h, 1.15 * h)))
}

/// SVG: the Nyquist plot with the Ms circle, the pole map (zoomed on the dominant roots, and
/// whole), and (analysis) the impulse response.
#[allow(clippy::too_many_arguments)]
pub(super) fn receptance_svg(
    title: &str,
    n: &NyquistWire,
    ms: f64,
    ms_label: &str,
    roots: &[RootWire],
    open_loop: &[ComplexWire],
    assigned: &[ComplexWire],
    impulse: Option<&ImpulseResponseWire>,
) -> String {
    let im_neg: Vec<f64> = n.im.iter().map(|v| -v).collect();
    let (xr, yr) = nyquist_view(n, ms);
    let mut charts = vec![Chart {
        title: title.into(),
        x_label: "Re L(jω) (-)".into(),
        y_label: "Im L(jω) (-)".into(),
        series: vec![
            Series::new("L(jω), ω > 0", n.re.clone(), n.im.clone(), Style::Line),
            Series::new("L(jω), ω < 0", n.re.clone(), im_neg, Style::Dashed),
            Series::new("critical point -1", vec![-1.0], vec![0.0], Style::Crosses).color(1),
        ],
        circles: if ms.is_finite() && ms > 0.0 {
            vec![Circle {
                center: [-1.0, 0.0],
                radius: 1.0 / ms,
                label: format!("{ms_label} circle, radius 1/Ms (Ms = {ms:.3})"),
            }]
        } else {
            vec![]
        },
        equal_aspect: true,
        x_range: Some(xr),
        y_range: Some(yr),
        legend: LegendAt::TopLeft,
        ..Default::default()
    }];
    let pairs = |v: &mut dyn Iterator<Item = (f64, f64)>| with_conjugates(&v.collect::<Vec<_>>());
    let (sx, sy) = pairs(&mut roots.iter().filter(|r| r.re < 0.0).map(|r| (r.re, r.im)));
    let (ux, uy) = pairs(&mut roots.iter().filter(|r| r.re >= 0.0).map(|r| (r.re, r.im)));
    let (ox, oy) = pairs(
        &mut open_loop
            .iter()
            .filter(|p| p.im >= 0.0)
            .map(|p| (p.re, p.im)),
    );
    let (ax, ay) = pairs(&mut assigned.iter().map(|p| (p.re, p.im)));
    let mut series = vec![
        Series::vlines("imaginary axis", vec![0.0]).color(7),
        Series::new("closed-loop roots (stable)", sx, sy, Style::Points).color(0),
        Series::new("open-loop poles", ox.clone(), oy.clone(), Style::Squares).color(2),
    ];
    if !ux.is_empty() {
        series.push(Series::new("UNSTABLE closed-loop roots", ux, uy, Style::Crosses).color(1));
    }
    if !ax.is_empty() {
        series.push(Series::new("assigned poles", ax.clone(), ay.clone(), Style::Rings).color(3));
    }
    let mut anchors: Vec<(f64, f64)> = ax.iter().copied().zip(ay.iter().copied()).collect();
    anchors.extend(ox.iter().copied().zip(oy.iter().copied()));
    let all: Vec<(f64, f64)> = roots.iter().map(|r| (r.re, r.im)).collect();
    let pole_map = |title: &str, view: Option<((f64, f64), (f64, f64))>| Chart {
        title: title.into(),
        x_label: "Re s (1/s)".into(),
        y_label: "Im s (rad/s)".into(),
        series: series.clone(),
        x_range: view.map(|v| v.0),
        y_range: view.map(|v| v.1),
        legend: LegendAt::TopLeft,
        ..Default::default()
    };
    let view = dominant_view(&anchors, &all);
    let hidden = roots
        .iter()
        .filter(|r| view.is_some_and(|((a, b), (_, h))| r.re < a || r.re > b || r.im.abs() > h))
        .count();
    charts.push(pole_map(
        &format!("Pole map, dominant roots ({hidden} latent outside)"),
        view,
    ));
    charts.push(pole_map("Pole map, every reported root", None));
    if let Some(ir) = impulse {
        charts.push(Chart {
            title: "Closed-loop impulse response".into(),
            x_label: "time (s)".into(),
            y_label: "displacement q (plant coordinates: m, rad)".into(),
            series: ir
                .displacement
                .iter()
                .enumerate()
                .map(|(i, q)| {
                    Series::new(format!("q{}", i + 1), ir.t.clone(), q.clone(), Style::Line)
                })
                .collect(),
            ..Default::default()
        });
    }
    plot::render_grid(&charts, 2, 480.0, 420.0)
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
    fn the_dominant_view_holds_the_slow_roots_and_leaves_out_the_latent_ones() {
        let anchors = [(-0.5, 40.0), (-0.5, -40.0)];
        let roots = [
            (-12.0, 10.0),
            (-4.0, 38.0),
            (-80.0, 180.0),
            (-130.0, 1400.0),
        ];
        let ((x0, x1), (y0, y1)) = dominant_view(&anchors, &roots).unwrap();
        let inside = |p: &(f64, f64)| p.0 >= x0 && p.0 <= x1 && p.1.abs() <= y1 && y0 == -y1;
        assert!(roots[..2].iter().all(inside) && anchors.iter().all(inside));
        assert!(!roots[2..].iter().any(inside));
        assert!(dominant_view(&[], &[]).is_none());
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
        let svg = receptance_svg("N", &curve(), 2.0, "Ms", &[], &[pole], &[pole], Some(&ir));
        assert!(svg.starts_with("<svg"));
        for text in ["Pole map", "impulse response", "assigned poles"] {
            assert!(svg.contains(text), "{text}");
        }
        let without = receptance_svg("N", &curve(), 2.0, "Ms", &[], &[pole], &[], None);
        assert!(!without.contains("impulse response") && !without.contains("assigned poles"));
    }
}
