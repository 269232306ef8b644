//! Controller-ready outputs: the peaks (speed, acceleration, jerk, norms and per axis) of the
//! motion a controller executes from the points at `output_step` (`planning::Peaks`, the clamped
//! cubic spline through them), on the thesis's test 1 plan (circle, 8 s, 14 s in all) at the 16 ms
//! controller cycle (876 points) and at the 1 ms integration step (14001 points).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use tiptrack::contract::{Budget, Endpoint};
use tiptrack::http::crane::wire::PlanRequest;
use tiptrack::http::crane::PlanEndpoint;
use tiptrack::planning::Peaks;

fn positions(output_step: f64) -> (Vec<f64>, Vec<f64>) {
    let mut body: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/examples/crane-plan-test1-circle-8s.json"
        ))
        .unwrap(),
    )
    .unwrap();
    body["output_step"] = serde_json::json!(output_step);
    let req: PlanRequest = serde_json::from_value(body).unwrap();
    let r = PlanEndpoint::compute(req, &Budget::unlimited()).unwrap();
    (r.platform.x, r.platform.y)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("peaks of the executed motion");
    for (label, output_step) in [
        ("876 points at 16 ms", 0.016),
        ("14001 points at 1 ms", 0.001),
    ] {
        let (x, y) = positions(output_step);
        g.bench_function(label, |b| {
            b.iter(|| Peaks::of_positions(black_box(&x), black_box(&y), output_step))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
