//! `tactus soak`: run the stack for a while under a moving set-point and report how the
//! real-time loop held up, against what this host allows.
//!
//! Starts `tactus-sim` (asked for a latency report at exit) and `tactusd` as children,
//! sends a scenario's set-point and follows it for `--duration` seconds, then stops both and
//! combines the plant's round-trip distribution with the daemon's own counters. Meanwhile a
//! timer-only thread at the plant's priority and place measures the host's own wake-up
//! lateness (`host_late_share`). Then, back to back, the same plant runs against `tactusd
//! --echo`, which answers each state with a zero command through the same iceoryx2 path
//! without the controller: its round trip is the floor (`floor_rtt_us`), and the report
//! gives the overhead over it. `--load N` runs N CPU hogs throughout. The soak passes when
//! the real-time thread allocated nothing, blocked only in its wait, every missed command
//! is explained by a measured stall of the daemon or, in the run the timer probe watched, of
//! the host (a probe wake-up more than a period late; the plant's own stalls are counted
//! apart), and the daemon ends running without a fault.

use crate::ctl::follow;
use crate::exit;
use crate::stack::Children;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tactus_bus::link::Link;
use tactus_bus::realtime::{LatenessProbe, ProbeReport};
use tactus_core::config::placement::CpuPlacement;
use tactus_core::wire::messages::{Fault, Mode, Telemetry};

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
    /// Both children unplaced (`--cpus any`) instead of their configs' placement.
    pub unplaced: bool,
    /// CPU hogs to run meanwhile.
    pub load: usize,
    /// Length of the echo-floor run, s (`None`: the duration, at most 30 s; 0: none).
    pub floor_duration: Option<f64>,
    /// Request clients beside the loop in a third run (`--clients N`, with N/2 telemetry
    /// subscribers; 0: no such run).
    pub clients: usize,
    /// Also run the stack with `tactus view` serving a connected protocol client and
    /// `tactus record` writing every tick (`--view`).
    pub view: bool,
}

/// The run with the view and a recorder: the daemon's last status and what they got.
struct ViewRun {
    last: Telemetry,
    watchers: crate::watchers::WatchReport,
}

/// The run with clients: the daemon's last status, what the crowd saw, and how many
/// set-points the daemon accepted and `tactus-rt` took meanwhile.
struct CrowdRun {
    last: Telemetry,
    crowd: crate::crowd::CrowdReport,
    accepted: u64,
    taken: u64,
}

/// The plant's loop as the config places it: `[sim] rate_hz`, `priority`, `cpus` (the
/// probe runs at that priority and place). Read leniently: tactus-sim itself validates.
#[derive(Debug, serde::Deserialize)]
struct SimPlace {
    #[serde(default = "default_rate")]
    rate_hz: f64,
    #[serde(default = "default_priority")]
    priority: i32,
    #[serde(default)]
    cpus: CpuPlacement,
}

fn default_rate() -> f64 {
    100.0
}
fn default_priority() -> i32 {
    tactus_core::config::placement::DEFAULT_SIM_PRIORITY
}

fn sim_place(config: &Path) -> Result<SimPlace, String> {
    let file = tactus_core::config::file::ConfigFile::read(config).map_err(|e| e.to_string())?;
    match file.table.get("sim") {
        Some(v) => v.clone().try_into().map_err(|e| format!("{}: [sim]: {e}", config.display())),
        None => Err(format!("{}: has no [sim] section", config.display())),
    }
}

