//! The client's end of a session: the answer to each monitoring message, as tactus-fri
//! gives it for tactusd. tactusd commands joint rates ω (rad/s); the robot takes absolute
//! joint positions, so the answer in `COMMANDING_ACTIVE` is the last answered position
//! plus ω·T, each joint's step held to its speed limit × T and its position to its range.
//! Outside it the answer is what KUKA's SDK client answers by default
//! (`LBRClient::monitor` and `waitForCommand`): the robot's commanded position while
//! monitoring, the interpolator's while the overlay starts. A late, missing or non-finite
//! ω never goes unanswered: the answer holds the last position (the robot grades a
//! missing answer, and below GOOD ends the overlay).

use crate::messages::*;

/// The share of a joint's speed limit a step stays under.
pub const SPEED_MARGIN: f64 = 1e-6;

/// A joint's range and speed, as the robot config gives them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimit {
    /// Lowest angle, rad.
    pub lower: f64,
    /// Highest angle, rad.
    pub upper: f64,
    /// Largest speed, rad/s.
    pub speed: f64,
}

/// What the answers did, for status and telemetry.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ClientCounters {
    /// Answers sent.
    pub answers: u64,
    /// Answers in `COMMANDING_ACTIVE` that held the last position: no fresh, finite ω.
    pub holds: u64,
    /// Answers in which a joint's step or position was held to its limit.
    pub limited: u64,
}

/// Why a monitoring message gets no answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoAnswer {
    /// The session is IDLE (the SDK's client sends nothing then either).
    Idle,
    /// A message without the session's state, or with a state this client does not know.
    NoSession,
    /// Commanding, but the message lacks the interpolator's (or the commanded) positions.
    NoPositions,
}

/// One session, from the client's side.
#[derive(Debug, Clone)]
pub struct ClientSession {
    limits: [JointLimit; LBR_JOINTS],
    last: Option<[f64; LBR_JOINTS]>,
    active: bool,
    sequence: u32,
    counters: ClientCounters,
}

/// The interpolator's joint positions of `m` (the commanding states carry them).
fn ipo_position(m: &FriMonitoringMessage) -> Result<[f64; LBR_JOINTS], NoAnswer> {
    m.ipo_data.as_ref().and_then(|d| crate::joint_array(d.joint_position.as_ref())).ok_or(NoAnswer::NoPositions)
}

impl ClientSession {
    /// A client for a robot with these joints.
    pub fn new(limits: [JointLimit; LBR_JOINTS]) -> Self {
        ClientSession { limits, last: None, active: false, sequence: 0, counters: ClientCounters::default() }
    }

    /// Counters so far.
    pub fn counters(&self) -> ClientCounters {
        self.counters
    }

    /// The last position answered, rad.
    pub fn last(&self) -> Option<[f64; LBR_JOINTS]> {
        self.last
    }

    /// The answer to `m` (decoded and checked), with tactusd's newest joint rates `omega`
    /// (rad/s; None: none came in time for this message). Allocates the answer; the loop
    /// uses [`answer_into`](Self::answer_into).
    pub fn answer(
        &mut self,
        m: &FriMonitoringMessage,
        omega: Option<[f64; LBR_JOINTS]>,
    ) -> Result<FriCommandMessage, NoAnswer> {
        let mut out = crate::answer(&m.header, 0, None);
        self.answer_into(m, omega, &mut out)?;
        Ok(out)
    }

    /// [`answer`](Self::answer) written into `out`, whose buffers it reuses: no allocation
    /// once `out` has held an answer. `out` is unchanged when there is no answer.
    pub fn answer_into(
        &mut self,
        m: &FriMonitoringMessage,
        omega: Option<[f64; LBR_JOINTS]>,
        out: &mut FriCommandMessage,
    ) -> Result<(), NoAnswer> {
        let info = m.connection_info.as_ref().ok_or(NoAnswer::NoSession)?;
        let state = SessionState::try_from(info.session_state).map_err(|_| NoAnswer::NoSession)?;
        let period = f64::from(info.send_period.unwrap_or(0)) * 1e-3;
        let position = match state {
            SessionState::Idle => {
                self.active = false;
                return Err(NoAnswer::Idle);
            }
            SessionState::MonitoringWait | SessionState::MonitoringReady => {
                self.active = false;
                m.monitor_data
                    .as_ref()
                    .and_then(|d| crate::joint_array(d.commanded_joint_position.as_ref()))
                    .ok_or(NoAnswer::NoPositions)?
            }
            SessionState::CommandingWait => {
                self.active = false;
                ipo_position(m)?
            }
            SessionState::CommandingActive => {
                // Continuous with the interpolator: the first step starts where it holds the arm.
                let from = match (self.active, self.last) {
                    (true, Some(last)) => last,
                    _ => ipo_position(m)?,
                };
                self.active = true;
                match omega.filter(|w| w.iter().all(|x| x.is_finite())) {
                    Some(w) => self.step(from, w, period),
                    None => {
                        self.counters.holds += 1;
                        from
                    }
                }
            }
        };
        self.last = Some(position);
        out.header = crate::answer_header(&m.header, self.sequence);
        out.end_of_message_data = None;
        let data = out.command_data.get_or_insert_with(|| crate::position_command(position));
        let joints = data.joint_position.get_or_insert_with(|| crate::joints(position));
        joints.value.clear();
        joints.value.extend_from_slice(&position);
        data.cartesian_wrench_feed_forward = None;
        data.joint_torque = None;
        data.commanded_transformations.clear();
        data.write_io_request.clear();
        self.sequence = self.sequence.wrapping_add(1);
        self.counters.answers += 1;
        Ok(())
    }

    /// `from + ω·T`, each joint's step held to its speed × T and its angle to its range.
    fn step(&mut self, from: [f64; LBR_JOINTS], omega: [f64; LBR_JOINTS], period: f64) -> [f64; LBR_JOINTS] {
        let mut limited = false;
        let q = std::array::from_fn(|j| {
            let l = self.limits[j];
            // A hair under the limit: the step is a difference of two rounded angles, and
            // the robot checks it against its limit exactly.
            let max_step = l.speed * period * (1.0 - SPEED_MARGIN);
            // Into the range, but never by more than a step: an arm outside it comes back
            // at its speed, not in one jump.
            let q = (from[j] + omega[j] * period).clamp(l.lower, l.upper).clamp(from[j] - max_step, from[j] + max_step);
            limited |= q != from[j] + omega[j] * period;
            q
        });
        if limited {
            self.counters.limited += 1;
        }
        q
    }
}
