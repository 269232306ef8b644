//! Unit tests of `jobs.rs`.

use super::*;

#[test]
fn prefer_parsing_follows_rfc_7240() {
    let mut h = HeaderMap::new();
    assert!(!prefers_async(&h));
    h.insert("prefer", HeaderValue::from_static("return=minimal"));
    assert!(!prefers_async(&h));
    h.append(
        "prefer",
        HeaderValue::from_static("Respond-Async; foo, wait=10"),
    );
    assert!(prefers_async(&h));
    let mut h = HeaderMap::new();
    h.insert("prefer", HeaderValue::from_static("wait=5, respond-async"));
    assert!(prefers_async(&h));
    let mut h = HeaderMap::new();
    h.insert("prefer", HeaderValue::from_static("respond-asynchronously"));
    assert!(!prefers_async(&h));
}

fn rendered(bytes: usize) -> Rendered {
    Rendered {
        body: format!("\"{}\"", "x".repeat(bytes - 2)),
        media_type: "application/json",
        verdict: None,
    }
}

fn store(max_jobs: usize, max_result_bytes: usize, ttl: Duration) -> Jobs {
    Jobs::new(JobsConfig {
        max_jobs,
        ttl,
        max_result_bytes,
        time_limit: None,
    })
}

#[test]
fn results_past_the_byte_cap_expire_oldest_first() {
    let jobs = store(10, 250, DEFAULT_TTL);
    let ids: Vec<String> = (0..3).map(|_| jobs.insert("x").unwrap()).collect();
    for id in &ids {
        assert!(jobs.start(id, Cancel::never()));
        jobs.finish(id, Ok(rendered(100)));
        std::thread::sleep(Duration::from_millis(2));
    }
    // 300 bytes > 250: the first result is dropped, the other two kept.
    let states: Vec<JobState> = ids.iter().map(|i| jobs.get(i).unwrap().state).collect();
    assert_eq!(
        states,
        [JobState::Expired, JobState::Succeeded, JobState::Succeeded]
    );
    assert_eq!(jobs.lock().result_bytes, 200);
    // One result alone over the cap fails its job.
    let big = jobs.insert("x").unwrap();
    jobs.start(&big, Cancel::never());
    jobs.finish(&big, Ok(rendered(251)));
    let r = jobs.get(&big).unwrap();
    assert_eq!(r.state, JobState::Failed);
    assert_eq!(r.problem.unwrap().status, 507);
    // Deleting a finished job frees its bytes.
    jobs.delete(&ids[2]).unwrap();
    assert_eq!(jobs.lock().result_bytes, 100);
    assert!(jobs.get(&ids[2]).is_none());
}

#[test]
fn the_count_is_capped_and_finished_jobs_expire() {
    let jobs = store(2, DEFAULT_MAX_RESULT_BYTES, Duration::from_millis(30));
    let a = jobs.insert("x").unwrap();
    let _b = jobs.insert("x").unwrap();
    assert!(jobs.insert("x").is_err());
    jobs.start(&a, Cancel::never());
    jobs.finish(&a, Ok(rendered(10)));
    assert!(
        jobs.insert("x").is_err(),
        "a finished job counts until it expires"
    );
    std::thread::sleep(Duration::from_millis(40));
    assert!(jobs.get(&a).is_none(), "expired after the TTL");
    assert_eq!(jobs.lock().result_bytes, 0);
    assert!(jobs.insert("x").is_ok());
}

#[test]
fn delete_cancels_a_running_job_and_keeps_it_cancelled() {
    let jobs = store(4, DEFAULT_MAX_RESULT_BYTES, DEFAULT_TTL);
    let id = jobs.insert("x").unwrap();
    let cancel = Cancel::never();
    assert!(jobs.start(&id, cancel.clone()));
    cancel.report(0.25);
    let r = jobs.get(&id).unwrap();
    assert_eq!(r.state, JobState::Running);
    assert_eq!(r.progress, 0.25);
    assert!(r.estimated_remaining_seconds.is_some());
    let d = jobs.delete(&id).unwrap();
    assert_eq!(d.state, JobState::Cancelled);
    assert!(cancel.is_cancelled());
    // The computation's own end does not overwrite the cancellation.
    jobs.finish(&id, Err(ApiError::Cancelled));
    let r = jobs.get(&id).unwrap();
    assert_eq!(r.state, JobState::Cancelled);
    assert_eq!(r.progress, 0.25);
    assert!(r.result.is_none());
    // A queued job cancelled before its slot never starts.
    let q = jobs.insert("x").unwrap();
    jobs.delete(&q).unwrap();
    assert!(!jobs.start(&q, Cancel::never()));
}

#[test]
fn a_json_result_is_inlined_as_json_and_text_as_a_string() {
    let json = JobResult(Arc::new(Rendered {
        body: "{\"a\":[1,2]}".into(),
        media_type: "application/json",
        verdict: None,
    }));
    assert_eq!(serde_json::to_string(&json).unwrap(), "{\"a\":[1,2]}");
    let csv = JobResult(Arc::new(Rendered {
        body: "t,x\n0,1\n".into(),
        media_type: "text/csv; charset=utf-8",
        verdict: None,
    }));
    assert_eq!(serde_json::to_string(&csv).unwrap(), "\"t,x\\n0,1\\n\"");
}
