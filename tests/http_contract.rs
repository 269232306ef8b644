use axum::http::StatusCode;
use serde_json::json;

use crate::support::*;

#[tokio::test]
async fn healthz_answers_ok() {
    let r = send("GET", "/healthz", "", None).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body, "ok");
}

#[tokio::test]
async fn openapi_is_served_and_the_committed_copy_is_current() {
    let r = send("GET", "/openapi.json", "", None).await;
    assert_eq!(r.status, StatusCode::OK);
    let served = r.json();
    assert_eq!(served["openapi"].as_str().unwrap().get(..3), Some("3.1"));
    let generated = tiptrack::http::openapi().to_pretty_json().unwrap();
    let path = format!("{}/openapi/openapi.json", env!("CARGO_MANIFEST_DIR"));
    if std::env::var_os("UPDATE_OPENAPI").is_some() {
        std::fs::write(&path, format!("{generated}\n")).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed.trim_end() == generated.trim_end(),
        "openapi/openapi.json is stale: regenerate it with `cargo run -- openapi > openapi/openapi.json` (or UPDATE_OPENAPI=1 cargo test)"
    );
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&committed).unwrap(),
        served
    );
    for (name, _) in tiptrack::http::ENDPOINTS {
        assert!(
            served["paths"][format!("/v1/{name}")]["post"].is_object(),
            "{name} is not documented"
        );
    }
}

#[tokio::test]
async fn swagger_ui_is_served() {
    let r = send("GET", "/docs/", "", None).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(
        r.body.contains("swagger"),
        "{}",
        &r.body[..r.body.len().min(200)]
    );
}

#[tokio::test]
async fn unknown_paths_are_problem_json_404() {
    let r = send("POST", "/v1/nothing", "{}", None).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);
    assert_eq!(r.content_type, "application/problem+json");
}

#[tokio::test]
async fn malformed_json_is_400_with_problem_json() {
    for body in [
        "{",
        "not json",
        "{\"crane\": }",
        "",
        "{\"crane\": {\"cable_length\": 1.0,",
        // A type error first, a syntax error later: still malformed, not a 422.
        "{\"crane\": 1",
        "{\"crane\": \"x\", ]",
    ] {
        let r = send("POST", "/v1/crane/plan", body, None).await;
        assert_eq!(r.status, StatusCode::BAD_REQUEST, "{body:?}: {}", r.body);
        assert_eq!(r.content_type, "application/problem+json");
        assert_eq!(r.json()["status"], 400);
    }
}

#[tokio::test]
async fn trailing_garbage_is_rejected() {
    let mut s = example("crane-plan-test1-circle-8s.json").to_string();
    s.push_str(" {}");
    let r = send("POST", "/v1/crane/plan", s, None).await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST, "{}", r.body);
}

#[tokio::test]
async fn numbers_outside_f64_are_rejected_not_turned_into_infinity() {
    let s = example("crane-plan-test1-circle-8s.json")
        .to_string()
        .replace("0.9624", "1e999");
    let r = send("POST", "/v1/crane/plan", s, None).await;
    assert!(r.status.is_client_error(), "{}", r.body);
    assert_eq!(r.content_type, "application/problem+json");
}

#[tokio::test]
async fn body_over_the_limit_is_413_problem_json() {
    let app = tiptrack::http::app_with(tiptrack::http::Config {
        body_limit: 1024,
        ..Default::default()
    });
    let big = format!("{{\"pad\": \"{}\"}}", "x".repeat(4096));
    let r = send_to(app, "POST", "/v1/crane/plan", big, None).await;
    assert_eq!(r.status, StatusCode::PAYLOAD_TOO_LARGE, "{}", r.body);
    assert_eq!(r.content_type, "application/problem+json");
}

#[tokio::test]
async fn unknown_format_is_rejected() {
    let body = example("crane-plan-test1-circle-8s.json").to_string();
    let r = send("POST", "/v1/crane/plan?format=xlsx", body, None).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
}

#[tokio::test]
async fn a_request_over_the_step_cap_is_422_stating_the_limit() {
    let app = tiptrack::http::app_with(tiptrack::http::Config {
        max_steps: 10_000,
        ..Default::default()
    });
    let body = example("crane-plan-test1-circle-8s.json").to_string();
    let r = send_to(app, "POST", "/v1/crane/plan", body, None).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert!(
        r.json()["detail"].as_str().unwrap().contains("10000"),
        "{}",
        r.body
    );
}

#[tokio::test]
async fn past_the_time_limit_is_503() {
    let app = tiptrack::http::app_with(tiptrack::http::Config {
        time_limit: std::time::Duration::from_nanos(1),
        ..Default::default()
    });
    let body = example("crane-plan-test1-circle-8s.json").to_string();
    let r = send_to(app, "POST", "/v1/crane/plan", body, None).await;
    assert_eq!(r.status, StatusCode::SERVICE_UNAVAILABLE, "{}", r.body);
    assert_eq!(r.content_type, "application/problem+json");
}

#[tokio::test]
async fn wrong_types_and_unknown_fields_point_at_the_field() {
    let mut body = example("crane-plan-test1-circle-8s.json");
    body["crane"]["cable_length"] = json!("long");
    assert_points_at("/v1/crane/plan", &body, "/crane/cable_length").await;
    let mut body = example("crane-plan-test1-circle-8s.json");
    body["crane"]["cable_lenght"] = json!(1.0);
    let r = post("/v1/crane/plan", &body).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert!(r.body.contains("cable_lenght"), "{}", r.body);
}
