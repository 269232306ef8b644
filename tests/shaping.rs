//! `/v1/shapers`, `/v1/crane/shape` and `/v1/crane/compare` through the router, the thesis's
//! Chapter 7 comparison (Tables 11-14, computed) and bad input.

use std::f64::consts::PI;

use axum::http::StatusCode;
use serde_json::{json, Value};
use tiptrack::contract::{Budget, Endpoint};
use tiptrack::http::crane::wire::{CompareRequest, CompareResponse};
use tiptrack::http::crane::CompareEndpoint;

use crate::support::{self, example};

async fn post(path: &str, body: &Value, accept: Option<&str>) -> (StatusCode, String, String) {
    let r = support::send("POST", path, body.to_string(), accept).await;
    (r.status, r.content_type, r.body)
}

async fn post_json(path: &str, body: &Value) -> (StatusCode, Value) {
    let r = support::post(path, body).await;
    (
        r.status,
        serde_json::from_str(&r.body).unwrap_or(Value::Null),
    )
}

async fn assert_422(path: &str, body: Value, pointer: &str) {
    support::assert_points_at(path, &body, pointer).await;
}

// ---------------------------------------------------------------- /v1/shapers

#[tokio::test]
async fn zv_designed_on_the_wire_matches_its_closed_form() {
    let (f, z) = (0.5, 0.05);
    let (s, r) = post_json(
        "/v1/shapers",
        &json!({"kind": "zv", "modes": [{"frequency_hz": f, "damping_ratio": z}]}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    let k = (-z * PI / (1.0f64 - z * z).sqrt()).exp();
    let half_period = 1.0 / (2.0 * f * (1.0f64 - z * z).sqrt());
    let imp = r["impulses"].as_array().unwrap();
    assert_eq!(imp.len(), 2);
    assert_eq!(imp[0]["time"], 0.0);
    assert!((imp[0]["amplitude"].as_f64().unwrap() - 1.0 / (1.0 + k)).abs() < 1e-12);
    assert!((imp[1]["amplitude"].as_f64().unwrap() - k / (1.0 + k)).abs() < 1e-12);
    assert!((imp[1]["time"].as_f64().unwrap() - half_period).abs() < 1e-12);
    assert!((r["duration"].as_f64().unwrap() - half_period).abs() < 1e-12);
    assert!(
        r["modes"][0]["residual_vibration_percent"]
            .as_f64()
            .unwrap()
            < 1e-10
    );
    // Sensitivity curve: default 201 points over 0.5..1.5, zero at the design frequency, and
    // (undamped ZV, independent formula) about |cos(pi r / 2)| elsewhere for light damping.
    let curve = &r["sensitivity"];
    let ratio: Vec<f64> = serde_json::from_value(curve["ratio"].clone()).unwrap();
    let v: Vec<f64> = serde_json::from_value(curve["vibration_percent"].clone()).unwrap();
    assert_eq!(ratio.len(), 201);
    assert!(v[100] < 1e-9 && (ratio[100] - 1.0).abs() < 1e-12);
    assert!((curve["frequency_hz"][0].as_f64().unwrap() - 0.25).abs() < 1e-12);
    assert!(v[0] > 60.0 && v[0] < 80.0, "{}", v[0]);
}

#[tokio::test]
async fn two_mode_shaper_cancels_both_modes_and_renders_csv_and_svg() {
    let body = example("shapers-two-mode-zvd.json");
    let (s, r) = post_json("/v1/shapers", &body).await;
    assert_eq!(s, StatusCode::OK, "{r}");
    assert_eq!(r["impulses"].as_array().unwrap().len(), 9);
    for m in r["modes"].as_array().unwrap() {
        assert!(
            m["residual_vibration_percent"].as_f64().unwrap() < 1e-9,
            "{m}"
        );
    }
    let sum: f64 = r["impulses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["amplitude"].as_f64().unwrap())
        .sum();
    assert!((sum - 1.0).abs() < 1e-12);
    let (s, ct, csv) = post("/v1/shapers", &body, Some("text/csv")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(ct.starts_with("text/csv"));
    assert_eq!(
        csv.lines().next(),
        Some("ratio,frequency_hz,vibration_percent")
    );
    assert_eq!(csv.lines().count(), 202);
    let (s, ct, svg) = post("/v1/shapers?format=svg", &body, None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(ct, "image/svg+xml");
    assert!(svg.starts_with("<svg") && svg.contains("ZVD"));
}

#[tokio::test]
async fn ei_examples_stay_within_their_tolerance_near_the_design_frequency() {
    for name in ["shapers-ei3.json"] {
        let (s, r) = post_json("/v1/shapers", &example(name)).await;
        assert_eq!(s, StatusCode::OK, "{r}");
        let ratio: Vec<f64> = serde_json::from_value(r["sensitivity"]["ratio"].clone()).unwrap();
        let v: Vec<f64> =
            serde_json::from_value(r["sensitivity"]["vibration_percent"].clone()).unwrap();
        let band: Vec<f64> = ratio
            .iter()
            .zip(&v)
            .filter(|(r, _)| (0.8..=1.2).contains(*r))
            .map(|(_, v)| *v)
            .collect();
        assert!(band.iter().all(|v| *v <= 5.25), "{name}: {band:?}");
        assert_eq!(r["impulses"].as_array().unwrap().len(), 5);
    }
}

#[tokio::test]
async fn bad_shaper_requests_are_422_with_pointers() {
    let mode = |f: f64, z: f64| json!([{"frequency_hz": f, "damping_ratio": z}]);
    // A denormal frequency (found by schemathesis) gave infinite impulse times, written as null.
    assert_422(
        "/v1/shapers",
        json!({"kind": "2hump_ei", "modes": mode(5e-324, 1.1754943508222875e-38)}),
        "/modes/0/frequency_hz",
    )
    .await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "zv", "modes": mode(0.5, 1.0)}),
        "/modes/0/damping_ratio",
    )
    .await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "zvd", "modes": mode(0.5, -0.1)}),
        "/modes/0/damping_ratio",
    )
    .await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "ei", "modes": mode(0.5, 0.45)}),
        "/modes/0/damping_ratio",
    )
    .await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "ei3", "modes": mode(0.5, 0.25)}),
        "/modes/0/damping_ratio",
    )
    .await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "zv", "modes": mode(0.0, 0.1)}),
        "/modes/0/frequency_hz",
    )
    .await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "zv", "modes": mode(1e9, 0.1)}),
        "/modes/0/frequency_hz",
    )
    .await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "zvdd", "modes": mode(0.5, 0.1)}),
        "/kind",
    )
    .await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "ei", "modes": mode(0.5, 0.1), "tolerance": 0.3}),
        "/tolerance",
    )
    .await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "ei2", "modes": mode(0.5, 0.1), "tolerance": 0.1}),
        "/tolerance",
    )
    .await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "zv", "modes": mode(0.5, 0.1), "tolerance": 0.05}),
        "/tolerance",
    )
    .await;
    let five: Vec<Value> = (1..=5).map(|k| json!({"frequency_hz": k as f64})).collect();
    assert_422(
        "/v1/shapers",
        json!({"kind": "zv", "modes": five}),
        "/modes",
    )
    .await;
    assert_422("/v1/shapers", json!({"kind": "zv", "modes": []}), "/modes").await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "zv", "modes": mode(0.5, 0.0), "sensitivity": {"points": 1}}),
        "/sensitivity/points",
    )
    .await;
    assert_422("/v1/shapers", json!({"kind": "zv", "modes": mode(0.5, 0.0), "sensitivity": {"ratio_min": 2.0, "ratio_max": 1.0}}), "/sensitivity/ratio_max").await;
    assert_422(
        "/v1/shapers",
        json!({"kind": "zv", "modes": mode(0.5, 0.0), "extra": 1}),
        "/extra",
    )
    .await;
    let (s, _) = post_json("/v1/shapers", &json!("not an object")).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
}

