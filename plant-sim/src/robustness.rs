//! The robustness matrix: the daemon's controller (guarded touch-down, learned stiffness,
//! filtered and tared sensor) against plants that are wrong the ways real ones are, judged
//! by the true force and pose.
//!
//! Every cell runs a paper scenario (iiwa point and circle at 100 Hz, planar point and line
//! at 1 kHz) from 2 cm above the surface, the surface known to within 1 cm
//! (`surface_margin`), on an arm under stiff joint-position servos: one plant factor varied
//! at a time from a base of 1e4 N/m (10× the model) with no delay, noise, lag or friction.

use crate::scenario::{limit_violations, touch_to_settle, Runner, Sample};
use tactus_core::config::ConfigError;
use tactus_core::controller::Variant;
use tactus_core::messages::Mode;
use tactus_core::scenario::Scenario;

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

/// Seconds every cell runs.
pub const DURATION: f64 = 30.0;
/// Settled figures count from this long after the first touch, s.
pub const AFTER_TOUCH: f64 = 1.5;

/// What one cell measured (true force and pose).
#[derive(Debug, Clone, serde::Serialize)]
pub struct CellFigures {
    /// Scenario.
    pub scenario: String,
    /// Plant variation.
    pub cell: String,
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
    /// From the detected contact until |F − Fd| < 10% for 0.5 s, s.
    pub touch_to_settle_s: Option<f64>,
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
    let path = dir.join(format!("{name}.toml"));
    let plain = Scenario::load(&path)?;
    let robot_text = tactus_core::config::read_text(&plain.robot.path)?;
    let robot: toml::Table = tactus_core::config::parse_toml(&plain.robot.path, &robot_text)?;
    let controller = robot.get("controller").and_then(|c| c.as_table()).cloned().unwrap_or_default();
    let mut plant: toml::Table = tactus_core::config::parse_toml(&path, BASE)?;
    plant.extend(tactus_core::config::parse_toml::<toml::Table>(&path, cell)?);
    let mut s = Scenario::load_overridden(&path, &controller, &plant)?;
    // The path lies on the real surface, 2 cm below where the scenario's start posture has
    // the tool; where the surface is, is known to within 1 cm.
    let n = nalgebra::Vector3::from(s.setpoint.normal).normalize();
    s.setpoint.path = s.setpoint.path.shifted(-n * 0.02);
    s.setpoint.surface_margin = Some(0.01);
    s.duration = DURATION;
    Ok(s)
}

/// Runs one cell.
pub fn run_cell(s: &Scenario, cell: &str) -> Result<CellFigures, ConfigError> {
    let mut runner = Runner::new(s, Variant::Rnn)?;
    let mut trace: Vec<Sample> = Vec::with_capacity(s.ticks());
    let mut detected = None;
    for k in 0..s.ticks() {
        trace.push(runner.tick()?);
        if detected.is_none() && runner.task().controller().contact().phase() == tactus_core::messages::Phase::Contact {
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
    for w in window.windows(2) {
        chatter += (w[1].omega - w[0].omega).rows(0, n).abs().sum() / n as f64;
    }
    let (violations, worst_violation) = limit_violations(&trace, &s.robot.limits, n);
    let settle = detected.and_then(|i| touch_to_settle(&trace, trace[i].t));
    Ok(CellFigures {
        scenario: s.name.clone(),
        cell: cell.to_owned(),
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
        touch_to_settle_s: settle,
        limit_violations: violations,
        worst_violation,
        reflexes: runner.task().status().reflexes,
        fault_ticks: trace.iter().filter(|x| x.mode == Mode::Fault).count(),
        stiffness_n_m: runner.task().controller().contact().stiffness(),
    })
}

/// The cells of `dir`'s matrix: of the scenarios named in `only` (all four when empty),
/// the cells whose name contains `cell` (all when `None`).
pub fn matrix(dir: &std::path::Path, only: &[String], cell: Option<&str>) -> Result<Vec<CellFigures>, ConfigError> {
    if let Some(unknown) = only.iter().find(|n| !SCENARIOS.contains(&n.as_str())) {
        return Err(tactus_core::config::invalid(
            dir,
            "--scenario",
            unknown,
            format!("is not in the matrix (one of {})", SCENARIOS.join(", ")),
        ));
    }
    let mut out = Vec::new();
    for name in SCENARIOS.into_iter().filter(|n| only.is_empty() || only.iter().any(|o| o == n)) {
        for (cell, keys) in CELLS.into_iter().filter(|(c, _)| cell.is_none_or(|x| c.contains(x))) {
            let s = scenario(dir, name, keys)?;
            out.push(run_cell(&s, cell)?);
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
        "{:<13} {:<28} {:>7} {:>8} {:>8} {:>7} {:>9} {:>9} {:>9} {:>8} {:>7} {:>5} {:>7} {:>10}\n",
        "scenario",
        "plant",
        "touch s",
        "detect s",
        "peak N",
        "over %",
        "max err N",
        "rms N",
        "pos m",
        "chatter",
        "settle",
        "viol",
        "reflex",
        "K̂ N/m"
    );
    for c in cells {
        s += &format!(
            "{:<13} {:<28} {:>7} {:>8} {:>8.2} {:>7.0} {:>9.3} {:>9.3} {:>9.2e} {:>8.1e} {:>7} {:>5} {:>7} {:>10.3e}\n",
            c.scenario,
            c.cell,
            opt(c.touch_s),
            opt(c.detected_s),
            c.peak_n,
            c.overshoot_pct,
            c.max_force_err_n,
            c.rms_force_err_n,
            c.max_pos_err_m,
            c.chatter,
            opt(c.touch_to_settle_s),
            c.limit_violations,
            c.reflexes,
            c.stiffness_n_m
        );
    }
    s
}
