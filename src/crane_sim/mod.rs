//! Forward simulation of the overhead crane under a prescribed platform motion, and the metrics
//! that verify a crane plan or a shaped command against its reference (tracking, contour and
//! residual errors).
//!
//! The crane's simulation only, as its name says: the general plants of the feedforward family
//! (any [`crate::model::Plant`]) are simulated by `inversion::verify`, next to the solver whose
//! results they check; the distance-to-path index both use is [`crate::numeric::ContourIndex`].

mod crane;
mod lockstep;

pub use crane::{
    reference_path, simulate_swing, verify_crane, verify_crane_pair, CraneMetrics, PlatformSpline,
    SimError, SwingSimulation,
};
pub use lockstep::simulate_swing_pair;
