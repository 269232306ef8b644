//! `POST /v1/receptance/design` and `POST /v1/receptance/analyze`: receptance-designed feedback
//! gains for vibrating systems with delayed measurements (thesis Chapter 3).

// The OpenAPI examples hold the thesis's gain -0.3180, not 1/pi (the lint fires inside derives).
#![allow(clippy::approx_constant)]

use std::fmt::Write;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::{compute, AppState, FormatQuery, Problem};
use crate::api::{ApiError, Budget, Check, Endpoint};
use crate::plot::{self, Chart, Circle, Series, Style};
use crate::receptance::{
    self, Analysis, AnalysisSettings, Delays, DesignSettings, DesignStatus, FrequencyGrid, Gains,
    ImpulseSettings, ModalSystem, NotMetReason, Objective, Plant, ReceptanceError, SearchSettings,
    SecondOrderSystem, SpectrumSettings, Termination, C64,
};

/// Most coordinates a system may have (the spectrum's matrices grow as `(2N (n + 1))^2`).
const MAX_COORDINATES: usize = 20;

// ---------------------------------------------------------------- wire types: request

/// A complex number.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ComplexNumber {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

impl From<ComplexNumber> for C64 {
    fn from(c: ComplexNumber) -> C64 {
        C64::new(c.re, c.im)
    }
}

impl From<C64> for ComplexNumber {
    fn from(c: C64) -> Self {
        ComplexNumber { re: c.re, im: c.im }
    }
}

/// The plant: either its matrices (`mass`, `damping`, `stiffness`, `input`: `M q'' + D q' + K q = B u`,
/// Eq. 50) or its modal model (`poles`, `residues`: `H(s) B = sum rho_k / (s - lambda_k)` over the
/// poles and their conjugates). Only the receptances `H(s) B` enter the design.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "mass": [[4.7364e-3, 2.7733e-4], [2.7733e-4, 1.6855e-4]],
    "damping": [[1.1985e-2, 4.0453e-4], [4.0453e-4, 3.0140e-4]],
    "stiffness": [[0.44579, -0.17717], [-0.17717, 0.19352]],
    "input": [1.0, 0.0]
}))]
pub struct SystemWire {
    /// Mass matrix M (N x N, symmetric positive definite) [kg, kg m^2].
    #[serde(default)]
    pub mass: Option<Vec<Vec<f64>>>,
    /// Damping matrix D (N x N) [N s/m, N m s/rad].
    #[serde(default)]
    pub damping: Option<Vec<Vec<f64>>>,
    /// Stiffness matrix K (N x N) [N/m, N m/rad].
    #[serde(default)]
    pub stiffness: Option<Vec<Vec<f64>>>,
    /// Input column B (N entries; for an underactuated system some are zero).
    #[serde(default)]
    pub input: Option<Vec<f64>>,
    /// Modal model: the open-loop poles [rad/s], each complex one standing for its conjugate pair.
    #[serde(default)]
    pub poles: Option<Vec<ComplexNumber>>,
    /// Modal model: one residue vector of `H(s) B` (N complex entries) per pole; they must sum to
    /// zero (counting the conjugates), as for any second-order system.
    #[serde(default)]
    pub residues: Option<Vec<Vec<ComplexNumber>>>,
}

/// Delays of the measurements (Eq. 51) [s].
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"velocity": 0.04, "displacement": 0.05}))]
pub struct DelaysWire {
    /// `tau_f`: delay of the velocity measurement [s], >= 0.
    #[serde(default)]
    pub velocity: f64,
    /// `tau_g`: delay of the displacement measurement [s], >= 0.
    #[serde(default)]
    pub displacement: f64,
}

/// Gains of `u = f^T q'(t - tau_f) + g^T q(t - tau_g)` (Eq. 51).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"velocity": [-0.0388, -0.0071], "displacement": [0.2311, -0.3180]}))]
pub struct GainsWire {
    /// `f`, one per coordinate [N m s/rad for a torque on an angle].
    pub velocity: Vec<f64>,
    /// `g`, one per coordinate [N m/rad].
    pub displacement: Vec<f64>,
}

impl From<&Gains> for GainsWire {
    fn from(g: &Gains) -> Self {
        GainsWire {
            velocity: g.velocity.iter().copied().collect(),
            displacement: g.displacement.iter().copied().collect(),
        }
    }
}

/// Frequencies on which Ms is required and the Nyquist curve is returned [rad/s].
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"min_frequency": 0.0, "max_frequency": 450.0, "points": 2000}))]
pub struct FrequencyRangeWire {
    /// Lowest frequency [rad/s]; 0 (default) includes the static gain.
    #[serde(default)]
    pub min_frequency: f64,
    /// Highest frequency [rad/s]; default 10 x the largest pole modulus (open-loop or requested).
    #[serde(default)]
    pub max_frequency: Option<f64>,
    /// Samples, logarithmically spaced; default 2000.
    #[serde(default)]
    pub points: Option<usize>,
}

