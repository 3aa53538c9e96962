//! `tactus-sim --fri-robot ADDR:PORT`: the simulator's plant behind the robot's end of
//! KUKA's FRI, as a Sunrise controller runs it: a monitoring message every period to the
//! client at `ADDR:PORT` (tactus-fri, or KUKA's own SDK client), the session walked
//! ([`tactus_fri::robot::RobotSession`]: quality graded from the answers' timeliness, an
//! overlay at once with `--fri-command`), commanded joint positions taken in
//! `COMMANDING_ACTIVE` and applied through the plant's servos, external torques from the
//! contact. So the whole real path runs on one machine:
//! tactus-sim (robot) ⇄ UDP ⇄ tactus-fri ⇄ iceoryx2 ⇄ tactusd.
//!
//! The plant has no gravity or dynamics model of its own in the kinematic engine: the
//! measured torques it reports are the contact's (`J_pᵀ` of the force on the tool), and so
//! are the external torques (KUKA's are measured minus the model's, which a perfect model
//! leaves at the contact's). The sign: `τ_ext = J_pᵀ·F`, `F` the force the surface applies
//! to the tool (tactus-fri's `external_torque_sign = "on-tool"`).

use crate::config::SimConfig;
use crate::engine::Engine;
use crate::process::SimError;
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::time::Duration;
use tactus_bus as bus;
use tactus_core::latency::LatencyStats;
use tactus_core::{JointVector, KinematicsWorkspace};
use tactus_fri::robot::{RobotMeasurement, RobotSession, RobotSettings};
use tactus_fri::{ControlMode, SessionState, LBR_JOINTS, MAX_MESSAGE_BYTES};

/// How the simulated robot runs its FRI session.
#[derive(Debug, Clone, Copy)]
pub struct FriRobotOptions {
    /// The client's address (the robot application's `FRIConfiguration` client IP and port).
    pub client: SocketAddr,
    /// Start the overlay as soon as the session is ready (`--fri-command`).
    pub overlay_at_once: bool,
    /// Serve an ATI Net F/T sensor's RDT stream here (`--netft`), between the flange and
    /// the tool: the plant's sensor reading, in the tool's frame.
    pub netft: Option<SocketAddr>,
}

/// The emulated sensor's calibration: 1,000,000 counts per N and per N·m (the Net F/T's
/// usual; `[fri]`'s defaults).
pub const NETFT_CALIBRATION: tactus_fri::netft::Calibration =
    tactus_fri::netft::Calibration { counts_per_force: 1e6, counts_per_torque: 1e6 };

/// The sensor's reading the robot's loop writes every period and the emulator streams: six
/// f64 bit patterns (a component may be a period newer than another; never torn within one).
#[derive(Debug, Default)]
struct SensorWrench([std::sync::atomic::AtomicU64; 6]);

impl SensorWrench {
    fn store(&self, w: &[f64; 6]) {
        for (a, v) in self.0.iter().zip(w) {
            a.store(v.to_bits(), std::sync::atomic::Ordering::Relaxed);
        }
    }
    fn load(&self) -> [f64; 6] {
        std::array::from_fn(|i| f64::from_bits(self.0[i].load(std::sync::atomic::Ordering::Relaxed)))
    }
}

