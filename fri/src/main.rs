//! `tactus-fri`: a KUKA LBR iiwa behind FRI takes the plant's place on an instance.
//!
//! Per monitoring message from the robot: the plant state goes to tactusd (the same
//! `PlantState` board and event tactus-sim writes, so tactusd does not change), tactusd's
//! command is awaited at most `[fri] answer_wait_us`, and the answer goes back to the
//! robot at once: the last position plus ω·T, held to the joints' limits, or the last
//! position when tactusd is late or gone. The loop's one wait is the socket's receive; a
//! robot silent for 100 ms is a lost session (logged; tactusd, getting no state, faults
//! `plant-silent`).

use clap::Parser;
use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use tactus_bus as bus;
use tactus_bus::plant_end::BoardRelease;
use tactus_core::wire::messages::ServiceNames;
use tactus_fri::config::{Force, FriConfig};
use tactus_fri::relay::{Refusal, Relay};
use tactus_fri::{socket, MAX_MESSAGE_BYTES};

/// Counts the loop's allocations for the report: none in a steady session (the decoder and
/// the answer reuse their buffers; `fri/tests/relay.rs` proves the same in-process).
#[global_allocator]
static ALLOCATOR: tactus_core::alloc_counter::CountingAllocator = tactus_core::alloc_counter::CountingAllocator;

#[derive(Debug, Parser)]
#[command(
    name = "tactus-fri",
    version,
    about = "KUKA LBR iiwa over FRI as the plant of a Tactus instance",
    after_help = "Exit codes: 0 stopped by SIGINT/SIGTERM; 1 config, socket or bus error; 2 malformed command line."
)]
struct Cli {
    /// Robot config with an [fri] section.
    #[arg(long)]
    config: PathBuf,
    /// Instance name, part of every service name.
    #[arg(long, default_value = "default")]
    instance: String,
    /// Where the robot's datagrams arrive (overrides [fri] listen).
    #[arg(long, value_name = "ADDR:PORT")]
    listen: Option<String>,
    /// The controller's address (overrides [fri] robot).
    #[arg(long, value_name = "ADDR")]
    robot: Option<String>,
    /// Validate the config, print every error (or that it is valid) and exit.
    #[arg(long)]
    check_config: bool,
    /// At exit, write the counters and the answer's latency (datagram in to answer out)
    /// to this file as JSON.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
}

/// A log line for the first of a kind of refusal and every 1000th after it.
fn log_refusal(r: &Refusal, count: u64) {
    if count == 1 || count.is_multiple_of(1000) {
        match r {
            Refusal::Foreign(from) => {
                tracing::warn!(count, %from, "dropped a datagram from an address not the robot's")
            }
            Refusal::Malformed(e) => tracing::warn!(count, "dropped a datagram: {e}"),
            Refusal::Stale(got, last) => {
                tracing::warn!(count, got, last, "dropped a monitoring message older than the last (reordered)")
            }
        }
    }
}

