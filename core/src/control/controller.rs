//! The position-force controller: task rows, inequalities and objective of
//! controller.md sections 3–5 solved each tick by the network of section 6
//! ([`crate::control::network`]), or by the baselines of section 7.
//!
//! Lifecycle (ros2_control style): [`Controller::configure`] may allocate and fails with
//! rich errors; [`Controller::activate`] rejects non-finite state and seeds the
//! orientation reference from the measured pose; [`ActiveController::tick`] is real-time
//! safe: fixed-size state, no allocation, no panic, and a `Copy` status every tick.

use crate::codes::wire_enum;
use crate::control::contact::{ContactEvent, ContactState, Phase};
pub use crate::control::network::Residuals;
use crate::control::network::{self, NetworkState, SolveReport, SolveSettings, SolveStatus, TaskVector, TickProblem};
use crate::control::robot::JointLimits;
use crate::control::robot::RobotConfig;
use crate::control::setpoint::{Setpoint, SetpointError, SetpointSample};
pub use crate::control::settings::{
    ControllerSettings, IntegratorKind, JointReference, StiffnessMode, TouchDown, Variant,
};
use crate::robot::kinematics::{JointVector, KinematicsWorkspace};
use crate::robot::model::{RobotModel, MAX_JOINTS};
use crate::robot::TaskSpace;
use nalgebra::{Matrix3, Rotation3, SMatrix, UnitQuaternion, Vector3};

wire_enum! {
    /// What a controller tick's command is worth, judged in physical units
    /// ([`crate::control::controller::Residuals`] against `[controller]` tolerances).
    pub enum TickStatus {
        /// No controller tick yet (or not controlling).
        None = 0 => "none",
        /// The command meets the task rows and every constraint within the tolerances
        /// (the torque optimum may still be improving: it is a slower, secondary goal).
        Tracking = 1 => "tracking",
        /// The step budget ran out with a residual outside the tolerances.
        Unconverged = 2 => "unconverged",
        /// No command meets every constraint; the command is the safe fallback (no motion
        /// along the surface, a retreat along the normal if the force law asks for one).
        Infeasible = 3 => "infeasible",
        /// The input or the network's result was not finite; the command is zero.
        NonFinite = 4 => "non-finite",
        /// The task asks for more speed than the joint box allows; the command keeps every
        /// constraint and comes as close to the task as it can.
        Saturated = 5 => "saturated",
    }
}

impl TickStatus {
    /// Name of a wire code; `none` for a code this build does not know.
    pub fn name_of(code: u32) -> &'static str {
        TickStatus::from_code(code).map_or("none", TickStatus::name)
    }
}

/// Measured input of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickInput {
    /// Controller time, s (monotonic).
    pub time: f64,
    /// Joint angles θ the tick linearises about, rad: measured, or the servos' set-point
    /// (see [`JointReference`]).
    pub q: JointVector,
    /// Measured contact force `F` the tool applies, N, base frame.
    pub force: Vector3<f64>,
}

/// Task errors of a tick, for telemetry and tests.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TaskErrors {
    /// `‖e_p‖`: tangential position error, m.
    pub position: f64,
    /// Pressing force minus commanded pressing force along the normal, N.
    pub force: f64,
    /// `‖e_o‖`: orientation error, rad (0 for planar arms).
    pub orientation: f64,
}

/// Output of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput {
    /// Joint-velocity command ω, rad/s (zero beyond `dof`).
    pub omega: JointVector,
    /// What the command is worth: `tracking`, `unconverged`, `infeasible` (the command
    /// is then the safe fallback) or `non-finite` (zero).
    pub status: TickStatus,
    /// The command's residuals in physical units.
    pub residuals: Residuals,
    /// The network's numerical outcome with the KKT residual and iteration count.
    pub report: SolveReport,
    /// Task errors at the tick's input.
    pub errors: TaskErrors,
    /// ‖τ‖ = ‖J_pᵀF‖ of the measured force, N·m.
    pub tau_norm: f64,
    /// TCP position at the input, m.
    pub tcp: Vector3<f64>,
}

/// Why activation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ActivateError {
    /// A measured value is NaN or infinite.
    #[error("measured {field} is not finite")]
    NonFinite {
        /// `time`, `q[i]` or `force`.
        field: &'static str,
    },
    /// The set-point failed validation.
    #[error("set-point rejected: {0}")]
    Setpoint(#[from] SetpointError),
}

/// A configured controller: model, limits and settings, not yet running.
#[derive(Debug, Clone)]
pub struct Controller {
    model: RobotModel,
    task: TaskSpace,
    limits: JointLimits,
    settings: ControllerSettings,
}