/// N threads that spin until dropped: "loaded" in one flag.
struct Load {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Load {
    fn start(n: usize) -> Load {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..n)
            .filter_map(|i| {
                let stop = stop.clone();
                std::thread::Builder::new()
                    .name(format!("soak-load-{i}"))
                    .spawn(move || {
                        let mut x = 0u64;
                        while !stop.load(Ordering::Relaxed) {
                            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                        }
                    })
                    .ok()
            })
            .collect();
        Load { stop, threads }
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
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
    if a.load > 64 {
        eprintln!("error: --load {}: at most 64 hogs", a.load);
        return exit::BAD_VALUE;
    }
    // The soak's own link and the children take some of the request service's clients.
    let max_clients = tactus_bus::MAX_CLIENTS - 4;
    if a.clients > max_clients {
        eprintln!(
            "error: --clients {}: at most {max_clients} (the request service serves {} clients at once)",
            a.clients,
            tactus_bus::MAX_CLIENTS
        );
        return exit::BAD_VALUE;
    }
    let floor_s = a.floor_duration.unwrap_or(a.duration.min(30.0));
    if !(floor_s.is_finite() && (0.0..=1e6).contains(&floor_s)) {
        eprintln!("error: --floor-duration {floor_s}: must lie in [0, 1e6] s");
        return exit::BAD_VALUE;
    }
    let scenario = match tactus_core::config::scenario::Scenario::load(a.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::CONFIG;
        }
    };
    let place = match sim_place(a.config) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::CONFIG;
        }
    };
    let rate = a.rate.unwrap_or(place.rate_hz);
    let _load = Load::start(a.load);
    if !a.json {
        let placed = if a.unplaced { "unplaced".to_owned() } else { format!("plant cpus = {}", place.cpus) };
        eprintln!(
            "soak: {} on instance {} for {} s ({placed}, load {}), then the echo floor for {floor_s} s",
            scenario.description, a.instance, a.duration, a.load
        );
    }
    let probe_place = if a.unplaced { CpuPlacement::Any } else { place.cpus.clone() };
    let probe = match LatenessProbe::start((1e9 / rate) as u64, place.priority, probe_place) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::UNREACHABLE;
        }
    };
    let settle = scenario.settle.min(a.duration);
    let real = run_stack(a, a.instance, &[], |link| {
        let figures = follow(link, &scenario.setpoint, a.duration, settle, !a.json)?;
        Ok(link.status().ok().or(figures.last).unwrap_or_else(Telemetry::empty))
    });
    let host = probe.finish();
    let (plant, last) = match real {
        Ok(r) => r,
        Err(code) => return code,
    };
    let crowded = if a.clients > 0 {
        let instance = format!("{}-cr", &a.instance[..a.instance.len().min(37)]);
        let newtons = scenario.setpoint.force.peak();
        let run = run_stack(a, &instance, &[], |link| {
            let before = link.status().map_err(|e| {
                eprintln!("error: {e}");
                exit::UNREACHABLE
            })?;
            // The crowd comes once the set-point runs (follow sends it, then watches).
            let crowd = std::cell::RefCell::new(None);
            let figures = crate::ctl::follow_then(link, &scenario.setpoint, a.duration, settle, !a.json, || {
                *crowd.borrow_mut() = Some(crate::crowd::Crowd::start(&instance, a.clients, a.clients / 2, newtons));
            })?;
            let crowd = crowd.into_inner().map(crate::crowd::Crowd::finish).unwrap_or_default();
            let last = link.status().ok().or(figures.last).unwrap_or_else(Telemetry::empty);
            // The soak's own move is one of the set-points accepted and taken.
            let (accepted, taken) =
                (last.accepted - before.accepted - 1, last.generation.saturating_sub(before.generation + 1));
            Ok(CrowdRun { last, crowd, accepted, taken })
        });
        match run {
            Ok(r) => Some(r),
            Err(code) => return code,
        }
    } else {
        None
    };
    let viewed = if a.view {
        let instance = format!("{}-vw", &a.instance[..a.instance.len().min(37)]);
        let run = run_stack(a, &instance, &[], |link| {
            // The view and the recorder come once the set-point runs.
            let watchers = std::cell::RefCell::new(None);
            let figures = crate::ctl::follow_then(link, &scenario.setpoint, a.duration, settle, !a.json, || {
                *watchers.borrow_mut() = Some(crate::watchers::Watchers::start(&instance));
            })?;
            let watchers = match watchers.into_inner() {
                Some(Ok(w)) => w.finish(),
                Some(Err(e)) => crate::watchers::WatchReport::failed(e),
                None => crate::watchers::WatchReport::failed("the set-point never ran".into()),
            };
            let last = link.status().ok().or(figures.last).unwrap_or_else(Telemetry::empty);
            Ok(ViewRun { last, watchers })
        });
        match run {
            Ok(r) => Some(r),
            Err(code) => return code,
        }
    } else {
        None
    };
    let floor = if floor_s > 0.0 {
        // Its own instance (names are at most 40 characters: the user's, shortened).
        let instance = format!("{}-fl", &a.instance[..a.instance.len().min(37)]);
        match run_stack(a, &instance, &["--echo"], |_| idle_for(floor_s)) {
            Ok((plant, ())) => Some(plant),
            Err(code) => return code,
        }
    } else {
        None
    };
    let mut problems = verdict(&last, host.late);
    if let Some((_, run)) = &crowded {
        problems.extend(crowd_verdict(run));
    }
    if let Some((_, run)) = &viewed {
        problems.extend(view_verdict(run));
    }
    let mut summary = summary_json(a, &plant, floor.as_ref(), &host, &last, &problems);
    if let Some((crowd_plant, run)) = &crowded {
        summary["clients"] = crowd_json(crowd_plant, run);
    }
    if let Some((view_plant, run)) = &viewed {
        summary["view"] = view_json(view_plant, run);
    }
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

