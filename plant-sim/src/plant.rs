//! The plant model: integrates commanded joint velocities and emulates a contact surface
//! and a force sensor, and every way a real one is wrong (each off by default).
//!
//! By default the paper's plant: a kinematic arm (the paper's Remark 5: the robot tracks
//! the velocity command) pressing on a unilateral spring (it pushes, never pulls).
//! Optionally, as on a real arm under joint-position control (an iiwa under FRI):
//! - the commanded rates, after a command delay and a first-order velocity lag, integrate
//!   into a joint set-point; a position servo of bandwidth `servo_bandwidth` moves the
//!   arm's free pose towards it, and its stiffness `servo_stiffness` K yields to the
//!   contact wrench w: θ = θ_free + K⁻¹J_pᵀw (quasi-static), so in contact the measured
//!   angles part from the commanded ones;
//! - the surface is compliant (stiffness, damping) or rigid; then the servo's deflection
//!   alone sets the force. Along the true normal n the two compliances are in series:
//!   with c = ‖J_pᵀn‖²/K (m/N) and d_free the depth of the free pose,
//!   f = k_s·d_free/(1 + k_s·c), or d_free/c on a rigid surface;
//! - the real surface is shifted and tilted against the nominal one, with Coulomb friction
//!   along it (the sensor sees the friction force);
//! - the state reaches the controller whole periods late, and the sensor is noisy, biased
//!   and low-pass filtered. Seeded and deterministic.

use nalgebra::{Rotation3, Vector3};
use tactus_core::config::scenario::MAX_PLANT_DELAY;
use tactus_core::robot::TaskSpace;
use tactus_core::wire::messages::{PlantState, PLANT_COMMANDED_Q, PLANT_IN_CONTACT, PLANT_TRUE_FORCE};
use tactus_core::{JointVector, KinematicsWorkspace, RobotModel};

pub use tactus_core::config::scenario::{Dynamics, EngineKind, PlantSettings, Surface};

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

/// Below this tangential speed, m/s, Coulomb friction is regularised linearly (a quasi-static
/// plant has no stiction state); above it the friction force is μ·f against the sliding.
const SLIP_SPEED: f64 = 1e-3;
/// Passes of the quasi-static contact solve (servo plant): each re-linearises at the last
/// deflected pose.
const CONTACT_PASSES: usize = 4;
const RING: usize = MAX_PLANT_DELAY as usize + 1;

/// What a sensor reading carries: the arm as measured, at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Measured {
    pub q: JointVector,
    /// The servos' set-point.
    pub q_set: JointVector,
    pub qdot: JointVector,
    pub force: Vector3<f64>,
    pub true_force: Vector3<f64>,
    pub in_contact: bool,
}

/// The force sensor and the state's way to the controller, whatever the physics: noise,
/// bias and first-order filter on the reading, then `state_delay` whole periods.
#[derive(Debug, Clone)]
pub(crate) struct SensorChain {
    task: TaskSpace,
    noise: f64,
    bias: Vector3<f64>,
    filter: f64,
    delay: usize,
    rng: Rng,
    /// The filtered sensor's state, N.
    sensor: Vector3<f64>,
    measured: [Measured; RING],
}

impl SensorChain {
    /// A sensor of `settings` whose filter starts settled on `true_force`.
    pub fn new(task: TaskSpace, settings: &PlantSettings, true_force: Vector3<f64>) -> Self {
        let still = Measured {
            q: JointVector::zeros(),
            q_set: JointVector::zeros(),
            qdot: JointVector::zeros(),
            force: Vector3::zeros(),
            true_force: Vector3::zeros(),
            in_contact: false,
        };
        SensorChain {
            task,
            noise: settings.force_noise,
            bias: settings.force_bias,
            filter: settings.force_filter,
            delay: settings.state_delay as usize,
            rng: Rng(settings.seed),
            sensor: true_force + settings.force_bias,
            measured: [still; RING],
        }
    }

