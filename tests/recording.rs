//! Recordings and the live view, as a user runs them: tactus-sim, tactusd, `tactus record
//! run.mcap` and `tactus view` as real processes over real iceoryx2; the file read back by
//! the `mcap` crate's reader, every protobuf message decoded with prost-reflect from the
//! schema in the file (no Foxglove or Tactus types), the live view by the Foxglove
//! WebSocket protocol's reference client (`@foxglove/ws-protocol` from npm, run by node).

use prost_reflect::{DescriptorPool, DynamicMessage, ReflectMessage, Value as PValue};
use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};
use tactus_scope::read::{read_file, Contents};
use tactus_scope::topics;
use tactus_system_tests::{instance, root, serial, status, tactus, wait_for, Proc, Scratch};

fn u(v: &serde_json::Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

/// Every protobuf message of `contents` decoded by the schema the file carries; the
/// decoded messages by topic.
fn decode_protobuf(contents: &Contents) -> BTreeMap<String, Vec<DynamicMessage>> {
    let mut out: BTreeMap<String, Vec<DynamicMessage>> = BTreeMap::new();
    for m in contents.messages.iter().filter(|m| m.message_encoding == "protobuf") {
        assert_eq!(m.schema_encoding, "protobuf", "{}", m.topic);
        let (_, schema) = &contents.schemas[&m.schema_name];
        let pool = DescriptorPool::decode(schema.as_slice())
            .unwrap_or_else(|e| panic!("{}: schema {} is no FileDescriptorSet: {e}", m.topic, m.schema_name));
        let desc =
            pool.get_message_by_name(&m.schema_name).unwrap_or_else(|| panic!("{} not in its schema", m.schema_name));
        let msg = DynamicMessage::decode(desc, m.data.as_slice())
            .unwrap_or_else(|e| panic!("{} message {} does not decode: {e}", m.topic, m.sequence));
        out.entry(m.topic.clone()).or_default().push(msg);
    }
    out
}

fn field<'a>(m: &'a DynamicMessage, name: &str) -> std::borrow::Cow<'a, PValue> {
    m.get_field_by_name(name).unwrap_or_else(|| panic!("{} has no field {name}", m.descriptor().full_name()))
}

fn f64_of(m: &DynamicMessage, name: &str) -> f64 {
    field(m, name).as_f64().unwrap_or_else(|| panic!("{name} is not a double"))
}

fn vec3(m: &DynamicMessage, name: &str) -> nalgebra::Vector3<f64> {
    let v = field(m, name);
    let v = v.as_message().unwrap_or_else(|| panic!("{name} is not a message"));
    nalgebra::Vector3::new(f64_of(v, "x"), f64_of(v, "y"), f64_of(v, "z"))
}

fn quat(m: &DynamicMessage, name: &str) -> nalgebra::UnitQuaternion<f64> {
    let v = field(m, name);
    let q = v.as_message().unwrap_or_else(|| panic!("{name} is not a message"));
    nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        f64_of(q, "w"),
        f64_of(q, "x"),
        f64_of(q, "y"),
        f64_of(q, "z"),
    ))
}

/// The pose of `link` in `base` from one decoded `FrameTransforms`.
fn compose(tf: &DynamicMessage, base: &str, link: &str) -> nalgebra::Isometry3<f64> {
    let mut parent_of = BTreeMap::new();
    for t in field(tf, "transforms").as_list().expect("transforms is a list") {
        let t = t.as_message().expect("a FrameTransform");
        let child = field(t, "child_frame_id").as_str().expect("child").to_owned();
        let parent = field(t, "parent_frame_id").as_str().expect("parent").to_owned();
        let pose = nalgebra::Isometry3::from_parts(vec3(t, "translation").into(), quat(t, "rotation"));
        parent_of.insert(child, (parent, pose));
    }
    let mut pose = nalgebra::Isometry3::identity();
    let mut at = link.to_owned();
    while at != base {
        let (parent, p) = parent_of.get(&at).unwrap_or_else(|| panic!("no transform to {at}"));
        pose = p * pose;
        at = parent.clone();
    }
    pose
}