/// The Net F/T emulator: answers RDT requests at `bind`, streaming 1 kHz records of the
/// shared reading to whoever asked, until told to stop or the process ends.
fn serve_netft(bind: SocketAddr, wrench: std::sync::Arc<SensorWrench>) -> Result<(), SimError> {
    use tactus_fri::netft::*;
    let socket = UdpSocket::bind(bind).map_err(io_err("the Net F/T emulator's socket"))?;
    socket.set_nonblocking(true).map_err(io_err("the Net F/T emulator's socket"))?;
    tracing::info!(%bind, "the Net F/T emulator listens");
    let mut client: Option<SocketAddr> = None;
    let (mut rdt, mut ft) = (0u32, 0u32);
    let mut buf = [0u8; 64];
    let mut next = bus::monotonic_ns();
    while !bus::termination_requested() {
        while let Ok((n, from)) = socket.recv_from(&mut buf) {
            match decode_request(&buf[..n]) {
                Some((COMMAND_STREAM, _)) => {
                    tracing::info!(%from, "the Net F/T emulator streams");
                    client = Some(from);
                    rdt = 0;
                }
                Some((COMMAND_STOP, _)) => client = None,
                _ => tracing::warn!(%from, "the Net F/T emulator ignored a datagram that is no request"),
            }
        }
        ft = ft.wrapping_add(1);
        if let Some(to) = client {
            rdt = rdt.wrapping_add(1);
            let r = Record {
                rdt_sequence: rdt,
                ft_sequence: ft,
                status: 0,
                counts: NETFT_CALIBRATION.counts(&wrench.load()),
            };
            let _ = socket.send_to(&encode_record(&r), to);
        }
        next += 1_000_000;
        bus::sleep_until_ns(next);
    }
    Ok(())
}

/// A socket's (or its thread's) error.
fn io_err(what: &'static str) -> impl Fn(std::io::Error) -> SimError {
    move |source| SimError::Socket { what, source }
}

