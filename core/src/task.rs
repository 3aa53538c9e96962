//! The control task: everything between a plant state and the command that answers it.
//!
//! One tick, in one place, for `tactus-rt`, the paper's reproduction and the tests:
//! check the state (once), run the mode/fault machine ([`transition`]), take the newest
//! order ([`OrderKind::resolve`], the same function the supervisor validates a request
//! with), run the controller, pass its command through the guard, and say what happened.
//!
//! Lifecycle (ros2_control / copper-rs shape): [`ControlTask::new`] allocates and may fail;
//! [`ControlTask::start`] begins serving a plant; [`ControlTask::process`] is the tick and
//! allocates nothing, takes no lock and never blocks; [`ControlTask::stop`] idles it.
//! Counters live in a small `Copy` [`TaskStatus`]; they become wire telemetry only at the
//! daemon's edge.

use crate::control::contact::ContactEvent;
use crate::control::controller::{
    ActivateError, ActiveController, Controller, ControllerSettings, JointReference, TickInput,
};
use crate::control::controller::{Residuals, TickOutput};
use crate::control::guard::guard_command;
use crate::control::network::SolveReport;
use crate::control::robot::JointLimits;
use crate::control::robot::RobotConfig;
use crate::control::setpoint::{ForceProfile, Path, Setpoint, SetpointError, MIN_JERK_PEAK_RATE};
use crate::control::workspace::{Outside, Workspace};
use crate::latency::host_stalled;
use crate::robot::TaskSpace;
use crate::wire::messages::{
    Fault, JointCommand, Mode, PlantState, TickRecord, TickStatus, PLANT_COMMANDED_Q, PLANT_HOLDING, PLANT_TRUE_FORCE,
    SCHEMA_VERSION,
};
use crate::{JointVector, KinematicsWorkspace, MAX_JOINTS};
use nalgebra::Vector3;

/// What a client asked for, before it is placed on the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OrderKind {
    /// Follow this set-point, re-based on the current TCP (and force, for a ramp).
    Move(Setpoint),
    /// Keep the path, change the force profile (a ramp starts at the current force).
    Force(ForceProfile),
    /// Hold the TCP where it is with the current force.
    Hold,
    /// Stop controlling: zero command, mode idle.
    Stop,
    /// Zero the force sensor: the next `tare_samples` readings become its bias. Refused in
    /// contact (a tare needs free space).
    Tare,
}

/// An order with its generation number (strictly increasing; an older one is stale).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Order {
    /// Generation, from 1.
    pub generation: u64,
    /// What to do.
    pub kind: OrderKind,
}

/// The arm as an order is resolved against: what the task knew at its last tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSnapshot {
    /// Controller time, s.
    pub time: f64,
    /// TCP position, m, base frame.
    pub tcp: Vector3<f64>,
    /// The controller runs a set-point (running or holding).
    pub controlling: bool,
    /// A move or hold was ever taken (a force change needs a path to keep).
    pub has_setpoint: bool,
    /// The set-point in force (a placeholder before the first).
    pub setpoint: Setpoint,
    /// Surface normal in force, unit.
    pub normal: Vector3<f64>,
    /// Pressing force commanded now, N (0 when not controlling).
    pub force_now: f64,
    /// `[limits] max_force` in force, N: no order may ask for more.
    pub max_force: f64,
    /// Touch-down phase.
    pub phase: crate::wire::messages::Phase,
    /// Where the TCP can and may go (`[limits]`): every move is checked against it.
    pub workspace: Workspace,
    /// `[controller] approach_speed`, m/s: a hold point farther than
    /// [`APPROACH_DISTANCE`] is reached along a line at this peak speed; 0 under the
    /// paper's `touch_down = "force-law"` (its reproduction keeps the paper's dynamics).
    pub approach_speed: f64,
}

/// A hold point in free space (no force asked for) farther than this from the TCP is
/// approached along a minimum-jerk line at `approach_speed`, never by the position feedback
/// alone (which would ask `k·distance`, saturating the joints for any far target), m.
pub const APPROACH_DISTANCE: f64 = 1e-3;

/// What a resolved order asks of the task.
// Not boxed: it is made on the real-time thread, which must not allocate.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Resolved {
    /// Run this set-point; `hold` says the mode is holding rather than running.
    Follow {
        /// The set-point, placed on the arm.
        setpoint: Setpoint,
        /// True for a hold.
        hold: bool,
        /// The far hold point the set-point's line approaches, when it is one.
        approach_to: Option<Vector3<f64>>,
    },
    /// Stop controlling.
    Stop,
    /// Tare the force sensor.
    Tare,
}

/// Why an order was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum OrderRefusal {
    /// The set-point, placed on the arm, fails validation.
    #[error("set-point: {0}")]
    Setpoint(#[from] SetpointError),
    /// A tare while the tool touches the surface.
    #[error("tare refused: the tool is in contact (a tare needs free space)")]
    TareInContact,
    /// A force change with nothing to keep.
    #[error("force change with no active set-point: send a move first")]
    NoSetpoint,
    /// The force profile asks for more than the reflex allows.
    #[error("force {peak} N exceeds [limits] max_force {limit} N")]
    ForceAboveLimit {
        /// The profile's largest force, N.
        peak: f64,
        /// `[limits] max_force`, N.
        limit: f64,
    },
    /// A path point the arm cannot reach, or outside the cell's box.
    #[error("{0}")]
    Outside(Outside),
    /// The measured state does not allow starting the controller.
    #[error("cannot start the controller: measured {field} is not finite")]
    NonFinite {
        /// Which input.
        field: &'static str,
    },
}

