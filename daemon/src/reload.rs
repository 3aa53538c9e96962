//! The daemon's config file, loaded at start and again on SIGHUP (live reload).
//!
//! A reload is read and validated in full on the supervisor thread, as at start; only
//! then does its live-tunable part go to `tactus-rt`, which takes it between two ticks.
//! Fixed after start: the robot (URDF, links, task rows), `controller.period` and the
//! `[daemon]` section (scheduling, CPUs, rates, fault thresholds): changing them needs a
//! restart, and a reload that changes them is rejected whole. Live-tunable: every other
//! `[controller]` setting and the `[limits]`.

use crate::config::{DaemonSection, DAEMON_FILE};
use std::path::Path;
use tactus_core::config::faults::FaultPlan;
use tactus_core::config::file::ConfigFile;
use tactus_core::control::controller::ControllerSettings;
use tactus_core::control::robot::JointLimits;
use tactus_core::control::robot::RobotConfig;

/// Everything tactusd reads from its config file, validated.
#[derive(Debug, Clone)]
pub struct DaemonConfig {
    /// Robot model, task rows, limits (and warnings about them).
    pub robot: RobotConfig,
    /// Controller settings.
    pub settings: ControllerSettings,
    /// `[daemon]`.
    pub daemon: DaemonSection,
    /// `[faults]` (fault-injection builds only; fixed after start).
    pub faults: Option<FaultPlan>,
    /// The file's text, to report what a reload changes.
    text: String,
}

/// The live-tunable part of a reload, handed to the real-time thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Retune {
    /// Reload number, from 1 (strictly increasing).
    pub generation: u64,
    /// New controller settings (the period is kept).
    pub settings: ControllerSettings,
    /// New joint limits.
    pub limits: JointLimits,
}

impl DaemonConfig {
    /// The config file's text in force.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// Reads and validates `path`: `[robot]`, `[limits]`, `[controller]`, `[daemon]`.
    pub fn load(path: &Path) -> Result<Self, String> {
        Self::check(path).map_err(|errors| errors.join("\n"))
    }

    /// Reads `path` once and validates all of it, collecting every error: unknown names,
    /// then each section's first broken rule.
    pub fn check(path: &Path) -> Result<Self, Vec<String>> {
        let file = ConfigFile::read(path).map_err(|e| vec![e.to_string()])?;
        Self::from_file(file)
    }

    /// Validates a file already read.
    fn from_file(file: ConfigFile) -> Result<Self, Vec<String>> {
        let mut errors = file.errors(&DAEMON_FILE);
        let robot = RobotConfig::from_file(&file).map_err(|e| errors.note(e));
        let settings = ControllerSettings::from_file(&file).map_err(|e| errors.note(e));
        let daemon = DaemonSection::from_file(&file).map_err(|e| errors.note(e));
        let faults = FaultPlan::from_file(&file, "tactusd", crate::config::FAULT_INJECTION).map_err(|e| errors.note(e));
        match (robot, settings, daemon, faults) {
            (Ok(robot), Ok(settings), Ok(daemon), Ok(faults)) if errors.is_empty() => {
                Ok(DaemonConfig { robot, settings, daemon, faults, text: file.text })
            }
            _ => Err(errors.into_vec().iter().map(ToString::to_string).collect()),
        }
    }

    /// Reads `path` again and checks it against this running config. On success returns
    /// the new config and one line per changed live-tunable value (`section.key: old → new`);
    /// an error says which fixed setting changed or why the file is invalid.
    pub fn reload(&self, path: &Path) -> Result<(DaemonConfig, Vec<String>), String> {
        let file = read_settled(path)?;
        // A file cut short (written in place, read half-way) can still be valid TOML whose
        // missing keys would take their defaults: a mix of new and default settings. Every
        // section of the running file must be there.
        let running: toml::Table = self.text.parse().unwrap_or_default();
        if let Some(missing) = running.keys().find(|k| !file.table.contains_key(*k)) {
            return Err(format!(
                "the file has no [{missing}], which the running config has (half-written?): the running settings stay"
            ));
        }
        let new = DaemonConfig::from_file(file).map_err(|errors| errors.join("\n"))?;
        if new.robot.model != self.robot.model || new.robot.task != self.robot.task {
            return Err("[robot] (the URDF, its links or the task rows) is fixed after start: restart tactusd".into());
        }
        if new.settings.period != self.settings.period {
            return Err(format!(
                "controller.period is fixed after start ({} s running, {} s in the file): restart tactusd",
                self.settings.period, new.settings.period
            ));
        }
        if new.daemon != self.daemon {
            return Err("[daemon] is fixed after start: restart tactusd".into());
        }
        if new.faults != self.faults {
            return Err("[faults] is fixed after start: restart tactusd".into());
        }
        let changes = changed_keys(&self.text, &new.text, &["controller", "limits"]);
        Ok((new, changes))
    }
}

