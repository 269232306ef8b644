//! Numbers out of a JSON response, as a client reads them.

use nalgebra::DMatrix;
use serde_json::Value;

/// A list of numbers.
pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or_else(|| panic!("not a number: {x}")))
        .collect()
}

/// A list of lists of numbers (one series per output, one row per matrix row).
pub fn series(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(floats)
        .collect()
}

/// A matrix given row by row.
pub fn matrix(v: &Value) -> DMatrix<f64> {
    let rows = series(v);
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// The largest entry of a list, or the number itself (the feedforward's metrics over all
/// outputs).
pub fn max_of(v: &Value) -> f64 {
    match v.as_f64() {
        Some(x) => x,
        None => floats(v).into_iter().fold(0.0, f64::max),
    }
}
