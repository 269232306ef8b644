//! Forward simulation of the overhead crane under a prescribed platform motion, and the metrics
//! that verify a crane plan or a shaped command against its reference (tracking, contour and
//! residual errors).
//!
//! This module holds the crane's simulation only: the general plants of the feedforward family
//! (any [`crate::model::Plant`]) are simulated by `inversion::verify`, next to the solver whose
//! results they check. [`ContourIndex`] is the distance-to-path index both use.

pub mod contour;
pub mod crane;

pub use contour::ContourIndex;
pub use crane::{
    reference_path, simulate_swing, verify_crane, CraneMetrics, PlatformSpline, SimError,
    SwingSimulation,
};
