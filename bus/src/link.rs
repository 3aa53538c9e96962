//! A client's link to one daemon instance (the CLI's and the bridge's): requests with a
//! timeout, telemetry stream.

use crate::access::{SocketClient, SocketError};
use crate::{self as bus, Ipc};
use std::time::{Duration, Instant};
use tactus_core::control::setpoint::Setpoint;
use tactus_core::wire::messages::{
    Request, RequestKind, Response, ServiceNames, Telemetry, WireSetpoint, SCHEMA_VERSION,
};

/// How long a request waits for its answer.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(2);

/// How long a request waits for a daemon to appear on an instance that has none, before
/// it fails with [`LinkError::NoDaemon`].
pub const NO_DAEMON_GRACE: Duration = Duration::from_millis(100);

/// Why a request got no answer.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// Bus set-up failed.
    #[error("{0}")]
    Bus(String),
    /// No daemon serves the instance at all (no server port on its request service).
    #[error("no tactusd serves instance `{instance}`: none is running there (start one with `tactusd --config FILE --instance {instance}`)")]
    NoDaemon {
        /// Instance.
        instance: String,
    },
    /// The request service serves as many clients as it can (its queue is bounded).
    #[error("instance `{instance}` serves at most {max} clients at once and all are taken: try again when one leaves")]
    Full {
        /// Instance.
        instance: String,
        /// The bound.
        max: usize,
    },
    /// This client already has as many requests unanswered as the service allows.
    #[error("at most {max} requests of one client may be unanswered at once")]
    TooManyInFlight {
        /// The bound.
        max: usize,
    },
    /// The control socket refused or failed (not in the instance's group, say).
    #[error("{0}")]
    Socket(SocketError),
    /// No daemon answered in time.
    #[error("no answer from tactusd on instance `{instance}` within {timeout:?}: is it running?")]
    Timeout {
        /// Instance.
        instance: String,
        /// How long we waited.
        timeout: Duration,
    },
}

/// A client connection: the instance's iceoryx2 request service, or (for a user who is
/// not root) its group's control socket ([`crate::access`]).
pub struct Link {
    instance: String,
    via: Via,
}

// One `Link` per client process, made once: the bus variant's size costs nothing a box
// would save.
#[allow(clippy::large_enum_variant)]
enum Via {
    Bus {
        node: iceoryx2::node::Node<Ipc>,
        client: iceoryx2::port::client::Client<Ipc, Request, (), Response, ()>,
        control: bus::Control,
        names: ServiceNames,
    },
    Socket(std::cell::RefCell<SocketClient>),
}

impl std::fmt::Debug for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Link").field("instance", &self.instance).finish_non_exhaustive()
    }
}

/// True when this process runs as root (it may use every iceoryx2 file of root's).
fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

impl Link {
    /// Opens the request service of `instance`; a user who is not root uses the
    /// instance's control socket when it has one.
    pub fn open(instance: &str) -> Result<Self, LinkError> {
        let names = ServiceNames::for_instance(instance).map_err(|e| LinkError::Bus(e.to_string()))?;
        let socket = |c| Link { instance: instance.to_owned(), via: Via::Socket(std::cell::RefCell::new(c)) };
        if !is_root() {
            match SocketClient::connect(instance) {
                Ok(Some(c)) => return Ok(socket(c)),
                Ok(None) => {}
                Err(e) => return Err(LinkError::Socket(e)),
            }
        }
        let link = Self::open_bus(instance, names)?;
        if is_root() && !link.daemon_on_bus() {
            // Root's own iceoryx2 domain has no such daemon: one run by the service user
            // (tactusd@ runs as `tactus`) serves root through its group's socket as well.
            if let Ok(Some(c)) = SocketClient::connect(instance) {
                return Ok(socket(c));
            }
        }
        Ok(link)
    }

    /// True while some daemon's server port is on this link's request service.
    fn daemon_on_bus(&self) -> bool {
        use iceoryx2::service::port_factory::PortFactory;
        match &self.via {
            Via::Bus { control, .. } => control.dynamic_config().number_of_servers() > 0,
            Via::Socket(_) => true,
        }
    }

    fn open_bus(instance: &str, names: ServiceNames) -> Result<Self, LinkError> {
        let node = bus::node(&format!("tactus-client-{instance}-{}", std::process::id())).map_err(|e| {
            if is_root() {
                LinkError::Bus(e.to_string())
            } else {
                LinkError::Bus(format!(
                    "{e} (iceoryx2's files are its owner's alone: if root runs tactusd here, ask for its [daemon] group)"
                ))
            }
        })?;
        let control = bus::control(&node, &names).map_err(|e| LinkError::Bus(e.to_string()))?;
        let client = control.client_builder().create().map_err(|e| match e {
            iceoryx2::service::port_factory::client::ClientCreateError::ExceedsMaxSupportedClients => {
                LinkError::Full { instance: instance.to_owned(), max: bus::MAX_CLIENTS }
            }
            e => LinkError::Bus(format!("request client: {e:?}")),
        })?;
        Ok(Link { instance: instance.to_owned(), via: Via::Bus { node, client, control, names } })
    }

