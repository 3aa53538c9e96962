//! The real-time thread `tactus-rt`: plumbing around [`ControlTask`].
//!
//! Set-up (may allocate and fail): scheduling, affinity, stack pre-fault, its own iceoryx2
//! node and ports. Then the loop, which allocates nothing, takes no lock of ours and
//! blocks only in its one wait: wake on the plant's state event, read the newest state
//! from the blackboard, hand it with the newest order to [`ControlTask::process`] (the
//! whole tick: checks, mode/fault machine, order, controller, guard), write the command to
//! the blackboard, notify, and hand the status back. `rt_allocations` counts this thread's
//! heap allocations since the loop began (the daemon installs a counting allocator), so
//! the claim is checked live.

use crate::config::{DaemonSection, RtPolicy};
use crate::triple;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tactus_bus::{self as bus, ENTRY};
use tactus_core::alloc_counter::thread_allocations;
use tactus_core::latency::LatencyStats;
use tactus_core::task::{ControlTask, Order, TaskStatus};
use tactus_core::wire::messages::{JointCommand, PlantState, ServiceNames, TickRecord};

/// The real-time thread's own figures, beside the task's.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RtFigures {
    /// Wake latency (state published → read here): median, 99th percentile, max, ns.
    pub wake_ns: [u64; 3],
    /// Compute time (state read → command on the board, before its notification): last,
    /// median, 99th, max, ns.
    pub compute_ns: [u64; 4],
    /// Ticks that took more than half a period (the host stopped the thread mid-tick).
    pub compute_stalls: u64,
    /// Heap allocations since the loop began (steady state).
    pub allocations: u64,
    /// Heap allocations while reconnecting to a restarted plant.
    pub reconnect_allocations: u64,
    /// Waits made.
    pub waits: u64,
    /// Times the plant's board was released after a silence and looked for afresh.
    pub plant_reconnects: u64,
    /// Per-tick records the trace ring had no room for.
    pub trace_dropped: u64,
    /// Rehearsals run (`[daemon] rehearse_us`).
    pub rehearsals: u64,
}

/// The real-time thread's live counters the supervisor reads itself, so the tick does not
/// pay for them: its thread id and wait count, and where the kernel's count of its
/// voluntary switches stood when each connection's loop began and ended. The tick stores
/// one relaxed atomic per wait; the supervisor reads the kernel's count from
/// `/proc/self/task/<tid>/status` (8 µs, on its own thread) instead of the tick calling
/// `getrusage` (0.17 µs, measured by `cargo run --release -p tactus-bus --example
/// tick_costs`) after every command, where on a shared CPU it delays the plant.
#[derive(Debug, Default)]
pub struct RtLive {
    /// Kernel thread id of tactus-rt (0 until set-up ran).
    pub tid: AtomicU64,
    /// Waits begun (stored before each wait blocks).
    pub waits: AtomicU64,
    /// Odd while a connection's loop begins or ends (the fields below change).
    pub generation: AtomicU64,
    /// True while a connection's loop runs.
    pub in_loop: AtomicBool,
    /// Kernel count less this at any moment in a loop = the switches in loops so far.
    pub switch_offset: AtomicU64,
    /// Switches in loops up to the end of the last one.
    pub loop_switches: AtomicU64,
    /// When an injected hang began (`[faults] hang_at_tick`), `CLOCK_MONOTONIC` ns; 0: none.
    pub injected_hang_ns: AtomicU64,
}

impl RtLive {
    /// The voluntary switches tactus-rt made inside its loops and the waits it began,
    /// read in that order (so every switch in a wait is matched by the wait's count);
    /// `None` while a loop begins or ends, or when the kernel's count cannot be read.
    pub fn read(&self) -> Option<(u64, u64)> {
        let generation = self.generation.load(Ordering::Acquire);
        if generation % 2 == 1 {
            return None;
        }
        let tid = self.tid.load(Ordering::Acquire);
        let switches = if self.in_loop.load(Ordering::Acquire) {
            thread_voluntary_switches(tid)?.saturating_sub(self.switch_offset.load(Ordering::Acquire))
        } else {
            self.loop_switches.load(Ordering::Acquire)
        };
        let waits = self.waits.load(Ordering::Acquire);
        (self.generation.load(Ordering::Acquire) == generation).then_some((switches, waits))
    }

