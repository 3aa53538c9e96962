//! The control task tick by tick, without processes: the mode/fault machine transition by
//! transition, orders placed on the arm, hostile plant states, silence, restarts, reloads
//! and the guard.

use nalgebra::Vector3;
use tactus_core::control::controller::{ControllerSettings, Variant};
use tactus_core::control::robot::RobotConfig;
use tactus_core::control::setpoint::{ForceProfile, Path, Setpoint};
use tactus_core::robot::TaskSpace;
use tactus_core::task::{
    transition, ArmSnapshot, ControlTask, Order, OrderKind, OrderOutcome, OrderRefusal, Resolved, TaskEvent,
    TaskSettings,
};
use tactus_core::wire::messages::{Fault, JointCommand, Mode, PlantState, PLANT_HOLDING, SCHEMA_VERSION};
use tactus_core::JointVector;

const THETA0: [f64; 7] = [-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909];
const PERIOD_NS: u64 = 10_000_000;

fn config() -> (RobotConfig, ControllerSettings) {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/iiwa7.toml");
    let robot = RobotConfig::load(&path).expect("shipped config");
    let settings = ControllerSettings::load(&path).expect("settings");
    (robot, settings)
}

struct Rig {
    task: ControlTask,
    order: Option<Order>,
    generation: u64,
    settings: TaskSettings,
}

fn rig() -> Rig {
    let (robot, controller) = config();
    let settings = TaskSettings::default();
    Rig {
        task: ControlTask::new(&robot, controller, settings, 42).expect("task"),
        order: None,
        generation: 0,
        settings,
    }
}

/// A well-formed iiwa state number `seq` of plant run `epoch`, at the paper's θ0.
fn state(seq: u64, epoch: u64) -> PlantState {
    let mut s = PlantState::empty();
    s.seq = seq;
    s.epoch = epoch;
    s.dof = 7;
    s.stamp_ns = 1_000_000_000 + seq * PERIOD_NS;
    s.sim_time = seq as f64 * 0.01;
    s.q[..7].copy_from_slice(&THETA0);
    s
}

impl Rig {
    fn order(&mut self, kind: OrderKind) {
        self.generation += 1;
        self.order = Some(Order { generation: self.generation, kind });
    }
    /// One tick for `s`, woken just after it was published.
    fn tick(&mut self, s: &PlantState) -> Option<JointCommand> {
        self.task.process(s, self.order.as_ref(), s.stamp_ns + 50_000).command
    }
    fn tcp(&self) -> Vector3<f64> {
        let mut ws = tactus_core::KinematicsWorkspace::new();
        ws.compute_pose_and_jacobian(self.task.controller().model(), &JointVector::from_column_slice(&state(1, 1).q));
        ws.tcp_position()
    }
    fn press(&mut self) {
        let tcp = self.tcp();
        self.order(OrderKind::Move(Setpoint::hold(tcp, 5.0, Vector3::z())));
    }
    fn mode(&self) -> (Mode, Fault) {
        (self.task.status().mode, self.task.status().fault)
    }
}

fn moving(cmd: &JointCommand) -> bool {
    cmd.omega.iter().any(|w| w.abs() > 1e-9)
}

// The machine, transition by transition.

