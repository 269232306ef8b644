//! Jobs (`Prefer: respond-async`, `/v1/jobs/{id}`) through the router, and the progress bar of
//! `tiptrack run` as a process. Every poll loop is bounded in time.

use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::support::{example, send_with, Reply};
use tiptrack::http::jobs::JobsConfig;
use tiptrack::http::Config;

/// How long a job may take to stop after its `DELETE` on a loaded CI machine (the whole suite runs
/// beside it on 2 cores): far beyond the milliseconds between two `Cancel` checks, far below the
/// seconds a 1500 s plan would still run uncancelled.
const PROMPT: Duration = Duration::from_secs(6);

/// `method uri` on `app`, with `Prefer: respond-async` if `prefer`.
async fn call(app: &axum::Router, method: &str, uri: &str, body: &str, prefer: bool) -> Reply {
    let headers: &[(&str, &str)] = if prefer {
        &[("prefer", "respond-async")]
    } else {
        &[]
    };
    send_with(app.clone(), method, uri, body.to_string(), headers).await
}

/// Submit `body` to `path` as a job: asserts the 202 answer and returns the job's URL.
async fn submit(app: &axum::Router, path: &str, body: &str) -> String {
    let r = call(app, "POST", path, body, true).await;
    assert_eq!(r.status, 202, "{}", r.body);
    assert_eq!(r.headers["preference-applied"], "respond-async");
    let location = r.headers["location"].to_str().unwrap().to_string();
    let job = r.json();
    assert_eq!(
        location,
        format!("/v1/jobs/{}", job["id"].as_str().unwrap())
    );
    let endpoint = path.trim_start_matches("/v1/").split('?').next().unwrap();
    assert_eq!(job["endpoint"], endpoint);
    // A malformed body can fail, and a quick computation end, before the 202 is written.
    assert!(
        ["queued", "running", "failed", "succeeded"].contains(&job["state"].as_str().unwrap()),
        "{job}"
    );
    location
}

/// Poll `url` every `every` until the job has ended (or `limit` passed); every resource seen.
async fn poll(app: &axum::Router, url: &str, every: Duration, limit: Duration) -> Vec<Value> {
    let t0 = Instant::now();
    let mut seen = Vec::new();
    loop {
        let r = call(app, "GET", url, "", false).await;
        assert_eq!(r.status, 200, "{}", r.body);
        let job = r.json();
        let ended = !matches!(job["state"].as_str(), Some("queued" | "running"));
        seen.push(job);
        if ended {
            return seen;
        }
        assert!(t0.elapsed() < limit, "job still running after {limit:?}");
        tokio::time::sleep(every).await;
    }
}

/// Submit `body` to `path` as a job and poll it every `every` until it ends (within 60 s): its URL
/// and its last resource.
async fn finished(app: &axum::Router, path: &str, body: &str, every: Duration) -> (String, Value) {
    let url = submit(app, path, body).await;
    let last = poll(app, &url, every, Duration::from_secs(60))
        .await
        .pop()
        .unwrap();
    (url, last)
}

fn config(max_concurrent: usize, jobs: JobsConfig) -> Config {
    Config {
        max_concurrent,
        jobs,
        ..Config::default()
    }
}

