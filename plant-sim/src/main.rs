//! `tactus-sim`: the Tactus plant simulator and the paper's reproduction.

use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use tactus_core::config::scenario::EngineKind;
use tactus_core::control::controller::Variant;
use tactus_core::wire::messages::TickRecord;
use tactus_plant::report;
use tactus_plant::scenario::{run, run_traced, Run, Scenario};

#[derive(Debug, Parser)]
#[command(
    name = "tactus-sim",
    version,
    about = "Tactus plant simulator: arm kinematics, contact surface, force sensor",
    long_about = "Without a subcommand, runs the plant process: `tactus-sim --config FILE [--instance NAME] [--lockstep]` publishes the plant state over iceoryx2 every period and applies the daemon's commands until SIGINT or SIGTERM.",
    args_conflicts_with_subcommands = true,
    after_help = "Exit codes: 0 success; 1 scenario, config or bus error; 2 malformed command line; 4 a plot could not be written."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Robot config with a [sim] section (plant process).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Instance name, part of every service name.
    #[arg(long, default_value = "default")]
    instance: String,
    /// Simulated time: publish the next state as soon as the command arrives.
    #[arg(long)]
    lockstep: bool,
    /// Validate FILE (a robot config as tactus-sim reads it, or a scenario file), print
    /// every error (or that it is valid) and exit: 0 valid, 1 not.
    #[arg(long, value_name = "FILE", conflicts_with = "config")]
    check_config: Option<PathBuf>,
    /// State rate, Hz (overrides [sim] rate_hz).
    #[arg(long)]
    rate: Option<f64>,
    /// Where the plant's loop runs, overriding `[sim] cpus`: `last`, `any`, or CPU numbers
    /// (`1`, `0,2`).
    #[arg(long, value_name = "PLACEMENT")]
    cpus: Option<tactus_core::config::placement::CpuPlacement>,
    /// The plant's physics, overriding `[sim] engine`: `kinematic` or `mujoco` (a build
    /// with the `mujoco` feature).
    #[arg(long)]
    engine: Option<EngineKind>,

    /// Play the robot's end of KUKA's FRI to the client at ADDR:PORT (tactus-fri, or an
    /// FRI Client SDK app) instead of serving the instance over iceoryx2 (overrides
    /// `[sim] fri_robot`); the rate must be a whole send period of 1 to 10 ms.
    #[arg(long, value_name = "ADDR:PORT")]
    fri_robot: Option<std::net::SocketAddr>,
    /// With --fri-robot: start the joint-position overlay as soon as the session is ready
    /// (a robot application that calls its FRI overlay at once); else monitoring only.
    #[arg(long, requires = "fri_robot")]
    fri_command: bool,
    /// With --fri-robot: serve an ATI Net F/T sensor's RDT stream at ADDR:PORT (1 kHz
    /// records of the plant's sensor reading in the tool's frame, 1,000,000 counts per N).
    #[arg(long, value_name = "ADDR:PORT", requires = "fri_robot")]
    netft: Option<std::net::SocketAddr>,

    /// Write one CSV row per plant step to this file.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// At exit, write the round-trip distribution (p50 to p99.99, max) and the late,
    /// missing and host-stall counts to this file as JSON (with --fri-robot: the session's
    /// states, counters and the answers' round trip).
    #[arg(long)]
    latency_report: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the robustness matrix: the daemon's controller (guarded touch-down, learned
    /// stiffness) on the paper's points, circle and line from 2 cm above, against plants
    /// with stiff servos and every way a real surface is wrong; figures of the true force.
    Robustness {
        /// Directory holding the scenario files.
        #[arg(long, default_value = "configs/scenarios")]
        scenarios_dir: PathBuf,
        /// Print one JSON object per cell, one per line.
        #[arg(long)]
        json: bool,
        /// Run only these scenarios (repeatable; default: all four).
        #[arg(long = "scenario")]
        scenarios: Vec<String>,
        /// Run only the cells whose name contains this text (e.g. `rigid`, `delay`).
        #[arg(long)]
        cell: Option<String>,
        /// Run each cell at this many touch phases (the surface lowered by k/N of one
        /// period's approach at `contact_speed`, k = 0..N): where in the period the tool
        /// meets the surface decides the touch's force on a stiff one.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=100))]
        phases: u32,
        /// Override a [controller] setting of the robot configs for every cell, e.g. `--set
        /// contact_speed=0.00045` (TOML value syntax; repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Seconds every cell runs (a slower `contact_speed` touches later).
        #[arg(long, default_value_t = tactus_plant::robustness::DURATION)]
        duration: f64,
        /// The plants' physics: `kinematic` (the matrix of plant faults) or `mujoco` (the
        /// matrix of dynamics: tool stiffness, damping and mass, friction, servo stiffness).
        #[arg(long, default_value = "kinematic")]
        engine: EngineKind,
    },
    /// Run the paper's scenarios in-process and deterministically with rnn, noopt and jmpi,
    /// and print the figures beside the paper's.
    Reproduce {
        /// Scenario name (a file in the scenarios directory without `.toml`), a path to a
        /// scenario file, or `all`.
        #[arg(long, default_value = "all")]
        scenario: String,
        /// Directory holding the scenario files.
        #[arg(long, default_value = "configs/scenarios")]
        scenarios_dir: PathBuf,
        /// Print one JSON object per scenario and controller, one per line.
        #[arg(long)]
        json: bool,
        /// Write one PNG per scenario into this directory.
        #[arg(long)]
        plots: Option<PathBuf>,
        /// Write every scenario and controller run as DIR/<scenario>-<controller>.mcap: the
        /// same channels as `tactus record` (every tick, the URDF, the scenario), stamped
        /// with simulated time from the Unix epoch, so the files are the same every run.
        #[arg(long, value_name = "DIR")]
        mcap: Option<PathBuf>,
        /// Override a [controller] setting for every run, e.g. `--set mu=0` or
        /// `--set 'integrator="euler"'` (TOML value syntax; repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Override a [plant] setting for every scenario, e.g. `--plant servo_stiffness=2e4`
        /// or `--plant rigid=true` (TOML value syntax; repeatable): the plant wrong the way
        /// a real one is.
        #[arg(long = "plant", value_name = "KEY=VALUE")]
        plant: Vec<String>,
        /// The plants' physics, over every scenario's `[plant] engine`: `kinematic` or
        /// `mujoco` (which needs `servo_stiffness`: give it with `--plant`).
        #[arg(long)]
        engine: Option<EngineKind>,
    },
}

