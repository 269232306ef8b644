//! Wire types of `/v1/mpc/design` and `/v1/mpc/simulate` (OpenAPI components prefixed `Mpc`).
//!
//! Matrices are arrays of rows. Bounds hold `null` for a missing side (JSON has no infinity).
//! Every optional field has a documented default, and every default used is echoed in `settings`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

pub use super::bounds::{MpcBounds, MpcOutputBounds, MpcSoft};

use crate::http::common::LinearPlantWire;

// ---------------------------------------------------------------- request

/// The plant. `two_link_arm`: the arm of thesis Chapter 2 (Table 1, Eqs. 44-48), linearised for
/// the controller at the hanging equilibrium and simulated nonlinear. `linear`: as `/v1/feedforward`.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MpcPlant {
    /// Absolute link angles from the downward vertical; output: the tip's horizontal position (m).
    /// Every parameter (SI units) defaults to Table 1.
    TwoLinkArm(MpcArm),
    /// `mass z'' + damping z' + stiffness z = input u`, `y = output z`.
    Linear(LinearPlantWire),
}

/// The Chapter 2 arm's parameters as given (`None`: the Table 1 default).
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MpcArm {
    /// `l1` (m); default 0.16.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub link1_length: Option<f64>,
    /// `l2` (m); default 0.15.
    #[serde(default)]
    #[schema(example = 0.15)]
    #[schema(exclusive_minimum = 0)]
    pub link2_length: Option<f64>,
    /// `m1` (kg); default 0.05.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub link1_mass: Option<f64>,
    /// `m2` (kg); default 0.021.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub link2_mass: Option<f64>,
    /// `J1` about joint A (kg m^2); default 4.27e-4.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub link1_inertia: Option<f64>,
    /// `J2` about joint B (kg m^2); default 1.58e-4.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub link2_inertia: Option<f64>,
    /// `J_m` (kg m^2); default 2.70e-5.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub motor_inertia: Option<f64>,
    /// `J_d` (kg m^2); default 1.08e-5.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub coupling_inertia: Option<f64>,
    /// `m_enc`, encoder of joint B at the end of link 1 (kg); default 0.10.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub encoder_mass: Option<f64>,
    /// `m_b`, its bracket (kg); default 0.025.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub bracket_mass: Option<f64>,
    /// `k_s` (N m/rad); default 0.1772.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub joint_stiffness: Option<f64>,
    /// `d11` (N m s/rad); default 6.30e-3.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub damping_11: Option<f64>,
    /// `d12` (N m s/rad); default 4.00e-4.
    #[serde(default)]
    pub damping_12: Option<f64>,
    /// `d21` (N m s/rad); default 4.00e-4.
    #[serde(default)]
    pub damping_21: Option<f64>,
    /// `d22` (N m s/rad); default 3.00e-4.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub damping_22: Option<f64>,
    /// `g` (m/s^2); default 9.81.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub gravity: Option<f64>,
}

/// A weight: one number for every channel, or one per channel (the diagonal).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(untagged)]
pub enum MpcWeight {
    /// The same weight on every channel.
    Scalar(f64),
    /// One weight per channel.
    Diagonal(Vec<f64>),
}

/// How the reference enters the prediction.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum MpcFormulation {
    /// Reference held over the horizon (Eq. 19): standard MPC with embedded integrator.
    Ei,
    /// Embedded reference dynamics (Eqs. 20-35), reference model fitted by DMD.
    Erd,
    /// The true future reference samples (a benchmark, not ERD).
    Preview,
}

/// State of the ERD reference model.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum MpcReferenceModel {
    /// Position and speed (Eq. 21).
    PositionVelocity,
    /// Position, speed and acceleration (Eq. 27).
    PositionVelocityAcceleration,
}

