//! Wire -> validated domain types for the feedforward family (every violation collected with
//! [`Check`]), and the inversion's errors -> JSON pointers.

use super::wire::*;
use crate::contract::{ApiError, Check, Violation};
use crate::http::common::linear_plant_from_wire;
use crate::http::crane::reference_from_wire as planar_reference;
use crate::http::crane::wire::LawWire;
use crate::inversion::noncausal::{
    NoncausalError, NoncausalSettings, DEFAULT_ITERATION_TOLERANCE, DEFAULT_MAX_ITERATIONS,
    DEFAULT_TAIL_TOLERANCE,
};
use crate::inversion::robustness::{unknown_parameter, StudySettings};
use crate::inversion::{InversionError, InversionMode, Settings};
use crate::model::{Crane, CranePlant, FlexibleArm, ModelError, Plant, Platform};
use crate::motion::{Moves, PeriodicWave, Reference, SampledReference, SampledSignal, Segment};

/// Most samples a response may hold (at `output_step`), per series.
pub(crate) const MAX_OUTPUT_SAMPLES: f64 = 200_000.0;
/// Most degrees of freedom of a linear plant.
pub(crate) const MAX_DOFS: usize = 200;
/// Most Monte Carlo runs of one request.
pub(crate) const MAX_RUNS: usize = 20_000;

/// The pointer below `/plant` of a plant's [`ModelError`].
pub(crate) fn model_pointer(e: &ModelError) -> String {
    match e {
        ModelError::Shape { name, .. }
        | ModelError::NotSymmetric { name, .. }
        | ModelError::NotPositiveDefinite { name }
        | ModelError::NonFinite { name }
        | ModelError::Parameter { name, .. } => format!("/plant/{name}"),
        ModelError::RankDeficientInput { .. } | ModelError::NotUnderactuated { .. } => {
            "/plant/input".into()
        }
    }
}

/// Validate the plant at `/plant`.
pub(crate) fn plant_from_wire(w: &PlantWire, c: &mut Check) -> Option<Box<dyn Plant>> {
    match w {
        PlantWire::Linear(l) => {
            linear_plant_from_wire(l, MAX_DOFS, c).map(|p| Box::new(p) as Box<dyn Plant>)
        }
        PlantWire::Crane {
            cable_length,
            load_mass,
            platform_mass,
            platform_damping,
            swing_damping,
            gravity,
        } => {
            let d = CranePlant::default();
            let (dc, dp) = (d.crane(), d.platform());
            let crane = Crane {
                cable_length: cable_length.unwrap_or(dc.cable_length),
                load_mass: load_mass.unwrap_or(dc.load_mass),
                swing_damping: swing_damping.unwrap_or(dc.swing_damping),
                gravity: gravity.unwrap_or(dc.gravity),
                platform: None,
            };
            let platform = Platform {
                mass: platform_mass.unwrap_or(dp.mass),
                damping: platform_damping.unwrap_or(dp.damping),
            };
            match CranePlant::new(crane, platform) {
                Ok(p) => Some(Box::new(p)),
                Err(e) => {
                    c.fail(model_pointer(&e), e.to_string());
                    None
                }
            }
        }
        PlantWire::FlexibleArm(a) => {
            let d = FlexibleArm::default();
            let p = FlexibleArm {
                link1_length: a.link1_length.unwrap_or(d.link1_length),
                link2_length: a.link2_length.unwrap_or(d.link2_length),
                link1_mass: a.link1_mass.unwrap_or(d.link1_mass),
                link2_mass: a.link2_mass.unwrap_or(d.link2_mass),
                link1_inertia: a.link1_inertia.unwrap_or(d.link1_inertia),
                link2_inertia: a.link2_inertia.unwrap_or(d.link2_inertia),
                motor_inertia: a.motor_inertia.unwrap_or(d.motor_inertia),
                coupling_inertia: a.coupling_inertia.unwrap_or(d.coupling_inertia),
                joint_mass: a.joint_mass.unwrap_or(d.joint_mass),
                joint_stiffness: a.joint_stiffness.unwrap_or(d.joint_stiffness),
                motor_damping: a.motor_damping.unwrap_or(d.motor_damping),
                joint_damping: a.joint_damping.unwrap_or(d.joint_damping),
                gravity: a.gravity.unwrap_or(d.gravity),
                coulomb_friction: a.coulomb_friction.unwrap_or(d.coulomb_friction),
                coulomb_velocity: a.coulomb_velocity.unwrap_or(d.coulomb_velocity),
            };
            match p.validate() {
                Ok(()) => Some(Box::new(p)),
                Err(e) => {
                    c.fail(model_pointer(&e), e.to_string());
                    None
                }
            }
        }
    }
}

