//! Stable-inversion feedforward (thesis Chapter 6): each test case, inversion alone and with the
//! open-loop verification; for the feeder also the whole `POST /v1/feedforward` computation of
//! its example request (JSON in, inversion, verification, JSON out).

use criterion::{criterion_group, criterion_main, Criterion};
use tiptrack::cancel::Cancel;
use tiptrack::contract::{Budget, Format};
use tiptrack::http::feedforward::FeedforwardEndpoint;
use tiptrack::inversion::robustness::{monte_carlo, StudySettings};
use tiptrack::inversion::verify::{simulate, SimOptions};
use tiptrack::inversion::{solve, Settings};
use tiptrack::model::{CranePlant, FlexibleArm, VibratoryFeeder};
use tiptrack::motion::{Law, Moves, Path, PeriodicWave, PlanarTrajectory, Timing};

fn feeder(c: &mut Criterion) {
    let plant = VibratoryFeeder::default().assemble().unwrap();
    let phase = 40f64.to_radians();
    let wave = PeriodicWave::new(
        vec![0.0; 3],
        vec![5e-3; 3],
        vec![0.0, phase, 2.0 * phase],
        &[1.0, -1.0],
        &[0.025, 0.005],
        Law::Poly5,
        6,
        0.2,
    )
    .unwrap();
    let mut settings = Settings::new(1e-5, 1e-4);
    settings.alpha = Some(0.99);
    c.bench_function("feeder 13 DOF, 0.39 s at 10 us: inversion", |b| {
        b.iter(|| solve(&plant, &wave, &settings, &Cancel::never()).unwrap())
    });
    let ff = solve(&plant, &wave, &settings, &Cancel::never()).unwrap();
    c.bench_function("feeder 13 DOF: verification at 5 us", |b| {
        b.iter(|| simulate(&plant, &wave, &ff, &SimOptions::default(), &Cancel::never()).unwrap())
    });
    let body = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/feedforward-feeder.json"
    ))
    .unwrap();
    c.bench_function(
        "feeder 13 DOF: example request, JSON in, JSON out (CLI path)",
        |b| {
            b.iter(|| {
                tiptrack::contract::run::<FeedforwardEndpoint>(
                    body.as_bytes(),
                    &Format::Json.into(),
                    &Budget::unlimited(),
                )
                .unwrap()
            })
        },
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
