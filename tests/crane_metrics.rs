//! Every reported number of the crane examples, before and after a change: the guard that a
//! speed-up leaves the results alone (issue 14: every metric changes by less than 1e-9 relative).
//!
//! `TIPTRACK_METRICS_SNAPSHOT=FILE cargo test --test tests crane_metrics -- --ignored` writes the
//! metrics of every `examples/crane-*.json` request (and of `feedforward-crane-circle.json`) to
//! FILE when it does not exist, and otherwise compares them with FILE and fails on a relative
//! change of 1e-9 or more (with an absolute floor of 1e-15, for values that are zero to roundoff).

use std::collections::BTreeMap;

use serde_json::Value;
use tiptrack::contract::{Budget, Format};

/// Largest accepted relative change of a metric.
const TOLERANCE: f64 = 1e-9;

/// The endpoint of a crane example (the crane family and the crane feedforward), from its file
/// name, by the service's own prefix map.
fn endpoint_of(file: &str) -> Option<&'static str> {
    if !(file.starts_with("crane-") || file.starts_with("feedforward-crane-")) {
        return None;
    }
    tiptrack::http::playground::endpoint_of(file)
}

/// Numeric leaves below any key that names metrics, settings or poles, by JSON pointer.
fn collect(v: &Value, ptr: &str, inside: bool, out: &mut BTreeMap<String, f64>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let hit = inside
                    || k.contains("metrics")
                    || k.contains("settings")
                    || k.contains("poles")
                    || k == "delay"
                    || k == "beta";
                collect(x, &format!("{ptr}/{k}"), hit, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                collect(x, &format!("{ptr}/{i}"), inside, out);
            }
        }
        Value::Number(n) if inside => {
            out.insert(ptr.to_string(), n.as_f64().unwrap_or(f64::NAN));
        }
        _ => {}
    }
}

fn snapshot() -> BTreeMap<String, f64> {
    let dir = format!("{}/examples", env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|f| endpoint_of(f).is_some())
        .collect();
    files.sort();
    let mut out = BTreeMap::new();
    for file in files {
        let name = endpoint_of(&file).unwrap();
        let body = std::fs::read(format!("{dir}/{file}")).unwrap();
        let run = tiptrack::http::ENDPOINTS
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap()
            .1;
        let text = run(&body, &Format::Json.into(), &Budget::unlimited())
            .unwrap()
            .body;
        let v: Value = serde_json::from_str(&text).unwrap();
        collect(&v, &file, false, &mut out);
    }
    out
}

#[test]
#[ignore = "writes or compares a snapshot named by TIPTRACK_METRICS_SNAPSHOT"]
fn crane_metrics_match_the_snapshot() {
    let Ok(path) = std::env::var("TIPTRACK_METRICS_SNAPSHOT") else {
        panic!("set TIPTRACK_METRICS_SNAPSHOT to the snapshot file");
    };
    let now = snapshot();
    assert!(now.len() > 100, "only {} metrics found", now.len());
    let Ok(text) = std::fs::read_to_string(&path) else {
        std::fs::write(&path, serde_json::to_string_pretty(&now).unwrap()).unwrap();
        eprintln!("wrote {} metrics to {path}", now.len());
        return;
    };
    let before: BTreeMap<String, f64> = serde_json::from_str(&text).unwrap();
    assert_eq!(
        before.keys().collect::<Vec<_>>(),
        now.keys().collect::<Vec<_>>(),
        "the set of metrics changed"
    );
    let mut worst = (0.0f64, String::new());
    for (k, b) in &before {
        let a = now[k];
        let rel = (a - b).abs() / b.abs().max(1e-15);
        let rel = if (a - b).abs() <= 1e-15 { 0.0 } else { rel };
        if rel > worst.0 {
            worst = (rel, k.clone());
        }
    }
    eprintln!(
        "{} metrics; largest relative change {:e} at {}",
        now.len(),
        worst.0,
        worst.1
    );
    assert!(worst.0 < TOLERANCE, "{} changed by {:e}", worst.1, worst.0);
}
