//! Wire types shared by several endpoint families.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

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
