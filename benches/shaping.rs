//! Shaper design (every family, and a convolved two-mode shaper with its sensitivity curve) and a
//! full `crane/compare` request on the thesis's test 1 (plan, ZV, unshaped).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use tiptrack::api::{Budget, Endpoint};
use tiptrack::http::crane::wire::CompareRequest;
use tiptrack::http::crane::CompareEndpoint;
use tiptrack::shaping::{sensitivity_curve, Mode, Shaper, ShaperKind};

fn bench(c: &mut Criterion) {
    let mode = Mode::new(3.1927, 0.00084);
    for kind in [
        ShaperKind::Zv,
        ShaperKind::Zvd,
        ShaperKind::Mzv,
        ShaperKind::Ei,
        ShaperKind::Ei2,
        ShaperKind::Ei3,
    ] {
        c.bench_function(&format!("shaper design: {}", kind.name()), |b| {
            b.iter(|| Shaper::design(kind, black_box(mode), 0.05).unwrap())
        });
    }
    let modes = [Mode::new(3.19, 0.001), Mode::new(14.0, 0.02)];
    c.bench_function("two-mode EI3 design + 1001-point sensitivity curve", |b| {
        b.iter(|| {
            let s = Shaper::design_multi(ShaperKind::Ei3, black_box(&modes), 0.05).unwrap();
            sensitivity_curve(&s, modes[0].natural_frequency, 0.001, 0.2, 3.0, 1001).unwrap()
        })
    });
    let mut body: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/examples/crane-compare-test1-circle-8s.json"
        ))
        .unwrap(),
    )
    .unwrap();
    body["shapers"] = serde_json::json!([{"kind": "zv"}]);
    let mut g = c.benchmark_group("crane/compare");
    g.sample_size(10);
    g.bench_function(
        "test1 circle 8 s: plan + ZV + unshaped, each verified twice",
        |b| {
            b.iter(|| {
                let req: CompareRequest = serde_json::from_value(body.clone()).unwrap();
                CompareEndpoint::compute(req, &Budget::unlimited()).unwrap()
            })
        },
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
