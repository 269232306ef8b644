//! The HTTP service: router, OpenAPI document, and the generic handler every endpoint shares.
//!
//! Each endpoint is an [`crate::contract::Endpoint`]; its handler here only names it for the OpenAPI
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
            params(FormatQuery, $crate::http::jobs::PreferHeader),
            request_body = $request,
            responses(
                (status = 200, description = $ok, content(
                    ($response = "application/json"),
                    (String = "text/csv"),
                    (String = "image/svg+xml"))),
                (status = 202, description = "Accepted as a job (`Prefer: respond-async`): poll `Location`", body = $crate::http::jobs::JobResource,
                    headers(("Location" = String, description = "The job, `/v1/jobs/{id}`"),
                            ("Preference-Applied" = String, description = "`respond-async`"))),
                (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
                (status = 401, description = "Missing or wrong bearer token (only when the service has one)", body = Problem, content_type = "application/problem+json"),
                (status = 413, description = "Body over the size limit", body = Problem, content_type = "application/problem+json"),
                (status = 406, description = "The representation asked for (`format` or `Accept`) is not one this endpoint offers", body = Problem, content_type = "application/problem+json"),
                (status = 415, description = "The body is not declared `application/json`", body = Problem, content_type = "application/problem+json"),
                (status = 422, description = $invalid, body = Problem, content_type = "application/problem+json"),
                (status = 503, description = "Overloaded, past the time limit, or (with `Prefer: respond-async`) too many jobs", body = Problem, content_type = "application/problem+json"),
            )
        )]
        pub(crate) async fn $name(
            state: axum::extract::State<AppState>,
            query: Result<axum::extract::Query<FormatQuery>, axum::extract::rejection::QueryRejection>,
            headers: axum::http::HeaderMap,
            body: Result<axum::body::Bytes, axum::extract::rejection::BytesRejection>,
        ) -> axum::response::Response {
            compute::<$endpoint>(state, query, headers, body).await
        }
    };
}

pub(crate) mod common;
pub mod crane;
pub(crate) mod cspr;
pub mod csv;
pub mod feedforward;
pub mod jobs;
pub mod metrics;
pub(crate) mod middleware;
pub(crate) mod mpc;
mod openapi;
pub mod playground;
mod problem;
pub(crate) mod receptance;
mod running;
mod server;
pub(crate) mod shapers;
pub(crate) mod studies;

#[cfg(test)]
mod openapi_tests;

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
use tower_http::compression::CompressionLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::timeout::RequestBodyTimeoutLayer;
use utoipa::IntoParams;
use utoipa_swagger_ui::SwaggerUi;

use crate::contract::{self, ApiError, Budget, Endpoint, Format, Output};
pub use openapi::openapi;
pub use problem::{FieldError, Problem};
pub use running::{Registration, Running};
pub use server::{serve, ServerSettings};

/// Run an endpoint on a raw JSON body: what the CLI calls for `tiptrack run NAME`.
pub type RunFn = fn(&[u8], &Output, &Budget) -> Result<contract::Rendered, ApiError>;

/// Every endpoint by name, for the CLI (`tiptrack run crane/plan REQUEST.json`).
#[rustfmt::skip]
pub const ENDPOINTS: &[(&str, RunFn)] = &[
    (crane::PlanEndpoint::NAME, contract::run::<crane::PlanEndpoint>),
    (shapers::ShapersEndpoint::NAME, contract::run::<shapers::ShapersEndpoint>),
    (crane::ShapeEndpoint::NAME, contract::run::<crane::ShapeEndpoint>),
    (crane::CompareEndpoint::NAME, contract::run::<crane::CompareEndpoint>),
    (feedforward::FeedforwardEndpoint::NAME, contract::run::<feedforward::FeedforwardEndpoint>),
    (feedforward::RobustnessEndpoint::NAME, contract::run::<feedforward::RobustnessEndpoint>),
    (studies::MergeEndpoint::NAME, contract::run::<studies::MergeEndpoint>),
    (receptance::DesignEndpoint::NAME, contract::run::<receptance::DesignEndpoint>),
    (receptance::AnalyzeEndpoint::NAME, contract::run::<receptance::AnalyzeEndpoint>),
    (mpc::DesignEndpoint::NAME, contract::run::<mpc::DesignEndpoint>),
    (mpc::SimulateEndpoint::NAME, contract::run::<mpc::SimulateEndpoint>),
    (cspr::CsprSimulateEndpoint::NAME, contract::run::<cspr::CsprSimulateEndpoint>),
];

