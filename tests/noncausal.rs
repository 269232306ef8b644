//! Noncausal stable inversion (issue 16): the spring chain with right-half-plane zeros, an
//! independent FFT-based inversion, finite preview, minimum-phase plants (noncausal equals the
//! exact causal inversion), property tests on random plants, and the causal start at the internal
//! dynamics' own equilibrium.

use nalgebra::{Complex, DMatrix, DVector};
use proptest::prelude::*;

use tiptrack::cancel::Cancel;
use tiptrack::inversion::noncausal::{self, Noncausal, NoncausalError, NoncausalSettings};
use tiptrack::inversion::verify::{simulate, SimOptions, Verification};
use tiptrack::inversion::{self, Settings};
use tiptrack::model::{FlexibleArm, LinearPlant, Plant};
use tiptrack::motion::{Law, Moves, Reference, Segment};

/// The 3-mass chain of issue 16: masses 1, 1, 0.44 kg; springs 3 (wall to mass 1), 13.6 (masses
/// 1-2) and 6 N/m (masses 2-3); Rayleigh damping `0.02 M + 0.005 K`; force on mass 1; output
/// `0.64 x1 + 0.36 x3`. Its zeros in the right half-plane: a pair at `0.398 +/- 4.11i` (a chain with
/// positive springs and positive output weights has no real positive zero: the numerator's
/// coefficients are all positive).
fn chain(damped: bool) -> LinearPlant {
    chain_with(damped, [0.64, 0.0, 0.36])
}

fn chain_with(damped: bool, output: [f64; 3]) -> LinearPlant {
    let m = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 1.0, 0.44]));
    let (k0, k1, k2) = (3.0, 13.6, 6.0);
    let k = DMatrix::from_row_slice(3, 3, &[k0 + k1, -k1, 0.0, -k1, k1 + k2, -k2, 0.0, -k2, k2]);
    let c = if damped {
        &m * 0.02 + &k * 0.005
    } else {
        DMatrix::zeros(3, 3)
    };
    let b = DMatrix::from_column_slice(3, 1, &[1.0, 0.0, 0.0]);
    let h = DMatrix::from_row_slice(1, 3, &output);
    LinearPlant::new(m, c, k, b, h).unwrap()
}

/// The 20 mm move of issue 16: 4 s poly7, then 6 s at rest.
fn move_20mm() -> Moves {
    Moves::new(
        vec![0.0],
        &[
            Segment::Move {
                to: vec![0.02],
                duration: 4.0,
                law: Law::Poly7,
            },
            Segment::Dwell(6.0),
        ],
    )
    .unwrap()
}

/// Out and back (20 mm, 4 s each way, 3 s rests): periodic once padded, for the FFT check.
fn out_and_back() -> Moves {
    Moves::out_and_back(0.02, 4.0, 3.0, Law::Poly7).unwrap()
}

fn verify(plant: &dyn Plant, reference: &dyn Reference, nc: &Noncausal) -> Verification {
    let shifted = nc.reference(reference);
    simulate(
        plant,
        &shifted,
        &nc.feedforward,
        &SimOptions::default(),
        &Cancel::never(),
    )
    .unwrap()
}

fn noncausal_of(plant: &dyn Plant, reference: &dyn Reference, s: &NoncausalSettings) -> Noncausal {
    noncausal::solve(plant, reference, s, &Cancel::never()).unwrap()
}

fn causal_error(plant: &dyn Plant, reference: &dyn Reference, step: f64) -> (f64, f64) {
    let ff = inversion::solve(
        plant,
        reference,
        &Settings::new(step, step),
        &Cancel::never(),
    )
    .unwrap();
    let v = simulate(
        plant,
        reference,
        &ff,
        &SimOptions::default(),
        &Cancel::never(),
    )
    .unwrap();
    (v.max_tracking_error[0], ff.alpha.alpha)
}

