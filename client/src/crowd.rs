//! `tactus soak --clients N`: many clients at once beside the real-time loop.
//!
//! N request clients, each on its own thread and iceoryx2 node, send a force set-point and
//! a status request in turn as fast as answers come; N/2 telemetry subscribers drain the
//! stream. The force is the running set-point's own (a constant profile: the path goes
//! on), so the arm does what it did without them, while every set-point is validated,
//! resolved on the arm and taken by `tactus-rt` as any other. Each thread counts what it
//! sent and what came back, so the soak can say that every request was answered or
//! refused with a reason, none lost, none applied twice.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use tactus_bus::link::{Link, LinkError};
use tactus_core::control::setpoint::{ForceProfile, Setpoint};
use tactus_core::wire::messages::RequestKind;

/// What one request client saw.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct ClientTally {
    /// Requests sent.
    pub sent: u64,
    /// Set-points accepted.
    pub accepted_setpoints: u64,
    /// Status requests answered.
    pub statuses: u64,
    /// Requests refused with a reason.
    pub rejected: u64,
    /// Requests refused without one (must stay 0).
    pub rejected_without_reason: u64,
    /// Requests with no answer within the timeout (must stay 0).
    pub lost: u64,
    /// Requests the bus refused to send (the service's bounds).
    pub refused_by_bus: u64,
}

impl ClientTally {
    fn add(&mut self, o: &ClientTally) {
        self.sent += o.sent;
        self.accepted_setpoints += o.accepted_setpoints;
        self.statuses += o.statuses;
        self.rejected += o.rejected;
        self.rejected_without_reason += o.rejected_without_reason;
        self.lost += o.lost;
        self.refused_by_bus += o.refused_by_bus;
    }
}

/// What the crowd saw, summed.
#[derive(Debug, Default, Clone)]
pub struct CrowdReport {
    /// Request clients that ran.
    pub clients: usize,
    /// Telemetry subscribers that ran.
    pub subscribers: usize,
    /// The request clients' counts, summed.
    pub tally: ClientTally,
    /// Telemetry samples the subscribers received, summed.
    pub telemetry_samples: u64,
    /// Samples that went back in the daemon's command count (must stay 0).
    pub telemetry_out_of_order: u64,
    /// Clients or subscribers that could not start, with why.
    pub failures: Vec<String>,
}

/// A thread of the crowd, or why it could not start; it ends with its tally or why it failed.
type Started<T> = Result<JoinHandle<Result<T, String>>, String>;

/// The crowd while it runs.
pub struct Crowd {
    stop: Arc<AtomicBool>,
    /// Each thread, or why it could not start.
    clients: Vec<Started<ClientTally>>,
    /// Each subscriber (samples, samples out of order), or why it could not start.
    subscribers: Vec<Started<(u64, u64)>>,
}

impl std::fmt::Debug for Crowd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Crowd").field("clients", &self.clients.len()).finish_non_exhaustive()
    }
}

impl Crowd {
    /// Starts `clients` request clients pressing with `newtons` and `subscribers`
    /// telemetry subscribers on `instance`.
    pub fn start(instance: &str, clients: usize, subscribers: usize, newtons: f64) -> Crowd {
        let stop = Arc::new(AtomicBool::new(false));
        let setpoint = Setpoint {
            force: ForceProfile::Constant { newtons },
            ..Setpoint::hold(Default::default(), 0.0, nalgebra::Vector3::z())
        };
        let clients = (0..clients)
            .map(|i| {
                let (stop, instance) = (stop.clone(), instance.to_owned());
                std::thread::Builder::new()
                    .name(format!("soak-client-{i}"))
                    .spawn(move || request_client(&instance, &setpoint, &stop))
                    .map_err(|e| format!("cannot start a client thread: {e}"))
            })
            .collect();
        let subscribers = (0..subscribers)
            .map(|i| {
                let (stop, instance) = (stop.clone(), instance.to_owned());
                std::thread::Builder::new()
                    .name(format!("soak-subscriber-{i}"))
                    .spawn(move || subscriber(&instance, &stop))
                    .map_err(|e| format!("cannot start a subscriber thread: {e}"))
            })
            .collect();
        Crowd { stop, clients, subscribers }
    }

    /// Stops every thread and sums what they saw.
    pub fn finish(self) -> CrowdReport {
        self.stop.store(true, Ordering::Relaxed);
        let mut report =
            CrowdReport { clients: self.clients.len(), subscribers: self.subscribers.len(), ..CrowdReport::default() };
        for c in self.clients {
            let c = match c {
                Ok(c) => c,
                Err(e) => {
                    report.failures.push(e);
                    continue;
                }
            };
            match c.join() {
                Ok(Ok(t)) => report.tally.add(&t),
                Ok(Err(e)) => report.failures.push(e),
                Err(_) => report.failures.push("a client thread panicked".into()),
            }
        }
        for s in self.subscribers {
            let s = match s {
                Ok(s) => s,
                Err(e) => {
                    report.failures.push(e);
                    continue;
                }
            };
            match s.join() {
                Ok(Ok((samples, out_of_order))) => {
                    report.telemetry_samples += samples;
                    report.telemetry_out_of_order += out_of_order;
                }
                Ok(Err(e)) => report.failures.push(e),
                Err(_) => report.failures.push("a subscriber thread panicked".into()),
            }
        }
        report
    }
}

/// One request client: a force set-point, then a status, as fast as answers come.
fn request_client(instance: &str, setpoint: &Setpoint, stop: &AtomicBool) -> Result<ClientTally, String> {
    let link = Link::open(instance).map_err(|e| e.to_string())?;
    let mut t = ClientTally::default();
    let mut setpoint_next = true;
    while !stop.load(Ordering::Relaxed) && !tactus_bus::termination_requested() {
        let kind = if setpoint_next { RequestKind::Force } else { RequestKind::Status };
        t.sent += 1;
        match link.request(kind, setpoint_next.then_some(setpoint)) {
            Ok(r) if r.accepted == 1 && setpoint_next => t.accepted_setpoints += 1,
            Ok(r) if r.accepted == 1 => t.statuses += 1,
            Ok(r) if r.reason_text().is_empty() => t.rejected_without_reason += 1,
            Ok(_) => t.rejected += 1,
            Err(LinkError::Timeout { .. }) => t.lost += 1,
            Err(LinkError::TooManyInFlight { .. } | LinkError::Full { .. }) => t.refused_by_bus += 1,
            Err(e) => return Err(e.to_string()),
        }
        setpoint_next = !setpoint_next;
    }
    Ok(t)
}

/// One telemetry subscriber: samples received, and how many went back in the daemon's
/// command count.
fn subscriber(instance: &str, stop: &AtomicBool) -> Result<(u64, u64), String> {
    let link = Link::open(instance).map_err(|e| e.to_string())?;
    let stream = link.telemetry().map_err(|e| e.to_string())?;
    let (mut samples, mut out_of_order, mut last_seq) = (0, 0, 0);
    let mut buf = Vec::new();
    while !stop.load(Ordering::Relaxed) && !tactus_bus::termination_requested() {
        buf.clear();
        stream.drain(&mut buf);
        for t in &buf {
            samples += 1;
            if t.seq < last_seq {
                out_of_order += 1;
            }
            last_seq = t.seq;
        }
        link.wait(std::time::Duration::from_millis(5));
    }
    Ok((samples, out_of_order))
}
