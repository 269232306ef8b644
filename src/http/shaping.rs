//! Input-shaped benchmarks: `POST /v1/shapers` (design a shaper, with its sensitivity curve),
//! `POST /v1/crane/shape` (a shaped platform command, verified like a plan) and
//! `POST /v1/crane/compare` (the plan, each shaper and the unshaped command side by side: the
//! thesis's Tables 11-14, computed).
//!
//! Frequencies are in Hz on the wire and rad/s inside [`crate::shaping`].

use std::f64::consts::PI;

use nalgebra::{Vector2, Vector4};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::crane::{
    crane_from_wire, grid_from_wire, metrics_wire, reference_from_wire, simulated_at_output,
    verify_positions, CraneWire, ForceSeries, LimitsWire, MetricsWire, PathWire, PlanEndpoint,
    PlanRequest, PlatformSeries, SwingSeries, TimingWire, XySeries, RECONSTRUCTION,
};
use super::{compute, AppState, FormatQuery, Problem};
use crate::api::{ApiError, Budget, Check, Endpoint, Violation};
use crate::model::Crane;
use crate::motion::{Kinematics, Reference};
use crate::planning::Limits;
use crate::plot::{self, Chart, Series, Style};
use crate::shaping::{
    residual_vibration, sensitivity_curve, Mode, ShapedReference, Shaper, ShaperKind, ShapingError,
    DEFAULT_TOLERANCE, MAX_MODES,
};

/// Most points of a sensitivity curve.
const MAX_CURVE_POINTS: usize = 10_000;
/// Highest shaper frequency [Hz]: above it a request is a unit mistake (rad/s for Hz) or not a crane.
const MAX_FREQUENCY_HZ: f64 = 1.0e4;

// ---------------------------------------------------------------- wire types

/// Input shaper family.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ShaperKindWire {
    /// Zero Vibration (Singer and Seering 1990): 2 impulses, half a damped period.
    Zv,
    /// Zero Vibration and Derivative: 3 impulses, one damped period.
    Zvd,
    /// Modified ZV: 3 impulses a third of a damped period apart.
    Mzv,
    /// Extra-Insensitive (Singhose): 3 impulses, vibration at most `tolerance` near the design frequency.
    Ei,
    /// Two-hump EI: 4 impulses, 1.5 periods.
    Ei2,
    /// Three-hump EI: 5 impulses, 2 periods.
    Ei3,
    /// No shaping: the command itself.
    Unshaped,
}

impl From<ShaperKindWire> for ShaperKind {
    fn from(k: ShaperKindWire) -> ShaperKind {
        match k {
            ShaperKindWire::Zv => ShaperKind::Zv,
            ShaperKindWire::Zvd => ShaperKind::Zvd,
            ShaperKindWire::Mzv => ShaperKind::Mzv,
            ShaperKindWire::Ei => ShaperKind::Ei,
            ShaperKindWire::Ei2 => ShaperKind::Ei2,
            ShaperKindWire::Ei3 => ShaperKind::Ei3,
            ShaperKindWire::Unshaped => ShaperKind::Unshaped,
        }
    }
}

/// A vibration mode to cancel.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"frequency": 0.5081, "damping_ratio": 0.00084}))]
pub struct ModeWire {
    /// Undamped natural frequency [Hz].
    pub frequency: f64,
    /// Damping ratio in [0, 1) (the EI family: [0, 0.3], EI3 [0, 0.2]); default 0.
    #[serde(default)]
    pub damping_ratio: f64,
}

/// Where to sample the sensitivity curve.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SensitivityWire {
    /// Lowest frequency, as a ratio to the first mode's frequency; default 0.5.
    #[serde(default = "half")]
    pub ratio_min: f64,
    /// Highest frequency ratio; default 1.5.
    #[serde(default = "one_and_half")]
    pub ratio_max: f64,
    /// Number of points, 2 to 10000; default 201.
    #[serde(default = "default_points")]
    pub points: usize,
    /// Damping ratio of the plant the curve is for; default the first mode's.
    #[serde(default)]
    pub damping_ratio: Option<f64>,
}

fn half() -> f64 {
    0.5
}
fn one_and_half() -> f64 {
    1.5
}
fn default_points() -> usize {
    201
}

/// `POST /v1/shapers` request: a shaper for one mode, or one per mode convolved (at most 4 modes).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"kind": "zv", "modes": [{"frequency": 0.5081, "damping_ratio": 0.00084}],
                          "sensitivity": {"ratio_min": 0.5, "ratio_max": 1.5, "points": 101}}))]
pub struct ShapersRequest {
    /// Shaper family.
    pub kind: ShaperKindWire,
    /// Modes to cancel (1 to 4); the shapers for each are convolved.
    pub modes: Vec<ModeWire>,
    /// Vibration tolerance of the EI family, a fraction in (0, 0.15]; default 0.05. The damped
    /// EI2 and EI3 fits exist for 0.05 only.
    #[serde(default)]
    pub tolerance: Option<f64>,
    /// Sensitivity curve sampling; defaults as documented.
    #[serde(default)]
    pub sensitivity: Option<SensitivityWire>,
}

