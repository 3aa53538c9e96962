//! The plant task period by period, without processes: answers and the round trip, late
//! and missing commands, host stalls, holding and releasing, daemon restarts, hostile
//! commands, lockstep repeats.

use std::path::PathBuf;
use tactus_core::wire::messages::{JointCommand, PLANT_HOLDING, PLANT_LOCKSTEP, SCHEMA_VERSION};
use tactus_core::JointVector;
use tactus_plant::config::SimConfig;
use tactus_plant::task::{PlantTask, Receipt};

const PERIOD_NS: u64 = 1_000_000;

#[global_allocator]
static ALLOC: tactus_core::alloc_counter::CountingAllocator = tactus_core::alloc_counter::CountingAllocator;

fn task(lockstep: bool) -> PlantTask {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/planar4.toml");
    let cfg = SimConfig::load(&path, None).expect("shipped config");
    assert_eq!(cfg.hold_after_missed, 20, "the tests below count on the shipped value");
    PlantTask::new(&cfg, lockstep, 77).expect("the kinematic engine")
}

/// Daemon run `epoch`'s command number `seq`, answering state `answers`, at 0.1 rad/s.
fn command(epoch: u64, seq: u64, answers: u64) -> JointCommand {
    let mut c = JointCommand::empty();
    (c.epoch, c.seq, c.answers_seq) = (epoch, seq, answers);
    c.omega[..4].copy_from_slice(&[0.1, -0.1, 0.1, -0.1]);
    c
}

/// One period: publish at `t`, receive `cmd` (if any) 50 µs later, end, step.
fn period(task: &mut PlantTask, t: u64, cmd: Option<JointCommand>) -> (Option<Receipt>, tactus_plant::task::PeriodEnd) {
    task.state(t);
    let receipt = cmd.map(|c| task.receive(&c, t + 50_000).receipt);
    let end = task.end_period();
    task.step(&end.applied);
    (receipt, end)
}

#[test]
fn an_answer_in_time_is_applied_and_its_round_trip_recorded() {
    let mut t = task(false);
    let s = t.state(1_000);
    assert_eq!((s.seq, s.epoch, s.stamp_ns, s.dof, s.schema), (1, 77, 1_000, 4, SCHEMA_VERSION));
    let r = t.receive(&command(5, 1, 1), 41_000);
    assert_eq!((r.receipt, r.daemon_restarted), (Receipt::Answer, false));
    assert_eq!(t.rtt().last, 40_000);
    assert_eq!(t.receive(&command(5, 1, 1), 42_000).receipt, Receipt::Nothing, "the same command twice");
    let end = t.end_period();
    assert!(end.answered && !end.hold_started);
    assert_eq!(end.applied.rows(0, 4).as_slice(), &[0.1, -0.1, 0.1, -0.1]);
    let q0 = t.plant().q();
    t.step(&end.applied);
    assert!((t.plant().q()[0] - q0[0] - 0.1e-3).abs() < 1e-12, "moved for one period");
    assert_eq!(t.state(2_000_000).rtt_last_ns, 40_000, "the next state carries the round trip");
}

#[test]
fn nothing_is_missing_before_a_daemon_ever_answered() {
    let mut t = task(false);
    for k in 0..50 {
        let (_, end) = period(&mut t, k * PERIOD_NS, None);
        assert!(!end.hold_started);
    }
    assert_eq!(t.counters().missing, 0);
    assert!(!t.holding());
}

#[test]
fn a_silent_daemon_is_missed_then_held_after_hold_after_missed_periods_and_released_on_an_answer() {
    let mut t = task(false);
    period(&mut t, 0, Some(command(5, 1, 1)));
    for k in 1..=20u64 {
        let (_, end) = period(&mut t, k * PERIOD_NS, None);
        assert_eq!(end.silent_periods, k as u32);
        assert_eq!(end.hold_started, k == 20, "holds after exactly 20 silent periods (k = {k})");
        if k == 20 {
            assert_eq!(end.applied, JointVector::zeros(), "a held arm gets no motion");
        } else {
            assert_ne!(end.applied, JointVector::zeros(), "the last command carries on until the hold");
        }
    }
    assert_eq!((t.counters().missing, t.counters().hold_events), (20, 1));
    assert_ne!(t.state(21 * PERIOD_NS).flags & PLANT_HOLDING, 0, "the state says it holds");
    assert_eq!(t.receive(&command(5, 2, 22), 21 * PERIOD_NS + 10).receipt, Receipt::Answer);
    let end = t.end_period();
    assert!(end.hold_released && !t.holding());
}

