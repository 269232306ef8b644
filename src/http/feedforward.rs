//! `POST /v1/feedforward` and `POST /v1/feedforward/robustness`: stable-inversion feedforward for
//! any underactuated plant (thesis Chapter 6), verified by simulating the plant open-loop, and its
//! Monte Carlo robustness study (Section 6.5.4).

use std::time::Instant;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::common::ComplexWire;
use super::crane::reference_from_wire as planar_reference;
use super::crane::wire::{LawWire, PathWire, TimingWire};
use super::{compute, AppState, FormatQuery, Problem};
use crate::api::{ApiError, Budget, Check, Endpoint, Violation};
use crate::inversion::robustness::{
    monte_carlo, unknown_parameter, verification_refinement, Study, StudySettings,
};
use crate::inversion::verify::{simulate, SimOptions, Verification};
use crate::inversion::{solve, Feedforward, InversionError, Mode, Settings};
use crate::model::{CranePlant, FlexibleArm, LinearPlant, ModelError, Plant};
use crate::motion::{Moves, PeriodicWave, Reference, SampledReference, SampledSignal, Segment};
use crate::plot::{self, Chart, Series, Style};

/// Most samples a response may hold (at `output_step`), per series.
pub const MAX_OUTPUT_SAMPLES: f64 = 200_000.0;
/// Most degrees of freedom of a linear plant.
pub const MAX_DOFS: usize = 200;
/// Most Monte Carlo runs of one request.
pub const MAX_RUNS: usize = 20_000;

// ---------------------------------------------------------------- wire types: request

/// The plant: `linear` (any size), or the thesis's built-in `crane` and `flexible_arm`.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PlantWire {
    /// `mass z'' + damping z' + stiffness z = input u`, `y = output z` (thesis Eq. 118).
    Linear {
        /// Mass matrix M (n x n, symmetric positive definite) [kg, kg m^2].
        mass: Vec<Vec<f64>>,
        /// Damping matrix C (n x n) [N s/m, ...].
        damping: Vec<Vec<f64>>,
        /// Stiffness matrix K (n x n) [N/m, ...].
        stiffness: Vec<Vec<f64>>,
        /// Input matrix B (n x m, full column rank, 1 <= m < n).
        input: Vec<Vec<f64>>,
        /// Output matrix H (m x n): y = H z.
        output: Vec<Vec<f64>>,
    },
    /// The overhead crane of thesis Eq. 126 (Table 8 defaults); output: the load position (Eq. 127).
    Crane {
        /// Cable length h [m]; default 1.
        #[serde(default)]
        cable_length: Option<f64>,
        /// Load mass m [kg]; default 0.7.
        #[serde(default)]
        load_mass: Option<f64>,
        /// Platform masses M_X, M_Y [kg]; default 30, 30.
        #[serde(default)]
        platform_mass: Option<[f64; 2]>,
        /// Platform viscous friction c_X, c_Y [N s/m]; default 0.5, 0.5.
        #[serde(default)]
        platform_damping: Option<[f64; 2]>,
        /// Swing viscous friction c_theta [N m s/rad]; default 0.25.
        #[serde(default)]
        swing_damping: Option<f64>,
        /// Gravity [m/s^2]; default 9.81.
        #[serde(default)]
        gravity: Option<f64>,
    },
    /// The two-link arm with a flexible passive joint of thesis Eq. 131 (Table 9 defaults);
    /// output: the tip's horizontal displacement [m] (Eq. 134).
    FlexibleArm(ArmWire),
}

/// Parameters of the flexible arm; each defaults to Table 9 (damping: ERRATA 8).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct ArmWire {
    /// l1 [m]; default 0.17.
    #[serde(default)]
    pub link1_length: Option<f64>,
    /// l2 [m]; default 0.155.
    #[serde(default)]
    pub link2_length: Option<f64>,
    /// m1 [kg]; default 0.05.
    #[serde(default)]
    pub link1_mass: Option<f64>,
    /// m2 [kg]; default 0.021.
    #[serde(default)]
    pub link2_mass: Option<f64>,
    /// J1 about joint A [kg m^2]; default 4.82e-4.
    #[serde(default)]
    pub link1_inertia: Option<f64>,
    /// J2 about joint B [kg m^2]; default 1.68e-4.
    #[serde(default)]
    pub link2_inertia: Option<f64>,
    /// J_m [kg m^2]; default 2.7e-5.
    #[serde(default)]
    pub motor_inertia: Option<f64>,
    /// J_d [kg m^2]; default 2.3e-5.
    #[serde(default)]
    pub coupling_inertia: Option<f64>,
    /// m_B [kg]; default 0.178.
    #[serde(default)]
    pub joint_mass: Option<f64>,
    /// k_s [N m/rad]; default 0.177.
    #[serde(default)]
    pub joint_stiffness: Option<f64>,
    /// c_m [N m s/rad]; not in Table 9, default 6.3e-3.
    #[serde(default)]
    pub motor_damping: Option<f64>,
    /// c_s [N m s/rad]; not in Table 9, default 3e-4.
    #[serde(default)]
    pub joint_damping: Option<f64>,
    /// Gravity [m/s^2]; default 9.81.
    #[serde(default)]
    pub gravity: Option<f64>,
    /// Coulomb friction at joint A [N m] (Section 6.5.5 uses 0.01); default 0.
    #[serde(default)]
    pub coulomb_friction: Option<f64>,
    /// Velocity scale of the smoothed sign, tanh(w / v) [rad/s]; default 1e-3.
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
    /// Target of every output [m or rad, as the output].
    pub to: Vec<f64>,
    /// Duration [s], positive.
    pub duration: f64,
    /// Motion law; default `poly5`.
    #[serde(default)]
    pub law: Option<LawWire>,
}

