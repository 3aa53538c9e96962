//! Immutable serial-chain robot model, built once from a URDF file.
//!
//! The model holds the chain between two named links: every movable joint with its
//! fixed transform from the previous movable joint's frame (fixed joints folded in),
//! its axis and its URDF limits, and the fixed transform from the last joint to the
//! tip, and the mass of the links that move with each joint (for the arm's inertia at the
//! TCP). It never changes after [`RobotModel::from_urdf_str`]; all per-tick buffers
//! live in [`crate::robot::kinematics::KinematicsWorkspace`].

use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Unit, Vector3};
use std::collections::HashMap;
use std::path::Path;

/// Largest number of movable joints a chain may have. Every hot-path buffer is
/// sized for it; shorter chains leave the trailing entries at zero.
pub const MAX_JOINTS: usize = 8;

/// How a movable joint moves its child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis by `q` rad (URDF `revolute`).
    Revolute,
    /// Rotation about the axis by `q` rad without URDF position limits (URDF `continuous`).
    Continuous,
    /// Translation along the axis by `q` m (URDF `prismatic`).
    Prismatic,
}

impl JointKind {
    /// True for joints that rotate (revolute and continuous).
    pub fn is_rotational(self) -> bool {
        !matches!(self, JointKind::Prismatic)
    }
}

/// Limits as written in the URDF `<limit>` element (rad or m, rad/s or m/s, N·m or N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UrdfLimits {
    /// Lower position limit; `-inf` for continuous joints.
    pub lower: f64,
    /// Upper position limit; `+inf` for continuous joints.
    pub upper: f64,
    /// Velocity limit (magnitude).
    pub velocity: f64,
    /// Effort limit (magnitude).
    pub effort: f64,
}

/// The mass properties of a rigid body, in the frame it moves with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the body's frame, m.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, in the body frame's axes, kg·m².
    pub rotational: Matrix3<f64>,
}

impl Inertia {
    /// No mass.
    pub const ZERO: Inertia = Inertia {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        rotational: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// `other`, a body whose frame sits at `pose` in this one's, welded on: the masses add
    /// at their common centre, each rotational inertia moved there (parallel axes).
    pub fn weld(&mut self, other: &Inertia, pose: &IsometryMatrix3<f64>) {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return;
        }
        let other_com = pose * nalgebra::Point3::from(other.com);
        let com = (self.com * self.mass + other_com.coords * other.mass) / mass;
        let shift = |m: f64, d: Vector3<f64>| (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * m;
        let r = pose.rotation.matrix();
        self.rotational = self.rotational
            + shift(self.mass, self.com - com)
            + r * other.rotational * r.transpose()
            + shift(other.mass, other_com.coords - com);
        self.mass = mass;
        self.com = com;
    }

    /// A URDF link's `<inertial>` (none: no mass), checked finite and physical.
    fn of_link(link: &urdf_rs::Link) -> Result<Inertia, ModelError> {
        let i = &link.inertial;
        let t = &i.inertia;
        let bad = |value: f64, why: &'static str| ModelError::Inertial { link: link.name.clone(), value, why };
        for v in i.origin.xyz.0.iter().chain(&i.origin.rpy.0).chain(&[
            i.mass.value,
            t.ixx,
            t.ixy,
            t.ixz,
            t.iyy,
            t.iyz,
            t.izz,
        ]) {
            if !v.is_finite() {
                return Err(bad(*v, "is not finite"));
            }
        }
        if i.mass.value < 0.0 {
            return Err(bad(i.mass.value, "is a negative mass"));
        }
        for v in [t.ixx, t.iyy, t.izz] {
            if v < 0.0 {
                return Err(bad(v, "is a negative principal moment"));
            }
        }
        let [roll, pitch, yaw] = i.origin.rpy.0;
        let r = Rotation3::from_euler_angles(roll, pitch, yaw);
        let local = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
        Ok(Inertia {
            mass: i.mass.value,
            com: Vector3::from(i.origin.xyz.0),
            rotational: r.matrix() * local * r.matrix().transpose(),
        })
    }
}

/// One movable joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Joint name from the URDF.
    pub name: String,
    /// Child link of this joint.
    pub child_link: String,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// Fixed transform from the previous movable joint's (moved) frame, or from the
    /// base link for the first joint, to this joint's frame. Includes every fixed joint
    /// in between.
    pub origin: IsometryMatrix3<f64>,
    /// Unit axis in this joint's own frame.
    pub axis: Unit<Vector3<f64>>,
    /// Limits from the URDF.
    pub limits: UrdfLimits,
    /// The links this joint moves until the next movable joint (its child and every link
    /// fixed to it along the chain, the tip's included for the last), in this joint's
    /// moved frame (its child link's). Links off the chain are not counted.
    pub body: Inertia,
}

/// Immutable kinematic model of the serial chain from `base_link` to `tip_link`.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    /// Robot name from the URDF.
    pub name: String,
    /// Link the chain starts from; every pose and Jacobian is expressed in its frame.
    pub base_link: String,
    /// Link whose origin is the tool centre point (TCP).
    pub tip_link: String,
    joints: Vec<Joint>,
    /// Fixed transform from the last movable joint's frame to the tip link.
    pub tip: IsometryMatrix3<f64>,
}

