//! Wire types of the crane family (`crane/plan`, `crane/shape`, `crane/compare`): the crane, the
//! path and its timing, the limits, and the series and metrics every crane response shares, so
//! that a plan and its benchmarks compare field by field. `feedforward` reuses the path types.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

// Shared with other families, named here (their own modules are crate-private).
pub use crate::http::common::ComplexWire;
pub use crate::http::shapers::wire::{ShaperImpulse, ShaperKindWire};
use crate::motion::Law;

/// The overhead crane (thesis Eq. 126; Table 10 gives the values of the example).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"cable_length": 0.9624, "load_mass": 0.2011, "swing_damping": 0.001, "gravity": 9.81}))]
pub struct CraneWire {
    /// Cable length h (m), from the platform attachment to the load.
    #[schema(exclusive_minimum = 0)]
    pub cable_length: f64,
    /// Load mass m (kg).
    #[schema(exclusive_minimum = 0)]
    pub load_mass: f64,
    /// Viscous friction of the swing c_theta (N m s/rad); default 0.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub swing_damping: f64,
    /// Gravity (m/s^2); default 9.81.
    #[serde(default = "default_gravity")]
    #[schema(exclusive_minimum = 0)]
    pub gravity: f64,
    /// Platform masses M_X, M_Y (kg); only needed for the platform forces (Eq. 153).
    #[serde(default)]
    pub platform_mass: Option<[f64; 2]>,
    /// Platform viscous friction c_X, c_Y (N s/m); default 0 when `platform_mass` is given.
    #[serde(default)]
    pub platform_damping: Option<[f64; 2]>,
}

fn default_gravity() -> f64 {
    9.81
}

/// Rest-to-rest motion law.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum LawWire {
    /// 5th-degree polynomial (continuous acceleration).
    Poly5,
    /// 7th-degree polynomial (continuous jerk), as in the thesis's tests.
    Poly7,
}

impl From<LawWire> for Law {
    fn from(l: LawWire) -> Law {
        match l {
            LawWire::Poly5 => Law::Poly5,
            LawWire::Poly7 => Law::Poly7,
        }
    }
}

/// A planar path for the load. For `circle` and `spiral` the timing law drives the angle; a
/// `polyline` is a rest-to-rest move along each segment; `samples` is a path given in time.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PathWire {
    /// Circle through `center + radius [cos a, sin a]`, `a` from `start_angle` over `turns` turns.
    Circle {
        /// Centre (m).
        #[schema(min_items = 2, max_items = 2)]
        center: [f64; 2],
        /// Radius (m).
        #[schema(exclusive_minimum = 0, maximum = 1000000)]
        radius: f64,
        /// Angle of the start point (rad); default 0.
        #[serde(default)]
        start_angle: f64,
        /// Turns; default 1.
        #[serde(default = "one")]
        #[schema(exclusive_minimum = 0, maximum = 1000)]
        turns: f64,
        /// Clockwise; default false.
        #[serde(default)]
        clockwise: bool,
    },
    /// Vertices joined by rest-to-rest moves (the load rests at each vertex).
    Polyline {
        /// Vertices (m).
        #[schema(min_items = 2, max_items = 10000)]
        points: Vec<[f64; 2]>,
        /// Return to the first vertex; default false.
        #[serde(default)]
        closed: bool,
        /// Duration of each segment (s); default proportional to segment length. Their sum is the
        /// motion time (`timing.duration` may then be omitted).
        #[serde(default)]
        segment_durations: Option<Vec<f64>>,
    },
    /// Archimedean spiral: the radius changes linearly with the angle.
    Spiral {
        /// Centre (m); default the origin.
        #[serde(default)]
        #[schema(min_items = 2, max_items = 2)]
        center: [f64; 2],
        /// Radius at the start (m).
        #[schema(minimum = 0, maximum = 1000000)]
        radius_start: f64,
        /// Radius at the end (m).
        #[schema(minimum = 0, maximum = 1000000)]
        radius_end: f64,
        /// Turns.
        #[schema(exclusive_minimum = 0, maximum = 1000)]
        turns: f64,
        /// Angle of the start point (rad); default 0.
        #[serde(default)]
        start_angle: f64,
        /// Clockwise; default false.
        #[serde(default)]
        clockwise: bool,
    },
    /// The load path as samples at a fixed step, starting at `timing.start`. Without derivatives,
    /// they come from a clamped cubic spline (zero end slopes), after optional Whittaker smoothing.
    Samples {
        /// Sample step (s).
        #[schema(exclusive_minimum = 0)]
        step: f64,
        /// x positions (m).
        #[schema(min_items = 2, max_items = 2000000)]
        x: Vec<f64>,
        /// y positions (m).
        y: Vec<f64>,
        /// x velocities (m/s) (with `vy`, `ax`, `ay`: quintic Hermite interpolation).
        #[serde(default)]
        vx: Option<Vec<f64>>,
        /// y velocities (m/s).
        #[serde(default)]
        vy: Option<Vec<f64>>,
        /// x accelerations (m/s^2).
        #[serde(default)]
        ax: Option<Vec<f64>>,
        /// y accelerations (m/s^2).
        #[serde(default)]
        ay: Option<Vec<f64>>,
        /// Whittaker-Henderson smoothing weight (0: interpolate the samples); default 0.
        #[serde(default)]
        #[schema(minimum = 0)]
        smoothing: f64,
    },
}