/// A dwell.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DwellWire {
    /// Duration [s].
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
        /// Phase delay of each output [rad of the period]; default all 0.
        #[serde(default)]
        phase: Option<Vec<f64>>,
        /// Normalised levels reached in turn.
        levels: Vec<f64>,
        /// Duration of each move [s].
        durations: Vec<f64>,
        /// Motion law; default `poly5`.
        #[serde(default)]
        law: Option<LawWire>,
        /// Number of periods.
        cycles: u32,
        /// Rest after the last period [s]; default 0.
        #[serde(default)]
        hold: f64,
    },
    /// Samples of each output at a fixed step (clamped cubic spline, zero end slopes).
    Samples {
        /// Sample step [s].
        step: f64,
        /// One array of samples per output, all of the same length (at least 4).
        values: Vec<Vec<f64>>,
        /// Rest after the last sample [s]; default 0.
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
pub enum ModeWire {
    /// The true output map (thesis Eqs. 113-116).
    #[default]
    Exact,
    /// The redefined linear combination also in the algebraic part ("benchmark I").
    Benchmark,
}

/// A feedforward request (the fixed contract of issue 4).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "plant": {"kind": "linear", "mass": [[1.0, 0.0], [0.0, 1.0]], "damping": [[0.1, 0.0], [0.0, 0.1]],
              "stiffness": [[2.0, -1.0], [-1.0, 1.0]], "input": [[1.0], [0.0]], "output": [[0.0, 1.0]]},
    "reference": {"kind": "moves", "start": [0.0],
                  "segments": [{"to": [0.01], "duration": 1.0, "law": "poly5"}, {"dwell": 0.5}]},
    "alpha": 0.99, "step": 0.0001, "output_step": 0.001
}))]
pub struct FeedforwardRequest {
    /// The plant.
    pub plant: PlantWire,
    /// The desired outputs.
    pub reference: ReferenceWire,
    /// Output redefinition Gamma_U~ = alpha Gamma_U (Eq. 111), in (0, 1]; default: chosen as the
    /// smaller of (1 - alpha_margin) times the largest alpha that keeps the internal dynamics stable
    /// and the largest alpha whose poles satisfy `step |lambda| <= 0.5` (accurate RK4).
    #[serde(default)]
    pub alpha: Option<f64>,
    /// Relative margin of the automatic alpha below its limit; default 0.01.
    #[serde(default)]
    pub alpha_margin: Option<f64>,
    /// RK4 step of the internal dynamics [s].
    pub step: f64,
    /// Step of the returned series [s], a whole multiple of `step`; default `step`.
    #[serde(default)]
    pub output_step: Option<f64>,
    /// `exact` (default) or `benchmark`.
    #[serde(default)]
    pub mode: ModeWire,
    /// RK4 substeps per `step` of the verification simulation; default 2.
    #[serde(default)]
    pub verification_substeps: Option<u32>,
}

/// The Monte Carlo study of Section 6.5.4.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"runs": 200, "relative_std": 0.05, "actuator_bandwidth": [500.0, 5000.0], "seed": 1}))]
pub struct StudyWire {
    /// Number of runs (the thesis uses 2000).
    pub runs: u32,
    /// Relative standard deviation of the Gaussian parameter perturbations (the thesis uses 0.05).
    pub relative_std: f64,
    /// Range of the actuator's first-order bandwidth [Hz], drawn uniformly (the thesis uses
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
    pub alpha: Option<f64>,
    /// As in `/v1/feedforward`.
    #[serde(default)]
    pub alpha_margin: Option<f64>,
    /// RK4 step [s].
    pub step: f64,
    /// Output step of the band [s]; default `step`.
    #[serde(default)]
    pub output_step: Option<f64>,
    /// `exact` (default) or `benchmark`.
    #[serde(default)]
    pub mode: ModeWire,
    /// Simulation substeps per `step` (1 to 16) of the nominal and the perturbed runs. Default:
    /// the smallest number with `(step / substeps) |lambda_max| <= 0.1` for the fastest pole of
    /// the linearised nominal plant (1 for the arm at `step` = 1 ms).
    #[serde(default)]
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
    pub mode: ModeWire,
    /// RK4 step [s].
    pub step: f64,
    /// Output step [s].
    pub output_step: f64,
    /// Step of the verification simulation [s].
    pub verification_step: f64,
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

/// What the open-loop simulation of the plant under `forces` measured, per output.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FeedforwardMetrics {
    /// Max |y - y_des| per output [m or rad].
    pub max_tracking_error: Vec<f64>,
    /// RMS of y - y_des per output over the whole trajectory.
    pub rms_tracking_error: Vec<f64>,
    /// Max |y - y_des| per output after the motion.
    pub residual: Vec<f64>,
    /// Max distance to the reference path (two outputs only) [m].
    pub max_contour_error: Option<f64>,
    /// RMS distance to the reference path (two outputs only) [m].
    pub rms_contour_error: Option<f64>,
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
    /// Times [s].
    pub t: Vec<f64>,
    /// u_FFW, one array per input [N or N m].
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
}

