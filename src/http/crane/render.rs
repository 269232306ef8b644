//! The crane family's responses: one builder of the series and metrics every crane response
//! shares (a plan and a shaped command alike), one CSV writer of them, and the SVG charts.

use super::wire::{
    CompareResponse, ForceSeries, MetricsWire, PlatformSeries, SwingSeries, XySeries,
};
use crate::contract::{CsvOptions, Verdict};
use crate::crane_sim::{CraneMetrics, SwingSimulation};
use crate::http::csv::{Quantity, Table};
use crate::numeric::ContourIndex;
use crate::planning::{CranePlan, Grid, Limits, Peaks, Verified};
use crate::plot::{self, Chart, LegendAt, Series, Style};

/// The assumed controller reconstruction, stated in every response.
pub(crate) const RECONSTRUCTION: &str =
    "clamped cubic spline through the platform positions at output_step (zero end velocity); the load simulated by RK4 of Eq. 144";

/// The series and metrics of a crane response, at `output_step`.
pub(crate) struct CraneSeries {
    pub t: Vec<f64>,
    pub platform: PlatformSeries,
    pub load_reference: XySeries,
    pub load_simulated: XySeries,
    pub swing: SwingSeries,
    pub forces: Option<ForceSeries>,
    pub metrics: MetricsWire,
    pub metrics_at_step: MetricsWire,
}

/// Every `ratio`-th sample.
fn decimate<T: Copy, U>(v: &[T], ratio: usize, f: impl Fn(T) -> U) -> Vec<U> {
    v.iter().step_by(ratio).map(|&x| f(x)).collect()
}

/// The simulated load at the output samples.
fn simulated_at_output(sim: &SwingSimulation, grid: &Grid) -> XySeries {
    let stride = grid.ratio * grid.substeps;
    XySeries {
        x: decimate(&sim.load[0], stride, |v| v),
        y: decimate(&sim.load[1], stride, |v| v),
    }
}

/// Metrics on the wire, with the peaks of the motion executed from every `ratio`-th point of
/// `plan` (the motion the verification simulated) and the limit check on them.
pub(crate) fn metrics_wire(
    m: &CraneMetrics,
    plan: &CranePlan,
    ratio: usize,
    limits: &Limits,
) -> MetricsWire {
    let peaks = Peaks::executed(plan, ratio);
    let violations = limits.violations(&peaks);
    MetricsWire {
        max_tracking_error: m.max_tracking_error,
        rms_tracking_error: m.rms_tracking_error,
        max_tracking_error_xy: m.max_tracking_error_xy,
        rms_tracking_error_xy: m.rms_tracking_error_xy,
        max_contour_error: m.max_contour_error,
        rms_contour_error: m.rms_contour_error,
        residual_swing: m.residual_swing,
        residual_swing_angle: m.residual_swing_angle,
        peak_platform_speed: peaks.speed,
        peak_platform_acceleration: peaks.acceleration,
        peak_platform_jerk: peaks.jerk,
        peak_platform_velocity_xy: peaks.velocity_xy,
        peak_platform_acceleration_xy: peaks.acceleration_xy,
        peak_platform_jerk_xy: peaks.jerk_xy,
        peak_force: plan.peak_force,
        within_limits: violations.is_empty(),
        limit_violations: violations.iter().map(|v| v.message.clone()).collect(),
        violated_limits: violations.iter().map(|v| v.limit.to_string()).collect(),
        limits: super::wire::LimitsWire {
            platform_speed: limits.platform_speed,
            platform_acceleration: limits.platform_acceleration,
            platform_jerk: limits.platform_jerk,
            max_velocity: limits.max_velocity,
            max_acceleration: limits.max_acceleration,
            max_jerk: limits.max_jerk,
        },
    }
}

