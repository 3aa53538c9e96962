//! The real-time thread `tactus-rt`.
//!
//! Set-up (may allocate and fail): scheduling, affinity, stack pre-fault, its own iceoryx2
//! node and ports. Then the loop, which allocates nothing, takes no lock of ours and
//! blocks only in the listener's wait: wake on the plant's state event, take the newest
//! state from the blackboard, apply the newest order from the supervisor, run the
//! controller, write the command to the blackboard, notify, hand the status back.
//! The telemetry field `rt_allocations` counts this thread's heap allocations since the
//! loop began (the daemon installs a counting allocator), so the claim is checked live.

use crate::config::{DaemonSection, RtPolicy};
use crate::triple;
use nalgebra::Vector3;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tactus_core::alloc_counter::thread_allocations;
use tactus_core::bus::{self, ENTRY};
use tactus_core::config::TaskSpace;
use tactus_core::controller::{ActiveController, TickInput};
use tactus_core::guard::guard_command;
use tactus_core::latency::LatencyStats;
use tactus_core::messages::{
    status_code, Fault, JointCommand, Mode, PlantState, ServiceNames, Telemetry, PLANT_HOLDING, SCHEMA_VERSION,
};
use tactus_core::network::SolveStatus;
use tactus_core::setpoint::{ForceProfile, Path, Setpoint};
use tactus_core::{JointVector, KinematicsWorkspace, MAX_JOINTS};

/// An order from the supervisor, validated there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OrderKind {
    /// Nothing yet.
    None,
    /// Follow this set-point, re-based on the current TCP (and force, for a ramp).
    Move(Setpoint),
    /// Keep the path, change the force profile (a ramp starts at the current force).
    Force(ForceProfile),
    /// Hold the TCP where it is with the current force.
    Hold,
    /// Stop controlling.
    Stop,
}

/// An order with its generation number (strictly increasing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Order {
    /// Generation.
    pub generation: u64,
    /// What to do.
    pub kind: OrderKind,
}

