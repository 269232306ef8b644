//! The browser playground at `GET /` (one page, its script and style, all embedded in the
//! binary) and the example requests it offers: `GET /v1/examples` and `GET /v1/examples/{name}`,
//! embedded at build time from `examples/*.json` (see `build.rs`).

use axum::extract::Path;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use super::Problem;

/// The page.
const INDEX_HTML: &str = include_str!("index.html");
/// Its script, served at `/playground/app.js`.
const APP_JS: &str = include_str!("app.js");
/// Its jobs script (progress bar and Cancel of long computations), at `/playground/jobs.js`.
const JOBS_JS: &str = include_str!("jobs.js");
/// Its style, served at `/playground/style.css`.
const STYLE_CSS: &str = include_str!("style.css");

/// Every file of `examples/` as (file name, contents), sorted by name.
pub const EXAMPLES: &[(&str, &str)] = include!(concat!(env!("OUT_DIR"), "/examples.rs"));

/// File-name prefixes and the endpoint each one names, longest first where one prefix starts
/// another (`feedforward-robustness-merge-` before `feedforward-robustness-` before `feedforward-`).
pub const PREFIXES: &[(&str, &str)] = &[
    ("crane-plan-", "crane/plan"),
    ("crane-shape-", "crane/shape"),
    ("crane-compare-", "crane/compare"),
    ("shapers-", "shapers"),
    (
        "feedforward-robustness-merge-",
        "feedforward/robustness/merge",
    ),
    ("feedforward-robustness-", "feedforward/robustness"),
    ("feedforward-", "feedforward"),
    ("receptance-design-", "receptance/design"),
    ("receptance-analyze-", "receptance/analyze"),
    ("mpc-design-", "mpc/design"),
    ("mpc-simulate-", "mpc/simulate"),
    ("cspr-simulate-", "cspr/simulate"),
];

/// The endpoint an example's file name names (`crane-plan-x.json` is `crane/plan`), or `None`.
pub fn endpoint_of(file_name: &str) -> Option<&'static str> {
    let stem = file_name.strip_suffix(".json")?;
    PREFIXES
        .iter()
        .find(|(prefix, _)| stem.starts_with(prefix) && stem.len() > prefix.len())
        .map(|(_, endpoint)| *endpoint)
}

/// One example request.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub(crate) struct ExampleInfo {
    /// File name, e.g. `crane-plan-test1-circle-8s.json`; `GET /v1/examples/{name}` returns it.
    pub name: String,
    /// The endpoint it is a request for, e.g. `crane/plan` (`POST /v1/crane/plan`).
    pub endpoint: String,
}

/// The playground page.
pub async fn index() -> Response {
    (
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        INDEX_HTML,
    )
        .into_response()
}

/// The playground's script.
pub(crate) async fn app_js() -> Response {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        APP_JS,
    )
        .into_response()
}

/// The playground's jobs script.
pub(crate) async fn jobs_js() -> Response {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        JOBS_JS,
    )
        .into_response()
}

/// The playground's style.
pub(crate) async fn style_css() -> Response {
    (
        [(header::CONTENT_TYPE, "text/css; charset=utf-8")],
        STYLE_CSS,
    )
        .into_response()
}

/// The example requests shipped with the service, each with the endpoint it is for.
#[utoipa::path(get, path = "/v1/examples", tag = "service", responses(
    (status = 200, description = "Every example request, by file name", body = Vec<ExampleInfo>)))]
pub(crate) async fn list_examples() -> Response {
    let list: Vec<ExampleInfo> = EXAMPLES
        .iter()
        .filter_map(|(name, _)| {
            endpoint_of(name).map(|e| ExampleInfo {
                name: (*name).to_string(),
                endpoint: e.to_string(),
            })
        })
        .collect();
    axum::Json(list).into_response()
}

/// One example request, exactly as in `examples/`.
#[utoipa::path(get, path = "/v1/examples/{name}", tag = "service",
    params(("name" = String, Path, description = "File name from `GET /v1/examples`")),
    responses(
        (status = 200, description = "The request body", body = Object, content_type = "application/json"),
        (status = 404, description = "No such example", body = Problem, content_type = "application/problem+json")))]
pub(crate) async fn get_example(Path(name): Path<String>) -> Response {
    match EXAMPLES.iter().find(|(n, _)| *n == name) {
        Some((_, body)) => ([(header::CONTENT_TYPE, "application/json")], *body).into_response(),
        None => Problem::new(
            StatusCode::NOT_FOUND,
            "not-found",
            "No such example",
            format!("no example named `{name}`; see /v1/examples"),
            vec![],
        )
        .into_response(),
    }
}