/// The shared part of a crane response: `plan` decimated to the output step, with its verification.
pub(crate) fn crane_series(
    plan: &CranePlan,
    v: &Verified,
    grid: &Grid,
    limits: &Limits,
) -> CraneSeries {
    let r = grid.ratio;
    let n = grid.output_samples();
    CraneSeries {
        t: (0..n).map(|k| k as f64 * grid.output_step).collect(),
        platform: PlatformSeries {
            x: decimate(&plan.platform[0], r, |k| k.p),
            y: decimate(&plan.platform[1], r, |k| k.p),
            vx: decimate(&plan.platform[0], r, |k| k.v),
            vy: decimate(&plan.platform[1], r, |k| k.v),
            ax: decimate(&plan.platform[0], r, |k| k.a),
            ay: decimate(&plan.platform[1], r, |k| k.a),
        },
        load_reference: XySeries {
            x: decimate(&plan.load_reference[0], r, |v| v),
            y: decimate(&plan.load_reference[1], r, |v| v),
        },
        load_simulated: simulated_at_output(&v.simulated, grid),
        swing: SwingSeries {
            theta_x: decimate(&plan.swing[0], r, |v| v),
            theta_y: decimate(&plan.swing[1], r, |v| v),
        },
        forces: plan.forces.as_ref().map(|f| ForceSeries {
            x: decimate(&f[0], r, |v| v),
            y: decimate(&f[1], r, |v| v),
        }),
        metrics: metrics_wire(&v.metrics, plan, grid.ratio, limits),
        metrics_at_step: metrics_wire(&v.metrics_at_step, plan, 1, limits),
    }
}

/// The columns of a crane response's CSV, borrowed from a plan or a shaped response.
#[derive(Clone, Copy)]
pub(crate) struct CsvColumns<'a> {
    pub t: &'a [f64],
    pub platform: &'a PlatformSeries,
    pub load_reference: &'a XySeries,
    pub load_simulated: &'a XySeries,
    pub swing: &'a SwingSeries,
    pub forces: Option<&'a ForceSeries>,
    /// Sampling step of `t` (s).
    pub output_step: f64,
}

/// CSV of a crane response: one row per output sample, ready for a controller's point table.
/// Header names are the JSON fields joined by `_` with their unit (`platform_x_m`, `swing_theta_x_rad`);
/// `columns=command` keeps the time and the platform positions and velocities.
pub(crate) fn series_csv(r: CsvColumns<'_>, options: &CsvOptions) -> String {
    let p = r.platform;
    let mut t = Table::new(*options, "t", r.t, Some(r.output_step));
    t.command("platform_x", Quantity::Length, &p.x)
        .command("platform_y", Quantity::Length, &p.y)
        .command("platform_vx", Quantity::Speed, &p.vx)
        .command("platform_vy", Quantity::Speed, &p.vy)
        .column("platform_ax", Quantity::Acceleration, &p.ax)
        .column("platform_ay", Quantity::Acceleration, &p.ay)
        .column("load_reference_x", Quantity::Length, &r.load_reference.x)
        .column("load_reference_y", Quantity::Length, &r.load_reference.y)
        .column("load_simulated_x", Quantity::Length, &r.load_simulated.x)
        .column("load_simulated_y", Quantity::Length, &r.load_simulated.y)
        .column("swing_theta_x", Quantity::Angle, &r.swing.theta_x)
        .column("swing_theta_y", Quantity::Angle, &r.swing.theta_y);
    if let Some(f) = r.forces {
        t.column("forces_x", Quantity::Force, &f.x)
            .column("forces_y", Quantity::Force, &f.y);
    }
    t.finish()
}

/// The verdict of a crane response: its limit check, tracking error and warnings, for the headers.
pub(crate) fn verdict(m: &MetricsWire, warnings: &[String]) -> Verdict {
    Verdict {
        within_limits: m.within_limits,
        max_tracking_error: Some(m.max_tracking_error),
        violations: m.violated_limits.clone(),
        violation_details: m.limit_violations.clone(),
        warnings: warnings.to_vec(),
    }
}

/// Per-axis tracking errors, their norm and the contour error (distance to the reference path,
/// a polyline through the reference samples) of `load` against `reference` (mm).
struct Errors {
    x: Vec<f64>,
    y: Vec<f64>,
    norm: Vec<f64>,
    contour: Vec<f64>,
}

fn errors(reference: &XySeries, load: &XySeries) -> Errors {
    let n = reference.x.len().min(reference.y.len());
    let m = load.x.len().min(load.y.len());
    let path: Vec<[f64; 2]> = (0..n).map(|i| [reference.x[i], reference.y[i]]).collect();
    let index = (n > 0).then(|| ContourIndex::new(path));
    let mut e = Errors {
        x: Vec::with_capacity(m),
        y: Vec::with_capacity(m),
        norm: Vec::with_capacity(m),
        contour: Vec::with_capacity(m),
    };
    let mut tracker = index.as_ref().map(|c| c.tracker());
    for i in 0..m {
        // A shaped command outlasts the reference: the reference holds its end point.
        let k = i.min(n.saturating_sub(1));
        let (ex, ey) = match (reference.x.get(k), reference.y.get(k)) {
            (Some(rx), Some(ry)) => (load.x[i] - rx, load.y[i] - ry),
            _ => (f64::NAN, f64::NAN),
        };
        e.x.push(1e3 * ex);
        e.y.push(1e3 * ey);
        e.norm.push(1e3 * ex.hypot(ey));
        e.contour.push(
            tracker
                .as_mut()
                .map_or(f64::NAN, |t| 1e3 * t.distance([load.x[i], load.y[i]])),
        );
    }
    e
}

