//! The iceoryx2 services of one instance, opened with identical settings by every process.
//!
//! The real-time path uses only blackboards and events: a blackboard entry is read with
//! an atomic load and written with an atomic store into shared memory, and an event is a
//! notify/wait pair, so neither allocates per tick (publishers do: one heap allocation per
//! `loan_uninit`). Clients never touch these services; they talk to the supervisor over
//! request-response and read decimated telemetry.
//!
//! Start-up order does not matter: each blackboard is created by its writer and opened by
//! its readers, who retry until it exists ([`open_board_retrying`]). Either side may
//! restart while the other runs: the restarted writer takes its board over.

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{blackboard, event, publish_subscribe, request_response};
use std::time::{Duration, Instant};
use tactus_core::wire::messages::{AcceptedOrder, Request, Response, ServiceNames, Telemetry, TickRecord};

/// The iceoryx2 service flavour: inter-process, shared memory.
pub type Ipc = ipc::Service;
/// Key of the single entry of each blackboard.
pub const ENTRY: u64 = 0;

/// Why a node could not be made.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// iceoryx2 refused the name.
    #[error("node name `{name}` is not valid: {detail}")]
    InvalidName {
        /// The name.
        name: String,
        /// iceoryx2's reason.
        detail: String,
    },
    /// iceoryx2 could not create it.
    #[error("cannot create node `{name}`: {detail}")]
    Create {
        /// The name.
        name: String,
        /// iceoryx2's reason.
        detail: String,
    },
}

/// Why an event, request-response or publish-subscribe service could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// iceoryx2 refused the name.
    #[error("service name `{name}` is not valid: {detail}")]
    InvalidName {
        /// The name.
        name: String,
        /// iceoryx2's reason.
        detail: String,
    },
    /// Another program made it with other message types or settings: not a Tactus of
    /// this build. Nothing of it is trusted.
    #[error("{kind} service `{name}` was made by another program with other message types or settings ({detail}): not a Tactus of this build (messages schema {schema}); stop that program or use another instance")]
    Foreign {
        /// `event`, `request-response` or `publish-subscribe`.
        kind: &'static str,
        /// The name.
        name: String,
        /// iceoryx2's reason.
        detail: String,
        /// This build's [`tactus_core::wire::messages::SCHEMA_VERSION`].
        schema: u32,
    },
    /// It could not be opened or created.
    #[error("{kind} service `{name}` cannot be opened or created: {detail}")]
    Open {
        /// `event`, `request-response` or `publish-subscribe`.
        kind: &'static str,
        /// The name.
        name: String,
        /// iceoryx2's reason.
        detail: String,
    },
}