/// The summary of a Monte Carlo study.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StudyResult {
    /// Runs.
    pub runs: u32,
    /// RMS tracking error of the nominal plant (norm over the outputs) [m or rad].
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
    /// Times of the band [s].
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

// ---------------------------------------------------------------- validation

fn matrix(
    c: &mut Check,
    ptr: &str,
    rows: &[Vec<f64>],
    nrows: usize,
    ncols: usize,
) -> Option<nalgebra::DMatrix<f64>> {
    c.matrix(ptr, rows, nrows, ncols)
        .then(|| nalgebra::DMatrix::from_fn(nrows, ncols, |i, j| rows[i][j]))
}

fn model_pointer(e: &ModelError) -> String {
    match e {
        ModelError::Shape { name, .. } => format!("/plant/{name}"),
        ModelError::NotSymmetric { name, .. } | ModelError::NotPositiveDefinite { name } => {
            format!("/plant/{name}")
        }
        ModelError::RankDeficientInput { .. } | ModelError::NotUnderactuated { .. } => {
            "/plant/input".into()
        }
        ModelError::Parameter { name, .. } => format!("/plant/{name}"),
    }
}

/// Validate the plant at `/plant`.
pub fn plant_from_wire(w: &PlantWire, c: &mut Check) -> Option<Box<dyn Plant>> {
    match w {
        PlantWire::Linear {
            mass,
            damping,
            stiffness,
            input,
            output,
        } => {
            let n = mass.len();
            if !c.require(
                (2..=MAX_DOFS).contains(&n),
                "/plant/mass",
                format!("must have between 2 and {MAX_DOFS} rows"),
            ) {
                return None;
            }
            let m = input.first().map_or(0, |r| r.len());
            let ok = c.require(
                m >= 1 && m < n,
                "/plant/input",
                format!(
                    "must have between 1 and {} columns (fewer inputs than degrees of freedom)",
                    n - 1
                ),
            );
            let mm = matrix(c, "/plant/mass", mass, n, n);
            let cc = matrix(c, "/plant/damping", damping, n, n);
            let kk = matrix(c, "/plant/stiffness", stiffness, n, n);
            if !ok {
                return None;
            }
            let bb = matrix(c, "/plant/input", input, n, m);
            if !c.require(
                output.len() == m,
                "/plant/output",
                format!("must have one row per input ({m}), has {}", output.len()),
            ) {
                return None;
            }
            let hh = matrix(c, "/plant/output", output, m, n);
            let (mm, cc, kk, bb, hh) = (mm?, cc?, kk?, bb?, hh?);
            match LinearPlant::new(mm, cc, kk, bb, hh) {
                Ok(p) => Some(Box::new(p)),
                Err(e) => {
                    c.fail(model_pointer(&e), e.to_string());
                    None
                }
            }
        }
        PlantWire::Crane {
            cable_length,
            load_mass,
            platform_mass,
            platform_damping,
            swing_damping,
            gravity,
        } => {
            let d = CranePlant::default();
            let p = CranePlant {
                cable_length: cable_length.unwrap_or(d.cable_length),
                load_mass: load_mass.unwrap_or(d.load_mass),
                platform_mass: platform_mass.unwrap_or(d.platform_mass),
                platform_damping: platform_damping.unwrap_or(d.platform_damping),
                swing_damping: swing_damping.unwrap_or(d.swing_damping),
                gravity: gravity.unwrap_or(d.gravity),
            };
            match p.validate() {
                Ok(()) => Some(Box::new(p)),
                Err(e) => {
                    c.fail(model_pointer(&e), e.to_string());
                    None
                }
            }
        }
        PlantWire::FlexibleArm(a) => {
            let d = FlexibleArm::default();
            let p = FlexibleArm {
                link1_length: a.link1_length.unwrap_or(d.link1_length),
                link2_length: a.link2_length.unwrap_or(d.link2_length),
                link1_mass: a.link1_mass.unwrap_or(d.link1_mass),
                link2_mass: a.link2_mass.unwrap_or(d.link2_mass),
                link1_inertia: a.link1_inertia.unwrap_or(d.link1_inertia),
                link2_inertia: a.link2_inertia.unwrap_or(d.link2_inertia),
                motor_inertia: a.motor_inertia.unwrap_or(d.motor_inertia),
                coupling_inertia: a.coupling_inertia.unwrap_or(d.coupling_inertia),
                joint_mass: a.joint_mass.unwrap_or(d.joint_mass),
                joint_stiffness: a.joint_stiffness.unwrap_or(d.joint_stiffness),
                motor_damping: a.motor_damping.unwrap_or(d.motor_damping),
                joint_damping: a.joint_damping.unwrap_or(d.joint_damping),
                gravity: a.gravity.unwrap_or(d.gravity),
                coulomb_friction: a.coulomb_friction.unwrap_or(d.coulomb_friction),
                coulomb_velocity: a.coulomb_velocity.unwrap_or(d.coulomb_velocity),
            };
            match p.validate() {
                Ok(()) => Some(Box::new(p)),
                Err(e) => {
                    c.fail(model_pointer(&e), e.to_string());
                    None
                }
            }
        }
    }
}

