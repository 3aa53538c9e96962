//! Messages between `tactus-sim`, `tactusd` and `tactus`, defined once.
//!
//! Every message is `#[repr(C)]`, fixed-size and `ZeroCopySend` with a pinned type name
//! that carries the schema version. Fields that look like enums are plain integers on the
//! wire: a value written by another process is decoded and validated here, never
//! transmuted, so a hostile or corrupt sample gives an error, not undefined behaviour.
//!
//! Units: s, ns, rad, rad/s, m, N, N·m; vectors in the robot's base frame. Joint arrays
//! hold [`MAX_JOINTS`] entries; entries past `dof` are zero.

use crate::codes::wire_enum;
pub use crate::control::contact::Phase;
pub use crate::control::controller::TickStatus;
use crate::control::setpoint::{ForceProfile, Path, Setpoint};
pub use crate::control::workspace::ROBOT_NAME_LEN;
use crate::robot::model::MAX_JOINTS;
use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Version of every message layout below; bumped on any change.
pub const SCHEMA_VERSION: u32 = 9;

/// [`PlantState::flags`]: the simulator holds the arm still (no command for too long).
pub const PLANT_HOLDING: u32 = 1;
/// [`PlantState::flags`]: the simulator runs in lockstep (simulated time).
pub const PLANT_LOCKSTEP: u32 = 2;
/// [`PlantState::flags`]: the tool touches the surface.
pub const PLANT_IN_CONTACT: u32 = 4;
/// [`PlantState::flags`]: [`PlantState::true_force`] holds the true contact force (a
/// simulator knows it; a real robot's driver never sets this bit).
pub const PLANT_TRUE_FORCE: u32 = 8;
/// [`PlantState::flags`]: [`PlantState::q_commanded`] holds the joint position servos'
/// set-point (KUKA FRI reports it beside the measured angles as the commanded position).
pub const PLANT_COMMANDED_Q: u32 = 16;

wire_enum! {
    /// [`RobotLinkStatus::kind`]: what publishes the plant state.
    pub enum LinkKind {
        /// A simulator (`tactus-sim`): there is no link to a robot.
        Simulator = 0 => "simulator",
        /// `tactus-fri`: a KUKA controller over its Fast Robot Interface.
        KukaFri = 1 => "kuka-fri",
    }
}

wire_enum! {
    /// [`RobotLinkStatus::session`]: the FRI session's state as the robot last reported
    /// it, with KUKA's codes (`ESessionState` of the FRI Client SDK).
    pub enum LinkSession {
        /// No session (the application has not opened one, or closed it).
        Idle = 0 => "idle",
        /// Monitoring; the robot grades the answers' timeliness.
        MonitoringWait = 1 => "monitoring-wait",
        /// Monitoring with a quality good enough to command.
        MonitoringReady = 2 => "monitoring-ready",
        /// The overlay requested; the client mirrors the interpolator's position.
        CommandingWait = 3 => "commanding-wait",
        /// The overlay runs: the robot takes the client's joint positions.
        CommandingActive = 4 => "commanding-active",
    }
}

wire_enum! {
    /// [`RobotLinkStatus::quality`]: the connection's quality as the robot grades it from
    /// the answers' timeliness, with KUKA's codes (`EConnectionQuality`); below `good` the
    /// robot ends an overlay.
    pub enum LinkQuality {
        /// Answers missing or late often.
        Poor = 0 => "poor",
        /// Answers late now and then.
        Fair = 1 => "fair",
        /// Good enough to command.
        Good = 2 => "good",
        /// Every answer in time.
        Excellent = 3 => "excellent",
    }
}

/// The plant driver's link to a real robot, as it last saw it: all zero (`simulator`) from
/// a simulator. Counters count since the driver started.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("tactus::RobotLinkStatus.v1")]
pub struct RobotLinkStatus {
    /// [`LinkKind`] code.
    pub kind: u32,
    /// [`LinkSession`] code.
    pub session: u32,
    /// [`LinkQuality`] code.
    pub quality: u32,
    /// Padding; zero.
    pub reserved: u32,
    /// Sessions begun: the first, and each restart of the robot's (each a new plant epoch).
    pub sessions: u64,
    /// Datagrams dropped unanswered because they came from another address than the
    /// robot's.
    pub foreign: u64,
    /// Datagrams dropped unanswered because they are no monitoring message of this robot
    /// (truncated, another message, a wrong joint count, non-finite values).
    pub malformed: u64,
    /// Datagrams dropped as repeated or older than the last one (reordered on the way).
    pub stale: u64,
    /// Messages at another send period than the config's: answered holding, no state.
    pub period_mismatches: u64,
    /// States with no usable force reading (the estimate singular, the sensor's sample
    /// stale or missing).
    pub force_missing: u64,
}

impl RobotLinkStatus {
    /// A simulator's: no link.
    pub const fn none() -> Self {
        RobotLinkStatus {
            kind: 0,
            session: 0,
            quality: 0,
            reserved: 0,
            sessions: 0,
            foreign: 0,
            malformed: 0,
            stale: 0,
            period_mismatches: 0,
            force_missing: 0,
        }
    }

    /// Datagrams dropped unanswered, for whatever reason.
    pub const fn dropped(&self) -> u64 {
        self.foreign + self.malformed + self.stale
    }

