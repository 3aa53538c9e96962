//! The robot's end of a session ([`tactus_fri::robot`]) on its own: the states it walks,
//! the grading of the answers, and the overlay's ends. (`sdk.rs` runs it against KUKA's
//! own client.)

use tactus_fri::robot::*;
use tactus_fri::*;

fn settings() -> RobotSettings {
    RobotSettings {
        send_period_ms: 10,
        overlay_at_once: false,
        commanding_wait_periods: 3,
        speed_limits: [1.0; LBR_JOINTS],
        control_mode: ControlMode::PositionControlmode,
    }
}

const IPO: [f64; LBR_JOINTS] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7];

fn measurement() -> RobotMeasurement {
    RobotMeasurement {
        position: IPO,
        torque: [0.0; LBR_JOINTS],
        external_torque: [0.0; LBR_JOINTS],
        ipo_position: IPO,
        timestamp: (0, 0),
    }
}

/// One period: the next message, and (if `answer`) the client's answer to it with
/// `position`. Returns the message's state and what the robot took.
fn period(
    robot: &mut RobotSession,
    answer: bool,
    position: [f64; LBR_JOINTS],
) -> (SessionState, Option<[f64; LBR_JOINTS]>) {
    let m = robot.next_message(&measurement());
    let state = SessionState::try_from(m.connection_info.expect("session").session_state).expect("a state");
    let taken = if answer {
        robot.on_answer(&answer_to(
            &m.header,
            Some(MessageCommandData {
                joint_position: Some(joints(position)),
                cartesian_wrench_feed_forward: None,
                joint_torque: None,
                commanded_transformations: vec![],
                write_io_request: vec![],
            }),
        ))
    } else {
        None
    };
    (state, taken)
}

fn answer_to(h: &MessageHeader, data: Option<MessageCommandData>) -> FriCommandMessage {
    answer(h, 0, data)
}

fn active(robot: &mut RobotSession) {
    robot.request_overlay();
    for _ in 0..40 {
        if period(robot, true, IPO).0 == SessionState::CommandingActive {
            return;
        }
    }
    panic!("no overlay: {:?}", robot.state());
}

#[test]
fn a_session_answered_in_time_walks_to_commanding_active_and_takes_commands_only_there() {
    let mut robot = RobotSession::new(settings());
    let mut walk = vec![];
    let mut taken_before_active = 0;
    for k in 0..40 {
        if k == 25 {
            robot.request_overlay();
        }
        let (state, taken) = period(&mut robot, true, IPO);
        if state != SessionState::CommandingActive && taken.is_some() {
            taken_before_active += 1;
        }
        if walk.last() != Some(&state) {
            walk.push(state);
        }
    }
    assert_eq!(
        walk,
        [
            SessionState::MonitoringWait,
            SessionState::MonitoringReady,
            SessionState::CommandingWait,
            SessionState::CommandingActive
        ]
    );
    assert_eq!(taken_before_active, 0);
    assert_eq!(robot.quality(), ConnectionQuality::Excellent);
    assert!(robot.counters().commands_taken > 0);
}

#[test]
fn answers_missing_from_the_window_grade_the_quality_down_and_end_the_overlay() {
    let mut robot = RobotSession::new(settings());
    active(&mut robot);
    // 1 of 20 missing: GOOD, the overlay holds.
    period(&mut robot, false, IPO);
    period(&mut robot, true, IPO);
    assert_eq!(robot.quality(), ConnectionQuality::Good);
    assert_eq!(robot.state(), SessionState::CommandingActive);
    // 3 of 20 missing: FAIR, and the robot ends it.
    period(&mut robot, false, IPO);
    period(&mut robot, false, IPO);
    let (state, _) = period(&mut robot, true, IPO);
    assert_eq!(robot.quality(), ConnectionQuality::Fair);
    assert_eq!(state, SessionState::MonitoringWait);
    assert_eq!(robot.last_end(), Some(OverlayEnd::Quality(ConnectionQuality::Fair)));
    assert_eq!(robot.commanded(), None);
}

#[test]
fn a_step_over_a_joints_speed_limit_ends_the_overlay_and_is_not_taken() {
    let mut robot = RobotSession::new(settings());
    active(&mut robot);
    // 1 rad/s × 10 ms = 10 mrad a period: 9 mrad is taken, 11 more is not.
    let mut q = IPO;
    q[2] += 0.009;
    assert_eq!(period(&mut robot, true, q).1, Some(q));
    let mut jump = q;
    jump[2] += 0.011;
    assert_eq!(period(&mut robot, true, jump).1, None);
    match robot.last_end() {
        Some(OverlayEnd::Speed { joint: 2, step }) => assert!((step - 0.011).abs() < 1e-12, "{step}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(robot.state(), SessionState::MonitoringWait);
}

#[test]
fn an_answer_to_an_older_message_counts_as_stale_and_is_not_taken() {
    let mut robot = RobotSession::new(settings());
    active(&mut robot);
    let old = robot.next_message(&measurement());
    let _new = robot.next_message(&measurement());
    let mut q = IPO;
    q[0] += 0.001;
    let data = MessageCommandData {
        joint_position: Some(joints(q)),
        cartesian_wrench_feed_forward: None,
        joint_torque: None,
        commanded_transformations: vec![],
        write_io_request: vec![],
    };
    let before = robot.counters();
    assert_eq!(robot.on_answer(&answer_to(&old.header, Some(data))), None);
    assert_eq!(robot.counters().stale, before.stale + 1);
    assert_eq!(robot.commanded(), Some(IPO));
}
