//! The validated robot the controller runs: its model, task rows and the limits it enforces.
//! Made by the config layer ([`crate::config`]) from a robot config; the controller and the
//! task take it as it is.

use super::workspace::Workspace;
use crate::robot::kinematics::JointVector;
use crate::robot::model::RobotModel;
use crate::robot::TaskSpace;
use std::path::PathBuf;

/// Limits the controller enforces, per joint; entries past `dof` are zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// θmin, rad.
    pub position_min: JointVector,
    /// θmax, rad.
    pub position_max: JointVector,
    /// θ̇min, rad/s.
    pub velocity_min: JointVector,
    /// θ̇max, rad/s.
    pub velocity_max: JointVector,
    /// τmin, N·m.
    pub torque_min: JointVector,
    /// τmax, N·m.
    pub torque_max: JointVector,
    /// Hard limit on the measured contact force ‖F‖, N (not per joint): the reflex's.
    pub max_force: f64,
    /// Where the TCP can and may go: the arm's reach and `[limits] workspace`.
    pub workspace: Workspace,
}

/// A validated robot: model, task rows and limits.
#[derive(Debug, Clone)]
pub struct RobotConfig {
    /// Path of the config file it came from.
    pub path: PathBuf,
    /// The URDF path, resolved against the config file's directory.
    pub urdf_path: PathBuf,
    /// The kinematic model.
    pub model: RobotModel,
    /// Task rows.
    pub task: TaskSpace,
    /// Controller limits.
    pub limits: JointLimits,
    /// Accepted but noteworthy facts, e.g. a controller limit above the URDF's.
    pub warnings: Vec<String>,
}
