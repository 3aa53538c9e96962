//! The shipped systemd units: each passes `systemd-analyze verify` with nothing to say and
//! `systemd-analyze security --offline=yes` within its exposure target; and what they ask is
//! enough: the binaries run as an unprivileged system user with no capability, no new
//! privileges, their own network namespace and the units' rlimits (this machine has no
//! systemd as PID 1, so the test makes the same conditions with `prlimit`, `unshare` and
//! `setpriv`), get SCHED_FIFO and locked memory, and serve a set-point, root's client and
//! the user's own, and a soak, with 0 real-time allocations.

use std::path::Path;
use std::process::Command;
use std::time::Duration;
use tactus_system_tests::{bin_dir, iiwa_config_with_daemon, instance, remove_user_domain, root, serial, Proc};

/// Each unit and the exposure `systemd-analyze security` may rate it at most (the targets
/// of the issue that hardened them: the network speakers a little more).
const UNITS: [(&str, f64); 5] = [
    ("tactusd@.service", 2.5),
    ("tactus-sim@.service", 2.5),
    ("tactus-fri@.service", 2.5),
    ("tactus-bridge.service", 3.0),
    ("tactus-operator-example.service", 4.0),
];

/// `systemd-analyze` (Debian's `systemd` package), installed from the registry the first
/// time on a machine that lacks it and lets root install (CI's clean machines run as root).
fn systemd_analyze(args: &[&str]) -> std::process::Output {
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    INSTALLED.call_once(|| {
        if Command::new("systemd-analyze").arg("--version").output().is_ok() {
            return;
        }
        let apt = |a: &[&str]| Command::new("apt-get").args(a).env("DEBIAN_FRONTEND", "noninteractive").status();
        if !apt(&["install", "-y", "--no-install-recommends", "systemd"]).is_ok_and(|s| s.success()) {
            let _ = apt(&["update"]);
            let _ = apt(&["install", "-y", "--no-install-recommends", "systemd"]);
        }
    });
    Command::new("systemd-analyze")
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("systemd-analyze: {e} (Debian's `systemd` package has it: apt-get install systemd)"))
}

#[test]
fn every_unit_verifies_cleanly_and_stays_within_its_exposure_target() {
    let dir = std::env::temp_dir().join(format!("tactus-units-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    for (unit, target) in UNITS {
        let text = std::fs::read_to_string(root().join("configs/systemd").join(unit)).expect("unit");
        // verify checks that ExecStart's program exists: the built one stands in for the
        // installed /usr/local/bin one.
        let bin = bin_dir().canonicalize().expect("bin dir");
        let copy = dir.join(unit);
        std::fs::write(&copy, text.replace("/usr/local/bin/", &format!("{}/", bin.display()))).expect("write");
        let c = copy.to_str().expect("utf-8");
        let v = systemd_analyze(&["verify", c]);
        let said = format!("{}{}", String::from_utf8_lossy(&v.stdout), String::from_utf8_lossy(&v.stderr));
        assert!(v.status.success() && said.trim().is_empty(), "{unit}: systemd-analyze verify: {said}");
        let s = systemd_analyze(&["security", "--offline=yes", c]);
        let report = String::from_utf8_lossy(&s.stdout).into_owned();
        let exposure: f64 = report
            .lines()
            .find_map(|l| l.split("Overall exposure level for ").nth(1))
            .and_then(|rest| rest.split(": ").nth(1))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| {
                panic!("{unit}: no overall exposure in\n{report}{}", String::from_utf8_lossy(&s.stderr))
            });
        eprintln!("{unit}: exposure {exposure}");
        assert!(exposure <= target, "{unit}: exposure {exposure} above {target}:\n{report}");
        // The same judged by systemd itself (its threshold is in tenths).
        let t = format!("--threshold={}", (target * 10.0).round() as u32);
        assert!(systemd_analyze(&["security", "--offline=yes", &t, c]).status.success(), "{unit}: over {t}");
    }
    // The check can fail: the unit as it was before (root, every capability) is far over.
    let root_unit = dir.join("rooted@.service");
    std::fs::write(&root_unit, "[Service]\nExecStart=/bin/true\nLimitRTPRIO=99\n").expect("write");
    let s = systemd_analyze(&["security", "--offline=yes", "--threshold=25", root_unit.to_str().expect("utf-8")]);
    assert!(!s.status.success(), "an unhardened unit passed the threshold");
    let _ = std::fs::remove_dir_all(&dir);
}

