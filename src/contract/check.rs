use super::{ApiError, Violation};

/// Collects every violation of a request before any math runs, so a client sees all its mistakes at once.
///
/// ```
/// use tiptrack::contract::Check;
/// let mut c = Check::new();
/// c.positive("/crane/cable_length", -1.0);
/// assert!(c.finish().is_err());
/// ```
#[derive(Debug, Default)]
pub struct Check {
    violations: Vec<Violation>,
}

impl Check {
    /// An empty check.
    pub fn new() -> Self {
        Self::default()
    }

    /// Record a violation.
    pub fn fail(&mut self, pointer: impl Into<String>, message: impl Into<String>) {
        self.violations.push(Violation::new(pointer, message));
    }

    /// Record a violation unless `ok`. Returns `ok`.
    pub(crate) fn require(
        &mut self,
        ok: bool,
        pointer: impl Into<String>,
        message: impl Into<String>,
    ) -> bool {
        if !ok {
            self.fail(pointer, message);
        }
        ok
    }

    /// `value` must be finite.
    pub fn finite(&mut self, pointer: &str, value: f64) -> bool {
        self.require(value.is_finite(), pointer, "must be a finite number")
    }

    /// `value` must be finite and > 0.
    pub fn positive(&mut self, pointer: &str, value: f64) -> bool {
        self.require(
            value.is_finite() && value > 0.0,
            pointer,
            "must be positive",
        )
    }

    /// `value` must be finite and >= 0.
    pub(crate) fn non_negative(&mut self, pointer: &str, value: f64) -> bool {
        self.require(
            value.is_finite() && value >= 0.0,
            pointer,
            "must be zero or positive",
        )
    }

    /// `lo < value < hi` (open interval).
    pub(crate) fn open_interval(&mut self, pointer: &str, value: f64, lo: f64, hi: f64) -> bool {
        self.require(
            value.is_finite() && value > lo && value < hi,
            pointer,
            format!("must lie strictly between {lo} and {hi}"),
        )
    }

    /// Every entry of `values` must be finite.
    pub(crate) fn all_finite(&mut self, pointer: &str, values: &[f64]) -> bool {
        match values.iter().position(|v| !v.is_finite()) {
            Some(i) => {
                self.fail(format!("{pointer}/{i}"), "must be a finite number");
                false
            }
            None => true,
        }
    }

    /// `rows` must be a `nrows x ncols` matrix (array of rows) of finite numbers.
    pub fn matrix(&mut self, pointer: &str, rows: &[Vec<f64>], nrows: usize, ncols: usize) -> bool {
        if rows.len() != nrows {
            self.fail(
                pointer,
                format!("must have {nrows} rows, has {}", rows.len()),
            );
            return false;
        }
        let mut ok = true;
        for (i, row) in rows.iter().enumerate() {
            if row.len() != ncols {
                self.fail(
                    format!("{pointer}/{i}"),
                    format!("must have {ncols} columns, has {}", row.len()),
                );
                ok = false;
            } else {
                ok &= self.all_finite(&format!("{pointer}/{i}"), row);
            }
        }
        ok
    }

    /// Whether no violation has been recorded so far.
    pub fn is_ok(&self) -> bool {
        self.violations.is_empty()
    }

    /// `Ok(())` when nothing was recorded, else [`ApiError::Invalid`] with every violation.
    pub fn finish(self) -> Result<(), ApiError> {
        if self.violations.is_empty() {
            Ok(())
        } else {
            Err(ApiError::Invalid(self.violations))
        }
    }
}
