//! No wait may block past what the code asks: the plant keeps its clock and ends on SIGTERM
//! whatever the daemon does (never started, commanding, killed at any moment).
//!
//! Found as a defect: iceoryx2 0.10's `timed_wait` with under 1 µs left blocks until the next
//! notification, so a `tactus-sim` whose daemon had died could stop publishing and ignore
//! SIGTERM for good. The plant's state is read here straight from its blackboard.

use std::time::{Duration, Instant};
use tactus_bus::{self as bus, ENTRY};
use tactus_core::wire::messages::{PlantState, ServiceNames, PLANT_HOLDING};
use tactus_system_tests::{instance, serial, status, Proc};

/// Reads the plant's state board of one instance, as the daemon does.
struct PlantProbe {
    entry: iceoryx2::port::reader::EntryHandle<bus::Ipc, u64, PlantState>,
    _reader: iceoryx2::port::reader::Reader<bus::Ipc, u64>,
    _board: bus::Board,
    _node: iceoryx2::node::Node<bus::Ipc>,
}

impl PlantProbe {
    fn open(inst: &str) -> PlantProbe {
        let names = ServiceNames::for_instance(inst).expect("names");
        let node = bus::node(&format!("probe-{inst}")).expect("node");
        let board = bus::open_board_retrying(&node, &names.state_board, Duration::from_secs(15), &|| false)
            .expect("the plant's board appears");
        let reader = board.reader_builder().create().expect("reader");
        let entry = reader.entry::<PlantState>(&ENTRY).expect("PlantState entry");
        PlantProbe { entry, _reader: reader, _board: board, _node: node }
    }

    fn state(&self) -> PlantState {
        *self.entry.get()
    }

    /// Waits up to `timeout` for a state that satisfies `pred`; a failure shows the plant's
    /// processes' logs and threads.
    fn wait_for(
        &self,
        procs: &[&Proc],
        timeout: Duration,
        what: &str,
        pred: impl Fn(&PlantState) -> bool,
    ) -> PlantState {
        let start = Instant::now();
        loop {
            let s = self.state();
            if pred(&s) {
                return s;
            }
            assert!(
                start.elapsed() < timeout,
                "{what}: not within {timeout:?}; last state seq {} flags {}; {}",
                s.seq,
                s.flags,
                procs.iter().map(|p| p.diagnosis()).collect::<Vec<_>>().join("\n")
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// The plant publishes: its state number advances by at least 5 within a second.
    fn assert_publishing(&self, plant: &Proc, context: &str) {
        let seq = self.state().seq;
        self.wait_for(&[plant], Duration::from_secs(1), &format!("{context}: the plant publishes"), |s| {
            s.seq >= seq + 5
        });
    }
}

/// A plant run of `config` at its own rate (period `period`).
fn sim(config: &str, inst: &str) -> Proc {
    Proc::start("tactus-sim", &["--config", config, "--instance", inst])
}

fn daemon(config: &str, inst: &str) -> Proc {
    Proc::start("tactusd", &["--config", config, "--instance", inst])
}

/// SIGTERM ends the plant cleanly within one period plus 100 ms.
fn assert_prompt_exit(sim: &mut Proc, period: Duration, state: &str) {
    let log = sim.log_text();
    let (code, took) = sim.stop_timed();
    assert_eq!(code, Some(0), "exit code after SIGTERM while {state}; log:\n{log}");
    assert!(took <= period + Duration::from_millis(100), "SIGTERM while {state} took {took:?} to end tactus-sim");
    eprintln!("SIGTERM while {state}: tactus-sim ended after {took:?}");
}

fn sigterm_ends_the_plant_within_a_period_in_every_state(config: &str, period: Duration, tag: &str) {
    let _g = serial();
    // No daemon ever seen.
    let inst = instance(&format!("{tag}-alone"));
    let mut plant = sim(config, &inst);
    let probe = PlantProbe::open(&inst);
    probe.assert_publishing(&plant, "no daemon ever");
    assert_prompt_exit(&mut plant, period, "no daemon was ever seen");
    drop(probe);

    // Commanded by a daemon.
    let inst = instance(&format!("{tag}-running"));
    let mut plant = sim(config, &inst);
    let mut d = daemon(config, &inst);
    let probe = PlantProbe::open(&inst);
    // The plant looks for the daemon's command board every 100 ms; then it is answered.
    probe.wait_for(&[&plant], Duration::from_secs(20), "the daemon answers", |s| {
        s.rtt_last_ns > 0 && s.flags & PLANT_HOLDING == 0
    });
    assert_prompt_exit(&mut plant, period, "commanded");
    assert_eq!(d.stop(), Some(0), "{}", d.log_text());
    drop(probe);

    // Holding after its daemon was killed.
    let inst = instance(&format!("{tag}-holding"));
    let mut plant = sim(config, &inst);
    let mut d = daemon(config, &inst);
    let probe = PlantProbe::open(&inst);
    probe.wait_for(&[&plant], Duration::from_secs(20), "the daemon answers", |s| s.rtt_last_ns > 0);
    d.kill();
    probe
        .wait_for(&[&plant], Duration::from_secs(5), "holding after the daemon died", |s| s.flags & PLANT_HOLDING != 0);
    probe.assert_publishing(&plant, "holding");
    assert_prompt_exit(&mut plant, period, "holding");
}

#[test]
fn sigterm_ends_the_plant_within_a_period_in_every_state_at_1_khz() {
    sigterm_ends_the_plant_within_a_period_in_every_state("configs/planar4.toml", Duration::from_millis(1), "term-1k");
}

#[test]
fn sigterm_ends_the_plant_within_a_period_in_every_state_at_100_hz() {
    sigterm_ends_the_plant_within_a_period_in_every_state("configs/iiwa7.toml", Duration::from_millis(10), "term-100");
}

/// xorshift64*: reproducible delays from a printed seed.
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) % n
    }
}

