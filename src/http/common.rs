//! Wire types shared by several endpoint families.

use serde::Serialize;
use utoipa::ToSchema;

/// A complex number.
#[derive(Debug, Clone, Copy, Serialize, ToSchema, PartialEq)]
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
}
