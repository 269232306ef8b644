//! `POST /v1/feedforward` with `method: noncausal` (issue 16) through the router: the chain
//! (tracking, pre- and post-actuation, bounded input, rest at the end) checked by an independent
//! simulation of the returned forces, the 5 s preview against the causal method and its predicted
//! error, `compare: true`, a minimum-phase plant (noncausal equals the exact causal inversion), the
//! refusals (imaginary-axis zeros, the feeder's zeros at the origin, the crane's rank-deficient
//! `M_ID`, the iteration's budget, its divergence and a preview on a nonlinear plant, bad
//! settings, spans over the step cap), CSV and SVG from `t = -pre_actuation`.

use axum::http::StatusCode;
use nalgebra::{DMatrix, DVector};
use serde_json::{json, Value};

use crate::support::independent_linear::simulate_linear;
use crate::support::json::{floats, matrix, series};
use crate::support::*;

const FF: &str = "/v1/feedforward";

fn amax(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |s, x| s.max(x.abs()))
}

/// The force holding the output of `plant` at `y` at rest: `K z = B u`, `H z = y`.
fn holding_force(plant: &Value, y: f64) -> f64 {
    let (k, b, h) = (
        matrix(&plant["stiffness"]),
        matrix(&plant["input"]),
        matrix(&plant["output"]),
    );
    let n = k.nrows();
    let mut a = DMatrix::zeros(n + 1, n + 1);
    a.view_mut((0, 0), (n, n)).copy_from(&k);
    a.view_mut((0, n), (n, 1)).copy_from(&(-b));
    a.view_mut((n, 0), (1, n)).copy_from(&h);
    let mut rhs = DVector::zeros(n + 1);
    rhs[n] = y;
    a.lu().solve(&rhs).unwrap()[n]
}

#[tokio::test]
async fn chain_noncausal_tracks_to_a_thousandth_with_pre_actuation() {
    let body = example("feedforward-noncausal-chain.json");
    let r = post_ok(FF, &body).await;
    let s = &r["settings"];
    assert_eq!(s["method"], "noncausal");
    assert_eq!(s["alpha"], 1.0);
    assert_eq!(s["tail_tolerance"], 1e-5);
    let pre = s["pre_actuation"].as_f64().unwrap();
    let post_span = s["post_actuation"].as_f64().unwrap();
    // The unstable pair 0.398 +/- 4.11i decays by the tail tolerance in some 20 to 40 s.
    assert!(pre > 10.0 && pre < 60.0, "pre-actuation {pre}");
    assert!(post_span > 0.0, "post-actuation {post_span}");
    // The series run from -pre_actuation to T + post_actuation (T = 10 s).
    let t = floats(&r["t"]);
    assert!((t[0] + pre).abs() < 1e-9, "first sample {} vs -{pre}", t[0]);
    assert!(t.contains(&0.0), "t = 0 on the grid");
    let end = *t.last().unwrap();
    assert!((end - (10.0 + post_span)).abs() < 1e-6, "{end}");
    // The zeros, the unstable pair first.
    let nc = &r["noncausal"];
    assert_eq!(nc["unstable_zeros"], 2);
    let zeros = nc["zeros"].as_array().unwrap();
    assert_eq!(zeros.len(), 4);
    assert_eq!(zeros[0]["unstable"], true);
    assert!((zeros[0]["re"].as_f64().unwrap() - 0.398).abs() < 1e-3);
    assert_eq!(zeros[3]["unstable"], false);
    assert!(nc["predicted_preview_error"].is_null());
    assert_eq!(nc["preview_binds"], false);
    // Tracking: below 0.1 % of the 20 mm motion, by the service's verification ...
    let err = r["metrics"]["max_tracking_error"].as_f64().unwrap();
    assert!(err < 1e-3 * 0.02, "max error {err:e}");
    // ... and by an independent simulation of the returned forces from rest at the first sample.
    let (y, x_end) = simulate_linear(&body["plant"], &r, 4);
    let reference = series(&r["outputs"]["reference"]);
    let independent = y[0]
        .iter()
        .zip(&reference[0])
        .fold(0.0f64, |s, (a, b)| s.max((a - b).abs()));
    assert!(
        independent < 1e-3 * 0.02,
        "independent max error {independent:e}"
    );
    // The input: bounded, from the holding force of y = 0 to the holding force of 20 mm, and it
    // moves before the reference does.
    let u = &series(&r["forces"])[0];
    let umax = amax(u);
    assert!(umax.is_finite() && umax < 1.0, "max |u| {umax}");
    assert!(u[0].abs() < 1e-4 * umax, "first force {}", u[0]);
    let hold = holding_force(&body["plant"], 0.02);
    assert!((u.last().unwrap() - hold).abs() < 1e-4 * umax);
    let start = t.iter().position(|&x| x == 0.0).unwrap();
    assert!(amax(&u[..start]) > 0.05 * umax, "no pre-actuation");
    // The plant is back at rest after the post-actuation: velocities ~ 0, output at 20 mm.
    let n = 3;
    let v_end = x_end.rows(n, n).amax();
    assert!(v_end < 1e-6, "final velocity {v_end:e}");
    assert!((y[0].last().unwrap() - 0.02).abs() < 1e-6);
    let residual = r["metrics"]["residual"].as_f64().unwrap();
    assert!(residual < 1e-3 * 0.02, "residual {residual:e}");
}