    /// The names of its kind, session and quality, as `status` shows them ("unknown" for a
    /// code this build does not know); None for a simulator's (no link).
    pub fn names(&self) -> Option<(&'static str, &'static str, &'static str)> {
        let kind = LinkKind::from_code(self.kind);
        (kind != Some(LinkKind::Simulator)).then(|| {
            (
                kind.map_or("unknown", LinkKind::name),
                LinkSession::from_code(self.session).map_or("unknown", LinkSession::name),
                LinkQuality::from_code(self.quality).map_or("unknown", LinkQuality::name),
            )
        })
    }
}

/// One sample of the plant, published every period by the plant's driver (`tactus-sim`,
/// or `tactus-fri` for a KUKA robot).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("tactus::PlantState.v5")]
pub struct PlantState {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// `PLANT_*` bits.
    pub flags: u32,
    /// Sample number, starting at 1; 0 means "no sample yet".
    pub seq: u64,
    /// `CLOCK_MONOTONIC` at publication, ns.
    pub stamp_ns: u64,
    /// Plant time, s (simulated time in lockstep).
    pub sim_time: f64,
    /// Number of joints.
    pub dof: u32,
    /// Padding; zero.
    pub reserved: u32,
    /// Joint angles θ, rad.
    pub q: [f64; MAX_JOINTS],
    /// Joint velocities θ̇, rad/s.
    pub qdot: [f64; MAX_JOINTS],
    /// Force-sensor wrench at the TCP: force the tool applies (N) then torque (N·m).
    pub wrench: [f64; 6],
    /// Round trip of the last answered state (publish to command arrival), ns.
    pub rtt_last_ns: u64,
    /// Round-trip median since start, ns.
    pub rtt_p50_ns: u64,
    /// Round-trip 99th percentile since start, ns.
    pub rtt_p99_ns: u64,
    /// Largest round trip since start, ns.
    pub rtt_max_ns: u64,
    /// Commands that arrived after their period ended.
    pub late: u64,
    /// Periods that ended with no answer to their state.
    pub missing: u64,
    /// Times the simulator started holding the arm.
    pub hold_events: u64,
    /// Late or missing answers in periods where the simulator itself woke late (the host
    /// stalled); not counted in `late` or `missing`.
    pub host_stalls: u64,
    /// Identifies this run of the simulator (`CLOCK_MONOTONIC` at its start, ns): a new
    /// value means the plant restarted, and `seq` counts from 1 again.
    pub epoch: u64,
    /// The true contact force the tool applies, N, base frame, when [`PLANT_TRUE_FORCE`]
    /// is set (a simulator's ground truth for judging the controller; never an input to it).
    pub true_force: [f64; 3],
    /// The set-point of the joint position servos, rad, when [`PLANT_COMMANDED_Q`] is set:
    /// the integral of the commands, which the measured angles follow with the servos' lag.
    /// The command moves this, so the controller linearises about it (a moving arm's lag
    /// otherwise drifts the tool along the normal: µm, which a stiff surface makes N).
    pub q_commanded: [f64; MAX_JOINTS],
    /// The driver's link to the robot (a simulator's is all zero).
    pub link: RobotLinkStatus,
}

impl PlantState {
    /// An all-zero sample (`seq = 0`: nothing published yet).
    pub const fn empty() -> Self {
        PlantState {
            schema: SCHEMA_VERSION,
            flags: 0,
            seq: 0,
            stamp_ns: 0,
            sim_time: 0.0,
            dof: 0,
            reserved: 0,
            q: [0.0; MAX_JOINTS],
            qdot: [0.0; MAX_JOINTS],
            wrench: [0.0; 6],
            rtt_last_ns: 0,
            rtt_p50_ns: 0,
            rtt_p99_ns: 0,
            rtt_max_ns: 0,
            late: 0,
            missing: 0,
            hold_events: 0,
            host_stalls: 0,
            epoch: 0,
            true_force: [0.0; 3],
            q_commanded: [0.0; MAX_JOINTS],
            link: RobotLinkStatus::none(),
        }
    }
}

/// The daemon's answer to one [`PlantState`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("tactus::JointCommand.v4")]
pub struct JointCommand {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// [`TickStatus`] code of the tick that produced it.
    pub status: u32,
    /// Command number, starting at 1.
    pub seq: u64,
    /// The [`PlantState::seq`] this command answers.
    pub answers_seq: u64,
    /// Joint-velocity command ω, rad/s.
    pub omega: [f64; MAX_JOINTS],
    /// [`Mode`] code of the daemon.
    pub mode: u32,
    /// Network steps of the tick.
    pub iterations: u32,
    /// KKT residual of the tick.
    pub residual: f64,
    /// Identifies this run of the daemon (`CLOCK_MONOTONIC` at its start, ns): a new value
    /// means the daemon restarted, and `seq` counts from 1 again.
    pub epoch: u64,
}

impl JointCommand {
    /// An all-zero command (`seq = 0`: nothing sent yet).
    pub const fn empty() -> Self {
        JointCommand {
            schema: SCHEMA_VERSION,
            status: 0,
            seq: 0,
            answers_seq: 0,
            omega: [0.0; MAX_JOINTS],
            mode: 0,
            iterations: 0,
            residual: 0.0,
            epoch: 0,
        }
    }
}

