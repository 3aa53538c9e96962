//! The plant's physics, chosen by `engine`: the kinematic plant ([`Plant`]) or MuJoCo
//! ([`crate::mujoco::MujocoPlant`], the `mujoco` feature). One interface for the simulated
//! robot controller ([`crate::task`]) and the in-process runs ([`crate::scenario`]).

use nalgebra::Vector3;
use tactus_core::control::robot::RobotConfig;
use tactus_core::wire::messages::PlantState;
use tactus_core::JointVector;

use crate::plant::{EngineKind, Plant, PlantSettings};

/// Why a plant could not be built.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// The engine is not in this build.
    #[error("engine {0}: this tactus-sim was built without it (build with `--features mujoco` after `scripts/fetch-mujoco`, as docs/src/concepts/engine.md says)")]
    NotBuilt(&'static str),
    /// MuJoCo's model could not be made.
    #[cfg(feature = "mujoco")]
    #[error(transparent)]
    Mujoco(#[from] crate::mujoco::MujocoError),
}

/// True in builds with the MuJoCo engine.
pub const MUJOCO: bool = cfg!(feature = "mujoco");

/// A simulated arm and its surroundings, on one engine.
#[derive(Debug)]
pub enum Engine {
    /// The kinematic plant.
    Kinematic(Box<Plant>),
    /// MuJoCo.
    #[cfg(feature = "mujoco")]
    Mujoco(Box<crate::mujoco::MujocoPlant>),
}

macro_rules! each {
    ($self:expr, $p:ident => $e:expr) => {
        match $self {
            Engine::Kinematic($p) => $e,
            #[cfg(feature = "mujoco")]
            Engine::Mujoco($p) => $e,
        }
    };
}

impl Engine {
    /// The arm of `robot` at rest at `q0` on the engine `settings` name, stepped in periods
    /// of `period` s (set-up: allocates, may fail).
    pub fn new(
        robot: &RobotConfig,
        q0: JointVector,
        settings: PlantSettings,
        period: f64,
    ) -> Result<Self, EngineError> {
        match settings.engine {
            EngineKind::Kinematic => {
                Ok(Engine::Kinematic(Box::new(Plant::new(robot.model.clone(), robot.task, q0, settings))))
            }
            #[cfg(feature = "mujoco")]
            EngineKind::Mujoco => {
                Ok(Engine::Mujoco(Box::new(crate::mujoco::MujocoPlant::new(robot, q0, settings, period)?)))
            }
            #[cfg(not(feature = "mujoco"))]
            EngineKind::Mujoco => {
                let _ = period;
                Err(EngineError::NotBuilt("mujoco"))
            }
        }
    }

    /// Which engine this is.
    pub fn kind(&self) -> EngineKind {
        match self {
            Engine::Kinematic(_) => EngineKind::Kinematic,
            #[cfg(feature = "mujoco")]
            Engine::Mujoco(_) => EngineKind::Mujoco,
        }
    }

    /// Joint angles θ, rad.
    pub fn q(&self) -> JointVector {
        each!(self, p => *p.q())
    }

    /// Joint velocities θ̇, rad/s.
    pub fn qdot(&self) -> JointVector {
        each!(self, p => *p.qdot())
    }

    /// The servos' set-point, rad.
    pub fn q_commanded(&self) -> JointVector {
        each!(self, p => *p.q_commanded())
    }

    /// The TCP the plant really has, m, base frame.
    pub fn tcp(&self) -> Vector3<f64> {
        each!(self, p => p.tcp())
    }

    /// The contact force the tool applies, N, base frame.
    pub fn true_force(&self) -> Vector3<f64> {
        each!(self, p => p.true_force())
    }

    /// The force sensor's latest reading, N.
    pub fn sensor_force(&self) -> Vector3<f64> {
        each!(self, p => p.sensor_force())
    }

    /// The real surface's normal at the tool.
    pub fn true_normal(&self) -> Option<Vector3<f64>> {
        each!(self, p => p.true_normal())
    }

    /// True while the tool touches the surface.
    pub fn in_contact(&self) -> bool {
        each!(self, p => p.in_contact())
    }

    /// The state sample the plant publishes.
    pub fn sample(&mut self, seq: u64, sim_time: f64) -> PlantState {
        each!(self, p => p.sample(seq, sim_time))
    }

    /// Applies the joint-velocity command `omega`, rad/s, for `dt` s.
    pub fn step(&mut self, omega: &JointVector, dt: f64) {
        each!(self, p => p.step(omega, dt))
    }

    /// The physics' wall time for the last period and the most any period took, ns (the
    /// kinematic plant does not count).
    pub fn cost_ns(&self) -> Option<(u64, u64)> {
        match self {
            Engine::Kinematic(_) => None,
            #[cfg(feature = "mujoco")]
            Engine::Mujoco(p) => Some(p.cost_ns()),
        }
    }
}
