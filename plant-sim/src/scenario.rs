//! Scenario files (`configs/scenarios/*.toml`) and their deterministic in-process runs:
//! controller and plant in one loop, one tick per plant step.

use crate::plant::{Plant, PlantSettings, Surface};
use nalgebra::Vector3;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use tactus_core::config::{invalid, parse_toml, read_text, ConfigError, RobotConfig, TaskSpace};
use tactus_core::controller::{ControllerSection, Variant};
use tactus_core::network::SolveStatus;
use tactus_core::setpoint::Setpoint;
use tactus_core::task::{ControlTask, Order, OrderKind, OrderOutcome, TaskSettings};
use tactus_core::JointVector;

/// `[plant]` section of a scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// The real surface.
    pub surface: Surface,
    /// Its stiffness, N/m; defaults to the controller's model `stiffness`.
    pub stiffness: Option<f64>,
    /// Real surface shifted along its normal, m.
    #[serde(default)]
    pub surface_offset: f64,
    /// Joint-velocity time constant, s.
    #[serde(default)]
    pub velocity_lag: f64,
    /// Force-sensor noise, N (standard deviation per axis).
    #[serde(default)]
    pub force_noise: f64,
    /// Force-sensor bias, N.
    #[serde(default)]
    pub force_bias: [f64; 3],
    /// Noise seed.
    #[serde(default)]
    pub seed: u64,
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
    pub controller: ControllerSection,
    /// What the paper reports.
    pub paper: PaperFigures,
}

impl Scenario {
    /// Loads and validates a scenario file; its `robot` path is relative to the file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::load_with(path, &toml::Table::new())
    }

    /// Loads a scenario with `[controller]` keys overridden by `overrides` (applied last).
    pub fn load_with(path: &Path, overrides: &toml::Table) -> Result<Self, ConfigError> {
        let text = read_text(path)?;
        let file: ScenarioFile = parse_toml(path, &text)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let robot_path = dir.join(&file.robot);
        let robot = RobotConfig::load(&robot_path)?;
        // Overlay: the robot config's [controller] table, then the scenario's.
        let robot_text = read_text(&robot_path)?;
        let robot_toml: toml::Table = parse_toml(&robot_path, &robot_text)?;
        let mut table = match robot_toml.get("controller") {
            Some(toml::Value::Table(t)) => t.clone(),
            _ => toml::Table::new(),
        };
        table.extend(file.controller.clone());
        table.extend(overrides.clone());
        let controller: ControllerSection = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| {
            ConfigError::Syntax { path: path.display().to_string(), message: e.to_string() }
        })?;
        let settings = controller.validate(path)?;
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
        let p = &file.plant;
        let stiffness = p.stiffness.unwrap_or(settings.stiffness);
        check_pos("plant.stiffness", stiffness)?;
        for (field, x) in [("plant.velocity_lag", p.velocity_lag), ("plant.force_noise", p.force_noise)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(invalid(path, field, x, "must be finite and ≥ 0"));
            }
        }
        if !p.surface_offset.is_finite() || !p.force_bias.iter().all(|x| x.is_finite()) {
            return Err(invalid(path, "plant", "", "surface_offset and force_bias must be finite"));
        }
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
            plant: PlantSettings {
                surface: p.surface,
                stiffness,
                surface_offset: p.surface_offset,
                velocity_lag: p.velocity_lag,
                force_noise: p.force_noise,
                force_bias: Vector3::from(p.force_bias),
                seed: p.seed,
            },
            controller,
            paper: file.paper,
        })
    }

    /// Number of ticks in a run.
    pub fn ticks(&self) -> usize {
        (self.duration / self.period).round() as usize
    }
}

