//! Unit tests of `noncausal.rs`.

use nalgebra::{DMatrix, DVector};

use super::{solve, Noncausal, NoncausalSettings};
use crate::cancel::Cancel;
use crate::model::LinearPlant;
use crate::motion::{Law, Moves, Segment};

/// The chain of issue 16 (`tests/noncausal.rs`).
fn chain() -> LinearPlant {
    let m = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 1.0, 0.44]));
    let (k0, k1, k2) = (3.0, 13.6, 6.0);
    let k = DMatrix::from_row_slice(3, 3, &[k0 + k1, -k1, 0.0, -k1, k1 + k2, -k2, 0.0, -k2, k2]);
    let c = &m * 0.02 + &k * 0.005;
    let b = DMatrix::from_column_slice(3, 1, &[1.0, 0.0, 0.0]);
    let h = DMatrix::from_row_slice(1, 3, &[0.64, 0.0, 0.36]);
    LinearPlant::new(m, c, k, b, h).unwrap()
}

/// Index of the sample at `t` on the reference's axis (`None` off the grid's ends).
fn at(nc: &Noncausal, t: f64, step: f64) -> Option<usize> {
    let ff = &nc.feedforward;
    let i = ((t + nc.pre_actuation) / ff.output_step).round();
    let i = usize::try_from(i as i64).ok()?;
    (i < ff.t.len() && (ff.t[i] - nc.pre_actuation - t).abs() < 0.5 * step).then_some(i)
}

/// The output step only samples the solution: every returned series at output steps that do
/// not divide the reference's steps (the post-actuation's output steps then fall between its
/// tail checks) equals the every-step solution at the same instant, with and without a
/// binding preview (the spans are whole output steps, so they may differ by less than one).
#[test]
fn series_do_not_depend_on_the_output_step() {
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
    let step = 2e-3;
    assert_ne!(5000 % 7, 0);
    for preview in [None, Some(3.0)] {
        let run = |ratio: f64| {
            let mut s = NoncausalSettings::new(step, ratio * step);
            s.preview = preview;
            solve(&plant, &reference, &s, &Cancel::never()).unwrap()
        };
        let (every, sparse) = (run(1.0), run(7.0));
        assert_eq!(sparse.feedforward.output_step, 7.0 * step);
        let mut compared = 0;
        for (o, &t) in sparse.feedforward.t.iter().enumerate() {
            let Some(i) = at(&every, t - sparse.pre_actuation, step) else {
                continue;
            };
            let (a, b) = (&sparse.feedforward, &every.feedforward);
            for (name, x, y) in [
                ("forces", &a.forces, &b.forces),
                ("actuated", &a.actuated, &b.actuated),
                ("unactuated", &a.unactuated, &b.unactuated),
                ("original", &a.original, &b.original),
            ] {
                for (x, y) in x.iter().zip(y) {
                    let scale = y.iter().fold(0.0f64, |s, v| s.max(v.abs()));
                    assert!(
                        (x[o] - y[i]).abs() <= 1e-12 * scale,
                        "{name} at t = {:.3} (preview {preview:?}): {} vs {}",
                        t - sparse.pre_actuation,
                        x[o],
                        y[i]
                    );
                }
            }
            compared += 1;
        }
        // The whole span and most of both tails.
        assert!(
            compared as f64 > 0.9 * sparse.feedforward.t.len() as f64,
            "{compared} of {}",
            sparse.feedforward.t.len()
        );
    }
}
