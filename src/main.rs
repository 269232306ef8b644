//! The `tiptrack` command: the service, the same computations without a server, and the OpenAPI document.

use std::io::{Read, Write};
use std::net::SocketAddr;
use std::process::ExitCode;

use tiptrack::contract::{Budget, Format, Output};
use tiptrack::http;

const USAGE: &str = "\
tiptrack: offline trajectory planning for underactuated machines

USAGE:
    tiptrack [serve] [--addr ADDR]      start the HTTP service (default 127.0.0.1:8080, or $TIPTRACK_ADDR)
    tiptrack run NAME REQUEST.json [--format json|csv|svg] [-o FILE] [--strict] [--shard I/N]
                 [--columns all|command] [--units si|mm] [--precision N] [--table nyquist|impulse|roots]
                                        compute NAME (e.g. crane/plan) without a server; REQUEST.json may be -;
                                        --strict exits 2 when the result misses its limits;
                                        --shard sets study.shard (shard I of N of a robustness study)
    tiptrack endpoints                  list the endpoint names
    tiptrack openapi                    print the OpenAPI document
    tiptrack --help | --version
";

fn main() -> ExitCode {
    retain_freed_memory();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cmd = args.first().map(String::as_str).unwrap_or("serve");
    match cmd {
        // `tiptrack` alone serves; `tiptrack --addr A` too.
        "serve" => serve(args.get(1..).unwrap_or(&[])),
        "--addr" => serve(&args),
        "run" => run(&args[1..]),
        "openapi" => print_out(&format!("{}\n", openapi_json())),
        "endpoints" => {
            let names: String = http::ENDPOINTS
                .iter()
                .map(|(name, _)| format!("{name}\n"))
                .collect();
            print_out(&names)
        }
        "-h" | "--help" | "help" => {
            print!("{USAGE}");
            ExitCode::SUCCESS
        }
        "-V" | "--version" => {
            println!("tiptrack {}", env!("CARGO_PKG_VERSION"));
            ExitCode::SUCCESS
        }
        other => {
            eprintln!("tiptrack: unknown command `{other}`\n\n{USAGE}");
            ExitCode::from(2)
        }
    }
}

fn openapi_json() -> String {
    http::openapi()
        .to_pretty_json()
        .expect("the OpenAPI document serialises")
}

/// Largest allocation glibc's malloc serves from its heaps instead of a fresh `mmap` (32 MiB,
/// the top of glibc's own adaptive range).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 32 << 20;
/// Free memory at the top of a heap that glibc keeps instead of returning it to the kernel
/// (64 MiB).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: libc::c_int = 64 << 20;

/// Keep freed memory in the process for the next request.
///
/// A crane plan allocates series of 14 000 to 28 000 samples (110-220 KiB each). With glibc's
/// defaults most of them come from `mmap` and go back with `munmap`, so every request pays the
/// kernel's page faults again: about 2-3 ms of system time a test-1 plan under `wrk -c4`, against
/// 0.3-0.5 ms with these two thresholds (and about 15 MiB more resident memory). An operator's
/// own `GLIBC_TUNABLES` for malloc take precedence: then this does nothing.
fn retain_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        if std::env::var("GLIBC_TUNABLES").is_ok_and(|t| t.contains("glibc.malloc.")) {
            return;
        }
        // SAFETY: `mallopt` only sets two of malloc's parameters; it is called before any other
        // thread exists, and a refused value (a return of 0) leaves glibc's default in place.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
            libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD);
        }
    }
}

