//! How a response is rendered: the format, the CSV conventions chosen by query parameters, and
//! `strict` (refuse a result that misses its limits). The CSV writer itself is `http::csv`.

use super::Format;

/// Length and angle units of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Units {
    /// SI: m, rad (default).
    #[default]
    Si,
    /// Millimetres and degrees (`units=mm`).
    Millimetre,
}

impl Units {
    /// Parse `si` or `mm` (the `units` query parameter).
    pub fn parse(s: &str) -> Option<Units> {
        match s.to_ascii_lowercase().as_str() {
            "si" | "m" => Some(Units::Si),
            "mm" => Some(Units::Millimetre),
            _ => None,
        }
    }
}

/// Which columns a table holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Columns {
    /// Every column (default).
    #[default]
    All,
    /// Only what a controller executes (`columns=command`).
    Command,
}

impl Columns {
    /// Parse `all` or `command` (the `columns` query parameter).
    pub fn parse(s: &str) -> Option<Columns> {
        match s.to_ascii_lowercase().as_str() {
            "all" => Some(Columns::All),
            "command" => Some(Columns::Command),
            _ => None,
        }
    }
}

/// Which table of a response that has several (the `table` query parameter, `--table`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableChoice {
    /// Samples of the Nyquist curve (receptance).
    Nyquist,
    /// The impulse response in time (receptance/analyze).
    Impulse,
    /// The rightmost closed-loop roots (receptance).
    Roots,
}

impl TableChoice {
    /// Parse `nyquist`, `impulse` or `roots`.
    pub fn parse(s: &str) -> Option<TableChoice> {
        match s.to_ascii_lowercase().as_str() {
            "nyquist" => Some(TableChoice::Nyquist),
            "impulse" => Some(TableChoice::Impulse),
            "roots" => Some(TableChoice::Roots),
            _ => None,
        }
    }

    /// The name as the parameter spells it.
    pub fn name(self) -> &'static str {
        match self {
            TableChoice::Nyquist => "nyquist",
            TableChoice::Impulse => "impulse",
            TableChoice::Roots => "roots",
        }
    }
}

/// Largest `precision` accepted: 17 significant digits round-trip any `f64`.
pub const MAX_PRECISION: usize = 17;

/// How a table is written: the CSV query parameters `precision`, `units`, `columns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CsvOptions {
    /// Fixed number of digits after the decimal point; `None` (default) writes the shortest
    /// round-trip representation.
    pub precision: Option<usize>,
    /// Length and angle units.
    pub units: Units,
    /// All columns or the command only.
    pub columns: Columns,
    /// The table, for an endpoint with several; `None`: the endpoint's default table.
    pub table: Option<TableChoice>,
}

/// How to render a response: the `format`, CSV options and `strict` query parameters (or the CLI's
/// `--format`, `--columns`, `--units`, `--precision`, `--strict`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Output {
    /// JSON, CSV or SVG.
    pub format: Format,
    /// CSV conventions (ignored by the other formats).
    pub csv: CsvOptions,
    /// Refuse (422) a result whose verdict says it misses its limits.
    pub strict: bool,
}

impl From<Format> for Output {
    fn from(format: Format) -> Self {
        Output {
            format,
            csv: CsvOptions::default(),
            strict: false,
        }
    }
}

impl Output {
    /// Options from their text values (query parameters or CLI flags); the error names the
    /// parameter at fault.
    pub fn parse(
        format: Format,
        columns: Option<&str>,
        units: Option<&str>,
        precision: Option<&str>,
        strict: Option<&str>,
    ) -> Result<Output, String> {
        let mut csv = CsvOptions::default();
        if let Some(c) = columns {
            csv.columns = Columns::parse(c)
                .ok_or_else(|| format!("unknown columns `{c}`: use all or command"))?;
        }
        if let Some(u) = units {
            csv.units =
                Units::parse(u).ok_or_else(|| format!("unknown units `{u}`: use si or mm"))?;
        }
        if let Some(p) = precision {
            let n: usize = p
                .parse()
                .ok()
                .filter(|n| *n <= MAX_PRECISION)
                .ok_or_else(|| {
                    format!("precision `{p}` must be a whole number from 0 to {MAX_PRECISION}")
                })?;
            csv.precision = Some(n);
        }
        let strict = match strict.map(str::to_ascii_lowercase).as_deref() {
            None | Some("false") | Some("0") => false,
            Some("true") | Some("1") | Some("") => true,
            Some(other) => return Err(format!("strict `{other}` must be true or false")),
        };
        Ok(Output {
            format,
            csv,
            strict,
        })
    }
}

impl Output {
    /// The `table` option (query parameter or `--table`); the error names the parameter.
    pub fn with_table(mut self, table: Option<&str>) -> Result<Output, String> {
        if let Some(t) = table {
            self.csv.table = Some(TableChoice::parse(t).ok_or_else(|| {
                format!(
                    "unknown table `{t}`: use nyquist, impulse or roots (the tables of receptance)"
                )
            })?);
        }
        Ok(self)
    }
}

/// What a result's own verification says of it, sent with every format (response headers,
/// CLI stderr) so that a CSV point table cannot travel without it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Verdict {
    /// Whether the result meets every limit the request set.
    pub within_limits: bool,
    /// Largest tracking error the verification measured (m), where the endpoint has one.
    pub max_tracking_error: Option<f64>,
    /// The limits missed (field names of `limits`, e.g. `platform_speed`).
    pub violations: Vec<String>,
    /// What each violation is, in words (same order as `violations`).
    pub violation_details: Vec<String>,
    /// Warnings that do not make the result fail its limits (e.g. aliasing at the output step).
    pub warnings: Vec<String>,
}

/// A rendered response: body, media type, and the verdict where the endpoint gives one.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// The body text.
    pub body: String,
    /// Its media type.
    pub media_type: &'static str,
    /// The verdict of the verification, if the endpoint has one.
    pub verdict: Option<Verdict>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_parse_and_name_the_parameter_at_fault() {
        let o = Output::parse(
            Format::Csv,
            Some("command"),
            Some("mm"),
            Some("6"),
            Some("true"),
        )
        .unwrap();
        assert_eq!(o.csv.columns, Columns::Command);
        assert_eq!(o.csv.units, Units::Millimetre);
        assert_eq!(o.csv.precision, Some(6));
        assert!(o.strict);
        assert!(Output::parse(Format::Csv, None, None, Some("18"), None)
            .unwrap_err()
            .contains("precision"));
        assert!(Output::parse(Format::Csv, None, Some("inch"), None, None)
            .unwrap_err()
            .contains("units"));
        assert!(Output::parse(Format::Csv, Some("x"), None, None, None)
            .unwrap_err()
            .contains("columns"));
        assert!(Output::parse(Format::Csv, None, None, None, Some("maybe"))
            .unwrap_err()
            .contains("strict"));
        assert_eq!(
            Output::parse(Format::Json, None, None, None, None).unwrap(),
            Format::Json.into()
        );
    }
}
