//! The HTTP service: router, OpenAPI document, and the generic handler every endpoint shares.
//!
//! Each endpoint is an [`crate::api::Endpoint`]; its handler here only names it for the OpenAPI
//! document and calls [`compute`], which reads the body (413 past the limit), picks the output
//! format, and runs the computation on the blocking pool under a concurrency limit (503 when all
//! slots are busy) and the request's [`Budget`].

/// One `POST` endpoint: its OpenAPI description (request, JSON/CSV/SVG response, the problem
/// answers every endpoint shares) and its thin handler, which only names the [`Endpoint`] for
/// [`compute`]. `ok` and `invalid` describe the 200 and the 422 answers.
macro_rules! post_endpoint {
    (
        $(#[$doc:meta])*
        $name:ident: $endpoint:ident, $path:tt, tag $tag:tt,
        $request:ident => $response:ident,
        ok $ok:tt,
        invalid $invalid:tt
    ) => {
        $(#[$doc])*
        #[utoipa::path(
            post,
            path = $path,
            tag = $tag,
            params(FormatQuery),
            request_body = $request,
            responses(
                (status = 200, description = $ok, content(
                    ($response = "application/json"),
                    (String = "text/csv"),
                    (String = "image/svg+xml"))),
                (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
                (status = 413, description = "Body over the size limit", body = Problem, content_type = "application/problem+json"),
                (status = 422, description = $invalid, body = Problem, content_type = "application/problem+json"),
                (status = 503, description = "Overloaded or past the time limit", body = Problem, content_type = "application/problem+json"),
            )
        )]
        pub async fn $name(
            state: axum::extract::State<AppState>,
            query: Result<axum::extract::Query<FormatQuery>, axum::extract::rejection::QueryRejection>,
            headers: axum::http::HeaderMap,
            body: Result<axum::body::Bytes, axum::extract::rejection::BytesRejection>,
        ) -> axum::response::Response {
            compute::<$endpoint>(state, query, headers, body).await
        }
    };
}

pub mod common;
pub mod crane;
pub mod csv;
pub mod feedforward;
pub mod problem;
pub mod receptance;
pub mod shapers;

use std::sync::Arc;
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Router;
use serde::Deserialize;
use tokio::sync::Semaphore;
use tower_http::trace::{DefaultMakeSpan, DefaultOnResponse, TraceLayer};
use tracing::Level;
use utoipa::{IntoParams, OpenApi};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use utoipa_swagger_ui::SwaggerUi;

use crate::api::{self, ApiError, Budget, Endpoint, Format, Output};
pub use problem::{FieldError, Problem};

/// Run an endpoint on a raw JSON body: what the CLI calls for `tiptrack run NAME`.
pub type RunFn = fn(&[u8], &Output, &Budget) -> Result<api::Rendered, ApiError>;

/// Every endpoint by name, for the CLI (`tiptrack run crane/plan REQUEST.json`).
#[rustfmt::skip]
pub const ENDPOINTS: &[(&str, RunFn)] = &[
    (crane::PlanEndpoint::NAME, api::run::<crane::PlanEndpoint>),
    (shapers::ShapersEndpoint::NAME, api::run::<shapers::ShapersEndpoint>),
    (crane::ShapeEndpoint::NAME, api::run::<crane::ShapeEndpoint>),
    (crane::CompareEndpoint::NAME, api::run::<crane::CompareEndpoint>),
    (feedforward::FeedforwardEndpoint::NAME, api::run::<feedforward::FeedforwardEndpoint>),
    (feedforward::RobustnessEndpoint::NAME, api::run::<feedforward::RobustnessEndpoint>),
    (receptance::DesignEndpoint::NAME, api::run::<receptance::DesignEndpoint>),
    (receptance::AnalyzeEndpoint::NAME, api::run::<receptance::AnalyzeEndpoint>),
];

/// Service limits.
#[derive(Debug, Clone)]
pub struct Config {
    /// Largest request body [bytes]; larger bodies get 413.
    pub body_limit: usize,
    /// Work units (integration steps) one request may ask for.
    pub max_steps: u64,
    /// Wall-clock limit of one computation.
    pub time_limit: Duration,
    /// Computations running at once; further requests get 503.
    pub max_concurrent: usize,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            body_limit: 8 * 1024 * 1024,
            max_steps: api::DEFAULT_MAX_STEPS,
            time_limit: api::DEFAULT_TIME_LIMIT,
            max_concurrent: 2 * std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(2),
        }
    }
}

