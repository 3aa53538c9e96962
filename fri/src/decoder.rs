//! Monitoring messages decoded without allocating: the same message
//! [`decode_monitoring`](crate::decode_monitoring) gives, into buffers made once.
//!
//! prost decodes into a fresh message, which allocates every joint vector (15 allocations
//! a message, counted in tactus-fri's loop). Here one message is kept and decoded into
//! again with prost's own `merge`, which fills an existing vector without allocating while
//! its capacity lasts. What `merge` cannot say is which fields the datagram left out (a
//! kept sub-message stays present), so a scan of the datagram's field keys first
//! (prost's own wire primitives) records which heap-holding sub-messages it carries, and
//! those it does not are parked in spare slots, their buffers kept for the next message.
//! The result equals prost's decode of the same bytes, field for field
//! (`tests/decoder.rs`, over every mix of fields present).
//!
//! Still allocating: IO values (`readIORequest`) and transformation requests, which a
//! robot sends only when its application configures them; and a refusal's reason text.

use crate::messages::*;
use crate::{WireError, LBR_JOINTS};
use prost::encoding::{decode_key, decode_varint, skip_field, DecodeContext, WireType};
use prost::Message;

/// Which fields a datagram carries: top-level, `monitorData`'s and `ipoData`'s tags.
#[derive(Debug, Clone, Copy, Default)]
struct Present {
    top: u32,
    monitor: u32,
    ipo: u32,
}

fn has(bits: u32, tag: u32) -> bool {
    tag < 32 && bits & (1 << tag) != 0
}

/// The tags of the length-delimited fields in `buf`, and of the fields inside
/// `monitorData` (3) and `ipoData` (5).
fn scan(mut buf: &[u8], present: &mut Present) -> Result<(), prost::DecodeError> {
    while !buf.is_empty() {
        let (tag, wire) = decode_key(&mut buf)?;
        if wire == WireType::LengthDelimited {
            let len = decode_varint(&mut buf)? as usize;
            if len > buf.len() {
                // prost's merge names it; the scan only stops.
                return Ok(());
            }
            let (inner, rest) = buf.split_at(len);
            if tag < 32 {
                present.top |= 1 << tag;
            }
            let slot = match tag {
                3 => Some(&mut present.monitor),
                5 => Some(&mut present.ipo),
                _ => None,
            };
            if let Some(slot) = slot {
                let mut inner = inner;
                while !inner.is_empty() {
                    let (t, w) = decode_key(&mut inner)?;
                    if t < 32 {
                        *slot |= 1 << t;
                    }
                    skip_field(w, t, &mut inner, DecodeContext::default())?;
                }
            }
            buf = rest;
        } else {
            skip_field(wire, tag, &mut buf, DecodeContext::default())?;
        }
    }
    Ok(())
}

fn joint_buffer() -> Option<JointValues> {
    // One more than the LBR's: an 8-value vector (refused) grows nothing either.
    Some(JointValues { value: Vec::with_capacity(LBR_JOINTS + 1) })
}

/// Moves a parked buffer back into an empty slot.
fn unpark<T>(slot: &mut Option<T>, spare: &mut Option<T>) {
    if slot.is_none() {
        *slot = spare.take();
    }
}

/// Moves a slot's buffer to its spare unless the datagram carried the field.
fn park<T>(slot: &mut Option<T>, spare: &mut Option<T>, present: bool) {
    if !present {
        if let Some(v) = slot.take() {
            *spare = Some(v);
        }
    }
}

/// Decodes monitoring messages into buffers made once. See the module docs.
#[derive(Debug, Clone)]
pub struct MonitoringDecoder {
    message: FriMonitoringMessage,
    spare_robot: Option<RobotInfo>,
    spare_monitor: Option<MessageMonitorData>,
    spare_ipo: Option<MessageIpoData>,
    /// `monitorData`'s five joint vectors (tags 1–5), then `ipoData`'s.
    spare_joints: [Option<JointValues>; 6],
}