/// Central differences of `v` sampled at `h` (one-sided at the ends).
fn derivative(v: &[f64], h: f64) -> Vec<f64> {
    let n = v.len();
    (0..n)
        .map(|i| match (i.checked_sub(1), (i + 1 < n).then_some(i + 1)) {
            (Some(a), Some(b)) => (v[b] - v[a]) / (2.0 * h),
            (None, Some(b)) => (v[b] - v[i]) / h,
            (Some(a), None) => (v[i] - v[a]) / h,
            (None, None) => 0.0,
        })
        .collect()
}

fn norm(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x.hypot(*y)).collect()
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

/// The charts of a crane plan or shaped command: the paths in the plane; the tracking errors per
/// axis and the contour error; platform position, velocity and acceleration (with the limit on
/// their norms) and jerk; swing angles; platform forces when the masses are given.
pub(crate) fn crane_svg(
    title: &str,
    platform_label: &str,
    r: CsvColumns<'_>,
    metrics: &MetricsWire,
) -> String {
    let t = r.t.to_vec();
    let p = r.platform;
    let e = errors(r.load_reference, r.load_simulated);
    let line = |name: &str, y: &[f64], style: Style, color: usize| {
        Series::new(name, t.clone(), y.to_vec(), style).color(color)
    };
    let mut charts = vec![
        Chart {
            title: title.into(),
            x_label: "x (m)".into(),
            y_label: "y (m)".into(),
            series: vec![
                Series::new(
                    "load reference",
                    r.load_reference.x.clone(),
                    r.load_reference.y.clone(),
                    Style::Dashed,
                ),
                Series::new(platform_label, p.x.clone(), p.y.clone(), Style::Dotted),
                Series::new(
                    "load (simulated)",
                    r.load_simulated.x.clone(),
                    r.load_simulated.y.clone(),
                    Style::Line,
                ),
            ],
            equal_aspect: true,
            ..Default::default()
        },
        time_chart(
            "Load tracking error per axis and contour error",
            "error (mm)",
            vec![
                line("x error", &e.x, Style::Line, 0),
                line("y error", &e.y, Style::Line, 1),
                line("contour error", &e.contour, Style::Dashed, 2),
            ],
        ),
        time_chart(
            "Platform position",
            "position (m)",
            vec![
                line("x", &p.x, Style::Line, 0),
                line("y", &p.y, Style::Line, 1),
            ],
        ),
    ];
    let limit = |name: &str, v: Option<f64>| v.map(|v| Series::hlines(name, vec![v]).color(3));
    let mut velocity = vec![
        line("vx", &p.vx, Style::Line, 0),
        line("vy", &p.vy, Style::Line, 1),
        line("|v|", &norm(&p.vx, &p.vy), Style::Dashed, 2),
    ];
    velocity.extend(limit("speed limit", metrics.limits.platform_speed));
    charts.push(time_chart("Platform velocity", "velocity (m/s)", velocity));
    let mut acceleration = vec![
        line("ax", &p.ax, Style::Line, 0),
        line("ay", &p.ay, Style::Line, 1),
        line("|a|", &norm(&p.ax, &p.ay), Style::Dashed, 2),
    ];
    acceleration.extend(limit(
        "acceleration limit",
        metrics.limits.platform_acceleration,
    ));
    charts.push(time_chart(
        "Platform acceleration",
        "acceleration (m/s²)",
        acceleration,
    ));
    charts.push(time_chart(
        "Platform jerk (differences of the acceleration)",
        "jerk (m/s³)",
        vec![
            line("jx", &derivative(&p.ax, r.output_step), Style::Line, 0),
            line("jy", &derivative(&p.ay, r.output_step), Style::Line, 1),
        ],
    ));
    let deg = |v: &[f64]| v.iter().map(|a| a.to_degrees()).collect::<Vec<_>>();
    charts.push(time_chart(
        "Swing angles",
        "angle (deg)",
        vec![
            line("theta x", &deg(&r.swing.theta_x), Style::Line, 0),
            line("theta y", &deg(&r.swing.theta_y), Style::Line, 1),
        ],
    ));
    if let Some(f) = r.forces {
        charts.push(time_chart(
            "Platform forces",
            "force (N)",
            vec![
                line("Fx", &f.x, Style::Line, 0),
                line("Fy", &f.y, Style::Line, 1),
            ],
        ));
    }
    for c in &mut charts[1..] {
        c.legend = LegendAt::TopRight;
    }
    plot::render_grid(&charts, 2, 480.0, 330.0)
}