/// Service limits.
#[derive(Debug, Clone)]
pub struct Config {
    /// Largest request body (bytes); larger bodies get 413.
    pub body_limit: usize,
    /// Work units (integration steps) one request may ask for.
    pub max_steps: u64,
    /// Wall-clock limit of one computation.
    pub time_limit: Duration,
    /// Computations running at once; further requests get 503.
    pub max_concurrent: usize,
    /// Bearer token every request but the probes and `/metrics` must carry (`TIPTRACK_TOKEN`).
    pub token: Option<String>,
    /// Origins allowed cross-origin requests (`TIPTRACK_CORS_ORIGINS`); none: no CORS headers.
    pub cors_origins: Vec<String>,
    /// Time a client has to send its whole body once the head arrived; 408 after.
    pub body_timeout: Duration,
    /// Limits of the jobs (`Prefer: respond-async`).
    pub jobs: jobs::JobsConfig,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            body_limit: 8 * 1024 * 1024,
            max_steps: contract::DEFAULT_MAX_STEPS,
            time_limit: contract::DEFAULT_TIME_LIMIT,
            max_concurrent: 2 * std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(2),
            token: None,
            cors_origins: Vec::new(),
            body_timeout: Duration::from_secs(10),
            jobs: jobs::JobsConfig::default(),
        }
    }
}

/// Shared state of the handlers.
#[derive(Debug, Clone)]
pub struct AppState {
    config: Arc<Config>,
    slots: Arc<Semaphore>,
    running: Arc<Running>,
    metrics: Arc<metrics::Metrics>,
    jobs: Arc<jobs::Jobs>,
}

impl AppState {
    /// State for `config`, with `running` as the registry of computations (shared with the
    /// server's shutdown).
    pub fn new(config: Config, running: Arc<Running>) -> Self {
        AppState {
            slots: Arc::new(Semaphore::new(config.max_concurrent)),
            jobs: Arc::new(jobs::Jobs::new(config.jobs.clone())),
            config: Arc::new(config),
            running,
            metrics: Arc::default(),
        }
    }

    /// The registry of running computations.
    pub fn running(&self) -> &Arc<Running> {
        &self.running
    }

    fn gauges(&self) -> metrics::Gauges {
        let total = self.config.max_concurrent;
        let free = self.slots.available_permits();
        metrics::Gauges {
            slots_total: total,
            slots_in_use: total.saturating_sub(free),
            running: self.running.len(),
            wedged: self.running.wedged(WEDGED_MARGIN),
            ready: free > 0 && !self.running.is_draining(),
        }
    }
}

/// A computation this long past its time limit counts as wedged (it does not check its `Cancel`).
pub const WEDGED_MARGIN: Duration = Duration::from_secs(1);
/// The handler answers 503 this long after the time limit even if the computation has not
/// stopped (its slot stays held until it does; `/readyz` reports it as wedged).
pub const ANSWER_MARGIN: Duration = Duration::from_millis(500);

/// The application with default limits.
pub fn app() -> Router {
    app_with(Config::default())
}

/// The application with the given limits.
pub fn app_with(config: Config) -> Router {
    app_with_state(AppState::new(config, Running::new()))
}

/// The application on a given state (the server shares its registry of computations).
pub fn app_with_state(state: AppState) -> Router {
    let config = Arc::clone(&state.config);
    let (router, doc) = openapi::api_router().split_for_parts();
    let doc = openapi::documented(doc);
    let router = router
        .route_layer(axum::middleware::from_fn_with_state(
            state.clone(),
            middleware::json_only,
        ))
        .merge(SwaggerUi::new("/docs").url("/openapi.json", doc))
        .route("/", axum::routing::get(playground::index))
        .route("/playground/app.js", axum::routing::get(playground::app_js))
        .route(
            "/playground/jobs.js",
            axum::routing::get(playground::jobs_js),
        )
        .route(
            "/playground/style.css",
            axum::routing::get(playground::style_css),
        )
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(config.body_limit))
        .layer(RequestBodyTimeoutLayer::new(config.body_timeout))
        .layer(CompressionLayer::new().gzip(true))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            middleware::authorize,
        ))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            middleware::observe,
        ))
        .layer(axum::middleware::from_fn(middleware::finish));
    let router = if config.cors_origins.is_empty() {
        router
    } else {
        let origins: Vec<header::HeaderValue> = config
            .cors_origins
            .iter()
            .filter_map(|o| header::HeaderValue::from_str(o).ok())
            .collect();
        router.layer(
            CorsLayer::new()
                .allow_origin(AllowOrigin::list(origins))
                .allow_methods([
                    axum::http::Method::GET,
                    axum::http::Method::POST,
                    axum::http::Method::DELETE,
                ])
                .allow_headers([
                    header::CONTENT_TYPE,
                    header::AUTHORIZATION,
                    header::ACCEPT,
                    header::HeaderName::from_static("prefer"),
                ])
                // The verdict travels with the table: a browser client may read it; a job's
                // address and the applied preference too.
                .expose_headers([
                    header::LOCATION,
                    header::HeaderName::from_static("preference-applied"),
                    header::HeaderName::from_static(WITHIN_LIMITS),
                    header::HeaderName::from_static(MAX_TRACKING_ERROR),
                    header::HeaderName::from_static(VIOLATIONS),
                    header::HeaderName::from_static(WARNINGS),
                ])
                .max_age(Duration::from_secs(600)),
        )
    };
    router.with_state(state)
}