/// A running controller. [`tick`](Self::tick) is real-time safe.
#[derive(Debug, Clone)]
pub struct ActiveController {
    base: Controller,
    ws: KinematicsWorkspace,
    state: NetworkState,
    problem: TickProblem,
    setpoint: Setpoint,
    orientation_reference: Rotation3<f64>,
    sample: SetpointSample,
    /// The network state holds no warm start (after activation or a reset).
    cold: bool,
    /// The force law's speed along the normal at the last tick, m/s (positive: away from
    /// the surface).
    normal_speed: f64,
    /// The command of the last tick (zero after activation or a reset), rad/s: the
    /// step feed-forward's prediction of the next period's motion.
    last_omega: JointVector,
    /// The TCP's measured positions of the last two ticks, newest first, m (NaN: none since
    /// the (re)activation): the tool's acceleration for its inertia on the sensor.
    tcp_history: [Vector3<f64>; 2],
    /// The TCP at the measured angles for the next tick, m, base frame, when the tick
    /// linearises about the servos' set-point ([`Self::observe_measured_tcp`]).
    measured_tcp: Option<Vector3<f64>>,
    /// The period's second-order motion the task rows took off at this tick: the step
    /// feed-forward's, for `last_omega` ([`Self::refine_step_feedforward`] redoes it for
    /// the command the tick found).
    step_drift: StepDrift,
    /// The torque rate per m/s of true motion along the normal at this tick,
    /// J_pᵀn·K̂ (N·m/s per m/s; zero out of contact or with a fixed stiffness): the
    /// torque-rate rows take the drift's share of that motion as a feed-forward.
    torque_per_normal_speed: JointVector,
    /// Touch-down, tare, stiffness estimate.
    contact: ContactState,
    /// What the contact machine said at the last tick.
    contact_event: ContactEvent,
    /// The last tick pressed less than commanded: the contact-torque limits allow no more.
    torque_limited: bool,
    /// The last commands, newest first, rad/s (the state delay's identification and the
    /// prediction across it).
    command_history: [JointVector; COMMAND_HISTORY],
    /// The last tick's input angles, rad (`None` after activation or a reset).
    previous_q: Option<JointVector>,
    /// Periods the plant's state arrives late, as identified from the set-point's motion.
    state_delay: usize,
    /// Controller time of the last tick, s (`NaN` after activation or a new set-point): the
    /// path's clock stands still by the time between ticks while it waits for the contact.
    last_tick_time: f64,
}

/// Commands kept for the state delay: up to `COMMAND_HISTORY − 1` periods are identified.
const COMMAND_HISTORY: usize = 5;

/// m/s (rad/s): task-row error below which [`network::polish`] leaves the command alone;
/// on a 1e6 N/m surface it is 1 N/s of force.
const POLISH_TOLERANCE: f64 = 1e-6;

/// rad/s: a change of the orientation rows' drift below this does not polish again. A
/// rate error there moves no point the task presses with (the TCP is the position rows'),
/// and the orientation law holds it to this over `k_orientation` (1e-5 rad at 8/s); at
/// the position rows' 1e-6 the steady tick polished twice for µrad.
const ANGULAR_REFINE_TOLERANCE: f64 = 1e-4;

/// Passes of [`ActiveController::refine_step_feedforward`] at most.
const STEP_FEEDFORWARD_PASSES: usize = 2;

impl Controller {
    /// Builds a controller for `robot` with `settings`. May allocate.
    pub fn configure(robot: &RobotConfig, settings: ControllerSettings) -> Self {
        Controller { model: robot.model.clone(), task: robot.task, limits: robot.limits, settings }
    }

    /// The settings.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// Starts the controller at the measured `input` with `setpoint`: validates both,
    /// holds the measured tool orientation and clears the network state.
    pub fn activate(&self, input: &TickInput, setpoint: Setpoint) -> Result<ActiveController, ActivateError> {
        let mut active = ActiveController {
            base: self.clone(),
            ws: KinematicsWorkspace::new(),
            state: NetworkState::new(),
            problem: TickProblem::zeros(),
            setpoint,
            orientation_reference: Rotation3::identity(),
            sample: setpoint.sample(input.time),
            cold: true,
            normal_speed: 0.0,
            last_omega: JointVector::zeros(),
            tcp_history: [Vector3::repeat(f64::NAN); 2],
            measured_tcp: None,
            step_drift: StepDrift::default(),
            torque_per_normal_speed: JointVector::zeros(),
            command_history: [JointVector::zeros(); COMMAND_HISTORY],
            previous_q: None,
            state_delay: 0,
            contact: ContactState::new(&self.settings),
            contact_event: ContactEvent::None,
            torque_limited: false,
            last_tick_time: f64::NAN,
        };
        active.reactivate(input, setpoint)?;
        Ok(active)
    }
}

fn check_input(model: &RobotModel, input: &TickInput) -> Result<(), ActivateError> {
    if !input.time.is_finite() {
        return Err(ActivateError::NonFinite { field: "time" });
    }
    if !input.q.rows(0, model.dof()).iter().all(|x| x.is_finite()) {
        return Err(ActivateError::NonFinite { field: "q" });
    }
    if !input.force.iter().all(|x| x.is_finite()) {
        return Err(ActivateError::NonFinite { field: "force" });
    }
    Ok(())
}

impl ActiveController {
    /// Re-seeds a running controller at `input` with `setpoint` (as [`Controller::activate`]),
    /// without allocating.
    pub fn reactivate(&mut self, input: &TickInput, setpoint: Setpoint) -> Result<(), ActivateError> {
        check_input(&self.base.model, input)?;
        setpoint.validate(self.base.task)?;
        self.ws.compute_pose_and_jacobian(&self.base.model, &input.q);
        self.orientation_reference = self.ws.tcp.rotation;
        self.state = NetworkState::new();
        self.cold = true;
        self.last_omega = JointVector::zeros();
        self.tcp_history = [Vector3::repeat(f64::NAN); 2];
        self.command_history = [JointVector::zeros(); COMMAND_HISTORY];
        self.previous_q = None;
        self.setpoint = setpoint;
        self.sample = setpoint.sample(input.time);
        self.last_tick_time = f64::NAN;
        self.begin_contact(input.time);
        Ok(())
    }

    /// Replaces the set-point; the caller validated it with [`Setpoint::validate`] off the
    /// real-time thread. Real-time safe.
    pub fn set_setpoint(&mut self, setpoint: Setpoint) {
        let time = setpoint.start_time;
        self.setpoint = setpoint;
        self.last_tick_time = f64::NAN;
        self.begin_contact(time);
    }