/// Validate the reference at `/reference`.
pub(crate) fn reference_from_wire(w: &ReferenceWire, c: &mut Check) -> Option<Box<dyn Reference>> {
    use crate::motion::MotionError;
    match w {
        ReferenceWire::Moves { start, segments } => {
            let mut ok = c.require(
                !start.is_empty(),
                "/reference/start",
                "needs one value per output",
            ) & c.all_finite("/reference/start", start)
                & c.require(
                    !segments.is_empty(),
                    "/reference/segments",
                    "needs at least one segment",
                );
            let mut segs = Vec::with_capacity(segments.len());
            for (i, s) in segments.iter().enumerate() {
                let ptr = format!("/reference/segments/{i}");
                match s {
                    SegmentWire::Move(m) => {
                        ok &= c.require(
                            m.duration.is_finite() && m.duration > 0.0,
                            format!("{ptr}/duration"),
                            "must be positive: a move in zero time is a jump, and the reference must be twice differentiable",
                        );
                        ok &= c.require(
                            m.to.len() == start.len(),
                            format!("{ptr}/to"),
                            format!("must have one value per output ({})", start.len()),
                        );
                        ok &= c.all_finite(&format!("{ptr}/to"), &m.to);
                        segs.push(Segment::Move {
                            to: m.to.clone(),
                            duration: m.duration,
                            law: m.law.unwrap_or(LawWire::Poly5).into(),
                        });
                    }
                    SegmentWire::Dwell(d) => {
                        ok &= c.non_negative(&format!("{ptr}/dwell"), d.dwell);
                        segs.push(Segment::Dwell(d.dwell));
                    }
                }
            }
            if !ok {
                return None;
            }
            match Moves::new(start.clone(), &segs) {
                Ok(r) => Some(Box::new(r)),
                Err(e) => {
                    c.fail("/reference", e.to_string());
                    None
                }
            }
        }
        ReferenceWire::Wave {
            base,
            amplitude,
            phase,
            levels,
            durations,
            law,
            cycles,
            hold,
        } => {
            let dim = base.len();
            let phase = phase.clone().unwrap_or_else(|| vec![0.0; dim]);
            let ok = c.require(dim >= 1, "/reference/base", "needs one value per output")
                & c.require(
                    amplitude.len() == dim,
                    "/reference/amplitude",
                    format!("must have one value per output ({dim})"),
                )
                & c.require(
                    phase.len() == dim,
                    "/reference/phase",
                    format!("must have one value per output ({dim})"),
                )
                & c.require(
                    !levels.is_empty() && levels.len() == durations.len(),
                    "/reference/durations",
                    "needs one duration per level",
                )
                & c.require(
                    *cycles >= 1 && *cycles <= 100_000,
                    "/reference/cycles",
                    "must be between 1 and 100000",
                )
                & c.non_negative("/reference/hold", *hold);
            if !ok {
                return None;
            }
            let law = law.unwrap_or(LawWire::Poly5).into();
            match PeriodicWave::new(
                base.clone(),
                amplitude.clone(),
                phase,
                levels,
                durations,
                law,
                *cycles as usize,
                *hold,
            ) {
                Ok(r) => Some(Box::new(r)),
                Err(e) => {
                    let ptr = match &e {
                        MotionError::MoveDuration { index, .. } => {
                            format!("/reference/durations/{index}")
                        }
                        MotionError::Value { what, .. } => format!("/reference/{what}"),
                        _ => "/reference".to_string(),
                    };
                    c.fail(ptr, e.to_string());
                    None
                }
            }
        }
        ReferenceWire::Samples { step, values, hold } => {
            let mut ok = c.positive("/reference/step", *step)
                & c.non_negative("/reference/hold", *hold)
                & c.require(
                    !values.is_empty(),
                    "/reference/values",
                    "needs one array per output",
                );
            let len = values.first().map_or(0, |v| v.len());
            ok &= c.require(
                len >= 4,
                "/reference/values",
                "needs at least 4 samples per output",
            );
            for (i, v) in values.iter().enumerate() {
                ok &= c.require(
                    v.len() == len,
                    format!("/reference/values/{i}"),
                    format!("must have {len} samples like the first"),
                );
                ok &= c.all_finite(&format!("/reference/values/{i}"), v);
            }
            ok.then(|| -> Box<dyn Reference> {
                let signals = values
                    .iter()
                    .map(|v| SampledSignal {
                        p: v.clone(),
                        v: None,
                        a: None,
                    })
                    .collect();
                Box::new(SampledReference::new(0.0, *step, *hold, signals, 0.0))
            })
        }
        ReferenceWire::Path { path, timing } => {
            // The crane module validates paths with pointers at /path and /timing: re-root them.
            let mut inner = Check::new();
            let r = planar_reference(path, timing, &mut inner);
            if let Err(ApiError::Invalid(violations)) = inner.finish() {
                for v in violations {
                    c.fail(format!("/reference{}", v.pointer), v.message);
                }
            }
            r
        }
    }
}

