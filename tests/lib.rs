//! Helpers for system tests: build the release binaries once, run them as child
//! processes on a unique instance, stop them with SIGTERM, read their output.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

/// Repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Builds `tactusd`, `tactus-sim` and `tactus` in release once per test run and returns
/// the directory holding them (see [`fault_bin_dir`] for the fault-injection builds).
pub fn bin_dir() -> &'static Path {
    &builds().0
}

/// The directory holding `tactusd` and `tactus-sim` built with their `fault-injection`
/// feature (they read `[faults]`; the shipped builds refuse it), made beside the shipped
/// ones by the same build step.
pub fn fault_bin_dir() -> &'static Path {
    &builds().1
}

fn builds() -> &'static (PathBuf, PathBuf) {
    static DIRS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    DIRS.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let build = |extra: &[&str]| {
            let status = Command::new(&cargo)
                .current_dir(root())
                .args(["build", "--release", "-p", "tactus-daemon", "-p", "tactus-plant"])
                .args(extra)
                .arg("--bins")
                .status()
                .expect("run cargo build");
            assert!(status.success(), "building the binaries failed ({extra:?})");
        };
        let release = root().join("target/release");
        let faulty = release.join("fault-injection");
        // Both builds name the same packages, so cargo unifies the same features of their
        // dependencies and the second rebuilds only the workspace's own crates (with the
        // client, bridge and FRI packages in the second alone, serde_json, syn and toml
        // took other features and cargo rebuilt nearly everything again: 9 min on CI).
        let packages = ["-p", "tactus-client", "-p", "tactus-bridge", "-p", "tactus-fri"];
        // The fault-injection builds first, copied aside; then the shipped ones, which
        // cargo puts back in target/release (both stay cached, so later runs only copy).
        build(&[&packages[..], &["--features", "tactus-daemon/fault-injection,tactus-plant/fault-injection"]].concat());
        std::fs::create_dir_all(&faulty).expect("create the fault-injection directory");
        for name in ["tactusd", "tactus-sim"] {
            let tmp = faulty.join(format!(".{name}.{}.tmp", std::process::id()));
            std::fs::copy(release.join(name), &tmp).expect("copy a fault-injection binary");
            std::fs::rename(&tmp, faulty.join(name)).expect("place a fault-injection binary");
        }
        build(&packages);
        (release, faulty)
    })
}

/// System tests share the machine's two cores: run them one at a time so timing tests
/// measure the stack, not each other.
pub fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

/// Runs `cmd`, failing the test with its output if it fails; returns its stdout.
pub fn run_checked(what: &str, cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A unique instance name for one test.
pub fn instance(tag: &str) -> String {
    format!("t-{tag}-{}", std::process::id())
}

/// A file in the temp directory, removed when dropped unless the test is failing (then it
/// stays for a look).
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl Scratch {
    /// `<tmp>/tactus-<tag>-<pid>.<ext>`.
    pub fn new(tag: &str, ext: &str) -> Scratch {
        Scratch(std::env::temp_dir().join(format!("tactus-{tag}-{}.{ext}", std::process::id())))
    }
}

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_file(&self.0);
        }
    }
}

/// A child process that gets SIGTERM (then SIGKILL) when dropped.
#[derive(Debug)]
pub struct Proc {
    name: String,
    child: Option<Child>,
    log: PathBuf,
    out: PathBuf,
}

impl Proc {
    /// Starts binary `name` with `args`; stderr goes to a log file.
    pub fn start(name: &str, args: &[&str]) -> Proc {
        Proc::start_with_env(name, args, &[])
    }

    /// Starts binary `name` with `args` and extra environment variables.
    pub fn start_with_env(name: &str, args: &[&str], env: &[(&str, &str)]) -> Proc {
        Proc::start_in(bin_dir(), name, args, env)
    }

    /// Starts the fault-injection build of `name` (see [`fault_bin_dir`]).
    pub fn start_faulty(name: &str, args: &[&str], env: &[(&str, &str)]) -> Proc {
        Proc::start_in(fault_bin_dir(), name, args, env)
    }