#[test]
fn chain_zeros_are_in_the_right_half_plane() {
    let nc = noncausal_of(
        &chain(true),
        &move_20mm(),
        &NoncausalSettings::new(1e-3, 1e-2),
    );
    assert_eq!(nc.zeros.len(), 4);
    assert_eq!(nc.unstable_zeros, 2, "{:?}", nc.zeros);
    let z = nc.zeros[0];
    assert!(
        (z.re - 0.398).abs() < 1e-3 && (z.im.abs() - 4.110).abs() < 1e-3,
        "{z}"
    );
    // The zeros are those of the transfer function: det [M s^2 + C s + K, -B; H, 0] = 0.
    let p = chain(true);
    for z in &nc.zeros {
        let d = rosenbrock_det(&p, *z);
        let scale = rosenbrock_det(&p, Complex::new(z.norm(), 0.0))
            .norm()
            .max(1e-12);
        assert!(d.norm() < 1e-8 * scale, "zero {z}: det {d}");
    }
}

/// `det [M s^2 + C s + K, -B; H, 0]` for one input and output (3 x 3 plant).
fn rosenbrock_det(p: &LinearPlant, s: Complex<f64>) -> Complex<f64> {
    let n = p.mass().nrows();
    let mut a = DMatrix::<Complex<f64>>::zeros(n + 1, n + 1);
    for i in 0..n {
        for j in 0..n {
            a[(i, j)] = s * s * p.mass()[(i, j)]
                + s * p.damping()[(i, j)]
                + Complex::new(p.stiffness()[(i, j)], 0.0);
        }
        a[(i, n)] = Complex::from(-p.input()[(i, 0)]);
        a[(n, i)] = Complex::from(p.output_matrix()[(0, i)]);
    }
    a.determinant()
}

#[test]
fn chain_noncausal_tracks_the_true_output_with_pre_actuation() {
    let plant = chain(true);
    let reference = move_20mm();
    let step = 1e-3;
    let nc = noncausal_of(&plant, &reference, &NoncausalSettings::new(step, 1e-2));
    let v = verify(&plant, &reference, &nc);
    let err = v.max_tracking_error[0];
    let (causal, alpha) = causal_error(&plant, &reference, step);
    eprintln!(
        "chain: noncausal max error {:.3e} m ({:.4} %), pre {:.2} s, post {:.2} s, tails {:?}; causal alpha {alpha:.3}: {:.3e} m ({:.1} %)",
        err,
        100.0 * err / 0.02,
        nc.pre_actuation,
        nc.post_actuation,
        nc.tails,
        causal,
        100.0 * causal / 0.02
    );
    assert!(err < 1e-3 * 0.02, "max error {err:e} above 0.1 % of 20 mm");
    assert!(
        causal > 10.0 * err,
        "causal {causal:e} vs noncausal {err:e}"
    );
    // Pre-actuation: the unstable zeros (re 0.398) decay by 1e-5 in about 29 s.
    assert!(
        nc.pre_actuation > 10.0 && nc.pre_actuation < 60.0,
        "{}",
        nc.pre_actuation
    );
    assert!(nc.post_actuation > 0.0);
    assert!(nc.tails.0 <= 1e-5 && nc.tails.1 <= 1e-5, "{:?}", nc.tails);
    // The input starts at the holding force (0 at y = 0) and ends at the holding force of 20 mm,
    // moves before the reference does, and is bounded.
    let u = &nc.feedforward.forces[0];
    let umax = u.iter().fold(0.0f64, |s, x| s.max(x.abs()));
    assert!(umax.is_finite() && umax < 1.0, "max |u| {umax}");
    assert!(u[0].abs() < 1e-4 * umax, "first force {}", u[0]);
    let hold = final_holding_force(&plant, 0.02);
    let last = *u.last().unwrap();
    assert!(
        (last - hold).abs() < 1e-4 * umax,
        "last {last} vs hold {hold}"
    );
    let before = (nc.pre_actuation / nc.feedforward.output_step).round() as usize;
    let early = u[..before].iter().fold(0.0f64, |s, x| s.max(x.abs()));
    assert!(early > 0.05 * umax, "pre-actuation {early} of {umax}");
    // The plant is back at rest after the post-actuation: the output holds 20 mm.
    assert!(v.residual[0] < 1e-3 * 0.02, "residual {:?}", v.residual);
    let y_last = *v.outputs[0].last().unwrap();
    assert!((y_last - 0.02).abs() < 1e-6, "{y_last}");
}

