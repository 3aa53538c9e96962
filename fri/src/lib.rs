//! KUKA's Fast Robot Interface (FRI 1.x, as the FRI Client SDK 1.15 speaks it) for Tactus.
//!
//! This crate is the protocol's message layer: the messages ([`messages`]), and their
//! decoding with the checks a datagram from the network needs before anything acts on it
//! (the identifier, exactly [`LBR_JOINTS`] finite values in every joint vector, the SDK's
//! size limit); the client's end of a session ([`client`]: tactusd's joint rates turned
//! into the absolute positions the robot takes, held to the joints' limits, and an answer
//! to every message); and the robot's end ([`robot`]), for a simulator that plays the
//! robot. `tests/sdk.rs` builds KUKA's SDK from its source (vendored under
//! `tests/sdk/`, with its licence) and checks both directions byte for byte against the
//! SDK's own encoder and decoder.
//!
//! The `tactus-fri` process ([`relay`], `src/main.rs`) takes the plant's place on an
//! instance: robot ⇄ UDP ⇄ tactus-fri ⇄ iceoryx2 ⇄ tactusd, configured by `[fri]`
//! ([`config`]), the force from the robot's external torques ([`force`]).

pub mod client;
pub mod config;
pub mod decoder;
pub mod force;
pub mod messages;
pub mod netft;
pub mod relay;
pub mod robot;
pub mod socket;

pub use messages::*;
use prost::Message;

/// Why a datagram was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Longer than the SDK's buffers.
    #[error("a datagram of {0} bytes: FRI messages are at most {MAX_MESSAGE_BYTES}")]
    TooLong(usize),
    /// Not a protobuf message of this type (truncated, garbage, a required field missing).
    #[error("not an FRI {kind} message: {why}")]
    Malformed {
        /// "monitoring" or "command".
        kind: &'static str,
        /// prost's reason.
        why: String,
    },
    /// Another robot type's message, or the other direction's.
    #[error("message identifier {found:#x}, expected {expected:#x}")]
    WrongIdentifier {
        /// As received.
        found: u32,
        /// [`LBR_MONITORING_MESSAGE_ID`] or [`LBR_COMMAND_MESSAGE_ID`].
        expected: u32,
    },
    /// A joint vector without exactly [`LBR_JOINTS`] values.
    #[error("{field} has {count} values: an LBR has {LBR_JOINTS} joints")]
    JointCount {
        /// The field, as the .proto names it.
        field: &'static str,
        /// Values received.
        count: usize,
    },
    /// A NaN or an infinity.
    #[error("{field}[{joint}] is {value}")]
    NotFinite {
        /// The field, as the .proto names it.
        field: &'static str,
        /// Index.
        joint: usize,
        /// The value.
        value: f64,
    },
}

fn check_joints(field: &'static str, v: Option<&JointValues>) -> Result<(), WireError> {
    let Some(v) = v else { return Ok(()) };
    if v.value.len() != LBR_JOINTS {
        return Err(WireError::JointCount { field, count: v.value.len() });
    }
    match v.value.iter().position(|x| !x.is_finite()) {
        Some(joint) => Err(WireError::NotFinite { field, joint, value: v.value[joint] }),
        None => Ok(()),
    }
}

pub(crate) fn check_size(bytes: &[u8]) -> Result<(), WireError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(WireError::TooLong(bytes.len()));
    }
    Ok(())
}

/// A monitoring message (robot → client), checked: its identifier, and every joint vector
/// it carries of exactly 7 finite values.
pub fn decode_monitoring(bytes: &[u8]) -> Result<FriMonitoringMessage, WireError> {
    check_size(bytes)?;
    let m = FriMonitoringMessage::decode(bytes)
        .map_err(|e| WireError::Malformed { kind: "monitoring", why: e.to_string() })?;
    check_monitoring(&m)?;
    Ok(m)
}

/// A decoded monitoring message's identifier and joint vectors checked.
pub(crate) fn check_monitoring(m: &FriMonitoringMessage) -> Result<(), WireError> {
    if m.header.message_identifier != LBR_MONITORING_MESSAGE_ID {
        return Err(WireError::WrongIdentifier {
            found: m.header.message_identifier,
            expected: LBR_MONITORING_MESSAGE_ID,
        });
    }
    if let Some(d) = &m.monitor_data {
        check_joints("monitorData.measuredJointPosition", d.measured_joint_position.as_ref())?;
        check_joints("monitorData.measuredTorque", d.measured_torque.as_ref())?;
        check_joints("monitorData.commandedJointPosition", d.commanded_joint_position.as_ref())?;
        check_joints("monitorData.commandedTorque", d.commanded_torque.as_ref())?;
        check_joints("monitorData.externalTorque", d.external_torque.as_ref())?;
    }
    if let Some(ipo) = &m.ipo_data {
        check_joints("ipoData.jointPosition", ipo.joint_position.as_ref())?;
    }
    Ok(())
}

/// A command message (client → robot), checked as [`decode_monitoring`] checks its kind.
pub fn decode_command(bytes: &[u8]) -> Result<FriCommandMessage, WireError> {
    check_size(bytes)?;
    let m =
        FriCommandMessage::decode(bytes).map_err(|e| WireError::Malformed { kind: "command", why: e.to_string() })?;
    if m.header.message_identifier != LBR_COMMAND_MESSAGE_ID {
        return Err(WireError::WrongIdentifier {
            found: m.header.message_identifier,
            expected: LBR_COMMAND_MESSAGE_ID,
        });
    }
    if let Some(d) = &m.command_data {
        check_joints("commandData.jointPosition", d.joint_position.as_ref())?;
        check_joints("commandData.jointTorque", d.joint_torque.as_ref())?;
        if let Some(w) = &d.cartesian_wrench_feed_forward {
            if w.element.len() != 6 {
                return Err(WireError::JointCount {
                    field: "commandData.cartesianWrenchFeedForward",
                    count: w.element.len(),
                });
            }
        }
    }
    Ok(m)
}

/// A joint vector of the LBR's 7 values.
pub fn joints(values: [f64; LBR_JOINTS]) -> JointValues {
    JointValues { value: values.to_vec() }
}

/// A joint vector's 7 values (None: absent, or not 7 of them).
pub fn joint_array(v: Option<&JointValues>) -> Option<[f64; LBR_JOINTS]> {
    v?.value.as_slice().try_into().ok()
}

/// A command of absolute joint positions and nothing else (the position overlay's answer).
pub fn position_command(position: [f64; LBR_JOINTS]) -> MessageCommandData {
    MessageCommandData {
        joint_position: Some(joints(position)),
        cartesian_wrench_feed_forward: None,
        joint_torque: None,
        commanded_transformations: vec![],
        write_io_request: vec![],
    }
}

/// The answer the SDK's client sends to `monitoring` (`ClientApplication::step`): the
/// command identifier, this client's answer counter `sequence`, the robot's counter
/// reflected, and `command` (None: a header only, as in the monitoring states).
pub fn answer(monitoring: &MessageHeader, sequence: u32, command: Option<MessageCommandData>) -> FriCommandMessage {
    FriCommandMessage { header: answer_header(monitoring, sequence), command_data: command, end_of_message_data: None }
}

/// An answer's header: the command identifier, the client's counter `sequence`, the
/// robot's counter reflected.
pub fn answer_header(monitoring: &MessageHeader, sequence: u32) -> MessageHeader {
    MessageHeader {
        message_identifier: LBR_COMMAND_MESSAGE_ID,
        sequence_counter: sequence,
        reflected_sequence_counter: monitoring.sequence_counter,
    }
}
