//! `POST /v1/crane/plan`: overhead-crane platform trajectories that make the load follow a path
//! (thesis Chapter 7). The wire types here (crane, path, timing, series, metrics) are shared by the
//! other crane endpoints, so that a plan and its benchmarks compare field by field.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::{compute, AppState, FormatQuery, Problem};
use crate::api::{ApiError, Budget, Check, Endpoint};
use crate::model::{Crane, Platform};
use crate::motion::{
    Law, Path, PlanarTrajectory, Reference, SampledReference, SampledSignal, Timing,
};
use crate::planning::{self, BetaRule, CranePlan, Limits, DEFAULT_RK4_MARGIN};
use crate::plot::{self, Chart, Series, Style};
use crate::sim::{self, CraneMetrics, PlatformSpline, SwingSimulation};

/// Most samples a response may hold (at `output_step`).
pub const MAX_OUTPUT_SAMPLES: f64 = 200_000.0;
/// Longest trajectory [s] (a day): past it, a request is a mistake rather than a plan.
const MAX_DURATION: f64 = 86_400.0;

// ---------------------------------------------------------------- wire types: request

/// The overhead crane (thesis Eq. 126; Table 10 gives the values of the example).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"cable_length": 0.9624, "load_mass": 0.2011, "swing_damping": 0.001, "gravity": 9.81}))]
pub struct CraneWire {
    /// Cable length h [m], from the platform attachment to the load.
    pub cable_length: f64,
    /// Load mass m [kg].
    pub load_mass: f64,
    /// Viscous friction of the swing c_theta [N m s/rad]; default 0.
    #[serde(default)]
    pub swing_damping: f64,
    /// Gravity [m/s^2]; default 9.81.
    #[serde(default = "default_gravity")]
    pub gravity: f64,
    /// Platform masses M_X, M_Y [kg]; only needed for the platform forces (Eq. 153).
    #[serde(default)]
    pub platform_mass: Option<[f64; 2]>,
    /// Platform viscous friction c_X, c_Y [N s/m]; default 0 when `platform_mass` is given.
    #[serde(default)]
    pub platform_damping: Option<[f64; 2]>,
}

fn default_gravity() -> f64 {
    9.81
}

/// Rest-to-rest motion law.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum LawWire {
    /// 5th-degree polynomial (continuous acceleration).
    Poly5,
    /// 7th-degree polynomial (continuous jerk), as in the thesis's tests.
    Poly7,
}

impl From<LawWire> for Law {
    fn from(l: LawWire) -> Law {
        match l {
            LawWire::Poly5 => Law::Poly5,
            LawWire::Poly7 => Law::Poly7,
        }
    }
}

/// A planar path for the load. For `circle` and `spiral` the timing law drives the angle; a
/// `polyline` is a rest-to-rest move along each segment; `samples` is a path given in time.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PathWire {
    /// Circle through `center + radius [cos a, sin a]`, `a` from `start_angle` over `turns` turns.
    Circle {
        /// Centre [m].
        center: [f64; 2],
        /// Radius [m].
        radius: f64,
        /// Angle of the start point [rad]; default 0.
        #[serde(default)]
        start_angle: f64,
        /// Turns; default 1.
        #[serde(default = "one")]
        turns: f64,
        /// Clockwise; default false.
        #[serde(default)]
        clockwise: bool,
    },
    /// Vertices joined by rest-to-rest moves (the load rests at each vertex).
    Polyline {
        /// Vertices [m].
        points: Vec<[f64; 2]>,
        /// Return to the first vertex; default false.
        #[serde(default)]
        closed: bool,
        /// Duration of each segment [s]; default proportional to segment length. Their sum is the
        /// motion time (`timing.duration` may then be omitted).
        #[serde(default)]
        segment_durations: Option<Vec<f64>>,
    },
    /// Archimedean spiral: the radius changes linearly with the angle.
    Spiral {
        /// Centre [m]; default the origin.
        #[serde(default)]
        center: [f64; 2],
        /// Radius at the start [m].
        radius_start: f64,
        /// Radius at the end [m].
        radius_end: f64,
        /// Turns.
        turns: f64,
        /// Angle of the start point [rad]; default 0.
        #[serde(default)]
        start_angle: f64,
        /// Clockwise; default false.
        #[serde(default)]
        clockwise: bool,
    },
    /// The load path as samples at a fixed step, starting at `timing.start`. Without derivatives,
    /// they come from a clamped cubic spline (zero end slopes), after optional Whittaker smoothing.
    Samples {
        /// Sample step [s].
        step: f64,
        /// x positions [m].
        x: Vec<f64>,
        /// y positions [m].
        y: Vec<f64>,
        /// x velocities [m/s] (with `vy`, `ax`, `ay`: quintic Hermite interpolation).
        #[serde(default)]
        vx: Option<Vec<f64>>,
        /// y velocities [m/s].
        #[serde(default)]
        vy: Option<Vec<f64>>,
        /// x accelerations [m/s^2].
        #[serde(default)]
        ax: Option<Vec<f64>>,
        /// y accelerations [m/s^2].
        #[serde(default)]
        ay: Option<Vec<f64>>,
        /// Whittaker-Henderson smoothing weight (0: interpolate the samples); default 0.
        #[serde(default)]
        smoothing: f64,
    },
}

