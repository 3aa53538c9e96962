//! What a daemon (or a reproduction) says about itself to recorders and views: the config
//! file in force and the robot's URDF. Published as JSON on the description service
//! ([`crate::wire::messages::ServiceNames::description`]) and read back by `tactus-scope`;
//! defined once here for both sides.

use serde::{Deserialize, Serialize};

/// A run's description.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Description {
    /// Wire schema ([`crate::wire::messages::SCHEMA_VERSION`]).
    pub schema: u32,
    /// Instance name (`reproduce:<scenario>` for a reproduction).
    pub instance: String,
    /// Reloads applied when this was published.
    pub config_generation: u64,
    /// The config file's text in force (a scenario file's, for a reproduction).
    pub config: String,
    /// Where the URDF is.
    pub urdf_path: String,
    /// The URDF's text.
    pub urdf: String,
    /// Chain base link.
    pub base_link: String,
    /// TCP link.
    pub tip_link: String,
    /// Joints of the chain.
    pub dof: usize,
    /// Control period, s.
    pub period_s: f64,
}
