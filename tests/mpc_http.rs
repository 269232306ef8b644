//! `POST /v1/mpc/simulate` and `/v1/mpc/design` through the router: the issue's request, the
//! golden design numbers, CSV and SVG, and problem+json for every kind of bad input.

use axum::http::StatusCode;
use serde_json::{json, Value};

use crate::support::*;

const SIMULATE: &str = "/v1/mpc/simulate";
const DESIGN: &str = "/v1/mpc/design";

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// The request of the issue, field for field: one run per formulation, every response field the
/// independent checks read, ERD far better than standard MPC, defaults echoed.
#[tokio::test]
async fn issue_request_through_http() {
    let body = example("mpc-simulate-issue-request.json");
    let v = ok(&post(SIMULATE, &body).await);
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0]["formulation"], "ei");
    assert_eq!(runs[1]["formulation"], "erd");
    assert_eq!(runs[1]["reference_model"], "position_velocity_acceleration");
    for run in runs {
        for key in [
            "t",
            "reference",
            "output",
            "measured_output",
            "input",
            "move",
            "active_constraints",
        ] {
            assert!(run[key].is_array(), "{key}");
        }
        let n = run["t"].as_array().unwrap().len();
        assert_eq!(n, 3501);
        assert_eq!(run["output"][0].as_array().unwrap().len(), n);
        let m = &run["metrics"];
        for key in [
            "max_tracking_error",
            "rms_tracking_error",
            "max_input",
            "max_move",
            "worst_bound_violation",
            "active_constraint_steps",
            "qp_failures",
        ] {
            assert!(m[key].is_number(), "{key}");
        }
        for key in ["mean", "p99", "max"] {
            assert!(m["solve_time_us"][key].is_number());
        }
        assert!(f(&m["max_input"]) <= 0.4 + 1e-12);
        assert!(f(&m["max_move"]) <= 0.05 + 1e-12);
        assert_eq!(m["qp_failures"], 0);
    }
    let s = &v["settings"];
    assert_eq!(s["simulation"]["sensors"]["speed_filter_cutoff"], 15.0);
    assert_eq!(s["simulation"]["initial"], "static_equilibrium");
    assert_eq!(s["simulation"]["hold"], 0.0);
    assert_eq!(s["plant"]["joint_stiffness"], 0.1772);
    assert_eq!(s["controller"]["terminal_weight"], json!([1.0]));
    // The same request with the exact state: ERD cuts standard MPC's errors by far. (With
    // 2000-count encoders the move bounds clip the quantisation-driven moves and the incremental
    // law drifts: see docs/mpc.md.)
    let mut exact = body.clone();
    exact["simulation"]["sensors"] = Value::Null;
    let v = ok(&post(SIMULATE, &exact).await);
    let (ei, erd) = (&v["runs"][0]["metrics"], &v["runs"][1]["metrics"]);
    eprintln!("issue request, exact state: ei {ei}, erd {erd}");
    assert!(f(&erd["max_tracking_error"]) < 0.25 * f(&ei["max_tracking_error"]));
    assert!(f(&erd["rms_tracking_error"]) < 0.10 * f(&ei["rms_tracking_error"]));
    assert!(f(&erd["worst_bound_violation"]) == 0.0);
    assert!(
        f(&ei["worst_bound_violation"]) > 0.0,
        "the soft band is exceeded by standard MPC"
    );
}

/// The design of the arm: golden poles and zero (Section 2.4), the same state gain for `ei` and
/// `erd` (ERRATA item 17), a stable closed loop with margins and their definitions.
#[tokio::test]
async fn design_through_http() {
    let body = example("mpc-design-arm-erd.json");
    let erd = ok(&post(DESIGN, &body).await);
    let mut ei_body = body.clone();
    ei_body["controller"]["formulation"] = json!("ei");
    let ei = ok(&post(DESIGN, &ei_body).await);
    let poles = erd["model"]["poles"].as_array().unwrap();
    for (re, im) in [(-0.761, 7.596), (-0.949, 39.434)] {
        assert!(poles
            .iter()
            .any(|p| (f(&p["re"]) - re).abs() < 5e-3 && (f(&p["im"]).abs() - im).abs() < 5e-3));
    }
    let zeros = erd["model"]["zeros"].as_array().unwrap();
    assert!(zeros
        .iter()
        .any(|z| (f(&z["re"]) - 67.2).abs() < 0.2 && f(&z["im"]).abs() < 1e-6));
    let (kx1, kx2) = (
        &erd["gains"]["state_gain"][0],
        &ei["gains"]["state_gain"][0],
    );
    for (a, b) in kx1.as_array().unwrap().iter().zip(kx2.as_array().unwrap()) {
        assert!((f(a) - f(b)).abs() <= 1e-12 * f(a).abs().max(1.0));
    }
    assert_eq!(
        erd["closed_loop"]["spectral_radius"],
        ei["closed_loop"]["spectral_radius"]
    );
    assert!(f(&erd["closed_loop"]["spectral_radius"]) < 1.0);
    eprintln!(
        "margins: {} / {}",
        erd["closed_loop"]["input_margin"], erd["closed_loop"]["multiloop_margin"]
    );
    let m = &erd["closed_loop"]["input_margin"];
    assert!(f(&m["alpha"]) > 0.0 && m["definition"].as_str().unwrap().contains("plant input"));
    let r = &erd["reference"];
    assert_eq!(r["a_r"].as_array().unwrap().len(), 3);
    assert!(f(&r["prediction_error"]["rms"]) < 0.1 * f(&r["held_prediction_error"]["rms"]));
    assert_eq!(erd["qp"]["hessian"].as_array().unwrap().len(), 1);
    assert_eq!(erd["qp"]["rows"][0]["kind"], "input_bounds");
    assert!(erd["qp"]["lower"][0].is_number());
}

