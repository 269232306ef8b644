use std::io::{Read, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_tiptrack");

fn example(name: &str) -> String {
    format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn run_computes_the_same_plan_as_the_service_and_bad_input_exits_2() {
    let out = Command::new(BIN)
        .args([
            "run",
            "crane/plan",
            &example("crane-plan-test1-circle-8s.json"),
            "--format",
            "csv",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = String::from_utf8(out.stdout).unwrap();
    assert!(csv.starts_with("t_s,platform_x_m"));
    assert_eq!(csv.lines().count(), 1 + 876);
    let out = run_with_stdin(
        &["run", "crane/plan", "-"],
        br#"{"crane": {"cable_length": -1}}"#,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("application/problem")
            || String::from_utf8_lossy(&out.stderr).contains("\"status\"")
    );
}

#[test]
fn endpoints_and_openapi_commands_answer() {
    let out = Command::new(BIN).arg("endpoints").output().unwrap();
    let names = String::from_utf8(out.stdout).unwrap();
    for (name, _) in tiptrack::http::ENDPOINTS {
        assert!(names.lines().any(|l| l == *name), "{name}");
    }
    let out = Command::new(BIN).arg("openapi").output().unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(doc["paths"]["/v1/crane/plan"].is_object());
    assert_eq!(
        Command::new(BIN)
            .arg("--bogus")
            .output()
            .unwrap()
            .status
            .code(),
        Some(2)
    );
}

/// `tiptrack` with no arguments serves (on `TIPTRACK_ADDR` here, so the test needs no fixed port).
#[test]
fn no_arguments_serves_healthz() {
    let addr = "127.0.0.1:18657";
    let mut child = Command::new(BIN)
        .env("TIPTRACK_ADDR", addr)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut body = String::new();
    while Instant::now() < deadline {
        if let Ok(mut s) = std::net::TcpStream::connect(addr) {
            s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
                .unwrap();
            s.read_to_string(&mut body).unwrap();
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        body.starts_with("HTTP/1.1 200") && body.ends_with("ok"),
        "{body:?}"
    );
}

/// Read the first bytes of a command's output, close the pipe (as `| head` does) and return how
/// the command ended and what it wrote to stderr.
fn closed_early(args: &[&str]) -> (std::process::ExitStatus, String) {
    let mut child = Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut head = [0u8; 64];
    stdout.read_exact(&mut head).unwrap();
    drop(stdout);
    let out = child.wait_with_output().unwrap();
    (
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Issue 11: `tiptrack openapi | head` and `tiptrack run ... | head` end quietly with success.
/// The outputs (143 kB, 180 kB, 150 kB) are larger than a pipe's buffer, so the write meets the
/// closed pipe. A request with warnings writes them (and nothing else) on stderr; one without
/// writes nothing there.
#[test]
fn a_closed_pipe_is_a_normal_end() {
    let (status, stderr) = closed_early(&["openapi"]);
    assert!(status.success(), "{status:?}: {stderr}");
    assert_eq!(stderr, "");
    // The thesis's plan at 16 ms warns of aliasing (ERRATA item 23).
    let plan = example("crane-plan-test1-circle-8s.json");
    let (status, stderr) = closed_early(&["run", "crane/plan", &plan, "--format", "csv"]);
    assert!(status.success(), "{status:?}: {stderr}");
    assert!(!stderr.is_empty());
    assert!(
        stderr.lines().all(|l| l.starts_with("warning: aliasing")),
        "{stderr}"
    );
    assert!(
        !stderr.contains("panick") && !stderr.contains("Broken pipe"),
        "{stderr}"
    );
    let shape = example("crane-shape-zv-test1-circle-8s.json");
    let (status, stderr) = closed_early(&["run", "crane/shape", &shape, "--format", "csv"]);
    assert!(status.success(), "{status:?}: {stderr}");
    assert_eq!(stderr, "");
}

/// Issue 11: the response's warnings go to stderr, one `warning: ...` line each, and stdout stays
/// the result alone (a CSV that parses, the same table as without warnings).
#[test]
fn warnings_go_to_stderr_and_stdout_stays_the_result() {
    let plan = example("crane-plan-auto-beta-limits.json");
    let out = Command::new(BIN)
        .args(["run", "crane/plan", &plan, "--format", "csv"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let stderr = String::from_utf8(out.stderr).unwrap();
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    // The warning carries the numbers: the Nyquist frequency of 16 ms is pi / 0.016 = 196.3 rad/s.
    assert!(
        lines[0].starts_with("warning: aliasing") && lines[0].contains("196.3 rad/s"),
        "{stderr}"
    );
    let csv = String::from_utf8(out.stdout).unwrap();
    let mut rows = csv.lines();
    let header = rows.next().unwrap();
    assert!(header.starts_with("t_s,platform_x_m"), "{header}");
    let width = header.split(',').count();
    assert!(rows
        .all(|r| r.split(',').count() == width && r.split(',').all(|v| v.parse::<f64>().is_ok())));
}

/// Issue 11: `tiptrack run feedforward ... --strict` refuses a result that misses its limits
/// (exit 2, the problem on stderr, nothing on stdout); without `--strict` it is written, with a
/// warning naming the limit.
#[test]
fn strict_refuses_a_feedforward_outside_its_limits() {
    let mut body: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(example("feedforward-contract.json")).unwrap(),
    )
    .unwrap();
    // A tracking-error bound no verification reaches.
    body["limits"] = serde_json::json!({"max_tracking_error": 1e-300});
    let run = |strict: bool| {
        let mut args = vec!["run", "feedforward", "-", "--format", "csv"];
        if strict {
            args.push("--strict");
        }
        run_with_stdin(&args, body.to_string().as_bytes())
    };
    let out = run(true);
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let problem: serde_json::Value = serde_json::from_slice(&out.stderr).unwrap();
    assert_eq!(problem["status"], 422);
    assert_eq!(
        problem["errors"][0]["pointer"],
        "/limits/max_tracking_error"
    );
    let out = run(false);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("t_s,"));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.starts_with("warning: the result misses its limits: max tracking error"),
        "{stderr}"
    );
}

/// `tiptrack ARGS` with `stdin` written to its standard input; its status and both outputs.
fn run_with_stdin(args: &[&str], stdin: &[u8]) -> std::process::Output {
    let mut child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(stdin).unwrap();
    child.wait_with_output().unwrap()
}