fn steps_from_wire(
    step: f64,
    output_step: Option<f64>,
    substeps: Option<u32>,
    alpha: Option<f64>,
    margin: Option<f64>,
    reference: Option<&dyn Reference>,
    c: &mut Check,
) -> Option<(f64, f64, usize)> {
    let mut ok = c.require(
        step.is_finite() && step > 0.0 && step <= 1.0,
        "/step",
        "must lie in (0, 1] s",
    );
    let output_step = output_step.unwrap_or(step);
    ok &= c.positive("/output_step", output_step);
    if ok {
        let ratio = output_step / step;
        ok &= c.require(
            (ratio - ratio.round()).abs() <= 1e-6 * ratio.max(1.0) && ratio.round() >= 1.0,
            "/output_step",
            format!("must be a whole multiple of step ({step} s)"),
        );
    }
    let substeps = substeps.unwrap_or(2);
    ok &= c.require(
        (1..=16).contains(&substeps),
        "/verification_substeps",
        "must be between 1 and 16",
    );
    if let Some(a) = alpha {
        ok &= c.require(
            a.is_finite() && a > 0.0 && a <= 1.0,
            "/alpha",
            "must lie in (0, 1]",
        );
    }
    if let Some(m) = margin {
        ok &= c.require(
            m.is_finite() && (0.0..0.5).contains(&m),
            "/alpha_margin",
            "must lie in [0, 0.5)",
        );
    }
    if let (true, Some(r)) = (ok, reference) {
        let samples = r.end_time() / output_step;
        ok &= c.require(
            samples <= MAX_OUTPUT_SAMPLES,
            "/output_step",
            format!("the response would hold {samples:.0} samples per series; the limit is {MAX_OUTPUT_SAMPLES:.0}"),
        );
    }
    ok.then_some((step, output_step, substeps as usize))
}

/// Map a solver error to a 422 (or 503) pointing at the field a client can change.
pub(super) fn inversion_error(e: InversionError) -> ApiError {
    let poles = |p: &[nalgebra::Complex<f64>]| {
        let list: Vec<String> = p
            .iter()
            .take(12)
            .map(|x| format!("{:.4}{:+.4}i", x.re, x.im))
            .collect();
        let more = if p.len() > 12 {
            format!(" and {} more", p.len() - 12)
        } else {
            String::new()
        };
        format!("{}{more}", list.join(", "))
    };
    let (ptr, message) = match &e {
        InversionError::Model(m) => (model_pointer(m), e.to_string()),
        InversionError::OutputCount { .. } => ("/reference".into(), e.to_string()),
        InversionError::RankDeficientInput => ("/plant/input".into(), e.to_string()),
        InversionError::GammaANotInvertible { .. } => ("/plant/output".into(), e.to_string()),
        InversionError::Unstable { alpha, poles: p } if p.is_empty() => {
            ("/alpha".into(), format!("alpha = {alpha} makes the internal dynamics singular (M_ID not invertible: poles at infinity)"))
        }
        InversionError::Unstable { alpha, poles: p } => {
            ("/alpha".into(), format!("alpha = {alpha} leaves the internal dynamics unstable; unstable poles: {}", poles(p)))
        }
        InversionError::StepTooLarge { step, alpha, poles: p } => (
            "/step".into(),
            format!("RK4 at step {step} s cannot integrate the internal dynamics at alpha = {alpha}; poles out of its stability region: {}", poles(p)),
        ),
        InversionError::NoStableAlpha { .. } => ("/step".into(), e.to_string()),
        InversionError::NoEquilibrium => ("/reference".into(), e.to_string()),
        InversionError::InverseOutput { .. } => ("/reference".into(), e.to_string()),
        InversionError::Diverged { .. } => ("/step".into(), e.to_string()),
        InversionError::Stopped(s) => return ApiError::from(*s),
    };
    ApiError::Invalid(vec![Violation::new(ptr, message)])
}