impl OrderKind {
    /// Places the order on the arm: a move starts now, a line at the TCP, a circle at its
    /// point nearest the TCP, a ramp at the current force; a hold keeps the TCP and force.
    /// The supervisor calls this to answer a request and the task calls it to take the
    /// order, so "accepted" means the task would take it on the arm the supervisor saw.
    /// Real-time safe.
    pub fn resolve(&self, arm: &ArmSnapshot, task: TaskSpace) -> Result<Resolved, OrderRefusal> {
        let t = arm.time;
        let (setpoint, hold) = match *self {
            OrderKind::Stop => return Ok(Resolved::Stop),
            OrderKind::Tare if arm.phase == crate::wire::messages::Phase::Contact => {
                return Err(OrderRefusal::TareInContact)
            }
            OrderKind::Tare => return Ok(Resolved::Tare),
            OrderKind::Hold => (
                Setpoint {
                    path: Path::Hold { point: arm.tcp.into() },
                    force: ForceProfile::Constant { newtons: arm.force_now },
                    normal: arm.normal.into(),
                    start_time: t,
                    force_start_time: None,
                    surface_margin: None,
                },
                true,
            ),
            OrderKind::Move(sp) => (sp.rebased(arm.tcp, t, arm.force_now, true), false),
            OrderKind::Force(fp) => {
                if !arm.controlling && !arm.has_setpoint {
                    return Err(OrderRefusal::NoSetpoint);
                }
                let base = if arm.controlling {
                    arm.setpoint
                } else {
                    Setpoint { path: Path::Hold { point: arm.tcp.into() }, start_time: t, ..arm.setpoint }
                };
                (base.with_force_from(fp, t, arm.force_now), false)
            }
        };
        setpoint.validate(task)?;
        let peak = setpoint.force.peak();
        if !(peak <= arm.max_force) {
            return Err(OrderRefusal::ForceAboveLimit { peak, limit: arm.max_force });
        }
        if matches!(self, OrderKind::Move(_) | OrderKind::Force(_)) {
            // A hold keeps the TCP where it is: always allowed, the way back from anywhere.
            arm.workspace.check(&setpoint, task).map_err(OrderRefusal::Outside)?;
        }
        let mut setpoint = setpoint;
        let mut approach_to = None;
        // Free space only: a pressing move's path waits for the contact, so a line there
        // would slide the tool along the surface to the point; its touch-down is guarded
        // along the normal instead.
        if let (OrderKind::Move(_), Path::Hold { point }) = (self, setpoint.path) {
            let distance = (Vector3::from(point) - arm.tcp).norm();
            if distance > APPROACH_DISTANCE && arm.approach_speed > 0.0 && setpoint.force.peak() == 0.0 {
                // `approach_speed` is at most MAX_TCP_SPEED (validated with the config), so
                // the line passes `Setpoint::validate` too.
                let duration = MIN_JERK_PEAK_RATE * distance / arm.approach_speed;
                setpoint.path = Path::Line { from: arm.tcp.into(), to: point, duration };
                approach_to = Some(Vector3::from(point));
            }
        }
        Ok(Resolved::Follow { setpoint, hold, approach_to })
    }
}

/// The peak speed of the line that approaches a far hold point: `approach_speed` under a
/// guarded touch-down, none (0) under the paper's force law.
fn approach_lines(settings: &ControllerSettings) -> f64 {
    match settings.touch_down {
        crate::control::contact::TouchDown::Guarded => settings.approach_speed,
        crate::control::contact::TouchDown::ForceLaw => 0.0,
    }
}

/// Settings of the task around the controller, validated with the daemon's config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSettings {
    /// Malformed states (or non-finite controller results) in a row before a fault.
    pub fault_after_bad_ticks: u32,
    /// No new state for this long while controlling is the `plant-silent` fault, ns.
    pub plant_silent_ns: u64,
}

impl Default for TaskSettings {
    fn default() -> Self {
        TaskSettings { fault_after_bad_ticks: 5, plant_silent_ns: 100_000_000 }
    }
}

/// What happened that the mode/fault machine answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskEvent {
    /// A state of a new plant run (its arm is not where the set-point left it).
    PlantRestarted,
    /// No new state for `plant_silent_ns`.
    PlantSilent,
    /// A new state arrived (after silence, the plant is back).
    StateArrived,
    /// `fault_after_bad_ticks` malformed states in a row.
    BadStates,
    /// A well-formed state.
    GoodState,
    /// `fault_after_bad_ticks` non-finite controller results in a row.
    ControllerNonFinite,
    /// A reflex fired for this reason (force or torque limit, a run of infeasible ticks).
    Reflex(Fault),
    /// An order was taken: running, or holding when `hold`.
    OrderTaken {
        /// True for a hold.
        hold: bool,
    },
    /// A stop order.
    Stop,
}

/// The mode/fault machine: the whole of it. A fault stops motion; it clears to idle (never
/// back into motion) when its cause goes, or to a new order.
pub fn transition(mode: Mode, fault: Fault, event: TaskEvent) -> (Mode, Fault) {
    use Mode::{Fault as Faulted, Holding, Idle, Running};
    use TaskEvent as E;
    match (mode, fault, event) {
        (_, _, E::PlantRestarted) => (Idle, Fault::None),
        (Running | Holding, _, E::PlantSilent) => (Faulted, Fault::PlantSilent),
        (Faulted, Fault::PlantSilent, E::StateArrived) => (Idle, Fault::None),
        (Faulted, _, E::BadStates) => (mode, fault),
        (_, _, E::BadStates) => (Faulted, Fault::BadPlantState),
        (Faulted, Fault::BadPlantState, E::GoodState) => (Idle, Fault::None),
        (Running | Holding, _, E::ControllerNonFinite) => (Faulted, Fault::ControllerNonFinite),
        (Running | Holding, _, E::Reflex(why)) => (Faulted, why),
        (_, _, E::OrderTaken { hold: true }) => (Holding, Fault::None),
        (_, _, E::OrderTaken { hold: false }) => (Running, Fault::None),
        (_, _, E::Stop) => (Idle, Fault::None),
        _ => (mode, fault),
    }
}

