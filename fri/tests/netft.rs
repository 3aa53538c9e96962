//! ATI's Net F/T over RDT ([`tactus_fri::netft`]): the request and record layouts as the
//! Net F/T manual gives them, and the client against a sensor played by the test over real
//! UDP: the newest record kept, reordered and foreign datagrams dropped, a sample too old or
//! in error given to no state; and `force = "netft"` in the relay.

use std::net::UdpSocket;
use tactus_core::alloc_counter::{count_allocations, CountingAllocator};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;
use std::time::Duration;
use tactus_fri::netft::*;

#[test]
fn requests_and_records_have_the_manuals_big_endian_layout() {
    assert_eq!(encode_request(COMMAND_STREAM, 0), [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0]);
    assert_eq!(encode_request(COMMAND_STOP, 10), [0x12, 0x34, 0x00, 0x00, 0, 0, 0, 10]);
    assert_eq!(decode_request(&encode_request(COMMAND_STREAM, 7)), Some((COMMAND_STREAM, 7)));
    assert_eq!(decode_request(&[0x43, 0x21, 0, 2, 0, 0, 0, 0]), None, "another header");
    let r =
        Record { rdt_sequence: 0x01020304, ft_sequence: 5, status: 0x80000000, counts: [-1, 2, -5_000_000, 0, 7, -8] };
    let b = encode_record(&r);
    assert_eq!(&b[0..4], &[1, 2, 3, 4]);
    assert_eq!(&b[8..12], &[0x80, 0, 0, 0]);
    assert_eq!(&b[12..16], &[0xff, 0xff, 0xff, 0xff], "Fx = -1, two's complement");
    assert_eq!(decode_record(&b), Some(r));
    assert_eq!(decode_record(&b[..35]), None);
    let mut long = b.to_vec();
    long.push(0);
    assert_eq!(decode_record(&long), None);
    let cal = Calibration { counts_per_force: 1e6, counts_per_torque: 1e3 };
    assert_eq!(cal.wrench(&[-5_000_000, 0, 0, 0, 0, 250]), [-5.0, 0.0, 0.0, 0.0, 0.0, 0.25]);
    assert_eq!(cal.counts(&[1.5, 0.0, 0.0, 0.0, 0.0, -0.002]), [1_500_000, 0, 0, 0, 0, -2]);
}

/// A sensor played by the test: its socket, and the client's address once it asked.
fn sensor_and_client(max_age_ms: u64) -> (UdpSocket, NetFtClient, std::net::SocketAddr) {
    let sensor = UdpSocket::bind("127.0.0.1:0").expect("the sensor's socket");
    sensor.set_read_timeout(Some(Duration::from_secs(2))).expect("timeout");
    let cal = Calibration { counts_per_force: 1e6, counts_per_torque: 1e6 };
    let client = NetFtClient::open(sensor.local_addr().expect("addr"), cal, max_age_ms * 1_000_000).expect("client");
    let mut buf = [0u8; 16];
    let (n, from) = sensor.recv_from(&mut buf).expect("the client asks for the stream");
    assert_eq!(decode_request(&buf[..n]), Some((COMMAND_STREAM, 0)));
    (sensor, client, from)
}

fn record(seq: u32, fz: f64, status: u32) -> [u8; RECORD_BYTES] {
    let cal = Calibration { counts_per_force: 1e6, counts_per_torque: 1e6 };
    encode_record(&Record {
        rdt_sequence: seq,
        ft_sequence: seq,
        status,
        counts: cal.counts(&[0.0, 0.0, fz, 0.0, 0.0, 0.0]),
    })
}

/// Polls until `done` says the datagrams sent have all been taken (2 s at most): loopback
/// is fast, but a loaded machine may not run the receiver at once.
fn poll_until(client: &mut NetFtClient, done: impl Fn(&NetFtCounters) -> bool) {
    let start = std::time::Instant::now();
    while !done(&client.counters()) && start.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(1));
        client.poll();
    }
}

#[test]
fn the_client_keeps_the_newest_record_and_drops_reordered_and_foreign_ones() {
    let (sensor, mut client, to) = sensor_and_client(1000);
    assert_eq!(client.sample(tactus_fri::socket::realtime_ns()), Err(NoSample::None));
    for (seq, fz) in [(1, 1.0), (2, 2.0), (4, 4.0), (3, 3.0)] {
        sensor.send_to(&record(seq, fz, 0), to).expect("send");
    }
    // A stranger's record, and a datagram that is no record.
    let stranger = UdpSocket::bind("127.0.0.1:0").expect("socket");
    stranger.send_to(&record(9, 99.0, 0), to).expect("send");
    sensor.send_to(&[0u8; 12], to).expect("send");
    poll_until(&mut client, |c| c.records + c.reordered + c.malformed == 6);
    let w = client.sample(tactus_fri::socket::realtime_ns()).expect("a sample");
    assert_eq!(w[2], 4.0, "the newest, not the reordered one after it");
    let c = client.counters();
    assert_eq!((c.records, c.reordered, c.malformed), (3, 1, 2), "{c:?}");
}