fn serve(args: &[String]) -> ExitCode {
    let mut addr = std::env::var("TIPTRACK_ADDR").unwrap_or_else(|_| "127.0.0.1:8080".into());
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--addr" => match it.next() {
                Some(v) => addr = v.clone(),
                None => return usage_error("--addr needs a value"),
            },
            other => return usage_error(&format!("unknown option `{other}`")),
        }
    }
    let addr: SocketAddr = match addr.parse() {
        Ok(a) => a,
        Err(e) => return usage_error(&format!("bad address `{addr}`: {e}")),
    };
    if let Err(e) = init_logging() {
        eprintln!("tiptrack: {e}");
        return ExitCode::from(2);
    }
    let (config, settings) = match config_from_env() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("tiptrack: {e}");
            return ExitCode::from(2);
        }
    };
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("tiptrack: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let code = rt.block_on(async move {
        let listener = match tokio::net::TcpListener::bind(addr).await {
            Ok(l) => l,
            Err(e) => {
                eprintln!("tiptrack: cannot listen on {addr}: {e}");
                return ExitCode::FAILURE;
            }
        };
        let addr = listener.local_addr().unwrap_or(addr);
        tracing::info!(%addr, "tiptrack listening; docs at http://{addr}/docs");
        if config.token.is_some() {
            tracing::info!("bearer token required (TIPTRACK_TOKEN)");
        } else if !addr.ip().is_loopback() {
            tracing::warn!(%addr, "listening beyond loopback without TIPTRACK_TOKEN");
        }
        tracing::info!(
            body_limit = config.body_limit,
            max_steps = config.max_steps,
            time_limit_seconds = config.time_limit.as_secs_f64(),
            max_concurrent = config.max_concurrent,
            cors_origins = ?config.cors_origins,
            max_jobs = config.jobs.max_jobs,
            job_ttl_seconds = config.jobs.ttl.as_secs_f64(),
            ?settings,
            "limits"
        );
        let state = http::AppState::new(config, http::Running::new());
        let running = state.running().clone();
        let app = http::app_with_state(state);
        match http::serve(listener, app, running, settings, shutdown_signal()).await {
            Ok(()) => {
                tracing::info!("tiptrack stopped");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("tiptrack: server error: {e}");
                ExitCode::FAILURE
            }
        }
    });
    // A computation that ignored its cancellation still holds a blocking thread: do not wait.
    rt.shutdown_timeout(std::time::Duration::from_millis(100));
    code
}

/// Logs on standard output: `TIPTRACK_LOG_FORMAT=json` for one JSON object a line, otherwise
/// text, with colours only on a terminal. `RUST_LOG` filters (default `tiptrack=info`).
fn init_logging() -> Result<(), String> {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| "tiptrack=info".into());
    let format = std::env::var("TIPTRACK_LOG_FORMAT").unwrap_or_else(|_| "text".into());
    let builder = tracing_subscriber::fmt().with_env_filter(filter);
    match format.as_str() {
        "json" => builder
            .json()
            .flatten_event(true)
            .with_current_span(false)
            .try_init(),
        "text" | "" => builder
            .with_ansi(std::io::stdout().is_terminal())
            .try_init(),
        other => return Err(format!("TIPTRACK_LOG_FORMAT={other}: use text or json")),
    }
    .map_err(|e| format!("cannot start logging: {e}"))
}