/// Why a URDF could not be turned into a model. Every variant names the joint or link.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The URDF file could not be read.
    #[error("cannot read URDF file {path}: {source}")]
    Io {
        /// File path as given.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The text is not a valid URDF document.
    #[error("URDF parse error: {0}")]
    Parse(String),
    /// A named link does not exist in the URDF.
    #[error("link `{link}` ({role}) does not exist in the URDF")]
    MissingLink {
        /// The missing link's name.
        link: String,
        /// What the link was needed for (`base link`, `tip link`, `parent of joint x`, ...).
        role: String,
    },
    /// Two joints claim the same child link, so the URDF is not a tree.
    #[error("link `{link}` is the child of both joint `{first}` and joint `{second}`")]
    TwoParents {
        /// The link with two parents.
        link: String,
        /// First joint naming it as child.
        first: String,
        /// Second joint naming it as child.
        second: String,
    },
    /// Walking up from the tip never meets the base: the tip is on another branch.
    #[error("tip link `{tip}` is not below base link `{base}`: the branch from `{base}` does not reach it (the walk up from the tip ended at `{root}`)")]
    TipNotBelowBase {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
        /// The root the upward walk reached instead.
        root: String,
    },
    /// A joint type the serial-chain model cannot represent.
    #[error("joint `{joint}` has type `{kind}`: only revolute, continuous, prismatic and fixed joints are supported")]
    UnsupportedJointType {
        /// Joint name.
        joint: String,
        /// The URDF type.
        kind: String,
    },
    /// Mimic joints couple coordinates, which the chain model does not support.
    #[error("joint `{joint}` mimics joint `{mimicked}`: mimic joints are not supported")]
    MimicJoint {
        /// Joint name.
        joint: String,
        /// Joint it mimics.
        mimicked: String,
    },
    /// A number in a joint is NaN or infinite.
    #[error("joint `{joint}` has a non-finite {field}: {value}")]
    NonFinite {
        /// Joint name.
        joint: String,
        /// Which number (`origin xyz`, `axis`, `limit upper`, ...).
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A movable joint's axis has zero length.
    #[error("joint `{joint}` has a zero-length axis")]
    ZeroAxis {
        /// Joint name.
        joint: String,
    },
    /// A revolute or prismatic joint's limits are inverted.
    #[error("joint `{joint}` has lower limit {lower} above upper limit {upper}")]
    InvertedLimits {
        /// Joint name.
        joint: String,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A joint's velocity or effort limit is negative.
    #[error("joint `{joint}` has a negative {field} limit {value}")]
    NegativeLimit {
        /// Joint name.
        joint: String,
        /// `velocity` or `effort`.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A link's `<inertial>` is not physical.
    #[error("link `{link}` has an inertial whose {value} {why}")]
    Inertial {
        /// Link name.
        link: String,
        /// The offending number.
        value: f64,
        /// What is wrong with it.
        why: &'static str,
    },
    /// The chain between base and tip has no movable joint.
    #[error("the chain from `{base}` to `{tip}` has no movable joint")]
    NoMovableJoint {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
    /// The chain has more movable joints than the hot-path buffers hold.
    #[error("the chain from `{base}` to `{tip}` has {count} movable joints; at most {max} are supported")]
    TooManyJoints {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
        /// Movable joints found.
        count: usize,
        /// [`MAX_JOINTS`].
        max: usize,
    },
}

fn check_finite3(joint: &str, field: &'static str, v: &[f64; 3]) -> Result<(), ModelError> {
    match v.iter().find(|x| !x.is_finite()) {
        Some(&value) => Err(ModelError::NonFinite { joint: joint.to_owned(), field, value }),
        None => Ok(()),
    }
}

fn origin_transform(j: &urdf_rs::Joint) -> Result<IsometryMatrix3<f64>, ModelError> {
    check_finite3(&j.name, "origin xyz", &j.origin.xyz.0)?;
    check_finite3(&j.name, "origin rpy", &j.origin.rpy.0)?;
    let [x, y, z] = j.origin.xyz.0;
    let [roll, pitch, yaw] = j.origin.rpy.0;
    // URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll), which is nalgebra's from_euler_angles.
    Ok(IsometryMatrix3::from_parts(Translation3::new(x, y, z), Rotation3::from_euler_angles(roll, pitch, yaw)))
}

impl RobotModel {
    /// Reads and parses the URDF file at `path` and builds the chain from `base_link` to `tip_link`.
    pub fn from_urdf_file(path: &Path, base_link: &str, tip_link: &str) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ModelError::Io { path: path.display().to_string(), source })?;
        Self::from_urdf_str(&text, base_link, tip_link)
    }

    /// Parses URDF text and builds the chain from `base_link` to `tip_link`.
    pub fn from_urdf_str(urdf: &str, base_link: &str, tip_link: &str) -> Result<Self, ModelError> {
        let robot = urdf_rs::read_from_string(urdf).map_err(|e| ModelError::Parse(e.to_string()))?;
        Self::from_urdf_robot(&robot, base_link, tip_link)
    }

    /// Builds the chain from an already parsed URDF.
    pub fn from_urdf_robot(robot: &urdf_rs::Robot, base_link: &str, tip_link: &str) -> Result<Self, ModelError> {
        let links: std::collections::HashSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
        for (link, role) in [(base_link, "base link"), (tip_link, "tip link")] {
            if !links.contains(link) {
                return Err(ModelError::MissingLink { link: link.to_owned(), role: role.to_owned() });
            }
        }
        let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
        for j in &robot.joints {
            for (link, role) in [(&j.parent.link, "parent"), (&j.child.link, "child")] {
                if !links.contains(link.as_str()) {
                    return Err(ModelError::MissingLink {
                        link: link.clone(),
                        role: format!("{role} of joint `{}`", j.name),
                    });
                }
            }
            if let Some(first) = parent_joint.insert(j.child.link.as_str(), j) {
                return Err(ModelError::TwoParents {
                    link: j.child.link.clone(),
                    first: first.name.clone(),
                    second: j.name.clone(),
                });
            }
        }

        // Walk up from the tip to the base; the walk visits each link at most once
        // because every link has at most one parent and the link count is finite.
        let mut chain: Vec<&urdf_rs::Joint> = Vec::new();
        let mut link = tip_link;
        while link != base_link {
            match parent_joint.get(link) {
                Some(j) if chain.len() <= robot.joints.len() => {
                    chain.push(j);
                    link = j.parent.link.as_str();
                }
                _ => {
                    return Err(ModelError::TipNotBelowBase {
                        base: base_link.to_owned(),
                        tip: tip_link.to_owned(),
                        root: link.to_owned(),
                    })
                }
            }
        }
        chain.reverse();

        let link_inertia = |name: &str| match robot.links.iter().find(|l| l.name == name) {
            Some(l) => Inertia::of_link(l),
            None => Ok(Inertia::ZERO),
        };
        let mut joints: Vec<Joint> = Vec::new();
        let mut pending = IsometryMatrix3::identity();
        for j in chain {
            let origin = origin_transform(j)?;
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    pending *= origin;
                    // A link fixed to the last movable joint's body moves with it (before
                    // the first joint it is the base's, and never moves).
                    let child = link_inertia(&j.child.link)?;
                    if let Some(last) = joints.last_mut() {
                        last.body.weld(&child, &pending);
                    }
                    continue;
                }
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                ref other => {
                    return Err(ModelError::UnsupportedJointType {
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    })
                }
            };
            if let Some(m) = &j.mimic {
                return Err(ModelError::MimicJoint { joint: j.name.clone(), mimicked: m.joint.clone() });
            }
            check_finite3(&j.name, "axis", &j.axis.xyz.0)?;
            let axis = Vector3::from(j.axis.xyz.0);
            let axis = Unit::try_new(axis, 1e-12).ok_or_else(|| ModelError::ZeroAxis { joint: j.name.clone() })?;
            let lim = &j.limit;
            for (field, value) in [
                ("limit lower", lim.lower),
                ("limit upper", lim.upper),
                ("limit velocity", lim.velocity),
                ("limit effort", lim.effort),
            ] {
                if !value.is_finite() {
                    return Err(ModelError::NonFinite { joint: j.name.clone(), field, value });
                }
            }
            for (field, value) in [("velocity", lim.velocity), ("effort", lim.effort)] {
                if value < 0.0 {
                    return Err(ModelError::NegativeLimit { joint: j.name.clone(), field, value });
                }
            }
            let limits = if kind == JointKind::Continuous {
                UrdfLimits {
                    lower: f64::NEG_INFINITY,
                    upper: f64::INFINITY,
                    velocity: lim.velocity,
                    effort: lim.effort,
                }
            } else {
                if lim.lower > lim.upper {
                    return Err(ModelError::InvertedLimits {
                        joint: j.name.clone(),
                        lower: lim.lower,
                        upper: lim.upper,
                    });
                }
                UrdfLimits { lower: lim.lower, upper: lim.upper, velocity: lim.velocity, effort: lim.effort }
            };
            joints.push(Joint {
                name: j.name.clone(),
                child_link: j.child.link.clone(),
                kind,
                origin: pending * origin,
                axis,
                limits,
                body: link_inertia(&j.child.link)?,
            });
            pending = IsometryMatrix3::identity();
        }
        if joints.is_empty() {
            return Err(ModelError::NoMovableJoint { base: base_link.to_owned(), tip: tip_link.to_owned() });
        }
        if joints.len() > MAX_JOINTS {
            return Err(ModelError::TooManyJoints {
                base: base_link.to_owned(),
                tip: tip_link.to_owned(),
                count: joints.len(),
                max: MAX_JOINTS,
            });
        }
        Ok(RobotModel {
            name: robot.name.clone(),
            base_link: base_link.to_owned(),
            tip_link: tip_link.to_owned(),
            joints,
            tip: pending,
        })
    }

    /// Number of movable joints `n` (1 ≤ n ≤ [`MAX_JOINTS`]).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The movable joints from base to tip.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }
}