#[tokio::test]
async fn csv_and_svg() {
    let body = example("mpc-design-linear-constrained.json");
    let r = send(
        "POST",
        &format!("{DESIGN}?format=csv"),
        body.to_string(),
        None,
    )
    .await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.body.starts_with("name,row,col,value\n"));
    assert!(r.body.lines().any(|l| l.starts_with("hessian,4,4,")));
    let r = send(
        "POST",
        &format!("{DESIGN}?format=svg"),
        body.to_string(),
        None,
    )
    .await;
    assert!(r.body.starts_with("<svg") && r.body.contains("Fig. 3"));
    let body = example("mpc-simulate-linear-constrained.json");
    let r = send("POST", SIMULATE, body.to_string(), Some("text/csv")).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    let header = r.body.lines().next().unwrap();
    assert!(
        header.starts_with("t,ei_reference_0,ei_output_0"),
        "{header}"
    );
    assert!(header.contains("preview_move_0"));
    assert_eq!(r.body.lines().count(), 1 + 351);
    let r = send("POST", SIMULATE, body.to_string(), Some("image/svg+xml")).await;
    assert!(r.body.starts_with("<svg"));
}

fn small() -> Value {
    json!({
        "plant": { "kind": "two_link_arm" },
        "sample_time": 0.001,
        "controller": { "prediction_horizon": 140, "move_weight": 50.0,
                        "input_bounds": { "min": [-0.4], "max": [0.4] } },
        "reference": { "kind": "moves", "start": [-0.1],
                       "segments": [ { "to": [0.1], "duration": 0.5 } ] }
    })
}

/// Every kind of bad input is a problem+json answer pointing at the field.
#[tokio::test]
async fn bad_input_is_problem_json() {
    let mut b = small();
    b["controller"]["control_horizon"] = json!(200);
    assert_points_at(SIMULATE, &b, "/controller/control_horizon").await;
    let mut b = small();
    b["controller"]["input_bounds"]["min"] = json!([-0.4, -0.4]);
    assert_points_at(SIMULATE, &b, "/controller/input_bounds/min").await;
    let mut b = small();
    b["plant"]["link2_length"] = json!(-0.15);
    assert_points_at(DESIGN, &b, "/plant/link2_length").await;
    let mut b = small();
    b["sample_time"] = json!(0.0);
    assert_points_at(DESIGN, &b, "/sample_time").await;
    let mut b = small();
    b["reference"]["start"] = json!([0.0, 0.1]);
    b["reference"]["segments"][0]["to"] = json!([0.1, 0.1]);
    assert_points_at(SIMULATE, &b, "/reference/start").await;
    let mut b = small();
    b["controller"]["move_weight"] = json!(-1.0);
    assert_points_at(SIMULATE, &b, "/controller/move_weight").await;
    let mut b = small();
    b["simulation"] = json!({ "sensors": { "counts_per_revolution": [2000] } });
    assert_points_at(SIMULATE, &b, "/simulation/sensors/counts_per_revolution").await;
    let mut b = small();
    b["controller"]["colour"] = json!("red");
    let r = post(SIMULATE, &b).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(r.content_type, "application/problem+json");
    // non-finite: JSON has no infinity, 1e999 is malformed
    let text = small().to_string().replace("0.001", "1e999");
    let r = send("POST", SIMULATE, text, None).await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST);
    assert_eq!(r.content_type, "application/problem+json");
    // an unstable tuning: a one-step horizon cannot stabilise the arm
    let mut b = small();
    b["controller"]["prediction_horizon"] = json!(1);
    b["controller"]["move_weight"] = json!(1e-9);
    assert_points_at(DESIGN, &b, "/controller").await;
}

/// Hard constraints that cannot hold name the step and the constraint; soft ones never fail.
#[tokio::test]
async fn infeasible_hard_constraints_name_step_and_row() {
    let mut b = small();
    b["controller"]["control_horizon"] = json!(2);
    b["controller"]["move_bounds"] = json!({ "min": [-0.001], "max": [0.001] });
    b["controller"]["output_bounds"] =
        json!({ "min": [-0.0001], "max": [0.0001], "relative_to_reference": true });
    let r = post(SIMULATE, &b).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    let v = r.json();
    let e = &v["errors"][0];
    assert_eq!(e["pointer"], "/controller/output_bounds");
    let msg = e["message"].as_str().unwrap();
    assert!(
        msg.contains("step") && msg.contains("horizon step"),
        "{msg}"
    );
    b["controller"]["output_bounds"]["soft"] = json!({ "l1": 1e3, "l2": 1e4 });
    let v = ok(&post(SIMULATE, &b).await);
    assert_eq!(v["runs"][0]["metrics"]["qp_failures"], 0);
}

