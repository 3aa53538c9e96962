//! `tactus-sim`'s config: a robot config's `[sim]` section (the simulator's own keys and the
//! plant's, [`PlantSection`]), read once and validated into a [`SimConfig`] that the plant
//! task and the process take.

use serde::Deserialize;
use std::path::Path;
use tactus_core::config::faults::FaultPlan;
use tactus_core::config::file::{fields_of, ConfigFile, Fields};
use tactus_core::config::placement::CpuPlacement;
use tactus_core::config::scenario::EngineKind;
use tactus_core::config::scenario::{PlantSection, PlantSettings};
use tactus_core::config::{invalid, ConfigError};
use tactus_core::control::robot::RobotConfig;
use tactus_core::JointVector;
/// The sections of a robot config tactus-sim reads, with their fields; `[daemon]` is
/// tactusd's, `[fri]` tactus-fri's.
pub const SIM_FILE: [(&str, Option<Fields>); 7] = [
    tactus_core::config::ROBOT_TABLES[0],
    tactus_core::config::ROBOT_TABLES[1],
    tactus_core::config::ROBOT_TABLES[2],
    ("sim", Some(sim_fields)),
    ("daemon", None),
    ("fri", None),
    (tactus_core::config::faults::SECTION, Some(fields_of::<FaultPlan>)),
];

/// True in builds with the `fault-injection` feature (test builds): only they read
/// `[faults]`.
pub const FAULT_INJECTION: bool = cfg!(feature = "fault-injection");

/// `[sim]` section of a robot config: the simulator's own keys, and the plant's keys of a
/// scenario's `[plant]` ([`PlantSection`], the same keys and rules; the stiffness
/// defaults to 1000 N/m here).
#[derive(Debug, Clone, Deserialize)]
pub struct SimSection {
    /// State rate, Hz.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Initial joint angles, rad.
    pub q0: Vec<f64>,
    /// Periods without a command before the simulator holds the arm.
    #[serde(default = "default_hold")]
    pub hold_after_missed: u32,
    /// SCHED_FIFO priority of the plant's loop, 1..=99, above `[daemon] priority`.
    #[serde(default = "default_priority")]
    pub priority: i32,
    /// Where the plant's loop runs: `"last"` (the highest CPU the process may use, where
    /// `[daemon] cpus = "last"` puts `tactus-rt`), `"any"` (or `[]`), or CPU numbers.
    #[serde(default)]
    pub cpus: CpuPlacement,
    /// Play the robot's end of KUKA's FRI to the client at this `ADDR:PORT` instead of
    /// serving the instance (`--fri-robot`).
    #[serde(default)]
    pub fri_robot: Option<String>,
    /// Surface, stiffness, sensor noise and bias, lag, seed.
    #[serde(flatten)]
    pub plant: PlantSection,
}

/// The keys of `[sim]`: its own and the plant's (a flattened struct has no field list of
/// its own for serde to give).
fn sim_fields() -> &'static [&'static str] {
    static FIELDS: std::sync::OnceLock<Vec<&'static str>> = std::sync::OnceLock::new();
    FIELDS.get_or_init(|| {
        let mut all = vec!["rate_hz", "q0", "hold_after_missed", "priority", "cpus", "fri_robot"];
        all.extend_from_slice(fields_of::<PlantSection>());
        all
    })
}

fn default_rate() -> f64 {
    100.0
}
fn default_hold() -> u32 {
    10
}
fn default_priority() -> i32 {
    DEFAULT_PRIORITY
}
/// The plant loop's SCHED_FIFO priority when `[sim]` sets none (see
/// [`tactus_core::config::placement::DEFAULT_SIM_PRIORITY`]: above `tactus-rt`'s).
pub const DEFAULT_PRIORITY: i32 = tactus_core::config::placement::DEFAULT_SIM_PRIORITY;
/// Surface stiffness when `[sim]` sets none, N/m.
const DEFAULT_STIFFNESS: f64 = 1000.0;

/// A validated simulator set-up.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// The robot.
    pub robot: RobotConfig,
    /// Period, s.
    pub period: f64,
    /// Initial angles.
    pub q0: JointVector,
    /// Hold after this many silent periods.
    pub hold_after_missed: u32,
    /// Plant settings.
    pub plant: PlantSettings,
    /// SCHED_FIFO priority of the loop.
    pub priority: i32,
    /// Where the loop runs.
    pub cpus: CpuPlacement,
    /// Faults to inject (`[faults]`, fault-injection builds only).
    pub faults: Option<FaultPlan>,
    /// `[sim] fri_robot`: the FRI client to play the robot to.
    pub fri_robot: Option<std::net::SocketAddr>,
}