fn one() -> f64 {
    1.0
}

/// When the motion runs: `start` idle, `duration` of motion under `law`, `hold` idle.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"law": "poly7", "start": 2.0, "duration": 8.0, "hold": 4.0}))]
pub struct TimingWire {
    /// Motion law; default `poly7`. Not used with `samples`.
    #[serde(default)]
    pub law: Option<LawWire>,
    /// Idle time before the motion [s]; default 0.
    #[serde(default)]
    pub start: f64,
    /// Motion time [s]; required except for `samples` and for a polyline with `segment_durations`.
    #[serde(default)]
    pub duration: Option<f64>,
    /// Idle time after the motion [s]; default 0.
    #[serde(default)]
    pub hold: f64,
}

/// Platform limits: the automatic beta respects them, and `metrics.within_limits` says whether the plan does.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct LimitsWire {
    /// Max platform speed (norm of the planar velocity) [m/s].
    #[serde(default)]
    pub platform_speed: Option<f64>,
    /// Max platform acceleration (norm) [m/s^2].
    #[serde(default)]
    pub platform_acceleration: Option<f64>,
}

/// A crane planning request (the fixed contract of DESIGN.md).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "crane": {"cable_length": 0.9624, "load_mass": 0.2011, "swing_damping": 0.001, "gravity": 9.81,
              "platform_mass": [30.0, 30.0], "platform_damping": [0.5, 0.5]},
    "path": {"kind": "circle", "center": [0.0, 0.0], "radius": 0.2, "start_angle": 0.0, "turns": 1.0},
    "timing": {"law": "poly7", "start": 2.0, "duration": 8.0, "hold": 4.0},
    "beta": 0.9999, "step": 0.001, "output_step": 0.016,
    "limits": {"platform_speed": 1.5, "platform_acceleration": 5.0}
}))]
pub struct PlanRequest {
    /// The crane.
    pub crane: CraneWire,
    /// The load path.
    pub path: PathWire,
    /// The timing.
    pub timing: TimingWire,
    /// Output redefinition ratio beta = h~/h in (0, 1) (Eq. 150); default: chosen automatically
    /// (the largest beta with `step |lambda| <= rk4_margin`, lowered to respect `limits`).
    #[serde(default)]
    pub beta: Option<f64>,
    /// RK4 step of the internal dynamics [s]; default 0.001.
    #[serde(default = "default_step")]
    pub step: f64,
    /// Step of the returned series [s], a whole multiple of `step` (e.g. the 16 ms of a robot
    /// controller); default `step`.
    #[serde(default)]
    pub output_step: Option<f64>,
    /// Platform limits.
    #[serde(default)]
    pub limits: Option<LimitsWire>,
    /// Bound on `step |lambda|` for the automatic beta; default 0.5.
    #[serde(default)]
    pub rk4_margin: Option<f64>,
    /// RK4 substeps per `step` of the verification simulation; default 2.
    #[serde(default)]
    pub verification_substeps: Option<u32>,
}

fn default_step() -> f64 {
    0.001
}

// ---------------------------------------------------------------- wire types: response

/// Platform reference (Eq. 152) at `output_step`.
#[derive(Debug, Clone, Serialize, ToSchema, Default)]
pub struct PlatformSeries {
    /// x [m].
    pub x: Vec<f64>,
    /// y [m].
    pub y: Vec<f64>,
    /// x velocity [m/s].
    pub vx: Vec<f64>,
    /// y velocity [m/s].
    pub vy: Vec<f64>,
    /// x acceleration [m/s^2].
    pub ax: Vec<f64>,
    /// y acceleration [m/s^2].
    pub ay: Vec<f64>,
}

