//! # tactus-bus
//!
//! Everything Tactus asks of the operating system and of iceoryx2, kept out of the pure
//! `tactus-core`: the services of an instance opened identically by every process
//! ([`services`]), the monotonic clock and the bounded waits ([`clock`]), termination and
//! reload signals ([`signals`]), log set-up ([`logging`]) and what a real-time thread asks of
//! the kernel ([`realtime`]: CPUs, SCHED_FIFO, PM-QoS, a probe of the host's lateness), and
//! the control socket that serves a configured group of operators who are not root
//! ([`access`]). One error enum per kind of
//! operation ([`NodeError`], [`ServiceError`], [`BoardError`]), as iceoryx2 does.

pub mod access;
pub mod clock;
pub mod link;
pub mod logging;
pub mod outward;
pub mod plant_end;
pub mod realtime;
pub mod services;
pub mod signals;

pub use clock::{monotonic_ns, sleep_until_ns, spin_until, wait_until, Wake};
pub use logging::{init_cli_logging, init_logging};
pub use plant_end::PlantEnd;
pub use services::*;
pub use signals::{
    install_reload_handler, install_termination_handlers, take_reload_request, termination_requested,
    termination_signal,
};