/// Why a blackboard could not be taken (written) or opened (read).
#[derive(Debug, thiserror::Error)]
pub enum BoardError {
    /// iceoryx2 refused the name.
    #[error(transparent)]
    Name(#[from] ServiceError),
    /// Another live process holds the single writer.
    #[error("blackboard `{name}`: another live process writes it: is a second tactus-sim or tactusd running on this instance?")]
    SecondWriter {
        /// The board.
        name: String,
    },
    /// A writer that died still marks the entry taken (iceoryx2 0.10, upstream #2008) and
    /// the readers did not release the board in time.
    #[error("blackboard `{name}`: its entry is still held by a writer that died; the readers did not release the board in time")]
    HeldByDeadWriter {
        /// The board.
        name: String,
    },
    /// It does not exist (yet) or cannot be opened or created.
    #[error("blackboard `{name}` is not available: {detail}")]
    Unavailable {
        /// The board.
        name: String,
        /// iceoryx2's reason.
        detail: String,
    },
    /// Its writer or entry could not be made.
    #[error("blackboard `{name}`: {detail}")]
    Port {
        /// The board.
        name: String,
        /// iceoryx2's reason.
        detail: String,
    },
}

/// A port (reader, writer, listener, notifier, server, publisher) that could not be made.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {detail}")]
pub struct PortError {
    /// Which port, e.g. `state listener`.
    pub what: &'static str,
    /// iceoryx2's reason.
    pub detail: String,
}

/// `map_err` helper: a [`PortError`] for `what` from iceoryx2's error.
pub fn port_error<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> PortError {
    move |e| {
        let detail = format!("{e:?}");
        // Single-place ports (the one request server, the one telemetry publisher) that
        // another live process holds.
        let detail = if detail.contains("ExceedsMaxSupported") {
            format!(
                "{detail}: another live process holds it (is a second tactusd or tactus-sim running on this instance?)"
            )
        } else {
            detail
        };
        PortError { what, detail }
    }
}

/// Any bus set-up failure, for callers that only pass it on.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// A node.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// A service.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// A blackboard.
    #[error(transparent)]
    Board(#[from] BoardError),
    /// A port.
    #[error(transparent)]
    Port(#[from] PortError),
}

fn open_err(kind: &'static str, name: &str, e: impl std::fmt::Debug) -> ServiceError {
    let detail = format!("{e:?}");
    // iceoryx2 names every mismatch of types, pattern or settings `Incompatible...`.
    if detail.contains("Incompatible") {
        let schema = tactus_core::wire::messages::SCHEMA_VERSION;
        return ServiceError::Foreign { kind, name: name.to_owned(), detail, schema };
    }
    ServiceError::Open { kind, name: name.to_owned(), detail }
}

fn service_name(name: &str) -> Result<ServiceName, ServiceError> {
    ServiceName::new(name).map_err(|e| ServiceError::InvalidName { name: name.to_owned(), detail: format!("{e:?}") })
}

/// A node named `name`, after removing the shared-memory leftovers of dead processes
/// (a crashed simulator or daemon would otherwise block re-creating its blackboard).
/// Signal handling stays with the caller.
pub fn node(name: &str) -> Result<Node<Ipc>, NodeError> {
    node_with(name, domain())
}

/// The iceoryx2 settings every Tactus process uses: iceoryx2's own for root; for any other
/// user a domain of that user's (root path `/tmp/iceoryx2-u<uid>/`, file prefix
/// `iox2u<uid>_`), since iceoryx2 0.10's files are their owner's alone and a user's stack
/// (a `tactus demo`, a soak) cannot live in root's. Root's daemon serves other users
/// through its group's control socket ([`crate::access`]).
pub fn domain() -> &'static iceoryx2::config::Config {
    static DOMAIN: std::sync::OnceLock<iceoryx2::config::Config> = std::sync::OnceLock::new();
    DOMAIN.get_or_init(|| {
        crate::logging::route_iceoryx2_logs();
        let mut config = iceoryx2::config::Config::global_config().clone();
        // SAFETY: geteuid has no preconditions.
        let uid = unsafe { libc::geteuid() };
        if uid != 0 {
            use iceoryx2::prelude::*;
            use tactus_core::wire::messages::places::{USER_DOMAIN_PREFIX, USER_DOMAIN_ROOT};
            let root = USER_DOMAIN_ROOT.replace("UID", &uid.to_string());
            let prefix = USER_DOMAIN_PREFIX.replace("UID", &uid.to_string());
            if let (Ok(root), Ok(prefix)) = (Path::new(root.as_bytes()), FileName::new(prefix.as_bytes())) {
                config.global.set_root_path(&root);
                config.global.prefix = prefix;
            }
        }
        config
    })
}

/// A node whose waits on another process's service creation last at most
/// `creation_timeout` (iceoryx2's default is 1 s): for a real-time loop that looks for a
/// service another process creates, and must not stall a second when that process dies
/// in the middle of creating it.
pub fn node_with_creation_timeout(name: &str, creation_timeout: std::time::Duration) -> Result<Node<Ipc>, NodeError> {
    let mut config = domain().clone();
    config.global.creation_timeout = creation_timeout;
    node_with(name, &config)
}

fn node_with(name: &str, config: &iceoryx2::config::Config) -> Result<Node<Ipc>, NodeError> {
    // (iceoryx2's log is routed into ours already: `config` came from `domain()`.)
    remove_dead_nodes();
    let node_name =
        NodeName::new(name).map_err(|e| NodeError::InvalidName { name: name.to_owned(), detail: format!("{e:?}") })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| NodeError::Create { name: name.to_owned(), detail: format!("{e:?}") })
}