fn scenario_files(name: &str, dir: &Path) -> Result<Vec<PathBuf>, String> {
    if name == "all" {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| format!("cannot read scenarios directory {}: {e}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(format!("no scenario files in {}", dir.display()));
        }
        return Ok(files);
    }
    let as_path = PathBuf::from(name);
    if as_path.is_file() {
        return Ok(vec![as_path]);
    }
    let in_dir = dir.join(format!("{name}.toml"));
    if in_dir.is_file() {
        Ok(vec![in_dir])
    } else {
        Err(format!("no scenario `{name}`: neither a file nor {}", in_dir.display()))
    }
}

fn overrides(flag: &str, set: &[String]) -> Result<toml::Table, String> {
    let mut table = toml::Table::new();
    for item in set {
        let parsed: toml::Table = toml::from_str(item).map_err(|e| format!("--{flag} {item}: {e}"))?;
        table.extend(parsed);
    }
    Ok(table)
}

/// Where `reproduce` writes besides its table.
struct ReproduceOutputs<'a> {
    plots: Option<&'a Path>,
    mcap: Option<&'a Path>,
}

/// The description `tactus record` gets from a daemon, for a scenario's run.
fn scenario_description(scenario: &Scenario) -> String {
    let robot = &scenario.robot;
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    let description = tactus_core::wire::description::Description {
        schema: tactus_core::wire::messages::SCHEMA_VERSION,
        instance: format!("reproduce:{}", scenario.name),
        config_generation: 0,
        config: read(&scenario.path),
        urdf_path: robot.urdf_path.display().to_string(),
        urdf: read(&robot.urdf_path),
        base_link: robot.model.base_link.clone(),
        tip_link: robot.model.tip_link.clone(),
        dof: robot.model.dof(),
        period_s: scenario.period,
    };
    serde_json::to_string(&description).unwrap_or_default()
}

