//! `GET /metrics`: counters and histograms in the Prometheus text exposition format (version
//! 0.0.4), written by hand (a few counters do not need a metrics crate).
//!
//! - `tiptrack_http_requests_total{endpoint, method, status}`: every answered request; `endpoint`
//!   is the route template (`/v1/crane/plan`), `unmatched` for paths with no route, so that a
//!   fuzzer's random paths cannot grow the label set.
//! - `tiptrack_compute_seconds{endpoint}`: histogram of the computations' wall time.
//! - `tiptrack_rejections_total{reason}`: requests refused before any computation
//!   (`overloaded`, `draining`, `body_too_large`, `unsupported_media_type`, `unauthorized`, `jobs_full`).
//! - `tiptrack_deadline_hits_total{endpoint}`, `tiptrack_cancelled_total{endpoint}`.
//! - gauges `tiptrack_slots_total`, `tiptrack_slots_in_use`, `tiptrack_computations_running`,
//!   `tiptrack_computations_wedged`, `tiptrack_ready`.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// Upper bounds (seconds) of the computation-time histogram's buckets.
pub(crate) const BUCKETS: [f64; 14] = [
    0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 20.0, 30.0, 60.0,
];

#[derive(Debug, Clone, Default)]
struct Histogram {
    /// Non-cumulative counts per bucket of [`BUCKETS`], then the overflow.
    counts: [u64; BUCKETS.len() + 1],
    sum: f64,
}

impl Histogram {
    fn observe(&mut self, seconds: f64) {
        let i = BUCKETS
            .iter()
            .position(|b| seconds <= *b)
            .unwrap_or(BUCKETS.len());
        self.counts[i] += 1;
        self.sum += seconds;
    }
}

#[derive(Debug, Default)]
struct Tables {
    requests: BTreeMap<(String, String, u16), u64>,
    compute: BTreeMap<&'static str, Histogram>,
    rejections: BTreeMap<&'static str, u64>,
    deadline_hits: BTreeMap<&'static str, u64>,
    cancelled: BTreeMap<&'static str, u64>,
}

/// One computation's "deadline already counted" flag, shared by the computation and its handler.
#[derive(Debug, Default)]
pub(crate) struct DeadlineOnce(AtomicBool);

/// The service's counters. Shared by the middleware and the handlers.
#[derive(Debug)]
pub struct Metrics {
    tables: Mutex<Tables>,
    started: Instant,
    /// Rate limit of the overload warning: time of the last line (ms since `started`) and the
    /// 503s since.
    last_warning_ms: AtomicU64,
    unlogged_503: AtomicU64,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics {
            tables: Mutex::default(),
            started: Instant::now(),
            last_warning_ms: AtomicU64::new(0),
            unlogged_503: AtomicU64::new(0),
        }
    }
}

/// The gauges read at scrape time.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Gauges {
    /// Computation slots.
    pub slots_total: usize,
    /// Slots held now.
    pub slots_in_use: usize,
    /// Computations registered now.
    pub running: usize,
    /// Computations well past their time limit.
    pub wedged: usize,
    /// Whether `/readyz` says ready.
    pub ready: bool,
}

/// At most one overload warning per this interval.
pub(crate) const WARNING_INTERVAL: Duration = Duration::from_secs(5);

impl Metrics {
    fn lock(&self) -> MutexGuard<'_, Tables> {
        self.tables.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Count an answered request.
    pub fn request(&self, endpoint: &str, method: &str, status: u16) {
        *self
            .lock()
            .requests
            .entry((endpoint.to_string(), method.to_string(), status))
            .or_insert(0) += 1;
    }

    /// Record a computation's wall time.
    pub fn compute_time(&self, endpoint: &'static str, elapsed: Duration) {
        self.lock()
            .compute
            .entry(endpoint)
            .or_default()
            .observe(elapsed.as_secs_f64());
    }

    /// Count a request refused before computing.
    pub fn reject(&self, reason: &'static str) {
        *self.lock().rejections.entry(reason).or_insert(0) += 1;
    }

    /// Count a computation stopped by its time limit.
    pub fn deadline_hit(&self, endpoint: &'static str) {
        *self.lock().deadline_hits.entry(endpoint).or_insert(0) += 1;
    }

