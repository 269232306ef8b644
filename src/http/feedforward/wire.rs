//! Request and response wire types of the feedforward family (serde + OpenAPI schemas).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

// Shared with other families, named here (their own modules are crate-private).
use crate::http::common::ComplexWire;
pub use crate::http::common::LinearPlantWire;
use crate::http::crane::wire::{LawWire, PathWire, TimingWire};
pub use crate::http::studies::{StudyHistogram, StudyShard, StudyStatistics};

/// The plant: `linear` (any size), or the thesis's built-in `crane` and `flexible_arm`.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PlantWire {
    /// A linear plant of any size (thesis Eq. 118).
    Linear(LinearPlantWire),
    /// The overhead crane of thesis Eq. 126 (Table 8 defaults); output: the load position (Eq. 127).
    Crane {
        /// Cable length h (m); default 1.
        #[serde(default)]
        cable_length: Option<f64>,
        /// Load mass m (kg); default 0.7.
        #[serde(default)]
        load_mass: Option<f64>,
        /// Platform masses M_X, M_Y (kg); default 30, 30.
        #[serde(default)]
        platform_mass: Option<[f64; 2]>,
        /// Platform viscous friction c_X, c_Y (N s/m); default 0.5, 0.5.
        #[serde(default)]
        platform_damping: Option<[f64; 2]>,
        /// Swing viscous friction c_theta (N m s/rad); default 0.25.
        #[serde(default)]
        swing_damping: Option<f64>,
        /// Gravity (m/s^2); default 9.81.
        #[serde(default)]
        gravity: Option<f64>,
    },
    /// The two-link arm with a flexible passive joint of thesis Eq. 131 (Table 9 defaults);
    /// output: the tip's horizontal displacement (m) (Eq. 134).
    FlexibleArm(ArmWire),
}

/// Parameters of the flexible arm; each defaults to Table 9 (damping: ERRATA 8).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct ArmWire {
    /// l1 (m); default 0.17.
    #[serde(default)]
    pub link1_length: Option<f64>,
    /// l2 (m); default 0.155.
    #[serde(default)]
    pub link2_length: Option<f64>,
    /// m1 (kg); default 0.05.
    #[serde(default)]
    pub link1_mass: Option<f64>,
    /// m2 (kg); default 0.021.
    #[serde(default)]
    pub link2_mass: Option<f64>,
    /// J1 about joint A (kg m^2); default 4.82e-4.
    #[serde(default)]
    pub link1_inertia: Option<f64>,
    /// J2 about joint B (kg m^2); default 1.68e-4.
    #[serde(default)]
    pub link2_inertia: Option<f64>,
    /// J_m (kg m^2); default 2.7e-5.
    #[serde(default)]
    pub motor_inertia: Option<f64>,
    /// J_d (kg m^2); default 2.3e-5.
    #[serde(default)]
    pub coupling_inertia: Option<f64>,
    /// m_B (kg); default 0.178.
    #[serde(default)]
    pub joint_mass: Option<f64>,
    /// k_s (N m/rad); default 0.177.
    #[serde(default)]
    pub joint_stiffness: Option<f64>,
    /// c_m (N m s/rad); not in Table 9, default 6.3e-3.
    #[serde(default)]
    pub motor_damping: Option<f64>,
    /// c_s (N m s/rad); not in Table 9, default 3e-4.
    #[serde(default)]
    pub joint_damping: Option<f64>,
    /// Gravity (m/s^2); default 9.81.
    #[serde(default)]
    pub gravity: Option<f64>,
    /// Coulomb friction at joint A (N m) (Section 6.5.5 uses 0.01); default 0.
    #[serde(default)]
    pub coulomb_friction: Option<f64>,
    /// Velocity scale of the smoothed sign, tanh(w / v) (rad/s); default 1e-3.
    #[serde(default)]
    pub coulomb_velocity: Option<f64>,
}

/// One segment of a `moves` reference: a rest-to-rest move of every output, or a dwell.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(untagged)]
pub enum SegmentWire {
    /// Move every output to `to` in `duration` seconds.
    Move(MoveWire),
    /// Rest for `dwell` seconds.
    Dwell(DwellWire),
}

