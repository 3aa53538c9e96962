//! The robustness matrix: the daemon's controller (guarded touch-down, learned stiffness,
//! filtered and tared sensor) against plants that are wrong the ways real ones are, judged
//! by the true force and pose.
//!
//! Every cell runs a paper scenario (iiwa point and circle at 100 Hz, planar point and line
//! at 1 kHz) from 2 cm above the surface, the surface known to within 1 cm
//! (`surface_margin`), on an arm under stiff joint-position servos: one plant factor varied
//! at a time from a base of 1e4 N/m (10× the model) with no delay, noise, lag or friction.

use crate::scenario::{limit_violations, touch_to_settle, Runner, Sample};
use tactus_core::config::scenario::Scenario;
use tactus_core::config::ConfigError;
use tactus_core::control::controller::Variant;
use tactus_core::wire::messages::Mode;

/// The scenarios of the matrix.
pub const SCENARIOS: [&str; 4] = ["iiwa-point", "iiwa-circle", "planar-point", "planar-line"];

/// The plant of the base cell, as `[plant]` keys: the servos of an arm under position
/// control, the surface 2 cm below the scenario's (the path moves with it).
pub const BASE: &str = "surface_offset = -0.02\nservo_stiffness = 1e6\nservo_bandwidth = 300.0\nstiffness = 1e4\n";

/// One plant variation: its name and the `[plant]` keys over [`BASE`].
pub const CELLS: [(&str, &str); 12] = [
    ("300 N/m (0.3×)", "stiffness = 300.0"),
    ("1e3 N/m (1×)", "stiffness = 1e3"),
    ("1e4 N/m (10×)", ""),
    ("1e5 N/m (100×)", "stiffness = 1e5"),
    ("1e6 N/m (1000×)", "stiffness = 1e6"),
    ("rigid", "rigid = true"),
    ("delay 1 period", "state_delay = 1"),
    ("delay 2 periods", "state_delay = 2"),
    ("noise 0.3 N, bias 0.5 N", "force_noise = 0.3\nforce_bias = [0.0, 0.5, -0.5]\nseed = 11"),
    ("velocity lag 20 ms", "velocity_lag = 0.02"),
    ("friction 0.3", "friction = 0.3"),
    ("surface 5 mm off, tilted 3°", "surface_offset = -0.025\nsurface_tilt = [0.0523599, 0.0, 0.0]"),
];

/// The engine matrix's scenarios: (scenario, its period in s, or 0 for the file's, and
/// the name the table shows).
pub const ENGINE_SCENARIOS: [(&str, f64, &str); 4] = [
    ("iiwa-point", 0.0, "iiwa-point"),
    ("iiwa-circle", 0.0, "iiwa-circle"),
    ("iiwa-circle", 0.001, "iiwa-circle-1k"),
    ("planar-line", 0.0, "planar-line"),
];

/// The engine matrix's base plant (MuJoCo): an iiwa's joint servos (2e4 N·m/rad), a 50 g
/// tool on a 2e4 N/m spring damped at ζ = 0.1, a rigid table with friction 0.3, the
/// surface 2 cm below the scenario's.
pub const ENGINE_BASE: &str = "engine = \"mujoco\"\nsurface_offset = -0.02\nservo_stiffness = 2e4\nstiffness = 2e4\ncontact_damping = 6.32\ntool_mass = 0.05\nfriction = 0.3\n";

/// The dynamics a kinematic plant cannot have, one at a time over [`ENGINE_BASE`] (tool
/// damping c = 2ζ√(k·m)), and the kinematic matrix's sensor and surface faults on the engine.
pub const ENGINE_CELLS: [(&str, &str); 12] = [
    ("tool 2e3 N/m", "stiffness = 2e3\ncontact_damping = 0.632"),
    ("tool 2e4 N/m", ""),
    ("tool 1e5 N/m", "stiffness = 1e5\ncontact_damping = 14.1"),
    ("rigid tool (servos only)", "rigid = true"),
    ("tool damping ζ 0.7", "contact_damping = 44.3"),
    ("tool 1 kg", "tool_mass = 1.0\ncontact_damping = 28.3"),
    ("friction 0", "friction = 0.0"),
    ("friction 0.6", "friction = 0.6"),
    ("soft servos 2e3 N·m/rad", "servo_stiffness = 2e3"),
    ("delay 1 period", "state_delay = 1"),
    ("noise 0.3 N, bias 0.5 N", "force_noise = 0.3\nforce_bias = [0.0, 0.5, -0.5]\nseed = 11"),
    ("surface 5 mm off, tilted 3°", "surface_offset = -0.025\nsurface_tilt = [0.0523599, 0.0, 0.0]"),
];

