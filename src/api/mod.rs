//! The transport-free face of tiptrack: every endpoint is an [`Endpoint`], a pure function from a
//! validated request to a response, shared by the HTTP service and the `tiptrack run` CLI.
//!
//! This module knows nothing of axum or utoipa. Errors are [`ApiError`]s that point at the field of
//! the request they concern (JSON pointers, RFC 6901); `http` maps them to problem+json once.

mod budget;
mod check;
mod error;
mod parse;

pub use budget::{Budget, DEFAULT_MAX_STEPS, DEFAULT_TIME_LIMIT};
pub use check::Check;
pub use error::{ApiError, Violation};
pub use parse::{parse_request, MAX_REPAIRS};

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
    /// deserialise (see [`parse_request`]): every violation it finds. The default finds none; an
    /// endpoint whose validation is cheap and separate from its solve returns its violations here,
    /// so that a client learns of the missing fields and the bad values in one answer.
    fn validate(_request: &Self::Request) -> Vec<Violation> {
        Vec::new()
    }

    /// The response as CSV (header row, one row per time sample), where the endpoint has one.
    fn csv(_response: &Self::Response) -> Option<String> {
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

/// Run an endpoint on a raw JSON body and render the result in `format`.
///
/// Returns the rendered body and its media type; used by the CLI and the HTTP handler alike.
pub fn run<E: Endpoint>(
    body: &[u8],
    format: Format,
    budget: &Budget,
) -> Result<(String, &'static str), ApiError> {
    let request = parse_request::<E>(body)?;
    let response = E::compute(request, budget)?;
    render::<E>(&response, format)
}

/// Render a computed response in `format`.
pub fn render<E: Endpoint>(
    response: &E::Response,
    format: Format,
) -> Result<(String, &'static str), ApiError> {
    let body = match format {
        Format::Json => {
            serde_json::to_string(response).map_err(|e| ApiError::Internal(e.to_string()))?
        }
        Format::Csv => E::csv(response).ok_or(ApiError::NotAcceptable { format: "csv" })?,
        Format::Svg => E::svg(response).ok_or(ApiError::NotAcceptable { format: "svg" })?,
    };
    Ok((body, format.media_type()))
}