/// Removes what dead processes left registered in shared memory (their nodes, ports and
/// their share of every service), so a service only they held goes away. May allocate.
pub fn remove_dead_nodes() {
    let _ = Node::<Ipc>::list(domain(), |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
}

/// Readers and nodes a blackboard admits; the same on every side, or opening fails.
const BOARD_READERS: usize = 8;
const BOARD_NODES: usize = 16;

/// The opener of blackboard `sn`, with the settings every process uses.
fn opener<'a>(node: &'a Node<Ipc>, sn: &'a ServiceName) -> iceoryx2::service::builder::blackboard::Opener<u64, Ipc> {
    node.service_builder(sn).blackboard_opener::<u64>().max_readers(BOARD_READERS).max_nodes(BOARD_NODES)
}

/// Blackboard port factory.
pub type Board = blackboard::PortFactory<Ipc, u64>;

/// Creates blackboard `name` with one entry of `initial`'s type, or opens it when it exists
/// already: the other side keeps it open while this process restarts (a crashed daemon
/// under a service manager, a rebooted plant), and the restarted writer takes it over.
/// One attempt; [`take_board`] retries.
fn create_or_open_board<T: ZeroCopySend + Copy + 'static>(
    node: &Node<Ipc>,
    name: &str,
    initial: T,
) -> Result<Board, BoardError> {
    use iceoryx2::service::builder::blackboard::BlackboardCreateError;
    let sn = service_name(name)?;
    let created = node
        .service_builder(&sn)
        .blackboard_creator::<u64>()
        .max_readers(BOARD_READERS)
        .max_nodes(BOARD_NODES)
        .add::<T>(ENTRY, initial)
        .create();
    let detail = match created {
        Ok(board) => return Ok(board),
        Err(BlackboardCreateError::AlreadyExists) => match opener(node, &sn).open() {
            Ok(board) => return Ok(board),
            Err(e) => format!("exists but cannot be opened: {e:?}"),
        },
        Err(e) => format!("{e:?}"),
    };
    Err(BoardError::Unavailable { name: name.to_owned(), detail })
}

/// A blackboard this process writes: its single entry's handle, the writer and the
/// service, dropped in that order.
pub struct WrittenBoard<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> {
    /// The entry; `update_with_copy` is an atomic store into shared memory.
    pub entry: iceoryx2::port::writer::EntryHandleMut<Ipc, u64, T>,
    _writer: iceoryx2::port::writer::Writer<Ipc, u64>,
    _board: Board,
}

impl<T: ZeroCopySend + Copy + std::fmt::Debug + 'static> std::fmt::Debug for WrittenBoard<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WrittenBoard").finish_non_exhaustive()
    }
}

/// Why one attempt failed, and whether waiting may help.
enum Attempt {
    Retry(BoardError),
    Fatal(BoardError),
}