/// What became of the order given to one [`ControlTask::process`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OrderOutcome {
    /// No order, or one already seen (its generation is not newer).
    None,
    /// Taken.
    Taken,
    /// Refused when placed on the arm at this tick.
    Refused(OrderRefusal),
    /// Not looked at: the state of this tick was malformed.
    Deferred,
}

/// The result of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutcome {
    /// The command answering the state; `None` when there was nothing new to answer.
    pub command: Option<JointCommand>,
    /// The controller's command before the guard (zero when it did not run), rad/s.
    pub requested: JointVector,
    /// What became of the order.
    pub order: OrderOutcome,
    /// Mode and fault after the tick changed from before it.
    pub changed: bool,
}

impl TickOutcome {
    /// Nothing to answer, nothing taken.
    const NOTHING: TickOutcome = TickOutcome {
        command: None,
        requested: JointVector::from_array_storage(nalgebra::ArrayStorage([[0.0; MAX_JOINTS]; 1])),
        order: OrderOutcome::None,
        changed: false,
    };
}

/// Counters and the last tick's figures: small, `Copy`, handed to the supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskStatus {
    /// Mode.
    pub mode: Mode,
    /// Fault.
    pub fault: Fault,
    /// Order generation in force.
    pub generation: u64,
    /// Commands sent.
    pub commands: u64,
    /// The plant state last answered.
    pub state_seq: u64,
    /// The last state answered, as received (plant's own figures: round trip, misses).
    pub plant: PlantState,
    /// Controller time of the last tick, s.
    pub time: f64,
    /// The arm, for resolving the next order.
    pub arm: ArmSnapshot,
    /// The last controller tick's solve (status, residual, steps); `None` before the first.
    pub solve: Option<SolveReport>,
    /// What the last controller tick's command was worth.
    pub tick_status: TickStatus,
    /// The last controller tick's residuals, physical units.
    pub residuals: Residuals,
    /// True pressing force along the normal, N, when the plant sends it; NaN otherwise.
    pub true_force_n: f64,
    /// The stiffness the force row uses, N/m.
    pub stiffness: f64,
    /// The force sensor's bias removed by the last tare, N.
    pub tare_bias: [f64; 3],
    /// Contacts lost while pressing.
    pub contact_losses: u64,
    /// Tares done.
    pub tares: u64,
    /// Tares refused: force in free space beyond `max_free_force`.
    pub tares_refused: u64,
    /// Distance from the TCP to the far hold point it approaches along a line, m; 0 when
    /// not approaching one.
    pub approach_remaining_m: f64,
    /// Tangential position error, m.
    pub pos_err_m: f64,
    /// Pressing force minus commanded, N.
    pub force_err_n: f64,
    /// Orientation error, rad.
    pub ori_err_rad: f64,
    /// ‖J_pᵀF‖, N·m.
    pub tau_norm: f64,
    /// Measured pressing force along the normal (‖F‖ when not controlling), N.
    pub force_n: f64,
    /// Commanded TCP position, m.
    pub target_pos: [f64; 3],
    /// Commanded pressing force, N.
    pub target_force_n: f64,
    /// The command sent, rad/s.
    pub omega: [f64; MAX_JOINTS],
    /// States skipped between ticks.
    pub skipped_states: u64,
    /// Periods the host kept this thread away: ticks woken more than half a period after
    /// their state went out, plus one per state slept through.
    pub wake_stalls: u64,
    /// Controller ticks run (the set-point's, not the reflex's retreat).
    pub controlled_ticks: u64,
    /// Of those, ticks whose command was `tracking`.
    pub tracking_ticks: u64,
    /// Of those, ticks whose command was `unconverged`.
    pub unconverged_ticks: u64,
    /// Of those, ticks with no feasible command (answered with the safe fallback).
    pub infeasible_ticks: u64,
    /// Of those, ticks whose task asked for more than the joint box allows.
    pub saturated_ticks: u64,
    /// Reflexes fired.
    pub reflexes: u64,
    /// The reflex is retreating the tool (a force-limit, torque-limit or infeasible fault).
    pub retreating: bool,
    /// Commands the guard changed.
    pub guard_interventions: u64,
    /// Plant restarts seen.
    pub plant_restarts: u64,
    /// Orders refused when placed on the arm.
    pub refused: u64,
    /// Plant states refused as malformed (wrong schema or joint count, anything
    /// non-finite, a simulated time that did not advance), each answered with a zero
    /// command: the arm never moves on one.
    pub refused_states: u64,
    /// Controller results refused as non-finite, each answered with a zero command.
    pub non_finite_ticks: u64,
    /// Reloads applied.
    pub config_generation: u64,
    /// Plant period measured between consecutive states, ns (0: not yet).
    pub period_ns: u64,
}