wire_enum! {
    /// The robot's task on the wire ([`crate::robot::TaskSpace`]): how many coordinates a
    /// point takes.
    pub enum TaskKind {
        /// TCP position x, y, z and orientation.
        Spatial = 0 => "spatial",
        /// TCP x and y in the base's x-y plane.
        Planar = 1 => "planar",
    }
}

impl From<crate::robot::TaskSpace> for TaskKind {
    fn from(task: crate::robot::TaskSpace) -> Self {
        match task {
            crate::robot::TaskSpace::Spatial => TaskKind::Spatial,
            crate::robot::TaskSpace::Planar => TaskKind::Planar,
        }
    }
}

wire_enum! {
    /// What the daemon is doing.
    pub enum Mode {
        /// Not controlling: waiting for plant state or for a first target; command is zero.
        Idle = 0 => "idle",
        /// Tracking the active set-point.
        Running = 1 => "running",
        /// Holding the TCP where it was when `hold` came, with the same force.
        Holding = 2 => "holding",
        /// A fault stopped control; the command is zero until the fault clears.
        Fault = 3 => "fault",
    }
}

wire_enum! {
    /// Why the daemon is in [`Mode::Fault`].
    pub enum Fault {
        /// No fault.
        None = 0 => "none",
        /// The plant's state was non-finite or malformed for several ticks in a row.
        BadPlantState = 1 => "bad-plant-state",
        /// The controller returned non-finite results several ticks in a row.
        ControllerNonFinite = 2 => "controller-non-finite",
        /// The plant stopped publishing while the daemon was controlling.
        PlantSilent = 3 => "plant-silent",
        /// The measured pressing force crossed `[limits] max_force`: the reflex retreated
        /// the tool along the normal and holds it. A new set-point clears it.
        ForceLimit = 4 => "force-limit",
        /// A measured contact torque `J_pᵀF` crossed its `[limits] torque`: the same reflex.
        TorqueLimit = 5 => "torque-limit",
        /// `infeasible_fault_after` ticks in a row had no command meeting every constraint:
        /// the same reflex.
        Infeasible = 6 => "infeasible",
        /// No surface within `max_search_depth` of where it was expected (or lost): the
        /// tool holds rather than chase a vanished surface.
        NoSurface = 7 => "no-surface",
        /// The tare read force in free space beyond `max_free_force`: pressing refused.
        SensorLoaded = 8 => "sensor-loaded",
    }
}

impl Fault {
    /// The fault's name, `None` for no fault (`null` in `status --json`).
    pub fn label(self) -> Option<&'static str> {
        (self != Fault::None).then(|| self.name())
    }
}

/// A [`Setpoint`] on the wire: kinds as integers, parameters as floats.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("tactus::WireSetpoint.v2")]
pub struct WireSetpoint {
    /// 1 hold, 2 line, 3 oscillate, 4 circle, 5 arc.
    pub path_kind: u32,
    /// 1 constant, 2 ramp, 3 sine.
    pub force_kind: u32,
    /// Path parameters in the order of [`Path`]'s fields (booleans as 0.0 / 1.0).
    pub path: [f64; 24],
    /// Force-profile parameters in the order of [`ForceProfile`]'s fields.
    pub force: [f64; 4],
    /// Surface normal.
    pub normal: [f64; 3],
    /// Start time, s.
    pub start_time: f64,
    /// Force profile start time, s; NaN when it is `start_time`.
    pub force_start_time: f64,
    /// Surface margin, m; NaN when unknown.
    pub surface_margin: f64,
}

/// A wire value that does not decode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Unknown kind code.
    #[error("unknown {what} code {code}")]
    UnknownKind {
        /// Which field.
        what: &'static str,
        /// The code received.
        code: u32,
    },
}

fn put(dst: &mut [f64], at: &mut usize, src: &[f64]) {
    dst[*at..*at + src.len()].copy_from_slice(src);
    *at += src.len();
}

fn take3(src: &[f64], at: &mut usize) -> [f64; 3] {
    let v = [src[*at], src[*at + 1], src[*at + 2]];
    *at += 3;
    v
}

fn take(src: &[f64], at: &mut usize) -> f64 {
    let v = src[*at];
    *at += 1;
    v
}

impl WireSetpoint {
    /// Encodes a set-point.
    pub fn encode(sp: &Setpoint) -> Self {
        let mut path = [0.0; 24];
        let mut at = 0;
        let path_kind = match sp.path {
            Path::Hold { point } => {
                put(&mut path, &mut at, &point);
                1
            }
            Path::Line { from, to, duration } => {
                put(&mut path, &mut at, &from);
                put(&mut path, &mut at, &to);
                put(&mut path, &mut at, &[duration]);
                2
            }
            Path::Oscillate { centre, axis, amplitude, omega, phase } => {
                put(&mut path, &mut at, &centre);
                put(&mut path, &mut at, &axis);
                put(&mut path, &mut at, &[amplitude, omega, phase]);
                3
            }
            Path::Circle { centre, radius, omega, phase, u, v } => {
                put(&mut path, &mut at, &centre);
                put(&mut path, &mut at, &[radius, omega, phase]);
                put(&mut path, &mut at, &u);
                put(&mut path, &mut at, &v);
                4
            }
            Path::Arc { centre, radius, start, end, duration, outside, u, v } => {
                put(&mut path, &mut at, &centre);
                put(&mut path, &mut at, &[radius, start, end, duration, if outside { 1.0 } else { 0.0 }]);
                put(&mut path, &mut at, &u);
                put(&mut path, &mut at, &v);
                5
            }
        };
        let (force_kind, force) = match sp.force {
            ForceProfile::Constant { newtons } => (1, [newtons, 0.0, 0.0, 0.0]),
            ForceProfile::Ramp { from, to, duration } => (2, [from, to, duration, 0.0]),
            ForceProfile::Sine { mean, amplitude, omega, phase } => (3, [mean, amplitude, omega, phase]),
        };
        WireSetpoint {
            path_kind,
            force_kind,
            path,
            force,
            normal: sp.normal,
            start_time: sp.start_time,
            force_start_time: sp.force_start_time.unwrap_or(f64::NAN),
            surface_margin: sp.surface_margin.unwrap_or(f64::NAN),
        }
    }