/// The force holding the chain's output at `y`: `K z = B u`, `H z = y`.
fn final_holding_force(p: &LinearPlant, y: f64) -> f64 {
    let n = p.mass().nrows();
    let mut a = DMatrix::zeros(n + 1, n + 1);
    a.view_mut((0, 0), (n, n)).copy_from(p.stiffness());
    a.view_mut((0, n), (n, 1)).copy_from(&(-p.input()));
    a.view_mut((n, 0), (1, n)).copy_from(p.output_matrix());
    let mut rhs = DVector::zeros(n + 1);
    rhs[n] = y;
    a.lu().solve(&rhs).unwrap()[n]
}

#[test]
fn chain_with_five_seconds_of_preview_beats_the_causal_method() {
    let plant = chain(true);
    let reference = move_20mm();
    let step = 1e-3;
    let mut s = NoncausalSettings::new(step, 1e-2);
    s.preview = Some(5.0);
    let nc = noncausal_of(&plant, &reference, &s);
    assert!(nc.preview_binds);
    assert!(
        (nc.pre_actuation - 5.0).abs() < 1e-9,
        "{}",
        nc.pre_actuation
    );
    assert!(nc.required_pre_actuation > 5.0);
    let v = verify(&plant, &reference, &nc);
    let err = v.max_tracking_error[0];
    let predicted = nc.predicted_preview_error.clone().unwrap()[0];
    let (causal, _) = causal_error(&plant, &reference, step);
    eprintln!(
        "chain, 5 s preview: max error {err:.3e} m (predicted {predicted:.3e}), causal {causal:.3e}"
    );
    assert!(err < causal, "preview {err:e} vs causal {causal:e}");
    // The prediction is the linear model's: it matches the simulation to the integration error.
    assert!(
        (err - predicted).abs() <= 0.02 * err + 1e-7,
        "{err:e} vs predicted {predicted:e}"
    );
    // Longer previews: smaller errors.
    let mut errors = Vec::new();
    for preview in [2.0, 5.0, 10.0] {
        s.preview = Some(preview);
        let nc = noncausal_of(&plant, &reference, &s);
        errors.push(verify(&plant, &reference, &nc).max_tracking_error[0]);
    }
    assert!(errors[0] > errors[1] && errors[1] > errors[2], "{errors:?}");
}

/// Radix-2 FFT in place (`inverse`: the unnormalised inverse transform).
fn fft(a: &mut [Complex<f64>], inverse: bool) {
    let n = a.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            a.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let ang = std::f64::consts::TAU / len as f64 * if inverse { 1.0 } else { -1.0 };
        let wl = Complex::new(ang.cos(), ang.sin());
        for i in (0..n).step_by(len) {
            let mut w = Complex::new(1.0, 0.0);
            for k in 0..len / 2 {
                let u = a[i + k];
                let v = a[i + k + len / 2] * w;
                a[i + k] = u + v;
                a[i + k + len / 2] = u - v;
                w *= wl;
            }
        }
        len <<= 1;
    }
}

/// The independent check: `u = F^{-1}[Y(w) / G(iw)]` on a long, zero-padded periodic grid, with
/// `G(s) = H (M s^2 + C s + K)^{-1} B` evaluated directly; compared with the noncausal input.
#[test]
fn chain_noncausal_input_matches_an_fft_inversion() {
    let plant = chain(true);
    let reference = out_and_back();
    let dt = 0.01;
    let nc = noncausal_of(&plant, &reference, &NoncausalSettings::new(1e-3, dt));
    // Grid: 20 s of padding... the reference starts at index `pad`.
    let n = 1 << 14; // 163.84 s
    let pad = (60.0 / dt) as usize;
    let mut y = vec![Complex::new(0.0, 0.0); n];
    let mut kin = [tiptrack::motion::Kinematics::default()];
    for (i, v) in y.iter_mut().enumerate() {
        let t = i as f64 * dt - pad as f64 * dt;
        reference.eval(t.clamp(0.0, reference.end_time()), &mut kin);
        *v = Complex::new(kin[0].p, 0.0);
    }
    fft(&mut y, false);
    let g = |s: Complex<f64>| {
        let k = plant.mass().nrows();
        let mut a = DMatrix::<Complex<f64>>::zeros(k, k);
        for i in 0..k {
            for j in 0..k {
                a[(i, j)] = s * s * plant.mass()[(i, j)]
                    + s * plant.damping()[(i, j)]
                    + Complex::new(plant.stiffness()[(i, j)], 0.0);
            }
        }
        let b = DVector::from_iterator(k, plant.input().iter().map(|v| Complex::from(*v)));
        let x = a.lu().solve(&b).unwrap();
        (0..k)
            .map(|i| x[i] * plant.output_matrix()[(0, i)])
            .sum::<Complex<f64>>()
    };
    for (i, v) in y.iter_mut().enumerate() {
        let f = if i <= n / 2 {
            i as f64
        } else {
            i as f64 - n as f64
        };
        let w = std::f64::consts::TAU * f / (n as f64 * dt);
        *v /= g(Complex::new(0.0, w));
    }
    fft(&mut y, true);
    let u_fft: Vec<f64> = y.iter().map(|c| c.re / n as f64).collect();
    // Compare on the noncausal grid (its t = 0 is -pre_actuation).
    let u_nc = &nc.feedforward.forces[0];
    let umax = u_nc.iter().fold(0.0f64, |s, x| s.max(x.abs()));
    let mut worst = 0.0f64;
    for (i, u) in u_nc.iter().enumerate() {
        let t = nc.feedforward.t[i] - nc.pre_actuation;
        let idx = ((t / dt).round() as i64 + pad as i64) as usize;
        worst = worst.max((u - u_fft[idx]).abs());
    }
    eprintln!(
        "FFT check: largest difference {worst:.3e} of max |u| {umax:.3e} over {} samples",
        u_nc.len()
    );
    assert!(worst < 1e-4 * umax, "{worst:e} vs {umax:e}");
}