#[test]
fn every_transition_of_the_mode_fault_machine() {
    use Fault as F;
    use Mode as M;
    use TaskEvent as E;
    type Row = ((M, F), E, (M, F));
    let table: &[Row] = &[
        // A reflex stops the set-point with its reason, only while controlling; a new order
        // clears it, a restart idles.
        ((M::Running, F::None), E::Reflex(F::ForceLimit), (M::Fault, F::ForceLimit)),
        ((M::Holding, F::None), E::Reflex(F::TorqueLimit), (M::Fault, F::TorqueLimit)),
        ((M::Idle, F::None), E::Reflex(F::ForceLimit), (M::Idle, F::None)),
        ((M::Fault, F::ForceLimit), E::OrderTaken { hold: false }, (M::Running, F::None)),
        ((M::Fault, F::Infeasible), E::PlantRestarted, (M::Idle, F::None)),
        // A plant restart stops motion and clears any fault.
        ((M::Running, F::None), E::PlantRestarted, (M::Idle, F::None)),
        ((M::Fault, F::BadPlantState), E::PlantRestarted, (M::Idle, F::None)),
        // Silence is a fault only while controlling.
        ((M::Running, F::None), E::PlantSilent, (M::Fault, F::PlantSilent)),
        ((M::Holding, F::None), E::PlantSilent, (M::Fault, F::PlantSilent)),
        ((M::Idle, F::None), E::PlantSilent, (M::Idle, F::None)),
        // The plant back: idle, not back into motion.
        ((M::Fault, F::PlantSilent), E::StateArrived, (M::Idle, F::None)),
        ((M::Running, F::None), E::StateArrived, (M::Running, F::None)),
        ((M::Fault, F::BadPlantState), E::StateArrived, (M::Fault, F::BadPlantState)),
        // Malformed states: a fault from any mode, the first cause kept.
        ((M::Running, F::None), E::BadStates, (M::Fault, F::BadPlantState)),
        ((M::Idle, F::None), E::BadStates, (M::Fault, F::BadPlantState)),
        ((M::Fault, F::ControllerNonFinite), E::BadStates, (M::Fault, F::ControllerNonFinite)),
        ((M::Fault, F::BadPlantState), E::GoodState, (M::Idle, F::None)),
        ((M::Fault, F::ControllerNonFinite), E::GoodState, (M::Fault, F::ControllerNonFinite)),
        ((M::Holding, F::None), E::GoodState, (M::Holding, F::None)),
        // A controller that keeps failing stops motion.
        ((M::Running, F::None), E::ControllerNonFinite, (M::Fault, F::ControllerNonFinite)),
        ((M::Idle, F::None), E::ControllerNonFinite, (M::Idle, F::None)),
        // Orders: a new one clears a fault; stop idles.
        ((M::Idle, F::None), E::OrderTaken { hold: false }, (M::Running, F::None)),
        ((M::Running, F::None), E::OrderTaken { hold: true }, (M::Holding, F::None)),
        ((M::Fault, F::ControllerNonFinite), E::OrderTaken { hold: false }, (M::Running, F::None)),
        ((M::Running, F::None), E::Stop, (M::Idle, F::None)),
        ((M::Fault, F::ControllerNonFinite), E::Stop, (M::Idle, F::None)),
    ];
    for &(from, event, to) in table {
        assert_eq!(transition(from.0, from.1, event), to, "{from:?} on {event:?}");
    }
}

// Orders placed on the arm, as the supervisor and the task both do.

fn arm(controlling: bool, has_setpoint: bool) -> ArmSnapshot {
    ArmSnapshot {
        time: 3.0,
        tcp: Vector3::new(0.5, -0.1, 0.05),
        controlling,
        has_setpoint,
        setpoint: Setpoint::hold(Vector3::new(0.4, 0.0, 0.05), 5.0, Vector3::z()),
        normal: Vector3::z(),
        force_now: if controlling { 5.0 } else { 0.0 },
        max_force: 50.0,
        phase: tactus_core::wire::messages::Phase::Free,
        workspace: tactus_core::control::workspace::Workspace::UNBOUNDED,
        approach_speed: 0.05,
    }
}