    /// One raw reading of `true_force`, before the filter: plus bias plus noise, N (a
    /// planar task senses x and y only).
    pub fn raw(&mut self, true_force: &Vector3<f64>) -> Vector3<f64> {
        let s = self.noise;
        let noise = if s > 0.0 {
            Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal()) * s
        } else {
            Vector3::zeros()
        };
        let mut f = true_force + self.bias + noise;
        if self.task == TaskSpace::Planar {
            f.z = 0.0;
        }
        f
    }

    /// The reading `dt` s after the last one, through the filter, N.
    pub fn read(&mut self, true_force: &Vector3<f64>, dt: f64) -> Vector3<f64> {
        let raw = self.raw(true_force);
        let tau = self.filter;
        self.sensor = if tau > 0.0 && dt > 0.0 { raw + (self.sensor - raw) * (-dt / tau).exp() } else { raw };
        self.sensor
    }

    /// The latest filtered reading, N.
    pub fn latest(&self) -> Vector3<f64> {
        self.sensor
    }

    /// Files what was measured at step `step` (the ring's slot).
    pub fn record(&mut self, step: usize, m: Measured) {
        self.measured[step % RING] = m;
    }

    /// Fills every slot with `m` (a plant at rest since ever).
    pub fn fill(&mut self, m: Measured) {
        self.measured = [m; RING];
    }

    /// The state sample published after step `step`: what was measured `state_delay` steps
    /// before, as [`Plant::sample`] describes.
    pub fn sample(&self, step: usize, dof: usize, seq: u64, sim_time: f64) -> PlantState {
        let n = dof;
        let m = self.measured[(step + RING - self.delay) % RING];
        let mut state = PlantState::empty();
        state.seq = seq;
        state.sim_time = sim_time;
        state.dof = n as u32;
        state.q[..n].copy_from_slice(&m.q.as_slice()[..n]);
        state.qdot[..n].copy_from_slice(&m.qdot.as_slice()[..n]);
        state.wrench[..3].copy_from_slice(m.force.as_slice());
        state.true_force = m.true_force.into();
        state.flags |= PLANT_TRUE_FORCE;
        state.q_commanded[..n].copy_from_slice(&m.q_set.as_slice()[..n]);
        state.flags |= PLANT_COMMANDED_Q;
        if m.in_contact {
            state.flags |= PLANT_IN_CONTACT;
        }
        state
    }
}

/// The joint-rate command on its way to the servos, whatever the physics: `command_delay`
/// whole periods, then the first-order velocity response (time constant `velocity_lag`),
/// integrated exactly into the servos' set-point.
#[derive(Debug, Clone)]
pub(crate) struct CommandPath {
    delay: usize,
    lag: f64,
    commands: [JointVector; RING],
    /// The joint-velocity response to the command (after its lag), rad/s.
    pub velocity: JointVector,
    /// The servo's set-point, the integrated command, rad.
    pub q_set: JointVector,
}

impl CommandPath {
    /// At rest at `q0`.
    pub fn new(settings: &PlantSettings, q0: JointVector) -> Self {
        CommandPath {
            delay: settings.command_delay as usize,
            lag: settings.velocity_lag,
            commands: [JointVector::zeros(); RING],
            velocity: JointVector::zeros(),
            q_set: q0,
        }
    }

    /// Files `omega` as the command of step `step`; the command the arm follows now (the
    /// one `command_delay` steps before).
    pub fn arrive(&mut self, step: usize, omega: &JointVector) -> JointVector {
        self.commands[step % RING] = *omega;
        self.commands[(step + RING - self.delay) % RING]
    }

    /// Follows `command` for `dt` s on the first `n` joints.
    pub fn advance(&mut self, command: &JointVector, n: usize, dt: f64) {
        let lag = self.lag;
        for i in 0..n {
            let target = command[i];
            let v0 = self.velocity[i];
            if lag > 0.0 {
                // Exact first-order response over the step; θ integrates it exactly.
                let a = (-dt / lag).exp();
                self.q_set[i] += target * dt + (v0 - target) * lag * (1.0 - a);
                self.velocity[i] = target + (v0 - target) * a;
            } else {
                self.q_set[i] += target * dt;
                self.velocity[i] = target;
            }
        }
    }
}

/// The simulated arm and its environment.
#[derive(Debug, Clone)]
pub struct Plant {
    model: RobotModel,
    settings: PlantSettings,
    /// The real surface's tilt against the nominal one (from `settings`, once).
    tilt: Rotation3<f64>,
    /// Kinematics at the arm's actual pose `q`.
    ws: KinematicsWorkspace,
    /// Scratch kinematics for the contact solve.
    solve_ws: KinematicsWorkspace,
    q: JointVector,
    qdot: JointVector,
    /// The command's way to the servo, and the servo's set-point.
    command: CommandPath,
    /// The pose the servo would hold without contact, rad.
    q_free: JointVector,
    true_force: Vector3<f64>,
    depth: f64,
    tcp_before: Vector3<f64>,
    sensor: SensorChain,
    /// Steps taken (index into the rings).
    steps: usize,
}

