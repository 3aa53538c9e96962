//! # tactus-plant
//!
//! The plant model of the Tactus simulator ([`plant`]) and the paper's scenarios run
//! in-process ([`scenario`], [`report`]).

pub mod plant;
pub mod process;
pub mod report;
pub mod scenario;
