//! Robot configuration files (TOML), validated once into typed values.
//!
//! A robot config names the URDF, the chain's base and tip links, the task rows, and
//! the limits the controller enforces. Values are rejected, never clamped; every
//! error names the file, the field, the value and the rule it breaks.

pub mod controller;
pub mod error;
pub mod faults;
pub mod file;
pub mod placement;
pub mod scenario;

pub use error::{invalid, parse_toml, read_text, ConfigError};

use crate::control::robot::{JointLimits, RobotConfig};
use crate::control::workspace::{CellBox, Workspace};
use crate::robot::kinematics::JointVector;
use crate::robot::model::{RobotModel, MAX_JOINTS};
use crate::robot::TaskSpace;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A scalar for every joint, or one value per joint.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum PerJoint {
    /// The same value for every joint.
    Uniform(f64),
    /// One value per joint, base to tip.
    Each(Vec<f64>),
}

/// `[robot]` section as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// URDF path, relative to the config file's directory.
    pub urdf: PathBuf,
    /// First link of the chain (the base frame).
    pub base_link: String,
    /// Last link of the chain (the TCP).
    pub tip_link: String,
    /// Task rows.
    pub task: TaskSpace,
}

/// `[limits]` section as written: symmetric limits `±value` the controller enforces.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsSection {
    /// Joint position limit, rad (m for prismatic joints).
    pub position: PerJoint,
    /// Joint velocity limit, rad/s.
    pub velocity: PerJoint,
    /// Contact-torque limit, N·m.
    pub torque: PerJoint,
    /// Hard limit on the measured contact force ‖F‖, N: crossing it fires the reflex.
    #[serde(default = "default_max_force")]
    pub max_force: f64,
    /// The box of the cell the TCP must stay in, m, base frame (a table below, a wall, a
    /// fence): every set-point's path is checked against it before it is taken. Unset: only
    /// the arm's reach bounds a target.
    #[serde(default)]
    pub workspace: Option<WorkspaceSection>,
}

/// `[limits] workspace = { min = [x, y, z], max = [x, y, z] }` as written (a planar arm may
/// give x, y only).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceSection {
    /// Lower corner, m.
    pub min: Vec<f64>,
    /// Upper corner, m.
    pub max: Vec<f64>,
}

/// `[limits] max_force` when a config sets none, N.
pub const DEFAULT_MAX_FORCE: f64 = 50.0;

fn default_max_force() -> f64 {
    DEFAULT_MAX_FORCE
}

/// Expands a [`PerJoint`] into `n` values, each finite and strictly positive.
fn expand_positive(path: &Path, field: &str, v: &PerJoint, n: usize) -> Result<JointVector, ConfigError> {
    let mut out = JointVector::zeros();
    match v {
        PerJoint::Uniform(x) => out.rows_mut(0, n).fill(*x),
        PerJoint::Each(xs) => {
            if xs.len() != n {
                return Err(invalid(
                    path,
                    field,
                    format!("{xs:?}"),
                    format!("needs exactly {n} values, one per joint"),
                ));
            }
            out.rows_mut(0, n).copy_from_slice(xs);
        }
    }
    for i in 0..n {
        // Written so that NaN fails.
        if !(out[i].is_finite() && out[i] > 0.0) {
            return Err(invalid(path, format!("{field}[{i}]"), out[i], "must be finite and greater than zero"));
        }
    }
    Ok(out)
}

/// The tables of a robot config every program reads: `[robot]`, `[limits]` and
/// `[controller]`, with the fields of each. Programs add the sections they own.
pub const ROBOT_TABLES: [(&str, Option<crate::config::file::Fields>); 3] = [
    ("robot", Some(crate::config::file::fields_of::<RobotSection>)),
    ("limits", Some(crate::config::file::fields_of::<LimitsSection>)),
    ("controller", Some(crate::config::file::fields_of::<crate::control::settings::ControllerSettings>)),
];

/// [`ROBOT_TABLES`] and the sections of the daemon and the simulator, known by name only:
/// for a reader of the robot part (a scenario, `tactus model`), which checks those three.
pub const ROBOT_TABLES_AND_OTHERS: [(&str, Option<crate::config::file::Fields>); 6] =
    [ROBOT_TABLES[0], ROBOT_TABLES[1], ROBOT_TABLES[2], ("sim", None), ("daemon", None), ("fri", None)];

