//! The issue-10 reproducers: inputs whose scale makes the receptance method meaningless are a 422
//! that says why, at the field, before any work; none panics, none runs past its deadline.

use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::support::post;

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
        assert!(took < Duration::from_secs(1), "{uri} {pointer}: {took:?}");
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
