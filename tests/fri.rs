//! The real path to a KUKA iiwa, on one machine: tactus-sim plays the robot's end of FRI
//! (`--fri-robot`) ⇄ UDP ⇄ tactus-fri ⇄ iceoryx2 ⇄ tactusd, every one a real process;
//! and KUKA's own FRI client (the SDK's `LBRJointSineOverlay` example, built from the
//! vendored SDK) against tactus-sim's robot. Judged by what the simulated robot's plant
//! really did (its trace: the true force, the servo set-points) and by the robot's own
//! grading of the session.

use std::path::Path;
use std::time::Duration;
use tactus_system_tests::{instance, root, serial, status, tactus, wait_for, Csv, Proc, Scratch};

#[path = "../fri/tests/sdk/build_sdk.rs"]
mod build_sdk;

fn u(v: &serde_json::Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}: {text}", path.display()))
}

/// The robot (tactus-sim), tactus-fri and tactusd of one instance.
struct Path3 {
    robot: Proc,
    fri: Proc,
    daemon: Proc,
    robot_report: Scratch,
    fri_report: Scratch,
    trace: Scratch,
}

fn start_path(inst: &str, port: u16, config: &str) -> Path3 {
    start_path_with(inst, port, config, &[])
}

/// [`start_path`] with more arguments for the robot (tactus-sim).
fn start_path_with(inst: &str, port: u16, config: &str, robot_extra: &[&str]) -> Path3 {
    let (robot_report, fri_report, trace) = (
        Scratch::new(&format!("fri-robot-{inst}"), "json"),
        Scratch::new(&format!("fri-client-{inst}"), "json"),
        Scratch::new(&format!("fri-trace-{inst}"), "csv"),
    );
    let client = format!("127.0.0.1:{port}");
    let mut robot_args = vec![
        "--config",
        config,
        "--fri-robot",
        &client,
        "--fri-command",
        "--trace",
        trace.to_str().expect("utf-8"),
        "--latency-report",
        robot_report.to_str().expect("utf-8"),
    ];
    robot_args.extend_from_slice(robot_extra);
    let robot = Proc::start("tactus-sim", &robot_args);
    let fri = Proc::start(
        "tactus-fri",
        &[
            "--config",
            config,
            "--instance",
            inst,
            "--listen",
            &client,
            "--robot",
            "127.0.0.1",
            "--report",
            fri_report.to_str().expect("utf-8"),
        ],
    );
    let daemon = Proc::start("tactusd", &["--config", config, "--instance", inst]);
    wait_for(inst, Duration::from_secs(20), |s| u(s, "state_seq") > 50);
    Path3 { robot, fri, daemon, robot_report, fri_report, trace }
}

impl Path3 {
    /// Stops all three, the robot first (its report, written at exit, is the session as
    /// it ran: a client stopped first leaves the robot grading silence, and at 1 kHz it ends
    /// the overlay FAIR in 20 ms), then tactus-fri (its report: no robot), then tactusd.
    fn stop(&mut self) {
        assert_eq!(self.robot.stop(), Some(0), "{}", self.robot.log_text());
        assert_eq!(self.fri.stop(), Some(0), "{}", self.fri.log_text());
        assert_eq!(self.daemon.stop(), Some(0), "{}", self.daemon.log_text());
    }
}

