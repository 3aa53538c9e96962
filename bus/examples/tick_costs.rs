//! What the book-keeping around a tick costs: `getrusage(RUSAGE_THREAD)` (the voluntary
//! switch count), reading `/proc/thread-self/status` (where the supervisor reads it
//! instead), `clock_gettime`, one record into an HDR histogram, and a copy of a status of
//! the size tactus-rt hands the supervisor each tick (a `TaskStatus`). Run on the CPU and priority of
//! tactus-rt for the figures that matter:
//! `cargo run --release -p tactus-bus --example tick_costs`.

use std::time::Instant;
use tactus_core::latency::LatencyStats;

fn per_call_ns(n: u32, mut f: impl FnMut()) -> f64 {
    for _ in 0..n / 10 {
        f();
    }
    let start = Instant::now();
    for _ in 0..n {
        f();
    }
    start.elapsed().as_nanos() as f64 / f64::from(n)
}

fn main() {
    let _ = tactus_bus::realtime::set_fifo(80);
    let _ = tactus_bus::realtime::place_current_thread(&tactus_core::config::placement::CpuPlacement::Last);
    let getrusage = per_call_ns(200_000, || {
        // SAFETY: plain data written by the kernel for this thread.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut usage) };
        std::hint::black_box(usage.ru_nvcsw);
    });
    let proc_status = per_call_ns(20_000, || {
        let text = std::fs::read_to_string("/proc/thread-self/status").unwrap_or_default();
        std::hint::black_box(text.len());
    });
    let clock = per_call_ns(1_000_000, || {
        std::hint::black_box(tactus_bus::monotonic_ns());
    });
    let mut stats = LatencyStats::new();
    let mut x = 12_345u64;
    let record = per_call_ns(1_000_000, || {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        stats.record(20_000 + (x >> 50));
    });
    // The bulk of tactusd's RtStatus hand-over: a TaskStatus (RtFigures adds ~100 bytes).
    let size = std::mem::size_of::<tactus_core::task::TaskStatus>();
    let src = vec![1u8; size];
    let mut dst = vec![0u8; size];
    let copy = per_call_ns(1_000_000, || {
        dst.copy_from_slice(std::hint::black_box(&src));
        std::hint::black_box(&dst);
    });
    println!("getrusage(RUSAGE_THREAD)         {getrusage:8.1} ns");
    println!("read /proc/thread-self/status    {proc_status:8.1} ns");
    println!("clock_gettime(CLOCK_MONOTONIC)   {clock:8.1} ns");
    println!(
        "LatencyStats::record             {record:8.1} ns (a quantile scan every {} records)",
        tactus_core::latency::REFRESH_EVERY
    );
    println!("copy of {size} bytes (status)     {copy:8.1} ns");
}