/// What the robust search minimises.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ObjectiveWire {
    /// The smallest change `|k - k0|` from the minimum-norm gains that meets the Ms target (default).
    #[default]
    MinimumGain,
    /// The smallest Ms among the stabilising gains.
    MinimumSensitivity,
    /// Eq. 61 literally: `(min |1 + L| - 1/Ms)^2` without encirclement.
    Thesis,
}

/// Settings of the robust search (seeded differential evolution, then Nelder-Mead).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct SearchWire {
    /// What to minimise; default `minimum_gain`.
    #[serde(default)]
    pub objective: ObjectiveWire,
    /// Population; default max(24, 12 m) for m free parameters.
    #[serde(default)]
    pub population: Option<usize>,
    /// Generations of the global stage; default 100 (as the thesis's GA).
    #[serde(default)]
    pub generations: Option<usize>,
    /// Largest change of the loop gain per null-space direction in the initial population; default 4.
    #[serde(default)]
    pub span: Option<f64>,
    /// Relative spread of the population's objective at which the search stops; default 1e-10.
    #[serde(default)]
    pub tolerance: Option<f64>,
    /// Nelder-Mead iterations of the local stage; default 400.
    #[serde(default)]
    pub local_iterations: Option<usize>,
}

/// Settings of the spectrum (Chebyshev collocation of the infinitesimal generator, then Newton).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct SpectrumWire {
    /// Collocation degree n (n + 1 nodes); default 40.
    #[serde(default)]
    pub collocation_degree: Option<usize>,
    /// Roots reported (one per conjugate pair), rightmost first; default 12.
    #[serde(default)]
    pub max_roots: Option<usize>,
}

/// A design request (the fixed contract of issue 5, extended).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "system": {"mass": [[4.7364e-3, 2.7733e-4], [2.7733e-4, 1.6855e-4]],
               "damping": [[1.1985e-2, 4.0453e-4], [4.0453e-4, 3.0140e-4]],
               "stiffness": [[0.44579, -0.17717], [-0.17717, 0.19352]],
               "input": [1.0, 0.0]},
    "delays": {"velocity": 0.04, "displacement": 0.05},
    "poles": [{"re": -5.0, "im": 38.177}],
    "max_sensitivity": 1.75,
    "seed": 1
}))]
pub struct DesignRequest {
    /// The plant.
    pub system: SystemWire,
    /// Measurement delays; default none.
    #[serde(default)]
    pub delays: DelaysWire,
    /// Poles to assign [rad/s], each standing for its conjugate pair; at most 2N counting conjugates.
    pub poles: Vec<ComplexNumber>,
    /// Target maximum sensitivity Ms > 1 (the Nyquist curve stays outside the circle of radius 1/Ms around -1).
    pub max_sensitivity: f64,
    /// Seed of the search; default 1.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Frequencies of the Ms requirement and of the returned Nyquist curve.
    #[serde(default)]
    pub frequency_range: Option<FrequencyRangeWire>,
    /// Robust search settings.
    #[serde(default)]
    pub search: Option<SearchWire>,
    /// Spectrum settings.
    #[serde(default)]
    pub spectrum: Option<SpectrumWire>,
}

fn default_seed() -> u64 {
    1
}

/// Impulse response settings.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct ImpulseWire {
    /// Simulated time [s]; default 3.
    #[serde(default)]
    pub duration: Option<f64>,
    /// Largest RK4 step [s], reduced to the shortest delay; default 0.001.
    #[serde(default)]
    pub step: Option<f64>,
    /// Size of the input impulse [N m s for a torque]; default 0.001.
    #[serde(default)]
    pub magnitude: Option<f64>,
}

/// An analysis request: the closed loop under given gains.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "system": {"mass": [[4.7364e-3, 2.7733e-4], [2.7733e-4, 1.6855e-4]],
               "damping": [[1.1985e-2, 4.0453e-4], [4.0453e-4, 3.0140e-4]],
               "stiffness": [[0.44579, -0.17717], [-0.17717, 0.19352]],
               "input": [1.0, 0.0]},
    "delays": {"velocity": 0.04, "displacement": 0.05},
    "gains": {"velocity": [-0.0388, -0.0071], "displacement": [0.2311, -0.3180]}
}))]
pub struct AnalyzeRequest {
    /// The plant.
    pub system: SystemWire,
    /// Measurement delays; default none.
    #[serde(default)]
    pub delays: DelaysWire,
    /// The gains f and g.
    pub gains: GainsWire,
    /// Frequencies of Ms and of the returned Nyquist curve.
    #[serde(default)]
    pub frequency_range: Option<FrequencyRangeWire>,
    /// Spectrum settings.
    #[serde(default)]
    pub spectrum: Option<SpectrumWire>,
    /// Impulse response settings (always simulated).
    #[serde(default)]
    pub impulse: Option<ImpulseWire>,
}

// ---------------------------------------------------------------- wire types: response