/// How long a config file must stay unchanged before a reload takes it.
const SETTLE: std::time::Duration = std::time::Duration::from_millis(50);

/// Reads `path` until two reads `SETTLE` apart agree (a file being written in place is
/// not taken half-way), at most 10 times; then parses it.
fn read_settled(path: &Path) -> Result<ConfigFile, String> {
    let read = || tactus_core::config::read_text(path).map_err(|e| e.to_string());
    let mut text = read()?;
    for _ in 0..10 {
        std::thread::sleep(SETTLE);
        let again = read()?;
        if again == text {
            return ConfigFile::parse(path, text).map_err(|e| e.to_string());
        }
        text = again;
    }
    Err(format!("{} kept changing for 0.5 s (being written?): the running settings stay", path.display()))
}

/// `section.key: old → new` for every key of `sections` whose written value differs
/// between two TOML texts (`default` where a key is not written).
fn changed_keys(old: &str, new: &str, sections: &[&str]) -> Vec<String> {
    let parse = |t: &str| t.parse::<toml::Table>().unwrap_or_default();
    let (old, new) = (parse(old), parse(new));
    let mut out = Vec::new();
    for section in sections {
        let table = |doc: &toml::Table| doc.get(*section).and_then(|v| v.as_table()).cloned().unwrap_or_default();
        let (a, b) = (table(&old), table(&new));
        let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
        keys.sort();
        keys.dedup();
        for key in keys {
            let (x, y) = (a.get(key), b.get(key));
            if x != y {
                let show = |v: Option<&toml::Value>| v.map_or("default".to_owned(), |v| v.to_string());
                out.push(format!("{section}.{key}: {} → {}", show(x), show(y)));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> (std::path::PathBuf, String) {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/iiwa7.toml");
        let text = std::fs::read_to_string(&path).expect("shipped config");
        (path, text)
    }

    /// The shipped iiwa7 config with `edit` applied, in the temp directory (its URDF path
    /// made absolute).
    fn edited(tag: &str, edit: impl Fn(&str) -> String) -> std::path::PathBuf {
        let (path, text) = shipped();
        let urdf = path.with_file_name("iiwa7.urdf");
        let text = text.replace("urdf = \"iiwa7.urdf\"", &format!("urdf = {:?}", urdf.to_str().expect("utf-8")));
        let out = std::env::temp_dir().join(format!("tactus-reload-{tag}-{}.toml", std::process::id()));
        std::fs::write(&out, edit(&text)).expect("write");
        out
    }

    #[test]
    fn live_tunable_changes_are_taken_and_listed() {
        let (path, _) = shipped();
        let running = DaemonConfig::load(&path).expect("loads");
        let file =
            edited("tunable", |t| t.replace("mu = 0.1 ", "mu = 0.2 ").replace("velocity = 2.0 ", "velocity = 1.5 "));
        let result = running.reload(&file);
        let _ = std::fs::remove_file(&file);
        let (new, changes) = result.expect("a tunable change is accepted");
        assert_eq!(new.settings.mu, 0.2);
        assert_eq!(new.robot.limits.velocity_max[0], 1.5);
        assert_eq!(changes, vec!["controller.mu: 0.1 → 0.2".to_owned(), "limits.velocity: 2.0 → 1.5".to_owned()]);
    }

    #[test]
    fn fixed_settings_and_invalid_files_are_rejected_with_the_reason() {
        let (path, _) = shipped();
        let running = DaemonConfig::load(&path).expect("loads");
        for (tag, from, to, reason) in [
            ("period", "period = 0.01 ", "period = 0.001", "controller.period is fixed"),
            ("daemon", "priority = 80 ", "priority = 60 ", "[daemon] is fixed"),
            ("task", "task = \"spatial\"", "task = \"planar\" ", "[robot]"),
            ("invalid", "mu = 0.1 ", "mu = -1.0 ", "controller.mu"),
            ("tip", "tip_link = \"iiwa7_tool\"", "tip_link = \"iiwa7_link_7\"", "[robot]"),
        ] {
            let file = edited(tag, |t| {
                assert!(t.contains(from), "{from}");
                t.replace(from, to)
            });
            let result = running.reload(&file);
            let _ = std::fs::remove_file(&file);
            match result {
                Err(e) => assert!(e.contains(reason), "{tag}: {e}"),
                Ok(_) => panic!("{tag}: accepted"),
            }
        }
    }

    #[test]
    fn an_unchanged_file_reloads_with_no_changes() {
        let (path, _) = shipped();
        let running = DaemonConfig::load(&path).expect("loads");
        let (_, changes) = running.reload(&path).expect("reloads");
        assert!(changes.is_empty(), "{changes:?}");
    }
}
