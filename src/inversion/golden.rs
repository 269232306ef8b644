//! Golden tests against the thesis's test cases (Chapter 6) and property tests on random plants.
//! Every result is checked by the independent open-loop simulation of [`super::verify`].

use nalgebra::{DMatrix, DVector};

use super::verify::{simulate, SimOptions, Verification};
use super::{solve, Feedforward, InversionError, InversionMode, Settings};
use crate::cancel::Cancel;
use crate::model::{CranePlant, FlexibleArm, LinearPlant, Plant, VibratoryFeeder};
use crate::motion::{Kinematics, Law, Moves, PeriodicWave, Reference, Segment};

fn run(
    plant: &dyn Plant,
    reference: &dyn Reference,
    settings: &Settings,
) -> (Feedforward, Verification) {
    let ff = solve(plant, reference, settings, &Cancel::never()).unwrap();
    let v = simulate(
        plant,
        reference,
        &ff,
        &SimOptions::default(),
        &Cancel::never(),
    )
    .unwrap();
    (ff, v)
}

/// The feeder's wave (Section 6.3.1), [`VibratoryFeeder::thesis_wave`].
pub(crate) fn feeder_wave(cycles: usize) -> PeriodicWave {
    VibratoryFeeder::thesis_wave(cycles).unwrap()
}

#[test]
fn feeder_section_6_3_alpha_0_99_tracks_within_about_one_percent() {
    let plant = VibratoryFeeder::default().assemble().unwrap();
    let wave = feeder_wave(6);
    let mut settings = Settings::new(1e-5, 1e-4);
    settings.alpha = Some(0.99);
    let (ff, v) = run(&plant, &wave, &settings);
    // Q^T B = [B_A; 0] (Eq. 102) and the actuated coordinates are relative translations (Eq. 121).
    let b = plant.input();
    let r = ff.q.transpose() * b;
    assert!(r.view((3, 0), (10, 3)).amax() < 1e-12);
    // alpha = 1 is the stability boundary (Figure 42).
    assert!(
        ff.alpha
            .stability_limit
            .is_some_and(|l| (l - 1.0).abs() < 1e-3),
        "{:?}",
        ff.alpha
    );
    let amplitude = 5e-3;
    let max = v.max_tracking_error.iter().cloned().fold(0.0, f64::max);
    let rms = v.rms_tracking_error.iter().sum::<f64>() / 3.0;
    eprintln!(
        "feeder: max {max:e} m ({:.2} %), mean rms {rms:e} m; thesis 5.2e-5 m (1.0 %), 2.1e-5 m",
        100.0 * max / amplitude
    );
    // NOT THE THESIS'S NUMBER: the thesis reports 5.2e-2 mm = 1.0 % of the amplitude; this model
    // and wave give about 28 % (1.4 mm). The test below shows why (the reaction masses travel
    // about 130 mm); docs/validation/chapter6-feedforward.md, "The vibratory feeder". This bound
    // only guards against regressions.
    assert!(max < 0.35 * amplitude, "max error {max}");
    assert!(
        max > 1e-4 * amplitude,
        "a redefined output cannot track exactly: {max}"
    );
    // alpha = 1 leaves the internal dynamics unstable.
    settings.alpha = Some(1.0);
    assert!(matches!(
        solve(&plant, &wave, &settings, &Cancel::never()),
        Err(InversionError::Unstable { .. })
    ));
}

/// A circle of diameter 0.5 m from the origin, the angle driven by a poly5 law over 10 s, with
/// 4 s idle before and after (Section 6.4.3).
struct Circle {
    radius: f64,
    start: f64,
    duration: f64,
    hold: f64,
}

impl Reference for Circle {
    fn dim(&self) -> usize {
        2
    }
    fn motion_end(&self) -> f64 {
        self.start + self.duration
    }
    fn end_time(&self) -> f64 {
        self.start + self.duration + self.hold
    }
    fn eval(&self, t: f64, out: &mut [Kinematics]) {
        let (s, ds, dds) = Law::Poly5.eval(t - self.start, self.duration);
        let tau = std::f64::consts::TAU;
        let (phi, w, dw) = (tau * s, tau * ds, tau * dds);
        let r = self.radius;
        // Centre at (-r, 0): the path starts at the origin.
        out[0] = Kinematics {
            p: -r + r * phi.cos(),
            v: -r * phi.sin() * w,
            a: -r * (phi.cos() * w * w + phi.sin() * dw),
        };
        out[1] = Kinematics {
            p: r * phi.sin(),
            v: r * phi.cos() * w,
            a: r * (-phi.sin() * w * w + phi.cos() * dw),
        };
    }
}

