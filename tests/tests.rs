//! tiptrack's integration tests, in one binary. Each module says what it holds.

/// Helpers: requests through the router without a socket.
mod support;

/// The service contract: health, OpenAPI document (committed copy up to date), errors, formats.
mod http_contract;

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

/// Every request in `examples/` through `tiptrack run`, the endpoint named by the file's prefix.
mod examples_cli;

/// The documents hold together: "ERRATA item N" citations and relative links in README.md and docs/.
mod docs_links;