// ---------------------------------------------------------------- /v1/crane/shape

/// Poly7 rest-to-rest law s(tau), written out here independently of tiptrack's.
fn poly7(t: f64, duration: f64) -> f64 {
    let x = (t / duration).clamp(0.0, 1.0);
    x.powi(4) * (35.0 - 84.0 * x + 70.0 * x * x - 20.0 * x.powi(3))
}

#[tokio::test]
async fn zv_command_is_the_convolved_circle_and_leaves_no_swing() {
    let body = example("crane-shape-zv-test1-circle-8s.json");
    let (s, r) = post_json("/v1/crane/shape", &body).await;
    assert_eq!(s, StatusCode::OK, "{r}");
    let set = &r["settings"];
    // Default design: the crane's linearised pendulum.
    assert_eq!(set["design_source"], "crane");
    assert!(
        (set["frequency_hz"].as_f64().unwrap() - (9.81f64 / 0.9624).sqrt() / (2.0 * PI)).abs()
            < 1e-12
    );
    assert!(
        (set["damping_ratio"].as_f64().unwrap()
            - 0.001 / (2.0 * 0.2011 * 0.9624 * 0.9624 * (9.81f64 / 0.9624).sqrt()))
        .abs()
            < 1e-12
    );
    let imp: Vec<(f64, f64)> = set["impulses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            (
                i["time"].as_f64().unwrap(),
                i["amplitude"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(imp.len(), 2);
    assert_eq!(set["delay"].as_f64().unwrap(), imp[1].0);
    // The platform command is the circle convolved with the impulses (independent evaluation).
    let t: Vec<f64> = serde_json::from_value(r["t"].clone()).unwrap();
    let px: Vec<f64> = serde_json::from_value(r["platform"]["x"].clone()).unwrap();
    let py: Vec<f64> = serde_json::from_value(r["platform"]["y"].clone()).unwrap();
    for k in (0..t.len()).step_by(37) {
        let (mut x, mut y) = (0.0, 0.0);
        for &(ti, ai) in &imp {
            let a = 2.0 * PI * poly7(t[k] - ti - 2.0, 8.0);
            x += ai * 0.2 * a.cos();
            y += ai * 0.2 * a.sin();
        }
        assert!(
            (px[k] - x).abs() < 1e-12 && (py[k] - y).abs() < 1e-12,
            "t = {}",
            t[k]
        );
    }
    assert!((t.last().unwrap() - (14.0 + imp[1].0)).abs() < 0.016 + 1e-9);
    // ZV cancels the swing after the shaped motion: far below the unshaped residual.
    let zv_residual = r["metrics"]["residual_swing"].as_f64().unwrap();
    let mut unshaped = body.clone();
    unshaped["shaper"] = json!({"kind": "unshaped"});
    let (s, u) = post_json("/v1/crane/shape", &unshaped).await;
    assert_eq!(s, StatusCode::OK, "{u}");
    assert!(
        u["settings"]["impulses"].as_array().unwrap().len() == 1 && u["settings"]["delay"] == 0.0
    );
    let un_residual = u["metrics"]["residual_swing"].as_f64().unwrap();
    assert!(
        zv_residual < 0.02 * un_residual,
        "ZV residual {zv_residual} vs unshaped {un_residual}"
    );
    // Unshaped: the platform *is* the load reference.
    let ux: Vec<f64> = serde_json::from_value(u["platform"]["x"].clone()).unwrap();
    let rx: Vec<f64> = serde_json::from_value(u["load_reference"]["x"].clone()).unwrap();
    assert!(ux.iter().zip(&rx).all(|(a, b)| a == b));
}

#[tokio::test]
async fn shape_with_platform_masses_reports_forces_and_renders_csv_svg() {
    let body = example("crane-shape-ei-forces.json");
    let (s, r) = post_json("/v1/crane/shape", &body).await;
    assert_eq!(s, StatusCode::OK, "{r}");
    let fx: Vec<f64> = serde_json::from_value(r["forces"]["x"].clone()).unwrap();
    let ax: Vec<f64> = serde_json::from_value(r["platform"]["ax"].clone()).unwrap();
    let vx: Vec<f64> = serde_json::from_value(r["platform"]["vx"].clone()).unwrap();
    // Eq. 153 with a 30 kg platform: the force is dominated by (M + m) a + c v; the swing term is small.
    for k in (0..fx.len()).step_by(50) {
        let rigid = (30.0 + 0.2011) * ax[k] + 0.5 * vx[k];
        assert!(
            (fx[k] - rigid).abs() < 0.05 * rigid.abs().max(0.5),
            "k={k}: {} vs {rigid}",
            fx[k]
        );
    }
    assert!(r["metrics"]["peak_force"].as_f64().unwrap() > 0.0);
    let (s, ct, csv) = post("/v1/crane/shape", &body, Some("text/csv")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(ct.starts_with("text/csv"));
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .ends_with("forces_x_n,forces_y_n"));
    let (s, _, svg) = post("/v1/crane/shape?format=svg", &body, None).await;
    assert_eq!(s, StatusCode::OK);
    assert!(svg.contains("<svg"));
}

#[tokio::test]
async fn bad_crane_shape_requests_are_422_with_pointers() {
    let base = example("crane-shape-zv-test1-circle-8s.json");
    let with = |shaper: Value| {
        let mut b = base.clone();
        b["shaper"] = shaper;
        b
    };
    assert_422(
        "/v1/crane/shape",
        with(json!({"kind": "zv", "damping_ratio": 1.2})),
        "/shaper/damping_ratio",
    )
    .await;
    assert_422(
        "/v1/crane/shape",
        with(json!({"kind": "ei", "damping_ratio": 0.5})),
        "/shaper/damping_ratio",
    )
    .await;
    assert_422(
        "/v1/crane/shape",
        with(json!({"kind": "zv", "frequency_hz": -1.0})),
        "/shaper/frequency_hz",
    )
    .await;
    assert_422(
        "/v1/crane/shape",
        with(json!({"kind": "ei", "tolerance": 0.5})),
        "/shaper/tolerance",
    )
    .await;
    assert_422(
        "/v1/crane/shape",
        with(json!({"kind": "bang-bang"})),
        "/shaper/kind",
    )
    .await;
    // A crane whose own swing damping is past the EI fit: the pointer names the crane field.
    let mut b = with(json!({"kind": "ei"}));
    b["crane"]["swing_damping"] = json!(0.5);
    assert_422("/v1/crane/shape", b, "/crane/swing_damping").await;
    let mut b = base.clone();
    b["beta"] = json!(0.9);
    assert_422("/v1/crane/shape", b, "/beta").await;
    let mut b = base.clone();
    b["crane"]["cable_length"] = json!(-1.0);
    assert_422("/v1/crane/shape", b, "/crane/cable_length").await;
    let mut b = base.clone();
    b["output_step"] = json!(0.0015);
    assert_422("/v1/crane/shape", b, "/output_step").await;
    let mut b = base;
    b["step"] = json!(1e-7);
    let (s, p) = post_json("/v1/crane/shape", &b).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{p}");
}

// ---------------------------------------------------------------- /v1/crane/compare

fn compare(name: &str, shapers: Value) -> CompareResponse {
    let mut body = example(name);
    body["shapers"] = shapers;
    let req: CompareRequest = serde_json::from_value(body).unwrap();
    CompareEndpoint::compute(req, &Budget::unlimited()).unwrap()
}

/// Thesis Tables 11-14 (Chapter 7, four test cases): the stable-inversion plan tracks the load far
/// better than ZV, and ZV far better than the unshaped command. The thesis's values are
/// experimental (ERRATA item 12); the computed ones are recorded in docs/validation/chapter7-shaping.md.
#[test]
fn chapter7_tables_11_to_14_ordering_plan_zv_unshaped() {
    for name in [
        "crane-compare-test1-circle-8s.json",
        "crane-compare-test2-circle-4s.json",
        "crane-compare-test3-rhombus.json",
        "crane-compare-test4-spiral.json",
    ] {
        // EI on test 1 only: it leaves its 5 % tolerance at the design frequency, which checks the
        // shaped command on the nonlinear crane independently of the ZV property.
        let first = name.contains("test1");
        let r = compare(
            name,
            if first {
                json!([{"kind": "zv"}, {"kind": "ei"}])
            } else {
                json!([{"kind": "zv"}])
            },
        );
        let get = |m: &str| {
            r.methods
                .iter()
                .find(|e| e.method == m)
                .unwrap_or_else(|| panic!("{name}: no {m}"))
                .metrics
                .clone()
        };
        let (plan, zv, un) = (get("plan"), get("zv"), get("unshaped"));
        for m in &r.methods {
            eprintln!(
                "{name:40} {:9} rms track x/y {:9.3} {:9.3} mm  rms contour {:9.3} mm  max contour {:9.3} mm  residual {:9.3} mm",
                m.method,
                1e3 * m.metrics.rms_tracking_error_xy[0],
                1e3 * m.metrics.rms_tracking_error_xy[1],
                1e3 * m.metrics.rms_contour_error,
                1e3 * m.metrics.max_contour_error,
                1e3 * m.metrics.residual_swing
            );
        }
        assert!(
            10.0 * plan.rms_contour_error < zv.rms_contour_error,
            "{name}: plan vs ZV contour"
        );
        assert!(
            10.0 * plan.rms_tracking_error < zv.rms_tracking_error,
            "{name}: plan vs ZV tracking"
        );
        assert!(
            3.0 * zv.rms_contour_error < un.rms_contour_error,
            "{name}: ZV vs unshaped contour"
        );
        assert!(
            10.0 * zv.residual_swing < un.residual_swing,
            "{name}: ZV vs unshaped residual"
        );
        if first {
            let ratio = get("ei").residual_swing / un.residual_swing;
            assert!(
                (0.04..0.06).contains(&ratio),
                "{name}: EI residual / unshaped residual = {ratio}, expected about 0.05"
            );
        }
        assert_eq!(r.methods.first().unwrap().method, "plan");
        assert_eq!(r.methods.last().unwrap().method, "unshaped");
    }
}

#[tokio::test]
async fn compare_over_http_renders_metrics_table_and_paths() {
    let mut body = example("crane-compare-test1-circle-8s.json");
    body["shapers"] = json!([{"kind": "zv"}]);
    let (s, r) = post_json("/v1/crane/compare", &body).await;
    assert_eq!(s, StatusCode::OK, "{r}");
    let methods: Vec<&str> = r["methods"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["method"].as_str().unwrap())
        .collect();
    assert_eq!(methods, ["plan", "zv", "unshaped"]);
    // The plan entry is the crane/plan result itself.
    let mut plan_body = example("crane-plan-test1-circle-8s.json");
    plan_body["output_step"] = body["output_step"].clone();
    let (s, p) = post_json("/v1/crane/plan", &plan_body).await;
    assert_eq!(s, StatusCode::OK);
    for key in [
        "rms_tracking_error",
        "max_tracking_error",
        "rms_contour_error",
        "max_contour_error",
        "residual_swing",
    ] {
        let (a, b) = (
            p["metrics"][key].as_f64().unwrap(),
            r["methods"][0]["metrics"][key].as_f64().unwrap(),
        );
        assert!(
            (a - b).abs() <= 1e-9 * a.abs().max(1e-9),
            "{key}: plan {a} vs compare {b}"
        );
    }
    let (s, _, csv) = post("/v1/crane/compare", &body, Some("text/csv")).await;
    assert_eq!(s, StatusCode::OK);
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 4);
    assert!(rows[0].starts_with("method,delay_s,beta,rms_tracking_error_x_mm"));
    let (s, ct, svg) = post("/v1/crane/compare", &body, Some("image/svg+xml")).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(ct, "image/svg+xml");
    // Every method in the legends, and their errors over time on the same axes.
    assert!(svg.contains(">zv</text>") && svg.contains(">unshaped</text>"));
    assert!(svg.contains("Load tracking error") && svg.contains("Contour error"));
}

#[tokio::test]
async fn bad_compare_requests_point_into_the_shapers_list() {
    let base = example("crane-compare-test1-circle-8s.json");
    let with = |shapers: Value| {
        let mut b = base.clone();
        b["shapers"] = shapers;
        b
    };
    assert_422(
        "/v1/crane/compare",
        with(json!([{"kind": "zv"}, {"kind": "ei", "damping_ratio": 0.9}])),
        "/shapers/1/damping_ratio",
    )
    .await;
    assert_422(
        "/v1/crane/compare",
        with(json!([{"kind": "zv", "frequency_hz": 0.0}])),
        "/shapers/0/frequency_hz",
    )
    .await;
    assert_422(
        "/v1/crane/compare",
        with(json!([{"kind": "nope"}])),
        "/shapers/0/kind",
    )
    .await;
    assert_422(
        "/v1/crane/compare",
        with(json!(vec![json!({"kind": "zv"}); 9])),
        "/shapers",
    )
    .await;
    let mut b = base;
    b["beta"] = json!(1.5);
    assert_422("/v1/crane/compare", b, "/beta").await;
}
