//! Scenario files (`configs/scenarios/*.toml`): a robot, a start posture, a set-point, the
//! plant it meets (surface, stiffness, sensor errors, lag) and what the paper reports.
//! Validated once here; `tactus-sim reproduce` runs them, `tactus scenario run` and
//! `tactus demo` send their set-points to a daemon.

use crate::config::file::{fields_of, nearest, ConfigFile, Schema};
use crate::config::{invalid, ConfigError};
use crate::control::controller::Variant;
use crate::control::robot::RobotConfig;
use crate::control::setpoint::Setpoint;
use crate::control::settings::ControllerSettings;
use crate::JointVector;
use nalgebra::Vector3;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A contact surface. Normals point from the surface into free space.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Surface {
    /// No surface: the force is always zero.
    None,
    /// Plane through `point` with normal `normal`.
    Plane {
        /// A point of the plane, m.
        point: [f64; 3],
        /// Normal into free space (normalised when used).
        normal: [f64; 3],
    },
    /// Cylinder of radius `radius` around the line through `centre` along `axis`.
    Cylinder {
        /// A point of the axis, m.
        centre: [f64; 3],
        /// Axis direction.
        #[serde(default = "default_axis")]
        axis: [f64; 3],
        /// Radius, m.
        radius: f64,
        /// True when free space is outside (a convex surface).
        #[serde(default = "default_true")]
        outside: bool,
    },
}

fn default_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}
fn default_true() -> bool {
    true
}

/// Most whole periods of transport delay the plant emulates on its state or its command.
pub const MAX_PLANT_DELAY: u32 = 16;

/// Plant settings: the paper's plant (a kinematic arm on a linear spring, a perfect sensor)
/// by default, and every way a real one is wrong, each off at its default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantSettings {
    /// The physics that moves the arm.
    pub engine: EngineKind,
    /// Contact surface (nominal: where the scenario's set-point says it is).
    pub surface: Surface,
    /// Surface stiffness, N/m (ignored when `rigid`).
    pub stiffness: f64,
    /// The surface does not yield at all: the force is whatever the arm's servos push
    /// (needs `servo_stiffness` > 0, the only compliance left).
    pub rigid: bool,
    /// Contact damping along the normal, N·s/m (compliant surfaces only).
    pub contact_damping: f64,
    /// Shift of the real surface along its normal against the nominal one, m (positive:
    /// towards free space, so contact comes earlier).
    pub surface_offset: f64,
    /// Rotation vector tilting the real surface about its point against the nominal one,
    /// rad, base frame (its normal, and a cylinder's axis, turn by it).
    pub surface_tilt: Vector3<f64>,
    /// Coulomb friction coefficient along the surface (the sensor sees the friction force).
    pub friction: f64,
    /// Joint position-servo stiffness, N·m/rad, every joint (0: the paper's kinematic arm,
    /// which moves exactly as commanded). With it the commanded rates integrate into a
    /// set-point the servo tracks, and a contact deflects the arm away from it.
    pub servo_stiffness: f64,
    /// Bandwidth of the position servo, 1/s (0: the arm reaches its set-point at once).
    pub servo_bandwidth: f64,
    /// Time constant of the joint-velocity response, s (0: ideal tracking).
    pub velocity_lag: f64,
    /// Whole periods between a state being measured and being published.
    pub state_delay: u32,
    /// Whole periods between a command arriving and the arm following it.
    pub command_delay: u32,
    /// Standard deviation of the force-sensor noise per axis, N.
    pub force_noise: f64,
    /// Constant force-sensor bias, N.
    pub force_bias: Vector3<f64>,
    /// Time constant of the force sensor's first-order filter, s (0: unfiltered).
    pub force_filter: f64,
    /// Seed of the noise generator.
    pub seed: u64,
    /// What only a physics engine models (the arm's and the tool's mass).
    pub dynamics: Dynamics,
}

/// The joint servos' stiffness the MuJoCo engine takes when none is given, N·m/rad: about
/// an iiwa's under position control.
pub const MUJOCO_SERVO_STIFFNESS: f64 = 2e4;

/// The physics of a simulated plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EngineKind {
    /// The paper's plant and its refinements: kinematics, first-order servos, springs; no
    /// mass.
    #[default]
    Kinematic,
    /// MuJoCo: the URDF's link masses and inertias, joint position servos, a tool of mass
    /// on its spring, contact with friction (`tactus-sim` built with the `mujoco` feature).
    Mujoco,
}