/// Service limits from the environment: `TIPTRACK_BODY_LIMIT` (bytes), `TIPTRACK_MAX_STEPS`,
/// `TIPTRACK_TIME_LIMIT` (seconds), `TIPTRACK_MAX_CONCURRENT`, `TIPTRACK_TOKEN`,
/// `TIPTRACK_CORS_ORIGINS` (comma-separated), the jobs' limits `TIPTRACK_MAX_JOBS`,
/// `TIPTRACK_JOB_TTL` (seconds), `TIPTRACK_JOB_RESULT_BYTES`, `TIPTRACK_JOB_TIME_LIMIT`
/// (seconds; default the synchronous limit), and the connection timeouts (seconds)
/// `TIPTRACK_HEADER_TIMEOUT`, `TIPTRACK_BODY_TIMEOUT`, `TIPTRACK_IDLE_TIMEOUT`,
/// `TIPTRACK_SHUTDOWN_GRACE`.
fn config_from_env() -> Result<(http::Config, http::ServerSettings), String> {
    fn var<T: std::str::FromStr>(name: &str) -> Result<Option<T>, String> {
        match std::env::var(name) {
            Ok(v) => v
                .parse()
                .map(Some)
                .map_err(|_| format!("{name}={v} is not valid")),
            Err(_) => Ok(None),
        }
    }
    let mut c = http::Config::default();
    if let Some(v) = var("TIPTRACK_BODY_LIMIT")? {
        c.body_limit = v;
    }
    if let Some(v) = var("TIPTRACK_MAX_STEPS")? {
        c.max_steps = v;
    }
    let seconds = |name: &str| -> Result<Option<std::time::Duration>, String> {
        match var::<f64>(name)? {
            Some(v) if v > 0.0 && v.is_finite() && v < 1e9 => {
                Ok(Some(std::time::Duration::from_secs_f64(v)))
            }
            Some(_) => Err(format!("{name} must be a positive number of seconds")),
            None => Ok(None),
        }
    };
    if let Some(v) = seconds("TIPTRACK_TIME_LIMIT")? {
        c.time_limit = v;
    }
    if let Some(v) = var::<usize>("TIPTRACK_MAX_CONCURRENT")? {
        c.max_concurrent = v.max(1);
    }
    if let Ok(t) = std::env::var("TIPTRACK_TOKEN") {
        let t = t.trim().to_string();
        if !t.is_empty() {
            c.token = Some(t);
        }
    }
    if let Ok(list) = std::env::var("TIPTRACK_CORS_ORIGINS") {
        c.cors_origins = list
            .split(',')
            .map(|o| o.trim().trim_end_matches('/').to_string())
            .filter(|o| !o.is_empty())
            .collect();
        if let Some(bad) = c
            .cors_origins
            .iter()
            .find(|o| !(o.starts_with("http://") || o.starts_with("https://")))
        {
            return Err(format!(
                "TIPTRACK_CORS_ORIGINS: `{bad}` is not an origin (scheme://host[:port])"
            ));
        }
    }
    if let Some(v) = seconds("TIPTRACK_BODY_TIMEOUT")? {
        c.body_timeout = v;
    }
    if let Some(v) = var::<usize>("TIPTRACK_MAX_JOBS")? {
        c.jobs.max_jobs = v;
    }
    if let Some(v) = seconds("TIPTRACK_JOB_TTL")? {
        c.jobs.ttl = v;
    }
    if let Some(v) = var::<usize>("TIPTRACK_JOB_RESULT_BYTES")? {
        c.jobs.max_result_bytes = v;
    }
    if let Some(v) = seconds("TIPTRACK_JOB_TIME_LIMIT")? {
        c.jobs.time_limit = Some(v);
    }
    let mut s = http::ServerSettings::default();
    if let Some(v) = seconds("TIPTRACK_HEADER_TIMEOUT")? {
        s.header_read_timeout = v;
    }
    if let Some(v) = seconds("TIPTRACK_IDLE_TIMEOUT")? {
        s.idle_timeout = v;
    }
    if let Some(v) = seconds("TIPTRACK_SHUTDOWN_GRACE")? {
        s.grace = v;
    }
    // A client waits silently for its answer: the idle timeout must not cut it off.
    s.idle_timeout = s
        .idle_timeout
        .max(c.time_limit + std::time::Duration::from_secs(5));
    Ok((c, s))
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutdown signal received");
}

