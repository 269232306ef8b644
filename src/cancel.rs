//! One deadline, cancellation and progress handle for every long computation.
//!
//! A [`Cancel`] is handed down from whoever started the work (the HTTP handler, a job, the CLI) to
//! every solver loop. Loops call [`Cancel::check`] every few thousand iterations: it returns
//! [`Stopped`] once the deadline has passed or someone called [`Cancel::cancel`] (a client that
//! went away, a `DELETE` of a job, SIGTERM). The same loops may report how far they are with
//! [`Cancel::report`]; the handle is cheap to clone and all clones share one state.
//!
//! A [`Cancel::stage`] maps a sub-computation's own progress `[0, 1]` onto a slice of the
//! parent's, so a solver reports its own fraction without knowing where it sits in a request.
//!
//! The check is one relaxed atomic load and, every [`CLOCK_EVERY`] calls, one clock read, so it
//! is cheap enough for an inner loop.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Calls of [`Cancel::check`] between two clock reads.
pub const CLOCK_EVERY: u32 = 64;

/// Why a computation stopped before its end.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Stopped {
    /// The wall-clock limit passed.
    #[error("computation exceeded the time limit of {limit_seconds} s")]
    Deadline {
        /// The limit, in seconds.
        limit_seconds: f64,
    },
    /// Somebody asked the computation to stop (client gone, job deleted, shutdown).
    #[error("computation was cancelled")]
    Cancelled,
}

#[derive(Debug)]
struct Shared {
    started: Instant,
    limit: Option<Duration>,
    cancelled: AtomicBool,
    /// Set once the deadline has been seen to pass, so later checks need no clock.
    expired: AtomicBool,
    /// Progress fraction in [0, 1], as `f64` bits.
    progress: AtomicU64,
    /// Calls since the last clock read.
    calls: AtomicU32,
}

/// Deadline, cancellation flag and progress of one computation. Clones share the state.
#[derive(Debug, Clone)]
pub struct Cancel {
    shared: Arc<Shared>,
    /// This handle's slice `[offset, offset + scale]` of the overall progress.
    offset: f64,
    scale: f64,
}

impl Default for Cancel {
    fn default() -> Self {
        Cancel::never()
    }
}

impl Cancel {
    fn build(limit: Option<Duration>) -> Self {
        Cancel {
            shared: Arc::new(Shared {
                started: Instant::now(),
                limit,
                cancelled: AtomicBool::new(false),
                expired: AtomicBool::new(false),
                progress: AtomicU64::new(0f64.to_bits()),
                calls: AtomicU32::new(0),
            }),
            offset: 0.0,
            scale: 1.0,
        }
    }

    /// No deadline; stops only when cancelled (benchmarks, tests of the solvers themselves).
    pub fn never() -> Self {
        Cancel::build(None)
    }

    /// A deadline `limit` from now.
    pub fn with_limit(limit: Duration) -> Self {
        Cancel::build(Some(limit))
    }

    /// The time limit, if any.
    pub fn limit(&self) -> Option<Duration> {
        self.shared.limit
    }

    /// Time since the computation started.
    pub fn elapsed(&self) -> Duration {
        self.shared.started.elapsed()
    }

    /// Ask the computation (every clone of this handle) to stop at its next check.
    pub fn cancel(&self) {
        self.shared.cancelled.store(true, Ordering::Relaxed);
    }