/// Validate the reference at `/reference`.
pub fn reference_from_wire(w: &ReferenceWire, c: &mut Check) -> Option<Box<dyn Reference>> {
    use crate::motion::MotionError;
    match w {
        ReferenceWire::Moves { start, segments } => {
            let mut ok = c.require(
                !start.is_empty(),
                "/reference/start",
                "needs one value per output",
            ) & c.all_finite("/reference/start", start)
                & c.require(
                    !segments.is_empty(),
                    "/reference/segments",
                    "needs at least one segment",
                );
            let mut segs = Vec::with_capacity(segments.len());
            for (i, s) in segments.iter().enumerate() {
                let ptr = format!("/reference/segments/{i}");
                match s {
                    SegmentWire::Move(m) => {
                        ok &= c.require(
                            m.duration.is_finite() && m.duration > 0.0,
                            format!("{ptr}/duration"),
                            "must be positive: a move in zero time is a jump, and the reference must be twice differentiable",
                        );
                        ok &= c.require(
                            m.to.len() == start.len(),
                            format!("{ptr}/to"),
                            format!("must have one value per output ({})", start.len()),
                        );
                        ok &= c.all_finite(&format!("{ptr}/to"), &m.to);
                        segs.push(Segment::Move {
                            to: m.to.clone(),
                            duration: m.duration,
                            law: m.law.unwrap_or(LawWire::Poly5).into(),
                        });
                    }
                    SegmentWire::Dwell(d) => {
                        ok &= c.non_negative(&format!("{ptr}/dwell"), d.dwell);
                        segs.push(Segment::Dwell(d.dwell));
                    }
                }
            }
            if !ok {
                return None;
            }
            match Moves::new(start.clone(), &segs) {
                Ok(r) => Some(Box::new(r)),
                Err(e) => {
                    c.fail("/reference", e.to_string());
                    None
                }
            }
        }
        ReferenceWire::Wave {
            base,
            amplitude,
            phase,
            levels,
            durations,
            law,
            cycles,
            hold,
        } => {
            let dim = base.len();
            let phase = phase.clone().unwrap_or_else(|| vec![0.0; dim]);
            let ok = c.require(dim >= 1, "/reference/base", "needs one value per output")
                & c.require(
                    amplitude.len() == dim,
                    "/reference/amplitude",
                    format!("must have one value per output ({dim})"),
                )
                & c.require(
                    phase.len() == dim,
                    "/reference/phase",
                    format!("must have one value per output ({dim})"),
                )
                & c.require(
                    !levels.is_empty() && levels.len() == durations.len(),
                    "/reference/durations",
                    "needs one duration per level",
                )
                & c.require(
                    *cycles >= 1 && *cycles <= 100_000,
                    "/reference/cycles",
                    "must be between 1 and 100000",
                )
                & c.non_negative("/reference/hold", *hold);
            if !ok {
                return None;
            }
            let law = law.unwrap_or(LawWire::Poly5).into();
            match PeriodicWave::new(
                base.clone(),
                amplitude.clone(),
                phase,
                levels,
                durations,
                law,
                *cycles as usize,
                *hold,
            ) {
                Ok(r) => Some(Box::new(r)),
                Err(e) => {
                    let ptr = match &e {
                        MotionError::MoveDuration { index, .. } => {
                            format!("/reference/durations/{index}")
                        }
                        MotionError::Value { what, .. } => format!("/reference/{what}"),
                        _ => "/reference".to_string(),
                    };
                    c.fail(ptr, e.to_string());
                    None
                }
            }
        }
        ReferenceWire::Samples { step, values, hold } => {
            let mut ok = c.positive("/reference/step", *step)
                & c.non_negative("/reference/hold", *hold)
                & c.require(
                    !values.is_empty(),
                    "/reference/values",
                    "needs one array per output",
                );
            let len = values.first().map_or(0, |v| v.len());
            ok &= c.require(
                len >= 4,
                "/reference/values",
                "needs at least 4 samples per output",
            );
            for (i, v) in values.iter().enumerate() {
                ok &= c.require(
                    v.len() == len,
                    format!("/reference/values/{i}"),
                    format!("must have {len} samples like the first"),
                );
                ok &= c.all_finite(&format!("/reference/values/{i}"), v);
            }
            ok.then(|| -> Box<dyn Reference> {
                let signals = values
                    .iter()
                    .map(|v| SampledSignal {
                        p: v.clone(),
                        v: None,
                        a: None,
                    })
                    .collect();
                Box::new(SampledReference::new(0.0, *step, *hold, signals, 0.0))
            })
        }
        ReferenceWire::Path { path, timing } => {
            // The crane module validates paths with pointers at /path and /timing: re-root them.
            let mut inner = Check::new();
            let r = planar_reference(path, timing, &mut inner);
            if let Err(ApiError::Invalid(violations)) = inner.finish() {
                for v in violations {
                    c.fail(format!("/reference{}", v.pointer), v.message);
                }
            }
            r
        }
    }
}