/// Runs `attempt` every 10 ms until it succeeds, fails for good, `deadline` passes or
/// `stop()` says to give up; the error is the last attempt's. Set-up only (sleeps).
fn retrying<T>(
    deadline: Duration,
    stop: &dyn Fn() -> bool,
    mut attempt: impl FnMut() -> Result<T, Attempt>,
) -> Result<T, BoardError> {
    let start = Instant::now();
    loop {
        match attempt() {
            Ok(x) => return Ok(x),
            Err(Attempt::Fatal(detail)) => return Err(detail),
            Err(Attempt::Retry(detail)) => {
                if start.elapsed() >= deadline || stop() {
                    return Err(detail);
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
}

fn try_take_board<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
    node: &Node<Ipc>,
    name: &str,
    initial: T,
) -> Result<WrittenBoard<T>, Attempt> {
    use iceoryx2::port::writer::{EntryHandleMutError, WriterCreateError};
    let board = create_or_open_board(node, name, initial).map_err(Attempt::Retry)?;
    let name = name.to_owned();
    let writer = board.writer_builder().create().map_err(|e| match e {
        WriterCreateError::ExceedsMaxSupportedWriters => {
            Attempt::Fatal(BoardError::SecondWriter { name: name.clone() })
        }
        other => Attempt::Fatal(BoardError::Port { name: name.clone(), detail: format!("writer: {other:?}") }),
    })?;
    let entry = writer.entry::<T>(&ENTRY).map_err(|e| match e {
        // iceoryx2 0.10 (upstream issue #2008): a writer killed while holding the entry
        // leaves it marked taken for as long as the service lives. The service lives while
        // a reader holds it; our readers release a silent writer's board, so wait for that
        // (this attempt's handles are dropped first, or they would keep the service alive).
        EntryHandleMutError::HandleAlreadyExists => Attempt::Retry(BoardError::HeldByDeadWriter { name: name.clone() }),
        EntryHandleMutError::EntryDoesNotExist => Attempt::Fatal(BoardError::Port {
            name: name.clone(),
            detail: format!(
                "has no {} entry: another program made it (not a Tactus of this build); stop it or use another instance",
                std::any::type_name::<T>().rsplit("::").next().unwrap_or("expected")
            ),
        }),
    })?;
    Ok(WrittenBoard { entry, _writer: writer, _board: board })
}

/// Creates blackboard `name` with one entry (initially `initial`) and takes its writer and
/// entry; when it exists already (the readers held it while this process restarted), takes
/// it over. Retries until `deadline` passes or `stop()` says to give up. May allocate.
pub fn take_board<T: ZeroCopySend + Copy + std::fmt::Debug + 'static>(
    node: &Node<Ipc>,
    name: &str,
    initial: T,
    deadline: Duration,
    stop: &dyn Fn() -> bool,
) -> Result<WrittenBoard<T>, BoardError> {
    retrying(deadline, stop, || try_take_board(node, name, initial))
}

/// Opens the blackboard `name`, retrying until it exists, `deadline` passes, or `stop()`
/// says to give up.
pub fn open_board_retrying(
    node: &Node<Ipc>,
    name: &str,
    deadline: Duration,
    stop: &dyn Fn() -> bool,
) -> Result<Board, BoardError> {
    let sn = service_name(name)?;
    retrying(deadline, stop, || {
        node.service_builder(&sn)
            .blackboard_opener::<u64>()
            .max_readers(8)
            .max_nodes(16)
            .open()
            .map_err(|e| Attempt::Retry(BoardError::Unavailable { name: name.to_owned(), detail: format!("{e:?}") }))
    })
}

/// Event port factory.
pub type Event = event::PortFactory<Ipc>;

/// Opens or creates the event service `name`. Port lifecycle events are disabled so a
/// listener wakes only for data.
pub fn event(node: &Node<Ipc>, name: &str) -> Result<Event, ServiceError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_listeners(4)
        .max_notifiers(4)
        .max_nodes(16)
        .disable_notifier_created_event()
        .disable_notifier_dropped_event()
        .disable_notifier_dead_event()
        .open_or_create()
        .map_err(|e| open_err("event", name, e))
}

/// An event service of this process alone (its name carries `owner`, `tag` and the
/// process id) and a listener on it, for the tests of waits (`bus/tests/wait.rs`, the
/// daemon's loop): nothing else opens it, so only the test notifies it.
pub fn private_listener(
    owner: &str,
    tag: &str,
) -> Result<(Node<Ipc>, Event, iceoryx2::port::listener::Listener<Ipc>), String> {
    let name = format!("{owner}-{tag}-{}", std::process::id());
    let node = self::node(&name).map_err(|e| e.to_string())?;
    let event = event(&node, &format!("tactus/test/{name}/event")).map_err(|e| e.to_string())?;
    let listener = event.listener_builder().create().map_err(|e| format!("listener: {e:?}"))?;
    Ok((node, event, listener))
}

use tactus_core::wire::messages::service_settings;

/// Request-response port factory for client requests.
pub type Control = request_response::PortFactory<Ipc, Request, (), Response, ()>;

pub use tactus_core::wire::messages::service_settings::{
    CONTROL_MAX_CLIENTS as MAX_CLIENTS, CONTROL_MAX_REQUESTS_IN_FLIGHT as MAX_REQUESTS_IN_FLIGHT,
    TELEMETRY_MAX_SUBSCRIBERS as MAX_SUBSCRIBERS,
};

/// Opens or creates the client request service.
pub fn control(node: &Node<Ipc>, names: &ServiceNames) -> Result<Control, ServiceError> {
    node.service_builder(&service_name(&names.control)?)
        .request_response::<Request, Response>()
        .max_servers(1)
        .max_clients(MAX_CLIENTS)
        .max_nodes(service_settings::CONTROL_MAX_NODES)
        .max_active_requests_per_client(MAX_REQUESTS_IN_FLIGHT)
        .max_response_buffer_size(service_settings::CONTROL_RESPONSE_BUFFER)
        .open_or_create()
        .map_err(|e| open_err("request-response", &names.control, e))
}

/// Publish-subscribe port factory for telemetry.
pub type TelemetryService = publish_subscribe::PortFactory<Ipc, Telemetry, ()>;

/// Opens or creates the telemetry service.
pub fn telemetry(node: &Node<Ipc>, names: &ServiceNames) -> Result<TelemetryService, ServiceError> {
    node.service_builder(&service_name(&names.telemetry)?)
        .publish_subscribe::<Telemetry>()
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(service_settings::TELEMETRY_MAX_NODES)
        .history_size(service_settings::TELEMETRY_HISTORY)
        .subscriber_max_buffer_size(service_settings::TELEMETRY_BUFFER)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| open_err("publish-subscribe", &names.telemetry, e))
}