/// Seconds every cell runs.
pub const DURATION: f64 = 60.0;
/// Settled figures count from this long after the first touch, s.
pub const AFTER_TOUCH: f64 = 1.5;

/// What one cell measured (true force and pose).
#[derive(Debug, Clone, serde::Serialize)]
pub struct CellFigures {
    /// Scenario.
    pub scenario: String,
    /// Plant variation (with ` @k/N` when run at phase k of N, [`matrix`]).
    pub cell: String,
    /// The commanded pressing force Fd, N.
    pub force_n: f64,
    /// First true contact, s.
    pub touch_s: Option<f64>,
    /// Contact detected by the controller (the measured force crossed `contact_force`), s;
    /// the settled figures count from 1.5 s after it.
    pub detected_s: Option<f64>,
    /// Largest true pressing force, N.
    pub peak_n: f64,
    /// Of that, above the commanded force, % of Fd.
    pub overshoot_pct: f64,
    /// Largest |F − Fd| from 1.5 s after the contact was detected, N.
    pub max_force_err_n: f64,
    /// RMS of F − Fd over the same window, N.
    pub rms_force_err_n: f64,
    /// Largest tangential position error of the true TCP over the same window, m.
    pub max_pos_err_m: f64,
    /// Mean |Δω| per tick and joint over the window, rad/s.
    pub chatter: f64,
    /// RMS of the true force's change from tick to tick over the window, N: a limit cycle
    /// shows here.
    pub force_step_rms_n: f64,
    /// The plant's engine.
    pub engine: &'static str,
    /// From the detected contact until |F − Fd| < 10% for 0.5 s, s.
    pub touch_to_settle_s: Option<f64>,
    /// The touch-down: from the last tick the TCP was 1 cm above where it first touched
    /// (along the set-point's normal) until settled (as `touch_to_settle_s`), s.
    pub descent_s: Option<f64>,
    /// Ticks × joints with an angle, rate or contact-torque limit broken.
    pub limit_violations: usize,
    /// The worst of them (joint, `angle`/`velocity`/`torque`, excess in the limit's unit, s).
    pub worst_violation: Option<crate::scenario::Violation>,
    /// Reflexes fired.
    pub reflexes: u64,
    /// Ticks in a fault.
    pub fault_ticks: usize,
    /// The learned stiffness at the end, N/m.
    pub stiffness_n_m: f64,
}

/// The scenario `name` of `dir`, set up for `cell`: the daemon's controller settings (the
/// robot config's `[controller]`), the surface margin, the matrix's duration.
pub fn scenario(dir: &std::path::Path, name: &str, cell: &str) -> Result<Scenario, ConfigError> {
    scenario_set(dir, name, cell, &toml::Table::new())
}

/// [`scenario`] with `set` over the robot config's `[controller]` keys (e.g. a slower
/// `contact_speed`).
pub fn scenario_set(dir: &std::path::Path, name: &str, cell: &str, set: &toml::Table) -> Result<Scenario, ConfigError> {
    scenario_on(dir, name, BASE, cell, set)
}

