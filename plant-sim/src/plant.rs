//! The plant model: integrates commanded joint velocities and emulates a contact surface
//! and a force sensor.
//!
//! Kinematic plant (the paper's Remark 5: the robot tracks the velocity command), with an
//! optional first-order velocity lag. The surface is unilateral (it pushes, never pulls)
//! with stiffness `kf`; its position and stiffness may differ from the controller's model.
//! The sensor adds a seeded Gaussian noise and a constant bias.

use nalgebra::Vector3;
use tactus_core::config::TaskSpace;
use tactus_core::messages::{PlantState, PLANT_IN_CONTACT};
use tactus_core::{JointVector, KinematicsWorkspace, RobotModel};

pub use tactus_core::scenario::{PlantSettings, Surface};

/// SplitMix64: small, seedable, reproducible across platforms.
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// Standard normal sample (Box–Muller).
    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// The simulated arm and its environment.
#[derive(Debug, Clone)]
pub struct Plant {
    model: RobotModel,
    task: TaskSpace,
    settings: PlantSettings,
    ws: KinematicsWorkspace,
    q: JointVector,
    qdot: JointVector,
    rng: Rng,
    true_force: Vector3<f64>,
}

impl Plant {
    /// A plant at joint angles `q0` (rad), at rest. A planar `task` senses x and y only.
    pub fn new(model: RobotModel, task: TaskSpace, q0: JointVector, settings: PlantSettings) -> Self {
        let mut p = Plant {
            model,
            task,
            settings,
            ws: KinematicsWorkspace::new(),
            q: q0,
            qdot: JointVector::zeros(),
            rng: Rng(settings.seed),
            true_force: Vector3::zeros(),
        };
        p.update_contact();
        p
    }

    /// Joint angles θ, rad.
    pub fn q(&self) -> &JointVector {
        &self.q
    }

    /// Joint velocities θ̇, rad/s.
    pub fn qdot(&self) -> &JointVector {
        &self.qdot
    }

    /// TCP position, m.
    pub fn tcp(&self) -> Vector3<f64> {
        self.ws.tcp_position()
    }

    /// The contact force the tool applies (no sensor error), N.
    pub fn true_force(&self) -> Vector3<f64> {
        self.true_force
    }

    /// One force-sensor reading: true force plus bias plus noise, N. Draws from the noise
    /// generator, so readings are reproducible for a given seed and call sequence.
    pub fn measure_force(&mut self) -> Vector3<f64> {
        let s = self.settings.force_noise;
        let noise = if s > 0.0 {
            Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal()) * s
        } else {
            Vector3::zeros()
        };
        let mut f = self.true_force + self.settings.force_bias + noise;
        if self.task == TaskSpace::Planar {
            f.z = 0.0;
        }
        f
    }

    /// The state sample a plant publishes: θ, θ̇ and one force-sensor reading (drawing from
    /// the noise generator), `seq` and `sim_time` (s) as given, `PLANT_IN_CONTACT` set from
    /// the true force. The caller fills in timing, flags of its own and round-trip figures.
    pub fn sample(&mut self, seq: u64, sim_time: f64) -> PlantState {
        let n = self.model.dof();
        let force = self.measure_force();
        let mut state = PlantState::empty();
        state.seq = seq;
        state.sim_time = sim_time;
        state.dof = n as u32;
        state.q[..n].copy_from_slice(&self.q.as_slice()[..n]);
        state.qdot[..n].copy_from_slice(&self.qdot.as_slice()[..n]);
        state.wrench[..3].copy_from_slice(force.as_slice());
        if self.true_force.norm() > 0.0 {
            state.flags |= PLANT_IN_CONTACT;
        }
        state
    }

    /// Applies the joint-velocity command `omega` (rad/s) for `dt` seconds.
    pub fn step(&mut self, omega: &JointVector, dt: f64) {
        let n = self.model.dof();
        let lag = self.settings.velocity_lag;
        for i in 0..n {
            let target = omega[i];
            let v0 = self.qdot[i];
            if lag > 0.0 {
                // Exact first-order response over the step; θ integrates it exactly.
                let a = (-dt / lag).exp();
                let v1 = target + (v0 - target) * a;
                self.q[i] += target * dt + (v0 - target) * lag * (1.0 - a);
                self.qdot[i] = v1;
            } else {
                self.q[i] += target * dt;
                self.qdot[i] = target;
            }
        }
        self.update_contact();
    }

    fn update_contact(&mut self) {
        self.ws.compute_pose_and_jacobian(&self.model, &self.q);
        let p = self.ws.tcp_position();
        let kf = self.settings.stiffness;
        let off = self.settings.surface_offset;
        self.true_force = match self.settings.surface {
            Surface::None => Vector3::zeros(),
            Surface::Plane { point, normal } => {
                let n = Vector3::from(normal).normalize();
                let depth = -(p - Vector3::from(point)).dot(&n) + off;
                if depth > 0.0 {
                    -n * (kf * depth)
                } else {
                    Vector3::zeros()
                }
            }
            Surface::Cylinder { centre, axis, radius, outside } => {
                let a = Vector3::from(axis).normalize();
                let d = p - Vector3::from(centre);
                let radial = d - a * a.dot(&d);
                let rho = radial.norm();
                if rho < 1e-12 {
                    Vector3::zeros()
                } else {
                    let out = radial / rho;
                    let (n, depth) = if outside { (out, radius + off - rho) } else { (-out, rho - (radius - off)) };
                    if depth > 0.0 {
                        -n * (kf * depth)
                    } else {
                        Vector3::zeros()
                    }
                }
            }
        };
    }
}