#[test]
fn crane_section_6_4_circle() {
    let crane = CranePlant::default();
    let circle = Circle {
        radius: 0.25,
        start: 4.0,
        duration: 10.0,
        hold: 4.0,
    };
    // The thesis integrates at 10 us; at alpha = 0.99 the internal poles are at 31 rad/s, and
    // 0.1 ms gives the same errors to 1e-3 relative (checked when this test was written).
    let mut settings = Settings::new(1e-4, 1e-3);
    settings.alpha = Some(0.99);
    let (ff, v) = run(&crane, &circle, &settings);
    for p in &ff.poles {
        assert!(
            (p.re + 17.86).abs() < 0.01 && (p.im.abs() - 25.73).abs() < 0.01,
            "pole {p}"
        );
    }
    let max = v.max_tracking_error.iter().cloned().fold(0.0, f64::max);
    let contour = v.contour.unwrap();
    // The window search this crate used before the exact contour index, for the record.
    let windowed = |v: &Verification| {
        let refs = super::verify::tests::positions_at(&circle, &v.t);
        super::verify::tests::windowed(&v.outputs, &refs)
    };
    eprintln!(
        "crane exact: max tracking {max:e} m, max contour {:e} m (window search: {:e} m), rms contour {:e} m; thesis 1.1e-4, 1.2e-4, 4e-5",
        contour.max, windowed(&v), contour.rms
    );
    settings.mode = InversionMode::Benchmark;
    let (_, vb) = run(&crane, &circle, &settings);
    let max_b = vb.max_tracking_error.iter().cloned().fold(0.0, f64::max);
    let contour_b = vb.contour.unwrap();
    eprintln!(
        "crane benchmark: max tracking {max_b:e} m, max contour {:e} m (window search: {:e} m); thesis 3.5e-4, 3.5e-4",
        contour_b.max,
        windowed(&vb)
    );
    // Thesis: 0.11 mm tracking and 0.12 mm contour; the benchmark [3] 0.35 mm for both.
    assert!(max < 0.15e-3, "max tracking error {max}");
    assert!(contour.max < 0.15e-3, "max contour error {}", contour.max);
    assert!(
        max_b > 1.5 * max && contour_b.max > 1.5 * contour.max,
        "benchmark {max_b} vs exact {max}"
    );
    assert!(
        v.residual.iter().all(|r| *r < 0.05e-3),
        "residual {:?}",
        v.residual
    );
}

/// Pick-and-place of the arm's tip (Section 6.5.3): out to `(l1 + l2) sin(opening)` and back,
/// 1.2 s poly5 moves with rests of `rest` seconds after each.
fn pick_and_place(arm: &FlexibleArm, opening_deg: f64, rest: f64) -> Moves {
    let reach = (arm.link1_length + arm.link2_length) * opening_deg.to_radians().sin();
    Moves::out_and_back(reach, 1.2, rest, Law::Poly5).unwrap()
}

#[test]
fn flexible_arm_section_6_5_pick_and_place() {
    let arm = FlexibleArm::default();
    // Eq. 140: Gamma_lim = 2 l2 / (3 l1 + 2 l2); with Gamma_U~ = alpha Gamma_U, alpha's limit is
    // Gamma_lim / Gamma_U (Gamma_U = l2 / (l1 + l2) after normalising Eq. 134).
    let (l1, l2) = (arm.link1_length, arm.link2_length);
    let limit = (2.0 * l2 / (3.0 * l1 + 2.0 * l2)) / (l2 / (l1 + l2));
    for (opening, rest, thesis_max, thesis_rms) in
        [(30.0, 1.0, 1.3e-3, 0.45e-3), (50.0, 2.0, 2.5e-3, 0.8e-3)]
    {
        let reference = pick_and_place(&arm, opening, rest);
        let settings = Settings::new(1e-3, 1e-3);
        let (ff, v) = run(&arm, &reference, &settings);
        let found = ff.alpha.stability_limit.unwrap();
        assert!(
            (found - limit).abs() < 1e-3,
            "stability limit {found} vs Eq. 140's {limit}"
        );
        let expected = (0.99 * found).min(ff.alpha.integrator_limit.unwrap_or(1.0));
        assert!((ff.alpha.alpha - expected).abs() < 1e-6, "{:?}", ff.alpha);
        let mut bench = settings.clone();
        bench.mode = InversionMode::Benchmark;
        let (_, vb) = run(&arm, &reference, &bench);
        eprintln!(
            "arm {opening} deg: exact max {:e} rms {:e}; benchmark I max {:e} rms {:e}; thesis {thesis_max:e} / {thesis_rms:e}",
            v.max_tracking_error[0], v.rms_tracking_error[0], vb.max_tracking_error[0], vb.rms_tracking_error[0]
        );
        assert!(v.max_tracking_error[0] <= thesis_max && v.rms_tracking_error[0] <= thesis_rms);
        assert!(
            vb.max_tracking_error[0] > v.max_tracking_error[0]
                && vb.rms_tracking_error[0] > v.rms_tracking_error[0]
        );
    }
}