impl EngineKind {
    /// The name a config file and `--engine` use.
    pub fn name(self) -> &'static str {
        match self {
            EngineKind::Kinematic => "kinematic",
            EngineKind::Mujoco => "mujoco",
        }
    }
}

impl std::str::FromStr for EngineKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "kinematic" => Ok(EngineKind::Kinematic),
            "mujoco" => Ok(EngineKind::Mujoco),
            _ => Err(format!("engine `{s}`: expected `kinematic` or `mujoco`")),
        }
    }
}

/// What a physics engine models beyond the kinematic plant (`engine = "mujoco"`; the
/// kinematic engine has no mass and ignores these). Under it the surface is rigid and the
/// tool carries the compliance: `stiffness` and `contact_damping` are the tool's spring
/// along its axis (the last fixed segment to the TCP), `rigid` mounts the tool solid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics {
    /// The tool's mass beyond the flange's spring, kg.
    pub tool_mass: f64,
    /// Radius of the tool's spherical tip, m (its far point is the TCP).
    pub tool_radius: f64,
    /// Reflected rotor inertia added to every joint, kg·m².
    pub armature: f64,
    /// Damping ratio of every joint's position servo at the start pose (its damping
    /// `2ζ√(K·M_ii)` tracks the commanded rate).
    pub servo_damping_ratio: f64,
}

impl Default for Dynamics {
    fn default() -> Self {
        Dynamics { tool_mass: 0.05, tool_radius: 0.005, armature: 0.1, servo_damping_ratio: 0.7 }
    }
}

impl PlantSettings {
    /// The paper's plant: a kinematic arm, `surface` a linear spring of `stiffness` N/m,
    /// a perfect sensor, no delay.
    pub fn ideal(surface: Surface, stiffness: f64) -> Self {
        PlantSettings {
            engine: EngineKind::Kinematic,
            surface,
            stiffness,
            rigid: false,
            contact_damping: 0.0,
            surface_offset: 0.0,
            surface_tilt: Vector3::zeros(),
            friction: 0.0,
            servo_stiffness: 0.0,
            servo_bandwidth: 0.0,
            velocity_lag: 0.0,
            state_delay: 0,
            command_delay: 0,
            force_noise: 0.0,
            force_bias: Vector3::zeros(),
            force_filter: 0.0,
            seed: 0,
            dynamics: Dynamics::default(),
        }
    }
}

/// The plant as configured: a scenario's `[plant]`, and the plant part of a robot
/// config's `[sim]` (the same keys and rules, [`PlantSection::settings`]). Every key but
/// `surface` has a default that leaves the paper's plant.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// The physics: `kinematic` (default) or `mujoco`.
    #[serde(default)]
    pub engine: EngineKind,
    /// The real surface.
    pub surface: Surface,
    /// Its stiffness, N/m; defaults to the controller's model `stiffness`.
    pub stiffness: Option<f64>,
    /// A surface that does not yield (a table, a metal part).
    #[serde(default)]
    pub rigid: bool,
    /// Contact damping, N·s/m.
    #[serde(default)]
    pub contact_damping: f64,
    /// Real surface shifted along its normal, m.
    #[serde(default)]
    pub surface_offset: f64,
    /// Real surface tilted by this rotation vector, rad.
    #[serde(default)]
    pub surface_tilt: [f64; 3],
    /// Coulomb friction coefficient.
    #[serde(default)]
    pub friction: f64,
    /// Joint position-servo stiffness, N·m/rad (engine mujoco: unset is
    /// [`MUJOCO_SERVO_STIFFNESS`]).
    #[serde(default)]
    pub servo_stiffness: f64,
    /// Position-servo bandwidth, 1/s.
    #[serde(default)]
    pub servo_bandwidth: f64,
    /// Joint-velocity time constant, s.
    #[serde(default)]
    pub velocity_lag: f64,
    /// State transport delay, periods.
    #[serde(default)]
    pub state_delay: u32,
    /// Command transport delay, periods.
    #[serde(default)]
    pub command_delay: u32,
    /// Force-sensor noise, N (standard deviation per axis).
    #[serde(default)]
    pub force_noise: f64,
    /// Force-sensor bias, N.
    #[serde(default)]
    pub force_bias: [f64; 3],
    /// Force-sensor filter time constant, s.
    #[serde(default)]
    pub force_filter: f64,
    /// Noise seed.
    #[serde(default)]
    pub seed: u64,
    /// Tool mass, kg (engine mujoco).
    pub tool_mass: Option<f64>,
    /// Tool tip radius, m (engine mujoco).
    pub tool_radius: Option<f64>,
    /// Rotor inertia per joint, kg·m² (engine mujoco).
    pub armature: Option<f64>,
    /// Joint servo damping ratio (engine mujoco).
    pub servo_damping_ratio: Option<f64>,
}

