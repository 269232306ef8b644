//! `POST /v1/receptance/design` and `POST /v1/receptance/analyze`: receptance-designed feedback
//! gains for vibrating systems with delayed measurements (thesis Chapter 3).
//!
//! `wire.rs` holds the request and response types, `convert.rs` turns them into validated domain
//! types (and solver errors into JSON pointers), `render.rs` draws CSV and SVG; this file holds the
//! endpoints and builds their responses.

mod convert;
mod render;
mod wire;

pub use wire::*;

use convert::{
    at, check_scale, complete_grid, delays_from_wire, frequency_grid_from_wire, gains_from_wire,
    impulse_from_wire, plant_from_wire, poles_from_wire, search_from_wire, spectrum_from_wire,
};

use super::{compute, AppState, FormatQuery, Problem};
use crate::contract::{violations_of, ApiError, Budget, CsvOptions, Endpoint, Violation};
use crate::http::common::ComplexWire;
use crate::receptance::{
    self, Analysis, AnalysisSettings, DesignSettings, DesignStatus, Gains, NotMetReason,
    ReceptancePlant, Termination,
};

// ---------------------------------------------------------------- responses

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

fn poles_wire(plant: &ReceptancePlant) -> Vec<ComplexWire> {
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

    fn validate(req: &DesignRequest) -> Vec<Violation> {
        // Each part on its own, so that every part's violations are reported together.
        let plant = plant_from_wire(&req.system);
        let states = plant.as_ref().map_or(0, |p| p.states());
        let mut v = violations_of(plant);
        v.extend(violations_of(delays_from_wire(&req.delays)));
        v.extend(violations_of(poles_from_wire(
            &req.poles,
            req.max_sensitivity,
        )));
        v.extend(violations_of(frequency_grid_from_wire(req.frequency_range)));
        v.extend(violations_of(spectrum_from_wire(req.spectrum, states)));
        v.extend(violations_of(search_from_wire(
            &req.search.unwrap_or_default(),
            req.seed,
        )));
        v
    }

    fn compute(req: DesignRequest, budget: &Budget) -> Result<DesignResponse, ApiError> {
        let plant = plant_from_wire(&req.system)?;
        let delays = delays_from_wire(&req.delays)?;
        let poles = poles_from_wire(&req.poles, req.max_sensitivity)?;
        check_scale(&plant, delays, &poles)?;
        let grid = complete_grid(
            frequency_grid_from_wire(req.frequency_range)?,
            &plant,
            &poles,
        )?;
        let spectrum = spectrum_from_wire(req.spectrum, plant.states())?;
        let sw = req.search.unwrap_or_default();
        let search = search_from_wire(&sw, req.seed)?;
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
        let d = receptance::design(&plant, &poles, delays, &settings, budget.cancel())
            .map_err(|e| at("/poles", e))?;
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

    fn csv_with(r: &DesignResponse, options: &CsvOptions) -> Option<String> {
        render::receptance_csv(&r.nyquist, &r.roots, None, options)
    }

    fn svg(r: &DesignResponse) -> Option<String> {
        let mut roots = r.roots.clone();
        roots.retain(|x| x.re.is_finite());
        Some(render::receptance_svg(
            "Receptance design: Nyquist curve of L(jw)",
            &r.nyquist,
            r.target_max_sensitivity,
            "target Ms",
            &roots,
            &r.open_loop_poles,
            &r.assigned_poles
                .iter()
                .map(|p| ComplexWire { re: p.re, im: p.im })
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

    fn validate(req: &AnalyzeRequest) -> Vec<Violation> {
        let plant = plant_from_wire(&req.system);
        let states = plant.as_ref().map_or(0, |p| p.states());
        let mut v = Vec::new();
        if let Ok(p) = &plant {
            v.extend(violations_of(gains_from_wire(&req.gains, p.coordinates())));
        }
        v.splice(0..0, violations_of(plant));
        v.extend(violations_of(delays_from_wire(&req.delays)));
        v.extend(violations_of(frequency_grid_from_wire(req.frequency_range)));
        v.extend(violations_of(spectrum_from_wire(req.spectrum, states)));
        v.extend(violations_of(impulse_from_wire(
            req.impulse.unwrap_or_default(),
        )));
        v
    }

    fn compute(req: AnalyzeRequest, budget: &Budget) -> Result<AnalyzeResponse, ApiError> {
        let plant = plant_from_wire(&req.system)?;
        let delays = delays_from_wire(&req.delays)?;
        let n = plant.coordinates();
        let gains = gains_from_wire(&req.gains, n)?;
        check_scale(&plant, delays, &[])?;
        let grid = complete_grid(frequency_grid_from_wire(req.frequency_range)?, &plant, &[])?;
        let spectrum = spectrum_from_wire(req.spectrum, plant.states())?;
        let impulse = impulse_from_wire(req.impulse.unwrap_or_default())?;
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
        let a = receptance::analyze(&plant, &gains, delays, &settings, budget.cancel())
            .map_err(|e| at("/gains", e))?;
        let ir = a
            .impulse
            .as_ref()
            .ok_or_else(|| ApiError::Internal("the analysis lost its impulse response".into()))?;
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
    fn csv_with(r: &AnalyzeResponse, options: &CsvOptions) -> Option<String> {
        render::receptance_csv(&r.nyquist, &r.roots, Some(&r.impulse_response), options)
    }

    fn svg(r: &AnalyzeResponse) -> Option<String> {
        Some(render::receptance_svg(
            "Receptance analysis: Nyquist curve of L(jw)",
            &r.nyquist,
            r.achieved_max_sensitivity,
            "achieved Ms",
            &r.roots,
            &r.open_loop_poles,
            &[],
            Some(&r.impulse_response),
        ))
    }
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