/// A crane plan whose move lasts `duration` s at the 1 ms step (1500 s: about 10 s alone).
fn long_plan(duration: f64) -> String {
    let mut v = example("crane-plan-test1-circle-8s.json");
    v["timing"]["duration"] = json!(duration);
    v["output_step"] = json!(1.0);
    v.to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_answers_202_and_ends_with_the_synchronous_result() {
    let app = tiptrack::http::app();
    let body = example("crane-plan-test1-circle-8s.json").to_string();
    let sync = call(&app, "POST", "/v1/crane/plan", &body, false).await;
    assert_eq!(sync.status, 200, "{}", sync.body);
    let (_, last) = finished(&app, "/v1/crane/plan", &body, Duration::from_millis(50)).await;
    assert_eq!(last["state"], "succeeded", "{last}");
    assert_eq!(last["progress"], 1.0);
    assert_eq!(last["estimated_remaining_seconds"], 0.0);
    assert_eq!(last["media_type"], "application/json");
    assert_eq!(
        last["within_limits"].as_bool().map(|b| b.to_string()),
        sync.headers
            .get("tiptrack-within-limits")
            .map(|v| v.to_str().unwrap().to_string())
    );
    // The same numbers as the synchronous call, to the bit (JSON numbers round-trip).
    assert_eq!(last["result"], sync.json());
    assert!(last["problem"].is_null());
    // The result alone, as the synchronous call answers it.
    let alone = call(&app, "GET", last["result_url"].as_str().unwrap(), "", false).await;
    assert_eq!(alone.status, 200);
    assert_eq!(alone.content_type, "application/json");
    assert_eq!(alone.body, sync.body);
    // The synchronous path is unchanged: no job headers on it.
    assert!(sync.headers.get("preference-applied").is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_csv_job_holds_the_csv_text() {
    let app = tiptrack::http::app();
    let body = example("crane-plan-test1-circle-8s.json").to_string();
    let sync = call(&app, "POST", "/v1/crane/plan?format=csv", &body, false).await;
    assert_eq!(sync.status, 200);
    let (_, last) = finished(
        &app,
        "/v1/crane/plan?format=csv",
        &body,
        Duration::from_millis(50),
    )
    .await;
    assert_eq!(last["state"], "succeeded", "{last}");
    assert!(last["media_type"].as_str().unwrap().starts_with("text/csv"));
    assert_eq!(last["result"].as_str().unwrap(), sync.body);
    let alone = call(&app, "GET", last["result_url"].as_str().unwrap(), "", false).await;
    assert_eq!(alone.body, sync.body);
    assert!(alone.content_type.starts_with("text/csv"));
    assert_eq!(
        alone.headers["tiptrack-within-limits"],
        sync.headers["tiptrack-within-limits"]
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn progress_comes_from_the_solver_rises_monotonically_and_reaches_one() {
    let app = tiptrack::http::app();
    // About 2 s alone: plan, then the two verifying simulations report into the job's Cancel.
    let url = submit(&app, "/v1/crane/plan", &long_plan(300.0)).await;
    let seen = poll(
        &app,
        &url,
        Duration::from_millis(20),
        Duration::from_secs(120),
    )
    .await;
    let progress: Vec<f64> = seen
        .iter()
        .map(|j| j["progress"].as_f64().unwrap())
        .collect();
    assert_eq!(seen.last().unwrap()["state"], "succeeded");
    assert!(
        progress.windows(2).all(|w| w[0] <= w[1]),
        "progress must never decrease: {progress:?}"
    );
    assert_eq!(*progress.last().unwrap(), 1.0);
    let between: Vec<&Value> = seen
        .iter()
        .filter(|j| {
            let p = j["progress"].as_f64().unwrap();
            j["state"] == "running" && p > 0.0 && p < 1.0
        })
        .collect();
    assert!(
        between.len() >= 3,
        "the solver's loops must report intermediate progress: {progress:?}"
    );
    // While running with some progress, the remaining time is an estimate, not null.
    assert!(between.iter().all(|j| j["estimated_remaining_seconds"]
        .as_f64()
        .is_some_and(|s| s >= 0.0)));
    let elapsed: Vec<f64> = seen
        .iter()
        .map(|j| j["elapsed_seconds"].as_f64().unwrap())
        .collect();
    assert!(elapsed.windows(2).all(|w| w[0] <= w[1]), "{elapsed:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn delete_cancels_a_running_job_and_frees_its_slot_promptly() {
    let app = tiptrack::http::app_with(config(1, JobsConfig::default()));
    let url = submit(&app, "/v1/crane/plan", &long_plan(1500.0)).await;
    // Wait until it runs and holds the only slot.
    let t0 = Instant::now();
    loop {
        let j = call(&app, "GET", &url, "", false).await.json();
        if j["state"] == "running" && j["progress"].as_f64().unwrap() > 0.0 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "{j}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let busy = call(&app, "GET", "/readyz", "", false).await;
    assert_eq!(
        busy.status, 503,
        "the job holds the one slot: {}",
        busy.body
    );
    let deleted = call(&app, "DELETE", &url, "", false).await;
    assert_eq!(deleted.status, 200, "{}", deleted.body);
    assert_eq!(deleted.json()["state"], "cancelled");
    let t1 = Instant::now();
    loop {
        if call(&app, "GET", "/readyz", "", false).await.status == 200 {
            break;
        }
        // The job stops at its next check (milliseconds apart); the bound is a loaded machine's
        // scheduling, far below the seconds the 1500 s plan would still run uncancelled.
        assert!(
            t1.elapsed() < PROMPT,
            "the slot must be free within {PROMPT:?} of the DELETE"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let freed_after = t1.elapsed();
    // The freed slot serves the next computation.
    let body = example("shapers-zv-crane.json").to_string();
    let next = call(&app, "POST", "/v1/shapers", &body, false).await;
    assert_eq!(next.status, 200, "{}", next.body);
    let j = call(&app, "GET", &url, "", false).await.json();
    assert_eq!(j["state"], "cancelled");
    assert!(j["result"].is_null());
    assert_eq!(
        j["problem"]["type"],
        "https://tiptrack.dev/problems/cancelled"
    );
    let p = j["progress"].as_f64().unwrap();
    assert!(p > 0.0 && p < 1.0, "stopped part way: {p}");
    eprintln!("slot free {freed_after:?} after the DELETE");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_queued_job_waits_for_a_slot_and_can_be_cancelled_before_it_starts() {
    let app = tiptrack::http::app_with(config(1, JobsConfig::default()));
    let first = submit(&app, "/v1/crane/plan", &long_plan(1500.0)).await;
    let second = submit(&app, "/v1/crane/plan", &long_plan(1500.0)).await;
    // The first runs (its progress has left 0: past its reference table) and holds the one slot.
    let t0 = Instant::now();
    while call(&app, "GET", &first, "", false).await.json()["progress"] == 0.0 {
        assert!(t0.elapsed() < Duration::from_secs(30));
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let j = call(&app, "GET", &second, "", false).await.json();
    assert_eq!(j["state"], "queued", "{j}");
    assert_eq!(j["progress"], 0.0);
    assert!(j["estimated_remaining_seconds"].is_null());
    assert_eq!(
        call(&app, "DELETE", &second, "", false).await.json()["state"],
        "cancelled"
    );
    assert_eq!(
        call(&app, "DELETE", &first, "", false).await.json()["state"],
        "cancelled"
    );
    // Neither holds the slot now.
    let t0 = Instant::now();
    while call(&app, "GET", "/readyz", "", false).await.status != 200 {
        assert!(
            t0.elapsed() < PROMPT,
            "the slot must be freed by the DELETEs"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    // The cancelled queued job never started.
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(
        call(&app, "GET", &second, "", false).await.json()["state"],
        "cancelled"
    );
    assert_eq!(call(&app, "GET", "/readyz", "", false).await.status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_job_carries_the_problem_with_its_pointers() {
    let app = tiptrack::http::app();
    let mut bad = example("crane-plan-test1-circle-8s.json");
    bad["crane"]["cable_length"] = json!(-1.0);
    let sync = call(&app, "POST", "/v1/crane/plan", &bad.to_string(), false).await;
    assert_eq!(sync.status, 422);
    let (_, last) = finished(
        &app,
        "/v1/crane/plan",
        &bad.to_string(),
        Duration::from_millis(20),
    )
    .await;
    assert_eq!(last["state"], "failed", "{last}");
    assert!(last["result"].is_null());
    assert_eq!(
        last["problem"],
        sync.json(),
        "the synchronous call's problem"
    );
    let pointers: Vec<&str> = last["problem"]["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["pointer"].as_str().unwrap())
        .collect();
    assert!(pointers.contains(&"/crane/cable_length"), "{pointers:?}");
    // Malformed JSON fails the job with the 400 problem.
    let (url, last) = finished(
        &app,
        "/v1/crane/plan",
        "{\"crane\": ",
        Duration::from_millis(20),
    )
    .await;
    assert_eq!(last["state"], "failed");
    assert_eq!(last["problem"]["status"], 400);
    // The result of a failed job is a 409 problem.
    let r = call(&app, "GET", &format!("{url}/result"), "", false).await;
    assert_eq!(r.status, 409);
    assert_eq!(r.content_type, "application/problem+json");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_number_of_jobs_is_capped() {
    let jobs = JobsConfig {
        max_jobs: 2,
        ..JobsConfig::default()
    };
    let app = tiptrack::http::app_with(config(1, jobs));
    let a = submit(&app, "/v1/crane/plan", &long_plan(1500.0)).await;
    let b = submit(&app, "/v1/crane/plan", &long_plan(1500.0)).await;
    let full = call(&app, "POST", "/v1/crane/plan", &long_plan(1500.0), true).await;
    assert_eq!(full.status, 503, "{}", full.body);
    assert_eq!(full.content_type, "application/problem+json");
    assert_eq!(
        full.json()["type"],
        "https://tiptrack.dev/problems/jobs-full"
    );
    assert!(full.headers.contains_key("retry-after"));
    // A cancelled job still counts until it is forgotten; DELETE of an ended job forgets it.
    call(&app, "DELETE", &a, "", false).await;
    let ended = call(&app, "DELETE", &a, "", false).await;
    assert_eq!(ended.status, 200);
    assert_eq!(call(&app, "GET", &a, "", false).await.status, 404);
    let c = submit(&app, "/v1/crane/plan", &long_plan(1500.0)).await;
    call(&app, "DELETE", &b, "", false).await;
    call(&app, "DELETE", &c, "", false).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn finished_jobs_expire_after_their_ttl() {
    // Long enough that the GET right after the poll is within it on a loaded machine.
    let ttl = Duration::from_secs(2);
    let jobs = JobsConfig {
        ttl,
        ..JobsConfig::default()
    };
    let app = tiptrack::http::app_with(config(2, jobs));
    let body = example("shapers-zv-crane.json").to_string();
    let (url, last) = finished(&app, "/v1/shapers", &body, Duration::from_millis(10)).await;
    assert_eq!(last["state"], "succeeded", "{last}");
    // Still there within the TTL...
    let ended = Instant::now();
    assert_eq!(call(&app, "GET", &url, "", false).await.status, 200);
    tokio::time::sleep(ttl).await;
    // ... and gone after it (at the next sweep: waited for, within a bound far below forever).
    let mut gone = call(&app, "GET", &url, "", false).await;
    while gone.status == 200 && ended.elapsed() < ttl + PROMPT {
        tokio::time::sleep(Duration::from_millis(50)).await;
        gone = call(&app, "GET", &url, "", false).await;
    }
    assert_eq!(gone.status, 404, "{}", gone.body);
    assert_eq!(gone.content_type, "application/problem+json");
}

#[tokio::test]
async fn unknown_jobs_are_404_problems() {
    let app = tiptrack::http::app();
    for (method, uri) in [
        ("GET", "/v1/jobs/0123456789abcdef0123456789abcdef"),
        ("DELETE", "/v1/jobs/nope"),
        ("GET", "/v1/jobs/nope/result"),
    ] {
        let r = call(&app, method, uri, "", false).await;
        assert_eq!(r.status, 404, "{method} {uri}: {}", r.body);
        assert_eq!(r.content_type, "application/problem+json");
        assert_eq!(
            r.json()["type"],
            "https://tiptrack.dev/problems/job-not-found"
        );
    }
}

#[test]
fn the_openapi_document_describes_the_jobs() {
    let doc = serde_json::to_value(tiptrack::http::openapi()).unwrap();
    let paths = &doc["paths"];
    for path in ["/v1/jobs/{id}", "/v1/jobs/{id}/result"] {
        assert!(paths[path]["get"].is_object(), "{path}");
    }
    assert!(paths["/v1/jobs/{id}"]["delete"].is_object());
    assert!(doc["components"]["schemas"]["JobResource"].is_object());
    // Every computation takes the Prefer header and documents its 202.
    for name in tiptrack::http::ENDPOINTS.iter().map(|(n, _)| n) {
        let post = &paths[format!("/v1/{name}")]["post"];
        let prefer = post["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["name"] == "Prefer" && p["in"] == "header");
        assert!(prefer, "{name}: Prefer header");
        assert!(post["responses"]["202"].is_object(), "{name}: 202");
    }
}

/// `tiptrack run` with standard error on a pipe draws no bar, even for a computation of seconds;
/// on a terminal (`script` gives it one) the same computation draws one.
#[test]
fn the_cli_progress_bar_shows_on_a_terminal_only() {
    let dir = std::env::temp_dir().join(format!("tiptrack-bar-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let request = dir.join("plan.json");
    // Seconds alone (the bar's delay is 1.2 s; the 1500 s plan takes about 1.7 s on an idle
    // core), inside the 20 s limit of `tiptrack run` on the CI machine running the suite.
    std::fs::write(&request, long_plan(1500.0)).unwrap();
    let out = dir.join("out.json");
    let bin = env!("CARGO_BIN_EXE_tiptrack");
    let t0 = Instant::now();
    let piped = std::process::Command::new(bin)
        .args(["run", "crane/plan"])
        .arg(&request)
        .arg("-o")
        .arg(&out)
        .env_remove("TIPTRACK_PROGRESS")
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let took = t0.elapsed();
    assert!(piped.status.success(), "{piped:?}");
    assert!(
        took > Duration::from_millis(1200),
        "the computation must outlast the bar's delay to test anything: {took:?}"
    );
    let stderr = String::from_utf8_lossy(&piped.stderr);
    assert!(
        !stderr.contains('\u{1b}'),
        "escape codes on a pipe: {stderr:?}"
    );
    assert!(
        !stderr.contains("crane/plan ["),
        "a bar on a pipe: {stderr:?}"
    );
    assert!(!stderr.contains('%'), "{stderr:?}");

    // On a terminal: `script` runs the command on a pseudo-terminal and logs what it wrote.
    let has_script = std::process::Command::new("script")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_script {
        eprintln!("no `script` (util-linux): the terminal half is not checked");
        return;
    }
    let log = dir.join("tty.log");
    let cmd = format!(
        "{bin} run crane/plan {} -o {}",
        request.display(),
        out.display()
    );
    let tty = std::process::Command::new("script")
        .args(["-q", "-e", "-c", &cmd])
        .arg(&log)
        .env("TERM", "xterm")
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert!(tty.status.success(), "{tty:?}");
    let drawn = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        drawn.contains("crane/plan [") && drawn.contains('%'),
        "the bar must show on a terminal: {drawn:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn the_page_loads_its_jobs_script() {
    let app = tiptrack::http::app();
    let page = call(&app, "GET", "/", "", false).await;
    assert!(page
        .body
        .contains(r#"<script src="/playground/jobs.js" defer></script>"#));
    let js = call(&app, "GET", "/playground/jobs.js", "", false).await;
    assert_eq!(js.status, 200);
    assert!(js.content_type.starts_with("text/javascript"));
    // It posts computations as jobs, cancels with DELETE, and is driven by the keyboard too.
    for needle in [
        "respond-async",
        "\"DELETE\"",
        "Escape",
        "estimated_remaining_seconds",
    ] {
        assert!(js.body.contains(needle), "{needle}");
    }
}