/// A characteristic root with its modal parameters.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct RootWire {
    /// Real part [1/s].
    pub re: f64,
    /// Imaginary part [rad/s] (>= 0: one per conjugate pair).
    pub im: f64,
    /// `|det Delta(s)|` normalised by Hadamard's bound (0 at an exact root).
    pub residual: f64,
    /// `|s|` [rad/s].
    pub natural_frequency: f64,
    /// `|s| / 2 pi` [Hz].
    pub natural_frequency_hz: f64,
    /// `-Re(s) / |s|`.
    pub damping_ratio: f64,
}

/// A requested pole and how well it is assigned.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct AssignedPoleWire {
    /// Real part [1/s].
    pub re: f64,
    /// Imaginary part [rad/s].
    pub im: f64,
    /// `|1 + L(p)|`, the left-hand side of Eq. 56 at the pole with the designed gains.
    pub residual: f64,
}

/// Nyquist samples of `L(jw)` (columnar) and the encirclement count.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct NyquistWire {
    /// Frequencies [rad/s].
    pub frequency: Vec<f64>,
    /// Re L(jw).
    pub re: Vec<f64>,
    /// Im L(jw).
    pub im: Vec<f64>,
    /// Clockwise encirclements of -1 over the whole frequency axis.
    pub encirclements: i64,
    /// Open-loop poles in the right half-plane (P).
    pub open_loop_unstable_poles: usize,
    /// `Z = P + N`: closed-loop roots in the right half-plane by the Nyquist criterion.
    pub unstable_roots: i64,
    /// Highest frequency traced for the count [rad/s] (|L| < 1/2 beyond).
    pub traced_to_frequency: f64,
}

/// The closed loop under one set of gains.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ClosedLoopWire {
    /// Every reported root in the open left half-plane (and the Nyquist count agrees when `verdicts_agree`).
    pub stable: bool,
    /// Whether the spectrum and the Nyquist count agree.
    pub verdicts_agree: bool,
    /// `1 / min |1 + L(jw)|` over the frequency range.
    pub achieved_max_sensitivity: f64,
    /// Frequency of the sensitivity peak [rad/s].
    pub peak_frequency: f64,
    /// Rightmost roots, primary and latent, rightmost first.
    pub roots: Vec<RootWire>,
}

/// How the robust search went.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SearchReportWire {
    /// Objective minimised.
    pub objective: ObjectiveWire,
    /// Seed used.
    pub seed: u64,
    /// Free parameters `2N - rank G` (0: full assignment, k0 is the only solution).
    pub free_parameters: usize,
    /// `converged`, `max_generations` or `no_freedom`.
    pub termination: String,
    /// Generations run.
    pub generations: usize,
    /// Candidates evaluated.
    pub evaluations: usize,
    /// The best found, `k_r` of Eq. 59 (in the basis `null_space`).
    pub k_r: Vec<f64>,
}

/// Settings used, so that the result can be reproduced.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ReceptanceSettingsWire {
    /// Lowest frequency [rad/s].
    pub min_frequency: f64,
    /// Highest frequency [rad/s].
    pub max_frequency: f64,
    /// Frequency samples.
    pub points: usize,
    /// Collocation degree of the spectrum.
    pub collocation_degree: usize,
    /// Roots reported at most.
    pub max_roots: usize,
    /// Population of the search (design only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub population: Option<usize>,
    /// Generations of the search (design only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub generations: Option<usize>,
    /// Impulse step [s] (analysis only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub impulse_step: Option<f64>,
}

/// A robust design.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct DesignResponse {
    /// `met` or `not_met` (then the best found is returned).
    pub status: String,
    /// Why not met: `not_stabilized`, `max_sensitivity_exceeded` or `verdicts_disagree`.
    pub reason: Option<String>,
    /// The designed gains f and g (Eq. 51).
    pub gains: GainsWire,
    /// The minimum-norm gains k0 of Eq. 57 (they assign the poles, with no robustness).
    pub k0: GainsWire,
    /// Basis of the null space of Eq. 57 (`V` of Eq. 59), one gain vector per column.
    pub null_space: Vec<GainsWire>,
    /// Closed loop with the designed gains is stable.
    pub stable: bool,
    /// Ms achieved by the designed gains.
    pub achieved_max_sensitivity: f64,
    /// The target Ms.
    pub target_max_sensitivity: f64,
    /// Frequency of the sensitivity peak [rad/s].
    pub peak_frequency: f64,
    /// Rightmost roots of the closed loop, primary and latent, rightmost first.
    pub roots: Vec<RootWire>,
    /// The requested poles and the residual of Eq. 56 at each.
    pub assigned_poles: Vec<AssignedPoleWire>,
    /// Open-loop poles, rightmost first.
    pub open_loop_poles: Vec<ComplexNumber>,
    /// The Nyquist curve of the designed loop.
    pub nyquist: NyquistWire,
    /// The closed loop with k0, for comparison.
    pub k0_closed_loop: ClosedLoopWire,
    /// How the search went.
    pub search: SearchReportWire,
    /// Settings used.
    pub settings: ReceptanceSettingsWire,
}

/// The simulated impulse response (columnar).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ImpulseResponseWire {
    /// Time [s].
    pub t: Vec<f64>,
    /// Displacements, one series per coordinate [m or rad].
    pub displacement: Vec<Vec<f64>>,
    /// Control input u(t) [N or N m].
    pub control: Vec<f64>,
}

