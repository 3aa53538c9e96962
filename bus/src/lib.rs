//! # tactus-bus
//!
//! Everything Tactus asks of the operating system and of iceoryx2, kept out of the pure
//! `tactus-core`: the services of an instance opened identically by every process
//! ([`services`]), the monotonic clock and the bounded waits ([`clock`]), termination and
//! reload signals ([`signals`]) and log set-up ([`logging`]). One error enum per kind of
//! operation ([`NodeError`], [`ServiceError`], [`BoardError`]), as iceoryx2 does.

pub mod clock;
pub mod logging;
pub mod services;
pub mod signals;

pub use clock::{monotonic_ns, sleep_until_ns, wait_until, Wake};
pub use logging::init_logging;
pub use services::*;
pub use signals::{
    install_reload_handler, install_termination_handlers, take_reload_request, termination_requested,
    termination_signal,
};
