use std::fmt;

/// One problem with a request: where (a JSON pointer into the request body) and what.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Violation {
    /// JSON pointer (RFC 6901) to the offending field, e.g. `/crane/cable_length`; empty for the whole body.
    pub pointer: String,
    /// What is wrong, in words a client can act on.
    pub message: String,
}

impl Violation {
    /// A violation at `pointer`.
    pub fn new(pointer: impl Into<String>, message: impl Into<String>) -> Self {
        Violation {
            pointer: pointer.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.pointer.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.pointer, self.message)
        }
    }
}

/// Why a request was not answered with a result. Each variant has one HTTP status (see `http`).
#[derive(Debug, Clone, thiserror::Error)]
pub enum ApiError {
    /// 400: the body is not valid JSON.
    #[error("malformed JSON: {0}")]
    Malformed(Violation),
    /// 422: well-formed but cannot be computed (wrong shape, out of range, unstable setting, ...).
    #[error("invalid request: {}", join(.0))]
    Invalid(Vec<Violation>),
    /// 422: the request asks for more work than a request may (integration steps, samples, runs).
    #[error("request too large to compute: {0}")]
    TooLarge(Violation),
    /// 422: `strict` was asked for and the result misses its limits (the verdict says which).
    #[error("the result misses its limits: {}", .0.violations.join(", "))]
    OutsideLimits(super::Verdict),
    /// 406: the endpoint has no representation in the requested format.
    #[error("this endpoint has no {format} representation")]
    NotAcceptable {
        /// `csv` or `svg`.
        format: &'static str,
    },
    /// 503: the computation ran past the per-request time limit.
    #[error("computation exceeded the time limit of {limit_seconds} s")]
    Deadline {
        /// The limit in seconds.
        limit_seconds: f64,
    },
    /// 503: the computation was cancelled (the client went away, the job was deleted, shutdown).
    #[error("computation was cancelled")]
    Cancelled,
    /// 500: a defect in tiptrack (never caused by what a client sent). The text is logged, not sent.
    #[error("internal error: {0}")]
    Internal(String),
}

impl From<crate::cancel::Stopped> for ApiError {
    fn from(s: crate::cancel::Stopped) -> Self {
        match s {
            crate::cancel::Stopped::Deadline { limit_seconds } => {
                ApiError::Deadline { limit_seconds }
            }
            crate::cancel::Stopped::Cancelled => ApiError::Cancelled,
        }
    }
}

impl ApiError {
    /// A single invalid field.
    pub(crate) fn invalid(pointer: impl Into<String>, message: impl Into<String>) -> Self {
        ApiError::Invalid(vec![Violation::new(pointer, message)])
    }
}

fn join(v: &[Violation]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}
