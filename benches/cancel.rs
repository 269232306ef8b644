//! What progress and cancellation cost: a tight loop bare, with `Cancel::check` every
//! iteration, and with `check` + `report` every iteration (the worst use; the solvers report far
//! less often); then a real solve, `crane/plan` test 1 (plan + both verifications), under
//! `Cancel::never()` and under a deadline with a thread polling its progress every millisecond,
//! as a job or the CLI bar does.

use std::hint::black_box;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use tiptrack::cancel::Cancel;
use tiptrack::contract::{Budget, Endpoint};
use tiptrack::http::crane::wire::PlanRequest;
use tiptrack::http::crane::PlanEndpoint;

const N: usize = 100_000;

/// One iteration of a cheap recurrence (a few flops), so the loop is not optimised away.
#[inline(always)]
fn work(x: f64, i: usize) -> f64 {
    x.mul_add(0.999_999, (i & 7) as f64 * 1e-9)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("cancel: 100k-iteration loop");
    g.bench_function("bare", |b| {
        b.iter(|| {
            let mut x = 1.0;
            for i in 0..N {
                x = work(x, i);
            }
            black_box(x)
        })
    });
    let limited = Cancel::with_limit(Duration::from_secs(3600));
    g.bench_function("check every iteration (deadline set)", |b| {
        b.iter(|| {
            let mut x = 1.0;
            for i in 0..N {
                if limited.check().is_err() {
                    break;
                }
                x = work(x, i);
            }
            black_box(x)
        })
    });
    g.bench_function("check + report every iteration (deadline set)", |b| {
        b.iter(|| {
            let c = Cancel::with_limit(Duration::from_secs(3600));
            let mut x = 1.0;
            for i in 0..N {
                if c.check().is_err() {
                    break;
                }
                c.report(i as f64 / N as f64);
                x = work(x, i);
            }
            black_box(x)
        })
    });
    g.finish();

    let body = std::fs::read_to_string(format!(
        "{}/examples/crane-plan-test1-circle-8s.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let mut g = c.benchmark_group("cancel: crane/plan test1 (plan + verification)");
    g.sample_size(20);
    g.bench_function("Cancel::never()", |b| {
        b.iter(|| {
            let req: PlanRequest = serde_json::from_str(&body).unwrap();
            PlanEndpoint::compute(req, &Budget::unlimited()).unwrap()
        })
    });
    g.bench_function("deadline + progress polled every 1 ms", |b| {
        b.iter(|| {
            let cancel = Cancel::with_limit(Duration::from_secs(3600));
            let done = Arc::new(AtomicBool::new(false));
            let watcher = {
                let (cancel, done) = (cancel.clone(), Arc::clone(&done));
                std::thread::spawn(move || {
                    let mut last = 0.0;
                    while !done.load(Ordering::Relaxed) {
                        last = black_box(cancel.progress()).max(last);
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    last
                })
            };
            let req: PlanRequest = serde_json::from_str(&body).unwrap();
            let r = PlanEndpoint::compute(req, &Budget::with_cancel(u64::MAX, cancel)).unwrap();
            done.store(true, Ordering::Relaxed);
            let _ = watcher.join();
            r
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