/// Shared state of the handlers.
#[derive(Debug, Clone)]
pub struct AppState {
    config: Arc<Config>,
    slots: Arc<Semaphore>,
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "tiptrack",
        description = "Offline trajectory planning for underactuated machines: the point that matters is the one that is not actuated (the swinging load, the flexible tip). Every result that claims to track a path is verified by simulating the true plant; `metrics` says what that simulation measured.\n\nErrors are RFC 9457 `application/problem+json` with a JSON pointer to each field at fault.",
        license(name = "MIT OR Apache-2.0")
    ),
    tags(
        (name = "crane", description = "Overhead crane motion planning (thesis Chapter 7)"),
        (name = "shaping", description = "Input shapers (ZV, ZVD, MZV, EI family) and their sensitivity"),
        (name = "feedforward", description = "Stable-inversion feedforward for underactuated plants (thesis Chapter 6)"),
        (name = "receptance", description = "Receptance-designed feedback gains for systems with time delay (thesis Chapter 3)"),
        (name = "service", description = "Health and documentation")
    ),
    components(schemas(Problem, FieldError))
)]
struct ApiDoc;

fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(healthz))
        .routes(routes!(crane::plan))
        .routes(routes!(shapers::shapers))
        .routes(routes!(crane::shape))
        .routes(routes!(crane::compare))
        .routes(routes!(feedforward::feedforward))
        .routes(routes!(feedforward::robustness))
        .routes(routes!(receptance::design))
        .routes(routes!(receptance::analyze))
}

/// The OpenAPI document (as served at `/openapi.json` and committed as `openapi/openapi.json`).
pub fn openapi() -> utoipa::openapi::OpenApi {
    api_router().split_for_parts().1
}

/// The application with default limits.
pub fn app() -> Router {
    app_with(Config::default())
}

/// The application with the given limits.
pub fn app_with(config: Config) -> Router {
    let state = AppState {
        slots: Arc::new(Semaphore::new(config.max_concurrent)),
        config: Arc::new(config.clone()),
    };
    let (router, doc) = api_router().split_for_parts();
    router
        .merge(SwaggerUi::new("/docs").url("/openapi.json", doc))
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(config.body_limit))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(DefaultMakeSpan::new().level(Level::INFO))
                .on_request(())
                .on_response(DefaultOnResponse::new().level(Level::INFO)),
        )
        .with_state(state)
}

/// Liveness: 200 while the service runs.
#[utoipa::path(get, path = "/healthz", tag = "service", responses((status = 200, description = "The service is up", body = String, example = "ok")))]
async fn healthz() -> &'static str {
    "ok"
}

async fn not_found() -> Response {
    Problem::new(
        StatusCode::NOT_FOUND,
        "not-found",
        "Not found",
        "no such endpoint; see /openapi.json",
        vec![],
    )
    .into_response()
}

/// A response format named by the `format` query parameter.
#[derive(Debug, Clone, Copy, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum FormatParam {
    /// `application/json`.
    Json,
    /// `text/csv`: the point table.
    Csv,
    /// `image/svg+xml`: the plot.
    Svg,
}

/// Output options by query parameter (`format` wins over the `Accept` header). See
/// `docs/api.md` for the CSV conventions and the verdict headers.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct FormatQuery {
    /// `json` (default), `csv` or `svg`; the `Accept` header (`text/csv`, `image/svg+xml`) works too.
    #[param(inline)]
    pub format: Option<FormatParam>,
    /// `true`: refuse (422 `outside-limits`) a result that misses its limits instead of answering
    /// 200 with `Tiptrack-Within-Limits: false`.
    pub strict: Option<String>,
    /// CSV: `all` (default) or `command` (only what a controller executes: time and platform
    /// position, velocity, acceleration).
    pub columns: Option<String>,
    /// CSV: `si` (default: m, rad) or `mm` (millimetres and degrees); the header names the unit.
    pub units: Option<String>,
    /// CSV: digits after the decimal point, 0 to 17; default the shortest round-trip form.
    pub precision: Option<String>,
}