/// Writes `dir/<scenario>-<variant>.mcap` for each run: its own ticks through every channel,
/// and the other controllers' ticks of the same scenario on `/tactus/compare/<variant>/tick`
/// (so one file plots ‖τ‖ with and without optimisation).
fn write_recordings(scenario: &Scenario, runs: &[(Variant, Vec<TickRecord>)], dir: &Path) -> Result<(), String> {
    use tactus_core::wire::messages::{AcceptedOrder, RequestKind, WireSetpoint};
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let period_ns = (scenario.period * 1e9).round() as u64;
    let setpoint = WireSetpoint::encode(&scenario.setpoint);
    for (variant, records) in runs {
        let file = dir.join(format!("{}-{}.mcap", scenario.name, variant.name()));
        let named = |e: tactus_scope::ScopeError| format!("{}: {e}", file.display());
        // A reproduction's outputs are made afresh each run, as its plots are.
        let _ = std::fs::remove_file(&file);
        let mut recording = tactus_scope::Recording::create(&file, 100.0).map_err(named)?;
        recording.describe(&scenario_description(scenario), 0).map_err(named)?;
        let order = AcceptedOrder {
            schema: tactus_core::wire::messages::SCHEMA_VERSION,
            kind: RequestKind::Move.code(),
            generation: 1,
            time: 0.0,
            stamp_ns: 0,
            has_requested: 1,
            has_resolved: 0,
            requested: setpoint,
            resolved: setpoint,
        };
        recording.channels.order(&order, 0);
        for r in records {
            recording.channels.tick(r, r.state_seq * period_ns);
        }
        for (other, other_records) in runs.iter().filter(|(v, _)| v != variant) {
            for r in other_records {
                recording.channels.compare_tick(other.name(), r, r.state_seq * period_ns).map_err(named)?;
            }
        }
        recording.close().map_err(named)?;
        eprintln!("wrote {}", file.display());
    }
    Ok(())
}

fn reproduce(
    name: &str,
    dir: &Path,
    json: bool,
    outputs: ReproduceOutputs,
    set: &[String],
    plant: &[String],
    engine: Option<EngineKind>,
) -> u8 {
    let plant = match overrides("plant", plant) {
        Ok(mut t) => {
            if let Some(e) = engine {
                t.insert("engine".into(), toml::Value::String(e.name().into()));
            }
            t
        }
        Err(e) => {
            eprintln!("error: {e}");
            return 1;
        }
    };
    let overrides = match overrides("set", set) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return 1;
        }
    };
    let files = match scenario_files(name, dir) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return 1;
        }
    };
    for file in files {
        let scenario = match Scenario::load_overridden(&file, &overrides, &plant) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("error: {e}");
                return 1;
            }
        };
        let mut runs: Vec<Run> = Vec::new();
        let mut recorded: Vec<(Variant, Vec<TickRecord>)> = Vec::new();
        for &v in &scenario.controllers {
            let mut records = Vec::new();
            let result = match outputs.mcap {
                Some(_) => run_traced(&scenario, v, &mut |r| records.push(*r)),
                None => run(&scenario, v),
            };
            match result {
                Ok(r) => runs.push(r),
                Err(e) => {
                    eprintln!("error: {e}");
                    return 1;
                }
            }
            recorded.push((v, records));
        }
        if let Some(mcap_dir) = outputs.mcap {
            if let Err(e) = write_recordings(&scenario, &recorded, mcap_dir) {
                eprintln!("error: {e}");
                return 4;
            }
        }
        if json {
            for r in &runs {
                println!("{}", report::json(&r.metrics, &runs));
            }
        } else {
            print!("{}", report::table(&scenario, &runs));
        }
        if let Some(dir) = outputs.plots {
            match report::plot(&scenario, &runs, dir) {
                Ok(path) => eprintln!("wrote {}", path.display()),
                Err(e) => {
                    eprintln!("error: plot for {}: {e}", scenario.name);
                    return 4;
                }
            }
        }
    }
    0
}

