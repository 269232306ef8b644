//! The issue-10 reproducers: inputs whose scale makes the receptance method meaningless are a 422
//! that says why, at the field, before any work; none panics, none runs past its deadline.

use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::support::{post, send_to};

fn example(name: &str) -> Value {
    let text =
        std::fs::read_to_string(format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn with(mut v: Value, pointer: &str, value: Value) -> Value {
    *v.pointer_mut(pointer).unwrap() = value;
    v
}

#[tokio::test]
async fn out_of_scale_receptance_inputs_are_422_at_the_field_and_fast() {
    let analyze = example("receptance-analyze-test1-thesis-gains.json");
    let design = example("receptance-design-test1.json");
    let cases = [
        (
            "/v1/receptance/analyze",
            with(analyze.clone(), "/delays/velocity", json!(1e6)),
            "/delays/velocity",
        ),
        (
            "/v1/receptance/analyze",
            with(analyze.clone(), "/delays/velocity", json!(1e9)),
            "/delays/velocity",
        ),
        (
            "/v1/receptance/analyze",
            with(analyze.clone(), "/delays/velocity", json!(1e308)),
            "/delays/velocity",
        ),
        (
            "/v1/receptance/analyze",
            with(analyze.clone(), "/delays/displacement", json!(1e7)),
            "/delays/displacement",
        ),
        (
            "/v1/receptance/analyze",
            with(analyze.clone(), "/system/stiffness/0/0", json!(1e300)),
            "/system/stiffness/0/0",
        ),
        (
            "/v1/receptance/analyze",
            with(analyze.clone(), "/system/input/1", json!(1e300)),
            "/system/input/1",
        ),
        (
            "/v1/receptance/design",
            with(design.clone(), "/delays/velocity", json!(1e9)),
            "/delays/velocity",
        ),
        (
            "/v1/receptance/design",
            with(design.clone(), "/system/stiffness/0/0", json!(1e300)),
            "/system/stiffness/0/0",
        ),
    ];
    for (uri, body, pointer) in cases {
        let t0 = Instant::now();
        let r = post(uri, &body).await;
        let took = t0.elapsed();
        assert_eq!(r.status, 422, "{uri} {pointer}: {}", r.body);
        assert!(
            r.pointers().iter().any(|p| p == pointer),
            "{uri}: {:?} {}",
            r.pointers(),
            r.body
        );
        // A validation answers in microseconds; 2 s is a loaded machine's scheduling, and below
        // the 2.8 s that the analysis of a 1e6 s delay took before issue 10 (1e7: 14-17 s).
        assert!(took < Duration::from_secs(2), "{uri} {pointer}: {took:?}");
        let detail = r.json()["detail"].as_str().unwrap_or("").to_string();
        assert!(
            detail.contains("scale") || detail.contains("beyond") || detail.contains("meaningless"),
            "the answer says why: {detail}"
        );
    }
    // The thesis's own delays still compute.
    let r = post("/v1/receptance/analyze", &analyze).await;
    assert_eq!(r.status, 200, "{}", r.body);
}

/// A 20-coordinate chain under the thesis's delays: its spectrum at the default collocation
/// degree would be one eigenvalue problem of 1640 states (half a minute that no deadline can cut),
/// so it is a 422 at the degree that says what fits; at that degree the analysis computes.
#[tokio::test]
async fn a_spectrum_too_large_to_compute_in_one_piece_is_refused_at_the_degree() {
    let n = 20;
    let matrix = |f: &dyn Fn(usize, usize) -> f64| -> Value {
        json!((0..n)
            .map(|i| (0..n).map(|j| f(i, j)).collect::<Vec<f64>>())
            .collect::<Vec<_>>())
    };
    let mut body = example("receptance-analyze-test1-thesis-gains.json");
    body["system"] = json!({
        "mass": matrix(&|i, j| if i == j { 1.0 } else { 0.0 }),
        "damping": matrix(&|i, j| if i == j { 0.1 } else { 0.0 }),
        "stiffness": matrix(&|i, j| match i.abs_diff(j) { 0 => 2.0, 1 => -1.0, _ => 0.0 }),
        "input": (0..n).map(|i| if i == 0 { 1.0 } else { 0.0 }).collect::<Vec<f64>>(),
    });
    body["gains"] = json!({"velocity": vec![0.0; n], "displacement": vec![0.0; n]});
    body.as_object_mut().unwrap().remove("impulse");
    body.as_object_mut().unwrap().remove("spectrum");
    let t0 = Instant::now();
    let r = post("/v1/receptance/analyze", &body).await;
    assert_eq!(r.status, 422, "{}", r.body);
    assert_eq!(r.pointers(), ["/spectrum/collocation_degree"], "{}", r.body);
    // Before any work: the eigenvalue problem itself would take half a minute.
    assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    assert!(
        r.body.contains("1640 rows") && r.body.contains("at most 24"),
        "the answer says why and what fits: {}",
        r.body
    );
    // The degree it names is accepted. It computes for seconds: a time limit of minutes, not the
    // default 20 s, which a loaded machine passed (measured at a load average of 26).
    body["spectrum"] = json!({"collocation_degree": 24});
    let app = tiptrack::http::app_with(tiptrack::http::Config {
        time_limit: Duration::from_secs(300),
        ..tiptrack::http::Config::default()
    });
    let r = send_to(
        app,
        "POST",
        "/v1/receptance/analyze",
        body.to_string(),
        None,
    )
    .await;
    assert_eq!(r.status, 200, "{}", r.body);
}

/// Issue 10: a circle radius of 1e308 was reported at `/beta` as a divergence. Lengths beyond
/// any crane are refused at the field that holds them.
#[tokio::test]
async fn out_of_scale_path_lengths_are_422_at_the_length() {
    let plan = example("crane-plan-test1-circle-8s.json");
    for (pointer, value) in [
        ("/path/radius", json!(1e308)),
        ("/path/radius", json!(2e6)),
        ("/path/center/1", json!(-1e300)),
    ] {
        let r = post("/v1/crane/plan", &with(plan.clone(), pointer, value)).await;
        assert_eq!(r.status, 422, "{pointer}: {}", r.body);
        assert_eq!(r.pointers(), [pointer], "{}", r.body);
        assert!(r.body.contains("beyond the scale"), "{}", r.body);
    }
}
