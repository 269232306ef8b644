use axum::http::StatusCode;
use serde_json::{json, Value};

use crate::support::*;

const PLAN: &str = "/v1/crane/plan";

fn test1() -> Value {
    example("crane-plan-test1-circle-8s.json")
}

/// Thesis Section 7.3.2.1 (Chapter 7, test case 1, numerical): beta 0.9999, RK4 at 1 ms. The thesis
/// reports 0.008 mm max and 0.004 mm RMS (per axis); the issue allows 0.01 mm and 0.005 mm.
#[tokio::test]
async fn chapter7_test1_golden_through_http() {
    let r = post(PLAN, &test1()).await;
    assert_eq!(
        r.status,
        StatusCode::OK,
        "{}",
        &r.body[..r.body.len().min(500)]
    );
    let d = r.json();
    for m in [&d["metrics_at_step"], &d["metrics"]] {
        let max = m["max_tracking_error"].as_f64().unwrap();
        let rms = m["rms_tracking_error"].as_f64().unwrap();
        assert!(max <= 1e-5, "max {max}");
        assert!(rms <= 5e-6, "rms {rms}");
        for axis in m["rms_tracking_error_xy"].as_array().unwrap() {
            assert!(axis.as_f64().unwrap() <= 5e-6);
        }
        // The error is not trivially zero: the redefined output leaves a few micrometres.
        assert!(max > 1e-7);
    }
    assert_eq!(d["settings"]["beta"], 0.9999);
    assert_eq!(d["settings"]["beta_rule"], "given");
    // 14 s at 16 ms: 876 samples, every series as long as t.
    let n = d["t"].as_array().unwrap().len();
    assert_eq!(n, 876);
    for s in ["x", "y", "vx", "vy", "ax", "ay"] {
        assert_eq!(d["platform"][s].as_array().unwrap().len(), n, "{s}");
    }
    assert!(d["forces"].is_null());
    // Centrifugal compensation (Figure 61): the cable pulls the load towards the platform, so
    // load - platform = -(h / g) times the load's acceleration (quasi-static pendulum); on a circle
    // the acceleration points inwards and the platform runs on a smaller radius.
    let f = |v: &Value, i: usize| v.as_array().unwrap()[i].as_f64().unwrap();
    let (h, dt) = (0.9624, 0.016);
    for i in (200..700).step_by(50) {
        let acc = |k: &str| {
            (f(&d["load_reference"][k], i + 1) - 2.0 * f(&d["load_reference"][k], i)
                + f(&d["load_reference"][k], i - 1))
                / (dt * dt)
        };
        for k in ["x", "y"] {
            let lean = f(&d["load_reference"][k], i) - f(&d["platform"][k], i);
            let quasi_static = -h / 9.81 * acc(k);
            assert!(
                (lean - quasi_static).abs() < 0.1 * 0.06,
                "sample {i} {k}: lean {lean}, quasi-static {quasi_static}"
            );
        }
    }
    // Internal dynamics poles at beta = 0.9999: stable, |lambda| = sqrt(g / ((1 - beta) h)).
    let p = &d["internal_dynamics_poles"][0];
    let modulus = (p["re"].as_f64().unwrap().powi(2) + p["im"].as_f64().unwrap().powi(2)).sqrt();
    assert!(p["re"].as_f64().unwrap() < 0.0);
    assert!((modulus - (9.81f64 / (1e-4 * 0.9624)).sqrt()).abs() < 1e-6 * modulus);
}

#[tokio::test]
async fn all_four_chapter7_examples_plan_and_track_within_a_tenth_of_a_millimetre() {
    for name in [
        "crane-plan-test1-circle-8s.json",
        "crane-plan-test2-circle-4s.json",
        "crane-plan-test3-rhombus.json",
        "crane-plan-test4-spiral.json",
    ] {
        let r = post(PLAN, &example(name)).await;
        assert_eq!(
            r.status,
            StatusCode::OK,
            "{name}: {}",
            &r.body[..r.body.len().min(300)]
        );
        let m = &r.json()["metrics"];
        assert!(
            m["max_tracking_error"].as_f64().unwrap() < 1e-4,
            "{name}: {m}"
        );
        assert!(
            m["max_contour_error"].as_f64().unwrap()
                <= m["max_tracking_error"].as_f64().unwrap() + 1e-12,
            "{name}"
        );
    }
}

