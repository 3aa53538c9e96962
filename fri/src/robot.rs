//! The robot's end of an FRI session, as a Sunrise controller walks it: one monitoring
//! message a period, the client's answers graded for timeliness, the session's states
//! walked, commanded joint positions taken only in `COMMANDING_ACTIVE`. For a simulator
//! that plays the robot (and for tests against KUKA's own client SDK); a real robot's
//! controller does this itself.
//!
//! **What is ours, not KUKA's** (the SDK is the client's side and says nothing of it): the
//! grading of quality (the share of the last [`QUALITY_WINDOW`] messages answered before
//! the next was due: all of them EXCELLENT, 90% GOOD, 50% FAIR, less POOR); readiness
//! once a full window grades GOOD; [`RobotSettings::commanding_wait_periods`] in
//! `COMMANDING_WAIT`; and the overlay's end when quality falls below GOOD or a command
//! steps a joint faster than its speed limit. The real controller's thresholds are not
//! published.

use crate::messages::*;

/// Messages over which the answers' timeliness is graded.
pub const QUALITY_WINDOW: usize = 20;

/// How the robot runs a session.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSettings {
    /// Period of the monitoring messages, ms (`sendPeriod`, 1 to 10 on a real robot).
    pub send_period_ms: u32,
    /// Start the overlay as soon as the session is ready (a robot application that calls
    /// `FRIJointOverlay` at once); else on [`RobotSession::request_overlay`].
    pub overlay_at_once: bool,
    /// Periods in `COMMANDING_WAIT` before `COMMANDING_ACTIVE`, the client mirroring the
    /// interpolator meanwhile.
    pub commanding_wait_periods: u32,
    /// Joint speed limits, rad/s: a commanded step larger than this × the period ends the
    /// overlay, as the robot's safety would stop it.
    pub speed_limits: [f64; LBR_JOINTS],
    /// The robot's controller, reported in `robotInfo.controlMode`.
    pub control_mode: ControlMode,
}

/// Why the robot ended an overlay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OverlayEnd {
    /// The connection quality fell below GOOD.
    Quality(ConnectionQuality),
    /// A command stepped `joint` by `step` rad in one period, over its speed limit.
    Speed {
        /// Joint index.
        joint: usize,
        /// The step, rad.
        step: f64,
    },
    /// Asked for ([`RobotSession::end_overlay`]).
    Requested,
}

/// What a session has seen, for the simulator's status.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RobotCounters {
    /// Monitoring messages sent.
    pub sent: u64,
    /// Answers that reflected the message just sent, in time.
    pub on_time: u64,
    /// Messages with no answer in time (a late or missing one).
    pub unanswered: u64,
    /// Answers that reflected an older message (arrived late).
    pub stale: u64,
    /// Joint-position commands taken in `COMMANDING_ACTIVE`.
    pub commands_taken: u64,
    /// Overlays ended by the robot.
    pub overlays_ended: u64,
    /// Periods not graded because the robot itself was late ([`RobotSession::excuse_period`]).
    pub excused: u64,
}

/// One session, from the robot's side.
#[derive(Debug, Clone)]
pub struct RobotSession {
    settings: RobotSettings,
    state: SessionState,
    quality: ConnectionQuality,
    sequence: u32,
    answered_current: bool,
    excused_current: bool,
    recent: [bool; QUALITY_WINDOW],
    graded: usize,
    wait_left: u32,
    overlay_requested: bool,
    commanded: Option<[f64; LBR_JOINTS]>,
    ipo: [f64; LBR_JOINTS],
    counters: RobotCounters,
    last_end: Option<OverlayEnd>,
}

fn grade(on_time: usize) -> ConnectionQuality {
    match on_time {
        n if n == QUALITY_WINDOW => ConnectionQuality::Excellent,
        n if n * 10 >= QUALITY_WINDOW * 9 => ConnectionQuality::Good,
        n if n * 2 >= QUALITY_WINDOW => ConnectionQuality::Fair,
        _ => ConnectionQuality::Poor,
    }
}

