//! Wire -> validated domain types for the receptance family, and the solver's errors -> JSON
//! pointers.

use nalgebra::{DMatrix, DVector};

use super::wire::*;
use crate::contract::{ApiError, Check};
use crate::http::common::ComplexWire;
use crate::receptance::{
    self, Delays, FrequencyGrid, Gains, ImpulseSettings, ModalSystem, Objective, ReceptanceError,
    ReceptancePlant, SearchSettings, SecondOrderSystem, SpectrumSettings, C64,
};

/// Most coordinates a system may have (the spectrum's matrices grow as `(2N (n + 1))^2`).
pub const MAX_COORDINATES: usize = 20;

/// A receptance error as a 422 at the field a client can change (`prefix` for settings errors),
/// or the 503 of a stopped computation.
pub(super) fn at(prefix: &str, e: ReceptanceError) -> ApiError {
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
        E::OpenLoopPoleOnImaginaryAxis { .. } | E::EigenvaluesFailed => "/system".into(),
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
        // The frequency grid's fields say their unit on the wire.
        E::Setting { setting, .. } => match *setting {
            "min_frequency" | "max_frequency" => format!("{prefix}/{setting}_rad_s"),
            s => format!("{prefix}/{s}"),
        },
        E::DelayTooLong { which, .. } => format!("/delays/{which}"),
        E::FrequencyOutOfScale { .. } | E::ReceptanceNotFinite { .. } => "/system".into(),
        E::NyquistUnresolved { .. } => "/delays".into(),
        E::Stopped(s) => return ApiError::from(*s),
    };
    ApiError::invalid(p, e.to_string())
}

fn matrix(rows: &[Vec<f64>]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), rows.first().map_or(0, Vec::len), |i, j| {
        rows[i][j]
    })
}

/// Validate the plant at `/system`.
pub(crate) fn plant_from_wire(w: &SystemWire) -> Result<ReceptancePlant, ApiError> {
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
        return ReceptancePlant::modal(sys).map_err(|e| at("/system", e));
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
    // Entries beyond this scale overflow `s^2 M + s C + K` at the frequencies the method
    // samples: refuse them before any work, at the entry.
    for (i, v) in input.iter().enumerate() {
        if v.abs() > MAX_ENTRY {
            c.fail(format!("/system/input/{i}"), out_of_scale(*v));
        }
    }
    for (name, m) in [
        ("mass", &w.mass),
        ("damping", &w.damping),
        ("stiffness", &w.stiffness),
    ] {
        for (i, row) in m.iter().flatten().enumerate() {
            for (j, v) in row.iter().enumerate() {
                if v.abs() > MAX_ENTRY {
                    c.fail(format!("/system/{name}/{i}/{j}"), out_of_scale(*v));
                }
            }
        }
    }
    c.finish()?;
    // `finish` has refused a request that lacks any of the three matrices.
    let (Some(mass), Some(damping), Some(stiffness)) = (&w.mass, &w.damping, &w.stiffness) else {
        return Err(ApiError::Internal("a checked system lacks a matrix".into()));
    };
    let sys = SecondOrderSystem::new(
        matrix(mass),
        matrix(damping),
        matrix(stiffness),
        DVector::from_column_slice(input),
    )
    .map_err(|e| at("/system", e))?;
    ReceptancePlant::second_order(sys).map_err(|e| at("/system", e))
}

/// Largest magnitude of an entry of the system's matrices and input (SI units).
pub const MAX_ENTRY: f64 = 1e12;

fn out_of_scale(v: f64) -> String {
    format!(
        "{v:e} is beyond the {MAX_ENTRY:e} that the receptance method is computed at (the \
         frequency response would overflow); express the system in other units"
    )
}

/// Refuse, before any work, a problem whose scale makes the method meaningless: modes faster
/// than [`receptance::MAX_FREQUENCY`], or delays whose phase over the problem's fastest
/// frequency (the plant's modes and the requested poles) exceeds
/// [`receptance::MAX_DELAY_PHASE`].
pub(super) fn check_scale(
    plant: &ReceptancePlant,
    delays: Delays,
    poles: &[C64],
) -> Result<(), ApiError> {
    receptance::check_frequency_scale(plant).map_err(|e| at("/system", e))?;
    let frequency = poles
        .iter()
        .map(|p| p.norm())
        .fold(plant.frequency_scale(), f64::max);
    delays.check_scale(frequency).map_err(|e| at("/delays", e))
}

