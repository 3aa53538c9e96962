//! `tactus record run.mcap`, `tactus view` and `tactus plot`: every tick of the trace
//! service, the telemetry, the accepted orders and the daemon's description, through the
//! channels of `tactus-scope` into an MCAP file or a Foxglove WebSocket server. Both only
//! subscribe: nothing here is on the real-time path.

use crate::exit;
use std::path::Path;
use std::time::{Duration, Instant};
use tactus_bus::outward::{Event, Source, UnixClock};
use tactus_core::wire::messages::{Telemetry, TickRecord};
use tactus_scope::{Channels, Recording};

/// Counts of one recording or view.
#[derive(Debug, Default)]
struct Tally {
    ticks: u64,
    first_seq: u64,
    last_seq: u64,
    /// Records missing between two received (a subscriber that fell behind).
    gaps: u64,
    /// Times the command numbers started again (the daemon restarted).
    restarts: u64,
    telemetry: u64,
    orders: u64,
    descriptions: u64,
    last_telemetry: Option<Telemetry>,
}

impl Tally {
    fn tick(&mut self, r: &TickRecord) {
        if self.ticks == 0 {
            self.first_seq = r.seq;
        } else if r.seq > self.last_seq + 1 {
            self.gaps += r.seq - self.last_seq - 1;
        } else if r.seq <= self.last_seq {
            self.restarts += 1;
        }
        self.last_seq = r.seq;
        self.ticks += 1;
    }

    fn json(&self) -> serde_json::Value {
        let t = self.last_telemetry.as_ref();
        serde_json::json!({
            "ticks": self.ticks,
            "first_seq": self.first_seq,
            "last_seq": self.last_seq,
            "gaps": self.gaps,
            "restarts": self.restarts,
            "telemetry": self.telemetry,
            "orders": self.orders,
            "descriptions": self.descriptions,
            "daemon_trace_dropped": t.map(|t| t.trace_dropped),
            "daemon_trace_published": t.map(|t| t.trace_published),
        })
    }
}

/// Logs a tick, telemetry or order through `channels` and counts it; hands back a
/// description's text, which the recording and the view each log their own way.
fn route(event: Event, channels: &mut Channels, tally: &mut Tally, clock: &UnixClock) -> Option<String> {
    match event {
        Event::Description(text) => return Some(text),
        Event::Tick(r) => {
            tally.tick(&r);
            channels.tick(&r, clock.unix(r.stamp_ns));
        }
        Event::Telemetry(t) => {
            tally.telemetry += 1;
            channels.telemetry(&t, clock.unix_now());
            tally.last_telemetry = Some(t);
        }
        Event::Order(o) => {
            tally.orders += 1;
            channels.order(&o, clock.unix(o.stamp_ns));
        }
    }
    None
}

/// Moves the calling thread (and the threads it starts later: the view's server, the
/// writer) off the real-time CPU ([`tactus_bus::realtime::keep_off_the_realtime_cpu`]).
pub(crate) fn keep_off_the_realtime_cpu() {
    if let Err(e) = tactus_bus::realtime::keep_off_the_realtime_cpu() {
        eprintln!("warning: cannot keep off the real-time CPU: {e}");
    }
}

/// How long a recorder waits for the daemon's description before it gives up.
const DESCRIPTION_WAIT: Duration = Duration::from_secs(3);

/// Between two polls: the trace buffers 4 s at 1 kHz, this drains it 500 times a second.
const POLL: Duration = Duration::from_millis(2);

