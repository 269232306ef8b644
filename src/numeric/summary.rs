//! Statistics of a sample that merge exactly: a study split into shards (run ranges computed on
//! different replicas) gives, once its shards' summaries are merged, the very same summary as the
//! study computed in one piece, bit for bit, whatever the split and the merge order.
//!
//! Floating-point sums depend on their order, so the sums here are fixed-point integers: each
//! value is rounded once to a multiple of `2^-FRACTION_BITS` and the integers add associatively.
//! Counts, minimum, maximum and a histogram with data-independent edges (log-spaced, the same for
//! every shard) merge exactly too. Quantiles come from the histogram (within one bin).

/// Fraction bits of the fixed-point sums: a resolution of `2^-64` (about `5.4e-20`) and a range
/// of `2^62` (about `4.6e18`) for the sum of values and for the sum of squares.
pub(crate) const FRACTION_BITS: i32 = 64;

/// Largest magnitude added to the sums; larger (and non-finite) values are counted in
/// [`Summary::non_finite`] instead, so that 10 million values cannot overflow the sums.
pub(crate) const MAX_VALUE: f64 = 1e6;

/// Why two summaries cannot merge, or a value cannot be added.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SummaryError {
    /// The histograms have different edges (different settings).
    #[error("the summaries have different histogram edges")]
    EdgesDiffer,
    /// A fixed-point sum would leave its range.
    #[error(
        "a sum leaves the fixed-point range (a value above about 2e9, or sums above about 4e18)"
    )]
    Overflow,
}

/// A histogram with fixed log-spaced edges: `bins` bins per the range `[low, high)`, plus the
/// counts below `low` (including zero and negative values) and at or above `high`.
#[derive(Debug, Clone, PartialEq)]
pub struct LogHistogram {
    /// Lower edge of the first bin (positive).
    pub low: f64,
    /// Upper edge of the last bin.
    pub high: f64,
    /// Count per bin.
    pub counts: Vec<u64>,
    /// Values below `low`.
    pub below: u64,
    /// Values at or above `high`.
    pub above: u64,
}

impl LogHistogram {
    /// `bins` log-spaced bins over `[low, high)`; `None` unless `0 < low < high` are finite and
    /// `bins >= 1`.
    pub fn new(low: f64, high: f64, bins: usize) -> Option<Self> {
        (low > 0.0 && high > low && high.is_finite() && bins >= 1).then(|| LogHistogram {
            low,
            high,
            counts: vec![0; bins],
            below: 0,
            above: 0,
        })
    }

    /// The edges, `bins + 1` of them.
    pub(crate) fn edges(&self) -> Vec<f64> {
        let n = self.counts.len();
        let ratio = (self.high / self.low).ln();
        (0..=n)
            .map(|i| {
                if i == n {
                    self.high
                } else {
                    self.low * (ratio * i as f64 / n as f64).exp()
                }
            })
            .collect()
    }

    fn bin(&self, x: f64) -> Option<usize> {
        if x.is_nan() || x < self.low || x >= self.high {
            return None;
        }
        let n = self.counts.len();
        let f = (x / self.low).ln() / (self.high / self.low).ln();
        Some(((f * n as f64) as usize).min(n - 1))
    }

    fn add(&mut self, x: f64) {
        match self.bin(x) {
            Some(i) => self.counts[i] += 1,
            None if x >= self.high => self.above += 1,
            None => self.below += 1,
        }
    }

    fn same_edges(&self, other: &Self) -> bool {
        self.low.to_bits() == other.low.to_bits()
            && self.high.to_bits() == other.high.to_bits()
            && self.counts.len() == other.counts.len()
    }

    /// Total count.
    pub fn total(&self) -> u64 {
        self.below + self.above + self.counts.iter().sum::<u64>()
    }
}