pub(super) fn delays_from_wire(w: &DelaysWire) -> Result<Delays, ApiError> {
    Delays::new(w.velocity, w.displacement).map_err(|e| at("/delays", e))
}

pub(super) fn frequency_grid_from_wire(
    w: Option<FrequencyRangeWire>,
) -> Result<Option<FrequencyGrid>, ApiError> {
    let Some(w) = w else { return Ok(None) };
    Ok(Some(FrequencyGrid {
        min_frequency: w.min_frequency,
        max_frequency: w.max_frequency.unwrap_or(f64::NAN),
        points: w.points.unwrap_or(receptance::DEFAULT_FREQUENCY_POINTS),
    }))
}

/// Fill in a missing `max_frequency` with the default (10 x the largest pole modulus).
pub(super) fn complete_grid(
    grid: Option<FrequencyGrid>,
    plant: &ReceptancePlant,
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

/// The spectrum's settings for a plant of `states` first-order states.
pub(super) fn spectrum_from_wire(
    w: Option<SpectrumWire>,
    states: usize,
) -> Result<SpectrumSettings, ApiError> {
    let d = SpectrumSettings::default();
    let w = w.unwrap_or_default();
    let s = SpectrumSettings {
        collocation_degree: w.collocation_degree.unwrap_or(d.collocation_degree),
        max_roots: w.max_roots.unwrap_or(d.max_roots),
        ..d
    };
    s.validate().map_err(|e| at("/spectrum", e))?;
    s.check_size(states).map_err(|e| at("/spectrum", e))?;
    Ok(s)
}

/// The requested poles at `/poles` (finite) and the target at `/max_sensitivity` (above 1).
pub(super) fn poles_from_wire(poles: &[ComplexWire], ms: f64) -> Result<Vec<C64>, ApiError> {
    let mut c = Check::new();
    for (i, p) in poles.iter().enumerate() {
        c.finite(&format!("/poles/{i}/re"), p.re);
        c.finite(&format!("/poles/{i}/im"), p.im);
    }
    c.require(
        ms.is_finite() && ms > 1.0,
        "/max_sensitivity",
        "must be greater than 1",
    );
    c.finish()?;
    Ok(poles.iter().map(|p| C64::from(*p)).collect())
}

/// The robust search's settings from `/search` (defaults for what is left out) and the seed.
pub(super) fn search_from_wire(sw: &SearchWire, seed: u64) -> Result<SearchSettings, ApiError> {
    let d = SearchSettings::default();
    let search = SearchSettings {
        objective: match sw.objective {
            ObjectiveWire::MinimumGain => Objective::MinimumGain,
            ObjectiveWire::MinimumSensitivity => Objective::MinimumSensitivity,
            ObjectiveWire::Thesis => Objective::Thesis,
        },
        seed,
        population: sw.population.unwrap_or(d.population),
        generations: sw.generations.unwrap_or(d.generations),
        span: sw.span.unwrap_or(d.span),
        tolerance: sw.tolerance.unwrap_or(d.tolerance),
        local_iterations: sw.local_iterations.unwrap_or(d.local_iterations),
    };
    search.validate().map_err(|e| at("/search", e))?;
    Ok(search)
}

/// The impulse response's settings from `/impulse` (defaults for what is left out).
pub(super) fn impulse_from_wire(iw: ImpulseResponseRequest) -> Result<ImpulseSettings, ApiError> {
    let di = ImpulseSettings::default();
    let impulse = ImpulseSettings {
        duration: iw.duration.unwrap_or(di.duration),
        step: iw.step.unwrap_or(di.step),
        magnitude: iw.magnitude.unwrap_or(di.magnitude),
    };
    impulse.validate().map_err(|e| at("/impulse", e))?;
    Ok(impulse)
}

/// The gains at `/gains`: `n` finite entries each.
pub(super) fn gains_from_wire(w: &GainsWire, n: usize) -> Result<Gains, ApiError> {
    let mut c = Check::new();
    for (name, v) in [("velocity", &w.velocity), ("displacement", &w.displacement)] {
        if c.require(
            v.len() == n,
            format!("/gains/{name}"),
            format!("must have {n} entries (one per coordinate)"),
        ) {
            c.all_finite(&format!("/gains/{name}"), v);
        }
    }
    c.finish()?;
    Ok(Gains {
        velocity: DVector::from_column_slice(&w.velocity),
        displacement: DVector::from_column_slice(&w.displacement),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> SystemWire {
        serde_json::from_value(serde_json::json!({
            "mass": [[4.7364e-3, 2.7733e-4], [2.7733e-4, 1.6855e-4]],
            "damping": [[1.1985e-2, 4.0453e-4], [4.0453e-4, 3.0140e-4]],
            "stiffness": [[0.44579, -0.17717], [-0.17717, 0.19352]],
            "input": [1.0, 0.0]
        }))
        .unwrap()
    }

    fn pointers(e: ApiError) -> Vec<String> {
        match e {
            ApiError::Invalid(v) => v.into_iter().map(|v| v.pointer).collect(),
            other => panic!("expected violations, got {other:?}"),
        }
    }

    #[test]
    fn matrices_and_their_modal_model_give_the_same_poles() {
        let plant = plant_from_wire(&arm()).unwrap();
        assert_eq!(plant.coordinates(), 2);
        // Table 3: -1.197 +/- 7.122j, -1.037 +/- 38.177j.
        let p = plant.open_loop_poles();
        assert!((p[0] - C64::new(-1.037, 38.177)).norm() < 2e-3, "{p:?}");
        assert!((p[2] - C64::new(-1.197, 7.122)).norm() < 2e-3, "{p:?}");
        let modal = ModalSystem::from_second_order(plant.as_second_order().unwrap()).unwrap();
        let wire = SystemWire {
            mass: None,
            damping: None,
            stiffness: None,
            input: None,
            poles: Some(modal.poles().iter().map(|p| (*p).into()).collect()),
            residues: Some(
                modal
                    .residues()
                    .iter()
                    .map(|r| r.iter().map(|v| (*v).into()).collect())
                    .collect(),
            ),
        };
        let from_modal = plant_from_wire(&wire).unwrap();
        for (a, b) in from_modal.open_loop_poles().iter().zip(p) {
            assert!((a - b).norm() < 1e-9 * b.norm(), "{a} vs {b}");
        }
    }

    #[test]
    fn bad_systems_point_at_the_field() {
        let mut w = arm();
        w.mass = Some(vec![vec![1.0, 0.0], vec![0.0, -1.0]]);
        assert_eq!(pointers(plant_from_wire(&w).unwrap_err()), ["/system/mass"]);
        let mut w = arm();
        w.damping = None;
        w.input = Some(vec![1.0, f64::NAN]);
        assert_eq!(
            pointers(plant_from_wire(&w).unwrap_err()),
            ["/system/input/1", "/system/damping"]
        );
        let mut w = arm();
        w.poles = Some(vec![ComplexWire { re: -1.0, im: 1.0 }]);
        assert_eq!(pointers(plant_from_wire(&w).unwrap_err()), ["/system"]);
    }

    #[test]
    fn poles_gains_and_settings_are_checked() {
        let bad = [ComplexWire {
            re: f64::NAN,
            im: 1.0,
        }];
        assert_eq!(
            pointers(poles_from_wire(&bad, 1.0).unwrap_err()),
            ["/poles/0/re", "/max_sensitivity"]
        );
        let w = GainsWire {
            velocity: vec![1.0],
            displacement: vec![1.0, f64::INFINITY],
        };
        assert_eq!(
            pointers(gains_from_wire(&w, 2).unwrap_err()),
            ["/gains/velocity", "/gains/displacement/1"]
        );
        let search = search_from_wire(&SearchWire::default(), 9).unwrap();
        assert_eq!(search.seed, 9);
        assert_eq!(search.generations, SearchSettings::default().generations);
        let impulse = impulse_from_wire(ImpulseResponseRequest {
            duration: Some(-1.0),
            ..Default::default()
        });
        assert_eq!(pointers(impulse.unwrap_err()), ["/impulse/duration"]);
    }

    #[test]
    fn stopped_designs_are_503_not_422() {
        let e = at(
            "/poles",
            ReceptanceError::Stopped(crate::cancel::Stopped::Cancelled),
        );
        assert!(matches!(e, ApiError::Cancelled));
    }
}
