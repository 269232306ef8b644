use axum::http::StatusCode;
use serde_json::{json, Value};

use crate::support::*;

const DESIGN: &str = "/v1/receptance/design";
const ANALYZE: &str = "/v1/receptance/analyze";

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// The root of `roots` nearest to `re + im j` and its distance.
fn nearest(roots: &Value, re: f64, im: f64) -> (f64, f64, f64) {
    roots
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let (a, b) = (f(&r["re"]), f(&r["im"]));
            (a, b, ((a - re).powi(2) + (b - im).powi(2)).sqrt())
        })
        .min_by(|x, y| x.2.total_cmp(&y.2))
        .unwrap()
}

fn assert_3_digits(x: &Value, expected: &[f64]) {
    for (v, e) in x.as_array().unwrap().iter().zip(expected) {
        let v = f(v);
        assert!(
            (v - e).abs() <= 0.5e-4_f64.max(5e-3 * e.abs()),
            "{v} vs {e}"
        );
    }
}

/// Section 3.4.2.1, Table 3 (model of ERRATA item 1): open-loop poles, k0 to 3 digits, a robust
/// design that meets Ms = 1.75 and keeps -5 +/- 38.177j; k0 fails the Ms target.
#[tokio::test]
async fn chapter3_test1_design_through_http() {
    let d = ok(&post(DESIGN, &example("receptance-design-test1.json")).await);
    assert_eq!(d["status"], "met", "{d}");
    assert!(d["reason"].is_null());
    let ol = &d["open_loop_poles"];
    assert!(nearest(ol, -1.197, 7.122).2 < 1.5e-3 && nearest(ol, -1.037, 38.177).2 < 1.5e-3);
    assert_3_digits(&d["k0"]["velocity"], &[-0.1346, -0.0129]);
    assert_3_digits(&d["k0"]["displacement"], &[0.0060, -0.0422]);
    let ms = f(&d["achieved_max_sensitivity"]);
    assert!(ms <= 1.75 && ms > 1.7, "Ms {ms}");
    assert_eq!(d["stable"], true);
    assert!(nearest(&d["roots"], -5.0, 38.177).2 < 1e-8);
    assert!(f(&d["assigned_poles"][0]["residual"]) < 1e-10);
    assert_eq!(d["nyquist"]["unstable_roots"], 0);
    assert!(f(&d["k0_closed_loop"]["achieved_max_sensitivity"]) > 1.75);
    assert!(nearest(&d["k0_closed_loop"]["roots"], -2.461, 36.167).2 < 5e-3);
    assert_eq!(d["null_space"].as_array().unwrap().len(), 2);
    assert_eq!(d["search"]["free_parameters"], 2);
    let n = d["nyquist"]["frequency_rad_s"].as_array().unwrap().len();
    assert_eq!(n, d["settings"]["points"].as_u64().unwrap() as usize);
    assert_eq!(d["nyquist"]["re"].as_array().unwrap().len(), n);
}

/// Section 3.4.2.2, Table 4: k0 of test 2 is unstable (ERRATA item 4: +1.37 +/- 45.85j), the robust
/// design meets Ms = 2.
#[tokio::test]
async fn chapter3_test2_design_through_http() {
    let d = ok(&post(DESIGN, &example("receptance-design-test2.json")).await);
    assert_eq!(d["status"], "met", "{d}");
    assert_3_digits(&d["k0"]["velocity"], &[-0.0883, 0.0114]);
    assert_3_digits(&d["k0"]["displacement"], &[-0.0011, -0.0098]);
    assert!(f(&d["achieved_max_sensitivity"]) <= 2.0);
    assert_eq!(d["k0_closed_loop"]["stable"], false);
    let (re, im, _) = nearest(&d["k0_closed_loop"]["roots"], 1.370, 45.847);
    assert!((re - 1.370).abs() < 5e-3 && (im - 45.847).abs() < 5e-3);
    assert!(nearest(&d["roots"], -10.0, 20.0).2 < 1e-8);
}