/// The plant process (no subcommand), with `cli`'s options.
fn plant_process(config: &Path, cli: &Cli) -> u8 {
    tactus_bus::install_termination_handlers();
    let outputs =
        tactus_plant::process::Outputs { trace: cli.trace.as_deref(), latency_report: cli.latency_report.as_deref() };
    let cfg = match tactus_plant::config::SimConfig::load_on(config, cli.rate, cli.engine) {
        Ok(mut c) => {
            if let Some(cpus) = &cli.cpus {
                c.cpus = cpus.clone();
            }
            c
        }
        Err(e) => {
            tracing::error!("{e}");
            return 1;
        }
    };
    let result = match cli.fri_robot.or(cfg.fri_robot) {
        Some(client) => {
            let opts =
                tactus_plant::fri_robot::FriRobotOptions { client, overlay_at_once: cli.fri_command, netft: cli.netft };
            tactus_plant::fri_robot::run(&cfg, opts, outputs.trace, outputs.latency_report)
        }
        None => tactus_plant::process::run(&cfg, &cli.instance, cli.lockstep, outputs),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            tracing::error!("{e}");
            1
        }
    }
}

/// `--check-config FILE`: a scenario file (it has a `setpoint`) or a robot config.
fn check_config(path: &Path) -> u8 {
    let is_scenario = tactus_core::config::file::ConfigFile::read(path).is_ok_and(|f| f.table.contains_key("setpoint"));
    let errors = if is_scenario {
        Scenario::load(path).err().map(|e| vec![e]).unwrap_or_default()
    } else {
        tactus_plant::config::SimConfig::check(path, None).err().unwrap_or_default()
    };
    if errors.is_empty() {
        println!("{}: valid", path.display());
        return 0;
    }
    for e in &errors {
        eprintln!("error: {e}");
    }
    1
}

fn main() -> ExitCode {
    // Output piped into `head` and the like: end quietly on a closed pipe, as Unix tools
    // do, instead of panicking in print! (Rust ignores SIGPIPE by default).
    // SAFETY: restoring a signal's default disposition before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let cli = Cli::parse();
    tactus_bus::init_logging();
    let code = match cli.command {
        Some(Command::Robustness { scenarios_dir, json, scenarios, cell, phases, set, duration, engine }) => {
            match overrides("set", &set).map_err(|e| e.to_string()).and_then(|set| {
                tactus_plant::robustness::matrix(
                    &scenarios_dir,
                    &scenarios,
                    cell.as_deref(),
                    phases as usize,
                    &set,
                    duration,
                    engine,
                )
                .map_err(|e| e.to_string())
            }) {
                Ok(cells) => {
                    if json {
                        for c in &cells {
                            let mut v = serde_json::to_value(c).unwrap_or_default();
                            v["targets_missed"] = serde_json::json!(tactus_plant::robustness::targets_missed(c));
                            println!("{v}");
                        }
                    } else {
                        print!("{}", tactus_plant::robustness::table(&cells));
                    }
                    0
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    1
                }
            }
        }
        Some(Command::Reproduce { scenario, scenarios_dir, json, plots, mcap, set, plant, engine }) => {
            let outputs = ReproduceOutputs { plots: plots.as_deref(), mcap: mcap.as_deref() };
            reproduce(&scenario, &scenarios_dir, json, outputs, &set, &plant, engine)
        }
        None if cli.check_config.is_some() => check_config(cli.check_config.as_deref().unwrap_or(Path::new(""))),
        None => match &cli.config {
            Some(config) => plant_process(config, &cli),
            None => {
                eprintln!("error: give --config FILE to run the plant, or a subcommand (see --help)");
                2
            }
        },
    };
    ExitCode::from(code)
}
