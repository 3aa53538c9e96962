//! What goes between the processes: the `#[repr(C)]` messages and the service names
//! ([`messages`]), and the JSON description of a run ([`description`]). Uses the robot and
//! control layers (their statuses and set-points travel on it).

pub mod description;
pub mod messages;
