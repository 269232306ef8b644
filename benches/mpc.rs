//! MPC with embedded reference dynamics (thesis Chapter 2): one control step with `N_c = 1` (the
//! exact clamp), one general dense QP step (`N_c = 5`, bounds active, warm-started active set and
//! Clarabel), and whole 6 s closed-loop simulations of the arm (6000 steps, 4 substeps).

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use tiptrack::cancel::Cancel;
use tiptrack::model::two_link_arm::TwoLinkArm;
use tiptrack::mpc::{pick_place_cycle, prepare};
use tiptrack::mpc::{
    simulate, Bounds, Controller, Formulation, Initial, MpcSettings, ReferenceModelKind, Sensors,
    SimulationSettings,
};
use tiptrack::numeric::qp::QpMethod;

fn settings(formulation: Formulation, nc: usize, qp: QpMethod) -> MpcSettings {
    MpcSettings {
        control_horizon: nc,
        move_bounds: (nc > 1).then(|| Bounds {
            min: vec![-2e-3],
            max: vec![2e-3],
        }),
        qp_solver: qp,
        ..MpcSettings::table2(
            formulation,
            ReferenceModelKind::PositionVelocityAcceleration,
        )
    }
}

fn bench(c: &mut Criterion) {
    let arm = TwoLinkArm::default();
    let r = pick_place_cycle(3.0);
    let never = Cancel::never();
    // one step from a state in the middle of a move, bounds active for N_c = 5
    let x = [2e-4, -1e-4, 0.2, 0.1, -0.05];
    let rho = [0.0, 0.1, 0.2];
    let u_prev = [0.39];

    let p1 = prepare(
        &arm,
        &settings(Formulation::Erd, 1, QpMethod::ActiveSet),
        &r,
        6000,
        &never,
    )
    .unwrap();
    let mut ctl = Controller::new(&p1.condensed, QpMethod::ActiveSet);
    let mut du = [0.0];
    c.bench_function("mpc step N_c=1 (erd, clamp)", |b| {
        b.iter(|| {
            ctl.step(black_box(&x), black_box(&rho), &u_prev, &mut du)
                .unwrap()
        })
    });

    let p5 = prepare(
        &arm,
        &settings(Formulation::Erd, 5, QpMethod::ActiveSet),
        &r,
        6000,
        &never,
    )
    .unwrap();
    let mut ctl = Controller::new(&p5.condensed, QpMethod::ActiveSet);
    let rep = ctl.step(&x, &rho, &u_prev, &mut du).unwrap();
    assert!(rep.active > 0, "the benchmark step must have active bounds");
    c.bench_function(
        "mpc step N_c=5 (dense QP, bounds active, active set)",
        |b| {
            b.iter(|| {
                ctl.step(black_box(&x), black_box(&rho), &u_prev, &mut du)
                    .unwrap()
            })
        },
    );
    let mut ctl = Controller::new(&p5.condensed, QpMethod::Clarabel);
    c.bench_function("mpc step N_c=5 (dense QP, bounds active, Clarabel)", |b| {
        b.iter(|| {
            ctl.step(black_box(&x), black_box(&rho), &u_prev, &mut du)
                .unwrap()
        })
    });

    let sim = SimulationSettings {
        initial: Initial::StaticEquilibrium,
        substeps: 4,
        sensors: Some(Sensors {
            counts_per_revolution: vec![2000.0, 2000.0],
            speed_filter_cutoff: 15.0,
        }),
        actuator_bandwidth: None,
        delay: 0,
        disturbances: vec![],
        hold: 0.0,
        hold_on_failure: false,
        record_trace: false,
    };
    let mut g = c.benchmark_group("mpc closed loop 6 s arm (6000 steps, 4 substeps)");
    g.sample_size(20);
    for f in [Formulation::Ei, Formulation::Erd, Formulation::Preview] {
        let s = settings(f, 1, QpMethod::ActiveSet);
        g.bench_function(f.name(), |b| {
            b.iter(|| simulate(&arm, &s, &sim, &r, &never).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