#[test]
fn a_late_command_is_counted_late_unless_the_host_stalled_us() {
    let mut t = task(false);
    period(&mut t, 0, Some(command(5, 1, 1)));
    let (r, _) = period(&mut t, PERIOD_NS, Some(command(5, 2, 1)));
    assert_eq!(r, Some(Receipt::Late));
    assert_eq!((t.counters().late, t.counters().missing), (1, 1), "late, and this period unanswered");
    // The host stalled this process: the miss is the host's, not the daemon's.
    t.state(2 * PERIOD_NS);
    t.host_stalled(0);
    assert_eq!(t.receive(&command(5, 3, 1), 2 * PERIOD_NS + 10).receipt, Receipt::Late);
    let end = t.end_period();
    assert!(!end.answered);
    let c = t.counters();
    assert_eq!((c.late, c.missing, c.host_stalls), (1, 1, 2), "this late and missing answer are the host's");
}

#[test]
fn a_stall_of_several_periods_excuses_the_misses_it_lasted_into_and_no_more() {
    let mut t = task(false);
    period(&mut t, 0, Some(command(5, 1, 1)));
    // The host froze this process for three periods (it woke 3.4 periods late): the
    // unanswered periods it lasted into, and the next, are the host's.
    t.state(PERIOD_NS);
    t.host_stalled(3);
    t.end_period();
    for k in 2..=5u64 {
        period(&mut t, k * PERIOD_NS, None);
    }
    assert_eq!((t.counters().missing, t.counters().host_stalls), (0, 5), "{:?}", t.counters());
    // The period after the window is the daemon's again.
    period(&mut t, 6 * PERIOD_NS, None);
    assert_eq!((t.counters().missing, t.counters().host_stalls), (1, 5), "{:?}", t.counters());
}

#[test]
fn the_first_command_of_a_daemon_run_is_no_miss_when_late_and_every_later_one_is() {
    let mut t = task(false);
    period(&mut t, 0, None);
    // It connected late in period 1: its first command answers state 1 after that period
    // ended, no miss of its loop.
    let (r, end) = period(&mut t, PERIOD_NS, Some(command(5, 1, 1)));
    assert_eq!(r, Some(Receipt::Late));
    assert!(!end.answered);
    assert_eq!(t.counters().late, 0);
    // From then on every silent period and every late answer counts (a daemon that is
    // never in time is missed every period).
    period(&mut t, 2 * PERIOD_NS, None);
    let (r, _) = period(&mut t, 3 * PERIOD_NS, Some(command(5, 2, 3)));
    assert_eq!(r, Some(Receipt::Late));
    assert_eq!(t.counters().late, 1);
    assert_eq!(t.counters().missing, 3, "the three periods after it connected, none answered in time");
    // A restarted daemon's first command is excused again.
    let (r, _) = period(&mut t, 4 * PERIOD_NS, Some(command(9, 1, 4)));
    assert_eq!(r, Some(Receipt::Late));
    assert_eq!(t.counters().late, 1);
}

#[test]
fn a_restarted_daemon_counts_from_one_again() {
    let mut t = task(false);
    for k in 1..=5 {
        period(&mut t, k * PERIOD_NS, Some(command(5, k, k)));
    }
    t.state(6 * PERIOD_NS);
    let r = t.receive(&command(9, 1, 6), 6 * PERIOD_NS + 10);
    assert_eq!((r.receipt, r.daemon_restarted), (Receipt::Answer, true));
}

