//! `tactus soak`: run the stack for a while under a moving set-point and report how the
//! real-time loop held up.
//!
//! Starts `tactus-sim` (asked for a latency report at exit) and `tactusd` as children,
//! sends a scenario's set-point and follows it for `--duration` seconds, then stops both and
//! combines the plant's round-trip distribution with the daemon's own counters. The soak
//! passes when the real-time thread allocated nothing, blocked only in its wait, every
//! missed command is explained by a measured stall of the daemon (the plant's own stalls
//! are counted apart), and the daemon ends running without a fault.

use crate::ctl::follow;
use crate::exit;
use crate::stack::Children;
use std::path::Path;
use tactus_core::messages::{Fault, Mode, Telemetry};

/// What to soak.
#[derive(Debug)]
pub struct SoakArgs<'a> {
    /// Robot config of both processes.
    pub config: &'a Path,
    /// Scenario whose set-point runs (periodic paths keep going past their duration).
    pub scenario: &'a Path,
    /// Instance name.
    pub instance: &'a str,
    /// Length, s.
    pub duration: f64,
    /// Plant rate, Hz (the config's when `None`).
    pub rate: Option<f64>,
    /// Print one JSON object instead of the table.
    pub json: bool,
    /// Also write the JSON object here.
    pub report: Option<&'a Path>,
}

/// Runs the soak; exit code 0 when it passes, [`exit::SOAK_FAILED`] when it does not.
pub fn run(a: &SoakArgs<'_>) -> u8 {
    tactus_bus::install_termination_handlers();
    if !(a.duration.is_finite() && a.duration > 0.0 && a.duration <= 1e6) {
        eprintln!("error: --duration {}: must lie in (0, 1e6] s", a.duration);
        return exit::BAD_VALUE;
    }
    if let Some(r) = a.rate {
        if !(r.is_finite() && (1.0..=10_000.0).contains(&r)) {
            eprintln!("error: --rate {r}: must lie in [1, 10000] Hz");
            return exit::BAD_VALUE;
        }
    }
    let scenario = match tactus_core::scenario::Scenario::load(a.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::CONFIG;
        }
    };
    let plant_report = std::env::temp_dir().join(format!("tactus-{}-latency.json", a.instance));
    let _ = std::fs::remove_file(&plant_report);
    let report_arg = plant_report.to_string_lossy().into_owned();
    let rate_arg = a.rate.map(|r| r.to_string());
    let mut sim_args = vec!["--latency-report", report_arg.as_str()];
    if let Some(r) = &rate_arg {
        sim_args.extend(["--rate", r.as_str()]);
    }
    let (mut children, link) = match Children::start_stack(a.config, a.instance, &sim_args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if !a.json {
        eprintln!("soak: {} on instance {} for {} s", scenario.description, a.instance, a.duration);
    }
    let settle = scenario.settle.min(a.duration);
    let figures = match follow(&link, &scenario.setpoint, a.duration, settle, !a.json) {
        Ok(f) => f,
        Err(code) => return children.stop_after(code),
    };
    let last = link.status().ok().or(figures.last).unwrap_or_else(Telemetry::empty);
    children.shutdown();
    let plant: serde_json::Value = match std::fs::read_to_string(&plant_report)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: tactus-sim's latency report {}: {e}", plant_report.display());
            return exit::UNREACHABLE;
        }
    };
    let _ = std::fs::remove_file(&plant_report);
    let problems = verdict(&last);
    let summary = summary_json(a, &plant, &last, &problems);
    if let Some(path) = a.report {
        if let Err(e) = std::fs::write(path, format!("{summary}\n")) {
            eprintln!("error: cannot write {}: {e}", path.display());
            return exit::CONFIG;
        }
    }
    if a.json {
        println!("{summary}");
    } else {
        print_table(&summary);
    }
    if problems.is_empty() {
        exit::OK
    } else {
        exit::SOAK_FAILED
    }
}

/// Why the soak fails; empty when it passes.
fn verdict(t: &Telemetry) -> Vec<String> {
    let mut problems = Vec::new();
    if t.rt_allocations > 0 {
        problems.push(format!("the real-time thread allocated {} times", t.rt_allocations));
    }
    if t.rt_voluntary_switches > t.rt_waits {
        problems.push(format!(
            "tactus-rt gave up the CPU {} times in {} waits: it blocked outside its wait",
            t.rt_voluntary_switches, t.rt_waits
        ));
    }
    let misses = t.late + t.missing;
    if misses > t.rt_wake_stalls {
        problems.push(format!("{misses} missed commands, only {} explained by stalls of the daemon", t.rt_wake_stalls));
    }
    if Mode::from_code(t.mode) != Some(Mode::Running) || t.fault != Fault::None.code() {
        let mode = Mode::from_code(t.mode).map_or("unknown", |m| m.name());
        let fault = Fault::from_code(t.fault).and_then(Fault::label).unwrap_or("none");
        problems.push(format!("ended in mode {mode} (fault {fault}) instead of running"));
    }
    problems
}

