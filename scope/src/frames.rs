//! Every link's frame from the URDF's own kinematics, for `FrameTransforms`.
//!
//! Each URDF joint becomes one transform from its parent link to its child link: the
//! joint's `<origin>` (xyz, then roll-pitch-yaw about fixed x, y, z) followed by its
//! motion (rotation about `<axis>` by θ, or translation along it). The movable joints of
//! the controlled chain take their θ from the tick, in chain order; every other joint
//! (fixed, or off the chain) sits at zero. Links are named as in the URDF, so a viewer's
//! URDF layer places its visuals on these frames.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;
use tactus_core::RobotModel;

/// One URDF joint as a frame transform.
#[derive(Debug, Clone)]
struct FrameJoint {
    parent: String,
    child: String,
    origin: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    motion: Motion,
    /// Index into the chain's θ, for the chain's movable joints.
    chain_index: Option<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    Rotation,
    Translation,
    None,
}

/// Why a URDF's frames could not be built.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    /// The URDF text does not parse.
    #[error("URDF: {0}")]
    Urdf(String),
    /// A joint's axis is zero.
    #[error("URDF joint `{0}` has a zero axis")]
    ZeroAxis(String),
}

/// The frames of one robot: built once from its URDF text and chain, then evaluated per
/// tick.
#[derive(Debug, Clone)]
pub struct UrdfFrames {
    joints: Vec<FrameJoint>,
    /// Child link → index in `joints`.
    by_child: HashMap<String, usize>,
    base_link: String,
    tip_link: String,
}

/// A transform from `parent` to `child` (the child's pose in the parent's frame).
#[derive(Debug, Clone)]
pub struct LinkTransform {
    /// Parent link.
    pub parent: String,
    /// Child link.
    pub child: String,
    /// Child pose in the parent frame, m.
    pub pose: Isometry3<f64>,
}

impl UrdfFrames {
    /// Frames of `urdf`, whose chain `model` the controller runs (its movable joints take
    /// θ in order).
    pub fn new(urdf: &str, model: &RobotModel) -> Result<Self, FramesError> {
        let robot = urdf_rs::read_from_string(urdf).map_err(|e| FramesError::Urdf(e.to_string()))?;
        let chain: HashMap<&str, usize> =
            model.joints().iter().enumerate().map(|(i, j)| (j.name.as_str(), i)).collect();
        let mut joints = Vec::with_capacity(robot.joints.len());
        for j in &robot.joints {
            let [x, y, z] = j.origin.xyz.0;
            let [roll, pitch, yaw] = j.origin.rpy.0;
            let origin =
                Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(roll, pitch, yaw));
            let motion = match j.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Motion::Rotation,
                urdf_rs::JointType::Prismatic => Motion::Translation,
                _ => Motion::None,
            };
            let axis = if motion == Motion::None {
                Vector3::z_axis()
            } else {
                Unit::try_new(Vector3::from(j.axis.xyz.0), 1e-12)
                    .ok_or_else(|| FramesError::ZeroAxis(j.name.clone()))?
            };
            joints.push(FrameJoint {
                parent: j.parent.link.clone(),
                child: j.child.link.clone(),
                origin,
                axis,
                motion,
                chain_index: chain.get(j.name.as_str()).copied().filter(|_| motion != Motion::None),
            });
        }
        let by_child = joints.iter().enumerate().map(|(i, j)| (j.child.clone(), i)).collect();
        Ok(UrdfFrames { joints, by_child, base_link: model.base_link.clone(), tip_link: model.tip_link.clone() })
    }

    /// The chain's base link (the frame every tick's vectors are in).
    pub fn base_link(&self) -> &str {
        &self.base_link
    }

    /// The TCP's link.
    pub fn tip_link(&self) -> &str {
        &self.tip_link
    }

    /// Every joint's transform at chain angles `q` (rad or m).
    pub fn transforms(&self, q: &[f64]) -> Vec<LinkTransform> {
        self.joints
            .iter()
            .map(|j| LinkTransform { parent: j.parent.clone(), child: j.child.clone(), pose: Self::pose_of(j, q) })
            .collect()
    }

    fn pose_of(j: &FrameJoint, q: &[f64]) -> Isometry3<f64> {
        let theta = j.chain_index.and_then(|i| q.get(i)).copied().unwrap_or(0.0);
        let motion = match j.motion {
            Motion::Rotation => {
                Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&j.axis, theta))
            }
            Motion::Translation => Isometry3::translation(j.axis.x * theta, j.axis.y * theta, j.axis.z * theta),
            Motion::None => Isometry3::identity(),
        };
        j.origin * motion
    }

    /// Pose of `link` in the base link's frame at `q`; `None` when `link` does not hang
    /// below the base link.
    pub fn pose_in_base(&self, link: &str, q: &[f64]) -> Option<Isometry3<f64>> {
        let mut pose = Isometry3::identity();
        let mut at = link;
        // A URDF is a tree: at most one step per joint.
        for _ in 0..=self.joints.len() {
            if at == self.base_link {
                return Some(pose);
            }
            let j = &self.joints[*self.by_child.get(at)?];
            pose = Self::pose_of(j, q) * pose;
            at = &j.parent;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tactus_core::{JointVector, KinematicsWorkspace};

    const PLANAR: &str = include_str!("../../configs/planar4.urdf");
    const IIWA: &str = include_str!("../../configs/iiwa7.urdf");

    fn check(urdf: &str, base: &str, tip: &str) {
        let model = RobotModel::from_urdf_str(urdf, base, tip).expect("model");
        let frames = UrdfFrames::new(urdf, &model).expect("frames");
        for k in 0..20 {
            let q: Vec<f64> = (0..model.dof()).map(|i| ((k * 7 + i * 3) % 11) as f64 * 0.17 - 0.8).collect();
            let mut qv = JointVector::zeros();
            qv.rows_mut(0, q.len()).copy_from_slice(&q);
            let fk = KinematicsWorkspace::tcp_position_at(&model, &qv);
            let tip_pose = frames.pose_in_base(tip, &q).expect("tip below base");
            // The URDF's own composition of every joint agrees with the controller's FK.
            assert!((tip_pose.translation.vector - fk).norm() < 1e-9, "{tip}: {tip_pose:?} vs {fk:?}");
        }
    }

    #[test]
    fn the_urdf_frames_compose_to_the_controllers_tcp() {
        check(PLANAR, "base", "tip");
        check(IIWA, "iiwa7_link_0", "iiwa7_tool");
    }
}