impl TaskStatus {
    /// This tick as a [`TickRecord`] for the trace, with the real-time thread's wake
    /// latency and compute time (ns). The wrench's force is tared (the bias the task
    /// removes), as the controller saw it. Real-time safe: a copy (counted in
    /// `core/tests/no_alloc.rs` with the task's ticks).
    pub fn trace_record(&self, wake_ns: u64, compute_ns: u64) -> TickRecord {
        let p = &self.plant;
        let mut wrench = p.wrench;
        for (w, b) in wrench.iter_mut().zip(self.tare_bias) {
            *w -= b;
        }
        TickRecord {
            schema: crate::wire::messages::SCHEMA_VERSION,
            dof: self.plant.dof,
            mode: self.mode.code(),
            fault: self.fault.code(),
            phase: self.arm.phase.code(),
            solver_status: self.tick_status.code(),
            iterations: self.solve.map_or(0, |r| r.iterations),
            plant_flags: p.flags,
            seq: self.commands,
            state_seq: self.state_seq,
            stamp_ns: p.stamp_ns,
            sim_time: p.sim_time,
            time: self.time,
            q: p.q,
            qdot: p.qdot,
            omega: self.omega,
            wrench,
            true_force: p.true_force,
            tcp: self.arm.tcp.into(),
            target_pos: self.target_pos,
            normal: self.arm.normal.into(),
            pos_err_m: self.pos_err_m,
            ori_err_rad: self.ori_err_rad,
            force_n: self.force_n,
            force_err_n: self.force_err_n,
            target_force_n: self.target_force_n,
            true_force_n: self.true_force_n,
            tau_norm: self.tau_norm,
            residual: self.solve.map_or(0.0, |r| r.residual),
            stiffness_n_m: self.stiffness,
            generation: self.generation,
            wake_ns,
            compute_ns,
        }
    }
}

/// Why the task could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// The controller would not activate on its placeholder set-point.
    #[error("controller: {0}")]
    Activate(#[from] ActivateError),
}

/// The control task of one robot. See the module docs for the lifecycle.
#[derive(Debug, Clone)]
pub struct ControlTask {
    controller: ActiveController,
    task: TaskSpace,
    settings: TaskSettings,
    /// Kinematics for the ticks the controller does not run (idle, fault, re-basing).
    ws: KinematicsWorkspace,
    /// This task's run, carried in every command ([`JointCommand::epoch`]).
    epoch: u64,
    plant_epoch: u64,
    last_seq: u64,
    last_state_ns: u64,
    connected_ns: u64,
    last_stamp_ns: u64,
    /// When the last tick's command was out, ns (0: never told).
    last_sent_ns: u64,
    bad_states: u32,
    bad_ticks: u32,
    /// Simulated time of the last well-formed state, s (a state must come later).
    last_good_time: f64,
    /// Controller ticks (numbered from 1 since start) whose result is NaN: fault injection
    /// only, set at set-up; empty otherwise.
    poisoned_ticks: std::ops::Range<u64>,
    /// Infeasible ticks in a row.
    infeasible_run: u32,
    /// While the reflex retreats: the distance commanded so far, m.
    retreat: Option<f64>,
    /// The integral of the commands sent since control began, from the measured angles
    /// then, rad: where a position-controlled arm's servo set-point is. In contact it runs
    /// ahead of the measured angles, and that deflection is what presses.
    q_commanded: JointVector,
    /// The position servos' lag at the last state: the set-point less the measured angles,
    /// rad, where the plant reports its set-point (`None` otherwise). An approach that halts
    /// takes it back ([`ActiveController::take_back_servo_lag`]).
    servo_lag: Option<JointVector>,
    /// The far hold point the set-point in force approaches along a line, until the line's
    /// commanded point arrives there.
    approach_to: Option<Vector3<f64>>,
    status: TaskStatus,
}

impl ControlTask {
    /// Builds the task for `robot`: configures and activates the controller on a
    /// placeholder set-point (the first order replaces it) and preallocates everything.
    /// `epoch` identifies this run to the plant. May allocate.
    pub fn new(
        robot: &RobotConfig,
        controller: ControllerSettings,
        settings: TaskSettings,
        epoch: u64,
    ) -> Result<Self, TaskError> {
        let normal = if robot.task == TaskSpace::Planar { Vector3::y() } else { Vector3::z() };
        let seed = Setpoint::hold(Vector3::zeros(), 0.0, normal);
        let input = TickInput { time: 0.0, q: JointVector::zeros(), force: Vector3::zeros() };
        let active = Controller::configure(robot, controller).activate(&input, seed)?;
        let arm = ArmSnapshot {
            time: 0.0,
            tcp: Vector3::zeros(),
            controlling: false,
            has_setpoint: false,
            setpoint: seed,
            normal,
            force_now: 0.0,
            max_force: robot.limits.max_force,
            phase: crate::wire::messages::Phase::Free,
            workspace: robot.limits.workspace,
            approach_speed: approach_lines(&controller),
        };
        let status = TaskStatus {
            mode: Mode::Idle,
            fault: Fault::None,
            generation: 0,
            commands: 0,
            state_seq: 0,
            plant: PlantState::empty(),
            time: 0.0,
            arm,
            solve: None,
            tick_status: TickStatus::None,
            residuals: Residuals::default(),
            true_force_n: f64::NAN,
            stiffness: controller.stiffness,
            tare_bias: [0.0; 3],
            contact_losses: 0,
            tares: 0,
            tares_refused: 0,
            pos_err_m: 0.0,
            force_err_n: 0.0,
            ori_err_rad: 0.0,
            tau_norm: 0.0,
            force_n: 0.0,
            target_pos: [0.0; 3],
            target_force_n: 0.0,
            omega: [0.0; MAX_JOINTS],
            skipped_states: 0,
            wake_stalls: 0,
            controlled_ticks: 0,
            tracking_ticks: 0,
            unconverged_ticks: 0,
            infeasible_ticks: 0,
            saturated_ticks: 0,
            reflexes: 0,
            retreating: false,
            guard_interventions: 0,
            plant_restarts: 0,
            refused: 0,
            refused_states: 0,
            non_finite_ticks: 0,
            config_generation: 0,
            period_ns: 0,
            approach_remaining_m: 0.0,
        };
        Ok(ControlTask {
            controller: active,
            task: robot.task,
            settings,
            ws: KinematicsWorkspace::new(),
            epoch,
            plant_epoch: 0,
            last_seq: 0,
            last_state_ns: 0,
            connected_ns: 0,
            last_stamp_ns: 0,
            last_sent_ns: 0,
            bad_states: 0,
            bad_ticks: 0,
            last_good_time: f64::NEG_INFINITY,
            poisoned_ticks: 0..0,
            infeasible_run: 0,
            retreat: None,
            q_commanded: JointVector::zeros(),
            servo_lag: None,
            approach_to: None,
            status,
        })
    }

