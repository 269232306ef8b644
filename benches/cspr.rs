//! Cable-suspended robot (thesis Chapters 4 and 5): one control step (condensing
//! `Theta_0 (I ⊗ V)` and the 9-variable QP) with the dense active-set solver and with Clarabel,
//! and the whole spiral of Test 3 (14 s, 7000 control steps, 56 000 RK4 steps): flexible cables
//! with MPC-EI (Chapter 4), and MPC-ERD (Chapter 5, its default `erd_hold`) with rigid and with
//! flexible cables.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use tiptrack::cancel::Cancel;
use tiptrack::cspr::StepInput;
use tiptrack::cspr::{
    simulate, test3_spiral, CableModel, Formulation, MpcSettings, Robot, Scenario, Sensors,
    TensionMpc, Trajectory3,
};
use tiptrack::numeric::qp::QpMethod;

fn spiral(model: CableModel, formulation: Formulation) -> Scenario {
    Scenario {
        robot: Robot::default(),
        model,
        unilateral: true,
        trajectory: {
            let (path, timing) = test3_spiral();
            Trajectory3::new(&path, timing)
        },
        mpc: MpcSettings {
            formulation,
            ..MpcSettings::default()
        },
        sensors: Sensors::default(),
        substeps: 8,
    }
}

fn bench(c: &mut Criterion) {
    let robot = Robot::default();
    let p = Vector3::new(0.05, 0.32, -0.9);
    let u = robot.tensions_for(&p, &Vector3::zeros()).unwrap();
    // A step that moves the reference 5 mm down: some rate bounds become active.
    let bounds = vec![([10.0; 3], [200.0; 3]); 3];
    let input = StepInput {
        p,
        v: Vector3::new(0.2, -0.1, 0.05),
        p_prev: p - Vector3::new(0.2, -0.1, 0.05) * 2e-3,
        v_prev: Vector3::new(0.19, -0.1, 0.05),
        u_prev: u,
        reference: [0.05, 0.32, -0.905, 0.2, -0.1, 0.05, 0.0, 0.0, 0.0],
        reference_acc_prev: Vector3::zeros(),
        bounds: &bounds,
    };
    for (name, method) in [
        ("dense active set", QpMethod::ActiveSet),
        ("Clarabel", QpMethod::Clarabel),
    ] {
        let mut mpc = TensionMpc::new(
            &robot,
            MpcSettings {
                qp_method: method,
                ..MpcSettings::default()
            },
            None,
        );
        c.bench_function(
            &format!("cspr control step ({name}): V(p), condensing, QP"),
            |b| {
                b.iter(|| {
                    let v = robot.cables(&input.p).v;
                    mpc.step(&v, &input)
                })
            },
        );
    }
    let mut group = c.benchmark_group("cspr simulation");
    group.sample_size(10);
    for (name, model, formulation) in [
        (
            "flexible spiral, 14 s (Test 3)",
            CableModel::Flexible,
            Formulation::Ei,
        ),
        (
            "rigid spiral, 14 s, MPC-ERD",
            CableModel::Rigid,
            Formulation::Erd,
        ),
        (
            "flexible spiral, 14 s, MPC-ERD",
            CableModel::Flexible,
            Formulation::Erd,
        ),
    ] {
        let s = spiral(model, formulation);
        group.bench_function(name, |b| b.iter(|| simulate(&s, &Cancel::never()).unwrap()));
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
