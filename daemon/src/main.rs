//! `tactusd`: the Tactus real-time control daemon.
//!
//! This build validates its configuration and exits: the real-time loop over iceoryx2
//! is not part of it yet (see the README's status section).

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use tactus_core::config::RobotConfig;

#[derive(Debug, Parser)]
#[command(name = "tactusd", version, about = "Tactus real-time position-force control daemon")]
struct Args {
    /// Robot and controller config file (TOML), e.g. configs/iiwa7.toml.
    #[arg(long)]
    config: PathBuf,
    /// Instance name, part of every service name.
    #[arg(long, default_value = "default")]
    instance: String,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt().with_env_filter(tracing_subscriber::EnvFilter::from_default_env()).init();
    let args = Args::parse();
    match RobotConfig::load(&args.config) {
        Ok(cfg) => {
            for w in &cfg.warnings {
                tracing::warn!("{w}");
            }
            tracing::error!(instance = %args.instance, robot = %cfg.model.name, "config valid, but this build has no real-time loop yet");
            ExitCode::from(70)
        }
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::from(1)
        }
    }
}
