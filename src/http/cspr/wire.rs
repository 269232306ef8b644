//! Wire types of `POST /v1/cspr/simulate`: every Table 7 value and every default the thesis does
//! not give is an optional field, echoed resolved in `settings`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::http::crane::wire::TimingWire;

/// The robot (thesis Table 7); every field optional.
#[derive(Debug, Clone, Default, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CsprRobotWire {
    /// Frame length `l` along x (m); default 1.78.
    #[schema(exclusive_minimum = 0)]
    pub frame_length: Option<f64>,
    /// Frame width `w` along y (m); default 1.69.
    #[schema(exclusive_minimum = 0)]
    pub frame_width: Option<f64>,
    /// Frame height `h` (m); default 1.95. The workspace is `-h <= z < 0`.
    #[schema(exclusive_minimum = 0)]
    pub frame_height: Option<f64>,
    /// Cable exit points (m); default `[-l/2, w/2, 0]`, `[l/2, w/2, 0]`, `[0, -w/2, 0]`.
    #[schema(min_items = 3, max_items = 3)]
    pub anchors: Option<[[f64; 3]; 3]>,
    /// End-effector mass (kg); default 10.
    #[schema(exclusive_minimum = 0)]
    pub end_effector_mass: Option<f64>,
    /// Motor inertia (kg m²); default 2.6e-5.
    #[schema(exclusive_minimum = 0)]
    pub motor_inertia: Option<f64>,
    /// Motor viscous friction (N m s/rad); default 5e-3.
    #[schema(minimum = 0)]
    pub motor_friction: Option<f64>,
    /// Drum radius (m); default 0.036.
    #[schema(exclusive_minimum = 0)]
    pub drum_radius: Option<f64>,
    /// Gravity (m/s²); default 9.81.
    #[schema(exclusive_minimum = 0)]
    pub gravity: Option<f64>,
}

/// Cable model of a run.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum CsprCableModelWire {
    /// Inextensible cables (Eq. 69).
    Rigid,
    /// Penalty-flexible cables (Eq. 71).
    Flexible,
}

/// The cables.
#[derive(Debug, Clone, Default, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CsprCablesWire {
    /// One run per model; default `["rigid", "flexible"]`.
    #[schema(min_items = 1)]
    pub models: Option<Vec<CsprCableModelWire>>,
    /// Axial stiffness `ES` (N); default 24 900.
    #[schema(exclusive_minimum = 0)]
    pub axial_stiffness: Option<f64>,
    /// Linear density (kg/m); default 0.
    #[schema(minimum = 0)]
    pub density: Option<f64>,
    /// Stiffness-proportional damping `beta` (s); default 2e-3.
    #[schema(minimum = 0)]
    pub damping: Option<f64>,
    /// Cables can go slack (tension `max(T, 0)`); default true.
    pub unilateral: Option<bool>,
}

/// A 3-D end-effector path.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CsprPathWire {
    /// Rest at `from`, jump to `to` at `timing.start`; the run lasts `timing.start + duration + hold`.
    Step {
        /// Start point (m).
        from: [f64; 3],
        /// Target (m).
        to: [f64; 3],
    },
    /// Rest-to-rest moves through the vertices, `dwell` seconds of rest at each inner vertex.
    Polyline {
        /// Vertices (m), at least two.
        #[schema(min_items = 2, max_items = 1000)]
        points: Vec<[f64; 3]>,
        /// Return to the first vertex; default false.
        #[serde(default)]
        closed: bool,
        /// Rest at each inner vertex (s); default 0.
        #[serde(default)]
        #[schema(minimum = 0)]
        dwell: f64,
        /// Duration of each move (s); default: `timing.duration` split by segment length.
        #[serde(default)]
        segment_durations: Option<Vec<f64>>,
    },
    /// Planar Archimedean spiral (Eqs. 98-99), `z` moving between `z_start` and `z_end` with the law.
    Spiral {
        /// Centre in the plane (m).
        center: [f64; 2],
        /// Radius at the start (m).
        #[schema(minimum = 0)]
        radius_start: f64,
        /// Radius at the end (m).
        #[schema(minimum = 0)]
        radius_end: f64,
        /// Angle of the start point (rad); default 0.
        #[serde(default)]
        start_angle: f64,
        /// Number of turns.
        #[schema(exclusive_minimum = 0, maximum = 1000)]
        turns: f64,
        /// Height at the start (m).
        z_start: f64,
        /// Height at the end (m).
        z_end: f64,
        /// Direction; default counter-clockwise.
        #[serde(default)]
        clockwise: bool,
    },
    /// Positions at a fixed step from `timing.start` (derivatives by a clamped cubic spline).
    Samples {
        /// Sample step (s).
        #[schema(exclusive_minimum = 0)]
        step: f64,
        /// x (m).
        #[schema(min_items = 2, max_items = 200000)]
        x: Vec<f64>,
        /// y (m).
        y: Vec<f64>,
        /// z (m).
        z: Vec<f64>,
    },
}