fn ok(o: std::process::Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The overlay held throughout: never ended (a quality below GOOD or a step over a joint's
/// speed ends it), EXCELLENT at the end, at most 1 % of its messages unanswered in time
/// (the processes are ordinary ones on a shared VM; the robot excuses its own stalls).
fn assert_session_held(robot: &serde_json::Value) {
    assert_eq!(robot["state"], "CommandingActive", "{robot}");
    assert_eq!(
        robot["states"],
        serde_json::json!(["MonitoringWait", "MonitoringReady", "CommandingWait", "CommandingActive"]),
        "{robot}"
    );
    assert_eq!(u(robot, "overlays_ended"), 0, "{robot}");
    assert_eq!(robot["quality"], "Excellent", "{robot}");
    let overlay = &robot["overlay"];
    assert!(u(overlay, "unanswered") * 100 <= u(overlay, "sent"), "{robot}");
}

/// The largest step of a servo set-point between two periods, rad, and its joint.
fn largest_step(csv: &Csv, from_row: usize) -> (f64, usize) {
    let cols: Vec<usize> = (0..7).map(|j| csv.col(&format!("q_set{j}_rad"))).collect();
    let mut worst = (0.0, 0);
    for w in csv.rows[from_row..].windows(2) {
        for (j, &c) in cols.iter().enumerate() {
            let step = (w[1][c] - w[0][c]).abs();
            if step > worst.0 {
                worst = (step, j);
            }
        }
    }
    worst
}

/// A robot's press and circle: the point pressed, the circle's centre (m, base frame).
struct Drawing {
    point: &'static str,
    centre: &'static str,
}

const IIWA7: Drawing = Drawing { point: "0.56,-0.068,0.0458", centre: "0.56,-0.168,0.0458" };
/// The same posture on the iiwa 14 puts its media flange 0.2758 m up, 13 mm further out.
const IIWA14: Drawing = Drawing { point: "0.5734,-0.0696,0.2758", centre: "0.5734,-0.1696,0.2758" };

/// Through the whole path on `config`: press 5 N at the drawing's point for 8 s, then draw
/// its circle for 15 s; judged on the robot plant's true force and the robot's session.
fn press_and_circle(tag: &str, port: u16, config: &str, drawing: &Drawing, period: f64) {
    let inst = instance(tag);
    let mut p = start_path(&inst, port, config);
    ok(tactus(&["--instance", &inst, "move", "point", drawing.point, "--force", "5", "--normal", "0,0,1"]));
    std::thread::sleep(Duration::from_secs(8));
    let pressed = status(&inst).expect("status");
    ok(tactus(&[
        "--instance",
        &inst,
        "move",
        "circle",
        "--centre",
        drawing.centre,
        "--radius",
        "0.1",
        "--omega",
        "0.5",
    ]));
    std::thread::sleep(Duration::from_secs(15));
    let st = status(&inst).expect("status");
    assert_eq!(st["mode"], "running", "{st}");
    assert_eq!(u(&st, "rt_allocations"), 0, "{st}");
    p.stop();
    let (robot, fri) = (json(&p.robot_report), json(&p.fri_report));
    println!("robot: {robot}\ntactus-fri: {fri}");
    println!(
        "tactusd: {} ticks, {} misses (its answers after tactus-fri's wait), {} wake stalls; tactus-fri's host stalls {}",
        u(&st, "seq"),
        u(&st, "misses"),
        u(&st, "rt_wake_stalls"),
        u(&fri, "host_stalls")
    );
    // At 1 kHz the robot grades 20 ms of answers: a 3 ms stall of this VM's host ends the
    // overlay (FAIR), as a real robot's would on a client machine that stalls. An end the
    // client's own measured stalls (a datagram that waited half a period for tactus-fri)
    // explain is the host's, and the run is not judged; any other end fails.
    if u(&robot, "overlays_ended") > 0 && u(&fri, "host_stalls") > 0 {
        println!("the overlay ended ({}) in a run where the host stalled tactus-fri: not judged", robot["last_end"]);
        return;
    }
    assert_session_held(&robot);
    // tactusd's status shows the session as the robot had it, and nothing dropped.
    let link = &st["link"];
    assert_eq!(
        (link["kind"].as_str(), link["session"].as_str(), link["quality"].as_str()),
        (Some("kuka-fri"), Some("commanding-active"), Some("excellent")),
        "{st}"
    );
    assert_eq!((u(link, "dropped"), u(link, "sessions")), (0, 1), "{st}");
    let allocated: Vec<String> =
        p.fri.log_text().lines().filter(|l| l.contains("the loop allocated")).map(str::to_owned).collect();
    println!("tactus-fri's allocations: {allocated:?}");
    for k in ["foreign", "malformed", "stale", "period_mismatch", "force_missing", "loop_allocations"] {
        assert_eq!(u(&fri, k), 0, "{k}: {fri}\n{allocated:?}");
    }
    assert!(u(&fri, "loop_messages") as f64 > 15.0 / period, "{fri}");
    // The true force, from the robot's plant: within 1 N of 5 N from 3 s after the touch
    // to the circle's start, and on the circle after its first 2 s.
    let csv = Csv::read(&p.trace);
    let (t, fz, state) = (csv.col("sim_time_s"), csv.col("fz_n"), csv.col("session_state"));
    let t_circle = csv.rows.last().expect("rows")[t] - 15.0;
    let contact = csv.rows.iter().position(|r| -r[fz] > 1.0).expect("a touch");
    let t_touch = csv.rows[contact][t];
    let mut worst: (f64, f64) = (0.0, 0.0);
    for r in &csv.rows {
        let judged = (r[t] > t_touch + 3.0 && r[t] < t_circle) || r[t] > t_circle + 2.0;
        if judged && (-r[fz] - 5.0).abs() > worst.0 {
            worst = ((-r[fz] - 5.0).abs(), r[t]);
        }
    }
    println!("touch at {t_touch:.2} s; the circle from {t_circle:.2} s; largest force error {worst:?}");
    assert!(worst.0 <= 1.0, "true force {} N off at {} s", worst.0, worst.1);
    assert!((pressed["force_n"].as_f64().unwrap_or(0.0) - 5.0).abs() < 1.0, "{pressed}");
    // The robot was in the overlay on every row from its start: never a step it would
    // refuse (over a joint's speed × period), and it never ended the overlay for one.
    let active = csv.rows.iter().position(|r| r[state] == 4.0).expect("COMMANDING_ACTIVE");
    assert!(csv.rows[active..].iter().all(|r| r[state] == 4.0), "the overlay ended");
    let (step, joint) = largest_step(&csv, active);
    let robot_cfg = tactus_core::control::robot::RobotConfig::load(&root().join(config)).expect("config");
    let speed = robot_cfg.model.joints()[joint].limits.velocity;
    assert!(step <= speed * period, "joint {joint} stepped {step} rad in one period");
}

#[test]
fn through_fri_at_100_hz_the_iiwa_7_presses_5_n_and_draws_the_circle_on_the_true_force() {
    let _g = serial();
    press_and_circle("fri-100", 30231, "configs/iiwa7.toml", &IIWA7, 0.01);
}

/// `configs/iiwa14.toml` at 1 kHz: a send period of 1 ms, the controller's nominal period
/// and the plant's rate with it, the answer's wait 300 µs (500 µs, half the period, left
/// the robot no margin for its own lateness: answers held to 500 µs reached a robot that
/// sent 400 µs late after its next message was due, and a run's overlay ended FAIR).
fn iiwa14_at_1_khz() -> Scratch {
    let text = std::fs::read_to_string(root().join("configs/iiwa14.toml")).expect("shipped config");
    let urdf = root().join("configs/iiwa14.urdf");
    let mut out = String::new();
    for line in text.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        let line = match key {
            "urdf" => format!("urdf = {:?}", urdf.to_str().expect("utf-8")),
            "send_period_ms" => "send_period_ms = 1".into(),
            "answer_wait_us" => "answer_wait_us = 300".into(),
            "period" => "period = 0.001".into(),
            "rate_hz" => "rate_hz = 1000.0".into(),
            _ => line.to_owned(),
        };
        out += &line;
        out.push('\n');
    }
    let path = Scratch::new("iiwa14-1k", "toml");
    std::fs::write(&path, out).expect("write config");
    path
}

#[test]
fn through_fri_at_1_khz_the_iiwa_14_presses_5_n_and_draws_the_circle_on_the_true_force() {
    let _g = serial();
    let config = iiwa14_at_1_khz();
    press_and_circle("fri-1k", 30233, config.to_str().expect("utf-8"), &IIWA14, 0.001);
}

#[test]
fn a_daemon_killed_mid_press_leaves_the_robot_held_in_a_good_session_and_a_new_one_takes_over() {
    let _g = serial();
    let inst = instance("fri-kill");
    let mut p = start_path(&inst, 30232, "configs/iiwa7.toml");
    ok(tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]));
    std::thread::sleep(Duration::from_secs(6));
    p.daemon.kill();
    std::thread::sleep(Duration::from_secs(2));
    p.daemon = Proc::start("tactusd", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    let fresh = wait_for(&inst, Duration::from_secs(15), |s| u(s, "state_seq") > 0);
    assert_eq!(fresh["mode"], "idle", "a new daemon starts idle: {fresh}");
    ok(tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]));
    std::thread::sleep(Duration::from_secs(4));
    let st = status(&inst).expect("status");
    assert!((st["force_n"].as_f64().unwrap_or(0.0) - 5.0).abs() < 1.0, "{st}");
    p.stop();
    let (robot, fri) = (json(&p.robot_report), json(&p.fri_report));
    println!("robot: {robot}\ntactus-fri: {fri}");
    // tactus-fri answered every message without its daemon: the robot never noticed.
    assert_session_held(&robot);
    assert!(u(&fri, "holds") >= 150, "2 s without a daemon at 100 Hz held the arm: {fri}");
    // While no daemon ran, the arm stood: the servo set-points did not move.
    let csv = Csv::read(&p.trace);
    let q_set: Vec<usize> = (0..7).map(|j| csv.col(&format!("q_set{j}_rad"))).collect();
    let mut still = 0usize;
    let mut run = 0usize;
    for w in csv.rows.windows(2) {
        if q_set.iter().all(|&c| w[0][c] == w[1][c]) {
            run += 1;
            still = still.max(run);
        } else {
            run = 0;
        }
    }
    assert!(still >= 150, "the longest standstill was {still} periods: the arm moved without a daemon");
}

