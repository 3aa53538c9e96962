//! `tactus-bridge`: one per host, beside tactusd. It serves every local instance (or the
//! configured ones) on a zenoh network: telemetry, the per-tick trace and accepted
//! orders as puts; status, config and URDF as queries; set-points from listed peers
//! (certificate common names) as queries answered with the daemon's verdict; and a few
//! ROS 2 topics under rmw_zenoh's conventions. The real-time loop stays local: the
//! bridge is a client of the supervisor's services only.
//!
//! `tactus-bridge router --zenoh-config FILE` runs a zenoh router from zenoh's own config
//! (access control, TLS) for a host without `zenohd`.

mod serve;

use clap::{Parser, Subcommand};
use serde_json::json;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tactus_bridge_wire::config::BridgeConfig;
use tactus_bridge_wire::keys;
use zenoh::Wait;

/// Exit codes.
mod exit {
    /// Success.
    pub const OK: u8 = 0;
    /// The config (bridge or zenoh) could not be loaded.
    pub const CONFIG: u8 = 1;
    /// zenoh could not start (endpoint taken, certificate unreadable, ...).
    pub const NETWORK: u8 = 3;
}

#[derive(Debug, Parser)]
#[command(
    name = "tactus-bridge",
    version,
    about = "A host's Tactus instances on a zenoh network",
    after_help = "Exit codes: 0 success; 1 config error; 2 malformed command line; 3 zenoh could not start."
)]
struct Cli {
    /// Bridge config (TOML; see configs/bridge.toml).
    #[arg(long, default_value = "configs/bridge.toml")]
    config: PathBuf,
    /// Validate the config (and the zenoh config it names), print it, exit.
    #[arg(long)]
    check_config: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a zenoh router from zenoh's own config file (json5: listen endpoints, TLS,
    /// access control), until SIGINT/SIGTERM.
    Router {
        /// zenoh config file (its `mode` is set to `router`).
        #[arg(long)]
        zenoh_config: PathBuf,
    },
}

fn zenoh_config(path: Option<&std::path::Path>) -> Result<zenoh::Config, String> {
    match path {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| format!("zenoh config {}: {e}", p.display())),
        None => Ok(zenoh::Config::default()),
    }
}

fn router(path: &std::path::Path) -> u8 {
    let mut config = match zenoh_config(Some(path)) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::CONFIG;
        }
    };
    if let Err(e) = config.insert_json5("mode", "\"router\"") {
        eprintln!("error: zenoh config {}: {e}", path.display());
        return exit::CONFIG;
    }
    let session = match zenoh::open(config).wait() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: the zenoh router cannot start: {e}");
            return exit::NETWORK;
        }
    };
    tracing::info!(zid = %session.zid(), config = %path.display(), "zenoh router up");
    tactus_bus::install_termination_handlers();
    while !tactus_bus::termination_requested() {
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = session.close().wait();
    exit::OK
}

/// Local instances with a request service, from iceoryx2's list of services.
fn local_instances() -> BTreeSet<String> {
    use iceoryx2::prelude::*;
    let prefix = format!("tactus/v{}/", tactus_core::wire::messages::SCHEMA_VERSION);
    let mut found = BTreeSet::new();
    let _ = iceoryx2::service::ipc::Service::list(tactus_bus::domain(), |s| {
        if let Some(instance) =
            s.static_details.name().as_str().strip_prefix(&prefix).and_then(|r| r.strip_suffix("/control/requests"))
        {
            found.insert(instance.to_owned());
        }
        CallbackProgression::Continue
    });
    found
}

/// An instance's two threads.
struct Served {
    threads: Vec<std::thread::JoinHandle<()>>,
}

fn serve(
    session: &zenoh::Session,
    cfg: &Arc<BridgeConfig>,
    instance: &str,
    node_id: u32,
    stop: &Arc<AtomicBool>,
) -> Served {
    let described = serve::SharedDescription::default();
    let spawn = |name: &str, f: Box<dyn FnOnce() -> Result<(), String> + Send>| {
        let instance = instance.to_owned();
        std::thread::Builder::new()
            .name(name.to_owned())
            .spawn(move || {
                if let Err(e) = f() {
                    tracing::error!(instance, "{e}");
                }
            })
            .ok()
    };
    let (s, c, i, d, st) = (session.clone(), cfg.clone(), instance.to_owned(), described.clone(), stop.clone());
    let publisher = spawn("bridge-publish", Box::new(move || serve::publish(s, c, i, node_id, d, st)));
    let (s, c, i, d, st) = (session.clone(), cfg.clone(), instance.to_owned(), described, stop.clone());
    let answerer = spawn("bridge-answer", Box::new(move || serve::answer_queries(s, c, i, d, st)));
    Served { threads: publisher.into_iter().chain(answerer).collect() }
}