    /// Sends one request and waits for its answer.
    pub fn request(&self, kind: RequestKind, setpoint: Option<&Setpoint>) -> Result<Response, LinkError> {
        let setpoint = setpoint.map_or(
            WireSetpoint::encode(&Setpoint::hold(Default::default(), 0.0, nalgebra::Vector3::z())),
            WireSetpoint::encode,
        );
        let request = Request { schema: SCHEMA_VERSION, kind: kind.code(), setpoint };
        let (node, client) = match &self.via {
            Via::Bus { node, client, .. } => (node, client),
            Via::Socket(socket) => {
                return socket.borrow_mut().request(&request, REQUEST_TIMEOUT).map_err(|e| match e {
                    SocketError::Timeout { .. } => {
                        LinkError::Timeout { instance: self.instance.clone(), timeout: REQUEST_TIMEOUT }
                    }
                    e => LinkError::Socket(e),
                })
            }
        };
        // True while some daemon's server port is on the request service (a daemon that
        // died without cleaning up stays counted until `bus::remove_dead_nodes`).
        let daemon_present = || self.daemon_on_bus();
        let start = Instant::now();
        // No server at all: fail fast rather than after the whole timeout; a daemon has
        // NO_DAEMON_GRACE to appear (one starting right now). (A killed daemon's port stays
        // counted until some process clears dead nodes: then the timeout below applies.)
        if !daemon_present() {
            while !daemon_present() {
                if start.elapsed() >= NO_DAEMON_GRACE {
                    return Err(LinkError::NoDaemon { instance: self.instance.clone() });
                }
                let _ = node.wait(Duration::from_millis(5));
            }
        }
        // A server that appeared a moment ago may not be connected yet: resend until one
        // received the request, but never twice to a server that has it (a move taken twice
        // would restart its trajectory).
        while start.elapsed() < REQUEST_TIMEOUT {
            let pending = client.send_copy(request).map_err(|e| match e {
                iceoryx2::port::client::RequestSendError::ExceedsMaxActiveRequests => {
                    LinkError::TooManyInFlight { max: bus::MAX_REQUESTS_IN_FLIGHT }
                }
                e => LinkError::Bus(format!("send request: {e:?}")),
            })?;
            let delivered = pending.number_of_server_connections() > 0;
            let resend_at =
                if delivered { start + REQUEST_TIMEOUT } else { Instant::now() + Duration::from_millis(250) };
            while Instant::now() < resend_at {
                if let Ok(Some(response)) = pending.receive() {
                    return Ok(*response.payload());
                }
                let _ = node.wait(Duration::from_millis(1));
            }
        }
        Err(LinkError::Timeout { instance: self.instance.clone(), timeout: REQUEST_TIMEOUT })
    }

    /// The daemon's status.
    pub fn status(&self) -> Result<Telemetry, LinkError> {
        Ok(self.request(RequestKind::Status, None)?.telemetry)
    }

    /// A telemetry subscriber (over the control socket: a status request at 50 Hz on a
    /// connection of its own).
    pub fn telemetry(&self) -> Result<TelemetryStream, LinkError> {
        let (node, names) = match &self.via {
            Via::Bus { node, names, .. } => (node, names),
            Via::Socket(_) => {
                let link = Link::open(&self.instance)?;
                return Ok(TelemetryStream::Polled {
                    link: Box::new(link),
                    next: std::cell::Cell::new(Instant::now()),
                });
            }
        };
        let service = bus::telemetry(node, names).map_err(|e| LinkError::Bus(e.to_string()))?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| LinkError::Bus(format!("telemetry subscriber: {e:?}")))?;
        Ok(TelemetryStream::Subscribed { subscriber, _service: service })
    }

    /// Sleeps on the node (returns early on a signal the node sees).
    pub fn wait(&self, d: Duration) {
        match &self.via {
            Via::Bus { node, .. } => {
                let _ = node.wait(d);
            }
            Via::Socket(_) => std::thread::sleep(d),
        }
    }
}

/// How often a telemetry stream over the control socket asks for the status.
const POLLED_TELEMETRY: Duration = Duration::from_millis(20);

/// Decimated telemetry samples.
pub enum TelemetryStream {
    /// The iceoryx2 telemetry service.
    Subscribed {
        /// Its subscriber.
        subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, Telemetry, ()>,
        /// The service, kept open.
        _service: bus::TelemetryService,
    },
    /// Status requests over the control socket, every [`POLLED_TELEMETRY`].
    Polled {
        /// A link of its own.
        link: Box<Link>,
        /// When the next is due.
        next: std::cell::Cell<Instant>,
    },
}

impl std::fmt::Debug for TelemetryStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TelemetryStream").finish_non_exhaustive()
    }
}

impl TelemetryStream {
    /// Every sample received since the last call, oldest first.
    pub fn drain(&self, out: &mut Vec<Telemetry>) {
        match self {
            TelemetryStream::Subscribed { subscriber, .. } => {
                while let Ok(Some(s)) = subscriber.receive() {
                    out.push(*s.payload());
                }
            }
            TelemetryStream::Polled { link, next } => {
                let now = Instant::now();
                if now >= next.get() {
                    next.set((next.get() + POLLED_TELEMETRY).max(now));
                    if let Ok(t) = link.status() {
                        out.push(t);
                    }
                }
            }
        }
    }
}
