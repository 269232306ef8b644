//! `POST /v1/cspr/simulate` through the router: Test 1 of the thesis (the vertical step) with every
//! fixed response field, the defaults echoed in `settings`, CSV (one row per sample), SVG, and
//! problem+json pointing at the field for each kind of bad input of the issue.

use axum::http::StatusCode;
use serde_json::{json, Value};

use crate::support::*;

const URI: &str = "/v1/cspr/simulate";

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(f)
        .collect()
}

/// A short vertical step (0.8 s), rigid cables: cheap enough for the contract checks.
fn small() -> Value {
    json!({
        "cables": {"models": ["rigid"]},
        "path": {"kind": "step", "from": [0.0, 0.3, -0.8], "to": [0.0, 0.3, -1.0]},
        "timing": {"start": 0.1, "duration": 0.0, "hold": 0.7},
        "controller": {"prediction_horizon": 60}
    })
}

/// Test 1's example through HTTP: one run per cable model, the fixed fields of the issue with one
/// value per sample, the lower tension bound active and respected, the defaults echoed.
#[tokio::test]
async fn test1_example_through_http() {
    let v = ok(&post(URI, &example("cspr-simulate-test1-step.json")).await);
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0]["cable_model"], "rigid");
    assert_eq!(runs[1]["cable_model"], "flexible");
    for run in runs {
        assert_eq!(run["formulation"], "ei");
        let t = floats(&run["t"]);
        // 0.5 s + 2.5 s at 2 ms, both ends included.
        assert_eq!(t.len(), 1501);
        for key in ["reference", "position", "estimated_position"] {
            for axis in ["x", "y", "z"] {
                assert_eq!(run[key][axis].as_array().unwrap().len(), t.len(), "{key}");
            }
        }
        for key in ["tension_command", "tension", "torque"] {
            let cables = run[key].as_array().unwrap();
            assert_eq!(cables.len(), 3, "{key}");
            for c in cables {
                assert_eq!(c.as_array().unwrap().len(), t.len(), "{key}");
            }
        }
        let m = &run["metrics"];
        for key in [
            "max_contour_error",
            "rms_contour_error",
            "static_deflection",
            "min_tension",
            "max_tension",
            "worst_bound_violation",
            "slack_time",
            "qp_failures",
        ] {
            assert!(m[key].is_number(), "{key}");
        }
        for key in ["mean", "p99", "max"] {
            assert!(m["solve_time_us"][key].is_number(), "{key}");
        }
        assert_eq!(m["qp_failures"], 0);
        assert!(f(&m["worst_bound_violation"]) <= 1e-6);
        // Test 1: the lower bound becomes active and holds to 1e-6 N.
        assert!(f(&m["lower_bound_active_time"]) > 0.0);
        for c in run["tension_command"].as_array().unwrap() {
            for u in floats(c) {
                assert!((10.0 - 1e-6..=200.0 + 1e-6).contains(&u), "{u}");
            }
        }
        // The reference jumps at 0.5 s to z = -1.2 m.
        let z = floats(&run["reference"]["z"]);
        assert_eq!(z[0], -0.8);
        assert_eq!(*z.last().unwrap(), -1.2);
    }
    // The rigid model settles on the target; the flexible one keeps its static sag.
    let zr = floats(&runs[0]["position"]["z"]);
    assert!((zr.last().unwrap() + 1.2).abs() < 2e-4);
    assert!(f(&runs[1]["metrics"]["static_deflection"]) > 1e-3);
    let s = &v["settings"];
    assert_eq!(s["cables"]["density"], 0.0);
    assert_eq!(s["cables"]["damping"], 2e-3);
    assert_eq!(s["cables"]["unilateral"], true);
    assert_eq!(s["controller"]["tension_rate"], 1000.0);
    assert_eq!(s["controller"]["rate_weight"], 1e-3);
    assert_eq!(s["controller"]["output_weight"], 1.0);
    assert_eq!(s["sensors"]["encoder_counts"], 14400);
    assert_eq!(s["sensors"]["current_bandwidth"], 2000.0);
    assert_eq!(s["robot"]["frame_height"], 1.95);
    assert_eq!(s["robot"]["motor_inertia"], 2.6e-5);
    assert_eq!(s["unloaded_lengths"].as_array().unwrap().len(), 3);
}

/// CSV: a header and one row per sample of every run; SVG: the plot.
#[tokio::test]
async fn csv_and_svg() {
    let mut body = small();
    body["compare"] = json!(["classic"]);
    let v = ok(&post(URI, &body).await);
    let samples: usize = v["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["t"].as_array().unwrap().len())
        .sum();
    assert_eq!(samples, 2 * 401);
    let r = send("POST", &format!("{URI}?format=csv"), body.to_string(), None).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    assert!(r.content_type.starts_with("text/csv"), "{}", r.content_type);
    let mut lines = r.body.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("cable_model,formulation,t,ref_x"),
        "{header}"
    );
    let columns = header.split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), samples);
    assert!(rows.iter().all(|l| l.split(',').count() == columns));
    assert!(rows[0].starts_with("rigid,ei,0,"), "{}", rows[0]);
    assert!(rows[401].starts_with("rigid,classic,0,"), "{}", rows[401]);
    let r = send("POST", URI, body.to_string(), Some("image/svg+xml")).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.content_type.starts_with("image/svg+xml"));
    assert!(r.body.starts_with("<svg") && r.body.contains("Commanded cable tensions"));
}

