//! tactus-fri's work per datagram, without the sockets: a monitoring message from the
//! robot becomes the [`PlantState`] tactusd reads, and tactusd's [`JointCommand`] (or its
//! absence) becomes the answer. The process (`main.rs`) owns the UDP socket and the
//! iceoryx2 ports and calls these in order: [`Relay::take`], then [`Relay::answer`].
//!
//! Outside `COMMANDING_ACTIVE` the robot takes no command: the state goes out with
//! [`PLANT_HOLDING`] (tactusd holds its set-point where the arm is and sends ω = 0), and
//! the answer is the SDK client's default. A session that restarts (the robot's counter
//! runs back, or an IDLE between) starts a new plant epoch, which tactusd counts as a
//! restarted plant.

use crate::client::{ClientCounters, ClientSession};
use crate::config::{Force, FriConfig};
use crate::decoder::MonitoringDecoder;
use crate::force::WrenchEstimator;
use crate::messages::*;
use crate::{joint_array, WireError, LBR_JOINTS};
use std::net::SocketAddr;
use tactus_core::latency::{host_stalled, LatencyStats};
use tactus_core::wire::messages::{
    JointCommand, LinkKind, LinkQuality, LinkSession, PlantState, RobotLinkStatus, PLANT_COMMANDED_Q, PLANT_HOLDING,
    SCHEMA_VERSION,
};

/// What the relay has seen, for the log, the report and the plant state's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RelayCounters {
    /// Monitoring messages taken.
    pub messages: u64,
    /// Datagrams from an address other than the robot's, dropped unanswered.
    pub foreign: u64,
    /// Datagrams that are no monitoring message of an LBR (truncated, another message,
    /// wrong joint count, non-finite), dropped unanswered.
    pub malformed: u64,
    /// Messages whose send period is not `[fri] send_period_ms`: answered holding, no
    /// state published.
    pub period_mismatch: u64,
    /// Messages repeated or older than the last (a reordered datagram): dropped.
    pub stale: u64,
    /// Sessions begun (the first, and each restart of the robot's).
    pub sessions: u64,
    /// States with no usable force (a singular pose's estimate): published with the last.
    pub force_missing: u64,
    /// Answers that left later than half a period after their message arrived (at this
    /// machine: the kernel's receive stamp).
    pub late_answers: u64,
    /// Datagrams that waited for our loop to read them past [`host_stalled`]'s bound (half
    /// a period, at least 500 µs): the host stalled tactus-fri (its thread is at real-time
    /// priority and waits only on them).
    pub host_stalls: u64,
    /// Times the states began to say [`PLANT_HOLDING`]: the robot left `COMMANDING_ACTIVE`
    /// (an overlay's end, a restarted session).
    pub holds_begun: u64,
}

/// The FRI session state as the wire's [`LinkSession`] (by name: a variant either side
/// may add must be placed here).
fn link_session(s: SessionState) -> LinkSession {
    match s {
        SessionState::Idle => LinkSession::Idle,
        SessionState::MonitoringWait => LinkSession::MonitoringWait,
        SessionState::MonitoringReady => LinkSession::MonitoringReady,
        SessionState::CommandingWait => LinkSession::CommandingWait,
        SessionState::CommandingActive => LinkSession::CommandingActive,
    }
}

/// The FRI connection quality as the wire's [`LinkQuality`].
fn link_quality(q: ConnectionQuality) -> LinkQuality {
    match q {
        ConnectionQuality::Poor => LinkQuality::Poor,
        ConnectionQuality::Fair => LinkQuality::Fair,
        ConnectionQuality::Good => LinkQuality::Good,
        ConnectionQuality::Excellent => LinkQuality::Excellent,
    }
}

/// Why a datagram was not taken.
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// From `0`, not the robot.
    Foreign(SocketAddr),
    /// Not an LBR monitoring message.
    Malformed(WireError),
    /// Its sequence counter, and the last one's.
    Stale(u32, u32),
}