/// Section 6.5.4's Monte Carlo study of the arm: 2000 runs with Gaussian parameter errors and a
/// first-order actuator lag of 500-5000 Hz; published RMS errors, mean / max: 1.0 / 3.0 mm at
/// 30 degrees, 1.8 / 5.6 mm at 50 degrees.
///
/// With the thesis's stated `sigma = 5 %` the errors come out about 2.7 times larger (2000 runs,
/// seed 1: 2.72 / 10.5 mm and 4.46 / 17.8 mm; see [`super::robustness`] for why). They are
/// reproduced with `sigma = 5 % / 3` (the "5 %" read as a 3-sigma bound); 2000 runs, seed 1:
/// 0.92 / 4.0 mm and 1.53 / 6.8 mm. Here 200 runs: the mean within 25 % of the thesis's (its
/// sampling error over 200 runs is about 5 %; perturbing the encoder mass as well would add
/// about 50 %); the 200-run maximum, which can only be lower than a 2000-run one, between 0.6
/// and 1.4 times the thesis's maximum. With `sigma = 5 %` the mean must be 2 to 3.5 times the thesis's.
#[test]
fn flexible_arm_section_6_5_4_monte_carlo() {
    use super::robustness::{monte_carlo, StudySettings};
    let arm = FlexibleArm::default();
    for (opening, rest, thesis_mean, thesis_max) in
        [(30.0, 1.0, 1.0e-3, 3.0e-3), (50.0, 2.0, 1.8e-3, 5.6e-3)]
    {
        let reference = pick_and_place(&arm, opening, rest);
        let ff = solve(
            &arm,
            &reference,
            &Settings::new(1e-3, 1e-2),
            &Cancel::never(),
        )
        .unwrap();
        let study =
            |s: &StudySettings| monte_carlo(&arm, &reference, &ff, s, &Cancel::never()).unwrap();
        let s = study(&StudySettings {
            relative_std: 0.05 / 3.0,
            ..StudySettings::thesis(200, 1)
        });
        let stated = study(&StudySettings::thesis(200, 1));
        eprintln!(
            "arm {opening} deg, 200 runs, sigma 5%/3: mean {:.3} max {:.3} p50 {:.3} p90 {:.3} p99 {:.3} mm; sigma 5%: mean {:.3} max {:.3} mm; thesis {:.1} / {:.1} mm",
            s.mean_rms * 1e3, s.max_rms * 1e3, s.percentiles[0].1 * 1e3, s.percentiles[1].1 * 1e3,
            s.percentiles[3].1 * 1e3, stated.mean_rms * 1e3, stated.max_rms * 1e3,
            thesis_mean * 1e3, thesis_max * 1e3
        );
        assert!(s.perturbed_parameters.len() == 8 && s.refinement == 1);
        assert!(
            (s.mean_rms / thesis_mean - 1.0).abs() < 0.25,
            "{opening} deg: mean {} vs thesis {thesis_mean}",
            s.mean_rms
        );
        assert!(
            (0.6..1.4).contains(&(s.max_rms / thesis_max)),
            "{opening} deg: max {} vs thesis {thesis_max}",
            s.max_rms
        );
        assert!(
            (2.0..3.5).contains(&(stated.mean_rms / thesis_mean)),
            "{opening} deg, sigma 5 %: mean {} vs thesis {thesis_mean}",
            stated.mean_rms
        );
    }
}

