//! The product as a user runs it: tactus-sim, tactusd and tactus as real processes over
//! real iceoryx2 shared memory, each test on its own instance.

use std::time::Duration;
use tactus_core::control::controller::Variant;
use tactus_system_tests::{bin_dir, instance, root, serial, status, tactus, wait_for, Csv, Proc, Scratch};

fn trace_path(tag: &str) -> Scratch {
    Scratch::new(&format!("trace-{tag}"), "csv")
}

fn u(v: &serde_json::Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

fn start_stack(inst: &str, trace: &std::path::Path, lockstep: bool) -> (Proc, Proc) {
    let t = trace.to_str().expect("utf-8 path");
    let mut sim_args = vec!["--config", "configs/iiwa7.toml", "--instance", inst, "--trace", t];
    if lockstep {
        sim_args.push("--lockstep");
    }
    let sim = Proc::start("tactus-sim", &sim_args);
    let daemon = Proc::start("tactusd", &["--config", "configs/iiwa7.toml", "--instance", inst]);
    wait_for(inst, Duration::from_secs(20), |s| u(s, "state_seq") > 0);
    (sim, daemon)
}

#[test]
fn lockstep_circle_through_ipc_matches_the_in_process_reproduction_and_allocates_nothing() {
    let _g = serial();
    let inst = instance("lockstep");
    let trace = trace_path("lockstep");
    let (mut sim, mut daemon) = start_stack(&inst, &trace, true);

    let taken_at = u(&status(&inst).expect("status"), "seq");
    let out = tactus(&["--instance", &inst, "scenario", "run", "configs/scenarios/iiwa-circle.toml", "--json"]);
    assert!(out.status.success(), "scenario run: {}", String::from_utf8_lossy(&out.stderr));
    // Nothing else reaches the daemon in the 1,500 ticks compared below (in lockstep they
    // pass in tens of ms, about as long as starting the next client takes).
    wait_for(&inst, Duration::from_secs(30), |s| u(s, "seq") >= taken_at + 1_700);
    // Set-point changes spread over the run (one every 1,500 ticks or more), to at least
    // 10,000 ticks: the counting allocator sees every kind of order taken mid-run.
    for args in [
        vec!["force", "set", "6", "--ramp", "0.5"],
        vec!["move", "line", "0.6,-0.1,0.0458", "--duration", "2"],
        vec!["hold"],
        vec!["force", "set", "4"],
        vec!["move", "circle", "--center", "0.56,-0.168,0.0458", "--radius", "0.08", "--omega", "0.4"],
    ] {
        let mut full = vec!["--instance", inst.as_str()];
        full.extend(args.iter().copied());
        let before = u(&status(&inst).expect("status"), "seq");
        let o = tactus(&full);
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        wait_for(&inst, Duration::from_secs(30), |s| u(s, "seq") >= before + 1_500);
    }
    let st = wait_for(&inst, Duration::from_secs(60), |s| u(s, "seq") >= 10_000);
    assert!(u(&st, "generation") >= 6, "every order reached the real-time thread: {st}");
    assert_eq!(u(&st, "rt_allocations"), 0, "the real-time thread allocated: {st}");
    // It blocked only in its wait: each wait gives up the CPU at most once (in lockstep the
    // next state is often there already), anything else that blocked would add switches.
    assert!(u(&st, "rt_waits") >= 10_000, "{st}");
    assert_eq!(u(&st, "guard_interventions"), 0, "the network kept its box; the guard had nothing to do: {st}");
    assert!(u(&st, "rt_voluntary_switches") <= u(&st, "rt_waits"), "tactus-rt blocked outside its wait: {st}");
    assert_eq!(st["mode"], "running");
    assert_eq!(st["fault"], serde_json::Value::Null);
    assert_eq!(sim.stop(), Some(0), "simulator exit code; log:\n{}", sim.log_text());
    assert_eq!(daemon.stop(), Some(0), "daemon exit code; log:\n{}", daemon.log_text());

    // The first 15 s after the daemon took the scenario, against the in-process run.
    let csv = Csv::read(&trace);
    let (t, mode, tau, fz, x, y) = (
        csv.col("sim_time_s"),
        csv.col("mode"),
        csv.col("tau_norm_nm"),
        csv.col("fz_n"),
        csv.col("tcp_x_m"),
        csv.col("tcp_y_m"),
    );
    let i0 = csv.rows.iter().position(|r| r[mode] == 1.0).expect("a running tick");
    let t0 = csv.rows[i0][t];
    let window: Vec<&Vec<f64>> = csv.rows[i0..].iter().take_while(|r| r[t] - t0 < 15.0 - 1e-9).collect();
    assert_eq!(window.len(), 1500);
    let j_tau: f64 = window.iter().map(|r| r[tau] * 0.01).sum();
    let tau_final = window.last().map(|r| r[tau]).unwrap_or(0.0);
    // The in-process run with the daemon's own controller settings (its config's
    // [controller], which guards the touch-down and learns the stiffness) over the scenario's.
    let daemon_config: toml::Table =
        toml::from_str(&std::fs::read_to_string(root().join("configs/iiwa7.toml")).expect("config")).expect("toml");
    let controller = daemon_config["controller"].as_table().expect("[controller]").clone();
    let scenario = tactus_plant::scenario::Scenario::load_overridden(
        &root().join("configs/scenarios/iiwa-circle.toml"),
        &controller,
        &toml::Table::new(),
    )
    .expect("scenario");
    // Started at the tick the daemon took the scenario on, so the clocks agree to the bit.
    let first_seq = csv.rows[i0][csv.col("seq")] as u64;
    let mut runner = tactus_plant::scenario::Runner::new(&scenario, Variant::Rnn)
        .expect("in-process run")
        .starting_at_tick(first_seq - 1);
    let reference_trace: Vec<_> = (0..1500).map(|_| runner.tick().expect("in-process tick")).collect();
    assert_eq!(reference_trace[0].t, t0, "the in-process clock starts where the daemon's did");
    let reference_run = tactus_plant::scenario::run(&scenario, Variant::Rnn).expect("in-process run");
    // The same task ran in both: the daemon's commands are the in-process run's, tick by
    // tick (the trace's decimal digits are all that may differ).
    let omega: Vec<usize> = (0..7).map(|i| csv.col(&format!("omega{i}_rad_s"))).collect();
    let mut worst = 0.0f64;
    for (k, (row, sample)) in window.iter().zip(&reference_trace).enumerate() {
        for (i, &c) in omega.iter().enumerate() {
            let d = (row[c] - sample.omega[i]).abs();
            assert!(d <= 1e-9, "tick {k} joint {i}: daemon {} vs in-process {} rad/s", row[c], sample.omega[i]);
            worst = worst.max(d);
        }
    }
    eprintln!("lockstep vs in-process: largest command difference {worst:e} rad/s over 1500 ticks");
    let reference = reference_run.metrics;
    assert!((j_tau - reference.j_tau).abs() <= 0.01 * reference.j_tau, "Jτ {j_tau} vs in-process {}", reference.j_tau);
    assert!(
        (tau_final - reference.tau_final).abs() <= 0.01 * reference.tau_final,
        "τ_final {tau_final} vs {}",
        reference.tau_final
    );
    for r in window.iter().filter(|r| r[t] - t0 >= scenario.settle) {
        let press = -r[fz];
        assert!((press - 5.0).abs() <= 1.0, "force {press} N at t = {}", r[t] - t0);
        let radius = ((r[x] - 0.56).powi(2) + (r[y] + 0.168).powi(2)).sqrt();
        assert!((radius - 0.1).abs() <= 1e-3, "off the circle by {} m at t = {}", radius - 0.1, r[t] - t0);
    }
}

#[test]
fn real_time_at_100_hz_misses_nothing_holds_the_force_and_takes_a_new_target_smoothly() {
    let _g = serial();
    let inst = instance("rt");
    let trace = trace_path("rt");
    let (mut sim, mut daemon) = start_stack(&inst, &trace, false);
    let o = tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Start-up (page faults, first connections) is over after a second; the 10 s
    // window that must miss nothing starts here.
    std::thread::sleep(Duration::from_secs(1));
    let window_start = status(&inst).expect("status");
    std::thread::sleep(Duration::from_secs(5));
    let before = status(&inst).expect("status");
    let t_change = before["time_s"].as_f64().expect("time");
    let o = tactus(&["--instance", &inst, "move", "line", "0.6,-0.05,0.0458", "--duration", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::thread::sleep(Duration::from_secs(5));

    // What status reports is what the plant published.
    let st = status(&inst).expect("status");
    let state_seq = u(&st, "state_seq") as f64;
    // This machine's host (a VM) stalls processes for tens of milliseconds now and then
    // (plain 10 ms sleeps: p99 lateness ≈ 40 ms). A miss the stack could have avoided is
    // one that neither process explains by a measured stall of its own.
    let d = |k: &str| u(&st, k) - u(&window_start, k);
    let (misses, rt_stalls, plant_stalls) = (d("misses"), d("rt_wake_stalls"), d("host_stalls"));
    eprintln!(
        "10 s at 100 Hz: {} ticks, {misses} misses, {rt_stalls} daemon wake stalls, {plant_stalls} plant stalls",
        d("seq")
    );
    assert!(misses <= rt_stalls, "{misses} missed or late commands, only {rt_stalls} explained by host stalls: {st}");
    // Every state the plant published was answered, or skipped because a newer one was
    // already there when the daemon woke: none lost silently. The plant publishes about
    // 1,000 in 10 s; when the host stops it, it skips periods rather than burst.
    assert_eq!(d("seq") + d("skipped_states"), d("state_seq"), "answered + skipped = published: {st}");
    assert!(d("state_seq") >= 500, "states published in 10 s: {st}");
    // At 100 Hz every wait really sleeps, and nothing else does: the loop's totals (since
    // it began) have no switch more than waits. Not the window's differences: the daemon
    // reads the switches before the waits, so a snapshot may count a wait begun and not
    // yet slept in, and a window starting there reads one switch over (CI, 2026-12-22:
    // 2218 of each at the end, the window one switch over).
    for snapshot in [&window_start, &st] {
        let (switches, waits) = (u(snapshot, "rt_voluntary_switches"), u(snapshot, "rt_waits"));
        assert!(switches <= waits, "tactus-rt blocked outside its wait: {snapshot}");
    }
    assert!(d("rt_voluntary_switches") >= d("seq") / 2, "the loop sleeps in its wait between ticks: {st}");
    // The shipped config rehearses each tick 1 ms before its state is due (a twin of the
    // task, `[daemon] rehearse_us`): that many rehearsals, inside the same count of waits
    // and allocations, and the pressing above is the real task's alone.
    assert!(d("rt_rehearsals") >= d("seq") / 2, "a rehearsal before most ticks: {st}");
    assert!(d("rt_rehearsals") <= d("state_seq") + 1, "at most one rehearsal a period: {st}");
    assert_eq!(u(&st, "rt_allocations"), 0, "tactus-rt allocated: {st}");
    assert_eq!(st["mode"], "running");
    assert!((st["force_n"].as_f64().unwrap_or(0.0) - 5.0).abs() < 1.0, "{st}");
    let q_status: Vec<f64> = serde_json::from_value(st["q"].clone()).expect("q");
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());

    let csv = Csv::read(&trace);
    let (t, seq, mode, fz) = (csv.col("sim_time_s"), csv.col("seq"), csv.col("mode"), csv.col("fz_n"));
    let row = csv.rows.iter().find(|r| r[seq] == state_seq).expect("the state status reported");
    for (i, q) in q_status.iter().enumerate() {
        let traced = row[csv.col(&format!("q{i}_rad"))];
        assert!((q - traced).abs() <= 1e-12, "joint {i}: status {q} vs plant {traced} at state {state_seq}");
    }
    let i0 = csv.rows.iter().position(|r| r[mode] == 1.0).expect("running");
    let t0 = csv.rows[i0][t];
    let omega: Vec<usize> = (0..7).map(|i| csv.col(&format!("omega{i}_rad_s"))).collect();
    let mut jump_before = 0.0f64;
    let mut jump_after = 0.0f64;
    for w in csv.rows[i0..].windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if b[t] - t0 >= 2.0 {
            assert!((-b[fz] - 5.0).abs() <= 1.0, "force {} N at {}", -b[fz], b[t]);
        }
        let dw = omega.iter().map(|&c| (b[c] - a[c]).abs()).fold(0.0, f64::max);
        if b[t] > t_change - 1.0 && b[t] <= t_change {
            jump_before = jump_before.max(dw);
        }
        if b[t] > t_change && b[t] <= t_change + 1.0 {
            jump_after = jump_after.max(dw);
        }
    }
    // A new target that jumped (a hold 5 cm away) would step ω by about 1 rad/s.
    assert!(jump_after < 0.05, "command stepped by {jump_after} rad/s after the change (before: {jump_before})");
}

#[test]
fn rejected_requests_name_the_reason_and_an_absent_daemon_is_reported() {
    let _g = serial();
    let inst = instance("reject");
    let trace = trace_path("reject");
    let (mut sim, mut daemon) = start_stack(&inst, &trace, true);
    let fast = tactus(&[
        "--instance",
        &inst,
        "move",
        "line",
        "0.5,0.3,0.0458",
        "--duration",
        "0.1",
        "--force",
        "5",
        "--normal",
        "0,0,1",
    ]);
    assert_eq!(fast.status.code(), Some(4));
    assert!(String::from_utf8_lossy(&fast.stderr).contains("peak speed"), "{}", String::from_utf8_lossy(&fast.stderr));
    let nan = tactus(&["--instance", &inst, "move", "point", "0.5,nan,0.0", "--force", "5", "--normal", "0,0,1"]);
    assert_eq!(nan.status.code(), Some(3));
    // A force change reaches the daemon (a negative number is a value, not a flag) and is
    // refused there with the reason: first for want of a set-point, then for pulling.
    let stderr = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).into_owned();
    let early = tactus(&["--instance", &inst, "force", "set", "3"]);
    assert_eq!(early.status.code(), Some(4), "{}", stderr(&early));
    assert!(stderr(&early).contains("send a move first"), "{}", stderr(&early));
    let st = status(&inst).expect("status");
    assert_eq!(u(&st, "rejected"), 2, "the fast line and the early force change: {st}");
    assert_eq!(st["mode"], "idle", "nothing was accepted: {st}");
    let o = tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let pull = tactus(&["--instance", &inst, "force", "set", "-3"]);
    assert_eq!(pull.status.code(), Some(4), "rejected by the daemon: {}", stderr(&pull));
    assert!(stderr(&pull).contains("must not pull"), "{}", stderr(&pull));
    assert_eq!(u(&status(&inst).expect("status"), "rejected"), 3);
    assert_eq!(sim.stop(), Some(0));
    assert_eq!(daemon.stop(), Some(0));
    let gone = tactus(&["--instance", &instance("nobody"), "status"]);
    assert_eq!(gone.status.code(), Some(5));
    let why = String::from_utf8_lossy(&gone.stderr);
    assert!(why.contains("no tactusd serves instance"), "{why}");
}

