//! Client commands that talk to a running daemon. No control logic lives here: the
//! client builds a set-point, the daemon validates, re-bases and runs it.

use crate::exit;
use crate::model_cmd::parse_numbers;
use clap::Subcommand;
use nalgebra::Vector3;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tactus_bus::link::{Link, LinkError};
use tactus_core::control::setpoint::{ForceProfile, Path, Setpoint};
use tactus_core::wire::messages::{Fault, Mode, Phase, RequestKind, Response, TaskKind, Telemetry, TickStatus};

/// `tactus move ...`
#[derive(Debug, Subcommand)]
pub enum MoveCommand {
    /// Hold a point: the TCP goes there under the position feedback.
    Point {
        /// Target x,y,z, m (x,y for a planar arm).
        target: String,
        #[command(flatten)]
        common: MoveOptions,
    },
    /// Straight line from where the TCP is to a target, minimum-jerk timed.
    Line {
        /// Target x,y,z, m (x,y for a planar arm).
        target: String,
        /// Travel time, s.
        #[arg(long)]
        duration: f64,
        #[command(flatten)]
        common: MoveOptions,
    },
    /// Circle, starting at its point nearest the TCP.
    Circle {
        /// Centre x,y,z, m (x,y for a planar arm).
        #[arg(long, visible_alias = "center", allow_hyphen_values = true)]
        centre: String,
        /// Radius, m.
        #[arg(long)]
        radius: f64,
        /// Angular speed, rad/s.
        #[arg(long, allow_hyphen_values = true)]
        omega: f64,
        #[command(flatten)]
        common: MoveOptions,
    },
    /// Along a cylinder surface of axis z through centre; the normal follows the radius.
    Arc {
        /// Centre x,y,z, m (x,y for a planar arm).
        #[arg(long, visible_alias = "center", allow_hyphen_values = true)]
        centre: String,
        /// Radius, m.
        #[arg(long)]
        radius: f64,
        /// Start angle, rad.
        #[arg(long, allow_hyphen_values = true)]
        start: f64,
        /// End angle, rad.
        #[arg(long, allow_hyphen_values = true)]
        end: f64,
        /// Travel time, s.
        #[arg(long)]
        duration: f64,
        /// Free space is inside the cylinder (a concave surface).
        #[arg(long)]
        inside: bool,
        #[command(flatten)]
        common: MoveOptions,
    },
}

/// Options every move takes.
#[derive(Debug, clap::Args)]
pub struct MoveOptions {
    /// Pressing force, N (default: keep the current one).
    #[arg(long)]
    force: Option<f64>,
    /// Surface normal nx,ny,nz into free space (nx,ny for a planar arm) (default: keep the current one).
    #[arg(long, allow_hyphen_values = true)]
    normal: Option<String>,
    /// m: the surface lies on the path give or take this much along the normal; a guarded
    /// touch-down moves fast down to this margin, then slowly (default: unknown, slowly
    /// all the way).
    #[arg(long, value_name = "M")]
    surface_margin: Option<f64>,
}

/// A point or direction of the arm's task, from `x,y,z` (a spatial arm) or `x,y` (a planar
/// arm, whose task lies in the base's x-y plane: `x,y,0` is the same point). Anything else
/// names the option and what the arm takes; a missing z is never guessed.
fn vec3(option: &str, text: &str, arm: &Telemetry) -> Result<Vector3<f64>, String> {
    let v = parse_numbers(option, text)?;
    let robot = arm.robot_name();
    let robot = if robot.is_empty() { "the arm".to_owned() } else { format!("the {robot}") };
    let planar = TaskKind::from_code(arm.task_space) == Some(TaskKind::Planar);
    match (planar, v.len()) {
        (false, 3) => Ok(Vector3::new(v[0], v[1], v[2])),
        (true, 2) => Ok(Vector3::new(v[0], v[1], 0.0)),
        (true, 3) if v[2] == 0.0 => Ok(Vector3::new(v[0], v[1], 0.0)),
        (true, 3) => Err(format!("--{option} has z = {}; {robot}'s task is planar (the x-y plane): give x,y", v[2])),
        (false, k) => Err(format!("--{option} has {k} values; {robot}'s task is spatial: give x,y,z")),
        (true, k) => Err(format!("--{option} has {k} values; {robot}'s task is planar: give x,y")),
    }
}

