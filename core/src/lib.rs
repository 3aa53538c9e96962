//! # tactus-core
//!
//! Math, models and the controller of the Tactus position-force control stack, pure: no
//! threads, no OS calls, no iceoryx2 (only its two trait crates, so that [`messages`] can
//! be sent zero-copy). Robot models from URDF ([`model`]), allocation-free kinematics
//! ([`kinematics`]), validated configuration ([`config`], [`scenario`]), set-points
//! ([`setpoint`]), the per-tick QP and the network ([`network`]), the controller
//! ([`controller`]), the last check on every command ([`guard`]), the whole tick
//! ([`task`]), latency statistics ([`latency`]) and the counting allocator that proves the
//! tick allocates nothing ([`alloc_counter`]). The OS and iceoryx2 side is `tactus-bus`.
//!
//! Units are SI throughout (m, rad, s, N, N·m); every pose, Jacobian and force is in
//! the robot's base frame unless a name says otherwise.

pub mod alloc_counter;
pub mod config;
pub mod config_file;
pub mod contact;
pub mod description;
pub mod faults;
pub mod kinematics;
pub mod latency;
pub mod model;
pub mod placement;

pub use kinematics::{Jacobian, JointMatrix, JointVector, KinematicsWorkspace};
pub use model::{JointKind, ModelError, RobotModel, MAX_JOINTS};
pub mod controller;
pub mod guard;
pub mod messages;
pub mod network;
pub mod scenario;
pub mod setpoint;
pub mod task;
pub mod text;
pub mod workspace;