/// The comparison's metrics side by side, one row per method: the names of the JSON's fields
/// (`methods[i].metrics`, per-axis fields with `_x`, `_y`) with their unit; errors in
/// millimetres as the thesis's tables (or `units=mm` for the peaks too). Numbers as the point
/// tables write them (`precision` applies).
pub(crate) fn compare_csv(r: &CompareResponse, options: &CsvOptions) -> String {
    use crate::http::csv::{write_fixed, write_number};
    let mm = options.units == crate::contract::Units::Millimetre;
    let (len, len_unit) = if mm { (1e3, "mm") } else { (1.0, "m") };
    let header = [
        "method".to_string(),
        "delay_s".into(),
        "beta".into(),
        "rms_tracking_error_x_mm".into(),
        "rms_tracking_error_y_mm".into(),
        "max_tracking_error_mm".into(),
        "rms_contour_error_mm".into(),
        "max_contour_error_mm".into(),
        "residual_swing_mm".into(),
        format!("peak_platform_speed_{len_unit}_s"),
        format!("peak_platform_acceleration_{len_unit}_s2"),
        format!("peak_platform_jerk_{len_unit}_s3"),
        "within_limits".into(),
    ];
    let mut s = header.join(",");
    s.push('\n');
    for m in &r.methods {
        let k = &m.metrics;
        s.push_str(&m.method);
        let values = [
            m.delay,
            m.beta.unwrap_or(f64::NAN),
            1e3 * k.rms_tracking_error_xy[0],
            1e3 * k.rms_tracking_error_xy[1],
            1e3 * k.max_tracking_error,
            1e3 * k.rms_contour_error,
            1e3 * k.max_contour_error,
            1e3 * k.residual_swing,
            len * k.peak_platform_speed,
            len * k.peak_platform_acceleration,
            len * k.peak_platform_jerk,
        ];
        for v in values {
            s.push(',');
            // No beta (a shaper): an empty cell.
            if v.is_finite() {
                match options.precision {
                    Some(p) => write_fixed(&mut s, v, p),
                    None => write_number(&mut s, v),
                }
            }
        }
        s.push_str(if k.within_limits {
            ",true\n"
        } else {
            ",false\n"
        });
    }
    s
}

/// Decades shown below the largest error on the comparison's logarithmic axes (1e-6: six).
const LOG_SPAN: f64 = 1e-6;