#[test]
fn minimum_phase_noncausal_equals_the_exact_causal_inversion() {
    // Output 0.9 x1 + 0.1 x2: zeros in the left half-plane.
    let plant = chain_with(true, [0.9, 0.1, 0.0]);
    let reference = move_20mm();
    let step = 1e-3;
    let nc = noncausal_of(&plant, &reference, &NoncausalSettings::new(step, 1e-2));
    assert_eq!(nc.unstable_zeros, 0, "{:?}", nc.zeros);
    assert_eq!(nc.pre_actuation, 0.0);
    let mut settings = Settings::new(step, 1e-2);
    settings.alpha = Some(1.0);
    let causal = inversion::solve(&plant, &reference, &settings, &Cancel::never()).unwrap();
    let n = causal.t.len();
    assert!(nc.feedforward.t.len() >= n);
    let scale = causal.forces[0].iter().fold(0.0f64, |s, x| s.max(x.abs()));
    for i in 0..n {
        let d = (nc.feedforward.forces[0][i] - causal.forces[0][i]).abs();
        assert!(d <= 1e-9 * scale, "sample {i}: {d:e}");
    }
    assert!(
        (&nc.feedforward.initial_state - &causal.initial_state).amax() < 1e-12,
        "initial states"
    );
}

#[test]
fn undamped_chain_is_not_hyperbolic() {
    let err = noncausal::solve(
        &chain_with(false, [0.9, 0.1, 0.0]),
        &move_20mm(),
        &NoncausalSettings::new(1e-3, 1e-2),
        &Cancel::never(),
    )
    .unwrap_err();
    match &err {
        NoncausalError::NotHyperbolic { zeros } => {
            assert!(!zeros.is_empty());
            assert!(zeros.iter().all(|z| z.re.abs() < 1e-6 && z.im.abs() > 0.1));
        }
        e => panic!("{e}"),
    }
    assert!(err.to_string().contains("imaginary axis"));
}

/// The flexible arm and the 30 degree out-and-back of `examples/feedforward-arm-30deg.json`
/// (0.1625 m of tip displacement, 1.2 s poly5 each way, 1 s rests).
fn arm_30deg() -> (FlexibleArm, Moves) {
    let arm = FlexibleArm {
        motor_damping: 0.0063,
        joint_damping: 0.0003,
        ..FlexibleArm::default()
    };
    (
        arm,
        Moves::out_and_back(0.1625, 1.2, 1.0, Law::Poly5).unwrap(),
    )
}

