//! The arm on a physics engine: MuJoCo, through `mujoco-rs` (the `mujoco` feature).
//!
//! What it models, beyond the kinematic plant:
//! - the links' masses and inertias from the robot's URDF (`<inertial>`), plus a reflected
//!   rotor inertia (`armature`) on every joint;
//! - a position servo on every joint, as the robot's controller runs under FRI's position
//!   mode: torque `K(θ_set − θ) + D(θ̇_set − θ̇)`, `K = servo_stiffness`,
//!   `D = 2ζ√(K·M_ii(θ₀))` (`servo_damping_ratio` ζ), saturated at the URDF's effort limit,
//!   tracking the commanded rates integrated through the period (command delay and velocity
//!   lag as on the kinematic plant);
//! - gravity compensated exactly, as the robot does with correct load data: the model runs
//!   without gravity (so the force sensor needs no load compensation either);
//! - a tool of mass `tool_mass` on a spring along its axis (the last fixed segment of the
//!   URDF chain, ending at the TCP): stiffness `stiffness`, damping `contact_damping`, or
//!   mounted solid (`rigid`); a spherical tip of radius `tool_radius` whose far point is the
//!   TCP;
//! - a rigid surface (plane or outside cylinder, shifted and tilted as configured) with
//!   Coulomb friction `friction` (MuJoCo's soft contact, as stiff as the step allows);
//! - a force-torque sensor between the flange and the tool: what the tool's mount carries
//!   (the contact force and the tool's own inertia), averaged over the period as an
//!   anti-aliased sensor reports it, then the sensor chain of the kinematic plant (noise,
//!   bias, filter, state delay).
//!
//! What it does not: joint friction, gear elasticity, the motors' current loops, gravity
//! compensation errors, contacts of the links themselves, a concave surface.
//!
//! The engine steps at a fixed sub-step, a whole fraction of the period chosen at set-up
//! so the stiffest mode (a servo on its joint's inertia, the tool on its spring) has at
//! least 4 sub-steps per radian (and none is longer than 0.1 ms, [`MAX_SUBSTEP`]); a run is deterministic for a given configuration.

use std::sync::Arc;

use mujoco_rs::prelude::*;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use tactus_core::control::robot::RobotConfig;
use tactus_core::wire::messages::PlantState;
use tactus_core::JointVector;

use crate::plant::{contact_geometry, CommandPath, Measured, PlantSettings, SensorChain, Surface};

/// Sub-steps per radian of the stiffest mode at least.
const STEPS_PER_RADIAN: f64 = 4.0;
/// The longest sub-step, s.
///
/// The tool's tip on the surface is a mode too, and the step rule above does not see it: the
/// contact's time constant is two sub-steps. Chosen when the tip chattered in and out of
/// contact under friction at 0.33–0.5 ms (0.27 N RMS tick to tick on the 100 Hz circle,
/// 0.06 N at 0.1 ms); that chatter was the friction's reference ([`FRICTION_TIME_CONSTANT`]),
/// but with it mended, 0.25 ms still kept the 1 kHz circle's 1 kg tool and friction 0.6
/// less settled than 0.1 ms (tick-to-tick 1.76 against 0.70 N, 0.81 against 0.35 N, measured
/// 2026-12-21 on the friction's 20 ms reference by editing this bound). 0.1 ms costs 12% of a
/// 1 kHz period (`engine_cost`).
const MAX_SUBSTEP: f64 = 1e-4;

/// The time constant of the friction's reference, s.
///
/// MuJoCo's friction, like its normal force, is a soft constraint that drives the sliding
/// velocity to zero with this time constant, within the cone. At the normal's two sub-steps
/// (0.2 ms) a sliding tip's friction asked the arm to stop within a sub-step, and the solver,
/// which trades the cone's normal against its tangent, bought that friction with normal
/// force the tip did not press with: the 50 g tip was thrown off the surface and fell back
/// on its spring every 4–5 sub-steps (contact 21.9 N for one sub-step, none for three, with
/// the flange reading 5.1 N steady; the 1 kHz circle's period-mean force alternated 4.1/6.2
/// N). A pyramidal cone ignores the friction's own reference; with an elliptic one at 20 ms
/// (MuJoCo's default `solref`) the same tip slides in contact every sub-step at 5.07 N, its
/// friction 1.52 N = 0.3 × the normal (the circle at 1 kHz: tick-to-tick change 1.9 → 0.001
/// N RMS), but at friction 0.6 it still bounced during the posture's fast swings (0.35 N
/// tick to tick, settled only after 25 s); at 50 ms it slides clean there too, its friction
/// still exactly 0.6 × the normal; at 200 ms the circle's position error grew sevenfold.
/// Below the cone a tangential load creeps to rest within about this time.
const FRICTION_TIME_CONSTANT: f64 = 0.05;