/// Validate the noncausal fields (`method`, `preview`, `tail_tolerance`, `compare`) and build the
/// noncausal settings when the request asks for that method (directly or by `compare`).
pub(super) fn noncausal_from_wire(
    req: &FeedforwardRequest,
    v: Option<&Validated>,
    c: &mut Check,
) -> Option<NoncausalSettings> {
    let method = req.method.unwrap_or_default();
    let wanted = method == FeedforwardMethod::Noncausal || req.compare;
    if !wanted {
        for (given, ptr) in [
            (req.preview.is_some(), "/preview"),
            (req.tail_tolerance.is_some(), "/tail_tolerance"),
            (req.iteration_tolerance.is_some(), "/iteration_tolerance"),
            (req.max_iterations.is_some(), "/max_iterations"),
        ] {
            c.require(
                !given,
                ptr,
                "applies to method noncausal only (or with compare: true)",
            );
        }
        return None;
    }
    if method == FeedforwardMethod::Noncausal && !req.compare {
        // The noncausal method inverts the true output: alpha and the benchmark mode are the
        // causal method's.
        c.require(
            req.alpha.is_none(),
            "/alpha",
            "the noncausal method inverts the true output (alpha = 1); omit alpha, or use compare: true to set the causal run's",
        );
        c.require(
            req.alpha_margin.is_none(),
            "/alpha_margin",
            "applies to the causal method only; omit it, or use compare: true",
        );
        c.require(
            req.mode == FeedforwardMode::Exact,
            "/mode",
            "the noncausal method uses the true output map (mode exact)",
        );
    }
    let mut ok = true;
    if let Some(p) = req.preview {
        ok &= c.require(
            p.is_finite() && p > 0.0,
            "/preview",
            "must be a positive number of seconds",
        );
    }
    let tol = req.tail_tolerance.unwrap_or(DEFAULT_TAIL_TOLERANCE);
    ok &= c.require(
        tol.is_finite() && tol > 0.0 && tol <= 0.1,
        "/tail_tolerance",
        "must lie in (0, 0.1]",
    );
    let it_tol = req
        .iteration_tolerance
        .unwrap_or(DEFAULT_ITERATION_TOLERANCE);
    ok &= c.require(
        it_tol.is_finite() && (1e-14..=0.1).contains(&it_tol),
        "/iteration_tolerance",
        "must lie in [1e-14, 0.1]",
    );
    let max_it = req
        .max_iterations
        .map_or(DEFAULT_MAX_ITERATIONS, |n| n as usize);
    ok &= c.require(
        (1..=200).contains(&max_it),
        "/max_iterations",
        "must lie in [1, 200]",
    );
    let v = v?;
    if !ok {
        return None;
    }
    let linear = v.plant.as_linear().is_some();
    for (given, ptr, why) in [
        (
            !linear && req.preview.is_some(),
            "/preview",
            "a finite preview applies to linear plants only (kind: linear)",
        ),
        (
            linear && req.iteration_tolerance.is_some(),
            "/iteration_tolerance",
            "applies to the nonlinear built-in plants only (a linear plant needs no iteration)",
        ),
        (
            linear && req.max_iterations.is_some(),
            "/max_iterations",
            "applies to the nonlinear built-in plants only (a linear plant needs no iteration)",
        ),
    ] {
        ok &= c.require(!given, ptr, why);
    }
    if !ok {
        return None;
    }
    let mut s = NoncausalSettings::new(v.settings.step, v.settings.output_step);
    s.tail_tolerance = tol;
    s.preview = req.preview;
    s.iteration_tolerance = it_tol;
    s.max_iterations = max_it;
    Some(s)
}

/// Map a noncausal solver error to a 422 (or 503) pointing at the field a client can change.
pub(super) fn noncausal_error(e: NoncausalError) -> ApiError {
    let ptr = match &e {
        NoncausalError::Inversion(inner) => return inversion_error(inner.clone()),
        NoncausalError::Stopped(s) => return ApiError::from(*s),
        NoncausalError::PreviewNonlinear => "/preview",
        NoncausalError::IterationDiverged { .. }
        | NoncausalError::NotHyperbolicAlongPath { .. } => "/reference",
        NoncausalError::IterationBudget { .. } => "/max_iterations",
        NoncausalError::SingularZeroDynamics { .. } => "/plant/output",
        NoncausalError::NotHyperbolic { .. }
        | NoncausalError::SplitFailed { .. }
        | NoncausalError::ZerosNotComputed => "/plant",
        NoncausalError::StepTooLarge { .. } => "/step",
        NoncausalError::SpanTooLong { .. } => "/tail_tolerance",
    };
    ApiError::Invalid(vec![Violation::new(ptr, e.to_string())])
}