#[test]
fn nonlinear_arm_iterates_to_exact_tracking_where_the_causal_method_needs_alpha_below_one() {
    let (arm, reference) = arm_30deg();
    let s = NoncausalSettings::new(1e-3, 1e-2);
    let nc = noncausal_of(&arm, &reference, &s);
    let it = nc.iteration.as_ref().expect("a nonlinear plant iterates");
    // The residual (the change of the internal state between two iterates, relative to its
    // range) falls below the tolerance, and it decreases from one iteration to the next after
    // the linear solution (the first entry is that solution's change from zero).
    assert!(it.residuals.len() >= 3, "{:?}", it.residuals);
    assert!(*it.residuals.last().unwrap() <= s.iteration_tolerance);
    for w in it.residuals[1..].windows(2) {
        assert!(w[1] < w[0], "residuals {:?}", it.residuals);
    }
    assert!(nc.unstable_zeros >= 1 && nc.pre_actuation > 0.0);
    let v = verify(&arm, &reference, &nc);
    let (causal, alpha) = causal_error(&arm, &reference, 1e-3);
    assert!(alpha < 1.0);
    let noncausal = v.max_tracking_error[0];
    // Thesis Fig. 31: the causal method's tip error is a fraction of a millimetre; the noncausal
    // inversion of the true output tracks to the tail tolerance and RK4's error, over 10 times
    // better.
    assert!(
        noncausal < causal / 10.0,
        "noncausal {noncausal:e} m, causal {causal:e} m"
    );
    eprintln!(
        "arm 30 deg: noncausal {noncausal:e} m ({} iterations), causal {causal:e} m at alpha {alpha}",
        it.iterations
    );
    // The input is continuous from the holding torque at rest: the plant rests at the first
    // sample, and the first torque holds it.
    let u0 = nc.feedforward.forces[0][0];
    let u1 = nc.feedforward.forces[0][1];
    assert!(
        (u1 - u0).abs() < 1e-3 * amax_of(&nc.feedforward.forces[0]),
        "{u0} {u1}"
    );
}

fn amax_of(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |s, x| s.max(x.abs()))
}

#[test]
fn nonlinear_iteration_says_why_it_stops() {
    let (arm, reference) = arm_30deg();
    // The iteration budget: one iteration is the linear solution, short of the tolerance.
    let mut s = NoncausalSettings::new(1e-3, 1e-2);
    s.max_iterations = 2;
    match noncausal::solve(&arm, &reference, &s, &Cancel::never()) {
        Err(NoncausalError::IterationBudget {
            iterations,
            residual,
            tolerance,
        }) => {
            assert_eq!(iterations, 2);
            assert!(residual > tolerance);
        }
        other => panic!("{other:?}"),
    }
    // A preview is the linear plants' truncation.
    let mut s = NoncausalSettings::new(1e-3, 1e-2);
    s.preview = Some(0.5);
    assert!(matches!(
        noncausal::solve(&arm, &reference, &s, &Cancel::never()),
        Err(NoncausalError::PreviewNonlinear)
    ));
    // A swing the linearisation cannot follow: the residual grows.
    let fast = Moves::out_and_back(0.3, 0.25, 0.5, Law::Poly5).unwrap();
    let r = noncausal::solve(
        &arm,
        &fast,
        &NoncausalSettings::new(1e-3, 1e-2),
        &Cancel::never(),
    );
    assert!(
        matches!(
            r,
            Err(NoncausalError::IterationDiverged { .. })
                | Err(NoncausalError::NotHyperbolicAlongPath { .. })
        ),
        "{r:?}"
    );
}

#[test]
fn slow_zeros_need_a_preview() {
    let mut s = NoncausalSettings::new(1e-3, 1e-2);
    s.max_span = 15.0;
    assert!(matches!(
        noncausal::solve(&chain(true), &move_20mm(), &s, &Cancel::never()),
        Err(NoncausalError::SpanTooLong { which: "pre", .. })
    ));
    s.preview = Some(4.0);
    s.max_span = 40.0;
    assert!(noncausal::solve(&chain(true), &move_20mm(), &s, &Cancel::never()).is_ok());
}

/// A random stable plant (`M`, `K` positive definite, Rayleigh damping) with one or two inputs and
/// random output weights.
fn random_plant(seed: u64, n: usize, m: usize) -> LinearPlant {
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let spd = |next: &mut dyn FnMut() -> f64, shift: f64| {
        let a = DMatrix::from_fn(n, n, |_, _| next());
        &a * a.transpose() + DMatrix::identity(n, n) * shift
    };
    let mass = spd(&mut next, 0.5);
    let stiffness = spd(&mut next, 1.0) * 4.0;
    let damping = &mass * 0.05 + &stiffness * 0.02;
    let input = DMatrix::from_fn(n, m, |_, _| next());
    let output = DMatrix::from_fn(m, n, |_, _| next());
    LinearPlant::new(mass, damping, stiffness, input, output).unwrap()
}

