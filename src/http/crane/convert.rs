//! Crane-family wire requests -> validated domain types (every violation collected with
//! [`Check`]), and the domain errors of `planning` and `crane_sim` -> JSON pointers.

use std::f64::consts::PI;

use super::wire::{CraneWire, LawWire, LimitsWire, PathWire, ShaperSpecWire, TimingWire};
use crate::contract::{ApiError, Check};
use crate::crane_sim::SimError;
use crate::http::shapers::{frequency_ok, shaping_violation};
use crate::model::{Crane, Platform};
use crate::motion::{
    Law, Path, PlanarTrajectory, Reference, SampledReference, SampledSignal, Timing,
};
use crate::planning::{Grid, Limits, PlanSpec, PlanningError, DEFAULT_RK4_MARGIN};
use crate::shaping::{Mode, Shaper, ShaperKind, ShapingError, DEFAULT_TOLERANCE};

/// Most samples a response may hold (at `output_step`).
pub(crate) const MAX_OUTPUT_SAMPLES: f64 = 200_000.0;
/// Longest trajectory (s), a day: past it, a request is a mistake rather than a plan.
const MAX_DURATION: f64 = 86_400.0;
/// Largest coordinate or radius of a path (m): beyond it no crane exists, and the plan's
/// arithmetic (squares of lengths, `g / h` ratios) leaves the range where it means anything.
pub(crate) const MAX_LENGTH: f64 = 1.0e6;

impl TimingWire {
    /// The timing of a motion of `duration` seconds by `law`, with this start and hold.
    pub(crate) fn with(&self, law: Law, duration: f64) -> Timing {
        Timing {
            law,
            start: self.start,
            duration,
            hold: self.hold,
        }
    }

    /// Check `/timing/start` and `/timing/hold` (zero or more).
    pub(crate) fn idle_ok(&self, c: &mut Check) -> bool {
        c.non_negative("/timing/start", self.start) & c.non_negative("/timing/hold", self.hold)
    }
}

/// Check `/path/turns`: positive and at most 1000.
pub(crate) fn turns_ok(c: &mut Check, turns: f64) -> bool {
    c.positive("/path/turns", turns)
        & c.require(turns <= 1000.0, "/path/turns", "must be at most 1000")
}

/// Validate the crane at `ptr` (e.g. `/crane`).
pub(crate) fn crane_from_wire(w: &CraneWire, ptr: &str, c: &mut Check) -> Option<Crane> {
    let ok = [
        c.positive(&format!("{ptr}/cable_length"), w.cable_length),
        c.positive(&format!("{ptr}/load_mass"), w.load_mass),
        c.non_negative(&format!("{ptr}/swing_damping"), w.swing_damping),
        c.positive(&format!("{ptr}/gravity"), w.gravity),
    ];
    let mut ok = ok.iter().all(|&b| b);
    ok &= c.require(
        w.cable_length <= 1000.0,
        format!("{ptr}/cable_length"),
        "must be at most 1000 m",
    );
    if let Some(m) = w.platform_mass {
        for (i, v) in m.iter().enumerate() {
            ok &= c.positive(&format!("{ptr}/platform_mass/{i}"), *v);
        }
    }
    if let Some(d) = w.platform_damping {
        for (i, v) in d.iter().enumerate() {
            ok &= c.non_negative(&format!("{ptr}/platform_damping/{i}"), *v);
        }
        ok &= c.require(
            w.platform_mass.is_some(),
            format!("{ptr}/platform_mass"),
            "is required when platform_damping is given",
        );
    }
    ok.then(|| Crane {
        cable_length: w.cable_length,
        load_mass: w.load_mass,
        swing_damping: w.swing_damping,
        gravity: w.gravity,
        platform: w.platform_mass.map(|mass| Platform {
            mass,
            damping: w.platform_damping.unwrap_or([0.0, 0.0]),
        }),
    })
}

