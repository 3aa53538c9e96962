//! tactus-fri's work per datagram ([`tactus_fri::relay`]) and its force
//! ([`tactus_fri::force`]), without sockets: the robot's end of a session
//! ([`tactus_fri::robot`]) writes the datagrams, as a robot would, and the relay's answers
//! go back to it. What it refuses, what it publishes for tactusd, and what it answers.

use prost::Message;
use std::net::SocketAddr;
use tactus_core::wire::messages::{
    JointCommand, LinkKind, LinkQuality, LinkSession, PLANT_COMMANDED_Q, PLANT_HOLDING, SCHEMA_VERSION,
};
use tactus_core::{JointVector, KinematicsWorkspace};
use tactus_fri::config::{ExternalTorqueSign, FriConfig};
use tactus_fri::force::WrenchEstimator;
use tactus_fri::relay::{Refusal, Relay};
use tactus_fri::robot::*;
use tactus_fri::*;

fn config() -> FriConfig {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/iiwa7.toml");
    FriConfig::check(&path, Some("127.0.0.1:0"), Some("127.0.0.1")).expect("the shipped config")
}

const ROBOT: &str = "127.0.0.1:30200";
/// The paper's start.
const Q0: [f64; LBR_JOINTS] = [-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909];

fn robot() -> RobotSession {
    RobotSession::new(robot_settings())
}

fn measurement(k: u32, q: [f64; LBR_JOINTS]) -> RobotMeasurement {
    RobotMeasurement {
        position: q,
        torque: [0.0; LBR_JOINTS],
        external_torque: [0.0; LBR_JOINTS],
        ipo_position: Q0,
        timestamp: (1_800_000_000 + k / 100, (k % 100) * 10_000_000),
    }
}

fn from(addr: &str) -> SocketAddr {
    addr.parse().expect("address")
}

fn command_for(seq: u64, omega: f64) -> JointCommand {
    let mut c = JointCommand::empty();
    c.seq = seq;
    c.answers_seq = seq;
    c.omega[..LBR_JOINTS].fill(omega);
    c
}

/// Runs periods until the robot's session is `COMMANDING_ACTIVE`, every message answered by
/// the relay holding (no command); returns the number of periods.
fn to_active(robot: &mut RobotSession, relay: &mut Relay) -> u32 {
    for k in 0..100 {
        let m = robot.next_message(&measurement(k, Q0));
        let taken = relay.take(&m.encode_to_vec(), from(ROBOT), u64::from(k) * 10_000_000).expect("taken");
        let a = relay.answer(&taken, None).expect("an answer");
        robot.on_answer(&decode_command(&a.encode_to_vec()).expect("decodes"));
        if robot.state() == SessionState::CommandingActive {
            return k + 1;
        }
    }
    panic!("no overlay: {:?}", robot.state());
}

#[test]
fn the_wrench_of_a_press_comes_back_from_the_external_torques_it_causes() {
    let cfg = config();
    let model = &cfg.robot.model;
    let mut ws = KinematicsWorkspace::new();
    let mut q = JointVector::zeros();
    q.as_mut_slice()[..LBR_JOINTS].copy_from_slice(&Q0);
    ws.compute_pose_and_jacobian(model, &q);
    // The tool presses 5 N down and 1 N sideways; the surface pushes back: τ_ext = Jᵀ·(−F).
    let pressed = nalgebra::Vector3::new(1.0, 0.0, -5.0);
    let jp = ws.jacobian.fixed_rows::<3>(0);
    let tau = -(jp.transpose() * pressed);
    let tau: [f64; LBR_JOINTS] = std::array::from_fn(|j| tau[j]);
    let mut est = WrenchEstimator::new(ExternalTorqueSign::OnTool, cfg.wrench_damping);
    let w = est.wrench(model, &Q0, &tau).expect("a wrench");
    for i in 0..3 {
        assert!((w[i] - pressed[i]).abs() < 0.01, "force {:?} against {pressed:?}", &w[..3]);
    }
    for (i, t) in w[3..].iter().enumerate() {
        assert!(t.abs() < 0.01, "torque {i}: {t} N·m from a force at the TCP");
    }
    // The other convention reads the same torques as the opposite wrench.
    let mut by_tool = WrenchEstimator::new(ExternalTorqueSign::ByTool, cfg.wrench_damping);
    let w2 = by_tool.wrench(model, &Q0, &tau).expect("a wrench");
    assert!((w2[2] + pressed.z).abs() < 0.01, "{w2:?}");
    // lbr_fri_ros2_stack's damping (0.2) shrinks the press: why the default is 1e-4.
    let mut damped = WrenchEstimator::new(ExternalTorqueSign::OnTool, 0.2);
    let w3 = damped.wrench(model, &Q0, &tau).expect("a wrench");
    assert!(w3[2].abs() < 0.8 * pressed.z.abs(), "λ = 0.2 read {} N of 5", -w3[2]);
}