fn random_moves(m: usize) -> Moves {
    let to: Vec<f64> = (0..m).map(|i| 0.1 * (1.0 + i as f64)).collect();
    Moves::new(
        vec![0.0; m],
        &[
            Segment::Move {
                to,
                duration: 2.0,
                law: Law::Poly7,
            },
            Segment::Dwell(2.0),
        ],
    )
    .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Random plants with right-half-plane zeros: the simulated output equals the reference to
    /// within a bound set by the tail tolerance: below 1e-3 of the motion at 1e-6, and ten times
    /// smaller at 1e-8 down to the integration's floor (1e-6 of the motion at 1 ms). At 1e-6 the
    /// error is the tails' (for one plant it did not change when the step was halved).
    #[test]
    fn random_nonminimum_phase_plants_track_to_the_tail_tolerance(seed in 0u64..10_000, n in 3usize..6, m in 1usize..3) {
        let plant = random_plant(seed, n, m);
        let reference = random_moves(m);
        let mut errors = Vec::new();
        for tol in [1e-6, 1e-8] {
            let mut s = NoncausalSettings::new(1e-3, 1e-2);
            s.tail_tolerance = tol;
            let nc = match noncausal::solve(&plant, &reference, &s, &Cancel::never()) {
                Ok(nc) => nc,
                Err(NoncausalError::Inversion(_) | NoncausalError::SpanTooLong { .. } | NoncausalError::StepTooLarge { .. } | NoncausalError::SingularZeroDynamics { .. }) => return Ok(()),
                Err(e) => return Err(TestCaseError::fail(e.to_string())),
            };
            prop_assume!(nc.unstable_zeros > 0);
            let v = verify(&plant, &reference, &nc);
            let relative = v
                .max_tracking_error
                .iter()
                .enumerate()
                .map(|(j, e)| e / (0.1 * (1.0 + j as f64)))
                .fold(0.0f64, f64::max);
            errors.push(relative);
        }
        prop_assert!(errors[0] <= 1e-3, "relative error {:e} at 1e-6", errors[0]);
        prop_assert!(errors[1] <= 0.1 * errors[0] + 1e-6, "relative errors {errors:?}");
    }

    /// Minimum-phase random plants: noncausal and causal (alpha = 1) give the same input.
    #[test]
    fn random_minimum_phase_plants_agree_with_the_causal_inversion(seed in 0u64..10_000, n in 3usize..6) {
        let plant = random_plant(seed, n, 1);
        let reference = random_moves(1);
        let s = NoncausalSettings::new(1e-3, 1e-2);
        let Ok(nc) = noncausal::solve(&plant, &reference, &s, &Cancel::never()) else {
            return Ok(());
        };
        prop_assume!(nc.unstable_zeros == 0);
        let mut settings = Settings::new(1e-3, 1e-2);
        settings.alpha = Some(1.0);
        let Ok(causal) = inversion::solve(&plant, &reference, &settings, &Cancel::never()) else {
            return Ok(());
        };
        let scale = causal.forces[0].iter().fold(0.0f64, |s, x| s.max(x.abs()));
        for (a, b) in causal.forces[0].iter().zip(&nc.feedforward.forces[0]) {
            prop_assert!((a - b).abs() <= 1e-8 * scale, "{a} vs {b}");
        }
    }
}

/// The flexible arm from -15 to +15 degrees of tip position (1.2 s, then 1 s at rest).
fn swing(arm: &FlexibleArm, law: Law) -> Moves {
    let reach = (arm.link1_length + arm.link2_length) * 15f64.to_radians().sin();
    Moves::new(
        vec![-reach],
        &[
            Segment::Move {
                to: vec![reach],
                duration: 1.2,
                law,
            },
            Segment::Dwell(1.0),
        ],
    )
    .unwrap()
}

