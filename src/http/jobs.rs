//! Long computations as jobs (RFC 7240 `Prefer: respond-async`).
//!
//! A `POST` to any computation with `Prefer: respond-async` is answered at once with
//! `202 Accepted`, `Location: /v1/jobs/{id}`, `Preference-Applied: respond-async` and a
//! [`JobResource`]. The job then waits for a computation slot (state `queued`), runs under the
//! same admission, step cap and time limit as a synchronous call (state `running`, with the
//! progress its solver loops report through [`Cancel::report`]) and ends `succeeded` (the same
//! body the synchronous call returns), `failed` (the problem the synchronous call returns),
//! `cancelled` (`DELETE`, or shutdown) or `expired` (its result was dropped to keep the retained
//! bytes under their cap).
//!
//! Bounds: at most [`JobsConfig::max_jobs`] jobs are kept (queued, running and finished; a new job
//! past that is a 503 problem with `Retry-After`); a finished job is forgotten
//! [`JobsConfig::ttl`] after it ended (404 afterwards); finished results are kept up to
//! [`JobsConfig::max_result_bytes`] in all, the oldest dropped first (those jobs become
//! `expired`), and a single result larger than that cap fails its job (507). Expiry is applied on
//! every access to the store, so nothing outlives its time by more than the next request.
//!
//! Without the header the synchronous path runs, unchanged.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::{Serialize, Serializer};
use utoipa::{IntoParams, ToSchema};

use super::metrics::DeadlineOnce;
use super::{running, AppState, Problem, ANSWER_MARGIN};
use crate::cancel::Cancel;
use crate::contract::{self, ApiError, Budget, Endpoint, Output, Rendered};

/// Default of [`JobsConfig::max_jobs`] (`TIPTRACK_MAX_JOBS`).
pub(crate) const DEFAULT_MAX_JOBS: usize = 64;
/// Default of [`JobsConfig::ttl`] (`TIPTRACK_JOB_TTL`).
pub(crate) const DEFAULT_TTL: Duration = Duration::from_secs(600);
/// Default of [`JobsConfig::max_result_bytes`] (`TIPTRACK_JOB_RESULT_BYTES`): 256 MiB.
pub(crate) const DEFAULT_MAX_RESULT_BYTES: usize = 256 * 1024 * 1024;

/// Limits of the job store.
#[derive(Debug, Clone)]
pub struct JobsConfig {
    /// Jobs kept at once, whatever their state (`TIPTRACK_MAX_JOBS`).
    pub max_jobs: usize,
    /// How long a finished job is kept after it ended (`TIPTRACK_JOB_TTL`, seconds).
    pub ttl: Duration,
    /// Bytes of finished results kept in all (`TIPTRACK_JOB_RESULT_BYTES`).
    pub max_result_bytes: usize,
    /// Wall-clock limit of one job's computation (`TIPTRACK_JOB_TIME_LIMIT`); `None`: the same
    /// limit as a synchronous call ([`super::Config::time_limit`]).
    pub time_limit: Option<Duration>,
}

impl Default for JobsConfig {
    fn default() -> Self {
        JobsConfig {
            max_jobs: DEFAULT_MAX_JOBS,
            ttl: DEFAULT_TTL,
            max_result_bytes: DEFAULT_MAX_RESULT_BYTES,
            time_limit: None,
        }
    }
}

/// The `Prefer` request header of every computation (RFC 7240).
#[derive(Debug, serde::Deserialize, IntoParams)]
#[into_params(parameter_in = Header)]
pub struct PreferHeader {
    /// `respond-async`: answer `202 Accepted` at once with a job (`Location: /v1/jobs/{id}`)
    /// instead of waiting for the result. Other preferences are ignored.
    #[serde(rename = "Prefer")]
    #[param(rename = "Prefer", example = "respond-async")]
    pub prefer: Option<String>,
}

