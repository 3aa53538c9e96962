//! What a real-time thread asks of the kernel: its CPUs, SCHED_FIFO, the CPU wake-up
//! latency it tolerates (PM-QoS), timer slack, and a probe of the host's own lateness.
//! All of it at set-up: nothing here is called on a tick.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use tactus_core::config::placement::{CpuPlacement, CPU_SETSIZE};
use tactus_core::latency::LatencyStats;

/// The CPUs the calling thread may run on (its affinity mask), ascending; empty when the
/// kernel does not say.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data the kernel writes; sched_getaffinity(0) reads the
    // calling thread's mask.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..CPU_SETSIZE).filter(|&c| libc::CPU_ISSET(c, &set)).collect()
    }
}

/// The CPUs thread `tid` (of any process) may run on, ascending; empty when unknown.
pub fn thread_cpus(tid: u64) -> Vec<usize> {
    let Ok(tid) = libc::pid_t::try_from(tid) else { return Vec::new() };
    // SAFETY: as in `allowed_cpus`, for the thread `tid`.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..CPU_SETSIZE).filter(|&c| libc::CPU_ISSET(c, &set)).collect()
    }
}

/// A thread at SCHED_IDLE that spins on one CPU, so that CPU never idles (never halts;
/// on a VM, the host never takes the virtual CPU away between two ticks): the kernel's
/// `idle=poll`, for one CPU. It runs only when nothing else wants the CPU, and costs all
/// of the CPU's idle time. Stopped when dropped.
#[derive(Debug)]
pub struct IdlePoller {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl IdlePoller {
    /// Starts the poller on `cpu`.
    pub fn start(cpu: usize) -> Result<Self, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let (tx, rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("tactus-idle".into())
            .spawn(move || {
                let param = libc::sched_param { sched_priority: 0 };
                // SAFETY: plain data; pid 0 is the calling thread.
                let idle = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } == 0;
                let placed = place_current_thread(&CpuPlacement::Cpus(vec![cpu]));
                let ready = match (idle, placed) {
                    (true, Ok(_)) => Ok(()),
                    (false, _) => Err(format!("SCHED_IDLE refused: {}", std::io::Error::last_os_error())),
                    (_, Err(e)) => Err(e),
                };
                let ok = ready.is_ok();
                let _ = tx.send(ready);
                while ok && !flag.load(Ordering::Relaxed) {
                    std::hint::spin_loop();
                }
            })
            .map_err(|e| format!("cannot start the idle poller: {e}"))?;
        let poller = IdlePoller { stop, thread: Some(thread) };
        match rx.recv() {
            Ok(Ok(())) => Ok(poller),
            Ok(Err(e)) => Err(e),
            Err(_) => Err("the idle poller ended during set-up".into()),
        }
    }
}

impl Drop for IdlePoller {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Moves the calling thread (and the threads it starts later) off the last CPU, where
/// `tactus-sim` and `tactus-rt` run by default (`cpus = "last"`): a recorder's, a view's
/// or a bridge's JSON encoding at 1 kHz must not queue behind, or ahead of, the loop.
/// Nothing to do on one CPU.
pub fn keep_off_the_realtime_cpu() -> Result<(), String> {
    let cpus = allowed_cpus();
    if cpus.len() > 1 {
        place_current_thread(&CpuPlacement::Cpus(cpus[..cpus.len() - 1].to_vec()))?;
    }
    Ok(())
}

/// Puts the calling thread on the CPUs `placement` names among those it may run on and
/// returns them (`Ok(None)`: `any`, left where it is). An error names the placement and
/// the reason; the thread's mask is then unchanged.
pub fn place_current_thread(placement: &CpuPlacement) -> Result<Option<Vec<usize>>, String> {
    let allowed = allowed_cpus();
    let Some(cpus) = placement.resolve(&allowed) else { return Ok(None) };
    if cpus.is_empty() {
        return Err(format!("cpus = {placement}: none of them is among the CPUs this process may use {allowed:?}"));
    }
    // SAFETY: cpu_set_t is plain data; every index is below CPU_SETSIZE (checked when the
    // placement was built, or taken from the kernel's own mask); sched_setaffinity(0)
    // targets the calling thread.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in &cpus {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc != 0 {
        return Err(format!("cpus = {placement} ({cpus:?}) refused: {}", std::io::Error::last_os_error()));
    }
    Ok(Some(cpus))
}

/// SCHED_FIFO at `priority` (1..=99) for the calling thread, through the thread-priority
/// crate: the one way every Tactus process sets it (tactus-rt, the simulator's loop, the
/// benchmarks).
pub fn set_fifo(priority: i32) -> Result<(), String> {
    use thread_priority::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy, ThreadPriority,
        ThreadPriorityValue, ThreadSchedulePolicy,
    };
    let value = u8::try_from(priority)
        .ok()
        .filter(|p| (1..=99).contains(p))
        .and_then(|p| ThreadPriorityValue::try_from(p).ok())
        .ok_or_else(|| format!("SCHED_FIFO priority {priority}: must be 1 to 99"))?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| format!("SCHED_FIFO priority {priority} refused: {e:?}"))
}