    /// Begins serving a plant (a new connection to its board) at `now_ns`: the silence
    /// clock starts, and a well-formed `state` places the arm for the supervisor's first
    /// validations. Motion starts only with an order, re-seeded on the measured arm
    /// (bumpless). Real-time safe.
    pub fn start(&mut self, state: &PlantState, now_ns: u64) {
        self.connected_ns = now_ns;
        if let Some(input) = self.input_of(state) {
            let tcp = self.tcp_at(&input.q);
            self.place_arm(input.time, tcp);
        }
    }

    /// The last tick's command left at `now_ns` (`CLOCK_MONOTONIC`, after the notify): a
    /// state slept through after this is the host's stall, one before it is ours.
    /// Real-time safe.
    pub fn sent(&mut self, now_ns: u64) {
        self.last_sent_ns = now_ns;
    }

    /// Fault injection, at set-up (`[faults] nan_at_tick`, `nan_ticks`): the network's
    /// result is NaN on controller ticks `from` to `from + ticks - 1` (numbered from 1).
    #[cfg(feature = "fault-injection")]
    pub fn inject_non_finite(&mut self, from: u64, ticks: u64) {
        self.poisoned_ticks = from..from.saturating_add(ticks);
    }

    /// Stops controlling: the next command is zero, mode idle. Real-time safe.
    pub fn stop(&mut self) {
        self.apply(TaskEvent::Stop);
    }

    /// Replaces the live-tunable settings and limits between two ticks (a reload),
    /// keeping the set-point and the warm start. Real-time safe.
    pub fn retune(&mut self, settings: ControllerSettings, limits: JointLimits, generation: u64) {
        self.controller.retune(settings, limits);
        self.status.arm.max_force = limits.max_force;
        self.status.arm.workspace = limits.workspace;
        self.status.arm.approach_speed = approach_lines(&settings);
        self.status.config_generation = generation;
    }

    /// The counters and the last tick's figures.
    pub fn status(&self) -> &TaskStatus {
        &self.status
    }

    /// The controller (its kinematics, set-point and network state after the last tick).
    pub fn controller(&self) -> &ActiveController {
        &self.controller
    }

    /// No new state for `plant_silent_ns` on this connection: the plant stalled or died.
    pub fn plant_lost(&self, now_ns: u64) -> bool {
        now_ns.saturating_sub(self.last_state_ns.max(self.connected_ns)) > self.settings.plant_silent_ns
    }

    fn controlling(&self) -> bool {
        matches!(self.status.mode, Mode::Running | Mode::Holding)
    }

    fn apply(&mut self, event: TaskEvent) {
        let before = (self.status.mode, self.status.fault);
        (self.status.mode, self.status.fault) = transition(before.0, before.1, event);
        if (self.status.mode, self.status.fault) != before {
            // What the supervisor resolves the next order against follows the mode.
            let (time, tcp) = (self.status.arm.time, self.status.arm.tcp);
            self.place_arm(time, tcp);
        }
    }

    fn tcp_at(&mut self, q: &JointVector) -> Vector3<f64> {
        self.ws.compute_pose_and_jacobian(self.controller.model(), q);
        self.ws.tcp_position()
    }

    /// The controller's input from `state`, or `None` when it is malformed (wrong schema
    /// or joint count, anything non-finite).
    fn input_of(&self, state: &PlantState) -> Option<TickInput> {
        let n = self.controller.model().dof();
        if state.schema != SCHEMA_VERSION || state.dof as usize != n {
            return None;
        }
        let mut q = JointVector::zeros();
        let commanded = state.flags & PLANT_COMMANDED_Q != 0
            && self.controller.settings().joint_reference == JointReference::Commanded;
        q.as_mut_slice()[..MAX_JOINTS].copy_from_slice(if commanded { &state.q_commanded } else { &state.q });
        let force = Vector3::new(state.wrench[0], state.wrench[1], state.wrench[2]);
        // The measured angles must be finite even when the commanded ones are the input: a
        // sensor that reads NaN is a broken plant, whatever the servo's set-point says.
        let finite = state.sim_time.is_finite()
            && q.iter().all(|x| x.is_finite())
            && (!commanded || state.q[..n].iter().all(|x| x.is_finite()))
            && force.iter().all(|x| x.is_finite());
        finite.then_some(TickInput { time: state.sim_time, q, force })
    }

    /// One tick: answers `state` (once per new state) after taking `order` if it is newer
    /// than the one in force. `now_ns` is `CLOCK_MONOTONIC` when the state was read.
    /// Real-time safe: no allocation, no lock, no blocking.
    pub fn process(&mut self, state: &PlantState, order: Option<&Order>, now_ns: u64) -> TickOutcome {
        let before = (self.status.mode, self.status.fault);
        let mut outcome = TickOutcome::NOTHING;
        if self.is_new(state, now_ns) {
            outcome = self.answer(state, order);
        }
        outcome.changed = (self.status.mode, self.status.fault) != before;
        outcome
    }