/// `tactus record FILE.mcap [--duration S]`.
pub fn record(instance: &str, file: &Path, duration: Option<f64>, visual_hz: f64) -> u8 {
    keep_off_the_realtime_cpu();
    if file.exists() {
        eprintln!("error: {} exists; recordings are never overwritten", file.display());
        return exit::BAD_VALUE;
    }
    let source = match Source::open(instance, "scope") {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::UNREACHABLE;
        }
    };
    let mut recording = match Recording::create(file, visual_hz) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot create {}: {e}", file.display());
            return exit::BAD_VALUE;
        }
    };
    tactus_bus::install_termination_handlers();
    let clock = UnixClock::now();
    let mut tally = Tally::default();
    let mut failure = None;
    let start = Instant::now();
    eprintln!("recording instance {instance} to {} (Ctrl-C ends it)", file.display());
    while !tactus_bus::termination_requested() && duration.is_none_or(|d| start.elapsed().as_secs_f64() < d) {
        source.poll(|event| {
            if let Some(text) = route(event, &mut recording.channels, &mut tally, &clock) {
                match recording.describe(&text, clock.unix_now()) {
                    Ok(_) => tally.descriptions += 1,
                    Err(e) => failure = Some(format!("the daemon's description: {e}")),
                }
            }
        });
        if let Some(e) = failure.take() {
            eprintln!("error: {e}");
            return exit::BAD_VALUE;
        }
        if tally.descriptions == 0 && start.elapsed() > DESCRIPTION_WAIT {
            eprintln!(
                "error: no tactusd describes instance `{instance}` (waited {} s): is it running, and of this version?",
                DESCRIPTION_WAIT.as_secs()
            );
            drop(recording);
            let _ = std::fs::remove_file(file);
            return exit::UNREACHABLE;
        }
        let _ = source.node.wait(POLL);
    }
    if let Err(e) = recording.close() {
        eprintln!("error: finishing {}: {e}", file.display());
        return exit::BAD_VALUE;
    }
    println!("{}", serde_json::json!({ "file": file.display().to_string(), "recorded": tally.json() }));
    exit::OK
}

/// `tactus plot FILE.mcap DIR`.
pub fn plot(file: &Path, dir: &Path) -> u8 {
    match tactus_scope::plot::plot_recording(file, dir) {
        Ok(summary) => {
            println!("{} ({} ticks over {:.2} s)", summary.file.display(), summary.ticks, summary.duration);
            exit::OK
        }
        Err(e) => {
            eprintln!("error: {e}");
            exit::BAD_VALUE
        }
    }
}

/// How often the live view sends the description again, for clients that came later.
const DESCRIBE_EVERY: Duration = Duration::from_secs(1);

/// `tactus view [--port P] [--host H]`: the same channels, live, over the Foxglove
/// WebSocket protocol; read-only.
pub fn view(instance: &str, host: &str, port: u16, visual_hz: f64, duration: Option<f64>) -> u8 {
    keep_off_the_realtime_cpu();
    let source = match Source::open(instance, "scope") {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::UNREACHABLE;
        }
    };
    let ctx = tactus_scope::foxglove::Context::new();
    let mut channels = match Channels::new(&ctx, visual_hz) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return exit::BAD_VALUE;
        }
    };
    let server = match tactus_scope::foxglove::WebSocketServer::new()
        .name(format!("tactus {instance}"))
        .bind(host, port)
        .context(&ctx)
        .start_blocking()
    {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: cannot serve the view on {host}:{port}: {e}");
            return exit::BAD_VALUE;
        }
    };
    tactus_bus::install_termination_handlers();
    eprintln!(
        "serving instance {instance} on ws://{host}:{} (Foxglove: Open connection → Foxglove WebSocket; Ctrl-C ends it)",
        server.port()
    );
    let clock = UnixClock::now();
    let mut tally = Tally::default();
    let mut described_at = Instant::now();
    let start = Instant::now();
    while !tactus_bus::termination_requested() && duration.is_none_or(|d| start.elapsed().as_secs_f64() < d) {
        source.poll(|event| {
            if let Some(text) = route(event, &mut channels, &mut tally, &clock) {
                match channels.describe(&text, clock.unix_now()) {
                    Ok(_) => {
                        tally.descriptions += 1;
                        described_at = Instant::now();
                    }
                    Err(e) => eprintln!("warning: the daemon's description: {e}"),
                }
            }
        });
        if described_at.elapsed() >= DESCRIBE_EVERY {
            described_at = Instant::now();
            channels.describe_again(clock.unix_now());
        }
        let _ = source.node.wait(POLL);
    }
    server.stop().wait_blocking();
    println!("{}", serde_json::json!({ "served": tally.json() }));
    exit::OK
}