/// A 30 s run at 1 kHz recorded with `tactus record run.mcap`: the file holds every tick
/// the daemon made (its count equals the daemon's, no gap in the tick numbers or the
/// channel's sequence), `trace_dropped` = 0, every channel decodes with an independent
/// reader, the transforms compose to the tick's TCP, the URDF and config are attached,
/// the accepted set-point is there as requested and as resolved, and `tactus plot`
/// draws the file.
#[test]
fn a_30_s_run_at_1_khz_is_recorded_tick_for_tick() {
    let _g = serial();
    let inst = instance("rec");
    let config = root().join("configs/planar4.toml");
    let c = config.to_str().expect("utf-8");
    let file = Scratch::new("run", "mcap");
    let _ = std::fs::remove_file(&file);
    let daemon = Proc::start("tactusd", &["--config", c, "--instance", &inst]);
    let f = file.to_str().expect("utf-8");
    let mut recorder = Proc::start("tactus", &["--instance", &inst, "record", f]);
    recorder.wait_for_log("recording instance", Duration::from_secs(10));
    let mut sim = Proc::start("tactus-sim", &["--config", c, "--instance", &inst]);
    wait_for(&inst, Duration::from_secs(20), |s| u(s, "state_seq") > 0);
    let o = tactus(&[
        "--instance",
        &inst,
        "move",
        "point",
        "0.3,0.0,0.0",
        "--force",
        "5",
        "--normal",
        "0,1,0",
        "--surface-margin",
        "0.005",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let running = Instant::now();
    std::thread::sleep(Duration::from_secs(30));
    let during = status(&inst).expect("status");
    assert_eq!(during["mode"], "running", "{during}");
    assert_eq!(u(&during, "rt_allocations"), 0, "the ring costs tactus-rt no allocation: {during}");
    sim.stop();
    let ran = running.elapsed().as_secs_f64();
    // The daemon stops commanding when the plant goes; its count then stands still.
    std::thread::sleep(Duration::from_millis(700));
    let after = status(&inst).expect("status");
    let ticks = u(&after, "seq");
    assert_eq!(u(&after, "trace_dropped"), 0, "{after}");
    assert_eq!(u(&after, "trace_published"), ticks, "{after}");
    // The plant's own pace is the host's (a stalling VM loses it 3–5% on a bad hour); what
    // this test claims is the recording's, checked tick for tick below.
    assert!(ticks as f64 >= ran * 1000.0 * 0.9, "{ticks} ticks in {ran:.1} s at 1 kHz");
    // The recorder drains what is buffered, then finishes the file on SIGINT.
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(recorder.stop(), Some(0), "{}", recorder.log_text());
    let summary = recorder.stdout_json();
    assert_eq!(summary["recorded"]["gaps"], 0, "{summary}");
    drop(daemon);

    let contents = read_file(&file).expect("the file reads");
    // Every tick, in order, none missing: the file's count is the daemon's.
    let tick_msgs: Vec<_> = contents.on(topics::TICK).collect();
    let recorded = contents.json(topics::TICK).expect("every tick is JSON");
    let seqs: Vec<u64> = recorded.iter().map(|t| u(t, "seq")).collect();
    assert_eq!(seqs.len() as u64, ticks, "file ticks vs the daemon's");
    assert!(seqs.iter().zip(1..).all(|(&s, n)| s == n), "tick numbers 1..={ticks} in order");
    let channel_seqs: Vec<u32> = tick_msgs.iter().map(|m| m.sequence).collect();
    assert!(channel_seqs.windows(2).all(|w| w[1] == w[0] + 1), "the channel's sequence has a gap");
    // Schemas a reader decodes without Tactus: JSON with a JSON schema, protobuf.
    let schema_of = |topic: &str| {
        let m = contents.on(topic).next().unwrap_or_else(|| panic!("no {topic}"));
        (m.schema_name.clone(), m.schema_encoding.clone(), m.message_encoding.clone())
    };
    assert_eq!(schema_of(topics::TICK), ("tactus.Tick".into(), "jsonschema".into(), "json".into()));
    for (topic, schema) in [
        (topics::TF, "foxglove.FrameTransforms"),
        (topics::TCP, "foxglove.PoseInFrame"),
        (topics::TARGET, "foxglove.PoseInFrame"),
        (topics::SCENE, "foxglove.SceneUpdate"),
        (topics::LOG, "foxglove.Log"),
    ] {
        assert_eq!(schema_of(topic), (schema.into(), "protobuf".into(), "protobuf".into()), "{topic}");
    }
    for topic in [topics::TELEMETRY, topics::ORDER, topics::DESCRIPTION, topics::ROBOT_DESCRIPTION] {
        let (name, enc, msg) = schema_of(topic);
        assert_eq!((enc.as_str(), msg.as_str()), ("jsonschema", "json"), "{topic} ({name})");
        contents.json(topic).expect("decodes");
    }
    let schema_text = &contents.schemas["tactus.Tick"].1;
    let schema: serde_json::Value = serde_json::from_slice(schema_text).expect("the tick schema is JSON");
    for key in recorded[0].as_object().expect("object").keys() {
        assert!(schema["properties"].get(key).is_some(), "tick field {key} is not in the schema");
    }
    let decoded = decode_protobuf(&contents);
    // /tf: every joint of the URDF, and composed to the tip, the tick's TCP.
    let urdf_text = std::fs::read_to_string(root().join("configs/planar4.urdf")).expect("urdf");
    let urdf = urdf_rs::read_from_string(&urdf_text).expect("urdf parses");
    let tfs = &decoded[topics::TF];
    let children: BTreeSet<String> = field(&tfs[0], "transforms")
        .as_list()
        .expect("list")
        .iter()
        .map(|t| field(t.as_message().expect("msg"), "child_frame_id").as_str().expect("str").to_owned())
        .collect();
    let urdf_children: BTreeSet<String> = urdf.joints.iter().map(|j| j.child.link.clone()).collect();
    assert_eq!(children, urdf_children);
    let tf_msgs: Vec<_> = contents.on(topics::TF).collect();
    let by_time: BTreeMap<u64, &serde_json::Value> =
        tick_msgs.iter().zip(&recorded).map(|(m, t)| (m.log_time, t)).collect();
    let mut compared = 0;
    for (m, tf) in tf_msgs.iter().zip(tfs).step_by(97) {
        let tick = by_time[&m.log_time];
        let tcp: Vec<f64> = tick["tcp"].as_array().expect("tcp").iter().map(|x| x.as_f64().expect("f64")).collect();
        let tip = compose(tf, "base", "tip").translation.vector;
        // tcp is the controller's, from the servos' set-point; /tf from the measured angles.
        assert!((tip - nalgebra::Vector3::new(tcp[0], tcp[1], tcp[2])).norm() < 2e-3, "{tip} vs {tcp:?}");
        compared += 1;
    }
    assert!(compared > 10);
    // The 3D channels at their rate (100 Hz), telemetry at the daemon's (50 Hz).
    let span = (tick_msgs.last().expect("ticks").log_time - tick_msgs[0].log_time) as f64 / 1e9;
    let rate = |topic: &str| contents.on(topic).count() as f64 / span;
    assert!((rate(topics::TF) - 100.0).abs() < 10.0, "/tf at {} Hz", rate(topics::TF));
    assert!(rate(topics::TELEMETRY) > 40.0, "telemetry at {} Hz", rate(topics::TELEMETRY));
    // Force arrows: the commanded one is 5 N along -normal once pressing.
    let last_scene = decoded[topics::SCENE].last().expect("scene");
    let entity = field(last_scene, "entities");
    let entity = entity.as_list().expect("list")[0].as_message().expect("entity").clone();
    assert_eq!(field(&entity, "arrows").as_list().expect("arrows").len(), 2, "measured and commanded force");
    // The true force reached the target (judged by what the plant did).
    let last = recorded.last().expect("ticks");
    let true_force = last["true_force_n"].as_f64().expect("the simulator knows the true force");
    assert!((true_force - 5.0).abs() < 0.5, "true force {true_force} N");
    // Mode changes in the log.
    let logs: Vec<String> =
        decoded[topics::LOG].iter().map(|m| field(m, "message").as_str().expect("str").to_owned()).collect();
    assert!(logs.iter().any(|l| l.starts_with("mode running")), "{logs:?}");
    // The set-point as requested and as resolved.
    let orders = contents.json(topics::ORDER).expect("orders");
    assert_eq!(orders.len(), 1, "{orders:?}");
    assert_eq!(orders[0]["kind"], "move");
    assert_eq!(orders[0]["requested"]["path"][0], 0.3);
    assert!(orders[0]["resolved"]["decoded"].as_str().expect("text").contains("Hold"), "{}", orders[0]);
    // URDF and config attached as they are.
    let attached: BTreeMap<&str, &[u8]> =
        contents.attachments.iter().map(|(n, _, d)| (n.as_str(), d.as_slice())).collect();
    assert_eq!(attached["planar4.urdf"], urdf_text.as_bytes());
    assert_eq!(attached["config.toml"], std::fs::read(&config).expect("config").as_slice());
    assert!(contents.metadata.iter().any(|(n, m)| n == "tactus" && m["tip_link"] == "tip"));

    // `tactus plot` reads the file and draws it.
    let out = Scratch::new("plot", "d");
    let o = tactus(&["plot", f, out.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let png = out.join(format!("{}.png", file.file_stem().expect("stem").to_string_lossy()));
    let bytes = std::fs::read(&png).expect("the plot");
    assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 20_000, "{} bytes", bytes.len());
    assert!(
        String::from_utf8_lossy(&o.stdout).contains(&format!("{ticks} ticks")),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let _ = std::fs::remove_dir_all(&*out);
}

/// `tactus plot` on a file that is not a recording says so and fails.
#[test]
fn plot_refuses_what_is_not_a_recording() {
    let junk = Scratch::new("junk", "mcap");
    std::fs::write(&junk, b"not an mcap file").expect("write");
    let o = tactus(&["plot", junk.to_str().expect("utf-8"), "/tmp"]);
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stderr).contains("Bad magic number"), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A recording never overwrites a file, and without a daemon it says so.
#[test]
fn record_refuses_an_existing_file_and_a_missing_daemon() {
    let _g = serial();
    let existing = Scratch::new("exists", "mcap");
    std::fs::write(&existing, b"keep me").expect("write");
    let o = tactus(&["--instance", &instance("nobody"), "record", existing.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(3));
    assert_eq!(std::fs::read(&existing).expect("kept"), b"keep me");
    let fresh = Scratch::new("fresh", "mcap");
    let _ = std::fs::remove_file(&fresh);
    let o = tactus(&["--instance", &instance("nobody"), "record", fresh.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(5), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no tactusd describes"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!fresh.exists(), "an empty recording is removed");
}

/// The reference client of the Foxglove WebSocket protocol, installed once under
/// `target/view-client` from the npm registry (`npm ci`, the committed lock file).
fn view_client() -> std::path::PathBuf {
    let dir = root().join("target/view-client");
    std::fs::create_dir_all(&dir).expect("create target/view-client");
    for f in ["package.json", "package-lock.json", "client.js"] {
        std::fs::copy(root().join("tests/view-client").join(f), dir.join(f)).expect("copy the view client");
    }
    if !dir.join("node_modules/@foxglove/ws-protocol").exists() {
        let out = std::process::Command::new("npm")
            .current_dir(&dir)
            .args(["ci", "--no-audit", "--no-fund"])
            .output()
            .expect("npm (Node.js) is needed for the live view's test");
        assert!(out.status.success(), "npm ci: {}", String::from_utf8_lossy(&out.stderr));
    }
    dir.join("client.js")
}

/// `tactus view` serves a connected protocol client (`@foxglove/ws-protocol`, run by
/// node): it advertises every channel with a schema, and the client subscribes, receives
/// and decodes the arm's transforms, the force channels and the URDF at their rates; the
/// view costs the loop nothing (no misses, no allocation).
#[test]
fn the_live_view_serves_a_foxglove_protocol_client() {
    let _g = serial();
    let client = view_client();
    let inst = instance("view");
    let config = root().join("configs/planar4.toml");
    let c = config.to_str().expect("utf-8");
    let _sim = Proc::start("tactus-sim", &["--config", c, "--instance", &inst]);
    let _daemon = Proc::start("tactusd", &["--config", c, "--instance", &inst]);
    wait_for(&inst, Duration::from_secs(20), |s| u(s, "state_seq") > 0);
    let mut view = Proc::start("tactus", &["--instance", &inst, "view", "--port", "0"]);
    let listening = view.wait_for_log("ws://127.0.0.1:", Duration::from_secs(10));
    let port = listening.split_whitespace().next().expect("the view's port").to_owned();
    let o = tactus(&[
        "--instance",
        &inst,
        "move",
        "point",
        "0.3,0.0,0.0",
        "--force",
        "5",
        "--normal",
        "0,1,0",
        "--surface-margin",
        "0.005",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Pressing, then the client's 5 s.
    wait_for(&inst, Duration::from_secs(30), |s| s["phase"] == "contact");
    let before = status(&inst).expect("status");
    let out = std::process::Command::new("node")
        .arg(&client)
        .arg(format!("ws://127.0.0.1:{port}"))
        .arg("5")
        .args([topics::TF, topics::TELEMETRY, topics::TICK, topics::SCENE, topics::ROBOT_DESCRIPTION, topics::TCP])
        .output()
        .expect("node");
    assert!(out.status.success(), "the client: {}", String::from_utf8_lossy(&out.stderr));
    let after = status(&inst).expect("status");
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the client's summary");
    let t = &got["topics"];
    let rate = |topic: &str| {
        let e = &t[topic];
        let count = e["count"].as_f64().unwrap_or(0.0);
        let span = (e["last_ms"].as_f64().unwrap_or(0.0) - e["first_ms"].as_f64().unwrap_or(0.0)) / 1e3;
        (count, if span > 0.0 { count / span } else { 0.0 })
    };
    // Every channel advertised with its schema.
    for (topic, schema, encoding) in [
        (topics::TF, "foxglove.FrameTransforms", "protobuf"),
        (topics::SCENE, "foxglove.SceneUpdate", "protobuf"),
        (topics::TCP, "foxglove.PoseInFrame", "protobuf"),
        (topics::TARGET, "foxglove.PoseInFrame", "protobuf"),
        (topics::LOG, "foxglove.Log", "protobuf"),
        (topics::TICK, "tactus.Tick", "json"),
        (topics::TELEMETRY, "tactus.Telemetry", "json"),
        (topics::ORDER, "tactus.AcceptedOrder", "json"),
        (topics::ROBOT_DESCRIPTION, "std_msgs/String", "json"),
    ] {
        assert_eq!(t[topic]["schemaName"], schema, "{topic}: {t}");
        assert_eq!(t[topic]["encoding"], encoding, "{topic}");
    }
    // The arm's transforms at the view's 50 Hz, every URDF joint in each.
    let (n, hz) = rate(topics::TF);
    assert!(n > 150.0 && (hz - 50.0).abs() < 10.0, "/tf: {n} at {hz} Hz");
    let children: BTreeSet<&str> = t[topics::TF]["last"]["transforms"]
        .as_array()
        .expect("transforms")
        .iter()
        .map(|x| x["childFrameId"].as_str().expect("child"))
        .collect();
    assert_eq!(children, BTreeSet::from(["link1", "link2", "link3", "link4", "tip"]), "{}", t[topics::TF]["last"]);
    // The force: telemetry at the daemon's 50 Hz with the pressing force, every tick, the arrows.
    let (n, hz) = rate(topics::TELEMETRY);
    assert!(n > 150.0 && (hz - 50.0).abs() < 10.0, "telemetry: {n} at {hz} Hz");
    let force = t[topics::TELEMETRY]["last"]["force_n"].as_f64().expect("force");
    assert!((force - 5.0).abs() < 1.0, "telemetry force {force} N");
    let (ticks, tick_hz) = rate(topics::TICK);
    // Every tick is served (1 kHz); a client slower than that would lose the oldest in the
    // server's backlog, so the bound leaves room for a slow node on a loaded machine.
    assert!(tick_hz > 600.0, "ticks: {ticks} at {tick_hz} Hz");
    let arrows = t[topics::SCENE]["last"]["entities"][0]["arrows"].as_array().expect("arrows").len();
    assert_eq!(arrows, 2, "{}", t[topics::SCENE]["last"]);
    let urdf = t[topics::ROBOT_DESCRIPTION]["last"]["data"].as_str().expect("urdf");
    assert_eq!(urdf, std::fs::read_to_string(root().join("configs/planar4.urdf")).expect("urdf"));
    // The loop paid nothing for the view: it misses no more often while viewed than before
    // (twice the rate before, or 2 in 1000 where it missed nothing, is the host's noise: on
    // a bad hour the same run missed 0.44% of its ticks before the view and 0.38% during),
    // but for the misses the daemon's own wake stalls explain (the soak's and the bridge's
    // rule: a SCHED_FIFO thread woken half a period late was held by the host, not by a
    // process of lower priority; CI once saw 11 misses in 4,800 viewed ticks with 41 such
    // stalls on a host that stalled the plant 54 times in those 5 s).
    let misses = |s: &serde_json::Value| u(s, "late") + u(s, "missing");
    let ticks = |s: &serde_json::Value| u(s, "seq");
    let rate_before = misses(&before) as f64 / ticks(&before).max(1) as f64;
    let viewed = (ticks(&after) - ticks(&before)) as f64;
    let missed = (misses(&after) - misses(&before)) as f64;
    let wake_stalls = (u(&after, "rt_wake_stalls") - u(&before, "rt_wake_stalls")) as f64;
    assert!(
        missed <= viewed * (2.0 * rate_before).max(2e-3) + wake_stalls,
        "the view cost misses ({wake_stalls} explained by the daemon's wake stalls): {before} → {after}"
    );
    assert_eq!(u(&after, "rt_allocations"), 0);
    assert_eq!(u(&after, "trace_dropped"), 0);
    assert_eq!(view.stop(), Some(0), "{}", view.log_text());
}

/// The daemon does not link the Foxglove SDK, zenoh or an async runtime: recordings, the
/// view and the bridge live in other processes. Checked on the built binaries themselves.
#[test]
fn tactusd_links_neither_the_sdk_nor_zenoh_nor_tokio() {
    let find = |bin: &str, what: &[u8]| {
        let bytes = std::fs::read(tactus_system_tests::bin_dir().join(bin)).expect("a built binary");
        bytes.windows(what.len()).any(|w| w == what)
    };
    for needle in [&b"foxglove"[..], b"tokio", b"tungstenite", b"zenoh"] {
        assert!(!find("tactusd", needle), "tactusd contains {:?}", String::from_utf8_lossy(needle));
    }
    // The check can fail: the client, which serves the view, does contain them.
    assert!(find("tactus", b"foxglove") && find("tactus", b"tokio"));
    assert!(find("tactus-bridge", b"zenoh"));
}