/// A rest-to-rest move.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MoveWire {
    /// Target of every output (m or rad, as the output).
    pub to: Vec<f64>,
    /// Duration (s), positive.
    #[schema(exclusive_minimum = 0)]
    pub duration: f64,
    /// Motion law; default `poly5`.
    #[serde(default)]
    pub law: Option<LawWire>,
}

/// A dwell.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DwellWire {
    /// Duration (s).
    #[schema(minimum = 0)]
    pub dwell: f64,
}

/// The desired output trajectory (twice differentiable).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReferenceWire {
    /// Rest-to-rest moves and dwells from `start`, shared by all outputs.
    Moves {
        /// Initial output (one value per output).
        start: Vec<f64>,
        /// Segments in order.
        segments: Vec<SegmentWire>,
    },
    /// A periodic wave per output: `base + amplitude * w(t - phase / (2 pi) * period)`, where `w`
    /// visits `levels` cyclically by rest-to-rest moves lasting `durations`, each period starting
    /// at the last level; if that is not 0, a lead-in and a lead-out move (each as long as the
    /// longest duration) join the wave to rest (the feeder's zero-mean wave of Section 6.3.1 is
    /// `levels` [1, -1], `durations` [0.025, 0.005]).
    Wave {
        /// Rest value of each output.
        base: Vec<f64>,
        /// Amplitude of each output.
        amplitude: Vec<f64>,
        /// Phase delay of each output (rad of the period); default all 0.
        #[serde(default)]
        phase: Option<Vec<f64>>,
        /// Normalised levels reached in turn.
        levels: Vec<f64>,
        /// Duration of each move (s).
        durations: Vec<f64>,
        /// Motion law; default `poly5`.
        #[serde(default)]
        law: Option<LawWire>,
        /// Number of periods.
        cycles: u32,
        /// Rest after the last period (s); default 0.
        #[serde(default)]
        hold: f64,
    },
    /// Samples of each output at a fixed step (clamped cubic spline, zero end slopes).
    Samples {
        /// Sample step (s).
        step: f64,
        /// One array of samples per output, all of the same length (at least 4).
        values: Vec<Vec<f64>>,
        /// Rest after the last sample (s); default 0.
        #[serde(default)]
        hold: f64,
    },
    /// A planar path for the crane's load, as in `/v1/crane/plan`.
    Path {
        /// The path.
        path: PathWire,
        /// Its timing.
        timing: TimingWire,
    },
}

/// How the actuated references are computed.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum FeedforwardMode {
    /// The true output map (thesis Eqs. 113-116).
    #[default]
    Exact,
    /// The redefined linear combination also in the algebraic part ("benchmark I").
    Benchmark,
}

/// The inversion method of `/v1/feedforward`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum FeedforwardMethod {
    /// The thesis's causal inversion (Section 6.2): the output is redefined by `alpha` so that the
    /// internal dynamics is stable; no pre-actuation.
    #[default]
    Causal,
    /// Noncausal stable inversion (Devasia, Chen and Paden, 1996) of the true output (`alpha` = 1):
    /// exact tracking of nonminimum-phase linear plants, with pre- and post-actuation.
    Noncausal,
}