#[test]
fn a_move_starts_at_the_tcp_now_and_a_ramp_at_the_current_force() {
    let line = Setpoint {
        path: Path::Line { from: [0.0; 3], to: [0.6, -0.1, 0.05], duration: 2.0 },
        force: ForceProfile::Ramp { from: 0.0, to: 8.0, duration: 1.0 },
        normal: [0.0, 0.0, 1.0],
        start_time: 0.0,
        force_start_time: None,
        surface_margin: None,
    };
    let Resolved::Follow { setpoint, hold, .. } =
        OrderKind::Move(line).resolve(&arm(true, true), TaskSpace::Spatial).expect("valid")
    else {
        panic!("a move follows")
    };
    assert!(!hold);
    assert_eq!(setpoint.start_time, 3.0);
    assert_eq!(setpoint.path, Path::Line { from: [0.5, -0.1, 0.05], to: [0.6, -0.1, 0.05], duration: 2.0 });
    assert_eq!(setpoint.force, ForceProfile::Ramp { from: 5.0, to: 8.0, duration: 1.0 });
}

#[test]
fn a_hold_keeps_the_tcp_and_the_force_and_a_force_change_needs_a_path() {
    let Ok(Resolved::Follow { setpoint, hold: true, .. }) =
        OrderKind::Hold.resolve(&arm(true, true), TaskSpace::Spatial)
    else {
        panic!("a hold holds")
    };
    assert_eq!(setpoint.path, Path::Hold { point: [0.5, -0.1, 0.05] });
    assert_eq!(setpoint.force, ForceProfile::Constant { newtons: 5.0 });
    let force = OrderKind::Force(ForceProfile::Constant { newtons: 3.0 });
    assert_eq!(force.resolve(&arm(false, false), TaskSpace::Spatial), Err(OrderRefusal::NoSetpoint));
    // After a stop, a force change presses where the arm is.
    let Ok(Resolved::Follow { setpoint, .. }) = force.resolve(&arm(false, true), TaskSpace::Spatial) else {
        panic!("a force change after a stop holds the TCP")
    };
    assert_eq!(setpoint.path, Path::Hold { point: [0.5, -0.1, 0.05] });
    assert_eq!(OrderKind::Stop.resolve(&arm(true, true), TaskSpace::Spatial), Ok(Resolved::Stop));
}

#[test]
fn an_order_that_is_invalid_on_the_arm_is_refused_with_the_reason() {
    // A circle whose centre is NaN, and a 3-D set-point on a planar arm.
    let mut circle = Setpoint::hold(Vector3::zeros(), 5.0, Vector3::z());
    circle.path = Path::Circle {
        centre: [f64::NAN, 0.0, 0.0],
        radius: 0.1,
        omega: 0.5,
        phase: 0.0,
        u: [1.0, 0.0, 0.0],
        v: [0.0, 1.0, 0.0],
    };
    let e = OrderKind::Move(circle).resolve(&arm(true, true), TaskSpace::Spatial).expect_err("NaN centre");
    assert!(matches!(e, OrderRefusal::Setpoint(_)), "{e}");
    let e = OrderKind::Hold.resolve(&arm(true, true), TaskSpace::Planar).expect_err("out of the plane");
    assert!(e.to_string().contains("x-y plane"), "{e}");
}

// The task, tick by tick.

#[test]
fn idle_answers_each_new_state_once_with_a_zero_command() {
    let mut r = rig();
    let cmd = r.tick(&state(1, 1)).expect("an answer");
    assert_eq!((cmd.answers_seq, cmd.mode, moving(&cmd), cmd.epoch), (1, Mode::Idle.code(), false, 42));
    assert!(r.tick(&state(1, 1)).is_none(), "the same state is not answered twice");
    assert!(r.tick(&PlantState::empty()).is_none(), "seq 0 is no state");
    assert_eq!(r.tick(&state(2, 1)).expect("answer").seq, cmd.seq + 1);
    assert_eq!(r.task.status().arm.tcp, r.tcp(), "the arm is placed for the next order");
}

