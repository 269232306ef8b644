//! Numerical building blocks shared by the solvers, each in one place: eigenvalues
//! (`eigenvalues`: balanced Hessenberg QR), RK4 in all its variants (`Rk4`, `rk4_step`,
//! `LtiRk4`), dense solves (`solve_in_place`), recurrences and maps over series of small vectors
//! (`series`), dense convex QPs ([`qp`]), interpolation ([`CubicSpline`]) and the distance from
//! a point to a polyline ([`ContourIndex`]: the contour error of the crane's verification and of
//! the feedforward's).

mod contour;
mod dense;
pub(crate) mod eigen;
pub(crate) mod lanes;
mod lti;
pub mod qp;
mod rk4;
pub(crate) mod series;
mod spline;
pub mod summary;
pub(crate) mod trig;

pub use contour::{ContourIndex, ContourTracker};
pub(crate) use dense::solve_in_place;
pub(crate) use eigen::{eigenvalues, eigenvalues_or_nan};
pub(crate) use lti::{matvec, LtiRk4, LtiRk4Block};
pub(crate) use rk4::{rk4_amplification, rk4_step, rk4_step_array, Rk4};
pub use spline::CubicSpline;

#[cfg(test)]
pub(crate) mod testing;