/// One impulse.
#[derive(Debug, Clone, Copy, Serialize, ToSchema, PartialEq)]
pub struct ImpulseWire {
    /// Time after the first impulse [s].
    pub time: f64,
    /// Amplitude (the amplitudes sum to one).
    pub amplitude: f64,
}

/// A mode as designed for, with the shaper's residual vibration there.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct DesignedMode {
    /// Natural frequency [Hz].
    pub frequency: f64,
    /// Damping ratio.
    pub damping_ratio: f64,
    /// Residual vibration of the shaper at this mode, percent of the unshaped command's.
    pub residual_vibration_percent: f64,
}

/// Residual vibration against frequency.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SensitivityCurveWire {
    /// Damping ratio of the plant the curve is for.
    pub damping_ratio: f64,
    /// Frequency over the first mode's frequency.
    pub ratio: Vec<f64>,
    /// Frequency [Hz].
    pub frequency: Vec<f64>,
    /// Residual vibration [%] of the unshaped command's.
    pub vibration_percent: Vec<f64>,
}

/// A designed shaper.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ShapersResponse {
    /// Shaper family.
    pub kind: ShaperKindWire,
    /// Tolerance used (EI family), else null.
    pub tolerance: Option<f64>,
    /// The modes, with the residual vibration the shaper leaves at each.
    pub modes: Vec<DesignedMode>,
    /// Impulses in causal form (first at t = 0, amplitudes summing to one).
    pub impulses: Vec<ImpulseWire>,
    /// Time of the last impulse: the delay added to a move [s].
    pub duration: f64,
    /// Sensitivity curve.
    pub sensitivity: SensitivityCurveWire,
}

/// The shaper of a crane benchmark. Frequency and damping default to the crane's linearised
/// pendulum: `omega_n = sqrt(g / h)`, `zeta = c_theta / (2 m h^2 omega_n)`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"kind": "zv"}))]
pub struct ShaperSpecWire {
    /// Shaper family (`unshaped` sends the load reference itself to the platform).
    pub kind: ShaperKindWire,
    /// Design frequency [Hz]; default `sqrt(g / h) / (2 pi)`.
    #[serde(default)]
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
#[schema(example = json!({
    "crane": {"cable_length": 0.9624, "load_mass": 0.2011, "swing_damping": 0.001, "gravity": 9.81},
    "path": {"kind": "circle", "center": [0.0, 0.0], "radius": 0.2, "start_angle": 0.0, "turns": 1.0},
    "timing": {"law": "poly7", "start": 2.0, "duration": 8.0, "hold": 4.0},
    "shaper": {"kind": "zv"},
    "step": 0.001, "output_step": 0.016
}))]
pub struct ShapeRequest {
    /// The crane.
    pub crane: CraneWire,
    /// The load path (shaped per axis and sent to the platform).
    pub path: PathWire,
    /// The timing.
    pub timing: TimingWire,
    /// The shaper.
    pub shaper: ShaperSpecWire,
    /// Sample step of the platform command [s]; default 0.001.
    #[serde(default = "default_step")]
    pub step: f64,
    /// Step of the returned series [s], a whole multiple of `step`; default `step`.
    #[serde(default)]
    pub output_step: Option<f64>,
    /// Platform limits (checked, reported in `metrics`).
    #[serde(default)]
    pub limits: Option<LimitsWire>,
    /// RK4 substeps per `step` of the verification simulation; default 2.
    #[serde(default)]
    pub verification_substeps: Option<u32>,
}

fn default_step() -> f64 {
    0.001
}

/// Settings of a shaped benchmark.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ShapeSettings {
    /// Shaper family.
    pub shaper: ShaperKindWire,
    /// Design frequency [Hz].
    pub frequency: f64,
    /// Design damping ratio.
    pub damping_ratio: f64,
    /// `crane` (the linearised pendulum) or `given`.
    pub design_source: String,
    /// EI-family tolerance used, else null.
    pub tolerance: Option<f64>,
    /// The impulses the load reference was convolved with, per axis.
    pub impulses: Vec<ImpulseWire>,
    /// Delay the shaper adds to the motion (time of its last impulse) [s].
    pub delay: f64,
    /// Sample step of the command [s].
    pub step: f64,
    /// Output step [s].
    pub output_step: f64,
    /// Step of the verification simulation [s].
    pub verification_step: f64,
    /// How the controller is assumed to reconstruct the motion from the points.
    pub reconstruction: String,
    /// End of the returned series [s].
    pub end_time: f64,
}

