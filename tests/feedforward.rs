use axum::http::StatusCode;
use nalgebra::DMatrix;
use serde_json::{json, Value};

use crate::support::independent_linear::simulate_linear;
use crate::support::json::{matrix, max_of, series};
use crate::support::*;

const FF: &str = "/v1/feedforward";
const ROBUSTNESS: &str = "/v1/feedforward/robustness";

/// An independent check of returned forces ([`simulate_linear`], from rest at zero): max
/// |H z - y_ref| over the samples before the last.
fn independent_tracking_error(plant: &Value, response: &Value, substeps: usize) -> f64 {
    let (y, _) = simulate_linear(plant, response, substeps);
    let reference = series(&response["outputs"]["reference"]);
    let samples = y[0].len() - 1;
    y.iter()
        .zip(&reference)
        .flat_map(|(y, r)| y[..samples].iter().zip(r).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
}

/// The contract shape with a non-collocated output `y = 0.5 z1 + z2`: the returned forces,
/// simulated independently, make the output follow the 10 mm move.
#[tokio::test]
async fn contract_example_forces_track_when_simulated_independently() {
    let body = example("feedforward-contract.json");
    let d = post_ok(FF, &body).await;
    let n = d["t"].as_array().unwrap().len();
    assert_eq!(n, 1501);
    for key in ["forces", "actuated", "unactuated", "original"] {
        for s in d[key].as_array().unwrap() {
            assert_eq!(s.as_array().unwrap().len(), n, "{key}");
        }
    }
    assert_eq!(d["settings"]["alpha"], 0.99);
    let reported = max_of(&d["metrics"]["max_tracking_error"]);
    let independent = independent_tracking_error(&body["plant"], &d, 10);
    assert!(
        independent < 0.05 * 0.01,
        "independent simulation error {independent}"
    );
    assert!(
        (independent - reported).abs() < 0.2 * reported + 1e-7,
        "independent {independent} vs reported {reported}"
    );
}

/// The literal contract example has `y = z2` with the force on `z1`: Gamma_A = 0, which the
/// method cannot invert (thesis Eq. 109 needs Gamma_A^{-1}); the answer says so at the output.
#[tokio::test]
async fn literal_contract_output_has_singular_gamma_a() {
    let mut body = example("feedforward-contract.json");
    body["plant"]["output"] = json!([[0.0, 1.0]]);
    assert_points_at(FF, &body, "/plant/output").await;
}

/// Thesis Section 6.3 (vibratory feeder, 13 DOF, alpha = 0.99, RK4 at 10 us). The thesis reports a
/// max tracking error of 1 % of the 5 mm amplitude; tiptrack does NOT reproduce it (about 28 %,
/// see the unit golden test and the issue report): this test checks the plumbing, the partition,
/// the alpha = 1 boundary and an independent re-simulation of the returned forces.
#[tokio::test]
async fn feeder_section_6_3_through_http() {
    let assembled = tiptrack::model::VibratoryFeeder::default()
        .assemble()
        .unwrap();
    if std::env::var_os("UPDATE_EXAMPLES").is_some() {
        write_feeder_example(&assembled);
    }
    let body = example("feedforward-feeder.json");
    assert!(
        (matrix(&body["plant"]["mass"]) - assembled.mass()).amax() < 1e-9,
        "example out of date with the assembly"
    );
    assert!(
        (matrix(&body["plant"]["stiffness"]) - assembled.stiffness()).amax()
            < 1e-6 * assembled.stiffness().amax()
    );
    let d = post_ok(FF, &body).await;
    let max = max_of(&d["metrics"]["max_tracking_error"]);
    assert!(max < 0.35 * 5e-3 && max > 1e-7, "max tracking error {max}");
    // Q^T B_z = [B_A; 0] (Eq. 102).
    let q = matrix(&d["partition"]["q"]);
    let lower = (q.transpose() * assembled.input()).rows(3, 10).amax();
    assert!(lower < 1e-12);
    let independent = independent_tracking_error(&body["plant"], &d, 10);
    assert!(
        (independent - max).abs() < 0.05 * max,
        "independent {independent} vs reported {max}"
    );
    let mut unstable = body.clone();
    unstable["alpha"] = json!(1.0);
    assert_points_at(FF, &unstable, "/alpha").await;
}

/// The feeder example is generated from [`tiptrack::model::VibratoryFeeder`] (run the tests with
/// `UPDATE_EXAMPLES=1` after changing the assembly).
fn write_feeder_example(plant: &tiptrack::model::LinearPlant) {
    let rows = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|i| m.row(i).iter().copied().collect())
            .collect()
    };
    let phase = 40f64.to_radians();
    let body = json!({
        "plant": {"kind": "linear", "mass": rows(plant.mass()), "damping": rows(plant.damping()),
                  "stiffness": rows(plant.stiffness()), "input": rows(plant.input()), "output": rows(plant.output_matrix())},
        "reference": {"kind": "wave", "base": [0.0, 0.0, 0.0], "amplitude": [0.005, 0.005, 0.005],
                      "phase": [0.0, phase, 2.0 * phase], "levels": [1.0, -1.0], "durations": [0.025, 0.005],
                      "law": "poly5", "cycles": 6, "hold": 0.2},
        "alpha": 0.99, "step": 1e-5, "output_step": 1e-4
    });
    let path = format!(
        "{}/examples/feedforward-feeder.json",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::write(path, serde_json::to_string_pretty(&body).unwrap() + "\n").unwrap();
}