fn steps_from_wire(
    step: f64,
    output_step: Option<f64>,
    substeps: Option<u32>,
    alpha: Option<f64>,
    margin: Option<f64>,
    reference: Option<&dyn Reference>,
    c: &mut Check,
) -> Option<(f64, f64, usize)> {
    let mut ok = c.require(
        step.is_finite() && step > 0.0 && step <= 1.0,
        "/step",
        "must lie in (0, 1] s",
    );
    let output_step = output_step.unwrap_or(step);
    ok &= c.positive("/output_step", output_step);
    if ok {
        let ratio = output_step / step;
        ok &= c.require(
            (ratio - ratio.round()).abs() <= 1e-6 * ratio.max(1.0) && ratio.round() >= 1.0,
            "/output_step",
            format!("must be a whole multiple of step ({step} s)"),
        );
    }
    let substeps = substeps.unwrap_or(2);
    ok &= c.require(
        (1..=16).contains(&substeps),
        "/verification_substeps",
        "must be between 1 and 16",
    );
    if let Some(a) = alpha {
        ok &= c.require(
            a.is_finite() && a > 0.0 && a <= 1.0,
            "/alpha",
            "must lie in (0, 1]",
        );
    }
    if let Some(m) = margin {
        ok &= c.require(
            m.is_finite() && (0.0..0.5).contains(&m),
            "/alpha_margin",
            "must lie in [0, 0.5)",
        );
    }
    if let (true, Some(r)) = (ok, reference) {
        let samples = r.end_time() / output_step;
        ok &= c.require(
            samples <= MAX_OUTPUT_SAMPLES,
            "/output_step",
            format!("the response would hold {samples:.0} samples per series; the limit is {MAX_OUTPUT_SAMPLES:.0}"),
        );
    }
    ok.then_some((step, output_step, substeps as usize))
}

/// Map a solver error to a 422 (or 503) pointing at the field a client can change.
fn inversion_error(e: InversionError, budget: &Budget) -> ApiError {
    let poles = |p: &[nalgebra::Complex<f64>]| {
        let list: Vec<String> = p
            .iter()
            .take(12)
            .map(|x| format!("{:.4}{:+.4}i", x.re, x.im))
            .collect();
        let more = if p.len() > 12 {
            format!(" and {} more", p.len() - 12)
        } else {
            String::new()
        };
        format!("{}{more}", list.join(", "))
    };
    let (ptr, message) = match &e {
        InversionError::Model(m) => (model_pointer(m), e.to_string()),
        InversionError::OutputCount { .. } => ("/reference".into(), e.to_string()),
        InversionError::RankDeficientInput => ("/plant/input".into(), e.to_string()),
        InversionError::GammaANotInvertible { .. } => ("/plant/output".into(), e.to_string()),
        InversionError::Unstable { alpha, poles: p } if p.is_empty() => {
            ("/alpha".into(), format!("alpha = {alpha} makes the internal dynamics singular (M_ID not invertible: poles at infinity)"))
        }
        InversionError::Unstable { alpha, poles: p } => {
            ("/alpha".into(), format!("alpha = {alpha} leaves the internal dynamics unstable; unstable poles: {}", poles(p)))
        }
        InversionError::StepTooLarge { step, alpha, poles: p } => (
            "/step".into(),
            format!("RK4 at step {step} s cannot integrate the internal dynamics at alpha = {alpha}; poles out of its stability region: {}", poles(p)),
        ),
        InversionError::NoStableAlpha { .. } => ("/step".into(), e.to_string()),
        InversionError::NoEquilibrium => ("/reference".into(), e.to_string()),
        InversionError::InverseOutput { .. } => ("/reference".into(), e.to_string()),
        InversionError::Diverged { .. } => ("/step".into(), e.to_string()),
        InversionError::Deadline => return ApiError::Deadline { limit_seconds: budget.time_limit.as_secs_f64() },
    };
    ApiError::Invalid(vec![Violation::new(ptr, message)])
}

struct Validated {
    plant: Box<dyn Plant>,
    reference: Box<dyn Reference>,
    settings: Settings,
    substeps: usize,
}

