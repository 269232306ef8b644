//! `POST /v1/cspr/simulate` as CSV (one row per sample and run) and SVG (the path in three
//! projections and the commanded tensions against their bounds).

use std::fmt::Write;

use super::wire::CsprResponse;
use crate::plot::{self, Chart, Series, Style};

/// One row per sample of every run: run columns, reference, true and estimated position,
/// commanded and actual tensions, torques, contour error.
pub(crate) fn cspr_csv(r: &CsprResponse) -> String {
    let mut out = String::new();
    out.push_str("cable_model,formulation,t,ref_x,ref_y,ref_z,x,y,z,est_x,est_y,est_z,");
    out.push_str(
        "tension_command_1,tension_command_2,tension_command_3,tension_1,tension_2,tension_3,",
    );
    out.push_str("torque_1,torque_2,torque_3,contour_error\n");
    for run in &r.runs {
        let model = serde_json::to_value(run.cable_model)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default();
        let form = serde_json::to_value(run.formulation)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default();
        for k in 0..run.t.len() {
            let _ = write!(
                out,
                "{model},{form},{},{},{},{},{},{},{},{},{},{}",
                run.t[k],
                run.reference.x[k],
                run.reference.y[k],
                run.reference.z[k],
                run.position.x[k],
                run.position.y[k],
                run.position.z[k],
                run.estimated_position.x[k],
                run.estimated_position.y[k],
                run.estimated_position.z[k],
            );
            for series in [&run.tension_command, &run.tension, &run.torque] {
                for cable in series.iter() {
                    let _ = write!(out, ",{}", cable.get(k).copied().unwrap_or(f64::NAN));
                }
            }
            let _ = writeln!(
                out,
                ",{}",
                run.contour_error.get(k).copied().unwrap_or(f64::NAN)
            );
        }
    }
    out
}

/// Picks the two coordinates of a view from a 3-D series.
type Projection = dyn Fn(&super::wire::CsprXyz) -> (Vec<f64>, Vec<f64>);

/// Every `n`-th point, so that a plot stays small.
fn thin(v: &[f64], n: usize) -> Vec<f64> {
    v.iter().step_by(n.max(1)).copied().collect()
}