    /// A loop begins: from here the kernel's count less the offset is the loop total.
    fn begin(&self) {
        self.generation.fetch_add(1, Ordering::AcqRel);
        let now = voluntary_switches();
        self.switch_offset.store(now.saturating_sub(self.loop_switches.load(Ordering::Acquire)), Ordering::Release);
        self.in_loop.store(true, Ordering::Release);
        self.generation.fetch_add(1, Ordering::AcqRel);
    }

    /// A loop ends: its total is frozen until the next begins.
    fn end(&self) {
        self.generation.fetch_add(1, Ordering::AcqRel);
        let total = voluntary_switches().saturating_sub(self.switch_offset.load(Ordering::Acquire));
        self.loop_switches.store(total, Ordering::Release);
        self.in_loop.store(false, Ordering::Release);
        self.generation.fetch_add(1, Ordering::AcqRel);
    }
}

/// The kernel's count of thread `tid`'s voluntary switches (this process's), from
/// `/proc/self/task/<tid>/status`. Allocates: never on the real-time thread.
pub fn thread_voluntary_switches(tid: u64) -> Option<u64> {
    if tid == 0 {
        return None;
    }
    let text = std::fs::read_to_string(format!("/proc/self/task/{tid}/status")).ok()?;
    text.lines().find_map(|l| l.strip_prefix("voluntary_ctxt_switches:")).and_then(|v| v.trim().parse().ok())
}

/// What `tactus-rt` hands the supervisor after every tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtStatus {
    /// The task's counters and last tick.
    pub task: TaskStatus,
    /// The thread's own figures.
    pub rt: RtFigures,
}

/// Everything the real-time thread needs, built by the daemon's set-up.
pub struct RtSetup {
    /// Instance's service names.
    pub names: ServiceNames,
    /// Instance name (for the node name).
    pub instance: String,
    /// Daemon settings.
    pub daemon: DaemonSection,
    /// The control task, built at set-up.
    pub task: ControlTask,
    /// `[daemon] rehearse_us`: a twin of the task that runs each state again shortly
    /// before the next is due, so the real tick starts warm. Its output goes nowhere.
    pub rehearsal: Option<ControlTask>,
    /// Orders from the supervisor, validated there with the task's own resolve.
    pub orders: triple::Reader<Order>,
    /// Live-tunable settings from a reload, validated by the supervisor.
    pub retunes: triple::Reader<crate::reload::Retune>,
    /// Status to the supervisor.
    pub status: triple::Writer<RtStatus>,
    /// Set by the supervisor to end the loop.
    pub stop: Arc<AtomicBool>,
    /// Counters the supervisor reads itself.
    pub live: Arc<RtLive>,
    /// Advanced on every pass of the loop and of set-up retries (the supervisor feeds the
    /// service manager's watchdog only while it moves). A relaxed atomic add: no lock.
    pub heartbeat: Arc<AtomicU64>,
    /// Set when [`run`] returns or unwinds, for whatever reason.
    pub exited: Arc<AtomicBool>,
    /// `tactusd --echo`: answer every state with a zero command through the same ports
    /// and book-keeping, without the task (the latency floor `tactus soak` measures).
    pub echo: bool,
    /// `[faults]`: what to inject (all zero: nothing; only fault-injection builds read it).
    #[cfg_attr(not(feature = "fault-injection"), allow(dead_code))]
    pub faults: tactus_core::config::faults::FaultPlan,
    /// The trace ring's producer end (`[daemon] trace_ring`; `None`: no trace): one
    /// [`TickRecord`] per command, pushed wait-free, dropped and counted when full.
    pub trace: Option<rtrb::Producer<TickRecord>>,
}

/// Sets its flag when dropped: at the end of [`run`], also on a panic.
struct ExitFlag(Arc<AtomicBool>);

impl Drop for ExitFlag {
    fn drop(&mut self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

impl std::fmt::Debug for RtSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RtSetup").field("instance", &self.instance).finish_non_exhaustive()
    }
}