/// A taken monitoring message: the state to publish (None: none, answer anyway).
#[derive(Debug, Clone, Copy)]
pub struct Taken {
    /// The message's send period, ms.
    pub send_period_ms: Option<u32>,
    /// The state for tactusd.
    pub state: Option<PlantState>,
    /// True when the robot takes joint positions now (`COMMANDING_ACTIVE`): wait for
    /// tactusd's command.
    pub commanding: bool,
}

/// The relay. See the module docs.
#[derive(Debug)]
pub struct Relay {
    cfg: FriConfig,
    decoder: MonitoringDecoder,
    out: FriCommandMessage,
    client: ClientSession,
    force: WrenchEstimator,
    wrench: [f64; 6],
    seq: u64,
    epoch: u64,
    last_counter: Option<u32>,
    last_state: SessionState,
    quality: ConnectionQuality,
    t0: Option<(u32, u32)>,
    last_arrival_ns: u64,
    last_sample: Option<(f64, [f64; LBR_JOINTS])>,
    counters: RelayCounters,
    latency: LatencyStats,
    wake: LatencyStats,
    /// The last state published was in `COMMANDING_ACTIVE`.
    commanding: bool,
    /// The Net F/T's sample for the next message (`force = "netft"`).
    sensor: Result<[f64; 6], crate::netft::NoSample>,
}

impl Relay {
    /// A relay for `cfg`'s robot; `epoch` identifies this run (`CLOCK_MONOTONIC`, ns).
    pub fn new(cfg: FriConfig, epoch: u64) -> Self {
        Relay {
            decoder: MonitoringDecoder::new(),
            out: crate::answer(&MessageHeader::default(), 0, Some(crate::position_command([0.0; LBR_JOINTS]))),
            client: ClientSession::new(cfg.limits),
            force: WrenchEstimator::new(cfg.external_torque_sign, cfg.wrench_damping),
            cfg,
            wrench: [0.0; 6],
            seq: 0,
            epoch,
            last_counter: None,
            last_state: SessionState::Idle,
            quality: ConnectionQuality::Poor,
            t0: None,
            last_arrival_ns: 0,
            last_sample: None,
            counters: RelayCounters::default(),
            latency: LatencyStats::new(),
            wake: LatencyStats::new(),
            commanding: false,
            sensor: Err(crate::netft::NoSample::None),
        }
    }

    fn period_ns(&self) -> u64 {
        u64::from(self.cfg.send_period_ms) * 1_000_000
    }

    /// The counters.
    pub fn counters(&self) -> RelayCounters {
        self.counters
    }

    /// The answers' counters.
    pub fn client_counters(&self) -> ClientCounters {
        self.client.counters()
    }

    /// The session's state and quality as the robot last reported them.
    pub fn session(&self) -> (SessionState, ConnectionQuality) {
        (self.last_state, self.quality)
    }

    /// The link as tactusd sees it in each state: the session, its quality, the drops.
    pub fn link_status(&self) -> RobotLinkStatus {
        let c = &self.counters;
        RobotLinkStatus {
            kind: LinkKind::KukaFri.code(),
            session: link_session(self.last_state).code(),
            quality: link_quality(self.quality).code(),
            reserved: 0,
            sessions: c.sessions,
            foreign: c.foreign,
            malformed: c.malformed,
            stale: c.stale,
            period_mismatches: c.period_mismatch,
            force_missing: c.force_missing,
        }
    }

    /// The last state's number.
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// How long answers took to leave after their message arrived, ns.
    pub fn latency(&self) -> &LatencyStats {
        &self.latency
    }

    /// The force sensor's newest sample (its frame), for the next message taken, with
    /// `force = "netft"`.
    pub fn set_sensor_sample(&mut self, sample: Result<[f64; 6], crate::netft::NoSample>) {
        self.sensor = sample;
    }