/// Count, exact sums, extremes and a histogram of a sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Values added (finite ones; non-finite values are counted apart).
    pub count: u64,
    /// Values not finite or beyond `MAX_VALUE` (a diverged run), not in the sums.
    pub non_finite: u64,
    /// Sum of the values, in units of `2^-FRACTION_BITS`.
    pub sum_fixed: i128,
    /// Sum of the squared values, in units of `2^-FRACTION_BITS`.
    pub sum_squares_fixed: i128,
    /// Smallest value (`+inf` when empty).
    pub min: f64,
    /// Largest value (`-inf` when empty).
    pub max: f64,
    /// The histogram.
    pub histogram: LogHistogram,
}

fn to_fixed(x: f64) -> Result<i128, SummaryError> {
    let scaled = (x * 2f64.powi(FRACTION_BITS)).round();
    // i128 holds 2^127; the sums' own overflow is caught by checked additions.
    if scaled.abs() >= 2f64.powi(126) {
        return Err(SummaryError::Overflow);
    }
    Ok(scaled as i128)
}

fn from_fixed(v: i128) -> f64 {
    v as f64 / 2f64.powi(FRACTION_BITS)
}

impl Summary {
    /// An empty summary with this histogram.
    pub fn new(histogram: LogHistogram) -> Self {
        Summary {
            count: 0,
            non_finite: 0,
            sum_fixed: 0,
            sum_squares_fixed: 0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            histogram,
        }
    }

    /// Add one value.
    pub fn add(&mut self, x: f64) -> Result<(), SummaryError> {
        if !(x.is_finite() && x.abs() <= MAX_VALUE) {
            self.non_finite += 1;
            return Ok(());
        }
        let (s, q) = (to_fixed(x)?, to_fixed(x * x)?);
        self.sum_fixed = self
            .sum_fixed
            .checked_add(s)
            .ok_or(SummaryError::Overflow)?;
        self.sum_squares_fixed = self
            .sum_squares_fixed
            .checked_add(q)
            .ok_or(SummaryError::Overflow)?;
        self.count += 1;
        self.min = self.min.min(x);
        self.max = self.max.max(x);
        self.histogram.add(x);
        Ok(())
    }

    /// Merge `other` into `self`: the result does not depend on the order of merges.
    pub fn merge(&mut self, other: &Summary) -> Result<(), SummaryError> {
        if !self.histogram.same_edges(&other.histogram) {
            return Err(SummaryError::EdgesDiffer);
        }
        self.sum_fixed = self
            .sum_fixed
            .checked_add(other.sum_fixed)
            .ok_or(SummaryError::Overflow)?;
        self.sum_squares_fixed = self
            .sum_squares_fixed
            .checked_add(other.sum_squares_fixed)
            .ok_or(SummaryError::Overflow)?;
        self.count += other.count;
        self.non_finite += other.non_finite;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        for (a, b) in self
            .histogram
            .counts
            .iter_mut()
            .zip(&other.histogram.counts)
        {
            *a += b;
        }
        self.histogram.below += other.histogram.below;
        self.histogram.above += other.histogram.above;
        Ok(())
    }

    /// Sum of the values.
    pub fn sum(&self) -> f64 {
        from_fixed(self.sum_fixed)
    }