/// A shaped benchmark: the crane/plan response shape, so that both compare field by field.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ShapeResponse {
    /// Times [s].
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
#[schema(example = json!({
    "crane": {"cable_length": 0.9624, "load_mass": 0.2011, "swing_damping": 0.001, "gravity": 9.81},
    "path": {"kind": "circle", "center": [0.0, 0.0], "radius": 0.2, "start_angle": 0.0, "turns": 1.0},
    "timing": {"law": "poly7", "start": 2.0, "duration": 8.0, "hold": 4.0},
    "shapers": [{"kind": "zv"}, {"kind": "zvd"}],
    "beta": 0.9999, "step": 0.001, "output_step": 0.016
}))]
pub struct CompareRequest {
    /// The crane.
    pub crane: CraneWire,
    /// The load path.
    pub path: PathWire,
    /// The timing.
    pub timing: TimingWire,
    /// Shapers to compare (at most 8); default `[{"kind": "zv"}]`. The unshaped command is always added.
    #[serde(default)]
    pub shapers: Option<Vec<ShaperSpecWire>>,
    /// beta of the plan (see crane/plan); default automatic.
    #[serde(default)]
    pub beta: Option<f64>,
    /// Step [s]; default 0.001.
    #[serde(default = "default_step")]
    pub step: f64,
    /// Output step [s]; default `step`.
    #[serde(default)]
    pub output_step: Option<f64>,
    /// Platform limits.
    #[serde(default)]
    pub limits: Option<LimitsWire>,
    /// Bound on `step |lambda|` for the automatic beta of the plan; default 0.5.
    #[serde(default)]
    pub rk4_margin: Option<f64>,
    /// RK4 substeps per step of the verification simulations; default 2.
    #[serde(default)]
    pub verification_substeps: Option<u32>,
}

/// One method of a comparison.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CompareEntry {
    /// `plan` (stable inversion), a shaper kind, or `unshaped`.
    pub method: String,
    /// Delay the method adds to the motion [s] (0 for the plan and the unshaped command).
    pub delay: f64,
    /// beta of the plan, else null.
    pub beta: Option<f64>,
    /// Impulses of a shaper, else empty.
    pub impulses: Vec<ImpulseWire>,
    /// Verification metrics (as crane/plan and crane/shape report them).
    pub metrics: MetricsWire,
    /// Times of `load_simulated` [s].
    pub t: Vec<f64>,
    /// Simulated load under the method's decimated platform motion.
    pub load_simulated: XySeries,
}

/// The comparison.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CompareResponse {
    /// Times of `load_reference` [s].
    pub t: Vec<f64>,
    /// The load reference.
    pub load_reference: XySeries,
    /// The plan first, then each shaper, then the unshaped command.
    pub methods: Vec<CompareEntry>,
}

// ---------------------------------------------------------------- validation

fn shaping_violation(
    e: &ShapingError,
    mode_ptr: &str,
    tolerance_ptr: &str,
    modes_ptr: &str,
) -> Violation {
    let pointer = match e {
        ShapingError::FrequencyNotPositive { .. } => format!("{mode_ptr}/frequency"),
        ShapingError::DampingOutOfRange { .. } => format!("{mode_ptr}/damping_ratio"),
        ShapingError::ToleranceOutOfRange { .. } | ShapingError::ToleranceNeedsUndamped { .. } => {
            tolerance_ptr.to_string()
        }
        ShapingError::TooManyModes { .. } | ShapingError::NoModes => modes_ptr.to_string(),
    };
    Violation::new(pointer, e.to_string())
}

fn frequency_ok(c: &mut Check, ptr: &str, hz: f64) -> bool {
    c.positive(ptr, hz)
        && c.require(
            hz <= MAX_FREQUENCY_HZ,
            ptr,
            format!("must be at most {MAX_FREQUENCY_HZ} Hz"),
        )
}

/// A validated crane shaper: the shaper and what it was designed for.
struct CraneShaper {
    shaper: Shaper,
    mode: Mode,
    tolerance: Option<f64>,
    source: &'static str,
}