fn one() -> f64 {
    1.0
}

/// When the motion runs: `start` idle, `duration` of motion under `law`, `hold` idle.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"law": "poly7", "start": 2.0, "duration": 8.0, "hold": 4.0}))]
pub struct TimingWire {
    /// Motion law; default `poly7`. Not used with `samples`.
    #[serde(default)]
    pub law: Option<LawWire>,
    /// Idle time before the motion (s); default 0.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub start: f64,
    /// Motion time (s); required except for `samples` and for a polyline with `segment_durations`.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub duration: Option<f64>,
    /// Idle time after the motion (s); default 0.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub hold: f64,
}

/// Platform limits, held by the motion a controller executes from the points at `output_step`
/// (the clamped cubic spline the verification simulates): the automatic beta respects them, and
/// `metrics.within_limits` says whether the plan does. Norms of the planar motion and, in
/// Ruckig's convention, per-axis bounds `[x, y]` (symmetric: `|v_x| <= max_velocity[0]`); any
/// combination.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"platform_speed": 1.5, "max_acceleration": [12.0, 12.0], "max_jerk": [2000.0, 2000.0]}))]
pub struct LimitsWire {
    /// Max platform speed (norm of the planar velocity) (m/s).
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub platform_speed: Option<f64>,
    /// Max platform acceleration (norm) (m/s^2).
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub platform_acceleration: Option<f64>,
    /// Max platform jerk (norm) (m/s^3).
    #[serde(default)]
    pub platform_jerk: Option<f64>,
    /// Max platform velocity per axis, `[x, y]` (m/s) (Ruckig's `max_velocity`).
    #[serde(default)]
    pub max_velocity: Option<[f64; 2]>,
    /// Max platform acceleration per axis, `[x, y]` (m/s^2) (Ruckig's `max_acceleration`).
    #[serde(default)]
    pub max_acceleration: Option<[f64; 2]>,
    /// Max platform jerk per axis, `[x, y]` (m/s^3) (Ruckig's `max_jerk`).
    #[serde(default)]
    pub max_jerk: Option<[f64; 2]>,
}

/// A crane planning request (the fixed contract of DESIGN.md).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// The crane.
    pub crane: CraneWire,
    /// The load path.
    pub path: PathWire,
    /// The timing.
    pub timing: TimingWire,
    /// Output redefinition ratio beta = h~/h in (0, 1) (Eq. 150); default: chosen automatically
    /// (the largest beta with `step |lambda| <= rk4_margin`, lowered to respect `limits`).
    #[serde(default)]
    #[schema(exclusive_minimum = 0, exclusive_maximum = 1)]
    pub beta: Option<f64>,
    /// RK4 step of the internal dynamics (s); default 0.001.
    #[serde(default = "default_step")]
    #[schema(exclusive_minimum = 0, maximum = 0.1)]
    pub step: f64,
    /// Step of the returned series (s), a whole multiple of `step` (e.g. the 16 ms of a robot
    /// controller); default `step`.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub output_step: Option<f64>,
    /// Platform limits.
    #[serde(default)]
    pub limits: Option<LimitsWire>,
    /// Bound on `step |lambda|` for the automatic beta; default 0.5.
    #[serde(default)]
    #[schema(exclusive_minimum = 0, maximum = 2.5)]
    pub rk4_margin: Option<f64>,
    /// RK4 substeps per `step` of the verification simulation; default 2.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 64)]
    pub verification_substeps: Option<u32>,
    /// For the automatic beta: keep the fastest internal-dynamics pole below this fraction of
    /// the Nyquist frequency of `output_step` (`|lambda| <= nyquist_fraction pi / output_step`),
    /// so that the points a controller receives resolve the internal dynamics; in (0, 1], e.g.
    /// 0.5. Default none (the thesis's rule). See `docs/api.md`.
    #[serde(default)]
    pub nyquist_fraction: Option<f64>,
}