/// Why the real-time thread could not start.
#[derive(Debug, thiserror::Error)]
pub enum RtSetupError {
    /// Scheduling, affinity or memory locking refused under `policy = "enforce"`.
    #[error("policy = \"enforce\": {}", .0.join("; "))]
    Enforced(Vec<String>),
    /// Its node or the command board could not be set up.
    #[error(transparent)]
    Bus(#[from] bus::BusError),
}

/// How set-up of the real-time side went; sent to the supervisor once.
#[derive(Debug, Clone)]
pub struct RtReport {
    /// Problems met and tolerated under `policy = "warn"`.
    pub warnings: Vec<String>,
}

fn apply_scheduling(daemon: &DaemonSection) -> Result<Vec<String>, RtSetupError> {
    let mut problems = Vec::new();
    if let Err(e) = bus::realtime::set_fifo(daemon.priority) {
        problems.push(format!(
            "{e} (a user that is not root needs RLIMIT_RTPRIO of at least {}, now {}: LimitRTPRIO={} in the unit, or `prlimit --rtprio={}`)",
            daemon.priority,
            bus::realtime::rlimit_text(libc::RLIMIT_RTPRIO),
            daemon.priority,
            daemon.priority
        ));
        // Running as SCHED_OTHER, the thread's sleeps would get the default 50 µs of slack.
        let _ = bus::realtime::set_timer_slack_ns(1);
    }
    match bus::realtime::place_current_thread(&daemon.cpus) {
        Ok(Some(cpus)) => tracing::info!(?cpus, placement = %daemon.cpus, "tactus-rt placed"),
        Ok(None) => tracing::info!("tactus-rt unplaced (cpus = \"any\")"),
        Err(e) => problems.push(e),
    }
    prefault_stack(daemon.stack_prefault_kib);
    Ok(problems)
}

/// Touches `kib` KiB of stack so the loop never page-faults on it (with mlockall, the
/// pages then stay resident).
#[inline(never)]
fn prefault_stack(kib: usize) {
    const CHUNK: usize = 16 * 1024;
    fn touch(remaining: usize) {
        let mut buf = [0u8; CHUNK];
        // SAFETY: writing within a local array.
        unsafe { std::ptr::write_volatile(buf.as_mut_ptr(), 1) };
        if remaining > CHUNK {
            touch(remaining - CHUNK);
        }
        // Used after the call, so the frame stays live and the recursion cannot become a
        // loop that reuses one frame.
        std::hint::black_box(&mut buf);
    }
    if kib > 0 {
        touch(kib * 1024);
    }
}

/// Runs set-up, reports through `ready`, then serves plants until `stop`.
pub fn run(mut s: RtSetup, ready: std::sync::mpsc::Sender<Result<RtReport, RtSetupError>>) {
    let _exit_flag = ExitFlag(s.exited.clone());
    let stop = s.stop.clone();
    let heartbeat = s.heartbeat.clone();
    let stopping = move || {
        heartbeat.fetch_add(1, Ordering::Relaxed);
        stop.load(Ordering::Relaxed)
    };
    let (node, command_board) = match set_up(&s, &stopping) {
        Ok((node, board, warnings)) => {
            let _ = ready.send(Ok(RtReport { warnings }));
            (node, board)
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let mut lp = Loop::new(s.daemon.spin_us, s.daemon.rehearse_us);
    while !stopping() {
        // Set-up (may allocate): the plant's board, which appears when tactus-sim starts.
        let ports = match PlantPorts::open(&node, &s.names, &stopping) {
            Ok(Some(p)) => p,
            Ok(None) => return, // stopped while waiting for a plant
            Err(e) => {
                tracing::error!("tactus-rt: {e}");
                return;
            }
        };
        serve(&mut s, &mut lp, &ports, &command_board, &stopping);
        if s.stop.load(Ordering::Relaxed) {
            return;
        }
        lp.end_connection();
        s.live.end();
        // The plant went silent. Release its board: if it died, its board (whose entry a
        // dead writer keeps marked taken) must go away before a restarted plant can create
        // a fresh one. Then clear what the dead left behind and wait for a plant again.
        drop(ports);
        bus::remove_dead_nodes();
        lp.publish(&mut s);
    }
}

/// What set-up leaves the loop: its node, the command board it writes, and the problems
/// tolerated under `policy = "warn"`.
type SetUp = (iceoryx2::node::Node<bus::Ipc>, bus::WrittenBoard<JointCommand>, Vec<String>);

/// Scheduling, affinity, stack, the node and the command board (may allocate, may fail).
fn set_up(s: &RtSetup, stopping: &dyn Fn() -> bool) -> Result<SetUp, RtSetupError> {
    // SAFETY: gettid has no preconditions.
    let tid = unsafe { libc::gettid() };
    s.live.tid.store(u64::try_from(tid).unwrap_or(0), Ordering::Release);
    let warnings = apply_scheduling(&s.daemon)?;
    if s.daemon.policy == RtPolicy::Enforce && !warnings.is_empty() {
        return Err(RtSetupError::Enforced(warnings));
    }
    let node = bus::node(&format!("tactusd-rt-{}", s.instance)).map_err(bus::BusError::from)?;
    // A tactus-sim that outlived a previous daemon releases the old board once it has held
    // the arm for a while; wait that long for it.
    let board =
        bus::take_board(&node, &s.names.command_board, JointCommand::empty(), Duration::from_secs(10), stopping)
            .map_err(bus::BusError::from)?;
    Ok((node, board, warnings))
}

/// The ports of one plant connection, dropped together when the plant falls silent.
struct PlantPorts {
    // Dropped in this order: ports before their services.
    notifier: iceoryx2::port::notifier::Notifier<bus::Ipc>,
    listener: iceoryx2::port::listener::Listener<bus::Ipc>,
    state_entry: iceoryx2::port::reader::EntryHandle<bus::Ipc, u64, PlantState>,
    _reader: iceoryx2::port::reader::Reader<bus::Ipc, u64>,
    _events: (bus::Event, bus::Event),
    _state_board: bus::Board,
}

impl PlantPorts {
    /// Waits for the plant's board, then makes the reader and the event ports; `None`
    /// when stopped meanwhile. May allocate.
    fn open(
        node: &iceoryx2::node::Node<bus::Ipc>,
        names: &ServiceNames,
        stopping: &dyn Fn() -> bool,
    ) -> Result<Option<Self>, bus::BusError> {
        let Ok(state_board) =
            bus::open_board_retrying(node, &names.state_board, Duration::from_secs(365 * 86400), stopping)
        else {
            return Ok(None);
        };
        let reader = state_board.reader_builder().create().map_err(bus::port_error("state reader"))?;
        let state_entry = reader.entry::<PlantState>(&ENTRY).map_err(|e| bus::BoardError::Port {
            name: names.state_board.clone(),
            detail: format!("has no PlantState entry ({e:?}): not a tactus-sim of this schema"),
        })?;
        // Event ports now that the plant's ports exist: creating them connects to the
        // plant's, and one notification here sets up the rest, so the loop's first notify
        // allocates nothing (iceoryx2 allocates when a notifier meets a new listener).
        let state_event = bus::event(node, &names.state_event)?;
        let listener = state_event.listener_builder().create().map_err(bus::port_error("state listener"))?;
        let command_event = bus::event(node, &names.command_event)?;
        let notifier = command_event.notifier_builder().create().map_err(bus::port_error("command notifier"))?;
        let _ = notifier.notify();
        Ok(Some(PlantPorts {
            notifier,
            listener,
            state_entry,
            _reader: reader,
            _events: (state_event, command_event),
            _state_board: state_board,
        }))
    }
}

/// The loop for one plant connection, until `stop` or the plant falls silent. Allocates
/// nothing, takes no lock of ours, blocks only in its wait.
fn serve(
    s: &mut RtSetup,
    lp: &mut Loop,
    ports: &PlantPorts,
    command_board: &bus::WrittenBoard<JointCommand>,
    stopping: &dyn Fn() -> bool,
) {
    let first: PlantState = *ports.state_entry.get();
    s.task.start(&first, bus::monotonic_ns());
    if let Some(twin) = &mut s.rehearsal {
        twin.start(&first, bus::monotonic_ns());
    }
    lp.begin_connection();
    s.live.begin();
    let mut may_rehearse = true;
    while !stopping() {
        // The one blocking call: the plant's state event, or 20 ms to check `stop`.
        if lp.wait(&ports.listener, &s.live, may_rehearse) == Woke::Rehearse {
            rehearse(s, lp, ports);
            may_rehearse = false;
            continue;
        }
        may_rehearse = true;
        let state: PlantState = *ports.state_entry.get();
        lp.saw(&state);
        if !tick(s, lp, ports, command_board, &state) {
            return;
        }
    }
}

/// One tick for `state`: the newest reload and order, the task, the command out, the
/// figures; false when the plant has been silent too long. Real-time safe.
fn tick(
    s: &mut RtSetup,
    lp: &mut Loop,
    ports: &PlantPorts,
    command_board: &bus::WrittenBoard<JointCommand>,
    state: &PlantState,
) -> bool {
    let now = bus::monotonic_ns();
    let before_tick = thread_allocations();
    if let Some(r) = s.retunes.take_fresh() {
        // A reload, between two ticks: references and warm start carry on.
        s.task.retune(r.settings, r.limits, r.generation);
        if let Some(twin) = &mut s.rehearsal {
            twin.retune(r.settings, r.limits, r.generation);
        }
    }
    if let Some(order) = s.orders.take_fresh() {
        lp.order = Some(order);
    }
    if s.echo {
        return echo(s, lp, ports, command_board, state, now);
    }
    let restarts = s.task.status().plant_restarts;
    let outcome = s.task.process(state, lp.order.as_ref(), now);
    let Some(cmd) = outcome.command else {
        if outcome.changed {
            lp.publish(s);
        }
        return !s.task.plant_lost(now);
    };
    let written = match inject::before_send(s) {
        inject::Send::Now => send(command_board, ports, cmd),
        inject::Send::Dropped => bus::monotonic_ns(),
    };
    if s.task.status().plant_restarts != restarts {
        // The first notification to a restarted plant connects to its new listener
        // (iceoryx2 allocates for it): a set-up cost, counted apart from the steady state.
        lp.reconnected(thread_allocations() - before_tick);
    }
    let sent = bus::monotonic_ns();
    s.task.sent(sent);
    // The command is out: the statistics' occasional quantile scan delays nothing.
    let (wake_ns, compute_ns) = (now.saturating_sub(state.stamp_ns), written.saturating_sub(now));
    lp.record(wake_ns, compute_ns, s.task.status().period_ns);
    if let Some(trace) = &mut s.trace {
        // A copy into preallocated slots; a full ring (the supervisor fell behind) loses
        // the record, counted, and never the tick.
        if trace.push(s.task.status().trace_record(wake_ns, compute_ns)).is_err() {
            lp.figures.trace_dropped += 1;
        }
    }
    lp.publish(s);
    true
}

/// `[daemon] rehearse_us`: the twin runs the newest state (the one the real task answered
/// last) with the newest order; what it computes is dropped. The real tick that follows
/// finds the controller's code, the model and the state board where this left them.
fn rehearse(s: &mut RtSetup, lp: &mut Loop, ports: &PlantPorts) {
    let Some(twin) = &mut s.rehearsal else { return };
    let state: PlantState = *ports.state_entry.get();
    let _ = twin.process(&state, lp.order.as_ref(), bus::monotonic_ns());
    lp.figures.rehearsals += 1;
}

/// Faults on purpose (`[faults]`): compiled only into fault-injection builds; the others
/// send every command at once and inject nothing.
mod inject {
    use super::RtSetup;

    /// What becomes of this tick's command.
    pub(super) enum Send {
        /// Out now (after any injected delay).
        Now,
        /// Not sent (`drop_every`).
        #[cfg_attr(not(feature = "fault-injection"), allow(dead_code))]
        Dropped,
    }

    /// After the task, before the command goes out (the `n`th, counted by the task): a
    /// hang, a slow tick, a delayed or dropped command. The hang blocks (it is the fault);
    /// the rest spin.
    #[cfg(feature = "fault-injection")]
    pub(super) fn before_send(s: &RtSetup) -> Send {
        use tactus_core::config::faults::FaultPlan;
        let (plan, n) = (s.faults, s.task.status().commands);
        if plan.hang_at_tick == n {
            s.live.injected_hang_ns.store(tactus_bus::monotonic_ns(), std::sync::atomic::Ordering::Release);
            std::thread::sleep(std::time::Duration::from_millis(plan.hang_ms));
        }
        let mut spin_us = plan.slow_tick_us;
        if FaultPlan::nth(plan.delay_every, n) {
            spin_us += plan.delay_us;
        }
        if spin_us > 0 {
            let until = tactus_bus::monotonic_ns() + spin_us * 1000;
            while tactus_bus::monotonic_ns() < until {
                std::hint::spin_loop();
            }
        }
        if FaultPlan::nth(plan.drop_every, n) {
            Send::Dropped
        } else {
            Send::Now
        }
    }

    #[cfg(not(feature = "fault-injection"))]
    #[inline(always)]
    pub(super) fn before_send(_: &RtSetup) -> Send {
        Send::Now
    }
}

/// Writes `cmd` to the board and notifies the plant; returns when it was on the board.
/// Compute ends there: on a CPU shared with the (higher priority) plant, the notification
/// hands it the CPU, and its handling is not ours.
fn send(command_board: &bus::WrittenBoard<JointCommand>, ports: &PlantPorts, cmd: JointCommand) -> u64 {
    command_board.entry.update_with_copy(cmd);
    let written = bus::monotonic_ns();
    let _ = ports.notifier.notify();
    written
}

/// `--echo`'s tick: a zero command answering `state`, written, notified and recorded as a
/// real tick is, without the task; false when the plant has been silent too long.
fn echo(
    s: &mut RtSetup,
    lp: &mut Loop,
    ports: &PlantPorts,
    command_board: &bus::WrittenBoard<JointCommand>,
    state: &PlantState,
    now: u64,
) -> bool {
    if state.seq == lp.echoed_seq {
        // Woken by the 20 ms timeout: nothing new to answer.
        return now.saturating_sub(lp.echoed_ns) <= s.daemon.plant_silent_ms * 1_000_000;
    }
    lp.echoed_seq = state.seq;
    lp.echoed_ns = now;
    lp.echo_commands += 1;
    let cmd = JointCommand {
        seq: lp.echo_commands,
        answers_seq: state.seq,
        mode: tactus_core::wire::messages::Mode::Idle.code(),
        epoch: lp.echo_epoch,
        ..JointCommand::empty()
    };
    let written = send(command_board, ports, cmd);
    lp.record(now.saturating_sub(state.stamp_ns), written.saturating_sub(now), lp.state_period_ns);
    lp.publish(s);
    true
}

/// How [`Loop::wait`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Woke {
    /// The state event came, or the wait's timeout (the caller looks at the state).
    Event,
    /// Time to rehearse; no state came.
    Rehearse,
}

/// Longest single wait for the plant's state event, ns: how soon the loop sees `stop`
/// and a silent plant.
const WAIT_NS: u64 = 20_000_000;

/// Voluntary context switches of the calling thread so far (`getrusage(RUSAGE_THREAD)`:
/// one non-blocking system call, no allocation). Each time the thread blocks it gives up
/// the CPU once, so the count bounds how often it blocked.
fn voluntary_switches() -> u64 {
    // SAFETY: `usage` is plain data written by the kernel; RUSAGE_THREAD names this thread.
    unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        if libc::getrusage(libc::RUSAGE_THREAD, &mut usage) == 0 {
            usage.ru_nvcsw as u64
        } else {
            0
        }
    }
}

/// The thread's book-keeping around the task: the newest order, latency statistics and
/// the allocation and switch counts of the current and earlier connections. Fixed-size.
struct Loop {
    /// The newest order from the supervisor; the task takes it once (by generation).
    order: Option<Order>,
    wake: LatencyStats,
    compute: LatencyStats,
    figures: RtFigures,
    /// Allocations at the start of this connection, less those of earlier ones.
    base_allocations: u64,
    earlier_allocations: u64,
    /// Between [`begin_connection`](Self::begin_connection) and
    /// [`end_connection`](Self::end_connection).
    connected: bool,
    /// `[daemon] spin_us` in ns, fixed at set-up.
    spin_ns: u64,
    /// `[daemon] rehearse_us` in ns, fixed at set-up.
    rehearse_ns: u64,
    /// The newest state's number and stamp, and the plant's period learnt from them.
    last_seq: u64,
    last_stamp_ns: u64,
    state_period_ns: u64,
    /// `--echo`: the last state answered, when, the commands sent, this run's epoch.
    echoed_seq: u64,
    echoed_ns: u64,
    echo_commands: u64,
    echo_epoch: u64,
}

impl Loop {
    fn new(spin_us: u32, rehearse_us: u32) -> Self {
        Loop {
            spin_ns: u64::from(spin_us) * 1000,
            rehearse_ns: u64::from(rehearse_us) * 1000,
            order: None,
            wake: LatencyStats::new(),
            compute: LatencyStats::new(),
            figures: RtFigures::default(),
            base_allocations: 0,
            earlier_allocations: 0,
            connected: false,
            last_seq: 0,
            last_stamp_ns: 0,
            state_period_ns: 0,
            echoed_seq: 0,
            echoed_ns: bus::monotonic_ns(),
            echo_commands: 0,
            echo_epoch: bus::monotonic_ns(),
        }
    }

