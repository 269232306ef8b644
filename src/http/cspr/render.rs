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