fn default_step() -> f64 {
    0.001
}

// ---------------------------------------------------------------- wire types: response

/// Platform reference (Eq. 152) at `output_step`.
#[derive(Debug, Clone, Serialize, ToSchema, Default)]
pub struct PlatformSeries {
    /// x (m).
    pub x: Vec<f64>,
    /// y (m).
    pub y: Vec<f64>,
    /// x velocity (m/s).
    pub vx: Vec<f64>,
    /// y velocity (m/s).
    pub vy: Vec<f64>,
    /// x acceleration (m/s^2).
    pub ax: Vec<f64>,
    /// y acceleration (m/s^2).
    pub ay: Vec<f64>,
}

/// A planar position series.
#[derive(Debug, Clone, Serialize, ToSchema, Default)]
pub struct XySeries {
    /// x (m).
    pub x: Vec<f64>,
    /// y (m).
    pub y: Vec<f64>,
}

/// Swing angles (rad).
#[derive(Debug, Clone, Serialize, ToSchema, Default)]
pub struct SwingSeries {
    /// Swing projected on the XZ plane (rad).
    pub theta_x: Vec<f64>,
    /// Swing out of the XZ plane (rad).
    pub theta_y: Vec<f64>,
}

/// Platform forces (Eq. 153) (N).
#[derive(Debug, Clone, Serialize, ToSchema, Default)]
pub struct ForceSeries {
    /// x (N).
    pub x: Vec<f64>,
    /// y (N).
    pub y: Vec<f64>,
}
/// What the verification simulation measured (metres, radians) and the peaks of the platform
/// motion it simulated: in `metrics` the motion executed from the points at `output_step`, in
/// `metrics_at_step` the one through every point at `step` (clamped cubic splines, as
/// `settings.reconstruction` says).
#[derive(Debug, Clone, Serialize, ToSchema, Default)]
pub struct MetricsWire {
    /// Max |load - reference| (m).
    pub max_tracking_error: f64,
    /// RMS tracking error pooled over both axes (m) (the per-axis RMS the thesis reports, combined).
    pub rms_tracking_error: f64,
    /// Max tracking error per axis (m), x and y.
    pub max_tracking_error_xy: [f64; 2],
    /// RMS tracking error per axis (m), x and y.
    pub rms_tracking_error_xy: [f64; 2],
    /// Max distance of the load from the reference path (m).
    pub max_contour_error: f64,
    /// RMS distance of the load from the reference path (m).
    pub rms_contour_error: f64,
    /// Max |load - reference| after the motion (m).
    pub residual_swing: f64,
    /// Max swing angle after the motion (rad).
    pub residual_swing_angle: f64,
    /// Peak platform speed (norm) (m/s).
    pub peak_platform_speed: f64,
    /// Peak platform acceleration (norm) (m/s^2).
    pub peak_platform_acceleration: f64,
    /// Peak platform jerk (norm) (m/s^3).
    pub peak_platform_jerk: f64,
    /// Peak platform `|v|` per axis, x and y (m/s).
    pub peak_platform_velocity_xy: [f64; 2],
    /// Peak platform `|a|` per axis, x and y (m/s^2).
    pub peak_platform_acceleration_xy: [f64; 2],
    /// Peak platform `|j|` per axis, x and y (m/s^3).
    pub peak_platform_jerk_xy: [f64; 2],
    /// Peak platform force (norm) (N); null without platform masses.
    pub peak_force: Option<f64>,
    /// Whether the plan respects the requested `limits` (true without limits).
    pub within_limits: bool,
    /// Which limits are exceeded, with the values.
    pub limit_violations: Vec<String>,
    /// The field names of `limits` exceeded, one per entry of `limit_violations`.
    pub violated_limits: Vec<String>,
    /// The limits `within_limits` checks, as requested (null: no limit).
    pub limits: LimitsWire,
}

