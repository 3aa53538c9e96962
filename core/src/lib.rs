//! # tactus-core
//!
//! Math, models and the controller of the Tactus position-force control stack, pure: no
//! threads, no OS calls, no iceoryx2 (only its two trait crates, so that the [`wire`]
//! messages can be sent zero-copy). The OS and iceoryx2 side is `tactus-bus`.
//!
//! Its rooms, each using only those listed before it:
//!
//! 1. support: [`text`], [`latency`] (allocation-free histograms), [`alloc_counter`] (the
//!    counting allocator that proves the tick allocates nothing), [`codes`] (the wire's
//!    enumerations);
//! 2. [`robot`]: the model from URDF, allocation-free kinematics, the task rows;
//! 3. [`control`]: set-points, the workspace, the per-tick QP and the network, contact, the
//!    controller, the last check on every command, and the validated robot they run on;
//! 4. [`wire`]: the `#[repr(C)]` messages and service names, the description;
//! 5. [`task`]: the whole tick (`ControlTask`), the mode and fault machine;
//! 6. [`config`]: config files read once and validated into the typed values the layers
//!    below take (robot configs, `[controller]`, scenarios, placement, fault plans).
//!
//! Units are SI throughout (m, rad, s, N, N·m); every pose, Jacobian and force is in
//! the robot's base frame unless a name says otherwise.

pub mod alloc_counter;
pub mod codes;
pub mod latency;
pub mod text;

pub mod robot;

pub mod control;

pub mod wire;

pub mod task;

pub mod config;

pub use robot::kinematics::{Jacobian, JointMatrix, JointVector, KinematicsWorkspace};
pub use robot::model::{JointKind, ModelError, RobotModel, MAX_JOINTS};