/// Design the shaper of a crane request at `ptr` (e.g. `/shaper`).
fn crane_shaper(
    spec: &ShaperSpecWire,
    crane: &Crane,
    ptr: &str,
    c: &mut Check,
) -> Option<CraneShaper> {
    let kind: ShaperKind = spec.kind.into();
    let mut ok = true;
    if let Some(f) = spec.frequency {
        ok &= frequency_ok(c, &format!("{ptr}/frequency"), f);
    }
    if let Some(z) = spec.damping_ratio {
        ok &= c.finite(&format!("{ptr}/damping_ratio"), z);
    }
    if let Some(v) = spec.tolerance {
        ok &= c.require(
            kind.uses_tolerance(),
            format!("{ptr}/tolerance"),
            format!("is only used by the EI family, not by {}", kind.name()),
        );
        ok &= c.finite(&format!("{ptr}/tolerance"), v);
    }
    if !ok {
        return None;
    }
    let mode = Mode::new(
        spec.frequency
            .map_or(crane.natural_frequency(), |f| 2.0 * PI * f),
        spec.damping_ratio.unwrap_or(crane.damping_ratio()),
    );
    let source = if spec.frequency.is_none() && spec.damping_ratio.is_none() {
        "crane"
    } else {
        "given"
    };
    let tolerance = kind
        .uses_tolerance()
        .then(|| spec.tolerance.unwrap_or(DEFAULT_TOLERANCE));
    match Shaper::design(kind, mode, tolerance.unwrap_or(DEFAULT_TOLERANCE)) {
        Ok(shaper) => Some(CraneShaper {
            shaper,
            mode,
            tolerance,
            source,
        }),
        Err(e) => {
            let mut v = shaping_violation(&e, ptr, &format!("{ptr}/tolerance"), ptr);
            if spec.frequency.is_none() && matches!(e, ShapingError::FrequencyNotPositive { .. }) {
                v.pointer = "/crane/cable_length".into();
            }
            if spec.damping_ratio.is_none() && matches!(e, ShapingError::DampingOutOfRange { .. }) {
                v.pointer = "/crane/swing_damping".into();
                v.message = format!("{} (the default design damping, c_theta / (2 m h^2 omega_n) = {:.4}; give shaper.damping_ratio to override)", v.message, mode.damping_ratio);
            }
            c.fail(v.pointer, v.message);
            None
        }
    }
}

fn impulses_wire(s: &Shaper) -> Vec<ImpulseWire> {
    s.impulses()
        .iter()
        .map(|i| ImpulseWire {
            time: i.time,
            amplitude: i.amplitude,
        })
        .collect()
}

/// The unshaped load reference, but "in motion" until the shaped command ends: the residual is
/// measured once the platform has stopped.
struct MotionUntil<'a> {
    inner: &'a dyn Reference,
    motion_end: f64,
}

impl Reference for MotionUntil<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn motion_end(&self) -> f64 {
        self.motion_end
    }
    fn end_time(&self) -> f64 {
        self.inner.end_time()
    }
    fn eval(&self, t: f64, out: &mut [Kinematics]) {
        self.inner.eval(t, out)
    }
}

// ---------------------------------------------------------------- endpoints

/// `POST /v1/shapers`.
pub struct ShapersEndpoint;

impl Endpoint for ShapersEndpoint {
    const NAME: &'static str = "shapers";
    type Request = ShapersRequest;
    type Response = ShapersResponse;

    fn compute(req: ShapersRequest, _budget: &Budget) -> Result<ShapersResponse, ApiError> {
        let mut c = Check::new();
        let kind: ShaperKind = req.kind.into();
        c.require(!req.modes.is_empty(), "/modes", "needs at least one mode");
        c.require(
            req.modes.len() <= MAX_MODES,
            "/modes",
            format!(
                "{} modes given; at most {MAX_MODES} are supported",
                req.modes.len()
            ),
        );
        if let Some(v) = req.tolerance {
            c.require(
                kind.uses_tolerance(),
                "/tolerance",
                format!("is only used by the EI family, not by {}", kind.name()),
            );
            c.finite("/tolerance", v);
        }
        let sens = req.sensitivity.unwrap_or(SensitivityWire {
            ratio_min: 0.5,
            ratio_max: 1.5,
            points: 201,
            damping_ratio: None,
        });
        c.positive("/sensitivity/ratio_min", sens.ratio_min);
        c.require(
            sens.ratio_max.is_finite() && sens.ratio_max > sens.ratio_min,
            "/sensitivity/ratio_max",
            "must be finite and larger than ratio_min",
        );
        c.require(
            (2..=MAX_CURVE_POINTS).contains(&sens.points),
            "/sensitivity/points",
            format!("must be between 2 and {MAX_CURVE_POINTS}"),
        );
        if let Some(z) = sens.damping_ratio {
            c.require(
                z.is_finite() && (0.0..1.0).contains(&z),
                "/sensitivity/damping_ratio",
                "must lie in [0, 1)",
            );
        }
        let tolerance = req.tolerance.unwrap_or(DEFAULT_TOLERANCE);
        let mut shaper = Shaper::unshaped();
        let mut modes = Vec::with_capacity(req.modes.len());
        if c.is_ok() {
            for (i, m) in req.modes.iter().enumerate() {
                let ptr = format!("/modes/{i}");
                if !(frequency_ok(&mut c, &format!("{ptr}/frequency"), m.frequency)
                    & c.finite(&format!("{ptr}/damping_ratio"), m.damping_ratio))
                {
                    continue;
                }
                let mode = Mode::new(2.0 * PI * m.frequency, m.damping_ratio);
                match Shaper::design(kind, mode, tolerance) {
                    Ok(s) => {
                        shaper = shaper.convolve(&s);
                        modes.push(mode);
                    }
                    Err(e) => {
                        let v = shaping_violation(&e, &ptr, "/tolerance", "/modes");
                        c.fail(v.pointer, v.message);
                    }
                }
            }
        }
        c.finish()?;
        let first = modes[0];
        let zeta = sens.damping_ratio.unwrap_or(first.damping_ratio);
        let curve = sensitivity_curve(
            &shaper,
            first.natural_frequency,
            zeta,
            sens.ratio_min,
            sens.ratio_max,
            sens.points,
        )
        .map_err(|e| ApiError::invalid("/sensitivity", e.to_string()))?;
        Ok(ShapersResponse {
            kind: req.kind,
            tolerance: kind.uses_tolerance().then_some(tolerance),
            modes: modes
                .iter()
                .map(|m| DesignedMode {
                    frequency: m.natural_frequency / (2.0 * PI),
                    damping_ratio: m.damping_ratio,
                    residual_vibration_percent: 100.0
                        * residual_vibration(&shaper, m.natural_frequency, m.damping_ratio),
                })
                .collect(),
            impulses: impulses_wire(&shaper),
            duration: shaper.duration(),
            sensitivity: SensitivityCurveWire {
                damping_ratio: zeta,
                ratio: curve.ratio,
                frequency: curve.frequency.iter().map(|w| w / (2.0 * PI)).collect(),
                vibration_percent: curve.vibration_percent,
            },
        })
    }