#[tokio::test]
async fn automatic_beta_is_reported_and_stays_within_the_rk4_margin() {
    let mut body = test1();
    body.as_object_mut().unwrap().remove("beta");
    let d = post(PLAN, &body).await.json();
    let s = &d["settings"];
    assert_eq!(s["beta_rule"], "integrator");
    let beta = s["beta"].as_f64().unwrap();
    assert!(beta > 0.9999 && beta < 1.0, "{beta}");
    assert!((s["rk4_ratio"].as_f64().unwrap() - 0.5).abs() < 1e-6, "{s}");
    assert!(d["metrics"]["max_tracking_error"].as_f64().unwrap() < 1e-5);
}

#[tokio::test]
async fn limits_lower_the_automatic_beta_and_are_reported() {
    // The limits hold the motion a controller executes from the 16 ms points: half the peak
    // acceleration of that motion at the integrator's bound.
    let mut body = example("crane-plan-auto-beta-limits.json");
    body.as_object_mut().unwrap().remove("limits");
    let free = post(PLAN, &body).await.json();
    assert_eq!(free["settings"]["beta_rule"], "integrator");
    let limit = 0.5
        * free["metrics"]["peak_platform_acceleration"]
            .as_f64()
            .unwrap();
    body["limits"] = json!({"platform_speed": 1.5, "platform_acceleration": limit});
    let d = post(PLAN, &body).await.json();
    assert_eq!(d["settings"]["beta_rule"], "limits", "{}", d["settings"]);
    let m = &d["metrics"];
    assert_eq!(m["within_limits"], true);
    assert!(m["peak_platform_acceleration"].as_f64().unwrap() <= limit);
    assert!(m["peak_force"].as_f64().unwrap() > 0.0);
    assert!(!d["forces"].is_null());
    // A given beta that exceeds the limits is computed, and the response says so.
    body["beta"] = json!(0.9999);
    body["limits"]["platform_acceleration"] = json!(0.5);
    let d = post(PLAN, &body).await.json();
    assert_eq!(d["metrics"]["within_limits"], false);
    let v = d["metrics"]["limit_violations"].as_array().unwrap();
    assert!(
        v.iter()
            .any(|s| s.as_str().unwrap().contains("acceleration")),
        "{v:?}"
    );
}

#[tokio::test]
async fn csv_has_a_header_and_one_row_per_sample() {
    let body = test1().to_string();
    for (uri, accept) in [
        (format!("{PLAN}?format=csv"), None),
        (PLAN.to_string(), Some("text/csv")),
    ] {
        let r = send("POST", &uri, body.clone(), accept).await;
        assert_eq!(r.status, StatusCode::OK);
        assert!(r.content_type.starts_with("text/csv"));
        let lines: Vec<&str> = r.body.lines().collect();
        assert!(lines[0].starts_with("t_s,platform_x_m,platform_y_m"));
        assert_eq!(lines.len(), 1 + 876);
        let cols = lines[0].split(',').count();
        assert!(lines[1..].iter().all(|l| l.split(',').count() == cols));
    }
}

#[tokio::test]
async fn svg_plots_the_paths_and_the_error() {
    let r = send("POST", PLAN, test1().to_string(), Some("image/svg+xml")).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.content_type, "image/svg+xml");
    assert!(
        r.body.starts_with("<svg")
            && r.body.contains("load reference")
            && r.body.contains("tracking error")
    );
}