/// Settings actually used, so that the result can be reproduced.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PlanSettings {
    /// beta used.
    pub beta: f64,
    /// `given`, `integrator` (largest within the RK4 margin), `limits` (lowered for the limits) or
    /// `limits_unmet` (no beta >= 0.9 meets them).
    pub beta_rule: String,
    /// Largest beta within the RK4 margin at this step.
    pub beta_integrator_bound: Option<f64>,
    /// `step |lambda|` of the fastest internal-dynamics pole at the beta used.
    pub rk4_ratio: f64,
    /// RK4 margin for the automatic beta.
    pub rk4_margin: f64,
    /// RK4 step (s).
    pub step: f64,
    /// Output step (s).
    pub output_step: f64,
    /// Step of the verification simulation (s).
    pub verification_step: f64,
    /// How the controller is assumed to reconstruct the motion from the points.
    pub reconstruction: String,
    /// End of the returned series (s) (the trajectory's end rounded up to a whole output step).
    pub end_time: f64,
    /// Nyquist frequency of `output_step`, `pi / output_step` (rad/s).
    pub nyquist_frequency_rad_s: f64,
    /// `nyquist_fraction` of the request (null: no bound on the automatic beta).
    pub nyquist_fraction: Option<f64>,
    /// Warnings that do not fail the limits (also in the `Tiptrack-Warnings` header): an
    /// internal-dynamics pole above the Nyquist frequency of `output_step`.
    pub warnings: Vec<String>,
}

/// A crane plan (the fixed contract of DESIGN.md). Every series is sampled at `output_step`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PlanResponse {
    /// Times (s).
    pub t: Vec<f64>,
    /// Platform reference: upload `x`, `y` to the controller.
    pub platform: PlatformSeries,
    /// Load reference path.
    pub load_reference: XySeries,
    /// The load as simulated under the decimated platform motion (what `metrics` measured).
    pub load_simulated: XySeries,
    /// Planned swing angles.
    pub swing: SwingSeries,
    /// Platform forces (Eq. 153), null without `platform_mass`.
    pub forces: Option<ForceSeries>,
    /// Settings used.
    pub settings: PlanSettings,
    /// Verification of the motion as a controller executes it from the decimated points.
    pub metrics: MetricsWire,
    /// Verification of the motion at `step`, before decimation.
    pub metrics_at_step: MetricsWire,
    /// Poles of the linearised stabilised internal dynamics at the beta used.
    pub internal_dynamics_poles: Vec<ComplexWire>,
}

/// The shaper of a crane benchmark. Frequency and damping default to the crane's linearised
/// pendulum: `omega_n = sqrt(g / h)`, `zeta = c_theta / (2 m h^2 omega_n)`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"kind": "zv"}))]
pub struct ShaperSpecWire {
    /// Shaper family (`unshaped` sends the load reference itself to the platform).
    pub kind: ShaperKindWire,
    /// Design frequency (Hz); default `sqrt(g / h) / (2 pi)`. `frequency` is accepted as an alias.
    #[serde(default, rename = "frequency_hz", alias = "frequency")]
    #[schema(minimum = 0.000001, maximum = 10000)]
    pub frequency: Option<f64>,
    /// Design damping ratio; default `c_theta / (2 m h^2 omega_n)`.
    #[serde(default)]
    pub damping_ratio: Option<f64>,
    /// EI-family tolerance (fraction); default 0.05.
    #[serde(default)]
    pub tolerance: Option<f64>,
}

/// `POST /v1/crane/shape` request: the crane/plan request with a shaper instead of beta.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ShapeRequest {
    /// The crane.
    pub crane: CraneWire,
    /// The load path (shaped per axis and sent to the platform).
    pub path: PathWire,
    /// The timing.
    pub timing: TimingWire,
    /// The shaper.
    pub shaper: ShaperSpecWire,
    /// Sample step of the platform command (s); default 0.001.
    #[serde(default = "default_step")]
    #[schema(exclusive_minimum = 0, maximum = 0.1)]
    pub step: f64,
    /// Step of the returned series (s), a whole multiple of `step`; default `step`.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub output_step: Option<f64>,
    /// Platform limits (checked, reported in `metrics`).
    #[serde(default)]
    pub limits: Option<LimitsWire>,
    /// RK4 substeps per `step` of the verification simulation; default 2.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 64)]
    pub verification_substeps: Option<u32>,
}