/// 50 daemons, each stopped (SIGTERM) or killed (SIGKILL) at a random moment of its life
/// (during set-up, taking the board over, commanding; every other pair once it commands,
/// so a slow host still has the commanding phase hit): after each, the plant goes on
/// publishing and holds the arm still; at the end it still ends promptly on SIGTERM.
fn the_plant_publishes_and_holds_through_50_daemon_kills(config: &str, period: Duration, tag: &str, max_ms: u64) {
    let _g = serial();
    let inst = instance(tag);
    let mut plant = sim(config, &inst);
    let probe = PlantProbe::open(&inst);
    let seed = std::process::id() as u64 ^ bus::monotonic_ns();
    eprintln!("kill delays from seed {seed}");
    let mut rng = Rng(seed | 1);
    let mut commanded_at_kill = 0;
    for i in 0..50 {
        let mut d = daemon(config, &inst);
        // Half of them at any moment of their life (set-up, taking the board over, or
        // commanding, as the host's speed has it); the other half once they command, so
        // the commanding phase is hit however slowly a daemon comes up on this host.
        let delay = if i % 4 < 2 {
            Duration::from_millis(rng.below(max_ms))
        } else {
            probe.wait_for(&[&plant, &d], Duration::from_secs(20), &format!("daemon {i} commands"), |s| {
                s.flags & PLANT_HOLDING == 0 && s.rtt_last_ns > 0
            });
            Duration::from_millis(rng.below(max_ms / 4))
        };
        std::thread::sleep(delay);
        let before = probe.state();
        let commanded = before.flags & PLANT_HOLDING == 0 && before.rtt_last_ns > 0;
        if i % 2 == 0 {
            d.kill();
        } else {
            // 0, or ended by the signal itself when it came before the handlers existed.
            let code = d.stop();
            assert!(
                matches!(code, Some(0) | None),
                "daemon {i} on SIGTERM after {delay:?}: {code:?}; log:\n{}",
                d.log_text()
            );
        }
        let context = format!("daemon {i} ended after {delay:?} ({})", if i % 2 == 0 { "SIGKILL" } else { "SIGTERM" });
        probe.assert_publishing(&plant, &context);
        // A plant that was ever answered holds once it misses `hold_after_missed` commands.
        let held = probe.wait_for(&[&plant], Duration::from_secs(2), &format!("{context}: holds"), |s| {
            s.flags & PLANT_HOLDING != 0 || s.rtt_last_ns == 0
        });
        if commanded {
            commanded_at_kill += 1;
            assert!(held.flags & PLANT_HOLDING != 0, "{context}: commanded before, so it holds");
        }
    }
    probe.assert_publishing(&plant, "after 50 daemons");
    // The kills hit daemons in every phase, commanding ones included.
    assert!(commanded_at_kill >= 10, "only {commanded_at_kill} of 50 daemons were commanding when they ended");
    eprintln!("{commanded_at_kill} of 50 daemons were commanding the plant when they ended");
    assert_prompt_exit(&mut plant, period, "holding after 50 daemon kills");
    assert!(status(&inst).is_none(), "no daemon left answering");
}

#[test]
fn the_plant_publishes_and_holds_through_50_daemon_kills_at_1_khz() {
    the_plant_publishes_and_holds_through_50_daemon_kills(
        "configs/planar4.toml",
        Duration::from_millis(1),
        "kills-1k",
        600,
    );
}

#[test]
fn the_plant_publishes_and_holds_through_50_daemon_kills_at_100_hz() {
    the_plant_publishes_and_holds_through_50_daemon_kills(
        "configs/iiwa7.toml",
        Duration::from_millis(10),
        "kills-100",
        800,
    );
}

/// A daemon whose supervisor cannot set up its services (here: another process already
/// serves the instance's requests) exits with code 3 and the reason. It used to log nothing
/// and wait for ever on its real-time thread, which nobody told to stop.
#[test]
fn a_daemon_whose_supervisor_cannot_serve_exits_with_the_reason_instead_of_hanging() {
    let _g = serial();
    let inst = instance("no-serve");
    let names = ServiceNames::for_instance(&inst).expect("names");
    let node = bus::node(&format!("squatter-{inst}")).expect("node");
    let control = bus::control(&node, &names).expect("request service");
    let _server = control.server_builder().create().expect("the one server");
    let mut plant = sim("configs/iiwa7.toml", &inst);
    let mut d = daemon("configs/iiwa7.toml", &inst);
    let start = Instant::now();
    while d.running() && start.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!d.running(), "tactusd hung after its supervisor failed; log:\n{}", d.log_text());
    assert_eq!(d.stop(), Some(3), "{}", d.log_text());
    assert!(d.log_text().contains("request server"), "the reason is logged: {}", d.log_text());
    assert_eq!(plant.stop(), Some(0));
}