/// Whether the request's `Prefer` headers ask for `respond-async` (RFC 7240: a comma-separated
/// list of preferences, each with optional `;` parameters; names are case-insensitive).
pub(crate) fn prefers_async(headers: &HeaderMap) -> bool {
    headers
        .get_all("prefer")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| {
            let name = p.split([';', '=']).next().unwrap_or("").trim();
            name.eq_ignore_ascii_case("respond-async")
        })
}

/// State of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    /// Waiting for a computation slot.
    Queued,
    /// Computing; `progress` moves.
    Running,
    /// Done: `result` holds the body of the synchronous answer.
    Succeeded,
    /// Done with an error: `problem` holds the problem of the synchronous answer.
    Failed,
    /// Stopped by `DELETE` or by the service's shutdown.
    Cancelled,
    /// Done, but its result was dropped to keep the retained bytes under their cap.
    Expired,
}

impl JobState {
    fn finished(self) -> bool {
        !matches!(self, JobState::Queued | JobState::Running)
    }
}

/// The result of a succeeded job: the body the synchronous call returns. JSON inline as JSON;
/// CSV and SVG inline as one string (the same text is at `result_url` with its media type).
#[derive(Debug, Clone)]
pub struct JobResult(Arc<Rendered>);

impl Serialize for JobResult {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let r = &*self.0;
        if r.media_type == contract::Format::Json.media_type() {
            match serde_json::from_str::<&serde_json::value::RawValue>(&r.body) {
                Ok(raw) => raw.serialize(s),
                Err(_) => s.serialize_str(&r.body),
            }
        } else {
            s.serialize_str(&r.body)
        }
    }
}

/// A job: `GET /v1/jobs/{id}`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct JobResource {
    /// The job's id (32 hexadecimal digits, unguessable).
    #[schema(example = "7c0d5b0f4f1e4a7f9b0c3d2e1f0a9b8c")]
    pub id: String,
    /// The computation, e.g. `crane/plan` (`POST /v1/crane/plan`).
    #[schema(example = "crane/plan")]
    pub endpoint: String,
    /// Where the job is.
    pub state: JobState,
    /// Fraction done, 0 to 1, from the solver's own loops; never decreases; 1 when succeeded.
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub progress: f64,
    /// Seconds since the job was accepted (frozen when it ends).
    pub elapsed_seconds: f64,
    /// Seconds still to go, extrapolated from the progress so far; `null` while unknown (queued,
    /// no progress yet) and once the job did not succeed; 0 when succeeded.
    pub estimated_remaining_seconds: Option<f64>,
    /// Media type of `result` (the `format` the job was posted with); `null` until succeeded.
    #[schema(example = "application/json")]
    pub media_type: Option<String>,
    /// The body the synchronous call returns, once `succeeded`: JSON as JSON; CSV or SVG as a
    /// string. `null` otherwise.
    #[schema(value_type = Option<serde_json::Value>)]
    pub result: Option<JobResult>,
    /// Where the result is served alone with its media type and verdict headers
    /// (`GET /v1/jobs/{id}/result`), once `succeeded`.
    #[schema(example = "/v1/jobs/7c0d5b0f4f1e4a7f9b0c3d2e1f0a9b8c/result")]
    pub result_url: Option<String>,
    /// Whether the result meets every limit of the request (the `Tiptrack-Within-Limits`
    /// header of the synchronous answer), for endpoints with limits.
    pub within_limits: Option<bool>,
    /// The problem the synchronous call would have answered, once `failed` (also explains
    /// `cancelled` and `expired`).
    pub problem: Option<Problem>,
}

#[derive(Debug)]
struct Job {
    endpoint: &'static str,
    created: Instant,
    started: Option<Instant>,
    finished: Option<Instant>,
    state: JobState,
    /// Set when the job starts running.
    cancel: Option<Cancel>,
    /// Aborts the task while it waits for a slot.
    abort: Option<tokio::task::AbortHandle>,
    /// Progress at the end (cancelled or failed jobs keep where they stopped).
    final_progress: f64,
    result: Option<Arc<Rendered>>,
    problem: Option<Problem>,
}

