//! `tactus demo`: the whole stack in one command.
//!
//! Starts `tactus-sim` and `tactusd` as child processes on a fresh instance, runs the iiwa
//! circle scenario with a live progress line, prints a summary, and shuts both down with
//! SIGTERM, also on Ctrl-C.

use crate::ctl::{follow, us, RunFigures};
use crate::exit;
use crate::stack::Children;
use std::path::Path;
use tactus_core::control::controller::Variant;

/// Runs the demo; `config` is the robot config, `scenario` the scenario file.
/// `unplaced` leaves both children's real-time loops where the scheduler puts them;
/// `engine` is tactus-sim's `--engine`.
pub fn run(
    config: &Path,
    scenario_file: Option<&Path>,
    instance: &str,
    json: bool,
    unplaced: bool,
    engine: Option<&str>,
) -> u8 {
    tactus_bus::install_termination_handlers();
    let default_file;
    let scenario_file = match scenario_file {
        Some(f) => f,
        None => match default_scenario(config) {
            Ok(f) => {
                default_file = f;
                default_file.as_path()
            }
            Err(e) => {
                eprintln!("error: {e}");
                return exit::CONFIG;
            }
        },
    };
    let scenario = match tactus_core::config::scenario::Scenario::load(scenario_file) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::CONFIG;
        }
    };
    // The scenario's set-points are for its robot: another arm would be sent them.
    if !same_file(&scenario.robot.path, config) {
        eprintln!(
            "error: scenario {} is for robot config {}, not {}: give --scenario for this robot",
            scenario_file.display(),
            scenario.robot.path.display(),
            config.display()
        );
        return exit::CONFIG;
    }
    let placement: &[&str] = if unplaced { &crate::stack::UNPLACED } else { &[] };
    let mut sim_args = placement.to_vec();
    if let Some(e) = engine {
        sim_args.extend_from_slice(&["--engine", e]);
    }
    let (mut children, link) = match Children::start_stack(config, instance, &sim_args, placement) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if !json {
        let on = engine.map(|e| format!(", plant on engine {e}")).unwrap_or_default();
        eprintln!("demo: {} on instance {instance} ({} s, real time{on})", scenario.description, scenario.duration);
    }
    let figures = match follow(&link, &scenario.setpoint, scenario.duration, scenario.settle, !json) {
        Ok(f) => f,
        Err(code) => return children.stop_after(code),
    };
    children.shutdown();
    let baseline = noopt_baseline(scenario_file);
    summary(&scenario, &figures, baseline, json)
}

/// The circle of the config's robot: `<config's dir>/scenarios/<robot>-circle.toml`, where
/// the iiwa 7's (the paper's arm) is `iiwa-circle`.
fn default_scenario(config: &Path) -> Result<std::path::PathBuf, String> {
    let stem = config.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
    let name = if stem == "iiwa7" { "iiwa".to_owned() } else { stem.to_owned() };
    let file = config.parent().unwrap_or(Path::new(".")).join("scenarios").join(format!("{name}-circle.toml"));
    if file.exists() {
        Ok(file)
    } else {
        Err(format!("no circle scenario for {} ({} does not exist): give --scenario", config.display(), file.display()))
    }
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

/// Jτ of the same scenario without optimisation, from the plant simulator's deterministic
/// reproduction (`tactus-sim reproduce --scenario FILE --json`, a real process: this client
/// links no simulation). `None`, said on stderr, when it cannot be had.
fn noopt_baseline(scenario_file: &Path) -> Option<f64> {
    let out = std::process::Command::new(crate::stack::sibling("tactus-sim"))
        .arg("reproduce")
        .arg("--scenario")
        .arg(scenario_file)
        .arg("--json")
        .stdin(std::process::Stdio::null())
        .output();
    let out = match out {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            eprintln!("no baseline: tactus-sim reproduce failed: {}", String::from_utf8_lossy(&o.stderr).trim());
            return None;
        }
        Err(e) => {
            eprintln!("no baseline: cannot run tactus-sim reproduce: {e}");
            return None;
        }
    };
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find(|v| v["controller"] == Variant::Noopt.name())
        .and_then(|v| v["j_tau"].as_f64())
}