#[test]
fn a_hostile_command_moves_nothing() {
    let mut t = task(false);
    let mut nan = command(5, 1, 1);
    nan.omega[2] = f64::NAN;
    let (r, end) = period(&mut t, 0, Some(nan));
    assert_eq!(r, Some(Receipt::Refused));
    assert!(!end.answered, "a refused command is no answer");
    assert_eq!(end.applied, JointVector::zeros(), "NaN in a command: zero motion");
    let mut foreign = command(5, 2, 2);
    foreign.schema = SCHEMA_VERSION + 1;
    foreign.epoch = 999; // garbage: not taken for a daemon restart either
    let (r, end) = period(&mut t, PERIOD_NS, Some(foreign));
    assert_eq!(r, Some(Receipt::Refused));
    assert_eq!(end.applied, JointVector::zeros(), "another schema: zero motion");
    // Each refused once, however often it is seen; a good command is taken again.
    assert_eq!(t.receive(&foreign, 2 * PERIOD_NS - 10).receipt, Receipt::Nothing);
    assert_eq!(t.counters().refused_commands, 2);
    let (r, end) = period(&mut t, 2 * PERIOD_NS, Some(command(5, 3, 3)));
    assert_eq!(r, Some(Receipt::Answer));
    assert_ne!(end.applied, JointVector::zeros());
}

#[test]
fn in_lockstep_an_unanswered_state_goes_out_again_under_its_number() {
    let mut t = task(true);
    let s = t.state(0);
    assert_ne!(s.flags & PLANT_LOCKSTEP, 0);
    t.repeat_period();
    assert_eq!(t.state(10).seq, s.seq, "the same state number again");
    assert_eq!(t.sim_time(), 0.0, "time does not move without an answer");
}

/// `[sim]` takes the plant keys of a scenario's `[plant]`, with the same rules: a biased,
/// offset plant can run as a process too, and a bad value is named under `sim.`.
#[test]
fn sim_section_shares_the_scenarios_plant_keys_and_rules() {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/planar4.toml");
    let dir = src.parent().expect("dir").to_str().expect("utf-8").to_owned();
    let text = std::fs::read_to_string(&src).expect("shipped").replace("urdf = \"", &format!("urdf = \"{dir}/"));
    let write = |extra: &str, tag: &str| {
        let p = std::env::temp_dir().join(format!("tactus-sim-keys-{tag}-{}.toml", std::process::id()));
        std::fs::write(&p, text.replace("[sim]\n", &format!("[sim]\n{extra}\n"))).expect("write");
        p
    };
    let cfg =
        SimConfig::load(&write("force_bias = [0.0, 0.5, 0.0]\nsurface_offset = 0.002", "ok"), None).expect("valid");
    assert_eq!(cfg.plant.force_bias, nalgebra::Vector3::new(0.0, 0.5, 0.0));
    assert_eq!(cfg.plant.surface_offset, 0.002);
    match SimConfig::load(&write("force_bias = [0.0, nan, 0.0]", "bad"), None) {
        Err(tactus_core::config::ConfigError::Invalid { field, .. }) => assert_eq!(field, "sim.force_bias"),
        other => panic!("{other:?}"),
    }
}

/// "Allocation-free after `new`": 3,000 periods of every kind (answered, late, silent until
/// it holds, released, a restarted daemon, hostile commands) allocate nothing.
#[test]
fn the_plant_task_allocates_nothing_after_new() {
    let mut t = task(false);
    let (_, n) = tactus_core::alloc_counter::count_allocations(|| {
        let mut cmd_seq = 0;
        for k in 0..3000u64 {
            let now = k * PERIOD_NS;
            let s = t.state(now);
            cmd_seq += 1;
            let epoch = if k < 1500 { 5 } else { 9 };
            match k % 100 {
                0..=59 => {
                    t.receive(&command(epoch, cmd_seq, s.seq), now + 40_000);
                }
                60..=64 => {
                    t.receive(&command(epoch, cmd_seq, s.seq - 1), now + 40_000);
                }
                65 => {
                    let mut nan = command(epoch, cmd_seq, s.seq);
                    nan.omega[1] = f64::NAN;
                    t.receive(&nan, now + 40_000);
                }
                _ => {} // silent: the plant holds after 20 periods
            }
            if k % 500 == 7 {
                t.host_stalled(0);
            }
            let end = t.end_period();
            t.step(&end.applied);
        }
    });
    assert_eq!(n, 0, "{n} allocations in 3,000 periods");
    assert!(t.counters().hold_events >= 20 && t.counters().late > 0, "every path ran: {:?}", t.counters());
}

