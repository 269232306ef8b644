use std::time::Duration;

use super::{ApiError, Violation};
use crate::cancel::Cancel;

/// Default cap on the integration steps (or comparable work units) of one request.
pub const DEFAULT_MAX_STEPS: u64 = 20_000_000;
/// Default wall-clock limit of one request's computation.
pub const DEFAULT_TIME_LIMIT: Duration = Duration::from_secs(20);

/// The work one request may do: a cap on work units, checked before computing, and the request's
/// [`Cancel`] handle (deadline, cancellation, progress), which the solvers' long loops check
/// cooperatively (so a request past its time, or whose client went away, stops instead of running on).
#[derive(Debug, Clone)]
pub struct Budget {
    /// Work units (integration steps x state size is *not* implied: one unit is one step) a request may ask for.
    pub max_steps: u64,
    /// Wall-clock limit.
    pub time_limit: Duration,
    cancel: Cancel,
}

impl Default for Budget {
    fn default() -> Self {
        Budget::new(DEFAULT_MAX_STEPS, DEFAULT_TIME_LIMIT)
    }
}

impl Budget {
    /// A budget starting now.
    pub fn new(max_steps: u64, time_limit: Duration) -> Self {
        Budget {
            max_steps,
            time_limit,
            cancel: Cancel::with_limit(time_limit),
        }
    }

    /// A budget whose deadline, cancellation and progress are those of `cancel`.
    pub fn with_cancel(max_steps: u64, cancel: Cancel) -> Self {
        Budget {
            max_steps,
            time_limit: cancel.limit().unwrap_or(Duration::from_secs(u64::MAX / 4)),
            cancel,
        }
    }

    /// The deadline, cancellation and progress handle that solvers take.
    pub fn cancel(&self) -> &Cancel {
        &self.cancel
    }

    /// No limits (benchmarks, tests of the solvers themselves).
    pub fn unlimited() -> Self {
        Budget::with_cancel(u64::MAX, Cancel::never())
    }

    /// Reject up front a request that needs `steps` work units: 422 at `pointer`, stating the limit.
    pub(crate) fn admit(&self, steps: f64, pointer: &str, what: &str) -> Result<(), ApiError> {
        if !steps.is_finite() || steps > self.max_steps as f64 {
            return Err(ApiError::TooLarge(Violation::new(
                pointer,
                format!(
                    "this request needs about {} {what}; the limit is {} per request",
                    if steps.is_finite() {
                        format!("{:.0}", steps)
                    } else {
                        "infinitely many".into()
                    },
                    self.max_steps
                ),
            )));
        }
        Ok(())
    }

    /// `Err` once the time limit has passed or the work was cancelled.
    pub fn check(&self) -> Result<(), ApiError> {
        self.cancel.check().map_err(ApiError::from)
    }
}