/// Validate a path and its timing into a reference (`/path`, `/timing`).
pub(crate) fn reference_from_wire(
    path: &PathWire,
    timing: &TimingWire,
    c: &mut Check,
) -> Option<Box<dyn Reference>> {
    let start_ok = timing.idle_ok(c);
    let law: Law = timing.law.unwrap_or(LawWire::Poly7).into();
    let duration = |c: &mut Check, total: Option<f64>| -> Option<f64> {
        match (timing.duration, total) {
            (Some(d), None) => c.positive("/timing/duration", d).then_some(d),
            (None, Some(t)) => Some(t),
            (Some(d), Some(t)) => {
                let same = (d - t).abs() <= 1e-9 * t.max(1.0);
                c.require(
                    same,
                    "/timing/duration",
                    format!("must equal the sum of segment_durations ({t} s) or be omitted"),
                )
                .then_some(t)
            }
            (None, None) => {
                c.fail("/timing/duration", "is required for this path");
                None
            }
        }
    };
    let in_scale = |c: &mut Check, ptr: &str, v: f64| {
        c.require(
            // NaN passes here: it is reported as non-finite by its own check.
            v.abs().partial_cmp(&MAX_LENGTH) != Some(std::cmp::Ordering::Greater),
            ptr,
            format!("{v:e} m is beyond the scale of any crane (at most {MAX_LENGTH:e} m); check the units"),
        )
    };
    let point = |c: &mut Check, ptr: &str, p: &[f64; 2]| {
        c.all_finite(ptr, p)
            && in_scale(c, &format!("{ptr}/0"), p[0]) & in_scale(c, &format!("{ptr}/1"), p[1])
    };
    match path {
        PathWire::Circle {
            center,
            radius,
            start_angle,
            turns,
            clockwise,
        } => {
            let ok = point(c, "/path/center", center)
                & (c.positive("/path/radius", *radius) && in_scale(c, "/path/radius", *radius))
                & c.finite("/path/start_angle", *start_angle)
                & turns_ok(c, *turns);
            let d = duration(c, None);
            (ok && start_ok).then_some(())?;
            let p = Path::Circle {
                center: *center,
                radius: *radius,
                start_angle: *start_angle,
                turns: *turns,
                clockwise: *clockwise,
            };
            Some(Box::new(PlanarTrajectory::new(&p, timing.with(law, d?))))
        }
        PathWire::Spiral {
            center,
            radius_start,
            radius_end,
            turns,
            start_angle,
            clockwise,
        } => {
            let ok = point(c, "/path/center", center)
                & (c.non_negative("/path/radius_start", *radius_start)
                    && in_scale(c, "/path/radius_start", *radius_start))
                & (c.non_negative("/path/radius_end", *radius_end)
                    && in_scale(c, "/path/radius_end", *radius_end))
                & c.finite("/path/start_angle", *start_angle)
                & turns_ok(c, *turns)
                & c.require(
                    *radius_start > 0.0 || *radius_end > 0.0,
                    "/path/radius_start",
                    "one of the radii must be positive",
                );
            let d = duration(c, None);
            (ok && start_ok).then_some(())?;
            let p = Path::Spiral {
                center: *center,
                radius_start: *radius_start,
                radius_end: *radius_end,
                turns: *turns,
                start_angle: *start_angle,
                clockwise: *clockwise,
            };
            Some(Box::new(PlanarTrajectory::new(&p, timing.with(law, d?))))
        }
        PathWire::Polyline {
            points,
            closed,
            segment_durations,
        } => {
            let mut ok = c.require(
                points.len() >= 2,
                "/path/points",
                "needs at least two vertices",
            );
            for (i, p) in points.iter().enumerate() {
                ok &= point(c, &format!("/path/points/{i}"), p);
            }
            ok &= c.require(
                points.len() <= 10_000,
                "/path/points",
                "at most 10000 vertices",
            );
            if !ok {
                return None;
            }
            let p = Path::Polyline {
                points: points.clone(),
                closed: *closed,
                segment_durations: segment_durations.clone(),
            };
            let lengths = p.segment_lengths();
            for (i, l) in lengths.iter().enumerate() {
                ok &= c.require(
                    *l > 0.0,
                    format!("/path/points/{}", (i + 1) % points.len()),
                    "repeats the previous vertex (a segment of zero length)",
                );
            }
            let total = match segment_durations {
                Some(ds) => {
                    ok &= c.require(
                        ds.len() == lengths.len(),
                        "/path/segment_durations",
                        format!("must have one entry per segment ({})", lengths.len()),
                    );
                    for (i, d) in ds.iter().enumerate() {
                        ok &= c.positive(&format!("/path/segment_durations/{i}"), *d);
                    }
                    Some(ds.iter().sum())
                }
                None => None,
            };
            let d = duration(c, total);
            (ok && start_ok).then_some(())?;
            Some(Box::new(PlanarTrajectory::new(&p, timing.with(law, d?))))
        }
        PathWire::Samples {
            step,
            x,
            y,
            vx,
            vy,
            ax,
            ay,
            smoothing,
        } => {
            let mut ok =
                c.positive("/path/step", *step) & c.non_negative("/path/smoothing", *smoothing);
            ok &= c.require(
                timing.law.is_none(),
                "/timing/law",
                "is not used with samples",
            );
            ok &= c.require(
                timing.duration.is_none(),
                "/timing/duration",
                "is not used with samples (the samples set the time)",
            );
            ok &= c.require(x.len() >= 2, "/path/x", "needs at least two samples");
            ok &= c.require(x.len() <= 2_000_000, "/path/x", "at most 2000000 samples");
            ok &= c.all_finite("/path/x", x);
            for (name, v) in [("x", x), ("y", y)] {
                if let Some(i) = v.iter().position(|v| v.abs() > MAX_LENGTH) {
                    ok &= in_scale(c, &format!("/path/{name}/{i}"), v[i]);
                }
            }
            let n = x.len();
            let series = |name: &str, v: &Option<Vec<f64>>, c: &mut Check| -> bool {
                match v {
                    Some(v) => {
                        c.require(
                            v.len() == n,
                            format!("/path/{name}"),
                            format!("must have as many samples as x ({n})"),
                        ) && c.all_finite(&format!("/path/{name}"), v)
                    }
                    None => true,
                }
            };
            ok &= c.require(
                y.len() == n,
                "/path/y",
                format!("must have as many samples as x ({n})"),
            ) && c.all_finite("/path/y", y);
            for (name, v) in [("vx", vx), ("vy", vy), ("ax", ax), ("ay", ay)] {
                ok &= series(name, v, c);
            }
            let full = [vx, vy, ax, ay].iter().all(|v| v.is_some());
            let none = [vx, vy, ax, ay].iter().all(|v| v.is_none());
            let vel_only = vx.is_some() && vy.is_some() && ax.is_none() && ay.is_none();
            ok &= c.require(
                full || none || vel_only,
                "/path",
                "give vx and vy (end slopes), or vx, vy, ax and ay together, or none",
            );
            (ok && start_ok).then_some(())?;
            let sig = |p: &Vec<f64>, v: &Option<Vec<f64>>, a: &Option<Vec<f64>>| SampledSignal {
                p: p.clone(),
                v: v.clone(),
                a: a.clone(),
            };
            Some(Box::new(SampledReference::new(
                timing.start,
                *step,
                timing.hold,
                vec![sig(x, vx, ax), sig(y, vy, ay)],
                *smoothing,
            )))
        }
    }
}

