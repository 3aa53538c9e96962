//! # tactus-core
//!
//! Math, models and the controller of the Tactus position-force control stack, with no
//! threads and no OS calls: robot models built from URDF ([`model`]), allocation-free
//! kinematics ([`kinematics`]) and validated configuration ([`config`]).
//!
//! Units are SI throughout (m, rad, s, N, N·m); every pose, Jacobian and force is in
//! the robot's base frame unless a name says otherwise.

pub mod alloc_counter;
pub mod config;
pub mod kinematics;
pub mod latency;
pub mod model;

pub use kinematics::{Jacobian, JointMatrix, JointVector, KinematicsWorkspace};
pub use model::{JointKind, ModelError, RobotModel, MAX_JOINTS};
pub mod bus;
pub mod controller;
pub mod guard;
pub mod messages;
pub mod network;
pub mod setpoint;
pub mod task;
