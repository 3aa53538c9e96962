//! ROS 2 where it is cheap: a few standard messages in CDR under rmw_zenoh's
//! conventions (ROS 2 Jazzy's `rmw_zenoh_cpp`, its design document): data on
//! `<domain>/<topic>/<dds type>/<type hash>`, a 33-byte attachment (sequence number,
//! source timestamp, source gid) on every sample, and liveliness tokens under `@ros2_lv`
//! so that `ros2 topic list` finds the publishers. The type hashes are ROS 2's RIHS01 of
//! the Jazzy definitions (the test computes them again with `rosbags`).

/// A ROS 2 message type this bridge publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RosType {
    /// `pkg/msg/Name`.
    pub name: &'static str,
    /// DDS name (`pkg::msg::dds_::Name_`).
    pub dds: &'static str,
    /// RIHS01 hash of the Jazzy definition.
    pub hash: &'static str,
}

/// `sensor_msgs/msg/JointState`.
pub const JOINT_STATE: RosType = RosType {
    name: "sensor_msgs/msg/JointState",
    dds: "sensor_msgs::msg::dds_::JointState_",
    hash: "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
};
/// `geometry_msgs/msg/WrenchStamped`.
pub const WRENCH_STAMPED: RosType = RosType {
    name: "geometry_msgs/msg/WrenchStamped",
    dds: "geometry_msgs::msg::dds_::WrenchStamped_",
    hash: "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
};
/// `geometry_msgs/msg/PoseStamped`.
pub const POSE_STAMPED: RosType = RosType {
    name: "geometry_msgs/msg/PoseStamped",
    dds: "geometry_msgs::msg::dds_::PoseStamped_",
    hash: "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
};
/// `geometry_msgs/msg/PointStamped` (the target: the trace carries its position only).
pub const POINT_STAMPED: RosType = RosType {
    name: "geometry_msgs/msg/PointStamped",
    dds: "geometry_msgs::msg::dds_::PointStamped_",
    hash: "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
};

/// rmw_zenoh's default QoS (reliable, volatile, keep last 10) in its token encoding.
pub const DEFAULT_QOS: &str = "::,10:,:,:,,";

/// A ROS name token from a Tactus name: `-` and `.` become `_`, and a token never starts
/// with a digit.
pub fn ros_token(s: &str) -> String {
    let mut t: String = s.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
    if t.starts_with(|c: char| c.is_ascii_digit()) {
        t.insert(0, '_');
    }
    t
}

/// The topic `/tactus/<host>/<instance>/<leaf>` (tokens made ROS-safe).
pub fn topic(host: &str, instance: &str, leaf: &str) -> String {
    format!("/tactus/{}/{}/{leaf}", ros_token(host), ros_token(instance))
}

/// The data key of `topic` (`/a/b`) of type `ty` in `domain`.
pub fn data_key(domain: u32, topic: &str, ty: &RosType) -> String {
    format!("{domain}/{}/{}/{}", topic.trim_start_matches('/'), ty.dds, ty.hash)
}

/// rmw_zenoh's name mangling in liveliness tokens: `/` → `%`.
fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// The liveliness token of a node `name` in namespace `/`.
pub fn node_token(domain: u32, zid: &str, node_id: u32, name: &str) -> String {
    format!("@ros2_lv/{domain}/{zid}/{node_id}/{node_id}/NN/%/%/{name}")
}

/// The liveliness token of a publisher of `topic` on node `name`.
pub fn publisher_token(
    domain: u32,
    zid: &str,
    node_id: u32,
    entity_id: u32,
    name: &str,
    topic: &str,
    ty: &RosType,
) -> String {
    format!(
        "@ros2_lv/{domain}/{zid}/{node_id}/{entity_id}/MP/%/%/{name}/{}/{}/{}/{DEFAULT_QOS}",
        mangle(topic),
        ty.dds,
        ty.hash
    )
}

/// The attachment rmw_zenoh puts on a sample: sequence number, source timestamp (ns),
/// and the 16-byte source gid, in zenoh's serialisation (little-endian integers, the gid
/// as a length-prefixed sequence).
pub fn attachment(sequence: u64, unix_ns: u64, gid: &[u8; 16]) -> Vec<u8> {
    let mut a = Vec::with_capacity(33);
    a.extend_from_slice(&sequence.to_le_bytes());
    a.extend_from_slice(&unix_ns.to_le_bytes());
    a.push(16);
    a.extend_from_slice(gid);
    a
}

/// A little-endian CDR (XCDR1, `CDR_LE`) writer: alignment counted from after the
/// 4-byte encapsulation header, as ROS 2 does.
#[derive(Debug)]
pub struct Cdr {
    buf: Vec<u8>,
}