fn run(cli: &Cli, cfg: FriConfig) -> Result<(), String> {
    let names = ServiceNames::for_instance(&cli.instance).map_err(|e| e.to_string())?;
    let socket = UdpSocket::bind(cfg.listen).map_err(|e| format!("cannot listen on {}: {e}", cfg.listen))?;
    if let Err(e) = socket::enable_timestamps(&socket) {
        tracing::warn!("no kernel receive stamps ({e}): latencies count from our wake-up");
    }
    socket.set_read_timeout(Some(Duration::from_millis(100))).map_err(|e| format!("socket timeout: {e}"))?;
    let mut plant = bus::PlantEnd::open("tactus-fri", &cli.instance, &names).map_err(|e| e.to_string())?;
    bus::realtime::make_loop_real_time("FRI loop", cfg.priority, &cfg.cpus);
    tracing::info!(
        instance = %cli.instance,
        listen = %cfg.listen,
        robot = %cfg.robot_address,
        send_period_ms = cfg.send_period_ms,
        "waiting for the robot"
    );
    let (period_ms, wait_ns) = (cfg.send_period_ms, cfg.answer_wait_ns);
    let mut netft = match cfg.force {
        Force::Netft(n) => {
            let c = tactus_fri::netft::NetFtClient::open(n.sensor, n.calibration, n.max_age_ns)
                .map_err(|e| format!("the Net F/T sensor at {}: {e}", n.sensor))?;
            tracing::info!(sensor = %n.sensor, "asked the Net F/T sensor to stream");
            Some(c)
        }
        Force::ExternalTorque => None,
    };
    let mut relay = Relay::new(cfg, bus::monotonic_ns());
    let mut buf = [0u8; MAX_MESSAGE_BYTES + 1];
    let mut out = Vec::with_capacity(MAX_MESSAGE_BYTES);
    let mut session = relay.session();
    let mut connected = false;
    let mut next_summary = bus::monotonic_ns() + 10_000_000_000;
    // The newest command's (epoch, seq) by the last message, and messages since it changed
    // (see `PlantEnd::release_command_board`).
    let (mut last_command, mut without_command) = ((0u64, 0u64), 0u32);
    let (mut loop_allocations, mut loop_messages) = (0u64, 0u64);
    while !bus::termination_requested() {
        let (n, from, kernel_ns) = match socket::recv_stamped(&socket, &mut buf) {
            Ok(r) => (r.len, r.from, r.kernel_ns),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                if connected {
                    connected = false;
                    tracing::warn!(seq = relay.seq(), "the robot fell silent (100 ms): no states for tactusd");
                }
                continue;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(format!("receive: {e}")),
        };
        let arrived = bus::monotonic_ns();
        // How long the datagram waited for us (the kernel's stamp to now), and so when it
        // arrived on our monotonic clock.
        let waited = kernel_ns.map_or(0, |k| socket::realtime_ns().saturating_sub(k));
        relay.woke_after(waited);
        let arrived_at = arrived.saturating_sub(waited);
        let allocations_before = tactus_core::alloc_counter::thread_allocations();
        if let Some(sensor) = &mut netft {
            sensor.poll();
            // The sample as it stood when the robot's datagram arrived here.
            relay.set_sensor_sample(sensor.sample(kernel_ns.unwrap_or_else(socket::realtime_ns)));
        }
        let taken = match relay.take(&buf[..n], from, arrived) {
            Ok(t) => t,
            Err(r) => {
                let c = relay.counters();
                let count = match r {
                    Refusal::Foreign(_) => c.foreign,
                    Refusal::Malformed(_) => c.malformed,
                    Refusal::Stale(..) => c.stale,
                };
                log_refusal(&r, count);
                continue;
            }
        };
        // Set-up work in this period (a look for tactusd's board, a log line): its
        // allocations are not the loop's.
        let mut setting_up = false;
        if !connected {
            setting_up = true;
            connected = true;
            tracing::info!(%from, sessions = relay.counters().sessions, "the robot speaks");
        }
        let mut command = None;
        match taken.state {
            Some(state) => {
                plant.publish(state);
                setting_up |= plant.look_for_command_board(arrived);
                if taken.commanding {
                    let deadline = arrived_at + wait_ns;
                    loop {
                        let c = plant.command().filter(|c| c.answers_seq == state.seq);
                        if c.is_some() || bus::monotonic_ns() >= deadline {
                            command = c;
                            break;
                        }
                        let _ = plant.wait_until(deadline);
                    }
                }
            }
            None if taken.send_period_ms.is_some_and(|p| p != period_ms) => {
                let mismatches = relay.counters().period_mismatch;
                if mismatches == 1 || mismatches.is_multiple_of(1000) {
                    setting_up = true;
                    tracing::error!(
                        robot_ms = taken.send_period_ms,
                        config_ms = period_ms,
                        mismatches,
                        "the robot's send period is not [fri] send_period_ms: answering holding, no states for tactusd"
                    );
                }
            }
            // IDLE, or a message without the robot's measurements: nothing for tactusd.
            None => {}
        }
        // tactusd's newest command, read once: a daemon whose command has not changed for
        // ten messages has its board released (it may have died).
        let newest = plant.command().map(|c| (c.epoch, c.seq));
        let same_daemon = newest.is_some_and(|(epoch, _)| epoch == last_command.0);
        match newest {
            Some(id) if id != last_command => (last_command, without_command) = (id, 0),
            Some(_) => {
                without_command += 1;
                // Released again every ten messages while nothing new comes: a board
                // opened again after the release may be a hung or dead daemon's.
                if without_command == 10 {
                    setting_up = true;
                    plant.release_command_board(relay.seq(), BoardRelease::Silent);
                    tracing::warn!(seq = relay.seq(), "tactusd fell silent: answering holding");
                } else if without_command.is_multiple_of(10) {
                    setting_up = true;
                    plant.release_command_board(relay.seq(), BoardRelease::Unused);
                }
            }
            None => {}
        }
        match relay.answer(&taken, command.as_ref()) {
            Ok(answer) => {
                out.clear();
                if prost::Message::encode(answer, &mut out).is_ok() {
                    if let Err(e) = socket.send_to(&out, from) {
                        tracing::warn!("send: {e}");
                    }
                }
                relay.answered_after(bus::monotonic_ns().saturating_sub(arrived_at));
            }
            Err(why) => tracing::debug!(?why, "no answer"),
        }
        if relay.session() != session {
            setting_up = true;
            let (state, quality) = relay.session();
            tracing::info!(?state, ?quality, seq = relay.seq(), "session");
            session = (state, quality);
        }
        if arrived >= next_summary {
            setting_up = true;
            next_summary = arrived + 10_000_000_000;
            summary(&relay, "running");
        }
        // The steady loop's allocations: after the first 100 messages (the log's buffers),
        // in periods without set-up work, while one daemon run answers (iceoryx2 connects
        // our notifier to a new daemon's listener on the first notification after it
        // starts, and allocates then).
        if relay.counters().messages > 100 && !setting_up && same_daemon {
            let allocations = tactus_core::alloc_counter::thread_allocations() - allocations_before;
            loop_messages += 1;
            if allocations > 0 {
                loop_allocations += allocations;
                let (state, _) = relay.session();
                tracing::warn!(
                    allocations,
                    seq = relay.seq(),
                    ?state,
                    holds = relay.client_counters().holds,
                    "the loop allocated"
                );
            }
        }
    }
    summary(&relay, "stopped");
    if let Some(sensor) = &netft {
        sensor.stop();
        tracing::info!(counters = ?sensor.counters(), "the Net F/T sensor");
    }
    let latency = relay.latency();
    if let Some(path) = &cli.report {
        let (c, a) = (relay.counters(), relay.client_counters());
        let (state, quality) = relay.session();
        let report = serde_json::json!({
            "session_state": format!("{state:?}"),
            "quality": format!("{quality:?}"),
            "messages": c.messages,
            "sessions": c.sessions,
            "foreign": c.foreign,
            "malformed": c.malformed,
            "stale": c.stale,
            "period_mismatch": c.period_mismatch,
            "force_missing": c.force_missing,
            "late_answers": c.late_answers,
            "host_stalls": c.host_stalls,
            "holds_begun": c.holds_begun,
            "answers": a.answers,
            "holds": a.holds,
            "limited": a.limited,
            "loop_messages": loop_messages,
            "loop_allocations": loop_allocations,
            "answer_us": latency.quantiles_us(),
            "netft": netft.as_ref().map(|s| {
                let n = s.counters();
                serde_json::json!({
                    "records": n.records, "malformed": n.malformed, "reordered": n.reordered,
                    "status_errors": n.status_errors, "stale": n.stale, "requests": n.requests,
                })
            }),
            "wake_us": relay.wake().quantiles_us(),
        });
        std::fs::write(path, format!("{report}\n")).map_err(|e| format!("report {}: {e}", path.display()))?;
    }
    Ok(())
}

