//! Monte Carlo robustness study of a feedforward (thesis Section 6.5.4): the forces computed on the
//! nominal model drive plants whose uncertain parameters are perturbed, optionally through a
//! first-order actuator lag; the RMS tracking errors of the runs are summarised.
//!
//! What each run does, and where the thesis leaves a choice open:
//!
//! - **Parameters.** Each uncertain parameter `p` of [`Plant::uncertain_parameters`] becomes
//!   `p (1 + sigma N(0, 1))` (Gaussian, standard deviation `sigma` relative to the nominal value,
//!   as the thesis states; floored at 5 % of nominal so that masses and lengths stay positive).
//!   Which parameters: [`StudySettings::perturbed_parameters`], by default the plant's own list,
//!   which for the flexible arm is the thesis's: motor inertia, link masses and lengths (with the
//!   link inertias following), spring stiffness and both damping coefficients, but not the encoder
//!   mass `m_B` nor the coupling inertia `J_d`, which the thesis does not name.
//! - **Actuator.** A first-order lag `a' = 2 pi f (u - a)` between the commanded and the applied
//!   force (the thesis's current loop "modeled as a first order system with a bandwidth" `f`, read
//!   as its -3 dB bandwidth in Hz), `f` uniform in the given range (the thesis: 500-5000 Hz),
//!   starting at rest (`a(0) = u(0)`). `None`: ideal actuator.
//! - **Initial state.** Each perturbed plant starts at rest in its own static equilibrium with the
//!   reference's initial output.
//! - **Error.** The RMS over the whole reference (the thesis's "over a cycle": the pick-and-place
//!   cycle is the whole reference), at every simulation step, of the norm of `y - y_des`, where
//!   `y` is the perturbed plant's own output map (for the arm: the physical tip displacement of
//!   the perturbed links, so that a length error shows as the kinematic error the thesis names).
//! - **Simulation step.** `step / refinement`; by default ([`verification_refinement`]) the
//!   smallest refinement with `h |lambda_max| <= 0.1` for the fastest pole of the linearised plant
//!   (for the arm at `step` = 1 ms: `h` = 1 ms, `h |lambda| ~ 0.04`; its statistics agree with
//!   `h` = 0.5 ms and 0.25 ms to four digits).
//!
//! Runs are independent and seeded per run (`seed`, run index), so the result does not depend on
//! how rayon schedules them or on the number of threads.
//!
//! With the thesis's own `sigma = 0.05` the arm's errors are about 2.7 times the published ones
//! (2000 runs, 30 degrees: mean 2.72 mm, max 10.5 mm against 1.0 / 3.0 mm; 50 degrees: 4.46 /
//! 17.8 mm against 1.8 / 5.6 mm). This is physics, not a slip: the open-loop arm hangs on its
//! gravity torque `(m1/2 + m2 + m_B) g l1 sin(theta_1)`, so a 5 % error in `l1` leaves the tip
//! several millimetres off at the place pose (`l1` alone at 1 sigma: about 2 mm RMS over the
//! cycle), and the lengths also enter the tip's kinematics. The published statistics are
//! reproduced with `sigma = 0.05 / 3`, as if the thesis's "5 %" were a 3-sigma bound (2000 runs:
//! means 0.92 and 1.53 mm, -8 % and -15 %; maxima 4.0 and 6.8 mm, +34 % and +21 %: this
//! model's distribution has a longer tail than the thesis's, whose max is three times its mean).
//! The first-order lag adds little here (500 Hz: nominal RMS 0.152 -> 0.157 mm), less than the
//! thesis's Figure 57 suggests. See the golden test `flexible_arm_section_6_5_4_monte_carlo`.

use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use super::verify::{simulate, SimOptions};
use super::{Feedforward, InversionError};
use crate::cancel::Cancel;
use crate::model::{linearize, Plant};
use crate::motion::Reference;

