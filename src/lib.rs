//! # tiptrack
//!
//! Offline trajectory planning for underactuated machines, where the point that matters is the one
//! that is not actuated: the swinging load of a crane, the tip of a flexible arm.
//!
//! Module map (layering: `http` -> solver modules -> `model`, `motion`, `numeric`, `crane_sim`; solver
//! modules never import axum or utoipa):
//!
//! - [`contract`]: the transport-free endpoint trait, request validation and the compute budget.
//! - [`cancel`]: the one deadline, cancellation and progress handle of every long computation.
//! - [`motion`]: motion laws and references.
//! - [`model`]: plant models behind one trait: linear, the overhead crane of Eq. 126, the flexible arm of Eq. 131.
//! - [`numeric`]: integrators and interpolation.
//! - [`cspr`]: the cable-suspended parallel robot and its collocated MPC on the tensions (Ch. 4-5).
//! - [`inversion`]: stable-inversion feedforward for any underactuated plant (Chapter 6).
//! - [`planning`]: crane motion planning by stable inversion (Chapter 7).
//! - [`shaping`]: input shapers (ZV, ZVD, MZV, EI family), their sensitivity, shaped references.
//! - [`receptance`]: receptance pole placement with time delays and a robustness margin (Ch. 3).
//! - [`crane_sim`]: the overhead crane simulated under a platform motion, and the metrics that
//!   verify every crane plan and shaped command.
//! - [`http`]: the HTTP service (axum, utoipa): router, problem+json, output formats.
//! - [`plot`]: a small SVG chart writer.
#![warn(missing_docs)]

pub mod cancel;
pub mod contract;
pub mod crane_sim;
pub mod cspr;
pub mod http;
pub mod inversion;
pub mod model;
pub mod motion;
pub mod mpc;
pub mod numeric;
pub mod planning;
pub mod plot;
pub mod receptance;
pub mod shaping;