    /// Starts binary `name` inside network namespace `netns` (`ip netns exec`, which
    /// execs it: the child's pid is the binary's, and signals reach it).
    pub fn start_in_netns(netns: &str, name: &str, args: &[&str]) -> Proc {
        let bin = bin_dir().join(name);
        let mut all = vec!["netns", "exec", netns, bin.to_str().expect("UTF-8 path")];
        all.extend_from_slice(args);
        Proc::spawn(Command::new("ip").args(&all), name)
    }

    /// Starts `bin` (a path) with `args` behind `wrapper`, a chain of programs that each exec
    /// the next (`prlimit`, `unshare`, `setpriv`, `env`): the child's pid is the binary's, and
    /// signals reach it. `name` names its log.
    pub fn start_wrapped(wrapper: &[&str], bin: &Path, name: &str, args: &[&str]) -> Proc {
        let mut command = Command::new(wrapper[0]);
        command.args(&wrapper[1..]).arg(bin).args(args);
        Proc::spawn(&mut command, name)
    }

    /// Starts binary `name` from `dir`.
    pub fn start_in(dir: &Path, name: &str, args: &[&str], env: &[(&str, &str)]) -> Proc {
        Proc::spawn(Command::new(dir.join(name)).args(args).envs(env.iter().copied()), name)
    }

    fn spawn(command: &mut Command, name: &str) -> Proc {
        static STARTED: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = STARTED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let log = std::env::temp_dir().join(format!("tactus-test-{name}-{}-{n}.log", std::process::id()));
        let out = log.with_extension("out");
        let file = std::fs::File::create(&log).expect("log file");
        let out_file = std::fs::File::create(&out).expect("stdout file");
        let child = command
            .current_dir(root())
            .stdin(Stdio::null())
            .stdout(out_file)
            .stderr(file)
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"));
        Proc { name: name.into(), child: Some(child), log, out }
    }

    /// Sends SIGTERM and waits up to 10 s; returns the exit code.
    pub fn stop(&mut self) -> Option<i32> {
        let mut child = self.child.take()?;
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(status)) = child.try_wait() {
                return status.code();
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let stacks = stacks_of(child.id());
        let _ = child.kill();
        let _ = child.wait();
        panic!("{} did not stop within 10 s of SIGTERM; log:\n{}\nits threads:\n{stacks}", self.name, self.log_text());
    }

    /// Sends SIGTERM and returns the exit code with how long the process took to end
    /// (polled every millisecond, up to 10 s).
    pub fn stop_timed(&mut self) -> (Option<i32>, Duration) {
        let mut child = self.child.take().expect("a running process");
        let start = Instant::now();
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        while start.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(status)) = child.try_wait() {
                return (status.code(), start.elapsed());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let stacks = stacks_of(child.id());
        let _ = child.kill();
        let _ = child.wait();
        panic!("{} did not stop within 10 s of SIGTERM; log:\n{}\nits threads:\n{stacks}", self.name, self.log_text());
    }

    /// SIGKILL: a crash, no clean-up.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Its log and, while it runs, every thread's backtrace: what a failure shows.
    pub fn diagnosis(&self) -> String {
        let stacks = self.pid().map(stacks_of).unwrap_or_else(|| "(not running)".into());
        format!("{} log:\n{}\nits threads:\n{stacks}", self.name, self.log_text())
    }

    /// Its process id, while it runs.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// True while the process runs.
    pub fn running(&mut self) -> bool {
        self.child.as_mut().is_some_and(|c| matches!(c.try_wait(), Ok(None)))
    }

    /// Its stderr so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Its stdout so far.
    pub fn stdout_text(&self) -> String {
        std::fs::read_to_string(&self.out).unwrap_or_default()
    }