/// A feedforward request (the fixed contract of issue 4).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FeedforwardRequest {
    /// The plant.
    pub plant: PlantWire,
    /// The desired outputs.
    pub reference: ReferenceWire,
    /// Output redefinition Gamma_U~ = alpha Gamma_U (Eq. 111), in (0, 1]; default: chosen as the
    /// smaller of (1 - alpha_margin) times the largest alpha that keeps the internal dynamics stable
    /// and the largest alpha whose poles satisfy `step |lambda| <= 0.5` (accurate RK4).
    #[serde(default)]
    #[schema(exclusive_minimum = 0, maximum = 1)]
    pub alpha: Option<f64>,
    /// Relative margin of the automatic alpha below its limit; default 0.01.
    #[serde(default)]
    #[schema(minimum = 0, exclusive_maximum = 0.5)]
    pub alpha_margin: Option<f64>,
    /// RK4 step of the internal dynamics (s).
    #[schema(exclusive_minimum = 0, maximum = 1)]
    pub step: f64,
    /// Step of the returned series (s), a whole multiple of `step`; default `step`.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub output_step: Option<f64>,
    /// `exact` (default) or `benchmark`.
    #[serde(default)]
    pub mode: FeedforwardMode,
    /// RK4 substeps per `step` of the verification simulation; default 2.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 16)]
    pub verification_substeps: Option<u32>,
    /// `causal` (default: the thesis's method) or `noncausal` (exact tracking of the true output
    /// with pre- and post-actuation; for the nonlinear built-in plants by an iteration around the
    /// linear solution).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<FeedforwardMethod>,
    /// `noncausal` only: bound on the pre-actuation (s), positive; default none (as long as
    /// `tail_tolerance` asks). A binding preview truncates the inversion with the quasi-static
    /// correction and reports the tracking error it costs (`noncausal.predicted_preview_error`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preview: Option<f64>,
    /// `noncausal` only: relative size of the neglected tails that ends the pre- and
    /// post-actuation, in (0, 0.1]; default 1e-5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tail_tolerance: Option<f64>,
    /// `noncausal`, nonlinear plants only: the iteration around the linear solution ends when the
    /// largest change of the internal state between two iterates, relative to its range, is at
    /// most this; in [1e-14, 0.1], default 1e-8.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iteration_tolerance: Option<f64>,
    /// `noncausal`, nonlinear plants only: the most iterations, in [1, 200]; default 50.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1, maximum = 200)]
    pub max_iterations: Option<u32>,
    /// Also compute the other method and return both side by side in `comparison`; default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub compare: bool,
    /// Limits the verified result must meet (`metrics.within_limits`, the `Tiptrack-*` headers,
    /// `strict`); default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<FeedforwardLimits>,
}

/// Limits of a feedforward, checked on its verification: the tracking error the open-loop
/// simulation measured and the forces a controller would send.
#[derive(Debug, Clone, Default, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"max_tracking_error": 0.001, "max_force": [50.0]}))]
pub struct FeedforwardLimits {
    /// Largest `|y - y_des|` over the outputs and the trajectory (`metrics.max_tracking_error`),
    /// in the outputs' units (m or rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0)]
    pub max_tracking_error: Option<f64>,
    /// Largest `|u_i|` of each input over the returned series, one bound per input (N or N m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_force: Option<Vec<f64>>,
}

/// The Monte Carlo study of Section 6.5.4.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"runs": 200, "relative_std": 0.05, "actuator_bandwidth": [500.0, 5000.0], "seed": 1}))]
pub struct StudyWire {
    /// Number of runs (the thesis uses 2000).
    #[schema(minimum = 1, maximum = 20000)]
    pub runs: u32,
    /// Relative standard deviation of the Gaussian parameter perturbations (the thesis uses 0.05).
    #[schema(minimum = 0, maximum = 0.5)]
    pub relative_std: f64,
    /// Range of the actuator's first-order bandwidth (Hz), drawn uniformly (the thesis uses
    /// 500-5000 Hz); default: ideal actuator.
    #[serde(default)]
    pub actuator_bandwidth: Option<[f64; 2]>,
    /// Seed; default 0.
    #[serde(default)]
    pub seed: u64,
    /// Names of the plant parameters to perturb (wire field names of the plant, e.g.
    /// `link1_length`). Default: the plant's own list; for `flexible_arm` the thesis's
    /// (link masses and lengths, `motor_inertia`, `joint_stiffness`, `motor_damping`,
    /// `joint_damping`; not `joint_mass` nor `coupling_inertia`, which it may also name). Only for
    /// `flexible_arm`; other plants perturb all their physical parameters.
    #[serde(default)]
    #[schema(example = json!(["link1_length", "link2_length"]))]
    pub perturbed_parameters: Option<Vec<String>>,
    /// Compute only shard `index` of `count` of the study (the runs
    /// `[index * runs / count, (index + 1) * runs / count)`), for studies fanned out over
    /// replicas; merge the shards' `study.statistics` with `/v1/feedforward/robustness/merge`.
    #[serde(default)]
    pub shard: Option<crate::http::studies::StudyShard>,
}