#[test]
fn states_hold_the_arm_until_the_overlay_runs_and_then_carry_the_commanded_angles() {
    let mut robot = robot();
    let mut relay = Relay::new(config(), 7);
    let mut k = 0u32;
    let mut held = 0;
    loop {
        let m = robot.next_message(&measurement(k, Q0));
        let taken = relay.take(&m.encode_to_vec(), from(ROBOT), u64::from(k) * 10_000_000).expect("taken");
        let s = taken.state.expect("a state");
        assert_eq!((s.seq, s.dof, s.schema, s.epoch), (u64::from(k) + 1, 7, SCHEMA_VERSION, 7));
        assert_eq!(&s.q[..7], &Q0);
        assert!((s.sim_time - f64::from(k) * 0.01).abs() < 1e-9, "the robot's clock: {}", s.sim_time);
        assert_ne!(s.flags & PLANT_COMMANDED_Q, 0);
        // The session as the robot reports it, in every state.
        let session = LinkSession::from_code(s.link.session).expect("a session code");
        let quality = LinkQuality::from_code(s.link.quality).expect("a quality code");
        if !taken.commanding {
            assert_ne!(s.flags & PLANT_HOLDING, 0, "a state outside the overlay must hold the arm");
            assert_ne!(session, LinkSession::CommandingActive);
            held += 1;
        } else {
            assert_eq!(s.flags & PLANT_HOLDING, 0);
            assert_eq!((session, quality), (LinkSession::CommandingActive, LinkQuality::Excellent));
            break;
        }
        let a = relay.answer(&taken, Some(&command_for(s.seq, 0.5))).expect("an answer");
        // Outside the overlay the answer mirrors the robot, whatever tactusd says.
        let q = joint_array(a.command_data.as_ref().and_then(|d| d.joint_position.as_ref())).expect("positions");
        assert_eq!(q, Q0);
        robot.on_answer(a);
        k += 1;
        assert!(k < 100, "no overlay");
    }
    assert!(held >= 20, "{held} held states: the robot grades a window first");
}

#[test]
fn in_the_overlay_a_fresh_command_steps_the_arm_and_a_stale_or_missing_one_holds_it() {
    let mut robot = robot();
    let mut relay = Relay::new(config(), 1);
    let k0 = to_active(&mut robot, &mut relay);
    let holds = relay.client_counters().holds;
    let m = robot.next_message(&measurement(k0, Q0));
    let taken = relay.take(&m.encode_to_vec(), from(ROBOT), 0).expect("taken");
    assert!(taken.commanding);
    let seq = taken.state.expect("state").seq;
    let a = relay.answer(&taken, Some(&command_for(seq, 0.5))).expect("an answer");
    let q = robot.on_answer(a).expect("the robot takes it");
    for j in 0..LBR_JOINTS {
        assert!((q[j] - (Q0[j] + 0.005)).abs() < 1e-12, "joint {j}: {} = q0 + ω·T", q[j]);
    }
    // A command answering an older state is tactusd's late answer: hold.
    let m = robot.next_message(&measurement(k0 + 1, q));
    let taken = relay.take(&m.encode_to_vec(), from(ROBOT), 0).expect("taken");
    let a = relay.answer(&taken, Some(&command_for(seq, 0.5))).expect("an answer");
    assert_eq!(robot.on_answer(a), Some(q), "held at the last position");
    // And none at all: hold.
    let m = robot.next_message(&measurement(k0 + 2, q));
    let taken = relay.take(&m.encode_to_vec(), from(ROBOT), 0).expect("taken");
    let a = relay.answer(&taken, None).expect("an answer");
    assert_eq!(robot.on_answer(a), Some(q));
    assert_eq!(relay.client_counters().holds - holds, 2);
    assert_eq!(robot.counters().overlays_ended, 0);
}

#[test]
fn foreign_malformed_and_stale_datagrams_are_dropped_and_counted_by_name() {
    let mut robot = robot();
    let mut relay = Relay::new(config(), 1);
    let good = robot.next_message(&measurement(0, Q0));
    let bytes = good.encode_to_vec();
    assert_eq!(relay.take(&bytes, from("10.0.0.9:30200"), 0).err(), Some(Refusal::Foreign(from("10.0.0.9:30200"))));
    assert!(matches!(
        relay.take(&bytes[..bytes.len() - 3], from(ROBOT), 0).err(),
        Some(Refusal::Malformed(WireError::Malformed { .. }))
    ));
    let mut eight = good.clone();
    if let Some(d) = eight.monitor_data.as_mut() {
        d.measured_joint_position = Some(JointValues { value: vec![0.0; 8] });
    }
    assert!(matches!(
        relay.take(&eight.encode_to_vec(), from(ROBOT), 0).err(),
        Some(Refusal::Malformed(WireError::JointCount { count: 8, .. }))
    ));
    assert!(relay.take(&bytes, from(ROBOT), 0).is_ok());
    // The same message again (a duplicate), then an older one after a newer (reordered).
    assert!(matches!(relay.take(&bytes, from(ROBOT), 0).err(), Some(Refusal::Stale(..))));
    let newer = robot.next_message(&measurement(1, Q0));
    let newest = robot.next_message(&measurement(2, Q0));
    assert!(relay.take(&newest.encode_to_vec(), from(ROBOT), 0).is_ok());
    assert!(matches!(relay.take(&newer.encode_to_vec(), from(ROBOT), 0).err(), Some(Refusal::Stale(..))));
    let c = relay.counters();
    assert_eq!((c.foreign, c.malformed, c.stale, c.messages), (1, 2, 2, 2));
    // tactusd learns of them with the next state, and of the session as the robot has it.
    let next = robot.next_message(&measurement(3, Q0));
    let state = relay.take(&next.encode_to_vec(), from(ROBOT), 0).expect("taken").state.expect("a state");
    let link = state.link;
    assert_eq!(LinkKind::from_code(link.kind), Some(LinkKind::KukaFri));
    assert_eq!((link.foreign, link.malformed, link.stale, link.dropped(), link.sessions), (1, 2, 2, 5, 1));
    assert_eq!(LinkSession::from_code(link.session), Some(LinkSession::MonitoringWait), "{link:?}");
}

