//! tactus-fri's messages against KUKA's own code: the FRI Client SDK 1.15, vendored as
//! KUKA ships it (`tests/sdk/FRI-Client-SDK_Cpp-1.15.zip`, from github.com/lbr-stack/fri,
//! branch `fri-1.15`, with its licence), unpacked and compiled here with the flags of the
//! SDK's own GNU make build (`build/GNUMake/tools.mak`), and linked to a small harness
//! (`tests/sdk/harness.cpp`, Tactus's) that runs one message through the SDK's
//! `CommandMessageEncoder` and `MonitoringMessageDecoder`, or through nanopb with the SDK's
//! field tables and joint-vector callbacks for the two directions the SDK's client has no
//! code for. Needs gcc, g++ and unzip (Debian's).

use prost::Message;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};
use tactus_fri::*;

#[path = "sdk/build_sdk.rs"]
mod build_sdk;
use build_sdk::built;

/// One test at a time: the session test's 100 Hz must not share the CPUs with the other
/// tests' compilers and harness processes.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn harness() -> &'static Path {
    &built().harness
}

/// Runs the harness in `mode` with `input`; (success, stdout).
fn sdk(mode: &str, input: &str) -> (bool, String) {
    let mut child = Command::new(harness())
        .arg(mode)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run the harness");
    child.stdin.take().expect("stdin").write_all(input.as_bytes()).expect("write");
    let out = child.wait_with_output().expect("harness");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned())
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len() / 2).map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).expect("hex")).collect()
}

/// The harness's text: key → values.
type Fields = BTreeMap<String, Vec<f64>>;

fn parse(text: &str) -> Fields {
    text.lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            let key = it.next()?.to_owned();
            Some((key, it.map(|v| v.parse::<f64>().expect("a number")).collect()))
        })
        .collect()
}

fn text(fields: &Fields) -> String {
    fields
        .iter()
        .map(|(k, v)| format!("{k} {}\n", v.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(" ")))
        .collect()
}

fn header_fields(h: &MessageHeader) -> Vec<f64> {
    vec![h.message_identifier.into(), h.sequence_counter.into(), h.reflected_sequence_counter.into()]
}

/// What the harness prints for (or reads as) a command message.
fn command_fields(m: &FriCommandMessage) -> Fields {
    let mut f = Fields::new();
    f.insert("header".into(), header_fields(&m.header));
    if let Some(d) = &m.command_data {
        if let Some(p) = &d.joint_position {
            f.insert("position".into(), p.value.clone());
        }
        if let Some(t) = &d.joint_torque {
            f.insert("torque".into(), t.value.clone());
        }
        if let Some(w) = &d.cartesian_wrench_feed_forward {
            f.insert("wrench".into(), w.element.clone());
        }
    }
    f
}

/// What the harness prints for (or reads as) a monitoring message.
fn monitoring_fields(m: &FriMonitoringMessage) -> Fields {
    let mut f = Fields::new();
    f.insert("header".into(), header_fields(&m.header));
    if let Some(c) = &m.connection_info {
        f.insert("connection".into(), vec![c.session_state.into(), c.quality.into()]);
        if let Some(p) = c.send_period {
            f.insert("send_period".into(), vec![p.into()]);
        }
        if let Some(r) = c.receive_multiplier {
            f.insert("receive_multiplier".into(), vec![r.into()]);
        }
    }
    if let Some(r) = &m.robot_info {
        let mut put = |k: &str, v: Option<i32>| {
            if let Some(v) = v {
                f.insert(k.into(), vec![v.into()]);
            }
        };
        put("joints", r.number_of_joints);
        put("safety", r.safety_state);
        put("operation_mode", r.operation_mode);
        put("control_mode", r.control_mode);
        f.insert("drive".into(), r.drive_state.iter().map(|&d| d.into()).collect());
    }
    if let Some(d) = &m.monitor_data {
        for (k, v) in [
            ("measured_position", &d.measured_joint_position),
            ("measured_torque", &d.measured_torque),
            ("commanded_position", &d.commanded_joint_position),
            ("commanded_torque", &d.commanded_torque),
            ("external_torque", &d.external_torque),
        ] {
            if let Some(v) = v {
                f.insert(k.into(), v.value.clone());
            }
        }
        if let Some(t) = &d.timestamp {
            f.insert("timestamp".into(), vec![t.sec.into(), t.nanosec.into()]);
        }
    }
    if let Some(p) = &m.ipo_data {
        if let Some(v) = &p.joint_position {
            f.insert("ipo_position".into(), v.value.clone());
        }
        if let Some(v) = p.client_command_mode {
            f.insert("client_command_mode".into(), vec![v.into()]);
        }
        if let Some(v) = p.overlay_type {
            f.insert("overlay_type".into(), vec![v.into()]);
        }
        if let Some(v) = p.tracking_performance {
            f.insert("tracking_performance".into(), vec![v]);
        }
    }
    f
}