/// A robustness request: a feedforward request plus the study.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RobustnessRequest {
    /// The plant (nominal model).
    pub plant: PlantWire,
    /// The desired outputs.
    pub reference: ReferenceWire,
    /// As in `/v1/feedforward`.
    #[serde(default)]
    #[schema(exclusive_minimum = 0, maximum = 1)]
    pub alpha: Option<f64>,
    /// As in `/v1/feedforward`.
    #[serde(default)]
    #[schema(minimum = 0, exclusive_maximum = 0.5)]
    pub alpha_margin: Option<f64>,
    /// RK4 step (s).
    #[schema(exclusive_minimum = 0, maximum = 1)]
    pub step: f64,
    /// Output step of the band (s); default `step`.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub output_step: Option<f64>,
    /// `exact` (default) or `benchmark`.
    #[serde(default)]
    pub mode: FeedforwardMode,
    /// Simulation substeps per `step` (1 to 16) of the nominal and the perturbed runs. Default:
    /// the smallest number with `(step / substeps) |lambda_max| <= 0.1` for the fastest pole of
    /// the linearised nominal plant (1 for the arm at `step` = 1 ms).
    #[serde(default)]
    #[schema(minimum = 1, maximum = 16)]
    pub verification_substeps: Option<u32>,
    /// The study.
    pub study: StudyWire,
}

// ---------------------------------------------------------------- wire types: response

/// Settings actually used.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FeedforwardSettings {
    /// alpha used.
    pub alpha: f64,
    /// `given` or `automatic`.
    pub alpha_rule: String,
    /// Margin of the automatic alpha.
    pub alpha_margin: f64,
    /// Largest alpha in [0, 1] below which the internal dynamics is stable (null: stable up to 1).
    pub alpha_stability_limit: Option<f64>,
    /// Largest alpha below which RK4 at `step` also integrates it without growth.
    pub alpha_integrator_limit: Option<f64>,
    /// `exact` or `benchmark`.
    pub mode: FeedforwardMode,
    /// RK4 step (s).
    pub step: f64,
    /// Output step (s).
    pub output_step: f64,
    /// Step of the verification simulation (s).
    pub verification_step: f64,
    /// The method used; present when the request names a method or asks for a comparison.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub method: Option<FeedforwardMethod>,
    /// Span of the input before the reference starts (s): the series start at `-pre_actuation`
    /// (0 for the causal method).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pre_actuation: Option<f64>,
    /// Span of the input after the reference ends (s): the series end at `T + post_actuation`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub post_actuation: Option<f64>,
    /// Relative tail tolerance used (noncausal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tail_tolerance: Option<f64>,
    /// Preview used (s) (noncausal, when given).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preview: Option<f64>,
    /// Warnings that do not fail the limits (also in the `Tiptrack-Warnings` header): an
    /// internal-dynamics pole above the Nyquist frequency of `output_step`.
    pub warnings: Vec<String>,
    /// Tolerance of the iteration used (noncausal, nonlinear plants).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iteration_tolerance: Option<f64>,
    /// Iteration budget used (noncausal, nonlinear plants).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_iterations: Option<u32>,
}

/// Coordinate partitioning (Eqs. 102-108).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PartitionWire {
    /// Q of Eq. 102 (z = Q q), rows.
    pub q: Vec<Vec<f64>>,
    /// Gamma_A of Eq. 108.
    pub gamma_a: Vec<Vec<f64>>,
    /// Gamma_U of Eq. 108 (before the redefinition).
    pub gamma_u: Vec<Vec<f64>>,
}

