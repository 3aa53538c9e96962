//! `tactus-sim` as a process: the plant behind iceoryx2, driving the clock as a robot
//! controller does.
//!
//! Every period it publishes a [`PlantState`] on the state blackboard and signals the
//! state event; then it waits for the daemon's [`JointCommand`] answering that state,
//! timestamps its arrival (the round trip), and at the period's absolute deadline steps
//! the plant with the newest command. With no command for `hold_after_missed` periods it
//! holds the arm still and says so in the state's flags. `--lockstep` replaces the clock by
//! simulated time: the next state goes out as soon as the command arrives.

use crate::plant::{Plant, PlantSettings, Surface};
use nalgebra::Vector3;
use serde::Deserialize;
use std::path::Path;
use std::time::Duration;
use tactus_core::bus::{self, ENTRY};
use tactus_core::config::{invalid, parse_toml, read_text, ConfigError, RobotConfig};
use tactus_core::latency::LatencyStats;
use tactus_core::messages::{
    JointCommand, PlantState, ServiceNames, PLANT_HOLDING, PLANT_IN_CONTACT, PLANT_LOCKSTEP, SCHEMA_VERSION,
};
use tactus_core::{JointVector, MAX_JOINTS};

/// `[sim]` section of a robot config.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSection {
    /// State rate, Hz.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Initial joint angles, rad.
    pub q0: Vec<f64>,
    /// Periods without a command before the simulator holds the arm.
    #[serde(default = "default_hold")]
    pub hold_after_missed: u32,
    /// Contact surface.
    pub surface: Surface,
    /// Surface stiffness, N/m.
    #[serde(default = "default_stiffness")]
    pub stiffness: f64,
    /// Joint-velocity time constant, s.
    #[serde(default)]
    pub velocity_lag: f64,
    /// Force-sensor noise, N.
    #[serde(default)]
    pub force_noise: f64,
    /// Noise seed.
    #[serde(default)]
    pub seed: u64,
}

fn default_rate() -> f64 {
    100.0
}
fn default_hold() -> u32 {
    10
}
fn default_stiffness() -> f64 {
    1000.0
}

#[derive(Debug, Deserialize)]
struct SimFile {
    sim: SimSection,
}

/// A validated simulator set-up.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// The robot.
    pub robot: RobotConfig,
    /// Period, s.
    pub period: f64,
    /// Initial angles.
    pub q0: JointVector,
    /// Hold after this many silent periods.
    pub hold_after_missed: u32,
    /// Plant settings.
    pub plant: PlantSettings,
}

impl SimConfig {
    /// Loads the robot and its `[sim]` section; `rate_hz` overrides the file's rate.
    pub fn load(path: &Path, rate_hz: Option<f64>) -> Result<Self, ConfigError> {
        let robot = RobotConfig::load(path)?;
        let file: SimFile = parse_toml(path, &read_text(path)?)?;
        let s = file.sim;
        let rate = rate_hz.unwrap_or(s.rate_hz);
        if !(rate.is_finite() && (1.0..=10_000.0).contains(&rate)) {
            return Err(invalid(path, "sim.rate_hz", rate, "must lie in [1, 10000] Hz"));
        }
        let n = robot.model.dof();
        if s.q0.len() != n || !s.q0.iter().all(|x| x.is_finite()) {
            return Err(invalid(path, "sim.q0", format!("{:?}", s.q0), format!("needs {n} finite joint angles")));
        }
        if s.hold_after_missed == 0 {
            return Err(invalid(path, "sim.hold_after_missed", 0, "must be at least 1"));
        }
        if !(s.stiffness.is_finite() && s.stiffness > 0.0) {
            return Err(invalid(path, "sim.stiffness", s.stiffness, "must be finite and greater than zero"));
        }
        for (f, x) in [("sim.velocity_lag", s.velocity_lag), ("sim.force_noise", s.force_noise)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(invalid(path, f, x, "must be finite and ≥ 0"));
            }
        }
        let mut q0 = JointVector::zeros();
        q0.rows_mut(0, n).copy_from_slice(&s.q0);
        Ok(SimConfig {
            robot,
            period: 1.0 / rate,
            q0,
            hold_after_missed: s.hold_after_missed,
            plant: PlantSettings {
                surface: s.surface,
                stiffness: s.stiffness,
                surface_offset: 0.0,
                velocity_lag: s.velocity_lag,
                force_noise: s.force_noise,
                force_bias: Vector3::zeros(),
                seed: s.seed,
            },
        })
    }
}

