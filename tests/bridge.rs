//! `tactus-bridge` between two hosts made on this machine: two network namespaces (a
//! "cell" running tactus-sim, tactusd and tactus-bridge; a "control room" running the
//! router and a zenoh client that no one here wrote, the `eclipse-zenoh` package, with
//! ROS 2's Jazzy definitions from `rosbags`), a veth link between them, certificates
//! made here (mTLS), and the router's access control from the shipped
//! `configs/zenoh/router.json5`. Needs root (namespaces); CI runs as root.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use tactus_system_tests::{instance, root, run_checked, serial, status, wait_for, Proc, Scratch};

fn ip(args: &[&str]) {
    run_checked(&format!("ip {}", args.join(" ")), Command::new("ip").args(args));
}

/// The namespaces and their link; removed when dropped (the veth goes with them).
struct Hosts {
    cell: String,
    room: String,
    cell_if: String,
}

impl Hosts {
    const CELL_IP: &'static str = "10.77.0.1";
    const ROOM_IP: &'static str = "10.77.0.2";

    fn make() -> Hosts {
        let tag = std::process::id() % 100_000;
        let h = Hosts { cell: format!("tx-cell-{tag}"), room: format!("tx-room-{tag}"), cell_if: format!("txc{tag}") };
        let room_if = format!("txr{tag}");
        ip(&["netns", "add", &h.cell]);
        ip(&["netns", "add", &h.room]);
        ip(&["link", "add", &h.cell_if, "type", "veth", "peer", "name", &room_if]);
        ip(&["link", "set", &h.cell_if, "netns", &h.cell]);
        ip(&["link", "set", &room_if, "netns", &h.room]);
        ip(&["-n", &h.cell, "addr", "add", &format!("{}/24", Self::CELL_IP), "dev", &h.cell_if]);
        ip(&["-n", &h.room, "addr", "add", &format!("{}/24", Self::ROOM_IP), "dev", &room_if]);
        for (ns, dev) in [(&h.cell, &h.cell_if), (&h.room, &room_if)] {
            ip(&["-n", ns, "link", "set", "lo", "up"]);
            ip(&["-n", ns, "link", "set", dev, "up"]);
        }
        h
    }

