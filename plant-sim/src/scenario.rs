//! The paper's scenarios run in-process and deterministically: the daemon's control task
//! against the plant, one tick per plant step. The scenario files themselves are
//! `tactus_core::config::scenario`.
//!
//! Every figure is judged on what the plant really did (the true force and pose), beside
//! what the sensor said.

use crate::engine::Engine;
use nalgebra::Vector3;
use tactus_core::config::{invalid, ConfigError};
use tactus_core::control::controller::{Residuals, Variant};
use tactus_core::robot::TaskSpace;
use tactus_core::task::{ControlTask, Order, OrderKind, OrderOutcome, TaskSettings};
use tactus_core::wire::messages::{Fault, Mode, TickStatus};
use tactus_core::JointVector;

pub use tactus_core::config::scenario::{PaperFigures, PlantSection, Scenario};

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
    /// True force pressing along the set-point's normal, N.
    pub true_pressing_force: f64,
    /// Commanded pressing force, N.
    pub target_force: f64,
    /// The true TCP position, m.
    pub tcp: Vector3<f64>,
    /// Mode after the tick.
    pub mode: Mode,
    /// Fault after the tick.
    pub fault: Fault,
    /// The reflex retreats.
    pub retreating: bool,
    /// Physical residuals of the command.
    pub residuals: Residuals,
    /// ‖J_pᵀF‖, N·m.
    pub tau_norm: f64,
    /// Per-joint contact torque, N·m.
    pub tau: JointVector,
    /// Tangential position error, m.
    pub pos_err: f64,
    /// The same of the plant's true TCP (the simulator's pose, not the controller's view),
    /// m.
    pub true_pos_err: f64,
    /// Pressing-force error, N.
    pub force_err: f64,
    /// Orientation error, rad.
    pub ori_err: f64,
    /// What the tick's command was worth.
    pub status: TickStatus,
    /// Network steps.
    pub iterations: u32,
    /// KKT residual.
    pub residual: f64,
}

/// A limit broken during a run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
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
    /// Largest pressing-force error after settling, as measured, N.
    pub max_force_err_n: f64,
    /// Largest pressing-force error after settling, of the true force, N.
    pub max_true_force_err_n: f64,
    /// Largest true pressing force over the run, N.
    pub peak_force_n: f64,
    /// Of that, how far above the commanded force, N (0 when never above).
    pub overshoot_n: f64,
    /// From the first touch to the first time the true force stays within 10% of its
    /// target for 0.5 s, s (None: never settled).
    pub touch_to_settle_s: Option<f64>,
    /// Times the tool lost contact after the first touch.
    pub contact_losses: usize,
    /// Reflexes fired.
    pub reflexes: u64,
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
    /// Ticks whose command was `tracking`.
    pub tracking_ticks: usize,
    /// Ticks whose command was `unconverged`.
    pub unconverged_ticks: usize,
    /// Ticks with no feasible command (answered with the safe fallback).
    pub infeasible_ticks: usize,
    /// Ticks whose task asked for more than the joint box allows.
    pub saturated_ticks: usize,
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

/// The daemon's control task against the plant, one tick per plant step: a scenario's run,
/// which tests can also drive tick by tick and give orders to.
#[derive(Debug)]
pub struct Runner {
    task: ControlTask,
    plant: Engine,
    order: Order,
    period: f64,
    ticks: u64,
    /// Plant time, s: accumulated one period per tick, as `tactus-sim` does (so a run
    /// started at the same tick is the same to the last bit).
    time: f64,
    path: std::path::PathBuf,
    /// Planar task: position errors in the x–y plane.
    scenario_planar: bool,
}

impl Runner {
    /// The task and the plant of `scenario` with `variant`, and the scenario's set-point as
    /// the first order (placed on the arm as a client's move is).
    pub fn new(scenario: &Scenario, variant: Variant) -> Result<Self, ConfigError> {
        let mut section = scenario.controller;
        section.variant = variant;
        section.period = scenario.period;
        let settings = section.validate(&scenario.path)?;
        let robot = &scenario.robot;
        let task = ControlTask::new(robot, settings, TaskSettings::default(), 1)
            .map_err(|e| invalid(&scenario.path, "setpoint", "", e.to_string()))?;
        let plant = Engine::new(robot, scenario.q0, scenario.plant, scenario.period)
            .map_err(|e| invalid(&scenario.path, "plant.engine", scenario.plant.engine.name(), e.to_string()))?;
        Ok(Runner {
            task,
            plant,
            order: Order { generation: 1, kind: OrderKind::Move(scenario.setpoint) },
            period: scenario.period,
            ticks: 0,
            time: 0.0,
            path: scenario.path.clone(),
            scenario_planar: robot.task == tactus_core::robot::TaskSpace::Planar,
        })
    }

