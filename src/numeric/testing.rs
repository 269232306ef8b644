//! Test inputs shared by the numeric modules' tests.
use nalgebra::DMatrix;

/// A `rows x cols` matrix of uniform values in `[-1, 1)` from a 64-bit LCG (reproducible).
pub(crate) fn random(rows: usize, cols: usize, seed: &mut u64) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |_, _| {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    })
}