    /// Cuts (`false`) or restores (`true`) the cell's link.
    fn link(&self, up: bool) {
        ip(&["-n", &self.cell, "link", "set", &self.cell_if, if up { "up" } else { "down" }]);
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in [&self.cell, &self.room] {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// A CA, the certificates it signs, and one it does not (a rogue's).
fn make_pki(dir: &Path) {
    use rcgen::{
        BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair, KeyUsagePurpose, SanType,
    };
    let write = |name: &str, text: String| std::fs::write(dir.join(name), text).expect("write a PEM file");
    let ca = |cn: &str| {
        let key = KeyPair::generate().expect("CA key");
        let mut p = CertificateParams::new(Vec::<String>::new()).expect("CA params");
        p.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        p.distinguished_name.push(DnType::CommonName, cn);
        p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
        let cert = p.self_signed(&key).expect("self-sign the CA");
        (cert, key)
    };
    let (ca_cert, ca_key) = ca("tactus test CA");
    let (rogue_cert, rogue_key) = ca("somebody else's CA");
    write("ca.pem", ca_cert.pem());
    let leaf = |cn: &str, ip: Option<&str>, issuer: (&rcgen::Certificate, &KeyPair), file: &str| {
        let key = KeyPair::generate().expect("key");
        let mut p = CertificateParams::new(Vec::<String>::new()).expect("params");
        p.distinguished_name.push(DnType::CommonName, cn);
        p.subject_alt_names = match ip {
            Some(ip) => vec![SanType::IpAddress(ip.parse().expect("IP"))],
            None => vec![SanType::DnsName(cn.try_into().expect("DNS name"))],
        };
        p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
        let cert = p.signed_by(&key, issuer.0, issuer.1).expect("sign");
        write(&format!("{file}.pem"), cert.pem());
        write(&format!("{file}.key"), key.serialize_pem());
    };
    leaf("router", Some(Hosts::ROOM_IP), (&ca_cert, &ca_key), "router");
    for cn in ["bridge-cell1", "control-room", "visitor", "intruder"] {
        leaf(cn, None, (&ca_cert, &ca_key), cn);
    }
    leaf("control-room", None, (&rogue_cert, &rogue_key), "rogue");
}

/// A shipped config file with `(from, to)` replaced, written to `to_path`.
fn shipped(file: &str, replace: &[(&str, &str)], to_path: &Path) {
    let mut text = std::fs::read_to_string(root().join(file)).expect("read a shipped config");
    for (from, to) in replace {
        assert!(text.contains(from), "{file} no longer has `{from}`");
        text = text.replace(from, to);
    }
    std::fs::write(to_path, text).expect("write a config");
}

/// The control room's Python: a venv with the two packages from the registry.
fn python() -> PathBuf {
    let dir = root().join("target/bridge-venv");
    let py = dir.join("bin/python");
    if !py.exists() {
        run_checked("python3 -m venv", Command::new("python3").args(["-m", "venv"]).arg(&dir));
        run_checked(
            "pip install eclipse-zenoh rosbags",
            Command::new(&py).args(["-m", "pip", "install", "-q", "eclipse-zenoh==1.10.2", "rosbags==0.11.9"]),
        );
    }
    py
}

struct Room<'a> {
    python: PathBuf,
    netns: &'a str,
    pki: &'a Path,
    instance: &'a str,
}

impl Room<'_> {
    /// Runs control_room.py as `who` (a certificate's file stem), returns its JSON.
    fn run(&self, who: &str, args: &[&str]) -> serde_json::Value {
        let p = |f: String| self.pki.join(f).to_str().expect("UTF-8").to_owned();
        let endpoint = format!("tls/{}:7447", Hosts::ROOM_IP);
        let out = Command::new("ip")
            .args(["netns", "exec", self.netns])
            .arg(&self.python)
            .arg(root().join("tests/bridge/control_room.py"))
            .args(args)
            .args(["--endpoint", &endpoint, "--ca", &p("ca.pem".into())])
            .args(["--cert", &p(format!("{who}.pem")), "--key", &p(format!("{who}.key"))])
            .args(["--host", "cell1", "--instance", self.instance])
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .output()
            .expect("run control_room.py");
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "control_room.py {args:?} as {who} failed:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_str(stdout.trim())
            .unwrap_or_else(|e| panic!("control_room.py printed no JSON ({e}): {stdout}"))
    }

    fn request(&self, who: &str, key_peer: &str, payload: &str) -> Vec<serde_json::Value> {
        let v = self.run(who, &["request", "--key-peer", key_peer, "--payload", payload, "--timeout", "3"]);
        v["replies"].as_array().cloned().unwrap_or_default()
    }
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// Misses, ticks and the daemon's measured wake stalls (ticks that woke half a period late:
/// the host took the CPU from a SCHED_FIFO thread on its own CPU) so far.
fn misses(inst: &str) -> (u64, u64, u64) {
    let s = status(inst).expect("status");
    (
        s["misses"].as_u64().unwrap_or(u64::MAX),
        s["seq"].as_u64().unwrap_or(0),
        s["rt_wake_stalls"].as_u64().unwrap_or(0),
    )
}

#[test]
fn a_control_room_on_another_host_reads_the_cell_and_only_a_listed_certificate_commands() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: making network namespaces needs root (CI runs as root)");
        return;
    }
    let _g = serial();
    let py = python();
    let inst = instance("bridge");
    let dir = Scratch::new("bridge", "d");
    std::fs::create_dir_all(dir.join("zenoh")).expect("scratch dir");
    let pki = dir.join("pki");
    std::fs::create_dir_all(&pki).expect("pki dir");
    make_pki(&pki);
    let pki_prefix = format!("{}/", pki.display());
    let router_listen = format!("tls/{}:7447", Hosts::ROOM_IP);
    shipped(
        "configs/zenoh/router.json5",
        &[("/etc/tactus/pki/", &pki_prefix), ("tls/0.0.0.0:7447", &router_listen)],
        &dir.join("router.json5"),
    );
    shipped(
        "configs/zenoh/bridge.json5",
        &[("/etc/tactus/pki/", &pki_prefix), ("router.lab", Hosts::ROOM_IP)],
        &dir.join("zenoh/bridge.json5"),
    );
    // The shipped bridge config as it is: every local instance, found as it starts.
    shipped("configs/bridge.toml", &[], &dir.join("bridge.toml"));