/// [`scenario_set`] over the base plant `base` (`[plant]` keys: [`BASE`] or
/// [`ENGINE_BASE`]).
pub fn scenario_on(
    dir: &std::path::Path,
    name: &str,
    base: &str,
    cell: &str,
    set: &toml::Table,
) -> Result<Scenario, ConfigError> {
    let path = dir.join(format!("{name}.toml"));
    let plain = Scenario::load(&path)?;
    let robot_text = tactus_core::config::read_text(&plain.robot.path)?;
    let robot: toml::Table = tactus_core::config::parse_toml(&plain.robot.path, &robot_text)?;
    let mut controller = robot.get("controller").and_then(|c| c.as_table()).cloned().unwrap_or_default();
    controller.extend(set.clone());
    let mut plant: toml::Table = tactus_core::config::parse_toml(&path, base)?;
    plant.extend(tactus_core::config::parse_toml::<toml::Table>(&path, cell)?);
    let mut s = Scenario::load_overridden(&path, &controller, &plant)?;
    // The path lies on the real surface, 2 cm below where the scenario's start posture has
    // the tool; where the surface is, is known to within 1 cm.
    let n = nalgebra::Vector3::from(s.setpoint.normal).normalize();
    s.setpoint.path = s.setpoint.path.shifted(-n * 0.02);
    s.setpoint.surface_margin = Some(0.01);
    s.duration = DURATION;
    // On the engine the robot's config knows its servos, as an iiwa's does its joint
    // impedance: the controller is told the plant's stiffness unless the cell says otherwise.
    if s.plant.engine == tactus_core::config::scenario::EngineKind::Mujoco {
        if !set.contains_key("servo_stiffness") {
            s.controller.servo_stiffness = s.plant.servo_stiffness;
        }
        // And its tool's load data, as a KUKA controller is given it.
        if !set.contains_key("tool_mass") {
            s.controller.tool_mass = s.plant.dynamics.tool_mass;
        }
        // Its tool's stiffness, as a compliant tool's datasheet gives it (or that it is
        // mounted rigid), and its drives' rotor inertia.
        if !set.contains_key("tool_stiffness") {
            s.controller.tool_stiffness = if s.plant.rigid { f64::INFINITY } else { s.plant.stiffness };
        }
        if !set.contains_key("joint_armature") {
            s.controller.joint_armature = s.plant.dynamics.armature;
        }
    }
    Ok(s)
}

