//! The crane family's responses: one builder of the series and metrics every crane response
//! shares (a plan and a shaped command alike), one CSV writer of them, and the SVG charts.

use super::wire::{
    CompareResponse, ForceSeries, MetricsWire, PlatformSeries, SwingSeries, XySeries,
};
use crate::contract::{CsvOptions, Verdict};
use crate::http::csv::{Quantity, Table};
use crate::planning::{CranePlan, Grid, Limits, Peaks, Verified};
use crate::plot::{self, Chart, Series, Style};
use crate::sim::{CraneMetrics, SwingSimulation};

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

/// The crane chart every crane endpoint draws: reference, platform and simulated load in the
/// plane, and the load tracking error (mm) over time.
pub(crate) fn crane_paths_svg(
    title: &str,
    platform_label: &str,
    t: &[f64],
    reference: &XySeries,
    platform: &PlatformSeries,
    simulated: &XySeries,
) -> String {
    let err: Vec<f64> = (0..t.len())
        .map(|i| 1e3 * (simulated.x[i] - reference.x[i]).hypot(simulated.y[i] - reference.y[i]))
        .collect();
    plot::render(
        &[
            Chart {
                title: title.into(),
                x_label: "x [m]".into(),
                y_label: "y [m]".into(),
                series: vec![
                    Series::new(
                        "load reference",
                        reference.x.clone(),
                        reference.y.clone(),
                        Style::Line,
                    ),
                    Series::new(
                        platform_label,
                        platform.x.clone(),
                        platform.y.clone(),
                        Style::Dashed,
                    ),
                    Series::new(
                        "load (simulated)",
                        simulated.x.clone(),
                        simulated.y.clone(),
                        Style::Line,
                    ),
                ],
                circles: vec![],
                equal_aspect: true,
            },
            Chart {
                title: "Load tracking error".into(),
                x_label: "t [s]".into(),
                y_label: "|load - reference| [mm]".into(),
                series: vec![Series::new("tracking error", t.to_vec(), err, Style::Line)],
                circles: vec![],
                equal_aspect: false,
            },
        ],
        720.0,
        480.0,
    )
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

/// The simulated load paths of every method in the plane.
pub(crate) fn compare_svg(r: &CompareResponse) -> String {
    let mut series = vec![Series::new(
        "load reference",
        r.load_reference.x.clone(),
        r.load_reference.y.clone(),
        Style::Dashed,
    )];
    for m in &r.methods {
        series.push(Series::new(
            format!("load, {}", m.method),
            m.load_simulated.x.clone(),
            m.load_simulated.y.clone(),
            Style::Line,
        ));
    }
    plot::render(
        &[Chart {
            title: "Crane: simulated load paths by method".into(),
            x_label: "x [m]".into(),
            y_label: "y [m]".into(),
            series,
            circles: vec![],
            equal_aspect: true,
        }],
        720.0,
        640.0,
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