/// QP solver of the constrained steps.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum MpcQpSolver {
    /// Goldfarb–Idnani dual active set, warm-started (a one-variable QP is an exact clamp).
    ActiveSet,
    /// Clarabel (interior point).
    Clarabel,
}

/// The controller.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MpcController {
    /// Default `erd`.
    #[serde(default)]
    pub formulation: Option<MpcFormulation>,
    /// ERD reference model; default `position_velocity_acceleration`.
    #[serde(default)]
    pub reference_model: Option<MpcReferenceModel>,
    /// DMD truncation rank (Eq. 32); absent: the full pseudoinverse (Eq. 25).
    #[serde(default)]
    #[schema(minimum = 1)]
    pub rank: Option<usize>,
    /// `N_p` (Table 2: 140).
    #[schema(example = 140, minimum = 1, maximum = 2000)]
    pub prediction_horizon: usize,
    /// `N_c`, `1 <= N_c <= N_p`; default 1.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 60)]
    pub control_horizon: Option<usize>,
    /// `Q` (per output); default 1.
    #[serde(default)]
    pub output_weight: Option<MpcWeight>,
    /// Terminal weight `S` (per output, Eq. 17); default: `output_weight`.
    #[serde(default)]
    pub terminal_weight: Option<MpcWeight>,
    /// `R` on the moves (per input, positive); default 1 (Table 2: 50).
    #[serde(default)]
    pub move_weight: Option<MpcWeight>,
    /// Bounds on `u` (Eq. 38).
    #[serde(default)]
    pub input_bounds: Option<MpcBounds>,
    /// Bounds on `Δu` (Eq. 39); each range must contain 0.
    #[serde(default)]
    pub move_bounds: Option<MpcBounds>,
    /// Bounds on the predicted output.
    #[serde(default)]
    pub output_bounds: Option<MpcOutputBounds>,
    /// Default `active_set`.
    #[serde(default)]
    pub qp_solver: Option<MpcQpSolver>,
}

/// Rest-to-rest motion law.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum MpcLaw {
    /// 5th-degree polynomial.
    Poly5,
    /// 7th-degree polynomial.
    Poly7,
}

/// A segment of a `moves` reference: a move of every output, or a dwell.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(untagged)]
pub enum MpcSegment {
    /// Move every output to `to` in `duration` (s) with `law` (default `poly5`).
    Move {
        /// Target per output.
        to: Vec<f64>,
        /// Duration (s), positive.
        #[schema(exclusive_minimum = 0)]
        duration: f64,
        /// Default `poly5`.
        #[serde(default)]
        law: Option<MpcLaw>,
    },
    /// Rest for `dwell` seconds.
    Dwell {
        /// Duration (s).
        #[schema(minimum = 0)]
        dwell: f64,
    },
}

/// The reference: the `moves` reference of `/v1/feedforward` (one value per output).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MpcReference {
    /// Rest-to-rest moves and dwells from `start`.
    Moves {
        /// Initial output (one per output).
        start: Vec<f64>,
        /// Segments in order.
        segments: Vec<MpcSegment>,
    },
}

/// How the run starts.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum MpcInitial {
    /// At rest where the output equals the reference start, holding input as `u(−1)`.
    StaticEquilibrium,
    /// Zero state, `u(−1) = 0`.
    Rest,
}

/// Encoders and speed estimate.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MpcSensors {
    /// Counts per revolution per coordinate (pulses per revolution times the decoding factor:
    /// 500 ppr read x4 is 2000).
    pub counts_per_revolution: Vec<f64>,
    /// First-order low pass after the backward-difference speed (Hz); default 15 (the thesis
    /// does not give it).
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub speed_filter_cutoff: Option<f64>,
}

/// First-order actuator lag.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MpcActuator {
    /// Bandwidth (Hz).
    #[schema(exclusive_minimum = 0)]
    pub bandwidth: f64,
}

/// An input disturbance step.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MpcDisturbance {
    /// Start (s).
    pub time: f64,
    /// Value per input, added to the plant input from `time` on.
    pub value: Vec<f64>,
}

