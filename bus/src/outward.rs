//! The daemon's outward services (trace, telemetry, accepted orders, description),
//! subscribed: what a recorder, a live view or a bridge reads. Nothing here is on the
//! real-time path.

use crate::{self as bus, Ipc};
use iceoryx2::port::subscriber::Subscriber;
use tactus_core::wire::messages::{AcceptedOrder, ServiceNames, Telemetry, TickRecord};

/// One thing the daemon published.
// Handed to a callback by value and dropped there, never stored in bulk: boxing the
// telemetry would only add an allocation per sample.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Event {
    /// A tick of tactus-rt.
    Tick(TickRecord),
    /// A decimated telemetry sample.
    Telemetry(Telemetry),
    /// An accepted set-point.
    Order(AcceptedOrder),
    /// The description JSON (config in force, URDF).
    Description(String),
}

/// The daemon's outward services, subscribed.
pub struct Source {
    trace: Subscriber<Ipc, TickRecord, ()>,
    telemetry: Subscriber<Ipc, Telemetry, ()>,
    orders: Subscriber<Ipc, AcceptedOrder, ()>,
    description: Subscriber<Ipc, [u8], ()>,
    _services: (bus::TraceService, bus::TelemetryService, bus::OrdersService, bus::DescriptionService),
    /// The node: wait on it between polls.
    pub node: iceoryx2::node::Node<Ipc>,
}

impl Source {
    /// Subscribes to `instance`'s services on a node named after `role` (`scope`,
    /// `bridge`), opening them when no daemon runs yet: its description then comes when
    /// it starts.
    pub fn open(instance: &str, role: &str) -> Result<Self, String> {
        let names = ServiceNames::for_instance(instance).map_err(|e| e.to_string())?;
        let node = bus::node(&format!("tactus-{role}-{instance}-{}", std::process::id())).map_err(|e| {
            format!("{e} (reading the daemon's services needs its iceoryx2 domain: run as the user that runs tactusd)")
        })?;
        let e = |e: bus::ServiceError| e.to_string();
        let trace_s = bus::trace(&node, &names).map_err(e)?;
        let telemetry_s = bus::telemetry(&node, &names).map_err(e)?;
        let orders_s = bus::orders(&node, &names).map_err(e)?;
        let description_s = bus::description(&node, &names).map_err(e)?;
        Ok(Source {
            trace: sub("trace", trace_s.subscriber_builder().create())?,
            telemetry: sub("telemetry", telemetry_s.subscriber_builder().create())?,
            orders: sub("orders", orders_s.subscriber_builder().create())?,
            description: sub("description", description_s.subscriber_builder().create())?,
            _services: (trace_s, telemetry_s, orders_s, description_s),
            node,
        })
    }
}

fn sub<S>(what: &str, r: Result<S, iceoryx2::port::subscriber::SubscriberCreateError>) -> Result<S, String> {
    r.map_err(|e| format!("{what} subscriber: {e:?} (too many recorders and views at once?)"))
}

impl Source {
    /// Everything received since the last call, the description first.
    pub fn poll(&self, mut f: impl FnMut(Event)) {
        while let Ok(Some(s)) = self.description.receive() {
            f(Event::Description(String::from_utf8_lossy(s.payload()).into_owned()));
        }
        while let Ok(Some(s)) = self.orders.receive() {
            f(Event::Order(*s.payload()));
        }
        while let Ok(Some(s)) = self.trace.receive() {
            f(Event::Tick(*s.payload()));
        }
        while let Ok(Some(s)) = self.telemetry.receive() {
            f(Event::Telemetry(*s.payload()));
        }
    }
}

/// `CLOCK_MONOTONIC` ns → Unix ns, by the offset between the clocks now.
#[derive(Debug, Clone, Copy)]
pub struct UnixClock {
    offset: i128,
}

impl UnixClock {
    /// The offset between the clocks now.
    pub fn now() -> Self {
        let unix = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        UnixClock { offset: unix as i128 - i128::from(bus::monotonic_ns()) }
    }

    /// A monotonic stamp as Unix ns.
    pub fn unix(&self, monotonic_ns: u64) -> u64 {
        (i128::from(monotonic_ns) + self.offset).max(0) as u64
    }

    /// Now, in Unix ns.
    pub fn unix_now(&self) -> u64 {
        self.unix(bus::monotonic_ns())
    }
}

impl std::fmt::Debug for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Source").finish_non_exhaustive()
    }
}
