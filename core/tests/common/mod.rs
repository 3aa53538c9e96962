//! Helpers shared by the core integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use tactus_core::config::RobotConfig;

/// Path of a file in the repository's `configs/` directory.
pub fn config_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs").join(name)
}

/// Loads a shipped robot config, failing the test with the error text.
pub fn robot(name: &str) -> RobotConfig {
    RobotConfig::load(&config_path(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}
pub mod qp_oracle;
pub mod setpoints;
