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

use crate::messages::{Request, Response, ServiceNames, Telemetry};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{blackboard, event, publish_subscribe, request_response};
use std::time::{Duration, Instant};

/// The iceoryx2 service flavour: inter-process, shared memory.
pub type Ipc = ipc::Service;
/// Key of the single entry of each blackboard.
pub const ENTRY: u64 = 0;

/// Why a service could not be opened or created.
#[derive(Debug, thiserror::Error)]
#[error("{what} `{name}`: {detail}")]
pub struct BusError {
    /// What was being opened.
    pub what: &'static str,
    /// Service or node name.
    pub name: String,
    /// iceoryx2's error.
    pub detail: String,
}

fn err(what: &'static str, name: &str, e: impl std::fmt::Debug) -> BusError {
    BusError { what, name: name.to_owned(), detail: format!("{e:?}") }
}

fn service_name(name: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(name).map_err(|e| err("service name", name, e))
}

/// A node named `name`, after removing the shared-memory leftovers of dead processes
/// (a crashed simulator or daemon would otherwise block re-creating its blackboard).
/// Signal handling stays with the caller.
pub fn node(name: &str) -> Result<Node<Ipc>, BusError> {
    // iceoryx2 logs its own notices to stdout; keep only its errors (IOX2_LOG_LEVEL overrides).
    set_log_level_from_env_or(LogLevel::Error);
    remove_dead_nodes();
    let node_name = NodeName::new(name).map_err(|e| err("node name", name, e))?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| err("node", name, e))
}

/// Removes what dead processes left registered in shared memory (their nodes, ports and
/// their share of every service), so a service only they held goes away. May allocate.
pub fn remove_dead_nodes() {
    let _ = Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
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
) -> Result<Board, BusError> {
    use iceoryx2::service::builder::blackboard::BlackboardCreateError;
    let sn = service_name(name)?;
    let created = node
        .service_builder(&sn)
        .blackboard_creator::<u64>()
        .max_readers(8)
        .max_nodes(16)
        .add::<T>(ENTRY, initial)
        .create();
    let detail = match created {
        Ok(board) => return Ok(board),
        Err(BlackboardCreateError::AlreadyExists) => {
            match node.service_builder(&sn).blackboard_opener::<u64>().max_readers(8).max_nodes(16).open() {
                Ok(board) => return Ok(board),
                Err(e) => format!("exists but cannot be opened: {e:?}"),
            }
        }
        Err(e) => format!("{e:?}"),
    };
    Err(BusError { what: "blackboard", name: name.to_owned(), detail })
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
    Retry(String),
    Fatal(String),
}