/// Runs the simulated robot until SIGINT/SIGTERM; `trace` gets one CSV row a period,
/// `report` the counters and the answers' round trip at exit.
pub fn run(
    cfg: &SimConfig,
    opts: FriRobotOptions,
    trace: Option<&Path>,
    report: Option<&Path>,
) -> Result<(), SimError> {
    let n = cfg.robot.model.dof();
    let period_ms = cfg.period * 1e3;
    if n != LBR_JOINTS || !(1.0..=10.0).contains(&period_ms) || (period_ms - period_ms.round()).abs() > 1e-9 {
        return Err(SimError::FriRobot(format!(
            "FRI needs an LBR (7 joints, this robot has {n}) at a send period of 1 to 10 whole ms (this rate gives {period_ms} ms)"
        )));
    }
    let socket = UdpSocket::bind("0.0.0.0:0").map_err(io_err("the robot's socket"))?;
    socket.set_nonblocking(true).map_err(io_err("the robot's socket"))?;
    tactus_fri::socket::enable_timestamps(&socket).map_err(io_err("the robot's socket"))?;
    bus::realtime::make_loop_real_time("robot's loop", cfg.priority, &cfg.cpus);
    let mut plant = Engine::new(&cfg.robot, cfg.q0, cfg.plant, cfg.period)?;
    let sensor = std::sync::Arc::new(SensorWrench::default());
    if let Some(bind) = opts.netft {
        let shared = sensor.clone();
        std::thread::Builder::new()
            .name("netft".into())
            .spawn(move || {
                if let Err(e) = serve_netft(bind, shared) {
                    tracing::error!("{e}");
                }
            })
            .map_err(io_err("the Net F/T emulator's thread"))?;
    }
    let speed_limits = std::array::from_fn(|j| {
        let urdf = cfg.robot.model.joints()[j].limits.velocity;
        if urdf > 0.0 {
            urdf
        } else {
            f64::INFINITY
        }
    });
    let mut session = RobotSession::new(RobotSettings {
        send_period_ms: period_ms.round() as u32,
        overlay_at_once: opts.overlay_at_once,
        commanding_wait_periods: 10,
        speed_limits,
        control_mode: ControlMode::PositionControlmode,
    });
    let mut trace = match trace {
        Some(p) => Some(RobotTrace::create(p)?),
        None => None,
    };
    let mut ws = KinematicsWorkspace::new();
    let mut rtt = LatencyStats::new();
    let period_ns = (cfg.period * 1e9).round() as u64;
    let mut buf = [0u8; MAX_MESSAGE_BYTES + 1];
    let mut out = Vec::with_capacity(MAX_MESSAGE_BYTES);
    let (mut malformed, mut stalls, mut sim_time) = (0u64, 0u64, 0.0f64);
    let mut states: Vec<SessionState> = Vec::new();
    // The counters when the overlay began: the report's figures of the overlay alone.
    let mut at_overlay = None;
    tracing::info!(client = %opts.client, send_period_ms = period_ms, overlay_at_once = opts.overlay_at_once, "the robot's FRI session is open");
    // The interpolator's position: where the robot application's own motion (a hold)
    // keeps the arm. Frozen while an overlay runs (the overlay is added to it, and an SDK
    // client commands ipo + offset); where the arm's set-point is otherwise.
    let mut ipo: [f64; LBR_JOINTS] = std::array::from_fn(|j| plant.q_commanded()[j]);
    let mut deadline = bus::monotonic_ns();
    while !bus::termination_requested() {
        ws.compute_pose_and_jacobian(&cfg.robot.model, &plant.q());
        let jp = ws.jacobian.fixed_rows::<3>(0);
        // τ_ext = J_pᵀ·(force on the tool) = −J_pᵀ·(force the tool applies).
        let tau = -(jp.transpose() * plant.true_force());
        let q = plant.q();
        // The sensor between flange and tool reads what the surface does to the tool (the
        // opposite of what the tool applies), in the tool's frame, through the plant's
        // sensor model (noise, bias, filter).
        let on_tool = ws.tcp.rotation.transpose() * -plant.sensor_force();
        sensor.store(&[on_tool.x, on_tool.y, on_tool.z, 0.0, 0.0, 0.0]);
        let measurement = RobotMeasurement {
            position: std::array::from_fn(|j| q[j]),
            torque: std::array::from_fn(|j| tau[j]),
            external_torque: std::array::from_fn(|j| tau[j]),
            ipo_position: ipo,
            // The robot's clock: Unix time, (s, ns).
            timestamp: {
                let ns = tactus_fri::socket::realtime_ns();
                ((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
            },
        };
        let m = session.next_message(&measurement);
        if !matches!(session.state(), SessionState::CommandingWait | SessionState::CommandingActive) {
            ipo = std::array::from_fn(|j| plant.q_commanded()[j]);
        }
        if states.last() != Some(&session.state()) {
            states.push(session.state());
            if session.state() == SessionState::CommandingActive && at_overlay.is_none() {
                at_overlay = Some(session.counters());
            }
            tracing::info!(state = ?session.state(), quality = ?session.quality(), "session");
        }
        out.clear();
        let _ = prost::Message::encode(&m, &mut out);
        let sent = bus::monotonic_ns();
        let sent_realtime = tactus_fri::socket::realtime_ns();
        if sent > deadline + period_ns / 2 {
            session.excuse_period();
            stalls += 1;
        }
        let _ = socket.send_to(&out, opts.client);
        deadline += period_ns;
        let mut taken = None;
        // Answers until the next message is due, looked for every 100 µs (a socket's
        // receive timeout counts in the kernel's ticks and would make the period ragged).
        loop {
            match tactus_fri::socket::recv_stamped(&socket, &mut buf) {
                Ok(r) => match tactus_fri::decode_command(&buf[..r.len]) {
                    Ok(answer) => {
                        // The round trip to the answer's arrival here (the kernel's stamp),
                        // not to this loop's next look at the socket.
                        if answer.header.reflected_sequence_counter == m.header.sequence_counter {
                            let arrived = r.kernel_ns.unwrap_or_else(tactus_fri::socket::realtime_ns);
                            rtt.record(arrived.saturating_sub(sent_realtime));
                        }
                        if let Some(p) = session.on_answer(&answer) {
                            taken = Some(p);
                        }
                    }
                    Err(e) => {
                        malformed += 1;
                        if malformed == 1 || malformed.is_multiple_of(1000) {
                            tracing::warn!(malformed, "a bad answer: {e}");
                        }
                    }
                },
                Err(_) => {
                    let now = bus::monotonic_ns();
                    if now >= deadline {
                        if now - deadline > period_ns / 2 {
                            session.excuse_period();
                            stalls += 1;
                        }
                        break;
                    }
                    std::thread::sleep(Duration::from_nanos((deadline - now).min(100_000)));
                }
            }
        }
        // The commanded positions through the servos: the rate that takes the set-point
        // there in one period.
        let mut omega = JointVector::zeros();
        if let Some(p) = taken {
            for j in 0..LBR_JOINTS {
                omega[j] = (p[j] - plant.q_commanded()[j]) / cfg.period;
            }
        }
        if let Some(t) = &mut trace {
            t.row(sim_time, &session, &plant, &mut ws, &cfg.robot.model);
        }
        plant.step(&omega, cfg.period);
        sim_time += cfg.period;
        // Whole periods overrun are skipped, not burst through.
        let now = bus::monotonic_ns();
        if now > deadline + period_ns {
            deadline += (now - deadline) / period_ns * period_ns;
        }
    }
    let c = session.counters();
    tracing::info!(?c, quality = ?session.quality(), rtt_p99_us = rtt.quantile(0.99) / 1000, "the robot stopped");
    if let Some(path) = report {
        let r = serde_json::json!({
            "states": states.iter().map(|s| format!("{s:?}")).collect::<Vec<_>>(),
            "state": format!("{:?}", session.state()),
            "quality": format!("{:?}", session.quality()),
            "last_end": session.last_end().map(|e| format!("{e:?}")),
            "sent": c.sent,
            "on_time": c.on_time,
            "unanswered": c.unanswered,
            "stale": c.stale,
            "commands_taken": c.commands_taken,
            "overlays_ended": c.overlays_ended,
            "excused": c.excused,
            "overlay": at_overlay.map(|a| serde_json::json!({
                "sent": c.sent - a.sent,
                "unanswered": c.unanswered - a.unanswered,
                "stale": c.stale - a.stale,
                "excused": c.excused - a.excused,
            })),
            "robot_stalls": stalls,
            "malformed_answers": malformed,
            "answer_us": rtt.quantiles_us(),
        });
        std::fs::write(path, format!("{r}\n")).map_err(|source| SimError::Output {
            what: "FRI report",
            path: path.to_owned(),
            source,
        })?;
    }
    Ok(())
}

/// One CSV row a period: the session and what the plant really did.
struct RobotTrace {
    out: std::io::BufWriter<std::fs::File>,
}

impl RobotTrace {
    fn create(path: &Path) -> Result<Self, SimError> {
        let output = |source| SimError::Output { what: "trace", path: path.to_owned(), source };
        let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(output)?);
        let mut header = String::from("sim_time_s,session_state,quality,fx_n,fy_n,fz_n,tcp_x_m,tcp_y_m,tcp_z_m");
        for j in 0..LBR_JOINTS {
            header += &format!(",q{j}_rad");
        }
        for j in 0..LBR_JOINTS {
            header += &format!(",q_set{j}_rad");
        }
        writeln!(out, "{header}").map_err(output)?;
        Ok(RobotTrace { out })
    }

    fn row(
        &mut self,
        t: f64,
        s: &RobotSession,
        plant: &Engine,
        ws: &mut KinematicsWorkspace,
        model: &tactus_core::RobotModel,
    ) {
        ws.compute_pose_and_jacobian(model, &plant.q());
        let (f, p) = (plant.true_force(), ws.tcp_position());
        let mut line =
            format!("{t},{},{},{},{},{},{},{},{}", s.state() as i32, s.quality() as i32, f.x, f.y, f.z, p.x, p.y, p.z);
        for j in 0..LBR_JOINTS {
            line += &format!(",{}", plant.q()[j]);
        }
        for j in 0..LBR_JOINTS {
            line += &format!(",{}", plant.q_commanded()[j]);
        }
        let _ = writeln!(self.out, "{line}");
    }
}
