//! Remote requests: who may ask (the allow-list), how often (a token bucket per peer),
//! and what a request's JSON (`tactus.request.v1`) says. The daemon validates the
//! set-point exactly as it validates a local one: the bridge only decodes the JSON into
//! the same wire request the CLI sends.
//!
//! ```json
//! {"kind": "move", "setpoint": {"path": {"kind": "hold", "point": [0.56, -0.068, 0.0458]},
//!                               "force": {"kind": "constant", "newtons": 5.0},
//!                               "normal": [0, 0, 1], "surface_margin": 0.01}}
//! {"kind": "force", "force": {"kind": "ramp", "from": 0.0, "to": 8.0, "duration": 2.0}}
//! {"kind": "hold"}   {"kind": "stop"}   {"kind": "tare"}
//! ```
//!
//! The set-point is the scenario files' form ([`Setpoint`]'s fields); unknown fields are
//! refused by name.

use crate::config::RemoteConfig;
use serde::Deserialize;
use std::collections::HashMap;
use std::time::Instant;
use tactus_core::control::setpoint::{ForceProfile, Setpoint};
use tactus_core::wire::messages::RequestKind;

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum RawRequest {
    Move { setpoint: Setpoint },
    Force { force: ForceProfile },
    Hold {},
    Stop {},
    Tare {},
}

/// A decoded remote request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RemoteRequest {
    /// What it asks.
    pub kind: RequestKind,
    /// Its set-point (`Move`: path and force; `Force`: the force only).
    pub setpoint: Option<Setpoint>,
}

/// Decodes a request payload; the error names what is wrong.
pub fn decode(payload: &[u8]) -> Result<RemoteRequest, String> {
    let raw: RawRequest = serde_json::from_slice(payload).map_err(|e| {
        format!("not a {} request: {e} (kinds: move, force, hold, stop, tare)", crate::keys::schema::REQUEST)
    })?;
    Ok(match raw {
        RawRequest::Move { setpoint } => RemoteRequest { kind: RequestKind::Move, setpoint: Some(setpoint) },
        RawRequest::Force { force } => {
            RemoteRequest { kind: RequestKind::Force, setpoint: Some(Setpoint::force_change(force)) }
        }
        RawRequest::Hold {} => RemoteRequest { kind: RequestKind::Hold, setpoint: None },
        RawRequest::Stop {} => RemoteRequest { kind: RequestKind::Stop, setpoint: None },
        RawRequest::Tare {} => RemoteRequest { kind: RequestKind::Tare, setpoint: None },
    })
}

/// Why the bridge refused a request before the daemon saw it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// The bridge serves read-only.
    #[error("this bridge is read-only: no peer may command (its config's [remote] command is empty)")]
    ReadOnly,
    /// The peer is not on the allow-list.
    #[error("peer `{peer}` may not command: it is not in the bridge's [remote] command list")]
    NotAllowed {
        /// Peer.
        peer: String,
    },
    /// The peer asked faster than its rate.
    #[error("peer `{peer}` sent more than {burst} requests at once or more than {rate} per second: refused, try again later")]
    RateLimited {
        /// Peer.
        peer: String,
        /// Requests per second.
        rate: f64,
        /// Burst.
        burst: u32,
    },
}

/// The allow-list and a token bucket per allowed peer.
#[derive(Debug)]
pub struct Gate {
    config: RemoteConfig,
    buckets: HashMap<String, (f64, Instant)>,
}

impl Gate {
    /// A gate for `config`.
    pub fn new(config: RemoteConfig) -> Self {
        Gate { config, buckets: HashMap::new() }
    }

    /// True when some peer may command.
    pub fn commands(&self) -> bool {
        !self.config.command.is_empty()
    }

    /// Lets `peer`'s request through at `now`, or says why not. A refused request does
    /// not use up a token; a request the daemon then rejects does.
    pub fn admit(&mut self, peer: &str, now: Instant) -> Result<(), Refusal> {
        if self.config.command.is_empty() {
            return Err(Refusal::ReadOnly);
        }
        if !self.config.command.iter().any(|p| p == peer) {
            return Err(Refusal::NotAllowed { peer: peer.to_owned() });
        }
        let (rate, burst) = (self.config.requests_per_s, self.config.burst);
        let bucket = self.buckets.entry(peer.to_owned()).or_insert((f64::from(burst), now));
        bucket.0 = (bucket.0 + now.saturating_duration_since(bucket.1).as_secs_f64() * rate).min(f64::from(burst));
        bucket.1 = now;
        if bucket.0 < 1.0 {
            return Err(Refusal::RateLimited { peer: peer.to_owned(), rate, burst });
        }
        bucket.0 -= 1.0;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn gate(peers: &[&str]) -> Gate {
        Gate::new(RemoteConfig {
            command: peers.iter().map(|s| s.to_string()).collect(),
            requests_per_s: 2.0,
            burst: 3,
        })
    }

    #[test]
    fn read_only_and_unlisted_peers_are_refused_with_the_reason() {
        let now = Instant::now();
        assert_eq!(gate(&[]).admit("control-room", now), Err(Refusal::ReadOnly));
        let mut g = gate(&["control-room"]);
        assert_eq!(g.admit("visitor", now), Err(Refusal::NotAllowed { peer: "visitor".into() }));
        assert_eq!(g.admit("control-room", now), Ok(()));
    }

    #[test]
    fn a_peer_gets_its_burst_then_its_rate() {
        let t0 = Instant::now();
        let mut g = gate(&["a", "b"]);
        for _ in 0..3 {
            assert_eq!(g.admit("a", t0), Ok(()));
        }
        assert!(matches!(g.admit("a", t0), Err(Refusal::RateLimited { .. })));
        assert_eq!(g.admit("b", t0), Ok(()), "buckets are per peer");
        assert!(matches!(g.admit("a", t0 + Duration::from_millis(400)), Err(Refusal::RateLimited { .. })));
        assert_eq!(g.admit("a", t0 + Duration::from_millis(600)), Ok(()), "2/s refills one token in 0.5 s");
    }

    #[test]
    fn requests_decode_into_the_wire_kinds() {
        let m = decode(
            br#"{"kind":"move","setpoint":{"path":{"kind":"hold","point":[0.5,0.0,0.1]},
                 "force":{"kind":"constant","newtons":5.0},"normal":[0,0,1],"surface_margin":0.01}}"#,
        )
        .expect("move");
        assert_eq!(m.kind, RequestKind::Move);
        let sp = m.setpoint.expect("set-point");
        assert_eq!(sp.surface_margin, Some(0.01));
        assert_eq!(sp.force.peak(), 5.0);
        let f = decode(br#"{"kind":"force","force":{"kind":"ramp","from":0,"to":8,"duration":2}}"#).expect("force");
        assert_eq!(f.kind, RequestKind::Force);
        assert_eq!(f.setpoint.map(|s| s.force.peak()), Some(8.0));
        assert_eq!(decode(br#"{"kind":"stop"}"#).map(|r| r.kind), Ok(RequestKind::Stop));
    }

    #[test]
    fn bad_requests_are_named() {
        for (payload, what) in [
            (&br#"{"kind":"jump"}"#[..], "jump"),
            (br#"{"kind":"stop","now":true}"#, "now"),
            (br#"{"kind":"force"}"#, "force"),
            (br#"not json"#, "expected"),
        ] {
            let e = decode(payload).expect_err("refused");
            assert!(e.contains(what), "{e}");
        }
    }
}
