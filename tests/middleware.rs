//! The middleware through the router, no socket: 415, problem+json 405, security headers,
//! `/readyz`, `/metrics`, gzip.

use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use tower::ServiceExt;

async fn call(req: Request<Body>) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
    let res = tiptrack::http::app().oneshot(req).await.unwrap();
    let (parts, body) = res.into_parts();
    let bytes = body.collect().await.unwrap().to_bytes().to_vec();
    (parts.status, parts.headers, bytes)
}

fn example(name: &str) -> String {
    std::fs::read_to_string(format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

#[tokio::test]
async fn a_post_that_is_not_declared_json_is_415_before_any_work() {
    for ct in [
        Some("text/plain"),
        Some("application/x-www-form-urlencoded"),
        None,
    ] {
        let mut req = Request::post("/v1/shapers");
        if let Some(ct) = ct {
            req = req.header("content-type", ct);
        }
        let (status, headers, body) = call(
            req.body(Body::from(example("shapers-zv-crane.json")))
                .unwrap(),
        )
        .await;
        assert_eq!(status, StatusCode::UNSUPPORTED_MEDIA_TYPE, "{ct:?}");
        assert_eq!(headers["content-type"], "application/problem+json");
        let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(v["status"], 415);
    }
    let (status, _, _) = call(
        Request::post("/v1/shapers")
            .header("content-type", "application/json; charset=utf-8")
            .body(Body::from(example("shapers-zv-crane.json")))
            .unwrap(),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
}

#[tokio::test]
async fn a_wrong_method_is_a_problem_json_405_with_allow() {
    for method in ["GET", "PUT", "DELETE", "OPTIONS"] {
        let (status, headers, body) = call(
            Request::builder()
                .method(method)
                .uri("/v1/crane/plan")
                .body(Body::empty())
                .unwrap(),
        )
        .await;
        assert_eq!(status, StatusCode::METHOD_NOT_ALLOWED, "{method}");
        assert_eq!(headers["content-type"], "application/problem+json");
        assert!(headers["allow"].to_str().unwrap().contains("POST"));
        let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(v["status"], 405);
    }
    // A POST to a GET-only route is a 405 too, whatever its Content-Type (not a 415: the route
    // takes no body at all).
    for uri in ["/v1/examples", "/v1/examples/shapers-zv-crane", "/healthz"] {
        let (status, headers, _) = call(
            Request::builder()
                .method("POST")
                .uri(uri)
                .body(Body::empty())
                .unwrap(),
        )
        .await;
        assert_eq!(status, StatusCode::METHOD_NOT_ALLOWED, "POST {uri}");
        assert_eq!(headers["content-type"], "application/problem+json");
        assert!(headers["allow"].to_str().unwrap().contains("GET"), "{uri}");
    }
}

#[tokio::test]
async fn every_response_carries_the_security_headers() {
    for (uri, page) in [("/healthz", false), ("/nope", false), ("/docs/", true)] {
        let (_, headers, _) = call(Request::get(uri).body(Body::empty()).unwrap()).await;
        assert_eq!(headers["x-content-type-options"], "nosniff", "{uri}");
        let csp = headers["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("frame-ancestors 'none'"), "{uri}: {csp}");
        assert_eq!(csp.contains("script-src 'self'"), page, "{uri}: {csp}");
    }
}

#[tokio::test]
async fn readyz_and_metrics_answer() {
    let (status, _, body) = call(Request::get("/readyz").body(Body::empty()).unwrap()).await;
    assert_eq!(status, StatusCode::OK);
    let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(v["ready"], true);
    assert_eq!(v["slots_in_use"], 0);
    let (status, headers, body) = call(Request::get("/metrics").body(Body::empty()).unwrap()).await;
    assert_eq!(status, StatusCode::OK);
    assert!(headers["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/plain; version=0.0.4"));
    let text = String::from_utf8(body).unwrap();
    assert!(text.contains("# TYPE tiptrack_slots_in_use gauge"));
    assert!(text.contains("tiptrack_ready 1"));
}

#[tokio::test]
async fn readyz_is_503_while_every_slot_is_busy() {
    use tiptrack::http::{app_with_state, AppState, Config, Running};
    let config = Config {
        max_concurrent: 1,
        ..Config::default()
    };
    let state = AppState::new(config, Running::new());
    let app = app_with_state(state);
    // A computation of about a second holds the only slot.
    let mut plan: serde_json::Value =
        serde_json::from_str(&example("crane-plan-test1-circle-8s.json")).unwrap();
    plan["timing"]["duration"] = serde_json::json!(400.0);
    plan["output_step"] = serde_json::json!(1.0);
    let busy = tokio::spawn(
        app.clone().oneshot(
            Request::post("/v1/crane/plan")
                .header("content-type", "application/json")
                .body(Body::from(plan.to_string()))
                .unwrap(),
        ),
    );
    let mut saw_busy = false;
    let t0 = std::time::Instant::now();
    // Until the plan holds the slot (waited for: on a loaded machine it may take a while to start).
    while t0.elapsed() < std::time::Duration::from_secs(10) {
        let res = app
            .clone()
            .oneshot(Request::get("/readyz").body(Body::empty()).unwrap())
            .await
            .unwrap();
        if res.status() == StatusCode::SERVICE_UNAVAILABLE {
            saw_busy = true;
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
    assert!(
        saw_busy,
        "readyz must say not ready while the one slot is busy"
    );
    let res = busy.await.unwrap().unwrap();
    assert_eq!(res.status(), StatusCode::OK);
    let res = app
        .oneshot(Request::get("/readyz").body(Body::empty()).unwrap())
        .await
        .unwrap();
    assert_eq!(res.status(), StatusCode::OK);
}

#[tokio::test]
async fn responses_are_gzipped_when_asked() {
    let (status, headers, body) = call(
        Request::post("/v1/crane/plan")
            .header("content-type", "application/json")
            .header("accept-encoding", "gzip")
            .body(Body::from(example("crane-plan-test1-circle-8s.json")))
            .unwrap(),
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(headers["content-encoding"], "gzip");
    let mut plain = Vec::new();
    std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&body[..]), &mut plain).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&plain).unwrap();
    assert!(v.is_object());
    assert!(
        plain.len() > 2 * body.len(),
        "{} -> {}",
        plain.len(),
        body.len()
    );
}

/// An endpoint that ignores its `Cancel` (what a solver loop without checks would do).
struct Stuck;

#[derive(serde::Deserialize)]
struct StuckRequest {
    seconds: f64,
}

impl tiptrack::contract::Endpoint for Stuck {
    const NAME: &'static str = "test/stuck";
    type Request = StuckRequest;
    type Response = serde_json::Value;

    fn compute(
        req: StuckRequest,
        _budget: &tiptrack::contract::Budget,
    ) -> Result<serde_json::Value, tiptrack::contract::ApiError> {
        std::thread::sleep(std::time::Duration::from_secs_f64(req.seconds));
        Ok(serde_json::json!({}))
    }
}

#[tokio::test]
async fn a_computation_that_ignores_its_deadline_is_answered_503_and_counted_wedged() {
    use std::time::{Duration, Instant};
    use tiptrack::http::{compute, AppState, Config, Running, WEDGED_MARGIN};
    let config = Config {
        time_limit: Duration::from_millis(200),
        max_concurrent: 1,
        ..Config::default()
    };
    let state = AppState::new(config, Running::new());
    let running = state.running().clone();
    let app = axum::Router::new()
        .route("/stuck", axum::routing::post(compute::<Stuck>))
        .with_state(state);
    let t0 = Instant::now();
    let res = app
        .clone()
        .oneshot(
            Request::post("/stuck")
                .header("content-type", "application/json")
                .body(Body::from(r#"{"seconds": 5.0}"#))
                .unwrap(),
        )
        .await
        .unwrap();
    let took = t0.elapsed();
    assert_eq!(res.status(), StatusCode::SERVICE_UNAVAILABLE);
    // The handler's answer comes 0.5 s past the 0.2 s limit; the margin is a loaded machine's
    // scheduling, well below the 5 s after which the computation itself would answer.
    assert!(took < Duration::from_secs(3), "answered after {took:?}");
    // The computation still holds its slot, and is reported wedged past the margin.
    assert_eq!(running.len(), 1);
    tokio::time::sleep(Duration::from_millis(200) + WEDGED_MARGIN + Duration::from_millis(200))
        .await;
    assert_eq!(running.wedged(WEDGED_MARGIN), 1);
    // Another request meanwhile is refused at once: the one slot is held.
    let res = app
        .oneshot(
            Request::post("/stuck")
                .header("content-type", "application/json")
                .body(Body::from(r#"{"seconds": 0.0}"#))
                .unwrap(),
        )
        .await
        .unwrap();
    assert_eq!(res.status(), StatusCode::SERVICE_UNAVAILABLE);
    // Once it ends, the registry is empty again.
    let t1 = Instant::now();
    while !running.is_empty() && t1.elapsed() < Duration::from_secs(15) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(running.is_empty());
}