/// The bad inputs, each a 422 problem+json at the field and saying where.
#[tokio::test]
async fn bad_geometry_and_infeasible_paths_say_where() {
    // Anchors on one line span no workspace.
    let mut b = small();
    b["robot"] = json!({"anchors": [[-0.9, 0.8, 0.0], [0.9, 0.8, 0.0], [0.0, 0.8, 0.0]]});
    assert_points_at(URI, &b, "/robot/anchors").await;
    // A step below the frame's floor: the path, and the time it leaves the workspace.
    let mut b = small();
    b["path"]["to"] = json!([0.0, 0.3, -2.5]);
    let r = post(URI, &b).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert_eq!(r.pointers(), vec!["/path"]);
    assert!(
        r.body.contains("workspace") && r.body.contains("t = 0.100 s"),
        "{}",
        r.body
    );
    // A rest point near the top edge needs more than 200 N: which cable, how much, when.
    let mut b = small();
    b["path"]["to"] = json!([0.0, 0.8, -0.02]);
    let r = post(URI, &b).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert_eq!(r.pointers(), vec!["/path"]);
    assert!(
        r.body.contains("cable") && r.body.contains("outside [10, 200] N"),
        "{}",
        r.body
    );
}

/// Every other kind of bad input: out-of-range numbers, wrong shapes, malformed JSON, unknown
/// fields, requests too large.
#[tokio::test]
async fn bad_input_is_problem_json() {
    for (ptr, value) in [
        ("/robot/end_effector_mass", json!(-1.0)),
        ("/robot/drum_radius", json!(0.0)),
        ("/cables/axial_stiffness", json!(0.0)),
        ("/cables/damping", json!(-1e-3)),
        ("/controller/tension_bounds", json!([50.0, 20.0])),
        ("/controller/control_horizon", json!(0)),
        ("/controller/sample_time", json!(0.0)),
        ("/controller/prediction_horizon", json!(5000)),
        ("/sensors/encoder_counts", json!(2)),
        ("/substeps", json!(0)),
    ] {
        let mut b = small();
        let parts: Vec<&str> = ptr.split('/').skip(1).collect();
        match parts.as_slice() {
            [a] => b[*a] = value,
            [a, c] => b[*a][*c] = value,
            _ => unreachable!("{ptr}"),
        }
        assert_points_at(URI, &b, ptr).await;
    }
    // A motor envelope whose maximum speed is below its base speed.
    let mut b = small();
    b["controller"]["motor_envelope"] =
        json!({"peak_torque": 3.0, "base_speed": 20.0, "max_speed": 10.0});
    assert_points_at(URI, &b, "/controller/motor_envelope/max_speed").await;
    // A polyline with one vertex.
    let mut b = small();
    b["path"] = json!({"kind": "polyline", "points": [[0.0, 0.3, -0.5]]});
    b["timing"]["duration"] = json!(1.0);
    assert_points_at(URI, &b, "/path/points").await;
    // Too long a run: refused before any work.
    let mut b = small();
    b["timing"]["hold"] = json!(1e6);
    assert_points_at(URI, &b, "/timing").await;
    // Wrong shape (two anchors), unknown fields, malformed and non-finite JSON: 4xx problem+json.
    let mut b = small();
    b["robot"] = json!({"anchors": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]});
    let mut c = small();
    c["controller"]["colour"] = json!("red");
    for text in [
        b.to_string(),
        c.to_string(),
        "{\"path\": ".to_string(),
        small().to_string().replace("-0.8", "-1e999"),
    ] {
        let r = send("POST", URI, text.clone(), None).await;
        assert!(r.status.is_client_error(), "{}: {text}", r.status);
        assert_eq!(r.content_type, "application/problem+json", "{text}");
    }
}

/// The OpenAPI document names the thesis's three tests as request examples, each the file in
/// `examples/` it was embedded from.
#[test]
fn openapi_names_the_three_tests() {
    let doc = serde_json::to_value(tiptrack::http::openapi()).unwrap();
    let examples =
        &doc["paths"][URI]["post"]["requestBody"]["content"]["application/json"]["examples"];
    for (name, file) in [
        ("cspr-simulate-test1-step", "cspr-simulate-test1-step.json"),
        (
            "cspr-simulate-test2-triangle",
            "cspr-simulate-test2-triangle.json",
        ),
        (
            "cspr-simulate-test3-spiral",
            "cspr-simulate-test3-spiral.json",
        ),
    ] {
        assert_eq!(examples[name]["value"], example(file), "{name}");
        assert!(examples[name]["summary"].is_string(), "{name}");
    }
}