/// Settings of a Monte Carlo study.
#[derive(Debug, Clone)]
pub struct StudySettings {
    /// Number of runs (the thesis uses 2000).
    pub runs: usize,
    /// Index of the first run: a shard of a larger study computes the runs
    /// `first_run..first_run + runs` (each run draws from its own seed, so a run's result does not
    /// depend on the shard that computes it); 0 for a whole study.
    pub first_run: usize,
    /// Relative standard deviation of the parameter perturbations (the thesis states 0.05).
    pub relative_std: f64,
    /// Range (Hz) of the uniformly drawn actuator bandwidth (the thesis uses 500-5000 Hz); `None`: ideal.
    pub actuator_bandwidth: Option<(f64, f64)>,
    /// Seed of the random draws.
    pub seed: u64,
    /// Simulation substeps per inversion step (see [`SimOptions::refinement`]); `None`:
    /// [`verification_refinement`].
    pub refinement: Option<usize>,
    /// Names of the parameters to perturb (see [`Plant::uncertain_parameters`]); `None`: those
    /// the plant perturbs by default. Ignored for plants whose parameters are not named.
    pub perturbed_parameters: Option<Vec<String>>,
}

impl StudySettings {
    /// The thesis's study (Section 6.5.4): `runs` runs, `sigma` = 5 %, bandwidth 500-5000 Hz,
    /// automatic simulation step, the plant's default parameters.
    pub fn thesis(runs: usize, seed: u64) -> Self {
        StudySettings {
            runs,
            first_run: 0,
            relative_std: 0.05,
            actuator_bandwidth: Some((500.0, 5000.0)),
            seed,
            refinement: None,
            perturbed_parameters: None,
        }
    }
}

/// Summary of a study.
#[derive(Debug, Clone)]
pub struct Study {
    /// RMS tracking error (norm over outputs) of each run, in run order.
    pub rms: Vec<f64>,
    /// Mean of `rms`.
    pub mean_rms: f64,
    /// Largest of `rms`.
    pub max_rms: f64,
    /// `(percent, value)` for the 50th, 90th, 95th and 99th percentiles of `rms`.
    pub percentiles: Vec<(f64, f64)>,
    /// RMS tracking error of the nominal plant with an ideal actuator.
    pub nominal_rms: f64,
    /// Times of the band.
    pub t: Vec<f64>,
    /// Lowest output of all runs at each time, per output.
    pub lower: Vec<Vec<f64>>,
    /// Highest output of all runs at each time, per output.
    pub upper: Vec<Vec<f64>>,
    /// Simulation substeps per inversion step used.
    pub refinement: usize,
    /// Simulation step used (s).
    pub step: f64,
    /// Names of the parameters perturbed (empty for plants whose parameters are not named).
    pub perturbed_parameters: Vec<&'static str>,
}

/// Smallest factor a perturbation may apply (keeps masses and lengths positive at large sigma).
const MIN_FACTOR: f64 = 0.05;

/// Bound on `h |lambda_max|` of the automatic simulation step: RK4's relative error per step on
/// the fastest mode is then about `(h lambda)^5 / 120 < 1e-7`.
pub(crate) const RK4_ACCURACY_BOUND: f64 = 0.1;

/// Largest automatic refinement.
const MAX_REFINEMENT: usize = 16;

/// The smallest number of simulation substeps per inversion `step` (1 to 16) with
/// `(step / substeps) |lambda_max| <= RK4_ACCURACY_BOUND`, `lambda_max` the fastest pole of the
/// plant linearised about its equilibrium. The command is piecewise linear between the inversion
/// steps, so substeps only serve the plant's own dynamics. 2 if the poles cannot be computed.
pub fn verification_refinement(plant: &dyn Plant, step: f64) -> usize {
    let lin = linearize(plant);
    let n = lin.mass.nrows();
    let Some(inv) = lin.mass.clone().try_inverse() else {
        return 2;
    };
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, n), (n, n)).fill_with_identity();
    a.view_mut((n, 0), (n, n))
        .copy_from(&(-&inv * &lin.stiffness));
    a.view_mut((n, n), (n, n))
        .copy_from(&(-&inv * &lin.damping));
    let Some(poles) = crate::numeric::eigenvalues(a) else {
        return 2;
    };
    let fastest = poles.iter().map(|l| l.norm()).fold(0.0f64, f64::max);
    if !fastest.is_finite() {
        return 2;
    }
    ((step * fastest / RK4_ACCURACY_BOUND).ceil() as usize).clamp(1, MAX_REFINEMENT)
}

