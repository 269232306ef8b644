//! Stable-inversion feedforward (thesis Chapter 6): each test case, inversion alone and with the
//! open-loop verification; for the feeder, the crane circle and the arm at 30 degrees also the
//! whole `POST /v1/feedforward` computation of their example requests (JSON in, inversion,
//! verification, JSON out).

use criterion::{criterion_group, criterion_main, Criterion};
use tiptrack::cancel::Cancel;
use tiptrack::contract::{Budget, Format};
use tiptrack::http::feedforward::FeedforwardEndpoint;
use tiptrack::inversion::robustness::{monte_carlo, StudySettings};
use tiptrack::inversion::verify::{simulate, SimOptions};
use tiptrack::inversion::{solve, Settings};
use tiptrack::model::{CranePlant, FlexibleArm, VibratoryFeeder};
use tiptrack::motion::{Law, Moves, Path, PeriodicWave, PlanarTrajectory, Timing};

/// The text of `examples/NAME.json`.
fn example(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/examples/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

/// The whole computation of an example request, JSON in and JSON out (the CLI's path).
fn request(c: &mut Criterion, label: &str, name: &str) {
    let body = example(name);
    c.bench_function(label, |b| {
        b.iter(|| {
            tiptrack::contract::run::<FeedforwardEndpoint>(
                body.as_bytes(),
                &Format::Json.into(),
                &Budget::unlimited(),
            )
            .unwrap()
        })
    });
}

/// The feeder's wave of Section 6.3.1 as the example request states it.
fn example_wave() -> PeriodicWave {
    let body: serde_json::Value = serde_json::from_str(&example("feedforward-feeder")).unwrap();
    let r = &body["reference"];
    assert_eq!(r["law"], "poly5");
    let list = |key: &str| -> Vec<f64> {
        let values = r[key].as_array().unwrap();
        values.iter().map(|v| v.as_f64().unwrap()).collect()
    };
    let cycles = r["cycles"].as_u64().unwrap() as usize;
    let (levels, durations) = (list("levels"), list("durations"));
    let hold = r["hold"].as_f64().unwrap();
    PeriodicWave::new(
        list("base"),
        list("amplitude"),
        list("phase"),
        &levels,
        &durations,
        Law::Poly5,
        cycles,
        hold,
    )
    .unwrap()
}

fn feeder(c: &mut Criterion) {
    let plant = VibratoryFeeder::default().assemble().unwrap();
    let wave = example_wave();
    let mut settings = Settings::new(1e-5, 1e-4);
    settings.alpha = Some(0.99);
    c.bench_function("feeder 13 DOF, 0.39 s at 10 us: inversion", |b| {
        b.iter(|| solve(&plant, &wave, &settings, &Cancel::never()).unwrap())
    });
    let ff = solve(&plant, &wave, &settings, &Cancel::never()).unwrap();
    c.bench_function("feeder 13 DOF: verification at 5 us", |b| {
        b.iter(|| simulate(&plant, &wave, &ff, &SimOptions::default(), &Cancel::never()).unwrap())
    });
    request(
        c,
        "feeder 13 DOF: example request, JSON in, JSON out (CLI path)",
        "feedforward-feeder",
    );
}

fn crane(c: &mut Criterion) {
    let crane = CranePlant::default();
    let path = Path::Circle {
        center: [-0.25, 0.0],
        radius: 0.25,
        start_angle: 0.0,
        turns: 1.0,
        clockwise: false,
    };
    let circle = PlanarTrajectory::new(
        &path,
        Timing {
            law: Law::Poly5,
            start: 4.0,
            duration: 10.0,
            hold: 4.0,
        },
    );
    for step in [1e-4, 1e-5] {
        let mut settings = Settings::new(step, 1e-2);
        settings.alpha = Some(0.99);
        c.bench_function(&format!("crane circle 18 s at {step} s: inversion"), |b| {
            b.iter(|| solve(&crane, &circle, &settings, &Cancel::never()).unwrap())
        });
    }
    let mut settings = Settings::new(1e-4, 1e-2);
    settings.alpha = Some(0.99);
    let ff = solve(&crane, &circle, &settings, &Cancel::never()).unwrap();
    c.bench_function("crane circle: verification at 50 us", |b| {
        b.iter(|| {
            simulate(
                &crane,
                &circle,
                &ff,
                &SimOptions::default(),
                &Cancel::never(),
            )
            .unwrap()
        })
    });
    request(
        c,
        "crane circle: example request (inversion at 0.1 ms, verification at 50 us, JSON)",
        "feedforward-crane-circle",
    );
}

fn arm(c: &mut Criterion) {
    let arm = FlexibleArm::default();
    let reach = 0.325 * 30f64.to_radians().sin();
    let reference = Moves::out_and_back(reach, 1.2, 1.0, Law::Poly5).unwrap();
    let settings = Settings::new(1e-3, 1e-3);
    c.bench_function(
        "flexible arm 30 deg, 4.4 s at 1 ms: inversion (automatic alpha)",
        |b| b.iter(|| solve(&arm, &reference, &settings, &Cancel::never()).unwrap()),
    );
    let ff = solve(&arm, &reference, &settings, &Cancel::never()).unwrap();
    c.bench_function("flexible arm 30 deg: verification at 0.5 ms", |b| {
        b.iter(|| {
            simulate(
                &arm,
                &reference,
                &ff,
                &SimOptions::default(),
                &Cancel::never(),
            )
            .unwrap()
        })
    });
    request(
        c,
        "flexible arm 30 deg: example request, JSON in, JSON out",
        "feedforward-arm-30deg",
    );
    // Section 6.5.4's Monte Carlo study (the thesis runs 2000), rayon over all cores, at the
    // automatic simulation step (1 ms here).
    let study = StudySettings::thesis(200, 1);
    c.bench_function("robustness arm 30 deg, 200 runs", |b| {
        b.iter(|| monte_carlo(&arm, &reference, &ff, &study, &Cancel::never()).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = feeder, crane, arm
}
criterion_main!(benches);