    fn csv(r: &ShapersResponse) -> Option<String> {
        use std::fmt::Write;
        let s = &r.sensitivity;
        let mut out = String::with_capacity(48 * s.ratio.len() + 64);
        out.push_str("ratio,frequency_hz,vibration_percent\n");
        for i in 0..s.ratio.len() {
            let _ = writeln!(
                out,
                "{},{},{}",
                s.ratio[i], s.frequency[i], s.vibration_percent[i]
            );
        }
        Some(out)
    }

    fn svg(r: &ShapersResponse) -> Option<String> {
        let s = &r.sensitivity;
        let name = ShaperKind::from(r.kind).name().to_uppercase();
        Some(plot::render(
            &[
                Chart {
                    title: format!(
                        "{name} shaper: residual vibration (plant damping {})",
                        s.damping_ratio
                    ),
                    x_label: "frequency / design frequency".into(),
                    y_label: "residual vibration [%]".into(),
                    series: vec![Series::new(
                        name.clone(),
                        s.ratio.clone(),
                        s.vibration_percent.clone(),
                        Style::Line,
                    )],
                    circles: vec![],
                    equal_aspect: false,
                },
                Chart {
                    title: "Impulses".into(),
                    x_label: "t [s]".into(),
                    y_label: "amplitude".into(),
                    series: vec![Series::new(
                        "impulses",
                        r.impulses.iter().map(|i| i.time).collect(),
                        r.impulses.iter().map(|i| i.amplitude).collect(),
                        Style::Points,
                    )],
                    circles: vec![],
                    equal_aspect: false,
                },
            ],
            720.0,
            400.0,
        ))
    }
}

/// `POST /v1/crane/shape`.
pub struct ShapeEndpoint;

impl Endpoint for ShapeEndpoint {
    const NAME: &'static str = "crane/shape";
    type Request = ShapeRequest;
    type Response = ShapeResponse;