#[tokio::test]
async fn samples_path_matches_the_same_circle_given_analytically() {
    // The test 1 circle given as samples at 10 ms with exact derivatives: same plan to within interpolation.
    let (n, h) = (801, 0.01);
    let (mut x, mut y, mut vx, mut vy, mut ax, mut ay) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for i in 0..n {
        let tau = i as f64 * h / 8.0;
        let s = tau.powi(4) * (35.0 - 84.0 * tau + 70.0 * tau.powi(2) - 20.0 * tau.powi(3));
        let sd = 140.0 * tau.powi(3) * (1.0 - tau).powi(3) / 8.0;
        let sdd = 420.0 * tau.powi(2) * (1.0 - tau).powi(2) * (1.0 - 2.0 * tau) / 64.0;
        let phi = std::f64::consts::TAU * s;
        let (w, wd) = (std::f64::consts::TAU * sd, std::f64::consts::TAU * sdd);
        x.push(0.2 * phi.cos());
        y.push(0.2 * phi.sin());
        vx.push(-0.2 * phi.sin() * w);
        vy.push(0.2 * phi.cos() * w);
        ax.push(-0.2 * phi.cos() * w * w - 0.2 * phi.sin() * wd);
        ay.push(-0.2 * phi.sin() * w * w + 0.2 * phi.cos() * wd);
    }
    let mut body = test1();
    body["path"] = json!({"kind": "samples", "step": h, "x": x, "y": y, "vx": vx, "vy": vy, "ax": ax, "ay": ay});
    body["timing"] = json!({"start": 2.0, "hold": 4.0});
    let r = post(PLAN, &body).await;
    assert_eq!(
        r.status,
        StatusCode::OK,
        "{}",
        &r.body[..r.body.len().min(400)]
    );
    let sampled = r.json();
    let exact = post(PLAN, &test1()).await.json();
    let (a, b) = (
        sampled["platform"]["x"].as_array().unwrap(),
        exact["platform"]["x"].as_array().unwrap(),
    );
    assert_eq!(a.len(), b.len());
    let diff = a
        .iter()
        .zip(b)
        .map(|(p, q)| (p.as_f64().unwrap() - q.as_f64().unwrap()).abs())
        .fold(0.0, f64::max);
    assert!(diff < 1e-6, "platform differs by {diff} m");
    assert!(sampled["metrics"]["max_tracking_error"].as_f64().unwrap() < 1e-5);
}