    /// A new set-point starts its touch-down from the arm as last computed (`self.ws`):
    /// a press approaches (tared first when the tool is surely in free space, above the
    /// margin); no force is free.
    fn begin_contact(&mut self, time: f64) {
        let sp = self.setpoint.sample(time);
        let pressing = self.setpoint.force.peak() > 0.0;
        let height = sp.normal.dot(&(self.ws.tcp_position() - sp.position));
        let free = self.setpoint.surface_margin.is_some_and(|m| height > m);
        // A tool already pressing keeps pressing: no new touch-down for a set-point change.
        let touching = self.contact.phase() == crate::control::contact::Phase::Contact;
        if !(touching && pressing) {
            self.contact.begin(&self.base.settings, pressing, free);
        }
    }

    /// The TCP at the measured joint angles (m, base frame) for the next tick, when it
    /// linearises about the servos' set-point: the tool's acceleration is the arm's, which
    /// lags the set-point. The set-point's own steps at once and then moves at constant
    /// rate: at the planar line's start (its joints stepped to their 2 rad/s limit) it
    /// showed no acceleration after the first tick while the flange accelerated at about
    /// 20 m/s² for 30 ms, and the tare read the 50 g tool's 0.88 N as a bias.
    pub fn observe_measured_tcp(&mut self, tcp: Vector3<f64>) {
        self.measured_tcp = Some(tcp);
    }

    /// Takes a force reading on a tick the controller does not run (idle, faulted): the
    /// sensor's filter and a tare in progress keep going. Real-time safe.
    pub fn sense(&mut self, force: &Vector3<f64>) -> ContactEvent {
        // Not commanding: the arm holds still.
        self.contact.set_tool_inertia(0.0);
        self.contact_event = self.contact.sense(&self.base.settings, force, self.base.settings.period);
        self.contact_event
    }

    /// Starts a tare: the next `tare_samples` readings become the bias. Real-time safe.
    pub fn start_tare(&mut self) {
        self.contact.start_tare(&self.base.settings);
    }

    /// The contact machine (phase, learned stiffness, tare).
    pub fn contact(&self) -> &ContactState {
        &self.contact
    }

    /// Adds to the last tick's command `omega` (rad/s) the rate that takes the position
    /// servos' lag `lag` back in one period (`lag`: the set-point less the measured angles,
    /// rad, as the plant reported them one tick before the touch), within the joint-rate
    /// limits, and books it as part of the command (the state-delay match and the step's
    /// feed-forward see what was sent) and the contact's height reference moves with it.
    ///
    /// Why: an approach that halts at a touch stops the set-point, but the arm's free pose
    /// trails it by v/bandwidth and runs on into the surface for several ticks (3 µm at
    /// 0.8 mm/s under 300/s servos: 3 N on 1e6 N/m, where the commanded force may be 1 N).
    /// Taking the set-point back to where the pose is stops the arm where it touched.
    /// Real-time safe.
    pub fn take_back_servo_lag(&mut self, lag: &JointVector, omega: &mut JointVector) {
        let t = self.base.settings.period;
        let limits = &self.base.limits;
        let before = *omega;
        for i in 0..self.base.model.dof() {
            let rate = omega[i] - lag[i] / t;
            if rate.is_finite() {
                omega[i] = rate.clamp(limits.velocity_min[i], limits.velocity_max[i]);
            }
        }
        let added = *omega - before;
        let jp = self.ws.jacobian.fixed_rows::<3>(0);
        let shift = self.sample.normal.dot(&(jp * added)) * t;
        self.contact.shift_height_reference(shift);
        self.last_omega = *omega;
        self.command_history[0] = *omega;
    }

    /// True when the last tick pressed less than commanded because the contact-torque
    /// limits (less the rows' margin) allow no more along the normal.
    pub fn torque_limited(&self) -> bool {
        self.torque_limited
    }

    /// What the contact machine said at the last tick.
    pub fn contact_event(&self) -> ContactEvent {
        self.contact_event
    }

    /// Replaces the live-tunable settings (gains, μ, step budget, variant) and the joint
    /// limits, keeping the warm start, the set-point and the orientation reference: a
    /// reload takes effect on the next tick without a jump in the references. The caller
    /// validated both off the real-time thread; the model, task rows and period stay as
    /// configured. Real-time safe.
    pub fn retune(&mut self, settings: ControllerSettings, limits: JointLimits) {
        self.base.settings = ControllerSettings { period: self.base.settings.period, ..settings };
        self.base.limits = limits;
    }

    /// The joint limits in force.
    pub fn limits(&self) -> &JointLimits {
        &self.base.limits
    }

    /// Changes the network's step budget per tick (`max_iterations`), keeping the warm
    /// start: for benchmarks and studies of what the budget costs. Real-time safe.
    pub fn set_solve_budget(&mut self, max_iterations: u32) {
        self.base.settings.max_iterations = max_iterations.max(1);
    }

    /// Replaces the held tool orientation, base frame. Real-time safe.
    pub fn set_orientation_reference(&mut self, r: Rotation3<f64>) {
        self.orientation_reference = r;
    }

    /// The active set-point.
    pub fn setpoint(&self) -> &Setpoint {
        &self.setpoint
    }

    /// The set-point as sampled at the last tick.
    pub fn last_sample(&self) -> &SetpointSample {
        &self.sample
    }

    /// The model.
    pub fn model(&self) -> &RobotModel {
        &self.base.model
    }

    /// The settings.
    pub fn settings(&self) -> &ControllerSettings {
        &self.base.settings
    }

    /// The QP posed at the last tick (for oracles and diagnostics).
    pub fn problem(&self) -> &TickProblem {
        &self.problem
    }

    /// The network state after the last tick.
    pub fn network_state(&self) -> &NetworkState {
        &self.state
    }

    /// Kinematics of the last tick's input.
    pub fn kinematics(&self) -> &KinematicsWorkspace {
        &self.ws
    }

