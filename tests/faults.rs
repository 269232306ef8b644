//! Faults against the real binary on 127.0.0.1: SIGTERM with computations running, half-sent
//! requests, clients that go away, computations past their time limit, and a bounded overload.
//! Every loop here is bounded in count and time; every server is killed when its test ends.

use std::io::{ErrorKind, Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde_json::json;

use crate::support::process::{eventually, example, example_with, head, request, Server};

/// A crane plan that takes about 10 s alone and checks its `Cancel` while it runs (a 1500 s move
/// at the 1 ms step, under the default step cap).
///
/// The tests below run beside the whole suite on a loaded 2-core CI machine, where a thread may
/// wait hundreds of milliseconds for a core: they wait on states (the slot is free, the process
/// exited), with bounds of a few seconds that a computation which ignored its `Cancel` (the rest
/// of these 10 s of CPU, longer on a loaded machine) would still overrun.
fn long_plan() -> String {
    let mut v: serde_json::Value =
        serde_json::from_str(&example("crane-plan-test1-circle-8s.json")).unwrap();
    v["timing"]["duration"] = json!(1500.0);
    v["output_step"] = json!(1.0);
    v.to_string()
}

fn ready(server: &Server) -> bool {
    request(
        server.addr,
        "GET",
        "/readyz",
        &[],
        b"",
        Duration::from_secs(2),
    )
    .map(|a| a.status == 200)
    .unwrap_or(false)
}

/// How long a prompt answer or a prompt stop may take on a loaded CI machine: far beyond the
/// milliseconds between two `Cancel` checks, far below the seconds of CPU a computation that
/// ignored them would still run.
/// Measured: a slot freed 3.0 s after its client left, with the suite's process tests beside it
/// and a load average of 26 on the 2 cores.
const PROMPT: Duration = Duration::from_secs(6);

fn metric(server: &Server, name: &str) -> f64 {
    server.metrics().get(name).copied().unwrap_or(0.0)
}

#[test]
fn a_computation_past_its_time_limit_answers_503_and_frees_its_slot() {
    let server = Server::start(&[
        ("TIPTRACK_TIME_LIMIT", "1"),
        ("TIPTRACK_MAX_CONCURRENT", "1"),
    ]);
    let a = server.request(
        "POST",
        "/v1/crane/plan",
        &long_plan(),
        Duration::from_secs(30),
    );
    assert_eq!(a.status, 503, "{}", a.text());
    assert_eq!(a.json()["type"], "https://tiptrack.dev/problems/deadline");
    // The handler answers 0.5 s past the limit at the latest (ANSWER_MARGIN), the computation
    // itself at its next check; the rest is scheduling on a loaded machine.
    assert!(
        a.elapsed < PROMPT + Duration::from_secs(1),
        "answered after {:?}, limit 1 s",
        a.elapsed
    );
    assert!(
        eventually(PROMPT, || ready(&server)),
        "the slot must be free after the deadline (the computation stopped)"
    );
    assert_eq!(metric(&server, "tiptrack_computations_running"), 0.0);
    // Counted once, whether the computation saw its deadline first or the handler answered first.
    assert_eq!(
        metric(
            &server,
            "tiptrack_deadline_hits_total{endpoint=\"crane/plan\"}"
        ),
        1.0
    );
    // The one slot serves the next request.
    let ok = server.request(
        "POST",
        "/v1/crane/plan",
        &example("crane-plan-test1-circle-8s.json"),
        Duration::from_secs(30),
    );
    assert_eq!(ok.status, 200, "{}", ok.text());
}

#[test]
fn a_computation_that_ignores_its_deadline_is_answered_at_the_deadline_anyway() {
    // The receptance analysis of a huge delay: its stability search does not stop by itself
    // (issue 10); the handler answers 503 shortly after the limit, and `/readyz`'s wedged count
    // says the slot is still held.
    let server = Server::start(&[
        ("TIPTRACK_TIME_LIMIT", "1"),
        ("TIPTRACK_MAX_CONCURRENT", "2"),
    ]);
    let body = example_with(
        "receptance-analyze-test1-thesis-gains.json",
        "/delays/velocity",
        json!(1e7),
    );
    let a = server.request(
        "POST",
        "/v1/receptance/analyze",
        &body,
        Duration::from_secs(30),
    );
    // Either the analysis refuses the scale (422) or it is cut at the deadline (503), promptly.
    assert!(
        a.status == 503 || a.status == 422,
        "{} {}",
        a.status,
        a.text()
    );
    // Before issue 10 it answered after 14-17 s (1e7), or never (1e9).
    assert!(
        a.elapsed < PROMPT + Duration::from_secs(1),
        "answered after {:?}, limit 1 s",
        a.elapsed
    );
    let h = server.request("GET", "/healthz", "", Duration::from_secs(2));
    assert_eq!(h.status, 200);
}

#[test]
fn sigterm_exits_within_the_grace_period_while_computations_run() {
    let mut server = Server::start(&[
        ("TIPTRACK_TIME_LIMIT", "300"),
        ("TIPTRACK_SHUTDOWN_GRACE", "2"),
        ("TIPTRACK_MAX_CONCURRENT", "4"),
    ]);
    let addr = server.addr;
    let stuck = example_with(
        "receptance-analyze-test1-thesis-gains.json",
        "/delays/velocity",
        json!(1e9),
    );
    let clients: Vec<_> = [
        ("/v1/crane/plan", long_plan()),
        ("/v1/receptance/analyze", stuck),
    ]
    .into_iter()
    .map(|(path, body)| {
        std::thread::spawn(move || {
            request(
                addr,
                "POST",
                path,
                &[],
                body.as_bytes(),
                Duration::from_secs(20),
            )
        })
    })
    .collect();
    assert!(
        eventually(Duration::from_secs(5), || metric(
            &server,
            "tiptrack_computations_running"
        ) >= 1.0),
        "the computations must have started"
    );
    std::thread::sleep(Duration::from_millis(300));
    let t0 = Instant::now();
    server.signal("TERM");
    let status = server.wait_exit(Duration::from_secs(2) + PROMPT + Duration::from_secs(2));
    let took = t0.elapsed();
    let status = status.unwrap_or_else(|| panic!("still running {took:?} after SIGTERM"));
    assert!(status.success(), "{status:?}");
    // The process exits at the end of the 2 s grace period at the latest (before issue 10 it
    // lived on until SIGKILL); the margin is scheduling on a loaded machine.
    assert!(
        took < Duration::from_secs(2) + PROMPT,
        "exit took {took:?}, grace 2 s"
    );
    for c in clients {
        // Each client got an answer (503 cancelled) or its connection closed; none hangs.
        if let Ok(a) = c.join().unwrap() {
            assert!(
                a.status == 503 || a.status == 422,
                "{} {}",
                a.status,
                a.text()
            );
        }
    }
    let warned = server
        .log_lines("WARN")
        .iter()
        .any(|l| l["message"].as_str().unwrap_or("").contains("cancelled"));
    assert!(
        warned,
        "the shutdown logs that it cancelled running computations"
    );
}

#[test]
fn half_sent_requests_time_out() {
    const HELD: Duration = Duration::from_secs(8);
    let server = Server::start(&[
        ("TIPTRACK_HEADER_TIMEOUT", "1"),
        ("TIPTRACK_BODY_TIMEOUT", "1"),
    ]);
    let t0 = Instant::now();
    let mut conns: Vec<(bool, TcpStream)> = (0..500)
        .map(|i| {
            let mut s = TcpStream::connect(server.addr).unwrap();
            if i % 2 == 0 {
                // Half a head.
                s.write_all(b"POST /v1/crane/plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Ty")
                    .unwrap();
            } else {
                // A whole head, a tenth of the body.
                s.write_all(head("POST", "/v1/crane/plan", &[], 1000).as_bytes())
                    .unwrap();
                s.write_all(&[b' '; 100]).unwrap();
            }
            s.set_read_timeout(Some(HELD)).unwrap();
            (i % 2 == 1, s)
        })
        .collect();
    // Meanwhile the service answers.
    let h = server.request("GET", "/healthz", "", Duration::from_secs(2));
    assert_eq!(h.status, 200);
    let mut body_timeouts = 0;
    for (had_head, s) in &mut conns {
        let mut raw = Vec::new();
        let r = s.read_to_end(&mut raw);
        // Closed (or reset) by the server; a read that times out is a connection still held.
        assert!(
            !matches!(&r, Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut)),
            "a half-sent request held for {:?}",
            t0.elapsed()
        );
        assert!(
            r.is_ok() || raw.is_empty(),
            "the server closes the connection"
        );
        if *had_head && raw.starts_with(b"HTTP/1.1 408") {
            body_timeouts += 1;
        }
    }
    // Both timeouts are 1 s (before issue 10 they were held for 21 s); the rest is opening 500
    // connections and scheduling on a loaded machine.
    let took = t0.elapsed();
    assert!(took < HELD, "500 half-sent requests held for {took:?}");
    assert!(
        body_timeouts > 200,
        "a stalled body is answered 408 ({body_timeouts} of 250)"
    );
}

