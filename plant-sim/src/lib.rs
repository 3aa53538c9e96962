//! # tactus-plant
//!
//! The plant models of the Tactus simulator ([`plant`], and MuJoCo's [`engine`] with the
//! `mujoco` feature), one period of the simulated robot
//! controller ([`task`]) and its process behind iceoryx2 ([`process`]) or behind KUKA's
//! FRI as the robot ([`fri_robot`]), and the paper's
//! scenarios run in-process ([`scenario`], [`report`]), and the robustness matrix
//! ([`robustness`]).

pub mod config;
pub mod engine;
pub mod fri_robot;
#[cfg(feature = "mujoco")]
pub mod mujoco;
pub mod plant;
pub mod process;
pub mod report;
pub mod robustness;
pub mod scenario;
pub mod task;