/// Where the real surface is against a point: its normal into free space there and the
/// depth of the point below it (negative above).
pub(crate) fn contact_geometry(
    surface: &Surface,
    tilt: &Rotation3<f64>,
    offset: f64,
    p: &Vector3<f64>,
) -> Option<(Vector3<f64>, f64)> {
    match *surface {
        Surface::None => None,
        Surface::Plane { point, normal } => {
            let n = tilt * Vector3::from(normal).normalize();
            Some((n, -(p - Vector3::from(point)).dot(&n) + offset))
        }
        Surface::Cylinder { centre, axis, radius, outside } => {
            let a = tilt * Vector3::from(axis).normalize();
            let d = p - Vector3::from(centre);
            let radial = d - a * a.dot(&d);
            let rho = radial.norm();
            if rho < 1e-12 {
                return None;
            }
            let out = radial / rho;
            Some(if outside { (out, radius + offset - rho) } else { (-out, rho - (radius - offset)) })
        }
    }
}

impl Plant {
    /// A plant at joint angles `q0` (rad), at rest. A planar `task` senses x and y only.
    pub fn new(model: RobotModel, task: TaskSpace, q0: JointVector, settings: PlantSettings) -> Self {
        let mut p = Plant {
            model,
            settings,
            tilt: Rotation3::new(settings.surface_tilt),
            ws: KinematicsWorkspace::new(),
            solve_ws: KinematicsWorkspace::new(),
            q: q0,
            qdot: JointVector::zeros(),
            command: CommandPath::new(&settings, q0),
            q_free: q0,
            true_force: Vector3::zeros(),
            depth: 0.0,
            tcp_before: Vector3::zeros(),
            sensor: SensorChain::new(task, &settings, Vector3::zeros()),
            steps: 0,
        };
        p.ws.compute_pose_and_jacobian(&p.model, &p.q);
        p.tcp_before = p.ws.tcp_position();
        p.update_contact(0.0);
        p.sensor = SensorChain::new(task, &settings, p.true_force);
        let now = p.measure_now(0.0);
        p.sensor.fill(now);
        p
    }

    /// Joint angles θ, rad (the arm's, now; the published state may be older).
    pub fn q(&self) -> &JointVector {
        &self.q
    }

    /// Joint velocities θ̇, rad/s.
    pub fn qdot(&self) -> &JointVector {
        &self.qdot
    }

    /// The servo's set-point, the integrated command, rad (θ itself on a kinematic arm
    /// without servo bandwidth).
    pub fn q_commanded(&self) -> &JointVector {
        &self.command.q_set
    }

    /// TCP position, m.
    pub fn tcp(&self) -> Vector3<f64> {
        self.ws.tcp_position()
    }

    /// The contact force the tool applies (no sensor error), N, base frame.
    pub fn true_force(&self) -> Vector3<f64> {
        self.true_force
    }

    /// The force sensor's latest reading (noise, bias and filter included; before any
    /// state delay), N.
    pub fn sensor_force(&self) -> Vector3<f64> {
        self.sensor.latest()
    }

    /// The real surface's normal into free space at the tool, unit (`None` without one).
    pub fn true_normal(&self) -> Option<Vector3<f64>> {
        contact_geometry(&self.settings.surface, &self.tilt, self.settings.surface_offset, &self.tcp()).map(|(n, _)| n)
    }

    /// True while the tool touches the surface.
    pub fn in_contact(&self) -> bool {
        self.true_force.norm() > 0.0
    }

    /// One raw force-sensor reading, before the sensor's filter: true force plus bias plus
    /// noise, N. Draws from the noise generator, so readings are reproducible for a given
    /// seed and call sequence.
    pub fn measure_force(&mut self) -> Vector3<f64> {
        self.sensor.raw(&self.true_force)
    }