/// Runs `attempt` every 10 ms until it succeeds, fails for good, `deadline` passes or
/// `stop()` says to give up; the error is the last attempt's. Set-up only (sleeps).
fn retrying<T>(
    deadline: Duration,
    stop: &dyn Fn() -> bool,
    mut attempt: impl FnMut() -> Result<T, Attempt>,
) -> Result<T, String> {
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
    let board = create_or_open_board(node, name, initial).map_err(|e| Attempt::Retry(e.detail))?;
    let writer = board.writer_builder().create().map_err(|e| match e {
        WriterCreateError::ExceedsMaxSupportedWriters => Attempt::Fatal(
            "another live process writes it: is a second tactus-sim or tactusd running on this instance?".into(),
        ),
        other => Attempt::Fatal(format!("writer: {other:?}")),
    })?;
    let entry = writer.entry::<T>(&ENTRY).map_err(|e| match e {
        // iceoryx2 0.10 (upstream issue #2008): a writer killed while holding the entry
        // leaves it marked taken for as long as the service lives. The service lives while
        // a reader holds it; our readers release a silent writer's board, so wait for that
        // (this attempt's handles are dropped first, or they would keep the service alive).
        EntryHandleMutError::HandleAlreadyExists => Attempt::Retry(
            "its entry is still held by a writer that died; waiting for the readers to release the board".into(),
        ),
        other => Attempt::Fatal(format!("entry: {other:?}")),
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
) -> Result<WrittenBoard<T>, BusError> {
    retrying(deadline, stop, || try_take_board(node, name, initial)).map_err(|detail| BusError {
        what: "blackboard",
        name: name.to_owned(),
        detail,
    })
}

/// Opens the blackboard `name`, retrying until it exists, `deadline` passes, or `stop()`
/// says to give up.
pub fn open_board_retrying(
    node: &Node<Ipc>,
    name: &str,
    deadline: Duration,
    stop: &dyn Fn() -> bool,
) -> Result<Board, BusError> {
    let sn = service_name(name)?;
    retrying(deadline, stop, || {
        node.service_builder(&sn)
            .blackboard_opener::<u64>()
            .max_readers(8)
            .max_nodes(16)
            .open()
            .map_err(|e| Attempt::Retry(format!("{e:?}")))
    })
    .map_err(|detail| BusError { what: "blackboard", name: name.to_owned(), detail })
}

/// Event port factory.
pub type Event = event::PortFactory<Ipc>;

/// Opens or creates the event service `name`. Port lifecycle events are disabled so a
/// listener wakes only for data.
pub fn event(node: &Node<Ipc>, name: &str) -> Result<Event, BusError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_listeners(4)
        .max_notifiers(4)
        .max_nodes(16)
        .disable_notifier_created_event()
        .disable_notifier_dropped_event()
        .disable_notifier_dead_event()
        .open_or_create()
        .map_err(|e| err("event", name, e))
}

/// How a [`wait_until`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// A notification arrived (and every pending one was consumed).
    Notified,
    /// `CLOCK_MONOTONIC` reached the deadline with no notification.
    Deadline,
    /// A signal interrupted the wait: the caller checks why (e.g. termination) and waits
    /// again if it wants to.
    Interrupted,
}

/// Waits for `listener`'s event until `CLOCK_MONOTONIC` reaches `deadline_ns` (absolute),
/// and never longer. Allocation-free; the one blocking call is `ppoll(2)` on the listener's
/// socket, whose timeout is a high-resolution timer.
///
/// Why not iceoryx2's `Listener::timed_wait`: 0.10 turns its timeout into a socket receive
/// timeout truncated to whole microseconds, and a receive timeout of 0 means "wait forever",
/// so a wait with under 1 µs left blocks until the next notification, which never comes
/// once the notifier's process is gone. Its timeouts are also rounded up to the kernel's
/// tick (4-8 ms measured for a 1 µs wait). Here the remaining time is recomputed from the
/// absolute deadline on every pass, a deadline already reached returns at once (after a
/// non-blocking check), and an error of the poll itself sleeps to the deadline instead of
/// spinning or blocking.
pub fn wait_until(listener: &iceoryx2::port::listener::Listener<Ipc>, deadline_ns: u64) -> Wake {
    // SAFETY: the descriptor stays open for as long as `listener` lives, which outlasts
    // this call; it is only polled, never closed here.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    loop {
        let now = monotonic_ns();
        if now >= deadline_ns {
            // Nothing blocks here: a notification that came in the meantime still counts.
            return match listener.try_wait(|_| {}) {
                Ok(k) if k > 0 => Wake::Notified,
                _ => Wake::Deadline,
            };
        }
        let remaining = deadline_ns - now;
        let timeout = libc::timespec {
            tv_sec: (remaining / 1_000_000_000) as libc::time_t,
            tv_nsec: (remaining % 1_000_000_000) as libc::c_long,
        };
        let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd, a valid relative timeout, no signal mask change.
        let rc = unsafe { libc::ppoll(&mut pfd, 1, &timeout, std::ptr::null()) };
        if rc > 0 && pfd.revents & libc::POLLIN != 0 {
            let _ = listener.try_wait(|_| {});
            return Wake::Notified;
        }
        if rc < 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
            return Wake::Interrupted;
        }
        if rc != 0 {
            // The socket is in error (or poll failed): never spin, never block past the
            // deadline.
            sleep_until_ns(deadline_ns);
            return Wake::Deadline;
        }
        // rc == 0: the timer expired; the next pass checks the clock itself.
    }
}

