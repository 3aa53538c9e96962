//! The plant task: one period of the simulated robot controller, without processes.
//!
//! Each period [`PlantTask::state`] stamps the sample to publish, [`PlantTask::receive`]
//! takes every command seen on the daemon's board while waiting (the round trip is measured
//! here), and [`PlantTask::end_period`] counts what the daemon missed, holds the arm after
//! `hold_after_missed` silent periods and says what to apply; [`PlantTask::step`] moves the
//! arm by one period. Allocation-free after [`PlantTask::new`]; `process.rs` only does the
//! plumbing (clock, iceoryx2, signals, logs) around it.

use crate::config::SimConfig;
use crate::engine::{Engine, EngineError};
use tactus_core::latency::LatencyStats;
use tactus_core::wire::messages::{JointCommand, PlantState, PLANT_HOLDING, PLANT_LOCKSTEP, SCHEMA_VERSION};
use tactus_core::{JointVector, MAX_JOINTS};

/// What a command seen on the board meant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Receipt {
    /// Nothing new on the board.
    Nothing,
    /// It answers the state of this period: stop waiting.
    Answer,
    /// A new command, answering an earlier state (late, or counted as a host stall).
    Late,
    /// A new command for no state of ours (ahead, or from before a restart of ours).
    Other,
    /// A command that is not one: another schema, or a non-finite rate. Counted, never
    /// applied (the arm stands still that period) and no answer.
    Refused,
}

/// The answer to [`PlantTask::receive`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Received {
    /// What the command meant.
    pub receipt: Receipt,
    /// The command comes from a daemon run other than the one seen before (not the first).
    pub daemon_restarted: bool,
}

/// How a period ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodEnd {
    /// The daemon answered this period's state in time.
    pub answered: bool,
    /// The command the arm follows for the next period, rad/s (zero while holding).
    pub applied: JointVector,
    /// The plant began holding the arm this period (the daemon fell silent).
    pub hold_started: bool,
    /// The plant stopped holding this period (commands are back).
    pub hold_released: bool,
    /// Periods in a row without an answer.
    pub silent_periods: u32,
    /// A daemon that sent a command then sent none for `hold_after_missed` periods: its
    /// command board is to be released (it may have died, and a dead writer's board blocks
    /// the next daemon), also when the arm was held already. Once per silence.
    pub went_silent: bool,
    /// A command board opened ([`PlantTask::watch_opened_board`]) brought no new command
    /// within [`OPENED_BOARD_ALLOWANCE_S`]: it goes again, quietly, and is looked for anew.
    pub board_unused: bool,
}

/// How long, s, a command board just opened may go without a new command before it is
/// released again (at least `hold_after_missed` periods). A board can be a dead daemon's:
/// its writer died before its first command, or it is the old board of a daemon that died
/// after commanding, opened again before the next daemon started and cleared it (found: a
/// restart that took 200 ms on a loaded host, after the 100 ms look had reopened the dead
/// board; the next daemon waited 10 s for it and gave up, `tests/waits.rs`). A live
/// daemon's first command comes within a few periods of its board; one that is slower only
/// loses its commands until the next look, 100 ms on.
pub const OPENED_BOARD_ALLOWANCE_S: f64 = 1.0;

/// Counters the plant publishes in every state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlantCounters {
    /// Commands that arrived after their period ended.
    pub late: u64,
    /// Periods that ended with no answer (once a daemon had answered at all).
    pub missing: u64,
    /// Times the plant started holding.
    pub hold_events: u64,
    /// Late or missing answers in periods where this process itself woke late.
    pub host_stalls: u64,
    /// Commands refused: another schema, or a non-finite rate (garbage on the board).
    pub refused_commands: u64,
}

