//! Termination (SIGINT, SIGTERM) and reload (SIGHUP) signals turned into flags.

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
