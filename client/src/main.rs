//! `tactus`: the thin command-line client of the Tactus control stack.
#![recursion_limit = "256"]

mod crowd;
mod ctl;
mod demo;
mod model_cmd;
mod scope_cmd;
mod soak;
mod stack;
mod viewer;
mod watchers;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Exit codes, shared by every subcommand.
pub mod exit {
    /// Success.
    pub const OK: u8 = 0;
    /// A config, URDF or model could not be loaded.
    pub const CONFIG: u8 = 1;
    /// The command line is malformed (clap's own code for usage errors).
    pub const USAGE: u8 = 2;
    /// An argument's value is invalid (wrong joint count, not a number, NaN, ...).
    pub const BAD_VALUE: u8 = 3;
    /// The daemon rejected the request (the reason is printed).
    pub const REJECTED: u8 = 4;
    /// No daemon answered, or the bus could not be opened.
    pub const UNREACHABLE: u8 = 5;
    /// A soak found a real-time problem (each is printed).
    pub const SOAK_FAILED: u8 = 6;
    /// Interrupted by SIGINT or SIGTERM.
    pub const INTERRUPTED: u8 = 130;
}

#[derive(Debug, Parser)]
#[command(
    name = "tactus",
    version,
    about = "Tactus client: inspect robot models, set targets, watch the daemon",
    after_help = "Exit codes: 0 success; 1 config, URDF or model error; 2 malformed command line; 3 invalid argument value; 4 rejected by the daemon (reason printed); 5 no daemon answered; 6 a soak found a real-time problem; 130 interrupted."
)]
struct Cli {
    /// Instance name of the daemon to talk to.
    #[arg(long, global = true, default_value = "default")]
    instance: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect a robot model: load its config and URDF, print kinematics.
    #[command(subcommand)]
    Model(model_cmd::ModelCommand),
    /// Show the daemon's mode, target, errors, force, ‖τ‖, solver, latency and counters.
    Status {
        /// One JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Live view of the telemetry until Ctrl-C.
    Watch {
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Send a new trajectory; it starts from where the arm is.
    #[command(subcommand)]
    Move(ctl::MoveCommand),
    /// Change the pressing force.
    #[command(subcommand)]
    Force(ForceCommand),
    /// Hold the TCP where it is, with the current force.
    Hold,
    /// Stop controlling: zero command, mode idle.
    Stop,
    /// Zero the force sensor: averages its next readings in free space and subtracts them
    /// from every later one; refused in contact. Waits for the result.
    Tare,
    /// Run a scenario file of configs/scenarios/ on the running daemon.
    #[command(subcommand)]
    Scenario(ScenarioCommand),
    /// Record a run: `FILE.mcap` holds every tick (1 kHz at 1 kHz), the telemetry, the
    /// accepted set-points, the URDF and the config in force, for Foxglove and any MCAP
    /// reader; any other name gets telemetry as CSV, one row per sample.
    Record {
        /// Output file (`.mcap`: the full recording; otherwise CSV). Never overwritten.
        file: PathBuf,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
        /// MCAP: rate of the 3D channels (`/tf`, `/tcp`, `/target`, `/scene`), Hz.
        #[arg(long, default_value_t = 100.0)]
        visual_hz: f64,
    },
    /// Serve the run live over the Foxglove WebSocket protocol (read-only): the arm, the
    /// surface, the force arrows, every tick's figures.
    View {
        /// Address to bind (the view is read-only, yet keep it on localhost unless trusted).
        #[arg(long, default_value = "127.0.0.1")]
        host: String,
        /// Port (0: any free one, printed).
        #[arg(long, default_value_t = 8765)]
        port: u16,
        /// Rate of the 3D channels, Hz.
        #[arg(long, default_value_t = 50.0)]
        visual_hz: f64,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Draw a recording's channels to DIR/<name>.png (force, errors, ‖τ‖, joints against
    /// their limits, per-tick compute).
    Plot {
        /// An MCAP file `tactus record` or `tactus-sim reproduce --mcap` wrote.
        file: PathBuf,
        /// Output directory.
        dir: PathBuf,
    },
    /// Start tactus-sim and tactusd, run a moving set-point for a while, report the latency.
    ///
    /// Passes (exit 0) when the real-time thread allocated nothing, blocked only in its
    /// wait, every missed command is explained by a measured stall of the daemon or of the
    /// host, and the daemon ends running without a fault; otherwise exit 6 with the reasons.
    /// The children
    /// run on instance `soak-<pid>` unless `--instance` names one.
    Soak {
        /// Robot config.
        #[arg(long, default_value = "configs/planar4.toml")]
        config: PathBuf,
        /// Scenario whose set-point runs (a periodic path keeps going).
        #[arg(long, default_value = "configs/scenarios/planar-line.toml")]
        scenario: PathBuf,
        /// Length, s.
        #[arg(long, default_value_t = 60.0)]
        duration: f64,
        /// Plant rate, Hz (default: the config's [sim] rate_hz).
        #[arg(long)]
        rate: Option<f64>,
        /// Print the report as one JSON object.
        #[arg(long)]
        json: bool,
        /// Also write the JSON report to this file.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Leave the plant's loop and tactus-rt where the scheduler puts them (`--cpus
        /// any` to both) instead of their configs' placement (one CPU for both).
        #[arg(long)]
        unplaced: bool,
        /// Run N ordinary CPU hogs (SCHED_OTHER, unpinned) for the whole soak.
        #[arg(long, value_name = "N", default_value_t = 0)]
        load: usize,
        /// Length of the echo-floor run after the real one, s (default: the soak's
        /// duration, at most 30 s): the same plant against `tactusd --echo`.
        #[arg(long, value_name = "SECONDS")]
        floor_duration: Option<f64>,
        /// Skip the echo-floor run (the report's floor figures are then null).
        #[arg(long, conflicts_with = "floor_duration")]
        no_floor: bool,
        /// Also run the stack with N request clients (each sending set-points and status
        /// requests as fast as answers come) and N/2 telemetry subscribers beside it, for
        /// the same duration, and report that run beside the one without them.
        #[arg(long, value_name = "N", default_value_t = 0)]
        clients: usize,
        /// Also run the stack with `tactus view` serving a connected Foxglove protocol
        /// client and `tactus record` writing every tick, for the same duration, and report
        /// that run beside the one without them.
        #[arg(long)]
        view: bool,
    },
    /// Start tactus-sim and tactusd, run the iiwa circle, print a summary, shut down.
    ///
    /// The children run on instance `demo-<pid>` unless `--instance` names one.
    Demo {
        /// Robot config.
        #[arg(long, default_value = "configs/iiwa7.toml")]
        config: PathBuf,
        /// Scenario file, for the config's robot (default: the circle of the config's robot,
        /// `configs/scenarios/iiwa-circle.toml` for the iiwa 7, `iiwa14-circle.toml` for the
        /// iiwa 14).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
        /// Leave the plant's loop and tactus-rt where the scheduler puts them (`--cpus
        /// any` to both) instead of their configs' placement (one CPU for both).
        #[arg(long)]
        unplaced: bool,
        /// The plant's physics: `kinematic` (the config's) or `mujoco` (a tactus-sim built
        /// with the `mujoco` feature; the baseline stays the kinematic reproduction).
        #[arg(long)]
        engine: Option<String>,
    },
}

#[derive(Debug, Subcommand)]
enum ForceCommand {
    /// Press with NEWTONS along the surface normal (a negative force is sent and refused
    /// by the daemon: a surface can only be pushed).
    Set {
        /// Force, N.
        #[arg(allow_negative_numbers = true)]
        newtons: f64,
        /// Ramp from the current force over this many seconds.
        #[arg(long)]
        ramp: Option<f64>,
    },
}

#[derive(Debug, Subcommand)]
enum ScenarioCommand {
    /// Send the scenario's set-point and follow it for its duration.
    Run {
        /// Scenario file.
        file: PathBuf,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    // Output piped into `head` and the like: end quietly on a closed pipe, as Unix tools
    // do, instead of panicking in print! (Rust ignores SIGPIPE by default).
    // SAFETY: restoring a signal's default disposition before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let cli = Cli::parse();
    // iceoryx2's messages, and anything else worth an operator's attention, on stderr as
    // `tracing` warnings and errors; its notices stay out of the terminal.
    tactus_bus::init_cli_logging();
    let inst = cli.instance.as_str();
    let code = match cli.command {
        Command::Model(cmd) => model_cmd::run(cmd),
        Command::Status { json } => ctl::status(inst, json),
        Command::Watch { duration } => ctl::watch(inst, duration),
        Command::Move(cmd) => ctl::move_cmd(inst, cmd),
        Command::Force(ForceCommand::Set { newtons, ramp }) => ctl::force_set(inst, newtons, ramp),
        Command::Hold => ctl::simple(inst, tactus_core::wire::messages::RequestKind::Hold),
        Command::Stop => ctl::simple(inst, tactus_core::wire::messages::RequestKind::Stop),
        Command::Tare => ctl::tare(inst),
        Command::Scenario(ScenarioCommand::Run { file, json }) => ctl::scenario_run(inst, &file, json),
        Command::Record { file, duration, visual_hz } => {
            if file.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap")) {
                scope_cmd::record(inst, &file, duration, visual_hz)
            } else {
                ctl::record(inst, &file, duration)
            }
        }
        Command::View { host, port, visual_hz, duration } => scope_cmd::view(inst, &host, port, visual_hz, duration),
        Command::Plot { file, dir } => scope_cmd::plot(&file, &dir),
        Command::Soak {
            config,
            scenario,
            duration,
            rate,
            json,
            report,
            unplaced,
            load,
            floor_duration,
            no_floor,
            clients,
            view,
        } => {
            let own = format!("soak-{}", std::process::id());
            let instance = if inst == "default" { own.as_str() } else { inst };
            soak::run(&soak::SoakArgs {
                config: &config,
                scenario: &scenario,
                instance,
                duration,
                rate,
                json,
                report: report.as_deref(),
                unplaced,
                load,
                floor_duration: if no_floor { Some(0.0) } else { floor_duration },
                clients,
                view,
            })
        }
        Command::Demo { config, scenario, json, unplaced, engine } => {
            let own = format!("demo-{}", std::process::id());
            demo::run(
                &config,
                scenario.as_deref(),
                if inst == "default" { &own } else { inst },
                json,
                unplaced,
                engine.as_deref(),
            )
        }
    };
    ExitCode::from(code)
}