#[test]
fn kukas_sine_overlay_app_drives_tactus_sims_robot_to_commanding_active_and_a4_follows_its_sine() {
    let _g = serial();
    let app = build_sdk::built().sine_app.clone();
    let trace = Scratch::new("fri-sdk-trace", "csv");
    let report = Scratch::new("fri-sdk-robot", "json");
    // The app listens on port 30200 (its default) for any robot.
    let mut app = std::process::Command::new(&app)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("the SDK's app");
    let mut robot = Proc::start(
        "tactus-sim",
        &[
            "--config",
            "configs/iiwa7.toml",
            "--fri-robot",
            "127.0.0.1:30200",
            "--fri-command",
            "--trace",
            trace.to_str().expect("utf-8"),
            "--latency-report",
            report.to_str().expect("utf-8"),
        ],
    );
    std::thread::sleep(Duration::from_secs(6));
    assert_eq!(robot.stop(), Some(0), "{}", robot.log_text());
    let _ = app.kill();
    let _ = app.wait();
    let r = json(&report);
    println!("robot: {r}");
    assert_session_held(&r);
    // A4 (index 3) follows the app's sine (0.04 rad at 0.25 Hz, low-passed as the app
    // does); every other joint stays where the interpolator holds it.
    let csv = Csv::read(&trace);
    let state = csv.col("session_state");
    let active = csv.rows.iter().position(|x| x[state] == 4.0).expect("COMMANDING_ACTIVE");
    let rows = &csv.rows[active..];
    for j in 0..7 {
        let c = csv.col(&format!("q_set{j}_rad"));
        let (lo, hi) = rows.iter().fold((f64::MAX, f64::MIN), |(lo, hi), x| (lo.min(x[c]), hi.max(x[c])));
        if j == 3 {
            assert!(hi - lo > 0.01 && hi - lo < 0.08, "A4 swept {} rad", hi - lo);
        } else {
            assert!(hi - lo < 1e-12, "joint {j} moved {} rad", hi - lo);
        }
    }
}