/// An analysis of given gains.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct AnalyzeResponse {
    /// Closed loop stable (by its spectrum).
    pub stable: bool,
    /// Whether the spectrum and the Nyquist count agree.
    pub verdicts_agree: bool,
    /// Ms of the gains.
    pub achieved_max_sensitivity: f64,
    /// Frequency of the sensitivity peak [rad/s].
    pub peak_frequency: f64,
    /// Rightmost roots, primary and latent, with natural frequency and damping ratio.
    pub roots: Vec<RootWire>,
    /// Open-loop poles, rightmost first.
    pub open_loop_poles: Vec<ComplexNumber>,
    /// The Nyquist curve.
    pub nyquist: NyquistWire,
    /// The impulse response of the delayed closed loop.
    pub impulse_response: ImpulseResponseWire,
    /// Settings used.
    pub settings: ReceptanceSettingsWire,
}

// ---------------------------------------------------------------- validation

fn at(prefix: &str, e: ReceptanceError) -> ApiError {
    use ReceptanceError as E;
    let p = match &e {
        E::Shape { matrix, .. } => format!("/system/{matrix}"),
        E::InputLength { .. } | E::ZeroInput => "/system/input".into(),
        E::NonFinite { what } => match *what {
            "gains" => "/gains".into(),
            "poles" if prefix == "/poles" => "/poles".into(),
            w => format!("/system/{w}"),
        },
        E::MassNotSymmetric { row, col, .. } => format!("/system/mass/{row}/{col}"),
        E::MassNotPositiveDefinite => "/system/mass".into(),
        E::OpenLoopPoleOnImaginaryAxis { .. } => "/system".into(),
        E::ResiduesDoNotSumToZero { .. } => "/system/residues".into(),
        E::ComplexResidueOfRealPole { index } | E::ResidueLength { index, .. } => {
            format!("/system/residues/{index}")
        }
        E::NoModes => "/system/poles".into(),
        E::NegativeDelay { which, .. } => format!("/delays/{which}"),
        E::NoPoles | E::TooManyPoles { .. } | E::NotAssignable { .. } => "/poles".into(),
        E::PoleNotStable { index, .. }
        | E::RepeatedPole { index, .. }
        | E::PoleIsOpenLoopPole { index, .. } => format!("/poles/{index}"),
        E::InvalidMaxSensitivity { .. } => "/max_sensitivity".into(),
        E::GainLength { which, .. } => format!("/gains/{which}"),
        E::Setting { setting, .. } => format!("{prefix}/{setting}"),
        E::Deadline => {
            return ApiError::Deadline {
                limit_seconds: crate::api::DEFAULT_TIME_LIMIT.as_secs_f64(),
            }
        }
    };
    ApiError::invalid(p, e.to_string())
}

fn matrix(rows: &[Vec<f64>]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), rows.first().map_or(0, Vec::len), |i, j| {
        rows[i][j]
    })
}

/// Validate the plant at `/system`.
pub fn plant_from_wire(w: &SystemWire) -> Result<Plant, ApiError> {
    let mut c = Check::new();
    let matrices =
        w.mass.is_some() || w.damping.is_some() || w.stiffness.is_some() || w.input.is_some();
    let modal = w.poles.is_some() || w.residues.is_some();
    if matrices && modal {
        return Err(ApiError::invalid(
            "/system",
            "give either mass, damping, stiffness and input, or poles and residues, not both",
        ));
    }
    if modal {
        let (Some(poles), Some(residues)) = (&w.poles, &w.residues) else {
            let missing = if w.poles.is_none() {
                "poles"
            } else {
                "residues"
            };
            return Err(ApiError::invalid(
                format!("/system/{missing}"),
                "is required for a modal model",
            ));
        };
        c.require(!poles.is_empty(), "/system/poles", "must not be empty");
        c.require(
            poles.len() <= 2 * MAX_COORDINATES,
            "/system/poles",
            format!("must have at most {} poles", 2 * MAX_COORDINATES),
        );
        c.require(
            residues.len() == poles.len(),
            "/system/residues",
            format!("must have one residue vector per pole ({})", poles.len()),
        );
        let n = residues.first().map_or(0, Vec::len);
        c.require(
            (1..=MAX_COORDINATES).contains(&n),
            "/system/residues/0",
            format!("must have between 1 and {MAX_COORDINATES} entries"),
        );
        for (i, p) in poles.iter().enumerate() {
            c.finite(&format!("/system/poles/{i}/re"), p.re);
            c.finite(&format!("/system/poles/{i}/im"), p.im);
        }
        for (i, r) in residues.iter().enumerate() {
            c.require(
                r.len() == n,
                format!("/system/residues/{i}"),
                format!("must have {n} entries"),
            );
            for (j, v) in r.iter().enumerate() {
                c.require(
                    v.re.is_finite() && v.im.is_finite(),
                    format!("/system/residues/{i}/{j}"),
                    "must be finite",
                );
            }
        }
        c.finish()?;
        let sys = ModalSystem::new(
            poles.iter().map(|p| C64::from(*p)).collect(),
            residues
                .iter()
                .map(|r| DVector::from_iterator(r.len(), r.iter().map(|v| C64::from(*v))))
                .collect(),
        )
        .map_err(|e| at("/system", e))?;
        return Plant::modal(sys).map_err(|e| at("/system", e));
    }
    let Some(input) = &w.input else {
        return Err(ApiError::invalid(
            "/system/input",
            "is required (or give a modal model: poles and residues)",
        ));
    };
    let n = input.len();
    c.require(
        (1..=MAX_COORDINATES).contains(&n),
        "/system/input",
        format!("must have between 1 and {MAX_COORDINATES} entries"),
    );
    c.all_finite("/system/input", input);
    for (name, m) in [
        ("mass", &w.mass),
        ("damping", &w.damping),
        ("stiffness", &w.stiffness),
    ] {
        match m {
            Some(m) => {
                c.matrix(&format!("/system/{name}"), m, n, n);
            }
            None => c.fail(format!("/system/{name}"), "is required"),
        }
    }
    c.finish()?;
    let sys = SecondOrderSystem::new(
        matrix(w.mass.as_ref().unwrap()),
        matrix(w.damping.as_ref().unwrap()),
        matrix(w.stiffness.as_ref().unwrap()),
        DVector::from_column_slice(input),
    )
    .map_err(|e| at("/system", e))?;
    Plant::second_order(sys).map_err(|e| at("/system", e))
}