/// Runs one cell.
pub fn run_cell(s: &Scenario, cell: &str) -> Result<CellFigures, ConfigError> {
    let mut runner = Runner::new(s, Variant::Rnn)?;
    let mut trace: Vec<Sample> = Vec::with_capacity(s.ticks());
    let mut detected = None;
    for k in 0..s.ticks() {
        trace.push(runner.tick()?);
        if detected.is_none()
            && runner.task().controller().contact().phase() == tactus_core::wire::messages::Phase::Contact
        {
            detected = Some(k);
        }
    }
    let fd = s.setpoint.force.peak();
    let touch = trace.iter().position(|x| x.true_force.norm() > 0.0);
    let peak = trace.iter().map(|x| x.true_pressing_force).fold(0.0, f64::max);
    let window: Vec<&Sample> = match detected {
        Some(i) => trace.iter().filter(|x| x.t >= trace[i].t + AFTER_TOUCH).collect(),
        None => Vec::new(),
    };
    let errs: Vec<f64> = window.iter().map(|x| x.true_pressing_force - fd).collect();
    let max_abs =
        |v: &mut dyn Iterator<Item = f64>| v.fold(0.0, |a: f64, x| if x.is_nan() { f64::NAN } else { a.max(x.abs()) });
    let n = s.robot.model.dof();
    let mut chatter = 0.0;
    let mut force_steps = 0.0;
    for w in window.windows(2) {
        chatter += (w[1].omega - w[0].omega).rows(0, n).abs().sum() / n as f64;
        force_steps += (w[1].true_pressing_force - w[0].true_pressing_force).powi(2);
    }
    let (violations, worst_violation) = limit_violations(&trace, &s.robot.limits, n);
    let settle = detected.and_then(|i| touch_to_settle(&trace, trace[i].t));
    let normal = nalgebra::Vector3::from(s.setpoint.normal).normalize();
    let descent = match (touch, detected, settle) {
        (Some(t), Some(d), Some(settled)) => {
            let at = normal.dot(&trace[t].tcp);
            let from = trace[..t].iter().rposition(|x| normal.dot(&x.tcp) - at >= 0.01).map_or(0.0, |i| trace[i].t);
            Some(trace[d].t + settled - from)
        }
        _ => None,
    };
    Ok(CellFigures {
        scenario: s.name.clone(),
        cell: cell.to_owned(),
        force_n: fd,
        touch_s: touch.map(|i| trace[i].t),
        detected_s: detected.map(|i| trace[i].t),
        peak_n: peak,
        overshoot_pct: 100.0 * (peak - fd).max(0.0) / fd,
        max_force_err_n: if window.is_empty() { f64::NAN } else { max_abs(&mut errs.iter().copied()) },
        rms_force_err_n: if window.is_empty() {
            f64::NAN
        } else {
            (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt()
        },
        max_pos_err_m: if window.is_empty() { f64::NAN } else { max_abs(&mut window.iter().map(|x| x.true_pos_err)) },
        chatter: if window.len() > 1 { chatter / (window.len() - 1) as f64 } else { f64::NAN },
        force_step_rms_n: if window.len() > 1 { (force_steps / (window.len() - 1) as f64).sqrt() } else { f64::NAN },
        engine: s.plant.engine.name(),
        touch_to_settle_s: settle,
        descent_s: descent,
        limit_violations: violations,
        worst_violation,
        reflexes: runner.task().status().reflexes,
        fault_ticks: trace.iter().filter(|x| x.mode == Mode::Fault).count(),
        stiffness_n_m: runner.task().controller().contact().stiffness(),
    })
}

/// The targets for one cell (true force after settling): the reasons it misses
/// them, empty when it meets them all. Force error ≤ 1 N and RMS ≤ 0.3 N (0.5 N with a
/// noisy sensor), settled within 1.5 s of the detected touch, no reflex, the true force
/// never above 3× Fd, touch-down overshoot ≤ 50% of Fd (on 1e6 N/m ≤ 100% at 1 kHz, ≤ 200%
/// at 100 Hz; none on the rigid table), no limit broken, chatter ≤ 1e-2 rad/s per tick, the
/// circle within 1e-3 m (3e-3 m with friction).
pub fn targets_missed(c: &CellFigures) -> Vec<String> {
    let fd = c.force_n;
    let mut why = Vec::new();
    if c.reflexes > 0 {
        why.push("reflex".to_string());
    }
    if c.peak_n > 3.0 * fd {
        why.push(format!("peak {:.1} N above 3×Fd", c.peak_n));
    }
    let rms_bound = if c.cell.contains("noise") { 0.5 } else { 0.3 };
    if !(c.max_force_err_n <= 1.0 && c.rms_force_err_n <= rms_bound) {
        why.push(format!("error {:.2} N, RMS {:.2} N", c.max_force_err_n, c.rms_force_err_n));
    }
    if !c.touch_to_settle_s.is_some_and(|t| t <= 1.5) {
        why.push(match c.touch_to_settle_s {
            Some(t) => format!("settled in {t:.2} s"),
            None => "never settled".to_string(),
        });
    }
    if !c.cell.contains("rigid") {
        let bound = match (c.cell.contains("1e6"), c.scenario.starts_with("planar")) {
            (true, true) => 100.0,
            (true, false) => 200.0,
            _ => 50.0,
        };
        if c.overshoot_pct > bound {
            why.push(format!("overshoot {:.0}%", c.overshoot_pct));
        }
    }
    if c.limit_violations > 0 {
        why.push(match c.worst_violation {
            Some(v) => format!(
                "{} limits broken (worst: joint {}'s {} by {:.3} at {:.2} s)",
                c.limit_violations,
                v.joint + 1,
                v.kind,
                v.excess,
                v.t
            ),
            None => format!("{} limits broken", c.limit_violations),
        });
    }
    if !(c.chatter <= 1e-2) {
        why.push(format!("chatter {:.1e}", c.chatter));
    }
    if c.engine == "mujoco" {
        // The engine's own targets: no limit cycle, and a touch a user waits for (from 1 cm
        // above the surface to settled: ≤ 3 s at 100 Hz, ≤ 1 s at 1 kHz).
        if !(c.force_step_rms_n <= 0.2) {
            why.push(format!("tick-to-tick force change RMS {:.2} N", c.force_step_rms_n));
        }
        let touch_bound = if c.scenario.ends_with("-1k") || c.scenario.starts_with("planar") { 1.0 } else { 3.0 };
        if let Some(d) = c.descent_s.filter(|d| *d > touch_bound) {
            why.push(format!("touch-down {d:.1} s from 1 cm"));
        }
    }
    if c.scenario.starts_with("iiwa-circle") {
        let bound = if c.cell.contains("friction") { 3e-3 } else { 1e-3 };
        if !(c.max_pos_err_m <= bound) {
            why.push(format!("off the circle by {:.2e} m", c.max_pos_err_m));
        }
    }
    why
}

/// The cells of `dir`'s matrix: of the scenarios named in `only` (all four when empty),
/// the cells whose name contains `cell` (all when `None`). With `phases` > 1 each cell runs
/// that many times, its real surface lowered by k/`phases` of one period's approach at
/// `contact_speed` (k = 0..phases): where in the period the tool meets the surface decides
/// how deep the last period's approach goes, and one run shows one phase. `set` overrides
/// the robot configs' `[controller]` keys; every cell runs `duration` s ([`DURATION`]
/// unless a slower touch needs longer).
pub fn matrix(
    dir: &std::path::Path,
    only: &[String],
    cell: Option<&str>,
    phases: usize,
    set: &toml::Table,
    duration: f64,
    engine: tactus_core::config::scenario::EngineKind,
) -> Result<Vec<CellFigures>, ConfigError> {
    if !(duration.is_finite() && duration > AFTER_TOUCH && duration <= 3600.0) {
        return Err(tactus_core::config::invalid(
            dir,
            "--duration",
            duration,
            format!("must lie in ({AFTER_TOUCH}, 3600] s"),
        ));
    }
    let on_engine = engine == tactus_core::config::scenario::EngineKind::Mujoco;
    let (base, cells): (&str, &[(&str, &str)]) = if on_engine { (ENGINE_BASE, &ENGINE_CELLS) } else { (BASE, &CELLS) };
    let scenarios: Vec<(&str, f64, &str)> =
        if on_engine { ENGINE_SCENARIOS.to_vec() } else { SCENARIOS.iter().map(|n| (*n, 0.0, *n)).collect() };
    if let Some(unknown) = only.iter().find(|n| !scenarios.iter().any(|s| s.2 == n.as_str())) {
        let names: Vec<&str> = scenarios.iter().map(|s| s.2).collect();
        return Err(tactus_core::config::invalid(
            dir,
            "--scenario",
            unknown,
            format!("is not in the matrix (one of {})", names.join(", ")),
        ));
    }
    let mut out = Vec::new();
    for (name, period, shown) in scenarios.into_iter().filter(|s| only.is_empty() || only.iter().any(|o| o == s.2)) {
        for &(cell, keys) in cells.iter().filter(|(c, _)| cell.is_none_or(|x| c.contains(x))) {
            let mut s = scenario_on(dir, name, base, keys, set)?;
            s.name = shown.to_owned();
            if period > 0.0 {
                s.period = period;
            }
            s.duration = duration;
            if phases <= 1 {
                out.push(run_cell(&s, cell)?);
                continue;
            }
            let step = s.controller.contact_speed * s.period / phases as f64;
            for k in 0..phases {
                let mut shifted = s.clone();
                shifted.plant.surface_offset -= step * k as f64;
                out.push(run_cell(&shifted, &format!("{cell} @{k}/{phases}"))?);
            }
        }
    }
    Ok(out)
}

fn opt(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.2}"))
}