#[test]
fn a_move_runs_and_stop_idles_with_a_zero_command() {
    let mut r = rig();
    r.press();
    let out = r.task.process(&state(1, 1), r.order.as_ref(), state(1, 1).stamp_ns);
    assert_eq!(out.order, OrderOutcome::Taken);
    assert!(out.changed, "idle → running");
    let cmd = out.command.expect("answer");
    assert_eq!(cmd.mode, Mode::Running.code());
    assert!(moving(&cmd), "approaching the surface: {:?}", cmd.omega);
    assert_eq!(cmd.status, 1, "the cold first tick converged");
    r.order(OrderKind::Stop);
    let cmd = r.tick(&state(2, 1)).expect("answer");
    assert_eq!((cmd.mode, moving(&cmd)), (Mode::Idle.code(), false));
}

#[test]
fn an_order_is_taken_once_and_an_older_generation_is_ignored() {
    let mut r = rig();
    r.press();
    r.tick(&state(1, 1));
    let again = r.task.process(&state(2, 1), r.order.as_ref(), state(2, 1).stamp_ns);
    assert_eq!(again.order, OrderOutcome::None, "the same generation is not taken twice");
    let stale = Order { generation: 1, kind: OrderKind::Stop };
    let out = r.task.process(&state(3, 1), Some(&stale), state(3, 1).stamp_ns);
    assert_eq!((out.order, r.mode().0), (OrderOutcome::None, Mode::Running));
}

#[test]
fn an_order_refused_on_the_arm_is_counted_and_changes_nothing() {
    let mut r = rig();
    r.order(OrderKind::Force(ForceProfile::Constant { newtons: 3.0 }));
    let out = r.task.process(&state(1, 1), r.order.as_ref(), state(1, 1).stamp_ns);
    assert_eq!(out.order, OrderOutcome::Refused(OrderRefusal::NoSetpoint));
    assert_eq!((r.task.status().refused, r.mode().0), (1, Mode::Idle));
    assert!(!moving(&out.command.expect("answered")));
}

#[test]
fn malformed_plant_states_fault_after_the_configured_count_and_never_resume_motion() {
    let mut r = rig();
    r.press();
    assert!(moving(&r.tick(&state(1, 1)).expect("answer")));
    let limit = r.settings.fault_after_bad_ticks as u64;
    for k in 0..limit {
        let mut bad = state(2 + k, 1);
        // Hostile input of every kind: NaN, wrong joint count, wrong schema, infinite force.
        match k % 4 {
            0 => bad.q[3] = f64::NAN,
            1 => bad.dof = 6,
            2 => bad.schema = SCHEMA_VERSION + 1,
            _ => bad.wrench[2] = f64::INFINITY,
        }
        let cmd = r.tick(&bad).expect("every state is answered");
        assert!(!moving(&cmd), "a bad state gets a zero command");
        let expected = if k + 1 < limit { Mode::Running } else { Mode::Fault };
        assert_eq!(cmd.mode, expected.code(), "after {} bad states", k + 1);
    }
    assert_eq!(r.mode().1, Fault::BadPlantState);
    // Good states again: the fault clears to idle, not back into motion.
    let cmd = r.tick(&state(2 + limit, 1)).expect("answer");
    assert_eq!((cmd.mode, r.mode().1, moving(&cmd)), (Mode::Idle.code(), Fault::None, false));
}

#[test]
fn a_nan_measured_angle_is_refused_even_when_the_servo_set_point_is_the_input() {
    use tactus_core::wire::messages::PLANT_COMMANDED_Q;
    let mut r = rig();
    r.press();
    let servo = |seq: u64| {
        let mut s = state(seq, 1);
        s.q_commanded[..7].copy_from_slice(&THETA0);
        s.flags |= PLANT_COMMANDED_Q;
        s
    };
    assert!(moving(&r.tick(&servo(1)).expect("answer")));
    let mut bad = servo(2);
    bad.q[2] = f64::NAN;
    let cmd = r.tick(&bad).expect("answered");
    assert!(!moving(&cmd), "a NaN measured angle moved the arm: {:?}", cmd.omega);
    assert_eq!(r.task.status().refused_states, 1);
    assert!(moving(&r.tick(&servo(3)).expect("answer")), "one bad sample is no fault");
}