fn delays_from_wire(w: &DelaysWire) -> Result<Delays, ApiError> {
    Delays::new(w.velocity, w.displacement).map_err(|e| at("/delays", e))
}

fn grid_from_wire(w: Option<FrequencyRangeWire>) -> Result<Option<FrequencyGrid>, ApiError> {
    let Some(w) = w else { return Ok(None) };
    Ok(Some(FrequencyGrid {
        min_frequency: w.min_frequency,
        max_frequency: w.max_frequency.unwrap_or(f64::NAN),
        points: w.points.unwrap_or(receptance::DEFAULT_FREQUENCY_POINTS),
    }))
}

/// Fill in a missing `max_frequency` with the default (10 x the largest pole modulus).
fn complete_grid(
    grid: Option<FrequencyGrid>,
    plant: &Plant,
    poles: &[C64],
) -> Result<Option<FrequencyGrid>, ApiError> {
    let Some(mut g) = grid else { return Ok(None) };
    if g.max_frequency.is_nan() {
        let scale = poles
            .iter()
            .map(|p| p.norm())
            .fold(plant.frequency_scale(), f64::max);
        g.max_frequency = receptance::DEFAULT_FREQUENCY_FACTOR * scale;
    }
    g.validate().map_err(|e| at("/frequency_range", e))?;
    Ok(Some(g))
}

fn spectrum_from_wire(w: Option<SpectrumWire>) -> Result<SpectrumSettings, ApiError> {
    let d = SpectrumSettings::default();
    let w = w.unwrap_or_default();
    let s = SpectrumSettings {
        collocation_degree: w.collocation_degree.unwrap_or(d.collocation_degree),
        max_roots: w.max_roots.unwrap_or(d.max_roots),
        ..d
    };
    s.validate().map_err(|e| at("/spectrum", e))?;
    Ok(s)
}

fn roots_wire(a: &Analysis) -> Vec<RootWire> {
    a.roots
        .iter()
        .map(|r| RootWire {
            re: r.value.re,
            im: r.value.im,
            residual: r.residual,
            natural_frequency: r.natural_frequency(),
            natural_frequency_hz: r.natural_frequency() / std::f64::consts::TAU,
            damping_ratio: r.damping_ratio(),
        })
        .collect()
}

fn nyquist_wire(a: &Analysis) -> NyquistWire {
    NyquistWire {
        frequency: a.nyquist.frequencies.clone(),
        re: a.nyquist.values.iter().map(|l| l.re).collect(),
        im: a.nyquist.values.iter().map(|l| l.im).collect(),
        encirclements: a.encirclements,
        open_loop_unstable_poles: a.open_loop_unstable,
        unstable_roots: a.nyquist_unstable_roots,
        traced_to_frequency: a.nyquist_tail_frequency,
    }
}

fn closed_loop_wire(a: &Analysis) -> ClosedLoopWire {
    ClosedLoopWire {
        stable: a.stable,
        verdicts_agree: a.verdicts_agree(),
        achieved_max_sensitivity: a.max_sensitivity,
        peak_frequency: a.peak_frequency,
        roots: roots_wire(a),
    }
}

fn poles_wire(plant: &Plant) -> Vec<ComplexNumber> {
    plant
        .open_loop_poles()
        .iter()
        .map(|p| (*p).into())
        .collect()
}

// ---------------------------------------------------------------- endpoints

/// `POST /v1/receptance/design`.
pub struct DesignEndpoint;

impl Endpoint for DesignEndpoint {
    const NAME: &'static str = "receptance/design";
    type Request = DesignRequest;
    type Response = DesignResponse;