/// A process's loop made real-time as a robot controller's is, each refusal a warning
/// naming `what` (the loop runs anyway, with a clock that may jitter): SCHED_FIFO at
/// `priority` (refused: the least timer slack instead), the CPUs of `placement`, and all
/// memory locked. For the loops that keep a robot's clock or answer it (tactus-sim's plant,
/// its FRI robot, tactus-fri); tactusd's has its own, with `policy = "enforce"`.
pub fn make_loop_real_time(what: &str, priority: i32, placement: &CpuPlacement) {
    if let Err(e) = set_fifo(priority) {
        tracing::warn!("{e}: the {what} may jitter");
        let _ = set_timer_slack_ns(1);
    }
    match place_current_thread(placement) {
        Ok(Some(cpus)) => tracing::info!(?cpus, %placement, "{what} placed"),
        Ok(None) => tracing::info!("{what} unplaced (cpus = \"any\")"),
        Err(e) => tracing::warn!("{e}: the {what} runs where the scheduler puts it"),
    }
    // SAFETY: mlockall only changes this process's paging.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        tracing::warn!("mlockall refused: {}", std::io::Error::last_os_error());
    }
}

/// Timer slack of the calling thread, ns (the kernel may add this much to a sleep of a
/// SCHED_OTHER thread to batch wake-ups; SCHED_FIFO threads have none). 1 is the least.
pub fn set_timer_slack_ns(ns: u64) -> Result<(), String> {
    // SAFETY: prctl(PR_SET_TIMERSLACK) takes one integer and changes only this thread.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) } != 0 {
        return Err(format!("timer slack {ns} ns refused: {}", std::io::Error::last_os_error()));
    }
    Ok(())
}

/// A PM-QoS request on `/dev/cpu_dma_latency`: while held, the kernel keeps every CPU out
/// of idle states slower to leave than the value (as cyclictest does). Released when
/// dropped (closing the file withdraws the request).
#[derive(Debug)]
pub struct CpuDmaLatency {
    _file: std::fs::File,
    /// The value held, µs.
    pub us: u32,
}

impl CpuDmaLatency {
    /// Where the request is made.
    pub const PATH: &'static str = "/dev/cpu_dma_latency";

    /// Holds the request at `us` µs until dropped.
    pub fn hold(us: u32) -> Result<Self, String> {
        use std::io::Write;
        let fail = |e: std::io::Error| format!("{} = {us} µs: {e}", Self::PATH);
        let mut file = std::fs::OpenOptions::new().write(true).open(Self::PATH).map_err(fail)?;
        // The interface takes a binary 32-bit value.
        file.write_all(&(us as i32).to_ne_bytes()).map_err(fail)?;
        Ok(CpuDmaLatency { _file: file, us })
    }
}

/// The host's own wake-up lateness, measured by a thread that does nothing but sleep to
/// absolute deadlines: what the host does to any program at that priority and place.
#[derive(Debug)]
pub struct LatenessProbe {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<ProbeReport>>,
}

/// What a [`LatenessProbe`] measured.
#[derive(Debug, Clone, Default)]
pub struct ProbeReport {
    /// Wake-ups made.
    pub wakeups: u64,
    /// Wake-ups later than one period.
    pub late: u64,
    /// Lateness p50, p99, p99.9, max, ns.
    pub late_ns: [u64; 4],
    /// Set-up problems tolerated (SCHED_FIFO or placement refused).
    pub warnings: Vec<String>,
}

impl ProbeReport {
    /// Share of wake-ups later than one period (0 with none made).
    pub fn late_share(&self) -> f64 {
        if self.wakeups == 0 {
            0.0
        } else {
            self.late as f64 / self.wakeups as f64
        }
    }
}