/// Prints a rejection or a transport error and returns the exit code.
fn report(result: Result<Response, LinkError>, what: &str) -> u8 {
    match result {
        Ok(r) if r.accepted == 1 => {
            println!("accepted: {what}");
            exit::OK
        }
        Ok(r) => {
            eprintln!("rejected: {what}: {}", r.reason_text());
            exit::REJECTED
        }
        Err(e) => unreachable(e),
    }
}

/// Prints a transport error and returns its exit code.
fn unreachable(e: LinkError) -> u8 {
    eprintln!("error: {e}");
    exit::UNREACHABLE
}

/// The daemon's telemetry stream, or the exit code after printing why not.
fn stream(l: &Link) -> Result<tactus_bus::link::TelemetryStream, u8> {
    l.telemetry().map_err(unreachable)
}

fn link(instance: &str) -> Result<Link, u8> {
    Link::open(instance).map_err(unreachable)
}

/// The link and its telemetry stream, for the commands that follow the daemon.
fn link_and_stream(instance: &str) -> Result<(Link, tactus_bus::link::TelemetryStream), u8> {
    let l = link(instance)?;
    let s = stream(&l)?;
    Ok((l, s))
}

/// ns → µs, for printing.
pub(crate) fn us(ns: u64) -> f64 {
    ns as f64 / 1e3
}

/// Builds the set-point of a move, filling defaults from the daemon's status.
fn move_setpoint(cmd: &MoveCommand, status: &Telemetry) -> Result<Setpoint, String> {
    let common = match cmd {
        MoveCommand::Point { common, .. }
        | MoveCommand::Line { common, .. }
        | MoveCommand::Circle { common, .. }
        | MoveCommand::Arc { common, .. } => common,
    };
    let normal = match &common.normal {
        Some(t) => vec3("normal", t, status)?,
        None => {
            let n = Vector3::from(status.normal);
            if n.norm() < 0.5 {
                return Err("no active set-point to take the surface normal from: give --normal".into());
            }
            n
        }
    };
    let newtons = common.force.unwrap_or(status.target_force_n.max(0.0));
    let path = match cmd {
        MoveCommand::Point { target, .. } => Path::Hold { point: vec3("target", target, status)?.into() },
        MoveCommand::Line { target, duration, .. } => {
            Path::Line { from: status.tcp, to: vec3("target", target, status)?.into(), duration: *duration }
        }
        MoveCommand::Circle { centre, radius, omega, .. } => Path::Circle {
            centre: vec3("centre", centre, status)?.into(),
            radius: *radius,
            omega: *omega,
            phase: 0.0,
            u: [1.0, 0.0, 0.0],
            v: [0.0, 1.0, 0.0],
        },
        MoveCommand::Arc { centre, radius, start, end, duration, inside, .. } => Path::Arc {
            centre: vec3("centre", centre, status)?.into(),
            radius: *radius,
            start: *start,
            end: *end,
            duration: *duration,
            outside: !inside,
            u: [1.0, 0.0, 0.0],
            v: [0.0, 1.0, 0.0],
        },
    };
    Ok(Setpoint {
        path,
        force: ForceProfile::Constant { newtons },
        normal: normal.into(),
        start_time: 0.0,
        force_start_time: None,
        surface_margin: common.surface_margin,
    })
}

/// `tactus move ...`
pub fn move_cmd(instance: &str, cmd: MoveCommand) -> u8 {
    let l = match link(instance) {
        Ok(l) => l,
        Err(c) => return c,
    };
    let status = match l.status() {
        Ok(s) => s,
        Err(e) => return unreachable(e),
    };
    let sp = match move_setpoint(&cmd, &status) {
        Ok(sp) => sp,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::BAD_VALUE;
        }
    };
    report(l.request(RequestKind::Move, Some(&sp)), "move")
}