/// Request-response port factory for client requests.
pub type Control = request_response::PortFactory<Ipc, Request, (), Response, ()>;

/// Opens or creates the client request service.
pub fn control(node: &Node<Ipc>, names: &ServiceNames) -> Result<Control, BusError> {
    node.service_builder(&service_name(&names.control)?)
        .request_response::<Request, Response>()
        .max_servers(1)
        .max_clients(16)
        .max_nodes(24)
        .max_active_requests_per_client(2)
        .max_response_buffer_size(2)
        .open_or_create()
        .map_err(|e| err("request-response", &names.control, e))
}

/// Publish-subscribe port factory for telemetry.
pub type TelemetryService = publish_subscribe::PortFactory<Ipc, Telemetry, ()>;

/// Opens or creates the telemetry service.
pub fn telemetry(node: &Node<Ipc>, names: &ServiceNames) -> Result<TelemetryService, BusError> {
    node.service_builder(&service_name(&names.telemetry)?)
        .publish_subscribe::<Telemetry>()
        .max_publishers(1)
        .max_subscribers(16)
        .max_nodes(24)
        .history_size(1)
        .subscriber_max_buffer_size(64)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| err("publish-subscribe", &names.telemetry, e))
}

/// `CLOCK_MONOTONIC` in ns, the clock every message's stamp uses.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

static TERMINATE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
static SIGNAL: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

extern "C" fn on_termination_signal(sig: libc::c_int) {
    // Async-signal-safe: two atomic stores.
    SIGNAL.store(sig, std::sync::atomic::Ordering::SeqCst);
    TERMINATE.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Installs handlers that turn SIGINT and SIGTERM into [`termination_requested`].
pub fn install_termination_handlers() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        install_handler(sig, on_termination_signal);
    }
}

/// Installs `handler` for `sig`; the handlers here only store atomics.
fn install_handler(sig: libc::c_int, handler: extern "C" fn(libc::c_int)) {
    // SAFETY: the handlers passed here only perform atomic stores, which are
    // async-signal-safe; sigaction with a zeroed mask and SA_RESTART is a valid configuration.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = handler as usize;
        action.sa_flags = libc::SA_RESTART;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(sig, &action, std::ptr::null_mut());
    }
}

static RELOAD: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_reload_signal(_sig: libc::c_int) {
    // Async-signal-safe: one atomic store.
    RELOAD.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Installs a SIGHUP handler that turns the signal into [`take_reload_request`] (a
/// service manager's `systemctl reload`). Without it SIGHUP ends the process.
pub fn install_reload_handler() {
    install_handler(libc::SIGHUP, on_reload_signal);
}

/// True once per SIGHUP received since the last call.
pub fn take_reload_request() -> bool {
    RELOAD.swap(false, std::sync::atomic::Ordering::SeqCst)
}

/// True once SIGINT or SIGTERM arrived (after [`install_termination_handlers`]).
pub fn termination_requested() -> bool {
    TERMINATE.load(std::sync::atomic::Ordering::SeqCst)
}

/// The signal that requested termination, 0 if none.
pub fn termination_signal() -> i32 {
    SIGNAL.load(std::sync::atomic::Ordering::SeqCst)
}

/// Sleeps until `CLOCK_MONOTONIC` reaches `deadline_ns` (absolute, so no drift).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc =
            unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if rc != libc::EINTR {
            break;
        }
    }
}

/// Logs through `tracing` to stderr at the level `RUST_LOG` names (default `info`). Colour
/// only on a terminal; under a service manager whose journal stamps each line itself
/// (`JOURNAL_STREAM` set, as systemd does), no timestamp of our own.
pub fn init_logging() {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal());
    if std::env::var_os("JOURNAL_STREAM").is_some() {
        builder.without_time().init();
    } else {
        builder.init();
    }
}