    fn compute(req: DesignRequest, budget: &Budget) -> Result<DesignResponse, ApiError> {
        let plant = plant_from_wire(&req.system)?;
        let delays = delays_from_wire(&req.delays)?;
        let mut c = Check::new();
        for (i, p) in req.poles.iter().enumerate() {
            c.finite(&format!("/poles/{i}/re"), p.re);
            c.finite(&format!("/poles/{i}/im"), p.im);
        }
        c.require(
            req.max_sensitivity.is_finite() && req.max_sensitivity > 1.0,
            "/max_sensitivity",
            "must be greater than 1",
        );
        c.finish()?;
        let poles: Vec<C64> = req.poles.iter().map(|p| C64::from(*p)).collect();
        let grid = complete_grid(grid_from_wire(req.frequency_range)?, &plant, &poles)?;
        let spectrum = spectrum_from_wire(req.spectrum)?;
        let sw = req.search.unwrap_or_default();
        let d = SearchSettings::default();
        let search = SearchSettings {
            objective: match sw.objective {
                ObjectiveWire::MinimumGain => Objective::MinimumGain,
                ObjectiveWire::MinimumSensitivity => Objective::MinimumSensitivity,
                ObjectiveWire::Thesis => Objective::Thesis,
            },
            seed: req.seed,
            population: sw.population.unwrap_or(d.population),
            generations: sw.generations.unwrap_or(d.generations),
            span: sw.span.unwrap_or(d.span),
            tolerance: sw.tolerance.unwrap_or(d.tolerance),
            local_iterations: sw.local_iterations.unwrap_or(d.local_iterations),
        };
        search.validate().map_err(|e| at("/search", e))?;
        let population = if search.population == 0 {
            24.max(12 * 2 * plant.coordinates())
        } else {
            search.population
        };
        budget.admit(
            (population * search.generations.max(1)) as f64,
            "/search/generations",
            "candidate evaluations",
        )?;
        let settings = DesignSettings {
            max_sensitivity: req.max_sensitivity,
            grid,
            search,
            spectrum,
        };
        let stop = || budget.check().is_err();
        let d =
            receptance::design(&plant, &poles, delays, &settings, &stop).map_err(|e| match e {
                ReceptanceError::Deadline => budget.check().err().unwrap_or(ApiError::Deadline {
                    limit_seconds: budget.time_limit.as_secs_f64(),
                }),
                e => at("/poles", e),
            })?;
        let grid = d.analysis.grid;
        Ok(DesignResponse {
            status: match d.status {
                DesignStatus::Met => "met",
                DesignStatus::NotMet => "not_met",
            }
            .into(),
            reason: d.reason.map(|r| {
                match r {
                    NotMetReason::NotStabilized => "not_stabilized",
                    NotMetReason::MaxSensitivityExceeded => "max_sensitivity_exceeded",
                    NotMetReason::VerdictsDisagree => "verdicts_disagree",
                }
                .into()
            }),
            gains: (&d.gains).into(),
            k0: (&d.placement.k0_gains()).into(),
            null_space: d
                .placement
                .null_space
                .column_iter()
                .map(|v| (&Gains::from_stacked(&v.into_owned())).into())
                .collect(),
            stable: d.analysis.stable,
            achieved_max_sensitivity: d.analysis.max_sensitivity,
            target_max_sensitivity: d.target_max_sensitivity,
            peak_frequency: d.analysis.peak_frequency,
            roots: roots_wire(&d.analysis),
            assigned_poles: d
                .placement
                .poles
                .iter()
                .zip(&d.assigned_residuals)
                .map(|(p, r)| AssignedPoleWire {
                    re: p.re,
                    im: p.im,
                    residual: *r,
                })
                .collect(),
            open_loop_poles: poles_wire(&plant),
            nyquist: nyquist_wire(&d.analysis),
            k0_closed_loop: closed_loop_wire(&d.k0_analysis),
            search: SearchReportWire {
                objective: sw.objective,
                seed: req.seed,
                free_parameters: d.placement.freedom(),
                termination: match d.search.termination {
                    Termination::Converged => "converged",
                    Termination::MaxGenerations => "max_generations",
                    Termination::NoFreedom => "no_freedom",
                }
                .into(),
                generations: d.search.generations,
                evaluations: d.search.evaluations,
                k_r: d.search.k_r.iter().copied().collect(),
            },
            settings: ReceptanceSettingsWire {
                min_frequency: grid.min_frequency,
                max_frequency: grid.max_frequency,
                points: grid.points,
                collocation_degree: spectrum.collocation_degree,
                max_roots: spectrum.max_roots,
                population: Some(if search.population == 0 {
                    (12 * d.placement.freedom()).max(24)
                } else {
                    search.population
                }),
                generations: Some(search.generations),
                impulse_step: None,
            },
        })
    }

    fn csv(r: &DesignResponse) -> Option<String> {
        Some(nyquist_csv(&r.nyquist))
    }