#[tokio::test]
async fn chain_five_second_preview_beats_causal_and_its_error_is_predicted() {
    let body = example("feedforward-noncausal-chain-preview-5s.json");
    let r = post_ok(FF, &body).await;
    assert_eq!(r["settings"]["preview"], 5.0);
    assert!((r["settings"]["pre_actuation"].as_f64().unwrap() - 5.0).abs() < 1e-9);
    let nc = &r["noncausal"];
    assert_eq!(nc["preview_binds"], true);
    assert!(nc["required_pre_actuation"].as_f64().unwrap() > 5.0);
    let err = r["metrics"]["max_tracking_error"].as_f64().unwrap();
    let predicted = floats(&nc["predicted_preview_error"])[0];
    // The prediction is the linear model's; the verification integrates the same plant at half the
    // step: they agree to 2 %.
    assert!(
        (err - predicted).abs() <= 0.02 * err + 1e-7,
        "simulated {err:e} vs predicted {predicted:e}"
    );
    let mut causal = body.clone();
    causal.as_object_mut().unwrap().remove("method");
    causal.as_object_mut().unwrap().remove("preview");
    let c = post_ok(FF, &causal).await;
    let causal_err = c["metrics"]["max_tracking_error"].as_f64().unwrap();
    eprintln!(
        "chain: 5 s preview {err:.3e} m (predicted {predicted:.3e}), causal {causal_err:.3e} m (alpha {})",
        c["settings"]["alpha"]
    );
    assert!(
        err < 0.5 * causal_err,
        "preview {err:e} vs causal {causal_err:e}"
    );
}

#[tokio::test]
async fn compare_returns_both_methods_side_by_side() {
    let body = example("feedforward-noncausal-compare-chain.json");
    let r = post_ok(FF, &body).await;
    let cmp = &r["comparison"];
    let causal = &cmp["causal"];
    let noncausal = &cmp["noncausal"];
    assert_eq!(causal["settings"]["method"], "causal");
    assert_eq!(causal["settings"]["pre_actuation"], 0.0);
    assert_eq!(noncausal["settings"]["method"], "noncausal");
    // The top level is the requested method's full result.
    assert_eq!(r["settings"], noncausal["settings"]);
    assert_eq!(r["metrics"], noncausal["metrics"]);
    assert_eq!(floats(&causal["t"])[0], 0.0);
    assert!(floats(&noncausal["t"])[0] < -10.0);
    let ec = causal["metrics"]["max_tracking_error"].as_f64().unwrap();
    let en = noncausal["metrics"]["max_tracking_error"].as_f64().unwrap();
    eprintln!("chain: causal {ec:.3e} m, noncausal {en:.3e} m");
    // The issue: the causal method misses the 20 mm move by several mm at its alpha.
    assert!(
        ec > 1e-3 && en < 1e-3 * ec,
        "causal {ec:e}, noncausal {en:e}"
    );
}

#[tokio::test]
async fn the_default_response_has_no_noncausal_fields() {
    let r = post_ok(FF, &example("feedforward-contract.json")).await;
    for key in ["noncausal", "comparison"] {
        assert!(r.get(key).is_none(), "{key}");
    }
    for key in [
        "method",
        "pre_actuation",
        "post_actuation",
        "tail_tolerance",
        "preview",
    ] {
        assert!(r["settings"].get(key).is_none(), "settings.{key}");
    }
}