/// How an unprivileged process gets SCHED_FIFO and locked memory here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RealTimeGrant {
    /// The units' way: RLIMIT_RTPRIO 99 and RLIMIT_MEMLOCK unlimited, no capability at all.
    Limits,
    /// Where root may not raise those limits (a container without CAP_SYS_RESOURCE, as this
    /// workplace's machines are: their hard RLIMIT_RTPRIO is 0), the drop-in the book gives (docs/src/operating/service-manager.md)
    /// for such hosts: CAP_SYS_NICE and CAP_IPC_LOCK as the only (ambient) capabilities.
    Capabilities,
}

impl RealTimeGrant {
    fn on_this_host() -> RealTimeGrant {
        let raised = Command::new("prlimit").args(["--rtprio=99", "--memlock=unlimited", "--", "true"]).status();
        if raised.is_ok_and(|s| s.success()) {
            RealTimeGrant::Limits
        } else {
            let hard = std::fs::read_to_string("/proc/self/limits").unwrap_or_default();
            let line = hard.lines().find(|l| l.starts_with("Max realtime priority")).unwrap_or("?").to_owned();
            eprintln!("root may not raise RLIMIT_RTPRIO here (no CAP_SYS_RESOURCE; {line}): the capabilities' drop-in instead");
            RealTimeGrant::Capabilities
        }
    }

    /// `setpriv`'s capability options.
    fn setpriv_caps(self) -> Vec<String> {
        let sets = match self {
            RealTimeGrant::Limits => "-all",
            RealTimeGrant::Capabilities => "-all,+sys_nice,+ipc_lock",
        };
        ["--inh-caps", "--ambient-caps", "--bounding-set"].iter().map(|o| format!("{o}={sets}")).collect()
    }

    /// The process's effective (and bounding) set, as /proc shows it.
    fn capabilities(self) -> &'static str {
        match self {
            RealTimeGrant::Limits => "0000000000000000",
            // CAP_IPC_LOCK (14) and CAP_SYS_NICE (23).
            RealTimeGrant::Capabilities => "0000000000804000",
        }
    }
}

/// A system user of the test's own, removed (with what its iceoryx2 domain left) at the end.
struct ServiceUser {
    name: String,
    uid: u32,
    gid: u32,
}

impl ServiceUser {
    fn make(name: &str) -> ServiceUser {
        // As configs/sysusers.d/tactus.conf asks: a system user, its own group, no login.
        run("useradd", &["--system", "-M", "-U", "-s", "/usr/sbin/nologin", name]);
        let id = |flag: &str| -> u32 {
            let o = Command::new("id").args([flag, name]).output().expect("id");
            String::from_utf8_lossy(&o.stdout).trim().parse().expect("an id")
        };
        ServiceUser { name: name.to_owned(), uid: id("-u"), gid: id("-g") }
    }
}

impl Drop for ServiceUser {
    fn drop(&mut self) {
        remove_user_domain(self.uid);
        let _ = Command::new("userdel").arg(&self.name).output();
        let _ = Command::new("groupdel").arg(&self.name).output();
    }
}

