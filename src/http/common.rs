//! Wire types shared by several endpoint families, and their conversions.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::contract::Check;
use crate::http::feedforward::model_pointer;
use crate::model::LinearPlant;

/// A complex number.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ComplexWire {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

impl From<nalgebra::Complex<f64>> for ComplexWire {
    fn from(z: nalgebra::Complex<f64>) -> Self {
        ComplexWire { re: z.re, im: z.im }
    }
}

impl From<ComplexWire> for nalgebra::Complex<f64> {
    fn from(z: ComplexWire) -> Self {
        nalgebra::Complex::new(z.re, z.im)
    }
}

/// A linear plant `mass z'' + damping z' + stiffness z = input u`, `y = output z` (thesis Eq. 118),
/// as `/v1/feedforward` and `/v1/mpc` take it.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinearPlantWire {
    /// Mass matrix M (n x n, symmetric positive definite) (kg, kg m^2); at most 200 rows
    /// (`/v1/mpc`: 50).
    #[schema(min_items = 2, max_items = 200)]
    pub mass: Vec<Vec<f64>>,
    /// Damping matrix C (n x n) (N s/m, ...).
    pub damping: Vec<Vec<f64>>,
    /// Stiffness matrix K (n x n) (N/m, ...).
    pub stiffness: Vec<Vec<f64>>,
    /// Input matrix B (n x m, full column rank, 1 <= m < n).
    pub input: Vec<Vec<f64>>,
    /// Output matrix H (m x n): y = H z.
    pub output: Vec<Vec<f64>>,
}

/// The `rows` as an `nrows x ncols` matrix, when [`Check::matrix`] accepts them at `ptr`.
pub(crate) fn matrix(
    c: &mut Check,
    ptr: &str,
    rows: &[Vec<f64>],
    nrows: usize,
    ncols: usize,
) -> Option<nalgebra::DMatrix<f64>> {
    c.matrix(ptr, rows, nrows, ncols)
        .then(|| nalgebra::DMatrix::from_fn(nrows, ncols, |i, j| rows[i][j]))
}

/// Validate a linear plant at `/plant` with between 2 and `max_dofs` degrees of freedom.
pub(crate) fn linear_plant_from_wire(
    w: &LinearPlantWire,
    max_dofs: usize,
    c: &mut Check,
) -> Option<LinearPlant> {
    let n = w.mass.len();
    if !c.require(
        (2..=max_dofs).contains(&n),
        "/plant/mass",
        format!("must have between 2 and {max_dofs} rows"),
    ) {
        return None;
    }
    let m = w.input.first().map_or(0, |r| r.len());
    let ok = c.require(
        m >= 1 && m < n,
        "/plant/input",
        format!(
            "must have between 1 and {} columns (fewer inputs than degrees of freedom)",
            n - 1
        ),
    );
    let mm = matrix(c, "/plant/mass", &w.mass, n, n);
    let cc = matrix(c, "/plant/damping", &w.damping, n, n);
    let kk = matrix(c, "/plant/stiffness", &w.stiffness, n, n);
    if !ok {
        return None;
    }
    let bb = matrix(c, "/plant/input", &w.input, n, m);
    if !c.require(
        w.output.len() == m,
        "/plant/output",
        format!("must have one row per input ({m}), has {}", w.output.len()),
    ) {
        return None;
    }
    let hh = matrix(c, "/plant/output", &w.output, m, n);
    let (mm, cc, kk, bb, hh) = (mm?, cc?, kk?, bb?, hh?);
    LinearPlant::new(mm, cc, kk, bb, hh)
        .map_err(|e| c.fail(model_pointer(&e), e.to_string()))
        .ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialises_as_re_and_im() {
        let z = ComplexWire::from(nalgebra::Complex::new(-1.5, 2.0));
        assert_eq!(
            serde_json::to_value(z).unwrap(),
            serde_json::json!({"re": -1.5, "im": 2.0})
        );
    }

    #[test]
    fn parses_strictly_and_converts_back() {
        let z: ComplexWire =
            serde_json::from_value(serde_json::json!({"re": 1.0, "im": -2.0})).unwrap();
        assert_eq!(
            nalgebra::Complex::from(z),
            nalgebra::Complex::new(1.0, -2.0)
        );
        assert!(serde_json::from_value::<ComplexWire>(
            serde_json::json!({"re": 1.0, "im": 0.0, "j": 1})
        )
        .is_err());
    }
}