/// Tables 3 and 4, "Poles with k", and ERRATA item 6: the printed gains give Ms 1.749 and 1.999.
#[tokio::test]
async fn chapter3_thesis_gains_analyzed_through_http() {
    let a = ok(&post(
        ANALYZE,
        &example("receptance-analyze-test1-thesis-gains.json"),
    )
    .await);
    assert!((f(&a["achieved_max_sensitivity"]) - 1.749).abs() < 5e-4);
    assert_eq!(a["stable"], true);
    assert_eq!(a["verdicts_agree"], true);
    assert!(nearest(&a["roots"], -13.66, 11.50).2 < 0.01);
    let (_, _, d) = nearest(&a["roots"], -12.8, 0.0);
    assert!(d < 0.05, "ERRATA item 5: the real root near -12.8");
    let root = &a["roots"][0];
    let wn = f(&root["natural_frequency_rad_s"]);
    assert!((f(&root["natural_frequency_hz"]) - wn / std::f64::consts::TAU).abs() < 1e-12);
    let b = ok(&post(
        ANALYZE,
        &example("receptance-analyze-test2-thesis-gains.json"),
    )
    .await);
    assert!((f(&b["achieved_max_sensitivity"]) - 1.999).abs() < 5e-4);
    assert!(nearest(&b["roots"], -3.925, 40.47).2 < 0.01);
}

/// With the printed k0 of test 2 the loop is unstable: the spectrum, the Nyquist count and the
/// simulated impulse response (which grows) all say so.
#[tokio::test]
async fn chapter3_test2_k0_is_unstable_by_three_verdicts() {
    let a = ok(&post(ANALYZE, &example("receptance-analyze-test2-k0.json")).await);
    assert_eq!(a["stable"], false);
    assert_eq!(a["nyquist"]["unstable_roots"], 2);
    assert_eq!(a["verdicts_agree"], true);
    let q = a["impulse_response"]["displacement"][1].as_array().unwrap();
    let t = a["impulse_response"]["t"].as_array().unwrap();
    assert_eq!(q.len(), t.len());
    let peak = |lo: usize, hi: usize| q[lo..hi].iter().map(|v| f(v).abs()).fold(0.0, f64::max);
    assert!(
        peak(2000, 3000) > 3.0 * peak(500, 1500),
        "the response must grow"
    );
    assert_eq!(
        a["impulse_response"]["control"].as_array().unwrap().len(),
        t.len()
    );
}

#[tokio::test]
async fn an_unreachable_target_is_a_normal_not_met_response() {
    let mut req = example("receptance-design-test1.json");
    req["max_sensitivity"] = json!(1.01);
    let d = ok(&post(DESIGN, &req).await);
    assert_eq!(d["status"], "not_met");
    assert_eq!(d["reason"], "max_sensitivity_exceeded");
    assert!(f(&d["achieved_max_sensitivity"]) > 1.01);
}

#[tokio::test]
async fn a_modal_model_gives_the_same_k0() {
    // A 1-DOF system m q'' + c q' + k q = u as matrices and as its modal model: poles p, conj(p),
    // residue rho = 1 / (m (p - conj p)); full assignment, so the gains are unique.
    let (m, c, k) = (2.0_f64, 0.4_f64, 50.0_f64);
    let (re, im) = (-c / (2.0 * m), (k / m - (c / (2.0 * m)).powi(2)).sqrt());
    let rho_im = -1.0 / (2.0 * m * im);
    let modal = json!({"system": {"poles": [{"re": re, "im": im}], "residues": [[{"re": 0.0, "im": rho_im}]]},
                       "delays": {"velocity": 0.01, "displacement": 0.02},
                       "poles": [{"re": -3.0, "im": 6.0}], "max_sensitivity": 2.0});
    let matrices = json!({"system": {"mass": [[m]], "damping": [[c]], "stiffness": [[k]], "input": [1.0]},
                          "delays": {"velocity": 0.01, "displacement": 0.02},
                          "poles": [{"re": -3.0, "im": 6.0}], "max_sensitivity": 2.0});
    let x = ok(&post(DESIGN, &modal).await);
    let y = ok(&post(DESIGN, &matrices).await);
    for key in ["velocity", "displacement"] {
        let (u, v) = (f(&x["gains"][key][0]), f(&y["gains"][key][0]));
        assert!((u - v).abs() < 1e-9 * v.abs().max(1.0), "{key}: {u} vs {v}");
    }
}

