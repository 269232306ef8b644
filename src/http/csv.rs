//! The point-table writer every endpoint's CSV goes through, and the number formatter behind it.
//!
//! A CSV from tiptrack is meant to be uploaded to a controller as it is, so it follows fixed
//! conventions (documented in `docs/api.md`):
//!
//! - **Numbers** are the shortest decimal that parses back to the same `f64` (Rust's round-trip
//!   formatting), in plain notation for `1e-4 <= |x| < 1e9` and with an exponent outside that range
//!   (`-8.31e-98`, not 98 characters of zeros). Zero is `0` (never `-0`). Non-finite values, which
//!   JSON writes as `null`, are written `NaN`, `inf`, `-inf`, so that a parser refuses them loudly.
//!   With [`CsvOptions::precision`] = `N` every number except the time is written in fixed
//!   notation with `N` digits after the decimal point instead (`0.144000`), rounded half to even by
//!   the standard library, and a rounded zero is `0.000000`, not `-0.000000`.
//! - **Times** are exact decimal multiples of the sampling step: the `i`-th sample of a 16 ms
//!   table is `0.144`, not `0.14400000000000002`, whatever the precision. A time column that is not
//!   a whole multiple of its step (within `1e-9` of a step) falls back to the number format.
//! - **Header names** are the JSON field names, joined with `_`, with the unit appended
//!   (`t_s`, `platform_x_m`, `platform_vx_m_s`, `platform_ax_m_s2`, `theta_x_rad`, `force_x_n`).
//!   [`Units::Millimetre`] writes lengths in mm and angles in degrees (`platform_x_mm`,
//!   `theta_x_deg`), scaling the values; forces, times and dimensionless columns are unchanged.
//! - **Command-only tables** ([`Columns::Command`]) keep only the columns a controller executes
//!   (time and the commanded positions, velocities, ...), marked by [`Table::command`].
//!
//! The writer never fails: a column shorter than the time column leaves its cells empty.

use std::fmt::Write;

use crate::contract::{Columns, CsvOptions, Units};

/// The physical quantity of a column: it fixes the unit suffix of the header and the scaling
/// under [`Units::Millimetre`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Time, s.
    Time,
    /// Length, m (mm).
    Length,
    /// Speed, m/s (mm/s).
    Speed,
    /// Acceleration, m/s^2 (mm/s^2).
    Acceleration,
    /// Jerk, m/s^3 (mm/s^3).
    Jerk,
    /// Angle, rad (deg).
    Angle,
    /// Angular rate, rad/s (deg/s).
    AngularRate,
    /// Angular acceleration, rad/s^2 (deg/s^2).
    AngularAcceleration,
    /// Force, N.
    Force,
    /// Torque, N m.
    Torque,
    /// Frequency, rad/s (never scaled).
    AngularFrequency,
    /// Frequency, Hz (never scaled).
    Frequency,
    /// A generalised coordinate or other quantity whose unit the endpoint names: the suffix is
    /// written as given and the value is never scaled.
    Unit(&'static str),
    /// Dimensionless (ratios, indices): no suffix, never scaled.
    Dimensionless,
}

impl Quantity {
    /// Header suffix and value scale in `units`.
    pub fn unit(self, units: Units) -> (&'static str, f64) {
        let mm = units == Units::Millimetre;
        let deg = 180.0 / std::f64::consts::PI;
        match self {
            Quantity::Time => ("s", 1.0),
            Quantity::Length if mm => ("mm", 1e3),
            Quantity::Length => ("m", 1.0),
            Quantity::Speed if mm => ("mm_s", 1e3),
            Quantity::Speed => ("m_s", 1.0),
            Quantity::Acceleration if mm => ("mm_s2", 1e3),
            Quantity::Acceleration => ("m_s2", 1.0),
            Quantity::Jerk if mm => ("mm_s3", 1e3),
            Quantity::Jerk => ("m_s3", 1.0),
            Quantity::Angle if mm => ("deg", deg),
            Quantity::Angle => ("rad", 1.0),
            Quantity::AngularRate if mm => ("deg_s", deg),
            Quantity::AngularRate => ("rad_s", 1.0),
            Quantity::AngularAcceleration if mm => ("deg_s2", deg),
            Quantity::AngularAcceleration => ("rad_s2", 1.0),
            Quantity::Force => ("n", 1.0),
            Quantity::Torque => ("n_m", 1.0),
            Quantity::AngularFrequency => ("rad_s", 1.0),
            Quantity::Frequency => ("hz", 1.0),
            Quantity::Unit(u) => (u, 1.0),
            Quantity::Dimensionless => ("", 1.0),
        }
    }
}

