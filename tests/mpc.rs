//! MPC with embedded reference dynamics (thesis Chapter 2): the golden closed-loop cases of
//! Section 2.4 (Figs. 4 and 10), finer encoders, the exported QP re-solved independently, several
//! inputs with active bounds, infeasible hard and never-failing soft constraints.

use nalgebra::{DMatrix, DVector};
use tiptrack::cancel::Cancel;
use tiptrack::model::two_link_arm::TwoLinkArm;
use tiptrack::model::LinearPlant;
use tiptrack::motion::{Law, Moves, Segment};
use tiptrack::mpc::prepare;
use tiptrack::mpc::{run, Disturbance};
use tiptrack::mpc::{
    simulate, Bounds, Formulation, Initial, MpcError, MpcSettings, OutputBounds,
    ReferenceModelKind, Run, Sensors, SimulationSettings, SoftPenalty,
};
use tiptrack::numeric::qp::{QpMethod, QpProblem};

/// Table 2.
fn table2(formulation: Formulation, kind: ReferenceModelKind) -> MpcSettings {
    MpcSettings::table2(formulation, kind)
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
    tiptrack::mpc::pick_place_cycle(task)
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
    // "about": within 25 % of the thesis's figures on both sides
    let about = |v: f64, thesis: f64| (v - thesis).abs() <= 0.25 * thesis;
    assert!(
        about(p_max, 2.8) && about(p_rms, 0.61),
        "erd(p,s) {p_max} / {p_rms}"
    );
    assert!(
        a_max <= 3.3 && about(a_rms, 0.53),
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

/// Finer encoders never make the tracking worse (Fig. 5: 500 ppr and 4000 ppr, read x4): 2000 ->
/// 4000 -> 16000 counts -> exact state, for standard MPC and both ERD variants, max and RMS (2 %
/// slack for the quantisation's sample-to-sample luck).
#[test]
fn finer_encoders_never_make_it_worse() {
    for (f, kind) in [
        (Formulation::Ei, PS),
        (Formulation::Erd, PS),
        (Formulation::Erd, PSA),
    ] {
        let errors: Vec<(f64, f64)> = [Some(2000.0), Some(4000.0), Some(16000.0), None]
            .iter()
            .map(|c| {
                let m = arm_run(f, kind, 3.0, *c).metrics;
                (m.max_tracking_error, m.rms_tracking_error)
            })
            .collect();
        eprintln!("{f:?} {kind:?}: (max, rms) by resolution {errors:?}");
        for w in errors.windows(2) {
            assert!(w[1].1 <= w[0].1 * 1.02, "rms {errors:?}");
            assert!(w[1].0 <= w[0].0 * 1.02, "max {errors:?}");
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
        // multipliers: H v + g + Aᵀ y = 0 with y = sol[n + j], y >= 0 at an upper bound (side
        // +1) and y <= 0 at a lower one (side -1)
        let scale = 1.0 + sol.rows(n, k).amax();
        let ok_sign = act
            .iter()
            .enumerate()
            .all(|(j, (_, _, side))| sol[n + j] * side >= -1e-10 * scale);
        let av = &p.a * &v;
        let feasible = (0..m).all(|i| av[i] >= p.l[i] - 1e-12 && av[i] <= p.u[i] + 1e-12);
        if ok_sign && feasible {
            best = Some(v);
            break;
        }
    }
    best.expect("a feasible strictly convex QP has a KKT point")
}

fn rows_of(v: &serde_json::Value) -> DMatrix<f64> {
    let rows = v.as_array().expect("a matrix");
    let ncols = rows
        .first()
        .and_then(|r| r.as_array())
        .map_or(0, |r| r.len());
    DMatrix::from_fn(rows.len(), ncols, |i, j| {
        rows[i][j].as_f64().expect("a number")
    })
}

fn vector_of(v: &serde_json::Value, missing: f64) -> DVector<f64> {
    let items = v.as_array().expect("a vector");
    DVector::from_iterator(
        items.len(),
        items.iter().map(|x| x.as_f64().unwrap_or(missing)),
    )
}

/// The parametric QP that `POST /v1/mpc/design` exports (Hessian, gradient maps, constraint
/// matrix and bound maps, read back from the JSON response), re-solved from each step's
/// `(x, ρ, u(k−1))` by an independent exact solver (enumeration of active sets), reproduces the
/// simulated moves to 1e-9 (arm, ERD, N_c = 3 with active input and move bounds). A negative
/// control shows the check can fail: the same QP with one Hessian entry changed by 1 % no longer
/// reproduces the moves.
#[tokio::test]
async fn exported_qp_reproduces_the_moves() {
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
    let x_pick = 0.31 * 20f64.to_radians().sin();
    let request = serde_json::json!({
        "plant": { "kind": "two_link_arm" },
        "sample_time": 0.001,
        "controller": {
            "formulation": "erd", "reference_model": "position_velocity_acceleration",
            "prediction_horizon": 140, "control_horizon": 3,
            "output_weight": 1.0, "move_weight": 50.0,
            "input_bounds": { "min": [-0.15], "max": [0.1] },
            "move_bounds": { "min": [-1.5e-4], "max": [1.5e-4] }
        },
        "reference": { "kind": "moves", "start": [-x_pick], "segments": [
            { "to": [x_pick], "duration": 1.0, "law": "poly5" },
            { "to": [-x_pick], "duration": 1.0, "law": "poly5" } ] }
    });
    let reply = crate::support::post("/v1/mpc/design", &request).await;
    assert_eq!(
        reply.status,
        200,
        "{}",
        &reply.body[..reply.body.len().min(500)]
    );
    let qp = reply.json()["qp"].clone();
    let h = rows_of(&qp["hessian"]);
    let (g0, gx, gr) = (
        vector_of(&qp["gradient_constant"], f64::NAN),
        rows_of(&qp["gradient_state"]),
        rows_of(&qp["gradient_reference"]),
    );
    let a = rows_of(&qp["constraints"]);
    let (l0, u0) = (
        vector_of(&qp["lower"], f64::NEG_INFINITY),
        vector_of(&qp["upper"], f64::INFINITY),
    );
    let (sx, sr, su) = (
        rows_of(&qp["shift_state"]),
        rows_of(&qp["shift_reference"]),
        rows_of(&qp["shift_input"]),
    );
    assert_eq!(h.nrows(), 3);
    assert_eq!(a.nrows(), qp["rows"].as_array().unwrap().len());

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
    let problem = |h: &DMatrix<f64>, tr: &tiptrack::mpc::TraceStep| {
        let x = DVector::from_column_slice(&tr.x);
        let rho = DVector::from_column_slice(&tr.rho);
        let up = DVector::from_column_slice(&tr.u_prev);
        let shift = &sx * &x + &sr * &rho + &su * &up;
        QpProblem {
            h: h.clone(),
            g: &g0 + &gx * &x + &gr * &rho,
            a: a.clone(),
            l: &l0 + &shift,
            u: &u0 + &shift,
        }
    };
    let mut wrong = h.clone();
    wrong[(0, 1)] *= 1.01;
    wrong[(1, 0)] *= 1.01;
    let (mut checked, mut active, mut detected) = (0, 0, 0);
    for (k, tr) in out.trace.iter().enumerate().step_by(7) {
        let v = enumerate_qp(&problem(&h, tr));
        assert!(
            (v[0] - out.moves[0][k]).abs() < 1e-9,
            "step {k}: {} vs {}",
            v[0],
            out.moves[0][k]
        );
        checked += 1;
        if out.active_constraints[k] > 0 {
            active += 1;
        }
        let w = enumerate_qp(&problem(&wrong, tr));
        if (w[0] - out.moves[0][k]).abs() > 1e-9 {
            detected += 1;
        }
    }
    eprintln!("exported QP: {checked} steps re-solved ({active} with active bounds); a 1 % Hessian error shows at {detected}");
    assert!(checked > 200 && active > 10);
    // (where the first move sits at a bound, the Hessian does not change it)
    assert!(detected > 20, "{detected} of {checked}");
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

/// The issue's example request (`examples/mpc-simulate-issue-request.json`): Table 2 plus move
/// bounds ±0.05 N m and soft output bounds ±12 mm relative to the reference, one 3 s move and a
/// 0.5 s dwell, 2000-count encoders. Its large errors are the behaviour of those bounds on
/// quantised increments, explained in docs/mpc.md ("Bounds and encoder quantisation"); this test
/// asserts each part of the explanation.
#[test]
fn issue_request_bounds_on_quantised_increments() {
    let x = 0.106;
    let reference = Moves::new(
        vec![-x],
        &[
            Segment::Move {
                to: vec![x],
                duration: 3.0,
                law: Law::Poly5,
            },
            Segment::Dwell(0.5),
        ],
    )
    .unwrap();
    let go = |f: Formulation, counts: Option<f64>, moves: bool, outputs: bool| {
        let mut s = table2(f, PSA);
        if moves {
            s.move_bounds = Some(Bounds {
                min: vec![-0.05],
                max: vec![0.05],
            });
        }
        if outputs {
            s.output_bounds = Some(OutputBounds {
                bounds: Bounds {
                    min: vec![-0.012],
                    max: vec![0.012],
                },
                relative_to_reference: true,
                soft: Some(SoftPenalty { l1: 1e3, l2: 1e4 }),
            });
        }
        let run = simulate(
            &TwoLinkArm::default(),
            &s,
            &fig4_sim(counts),
            &reference,
            &Cancel::never(),
        )
        .unwrap();
        assert_eq!(run.metrics.qp_failures, 0);
        assert!(run.metrics.max_input <= 0.4 + 1e-12);
        if moves {
            assert!(run.metrics.max_move <= 0.05 + 1e-12);
        }
        let m = &run.metrics;
        eprintln!(
            "issue request {f:?} counts {counts:?} move bounds {moves} output bounds {outputs}: {:.2} / {:.3} mm, max move {:.3}, violation {:.2} mm",
            m.max_tracking_error * 1e3,
            m.rms_tracking_error * 1e3,
            m.max_move,
            m.worst_bound_violation * 1e3
        );
        (m.max_tracking_error, m.rms_tracking_error, run)
    };
    let erd_cuts = |erd: (f64, f64), ei: (f64, f64)| {
        assert!(erd.0 <= 0.25 * ei.0, "max {} vs {}", erd.0, ei.0);
        assert!(erd.1 <= 0.10 * ei.1, "rms {} vs {}", erd.1, ei.1);
    };
    // 1. Without the two extra bounds (Table 2 alone) the same task and encoders give
    //    thesis-like numbers: ERD cuts standard MPC's max by >= 75 %, its RMS by >= 90 %.
    let (a, b, _) = go(Formulation::Ei, Some(2000.0), false, false);
    let (c, d, _) = go(Formulation::Erd, Some(2000.0), false, false);
    assert!(a > 0.010 && a < 0.020, "standard MPC max {a}");
    erd_cuts((c, d), (a, b));
    // 2. With the exact state the full request behaves: ERD within its band, cuts as above.
    let (a, b, _) = go(Formulation::Ei, None, true, true);
    let (c, d, erd) = go(Formulation::Erd, None, true, true);
    erd_cuts((c, d), (a, b));
    assert_eq!(erd.metrics.worst_bound_violation, 0.0);
    // 3. With 2000-count encoders each extra bound alone degrades both formulations to tens of
    //    millimetres, and both together to over 100 mm.
    for f in [Formulation::Ei, Formulation::Erd] {
        assert!(go(f, Some(2000.0), true, false).0 > 0.1);
        assert!(go(f, Some(2000.0), false, true).0 > 0.05);
        let (worst, _, _) = go(f, Some(2000.0), true, true);
        assert!(worst > 0.1);
        // 4. Finer encoders shrink the effect (8x finer: at most a quarter of the error).
        let (finer, _, _) = go(f, Some(16000.0), true, true);
        assert!(finer < 0.25 * worst, "{finer} vs {worst}");
    }
    // 5. The mechanism of the output bounds: one encoder count of link 1 (2π/2000 rad in Δθ1)
    //    and the 15 Hz filter's answer to it in Δθ1' (1 − α times the count over T_s) are read
    //    by the embedded-integrator model as a speed and an acceleration, and move the free
    //    prediction `F x` of the tip over the 140-step horizon far outside the ±12 mm band.
    let s = table2(Formulation::Erd, PSA);
    let prep = prepare(
        &TwoLinkArm::default(),
        &s,
        &reference,
        3500,
        &Cancel::never(),
    )
    .unwrap();
    let count = 2.0 * std::f64::consts::PI / 2000.0;
    let alpha = (-2.0 * std::f64::consts::PI * 15.0 * 1e-3).exp();
    let x = DVector::from_row_slice(&[count, 0.0, (1.0 - alpha) * count / 1e-3, 0.0, 0.0]);
    let excursion = (&prep.condensed.f * &x).amax();
    eprintln!("one count moves the predicted tip by up to {excursion:.3} m");
    assert!(excursion > 20.0 * 0.012, "{excursion}");
    // The mechanism of the move bounds: the unconstrained answer to one count is a move far
    // beyond ±0.05 N m (the first, large move is clipped, the small opposite ones after it are
    // not, so the command keeps part of every count's response).
    let first_move = (prep.condensed.state_gain.row(0) * &x)[0].abs();
    eprintln!("unconstrained move for one count: {first_move:.3} N m");
    assert!(first_move > 2.0 * 0.05, "{first_move}");
}