#[tokio::test]
async fn bad_input_points_at_the_field() {
    type Mutation = Box<dyn Fn(&mut Value)>;
    let cases: Vec<(&str, Mutation)> = vec![
        (
            "/crane/cable_length",
            Box::new(|b| b["crane"]["cable_length"] = json!(0.0)),
        ),
        (
            "/crane/cable_length",
            Box::new(|b| b["crane"]["cable_length"] = json!(-1.0)),
        ),
        (
            "/crane/load_mass",
            Box::new(|b| b["crane"]["load_mass"] = json!(-0.2)),
        ),
        (
            "/crane/swing_damping",
            Box::new(|b| b["crane"]["swing_damping"] = json!(-0.1)),
        ),
        (
            "/crane/gravity",
            Box::new(|b| b["crane"]["gravity"] = json!(0.0)),
        ),
        (
            "/crane/platform_mass/1",
            Box::new(|b| b["crane"]["platform_mass"] = json!([30.0, 0.0])),
        ),
        (
            "/crane/platform_mass",
            Box::new(|b| b["crane"]["platform_damping"] = json!([0.5, 0.5])),
        ),
        ("/beta", Box::new(|b| b["beta"] = json!(1.0))),
        ("/beta", Box::new(|b| b["beta"] = json!(0.0))),
        ("/beta", Box::new(|b| b["beta"] = json!(1.5))),
        ("/step", Box::new(|b| b["step"] = json!(0.0))),
        ("/step", Box::new(|b| b["step"] = json!(-0.001))),
        (
            "/output_step",
            Box::new(|b| b["output_step"] = json!(0.0165)),
        ),
        (
            "/output_step",
            Box::new(|b| b["output_step"] = json!(0.0005)),
        ),
        (
            "/path/radius",
            Box::new(|b| b["path"]["radius"] = json!(0.0)),
        ),
        (
            "/path/turns",
            Box::new(|b| b["path"]["turns"] = json!(-1.0)),
        ),
        (
            "/timing/duration",
            Box::new(|b| b["timing"]["duration"] = json!(0.0)),
        ),
        (
            "/timing/duration",
            Box::new(|b| {
                b["timing"]
                    .as_object_mut()
                    .unwrap()
                    .remove("duration")
                    .map(|_| ())
                    .unwrap()
            }),
        ),
        (
            "/timing/start",
            Box::new(|b| b["timing"]["start"] = json!(-2.0)),
        ),
        (
            "/timing/hold",
            Box::new(|b| b["timing"]["hold"] = json!(-1.0)),
        ),
        (
            "/limits/platform_speed",
            Box::new(|b| b["limits"] = json!({"platform_speed": 0.0})),
        ),
        (
            "/limits/platform_acceleration",
            Box::new(|b| b["limits"] = json!({"platform_acceleration": -5.0})),
        ),
        ("/rk4_margin", Box::new(|b| b["rk4_margin"] = json!(3.0))),
        (
            "/verification_substeps",
            Box::new(|b| b["verification_substeps"] = json!(0)),
        ),
        (
            "/path/points",
            Box::new(|b| b["path"] = json!({"kind": "polyline", "points": [[0.0, 0.0]]})),
        ),
        (
            "/path/points/1",
            Box::new(|b| {
                b["path"] =
                    json!({"kind": "polyline", "points": [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]})
            }),
        ),
        (
            "/path/segment_durations",
            Box::new(
                |b| b["path"] = json!({"kind": "polyline", "points": [[0.0, 0.0], [1.0, 0.0]], "segment_durations": [1.0, 2.0]}),
            ),
        ),
        (
            "/timing/duration",
            Box::new(
                |b| b["path"] = json!({"kind": "polyline", "points": [[0.0, 0.0], [1.0, 0.0]], "segment_durations": [3.0]}),
            ),
        ),
        (
            "/path/radius_start",
            Box::new(|b| {
                b["path"] =
                    json!({"kind": "spiral", "radius_start": 0.0, "radius_end": 0.0, "turns": 2.0})
            }),
        ),
        (
            "/path/y",
            Box::new(|b| {
                b["path"] =
                    json!({"kind": "samples", "step": 0.01, "x": [0.0, 0.1, 0.2], "y": [0.0, 0.1]});
                b["timing"] = json!({});
            }),
        ),
        (
            "/timing/duration",
            Box::new(|b| {
                b["path"] =
                    json!({"kind": "samples", "step": 0.01, "x": [0.0, 0.1], "y": [0.0, 0.1]})
            }),
        ),
        (
            "/path/step",
            Box::new(|b| {
                b["path"] =
                    json!({"kind": "samples", "step": 0.0, "x": [0.0, 0.1], "y": [0.0, 0.1]});
                b["timing"] = json!({});
            }),
        ),
    ];
    for (pointer, mutate) in cases {
        let mut body = test1();
        mutate(&mut body);
        assert_points_at(PLAN, &body, pointer).await;
    }
}

#[tokio::test]
async fn a_beta_rk4_cannot_integrate_at_the_step_is_422_naming_the_bound() {
    let mut body = test1();
    body["beta"] = json!(0.9999999);
    body["step"] = json!(0.01);
    body["output_step"] = json!(0.01);
    let r = post(PLAN, &body).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert!(
        r.json()["errors"][0]["message"]
            .as_str()
            .unwrap()
            .contains("choose beta <="),
        "{}",
        r.body
    );
}

#[tokio::test]
async fn too_many_output_samples_or_too_long_a_trajectory_is_422() {
    let mut body = test1();
    body["timing"]["hold"] = json!(1e6);
    assert_points_at(PLAN, &body, "/timing").await;
    let mut body = test1();
    body["timing"]["hold"] = json!(80_000.0);
    body["output_step"] = json!(0.001);
    let r = post(PLAN, &body).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
}

#[tokio::test]
async fn many_problems_are_reported_together() {
    let mut body = test1();
    body["crane"]["cable_length"] = json!(-1.0);
    body["crane"]["load_mass"] = json!(0.0);
    body["beta"] = json!(2.0);
    let r = post(PLAN, &body).await;
    let p = r.pointers();
    for want in ["/crane/cable_length", "/crane/load_mass", "/beta"] {
        assert!(p.iter().any(|x| x == want), "{p:?}");
    }
}

