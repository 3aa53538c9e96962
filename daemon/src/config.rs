//! The daemon's part of a robot config: the `[daemon]` section, validated once.

use serde::Deserialize;
use tactus_core::config::placement::CpuPlacement;

use tactus_core::config::file::{fields_of, ConfigFile, Fields};
use tactus_core::config::{invalid, ConfigError};

/// The sections of a robot config tactusd reads, with their fields; `[sim]` is tactus-sim's,
/// `[fri]` tactus-fri's.
pub const DAEMON_FILE: [(&str, Option<Fields>); 7] = [
    tactus_core::config::ROBOT_TABLES[0],
    tactus_core::config::ROBOT_TABLES[1],
    tactus_core::config::ROBOT_TABLES[2],
    ("daemon", Some(fields_of::<DaemonSection>)),
    ("sim", None),
    ("fri", None),
    (tactus_core::config::faults::SECTION, Some(fields_of::<tactus_core::config::faults::FaultPlan>)),
];

/// True in builds with the `fault-injection` feature (test builds): only they read
/// `[faults]`.
pub const FAULT_INJECTION: bool = cfg!(feature = "fault-injection");

/// What to do when the OS refuses real-time scheduling or memory locking.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RtPolicy {
    /// Log a warning and run with normal scheduling.
    Warn,
    /// Exit with an error.
    Enforce,
}

/// `[daemon]` section as written; every field has a default.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonSection {
    /// SCHED_FIFO priority of `tactus-rt`, 1..=99.
    pub priority: i32,
    /// `warn` or `enforce` when SCHED_FIFO, affinity or mlockall are refused.
    pub policy: RtPolicy,
    /// Where `tactus-rt` runs: `"last"` (the highest CPU the process may use, where the
    /// plant's `[sim] cpus = "last"` meets it), `"any"` (or `[]`), or CPU numbers.
    pub cpus: CpuPlacement,
    /// PM-QoS request held on `/dev/cpu_dma_latency` while the daemon runs, µs: the CPUs
    /// stay out of idle states slower to leave (`-1`: no request). Only effective where
    /// the kernel has a cpuidle driver with such states.
    pub cpu_dma_latency_us: i32,
    /// Poll for the plant's state from this long before it is due until this long after,
    /// µs, instead of sleeping through (0: sleep; costs up to twice this of CPU a period).
    /// Needs `[sim] priority` above `priority` where both share a CPU.
    pub spin_us: u32,
    /// Rehearse the tick this long before the plant's next state is due, µs: wake, run a
    /// twin of the control task (built at set-up, never sent) on the last state, and wait
    /// again, so the real tick finds its code and the model in the caches the host emptied
    /// while the CPU idled (0: off; costs one tick of CPU a period). Must be under half the
    /// plant's period to take effect.
    pub rehearse_us: u32,
    /// Keep tactus-rt's CPU from idling between ticks with a SCHED_IDLE spinning thread on
    /// it (the kernel's `idle=poll` for that CPU): wake-ups as at 1 kHz, for all of that
    /// CPU's idle time. Needs tactus-rt placed on one CPU.
    pub idle_poll: bool,
    /// Telemetry rate, Hz.
    pub telemetry_hz: f64,
    /// Stack the real-time thread touches at start, KiB.
    pub stack_prefault_kib: usize,
    /// Consecutive bad plant states or non-finite ticks before a fault.
    pub fault_after_bad_ticks: u32,
    /// No plant state for this long while controlling is a fault, ms.
    pub plant_silent_ms: u64,
    /// tactusd exits (code 6) when `tactus-rt` has made no progress for this long, ms
    /// (a hung real-time thread: the plant holds the arm, the service manager restarts
    /// the daemon); 0: never, leave it to the service manager's watchdog. The loop passes
    /// at least every 20 ms while it runs.
    pub rt_hang_exit_ms: u64,
    /// The group whose members may command the arm without being root: tactusd serves
    /// them a control socket (`/run/tactus/<instance>/control.sock`, the directory 0750 and
    /// the socket 0660, `root:<group>`, others nothing). Absent: root only.
    pub group: Option<String>,
    /// Per-tick records `tactus-rt` can hold for the supervisor to publish on the trace
    /// service (4096: 4 s at 1 kHz; the supervisor drains every few ms). A full ring drops
    /// the newest record and counts it (`trace_dropped`), never waits; 0: no trace.
    pub trace_ring: usize,
}