    let hosts = Hosts::make();
    let room = Room { python: py, netns: &hosts.room, pki: &pki, instance: &inst };
    let router_cfg = dir.join("router.json5");
    let mut router = Proc::start_in_netns(
        &hosts.room,
        "tactus-bridge",
        &["router", "--zenoh-config", router_cfg.to_str().expect("UTF-8")],
    );
    router.wait_for_log("zenoh router up", Duration::from_secs(10));

    // The cell: the planar arm at 1 kHz, then the bridge.
    let mut sim =
        Proc::start_in_netns(&hosts.cell, "tactus-sim", &["--config", "configs/planar4.toml", "--instance", &inst]);
    let mut daemon =
        Proc::start_in_netns(&hosts.cell, "tactusd", &["--config", "configs/planar4.toml", "--instance", &inst]);
    wait_for(&inst, Duration::from_secs(20), |s| s["state_seq"].as_u64().unwrap_or(0) > 0);
    // Misses without the bridge, then with it streaming every tick to the control room.
    std::thread::sleep(Duration::from_secs(1));
    // 60 s each (the issue's run: no tick and no order missing in 60 s at 1 kHz through
    // the router over TLS); TACTUS_BRIDGE_SOAK_S shortens both halves while developing.
    let soak: f64 = std::env::var("TACTUS_BRIDGE_SOAK_S").ok().and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let (m0, s0, _) = misses(&inst);
    std::thread::sleep(Duration::from_secs_f64(soak));
    let (m1, s1, stalls1) = misses(&inst);
    let bridge_cfg = dir.join("bridge.toml");
    let mut bridge =
        Proc::start_in_netns(&hosts.cell, "tactus-bridge", &["--config", bridge_cfg.to_str().expect("UTF-8")]);
    // It finds the instance, answers its queries and has its description.
    let found = Instant::now();
    let ready = |log: &str, what: &str| log.lines().any(|l| l.contains(what) && l.contains(inst.as_str()));
    while !(ready(&bridge.log_text(), "answering queries") && ready(&bridge.log_text(), "description")) {
        assert!(found.elapsed() < Duration::from_secs(20), "the bridge did not serve {inst}:\n{}", bridge.log_text());
        std::thread::sleep(Duration::from_millis(100));
    }

