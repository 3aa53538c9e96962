#![recursion_limit = "256"]
//! What a Tactus run looks like from outside: the Foxglove channels of every tick, MCAP
//! recordings of them, reading such files back, and plots drawn from them.
//!
//! The daemon never links this crate: its per-tick records leave `tactus-rt` through a
//! wait-free ring and the trace service, and everything here runs in other processes
//! (`tactus record`, `tactus view`, `tactus plot`, `tactus-sim reproduce --mcap`,
//! `tactus-bridge`).

pub mod channels;
pub mod frames;
pub mod plot;
pub mod read;
pub mod recording;
pub mod status;

pub use channels::{topics, Channels, Description, ScopeError};
pub use recording::Recording;

/// The Foxglove SDK this crate builds on (its `Context` and, with `live`, its server).
pub use foxglove;