/// Settings of a shaped benchmark.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ShapeSettings {
    /// Shaper family.
    pub shaper: ShaperKindWire,
    /// Design frequency (Hz).
    #[serde(rename = "frequency_hz")]
    pub frequency: f64,
    /// Design damping ratio.
    pub damping_ratio: f64,
    /// `crane` (the linearised pendulum) or `given`.
    pub design_source: String,
    /// EI-family tolerance used, else null.
    pub tolerance: Option<f64>,
    /// The impulses the load reference was convolved with, per axis.
    pub impulses: Vec<ShaperImpulse>,
    /// Delay the shaper adds to the motion (time of its last impulse) (s).
    pub delay: f64,
    /// Sample step of the command (s).
    pub step: f64,
    /// Output step (s).
    pub output_step: f64,
    /// Step of the verification simulation (s).
    pub verification_step: f64,
    /// How the controller is assumed to reconstruct the motion from the points.
    pub reconstruction: String,
    /// End of the returned series (s).
    pub end_time: f64,
    /// Warnings that do not fail the limits (also in the `Tiptrack-Warnings` header): the design
    /// mode or the load's pendulum mode above the Nyquist frequency of `output_step`, or impulses
    /// less than one `output_step` apart.
    pub warnings: Vec<String>,
}

/// A shaped benchmark: the crane/plan response shape, so that both compare field by field.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ShapeResponse {
    /// Times (s).
    pub t: Vec<f64>,
    /// Platform command: the load reference convolved with the impulses.
    pub platform: PlatformSeries,
    /// Load reference path (unshaped: what the load should do).
    pub load_reference: XySeries,
    /// The load as simulated under the decimated platform motion (what `metrics` measured).
    pub load_simulated: XySeries,
    /// Simulated swing angles.
    pub swing: SwingSeries,
    /// Platform forces (Eq. 153) of the shaped motion with the simulated swing; null without `platform_mass`.
    pub forces: Option<ForceSeries>,
    /// Settings used.
    pub settings: ShapeSettings,
    /// Verification of the motion as executed from the decimated points, against the unshaped reference;
    /// `residual_swing` counts from the end of the shaped motion.
    pub metrics: MetricsWire,
    /// The same at `step`, before decimation.
    pub metrics_at_step: MetricsWire,
}

/// `POST /v1/crane/compare` request: one crane, one path; the plan and each shaper.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CompareRequest {
    /// The crane.
    pub crane: CraneWire,
    /// The load path.
    pub path: PathWire,
    /// The timing.
    pub timing: TimingWire,
    /// Shapers to compare (at most 8); default `[{"kind": "zv"}]`. The unshaped command is always added.
    #[serde(default)]
    #[schema(max_items = 8)]
    pub shapers: Option<Vec<ShaperSpecWire>>,
    /// beta of the plan (see crane/plan); default automatic.
    #[serde(default)]
    #[schema(exclusive_minimum = 0, exclusive_maximum = 1)]
    pub beta: Option<f64>,
    /// Step (s); default 0.001.
    #[serde(default = "default_step")]
    #[schema(exclusive_minimum = 0, maximum = 0.1)]
    pub step: f64,
    /// Output step (s); default `step`.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub output_step: Option<f64>,
    /// Platform limits.
    #[serde(default)]
    pub limits: Option<LimitsWire>,
    /// Bound on `step |lambda|` for the automatic beta of the plan; default 0.5.
    #[serde(default)]
    #[schema(exclusive_minimum = 0, maximum = 2.5)]
    pub rk4_margin: Option<f64>,
    /// RK4 substeps per step of the verification simulations; default 2.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 64)]
    pub verification_substeps: Option<u32>,
    /// `nyquist_fraction` of the plan's automatic beta (see crane/plan); default none.
    #[serde(default)]
    pub nyquist_fraction: Option<f64>,
}

/// One method of a comparison.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CompareEntry {
    /// `plan` (stable inversion), a shaper kind, or `unshaped`.
    pub method: String,
    /// Delay the method adds to the motion (s) (0 for the plan and the unshaped command).
    pub delay: f64,
    /// beta of the plan, else null.
    pub beta: Option<f64>,
    /// Impulses of a shaper, else empty.
    pub impulses: Vec<ShaperImpulse>,
    /// Verification metrics (as crane/plan and crane/shape report them).
    pub metrics: MetricsWire,
    /// Times of `load_simulated` (s).
    pub t: Vec<f64>,
    /// Simulated load under the method's decimated platform motion.
    pub load_simulated: XySeries,
}

/// The comparison.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CompareResponse {
    /// Times of `load_reference` (s).
    pub t: Vec<f64>,
    /// The load reference.
    pub load_reference: XySeries,
    /// The plan first, then each shaper, then the unshaped command.
    pub methods: Vec<CompareEntry>,
}