/// What to do when a step's QP fails.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum MpcOnFailure {
    /// Answer 422 naming the step and the constraint.
    Error,
    /// Hold the input (`Δu = 0`) and count the step in `qp_failures`.
    Hold,
}

/// The closed-loop simulation.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct MpcSimulation {
    /// Default: `static_equilibrium` for plants with gravity (`two_link_arm`), `rest` for `linear`.
    #[serde(default)]
    pub initial: Option<MpcInitial>,
    /// RK4 substeps per sample; default 4.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 1000)]
    pub substeps: Option<usize>,
    /// Encoders; absent or `null`: the exact state.
    #[serde(default)]
    pub sensors: Option<MpcSensors>,
    /// Actuator lag; absent: ideal.
    #[serde(default)]
    pub actuator: Option<MpcActuator>,
    /// Input delay (samples); default 0.
    #[serde(default)]
    #[schema(maximum = 10000)]
    pub delay: Option<usize>,
    /// Input disturbance steps; default none.
    #[serde(default)]
    pub disturbances: Option<Vec<MpcDisturbance>>,
    /// Time simulated after the reference ends (s); default 0.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub hold: Option<f64>,
    /// Default `error`.
    #[serde(default)]
    pub on_qp_failure: Option<MpcOnFailure>,
}

/// `POST /v1/mpc/simulate`.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MpcSimulateRequest {
    /// The plant.
    pub plant: MpcPlant,
    /// Sample time (s).
    #[schema(example = 0.001, exclusive_minimum = 0)]
    pub sample_time: f64,
    /// The controller.
    pub controller: MpcController,
    /// The reference.
    pub reference: MpcReference,
    /// The simulation; defaults as documented per field.
    #[serde(default)]
    pub simulation: Option<MpcSimulation>,
    /// Formulations to run with otherwise the same request; default: `controller.formulation`.
    #[serde(default)]
    #[schema(min_items = 1)]
    pub compare: Option<Vec<MpcFormulation>>,
}

/// `POST /v1/mpc/design`.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MpcDesignRequest {
    /// The plant.
    pub plant: MpcPlant,
    /// Sample time (s).
    #[schema(example = 0.001, exclusive_minimum = 0)]
    pub sample_time: f64,
    /// The controller.
    pub controller: MpcController,
    /// The reference (the ERD model is fitted on it; the prediction errors are measured on it).
    pub reference: MpcReference,
}

// ---------------------------------------------------------------- response

/// Every default that was used: the request with each optional field filled in.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcSettingsEcho {
    /// The plant with every parameter.
    pub plant: MpcPlant,
    /// Sample time (s).
    pub sample_time: f64,
    /// The controller with every default.
    pub controller: MpcController,
    /// The simulation with every default (simulate only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub simulation: Option<MpcSimulation>,
    /// Control steps of a run.
    pub steps: usize,
}

/// Solve-time statistics of the control steps (µs, this machine).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcSolveTime {
    /// Mean.
    pub mean: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// Metrics of one run (lengths in the output's unit).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcMetrics {
    /// `max |y − r|`, true output, whole run.
    pub max_tracking_error: f64,
    /// RMS of `y − r`.
    pub rms_tracking_error: f64,
    /// `max |u|`.
    pub max_input: f64,
    /// `max |Δu|`.
    pub max_move: f64,
    /// Largest excursion of the command, its moves or the true output beyond their bounds.
    pub worst_bound_violation: f64,
    /// Steps with an active constraint.
    pub active_constraint_steps: usize,
    /// Steps whose QP failed (input held; only with `on_qp_failure: hold`).
    pub qp_failures: usize,
    /// Largest KKT residual of a step's QP solution (every step is checked).
    pub max_kkt_residual: f64,
    /// Solve times.
    pub solve_time_us: MpcSolveTime,
}