impl Default for DaemonSection {
    fn default() -> Self {
        DaemonSection {
            priority: tactus_core::config::placement::DEFAULT_DAEMON_PRIORITY,
            policy: RtPolicy::Warn,
            cpus: CpuPlacement::Last,
            cpu_dma_latency_us: -1,
            spin_us: 0,
            rehearse_us: 0,
            idle_poll: false,
            telemetry_hz: 50.0,
            stack_prefault_kib: 256,
            fault_after_bad_ticks: 5,
            plant_silent_ms: 500,
            rt_hang_exit_ms: 2000,
            group: None,
            trace_ring: 4096,
        }
    }
}

impl DaemonSection {
    /// Reads and validates the `[daemon]` section of `path` (defaults when absent).
    #[cfg(test)]
    pub fn load(path: &std::path::Path) -> Result<Self, ConfigError> {
        Self::from_file(&ConfigFile::read(path)?)
    }

    /// Validates the `[daemon]` section of a file already read (defaults when absent).
    pub fn from_file(file: &ConfigFile) -> Result<Self, ConfigError> {
        let path = file.path.as_path();
        let d: DaemonSection = file.section("daemon")?.unwrap_or_default();
        if !(1..=99).contains(&d.priority) {
            return Err(invalid(path, "daemon.priority", d.priority, "SCHED_FIFO priorities are 1 to 99"));
        }
        tactus_core::config::placement::check_priority_order(file)?;
        if d.spin_us > 100_000 {
            return Err(invalid(
                path,
                "daemon.spin_us",
                d.spin_us,
                "at most 100000 µs (and under half the plant's period)",
            ));
        }
        if d.rehearse_us > 100_000 {
            return Err(invalid(
                path,
                "daemon.rehearse_us",
                d.rehearse_us,
                "at most 100000 µs (and under half the plant's period)",
            ));
        }
        if !(d.telemetry_hz.is_finite() && d.telemetry_hz > 0.0 && d.telemetry_hz <= 1000.0) {
            return Err(invalid(path, "daemon.telemetry_hz", d.telemetry_hz, "must lie in (0, 1000] Hz"));
        }
        if d.stack_prefault_kib > 8192 {
            return Err(invalid(path, "daemon.stack_prefault_kib", d.stack_prefault_kib, "at most 8192 KiB"));
        }
        if d.fault_after_bad_ticks == 0 {
            return Err(invalid(path, "daemon.fault_after_bad_ticks", 0, "must be at least 1"));
        }
        if d.plant_silent_ms == 0 {
            return Err(invalid(path, "daemon.plant_silent_ms", 0, "must be at least 1"));
        }
        if let Some(group) = &d.group {
            if let Err(e) = tactus_bus::access::group_id(group) {
                return Err(invalid(path, "daemon.group", format!("{group:?}"), e));
            }
        }
        if d.rt_hang_exit_ms != 0 && !(100..=3_600_000).contains(&d.rt_hang_exit_ms) {
            return Err(invalid(
                path,
                "daemon.rt_hang_exit_ms",
                d.rt_hang_exit_ms,
                "0 (never) or 100 to 3600000 ms (the loop passes every 20 ms at most)",
            ));
        }
        if d.trace_ring != 0 && !(16..=1 << 20).contains(&d.trace_ring) {
            return Err(invalid(
                path,
                "daemon.trace_ring",
                d.trace_ring,
                "0 (no trace) or 16 to 1048576 records (a record is ~600 bytes)",
            ));
        }
        // CPUs the kernel lacks are refused when the thread starts (see `policy`); numbers a
        // cpu_set_t cannot hold are refused when the value is read.
        if !(-1..=10_000_000).contains(&d.cpu_dma_latency_us) {
            return Err(invalid(
                path,
                "daemon.cpu_dma_latency_us",
                d.cpu_dma_latency_us,
                "µs from 0 to 10000000, or -1 for no request",
            ));
        }
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(body: &str) -> Result<DaemonSection, ConfigError> {
        let path = std::env::temp_dir().join(format!("tactusd-config-{}-{}.toml", std::process::id(), body.len()));
        std::fs::write(&path, body).expect("write");
        DaemonSection::load(&path)
    }

    #[test]
    fn absent_section_gives_defaults_and_shipped_configs_validate() {
        let d = load("[robot]\nx = 1\n").expect("defaults");
        assert_eq!(d.priority, 80);
        assert_eq!(d.cpus, CpuPlacement::Last);
        assert_eq!((d.cpu_dma_latency_us, d.spin_us), (-1, 0));
        for name in ["iiwa7.toml", "planar4.toml"] {
            let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs").join(name);
            DaemonSection::load(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }

    #[test]
    fn bad_values_are_rejected_by_field() {
        for (body, field) in [
            ("[daemon]\npriority = 0\n", "daemon.priority"),
            ("[daemon]\ntelemetry_hz = nan\n", "daemon.telemetry_hz"),
            ("[daemon]\nfault_after_bad_ticks = 0\n", "daemon.fault_after_bad_ticks"),
            ("[daemon]\ncpu_dma_latency_us = -2\n", "daemon.cpu_dma_latency_us"),
            ("[daemon]\nspin_us = 200000\n", "daemon.spin_us"),
            ("[daemon]\nrehearse_us = 200000\n", "daemon.rehearse_us"),
            ("[daemon]\nrt_hang_exit_ms = 50\n", "daemon.rt_hang_exit_ms"),
            ("[daemon]\ntrace_ring = 8\n", "daemon.trace_ring"),
            ("[daemon]\ngroup = \"no-such-group-of-tactus\"\n", "daemon.group"),
            // Sharing a file (and by default a CPU), the plant must preempt the daemon.
            ("[sim]\npriority = 80\n[daemon]\npriority = 80\n", "sim.priority"),
            ("[sim]\nx = 1\n[daemon]\npriority = 95\n", "sim.priority"),
        ] {
            match load(body) {
                Err(ConfigError::Invalid { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{body}: {other:?}"),
            }
        }
        assert!(matches!(load("[daemon]\npriorty = 3\n"), Err(ConfigError::Syntax { .. })));
        let file = |body: &str| {
            let path = std::env::temp_dir().join(format!("tactusd-names-{}-{}.toml", std::process::id(), body.len()));
            std::fs::write(&path, body).expect("write");
            ConfigFile::read(&path).expect("TOML")
        };
        let errors = file("[daemon]\npriorty = 3\n[deamon]\n").unknown_names(&DAEMON_FILE);
        let text: Vec<String> = errors.iter().map(ToString::to_string).collect();
        assert_eq!(text.len(), 2, "{text:?}");
        assert!(
            text.iter()
                .any(|e| e.contains("unknown key `priorty` in [daemon]") && e.contains("did you mean `priority`?")),
            "{text:?}"
        );
        assert!(
            text.iter().any(|e| e.contains("unknown section `deamon`") && e.contains("did you mean `daemon`?")),
            "{text:?}"
        );
        assert!(matches!(load("[daemon]\npolicy = \"maybe\"\n"), Err(ConfigError::Syntax { .. })));
        // A CPU a cpu_set_t cannot hold is refused with the value.
        match load("[daemon]\ncpus = [5000]\n") {
            Err(ConfigError::Syntax { message, .. }) => assert!(message.contains("5000"), "{message}"),
            other => panic!("{other:?}"),
        }
    }
}