fn sevens(base: f64) -> [f64; LBR_JOINTS] {
    std::array::from_fn(|i| base + 0.1 * i as f64 - 0.0123456789 * (i * i) as f64)
}

fn commands() -> Vec<FriCommandMessage> {
    let hdr = MessageHeader { message_identifier: 0, sequence_counter: 0, reflected_sequence_counter: 0 };
    let data = |p: bool, t: bool, w: bool| MessageCommandData {
        joint_position: p.then(|| joints(sevens(-1.2))),
        cartesian_wrench_feed_forward: w.then(|| CartesianVector { element: vec![1.5, -2.0, 5.0, 0.1, -0.2, 0.3] }),
        joint_torque: t.then(|| joints(sevens(3.7))),
        commanded_transformations: vec![],
        write_io_request: vec![],
    };
    let mut out = vec![
        // The monitoring states' answer: a header only.
        answer(&MessageHeader { sequence_counter: 7, ..hdr }, 0, None),
        answer(&MessageHeader { sequence_counter: 41, ..hdr }, 12, Some(data(true, false, false))),
        answer(&MessageHeader { sequence_counter: u32::MAX, ..hdr }, 4_000_000_000, Some(data(true, true, false))),
        answer(&MessageHeader { sequence_counter: 4_000_000_000, ..hdr }, 41, Some(data(true, true, true))),
        answer(&MessageHeader { sequence_counter: 1, ..hdr }, 1, Some(data(true, false, true))),
    ];
    // Values that stress the encoding: ±0, tiny and huge, a limit's worth of rad.
    let mut edge = data(true, true, false);
    edge.joint_position =
        Some(joints([0.0, -0.0, 1e-300, -2.9670597283903604, 1e300, f64::MIN_POSITIVE, std::f64::consts::PI]));
    out.push(answer(&MessageHeader { sequence_counter: 99, ..hdr }, 98, Some(edge)));
    out
}