    /// Computes the joint-velocity command for `input`.
    ///
    /// Real-time safe: no allocation, no lock, no panic. Non-finite input gives a zero
    /// command with [`SolveStatus::NonFinite`] and clears the warm start.
    pub fn tick(&mut self, input: &TickInput) -> TickOutput {
        if check_input(&self.base.model, input).is_err() {
            return self.non_finite();
        }
        let predicted = self.across_delay(input);
        let input = &predicted;
        let errors = self.pose_problem(input);
        let report = match self.base.settings.variant {
            Variant::Rnn | Variant::Noopt => {
                let mut solve = self.base.settings.solve();
                if self.cold {
                    solve.max_iterations = self.base.settings.cold_start_iterations;
                }
                let mut report = network::solve(&self.problem, &mut self.state, &solve);
                // Catching up: a tick whose command misses the physical tolerances (a fast
                // change of the optimum, a posture swing) gets up to `catch_up_iterations`
                // more steps, checked in rounds of the normal budget.
                let tolerances = self.base.settings.tolerances();
                let mut extra = self.base.settings.catch_up_iterations;
                while extra > 0
                    && matches!(report.status, SolveStatus::IterationLimit)
                    && !self.problem.residuals(&self.state.omega).within(&tolerances)
                {
                    let round = solve.max_iterations.min(extra);
                    extra -= round;
                    let more = network::solve(
                        &self.problem,
                        &mut self.state,
                        &SolveSettings { max_iterations: round, ..solve },
                    );
                    report = SolveReport { iterations: report.iterations + more.iterations, ..more };
                }
                report
            }
            Variant::Jmpi => self.jmpi(),
        };
        self.cold = false;
        if !self.state.omega.iter().all(|x| x.is_finite()) {
            return self.non_finite();
        }
        let mut omega = self.state.omega;
        // Post-processing of the network's command; the network keeps its own state as the
        // next tick's warm start (fed back, a bounded command is a state the network did
        // not reach and it spends the next tick's steps, and the catch-up's, undoing it).
        let network = matches!(self.base.settings.variant, Variant::Rnn | Variant::Noopt);
        if network && !matches!(report.status, SolveStatus::Infeasible | SolveStatus::NonFinite) {
            if self.base.settings.polish {
                network::polish(&self.problem, &mut omega, &self.sample.normal, POLISH_TOLERANCE);
            }
            if self.base.settings.max_self_motion_rate > 0.0 {
                network::bound_self_motion(&self.problem, &mut omega, self.base.settings.max_self_motion_rate);
            }
            if self.base.settings.step_feedforward && self.base.settings.polish {
                self.refine_step_feedforward(&mut omega);
            }
        }
        let (status, residuals) = if report.status == SolveStatus::Infeasible {
            // No command meets every constraint: the network's clipped-dual compromise is an
            // arbitrary command (controller.md section 11), so it never leaves. The fallback
            // keeps the tool where it is along the surface and lets the force law retreat.
            omega = self.fallback(self.normal_speed.max(0.0));
            self.state.omega = omega;
            (TickStatus::Infeasible, self.problem.residuals(&omega))
        } else {
            let residuals = self.problem.residuals(&omega);
            let status = if report.status == SolveStatus::Saturated {
                TickStatus::Saturated
            } else if residuals.within(&self.base.settings.tolerances()) {
                TickStatus::Tracking
            } else {
                TickStatus::Unconverged
            };
            (status, residuals)
        };
        if status != TickStatus::Tracking {
            self.contact.hold_integral();
            let r = self.problem.task_jacobian * omega - self.problem.task_rate;
            let n = self.sample.normal;
            let along: f64 = (0..self.problem.position_rows.min(3)).map(|k| n[k] * r[k]).sum();
            self.contact.executed(along, self.base.settings.period);
        }
        self.issued(omega);
        TickOutput {
            omega,
            status,
            residuals,
            report,
            errors,
            tau_norm: self.ws.tau.norm(),
            tcp: self.ws.tcp_position(),
        }
    }

    /// The safe command at `input`: move the tool along the set-point's normal at
    /// `normal_speed` m/s (positive: away from the surface), with no motion along the
    /// surface and no rotation, inside the joint box; the reflex's retreat. Sets up the
    /// tick's problem as [`tick`](Self::tick) does (errors, ‖τ‖) but leaves the network's
    /// warm start alone. Real-time safe.
    pub fn safe_command(&mut self, input: &TickInput, normal_speed: f64) -> TickOutput {
        if check_input(&self.base.model, input).is_err() {
            return self.non_finite();
        }
        let predicted = self.across_delay(input);
        let errors = self.pose_problem(&predicted);
        let omega = self.fallback(normal_speed);
        self.issued(omega);
        TickOutput {
            omega,
            status: TickStatus::Infeasible,
            residuals: self.problem.residuals(&omega),
            report: SolveReport { status: SolveStatus::Infeasible, residual: 0.0, iterations: 0 },
            errors,
            tau_norm: self.ws.tau.norm(),
            tcp: self.ws.tcp_position(),
        }
    }