fn summary(relay: &Relay, what: &str) {
    let (c, a, latency) = (relay.counters(), relay.client_counters(), relay.latency());
    let (state, quality) = relay.session();
    tracing::info!(
        ?state,
        ?quality,
        messages = c.messages,
        answers = a.answers,
        holds = a.holds,
        limited = a.limited,
        late_answers = c.late_answers,
        host_stalls = c.host_stalls,
        foreign = c.foreign,
        malformed = c.malformed,
        stale = c.stale,
        period_mismatch = c.period_mismatch,
        sessions = c.sessions,
        answer_p99_us = latency.quantile(0.99) / 1000,
        answer_max_us = latency.max / 1000,
        "{what}"
    );
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    bus::init_logging();
    bus::install_termination_handlers();
    let cfg = match FriConfig::check(&cli.config, cli.listen.as_deref(), cli.robot.as_deref()) {
        Ok(c) => c,
        Err(errors) => {
            for e in &errors {
                if cli.check_config {
                    eprintln!("error: {e}");
                } else {
                    tracing::error!("{e}");
                }
            }
            return ExitCode::from(1);
        }
    };
    if cli.check_config {
        println!("{}: valid", cli.config.display());
        return ExitCode::SUCCESS;
    }
    match run(&cli, cfg) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::from(1)
        }
    }
}