impl Job {
    fn resource(&self, id: &str, now: Instant) -> JobResource {
        let end = self.finished.unwrap_or(now);
        let progress = match (self.state, &self.cancel) {
            (JobState::Succeeded, _) => 1.0,
            (JobState::Running, Some(c)) => c.progress(),
            _ => self.final_progress,
        };
        let estimated_remaining_seconds = match self.state {
            JobState::Succeeded => Some(0.0),
            JobState::Running if progress > 0.0 && progress < 1.0 => self.started.map(|s| {
                let running = now.saturating_duration_since(s).as_secs_f64();
                running * (1.0 - progress) / progress
            }),
            _ => None,
        };
        let result = self.result.clone();
        JobResource {
            id: id.to_string(),
            endpoint: self.endpoint.to_string(),
            state: self.state,
            progress,
            elapsed_seconds: end.saturating_duration_since(self.created).as_secs_f64(),
            estimated_remaining_seconds,
            media_type: result.as_ref().map(|r| r.media_type.to_string()),
            result_url: result.as_ref().map(|_| format!("/v1/jobs/{id}/result")),
            within_limits: result
                .as_ref()
                .and_then(|r| r.verdict.as_ref())
                .map(|v| v.within_limits),
            result: result.map(JobResult),
            problem: self.problem.clone(),
        }
    }
}

#[derive(Debug, Default)]
struct Inner {
    jobs: HashMap<String, Job>,
    /// Bytes of the results held.
    result_bytes: usize,
}

/// The job store of one replica.
#[derive(Debug)]
pub struct Jobs {
    config: JobsConfig,
    inner: Mutex<Inner>,
}

