//! Sharded Monte Carlo studies: the mergeable statistics a shard of a robustness study reports,
//! and `POST /v1/feedforward/robustness/merge`, which merges shards into the statistics of the
//! whole study, exactly (see [`crate::numeric::summary`]): the merged block equals, field for
//! field, the block of the same study computed in one piece.
//!
//! A study of `runs` runs split into `count` shards gives shard `index` the runs
//! `[index * runs / count, (index + 1) * runs / count)`; every run draws from its own seed
//! (study seed and run index), so a run's result does not depend on the shard that computes it.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::{compute, AppState, FormatQuery, Problem};
use crate::contract::{ApiError, Budget, Endpoint, Violation};
use crate::numeric::summary::{LogHistogram, Summary, FRACTION_BITS};

/// Histogram range of the RMS errors (m or rad): 1e-9 to 1e3, 10 bins per decade. Fixed, so that
/// the histograms of every shard have the same edges.
pub const RMS_HISTOGRAM: (f64, f64, usize) = (1e-9, 1e3, 120);

/// The empty summary of RMS errors that every shard starts from.
pub fn rms_summary() -> Summary {
    let (low, high, bins) = RMS_HISTOGRAM;
    match LogHistogram::new(low, high, bins) {
        Some(h) => Summary::new(h),
        // The constants are valid; this arm is never taken.
        None => Summary::new(LogHistogram {
            low,
            high,
            counts: vec![0; bins.max(1)],
            below: 0,
            above: 0,
        }),
    }
}

/// The runs of shard `index` of `count` in a study of `runs` runs.
pub fn shard_runs(runs: u64, index: u64, count: u64) -> std::ops::Range<u64> {
    let count = count.max(1);
    let index = index.min(count - 1);
    let at = |i: u64| ((runs as u128 * i as u128) / count as u128) as u64;
    at(index)..at(index + 1)
}

/// Which part of a study: shard `index` (from 0) of `count`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub struct StudyShard {
    /// Index of this shard, from 0.
    #[schema(minimum = 0, example = 0)]
    pub index: u64,
    /// Number of shards the study is split into.
    #[schema(minimum = 1, example = 3)]
    pub count: u64,
}

/// The histogram of the runs' RMS errors: log-spaced bins from `low` to `high`.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StudyHistogram {
    /// Lower edge of the first bin (below `high`).
    #[schema(exclusive_minimum = 0)]
    pub low: f64,
    /// Upper edge of the last bin.
    pub high: f64,
    /// Runs per bin.
    #[schema(min_items = 1)]
    pub counts: Vec<u64>,
    /// Runs below `low`.
    pub below: u64,
    /// Runs at or above `high`.
    pub above: u64,
}

/// Mergeable statistics of (part of) a study's RMS errors. Sums are fixed-point integers in units
/// of `2^-fraction_bits`, written as decimal strings (they exceed JSON's exact integers).
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StudyStatistics {
    /// Runs in the whole study.
    pub study_runs: u64,
    /// Seed of the whole study.
    pub seed: u64,
    /// Number of shards the study was split into (1: not split).
    #[schema(minimum = 1)]
    pub shard_count: u64,
    /// Indices of the shards these statistics cover, ascending.
    pub shards: Vec<u64>,
    /// Runs covered with a finite RMS error.
    pub runs: u64,
    /// Runs whose simulation diverged (non-finite error).
    pub non_finite: u64,
    /// Fraction bits of the fixed-point sums (64, the only value this version writes).
    #[schema(minimum = 64, maximum = 64)]
    pub fraction_bits: i32,
    /// Sum of the RMS errors, fixed point (a decimal integer).
    #[schema(example = "123456789012345678901", pattern = "^[+-]?[0-9]{1,39}$")]
    pub sum_fixed: String,
    /// Sum of the squared RMS errors, fixed point (a decimal integer).
    #[schema(pattern = "^[+-]?[0-9]{1,39}$")]
    pub sum_squares_fixed: String,
    /// Smallest RMS error (null when no run).
    pub min: Option<f64>,
    /// Largest RMS error (null when no run).
    pub max: Option<f64>,
    /// Mean RMS error (null when no run).
    pub mean: Option<f64>,
    /// Standard deviation of the RMS errors (null when no run).
    pub std_dev: Option<f64>,
    /// The histogram.
    pub histogram: StudyHistogram,
}