    /// The same run with its clock started `ticks` periods late, as `tactus-sim`'s is when
    /// the daemon takes the scenario after that many periods of holding still.
    pub fn starting_at_tick(mut self, ticks: u64) -> Self {
        for _ in 0..ticks {
            self.time += self.period;
        }
        self.ticks = ticks;
        self
    }

    /// Gives a new order, taken on the next tick.
    pub fn order(&mut self, kind: OrderKind) {
        self.order = Order { generation: self.order.generation + 1, kind };
    }

    /// The control task, to retune it between ticks as a reload does.
    pub fn task_mut(&mut self) -> &mut ControlTask {
        &mut self.task
    }

    /// The control task.
    pub fn task(&self) -> &ControlTask {
        &self.task
    }

    /// The plant.
    pub fn plant(&self) -> &Engine {
        &self.plant
    }

    /// One tick and one plant step; the sample of the tick. An order refused, or a state not
    /// answered, is an error naming why.
    pub fn tick(&mut self) -> Result<Sample, ConfigError> {
        let refused = |why: String| invalid(&self.path, "setpoint", "", why);
        let k = self.ticks;
        self.ticks += 1;
        let t = self.time;
        self.time += self.period;
        let period_ns = (self.period * 1e9).round() as u64;
        let mut state = self.plant.sample(k + 1, t);
        state.epoch = 1;
        state.stamp_ns = (k + 1) * period_ns;
        let out = self.task.process(&state, Some(&self.order), state.stamp_ns);
        if let OrderOutcome::Refused(why) = out.order {
            return Err(refused(why.to_string()));
        }
        let command = out.command.ok_or_else(|| refused("the task did not answer a new state".into()))?;
        let omega = JointVector::from_column_slice(&command.omega);
        let (status, controller) = (self.task.status(), self.task.controller());
        let force = Vector3::new(state.wrench[0], state.wrench[1], state.wrench[2]);
        let solve = status.solve.ok_or_else(|| refused("the controller did not run".into()))?;
        let sp = *controller.last_sample();
        let normal = sp.normal;
        let along = self.plant.tcp() - sp.position;
        let mut tangential = along - normal * normal.dot(&along);
        if self.scenario_planar {
            tangential.z = 0.0;
        }
        let sample = Sample {
            t,
            q: JointVector::from_column_slice(&state.q),
            omega,
            force,
            true_force: Vector3::from(state.true_force),
            pressing_force: -normal.dot(&force),
            true_pressing_force: -normal.dot(&Vector3::from(state.true_force)),
            target_force: status.target_force_n,
            tcp: self.plant.tcp(),
            mode: status.mode,
            fault: status.fault,
            retreating: status.retreating,
            residuals: status.residuals,
            tau_norm: status.tau_norm,
            tau: controller.kinematics().tau,
            pos_err: status.pos_err_m,
            true_pos_err: tangential.norm(),
            force_err: status.force_err_n,
            ori_err: status.ori_err_rad,
            status: status.tick_status,
            iterations: solve.iterations,
            residual: solve.residual,
        };
        self.plant.step(&omega, self.period);
        Ok(sample)
    }
}

/// True force within this share of its target counts as settled.
const SETTLED_BAND: f64 = 0.1;
/// ... for this long, s.
const SETTLED_FOR: f64 = 0.5;

/// Time from the first touch to the first time the true pressing force stays within
/// [`SETTLED_BAND`] of its target for [`SETTLED_FOR`], s.
pub(crate) fn touch_to_settle(trace: &[Sample], touch: f64) -> Option<f64> {
    let mut since: Option<f64> = None;
    for s in trace.iter().filter(|s| s.t >= touch) {
        let inside = (s.true_pressing_force - s.target_force).abs() < SETTLED_BAND * s.target_force.abs();
        match (inside, since) {
            (true, None) => since = Some(s.t),
            (true, Some(t0)) if s.t - t0 >= SETTLED_FOR => return Some(t0 - touch),
            (false, _) => since = None,
            _ => {}
        }
    }
    None
}

/// Ticks × joints of `trace` with an angle, rate or contact-torque limit broken, and the
/// worst break.
pub(crate) fn limit_violations(
    trace: &[Sample],
    limits: &tactus_core::control::robot::JointLimits,
    n: usize,
) -> (usize, Option<Violation>) {
    let mut violations = 0;
    let mut worst: Option<Violation> = None;
    for s in trace {
        for i in 0..n {
            let checks = [
                ("angle", (limits.position_min[i] - s.q[i]).max(s.q[i] - limits.position_max[i])),
                ("velocity", (limits.velocity_min[i] - s.omega[i]).max(s.omega[i] - limits.velocity_max[i])),
                ("torque", (limits.torque_min[i] - s.tau[i]).max(s.tau[i] - limits.torque_max[i])),
            ];
            let mut broken = false;
            for (kind, excess) in checks {
                if excess > LIMIT_TOL {
                    broken = true;
                    if worst.is_none_or(|w| excess > w.excess) {
                        worst = Some(Violation { joint: i, kind, excess, t: s.t });
                    }
                }
            }
            violations += broken as usize;
        }
    }
    (violations, worst)
}