/// The index in `names` of the first name that is not one of the plant's uncertain parameters;
/// `Some(0)` for any list if the plant's parameters are not named.
pub fn unknown_parameter(plant: &dyn Plant, names: &[String]) -> Option<usize> {
    let known = plant.uncertain_parameters();
    names
        .iter()
        .position(|n| !known.iter().any(|p| p.name == n))
}

/// Run the study of `ff` (computed for `plant` and `reference`). `cancel` is checked inside every
/// run's simulation and told the fraction of the runs done.
pub fn monte_carlo(
    plant: &dyn Plant,
    reference: &dyn Reference,
    ff: &Feedforward,
    settings: &StudySettings,
    cancel: &Cancel,
) -> Result<Study, InversionError> {
    let slices = (settings.runs + 1) as f64;
    let refinement = settings
        .refinement
        .unwrap_or_else(|| verification_refinement(plant, ff.step))
        .max(1);
    let named = plant.uncertain_parameters();
    let mask: Vec<bool> = named
        .iter()
        .map(|p| match &settings.perturbed_parameters {
            Some(list) => list.iter().any(|n| n == p.name),
            None => p.perturbed_by_default,
        })
        .collect();
    let nominal = simulate(
        plant,
        reference,
        ff,
        &SimOptions {
            refinement,
            ..SimOptions::default()
        },
        &cancel.stage(0.0, 1.0 / slices),
    )?;
    // The runs go in parallel: each checks `cancel` but reports nothing itself (a zero-width
    // stage); the count of finished runs is the progress.
    let quiet = cancel.stage(0.0, 0.0);
    let done = AtomicUsize::new(0);
    let m = plant.inputs();
    let len = nominal.t.len();
    struct Acc {
        rms: Vec<(usize, f64)>,
        lower: Vec<Vec<f64>>,
        upper: Vec<Vec<f64>>,
    }
    let empty = || Acc {
        rms: Vec::new(),
        lower: vec![vec![f64::INFINITY; len]; m],
        upper: vec![vec![f64::NEG_INFINITY; len]; m],
    };
    let acc = (settings.first_run..settings.first_run + settings.runs)
        .into_par_iter()
        .map(|run| {
            let mut rng = rand::rngs::StdRng::seed_from_u64(
                settings.seed ^ (run as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            let sigma = settings.relative_std;
            let mut index = 0;
            let mut factor = || {
                // Every parameter draws, held or not, so that the stream does not depend on
                // which parameters are perturbed.
                let g: f64 = StandardNormal.sample(&mut rng);
                let perturb = mask.get(index).copied().unwrap_or(named.is_empty());
                index += 1;
                if perturb {
                    (1.0 + sigma * g).max(MIN_FACTOR)
                } else {
                    1.0
                }
            };
            let perturbed = plant.perturbed(&mut factor);
            let bandwidth = settings.actuator_bandwidth.map(|(lo, hi)| {
                if hi > lo {
                    rng.random_range(lo..hi)
                } else {
                    lo
                }
            });
            let options = SimOptions {
                refinement,
                actuator_bandwidth: bandwidth,
                own_equilibrium: true,
            };
            let result = simulate(perturbed.as_ref(), reference, ff, &options, &quiet);
            let finished = done.fetch_add(1, Ordering::Relaxed) + 2;
            cancel.report(finished as f64 / slices);
            result.map(|v| (run, v))
        })
        .try_fold(empty, |mut acc, result| {
            let (run, v) = result?;
            acc.rms.push((run, v.rms_total));
            for j in 0..m {
                for (i, y) in v.outputs[j].iter().enumerate().take(len) {
                    acc.lower[j][i] = acc.lower[j][i].min(*y);
                    acc.upper[j][i] = acc.upper[j][i].max(*y);
                }
            }
            Ok::<Acc, InversionError>(acc)
        })
        .try_reduce(empty, |mut a, b| {
            a.rms.extend(b.rms);
            for j in 0..m {
                for i in 0..len {
                    a.lower[j][i] = a.lower[j][i].min(b.lower[j][i]);
                    a.upper[j][i] = a.upper[j][i].max(b.upper[j][i]);
                }
            }
            Ok(a)
        })?;
    let mut runs = acc.rms;
    runs.sort_by_key(|r| r.0);
    let rms: Vec<f64> = runs.into_iter().map(|r| r.1).collect();
    let mut sorted = rms.clone();
    sorted.sort_by(f64::total_cmp);
    let percentile = |p: f64| {
        if sorted.is_empty() {
            return f64::NAN;
        }
        let pos = p / 100.0 * (sorted.len() - 1) as f64;
        let (i, frac) = (pos.floor() as usize, pos - pos.floor());
        let j = (i + 1).min(sorted.len() - 1);
        sorted[i] * (1.0 - frac) + sorted[j] * frac
    };
    let mean_rms = if rms.is_empty() {
        f64::NAN
    } else {
        rms.iter().sum::<f64>() / rms.len() as f64
    };
    Ok(Study {
        mean_rms,
        max_rms: sorted.last().copied().unwrap_or(f64::NAN),
        percentiles: [50.0, 90.0, 95.0, 99.0]
            .iter()
            .map(|&p| (p, percentile(p)))
            .collect(),
        rms,
        nominal_rms: nominal.rms_total,
        t: nominal.t,
        lower: acc.lower,
        upper: acc.upper,
        refinement,
        step: nominal.step,
        perturbed_parameters: named
            .iter()
            .zip(&mask)
            .filter(|(_, &on)| on)
            .map(|(p, _)| p.name)
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inversion::{solve, Settings};
    use crate::model::FlexibleArm;
    use crate::motion::{Law, Moves};

    fn arm_case() -> (FlexibleArm, Moves, Feedforward) {
        let arm = FlexibleArm::default();
        let reach = 0.325 * 30f64.to_radians().sin();
        let reference = Moves::out_and_back(reach, 1.2, 1.0, Law::Poly5).unwrap();
        let ff = solve(
            &arm,
            &reference,
            &Settings::new(1e-3, 1e-2),
            &Cancel::never(),
        )
        .unwrap();
        (arm, reference, ff)
    }

    /// The study of `settings`, without a deadline.
    fn run(
        arm: &FlexibleArm,
        reference: &Moves,
        ff: &Feedforward,
        settings: &StudySettings,
    ) -> Study {
        monte_carlo(arm, reference, ff, settings, &Cancel::never()).unwrap()
    }

    fn quiet(runs: usize) -> StudySettings {
        StudySettings {
            relative_std: 0.0,
            actuator_bandwidth: None,
            ..StudySettings::thesis(runs, 7)
        }
    }

    #[test]
    fn zero_perturbation_and_no_lag_reproduce_the_nominal_rms_exactly() {
        let (arm, reference, ff) = arm_case();
        let s = run(&arm, &reference, &ff, &quiet(4));
        assert!(s.nominal_rms > 0.0);
        for r in &s.rms {
            assert_eq!(*r, s.nominal_rms);
        }
        assert_eq!(s.mean_rms, s.nominal_rms);
        assert_eq!(s.max_rms, s.nominal_rms);
        // The nominal run is the verification of the feedforward at the same step.
        let v = simulate(
            &arm,
            &reference,
            &ff,
            &SimOptions {
                refinement: s.refinement,
                ..SimOptions::default()
            },
            &Cancel::never(),
        )
        .unwrap();
        assert_eq!(v.rms_total, s.nominal_rms);
        assert_eq!(s.lower, s.upper, "identical runs make a band of zero width");
    }

    #[test]
    fn seeded_runs_repeat_and_perturbations_hurt() {
        let (arm, reference, ff) = arm_case();
        let noisy = StudySettings::thesis(16, 7);
        let a = run(&arm, &reference, &ff, &noisy);
        let b = run(&arm, &reference, &ff, &noisy);
        assert_eq!(a.rms, b.rms, "seeded runs must repeat");
        assert!(
            a.mean_rms > a.nominal_rms,
            "perturbations should hurt on average"
        );
        assert!(a.max_rms >= a.percentiles[3].1 && a.percentiles[3].1 >= a.percentiles[0].1);
        for i in 0..a.t.len() {
            assert!(a.lower[0][i] <= a.upper[0][i]);
        }
        let other = run(
            &arm,
            &reference,
            &ff,
            &StudySettings {
                seed: 8,
                ..noisy.clone()
            },
        );
        assert_ne!(a.rms, other.rms, "another seed draws other plants");
    }

    #[test]
    fn statistics_do_not_depend_on_the_number_of_threads() {
        let (arm, reference, ff) = arm_case();
        let settings = StudySettings::thesis(24, 3);
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| run(&arm, &reference, &ff, &settings))
        };
        let one = on(1);
        for threads in [2, 3] {
            let many = on(threads);
            assert_eq!(one.rms, many.rms, "{threads} threads");
            assert_eq!(one.mean_rms, many.mean_rms);
            assert_eq!(one.max_rms, many.max_rms);
            assert_eq!(one.percentiles, many.percentiles);
            assert_eq!(one.lower, many.lower);
            assert_eq!(one.upper, many.upper);
        }
    }

    #[test]
    fn the_thesis_list_holds_the_encoder_mass_unless_asked() {
        let (arm, reference, ff) = arm_case();
        let thesis = StudySettings {
            actuator_bandwidth: None,
            ..StudySettings::thesis(12, 5)
        };
        let a = run(&arm, &reference, &ff, &thesis);
        assert!(!a.perturbed_parameters.contains(&"joint_mass"));
        assert_eq!(a.perturbed_parameters.len(), 8);
        let only = |names: &[&str]| {
            let s = StudySettings {
                perturbed_parameters: Some(names.iter().map(|n| n.to_string()).collect()),
                ..thesis.clone()
            };
            run(&arm, &reference, &ff, &s)
        };
        // Listing the defaults explicitly is the same study (the draws do not depend on the list).
        let listed = only(&a.perturbed_parameters.clone());
        assert_eq!(listed.rms, a.rms);
        let mb = only(&["joint_mass"]);
        assert_eq!(mb.perturbed_parameters, ["joint_mass"]);
        assert!(
            mb.mean_rms > 2.0 * mb.nominal_rms,
            "m_B moves the arm's gravity torque"
        );
        let none = only(&[]);
        assert!(none.rms.iter().all(|r| *r == none.nominal_rms));
        assert_eq!(
            unknown_parameter(&arm, &["link1_mass".into(), "mass".into()]),
            Some(1)
        );
        assert_eq!(unknown_parameter(&arm, &["joint_mass".into()]), None);
    }

    #[test]
    fn automatic_step_resolves_the_fastest_pole() {
        let arm = FlexibleArm::default();
        // The arm's fastest linearised pole is near 38 rad/s (the passive joint's mode).
        assert_eq!(verification_refinement(&arm, 1e-3), 1);
        assert_eq!(verification_refinement(&arm, 1e-2), 4);
        let (_, reference, ff) = arm_case();
        let fine = run(
            &arm,
            &reference,
            &ff,
            &StudySettings {
                refinement: Some(4),
                ..StudySettings::thesis(8, 2)
            },
        );
        let auto = run(&arm, &reference, &ff, &StudySettings::thesis(8, 2));
        assert_eq!(auto.refinement, 1);
        for (a, f) in auto.rms.iter().zip(&fine.rms) {
            assert!((a - f).abs() < 1e-3 * f, "h = 1 ms {a} vs 0.25 ms {f}");
        }
    }

    #[test]
    fn slow_actuator_hurts_more_than_fast() {
        let (arm, reference, ff) = arm_case();
        let study = |f: f64| {
            let s = StudySettings {
                actuator_bandwidth: Some((f, f)),
                ..quiet(1)
            };
            run(&arm, &reference, &ff, &s).mean_rms
        };
        let (slow, fast) = (study(20.0), study(5000.0));
        assert!(slow > fast, "20 Hz {slow} vs 5 kHz {fast}");
    }
}
