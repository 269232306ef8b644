//! Issue 11, controller-ready outputs: per-axis and jerk limits on the executed motion, the
//! Nyquist warning and bound, every value error beside the missing fields, the verdict headers
//! readable by a browser, and every published example answered with 200.

use axum::http::StatusCode;
use serde_json::{json, Value};
use tiptrack::numeric::CubicSpline;

use crate::support::*;

const PLAN: &str = "/v1/crane/plan";

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn pair(v: &Value) -> [f64; 2] {
    [f(&v[0]), f(&v[1])]
}

fn series(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(f).collect()
}

/// The largest `|p|` of the response's `internal_dynamics_poles`.
fn fastest_pole(d: &Value) -> f64 {
    d["internal_dynamics_poles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| f(&p["re"]).hypot(f(&p["im"])))
        .fold(0.0, f64::max)
}

/// Every pointer of `want` is among the reported `pointers`.
fn assert_reported(pointers: &[String], want: &[&str]) {
    for w in want {
        assert!(
            pointers.iter().any(|q| q == w),
            "{w} missing from {pointers:?}"
        );
    }
}

/// Knot second derivatives of the clamped cubic spline (zero end slopes) through `y` at step `h`,
/// from the pieces of [`CubicSpline`] (itself checked against cubic data in `numeric::spline`).
fn clamped_second_derivatives(y: &[f64], h: f64) -> Vec<f64> {
    let spline = CubicSpline::clamped(0.0, h, y.to_vec(), 0.0, 0.0);
    let pieces = spline.pieces();
    let [_, _, c2, c3] = pieces[pieces.len() - 1];
    pieces
        .iter()
        .map(|p| 2.0 * p[2])
        .chain([2.0 * c2 + 6.0 * c3 * h])
        .collect()
}

/// Largest `|d^k x / dt^k|` estimated by the k-th divided difference of uniform samples.
fn divided(x: &[f64], k: usize, h: f64) -> f64 {
    let mut d = x.to_vec();
    for _ in 0..k {
        d = d.windows(2).map(|w| (w[1] - w[0]) / h).collect();
    }
    d.iter().fold(0.0, |m, v| m.max(v.abs()))
}

#[tokio::test]
async fn value_errors_are_reported_beside_the_missing_fields() {
    // The request: the missing fields and the negative length in one answer.
    let r = post(PLAN, &json!({"crane": {"cable_length": -1}})).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    let p = r.pointers();
    assert_reported(
        &p,
        &[
            "/crane/load_mass",
            "/path",
            "/timing",
            "/crane/cable_length",
        ],
    );
    // Per-field entries carry RFC 9457's `detail`.
    let errors = r.json()["errors"].clone();
    assert!(errors
        .as_array()
        .unwrap()
        .iter()
        .all(|e| e["detail"].is_string()));
    // A type error beside value errors, on crane/shape, crane/compare and shapers.
    let mut shape = example("crane-shape-zv-test1-circle-8s.json");
    shape["crane"]["gravity"] = json!("high");
    shape["crane"]["load_mass"] = json!(-2.0);
    shape["step"] = json!(-1.0);
    let p = post("/v1/crane/shape", &shape).await.pointers();
    assert_reported(&p, &["/crane/gravity", "/crane/load_mass", "/step"]);
    let mut compare = example("crane-compare-test1-circle-8s.json");
    compare["timing"]["start"] = json!("late");
    compare["crane"]["cable_length"] = json!(0.0);
    let p = post("/v1/crane/compare", &compare).await.pointers();
    assert_reported(&p, &["/timing/start", "/crane/cable_length"]);
    // A number where an enum is expected: valid JSON, so a 422 at the field, not a 400.
    compare["timing"]["law"] = json!(7);
    let p = post("/v1/crane/compare", &compare).await.pointers();
    assert_reported(&p, &["/timing/law", "/timing/start", "/crane/cable_length"]);
    let p = post(
        "/v1/shapers",
        &json!({"kind": "zv", "modes": [{"damping_ratio": 0.01}], "tolerance": -1}),
    )
    .await
    .pointers();
    assert!(
        p.iter().any(|q| q.starts_with("/modes/0/frequency")),
        "{p:?}"
    );
    assert!(p.iter().any(|q| q == "/tolerance"), "{p:?}");
}

#[tokio::test]
async fn per_axis_and_jerk_limits_are_reported_and_respected_by_the_automatic_beta() {
    let mut body = example("crane-plan-auto-beta-limits.json");
    // The thesis's beta: its executed motion is the reference for the bounds below.
    body["beta"] = json!(0.9999);
    let free = post(PLAN, &body).await;
    assert_eq!(free.status, StatusCode::OK, "{}", free.body);
    let free = free.json();
    let m = &free["metrics"];
    let (v, a, j) = (
        pair(&m["peak_platform_velocity_xy"]),
        pair(&m["peak_platform_acceleration_xy"]),
        pair(&m["peak_platform_jerk_xy"]),
    );
    // The clamped cubic spline through the points has its peak acceleration at a knot and a
    // constant jerk per interval; its velocity attains every secant slope.
    let h = f(&free["settings"]["output_step"]);
    for (i, axis) in ["x", "y"].iter().enumerate() {
        let x = series(&free["platform"][axis]);
        let m = clamped_second_derivatives(&x, h);
        let amax = m.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let jmax = m
            .windows(2)
            .fold(0.0f64, |a, w| a.max(((w[1] - w[0]) / h).abs()));
        assert!(
            (a[i] - amax).abs() <= 1e-6 * amax.max(1.0),
            "{axis}: a {} / {amax}",
            a[i]
        );
        assert!(
            (j[i] - jmax).abs() <= 1e-6 * jmax.max(1.0),
            "{axis}: j {} / {jmax}",
            j[i]
        );
        let d1 = divided(&x, 1, h);
        assert!(v[i] >= d1 * (1.0 - 1e-9), "{axis}: v {} / {d1}", v[i]);
    }
    let jerk = f(&m["peak_platform_jerk"]);
    assert!(jerk >= j[0].max(j[1]) && jerk <= j[0].hypot(j[1]) * (1.0 + 1e-12));
    eprintln!("beta 0.9999 executed at 16 ms: v {v:?} a {a:?} j {j:?} m/s.., jerk {jerk}");

    // Per-axis bounds at half the executed peaks of beta = 0.9999: the given beta misses them,
    // the automatic beta is lowered until its executed motion meets them.
    let limits = json!({
        "max_acceleration": [0.5 * a[0], 0.5 * a[1]],
        "max_jerk": [0.5 * j[0], 0.5 * j[1]],
    });
    body["limits"] = limits.clone();
    let r = post(PLAN, &body).await;
    let d = r.json();
    assert_eq!(d["metrics"]["within_limits"], false);
    let names = d["metrics"]["violated_limits"].clone();
    assert!(
        names.as_array().unwrap().iter().any(|n| n == "max_jerk"),
        "{names}"
    );
    let header = r.headers["tiptrack-violations"]
        .to_str()
        .unwrap()
        .to_string();
    assert!(
        header.contains("max_acceleration") && header.contains("max_jerk"),
        "{header}"
    );

    body.as_object_mut().unwrap().remove("beta");
    let d = post(PLAN, &body).await.json();
    assert_eq!(d["settings"]["beta_rule"], "limits", "{}", d["settings"]);
    assert!(f(&d["settings"]["beta"]) < 0.9999);
    let m = &d["metrics"];
    assert_eq!(m["within_limits"], true, "{m}");
    let (a2, j2) = (
        pair(&m["peak_platform_acceleration_xy"]),
        pair(&m["peak_platform_jerk_xy"]),
    );
    for i in 0..2 {
        assert!(a2[i] <= 0.5 * a[i] && j2[i] <= 0.5 * j[i], "{m}");
    }
    // A norm bound on the jerk works the same way.
    body["limits"] = json!({"platform_jerk": 0.5 * jerk});
    let d = post(PLAN, &body).await.json();
    assert_eq!(d["metrics"]["within_limits"], true);
    assert!(f(&d["metrics"]["peak_platform_jerk"]) <= 0.5 * jerk);

    // Bad bounds point at the entry.
    body["limits"] = json!({"max_velocity": [1.0, -1.0], "max_jerk": [0.0, 1.0]});
    let p = post(PLAN, &body).await.pointers();
    assert_eq!(p, ["/limits/max_velocity/1", "/limits/max_jerk/0"]);
}

#[tokio::test]
async fn poles_above_nyquist_warn_and_nyquist_fraction_keeps_the_points_consistent() {
    let body = example("crane-plan-auto-beta-limits.json");
    let r = post(PLAN, &body).await;
    let d = r.json();
    let s = &d["settings"];
    let nyquist = f(&s["nyquist_frequency_rad_s"]);
    assert!((nyquist - std::f64::consts::PI / 0.016).abs() < 1e-9);
    let fastest = fastest_pole(&d);
    assert!(fastest > nyquist, "{fastest} {nyquist}");
    let w = s["warnings"].as_array().unwrap();
    assert_eq!(w.len(), 1, "{s}");
    assert!(w[0].as_str().unwrap().starts_with("aliasing"));
    let header = r.headers["tiptrack-warnings"].to_str().unwrap();
    assert!(header.starts_with("aliasing"), "{header}");

    // With the bound: every pole below half the Nyquist frequency, no warning, and the points
    // agree with the motion executed from them (the acceleration samples no longer jump).
    let mut bounded = body.clone();
    bounded["nyquist_fraction"] = json!(0.5);
    let r = post(PLAN, &bounded).await;
    let b = r.json();
    let s = &b["settings"];
    assert_eq!(s["nyquist_fraction"], 0.5);
    assert!(["nyquist", "limits"].contains(&s["beta_rule"].as_str().unwrap()));
    let fastest = fastest_pole(&b);
    assert!(fastest <= 0.5 * nyquist * (1.0 + 1e-9), "{fastest}");
    assert!(s["warnings"].as_array().unwrap().is_empty());
    assert!(!r.headers.contains_key("tiptrack-warnings"));
    // Consistency: the sampled accelerations against the second divided differences of the
    // sampled positions (what the controller's spline sees), worst sample, relative to the peak.
    let mismatch = |d: &Value| {
        let h = f(&d["settings"]["output_step"]);
        let x = series(&d["platform"]["x"]);
        let ax = series(&d["platform"]["ax"]);
        let peak = ax.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        (1..x.len() - 1)
            .map(|i| ((x[i + 1] - 2.0 * x[i] + x[i - 1]) / (h * h) - ax[i]).abs())
            .fold(0.0, f64::max)
            / peak
    };
    let (before, after) = (mismatch(&d), mismatch(&b));
    let e = |d: &Value, k: &str| f(&d[k]["max_tracking_error"]);
    let (ratio_before, ratio_after) = (
        e(&d, "metrics") / e(&d, "metrics_at_step"),
        e(&b, "metrics") / e(&b, "metrics_at_step"),
    );
    eprintln!(
        "nyquist_fraction 0.5: beta {} -> {}, sample mismatch {before:.3} -> {after:.3}, \
         max tracking error executed {:.3e} / at step {:.3e} -> {:.3e} / {:.3e}",
        d["settings"]["beta"],
        s["beta"],
        e(&d, "metrics"),
        e(&d, "metrics_at_step"),
        e(&b, "metrics"),
        e(&b, "metrics_at_step")
    );
    // The points now agree with the motion executed from them, and that motion tracks as the
    // plan at step does.
    assert!(after < before, "{before} -> {after}");
    assert!(
        ratio_after < ratio_before,
        "{ratio_before} -> {ratio_after}"
    );
    // A given beta with the bound is a contradiction, and the fraction is in (0, 1].
    let mut both = bounded.clone();
    both["beta"] = json!(0.99);
    assert_eq!(post(PLAN, &both).await.pointers(), ["/nyquist_fraction"]);
    bounded["nyquist_fraction"] = json!(1.5);
    assert_eq!(post(PLAN, &bounded).await.pointers(), ["/nyquist_fraction"]);
}

#[tokio::test]
async fn cors_exposes_the_verdict_headers() {
    let config = tiptrack::http::Config {
        cors_origins: vec!["https://app.example".into()],
        ..Default::default()
    };
    let app = tiptrack::http::app_with(config);
    let req = axum::http::Request::builder()
        .method("POST")
        .uri("/v1/crane/plan")
        .header("content-type", "application/json")
        .header("origin", "https://app.example")
        .body(axum::body::Body::from(
            example("crane-plan-test1-circle-8s.json").to_string(),
        ))
        .unwrap();
    let res = tower::ServiceExt::oneshot(app, req).await.unwrap();
    assert_eq!(res.status(), StatusCode::OK);
    let exposed = res.headers()["access-control-expose-headers"]
        .to_str()
        .unwrap()
        .to_ascii_lowercase();
    for h in [
        "tiptrack-within-limits",
        "tiptrack-max-tracking-error",
        "tiptrack-violations",
        "tiptrack-warnings",
    ] {
        assert!(exposed.contains(h), "{exposed}");
    }
}

/// Requests whose published example is known not to compute, with the reason; an entry that
/// starts to pass fails the test, so that the list only shrinks.
const KNOWN_FAILURES: &[(&str, &str)] = &[];

#[tokio::test]
async fn every_example_and_every_openapi_example_is_answered_with_200() {
    let doc: Value = serde_json::from_str(
        &std::fs::read_to_string(format!(
            "{}/openapi/openapi.json",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap(),
    )
    .unwrap();
    let mut bodies: Vec<(String, String, Value)> = Vec::new();
    // The files of examples/, each posted to the operation its name names.
    let dir = format!("{}/examples", env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json"))
        .collect();
    files.sort();
    for name in &files {
        let endpoint = tiptrack::http::playground::endpoint_of(name)
            .unwrap_or_else(|| panic!("{name}: no endpoint"));
        bodies.push((
            format!("examples/{name}"),
            format!("/v1/{endpoint}"),
            example(name),
        ));
    }
    // Every request-body example of the document: named examples and the schema's own.
    let mut named = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        let Some(op) = item.get("post") else { continue };
        let content = &op["requestBody"]["content"]["application/json"];
        for (name, ex) in content["examples"].as_object().into_iter().flatten() {
            named += 1;
            bodies.push((
                format!("{path} example {name}"),
                path.clone(),
                ex["value"].clone(),
            ));
        }
        if let Some(r) = content["schema"]["$ref"].as_str() {
            let schema = r.trim_start_matches("#/components/schemas/");
            let ex = &doc["components"]["schemas"][schema]["example"];
            assert!(!ex.is_null(), "{path}: schema {schema} has no example");
            bodies.push((format!("{path} schema example"), path.clone(), ex.clone()));
        }
    }
    assert!(
        named >= files.len(),
        "{named} named examples for {} files",
        files.len()
    );
    let mut failures = Vec::new();
    for (label, path, body) in &bodies {
        let r = post(path, body).await;
        let known = KNOWN_FAILURES.iter().find(|(l, _)| l == label);
        match (r.status == StatusCode::OK, known) {
            (true, None) | (false, Some(_)) => {}
            (true, Some(_)) => failures.push(format!(
                "{label}: passes now; remove it from KNOWN_FAILURES"
            )),
            (false, None) => failures.push(format!(
                "{label}: {} {}",
                r.status,
                &r.body[..r.body.len().min(300)]
            )),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[tokio::test]
async fn operation_ids_say_what_they_do_and_a_server_is_listed() {
    let doc = tiptrack::http::openapi();
    let doc: Value = serde_json::to_value(&doc).unwrap();
    assert_eq!(
        doc["paths"]["/v1/crane/plan"]["post"]["operationId"],
        "crane_plan"
    );
    assert_eq!(
        doc["paths"]["/v1/feedforward/robustness/merge"]["post"]["operationId"],
        "feedforward_robustness_merge"
    );
    assert!(doc["servers"][0]["url"]
        .as_str()
        .unwrap()
        .starts_with("http://"));
    let format = &doc["paths"]["/v1/crane/plan"]["post"]["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "format")
        .unwrap()["schema"];
    assert!(format.to_string().contains("\"enum\""), "{format}");
}

#[tokio::test]
async fn old_frequency_names_are_still_accepted() {
    // Shapers (Hz): `frequency` for `frequency_hz`; the answer writes the new name.
    let old = post(
        "/v1/shapers",
        &json!({"kind": "zv", "modes": [{"frequency": 0.5, "damping_ratio": 0.0}]}),
    )
    .await;
    assert_eq!(old.status, StatusCode::OK, "{}", old.body);
    let new = post(
        "/v1/shapers",
        &json!({"kind": "zv", "modes": [{"frequency_hz": 0.5, "damping_ratio": 0.0}]}),
    )
    .await;
    assert_eq!(old.json()["impulses"], new.json()["impulses"]);
    assert_eq!(new.json()["modes"][0]["frequency_hz"], 0.5);
    // Receptance (rad/s): `min_frequency`, `max_frequency` for the `_rad_s` names.
    let mut body = example("receptance-analyze-test1-thesis-gains.json");
    body["frequency_range"] = json!({"min_frequency": 0.0, "max_frequency": 300.0, "points": 500});
    let d = post("/v1/receptance/analyze", &body).await.json();
    assert_eq!(
        d["nyquist"]["frequency_rad_s"].as_array().unwrap().len(),
        500
    );
    assert!(d["peak_frequency_rad_s"].is_number());
}

/// A schema without its descriptions, a reference replaced by what it refers to.
fn shape(p: &Value, schemas: &serde_json::Map<String, Value>) -> String {
    if let Some(r) = p["$ref"].as_str() {
        let target = &schemas[r.trim_start_matches("#/components/schemas/")];
        return shape(target, schemas);
    }
    match p {
        Value::Object(o) => {
            let kept: serde_json::Map<String, Value> = o
                .iter()
                .filter(|(k, _)| *k != "description" && *k != "example")
                .map(|(k, v)| (k.clone(), Value::String(shape(v, schemas))))
                .collect();
            Value::Object(kept).to_string()
        }
        other => other.to_string(),
    }
}

/// The metrics of the crane, shapers, receptance, MPC and cable-robot families: one type per
/// field name across the published schemas (feedforward's multi-output metrics excepted: they
/// are per output by design of that family and listed here until they get their own names).
#[tokio::test]
async fn a_metric_has_one_type_across_endpoints() {
    let doc = serde_json::to_value(tiptrack::http::openapi()).unwrap();
    let schemas = doc["components"]["schemas"].as_object().unwrap();
    let mut seen: std::collections::BTreeMap<String, (String, String)> = Default::default();
    let mut clashes = Vec::new();
    for (name, schema) in schemas {
        if !name.contains("Metrics") || name.starts_with("Feedforward") {
            continue;
        }
        for (field, p) in schema["properties"].as_object().into_iter().flatten() {
            let t = shape(p, schemas);
            match seen.get(field) {
                Some((other, ty)) if *ty != t => {
                    clashes.push(format!("{field}: {name} {t} against {other} {ty}"))
                }
                Some(_) => {}
                None => {
                    seen.insert(field.clone(), (name.clone(), t));
                }
            }
        }
    }
    assert!(seen.len() > 20, "{}", seen.len());
    assert!(clashes.is_empty(), "{}", clashes.join("\n"));
}

const FEEDFORWARD: &str = "/v1/feedforward";

/// The verdict headers of a response, as (within limits, max tracking error, violations,
/// warnings).
fn verdict(r: &Reply) -> (String, Option<f64>, Option<String>, Option<String>) {
    let h = |name: &str| r.headers.get(name).map(|v| v.to_str().unwrap().to_string());
    (
        h("tiptrack-within-limits").unwrap_or_default(),
        h("tiptrack-max-tracking-error").map(|v| v.parse().unwrap()),
        h("tiptrack-violations"),
        h("tiptrack-warnings"),
    )
}

/// Issue 11: `/v1/feedforward` carries the verdict in headers for JSON, CSV and SVG, and
/// `strict=true` refuses a result that misses `limits` (tracking error, forces per input), the
/// limits checked against the response's own series.
#[tokio::test]
async fn feedforward_verdict_travels_in_headers_and_strict_refuses_a_miss() {
    let body = example("feedforward-contract.json");
    let r = post(FEEDFORWARD, &body).await;
    assert_eq!(r.status, StatusCode::OK);
    let d = r.json();
    let measured = f(&d["metrics"]["max_tracking_error"]);
    let (within, error, violations, _) = verdict(&r);
    assert_eq!(within, "true");
    assert_eq!(error, Some(measured));
    assert_eq!(violations, None);
    assert_eq!(d["metrics"]["within_limits"], true);
    // The peak force, from the returned series.
    let peak = series(&d["forces"][0])
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 0.0);

    // A bound below what the verification measured: missed, in every format.
    let mut tight = body.clone();
    tight["limits"] = json!({"max_tracking_error": 0.5 * measured, "max_force": [0.9 * peak]});
    for format in ["json", "csv", "svg"] {
        let r = post(&format!("{FEEDFORWARD}?format={format}"), &tight).await;
        assert_eq!(r.status, StatusCode::OK, "{format}");
        let (within, error, violations, _) = verdict(&r);
        assert_eq!(within, "false", "{format}");
        assert_eq!(error, Some(measured), "{format}");
        assert_eq!(
            violations.as_deref(),
            Some("max_tracking_error, max_force"),
            "{format}"
        );
    }
    let d = post(FEEDFORWARD, &tight).await.json();
    assert_eq!(d["metrics"]["within_limits"], false);
    assert_eq!(
        d["metrics"]["violated_limits"],
        json!(["max_tracking_error", "max_force"])
    );
    let r = post(&format!("{FEEDFORWARD}?format=csv&strict=true"), &tight).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(
        r.json()["type"].as_str().unwrap().rsplit('/').next(),
        Some("outside-limits")
    );
    assert_eq!(
        r.pointers(),
        ["/limits/max_tracking_error", "/limits/max_force"]
    );

    // Bounds above: met, and strict answers as without it.
    let mut loose = body.clone();
    loose["limits"] = json!({"max_tracking_error": 2.0 * measured, "max_force": [1.1 * peak]});
    let r = post(&format!("{FEEDFORWARD}?format=csv&strict=true"), &loose).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(verdict(&r).0, "true");

    // Bad limits point at themselves: one bound per input, positive.
    let mut bad = body.clone();
    bad["limits"] = json!({"max_tracking_error": 0.0, "max_force": [1.0, -1.0]});
    assert_eq!(
        post(FEEDFORWARD, &bad).await.pointers(),
        [
            "/limits/max_tracking_error",
            "/limits/max_force",
            "/limits/max_force/1"
        ]
    );
}

/// Issue 11: an internal-dynamics pole of the feedforward above the Nyquist frequency of
/// `output_step` warns in `settings.warnings` and `Tiptrack-Warnings`, as the crane plan does;
/// at an `output_step` whose Nyquist frequency lies above every pole, nothing is said.
#[tokio::test]
async fn feedforward_poles_above_nyquist_warn() {
    let body = example("feedforward-arm-30deg.json");
    let r = post(FEEDFORWARD, &body).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    let d = r.json();
    let fastest = fastest_pole(&d);
    let output_step = f(&d["settings"]["output_step"]);
    let nyquist = std::f64::consts::PI / output_step;
    assert!(fastest > nyquist, "{fastest} {nyquist}");
    let w = d["settings"]["warnings"].as_array().unwrap();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0]
        .as_str()
        .unwrap()
        .contains(&format!("{nyquist:.1} rad/s")));
    assert!(verdict(&r).3.unwrap().starts_with("aliasing"));
    // Within its limits all the same: a warning does not fail them.
    assert_eq!(verdict(&r).0, "true");

    let mut fine = body.clone();
    fine["output_step"] = fine["step"].clone();
    let r = post(FEEDFORWARD, &fine).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.body);
    let d = r.json();
    let nyquist = std::f64::consts::PI / f(&d["settings"]["output_step"]);
    assert!(fastest < nyquist);
    assert!(d["settings"]["warnings"].as_array().unwrap().is_empty());
    assert_eq!(verdict(&r).3, None);
}

/// Issue 11: the shaped command reaches the controller every `output_step`: a design mode above
/// the Nyquist frequency, or impulses less than one cycle apart (the ZV's half period, the MZV's
/// 3/8 period, read from `settings.impulses`), warn in `settings.warnings` and the headers.
#[tokio::test]
async fn shaped_command_warns_when_the_cycle_cannot_resolve_it() {
    let base = example("crane-shape-zv-test1-circle-8s.json");
    let output_step = f(&base["output_step"]);
    let nyquist = std::f64::consts::PI / output_step;
    // (kind, design frequency in Hz, expected: above Nyquist, impulses closer than a cycle)
    for (kind, hz, above, close) in [
        ("zv", None, false, false),
        ("zv", Some(25.0), false, false),
        ("zv", Some(40.0), true, true),
        ("mzv", Some(25.0), false, true),
    ] {
        let mut body = base.clone();
        body["shaper"] = json!({"kind": kind});
        if let Some(hz) = hz {
            body["shaper"]["frequency_hz"] = json!(hz);
        }
        let r = post("/v1/crane/shape", &body).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.body);
        let d = r.json();
        let s = &d["settings"];
        // Independent of the service's rule: the design frequency and the impulse times.
        let w = 2.0 * std::f64::consts::PI * f(&s["frequency_hz"]);
        assert_eq!(w > nyquist, above, "{kind} {hz:?}: {w}");
        let times: Vec<f64> = s["impulses"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| f(&i["time"]))
            .collect();
        let gap = times
            .windows(2)
            .map(|p| p[1] - p[0])
            .fold(f64::INFINITY, f64::min);
        assert_eq!(gap < output_step, close, "{kind} {hz:?}: {times:?}");
        let warnings: Vec<&str> = s["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| w.as_str().unwrap())
            .collect();
        assert_eq!(
            warnings.len(),
            usize::from(above) + usize::from(close),
            "{kind} {hz:?}: {warnings:?}"
        );
        assert_eq!(
            warnings.iter().any(|w| w.contains("above the Nyquist")),
            above
        );
        assert_eq!(warnings.iter().any(|w| w.contains("apart")), close);
        let header = verdict(&r).3;
        assert_eq!(header.is_some(), above || close, "{header:?}");
    }
}
