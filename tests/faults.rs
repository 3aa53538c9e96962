//! Faults on purpose: the fault-injection builds of tactusd and tactus-sim (`[faults]`)
//! as real processes over real iceoryx2, a real notify socket, each fault's named outcome
//! asserted; and the shipped builds refusing the section.

use std::time::{Duration, Instant};
use tactus_system_tests::{bin_dir, instance, root, serial, status, tactus, wait_for, Proc, Scratch};

fn u(v: &serde_json::Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

fn f(v: &serde_json::Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

/// configs/iiwa7.toml (100 Hz, `hold_after_missed = 10`) with `daemon`'s settings in its
/// `[daemon]` section, and `[faults]` set to `faults`, in the temp directory.
fn iiwa_with_faults(tag: &str, daemon: &str, faults: &str) -> Scratch {
    let text = std::fs::read_to_string(root().join("configs/iiwa7.toml")).expect("shipped config");
    let urdf = root().join("configs/iiwa7.urdf");
    let body = text.replace("urdf = \"iiwa7.urdf\"", &format!("urdf = {:?}", urdf.to_str().expect("utf-8")));
    // Each `key = value` of `daemon` replaces the shipped line of that key in `[daemon]`, or
    // is added at the section's end (sections follow it: `[fri]`).
    let mut lines: Vec<String> = body.lines().map(str::to_owned).collect();
    for setting in daemon.lines().filter(|l| !l.trim().is_empty()) {
        let key = setting.split('=').next().expect("key").trim();
        let daemon_at = lines.iter().position(|l| l == "[daemon]").expect("[daemon]");
        let end =
            lines[daemon_at + 1..].iter().position(|l| l.starts_with('[')).map_or(lines.len(), |i| daemon_at + 1 + i);
        match lines[daemon_at..end].iter_mut().find(|l| l.split('=').next().is_some_and(|k| k.trim() == key)) {
            Some(line) => *line = setting.to_owned(),
            None => lines.insert(end, setting.to_owned()),
        }
    }
    let path = Scratch::new(&format!("faults-{tag}"), "toml");
    std::fs::write(&path, format!("{}\n\n[faults]\n{faults}\n", lines.join("\n"))).expect("write config");
    path
}

/// The fault-injection plant and daemon on `config`, the plant writing its report to
/// `report` at exit; returns once the daemon answers states.
fn start(inst: &str, config: &Scratch, report: &Scratch, daemon_env: &[(&str, &str)]) -> (Proc, Proc) {
    let c = config.to_str().expect("utf-8");
    let r = report.to_str().expect("utf-8");
    let sim = Proc::start_faulty("tactus-sim", &["--config", c, "--instance", inst, "--latency-report", r], &[]);
    let daemon = Proc::start_faulty("tactusd", &["--config", c, "--instance", inst], daemon_env);
    wait_for(inst, Duration::from_secs(20), |s| u(s, "state_seq") > 0);
    (sim, daemon)
}

/// Presses 5 N where the iiwa tool is, until the mode is `running`.
fn press(inst: &str) -> serde_json::Value {
    let o = tactus(&["--instance", inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    wait_for(inst, Duration::from_secs(5), |s| s["mode"] == "running")
}

/// Waits `seconds` of plant time after `from`.
fn after(inst: &str, from: &serde_json::Value, seconds: f64) -> serde_json::Value {
    let t0 = f(from, "time_s");
    wait_for(inst, Duration::from_secs_f64(seconds * 3.0 + 5.0), |s| f(s, "time_s") > t0 + seconds)
}

fn report(path: &Scratch) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("report JSON")
}

#[test]
fn shipped_builds_refuse_a_fault_plan_and_name_the_reason() {
    let _g = serial();
    let config = iiwa_with_faults("refused", "", "drop_every = 10");
    for bin in ["tactusd", "tactus-sim"] {
        let o = std::process::Command::new(bin_dir().join(bin))
            .args(["--check-config", config.to_str().expect("utf-8")])
            .output()
            .expect("run");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{bin}: {err}");
        assert!(err.contains("[faults]") && err.contains("built without fault injection"), "{bin}: {err}");
    }
    // And a running one: the daemon exits 1 at start, naming it.
    let inst = instance("faults-refused");
    let mut d = Proc::start("tactusd", &["--config", config.to_str().expect("utf-8"), "--instance", &inst]);
    let t = Instant::now();
    while d.running() && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(d.stop(), Some(1), "{}", d.log_text());
    assert!(d.log_text().contains("built without fault injection"), "{}", d.log_text());
    // The fault-injection build reads the same file, and checks the plan's own rules.
    let o = std::process::Command::new(tactus_system_tests::fault_bin_dir().join("tactusd"))
        .args(["--check-config", config.to_str().expect("utf-8")])
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let half = iiwa_with_faults("half", "", "hang_at_tick = 10");
    let o = std::process::Command::new(tactus_system_tests::fault_bin_dir().join("tactus-sim"))
        .args(["--check-config", half.to_str().expect("utf-8")])
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("faults.hang_at_tick") && err.contains("needs `hang_ms`"), "{err}");
}

/// Datagrams from the daemon's notify socket, each with when it arrived, gathered by a
/// thread until `stop`.
fn notify_listener(
    socket: std::os::unix::net::UnixDatagram,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<Vec<(Instant, String)>> {
    std::thread::spawn(move || {
        socket.set_read_timeout(Some(Duration::from_millis(20))).expect("timeout");
        let mut got = vec![];
        let mut buf = [0u8; 4096];
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            if let Ok(n) = socket.recv(&mut buf) {
                got.push((Instant::now(), String::from_utf8_lossy(&buf[..n]).into_owned()));
            }
        }
        got
    })
}

#[test]
fn a_hung_tactus_rt_stops_the_watchdog_the_plant_holds_the_arm_and_tactusd_exits_6() {
    let _g = serial();
    let inst = instance("faults-hang");
    // 100 Hz: tick 400 is about 4 s after the plant is served, time to press first.
    let config = iiwa_with_faults("hang", "rt_hang_exit_ms = 1500", "hang_at_tick = 400\nhang_ms = 8000");
    let report_path = Scratch::new("faults-hang-report", "json");
    let sock = std::env::temp_dir().join(format!("tactus-faults-notify-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&sock);
    let socket = std::os::unix::net::UnixDatagram::bind(&sock).expect("bind the notify socket");
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let listener = notify_listener(socket, stop.clone());
    let env = [("NOTIFY_SOCKET", sock.to_str().expect("utf-8")), ("WATCHDOG_USEC", "400000")];
    let (mut sim, mut daemon) = start(&inst, &config, &report_path, &env);
    let running = press(&inst);
    assert!(u(&running, "state_seq") < 350, "pressed before the hang: {running}");
    // Wait for the daemon to end by itself.
    let t = Instant::now();
    while daemon.running() && t.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(1));
    }
    let ended = Instant::now();
    let code = daemon.stop();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let messages = listener.join().expect("listener");
    let _ = std::fs::remove_file(&sock);
    let log = daemon.log_text();
    assert_eq!(code, Some(6), "exit code 6: tactus-rt hung; log:\n{log}");
    assert!(log.contains("made no progress"), "{log}");
    let hang = messages
        .iter()
        .find(|(_, m)| m.contains("injected hang"))
        .unwrap_or_else(|| panic!("no status line for the hang: {messages:?}"))
        .0;
    let pings: Vec<Instant> = messages.iter().filter(|(_, m)| m == "WATCHDOG=1").map(|(t, _)| *t).collect();
    assert!(pings.iter().filter(|t| **t < hang).count() >= 5, "the watchdog was fed before: {messages:?}");
    let last_ping = *pings.last().expect("pings");
    // One watchdog period (400 ms) at most after the hang; the status line comes from the
    // supervisor's loop, within a few ms of the hang itself.
    assert!(
        last_ping < hang + Duration::from_millis(400),
        "WATCHDOG=1 went on {:?} after the hang",
        last_ping.saturating_duration_since(hang)
    );
    let exit_after = ended.saturating_duration_since(hang);
    assert!(
        exit_after >= Duration::from_millis(1400) && exit_after < Duration::from_millis(2500),
        "tactusd ended {exit_after:?} after the hang (rt_hang_exit_ms = 1500)"
    );
    assert!(messages.iter().any(|(_, m)| m == "STOPPING=1"), "{messages:?}");
    // The plant held the arm after its hold_after_missed = 10 silent periods.
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
    let sim_log = sim.log_text();
    assert!(sim_log.contains("holding the arm still") && sim_log.contains("silent_periods=10"), "{sim_log}");
    assert!(u(&report(&report_path), "hold_events") >= 1);
}

#[test]
fn a_slow_tick_is_counted_as_a_miss_and_never_stops_the_daemon() {
    let _g = serial();
    let inst = instance("faults-slow");
    // Every tick 12 ms slower at 100 Hz: every answer misses its 10 ms period.
    let config = iiwa_with_faults("slow", "", "slow_tick_us = 12000");
    let report_path = Scratch::new("faults-slow-report", "json");
    let (mut sim, mut daemon) = start(&inst, &config, &report_path, &[]);
    let first = status(&inst).expect("status");
    std::thread::sleep(Duration::from_secs(3));
    let later = status(&inst).expect("the daemon still answers");
    assert!(daemon.running(), "{}", daemon.log_text());
    assert_eq!(later["fault_injection"], true, "{later}");
    let states = u(&later, "state_seq") - u(&first, "state_seq");
    let misses = u(&later, "misses") - u(&first, "misses");
    assert!(states >= 200, "the plant kept its clock: {states} states in 3 s");
    assert!(misses as f64 >= 0.9 * states as f64, "{misses} misses for {states} states: {later}");
    assert_eq!(u(&later, "rt_allocations"), 0, "{later}");
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
}

/// A supervisor kept off the CPU for 600 ms (100 Hz: 60 ticks) with a trace ring of 16:
/// `tactus-rt` runs on without a miss or an allocation, the ring drops what it cannot
/// hold and counts it, every record is either published or counted as dropped, and a
/// recorder that was listening misses exactly the dropped ones.
#[test]
fn a_stalled_supervisor_costs_the_trace_records_it_cannot_hold_and_never_a_tick() {
    let _g = serial();
    let inst = instance("faults-stall");
    let config = iiwa_with_faults("stall", "trace_ring = 16", "supervisor_stall_at_s = 4\nsupervisor_stall_ms = 600");
    let report_path = Scratch::new("faults-stall-report", "json");
    let (mut sim, mut daemon) = start(&inst, &config, &report_path, &[]);
    let file = Scratch::new("faults-stall", "mcap");
    let _ = std::fs::remove_file(&file);
    let mut recorder = Proc::start("tactus", &["--instance", &inst, "record", file.to_str().expect("utf-8")]);
    recorder.wait_for_log("recording instance", Duration::from_secs(10));
    let before = status(&inst).expect("status");
    assert_eq!(u(&before, "trace_dropped"), 0, "{before}");
    let stalled = wait_for(&inst, Duration::from_secs(15), |s| u(s, "trace_dropped") > 0);
    std::thread::sleep(Duration::from_secs(1));
    let after_stall = status(&inst).expect("status");
    assert!(daemon.log_text().contains("the supervisor stalls now"), "{}", daemon.log_text());
    // The loop never noticed: no miss, no allocation, the counts of a stall of 60 ticks.
    assert_eq!(u(&after_stall, "misses"), u(&before, "misses"), "{before} → {after_stall}");
    assert_eq!(u(&after_stall, "rt_allocations"), 0);
    let dropped = u(&after_stall, "trace_dropped");
    assert!((30..=60).contains(&dropped), "600 ms at 100 Hz into a ring of 16 dropped {dropped}: {stalled}");
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
    std::thread::sleep(Duration::from_millis(500));
    let end = status(&inst).expect("status");
    assert_eq!(u(&end, "trace_dropped"), dropped, "no drop after the stall: {end}");
    assert_eq!(u(&end, "trace_published") + dropped, u(&end, "seq"), "published + dropped = ticks: {end}");
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(recorder.stop(), Some(0), "{}", recorder.log_text());
    let summary = recorder.stdout_json();
    assert_eq!(summary["recorded"]["gaps"], dropped, "the recording misses exactly the dropped records: {summary}");
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
}

#[test]
fn dropped_and_delayed_commands_are_counted_by_the_plant_and_the_arm_keeps_pressing() {
    let _g = serial();
    for (tag, faults, counter) in
        [("drop", "drop_every = 10", "missing"), ("delay", "delay_every = 10\ndelay_us = 15000", "late")]
    {
        let inst = instance(&format!("faults-{tag}"));
        let config = iiwa_with_faults(tag, "", faults);
        let report_path = Scratch::new(&format!("faults-{tag}-report"), "json");
        let (mut sim, mut daemon) = start(&inst, &config, &report_path, &[]);
        let running = press(&inst);
        let settled = after(&inst, &running, 2.0);
        let end = after(&inst, &settled, 3.0);
        let states = u(&end, "state_seq") - u(&settled, "state_seq");
        let counted = u(&end, counter) - u(&settled, counter);
        // One in ten: about states/10 (a delay also leaves its own period unanswered).
        let expected = states as f64 / 10.0;
        assert!(
            (counted as f64) >= 0.8 * expected && (counted as f64) <= 1.3 * expected + 2.0,
            "{tag}: {counted} {counter} in {states} states: {end}"
        );
        assert_eq!(end["mode"], "running", "{tag}: one lost answer in ten never holds the arm: {end}");
        let true_force = f(&end, "true_force_n");
        assert!((true_force - 5.0).abs() < 1.0, "{tag}: pressing on: {end}");
        assert_eq!(u(&end, "rt_allocations"), 0, "{tag}: {end}");
        assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
        assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
        assert_eq!(u(&report(&report_path), "hold_events"), 0, "{tag}: the plant never held");
    }
}

#[test]
fn nan_from_the_network_faults_the_task_holds_the_arm_and_a_new_set_point_runs_again() {
    let _g = serial();
    let inst = instance("faults-nan");
    // fault_after_bad_ticks is 5: five NaN ticks are the fault, and nothing is left over.
    let config = iiwa_with_faults("nan", "", "nan_at_tick = 200\nnan_ticks = 5");
    let report_path = Scratch::new("faults-nan-report", "json");
    let (mut sim, mut daemon) = start(&inst, &config, &report_path, &[]);
    press(&inst);
    let faulted = wait_for(&inst, Duration::from_secs(10), |s| s["mode"] == "fault");
    assert_eq!(faulted["fault"], "controller-non-finite", "{faulted}");
    assert_eq!(u(&faulted, "non_finite_ticks"), 5, "{faulted}");
    let omega: Vec<f64> = serde_json::from_value(faulted["omega"].clone()).expect("omega");
    assert!(omega.iter().all(|w| *w == 0.0), "a refused result is answered with zero: {omega:?}");
    // Held: the measured angles stay where the fault left them.
    let q = |s: &serde_json::Value| -> Vec<f64> { serde_json::from_value(s["q"].clone()).expect("q") };
    let later = after(&inst, &faulted, 1.0);
    let drift = q(&faulted).iter().zip(q(&later)).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(drift < 1e-3, "the arm moved {drift} rad while faulted: {later}");
    assert!(daemon.running());
    let running = press(&inst);
    let settled = after(&inst, &running, 3.0);
    assert_eq!(settled["mode"], "running", "{settled}");
    assert!((f(&settled, "true_force_n") - 5.0).abs() < 1.0, "{settled}");
    assert_eq!(u(&settled, "rt_allocations"), 0, "{settled}");
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
}

#[test]
fn corrupt_states_and_a_frozen_plant_clock_are_counted_refused_and_never_move_the_arm() {
    let _g = serial();
    let inst = instance("faults-corrupt");
    // Every 50th state corrupt (single ones: the arm presses on), and from state 710 the
    // clock stops for 20 states (a run: the bad-plant-state fault, then idle).
    let config = iiwa_with_faults("corrupt", "", "corrupt_every = 50\nfreeze_at_state = 710\nfreeze_states = 20");
    let report_path = Scratch::new("faults-corrupt-report", "json");
    let (mut sim, mut daemon) = start(&inst, &config, &report_path, &[]);
    // The daemon answers states from its first one on (the plant ran before it came).
    let first_seen = u(&status(&inst).expect("status"), "state_seq");
    let running = press(&inst);
    assert!(u(&running, "state_seq") < 600, "pressed before the freeze: {running}");
    let pressing = wait_for(&inst, Duration::from_secs(10), |s| u(s, "state_seq") > 690);
    assert_eq!(pressing["mode"], "running", "single corrupt states are refused, not a fault: {pressing}");
    assert!(u(&pressing, "refused_states") >= 5, "{pressing}");
    assert!((f(&pressing, "true_force_n") - 5.0).abs() < 1.0, "{pressing}");
    let after_freeze = wait_for(&inst, Duration::from_secs(10), |s| u(s, "state_seq") > 800);
    assert_eq!(after_freeze["mode"], "idle", "the frozen clock faulted the task, which then idles: {after_freeze}");
    assert_eq!(u(&after_freeze, "rt_allocations"), 0, "{after_freeze}");
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
    assert!(daemon.log_text().contains("bad-plant-state"), "{}", daemon.log_text());
    let final_status = after_freeze;
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
    let r = report(&report_path);
    let injected = &r["injected"];
    assert_eq!(u(injected, "frozen"), 20, "{r}");
    let spoilt = u(injected, "corrupted") + u(injected, "frozen");
    let refused = u(&final_status, "refused_states");
    let skipped = u(&final_status, "skipped_states");
    // Spoilt states the daemon saw: every 50th since it came (give or take the one it
    // came on), and the 20 frozen ones.
    let seen_spoilt = u(&final_status, "state_seq") / 50 - first_seen / 50 + u(injected, "frozen");
    assert!(spoilt >= seen_spoilt, "{r}");
    assert!(
        refused <= seen_spoilt + 1 && refused + skipped + 1 >= seen_spoilt,
        "{refused} refused of {seen_spoilt} spoilt states seen: {r}"
    );
    assert_eq!(u(injected, "moved_on_injected"), 0, "an answer to a spoilt state moved the arm: {r}");
}

/// configs/iiwa7.toml with its URDF path made absolute (the shipped settings).
fn iiwa_text() -> String {
    let text = std::fs::read_to_string(root().join("configs/iiwa7.toml")).expect("shipped config");
    let urdf = root().join("configs/iiwa7.urdf");
    text.replace("urdf = \"iiwa7.urdf\"", &format!("urdf = {:?}", urdf.to_str().expect("utf-8")))
}

/// Writes `text` over `path` in place (truncate, then 64-byte pieces 1 ms apart), as an
/// editor that does not write-and-rename does: a reader meanwhile sees a file cut short.
fn write_in_place(path: &std::path::Path, text: &str) {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new().write(true).truncate(true).open(path).expect("open in place");
    for piece in text.as_bytes().chunks(64) {
        f.write_all(piece).expect("write");
        f.flush().expect("flush");
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn reloads_of_a_file_written_in_place_during_a_sighup_storm_apply_whole_or_not_at_all() {
    let _g = serial();
    let inst = instance("reload-fire");
    let a = iiwa_text();
    // Two live-tunable changes, one near the top of the file and one at the end of
    // [controller]: a file cut between them is valid TOML with the second at its default.
    let b = a
        .replace("max_force = 50.0 ", "max_force = 40.0 ")
        .replace("force_integral_gain = 16.0 ", "force_integral_gain = 12.0 ");
    assert_ne!(a, b);
    let cfg = Scratch::new("reload-fire", "toml");
    std::fs::write(&cfg, &a).expect("write config");
    let c = cfg.to_str().expect("utf-8");
    let mut sim = Proc::start("tactus-sim", &["--config", c, "--instance", &inst]);
    let mut daemon = Proc::start("tactusd", &["--config", c, "--instance", &inst]);
    wait_for(&inst, Duration::from_secs(20), |s| u(s, "state_seq") > 0);
    let before = press(&inst);
    let pid = daemon.pid().expect("running") as libc::pid_t;

    // For 3 s: the file rewritten in place, B, A, B, ... while SIGHUP comes every 10 ms.
    let writer = {
        let (path, a, b) = (cfg.to_path_buf(), a.clone(), b.clone());
        std::thread::spawn(move || {
            let start = Instant::now();
            let mut rounds = 0;
            while start.elapsed() < Duration::from_secs(3) {
                write_in_place(&path, if rounds % 2 == 0 { &b } else { &a });
                rounds += 1;
            }
            // End on B, whole.
            write_in_place(&path, &b);
            rounds
        })
    };
    let mut signals = 0;
    while !writer.is_finished() {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(pid, libc::SIGHUP) };
        signals += 1;
        std::thread::sleep(Duration::from_millis(10));
    }
    let rounds = writer.join().expect("writer");
    assert!(signals >= 250 && rounds >= 4, "{signals} SIGHUPs over {rounds} rewrites");
    // The file is whole now: one more reload takes it.
    let generation = u(&status(&inst).expect("status"), "config_generation");
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGHUP) };
    let end = wait_for(&inst, Duration::from_secs(5), |s| u(s, "config_generation") > generation);
    assert!(daemon.running(), "{}", daemon.log_text());
    assert_eq!(end["mode"], "running", "the press carried on through the storm: {end}");
    assert!(u(&end, "misses") - u(&before, "misses") <= 2, "the real-time loop missed: {before} → {end}");
    assert!((f(&end, "true_force_n") - 5.0).abs() < 1.0, "{end}");
    let log = daemon.log_text();
    let applied: Vec<&str> = log.lines().filter(|l| l.contains("config reloaded:")).collect();
    let changing: Vec<&&str> = applied.iter().filter(|l| !l.contains("nothing changed")).collect();
    assert!(!changing.is_empty(), "no reload applied a change: {log}");
    for line in &applied {
        // Whole: both changes or neither, never a key at its default.
        let (first, second) = (line.contains("limits.max_force"), line.contains("controller.force_integral_gain"));
        assert!(first == second && !line.contains("default"), "a mix was applied: {line}");
    }
    // The last one applied is B, whole.
    let last = changing.last().expect("a change");
    assert!(last.contains("max_force: 50.0 → 40.0") && last.contains("force_integral_gain: 16.0 → 12.0"), "{last}");
    let rejected = u(&end, "reloads_rejected");
    assert!(rejected >= 1, "no cut-short read was seen: {end}");
    assert!(log.contains("half-written") || log.contains("kept changing") || log.contains("TOML"), "{log}");
    // SIGTERM right after a SIGHUP, while that reload waits for the file to settle: a
    // clean stop, well within the unit's TimeoutStopSec = 10.
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGHUP) };
    std::thread::sleep(Duration::from_millis(20));
    let (code, took) = daemon.stop_timed();
    assert_eq!(code, Some(0), "{}", daemon.log_text());
    assert!(took < Duration::from_secs(2), "stopping took {took:?}");
    assert_eq!(sim.stop(), Some(0));
}

