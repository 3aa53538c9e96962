//! `tactus-sim` as a process: the plant behind iceoryx2, driving the clock as a robot
//! controller does.
//!
//! Every period it publishes a [`PlantState`] on the state blackboard and signals the
//! state event; then it waits for the daemon's [`JointCommand`] answering that state,
//! timestamps its arrival (the round trip), and at the period's absolute deadline steps
//! the plant with the newest command. With no command for `hold_after_missed` periods it
//! holds the arm still and says so in the state's flags. `--lockstep` replaces the clock by
//! simulated time: the next state goes out as soon as the command arrives.

use crate::config::SimConfig;
use crate::task::{PeriodEnd, PlantTask, Receipt};
use std::path::Path;
use tactus_bus as bus;
use tactus_bus::plant_end::BoardRelease;
use tactus_core::config::faults::{Corruption, FaultPlan};
use tactus_core::latency::host_stalled;
use tactus_core::wire::messages::{PlantState, ServiceNames};

/// Why the simulator stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The instance name is not valid.
    #[error(transparent)]
    Instance(#[from] tactus_core::wire::messages::InstanceNameError),
    /// A node, service or board could not be set up.
    #[error(transparent)]
    Bus(#[from] bus::BusError),
    /// The plant's engine could not be built.
    #[error(transparent)]
    Engine(#[from] crate::engine::EngineError),
    /// `--fri-robot` on a robot or at a rate FRI has not.
    #[error("--fri-robot: {0}")]
    FriRobot(String),
    /// `--fri-robot`'s or `--netft`'s socket, or the emulator's thread, could not be set up.
    #[error("{what}: {source}")]
    Socket {
        /// Which.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// An output file could not be written.
    #[error("{what} {path}: {source}")]
    Output {
        /// `trace` or `latency report`.
        what: &'static str,
        /// The file.
        path: std::path::PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

impl From<bus::NodeError> for SimError {
    fn from(e: bus::NodeError) -> Self {
        SimError::Bus(e.into())
    }
}

impl From<bus::ServiceError> for SimError {
    fn from(e: bus::ServiceError) -> Self {
        SimError::Bus(e.into())
    }
}

impl From<bus::BoardError> for SimError {
    fn from(e: bus::BoardError) -> Self {
        SimError::Bus(e.into())
    }
}

impl From<bus::PortError> for SimError {
    fn from(e: bus::PortError) -> Self {
        SimError::Bus(e.into())
    }
}

/// Writes one CSV row per plant step (for tests and analysis); off the daemon's path.
struct Trace {
    out: std::io::BufWriter<std::fs::File>,
    ws: tactus_core::KinematicsWorkspace,
}

impl Trace {
    fn create(path: &Path, n: usize) -> Result<Self, SimError> {
        use std::io::Write;
        let output = |source| SimError::Output { what: "trace", path: path.to_owned(), source };
        let f = std::fs::File::create(path).map_err(output)?;
        let mut out = std::io::BufWriter::new(f);
        let mut header =
            String::from("sim_time_s,seq,answered,mode,status,tau_norm_nm,fx_n,fy_n,fz_n,tcp_x_m,tcp_y_m,tcp_z_m,measured_fx_n,measured_fy_n,measured_fz_n");
        for i in 0..n {
            header += &format!(",q{i}_rad");
        }
        for i in 0..n {
            header += &format!(",omega{i}_rad_s");
        }
        writeln!(out, "{header}").map_err(output)?;
        Ok(Trace { out, ws: tactus_core::KinematicsWorkspace::new() })
    }

    /// One row for the period that `end` closed, before the arm moves.
    fn row(&mut self, task: &PlantTask, model: &tactus_core::RobotModel, end: &PeriodEnd) {
        use std::io::Write;
        let n = model.dof();
        let plant = task.plant();
        let cmd = task.last_command();
        self.ws.compute_pose_and_jacobian(model, &plant.q());
        self.ws.compute_force_hessian(model, &plant.true_force());
        let f = plant.true_force();
        let m = plant.sensor_force();
        let p = self.ws.tcp_position();
        let mut line = format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            task.sim_time(),
            task.seq(),
            end.answered as u8,
            cmd.mode,
            cmd.status,
            self.ws.tau.norm(),
            f.x,
            f.y,
            f.z,
            p.x,
            p.y,
            p.z,
            m.x,
            m.y,
            m.z
        );
        for i in 0..n {
            line += &format!(",{}", plant.q()[i]);
        }
        for i in 0..n {
            line += &format!(",{}", end.applied[i]);
        }
        let _ = writeln!(self.out, "{line}");
    }
}

/// Files the simulator writes besides its log.
#[derive(Debug, Clone, Copy, Default)]
pub struct Outputs<'a> {
    /// One CSV row per plant step.
    pub trace: Option<&'a Path>,
    /// At exit: the round-trip distribution and the counters, as one JSON object.
    pub latency_report: Option<&'a Path>,
}

/// Runs the simulator until SIGINT/SIGTERM, writing `outputs`.
pub fn run(cfg: &SimConfig, instance: &str, lockstep: bool, outputs: Outputs<'_>) -> Result<(), SimError> {
    let names = ServiceNames::for_instance(instance)?;
    let mut bus_end = bus::PlantEnd::open("tactus-sim", instance, &names)?;
    // A robot controller keeps its clock even when the host is busy.
    bus::realtime::make_loop_real_time("plant loop", cfg.priority, &cfg.cpus);
    let robot = &cfg.robot;
    let mut task = PlantTask::new(cfg, lockstep, bus::monotonic_ns())?;
    let period_ns = (cfg.period * 1e9).round() as u64;
    let mut trace = match outputs.trace {
        Some(p) => Some(Trace::create(p, robot.model.dof())?),
        None => None,
    };
    let mut deadline = bus::monotonic_ns() + period_ns;
    tracing::info!(instance, rate_hz = 1.0 / cfg.period, lockstep, robot = %robot.model.name, "simulator running");
    let mut injected = Injected { plan: cfg.faults.unwrap_or_default(), ..Injected::default() };
    if let Some(summary) = injected.plan.plant_summary() {
        tracing::warn!("fault injection: {summary}");
    }
    let n = robot.model.dof();

    while !bus::termination_requested() {
        let published = bus::monotonic_ns();
        let mut state = task.state(published);
        injected.apply(&mut state);
        bus_end.publish(state);
        // The daemon creates the command board; look for it every 100 ms until it appears.
        if bus_end.look_for_command_board(published) && bus_end.has_command_board() {
            task.watch_opened_board();
        }
        let answered = if lockstep {
            wait_in_lockstep(&mut task, &mut bus_end)
        } else {
            wait_until_deadline(&mut task, &bus_end, deadline, period_ns)
        };
        if bus::termination_requested() {
            break;
        }
        if lockstep && !answered {
            task.repeat_period();
            continue;
        }
        if answered {
            injected.answered(&task.last_command().omega[..n]);
        }
        let end = task.end_period();
        if end.hold_released {
            tracing::info!(seq = task.seq(), "commands are back: releasing the hold");
        }
        if end.hold_started {
            tracing::warn!(seq = task.seq(), silent_periods = end.silent_periods, "no command: holding the arm still");
        }
        // The board goes when its writer fell silent (it may have died), whatever the hold
        // did: a slow daemon that still sends keeps it.
        if end.went_silent {
            bus_end.release_command_board(task.seq(), BoardRelease::Silent);
        } else if end.board_unused {
            bus_end.release_command_board(task.seq(), BoardRelease::Unused);
        }
        if let Some(tr) = &mut trace {
            tr.row(&task, &robot.model, &end);
        }
        if !lockstep {
            deadline = sleep_to_next_period(&mut task, deadline, period_ns);
        }
        task.step(&end.applied);
    }
    let (rtt, c) = (task.rtt(), *task.counters());
    tracing::info!(
        seq = task.seq(),
        late = c.late,
        missing = c.missing,
        rtt_p50_ns = rtt.p50,
        rtt_p99_ns = rtt.p99,
        rtt_max_ns = rtt.max,
        refused_commands = c.refused_commands,
        "simulator stopped"
    );
    if injected.plan != FaultPlan::default() {
        tracing::info!(
            corrupted = injected.corrupted,
            frozen = injected.frozen,
            moved_on_injected = injected.moved,
            "fault injection: states spoilt, and answers that moved the arm on one"
        );
    }
    match outputs.latency_report {
        Some(path) => write_latency_report(path, &task, 1.0 / cfg.period, lockstep, &injected),
        None => Ok(()),
    }
}

/// The round-trip distribution and the counters at exit, as one JSON object.
fn write_latency_report(
    path: &Path,
    task: &PlantTask,
    rate_hz: f64,
    lockstep: bool,
    injected: &Injected,
) -> Result<(), SimError> {
    let (rtt, c) = (task.rtt(), task.counters());
    let us = |ns: u64| ns as f64 / 1e3;
    let report = serde_json::json!({
        "rate_hz": rate_hz,
        "lockstep": lockstep,
        "states": task.seq(),
        "answered": rtt.count(),
        "rtt_us": {
            "p50": us(rtt.quantile(0.5)),
            "p90": us(rtt.quantile(0.9)),
            "p99": us(rtt.quantile(0.99)),
            "p999": us(rtt.quantile(0.999)),
            "p9999": us(rtt.quantile(0.9999)),
            "max": us(rtt.max),
        },
        "late": c.late,
        "missing": c.missing,
        "host_stalls": c.host_stalls,
        "hold_events": c.hold_events,
        "refused_commands": c.refused_commands,
        "injected": {
            "corrupted": injected.corrupted,
            "frozen": injected.frozen,
            "moved_on_injected": injected.moved,
        },
    });
    std::fs::write(path, format!("{report}\n")).map_err(|source| SimError::Output {
        what: "latency report",
        path: path.to_owned(),
        source,
    })
}

/// `[faults]` applied to the states this plant publishes, and what became of them.
#[derive(Debug, Default)]
struct Injected {
    plan: FaultPlan,
    /// The simulated time of the last state with a running clock, s.
    last_time: f64,
    /// States sent corrupt.
    corrupted: u64,
    /// States sent with the frozen clock.
    frozen: u64,
    /// This period's state is one of those.
    spoilt: bool,
    /// Spoilt states answered by a command that moves the arm (the daemon must refuse
    /// them: this stays 0).
    moved: u64,
}

impl Injected {
    /// Spoils `state` if the plan says so.
    fn apply(&mut self, state: &mut PlantState) {
        self.spoilt = false;
        if self.plan.frozen(state.seq) {
            state.sim_time = self.last_time;
            self.frozen += 1;
            self.spoilt = true;
        } else {
            self.last_time = state.sim_time;
        }
        if FaultPlan::nth(self.plan.corrupt_every, state.seq) {
            self.corrupted += 1;
            Corruption::nth(self.corrupted).apply(state);
            self.spoilt = true;
        }
    }

    /// This period's state was answered with `omega`.
    fn answered(&mut self, omega: &[f64]) {
        if self.spoilt && omega.iter().any(|w| *w != 0.0) {
            self.moved += 1;
        }
    }
}

/// Hands the newest command on the board to the task; true when it answers this period.
fn take_command(task: &mut PlantTask, bus_end: &bus::PlantEnd) -> bool {
    let Some(cmd) = bus_end.command() else { return false };
    let received = task.receive(&cmd, bus::monotonic_ns());
    if received.receipt == Receipt::Refused {
        let refused = task.counters().refused_commands;
        if refused == 1 || refused.is_multiple_of(1000) {
            tracing::warn!(
                refused,
                schema = cmd.schema,
                "refused a command from the daemon's board: another schema or a non-finite rate (the arm stands still)"
            );
        }
    }
    if received.daemon_restarted {
        tracing::info!(seq = task.seq(), "a restarted tactusd answers");
    }
    received.receipt == Receipt::Answer
}

/// Waits for the answer to this period's state until the absolute `deadline` and never
/// longer (see `bus::wait_until`); true when it came.
fn wait_until_deadline(task: &mut PlantTask, bus_end: &bus::PlantEnd, deadline: u64, period_ns: u64) -> bool {
    while bus::monotonic_ns() < deadline && !bus::termination_requested() {
        let _ = bus_end.wait_until(deadline);
        excuse_host_stall(task, bus::monotonic_ns().saturating_sub(deadline), period_ns);
        if take_command(task, bus_end) {
            return true;
        }
    }
    false
}

/// Lockstep: waits for the answer without a clock, notifying again every 100 ms (a daemon
/// that started after our notification still gets one) and giving up the daemon's board
/// after 5 unanswered notifications; true when the answer came.
fn wait_in_lockstep(task: &mut PlantTask, bus_end: &mut bus::PlantEnd) -> bool {
    let mut republish_at = bus::monotonic_ns() + 100_000_000;
    let mut unanswered = 0u32;
    while !bus::termination_requested() {
        let _ = bus_end.wait_until(bus::monotonic_ns() + 20_000_000);
        if take_command(task, bus_end) {
            return true;
        }
        if bus::monotonic_ns() >= republish_at {
            bus_end.notify_again();
            republish_at += 100_000_000;
            unanswered += 1;
            if unanswered >= 5 {
                bus_end.release_command_board(task.seq(), BoardRelease::Silent);
            }
            if !bus_end.has_command_board() {
                return false; // go round to look for the command board
            }
        }
    }
    false
}

/// A wake-up `late_ns` past its deadline that [`host_stalled`] calls the host's excuses
/// the misses of every whole period it lasted into ([`PlantTask::host_stalled`]).
fn excuse_host_stall(task: &mut PlantTask, late_ns: u64, period_ns: u64) {
    // host_stalled is false for a zero period, so the division is defined.
    if host_stalled(late_ns, period_ns) {
        task.host_stalled(late_ns / period_ns);
    }
}

/// Sleeps to the period's absolute `deadline` and returns the next one; a wake-up half a
/// period late is the host's stall, and whole periods overrun are skipped rather than
/// burst through.
fn sleep_to_next_period(task: &mut PlantTask, deadline: u64, period_ns: u64) -> u64 {
    bus::sleep_until_ns(deadline);
    let now = bus::monotonic_ns();
    excuse_host_stall(task, now.saturating_sub(deadline), period_ns);
    let mut next = deadline + period_ns;
    if now > next {
        let behind = (now - next) / period_ns + 1;
        next += behind * period_ns;
        tracing::warn!(behind, "simulator overran its period");
    }
    next
}