/// Why the simulator stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Bus set-up failed.
    #[error(transparent)]
    Bus(#[from] bus::BusError),
    /// An iceoryx2 port could not be created.
    #[error("{0}")]
    Port(String),
}

fn port_err(what: &str, e: impl std::fmt::Debug) -> SimError {
    SimError::Port(format!("{what}: {e:?}"))
}

/// Writes one CSV row per plant step (for tests and analysis); off the daemon's path.
struct Trace {
    out: std::io::BufWriter<std::fs::File>,
    ws: tactus_core::KinematicsWorkspace,
}

impl Trace {
    fn create(path: &Path, n: usize) -> Result<Self, SimError> {
        use std::io::Write;
        let f = std::fs::File::create(path).map_err(|e| SimError::Port(format!("trace {}: {e}", path.display())))?;
        let mut out = std::io::BufWriter::new(f);
        let mut header =
            String::from("sim_time_s,seq,answered,mode,status,tau_norm_nm,fx_n,fy_n,fz_n,tcp_x_m,tcp_y_m,tcp_z_m");
        for i in 0..n {
            header += &format!(",q{i}_rad");
        }
        for i in 0..n {
            header += &format!(",omega{i}_rad_s");
        }
        writeln!(out, "{header}").map_err(|e| SimError::Port(format!("trace: {e}")))?;
        Ok(Trace { out, ws: tactus_core::KinematicsWorkspace::new() })
    }

    #[allow(clippy::too_many_arguments)]
    fn row(
        &mut self,
        plant: &Plant,
        model: &tactus_core::RobotModel,
        t: f64,
        seq: u64,
        answered: bool,
        cmd: &JointCommand,
        omega: &JointVector,
    ) {
        use std::io::Write;
        let n = model.dof();
        self.ws.compute_pose_and_jacobian(model, plant.q());
        self.ws.compute_force_hessian(model, &plant.true_force());
        let f = plant.true_force();
        let p = self.ws.tcp_position();
        let mut line = format!(
            "{t},{seq},{},{},{},{},{},{},{},{},{},{}",
            answered as u8,
            cmd.mode,
            cmd.status,
            self.ws.tau.norm(),
            f.x,
            f.y,
            f.z,
            p.x,
            p.y,
            p.z
        );
        for i in 0..n {
            line += &format!(",{}", plant.q()[i]);
        }
        for i in 0..n {
            line += &format!(",{}", omega[i]);
        }
        let _ = writeln!(self.out, "{line}");
    }
}