    fn compute(req: ShapeRequest, budget: &Budget) -> Result<ShapeResponse, ApiError> {
        let mut c = Check::new();
        let crane = crane_from_wire(&req.crane, "/crane", &mut c);
        let reference = reference_from_wire(&req.path, &req.timing, &mut c);
        let shaper = crane
            .as_ref()
            .and_then(|cr| crane_shaper(&req.shaper, cr, "/shaper", &mut c));
        let lw = req.limits.unwrap_or_default();
        if let Some(v) = lw.platform_speed {
            c.positive("/limits/platform_speed", v);
        }
        if let Some(a) = lw.platform_acceleration {
            c.positive("/limits/platform_acceleration", a);
        }
        let (Some(crane), Some(reference), Some(design)) = (crane, reference, shaper) else {
            return Err(c.finish().err().unwrap_or_else(|| {
                ApiError::Internal("crane/shape validation lost its error".into())
            }));
        };
        let shaped = ShapedReference::new(reference, design.shaper.clone());
        let grid = grid_from_wire(
            req.step,
            req.output_step,
            req.verification_substeps,
            Some(&shaped),
            &mut c,
        );
        c.finish()?;
        let grid = grid.ok_or_else(|| ApiError::Internal("crane/shape grid missing".into()))?;
        let limits = Limits {
            platform_speed: lw.platform_speed,
            platform_acceleration: lw.platform_acceleration,
        };
        budget.admit(
            grid.n_steps as f64 * (1.0 + 2.0 * grid.substeps as f64),
            "/step",
            "integration steps",
        )?;

        // The platform command at `step`: the load reference convolved with the impulses, exactly.
        let n = grid.n_steps + 1;
        let mut platform = [Vec::with_capacity(n), Vec::with_capacity(n)];
        let (mut peak_v, mut peak_a) = (0.0f64, 0.0f64);
        let mut k2 = [Kinematics::default(); 2];
        for k in 0..n {
            shaped.eval(k as f64 * grid.step, &mut k2);
            peak_v = peak_v.max(k2[0].v.hypot(k2[1].v));
            peak_a = peak_a.max(k2[0].a.hypot(k2[1].a));
            platform[0].push(k2[0]);
            platform[1].push(k2[1]);
        }
        let x: Vec<f64> = platform[0].iter().map(|k| k.p).collect();
        let y: Vec<f64> = platform[1].iter().map(|k| k.p).collect();
        let measured = MotionUntil {
            inner: shaped.inner(),
            motion_end: shaped.motion_end(),
        };
        let v = verify_positions(&crane, &measured, &grid, &x, &y, budget)?;

        let r = grid.ratio;
        let stride = grid.ratio * grid.substeps;
        let h_sim = grid.step / grid.substeps as f64;
        let n_out = grid.n_steps / r + 1;
        let theta = &v.simulated.theta;
        let forces = crane.platform.map(|p| {
            // Eq. 153 with the commanded platform motion and the simulated swing (rates by central
            // differences of the simulation at its own step).
            let mut f = ForceSeries {
                x: Vec::with_capacity(n_out),
                y: Vec::with_capacity(n_out),
            };
            let last = theta[0].len() - 1;
            for j in 0..n_out {
                let i = (j * stride).min(last);
                let (im, ip) = (i.saturating_sub(1), (i + 1).min(last));
                let span = (ip - im) as f64 * h_sim;
                let d = |a: &Vec<f64>| (a[ip] - a[im]) / span;
                let dd = |a: &Vec<f64>| {
                    if ip - im == 2 {
                        (a[ip] - 2.0 * a[i] + a[im]) / (h_sim * h_sim)
                    } else {
                        0.0
                    }
                };
                let q_u = Vector2::new(theta[0][i], theta[1][i]);
                let pk = (&platform[0][j * r], &platform[1][j * r]);
                let qd = Vector4::new(pk.0.v, pk.1.v, d(&theta[0]), d(&theta[1]));
                let qdd = Vector4::new(pk.0.a, pk.1.a, dd(&theta[0]), dd(&theta[1]));
                let u = crane.platform_forces(&p, &q_u, &qd, &qdd);
                f.x.push(u[0]);
                f.y.push(u[1]);
            }
            f
        });
        let peak_force = forces.as_ref().map(|f| {
            f.x.iter()
                .zip(&f.y)
                .map(|(a, b)| a.hypot(*b))
                .fold(0.0, f64::max)
        });
        let peaks = (peak_v, peak_a, peak_force);
        let mut lr = [Kinematics::default(); 2];
        let mut load_reference = XySeries {
            x: Vec::with_capacity(n_out),
            y: Vec::with_capacity(n_out),
        };
        for j in 0..n_out {
            shaped.inner().eval(j as f64 * grid.output_step, &mut lr);
            load_reference.x.push(lr[0].p);
            load_reference.y.push(lr[1].p);
        }
        let dec = |s: &[Kinematics], f: fn(&Kinematics) -> f64| {
            s.iter().step_by(r).map(f).collect::<Vec<f64>>()
        };
        Ok(ShapeResponse {
            t: (0..n_out).map(|k| k as f64 * grid.output_step).collect(),
            platform: PlatformSeries {
                x: dec(&platform[0], |k| k.p),
                y: dec(&platform[1], |k| k.p),
                vx: dec(&platform[0], |k| k.v),
                vy: dec(&platform[1], |k| k.v),
                ax: dec(&platform[0], |k| k.a),
                ay: dec(&platform[1], |k| k.a),
            },
            load_reference,
            load_simulated: simulated_at_output(&v.simulated, &grid),
            swing: SwingSeries {
                theta_x: theta[0].iter().step_by(stride).copied().collect(),
                theta_y: theta[1].iter().step_by(stride).copied().collect(),
            },
            forces,
            settings: ShapeSettings {
                shaper: req.shaper.kind,
                frequency: design.mode.natural_frequency / (2.0 * PI),
                damping_ratio: design.mode.damping_ratio,
                design_source: design.source.into(),
                tolerance: design.tolerance,
                impulses: impulses_wire(&design.shaper),
                delay: design.shaper.duration(),
                step: grid.step,
                output_step: grid.output_step,
                verification_step: h_sim,
                reconstruction: RECONSTRUCTION.into(),
                end_time: grid.end_time,
            },
            metrics: metrics_wire(&v.metrics, peaks, &limits),
            metrics_at_step: metrics_wire(&v.metrics_at_step, peaks, &limits),
        })
    }