fn monitorings() -> Vec<FriMonitoringMessage> {
    let hdr = MessageHeader {
        message_identifier: LBR_MONITORING_MESSAGE_ID,
        sequence_counter: 1234,
        reflected_sequence_counter: 1233,
    };
    let full = FriMonitoringMessage {
        header: hdr,
        robot_info: Some(RobotInfo {
            number_of_joints: Some(7),
            safety_state: Some(SafetyState::NormalOperation as i32),
            drive_state: vec![DriveState::Active as i32; LBR_JOINTS],
            operation_mode: Some(OperationMode::AutomaticMode as i32),
            control_mode: Some(ControlMode::JointImpedanceControlmode as i32),
        }),
        monitor_data: Some(MessageMonitorData {
            measured_joint_position: Some(joints(sevens(0.3))),
            measured_torque: Some(joints(sevens(-5.0))),
            commanded_joint_position: Some(joints(sevens(0.31))),
            commanded_torque: Some(joints(sevens(-4.0))),
            external_torque: Some(joints(sevens(0.02))),
            read_io_request: vec![],
            timestamp: Some(TimeStamp { sec: 1_797_816_419, nanosec: 531_392_510 }),
        }),
        connection_info: Some(ConnectionInfo {
            session_state: SessionState::CommandingActive as i32,
            quality: ConnectionQuality::Excellent as i32,
            send_period: Some(10),
            receive_multiplier: Some(1),
        }),
        ipo_data: Some(MessageIpoData {
            joint_position: Some(joints(sevens(0.305))),
            client_command_mode: Some(ClientCommandMode::Position as i32),
            overlay_type: Some(OverlayType::Joint as i32),
            tracking_performance: Some(0.987654321),
        }),
        requested_transformations: vec![],
        end_of_message_data: None,
    };
    // A monitoring state's message: no ipo data, a mixed drive state, T1.
    let mut monitoring = full.clone();
    monitoring.ipo_data = None;
    monitoring.connection_info = Some(ConnectionInfo {
        session_state: SessionState::MonitoringWait as i32,
        quality: ConnectionQuality::Fair as i32,
        send_period: Some(1),
        receive_multiplier: None,
    });
    if let Some(r) = monitoring.robot_info.as_mut() {
        r.drive_state = vec![2, 2, 1, 0, 2, 2, 2];
        r.operation_mode = Some(OperationMode::TestMode1 as i32);
        r.control_mode = Some(ControlMode::PositionControlmode as i32);
    }
    // The least a robot sends: a header and the session.
    let bare = FriMonitoringMessage {
        header: MessageHeader { sequence_counter: 0, reflected_sequence_counter: 0, ..hdr },
        robot_info: None,
        monitor_data: None,
        connection_info: Some(ConnectionInfo {
            session_state: SessionState::Idle as i32,
            quality: ConnectionQuality::Poor as i32,
            send_period: None,
            receive_multiplier: None,
        }),
        ipo_data: None,
        requested_transformations: vec![],
        end_of_message_data: None,
    };
    vec![full, monitoring, bare]
}

#[test]
fn commands_encode_byte_for_byte_as_the_sdks_encoder_writes_them() {
    let _serial = serial();
    for m in commands() {
        let (ok, out) = sdk("encode-command", &text(&command_fields(&m)));
        assert!(ok, "the SDK's encoder failed: {out}");
        assert_eq!(hex(&m.encode_to_vec()), out.trim(), "{m:?}");
    }
}

#[test]
fn monitoring_messages_encode_byte_for_byte_as_nanopb_writes_them_from_the_sdks_tables() {
    let _serial = serial();
    for m in monitorings() {
        let (ok, out) = sdk("encode-monitor", &text(&monitoring_fields(&m)));
        assert!(ok, "nanopb's encoder failed: {out}");
        assert_eq!(hex(&m.encode_to_vec()), out.trim(), "{m:?}");
    }
}

#[test]
fn the_sdks_decoder_reads_our_monitoring_messages_value_for_value() {
    let _serial = serial();
    for m in monitorings() {
        let (ok, out) = sdk("decode-monitor", &hex(&m.encode_to_vec()));
        assert!(ok, "the SDK's decoder refused our message: {out}");
        assert_eq!(parse(&out), monitoring_fields(&m));
    }
}