/// Liveness: 200 while the service runs.
#[utoipa::path(get, path = "/healthz", tag = "service", responses((status = 200, description = "The service is up", body = String, example = "ok")))]
async fn healthz() -> &'static str {
    "ok"
}

/// Readiness of one replica.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub(crate) struct Readiness {
    /// Whether a computation sent now would get a slot.
    pub ready: bool,
    /// Computation slots.
    pub slots_total: usize,
    /// Slots held now.
    pub slots_in_use: usize,
    /// Computations running well past their time limit (they hold their slot until they stop).
    pub wedged: usize,
    /// Shutting down.
    pub draining: bool,
}

/// Readiness: 200 while a computation slot is free, 503 while every slot is busy or wedged, or
/// the service is shutting down.
#[utoipa::path(get, path = "/readyz", tag = "service", responses(
    (status = 200, description = "Ready for computations", body = Readiness),
    (status = 503, description = "Every slot busy or wedged, or shutting down", body = Readiness)))]
async fn readyz(State(state): State<AppState>) -> Response {
    let g = state.gauges();
    let r = Readiness {
        ready: g.ready,
        slots_total: g.slots_total,
        slots_in_use: g.slots_in_use,
        wedged: g.wedged,
        draining: state.running.is_draining(),
    };
    let status = if r.ready {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    (status, axum::Json(r)).into_response()
}

/// Metrics in the Prometheus text format: requests by route and status, computation-time
/// histograms, slots in use, rejections by reason, deadline hits.
#[utoipa::path(get, path = "/metrics", tag = "service", responses(
    (status = 200, description = "Prometheus text exposition (version 0.0.4)", body = String, content_type = "text/plain")))]
async fn metrics_text(State(state): State<AppState>) -> Response {
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        state.metrics.render(state.gauges()),
    )
        .into_response()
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

/// A table named by the `table` query parameter (the receptance endpoints have several).
#[derive(Debug, Clone, Copy, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum TableParam {
    /// The Nyquist samples.
    Nyquist,
    /// The impulse response (receptance/analyze).
    Impulse,
    /// The rightmost closed-loop roots.
    Roots,
}

impl TableParam {
    fn as_str(self) -> &'static str {
        match self {
            TableParam::Nyquist => "nyquist",
            TableParam::Impulse => "impulse",
            TableParam::Roots => "roots",
        }
    }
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
    #[param(pattern = "^(true|false|TRUE|FALSE|True|False|1|0|)$")]
    pub strict: Option<String>,
    /// CSV: `all` (default) or `command` (only what a controller executes: time and platform
    /// position, velocity, acceleration).
    #[param(pattern = "^(all|command|ALL|COMMAND)$")]
    pub columns: Option<String>,
    /// CSV: `si` (default: m, rad) or `mm` (millimetres and degrees); the header names the unit.
    #[param(pattern = "^(si|m|mm|SI|M|MM)$")]
    pub units: Option<String>,
    /// CSV: digits after the decimal point, 0 to 17; default the shortest round-trip form.
    #[param(pattern = "^([0-9]|1[0-7])$")]
    pub precision: Option<String>,
    /// CSV of an endpoint with several tables (receptance): `nyquist` (default), `impulse`
    /// (analyze) or `roots`.
    #[param(inline)]
    pub table: Option<TableParam>,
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
/// `Tiptrack-Violations` (comma-separated) and `Tiptrack-Warnings` (`; `-separated); absent when
/// empty.
pub(crate) fn verdict_headers(headers: &mut HeaderMap, v: &contract::Verdict) {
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
        // Header values are visible ASCII: keep each warning to that, and `;` separates them
        // (a `;` inside a warning becomes `,`, so that a client splits them unambiguously).
        let ascii: Vec<String> = v
            .warnings
            .iter()
            .map(|w| {
                w.chars()
                    .map(|c| match c {
                        ';' => ',',
                        c if c.is_ascii_graphic() || c == ' ' => c,
                        _ => '?',
                    })
                    .collect()
            })
            .collect();
        put(WARNINGS, ascii.join("; "));
    }
}

