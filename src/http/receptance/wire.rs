//! Request and response wire types of the receptance family (serde + OpenAPI schemas).

// The OpenAPI examples hold the thesis's gain -0.3180, not 1/pi (the lint fires inside derives).
#![allow(clippy::approx_constant)]

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::http::common::ComplexWire;
use crate::receptance::Gains;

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
    /// Mass matrix M (N x N, symmetric positive definite) (kg, kg m^2).
    #[serde(default)]
    #[schema(min_items = 1, max_items = 20)]
    pub mass: Option<Vec<Vec<f64>>>,
    /// Damping matrix D (N x N) (N s/m, N m s/rad).
    #[serde(default)]
    pub damping: Option<Vec<Vec<f64>>>,
    /// Stiffness matrix K (N x N) (N/m, N m/rad).
    #[serde(default)]
    pub stiffness: Option<Vec<Vec<f64>>>,
    /// Input column B (N entries; for an underactuated system some are zero).
    #[serde(default)]
    #[schema(min_items = 1, max_items = 20)]
    pub input: Option<Vec<f64>>,
    /// Modal model: the open-loop poles (rad/s), each complex one standing for its conjugate pair.
    #[serde(default)]
    pub poles: Option<Vec<ComplexWire>>,
    /// Modal model: one residue vector of `H(s) B` (N complex entries) per pole; they must sum to
    /// zero (counting the conjugates), as for any second-order system.
    #[serde(default)]
    pub residues: Option<Vec<Vec<ComplexWire>>>,
}

/// Delays of the measurements (Eq. 51) (s).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"velocity": 0.04, "displacement": 0.05}))]
pub struct DelaysWire {
    /// `tau_f`: delay of the velocity measurement (s), >= 0.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub velocity: f64,
    /// `tau_g`: delay of the displacement measurement (s), >= 0.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub displacement: f64,
}

/// Gains of `u = f^T q'(t - tau_f) + g^T q(t - tau_g)` (Eq. 51).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"velocity": [-0.0388, -0.0071], "displacement": [0.2311, -0.3180]}))]
pub struct GainsWire {
    /// `f`, one per coordinate (N m s/rad for a torque on an angle).
    pub velocity: Vec<f64>,
    /// `g`, one per coordinate (N m/rad).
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

/// Frequencies on which Ms is required and the Nyquist curve is returned (rad/s).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"min_frequency_rad_s": 0.0, "max_frequency_rad_s": 450.0, "points": 2000}))]
pub struct FrequencyRangeWire {
    /// Lowest frequency (rad/s); 0 (default) includes the static gain. `min_frequency` is
    /// accepted as an alias.
    #[serde(default, rename = "min_frequency_rad_s", alias = "min_frequency")]
    #[schema(minimum = 0)]
    pub min_frequency: f64,
    /// Highest frequency (rad/s); default 10 x the largest pole modulus (open-loop or requested).
    /// `max_frequency` is accepted as an alias.
    #[serde(default, rename = "max_frequency_rad_s", alias = "max_frequency")]
    #[schema(exclusive_minimum = 0)]
    pub max_frequency: Option<f64>,
    /// Samples, logarithmically spaced; default 2000.
    #[serde(default)]
    #[schema(minimum = 16, maximum = 200000)]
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
    #[schema(maximum = 2000)]
    pub population: Option<usize>,
    /// Generations of the global stage; default 100 (as the thesis's GA).
    #[serde(default)]
    #[schema(maximum = 100000)]
    pub generations: Option<usize>,
    /// Largest change of the loop gain per null-space direction in the initial population; default 4.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub span: Option<f64>,
    /// Relative spread of the population's objective at which the search stops; default 1e-10.
    #[serde(default)]
    #[schema(minimum = 0)]
    pub tolerance: Option<f64>,
    /// Nelder-Mead iterations of the local stage; default 400.
    #[serde(default)]
    #[schema(maximum = 100000)]
    pub local_iterations: Option<usize>,
}

/// Settings of the spectrum (Chebyshev collocation of the infinitesimal generator, then Newton).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct SpectrumWire {
    /// Collocation degree n (n + 1 nodes); default 40.
    #[serde(default)]
    #[schema(minimum = 2, maximum = 200)]
    pub collocation_degree: Option<usize>,
    /// Roots reported (one per conjugate pair), rightmost first; default 12.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 200)]
    pub max_roots: Option<usize>,
}

/// A design request (the fixed contract of issue 5, extended).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DesignRequest {
    /// The plant.
    pub system: SystemWire,
    /// Measurement delays; default none.
    #[serde(default)]
    pub delays: DelaysWire,
    /// Poles to assign (rad/s), each standing for its conjugate pair; at most 2N counting conjugates.
    #[schema(min_items = 1)]
    pub poles: Vec<ComplexWire>,
    /// Target maximum sensitivity Ms > 1 (the Nyquist curve stays outside the circle of radius 1/Ms around -1).
    #[schema(exclusive_minimum = 1)]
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
pub struct ImpulseResponseRequest {
    /// Simulated time (s); default 3.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub duration: Option<f64>,
    /// Largest RK4 step (s), reduced to the shortest delay; default 0.001.
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub step: Option<f64>,
    /// Size of the input impulse (N m s for a torque); default 0.001.
    #[serde(default)]
    pub magnitude: Option<f64>,
}