/// The path in the xy, xz and yz planes (reference and each run) and the commanded tensions of
/// the first run against their bounds.
pub(crate) fn cspr_svg(r: &CsprResponse) -> String {
    let Some(first) = r.runs.first() else {
        return plot::render(&[], 720.0, 360.0);
    };
    let n = (first.t.len() / 1500).max(1);
    let projection = |title: &str, xl: &str, yl: &str, pick: &Projection| {
        let (rx, ry) = pick(&first.reference);
        let mut series = vec![Series::new(
            "reference",
            thin(&rx, n),
            thin(&ry, n),
            Style::Dashed,
        )];
        for run in &r.runs {
            let (x, y) = pick(&run.position);
            let name = format!("{:?} cable, {:?}", run.cable_model, run.formulation).to_lowercase();
            series.push(Series::new(name, thin(&x, n), thin(&y, n), Style::Line));
        }
        Chart {
            title: title.into(),
            x_label: xl.into(),
            y_label: yl.into(),
            series,
            equal_aspect: true,
            ..Default::default()
        }
    };
    let mut charts = vec![
        projection("End-effector path, top view (xy)", "x (m)", "y (m)", &|p| {
            (p.x.clone(), p.y.clone())
        }),
        projection(
            "End-effector path, front view (xz)",
            "x (m)",
            "z (m)",
            &|p| (p.x.clone(), p.z.clone()),
        ),
        projection(
            "End-effector path, side view (yz)",
            "y (m)",
            "z (m)",
            &|p| (p.y.clone(), p.z.clone()),
        ),
    ];
    let t = thin(&first.t, n);
    let mut series = Vec::new();
    for i in 0..first.tension_command.len() {
        series.push(
            Series::new(
                format!("T{} command", i + 1),
                t.clone(),
                thin(&first.tension_command[i], n),
                Style::Line,
            )
            .color(i),
        );
        series.push(
            Series::new(
                format!("T{} bounds", i + 1),
                t.clone(),
                thin(&first.tension_lower[i], n),
                Style::Dashed,
            )
            .color(i),
        );
        series.push(
            Series::new(
                "",
                t.clone(),
                thin(&first.tension_upper[i], n),
                Style::Dashed,
            )
            .color(i),
        );
    }
    charts.push(Chart {
        title: format!(
            "Commanded cable tensions and their bounds ({})",
            format!("{:?} cable, {:?}", first.cable_model, first.formulation).to_lowercase()
        ),
        x_label: "time (s)".into(),
        y_label: "tension (N)".into(),
        series,
        ..Default::default()
    });
    plot::render_grid(&charts, 2, 480.0, 400.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::http::cspr::wire::{
        CsprCableModelWire, CsprFormulationWire, CsprMetrics, CsprRun, CsprSettings, CsprSolveTime,
        CsprXyz,
    };

    /// A run of `n` samples whose every series is distinct (`base + column * 0.01 + k`).
    fn run(model: CsprCableModelWire, form: CsprFormulationWire, n: usize, base: f64) -> CsprRun {
        let s = |column: usize| -> Vec<f64> {
            (0..n)
                .map(|k| base + column as f64 * 0.01 + k as f64)
                .collect()
        };
        let xyz = |c: usize| CsprXyz {
            x: s(c),
            y: s(c + 1),
            z: s(c + 2),
        };
        let cables = |c: usize| vec![s(c), s(c + 1), s(c + 2)];
        CsprRun {
            cable_model: model,
            formulation: form,
            t: s(0),
            reference: xyz(1),
            position: xyz(4),
            estimated_position: xyz(7),
            tension_command: cables(10),
            tension_lower: cables(20),
            tension_upper: cables(23),
            tension: cables(13),
            torque: cables(16),
            current: None,
            contour_error: s(19),
            metrics: CsprMetrics {
                max_contour_error: 0.0,
                rms_contour_error: 0.0,
                static_deflection: 0.0,
                min_tension: 0.0,
                max_tension: 0.0,
                worst_bound_violation: 0.0,
                qp_bound_residual: 0.0,
                slack_time: 0.0,
                qp_failures: 0,
                lower_bound_active_time: 0.0,
                upper_bound_active_time: 0.0,
                envelope_active_time: 0.0,
                contour: "3d".into(),
                solve_time_us: CsprSolveTime {
                    mean: 0.0,
                    p99: 0.0,
                    max: 0.0,
                },
            },
        }
    }

    fn response(runs: Vec<CsprRun>) -> CsprResponse {
        CsprResponse {
            runs,
            settings: CsprSettings {
                robot: Default::default(),
                cables: Default::default(),
                controller: Default::default(),
                sensors: Default::default(),
                substeps: 8,
                unloaded_lengths: [1.0; 3],
            },
        }
    }

    #[test]
    fn csv_has_one_row_per_sample_and_run_in_the_header_order() {
        let r = response(vec![
            run(CsprCableModelWire::Rigid, CsprFormulationWire::Ei, 3, 0.0),
            run(
                CsprCableModelWire::Flexible,
                CsprFormulationWire::Erd,
                2,
                100.0,
            ),
        ]);
        let csv = cspr_csv(&r);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 1 + 3 + 2);
        let header: Vec<&str> = lines[0].split(',').collect();
        assert_eq!(header.len(), 22);
        // Column c of the header holds series c of `run` (column 0 is t), after the two names.
        for (i, line) in lines[1..].iter().enumerate() {
            let fields: Vec<&str> = line.split(',').collect();
            assert_eq!(fields.len(), header.len(), "{line}");
            let (names, base, k) = if i < 3 {
                (["rigid", "ei"], 0.0, i)
            } else {
                (["flexible", "erd"], 100.0, i - 3)
            };
            assert_eq!(&fields[..2], &names);
            for (c, f) in fields[2..].iter().enumerate() {
                let expected = base + c as f64 * 0.01 + k as f64;
                assert_eq!(
                    f.parse::<f64>().unwrap(),
                    expected,
                    "{} in {line}",
                    header[c + 2]
                );
            }
        }
    }

    #[test]
    fn svg_draws_three_projections_and_the_first_runs_tensions() {
        let r = response(vec![
            run(
                CsprCableModelWire::Rigid,
                CsprFormulationWire::Ei,
                4000,
                0.0,
            ),
            run(
                CsprCableModelWire::Flexible,
                CsprFormulationWire::Erd,
                4000,
                1.0,
            ),
        ]);
        let svg = cspr_svg(&r);
        assert!(svg.starts_with("<svg"));
        for title in ["top view (xy)", "front view (xz)", "side view (yz)"] {
            assert!(svg.contains(title), "{title}");
        }
        assert!(svg.contains("Commanded cable tensions and their bounds (rigid cable, ei)"));
        assert!(svg.contains("flexible cable, erd"));
        for legend in ["T1 command", "T3 bounds"] {
            assert!(svg.contains(legend), "{legend}");
        }
        // An empty response is an empty chart, not a panic.
        assert!(cspr_svg(&response(Vec::new())).starts_with("<svg"));
    }

    #[test]
    fn thinning_keeps_every_nth_point_from_the_first() {
        let v: Vec<f64> = (0..10).map(f64::from).collect();
        assert_eq!(thin(&v, 3), vec![0.0, 3.0, 6.0, 9.0]);
        assert_eq!(thin(&v, 0), v);
        assert_eq!(thin(&v, 1), v);
    }
}