    /// The one wait: for the plant's state event, or 20 ms to check `stop`. With `spin_us`
    /// and a known period it blocks until `spin_us` before the next state is due, then
    /// polls until `spin_us` after (never longer), then blocks again.
    /// With `rehearse_us` (and `may_rehearse`: none yet this period) it first blocks until
    /// that long before the state is due and says [`Woke::Rehearse`] if nothing came.
    /// Every blocking call is counted in `waits` (here and in `live`) before it blocks.
    fn wait(
        &mut self,
        listener: &iceoryx2::port::listener::Listener<bus::Ipc>,
        live: &RtLive,
        may_rehearse: bool,
    ) -> Woke {
        // Every blocking call: until `at`, but never longer than WAIT_NS from now (a slow
        // plant's period may be seconds, and the caller must see `stop` as often as with
        // no rehearsal or spin); true when it slept to `at` itself with nothing coming.
        let block = |figures: &mut RtFigures, at: u64| {
            figures.waits += 1;
            live.waits.store(figures.waits, Ordering::Release);
            let deadline = at.min(bus::monotonic_ns() + WAIT_NS);
            bus::wait_until(listener, deadline) == bus::Wake::Deadline && deadline == at
        };
        let due = self.last_stamp_ns + self.state_period_ns;
        let rehearse = self.rehearse_ns;
        if may_rehearse && rehearse > 0 && self.state_period_ns > 2 * rehearse && bus::monotonic_ns() + rehearse < due {
            return if block(&mut self.figures, due - rehearse) { Woke::Rehearse } else { Woke::Event };
        }
        let spin = self.spin_ns;
        if spin > 0 && self.state_period_ns > 2 * spin {
            if bus::monotonic_ns() + spin < due && !block(&mut self.figures, due - spin) {
                return Woke::Event;
            }
            if bus::spin_until(listener, due + spin) == bus::Wake::Notified {
                return Woke::Event;
            }
        }
        let _ = block(&mut self.figures, u64::MAX);
        Woke::Event
    }