    /// Book-keeping of the state's sequence and timing; false when there is nothing new to
    /// answer (then a long silence while controlling is the plant-silent fault).
    fn is_new(&mut self, state: &PlantState, now_ns: u64) -> bool {
        if state.seq != 0 && state.epoch != self.plant_epoch {
            if self.plant_epoch != 0 {
                // Counters start over with the new plant's seq.
                self.status.plant_restarts += 1;
                self.apply(TaskEvent::PlantRestarted);
                (self.last_seq, self.last_stamp_ns, self.status.period_ns) = (0, 0, 0);
                self.last_good_time = f64::NEG_INFINITY;
            }
            self.plant_epoch = state.epoch;
        }
        if state.seq == 0 || state.seq == self.last_seq {
            if self.plant_lost(now_ns) {
                self.apply(TaskEvent::PlantSilent);
            }
            return false;
        }
        let skipped = self.last_seq > 0 && state.seq > self.last_seq + 1;
        if skipped {
            self.status.skipped_states += state.seq - self.last_seq - 1;
        }
        if self.last_stamp_ns > 0 && state.seq == self.last_seq + 1 {
            self.status.period_ns = state.stamp_ns.saturating_sub(self.last_stamp_ns);
        }
        // The host stalled us: we woke half a period after the state went out, or slept
        // through whole states while idle in the wait (the last tick's command was out before
        // the next state came), one stalled period per state; the thread blocks only in its
        // wait (`rt_voluntary_switches`) and the wait loses no notification
        // (`bus/examples/wake_gaps.rs`). States missed because a tick of ours ran into the
        // next period are no stall: those misses stay unexplained.
        let late = now_ns.saturating_sub(state.stamp_ns);
        let waiting = self.last_sent_ns < self.last_stamp_ns + self.status.period_ns.max(1);
        if skipped {
            if waiting {
                self.status.wake_stalls += state.seq - self.last_seq - 1;
            }
        } else if self.last_stamp_ns > 0 && host_stalled(late, self.status.period_ns) {
            self.status.wake_stalls += 1;
        }
        (self.last_seq, self.last_state_ns, self.last_stamp_ns) = (state.seq, now_ns, state.stamp_ns);
        self.apply(TaskEvent::StateArrived);
        true
    }

    fn answer(&mut self, state: &PlantState, order: Option<&Order>) -> TickOutcome {
        let mut outcome = TickOutcome::NOTHING;
        self.status.state_seq = state.seq;
        self.status.plant = *state;
        self.status.true_force_n = if state.flags & PLANT_TRUE_FORCE != 0 {
            -self.status.arm.normal.dot(&Vector3::from(state.true_force))
        } else {
            f64::NAN
        };
        let mut omega = JointVector::zeros();
        // A plant whose clock stands still (or runs back) while its states keep coming is
        // broken: its samples are refused like malformed ones.
        let input = self.input_of(state).filter(|i| i.time > self.last_good_time);
        match input {
            None => {
                self.status.refused_states += 1;
                self.bad_states += 1;
                if self.bad_states >= self.settings.fault_after_bad_ticks {
                    self.apply(TaskEvent::BadStates);
                }
                if order.is_some_and(|o| o.generation > self.status.generation) {
                    outcome.order = OrderOutcome::Deferred;
                }
                self.status.time = state.sim_time;
            }
            Some(input) => {
                self.bad_states = 0;
                self.last_good_time = input.time;
                self.apply(TaskEvent::GoodState);
                if !self.controlling() && self.retreat.is_none() {
                    // Not commanding: the set-point is where the arm is.
                    self.q_commanded = JointVector::from_column_slice(&state.q);
                }
                let (taken, tcp) = self.take_order(order, &input);
                outcome.order = taken;
                if self.controlling() && self.controller.settings().tool_mass > 0.0 {
                    // The tool's inertia is the arm's acceleration, not the set-point's: the
                    // forward kinematics alone, nothing here needs the Jacobian.
                    let measured = KinematicsWorkspace::tcp_position_at(
                        self.controller.model(),
                        &JointVector::from_column_slice(&state.q),
                    );
                    self.controller.observe_measured_tcp(measured);
                }
                outcome.requested = self.control(&input, &mut omega, tcp);
            }
        }
        // The lag of this state, for the halt at a touch: only while the force has not begun
        // to rise, so it holds the free approach's lag alone. Read later it holds the
        // contact's deflection too, and taking that back unloads the press: on a rigid tool
        // against servos of 2e4 N·m/rad (MuJoCo) the touch cycled 0.05 → 0.6 → 1.1 N and
        // back, every three ticks, and never reached the contact.
        if state.flags & PLANT_COMMANDED_Q == 0 {
            self.servo_lag = None;
        } else if self.controller.contact().feels_nothing() {
            let n = self.controller.model().dof();
            let lag = JointVector::from_column_slice(&state.q_commanded) - JointVector::from_column_slice(&state.q);
            self.servo_lag = lag.iter().take(n).all(|x| x.is_finite()).then_some(lag);
        }
        if state.flags & PLANT_HOLDING != 0 {
            // The plant ignores commands while holding; keep the network's warm start honest.
            omega = JointVector::zeros();
            self.q_commanded = JointVector::from_column_slice(&state.q);
        }
        self.q_commanded += omega * self.period();
        outcome.command = Some(self.command(state, &omega));
        outcome
    }

    /// Takes `order` if it is newer than the one in force, placing it on the arm at `input`;
    /// also returns the TCP computed for that, when it was. Real-time safe.
    fn take_order(&mut self, order: Option<&Order>, input: &TickInput) -> (OrderOutcome, Option<Vector3<f64>>) {
        let Some(order) = order.filter(|o| o.generation > self.status.generation) else {
            return (OrderOutcome::None, None);
        };
        self.status.generation = order.generation;
        let tcp = self.tcp_at(&input.q);
        self.place_arm(input.time, tcp);
        (self.take_placed(order, input), Some(tcp))
    }