/// Verdict header: `true` or `false`.
pub(crate) const WITHIN_LIMITS: &str = "tiptrack-within-limits";
/// Verdict header: the largest tracking error measured (m).
pub(crate) const MAX_TRACKING_ERROR: &str = "tiptrack-max-tracking-error";
/// Verdict header: the limits missed.
pub(crate) const VIOLATIONS: &str = "tiptrack-violations";
/// Verdict header: warnings (aliasing at the output step, ...).
pub(crate) const WARNINGS: &str = "tiptrack-warnings";

/// The generic handler: body limit, format, concurrency limit, computation off the async runtime.
pub async fn compute<E: Endpoint>(
    State(state): State<AppState>,
    query: Result<Query<FormatQuery>, axum::extract::rejection::QueryRejection>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    if state.running.is_draining() {
        state.metrics.reject("draining");
        return unavailable(
            "shutting-down",
            "Shutting down",
            "this replica is shutting down; retry on another",
        );
    }
    let body = match body {
        Ok(b) => b,
        Err(rejection) => {
            let status = rejection.status();
            let timed_out = std::error::Error::source(&rejection)
                .and_then(|e| e.source())
                .is_some_and(|e| e.is::<tower_http::timeout::TimeoutError>())
                || rejection.body_text().contains("timed out");
            let problem = if status == StatusCode::PAYLOAD_TOO_LARGE {
                state.metrics.reject("body_too_large");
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
            } else if timed_out {
                state.metrics.reject("body_timeout");
                Problem::new(
                    StatusCode::REQUEST_TIMEOUT,
                    "body-timeout",
                    "Request body too slow",
                    format!(
                        "the request body did not arrive within {} s",
                        state.config.body_timeout.as_secs_f64()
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
            .and_then(|o| o.with_table(q.table.map(TableParam::as_str)))
            .map_err(|e| ApiError::invalid("", e))
        }) {
        Ok(o) => o,
        Err(e) => return e.into_response(),
    };
    if jobs::prefers_async(&headers) {
        return jobs::submit::<E>(&state, body, output);
    }
    let Ok(permit) = state.slots.clone().try_acquire_owned() else {
        state.metrics.reject("overloaded");
        return unavailable(
            "overloaded",
            "Service overloaded",
            "all computation slots are busy; retry shortly",
        );
    };
    let limit = state.config.time_limit;
    let cancel = crate::cancel::Cancel::with_limit(limit);
    // Held by this future: when the client disconnects, hyper drops it and the work is cancelled.
    let guard = running::CancelOnDrop::new(cancel.clone());
    // Held by the blocking task with the slot: the registry lists what really still runs.
    let registration = state.running.register(E::NAME, cancel.clone());
    let budget = Budget::with_cancel(state.config.max_steps, cancel.clone());
    let metrics = Arc::clone(&state.metrics);
    let once = Arc::new(metrics::DeadlineOnce::default());
    let task_once = Arc::clone(&once);
    let task = tokio::task::spawn_blocking(move || {
        let _permit = permit;
        let _registration = registration;
        let result = contract::run::<E>(&body, &output, &budget);
        metrics.compute_time(E::NAME, budget.cancel().elapsed());
        match &result {
            Err(ApiError::Deadline { .. }) => metrics.deadline_hit_once(&task_once, E::NAME),
            Err(ApiError::Cancelled) => metrics.cancelled(E::NAME),
            _ => {}
        }
        result
    });
    let result = match tokio::time::timeout(limit + ANSWER_MARGIN, task).await {
        Ok(r) => r,
        Err(_) => {
            // The computation ignores its deadline: answer now, keep asking it to stop.
            cancel.cancel();
            state.metrics.deadline_hit_once(&once, E::NAME);
            tracing::warn!(
                endpoint = E::NAME,
                "computation did not stop at its time limit; answered 503, its slot stays busy until it stops"
            );
            return ApiError::Deadline {
                limit_seconds: limit.as_secs_f64(),
            }
            .into_response();
        }
    };
    guard.disarm();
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

/// A 503 problem with `Retry-After: 1`.
fn unavailable(slug: &str, title: &str, detail: &str) -> Response {
    let mut res =
        Problem::new(StatusCode::SERVICE_UNAVAILABLE, slug, title, detail, vec![]).into_response();
    res.headers_mut()
        .insert(header::RETRY_AFTER, header::HeaderValue::from_static("1"));
    res
}
