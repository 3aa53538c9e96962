//! The stack as child processes: `tactus-sim` and `tactusd` started beside this binary on
//! one instance, their logs in files, stopped with SIGTERM (then SIGKILL) when dropped.
//! Used by `tactus demo` and `tactus soak`.

use crate::exit;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tactus_bus::link::Link;

/// The arguments that leave a child's real-time loop wherever the scheduler puts it.
pub const UNPLACED: [&str; 2] = ["--cpus", "any"];

/// A child with the file its stderr goes to.
struct Running {
    name: String,
    child: Child,
    log: PathBuf,
}

/// The running children.
pub struct Children(Vec<Running>);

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
    pub fn shutdown(&mut self) {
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

/// `name` beside this executable (the stack's binaries are installed together).
pub fn sibling(name: &str) -> PathBuf {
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

impl Children {
    /// Stops the children after a run ended early with exit `code` (saying so on Ctrl-C)
    /// and returns the code.
    pub fn stop_after(&mut self, code: u8) -> u8 {
        self.shutdown();
        if code == exit::INTERRUPTED {
            eprintln!("\ninterrupted: tactus-sim and tactusd stopped");
        }
        code
    }

    /// Starts `tactus-sim` (with `sim_args` added) and `tactusd` (with `daemon_args`) on
    /// `config` and `instance`, and waits up to 15 s until the daemon sees the plant. On
    /// failure the reason is printed (with the failed child's log) and an exit code
    /// returned.
    pub fn start_stack(
        config: &Path,
        instance: &str,
        sim_args: &[&str],
        daemon_args: &[&str],
    ) -> Result<(Children, Link), u8> {
        let mut children = Children(Vec::new());
        let cfg = config.to_string_lossy().into_owned();
        let mut sim = vec!["--config", cfg.as_str(), "--instance", instance];
        sim.extend_from_slice(sim_args);
        let mut daemon = vec!["--config", cfg.as_str(), "--instance", instance];
        daemon.extend_from_slice(daemon_args);
        for (name, args) in [("tactus-sim", sim), ("tactusd", daemon)] {
            if let Err(e) = spawn(&mut children, name, instance, &args) {
                eprintln!("error: {e}");
                return Err(exit::UNREACHABLE);
            }
        }
        let link = Link::open(instance).map_err(|e| {
            eprintln!("error: {e}");
            exit::UNREACHABLE
        })?;
        let start = Instant::now();
        loop {
            if tactus_bus::termination_requested() {
                return Err(exit::INTERRUPTED);
            }
            if link.status().is_ok_and(|t| t.state_seq > 0) {
                return Ok((children, link));
            }
            if let Some(why) = children.exited() {
                eprintln!("error: {why}");
                return Err(exit::UNREACHABLE);
            }
            if start.elapsed() > Duration::from_secs(15) {
                eprintln!("error: tactusd and tactus-sim did not connect within 15 s");
                return Err(exit::UNREACHABLE);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}