    // The control room reads for the soak's length while the cell takes orders (a hold
    // every second: each one an order on the orders stream).
    let at_start = status(&inst).expect("status");
    let accepted_at_start = at_start["accepted"].as_u64().unwrap_or(0);
    let (seq_at_start, read_begun) = (at_start["seq"].as_u64().unwrap_or(0), Instant::now());
    let read = std::thread::scope(|scope| {
        let reader = scope.spawn(|| room.run("intruder", &["read", "--seconds", &soak.to_string()]));
        let begun = Instant::now();
        // (The reader's Python and its session take a second or two to start.)
        std::thread::sleep(Duration::from_secs(3));
        while begun.elapsed().as_secs_f64() < soak - 1.0 {
            let out = tactus_system_tests::tactus(&["--instance", &inst, "hold"]);
            assert!(out.status.success(), "hold: {}", String::from_utf8_lossy(&out.stderr));
            std::thread::sleep(Duration::from_secs(1));
        }
        reader.join().expect("the control room's reader")
    });
    let at_end = status(&inst).expect("status");
    let orders_given = at_end["accepted"].as_u64().unwrap_or(0) - accepted_at_start;
    // The cell's own tick rate over the read, measured in the same run: on a host that
    // stalls the plant, the trace can carry no more ticks than the cell made.
    let cell_rate =
        at_end["seq"].as_u64().unwrap_or(0).saturating_sub(seq_at_start) as f64 / read_begun.elapsed().as_secs_f64();
    let (m2, s2, stalls2) = misses(&inst);
    println!("control room read: {read}");
    println!("bridge: {}", read["telemetry"]["last"]["bridge"]);
    println!("misses: {} in {} ticks without the bridge, {} in {} ticks with it", m1 - m0, s1 - s0, m2 - m1, s2 - s1);
    // Telemetry at its configured rate (50 Hz), with bounded latency; what the network
    // dropped of it (drop, newest wins) is counted by the reader's miss listener and by
    // the gaps in the bridge's numbering alike.
    let tel = &read["telemetry"];
    let rate = f(&tel["rate_hz"]);
    assert!((40.0..=52.0).contains(&rate), "telemetry at {rate} Hz, configured 50: {tel}");
    assert!(tel["encoding"].as_str().unwrap_or("").contains("tactus.status.v1"), "{tel}");
    assert!(f(&tel["latency_ms"]["p99"]) < 50.0, "telemetry latency: {tel}");
    assert_eq!(tel["last"]["instance"], inst.as_str());
    let dropped = &tel["dropped"];
    assert_eq!(dropped["missing"], dropped["reported_missed"], "telemetry lost unreported: {dropped}");
    // Every tick and every order arrives: none lost before the bridge, none refused by
    // zenoh, and none missing at the reader (what the network lost, the reader took back
    // from the bridge's cache), never out of order or twice.
    let trace = &read["trace"];
    assert!(cell_rate > 500.0, "the cell ticked at {cell_rate:.0} Hz, configured 1 kHz");
    assert!(
        f(&trace["rate_hz"]) > 0.9 * cell_rate,
        "trace at {} Hz, the cell ticked at {cell_rate:.0} Hz: {trace}",
        trace["rate_hz"]
    );
    let bridge_side = &tel["last"]["bridge"];
    assert_eq!(bridge_side["ticks_lost_before_bridge"].as_u64(), Some(0), "{bridge_side}");
    assert_eq!(bridge_side["put_errors"].as_u64(), Some(0), "{bridge_side}");
    for (stream, v) in [("trace", trace), ("orders", &read["orders"])] {
        assert_eq!(v["missing"].as_u64(), Some(0), "{stream}: lost on the way: {v}");
        assert_eq!(v["reported_missed"].as_u64(), Some(0), "{stream}: a miss reported: {v}");
        assert_eq!(v["out_of_order"].as_u64(), Some(0), "{stream}: out of order: {v}");
        assert_eq!(v["duplicates"].as_u64(), Some(0), "{stream}: twice: {v}");
    }
    assert!(trace["ticks"].as_f64().unwrap_or(0.0) >= 0.9 * soak * cell_rate, "trace: {trace}");
    assert!(orders_given >= 1, "no order was given during the read");
    assert_eq!(read["orders"]["count"].as_u64(), Some(orders_given), "orders given {orders_given}: {}", read["orders"]);
    // A reader that stops reading for longer than the bridge keeps ticks (8 s against
    // recovery_ticks = 5000, 5 s at 1 kHz) is told what it missed, by its miss listener,
    // tick for tick; one reading beside it at the same time misses nothing, and the bridge
    // loses nothing before it: a stalled subscriber costs only itself.
    let (stalled, beside) = std::thread::scope(|scope| {
        let stalled = scope.spawn(|| {
            room.run(
                "intruder",
                &["read", "--seconds", "14", "--stall-after", "2", "--stall-for", "8", "--linger", "2"],
            )
        });
        let beside = room.run("intruder", &["read", "--seconds", "14", "--linger", "2"]);
        (stalled.join().expect("the stalled reader"), beside)
    });
    println!("stalled reader: {}", stalled["trace"]);
    println!("reader beside it: {}", beside["trace"]);
    let st = &stalled["trace"];
    let missed = st["missing"].as_u64().unwrap_or(0);
    assert!(missed > 0, "an 8 s stall past a 5 s cache missed nothing: {st}");
    assert_eq!(st["reported_missed"].as_u64(), Some(missed), "the stalled reader's misses, unreported: {st}");
    assert_eq!(st["out_of_order"].as_u64(), Some(0), "{st}");
    let bt = &beside["trace"];
    assert_eq!(bt["missing"].as_u64(), Some(0), "the reader beside a stalled one lost ticks: {bt}");
    // It read through the whole stall: every tick the stalled reader missed came to it (the
    // count of ticks depends on how fast the host let the cell tick; the span does not).
    let span = |v: &serde_json::Value, i: usize| v["missing_span"][i].as_u64().unwrap_or(0);
    let (first_missed, last_missed) = (span(st, 0), span(st, 1));
    assert!(
        bt["first"].as_u64().unwrap_or(u64::MAX) <= first_missed && bt["last"].as_u64().unwrap_or(0) >= last_missed,
        "the reader beside did not read through the stall ({first_missed}..={last_missed} missed): {bt}"
    );
    let bridge_then = &beside["telemetry"]["last"]["bridge"];
    assert_eq!(bridge_then["ticks_lost_before_bridge"].as_u64(), Some(0), "{bridge_then}");
    assert!(
        bridge_then["ticks_resent"].as_u64().unwrap_or(0) > 0,
        "the stalled reader took nothing back: {bridge_then}"
    );