/// `tactus force set NEWTONS [--ramp SECONDS]`
pub fn force_set(instance: &str, newtons: f64, ramp: Option<f64>) -> u8 {
    let l = match link(instance) {
        Ok(l) => l,
        Err(c) => return c,
    };
    let force = match ramp {
        Some(duration) => ForceProfile::Ramp { from: 0.0, to: newtons, duration },
        None => ForceProfile::Constant { newtons },
    };
    report(l.request(RequestKind::Force, Some(&Setpoint::force_change(force))), "force")
}

/// `tactus hold` and `tactus stop`.
pub fn simple(instance: &str, kind: RequestKind) -> u8 {
    let l = match link(instance) {
        Ok(l) => l,
        Err(c) => return c,
    };
    report(l.request(kind, None), if kind == RequestKind::Hold { "hold" } else { "stop" })
}

/// `tactus tare`: asks for a tare and waits (up to 5 s) for it to end, done or refused.
pub fn tare(instance: &str) -> u8 {
    let l = match link(instance) {
        Ok(l) => l,
        Err(c) => return c,
    };
    let before = match l.status() {
        Ok(t) => t,
        Err(e) => return unreachable(e),
    };
    match l.request(RequestKind::Tare, None) {
        Ok(r) if r.accepted == 1 => {}
        other => return report(other, "tare"),
    }
    let deadline = Instant::now() + std::time::Duration::from_secs(5);
    while Instant::now() < deadline {
        match l.status() {
            Ok(t) if t.tares > before.tares => {
                println!("tared: bias {:.3}, {:.3}, {:.3} N removed", t.tare_bias[0], t.tare_bias[1], t.tare_bias[2]);
                return exit::OK;
            }
            Ok(t) if t.tares_refused > before.tares_refused => {
                eprintln!(
                    "tare refused: the sensor reads force in free space beyond max_free_force (loaded, or touching)"
                );
                return exit::REJECTED;
            }
            Ok(_) => std::thread::sleep(std::time::Duration::from_millis(10)),
            Err(e) => return unreachable(e),
        }
    }
    eprintln!("tare: no result within 5 s (is the plant publishing?)");
    exit::REJECTED
}

/// `part` of `whole` as a percentage for people.
fn percent(part: u64, whole: u64) -> String {
    tactus_scope::status::share(part, whole).map_or("-".into(), |x| format!("{:.1}%", 100.0 * x))
}

fn status_line(t: &Telemetry) -> String {
    let mode = Mode::from_code(t.mode).map_or("unknown", |m| m.name());
    let phase = Phase::from_code(t.phase as u32).map_or("free", Phase::name);
    format!(
        "{mode:<8} {phase:<8} K̂ {:.3e} N/m  t {:>7.2} s  pos err {:>9.2e} m  force {:>6.2} N (target {:>5.2})  ‖τ‖ {:>5.3} N·m  {} ({} steps)  rtt p50/p99/max {:.0}/{:.0}/{:.0} µs  misses {}",
        t.stiffness_n_m,
        t.time,
        t.pos_err_m,
        t.force_n,
        t.target_force_n,
        t.tau_norm,
        TickStatus::name_of(t.solver_status),
        t.iterations,
        us(t.rtt_p50_ns),
        us(t.rtt_p99_ns),
        us(t.rtt_max_ns),
        t.late + t.missing
    )
}

/// The robot link's line of `status`: None for a simulator.
fn link_line(l: &tactus_core::wire::messages::RobotLinkStatus) -> Option<String> {
    let (kind, session, quality) = l.names()?;
    Some(format!(
        "robot link: {kind} session {session}, quality {quality}; {} sessions; dropped {} (foreign {}, malformed {}, stale {}); period mismatches {}; states without force {}",
        l.sessions,
        l.dropped(),
        l.foreign,
        l.malformed,
        l.stale,
        l.period_mismatches,
        l.force_missing
    ))
}