#[test]
fn a_sample_too_old_or_in_error_gives_no_force() {
    // Ages judged at a given time, not by sleeping: 5 ms is the limit, asked 1 s on.
    let (sensor, mut client, to) = sensor_and_client(5);
    let later = |ms: u64| tactus_fri::socket::realtime_ns() + ms * 1_000_000;
    sensor.send_to(&record(1, 5.0, 0), to).expect("send");
    poll_until(&mut client, |c| c.records == 1);
    assert!(matches!(client.sample(later(1000)), Err(NoSample::Old(us)) if us >= 1_000_000));
    sensor.send_to(&record(2, 5.0, 0x8000_0000), to).expect("send");
    poll_until(&mut client, |c| c.records == 2);
    assert_eq!(client.sample(later(0)), Err(NoSample::Status(0x8000_0000)));
    sensor.send_to(&record(3, 5.0, 0), to).expect("send");
    poll_until(&mut client, |c| c.records == 3);
    // Judged at its own arrival: young.
    let arrived = client.newest_stamp_ns().expect("a record");
    assert_eq!(client.sample(arrived).map(|w| w[2]), Ok(5.0));
    assert_eq!(client.counters().stale, 2);
}

#[test]
fn with_force_netft_the_state_takes_the_sensors_reading_in_the_base_frame_or_none() {
    use prost::Message;
    use tactus_fri::relay::Relay;
    let text = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/iiwa7.toml"))
        .expect("config")
        .replace(
            "urdf = \"iiwa7.urdf\"",
            &format!("urdf = {:?}", concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/iiwa7.urdf")),
        )
        .replace("force = \"external-torque\"", "force = \"netft\"\nnetft = \"127.0.0.1:49152\"");
    let path = std::env::temp_dir().join(format!("tactus-netft-{}.toml", std::process::id()));
    std::fs::write(&path, text).expect("write");
    let cfg = tactus_fri::config::FriConfig::check(&path, None, Some("127.0.0.1")).expect("a netft config");
    let _ = std::fs::remove_file(&path);
    let mut relay = Relay::new(cfg, 1);
    let mut robot = tactus_fri::robot::RobotSession::new(tactus_fri::robot::RobotSettings {
        send_period_ms: 10,
        overlay_at_once: false,
        commanding_wait_periods: 1,
        speed_limits: [1.0; 7],
        control_mode: tactus_fri::ControlMode::PositionControlmode,
    });
    // The arm at rest at the paper's start, at `ns` on the robot's clock.
    let q0 = [-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909];
    let at_rest = |ns: u32| tactus_fri::robot::RobotMeasurement {
        position: q0,
        torque: [0.0; 7],
        external_torque: [0.0; 7],
        ipo_position: q0,
        timestamp: (0, ns),
    };
    let m = robot.next_message(&at_rest(0));
    let from: std::net::SocketAddr = "127.0.0.1:30200".parse().expect("addr");
    // The paper's tool points down (R ≈ diag(−0.7…, 0.7…, −1) about z): the surface pushing
    // the tool up along its own −z is +z in the base frame; the tool applies −z.
    relay.set_sensor_sample(Ok([0.0, 0.0, -5.0, 0.0, 0.0, 0.0]));
    let s = relay.take(&m.encode_to_vec(), from, 0).expect("taken").state.expect("state");
    assert!((s.wrench[2] + 5.0).abs() < 0.01, "{:?}", s.wrench);
    relay.set_sensor_sample(Err(NoSample::Old(9000)));
    let m = robot.next_message(&at_rest(10_000_000));
    let s = relay.take(&m.encode_to_vec(), from, 10_000_000).expect("taken").state.expect("state");
    assert!(s.wrench.iter().all(|x| x.is_nan()), "no force from an old sample: {:?}", s.wrench);
    assert_eq!(relay.counters().force_missing, 1);
}

#[test]
fn taking_the_stream_and_sampling_it_allocate_nothing() {
    let (sensor, mut client, to) = sensor_and_client(1000);
    // Once through, so every lazily made thing is made.
    sensor.send_to(&record(1, 1.0, 0), to).expect("send");
    poll_until(&mut client, |c| c.records == 1);
    for seq in 2..=50 {
        sensor.send_to(&record(seq, 2.0, 0), to).expect("send");
    }
    // Every record is in the socket before the count starts (the poll's wait is outside it).
    std::thread::sleep(Duration::from_millis(50));
    let (sample, allocations) = count_allocations(|| {
        client.poll();
        client.sample(tactus_fri::socket::realtime_ns())
    });
    assert_eq!(client.counters().records, 50, "{:?}", client.counters());
    assert_eq!(sample.map(|w| w[2]), Ok(2.0));
    assert_eq!(allocations, 0, "poll and sample allocated {allocations} times");
}