    /// `ω = J̃ᵀ(J̃J̃ᵀ + δI)⁻¹ṽ` for the task rate ṽ = (n·`normal_speed`, 0): exactly the
    /// normal motion, none along the surface, no rotation; then scaled as a whole into the
    /// joint box (the direction is kept), and clipped only where the box excludes rest (a
    /// joint past its limit, which the box sends back).
    fn fallback(&self, normal_speed: f64) -> JointVector {
        let p = &self.problem;
        let mut rate = TaskVector::zeros();
        let n = self.sample.normal;
        for r in 0..p.position_rows {
            rate[r] = n[r] * normal_speed;
        }
        // Joints the box stops are held at their bound and the rest take over the task rate
        // (a few rounds of clamping and redistribution: a uniform scaling alone stalls the
        // whole retreat when one joint sits at a limit).
        let mut fixed = [false; MAX_JOINTS];
        let mut omega = JointVector::zeros();
        for _ in 0..MAX_JOINTS.min(4) {
            let mut free = p.task_jacobian;
            for (i, &held) in fixed.iter().enumerate() {
                if held {
                    free.column_mut(i).fill(0.0);
                }
            }
            let mut jj: SMatrix<f64, 6, 6> = free * free.transpose();
            for r in 0..6 {
                jj[(r, r)] += if r < p.task_rows { 1e-9 } else { 1.0 };
            }
            let target = rate - p.task_jacobian * omega;
            let y = jj.cholesky().map_or(TaskVector::zeros(), |ch| ch.solve(&target));
            let step = free.transpose() * y;
            let mut clamped = false;
            for i in 0..p.joints {
                if fixed[i] {
                    continue;
                }
                let w = omega[i] + step[i];
                let bounded = w.max(p.omega_min[i]).min(p.omega_max[i]);
                if bounded != w {
                    fixed[i] = true;
                    clamped = true;
                }
                omega[i] = bounded;
            }
            if !clamped {
                break;
            }
        }
        let mut scale: f64 = 1.0;
        for i in 0..p.joints {
            let (lo, hi, w) = (p.omega_min[i], p.omega_max[i], omega[i]);
            if lo <= 0.0 && hi >= 0.0 {
                if w > hi {
                    scale = scale.min(hi / w);
                } else if w < lo {
                    scale = scale.min(lo / w);
                }
            }
        }
        omega *= scale.max(0.0);
        for i in 0..p.joints {
            omega[i] = omega[i].max(p.omega_min[i]).min(p.omega_max[i]);
        }
        if !omega.iter().all(|x| x.is_finite()) {
            return JointVector::zeros();
        }
        omega
    }

    /// The step feed-forward for the command the tick found: the rows took off the
    /// curvature drift of the last command, which is the next period's only while the
    /// command stays; where the torque optimisation's self-motion slows (on the iiwa circle
    /// from 0.78 to 0.23 rad/s in 70 ms), the drift of the new command differs by up to
    /// µm a period, which a rigid table turns into newtons. The drift of `omega` replaces
    /// it in the position rows, and the polish and the self-motion bound run again on them.
    fn refine_step_feedforward(&mut self, omega: &mut JointVector) {
        // Each pass's correction changes the drift again by the curvature times the
        // correction: on the first tick after activation (from a zero last command) two
        // passes leave 6.2e-8 m/s where one left 4.5e-6 (`cargo test --release -p tactus-core
        // --test post_process feed_forward_is -- --nocapture`); a steady tick stops after the
        // first check.
        for _ in 0..STEP_FEEDFORWARD_PASSES {
            let settings = &self.base.settings;
            let drift = StepDrift::of(&self.base.model, &self.ws, self.base.task, omega, settings.period);
            let change = drift.linear - self.step_drift.linear;
            let turn = drift.angular - self.step_drift.angular;
            if change.amax() <= POLISH_TOLERANCE && turn.amax() <= ANGULAR_REFINE_TOLERANCE {
                return;
            }
            let mp = self.problem.position_rows;
            for r in 0..mp.min(3) {
                self.problem.task_rate[r] -= change[r];
            }
            if self.base.task.has_orientation() {
                for r in 0..3 {
                    self.problem.task_rate[mp + r] -= turn[r];
                }
            }
            // The torque rows' feed-forward of the drift along the normal, likewise.
            self.problem.offset_torque_rate(&(self.torque_per_normal_speed * self.sample.normal.dot(&change)));
            self.step_drift = drift;
            network::polish(&self.problem, omega, &self.sample.normal, POLISH_TOLERANCE);
            if settings.max_self_motion_rate > 0.0 {
                network::bound_self_motion(&self.problem, omega, settings.max_self_motion_rate);
            }
        }
    }

    /// Records `omega` as this tick's command.
    fn issued(&mut self, omega: JointVector) {
        self.last_omega = omega;
        self.command_history.copy_within(0..COMMAND_HISTORY - 1, 1);
        self.command_history[0] = omega;
    }

    /// `input` with its angles carried across the plant's state delay. The servos'
    /// set-point integrates the commands exactly (θ_set ← θ_set + T·ω), so between two states
    /// it moved by T times the command of `d + 1` ticks ago when the state is `d` periods
    /// late: the delay is the `d` that matches (to 1e-6 of the motion, on a moving arm; it
    /// stays as it was otherwise), and the angles now are the reported ones plus T times the
    /// `d` commands issued since. Measured angles, which lag their set-point, never match
    /// exactly: no delay is identified and nothing is added. Without it, a state two
    /// periods late under the iiwa circle left the true tool 1.1 mm ahead of its path (the
    /// rows chased where the tool was two periods ago).
    fn across_delay(&mut self, input: &TickInput) -> TickInput {
        let t = self.base.settings.period;
        if let Some(previous) = self.previous_q {
            let moved = input.q - previous;
            let size = moved.amax();
            if size > 1e-9 {
                let mut best = (f64::INFINITY, 0);
                let mut second = f64::INFINITY;
                // The miss of the delay in use (the loop's entry for it).
                let mut current = f64::INFINITY;
                for (d, command) in self.command_history.iter().enumerate() {
                    let miss = (moved - command * t).amax();
                    if d == self.state_delay {
                        current = miss;
                    }
                    if miss < best.0 {
                        second = best.0;
                        best = (miss, d);
                    } else if miss < second {
                        second = miss;
                    }
                }
                // Only a match far better than any other delay's, and a delay that stops
                // matching is dropped: a delay's match is exact (to rounding) at every tick,
                // while a first-order lag of τ is exactly a delay of τ for a command that
                // changes linearly (an approach at constant speed) and stops being one when
                // the command turns. The iiwa circle's 20 ms velocity lag read as two periods
                // on the approach, and kept, put the circle 1 mm (2·T·v) behind its path.
                if best.0 <= 1e-6 * size && best.0 <= 1e-3 * second {
                    self.state_delay = best.1;
                } else if current > 1e-3 * size {
                    self.state_delay = 0;
                }
            }
        }
        self.previous_q = Some(input.q);
        let mut q = input.q;
        for command in &self.command_history[..self.state_delay.min(COMMAND_HISTORY)] {
            q += command * t;
        }
        TickInput { q, ..*input }
    }