/// A random chain of `n` masses with `m` dense inputs and outputs that mix actuated and unactuated
/// coordinates (non-collocated).
pub(super) fn random_plant(seed: u64, n: usize, m: usize) -> LinearPlant {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut mass = DMatrix::zeros(n, n);
    let mut stiffness = DMatrix::zeros(n, n);
    for i in 0..n {
        mass[(i, i)] = rng.random_range(0.5..2.0);
        let k: f64 = rng.random_range(50.0..200.0);
        stiffness[(i, i)] += k;
        if i + 1 < n {
            stiffness[(i + 1, i + 1)] += k;
            stiffness[(i, i + 1)] -= k;
            stiffness[(i + 1, i)] -= k;
        }
    }
    let damping = &mass * 0.2 + &stiffness * 2e-3;
    let input = DMatrix::from_fn(n, m, |_, _| rng.random_range(-1.0..1.0));
    let output = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
    LinearPlant::new(mass, damping, stiffness, input, output).unwrap()
}

/// Random plants whose internal dynamics stays stable up to the exact output (alpha = 1): the
/// verified error falls with 1 - alpha and vanishes (to RK4 accuracy) at alpha = 1.
#[test]
fn random_linear_plants_track_and_improve_as_alpha_approaches_its_limit() {
    let mut checked = 0;
    for seed in 0..24u64 {
        let n = 3 + (seed % 4) as usize;
        let m = 1 + (seed % 2) as usize;
        let plant = random_plant(seed, n, m);
        let to: Vec<f64> = (0..m).map(|i| 0.01 * (1.0 + i as f64)).collect();
        let reference = Moves::new(
            vec![0.0; m],
            &[
                Segment::Move {
                    to: to.clone(),
                    duration: 1.5,
                    law: Law::Poly7,
                },
                Segment::Dwell(1.0),
            ],
        )
        .unwrap();
        let auto = match solve(
            &plant,
            &reference,
            &Settings::new(1e-3, 1e-2),
            &Cancel::never(),
        ) {
            Ok(ff) => ff,
            Err(
                InversionError::GammaANotInvertible { .. } | InversionError::NoStableAlpha { .. },
            ) => continue,
            Err(e) => panic!("seed {seed}: {e}"),
        };
        if auto.alpha.stability_limit.is_some() || auto.alpha.integrator_limit.is_some() {
            continue;
        }
        let mut errors = Vec::new();
        for alpha in [0.5, 0.9, 0.99, 1.0] {
            let mut s = Settings::new(1e-3, 1e-2);
            s.alpha = Some(alpha);
            let ff = solve(&plant, &reference, &s, &Cancel::never()).unwrap();
            let v = simulate(
                &plant,
                &reference,
                &ff,
                &SimOptions::default(),
                &Cancel::never(),
            )
            .unwrap();
            errors.push(v.max_tracking_error.iter().cloned().fold(0.0, f64::max));
        }
        let amplitude = to.iter().cloned().fold(0.0, f64::max);
        eprintln!("seed {seed}: errors at alpha 0.5, 0.9, 0.99, 1: {errors:?}");
        // The redefinition error scales with 1 - alpha, and vanishes (to RK4 accuracy) at alpha = 1.
        assert!(
            errors[3] < 1e-5 * amplitude,
            "seed {seed}: exact output error {}",
            errors[3]
        );
        assert!(
            errors[1] < 0.5 * errors[0] && errors[2] < 0.15 * errors[1],
            "seed {seed}: {errors:?}"
        );
        checked += 1;
    }
    assert!(
        checked >= 3,
        "only {checked} random plants were stable up to alpha = 1"
    );
}