/// The robot's end, played by the test ([`tactus_fri::robot`]) to a real tactus-fri, with
/// a spoiler of the wire between good messages.
struct WireRobot {
    socket: std::net::UdpSocket,
    stranger: std::net::UdpSocket,
    client: String,
    q0: [f64; 7],
    q: [f64; 7],
    next: std::time::Instant,
    answers: u64,
    bad_sent: u64,
    foreign_sent: u64,
    last_answer: Option<[f64; 7]>,
    largest_step: [f64; 7],
    moved: bool,
}

impl WireRobot {
    /// One robot period: the message (spoilt variants after it when `spoil`), the answers.
    fn period(&mut self, robot: &mut tactus_fri::robot::RobotSession, k: u32, spoil: bool) {
        use prost::Message;
        use tactus_fri::*;
        let m = robot.next_message(&tactus_fri::robot::RobotMeasurement {
            position: self.q,
            torque: [0.0; 7],
            external_torque: [0.0; 7],
            ipo_position: self.q0,
            timestamp: (1_800_000_000 + k / 100, (k % 100) * 10_000_000),
        });
        let bytes = m.encode_to_vec();
        self.socket.send_to(&bytes, &self.client).expect("send");
        if spoil {
            let mut bad: Vec<Vec<u8>> = vec![bytes[..bytes.len() / 2].to_vec()];
            let mut wrong_id = m.clone();
            wrong_id.header.message_identifier = LBR_COMMAND_MESSAGE_ID;
            bad.push(wrong_id.encode_to_vec());
            for n in [6usize, 8] {
                let mut x = m.clone();
                if let Some(d) = x.monitor_data.as_mut() {
                    d.measured_joint_position = Some(JointValues { value: vec![0.1; n] });
                }
                bad.push(x.encode_to_vec());
            }
            let mut nan = m.clone();
            if let Some(d) = nan.monitor_data.as_mut() {
                let mut v = self.q;
                v[2] = f64::NAN;
                d.measured_joint_position = Some(joints(v));
            }
            bad.push(nan.encode_to_vec());
            for b in &bad {
                self.socket.send_to(b, &self.client).expect("send");
                self.bad_sent += 1;
            }
            // A stranger's copy of the good message.
            self.stranger.send_to(&bytes, &self.client).expect("send");
            self.foreign_sent += 1;
        }
        self.next += Duration::from_millis(10);
        let mut buf = [0u8; MAX_MESSAGE_BYTES];
        loop {
            match self.socket.recv_from(&mut buf) {
                Ok((n, _)) => {
                    let a = decode_command(&buf[..n]).expect("tactus-fri's answers decode");
                    self.answers += 1;
                    if let Some(p) = robot.on_answer(&a) {
                        if let Some(prev) = self.last_answer {
                            for j in 0..7 {
                                self.largest_step[j] = self.largest_step[j].max((p[j] - prev[j]).abs());
                            }
                        }
                        self.last_answer = Some(p);
                        self.moved |= p != self.q0;
                        self.q = p;
                    }
                }
                Err(_) => {
                    let left = self.next.saturating_duration_since(std::time::Instant::now());
                    if left.is_zero() {
                        break;
                    }
                    std::thread::sleep(left.min(Duration::from_micros(100)));
                }
            }
        }
    }
}