    /// Learns the plant's period from consecutive states (for the spin).
    fn saw(&mut self, state: &PlantState) {
        if state.seq == self.last_seq + 1 && self.last_stamp_ns > 0 {
            self.state_period_ns = state.stamp_ns.saturating_sub(self.last_stamp_ns);
        }
        (self.last_seq, self.last_stamp_ns) = (state.seq, state.stamp_ns);
    }

    fn begin_connection(&mut self) {
        self.echoed_ns = bus::monotonic_ns();
        self.base_allocations = thread_allocations();
        self.connected = true;
    }

    /// The connection's allocations are final: what the thread allocates from here to the
    /// next connection (dropping the ports, clearing dead nodes, opening the next plant's)
    /// is set-up, not the loop's. (Counted as the loop's, a plant that stayed alive but
    /// silent, as tactus-fri without its robot, made the reconnections every
    /// `plant_silent_ms` pile up 62,636 "allocations" in status.)
    fn end_connection(&mut self) {
        self.earlier_allocations += thread_allocations() - self.base_allocations;
        self.base_allocations = thread_allocations();
        self.connected = false;
        self.figures.plant_reconnects += 1;
    }

    fn reconnected(&mut self, allocations: u64) {
        self.figures.reconnect_allocations += allocations;
        self.base_allocations += allocations;
    }

