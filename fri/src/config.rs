//! The `[fri]` section of a robot config, validated once into [`FriConfig`].

use crate::client::JointLimit;
use crate::LBR_JOINTS;
use serde::Deserialize;
use std::net::{IpAddr, SocketAddr};
use std::path::Path;
use tactus_core::config::file::{fields_of, ConfigFile, Fields};
use tactus_core::config::placement::CpuPlacement;
use tactus_core::config::{invalid, ConfigError};
use tactus_core::control::robot::RobotConfig;

/// The sections of a robot config tactus-fri reads, with their fields; `[daemon]` and
/// `[sim]` are the other programs'.
pub const FRI_FILE: [(&str, Option<Fields>); 6] = [
    tactus_core::config::ROBOT_TABLES[0],
    tactus_core::config::ROBOT_TABLES[1],
    tactus_core::config::ROBOT_TABLES[2],
    ("fri", Some(fields_of::<FriSection>)),
    ("daemon", None),
    ("sim", None),
];

/// Where the force in each state comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ForceSource {
    /// The robot's external torque estimate (`monitorData.externalTorque`) through the
    /// model's Jacobian: the tool's wrench by damped least squares.
    #[default]
    ExternalTorque,
    /// An ATI Net F/T sensor between flange and tool, over its RDT stream (`netft`), its
    /// axes the tool's (the URDF's tip link).
    Netft,
}

/// The force's source, validated: [`ForceSource`] with what each needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Force {
    /// The robot's external torque estimate.
    ExternalTorque,
    /// A Net F/T sensor.
    Netft(NetFtSettings),
}

/// `force = "netft"`'s sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetFtSettings {
    /// Its `ADDR:PORT`.
    pub sensor: SocketAddr,
    /// Its counts per N and per N·m.
    pub calibration: crate::netft::Calibration,
    /// The oldest sample a state takes, ns.
    pub max_age_ns: u64,
}

/// What the robot's external torques are the image of, through `Jᵀ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ExternalTorqueSign {
    /// `τ_ext = Jᵀ·F` with `F` the wrench the environment applies to the tool, as
    /// lbr_fri_ros2_stack's `FTEstimator` reads KUKA's estimate (`f_ext = pinv(J)ᵀ·τ_ext`);
    /// the state's wrench (what the tool applies) is then `−F`.
    #[default]
    OnTool,
    /// `τ_ext = Jᵀ·F` with `F` the wrench the tool applies.
    ByTool,
}

/// `[fri]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FriSection {
    /// Where the robot's datagrams arrive, `ADDR:PORT` (the client address and port of
    /// the robot application's `FRIConfiguration`).
    #[serde(default = "default_listen")]
    pub listen: String,
    /// The controller's address (its KONI interface): datagrams from any other are
    /// dropped and counted.
    pub robot: String,
    /// The robot's send period, ms (`FRIConfiguration.setSendPeriodMilliSec`, 1 to 10): a
    /// session whose messages say another is refused by name.
    #[serde(default = "default_send_period")]
    pub send_period_ms: u32,
    /// Longest wait for tactusd's command after a state goes out, µs; past it the answer
    /// holds the last position (the robot grades every answer's timeliness).
    #[serde(default = "default_answer_wait")]
    pub answer_wait_us: u32,
    /// `external-torque`.
    #[serde(default)]
    pub force: ForceSource,
    /// `on-tool` or `by-tool`.
    #[serde(default)]
    pub external_torque_sign: ExternalTorqueSign,
    /// The Net F/T sensor's `ADDR:PORT` (its RDT port is 49152), with `force = "netft"`.
    #[serde(default)]
    pub netft: Option<String>,
    /// The sensor's calibration, counts per N (its web page's "counts per force").
    #[serde(default = "default_counts")]
    pub netft_counts_per_force: f64,
    /// Counts per N·m ("counts per torque").
    #[serde(default = "default_counts")]
    pub netft_counts_per_torque: f64,
    /// Oldest sample a state may take, µs; an older one (or none, or one in error) gives the
    /// state no force: tactusd refuses it, holds, and faults after `fault_after_bad_ticks`.
    #[serde(default = "default_netft_age")]
    pub netft_max_age_us: u32,
    /// Damping λ of the least squares that turns external torques into a wrench, added to
    /// `J·Jᵀ` (m² in its force block): bounds the wrench near a singular pose, and shrinks
    /// it by about λ/σ² elsewhere (σ the Jacobian's smallest singular value: 0.21 at the
    /// paper's start pose, where λ = 0.2 reads a 5 N press as 2.3 N; see docs/src/fri.md).
    #[serde(default = "default_damping")]
    pub wrench_damping: f64,
    /// SCHED_FIFO priority of the session's loop, 1..=99, above `[daemon] priority`.
    #[serde(default = "default_priority")]
    pub priority: i32,
    /// Where the loop runs: `"last"`, `"any"` (or `[]`), or CPU numbers.
    #[serde(default)]
    pub cpus: CpuPlacement,
}

fn default_listen() -> String {
    "0.0.0.0:30200".into()
}
fn default_send_period() -> u32 {
    10
}
fn default_answer_wait() -> u32 {
    500
}
fn default_counts() -> f64 {
    1e6
}
fn default_netft_age() -> u32 {
    5000
}
fn default_damping() -> f64 {
    1e-4
}
fn default_priority() -> i32 {
    85
}