    fn csv(r: &ShapeResponse) -> Option<String> {
        use std::fmt::Write;
        let mut s = String::with_capacity(r.t.len() * 160);
        s.push_str("t,platform_x,platform_y,platform_vx,platform_vy,platform_ax,platform_ay,load_ref_x,load_ref_y,load_sim_x,load_sim_y,theta_x,theta_y");
        if r.forces.is_some() {
            s.push_str(",force_x,force_y");
        }
        s.push('\n');
        for i in 0..r.t.len() {
            let p = &r.platform;
            let _ = write!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.t[i],
                p.x[i],
                p.y[i],
                p.vx[i],
                p.vy[i],
                p.ax[i],
                p.ay[i],
                r.load_reference.x[i],
                r.load_reference.y[i],
                r.load_simulated.x[i],
                r.load_simulated.y[i],
                r.swing.theta_x[i],
                r.swing.theta_y[i]
            );
            if let Some(f) = &r.forces {
                let _ = write!(s, ",{},{}", f.x[i], f.y[i]);
            }
            s.push('\n');
        }
        Some(s)
    }

    fn svg(r: &ShapeResponse) -> Option<String> {
        let name = ShaperKind::from(r.settings.shaper).name().to_uppercase();
        Some(super::crane::crane_paths_svg(
            &format!("Crane, {name} shaped command"),
            "platform (shaped)",
            &r.t,
            &r.load_reference,
            &r.platform.x,
            &r.platform.y,
            &r.load_simulated,
        ))
    }
}

/// `POST /v1/crane/compare`.
pub struct CompareEndpoint;

/// Most shapers in one comparison.
const MAX_COMPARED: usize = 8;

fn reprefix(e: ApiError, from: &str, to: &str) -> ApiError {
    let fix = |mut v: Violation| {
        if let Some(rest) = v.pointer.strip_prefix(from) {
            v.pointer = format!("{to}{rest}");
        }
        v
    };
    match e {
        ApiError::Invalid(vs) => ApiError::Invalid(vs.into_iter().map(fix).collect()),
        ApiError::TooLarge(v) => ApiError::TooLarge(fix(v)),
        other => other,
    }
}

impl Endpoint for CompareEndpoint {
    const NAME: &'static str = "crane/compare";
    type Request = CompareRequest;
    type Response = CompareResponse;

    fn compute(req: CompareRequest, budget: &Budget) -> Result<CompareResponse, ApiError> {
        let mut specs = req.shapers.clone().unwrap_or_else(|| {
            vec![ShaperSpecWire {
                kind: ShaperKindWire::Zv,
                frequency: None,
                damping_ratio: None,
                tolerance: None,
            }]
        });
        if specs.len() > MAX_COMPARED {
            return Err(ApiError::invalid(
                "/shapers",
                format!("{} shapers given; at most {MAX_COMPARED}", specs.len()),
            ));
        }
        let explicit = specs.len();
        if !specs.iter().any(|s| s.kind == ShaperKindWire::Unshaped) {
            specs.push(ShaperSpecWire {
                kind: ShaperKindWire::Unshaped,
                frequency: None,
                damping_ratio: None,
                tolerance: None,
            });
        }
        // Validate every shaper before computing anything, so a client sees all its mistakes at once.
        let mut c = Check::new();
        if let Some(crane) = crane_from_wire(&req.crane, "/crane", &mut c) {
            for (i, s) in specs.iter().enumerate().take(explicit) {
                crane_shaper(s, &crane, &format!("/shapers/{i}"), &mut c);
            }
        }
        c.finish()?;
        // Admit the whole comparison: a plan is worth at most a dozen trajectory passes, each
        // shaped command three (sample, verify twice); checked again per method below.
        let probe = {
            let mut c = Check::new();
            let r = reference_from_wire(&req.path, &req.timing, &mut c);
            c.finish()?;
            r.map(|r| r.end_time()).unwrap_or(0.0)
        };
        let substeps = req.verification_substeps.unwrap_or(2).clamp(1, 64) as f64;
        if req.step.is_finite() && req.step > 0.0 {
            let steps = probe / req.step;
            budget.admit(
                steps * (12.0 + 2.0 * substeps + specs.len() as f64 * (1.0 + 2.0 * substeps)),
                "/step",
                "integration steps in all",
            )?;
        }

        let plan = PlanEndpoint::compute(
            PlanRequest {
                crane: req.crane.clone(),
                path: req.path.clone(),
                timing: req.timing.clone(),
                beta: req.beta,
                step: req.step,
                output_step: req.output_step,
                limits: req.limits,
                rk4_margin: req.rk4_margin,
                verification_substeps: req.verification_substeps,
            },
            budget,
        )?;
        let mut methods = vec![CompareEntry {
            method: "plan".into(),
            delay: 0.0,
            beta: Some(plan.settings.beta),
            impulses: vec![],
            metrics: plan.metrics.clone(),
            t: plan.t.clone(),
            load_simulated: plan.load_simulated.clone(),
        }];
        for (i, spec) in specs.iter().enumerate() {
            let shaped = ShapeEndpoint::compute(
                ShapeRequest {
                    crane: req.crane.clone(),
                    path: req.path.clone(),
                    timing: req.timing.clone(),
                    shaper: *spec,
                    step: req.step,
                    output_step: req.output_step,
                    limits: req.limits,
                    verification_substeps: req.verification_substeps,
                },
                budget,
            )
            .map_err(|e| reprefix(e, "/shaper", &format!("/shapers/{i}")))?;
            methods.push(CompareEntry {
                method: ShaperKind::from(spec.kind).name().into(),
                delay: shaped.settings.delay,
                beta: None,
                impulses: shaped.settings.impulses,
                metrics: shaped.metrics,
                t: shaped.t,
                load_simulated: shaped.load_simulated,
            });
        }
        Ok(CompareResponse {
            t: plan.t,
            load_reference: plan.load_reference,
            methods,
        })
    }

