//! `tactus-sim reproduce` as a user runs it.

use std::process::Command;

fn sim(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tactus-sim"))
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .args(args)
        .output()
        .expect("run tactus-sim");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn json_has_one_object_per_controller_with_the_documented_keys() {
    let (code, out, err) = sim(&["reproduce", "--scenario", "planar-point", "--json"]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<serde_json::Value> = out.lines().map(|l| serde_json::from_str(l).expect("json line")).collect();
    assert_eq!(rows.len(), 3);
    for key in [
        "scenario",
        "controller",
        "touch_s",
        "tau_final",
        "tau_mean",
        "j_tau",
        "max_pos_err_m",
        "max_force_err_n",
        "max_true_force_err_n",
        "peak_force_n",
        "overshoot_n",
        "touch_to_settle_s",
        "contact_losses",
        "reflexes",
        "max_ori_err_rad",
        "limit_violations",
        "worst_violation",
        "chatter",
        "tracking_ticks",
        "unconverged_ticks",
        "infeasible_ticks",
    ] {
        assert!(rows.iter().all(|r| r.get(key).is_some()), "missing {key}");
    }
    // The paper's planar point presses 10 N: the true force settles, and overshoots little.
    let rnn = &rows[0];
    assert!(rnn["touch_to_settle_s"].as_f64().is_some_and(|t| t > 0.0 && t < 2.0), "{rnn}");
    assert!(rnn["peak_force_n"].as_f64().is_some_and(|f| f > 9.0 && f < 12.0), "{rnn}");
    let names: Vec<&str> = rows.iter().filter_map(|r| r["controller"].as_str()).collect();
    assert_eq!(names, ["rnn", "noopt", "jmpi"]);
}

#[test]
fn table_names_the_paper_figures_and_plots_are_written() {
    let dir = std::env::temp_dir().join(format!("tactus-plots-{}", std::process::id()));
    let (code, out, err) = sim(&["reproduce", "--scenario", "iiwa-point", "--plots", dir.to_str().expect("utf8")]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("paper:") && out.contains("rnn") && out.contains("noopt"), "{out}");
    let png = std::fs::read(dir.join("iiwa-point.png")).expect("plot written");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(png.len() > 20_000, "a plot with content, not an empty canvas");
}

#[test]
fn unknown_scenario_is_an_error_naming_it() {
    let (code, _, err) = sim(&["reproduce", "--scenario", "nope"]);
    assert_eq!(code, 1);
    assert!(err.contains("nope"), "{err}");
}

#[test]
fn set_overrides_controller_settings_and_rejects_bad_values() {
    let (code, out, err) = sim(&[
        "reproduce",
        "--scenario",
        "iiwa-point",
        "--json",
        "--set",
        "integrator=\"euler\"",
        "--set",
        "max_iterations=1",
        "--set",
        "cold_start_iterations=0",
    ]);
    assert_eq!(code, 0, "{err}");
    let rnn: serde_json::Value = serde_json::from_str(out.lines().next().expect("a line")).expect("json");
    // The paper's reading (one explicit step per tick, r = 0.5, from a cold start) does not
    // track: it would run away (0.9 m, 430 N), and the torque reflex stops it at once.
    assert_eq!(rnn["mean_iterations"].as_f64(), Some(1.0));
    assert!(rnn["reflexes"].as_u64().is_some_and(|r| r >= 1), "{rnn}");
    assert!(rnn["tracking_ticks"].as_u64().is_some_and(|t| t < 50), "{rnn}");
    let (code, _, err) = sim(&["reproduce", "--scenario", "planar-point", "--set", "mu=nan"]);
    assert_eq!(code, 1);
    assert!(err.contains("controller.mu"), "{err}");
}

#[test]
fn output_into_a_closed_pipe_ends_quietly_without_a_panic() {
    use std::io::{BufRead, BufReader};
    use std::os::unix::process::ExitStatusExt;
    let mut child = Command::new(env!("CARGO_BIN_EXE_tactus-sim"))
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .args(["reproduce", "--json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run tactus-sim");
    // Read one line, then close the pipe, as `| head -1` does.
    let mut first = String::new();
    BufReader::new(child.stdout.take().expect("stdout")).read_line(&mut first).expect("a line");
    assert!(first.starts_with('{'), "{first}");
    let out = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "ended by the closed pipe: {:?}", out.status);
}

/// `reproduce --mcap DIR` writes each controller's run with every tick, the same file
/// every time (simulated time), whose ticks tell the figures the JSON reports.
#[test]
fn mcap_files_hold_every_tick_of_each_run_and_are_reproducible() {
    let dir = std::env::temp_dir().join(format!("tactus-mcap-{}", std::process::id()));
    let d = dir.to_str().expect("utf8");
    let (code, out, err) = sim(&["reproduce", "--scenario", "planar-point", "--json", "--mcap", d]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<serde_json::Value> = out.lines().map(|l| serde_json::from_str(l).expect("json line")).collect();
    let first = std::fs::read(dir.join("planar-point-rnn.mcap")).expect("rnn's file");
    for (row, name) in rows.iter().zip(["rnn", "noopt", "jmpi"]) {
        let file = dir.join(format!("planar-point-{name}.mcap"));
        let contents = tactus_scope::read::read_file(&file).expect("reads");
        let ticks = contents.json(tactus_scope::topics::TICK).expect("ticks decode");
        // 3 s at 1 kHz, numbered 1..=3000.
        assert_eq!(ticks.len(), 3000, "{name}");
        assert!(ticks.iter().zip(1..).all(|(t, n)| t["seq"] == n), "{name}: tick numbers");
        // The file's own true force gives the JSON's peak.
        let peak = ticks.iter().filter_map(|t| t["true_force_n"].as_f64()).fold(f64::MIN, f64::max);
        let reported = row["peak_force_n"].as_f64().expect("peak");
        assert!((peak - reported).abs() < 1e-9, "{name}: file peak {peak} vs reported {reported}");
        assert_eq!(contents.json(tactus_scope::topics::ORDER).expect("order").len(), 1);
        // The other controllers' ticks beside its own: ‖τ‖ with and without optimisation.
        for (other_row, other) in rows.iter().zip(["rnn", "noopt", "jmpi"]).filter(|(_, o)| *o != name) {
            let theirs = contents.json(&tactus_scope::topics::compare(other)).expect("compared ticks");
            assert_eq!(theirs.len(), 3000, "{name} file, {other}'s ticks");
            let last_tau = theirs.last().and_then(|t| t["tau_norm"].as_f64()).expect("tau");
            let reported = other_row["tau_final"].as_f64().expect("tau_final");
            assert!((last_tau - reported).abs() < 1e-9, "{other}: {last_tau} vs {reported}");
        }
        assert!(contents.attachments.iter().any(|(n, _, _)| n == "planar4.urdf"), "{name}");
    }
    let (code, _, err) = sim(&["reproduce", "--scenario", "planar-point", "--mcap", d]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read(dir.join("planar-point-rnn.mcap")).expect("again") == first, "the same bytes again");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn robustness_runs_cells_at_touch_phases_says_what_each_misses_and_takes_controller_overrides() {
    let args = ["robustness", "--scenario", "iiwa-point", "--cell", "rigid", "--phases", "2", "--json"];
    let (code, out, err) = sim(&args);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<serde_json::Value> = out.lines().map(|l| serde_json::from_str(l).expect("json line")).collect();
    let cells: Vec<&str> = rows.iter().map(|r| r["cell"].as_str().expect("cell")).collect();
    assert_eq!(cells, ["rigid @0/2", "rigid @1/2"]);
    // Half a period's approach deeper, the rigid table's touch presses harder (K·v·δ).
    let peaks: Vec<f64> = rows.iter().map(|r| r["peak_n"].as_f64().expect("peak")).collect();
    assert!((peaks[0] - peaks[1]).abs() > 1.0, "the phase moved the touch's force: {peaks:?}");
    for r in &rows {
        let missed = r["targets_missed"].as_array().expect("targets_missed");
        let over = r["peak_n"].as_f64().expect("peak") > 3.0 * r["force_n"].as_f64().expect("Fd");
        assert_eq!(over, missed.iter().any(|m| m.as_str().is_some_and(|m| m.contains("3×Fd"))), "{r}");
    }
    // A faster last centimetre touches sooner (and, on the rigid table, harder).
    let fast = ["robustness", "--scenario", "iiwa-point", "--cell", "rigid", "--json", "--set", "contact_speed=0.0008"];
    let (code, out, err) = sim(&fast);
    assert_eq!(code, 0, "{err}");
    let row: serde_json::Value = serde_json::from_str(out.trim()).expect("json");
    assert!(row["touch_s"].as_f64() < rows[0]["touch_s"].as_f64(), "{row}");
    assert!(row["peak_n"].as_f64() > rows[0]["peak_n"].as_f64(), "{row}");
    // The table counts the runs that meet every target.
    let (code, out, _) = sim(&["robustness", "--scenario", "planar-point", "--cell", "1e4"]);
    assert_eq!(code, 0);
    assert!(out.contains("every target met in 1 of 1 runs"), "{out}");
    // Bad input is refused by name.
    let (code, _, err) = sim(&["robustness", "--set", "no_such_key=1", "--cell", "rigid"]);
    assert_eq!(code, 1);
    assert!(err.contains("no_such_key"), "{err}");
    let (code, _, err) = sim(&["robustness", "--phases", "0"]);
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = sim(&["robustness", "--duration", "1", "--cell", "rigid"]);
    assert_eq!(code, 1);
    assert!(err.contains("--duration"), "{err}");
    // The last centimetre at the shipped 0.4 mm/s, 5 mm further than expected, touches
    // after 30 s, and within the 60 s a cell runs by default.
    let touch = |duration: &str| {
        let far = ["robustness", "--scenario", "iiwa-point", "--cell", "5 mm", "--json", "--set"];
        let args = [&far[..], &["contact_speed=0.0004", "--duration", duration]].concat();
        let (code, out, err) = sim(&args);
        assert_eq!(code, 0, "{err}");
        let row: serde_json::Value = serde_json::from_str(out.trim()).expect("json");
        row["touch_s"].as_f64()
    };
    assert_eq!(touch("30"), None);
    assert!(touch("60").is_some_and(|t| t > 30.0 && t < 58.0), "touched in the longer run");
}
