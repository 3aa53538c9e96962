//! Latency statistics that may live on a real-time path.
//!
//! An HDR histogram (1 ns to 60 s, 2 significant digits: every value within 1%) allocated
//! once at set-up. Recording is a bucket increment; the quantiles are refreshed every
//! [`REFRESH_EVERY`] records by a scan of the fixed bucket array. Neither allocates.

use hdrhistogram::Histogram;

/// Records between two quantile refreshes.
pub const REFRESH_EVERY: u64 = 16;

/// A latency distribution with its newest quantiles, ns.
#[derive(Debug, Clone)]
pub struct LatencyStats {
    hist: Histogram<u64>,
    /// The latest value recorded.
    pub last: u64,
    /// Median as of the last refresh.
    pub p50: u64,
    /// 99th percentile as of the last refresh.
    pub p99: u64,
    /// Largest value recorded (exact).
    pub max: u64,
}

impl Default for LatencyStats {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyStats {
    /// Empty statistics. Allocates the bucket array (3,840 counters, 30 KiB): call at set-up.
    pub fn new() -> Self {
        LatencyStats {
            hist: Histogram::new_with_bounds(1, 60_000_000_000, 2).expect("constant bounds are valid"),
            last: 0,
            p50: 0,
            p99: 0,
            max: 0,
        }
    }

    /// Records one latency, ns (clamped to the histogram's 60 s range). Real-time safe.
    pub fn record(&mut self, ns: u64) {
        self.last = ns;
        self.max = self.max.max(ns);
        self.hist.saturating_record(ns.clamp(1, 60_000_000_000));
        if self.hist.len() % REFRESH_EVERY == 1 {
            self.p50 = self.quantile(0.5);
            self.p99 = self.quantile(0.99);
        }
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    /// The value at `q` (0 to 1) now, ns: the top of its 1% bucket, but never above the
    /// exact maximum. A scan of the fixed buckets; does not allocate.
    pub fn quantile(&self, q: f64) -> u64 {
        self.hist.value_at_quantile(q).min(self.max)
    }
}

/// A distribution as a report gives it, µs: the median, p99, p99.9 and the maximum.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct QuantilesUs {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest (exact).
    pub max: f64,
}

impl LatencyStats {
    /// [`QuantilesUs`] now (a scan of the fixed buckets; does not allocate).
    pub fn quantiles_us(&self) -> QuantilesUs {
        let us = |ns: u64| ns as f64 / 1e3;
        QuantilesUs {
            p50: us(self.quantile(0.5)),
            p99: us(self.quantile(0.99)),
            p999: us(self.quantile(0.999)),
            max: us(self.max),
        }
    }
}

/// True when something `late_ns` past its time, in a loop of period `period_ns`, was
/// stopped by the host (a VM's steal time, another process) rather than delayed by
/// ordinary scheduling: half a period or more, and at least 500 µs. Every process counts
/// its host stalls with this one rule, apart from misses.
pub fn host_stalled(late_ns: u64, period_ns: u64) -> bool {
    period_ns > 0 && late_ns > (period_ns / 2).max(500_000)
}