/// `tactus status [--json]`
pub fn status(instance: &str, json: bool) -> u8 {
    let l = match link(instance) {
        Ok(l) => l,
        Err(c) => return c,
    };
    match l.status() {
        Ok(t) => {
            if json {
                println!("{}", tactus_scope::status::status_json(&t));
            } else {
                println!("{}", status_line(&t));
                if let Some(f) = Fault::from_code(t.fault).and_then(Fault::label) {
                    println!("fault: {f}");
                }
                if t.approach_remaining_m > 0.0 {
                    println!(
                        "approaching the hold point along a line at approach_speed: {:.4} m to go",
                        t.approach_remaining_m
                    );
                }
                println!(
                    "solver: of {} ticks tracking {}  saturated {}  unconverged {}  infeasible {}; last residuals {:.1e} m/s, {:.1e} rad/s, box {:.1e} rad/s, torque rate {:.1e} N·m/s; reflexes {}",
                    t.controlled_ticks,
                    percent(t.tracking_ticks, t.controlled_ticks),
                    percent(t.saturated_ticks, t.controlled_ticks),
                    percent(t.unconverged_ticks, t.controlled_ticks),
                    percent(t.infeasible_ticks, t.controlled_ticks),
                    t.residual_linear,
                    t.residual_angular,
                    t.violation_joint_rate,
                    t.violation_torque_rate,
                    t.reflexes
                );
                if let Some(line) = link_line(&t.link) {
                    println!("{line}");
                }
                if t.true_force_n.is_finite() {
                    println!(
                        "plant: true pressing force {:.3} N (the simulator's; measured {:.3} N)",
                        t.true_force_n, t.force_n
                    );
                }
                println!(
                    "latency: wake p50/p99/max {:.1}/{:.1}/{:.1} µs  compute p50/p99/max {:.1}/{:.1}/{:.1} µs",
                    us(t.wake_p50_ns),
                    us(t.wake_p99_ns),
                    us(t.wake_max_ns),
                    us(t.compute_p50_ns),
                    us(t.compute_p99_ns),
                    us(t.compute_max_ns)
                );
                println!(
                    "counters: accepted {}  rejected {}  unconverged ticks {}  skipped states {}  rt allocations {}  rt waits {} (blocked {} times, {} rehearsals)  reloads {} ({} rejected)  plant restarts {}  trace {} published, {} dropped",
                    t.accepted,
                    t.rejected,
                    t.unconverged_ticks,
                    t.skipped_states,
                    t.rt_allocations,
                    t.rt_waits,
                    t.rt_voluntary_switches,
                    t.rt_rehearsals,
                    t.config_generation,
                    t.reloads_rejected,
                    t.plant_restarts,
                    t.trace_published,
                    t.trace_dropped
                );
            }
            exit::OK
        }
        Err(e) => unreachable(e),
    }
}

/// `tactus watch [--duration S]`
pub fn watch(instance: &str, duration: Option<f64>) -> u8 {
    let (l, stream) = match link_and_stream(instance) {
        Ok(x) => x,
        Err(c) => return c,
    };
    tactus_bus::install_termination_handlers();
    let start = Instant::now();
    let mut buf = Vec::new();
    while !tactus_bus::termination_requested() && duration.is_none_or(|d| start.elapsed().as_secs_f64() < d) {
        buf.clear();
        stream.drain(&mut buf);
        if let Some(t) = buf.last() {
            print!("\r{}\x1b[K", status_line(t));
            let _ = std::io::stdout().flush();
        }
        l.wait(Duration::from_millis(100));
    }
    println!();
    exit::OK
}