impl PlantSection {
    /// The plant these keys describe, validated: the same keys and rules in a scenario's
    /// `[plant]` and a robot config's `[sim]` (named `section` in errors); an unset
    /// stiffness is `default_stiffness`, N/m.
    pub fn settings(&self, path: &Path, section: &str, default_stiffness: f64) -> Result<PlantSettings, ConfigError> {
        let key = |k: &str| format!("{section}.{k}");
        let stiffness = self.stiffness.unwrap_or(default_stiffness);
        if !(stiffness.is_finite() && stiffness > 0.0) {
            return Err(invalid(path, key("stiffness"), stiffness, "must be finite and greater than zero"));
        }
        for (k, x) in [
            ("velocity_lag", self.velocity_lag),
            ("force_noise", self.force_noise),
            ("force_filter", self.force_filter),
            ("contact_damping", self.contact_damping),
            ("friction", self.friction),
            ("servo_stiffness", self.servo_stiffness),
            ("servo_bandwidth", self.servo_bandwidth),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(invalid(path, key(k), x, "must be finite and ≥ 0"));
            }
        }
        for (k, d) in [("state_delay", self.state_delay), ("command_delay", self.command_delay)] {
            if d > MAX_PLANT_DELAY {
                return Err(invalid(path, key(k), d, format!("must be at most {MAX_PLANT_DELAY} periods")));
            }
        }
        // The engine moves the arm with joint position servos: unset, theirs are an iiwa's.
        let servo_stiffness = if self.engine == EngineKind::Mujoco && self.servo_stiffness == 0.0 {
            MUJOCO_SERVO_STIFFNESS
        } else {
            self.servo_stiffness
        };
        if self.rigid && servo_stiffness == 0.0 {
            return Err(invalid(
                path,
                key("rigid"),
                true,
                format!("a rigid surface against a kinematic arm has no compliance to set a force: give {section}.servo_stiffness"),
            ));
        }
        if !self.surface_offset.is_finite() {
            return Err(invalid(path, key("surface_offset"), self.surface_offset, "must be finite"));
        }
        for (k, v) in [("force_bias", self.force_bias), ("surface_tilt", self.surface_tilt)] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(invalid(path, key(k), format!("{v:?}"), "must be finite"));
            }
        }
        let d = Dynamics::default();
        let dynamics = Dynamics {
            tool_mass: self.tool_mass.unwrap_or(d.tool_mass),
            tool_radius: self.tool_radius.unwrap_or(d.tool_radius),
            armature: self.armature.unwrap_or(d.armature),
            servo_damping_ratio: self.servo_damping_ratio.unwrap_or(d.servo_damping_ratio),
        };
        for (k, x) in [
            ("tool_mass", dynamics.tool_mass),
            ("tool_radius", dynamics.tool_radius),
            ("servo_damping_ratio", dynamics.servo_damping_ratio),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(invalid(path, key(k), x, "must be finite and greater than zero"));
            }
        }
        if !(dynamics.armature.is_finite() && dynamics.armature >= 0.0) {
            return Err(invalid(path, key("armature"), dynamics.armature, "must be finite and ≥ 0"));
        }
        if self.engine == EngineKind::Mujoco {
            if self.servo_bandwidth != 0.0 {
                return Err(invalid(
                    path,
                    key("servo_bandwidth"),
                    self.servo_bandwidth,
                    "engine mujoco's servos have the bandwidth their stiffness, damping and the arm's inertia give: leave it unset",
                ));
            }
            if let Surface::Cylinder { outside: false, .. } = self.surface {
                return Err(invalid(
                    path,
                    key("surface"),
                    "an inside cylinder",
                    "engine mujoco has no concave surface: use a plane or an outside cylinder, or engine kinematic",
                ));
            }
        }
        let tilt = Vector3::from(self.surface_tilt);
        if tilt.norm() >= std::f64::consts::FRAC_PI_2 {
            return Err(invalid(
                path,
                key("surface_tilt"),
                format!("{:?}", self.surface_tilt),
                "must tilt by less than 90°",
            ));
        }
        Ok(PlantSettings {
            engine: self.engine,
            surface: self.surface,
            stiffness,
            rigid: self.rigid,
            contact_damping: self.contact_damping,
            surface_offset: self.surface_offset,
            surface_tilt: tilt,
            friction: self.friction,
            servo_stiffness,
            servo_bandwidth: self.servo_bandwidth,
            velocity_lag: self.velocity_lag,
            state_delay: self.state_delay,
            command_delay: self.command_delay,
            force_noise: self.force_noise,
            force_bias: Vector3::from(self.force_bias),
            force_filter: self.force_filter,
            seed: self.seed,
            dynamics,
        })
    }
}