    fn take_placed(&mut self, order: &Order, input: &TickInput) -> OrderOutcome {
        let resolved = match order.kind.resolve(&self.status.arm, self.task) {
            Ok(r) => r,
            Err(e) => return self.refuse(e),
        };
        match resolved {
            Resolved::Stop => self.apply(TaskEvent::Stop),
            Resolved::Tare => self.controller.start_tare(),
            Resolved::Follow { setpoint, hold, approach_to } => {
                if self.controlling() {
                    self.controller.set_setpoint(setpoint);
                } else if let Err(e) = self.controller.reactivate(input, setpoint) {
                    return self.refuse(match e {
                        ActivateError::NonFinite { field } => OrderRefusal::NonFinite { field },
                        ActivateError::Setpoint(e) => OrderRefusal::Setpoint(e),
                    });
                }
                self.status.arm.has_setpoint = true;
                self.approach_to = approach_to;
                self.apply(TaskEvent::OrderTaken { hold });
            }
        }
        OrderOutcome::Taken
    }

    fn refuse(&mut self, why: OrderRefusal) -> OrderOutcome {
        self.status.refused += 1;
        OrderOutcome::Refused(why)
    }

    /// The arm snapshot at `time` and `tcp`; the rest of it follows from the mode and the
    /// controller. The one place it is written.
    fn place_arm(&mut self, time: f64, tcp: Vector3<f64>) {
        let controlling = self.controlling();
        let setpoint = *self.controller.setpoint();
        let normal = if controlling { self.controller.last_sample().normal } else { Vector3::from(setpoint.normal) };
        let arm = &mut self.status.arm;
        (arm.time, arm.tcp, arm.controlling, arm.setpoint, arm.normal) = (time, tcp, controlling, setpoint, normal);
        arm.force_now = if controlling { setpoint.force_at(time) } else { 0.0 };
        arm.phase = if controlling { self.controller.contact().phase() } else { crate::wire::messages::Phase::Free };
    }

    /// Runs the controller when controlling (or the reflex's retreat) and guards its
    /// command into `omega`; returns the command before the guard. `tcp` is the TCP at
    /// `input` when already computed.
    fn control(&mut self, input: &TickInput, omega: &mut JointVector, tcp: Option<Vector3<f64>>) -> JointVector {
        self.status.time = input.time;
        if self.status.mode != Mode::Fault {
            // An order, or a plant restart, ended the fault: the retreat ends with it.
            self.retreat = None;
            self.status.retreating = false;
        }
        if let Some(retreated) = self.retreat {
            self.status.tick_status = TickStatus::None;
            return self.retreat_tick(input, omega, retreated);
        }
        if !self.controlling() {
            self.controller.sense(&input.force);
            self.note_contact();
            self.status.tick_status = TickStatus::None;
            self.status.target_force_n = 0.0;
            self.status.force_n = input.force.norm();
            self.status.approach_remaining_m = 0.0;
            self.approach_to = None;
            let tcp = tcp.unwrap_or_else(|| self.tcp_at(&input.q));
            self.place_arm(input.time, tcp);
            return JointVector::zeros();
        }
        let mut out = self.controller.tick(input);
        if self.poisoned_ticks.contains(&(self.status.controlled_ticks + 1)) {
            // Injected (`[faults] nan_at_tick`): the network's result is NaN.
            out.omega.fill(f64::NAN);
            out.status = TickStatus::NonFinite;
        }
        let s = &mut self.status;
        s.solve = Some(out.report);
        s.tick_status = out.status;
        s.residuals = out.residuals;
        s.controlled_ticks += 1;
        let sample = *self.controller.last_sample();
        s.target_pos = sample.position.into();
        s.target_force_n = -sample.normal.dot(&sample.force);
        s.force_n = -sample.normal.dot(&input.force);
        s.approach_remaining_m = match self.approach_to {
            Some(to) if (sample.position - to).norm() > 1e-6 => (to - out.tcp).norm(),
            _ => {
                self.approach_to = None;
                0.0
            }
        };
        if out.status == TickStatus::NonFinite {
            s.non_finite_ticks += 1;
            self.bad_ticks += 1;
            if self.bad_ticks >= self.settings.fault_after_bad_ticks {
                self.apply(TaskEvent::ControllerNonFinite);
            }
            self.place_arm(input.time, out.tcp);
            return JointVector::zeros();
        }
        self.bad_ticks = 0;
        match out.status {
            TickStatus::Tracking => s.tracking_ticks += 1,
            TickStatus::Unconverged => s.unconverged_ticks += 1,
            TickStatus::Infeasible => s.infeasible_ticks += 1,
            TickStatus::Saturated => s.saturated_ticks += 1,
            TickStatus::None | TickStatus::NonFinite => {}
        }
        self.infeasible_run = if out.status == TickStatus::Infeasible { self.infeasible_run + 1 } else { 0 };
        self.record_errors(&out);
        self.place_arm(input.time, out.tcp);
        if let Some(why) = self.note_contact() {
            // No surface where one should be, or a loaded sensor: hold, never chase it.
            self.apply(TaskEvent::Reflex(why));
            return JointVector::zeros();
        }
        // The reflex: checked every tick on the measurement, answered in the same tick.
        if let Some(why) = self.reflex_cause(input) {
            self.status.reflexes += 1;
            self.apply(TaskEvent::Reflex(why));
            return self.retreat_tick(input, omega, 0.0);
        }
        // Taken back once: a lag read in free motion belongs to the halt it precedes (read
        // again only while the contact machine feels nothing).
        if self.controller.contact_event() == ContactEvent::Halted {
            if let Some(lag) = self.servo_lag.take() {
                self.controller.take_back_servo_lag(&lag, &mut out.omega);
            }
        }
        *omega = out.omega;
        self.guard(omega, input);
        out.omega
    }