    /// Records this tick's wake latency and compute time, ns.
    fn record(&mut self, wake_ns: u64, compute_ns: u64, period_ns: u64) {
        self.wake.record(wake_ns);
        self.compute.record(compute_ns);
        if tactus_core::latency::host_stalled(compute_ns, period_ns) {
            // A tick of ~30 µs that took half a period: the host stopped this thread mid-tick.
            self.figures.compute_stalls += 1;
        }
        self.figures.wake_ns = [self.wake.p50, self.wake.p99, self.wake.max];
        self.figures.compute_ns = [compute_ns, self.compute.p50, self.compute.p99, self.compute.max];
    }

    fn publish(&mut self, s: &mut RtSetup) {
        let f = &mut self.figures;
        let current = if self.connected { thread_allocations() - self.base_allocations } else { 0 };
        f.allocations = self.earlier_allocations + current;
        let mut task = *s.task.status();
        if s.echo {
            // The task does not run: the states answered are the echo's.
            task.state_seq = self.echoed_seq;
        }
        s.status.write(RtStatus { task, rt: *f });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn listener(
        tag: &str,
    ) -> (iceoryx2::node::Node<bus::Ipc>, bus::Event, iceoryx2::port::listener::Listener<bus::Ipc>) {
        bus::private_listener("tactusd-test-rt", tag).expect("a private event")
    }

    /// A loop that has seen two states `period_ns` apart, the second just now.
    fn after_two_states(spin_us: u32, rehearse_us: u32, period_ns: u64) -> Loop {
        let mut lp = Loop::new(spin_us, rehearse_us);
        let now = bus::monotonic_ns();
        let mut s = PlantState::empty();
        (s.seq, s.stamp_ns) = (1, now - period_ns);
        lp.saw(&s);
        (s.seq, s.stamp_ns) = (2, now);
        lp.saw(&s);
        lp
    }

    #[test]
    fn the_rehearsal_comes_its_time_before_the_state_is_due_and_once_a_period() {
        let (_node, _event, listener) = listener("rehearse");
        let live = RtLive::default();
        let period = 10_000_000;
        let mut lp = after_two_states(0, 1000, period);
        let due = lp.last_stamp_ns + period;
        assert_eq!(lp.wait(&listener, &live, true), Woke::Rehearse);
        let woke = bus::monotonic_ns();
        assert!(woke >= due - 1_000_000, "rehearsed {} µs early", (due - 1_000_000 - woke) / 1000);
        // Not again in this period: the next wait is for the state (here its 20 ms timeout).
        assert_eq!(lp.wait(&listener, &live, false), Woke::Event);
        assert!(bus::monotonic_ns() >= due, "waited for the state, not for a second rehearsal");
        assert_eq!(lp.figures.waits, 2);
        // At 1 kHz a 1000 µs rehearsal has no room: the wait is for the state alone.
        let mut fast = after_two_states(0, 1000, 1_000_000);
        assert_eq!(fast.wait(&listener, &live, true), Woke::Event);
    }

    #[test]
    fn a_slow_plants_period_never_holds_the_wait_past_its_20_ms_bound() {
        // At 1 Hz the rehearsal (or the spin) is almost a second away; `stop` must still be
        // seen every 20 ms.
        let (_node, _event, listener) = listener("slow");
        let live = RtLive::default();
        for (spin, rehearse) in [(0, 1000), (1000, 0)] {
            let mut lp = after_two_states(spin, rehearse, 1_000_000_000);
            let before = bus::monotonic_ns();
            assert_eq!(lp.wait(&listener, &live, true), Woke::Event, "spin {spin} rehearse {rehearse}");
            let waited_ms = (bus::monotonic_ns() - before) / 1_000_000;
            assert!(waited_ms < 200, "spin {spin} rehearse {rehearse}: blocked {waited_ms} ms");
        }
    }
}
