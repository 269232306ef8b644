//! Numerical building blocks shared by the solvers: fixed-step integration and interpolation.

pub mod lti;
pub mod rk4;
pub mod spline;
pub mod summary;

pub use lti::{LtiRk4, LtiRk4Block};
pub use rk4::rk4_step;
pub use spline::CubicSpline;
