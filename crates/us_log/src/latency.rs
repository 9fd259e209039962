//! [`LatencyStats`]: the percentiles of a control loop's latencies, one definition for the
//! session report (`us-runtime`) and for `us-runtime inspect` of its log.

use serde::Serialize;

/// Percentiles of a latency sample, s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LatencyStats {
    /// Control periods measured.
    pub count: usize,
    /// Median, s.
    pub p50_s: f64,
    /// 99th percentile (nearest rank), s.
    pub p99_s: f64,
    /// Largest, s.
    pub max_s: f64,
}

impl LatencyStats {
    /// The statistics of `samples` (s); all zero for none.
    pub fn of(samples: &[f64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        let mut v = samples.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Self {
            count: v.len(),
            p50_s: rank(0.5),
            p99_s: rank(0.99),
            max_s: v[v.len() - 1],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=200).map(f64::from).collect();
        let s = LatencyStats::of(&v);
        assert_eq!(
            (s.count, s.p50_s, s.p99_s, s.max_s),
            (200, 100.0, 198.0, 200.0)
        );
        assert_eq!(LatencyStats::of(&[]), LatencyStats::default());
        assert_eq!(LatencyStats::of(&[0.5]).p99_s, 0.5);
    }
}