    /// Decodes; the caller still runs [`Setpoint::validate`] on the result.
    pub fn decode(&self) -> Result<Setpoint, DecodeError> {
        let p = &self.path;
        let mut at = 0;
        let path = match self.path_kind {
            1 => Path::Hold { point: take3(p, &mut at) },
            2 => Path::Line { from: take3(p, &mut at), to: take3(p, &mut at), duration: take(p, &mut at) },
            3 => Path::Oscillate {
                centre: take3(p, &mut at),
                axis: take3(p, &mut at),
                amplitude: take(p, &mut at),
                omega: take(p, &mut at),
                phase: take(p, &mut at),
            },
            4 => Path::Circle {
                centre: take3(p, &mut at),
                radius: take(p, &mut at),
                omega: take(p, &mut at),
                phase: take(p, &mut at),
                u: take3(p, &mut at),
                v: take3(p, &mut at),
            },
            5 => Path::Arc {
                centre: take3(p, &mut at),
                radius: take(p, &mut at),
                start: take(p, &mut at),
                end: take(p, &mut at),
                duration: take(p, &mut at),
                outside: take(p, &mut at) != 0.0,
                u: take3(p, &mut at),
                v: take3(p, &mut at),
            },
            code => return Err(DecodeError::UnknownKind { what: "path kind", code }),
        };
        let f = &self.force;
        let force = match self.force_kind {
            1 => ForceProfile::Constant { newtons: f[0] },
            2 => ForceProfile::Ramp { from: f[0], to: f[1], duration: f[2] },
            3 => ForceProfile::Sine { mean: f[0], amplitude: f[1], omega: f[2], phase: f[3] },
            code => return Err(DecodeError::UnknownKind { what: "force kind", code }),
        };
        let force_start_time = if self.force_start_time.is_nan() { None } else { Some(self.force_start_time) };
        let surface_margin = if self.surface_margin.is_nan() { None } else { Some(self.surface_margin) };
        Ok(Setpoint { path, force, normal: self.normal, start_time: self.start_time, force_start_time, surface_margin })
    }
}

wire_enum! {
    /// What a client asks of the daemon.
    pub enum RequestKind {
        /// Reply with the current status.
        Status = 1 => "status",
        /// Follow `setpoint`'s path (and force), starting from where the arm is.
        Move = 2 => "move",
        /// Change only the force profile, ramping from the current force.
        Force = 3 => "force",
        /// Hold the TCP where it is, with the current force.
        Hold = 4 => "hold",
        /// Stop controlling: zero command, mode idle.
        Stop = 5 => "stop",
        /// Zero the force sensor in free space.
        Tare = 6 => "tare",
    }
}

/// A client request.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("tactus::Request.v1")]
pub struct Request {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// [`RequestKind`] code.
    pub kind: u32,
    /// The set-point for `Move` (path and force) and `Force` (force only).
    pub setpoint: WireSetpoint,
}

