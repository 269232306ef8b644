//! Wire types of `POST /v1/shapers` (and the shaper kind and impulse the crane benchmarks reuse).
//! Frequencies are in Hz on the wire and rad/s inside [`crate::shaping`].

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::shaping::ShaperKind;

/// Input shaper family, as Klipper names them (`klippy/extras/shaper_defs.py`); the impulses of
/// every kind equal Klipper's at a 5 % tolerance.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ShaperKindWire {
    /// Zero Vibration (Singer and Seering 1990): 2 impulses, half a damped period.
    Zv,
    /// Zero Vibration and Derivative: 3 impulses, one damped period.
    Zvd,
    /// Klipper's modified ZV: 3 impulses at 0, 3/8 and 3/4 of a damped period,
    /// `K = exp(-0.75 zeta pi / sqrt(1 - zeta^2))`.
    Mzv,
    /// Three-impulse ZV: 3 impulses a third of a damped period apart (equal when undamped);
    /// this shaper was called `mzv` before.
    Zv3,
    /// Extra-Insensitive (Singhose): 3 impulses, vibration at most `tolerance` near the design frequency.
    Ei,
    /// Two-hump EI: 4 impulses, 1.5 periods (`ei2` is accepted too).
    #[serde(rename = "2hump_ei", alias = "ei2")]
    Ei2,
    /// Three-hump EI: 5 impulses, 2 periods (`ei3` is accepted too).
    #[serde(rename = "3hump_ei", alias = "ei3")]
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
            ShaperKindWire::Zv3 => ShaperKind::Zv3,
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
#[schema(example = json!({"frequency_hz": 0.5081, "damping_ratio": 0.00084}))]
pub struct ModeWire {
    /// Undamped natural frequency (Hz); `frequency` is accepted as an alias.
    #[serde(rename = "frequency_hz", alias = "frequency")]
    #[schema(minimum = 0.000001, maximum = 10000)]
    pub frequency: f64,
    /// Damping ratio in [0, 1) (EI: [0, 0.4], 2-hump EI [0, 0.3], 3-hump EI [0, 0.2], Klipper's
    /// ranges); default 0 (Klipper assumes 0.1 for a printer; give it here to match).
    #[serde(default)]
    #[schema(minimum = 0, exclusive_maximum = 1)]
    pub damping_ratio: f64,
}

/// Where to sample the sensitivity curve.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SensitivityWire {
    /// Lowest frequency, as a ratio to the first mode's frequency; default 0.5.
    #[serde(default = "half")]
    #[schema(exclusive_minimum = 0)]
    pub ratio_min: f64,
    /// Highest frequency ratio; default 1.5.
    #[serde(default = "one_and_half")]
    pub ratio_max: f64,
    /// Number of points, 2 to 10000; default 201.
    #[serde(default = "default_points")]
    #[schema(minimum = 2, maximum = 10000)]
    pub points: usize,
    /// Damping ratio of the plant the curve is for; default the first mode's.
    #[serde(default)]
    #[schema(minimum = 0, exclusive_maximum = 1)]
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
#[schema(example = json!({"kind": "zv", "modes": [{"frequency_hz": 0.5081, "damping_ratio": 0.00084}],
                          "sensitivity": {"ratio_min": 0.5, "ratio_max": 1.5, "points": 101}}))]
pub struct ShapersRequest {
    /// Shaper family.
    pub kind: ShaperKindWire,
    /// Modes to cancel (1 to 4); the shapers for each are convolved.
    #[schema(min_items = 1, max_items = 4)]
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
pub struct ShaperImpulse {
    /// Time after the first impulse (s).
    pub time: f64,
    /// Amplitude (the amplitudes sum to one).
    pub amplitude: f64,
}

/// A mode as designed for, with the shaper's residual vibration there.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct DesignedMode {
    /// Natural frequency (Hz).
    #[serde(rename = "frequency_hz")]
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
    /// Frequency (Hz).
    #[serde(rename = "frequency_hz")]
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
    pub impulses: Vec<ShaperImpulse>,
    /// Time of the last impulse: the delay added to a move (s).
    pub duration: f64,
    /// Sensitivity curve.
    pub sensitivity: SensitivityCurveWire,
}