/// Why the engine's model could not be built.
#[derive(Debug, thiserror::Error)]
pub enum MujocoError {
    /// The URDF could not be read again for its inertias.
    #[error("engine mujoco: URDF {path}: {detail}")]
    Urdf {
        /// The file.
        path: String,
        /// What failed.
        detail: String,
    },
    /// The chain cannot carry the engine's tool.
    #[error("engine mujoco: {0}")]
    Chain(String),
    /// MuJoCo refused the model it was given.
    #[error("engine mujoco: MuJoCo refused the model: {0}")]
    Compile(String),
}

/// The arm, its tool and the surface in MuJoCo.
#[derive(Debug)]
pub struct MujocoPlant {
    data: MjData<Arc<MjModel>>,
    dof: usize,
    settings: PlantSettings,
    tilt: Rotation3<f64>,
    substeps: usize,
    substep: f64,
    tip_geom: i32,
    tcp_site: usize,
    ft_site: usize,
    ft_adr: usize,
    servo_damping: JointVector,
    /// The drives' torque limits, N·m (0: none).
    effort: JointVector,
    command: CommandPath,
    sensor: SensorChain,
    /// The period's mean contact force the tool applies, N, base frame.
    true_force: Vector3<f64>,
    /// The period's mean force on the tool's mount, N, base frame.
    mount_force: Vector3<f64>,
    in_contact: bool,
    /// The arm's joint angles (rad) and rates (rad/s) after the last step.
    q: JointVector,
    qdot: JointVector,
    steps: usize,
    /// Wall time of the last period's sub-steps, and the most any period took, ns.
    cost_ns: (u64, u64),
}

/// One body of the URDF chain as MJCF needs it.
struct ChainBody {
    name: String,
    /// Its frame in the parent's, at zero joint angles.
    pos: [f64; 3],
    quat: UnitQuaternion<f64>,
    /// `(axis, lower, upper, effort)` of its joint, or none (fixed).
    joint: Option<([f64; 3], f64, f64, f64)>,
    inertial: Option<urdf_rs::Inertial>,
}

fn f(x: f64) -> String {
    format!("{x:.9e}")
}

fn v3(v: &[f64]) -> String {
    v.iter().map(|x| f(*x)).collect::<Vec<_>>().join(" ")
}

fn quat(q: &UnitQuaternion<f64>) -> String {
    v3(&[q.w, q.i, q.j, q.k])
}

fn rpy_quat(rpy: &[f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2])
}

/// A rotation taking z onto `n`.
fn z_onto(n: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::z(), n)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI))
}

/// The URDF chain from the base link to the tip link.
fn chain(robot: &RobotConfig) -> Result<Vec<ChainBody>, MujocoError> {
    let path = robot.urdf_path.display().to_string();
    let urdf = urdf_rs::read_file(&robot.urdf_path)
        .map_err(|e| MujocoError::Urdf { path: path.clone(), detail: e.to_string() })?;
    let model = &robot.model;
    let mut bodies = Vec::new();
    let mut link = model.tip_link.clone();
    while link != model.base_link {
        let joint = urdf.joints.iter().find(|j| j.child.link == link).ok_or_else(|| MujocoError::Urdf {
            path: path.clone(),
            detail: format!("no joint leads to link `{link}`"),
        })?;
        let inertial =
            urdf.links.iter().find(|l| l.name == link).map(|l| l.inertial.clone()).filter(|i| i.mass.value > 0.0);
        let movable = match joint.joint_type {
            urdf_rs::JointType::Fixed => None,
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Some((
                [joint.axis.xyz[0], joint.axis.xyz[1], joint.axis.xyz[2]],
                joint.limit.lower,
                joint.limit.upper,
                joint.limit.effort,
            )),
            _ => {
                return Err(MujocoError::Chain(format!(
                    "joint `{}`: only revolute and fixed joints are modelled",
                    joint.name
                )))
            }
        };
        bodies.push(ChainBody {
            name: link.clone(),
            pos: *joint.origin.xyz,
            quat: rpy_quat(&joint.origin.rpy),
            joint: movable,
            inertial,
        });
        link = joint.parent.link.clone();
    }
    bodies.reverse();
    Ok(bodies)
}