/// A daemon whose only command comes late while the arm is held (its first), and which
/// then dies, still leaves the plant releasing its board once the silence is long enough:
/// the arm was held already, so no new hold starts, yet the next daemon needs the board.
#[test]
fn a_daemon_that_sends_one_late_command_while_held_and_dies_is_released_again() {
    let mut t = task(false);
    period(&mut t, 0, Some(command(5, 1, 1)));
    let silences: Vec<bool> = (1..=20u64).map(|k| period(&mut t, k * PERIOD_NS, None).1.went_silent).collect();
    assert_eq!(silences.iter().filter(|s| **s).count(), 1, "one release for the first silence");
    assert!(silences[19] && t.holding(), "released when the hold began");
    // A new daemon run: its first command answers an old state (late), while held.
    let (receipt, end) = period(&mut t, 30 * PERIOD_NS, Some(command(6, 1, 3)));
    assert_eq!(receipt, Some(Receipt::Late));
    assert!(!end.hold_released && t.holding(), "a late command releases no hold");
    // It dies: after hold_after_missed periods with nothing new, the board goes again.
    let ends: Vec<_> = (31..=50u64).map(|k| period(&mut t, k * PERIOD_NS, None).1).collect();
    assert!(ends.iter().all(|e| !e.hold_started), "the arm was held all along");
    let released: Vec<usize> = ends.iter().enumerate().filter(|(_, e)| e.went_silent).map(|(i, _)| i).collect();
    assert_eq!(released, vec![19], "released once, after 20 periods without a command");
    // Nothing new keeps coming: no more releases.
    assert!((51..=100u64).all(|k| !period(&mut t, k * PERIOD_NS, None).1.went_silent));
}

/// A command board opened again after its daemon fell silent (a dead daemon's board stays
/// in shared memory until the next daemon clears it, and the plant looks every 100 ms):
/// with no new command within the allowance it goes again, once; a board that brings a
/// command stays. Without this the reopened dead board was held for good and the next
/// daemon gave up after waiting 10 s for it (`tests/waits.rs`, 50 kills).
#[test]
fn a_reopened_board_that_brings_no_new_command_goes_again_and_one_that_does_stays() {
    let allowance = (tactus_plant::task::OPENED_BOARD_ALLOWANCE_S * 1e9 / PERIOD_NS as f64).ceil() as u64;
    assert!(allowance > 20, "the allowance is longer than hold_after_missed here");
    let mut t = task(false);
    t.watch_opened_board();
    for k in 1..=5u64 {
        assert!(!period(&mut t, k * PERIOD_NS, Some(command(5, k, k))).1.board_unused, "a board that commands stays");
    }
    let released = (6..=25u64).filter(|&k| period(&mut t, k * PERIOD_NS, None).1.went_silent).count();
    assert_eq!(released, 1, "the silent daemon's board released once");
    // The look opens the dead daemon's board again: its newest command is the old one.
    t.watch_opened_board();
    let old = command(5, 5, 5);
    let ends: Vec<_> = (0..allowance + 200).map(|k| period(&mut t, (100 + k) * PERIOD_NS, Some(old)).1).collect();
    let unused: Vec<usize> = ends.iter().enumerate().filter(|(_, e)| e.board_unused).map(|(i, _)| i).collect();
    assert_eq!(unused, vec![allowance as usize - 1], "dropped once, after the allowance");
    assert!(ends.iter().all(|e| !e.went_silent && !e.hold_released), "no new silence, no release of the hold");
    // A board whose writer died before its first command: its entry is empty.
    t.watch_opened_board();
    let empty = JointCommand::empty();
    let dropped = (0..allowance).filter(|&k| period(&mut t, (2000 + k) * PERIOD_NS, Some(empty)).1.board_unused);
    assert_eq!(dropped.collect::<Vec<_>>(), vec![allowance - 1], "an empty board goes too");
    // A restarted daemon's board, opened: its first command comes late in the allowance.
    t.watch_opened_board();
    let s0 = 4000;
    assert!((0..allowance - 2).all(|k| !period(&mut t, (s0 + k) * PERIOD_NS, None).1.board_unused));
    let seq = t.seq() + 1;
    let (receipt, end) = period(&mut t, (s0 + allowance) * PERIOD_NS, Some(command(6, 1, seq)));
    assert_eq!(receipt, Some(Receipt::Answer));
    assert!(end.hold_released && !end.board_unused, "the new daemon answers and keeps its board");
    assert!((1..=allowance + 10).all(|k| !period(&mut t, (s0 + allowance + k) * PERIOD_NS, None).1.board_unused));
}
