//! Motion references: rest-to-rest laws, planar paths and sampled signals, evaluated exactly
//! (position, velocity, acceleration) at any time.
//!
//! Every reference implements [`Reference`], which is all a solver needs: the dimension of the
//! output, when the motion ends, and `y, y', y''` at a time `t`. RK4 evaluates the reference at the
//! half steps, so references are continuous functions of time, not sample tables.

mod law;
mod moves;
mod path;
mod samples;
mod table;

pub use law::Law;
pub use moves::{MotionError, Moves, PeriodicWave, Segment};
pub use path::{Path, PathGeometry, PlanarTrajectory, Timing};
pub use samples::{SampledReference, SampledSignal};
pub use table::ReferenceTable;

/// Position, velocity and acceleration of one scalar signal at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Kinematics {
    /// Position.
    pub p: f64,
    /// Velocity.
    pub v: f64,
    /// Acceleration.
    pub a: f64,
}

/// A desired output trajectory `y(t)` with its first two derivatives (thesis Eq. 147 assumes
/// `y_ref` twice differentiable).
pub trait Reference: Send + Sync {
    /// Number of outputs.
    fn dim(&self) -> usize;
    /// Time at which the motion ends (the residual is measured after it).
    fn motion_end(&self) -> f64;
    /// Total time of the trajectory, idle phases included.
    fn end_time(&self) -> f64;
    /// `y, y', y''` of every output at `t`; `out.len() == self.dim()`.
    fn eval(&self, t: f64, out: &mut [Kinematics]);
}