    fn csv(r: &CompareResponse) -> Option<String> {
        // One row per method: the metrics side by side, in millimetres as the thesis's tables.
        use std::fmt::Write;
        let mut s = String::from(
            "method,delay_s,rms_tracking_x_mm,rms_tracking_y_mm,max_tracking_mm,rms_contour_mm,max_contour_mm,residual_swing_mm,peak_platform_speed,peak_platform_acceleration\n",
        );
        for m in &r.methods {
            let k = &m.metrics;
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{}",
                m.method,
                m.delay,
                1e3 * k.rms_tracking_error_xy[0],
                1e3 * k.rms_tracking_error_xy[1],
                1e3 * k.max_tracking_error,
                1e3 * k.rms_contour_error,
                1e3 * k.max_contour_error,
                1e3 * k.residual_swing,
                k.peak_platform_speed,
                k.peak_platform_acceleration
            );
        }
        Some(s)
    }

    fn svg(r: &CompareResponse) -> Option<String> {
        let mut series = vec![Series::new(
            "load reference",
            r.load_reference.x.clone(),
            r.load_reference.y.clone(),
            Style::Dashed,
        )];
        for m in &r.methods {
            series.push(Series::new(
                format!("load, {}", m.method),
                m.load_simulated.x.clone(),
                m.load_simulated.y.clone(),
                Style::Line,
            ));
        }
        Some(plot::render(
            &[Chart {
                title: "Crane: simulated load paths by method".into(),
                x_label: "x [m]".into(),
                y_label: "y [m]".into(),
                series,
                circles: vec![],
                equal_aspect: true,
            }],
            720.0,
            640.0,
        ))
    }
}

post_endpoint! {
    /// Design an input shaper (ZV, ZVD, MZV, EI, two- and three-hump EI) for one or more modes.
    ///
    /// Returns the impulses in causal form, the delay they add, the residual vibration left at each
    /// mode and the sensitivity curve (residual vibration against frequency). Frequencies in Hz.
    /// `Accept: text/csv` gives the curve as CSV; `image/svg+xml` a plot of it and of the impulses.
    shapers: ShapersEndpoint, "/v1/shapers", tag "shaping",
    ShapersRequest => ShapersResponse,
    ok "The shaper and its sensitivity curve",
    invalid "Invalid request (frequency, damping or tolerance out of range, unknown shaper, too many modes)"
}

post_endpoint! {
    /// Shaped benchmark for an overhead crane: the load path convolved with an input shaper's impulses.
    ///
    /// Takes the crane/plan request with a `shaper` instead of `beta`; the design frequency and damping
    /// default to the crane's linearised pendulum. The response has the crane/plan shape, with the
    /// impulses and the delay in `settings` and `metrics` from the same verification simulation, so a
    /// plan and its benchmark compare field by field. `unshaped` sends the load reference itself.
    shape: ShapeEndpoint, "/v1/crane/shape", tag "crane",
    ShapeRequest => ShapeResponse,
    ok "The shaped command, verified by simulation",
    invalid "Invalid request, or too large to compute"
}

post_endpoint! {
    /// Compare the stable-inversion plan with input-shaped and unshaped commands (thesis Tables 11-14).
    ///
    /// One crane, one path: the plan, each requested shaper (default ZV) and the unshaped command,
    /// each verified by the same simulation, with their metrics side by side. `Accept: text/csv` gives
    /// the metrics table (mm); `image/svg+xml` the simulated load paths in the plane.
    compare: CompareEndpoint, "/v1/crane/compare", tag "crane",
    CompareRequest => CompareResponse,
    ok "Metrics of every method",
    invalid "Invalid request, or too large to compute"
}
