//! Every request in `examples/` runs through the `tiptrack run` command and succeeds.
//!
//! The endpoint comes from the file name: `crane-plan-test1-circle-8s.json` is a request for
//! `crane/plan`, `feedforward-robustness-arm-30deg.json` one for `feedforward/robustness`. A file
//! whose name maps to no endpoint fails the test, so a new example has to name its endpoint.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

// The prefix map is the service's own (`GET /v1/examples` names the endpoint the same way).
use tiptrack::http::playground::{endpoint_of, PREFIXES};

const BIN: &str = env!("CARGO_BIN_EXE_tiptrack");

fn examples() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .map(|entry| entry.expect("a directory entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

#[test]
fn file_names_map_to_endpoints() {
    assert_eq!(
        endpoint_of("crane-plan-test1-circle-8s.json"),
        Some("crane/plan")
    );
    assert_eq!(
        endpoint_of("feedforward-robustness-arm-30deg.json"),
        Some("feedforward/robustness")
    );
    assert_eq!(
        endpoint_of("feedforward-robustness-merge-x.json"),
        Some("feedforward/robustness/merge")
    );
    assert_eq!(
        endpoint_of("feedforward-arm-30deg.json"),
        Some("feedforward")
    );
    assert_eq!(endpoint_of("shapers-ei3.json"), Some("shapers"));
    assert_eq!(endpoint_of("mpc-simulate-arm.json"), Some("mpc/simulate"));
    assert_eq!(
        endpoint_of("cspr-simulate-square.json"),
        Some("cspr/simulate")
    );
    assert_eq!(
        endpoint_of("crane-plan.json"),
        None,
        "no name after the prefix"
    );
    assert_eq!(endpoint_of("crane-planner-x.json"), None);
    assert_eq!(endpoint_of("robot-plan-x.json"), None);
    assert_eq!(endpoint_of("crane-plan-x.yaml"), None);
}

/// Each endpoint the command knows has at least one example (the README shows one per endpoint).
#[test]
fn every_endpoint_has_an_example() {
    let covered: Vec<&str> = examples()
        .iter()
        .filter_map(|p| endpoint_of(p.file_name()?.to_str()?))
        .collect();
    for (name, _) in tiptrack::http::ENDPOINTS {
        assert!(
            covered.contains(name),
            "no file in examples/ for the endpoint `{name}`"
        );
    }
}

/// Runs every example as `tiptrack run ENDPOINT FILE` on as many threads as there are cores, and
/// expects exit status 0 and a JSON document on standard output.
#[test]
fn every_example_runs_through_the_cli() {
    let files = examples();
    assert!(!files.is_empty(), "examples/ is empty");
    let mut jobs = Vec::new();
    let mut failures = Vec::new();
    for path in &files {
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .to_string();
        match endpoint_of(&name) {
            Some(endpoint) => jobs.push((name, endpoint, path.clone())),
            None => failures.push(format!(
                "{name}: the file name maps to no endpoint (known prefixes: {})",
                PREFIXES
                    .iter()
                    .map(|(p, _)| *p)
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
        }
    }

    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::new());
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(2)
        .clamp(2, 8);
    let started = Instant::now();
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some((name, endpoint, path)) = jobs.get(i) else {
                    break;
                };
                let outcome = run_one(endpoint, path);
                results.lock().unwrap_or_else(|e| e.into_inner()).push((
                    name.clone(),
                    *endpoint,
                    outcome,
                ));
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    results.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, endpoint, outcome) in &results {
        match outcome {
            Ok(elapsed) => eprintln!("ok   {endpoint:24} {name} ({:.2} s)", elapsed.as_secs_f64()),
            Err(why) => failures.push(format!("{name} ({endpoint}): {why}")),
        }
    }
    eprintln!(
        "{} examples on {threads} threads in {:.1} s",
        results.len(),
        started.elapsed().as_secs_f64()
    );
    assert!(
        failures.is_empty(),
        "{} of {} examples failed:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
}

/// `tiptrack run ENDPOINT FILE`: the time it took, or why it failed.
fn run_one(endpoint: &str, path: &Path) -> Result<Duration, String> {
    let started = Instant::now();
    let out = Command::new(BIN)
        .arg("run")
        .arg(endpoint)
        .arg(path)
        .output()
        .map_err(|e| format!("cannot start {BIN}: {e}"))?;
    let elapsed = started.elapsed();
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let tail: String = stderr.chars().take(2000).collect();
        return Err(format!("{}; stderr:\n{tail}", out.status));
    }
    match serde_json::from_slice::<serde_json::Value>(&out.stdout) {
        Ok(serde_json::Value::Object(_)) => Ok(elapsed),
        Ok(other) => Err(format!(
            "standard output is JSON but not an object: {}",
            other.to_string().chars().take(200).collect::<String>()
        )),
        Err(e) => Err(format!(
            "standard output is not JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
                .chars()
                .take(200)
                .collect::<String>()
        )),
    }
}