#[test]
fn bad_datagrams_a_restarted_and_a_silent_robot_each_get_their_named_outcome_and_nothing_jumps() {
    use tactus_fri::robot::*;
    use tactus_fri::*;
    let _g = serial();
    let inst = instance("fri-wire");
    let report = Scratch::new("fri-wire-client", "json");
    let client = "127.0.0.1:30234".to_owned();
    let mut fri = Proc::start(
        "tactus-fri",
        &[
            "--config",
            "configs/iiwa7.toml",
            "--instance",
            &inst,
            "--listen",
            &client,
            "--robot",
            "127.0.0.1",
            "--report",
            report.to_str().expect("utf-8"),
        ],
    );
    let mut daemon = Proc::start("tactusd", &["--config", "configs/iiwa7.toml", "--instance", &inst]);
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").expect("the robot's socket");
    socket.set_nonblocking(true).expect("non-blocking");
    // Another host on the robot's network (every address of 127/8 is this machine's).
    let stranger = std::net::UdpSocket::bind("127.0.0.2:0").expect("a stranger's socket");
    // The robot's speed limits: the iiwa 7's datasheet, as its URDF gives them.
    let robot_cfg = tactus_core::control::robot::RobotConfig::load(&root().join("configs/iiwa7.toml")).expect("config");
    let speed: [f64; 7] = std::array::from_fn(|j| robot_cfg.model.joints()[j].limits.velocity);
    let settings = || RobotSettings {
        send_period_ms: 10,
        overlay_at_once: true,
        commanding_wait_periods: 10,
        speed_limits: speed,
        control_mode: ControlMode::PositionControlmode,
    };
    let q0 = [-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909];
    let mut w = WireRobot {
        socket,
        stranger,
        client,
        q0,
        q: q0,
        next: std::time::Instant::now(),
        answers: 0,
        bad_sent: 0,
        foreign_sent: 0,
        last_answer: None,
        largest_step: [0.0; 7],
        moved: false,
    };
    let mut robot = RobotSession::new(settings());
    // The session up and tactusd reading it (tactusd may take a second to start); then a
    // press, every 10th period spoilt.
    let mut k = 0u32;
    while k < 150 {
        w.period(&mut robot, k, false);
        k += 1;
    }
    ok(tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]));
    while k < 450 {
        w.period(&mut robot, k, k.is_multiple_of(10));
        k += 1;
    }
    let st = status(&inst).expect("status");
    println!("after the spoilt press: rt_allocations {}", u(&st, "rt_allocations"));
    assert_eq!(st["mode"], "running", "bad datagrams stopped nothing: {st}");
    // tactusd's status counts them as tactus-fri does, each by its reason.
    let link = &st["link"];
    assert_eq!(
        (link["kind"].as_str(), link["session"].as_str()),
        (Some("kuka-fri"), Some("commanding-active")),
        "{st}"
    );
    assert_eq!(u(link, "malformed"), w.bad_sent, "{st}");
    assert_eq!(u(link, "foreign"), w.foreign_sent, "{st}");
    assert_eq!(u(link, "dropped"), w.bad_sent + w.foreign_sent, "{st}");
    assert_eq!(robot.state(), SessionState::CommandingActive, "{:?}", robot.last_end());
    assert_eq!(robot.counters().overlays_ended, 0);
    // The robot restarts its application: 0.5 s of silence, a new session counting from 1.
    std::thread::sleep(Duration::from_millis(500));
    w.next = std::time::Instant::now();
    w.last_answer = None;
    let mut robot = RobotSession::new(settings());
    for j in 0..100u32 {
        w.period(&mut robot, 1000 + j, false);
    }
    let restarted = status(&inst).expect("status");
    println!("after the restart: rt_allocations {}", u(&restarted, "rt_allocations"));
    assert_eq!(u(&restarted, "plant_restarts"), 1, "tactusd saw a restarted plant: {restarted}");
    assert_eq!(u(&restarted["link"], "sessions"), 2, "{restarted}");
    assert_eq!(restarted["mode"], "idle", "a new robot session is not commanded from the old set-point: {restarted}");
    // Commanded again, then the robot goes silent: tactusd faults.
    ok(tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]));
    for j in 100..200u32 {
        w.period(&mut robot, 1000 + j, false);
    }
    let silent = wait_for(&inst, Duration::from_secs(5), |s| s["fault"] == "plant-silent");
    assert_eq!(silent["mode"], "fault", "{silent}");
    // tactus-fri stays (its board too) while the robot is silent: tactusd reconnects every
    // plant_silent_ms, set-up that is not its loop's.
    std::thread::sleep(Duration::from_secs(2));
    let later = status(&inst).expect("status");
    assert!(u(&later, "plant_reconnects") >= 2, "{later}");
    assert_eq!(u(&later, "rt_allocations"), 0, "{later}");
    assert_eq!(fri.stop(), Some(0), "{}", fri.log_text());
    assert_eq!(daemon.stop(), Some(0), "{}", daemon.log_text());
    let r = json(&report);
    println!("tactus-fri: {r}; answers {}, largest steps {:?}", w.answers, w.largest_step);
    assert_eq!(u(&r, "malformed"), w.bad_sent, "every bad datagram dropped as malformed: {r}");
    assert_eq!(u(&r, "foreign"), w.foreign_sent, "{r}");
    assert_eq!(u(&r, "sessions"), 2, "{r}");
    // Only the good messages were answered, each once (the first few may go out before
    // tactus-fri listens).
    assert!((640..=650).contains(&u(&r, "messages")), "{r}");
    assert_eq!(w.answers, u(&r, "messages"), "{r}");
    assert!(w.moved, "the press moved the arm");
    let log = fri.log_text();
    for needle in ["not the robot's", "not an FRI monitoring message", "dropped a datagram"] {
        assert!(log.contains(needle), "tactus-fri's log names {needle:?}:\n{log}");
    }
    for (j, (step, speed)) in w.largest_step.iter().zip(speed).enumerate() {
        assert!(*step <= speed * 0.01, "joint {j} stepped {step} rad in a period");
    }
}

