//! ATI's Net F/T sensor over its Raw Data Transfer protocol (RDT, the Net F/T manual
//! 9620-05-NET FT, section "UDP interface using RDT"): UDP to port 49152; an 8-byte request
//! (`0x1234`, a command, a sample count; big-endian) starts the stream, and the sensor
//! answers with 36-byte records (its RDT and internal sequence numbers, a status word, six
//! counts Fx Fy Fz Tx Ty Tz; big-endian) until told to stop. Counts become N and N·m by the
//! sensor's calibration (`counts per force`, `counts per torque`, on its web page).
//!
//! [`NetFtClient`] is tactus-fri's end: it starts the stream, drains the socket every period
//! without blocking, keeps the newest record with the kernel's receive time, and hands it
//! to a state only while it is young enough. The emulator's end ([`encode_record`]) is
//! tactus-sim's `--netft`.

use crate::socket::{realtime_ns, recv_stamped};
use std::net::{SocketAddr, UdpSocket};

/// Every request's first two bytes.
pub const REQUEST_HEADER: u16 = 0x1234;
/// Stop streaming.
pub const COMMAND_STOP: u16 = 0x0000;
/// Start high-speed real-time streaming.
pub const COMMAND_STREAM: u16 = 0x0002;
/// The sensor's RDT port.
pub const RDT_PORT: u16 = 49152;
/// A record's length.
pub const RECORD_BYTES: usize = 36;

/// One RDT record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Record {
    /// Counts the records sent since the stream began.
    pub rdt_sequence: u32,
    /// The sensor's internal sample number.
    pub ft_sequence: u32,
    /// 0: healthy; any bit set is an error the sensor reports.
    pub status: u32,
    /// Fx Fy Fz Tx Ty Tz, counts.
    pub counts: [i32; 6],
}

/// A request of `command` for `samples` records (0: until stopped).
pub fn encode_request(command: u16, samples: u32) -> [u8; 8] {
    let mut b = [0u8; 8];
    b[0..2].copy_from_slice(&REQUEST_HEADER.to_be_bytes());
    b[2..4].copy_from_slice(&command.to_be_bytes());
    b[4..8].copy_from_slice(&samples.to_be_bytes());
    b
}

/// A request read back: (command, samples); None for anything but one.
pub fn decode_request(b: &[u8]) -> Option<(u16, u32)> {
    if b.len() != 8 || u16::from_be_bytes([b[0], b[1]]) != REQUEST_HEADER {
        return None;
    }
    Some((u16::from_be_bytes([b[2], b[3]]), u32::from_be_bytes([b[4], b[5], b[6], b[7]])))
}

/// `r` as the sensor writes it.
pub fn encode_record(r: &Record) -> [u8; RECORD_BYTES] {
    let mut b = [0u8; RECORD_BYTES];
    b[0..4].copy_from_slice(&r.rdt_sequence.to_be_bytes());
    b[4..8].copy_from_slice(&r.ft_sequence.to_be_bytes());
    b[8..12].copy_from_slice(&r.status.to_be_bytes());
    for (i, c) in r.counts.iter().enumerate() {
        b[12 + 4 * i..16 + 4 * i].copy_from_slice(&c.to_be_bytes());
    }
    b
}

/// A record from a datagram; None unless it is exactly [`RECORD_BYTES`] long.
pub fn decode_record(b: &[u8]) -> Option<Record> {
    if b.len() != RECORD_BYTES {
        return None;
    }
    let word = |i: usize| [b[i], b[i + 1], b[i + 2], b[i + 3]];
    Some(Record {
        rdt_sequence: u32::from_be_bytes(word(0)),
        ft_sequence: u32::from_be_bytes(word(4)),
        status: u32::from_be_bytes(word(8)),
        counts: std::array::from_fn(|i| i32::from_be_bytes(word(12 + 4 * i))),
    })
}

/// The sensor's calibration: counts per N and per N·m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Counts per N.
    pub counts_per_force: f64,
    /// Counts per N·m.
    pub counts_per_torque: f64,
}

impl Calibration {
    /// `counts` in N and N·m.
    pub fn wrench(&self, counts: &[i32; 6]) -> [f64; 6] {
        std::array::from_fn(|i| {
            f64::from(counts[i]) / if i < 3 { self.counts_per_force } else { self.counts_per_torque }
        })
    }

    /// A wrench (N, N·m) in counts, rounded as the sensor's converter would.
    pub fn counts(&self, wrench: &[f64; 6]) -> [i32; 6] {
        std::array::from_fn(|i| {
            let c = wrench[i] * if i < 3 { self.counts_per_force } else { self.counts_per_torque };
            c.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
        })
    }
}