#[tokio::test]
async fn bad_input_points_at_the_field() {
    let base = example("receptance-design-test1.json");
    let with = |path: &[&str], v: Value| {
        let mut b = base.clone();
        let mut cur = &mut b;
        for p in &path[..path.len() - 1] {
            cur = &mut cur[*p];
        }
        cur[path[path.len() - 1]] = v;
        b
    };
    let cases: Vec<(Value, &str)> = vec![
        (
            with(&["poles"], json!([{"re": 1.0, "im": 3.0}])),
            "/poles/0",
        ),
        (
            with(
                &["poles"],
                json!([{"re": -1.0, "im": 3.0}, {"re": -1.0, "im": -3.0}]),
            ),
            "/poles/1",
        ),
        (
            with(
                &["poles"],
                json!([{"re": -1.0, "im": 3.0}, {"re": -2.0, "im": 3.0}, {"re": -3.0, "im": 0.0}]),
            ),
            "/poles",
        ),
        (with(&["poles"], json!([])), "/poles"),
        (
            with(&["delays", "velocity"], json!(-0.01)),
            "/delays/velocity",
        ),
        (with(&["max_sensitivity"], json!(1.0)), "/max_sensitivity"),
        (with(&["max_sensitivity"], json!(0.5)), "/max_sensitivity"),
        (
            with(&["system", "damping"], json!([[1.0, 0.0]])),
            "/system/damping",
        ),
        (
            with(&["system", "stiffness"], json!([[1.0, 0.0], [0.0]])),
            "/system/stiffness/1",
        ),
        (
            with(&["system", "mass"], json!([[1.0, 0.1], [0.2, 1.0]])),
            "/system/mass/1/0",
        ),
        (
            with(&["system", "mass"], json!([[1.0, 2.0], [2.0, 1.0]])),
            "/system/mass",
        ),
        (
            with(&["system", "input"], json!([0.0, 0.0])),
            "/system/input",
        ),
        (
            with(&["system", "poles"], json!([{"re": -1.0, "im": 2.0}])),
            "/system",
        ),
        (
            with(
                &["frequency_range"],
                json!({"min_frequency": 10.0, "max_frequency": 5.0}),
            ),
            "/frequency_range/max_frequency_rad_s",
        ),
        (
            with(&["spectrum"], json!({"collocation_degree": 1})),
            "/spectrum/collocation_degree",
        ),
        (with(&["search"], json!({"span": -1.0})), "/search/span"),
        (with(&["unknown_field"], json!(1)), ""),
    ];
    for (body, pointer) in cases {
        let r = post(DESIGN, &body).await;
        assert_eq!(
            r.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{pointer}: {}",
            r.body
        );
        if !pointer.is_empty() {
            assert_points_at(DESIGN, &body, pointer).await;
        }
    }
    // The exact open-loop pole.
    let pole = ok(&post(DESIGN, &example("receptance-design-test2.json")).await)["open_loop_poles"]
        [0]
    .clone();
    assert_points_at(DESIGN, &with(&["poles"], json!([pole])), "/poles/0").await;
    let mut a = example("receptance-analyze-test1-thesis-gains.json");
    a["gains"]["velocity"] = json!([1.0]);
    assert_points_at(ANALYZE, &a, "/gains/velocity").await;
    let mut a = example("receptance-analyze-test1-thesis-gains.json");
    a["impulse"] = json!({"duration": 1e9});
    let r = post(ANALYZE, &a).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    let r = send("POST", DESIGN, "{\"system\": ", None).await;
    assert_eq!(r.status, StatusCode::BAD_REQUEST);
}

#[tokio::test]
async fn csv_and_svg_renderings() {
    let body = example("receptance-analyze-test1-thesis-gains.json").to_string();
    let r = send("POST", ANALYZE, body.clone(), Some("text/csv")).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.content_type.starts_with("text/csv"));
    // One table per answer: the Nyquist samples by default, the others by `table`.
    assert!(!r.body.contains("\n\n"));
    assert!(r.body.starts_with("frequency_rad_s,re,im,distance\n"));
    assert_eq!(r.body.lines().count(), 2001);
    let r = send(
        "POST",
        &format!("{ANALYZE}?table=impulse"),
        body.clone(),
        Some("text/csv"),
    )
    .await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(
        r.body
            .starts_with("t_s,displacement_0,displacement_1,control\n"),
        "{}",
        &r.body[..60]
    );
    let r = send(
        "POST",
        &format!("{ANALYZE}?format=csv&table=roots"),
        body.clone(),
        None,
    )
    .await;
    assert!(r.body.starts_with("root,re_1_s,im_rad_s,residual,natural_frequency_rad_s,natural_frequency_hz,damping_ratio\n"), "{}", r.body);
    let r = send(
        "POST",
        &format!("{ANALYZE}?format=csv&table=bode"),
        body.clone(),
        None,
    )
    .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    let r = send("POST", &format!("{ANALYZE}?format=svg"), body, None).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.content_type, "image/svg+xml");
    assert!(r.body.starts_with("<svg") || r.body.contains("<svg"));
    assert!(r.body.contains("Pole map") && r.body.contains("impulse response"));
    let body = example("receptance-design-test1.json").to_string();
    let r = send("POST", &format!("{DESIGN}?format=csv"), body.clone(), None).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.body.starts_with("frequency_rad_s,re,im,distance\n"));
    let r = send("POST", DESIGN, body, Some("image/svg+xml")).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(
        r.body.contains("<circle") || r.body.contains("circle"),
        "the Ms circle"
    );
}