    fn svg(r: &DesignResponse) -> Option<String> {
        let mut roots = r.roots.clone();
        roots.retain(|x| x.re.is_finite());
        Some(receptance_svg(
            "Receptance design: Nyquist curve of L(jw)",
            &r.nyquist,
            r.target_max_sensitivity,
            &roots,
            &r.open_loop_poles,
            &r.assigned_poles
                .iter()
                .map(|p| ComplexNumber { re: p.re, im: p.im })
                .collect::<Vec<_>>(),
            None,
        ))
    }
}

/// `POST /v1/receptance/analyze`.
pub struct AnalyzeEndpoint;

impl Endpoint for AnalyzeEndpoint {
    const NAME: &'static str = "receptance/analyze";
    type Request = AnalyzeRequest;
    type Response = AnalyzeResponse;

    fn compute(req: AnalyzeRequest, budget: &Budget) -> Result<AnalyzeResponse, ApiError> {
        let plant = plant_from_wire(&req.system)?;
        let delays = delays_from_wire(&req.delays)?;
        let n = plant.coordinates();
        let mut c = Check::new();
        for (name, v) in [
            ("velocity", &req.gains.velocity),
            ("displacement", &req.gains.displacement),
        ] {
            if c.require(
                v.len() == n,
                format!("/gains/{name}"),
                format!("must have {n} entries (one per coordinate)"),
            ) {
                c.all_finite(&format!("/gains/{name}"), v);
            }
        }
        c.finish()?;
        let gains = Gains {
            velocity: DVector::from_column_slice(&req.gains.velocity),
            displacement: DVector::from_column_slice(&req.gains.displacement),
        };
        let grid = complete_grid(grid_from_wire(req.frequency_range)?, &plant, &[])?;
        let spectrum = spectrum_from_wire(req.spectrum)?;
        let iw = req.impulse.unwrap_or_default();
        let di = ImpulseSettings::default();
        let impulse = ImpulseSettings {
            duration: iw.duration.unwrap_or(di.duration),
            step: iw.step.unwrap_or(di.step),
            magnitude: iw.magnitude.unwrap_or(di.magnitude),
        };
        impulse.validate().map_err(|e| at("/impulse", e))?;
        budget.admit(
            impulse.steps(delays),
            "/impulse/duration",
            "integration steps",
        )?;
        let settings = AnalysisSettings {
            grid,
            spectrum,
            impulse: Some(impulse),
        };
        let a =
            receptance::analyze(&plant, &gains, delays, &settings).map_err(|e| at("/gains", e))?;
        let ir = a.impulse.as_ref().expect("asked for");
        Ok(AnalyzeResponse {
            stable: a.stable,
            verdicts_agree: a.verdicts_agree(),
            achieved_max_sensitivity: a.max_sensitivity,
            peak_frequency: a.peak_frequency,
            roots: roots_wire(&a),
            open_loop_poles: poles_wire(&plant),
            nyquist: nyquist_wire(&a),
            impulse_response: ImpulseResponseWire {
                t: ir.t.clone(),
                displacement: ir.displacement.clone(),
                control: ir.control.clone(),
            },
            settings: ReceptanceSettingsWire {
                min_frequency: a.grid.min_frequency,
                max_frequency: a.grid.max_frequency,
                points: a.grid.points,
                collocation_degree: spectrum.collocation_degree,
                max_roots: spectrum.max_roots,
                population: None,
                generations: None,
                impulse_step: Some(ir.step),
            },
        })
    }

    /// Two tables separated by a blank line: the Nyquist samples, then the impulse response.
    fn csv(r: &AnalyzeResponse) -> Option<String> {
        let mut s = nyquist_csv(&r.nyquist);
        s.push('\n');
        s.push('t');
        for i in 0..r.impulse_response.displacement.len() {
            let _ = write!(s, ",q{}", i + 1);
        }
        s.push_str(",u\n");
        for (k, t) in r.impulse_response.t.iter().enumerate() {
            let _ = write!(s, "{t}");
            for q in &r.impulse_response.displacement {
                let _ = write!(s, ",{}", q[k]);
            }
            let _ = writeln!(s, ",{}", r.impulse_response.control[k]);
        }
        Some(s)
    }

    fn svg(r: &AnalyzeResponse) -> Option<String> {
        Some(receptance_svg(
            "Receptance analysis: Nyquist curve of L(jw)",
            &r.nyquist,
            r.achieved_max_sensitivity,
            &r.roots,
            &r.open_loop_poles,
            &[],
            Some(&r.impulse_response),
        ))
    }
}

/// CSV of the Nyquist samples: `frequency,re,im,distance` (distance = |1 + L|).
pub fn nyquist_csv(n: &NyquistWire) -> String {
    let mut s = String::with_capacity(64 * n.frequency.len());
    s.push_str("frequency,re,im,distance\n");
    for i in 0..n.frequency.len() {
        let d = ((n.re[i] + 1.0).powi(2) + n.im[i].powi(2)).sqrt();
        let _ = writeln!(s, "{},{},{},{}", n.frequency[i], n.re[i], n.im[i], d);
    }
    s
}

