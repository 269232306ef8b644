//! RFC 9457 problem details: the one place where errors become HTTP.

use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use crate::contract::ApiError;

/// One problem with one field of the request.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct FieldError {
    /// JSON pointer (RFC 6901) into the request body; empty for the body as a whole.
    #[schema(example = "/crane/cable_length")]
    pub pointer: String,
    /// What is wrong (RFC 9457's name for it).
    #[schema(example = "must be positive")]
    pub detail: String,
    /// The same text as `detail`, kept for clients written before `detail` was added.
    #[schema(example = "must be positive")]
    pub message: String,
}

impl FieldError {
    /// A field error at `pointer`.
    pub fn new(pointer: impl Into<String>, detail: impl Into<String>) -> Self {
        let detail = detail.into();
        FieldError {
            pointer: pointer.into(),
            message: detail.clone(),
            detail,
        }
    }
}

/// An RFC 9457 problem (`application/problem+json`).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Problem {
    /// A URI reference that identifies the problem type.
    #[serde(rename = "type")]
    #[schema(example = "https://tiptrack.dev/problems/invalid-request")]
    pub kind: String,
    /// Short summary of the problem type.
    #[schema(example = "Invalid request")]
    pub title: String,
    /// HTTP status code.
    #[schema(example = 422)]
    pub status: u16,
    /// What happened, for a person.
    pub detail: String,
    /// The fields at fault.
    pub errors: Vec<FieldError>,
}

impl Problem {
    /// A problem with a status, type slug and title.
    pub fn new(
        status: StatusCode,
        slug: &str,
        title: &str,
        detail: impl Into<String>,
        errors: Vec<FieldError>,
    ) -> Self {
        Problem {
            kind: format!("https://tiptrack.dev/problems/{slug}"),
            title: title.into(),
            status: status.as_u16(),
            detail: detail.into(),
            errors,
        }
    }

    /// The problem for an [`ApiError`].
    pub fn from_error(err: &ApiError) -> Self {
        let fields = |v: &[crate::contract::Violation]| {
            v.iter()
                .map(|v| FieldError::new(v.pointer.clone(), v.message.clone()))
                .collect::<Vec<_>>()
        };
        match err {
            ApiError::Malformed(v) => Problem::new(
                StatusCode::BAD_REQUEST,
                "malformed-json",
                "Malformed JSON",
                format!("the request body is not valid JSON: {}", v.message),
                fields(std::slice::from_ref(v)),
            ),
            ApiError::Invalid(v) => Problem::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "invalid-request",
                "Invalid request",
                if v.len() == 1 {
                    v[0].to_string()
                } else {
                    format!("{} problems with the request", v.len())
                },
                fields(v),
            ),
            ApiError::TooLarge(v) => Problem::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "too-large",
                "Request too large to compute",
                v.to_string(),
                fields(std::slice::from_ref(v)),
            ),
            ApiError::OutsideLimits(v) => Problem::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "outside-limits",
                "Result outside its limits",
                format!(
                    "strict: the verified result misses its limits ({}); without strict it is answered with Tiptrack-Within-Limits: false",
                    v.violations.join(", ")
                ),
                v.violations
                    .iter()
                    .enumerate()
                    .map(|(i, name)| {
                        let detail = v.violation_details.get(i).cloned();
                        FieldError::new(format!("/limits/{name}"), detail.unwrap_or_else(|| format!("{name} exceeded")))
                    })
                    .collect(),
            ),
            ApiError::NotAcceptable { .. } => Problem::new(
                StatusCode::NOT_ACCEPTABLE,
                "not-acceptable",
                "Not acceptable",
                err.to_string(),
                vec![],
            ),
            ApiError::Deadline { .. } => Problem::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "deadline",
                "Computation time limit exceeded",
                err.to_string(),
                vec![],
            ),
            ApiError::Cancelled => Problem::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "cancelled",
                "Computation cancelled",
                err.to_string(),
                vec![],
            ),
            ApiError::Internal(_) => Problem::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                "internal",
                "Internal error",
                "tiptrack failed to compute this request; the failure has been logged",
                vec![],
            ),
        }
    }
}

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        let status = StatusCode::from_u16(self.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        let body = serde_json::to_string(&self).unwrap_or_default();
        (
            status,
            [(header::CONTENT_TYPE, "application/problem+json")],
            body,
        )
            .into_response()
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(msg) = &self {
            tracing::error!(error = %msg, "internal error");
        }
        Problem::from_error(&self).into_response()
    }
}