    /// Count a computation's deadline hit once, through its [`DeadlineOnce`]: both the
    /// computation (which saw its deadline) and the handler (which answered at the deadline
    /// without waiting for it) report it, and on a loaded machine both can happen.
    pub(crate) fn deadline_hit_once(&self, once: &DeadlineOnce, endpoint: &'static str) {
        if !once.0.swap(true, Ordering::AcqRel) {
            self.deadline_hit(endpoint);
        }
    }

    /// Count a computation cancelled (client gone, shutdown).
    pub fn cancelled(&self, endpoint: &'static str) {
        *self.lock().cancelled.entry(endpoint).or_insert(0) += 1;
    }

    /// A 503 was answered: returns `Some(n)` when a warning line is due now (n = the 503s it
    /// covers), `None` while within `WARNING_INTERVAL` (5 s) of the last one.
    pub fn unavailable(&self) -> Option<u64> {
        self.unlogged_503.fetch_add(1, Ordering::Relaxed);
        let now = self.started.elapsed().as_millis() as u64 + 1;
        let last = self.last_warning_ms.load(Ordering::Relaxed);
        let interval = WARNING_INTERVAL.as_millis() as u64;
        if last != 0 && now < last + interval {
            return None;
        }
        if self
            .last_warning_ms
            .compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed)
            .is_err()
        {
            return None;
        }
        Some(self.unlogged_503.swap(0, Ordering::Relaxed))
    }

    /// Requests answered with `status` so far, over all endpoints and methods.
    pub fn requests_with_status(&self, status: u16) -> u64 {
        self.lock()
            .requests
            .iter()
            .filter(|((_, _, s), _)| *s == status)
            .map(|(_, n)| n)
            .sum()
    }

    /// The Prometheus text exposition.
    pub(crate) fn render(&self, g: Gauges) -> String {
        let t = self.lock();
        let mut out = String::new();
        let family = |out: &mut String, name: &str, kind: &str, help: &str| {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}");
        };
        family(
            &mut out,
            "tiptrack_http_requests_total",
            "counter",
            "HTTP requests answered, by route, method and status.",
        );
        for ((endpoint, method, status), n) in &t.requests {
            let _ = writeln!(
                out,
                "tiptrack_http_requests_total{{endpoint=\"{}\",method=\"{}\",status=\"{status}\"}} {n}",
                escape(endpoint),
                escape(method)
            );
        }
        family(
            &mut out,
            "tiptrack_compute_seconds",
            "histogram",
            "Wall time of computations, by endpoint.",
        );
        for (endpoint, h) in &t.compute {
            let mut cumulative = 0;
            for (i, b) in BUCKETS.iter().enumerate() {
                cumulative += h.counts[i];
                let _ = writeln!(
                    out,
                    "tiptrack_compute_seconds_bucket{{endpoint=\"{endpoint}\",le=\"{b}\"}} {cumulative}"
                );
            }
            cumulative += h.counts[BUCKETS.len()];
            let _ = writeln!(
                out,
                "tiptrack_compute_seconds_bucket{{endpoint=\"{endpoint}\",le=\"+Inf\"}} {cumulative}\n\
                 tiptrack_compute_seconds_sum{{endpoint=\"{endpoint}\"}} {}\n\
                 tiptrack_compute_seconds_count{{endpoint=\"{endpoint}\"}} {cumulative}",
                h.sum
            );
        }
        family(
            &mut out,
            "tiptrack_rejections_total",
            "counter",
            "Requests refused before computing, by reason.",
        );
        for (reason, n) in &t.rejections {
            let _ = writeln!(out, "tiptrack_rejections_total{{reason=\"{reason}\"}} {n}");
        }
        family(
            &mut out,
            "tiptrack_deadline_hits_total",
            "counter",
            "Computations stopped by the time limit, by endpoint.",
        );
        for (endpoint, n) in &t.deadline_hits {
            let _ = writeln!(
                out,
                "tiptrack_deadline_hits_total{{endpoint=\"{endpoint}\"}} {n}"
            );
        }
        family(
            &mut out,
            "tiptrack_cancelled_total",
            "counter",
            "Computations cancelled (client gone, shutdown), by endpoint.",
        );
        for (endpoint, n) in &t.cancelled {
            let _ = writeln!(
                out,
                "tiptrack_cancelled_total{{endpoint=\"{endpoint}\"}} {n}"
            );
        }
        let gauges = [
            (
                "tiptrack_slots_total",
                "Computation slots.",
                g.slots_total as f64,
            ),
            (
                "tiptrack_slots_in_use",
                "Computation slots in use.",
                g.slots_in_use as f64,
            ),
            (
                "tiptrack_computations_running",
                "Computations running.",
                g.running as f64,
            ),
            (
                "tiptrack_computations_wedged",
                "Computations running well past their time limit.",
                g.wedged as f64,
            ),
            (
                "tiptrack_ready",
                "1 when /readyz answers ready.",
                if g.ready { 1.0 } else { 0.0 },
            ),
        ];
        for (name, help, v) in gauges {
            family(&mut out, name, "gauge", help);
            let _ = writeln!(out, "{name} {v}");
        }
        out
    }
}