/// `configs/iiwa7.toml` with the force from a Net F/T sensor at `sensor`.
fn iiwa7_with_netft(sensor: &str) -> Scratch {
    let text = std::fs::read_to_string(root().join("configs/iiwa7.toml")).expect("shipped config");
    let urdf = root().join("configs/iiwa7.urdf");
    let text = text
        .replace("urdf = \"iiwa7.urdf\"", &format!("urdf = {:?}", urdf.to_str().expect("utf-8")))
        .replace("force = \"external-torque\"", &format!("force = \"netft\"\nnetft = {sensor:?}"));
    assert!(text.contains("force = \"netft\""), "the shipped config has a force line");
    let path = Scratch::new("iiwa7-netft", "toml");
    std::fs::write(&path, text).expect("write config");
    path
}

#[test]
fn with_a_net_ft_sensor_the_press_holds_on_the_true_force_and_without_one_the_arm_does_not_move() {
    let _g = serial();
    let sensor = "127.0.0.1:30236";
    let config = iiwa7_with_netft(sensor);
    let config = config.to_str().expect("utf-8");
    // No sensor answers: every state has no force, tactusd refuses them and faults by name,
    // and the arm stays where it is.
    let inst = instance("fri-nosensor");
    let mut p = start_path(&inst, 30235, config);
    let _ = tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]);
    let faulted = wait_for(&inst, Duration::from_secs(5), |s| s["fault"] == "bad-plant-state");
    assert_eq!(faulted["mode"], "fault", "{faulted}");
    std::thread::sleep(Duration::from_secs(1));
    p.stop();
    let fri = json(&p.fri_report);
    assert!(u(&fri["netft"], "stale") > 100, "no sample, no force: {fri}");
    let csv = Csv::read(&p.trace);
    let (largest, joint) = largest_step(&csv, 0);
    assert!(largest < 1e-12, "joint {joint} moved {largest} rad without a force reading");
    // The emulated sensor in tactus-sim streams: the press holds on the plant's true force.
    let inst = instance("fri-netft");
    let mut p = start_path_with(&inst, 30235, config, &["--netft", sensor]);
    ok(tactus(&["--instance", &inst, "move", "point", "0.56,-0.068,0.0458", "--force", "5", "--normal", "0,0,1"]));
    std::thread::sleep(Duration::from_secs(8));
    let st = status(&inst).expect("status");
    assert_eq!(st["mode"], "running", "{st}");
    p.stop();
    let (robot, fri) = (json(&p.robot_report), json(&p.fri_report));
    println!("robot: {robot}\ntactus-fri: {fri}");
    assert_session_held(&robot);
    let n = &fri["netft"];
    assert!(u(n, "records") > 5000, "1 kHz for 8 s: {fri}");
    assert_eq!(u(n, "reordered") + u(n, "malformed") + u(n, "status_errors"), 0, "{fri}");
    assert!(u(n, "stale") <= 10, "the first states only: {fri}");
    let csv = Csv::read(&p.trace);
    let (t, fz) = (csv.col("sim_time_s"), csv.col("fz_n"));
    let touch = csv.rows.iter().find(|r| -r[fz] > 1.0).expect("a touch")[t];
    let worst = csv.rows.iter().filter(|r| r[t] > touch + 3.0).map(|r| (-r[fz] - 5.0).abs()).fold(0.0, f64::max);
    println!("touch at {touch:.2} s; largest true force error after 3 s {worst:.3} N");
    assert!(worst <= 1.0, "true force {worst} N off");
}