/// The MJCF document: the chain, the tool, the surface, the servos and the sensor.
/// `substep`, s.
fn mjcf(
    robot: &RobotConfig,
    bodies: &[ChainBody],
    settings: &PlantSettings,
    substep: f64,
) -> Result<String, MujocoError> {
    let Some((tool, arm)) = bodies.split_last() else {
        return Err(MujocoError::Chain("the chain has no joints".into()));
    };
    if tool.joint.is_some() {
        return Err(MujocoError::Chain(format!(
            "the TCP (link `{}`) must sit at the end of a fixed segment, the tool",
            tool.name
        )));
    }
    let axis = Vector3::from(tool.pos);
    let length = axis.norm();
    let r = settings.dynamics.tool_radius;
    if length <= r {
        return Err(MujocoError::Chain(format!(
            "the tool segment to `{}` is {length} m long; the tip's radius {r} m needs more",
            tool.name
        )));
    }
    let a = axis / length;
    let d = settings.dynamics;
    let mut x = String::new();
    let mu = settings.friction;
    let condim = if mu > 0.0 { 3 } else { 1 };
    // The tip against the surface, the one contact there is, as an explicit pair: the normal
    // as stiff as the sub-step allows (time constant two sub-steps, critically damped), the
    // Coulomb coefficient on an elliptic cone, and friction's own reference at
    // FRICTION_TIME_CONSTANT (only a pair sets it, and only an elliptic cone uses it).
    let contact_pair = format!(
        r#"<contact><pair geom1="tip" geom2="surface" condim="{condim}" friction="{0} {0} 0.005 0.0001 0.0001" solref="{1} 1" solreffriction="{2} 1" solimp="0.95 0.99 0.0001"/></contact>"#,
        f(mu.max(1e-6)),
        f(2.0 * substep),
        f(FRICTION_TIME_CONSTANT)
    );
    // The pair is the only collision: no geom collides by type.
    let no_collision = r#"contype="0" conaffinity="0""#;
    x += &format!(
        r#"<mujoco model="{}"><compiler angle="radian" autolimits="true"/><option timestep="{}" gravity="0 0 0" integrator="implicitfast" cone="elliptic"/><worldbody>"#,
        robot.model.name,
        f(substep)
    );
    let tilt = Rotation3::new(settings.surface_tilt);
    match settings.surface {
        Surface::None => {}
        Surface::Plane { point, normal } => {
            let n = tilt * Vector3::from(normal).normalize();
            let p = Vector3::from(point) + n * settings.surface_offset;
            x += &format!(
                r#"<geom name="surface" type="plane" size="0 0 1" pos="{}" quat="{}" {no_collision}/>"#,
                v3(p.as_slice()),
                quat(&z_onto(&n))
            );
        }
        Surface::Cylinder { centre, axis, radius, outside } => {
            if !outside {
                return Err(MujocoError::Chain("an inside cylinder is concave; MuJoCo's primitives are not".into()));
            }
            let ax = tilt * Vector3::from(axis).normalize();
            x += &format!(
                r#"<geom name="surface" type="cylinder" size="{} 2" pos="{}" quat="{}" {no_collision}/>"#,
                f(radius + settings.surface_offset),
                v3(&centre),
                quat(&z_onto(&ax))
            );
        }
    }
    let mut joint_index = 0usize;
    for b in arm {
        x += &format!(r#"<body name="{}" pos="{}" quat="{}">"#, b.name, v3(&b.pos), quat(&b.quat));
        if let Some(i) = &b.inertial {
            let o = &i.origin;
            let it = &i.inertia;
            // MJCF takes a full inertia in the body's axes: turn the URDF's by its rpy.
            let rot = rpy_quat(&o.rpy).to_rotation_matrix();
            let local = nalgebra::Matrix3::new(it.ixx, it.ixy, it.ixz, it.ixy, it.iyy, it.iyz, it.ixz, it.iyz, it.izz);
            let m = rot.matrix() * local * rot.matrix().transpose();
            x += &format!(
                r#"<inertial pos="{}" mass="{}" fullinertia="{}"/>"#,
                v3(&*o.xyz),
                f(i.mass.value),
                v3(&[m[(0, 0)], m[(1, 1)], m[(2, 2)], m[(0, 1)], m[(0, 2)], m[(1, 2)]])
            );
        }
        if let Some((ax, lo, hi, _)) = b.joint {
            x += &format!(
                r#"<joint name="j{joint_index}" type="hinge" axis="{}" range="{} {}" armature="{}"/>"#,
                v3(&ax),
                f(lo),
                f(hi),
                f(d.armature)
            );
            joint_index += 1;
        }
    }
    // The tool at the last link: its mount (the force sensor's site), the spring along the
    // tool's axis, the tip.
    let tip_centre = a * (length - r);
    x += r#"<body name="tool" pos="0 0 0"><site name="ft"/>"#;
    if !settings.rigid {
        x += &format!(
            r#"<joint name="tool_spring" type="slide" axis="{}" stiffness="{}" damping="{}"/>"#,
            v3(a.as_slice()),
            f(settings.stiffness),
            f(settings.contact_damping)
        );
    }
    let m = d.tool_mass;
    let i_tip = 0.4 * m * r * r;
    x += &format!(
        r#"<inertial pos="{}" mass="{}" diaginertia="{} {} {}"/><geom name="tip" type="sphere" size="{}" pos="{}" {no_collision}/><site name="tcp" pos="{}"/></body>"#,
        v3(tip_centre.as_slice()),
        f(m),
        f(i_tip),
        f(i_tip),
        f(i_tip),
        f(r),
        v3(tip_centre.as_slice()),
        v3(axis.as_slice())
    );
    for _ in arm {
        x += "</body>";
    }
    x += "</worldbody>";
    if !matches!(settings.surface, Surface::None) {
        x += &contact_pair;
    }
    x += "<actuator>";
    // Torque motors: the servo law runs here, each sub-step, so its torque (stiffness and
    // damping together) saturates at the joint's effort limit as a real drive's does.
    let mut k = 0usize;
    for b in arm {
        if b.joint.is_some() {
            x += &format!(r#"<motor name="servo{k}" joint="j{k}" gear="1"/>"#);
            k += 1;
        }
    }
    x += r#"</actuator><sensor><force name="mount" site="ft"/></sensor></mujoco>"#;
    if k != robot.model.dof() {
        return Err(MujocoError::Chain(format!("the chain has {k} joints; the model {}", robot.model.dof())));
    }
    Ok(x)
}

fn compile(xml: &str) -> Result<MjModel, MujocoError> {
    MjModel::from_xml_string(xml).map_err(|e| MujocoError::Compile(e.to_string()))
}

impl MujocoPlant {
    /// The arm of `robot` at rest at `q0`, its tool just as `settings` says, stepped in
    /// periods of `period` s (set-up: allocates, may fail).
    pub fn new(
        robot: &RobotConfig,
        q0: JointVector,
        settings: PlantSettings,
        period: f64,
    ) -> Result<Self, MujocoError> {
        let n = robot.model.dof();
        let bodies = chain(robot)?;
        // First pass: the joint-space inertia at q0, for the servo damping and the step.
        let probe = compile(&mjcf(robot, &bodies, &settings, MAX_SUBSTEP)?)?;
        let mut data = MjData::new(&probe);
        data.qpos_mut()[..n].copy_from_slice(&q0.as_slice()[..n]);
        data.forward();
        let nv = probe.ffi().nv as usize;
        let mut mass = vec![0.0; nv * nv];
        data.full_m(&mut mass).map_err(|e| MujocoError::Compile(format!("{e:?}")))?;
        let k = settings.servo_stiffness;
        let zeta = settings.dynamics.servo_damping_ratio;
        let mut damping = [0.0; 8];
        let mut fastest = 0.0f64;
        for i in 0..n {
            let m_ii = mass[i * nv + i];
            damping[i] = 2.0 * zeta * (k * m_ii).sqrt();
            fastest = fastest.max((k / m_ii).sqrt());
        }
        if !settings.rigid {
            fastest = fastest.max((settings.stiffness / settings.dynamics.tool_mass).sqrt());
        }
        drop(data);
        let longest = MAX_SUBSTEP.min(1.0 / (STEPS_PER_RADIAN * fastest.max(1e-9)));
        let substeps = (period / longest).ceil().max(1.0) as usize;
        let substep = period / substeps as f64;
        let model = Arc::new(compile(&mjcf(robot, &bodies, &settings, substep)?)?);
        let id = |kind: MjtObjBase, name: &str| {
            model.name_to_id(kind, name).ok_or_else(|| MujocoError::Compile(format!("no {name} in the compiled model")))
        };
        let tip_geom = id(MjtObjBase::mjOBJ_GEOM, "tip")? as i32;
        let tcp_site = id(MjtObjBase::mjOBJ_SITE, "tcp")?;
        let ft_site = id(MjtObjBase::mjOBJ_SITE, "ft")?;
        let ft_adr = model.sensor_adr()[id(MjtObjBase::mjOBJ_SENSOR, "mount")?] as usize;
        let mut data = MjData::new(model.clone());
        data.qpos_mut()[..n].copy_from_slice(&q0.as_slice()[..n]);
        data.forward();
        let mut effort = JointVector::zeros();
        for (i, e) in bodies.iter().filter_map(|b| b.joint.map(|j| j.3)).enumerate().take(n) {
            effort[i] = e;
        }
        let mut servo_damping = JointVector::zeros();
        servo_damping.as_mut_slice()[..n].copy_from_slice(&damping[..n]);
        let mut p = MujocoPlant {
            data,
            dof: n,
            settings,
            tilt: Rotation3::new(settings.surface_tilt),
            substeps,
            substep,
            tip_geom,
            tcp_site,
            ft_site,
            ft_adr,
            servo_damping,
            effort,
            command: CommandPath::new(&settings, q0),
            sensor: SensorChain::new(robot.task, &settings, Vector3::zeros()),
            true_force: Vector3::zeros(),
            mount_force: Vector3::zeros(),
            in_contact: false,
            q: q0,
            qdot: JointVector::zeros(),
            steps: 0,
            cost_ns: (0, 0),
        };
        let (contact, mount, touching) = p.forces();
        p.true_force = contact;
        p.mount_force = mount;
        p.in_contact = touching;
        p.sensor = SensorChain::new(robot.task, &settings, p.mount_force);
        let now = p.measure_now(0.0);
        p.sensor.fill(now);
        Ok(p)
    }

    /// Sub-steps per period and their length, s.
    pub fn substeps(&self) -> (usize, f64) {
        (self.substeps, self.substep)
    }

    /// Wall time of the last period's physics and the most any period took, ns.
    pub fn cost_ns(&self) -> (u64, u64) {
        self.cost_ns
    }

    /// The contact force the tool applies now (N, base frame), the force on the tool's mount
    /// (what a flange sensor reads, N, base frame) and whether the tip touches.
    fn forces(&self) -> (Vector3<f64>, Vector3<f64>, bool) {
        let mut on_tool = Vector3::zeros();
        let mut touching = false;
        for (i, c) in self.data.contact().iter().enumerate() {
            let sign = if c.geom2 == self.tip_geom {
                1.0
            } else if c.geom1 == self.tip_geom {
                -1.0
            } else {
                continue;
            };
            let local = self.data.contact_force(i);
            let fr = &c.frame;
            // The contact frame's rows are its axes (normal first); the force is geom1's on
            // geom2.
            let world = Vector3::new(fr[0], fr[1], fr[2]) * local[0]
                + Vector3::new(fr[3], fr[4], fr[5]) * local[1]
                + Vector3::new(fr[6], fr[7], fr[8]) * local[2];
            if local[0] > 0.0 {
                touching = true;
            }
            on_tool += world * sign;
        }
        let s = &self.data.sensordata()[self.ft_adr..self.ft_adr + 3];
        let r = &self.data.site_xmat()[self.ft_site];
        // site_xmat is row-major: world = R · local.
        let local = Vector3::new(s[0], s[1], s[2]);
        let mount = Vector3::new(
            r[0] * local.x + r[1] * local.y + r[2] * local.z,
            r[3] * local.x + r[4] * local.y + r[5] * local.z,
            r[6] * local.x + r[7] * local.y + r[8] * local.z,
        );
        (-on_tool, mount, touching)
    }

    fn measure_now(&mut self, dt: f64) -> Measured {
        let force = self.sensor.read(&self.mount_force, dt);
        Measured {
            q: self.q,
            q_set: self.command.q_set,
            qdot: self.qdot,
            force,
            true_force: self.true_force,
            in_contact: self.in_contact,
        }
    }

    /// The engine's joint angles now, rad.
    fn q_now(&self) -> JointVector {
        let mut q = JointVector::zeros();
        q.as_mut_slice()[..self.dof].copy_from_slice(&self.data.qpos()[..self.dof]);
        q
    }

    /// The engine's joint rates now, rad/s.
    fn qdot_now(&self) -> JointVector {
        let mut v = JointVector::zeros();
        v.as_mut_slice()[..self.dof].copy_from_slice(&self.data.qvel()[..self.dof]);
        v
    }

    /// Joint angles θ, rad.
    pub fn q(&self) -> &JointVector {
        &self.q
    }

    /// Joint velocities θ̇, rad/s.
    pub fn qdot(&self) -> &JointVector {
        &self.qdot
    }

    /// The arm's joint-space inertia at the last step's state, kg·m², row-major over the
    /// arm's joints (the tool's mass moves with the last link; the tool spring's own
    /// coordinate is left out): MuJoCo's own `mj_fullM`, for the controller's model to be
    /// checked against (set-up: allocates).
    pub fn joint_inertia(&self) -> Result<Vec<f64>, MujocoError> {
        let nv = self.data.model().ffi().nv as usize;
        let mut full = vec![0.0; nv * nv];
        self.data.full_m(&mut full).map_err(|e| MujocoError::Compile(format!("{e:?}")))?;
        let n = self.dof;
        Ok((0..n * n).map(|k| full[(k / n) * nv + k % n]).collect())
    }

    /// The servos' set-point, rad.
    pub fn q_commanded(&self) -> &JointVector {
        &self.command.q_set
    }

    /// The true TCP (the tip's far point, spring deflection included), m.
    pub fn tcp(&self) -> Vector3<f64> {
        Vector3::from(self.data.site_xpos()[self.tcp_site])
    }

    /// The period's mean contact force the tool applied, N, base frame.
    pub fn true_force(&self) -> Vector3<f64> {
        self.true_force
    }

    /// The force sensor's latest reading, N.
    pub fn sensor_force(&self) -> Vector3<f64> {
        self.sensor.latest()
    }

    /// The real surface's normal into free space at the tool, unit.
    pub fn true_normal(&self) -> Option<Vector3<f64>> {
        contact_geometry(&self.settings.surface, &self.tilt, self.settings.surface_offset, &self.tcp()).map(|(n, _)| n)
    }

    /// True while the tool touched the surface in the last period.
    pub fn in_contact(&self) -> bool {
        self.in_contact
    }

    /// The state sample, as [`crate::plant::Plant::sample`] describes.
    pub fn sample(&mut self, seq: u64, sim_time: f64) -> PlantState {
        self.sensor.sample(self.steps, self.dof, seq, sim_time)
    }

    /// Applies the joint-velocity command `omega` (rad/s) for `dt` s: the servos track its
    /// integral sub-step by sub-step.
    pub fn step(&mut self, omega: &JointVector, dt: f64) {
        let started = std::time::Instant::now();
        self.steps += 1;
        let command = self.command.arrive(self.steps, omega);
        let n = self.dof;
        let substeps = if (dt - self.substeps as f64 * self.substep).abs() < 1e-12 {
            self.substeps
        } else {
            (dt / self.substep).round().max(1.0) as usize
        };
        let h = dt / substeps as f64;
        let (mut contact, mut mount) = (Vector3::zeros(), Vector3::zeros());
        let mut touching = false;
        for _ in 0..substeps {
            self.command.advance(&command, n, h);
            let (set, rate) = (self.command.q_set, self.command.velocity);
            // The servo: stiffness on the angle's error, damping on the rate's, the sum
            // saturated at the drive's effort limit.
            let (angle, velocity) = (self.q_now(), self.qdot_now());
            let k = self.settings.servo_stiffness;
            for i in 0..n {
                let tau = k * (set[i] - angle[i]) + self.servo_damping[i] * (rate[i] - velocity[i]);
                let limit = self.effort[i];
                self.data.ctrl_mut()[i] = if limit > 0.0 { tau.clamp(-limit, limit) } else { tau };
            }
            self.data.step();
            let (c, m, t) = self.forces();
            contact += c;
            mount += m;
            touching |= t;
        }
        self.true_force = contact / substeps as f64;
        self.mount_force = mount / substeps as f64;
        self.in_contact = touching;
        self.q = self.q_now();
        self.qdot = self.qdot_now();
        let now = self.measure_now(dt);
        self.sensor.record(self.steps, now);
        let took = started.elapsed().as_nanos() as u64;
        self.cost_ns = (took, self.cost_ns.1.max(took));
    }
}
