//! Log set-up: `tracing` to stderr, journald-aware, with iceoryx2's own messages routed
//! into it.

use iceoryx2::prelude::{set_log_level_from_env_or, LogLevel};
use std::fmt::Write as _;

/// Logs through `tracing` to stderr at the level `RUST_LOG` names (default `info`). Colour
/// only on a terminal; under a service manager whose journal stamps each line itself
/// (`JOURNAL_STREAM` set, as systemd does), no timestamp of our own. iceoryx2's messages
/// go into the same log (routed when Tactus first enters iceoryx2, [`crate::services::domain`]).
pub fn init_logging() {
    init_logging_at("info", true);
}

/// The command-line client's log: warnings and errors only (`RUST_LOG` overrides), no
/// timestamp, so a message that reaches an operator's terminal is one that means something.
pub fn init_cli_logging() {
    init_logging_at("warn", false);
}

fn init_logging_at(default: &str, timestamps: bool) {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal());
    if !timestamps || std::env::var_os("JOURNAL_STREAM").is_some() {
        builder.without_time().init();
    } else {
        builder.init();
    }
}

/// The first bytes of a message, formatted on the stack (a log call must not allocate: a
/// real-time thread may reach one).
struct Head {
    bytes: [u8; 96],
    len: usize,
}

impl std::fmt::Write for Head {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let take = s.len().min(self.bytes.len() - self.len);
        self.bytes[self.len..self.len + take].copy_from_slice(&s.as_bytes()[..take]);
        self.len += take;
        Ok(())
    }
}

/// iceoryx2's warning that no config file exists and its defaults are used. That is how
/// Tactus runs (it sets its own domain, [`crate::services::domain`]); iceoryx2 0.10 looks
/// for `config/iceoryx2.toml` in the working directory, then the user's and the system's
/// config directories, and warns when none is there.
const NO_CONFIG_FILE: &str = "No config file was loaded";

/// iceoryx2's messages as `tracing` events (target `iceoryx2`, its origin as a field), at
/// their own level, except [`NO_CONFIG_FILE`], which is debug: a fresh machine has no
/// iceoryx2 config, and nothing is wrong with that.
struct IceoryxToTracing;

impl iceoryx2_log::Log for IceoryxToTracing {
    fn log(&self, level: LogLevel, origin: std::fmt::Arguments, message: std::fmt::Arguments) {
        let level = match level {
            LogLevel::Warn if starts_with(&message, NO_CONFIG_FILE) => LogLevel::Debug,
            l => l,
        };
        match level {
            LogLevel::Trace => tracing::trace!(target: "iceoryx2", origin = %origin, "{message}"),
            LogLevel::Debug => tracing::debug!(target: "iceoryx2", origin = %origin, "{message}"),
            LogLevel::Info => tracing::info!(target: "iceoryx2", origin = %origin, "{message}"),
            LogLevel::Warn => tracing::warn!(target: "iceoryx2", origin = %origin, "{message}"),
            LogLevel::Error | LogLevel::Fatal => tracing::error!(target: "iceoryx2", origin = %origin, "{message}"),
        }
    }
}

/// True when `message` formats to text starting with `prefix` (formatted on the stack,
/// only as far as the prefix).
fn starts_with(message: &std::fmt::Arguments, prefix: &str) -> bool {
    let mut head = Head { bytes: [0; 96], len: 0 };
    let _ = write!(head, "{message}");
    head.bytes[..head.len].starts_with(prefix.as_bytes())
}

static ICEORYX_TO_TRACING: IceoryxToTracing = IceoryxToTracing;

/// Routes iceoryx2's log into `tracing` and sets its level: errors by default (its notices
/// are its own business), `IOX2_LOG_LEVEL` overrides. Must run before iceoryx2's first
/// message (its logger can be set only once); every Tactus entry into iceoryx2 goes through
/// [`crate::services::domain`], which calls this, and nothing else does. Idempotent.
pub(crate) fn route_iceoryx2_logs() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        iceoryx2::prelude::set_logger(&ICEORYX_TO_TRACING);
        set_log_level_from_env_or(LogLevel::Error);
    });
}
