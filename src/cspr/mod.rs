//! Cable-suspended parallel robot (thesis Chapters 4 and 5): a three-cable robot with a lumped
//! end effector, simulated with rigid (Eq. 69) or penalty-flexible (Eq. 71) cables and its motors,
//! under a collocated MPC on the cable tensions.
//!
//! The method, step by step:
//!
//! 1. [`Robot`]: Table 7, the exit points, inverse kinematics (Eqs. 65-66: cable lengths and the
//!    unit vectors `V(p)`) and forward kinematics (Eq. 97), static tensions `V(p) T = m g`.
//! 2. [`CablePlant`]: the simulated robot, rigid cables as unilateral holonomic constraints (Eq. 69) or
//!    flexible cables as penalty springs (Eqs. 70-72, stretch `|p - a_i| - (l_i0 - r theta_i)`).
//! 3. [`Path3`]: the 3-D references (step, polyline with dwells, spiral of Eqs. 98-99, samples).
//! 4. [`TensionMpc`]: the MPC (Eqs. 74-93) in the `ei`, `classic` and `erd` formulations, condensed
//!    once per step as `Theta_0 (I ⊗ V(p))`, with tension and tension-rate bounds and the motor
//!    envelope's time-varying bounds.
//! 5. [`simulate()`]: the loop of Figure 25: quantised encoders, forward kinematics, filtered
//!    speeds, the MPC, motor torques (Eq. 95) and currents (Eq. 96), a first-order current loop,
//!    RK4 on the plant; the contour error and the tension metrics.

// Index loops over the three cables and the horizon blocks read like the equations.
#![allow(clippy::needless_range_loop)]

mod controller;
mod path;
mod plant;
mod robot;
mod simulate;

pub use controller::{
    ErdHold, Formulation, MotorEnvelope, MpcSettings, ReferenceModel, StepInput, StepOutput,
    TensionMpc,
};
pub use path::{test3_spiral, Path3, Trajectory3};
pub use plant::{CableModel, CablePlant, Evaluation};
pub use robot::{CableGeometry, Robot};
pub use simulate::{simulate, Metrics, RunResult, Scenario, Sensors};

use crate::cancel::Stopped;

/// Why a cable-robot simulation could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CsprError {
    /// A parameter is out of range.
    #[error("{name}: {message}")]
    Parameter {
        /// Field name.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The exit points do not span a workspace.
    #[error("anchors: {message}")]
    Anchors {
        /// What is wrong.
        message: String,
    },
    /// The reference leaves the workspace.
    #[error("the reference leaves the workspace at t = {time} s")]
    Workspace {
        /// First time outside (s).
        time: f64,
    },
    /// A rest point of the reference needs a tension outside the bounds.
    #[error("holding the reference at t = {time} s needs a tension of {tension} N in cable {cable}, outside [{min}, {max}] N")]
    Tension {
        /// Time of the rest point (s).
        time: f64,
        /// Cable (1-based).
        cable: usize,
        /// Tension needed (N).
        tension: f64,
        /// Lower bound (N).
        min: f64,
        /// Upper bound (N).
        max: f64,
    },
    /// No static equilibrium at the start.
    #[error("no static equilibrium at the start pose")]
    Equilibrium,
    /// The DMD reference model could not be fitted.
    #[error("the reference model (DMD) could not be fitted")]
    ReferenceModel,
    /// The simulation diverged.
    #[error("the simulation diverged at t = {time} s")]
    Diverged {
        /// Time (s).
        time: f64,
    },
    /// Deadline or cancellation.
    #[error(transparent)]
    Stopped(Stopped),
}