/// Every method on the same axes: the simulated load paths, the tracking and contour errors over
/// time (mm, logarithmic: the methods differ by orders of magnitude), and the RMS contour errors.
pub(crate) fn compare_svg(r: &CompareResponse) -> String {
    let mut paths = vec![Series::new(
        "load reference",
        r.load_reference.x.clone(),
        r.load_reference.y.clone(),
        Style::Dashed,
    )
    .color(0)];
    let (mut tracking, mut contour, mut rms) = (Vec::new(), Vec::new(), Vec::new());
    for (k, m) in r.methods.iter().enumerate() {
        let color = k + 1;
        let e = errors(&r.load_reference, &m.load_simulated);
        paths.push(
            Series::new(
                m.method.clone(),
                m.load_simulated.x.clone(),
                m.load_simulated.y.clone(),
                Style::Line,
            )
            .color(color),
        );
        tracking.push(Series::new(m.method.clone(), m.t.clone(), e.norm, Style::Line).color(color));
        contour
            .push(Series::new(m.method.clone(), m.t.clone(), e.contour, Style::Line).color(color));
        rms.push(
            Series::new(
                format!("{} ({:.3} mm)", m.method, 1e3 * m.metrics.rms_contour_error),
                vec![k as f64 + 1.0],
                vec![1e3 * m.metrics.rms_contour_error],
                Style::Bars,
            )
            .color(color),
        );
    }
    // Errors below a millionth of the largest (numerical noise while the load rests) are clipped.
    let floor = |series: &[Series]| {
        let top = series
            .iter()
            .flat_map(|s| s.y.iter())
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
        (top > 0.0).then_some((top * LOG_SPAN, top * 2.0))
    };
    let log = |title: &str, y: &str, series: Vec<Series>| Chart {
        title: title.into(),
        x_label: "time (s)".into(),
        y_label: y.into(),
        y_range: floor(&series),
        series,
        y_log: true,
        legend: LegendAt::BottomRight,
        ..Default::default()
    };
    plot::render_grid(
        &[
            Chart {
                title: "Crane: simulated load paths by method".into(),
                x_label: "x (m)".into(),
                y_label: "y (m)".into(),
                series: paths,
                equal_aspect: true,
                ..Default::default()
            },
            log(
                "Load tracking error |load - reference|",
                "tracking error (mm, log)",
                tracking,
            ),
            log(
                "Contour error (distance to the path)",
                "contour error (mm, log)",
                contour,
            ),
            Chart {
                title: "RMS contour error by method".into(),
                x_label: "method (-)".into(),
                y_label: "RMS contour error (mm, log)".into(),
                series: rms,
                y_log: true,
                legend: LegendAt::TopLeft,
                ..Default::default()
            },
        ],
        2,
        480.0,
        380.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::Kinematics;

    fn plan_of(n: usize) -> CranePlan {
        let k = |i: usize| Kinematics {
            p: i as f64,
            v: 0.5,
            a: -0.5,
        };
        CranePlan {
            step: 0.5,
            platform: [(0..n).map(k).collect(), (0..n).map(k).collect()],
            load_reference: [(0..n).map(|i| i as f64).collect(), vec![0.0; n]],
            swing: [vec![0.0; n], vec![0.0; n]],
            forces: Some([vec![1.0; n], vec![2.0; n]]),
            peak_speed: 3.0,
            peak_acceleration: 1.0,
            peak_force: Some(2.0),
        }
    }

    #[test]
    fn series_are_decimated_to_the_output_step_and_written_once() {
        let grid = Grid {
            step: 0.5,
            output_step: 1.0,
            ratio: 2,
            substeps: 2,
            n_steps: 4,
            end_time: 2.0,
        };
        let plan = plan_of(5);
        let sim = SwingSimulation {
            t: (0..9).map(|i| i as f64 * 0.25).collect(),
            load: [(0..9).map(|i| i as f64).collect(), vec![0.0; 9]],
            theta: [vec![0.0; 9], vec![0.0; 9]],
        };
        let v = Verified {
            metrics: CraneMetrics::default(),
            metrics_at_step: CraneMetrics::default(),
            simulated: sim,
        };
        let limits = Limits {
            platform_speed: Some(2.0),
            ..Default::default()
        };
        let s = crane_series(&plan, &v, &grid, &limits);
        assert_eq!(s.t, [0.0, 1.0, 2.0]);
        assert_eq!(s.platform.x, [0.0, 2.0, 4.0]);
        assert_eq!(s.load_simulated.x, [0.0, 4.0, 8.0]);
        assert!(!s.metrics.within_limits && s.metrics.limit_violations.len() == 1);
        let columns = CsvColumns {
            t: &s.t,
            platform: &s.platform,
            load_reference: &s.load_reference,
            load_simulated: &s.load_simulated,
            swing: &s.swing,
            forces: s.forces.as_ref(),
            output_step: grid.output_step,
        };
        let csv = series_csv(columns, &CsvOptions::default());
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 4);
        assert_eq!(lines[0], "t_s,platform_x_m,platform_y_m,platform_vx_m_s,platform_vy_m_s,platform_ax_m_s2,platform_ay_m_s2,load_reference_x_m,load_reference_y_m,load_simulated_x_m,load_simulated_y_m,swing_theta_x_rad,swing_theta_y_rad,forces_x_n,forces_y_n");
        assert_eq!(lines[2], "1,2,2,0.5,0.5,-0.5,-0.5,2,0,4,0,0,0,1,2");
        // The command alone, in millimetres: what a controller's point table takes.
        let command = CsvOptions {
            columns: crate::contract::Columns::Command,
            units: crate::contract::Units::Millimetre,
            ..Default::default()
        };
        let csv = series_csv(columns, &command);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(
            lines[0],
            "t_s,platform_x_mm,platform_y_mm,platform_vx_mm_s,platform_vy_mm_s"
        );
        assert_eq!(lines[2], "1,2000,2000,500,500");
    }
}