#[test]
fn a_disconnected_clients_work_stops_and_frees_its_slot() {
    let server = Server::start(&[
        ("TIPTRACK_TIME_LIMIT", "120"),
        ("TIPTRACK_MAX_CONCURRENT", "1"),
    ]);
    let body = long_plan();
    let mut s = TcpStream::connect(server.addr).unwrap();
    s.write_all(head("POST", "/v1/crane/plan", &[], body.len()).as_bytes())
        .unwrap();
    s.write_all(body.as_bytes()).unwrap();
    assert!(
        eventually(Duration::from_secs(10), || !ready(&server)),
        "the one slot is busy"
    );
    std::thread::sleep(Duration::from_millis(300));
    let t0 = Instant::now();
    drop(s);
    assert!(
        eventually(PROMPT, || ready(&server)),
        "the slot must be freed once the client is gone, not when the plan ends"
    );
    let freed = t0.elapsed();
    eprintln!("slot freed {freed:?} after the client left");
    assert_eq!(
        metric(&server, "tiptrack_cancelled_total{endpoint=\"crane/plan\"}"),
        1.0
    );
    let ok = server.request(
        "POST",
        "/v1/crane/plan",
        &example("crane-plan-test1-circle-8s.json"),
        Duration::from_secs(30),
    );
    assert_eq!(ok.status, 200);
}