    // Queries: status, URDF, config, the bridge itself.
    assert_eq!(read["status"]["value"]["mode"].as_str().map(|m| m != "unknown"), Some(true), "{}", read["status"]);
    assert!(read["urdf"]["robot"].as_bool().unwrap_or(false), "{}", read["urdf"]);
    assert!(read["config"]["has_controller"].as_bool().unwrap_or(false), "{}", read["config"]);
    let served = read["bridge"]["instances"].as_array().cloned().unwrap_or_default();
    assert!(served.iter().any(|i| i == inst.as_str()), "the bridge did not find {inst}: {}", read["bridge"]);
    assert_eq!(read["bridge"]["schema"], "tactus.bridge.v1");
    // ROS 2: every topic's samples decode with the Jazzy definitions under the RIHS01
    // hash rosbags computes, with rmw_zenoh's attachment, and the publishers are announced.
    let ros = &read["ros2"];
    for leaf in ["joint_states", "wrench", "tcp_pose", "target"] {
        let t = &ros[leaf];
        assert!(t["samples"].as_u64().unwrap_or(0) >= 100, "{leaf}: {t}");
        assert_eq!(t["decode_errors"], serde_json::json!([]), "{leaf}: {t}");
        assert_eq!(t["attachment_len"].as_u64(), Some(33), "{leaf}: {t}");
        // The chain's base link (configs/planar4.toml: base_link = "base").
        assert_eq!(t["frame_id"], "base", "{leaf}: {t}");
    }
    let js = &ros["joint_states"];
    assert_eq!(js["names"].as_array().map(Vec::len), Some(4), "{js}");
    assert!((f(&ros["tcp_pose"]["quat_norm"]) - 1.0).abs() < 1e-9, "{}", ros["tcp_pose"]);
    let tokens = read["ros2_tokens"].as_array().cloned().unwrap_or_default();
    let joint_topic =
        format!("%tactus%cell1%{}%joint_states/sensor_msgs::msg::dds_::JointState_", inst.replace('-', "_"));
    assert!(
        tokens.iter().any(|t| t.as_str().unwrap_or("").contains(&joint_topic)),
        "no publisher token {joint_topic}: {tokens:?}"
    );
    // No cost to the loop: no more misses with the bridge streaming than without, but for
    // those the daemon's own wake stalls explain (the soak's rule; CI once saw 4 misses and
    // 13 stalls in the bridge's half on a host that stalled everything that hour).
    let stalls = stalls2 - stalls1;
    assert!(
        m2 - m1 <= (m1 - m0) + 2 + stalls,
        "misses {} with the bridge ({stalls} explained by the daemon's wake stalls), {} without",
        m2 - m1,
        m1 - m0
    );