/// The matrix as a table, one row per cell.
pub fn table(cells: &[CellFigures]) -> String {
    let mut s = format!(
        "{:<14} {:<34} {:>7} {:>8} {:>8} {:>7} {:>9} {:>9} {:>7} {:>9} {:>8} {:>7} {:>6} {:>5} {:>7} {:>10}  {}\n",
        "scenario",
        "plant",
        "touch s",
        "detect s",
        "peak N",
        "over %",
        "max err N",
        "rms N",
        "ΔF N",
        "pos m",
        "chatter",
        "settle",
        "down s",
        "viol",
        "reflex",
        "K̂ N/m",
        "targets"
    );
    for c in cells {
        s += &format!(
            "{:<14} {:<34} {:>7} {:>8} {:>8.2} {:>7.0} {:>9.3} {:>9.3} {:>7.3} {:>9.2e} {:>8.1e} {:>7} {:>6} {:>5} {:>7} {:>10.3e}  {}\n",
            c.scenario,
            c.cell,
            opt(c.touch_s),
            opt(c.detected_s),
            c.peak_n,
            c.overshoot_pct,
            c.max_force_err_n,
            c.rms_force_err_n,
            c.force_step_rms_n,
            c.max_pos_err_m,
            c.chatter,
            opt(c.touch_to_settle_s),
            opt(c.descent_s),
            c.limit_violations,
            c.reflexes,
            c.stiffness_n_m,
            {
                let why = targets_missed(c);
                if why.is_empty() {
                    "met".to_string()
                } else {
                    why.join("; ")
                }
            }
        );
    }
    let met = cells.iter().filter(|c| targets_missed(c).is_empty()).count();
    s += &format!("every target met in {met} of {} runs\n", cells.len());
    s
}