pub(super) struct Validated {
    pub plant: Box<dyn Plant>,
    pub reference: Box<dyn Reference>,
    pub settings: Settings,
    pub substeps: usize,
}

#[allow(clippy::too_many_arguments)]
pub(super) fn validate(
    plant: &PlantWire,
    reference: &ReferenceWire,
    alpha: Option<f64>,
    alpha_margin: Option<f64>,
    step: f64,
    output_step: Option<f64>,
    mode: FeedforwardMode,
    substeps: Option<u32>,
    c: &mut Check,
) -> Option<Validated> {
    let plant = plant_from_wire(plant, c);
    let reference = reference_from_wire(reference, c);
    let grid = steps_from_wire(
        step,
        output_step,
        substeps,
        alpha,
        alpha_margin,
        reference.as_deref(),
        c,
    );
    if let (Some(p), Some(r)) = (&plant, &reference) {
        if p.inputs() != r.dim() {
            c.fail("/reference", format!("has {} outputs; the plant has {} inputs, and there must be one output per input", r.dim(), p.inputs()));
            return None;
        }
    }
    let (step, output_step, substeps) = grid?;
    let mut settings = Settings::new(step, output_step);
    settings.alpha = alpha;
    settings.alpha_margin = alpha_margin.unwrap_or(0.01);
    settings.mode = match mode {
        FeedforwardMode::Exact => InversionMode::Exact,
        FeedforwardMode::Benchmark => InversionMode::Benchmark,
    };
    Some(Validated {
        plant: plant?,
        reference: reference?,
        settings,
        substeps,
    })
}

/// Validate the study at `/study` (for the plant of `v`, whose parameter names it may list) and
/// build the solver's settings; `refinement` is the verification's substeps.
pub(super) fn study_from_wire(
    s: &StudyWire,
    v: Option<&Validated>,
    c: &mut Check,
) -> StudySettings {
    c.require(
        s.runs >= 1 && s.runs as usize <= MAX_RUNS,
        "/study/runs",
        format!("must be between 1 and {MAX_RUNS}"),
    );
    c.require(
        s.relative_std.is_finite() && (0.0..=0.5).contains(&s.relative_std),
        "/study/relative_std",
        "must lie in [0, 0.5]",
    );
    if let Some([lo, hi]) = s.actuator_bandwidth {
        c.require(
            lo.is_finite() && lo > 0.0 && hi.is_finite() && hi >= lo,
            "/study/actuator_bandwidth",
            "must be [low, high] with 0 < low <= high (Hz)",
        );
    }
    if let (Some(names), Some(v)) = (&s.perturbed_parameters, v) {
        let known = v.plant.uncertain_parameters();
        if known.is_empty() {
            c.fail(
                "/study/perturbed_parameters",
                "this plant's uncertain parameters are not named: omit the field",
            );
        } else if let Some(i) = unknown_parameter(v.plant.as_ref(), names) {
            let list: Vec<&str> = known.iter().map(|p| p.name).collect();
            c.fail(
                format!("/study/perturbed_parameters/{i}"),
                format!("unknown parameter; one of {}", list.join(", ")),
            );
        }
    }
    let (mut first_run, mut runs) = (0, s.runs as usize);
    if let Some(shard) = s.shard {
        if c.require(
            shard.count >= 1 && shard.count <= u64::from(s.runs),
            "/study/shard/count",
            "must be between 1 and `runs`",
        ) && c.require(
            shard.index < shard.count,
            "/study/shard/index",
            "must be below `count`",
        ) {
            let r = crate::http::studies::shard_runs(u64::from(s.runs), shard.index, shard.count);
            first_run = r.start as usize;
            runs = (r.end - r.start) as usize;
        }
    }
    StudySettings {
        runs,
        first_run,
        relative_std: s.relative_std,
        actuator_bandwidth: s.actuator_bandwidth.map(|[lo, hi]| (lo, hi)),
        seed: s.seed,
        refinement: None,
        perturbed_parameters: s.perturbed_parameters.clone(),
    }
}

#[cfg(test)]
#[path = "convert_tests.rs"]
mod tests;
