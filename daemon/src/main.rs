//! `tactusd`: the Tactus real-time position-force control daemon.
//!
//! Two threads: `tactus-rt`, the allocation-free hard real-time loop (see [`rt`]), and the
//! supervisor on the main thread (see [`supervisor`]), which serves clients and publishes
//! telemetry. Logs go through `tracing` to stderr (the journal, under systemd).

mod config;
mod notify;
mod reload;
mod rt;
mod supervisor;
mod triple;
mod wire;

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64};
use std::sync::Arc;
use tactus_core::alloc_counter::CountingAllocator;
use tactus_core::task::{ControlTask, Order, OrderKind, TaskSettings};
use tactus_core::wire::messages::ServiceNames;

// Counts allocations per thread so the real-time thread's count can be reported live.
#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Exit codes.
mod exit {
    pub const CONFIG: u8 = 1;
    pub const BUS: u8 = 3;
    pub const REALTIME: u8 = 4;
    pub const RT_ENDED: u8 = 5;
    pub const RT_HUNG: u8 = 6;
}

#[derive(Debug, Parser)]
#[command(
    name = "tactusd",
    version,
    about = "Tactus real-time position-force control daemon",
    after_help = "Exit codes: 0 clean shutdown (SIGINT/SIGTERM); 1 config error; 2 malformed command line; 3 iceoryx2 set-up failed; 4 real-time scheduling refused under policy = \"enforce\"; 5 the real-time thread ended unexpectedly (reason logged); 6 the real-time thread made no progress for [daemon] rt_hang_exit_ms (it hung)."
)]
struct Args {
    /// Robot, controller and daemon config (TOML), e.g. configs/iiwa7.toml.
    #[arg(long, required_unless_present = "check_config")]
    config: Option<PathBuf>,
    /// Validate FILE as tactusd would read it, print every error (or that it is valid) and
    /// exit: 0 valid, 1 not.
    #[arg(long, value_name = "FILE", conflicts_with = "config")]
    check_config: Option<PathBuf>,
    /// Instance name, part of every service name.
    #[arg(long, default_value = "default")]
    instance: String,
    /// Where tactus-rt runs, overriding `[daemon] cpus`: `last`, `any`, or CPU numbers
    /// (`1`, `0,2`). `tactus demo --unplaced` and `soak --unplaced` pass `any`.
    #[arg(long, value_name = "PLACEMENT")]
    cpus: Option<tactus_core::config::placement::CpuPlacement>,
    /// Measurement mode: answer every plant state with a zero command through the same
    /// iceoryx2 path, without running the controller (the echo floor of `tactus soak`).
    /// The arm is held still; set-points are accepted but not acted on.
    #[arg(long)]
    echo: bool,
}

fn main() -> ExitCode {
    // Handlers first: a SIGTERM during start-up ends set-up cleanly.
    tactus_bus::install_termination_handlers();
    tactus_bus::install_reload_handler();
    tactus_bus::init_logging();
    let args = Args::parse();
    if let Some(path) = &args.check_config {
        return check_config(path);
    }
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, msg)) => {
            tracing::error!("{msg}");
            ExitCode::from(code)
        }
    }
}

/// `--check-config FILE`: every error of the file, one per line, or that it is valid.
fn check_config(path: &std::path::Path) -> ExitCode {
    match reload::DaemonConfig::check(path) {
        Ok(config) => {
            for w in &config.robot.warnings {
                eprintln!("warning: {w}");
            }
            println!("{}: valid", path.display());
            ExitCode::SUCCESS
        }
        Err(errors) => {
            for e in &errors {
                eprintln!("error: {e}");
            }
            ExitCode::from(exit::CONFIG)
        }
    }
}