/// What the open-loop simulation of the plant under `forces` measured: one number over all outputs
/// (the same type as every other endpoint's metrics) and the list per output.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FeedforwardMetrics {
    /// Max |y - y_des| over the outputs and the trajectory (m or rad).
    pub max_tracking_error: f64,
    /// Max |y - y_des| per output (m or rad).
    pub max_tracking_error_per_output: Vec<f64>,
    /// RMS over the trajectory of the error vector's Euclidean norm |y - y_des| (m or rad).
    pub rms_tracking_error: f64,
    /// RMS of y - y_des per output over the whole trajectory.
    pub rms_tracking_error_per_output: Vec<f64>,
    /// Max |y - y_des| over the outputs after the motion.
    pub residual: f64,
    /// Max |y - y_des| per output after the motion.
    pub residual_per_output: Vec<f64>,
    /// Max distance to the reference path (two outputs only) (m).
    pub max_contour_error: Option<f64>,
    /// RMS distance to the reference path (two outputs only) (m).
    pub rms_contour_error: Option<f64>,
    /// Whether the result meets every limit of the request's `limits` (true without limits).
    pub within_limits: bool,
    /// What each missed limit is, in words.
    pub limit_violations: Vec<String>,
    /// The fields of `limits` that are missed (`max_tracking_error`, `max_force`), in the order
    /// of `limit_violations`.
    pub violated_limits: Vec<String>,
}

/// A zero of the plant (a pole of the zero dynamics at `alpha` = 1).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ZeroWire {
    /// Real part (1/s).
    pub re: f64,
    /// Imaginary part (rad/s).
    pub im: f64,
    /// In the right half-plane: integrated backward (it causes the pre-actuation).
    pub unstable: bool,
}

/// What the noncausal inversion found (present for `method: noncausal`).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct NoncausalWire {
    /// The plant's zeros, the unstable first.
    pub zeros: Vec<ZeroWire>,
    /// Number of zeros in the right half-plane.
    pub unstable_zeros: usize,
    /// Pre-actuation the tail tolerance asks for without a preview bound (s) (estimated from the
    /// slowest unstable zero when the preview binds).
    pub required_pre_actuation: f64,
    /// Whether the preview is shorter than the required pre-actuation (the truncation applies).
    pub preview_binds: bool,
    /// Relative tails reached at the first and at the last sample (0 for the first when the
    /// preview binds).
    pub tails: [f64; 2],
    /// Largest tracking error per output that the preview costs, predicted from the linear model
    /// (m or rad); null unless the preview binds.
    pub predicted_preview_error: Option<Vec<f64>>,
    /// Nonlinear plants: the residual of the iteration around the linear solution after each
    /// iteration (the first is the linear solution's change from zero); absent for linear plants.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iteration_residuals: Option<Vec<f64>>,
}

/// One method's result in a comparison.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FeedforwardRun {
    /// Times (s), from `-settings.pre_actuation`.
    pub t: Vec<f64>,
    /// u_FFW, one array per input (N or N m).
    pub forces: Vec<Vec<f64>>,
    /// Desired and simulated outputs.
    pub outputs: OutputSeries,
    /// Settings used.
    pub settings: FeedforwardSettings,
    /// Verification.
    pub metrics: FeedforwardMetrics,
}

/// The causal and the noncausal results side by side (`compare: true`).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FeedforwardComparison {
    /// The thesis's causal inversion.
    pub causal: FeedforwardRun,
    /// The noncausal inversion.
    pub noncausal: FeedforwardRun,
}

/// Outputs: desired and simulated, one array per output.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct OutputSeries {
    /// y_des.
    pub reference: Vec<Vec<f64>>,
    /// y of the simulated plant.
    pub simulated: Vec<Vec<f64>>,
}

/// A feedforward (every series sampled at `output_step`, one array per signal).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FeedforwardResponse {
    /// Times (s).
    pub t: Vec<f64>,
    /// u_FFW, one array per input (N or N m).
    pub forces: Vec<Vec<f64>>,
    /// Actuated coordinates q_A (references for a feedback loop).
    pub actuated: Vec<Vec<f64>>,
    /// Unactuated coordinates q_U.
    pub unactuated: Vec<Vec<f64>>,
    /// For linear plants, the trajectories in the original coordinates z = Q q; null otherwise.
    pub original: Option<Vec<Vec<f64>>>,
    /// Desired and simulated outputs.
    pub outputs: OutputSeries,
    /// Settings used.
    pub settings: FeedforwardSettings,
    /// Partitioning.
    pub partition: PartitionWire,
    /// Poles of the linearised stabilised internal dynamics at the alpha used.
    pub internal_dynamics_poles: Vec<ComplexWire>,
    /// Verification.
    pub metrics: FeedforwardMetrics,
    /// The noncausal inversion's zeros, tails and predicted preview error (`method: noncausal`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noncausal: Option<NoncausalWire>,
    /// Both methods side by side (`compare: true`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub comparison: Option<FeedforwardComparison>,
    /// Units of the series, for the CSV headers (not on the wire).
    #[serde(skip)]
    pub units: SeriesUnits,
}

