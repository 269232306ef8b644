//! The middleware every request passes, outermost first (see [`super::app_with`]):
//!
//! 1. CORS, only when `TIPTRACK_CORS_ORIGINS` lists origins (answers preflight `OPTIONS`).
//! 2. [`finish`]: security headers on every response (`X-Content-Type-Options: nosniff`, a
//!    `Content-Security-Policy` with `frame-ancestors 'none'`, a stricter one for everything that
//!    is not a page) and problem+json bodies for the router's bare 405s.
//! 3. [`observe`]: metrics by route and status, one log line per request, and the 503s as a
//!    rate-limited warning instead of a line each.
//! 4. [`authorize`]: the optional bearer token (`TIPTRACK_TOKEN`); `/healthz`, `/readyz` and
//!    `/metrics` are exempt.
//! 5. gzip when the client accepts it; the body limit.
//! 6. On the routes only: [`json_only`], 415 for a `POST` whose body is not declared JSON (a
//!    cross-origin "simple" request cannot send `application/json` without a preflight).

use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::http::{header, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::{AppState, Problem};

/// The CSP of HTML pages (the documentation UI): own scripts and styles only, no framing.
pub const PAGE_CSP: &str =
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; \
img-src 'self' data:; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; \
frame-ancestors 'none'";
/// The CSP of everything else (JSON, CSV, SVG): nothing may load or run, no framing.
pub const DATA_CSP: &str = "default-src 'none'; frame-ancestors 'none'";

/// Paths that need no token: probes and the scrape.
pub const OPEN_PATHS: [&str; 3] = ["/healthz", "/readyz", "/metrics"];

/// Security headers on every response; problem+json for the router's empty 405 answers.
pub async fn finish(req: Request, next: Next) -> Response {
    let method = req.method().clone();
    let mut res = next.run(req).await;
    if res.status() == StatusCode::METHOD_NOT_ALLOWED
        && !res.headers().contains_key(header::CONTENT_TYPE)
    {
        // The router adds `Allow` around each route, after this layer; keep it when present.
        let allow = res.headers().get(header::ALLOW).cloned();
        let detail = format!("this path does not accept {method}; see the `Allow` header");
        res = Problem::new(
            StatusCode::METHOD_NOT_ALLOWED,
            "method-not-allowed",
            "Method not allowed",
            detail,
            vec![],
        )
        .into_response();
        if let Some(a) = allow {
            res.headers_mut().insert(header::ALLOW, a);
        }
    }
    let is_page = res
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("text/html"));
    let h = res.headers_mut();
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(if is_page { PAGE_CSP } else { DATA_CSP }),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    res
}

/// Count the request, log it (503s rate-limited at warning level), time nothing else.
pub async fn observe(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let started = Instant::now();
    let endpoint = req
        .extensions()
        .get::<MatchedPath>()
        .map(|p| p.as_str().to_string())
        .unwrap_or_else(|| "unmatched".into());
    let method = req.method().clone();
    let path = req.uri().path().to_string();
    let res = next.run(req).await;
    let status = res.status();
    state
        .metrics
        .request(&endpoint, method.as_str(), status.as_u16());
    let ms = started.elapsed().as_secs_f64() * 1e3;
    if status == StatusCode::SERVICE_UNAVAILABLE {
        if let Some(n) = state.metrics.unavailable() {
            tracing::warn!(
                answered_503 = n,
                last_path = %path,
                "service unavailable (overloaded, past the time limit or shutting down): {n} \
                 request(s) answered 503 since the last warning; see /metrics"
            );
        }
    } else if status.is_server_error() {
        tracing::error!(%method, %path, status = status.as_u16(), ms, "request failed");
    } else {
        tracing::info!(%method, %path, status = status.as_u16(), ms, "request");
    }
    res
}

/// The bearer token, when the service has one.
pub async fn authorize(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let Some(token) = state.config.token.as_deref() else {
        return next.run(req).await;
    };
    if OPEN_PATHS.contains(&req.uri().path()) || req.method() == Method::OPTIONS {
        return next.run(req).await;
    }
    let given = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim);
    if given.is_some_and(|g| constant_time_eq(g.as_bytes(), token.as_bytes())) {
        return next.run(req).await;
    }
    state.metrics.reject("unauthorized");
    let mut res = Problem::new(
        StatusCode::UNAUTHORIZED,
        "unauthorized",
        "Unauthorized",
        "this service needs `Authorization: Bearer <token>`",
        vec![],
    )
    .into_response();
    res.headers_mut().insert(
        header::WWW_AUTHENTICATE,
        HeaderValue::from_static("Bearer realm=\"tiptrack\""),
    );
    res
}

/// 415 for a `POST` whose `Content-Type` is not JSON (`application/json`, or any `+json` type).
/// Applies to the computations (`/v1/...`, all `POST`); a `POST` to a `GET` route stays a 405.
pub async fn json_only(State(state): State<AppState>, req: Request, next: Next) -> Response {
    // Only a route that takes POST computes: a POST to a GET-only route goes on to its 405.
    let computation = req
        .extensions()
        .get::<MatchedPath>()
        .is_some_and(|p| accepts_post(p.as_str()));
    if computation && req.method() == Method::POST {
        let ct = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok());
        if !ct.is_some_and(is_json) {
            state.metrics.reject("unsupported_media_type");
            return Problem::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported-media-type",
                "Unsupported media type",
                format!(
                    "send the request body as `Content-Type: application/json` (got {})",
                    ct.map(|c| format!("`{c}`"))
                        .unwrap_or_else(|| "no Content-Type".into())
                ),
                vec![],
            )
            .into_response();
        }
    }
    next.run(req).await
}

/// Whether the documented route `path` (a route template) takes POST.
fn accepts_post(path: &str) -> bool {
    static POST: std::sync::OnceLock<std::collections::HashSet<String>> =
        std::sync::OnceLock::new();
    POST.get_or_init(|| {
        super::openapi()
            .paths
            .paths
            .into_iter()
            .filter(|(_, item)| item.post.is_some())
            .map(|(p, _)| p)
            .collect()
    })
    .contains(path)
}

/// Whether a media type is JSON: `application/json` or `application/<x>+json`, any parameters.
pub fn is_json(content_type: &str) -> bool {
    let essence = content_type
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    essence == "application/json"
        || (essence.starts_with("application/") && essence.ends_with("+json"))
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_media_types() {
        assert!(is_json("application/json"));
        assert!(is_json("Application/JSON; charset=utf-8"));
        assert!(is_json("application/problem+json"));
        assert!(!is_json("text/plain"));
        assert!(!is_json("application/x-www-form-urlencoded"));
        assert!(!is_json("multipart/form-data; boundary=x"));
        assert!(!is_json(""));
    }

    #[test]
    fn tokens_compare_by_value() {
        assert!(constant_time_eq(b"secret", b"secret"));
        assert!(!constant_time_eq(b"secret", b"secreT"));
        assert!(!constant_time_eq(b"secret", b"secre"));
    }
}