fn run(cfg: BridgeConfig) -> u8 {
    // First, so that zenoh's runtime threads (started by open) inherit it: they and the
    // JSON encoding at 1 kHz keep off the loop's CPU.
    if let Err(e) = tactus_bus::realtime::keep_off_the_realtime_cpu() {
        tracing::warn!("cannot keep off the real-time CPU: {e}");
    }
    let zc = match zenoh_config(cfg.zenoh_config.as_deref()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::CONFIG;
        }
    };
    // With the shipped config zenoh's open waits until the router answers: say so first.
    tracing::info!(
        config = %cfg.zenoh_config.as_deref().map_or("zenoh's defaults".into(), |p| p.display().to_string()),
        "opening the zenoh session (a client waits here for its router; RUST_LOG=zenoh=debug says why a connection fails)"
    );
    let session = match zenoh::open(zc).wait() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: zenoh cannot start: {e}");
            return exit::NETWORK;
        }
    };
    tactus_bus::install_termination_handlers();
    let cfg = Arc::new(cfg);
    let stop = Arc::new(AtomicBool::new(false));
    let bridge_q = match session.declare_queryable(keys::bridge_key(&cfg.host)).wait() {
        Ok(q) => q,
        Err(e) => {
            eprintln!("error: zenoh: {e}");
            return exit::NETWORK;
        }
    };
    tracing::info!(zid = %session.zid(), host = cfg.host, commands = ?cfg.remote.command, "tactus-bridge up");
    let mut served: Vec<(String, Served)> = Vec::new();
    let mut looked = Instant::now() - Duration::from_secs(10);
    while !tactus_bus::termination_requested() {
        if looked.elapsed() >= Duration::from_secs(1) {
            looked = Instant::now();
            let wanted: BTreeSet<String> =
                if cfg.instances.is_empty() { local_instances() } else { cfg.instances.iter().cloned().collect() };
            for instance in wanted {
                if !served.iter().any(|(i, _)| *i == instance) {
                    tracing::info!(instance, "serving instance");
                    let s = serve(&session, &cfg, &instance, served.len() as u32 + 1, &stop);
                    served.push((instance, s));
                }
            }
        }
        while let Ok(Some(q)) = bridge_q.try_recv() {
            let instances: Vec<&str> = served.iter().map(|(i, _)| i.as_str()).collect();
            let v = json!({
                "schema": keys::schema::BRIDGE, "version": env!("CARGO_PKG_VERSION"), "host": cfg.host,
                "instances": instances, "wire_schema": tactus_core::wire::messages::SCHEMA_VERSION,
                "trace": cfg.trace, "telemetry_hz": cfg.telemetry_hz, "commands": !cfg.remote.command.is_empty(),
                "ros2": { "enabled": cfg.ros2.enabled, "domain_id": cfg.ros2.domain_id, "rate_hz": cfg.ros2.rate_hz },
            });
            let _ = q.reply(q.key_expr().clone(), v.to_string()).wait();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    tracing::info!("stopping");
    stop.store(true, Ordering::Relaxed);
    for (_, s) in served {
        for t in s.threads {
            let _ = t.join();
        }
    }
    let _ = session.close().wait();
    exit::OK
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tactus_bus::init_logging();
    if let Some(Command::Router { zenoh_config }) = &cli.command {
        return ExitCode::from(router(zenoh_config));
    }
    let cfg = match BridgeConfig::read(&cli.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(exit::CONFIG);
        }
    };
    if cli.check_config {
        if let Err(e) = zenoh_config(cfg.zenoh_config.as_deref()) {
            eprintln!("error: {e}");
            return ExitCode::from(exit::CONFIG);
        }
        println!("{cfg:#?}");
        return ExitCode::from(exit::OK);
    }
    ExitCode::from(run(cfg))
}