/// Runs `scenario` with `variant`, deterministically: the daemon's own tick
/// ([`ControlTask::process`], guard and reflexes included) against the plant, one tick per
/// plant step. A figure that comes out NaN fails the run.
pub fn run(scenario: &Scenario, variant: Variant) -> Result<Run, ConfigError> {
    run_traced(scenario, variant, &mut |_| {})
}

/// [`run`], handing every tick's [`TickRecord`] to `on_tick` as `tactus-rt` hands it to
/// the trace (its wake and compute times zero: simulated time has none).
pub fn run_traced(
    scenario: &Scenario,
    variant: Variant,
    on_tick: &mut dyn FnMut(&tactus_core::wire::messages::TickRecord),
) -> Result<Run, ConfigError> {
    let mut runner = Runner::new(scenario, variant)?;
    let n = scenario.robot.model.dof();
    let limits = scenario.robot.limits;
    let robot = &scenario.robot;
    let mut trace = Vec::with_capacity(scenario.ticks());
    for _ in 0..scenario.ticks() {
        trace.push(runner.tick()?);
        on_tick(&runner.task.status().trace_record(0, 0));
    }
    let task = runner.task;
    let guard_interventions = task.status().guard_interventions;

    let dt = scenario.period;
    let touch_s = trace.iter().find(|s| s.true_force.norm() > 0.0).map(|s| s.t);
    let contact_losses =
        trace.windows(2).filter(|w| w[0].true_force.norm() > 0.0 && w[1].true_force.norm() == 0.0).count();
    let peak = trace.iter().max_by(|a, b| a.true_pressing_force.total_cmp(&b.true_pressing_force));
    let j_tau: f64 = trace.iter().map(|s| s.tau_norm * dt).sum();
    let settled: Vec<&Sample> = trace.iter().filter(|s| s.t >= scenario.settle).collect();
    let max_of = |f: &dyn Fn(&Sample) -> f64| {
        settled.iter().map(|s| f(s)).fold(0.0, |a: f64, x| if a.is_nan() || x.is_nan() { f64::NAN } else { a.max(x) })
    };
    let (violations, worst) = limit_violations(&trace, &limits, n);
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
        max_true_force_err_n: max_of(&|s| (s.true_pressing_force - s.target_force).abs()),
        peak_force_n: peak.map_or(0.0, |s| s.true_pressing_force),
        overshoot_n: peak.map_or(0.0, |s| (s.true_pressing_force - s.target_force).max(0.0)),
        touch_to_settle_s: touch_s.and_then(|t| touch_to_settle(&trace, t)),
        contact_losses,
        reflexes: task.status().reflexes,
        max_ori_err_rad: (robot.task == TaskSpace::Spatial).then(|| max_of(&|s| s.ori_err)),
        limit_violations: violations,
        worst_violation: worst,
        chatter: if chatter_count > 0 { chatter_sum / chatter_count as f64 } else { 0.0 },
        mean_iterations: trace.iter().map(|s| s.iterations as f64).sum::<f64>() / trace.len().max(1) as f64,
        max_iterations: trace.iter().map(|s| s.iterations).max().unwrap_or(0),
        tracking_ticks: trace.iter().filter(|s| s.status == TickStatus::Tracking).count(),
        unconverged_ticks: trace.iter().filter(|s| s.status == TickStatus::Unconverged).count(),
        infeasible_ticks: trace.iter().filter(|s| s.status == TickStatus::Infeasible).count(),
        saturated_ticks: trace.iter().filter(|s| s.status == TickStatus::Saturated).count(),
        guard_interventions,
    };
    if let Some(name) = metrics.first_nan() {
        return Err(invalid(&scenario.path, name, "NaN", "a run's figure came out NaN: the run fails"));
    }
    Ok(Run { metrics, trace })
}

impl Metrics {
    /// The name of the first figure that is NaN, if any: a NaN never hides in a maximum.
    pub fn first_nan(&self) -> Option<&'static str> {
        let figures = [
            ("tau_initial", self.tau_initial),
            ("tau_final", self.tau_final),
            ("tau_mean", self.tau_mean),
            ("j_tau", self.j_tau),
            ("max_pos_err_m", self.max_pos_err_m),
            ("max_force_err_n", self.max_force_err_n),
            ("max_true_force_err_n", self.max_true_force_err_n),
            ("max_ori_err_rad", self.max_ori_err_rad.unwrap_or(0.0)),
            ("peak_force_n", self.peak_force_n),
            ("overshoot_n", self.overshoot_n),
            ("touch_to_settle_s", self.touch_to_settle_s.unwrap_or(0.0)),
            ("chatter", self.chatter),
            ("mean_iterations", self.mean_iterations),
        ];
        figures.iter().find(|(_, x)| x.is_nan()).map(|(name, _)| *name)
    }
}
