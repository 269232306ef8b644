//! Chapter 7 test 1 (circle, 8 s, Table 10 crane, beta 0.9999, RK4 at 1 ms, 16 ms output):
//! the planner alone, the two verification simulations (one after the other and in lockstep), the
//! whole computation (plan, decimation, both verifications), and the same request end to end
//! through the router; `crane/compare` of test 1
//! (plan, ZV, unshaped) and the feedforward crane circle example through `contract::run`.

use criterion::{criterion_group, criterion_main, Criterion};
use tiptrack::contract::{Budget, Endpoint, Format};
use tiptrack::crane_sim::{simulate_swing, simulate_swing_pair, PlatformSpline};
use tiptrack::http::crane::wire::PlanRequest;
use tiptrack::http::crane::PlanEndpoint;
use tiptrack::model::Crane;
use tiptrack::motion::PlanarTrajectory;
use tower::ServiceExt;

fn example(name: &str) -> String {
    std::fs::read_to_string(format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn request() -> String {
    example("crane-plan-test1-circle-8s.json")
}

fn bench(c: &mut Criterion) {
    let body = request();
    let crane = Crane::table10();
    let traj = PlanarTrajectory::thesis_circle(2.0, 8.0, 4.0);
    c.bench_function(
        "crane/plan test1: planner only (Eq. 151, 14000 RK4 steps)",
        |b| {
            b.iter(|| {
                tiptrack::planning::plan(
                    &crane,
                    &traj,
                    0.9999,
                    1e-3,
                    14_000,
                    &tiptrack::cancel::Cancel::never(),
                )
                .unwrap()
            })
        },
    );
    // The verification's two simulations (Eq. 144 at 0.5 ms over 14 s, under the plan at 1 ms and
    // under its 16 ms decimation): one after the other, as two threads would each run one, and in
    // lockstep in the two lanes of one thread (each lane bit for bit the scalar simulation).
    {
        let cancel = tiptrack::cancel::Cancel::never();
        let plan = tiptrack::planning::plan(&crane, &traj, 0.9999, 1e-3, 14_000, &cancel).unwrap();
        let [x, y] = plan
            .platform
            .map(|k| k.iter().map(|k| k.p).collect::<Vec<f64>>());
        let decimate = |v: &[f64]| v.iter().step_by(16).copied().collect::<Vec<f64>>();
        let fine = PlatformSpline::through(0.0, 1e-3, &x, &y);
        let coarse = PlatformSpline::through(0.0, 0.016, &decimate(&x), &decimate(&y));
        c.bench_function(
            "crane/plan test1: the two verification simulations, one after the other",
            |b| {
                b.iter(|| {
                    [&fine, &coarse]
                        .map(|p| simulate_swing(&crane, p, 14.0, 5e-4, &cancel).unwrap())
                })
            },
        );
        c.bench_function(
            "crane/plan test1: the two verification simulations in lockstep",
            |b| b.iter(|| simulate_swing_pair(&crane, [&fine, &coarse], 14.0, 5e-4, &cancel)),
        );
    }
    c.bench_function("crane/plan test1: plan + decimation + verification", |b| {
        b.iter(|| {
            let req: PlanRequest = serde_json::from_str(&body).unwrap();
            PlanEndpoint::compute(req, &Budget::unlimited()).unwrap()
        })
    });
    c.bench_function("crane/plan test1: JSON in, JSON out (CLI path)", |b| {
        b.iter(|| {
            tiptrack::contract::run::<PlanEndpoint>(
                body.as_bytes(),
                &Format::Json.into(),
                &Budget::unlimited(),
            )
            .unwrap()
        })
    });
    // Test 1 with the plan, ZV and the unshaped command (the example compares ZVD and EI too).
    let compare = {
        let mut v: serde_json::Value =
            serde_json::from_str(&example("crane-compare-test1-circle-8s.json")).unwrap();
        v["shapers"] = serde_json::json!([{"kind": "zv"}]);
        v.to_string()
    };
    c.bench_function(
        "crane/compare test1 (plan, ZV, unshaped): contract::run",
        |b| {
            b.iter(|| {
                let run = tiptrack::http::ENDPOINTS
                    .iter()
                    .find(|(n, _)| *n == "crane/compare")
                    .unwrap()
                    .1;
                run(
                    compare.as_bytes(),
                    &Format::Json.into(),
                    &Budget::unlimited(),
                )
                .unwrap()
            })
        },
    );
    let circle = example("feedforward-crane-circle.json");
    c.bench_function("feedforward crane circle example: contract::run", |b| {
        b.iter(|| {
            let run = tiptrack::http::ENDPOINTS
                .iter()
                .find(|(n, _)| *n == "feedforward")
                .unwrap()
                .1;
            run(
                circle.as_bytes(),
                &Format::Json.into(),
                &Budget::unlimited(),
            )
            .unwrap()
        })
    });
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let app = tiptrack::http::app();
    c.bench_function("crane/plan test1: end to end through the router", |b| {
        b.to_async(&rt).iter(|| async {
            let req = axum::http::Request::post("/v1/crane/plan")
                .header("content-type", "application/json")
                .body(axum::body::Body::from(body.clone()))
                .unwrap();
            let res = app.clone().oneshot(req).await.unwrap();
            assert!(res.status().is_success());
            http_body_util::BodyExt::collect(res.into_body())
                .await
                .unwrap()
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);
