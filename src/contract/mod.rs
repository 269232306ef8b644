//! The transport-free face of tiptrack: every endpoint is an [`Endpoint`], a pure function from a
//! validated request to a response, shared by the HTTP service and the `tiptrack run` CLI.
//!
//! This module knows nothing of axum or utoipa. Errors are [`ApiError`]s that point at the field of
//! the request they concern (JSON pointers, RFC 6901); `http` maps them to problem+json once.

mod budget;
mod check;
mod error;
mod output;
mod parse;

pub use budget::Budget;
pub(crate) use budget::{DEFAULT_MAX_STEPS, DEFAULT_TIME_LIMIT};
pub(crate) use check::Check;
pub use error::{ApiError, Violation};
pub use output::{
    Columns, CsvOptions, Output, Rendered, TableChoice, Units, Verdict, MAX_PRECISION,
};
pub(crate) use parse::parse_request;
pub use parse::MAX_REPAIRS;

/// The violations of a validation's result, for [`Endpoint::validate`]: those of an
/// [`ApiError::Invalid`], none for success or any other error.
pub(crate) fn violations_of<T>(result: Result<T, ApiError>) -> Vec<Violation> {
    match result {
        Err(ApiError::Invalid(v)) => v,
        _ => Vec::new(),
    }
}

use serde::{de::DeserializeOwned, Serialize};

/// One computation offered by tiptrack, e.g. `crane/plan`.
///
/// `NAME` is both the CLI name (`tiptrack run crane/plan`) and the path below `/v1/`.
pub trait Endpoint: 'static {
    /// CLI name and HTTP path suffix (`POST /v1/{NAME}`).
    const NAME: &'static str;
    /// Wire request: serde with `deny_unknown_fields`, converted into domain types by `compute`.
    type Request: DeserializeOwned + Send + 'static;
    /// Wire response (JSON).
    type Response: Serialize + Send + 'static;

    /// Validate the request, run the solver within `budget`, and build the response.
    fn compute(request: Self::Request, budget: &Budget) -> Result<Self::Response, ApiError>;

    /// The value checks of [`Endpoint::compute`] alone, for a request that needed repair to
    /// deserialise (see `parse_request`): every violation it finds. The default finds none; an
    /// endpoint whose validation is cheap and separate from its solve returns its violations here,
    /// so that a client learns of the missing fields and the bad values in one answer.
    fn validate(_request: &Self::Request) -> Vec<Violation> {
        Vec::new()
    }

    /// The response as CSV (header row, one row per time sample), where the endpoint has one,
    /// with the requested conventions (units, columns, precision: an endpoint may ignore them).
    /// Write it with `http::csv::Table`.
    fn csv_with(_response: &Self::Response, _options: &CsvOptions) -> Option<String> {
        None
    }

    /// What the response's verification says of it (sent as headers with every format, and
    /// enforced by `strict`); `None` for an endpoint without limits.
    fn verdict(_response: &Self::Response) -> Option<Verdict> {
        None
    }

    /// The response as an SVG plot, where the endpoint has one.
    fn svg(_response: &Self::Response) -> Option<String> {
        None
    }
}

/// Output format of a response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `application/json` (default).
    Json,
    /// `text/csv`.
    Csv,
    /// `image/svg+xml`.
    Svg,
}

impl Format {
    /// Parse `json`, `csv` or `svg`.
    pub fn parse(s: &str) -> Option<Format> {
        match s.to_ascii_lowercase().as_str() {
            "json" => Some(Format::Json),
            "csv" => Some(Format::Csv),
            "svg" => Some(Format::Svg),
            _ => None,
        }
    }

    /// The media type of the format.
    pub fn media_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Csv => "text/csv; charset=utf-8",
            Format::Svg => "image/svg+xml",
        }
    }
}

/// Run an endpoint on a raw JSON body and render the result as `output` asks.
///
/// Used by the CLI and the HTTP handler alike. With `output.strict`, a result whose verdict says
/// it misses its limits is refused with [`ApiError::OutsideLimits`] (422).
pub fn run<E: Endpoint>(
    body: &[u8],
    output: &Output,
    budget: &Budget,
) -> Result<Rendered, ApiError> {
    let request = parse_request::<E>(body)?;
    let response = E::compute(request, budget)?;
    let verdict = E::verdict(&response);
    if let Some(v) = verdict
        .as_ref()
        .filter(|v| output.strict && !v.within_limits)
    {
        return Err(ApiError::OutsideLimits(v.clone()));
    }
    let (body, media_type) = render::<E>(&response, output)?;
    Ok(Rendered {
        body,
        media_type,
        verdict,
    })
}

/// Render a computed response as `output` asks.
pub fn render<E: Endpoint>(
    response: &E::Response,
    output: &Output,
) -> Result<(String, &'static str), ApiError> {
    let format = output.format;
    let body = match format {
        Format::Json => {
            serde_json::to_string(response).map_err(|e| ApiError::Internal(e.to_string()))?
        }
        Format::Csv => {
            E::csv_with(response, &output.csv).ok_or(match output.csv.table {
                // A table this endpoint does not have: the parameter is wrong, not the format.
                Some(t) => ApiError::invalid(
                    "",
                    format!(
                        "this endpoint has no `{}` table (the `table` parameter)",
                        t.name()
                    ),
                ),
                None => ApiError::NotAcceptable { format: "csv" },
            })?
        }
        Format::Svg => E::svg(response).ok_or(ApiError::NotAcceptable { format: "svg" })?,
    };
    Ok((body, format.media_type()))
}
