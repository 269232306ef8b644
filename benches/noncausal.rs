//! Noncausal stable inversion (issue 16): the 3-mass chain with right-half-plane zeros at 0.1 ms
//! (a 20 mm move, 10 s, plus about 21 s of pre- and 10 s of post-actuation), with and without a
//! 5 s preview, and its open-loop verification.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{DMatrix, DVector};
use tiptrack::cancel::Cancel;
use tiptrack::inversion::noncausal::{solve, NoncausalSettings};
use tiptrack::inversion::verify::{simulate, SimOptions};
use tiptrack::model::LinearPlant;
use tiptrack::motion::{Law, Moves, Segment};

/// The chain of `tests/noncausal.rs` and `examples/feedforward-noncausal-chain.json`.
fn chain() -> LinearPlant {
    let m = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 1.0, 0.44]));
    let (k0, k1, k2) = (3.0, 13.6, 6.0);
    let k = DMatrix::from_row_slice(3, 3, &[k0 + k1, -k1, 0.0, -k1, k1 + k2, -k2, 0.0, -k2, k2]);
    let c = &m * 0.02 + &k * 0.005;
    let b = DMatrix::from_column_slice(3, 1, &[1.0, 0.0, 0.0]);
    let h = DMatrix::from_row_slice(1, 3, &[0.64, 0.0, 0.36]);
    LinearPlant::new(m, c, k, b, h).unwrap()
}

fn noncausal(c: &mut Criterion) {
    let plant = chain();
    let reference = Moves::new(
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
    .unwrap();
    let cancel = Cancel::never();
    let settings = NoncausalSettings::new(1e-4, 1e-2);
    c.bench_function("chain 3 DOF, 20 mm at 0.1 ms: noncausal inversion", |b| {
        b.iter(|| solve(&plant, &reference, &settings, &cancel).unwrap())
    });
    let nc = solve(&plant, &reference, &settings, &cancel).unwrap();
    let shifted = nc.reference(&reference);
    c.bench_function("chain 3 DOF at 0.1 ms: verification at 50 us", |b| {
        b.iter(|| {
            simulate(
                &plant,
                &shifted,
                &nc.feedforward,
                &SimOptions::default(),
                &tiptrack::cancel::Cancel::never(),
            )
            .unwrap()
        })
    });
    let mut preview = settings.clone();
    preview.preview = Some(5.0);
    c.bench_function(
        "chain 3 DOF at 0.1 ms: 5 s preview (with its predicted error)",
        |b| b.iter(|| solve(&plant, &reference, &preview, &cancel).unwrap()),
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = noncausal
}
criterion_main!(benches);
