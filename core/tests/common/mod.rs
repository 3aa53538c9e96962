//! Helpers shared by the core integration tests.
#![allow(dead_code)]

use nalgebra::Vector3;
use std::path::PathBuf;
use tactus_core::control::robot::RobotConfig;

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
pub fn paper_settings() -> tactus_core::control::controller::ControllerSettings {
    use tactus_core::control::contact::{StiffnessMode, TouchDown};
    let section = tactus_core::control::controller::ControllerSettings {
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
        joint_reference: tactus_core::control::controller::JointReference::Measured,
        ..Default::default()
    };
    section.validate(std::path::Path::new("<paper>")).expect("valid")
}

/// SplitMix64, so every state is reproducible from the seed.
#[allow(dead_code)]
pub struct Rng(pub u64);
#[allow(dead_code)]
impl Rng {
    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    /// A random unit vector (in the x-y plane when `planar`).
    pub fn unit(&mut self, planar: bool) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                if planar { 0.0 } else { self.range(-1.0, 1.0) },
            );
            if v.norm() > 0.2 && v.norm() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

/// The tool's mean angular velocity over `period` s of the joint rates `omega` from `q`, by
/// forward kinematics: log(R(q + ω·T)·R(q)ᵀ)/T, rad/s in the base frame.
pub fn turn_rate(
    model: &tactus_core::RobotModel,
    q: &tactus_core::JointVector,
    omega: &tactus_core::JointVector,
    period: f64,
) -> Vector3<f64> {
    let mut ws = tactus_core::KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(model, q);
    let start = ws.tcp.rotation;
    ws.compute_pose_and_jacobian(model, &(q + omega * period));
    nalgebra::UnitQuaternion::from_rotation_matrix(&(ws.tcp.rotation * start.transpose())).scaled_axis() / period
}
