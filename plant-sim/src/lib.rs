//! # tactus-plant
//!
//! The plant model of the Tactus simulator ([`plant`]), one period of the simulated robot
//! controller ([`task`]) and its process behind iceoryx2 ([`process`]), and the paper's
//! scenarios run in-process ([`scenario`], [`report`]), and the robustness matrix
//! ([`robustness`]).

pub mod plant;
pub mod process;
pub mod report;
pub mod robustness;
pub mod scenario;
pub mod task;