#[test]
fn a_plant_clock_that_stands_still_or_runs_back_is_refused_and_a_run_of_it_faults() {
    let mut r = rig();
    r.press();
    assert!(moving(&r.tick(&state(1, 1)).expect("answer")));
    let at = |seq: u64, time: f64| {
        let mut s = state(seq, 1);
        s.sim_time = time;
        s
    };
    // New states (seq 2, 3) whose simulated time repeats or goes back: refused, zero.
    for (seq, time) in [(2, 0.01), (3, 0.005)] {
        let cmd = r.tick(&at(seq, time)).expect("answered");
        assert!(!moving(&cmd), "state {seq} at {time} s moved the arm");
    }
    assert_eq!((r.task.status().refused_states, r.mode().0), (2, Mode::Running));
    // The clock runs on: motion resumes.
    assert!(moving(&r.tick(&at(4, 0.04)).expect("answer")));
    // A frozen clock for fault_after_bad_ticks states is the bad-plant-state fault.
    for seq in 5..5 + u64::from(r.settings.fault_after_bad_ticks) {
        r.tick(&at(seq, 0.04)).expect("answered");
    }
    assert_eq!(r.mode(), (Mode::Fault, Fault::BadPlantState));
    assert_eq!(r.task.status().refused_states, 2 + u64::from(r.settings.fault_after_bad_ticks));
    // A restarted plant's clock starts again from 0, and is taken.
    let cmd = r.tick(&state(1, 2)).expect("answered");
    assert_eq!(cmd.mode, Mode::Idle.code());
    assert_eq!(r.task.status().refused_states, 2 + u64::from(r.settings.fault_after_bad_ticks));
}

#[test]
fn an_order_on_a_malformed_state_waits_for_a_good_one() {
    let mut r = rig();
    r.press();
    let mut bad = state(1, 1);
    bad.q[0] = f64::NAN;
    let out = r.task.process(&bad, r.order.as_ref(), bad.stamp_ns);
    assert_eq!(out.order, OrderOutcome::Deferred);
    let out = r.task.process(&state(2, 1), r.order.as_ref(), state(2, 1).stamp_ns);
    assert_eq!((out.order, r.mode().0), (OrderOutcome::Taken, Mode::Running));
}

#[test]
fn a_silent_plant_while_controlling_is_a_fault_and_a_returning_one_idles() {
    let mut r = rig();
    r.press();
    let s1 = state(1, 1);
    r.tick(&s1);
    let silent_ns = r.settings.plant_silent_ns;
    assert!(r.task.process(&s1, None, s1.stamp_ns + silent_ns / 2).command.is_none());
    assert_eq!(r.mode().0, Mode::Running, "not silent yet");
    let out = r.task.process(&s1, None, s1.stamp_ns + silent_ns + 100_000_000);
    assert!(out.command.is_none() && out.changed);
    assert_eq!(r.mode(), (Mode::Fault, Fault::PlantSilent));
    assert!(r.task.plant_lost(s1.stamp_ns + silent_ns + 100_000_000));
    let cmd = r.tick(&state(2, 1)).expect("answer");
    assert_eq!((cmd.mode, r.mode().1, moving(&cmd)), (Mode::Idle.code(), Fault::None, false));
}

#[test]
fn a_restarted_plant_stops_motion_and_is_counted() {
    let mut r = rig();
    r.press();
    for seq in 1..=5 {
        r.tick(&state(seq, 1));
    }
    assert_eq!(r.mode().0, Mode::Running);
    let cmd = r.tick(&state(1, 2)).expect("the new plant's first state is answered");
    assert_eq!((cmd.mode, moving(&cmd)), (Mode::Idle.code(), false));
    assert_eq!(r.task.status().plant_restarts, 1);
    assert_eq!(r.tick(&state(2, 2)).expect("answer").answers_seq, 2);
}