fn run(args: &[String]) -> ExitCode {
    let (mut name, mut input, mut format, mut output) = (None, None, Format::Json, None);
    let mut shard: Option<(u64, u64)> = None;
    let (mut columns, mut units, mut precision, mut strict) = (None, None, None, None);
    let mut table: Option<String> = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--strict" => strict = Some("true".to_string()),
            "--table" => match it.next() {
                Some(v) => table = Some(v.clone()),
                None => return usage_error("--table needs a value"),
            },
            "--columns" | "--units" | "--precision" => match it.next() {
                Some(v) if a == "--columns" => columns = Some(v.clone()),
                Some(v) if a == "--units" => units = Some(v.clone()),
                Some(v) => precision = Some(v.clone()),
                None => return usage_error(&format!("{a} needs a value")),
            },
            "--format" | "-f" => match it.next().and_then(|f| Format::parse(f)) {
                Some(f) => format = f,
                None => return usage_error("--format takes json, csv or svg"),
            },
            "--shard" => match it.next().and_then(|v| {
                let (i, n) = v.split_once('/')?;
                Some((i.trim().parse().ok()?, n.trim().parse().ok()?))
            }) {
                Some(s) => shard = Some(s),
                None => return usage_error("--shard takes INDEX/COUNT, e.g. 0/16"),
            },
            "-o" | "--output" => match it.next() {
                Some(f) => output = Some(f.clone()),
                None => return usage_error("-o needs a file name"),
            },
            _ if name.is_none() => name = Some(a.clone()),
            _ if input.is_none() => input = Some(a.clone()),
            other => return usage_error(&format!("unexpected argument `{other}`")),
        }
    }
    let (Some(name), Some(input)) = (name, input) else {
        return usage_error("run needs an endpoint name and a request file");
    };
    let name = name
        .trim_start_matches('/')
        .trim_start_matches("v1/")
        .to_string();
    let Some((_, f)) = http::ENDPOINTS.iter().find(|(n, _)| *n == name) else {
        let names: Vec<&str> = http::ENDPOINTS.iter().map(|(n, _)| *n).collect();
        return usage_error(&format!(
            "unknown endpoint `{name}`; one of: {}",
            names.join(", ")
        ));
    };
    let mut body = Vec::new();
    let read = if input == "-" {
        std::io::stdin().read_to_end(&mut body).map(|_| ())
    } else {
        std::fs::read(&input).map(|b| body = b)
    };
    if let Err(e) = read {
        eprintln!("tiptrack: cannot read {input}: {e}");
        return ExitCode::FAILURE;
    }
    if let Some((index, count)) = shard {
        // Set `/study/shard` in the request; a body that is not a JSON object is left to the
        // endpoint to reject.
        if let Ok(serde_json::Value::Object(mut request)) = serde_json::from_slice(&body) {
            if let Some(serde_json::Value::Object(study)) = request.get_mut("study") {
                study.insert(
                    "shard".into(),
                    serde_json::json!({"index": index, "count": count}),
                );
            }
            body = serde_json::Value::Object(request).to_string().into_bytes();
        }
    }
    let options = match Output::parse(
        format,
        columns.as_deref(),
        units.as_deref(),
        precision.as_deref(),
        strict.as_deref(),
    )
    .and_then(|o| o.with_table(table.as_deref()))
    {
        Ok(o) => o,
        Err(e) => return usage_error(&e),
    };
    let budget = Budget::default();
    let bar = progress::Bar::start(&name, budget.cancel().clone());
    let result = f(&body, &options, &budget);
    drop(bar);
    match result {
        Ok(rendered) => {
            if let Some(v) = &rendered.verdict {
                warn(v);
            }
            let text = rendered.body;
            let written = match &output {
                Some(path) => std::fs::write(path, text.as_bytes()),
                None if text.ends_with('\n') => return print_out(&text),
                None => return print_out(&format!("{text}\n")),
            };
            match written {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("tiptrack: cannot write the result: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Err(e) => {
            let problem = http::Problem::from_error(&e);
            eprintln!(
                "{}",
                serde_json::to_string_pretty(&problem).unwrap_or_default()
            );
            ExitCode::from(if problem.status < 500 { 2 } else { 1 })
        }
    }
}

/// The verdict's warnings on standard error, one line each (`warning: ...`), so that standard
/// output stays the result alone: a result that misses its limits, then every warning of the
/// response (`settings.warnings`: aliasing at the output step, ...).
fn warn(v: &tiptrack::contract::Verdict) {
    let one_line = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    let mut err = std::io::stderr().lock();
    if !v.within_limits {
        let what = if v.violation_details.is_empty() {
            v.violations.join(", ")
        } else {
            v.violation_details.join("; ")
        };
        let _ = writeln!(
            err,
            "warning: the result misses its limits: {}; --strict refuses it",
            one_line(&what)
        );
    }
    for w in &v.warnings {
        let _ = writeln!(err, "warning: {}", one_line(w));
    }
}

mod progress {
    //! The progress bar of `tiptrack run`: on standard error, only when it is a terminal, and only
    //! for a computation still running after [`DELAY`]. A thread polls the computation's
    //! [`Cancel`] (the solvers report into it) every [`TICK`].

    use std::io::IsTerminal;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use std::thread::JoinHandle;
    use std::time::{Duration, Instant};

    use tiptrack::cancel::Cancel;

    /// A computation shorter than this shows no bar.
    pub const DELAY: Duration = Duration::from_millis(1000);
    /// Redraw interval.
    pub const TICK: Duration = Duration::from_millis(100);
    /// Resolution of the bar (positions for progress 0 to 1).
    const STEPS: u64 = 1000;

    /// The bar's thread; dropping it clears the bar and joins the thread.
    pub struct Bar {
        done: Arc<AtomicBool>,
        thread: Option<JoinHandle<()>>,
    }

    impl Bar {
        /// Watch `cancel` for computation `name`; no thread at all when stderr is not a terminal
        /// or `TIPTRACK_PROGRESS=never`.
        pub fn start(name: &str, cancel: Cancel) -> Option<Bar> {
            let never = std::env::var("TIPTRACK_PROGRESS").is_ok_and(|v| v == "never");
            if never || !std::io::stderr().is_terminal() {
                return None;
            }
            let done = Arc::new(AtomicBool::new(false));
            let flag = Arc::clone(&done);
            let name = name.to_string();
            let thread = std::thread::Builder::new()
                .name("progress".into())
                .spawn(move || draw(&name, &cancel, &flag))
                .ok()?;
            Some(Bar {
                done,
                thread: Some(thread),
            })
        }
    }

    impl Drop for Bar {
        fn drop(&mut self) {
            self.done.store(true, Ordering::Relaxed);
            if let Some(t) = self.thread.take() {
                t.thread().unpark();
                let _ = t.join();
            }
        }
    }

    fn draw(name: &str, cancel: &Cancel, done: &AtomicBool) {
        let t0 = Instant::now();
        while t0.elapsed() < DELAY {
            if done.load(Ordering::Relaxed) {
                return;
            }
            std::thread::park_timeout(TICK.min(DELAY.saturating_sub(t0.elapsed())));
        }
        let bar = indicatif::ProgressBar::with_draw_target(
            Some(STEPS),
            indicatif::ProgressDrawTarget::stderr_with_hz(10),
        );
        let style = indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40}] {percent:>3}%  {elapsed} elapsed, ~{eta} left",
        )
        .map(|s| s.progress_chars("=> "))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
        bar.set_style(style);
        bar.set_message(name.to_string());
        while !done.load(Ordering::Relaxed) {
            bar.set_position((cancel.progress() * STEPS as f64).round() as u64);
            std::thread::park_timeout(TICK);
        }
        bar.finish_and_clear();
    }
}

/// Write `text` to standard output. A reader that closes the pipe early (`tiptrack openapi | head`)
/// has taken what it wanted: that is a normal end, not an error.
fn print_out(text: &str) -> ExitCode {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tiptrack: cannot write the result: {e}");
            ExitCode::FAILURE
        }
    }
}

fn usage_error(msg: &str) -> ExitCode {
    eprintln!("tiptrack: {msg}\n\n{USAGE}");
    ExitCode::from(2)
}