/// Waits `seconds`, or until a termination request.
fn idle_for(seconds: f64) -> Result<(), u8> {
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    while Instant::now() < end {
        if tactus_bus::termination_requested() {
            return Err(exit::INTERRUPTED);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// Starts the stack on `instance` (the daemon with `daemon_args`), runs `body`, stops it
/// and returns the plant's latency report with `body`'s result.
fn run_stack<T>(
    a: &SoakArgs<'_>,
    instance: &str,
    daemon_args: &[&str],
    body: impl FnOnce(&Link) -> Result<T, u8>,
) -> Result<(serde_json::Value, T), u8> {
    let plant_report = std::env::temp_dir().join(format!("tactus-{instance}-latency.json"));
    let _ = std::fs::remove_file(&plant_report);
    let report_arg = plant_report.to_string_lossy().into_owned();
    let rate_arg = a.rate.map(|r| r.to_string());
    let mut sim_args = vec!["--latency-report", report_arg.as_str()];
    if let Some(r) = &rate_arg {
        sim_args.extend(["--rate", r.as_str()]);
    }
    let mut daemon = daemon_args.to_vec();
    if a.unplaced {
        sim_args.extend(crate::stack::UNPLACED);
        daemon.extend(crate::stack::UNPLACED);
    }
    let (mut children, link) = Children::start_stack(a.config, instance, &sim_args, &daemon)?;
    let out = match body(&link) {
        Ok(out) => out,
        Err(code) => return Err(children.stop_after(code)),
    };
    drop(link);
    children.shutdown();
    let plant: serde_json::Value = match std::fs::read_to_string(&plant_report)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: tactus-sim's latency report {}: {e}", plant_report.display());
            return Err(exit::UNREACHABLE);
        }
    };
    let _ = std::fs::remove_file(&plant_report);
    Ok((plant, out))
}

/// Why the run with clients fails the soak: its own real-time problems, and any request
/// lost, refused without a reason, applied twice, or any client that could not run.
fn crowd_verdict(run: &CrowdRun) -> Vec<String> {
    let mut problems: Vec<String> = verdict(&run.last, 0).into_iter().map(|p| format!("with clients: {p}")).collect();
    let (t, c) = (&run.crowd.tally, &run.crowd);
    if t.lost > 0 {
        problems.push(format!("with clients: {} of {} requests got no answer", t.lost, t.sent));
    }
    if t.rejected_without_reason > 0 {
        problems.push(format!("with clients: {} refusals without a reason", t.rejected_without_reason));
    }
    if run.accepted != t.accepted_setpoints {
        problems.push(format!(
            "with clients: the daemon accepted {} set-points, its clients were told {}",
            run.accepted, t.accepted_setpoints
        ));
    }
    if run.taken > run.accepted {
        problems.push(format!("with clients: tactus-rt took {} set-points of {} accepted", run.taken, run.accepted));
    }
    if c.telemetry_out_of_order > 0 {
        problems.push(format!("with clients: {} telemetry samples out of order", c.telemetry_out_of_order));
    }
    for f in &c.failures {
        problems.push(format!("with clients: a client could not run: {f}"));
    }
    problems
}

/// Why the run with the view fails the soak: its real-time problems, a recording with a
/// gap or none, a viewer that got nothing.
fn view_verdict(run: &ViewRun) -> Vec<String> {
    let mut problems: Vec<String> = verdict(&run.last, 0).into_iter().map(|p| format!("with the view: {p}")).collect();
    let w = &run.watchers;
    problems.extend(w.failures.iter().map(|f| format!("with the view: {f}")));
    if w.recorded_gaps > 0 {
        problems.push(format!("with the view: the recording misses {} ticks", w.recorded_gaps));
    }
    if run.last.trace_dropped > 0 {
        problems.push(format!("with the view: tactus-rt dropped {} trace records", run.last.trace_dropped));
    }
    if w.recorded_ticks == 0 {
        problems.push("with the view: the recording holds no tick".into());
    }
    if w.viewer.messages == 0 {
        problems.push("with the view: its client received nothing".into());
    }
    problems
}

/// The run with the view and a recorder, beside the run without them.
fn view_json(plant: &serde_json::Value, run: &ViewRun) -> serde_json::Value {
    let w = &run.watchers;
    let out = serde_json::json!({
        "recorded_ticks": w.recorded_ticks,
        "recorded_gaps": w.recorded_gaps,
        "recording_bytes": w.recording_bytes,
        "trace_dropped": run.last.trace_dropped,
        "viewer_channels": w.viewer.channels,
        "viewer_messages": w.viewer.messages,
        "viewer_bytes": w.viewer.bytes,
        "failures": w.failures,
    });
    with_run_figures(out, plant, &run.last)
}

/// `out` with the figures every extra run reports beside the first one's: the plant's
/// states, round trip and stalls, and the daemon's misses, compute and allocations.
fn with_run_figures(mut out: serde_json::Value, plant: &serde_json::Value, last: &Telemetry) -> serde_json::Value {
    let status = tactus_scope::status::status_json(last);
    for key in ["states", "answered", "rtt_us", "host_stalls"] {
        out[key] = plant[key].clone();
    }
    for key in ["misses", "late", "missing", "rt_wake_stalls", "compute_us", "rt_allocations", "true_force_n"] {
        out[key] = status[key].clone();
    }
    out
}

/// The run with clients, beside the run without them.
fn crowd_json(plant: &serde_json::Value, run: &CrowdRun) -> serde_json::Value {
    let (t, c, last) = (&run.crowd.tally, &run.crowd, &run.last);
    let out = serde_json::json!({
        "clients": c.clients,
        "subscribers": c.subscribers,
        "requests": t.sent,
        "setpoints_accepted": t.accepted_setpoints,
        "statuses": t.statuses,
        "rejected": t.rejected,
        "rejected_without_reason": t.rejected_without_reason,
        "lost": t.lost,
        "refused_by_bus": t.refused_by_bus,
        "daemon_accepted": run.accepted,
        "rt_taken": run.taken,
        "telemetry_samples": c.telemetry_samples,
        "failures": c.failures,
    });
    with_run_figures(out, plant, last)
}

/// Why the soak fails; empty when it passes. `host_stalls`: the timer probe's wake-ups more
/// than a period late during the run (0 where no probe watched): a host that froze a
/// timer-only thread at the plant's priority that long may have frozen the daemon after it
/// woke, which its own wake-stall count does not see (a soak in CI missed one command with
/// no wake stall of the daemon while the probe saw the host stall 2.2 ms).
fn verdict(t: &Telemetry, host_stalls: u64) -> Vec<String> {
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
    if misses > t.rt_wake_stalls + host_stalls {
        problems.push(format!(
            "{misses} missed commands, only {} explained by stalls of the daemon and {host_stalls} of the host",
            t.rt_wake_stalls
        ));
    }
    if Mode::from_code(t.mode) != Some(Mode::Running) || t.fault != Fault::None.code() {
        let mode = Mode::from_code(t.mode).map_or("unknown", |m| m.name());
        let fault = Fault::from_code(t.fault).and_then(Fault::label).unwrap_or("none");
        problems.push(format!("ended in mode {mode} (fault {fault}) instead of running"));
    }
    problems
}

fn summary_json(
    a: &SoakArgs<'_>,
    plant: &serde_json::Value,
    floor: Option<&serde_json::Value>,
    host: &ProbeReport,
    t: &Telemetry,
    problems: &[String],
) -> serde_json::Value {
    let path = |p: &Path| p.display().to_string();
    let us = |ns: u64| ns as f64 / 1e3;
    let states = plant["states"].as_f64().unwrap_or(0.0);
    let misses = (t.late + t.missing) as f64;
    let floor_rtt = floor.map_or(serde_json::Value::Null, |f| f["rtt_us"].clone());
    let overhead = |q: &str| match (plant["rtt_us"][q].as_f64(), floor_rtt[q].as_f64()) {
        (Some(r), Some(f)) => serde_json::json!(r - f),
        _ => serde_json::Value::Null,
    };
    let mut out = serde_json::json!({
        "config": path(a.config),
        "scenario": path(a.scenario),
        "duration_s": a.duration,
        "rate_hz": plant["rate_hz"],
        "placement": if a.unplaced { "unplaced" } else { "config" },
        "load": a.load,
        "states": plant["states"],
        "answered": plant["answered"],
        // The plant's own distribution, to p99.99, and its stall count at exit.
        "rtt_us": plant["rtt_us"],
        "host_stalls": plant["host_stalls"],
        // The same plant against `tactusd --echo`, back to back: what any answer costs here.
        "floor_rtt_us": floor_rtt,
        "floor_states": floor.map_or(serde_json::Value::Null, |f| f["states"].clone()),
        "floor_answered": floor.map_or(serde_json::Value::Null, |f| f["answered"].clone()),
        "overhead_us": { "p50": overhead("p50"), "p99": overhead("p99"), "p999": overhead("p999") },
        // A timer-only thread at the plant's priority and place, during the real run.
        "host_late_share": host.late_share(),
        "host_wakeups": host.wakeups,
        "host_lateness_us": {
            "p50": us(host.late_ns[0]), "p99": us(host.late_ns[1]), "p999": us(host.late_ns[2]), "max": us(host.late_ns[3]),
        },
        "host_probe_warnings": host.warnings,
        "miss_share": if states > 0.0 { misses / states } else { 0.0 },
        "pass": problems.is_empty(),
        "problems": problems,
    });
    // The daemon's figures as `status --json` names them, mapped in one place (ctl).
    let status = tactus_scope::status::status_json(t);
    for key in SOAK_STATUS_KEYS {
        out[key] = status[key].clone();
    }
    out
}

/// The `status --json` keys a soak report carries.
const SOAK_STATUS_KEYS: [&str; 13] = [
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
    "rt_rehearsals",
];

fn print_table(s: &serde_json::Value) {
    let f = |v: &serde_json::Value| v.as_f64().map_or("-".to_owned(), |x| format!("{x:.1}"));
    let q = |v: &serde_json::Value, keys: &[&str]| keys.iter().map(|k| f(&v[*k])).collect::<Vec<_>>().join(" / ");
    println!(
        "soak: {} s at {} Hz, {} states, {} answered; placement {}, load {}",
        s["duration_s"],
        f(&s["rate_hz"]),
        s["states"],
        s["answered"],
        s["placement"].as_str().unwrap_or("-"),
        s["load"]
    );
    println!(
        "  round trip (plant)   p50/p90/p99/p99.9/p99.99/max {} µs",
        q(&s["rtt_us"], &["p50", "p90", "p99", "p999", "p9999", "max"])
    );
    println!(
        "  echo floor (plant)   p50/p90/p99/p99.9/p99.99/max {} µs ({} states); overhead p50/p99/p99.9 {} µs",
        q(&s["floor_rtt_us"], &["p50", "p90", "p99", "p999", "p9999", "max"]),
        s["floor_states"],
        q(&s["overhead_us"], &["p50", "p99", "p999"])
    );
    println!(
        "  host (timer probe)   {:.4}% of {} wake-ups over a period late; lateness p50/p99/p99.9/max {} µs",
        100.0 * s["host_late_share"].as_f64().unwrap_or(0.0),
        s["host_wakeups"],
        q(&s["host_lateness_us"], &["p50", "p99", "p999", "max"])
    );
    println!("  wake (tactus-rt)     p50/p99/max {} µs", q(&s["wake_us"], &["p50", "p99", "max"]));
    println!("  compute (tactus-rt)  p50/p99/max {} µs", q(&s["compute_us"], &["p50", "p99", "max"]));
    println!(
        "  misses               {} (late {}, missing {}; {:.4}% of states); host stalls: plant {}, daemon {}",
        s["misses"],
        s["late"],
        s["missing"],
        100.0 * s["miss_share"].as_f64().unwrap_or(0.0),
        s["host_stalls"],
        s["rt_wake_stalls"]
    );
    println!(
        "  tactus-rt            {} allocations, {} waits, gave up the CPU {} times; {} rehearsals; {} unconverged ticks, {} states skipped",
        s["rt_allocations"], s["rt_waits"], s["rt_voluntary_switches"], s["rt_rehearsals"], s["unconverged_ticks"], s["skipped_states"]
    );
    let c = &s["clients"];
    if c.is_object() {
        println!(
            "  with {} clients + {} subscribers: round trip p50/p99/p99.9/max {} µs, misses {} (daemon stalls {}); {} requests: {} set-points accepted ({} taken), {} statuses, {} refused with a reason, {} lost; {} telemetry samples",
            c["clients"],
            c["subscribers"],
            q(&c["rtt_us"], &["p50", "p99", "p999", "max"]),
            c["misses"],
            c["rt_wake_stalls"],
            c["requests"],
            c["setpoints_accepted"],
            c["rt_taken"],
            c["statuses"],
            c["rejected"],
            c["lost"],
            c["telemetry_samples"]
        );
    }
    let v = &s["view"];
    if v.is_object() {
        println!(
            "  with the view + a recorder: round trip p50/p99/p99.9/max {} µs, misses {} (daemon stalls {}); recorded {} ticks ({} missing, {:.1} MB), the view's client got {} messages ({:.1} MB) on {} channels",
            q(&v["rtt_us"], &["p50", "p99", "p999", "max"]),
            v["misses"],
            v["rt_wake_stalls"],
            v["recorded_ticks"],
            v["recorded_gaps"],
            v["recording_bytes"].as_f64().unwrap_or(0.0) / 1e6,
            v["viewer_messages"],
            v["viewer_bytes"].as_f64().unwrap_or(0.0) / 1e6,
            v["viewer_channels"]
        );
    }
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
        assert!(verdict(&clean(), 0).is_empty(), "{:?}", verdict(&clean(), 0));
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
            let problems = verdict(&t, 0);
            assert!(problems.len() == 1 && problems[0].contains(reason), "{reason}: {problems:?}");
        }
        // Misses the daemon's own measured stalls explain do not fail a soak, nor those the
        // host's measured stalls do; one more than both does.
        let mut t = clean();
        t.late = 2;
        t.rt_wake_stalls = 5;
        assert!(verdict(&t, 0).is_empty());
        let mut t = clean();
        t.late = 3;
        t.rt_wake_stalls = 1;
        assert!(verdict(&t, 2).is_empty());
        let problems = verdict(&t, 1);
        assert!(
            problems.len() == 1 && problems[0].contains("only 1 explained by stalls of the daemon and 1 of the host"),
            "{problems:?}"
        );
    }
}