fn negotiate(query: &FormatQuery, headers: &HeaderMap) -> Result<Format, ApiError> {
    if let Some(f) = query.format {
        return Ok(match f {
            FormatParam::Json => Format::Json,
            FormatParam::Csv => Format::Csv,
            FormatParam::Svg => Format::Svg,
        });
    }
    let accept = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    Ok(if accept.contains("text/csv") {
        Format::Csv
    } else if accept.contains("image/svg+xml") {
        Format::Svg
    } else {
        Format::Json
    })
}

/// The verdict as response headers: `Tiptrack-Within-Limits`, `Tiptrack-Max-Tracking-Error` (m),
/// `Tiptrack-Violations` and `Tiptrack-Warnings` (comma-separated; absent when empty).
pub fn verdict_headers(headers: &mut HeaderMap, v: &api::Verdict) {
    let mut put = |name: &'static str, value: String| {
        if let Ok(value) = axum::http::HeaderValue::from_str(&value) {
            headers.insert(name, value);
        }
    };
    put(WITHIN_LIMITS, v.within_limits.to_string());
    if let Some(e) = v.max_tracking_error {
        put(MAX_TRACKING_ERROR, csv::number(e));
    }
    if !v.violations.is_empty() {
        put(VIOLATIONS, v.violations.join(", "));
    }
    if !v.warnings.is_empty() {
        // Header values are visible ASCII: keep each warning to that.
        let ascii: Vec<String> = v
            .warnings
            .iter()
            .map(|w| {
                w.chars()
                    .map(|c| {
                        if c.is_ascii_graphic() || c == ' ' {
                            c
                        } else {
                            '?'
                        }
                    })
                    .collect()
            })
            .collect();
        put(WARNINGS, ascii.join("; "));
    }
}

/// Verdict header: `true` or `false`.
pub const WITHIN_LIMITS: &str = "tiptrack-within-limits";
/// Verdict header: the largest tracking error measured (m).
pub const MAX_TRACKING_ERROR: &str = "tiptrack-max-tracking-error";
/// Verdict header: the limits missed.
pub const VIOLATIONS: &str = "tiptrack-violations";
/// Verdict header: warnings (aliasing at the output step, ...).
pub const WARNINGS: &str = "tiptrack-warnings";

/// The generic handler: body limit, format, concurrency limit, computation off the async runtime.
pub async fn compute<E: Endpoint>(
    State(state): State<AppState>,
    query: Result<Query<FormatQuery>, axum::extract::rejection::QueryRejection>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    let body = match body {
        Ok(b) => b,
        Err(rejection) => {
            let status = rejection.status();
            let problem = if status == StatusCode::PAYLOAD_TOO_LARGE {
                Problem::new(
                    status,
                    "body-too-large",
                    "Request body too large",
                    format!(
                        "the request body exceeds the limit of {} bytes",
                        state.config.body_limit
                    ),
                    vec![],
                )
            } else {
                Problem::new(
                    status,
                    "bad-body",
                    "Unreadable request body",
                    rejection.body_text(),
                    vec![],
                )
            };
            return problem.into_response();
        }
    };
    let output = match query
        .map_err(|e| ApiError::invalid("", e.body_text()))
        .and_then(|Query(q)| {
            let format = negotiate(&q, &headers)?;
            Output::parse(
                format,
                q.columns.as_deref(),
                q.units.as_deref(),
                q.precision.as_deref(),
                q.strict.as_deref(),
            )
            .map_err(|e| ApiError::invalid("", e))
        }) {
        Ok(o) => o,
        Err(e) => return e.into_response(),
    };
    let Ok(permit) = state.slots.clone().try_acquire_owned() else {
        return Problem::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "overloaded",
            "Service overloaded",
            "all computation slots are busy; retry shortly",
            vec![],
        )
        .into_response();
    };
    let budget = Budget::new(state.config.max_steps, state.config.time_limit);
    let result = tokio::task::spawn_blocking(move || {
        let _permit = permit;
        api::run::<E>(&body, &output, &budget)
    })
    .await;
    match result {
        Ok(Ok(rendered)) => {
            let mut response =
                ([(header::CONTENT_TYPE, rendered.media_type)], rendered.body).into_response();
            if let Some(v) = &rendered.verdict {
                verdict_headers(response.headers_mut(), v);
            }
            response
        }
        Ok(Err(e)) => e.into_response(),
        Err(join) => {
            ApiError::Internal(format!("{} computation failed: {join}", E::NAME)).into_response()
        }
    }
}