/// The simulated robot controller. See the module docs.
#[derive(Debug)]
pub struct PlantTask {
    plant: Engine,
    n: usize,
    period: f64,
    hold_after_missed: u32,
    lockstep: bool,
    /// This run (`CLOCK_MONOTONIC` at start, ns), [`PlantState::epoch`].
    epoch: u64,
    seq: u64,
    sim_time: f64,
    published_ns: u64,
    answered: bool,
    /// Periods up to this seq are the host's fault, not the daemon's.
    stalled_until_seq: u64,
    silent_periods: u32,
    holding: bool,
    daemon_epoch: u64,
    /// The last refused command's (epoch, seq): each is counted once.
    last_refused: (u64, u64),
    /// The next new command is the first of a daemon run: if it is late, that is no miss
    /// of its loop (a daemon that connects late in a period answers that state after the
    /// period ended).
    first_of_run: bool,
    last_command_seq: u64,
    last_command: JointCommand,
    /// A new command (of any kind) arrived this period.
    commanded: bool,
    /// Periods since the last new command, counted once one came after the last silence.
    periods_without_command: Option<u32>,
    /// Periods since a command board was opened, while it has brought no new command.
    periods_on_unused_board: Option<u32>,
    /// [`OPENED_BOARD_ALLOWANCE_S`] in periods, at least `hold_after_missed`.
    opened_board_allowance: u32,
    omega: JointVector,
    rtt: LatencyStats,
    counters: PlantCounters,
}

impl PlantTask {
    /// A plant at `cfg`'s start posture, at rest; `epoch` identifies this run. May allocate;
    /// fails when the engine cannot be built.
    pub fn new(cfg: &SimConfig, lockstep: bool, epoch: u64) -> Result<Self, EngineError> {
        let robot = &cfg.robot;
        Ok(PlantTask {
            plant: Engine::new(robot, cfg.q0, cfg.plant, cfg.period)?,
            n: robot.model.dof(),
            period: cfg.period,
            hold_after_missed: cfg.hold_after_missed,
            lockstep,
            epoch,
            seq: 0,
            sim_time: 0.0,
            published_ns: 0,
            answered: false,
            stalled_until_seq: 0,
            silent_periods: 0,
            holding: false,
            daemon_epoch: 0,
            last_refused: (0, 0),
            first_of_run: true,
            last_command_seq: 0,
            last_command: JointCommand::empty(),
            commanded: false,
            periods_without_command: None,
            periods_on_unused_board: None,
            opened_board_allowance: ((OPENED_BOARD_ALLOWANCE_S / cfg.period).ceil() as u32).max(cfg.hold_after_missed),
            omega: JointVector::zeros(),
            rtt: LatencyStats::new(),
            counters: PlantCounters::default(),
        })
    }

    /// Begins a period: the state to publish now (`now_ns`, `CLOCK_MONOTONIC`).
    pub fn state(&mut self, now_ns: u64) -> PlantState {
        self.seq += 1;
        self.answered = false;
        self.commanded = false;
        self.published_ns = now_ns;
        let mut state = self.plant.sample(self.seq, self.sim_time);
        state.schema = SCHEMA_VERSION;
        if self.holding {
            state.flags |= PLANT_HOLDING;
        }
        if self.lockstep {
            state.flags |= PLANT_LOCKSTEP;
        }
        let r = &self.rtt;
        (state.rtt_last_ns, state.rtt_p50_ns, state.rtt_p99_ns, state.rtt_max_ns) = (r.last, r.p50, r.p99, r.max);
        let c = &self.counters;
        (state.late, state.missing, state.hold_events, state.host_stalls) =
            (c.late, c.missing, c.hold_events, c.host_stalls);
        state.epoch = self.epoch;
        state.stamp_ns = now_ns;
        state
    }

    /// Takes the newest command on the daemon's board, seen at `now_ns`.
    pub fn receive(&mut self, cmd: &JointCommand, now_ns: u64) -> Received {
        let mut out = Received { receipt: Receipt::Nothing, daemon_restarted: false };
        if cmd.seq == 0 {
            return out;
        }
        let n = self.n;
        if cmd.schema != SCHEMA_VERSION || !cmd.omega[..n].iter().all(|x| x.is_finite()) {
            // Not a command of ours: nothing in it (its epoch, its numbers) is trusted.
            if (cmd.epoch, cmd.seq) != self.last_refused {
                self.last_refused = (cmd.epoch, cmd.seq);
                self.counters.refused_commands += 1;
                self.omega = JointVector::zeros();
                out.receipt = Receipt::Refused;
            }
            return out;
        }
        if cmd.epoch != self.daemon_epoch {
            // Another daemon run: its commands count from 1 again.
            out.daemon_restarted = self.daemon_epoch != 0;
            self.daemon_epoch = cmd.epoch;
            self.last_command_seq = 0;
            self.first_of_run = true;
        }
        if cmd.seq == self.last_command_seq {
            return out;
        }
        self.last_command_seq = cmd.seq;
        self.last_command = *cmd;
        self.commanded = true;
        let first_of_run = std::mem::take(&mut self.first_of_run);
        self.omega.as_mut_slice()[..MAX_JOINTS].copy_from_slice(&cmd.omega);
        out.receipt = if cmd.answers_seq == self.seq {
            self.rtt.record(now_ns.saturating_sub(self.published_ns));
            self.answered = true;
            Receipt::Answer
        } else if cmd.answers_seq < self.seq {
            if !first_of_run {
                self.count_miss(|c| &mut c.late);
            }
            Receipt::Late
        } else {
            Receipt::Other
        };
        out
    }