    // Commanding. The listed certificate moves the arm 2 cm along x.
    let st = status(&inst).expect("status");
    let tcp: Vec<f64> = st["tcp"].as_array().expect("tcp").iter().map(f).collect();
    let target = [tcp[0] + 0.02, tcp[1], 0.0];
    let accepted_before = st["accepted"].as_u64().unwrap_or(0);
    let mv = serde_json::json!({"kind": "move", "setpoint": {
        "path": {"kind": "line", "from": [tcp[0], tcp[1], 0.0], "to": target, "duration": 1.0},
        "force": {"kind": "constant", "newtons": 0.0}, "normal": [0.0, 1.0, 0.0]}})
    .to_string();
    let r = room.request("control-room", "control-room", &mv);
    assert_eq!(r.len(), 1, "{r:?}");
    assert_eq!(r[0]["ok"]["accepted"], true, "{r:?}");
    assert_eq!(r[0]["ok"]["peer"], "control-room");
    let at = wait_for(&inst, Duration::from_secs(10), |s| {
        let p = &s["tcp"];
        (f(&p[0]) - target[0]).abs() < 1e-3 && (f(&p[1]) - target[1]).abs() < 1e-3
    });
    assert_eq!(at["accepted"].as_u64(), Some(accepted_before + 1), "{at}");
    assert!(bridge.log_text().contains("remote request accepted"), "the bridge logs the peer's request");
    // A bad request from the listed peer: the reason, and the daemon never saw it.
    let r = room.request("control-room", "control-room", r#"{"kind":"move"}"#);
    assert_eq!(r[0]["ok"]["accepted"], false, "{r:?}");
    assert!(r[0]["ok"]["reason"].as_str().unwrap_or("").contains("setpoint"), "{r:?}");
    // The daemon's own validation, exactly as for a local client: a negative force.
    let r =
        room.request("control-room", "control-room", r#"{"kind":"force","force":{"kind":"constant","newtons":-3.0}}"#);
    assert_eq!(r[0]["ok"]["accepted"], false, "{r:?}");
    let local = tactus_system_tests::tactus(&["--instance", &inst, "force", "set", "--", "-3"]);
    let local_reason = String::from_utf8_lossy(&local.stderr).to_string();
    let remote_reason = r[0]["ok"]["reason"].as_str().unwrap_or("?").to_owned();
    assert!(local_reason.contains(&remote_reason), "remote `{remote_reason}` vs local `{local_reason}`");
    // A target beyond the arm's reach, refused by the same resolve as a local one.
    let far = r#"{"kind":"move","setpoint":{"path":{"kind":"hold","point":[5.0,0.0,0.0]},
        "force":{"kind":"constant","newtons":0.0},"normal":[0.0,1.0,0.0]}}"#;
    let r = room.request("control-room", "control-room", far);
    assert_eq!(r[0]["ok"]["accepted"], false, "{r:?}");
    let remote_reason = r[0]["ok"]["reason"].as_str().unwrap_or("?").to_owned();
    assert!(remote_reason.starts_with("target (5, 0, 0) is 5 m from the shoulder; planar4 reaches 0.4 m"), "{r:?}");
    let local = tactus_system_tests::tactus(&["--instance", &inst, "move", "point", "5,0"]);
    assert_eq!(local.status.code(), Some(4));
    assert!(
        String::from_utf8_lossy(&local.stderr).contains(&remote_reason),
        "{}",
        String::from_utf8_lossy(&local.stderr)
    );
    // A certificate the router knows but the bridge does not list: refused with the reason.
    let r = room.request("visitor", "visitor", &mv);
    println!("visitor: {r:?}");
    assert_eq!(r.len(), 1, "{r:?}");
    assert_eq!(r[0]["ok"]["accepted"], false, "{r:?}");
    assert!(r[0]["ok"]["reason"].as_str().unwrap_or("").contains("`visitor` may not command"), "{r:?}");
    // An intruder using the listed peer's key, or its own: the router's access control
    // drops the query; nothing reaches the bridge or the daemon.
    for key in ["control-room", "intruder"] {
        let r = room.request("intruder", key, &mv);
        println!("intruder on request/{key}: {r:?}");
        assert!(r.iter().all(|x| x["ok"].is_null()), "the intruder got an answer on {key}: {r:?}");
    }
    assert!(
        !bridge.log_text().contains("intruder"),
        "an intruder's request reached the bridge:\n{}",
        bridge.log_text()
    );
    // A certificate from another CA does not get a session that sees anything.
    let rogue = room.run("rogue", &["connect"]);
    println!("rogue certificate: {rogue}");
    assert_ne!(rogue["status"], true, "a rogue certificate reached the status: {rogue}");
    // Rate: a burst past the limit is refused by name.
    let burst = room.run(
        "control-room",
        &[
            "request",
            "--key-peer",
            "control-room",
            "--payload",
            r#"{"kind":"hold"}"#,
            "--timeout",
            "3",
            "--repeat",
            "12",
        ],
    );
    let replies = burst["replies"].as_array().cloned().unwrap_or_default();
    let limited =
        replies.iter().filter(|x| x["ok"]["reason"].as_str().unwrap_or("").contains("requests at once")).count();
    println!("12 holds at once: {} replies, {limited} refused by the rate", replies.len());
    assert!(limited >= 1, "12 requests at once passed a burst of 5: {replies:?}");
    let accepted_cmds = status(&inst).expect("status")["accepted"].as_u64().unwrap_or(0);

