//! MPC with embedded reference dynamics (thesis Chapter 2): the golden closed-loop cases of
//! Section 2.4 (Figs. 4 and 10), finer encoders, the exported QP re-solved independently, several
//! inputs with active bounds, infeasible hard and never-failing soft constraints.

use nalgebra::{DMatrix, DVector};
use tiptrack::cancel::Cancel;
use tiptrack::model::two_link_arm::TwoLinkArm;
use tiptrack::model::LinearPlant;
use tiptrack::motion::{Law, Moves, Segment};
use tiptrack::mpc::design::prepare;
use tiptrack::mpc::simulate::{run, Disturbance};
use tiptrack::mpc::{
    simulate, Bounds, Formulation, Initial, MpcError, MpcSettings, OutputBounds,
    ReferenceModelKind, Run, Sensors, SimulationSettings, SoftPenalty,
};
use tiptrack::numeric::qp::{QpMethod, QpProblem};

/// Table 2.
fn table2(formulation: Formulation, kind: ReferenceModelKind) -> MpcSettings {
    MpcSettings {
        sample_time: 1e-3,
        formulation,
        reference_model: kind,
        rank: None,
        prediction_horizon: 140,
        control_horizon: 1,
        output_weight: vec![1.0],
        terminal_weight: vec![1.0],
        move_weight: vec![50.0],
        input_bounds: Some(Bounds {
            min: vec![-0.4],
            max: vec![0.4],
        }),
        move_bounds: None,
        output_bounds: None,
        qp_solver: QpMethod::ActiveSet,
    }
}

/// The Fig. 4 simulator: 2000 counts (500 ppr x4), 15 Hz speed filter, static equilibrium start.
fn fig4_sim(counts: Option<f64>) -> SimulationSettings {
    SimulationSettings {
        initial: Initial::StaticEquilibrium,
        substeps: 4,
        sensors: counts.map(|c| Sensors {
            counts_per_revolution: vec![c, c],
            speed_filter_cutoff: 15.0,
        }),
        actuator_bandwidth: None,
        delay: 0,
        disturbances: vec![],
        hold: 0.0,
        hold_on_failure: false,
        record_trace: false,
    }
}

/// One pick-place-pick cycle at ∓(l1 + l2) sin 20°, no dwell (ERRATA item 14).
fn cycle(task: f64) -> Moves {
    let x = 0.31 * 20f64.to_radians().sin();
    let mv = |to: f64| Segment::Move {
        to: vec![to],
        duration: task,
        law: Law::Poly5,
    };
    Moves::new(vec![-x], &[mv(x), mv(-x)]).unwrap()
}

fn arm_run(f: Formulation, kind: ReferenceModelKind, task: f64, counts: Option<f64>) -> Run {
    simulate(
        &TwoLinkArm::default(),
        &table2(f, kind),
        &fig4_sim(counts),
        &cycle(task),
        &Cancel::never(),
    )
    .unwrap()
}

const PS: ReferenceModelKind = ReferenceModelKind::PositionVelocity;
const PSA: ReferenceModelKind = ReferenceModelKind::PositionVelocityAcceleration;

/// Fig. 4 (simulation, 3 s task): standard MPC about 15.5 / 9.5 mm max / RMS, ERD(p,s) about
/// 2.8 / 0.61 mm, ERD(p,s,a) RMS about 0.53 mm (max at most the text's 3.3 mm, ERRATA item 15);
/// both ERD variants cut the max error by at least 75 % and the RMS by at least 90 %.
#[test]
fn fig4_standard_mpc_and_erd() {
    let ei = arm_run(Formulation::Ei, PS, 3.0, Some(2000.0));
    let ps = arm_run(Formulation::Erd, PS, 3.0, Some(2000.0));
    let psa = arm_run(Formulation::Erd, PSA, 3.0, Some(2000.0));
    let mm = |r: &Run| {
        (
            r.metrics.max_tracking_error * 1e3,
            r.metrics.rms_tracking_error * 1e3,
        )
    };
    let (e_max, e_rms) = mm(&ei);
    let (p_max, p_rms) = mm(&ps);
    let (a_max, a_rms) = mm(&psa);
    eprintln!("Fig. 4: ei {e_max:.2}/{e_rms:.2} mm, erd(p,s) {p_max:.2}/{p_rms:.3} mm, erd(p,s,a) {a_max:.2}/{a_rms:.3} mm");
    assert!((e_max - 15.5).abs() < 0.15 * 15.5, "ei max {e_max}");
    assert!((e_rms - 9.5).abs() < 0.15 * 9.5, "ei rms {e_rms}");
    assert!(
        p_max < 2.8 * 1.3 && p_rms < 0.61 * 1.3,
        "erd(p,s) {p_max} / {p_rms}"
    );
    assert!(
        a_max <= 3.3 && a_rms < 0.53 * 1.3,
        "erd(p,s,a) {a_max} / {a_rms}"
    );
    for (m, r) in [(p_max, p_rms), (a_max, a_rms)] {
        assert!(m <= 0.25 * e_max && r <= 0.10 * e_rms);
    }
    for r in [&ei, &ps, &psa] {
        assert_eq!(r.metrics.qp_failures, 0);
        assert!(r.metrics.max_input <= 0.4 + 1e-12);
        assert!(r.metrics.worst_bound_violation <= 1e-12);
        assert_eq!(r.t.len(), 6001);
        // starts in static equilibrium at the pick point, holding about -0.100 N m
        assert!(
            (r.initial_input[0] + 0.100).abs() < 0.005,
            "{:?}",
            r.initial_input
        );
        assert!((r.output[0][0] - r.reference[0][0]).abs() < 1e-12);
    }
}