/// MPC formulation.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum CsprFormulationWire {
    /// Embedded integrator (Chapter 4).
    Ei,
    /// No integrator, input weight (the Chapter 4 benchmark).
    Classic,
    /// Embedded reference dynamics by DMD (Chapter 5).
    Erd,
}

/// QP solver.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum CsprQpSolverWire {
    /// Dense dual active-set method, warm-started.
    ActiveSet,
    /// Clarabel (interior point).
    Clarabel,
}

/// erd: what is held past the control horizon (ERRATA item 22).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum CsprErdHoldWire {
    /// The tensions (`Delta u = 0` past `N_c`, as Chapter 2 prints it).
    Tension,
    /// The deviation from the tensions that make the prediction follow the reference model.
    ReferenceDeviation,
}

/// Motor torque envelope (Chapter 5's time-varying tension bounds).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CsprMotorEnvelopeWire {
    /// Peak torque (N m).
    #[schema(exclusive_minimum = 0)]
    pub peak_torque: f64,
    /// Speed up to which the peak is available (rad/s).
    #[schema(exclusive_minimum = 0)]
    pub base_speed: f64,
    /// Speed with no torque left (rad/s).
    pub max_speed: f64,
}

/// The controller (Table 7 defaults).
#[derive(Debug, Clone, Default, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CsprControllerWire {
    /// Formulation; default `ei`.
    pub formulation: Option<CsprFormulationWire>,
    /// Sample time (s); default 2e-3.
    #[schema(exclusive_minimum = 0, maximum = 0.1)]
    pub sample_time: Option<f64>,
    /// `N_p`; default 120.
    #[schema(minimum = 1, maximum = 2000)]
    pub prediction_horizon: Option<usize>,
    /// `N_c`; default 3.
    #[schema(minimum = 1, maximum = 50)]
    pub control_horizon: Option<usize>,
    /// `[T_min, T_max]` (N); default `[10, 200]`.
    #[schema(min_items = 2, max_items = 2)]
    pub tension_bounds: Option<[f64; 2]>,
    /// Tension rate bound (N/s); default 1000.
    #[schema(exclusive_minimum = 0)]
    pub tension_rate: Option<f64>,
    /// `R_Y = output_weight I_(3 N_p)`; default 1 (ERRATA item 18).
    #[schema(exclusive_minimum = 0)]
    pub output_weight: Option<f64>,
    /// `R_du = rate_weight I_(3 N_c)`; default 1e-3.
    #[schema(exclusive_minimum = 0)]
    pub rate_weight: Option<f64>,
    /// Classic: `R_u = input_weight I_(3 N_c)`; default 5e-6.
    #[schema(exclusive_minimum = 0)]
    pub input_weight: Option<f64>,
    /// Motor envelope; default none.
    pub motor_envelope: Option<CsprMotorEnvelopeWire>,
    /// erd: DMD window in samples from the current step, 0 for one model of the whole path; default 0.
    pub erd_window: Option<usize>,
    /// erd: relative singular-value cut-off of the truncated DMD; default 1e-6 (ERRATA item 22).
    #[schema(minimum = 0, exclusive_maximum = 1)]
    pub erd_rank_tolerance: Option<f64>,
    /// erd: what is held past the control horizon; default `reference_deviation` (ERRATA item 22).
    pub erd_hold: Option<CsprErdHoldWire>,
    /// classic: whether the tension-rate bound applies to the benchmark too; default false
    /// (ERRATA item 20).
    pub classic_rate_bound: Option<bool>,
    /// QP solver; default `active_set`.
    pub qp_solver: Option<CsprQpSolverWire>,
}

/// Sensors and current loop.
#[derive(Debug, Clone, Default, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CsprSensorsWire {
    /// Encoder counts per revolution; default 14 400.
    #[schema(minimum = 4)]
    pub encoder_counts: Option<u32>,
    /// Speed filter cut-off (Hz); default 20.
    #[schema(exclusive_minimum = 0)]
    pub speed_filter_cutoff: Option<f64>,
    /// Current loop bandwidth (Hz); default 2000.
    #[schema(exclusive_minimum = 0)]
    pub current_bandwidth: Option<f64>,
    /// Torque constant (N m/A) for the currents; default none (no currents).
    #[schema(exclusive_minimum = 0)]
    pub torque_constant: Option<f64>,
}

