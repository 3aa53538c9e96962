//! `bus::wait_until` over a real iceoryx2 event with nobody notifying: whatever time is
//! left (down to nothing), the wait returns, and it returns at the deadline rather than a
//! kernel tick later. iceoryx2 0.10's own `timed_wait` blocks for good with under 1 µs left.

use std::sync::mpsc;
use std::time::Duration;
use tactus_bus::{self as bus, Wake};
use tactus_core::alloc_counter::{thread_allocations, CountingAllocator};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

fn listener(tag: &str) -> (iceoryx2::node::Node<bus::Ipc>, bus::Event, iceoryx2::port::listener::Listener<bus::Ipc>) {
    bus::private_listener("tactus-test-wait", tag).expect("a private event")
}

/// Runs `f` on a thread and fails the test if it has not returned within `limit` (a
/// hanging wait must fail the test, not hang it).
fn returns_within<T: Send + 'static>(limit: Duration, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(limit).unwrap_or_else(|_| panic!("the wait did not return within {limit:?}: it hangs"))
}

#[test]
fn every_remaining_time_from_0_to_2_us_returns_at_the_deadline_with_no_notifier() {
    let mut overshoots = returns_within(Duration::from_secs(30), || {
        let (_node, _event, listener) = listener("short");
        let mut overshoots = Vec::new();
        // 0 to 2 µs left in 1 ns steps, and a deadline already passed.
        for remaining in (0..=2_000u64).chain([u64::MAX]) {
            let now = bus::monotonic_ns();
            let deadline = if remaining == u64::MAX { now - 1_000 } else { now + remaining };
            let woke = bus::wait_until(&listener, deadline);
            let after = bus::monotonic_ns();
            assert_eq!(woke, Wake::Deadline, "nobody notified, {remaining} ns left");
            assert!(after >= deadline, "returned {} ns before its deadline", deadline - after);
            overshoots.push(after - deadline);
        }
        overshoots
    });
    overshoots.sort_unstable();
    let median = overshoots[overshoots.len() / 2];
    // iceoryx2's timed_wait rounds up to the kernel tick (4-8 ms measured here); a host
    // stall can delay any single return, so the median is what is bounded.
    assert!(median < 1_000_000, "median overshoot {median} ns: the wait is rounded to a tick");
}

#[test]
fn a_longer_wait_ends_at_its_deadline_and_a_notification_ends_it_early() {
    let (median_ms, notified) = returns_within(Duration::from_secs(30), || {
        let (node, event, listener) = listener("long");
        let mut overshoots = Vec::new();
        for _ in 0..20 {
            let deadline = bus::monotonic_ns() + 3_000_000;
            assert_eq!(bus::wait_until(&listener, deadline), Wake::Deadline);
            overshoots.push(bus::monotonic_ns() - deadline);
        }
        overshoots.sort_unstable();
        let notifier = event.notifier_builder().create().expect("notifier");
        notifier.notify().expect("notify");
        let start = bus::monotonic_ns();
        let woke = bus::wait_until(&listener, start + 10_000_000_000);
        let took = bus::monotonic_ns() - start;
        // Every pending notification was consumed: the next wait runs to its deadline.
        let next = bus::wait_until(&listener, bus::monotonic_ns() + 1_000_000);
        drop((notifier, listener, event, node));
        (overshoots[10] as f64 / 1e6, (woke, took, next))
    });
    assert!(median_ms < 1.0, "median overshoot of a 3 ms wait: {median_ms} ms");
    let (woke, took, next) = notified;
    assert_eq!(woke, Wake::Notified);
    assert!(took < 1_000_000_000, "a pending notification ended the wait after {took} ns");
    assert_eq!(next, Wake::Deadline, "the notification was consumed");
}

/// "Allocation-free": neither a wait to the deadline, nor one a notification ends, nor one
/// whose deadline has passed allocates.
#[test]
fn waiting_allocates_nothing() {
    let counts = returns_within(Duration::from_secs(30), || {
        let (_node, event, listener) = listener("alloc");
        let notifier = event.notifier_builder().create().expect("notifier");
        let mut woke = [0u32; 3];
        let before = thread_allocations();
        for k in 0..300u64 {
            if k % 3 == 0 {
                let _ = notifier.notify();
            }
            let deadline = if k % 3 == 2 { bus::monotonic_ns() - 1 } else { bus::monotonic_ns() + 200_000 };
            match bus::wait_until(&listener, deadline) {
                Wake::Notified => woke[0] += 1,
                Wake::Deadline => woke[1] += 1,
                Wake::Interrupted => woke[2] += 1,
            }
        }
        (thread_allocations() - before, woke)
    });
    let (allocations, woke) = counts;
    assert_eq!(allocations, 0, "{allocations} allocations in 300 waits");
    assert!(woke[0] >= 100 && woke[1] >= 100, "both endings ran: {woke:?}");
}