#[test]
fn skipped_states_and_late_wake_ups_are_counted() {
    let mut r = rig();
    r.tick(&state(1, 1));
    r.tick(&state(2, 1));
    r.tick(&state(5, 1));
    assert_eq!(r.task.status().skipped_states, 2);
    assert_eq!(r.task.status().wake_stalls, 2, "slept through two states: two stalled periods");
    // A tick of ours that ran past the next state's arrival: the states it missed are ours.
    let s2 = state(5, 1);
    r.task.sent(s2.stamp_ns + 3 * PERIOD_NS);
    r.tick(&state(8, 1));
    assert_eq!(r.task.status().skipped_states, 4);
    assert_eq!(r.task.status().wake_stalls, 2, "skips after our own overrun are not the host's");
    let s = state(9, 1);
    r.task.process(&s, None, s.stamp_ns + PERIOD_NS);
    assert_eq!(r.task.status().wake_stalls, 3, "woke a whole period after the state went out");
}

#[test]
fn a_holding_plant_gets_a_zero_command() {
    let mut r = rig();
    r.press();
    let mut s = state(1, 1);
    s.flags = PLANT_HOLDING;
    let cmd = r.tick(&s).expect("answer");
    assert_eq!(cmd.mode, Mode::Running.code());
    assert!(!moving(&cmd), "the plant ignores commands while holding");
}

#[test]
fn a_reload_takes_effect_on_the_next_tick_without_dropping_the_set_point() {
    let mut r = rig();
    r.press();
    let before = r.tick(&state(1, 1)).expect("answer");
    let fastest = before.omega.iter().fold(0.0f64, |m, w| m.max(w.abs()));
    assert!(fastest > 0.01, "moving fast enough to see a tighter limit: {fastest}");
    // Half the fastest joint's rate: a limit the next command must be cut to.
    let tighter = 0.5 * fastest;
    let mut limits = *r.task.controller().limits();
    for i in 0..7 {
        limits.velocity_min[i] = -tighter;
        limits.velocity_max[i] = tighter;
    }
    let settings = *r.task.controller().settings();
    r.task.retune(settings, limits, 1);
    let after = r.tick(&state(2, 1)).expect("answer");
    assert_eq!(after.mode, Mode::Running.code(), "the set-point carries on");
    assert!(after.omega.iter().all(|w| w.abs() <= tighter + 1e-9), "new rate limit {tighter}: {:?}", after.omega);
    assert_eq!(r.task.status().config_generation, 1);
}

#[test]
fn the_guard_cuts_a_command_that_would_leave_the_range_and_counts_it() {
    let mut r = rig();
    r.press();
    r.tick(&state(1, 1));
    assert_eq!(r.task.status().guard_interventions, 0, "the network's own command passes");
    // JMPI ignores the joint box: with every joint on the edge of its range, only the
    // guard stands between its command and the limits.
    let mut limits = *r.task.controller().limits();
    for (i, q) in THETA0.iter().enumerate() {
        limits.position_min[i] = *q;
        limits.position_max[i] = *q;
    }
    let settings = ControllerSettings { variant: Variant::Jmpi, ..*r.task.controller().settings() };
    r.task.retune(settings, limits, 1);
    let out = r.task.process(&state(2, 1), None, state(2, 1).stamp_ns);
    let cmd = out.command.expect("answer");
    assert!(!moving(&cmd), "no joint may move off its edge: {:?}", cmd.omega);
    assert!(out.requested.iter().any(|w| w.abs() > 1e-9), "JMPI asked to move: {:?}", out.requested);
    assert_eq!(r.task.status().guard_interventions, 1);
}

// Reflexes.

/// `s` with the tool pressing `newtons` on the table (the force it applies, base frame).
fn pressing(mut s: PlantState, newtons: f64) -> PlantState {
    s.wrench[2] = -newtons;
    s
}