/// Issue 11: the CSV is a point table a controller takes as it is: exact times, short numbers,
/// units in the header, the command alone on request, millimetres, a fixed precision.
#[tokio::test]
async fn csv_point_table_conventions() {
    let body = test1().to_string();
    let all = send("POST", &format!("{PLAN}?format=csv"), body.clone(), None).await;
    let json = send("POST", PLAN, body.clone(), None).await.json();
    let lines: Vec<&str> = all.body.lines().collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    assert_eq!(&header[..3], ["t_s", "platform_x_m", "platform_y_m"]);
    assert!(header.contains(&"load_reference_x_m") && header.contains(&"swing_theta_x_rad"));
    // Times are exact multiples of the 16 ms step, every number round-trips and none is long.
    assert!(lines[10].starts_with("0.144,"), "{}", lines[10]);
    for (i, line) in lines[1..].iter().enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        assert!(cells.iter().all(|c| c.len() <= 24), "{line}");
        let x: f64 = cells[1].parse().unwrap();
        assert_eq!(x, json["platform"]["x"][i].as_f64().unwrap());
    }
    let cmd = send(
        "POST",
        &format!("{PLAN}?format=csv&columns=command&units=mm&precision=3"),
        body.clone(),
        None,
    )
    .await;
    assert_eq!(cmd.status, StatusCode::OK, "{}", cmd.body);
    let lines: Vec<&str> = cmd.body.lines().collect();
    assert_eq!(
        lines[0],
        "t_s,platform_x_mm,platform_y_mm,platform_vx_mm_s,platform_vy_mm_s"
    );
    let row: Vec<&str> = lines[500].split(',').collect();
    let x_mm: f64 = row[1].parse().unwrap();
    let x_m = json["platform"]["x"][499].as_f64().unwrap();
    assert!((x_mm - 1e3 * x_m).abs() <= 5e-4, "{x_mm} vs {x_m}");
    assert_eq!(
        row[1].split('.').nth(1).map(str::len),
        Some(3),
        "{}",
        lines[500]
    );
    for bad in [
        "units=inch",
        "columns=cmd",
        "precision=40",
        "format=xml",
        "strict=maybe",
    ] {
        let r = send(
            "POST",
            &format!("{PLAN}?format=csv&{bad}"),
            body.clone(),
            None,
        )
        .await;
        assert!(r.status.is_client_error(), "{bad}: {}", r.status);
        assert_eq!(r.content_type, "application/problem+json", "{bad}");
    }
}

/// Issue 11: the verdict travels with every format, and `strict=true` refuses a plan that misses
/// its limits (422 with the limits at fault).
#[tokio::test]
async fn verdict_headers_and_strict() {
    let ok = send(
        "POST",
        &format!("{PLAN}?format=csv"),
        test1().to_string(),
        None,
    )
    .await;
    assert_eq!(ok.headers["tiptrack-within-limits"], "true");
    let err: f64 = ok.headers["tiptrack-max-tracking-error"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!(err > 0.0 && err < 1e-5, "{err}");
    let mut slow = test1();
    slow["limits"] = serde_json::json!({"platform_speed": 0.05});
    let body = slow.to_string();
    for fmt in ["json", "csv", "svg"] {
        let r = send("POST", &format!("{PLAN}?format={fmt}"), body.clone(), None).await;
        assert_eq!(r.status, StatusCode::OK);
        assert_eq!(r.headers["tiptrack-within-limits"], "false", "{fmt}");
        assert!(r.headers["tiptrack-violations"]
            .to_str()
            .unwrap()
            .contains("platform_speed"));
    }
    let r = send(
        "POST",
        &format!("{PLAN}?format=csv&strict=true"),
        body,
        None,
    )
    .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert_eq!(r.pointers(), ["/limits/platform_speed"]);
    assert!(r.json()["errors"][0]["detail"].is_string());
    let r = send(
        "POST",
        &format!("{PLAN}?strict=true"),
        test1().to_string(),
        None,
    )
    .await;
    assert_eq!(r.status, StatusCode::OK);
}
