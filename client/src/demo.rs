//! `tactus demo`: the whole stack in one command.
//!
//! Starts `tactus-sim` and `tactusd` as child processes on a fresh instance, runs the iiwa
//! circle scenario with a live progress line, prints a summary, and shuts both down with
//! SIGTERM, also on Ctrl-C.

use crate::ctl::{follow, RunFigures};
use crate::exit;
use crate::link::Link;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tactus_core::controller::Variant;

/// A child with the file its stderr goes to.
struct Running {
    name: String,
    child: Child,
    log: PathBuf,
}

struct Children(Vec<Running>);

impl Children {
    /// The first child that has exited, with its status and the end of its log; it leaves
    /// the list.
    fn exited(&mut self) -> Option<String> {
        let i = self.0.iter_mut().position(|r| matches!(r.child.try_wait(), Ok(Some(_))))?;
        // Reported here, so shutdown does not report it again.
        let mut r = self.0.remove(i);
        let status = r.child.wait().ok()?;
        Some(format!("{} exited ({status}); its log {}:\n{}", r.name, r.log.display(), log_tail(&r.log)))
    }

    /// SIGTERM every child, then wait up to 5 s each (SIGKILL after).
    fn shutdown(&mut self) {
        for r in &self.0 {
            // SAFETY: kill(2) on our own child's pid.
            unsafe { libc::kill(r.child.id() as libc::pid_t, libc::SIGTERM) };
        }
        for Running { name, child: c, log } in &mut self.0 {
            let start = Instant::now();
            loop {
                match c.try_wait() {
                    Ok(Some(status)) => {
                        if !status.success() {
                            eprintln!("{name} exited with {status}; its log {}:\n{}", log.display(), log_tail(log));
                        }
                        break;
                    }
                    Ok(None) if start.elapsed() < Duration::from_secs(5) => {
                        std::thread::sleep(Duration::from_millis(20))
                    }
                    _ => {
                        eprintln!("{name} did not stop on SIGTERM: killing it");
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
        self.0.clear();
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn sibling(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_else(|_| PathBuf::from(name));
    exe.parent().map(|d| d.join(name)).unwrap_or_else(|| PathBuf::from(name))
}

/// The last lines of a log file (empty when unreadable).
fn log_tail(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(8)..].join("\n")
}

/// Starts `name` beside this executable; its stderr goes to `<tmp>/<instance>-<name>.log`
/// (the progress line owns the terminal), named again if it fails.
fn spawn(children: &mut Children, name: &str, instance: &str, args: &[&str]) -> Result<(), String> {
    let log = std::env::temp_dir().join(format!("tactus-{instance}-{name}.log"));
    let file = std::fs::File::create(&log).map_err(|e| format!("cannot create {}: {e}", log.display()))?;
    let child = Command::new(sibling(name))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(file)
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", sibling(name).display()))?;
    children.0.push(Running { name: name.to_owned(), child, log });
    Ok(())
}

/// Runs the demo; `config` is the robot config, `scenario` the scenario file.
pub fn run(config: &Path, scenario_file: &Path, instance: &str, json: bool) -> u8 {
    tactus_core::bus::install_termination_handlers();
    let scenario = match tactus_plant::scenario::Scenario::load(scenario_file) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::CONFIG;
        }
    };
    let instance = instance.to_owned();
    let mut children = Children(Vec::new());
    let cfg = config.to_string_lossy().into_owned();
    for (name, args) in [
        ("tactus-sim", vec!["--config", cfg.as_str(), "--instance", instance.as_str()]),
        ("tactusd", vec!["--config", cfg.as_str(), "--instance", instance.as_str()]),
    ] {
        if let Err(e) = spawn(&mut children, name, &instance, &args) {
            eprintln!("error: {e}");
            return exit::UNREACHABLE;
        }
    }
    let link = match Link::open(&instance) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::UNREACHABLE;
        }
    };
    // Wait until the daemon sees the plant.
    let start = Instant::now();
    loop {
        if tactus_core::bus::termination_requested() {
            return exit::INTERRUPTED;
        }
        if let Ok(t) = link.status() {
            if t.state_seq > 0 {
                break;
            }
        }
        if let Some(why) = children.exited() {
            eprintln!("error: {why}");
            return exit::UNREACHABLE;
        }
        if start.elapsed() > Duration::from_secs(15) {
            eprintln!("error: tactusd and tactus-sim did not connect within 15 s");
            return exit::UNREACHABLE;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    if !json {
        eprintln!("demo: {} on instance {instance} ({} s, real time)", scenario.description, scenario.duration);
    }
    let figures = match follow(&link, &scenario.setpoint, scenario.duration, scenario.settle, !json) {
        Ok(f) => f,
        Err(code) => {
            children.shutdown();
            if code == exit::INTERRUPTED {
                eprintln!("\ninterrupted: tactus-sim and tactusd stopped");
            }
            return code;
        }
    };
    children.shutdown();
    summary(&scenario, &figures, json)
}

fn summary(scenario: &tactus_plant::scenario::Scenario, f: &RunFigures, json: bool) -> u8 {
    // The baseline: the same scenario without optimisation, run in-process.
    let baseline = tactus_plant::scenario::run(scenario, Variant::Noopt).map(|r| r.metrics.j_tau).ok();
    let reduction = baseline.map(|b| 1.0 - f.j_tau / b);
    let last = f.last.unwrap_or_else(tactus_core::messages::Telemetry::empty);
    let us = |ns: u64| ns as f64 / 1e3;
    let misses = last.late + last.missing;
    if json {
        println!(
            "{}",
            serde_json::json!({
                "max_pos_err_m": f.max_pos_err_m,
                "max_force_err_n": f.max_force_err_n,
                "max_ori_err_rad": f.max_ori_err_rad,
                "tau_reduction": reduction,
                "j_tau": f.j_tau,
                "j_tau_noopt": baseline,
                "rtt_us": { "p50": us(last.rtt_p50_ns), "p99": us(last.rtt_p99_ns), "max": us(last.rtt_max_ns) },
                "misses": misses,
                "host_stalls": last.host_stalls,
                "rt_wake_stalls": last.rt_wake_stalls,
                "rt_allocations": last.rt_allocations,
            })
        );
    } else {
        println!("summary ({}; errors after {} s):", scenario.name, scenario.settle);
        println!("  max position error     {:.2e} m", f.max_pos_err_m);
        println!("  max force error        {:.3} N", f.max_force_err_n);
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
