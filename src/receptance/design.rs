//! The two computations offered: a robust design (placement, search, verification) and the
//! analysis of given gains (roots, Ms, Nyquist, impulse response).

use super::model::Plant;
use super::nyquist::{encirclements, max_sensitivity, FrequencyGrid, LoopGain, NyquistCurve};
use super::placement::{characteristic_value, ReceptancePlacement};
use super::search::{robust_search, SearchOutcome, SearchSettings};
use super::simulate::{impulse_response, ImpulseResponse, ImpulseSettings};
use super::spectrum::{CharacteristicRoot, DelayEquation, SpectrumSettings};
use super::{Delays, Gains, ReceptanceError, C64};
use crate::cancel::Cancel;

/// Default number of Nyquist samples.
pub const DEFAULT_FREQUENCY_POINTS: usize = 2000;
/// Default upper frequency as a multiple of the largest pole modulus (open-loop or requested).
pub const DEFAULT_FREQUENCY_FACTOR: f64 = 10.0;

/// Settings of [`analyze`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AnalysisSettings {
    /// Frequencies of the Nyquist curve and of Ms; `None`: 0 to 10 x the largest pole modulus, 2000 points.
    pub grid: Option<FrequencyGrid>,
    /// Spectrum settings.
    pub spectrum: SpectrumSettings,
    /// Impulse response, if wanted.
    pub impulse: Option<ImpulseSettings>,
}

/// Settings of [`design`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesignSettings {
    /// Target maximum sensitivity `Ms > 1`.
    pub max_sensitivity: f64,
    /// Frequencies on which Ms is required (see [`AnalysisSettings::grid`]).
    pub grid: Option<FrequencyGrid>,
    /// Robust search settings.
    pub search: SearchSettings,
    /// Spectrum settings.
    pub spectrum: SpectrumSettings,
}

impl DesignSettings {
    /// Default settings for a target Ms.
    pub fn new(max_sensitivity: f64) -> Self {
        DesignSettings {
            max_sensitivity,
            grid: None,
            search: SearchSettings::default(),
            spectrum: SpectrumSettings::default(),
        }
    }
}

/// Everything known about the closed loop under given gains.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// The gains analysed.
    pub gains: Gains,
    /// Rightmost characteristic roots (one per conjugate pair), rightmost first.
    pub roots: Vec<CharacteristicRoot>,
    /// Verdict of the spectrum: every reported root in the open left half-plane.
    pub stable: bool,
    /// `1 / min |1 + L(jw)|` on the grid, sharpened at its minima.
    pub max_sensitivity: f64,
    /// Frequency of the sensitivity peak (rad/s).
    pub peak_frequency: f64,
    /// The Nyquist samples on the grid.
    pub nyquist: NyquistCurve,
    /// The grid used.
    pub grid: FrequencyGrid,
    /// Clockwise encirclements `N` of -1 by `L(jw)` over the whole axis.
    pub encirclements: i64,
    /// Open-loop right-half-plane poles `P`.
    pub open_loop_unstable: usize,
    /// `Z = P + N`: the right-half-plane roots the Nyquist criterion predicts.
    pub nyquist_unstable_roots: i64,
    /// Highest frequency the encirclement count traced (rad/s).
    pub nyquist_tail_frequency: f64,
    /// Impulse response, when asked for.
    pub impulse: Option<ImpulseResponse>,
}

impl Analysis {
    /// Whether the spectrum's verdict and the Nyquist count agree.
    pub fn verdicts_agree(&self) -> bool {
        self.stable == (self.nyquist_unstable_roots == 0)
    }
}

/// Whether a design meets its targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DesignStatus {
    /// Stable (by spectrum and Nyquist) with `Ms <= target`.
    Met,
    /// Not met; the best gains found are returned.
    NotMet,
}

/// Why a design is not met.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NotMetReason {
    /// No stabilising gains were found.
    NotStabilized,
    /// Stable, but the Ms target was not reached.
    MaxSensitivityExceeded,
    /// The spectrum and the Nyquist count disagree (a root near the imaginary axis or beyond the
    /// traced frequencies): no certificate.
    VerdictsDisagree,
}

/// A robust receptance design.
#[derive(Debug, Clone)]
pub struct Design {
    /// The solved Eq. 57 (k0, V).
    pub placement: ReceptancePlacement,
    /// The designed gains.
    pub gains: Gains,
    /// Met or not.
    pub status: DesignStatus,
    /// Why not, when not met.
    pub reason: Option<NotMetReason>,
    /// Target Ms.
    pub target_max_sensitivity: f64,
    /// The closed loop with the designed gains.
    pub analysis: Analysis,
    /// The closed loop with k0 (for comparison, as the thesis's tables do).
    pub k0_analysis: Analysis,
    /// How the search went.
    pub search: SearchOutcome,
    /// `|1 + L(p)|` (Eq. 56) at each requested pole with the designed gains.
    pub assigned_residuals: Vec<f64>,
}

fn default_grid(plant: &Plant, extra: &[C64]) -> FrequencyGrid {
    let scale = extra
        .iter()
        .map(|p| p.norm())
        .fold(plant.frequency_scale(), f64::max);
    FrequencyGrid {
        min_frequency: 0.0,
        max_frequency: DEFAULT_FREQUENCY_FACTOR * scale,
        points: DEFAULT_FREQUENCY_POINTS,
    }
}