/// A daemon that hangs after commanding and is then killed leaves its board to the next
/// daemon. The plant releases a silent daemon's board and looks again 100 ms later; the
/// hung daemon's board was still there and came back with its old command, and the plant
/// held it for good: its writer was killed, and the next daemon waited 10 s for the board
/// and gave up (found in CI, where a daemon killed at random before its first command left
/// the same: a board the plant never released). The plant now drops an opened board that
/// brings no new command within a second.
#[test]
fn a_daemon_killed_while_hung_leaves_its_board_to_the_next_daemon() {
    let _g = serial();
    let inst = instance("faults-hung-kill");
    // 100 Hz: the hang comes 1 s after the plant is served, and outlasts the test.
    let config = iiwa_with_faults("hung-kill", "rt_hang_exit_ms = 0", "hang_at_tick = 100\nhang_ms = 60000");
    let report_path = Scratch::new("faults-hung-kill-report", "json");
    let (mut sim, mut hung) = start(&inst, &config, &report_path, &[]);
    let t = Instant::now();
    while !sim.log_text().contains("released the silent daemon's command board") {
        assert!(t.elapsed() < Duration::from_secs(10), "no hold after the hang; {}", sim.diagnosis());
        std::thread::sleep(Duration::from_millis(10));
    }
    // The plant's looks find the hung daemon's board again; then the daemon dies.
    std::thread::sleep(Duration::from_millis(400));
    hung.kill();
    let c = config.to_str().expect("utf-8");
    let mut next = Proc::start_faulty("tactusd", &["--config", c, "--instance", &inst], &[]);
    let started = Instant::now();
    while !sim.log_text().contains("a restarted tactusd answers") {
        assert!(
            started.elapsed() < Duration::from_secs(8) && next.running(),
            "the next daemon never commanded the plant; {}\n{}",
            next.diagnosis(),
            sim.diagnosis()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    eprintln!("the next daemon commanded the plant {:?} after its start", started.elapsed());
    assert_eq!(next.stop(), Some(0), "{}", next.log_text());
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
}