/// One tick of a run.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// Time, s.
    pub t: f64,
    /// Joint angles, rad.
    pub q: JointVector,
    /// Command, rad/s.
    pub omega: JointVector,
    /// Measured force, N.
    pub force: Vector3<f64>,
    /// True contact force, N.
    pub true_force: Vector3<f64>,
    /// Measured force pressing along the set-point's normal, `−n·F`, N.
    pub pressing_force: f64,
    /// ‖J_pᵀF‖, N·m.
    pub tau_norm: f64,
    /// Per-joint contact torque, N·m.
    pub tau: JointVector,
    /// Tangential position error, m.
    pub pos_err: f64,
    /// Pressing-force error, N.
    pub force_err: f64,
    /// Orientation error, rad.
    pub ori_err: f64,
    /// Solver status.
    pub status: SolveStatus,
    /// Network steps.
    pub iterations: u32,
    /// KKT residual.
    pub residual: f64,
}

/// A limit broken during a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Violation {
    /// Joint index, 0-based.
    pub joint: usize,
    /// `angle`, `velocity` or `torque`.
    pub kind: &'static str,
    /// By how much, in the limit's unit.
    pub excess: f64,
    /// When, s.
    pub t: f64,
}

/// Figures of one run.
#[derive(Debug, Clone)]
pub struct Metrics {
    /// Scenario name.
    pub scenario: String,
    /// Controller.
    pub controller: Variant,
    /// First time in contact, s (None: never).
    pub touch_s: Option<f64>,
    /// ‖τ‖ at t = 0 (after the first tick), N·m.
    pub tau_initial: f64,
    /// ‖τ‖ at the end, N·m.
    pub tau_final: f64,
    /// Time-average ‖τ‖ over the run, N·m.
    pub tau_mean: f64,
    /// Jτ = ∫‖τ‖dt, N·m·s.
    pub j_tau: f64,
    /// Largest tangential position error after settling, m.
    pub max_pos_err_m: f64,
    /// Largest pressing-force error after settling, N.
    pub max_force_err_n: f64,
    /// Largest orientation error after settling, rad (None: planar).
    pub max_ori_err_rad: Option<f64>,
    /// Ticks × joints with a limit broken.
    pub limit_violations: usize,
    /// The worst one.
    pub worst_violation: Option<Violation>,
    /// Mean |Δω| per tick and joint after settling, rad/s.
    pub chatter: f64,
    /// Mean network steps per tick.
    pub mean_iterations: f64,
    /// Largest network steps in a tick.
    pub max_iterations: u32,
    /// Ticks that ended other than converged.
    pub unconverged_ticks: usize,
    /// Ticks on which the command guard changed the controller's command (0 for the
    /// network, which keeps its box; the JMPI baseline's limit breaks are cut here).
    pub guard_interventions: u64,
}

/// A finished run: its trace and figures.
#[derive(Debug, Clone)]
pub struct Run {
    /// Figures.
    pub metrics: Metrics,
    /// One sample per tick.
    pub trace: Vec<Sample>,
}

/// Limit tolerance: numerical noise is not a violation.
const LIMIT_TOL: f64 = 1e-9;

