//! The bridge's config file (`configs/bridge.toml`), validated once into typed values:
//! a value out of range is rejected by name, never clamped.

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Why a bridge config was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not TOML of the expected shape (unknown key, wrong type).
    #[error("{path}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// What toml said.
        message: String,
    },
    /// A value out of its range or of the wrong form.
    #[error("{path}: {key} = {value}: {why}")]
    Value {
        /// File.
        path: PathBuf,
        /// `section.key`.
        key: &'static str,
        /// The value as written.
        value: String,
        /// What it must be.
        why: &'static str,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    bridge: RawBridge,
    #[serde(default)]
    remote: RawRemote,
    #[serde(default)]
    ros2: RawRos2,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawBridge {
    host: String,
    instances: Vec<String>,
    telemetry_hz: f64,
    trace: bool,
    recovery_ticks: usize,
    zenoh_config: String,
}

impl Default for RawBridge {
    fn default() -> Self {
        RawBridge {
            host: String::new(),
            instances: Vec::new(),
            telemetry_hz: 50.0,
            trace: true,
            recovery_ticks: 5000,
            zenoh_config: String::new(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawRemote {
    command: Vec<String>,
    requests_per_s: f64,
    burst: u32,
}

impl Default for RawRemote {
    fn default() -> Self {
        RawRemote { command: Vec::new(), requests_per_s: 5.0, burst: 5 }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawRos2 {
    enabled: bool,
    domain_id: u32,
    rate_hz: f64,
}

impl Default for RawRos2 {
    fn default() -> Self {
        RawRos2 { enabled: true, domain_id: 0, rate_hz: 50.0 }
    }
}

/// Who may command over the network, and how often.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteConfig {
    /// Peers that may send set-points: the common names of their TLS certificates, as
    /// the router's access control binds them to request keys (empty: read-only).
    pub command: Vec<String>,
    /// Requests a peer may send per second, on average.
    pub requests_per_s: f64,
    /// Requests a peer may send at once before the rate applies.
    pub burst: u32,
}

/// The ROS 2 topics (rmw_zenoh's conventions).
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Config {
    /// Publish them.
    pub enabled: bool,
    /// `ROS_DOMAIN_ID`, 0..=232.
    pub domain_id: u32,
    /// Rate of `joint_states`, `wrench`, `tcp_pose`, `target`, Hz.
    pub rate_hz: f64,
}

/// A validated bridge config.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeConfig {
    /// This host's name in every key expression (`tactus/<host>/...`).
    pub host: String,
    /// Instances to serve; empty: every local one, found as its daemon starts.
    pub instances: Vec<String>,
    /// Rate of `tactus/<host>/<instance>/telemetry`, Hz (the daemon's own rate is an upper
    /// bound: a sample is never sent twice).
    pub telemetry_hz: f64,
    /// Publish every tick of tactus-rt on `.../trace`.
    pub trace: bool,
    /// Ticks the bridge keeps for a remote subscriber to take back what it missed on the
    /// way (zenoh-ext's advanced publisher's cache; 5000: 5 s at 1 kHz, about 4 MB of JSON: an iiwa 7's tick is about 780 bytes).
    /// A tick missed longer ago than this is reported to the subscriber as missed.
    pub recovery_ticks: usize,
    /// zenoh's own config file (mode, endpoints, TLS), `None`: zenoh's defaults.
    pub zenoh_config: Option<PathBuf>,
    /// Remote commanding.
    pub remote: RemoteConfig,
    /// ROS 2 topics.
    pub ros2: Ros2Config,
}

/// A key-expression chunk of a host name: 1..=64 of `A-Z a-z 0-9 . _ -`.
pub fn valid_host(h: &str) -> bool {
    !h.is_empty() && h.len() <= 64 && h.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
}

/// A peer name as it appears in a request key: 1..=64 of `A-Z a-z 0-9 . _ -`.
pub fn valid_peer(p: &str) -> bool {
    valid_host(p)
}

/// The machine's host name.
pub fn machine_host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname writes at most that much.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if rc != 0 {
        return "localhost".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

impl BridgeConfig {
    /// Reads and validates `path`.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_owned(), source })?;
        Self::parse(&text, path)
    }

    /// Validates `text` (read from `path`, which relative paths are taken against).
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let raw: RawFile =
            toml::from_str(text).map_err(|e| ConfigError::Parse { path: path.to_owned(), message: e.to_string() })?;
        let bad = |key: &'static str, value: String, why: &'static str| ConfigError::Value {
            path: path.to_owned(),
            key,
            value,
            why,
        };
        let host = if raw.bridge.host.is_empty() { machine_host_name() } else { raw.bridge.host.clone() };
        if !valid_host(&host) {
            return Err(bad(
                "bridge.host",
                format!("{host:?}"),
                "1 to 64 characters of A-Z, a-z, 0-9, '.', '_' and '-'",
            ));
        }
        for i in &raw.bridge.instances {
            if tactus_core::wire::messages::ServiceNames::for_instance(i).is_err() {
                return Err(bad(
                    "bridge.instances",
                    format!("{i:?}"),
                    "an instance name is 1 to 40 characters of a-z, A-Z, 0-9, '-' and '_'",
                ));
            }
        }
        let hz = raw.bridge.telemetry_hz;
        if !(hz > 0.0 && hz <= 1000.0) {
            return Err(bad("bridge.telemetry_hz", hz.to_string(), "must be in (0, 1000] Hz"));
        }
        for p in &raw.remote.command {
            if !valid_peer(p) {
                return Err(bad(
                    "remote.command",
                    format!("{p:?}"),
                    "a peer is its certificate's common name: 1 to 64 characters of A-Z, a-z, 0-9, '.', '_' and '-'",
                ));
            }
        }
        let rps = raw.remote.requests_per_s;
        if !(rps > 0.0 && rps <= 1000.0) {
            return Err(bad("remote.requests_per_s", rps.to_string(), "must be in (0, 1000]"));
        }
        if raw.remote.burst == 0 || raw.remote.burst > 1000 {
            return Err(bad("remote.burst", raw.remote.burst.to_string(), "must be 1 to 1000"));
        }
        if raw.ros2.domain_id > 232 {
            return Err(bad("ros2.domain_id", raw.ros2.domain_id.to_string(), "ROS 2 domain ids are 0 to 232"));
        }
        let rhz = raw.ros2.rate_hz;
        if !(rhz > 0.0 && rhz <= 1000.0) {
            return Err(bad("ros2.rate_hz", rhz.to_string(), "must be in (0, 1000] Hz"));
        }
        let kept = raw.bridge.recovery_ticks;
        if !(1..=100_000).contains(&kept) {
            return Err(bad("bridge.recovery_ticks", kept.to_string(), "must be 1 to 100000 ticks"));
        }
        let zenoh_config = (!raw.bridge.zenoh_config.is_empty()).then(|| {
            let p = PathBuf::from(&raw.bridge.zenoh_config);
            if p.is_relative() {
                path.parent().unwrap_or(Path::new(".")).join(p)
            } else {
                p
            }
        });
        Ok(BridgeConfig {
            host,
            instances: raw.bridge.instances,
            telemetry_hz: hz,
            trace: raw.bridge.trace,
            recovery_ticks: kept,
            zenoh_config,
            remote: RemoteConfig { command: raw.remote.command, requests_per_s: rps, burst: raw.remote.burst },
            ros2: Ros2Config { enabled: raw.ros2.enabled, domain_id: raw.ros2.domain_id, rate_hz: rhz },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<BridgeConfig, ConfigError> {
        BridgeConfig::parse(text, Path::new("/etc/tactus/bridge.toml"))
    }

    #[test]
    fn defaults_are_read_only_and_every_instance() {
        let c = parse("[bridge]\nhost = \"cell-1\"\n").expect("valid");
        assert_eq!(c.host, "cell-1");
        assert!(c.instances.is_empty());
        assert!(c.remote.command.is_empty(), "read-only unless peers are listed");
        assert!(c.zenoh_config.is_none());
    }

    #[test]
    fn relative_zenoh_config_is_taken_against_the_file() {
        let c = parse("[bridge]\nhost = \"h\"\nzenoh_config = \"zenoh/bridge.json5\"\n").expect("valid");
        assert_eq!(c.zenoh_config.as_deref(), Some(Path::new("/etc/tactus/zenoh/bridge.json5")));
    }

    #[test]
    fn bad_values_are_named() {
        for (text, key) in [
            ("[bridge]\nhost = \"a/b\"\n", "bridge.host"),
            ("[bridge]\nhost = \"h\"\ntelemetry_hz = 0.0\n", "bridge.telemetry_hz"),
            ("[bridge]\nhost = \"h\"\ntelemetry_hz = nan\n", "bridge.telemetry_hz"),
            ("[bridge]\nhost = \"h\"\ninstances = [\"a b\"]\n", "bridge.instances"),
            ("[bridge]\nhost = \"h\"\nrecovery_ticks = 0\n", "bridge.recovery_ticks"),
            ("[bridge]\nhost = \"h\"\n[remote]\ncommand = [\"x/*\"]\n", "remote.command"),
            ("[bridge]\nhost = \"h\"\n[remote]\nrequests_per_s = -1.0\n", "remote.requests_per_s"),
            ("[bridge]\nhost = \"h\"\n[remote]\nburst = 0\n", "remote.burst"),
            ("[bridge]\nhost = \"h\"\n[ros2]\ndomain_id = 300\n", "ros2.domain_id"),
        ] {
            match parse(text) {
                Err(ConfigError::Value { key: k, .. }) => assert_eq!(k, key, "{text}"),
                other => panic!("{text}: expected a refusal of {key}, got {other:?}"),
            }
        }
    }

    #[test]
    fn unknown_keys_are_refused() {
        let e = parse("[bridge]\nhost = \"h\"\nallow_all = true\n").expect_err("unknown key");
        assert!(e.to_string().contains("allow_all"), "{e}");
    }
}