/// The causal start (issue 16's defect): the flexible arm between -15 and +15 degrees. The torque
/// starts at the holding torque of -15 degrees (within the output redefinition's `1 - alpha`) and
/// is continuous: no kick and, for a reference whose jerk starts at zero (poly7), no ringing.
#[test]
fn causal_force_is_continuous_from_the_holding_force() {
    let arm = FlexibleArm::default();
    let settings = Settings::new(1e-3, 1e-3);
    for law in [Law::Poly5, Law::Poly7] {
        let reference = swing(&arm, law);
        let ff = inversion::solve(&arm, &reference, &settings, &Cancel::never()).unwrap();
        // Holding torque: at the plant's equilibrium b_U = 0 and u = b_A / B_A.
        let z0 = &ff.initial_state;
        let mut bias = DVector::zeros(2);
        arm.bias(z0, &DVector::zeros(2), &mut bias);
        let mut b = DMatrix::zeros(2, 1);
        arm.input_matrix(z0, &mut b);
        let hold = bias[0] / b[(0, 0)];
        assert!(bias[1].abs() < 1e-9, "not an equilibrium: {bias}");
        let u = &ff.forces[0];
        let v = simulate(
            &arm,
            &reference,
            &ff,
            &SimOptions::default(),
            &Cancel::never(),
        )
        .unwrap();
        let jumps = u
            .windows(2)
            .take(20)
            .fold(0.0f64, |s, w| s.max((w[1] - w[0]).abs()));
        eprintln!(
            "arm -15..15 deg ({law:?}): alpha {:.4}, hold {hold:.5} N m, first torques {:.5} {:.5} {:.5}, largest step change in 20 ms {jumps:.2e}, max tip error {:.4e} m",
            ff.alpha.alpha, u[0], u[1], u[2], v.max_tracking_error[0]
        );
        assert!(hold < -0.05, "holding torque {hold}");
        assert!(
            (u[0] - hold).abs() <= 2.0 * (1.0 - ff.alpha.alpha) * hold.abs(),
            "first torque {} vs holding {hold}",
            u[0]
        );
        assert!(
            v.max_tracking_error[0] < 0.12e-3,
            "{:?}",
            v.max_tracking_error
        );
        // Before the fix the first torque was +0.035 N m and the first 20 ms changed it by up to
        // 0.033 N m per step.
        if law == Law::Poly7 {
            assert!(
                (u[1] - u[0]).abs() < 1e-3 * hold.abs() && jumps < 1e-2 * hold.abs(),
                "largest change in the first 20 ms: {jumps}"
            );
        }
    }
}

/// A random plant whose split once failed (a real unstable zero at 1.12 beside lightly damped
/// pairs): it tracks.
#[test]
fn random_plant_3705_tracks() {
    let plant = random_plant(3705, 5, 1);
    let reference = random_moves(1);
    let mut s = NoncausalSettings::new(1e-3, 1e-2);
    s.tail_tolerance = 1e-6;
    let nc = noncausal_of(&plant, &reference, &s);
    let v = verify(&plant, &reference, &nc);
    assert!(
        v.max_tracking_error[0] <= 1e-5,
        "{:?}",
        v.max_tracking_error
    );
}

/// The vibratory feeder of Section 6.3 (its wave of 6 cycles): its zero dynamics at alpha = 1 is
/// regular (`M_ID` of full rank), but three of its zeros sit at the origin, one per actuator: each
/// actuator is a force pair between the beam and its reaction mass, which hangs on the beam only
/// through the actuator's spring, so a constant force is carried back by that spring and moves no
/// output at rest. The refusal names them. Independently of the solver: the static gain
/// `H K^-1 B` from the forces to the outputs vanishes (a zero at the origin for each of its three
/// singular values that do).
#[test]
fn feeder_has_three_zeros_at_the_origin() {
    let plant = tiptrack::model::VibratoryFeeder::default()
        .assemble()
        .unwrap();
    let k_inv = plant.stiffness().clone().try_inverse().unwrap();
    let dc = plant.output_matrix() * &k_inv * plant.input();
    let scale = plant.output_matrix().norm() * k_inv.norm() * plant.input().norm();
    let gains = dc.svd(false, false).singular_values;
    assert!(
        gains.iter().all(|g| *g <= 1e-12 * scale),
        "{gains} of {scale:e}"
    );

    let wave = tiptrack::model::VibratoryFeeder::thesis_wave(6).unwrap();
    let err = noncausal::solve(
        &plant,
        &wave,
        &NoncausalSettings::new(1e-5, 1e-4),
        &Cancel::never(),
    )
    .unwrap_err();
    match &err {
        NoncausalError::NotHyperbolic { zeros } => {
            assert_eq!(zeros.len(), 3, "{err}");
            assert!(zeros.iter().all(|z| z.norm() < 1e-8), "{err}");
        }
        e => panic!("{e}"),
    }
}