#[test]
fn a_force_above_the_limit_fires_the_reflex_in_the_same_tick_and_a_new_set_point_clears_it() {
    let mut r = rig();
    r.press();
    let max_force = r.task.controller().limits().max_force;
    let first = r.tick(&pressing(state(1, 1), 5.0)).expect("answer");
    assert_eq!(first.mode, Mode::Running.code());
    let cmd = r.tick(&pressing(state(2, 1), max_force + 1.0)).expect("answer");
    assert_eq!(r.mode(), (Mode::Fault, Fault::ForceLimit), "the same tick");
    assert_eq!(r.task.status().reflexes, 1);
    // The command retreats along the normal, with no motion along the surface or rotation.
    // Its first tick also takes the servos' set-point back to the measured angles: this
    // plant did not follow the first command, so that part is −ω of it (whose own motion
    // the step feed-forward made the task's: none along the surface, to its curvature).
    let model = r.task.controller().model().clone();
    let mut ws = tactus_core::KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(&model, &JointVector::from_column_slice(&state(1, 1).q));
    let retreat = JointVector::from_column_slice(&cmd.omega) + JointVector::from_column_slice(&first.omega);
    let v = ws.jacobian * retreat;
    let speed = r.task.controller().settings().retreat_speed;
    assert!((v[2] - speed).abs() < 1e-6, "retreats at {speed} m/s: {v:?}");
    assert!(v[0].abs() < 1e-6 && v[1].abs() < 1e-6, "nothing along the surface: {v:?}");
    assert!(v.fixed_rows::<3>(3).norm() < 1e-6, "no rotation: {v:?}");
    // It retreats until it has gone far enough with the force down, then holds still.
    let mut seq = 3;
    let mut retreating = 0;
    loop {
        let cmd = r.tick(&state(seq, 1)).expect("answer");
        seq += 1;
        if !moving(&cmd) {
            break;
        }
        retreating += 1;
        assert!(seq < 1000, "the retreat ends");
    }
    let distance = r.task.controller().settings().retreat_distance;
    assert!((retreating as f64 + 1.0) * speed * 0.01 >= distance - 1e-9, "{retreating} ticks of retreat");
    assert!(!moving(&r.tick(&state(seq, 1)).expect("answer")), "held");
    assert_eq!(r.mode(), (Mode::Fault, Fault::ForceLimit), "still named");
    r.press();
    r.tick(&state(seq + 1, 1));
    assert_eq!(r.mode(), (Mode::Running, Fault::None), "a new set-point clears it");
}

#[test]
fn a_contact_torque_past_its_limit_fires_the_reflex_and_a_set_point_above_max_force_is_refused() {
    let mut r = rig();
    r.press();
    r.tick(&pressing(state(1, 1), 5.0));
    // A sideways push under the force limit with a long lever: the torque limit trips.
    let mut s = state(2, 1);
    s.wrench[0] = 40.0;
    r.tick(&s);
    assert_eq!(r.mode(), (Mode::Fault, Fault::TorqueLimit));
    let max_force = r.task.controller().limits().max_force;
    let tcp = r.tcp();
    r.order(OrderKind::Move(Setpoint::hold(tcp, max_force * 2.0, Vector3::z())));
    let out = r.task.process(&state(3, 1), r.order.as_ref(), state(3, 1).stamp_ns);
    assert!(matches!(out.order, OrderOutcome::Refused(OrderRefusal::ForceAboveLimit { .. })), "{:?}", out.order);
}