impl Default for MonitoringDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl MonitoringDecoder {
    /// Every buffer, made now. May allocate.
    pub fn new() -> Self {
        MonitoringDecoder {
            message: FriMonitoringMessage {
                header: MessageHeader::default(),
                robot_info: Some(RobotInfo { drive_state: Vec::with_capacity(LBR_JOINTS + 1), ..RobotInfo::default() }),
                monitor_data: Some(MessageMonitorData {
                    measured_joint_position: joint_buffer(),
                    measured_torque: joint_buffer(),
                    commanded_joint_position: joint_buffer(),
                    commanded_torque: joint_buffer(),
                    external_torque: joint_buffer(),
                    read_io_request: Vec::new(),
                    timestamp: None,
                }),
                connection_info: None,
                ipo_data: Some(MessageIpoData { joint_position: joint_buffer(), ..MessageIpoData::default() }),
                requested_transformations: Vec::new(),
                end_of_message_data: None,
            },
            spare_robot: None,
            spare_monitor: None,
            spare_ipo: None,
            spare_joints: Default::default(),
        }
    }

    /// The last message decoded (after an error, partly decoded: do not use it).
    pub fn message(&self) -> &FriMonitoringMessage {
        &self.message
    }

    /// Decodes and checks `bytes` as [`decode_monitoring`](crate::decode_monitoring) does;
    /// allocation-free for a robot's messages once the buffers hold them.
    pub fn decode(&mut self, bytes: &[u8]) -> Result<&FriMonitoringMessage, WireError> {
        crate::check_size(bytes)?;
        let malformed = |e: prost::DecodeError| WireError::Malformed { kind: "monitoring", why: e.to_string() };
        let mut present = Present::default();
        scan(bytes, &mut present).map_err(malformed)?;
        self.prepare();
        self.message.merge(bytes).map_err(malformed)?;
        self.park(&present);
        crate::check_monitoring(&self.message)?;
        Ok(&self.message)
    }

    /// Every buffer back in its slot, emptied; every other field cleared.
    fn prepare(&mut self) {
        let m = &mut self.message;
        m.header = MessageHeader::default();
        m.connection_info = None;
        m.requested_transformations.clear();
        m.end_of_message_data = None;
        unpark(&mut m.robot_info, &mut self.spare_robot);
        if let Some(r) = m.robot_info.as_mut() {
            r.drive_state.clear();
            (r.number_of_joints, r.safety_state, r.operation_mode, r.control_mode) = (None, None, None, None);
        }
        unpark(&mut m.monitor_data, &mut self.spare_monitor);
        if let Some(d) = m.monitor_data.as_mut() {
            let [s0, s1, s2, s3, s4, _] = &mut self.spare_joints;
            for (slot, spare) in [
                (&mut d.measured_joint_position, s0),
                (&mut d.measured_torque, s1),
                (&mut d.commanded_joint_position, s2),
                (&mut d.commanded_torque, s3),
                (&mut d.external_torque, s4),
            ] {
                unpark(slot, spare);
                if let Some(v) = slot.as_mut() {
                    v.value.clear();
                }
            }
            d.read_io_request.clear();
            d.timestamp = None;
        }
        unpark(&mut m.ipo_data, &mut self.spare_ipo);
        if let Some(ipo) = m.ipo_data.as_mut() {
            unpark(&mut ipo.joint_position, &mut self.spare_joints[5]);
            if let Some(v) = ipo.joint_position.as_mut() {
                v.value.clear();
            }
            (ipo.client_command_mode, ipo.overlay_type, ipo.tracking_performance) = (None, None, None);
        }
    }

    /// The buffers of fields the datagram did not carry, parked.
    fn park(&mut self, p: &Present) {
        let m = &mut self.message;
        park(&mut m.robot_info, &mut self.spare_robot, has(p.top, 2));
        if has(p.top, 3) {
            if let Some(d) = m.monitor_data.as_mut() {
                let [s0, s1, s2, s3, s4, _] = &mut self.spare_joints;
                park(&mut d.measured_joint_position, s0, has(p.monitor, 1));
                park(&mut d.measured_torque, s1, has(p.monitor, 2));
                park(&mut d.commanded_joint_position, s2, has(p.monitor, 3));
                park(&mut d.commanded_torque, s3, has(p.monitor, 4));
                park(&mut d.external_torque, s4, has(p.monitor, 5));
            }
        } else {
            park(&mut m.monitor_data, &mut self.spare_monitor, false);
        }
        if has(p.top, 5) {
            if let Some(ipo) = m.ipo_data.as_mut() {
                park(&mut ipo.joint_position, &mut self.spare_joints[5], has(p.ipo, 1));
            }
        } else {
            park(&mut m.ipo_data, &mut self.spare_ipo, false);
        }
    }
}
