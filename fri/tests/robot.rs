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

/// One period: the next message, and (if `answered`) the client's answer to it with
/// `position`. Returns the message's state and what the robot took.
fn period(
    robot: &mut RobotSession,
    answered: bool,
    position: [f64; LBR_JOINTS],
) -> (SessionState, Option<[f64; LBR_JOINTS]>) {
    let m = robot.next_message(&measurement());
    let state = SessionState::try_from(m.connection_info.expect("session").session_state).expect("a state");
    let taken = if answered { robot.on_answer(&answer(&m.header, 0, Some(position_command(position)))) } else { None };
    (state, taken)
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
    let before = robot.counters();
    assert_eq!(robot.on_answer(&answer(&old.header, 0, Some(position_command(q)))), None);
    assert_eq!(robot.counters().stale, before.stale + 1);
    assert_eq!(robot.commanded(), Some(IPO));
}

// ---- The client's end (tactus-fri's answers) against the robot's end. ----

use tactus_fri::client::*;

const LIMITS: [JointLimit; LBR_JOINTS] = [JointLimit { lower: -2.0, upper: 2.0, speed: 1.0 }; LBR_JOINTS];

/// Periods of a session between the two ends on a robot whose joints go where they are
/// commanded; `omega(k)` is tactusd's rate for period k. Returns the positions the robot
/// took, per period (None: nothing taken).
fn run(
    robot: &mut RobotSession,
    client: &mut ClientSession,
    periods: usize,
    omega: impl Fn(usize) -> Option<[f64; LBR_JOINTS]>,
) -> Vec<Option<[f64; LBR_JOINTS]>> {
    let mut q = IPO;
    (0..periods)
        .map(|k| {
            let m = robot.next_message(&RobotMeasurement { position: q, ..measurement() });
            let m = decode_monitoring(&prost::Message::encode_to_vec(&m)).expect("the robot's message");
            let a = client.answer(&m, omega(k)).ok()?;
            let taken = robot.on_answer(&decode_command(&prost::Message::encode_to_vec(&a)).expect("our answer"));
            if let Some(t) = taken {
                q = t;
            }
            taken
        })
        .collect()
}

fn overlay_robot() -> RobotSession {
    RobotSession::new(RobotSettings { overlay_at_once: true, ..settings() })
}

#[test]
fn tactusds_rates_become_positions_the_robot_takes_from_the_interpolator_on() {
    let (mut robot, mut client) = (overlay_robot(), ClientSession::new(LIMITS));
    let mut w = [0.0; LBR_JOINTS];
    w[1] = 0.5;
    let taken: Vec<_> = run(&mut robot, &mut client, 60, |_| Some(w)).into_iter().flatten().collect();
    assert!(taken.len() > 20, "{} taken", taken.len());
    // From the interpolator on, 0.5 rad/s × 10 ms a period on joint 1, the rest still.
    for (k, q) in taken.iter().enumerate() {
        let expected = IPO[1] + 0.005 * (k + 1) as f64;
        assert!((q[1] - expected).abs() < 1e-12, "period {k}: {} against {expected}", q[1]);
        assert_eq!(q[0], IPO[0]);
    }
    assert_eq!(robot.counters().overlays_ended, 0);
    assert_eq!(robot.quality(), ConnectionQuality::Excellent);
    assert_eq!(client.counters().holds, 0);
}

#[test]
fn a_rate_over_the_joints_speed_is_held_to_it_and_the_robot_never_ends_the_overlay() {
    let (mut robot, mut client) = (overlay_robot(), ClientSession::new(LIMITS));
    let mut w = [0.0; LBR_JOINTS];
    w[2] = 10.0;
    w[4] = -3.0;
    let taken: Vec<_> = run(&mut robot, &mut client, 60, |_| Some(w)).into_iter().flatten().collect();
    assert!(taken.len() > 20);
    for pair in taken.windows(2) {
        assert!((pair[1][2] - pair[0][2] - 0.01).abs() < 1e-7, "{:?}", pair);
    }
    assert_eq!(robot.counters().overlays_ended, 0, "{:?}", robot.last_end());
    assert!(client.counters().limited > 20);
}

#[test]
fn a_joint_driven_to_its_range_stops_there() {
    let (mut robot, mut client) = (overlay_robot(), ClientSession::new(LIMITS));
    let mut w = [0.0; LBR_JOINTS];
    w[6] = 1.0;
    let taken: Vec<_> = run(&mut robot, &mut client, 300, |_| Some(w)).into_iter().flatten().collect();
    let last = taken.last().expect("taken");
    assert_eq!(last[6], 2.0);
    assert!(taken.iter().all(|q| q[6] <= 2.0));
}

#[test]
fn a_late_missing_or_non_finite_rate_is_answered_holding_the_last_position() {
    let (mut robot, mut client) = (overlay_robot(), ClientSession::new(LIMITS));
    let mut w = [0.0; LBR_JOINTS];
    w[0] = 0.2;
    let mut nan = w;
    nan[3] = f64::NAN;
    // Rates until period 40, then 10 periods without, then 10 with a NaN, then rates again.
    let rate = |k: usize| match k {
        40..50 => None,
        50..60 => Some(nan),
        _ => Some(w),
    };
    let taken = run(&mut robot, &mut client, 80, rate);
    let held: Vec<_> = taken[40..60].iter().map(|q| q.expect("answered and taken")).collect();
    assert!(held.iter().all(|q| *q == held[0]), "the position moved while held");
    assert_eq!(held[0], taken[39].expect("taken"));
    assert!(taken[60].expect("taken")[0] > held[0][0], "moving again after");
    assert_eq!(client.counters().holds, 20);
    assert_eq!(robot.counters().unanswered, 0);
    assert_eq!(robot.counters().overlays_ended, 0);
}

#[test]
fn an_idle_session_gets_no_answer() {
    let mut robot = overlay_robot();
    let mut client = ClientSession::new(LIMITS);
    robot.close();
    let m = robot.next_message(&measurement());
    assert_eq!(client.answer(&m, None).err(), Some(NoAnswer::Idle));
}

#[test]
fn a_period_the_robot_itself_was_late_in_is_not_graded() {
    let mut robot = RobotSession::new(settings());
    active(&mut robot);
    // Three unanswered periods the robot excused: still EXCELLENT, the overlay holds.
    for _ in 0..3 {
        period(&mut robot, false, IPO);
        robot.excuse_period();
    }
    period(&mut robot, true, IPO);
    assert_eq!(robot.quality(), ConnectionQuality::Excellent);
    assert_eq!(robot.state(), SessionState::CommandingActive);
    assert_eq!(robot.counters().excused, 3);
    // The same three, not excused, end it.
    for _ in 0..3 {
        period(&mut robot, false, IPO);
    }
    period(&mut robot, true, IPO);
    assert_eq!(robot.state(), SessionState::MonitoringWait);
}