    /// The sensor read `dt` s after the last reading (through its filter), with the arm.
    fn measure_now(&mut self, dt: f64) -> Measured {
        let force = self.sensor.read(&self.true_force, dt);
        Measured {
            q: self.q,
            q_set: self.command.q_set,
            qdot: self.qdot,
            force,
            true_force: self.true_force,
            in_contact: self.in_contact(),
        }
    }

    /// The state sample a plant publishes: θ, θ̇ and the force-sensor reading as measured
    /// `state_delay` periods ago, `seq` and `sim_time` (s) as given, `PLANT_IN_CONTACT` set
    /// from the true force then, and that true force (`PLANT_TRUE_FORCE`: the simulator's
    /// ground truth, for judging the controller), the servos' set-point then
    /// (`PLANT_COMMANDED_Q`). The caller fills in timing, flags of its
    /// own and round-trip figures.
    pub fn sample(&mut self, seq: u64, sim_time: f64) -> PlantState {
        self.sensor.sample(self.steps, self.model.dof(), seq, sim_time)
    }

    /// Applies the joint-velocity command `omega` (rad/s) for `dt` seconds (the arm follows
    /// the command received `command_delay` steps before).
    pub fn step(&mut self, omega: &JointVector, dt: f64) {
        self.steps += 1;
        let command = self.command.arrive(self.steps, omega);
        let n = self.model.dof();
        let q_before = self.q;
        self.tcp_before = self.ws.tcp_position();
        self.command.advance(&command, n, dt);
        let q_set = self.command.q_set;
        let b = self.settings.servo_bandwidth;
        if b > 0.0 {
            let a = (-b * dt).exp();
            self.q_free = q_set + (self.q_free - q_set) * a;
        } else {
            self.q_free = q_set;
        }
        self.q = self.q_free;
        self.update_contact(dt);
        // The exact response when the arm is the command's integral; measured otherwise.
        let exact = self.settings.servo_stiffness == 0.0 && b == 0.0;
        self.qdot = if exact { self.command.velocity } else { (self.q - q_before) / dt };
        let now = self.measure_now(dt);
        self.sensor.record(self.steps, now);
    }

    /// The contact force at the arm's free pose, and the servo's deflection by it.
    fn update_contact(&mut self, dt: f64) {
        let s = self.settings;
        let tilt = self.tilt;
        let servo = s.servo_stiffness;
        let passes = if servo > 0.0 { CONTACT_PASSES } else { 1 };
        let mut wrench = Vector3::zeros();
        let mut depth = 0.0;
        let mut q = self.q_free;
        for _ in 0..passes {
            self.solve_ws.compute_pose_and_jacobian(&self.model, &q);
            let jp = self.solve_ws.jacobian.fixed_rows::<3>(0).into_owned();
            // The free pose's TCP, linearised about the last deflected pose.
            let p_free = self.solve_ws.tcp_position() + jp * (self.q_free - q);
            let Some((n, d_free)) = contact_geometry(&s.surface, &tilt, s.surface_offset, &p_free) else {
                break;
            };
            let compliance = if servo > 0.0 { (jp.transpose() * n).norm_squared() / servo } else { 0.0 };
            let spring = if d_free <= 0.0 {
                0.0
            } else if s.rigid {
                d_free / compliance.max(1e-12)
            } else {
                s.stiffness * d_free / (1.0 + s.stiffness * compliance)
            };
            // The real surface's depth under the force: it yields f/k_s (rigid: none).
            depth = if s.rigid { 0.0 } else { spring / s.stiffness };
            let damping = if dt > 0.0 && spring > 0.0 { s.contact_damping * (depth - self.depth) / dt } else { 0.0 };
            let f = (spring + damping).max(0.0);
            let mut w = n * f;
            if f > 0.0 && s.friction > 0.0 && dt > 0.0 {
                let p_now = self.solve_ws.tcp_position();
                let v = (p_now - self.tcp_before) / dt;
                let slide = v - n * n.dot(&v);
                w -= slide * (s.friction * f / slide.norm().max(SLIP_SPEED));
            }
            wrench = w;
            if servo == 0.0 {
                break;
            }
            q = self.q_free + jp.transpose() * w / servo;
        }
        if servo > 0.0 {
            self.q = q;
        }
        self.depth = depth;
        self.ws.compute_pose_and_jacobian(&self.model, &self.q);
        // The tool applies the opposite of what the surface does to it.
        self.true_force = -wrench;
    }
}