/// Escape a label value (backslash, quote, newline).
fn escape(v: &str) -> String {
    v.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gauges() -> Gauges {
        Gauges {
            slots_total: 4,
            slots_in_use: 1,
            running: 1,
            wedged: 0,
            ready: true,
        }
    }

    #[test]
    fn histogram_buckets_are_cumulative_and_count_everything() {
        let m = Metrics::default();
        for s in [0.001, 0.02, 0.02, 3.0, 100.0] {
            m.compute_time("crane/plan", Duration::from_secs_f64(s));
        }
        let text = m.render(gauges());
        assert!(text
            .contains("tiptrack_compute_seconds_bucket{endpoint=\"crane/plan\",le=\"0.005\"} 1\n"));
        assert!(text
            .contains("tiptrack_compute_seconds_bucket{endpoint=\"crane/plan\",le=\"0.025\"} 3\n"));
        assert!(
            text.contains("tiptrack_compute_seconds_bucket{endpoint=\"crane/plan\",le=\"5\"} 4\n")
        );
        assert!(text
            .contains("tiptrack_compute_seconds_bucket{endpoint=\"crane/plan\",le=\"+Inf\"} 5\n"));
        assert!(text.contains("tiptrack_compute_seconds_count{endpoint=\"crane/plan\"} 5\n"));
        let sum: f64 = text
            .lines()
            .find(|l| l.starts_with("tiptrack_compute_seconds_sum"))
            .and_then(|l| l.rsplit(' ').next())
            .and_then(|v| v.parse().ok())
            .unwrap();
        assert!((sum - 103.041).abs() < 1e-9);
    }

    #[test]
    fn counters_and_gauges_are_exposed_with_labels() {
        let m = Metrics::default();
        m.request("/v1/crane/plan", "POST", 200);
        m.request("/v1/crane/plan", "POST", 200);
        m.request("unmatched", "GET", 404);
        m.reject("overloaded");
        m.deadline_hit("receptance/analyze");
        let text = m.render(gauges());
        assert!(text.contains(
            "tiptrack_http_requests_total{endpoint=\"/v1/crane/plan\",method=\"POST\",status=\"200\"} 2\n"
        ));
        assert!(text.contains("tiptrack_rejections_total{reason=\"overloaded\"} 1\n"));
        assert!(text.contains("tiptrack_deadline_hits_total{endpoint=\"receptance/analyze\"} 1\n"));
        assert!(text.contains("tiptrack_slots_in_use 1\n"));
        assert!(text.contains("# TYPE tiptrack_compute_seconds histogram\n"));
        assert_eq!(m.requests_with_status(200), 2);
        // Every sample line is `name{labels} value` or `name value` with a numeric value.
        for line in text.lines().filter(|l| !l.starts_with('#')) {
            let v = line.rsplit(' ').next().unwrap();
            assert!(v.parse::<f64>().is_ok(), "{line}");
        }
    }

    #[test]
    fn overload_warnings_are_rate_limited_and_count_what_they_cover() {
        let m = Metrics::default();
        assert_eq!(m.unavailable(), Some(1));
        let logged: Vec<_> = (0..1000).filter_map(|_| m.unavailable()).collect();
        assert!(logged.is_empty(), "within the interval nothing is logged");
        assert_eq!(m.unlogged_503.load(Ordering::Relaxed), 1000);
    }

    #[test]
    fn label_values_are_escaped() {
        assert_eq!(escape("a\"b\\c\nd"), "a\\\"b\\\\c\\nd");
    }
}