    /// Mean (NaN when empty).
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            f64::NAN
        } else {
            self.sum() / self.count as f64
        }
    }

    /// Population standard deviation (NaN when empty).
    pub(crate) fn std_dev(&self) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let n = self.count as f64;
        let mean = self.mean();
        (from_fixed(self.sum_squares_fixed) / n - mean * mean)
            .max(0.0)
            .sqrt()
    }

    /// The `p`-quantile (`p` in [0, 1]) from the histogram, interpolated log-linearly within its
    /// bin and clamped to `[min, max]`; NaN when empty.
    pub fn quantile(&self, p: f64) -> f64 {
        let h = &self.histogram;
        let total = h.total();
        if total == 0 || !p.is_finite() {
            return f64::NAN;
        }
        let target = p.clamp(0.0, 1.0) * total as f64;
        let mut seen = h.below as f64;
        if target <= seen {
            return self.min.min(h.low);
        }
        let edges = h.edges();
        for (i, &c) in h.counts.iter().enumerate() {
            let next = seen + c as f64;
            if target <= next && c > 0 {
                let f = (target - seen) / c as f64;
                let v = edges[i] * (edges[i + 1] / edges[i]).powf(f);
                return v.clamp(self.min, self.max);
            }
            seen = next;
        }
        self.max
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn hist() -> LogHistogram {
        LogHistogram::new(1e-9, 1e3, 120).unwrap()
    }

    fn summary_of(values: &[f64]) -> Summary {
        let mut s = Summary::new(hist());
        for v in values {
            s.add(*v).unwrap();
        }
        s
    }

    proptest! {
        /// Any split into three shards, merged in any order, is the unsharded summary exactly.
        #[test]
        fn shards_merge_to_the_whole_exactly(
            values in proptest::collection::vec(prop_oneof![1e-12f64..1e-6, 1e-6f64..1.0, 1.0f64..1e4], 0..300),
            a in 0usize..300, b in 0usize..300, order in 0usize..6,
        ) {
            let n = values.len();
            let (i, j) = (a.min(n).min(b.min(n)), a.min(n).max(b.min(n)));
            let parts = [summary_of(&values[..i]), summary_of(&values[i..j]), summary_of(&values[j..])];
            let orders = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
            let o = orders[order];
            let mut merged = parts[o[0]].clone();
            merged.merge(&parts[o[1]]).unwrap();
            merged.merge(&parts[o[2]]).unwrap();
            prop_assert_eq!(merged, summary_of(&values));
        }
    }

    #[test]
    fn moments_match_a_direct_computation() {
        let values: Vec<f64> = (1..=1000).map(|i| 1e-3 * i as f64).collect();
        let s = summary_of(&values);
        let mean = values.iter().sum::<f64>() / 1000.0;
        let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / 1000.0;
        assert!((s.mean() - mean).abs() < 1e-15, "{} {mean}", s.mean());
        assert!((s.std_dev() - var.sqrt()).abs() < 1e-12);
        assert_eq!((s.min, s.max, s.count), (1e-3, 1.0, 1000));
        assert_eq!(s.histogram.total(), 1000);
        // 120 bins over 12 decades: a bin is 10^0.1 wide, so a quantile is within 26 %.
        let median = s.quantile(0.5);
        assert!((median / 0.5 - 1.0).abs() < 0.26, "{median}");
        assert!((s.quantile(0.99) / 0.99 - 1.0).abs() < 0.26);
        assert_eq!(s.quantile(1.0), 1.0);
    }

    #[test]
    fn different_edges_do_not_merge_and_overflow_is_an_error() {
        let mut a = Summary::new(hist());
        let b = Summary::new(LogHistogram::new(1e-9, 1e3, 60).unwrap());
        assert_eq!(a.merge(&b), Err(SummaryError::EdgesDiffer));
        a.add(1e30).unwrap();
        a.add(f64::NAN).unwrap();
        assert_eq!((a.count, a.non_finite), (0, 2));
        assert_eq!(to_fixed(1e40), Err(SummaryError::Overflow));
        assert!(LogHistogram::new(0.0, 1.0, 10).is_none());
    }

    #[test]
    fn edges_are_log_spaced_and_values_land_in_their_bin() {
        let h = LogHistogram::new(1.0, 1000.0, 3).unwrap();
        let e = h.edges();
        assert_eq!(e.len(), 4);
        assert!((e[1] - 10.0).abs() < 1e-12 && (e[2] - 100.0).abs() < 1e-10);
        let mut s = Summary::new(h);
        for v in [0.5, 1.0, 9.99, 10.5, 999.0, 1000.0] {
            s.add(v).unwrap();
        }
        assert_eq!(s.histogram.counts, vec![2, 1, 1]);
        assert_eq!((s.histogram.below, s.histogram.above), (1, 1));
    }
}