/// Everything the real-time thread needs, built by the daemon's set-up.
pub struct RtSetup {
    /// Instance's service names.
    pub names: ServiceNames,
    /// Instance name (for the node name).
    pub instance: String,
    /// Daemon settings.
    pub daemon: DaemonSection,
    /// The controller, activated once at set-up and re-seeded in the loop.
    pub controller: ActiveController,
    /// Task rows of the robot.
    pub task: TaskSpace,
    /// Orders from the supervisor.
    pub orders: triple::Reader<Order>,
    /// Live-tunable settings from a reload, validated by the supervisor.
    pub retunes: triple::Reader<crate::reload::Retune>,
    /// Status to the supervisor.
    pub status: triple::Writer<Telemetry>,
    /// Set by the supervisor to end the loop.
    pub stop: Arc<AtomicBool>,
    /// Advanced on every pass of the loop and of set-up retries (the supervisor feeds the
    /// service manager's watchdog only while it moves). A relaxed atomic add: no lock.
    pub heartbeat: Arc<AtomicU64>,
    /// Set when [`run`] returns or unwinds, for whatever reason.
    pub exited: Arc<AtomicBool>,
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

/// How set-up of the real-time side went; sent to the supervisor once.
#[derive(Debug, Clone)]
pub struct RtReport {
    /// Problems met and tolerated under `policy = "warn"`.
    pub warnings: Vec<String>,
}

fn apply_scheduling(daemon: &DaemonSection) -> Result<Vec<String>, String> {
    use thread_priority::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy, ThreadPriority,
        ThreadPriorityValue, ThreadSchedulePolicy,
    };
    let mut problems = Vec::new();
    let prio =
        ThreadPriorityValue::try_from(daemon.priority.clamp(1, 99) as u8).map_err(|e| format!("priority: {e:?}"))?;
    if let Err(e) = set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(prio),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    ) {
        problems.push(format!("SCHED_FIFO priority {} refused: {e:?}", daemon.priority));
    }
    if !daemon.cpus.is_empty() {
        // SAFETY: cpu_set_t is plain data; CPU_SET indexes within its fixed size (checked
        // at config validation: cpu < 1024); sched_setaffinity(0) targets this thread.
        let rc = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &c in &daemon.cpus {
                libc::CPU_SET(c, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if rc != 0 {
            problems.push(format!("CPU affinity {:?} refused: {}", daemon.cpus, std::io::Error::last_os_error()));
        }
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

/// Runs set-up, reports through `ready`, then the loop until `stop`.
pub fn run(mut s: RtSetup, ready: std::sync::mpsc::Sender<Result<RtReport, String>>) {
    let _exit_flag = ExitFlag(s.exited.clone());
    let warnings = match apply_scheduling(&s.daemon) {
        Ok(w) => w,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    if s.daemon.policy == RtPolicy::Enforce && !warnings.is_empty() {
        let _ = ready.send(Err(format!("policy = \"enforce\": {}", warnings.join("; "))));
        return;
    }
    let stop = s.stop.clone();
    let heartbeat = s.heartbeat.clone();
    let stopping = move || {
        heartbeat.fetch_add(1, Ordering::Relaxed);
        stop.load(Ordering::Relaxed)
    };
    let ports = (|| -> Result<_, String> {
        let node = bus::node(&format!("tactusd-rt-{}", s.instance)).map_err(|e| e.to_string())?;
        // A tactus-sim that outlived a previous daemon releases the old board once it has
        // held the arm for a while; wait that long for it.
        let board =
            bus::take_board(&node, &s.names.command_board, JointCommand::empty(), Duration::from_secs(10), &stopping)
                .map_err(|e| e.to_string())?;
        Ok((node, board))
    })();
    let (node, command_board) = match ports {
        Ok(p) => p,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let _ = ready.send(Ok(RtReport { warnings }));

    let mut lp = Loop::new(&s);
    // Heap allocations and voluntary switches of earlier connections' loops.
    let (mut earlier_allocations, mut earlier_switches) = (0, 0);
    while !stopping() {
        // Set-up (may allocate): the plant's board, which appears when tactus-sim starts.
        let Ok(state_board) =
            bus::open_board_retrying(&node, &s.names.state_board, Duration::from_secs(365 * 86400), &stopping)
        else {
            return;
        };
        let ports = (|| -> Result<_, String> {
            let reader = state_board.reader_builder().create().map_err(|e| format!("state reader: {e:?}"))?;
            let entry = reader.entry::<PlantState>(&ENTRY).map_err(|e| {
                format!(
                    "the plant's board `{}` has no PlantState entry ({e:?}): not a tactus-sim of this schema",
                    s.names.state_board
                )
            })?;
            Ok((reader, entry))
        })();
        let (reader, state_entry) = match ports {
            Ok(p) => p,
            Err(e) => {
                tracing::error!("tactus-rt: {e}");
                return;
            }
        };
        // Event ports now that the plant's ports exist: creating them connects to the
        // plant's, and one notification here sets up the rest, so the loop's first notify
        // allocates nothing (iceoryx2 allocates when a notifier meets a new listener).
        let events = (|| -> Result<_, String> {
            let state_event = bus::event(&node, &s.names.state_event).map_err(|e| e.to_string())?;
            let listener = state_event.listener_builder().create().map_err(|e| format!("state listener: {e:?}"))?;
            let command_event = bus::event(&node, &s.names.command_event).map_err(|e| e.to_string())?;
            let notifier = command_event.notifier_builder().create().map_err(|e| format!("command notifier: {e:?}"))?;
            Ok((state_event, listener, command_event, notifier))
        })();
        let (_state_event, listener, _command_event, notifier) = match events {
            Ok(e) => e,
            Err(e) => {
                tracing::error!("tactus-rt: {e}");
                return;
            }
        };
        let _ = notifier.notify();
        lp.connected(bus::monotonic_ns());

        let mut base_allocations = thread_allocations();
        let base_switches = voluntary_switches();
        while !stopping() {
            // The one blocking call: the plant's state event (or a timeout to check `stop`).
            lp.telemetry.rt_waits += 1;
            let _ = bus::wait_until(&listener, bus::monotonic_ns() + WAIT_NS);
            let state: PlantState = *state_entry.get();
            let now = bus::monotonic_ns();
            let before_tick = thread_allocations();
            let Some(cmd) = lp.step(&mut s, &state, now) else {
                if lp.plant_lost(&s, now) {
                    break;
                }
                continue;
            };
            command_board.entry.update_with_copy(cmd);
            let _ = notifier.notify();
            if std::mem::take(&mut lp.plant_restarted) {
                // The first notification to a restarted plant connects to its new listener
                // (iceoryx2 allocates for it): a set-up cost, counted apart from the steady state.
                let reconnect = thread_allocations() - before_tick;
                lp.telemetry.rt_reconnect_allocations += reconnect;
                base_allocations += reconnect;
            }
            lp.telemetry.compute_last_ns = bus::monotonic_ns().saturating_sub(now);
            // The command is out: the statistics' occasional quantile scan delays nothing.
            lp.record_latencies(now.saturating_sub(state.stamp_ns));
            if lp.period_ns > 0 && lp.telemetry.compute_last_ns > lp.period_ns / 2 {
                // A tick of ~30 µs that took half a period: the host stopped this thread mid-tick.
                lp.telemetry.rt_wake_stalls += 1;
            }
            lp.telemetry.rt_allocations = earlier_allocations + thread_allocations() - base_allocations;
            lp.telemetry.rt_voluntary_switches = earlier_switches + voluntary_switches().saturating_sub(base_switches);
            s.status.write(lp.telemetry);
        }
        if s.stop.load(Ordering::Relaxed) {
            return;
        }
        earlier_allocations = lp.telemetry.rt_allocations;
        earlier_switches = lp.telemetry.rt_voluntary_switches;
        // The plant went silent. Release its board: if it died, its board (whose entry a
        // dead writer keeps marked taken) must go away before a restarted plant can create
        // a fresh one. Then clear what the dead left behind and wait for a plant again.
        drop((_state_event, listener, _command_event, notifier, state_entry, reader, state_board));
        bus::remove_dead_nodes();
        lp.telemetry.plant_reconnects += 1;
        s.status.write(lp.telemetry);
    }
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

/// State of the loop, fixed-size.
struct Loop {
    mode: Mode,
    fault: Fault,
    /// [`PlantState::epoch`] of the plant run being served (0: none yet).
    plant_epoch: u64,
    /// Set by the tick that met a new plant epoch; the loop accounts its reconnection.
    plant_restarted: bool,
    /// This daemon run's [`JointCommand::epoch`].
    epoch: u64,
    last_seq: u64,
    last_state_ns: u64,
    /// When the current connection to the plant's board was made, ns.
    connected_ns: u64,
    last_stamp_ns: u64,
    /// Plant period as measured between consecutive states, ns.
    period_ns: u64,
    command_seq: u64,
    bad_states: u32,
    bad_ticks: u32,
    generation: u64,
    /// Kinematics for the ticks the controller does not run (idle, fault, re-basing an order).
    ws: KinematicsWorkspace,
    /// State published → read by this thread, ns.
    wake: LatencyStats,
    /// State read → command notified, ns.
    compute: LatencyStats,
    telemetry: Telemetry,
}

impl Loop {
    fn new(s: &RtSetup) -> Self {
        let mut telemetry = Telemetry::empty();
        telemetry.dof = s.controller.model().dof() as u32;
        Loop {
            mode: Mode::Idle,
            fault: Fault::None,
            plant_epoch: 0,
            plant_restarted: false,
            epoch: bus::monotonic_ns(),
            last_seq: 0,
            last_state_ns: 0,
            connected_ns: 0,
            last_stamp_ns: 0,
            period_ns: 0,
            command_seq: 0,
            bad_states: 0,
            bad_ticks: 0,
            generation: 0,
            ws: KinematicsWorkspace::new(),
            wake: LatencyStats::new(),
            compute: LatencyStats::new(),
            telemetry,
        }
    }

    /// True while the controller runs a set-point (the only modes that command motion).
    fn controlling(&self) -> bool {
        matches!(self.mode, Mode::Running | Mode::Holding)
    }

    /// The TCP at `q` from the loop's own workspace, for ticks the controller does not run.
    fn tcp_at(&mut self, s: &RtSetup, q: &JointVector) -> Vector3<f64> {
        self.ws.compute_pose_and_jacobian(s.controller.model(), q);
        self.ws.tcp_position()
    }

    /// Records this tick's wake latency (state published → read here) and compute time
    /// (read → command notified), ns, and copies their quantiles to the telemetry.
    fn record_latencies(&mut self, wake_ns: u64) {
        self.wake.record(wake_ns);
        self.compute.record(self.telemetry.compute_last_ns);
        let t = &mut self.telemetry;
        (t.wake_p50_ns, t.wake_p99_ns, t.wake_max_ns) = (self.wake.p50, self.wake.p99, self.wake.max);
        (t.compute_p50_ns, t.compute_p99_ns, t.compute_max_ns) = (self.compute.p50, self.compute.p99, self.compute.max);
    }

    /// A connection to the plant's board was just made.
    fn connected(&mut self, now: u64) {
        self.connected_ns = now;
    }

    /// No new state for `plant_silent_ms` on this connection: the plant stalled or died.
    fn plant_lost(&self, s: &RtSetup, now: u64) -> bool {
        let since = self.last_state_ns.max(self.connected_ns);
        now.saturating_sub(since) > s.daemon.plant_silent_ms * 1_000_000
    }

    fn enter_fault(&mut self, fault: Fault) {
        self.mode = Mode::Fault;
        self.fault = fault;
    }

    /// One tick for `state`; `None` when there is nothing new to answer. Real-time safe.
    fn step(&mut self, s: &mut RtSetup, state: &PlantState, now: u64) -> Option<JointCommand> {
        let n = s.controller.model().dof();
        if let Some(r) = s.retunes.take_fresh() {
            // A reload, between two ticks: references and warm start carry on.
            s.controller.retune(r.settings, r.limits);
            self.telemetry.config_generation = r.generation;
        }
        if state.seq != 0 && state.epoch != self.plant_epoch {
            if self.plant_epoch != 0 {
                // The plant restarted: its arm is not where the set-point left it. Stop
                // commanding motion until told again; counters start over with its seq.
                self.telemetry.plant_restarts += 1;
                self.plant_restarted = true;
                self.mode = Mode::Idle;
                self.fault = Fault::None;
                self.last_seq = 0;
                self.last_stamp_ns = 0;
                self.period_ns = 0;
                self.publish_mode();
            }
            self.plant_epoch = state.epoch;
        }
        if state.seq == 0 || state.seq == self.last_seq {
            // The same silence that makes the loop release the plant's board (`plant_lost`)
            // is a fault while the arm is being controlled.
            if self.controlling() && self.plant_lost(s, now) {
                self.enter_fault(Fault::PlantSilent);
                self.publish_mode();
                s.status.write(self.telemetry);
            }
            return None;
        }
        if self.last_seq > 0 && state.seq > self.last_seq + 1 {
            self.telemetry.skipped_states += state.seq - self.last_seq - 1;
        }
        let consecutive = state.seq == self.last_seq + 1;
        self.last_seq = state.seq;
        self.last_state_ns = now;
        // Woke more than half a period after the state went out: the host stalled us.
        let period_ns = state.stamp_ns.saturating_sub(self.last_stamp_ns);
        if self.last_stamp_ns > 0 && consecutive {
            self.period_ns = period_ns;
        }
        if self.last_stamp_ns > 0 && now.saturating_sub(state.stamp_ns) > (self.period_ns / 2).max(500_000) {
            self.telemetry.rt_wake_stalls += 1;
        }
        self.last_stamp_ns = state.stamp_ns;
        if self.fault == Fault::PlantSilent {
            // The plant is back: stay still until told otherwise.
            self.mode = Mode::Idle;
            self.fault = Fault::None;
        }

        let mut input = TickInput { time: state.sim_time, q: JointVector::zeros(), force: Vector3::zeros() };
        let well_formed = state.schema == SCHEMA_VERSION && state.dof as usize == n;
        if well_formed {
            input.q.as_mut_slice()[..MAX_JOINTS].copy_from_slice(&state.q);
            input.force = Vector3::new(state.wrench[0], state.wrench[1], state.wrench[2]);
        }
        let finite = well_formed
            && input.time.is_finite()
            && input.q.iter().all(|x| x.is_finite())
            && input.force.iter().all(|x| x.is_finite());
        self.telemetry.state_seq = state.seq;
        self.telemetry.plant_flags = state.flags;
        self.telemetry.rtt_p50_ns = state.rtt_p50_ns;
        self.telemetry.rtt_p99_ns = state.rtt_p99_ns;
        self.telemetry.rtt_max_ns = state.rtt_max_ns;
        self.telemetry.late = state.late;
        self.telemetry.missing = state.missing;
        self.telemetry.host_stalls = state.host_stalls;

        let mut omega = JointVector::zeros();
        let mut status = 0;
        let mut iterations = 0;
        let mut residual = 0.0;
        if !finite {
            self.bad_states += 1;
            if self.bad_states >= s.daemon.fault_after_bad_ticks && self.mode != Mode::Fault {
                self.enter_fault(Fault::BadPlantState);
            }
        } else {
            self.bad_states = 0;
            if self.fault == Fault::BadPlantState {
                self.mode = Mode::Idle;
                self.fault = Fault::None;
            }
            self.apply_order(s, &input);
            // The controller computes the kinematics of its tick; the loop only when it idles.
            let tcp = if self.controlling() {
                let out = s.controller.tick(&input);
                status = status_code(out.report.status);
                iterations = out.report.iterations;
                residual = out.report.residual;
                if out.report.status == SolveStatus::NonFinite {
                    self.bad_ticks += 1;
                    if self.bad_ticks >= s.daemon.fault_after_bad_ticks {
                        self.enter_fault(Fault::ControllerNonFinite);
                    }
                } else {
                    self.bad_ticks = 0;
                    omega = out.omega;
                    // The last check before the command leaves: rate and range limits over
                    // the longer of the nominal and the measured period.
                    let period = s.controller.settings().period.max(self.period_ns as f64 * 1e-9);
                    if guard_command(&mut omega, &input.q, s.controller.limits(), n, period) > 0 {
                        self.telemetry.guard_interventions += 1;
                    }
                    let t = &mut self.telemetry;
                    t.pos_err_m = out.errors.position;
                    t.force_err_n = out.errors.force;
                    t.ori_err_rad = out.errors.orientation;
                    t.tau_norm = out.tau_norm;
                    t.residual = out.report.residual;
                    t.iterations = out.report.iterations;
                    if out.report.status != SolveStatus::Converged {
                        t.unconverged_ticks += 1;
                    }
                }
                self.telemetry.solver_status = status;
                let sample = s.controller.last_sample();
                self.telemetry.target_pos = sample.position.into();
                self.telemetry.target_force_n = -sample.normal.dot(&sample.force);
                self.telemetry.normal = sample.normal.into();
                self.telemetry.force_n = -sample.normal.dot(&input.force);
                s.controller.kinematics().tcp_position()
            } else {
                self.telemetry.force_n = input.force.norm();
                self.tcp_at(s, &input.q)
            };
            self.telemetry.tcp = tcp.into();
            self.telemetry.q = state.q;
        }
        if state.flags & PLANT_HOLDING != 0 {
            // The plant ignores commands while holding; keep the network's warm start honest.
            omega = JointVector::zeros();
        }
        self.command_seq += 1;
        self.telemetry.seq = self.command_seq;
        self.telemetry.time = input.time;
        self.telemetry.omega.copy_from_slice(&omega.as_slice()[..MAX_JOINTS]);
        self.publish_mode();
        Some(JointCommand {
            schema: SCHEMA_VERSION,
            status,
            seq: self.command_seq,
            answers_seq: state.seq,
            omega: {
                let mut o = [0.0; MAX_JOINTS];
                o.copy_from_slice(&omega.as_slice()[..MAX_JOINTS]);
                o
            },
            mode: self.mode.code(),
            iterations,
            residual,
            epoch: self.epoch,
        })
    }

    fn publish_mode(&mut self) {
        self.telemetry.mode = self.mode.code();
        self.telemetry.fault = self.fault.code();
        self.telemetry.generation = self.generation;
    }

    /// Takes the newest order, if any, re-basing it on the arm's state. Real-time safe.
    fn apply_order(&mut self, s: &mut RtSetup, input: &TickInput) {
        let Some(order) = s.orders.take_fresh() else { return };
        if order.generation <= self.generation {
            return;
        }
        self.generation = order.generation;
        let t = input.time;
        let tcp = self.tcp_at(s, &input.q);
        let active = self.controlling();
        let current = *s.controller.setpoint();
        let force_now = if active { current.force_at(t) } else { 0.0 };
        let candidate = match order.kind {
            OrderKind::None => return,
            OrderKind::Stop => {
                self.mode = Mode::Idle;
                return;
            }
            OrderKind::Hold => {
                let normal = if active { s.controller.last_sample().normal } else { Vector3::from(current.normal) };
                Setpoint {
                    path: Path::Hold { point: tcp.into() },
                    force: ForceProfile::Constant { newtons: force_now },
                    normal: normal.into(),
                    start_time: t,
                    force_start_time: None,
                }
            }
            OrderKind::Move(sp) => sp.rebased(tcp, t, force_now, true),
            OrderKind::Force(fp) => {
                let base = if active {
                    current
                } else {
                    Setpoint { path: Path::Hold { point: tcp.into() }, start_time: t, ..current }
                };
                base.with_force_from(fp, t, force_now)
            }
        };
        if candidate.validate(s.task).is_err() {
            self.telemetry.rt_refused += 1;
            return;
        }
        let hold = matches!(order.kind, OrderKind::Hold);
        if active {
            s.controller.set_setpoint(candidate);
        } else if s.controller.reactivate(input, candidate).is_err() {
            self.telemetry.rt_refused += 1;
            return;
        }
        self.mode = if hold { Mode::Holding } else { Mode::Running };
        self.fault = Fault::None;
    }
}

#[cfg(test)]
mod tests {
    //! The loop's mode and fault state machine, tick by tick, without processes.

    use super::*;
    use tactus_core::config::RobotConfig;
    use tactus_core::controller::{Controller, ControllerSection, ControllerSettings, Variant};

    const THETA0: [f64; 7] = [-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909];
    const PERIOD_NS: u64 = 10_000_000;

    struct Rig {
        setup: RtSetup,
        orders: triple::Writer<Order>,
        retunes: triple::Writer<crate::reload::Retune>,
        lp: Loop,
        generation: u64,
    }

    fn rig() -> Rig {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/iiwa7.toml");
        let robot = RobotConfig::load(&path).expect("shipped config");
        let settings = ControllerSection::load(&path).and_then(|s| s.validate(&path)).expect("settings");
        let seed_input = TickInput { time: 0.0, q: JointVector::zeros(), force: Vector3::zeros() };
        let controller = Controller::configure(&robot, settings)
            .activate(&seed_input, Setpoint::hold(Vector3::zeros(), 0.0, Vector3::z()))
            .expect("activates");
        let (orders, order_rx) = triple::channel(Order { generation: 0, kind: OrderKind::None });
        let (retunes, retune_rx) =
            triple::channel(crate::reload::Retune { generation: 0, settings, limits: robot.limits });
        let (status, _status_rx) = triple::channel(Telemetry::empty());
        let setup = RtSetup {
            names: ServiceNames::for_instance("unit").expect("name"),
            instance: "unit".into(),
            daemon: DaemonSection::default(),
            controller,
            task: robot.task,
            orders: order_rx,
            retunes: retune_rx,
            status,
            stop: Arc::new(AtomicBool::new(false)),
            heartbeat: Arc::new(AtomicU64::new(0)),
            exited: Arc::new(AtomicBool::new(false)),
        };
        let lp = Loop::new(&setup);
        Rig { setup, orders, retunes, lp, generation: 0 }
    }

    /// A well-formed iiwa state number `seq` of plant run `epoch`, at the paper's θ0.
    fn state(seq: u64, epoch: u64) -> PlantState {
        let mut s = PlantState::empty();
        s.seq = seq;
        s.epoch = epoch;
        s.dof = 7;
        s.stamp_ns = 1_000_000_000 + seq * PERIOD_NS;
        s.sim_time = seq as f64 * 0.01;
        s.q[..7].copy_from_slice(&THETA0);
        s
    }

    impl Rig {
        fn order(&mut self, kind: OrderKind) {
            self.generation += 1;
            self.orders.write(Order { generation: self.generation, kind });
        }
        /// One tick for `s`, woken just after it was published.
        fn tick(&mut self, s: &PlantState) -> Option<JointCommand> {
            self.lp.step(&mut self.setup, s, s.stamp_ns + 50_000)
        }
        fn press(&mut self) {
            let q = JointVector::from_column_slice(&state(1, 1).q);
            let tcp = self.lp.tcp_at(&self.setup, &q);
            self.order(OrderKind::Move(Setpoint::hold(tcp, 5.0, Vector3::z())));
        }
    }

    fn moving(cmd: &JointCommand) -> bool {
        cmd.omega.iter().any(|w| w.abs() > 1e-9)
    }

    #[test]
    fn idle_answers_each_new_state_once_with_a_zero_command() {
        let mut r = rig();
        let cmd = r.tick(&state(1, 1)).expect("an answer");
        assert_eq!((cmd.answers_seq, cmd.mode, moving(&cmd)), (1, Mode::Idle.code(), false));
        assert!(r.tick(&state(1, 1)).is_none(), "the same state is not answered twice");
        assert!(r.tick(&PlantState::empty()).is_none(), "seq 0 is no state");
        assert_eq!(r.tick(&state(2, 1)).expect("answer").seq, cmd.seq + 1);
    }

    #[test]
    fn a_move_runs_and_stop_idles_with_a_zero_command() {
        let mut r = rig();
        r.press();
        let cmd = r.tick(&state(1, 1)).expect("answer");
        assert_eq!(cmd.mode, Mode::Running.code());
        assert!(moving(&cmd), "approaching the surface: {:?}", cmd.omega);
        r.order(OrderKind::Stop);
        let cmd = r.tick(&state(2, 1)).expect("answer");
        assert_eq!((cmd.mode, moving(&cmd)), (Mode::Idle.code(), false));
    }

    #[test]
    fn an_order_of_an_old_generation_is_ignored() {
        let mut r = rig();
        r.press();
        r.tick(&state(1, 1));
        r.orders.write(Order { generation: 1, kind: OrderKind::Stop });
        assert_eq!(r.tick(&state(2, 1)).expect("answer").mode, Mode::Running.code());
    }

    #[test]
    fn malformed_plant_states_fault_after_the_configured_count_and_never_resume_motion() {
        let mut r = rig();
        r.press();
        assert!(moving(&r.tick(&state(1, 1)).expect("answer")));
        let limit = r.setup.daemon.fault_after_bad_ticks as u64;
        for k in 0..limit {
            let mut bad = state(2 + k, 1);
            // Hostile input of every kind: NaN, wrong joint count, wrong schema.
            match k % 3 {
                0 => bad.q[3] = f64::NAN,
                1 => bad.dof = 6,
                _ => bad.schema = SCHEMA_VERSION + 1,
            }
            let cmd = r.tick(&bad).expect("every state is answered");
            assert!(!moving(&cmd), "a bad state gets a zero command");
            let expected = if k + 1 < limit { Mode::Running } else { Mode::Fault };
            assert_eq!(cmd.mode, expected.code(), "after {} bad states", k + 1);
        }
        assert_eq!(r.lp.fault, Fault::BadPlantState);
        // Good states again: the fault clears to idle, not back into motion.
        let cmd = r.tick(&state(2 + limit, 1)).expect("answer");
        assert_eq!((cmd.mode, r.lp.fault, moving(&cmd)), (Mode::Idle.code(), Fault::None, false));
    }

    #[test]
    fn a_silent_plant_while_controlling_is_a_fault_and_a_returning_one_idles() {
        let mut r = rig();
        r.press();
        let s1 = state(1, 1);
        r.tick(&s1);
        let silent_ns = r.setup.daemon.plant_silent_ms * 1_000_000;
        assert!(r.lp.step(&mut r.setup, &s1, s1.stamp_ns + silent_ns / 2).is_none());
        assert_eq!(r.lp.mode, Mode::Running, "not silent yet");
        assert!(r.lp.step(&mut r.setup, &s1, s1.stamp_ns + silent_ns + 100_000_000).is_none());
        assert_eq!((r.lp.mode, r.lp.fault), (Mode::Fault, Fault::PlantSilent));
        assert!(r.lp.plant_lost(&r.setup, s1.stamp_ns + silent_ns + 100_000_000));
        let cmd = r.tick(&state(2, 1)).expect("answer");
        assert_eq!((cmd.mode, r.lp.fault, moving(&cmd)), (Mode::Idle.code(), Fault::None, false));
    }

    #[test]
    fn a_restarted_plant_stops_motion_and_is_counted() {
        let mut r = rig();
        r.press();
        for seq in 1..=5 {
            r.tick(&state(seq, 1));
        }
        assert_eq!(r.lp.mode, Mode::Running);
        let cmd = r.tick(&state(1, 2)).expect("the new plant's first state is answered");
        assert_eq!((cmd.mode, moving(&cmd)), (Mode::Idle.code(), false));
        assert_eq!(r.lp.telemetry.plant_restarts, 1);
        assert!(r.lp.plant_restarted, "the loop accounts the reconnection");
        assert_eq!(r.tick(&state(2, 2)).expect("answer").answers_seq, 2);
    }

    #[test]
    fn a_holding_plant_gets_a_zero_command() {
        let mut r = rig();
        r.press();
        let mut s = state(1, 1);
        s.flags = PLANT_HOLDING;
        let cmd = r.tick(&s).expect("answer");
        assert_eq!(cmd.mode, Mode::Running.code());
        assert!(!moving(&cmd), "the plant ignores commands while holding");
    }

    #[test]
    fn a_reload_takes_effect_on_the_next_tick_without_dropping_the_set_point() {
        let mut r = rig();
        r.press();
        let before = r.tick(&state(1, 1)).expect("answer");
        let fastest = before.omega.iter().fold(0.0f64, |m, w| m.max(w.abs()));
        assert!(fastest > 0.06, "moving fast enough to see a tighter limit: {fastest}");
        let mut limits = *r.setup.controller.limits();
        for i in 0..7 {
            limits.velocity_min[i] = -0.03;
            limits.velocity_max[i] = 0.03;
        }
        let settings = *r.setup.controller.settings();
        r.retunes.write(crate::reload::Retune { generation: 1, settings, limits });
        let after = r.tick(&state(2, 1)).expect("answer");
        assert_eq!(after.mode, Mode::Running.code(), "the set-point carries on");
        assert!(after.omega.iter().all(|w| w.abs() <= 0.03 + 1e-9), "new rate limit: {:?}", after.omega);
        assert_eq!(r.lp.telemetry.config_generation, 1);
    }

    #[test]
    fn the_guard_cuts_a_command_that_would_leave_the_range_and_counts_it() {
        let mut r = rig();
        r.press();
        r.tick(&state(1, 1));
        assert_eq!(r.lp.telemetry.guard_interventions, 0, "the network's own command passes");
        // JMPI ignores the joint box: with every joint on the edge of its range, only the
        // guard stands between its command and the limits.
        let mut limits = *r.setup.controller.limits();
        for (i, q) in THETA0.iter().enumerate() {
            limits.position_min[i] = *q;
            limits.position_max[i] = *q;
        }
        let settings = ControllerSettings { variant: Variant::Jmpi, ..*r.setup.controller.settings() };
        r.retunes.write(crate::reload::Retune { generation: 1, settings, limits });
        let cmd = r.tick(&state(2, 1)).expect("answer");
        assert!(!moving(&cmd), "no joint may move off its edge: {:?}", cmd.omega);
        assert_eq!(r.lp.telemetry.guard_interventions, 1);
    }
}
