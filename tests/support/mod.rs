//! Requests through `tiptrack::http::app()` with `tower::ServiceExt::oneshot`, no socket.
#![allow(dead_code)]

pub mod independent_crane;
pub mod independent_linear;
pub mod json;
pub mod process;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use serde_json::Value;
use tower::ServiceExt;

/// A response: status, content type and body.
pub struct Reply {
    pub status: StatusCode,
    pub content_type: String,
    pub body: String,
    pub headers: axum::http::HeaderMap,
}

impl Reply {
    /// The body as JSON.
    pub fn json(&self) -> Value {
        serde_json::from_str(&self.body).unwrap_or_else(|e| {
            panic!("not JSON ({e}): {}", &self.body[..self.body.len().min(400)])
        })
    }

    /// The pointers of a problem+json body.
    pub fn pointers(&self) -> Vec<String> {
        assert_eq!(
            self.content_type, "application/problem+json",
            "body: {}",
            self.body
        );
        self.json()["errors"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["pointer"].as_str().unwrap().to_string())
            .collect()
    }
}

/// Send a request with a raw body to the default app.
pub async fn send(method: &str, uri: &str, body: impl Into<Body>, accept: Option<&str>) -> Reply {
    send_to(tiptrack::http::app(), method, uri, body, accept).await
}

/// Send a request to a given app.
pub async fn send_to(
    app: axum::Router,
    method: &str,
    uri: &str,
    body: impl Into<Body>,
    accept: Option<&str>,
) -> Reply {
    let accept: Vec<(&str, &str)> = accept.map(|a| ("accept", a)).into_iter().collect();
    send_with(app, method, uri, body, &accept).await
}

/// Send a JSON request with further `headers` to a given app.
pub async fn send_with(
    app: axum::Router,
    method: &str,
    uri: &str,
    body: impl Into<Body>,
    headers: &[(&str, &str)],
) -> Reply {
    let mut req = Request::builder()
        .method(method)
        .uri(uri)
        .header("content-type", "application/json");
    for (name, value) in headers {
        req = req.header(*name, *value);
    }
    let res = app.oneshot(req.body(body.into()).unwrap()).await.unwrap();
    let status = res.status();
    let content_type = res
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    let headers = res.headers().clone();
    let bytes = res.into_body().collect().await.unwrap().to_bytes();
    Reply {
        status,
        content_type,
        headers,
        body: String::from_utf8_lossy(&bytes).into_owned(),
    }
}

/// POST a JSON value.
pub async fn post(uri: &str, body: &Value) -> Reply {
    send("POST", uri, body.to_string(), None).await
}

/// POST a JSON value from a synchronous test (proptest, plain `#[test]`), on a runtime of its own.
pub fn post_blocking(uri: &str, body: &Value) -> Reply {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
        .block_on(post(uri, body))
}

/// Assert a 200: the body as JSON (the failure message shows the start of the body).
pub fn ok(r: &Reply) -> Value {
    assert_eq!(
        r.status,
        StatusCode::OK,
        "{}",
        &r.body[..r.body.len().min(800)]
    );
    r.json()
}

/// POST a JSON value that must be answered with 200: the body as JSON.
pub async fn post_ok(uri: &str, body: &Value) -> Value {
    ok(&post(uri, body).await)
}

/// An example request from `examples/`.
pub fn example(name: &str) -> Value {
    let path = format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}")))
        .unwrap()
}

/// Assert a 422 whose errors point at `pointer`.
pub async fn assert_points_at(uri: &str, body: &Value, pointer: &str) {
    let r = post(uri, body).await;
    assert_eq!(
        r.status,
        StatusCode::UNPROCESSABLE_ENTITY,
        "{pointer}: {}",
        r.body
    );
    let ptrs = r.pointers();
    assert!(
        ptrs.iter().any(|p| p == pointer),
        "expected a pointer {pointer}, got {ptrs:?}: {}",
        r.body
    );
}