/// Thesis Section 6.4 (crane, circle of 0.5 m in 10 s): poles -17.86 +/- 25.73i at alpha = 0.99,
/// max tracking error about 0.11 mm, contour 0.12 mm; benchmark [3] worse (0.35 mm).
#[tokio::test]
async fn crane_section_6_4_through_http() {
    let body = example("feedforward-crane-circle.json");
    let d = post_ok(FF, &body).await;
    for p in d["internal_dynamics_poles"].as_array().unwrap() {
        assert!((p["re"].as_f64().unwrap() + 17.86).abs() < 0.01);
        assert!((p["im"].as_f64().unwrap().abs() - 25.73).abs() < 0.01);
    }
    let max = max_of(&d["metrics"]["max_tracking_error"]);
    let contour = d["metrics"]["max_contour_error"].as_f64().unwrap();
    assert!(
        max < 0.15e-3 && contour < 0.15e-3,
        "tracking {max}, contour {contour}"
    );
    assert!(d["original"].is_null());
    let mut bench = body.clone();
    bench["mode"] = json!("benchmark");
    let b = post(FF, &bench).await.json();
    assert!(max_of(&b["metrics"]["max_tracking_error"]) > 1.5 * max);
}

/// Thesis Section 6.5 (flexible arm, 30 and 50 degree pick-and-place, RK4 at 1 ms): errors no
/// larger than 1.3 / 0.45 mm and 2.5 / 0.8 mm (max / RMS); benchmark I worse.
#[tokio::test]
async fn flexible_arm_section_6_5_through_http() {
    for (file, max_thesis, rms_thesis) in [
        ("feedforward-arm-30deg.json", 1.3e-3, 0.45e-3),
        ("feedforward-arm-50deg.json", 2.5e-3, 0.8e-3),
    ] {
        let body = example(file);
        let d = post(FF, &body).await.json();
        let (max, rms) = (
            max_of(&d["metrics"]["max_tracking_error"]),
            max_of(&d["metrics"]["rms_tracking_error"]),
        );
        assert!(
            max <= max_thesis && rms <= rms_thesis,
            "{file}: {max} / {rms}"
        );
        assert_eq!(d["settings"]["alpha_rule"], "automatic");
        let mut bench = body.clone();
        bench["mode"] = json!("benchmark");
        let b = post(FF, &bench).await.json();
        assert!(
            max_of(&b["metrics"]["max_tracking_error"]) > max,
            "{file}: benchmark I must be worse"
        );
    }
}