/// Ten times more clients than slots for a few seconds: refusals are immediate, successes keep
/// a bounded latency, memory stays bounded, the process survives, and the 503s are a few warning
/// lines, not one each.
#[test]
fn overload_is_shed_fast_with_bounded_latency_and_memory() {
    let slots = 2;
    let server = Server::start(&[
        ("TIPTRACK_MAX_CONCURRENT", &slots.to_string()),
        ("TIPTRACK_TIME_LIMIT", "10"),
    ]);
    let body = example("crane-plan-test1-circle-8s.json");
    // One request alone, for scale: the median of three, so that one unlucky moment of a loaded
    // machine does not set the scale.
    let mut alone: Vec<_> = (0..3)
        .map(|_| server.request("POST", "/v1/crane/plan", &body, Duration::from_secs(30)))
        .collect();
    assert!(alone.iter().all(|a| a.status == 200));
    alone.sort_by_key(|a| a.elapsed);
    let alone = alone.swap_remove(1);
    let rss_before = server.rss_kib().unwrap_or(0);
    let addr = server.addr;
    let run_for = Duration::from_secs(4);
    let workers: Vec<_> = (0..10 * slots)
        .map(|_| {
            let body = body.clone();
            std::thread::spawn(move || {
                let t0 = Instant::now();
                let mut out = Vec::new();
                while t0.elapsed() < run_for && out.len() < 2000 {
                    match request(
                        addr,
                        "POST",
                        "/v1/crane/plan",
                        &[],
                        body.as_bytes(),
                        Duration::from_secs(30),
                    ) {
                        Ok(a) => out.push((a.status, a.elapsed)),
                        Err(e) => {
                            eprintln!("request failed: {e}");
                            out.push((0, Duration::ZERO));
                        }
                    }
                    if out.last().is_some_and(|(s, _)| *s == 503) {
                        // A client that honours Retry-After would wait; this one retries soon.
                        std::thread::sleep(Duration::from_millis(5));
                    }
                }
                out
            })
        })
        .collect();
    let mut peak_rss = rss_before;
    while workers.iter().any(|w| !w.is_finished()) {
        peak_rss = peak_rss.max(server.rss_kib().unwrap_or(0));
        std::thread::sleep(Duration::from_millis(50));
    }
    let results: Vec<(u16, Duration)> = workers
        .into_iter()
        .flat_map(|w| w.join().unwrap())
        .collect();
    let quantile = |v: &[Duration], q: f64| -> Duration {
        let mut v = v.to_vec();
        v.sort();
        v.get(((v.len() as f64) * q) as usize)
            .or(v.last())
            .copied()
            .unwrap_or_default()
    };
    let ok: Vec<Duration> = results
        .iter()
        .filter(|(s, _)| *s == 200)
        .map(|r| r.1)
        .collect();
    let shed: Vec<Duration> = results
        .iter()
        .filter(|(s, _)| *s == 503)
        .map(|r| r.1)
        .collect();
    let other: Vec<_> = results
        .iter()
        .filter(|(s, _)| *s != 200 && *s != 503)
        .collect();
    let (ok_n, shed_n) = (ok.len(), shed.len());
    let (ok_p99, shed_p50, shed_p99) = (
        quantile(&ok[..], 0.99),
        quantile(&shed[..], 0.5),
        quantile(&shed[..], 0.99),
    );
    eprintln!(
        "overload: alone {:?}; {ok_n} ok (p99 {ok_p99:?}), {shed_n} shed (p50 {shed_p50:?}, p99 {shed_p99:?}), \
         {} other; RSS {rss_before} -> peak {peak_rss} KiB",
        alone.elapsed,
        other.len()
    );
    assert!(other.is_empty(), "only 200 and 503: {other:?}");
    assert!(ok_n >= 1 && shed_n >= 10, "{ok_n} ok, {shed_n} shed");
    // A 503 waits for no slot: immediate, but for the scheduling of a loaded machine (a refusal
    // that waited for a slot would take a computation's time, most of them).
    assert!(
        shed_p50 < Duration::from_millis(100) && shed_p99 < Duration::from_secs(1),
        "503s must be immediate: p50 {shed_p50:?}, p99 {shed_p99:?}"
    );
    // Two slots on a shared machine: a success waits at most for its own computation, slowed by
    // the others running beside it (a queue of the 20 clients would be 10 computations deep).
    let bound = alone.elapsed * 8 + Duration::from_secs(1);
    assert!(ok_p99 < bound, "success p99 {ok_p99:?} over {bound:?}");
    assert!(
        peak_rss < rss_before + 256 * 1024,
        "RSS grew from {rss_before} to {peak_rss} KiB"
    );
    let h = server.request("GET", "/healthz", "", Duration::from_secs(2));
    assert_eq!(h.status, 200, "still alive");
    let warnings = server
        .log_lines("WARN")
        .iter()
        .filter(|l| l["message"].as_str().unwrap_or("").contains("answered 503"))
        .count();
    assert!(
        (1..=3).contains(&warnings),
        "{shed_n} 503s logged as {warnings} warning lines"
    );
    assert!(server.log_lines("ERROR").is_empty(), "no errors logged");
    let m = server.metrics();
    assert_eq!(
        m.get("tiptrack_rejections_total{reason=\"overloaded\"}")
            .copied(),
        Some(shed_n as f64)
    );
}