#[test]
fn planar_arm_at_1_khz_presses_its_force_through_the_stack() {
    let _g = serial();
    let inst = instance("planar");
    let mut sim = Proc::start("tactus-sim", &["--config", "configs/planar4.toml", "--instance", &inst, "--lockstep"]);
    let mut daemon = Proc::start("tactusd", &["--config", "configs/planar4.toml", "--instance", &inst]);
    wait_for(&inst, Duration::from_secs(20), |s| u(s, "state_seq") > 0);
    // The surface is known to within 1 cm: fast down to that margin, then slowly.
    let o = tactus(&[
        "--instance",
        &inst,
        "move",
        "point",
        "0.3,0",
        "--force",
        "8",
        "--normal",
        "0,1",
        "--surface-margin",
        "0.01",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A force change on the planar arm keeps the arm's own normal (the client sends only
    // the force profile).
    let o = tactus(&["--instance", &inst, "force", "set", "10"]);
    assert!(o.status.success(), "force set on a planar arm: {}", String::from_utf8_lossy(&o.stderr));
    // Plant time runs as fast as the loop in lockstep: measure 35 s from when the move runs
    // (the last centimetre at the guarded contact speed, 0.4 mm/s, takes 25 s).
    let started = wait_for(&inst, Duration::from_secs(10), |s| s["mode"] == "running");
    let t0 = started["time_s"].as_f64().expect("time");
    let st = wait_for(&inst, Duration::from_secs(120), |s| s["time_s"].as_f64().unwrap_or(0.0) > t0 + 35.0);
    assert_eq!(st["phase"], "contact", "{st}");
    assert!((st["force_n"].as_f64().unwrap_or(0.0) - 10.0).abs() < 0.01, "{st}");
    assert_eq!(st["target"]["force_n"].as_f64(), Some(10.0), "{st}");
    assert!(st["tau_norm"].as_f64().unwrap_or(9.0) <= 3.85, "optimised posture: {st}");
    assert_eq!(u(&st, "rt_allocations"), 0);
    assert_eq!(sim.stop(), Some(0));
    assert_eq!(daemon.stop(), Some(0));
}

#[test]
fn plant_holds_the_arm_when_the_daemon_dies_and_says_so() {
    let _g = serial();
    let inst = instance("hold");
    let trace = trace_path("hold");
    let (mut sim, mut daemon) = start_stack(&inst, &trace, false);
    let o = tactus(&[
        "--instance",
        &inst,
        "move",
        "circle",
        "--centre",
        "0.56,-0.168,0.0458",
        "--radius",
        "0.1",
        "--omega",
        "0.5",
        "--force",
        "5",
        "--normal",
        "0,0,1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::thread::sleep(Duration::from_secs(2));
    daemon.kill();
    std::thread::sleep(Duration::from_millis(800));
    assert!(sim.running(), "the simulator keeps its clock without a daemon");
    assert_eq!(sim.stop(), Some(0));
    assert!(sim.log_text().contains("holding the arm still"), "{}", sim.log_text());
    let csv = Csv::read(&trace);
    let answered = csv.col("answered");
    let last_answer = csv.rows.iter().rposition(|r| r[answered] == 1.0).expect("answers before the kill");
    // hold_after_missed = 10 periods; from then on the arm does not move.
    let held: Vec<&Vec<f64>> = csv.rows[last_answer + 11..].iter().collect();
    assert!(held.len() >= 20, "{} rows after the hold began", held.len());
    let q0 = csv.col("q0_rad");
    for r in &held {
        for i in 0..7 {
            assert_eq!(r[q0 + i], held[0][q0 + i], "joint {i} moved while holding");
        }
    }
}

#[test]
fn record_writes_a_csv_row_per_telemetry_sample_with_units() {
    let _g = serial();
    let inst = instance("record");
    let trace = trace_path("record");
    let (mut sim, mut daemon) = start_stack(&inst, &trace, false);
    let file = Scratch::new("record", "csv");
    let o = tactus(&["--instance", &inst, "record", file.to_str().expect("utf-8"), "--duration", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = Csv::read(&file);
    for col in ["time_s", "pos_err_m", "force_n", "tau_norm_nm", "rtt_p99_us"] {
        csv.col(col);
    }
    // 50 Hz telemetry for 1 s.
    assert!((35..=60).contains(&csv.rows.len()), "{} rows", csv.rows.len());
    let t = csv.col("time_s");
    assert!(csv.rows.windows(2).all(|w| w[1][t] >= w[0][t]), "time runs forward");
    assert_eq!(sim.stop(), Some(0));
    assert_eq!(daemon.stop(), Some(0));
}

#[test]
fn watch_shows_the_live_line_stop_idles_and_a_silent_plant_is_a_fault() {
    let _g = serial();
    let inst = instance("watch");
    let trace = trace_path("watch");
    let (mut sim, mut daemon) = start_stack(&inst, &trace, false);
    let o = tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let w = tactus(&["--instance", &inst, "watch", "--duration", "1"]);
    let line = String::from_utf8_lossy(&w.stdout);
    assert!(w.status.success() && line.contains("running") && line.contains("rtt"), "{line}");

    let o = tactus(&["--instance", &inst, "stop"]);
    assert!(o.status.success());
    let st = wait_for(&inst, Duration::from_secs(5), |s| s["mode"] == "idle");
    let omega: Vec<f64> = serde_json::from_value(st["omega"].clone()).expect("omega");
    assert_eq!(omega, vec![0.0; 7], "stopped: the command is zero");

    // Running again, then the plant dies: the daemon reports a fault and commands nothing.
    let o = tactus(&["--instance", &inst, "hold"]);
    assert!(o.status.success());
    wait_for(&inst, Duration::from_secs(5), |s| s["mode"] == "holding");
    sim.kill();
    let st = wait_for(&inst, Duration::from_secs(5), |s| s["mode"] == "fault");
    assert_eq!(st["fault"], "plant-silent", "{st}");
    assert!(daemon.running(), "the daemon keeps running through a fault");
    assert_eq!(daemon.stop(), Some(0));
    assert!(daemon.log_text().contains("plant-silent"), "{}", daemon.log_text());
}

/// Processes whose command line names `instance` (the demo's children).
fn processes_on(instance: &str) -> Vec<String> {
    let mut found = vec![];
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        if let Ok(cmd) = std::fs::read(entry.path().join("cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(instance) && (cmd.contains("tactusd") || cmd.contains("tactus-sim")) {
                found.push(cmd);
            }
        }
    }
    found
}

#[test]
fn demo_runs_the_circle_through_the_stack_and_reports_its_summary() {
    let _g = serial();
    let out = tactus(&["demo", "--json"]);
    assert_eq!(out.status.code(), Some(0), "demo: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let summary: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"));
    let f = |k: &str| summary[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {summary}"));
    assert!(f("max_pos_err_m") <= 1e-3, "{summary}");
    assert!(f("max_force_err_n") <= 1.0, "{summary}");
    assert!(f("max_ori_err_rad") <= 2e-3, "{summary}");
    assert!(f("tau_reduction") >= 0.10, "{summary}");
    // Judged by the plant's true force too, and the solver says what its ticks were worth:
    // tracking on almost all of them at the default budget, no reflex, no fault.
    assert!(f("max_true_force_err_n") <= 1.0, "{summary}");
    assert!((f("peak_true_force_n") - 5.0).abs() <= 1.0, "{summary}");
    assert!(summary["ticks"]["tracking_share"].as_f64().is_some_and(|x| x >= 0.9), "{summary}");
    assert_eq!(summary["ticks"]["infeasible"].as_u64(), Some(0), "{summary}");
    assert_eq!((summary["reflexes"].as_u64(), &summary["fault"]), (Some(0), &serde_json::Value::Null), "{summary}");
    for k in ["p50", "p99", "max"] {
        assert!(summary["rtt_us"][k].as_f64().is_some_and(|x| x > 0.0), "rtt_us.{k}: {summary}");
    }
    // Every missed command is explained by a measured stall of either process (a VM's host
    // stops them now and then); on a quiet host all three are 0.
    let n = |k: &str| summary[k].as_u64().unwrap_or_else(|| panic!("{k} missing: {summary}"));
    assert!(n("misses") <= n("rt_wake_stalls") + n("host_stalls"), "unexplained misses: {summary}");
    assert_eq!(summary["rt_allocations"].as_u64(), Some(0), "{summary}");
    // The baseline is the deterministic no-optimisation reproduction (from tactus-sim).
    let scenario =
        tactus_plant::scenario::Scenario::load(&root().join("configs/scenarios/iiwa-circle.toml")).expect("scenario");
    let noopt = tactus_plant::scenario::run(&scenario, Variant::Noopt).expect("in-process run").metrics.j_tau;
    assert!((f("j_tau_noopt") - noopt).abs() <= 1e-9 * noopt, "baseline {} vs {noopt}: {summary}", f("j_tau_noopt"));
    assert!((f("tau_reduction") - (1.0 - f("j_tau") / noopt)).abs() < 1e-12, "{summary}");
}

#[test]
fn ctrl_c_stops_the_demo_and_both_children() {
    let _g = serial();
    let mut demo = std::process::Command::new(bin_dir().join("tactus"))
        .current_dir(root())
        .arg("demo")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start tactus demo");
    let instance = format!("demo-{}", demo.id());
    // Interrupt once the circle runs.
    let start = std::time::Instant::now();
    while processes_on(&instance).len() < 2 && start.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(processes_on(&instance).len(), 2, "the demo started tactus-sim and tactusd");
    std::thread::sleep(Duration::from_secs(3));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(demo.id() as libc::pid_t, libc::SIGINT) };
    let start = std::time::Instant::now();
    let code = loop {
        if let Some(status) = demo.try_wait().expect("wait") {
            break status.code();
        }
        assert!(start.elapsed() < Duration::from_secs(10), "demo still running 10 s after Ctrl-C");
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    use std::io::Read;
    let _ = demo.stderr.take().expect("stderr").read_to_string(&mut err);
    assert_eq!(code, Some(130), "exit code after Ctrl-C; stderr:\n{err}");
    assert!(err.contains("interrupted"), "{err}");
    assert!(processes_on(&instance).is_empty(), "left running: {:?}", processes_on(&instance));
}

/// Presses 5 N where the iiwa tool is and checks, 3 s of plant time after the move runs,
/// that the force holds and the real-time thread allocated nothing.
fn press_and_settle(inst: &str) {
    let o = tactus(&["--instance", inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t0 = wait_for(inst, Duration::from_secs(5), |s| s["mode"] == "running")["time_s"].as_f64().expect("time");
    let st = wait_for(inst, Duration::from_secs(10), |s| s["time_s"].as_f64().unwrap_or(0.0) > t0 + 3.0);
    assert!((st["force_n"].as_f64().unwrap_or(0.0) - 5.0).abs() < 1.0, "{st}");
    assert_eq!(u(&st, "rt_allocations"), 0, "steady-state allocations: {st}");
}

#[test]
fn a_daemon_restarted_after_a_crash_takes_over_the_running_plant() {
    let _g = serial();
    let inst = instance("daemon-restart");
    let trace = trace_path("daemon-restart");
    let (mut sim, mut daemon) = start_stack(&inst, &trace, false);
    press_and_settle(&inst);
    // A crash, then the service manager starts it again while the plant keeps its clock.
    daemon.kill();
    std::thread::sleep(Duration::from_millis(300));
    let mut daemon = Proc::start("tactusd", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    let fresh = wait_for(&inst, Duration::from_secs(15), |s| u(s, "state_seq") > 0);
    assert_eq!(fresh["mode"], "idle", "a new daemon starts idle: {fresh}");
    press_and_settle(&inst);
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
    let log = sim.log_text();
    assert!(log.contains("holding the arm still") && log.contains("a restarted tactusd answers"), "{log}");
}

#[test]
fn a_plant_restarted_after_a_crash_is_picked_up_idle_and_controllable() {
    let _g = serial();
    let inst = instance("plant-restart");
    let trace = trace_path("plant-restart");
    let (mut sim, mut daemon) = start_stack(&inst, &trace, false);
    press_and_settle(&inst);
    sim.kill();
    // While it is gone: a fault, and no motion commanded.
    let silent = wait_for(&inst, Duration::from_secs(5), |s| s["fault"] == "plant-silent");
    assert_eq!(silent["mode"], "fault", "{silent}");
    let mut sim = Proc::start("tactus-sim", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    // The new plant's arm is not where the old set-point left it: idle until told again.
    let back = wait_for(&inst, Duration::from_secs(15), |s| u(s, "plant_restarts") == 1 && u(s, "state_seq") > 10);
    assert_eq!(back["mode"], "idle", "{back}");
    assert_eq!(back["fault"], serde_json::Value::Null, "{back}");
    let omega: Vec<f64> = serde_json::from_value(back["omega"].clone()).expect("omega");
    assert_eq!(omega, vec![0.0; 7], "idle after the restart: the command is zero");
    press_and_settle(&inst);
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
}

#[test]
fn a_second_simulator_on_an_instance_is_refused_with_the_reason() {
    let _g = serial();
    let inst = instance("second-sim");
    let mut sim = Proc::start("tactus-sim", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    std::thread::sleep(Duration::from_millis(500));
    let mut second = Proc::start("tactus-sim", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    let start = std::time::Instant::now();
    while second.running() && start.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!second.running(), "a second simulator on the instance kept running");
    assert!(second.log_text().contains("second tactus-sim or tactusd"), "{}", second.log_text());
    assert!(sim.running(), "the first simulator is unaffected");
    assert_eq!(sim.stop(), Some(0));
}

/// A copy of configs/iiwa7.toml with `[daemon]` replaced, in the temp directory.
fn iiwa_config_with_daemon(tag: &str, daemon_section: &str) -> Scratch {
    tactus_system_tests::iiwa_config_with_daemon(tag, daemon_section, &root().join("configs/iiwa7.urdf"))
}

#[test]
fn refused_real_time_settings_exit_under_enforce_and_warn_under_warn() {
    let _g = serial();
    // CPU 1000 passes validation (a cpu_set_t holds it) but this machine has no such CPU,
    // so the kernel refuses the affinity when tactus-rt starts.
    let enforce = iiwa_config_with_daemon("enforce", "policy = \"enforce\"\ncpus = [1000]");
    let inst = instance("enforce");
    let mut d = Proc::start("tactusd", &["--config", enforce.to_str().expect("utf-8"), "--instance", &inst]);
    let start = std::time::Instant::now();
    while d.running() && start.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!d.running(), "tactusd kept running with a refused affinity under enforce");
    assert_eq!(d.stop(), Some(4), "exit code 4: real-time settings refused under enforce");
    // Where mlockall is refused too (an unprivileged user), that refusal comes first.
    let log = d.log_text();
    let affinity_refused = |log: &str| log.contains("cpus = 1000") && log.contains("none of them is among the CPUs");
    assert!(affinity_refused(&log) || log.contains("mlockall refused"), "{log}");

    let warn = iiwa_config_with_daemon("warn", "policy = \"warn\"\ncpus = [1000]");
    let inst = instance("warn");
    let mut sim = Proc::start("tactus-sim", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    let mut d = Proc::start("tactusd", &["--config", warn.to_str().expect("utf-8"), "--instance", &inst]);
    wait_for(&inst, Duration::from_secs(15), |s| u(s, "state_seq") > 0);
    assert!(affinity_refused(&d.log_text()), "{}", d.log_text());
    assert_eq!(d.stop(), Some(0));
    assert_eq!(sim.stop(), Some(0));
}

/// Datagrams on `socket` until `until` holds for one or `timeout` passes.
fn notifications(socket: &std::os::unix::net::UnixDatagram, timeout: Duration, until: &str) -> Vec<String> {
    let mut got = vec![];
    let start = std::time::Instant::now();
    let mut buf = [0u8; 4096];
    while start.elapsed() < timeout {
        if let Ok(n) = socket.recv(&mut buf) {
            let text = String::from_utf8_lossy(&buf[..n]).into_owned();
            let done = text.contains(until);
            got.push(text);
            if done {
                break;
            }
        }
    }
    got
}

#[test]
fn under_a_service_manager_the_daemon_signals_ready_feeds_the_watchdog_and_says_stopping() {
    let _g = serial();
    let inst = instance("notify");
    let path = std::env::temp_dir().join(format!("tactus-notify-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let socket = std::os::unix::net::UnixDatagram::bind(&path).expect("bind the notify socket");
    socket.set_read_timeout(Some(Duration::from_millis(100))).expect("timeout");
    // A malformed environment is a config error, not a daemon that runs unsupervised.
    let args = ["--config", "configs/iiwa7.toml", "--instance", inst.as_str()];
    let mut bad = Proc::start_with_env("tactusd", &args, &[("NOTIFY_SOCKET", "relative/path")]);
    let t = std::time::Instant::now();
    while bad.running() && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(bad.stop(), Some(1), "{}", bad.log_text());
    assert!(bad.log_text().contains("NOTIFY_SOCKET"), "{}", bad.log_text());

    let mut sim = Proc::start("tactus-sim", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    let env = [("NOTIFY_SOCKET", path.to_str().expect("utf-8")), ("WATCHDOG_USEC", "400000")];
    let mut daemon = Proc::start_with_env("tactusd", &args, &env);
    let pid = daemon.pid().expect("running");

    let start = notifications(&socket, Duration::from_secs(15), "READY=1");
    let ready = start.iter().find(|m| m.contains("READY=1")).unwrap_or_else(|| panic!("no READY=1 in {start:?}"));
    assert!(ready.contains(&format!("MAINPID={pid}")), "{ready}");
    // Every half of the 400 ms timeout: about ten pings in 2 s, each after real-time
    // progress (a host stall of a few hundred ms may cost one or two).
    let window = notifications(&socket, Duration::from_secs(2), "never");
    let pings = window.iter().filter(|m| m.as_str() == "WATCHDOG=1").count();
    assert!((5..=14).contains(&pings), "{pings} watchdog pings in 2 s: {window:?}");
    // A mode change shows in the status line.
    let o = tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]);
    assert!(o.status.success());
    let status = notifications(&socket, Duration::from_secs(3), "mode running");
    assert!(status.iter().any(|m| m.starts_with("STATUS=") && m.contains("mode running")), "{status:?}");

    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGTERM) };
    let end = notifications(&socket, Duration::from_secs(5), "STOPPING=1");
    assert!(end.iter().any(|m| m == "STOPPING=1"), "{end:?}");
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
    assert_eq!(sim.stop(), Some(0));
    let _ = std::fs::remove_file(&path);
}

#[test]
fn sighup_reloads_live_settings_between_ticks_and_rejects_fixed_ones_without_stopping() {
    let _g = serial();
    let inst = instance("reload");
    let cfg = iiwa_config_with_daemon("reload", "");
    let cfg_arg = cfg.to_str().expect("utf-8").to_owned();
    let trace = trace_path("reload");
    let mut sim = Proc::start(
        "tactus-sim",
        &["--config", "configs/iiwa7.toml", "--instance", &inst, "--trace", trace.to_str().expect("utf-8")],
    );
    let mut daemon = Proc::start("tactusd", &["--config", &cfg_arg, "--instance", &inst]);
    wait_for(&inst, Duration::from_secs(15), |s| u(s, "state_seq") > 0);
    let circle = ["move", "circle", "--centre", "0.56,-0.168,0.0458", "--radius", "0.1", "--omega", "0.5"];
    let press = ["--force", "5", "--normal", "0,0,1"];
    let o = tactus(&[&["--instance", inst.as_str()][..], &circle[..], &press[..]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    wait_for(&inst, Duration::from_secs(5), |s| s["mode"] == "running");
    let pid = daemon.pid().expect("running") as libc::pid_t;
    let edit = |from: &str, to: &str| {
        let text = std::fs::read_to_string(&cfg).expect("config");
        assert!(text.contains(from), "{from}");
        std::fs::write(&cfg, text.replace(from, to)).expect("write config");
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(pid, libc::SIGHUP) };
    };

    // Live: a much lower joint-rate limit, taken by the real-time thread between ticks.
    edit("velocity = 2.0 ", "velocity = 0.05");
    let st = wait_for(&inst, Duration::from_secs(5), |s| u(s, "config_generation") == 1);
    assert_eq!(st["mode"], "running", "the circle carries on: {st}");
    assert!(daemon.log_text().contains("limits.velocity: 2.0 → 0.05"), "{}", daemon.log_text());
    let t_reload = st["time_s"].as_f64().expect("time");
    std::thread::sleep(Duration::from_secs(1));

    // Fixed after start: rejected whole, the running settings stay, nothing stops.
    edit("period = 0.01 ", "period = 0.002");
    let st = wait_for(&inst, Duration::from_secs(5), |s| u(s, "reloads_rejected") == 1);
    assert_eq!((u(&st, "config_generation"), st["mode"].as_str()), (1, Some("running")), "{st}");
    assert!(daemon.log_text().contains("controller.period is fixed after start"), "{}", daemon.log_text());
    edit("[controller]", "[controller"); // not TOML any more
    let st = wait_for(&inst, Duration::from_secs(5), |s| u(s, "reloads_rejected") == 2);
    assert_eq!(u(&st, "config_generation"), 1, "{st}");
    assert!(daemon.running(), "tactusd keeps running after rejected reloads");
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
    assert_eq!(sim.stop(), Some(0));

    // What the plant applied after the reload obeys the new limit.
    let csv = Csv::read(&trace);
    let t = csv.col("sim_time_s");
    let omega: Vec<usize> = (0..7).map(|i| csv.col(&format!("omega{i}_rad_s"))).collect();
    let after: Vec<&Vec<f64>> = csv.rows.iter().filter(|r| r[t] > t_reload + 0.05).collect();
    assert!(after.len() > 50, "{} rows after the reload", after.len());
    let fastest = after.iter().flat_map(|r| omega.iter().map(|&c| r[c].abs())).fold(0.0, f64::max);
    assert!(fastest <= 0.05 + 1e-9, "joint rate {fastest} rad/s after the limit became 0.05");
}

#[test]
fn a_short_soak_at_1_khz_reports_the_latency_distribution_and_passes() {
    let _g = serial();
    let report = std::env::temp_dir().join(format!("tactus-soak-{}.json", std::process::id()));
    let out = tactus(&[
        "soak",
        "--duration",
        "3",
        "--floor-duration",
        "2",
        "--json",
        "--report",
        report.to_str().expect("utf-8"),
    ]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let s: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"));
    assert_eq!(out.status.code(), Some(0), "soak failed: {s}");
    assert_eq!(s["pass"], true, "{s}");
    assert_eq!(s["rate_hz"].as_f64(), Some(1000.0), "{s}");
    let (states, answered) = (s["states"].as_u64().unwrap_or(0), s["answered"].as_u64().unwrap_or(0));
    assert!(states >= 1500 && answered <= states && answered >= states / 2, "{s}");
    let rtt: Vec<f64> = ["p50", "p90", "p99", "p999", "p9999", "max"]
        .iter()
        .map(|k| s["rtt_us"][k].as_f64().unwrap_or_else(|| panic!("rtt_us.{k}: {s}")))
        .collect();
    assert!(rtt[0] > 0.0 && rtt.windows(2).all(|w| w[0] <= w[1]), "quantiles in order: {rtt:?}");
    assert_eq!(s["rt_allocations"].as_u64(), Some(0), "{s}");
    // The echo floor: the same plant against `tactusd --echo` for 2 s, which answered it.
    let floor_states = s["floor_states"].as_u64().unwrap_or(0);
    assert!((1000..=2600).contains(&floor_states), "{s}");
    assert!(s["floor_answered"].as_u64().unwrap_or(0) >= floor_states / 2, "{s}");
    for q in ["p50", "p99", "p999"] {
        let (r, f, o) = (s["rtt_us"][q].as_f64(), s["floor_rtt_us"][q].as_f64(), s["overhead_us"][q].as_f64());
        let (r, f, o) = (r.expect("rtt"), f.unwrap_or_else(|| panic!("floor_rtt_us.{q}: {s}")), o.expect("overhead"));
        assert!(f > 0.0 && (o - (r - f)).abs() < 1e-9, "{q}: overhead is rtt - floor: {s}");
    }
    // The host probe woke about once a period of the 3 s run (and of the stack's start and
    // stop around it); the load is said.
    let wakeups = s["host_wakeups"].as_u64().unwrap_or(0);
    assert!((1500..=10_000).contains(&wakeups), "{s}");
    let share = s["host_late_share"].as_f64().expect("host_late_share");
    assert!((0.0..=1.0).contains(&share), "{s}");
    assert_eq!((s["load"].as_u64(), s["placement"].as_str()), (Some(0), Some("config")), "{s}");
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report file")).expect("json");
    assert_eq!(written, s, "--report writes the same object");
    let _ = std::fs::remove_file(&report);
}

#[test]
fn a_loaded_unplaced_soak_says_so_and_still_runs_the_loop() {
    let _g = serial();
    // Two hogs on two cores, the loops left to the scheduler: the report names both. (Its
    // verdict is not asserted: under load a VM's host can delay the plant's own wake-up
    // into a miss that no measured stall explains, which is what the figures are for.)
    let out = tactus(&["soak", "--duration", "1", "--no-floor", "--load", "2", "--unplaced", "--json"]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let s: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"));
    assert!(matches!(out.status.code(), Some(0) | Some(6)), "{s}");
    assert_eq!((s["load"].as_u64(), s["placement"].as_str()), (Some(2), Some("unplaced")), "{s}");
    assert!(s["floor_rtt_us"].is_null() && s["floor_states"].is_null(), "--no-floor: {s}");
    assert!(s["states"].as_u64().unwrap_or(0) >= 500 && s["rt_allocations"].as_u64() == Some(0), "{s}");
}

/// The CPUs thread `tid` of process `pid` may run on (`Cpus_allowed_list`), its name, and
/// its SCHED_FIFO priority (0 when it is not SCHED_FIFO).
fn thread_placement(pid: u32, tid: u32) -> (String, String, i32) {
    let dir = format!("/proc/{pid}/task/{tid}");
    let status = std::fs::read_to_string(format!("{dir}/status")).unwrap_or_default();
    let allowed = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .map(|v| v.trim().to_owned())
        .unwrap_or_default();
    let comm = std::fs::read_to_string(format!("{dir}/comm")).unwrap_or_default().trim().to_owned();
    // SAFETY: plain data written by the kernel for an existing thread id.
    let fifo = unsafe {
        let mut p: libc::sched_param = std::mem::zeroed();
        let policy = libc::sched_getscheduler(tid as libc::pid_t);
        libc::sched_getparam(tid as libc::pid_t, &mut p);
        if policy == libc::SCHED_FIFO {
            p.sched_priority
        } else {
            0
        }
    };
    (allowed, comm, fifo)
}

/// Every thread of `pid`: (allowed CPUs, name, FIFO priority).
fn threads_of(pid: u32) -> Vec<(String, String, i32)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(format!("/proc/{pid}/task")).into_iter().flatten().flatten() {
        if let Some(tid) = e.file_name().to_str().and_then(|t| t.parse().ok()) {
            out.push(thread_placement(pid, tid));
        }
    }
    out
}

#[test]
fn the_plant_loop_and_tactus_rt_share_the_last_cpu_by_default_with_the_plant_above_and_spread_when_unplaced() {
    let _g = serial();
    let allowed = tactus_bus::realtime::allowed_cpus();
    let last = allowed.iter().max().expect("a CPU").to_string();
    for unplaced in [false, true] {
        let inst = instance(if unplaced { "unplaced" } else { "placed" });
        let mut extra: Vec<&str> = vec!["--config", "configs/planar4.toml", "--instance", &inst];
        if unplaced {
            extra.extend(["--cpus", "any"]);
        }
        let mut sim = Proc::start("tactus-sim", &extra);
        let mut daemon = Proc::start("tactusd", &extra);
        wait_for(&inst, Duration::from_secs(15), |st| st["state_seq"].as_u64().unwrap_or(0) > 0);
        let sim_pid = sim.pid().expect("tactus-sim runs");
        let (sim_cpus, _, sim_prio) = thread_placement(sim_pid, sim_pid);
        let rt = threads_of(daemon.pid().expect("tactusd runs"))
            .into_iter()
            .find(|(_, comm, _)| comm == "tactus-rt")
            .expect("a tactus-rt thread");
        if unplaced {
            // Left to the scheduler: the plant's loop and tactus-rt keep the whole mask.
            assert_eq!(sim_cpus, thread_placement(std::process::id(), std::process::id()).0, "tactus-sim");
            assert_eq!(rt.0, sim_cpus, "tactus-rt");
        } else {
            assert_eq!((sim_cpus.as_str(), rt.0.as_str()), (last.as_str(), last.as_str()), "both on CPU {last}");
        }
        // Where SCHED_FIFO is granted (as root), the plant's clock is above the controller.
        if sim_prio > 0 || rt.2 > 0 {
            assert_eq!((sim_prio, rt.2), (90, 80), "priorities of the plant's loop and tactus-rt");
        }
        assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
        sim.stop();
    }
}

#[test]
fn a_client_with_no_daemon_on_its_instance_fails_at_once_with_exit_5_and_the_reason() {
    let _g = serial();
    let inst = instance("nobody-fast");
    // The binaries built (or found fresh) before the clock starts: the first test of a run
    // pays for cargo's check, which is not the client's time.
    let _ = tactus_system_tests::bin_dir();
    let start = std::time::Instant::now();
    let out = tactus(&["--instance", &inst, "status"]);
    let took = start.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(5), "{err}");
    assert!(err.contains(&format!("no tactusd serves instance `{inst}`")), "{err}");
    // Without the check it waited for the whole 2 s request timeout.
    assert!(took < Duration::from_secs(1), "took {took:?}");
}

#[test]
fn a_foreign_board_in_the_plants_place_stops_the_daemon_with_the_reason_and_exit_5() {
    let _g = serial();
    let inst = instance("foreign");
    // Something that is not tactus-sim holds the plant's board, with another entry type.
    let names = tactus_core::wire::messages::ServiceNames::for_instance(&inst).expect("names");
    let node = tactus_bus::node(&format!("impostor-{inst}")).expect("node");
    let _board =
        tactus_bus::take_board(&node, &names.state_board, 7u64, Duration::from_secs(2), &|| false).expect("board");
    let mut daemon = Proc::start("tactusd", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    let start = std::time::Instant::now();
    while daemon.running() && start.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!daemon.running(), "tactusd kept running without its real-time thread");
    assert_eq!(daemon.stop(), Some(5), "{}", daemon.log_text());
    let log = daemon.log_text();
    assert!(log.contains("has no PlantState entry") && log.contains("tactus-rt ended unexpectedly"), "{log}");
}

#[test]
fn check_config_lists_every_unknown_name_with_a_suggestion_and_exits_1() {
    let text = std::fs::read_to_string(root().join("configs/iiwa7.toml")).expect("shipped config");
    let urdf = root().join("configs/iiwa7.urdf");
    let typos = text
        .replace("urdf = \"iiwa7.urdf\"", &format!("urdf = {:?}", urdf.to_str().expect("utf-8")))
        .replace("[controller]", "[controler]")
        .replace("plant_silent_ms", "plant_silent_s")
        .replace("hold_after_missed", "hold_after_mised");
    let path = Scratch::new("check-config", "toml");
    std::fs::write(&path, typos).expect("write");
    let run = |bin: &str, file: &std::path::Path| {
        let o = std::process::Command::new(bin_dir().join(bin))
            .args(["--check-config", file.to_str().expect("utf-8")])
            .output()
            .expect("run");
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
        )
    };
    let (code, err, _) = run("tactusd", &path);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("unknown section `controler`") && err.contains("did you mean `controller`?"), "{err}");
    assert!(err.contains("unknown key `plant_silent_s` in [daemon]") && err.contains("`plant_silent_ms`"), "{err}");
    assert_eq!(err.matches("plant_silent_s`").count(), 1, "each misspelling once: {err}");
    let (code, err, _) = run("tactus-sim", &path);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("unknown section `controler`"), "{err}");
    assert!(err.contains("unknown key `hold_after_mised` in [sim]") && err.contains("`hold_after_missed`"), "{err}");
    for (bin, file) in [
        ("tactusd", "configs/iiwa7.toml"),
        ("tactus-sim", "configs/planar4.toml"),
        ("tactus-sim", "configs/scenarios/iiwa-circle.toml"),
    ] {
        let (code, err, out) = run(bin, &root().join(file));
        assert_eq!(code, Some(0), "{bin} {file}: {err}");
        assert!(out.contains("valid"), "{out}");
    }
    // A misspelt section makes the daemon refuse to start rather than run on defaults.
    let d = std::process::Command::new(bin_dir().join("tactusd"))
        .args(["--config", path.to_str().expect("utf-8"), "--instance", &instance("typo")])
        .output()
        .expect("run");
    assert_eq!(d.status.code(), Some(1), "{}", String::from_utf8_lossy(&d.stderr));
}

/// iiwa7's config with the plant as a real one is (stiff joint-position servos, a rigid
/// table 2 cm below the paper's, a noisy biased sensor) and the paper's touch-down.
fn iiwa_on_a_rigid_table(tag: &str) -> Scratch {
    let text = std::fs::read_to_string(root().join("configs/iiwa7.toml")).expect("shipped config");
    let urdf = root().join("configs/iiwa7.urdf");
    let (head, daemon) = text.split_once("[daemon]").expect("a [daemon] section");
    // Today's approach law (the paper's force law from the first tick): the reflex is what
    // stands between it and the table.
    let body = head
        .replace("urdf = \"iiwa7.urdf\"", &format!("urdf = {:?}", urdf.to_str().expect("utf-8")))
        .replace("touch_down = \"guarded\"", "touch_down = \"force-law\"");
    let plant = "rigid = true\nservo_stiffness = 1e6\nservo_bandwidth = 300.0\nsurface_offset = -0.02\nforce_noise = 0.05\nforce_bias = [0.0, 0.0, 0.2]\nseed = 3\n";
    let path = Scratch::new(tag, "toml");
    std::fs::write(&path, format!("{body}{plant}\n[daemon]{daemon}")).expect("write config");
    path
}

#[test]
fn touching_down_on_a_rigid_table_fires_the_reflex_names_the_fault_and_a_new_set_point_clears_it() {
    let _g = serial();
    let inst = instance("reflex");
    let cfg = iiwa_on_a_rigid_table("reflex-config");
    let trace = trace_path("reflex");
    let c = cfg.to_str().expect("utf-8");
    let mut sim =
        Proc::start("tactus-sim", &["--config", c, "--instance", &inst, "--trace", trace.to_str().expect("utf-8")]);
    let mut daemon = Proc::start("tactusd", &["--config", c, "--instance", &inst]);
    wait_for(&inst, Duration::from_secs(20), |s| u(s, "state_seq") > 0);
    let press = || {
        let o =
            tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0258", "--force", "5", "--normal", "0,0,1"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    press();
    // Today's approach law touches down at 40 mm/s: one period presses far past 50 N.
    let st = wait_for(&inst, Duration::from_secs(10), |s| s["mode"] == "fault");
    assert_eq!(st["fault"], "force-limit", "{st}");
    assert!(u(&st, "reflexes") >= 1, "{st}");
    // Retreated and held: off the table, still, the fault still named.
    std::thread::sleep(Duration::from_millis(800));
    let held = status(&inst).expect("status");
    assert_eq!((&held["mode"], &held["fault"]), (&"fault".into(), &"force-limit".into()), "{held}");
    assert!(held["true_force_n"].as_f64().is_some_and(|f| f.abs() < 1e-9), "held off the table: {held}");
    let o = tactus(&["--instance", &inst, "status"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("fault: force-limit") && text.contains("reflexes 1"), "{text}");
    // A new set-point clears it.
    press();
    let again = wait_for(&inst, Duration::from_secs(5), |s| u(s, "generation") > u(&held, "generation"));
    assert!(again["mode"] == "running" || u(&again, "reflexes") > u(&held, "reflexes"), "{again}");
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());

    // What the plant really did: above max(3·Fd, max_force) = 50 N for at most two periods
    // in a row, and from the reflex on no motion along the table beyond 1 mm.
    let csv = Csv::read(&trace);
    let (fx, fy, fz) = (csv.col("fx_n"), csv.col("fy_n"), csv.col("fz_n"));
    let (x, y, mode) = (csv.col("tcp_x_m"), csv.col("tcp_y_m"), csv.col("mode"));
    let mut run = 0;
    let mut longest = 0;
    for r in &csv.rows {
        let f = (r[fx] * r[fx] + r[fy] * r[fy] + r[fz] * r[fz]).sqrt();
        run = if f > 50.0 { run + 1 } else { 0 };
        longest = longest.max(run);
    }
    assert!(longest <= 2, "{longest} periods in a row above 50 N");
    let faulted = csv.rows.iter().position(|r| r[mode] == 3.0).expect("the plant saw the fault mode");
    let (x0, y0) = (csv.rows[faulted][x], csv.rows[faulted][y]);
    for r in csv.rows[faulted..].iter().take_while(|r| r[mode] == 3.0) {
        let along = ((r[x] - x0).powi(2) + (r[y] - y0).powi(2)).sqrt();
        assert!(along <= 1e-3, "{along} m along the table after the reflex");
    }
}

#[test]
fn a_soak_with_eight_clients_and_four_subscribers_loses_no_request_and_adds_no_miss() {
    let _g = serial();
    let out = tactus(&["soak", "--duration", "3", "--floor-duration", "1", "--clients", "8", "--json"]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let s: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"));
    assert_eq!(out.status.code(), Some(0), "soak failed: {s}");
    let c = &s["clients"];
    assert_eq!((u(c, "clients"), u(c, "subscribers")), (8, 4), "{c}");
    // As fast as answers come: thousands of requests in 3 s, each answered.
    assert!(u(c, "requests") > 1000, "{c}");
    assert_eq!((u(c, "lost"), u(c, "rejected_without_reason")), (0, 0), "{c}");
    // Every set-point a client was told was accepted is one the daemon counted, and
    // tactus-rt took no more than those (none applied twice).
    assert_eq!(u(c, "daemon_accepted"), u(c, "setpoints_accepted"), "{c}");
    assert!(u(c, "rt_taken") <= u(c, "daemon_accepted") && u(c, "rt_taken") > 0, "{c}");
    // Telemetry kept its 50 Hz for each subscriber while the requests came.
    assert!(u(c, "telemetry_samples") as f64 >= 0.8 * 4.0 * 50.0 * 3.0, "{c}");
    // The loop: the run with clients misses no more than its own stalls explain (the
    // verdict), and here none at all beyond the run without them.
    assert!(u(c, "misses") <= u(&s, "misses") + u(c, "rt_wake_stalls"), "{s}");
    assert_eq!(u(c, "rt_allocations"), 0, "{c}");
}

#[test]
fn the_request_queue_is_bounded_and_a_client_past_it_is_told_so() {
    let _g = serial();
    let inst = instance("full");
    let mut sim = Proc::start("tactus-sim", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    let mut daemon = Proc::start("tactusd", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    wait_for(&inst, Duration::from_secs(15), |s| u(s, "state_seq") > 0);
    // Every client place taken by this process.
    let names = tactus_core::wire::messages::ServiceNames::for_instance(&inst).expect("names");
    let node = tactus_bus::node(&format!("crowd-{inst}")).expect("node");
    let control = tactus_bus::control(&node, &names).expect("request service");
    let clients: Vec<_> = (0..tactus_bus::MAX_CLIENTS).map_while(|_| control.client_builder().create().ok()).collect();
    assert_eq!(clients.len(), tactus_bus::MAX_CLIENTS, "the bound is the service's");
    let o = tactus(&["--instance", &inst, "status"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(5), "{err}");
    assert!(err.contains("serves at most 16 clients at once and all are taken"), "{err}");
    drop(clients);
    assert!(status(&inst).is_some(), "a place is free again");
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
    assert_eq!(sim.stop(), Some(0));
}

/// Starts tactusd alone on `inst` and waits for it to end by itself; its exit code and log.
fn daemon_alone_until_it_ends(inst: &str) -> (Option<i32>, String) {
    let mut daemon = Proc::start("tactusd", &["--config", "configs/iiwa7.toml", "--instance", inst]);
    let start = std::time::Instant::now();
    while daemon.running() && start.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!daemon.running(), "tactusd kept running beside a foreign service: {}", daemon.log_text());
    (daemon.stop(), daemon.log_text())
}

#[test]
fn services_made_by_another_program_or_held_by_one_are_refused_by_name() {
    let _g = serial();
    use iceoryx2::prelude::ServiceName;
    // The request service with other message types.
    let inst = instance("foreign-requests");
    let names = tactus_core::wire::messages::ServiceNames::for_instance(&inst).expect("names");
    let node = tactus_bus::node(&format!("impostor-{inst}")).expect("node");
    let name = ServiceName::new(&names.control).expect("name");
    let _requests = node.service_builder(&name).request_response::<u64, u64>().create().expect("impostor");
    let (code, log) = daemon_alone_until_it_ends(&inst);
    assert_eq!(code, Some(3), "{log}");
    assert!(log.contains("was made by another program with other message types"), "{log}");

    // Telemetry with another sample type.
    let inst = instance("foreign-telemetry");
    let names = tactus_core::wire::messages::ServiceNames::for_instance(&inst).expect("names");
    let name = ServiceName::new(&names.telemetry).expect("name");
    let _telemetry = node.service_builder(&name).publish_subscribe::<[u8; 16]>().create().expect("impostor");
    let (code, log) = daemon_alone_until_it_ends(&inst);
    assert_eq!(code, Some(3), "{log}");
    assert!(log.contains("was made by another program with other message types"), "{log}");

    // The right telemetry service, but its one publisher is someone else's.
    let inst = instance("second-publisher");
    let names = tactus_core::wire::messages::ServiceNames::for_instance(&inst).expect("names");
    let telemetry = tactus_bus::telemetry(&node, &names).expect("telemetry service");
    let _publisher = telemetry.publisher_builder().create().expect("impostor publisher");
    let (code, log) = daemon_alone_until_it_ends(&inst);
    assert_eq!(code, Some(3), "{log}");
    assert!(log.contains("telemetry publisher") && log.contains("another live process holds it"), "{log}");

    // The command board with another entry type.
    let inst = instance("foreign-command-board");
    let names = tactus_core::wire::messages::ServiceNames::for_instance(&inst).expect("names");
    let board = tactus_bus::take_board(&node, &names.command_board, 7u64, Duration::from_secs(2), &|| false)
        .expect("impostor board");
    // Kept open by a reader, without its writer: the daemon may write it, if it can.
    let _board = tactus_bus::open_board_retrying(&node, &names.command_board, Duration::from_secs(2), &|| false)
        .expect("impostor board kept open");
    drop(board);
    let (code, log) = daemon_alone_until_it_ends(&inst);
    assert!(code == Some(3) || code == Some(5), "{log}");
    assert!(log.contains("has no JointCommand entry: another program made it"), "{log}");
}

#[test]
fn garbage_on_the_command_board_is_refused_counted_and_moves_nothing() {
    let _g = serial();
    let inst = instance("garbage-commands");
    let trace = trace_path("garbage-commands");
    let report = Scratch::new("garbage-commands-report", "json");
    let names = tactus_core::wire::messages::ServiceNames::for_instance(&inst).expect("names");
    let node = tactus_bus::node(&format!("impostor-{inst}")).expect("node");
    // An impostor writes the command board (the right type, garbage inside) before the
    // plant comes: another schema, then NaN rates, a new number each time.
    let board = tactus_bus::take_board(
        &node,
        &names.command_board,
        tactus_core::wire::messages::JointCommand::empty(),
        Duration::from_secs(2),
        &|| false,
    )
    .expect("impostor board");
    let mut sim = Proc::start(
        "tactus-sim",
        &[
            "--config",
            "configs/iiwa7.toml",
            "--instance",
            &inst,
            "--trace",
            trace.to_str().expect("utf-8"),
            "--latency-report",
            report.to_str().expect("utf-8"),
        ],
    );
    let start = std::time::Instant::now();
    let mut seq = 0;
    while start.elapsed() < Duration::from_secs(3) {
        seq += 1;
        let mut cmd = tactus_core::wire::messages::JointCommand::empty();
        (cmd.seq, cmd.answers_seq, cmd.epoch) = (seq, seq, 4242);
        cmd.omega[..7].copy_from_slice(&[0.5; 7]);
        if seq % 2 == 0 {
            cmd.schema += 1;
        } else {
            cmd.omega[3] = f64::NAN;
        }
        board.entry.update_with_copy(cmd);
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
    assert!(sim.log_text().contains("refused a command from the daemon's board"), "{}", sim.log_text());
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&*report).expect("report")).expect("report JSON");
    assert!(u(&r, "refused_commands") >= 100, "{r}");
    assert_eq!(u(&r, "answered"), 0, "a refused command is no answer: {r}");
    let csv = Csv::read(&trace);
    let omega: Vec<usize> = (0..7).map(|i| csv.col(&format!("omega{i}_rad_s"))).collect();
    let moved = csv.rows.iter().filter(|row| omega.iter().any(|&c| row[c] != 0.0)).count();
    assert_eq!(moved, 0, "the plant applied garbage in {moved} periods");
}

/// Users and a group made for one test, removed when dropped.
struct Accounts {
    group: String,
    users: Vec<String>,
}

impl Accounts {
    fn run(cmd: &str, args: &[&str]) {
        let o = std::process::Command::new(cmd).args(args).output().unwrap_or_else(|e| panic!("{cmd}: {e}"));
        assert!(o.status.success(), "{cmd} {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    }
}

impl Drop for Accounts {
    fn drop(&mut self) {
        for u in &self.users {
            // What a user's own iceoryx2 domain left (tactus_bus::domain), then the user.
            let id = std::process::Command::new("id").args(["-u", u]).output();
            if let Some(uid) = id.ok().and_then(|o| String::from_utf8(o.stdout).ok()?.trim().parse().ok()) {
                tactus_system_tests::remove_user_domain(uid);
            }
            let _ = std::process::Command::new("userdel").arg(u).output();
        }
        let _ = std::process::Command::new("groupdel").arg(&self.group).output();
    }
}

#[test]
fn an_operator_in_the_daemons_group_commands_the_arm_and_one_outside_it_is_told_the_group() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: making users and a group needs root (CI runs as root)");
        return;
    }
    let _g = serial();
    let pid = std::process::id();
    let (group, member, outsider) = (format!("tx-g{pid}"), format!("tx-in{pid}"), format!("tx-out{pid}"));
    let accounts = Accounts { group: group.clone(), users: vec![member.clone(), outsider.clone()] };
    Accounts::run("groupadd", &[&group]);
    Accounts::run("useradd", &["-M", "-N", "-s", "/usr/sbin/nologin", "-G", &group, &member]);
    Accounts::run("useradd", &["-M", "-N", "-s", "/usr/sbin/nologin", &outsider]);
    // A place both users can reach: the client binary, a scenario, the runtime directory
    // and a directory the member may write its recording to.
    let place = std::env::temp_dir().join(format!("tactus-operators-{pid}"));
    let _ = std::fs::remove_dir_all(&place);
    std::fs::create_dir_all(place.join("out")).expect("place");
    use std::os::unix::fs::PermissionsExt;
    for d in [&place, &place.join("out")] {
        std::fs::set_permissions(d, std::fs::Permissions::from_mode(0o755)).expect("mode");
    }
    Accounts::run("chown", &[&member, place.join("out").to_str().expect("utf-8")]);
    let client = place.join("tactus");
    std::fs::copy(bin_dir().join("tactus"), &client).expect("copy the client");
    // The scenario names its robot config (`../iiwa7.toml`), which names its URDF; the
    // soak's defaults are configs/planar4.toml and configs/scenarios/planar-line.toml.
    for d in ["scenarios", "configs", "configs/scenarios"] {
        std::fs::create_dir_all(place.join(d)).expect("a directory");
        std::fs::set_permissions(place.join(d), std::fs::Permissions::from_mode(0o755)).expect("mode");
    }
    for bin in ["tactusd", "tactus-sim"] {
        std::fs::copy(bin_dir().join(bin), place.join(bin)).expect("copy a binary");
    }
    for (from, to) in [
        ("configs/scenarios/iiwa-point.toml", "scenarios/point.toml"),
        ("configs/iiwa7.toml", "iiwa7.toml"),
        ("configs/iiwa7.urdf", "iiwa7.urdf"),
        ("configs/planar4.toml", "configs/planar4.toml"),
        ("configs/planar4.urdf", "configs/planar4.urdf"),
        ("configs/scenarios/planar-line.toml", "configs/scenarios/planar-line.toml"),
    ] {
        std::fs::copy(root().join(from), place.join(to)).unwrap_or_else(|e| panic!("{from}: {e}"));
    }
    let runtime = place.join("run");
    let runtime_env = ("TACTUS_RUNTIME_DIR", runtime.to_str().expect("utf-8"));

    let inst = instance("operators");
    let cfg = iiwa_config_with_daemon("operators", &format!("group = {group:?}"));
    let c = cfg.to_str().expect("utf-8");
    let mut sim = Proc::start("tactus-sim", &["--config", c, "--instance", &inst]);
    let mut daemon = Proc::start_with_env("tactusd", &["--config", c, "--instance", &inst], &[runtime_env]);
    wait_for(&inst, Duration::from_secs(15), |s| u(s, "state_seq") > 0);
    // The directory is root:group 0750, the socket 0660: others nothing.
    let socket = runtime.join(&inst).join("control.sock");
    let t = std::time::Instant::now();
    while !socket.exists() && t.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(20));
    }
    use std::os::unix::fs::MetadataExt;
    let dir = std::fs::metadata(runtime.join(&inst)).expect("the instance's directory");
    let sock = std::fs::metadata(&socket).expect("the socket");
    assert_eq!((dir.mode() & 0o777, sock.mode() & 0o777), (0o750, 0o660));
    let gid = tactus_bus::access::group_id(&group).expect("gid");
    assert_eq!((dir.uid(), dir.gid(), sock.gid()), (0, gid, gid));

    let as_user = |user: &str, args: &[&str]| {
        std::process::Command::new("runuser")
            .args(["-u", user, "--", "env", &format!("TACTUS_RUNTIME_DIR={}", runtime.display())])
            .arg(&client)
            .args(["--instance", &inst])
            .args(args)
            .current_dir(&place)
            .output()
            .expect("runuser")
    };
    let ok = |args: &[&str]| {
        let o = as_user(&member, args);
        assert!(
            o.status.success(),
            "{member} {args:?}: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    // Every subcommand that talks to a daemon, as the member.
    let st: serde_json::Value = serde_json::from_str(ok(&["status", "--json"]).trim()).expect("status JSON");
    assert!(u(&st, "state_seq") > 0, "{st}");
    ok(&["tare"]);
    ok(&["move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]);
    let running = wait_for(&inst, Duration::from_secs(5), |s| s["mode"] == "running");
    ok(&["force", "set", "6"]);
    let pressing = wait_for(&inst, Duration::from_secs(10), |s| {
        s["time_s"].as_f64().unwrap_or(0.0) > running["time_s"].as_f64().unwrap_or(0.0) + 3.0
    });
    assert!((pressing["true_force_n"].as_f64().unwrap_or(0.0) - 6.0).abs() < 1.0, "{pressing}");
    let watched = ok(&["watch", "--duration", "1"]);
    assert!(!watched.trim().is_empty(), "watch printed nothing");
    ok(&["record", "out/run.csv", "--duration", "1"]);
    let rows = Csv::read(&place.join("out/run.csv")).rows.len();
    assert!(rows >= 30, "{rows} rows in 1 s at 50 Hz");
    ok(&["hold"]);
    ok(&["stop"]);
    ok(&["scenario", "run", "scenarios/point.toml"]);
    // The member's requests were validated like anyone's: a bad one is refused with its
    // reason (exit 4), the daemon runs on.
    let o = as_user(&member, &["force", "set", "500"]);
    assert_eq!(o.status.code(), Some(4), "{}", String::from_utf8_lossy(&o.stderr));
    // A stack of the member's own (soak, demo) lives in the member's own iceoryx2 domain
    // (root's files are root's alone), and `model` needs no daemon.
    let o = as_user(&member, &["soak", "--duration", "2", "--floor-duration", "1", "--json"]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let report: serde_json::Value = serde_json::from_str(text.trim())
        .unwrap_or_else(|e| panic!("{e}: {text}{}", String::from_utf8_lossy(&o.stderr)));
    // Its verdict is the host's business (no SCHED_FIFO for this user): that it ran is ours.
    assert!(matches!(o.status.code(), Some(0 | 6)) && u(&report, "states") > 1000, "{report}");
    assert_eq!(u(&report, "rt_allocations"), 0, "{report}");
    ok(&["model", "check", "iiwa7.toml"]);
    // The outsider: exit 5, the group named.
    let o = as_user(&outsider, &["status"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(5), "{err}");
    assert!(err.contains(&format!("served to group `{group}` only")), "{err}");
    let o = as_user(&outsider, &["move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]);
    assert_eq!(o.status.code(), Some(5), "{}", String::from_utf8_lossy(&o.stderr));
    // The Python client, as each user: the system's python3 with the package and the
    // iceoryx2 bindings from the test venv (tests/python.rs makes it) copied where both
    // users can read them (the venv's own interpreter lives in root's home).
    let python = std::path::PathBuf::from("/usr/bin/python3");
    let site = root().join("target/python-venv/lib/python3.11/site-packages");
    std::fs::create_dir_all(place.join("site")).expect("site");
    for package in ["iceoryx2", "flatbuffers"].map(|p| site.join(p)).iter().filter(|p| p.exists()) {
        Accounts::run("cp", &["-r", package.to_str().expect("utf-8"), place.join("site").to_str().expect("utf-8")]);
    }
    Accounts::run("chmod", &["-R", "a+rX", place.join("site").to_str().expect("utf-8")]);
    let py = |user: &str, code: &str| {
        std::process::Command::new("runuser")
            .args(["-u", user, "--", "env", &format!("TACTUS_RUNTIME_DIR={}", runtime.display())])
            .arg(format!("PYTHONPATH={}:{}", place.join("python").display(), place.join("site").display()))
            .arg(&python)
            .args(["-c", code])
            .current_dir(&place)
            .output()
            .expect("runuser python")
    };
    Accounts::run("cp", &["-r", root().join("python").to_str().expect("utf-8"), place.to_str().expect("utf-8")]);
    Accounts::run("chmod", &["-R", "a+rX", place.join("python").to_str().expect("utf-8")]);
    let usable = python.exists() && py(&member, "import iceoryx2").status.success();
    if usable {
        let code = format!(
            "import tactus\nt = tactus.Tactus({inst:?})\nassert t.status().state_seq > 0\nt.force(5.0)\nprint(len(t.record(0.5)))"
        );
        let o = py(&member, &code);
        assert!(o.status.success(), "python as {member}: {}", String::from_utf8_lossy(&o.stderr));
        let samples: usize = String::from_utf8_lossy(&o.stdout).trim().parse().expect("a count");
        assert!(samples >= 10, "{samples} samples in 0.5 s");
        let code = format!(
            "import tactus\ntry:\n    tactus.Tactus({inst:?}).status()\nexcept tactus.NotInGroup as e:\n    print(e)\n    raise SystemExit(5)"
        );
        let o = py(&outsider, &code);
        assert_eq!(o.status.code(), Some(5), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("group `{group}` only")));
    } else {
        eprintln!("the Python part skipped: no python3 with the venv's iceoryx2 bindings that {member} may run");
    }
    assert!(daemon.running());
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
    assert!(!socket.exists(), "the socket goes with the daemon");
    assert_eq!(sim.stop(), Some(0));
    drop(accounts);
    let _ = std::fs::remove_dir_all(&place);
}

/// The TCP of the last status, m.
fn tcp_of(st: &serde_json::Value) -> [f64; 3] {
    let t = st["tcp"].as_array().unwrap_or_else(|| panic!("tcp missing in {st}"));
    [0, 1, 2].map(|i| t[i].as_f64().expect("tcp coordinate"))
}

#[test]
fn a_mistyped_target_is_refused_by_name_and_moves_nothing_and_a_far_one_is_approached_at_approach_speed() {
    let _g = serial();
    let inst = instance("reach");
    let trace = trace_path("reach");
    // A cell whose floor is the table (z ≥ 0.04 m) and whose wall stands at y = 0.4 m.
    let config = iiwa_config_with_daemon("reach-config", "");
    let text = std::fs::read_to_string(&config).expect("config");
    let text = text.replace(
        "max_force = 50.0",
        "max_force = 50.0\nworkspace = { min = [-1.0, -1.0, 0.04], max = [1.0, 0.4, 1.4] }",
    );
    std::fs::write(&config, text).expect("write config");
    let c = config.to_str().expect("utf-8");
    let t = trace.to_str().expect("utf-8");
    let mut sim = Proc::start("tactus-sim", &["--config", c, "--instance", &inst, "--trace", t]);
    let mut daemon = Proc::start("tactusd", &["--config", c, "--instance", &inst]);
    wait_for(&inst, Duration::from_secs(20), |s| u(s, "state_seq") > 0);
    let stderr = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).into_owned();
    // Under control, holding: a command that ran would move the arm.
    let o = tactus(&["--instance", &inst, "hold"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let st = wait_for(&inst, Duration::from_secs(5), |s| s["mode"] == "holding");
    assert_eq!(st["robot"], "iiwa7");
    assert_eq!(st["task"], "spatial");
    let before = tcp_of(&st);
    let rejected_before = u(&st, "rejected");
    let cases: [(&[&str], i32, &str); 9] = [
        (
            &["move", "point", "1e9,0,0"],
            4,
            "rejected: move: target (1e9, 0, 0) is 1e9 m from the shoulder; iiwa7 reaches 1.121 m",
        ),
        (
            &["move", "point", "5,5,5"],
            4,
            "rejected: move: target (5, 5, 5) is 8.469 m from the shoulder; iiwa7 reaches 1.121 m",
        ),
        (&["move", "point", "0.56,-0.068"], 3, "error: --target has 2 values; the iiwa7's task is spatial: give x,y,z"),
        (
            &["move", "point", "0.56,-0.068,0.1,2"],
            3,
            "error: --target has 4 values; the iiwa7's task is spatial: give x,y,z",
        ),
        (
            &["move", "circle", "--centre", "0.56,-0.168", "--radius", "0.1", "--omega", "0.5"],
            3,
            "error: --centre has 2 values",
        ),
        (&["move", "point", "0.56,-0.068,0.1", "--normal", "0,1"], 3, "error: --normal has 2 values"),
        (
            &["move", "line", "0.56,-0.068,0.0", "--duration", "5"],
            4,
            "rejected: move: path.to reaches z = 0 m, outside [limits] workspace [0.04, 1.4] m",
        ),
        (
            &["move", "circle", "--centre", "0.5,0.3,0.0458", "--radius", "0.15", "--omega", "0.3"],
            4,
            "rejected: move: circle reaches y = 0.45 m, outside [limits] workspace [-1, 0.4] m",
        ),
        (
            &["move", "circle", "--centre", "0.5,0,0.0458", "--radius", "0.8", "--omega", "0.1"],
            4,
            "rejected: move: circle (1.3, 0, 0.0458) is 1.3",
        ),
    ];
    for (args, code, message) in cases {
        let mut full = vec!["--instance", inst.as_str()];
        full.extend(args.iter().copied());
        let o = tactus(&full);
        assert_eq!(o.status.code(), Some(code), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).starts_with(message), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o).lines().count(), 1, "one line, the reason: {}", stderr(&o));
    }
    std::thread::sleep(Duration::from_millis(500));
    let st = status(&inst).expect("status");
    let after = tcp_of(&st);
    let moved = (0..3).map(|i| (after[i] - before[i]).powi(2)).sum::<f64>().sqrt();
    assert!(moved < 1e-6, "the arm moved {moved} m on refused orders: {st}");
    assert_eq!(st["mode"], "holding", "{st}");
    assert_eq!(u(&st, "rejected"), rejected_before + 5, "the daemon's own refusals: {st}");
    // A far point, 20 cm above the table, is approached along a line at approach_speed.
    let o = tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.2458"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mid = wait_for(&inst, Duration::from_secs(5), |s| s["approach"]["remaining_m"].as_f64().unwrap_or(0.0) > 0.05);
    assert_eq!(mid["approach"]["active"], true, "{mid}");
    let text = String::from_utf8_lossy(&tactus(&["--instance", &inst, "status"]).stdout).into_owned();
    assert!(text.contains("approaching the hold point along a line at approach_speed"), "{text}");
    let done = wait_for(&inst, Duration::from_secs(15), |s| s["approach"]["active"] == false);
    assert!((tcp_of(&done)[2] - 0.2458).abs() < 1e-3, "arrived: {done}");
    assert_eq!(done["ticks"]["saturated"].as_u64(), Some(0), "never rushed: {done}");
    assert_eq!(sim.stop(), Some(0));
    assert_eq!(daemon.stop(), Some(0));
    // The plant's own record of the TCP: its speed peaks at approach_speed (0.05 m/s).
    let csv = Csv::read(&trace);
    let (time, x, y, z) = (csv.col("sim_time_s"), csv.col("tcp_x_m"), csv.col("tcp_y_m"), csv.col("tcp_z_m"));
    let peak = csv
        .rows
        .windows(2)
        .map(|w| {
            let d = ((w[1][x] - w[0][x]).powi(2) + (w[1][y] - w[0][y]).powi(2) + (w[1][z] - w[0][z]).powi(2)).sqrt();
            d / (w[1][time] - w[0][time])
        })
        .fold(0.0, f64::max);
    assert!((peak - 0.05).abs() <= 0.005, "peak TCP speed {peak} m/s against approach_speed 0.05 m/s");
    eprintln!("far point: peak TCP speed {peak:.4} m/s (approach_speed 0.05)");
}

#[test]
fn a_fresh_machine_prints_only_the_error_it_means() {
    // No iceoryx2 config anywhere iceoryx2 0.10 looks (`config/iceoryx2.toml` under the
    // working directory, the user's config directory, /etc/iceoryx2): a fresh HOME and
    // XDG_CONFIG_HOME, and a working directory of its own.
    let home = std::env::temp_dir().join(format!("tactus-fresh-home-{}", std::process::id()));
    std::fs::create_dir_all(home.join(".config")).expect("home");
    if std::path::Path::new("/etc/iceoryx2/iceoryx2.toml").exists() {
        eprintln!(
            "skipped: this machine has a system iceoryx2 config (/etc/iceoryx2/iceoryx2.toml), so it is not fresh"
        );
        return;
    }
    let inst = instance("nobody-fresh");
    let out = std::process::Command::new(bin_dir().join("tactus"))
        .current_dir(&home)
        .env("HOME", &home)
        .env("XDG_CONFIG_HOME", home.join(".config"))
        .env_remove("IOX2_LOG_LEVEL")
        .env_remove("RUST_LOG")
        .args(["--instance", &inst, "status"])
        .output()
        .expect("run tactus");
    assert_eq!(out.status.code(), Some(5));
    assert_eq!(
        String::from_utf8_lossy(&out.stderr),
        format!(
            "error: no tactusd serves instance `{inst}`: none is running there (start one with `tactusd --config FILE --instance {inst}`)\n"
        )
    );
    assert!(out.stdout.is_empty());
    let _ = std::fs::remove_dir_all(&home);
}

/// The shipped tactus-sim is built without the MuJoCo engine: asked for it, it names the
/// engine and the way to build it, and exits 1 without publishing a state.
#[test]
fn a_build_without_the_engine_refuses_it_by_name() {
    let out = std::process::Command::new(tactus_system_tests::bin_dir().join("tactus-sim"))
        .current_dir(tactus_system_tests::root())
        .args([
            "--config",
            "configs/iiwa7.toml",
            "--instance",
            &tactus_system_tests::instance("no-engine"),
            "--engine",
            "mujoco",
        ])
        .output()
        .expect("run tactus-sim");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("engine mujoco: this tactus-sim was built without it"), "{err}");
    assert!(err.contains("--features mujoco"), "{err}");
}