    /// Waits up to `timeout` for its stderr to hold `needle`; the text after the first
    /// `needle`. Fails the test, with the log, when it does not come.
    pub fn wait_for_log(&self, needle: &str, timeout: Duration) -> String {
        let start = Instant::now();
        loop {
            let log = self.log_text();
            if let Some((_, after)) = log.split_once(needle) {
                return after.to_owned();
            }
            assert!(start.elapsed() < timeout, "{}: no `{needle}` within {timeout:?}; log:\n{log}", self.name);
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The first line of its stdout that is JSON (a summary printed at exit).
    pub fn stdout_json(&self) -> serde_json::Value {
        self.stdout_text()
            .lines()
            .find_map(|l| serde_json::from_str(l).ok())
            .unwrap_or_else(|| panic!("{}: no JSON on stdout: {} {}", self.name, self.stdout_text(), self.log_text()))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            // A passing test needs no log; a failing one keeps it.
            let _ = std::fs::remove_file(&self.log);
            let _ = std::fs::remove_file(&self.out);
        }
        if let Some(mut c) = self.child.take() {
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(c.id() as libc::pid_t, libc::SIGTERM) };
            std::thread::sleep(Duration::from_millis(200));
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Every thread's stack of a hung process, when gdb is installed (a hung wait shows where).
/// Every thread's backtrace of process `pid` (gdb), for a failure's message.
pub fn stacks_of(pid: u32) -> String {
    let out = Command::new("gdb")
        .args(["-p", &pid.to_string(), "-batch", "-ex", "thread apply all bt"])
        .stdin(Stdio::null())
        .output();
    match out {
        Ok(o) => String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| l.starts_with('#') || l.starts_with("Thread"))
            .collect::<Vec<_>>()
            .join("\n"),
        Err(e) => format!("(no gdb: {e})"),
    }
}

/// Runs `tactus` to completion.
pub fn tactus(args: &[&str]) -> Output {
    Command::new(bin_dir().join("tactus")).current_dir(root()).args(args).output().expect("run tactus")
}

/// `tactus --instance I status --json`, parsed.
pub fn status(instance: &str) -> Option<serde_json::Value> {
    let out = tactus(&["--instance", instance, "status", "--json"]);
    if !out.status.success() {
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

/// Waits until `pred(status)` holds, up to `timeout`.
pub fn wait_for(instance: &str, timeout: Duration, pred: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
    let start = Instant::now();
    loop {
        if let Some(s) = status(instance) {
            if pred(&s) {
                return s;
            }
            if start.elapsed() > timeout {
                panic!("condition not met within {timeout:?}; last status {s}");
            }
        } else if start.elapsed() > timeout {
            panic!("no status within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A CSV file as rows of numbers keyed by the header.
#[derive(Debug)]
pub struct Csv {
    /// Column names.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<f64>>,
}

impl Csv {
    /// Reads a numeric CSV (non-numbers become NaN).
    pub fn read(path: &Path) -> Csv {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines();
        let header = lines.next().unwrap_or_default().split(',').map(str::to_owned).collect();
        let rows = lines.map(|l| l.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect()).collect();
        Csv { header, rows }
    }
    /// Index of column `name`.
    pub fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }
}

/// Removes what a user's own iceoryx2 domain left (`tactus_bus::domain`: the root path
/// `/tmp/iceoryx2-u<uid>/` and the shared memory files `iox2u<uid>_*`), for tests that run
/// a stack as a user they made.
pub fn remove_user_domain(uid: u32) {
    let _ = std::fs::remove_dir_all(format!("/tmp/iceoryx2-u{uid}"));
    let prefix = format!("iox2u{uid}_");
    for entry in std::fs::read_dir("/dev/shm").into_iter().flatten().flatten() {
        if entry.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// A copy of configs/iiwa7.toml with `[daemon]` replaced by `daemon_section` and its URDF
/// named by the absolute path `urdf`, in the temp directory.
pub fn iiwa_config_with_daemon(tag: &str, daemon_section: &str, urdf: &Path) -> Scratch {
    let text = std::fs::read_to_string(root().join("configs/iiwa7.toml")).expect("shipped config");
    let head = text.split("[daemon]").next().expect("text before [daemon]");
    let body = head.replace("urdf = \"iiwa7.urdf\"", &format!("urdf = {:?}", urdf.to_str().expect("utf-8")));
    let path = Scratch::new(tag, "toml");
    std::fs::write(&path, format!("{body}[daemon]\n{daemon_section}\n")).expect("write config");
    path
}