/// One closed-loop run. Series: one array per output or input, sampled at `sample_time`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcRun {
    /// Formulation.
    pub formulation: MpcFormulation,
    /// ERD reference model (`erd` only, else null).
    pub reference_model: Option<MpcReferenceModel>,
    /// Times (s).
    pub t: Vec<f64>,
    /// Reference per output.
    pub reference: Vec<Vec<f64>>,
    /// True output per output.
    pub output: Vec<Vec<f64>>,
    /// Measured output per output (nonlinear output map of the measured coordinates).
    pub measured_output: Vec<Vec<f64>>,
    /// Command per input.
    pub input: Vec<Vec<f64>>,
    /// Move `Δu` per input.
    #[serde(rename = "move")]
    pub moves: Vec<Vec<f64>>,
    /// Active constraint rows at each step.
    pub active_constraints: Vec<usize>,
    /// Metrics.
    pub metrics: MpcMetrics,
}

/// `POST /v1/mpc/simulate` response.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcSimulateResponse {
    /// One run per formulation.
    pub runs: Vec<MpcRun>,
    /// Every default used.
    pub settings: MpcSettingsEcho,
}

/// A complex number.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcComplex {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

/// The plant's discrete model (Eq. 5) with its continuous poles and zeros (rad/s).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcModel {
    /// `A_d`.
    pub a_d: Vec<Vec<f64>>,
    /// `B_d`.
    pub b_d: Vec<Vec<f64>>,
    /// `C_d`.
    pub c_d: Vec<Vec<f64>>,
    /// `A_c`.
    pub a_c: Vec<Vec<f64>>,
    /// `B_c`.
    pub b_c: Vec<Vec<f64>>,
    /// Continuous poles.
    pub poles: Vec<MpcComplex>,
    /// Continuous transmission zeros.
    pub zeros: Vec<MpcComplex>,
}

/// The augmented model (Eq. 10): state `[Δx_d; y]`, input `Δu`.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcAugmented {
    /// `A`.
    pub a: Vec<Vec<f64>>,
    /// `B`.
    pub b: Vec<Vec<f64>>,
    /// `C`.
    pub c: Vec<Vec<f64>>,
}

/// The unconstrained law `Δu(k) = −K_x x(k) + K_ρ ρ(k)` (Eq. 37 for any `W_y`).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcGains {
    /// `K_x = K F` (n_in x n_aug).
    pub state_gain: Vec<Vec<f64>>,
    /// `K_ρ = K N` (n_in x len ρ).
    pub reference_gain: Vec<Vec<f64>>,
    /// What `ρ` is for this formulation.
    pub reference_parameter: String,
}

/// One constraint row of the QP.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcRow {
    /// `input_bounds`, `move_bounds`, `output_bounds`, `output_lower_soft`, `output_upper_soft` or `slack`.
    pub kind: String,
    /// Horizon step (0: the current move; outputs from 1).
    pub step: usize,
    /// Channel.
    pub channel: usize,
}

/// The parametric QP of a step: `min ½ vᵀ H v + gᵀ v` s.t. `l ≤ A v ≤ u`, with
/// `g = g_0 + G_x x + G_ρ ρ`, `l = l_0 + s`, `u = u_0 + s`, `s = S_x x + S_ρ ρ + S_u u(k−1)`;
/// `v = [Δu(k), ..., Δu(k+N_c−1), ε]` (moves stacked per step, then one slack per output when
/// the output bounds are soft).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcQp {
    /// `H`.
    pub hessian: Vec<Vec<f64>>,
    /// `g_0`.
    pub gradient_constant: Vec<f64>,
    /// `G_x`.
    pub gradient_state: Vec<Vec<f64>>,
    /// `G_ρ`.
    pub gradient_reference: Vec<Vec<f64>>,
    /// `A`.
    pub constraints: Vec<Vec<f64>>,
    /// `l_0` (`null`: unbounded).
    pub lower: Vec<Option<f64>>,
    /// `u_0` (`null`: unbounded).
    pub upper: Vec<Option<f64>>,
    /// `S_x`.
    pub shift_state: Vec<Vec<f64>>,
    /// `S_ρ`.
    pub shift_reference: Vec<Vec<f64>>,
    /// `S_u`.
    pub shift_input: Vec<Vec<f64>>,
    /// What each row bounds.
    pub rows: Vec<MpcRow>,
}