    /// The state delay identified, periods.
    pub fn state_delay(&self) -> usize {
        self.state_delay
    }

    fn non_finite(&mut self) -> TickOutput {
        self.state = NetworkState::new();
        self.cold = true;
        self.last_omega = JointVector::zeros();
        self.command_history = [JointVector::zeros(); COMMAND_HISTORY];
        self.previous_q = None;
        TickOutput {
            omega: JointVector::zeros(),
            status: TickStatus::NonFinite,
            residuals: Residuals { linear: f64::NAN, angular: f64::NAN, joint_rate: f64::NAN, torque_rate: f64::NAN },
            report: SolveReport { status: SolveStatus::NonFinite, residual: f64::NAN, iterations: 0 },
            errors: TaskErrors { position: f64::NAN, force: f64::NAN, orientation: f64::NAN },
            tau_norm: f64::NAN,
            tcp: Vector3::from_element(f64::NAN),
        }
    }

    /// Fills `self.problem` for `input` (controller.md sections 3–5) and returns the task errors.
    /// After it, `self.ws.tau` holds `J_pᵀF` of the measured force.
    fn pose_problem(&mut self, input: &TickInput) -> TaskErrors {
        let Controller { model, task, limits, settings } = &self.base;
        let n = model.dof();
        let mp = task.position_rows();
        // The path waits for the contact: its clock stands still by the time since the last
        // tick while the contact machine (as the last tick left it) approaches, dwells or
        // searches, and the held point's velocity is none. Else a slow touch meets the
        // surface wherever the path has got to: the iiwa circle at 0.45 mm/s touched a
        // surface tilted 3° at 48 s, sliding at 5 cm/s while the surface rose under it at
        // 2.6 mm/s, and overshot 72–146%.
        let holding =
            settings.path_waits_for_contact && settings.touch_down == TouchDown::Guarded && self.contact.holds_path();
        let elapsed = input.time - self.last_tick_time;
        if holding && elapsed > 0.0 && elapsed.is_finite() {
            self.setpoint.hold_path(elapsed);
        }
        self.last_tick_time = input.time;
        let mut sp = self.setpoint.sample(input.time);
        if holding {
            sp.velocity = Vector3::zeros();
        }
        self.sample = sp;
        self.ws.compute_pose_and_jacobian(model, &input.q);
        let learned = settings.stiffness_mode == StiffnessMode::Learned;
        // c = Hᵀ J_pᵀ Fd and H = ∂(J_pᵀFd)/∂θ from the commanded force (paper eq. 12–13).
        self.ws.compute_force_hessian(model, &sp.force);
        let cost = if settings.variant == Variant::Noopt { JointVector::zeros() } else { self.ws.torque_norm_gradient };
        let j = self.ws.jacobian;
        let jp = j.fixed_rows::<3>(0).into_owned();
        // Task rows (eq. 15–16 corrected, force rows divided by kf; controller.md section 3).
        let nn = sp.normal * sp.normal.transpose();
        let tangent = Matrix3::identity() - nn;
        let mut p = self.ws.tcp_position();
        let mut pd = sp.position;
        let mut force = input.force;
        if *task == TaskSpace::Planar {
            p.z = 0.0;
            pd.z = 0.0;
            force.z = 0.0;
        }
        // τ = J_pᵀF of the measured force, in the task's own space (planar: x, y only).
        let tau = jp.transpose() * force;
        let e_pos = tangent * (p - pd);
        // The tool's inertia on the sensor: its mass times the TCP's measured acceleration
        // (the second difference of its last three positions; unknown, NaN, after a
        // (re)activation). A tare takes no reading under it.
        let tcp_now = self.measured_tcp.take().unwrap_or_else(|| self.ws.tcp_position());
        let [last, before] = self.tcp_history;
        self.tcp_history = [tcp_now, last];
        let accel = (tcp_now - last * 2.0 + before) / (settings.period * settings.period);
        let inertia = if settings.tool_mass > 0.0 { settings.tool_mass * accel.norm() } else { 0.0 };
        self.contact.set_tool_inertia(inertia);
        // The force loop's normal speed. Before contact F = 0 and it asks for k·|Fd|/kf
        // towards the surface; bounded, so a large force set-point cannot turn into a fast
        // impact (controller.md section 3: touch-down needs a bounded approach policy).
        self.contact_event = self.contact.sense(settings, &force, settings.period);
        // The pressing force the contact-torque limits allow, with the margin the torque rows
        // keep: τ = J_pᵀF = −f·J_pᵀn along the normal, so each joint bounds f. A press past it
        // aims there instead (the rows alone then trade the force row against the torque
        // rows, and the network's compromise crept over the limit into the reflex).
        let mut force_target = -sp.normal.dot(&sp.force);
        let mut force_rate = -sp.normal.dot(&sp.force_rate);
        if settings.torque_margin > 0.0 {
            let keep = 1.0 - settings.torque_margin;
            let per_newton = jp.transpose() * sp.normal;
            let mut allowed = f64::INFINITY;
            for i in 0..n {
                let lever = -per_newton[i];
                let limit = if lever > 0.0 { limits.torque_max[i] } else { -limits.torque_min[i] };
                if lever.abs() > 1e-9 {
                    allowed = allowed.min(keep * limit / lever.abs());
                }
            }
            if force_target > allowed {
                force_target = allowed.max(0.0);
                force_rate = 0.0;
            }
        }
        self.torque_limited = force_target < -sp.normal.dot(&sp.force);
        if settings.servo_stiffness > 0.0 {
            // The stiffest push-back a surface can give the TCP along the normal: the servos'
            // compliance seen there, J_p·K⁻¹·J_pᵀ, with the tip held in every direction (a
            // sticking contact; sliding would be softer). A halt takes the tick that reads
            // the touch plus the state's delay.
            // A planar arm's J_p has no row out of its plane, so the compliance is singular
            // there: its pseudo-inverse is the stiffness within the directions the arm moves
            // in (fixed size, no allocation). The inverse left the planar arm with no bound.
            let compliance = jp * jp.transpose() / settings.servo_stiffness;
            let floor = 1e-12 * compliance.trace().abs();
            let stiffest = compliance.pseudo_inverse(floor).map_or(f64::INFINITY, |s| sp.normal.dot(&(s * sp.normal)));
            self.contact.set_arm_stiffness(stiffest, 1 + self.state_delay);
            // With the tool's stiffness known too, the touch's speed follows what meets the
            // surface: the arm's inertia at the TCP along the normal, while it approaches.
            if settings.tool_stiffness > 0.0 && matches!(self.contact.phase(), Phase::Approach | Phase::Lost) {
                let mass = self.ws.mass_matrix(model, settings.joint_armature);
                // The tool gives along its axis (the last joint's frame to the TCP) only.
                let axis = self.ws.body_frames[n - 1].rotation * model.tip.translation.vector;
                let along = axis.normalize().dot(&sp.normal);
                let tool = settings.tool_stiffness / (along * along);
                let tool = if tool.is_nan() { f64::INFINITY } else { tool };
                let arm = self.ws.tcp_inertia_along(&mass, &sp.normal);
                // f64::min takes the cap where the axis lies in the surface (m/0) or is
                // undefined (NaN).
                let tip = (settings.tool_mass / (along * along)).min(arm + settings.tool_mass);
                self.contact.set_touch_dynamics(arm, tool, tip);
            }
        }
        let command = self.contact.normal_speed(
            settings,
            &sp.normal,
            &p,
            &sp.velocity,
            sp.normal.dot(&(p - pd)),
            self.setpoint.surface_margin,
            force_target,
            force_rate,
            settings.k,
            settings.max_normal_speed,
            settings.period,
        );
        if command.event != ContactEvent::None {
            self.contact_event = command.event;
        }
        let normal_speed = command.speed;
        self.normal_speed = normal_speed;
        // The torque-rate rows (eq. 18): the paper's model H·ω + J_pᵀḞd with Fd, or, with a
        // learned stiffness, the measured contact's: ∂(J_pᵀF)/∂θ·ω for the measured F plus
        // the rate from moving into the surface, J_pᵀK̂nnᵀJ_p·ω (controller.md section 11),
        // which exists even when Fd = 0. After the contact machine's tick: this tick's
        // force, phase and stiffness (before, the rows took the last tick's, and the tick
        // of the touch pressed with none).
        self.torque_per_normal_speed = JointVector::zeros();
        let (hessian, mut tau_rate_ff) = if learned {
            let measured = self.ws.force_hessian_at(model, &self.contact.force());
            let n_jp = jp.transpose() * sp.normal;
            self.torque_per_normal_speed = n_jp * self.contact.pressing_stiffness(settings);
            (measured + self.torque_per_normal_speed * n_jp.transpose(), JointVector::zeros())
        } else {
            (self.ws.force_hessian, jp.transpose() * sp.force_rate)
        };
        let mut v_pos = sp.velocity + sp.normal * normal_speed - e_pos * settings.k;
        // The last command held for a period moves the tool by p(θ + ωT) − p(θ) and turns it
        // beyond J_o·ω·T; the rows ask the Jacobian's part, so the rest is taken off their rate.
        self.step_drift = if settings.step_feedforward {
            StepDrift::of(model, &self.ws, *task, &self.last_omega, settings.period)
        } else {
            StepDrift::default()
        };
        v_pos -= self.step_drift.linear;
        // The tool's true motion along the normal is n·(J_p·ω + drift): the torque rows' rate
        // from moving into the surface counts the drift too. Without it, on a rigid table
        // (K̂ 2e6 N/m) the rows read the linear part the feed-forward asks, 1e-4 m/s, as
        // 100 N·m/s of torque rate and refused the polish its correction (the command left
        // its normal row by 1.5e-4 m/s: 4.6 N in one period).
        tau_rate_ff += self.torque_per_normal_speed * sp.normal.dot(&self.step_drift.linear);
        let mut problem = TickProblem::zeros();
        for r in 0..mp {
            problem.task_jacobian.row_mut(r).copy_from(&j.row(r));
            problem.task_rate[r] = v_pos[r];
        }
        let mut e_ori = 0.0;
        if task.has_orientation() {
            // e_o = log(R Rdᵀ), base frame; the quaternion form keeps precision near zero.
            let rel = self.ws.tcp.rotation * self.orientation_reference.transpose();
            let e = UnitQuaternion::from_rotation_matrix(&rel).scaled_axis();
            e_ori = e.norm();
            for r in 0..3 {
                problem.task_jacobian.row_mut(mp + r).copy_from(&j.row(3 + r));
                problem.task_rate[mp + r] = -settings.k_orientation * e[r] - self.step_drift.angular[r];
            }
        }

        // Joint angle and rate box (eq. 17).
        for i in 0..n {
            let margin = settings.limit_margin.min(0.25 * (limits.position_max[i] - limits.position_min[i]));
            let to_min = settings.alpha * (limits.position_min[i] + margin - input.q[i]);
            let to_max = settings.alpha * (limits.position_max[i] - margin - input.q[i]);
            let lo = to_min.max(limits.velocity_min[i]);
            let hi = to_max.min(limits.velocity_max[i]);
            if lo <= hi {
                problem.omega_min[i] = lo;
                problem.omega_max[i] = hi;
            } else {
                // Empty box: θ is beyond a limit by more than the rate allows. Return towards
                // the range at the full permitted rate, which keeps the rate limit.
                let back =
                    if to_max < limits.velocity_min[i] { limits.velocity_min[i] } else { limits.velocity_max[i] };
                problem.omega_min[i] = back;
                problem.omega_max[i] = back;
                problem.box_empty = true;
            }
        }

        // Torque-rate rows (eq. 18): β(τmin − τ) ≤ Hω + J_pᵀḞd ≤ β(τmax − τ), rows normalised.
        for i in 0..MAX_JOINTS {
            if i >= n {
                problem.torque_lower[i] = 1.0;
                problem.torque_upper[i] = 1.0;
                continue;
            }
            let row = hessian.row(i);
            let len = row.norm();
            let scale = if len > 1e-12 { 1.0 / len } else { 1.0 };
            problem.torque_rows.row_mut(i).copy_from(&(row * scale));
            let keep = 1.0 - settings.torque_margin;
            problem.torque_upper[i] = settings.beta * (keep * limits.torque_max[i] - tau[i]) * scale;
            problem.torque_lower[i] = -settings.beta * (keep * limits.torque_min[i] - tau[i]) * scale;
            problem.torque_row_norm[i] = 1.0 / scale;
        }
        problem.position_rows = mp;
        problem.cost = cost;
        if settings.variant != Variant::Noopt && settings.limit_avoidance_gain > 0.0 {
            // Away from the angle limits inside the band: a term of the objective, so only
            // the null-space motion (the torque optimisation's) gives way to it.
            let (w, band) = (settings.limit_avoidance_gain, settings.limit_avoidance_band);
            for i in 0..n {
                let near_max = input.q[i] - (limits.position_max[i] - band);
                let near_min = limits.position_min[i] + band - input.q[i];
                if near_max > 0.0 {
                    problem.cost[i] += w * (near_max / band).powi(2);
                } else if near_min > 0.0 {
                    problem.cost[i] -= w * (near_min / band).powi(2);
                }
            }
        }
        problem.mu = settings.mu;
        problem.joints = n;
        // The torque rate the rows do not carry: J_pᵀḞd (the paper's model) or the drift's
        // share of the motion into the surface (learned).
        problem.offset_torque_rate(&tau_rate_ff);
        problem.task_rows = mp + if task.has_orientation() { 3 } else { 0 };
        self.problem = problem;
        self.ws.tau = tau;
        // Pressing force is −n·F; its error against the commanded f = −n·Fd.
        TaskErrors { position: e_pos.norm(), force: -sp.normal.dot(&(force - sp.force)), orientation: e_ori }
    }