/// Live figures of the daemon, served by `status` and published as telemetry.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("tactus::Telemetry.v8")]
pub struct Telemetry {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// [`Mode`] code.
    pub mode: u32,
    /// [`Fault`] code.
    pub fault: u32,
    /// [`TickStatus`] code of the last tick.
    pub solver_status: u32,
    /// Network steps of the last tick.
    pub iterations: u32,
    /// Number of joints.
    pub dof: u32,
    /// Ticks run.
    pub seq: u64,
    /// Plant state sequence of the last tick.
    pub state_seq: u64,
    /// Controller time of the last tick, s.
    pub time: f64,
    /// Tangential position error, m.
    pub pos_err_m: f64,
    /// Measured pressing force along the set-point's normal, N.
    pub force_n: f64,
    /// Pressing force minus commanded, N.
    pub force_err_n: f64,
    /// Orientation error, rad.
    pub ori_err_rad: f64,
    /// ‖J_pᵀF‖, N·m.
    pub tau_norm: f64,
    /// KKT residual of the last tick.
    pub residual: f64,
    /// TCP position, m.
    pub tcp: [f64; 3],
    /// Commanded TCP position, m.
    pub target_pos: [f64; 3],
    /// Commanded pressing force, N.
    pub target_force_n: f64,
    /// Surface normal of the active set-point (zero before the first).
    pub normal: [f64; 3],
    /// Joint angles, rad.
    pub q: [f64; MAX_JOINTS],
    /// Joint-velocity command, rad/s.
    pub omega: [f64; MAX_JOINTS],
    /// Round trip median, ns (as the plant measures it).
    pub rtt_p50_ns: u64,
    /// Round trip 99th percentile, ns.
    pub rtt_p99_ns: u64,
    /// Largest round trip, ns.
    pub rtt_max_ns: u64,
    /// Commands the plant got late.
    pub late: u64,
    /// Periods with no command.
    pub missing: u64,
    /// Late or missing answers while the host stalled the plant itself.
    pub host_stalls: u64,
    /// Periods in which the host stalled the daemon: ticks on which the real-time thread
    /// woke more than half a period after the state was published or took more than half
    /// a period, plus one per plant state it slept through.
    pub rt_wake_stalls: u64,
    /// Plant state samples skipped between two ticks (the daemon fell behind).
    pub skipped_states: u64,
    /// Controller ticks run (while running, holding or retreating).
    pub controlled_ticks: u64,
    /// Controller ticks whose status was `tracking`.
    pub tracking_ticks: u64,
    /// Controller ticks whose status was `unconverged`.
    pub unconverged_ticks: u64,
    /// Controller ticks whose status was `infeasible` (each answered with the fallback).
    pub infeasible_ticks: u64,
    /// Controller ticks whose status was `saturated`.
    pub saturated_ticks: u64,
    /// Reflexes fired (force or torque limit, a run of infeasible ticks).
    pub reflexes: u64,
    /// Last tick: worst task-row error of the position rows, m/s.
    pub residual_linear: f64,
    /// Last tick: worst task-row error of the orientation rows, rad/s.
    pub residual_angular: f64,
    /// Last tick: worst joint-rate box violation, rad/s.
    pub violation_joint_rate: f64,
    /// Last tick: worst torque-rate row violation, N·m/s.
    pub violation_torque_rate: f64,
    /// [`Phase`] code.
    pub phase: u64,
    /// Stiffness the force row uses (learned or fixed), N/m.
    pub stiffness_n_m: f64,
    /// Force-sensor bias removed by the last tare, N.
    pub tare_bias: [f64; 3],
    /// Tares done.
    pub tares: u64,
    /// Tares refused (force in free space beyond `max_free_force`).
    pub tares_refused: u64,
    /// Contacts lost while pressing.
    pub contact_losses: u64,
    /// True pressing force along the set-point's normal, N, when the plant knows it
    /// ([`PLANT_TRUE_FORCE`]); NaN otherwise.
    pub true_force_n: f64,
    /// Controller compute time of the last tick, ns.
    pub compute_last_ns: u64,
    /// Largest controller compute time, ns.
    pub compute_max_ns: u64,
    /// Compute time (state read → command notified) median, ns.
    pub compute_p50_ns: u64,
    /// Compute time 99th percentile, ns.
    pub compute_p99_ns: u64,
    /// Wake latency (state published by the plant → read by `tactus-rt`) median, ns.
    pub wake_p50_ns: u64,
    /// Wake latency 99th percentile, ns.
    pub wake_p99_ns: u64,
    /// Largest wake latency, ns.
    pub wake_max_ns: u64,
    /// Set-points accepted since start.
    pub accepted: u64,
    /// Requests rejected since start.
    pub rejected: u64,
    /// Heap allocations made by the real-time thread since its loop began.
    pub rt_allocations: u64,
    /// Set-points the real-time thread refused after re-basing them.
    pub rt_refused: u64,
    /// Set-point generation the real-time thread runs.
    pub generation: u64,
    /// Waits (on the plant's state event, or its timeout) the real-time loop has made.
    pub rt_waits: u64,
    /// Times the real-time thread gave up the CPU since its loop began (the kernel's
    /// voluntary context switches of that thread). At most `rt_waits` while the thread
    /// blocks only in its one wait; more means it blocked somewhere else.
    pub rt_voluntary_switches: u64,
    /// Times the plant restarted (a new [`PlantState::epoch`]) while this daemon ran.
    pub plant_restarts: u64,
    /// Times the plant fell silent for `plant_silent_ms` and the daemon released its board
    /// to wait for it afresh (a dead plant's board must go before a new one can be made).
    pub plant_reconnects: u64,
    /// Heap allocations of the real-time thread while reconnecting to a restarted plant
    /// (iceoryx2 sets up the connection to the new plant's listener); kept apart from
    /// `rt_allocations`, which counts the steady state.
    pub rt_reconnect_allocations: u64,
    /// Ticks on which the command guard changed the controller's command (a rate or range
    /// limit it would have broken); 0 for the network, which keeps its box.
    pub guard_interventions: u64,
    /// Config reloads (SIGHUP) the real-time thread has applied.
    pub config_generation: u64,
    /// Config reloads rejected (a fixed setting changed, or the file is invalid).
    pub reloads_rejected: u64,
    /// Plant states refused as malformed (wrong schema or joint count, anything
    /// non-finite, a simulated time that did not advance), each answered with a zero
    /// command.
    pub refused_states: u64,
    /// Controller results refused as non-finite, each answered with a zero command.
    pub non_finite_ticks: u64,
    /// Per-tick records `tactus-rt` could not put in its trace ring (full: the supervisor
    /// fell behind); each is lost to recordings, never to the loop.
    pub trace_dropped: u64,
    /// Per-tick records the supervisor published on the trace service.
    pub trace_published: u64,
    /// Rehearsals `tactus-rt` ran (`[daemon] rehearse_us`: a twin of the task run shortly
    /// before a state is due, so the tick starts warm); 0 when off.
    pub rt_rehearsals: u64,
    /// Plant flags of the last state.
    pub plant_flags: u32,
    /// 1 when the daemon runs a `[faults]` plan (a fault-injection test build), else 0.
    pub fault_injection: u32,
    /// [`TaskKind`] code of the robot's task: how many coordinates a point takes.
    pub task_space: u32,
    /// Reserved, 0 (keeps the next field 8-byte aligned).
    pub reserved: u32,
    /// Distance from the TCP to the far hold point it approaches along a line at
    /// `approach_speed`, m; 0 when not approaching one.
    pub approach_remaining_m: f64,
    /// The arm's reach from its shoulder (the point of the first joint's axis nearest the
    /// second joint), m: no target farther is accepted.
    pub reach_m: f64,
    /// The robot's name (its URDF's), zero-padded UTF-8.
    pub robot: [u8; ROBOT_NAME_LEN],
    /// The plant driver's link to the robot, from the last state.
    pub link: RobotLinkStatus,
}