#[allow(clippy::too_many_arguments)]
fn validate(
    plant: &PlantWire,
    reference: &ReferenceWire,
    alpha: Option<f64>,
    alpha_margin: Option<f64>,
    step: f64,
    output_step: Option<f64>,
    mode: ModeWire,
    substeps: Option<u32>,
    c: &mut Check,
) -> Option<Validated> {
    let plant = plant_from_wire(plant, c);
    let reference = reference_from_wire(reference, c);
    let grid = steps_from_wire(
        step,
        output_step,
        substeps,
        alpha,
        alpha_margin,
        reference.as_deref(),
        c,
    );
    if let (Some(p), Some(r)) = (&plant, &reference) {
        if p.inputs() != r.dim() {
            c.fail("/reference", format!("has {} outputs; the plant has {} inputs, and there must be one output per input", r.dim(), p.inputs()));
            return None;
        }
    }
    let (step, output_step, substeps) = grid?;
    let mut settings = Settings::new(step, output_step);
    settings.alpha = alpha;
    settings.alpha_margin = alpha_margin.unwrap_or(0.01);
    settings.mode = match mode {
        ModeWire::Exact => Mode::Exact,
        ModeWire::Benchmark => Mode::Benchmark,
    };
    Some(Validated {
        plant: plant?,
        reference: reference?,
        settings,
        substeps,
    })
}

fn deadline(budget: &Budget) -> Instant {
    Instant::now() + budget.time_limit
}

fn settings_wire(
    ff: &Feedforward,
    settings: &Settings,
    verification_step: f64,
) -> FeedforwardSettings {
    FeedforwardSettings {
        alpha: ff.alpha.alpha,
        alpha_rule: if ff.alpha.automatic {
            "automatic"
        } else {
            "given"
        }
        .into(),
        alpha_margin: settings.alpha_margin,
        alpha_stability_limit: ff.alpha.stability_limit,
        alpha_integrator_limit: ff.alpha.integrator_limit,
        mode: match ff.mode {
            Mode::Exact => ModeWire::Exact,
            Mode::Benchmark => ModeWire::Benchmark,
        },
        step: ff.step,
        output_step: ff.output_step,
        verification_step,
    }
}

fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

fn reference_series(reference: &dyn Reference, t: &[f64]) -> Vec<Vec<f64>> {
    let m = reference.dim();
    let mut out: Vec<Vec<f64>> = (0..m).map(|_| Vec::with_capacity(t.len())).collect();
    let mut kin = vec![crate::motion::Kinematics::default(); m];
    for &ti in t {
        reference.eval(ti, &mut kin);
        for j in 0..m {
            out[j].push(kin[j].p);
        }
    }
    out
}

fn response(
    plant: &dyn Plant,
    reference: &dyn Reference,
    ff: Feedforward,
    v: Verification,
    settings: &Settings,
) -> FeedforwardResponse {
    let len = ff.t.len();
    let mut simulated = v.outputs;
    for s in &mut simulated {
        s.truncate(len);
    }
    FeedforwardResponse {
        outputs: OutputSeries {
            reference: reference_series(reference, &ff.t),
            simulated,
        },
        settings: settings_wire(&ff, settings, v.step),
        partition: PartitionWire {
            q: rows(&ff.q),
            gamma_a: rows(&ff.gamma_a),
            gamma_u: rows(&ff.gamma_u),
        },
        internal_dynamics_poles: ff
            .poles
            .iter()
            .map(|p| ComplexWire { re: p.re, im: p.im })
            .collect(),
        metrics: FeedforwardMetrics {
            max_tracking_error: v.max_tracking_error,
            rms_tracking_error: v.rms_tracking_error,
            residual: v.residual,
            max_contour_error: v.contour.map(|c| c.max),
            rms_contour_error: v.contour.map(|c| c.rms),
        },
        original: plant.as_linear().map(|_| ff.original.clone()),
        t: ff.t,
        forces: ff.forces,
        actuated: ff.actuated,
        unactuated: ff.unactuated,
    }
}

// ---------------------------------------------------------------- endpoints

/// `POST /v1/feedforward`.
pub struct FeedforwardEndpoint;

impl Endpoint for FeedforwardEndpoint {
    const NAME: &'static str = "feedforward";
    type Request = FeedforwardRequest;
    type Response = FeedforwardResponse;

    fn compute(req: FeedforwardRequest, budget: &Budget) -> Result<FeedforwardResponse, ApiError> {
        let mut c = Check::new();
        let v = validate(
            &req.plant,
            &req.reference,
            req.alpha,
            req.alpha_margin,
            req.step,
            req.output_step,
            req.mode,
            req.verification_substeps,
            &mut c,
        );
        c.finish()?;
        let Validated {
            plant,
            reference,
            mut settings,
            substeps,
        } = v.ok_or_else(|| ApiError::Internal("validation passed without a result".into()))?;
        let steps = reference.end_time() / settings.step;
        budget.admit(
            steps * (1.0 + substeps as f64),
            "/step",
            "integration steps",
        )?;
        settings.deadline = Some(deadline(budget));
        let ff = solve(plant.as_ref(), reference.as_ref(), &settings)
            .map_err(|e| inversion_error(e, budget))?;
        let options = SimOptions {
            refinement: substeps,
            deadline: settings.deadline,
            ..SimOptions::default()
        };
        let verification = simulate(plant.as_ref(), reference.as_ref(), &ff, &options)
            .map_err(|e| inversion_error(e, budget))?;
        Ok(response(
            plant.as_ref(),
            reference.as_ref(),
            ff,
            verification,
            &settings,
        ))
    }

