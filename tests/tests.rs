//! tiptrack's integration tests, in one binary. Each module says what it holds.

/// Helpers: requests through the router without a socket.
mod support;

/// The service contract: health, OpenAPI document (committed copy up to date), errors, formats.
mod http_contract;
/// The ranges the MPC and cable-robot request schemas state are the ones validation enforces
/// (issue 10): just outside is a 422 at the field, just inside is not refused for it.
mod schema_ranges;

/// `POST /v1/crane/plan`: the thesis's Chapter 7 golden case, bad input, output formats, limits.
mod crane_plan;

/// `POST /v1/crane/plan` checked by an independent crane simulation (issue 2).
mod crane_crosscheck;
/// `POST /v1/feedforward` and `/v1/feedforward/robustness`: the thesis's Chapter 6 golden cases
/// (feeder, crane, flexible arm), independent re-simulation of returned forces, bad input, formats.
mod feedforward;
/// `POST /v1/receptance/design` and `/analyze`: the thesis's Chapter 3 cases, bad input, formats.
mod receptance;

/// Input shapers and crane benchmarks: `/v1/shapers`, `/v1/crane/shape`, `/v1/crane/compare`,
/// the Chapter 7 comparison (Tables 11-14, computed), bad input.
mod shaping;

/// Snapshot of every metric of the crane examples, to compare before and after a change.
mod crane_metrics;

/// The `tiptrack` command: `run`, `endpoints`, `openapi`, and serving with no arguments.
mod cli;

/// Faults and overload against the real binary on 127.0.0.1 (issue 10): SIGTERM with running
/// computations, half-sent requests, disconnected clients, deadlines, 10x overload, token, CORS.
mod faults;
/// Noncausal stable inversion with pre-actuation and finite preview (issue 16), checked by an
/// independent FFT-based inversion; the causal start at the internal dynamics' own equilibrium.
mod noncausal;
/// `POST /v1/feedforward` with `method: noncausal`: the chain, preview, compare, refusals, CSV/SVG.
mod noncausal_http;

/// The middleware through the router: 415, problem+json 405, security headers, probes, gzip.
mod middleware;

/// Every request in `examples/` through `tiptrack run`, the endpoint named by the file's prefix.
mod examples_cli;

/// The documents hold together: "ERRATA item N" citations and relative links in README.md and docs/.
mod docs_links;

/// The issue-10 reproducers: out-of-scale receptance inputs are fast 422s at the field.
mod bounded;
/// MPC with embedded reference dynamics (thesis Chapter 2): Figs. 4 and 10, encoders, the exported
/// QP re-solved independently, several inputs with active bounds, infeasible and soft bounds.
mod mpc;
/// `POST /v1/mpc/simulate` and `/v1/mpc/design` through the router: the request, golden
/// design numbers, CSV and SVG, problem+json for bad input and infeasible hard constraints.
mod mpc_http;

/// Sharded robustness studies merge to exactly the unsharded statistics.
mod studies;

/// The cable-suspended robot (Chapters 4-5): golden cases of Section 4.4, formulations, bad input.
mod cspr;
/// `POST /v1/cspr/simulate` through the router: Test 1's fields, CSV, SVG, problem+json at the field.
mod cspr_http;
/// Jobs (`Prefer: respond-async`): 202, polling, progress, DELETE, limits, expiry; the CLI bar.
mod jobs;
/// Issue 11: per-axis and jerk limits, the Nyquist warning and bound, value errors beside missing
/// fields, CORS-exposed verdict headers, and every published example answered with 200.
mod outputs;
/// The playground page at `/` and the embedded examples behind `/v1/examples`.
mod playground;
/// The SVG plots of every endpoint kind: well-formed XML, labelled axes, rendered to a non-blank PNG.
mod svg_plots;
