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

/// The paper's controller settings: the force law from the first tick, kf fixed, no sensor
/// filter (the torque-rate rows of eq. 18 as printed, with Fd).
#[allow(dead_code)]
pub fn paper_settings() -> tactus_core::controller::ControllerSettings {
    use tactus_core::contact::{StiffnessMode, TouchDown};
    use tactus_core::controller::ControllerSection;
    let section = ControllerSection {
        touch_down: TouchDown::ForceLaw,
        stiffness_mode: StiffnessMode::Fixed,
        force_filter: 0.0,
        step_feedforward: false,
        polish: false,
        max_self_motion_rate: 0.0,
        limit_margin: 0.0,
        limit_avoidance_gain: 0.0,
        torque_margin: 0.0,
        force_integral_gain: 0.0,
        joint_reference: tactus_core::controller::JointReference::Measured,
        ..ControllerSection::default()
    };
    section.validate(std::path::Path::new("<paper>")).expect("valid")
}