/// `tactus record FILE.csv [--duration S]`: one row per telemetry sample.
pub fn record(instance: &str, file: &PathBuf, duration: Option<f64>) -> u8 {
    let (l, stream) = match link_and_stream(instance) {
        Ok(x) => x,
        Err(c) => return c,
    };
    let mut out = match std::fs::File::create(file) {
        Ok(f) => std::io::BufWriter::new(f),
        Err(e) => {
            eprintln!("error: cannot create {}: {e}", file.display());
            return exit::BAD_VALUE;
        }
    };
    let header = "time_s,mode,fault,seq,state_seq,pos_err_m,force_n,target_force_n,force_err_n,ori_err_rad,tau_norm_nm,\
tcp_x_m,tcp_y_m,tcp_z_m,target_x_m,target_y_m,target_z_m,solver_status,iterations,residual,rtt_p50_us,rtt_p99_us,rtt_max_us,late,missing,compute_us";
    if writeln!(out, "{header}").is_err() {
        eprintln!("error: cannot write {}", file.display());
        return exit::BAD_VALUE;
    }
    tactus_bus::install_termination_handlers();
    let start = Instant::now();
    let mut rows = 0u64;
    let mut buf = Vec::new();
    while !tactus_bus::termination_requested() && duration.is_none_or(|d| start.elapsed().as_secs_f64() < d) {
        buf.clear();
        stream.drain(&mut buf);
        for t in &buf {
            let mode = Mode::from_code(t.mode).map_or("unknown", |m| m.name());
            let fault = Fault::from_code(t.fault).and_then(Fault::label).unwrap_or("");
            let ok = writeln!(
                out,
                "{},{mode},{fault},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                t.time,
                t.seq,
                t.state_seq,
                t.pos_err_m,
                t.force_n,
                t.target_force_n,
                t.force_err_n,
                t.ori_err_rad,
                t.tau_norm,
                t.tcp[0],
                t.tcp[1],
                t.tcp[2],
                t.target_pos[0],
                t.target_pos[1],
                t.target_pos[2],
                TickStatus::name_of(t.solver_status),
                t.iterations,
                t.residual,
                us(t.rtt_p50_ns),
                us(t.rtt_p99_ns),
                us(t.rtt_max_ns),
                t.late,
                t.missing,
                us(t.compute_last_ns)
            )
            .is_ok();
            if !ok {
                eprintln!("error: cannot write {}", file.display());
                return exit::BAD_VALUE;
            }
            rows += 1;
        }
        l.wait(Duration::from_millis(20));
    }
    let _ = out.flush();
    eprintln!("recorded {rows} rows to {}", file.display());
    exit::OK
}

/// Summary figures of a run watched through telemetry.
#[derive(Debug, Default, Clone)]
pub struct RunFigures {
    /// Largest position error after settling, m.
    pub max_pos_err_m: f64,
    /// Largest force error after settling, as measured, N.
    pub max_force_err_n: f64,
    /// Largest force error after settling of the true force, N, when the plant reports it.
    pub max_true_force_err_n: Option<f64>,
    /// Largest true pressing force seen (at the telemetry rate), N, when reported.
    pub peak_true_force_n: Option<f64>,
    /// Largest orientation error after settling, rad.
    pub max_ori_err_rad: f64,
    /// ∫‖τ‖dt over the run, N·m·s.
    pub j_tau: f64,
    /// Telemetry samples seen.
    pub samples: usize,
    /// Last telemetry.
    pub last: Option<Telemetry>,
}

/// Sends `setpoint` and follows the run for `duration` s, printing a progress line;
/// errors count from `settle` s on. Returns the figures, or an exit code.
pub fn follow(l: &Link, setpoint: &Setpoint, duration: f64, settle: f64, progress: bool) -> Result<RunFigures, u8> {
    follow_then(l, setpoint, duration, settle, progress, || {})
}