    /// Why the reflex must fire now, if it must: the measured contact force ‖F‖ above
    /// `[limits] max_force`, a measured contact torque `J_pᵀF` outside `[limits] torque`, or
    /// `infeasible_fault_after` infeasible ticks in a row.
    fn reflex_cause(&self, input: &TickInput) -> Option<Fault> {
        let limits = self.controller.limits();
        if !(input.force.norm() <= limits.max_force) {
            return Some(Fault::ForceLimit);
        }
        let tau = &self.controller.kinematics().tau;
        let n = self.controller.model().dof();
        if (0..n).any(|i| !(tau[i] >= limits.torque_min[i] && tau[i] <= limits.torque_max[i])) {
            return Some(Fault::TorqueLimit);
        }
        (self.infeasible_run >= self.controller.settings().infeasible_fault_after).then_some(Fault::Infeasible)
    }

    /// One tick of the reflex: retreat along the normal at `retreat_speed` with no motion
    /// along the surface, until `retreat_distance` is commanded and ‖F‖ is below
    /// `release_force` (or ten times the distance, whatever the force), then hold still.
    fn retreat_tick(&mut self, input: &TickInput, omega: &mut JointVector, retreated: f64) -> JointVector {
        let settings = *self.controller.settings();
        let mut out = self.controller.safe_command(input, settings.retreat_speed);
        if retreated == 0.0 {
            // The reflex's first tick also takes the servo set-point back to the measured
            // angles: on a position-controlled arm that deflection is the force, and the
            // retreat alone would take many ticks to undo it.
            let plant = &self.status.plant;
            let set_point = if plant.flags & PLANT_COMMANDED_Q != 0 {
                JointVector::from_column_slice(&plant.q_commanded)
            } else {
                self.q_commanded
            };
            let relax = (JointVector::from_column_slice(&plant.q) - set_point) / self.period();
            let limits = self.controller.limits();
            for i in 0..self.controller.model().dof() {
                out.omega[i] = (out.omega[i] + relax[i]).clamp(limits.velocity_min[i], limits.velocity_max[i]);
            }
        }
        let force = input.force.norm();
        let released = force < settings.release_force;
        let done =
            (retreated >= settings.retreat_distance && released) || retreated >= 10.0 * settings.retreat_distance;
        let sample = *self.controller.last_sample();
        self.status.force_n = -sample.normal.dot(&input.force);
        self.status.target_force_n = 0.0;
        self.record_errors(&out);
        self.place_arm(input.time, out.tcp);
        if done || out.omega.iter().any(|x| !x.is_finite()) {
            self.retreat = None;
            self.status.retreating = false;
            return JointVector::zeros();
        }
        self.retreat = Some(retreated + settings.retreat_speed * settings.period);
        self.status.retreating = true;
        *omega = out.omega;
        self.guard(omega, input);
        out.omega
    }

    /// Takes the contact machine's news into the status; the fault it calls for, if any.
    fn note_contact(&mut self) -> Option<Fault> {
        let contact = self.controller.contact();
        let s = &mut self.status;
        s.stiffness = contact.stiffness();
        s.tare_bias = contact.bias().into();
        match self.controller.contact_event() {
            ContactEvent::Lost => {
                s.contact_losses += 1;
                None
            }
            ContactEvent::Vanished => Some(Fault::NoSurface),
            ContactEvent::SensorLoaded => {
                s.tares_refused += 1;
                Some(Fault::SensorLoaded)
            }
            ContactEvent::Tared => {
                s.tares += 1;
                None
            }
            _ => None,
        }
    }

    fn record_errors(&mut self, out: &TickOutput) {
        let s = &mut self.status;
        s.pos_err_m = out.errors.position;
        s.force_err_n = out.errors.force;
        s.ori_err_rad = out.errors.orientation;
        s.tau_norm = out.tau_norm;
    }

    /// The plant's period: measured between states, the nominal one before that, s.
    fn period(&self) -> f64 {
        if self.status.period_ns > 0 {
            self.status.period_ns as f64 * 1e-9
        } else {
            self.controller.settings().period
        }
    }

    /// The last check before the command leaves: rate and range limits over the longer of
    /// the nominal and the measured period.
    fn guard(&mut self, omega: &mut JointVector, input: &TickInput) {
        let period = self.controller.settings().period.max(self.status.period_ns as f64 * 1e-9);
        let n = self.controller.model().dof();
        if guard_command(omega, &input.q, self.controller.limits(), n, period) > 0 {
            self.status.guard_interventions += 1;
        }
    }

    fn command(&mut self, state: &PlantState, omega: &JointVector) -> JointCommand {
        let solve = self.status.solve.filter(|_| self.controlling());
        let tick_status = if self.controlling() { self.status.tick_status } else { TickStatus::None };
        let s = &mut self.status;
        s.commands += 1;
        s.omega.copy_from_slice(&omega.as_slice()[..MAX_JOINTS]);
        JointCommand {
            schema: SCHEMA_VERSION,
            status: tick_status.code(),
            seq: s.commands,
            answers_seq: state.seq,
            omega: s.omega,
            mode: s.mode.code(),
            iterations: solve.map_or(0, |r| r.iterations),
            residual: solve.map_or(0.0, |r| r.residual),
            epoch: self.epoch,
        }
    }
}
