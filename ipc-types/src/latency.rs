//! A fixed histogram of durations, for the per-period figures a realtime loop keeps about
//! itself (wake-up latency, step time) without allocating: recording is an index computation
//! and an increment, the memory is part of the value.
//!
//! Resolution: 1 µs up to 1 ms, 10 µs up to 10 ms, 100 µs up to 100 ms; longer durations land
//! in one overflow bucket. The maximum is kept exactly. A percentile is the upper edge of the
//! bucket it falls in (so it never understates), capped at the exact maximum.

const FINE: usize = 1000; // 1 µs buckets: [0, 1 ms)
const MID: usize = 900; // 10 µs buckets: [1 ms, 10 ms)
const COARSE: usize = 900; // 100 µs buckets: [10 ms, 100 ms)
const BUCKETS: usize = FINE + MID + COARSE + 1;

/// A histogram of durations in nanoseconds.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    counts: [u32; BUCKETS],
    n: u64,
    max_ns: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

/// p50, p99 and max of a histogram [µs].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LatencySummary {
    /// Samples recorded.
    pub count: u64,
    /// Median [µs].
    pub p50_us: f64,
    /// 99th percentile [µs].
    pub p99_us: f64,
    /// Maximum [µs].
    pub max_us: f64,
}

impl core::fmt::Display for LatencySummary {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
            self.p50_us, self.p99_us, self.max_us
        )
    }
}

impl LatencyHistogram {
    /// An empty histogram.
    pub const fn new() -> Self {
        Self {
            counts: [0; BUCKETS],
            n: 0,
            max_ns: 0,
        }
    }

    fn bucket(ns: u64) -> usize {
        let us = ns / 1000;
        if us < FINE as u64 {
            us as usize
        } else if us < 10_000 {
            FINE + ((us - 1000) / 10) as usize
        } else if us < 100_000 {
            FINE + MID + ((us - 10_000) / 100) as usize
        } else {
            BUCKETS - 1
        }
    }

    /// Upper edge of bucket `b` [µs].
    fn upper_us(b: usize) -> f64 {
        if b < FINE {
            (b + 1) as f64
        } else if b < FINE + MID {
            1000.0 + ((b - FINE + 1) * 10) as f64
        } else if b < BUCKETS - 1 {
            10_000.0 + ((b - FINE - MID + 1) * 100) as f64
        } else {
            f64::INFINITY
        }
    }

    /// Records one duration [ns].
    pub fn record(&mut self, ns: u64) {
        let b = Self::bucket(ns);
        self.counts[b] = self.counts[b].saturating_add(1);
        self.n += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// The `q` quantile (0..=1) [µs]; 0 when empty.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let rank = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        let mut seen = 0u64;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                return Self::upper_us(b).min(self.max_us());
            }
        }
        self.max_us()
    }

    /// The maximum [µs].
    pub fn max_us(&self) -> f64 {
        self.max_ns as f64 / 1000.0
    }

    /// p50, p99 and max.
    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            count: self.n,
            p50_us: self.quantile_us(0.5),
            p99_us: self.quantile_us(0.99),
            max_us: self.max_us(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_bucket_upper_edges_capped_at_the_maximum() {
        let mut h = LatencyHistogram::new();
        assert_eq!(h.summary(), LatencySummary::default());
        for us in 1..=100u64 {
            h.record(us * 1000 + 500);
        }
        let s = h.summary();
        assert_eq!(s.count, 100);
        assert_eq!(s.p50_us, 51.0, "the 50th sample, 50.5 µs, is in [50, 51)");
        assert_eq!(s.p99_us, 100.0);
        assert_eq!(s.max_us, 100.5);
        h.record(5_432_000);
        assert_eq!(h.max_us(), 5432.0);
        assert_eq!(h.quantile_us(1.0), 5432.0, "capped at the exact maximum");
        h.record(3_000_000_000);
        assert_eq!(
            h.quantile_us(1.0),
            3_000_000.0,
            "overflow bucket: the maximum"
        );
    }

    #[test]
    fn every_range_maps_into_its_bucket() {
        for (ns, upper) in [
            (0u64, 1.0),
            (999_999, 1000.0),
            (1_000_000, 1010.0),
            (9_999_999, 10_000.0),
            (10_000_000, 10_100.0),
            (99_999_999, 100_000.0),
        ] {
            assert_eq!(
                LatencyHistogram::upper_us(LatencyHistogram::bucket(ns)),
                upper
            );
        }
    }
}