/// Analyse the closed loop of `plant` under `gains`; `cancel` stops the impulse response.
pub fn analyze(
    plant: &Plant,
    gains: &Gains,
    delays: Delays,
    settings: &AnalysisSettings,
    cancel: &Cancel,
) -> Result<Analysis, ReceptanceError> {
    let n = plant.coordinates();
    for (which, v) in [
        ("velocity", &gains.velocity),
        ("displacement", &gains.displacement),
    ] {
        if v.len() != n {
            return Err(ReceptanceError::GainLength {
                which,
                len: v.len(),
                expected: n,
            });
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(ReceptanceError::NonFinite { what: "gains" });
        }
    }
    settings.spectrum.validate()?;
    if let Some(i) = &settings.impulse {
        i.validate()?;
    }
    let grid = settings.grid.unwrap_or_else(|| default_grid(plant, &[]));
    grid.validate()?;
    analyze_on(plant, gains, delays, grid, settings, cancel)
}

fn analyze_on(
    plant: &Plant,
    gains: &Gains,
    delays: Delays,
    grid: FrequencyGrid,
    settings: &AnalysisSettings,
    cancel: &Cancel,
) -> Result<Analysis, ReceptanceError> {
    let lg = LoopGain::new(plant, delays, grid.frequencies());
    let values = lg.eval(&gains.stacked());
    let nyquist = NyquistCurve {
        frequencies: lg.frequencies,
        values,
    };
    let (ms, peak) = max_sensitivity(plant, gains, delays, &nyquist);
    let (n_enc, tail) = encirclements(plant, gains, delays, grid.max_frequency);
    let p = plant.unstable_open_loop_poles();
    let roots =
        DelayEquation::closed_loop(plant, gains, delays).rightmost_roots(&settings.spectrum);
    let stable = roots.first().is_some_and(|r| r.value.re < 0.0);
    let impulse = match settings.impulse {
        Some(s) => Some(impulse_response(plant, gains, delays, &s, cancel)?),
        None => None,
    };
    Ok(Analysis {
        gains: gains.clone(),
        roots,
        stable,
        max_sensitivity: ms,
        peak_frequency: peak,
        nyquist,
        grid,
        encirclements: n_enc,
        open_loop_unstable: p,
        nyquist_unstable_roots: p as i64 + n_enc,
        nyquist_tail_frequency: tail,
        impulse,
    })
}

/// Design robust gains that assign `poles` (each standing for its conjugate pair).
///
/// `cancel` is checked during the search (the design ends with [`ReceptanceError::Stopped`] once
/// it says stop) and told the search's progress.
pub fn design(
    plant: &Plant,
    poles: &[C64],
    delays: Delays,
    settings: &DesignSettings,
    cancel: &Cancel,
) -> Result<Design, ReceptanceError> {
    if !(settings.max_sensitivity.is_finite() && settings.max_sensitivity > 1.0) {
        return Err(ReceptanceError::InvalidMaxSensitivity {
            value: settings.max_sensitivity,
        });
    }
    settings.search.validate()?;
    settings.spectrum.validate()?;
    let placement = ReceptancePlacement::new(plant, poles, delays)?;
    let grid = settings
        .grid
        .unwrap_or_else(|| default_grid(plant, &placement.poles));
    grid.validate()?;
    let target = settings.max_sensitivity;
    let analysis_settings = AnalysisSettings {
        grid: Some(grid),
        spectrum: settings.spectrum,
        impulse: None,
    };
    let k0_analysis = analyze_on(
        plant,
        &placement.k0_gains(),
        delays,
        grid,
        &analysis_settings,
        cancel,
    )?;

    // Search grid: the Ms grid merged with a log grid out to where |L| is small for k0, times 4,
    // which decides the encirclement count.
    let (_, tail) = encirclements(plant, &placement.k0_gains(), delays, grid.max_frequency);
    let winding = FrequencyGrid {
        min_frequency: 0.0,
        max_frequency: 4.0 * tail,
        points: 3000,
    }
    .frequencies();
    let mut freqs: Vec<f64> = grid.frequencies().into_iter().chain(winding).collect();
    freqs.sort_by(f64::total_cmp);
    freqs.dedup();
    let in_range: Vec<bool> = freqs
        .iter()
        .map(|w| *w >= grid.min_frequency && *w <= grid.max_frequency)
        .collect();
    let lg = LoopGain::new(plant, delays, freqs);

    let mut margin = 1e-6;
    let mut attempt = 0;
    loop {
        attempt += 1;
        let inv = (1.0 + margin) / target;
        let search = robust_search(
            &placement,
            &lg,
            &in_range,
            inv,
            plant.unstable_open_loop_poles(),
            &settings.search,
            cancel,
        )?;
        let gains = Gains::from_stacked(&search.k);
        let analysis = analyze_on(plant, &gains, delays, grid, &analysis_settings, cancel)?;
        let ms_ok = analysis.max_sensitivity <= target * (1.0 + 1e-12);
        // The grid missed a sharper dip: demand more and search again.
        if search.feasible && analysis.stable && !ms_ok && attempt < 4 {
            margin += 2.0 * (analysis.max_sensitivity / target - 1.0) + 1e-6;
            continue;
        }
        let (status, reason) = if !analysis.verdicts_agree() {
            (DesignStatus::NotMet, Some(NotMetReason::VerdictsDisagree))
        } else if !analysis.stable {
            (DesignStatus::NotMet, Some(NotMetReason::NotStabilized))
        } else if !ms_ok {
            (
                DesignStatus::NotMet,
                Some(NotMetReason::MaxSensitivityExceeded),
            )
        } else {
            (DesignStatus::Met, None)
        };
        let assigned_residuals = placement
            .poles
            .iter()
            .map(|p| {
                characteristic_value(plant, &gains, delays, *p).map_or(f64::INFINITY, |c| c.norm())
            })
            .collect();
        return Ok(Design {
            placement,
            gains,
            status,
            reason,
            target_max_sensitivity: target,
            analysis,
            k0_analysis,
            search,
            assigned_residuals,
        });
    }
}