/// The crane's load position (Eq. 127): `M_ID = m h^2 (1 - alpha)` per axis (Eq. 130) vanishes at
/// alpha = 1, so the zero dynamics of the load position has fewer than four states (with the swing
/// damping `c_theta` it is of first order, `c_theta theta' + m g h theta = ...`; undamped it has
/// none: a flat output). The structural check refuses it before any eigenvalue, for cranes whose
/// `M_UU - M_UA G` cancels exactly and for those where it leaves round-off, and names the rank;
/// the scale it measures against is Eq. 130's `m h^2`.
#[test]
fn crane_zero_dynamics_is_rank_deficient_at_alpha_one() {
    use tiptrack::model::{Crane, CranePlant, Platform};
    let reference = Moves::new(
        vec![0.0, 0.0],
        &[
            Segment::Move {
                to: vec![0.1, 0.05],
                duration: 4.0,
                law: Law::Poly7,
            },
            Segment::Dwell(2.0),
        ],
    )
    .unwrap();
    for (h, mass) in [
        (1.0, 0.7),
        (0.9624, 0.2011),
        (0.37, 3.3),
        (2.9, 1.7),
        (0.1, 13.0),
    ] {
        let crane = Crane {
            cable_length: h,
            load_mass: mass,
            ..Crane::table8()
        };
        let plant = CranePlant::new(
            crane,
            Platform {
                mass: [30.0, 30.0],
                damping: [0.5, 0.5],
            },
        )
        .unwrap();
        let (smallest, scale) = m_id_rank_refusal(&plant, &reference, 0, 2);
        let expected = mass * h * h;
        assert!(
            (scale - expected).abs() <= 1e-12 * expected,
            "h {h}: {scale}"
        );
        assert!(smallest <= 1e-12 * expected, "h {h}: {smallest}");
    }
}

/// A plant whose `M_ID` at alpha = 1 loses one rank of two: masses coupled by `M_12 = 49`
/// (`M_11 = 2500`), force on the first, output `49 z_1 + z_2`. With
/// `G = Gamma_A^-1 Gamma_U = [1/49, 0]`, `M_ID = M_UU - M_UA G = diag(1 - 49 / 49, 0.44)`: rank 1,
/// though in floating point `1 - 49 (1/49)` leaves 1.1e-16 that an LU factorisation accepts as a
/// pivot.
#[test]
fn a_partly_fixed_output_names_the_rank_of_m_id() {
    let m = DMatrix::from_row_slice(3, 3, &[2500.0, 49.0, 0.0, 49.0, 1.0, 0.0, 0.0, 0.0, 0.44]);
    let c = chain(true);
    let plant = LinearPlant::new(
        m,
        c.damping().clone(),
        c.stiffness().clone(),
        c.input().clone(),
        DMatrix::from_row_slice(1, 3, &[49.0, 1.0, 0.0]),
    )
    .unwrap();
    let (smallest, scale) = m_id_rank_refusal(&plant, &move_20mm(), 1, 2);
    assert!(
        smallest <= 1e-12 && (scale - 1.0).abs() < 1e-12,
        "{smallest} {scale}"
    );
}

/// The noncausal inversion of `plant` is refused as `SingularZeroDynamics` with `M_ID` of
/// `rank` of `dofs`, saying so; its smallest singular value and scale.
fn m_id_rank_refusal(
    plant: &dyn Plant,
    reference: &dyn Reference,
    rank: usize,
    dofs: usize,
) -> (f64, f64) {
    let err = noncausal::solve(
        plant,
        reference,
        &NoncausalSettings::new(1e-3, 1e-2),
        &Cancel::never(),
    )
    .unwrap_err();
    assert!(
        err.to_string().contains(&format!("rank {rank} of {dofs}")),
        "{err}"
    );
    match err {
        NoncausalError::SingularZeroDynamics {
            rank: r,
            dofs: d,
            smallest,
            scale,
        } => {
            assert_eq!((r, d), (rank, dofs));
            (smallest, scale)
        }
        e => panic!("{e}"),
    }
}
