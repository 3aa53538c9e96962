//! Latency statistics: quantiles within the histogram's 1%, in order, never above the
//! exact maximum, and no allocation while recording.

use tactus_core::alloc_counter::{thread_allocations, CountingAllocator};
use tactus_core::latency::LatencyStats;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn quantiles_are_within_one_percent_ordered_and_capped_by_the_maximum() {
    let mut s = LatencyStats::new();
    // 1..=10,000 µs once each, in a scrambled order.
    let values: Vec<u64> = (0..10_000u64).map(|i| ((i * 7919) % 10_000 + 1) * 1000).collect();
    let before = thread_allocations();
    for &v in &values {
        s.record(v);
    }
    assert_eq!(thread_allocations() - before, 0, "recording allocated");
    assert_eq!((s.count(), s.max, s.last), (10_000, 10_000_000, *values.last().expect("values")));
    for (q, exact) in [(0.5, 5_000_000.0), (0.9, 9_000_000.0), (0.99, 9_900_000.0)] {
        let got = s.quantile(q) as f64;
        assert!((got - exact).abs() <= 0.01 * exact, "q{q}: {got} vs {exact}");
    }
    let qs: Vec<u64> = [0.5, 0.9, 0.99, 0.999, 0.9999, 1.0].iter().map(|&q| s.quantile(q)).collect();
    assert!(qs.windows(2).all(|w| w[0] <= w[1]), "{qs:?}");
    assert!(qs.iter().all(|&q| q <= s.max), "{qs:?} vs max {}", s.max);
    assert!(s.p50 > 0 && s.p99 >= s.p50, "refreshed while recording: {} {}", s.p50, s.p99);
}

#[test]
fn a_single_odd_value_is_its_own_maximum_and_every_quantile() {
    let mut s = LatencyStats::new();
    s.record(50_279_548);
    for q in [0.5, 0.99, 0.9999] {
        assert_eq!(s.quantile(q), 50_279_548, "q{q}");
    }
    s.record(0); // clamped into the range, not lost
    assert_eq!((s.count(), s.last, s.max), (2, 0, 50_279_548));
    assert_eq!(s.quantile(0.25), 1, "recorded as the histogram's lowest value, 1 ns");
    assert_eq!(s.quantile(0.75), 50_279_548);
}

#[test]
fn a_reports_quantiles_are_the_quantiles_in_microseconds() {
    let mut s = LatencyStats::new();
    for v in 1..=1000u64 {
        s.record(v * 1000);
    }
    let q = s.quantiles_us();
    assert_eq!(q.p50, s.quantile(0.5) as f64 / 1e3);
    assert_eq!(q.p99, s.quantile(0.99) as f64 / 1e3);
    assert_eq!(q.p999, s.quantile(0.999) as f64 / 1e3);
    assert_eq!(q.max, 1000.0);
    assert!(q.p50 < q.p99 && q.p99 <= q.p999 && q.p999 <= q.max, "{q:?}");
}