#[test]
fn we_read_the_sdks_commands_and_nanopbs_monitoring_messages_value_for_value() {
    let _serial = serial();
    for m in commands() {
        let mut expected = command_fields(&m);
        expected.insert(
            "header".into(),
            vec![f64::from(LBR_COMMAND_MESSAGE_ID), expected["header"][1], expected["header"][2]],
        );
        let (ok, out) = sdk("encode-command", &text(&expected));
        assert!(ok, "{out}");
        let ours = decode_command(&unhex(out.trim())).expect("a command the SDK wrote");
        assert_eq!(command_fields(&ours), expected);
        // And nanopb reads our encoding of it back as the same values.
        let (ok, back) = sdk("decode-command", &hex(&ours.encode_to_vec()));
        assert!(ok, "{back}");
        assert_eq!(parse(&back), expected);
    }
    for m in monitorings() {
        let (ok, out) = sdk("encode-monitor", &text(&monitoring_fields(&m)));
        assert!(ok, "{out}");
        let ours = decode_monitoring(&unhex(out.trim())).expect("a message nanopb wrote");
        assert_eq!(ours, m);
    }
}

/// The monitoring message a test mangles.
fn full_monitoring() -> FriMonitoringMessage {
    monitorings().remove(0)
}

#[test]
fn a_bad_datagram_is_refused_by_name_where_the_sdk_would_misread_it() {
    let _serial = serial();
    let good = full_monitoring().encode_to_vec();
    // Truncated: prost refuses it, and so does the SDK's decoder.
    let cut = &good[..good.len() - 5];
    assert!(matches!(decode_monitoring(cut), Err(WireError::Malformed { .. })), "{:?}", decode_monitoring(cut));
    assert!(!sdk("decode-monitor", &hex(cut)).0, "the SDK took a truncated message");
    // The command direction's identifier on a monitoring message.
    let mut m = full_monitoring();
    m.header.message_identifier = LBR_COMMAND_MESSAGE_ID;
    assert_eq!(
        decode_monitoring(&m.encode_to_vec()),
        Err(WireError::WrongIdentifier { found: LBR_COMMAND_MESSAGE_ID, expected: LBR_MONITORING_MESSAGE_ID })
    );
    // 6 and 8 joint values: the SDK decodes them without a word (its 7-slot buffer wraps,
    // shifting every later value); we refuse them, naming the field.
    for n in [6usize, 8] {
        let mut m = full_monitoring();
        if let Some(d) = m.monitor_data.as_mut() {
            d.measured_joint_position = Some(JointValues { value: (0..n).map(|i| i as f64).collect() });
        }
        let bytes = m.encode_to_vec();
        assert_eq!(
            decode_monitoring(&bytes),
            Err(WireError::JointCount { field: "monitorData.measuredJointPosition", count: n })
        );
        let (ok, out) = sdk("decode-monitor", &hex(&bytes));
        assert!(ok, "the SDK refuses {n} values after all: {out}");
    }
    // NaN.
    let mut m = full_monitoring();
    if let Some(d) = m.monitor_data.as_mut() {
        let mut v = sevens(0.0);
        v[3] = f64::NAN;
        d.external_torque = Some(joints(v));
    }
    assert!(matches!(
        decode_monitoring(&m.encode_to_vec()),
        Err(WireError::NotFinite { field: "monitorData.externalTorque", joint: 3, .. })
    ));
    // Longer than the SDK's buffer.
    assert_eq!(decode_monitoring(&[0u8; 1501]), Err(WireError::TooLong(1501)));
    // A command with a 5-element wrench.
    let mut c = commands().remove(3);
    if let Some(d) = c.command_data.as_mut() {
        d.cartesian_wrench_feed_forward = Some(CartesianVector { element: vec![0.0; 5] });
    }
    assert!(matches!(decode_command(&c.encode_to_vec()), Err(WireError::JointCount { count: 5, .. })));
}