/// Prediction error of a reference over the horizon, over every sample of the task.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcPredictionError {
    /// Max.
    pub max: f64,
    /// RMS.
    pub rms: f64,
}

/// The reference model of the formulation.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcReferenceModelDesign {
    /// `A_r` (ERD only).
    pub a_r: Option<Vec<Vec<f64>>>,
    /// `C_r` (ERD only).
    pub c_r: Option<Vec<Vec<f64>>>,
    /// Singular values of the snapshot matrix (ERD only).
    pub singular_values: Option<Vec<f64>>,
    /// Eigenvalues of `A_r` (ERD only).
    pub eigenvalues: Option<Vec<MpcComplex>>,
    /// Rank of the pseudoinverse (ERD only).
    pub rank: Option<usize>,
    /// Horizon prediction error of this formulation's reference against the true reference.
    pub prediction_error: MpcPredictionError,
    /// The same for the held reference (Eq. 19).
    pub held_prediction_error: MpcPredictionError,
}

/// A disk margin.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcDiskMargin {
    /// Disk size `α`.
    pub alpha: f64,
    /// Symmetric gain margin `±20 log10((2+α)/(2−α))` (dB; null when infinite).
    pub gain_margin_db: Option<f64>,
    /// Phase margin `2 atan(α/2)` (degrees).
    pub phase_margin_deg: f64,
    /// Frequency of the worst point (rad/s); `frequency` is accepted as an alias.
    #[serde(rename = "frequency_rad_s", alias = "frequency")]
    pub frequency: f64,
    /// Where the loop is broken and how `α` is computed.
    pub definition: String,
}

/// Closed loop of the unconstrained law.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcClosedLoop {
    /// Eigenvalues of `A − B K_x` (discrete).
    pub poles: Vec<MpcComplex>,
    /// Their largest magnitude.
    pub spectral_radius: f64,
    /// Input-loop disk margin.
    pub input_margin: MpcDiskMargin,
    /// Multiloop disk margin on the measured channels.
    pub multiloop_margin: MpcDiskMargin,
    /// About the thesis's margins.
    pub note: String,
}

/// Predicted references over the horizon at a few instants (Fig. 3).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcFan {
    /// Times of the true reference (s).
    pub t: Vec<f64>,
    /// True reference per output.
    pub reference: Vec<Vec<f64>>,
    /// Start times of the predictions (s).
    pub starts: Vec<f64>,
    /// Each prediction: per output, `N_p` values at `start + (1..N_p) T`.
    pub predictions: Vec<Vec<Vec<f64>>>,
}

/// `POST /v1/mpc/design` response.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema, PartialEq)]
pub struct MpcDesignResponse {
    /// Formulation.
    pub formulation: MpcFormulation,
    /// ERD reference model (`erd` only).
    pub reference_model: Option<MpcReferenceModel>,
    /// Discrete model.
    pub model: MpcModel,
    /// Augmented model.
    pub augmented: MpcAugmented,
    /// Unconstrained gains.
    pub gains: MpcGains,
    /// Parametric QP.
    pub qp: MpcQp,
    /// Reference model.
    pub reference: MpcReferenceModelDesign,
    /// Closed loop and margins.
    pub closed_loop: MpcClosedLoop,
    /// Predicted-reference fan.
    pub fan: MpcFan,
    /// Every default used.
    pub settings: MpcSettingsEcho,
}