    // The link is cut: the arm holds its last accepted set-point; restored: the bridge
    // reconnects and serves again, and nothing is replayed.
    hosts.link(false);
    let cut = Instant::now();
    std::thread::sleep(Duration::from_secs(5));
    // Truly cut: the control room hears nothing.
    let during = room.run("control-room", &["read", "--seconds", "1"]);
    assert_eq!(
        during["telemetry"]["samples"].as_u64(),
        Some(0),
        "telemetry through a cut link: {}",
        during["telemetry"]
    );
    let held = status(&inst).expect("status");
    assert!((f(&held["tcp"][0]) - target[0]).abs() < 1e-3, "the arm left its set-point while cut off: {held}");
    assert!(bridge.running(), "the bridge exited when its link was cut");
    hosts.link(true);
    let back = Instant::now();
    let mut again = serde_json::Value::Null;
    while back.elapsed() < Duration::from_secs(20) {
        again = room.run("control-room", &["read", "--seconds", "1"]);
        if again["telemetry"]["samples"].as_u64().unwrap_or(0) > 10 {
            break;
        }
    }
    println!(
        "cut for {:.1} s; telemetry again {:.1} s after the restore",
        back.duration_since(cut).as_secs_f64(),
        back.elapsed().as_secs_f64()
    );
    assert!(again["telemetry"]["samples"].as_u64().unwrap_or(0) > 10, "no telemetry after the link came back: {again}");
    let after = status(&inst).expect("status");
    assert_eq!(after["accepted"].as_u64(), Some(accepted_cmds), "a request was replayed after the reconnect: {after}");
    assert!((f(&after["tcp"][0]) - target[0]).abs() < 1e-3, "{after}");
    let r = room.request("control-room", "control-room", r#"{"kind":"hold"}"#);
    assert_eq!(r[0]["ok"]["accepted"], true, "commanding after the reconnect: {r:?}");

    assert_eq!(bridge.stop(), Some(0), "bridge exit");
    assert_eq!(daemon.stop(), Some(0));
    assert_eq!(sim.stop(), Some(0));
    assert_eq!(router.stop(), Some(0));
    let _ = std::fs::remove_dir_all(&*dir);
}

#[test]
fn the_bridge_checks_its_shipped_config_and_refuses_a_bad_one_by_name() {
    let bridge = tactus_system_tests::bin_dir().join("tactus-bridge");
    let ok =
        Command::new(&bridge).current_dir(root()).args(["--config", "configs/bridge.toml", "--check-config"]).output();
    let ok = ok.expect("run tactus-bridge");
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let shown = String::from_utf8_lossy(&ok.stdout);
    assert!(shown.contains("control-room") && shown.contains("bridge.json5"), "{shown}");
    let bad = Scratch::new("bridge-bad", "toml");
    std::fs::write(&*bad, "[bridge]\nhost = \"cell1\"\ntelemetry_hz = 5000.0\n").expect("write");
    let out = Command::new(&bridge).args(["--config", bad.to_str().expect("UTF-8"), "--check-config"]).output();
    let out = out.expect("run tactus-bridge");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bridge.telemetry_hz = 5000") && err.contains("(0, 1000]"), "{err}");
    // A zenoh config that zenoh itself refuses is named too.
    let dir = Scratch::new("bridge-badz", "d");
    std::fs::create_dir_all(&*dir).expect("dir");
    std::fs::write(dir.join("z.json5"), "{ mode: \"satellite\" }").expect("write");
    std::fs::write(dir.join("b.toml"), "[bridge]\nhost = \"h\"\nzenoh_config = \"z.json5\"\n").expect("write");
    let out = Command::new(&bridge)
        .args(["--config", dir.join("b.toml").to_str().expect("UTF-8"), "--check-config"])
        .output();
    let out = out.expect("run tactus-bridge");
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("z.json5"), "{}", String::from_utf8_lossy(&out.stderr));
    let _ = std::fs::remove_dir_all(&*dir);
}
