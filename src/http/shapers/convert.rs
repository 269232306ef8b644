//! `POST /v1/shapers` request -> validated shaper design, and shaping errors -> JSON pointers.

use std::f64::consts::PI;

use super::wire::{SensitivityWire, ShaperImpulse, ShapersRequest};
use crate::contract::{ApiError, Check, Violation};
use crate::shaping::{Mode, Shaper, ShaperKind, ShapingError, DEFAULT_TOLERANCE, MAX_MODES};

/// Most points of a sensitivity curve.
pub(crate) const MAX_CURVE_POINTS: usize = 10_000;
/// Highest shaper frequency (Hz): above it a request is a unit mistake (rad/s for Hz) or not a crane.
pub(crate) const MAX_FREQUENCY_HZ: f64 = 1.0e4;
/// Lowest shaper frequency (Hz), a period of about 12 days: below it the impulse times overflow
/// (a denormal frequency gives infinite times) and no machine is meant.
pub(crate) const MIN_FREQUENCY_HZ: f64 = 1.0e-6;

/// The pointer of a shaping error: the mode's frequency or damping, the tolerance, or the modes.
pub(crate) fn shaping_violation(
    e: &ShapingError,
    mode_ptr: &str,
    tolerance_ptr: &str,
    modes_ptr: &str,
) -> Violation {
    let pointer = match e {
        ShapingError::FrequencyNotPositive { .. } => format!("{mode_ptr}/frequency_hz"),
        ShapingError::DampingOutOfRange { .. } => format!("{mode_ptr}/damping_ratio"),
        ShapingError::ToleranceOutOfRange { .. } | ShapingError::ToleranceNeedsUndamped { .. } => {
            tolerance_ptr.to_string()
        }
        ShapingError::TooManyModes { .. } | ShapingError::NoModes => modes_ptr.to_string(),
    };
    Violation::new(pointer, e.to_string())
}

pub(crate) fn frequency_ok(c: &mut Check, ptr: &str, hz: f64) -> bool {
    c.positive(ptr, hz)
        && c.require(
            hz <= MAX_FREQUENCY_HZ,
            ptr,
            format!("must be at most {MAX_FREQUENCY_HZ} Hz"),
        )
        && c.require(
            hz >= MIN_FREQUENCY_HZ,
            ptr,
            format!("must be at least {MIN_FREQUENCY_HZ:e} Hz"),
        )
}

/// The impulses of a shaper on the wire.
pub(crate) fn impulses_wire(s: &Shaper) -> Vec<ShaperImpulse> {
    s.impulses()
        .iter()
        .map(|i| ShaperImpulse {
            time: i.time,
            amplitude: i.amplitude,
        })
        .collect()
}

/// A validated `POST /v1/shapers` request: the designed (convolved) shaper and what it is for.
#[derive(Debug, Clone)]
pub(crate) struct ShaperDesign {
    /// The shaper family.
    pub kind: ShaperKind,
    /// The shaper, convolved over the modes.
    pub shaper: Shaper,
    /// The modes (rad/s).
    pub modes: Vec<Mode>,
    /// Tolerance of the EI family.
    pub tolerance: f64,
    /// Where to sample the sensitivity curve.
    pub sensitivity: SensitivityWire,
}

/// Validate a shapers request and design its shaper, with every violation at once.
pub(crate) fn design_from_wire(req: &ShapersRequest) -> Result<ShaperDesign, ApiError> {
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
            if !(frequency_ok(&mut c, &format!("{ptr}/frequency_hz"), m.frequency)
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
    if modes.is_empty() {
        return Err(ApiError::invalid("/modes", "needs at least one mode"));
    }
    Ok(ShaperDesign {
        kind,
        shaper,
        modes,
        tolerance,
        sensitivity: sens,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::http::shapers::wire::{ModeWire, ShaperKindWire};

    fn request(kind: ShaperKindWire, modes: Vec<ModeWire>) -> ShapersRequest {
        ShapersRequest {
            kind,
            modes,
            tolerance: None,
            sensitivity: None,
        }
    }

    #[test]
    fn every_bad_mode_gets_its_own_pointer() {
        let req = request(
            ShaperKindWire::Zv,
            vec![
                ModeWire {
                    frequency: -1.0,
                    damping_ratio: 0.0,
                },
                ModeWire {
                    frequency: 2.0e4,
                    damping_ratio: 0.0,
                },
                ModeWire {
                    frequency: 1.0,
                    damping_ratio: 1.5,
                },
            ],
        );
        let Err(ApiError::Invalid(v)) = design_from_wire(&req) else {
            panic!("must be invalid");
        };
        let p: Vec<&str> = v.iter().map(|v| v.pointer.as_str()).collect();
        assert_eq!(
            p,
            [
                "/modes/0/frequency_hz",
                "/modes/1/frequency_hz",
                "/modes/2/damping_ratio"
            ]
        );
    }

    #[test]
    fn tolerance_is_only_for_the_ei_family_and_modes_convolve() {
        let mut req = request(
            ShaperKindWire::Zvd,
            vec![
                ModeWire {
                    frequency: 0.5,
                    damping_ratio: 0.0,
                },
                ModeWire {
                    frequency: 2.0,
                    damping_ratio: 0.01,
                },
            ],
        );
        let d = design_from_wire(&req).unwrap();
        assert_eq!(d.modes.len(), 2);
        assert!(d.shaper.impulses().len() > 3);
        req.tolerance = Some(0.05);
        let Err(ApiError::Invalid(v)) = design_from_wire(&req) else {
            panic!("a ZVD with a tolerance must be invalid");
        };
        assert_eq!(v[0].pointer, "/tolerance");
        let zv = Shaper::design(ShaperKind::Zv, Mode::new(1.0, 0.0), 0.05).unwrap();
        let w = impulses_wire(&zv);
        assert_eq!(w.len(), 2);
        assert!((w.iter().map(|i| i.amplitude).sum::<f64>() - 1.0).abs() < 1e-15);
    }
}
