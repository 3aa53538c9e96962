//! The key-expression map, in one place (the book's table in docs/src/many-hosts.md is this).
//!
//! | key | what | how |
//! |---|---|---|
//! | `tactus/<host>/bridge` | the bridge: version, encoding, instances served | query |
//! | `tactus/<host>/<instance>/telemetry` | status JSON (`tactus.status.v1`) at `telemetry_hz` | put |
//! | `tactus/<host>/<instance>/trace` | every tick of tactus-rt (`tactus.tick.v1`) | put |
//! | `tactus/<host>/<instance>/orders` | each accepted set-point (`tactus.order.v1`) | put |
//! | `tactus/<host>/<instance>/status` | the status now (`tactus.status.v1`) | query |
//! | `tactus/<host>/<instance>/config` | the config file in force (TOML text) | query |
//! | `tactus/<host>/<instance>/urdf` | the robot's URDF (XML text) | query |
//! | `tactus/<host>/<instance>/request/<peer>` | a set-point (`tactus.request.v1`) → the answer (`tactus.answer.v1`) | query, only with `[remote] command` |
//!
//! `<peer>` is the querier's name, its certificate's common name: the router's access
//! control lets each certificate query only its own request key, so the bridge knows who
//! asks (see `configs/zenoh/router.json5`).

/// Versioned names of the payloads (zenoh encodings `application/json;<schema>`).
pub mod schema {
    /// The status object (`tactus status --json`'s keys).
    pub const STATUS: &str = "tactus.status.v1";
    /// One tick.
    pub const TICK: &str = "tactus.tick.v1";
    /// An accepted order.
    pub const ORDER: &str = "tactus.order.v1";
    /// A remote request.
    pub const REQUEST: &str = "tactus.request.v1";
    /// The bridge's answer to a request.
    pub const ANSWER: &str = "tactus.answer.v1";
    /// The bridge's self-description.
    pub const BRIDGE: &str = "tactus.bridge.v1";
}

/// The keys of one instance on one host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InstanceKeys {
    /// `tactus/<host>/<instance>`.
    pub prefix: String,
    /// Telemetry.
    pub telemetry: String,
    /// Trace.
    pub trace: String,
    /// Orders.
    pub orders: String,
    /// Status query.
    pub status: String,
    /// Config query.
    pub config: String,
    /// URDF query.
    pub urdf: String,
    /// Requests: `.../request/*` (one chunk: the peer).
    pub requests: String,
}

impl InstanceKeys {
    /// The keys of `instance` on `host` (both already validated as key chunks).
    pub fn new(host: &str, instance: &str) -> Self {
        let prefix = format!("tactus/{host}/{instance}");
        let k = |s: &str| format!("{prefix}/{s}");
        InstanceKeys {
            telemetry: k("telemetry"),
            trace: k("trace"),
            orders: k("orders"),
            status: k("status"),
            config: k("config"),
            urdf: k("urdf"),
            requests: k("request/*"),
            prefix,
        }
    }

    /// The peer a request key names (`.../request/<peer>`), when it is this instance's.
    pub fn peer_of<'a>(&self, key: &'a str) -> Option<&'a str> {
        let peer = key.strip_prefix(&self.prefix)?.strip_prefix("/request/")?;
        (!peer.is_empty() && !peer.contains('/')).then_some(peer)
    }
}

/// `tactus/<host>/bridge`.
pub fn bridge_key(host: &str) -> String {
    format!("tactus/{host}/bridge")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peer_is_the_last_chunk_of_this_instances_request_key() {
        let k = InstanceKeys::new("cell1", "lab");
        assert_eq!(k.requests, "tactus/cell1/lab/request/*");
        assert_eq!(k.peer_of("tactus/cell1/lab/request/control-room"), Some("control-room"));
        assert_eq!(k.peer_of("tactus/cell1/lab2/request/control-room"), None);
        assert_eq!(k.peer_of("tactus/cell1/lab/request/"), None);
        assert_eq!(k.peer_of("tactus/cell1/lab/request/a/b"), None);
        assert_eq!(k.peer_of("tactus/cell1/lab/status"), None);
    }
}