impl LatenessProbe {
    /// Starts the probe: every `period_ns`, offset by half a period from the clock's whole
    /// periods (so it does not wake together with a loop on the same period), at SCHED_FIFO
    /// `priority` on `placement`.
    pub fn start(period_ns: u64, priority: i32, placement: CpuPlacement) -> Result<Self, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("lateness-probe".into())
            .spawn(move || {
                let mut report = ProbeReport::default();
                if let Err(e) = set_fifo(priority) {
                    report.warnings.push(e);
                }
                if let Err(e) = place_current_thread(&placement) {
                    report.warnings.push(e);
                }
                let mut stats = LatencyStats::new();
                let period = period_ns.max(1);
                let now = crate::monotonic_ns();
                let mut deadline = (now / period + 1) * period + period / 2;
                while !flag.load(Ordering::Relaxed) {
                    crate::sleep_until_ns(deadline);
                    let late = crate::monotonic_ns().saturating_sub(deadline);
                    stats.record(late);
                    report.wakeups += 1;
                    if late > period {
                        report.late += 1;
                    }
                    deadline += period;
                    // Periods slept through are not wake-ups: skip them, as the plant does.
                    let now = crate::monotonic_ns();
                    if now > deadline {
                        deadline += (now - deadline) / period * period + period;
                    }
                }
                report.late_ns = [stats.quantile(0.5), stats.quantile(0.99), stats.quantile(0.999), stats.max];
                report
            })
            .map_err(|e| format!("cannot start the lateness probe: {e}"))?;
        Ok(LatenessProbe { stop, thread: Some(thread) })
    }

    /// Stops the probe and returns what it measured.
    pub fn finish(mut self) -> ProbeReport {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().and_then(|t| t.join().ok()).unwrap_or_default()
    }
}

impl Drop for LatenessProbe {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The soft limit `resource` (an `RLIMIT_*`) holds for this process, as an operator reads
/// it: a number or `unlimited`. For the messages that say which limit a refusal needs.
pub fn rlimit_text(resource: libc::__rlimit_resource_t) -> String {
    let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes the struct it is given.
    if unsafe { libc::getrlimit(resource, &mut limit) } != 0 {
        return "unknown".into();
    }
    if limit.rlim_cur == libc::RLIM_INFINITY {
        "unlimited".into()
    } else {
        limit.rlim_cur.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_placed_last_runs_on_the_highest_allowed_cpu_and_an_absent_cpu_is_refused() {
        let allowed = allowed_cpus();
        assert!(!allowed.is_empty());
        let placed = std::thread::spawn(|| {
            let placed = place_current_thread(&CpuPlacement::Last);
            (placed, allowed_cpus())
        })
        .join()
        .expect("thread");
        let last = *allowed.iter().max().expect("one cpu");
        assert_eq!(placed.0, Ok(Some(vec![last])));
        assert_eq!(placed.1, vec![last], "the thread's own mask is now that CPU");
        let absent = CpuPlacement::Cpus(vec![CPU_SETSIZE - 1]);
        let e = std::thread::spawn(move || place_current_thread(&absent)).join().expect("thread");
        assert!(e.as_ref().is_err_and(|e| e.contains("1023") && e.contains("none of them")), "{e:?}");
        assert_eq!(place_current_thread(&CpuPlacement::Any), Ok(None));
    }

    #[test]
    fn the_idle_poller_runs_at_sched_idle_on_its_cpu_and_stops_when_dropped() {
        let cpu = *allowed_cpus().iter().max().expect("a CPU");
        let poller = IdlePoller::start(cpu).expect("idle poller");
        let tid = {
            // The poller's thread is the one named tactus-idle in this process.
            let tasks = std::fs::read_dir("/proc/self/task").expect("tasks");
            tasks
                .flatten()
                .find(|e| std::fs::read_to_string(e.path().join("comm")).is_ok_and(|c| c.trim() == "tactus-idle"))
                .and_then(|e| e.file_name().to_str().and_then(|t| t.parse::<u64>().ok()))
                .expect("a tactus-idle thread")
        };
        assert_eq!(thread_cpus(tid), vec![cpu]);
        // SAFETY: a thread id of this process, alive while `poller` is.
        assert_eq!(unsafe { libc::sched_getscheduler(tid as libc::pid_t) }, libc::SCHED_IDLE);
        drop(poller);
        // Joined; the kernel lets go of the task entry a moment after the join returns.
        let task = format!("/proc/self/task/{tid}");
        let start = std::time::Instant::now();
        while std::path::Path::new(&task).exists() && start.elapsed() < std::time::Duration::from_secs(2) {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(!std::path::Path::new(&task).exists(), "the thread ended");
    }

    #[test]
    fn the_probe_counts_its_wake_ups_and_calls_late_what_comes_after_a_period() {
        let probe = LatenessProbe::start(1_000_000, 1, CpuPlacement::Any).expect("probe");
        std::thread::sleep(std::time::Duration::from_millis(100));
        let r = probe.finish();
        // ~100 wake-ups in 100 ms at 1 kHz (whatever scheduling the test host gives).
        assert!((20..=110).contains(&r.wakeups), "{r:?}");
        assert!(r.late <= r.wakeups && r.late_ns[0] <= r.late_ns[3], "{r:?}");
        // A 1 µs period no wake-up can meet: a system call and a timer take longer, so
        // (nearly) every wake-up is late.
        let probe = LatenessProbe::start(1_000, 1, CpuPlacement::Any).expect("probe");
        std::thread::sleep(std::time::Duration::from_millis(50));
        let r = probe.finish();
        assert!(r.wakeups > 10 && r.late_share() > 0.5, "{r:?}");
    }
}