/// Fig. 10 (1 s task): standard MPC about 47 / 29 mm; ERD at or below the thesis's experimental
/// 4.0 / 1.2 mm.
#[test]
fn fig10_one_second_task() {
    let ei = arm_run(Formulation::Ei, PS, 1.0, Some(2000.0));
    let psa = arm_run(Formulation::Erd, PSA, 1.0, Some(2000.0));
    let (e_max, e_rms) = (
        ei.metrics.max_tracking_error * 1e3,
        ei.metrics.rms_tracking_error * 1e3,
    );
    let (a_max, a_rms) = (
        psa.metrics.max_tracking_error * 1e3,
        psa.metrics.rms_tracking_error * 1e3,
    );
    eprintln!("Fig. 10: ei {e_max:.2}/{e_rms:.2} mm, erd(p,s,a) {a_max:.2}/{a_rms:.3} mm");
    assert!((e_max - 47.0).abs() < 0.15 * 47.0, "ei max {e_max}");
    assert!((e_rms - 29.0).abs() < 0.15 * 29.0, "ei rms {e_rms}");
    assert!(a_max <= 4.0 && a_rms <= 1.2, "erd {a_max} / {a_rms}");
}

/// Finer encoders never make the tracking worse (Fig. 5): 2000 -> 16000 counts -> exact state.
#[test]
fn finer_encoders_never_make_it_worse() {
    for kind in [PS, PSA] {
        let rms: Vec<f64> = [Some(2000.0), Some(16000.0), None]
            .iter()
            .map(|c| {
                arm_run(Formulation::Erd, kind, 3.0, *c)
                    .metrics
                    .rms_tracking_error
            })
            .collect();
        eprintln!("{kind:?}: rms by resolution {rms:?}");
        for w in rms.windows(2) {
            assert!(w[1] <= w[0] * 1.02, "{rms:?}");
        }
    }
}

/// Solve `min ½ vᵀHv + gᵀv, l ≤ Av ≤ u` exactly by enumerating active sets (independent of both
/// library solvers): the unique KKT point of a strictly convex QP.
fn enumerate_qp(p: &QpProblem) -> DVector<f64> {
    let n = p.g.len();
    let m = p.a.nrows();
    let mut best: Option<DVector<f64>> = None;
    let combos = 3usize.pow(m as u32);
    for code in 0..combos {
        let mut c = code;
        let mut act = Vec::new();
        for i in 0..m {
            match c % 3 {
                1 if p.l[i].is_finite() => act.push((i, p.l[i], -1.0)),
                2 if p.u[i].is_finite() => act.push((i, p.u[i], 1.0)),
                0 => {}
                _ => {
                    act.clear();
                    act.push((usize::MAX, 0.0, 0.0));
                    break;
                }
            }
            c /= 3;
        }
        if act.first().is_some_and(|a| a.0 == usize::MAX) || act.len() > n {
            continue;
        }
        let k = act.len();
        let mut kkt = DMatrix::zeros(n + k, n + k);
        kkt.view_mut((0, 0), (n, n)).copy_from(&p.h);
        let mut rhs = DVector::zeros(n + k);
        rhs.rows_mut(0, n).copy_from(&(-&p.g));
        for (j, (row, b, _)) in act.iter().enumerate() {
            for c in 0..n {
                kkt[(c, n + j)] = p.a[(*row, c)];
                kkt[(n + j, c)] = p.a[(*row, c)];
            }
            rhs[n + j] = *b;
        }
        let Some(sol) = kkt.lu().solve(&rhs) else {
            continue;
        };
        let v = sol.rows(0, n).into_owned();
        // multipliers: H v + g + Aᵀ y = 0 with y = -sol[n + j]
        let ok_sign = act
            .iter()
            .enumerate()
            .all(|(j, (_, _, side))| -sol[n + j] * side >= -1e-12);
        let av = &p.a * &v;
        let feasible = (0..m).all(|i| av[i] >= p.l[i] - 1e-12 && av[i] <= p.u[i] + 1e-12);
        if ok_sign && feasible {
            best = Some(v);
            break;
        }
    }
    best.expect("a feasible strictly convex QP has a KKT point")
}