/// What the robot measures this period (its plant), for the monitoring message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotMeasurement {
    /// Joint angles, rad.
    pub position: [f64; LBR_JOINTS],
    /// Joint torques, N·m.
    pub torque: [f64; LBR_JOINTS],
    /// External torques (measured minus the model's), N·m.
    pub external_torque: [f64; LBR_JOINTS],
    /// The interpolator's joint positions, rad (where the robot's own motion holds the arm).
    pub ipo_position: [f64; LBR_JOINTS],
    /// Unix time of the state: seconds, nanoseconds.
    pub timestamp: (u32, u32),
}

impl RobotSession {
    /// A session opened: `MONITORING_WAIT`, quality POOR until graded.
    pub fn new(settings: RobotSettings) -> Self {
        RobotSession {
            settings,
            state: SessionState::MonitoringWait,
            quality: ConnectionQuality::Poor,
            sequence: 0,
            answered_current: false,
            excused_current: false,
            recent: [false; QUALITY_WINDOW],
            graded: 0,
            wait_left: 0,
            overlay_requested: false,
            commanded: None,
            ipo: [0.0; LBR_JOINTS],
            counters: RobotCounters::default(),
            last_end: None,
        }
    }

    /// The session's state.
    pub fn state(&self) -> SessionState {
        self.state
    }

    /// The connection quality as last graded.
    pub fn quality(&self) -> ConnectionQuality {
        self.quality
    }

    /// Counters so far.
    pub fn counters(&self) -> RobotCounters {
        self.counters
    }

    /// Why the last overlay ended, if one did.
    pub fn last_end(&self) -> Option<OverlayEnd> {
        self.last_end
    }

    /// The joint positions commanded in `COMMANDING_ACTIVE` (from its start the
    /// interpolator's; None outside an overlay).
    pub fn commanded(&self) -> Option<[f64; LBR_JOINTS]> {
        self.commanded
    }

    /// The robot's own clock slipped this period (its host stalled it: a simulator's, never
    /// a real controller's): the client's answer to this period's message is not graded,
    /// on time or not, as a simulator's plant does not count a late command in a period it
    /// woke late itself.
    pub fn excuse_period(&mut self) {
        self.excused_current = true;
    }

    /// Start an overlay when the session is ready.
    pub fn request_overlay(&mut self) {
        self.overlay_requested = true;
    }

    /// End the overlay (the robot application's choice).
    pub fn end_overlay(&mut self) {
        self.overlay_requested = false;
        if matches!(self.state, SessionState::CommandingWait | SessionState::CommandingActive) {
            self.end(OverlayEnd::Requested);
        }
    }

    /// The robot application closes the session: IDLE from the next message on (the SDK's
    /// example clients then quit).
    pub fn close(&mut self) {
        self.state = SessionState::Idle;
        self.commanded = None;
    }

    fn end(&mut self, why: OverlayEnd) {
        self.state = SessionState::MonitoringWait;
        self.commanded = None;
        // A robot application starts an overlay again only if it asks again.
        self.overlay_requested = false;
        self.counters.overlays_ended += 1;
        self.last_end = Some(why);
    }