/// What the paper reports for a scenario, shown beside the reproduction.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperFigures {
    /// Touch-down time, s.
    pub touch_s: Option<f64>,
    /// Final ‖τ‖ with optimisation, N·m.
    pub tau_final_rnn: Option<f64>,
    /// Final ‖τ‖ without optimisation, N·m.
    pub tau_final_noopt: Option<f64>,
    /// Jτ with optimisation.
    pub j_tau_rnn: Option<f64>,
    /// Jτ without optimisation.
    pub j_tau_noopt: Option<f64>,
    /// Relative reduction of Jτ (or of the mean ‖τ‖), 0..1.
    pub reduction: Option<f64>,
    /// Largest position error, m.
    pub max_pos_err_m: Option<f64>,
    /// Largest force error, N.
    pub max_force_err_n: Option<f64>,
    /// Largest orientation error, rad.
    pub max_ori_err_rad: Option<f64>,
    /// What else the paper says.
    #[serde(default)]
    pub notes: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    #[serde(default)]
    description: String,
    robot: PathBuf,
    period: f64,
    duration: f64,
    settle: f64,
    q0: Vec<f64>,
    #[serde(default = "all_variants")]
    controllers: Vec<Variant>,
    setpoint: Setpoint,
    plant: PlantSection,
    #[serde(default)]
    controller: toml::Table,
    #[serde(default)]
    paper: PaperFigures,
}

fn all_variants() -> Vec<Variant> {
    vec![Variant::Rnn, Variant::Noopt, Variant::Jmpi]
}

/// The tables of a scenario file, with the fields of each.
pub const SCENARIO_TABLES: Schema<'static> = &[
    ("name", None),
    ("description", None),
    ("robot", None),
    ("period", None),
    ("duration", None),
    ("settle", None),
    ("q0", None),
    ("controllers", None),
    ("setpoint", Some(fields_of::<Setpoint>)),
    ("plant", Some(fields_of::<PlantSection>)),
    ("controller", Some(fields_of::<ControllerSettings>)),
    ("paper", Some(fields_of::<PaperFigures>)),
];

/// A validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Short name, e.g. `planar-point`.
    pub name: String,
    /// One line on what it shows.
    pub description: String,
    /// File it came from.
    pub path: PathBuf,
    /// The robot.
    pub robot: RobotConfig,
    /// Tick and plant step, s.
    pub period: f64,
    /// Run length, s.
    pub duration: f64,
    /// Metrics "after settling" start at this time, s.
    pub settle: f64,
    /// Initial joint angles, rad.
    pub q0: JointVector,
    /// Controllers to run.
    pub controllers: Vec<Variant>,
    /// The set-point, from t = 0.
    pub setpoint: Setpoint,
    /// The plant.
    pub plant: PlantSettings,
    /// Controller settings (robot config's `[controller]` overlaid by the scenario's).
    pub controller: ControllerSettings,
    /// What the paper reports.
    pub paper: PaperFigures,
}