/// [`follow`], calling `accepted` once the daemon has accepted the set-point.
pub fn follow_then(
    l: &Link,
    setpoint: &Setpoint,
    duration: f64,
    settle: f64,
    progress: bool,
    accepted: impl FnOnce(),
) -> Result<RunFigures, u8> {
    let stream = stream(l)?;
    // Count from the first sample in which the daemon runs this set-point.
    let generation_before = l.status().map(|t| t.generation).map_err(unreachable)?;
    match l.request(RequestKind::Move, Some(setpoint)) {
        Ok(r) if r.accepted == 1 => accepted(),
        Ok(r) => {
            eprintln!("rejected: {}", r.reason_text());
            return Err(exit::REJECTED);
        }
        Err(e) => return Err(unreachable(e)),
    }
    use std::io::IsTerminal;
    let tty = std::io::stderr().is_terminal();
    let mut next_print = Instant::now();
    let mut figures = RunFigures::default();
    let mut buf = Vec::new();
    let mut t0: Option<f64> = None;
    let mut last_t: Option<f64> = None;
    let wall = Instant::now();
    loop {
        if tactus_bus::termination_requested() {
            return Err(exit::INTERRUPTED);
        }
        buf.clear();
        stream.drain(&mut buf);
        for t in buf.iter().filter(|t| t.generation > generation_before) {
            let start = *t0.get_or_insert(t.time);
            let rel = t.time - start;
            if let Some(prev) = last_t {
                figures.j_tau += t.tau_norm * (t.time - prev).max(0.0);
            }
            last_t = Some(t.time);
            let truth = t.true_force_n.is_finite().then_some(t.true_force_n);
            if let Some(f) = truth {
                figures.peak_true_force_n = Some(figures.peak_true_force_n.map_or(f, |p| p.max(f)));
            }
            if rel >= settle {
                if let Some(f) = truth {
                    let e = (f - t.target_force_n).abs();
                    figures.max_true_force_err_n = Some(figures.max_true_force_err_n.map_or(e, |m| m.max(e)));
                }
                figures.max_pos_err_m = figures.max_pos_err_m.max(t.pos_err_m);
                figures.max_force_err_n = figures.max_force_err_n.max(t.force_err_n.abs());
                figures.max_ori_err_rad = figures.max_ori_err_rad.max(t.ori_err_rad);
            }
            figures.samples += 1;
            figures.last = Some(*t);
        }
        if let Some(t) = figures.last {
            let rel = t.time - t0.unwrap_or(t.time);
            if progress && Instant::now() >= next_print {
                // A live line on a terminal; one line a second into a pipe or log.
                next_print = Instant::now() + Duration::from_millis(if tty { 100 } else { 1000 });
                let (lead, tail) = if tty { ("\r", "\x1b[K") } else { ("", "\n") };
                eprint!(
                    "{lead}  t {:>6.2} / {:.0} s   pos err {:>9.2e} m   force {:>5.2} N   ‖τ‖ {:>5.3} N·m   {}{tail}",
                    rel,
                    duration,
                    t.pos_err_m,
                    t.force_n,
                    t.tau_norm,
                    TickStatus::name_of(t.solver_status)
                );
            }
            if rel >= duration {
                break;
            }
        }
        if wall.elapsed().as_secs_f64() > duration * 3.0 + 10.0 {
            eprintln!("\nerror: the run did not progress (plant time stalled)");
            return Err(exit::UNREACHABLE);
        }
        l.wait(Duration::from_millis(20));
    }
    if progress && tty {
        eprintln!();
    }
    Ok(figures)
}

/// `tactus scenario run FILE`
pub fn scenario_run(instance: &str, file: &std::path::Path, json: bool) -> u8 {
    let scenario = match tactus_core::config::scenario::Scenario::load(file) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::CONFIG;
        }
    };
    let l = match link(instance) {
        Ok(l) => l,
        Err(c) => return c,
    };
    tactus_bus::install_termination_handlers();
    eprintln!("scenario {}: {} ({} s)", scenario.name, scenario.description, scenario.duration);
    match follow(&l, &scenario.setpoint, scenario.duration, scenario.settle, !json) {
        Ok(f) => {
            let summary = serde_json::json!({
                "scenario": scenario.name,
                "max_pos_err_m": f.max_pos_err_m,
                "max_force_err_n": f.max_force_err_n,
                "max_ori_err_rad": f.max_ori_err_rad,
                "j_tau": f.j_tau,
                "samples": f.samples,
            });
            if json {
                println!("{summary}");
            } else {
                println!(
                    "{}: max errors after {} s: {:.2e} m, {:.3} N, {:.2e} rad; Jτ {:.2} N·m·s",
                    scenario.name, scenario.settle, f.max_pos_err_m, f.max_force_err_n, f.max_ori_err_rad, f.j_tau
                );
            }
            exit::OK
        }
        Err(c) => c,
    }
}
