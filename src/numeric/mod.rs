//! Numerical building blocks shared by the solvers: fixed-step integration, interpolation and dense QPs.

pub mod lti;
pub mod qp;
pub mod rk4;
pub mod spline;

pub use lti::{LtiRk4, LtiRk4Block};
pub use rk4::rk4_step;
pub use spline::CubicSpline;