impl Scenario {
    /// Loads and validates a scenario file; its `robot` path is relative to the file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::load_with(path, &toml::Table::new())
    }

    /// Loads a scenario with `[controller]` keys overridden by `controller` and `[plant]`
    /// keys by `plant` (each applied last; an unknown key is an error naming it).
    pub fn load_overridden(path: &Path, controller: &toml::Table, plant: &toml::Table) -> Result<Self, ConfigError> {
        for key in plant.keys() {
            if !fields_of::<PlantSection>().contains(&key.as_str()) {
                let hint = nearest(key, fields_of::<PlantSection>())
                    .map_or(String::new(), |n| format!(": did you mean `{n}`?"));
                return Err(ConfigError::Unknown {
                    errors: vec![format!("unknown [plant] key `{key}` in --plant{hint}")],
                });
            }
        }
        let mut file = ConfigFile::read(path)?;
        if let Some(toml::Value::Table(t)) = file.table.get_mut("plant") {
            t.extend(plant.clone());
        }
        Self::from_file(&file, controller)
    }

    /// Loads a scenario with `[controller]` keys overridden by `overrides` (applied last).
    pub fn load_with(path: &Path, overrides: &toml::Table) -> Result<Self, ConfigError> {
        Self::from_file(&ConfigFile::read(path)?, overrides)
    }

    fn from_file(scenario_file: &ConfigFile, overrides: &toml::Table) -> Result<Self, ConfigError> {
        let path = scenario_file.path.as_path();
        scenario_file.check_names(SCENARIO_TABLES)?;
        let file: ScenarioFile = scenario_file.whole()?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let robot_path = dir.join(&file.robot);
        // The robot's file, read once: its model and limits, and its [controller] table
        // under the scenario's.
        let robot_file = ConfigFile::read(&robot_path)?;
        robot_file.check_names(&crate::config::ROBOT_TABLES_AND_OTHERS)?;
        let robot = RobotConfig::from_file(&robot_file)?;
        let mut table = match robot_file.table.get("controller") {
            Some(toml::Value::Table(t)) => t.clone(),
            _ => toml::Table::new(),
        };
        table.extend(file.controller.clone());
        table.extend(overrides.clone());
        for key in overrides.keys() {
            if !fields_of::<ControllerSettings>().contains(&key.as_str()) {
                let hint = nearest(key, fields_of::<ControllerSettings>())
                    .map_or(String::new(), |n| format!(": did you mean `{n}`?"));
                return Err(ConfigError::Unknown {
                    errors: vec![format!("unknown [controller] key `{key}` in --set{hint}")],
                });
            }
        }
        let written: ControllerSettings = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| {
            ConfigError::Syntax { path: path.display().to_string(), message: e.to_string() }
        })?;
        let controller = written.validate(path)?;
        let check_pos = |field: &str, x: f64| {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(invalid(path, field, x, "must be finite and greater than zero"))
            }
        };
        check_pos("period", file.period)?;
        check_pos("duration", file.duration)?;
        if !(file.settle.is_finite() && file.settle >= 0.0 && file.settle < file.duration) {
            return Err(invalid(path, "settle", file.settle, "must lie in [0, duration)"));
        }
        let n = robot.model.dof();
        if file.q0.len() != n {
            return Err(invalid(path, "q0", format!("{:?}", file.q0), format!("needs {n} joint angles")));
        }
        let mut q0 = JointVector::zeros();
        for (i, &x) in file.q0.iter().enumerate() {
            if !x.is_finite() {
                return Err(invalid(path, format!("q0[{i}]"), x, "must be finite"));
            }
            q0[i] = x;
        }
        file.setpoint.validate(robot.task).map_err(|e| invalid(path, "setpoint", "", e.to_string()))?;
        let plant = file.plant.settings(path, "plant", controller.stiffness)?;
        if file.controllers.is_empty() {
            return Err(invalid(path, "controllers", "[]", "name at least one of rnn, noopt, jmpi"));
        }
        Ok(Scenario {
            name: file.name,
            description: file.description,
            path: path.to_owned(),
            robot,
            period: file.period,
            duration: file.duration,
            settle: file.settle,
            q0,
            controllers: file.controllers,
            setpoint: file.setpoint,
            plant,
            controller,
            paper: file.paper,
        })
    }

    /// Number of ticks in a run.
    pub fn ticks(&self) -> usize {
        (self.duration / self.period).round() as usize
    }
}