/// Write `x` as the shortest decimal that parses back to `x`, with an exponent when
/// `|x| < 1e-4` or `|x| >= 1e9`; `0` for either zero.
pub(crate) fn write_number(out: &mut String, x: f64) {
    if x == 0.0 {
        out.push('0');
    } else if x.is_nan() {
        out.push_str("NaN");
    } else if x.is_infinite() {
        out.push_str(if x > 0.0 { "inf" } else { "-inf" });
    } else if (1e-4..1e9).contains(&x.abs()) {
        let _ = write!(out, "{x}");
    } else {
        let _ = write!(out, "{x:e}");
    }
}

/// Write `x` in fixed notation with `precision` digits after the point; a value that rounds to
/// zero is written without a sign. Non-finite values as in [`write_number`].
pub(crate) fn write_fixed(out: &mut String, x: f64, precision: usize) {
    if !x.is_finite() {
        write_number(out, x);
        return;
    }
    let start = out.len();
    let _ = write!(out, "{x:.precision$}");
    if out.as_bytes().get(start) == Some(&b'-')
        && out[start + 1..].bytes().all(|b| b == b'0' || b == b'.')
    {
        out.remove(start);
    }
}

/// A number formatted as `write_number` does.
pub fn number(x: f64) -> String {
    let mut s = String::new();
    write_number(&mut s, x);
    s
}

/// A sampling step as an exact decimal `mantissa * 10^-scale` (its shortest round-trip digits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DecimalStep {
    mantissa: u64,
    scale: u32,
    step: f64,
}

impl DecimalStep {
    /// The shortest decimal of a finite positive `step`; `None` for anything else.
    pub fn new(step: f64) -> Option<DecimalStep> {
        if !(step.is_finite() && step > 0.0) {
            return None;
        }
        // `{:e}` is the shortest round-trip form: `d[.ddd]e[-]x`.
        let s = format!("{step:e}");
        let (digits, exp) = s.split_once('e')?;
        let exp: i32 = exp.parse().ok()?;
        let (int, frac) = digits.split_once('.').unwrap_or((digits, ""));
        let mut mantissa: u64 = format!("{int}{frac}").parse().ok()?;
        let mut scale = frac.len() as i32 - exp;
        while scale < 0 {
            mantissa = mantissa.checked_mul(10)?;
            scale += 1;
        }
        Some(DecimalStep {
            mantissa,
            scale: scale as u32,
            step,
        })
    }

    /// Write `index * step` exactly (trailing zeros trimmed); negative indices get a sign.
    pub fn write_multiple(&self, out: &mut String, index: i64) {
        let n = (index.unsigned_abs() as u128) * self.mantissa as u128;
        if n == 0 {
            out.push('0');
            return;
        }
        if index < 0 {
            out.push('-');
        }
        let digits = n.to_string();
        let scale = self.scale as usize;
        if scale == 0 {
            out.push_str(&digits);
            return;
        }
        let padded = if digits.len() <= scale {
            format!("{}{digits}", "0".repeat(scale + 1 - digits.len()))
        } else {
            digits
        };
        let (int, frac) = padded.split_at(padded.len() - scale);
        let frac = frac.trim_end_matches('0');
        out.push_str(int);
        if !frac.is_empty() {
            out.push('.');
            out.push_str(frac);
        }
    }

    /// The index `k` with `t = k * step` to within `1e-9` of a step, if there is one.
    pub fn index_of(&self, t: f64) -> Option<i64> {
        let k = (t / self.step).round();
        if !(k.is_finite() && k.abs() < 9e15) {
            return None;
        }
        ((t - k * self.step).abs() <= 1e-9 * self.step).then_some(k as i64)
    }
}

struct Column<'a> {
    name: String,
    scale: f64,
    values: &'a [f64],
    command: bool,
}

/// A CSV table: one time (or index) column, then named columns of equal length.
pub struct Table<'a> {
    options: CsvOptions,
    time_name: String,
    time: &'a [f64],
    step: Option<DecimalStep>,
    columns: Vec<Column<'a>>,
}

impl<'a> Table<'a> {
    /// A table whose rows are the samples `time` (header `{name}_s`), written as exact multiples
    /// of `step` when they are (pass `None` to infer the step from the first two samples).
    pub fn new(options: CsvOptions, name: &str, time: &'a [f64], step: Option<f64>) -> Self {
        let step = step
            .or_else(|| match time {
                [a, b, ..] => Some(b - a),
                _ => None,
            })
            .and_then(DecimalStep::new);
        Table {
            options,
            time_name: format!("{name}_s"),
            time,
            step,
            columns: Vec::new(),
        }
    }

