//! The paper's scenarios run in-process and deterministically: the daemon's control task
//! against the plant, one tick per plant step. The scenario files themselves are
//! `tactus_core::scenario`.

use crate::plant::Plant;
use nalgebra::Vector3;
use tactus_core::config::{invalid, ConfigError, TaskSpace};
use tactus_core::controller::Variant;
use tactus_core::network::SolveStatus;
use tactus_core::task::{ControlTask, Order, OrderKind, OrderOutcome, TaskSettings};
use tactus_core::JointVector;

pub use tactus_core::scenario::{PaperFigures, PlantSection, Scenario};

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