#[test]
fn the_token_guards_everything_but_the_probes_and_metrics() {
    let server = Server::start(&[("TIPTRACK_TOKEN", "s3cret")]);
    let body = example("shapers-zv-crane.json");
    for path in ["/healthz", "/readyz", "/metrics"] {
        let a = server.request("GET", path, "", Duration::from_secs(5));
        assert_eq!(a.status, 200, "{path}");
    }
    let a = server.request("POST", "/v1/shapers", &body, Duration::from_secs(5));
    assert_eq!(a.status, 401);
    assert_eq!(a.headers["content-type"], "application/problem+json");
    assert!(a.headers["www-authenticate"].starts_with("Bearer"));
    let wrong = request(
        server.addr,
        "POST",
        "/v1/shapers",
        &[("Authorization", "Bearer nope")],
        body.as_bytes(),
        Duration::from_secs(5),
    )
    .unwrap();
    assert_eq!(wrong.status, 401);
    let right = request(
        server.addr,
        "POST",
        "/v1/shapers",
        &[("Authorization", "Bearer s3cret")],
        body.as_bytes(),
        Duration::from_secs(5),
    )
    .unwrap();
    assert_eq!(right.status, 200, "{}", right.text());
}

#[test]
fn cors_answers_only_the_listed_origins() {
    let server = Server::start(&[("TIPTRACK_CORS_ORIGINS", "https://app.example")]);
    let preflight = |origin: &str| {
        request(
            server.addr,
            "OPTIONS",
            "/v1/shapers",
            &[
                ("Origin", origin),
                ("Access-Control-Request-Method", "POST"),
                ("Access-Control-Request-Headers", "content-type"),
            ],
            b"",
            Duration::from_secs(5),
        )
        .unwrap()
    };
    let yes = preflight("https://app.example");
    assert_eq!(
        yes.headers
            .get("access-control-allow-origin")
            .map(String::as_str),
        Some("https://app.example")
    );
    let no = preflight("https://evil.example");
    assert!(!no.headers.contains_key("access-control-allow-origin"));
    // Without the variable there are no CORS headers at all.
    let plain = Server::start(&[]);
    let a = request(
        plain.addr,
        "OPTIONS",
        "/v1/shapers",
        &[
            ("Origin", "https://app.example"),
            ("Access-Control-Request-Method", "POST"),
        ],
        b"",
        Duration::from_secs(5),
    )
    .unwrap();
    assert!(!a.headers.contains_key("access-control-allow-origin"));
    assert_eq!(a.status, 405);
    assert_eq!(a.headers["content-type"], "application/problem+json");
    assert!(a.headers["allow"].contains("POST"));
}