    /// A table indexed by a dimensionless sample (e.g. a frequency or a cycle index) instead of a
    /// time: `name` is written as given, values in the number format.
    pub fn indexed(options: CsvOptions, name: &str, index: &'a [f64]) -> Self {
        Table {
            options,
            time_name: name.to_string(),
            time: index,
            step: None,
            columns: Vec::new(),
        }
    }

    fn push(&mut self, name: &str, quantity: Quantity, values: &'a [f64], command: bool) {
        let (unit, scale) = quantity.unit(self.options.units);
        let name = if unit.is_empty() {
            name.to_string()
        } else {
            format!("{name}_{unit}")
        };
        self.columns.push(Column {
            name,
            scale,
            values,
            command,
        });
    }

    /// A column that is not part of the command (reference, simulation, diagnostics).
    pub fn column(&mut self, name: &str, quantity: Quantity, values: &'a [f64]) -> &mut Self {
        self.push(name, quantity, values, false);
        self
    }

    /// A column the controller executes: kept by `columns=command`.
    pub fn command(&mut self, name: &str, quantity: Quantity, values: &'a [f64]) -> &mut Self {
        self.push(name, quantity, values, true);
        self
    }

    /// The header names, in order (for tests and documentation).
    pub fn header(&self) -> Vec<String> {
        std::iter::once(self.time_name.clone())
            .chain(self.kept().map(|c| c.name.clone()))
            .collect()
    }