    /// JMPI baseline (controller.md section 7): `ω = J̃⁺v + (I − J̃⁺J̃)(−κc)`, no inequalities.
    fn jmpi(&mut self) -> SolveReport {
        let p = &self.problem;
        let z = -p.cost * self.base.settings.jmpi_gain;
        let mut jj: SMatrix<f64, 6, 6> = p.task_jacobian * p.task_jacobian.transpose();
        // Padded rows are zero: a unit diagonal there keeps the factorisation defined and
        // their multipliers at zero. At a singularity fall back to damped least squares.
        for r in p.task_rows..6 {
            jj[(r, r)] = 1.0;
        }
        let rhs: TaskVector = p.task_rate - p.task_jacobian * z;
        let y = match jj.cholesky() {
            Some(ch) => ch.solve(&rhs),
            None => match (jj + SMatrix::<f64, 6, 6>::identity() * 1e-6).cholesky() {
                Some(ch) => ch.solve(&rhs),
                None => TaskVector::zeros(),
            },
        };
        self.state.omega = z + p.task_jacobian.transpose() * y;
        let residual = (p.task_jacobian * self.state.omega - p.task_rate).amax();
        SolveReport { status: SolveStatus::Converged, residual, iterations: 1 }
    }
}

/// The tool's motion over a period of joint rates beyond the Jacobian's, per second, at the
/// pose of a workspace's last [`KinematicsWorkspace::compute_pose_and_jacobian`].
#[derive(Debug, Clone, Copy, Default)]
struct StepDrift {
    /// (p(θ + ωT) − p(θ) − J_p·ω·T)/T, m/s in the base frame (planar: z = 0).
    linear: Vector3<f64>,
    /// The mean angular velocity beyond J_o·ω ([`KinematicsWorkspace::angular_drift`]),
    /// rad/s in the base frame (zero for a task without orientation rows).
    angular: Vector3<f64>,
}

impl StepDrift {
    /// The drift of `omega` held for `period` s. Real-time safe (the counting-allocator
    /// tests tick through it).
    fn of(model: &RobotModel, ws: &KinematicsWorkspace, task: TaskSpace, omega: &JointVector, period: f64) -> Self {
        let jp = ws.jacobian.fixed_rows::<3>(0);
        let moved = ws.tcp_position_moved(model, &(omega * period)) - ws.tcp_position();
        let mut linear = (moved - jp * omega * period) / period;
        if task == TaskSpace::Planar {
            linear.z = 0.0;
        }
        let angular = if task.has_orientation() { ws.angular_drift(model, omega, period) } else { Vector3::zeros() };
        StepDrift { linear, angular }
    }
}

impl Controller {
    /// The model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }
    /// Task rows.
    pub fn task(&self) -> TaskSpace {
        self.task
    }
    /// Limits.
    pub fn limits(&self) -> &JointLimits {
        &self.limits
    }
}