#[test]
fn text_logs_have_no_colour_codes_off_a_terminal() {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_tiptrack"))
        .args(["serve", "--addr", "127.0.0.1:0"])
        .env("TIPTRACK_LOG_FORMAT", "text")
        .env("RUST_LOG", "tiptrack=info")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut out = child.stdout.take().unwrap();
    let mut buf = vec![0u8; 4096];
    let mut got = Vec::new();
    let t0 = Instant::now();
    while !String::from_utf8_lossy(&got).contains("limits")
        && t0.elapsed() < Duration::from_secs(10)
    {
        let n = out.read(&mut buf).unwrap_or(0);
        if n == 0 {
            break;
        }
        got.extend_from_slice(&buf[..n]);
    }
    let _ = child.kill();
    let _ = child.wait();
    let text = String::from_utf8_lossy(&got);
    assert!(text.contains("tiptrack listening"), "{text}");
    assert!(!text.contains('\u{1b}'), "ANSI escapes in a pipe: {text:?}");
}

/// A linear chain of `n` masses (unit masses, unit springs, light damping), forced at the first
/// and observed at a mix of the first and the last: a plant whose feedforward setup (the alpha
/// search over eigenvalue problems of `2 (n - 1)` states, the RK4 maps) is heavy matrix work.
fn chain_feedforward(n: usize, duration: f64) -> String {
    let diag = |d: f64| -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| (0..n).map(|j| if i == j { d } else { 0.0 }).collect())
            .collect()
    };
    let stiffness: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| match (i, j) {
                    _ if i == j && i + 1 < n => 2.0,
                    _ if i == j => 1.0,
                    _ if i.abs_diff(j) == 1 => -1.0,
                    _ => 0.0,
                })
                .collect()
        })
        .collect();
    let input: Vec<Vec<f64>> = (0..n)
        .map(|i| vec![if i == 0 { 1.0 } else { 0.0 }])
        .collect();
    let mut output = vec![0.0; n];
    output[0] = 0.5;
    output[n - 1] = 1.0;
    json!({
        "plant": {"kind": "linear", "mass": diag(1.0), "damping": diag(0.1),
                  "stiffness": stiffness, "input": input, "output": [output]},
        "reference": {"kind": "moves", "start": [0.0],
                      "segments": [{"to": [0.01], "duration": duration, "law": "poly5"}, {"dwell": 0.5}]},
        "step": 0.001, "output_step": 0.01
    })
    .to_string()
}

/// Issue 10: the feedforward of a 200-DOF linear plant spent 12 s in its setup under a 2 s
/// limit. The setup checks the deadline too: the answer is a 503 at the limit, and the slot is
/// free right after (the computation stopped, it is not merely abandoned).
#[test]
fn a_200_dof_feedforward_stops_at_the_deadline_in_its_setup() {
    let server = Server::start(&[
        ("TIPTRACK_TIME_LIMIT", "2"),
        ("TIPTRACK_MAX_CONCURRENT", "1"),
    ]);
    let a = server.request(
        "POST",
        "/v1/feedforward",
        &chain_feedforward(200, 100.0),
        Duration::from_secs(60),
    );
    assert_eq!(a.status, 503, "{}", a.text());
    assert_eq!(a.json()["type"], "https://tiptrack.dev/problems/deadline");
    // The handler answers 0.5 s past the limit at the latest; the margin beyond covers a loaded
    // machine (3.2 s measured at a load average of 26; before the fix the slot stayed wedged for
    // over a minute).
    assert!(
        a.elapsed < Duration::from_secs(2) + PROMPT,
        "answered after {:?}, limit 2 s",
        a.elapsed
    );
    assert!(
        eventually(PROMPT, || ready(&server)),
        "the computation must stop (and free its slot) at the deadline"
    );
    assert_eq!(metric(&server, "tiptrack_computations_wedged"), 0.0);
}