fn run(args: &Args) -> Result<(), (u8, String)> {
    let Some(config_path) = args.config.as_deref() else {
        return Err((exit::CONFIG, "--config FILE is required".into()));
    };
    let config = reload::DaemonConfig::load(config_path).map_err(|e| (exit::CONFIG, e))?;
    for w in &config.robot.warnings {
        tracing::warn!("{w}");
    }
    let (robot, settings, mut daemon) = (&config.robot, config.settings, config.daemon.clone());
    // A command-line placement applies to this run only: the file stays what a reload
    // compares with.
    if let Some(cpus) = &args.cpus {
        daemon.cpus = cpus.clone();
    }
    let names = ServiceNames::for_instance(&args.instance).map_err(|e| (exit::CONFIG, e.to_string()))?;

    // Lock every page now and later so the loop never page-faults.
    // SAFETY: mlockall has no memory-safety preconditions.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        let e = format!(
            "mlockall refused: {} (locked memory needs RLIMIT_MEMLOCK unlimited, now {}: LimitMEMLOCK=infinity in the unit, or `prlimit --memlock=unlimited`; root needs no limit)",
            std::io::Error::last_os_error(),
            tactus_bus::realtime::rlimit_text(libc::RLIMIT_MEMLOCK)
        );
        if daemon.policy == config::RtPolicy::Enforce {
            return Err((exit::REALTIME, e));
        }
        tracing::warn!("{e}; running with pageable memory");
    }

    // PM-QoS: held (the file open) for as long as the daemon runs.
    let _cpu_dma_latency = match u32::try_from(daemon.cpu_dma_latency_us) {
        Ok(us) => match tactus_bus::realtime::CpuDmaLatency::hold(us) {
            Ok(held) => {
                tracing::info!(us, "holding the PM-QoS CPU wake-up latency request");
                Some(held)
            }
            Err(e) if daemon.policy == config::RtPolicy::Enforce => return Err((exit::REALTIME, e)),
            Err(e) => {
                tracing::warn!("{e}; running without the PM-QoS request");
                None
            }
        },
        Err(_) => None,
    };

    // Set-up may allocate: the task is built once; the loop only re-seeds it.
    let task_settings = TaskSettings {
        fault_after_bad_ticks: daemon.fault_after_bad_ticks,
        plant_silent_ns: daemon.plant_silent_ms * 1_000_000,
    };
    let task = ControlTask::new(robot, settings, task_settings, tactus_bus::monotonic_ns())
        .map_err(|e| (exit::CONFIG, e.to_string()))?;
    // The network's injected NaN is part of the task from set-up on; the tick only counts.
    #[cfg(feature = "fault-injection")]
    let task = {
        let mut task = task;
        if let Some(plan) = config.faults.filter(|p| p.nan_at_tick > 0) {
            task.inject_non_finite(plan.nan_at_tick, plan.nan_ticks);
        }
        task
    };
    let initial_status = rt::RtStatus { task: *task.status(), rt: rt::RtFigures::default() };
    let (order_tx, order_rx) = triple::channel(Order { generation: 0, kind: OrderKind::Stop });
    let (status_tx, status_rx) = triple::channel(initial_status);
    let (retune_tx, retune_rx) = triple::channel(reload::Retune { generation: 0, settings, limits: robot.limits });
    let manager = notify::ServiceManager::from_env().map_err(|e| (exit::CONFIG, e.to_string()))?;
    if manager.present() {
        let watchdog_ms = manager.watchdog_interval().map(|d| d.as_millis() as u64 * 2);
        tracing::info!(?watchdog_ms, "a service manager listens: readiness, status and watchdog go to it");
    }
    let stop = Arc::new(AtomicBool::new(false));
    let rt_stop = stop.clone();
    let heartbeat = Arc::new(AtomicU64::new(0));
    let live = Arc::new(rt::RtLive::default());
    let rt_exited = Arc::new(AtomicBool::new(false));
    // The per-tick trace: tactus-rt pushes, the supervisor drains (wait-free both ways).
    let (trace_tx, trace_rx) = match daemon.trace_ring {
        0 => (None, None),
        n => {
            let (tx, rx) = rtrb::RingBuffer::new(n);
            (Some(tx), Some(rx))
        }
    };
    let setup = rt::RtSetup {
        names: names.clone(),
        instance: args.instance.clone(),
        daemon: daemon.clone(),
        rehearsal: (daemon.rehearse_us > 0 && !args.echo).then(|| task.clone()),
        task,
        orders: order_rx,
        retunes: retune_rx,
        status: status_tx,
        stop: stop.clone(),
        live: live.clone(),
        heartbeat: heartbeat.clone(),
        exited: rt_exited.clone(),
        echo: args.echo,
        faults: config.faults.unwrap_or_default(),
        trace: trace_tx,
    };
    if let Some(summary) = config.faults.and_then(|f| f.daemon_summary()) {
        tracing::warn!("fault injection (a test build): {summary}");
    }
    if args.echo {
        tracing::warn!("echo mode: every state is answered with a zero command, the controller does not run");
    }
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let rt_thread = std::thread::Builder::new()
        .name("tactus-rt".into())
        .stack_size(8 << 20)
        .spawn(move || rt::run(setup, ready_tx))
        .map_err(|e| (exit::REALTIME, format!("cannot start tactus-rt: {e}")))?;
    // Set-up can wait (up to 10 s) for a plant to release the old command board; a SIGTERM
    // meanwhile ends it at once rather than after that wait.
    let ready = loop {
        match ready_rx.recv_timeout(std::time::Duration::from_millis(20)) {
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) if tactus_bus::termination_requested() => {
                stop.store(true, std::sync::atomic::Ordering::SeqCst);
                let _ = rt_thread.join();
                tracing::info!("termination requested during set-up: stopped");
                return Ok(());
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
            Ok(r) => break Ok(r),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break Err(()),
        }
    };
    match ready {
        Ok(Ok(report)) => {
            for w in &report.warnings {
                tracing::warn!("tactus-rt: {w}; running without it (policy = \"warn\")");
            }
        }
        Ok(Err(e)) => {
            let _ = rt_thread.join();
            let code = match e {
                rt::RtSetupError::Enforced(_) => exit::REALTIME,
                rt::RtSetupError::Bus(_) => exit::BUS,
            };
            return Err((code, format!("tactus-rt set-up failed: {e}")));
        }
        Err(_) => return Err((exit::BUS, "tactus-rt ended during set-up".into())),
    }
    // The idle poller, on tactus-rt's CPU as placed (it lives as long as the daemon).
    let _idle_poller = if daemon.idle_poll {
        match tactus_bus::realtime::thread_cpus(live.tid.load(std::sync::atomic::Ordering::Acquire)).as_slice() {
            [cpu] => match tactus_bus::realtime::IdlePoller::start(*cpu) {
                Ok(p) => {
                    tracing::info!(cpu, "idle poller keeps tactus-rt's CPU from idling");
                    Some(p)
                }
                Err(e) => {
                    tracing::warn!("idle_poll: {e}; running without it");
                    None
                }
            },
            cpus => {
                tracing::warn!(
                    ?cpus,
                    "idle_poll needs tactus-rt on one CPU (cpus = \"last\" or one number): running without it"
                );
                None
            }
        }
    } else {
        None
    };
    let socket = match &daemon.group {
        Some(group) => match tactus_bus::access::ControlSocket::bind(&args.instance, group) {
            Ok(s) => Some(s),
            Err(e) => {
                stop.store(true, std::sync::atomic::Ordering::SeqCst);
                let _ = rt_thread.join();
                return Err((exit::BUS, e));
            }
        },
        None => None,
    };
    tracing::info!(
        instance = %args.instance, robot = %robot.model.name, variant = settings.variant.name(),
        "tactusd running"
    );
    let supervisor = supervisor::Supervisor {
        instance: args.instance.clone(),
        names,
        task: robot.task,
        telemetry_hz: daemon.telemetry_hz,
        orders: order_tx,
        status: status_rx,
        dof: robot.model.dof(),
        stop,
        heartbeat,
        live,
        manager,
        rt_exited,
        config_path: config_path.to_owned(),
        config: config.clone(),
        retunes: retune_tx,
        socket,
        trace: trace_rx,
    };
    let result = supervisor.run();
    // However the supervisor ended (a signal, or a set-up failure of its own services),
    // tactus-rt must stop too: joining it without telling it would wait for ever. A hung
    // one is not joined: the process ends around it.
    rt_stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let hung = matches!(result, Err(supervisor::SupervisorError::RealTimeHung { .. }));
    let told = std::time::Instant::now();
    // It sees `stop` within its 20 ms wait; one that does not in 2 s is stuck.
    while !hung && !rt_thread.is_finished() && told.elapsed() < std::time::Duration::from_secs(2) {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    if rt_thread.is_finished() {
        let _ = rt_thread.join();
    } else if !hung {
        tracing::error!("tactus-rt did not stop within 2 s of being told: exiting around it");
    }
    tracing::info!("tactusd stopped");
    match result {
        Ok(()) => Ok(()),
        Err(e @ supervisor::SupervisorError::RealTimeEnded) => Err((exit::RT_ENDED, e.to_string())),
        Err(e @ supervisor::SupervisorError::RealTimeHung { .. }) => Err((exit::RT_HUNG, e.to_string())),
        // A SIGTERM that interrupted the supervisor's set-up is a requested stop.
        Err(e) if tactus_bus::termination_requested() => {
            tracing::info!("set-up interrupted by the termination request: {e}");
            Ok(())
        }
        Err(e) => Err((exit::BUS, e.to_string())),
    }
}