fn summary(
    scenario: &tactus_core::config::scenario::Scenario,
    f: &RunFigures,
    baseline: Option<f64>,
    json: bool,
) -> u8 {
    let reduction = baseline.map(|b| 1.0 - f.j_tau / b);
    let last = f.last.unwrap_or_else(tactus_core::wire::messages::Telemetry::empty);
    let misses = last.late + last.missing;
    if json {
        // The daemon's figures as `status --json` names them, mapped in one place (ctl).
        let status = tactus_scope::status::status_json(&last);
        println!(
            "{}",
            serde_json::json!({
                "max_pos_err_m": f.max_pos_err_m,
                "max_force_err_n": f.max_force_err_n,
                "max_true_force_err_n": f.max_true_force_err_n,
                "peak_true_force_n": f.peak_true_force_n,
                "max_ori_err_rad": f.max_ori_err_rad,
                "ticks": status["ticks"],
                "reflexes": status["reflexes"],
                "fault": status["fault"],
                "tau_reduction": reduction,
                "j_tau": f.j_tau,
                "j_tau_noopt": baseline,
                "rtt_us": status["rtt_us"],
                "misses": status["misses"],
                "host_stalls": status["host_stalls"],
                "rt_wake_stalls": status["rt_wake_stalls"],
                "rt_allocations": status["rt_allocations"],
            })
        );
    } else {
        println!("summary ({}; errors after {} s):", scenario.name, scenario.settle);
        println!("  max position error     {:.2e} m", f.max_pos_err_m);
        println!("  max force error        {:.3} N measured", f.max_force_err_n);
        if let (Some(e), Some(p)) = (f.max_true_force_err_n, f.peak_true_force_n) {
            println!("  true force             error {e:.3} N, peak {p:.3} N (the simulator's, at the telemetry rate)");
        }
        let controlled = last.controlled_ticks.max(1) as f64;
        println!(
            "  solver                 tracking {:.1}%, saturated {:.1}%, unconverged {:.1}%, infeasible {:.1}% of {} ticks; reflexes {}",
            100.0 * last.tracking_ticks as f64 / controlled,
            100.0 * last.saturated_ticks as f64 / controlled,
            100.0 * last.unconverged_ticks as f64 / controlled,
            100.0 * last.infeasible_ticks as f64 / controlled,
            last.controlled_ticks,
            last.reflexes
        );
        if let Some(fault) = tactus_core::wire::messages::Fault::from_code(last.fault)
            .and_then(tactus_core::wire::messages::Fault::label)
        {
            println!("  fault                  {fault}");
        }
        println!("  max orientation error  {:.2e} rad", f.max_ori_err_rad);
        match (reduction, baseline) {
            (Some(r), Some(b)) => {
                println!(
                    "  torque                 Jτ {:.2} vs {:.2} without optimisation: {:.1}% lower",
                    f.j_tau,
                    b,
                    100.0 * r
                )
            }
            _ => println!("  torque                 Jτ {:.2}", f.j_tau),
        }
        println!(
            "  round trip             p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
            us(last.rtt_p50_ns),
            us(last.rtt_p99_ns),
            us(last.rtt_max_ns)
        );
        println!("  misses                 {misses} (late {}, missing {})", last.late, last.missing);
        if last.host_stalls + last.rt_wake_stalls > 0 {
            // A VM's host can stop either process for tens of milliseconds; such periods are
            // counted apart (and explain a large round-trip maximum).
            println!(
                "  host stalls            {} plant periods, {} daemon ticks (not counted as misses)",
                last.host_stalls, last.rt_wake_stalls
            );
        }
        println!("  rt allocations         {}", last.rt_allocations);
    }
    exit::OK
}