    /// The next monitoring message: grades the period that ends (was the last message
    /// answered in time?), walks the session, and reports `m`.
    pub fn next_message(&mut self, m: &RobotMeasurement) -> FriMonitoringMessage {
        self.ipo = m.ipo_position;
        if self.counters.sent > 0 && self.excused_current {
            self.counters.excused += 1;
        } else if self.counters.sent > 0 {
            if !self.answered_current {
                self.counters.unanswered += 1;
            }
            self.recent.rotate_left(1);
            self.recent[QUALITY_WINDOW - 1] = self.answered_current;
            self.graded = (self.graded + 1).min(QUALITY_WINDOW);
            if self.graded == QUALITY_WINDOW {
                self.quality = grade(self.recent.iter().filter(|&&x| x).count());
            }
        }
        self.excused_current = false;
        self.walk();
        self.answered_current = false;
        self.sequence = self.sequence.wrapping_add(1);
        self.counters.sent += 1;
        let overlay = matches!(self.state, SessionState::CommandingWait | SessionState::CommandingActive);
        FriMonitoringMessage {
            header: MessageHeader {
                message_identifier: LBR_MONITORING_MESSAGE_ID,
                sequence_counter: self.sequence,
                reflected_sequence_counter: 0,
            },
            robot_info: Some(RobotInfo {
                number_of_joints: Some(LBR_JOINTS as i32),
                safety_state: Some(SafetyState::NormalOperation as i32),
                drive_state: vec![DriveState::Active as i32; LBR_JOINTS],
                operation_mode: Some(OperationMode::AutomaticMode as i32),
                control_mode: Some(self.settings.control_mode as i32),
            }),
            monitor_data: Some(MessageMonitorData {
                measured_joint_position: Some(crate::joints(m.position)),
                measured_torque: Some(crate::joints(m.torque)),
                commanded_joint_position: Some(crate::joints(self.commanded.unwrap_or(m.ipo_position))),
                commanded_torque: Some(crate::joints([0.0; LBR_JOINTS])),
                external_torque: Some(crate::joints(m.external_torque)),
                read_io_request: vec![],
                timestamp: Some(TimeStamp { sec: m.timestamp.0, nanosec: m.timestamp.1 }),
            }),
            connection_info: Some(ConnectionInfo {
                session_state: self.state as i32,
                quality: self.quality as i32,
                send_period: Some(self.settings.send_period_ms),
                receive_multiplier: Some(1),
            }),
            ipo_data: overlay.then(|| MessageIpoData {
                joint_position: Some(crate::joints(m.ipo_position)),
                client_command_mode: Some(ClientCommandMode::Position as i32),
                overlay_type: Some(OverlayType::Joint as i32),
                tracking_performance: Some(if self.state == SessionState::CommandingActive { 1.0 } else { 0.0 }),
            }),
            requested_transformations: vec![],
            end_of_message_data: None,
        }
    }

    fn walk(&mut self) {
        let good = self.graded == QUALITY_WINDOW && self.quality >= ConnectionQuality::Good;
        match self.state {
            SessionState::Idle => {}
            SessionState::MonitoringWait => {
                if good {
                    self.state = SessionState::MonitoringReady;
                }
            }
            SessionState::MonitoringReady => {
                if !good {
                    self.state = SessionState::MonitoringWait;
                } else if self.overlay_requested || (self.settings.overlay_at_once && self.counters.overlays_ended == 0)
                {
                    self.state = SessionState::CommandingWait;
                    self.wait_left = self.settings.commanding_wait_periods;
                }
            }
            SessionState::CommandingWait | SessionState::CommandingActive => {
                if !good {
                    self.end(OverlayEnd::Quality(self.quality));
                } else if self.state == SessionState::CommandingWait {
                    if self.wait_left == 0 {
                        // Continuous with the interpolator: the first command's step is
                        // measured from where it holds the arm.
                        self.state = SessionState::CommandingActive;
                        self.commanded = Some(self.ipo);
                    } else {
                        self.wait_left -= 1;
                    }
                }
            }
        }
    }

    /// An answer from the client (decoded and checked). In `COMMANDING_ACTIVE` its joint
    /// positions become the commanded ones, unless a step exceeds a joint's speed limit
    /// (then the overlay ends and nothing is taken). Returns the positions taken.
    pub fn on_answer(&mut self, answer: &FriCommandMessage) -> Option<[f64; LBR_JOINTS]> {
        if answer.header.reflected_sequence_counter != self.sequence {
            self.counters.stale += 1;
            return None;
        }
        if !self.answered_current {
            self.answered_current = true;
            self.counters.on_time += 1;
        }
        if self.state != SessionState::CommandingActive {
            return None;
        }
        let q = crate::joint_array(answer.command_data.as_ref()?.joint_position.as_ref())?;
        let period = f64::from(self.settings.send_period_ms) * 1e-3;
        if let Some(prev) = self.commanded {
            for (joint, ((a, b), limit)) in q.iter().zip(prev).zip(self.settings.speed_limits).enumerate() {
                let step = (a - b).abs();
                if step > limit * period {
                    self.end(OverlayEnd::Speed { joint, step });
                    return None;
                }
            }
        }
        self.commanded = Some(q);
        self.counters.commands_taken += 1;
        Some(q)
    }
}