impl RobotConfig {
    /// Loads and validates the robot part of the config file at `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file = crate::config::file::ConfigFile::read(path)?;
        file.check_names(&ROBOT_TABLES_AND_OTHERS)?;
        Self::from_file(&file)
    }

    /// Validates the `[robot]` and `[limits]` sections of a file already read.
    pub fn from_file(file: &crate::config::file::ConfigFile) -> Result<Self, ConfigError> {
        let missing = |section| ConfigError::Missing { path: file.path.display().to_string(), section };
        let robot: RobotSection = file.section("robot")?.ok_or_else(|| missing("robot"))?;
        let limits: LimitsSection = file.section("limits")?.ok_or_else(|| missing("limits"))?;
        Self::from_sections(&file.path, &robot, &limits)
    }

    /// Validates already parsed sections; `path` locates the URDF and names errors.
    pub fn from_sections(path: &Path, robot: &RobotSection, limits: &LimitsSection) -> Result<Self, ConfigError> {
        let dir = path.parent().unwrap_or(Path::new("."));
        let urdf_path = dir.join(&robot.urdf);
        let model = RobotModel::from_urdf_file(&urdf_path, &robot.base_link, &robot.tip_link).map_err(|source| {
            ConfigError::Model { path: path.display().to_string(), urdf: urdf_path.display().to_string(), source }
        })?;
        let n = model.dof();
        if robot.task == TaskSpace::Spatial && n < 6 {
            return Err(invalid(
                path,
                "robot.task",
                "\"spatial\"",
                format!("a spatial task has 6 rows; the chain has only {n} joints"),
            ));
        }
        let pos = expand_positive(path, "limits.position", &limits.position, n)?;
        let vel = expand_positive(path, "limits.velocity", &limits.velocity, n)?;
        let tau = expand_positive(path, "limits.torque", &limits.torque, n)?;
        if !(limits.max_force.is_finite() && limits.max_force > 0.0) {
            return Err(invalid(path, "limits.max_force", limits.max_force, "must be finite and greater than zero"));
        }
        let cell = match &limits.workspace {
            None => None,
            Some(w) => Some(cell_box(path, w, robot.task)?),
        };
        let workspace = Workspace::of_model(&model, &pos.as_slice()[..n], cell);
        let mut warnings = Vec::new();
        for (i, j) in model.joints().iter().enumerate() {
            if -pos[i] < j.limits.lower || pos[i] > j.limits.upper {
                return Err(invalid(
                    path,
                    format!("limits.position[{i}]"),
                    pos[i],
                    format!(
                        "joint `{}` may only move within [{}, {}] by its URDF",
                        j.name, j.limits.lower, j.limits.upper
                    ),
                ));
            }
            if j.limits.velocity > 0.0 && vel[i] > j.limits.velocity {
                warnings.push(format!(
                    "joint `{}`: controller velocity limit {:.3} rad/s is above the URDF limit {:.3} rad/s",
                    j.name, vel[i], j.limits.velocity
                ));
            }
            if j.limits.effort > 0.0 && tau[i] > j.limits.effort {
                warnings.push(format!(
                    "joint `{}`: controller torque limit {:.1} N·m is above the URDF effort limit {:.1} N·m",
                    j.name, tau[i], j.limits.effort
                ));
            }
        }
        debug_assert!(n <= MAX_JOINTS);
        Ok(RobotConfig {
            path: path.to_owned(),
            urdf_path,
            model,
            task: robot.task,
            limits: JointLimits {
                position_min: -pos,
                position_max: pos,
                velocity_min: -vel,
                velocity_max: vel,
                torque_min: -tau,
                torque_max: tau,
                max_force: limits.max_force,
                workspace,
            },
            warnings,
        })
    }
}

/// Validates `[limits] workspace`: three finite values per corner (two for a planar arm,
/// whose z is then unbounded), each `min` below its `max`.
fn cell_box(path: &Path, w: &WorkspaceSection, task: TaskSpace) -> Result<CellBox, ConfigError> {
    let mut corners = [[f64::NEG_INFINITY; 3], [f64::INFINITY; 3]];
    for (c, (field, values)) in
        [("limits.workspace.min", &w.min), ("limits.workspace.max", &w.max)].into_iter().enumerate()
    {
        let ok_len = match task {
            TaskSpace::Spatial => values.len() == 3,
            TaskSpace::Planar => values.len() == 2 || values.len() == 3,
        };
        if !ok_len {
            let rule = match task {
                TaskSpace::Spatial => "needs x, y, z (3 values): the task is spatial",
                TaskSpace::Planar => "needs x, y (2 values, or 3 with z): the task is planar",
            };
            return Err(invalid(path, field, format!("{values:?}"), rule));
        }
        for (i, &x) in values.iter().enumerate() {
            if !x.is_finite() {
                return Err(invalid(path, format!("{field}[{i}]"), x, "must be finite"));
            }
            corners[c][i] = x;
        }
    }
    for (i, (lo, hi)) in corners[0].iter().zip(&corners[1]).enumerate() {
        if !(lo < hi) {
            return Err(invalid(
                path,
                format!("limits.workspace.max[{i}]"),
                hi,
                format!("must be greater than limits.workspace.min[{i}] = {lo}"),
            ));
        }
    }
    Ok(CellBox { min: corners[0], max: corners[1] })
}