/// A planar position series.
#[derive(Debug, Clone, Serialize, ToSchema, Default)]
pub struct XySeries {
    /// x [m].
    pub x: Vec<f64>,
    /// y [m].
    pub y: Vec<f64>,
}

/// Swing angles [rad].
#[derive(Debug, Clone, Serialize, ToSchema, Default)]
pub struct SwingSeries {
    /// Swing projected on the XZ plane [rad].
    pub theta_x: Vec<f64>,
    /// Swing out of the XZ plane [rad].
    pub theta_y: Vec<f64>,
}

/// Platform forces (Eq. 153) [N].
#[derive(Debug, Clone, Serialize, ToSchema, Default)]
pub struct ForceSeries {
    /// x [N].
    pub x: Vec<f64>,
    /// y [N].
    pub y: Vec<f64>,
}

/// A complex number.
#[derive(Debug, Clone, Copy, Serialize, ToSchema, PartialEq)]
pub struct ComplexWire {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

/// What the verification simulation measured (metres, radians) and the plan's peaks.
#[derive(Debug, Clone, Serialize, ToSchema, Default)]
pub struct MetricsWire {
    /// Max |load - reference| [m].
    pub max_tracking_error: f64,
    /// RMS tracking error pooled over both axes [m] (the per-axis RMS the thesis reports, combined).
    pub rms_tracking_error: f64,
    /// Max tracking error per axis [m], x and y.
    pub max_tracking_error_xy: [f64; 2],
    /// RMS tracking error per axis [m], x and y.
    pub rms_tracking_error_xy: [f64; 2],
    /// Max distance of the load from the reference path [m].
    pub max_contour_error: f64,
    /// RMS distance of the load from the reference path [m].
    pub rms_contour_error: f64,
    /// Max |load - reference| after the motion [m].
    pub residual_swing: f64,
    /// Max swing angle after the motion [rad].
    pub residual_swing_angle: f64,
    /// Peak platform speed (norm) [m/s].
    pub peak_platform_speed: f64,
    /// Peak platform acceleration (norm) [m/s^2].
    pub peak_platform_acceleration: f64,
    /// Peak platform force (norm) [N]; null without platform masses.
    pub peak_force: Option<f64>,
    /// Whether the plan respects the requested `limits` (true without limits).
    pub within_limits: bool,
    /// Which limits are exceeded, with the values.
    pub limit_violations: Vec<String>,
}

/// Settings actually used, so that the result can be reproduced.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PlanSettings {
    /// beta used.
    pub beta: f64,
    /// `given`, `integrator` (largest within the RK4 margin), `limits` (lowered for the limits) or
    /// `limits_unmet` (no beta >= 0.9 meets them).
    pub beta_rule: String,
    /// Largest beta within the RK4 margin at this step.
    pub beta_integrator_bound: Option<f64>,
    /// `step |lambda|` of the fastest internal-dynamics pole at the beta used.
    pub rk4_ratio: f64,
    /// RK4 margin for the automatic beta.
    pub rk4_margin: f64,
    /// RK4 step [s].
    pub step: f64,
    /// Output step [s].
    pub output_step: f64,
    /// Step of the verification simulation [s].
    pub verification_step: f64,
    /// How the controller is assumed to reconstruct the motion from the points.
    pub reconstruction: String,
    /// End of the returned series [s] (the trajectory's end rounded up to a whole output step).
    pub end_time: f64,
}

/// A crane plan (the fixed contract of DESIGN.md). Every series is sampled at `output_step`.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PlanResponse {
    /// Times [s].
    pub t: Vec<f64>,
    /// Platform reference: upload `x`, `y` to the controller.
    pub platform: PlatformSeries,
    /// Load reference path.
    pub load_reference: XySeries,
    /// The load as simulated under the decimated platform motion (what `metrics` measured).
    pub load_simulated: XySeries,
    /// Planned swing angles.
    pub swing: SwingSeries,
    /// Platform forces (Eq. 153), null without `platform_mass`.
    pub forces: Option<ForceSeries>,
    /// Settings used.
    pub settings: PlanSettings,
    /// Verification of the motion as a controller executes it from the decimated points.
    pub metrics: MetricsWire,
    /// Verification of the motion at `step`, before decimation.
    pub metrics_at_step: MetricsWire,
    /// Poles of the linearised stabilised internal dynamics at the beta used.
    pub internal_dynamics_poles: Vec<ComplexWire>,
}