    fn csv(r: &FeedforwardResponse) -> Option<String> {
        use std::fmt::Write;
        let mut s =
            String::with_capacity(r.t.len() * 24 * (1 + r.forces.len() * 3 + r.unactuated.len()));
        s.push('t');
        for i in 0..r.forces.len() {
            let _ = write!(s, ",force_{i}");
        }
        for i in 0..r.actuated.len() {
            let _ = write!(s, ",q_a_{i}");
        }
        for i in 0..r.unactuated.len() {
            let _ = write!(s, ",q_u_{i}");
        }
        for i in 0..r.outputs.reference.len() {
            let _ = write!(s, ",y_ref_{i},y_sim_{i}");
        }
        s.push('\n');
        for k in 0..r.t.len() {
            let _ = write!(s, "{}", r.t[k]);
            for series in r.forces.iter().chain(&r.actuated).chain(&r.unactuated) {
                let _ = write!(s, ",{}", series[k]);
            }
            for (a, b) in r.outputs.reference.iter().zip(&r.outputs.simulated) {
                let _ = write!(s, ",{},{}", a[k], b.get(k).copied().unwrap_or(f64::NAN));
            }
            s.push('\n');
        }
        Some(s)
    }

    fn svg(r: &FeedforwardResponse) -> Option<String> {
        let mut outputs = Vec::new();
        let mut errors = Vec::new();
        for (i, (a, b)) in r
            .outputs
            .reference
            .iter()
            .zip(&r.outputs.simulated)
            .enumerate()
        {
            outputs.push(Series::new(
                format!("y{i} desired"),
                r.t.clone(),
                a.clone(),
                Style::Dashed,
            ));
            outputs.push(Series::new(
                format!("y{i} simulated"),
                r.t.clone(),
                b.clone(),
                Style::Line,
            ));
            let e: Vec<f64> = a.iter().zip(b).map(|(x, y)| 1e3 * (y - x)).collect();
            errors.push(Series::new(format!("y{i}"), r.t.clone(), e, Style::Line));
        }
        let forces = r
            .forces
            .iter()
            .enumerate()
            .map(|(i, f)| Series::new(format!("u{i}"), r.t.clone(), f.clone(), Style::Line))
            .collect();
        Some(plot::render(
            &[
                Chart {
                    title: "Outputs (stable-inversion feedforward, open loop)".into(),
                    x_label: "t [s]".into(),
                    y_label: "y".into(),
                    series: outputs,
                    circles: vec![],
                    equal_aspect: false,
                },
                Chart {
                    title: "Tracking error".into(),
                    x_label: "t [s]".into(),
                    y_label: "y - y_des [x 1e-3]".into(),
                    series: errors,
                    circles: vec![],
                    equal_aspect: false,
                },
                Chart {
                    title: "Feedforward forces".into(),
                    x_label: "t [s]".into(),
                    y_label: "u".into(),
                    series: forces,
                    circles: vec![],
                    equal_aspect: false,
                },
            ],
            720.0,
            320.0,
        ))
    }
}

/// `POST /v1/feedforward/robustness`.
pub struct RobustnessEndpoint;

impl Endpoint for RobustnessEndpoint {
    const NAME: &'static str = "feedforward/robustness";
    type Request = RobustnessRequest;
    type Response = RobustnessResponse;

