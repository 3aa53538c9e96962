//! What `tactus-bridge` says on the network, defined once and without zenoh (so that it
//! is unit-tested without building zenoh twice): the key-expression map ([`keys`]), the
//! payloads' versioned schemas, remote requests ([`remote`]: decoding, the allow-list and
//! a rate per peer), what a recovery query could be sent ([`recovery`]), ROS 2 messages in CDR under rmw_zenoh's conventions ([`ros2`]), and
//! the bridge's config file ([`config`]).

pub mod config;
pub mod keys;
pub mod recovery;
pub mod remote;
pub mod ros2;
