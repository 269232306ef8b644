//! The computations running right now: what shutdown cancels and what `/readyz` calls wedged.
//!
//! Every computation registers its [`Cancel`] here for as long as its blocking task runs (the
//! [`Registration`] lives inside that task, next to the slot's permit). Shutdown calls
//! [`Running::cancel_all`]; a computation still registered well past its time limit is *wedged*
//! (a solver loop that does not check its [`Cancel`]), which `/readyz` and `/metrics` report.
//!
//! The handler itself holds a [`CancelOnDrop`]: when the client goes away, hyper drops the
//! handler's future, the guard cancels, and the blocking task stops at its next check.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use crate::cancel::Cancel;

#[derive(Debug, Default)]
struct Inner {
    next: u64,
    entries: HashMap<u64, (&'static str, Cancel)>,
}

/// The registry of running computations, shared by the handlers and the server's shutdown.
#[derive(Debug, Default)]
pub struct Running {
    inner: Mutex<Inner>,
    draining: AtomicBool,
}

impl Running {
    /// An empty registry.
    pub fn new() -> Arc<Running> {
        Arc::new(Running::default())
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding this lock cannot leave the map inconsistent (single insert/remove).
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Register a computation of `endpoint`; it stays registered until the returned value drops.
    pub fn register(self: &Arc<Self>, endpoint: &'static str, cancel: Cancel) -> Registration {
        let mut inner = self.lock();
        let id = inner.next;
        inner.next += 1;
        inner.entries.insert(id, (endpoint, cancel));
        Registration {
            id,
            running: Arc::clone(self),
        }
    }

    /// Computations registered now.
    pub fn len(&self) -> usize {
        self.lock().entries.len()
    }

    /// Whether nothing runs.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Computations still running more than `margin` past their own time limit.
    pub fn wedged(&self, margin: Duration) -> usize {
        self.lock()
            .entries
            .values()
            .filter(|(_, c)| c.limit().is_some_and(|l| c.elapsed() > l + margin))
            .count()
    }

    /// Cancel every running computation; returns how many there were.
    pub fn cancel_all(&self) -> usize {
        let inner = self.lock();
        for (_, c) in inner.entries.values() {
            c.cancel();
        }
        inner.entries.len()
    }

    /// Mark the service as shutting down: `/readyz` says not ready, new computations get 503.
    pub fn drain(&self) {
        self.draining.store(true, Ordering::Relaxed);
    }

    /// Whether [`Running::drain`] was called.
    pub fn is_draining(&self) -> bool {
        self.draining.load(Ordering::Relaxed)
    }
}

/// A computation's entry in [`Running`]; removes it on drop.
#[derive(Debug)]
pub struct Registration {
    id: u64,
    running: Arc<Running>,
}

impl Drop for Registration {
    fn drop(&mut self) {
        self.running.lock().entries.remove(&self.id);
    }
}

/// Cancels its [`Cancel`] when dropped, unless [`CancelOnDrop::disarm`]ed: held by the handler,
/// so that a client that disconnects (hyper drops the handler's future) stops its computation.
#[derive(Debug)]
pub struct CancelOnDrop(Option<Cancel>);

impl CancelOnDrop {
    /// Guard `cancel`.
    pub fn new(cancel: Cancel) -> Self {
        CancelOnDrop(Some(cancel))
    }

    /// The computation ended normally: do not cancel.
    pub fn disarm(mut self) {
        self.0 = None;
    }
}

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        if let Some(c) = self.0.take() {
            c.cancel();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registrations_come_and_go_and_shutdown_cancels_them_all() {
        let running = Running::new();
        let (a, b) = (Cancel::never(), Cancel::never());
        let ra = running.register("x", a.clone());
        let rb = running.register("y", b.clone());
        assert_eq!(running.len(), 2);
        drop(ra);
        assert_eq!(running.len(), 1);
        assert_eq!(running.cancel_all(), 1);
        assert!(b.is_cancelled());
        assert!(!a.is_cancelled());
        drop(rb);
        assert!(running.is_empty());
    }

    #[test]
    fn a_computation_past_its_limit_is_wedged() {
        let running = Running::new();
        let c = Cancel::with_limit(Duration::from_millis(1));
        let _r = running.register("x", c);
        let _fresh = running.register("y", Cancel::with_limit(Duration::from_secs(60)));
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(running.wedged(Duration::from_millis(5)), 1);
        assert_eq!(running.wedged(Duration::from_secs(5)), 0);
    }

    #[test]
    fn the_guard_cancels_unless_disarmed() {
        let c = Cancel::never();
        drop(CancelOnDrop::new(c.clone()));
        assert!(c.is_cancelled());
        let d = Cancel::never();
        CancelOnDrop::new(d.clone()).disarm();
        assert!(!d.is_cancelled());
    }
}