    fn compute(req: RobustnessRequest, budget: &Budget) -> Result<RobustnessResponse, ApiError> {
        let mut c = Check::new();
        let v = validate(
            &req.plant,
            &req.reference,
            req.alpha,
            req.alpha_margin,
            req.step,
            req.output_step,
            req.mode,
            req.verification_substeps,
            &mut c,
        );
        let s = &req.study;
        c.require(
            s.runs >= 1 && s.runs as usize <= MAX_RUNS,
            "/study/runs",
            format!("must be between 1 and {MAX_RUNS}"),
        );
        c.require(
            s.relative_std.is_finite() && (0.0..=0.5).contains(&s.relative_std),
            "/study/relative_std",
            "must lie in [0, 0.5]",
        );
        if let Some([lo, hi]) = s.actuator_bandwidth {
            c.require(
                lo.is_finite() && lo > 0.0 && hi.is_finite() && hi >= lo,
                "/study/actuator_bandwidth",
                "must be [low, high] with 0 < low <= high (Hz)",
            );
        }
        if let (Some(names), Some(v)) = (&s.perturbed_parameters, &v) {
            let known = v.plant.uncertain_parameters();
            if known.is_empty() {
                c.fail(
                    "/study/perturbed_parameters",
                    "this plant's uncertain parameters are not named: omit the field",
                );
            } else if let Some(i) = unknown_parameter(v.plant.as_ref(), names) {
                let list: Vec<&str> = known.iter().map(|p| p.name).collect();
                c.fail(
                    format!("/study/perturbed_parameters/{i}"),
                    format!("unknown parameter; one of {}", list.join(", ")),
                );
            }
        }
        c.finish()?;
        let Validated {
            plant,
            reference,
            mut settings,
            substeps,
        } = v.ok_or_else(|| ApiError::Internal("validation passed without a result".into()))?;
        let substeps = match req.verification_substeps {
            Some(_) => substeps,
            None => verification_refinement(plant.as_ref(), settings.step),
        };
        let steps = reference.end_time() / settings.step;
        budget.admit(
            steps * (1.0 + substeps as f64 * (1.0 + s.runs as f64)),
            "/study/runs",
            "integration steps",
        )?;
        settings.deadline = Some(deadline(budget));
        let ff = solve(plant.as_ref(), reference.as_ref(), &settings)
            .map_err(|e| inversion_error(e, budget))?;
        let study_settings = StudySettings {
            runs: s.runs as usize,
            relative_std: s.relative_std,
            actuator_bandwidth: s.actuator_bandwidth.map(|[lo, hi]| (lo, hi)),
            seed: s.seed,
            refinement: Some(substeps),
            perturbed_parameters: s.perturbed_parameters.clone(),
            deadline: settings.deadline,
        };
        let study: Study = monte_carlo(plant.as_ref(), reference.as_ref(), &ff, &study_settings)
            .map_err(|e| inversion_error(e, budget))?;
        let len = ff.t.len();
        let trim = |v: Vec<Vec<f64>>| {
            v.into_iter()
                .map(|mut s| {
                    s.truncate(len);
                    s
                })
                .collect::<Vec<_>>()
        };
        Ok(RobustnessResponse {
            reference: reference_series(reference.as_ref(), &ff.t),
            band: BandWire {
                lower: trim(study.lower),
                upper: trim(study.upper),
            },
            study: StudyResult {
                runs: s.runs,
                nominal_rms_error: study.nominal_rms,
                mean_rms_error: study.mean_rms,
                max_rms_error: study.max_rms,
                percentiles: study
                    .percentiles
                    .iter()
                    .map(|&(percent, value)| PercentileWire { percent, value })
                    .collect(),
                rms_errors: study.rms,
                perturbed_parameters: study
                    .perturbed_parameters
                    .iter()
                    .map(|p| p.to_string())
                    .collect(),
            },
            settings: settings_wire(&ff, &settings, study.step),
            forces: ff.forces,
            t: ff.t,
        })
    }

    fn csv(r: &RobustnessResponse) -> Option<String> {
        use std::fmt::Write;
        let mut s = String::from("t");
        for i in 0..r.reference.len() {
            let _ = write!(s, ",y_ref_{i},y_lower_{i},y_upper_{i}");
        }
        s.push('\n');
        for k in 0..r.t.len() {
            let _ = write!(s, "{}", r.t[k]);
            for i in 0..r.reference.len() {
                let _ = write!(
                    s,
                    ",{},{},{}",
                    r.reference[i][k], r.band.lower[i][k], r.band.upper[i][k]
                );
            }
            s.push('\n');
        }
        Some(s)
    }

    fn svg(r: &RobustnessResponse) -> Option<String> {
        let mut series = Vec::new();
        for i in 0..r.reference.len() {
            series.push(Series::new(
                format!("y{i} desired"),
                r.t.clone(),
                r.reference[i].clone(),
                Style::Dashed,
            ));
            series.push(Series::new(
                format!("y{i} lowest"),
                r.t.clone(),
                r.band.lower[i].clone(),
                Style::Line,
            ));
            series.push(Series::new(
                format!("y{i} highest"),
                r.t.clone(),
                r.band.upper[i].clone(),
                Style::Line,
            ));
        }
        Some(plot::render(
            &[Chart {
                title: format!(
                    "Monte Carlo band, {} runs (mean RMS error {:.3e})",
                    r.study.runs, r.study.mean_rms_error
                ),
                x_label: "t [s]".into(),
                y_label: "y".into(),
                series,
                circles: vec![],
                equal_aspect: false,
            }],
            720.0,
            400.0,
        ))
    }
}

post_endpoint! {
    /// Stable-inversion feedforward (thesis Chapter 6): forces that make the outputs of an
    /// underactuated, possibly nonminimum-phase plant follow the reference without pre-actuation,
    /// verified by an open-loop simulation of the plant.
    feedforward: FeedforwardEndpoint, "/v1/feedforward", tag "feedforward",
    FeedforwardRequest => FeedforwardResponse,
    ok "The feedforward, verified by simulation",
    invalid "Invalid request (bad matrices, unstable alpha with its poles, ...) or too large"
}

post_endpoint! {
    /// Monte Carlo robustness of a stable-inversion feedforward (thesis Section 6.5.4): the nominal
    /// forces drive perturbed plants, optionally through a first-order actuator lag.
    robustness: RobustnessEndpoint, "/v1/feedforward/robustness", tag "feedforward",
    RobustnessRequest => RobustnessResponse,
    ok "The study",
    invalid "Invalid request or too large"
}