#[test]
fn a_session_at_another_send_period_gets_no_state_and_a_holding_answer() {
    let mut robot = RobotSession::new(RobotSettings { send_period_ms: 5, ..robot_settings() });
    let mut relay = Relay::new(config(), 1);
    let m = robot.next_message(&measurement(0, Q0));
    let taken = relay.take(&m.encode_to_vec(), from(ROBOT), 0).expect("taken");
    assert!(taken.state.is_none(), "a 5 ms session for a 10 ms config");
    assert!(relay.answer(&taken, None).is_ok(), "answered all the same: the robot grades it");
    assert_eq!(relay.counters().period_mismatch, 1);
}

fn robot_settings() -> RobotSettings {
    RobotSettings {
        send_period_ms: 10,
        overlay_at_once: true,
        commanding_wait_periods: 2,
        speed_limits: [1.5; LBR_JOINTS],
        control_mode: ControlMode::PositionControlmode,
    }
}

#[test]
fn a_restarted_robot_session_is_a_new_plant_epoch_counting_from_one() {
    let mut relay = Relay::new(config(), 100);
    let mut first = robot();
    for k in 0..5 {
        let m = first.next_message(&measurement(k, Q0));
        relay.take(&m.encode_to_vec(), from(ROBOT), 0).expect("taken");
    }
    assert_eq!(relay.seq(), 5);
    // The controller restarted its application: the counter starts again, after a
    // silence. Without the silence the same message is a reordered one, and dropped.
    let mut second = robot();
    let m = second.next_message(&measurement(500, Q0));
    assert!(matches!(relay.take(&m.encode_to_vec(), from(ROBOT), 10_000_000).err(), Some(Refusal::Stale(1, 5))));
    let s = relay.take(&m.encode_to_vec(), from(ROBOT), 2_000_000_000).expect("taken").state.expect("state");
    assert_eq!((s.seq, s.sim_time), (1, 0.0));
    assert_ne!(s.epoch, 100, "tactusd must see a restarted plant");
    assert_eq!(relay.counters().sessions, 2);
}

#[test]
fn joint_rates_come_from_the_robots_clock() {
    let mut relay = Relay::new(config(), 1);
    let mut r = robot();
    let m = r.next_message(&measurement(0, Q0));
    relay.take(&m.encode_to_vec(), from(ROBOT), 0).expect("taken");
    let mut q = Q0;
    q[3] += 0.002;
    let m = r.next_message(&measurement(1, q));
    let s = relay.take(&m.encode_to_vec(), from(ROBOT), 0).expect("taken").state.expect("state");
    assert!((s.qdot[3] - 0.2).abs() < 1e-9, "{} rad/s", s.qdot[3]);
    assert_eq!(s.qdot[0], 0.0);
}

#[global_allocator]
static ALLOCATOR: tactus_core::alloc_counter::CountingAllocator = tactus_core::alloc_counter::CountingAllocator;

#[test]
fn a_period_in_the_overlay_takes_the_datagram_and_answers_without_allocating() {
    use tactus_core::alloc_counter::count_allocations;
    let mut robot = robot();
    let mut relay = Relay::new(config(), 1);
    let k0 = to_active(&mut robot, &mut relay);
    let datagrams: Vec<Vec<u8>> =
        (0..50).map(|k| robot.next_message(&measurement(k0 + k, Q0)).encode_to_vec()).collect();
    let mut out = Vec::with_capacity(MAX_MESSAGE_BYTES);
    let (answered, allocations) = count_allocations(|| {
        let mut answered = 0;
        for (k, d) in datagrams.iter().enumerate() {
            let Ok(taken) = relay.take(d, from(ROBOT), (u64::from(k0) + k as u64) * 10_000_000) else { continue };
            let seq = taken.state.map_or(0, |s| s.seq);
            let c = command_for(seq, 0.1);
            if let Ok(a) = relay.answer(&taken, Some(&c)) {
                out.clear();
                if a.encode(&mut out).is_ok() {
                    answered += 1;
                }
            }
        }
        answered
    });
    assert_eq!(answered, datagrams.len());
    assert_eq!(allocations, 0, "{allocations} allocations in {answered} periods");
}
