//! The monotonic clock and the waits bounded by it.

use crate::services::Ipc;
use iceoryx2::prelude::FileDescriptorBased;

/// How a [`wait_until`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// A notification arrived (and every pending one was consumed).
    Notified,
    /// `CLOCK_MONOTONIC` reached the deadline with no notification.
    Deadline,
    /// A signal interrupted the wait: the caller checks why (e.g. termination) and waits
    /// again if it wants to.
    Interrupted,
}

/// Waits for `listener`'s event until `CLOCK_MONOTONIC` reaches `deadline_ns` (absolute),
/// and never longer. Allocation-free; the one blocking call is `ppoll(2)` on the listener's
/// socket, whose timeout is a high-resolution timer.
///
/// Why not iceoryx2's `Listener::timed_wait`: 0.10 turns its timeout into a socket receive
/// timeout truncated to whole microseconds, and a receive timeout of 0 means "wait forever",
/// so a wait with under 1 µs left blocks until the next notification, which never comes
/// once the notifier's process is gone. Its timeouts are also rounded up to the kernel's
/// tick (4-8 ms measured for a 1 µs wait). Here the remaining time is recomputed from the
/// absolute deadline on every pass, a deadline already reached returns at once (after a
/// non-blocking check), and an error of the poll itself sleeps to the deadline instead of
/// spinning or blocking.
pub fn wait_until(listener: &iceoryx2::port::listener::Listener<Ipc>, deadline_ns: u64) -> Wake {
    // SAFETY: the descriptor stays open for as long as `listener` lives, which outlasts
    // this call; it is only polled, never closed here.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    loop {
        let now = monotonic_ns();
        if now >= deadline_ns {
            // Nothing blocks here: a notification that came in the meantime still counts.
            return match listener.try_wait(|_| {}) {
                Ok(k) if k > 0 => Wake::Notified,
                _ => Wake::Deadline,
            };
        }
        let remaining = deadline_ns - now;
        let timeout = libc::timespec {
            tv_sec: (remaining / 1_000_000_000) as libc::time_t,
            tv_nsec: (remaining % 1_000_000_000) as libc::c_long,
        };
        let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd, a valid relative timeout, no signal mask change.
        let rc = unsafe { libc::ppoll(&mut pfd, 1, &timeout, std::ptr::null()) };
        if rc > 0 && pfd.revents & libc::POLLIN != 0 {
            let _ = listener.try_wait(|_| {});
            return Wake::Notified;
        }
        if rc < 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
            return Wake::Interrupted;
        }
        if rc != 0 {
            // The socket is in error (or poll failed): never spin, never block past the
            // deadline.
            sleep_until_ns(deadline_ns);
            return Wake::Deadline;
        }
        // rc == 0: the timer expired; the next pass checks the clock itself.
    }
}

/// Polls `listener` without blocking until a notification or `CLOCK_MONOTONIC` reaches
/// `deadline_ns`: a bounded spin that trades CPU for a wake-up without a context switch.
/// On a CPU it shares with the notifier, the notifier must have the higher SCHED_FIFO
/// priority, or the spin keeps it from running until the deadline.
pub fn spin_until(listener: &iceoryx2::port::listener::Listener<Ipc>, deadline_ns: u64) -> Wake {
    loop {
        if let Ok(k) = listener.try_wait(|_| {}) {
            if k > 0 {
                return Wake::Notified;
            }
        }
        if monotonic_ns() >= deadline_ns {
            return Wake::Deadline;
        }
        std::hint::spin_loop();
    }
}

/// `CLOCK_MONOTONIC` in ns, the clock every message's stamp uses.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `CLOCK_MONOTONIC` reaches `deadline_ns` (absolute, so no drift).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc =
            unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if rc != libc::EINTR {
            break;
        }
    }
}