impl Jobs {
    /// An empty store with these limits.
    pub fn new(config: JobsConfig) -> Self {
        Jobs {
            config,
            inner: Mutex::default(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // Every change under this lock is a few field writes: a panic cannot leave it half done.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Forget finished jobs older than the TTL.
    fn purge(&self, inner: &mut Inner, now: Instant) {
        let ttl = self.config.ttl;
        let mut freed = 0;
        inner.jobs.retain(|_, j| {
            let keep = j
                .finished
                .is_none_or(|f| now.saturating_duration_since(f) < ttl);
            if !keep {
                freed += j.result.as_ref().map_or(0, |r| r.body.len());
            }
            keep
        });
        inner.result_bytes = inner.result_bytes.saturating_sub(freed);
    }

    /// Jobs kept now (after expiry).
    pub fn len(&self) -> usize {
        let mut inner = self.lock();
        self.purge(&mut inner, Instant::now());
        inner.jobs.len()
    }

    /// Whether no job is kept.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The resource of job `id`, if it is kept.
    pub fn get(&self, id: &str) -> Option<JobResource> {
        let now = Instant::now();
        let mut inner = self.lock();
        self.purge(&mut inner, now);
        inner.jobs.get(id).map(|j| j.resource(id, now))
    }

    fn result(&self, id: &str) -> Option<(JobState, Option<Arc<Rendered>>)> {
        let mut inner = self.lock();
        self.purge(&mut inner, Instant::now());
        inner.jobs.get(id).map(|j| (j.state, j.result.clone()))
    }

    /// Add a queued job; `None` when the store is full (after expiry), with the seconds until
    /// the oldest finished job expires (or 1 when none has finished).
    fn insert(&self, endpoint: &'static str) -> Result<String, u64> {
        let now = Instant::now();
        let mut inner = self.lock();
        self.purge(&mut inner, now);
        if inner.jobs.len() >= self.config.max_jobs {
            let retry = inner
                .jobs
                .values()
                .filter_map(|j| j.finished)
                .min()
                .map(|f| {
                    let left = self
                        .config
                        .ttl
                        .saturating_sub(now.saturating_duration_since(f));
                    left.as_secs_f64().ceil().max(1.0) as u64
                })
                .unwrap_or(1);
            return Err(retry);
        }
        let id = loop {
            let id = format!("{:032x}", rand::random::<u128>());
            if !inner.jobs.contains_key(&id) {
                break id;
            }
        };
        inner.jobs.insert(
            id.clone(),
            Job {
                endpoint,
                created: now,
                started: None,
                finished: None,
                state: JobState::Queued,
                cancel: None,
                abort: None,
                final_progress: 0.0,
                result: None,
                problem: None,
            },
        );
        Ok(id)
    }

    fn set_abort(&self, id: &str, abort: tokio::task::AbortHandle) {
        if let Some(j) = self.lock().jobs.get_mut(id) {
            if j.state == JobState::Queued {
                j.abort = Some(abort);
            }
        }
    }

    /// The job got its slot: running under `cancel`. `false` when it was cancelled meanwhile.
    fn start(&self, id: &str, cancel: Cancel) -> bool {
        let mut inner = self.lock();
        match inner.jobs.get_mut(id) {
            Some(j) if j.state == JobState::Queued => {
                j.state = JobState::Running;
                j.started = Some(Instant::now());
                j.cancel = Some(cancel);
                j.abort = None;
                true
            }
            _ => false,
        }
    }

    /// The computation ended with `outcome`.
    fn finish(&self, id: &str, outcome: Result<Rendered, ApiError>) {
        let now = Instant::now();
        let mut guard = self.lock();
        let inner = &mut *guard;
        self.purge(inner, now);
        let max_bytes = self.config.max_result_bytes;
        let Some(job) = inner.jobs.get_mut(id) else {
            return;
        };
        job.final_progress = job.cancel.as_ref().map_or(0.0, Cancel::progress);
        job.finished = Some(now);
        if job.state == JobState::Cancelled {
            // DELETE came first: the outcome (normally `Cancelled`) is not kept.
            return;
        }
        match outcome {
            Ok(rendered) if rendered.body.len() > max_bytes => {
                job.state = JobState::Failed;
                job.problem = Some(Problem::new(
                    StatusCode::INSUFFICIENT_STORAGE,
                    "job-result-too-large",
                    "Job result too large to keep",
                    format!(
                        "the result has {} bytes; jobs keep at most {max_bytes} bytes of results \
                         (TIPTRACK_JOB_RESULT_BYTES): call synchronously, or ask for fewer samples",
                        rendered.body.len()
                    ),
                    vec![],
                ));
            }
            Ok(rendered) => {
                let size = rendered.body.len();
                job.state = JobState::Succeeded;
                job.result = Some(Arc::new(rendered));
                inner.result_bytes += size;
                self.evict(inner, id);
            }
            Err(ApiError::Cancelled) => {
                job.state = JobState::Cancelled;
                job.problem = Some(Problem::from_error(&ApiError::Cancelled));
            }
            Err(e) => {
                job.state = JobState::Failed;
                job.problem = Some(Problem::from_error(&e));
            }
        }
    }

    /// Drop the oldest results (but `keep`'s) until the retained bytes fit their cap.
    fn evict(&self, inner: &mut Inner, keep: &str) {
        while inner.result_bytes > self.config.max_result_bytes {
            let oldest = inner
                .jobs
                .iter()
                .filter(|(id, j)| j.result.is_some() && id.as_str() != keep)
                .min_by_key(|(_, j)| j.finished)
                .map(|(id, _)| id.clone());
            let Some(job) = oldest.and_then(|id| inner.jobs.get_mut(&id)) else {
                break;
            };
            let freed = job.result.take().map_or(0, |r| r.body.len());
            job.state = JobState::Expired;
            job.problem = Some(Problem::new(
                StatusCode::GONE,
                "job-expired",
                "Job result dropped",
                "the result was dropped to keep the retained results under \
                 TIPTRACK_JOB_RESULT_BYTES; compute it again",
                vec![],
            ));
            inner.result_bytes = inner.result_bytes.saturating_sub(freed);
        }
    }

    /// `DELETE`: a queued or running job is cancelled (and kept, `cancelled`, for the TTL); a
    /// finished job is forgotten. Its last resource, or `None` for an unknown id.
    pub fn delete(&self, id: &str) -> Option<JobResource> {
        let now = Instant::now();
        let mut guard = self.lock();
        let inner = &mut *guard;
        self.purge(inner, now);
        let job = inner.jobs.get_mut(id)?;
        if job.state.finished() {
            let resource = job.resource(id, now);
            let freed = job.result.as_ref().map_or(0, |r| r.body.len());
            inner.jobs.remove(id);
            inner.result_bytes = inner.result_bytes.saturating_sub(freed);
            return Some(resource);
        }
        if let Some(a) = job.abort.take() {
            // Still waiting for a slot: stop waiting.
            a.abort();
        }
        if let Some(c) = &job.cancel {
            // Running: the computation stops at its next check and frees its slot.
            c.cancel();
            job.final_progress = c.progress();
        }
        job.state = JobState::Cancelled;
        job.finished = Some(now);
        job.problem = Some(Problem::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "cancelled",
            "Computation cancelled",
            "the job was cancelled by DELETE",
            vec![],
        ));
        Some(job.resource(id, now))
    }
}

/// Accept a computation as a job: 202 with `Location`, or 503 when the store is full.
pub(super) fn submit<E: Endpoint>(
    state: &AppState,
    body: axum::body::Bytes,
    output: Output,
) -> Response {
    let jobs = Arc::clone(&state.jobs);
    let id = match jobs.insert(E::NAME) {
        Ok(id) => id,
        Err(retry) => {
            state.metrics.reject("jobs_full");
            let mut res = Problem::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "jobs-full",
                "Too many jobs",
                format!(
                    "this replica keeps at most {} jobs (TIPTRACK_MAX_JOBS); DELETE finished \
                     jobs or retry when they expire",
                    jobs.config.max_jobs
                ),
                vec![],
            )
            .into_response();
            if let Ok(v) = HeaderValue::from_str(&retry.to_string()) {
                res.headers_mut().insert(header::RETRY_AFTER, v);
            }
            return res;
        }
    };
    let limit = jobs.config.time_limit.unwrap_or(state.config.time_limit);
    let slots = Arc::clone(&state.slots);
    let registry = Arc::clone(&state.running);
    let metrics = Arc::clone(&state.metrics);
    let max_steps = state.config.max_steps;
    let task_jobs = Arc::clone(&jobs);
    let task_id = id.clone();
    let task = tokio::spawn(async move {
        let (jobs, id) = (task_jobs, task_id);
        let Ok(permit) = slots.acquire_owned().await else {
            jobs.finish(&id, Err(ApiError::Cancelled));
            return;
        };
        let cancel = Cancel::with_limit(limit);
        if !jobs.start(&id, cancel.clone()) {
            return;
        }
        let registration = registry.register(E::NAME, cancel.clone());
        let budget = Budget::with_cancel(max_steps, cancel.clone());
        let once = Arc::new(DeadlineOnce::default());
        let (task_once, task_metrics) = (Arc::clone(&once), Arc::clone(&metrics));
        let work = tokio::task::spawn_blocking(move || {
            let (metrics, once) = (task_metrics, task_once);
            let _permit = permit;
            let _registration = registration;
            let result = contract::run::<E>(&body, &output, &budget);
            metrics.compute_time(E::NAME, budget.cancel().elapsed());
            match &result {
                Err(ApiError::Deadline { .. }) => metrics.deadline_hit_once(&once, E::NAME),
                Err(ApiError::Cancelled) => metrics.cancelled(E::NAME),
                _ => {}
            }
            result
        });
        // A computation that ignores its deadline fails its job; its slot stays busy until it
        // stops (as for a synchronous call).
        let _running = running::CancelOnDrop::new(cancel.clone());
        let outcome = match tokio::time::timeout(limit + ANSWER_MARGIN, work).await {
            Ok(Ok(result)) => result,
            Ok(Err(join)) => Err(ApiError::Internal(format!(
                "{} computation failed: {join}",
                E::NAME
            ))),
            Err(_) => {
                metrics.deadline_hit_once(&once, E::NAME);
                Err(ApiError::Deadline {
                    limit_seconds: limit.as_secs_f64(),
                })
            }
        };
        jobs.finish(&id, outcome);
    });
    jobs.set_abort(&id, task.abort_handle());
    let resource = jobs.get(&id);
    let location = format!("/v1/jobs/{id}");
    let mut res = (StatusCode::ACCEPTED, axum::Json(resource)).into_response();
    let h = res.headers_mut();
    if let Ok(v) = HeaderValue::from_str(&location) {
        h.insert(header::LOCATION, v);
    }
    h.insert(
        "preference-applied",
        HeaderValue::from_static("respond-async"),
    );
    h.insert(header::VARY, HeaderValue::from_static("Prefer"));
    res
}

fn unknown(id: &str) -> Response {
    Problem::new(
        StatusCode::NOT_FOUND,
        "job-not-found",
        "No such job",
        format!(
            "no job `{}`: it never existed, was deleted, or expired",
            id.chars().take(64).collect::<String>()
        ),
        vec![],
    )
    .into_response()
}

/// How far a job is, and its result or problem once it ended.
#[utoipa::path(get, path = "/v1/jobs/{id}", tag = "jobs",
    params(("id" = String, Path, description = "The job's id, from the `Location` of the 202 answer")),
    responses(
        (status = 200, description = "The job", body = JobResource),
        (status = 401, description = "Missing or wrong bearer token (only when the service has one)", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job (never existed, deleted, or expired)", body = Problem, content_type = "application/problem+json"),
    ))]