fn run(cmd: &str, args: &[&str]) {
    let o = Command::new(cmd).args(args).output().unwrap_or_else(|e| panic!("{cmd}: {e}"));
    assert!(o.status.success(), "{cmd} {args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

/// (FIFO priority, name) of every thread of `pid`.
fn fifo_threads(pid: u32) -> Vec<(i32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(format!("/proc/{pid}/task")).into_iter().flatten().flatten() {
        let Some(tid) = e.file_name().to_str().and_then(|t| t.parse::<libc::pid_t>().ok()) else { continue };
        let comm = std::fs::read_to_string(e.path().join("comm")).unwrap_or_default().trim().to_owned();
        // SAFETY: plain data written by the kernel for an existing thread id.
        let prio = unsafe {
            let mut p: libc::sched_param = std::mem::zeroed();
            let policy = libc::sched_getscheduler(tid);
            libc::sched_getparam(tid, &mut p);
            if policy == libc::SCHED_FIFO {
                p.sched_priority
            } else {
                0
            }
        };
        out.push((prio, comm));
    }
    out
}

fn status_field(pid: u32, key: &str) -> String {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    text.lines().find_map(|l| l.strip_prefix(key)).map(|v| v.trim().to_owned()).unwrap_or_default()
}

#[test]
fn the_services_run_as_an_unprivileged_user_with_what_the_units_give_and_serve_a_set_point_and_a_soak() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: making a system user needs root (CI runs as root)");
        return;
    }
    let _g = serial();
    let pid = std::process::id();
    let user = ServiceUser::make(&format!("tx-svc{pid}"));
    // What the user may read: the binaries, the configs; what it may write: the runtime
    // directory (systemd's RuntimeDirectory= gives it to User=).
    let place = std::env::temp_dir().join(format!("tactus-services-{pid}"));
    let _ = std::fs::remove_dir_all(&place);
    for d in ["", "configs", "configs/scenarios", "run"] {
        std::fs::create_dir_all(place.join(d)).expect("dir");
    }
    run("chmod", &["-R", "0755", place.to_str().expect("utf-8")]);
    for bin in ["tactusd", "tactus-sim", "tactus"] {
        std::fs::copy(bin_dir().join(bin), place.join(bin)).expect("copy a binary");
    }
    for f in
        ["configs/planar4.toml", "configs/planar4.urdf", "configs/scenarios/planar-line.toml", "configs/iiwa7.urdf"]
    {
        std::fs::copy(root().join(f), place.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
    let runtime = place.join("run");
    run("chown", &[&format!("{}:{}", user.name, user.name), runtime.to_str().expect("utf-8")]);
    // The iiwa config with the daemon refusing to run without real time, and serving the
    // user's group (root's client reaches it that way, as an operator's does).
    let config = iiwa_config_with_daemon(
        "services-config",
        &format!("priority = 80\npolicy = \"enforce\"\ngroup = {:?}", user.name),
        &place.join("configs/iiwa7.urdf"),
    );
    run("chmod", &["0644", config.to_str().expect("utf-8")]);
    let c = config.to_str().expect("utf-8");
    let runtime_env = format!("TACTUS_RUNTIME_DIR={}", runtime.display());
    // What the units give: LimitRTPRIO=99, LimitMEMLOCK=infinity, PrivateNetwork=yes,
    // User=/Group=, NoNewPrivileges=yes, CapabilityBoundingSet= (empty), no ambient set.
    let (uid, gid) = (user.uid.to_string(), user.gid.to_string());
    let grant = RealTimeGrant::on_this_host();
    eprintln!("real time by {grant:?}");
    let as_service = |with_net_namespace: bool| -> Vec<String> {
        let mut w: Vec<String> = Vec::new();
        if grant == RealTimeGrant::Limits {
            w.extend(["prlimit", "--rtprio=99", "--memlock=unlimited", "--"].map(String::from));
        }
        if with_net_namespace {
            w.extend(["unshare", "--net", "--"].map(String::from));
        }
        w.extend(["setpriv", "--reuid", &uid, "--regid", &gid, "--clear-groups", "--no-new-privs"].map(String::from));
        w.extend(grant.setpriv_caps());
        w.extend(["--", "env", "HOME=/nonexistent", &runtime_env].map(String::from));
        w
    };
    let service = as_service(true);
    let wrapper: Vec<&str> = service.iter().map(String::as_str).collect();
    let inst = instance("services");
    let mut sim =
        Proc::start_wrapped(&wrapper, &place.join("tactus-sim"), "tactus-sim", &["--config", c, "--instance", &inst]);
    let mut daemon =
        Proc::start_wrapped(&wrapper, &place.join("tactusd"), "tactusd", &["--config", c, "--instance", &inst]);
    // Root's client: its own iceoryx2 domain has no such daemon, so the group's socket.
    let root_client = |args: &[&str]| {
        Command::new(place.join("tactus"))
            .env("TACTUS_RUNTIME_DIR", &runtime)
            .args(["--instance", &inst])
            .args(args)
            .output()
            .expect("tactus")
    };
    let status = |client: &dyn Fn(&[&str]) -> std::process::Output| -> Option<serde_json::Value> {
        let o = client(&["status", "--json"]);
        o.status.success().then(|| serde_json::from_slice(&o.stdout).ok()).flatten()
    };
    let wait =
        |client: &dyn Fn(&[&str]) -> std::process::Output, what: &str, pred: &dyn Fn(&serde_json::Value) -> bool| {
            let start = std::time::Instant::now();
            loop {
                match status(client) {
                    Some(s) if pred(&s) => return s,
                    last if start.elapsed() > Duration::from_secs(20) => panic!("{what}: last status {last:?}"),
                    _ => std::thread::sleep(Duration::from_millis(50)),
                }
            }
        };
    let st = wait(&root_client, "the stack up, through the socket", &|s| s["state_seq"].as_u64().unwrap_or(0) > 0);
    assert_eq!(st["robot"], "iiwa7");
    let (sim_pid, daemon_pid) = (sim.pid().expect("sim pid"), daemon.pid().expect("daemon pid"));
    // Unprivileged, and still real-time: tactus-rt at its FIFO priority (policy = "enforce"
    // would have ended the daemon otherwise), the plant's loop above it, memory locked.
    for (pid, who) in [(sim_pid, "tactus-sim"), (daemon_pid, "tactusd")] {
        assert_eq!(status_field(pid, "Uid:").split_whitespace().next(), Some(uid.as_str()), "{who} runs as the user");
        assert_eq!(status_field(pid, "CapEff:"), grant.capabilities(), "{who} holds no other capability");
        assert_eq!(status_field(pid, "CapBnd:"), grant.capabilities(), "{who} can gain no other");
        assert_eq!(status_field(pid, "NoNewPrivs:"), "1", "{who}");
        let locked: u64 =
            status_field(pid, "VmLck:").split_whitespace().next().and_then(|v| v.parse().ok()).unwrap_or(0);
        assert!(locked > 0, "{who} locked its memory (VmLck {locked} kB)");
        let own_net = std::fs::read_link(format!("/proc/{pid}/ns/net")).expect("ns");
        assert_ne!(
            own_net,
            std::fs::read_link("/proc/self/ns/net").expect("ns"),
            "{who} has its own network namespace"
        );
    }
    let daemon_threads = fifo_threads(daemon_pid);
    assert!(daemon_threads.contains(&(80, "tactus-rt".to_owned())), "tactus-rt at FIFO 80: {daemon_threads:?}");
    let sim_threads = fifo_threads(sim_pid);
    assert!(sim_threads.iter().any(|(p, _)| *p == 90), "the plant's loop at FIFO 90: {sim_threads:?}");
    // A set-point from the user's own client (its iceoryx2 domain, the daemon's) and one
    // from root (the socket): both taken.
    let client = as_service(false);
    let user_client = |args: &[&str]| {
        Command::new(&client[0])
            .args(&client[1..])
            .arg(place.join("tactus"))
            .args(["--instance", &inst])
            .args(args)
            .current_dir(&place)
            .output()
            .expect("the user's tactus")
    };
    let o = user_client(&["move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]);
    assert!(o.status.success(), "the user's move: {}", String::from_utf8_lossy(&o.stderr));
    let st = wait(&root_client, "the press", &|s| {
        s["phase"] == "contact" && (s["force_n"].as_f64().unwrap_or(0.0) - 5.0).abs() < 0.5
    });
    assert_eq!(st["fault"], serde_json::Value::Null, "{st}");
    let o = root_client(&["move", "point", "0.56,-0.068,0.1", "--force", "0"]);
    assert!(o.status.success(), "root's move: {}", String::from_utf8_lossy(&o.stderr));
    // Arrived, to within 1 cm: in free space the normal coordinate follows the path's
    // velocity only (the phase's normal speed is the force law with Fd = 0), so a line begun
    // right after a press ends a few millimetres off along the normal (3.9 mm seen).
    let st = wait(&user_client, "the arrival, seen by the user's client", &|s| {
        s["approach"]["active"] == false && (s["tcp"][2].as_f64().unwrap_or(0.0) - 0.1).abs() < 1e-2
    });
    assert_eq!(st["rt_allocations"].as_u64(), Some(0), "{st}");
    assert_eq!(st["fault"], serde_json::Value::Null, "{st}");
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
    assert_eq!(sim.stop(), Some(0), "{}", sim.log_text());
    // A soak as the user, with the units' limits: its own stack, real time, no allocation.
    let soak = user_client(&["soak", "--duration", "3", "--floor-duration", "1", "--json"]);
    let text = String::from_utf8_lossy(&soak.stdout).into_owned();
    let report: serde_json::Value = serde_json::from_str(text.trim())
        .unwrap_or_else(|e| panic!("{e}: {text}{}", String::from_utf8_lossy(&soak.stderr)));
    assert!(report["states"].as_u64().unwrap_or(0) > 2000, "{report}");
    assert_eq!(report["rt_allocations"].as_u64(), Some(0), "{report}");
    eprintln!("soak as {}: exit {:?}, {}", user.name, soak.status.code(), report);
    drop(user);
    let _ = std::fs::remove_dir_all(&place);
}

#[test]
fn a_daemon_without_the_limits_it_needs_names_them_and_exits_4_under_enforce() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: making a system user needs root (CI runs as root)");
        return;
    }
    let _g = serial();
    let pid = std::process::id();
    let user = ServiceUser::make(&format!("tx-lim{pid}"));
    let place = std::env::temp_dir().join(format!("tactus-limits-{pid}"));
    std::fs::create_dir_all(place.join("configs")).expect("dir");
    run("chmod", &["-R", "0755", place.to_str().expect("utf-8")]);
    std::fs::copy(bin_dir().join("tactusd"), place.join("tactusd")).expect("copy");
    std::fs::copy(root().join("configs/iiwa7.urdf"), place.join("configs/iiwa7.urdf")).expect("copy");
    let config = iiwa_config_with_daemon(
        "limits-config",
        "priority = 80\npolicy = \"enforce\"",
        &place.join("configs/iiwa7.urdf"),
    );
    run("chmod", &["0644", config.to_str().expect("utf-8")]);
    // Limits are only ever lowered here (root may lower them anywhere).
    let daemon = |memlock: &str, caps: &str| {
        Command::new("prlimit")
            .args(["--rtprio=0".to_owned(), format!("--memlock={memlock}"), "--".into()])
            .args(["setpriv", "--reuid", &user.name, "--regid", &user.name, "--clear-groups", "--no-new-privs"])
            .args(["--inh-caps", "--ambient-caps", "--bounding-set"].map(|o| format!("{o}={caps}")))
            .arg("--")
            .arg(place.join("tactusd"))
            .args(["--config", config.to_str().expect("utf-8"), "--instance", &instance("limits")])
            .output()
            .expect("tactusd")
    };
    // No memory lock allowed: the first thing it needs, named.
    let o = daemon("0", "-all");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains("mlockall refused") && err.contains("LimitMEMLOCK=infinity") && err.contains("now 0"),
        "{err}"
    );
    // Memory locked (CAP_IPC_LOCK), but RLIMIT_RTPRIO 0: SCHED_FIFO refused, its limit named.
    let o = daemon("0", "-all,+ipc_lock");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains("SCHED_FIFO priority 80 refused") && err.contains("LimitRTPRIO=80") && err.contains("now 0"),
        "{err}"
    );
    drop(user);
    let _ = std::fs::remove_dir_all(Path::new(&place));
}