/// Publish-subscribe port factory for the per-tick trace.
pub type TraceService = publish_subscribe::PortFactory<Ipc, TickRecord, ()>;

/// Opens or creates the per-tick trace service (one publisher: the supervisor; a record
/// per tick; a subscriber that falls [`service_settings::TRACE_BUFFER`] behind loses the
/// oldest and sees the gap in [`TickRecord::seq`]).
pub fn trace(node: &Node<Ipc>, names: &ServiceNames) -> Result<TraceService, ServiceError> {
    node.service_builder(&service_name(&names.trace)?)
        .publish_subscribe::<TickRecord>()
        .max_publishers(1)
        .max_subscribers(service_settings::TRACE_MAX_SUBSCRIBERS)
        .max_nodes(service_settings::TRACE_MAX_NODES)
        .history_size(service_settings::TRACE_HISTORY)
        .subscriber_max_buffer_size(service_settings::TRACE_BUFFER)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| open_err("publish-subscribe", &names.trace, e))
}

/// Publish-subscribe port factory for accepted orders.
pub type OrdersService = publish_subscribe::PortFactory<Ipc, AcceptedOrder, ()>;

/// Opens or creates the accepted-orders service (the newest
/// [`service_settings::ORDERS_HISTORY`] reach a subscriber that comes later).
pub fn orders(node: &Node<Ipc>, names: &ServiceNames) -> Result<OrdersService, ServiceError> {
    node.service_builder(&service_name(&names.orders)?)
        .publish_subscribe::<AcceptedOrder>()
        .max_publishers(1)
        .max_subscribers(service_settings::TRACE_MAX_SUBSCRIBERS)
        .max_nodes(service_settings::TRACE_MAX_NODES)
        .history_size(service_settings::ORDERS_HISTORY)
        .subscriber_max_buffer_size(service_settings::ORDERS_BUFFER)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| open_err("publish-subscribe", &names.orders, e))
}

/// Publish-subscribe port factory for the daemon's description (JSON bytes).
pub type DescriptionService = publish_subscribe::PortFactory<Ipc, [u8], ()>;

/// Opens or creates the description service: the newest description reaches every
/// subscriber, also one that comes later.
pub fn description(node: &Node<Ipc>, names: &ServiceNames) -> Result<DescriptionService, ServiceError> {
    node.service_builder(&service_name(&names.description)?)
        .publish_subscribe::<[u8]>()
        .max_publishers(1)
        .max_subscribers(service_settings::TRACE_MAX_SUBSCRIBERS)
        .max_nodes(service_settings::TRACE_MAX_NODES)
        .history_size(service_settings::DESCRIPTION_HISTORY)
        .subscriber_max_buffer_size(service_settings::DESCRIPTION_BUFFER)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| open_err("publish-subscribe", &names.description, e))
}