/// The bad inputs of the issue's list not covered above, each a problem+json answer with a
/// pointer: an unstabilisable plant (its output does not see the input), an unstable tuning on
/// `/simulate` too, wrong matrix shapes of a linear plant, wrong-length disturbances, `null`
/// where a number is required, a prediction horizon over the cap, and a run too long for the
/// work budget (422, `too-large`).
#[tokio::test]
async fn more_bad_input_is_problem_json() {
    // two decoupled masses, the input on the first, the output on the second: no move can
    // change the output, so the integrator of the embedded model stays on the unit circle
    let unstabilisable = json!({
        "plant": { "kind": "linear",
                   "mass": [[1.0, 0.0], [0.0, 1.0]],
                   "damping": [[0.1, 0.0], [0.0, 0.1]],
                   "stiffness": [[1.0, 0.0], [0.0, 1.0]],
                   "input": [[1.0], [0.0]],
                   "output": [[0.0, 1.0]] },
        "sample_time": 0.01,
        "controller": { "prediction_horizon": 20, "move_weight": 1.0 },
        "reference": { "kind": "moves", "start": [0.0],
                       "segments": [ { "to": [0.1], "duration": 1.0 } ] }
    });
    for uri in [DESIGN, SIMULATE] {
        let r = post(uri, &unstabilisable).await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
        assert_eq!(r.content_type, "application/problem+json");
        assert!(
            r.pointers().iter().any(|p| p == "/controller"),
            "{}",
            r.body
        );
        assert!(r.body.contains("unstable"), "{}", r.body);
    }
    let mut b = small();
    b["controller"]["prediction_horizon"] = json!(1);
    b["controller"]["move_weight"] = json!(1e-9);
    assert_points_at(SIMULATE, &b, "/controller").await;
    let mut b = unstabilisable.clone();
    b["plant"]["stiffness"] = json!([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    assert_points_under(DESIGN, &b, "/plant/stiffness").await;
    let mut b = unstabilisable.clone();
    b["plant"]["output"] = json!([[0.0, 1.0], [1.0, 0.0]]);
    assert_points_under(SIMULATE, &b, "/plant/output").await;
    let mut b = small();
    b["simulation"] = json!({ "disturbances": [ { "time": 0.1, "value": [0.01, 0.02] } ] });
    assert_points_under(SIMULATE, &b, "/simulation/disturbances/0").await;
    let mut b = small();
    b["sample_time"] = json!(null);
    let r = post(SIMULATE, &b).await;
    assert!(r.status.is_client_error(), "{}", r.body);
    assert_eq!(r.content_type, "application/problem+json");
    let mut b = small();
    b["controller"]["prediction_horizon"] = json!(1_000_000);
    assert_points_at(DESIGN, &b, "/controller/prediction_horizon").await;
    let mut b = small();
    b["sample_time"] = json!(1e-7);
    let r = post(SIMULATE, &b).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert!(r.body.contains("problems/too-large"), "{}", r.body);
    assert_eq!(r.content_type, "application/problem+json");
    assert!(!r.pointers().is_empty(), "{}", r.body);
}

/// A 422 problem+json answer with a pointer at `prefix` or inside it.
async fn assert_points_under(uri: &str, body: &Value, prefix: &str) {
    let r = post(uri, body).await;
    assert_eq!(
        r.status,
        StatusCode::UNPROCESSABLE_ENTITY,
        "{prefix}: {}",
        r.body
    );
    assert_eq!(r.content_type, "application/problem+json");
    assert!(
        r.pointers()
            .iter()
            .any(|p| p == prefix || p.starts_with(&format!("{prefix}/"))),
        "expected a pointer under {prefix}: {}",
        r.body
    );
}

/// The OpenAPI document carries every `examples/mpc-*.json` request as a named example of its
/// operation.
#[tokio::test]
async fn openapi_has_the_mpc_examples() {
    let doc = ok(&send("GET", "/openapi.json", "", None).await);
    for (path, name) in [
        (SIMULATE, "mpc-simulate-fig4-3s"),
        (SIMULATE, "mpc-simulate-issue-request"),
        (SIMULATE, "mpc-simulate-linear-constrained"),
        (DESIGN, "mpc-design-arm-erd"),
        (DESIGN, "mpc-design-linear-constrained"),
    ] {
        let named = &doc["paths"][path]["post"]["requestBody"]["content"]["application/json"]
            ["examples"][name];
        let file = format!("{name}.json");
        assert_eq!(named["value"], example(&file), "{path} {name}");
    }
}
