//! `tactus soak --view`: the live view and a recorder as the user runs them, real child
//! processes of this same binary (`tactus view --port 0`, `tactus record FILE.mcap`), with
//! a protocol client connected to the view, while the soak measures the loop.

use crate::viewer::{Viewer, ViewerReport};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What the view's client and the recorder got.
#[derive(Debug, Default, Clone)]
pub struct WatchReport {
    /// Ticks in the recording.
    pub recorded_ticks: u64,
    /// Ticks missing between the recording's first and last.
    pub recorded_gaps: u64,
    /// The recording's size.
    pub recording_bytes: u64,
    /// The view's client.
    pub viewer: ViewerReport,
    /// What went wrong.
    pub failures: Vec<String>,
}

impl WatchReport {
    /// A run whose watchers could not start.
    pub fn failed(why: String) -> Self {
        WatchReport { failures: vec![why], ..Default::default() }
    }
}

/// The running view, recorder and client.
#[derive(Debug)]
pub struct Watchers {
    view: Child,
    view_log: PathBuf,
    recorder: Child,
    recording: PathBuf,
    viewer: Viewer,
}

fn interrupt(child: &mut Child) -> Option<i32> {
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(10) {
        if let Ok(Some(status)) = child.try_wait() {
            return status.code();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

impl Watchers {
    /// Starts `tactus view` and `tactus record` on `instance` and connects a client to
    /// the view.
    pub fn start(instance: &str) -> Result<Watchers, String> {
        let exe = std::env::current_exe().map_err(|e| format!("cannot find this binary: {e}"))?;
        let tag = format!("{instance}-{}", std::process::id());
        let view_log = std::env::temp_dir().join(format!("tactus-soak-view-{tag}.log"));
        let recording = std::env::temp_dir().join(format!("tactus-soak-{tag}.mcap"));
        let _ = std::fs::remove_file(&recording);
        let log = std::fs::File::create(&view_log).map_err(|e| format!("{}: {e}", view_log.display()))?;
        let mut view = Command::new(&exe)
            .args(["--instance", instance, "view", "--port", "0"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .map_err(|e| format!("cannot start tactus view: {e}"))?;
        let start = Instant::now();
        let port = loop {
            let text = std::fs::read_to_string(&view_log).unwrap_or_default();
            if let Some(p) = text.split("ws://127.0.0.1:").nth(1).and_then(|r| r.split_whitespace().next()) {
                break p.parse::<u16>().map_err(|e| format!("the view's port {p}: {e}"))?;
            }
            if start.elapsed() > Duration::from_secs(10) || matches!(view.try_wait(), Ok(Some(_))) {
                let _ = view.kill();
                return Err(format!("tactus view did not start: {text}"));
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let recorder = Command::new(&exe)
            .args(["--instance", instance, "record"])
            .arg(&recording)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("cannot start tactus record: {e}"))?;
        let viewer = Viewer::start(port)?;
        Ok(Watchers { view, view_log, recorder, recording, viewer })
    }

    /// Stops the client, the recorder and the view; what they got.
    pub fn finish(mut self) -> WatchReport {
        let mut report = WatchReport { viewer: self.viewer.finish(), ..Default::default() };
        if let Some(f) = report.viewer.failure.take() {
            report.failures.push(f);
        }
        let code = interrupt(&mut self.recorder);
        let mut out = String::new();
        if let Some(mut stdout) = self.recorder.stdout.take() {
            let _ = std::io::Read::read_to_string(&mut stdout, &mut out);
        }
        match out.lines().find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()) {
            Some(v) if code == Some(0) => {
                report.recorded_ticks = v["recorded"]["ticks"].as_u64().unwrap_or(0);
                report.recorded_gaps = v["recorded"]["gaps"].as_u64().unwrap_or(0);
            }
            _ => report.failures.push(format!("tactus record ended with {code:?}: {out}")),
        }
        report.recording_bytes = std::fs::metadata(&self.recording).map_or(0, |m| m.len());
        let _ = std::fs::remove_file(&self.recording);
        if interrupt(&mut self.view) != Some(0) {
            let text = std::fs::read_to_string(&self.view_log).unwrap_or_default();
            report.failures.push(format!("tactus view did not end cleanly: {text}"));
        }
        let _ = std::fs::remove_file(&self.view_log);
        report
    }
}
