//! `POST /v1/shapers`: design an input shaper for one or more modes, with its sensitivity curve.
//!
//! Frequencies are in Hz on the wire and rad/s inside [`crate::shaping`].

mod convert;
mod render;
pub mod wire;

pub(crate) use convert::{frequency_ok, impulses_wire, shaping_violation};

use std::f64::consts::PI;

use super::{compute, AppState, FormatQuery, Problem};
use crate::contract::{violations_of, ApiError, Budget, Endpoint, Violation};
use crate::shaping::{residual_vibration, sensitivity_curve};
use wire::{DesignedMode, SensitivityCurveWire, ShapersRequest, ShapersResponse};

/// `POST /v1/shapers`.
pub struct ShapersEndpoint;

impl Endpoint for ShapersEndpoint {
    const NAME: &'static str = "shapers";
    type Request = ShapersRequest;
    type Response = ShapersResponse;

    fn validate(req: &ShapersRequest) -> Vec<Violation> {
        violations_of(convert::design_from_wire(req))
    }

    fn compute(req: ShapersRequest, _budget: &Budget) -> Result<ShapersResponse, ApiError> {
        let d = convert::design_from_wire(&req)?;
        let sens = d.sensitivity;
        let first = d.modes[0];
        let zeta = sens.damping_ratio.unwrap_or(first.damping_ratio);
        let curve = sensitivity_curve(
            &d.shaper,
            first.natural_frequency,
            zeta,
            sens.ratio_min,
            sens.ratio_max,
            sens.points,
        )
        .map_err(|e| ApiError::invalid("/sensitivity", e.to_string()))?;
        Ok(ShapersResponse {
            kind: req.kind,
            tolerance: d.kind.uses_tolerance().then_some(d.tolerance),
            modes: d
                .modes
                .iter()
                .map(|m| DesignedMode {
                    frequency: m.natural_frequency / (2.0 * PI),
                    damping_ratio: m.damping_ratio,
                    residual_vibration_percent: 100.0
                        * residual_vibration(&d.shaper, m.natural_frequency, m.damping_ratio),
                })
                .collect(),
            impulses: impulses_wire(&d.shaper),
            duration: d.shaper.duration(),
            sensitivity: SensitivityCurveWire {
                damping_ratio: zeta,
                ratio: curve.ratio,
                frequency: curve.frequency.iter().map(|w| w / (2.0 * PI)).collect(),
                vibration_percent: curve.vibration_percent,
            },
        })
    }

    fn csv_with(r: &ShapersResponse, options: &crate::contract::CsvOptions) -> Option<String> {
        Some(render::shapers_csv(r, options))
    }

    fn svg(r: &ShapersResponse) -> Option<String> {
        Some(render::shapers_svg(r))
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