pub(crate) async fn get_job(State(state): State<AppState>, Path(id): Path<String>) -> Response {
    match state.jobs.get(&id) {
        Some(r) => axum::Json(r).into_response(),
        None => unknown(&id),
    }
}

/// Cancel a queued or running job (its slot is freed at the computation's next check) or
/// forget a finished one.
#[utoipa::path(delete, path = "/v1/jobs/{id}", tag = "jobs",
    params(("id" = String, Path, description = "The job's id")),
    responses(
        (status = 200, description = "The job as it ended: `cancelled` if it was queued or running, otherwise its final state (it is then forgotten)", body = JobResource),
        (status = 401, description = "Missing or wrong bearer token (only when the service has one)", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job", body = Problem, content_type = "application/problem+json"),
    ))]
pub(crate) async fn delete_job(State(state): State<AppState>, Path(id): Path<String>) -> Response {
    match state.jobs.delete(&id) {
        Some(r) => axum::Json(r).into_response(),
        None => unknown(&id),
    }
}

/// The result of a succeeded job alone, exactly as the synchronous call answers it (media
/// type, verdict headers).
#[utoipa::path(get, path = "/v1/jobs/{id}/result", tag = "jobs",
    params(("id" = String, Path, description = "The job's id")),
    responses(
        (status = 200, description = "The result, in the format the job was posted with", content(
            (serde_json::Value = "application/json"),
            (String = "text/csv"),
            (String = "image/svg+xml"))),
        (status = 401, description = "Missing or wrong bearer token (only when the service has one)", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such job", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The job has not succeeded (see its `state` and `problem`)", body = Problem, content_type = "application/problem+json"),
    ))]
pub(crate) async fn get_job_result(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Response {
    match state.jobs.result(&id) {
        None => unknown(&id),
        Some((_, Some(r))) => {
            let mut res = ([(header::CONTENT_TYPE, r.media_type)], r.body.clone()).into_response();
            if let Some(v) = &r.verdict {
                super::verdict_headers(res.headers_mut(), v);
            }
            res
        }
        Some((s, None)) => Problem::new(
            StatusCode::CONFLICT,
            "job-not-succeeded",
            "Job has no result",
            format!(
                "the job is {}; GET /v1/jobs/{id} says more",
                serde_json::to_value(s)
                    .ok()
                    .and_then(|v| v.as_str().map(String::from))
                    .unwrap_or_default()
            ),
            vec![],
        )
        .into_response(),
    }
}

#[cfg(test)]
#[path = "jobs_tests.rs"]
mod tests;