// ---------------------------------------------------------------- validation

/// Validate the crane at `ptr` (e.g. `/crane`).
pub fn crane_from_wire(w: &CraneWire, ptr: &str, c: &mut Check) -> Option<Crane> {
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
pub fn reference_from_wire(
    path: &PathWire,
    timing: &TimingWire,
    c: &mut Check,
) -> Option<Box<dyn Reference>> {
    let start_ok =
        c.non_negative("/timing/start", timing.start) & c.non_negative("/timing/hold", timing.hold);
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
    let point = |c: &mut Check, ptr: &str, p: &[f64; 2]| c.all_finite(ptr, p);
    match path {
        PathWire::Circle {
            center,
            radius,
            start_angle,
            turns,
            clockwise,
        } => {
            let ok = point(c, "/path/center", center)
                & c.positive("/path/radius", *radius)
                & c.finite("/path/start_angle", *start_angle)
                & c.positive("/path/turns", *turns)
                & c.require(*turns <= 1000.0, "/path/turns", "must be at most 1000");
            let d = duration(c, None);
            (ok && start_ok).then_some(())?;
            let p = Path::Circle {
                center: *center,
                radius: *radius,
                start_angle: *start_angle,
                turns: *turns,
                clockwise: *clockwise,
            };
            Some(Box::new(PlanarTrajectory::new(
                &p,
                Timing {
                    law,
                    start: timing.start,
                    duration: d?,
                    hold: timing.hold,
                },
            )))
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
                & c.non_negative("/path/radius_start", *radius_start)
                & c.non_negative("/path/radius_end", *radius_end)
                & c.finite("/path/start_angle", *start_angle)
                & c.positive("/path/turns", *turns)
                & c.require(*turns <= 1000.0, "/path/turns", "must be at most 1000")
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
            Some(Box::new(PlanarTrajectory::new(
                &p,
                Timing {
                    law,
                    start: timing.start,
                    duration: d?,
                    hold: timing.hold,
                },
            )))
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
            Some(Box::new(PlanarTrajectory::new(
                &p,
                Timing {
                    law,
                    start: timing.start,
                    duration: d?,
                    hold: timing.hold,
                },
            )))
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

/// Validated time grid of a crane request.
#[derive(Debug, Clone, Copy)]
pub struct Grid {
    /// RK4 step.
    pub step: f64,
    /// Output step.
    pub output_step: f64,
    /// `output_step / step`.
    pub ratio: usize,
    /// Verification substeps per step.
    pub substeps: usize,
    /// Steps of the plan.
    pub n_steps: usize,
    /// End of the series.
    pub end_time: f64,
}

/// Validate `step`, `output_step` and the verification substeps against the reference's length and the budget.
pub fn grid_from_wire(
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

// ---------------------------------------------------------------- computation

/// The parts of a planned or shaped platform motion that every crane endpoint returns.
#[derive(Debug, Clone)]
pub struct Verified {
    /// Metrics of the motion executed from the decimated points.
    pub metrics: CraneMetrics,
    /// Metrics of the motion at `step`.
    pub metrics_at_step: CraneMetrics,
    /// The simulated load under the decimated motion.
    pub simulated: SwingSimulation,
}

/// Verify platform positions at `grid.step` (as planned) and decimated (as executed).
pub fn verify_positions(
    crane: &Crane,
    reference: &dyn Reference,
    grid: &Grid,
    x: &[f64],
    y: &[f64],
    budget: &Budget,
) -> Result<Verified, ApiError> {
    let h = grid.step / grid.substeps as f64;
    let index = sim::reference_path(reference, grid.step);
    let fine = PlatformSpline::through(0.0, grid.step, x, y);
    let (metrics_at_step, _) = sim::verify_crane(
        crane,
        reference,
        &index,
        &fine,
        grid.end_time,
        h,
        grid.substeps,
        budget,
    )?;
    let xd: Vec<f64> = x.iter().step_by(grid.ratio).copied().collect();
    let yd: Vec<f64> = y.iter().step_by(grid.ratio).copied().collect();
    let coarse = PlatformSpline::through(0.0, grid.output_step, &xd, &yd);
    let (metrics, simulated) = sim::verify_crane(
        crane,
        reference,
        &index,
        &coarse,
        grid.end_time,
        h,
        grid.substeps,
        budget,
    )?;
    Ok(Verified {
        metrics,
        metrics_at_step,
        simulated,
    })
}

/// Metrics on the wire, with the plan's peaks and the limit check.
pub fn metrics_wire(
    m: &CraneMetrics,
    peaks: (f64, f64, Option<f64>),
    limits: &Limits,
) -> MetricsWire {
    let mut violations = Vec::new();
    if let Some(v) = limits.platform_speed.filter(|v| peaks.0 > *v) {
        violations.push(format!(
            "peak platform speed {:.4} m/s exceeds the limit {v} m/s",
            peaks.0
        ));
    }
    if let Some(a) = limits.platform_acceleration.filter(|a| peaks.1 > *a) {
        violations.push(format!(
            "peak platform acceleration {:.4} m/s^2 exceeds the limit {a} m/s^2",
            peaks.1
        ));
    }
    MetricsWire {
        max_tracking_error: m.max_tracking_error,
        rms_tracking_error: m.rms_tracking_error,
        max_tracking_error_xy: m.max_tracking_error_xy,
        rms_tracking_error_xy: m.rms_tracking_error_xy,
        max_contour_error: m.max_contour_error,
        rms_contour_error: m.rms_contour_error,
        residual_swing: m.residual_swing,
        residual_swing_angle: m.residual_swing_angle,
        peak_platform_speed: peaks.0,
        peak_platform_acceleration: peaks.1,
        peak_force: peaks.2,
        within_limits: violations.is_empty(),
        limit_violations: violations,
    }
}

/// Decimate a series sampled at `step` to every `ratio`-th sample.
pub fn decimate<T: Copy, U>(v: &[T], ratio: usize, f: impl Fn(T) -> U) -> Vec<U> {
    v.iter().step_by(ratio).map(|&x| f(x)).collect()
}

/// The simulated load at the output samples.
pub fn simulated_at_output(sim: &SwingSimulation, grid: &Grid) -> XySeries {
    let stride = grid.ratio * grid.substeps;
    XySeries {
        x: decimate(&sim.load[0], stride, |v| v),
        y: decimate(&sim.load[1], stride, |v| v),
    }
}

/// `POST /v1/crane/plan`.
pub struct PlanEndpoint;

impl Endpoint for PlanEndpoint {
    const NAME: &'static str = "crane/plan";
    type Request = PlanRequest;
    type Response = PlanResponse;

    fn compute(req: PlanRequest, budget: &Budget) -> Result<PlanResponse, ApiError> {
        let mut c = Check::new();
        let crane = crane_from_wire(&req.crane, "/crane", &mut c);
        let reference = reference_from_wire(&req.path, &req.timing, &mut c);
        let grid = grid_from_wire(
            req.step,
            req.output_step,
            req.verification_substeps,
            reference.as_deref(),
            &mut c,
        );
        let margin = req.rk4_margin.unwrap_or(DEFAULT_RK4_MARGIN);
        c.require(
            margin.is_finite() && margin > 0.0 && margin <= 2.5,
            "/rk4_margin",
            "must lie in (0, 2.5]",
        );
        let lw = req.limits.unwrap_or_default();
        if let Some(v) = lw.platform_speed {
            c.positive("/limits/platform_speed", v);
        }
        if let Some(a) = lw.platform_acceleration {
            c.positive("/limits/platform_acceleration", a);
        }
        if let Some(b) = req.beta {
            c.open_interval("/beta", b, 0.0, 1.0);
        }
        c.finish()?;
        let (crane, reference, grid) = (crane.unwrap(), reference.unwrap(), grid.unwrap());
        let limits = Limits {
            platform_speed: lw.platform_speed,
            platform_acceleration: lw.platform_acceleration,
        };

        let searches = if req.beta.is_none()
            && (limits.platform_speed.is_some() || limits.platform_acceleration.is_some())
        {
            planning::MAX_LIMIT_PLANS as f64
        } else {
            1.0
        };
        let work = grid.n_steps as f64 * (searches + 2.0 * grid.substeps as f64);
        budget.admit(work, "/step", "integration steps")?;

        let (plan, rule, bound) = match req.beta {
            Some(beta) => {
                check_integrable(&crane, beta, grid.step)?;
                let p = planning::plan(
                    &crane,
                    reference.as_ref(),
                    beta,
                    grid.step,
                    grid.n_steps,
                    budget,
                )?;
                (
                    p,
                    BetaRule::Given,
                    planning::integrator_bound(&crane, grid.step, margin),
                )
            }
            None => {
                let choice = planning::choose_beta(
                    &crane,
                    reference.as_ref(),
                    grid.step,
                    grid.n_steps,
                    margin,
                    &limits,
                    budget,
                )?;
                (choice.plan, choice.rule, Some(choice.integrator_bound))
            }
        };
        let x = decimate(&plan.platform[0], 1, |k| k.p);
        let y = decimate(&plan.platform[1], 1, |k| k.p);
        let v = verify_positions(&crane, reference.as_ref(), &grid, &x, &y, budget)?;
        Ok(build_response(
            &crane, &plan, rule, bound, margin, &grid, &v, &limits,
        ))
    }

    fn csv(r: &PlanResponse) -> Option<String> {
        Some(plan_csv(r))
    }

    fn svg(r: &PlanResponse) -> Option<String> {
        Some(plan_svg(r, "Crane plan (stable inversion)"))
    }
}

/// A given beta must be integrable by RK4 at the step (Section 7.2.2: numerical stability).
fn check_integrable(crane: &Crane, beta: f64, step: f64) -> Result<(), ApiError> {
    let poles = planning::internal_dynamics_poles(crane, beta);
    let worst = poles
        .iter()
        .map(|p| crate::numeric::rk4::rk4_amplification(step, p.re, p.im))
        .fold(0.0, f64::max);
    if worst > 1.0 {
        let bound = planning::integrator_bound(crane, step, DEFAULT_RK4_MARGIN);
        return Err(ApiError::invalid(
            "/beta",
            format!(
                "beta = {beta} is stable, but RK4 at step {step} s cannot integrate its internal dynamics (pole {:.1}{:+.1}i, amplification {worst:.3} > 1); {}",
                poles[0].re,
                poles[0].im,
                match bound {
                    Some(b) => format!("choose beta <= {b:.6} or a smaller step"),
                    None => "choose a smaller step".into(),
                }
            ),
        ));
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn build_response(
    crane: &Crane,
    plan: &CranePlan,
    rule: BetaRule,
    bound: Option<f64>,
    margin: f64,
    grid: &Grid,
    v: &Verified,
    limits: &Limits,
) -> PlanResponse {
    let r = grid.ratio;
    let n = grid.n_steps / r + 1;
    let peaks = (plan.peak_speed, plan.peak_acceleration, plan.peak_force);
    PlanResponse {
        t: (0..n).map(|k| k as f64 * grid.output_step).collect(),
        platform: PlatformSeries {
            x: decimate(&plan.platform[0], r, |k| k.p),
            y: decimate(&plan.platform[1], r, |k| k.p),
            vx: decimate(&plan.platform[0], r, |k| k.v),
            vy: decimate(&plan.platform[1], r, |k| k.v),
            ax: decimate(&plan.platform[0], r, |k| k.a),
            ay: decimate(&plan.platform[1], r, |k| k.a),
        },
        load_reference: XySeries {
            x: decimate(&plan.load_reference[0], r, |v| v),
            y: decimate(&plan.load_reference[1], r, |v| v),
        },
        load_simulated: simulated_at_output(&v.simulated, grid),
        swing: SwingSeries {
            theta_x: decimate(&plan.swing[0], r, |v| v),
            theta_y: decimate(&plan.swing[1], r, |v| v),
        },
        forces: plan.forces.as_ref().map(|f| ForceSeries {
            x: decimate(&f[0], r, |v| v),
            y: decimate(&f[1], r, |v| v),
        }),
        settings: PlanSettings {
            beta: plan.beta,
            beta_rule: match rule {
                BetaRule::Given => "given",
                BetaRule::Integrator => "integrator",
                BetaRule::Limits => "limits",
                BetaRule::LimitsUnmet => "limits_unmet",
            }
            .into(),
            beta_integrator_bound: bound,
            rk4_ratio: planning::rk4_ratio(crane, plan.beta, grid.step),
            rk4_margin: margin,
            step: grid.step,
            output_step: grid.output_step,
            verification_step: grid.step / grid.substeps as f64,
            reconstruction: RECONSTRUCTION.into(),
            end_time: grid.end_time,
        },
        metrics: metrics_wire(&v.metrics, peaks, limits),
        metrics_at_step: metrics_wire(&v.metrics_at_step, peaks, limits),
        internal_dynamics_poles: planning::internal_dynamics_poles(crane, plan.beta)
            .iter()
            .map(|p| ComplexWire { re: p.re, im: p.im })
            .collect(),
    }
}

/// The assumed controller reconstruction, stated in every response.
pub const RECONSTRUCTION: &str =
    "clamped cubic spline through the platform positions at output_step (zero end velocity); the load simulated by RK4 of Eq. 144";

/// CSV of a crane plan: one row per output sample, ready for a controller's point table.
pub fn plan_csv(r: &PlanResponse) -> String {
    let mut s = String::with_capacity(r.t.len() * 160);
    s.push_str("t,platform_x,platform_y,platform_vx,platform_vy,platform_ax,platform_ay,load_ref_x,load_ref_y,load_sim_x,load_sim_y,theta_x,theta_y");
    if r.forces.is_some() {
        s.push_str(",force_x,force_y");
    }
    s.push('\n');
    use std::fmt::Write;
    for i in 0..r.t.len() {
        let p = &r.platform;
        let _ = write!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.t[i],
            p.x[i],
            p.y[i],
            p.vx[i],
            p.vy[i],
            p.ax[i],
            p.ay[i],
            r.load_reference.x[i],
            r.load_reference.y[i],
            r.load_simulated.x[i],
            r.load_simulated.y[i],
            r.swing.theta_x[i],
            r.swing.theta_y[i]
        );
        if let Some(f) = &r.forces {
            let _ = write!(s, ",{},{}", f.x[i], f.y[i]);
        }
        s.push('\n');
    }
    s
}

/// SVG of a crane plan: the paths in the plane, and the load tracking error over time.
pub fn plan_svg(r: &PlanResponse, title: &str) -> String {
    crane_paths_svg(
        title,
        "platform",
        &r.t,
        &r.load_reference,
        &r.platform.x,
        &r.platform.y,
        &r.load_simulated,
    )
}

/// The crane chart every crane endpoint draws: reference, platform and simulated load in the
/// plane, and the load tracking error [mm] over time.
pub fn crane_paths_svg(
    title: &str,
    platform_label: &str,
    t: &[f64],
    reference: &XySeries,
    platform_x: &[f64],
    platform_y: &[f64],
    simulated: &XySeries,
) -> String {
    let err: Vec<f64> = (0..t.len())
        .map(|i| 1e3 * (simulated.x[i] - reference.x[i]).hypot(simulated.y[i] - reference.y[i]))
        .collect();
    plot::render(
        &[
            Chart {
                title: title.into(),
                x_label: "x [m]".into(),
                y_label: "y [m]".into(),
                series: vec![
                    Series::new(
                        "load reference",
                        reference.x.clone(),
                        reference.y.clone(),
                        Style::Line,
                    ),
                    Series::new(
                        platform_label,
                        platform_x.to_vec(),
                        platform_y.to_vec(),
                        Style::Dashed,
                    ),
                    Series::new(
                        "load (simulated)",
                        simulated.x.clone(),
                        simulated.y.clone(),
                        Style::Line,
                    ),
                ],
                circles: vec![],
                equal_aspect: true,
            },
            Chart {
                title: "Load tracking error".into(),
                x_label: "t [s]".into(),
                y_label: "|load - reference| [mm]".into(),
                series: vec![Series::new("tracking error", t.to_vec(), err, Style::Line)],
                circles: vec![],
                equal_aspect: false,
            },
        ],
        720.0,
        480.0,
    )
}

post_endpoint! {
    /// Plan platform motion for an overhead crane (thesis Chapter 7).
    ///
    /// Stable inversion of the crane's internal dynamics with output redefinition (beta, Eq. 151):
    /// returns the platform reference (Eq. 152) at `output_step` for upload to the controller, the
    /// platform forces (Eq. 153) when the platform masses are given, and `metrics` from simulating the
    /// true crane under the motion as executed from the decimated points. `Accept: text/csv` (or
    /// `?format=csv`) gives the point table; `image/svg+xml` a plot.
    plan: PlanEndpoint, "/v1/crane/plan", tag "crane",
    PlanRequest => PlanResponse,
    ok "The plan, verified by simulation",
    invalid "Invalid request, or too large to compute"
}