    /// How long datagrams waited for our loop, ns.
    pub fn wake(&self) -> &LatencyStats {
        &self.wake
    }

    /// Records a datagram that waited `ns` in the socket for our loop (a host stall by the
    /// rule every Tactus process counts them with, [`host_stalled`]).
    pub fn woke_after(&mut self, ns: u64) {
        self.wake.record(ns);
        if host_stalled(ns, self.period_ns()) {
            self.counters.host_stalls += 1;
        }
    }

    /// Records an answer that left `ns` after its message arrived.
    pub fn answered_after(&mut self, ns: u64) {
        self.latency.record(ns);
        if ns * 2 > self.period_ns() {
            self.counters.late_answers += 1;
        }
    }

    /// A datagram from `from`, arrived at `now_ns` (`CLOCK_MONOTONIC`). Allocation-free
    /// for a robot's messages (see [`MonitoringDecoder`]); a refusal's reason allocates.
    pub fn take(&mut self, bytes: &[u8], from: SocketAddr, now_ns: u64) -> Result<Taken, Refusal> {
        if from.ip() != self.cfg.robot_address {
            self.counters.foreign += 1;
            return Err(Refusal::Foreign(from));
        }
        if let Err(e) = self.decoder.decode(bytes) {
            self.counters.malformed += 1;
            return Err(Refusal::Malformed(e));
        }
        let m = self.decoder.message();
        let counter = m.header.sequence_counter;
        let info = m.connection_info.as_ref();
        let state = info.and_then(|i| SessionState::try_from(i.session_state).ok()).unwrap_or(SessionState::Idle);
        // The robot counts up by one a message. Behind the last after a silence of ten
        // periods or an IDLE is a new session (a controller restarts its application in
        // seconds); behind it otherwise is a reordered or repeated datagram.
        let silent = now_ns.saturating_sub(self.last_arrival_ns) >= 10 * self.period_ns();
        let restarted = match self.last_counter {
            None => true,
            Some(last) => {
                let behind = counter.wrapping_sub(last) > u32::MAX / 2 || counter == last;
                let after_idle = self.last_state == SessionState::Idle && state != SessionState::Idle;
                if behind && !silent && !after_idle {
                    self.counters.stale += 1;
                    return Err(Refusal::Stale(counter, last));
                }
                behind || after_idle
            }
        };
        self.last_arrival_ns = now_ns;
        self.last_counter = Some(counter);
        self.counters.messages += 1;
        if restarted {
            self.counters.sessions += 1;
            if self.counters.sessions > 1 {
                self.epoch = self.epoch.wrapping_add(1);
            }
            (self.seq, self.t0, self.last_sample) = (0, None, None);
        }
        self.last_state = state;
        self.quality =
            info.and_then(|i| ConnectionQuality::try_from(i.quality).ok()).unwrap_or(ConnectionQuality::Poor);
        // A session at another period than tactusd's controller is tuned for: no state
        // for tactusd (it faults plant-silent), the robot answered holding.
        let send_period_ms = info.and_then(|i| i.send_period);
        if send_period_ms.is_some_and(|p| p != self.cfg.send_period_ms) {
            self.counters.period_mismatch += 1;
            return Ok(Taken { send_period_ms, state: None, commanding: false });
        }
        let commanding = state == SessionState::CommandingActive;
        let state = self.state_of(now_ns, commanding);
        Ok(Taken { send_period_ms, state, commanding })
    }