/// The SDK's own example client, `LBRJointSineOverlayApp` with its defaults (port 30200,
/// joint A4, 0.25 Hz, 0.04 rad, filter 0.99), against [`RobotSession`] on UDP at 100 Hz
/// with a robot whose joints go where they are commanded: the session walks to
/// `COMMANDING_ACTIVE` on the app's answers and holds it EXCELLENT, and A4 follows the
/// app's sine to the last bit of its recurrence while the other joints stay on the
/// interpolator.
#[test]
fn the_sdks_joint_sine_overlay_app_drives_the_robot_session_to_commanding_active() {
    let _serial = serial();
    use std::net::UdpSocket;
    use std::time::{Duration, Instant};
    use tactus_fri::robot::*;
    let app_addr = "127.0.0.1:30200";
    // A robot controller and an FRI client both run at real-time priority (KUKA's
    // controller does; a lab's client machine is set up so). Here, where the OS lets us
    // (CI runs as root): the app under `chrt -f`, this thread at SCHED_FIFO above it. Where
    // it does not, both run as ordinary processes, and a loaded host may end the overlay.
    let fifo = Command::new("chrt").args(["-f", "60", "true"]).status().is_ok_and(|s| s.success());
    let mut app = if fifo {
        Command::new("chrt")
            .args(["-f", "60"])
            .arg(&built().sine_app)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
    } else {
        Command::new(&built().sine_app).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn()
    }
    .expect("the app");
    if fifo {
        // The project's one way to set it (bus::realtime::set_fifo); refused, the test
        // runs on at the ordinary priority.
        if let Err(e) = tactus_bus::realtime::set_fifo(70) {
            println!("the robot's thread stays at the ordinary priority: {e}");
        }
    }
    println!("real-time priority for the app and the robot: {fifo}");
    let socket = UdpSocket::bind("127.0.0.1:0").expect("the robot's socket");
    socket.set_nonblocking(true).expect("non-blocking");
    let period = Duration::from_millis(10);
    let settings = RobotSettings {
        send_period_ms: 10,
        overlay_at_once: true,
        commanding_wait_periods: 10,
        // The iiwa 7 R800's datasheet speeds.
        speed_limits: [98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0].map(f64::to_radians),
        control_mode: ControlMode::PositionControlmode,
    };
    let mut robot = RobotSession::new(settings);
    let ipo = [0.0, 0.5, 0.0, -1.2, 0.0, 0.9, 0.0];
    let mut q = ipo;
    let mut states = Vec::new();
    // (the monitoring message's number it answered, the positions taken)
    let mut taken: Vec<(u32, [f64; LBR_JOINTS])> = Vec::new();
    let mut first_active = None;
    let mut worst = ConnectionQuality::Excellent;
    let start = Instant::now();
    let mut next = start;
    // (period, ms late) where the robot's own loop sent more than 2 ms late.
    let mut robot_stalls: Vec<(u32, f64)> = Vec::new();
    let mut buf = [0u8; MAX_MESSAGE_BYTES];
    // Counters and quality on entering COMMANDING_ACTIVE and just before the close.
    let (mut at_active, mut before_close) = (None, None);
    for k in 0..600u32 {
        if k == 580 {
            before_close = Some((robot.counters(), robot.quality()));
            robot.close();
        }
        let m = robot.next_message(&RobotMeasurement {
            position: q,
            torque: [0.0; LBR_JOINTS],
            external_torque: [0.0; LBR_JOINTS],
            ipo_position: ipo,
            timestamp: (1_797_800_000 + k / 100, (k % 100) * 10_000_000),
        });
        if states.last() != Some(&robot.state()) {
            states.push(robot.state());
            if robot.state() == SessionState::CommandingActive {
                at_active = Some(robot.counters());
                first_active = Some(m.header.sequence_counter);
            }
        }
        if robot.state() == SessionState::CommandingActive {
            worst = worst.min(robot.quality());
        }
        socket.send_to(&m.encode_to_vec(), app_addr).expect("send");
        // This loop's own lateness: a host that stalls the robot's thread for half a period
        // (this VM's host does, at real-time priority too) is not the client's lateness,
        // and that period's answer is not graded (as tactus-sim's plant excuses its host's
        // stalls).
        let late = Instant::now().saturating_duration_since(next);
        if late > Duration::from_millis(2) {
            robot_stalls.push((k, late.as_secs_f64() * 1e3));
        }
        if late > period / 2 {
            robot.excuse_period();
        }
        next += period;
        // Answers until the next message is due, looked for every 100 µs: a socket's
        // receive timeout is counted in the kernel's ticks (4 ms here) and would make the
        // robot's period ragged.
        loop {
            match socket.recv_from(&mut buf) {
                Ok((n, _)) => {
                    let answer = decode_command(&buf[..n]).expect("the app's answer decodes");
                    if let Some(p) = robot.on_answer(&answer) {
                        q = p;
                        taken.push((answer.header.reflected_sequence_counter, p));
                    }
                }
                Err(_) => {
                    let now = Instant::now();
                    let left = next.saturating_duration_since(now);
                    if left.is_zero() {
                        if now.duration_since(next) > period / 2 {
                            robot.excuse_period();
                        }
                        break;
                    }
                    std::thread::sleep(left.min(Duration::from_micros(100)));
                }
            }
        }
    }
    // Closed: the app quits.
    let quit = Instant::now();
    while app.try_wait().expect("wait").is_none() && quit.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = app.kill();
    let out = app.wait_with_output().expect("the app's output");
    let log = String::from_utf8_lossy(&out.stdout);
    println!(
        "states {states:?}, counters {:?}, {} commands taken; the robot's loop late by over 2 ms at {robot_stalls:?}",
        robot.counters(),
        taken.len()
    );
    assert_eq!(
        states,
        [
            SessionState::MonitoringWait,
            SessionState::MonitoringReady,
            SessionState::CommandingWait,
            SessionState::CommandingActive,
            SessionState::Idle
        ],
        "{log}"
    );
    // The overlay held: never ended, quality GOOD or better throughout (the app is an
    // ordinary process on a shared VM: a late answer grades a window GOOD, not worse),
    // EXCELLENT at the end.
    let (active, (last, quality)) = (at_active.expect("active"), before_close.expect("closed"));
    let late = (last.unanswered - active.unanswered, last.stale - active.stale);
    println!("during the overlay: {} unanswered in time, {} answered late; worst quality {worst:?}", late.0, late.1);
    assert_eq!(robot.counters().overlays_ended, 0, "{:?}", robot.last_end());
    assert!(worst >= ConnectionQuality::Good, "quality fell to {worst:?} in the overlay");
    assert_eq!(quality, ConnectionQuality::Excellent);
    assert!(late.0 * 100 <= last.sent - active.sent, "{active:?} → {last:?}");
    assert!(taken.len() > 400, "{} commands taken", taken.len());
    // The app's recurrence (LBRJointSineOverlayClient::command), from MONITORING_READY.
    // The app runs command() once per message of COMMANDING_ACTIVE, answered in time or
    // not: the n-th message's command carries the recurrence's n-th offset.
    let step = 2.0 * std::f64::consts::PI * 0.25 * 0.01;
    let (mut offset, mut phi) = (0.0f64, 0.0f64);
    let mut offsets = Vec::new();
    for _ in 0..=600 {
        let new_offset = 0.04 * phi.sin();
        offset = offset * 0.99 + new_offset * (1.0 - 0.99);
        phi += step;
        if phi >= 2.0 * std::f64::consts::PI {
            phi -= 2.0 * std::f64::consts::PI;
        }
        offsets.push(offset);
    }
    let first = first_active.expect("active");
    let mut largest = 0.0f64;
    for (seq, p) in &taken {
        let offset = offsets[(seq - first) as usize];
        for j in 0..LBR_JOINTS {
            let expected = if j == 3 { ipo[j] + offset } else { ipo[j] };
            assert!((p[j] - expected).abs() <= 1e-12, "joint {j}: {} against the app's {expected}", p[j]);
        }
        largest = largest.max(offset.abs());
    }
    assert!(largest > 0.005, "A4 hardly moved: {largest} rad");
}