/// Validate `step`, `output_step` and the verification substeps against the reference's length: the
/// time grid of a crane computation.
pub(crate) fn time_grid(
    step: f64,
    output_step: Option<f64>,
    substeps: Option<u32>,
    reference: Option<&dyn Reference>,
    c: &mut Check,
) -> Option<Grid> {
    let mut ok =
        c.positive("/step", step) && c.require(step <= 0.1, "/step", "must be at most 0.1 s");
    let output_step = output_step.unwrap_or(step);
    ok &= c.positive("/output_step", output_step);
    let substeps = substeps.unwrap_or(2);
    ok &= c.require(
        (1..=64).contains(&substeps),
        "/verification_substeps",
        "must be between 1 and 64",
    );
    if !ok {
        return None;
    }
    let r = output_step / step;
    let ratio = r.round();
    if !(ratio >= 1.0 && (r - ratio).abs() <= 1e-6 * ratio) {
        c.fail(
            "/output_step",
            format!("must be a whole multiple of step ({step} s); it is {r:.6} steps"),
        );
        return None;
    }
    let end = reference?.end_time();
    if !c.require(
        end <= MAX_DURATION,
        "/timing",
        format!("the trajectory lasts {end:.0} s; at most {MAX_DURATION} s"),
    ) {
        return None;
    }
    let n_out = (end / output_step - 1e-9).ceil().max(1.0);
    if n_out > MAX_OUTPUT_SAMPLES {
        c.fail("/output_step", format!("the response would hold {n_out:.0} samples; at most {MAX_OUTPUT_SAMPLES} (use a larger output_step)"));
        return None;
    }
    let ratio = ratio as usize;
    Some(Grid {
        step,
        output_step,
        ratio,
        substeps: substeps as usize,
        n_steps: n_out as usize * ratio,
        end_time: n_out * output_step,
    })
}

