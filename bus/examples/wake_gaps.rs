//! Does `wait_until` lose wake-ups? A second process notifies every 1 ms for 5 s; this one
//! waits with `wait_until` (`ppoll`) or iceoryx2's `timed_wait` (`timed`) and counts its
//! wake-ups and the gaps between them longer than 1.9 ms (a lost notification shows as a
//! 2 ms gap). Run: `cargo run --release -p tactus-bus --example wake_gaps -- ppoll`.

use std::time::Duration;
use tactus_bus as bus;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mode = std::env::args().nth(1).unwrap_or_else(|| "ppoll".into());
    let service =
        std::env::args().nth(2).unwrap_or_else(|| format!("tactus/example/gaps-{}/event", std::process::id()));
    let node = bus::node(&format!("gaps-{}", std::process::id()))?;
    let event = bus::event(&node, &service)?;
    if mode == "notifier" {
        let notifier = event.notifier_builder().create().map_err(|e| format!("{e:?}"))?;
        std::thread::sleep(Duration::from_millis(300));
        let mut t = bus::monotonic_ns();
        for _ in 0..5000 {
            t += 1_000_000;
            bus::sleep_until_ns(t);
            let _ = notifier.notify();
        }
        return Ok(());
    }
    let listener = event.listener_builder().create().map_err(|e| format!("{e:?}"))?;
    let mut child = std::process::Command::new(std::env::current_exe()?).args(["notifier", &service]).spawn()?;
    let (mut last, mut gaps, mut wakes) = (bus::monotonic_ns(), 0, 0);
    let end = last + 5_400_000_000;
    while bus::monotonic_ns() < end {
        if mode == "ppoll" {
            let _ = bus::wait_until(&listener, bus::monotonic_ns() + 20_000_000);
        } else {
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(20));
        }
        let now = bus::monotonic_ns();
        wakes += 1;
        if (1_900_000..15_000_000).contains(&(now - last)) {
            gaps += 1;
        }
        last = now;
    }
    child.wait()?;
    println!("{mode}: {wakes} wake-ups for 5000 notifications, {gaps} gaps of 1.9-15 ms");
    Ok(())
}