impl Telemetry {
    /// All zero, mode idle.
    pub const fn empty() -> Self {
        Telemetry {
            schema: SCHEMA_VERSION,
            mode: 0,
            fault: 0,
            solver_status: 0,
            iterations: 0,
            dof: 0,
            seq: 0,
            state_seq: 0,
            time: 0.0,
            pos_err_m: 0.0,
            force_n: 0.0,
            force_err_n: 0.0,
            ori_err_rad: 0.0,
            tau_norm: 0.0,
            residual: 0.0,
            tcp: [0.0; 3],
            target_pos: [0.0; 3],
            target_force_n: 0.0,
            normal: [0.0; 3],
            q: [0.0; MAX_JOINTS],
            omega: [0.0; MAX_JOINTS],
            rtt_p50_ns: 0,
            rtt_p99_ns: 0,
            rtt_max_ns: 0,
            late: 0,
            missing: 0,
            host_stalls: 0,
            rt_wake_stalls: 0,
            skipped_states: 0,
            controlled_ticks: 0,
            tracking_ticks: 0,
            unconverged_ticks: 0,
            infeasible_ticks: 0,
            saturated_ticks: 0,
            reflexes: 0,
            residual_linear: 0.0,
            residual_angular: 0.0,
            violation_joint_rate: 0.0,
            violation_torque_rate: 0.0,
            phase: 0,
            stiffness_n_m: 0.0,
            tare_bias: [0.0; 3],
            tares: 0,
            tares_refused: 0,
            contact_losses: 0,
            true_force_n: f64::NAN,
            compute_last_ns: 0,
            compute_max_ns: 0,
            compute_p50_ns: 0,
            compute_p99_ns: 0,
            wake_p50_ns: 0,
            wake_p99_ns: 0,
            wake_max_ns: 0,
            accepted: 0,
            rejected: 0,
            rt_allocations: 0,
            rt_refused: 0,
            generation: 0,
            rt_waits: 0,
            rt_voluntary_switches: 0,
            plant_restarts: 0,
            plant_reconnects: 0,
            rt_reconnect_allocations: 0,
            guard_interventions: 0,
            config_generation: 0,
            reloads_rejected: 0,
            refused_states: 0,
            non_finite_ticks: 0,
            trace_dropped: 0,
            trace_published: 0,
            rt_rehearsals: 0,
            plant_flags: 0,
            fault_injection: 0,
            task_space: 0,
            reserved: 0,
            approach_remaining_m: 0.0,
            reach_m: 0.0,
            robot: [0; ROBOT_NAME_LEN],
            link: RobotLinkStatus::none(),
        }
    }

    /// The robot's name, as sent.
    pub fn robot_name(&self) -> String {
        crate::text::unpadded_lossy(&self.robot)
    }
}

/// One tick of `tactus-rt`, every tick, for recordings and live views: what the loop read,
/// what it commanded and how it went. Written into a wait-free ring on the real-time thread,
/// published by the supervisor on the trace service ([`ServiceNames::trace`]). Base frame;
/// joint arrays hold `dof` entries.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("tactus::TickRecord.v1")]
pub struct TickRecord {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// Number of joints.
    pub dof: u32,
    /// [`Mode`] code after the tick.
    pub mode: u32,
    /// [`Fault`] code after the tick.
    pub fault: u32,
    /// [`Phase`] code after the tick.
    pub phase: u32,
    /// [`TickStatus`] code of the tick's solve.
    pub solver_status: u32,
    /// Network steps of the tick.
    pub iterations: u32,
    /// Plant flags of the state answered.
    pub plant_flags: u32,
    /// Command number (the daemon's `seq`): consecutive, from 1, one per command made.
    pub seq: u64,
    /// The plant state this tick answered.
    pub state_seq: u64,
    /// `CLOCK_MONOTONIC` when the plant published that state, ns.
    pub stamp_ns: u64,
    /// Plant time of that state, s.
    pub sim_time: f64,
    /// Controller time, s.
    pub time: f64,
    /// Measured joint angles θ, rad.
    pub q: [f64; MAX_JOINTS],
    /// Measured joint velocities θ̇, rad/s.
    pub qdot: [f64; MAX_JOINTS],
    /// Joint-velocity command ω, rad/s.
    pub omega: [f64; MAX_JOINTS],
    /// Measured wrench at the TCP (tared): force the tool applies, N, then torque, N·m.
    pub wrench: [f64; 6],
    /// True contact force, N, when the plant knows it (`plant_flags` has [`PLANT_TRUE_FORCE`]).
    pub true_force: [f64; 3],
    /// TCP position, m.
    pub tcp: [f64; 3],
    /// Commanded TCP position, m.
    pub target_pos: [f64; 3],
    /// Surface normal in force (zero before the first set-point).
    pub normal: [f64; 3],
    /// Tangential position error, m.
    pub pos_err_m: f64,
    /// Orientation error, rad.
    pub ori_err_rad: f64,
    /// Measured pressing force along the normal, N.
    pub force_n: f64,
    /// Pressing force minus commanded, N.
    pub force_err_n: f64,
    /// Commanded pressing force, N.
    pub target_force_n: f64,
    /// True pressing force along the normal, N; NaN when unknown.
    pub true_force_n: f64,
    /// ‖J_pᵀF‖, N·m.
    pub tau_norm: f64,
    /// KKT residual of the solve.
    pub residual: f64,
    /// Stiffness the force row uses, N/m.
    pub stiffness_n_m: f64,
    /// Set-point generation in force.
    pub generation: u64,
    /// State published → read by `tactus-rt`, ns.
    pub wake_ns: u64,
    /// State read → command on the board, ns.
    pub compute_ns: u64,
}