impl Default for Cdr {
    fn default() -> Self {
        Self::new()
    }
}

impl Cdr {
    /// A message with its encapsulation header (`CDR_LE`, options 0).
    pub fn new() -> Self {
        Cdr { buf: vec![0x00, 0x01, 0x00, 0x00] }
    }

    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }

    /// `int32`.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `uint32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `float64`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `string`: length with the terminating NUL, bytes, NUL.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// `string[]`.
    pub fn strings(&mut self, v: &[String]) -> &mut Self {
        self.u32(v.len() as u32);
        for s in v {
            self.string(s);
        }
        self
    }

    /// `float64[]`.
    pub fn f64s(&mut self, v: &[f64]) -> &mut Self {
        self.u32(v.len() as u32);
        for &x in v {
            self.f64(x);
        }
        self
    }

    /// `std_msgs/Header`: `builtin_interfaces/Time` stamp and frame id.
    pub fn header(&mut self, unix_ns: u64, frame_id: &str) -> &mut Self {
        self.i32((unix_ns / 1_000_000_000) as i32).u32((unix_ns % 1_000_000_000) as u32).string(frame_id)
    }

    /// Three `float64` (Vector3, Point).
    pub fn xyz(&mut self, v: [f64; 3]) -> &mut Self {
        self.f64(v[0]).f64(v[1]).f64(v[2])
    }

    /// The bytes.
    pub fn finish(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.buf)
    }
}

/// `sensor_msgs/JointState` (no effort: the plant reports none).
pub fn joint_state(unix_ns: u64, frame: &str, names: &[String], q: &[f64], qdot: &[f64]) -> Vec<u8> {
    Cdr::new().header(unix_ns, frame).strings(names).f64s(q).f64s(qdot).f64s(&[]).finish()
}

/// `geometry_msgs/WrenchStamped`.
pub fn wrench_stamped(unix_ns: u64, frame: &str, wrench: &[f64; 6]) -> Vec<u8> {
    Cdr::new()
        .header(unix_ns, frame)
        .xyz([wrench[0], wrench[1], wrench[2]])
        .xyz([wrench[3], wrench[4], wrench[5]])
        .finish()
}

/// `geometry_msgs/PoseStamped`; `quat` is x, y, z, w.
pub fn pose_stamped(unix_ns: u64, frame: &str, position: [f64; 3], quat: [f64; 4]) -> Vec<u8> {
    Cdr::new().header(unix_ns, frame).xyz(position).f64(quat[0]).f64(quat[1]).f64(quat[2]).f64(quat[3]).finish()
}

/// `geometry_msgs/PointStamped`.
pub fn point_stamped(unix_ns: u64, frame: &str, point: [f64; 3]) -> Vec<u8> {
    Cdr::new().header(unix_ns, frame).xyz(point).finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02x}")).collect()
    }

    /// The bytes `rosbags` 0.11.9 (an independent CDR implementation with the Jazzy
    /// definitions) writes for this JointState: stamp 1 s 2 ns, frame "base", names
    /// "a", "bc", positions 1 and 2, no velocities, no efforts.
    #[test]
    fn joint_state_matches_an_independent_encoder_byte_for_byte() {
        let names = ["a".to_string(), "bc".to_string()];
        let ours =
            Cdr::new().header(1_000_000_002, "base").strings(&names).f64s(&[1.0, 2.0]).f64s(&[]).f64s(&[]).finish();
        assert_eq!(
            hex(&ours),
            "00010000010000000200000005000000626173650000000002000000020000006100000003000000626300000200000000000000000000000000f03f00000000000000400000000000000000"
        );
    }

    #[test]
    fn names_keys_and_tokens_follow_rmw_zenoh() {
        assert_eq!(topic("cell-1", "lab", "joint_states"), "/tactus/cell_1/lab/joint_states");
        assert_eq!(ros_token("7dof"), "_7dof");
        assert_eq!(
            data_key(0, "/tactus/c/lab/wrench", &WRENCH_STAMPED),
            format!("0/tactus/c/lab/wrench/geometry_msgs::msg::dds_::WrenchStamped_/{}", WRENCH_STAMPED.hash)
        );
        let t = publisher_token(3, "abc", 1, 2, "tactus_bridge", "/tactus/c/lab/wrench", &WRENCH_STAMPED);
        assert!(t.starts_with("@ros2_lv/3/abc/1/2/MP/%/%/tactus_bridge/%tactus%c%lab%wrench/geometry_msgs"), "{t}");
        assert_eq!(attachment(7, 9, &[1; 16]).len(), 33);
    }
}