impl StudyStatistics {
    /// The wire form of `s`, for the shards `shards` of a study.
    pub fn from_summary(
        s: &Summary,
        study_runs: u64,
        seed: u64,
        shard_count: u64,
        shards: Vec<u64>,
    ) -> Self {
        let finite = |v: f64| (s.count > 0 && v.is_finite()).then_some(v);
        StudyStatistics {
            study_runs,
            seed,
            shard_count,
            shards,
            runs: s.count,
            non_finite: s.non_finite,
            fraction_bits: FRACTION_BITS,
            sum_fixed: s.sum_fixed.to_string(),
            sum_squares_fixed: s.sum_squares_fixed.to_string(),
            min: finite(s.min),
            max: finite(s.max),
            mean: finite(s.mean()),
            std_dev: finite(s.std_dev()),
            histogram: StudyHistogram {
                low: s.histogram.low,
                high: s.histogram.high,
                counts: s.histogram.counts.clone(),
                below: s.histogram.below,
                above: s.histogram.above,
            },
        }
    }

    /// Back to a [`Summary`]; violations below `ptr`.
    pub fn to_summary(&self, ptr: &str) -> Result<Summary, Vec<Violation>> {
        let mut v = Vec::new();
        if self.fraction_bits != FRACTION_BITS {
            v.push(Violation::new(
                format!("{ptr}/fraction_bits"),
                format!("must be {FRACTION_BITS}"),
            ));
        }
        let int = |name: &str, s: &str, v: &mut Vec<Violation>| {
            s.parse::<i128>().unwrap_or_else(|_| {
                v.push(Violation::new(
                    format!("{ptr}/{name}"),
                    "must be a decimal integer",
                ));
                0
            })
        };
        let sum_fixed = int("sum_fixed", &self.sum_fixed, &mut v);
        let sum_squares_fixed = int("sum_squares_fixed", &self.sum_squares_fixed, &mut v);
        let h = &self.histogram;
        let histogram = match LogHistogram::new(h.low, h.high, h.counts.len()) {
            Some(mut hist) => {
                hist.counts.clone_from(&h.counts);
                hist.below = h.below;
                hist.above = h.above;
                if hist.total() != self.runs {
                    v.push(Violation::new(
                        format!("{ptr}/histogram"),
                        "its counts must add up to `runs`",
                    ));
                }
                hist
            }
            None => {
                v.push(Violation::new(
                    format!("{ptr}/histogram"),
                    "needs 0 < low < high and at least one bin",
                ));
                return Err(v);
            }
        };
        let (min, max) = match (self.runs, self.min, self.max) {
            (0, _, _) => (f64::INFINITY, f64::NEG_INFINITY),
            (_, Some(a), Some(b)) if a.is_finite() && b.is_finite() && a <= b => (a, b),
            _ => {
                v.push(Violation::new(
                    format!("{ptr}/min"),
                    "min and max must be finite, min <= max, when runs > 0",
                ));
                (0.0, 0.0)
            }
        };
        if !v.is_empty() {
            return Err(v);
        }
        Ok(Summary {
            count: self.runs,
            non_finite: self.non_finite,
            sum_fixed,
            sum_squares_fixed,
            min,
            max,
            histogram,
        })
    }
}

/// Shards of one study to merge.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MergeRequest {
    /// The `study.statistics` of each shard's response (or of earlier merges), at least one.
    #[schema(min_items = 1)]
    pub shards: Vec<StudyStatistics>,
}

/// The merged statistics.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
pub struct MergeResponse {
    /// Whether every shard of the study is in.
    pub complete: bool,
    /// Shard indices still missing.
    pub missing_shards: Vec<u64>,
    /// The merged statistics (mergeable again).
    pub statistics: StudyStatistics,
    /// 50th, 90th, 95th and 99th percentiles of the RMS error, from the histogram (within one
    /// bin, a factor of 10^0.1).
    pub percentiles: Vec<MergedPercentile>,
}

/// One percentile from the merged histogram.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
pub struct MergedPercentile {
    /// Percent.
    pub percent: f64,
    /// RMS error (null when no run).
    pub value: Option<f64>,
}