fn summary_json(a: &SoakArgs<'_>, plant: &serde_json::Value, t: &Telemetry, problems: &[String]) -> serde_json::Value {
    let path = |p: &Path| p.display().to_string();
    let mut out = serde_json::json!({
        "config": path(a.config),
        "scenario": path(a.scenario),
        "duration_s": a.duration,
        "rate_hz": plant["rate_hz"],
        "states": plant["states"],
        "answered": plant["answered"],
        // The plant's own distribution, to p99.99, and its stall count at exit.
        "rtt_us": plant["rtt_us"],
        "host_stalls": plant["host_stalls"],
        "pass": problems.is_empty(),
        "problems": problems,
    });
    // The daemon's figures as `status --json` names them, mapped in one place (ctl).
    let status = crate::ctl::status_json(t);
    for key in SOAK_STATUS_KEYS {
        out[key] = status[key].clone();
    }
    out
}

/// The `status --json` keys a soak report carries.
const SOAK_STATUS_KEYS: [&str; 12] = [
    "wake_us",
    "compute_us",
    "misses",
    "late",
    "missing",
    "rt_wake_stalls",
    "skipped_states",
    "unconverged_ticks",
    "guard_interventions",
    "rt_allocations",
    "rt_waits",
    "rt_voluntary_switches",
];

fn print_table(s: &serde_json::Value) {
    let f = |v: &serde_json::Value| v.as_f64().map_or("-".to_owned(), |x| format!("{x:.1}"));
    let q = |v: &serde_json::Value, keys: &[&str]| keys.iter().map(|k| f(&v[*k])).collect::<Vec<_>>().join(" / ");
    println!(
        "soak: {} s at {} Hz, {} states, {} answered",
        s["duration_s"],
        f(&s["rate_hz"]),
        s["states"],
        s["answered"]
    );
    println!(
        "  round trip (plant)   p50/p90/p99/p99.9/p99.99/max {} µs",
        q(&s["rtt_us"], &["p50", "p90", "p99", "p999", "p9999", "max"])
    );
    println!("  wake (tactus-rt)     p50/p99/max {} µs", q(&s["wake_us"], &["p50", "p99", "max"]));
    println!("  compute (tactus-rt)  p50/p99/max {} µs", q(&s["compute_us"], &["p50", "p99", "max"]));
    println!(
        "  misses               {} (late {}, missing {}); host stalls: plant {}, daemon {}",
        s["misses"], s["late"], s["missing"], s["host_stalls"], s["rt_wake_stalls"]
    );
    println!(
        "  tactus-rt            {} allocations, {} waits, gave up the CPU {} times; {} unconverged ticks, {} states skipped",
        s["rt_allocations"], s["rt_waits"], s["rt_voluntary_switches"], s["unconverged_ticks"], s["skipped_states"]
    );
    match s["problems"].as_array() {
        Some(p) if !p.is_empty() => {
            println!("  FAIL");
            for x in p {
                println!("    - {}", x.as_str().unwrap_or_default());
            }
        }
        _ => println!("  pass"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clean() -> Telemetry {
        let mut t = Telemetry::empty();
        t.mode = Mode::Running.code();
        t.rt_waits = 1000;
        t.rt_voluntary_switches = 990;
        t
    }

    #[test]
    fn a_clean_run_passes_and_each_real_time_problem_fails_it_with_its_reason() {
        assert!(verdict(&clean()).is_empty(), "{:?}", verdict(&clean()));
        type Spoil = fn(&mut Telemetry);
        let cases: [(Spoil, &str); 5] = [
            (|t| t.rt_allocations = 3, "allocated 3 times"),
            (|t| t.rt_voluntary_switches = 1001, "blocked outside its wait"),
            (
                |t| {
                    t.late = 2;
                    t.missing = 1;
                    t.rt_wake_stalls = 2
                },
                "3 missed commands, only 2 explained",
            ),
            (
                |t| {
                    t.mode = Mode::Fault.code();
                    t.fault = Fault::PlantSilent.code()
                },
                "fault plant-silent",
            ),
            (|t| t.mode = Mode::Idle.code(), "mode idle"),
        ];
        for (spoil, reason) in cases {
            let mut t = clean();
            spoil(&mut t);
            let problems = verdict(&t);
            assert!(problems.len() == 1 && problems[0].contains(reason), "{reason}: {problems:?}");
        }
        // Misses the daemon's own measured stalls explain do not fail a soak.
        let mut t = clean();
        t.late = 2;
        t.rt_wake_stalls = 5;
        assert!(verdict(&t).is_empty());
    }
}