    fn kept(&self) -> impl Iterator<Item = &Column<'a>> {
        let command_only = self.options.columns == Columns::Command;
        self.columns
            .iter()
            .filter(move |c| !command_only || c.command)
    }

    fn write_value(&self, out: &mut String, x: f64) {
        match self.options.precision {
            Some(p) => write_fixed(out, x, p),
            None => write_number(out, x),
        }
    }

    /// The CSV text: header row, one row per sample, `\n` line ends.
    pub fn finish(&self) -> String {
        let kept: Vec<&Column> = self.kept().collect();
        let mut s = String::with_capacity((self.time.len() + 1) * (kept.len() + 1) * 12);
        s.push_str(&self.header().join(","));
        s.push('\n');
        let exact = self
            .step
            .filter(|st| self.time.iter().all(|&t| st.index_of(t).is_some()));
        for (i, &t) in self.time.iter().enumerate() {
            match exact.and_then(|st| st.index_of(t).map(|k| (st, k))) {
                Some((st, k)) => st.write_multiple(&mut s, k),
                None => write_number(&mut s, t),
            }
            for c in &kept {
                s.push(',');
                if let Some(&v) = c.values.get(i) {
                    self.write_value(&mut s, v * c.scale);
                }
            }
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn numbers_are_short_and_use_an_exponent_outside_the_plain_range() {
        assert_eq!(number(0.14400000000000002), "0.14400000000000002");
        assert_eq!(number(0.144), "0.144");
        assert_eq!(number(-8.31e-98), "-8.31e-98");
        assert_eq!(number(1.5e12), "1.5e12");
        assert_eq!(number(123456789.0), "123456789");
        assert_eq!(number(1e9), "1e9");
        assert_eq!(number(1e-4), "0.0001");
        assert_eq!(number(9.99e-5), "9.99e-5");
        assert_eq!(number(-0.0), "0");
        assert_eq!(number(f64::NAN), "NaN");
        assert_eq!(number(f64::NEG_INFINITY), "-inf");
        assert!(number(-f64::MIN_POSITIVE).len() < 30);
    }

    proptest! {
        /// The defining property: every finite number parses back to itself, in at most 24 characters.
        #[test]
        fn numbers_round_trip(bits in any::<u64>()) {
            let x = f64::from_bits(bits);
            prop_assume!(x.is_finite());
            let s = number(x);
            prop_assert!(s.len() <= 24, "{s}");
            prop_assert_eq!(s.parse::<f64>().unwrap(), x);
        }

        /// Times are exact: the decimal written for `k * step` is the decimal product.
        #[test]
        fn times_are_exact_multiples(k in -100_000i64..100_000, m in 1u64..100_000, e in 0u32..8) {
            let step_text = format!("{}e-{e}", m);
            let step: f64 = step_text.parse().unwrap();
            let d = DecimalStep::new(step).unwrap();
            let mut s = String::new();
            d.write_multiple(&mut s, k);
            // Compare against integer arithmetic on the decimal digits.
            let exact = (k as i128) * (m as i128);
            let parsed: f64 = s.parse().unwrap();
            let expected: f64 = format!("{exact}e-{e}").parse().unwrap();
            prop_assert_eq!(parsed, expected);
            prop_assert!(!s.contains('e'), "{}", s);
            prop_assert_eq!(d.index_of(k as f64 * step), Some(k));
        }
    }

    #[test]
    fn fixed_precision_has_no_negative_zero() {
        let mut s = String::new();
        write_fixed(&mut s, -1e-12, 6);
        assert_eq!(s, "0.000000");
        s.clear();
        write_fixed(&mut s, -0.0015, 3);
        assert!(s == "-0.002" || s == "-0.001", "{s}");
        s.clear();
        write_fixed(&mut s, 0.144, 4);
        assert_eq!(s, "0.1440");
    }

    #[test]
    fn time_column_is_written_as_multiples_of_the_step() {
        let step = 0.016;
        let t: Vec<f64> = (0..20).map(|i| i as f64 * step).collect();
        assert_eq!(t[9], 0.14400000000000002, "the float product is not 0.144");
        let x: Vec<f64> = t.iter().map(|t| t * t).collect();
        let mut table = Table::new(CsvOptions::default(), "t", &t, Some(step));
        table.command("platform_x", Quantity::Length, &x);
        let csv = table.finish();
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(rows[0], "t_s,platform_x_m");
        assert!(rows[10].starts_with("0.144,"), "{}", rows[10]);
        assert!(rows[11].starts_with("0.16,"), "{}", rows[11]);
        // Every cell parses back to the value it stands for.
        for (i, row) in rows[1..].iter().enumerate() {
            let cells: Vec<f64> = row.split(',').map(|c| c.parse().unwrap()).collect();
            assert!((cells[0] - t[i]).abs() <= 1e-15);
            assert_eq!(cells[1], x[i]);
        }
        // Inferred step, negative start (a preactuation phase).
        let t2: Vec<f64> = (-3..3).map(|i| i as f64 * 0.001).collect();
        let csv = Table::new(CsvOptions::default(), "t", &t2, None).finish();
        assert_eq!(csv, "t_s\n-0.003\n-0.002\n-0.001\n0\n0.001\n0.002\n");
        // A time column that is not on the grid falls back to the number format.
        let t3 = [0.0, 0.1, 0.25];
        let csv = Table::new(CsvOptions::default(), "t", &t3, None).finish();
        assert_eq!(csv, "t_s\n0\n0.1\n0.25\n");
    }

    #[test]
    fn millimetres_and_degrees_scale_and_rename() {
        let t = [0.0, 0.5];
        let x = [0.25, -1.0];
        let th = [std::f64::consts::PI, 0.0];
        let f = [3.0, 4.0];
        let opts = CsvOptions {
            units: Units::Millimetre,
            ..CsvOptions::default()
        };
        let mut table = Table::new(opts, "t", &t, Some(0.5));
        table
            .command("platform_x", Quantity::Length, &x)
            .column("theta_x", Quantity::Angle, &th)
            .column("force_x", Quantity::Force, &f);
        assert_eq!(
            table.finish(),
            "t_s,platform_x_mm,theta_x_deg,force_x_n\n0,250,180,3\n0.5,-1000,0,4\n"
        );
    }

    #[test]
    fn command_only_tables_keep_the_command_columns() {
        let t = [0.0, 1.0];
        let a = [1.0, 2.0];
        let b = [3.0];
        let opts = CsvOptions {
            columns: Columns::Command,
            precision: Some(2),
            ..CsvOptions::default()
        };
        let mut table = Table::new(opts, "t", &t, Some(1.0));
        table
            .command("platform_x", Quantity::Length, &a)
            .column("load_reference_x", Quantity::Length, &a)
            .command("platform_vx", Quantity::Speed, &b);
        assert_eq!(table.header(), ["t_s", "platform_x_m", "platform_vx_m_s"]);
        // The short column leaves its cell empty; times stay exact, values get 2 decimals.
        assert_eq!(
            table.finish(),
            "t_s,platform_x_m,platform_vx_m_s\n0,1.00,3.00\n1,2.00,\n"
        );
    }

    #[test]
    fn options_parse() {
        assert_eq!(Units::parse("MM"), Some(Units::Millimetre));
        assert_eq!(Units::parse("si"), Some(Units::Si));
        assert_eq!(Units::parse("inch"), None);
        assert_eq!(Columns::parse("command"), Some(Columns::Command));
        assert_eq!(Columns::parse("cmd"), None);
        assert_eq!(DecimalStep::new(0.0), None);
        assert_eq!(DecimalStep::new(f64::NAN), None);
        let mut s = String::new();
        DecimalStep::new(2e3).unwrap().write_multiple(&mut s, 7);
        assert_eq!(s, "14000");
    }
}
