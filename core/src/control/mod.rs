//! The controller and what it computes with: its settings ([`settings`]), set-points
//! ([`setpoint`]), where the tool may go ([`workspace`]), the per-tick QP and the projection network ([`network`]), contact
//! ([`contact`]), the controller's lifecycle and tick ([`controller`]), the last check on
//! every command ([`guard`]), and the validated robot all of them take ([`robot`]). It
//! uses only the robot layer: no wire messages, no config files.

pub mod contact;
pub mod controller;
pub mod guard;
pub mod network;
pub mod robot;
pub mod setpoint;
pub mod settings;
pub mod workspace;
