//! The robot: its model from URDF ([`model`]), allocation-free kinematics ([`kinematics`])
//! and the task rows it has ([`TaskSpace`]). The lowest layer of the core: it knows nothing
//! of the controller, the wire or config files.

pub mod kinematics;
pub mod model;

use serde::Deserialize;

/// Which task rows the controller has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TaskSpace {
    /// Planar arm: TCP x and y in the base frame (2 rows), no orientation.
    Planar,
    /// Spatial arm: TCP position (3 rows) and orientation (3 rows).
    Spatial,
}

impl TaskSpace {
    /// Number of position rows `mp`.
    pub fn position_rows(self) -> usize {
        match self {
            TaskSpace::Planar => 2,
            TaskSpace::Spatial => 3,
        }
    }
    /// True when orientation rows are part of the task.
    pub fn has_orientation(self) -> bool {
        matches!(self, TaskSpace::Spatial)
    }
}