/// A validated tactus-fri set-up.
#[derive(Debug, Clone)]
pub struct FriConfig {
    /// The robot (its model gives the Jacobian for the force).
    pub robot: RobotConfig,
    /// Where we listen.
    pub listen: SocketAddr,
    /// The controller's address.
    pub robot_address: IpAddr,
    /// ms.
    pub send_period_ms: u32,
    /// ns.
    pub answer_wait_ns: u64,
    /// Where the force comes from.
    pub force: Force,
    /// Its sign (the Net F/T's too: `on-tool`, it reads what the surface does to the tool).
    pub external_torque_sign: ExternalTorqueSign,
    /// λ.
    pub wrench_damping: f64,
    /// Each joint's range and speed: the tighter of `[limits]` and the URDF's.
    pub limits: [JointLimit; LBR_JOINTS],
    /// SCHED_FIFO priority.
    pub priority: i32,
    /// Placement.
    pub cpus: CpuPlacement,
}

impl FriConfig {
    /// Reads `path` and validates what tactus-fri reads of it, collecting every error;
    /// `listen` and `robot` override the file's.
    pub fn check(path: &Path, listen: Option<&str>, robot: Option<&str>) -> Result<Self, Vec<ConfigError>> {
        let file = ConfigFile::read(path).map_err(|e| vec![e])?;
        let mut errors = file.errors(&FRI_FILE);
        let cfg = RobotConfig::from_file(&file)
            .map_err(|e| errors.note(e))
            .ok()
            .and_then(|r| Self::from_section(&file, r, listen, robot).map_err(|e| errors.note(e)).ok());
        match cfg {
            Some(cfg) if errors.is_empty() => Ok(cfg),
            _ => Err(errors.into_vec()),
        }
    }

    fn from_section(
        file: &ConfigFile,
        robot: RobotConfig,
        listen: Option<&str>,
        robot_address: Option<&str>,
    ) -> Result<Self, ConfigError> {
        let path = file.path.as_path();
        let s: FriSection = file
            .section("fri")?
            .ok_or_else(|| ConfigError::Missing { path: path.display().to_string(), section: "fri" })?;
        if robot.model.dof() != LBR_JOINTS {
            return Err(invalid(path, "robot.urdf", robot.model.dof(), "FRI drives an LBR: 7 joints"));
        }
        let listen_text = listen.unwrap_or(&s.listen);
        let listen: SocketAddr = listen_text
            .parse()
            .map_err(|_| invalid(path, "fri.listen", listen_text, "must be ADDR:PORT, e.g. 0.0.0.0:30200"))?;
        let robot_text = robot_address.unwrap_or(&s.robot);
        let robot_address: IpAddr = robot_text
            .parse()
            .map_err(|_| invalid(path, "fri.robot", robot_text, "must be the controller's IP address"))?;
        if !(1..=10).contains(&s.send_period_ms) {
            return Err(invalid(path, "fri.send_period_ms", s.send_period_ms, "the robot sends every 1 to 10 ms"));
        }
        if s.answer_wait_us == 0 || u64::from(s.answer_wait_us) * 2 > u64::from(s.send_period_ms) * 1000 {
            return Err(invalid(
                path,
                "fri.answer_wait_us",
                s.answer_wait_us,
                "must be above 0 and at most half the send period",
            ));
        }
        let force = match (s.force, &s.netft) {
            (ForceSource::Netft, None) => {
                return Err(invalid(path, "fri.netft", "(none)", "force = \"netft\" needs the sensor's ADDR:PORT"))
            }
            (ForceSource::Netft, Some(a)) => {
                let addr: SocketAddr = a.parse().map_err(|_| {
                    invalid(path, "fri.netft", a, "must be the sensor's ADDR:PORT, e.g. 192.168.1.1:49152")
                })?;
                for (key, v) in [
                    ("fri.netft_counts_per_force", s.netft_counts_per_force),
                    ("fri.netft_counts_per_torque", s.netft_counts_per_torque),
                ] {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(invalid(path, key, v, "must be a positive count"));
                    }
                }
                if s.netft_max_age_us == 0 {
                    return Err(invalid(path, "fri.netft_max_age_us", 0, "must be above 0"));
                }
                let calibration = crate::netft::Calibration {
                    counts_per_force: s.netft_counts_per_force,
                    counts_per_torque: s.netft_counts_per_torque,
                };
                Force::Netft(NetFtSettings {
                    sensor: addr,
                    calibration,
                    max_age_ns: u64::from(s.netft_max_age_us) * 1000,
                })
            }
            (ForceSource::ExternalTorque, _) => Force::ExternalTorque,
        };
        if !(s.wrench_damping.is_finite() && s.wrench_damping >= 0.0) {
            return Err(invalid(path, "fri.wrench_damping", s.wrench_damping, "must be finite and ≥ 0"));
        }
        if !(1..=99).contains(&s.priority) {
            return Err(invalid(path, "fri.priority", s.priority, "SCHED_FIFO priorities are 1 to 99"));
        }
        let limits = std::array::from_fn(|j| {
            let urdf = robot.model.joints()[j].limits;
            let l = &robot.limits;
            JointLimit {
                lower: l.position_min[j].max(urdf.lower),
                upper: l.position_max[j].min(urdf.upper),
                speed: l.velocity_max[j].min(-l.velocity_min[j]).min(urdf.velocity),
            }
        });
        Ok(FriConfig {
            robot,
            listen,
            robot_address,
            send_period_ms: s.send_period_ms,
            answer_wait_ns: u64::from(s.answer_wait_us) * 1000,
            force,
            external_torque_sign: s.external_torque_sign,
            wrench_damping: s.wrench_damping,
            limits,
            priority: s.priority,
            cpus: s.cpus,
        })
    }
}