fn with_conjugates(v: &[(f64, f64)]) -> (Vec<f64>, Vec<f64>) {
    let mut x = Vec::with_capacity(2 * v.len());
    let mut y = Vec::with_capacity(2 * v.len());
    for (re, im) in v {
        x.push(*re);
        y.push(*im);
        if *im != 0.0 {
            x.push(*re);
            y.push(-im);
        }
    }
    (x, y)
}

/// SVG: the Nyquist plot with the Ms circle, the pole map, and (analysis) the impulse response.
fn receptance_svg(
    title: &str,
    n: &NyquistWire,
    ms: f64,
    roots: &[RootWire],
    open_loop: &[ComplexNumber],
    assigned: &[ComplexNumber],
    impulse: Option<&ImpulseResponseWire>,
) -> String {
    // The curve near -1 is what matters: clip the samples to a window around the unit circle.
    let keep: Vec<usize> = (0..n.re.len())
        .filter(|&i| n.re[i].abs() <= 4.0 && n.im[i].abs() <= 4.0)
        .collect();
    let re: Vec<f64> = keep.iter().map(|&i| n.re[i]).collect();
    let im: Vec<f64> = keep.iter().map(|&i| n.im[i]).collect();
    let im_neg: Vec<f64> = im.iter().map(|v| -v).collect();
    let mut charts = vec![Chart {
        title: title.into(),
        x_label: "Re L".into(),
        y_label: "Im L".into(),
        series: vec![
            Series::new("L(jw), w > 0", re.clone(), im, Style::Line),
            Series::new("L(jw), w < 0", re, im_neg, Style::Dashed),
            Series::new("-1", vec![-1.0], vec![0.0], Style::Points),
        ],
        circles: if ms.is_finite() && ms > 0.0 {
            vec![Circle {
                center: [-1.0, 0.0],
                radius: 1.0 / ms,
            }]
        } else {
            vec![]
        },
        equal_aspect: true,
    }];
    let (rx, ry) = with_conjugates(&roots.iter().map(|r| (r.re, r.im)).collect::<Vec<_>>());
    let (ox, oy) = with_conjugates(
        &open_loop
            .iter()
            .filter(|p| p.im >= 0.0)
            .map(|p| (p.re, p.im))
            .collect::<Vec<_>>(),
    );
    let mut series = vec![
        Series::new("closed-loop roots", rx, ry, Style::Points),
        Series::new("open-loop poles", ox, oy, Style::Points),
    ];
    if !assigned.is_empty() {
        let (ax, ay) = with_conjugates(&assigned.iter().map(|p| (p.re, p.im)).collect::<Vec<_>>());
        series.push(Series::new("assigned poles", ax, ay, Style::Points));
    }
    charts.push(Chart {
        title: "Pole map".into(),
        x_label: "Re s [1/s]".into(),
        y_label: "Im s [rad/s]".into(),
        series,
        circles: vec![],
        equal_aspect: false,
    });
    if let Some(ir) = impulse {
        charts.push(Chart {
            title: "Impulse response".into(),
            x_label: "t [s]".into(),
            y_label: "q".into(),
            series: ir
                .displacement
                .iter()
                .enumerate()
                .map(|(i, q)| {
                    Series::new(format!("q{}", i + 1), ir.t.clone(), q.clone(), Style::Line)
                })
                .collect(),
            circles: vec![],
            equal_aspect: false,
        });
    }
    plot::render(&charts, 720.0, 480.0)
}

post_endpoint! {
    /// Design robust receptance gains for a delayed system (thesis Chapter 3).
    ///
    /// Assigns the requested poles exactly (Eq. 57, minimum-norm `k0` plus the null space `V`), then
    /// searches `k = k0 + V k_r` (Eq. 61) so that the Nyquist curve of the loop gain stays outside the
    /// circle of radius 1/Ms around -1 without encircling it. The verdict is certified by the rightmost
    /// roots of the delayed closed loop (Chebyshev collocation of the infinitesimal generator, refined
    /// by Newton). An unreachable target is `status: not_met` with the best gains found.
    /// `Accept: text/csv` gives the Nyquist samples; `image/svg+xml` the Nyquist plot and the pole map.
    design: DesignEndpoint, "/v1/receptance/design", tag "receptance",
    DesignRequest => DesignResponse,
    ok "The design (met or not met), verified",
    invalid "Invalid request, or too large to compute"
}

post_endpoint! {
    /// Analyse the delayed closed loop under given gains (thesis Chapter 3, Figures 16-22).
    ///
    /// Returns the rightmost roots with natural frequency and damping ratio, the achieved Ms, the
    /// Nyquist curve and encirclement count, and the impulse response of the delay equation integrated
    /// with its history. `Accept: text/csv` gives the Nyquist samples and, after a blank line, the
    /// impulse response; `image/svg+xml` the Nyquist plot, the pole map and the impulse response.
    analyze: AnalyzeEndpoint, "/v1/receptance/analyze", tag "receptance",
    AnalyzeRequest => AnalyzeResponse,
    ok "The analysis",
    invalid "Invalid request, or too large to compute"
}
