//! The client's link to one daemon instance: requests with a timeout, telemetry stream.

use std::time::{Duration, Instant};
use tactus_bus::{self as bus, Ipc};
use tactus_core::messages::{Request, RequestKind, Response, ServiceNames, Telemetry, WireSetpoint, SCHEMA_VERSION};
use tactus_core::setpoint::Setpoint;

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
    /// No daemon answered in time.
    #[error("no answer from tactusd on instance `{instance}` within {timeout:?}: is it running?")]
    Timeout {
        /// Instance.
        instance: String,
        /// How long we waited.
        timeout: Duration,
    },
}

/// A client connection.
pub struct Link {
    instance: String,
    node: iceoryx2::node::Node<Ipc>,
    client: iceoryx2::port::client::Client<Ipc, Request, (), Response, ()>,
    control: bus::Control,
    names: ServiceNames,
}

impl std::fmt::Debug for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Link").field("instance", &self.instance).finish_non_exhaustive()
    }
}

impl Link {
    /// Opens the request service of `instance`.
    pub fn open(instance: &str) -> Result<Self, LinkError> {
        let names = ServiceNames::for_instance(instance).map_err(|e| LinkError::Bus(e.to_string()))?;
        let node = bus::node(&format!("tactus-client-{instance}-{}", std::process::id()))
            .map_err(|e| LinkError::Bus(e.to_string()))?;
        let control = bus::control(&node, &names).map_err(|e| LinkError::Bus(e.to_string()))?;
        let client = control.client_builder().create().map_err(|e| match e {
            iceoryx2::service::port_factory::client::ClientCreateError::ExceedsMaxSupportedClients => {
                LinkError::Full { instance: instance.to_owned(), max: bus::MAX_CLIENTS }
            }
            e => LinkError::Bus(format!("request client: {e:?}")),
        })?;
        Ok(Link { instance: instance.to_owned(), node, client, control, names })
    }

    /// True while some daemon's server port is on the request service (a daemon that died
    /// without cleaning up stays counted until `bus::remove_dead_nodes` clears it).
    fn daemon_present(&self) -> bool {
        use iceoryx2::service::port_factory::PortFactory;
        self.control.dynamic_config().number_of_servers() > 0
    }

    /// Sends one request and waits for its answer.
    pub fn request(&self, kind: RequestKind, setpoint: Option<&Setpoint>) -> Result<Response, LinkError> {
        let setpoint = setpoint.map_or(
            WireSetpoint::encode(&Setpoint::hold(Default::default(), 0.0, nalgebra::Vector3::z())),
            WireSetpoint::encode,
        );
        let request = Request { schema: SCHEMA_VERSION, kind: kind.code(), setpoint };
        let start = Instant::now();
        // No server at all: fail fast rather than after the whole timeout; a daemon has
        // NO_DAEMON_GRACE to appear (one starting right now). (A killed daemon's port stays
        // counted until some process clears dead nodes: then the timeout below applies.)
        if !self.daemon_present() {
            while !self.daemon_present() {
                if start.elapsed() >= NO_DAEMON_GRACE {
                    return Err(LinkError::NoDaemon { instance: self.instance.clone() });
                }
                let _ = self.node.wait(Duration::from_millis(5));
            }
        }
        // A server that appeared a moment ago may not be connected yet: resend until one
        // received the request, but never twice to a server that has it (a move taken twice
        // would restart its trajectory).
        while start.elapsed() < REQUEST_TIMEOUT {
            let pending = self.client.send_copy(request).map_err(|e| match e {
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
                let _ = self.node.wait(Duration::from_millis(1));
            }
        }
        Err(LinkError::Timeout { instance: self.instance.clone(), timeout: REQUEST_TIMEOUT })
    }

    /// The daemon's status.
    pub fn status(&self) -> Result<Telemetry, LinkError> {
        Ok(self.request(RequestKind::Status, None)?.telemetry)
    }

    /// A telemetry subscriber.
    pub fn telemetry(&self) -> Result<TelemetryStream, LinkError> {
        let service = bus::telemetry(&self.node, &self.names).map_err(|e| LinkError::Bus(e.to_string()))?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| LinkError::Bus(format!("telemetry subscriber: {e:?}")))?;
        Ok(TelemetryStream { subscriber, _service: service })
    }

    /// Sleeps on the node (returns early on a signal the node sees).
    pub fn wait(&self, d: Duration) {
        let _ = self.node.wait(d);
    }
}

/// Decimated telemetry samples.
pub struct TelemetryStream {
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, Telemetry, ()>,
    _service: bus::TelemetryService,
}

impl std::fmt::Debug for TelemetryStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TelemetryStream").finish_non_exhaustive()
    }
}

impl TelemetryStream {
    /// Every sample received since the last call, oldest first.
    pub fn drain(&self, out: &mut Vec<Telemetry>) {
        while let Ok(Some(s)) = self.subscriber.receive() {
            out.push(*s.payload());
        }
    }
}