impl TickRecord {
    /// All zero (NaN true force).
    pub const fn empty() -> Self {
        TickRecord {
            schema: SCHEMA_VERSION,
            dof: 0,
            mode: 0,
            fault: 0,
            phase: 0,
            solver_status: 0,
            iterations: 0,
            plant_flags: 0,
            seq: 0,
            state_seq: 0,
            stamp_ns: 0,
            sim_time: 0.0,
            time: 0.0,
            q: [0.0; MAX_JOINTS],
            qdot: [0.0; MAX_JOINTS],
            omega: [0.0; MAX_JOINTS],
            wrench: [0.0; 6],
            true_force: [0.0; 3],
            tcp: [0.0; 3],
            target_pos: [0.0; 3],
            normal: [0.0; 3],
            pos_err_m: 0.0,
            ori_err_rad: 0.0,
            force_n: 0.0,
            force_err_n: 0.0,
            target_force_n: 0.0,
            true_force_n: f64::NAN,
            tau_norm: 0.0,
            residual: 0.0,
            stiffness_n_m: 0.0,
            generation: 0,
            wake_ns: 0,
            compute_ns: 0,
        }
    }
}

/// A set-point the daemon accepted, as requested and as resolved on the arm, published by
/// the supervisor on [`ServiceNames::orders`] for recordings.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("tactus::AcceptedOrder.v1")]
pub struct AcceptedOrder {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// [`RequestKind`] code.
    pub kind: u32,
    /// The order's generation.
    pub generation: u64,
    /// Controller time of the arm it was resolved on, s.
    pub time: f64,
    /// `CLOCK_MONOTONIC` at acceptance, ns.
    pub stamp_ns: u64,
    /// 1 when `requested` holds a set-point (move, force), else 0.
    pub has_requested: u32,
    /// 1 when `resolved` holds a set-point (move, force, hold), else 0.
    pub has_resolved: u32,
    /// The set-point as the client sent it.
    pub requested: WireSetpoint,
    /// The set-point placed on the arm (re-based on the TCP, ramp from the current force).
    pub resolved: WireSetpoint,
}

/// Longest rejection reason carried, bytes (UTF-8, zero-padded).
pub const REASON_LEN: usize = 160;

/// The daemon's answer to a [`Request`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("tactus::Response.v3")]
pub struct Response {
    /// [`SCHEMA_VERSION`].
    pub schema: u32,
    /// 1 accepted, 0 rejected.
    pub accepted: u32,
    /// Why it was rejected (UTF-8, zero-padded), empty when accepted.
    pub reason: [u8; REASON_LEN],
    /// Status at the time of the answer.
    pub telemetry: Telemetry,
}

impl Response {
    /// An acceptance with the current telemetry.
    pub fn accept(telemetry: Telemetry) -> Self {
        Response { schema: SCHEMA_VERSION, accepted: 1, reason: [0; REASON_LEN], telemetry }
    }

    /// A rejection with its reason (cut at a character boundary to fit).
    pub fn reject(reason: &str, telemetry: Telemetry) -> Self {
        Response { schema: SCHEMA_VERSION, accepted: 0, reason: crate::text::padded(reason), telemetry }
    }

    /// The reason as text (invalid UTF-8 replaced).
    pub fn reason_text(&self) -> String {
        crate::text::unpadded_lossy(&self.reason)
    }
}

/// Names of every service of one instance; every process derives them here.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// Blackboard with the newest [`PlantState`] (written by the simulator).
    pub state_board: String,
    /// Event: a new plant state is on the board.
    pub state_event: String,
    /// Blackboard with the newest [`JointCommand`] (written by the daemon's real-time thread).
    pub command_board: String,
    /// Event: a new command is on the board.
    pub command_event: String,
    /// Request-response: client requests to the daemon's supervisor.
    pub control: String,
    /// Publish-subscribe: decimated [`Telemetry`].
    pub telemetry: String,
    /// Publish-subscribe: every tick's [`TickRecord`].
    pub trace: String,
    /// Publish-subscribe: each [`AcceptedOrder`].
    pub orders: String,
    /// Publish-subscribe of bytes: the daemon's description (JSON: the config file in
    /// force, the robot's URDF text, its base and tip links), newest kept for late joiners.
    pub description: String,
}

