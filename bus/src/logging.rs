//! Log set-up: `tracing` to stderr, journald-aware.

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
