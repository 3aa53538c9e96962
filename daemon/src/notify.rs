//! The service manager's notification protocol (systemd's `sd_notify`): readiness, status
//! lines, stopping, and the watchdog, as datagrams to the socket named in `NOTIFY_SOCKET`.
//!
//! Without `NOTIFY_SOCKET` (started by hand) every call does nothing, so the daemon behaves
//! the same with or without a service manager. Only the supervisor thread sends.

use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

/// What is wrong with the service manager's environment.
#[derive(Debug, thiserror::Error)]
pub enum NotifyError {
    /// `NOTIFY_SOCKET` is neither an absolute path nor an abstract name (`@...`).
    #[error("NOTIFY_SOCKET = {0:?}: must be an absolute path or start with '@'")]
    BadSocket(String),
    /// `WATCHDOG_USEC` is not a positive integer.
    #[error("WATCHDOG_USEC = {0:?}: must be a positive number of microseconds")]
    BadWatchdog(String),
    /// The notification socket could not be created.
    #[error("notification socket: {0}")]
    Io(#[from] std::io::Error),
}

/// The connection to the service manager, if there is one.
#[derive(Debug)]
pub struct ServiceManager {
    socket: Option<(UnixDatagram, SocketAddr)>,
    watchdog: Option<Duration>,
}

impl ServiceManager {
    /// Reads `NOTIFY_SOCKET`, `WATCHDOG_USEC` and `WATCHDOG_PID` (the watchdog applies when
    /// `WATCHDOG_PID` is absent or names this process).
    pub fn from_env() -> Result<Self, NotifyError> {
        let socket = match std::env::var("NOTIFY_SOCKET") {
            Ok(name) if !name.is_empty() => {
                let addr = if let Some(abstract_name) = name.strip_prefix('@') {
                    SocketAddr::from_abstract_name(abstract_name.as_bytes())?
                } else if name.starts_with('/') {
                    SocketAddr::from_pathname(&name)?
                } else {
                    return Err(NotifyError::BadSocket(name));
                };
                Some((UnixDatagram::unbound()?, addr))
            }
            _ => None,
        };
        let ours = match std::env::var("WATCHDOG_PID") {
            Ok(pid) => pid.trim().parse::<u32>().ok() == Some(std::process::id()),
            Err(_) => true,
        };
        let watchdog = match std::env::var("WATCHDOG_USEC") {
            Ok(text) if ours && socket.is_some() => match text.trim().parse::<u64>() {
                Ok(us) if us > 0 => Some(Duration::from_micros(us)),
                _ => return Err(NotifyError::BadWatchdog(text)),
            },
            _ => None,
        };
        Ok(ServiceManager { socket, watchdog })
    }

    /// True when a service manager listens.
    pub fn present(&self) -> bool {
        self.socket.is_some()
    }

    /// How often to confirm liveness: half the manager's watchdog timeout, if it set one.
    pub fn watchdog_interval(&self) -> Option<Duration> {
        self.watchdog.map(|t| t / 2)
    }

    fn send(&self, message: &str) {
        if let Some((socket, addr)) = &self.socket {
            if let Err(e) = socket.send_to_addr(message.as_bytes(), addr) {
                tracing::warn!("service manager notification failed: {e}");
            }
        }
    }

    /// Start-up is complete: requests are served.
    pub fn ready(&self, status: &str) {
        self.send(&format!("READY=1\nMAINPID={}\nSTATUS={status}", std::process::id()));
    }

    /// A one-line status the manager shows (`systemctl status`).
    pub fn status(&self, status: &str) {
        self.send(&format!("STATUS={status}"));
    }

    /// A reload has begun; [`ServiceManager::ready`] ends it (`Type=notify-reload`).
    pub fn reloading(&self) {
        let usec = tactus_bus::monotonic_ns() / 1000;
        self.send(&format!("RELOADING=1\nMONOTONIC_USEC={usec}"));
    }

    /// Shutdown has begun.
    pub fn stopping(&self) {
        self.send("STOPPING=1");
    }

    /// The daemon is alive: its real-time thread made progress since the last call.
    pub fn watchdog(&self) {
        self.send("WATCHDOG=1");
    }
}