#[tokio::test]
async fn minimum_phase_noncausal_equals_the_exact_causal_inversion() {
    let mut body = example("feedforward-noncausal-chain.json");
    // Output 0.9 x1 + 0.1 x2: every zero in the left half-plane.
    body["plant"]["output"] = json!([[0.9, 0.1, 0.0]]);
    let nc = post_ok(FF, &body).await;
    assert_eq!(nc["noncausal"]["unstable_zeros"], 0);
    assert_eq!(nc["settings"]["pre_actuation"], 0.0);
    let mut causal = body.clone();
    causal["method"] = json!("causal");
    causal["alpha"] = json!(1.0);
    let c = post_ok(FF, &causal).await;
    let (un, uc) = (&series(&nc["forces"])[0], &series(&c["forces"])[0]);
    assert!(un.len() >= uc.len());
    let scale = amax(uc);
    for (i, (a, b)) in un.iter().zip(uc).enumerate() {
        assert!((a - b).abs() <= 1e-9 * scale, "sample {i}: {a} vs {b}");
    }
    assert_eq!(floats(&nc["t"])[..uc.len()], floats(&c["t"])[..]);
}

#[tokio::test]
async fn refusals_name_the_reason_and_point_at_the_field() {
    let good = example("feedforward-noncausal-chain.json");
    let with = |ptr: &str, value: Value| {
        let mut b = good.clone();
        b[ptr] = value;
        b
    };
    for (body, ptr) in [
        (with("preview", json!(0.0)), "/preview"),
        (with("preview", json!(-1.0)), "/preview"),
        (with("tail_tolerance", json!(0.0)), "/tail_tolerance"),
        (with("tail_tolerance", json!(0.2)), "/tail_tolerance"),
        (with("alpha", json!(0.9)), "/alpha"),
        (with("mode", json!("benchmark")), "/mode"),
    ] {
        assert_points_at(FF, &body, ptr).await;
    }
    // Noncausal settings on a causal request.
    let mut causal = good.clone();
    causal["method"] = json!("causal");
    causal["preview"] = json!(5.0);
    assert_points_at(FF, &causal, "/preview").await;
    // Non-finite numbers do not parse: 400 or 422, never a 200.
    let r = send(
        "POST",
        FF,
        good.to_string()
            .replacen("\"step\"", "\"preview\": 1e999, \"step\"", 1),
        None,
    )
    .await;
    assert!(r.status.is_client_error(), "{}", r.status);

    // Zeros on the imaginary axis (the undamped chain, output 0.9 x1 + 0.1 x2): named.
    let mut undamped = good.clone();
    undamped["plant"]["damping"] = json!(vec![vec![0.0; 3]; 3]);
    undamped["plant"]["output"] = json!([[0.9, 0.1, 0.0]]);
    let r = post(FF, &undamped).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert_eq!(r.pointers(), ["/plant"]);
    assert!(
        r.body.contains("imaginary axis") && r.body.contains('i'),
        "{}",
        r.body
    );

    // The vibratory feeder of Section 6.3: three zeros at the origin (one per reaction mass),
    // named as zeros on the imaginary axis.
    let mut feeder = example("feedforward-feeder.json");
    feeder["method"] = json!("noncausal");
    feeder.as_object_mut().unwrap().remove("alpha");
    let r = post(FF, &feeder).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert_eq!(r.pointers(), ["/plant"]);
    let detail = r.json()["errors"][0]["detail"]
        .as_str()
        .unwrap()
        .to_string();
    let (_, listed) = detail.split_once("imaginary axis ").expect(&detail);
    let zeros: Vec<&str> = listed.split(", ").collect();
    assert_eq!(zeros.len(), 3, "{detail}");
    // Each `re+imi` to six decimals is zero.
    assert!(
        zeros.iter().all(|z| z.chars().all(|c| "0.+-i".contains(c))),
        "{detail}"
    );

    // The crane's load position: M_ID vanishes at alpha = 1 (Eq. 130), refused at the output
    // before any eigenvalue, with the rank; so is a linear plant whose output fixes one of its
    // two unactuated accelerations (M_11 = 2500, M_12 = 49, output 49 z_1 + z_2:
    // M_ID = diag(1 - 49 / 49, 0.44), with a round-off pivot of 1.1e-16 in floating point).
    let mut crane = example("feedforward-crane-circle.json");
    crane["method"] = json!("noncausal");
    crane.as_object_mut().unwrap().remove("alpha");
    let mut coupled = good.clone();
    coupled["plant"]["mass"] = json!([[2500.0, 49.0, 0.0], [49.0, 1.0, 0.0], [0.0, 0.0, 0.44]]);
    coupled["plant"]["output"] = json!([[49.0, 1.0, 0.0]]);
    for (body, rank) in [(crane, "rank 0 of 2"), (coupled, "rank 1 of 2")] {
        let r = post(FF, &body).await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
        assert_eq!(r.pointers(), ["/plant/output"]);
        assert!(
            r.body.contains(rank) && r.body.contains("use method causal"),
            "{}",
            r.body
        );
    }

    // The built-in nonlinear plants: a preview is the linear plants' truncation, and an iteration
    // budget that the iteration cannot meet names itself.
    let mut arm = example("feedforward-arm-30deg.json");
    arm["method"] = json!("noncausal");
    arm["preview"] = json!(0.5);
    let r = post(FF, &arm).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert_eq!(r.pointers(), ["/preview"]);
    arm.as_object_mut().unwrap().remove("preview");
    arm["max_iterations"] = json!(2);
    let r = post(FF, &arm).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert_eq!(r.pointers(), ["/max_iterations"]);
    assert!(
        r.body.contains("did not converge in 2 iterations"),
        "{}",
        r.body
    );
    // A swing the linearisation cannot follow (0.3 m out and back in 0.25 s): the iteration
    // diverges, and the 422 says why at the reference.
    let mut fast = example("feedforward-noncausal-arm-30deg.json");
    fast.as_object_mut().unwrap().remove("compare");
    fast["reference"]["segments"] = json!([
        {"to": [0.3], "duration": 0.25, "law": "poly5"},
        {"dwell": 0.5},
        {"to": [0.0], "duration": 0.25, "law": "poly5"},
        {"dwell": 0.5}
    ]);
    let r = post(FF, &fast).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert_eq!(r.pointers(), ["/reference"]);
    assert!(
        r.body.contains("diverges at iteration") && r.body.contains("method causal"),
        "{}",
        r.body
    );
    // The iteration's fields are the nonlinear plants'.
    let mut lin = good.clone();
    lin["max_iterations"] = json!(5);
    let r = post(FF, &lin).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert_eq!(r.pointers(), ["/max_iterations"]);

    // Spans over the step cap: the pre-actuation the tolerance asks does not fit.
    let config = tiptrack::http::Config {
        max_steps: 50_000,
        ..tiptrack::http::Config::default()
    };
    let r = send_to(
        tiptrack::http::app_with(config),
        "POST",
        FF,
        good.to_string(),
        None,
    )
    .await;
    assert!(r.status.is_client_error(), "{}", r.body);
    assert_eq!(r.pointers(), ["/tail_tolerance"], "{}", r.body);
    assert!(r.body.contains("preview"), "{}", r.body);
}

#[tokio::test]
async fn csv_and_svg_start_at_the_pre_actuation() {
    let body = example("feedforward-noncausal-chain.json");
    let r = post_ok(FF, &body).await;
    let pre = r["settings"]["pre_actuation"].as_f64().unwrap();
    let csv = send("POST", FF, body.to_string(), Some("text/csv")).await;
    assert_eq!(csv.status, StatusCode::OK);
    let mut lines = csv.body.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t_s,forces_0,actuated_0,unactuated_0,unactuated_1,outputs_reference_0,outputs_simulated_0"
    );
    let first: Vec<f64> = lines
        .next()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert!((first[0] + pre).abs() < 1e-9, "{} vs -{pre}", first[0]);
    assert!(
        csv.body.lines().any(|l| l.starts_with("0,")),
        "a row at t = 0"
    );
    assert_eq!(
        csv.body.lines().count(),
        r["t"].as_array().unwrap().len() + 1
    );
    let svg = send("POST", &format!("{FF}?format=svg"), body.to_string(), None).await;
    assert_eq!(svg.status, StatusCode::OK);
    assert!(
        svg.body.contains("reference starts (t = 0)"),
        "the start marker"
    );
    assert!(svg.body.contains("pre-actuation"));
}