/// An analysis request: the closed loop under given gains.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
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
    pub impulse: Option<ImpulseResponseRequest>,
}

// ---------------------------------------------------------------- wire types: response

/// A characteristic root with its modal parameters.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct RootWire {
    /// Real part [1/s].
    pub re: f64,
    /// Imaginary part (rad/s) (>= 0: one per conjugate pair).
    pub im: f64,
    /// `|det Delta(s)|` normalised by Hadamard's bound (0 at an exact root).
    pub residual: f64,
    /// `|s|` (rad/s).
    #[serde(rename = "natural_frequency_rad_s")]
    pub natural_frequency: f64,
    /// `|s| / 2 pi` (Hz).
    pub natural_frequency_hz: f64,
    /// `-Re(s) / |s|`.
    pub damping_ratio: f64,
}

/// A requested pole and how well it is assigned.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
pub struct AssignedPoleWire {
    /// Real part [1/s].
    pub re: f64,
    /// Imaginary part (rad/s).
    pub im: f64,
    /// `|1 + L(p)|`, the left-hand side of Eq. 56 at the pole with the designed gains.
    pub residual: f64,
}

/// Nyquist samples of `L(jw)` (columnar) and the encirclement count.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct NyquistWire {
    /// Frequencies (rad/s).
    #[serde(rename = "frequency_rad_s")]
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
    /// Highest frequency traced for the count (rad/s) (|L| < 1/2 beyond).
    #[serde(rename = "traced_to_frequency_rad_s")]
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
    /// Frequency of the sensitivity peak (rad/s).
    #[serde(rename = "peak_frequency_rad_s")]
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
    /// Lowest frequency (rad/s).
    #[serde(rename = "min_frequency_rad_s")]
    pub min_frequency: f64,
    /// Highest frequency (rad/s).
    #[serde(rename = "max_frequency_rad_s")]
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
    /// Impulse step (s) (analysis only).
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
    /// Frequency of the sensitivity peak (rad/s).
    #[serde(rename = "peak_frequency_rad_s")]
    pub peak_frequency: f64,
    /// Rightmost roots of the closed loop, primary and latent, rightmost first.
    pub roots: Vec<RootWire>,
    /// The requested poles and the residual of Eq. 56 at each.
    pub assigned_poles: Vec<AssignedPoleWire>,
    /// Open-loop poles, rightmost first.
    pub open_loop_poles: Vec<ComplexWire>,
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
    /// Time (s).
    pub t: Vec<f64>,
    /// Displacements, one series per coordinate (m or rad).
    pub displacement: Vec<Vec<f64>>,
    /// Control input u(t) (N or N m).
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
    /// Frequency of the sensitivity peak (rad/s).
    #[serde(rename = "peak_frequency_rad_s")]
    pub peak_frequency: f64,
    /// Rightmost roots, primary and latent, with natural frequency and damping ratio.
    pub roots: Vec<RootWire>,
    /// Open-loop poles, rightmost first.
    pub open_loop_poles: Vec<ComplexWire>,
    /// The Nyquist curve.
    pub nyquist: NyquistWire,
    /// The impulse response of the delayed closed loop.
    pub impulse_response: ImpulseResponseWire,
    /// Settings used.
    pub settings: ReceptanceSettingsWire,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_analysis_request_takes_its_defaults() {
        let r: AnalyzeRequest = serde_json::from_value(serde_json::json!({
            "system": {"poles": [{"re": -1.0, "im": 7.0}], "residues": [[{"re": 0.0, "im": -1.0}]]},
            "gains": {"velocity": [0.1], "displacement": [0.2]}
        }))
        .unwrap();
        assert_eq!(r.delays.velocity, 0.0);
        assert!(r.impulse.is_none() && r.frequency_range.is_none());
        assert_eq!(
            crate::receptance::C64::from(r.system.poles.unwrap()[0]),
            crate::receptance::C64::new(-1.0, 7.0)
        );
        let bad = serde_json::json!({"system": {}, "gains": {"velocity": [], "displacement": []},
                                     "impulses": {}});
        assert!(serde_json::from_value::<AnalyzeRequest>(bad).is_err());
    }

    #[test]
    fn gains_go_onto_the_wire_as_two_lists() {
        let g = Gains::from_stacked(&nalgebra::DVector::from_vec(vec![1.0, 2.0, 3.0, 4.0]));
        let w = GainsWire::from(&g);
        assert_eq!(w.velocity, [1.0, 2.0]);
        assert_eq!(w.displacement, [3.0, 4.0]);
    }
}