/// The exported parametric QP (Hessian, gradient maps, rows and bound maps), re-solved from each
/// step's `(x, ρ, u(k−1))` by an independent exact solver, reproduces the simulated moves to 1e-9
/// (arm, ERD, N_c = 3 with active input and move bounds).
#[test]
fn exported_qp_reproduces_the_moves() {
    let arm = TwoLinkArm::default();
    let mut s = table2(Formulation::Erd, PSA);
    s.control_horizon = 3;
    s.input_bounds = Some(Bounds {
        min: vec![-0.15],
        max: vec![0.1],
    });
    s.move_bounds = Some(Bounds {
        min: vec![-1.5e-4],
        max: vec![1.5e-4],
    });
    let mut sim = fig4_sim(None);
    sim.record_trace = true;
    let r = cycle(1.0);
    let steps = 2000;
    let c = Cancel::never();
    let prep = prepare(&arm, &s, &r, steps, &c).unwrap();
    let out = run(&arm, &s, &sim, &prep, steps, &c).unwrap();
    assert!(
        out.metrics.active_constraint_steps > 50,
        "{:?}",
        out.metrics
    );
    let q = &prep.condensed;
    let mut checked = 0;
    for (k, tr) in out.trace.iter().enumerate().step_by(7) {
        let x = DVector::from_column_slice(&tr.x);
        let rho = DVector::from_column_slice(&tr.rho);
        let up = DVector::from_column_slice(&tr.u_prev);
        let shift = &q.shift_state * &x + &q.shift_reference * &rho + &q.shift_input * &up;
        let p = QpProblem {
            h: q.hessian.clone(),
            g: &q.gradient_constant + &q.gradient_state * &x + &q.gradient_reference * &rho,
            a: q.rows.clone(),
            l: &q.lower + &shift,
            u: &q.upper + &shift,
        };
        let v = enumerate_qp(&p);
        assert!(
            (v[0] - out.moves[0][k]).abs() < 1e-9,
            "step {k}: {} vs {}",
            v[0],
            out.moves[0][k]
        );
        checked += 1;
    }
    assert!(checked > 200);
}