    /// Whether [`Cancel::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.shared.cancelled.load(Ordering::Relaxed)
    }

    /// `Err` once the deadline has passed or the work was cancelled. Cheap: reads the clock only
    /// every [`CLOCK_EVERY`] calls, so call it as often as every iteration of a loop.
    pub fn check(&self) -> Result<(), Stopped> {
        let s = &*self.shared;
        if s.cancelled.load(Ordering::Relaxed) {
            return Err(Stopped::Cancelled);
        }
        let Some(limit) = s.limit else {
            return Ok(());
        };
        if s.expired.load(Ordering::Relaxed) {
            return Err(self.deadline_error(limit));
        }
        if !s
            .calls
            .fetch_add(1, Ordering::Relaxed)
            .is_multiple_of(CLOCK_EVERY)
        {
            return Ok(());
        }
        self.check_now()
    }

    /// Like [`Cancel::check`], but always reads the clock (for loops whose iterations are long).
    pub fn check_now(&self) -> Result<(), Stopped> {
        let s = &*self.shared;
        if s.cancelled.load(Ordering::Relaxed) {
            return Err(Stopped::Cancelled);
        }
        if let Some(limit) = s.limit {
            if s.expired.load(Ordering::Relaxed) || s.started.elapsed() > limit {
                s.expired.store(true, Ordering::Relaxed);
                return Err(self.deadline_error(limit));
            }
        }
        Ok(())
    }

    fn deadline_error(&self, limit: Duration) -> Stopped {
        Stopped::Deadline {
            limit_seconds: limit.as_secs_f64(),
        }
    }

    /// Report progress `fraction` in [0, 1] of this handle's own work (clamped; never decreases
    /// the overall progress).
    pub fn report(&self, fraction: f64) {
        let f = if fraction.is_finite() {
            fraction.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let overall = self.offset + self.scale * f;
        let cell = &self.shared.progress;
        let mut current = cell.load(Ordering::Relaxed);
        while f64::from_bits(current) < overall {
            match cell.compare_exchange_weak(
                current,
                overall.to_bits(),
                Ordering::Relaxed,
                Ordering::Relaxed,
            ) {
                Ok(_) => break,
                Err(now) => current = now,
            }
        }
    }

    /// Overall progress in [0, 1].
    pub fn progress(&self) -> f64 {
        f64::from_bits(self.shared.progress.load(Ordering::Relaxed))
    }

    /// A handle for a sub-computation that covers `[from, to]` of this handle's progress: its
    /// `report(0.0..=1.0)` moves the overall progress through that slice. Shares the deadline and
    /// the cancellation flag.
    pub fn stage(&self, from: f64, to: f64) -> Cancel {
        let from = from.clamp(0.0, 1.0);
        let to = to.clamp(from, 1.0);
        Cancel {
            shared: Arc::clone(&self.shared),
            offset: self.offset + self.scale * from,
            scale: self.scale * (to - from),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn never_stops_until_cancelled() {
        let c = Cancel::never();
        for _ in 0..10_000 {
            assert!(c.check().is_ok());
        }
        let clone = c.clone();
        clone.cancel();
        assert_eq!(c.check(), Err(Stopped::Cancelled));
        assert!(c.is_cancelled());
    }

    #[test]
    fn deadline_is_seen_within_clock_every_checks() {
        let c = Cancel::with_limit(Duration::from_millis(1));
        std::thread::sleep(Duration::from_millis(5));
        let stopped = (0..=CLOCK_EVERY).find(|_| c.check().is_err());
        assert!(stopped.is_some(), "the deadline must be seen");
        assert!(matches!(c.check(), Err(Stopped::Deadline { .. })));
        assert!(matches!(c.check_now(), Err(Stopped::Deadline { .. })));
    }

    #[test]
    fn stages_map_onto_the_parent_and_progress_is_monotone() {
        let c = Cancel::never();
        let first = c.stage(0.0, 0.25);
        let second = c.stage(0.25, 1.0);
        first.report(0.5);
        assert!((c.progress() - 0.125).abs() < 1e-15);
        first.report(1.0);
        second.report(0.5);
        assert!((c.progress() - 0.625).abs() < 1e-15);
        // A nested stage of a stage.
        let inner = second.stage(0.5, 1.0);
        inner.report(0.5);
        assert!((c.progress() - (0.25 + 0.75 * 0.75)).abs() < 1e-15);
        // Progress never goes backwards, and non-finite reports are ignored.
        first.report(0.0);
        first.report(f64::NAN);
        assert!((c.progress() - (0.25 + 0.75 * 0.75)).abs() < 1e-15);
    }
}