/// Merge shards' statistics.
pub fn merge(shards: &[StudyStatistics]) -> Result<MergeResponse, ApiError> {
    let Some(first) = shards.first() else {
        return Err(ApiError::invalid("/shards", "needs at least one shard"));
    };
    let mut covered: Vec<u64> = Vec::new();
    let mut merged: Option<Summary> = None;
    let mut errors = Vec::new();
    for (i, s) in shards.iter().enumerate() {
        let ptr = format!("/shards/{i}");
        if (s.study_runs, s.seed, s.shard_count)
            != (first.study_runs, first.seed, first.shard_count)
        {
            errors.push(Violation::new(
                &ptr,
                "study_runs, seed and shard_count must be those of the first shard",
            ));
            continue;
        }
        for &index in &s.shards {
            if index >= s.shard_count {
                errors.push(Violation::new(
                    format!("{ptr}/shards"),
                    format!("shard {index} is not below shard_count {}", s.shard_count),
                ));
            } else if covered.contains(&index) {
                errors.push(Violation::new(
                    format!("{ptr}/shards"),
                    format!("shard {index} is already in an earlier entry"),
                ));
            } else {
                covered.push(index);
            }
        }
        match s.to_summary(&ptr) {
            Ok(summary) => match &mut merged {
                None => merged = Some(summary),
                Some(m) => {
                    if let Err(e) = m.merge(&summary) {
                        errors.push(Violation::new(&ptr, e.to_string()));
                    }
                }
            },
            Err(v) => errors.extend(v),
        }
    }
    if !errors.is_empty() {
        return Err(ApiError::Invalid(errors));
    }
    let merged = merged.ok_or_else(|| ApiError::invalid("/shards", "needs at least one shard"))?;
    covered.sort_unstable();
    let missing: Vec<u64> = (0..first.shard_count)
        .filter(|i| covered.binary_search(i).is_err())
        .collect();
    let finite = |v: f64| (merged.count > 0 && v.is_finite()).then_some(v);
    Ok(MergeResponse {
        complete: missing.is_empty(),
        missing_shards: missing,
        percentiles: [50.0, 90.0, 95.0, 99.0]
            .iter()
            .map(|&p| MergedPercentile {
                percent: p,
                value: finite(merged.quantile(p / 100.0)),
            })
            .collect(),
        statistics: StudyStatistics::from_summary(
            &merged,
            first.study_runs,
            first.seed,
            first.shard_count,
            covered,
        ),
    })
}

/// `POST /v1/feedforward/robustness/merge`.
pub struct MergeEndpoint;

impl Endpoint for MergeEndpoint {
    const NAME: &'static str = "feedforward/robustness/merge";
    type Request = MergeRequest;
    type Response = MergeResponse;

    fn compute(req: MergeRequest, budget: &Budget) -> Result<MergeResponse, ApiError> {
        budget.admit(
            req.shards
                .iter()
                .map(|s| s.histogram.counts.len() as f64 + 1.0)
                .sum(),
            "/shards",
            "histogram bins",
        )?;
        merge(&req.shards)
    }

    fn svg(r: &MergeResponse) -> Option<String> {
        Some(super::feedforward::render::merge_svg(r))
    }
}

post_endpoint! {
    /// Merge the statistics of a robustness study's shards (`study.shard`) into those of the
    /// whole study: exactly the statistics the unsharded study reports.
    merge_studies: MergeEndpoint, "/v1/feedforward/robustness/merge", tag "feedforward",
    MergeRequest => MergeResponse,
    ok "The merged statistics",
    invalid "Shards of different studies, a shard twice, or inconsistent statistics"
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats_of(values: &[f64], index: u64, count: u64) -> StudyStatistics {
        let mut s = rms_summary();
        for v in values {
            s.add(*v).unwrap();
        }
        StudyStatistics::from_summary(&s, 10, 7, count, vec![index])
    }

    #[test]
    fn shard_ranges_partition_the_runs() {
        for (runs, count) in [(10u64, 3u64), (2000, 7), (1, 4), (0, 2), (1_000_000, 64)] {
            let mut next = 0;
            for i in 0..count {
                let r = shard_runs(runs, i, count);
                assert_eq!(r.start, next);
                next = r.end;
            }
            assert_eq!(next, runs);
        }
    }

    #[test]
    fn merging_three_shards_gives_the_whole_and_reports_completeness() {
        let values: Vec<f64> = (0..10).map(|i| 1e-3 * (1.0 + i as f64).powi(2)).collect();
        let whole = stats_of(&values, 0, 1);
        let parts: Vec<StudyStatistics> = (0..3)
            .map(|i| {
                let r = shard_runs(10, i, 3);
                stats_of(&values[r.start as usize..r.end as usize], i, 3)
            })
            .collect();
        let partial = merge(&parts[..2]).unwrap();
        assert!(!partial.complete);
        assert_eq!(partial.missing_shards, vec![2]);
        let merged = merge(&[parts[2].clone(), partial.statistics.clone()]).unwrap();
        assert!(merged.complete);
        let mut expected = whole.clone();
        expected.shard_count = 3;
        expected.shards = vec![0, 1, 2];
        assert_eq!(merged.statistics, expected);
        // A shard twice is refused, at its pointer.
        let e = merge(&[parts[0].clone(), parts[0].clone()]).unwrap_err();
        assert!(format!("{e}").contains("/shards/1/shards"), "{e}");
    }

    #[test]
    fn tampered_statistics_are_refused() {
        let mut s = stats_of(&[1e-3, 2e-3], 0, 2);
        s.sum_fixed = "not a number".into();
        s.histogram.below += 1;
        let e = merge(&[s]).unwrap_err();
        let text = format!("{e}");
        assert!(text.contains("/shards/0/sum_fixed") && text.contains("/shards/0/histogram"));
    }
}