/// What the sensor's stream did, for the log and the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NetFtCounters {
    /// Records taken.
    pub records: u64,
    /// Datagrams that were no record, or from another address.
    pub malformed: u64,
    /// Records older than the newest (reordered): dropped.
    pub reordered: u64,
    /// Records whose status word reported an error.
    pub status_errors: u64,
    /// States given no force: no record yet, the newest too old, or in error.
    pub stale: u64,
    /// Stream requests sent (the first, and again after a silence).
    pub requests: u64,
}

/// Why a state gets no force from the sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoSample {
    /// Nothing received yet.
    None,
    /// The newest record is this old, µs.
    Old(u64),
    /// The newest record's status word.
    Status(u32),
}

/// tactus-fri's end of the sensor's stream. See the module docs.
#[derive(Debug)]
pub struct NetFtClient {
    socket: UdpSocket,
    sensor: SocketAddr,
    calibration: Calibration,
    max_age_ns: u64,
    newest: Option<(Record, u64)>,
    last_request_ns: u64,
    counters: NetFtCounters,
}

impl NetFtClient {
    /// A socket for the sensor at `sensor`, and the first stream request. May fail.
    pub fn open(sensor: SocketAddr, calibration: Calibration, max_age_ns: u64) -> std::io::Result<Self> {
        let bind: SocketAddr =
            if sensor.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }.parse().map_err(std::io::Error::other)?;
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        crate::socket::enable_timestamps(&socket)?;
        let mut c = NetFtClient {
            socket,
            sensor,
            calibration,
            max_age_ns,
            newest: None,
            last_request_ns: 0,
            counters: NetFtCounters::default(),
        };
        c.request(realtime_ns())?;
        Ok(c)
    }

    fn request(&mut self, now_ns: u64) -> std::io::Result<()> {
        self.last_request_ns = now_ns;
        self.counters.requests += 1;
        self.socket.send_to(&encode_request(COMMAND_STREAM, 0), self.sensor).map(|_| ())
    }

    /// The counters.
    pub fn counters(&self) -> NetFtCounters {
        self.counters
    }

    /// When the newest record reached this machine, `CLOCK_REALTIME` ns.
    pub fn newest_stamp_ns(&self) -> Option<u64> {
        self.newest.map(|(_, t)| t)
    }

    /// Takes every record waiting, keeps the newest; asks for the stream again after a
    /// second without one (a sensor that restarted forgets it). Allocation-free.
    pub fn poll(&mut self) {
        let mut buf = [0u8; 64];
        while let Ok(r) = recv_stamped(&self.socket, &mut buf) {
            let record = (r.from == self.sensor).then(|| decode_record(&buf[..r.len])).flatten();
            let Some(record) = record else {
                self.counters.malformed += 1;
                continue;
            };
            let stamp = r.kernel_ns.unwrap_or_else(realtime_ns);
            match self.newest {
                // The sequence counts up by one a record (mod 2³²); behind the newest is
                // an older datagram that arrived late.
                Some((n, _)) if record.rdt_sequence.wrapping_sub(n.rdt_sequence) > u32::MAX / 2 => {
                    self.counters.reordered += 1;
                }
                _ => {
                    self.counters.records += 1;
                    if record.status != 0 {
                        self.counters.status_errors += 1;
                    }
                    self.newest = Some((record, stamp));
                }
            }
        }
        let now = realtime_ns();
        let heard = self.newest.map_or(self.last_request_ns, |(_, t)| t.max(self.last_request_ns));
        if now.saturating_sub(heard) > 1_000_000_000 {
            let _ = self.request(now);
        }
    }

    /// The newest wrench at `now_ns` (`CLOCK_REALTIME`), N and N·m in the sensor's frame,
    /// if it is at most the configured age and healthy.
    pub fn sample(&mut self, now_ns: u64) -> Result<[f64; 6], NoSample> {
        let result = match self.newest {
            None => Err(NoSample::None),
            Some((r, _)) if r.status != 0 => Err(NoSample::Status(r.status)),
            Some((_, t)) if now_ns.saturating_sub(t) > self.max_age_ns => {
                Err(NoSample::Old(now_ns.saturating_sub(t) / 1000))
            }
            Some((r, _)) => Ok(self.calibration.wrench(&r.counts)),
        };
        if result.is_err() {
            self.counters.stale += 1;
        }
        result
    }

    /// Tells the sensor to stop streaming (at exit).
    pub fn stop(&self) {
        let _ = self.socket.send_to(&encode_request(COMMAND_STOP, 0), self.sensor);
    }
}