/// A 3-mass chain driven at two masses, two outputs: N_c = 4 with input, move and hard output
/// bounds active; the active-set and Clarabel closed loops agree (to 1e-5 after feedback has
/// propagated the interior-point solver's 1e-8-level differences), and every bound holds.
#[test]
fn several_inputs_with_active_bounds() {
    let mass = DMatrix::from_diagonal(&DVector::from_row_slice(&[1.0, 0.5, 1.0]));
    let k = 40.0;
    let stiffness = DMatrix::from_row_slice(3, 3, &[2.0 * k, -k, 0.0, -k, 2.0 * k, -k, 0.0, -k, k]);
    let damping = &stiffness * 0.01;
    let input = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    let output = DMatrix::from_row_slice(2, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let plant = LinearPlant::new(mass, damping, stiffness, input, output).unwrap();
    let mv = |a: f64, b: f64| Segment::Move {
        to: vec![a, b],
        duration: 1.0,
        law: Law::Poly5,
    };
    let r = Moves::new(
        vec![0.0, 0.0],
        &[mv(0.2, -0.1), Segment::Dwell(0.5), mv(0.0, 0.0)],
    )
    .unwrap();
    let settings = |qp| MpcSettings {
        sample_time: 0.01,
        formulation: Formulation::Preview,
        reference_model: PS,
        rank: None,
        prediction_horizon: 40,
        control_horizon: 4,
        output_weight: vec![1.0, 2.0],
        terminal_weight: vec![5.0, 5.0],
        move_weight: vec![1e-3, 1e-3],
        input_bounds: Some(Bounds {
            min: vec![-40.0, -40.0],
            max: vec![40.0, 40.0],
        }),
        move_bounds: Some(Bounds {
            min: vec![-0.8, -0.8],
            max: vec![0.8, 0.8],
        }),
        output_bounds: Some(OutputBounds {
            bounds: Bounds {
                min: vec![-0.02, -0.05],
                max: vec![0.02, 0.05],
            },
            relative_to_reference: true,
            soft: Some(SoftPenalty { l1: 1e4, l2: 1e6 }),
        }),
        qp_solver: qp,
    };
    let mut sim = fig4_sim(None);
    sim.initial = Initial::Rest;
    sim.hold = 1.0;
    let c = Cancel::never();
    let a = simulate(&plant, &settings(QpMethod::ActiveSet), &sim, &r, &c).unwrap();
    let b = simulate(&plant, &settings(QpMethod::Clarabel), &sim, &r, &c).unwrap();
    eprintln!("several inputs: {:?}", a.metrics);
    assert!(a.metrics.active_constraint_steps > 10);
    assert_eq!(a.metrics.qp_failures, 0);
    for i in 0..2 {
        for (x, y) in a.moves[i].iter().zip(&b.moves[i]) {
            assert!((x - y).abs() < 1e-5, "{x} vs {y}");
        }
        assert!(a.input[i].iter().all(|u| u.abs() <= 40.0 + 1e-12));
        assert!(a.moves[i].iter().all(|d| d.abs() <= 0.8 + 1e-12));
    }
    // multipliers scale with the L1 penalty (1e4)
    assert!(
        a.metrics.max_kkt_residual < 1e-8 * 1e4,
        "{}",
        a.metrics.max_kkt_residual
    );
    assert!(a.metrics.max_tracking_error < 0.05, "{:?}", a.metrics);
}

/// Hard output bounds that cannot hold give an error naming the step and the constraint; the
/// same bounds made soft never fail.
#[test]
fn infeasible_hard_and_soft_output_bounds() {
    let arm = TwoLinkArm::default();
    let mut s = table2(Formulation::Ei, PS);
    s.control_horizon = 2;
    s.move_bounds = Some(Bounds {
        min: vec![-1e-3],
        max: vec![1e-3],
    });
    s.output_bounds = Some(OutputBounds {
        bounds: Bounds {
            min: vec![-1e-4],
            max: vec![1e-4],
        },
        relative_to_reference: true,
        soft: None,
    });
    let mut sim = fig4_sim(None);
    sim.disturbances = vec![Disturbance {
        time: 0.1,
        value: vec![0.05],
    }];
    let c = Cancel::never();
    let r = cycle(1.0);
    match simulate(&arm, &s, &sim, &r, &c) {
        Err(MpcError::Infeasible {
            step, constraint, ..
        }) => {
            assert!(constraint.contains("output_bounds"), "{constraint}");
            eprintln!("infeasible at step {step}: {constraint}");
        }
        other => panic!(
            "expected an infeasible step, got {:?}",
            other.map(|r| r.metrics)
        ),
    }
    s.output_bounds.as_mut().unwrap().soft = Some(SoftPenalty { l1: 1e3, l2: 1e4 });
    let run = simulate(&arm, &s, &sim, &r, &c).unwrap();
    assert_eq!(run.metrics.qp_failures, 0);
    assert!(run.metrics.worst_bound_violation > 1e-4);
}

/// `N_c > N_p`, wrong shapes and an unstable tuning are setting errors.
#[test]
fn bad_settings_are_errors() {
    let arm = TwoLinkArm::default();
    let r = cycle(1.0);
    let c = Cancel::never();
    let sim = fig4_sim(None);
    let mut s = table2(Formulation::Ei, PS);
    s.control_horizon = 200;
    assert!(matches!(
        simulate(&arm, &s, &sim, &r, &c),
        Err(MpcError::Setting { field, .. }) if field == "controller.control_horizon"
    ));
    let mut s = table2(Formulation::Ei, PS);
    s.move_weight = vec![1.0, 2.0];
    assert!(matches!(
        simulate(&arm, &s, &sim, &r, &c),
        Err(MpcError::Setting { field, .. }) if field == "controller.move_weight"
    ));
    // a one-step horizon on the nonminimum-phase arm cannot stabilise it
    let mut s = table2(Formulation::Ei, PS);
    s.prediction_horizon = 1;
    s.move_weight = vec![1e-9];
    assert!(matches!(
        simulate(&arm, &s, &sim, &r, &c),
        Err(MpcError::Unstable { .. })
    ));
}