/// Drops our reader of the daemon's command board after the daemon fell silent. If it
/// died, its board (whose entry a dead writer keeps marked taken, iceoryx2 0.10) must go
/// away before a restarted daemon can create a fresh one; we look for the board again
/// every 100 ms, so a daemon that only stalled is back within that.
fn release_command_board<T>(port: &mut Option<T>, seq: u64) {
    if port.take().is_some() {
        bus::remove_dead_nodes();
        tracing::info!(seq, "released the silent daemon's command board");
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
    let trace = outputs.trace;
    let names = ServiceNames::for_instance(instance).map_err(|e| SimError::Port(e.to_string()))?;
    let node = bus::node(&format!("tactus-sim-{instance}"))?;
    // Ports before the board: the daemon waits for the board, so when it connects, our
    // listener and notifier already exist and its first notification needs no new
    // connection (which would allocate on its real-time thread).
    let command_event = bus::event(&node, &names.command_event)?;
    let listener = command_event.listener_builder().create().map_err(|e| port_err("command listener", e))?;
    let state_event = bus::event(&node, &names.state_event)?;
    let notifier = state_event.notifier_builder().create().map_err(|e| port_err("state notifier", e))?;
    // After a crash of ours, the daemon releases our old board once we have been silent for
    // its `plant_silent_ms`; wait that long for it.
    let state_board = bus::take_board(
        &node,
        &names.state_board,
        PlantState::empty(),
        Duration::from_secs(10),
        &bus::termination_requested,
    )?;

    // A robot controller keeps its clock even when the host is busy: best-effort
    // real-time priority (below the daemon's) and locked memory.
    // SAFETY: sched_param is plain data; sched_setscheduler(0) and mlockall only change
    // this process's scheduling and paging.
    unsafe {
        let param = libc::sched_param { sched_priority: 70 };
        if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) != 0 {
            tracing::warn!("SCHED_FIFO refused ({}): the plant clock may jitter", std::io::Error::last_os_error());
        }
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            tracing::warn!("mlockall refused: {}", std::io::Error::last_os_error());
        }
    }
    let robot = &cfg.robot;
    let n = robot.model.dof();
    let mut plant = Plant::new(robot.model.clone(), robot.task, cfg.q0, cfg.plant);
    let period_ns = (cfg.period * 1e9).round() as u64;
    let mut rtt = LatencyStats::new();
    let (mut late, mut missing, mut hold_events, mut stalls) = (0u64, 0u64, 0u64, 0u64);
    // A period in which this process itself woke a half-period or more late: the host
    // stalled (a VM's steal time), so a missing or late answer is not the daemon's.
    let mut stalled_until_seq = 0u64;
    let mut silent_periods = 0u32;
    let mut holding = false;
    let mut omega = JointVector::zeros();
    let mut last_command_seq = 0u64;
    let mut last_command = JointCommand::empty();
    let mut trace = match trace {
        Some(p) => Some(Trace::create(p, n)?),
        None => None,
    };
    // The daemon's command board with our reader and entry, once it exists.
    type CommandPort = (
        bus::Board,
        iceoryx2::port::reader::Reader<bus::Ipc, u64>,
        iceoryx2::port::reader::EntryHandle<bus::Ipc, u64, JointCommand>,
    );
    let mut command_port: Option<CommandPort> = None;
    let mut next_board_try = 0u64;
    let mut seq = 0u64;
    let mut sim_time = 0.0;
    let start = bus::monotonic_ns();
    let mut daemon_epoch = 0u64;
    let mut deadline = start + period_ns;
    tracing::info!(instance, rate_hz = 1.0 / cfg.period, lockstep, robot = %robot.model.name, "simulator running");

    while !bus::termination_requested() {
        seq += 1;
        let force = plant.measure_force();
        let mut state = PlantState::empty();
        state.schema = SCHEMA_VERSION;
        state.seq = seq;
        state.sim_time = sim_time;
        state.dof = n as u32;
        state.q[..n].copy_from_slice(&plant.q().as_slice()[..n]);
        state.qdot[..n].copy_from_slice(&plant.qdot().as_slice()[..n]);
        state.wrench[..3].copy_from_slice(force.as_slice());
        state.flags = (if holding { PLANT_HOLDING } else { 0 })
            | (if lockstep { PLANT_LOCKSTEP } else { 0 })
            | (if plant.true_force().norm() > 0.0 { PLANT_IN_CONTACT } else { 0 });
        state.rtt_last_ns = rtt.last;
        state.rtt_p50_ns = rtt.p50;
        state.rtt_p99_ns = rtt.p99;
        state.rtt_max_ns = rtt.max;
        state.late = late;
        state.missing = missing;
        state.hold_events = hold_events;
        state.host_stalls = stalls;
        state.epoch = start;
        let published = bus::monotonic_ns();
        state.stamp_ns = published;
        state_board.entry.update_with_copy(state);
        let _ = notifier.notify();

        // The daemon creates the command board; look for it until it appears.
        if command_port.is_none() && published >= next_board_try {
            next_board_try = published + 100_000_000;
            if let Ok(board) = bus::open_board_retrying(&node, &names.command_board, Duration::ZERO, &|| true) {
                if let Ok(reader) = board.reader_builder().create() {
                    if let Ok(entry) = reader.entry::<JointCommand>(&ENTRY) {
                        command_port = Some((board, reader, entry));
                    }
                }
            }
        }

        // Wait for the answer to this state: until the deadline, or forever in lockstep.
        let mut answered = false;
        let mut republish_at = published + 100_000_000;
        let mut unanswered_republishes = 0u32;
        loop {
            let now = bus::monotonic_ns();
            if !lockstep && now >= deadline {
                break;
            }
            // Bounded by the absolute deadline whatever is left (never iceoryx2's
            // timed_wait, which blocks for good with under 1 µs left: see bus::wait_until).
            let _ = bus::wait_until(&listener, if lockstep { now + 20_000_000 } else { deadline });
            if !lockstep && bus::monotonic_ns() > deadline + period_ns / 2 {
                stalled_until_seq = seq + 1;
            }
            if let Some((_, _, entry)) = &command_port {
                let cmd: JointCommand = *entry.get();
                if cmd.epoch != daemon_epoch && cmd.seq != 0 {
                    if daemon_epoch != 0 {
                        tracing::info!(seq, "a restarted tactusd answers");
                    }
                    daemon_epoch = cmd.epoch;
                    last_command_seq = 0;
                }
                if cmd.seq != last_command_seq && cmd.seq != 0 {
                    last_command_seq = cmd.seq;
                    last_command = cmd;
                    if cmd.schema == SCHEMA_VERSION && cmd.omega[..n].iter().all(|x| x.is_finite()) {
                        omega.as_mut_slice()[..MAX_JOINTS].copy_from_slice(&cmd.omega);
                    } else {
                        omega = JointVector::zeros();
                    }
                    if cmd.answers_seq == seq {
                        rtt.record(bus::monotonic_ns() - published);
                        answered = true;
                        break;
                    } else if cmd.answers_seq < seq {
                        if seq <= stalled_until_seq {
                            stalls += 1;
                        } else {
                            late += 1;
                        }
                    }
                }
            }
            if bus::termination_requested() {
                break;
            }
            if lockstep && bus::monotonic_ns() >= republish_at {
                // A daemon that started after our notification still gets one.
                let _ = notifier.notify();
                republish_at += 100_000_000;
                unanswered_republishes += 1;
                if unanswered_republishes >= 5 {
                    release_command_board(&mut command_port, seq);
                }
                if command_port.is_none() {
                    break; // go round to look for the command board
                }
            }
        }
        if bus::termination_requested() {
            break;
        }
        if lockstep && !answered {
            seq -= 1; // re-publish the same state number
            continue;
        }
        if answered {
            silent_periods = 0;
            if holding {
                holding = false;
                tracing::info!(seq, "commands are back: releasing the hold");
            }
        } else if last_command_seq > 0 {
            // Counted once a daemon has answered at all: before that nobody is late.
            if seq <= stalled_until_seq {
                stalls += 1;
            } else {
                missing += 1;
            }
            silent_periods += 1;
            if silent_periods >= cfg.hold_after_missed && !holding {
                holding = true;
                hold_events += 1;
                tracing::warn!(seq, silent_periods, "no command: holding the arm still");
                release_command_board(&mut command_port, seq);
            }
        }
        let applied = if holding { JointVector::zeros() } else { omega };
        if let Some(tr) = &mut trace {
            tr.row(&plant, &robot.model, sim_time, seq, answered, &last_command, &applied);
        }
        if !lockstep {
            bus::sleep_until_ns(deadline);
            deadline += period_ns;
            let now = bus::monotonic_ns();
            if now > deadline - period_ns + period_ns / 2 {
                // Woke half a period late from an absolute sleep: the host stalled.
                stalled_until_seq = seq + 1;
            }
            if now > deadline {
                // Overran by whole periods: skip them rather than burst to catch up.
                let behind = (now - deadline) / period_ns + 1;
                deadline += behind * period_ns;
                tracing::warn!(behind, "simulator overran its period");
            }
        }
        plant.step(&applied, cfg.period);
        sim_time += cfg.period;
    }
    tracing::info!(
        seq,
        late,
        missing,
        rtt_p50_ns = rtt.p50,
        rtt_p99_ns = rtt.p99,
        rtt_max_ns = rtt.max,
        "simulator stopped"
    );
    if let Some(path) = outputs.latency_report {
        let us = |ns: u64| ns as f64 / 1e3;
        let report = serde_json::json!({
            "rate_hz": 1.0 / cfg.period,
            "lockstep": lockstep,
            "states": seq,
            "answered": rtt.count(),
            "rtt_us": {
                "p50": us(rtt.quantile(0.5)),
                "p90": us(rtt.quantile(0.9)),
                "p99": us(rtt.quantile(0.99)),
                "p999": us(rtt.quantile(0.999)),
                "p9999": us(rtt.quantile(0.9999)),
                "max": us(rtt.max),
            },
            "late": late,
            "missing": missing,
            "host_stalls": stalls,
            "hold_events": hold_events,
        });
        std::fs::write(path, format!("{report}\n"))
            .map_err(|e| SimError::Port(format!("latency report {}: {e}", path.display())))?;
    }
    Ok(())
}
