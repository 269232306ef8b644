//! Receptance design and analysis (thesis Chapter 3): a full design of each thesis test case, one
//! analysis with the thesis's robust gains, and the spectrum alone.
#![allow(clippy::approx_constant)] // -0.3180 is a thesis gain, not 1/pi

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{dmatrix, dvector, DVector};
use tiptrack::receptance::{
    analyze, design, AnalysisSettings, DelayEquation, Delays, DesignSettings, Gains, Plant,
    SecondOrderSystem, SpectrumSettings, C64,
};

fn arm() -> Plant {
    // ERRATA item 1: the model that reproduces the chapter's numbers.
    Plant::second_order(
        SecondOrderSystem::new(
            dmatrix![4.7364e-3, 2.7733e-4; 2.7733e-4, 1.6855e-4],
            dmatrix![1.1985e-2, 4.0453e-4; 4.0453e-4, 3.0140e-4],
            dmatrix![0.44579, -0.17717; -0.17717, 0.19352],
            dvector![1.0, 0.0],
        )
        .unwrap(),
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let plant = arm();
    let delays = Delays::new(0.04, 0.05).unwrap();
    let never = tiptrack::cancel::Cancel::never();
    c.bench_function("receptance design test 1 (Ms 1.75)", |b| {
        b.iter(|| {
            design(
                &plant,
                &[C64::new(-5.0, 38.177)],
                delays,
                &DesignSettings::new(1.75),
                &never,
            )
            .unwrap()
        })
    });
    c.bench_function("receptance design test 2 (Ms 2)", |b| {
        b.iter(|| {
            design(
                &plant,
                &[C64::new(-10.0, 20.0)],
                delays,
                &DesignSettings::new(2.0),
                &never,
            )
            .unwrap()
        })
    });
    let gains = Gains::from_stacked(&DVector::from_vec(vec![-0.0388, -0.0071, 0.2311, -0.3180]));
    c.bench_function("receptance analysis (no impulse)", |b| {
        b.iter(|| analyze(&plant, &gains, delays, &AnalysisSettings::default(), &never).unwrap())
    });
    let eq = DelayEquation::closed_loop(&plant, &gains, delays);
    c.bench_function("receptance spectrum (degree 40)", |b| {
        b.iter(|| eq.rightmost_roots(&SpectrumSettings::default()))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