/// The physical units of a response's series, by plant (the CSV headers carry them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SeriesUnits {
    /// A linear plant: the client's own units, unnamed.
    #[default]
    Linear,
    /// The crane: forces (N), platform positions (m), swing angles (rad), load position (m).
    Crane,
    /// The flexible arm: torque (N m), motor angle (rad), passive-joint angle (rad), tip (m).
    Arm,
}

/// The summary of a Monte Carlo study.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StudyResult {
    /// Runs.
    pub runs: u32,
    /// RMS tracking error of the nominal plant (norm over the outputs) (m or rad).
    pub nominal_rms_error: f64,
    /// Mean of the runs' RMS errors.
    pub mean_rms_error: f64,
    /// Largest RMS error.
    pub max_rms_error: f64,
    /// 50th, 90th, 95th and 99th percentiles of the RMS error.
    pub percentiles: Vec<PercentileWire>,
    /// RMS error of each run, in run order.
    pub rms_errors: Vec<f64>,
    /// The parameters perturbed (empty for plants whose parameters are not named).
    pub perturbed_parameters: Vec<String>,
    /// The shard computed, when the request named one.
    pub shard: Option<crate::http::studies::StudyShard>,
    /// Index of the first run in `rms_errors` (0 unless a shard).
    pub first_run: u64,
    /// Mergeable statistics of the runs computed here (merge shards with
    /// `/v1/feedforward/robustness/merge`).
    pub statistics: crate::http::studies::StudyStatistics,
}

/// One percentile.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PercentileWire {
    /// Percent.
    pub percent: f64,
    /// Value.
    pub value: f64,
}

/// The band of the outputs over all runs.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct BandWire {
    /// Lowest output per sample, one array per output.
    pub lower: Vec<Vec<f64>>,
    /// Highest output per sample.
    pub upper: Vec<Vec<f64>>,
}

/// A robustness study.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RobustnessResponse {
    /// Times of the band (s).
    pub t: Vec<f64>,
    /// The desired outputs.
    pub reference: Vec<Vec<f64>>,
    /// The band of the simulated outputs.
    pub band: BandWire,
    /// The nominal feedforward's forces.
    pub forces: Vec<Vec<f64>>,
    /// The study's numbers.
    pub study: StudyResult,
    /// Settings of the nominal feedforward.
    pub settings: FeedforwardSettings,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_take_their_defaults_and_refuse_unknown_fields() {
        let body = serde_json::json!({
            "plant": {"kind": "crane"},
            "reference": {"kind": "moves", "start": [0.0, 0.0],
                          "segments": [{"to": [0.1, 0.0], "duration": 1.0}, {"dwell": 0.5}]},
            "step": 0.001
        });
        let r: FeedforwardRequest = serde_json::from_value(body.clone()).unwrap();
        assert_eq!(r.mode, FeedforwardMode::Exact);
        assert!(r.alpha.is_none() && r.output_step.is_none());
        assert!(matches!(
            r.plant,
            PlantWire::Crane {
                cable_length: None,
                ..
            }
        ));
        let mut bad = body;
        bad["alpah"] = serde_json::json!(0.9);
        assert!(serde_json::from_value::<FeedforwardRequest>(bad).is_err());
    }

    #[test]
    fn the_mode_is_snake_case_on_the_wire() {
        assert_eq!(
            serde_json::to_string(&FeedforwardMode::Benchmark).unwrap(),
            "\"benchmark\""
        );
    }
}