/// A validated crane shaper: the shaper and what it was designed for.
pub(crate) struct CraneShaper {
    /// The shaper.
    pub shaper: Shaper,
    /// The mode it was designed for (rad/s).
    pub mode: Mode,
    /// EI-family tolerance used, else none.
    pub tolerance: Option<f64>,
    /// `crane` (the linearised pendulum) or `given`.
    pub source: &'static str,
}

/// Design the shaper of a crane request at `ptr` (e.g. `/shaper`).
pub(crate) fn crane_shaper(
    spec: &ShaperSpecWire,
    crane: &Crane,
    ptr: &str,
    c: &mut Check,
) -> Option<CraneShaper> {
    let kind: ShaperKind = spec.kind.into();
    let mut ok = true;
    if let Some(f) = spec.frequency {
        ok &= frequency_ok(c, &format!("{ptr}/frequency_hz"), f);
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

/// Validate the platform limits (`/limits`).
pub(crate) fn limits_from_wire(w: Option<LimitsWire>, c: &mut Check) -> Limits {
    let lw = w.unwrap_or_default();
    let norms = [
        ("platform_speed", lw.platform_speed),
        ("platform_acceleration", lw.platform_acceleration),
        ("platform_jerk", lw.platform_jerk),
    ];
    for (name, v) in norms {
        if let Some(v) = v {
            c.positive(&format!("/limits/{name}"), v);
        }
    }
    let axes = [
        ("max_velocity", lw.max_velocity),
        ("max_acceleration", lw.max_acceleration),
        ("max_jerk", lw.max_jerk),
    ];
    for (name, v) in axes {
        for (i, b) in v.iter().flatten().enumerate() {
            c.positive(&format!("/limits/{name}/{i}"), *b);
        }
    }
    Limits {
        platform_speed: lw.platform_speed,
        platform_acceleration: lw.platform_acceleration,
        platform_jerk: lw.platform_jerk,
        max_velocity: lw.max_velocity,
        max_acceleration: lw.max_acceleration,
        max_jerk: lw.max_jerk,
    }
}

/// A validated crane planning request: what `crane/plan` and the plan of `crane/compare` compute.
pub(crate) struct PlanInputs {
    /// The crane.
    pub crane: Crane,
    /// The load reference.
    pub reference: Box<dyn Reference>,
    /// beta, margin, limits and grid.
    pub spec: PlanSpec,
}

/// Validate the fields of a crane planning request, with every violation at once.
#[allow(clippy::too_many_arguments)]
pub(crate) fn plan_inputs(
    crane: &CraneWire,
    path: &PathWire,
    timing: &TimingWire,
    beta: Option<f64>,
    step: f64,
    output_step: Option<f64>,
    limits: Option<LimitsWire>,
    rk4_margin: Option<f64>,
    verification_substeps: Option<u32>,
    nyquist_fraction: Option<f64>,
) -> Result<PlanInputs, ApiError> {
    let mut c = Check::new();
    let crane = crane_from_wire(crane, "/crane", &mut c);
    let reference = reference_from_wire(path, timing, &mut c);
    let grid = time_grid(
        step,
        output_step,
        verification_substeps,
        reference.as_deref(),
        &mut c,
    );
    let margin = rk4_margin.unwrap_or(DEFAULT_RK4_MARGIN);
    c.require(
        margin.is_finite() && margin > 0.0 && margin <= 2.5,
        "/rk4_margin",
        "must lie in (0, 2.5]",
    );
    let limits = limits_from_wire(limits, &mut c);
    if let Some(b) = beta {
        c.open_interval("/beta", b, 0.0, 1.0);
    }
    if let Some(f) = nyquist_fraction {
        c.require(
            f.is_finite() && f > 0.0 && f <= 1.0,
            "/nyquist_fraction",
            "must lie in (0, 1]",
        );
        c.require(
            beta.is_none(),
            "/nyquist_fraction",
            "bounds the automatic beta: give it or beta, not both",
        );
    }
    c.finish()?;
    match (crane, reference, grid) {
        (Some(crane), Some(reference), Some(grid)) => Ok(PlanInputs {
            crane,
            reference,
            spec: PlanSpec {
                beta,
                rk4_margin: margin,
                limits,
                nyquist_fraction,
                grid,
            },
        }),
        _ => Err(ApiError::Internal(
            "crane plan validation passed without a crane, reference and grid".into(),
        )),
    }
}

/// A planning error at the field a client can change.
pub(crate) fn planning_error(e: PlanningError) -> ApiError {
    let pointer = match &e {
        PlanningError::Diverged { .. } if e.blames_motion() => "/timing",
        PlanningError::Diverged { .. } | PlanningError::NotIntegrable { .. } => "/beta",
        PlanningError::StepTooLarge => "/step",
        PlanningError::Simulation(s) => return sim_error(*s),
        PlanningError::Stopped(s) => return (*s).into(),
        PlanningError::TableMismatch => return ApiError::Internal(e.to_string()),
    };
    ApiError::invalid(pointer, e.to_string())
}

/// A simulation error: a divergence concerns the whole request.
pub(crate) fn sim_error(e: SimError) -> ApiError {
    match e {
        SimError::Diverged { .. } => ApiError::invalid("", e.to_string()),
        SimError::Stopped(s) => s.into(),
    }
}

/// A validated crane benchmark request: the shaped reference, its shaper and its grid.
pub(crate) struct ShapeInputs {
    /// The crane.
    pub crane: Crane,
    /// The load reference convolved with the shaper.
    pub shaped: crate::shaping::ShapedReference,
    /// The shaper and what it was designed for.
    pub design: CraneShaper,
    /// The grid (over the shaped reference's length).
    pub grid: Grid,
    /// Platform limits (checked and reported).
    pub limits: Limits,
}

/// Validate the fields of a crane benchmark request, the shaper at `shaper_ptr`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn shape_inputs(
    crane: &CraneWire,
    path: &PathWire,
    timing: &TimingWire,
    spec: &ShaperSpecWire,
    shaper_ptr: &str,
    step: f64,
    output_step: Option<f64>,
    limits: Option<LimitsWire>,
    verification_substeps: Option<u32>,
) -> Result<ShapeInputs, ApiError> {
    let mut c = Check::new();
    let crane = crane_from_wire(crane, "/crane", &mut c);
    let reference = reference_from_wire(path, timing, &mut c);
    let shaper = crane
        .as_ref()
        .and_then(|cr| crane_shaper(spec, cr, shaper_ptr, &mut c));
    let limits = limits_from_wire(limits, &mut c);
    let (Some(crane), Some(reference), Some(design)) = (crane, reference, shaper) else {
        // The grid's own checks (step, output_step, substeps) still run, without the reference.
        time_grid(step, output_step, verification_substeps, None, &mut c);
        return Err(c.finish().err().unwrap_or_else(|| {
            ApiError::Internal("crane/shape validation lost its error".into())
        }));
    };
    let shaped = crate::shaping::ShapedReference::new(reference, design.shaper.clone());
    let grid = time_grid(
        step,
        output_step,
        verification_substeps,
        Some(&shaped),
        &mut c,
    );
    c.finish()?;
    let grid = grid.ok_or_else(|| ApiError::Internal("crane/shape grid missing".into()))?;
    Ok(ShapeInputs {
        crane,
        shaped,
        design,
        grid,
        limits,
    })
}

#[cfg(test)]
#[path = "convert_tests.rs"]
mod tests;