#[test]
fn nonlinear_newton_path_matches_closed_form() {
    // The same crane without its closed-form inverse output map: Newton must give the same forces.
    struct NoClosedForm(CranePlant);
    impl Plant for NoClosedForm {
        fn dofs(&self) -> usize {
            4
        }
        fn inputs(&self) -> usize {
            2
        }
        fn mass(&self, z: &DVector<f64>, out: &mut DMatrix<f64>) {
            self.0.mass(z, out)
        }
        fn bias(&self, z: &DVector<f64>, zd: &DVector<f64>, out: &mut DVector<f64>) {
            self.0.bias(z, zd, out)
        }
        fn input_matrix(&self, z: &DVector<f64>, out: &mut DMatrix<f64>) {
            self.0.input_matrix(z, out)
        }
        fn output(&self, z: &DVector<f64>, out: &mut DVector<f64>) {
            self.0.output(z, out)
        }
        fn output_jacobian(&self, z: &DVector<f64>, out: &mut DMatrix<f64>) {
            self.0.output_jacobian(z, out)
        }
        fn output_jacobian_rate(
            &self,
            z: &DVector<f64>,
            zd: &DVector<f64>,
            out: &mut DVector<f64>,
        ) {
            self.0.output_jacobian_rate(z, zd, out)
        }
        fn perturbed(&self, factor: &mut dyn FnMut() -> f64) -> Box<dyn Plant> {
            self.0.perturbed(factor)
        }
    }
    // Slow enough that the swing stays below acos(alpha) = 8 deg, where the nonlinear M_ID of the
    // linearly combined output changes sign (a limit of the method, not of the solver).
    let circle = Circle {
        radius: 0.25,
        start: 0.5,
        duration: 8.0,
        hold: 0.5,
    };
    let mut settings = Settings::new(1e-3, 1e-2);
    settings.alpha = Some(0.99);
    let a = solve(&CranePlant::default(), &circle, &settings, &Cancel::never()).unwrap();
    let b = solve(
        &NoClosedForm(CranePlant::default()),
        &circle,
        &settings,
        &Cancel::never(),
    )
    .unwrap();
    for i in 0..2 {
        for (x, y) in a.forces[i].iter().zip(&b.forces[i]) {
            assert!((x - y).abs() < 1e-8 * (1.0 + x.abs()), "{x} vs {y}");
        }
    }
}

/// Why the feeder misses the thesis's 1 % (docs/validation/chapter6-feedforward.md, "The vibratory
/// feeder"): in benchmark mode the plan of a linear plant is dynamically consistent, so the
/// verified error is exactly the redefinition error `(1 - alpha) Gamma_U q_U` (Eqs. 108, 111),
/// here `(1 - alpha) (eta_i + eta_ai) / 2` at each actuator node; it is large because the reaction masses must travel far
/// more than the beam to bend it through the phase-shifted wave. The exact inversion (the thesis's
/// method) tracks the output in the plan but makes it dynamically inconsistent, and the open-loop
/// plant's lightly damped modes roughly double the error.
#[test]
fn feeder_error_is_the_redefinition_error_and_the_reaction_masses_explain_its_size() {
    let plant = VibratoryFeeder::default().assemble().unwrap();
    let wave = feeder_wave(6);
    let mut settings = Settings::new(1e-5, 1e-4);
    settings.alpha = Some(0.99);
    settings.mode = InversionMode::Benchmark;
    let (ff, v) = run(&plant, &wave, &settings);
    let mut reference = vec![Kinematics::default(); 3];
    let (mut worst, mut predicted_max, mut reaction, mut beam) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (k, &t) in v.t.iter().enumerate() {
        wave.eval(t, &mut reference);
        let q_u = DVector::from_iterator(10, ff.unactuated.iter().map(|s| s[k]));
        for (i, r) in reference.iter().enumerate() {
            let predicted = (1.0 - 0.99) * (ff.gamma_u.row(i) * &q_u)[0];
            let (eta, eta_a) = (ff.original[2 + 2 * i][k], ff.original[10 + i][k]);
            // Gamma_U q_U is the mean of the beam node and its reaction mass (the projection of z
            // on the complement of range(B_z), Eq. 119).
            assert!(
                (predicted - 0.01 * (eta + eta_a) / 2.0).abs() < 1e-12,
                "t = {t}"
            );
            let error = v.outputs[i][k] - r.p;
            worst = worst.max((error - predicted).abs());
            predicted_max = predicted_max.max(predicted.abs());
            reaction = reaction.max(eta_a.abs());
            beam = beam.max(eta.abs());
        }
    }
    let max = v.max_tracking_error.iter().cloned().fold(0.0, f64::max);
    eprintln!(
        "feeder benchmark: max error {max:e} m, predicted {predicted_max:e} m, model error \
         {worst:e} m; reaction masses up to {reaction:e} m, beam nodes {beam:e} m"
    );
    assert!(worst < 1e-3 * max, "simulated {max}, unexplained {worst}");
    // The reaction masses travel more than 20 times the beam's 5 mm: a 1 % error would need them
    // to stay within about the beam's amplitude.
    assert!(reaction > 20.0 * 5e-3 && beam < 6e-3, "{reaction} {beam}");
    // The exact inversion is worse here.
    settings.mode = InversionMode::Exact;
    let (_, exact) = run(&plant, &wave, &settings);
    let exact_max = exact.max_tracking_error.iter().cloned().fold(0.0, f64::max);
    assert!(exact_max > 1.5 * max, "exact {exact_max}, benchmark {max}");
}