/// Why an instance name was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("instance name `{0}` must be 1 to 40 characters of a-z, A-Z, 0-9, '-' and '_'")]
pub struct InstanceNameError(pub String);

/// How every process opens an instance's request service and telemetry: iceoryx2 refuses
/// to open a service with other settings, so these are the one definition (the Python
/// client reads them from `python/tactus/wire.json`, generated from here).
pub mod service_settings {
    /// Request service: clients served at once (the supervisor's queue is bounded by this
    /// times [`CONTROL_MAX_REQUESTS_IN_FLIGHT`]).
    pub const CONTROL_MAX_CLIENTS: usize = 16;
    /// Request service: requests one client may have unanswered at once.
    pub const CONTROL_MAX_REQUESTS_IN_FLIGHT: usize = 2;
    /// Request service: answers buffered per request.
    pub const CONTROL_RESPONSE_BUFFER: usize = 2;
    /// Request service: nodes that may open it.
    pub const CONTROL_MAX_NODES: usize = 24;
    /// Telemetry: subscribers at once.
    pub const TELEMETRY_MAX_SUBSCRIBERS: usize = 16;
    /// Telemetry: nodes that may open it.
    pub const TELEMETRY_MAX_NODES: usize = 24;
    /// Telemetry: samples a new subscriber gets from before it came.
    pub const TELEMETRY_HISTORY: usize = 1;
    /// Telemetry: samples a subscriber buffers (the oldest go first).
    pub const TELEMETRY_BUFFER: usize = 64;
    /// Trace: subscribers at once (recorders, live views, scripts).
    pub const TRACE_MAX_SUBSCRIBERS: usize = 8;
    /// Trace: nodes that may open it.
    pub const TRACE_MAX_NODES: usize = 24;
    /// Trace: records a new subscriber gets from before it came (none: it starts now).
    pub const TRACE_HISTORY: usize = 0;
    /// Trace: records a subscriber buffers (4 s at 1 kHz; a recorder that falls further
    /// behind loses the oldest and sees the gap in `seq`).
    pub const TRACE_BUFFER: usize = 4096;
    /// Accepted orders and the description: subscribers and nodes as the trace's
    /// ([`TRACE_MAX_SUBSCRIBERS`], [`TRACE_MAX_NODES`]): the same recorders and views.
    /// Accepted orders kept for a subscriber that comes later.
    pub const ORDERS_HISTORY: usize = 16;
    /// Accepted orders: buffered per subscriber.
    pub const ORDERS_BUFFER: usize = 256;
    /// Description: the newest one reaches a subscriber that comes later.
    pub const DESCRIPTION_HISTORY: usize = 1;
    /// Description: buffered per subscriber (one a reload).
    pub const DESCRIPTION_BUFFER: usize = 2;
    /// Description: the largest JSON text, bytes (a URDF of a 7-joint arm with inertias is
    /// ~20 KB; larger ones are cut and say so).
    pub const DESCRIPTION_MAX_BYTES: usize = 256 * 1024;
}

/// Where things of an instance live outside iceoryx2's default domain: the group's control
/// socket and a non-root user's own iceoryx2 domain. One definition, as
/// [`service_settings`].
pub mod places {
    /// Overrides [`DEFAULT_RUNTIME_DIR`].
    pub const RUNTIME_DIR_ENV: &str = "TACTUS_RUNTIME_DIR";
    /// Where instances keep their control sockets (systemd's `RuntimeDirectory=tactus`).
    pub const DEFAULT_RUNTIME_DIR: &str = "/run/tactus";
    /// The control socket's file in `<runtime dir>/<instance>/`.
    pub const CONTROL_SOCKET_FILE: &str = "control.sock";
    /// A non-root user's iceoryx2 root path, `UID` replaced by the user's id.
    pub const USER_DOMAIN_ROOT: &str = "/tmp/iceoryx2-uUID/";
    /// A non-root user's iceoryx2 file prefix, `UID` replaced by the user's id.
    pub const USER_DOMAIN_PREFIX: &str = "iox2uUID_";
}

impl ServiceNames {
    /// The services of instance `instance`.
    pub fn for_instance(instance: &str) -> Result<Self, InstanceNameError> {
        let ok = !instance.is_empty()
            && instance.len() <= 40
            && instance.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !ok {
            return Err(InstanceNameError(instance.to_owned()));
        }
        let n = |s: &str| format!("tactus/v{SCHEMA_VERSION}/{instance}/{s}");
        Ok(ServiceNames {
            state_board: n("plant/state"),
            state_event: n("plant/state-ready"),
            command_board: n("control/command"),
            command_event: n("control/command-ready"),
            control: n("control/requests"),
            telemetry: n("control/telemetry"),
            trace: n("control/trace"),
            orders: n("control/orders"),
            description: n("control/description"),
        })
    }
}

// Compile-time check that every message is `ZeroCopySend`.
const _: fn() = || {
    fn zero_copy_send<T: ZeroCopySend>() {}
    zero_copy_send::<PlantState>();
    zero_copy_send::<JointCommand>();
    zero_copy_send::<Request>();
    zero_copy_send::<Response>();
    zero_copy_send::<Telemetry>();
    zero_copy_send::<TickRecord>();
    zero_copy_send::<AcceptedOrder>();
};
