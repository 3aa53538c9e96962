//! `tactus`: the thin command-line client of the Tactus control stack.

mod model_cmd;

use clap::{Parser, Subcommand};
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
}

#[derive(Debug, Parser)]
#[command(
    name = "tactus",
    version,
    about = "Tactus client: inspect robot models, set targets, watch the daemon",
    after_help = "Exit codes: 0 success; 1 config, URDF or model error; 2 malformed command line; 3 invalid argument value."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect a robot model: load its config and URDF, print kinematics.
    #[command(subcommand)]
    Model(model_cmd::ModelCommand),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let code = match cli.command {
        Command::Model(cmd) => model_cmd::run(cmd),
    };
    ExitCode::from(code)
}