    /// The plant state of `m`: measured angles, their rates over the robot's clock, the
    /// commanded angles, the wrench.
    fn state_of(&mut self, now_ns: u64, commanding: bool) -> Option<PlantState> {
        let d = self.decoder.message().monitor_data.as_ref()?;
        let q = joint_array(d.measured_joint_position.as_ref())?;
        let stamp = d.timestamp.as_ref().map(|t| (t.sec, t.nanosec));
        let period = f64::from(self.cfg.send_period_ms) * 1e-3;
        // The robot's clock, from this session's first message (in whole seconds and
        // nanoseconds apart: Unix seconds as an f64 keep only 0.2 µs); without one, periods.
        let t = match (stamp, self.t0) {
            (Some((s, ns)), Some((s0, ns0))) => {
                f64::from(s.wrapping_sub(s0) as i32) + (f64::from(ns) - f64::from(ns0)) * 1e-9
            }
            (Some(s), None) => {
                self.t0 = Some(s);
                0.0
            }
            (None, _) => (self.seq as f64) * period,
        };
        let qdot: [f64; LBR_JOINTS] = match self.last_sample {
            Some((t_prev, q_prev)) if t > t_prev => std::array::from_fn(|j| (q[j] - q_prev[j]) / (t - t_prev)),
            _ => [0.0; LBR_JOINTS],
        };
        self.last_sample = Some((t, q));
        match self.cfg.force {
            Force::ExternalTorque => match joint_array(d.external_torque.as_ref())
                .and_then(|tau| self.force.wrench(&self.cfg.robot.model, &q, &tau))
            {
                Some(w) => self.wrench = w,
                None => self.counters.force_missing += 1,
            },
            // No young, healthy sample: no force, which tactusd refuses (it holds, and
            // faults after `fault_after_bad_ticks`), never an old one passed as new.
            Force::Netft(_) => match self.sensor {
                Ok(w) => self.wrench = self.force.from_sensor(&self.cfg.robot.model, &q, &w),
                Err(_) => {
                    self.counters.force_missing += 1;
                    self.wrench = [f64::NAN; 6];
                }
            },
        }
        self.seq += 1;
        let mut s = PlantState::empty();
        s.schema = SCHEMA_VERSION;
        s.seq = self.seq;
        s.stamp_ns = now_ns;
        s.sim_time = t;
        s.dof = LBR_JOINTS as u32;
        s.q[..LBR_JOINTS].copy_from_slice(&q);
        s.qdot[..LBR_JOINTS].copy_from_slice(&qdot);
        s.wrench = self.wrench;
        s.epoch = self.epoch;
        if let Some(qc) = joint_array(d.commanded_joint_position.as_ref()) {
            s.q_commanded[..LBR_JOINTS].copy_from_slice(&qc);
            s.flags |= PLANT_COMMANDED_Q;
        }
        if !commanding {
            s.flags |= PLANT_HOLDING;
            if self.commanding {
                self.counters.holds_begun += 1;
            }
        }
        self.commanding = commanding;
        // The plant's round trip, as tactus-sim reports it: here the robot's datagram in to
        // our answer out, tactusd's tick inside it.
        let r = &self.latency;
        (s.rtt_last_ns, s.rtt_p50_ns, s.rtt_p99_ns, s.rtt_max_ns) = (r.last, r.p50, r.p99, r.max);
        let c = self.client.counters();
        (s.late, s.missing) = (self.counters.late_answers, c.holds);
        s.hold_events = self.counters.holds_begun;
        s.host_stalls = self.counters.host_stalls;
        s.link = self.link_status();
        Some(s)
    }

    /// The answer to the message last taken (`taken`), with tactusd's command `command`
    /// if one answered its state in time (None: hold). `Err` only for a message the SDK's
    /// client would not answer either (IDLE, no session, no positions). Allocation-free.
    pub fn answer(
        &mut self,
        taken: &Taken,
        command: Option<&JointCommand>,
    ) -> Result<&FriCommandMessage, crate::client::NoAnswer> {
        let omega = command
            .filter(|c| c.schema == SCHEMA_VERSION && c.answers_seq == self.seq && taken.state.is_some())
            .map(|c| std::array::from_fn(|j| c.omega[j]));
        let omega = if taken.commanding { omega } else { None };
        self.client.answer_into(self.decoder.message(), omega, &mut self.out)?;
        Ok(&self.out)
    }
}