    /// This process woke half a period or more late (the host stalled it), by
    /// `periods_late` whole periods: a miss of this period, of the next, and of every period
    /// the stall lasted into is the host's, not the daemon's (a 2.6 ms freeze of the VM at
    /// 1 kHz once left a late answer two periods on, which a window of two counted as the
    /// daemon's).
    pub fn host_stalled(&mut self, periods_late: u64) {
        self.stalled_until_seq = self.stalled_until_seq.max(self.seq + 1 + periods_late);
    }

    /// In lockstep, a state the daemon did not answer goes out again under the same number.
    pub fn repeat_period(&mut self) {
        self.seq -= 1;
    }

    fn count_miss(&mut self, daemon_counter: fn(&mut PlantCounters) -> &mut u64) {
        if self.seq <= self.stalled_until_seq {
            self.counters.host_stalls += 1;
        } else {
            *daemon_counter(&mut self.counters) += 1;
        }
    }

    /// Ends the period: counts a missing answer (once a daemon has answered at all), holds
    /// the arm after `hold_after_missed` silent periods, releases the hold on an answer.
    pub fn end_period(&mut self) -> PeriodEnd {
        let (mut hold_started, mut hold_released) = (false, false);
        if self.answered {
            self.silent_periods = 0;
            hold_released = std::mem::take(&mut self.holding);
        } else if self.last_command_seq > 0 {
            self.count_miss(|c| &mut c.missing);
            self.silent_periods += 1;
            if self.silent_periods >= self.hold_after_missed && !self.holding {
                self.holding = true;
                self.counters.hold_events += 1;
                hold_started = true;
            }
        }
        // Silence counted from the last command of any kind, not the last answer: a daemon
        // whose only command came late (its first, while the arm was held) and which then
        // died must still have its board released (found: the next daemon waited for it
        // for good, in the 50-kills test).
        let mut went_silent = false;
        self.periods_without_command = match (self.commanded, self.periods_without_command) {
            (true, _) => Some(0),
            (false, Some(k)) if k + 1 >= self.hold_after_missed => {
                went_silent = true;
                None
            }
            (false, Some(k)) => Some(k + 1),
            (false, None) => None,
        };
        let mut board_unused = false;
        self.periods_on_unused_board = match (self.commanded, self.periods_on_unused_board) {
            (true, _) | (false, None) => None,
            (false, Some(k)) if k + 1 >= self.opened_board_allowance => {
                board_unused = true;
                None
            }
            (false, Some(k)) => Some(k + 1),
        };
        let applied = if self.holding { JointVector::zeros() } else { self.omega };
        PeriodEnd {
            answered: self.answered,
            applied,
            hold_started,
            hold_released,
            silent_periods: self.silent_periods,
            went_silent,
            board_unused,
        }
    }

    /// A command board was opened this period: unless a new command comes within
    /// [`OPENED_BOARD_ALLOWANCE_S`], [`PeriodEnd::board_unused`] says to release it.
    pub fn watch_opened_board(&mut self) {
        self.periods_on_unused_board = Some(0);
    }

    /// Moves the arm by one period with `applied` (from [`end_period`](Self::end_period)).
    pub fn step(&mut self, applied: &JointVector) {
        self.plant.step(applied, self.period);
        self.sim_time += self.period;
    }

    /// The plant (true force, pose), for traces.
    pub fn plant(&self) -> &Engine {
        &self.plant
    }

    /// The newest command received.
    pub fn last_command(&self) -> &JointCommand {
        &self.last_command
    }

    /// The current state number.
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// Plant time, s.
    pub fn sim_time(&self) -> f64 {
        self.sim_time
    }

    /// The round-trip statistics.
    pub fn rtt(&self) -> &LatencyStats {
        &self.rtt
    }

    /// The counters.
    pub fn counters(&self) -> &PlantCounters {
        &self.counters
    }

    /// True while the arm is held still.
    pub fn holding(&self) -> bool {
        self.holding
    }
}