#[test]
fn a_run_of_infeasible_ticks_is_a_fault_not_a_status_line() {
    let mut r = rig();
    r.press();
    let after = r.task.controller().settings().infeasible_fault_after;
    // Joint 1 half a radian past its limit: the box is empty on every tick (no rate keeps
    // both the range and the rate limit), though no force or torque limit is crossed.
    let beyond = |seq| {
        let mut s = state(seq, 1);
        s.q[0] = 2.5;
        s
    };
    for seq in 1..after as u64 {
        r.tick(&beyond(seq));
        assert_eq!(r.mode(), (Mode::Running, Fault::None), "tick {seq}: one infeasible tick is answered, not faulted");
        assert_eq!(r.task.status().tick_status, tactus_core::wire::messages::TickStatus::Infeasible);
    }
    r.tick(&beyond(after as u64));
    assert_eq!(r.mode(), (Mode::Fault, Fault::Infeasible), "{after} in a row");
    assert_eq!(r.task.status().infeasible_ticks, after as u64);
}

#[test]
fn the_rows_are_linearised_about_the_servo_set_point_when_the_plant_reports_it() {
    use tactus_core::wire::messages::PLANT_COMMANDED_Q;
    // The measured angles lag the servos' set-point; the command moves the set-point, so the
    // tick's kinematics are taken there when the plant says where it is, else measured.
    let lagging: Vec<f64> = THETA0.iter().enumerate().map(|(i, q)| q + 0.01 * (i as f64 + 1.0)).collect();
    for (flag, expect) in [(true, &lagging[..]), (false, &THETA0[..])] {
        let mut r = rig();
        r.press();
        let mut s = state(1, 1);
        s.q_commanded[..7].copy_from_slice(&lagging);
        if flag {
            s.flags |= PLANT_COMMANDED_Q;
        }
        r.tick(&s).expect("answered");
        let q = r.task.controller().kinematics().q;
        for i in 0..7 {
            assert_eq!(q[i], expect[i], "flag {flag}, joint {i}");
        }
    }
    // The measured angles' way is the paper's, and a setting keeps it.
    let (robot, controller) = config();
    let measured = ControllerSettings {
        joint_reference: tactus_core::control::controller::JointReference::Measured,
        ..controller
    };
    let mut r = Rig {
        task: ControlTask::new(&robot, measured, TaskSettings::default(), 42).expect("task"),
        order: None,
        generation: 0,
        settings: TaskSettings::default(),
    };
    r.press();
    let mut s = state(1, 1);
    s.q_commanded[..7].copy_from_slice(&lagging);
    s.flags |= PLANT_COMMANDED_Q;
    r.tick(&s).expect("answered");
    assert_eq!(r.task.controller().kinematics().q[0], THETA0[0]);
}

// The daemon's rehearsal (`[daemon] rehearse_us`): a clone of the task runs each state
// again shortly before the next is due, only to warm the caches.

#[test]
fn a_twin_rehearsing_every_state_computes_the_same_tick_and_changes_nothing_the_task_sends() {
    let mut alone = rig();
    let mut watched = rig();
    let mut twin = watched.task.clone();
    alone.press();
    watched.press();
    let mut q = THETA0;
    let mut moved = 0.0f64;
    for k in 1..=300 {
        let mut s = state(k, 1);
        s.q[..7].copy_from_slice(&q);
        let a = alone.tick(&s).expect("alone answers");
        let b = watched.tick(&s).expect("watched answers");
        // Late in the period, as the daemon runs it (1 ms before the next state).
        let rehearsed = twin.process(&s, watched.order.as_ref(), s.stamp_ns + PERIOD_NS - 1_000_000);
        assert_eq!(a, b, "tick {k}: the task beside a twin commanded otherwise");
        let r = rehearsed.command.expect("the twin answers");
        assert_eq!(r.omega, b.omega, "tick {k}: the rehearsal computed another command");
        for (qi, w) in q.iter_mut().zip(&a.omega) {
            *qi += w * PERIOD_NS as f64 * 1e-9;
        }
        moved = moved.max(a.omega.iter().fold(0.0f64, |m, w| m.max(w.abs())));
    }
    assert!(moved > 1e-4, "the arm approached the surface: {moved} rad/s");
    assert_eq!(twin.status().commands, watched.task.status().commands);
    assert_eq!(twin.status().mode, Mode::Running);
}