/// A cable-robot simulation request.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CsprRequest {
    /// Robot; Table 7 defaults.
    #[serde(default)]
    pub robot: CsprRobotWire,
    /// Cables.
    #[serde(default)]
    pub cables: CsprCablesWire,
    /// End-effector path.
    pub path: CsprPathWire,
    /// Timing (as in `/v1/crane/plan`; law default `poly5` here, the thesis's law for Chapter 4).
    pub timing: TimingWire,
    /// Controller.
    #[serde(default)]
    pub controller: CsprControllerWire,
    /// Also run these formulations (one run per model and formulation).
    #[serde(default)]
    pub compare: Vec<CsprFormulationWire>,
    /// Sensors.
    #[serde(default)]
    pub sensors: CsprSensorsWire,
    /// RK4 sub-steps per control period; default 8.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 100)]
    pub substeps: Option<usize>,
}

/// x, y, z series.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CsprXyz {
    /// x (m).
    pub x: Vec<f64>,
    /// y (m).
    pub y: Vec<f64>,
    /// z (m).
    pub z: Vec<f64>,
}

/// Per-step solve time (µs).
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct CsprSolveTime {
    /// Mean.
    pub mean: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Max.
    pub max: f64,
}

/// What the simulation measured.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CsprMetrics {
    /// Largest contour error (m): distance of the true position from the reference path, planar
    /// for a planar path, 3-D otherwise.
    pub max_contour_error: f64,
    /// RMS contour error (m).
    pub rms_contour_error: f64,
    /// Distance between the true and the estimated start pose (m), in the contour's metric.
    pub static_deflection: f64,
    /// Smallest actual tension (N).
    pub min_tension: f64,
    /// Largest actual tension (N).
    pub max_tension: f64,
    /// Largest amount a commanded tension left its bounds (N).
    pub worst_bound_violation: f64,
    /// Largest amount the QP's solution left its bounds before the final clamp (N).
    pub qp_bound_residual: f64,
    /// Time with a slack cable (s).
    pub slack_time: f64,
    /// Steps whose QP failed (previous tensions held).
    pub qp_failures: usize,
    /// Time with a commanded tension on its lower bound (s).
    pub lower_bound_active_time: f64,
    /// Time on the upper bound (s).
    pub upper_bound_active_time: f64,
    /// Time on a bound tightened by the motor envelope (s).
    pub envelope_active_time: f64,
    /// `planar` or `3d`.
    pub contour: String,
    /// Condensing and QP time per control step (µs).
    pub solve_time_us: CsprSolveTime,
}

/// One run: a cable model under a formulation.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CsprRun {
    /// `rigid` or `flexible`.
    pub cable_model: CsprCableModelWire,
    /// `ei`, `classic` or `erd`.
    pub formulation: CsprFormulationWire,
    /// Control instants (s).
    pub t: Vec<f64>,
    /// Reference.
    pub reference: CsprXyz,
    /// True end-effector position.
    pub position: CsprXyz,
    /// Position estimated from the encoders (Eq. 97).
    pub estimated_position: CsprXyz,
    /// Commanded tensions (N), one array per cable.
    pub tension_command: Vec<Vec<f64>>,
    /// Lower tension bound of each step (N), per cable.
    pub tension_lower: Vec<Vec<f64>>,
    /// Upper tension bound of each step (N), per cable.
    pub tension_upper: Vec<Vec<f64>>,
    /// Actual tensions (N), per cable.
    pub tension: Vec<Vec<f64>>,
    /// Commanded motor torques (N m), per motor (Eq. 95).
    pub torque: Vec<Vec<f64>>,
    /// Commanded currents (A), per motor (Eq. 96), with a torque constant.
    pub current: Option<Vec<Vec<f64>>>,
    /// Contour error of each sample (m).
    pub contour_error: Vec<f64>,
    /// Metrics.
    pub metrics: CsprMetrics,
}

/// The settings used, defaults resolved.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CsprSettings {
    /// Robot.
    pub robot: CsprRobotWire,
    /// Cables.
    pub cables: CsprCablesWire,
    /// Controller.
    pub controller: CsprControllerWire,
    /// Sensors.
    pub sensors: CsprSensorsWire,
    /// RK4 sub-steps per control period.
    pub substeps: usize,
    /// Cable lengths at zero motor angle (m): the encoders read zero at the unloaded length of the
    /// reference start.
    pub unloaded_lengths: [f64; 3],
}

/// The response.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CsprResponse {
    /// One run per cable model (and per formulation in `compare`).
    pub runs: Vec<CsprRun>,
    /// Settings used.
    pub settings: CsprSettings,
}
