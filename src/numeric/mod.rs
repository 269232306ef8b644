//! Numerical building blocks shared by the solvers, each in one place: eigenvalues
//! ([`eigenvalues`]: balanced Hessenberg QR), RK4 in all its variants ([`Rk4`], [`rk4_step`],
//! [`LtiRk4`]), dense solves ([`solve_in_place`]),
//! recurrences and maps over series of small vectors ([`series`]), dense convex QPs ([`qp`]) and interpolation
//! ([`CubicSpline`]).

mod dense;
pub(crate) mod eigen;
mod lti;
pub mod qp;
mod rk4;
pub mod series;
mod spline;
pub mod summary;
pub mod trig;

pub use dense::solve_in_place;
pub use eigen::{eigenvalues, eigenvalues_or_nan};
pub use lti::{matvec, LtiRk4, LtiRk4Block};
pub use rk4::{rk4_amplification, rk4_step, rk4_step_array, Rk4};
pub use spline::CubicSpline;