/// Runs `scenario` with `variant`, deterministically: the daemon's own tick
/// ([`ControlTask::process`], guard included) against the plant, one tick per plant step,
/// the scenario's set-point given as the first order (placed on the arm as a client's move is).
pub fn run(scenario: &Scenario, variant: Variant) -> Result<Run, ConfigError> {
    let mut section = scenario.controller.clone();
    section.variant = variant;
    section.period = scenario.period;
    let settings = section.validate(&scenario.path)?;
    let robot = &scenario.robot;
    let refused = |why: String| invalid(&scenario.path, "setpoint", "", why);
    let mut task = ControlTask::new(robot, settings, TaskSettings::default(), 1).map_err(|e| refused(e.to_string()))?;
    let mut plant = Plant::new(robot.model.clone(), robot.task, scenario.q0, scenario.plant);
    let order = Order { generation: 1, kind: OrderKind::Move(scenario.setpoint) };
    let period_ns = (scenario.period * 1e9).round() as u64;
    let n = robot.model.dof();
    let limits = robot.limits;
    let mut trace = Vec::with_capacity(scenario.ticks());
    for k in 0..scenario.ticks() {
        let t = k as f64 * scenario.period;
        let mut state = plant.sample(k as u64 + 1, t);
        state.epoch = 1;
        state.stamp_ns = (k as u64 + 1) * period_ns;
        let out = task.process(&state, Some(&order), state.stamp_ns);
        if let OrderOutcome::Refused(why) = out.order {
            return Err(refused(why.to_string()));
        }
        let command = out.command.ok_or_else(|| refused("the task did not answer a new state".into()))?;
        let omega = JointVector::from_column_slice(&command.omega);
        let (status, controller) = (task.status(), task.controller());
        let force = Vector3::new(state.wrench[0], state.wrench[1], state.wrench[2]);
        let solve = status.solve.ok_or_else(|| refused("the controller did not run".into()))?;
        trace.push(Sample {
            t,
            q: JointVector::from_column_slice(&state.q),
            omega,
            force,
            true_force: plant.true_force(),
            pressing_force: -controller.last_sample().normal.dot(&force),
            tau_norm: status.tau_norm,
            tau: controller.kinematics().tau,
            pos_err: status.pos_err_m,
            force_err: status.force_err_n,
            ori_err: status.ori_err_rad,
            status: solve.status,
            iterations: solve.iterations,
            residual: solve.residual,
        });
        plant.step(&omega, scenario.period);
    }
    let guard_interventions = task.status().guard_interventions;

    let dt = scenario.period;
    let touch_s = trace.iter().find(|s| s.true_force.norm() > 0.0).map(|s| s.t);
    let j_tau: f64 = trace.iter().map(|s| s.tau_norm * dt).sum();
    let settled: Vec<&Sample> = trace.iter().filter(|s| s.t >= scenario.settle).collect();
    let max_of = |f: &dyn Fn(&Sample) -> f64| settled.iter().map(|s| f(s)).fold(0.0, f64::max);
    let mut violations = 0;
    let mut worst: Option<Violation> = None;
    for s in &trace {
        for i in 0..n {
            let checks = [
                ("angle", (limits.position_min[i] - s.q[i]).max(s.q[i] - limits.position_max[i])),
                ("velocity", (limits.velocity_min[i] - s.omega[i]).max(s.omega[i] - limits.velocity_max[i])),
                ("torque", (limits.torque_min[i] - s.tau[i]).max(s.tau[i] - limits.torque_max[i])),
            ];
            for (kind, excess) in checks {
                if excess > LIMIT_TOL {
                    violations += 1;
                    if worst.is_none_or(|w| excess > w.excess) {
                        worst = Some(Violation { joint: i, kind, excess, t: s.t });
                    }
                }
            }
        }
    }
    let mut chatter_sum = 0.0;
    let mut chatter_count = 0usize;
    for w in trace.windows(2) {
        if w[1].t >= scenario.settle {
            chatter_sum += (w[1].omega - w[0].omega).rows(0, n).abs().sum() / n as f64;
            chatter_count += 1;
        }
    }
    let metrics = Metrics {
        scenario: scenario.name.clone(),
        controller: variant,
        touch_s,
        tau_initial: trace.first().map_or(0.0, |s| s.tau_norm),
        tau_final: trace.last().map_or(0.0, |s| s.tau_norm),
        tau_mean: j_tau / scenario.duration,
        j_tau,
        max_pos_err_m: max_of(&|s| s.pos_err),
        max_force_err_n: max_of(&|s| s.force_err.abs()),
        max_ori_err_rad: (robot.task == TaskSpace::Spatial).then(|| max_of(&|s| s.ori_err)),
        limit_violations: violations,
        worst_violation: worst,
        chatter: if chatter_count > 0 { chatter_sum / chatter_count as f64 } else { 0.0 },
        mean_iterations: trace.iter().map(|s| s.iterations as f64).sum::<f64>() / trace.len().max(1) as f64,
        max_iterations: trace.iter().map(|s| s.iterations).max().unwrap_or(0),
        unconverged_ticks: trace.iter().filter(|s| s.status != SolveStatus::Converged).count(),
        guard_interventions,
    };
    Ok(Run { metrics, trace })
}