/// Section 6.5.4's Monte Carlo study, small: seeded, repeatable, perturbations hurt on average.
#[tokio::test]
async fn robustness_study_through_http() {
    let mut body = example("feedforward-robustness-arm-30deg.json");
    body["study"]["runs"] = json!(24);
    let d = post_ok(ROBUSTNESS, &body).await;
    let s = &d["study"];
    assert_eq!(s["rms_errors"].as_array().unwrap().len(), 24);
    assert!(s["mean_rms_error"].as_f64().unwrap() > s["nominal_rms_error"].as_f64().unwrap());
    assert!(s["max_rms_error"].as_f64().unwrap() >= s["mean_rms_error"].as_f64().unwrap());
    let n = d["t"].as_array().unwrap().len();
    assert_eq!(d["band"]["lower"][0].as_array().unwrap().len(), n);
    let again = post(ROBUSTNESS, &body).await.json();
    assert_eq!(again["study"]["rms_errors"], s["rms_errors"]);
    let csv = send("POST", ROBUSTNESS, body.to_string(), Some("text/csv")).await;
    assert!(csv
        .body
        .starts_with("t_s,reference_0,band_lower_0,band_upper_0\n"));
    let mut big = body.clone();
    big["study"]["runs"] = json!(1_000_000);
    assert_points_at(ROBUSTNESS, &big, "/study/runs").await;
    // Section 6.5.4's list by default (not the encoder mass), at the automatic step (1 ms).
    let used: Vec<&str> = s["perturbed_parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(used.len(), 8, "{used:?}");
    assert!(!used.contains(&"joint_mass"));
    assert_eq!(d["settings"]["verification_step"], json!(0.001));
    let mut named = body.clone();
    named["study"]["perturbed_parameters"] = json!(["joint_mass"]);
    let n = post(ROBUSTNESS, &named).await.json();
    assert_eq!(n["study"]["perturbed_parameters"], json!(["joint_mass"]));
    assert_ne!(n["study"]["rms_errors"], s["rms_errors"]);
    let mut unknown = body.clone();
    unknown["study"]["perturbed_parameters"] = json!(["link1_length", "link_length"]);
    assert_points_at(ROBUSTNESS, &unknown, "/study/perturbed_parameters/1").await;
    let mut crane = example("feedforward-crane-circle.json");
    crane["study"] =
        json!({"runs": 2, "relative_std": 0.05, "perturbed_parameters": ["load_mass"]});
    assert_points_at(ROBUSTNESS, &crane, "/study/perturbed_parameters").await;
}

#[tokio::test]
async fn csv_and_svg() {
    let body = example("feedforward-contract.json");
    let csv = send("POST", FF, body.to_string(), Some("text/csv")).await;
    assert_eq!(csv.status, StatusCode::OK);
    assert!(
        csv.body.starts_with(
            "t_s,forces_0,actuated_0,unactuated_0,outputs_reference_0,outputs_simulated_0\n"
        ),
        "{}",
        &csv.body[..80]
    );
    assert_eq!(csv.body.lines().count(), 1502);
    let svg = send("POST", &format!("{FF}?format=svg"), body.to_string(), None).await;
    assert_eq!(svg.status, StatusCode::OK);
    assert!(svg.body.starts_with("<svg"));
}

/// Every kind of bad input is a 422 that points at the field.
#[tokio::test]
async fn bad_input_points_at_the_field() {
    let good = example("feedforward-contract.json");
    let with = |ptr: &str, value: Value| {
        let mut b = good.clone();
        *b.pointer_mut(ptr).unwrap() = value;
        b
    };
    let cases = [
        (
            with("/plant/mass", json!([[1.0, 0.5], [0.0, 1.0]])),
            "/plant/mass",
        ),
        (
            with("/plant/mass", json!([[1.0, 2.0], [2.0, 1.0]])),
            "/plant/mass",
        ),
        (with("/plant/mass", json!([[1.0, 0.0]])), "/plant/mass"),
        (with("/plant/input", json!([[0.0], [0.0]])), "/plant/input"),
        (
            with("/plant/input", json!([[1.0, 0.0], [0.0, 1.0]])),
            "/plant/input",
        ),
        (
            with("/plant/output", json!([[0.5, 1.0], [1.0, 0.0]])),
            "/plant/output",
        ),
        (with("/plant/output", json!([[0.0, 1.0]])), "/plant/output"),
        (
            with("/reference/segments/0/duration", json!(0.0)),
            "/reference/segments/0/duration",
        ),
        (
            with("/reference/segments/0/to", json!([0.01, 0.02])),
            "/reference/segments/0/to",
        ),
        (
            with("/reference/start", json!([0.0, 0.0])),
            "/reference/segments/0/to",
        ),
        (with("/alpha", json!(1.5)), "/alpha"),
        (with("/step", json!(-1.0)), "/step"),
        (with("/output_step", json!(0.00015)), "/output_step"),
        (with("/step", json!(0.5)), "/output_step"),
    ];
    for (body, ptr) in cases {
        assert_points_at(FF, &body, ptr).await;
    }
    // A wave with a zero-time move jumps: not twice differentiable.
    let mut wave = good.clone();
    wave["reference"] = json!({"kind": "wave", "base": [0.0], "amplitude": [0.01], "levels": [1.0, 0.0], "durations": [0.0, 0.1], "cycles": 2});
    assert_points_at(FF, &wave, "/reference/durations/0").await;
    // An unstable alpha lists the poles.
    let mut nmp = good.clone();
    nmp["plant"]["output"] = json!([[-0.2, 1.0]]);
    nmp["alpha"] = json!(1.0);
    let r = post(FF, &nmp).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.body);
    assert!(
        r.body.contains("/alpha") || r.body.contains("/step"),
        "{}",
        r.body
    );
    // Unknown fields and kinds.
    let mut unknown = good.clone();
    unknown["beta"] = json!(0.5);
    assert_eq!(
        post(FF, &unknown).await.status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    let mut too_long = good.clone();
    too_long["reference"]["segments"][1]["dwell"] = json!(1e6);
    let r = post(FF, &too_long).await;
    assert_eq!(
        r.status,
        StatusCode::UNPROCESSABLE_ENTITY,
        "{}",
        &r.body[..r.body.len().min(300)]
    );
}