impl SimConfig {
    /// Loads the robot and its `[sim]` section; `rate_hz` overrides the file's rate.
    pub fn load(path: &Path, rate_hz: Option<f64>) -> Result<Self, ConfigError> {
        Self::load_on(path, rate_hz, None)
    }

    /// [`SimConfig::load`] with `engine` over the file's `[sim] engine` (validated as if the
    /// file said it).
    pub fn load_on(path: &Path, rate_hz: Option<f64>, engine: Option<EngineKind>) -> Result<Self, ConfigError> {
        Self::check_on(path, rate_hz, engine).map_err(|mut errors| errors.remove(0))
    }

    /// Reads `path` once and validates what tactus-sim reads of it, collecting every error:
    /// unknown names, then the robot's and the `[sim]` section's first broken rule.
    pub fn check(path: &Path, rate_hz: Option<f64>) -> Result<Self, Vec<ConfigError>> {
        Self::check_on(path, rate_hz, None)
    }

    fn check_on(path: &Path, rate_hz: Option<f64>, engine: Option<EngineKind>) -> Result<Self, Vec<ConfigError>> {
        let file = ConfigFile::read(path).map_err(|e| vec![e])?;
        let mut errors = file.errors(&SIM_FILE);
        let robot = RobotConfig::from_file(&file).map_err(|e| errors.note(e));
        let sim = Self::from_sections(&file, robot.as_ref().ok(), rate_hz, engine).map_err(|e| errors.note(e));
        let faults = FaultPlan::from_file(&file, "tactus-sim", FAULT_INJECTION).map_err(|e| errors.note(e));
        match (robot, sim, faults) {
            (Ok(_), Ok(Some(cfg)), Ok(faults)) if errors.is_empty() => Ok(SimConfig { faults, ..cfg }),
            _ => Err(errors.into_vec()),
        }
    }

    /// The `[sim]` section validated against `robot` (`None` when the robot is invalid:
    /// the section's own errors are still reported).
    fn from_sections(
        file: &ConfigFile,
        robot: Option<&RobotConfig>,
        rate_hz: Option<f64>,
        engine: Option<EngineKind>,
    ) -> Result<Option<Self>, ConfigError> {
        let path = file.path.as_path();
        let missing = || ConfigError::Missing { path: path.display().to_string(), section: "sim" };
        let mut s: SimSection = file.section("sim")?.ok_or_else(missing)?;
        if let Some(e) = engine {
            s.plant.engine = e;
        }
        let Some(robot) = robot else { return Ok(None) };
        let robot = robot.clone();
        let rate = rate_hz.unwrap_or(s.rate_hz);
        if !(rate.is_finite() && (1.0..=10_000.0).contains(&rate)) {
            return Err(invalid(path, "sim.rate_hz", rate, "must lie in [1, 10000] Hz"));
        }
        let n = robot.model.dof();
        if s.q0.len() != n || !s.q0.iter().all(|x| x.is_finite()) {
            return Err(invalid(path, "sim.q0", format!("{:?}", s.q0), format!("needs {n} finite joint angles")));
        }
        if s.hold_after_missed == 0 {
            return Err(invalid(path, "sim.hold_after_missed", 0, "must be at least 1"));
        }
        if !(1..=99).contains(&s.priority) {
            return Err(invalid(path, "sim.priority", s.priority, "SCHED_FIFO priorities are 1 to 99"));
        }
        tactus_core::config::placement::check_priority_order(file)?;

        let plant = s.plant.settings(path, "sim", DEFAULT_STIFFNESS)?;
        let fri_robot = match &s.fri_robot {
            Some(a) => {
                Some(a.parse().map_err(|_| invalid(path, "sim.fri_robot", a, "must be the client's ADDR:PORT"))?)
            }
            None => None,
        };
        let mut q0 = JointVector::zeros();
        q0.rows_mut(0, n).copy_from_slice(&s.q0);
        Ok(Some(SimConfig {
            robot,
            period: 1.0 / rate,
            q0,
            hold_after_missed: s.hold_after_missed,
            plant,
            priority: s.priority,
            cpus: s.cpus,
            faults: None,
            fri_robot,
        }))
    }
}
