//! The FRI 1.x messages (`FRIMessages.proto`), as KUKA's FRI Client SDK 1.15 defines them
//! in its nanopb field tables (`src/protobuf_gen/FRIMessages.pb.c`): proto2, no package,
//! one message per UDP datagram. Declared with prost's derive in tag order, which is the
//! order nanopb writes them in.
//!
//! Two encodings the SDK fixes and a generic protobuf writer would not: every joint vector
//! (`JointValues.value`) and `RobotInfo.driveState` are nanopb *callback* fields the SDK
//! writes unpacked (a tag and a value per element, always 7); the static arrays
//! (`CartesianVector.element`, `Transformation.matrix`) nanopb writes packed.
//! `tests/sdk.rs` compares every message both ways with the SDK's own code.

/// `header.messageIdentifier` of an LBR monitoring message (robot → client),
/// `LBRMONITORMESSAGEID` in the SDK's `friLBRState.h`.
pub const LBR_MONITORING_MESSAGE_ID: u32 = 0x245142;
/// `header.messageIdentifier` of an LBR command message (client → robot),
/// `LBRCOMMANDMESSAGEID` in `friLBRCommand.h`.
pub const LBR_COMMAND_MESSAGE_ID: u32 = 0x34001;
/// Joints of an LBR (`LBRState::NUMBER_OF_JOINTS`): every joint vector has exactly this
/// many values. The SDK's decoder writes successive values into a 7-slot buffer whose
/// index wraps and persists across messages, so 6 or 8 would shift every later value.
pub const LBR_JOINTS: usize = 7;
/// The SDK's receive and send buffers, bytes (`FRI_MONITOR_MSG_MAX_SIZE`,
/// `FRI_COMMAND_MSG_MAX_SIZE`).
pub const MAX_MESSAGE_BYTES: usize = 1500;

/// `FRISessionState` (`friClientIf.h`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::prost::Enumeration)]
#[repr(i32)]
pub enum SessionState {
    /// No session.
    Idle = 0,
    /// Monitoring; the connection quality is not yet good enough to command.
    MonitoringWait = 1,
    /// Monitoring, ready to command.
    MonitoringReady = 2,
    /// The overlay is starting: the client mirrors the robot's interpolator (`ipoData`).
    CommandingWait = 3,
    /// The client commands the robot.
    CommandingActive = 4,
}

/// `FRIConnectionQuality`, graded by the robot from the answers' timeliness.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::prost::Enumeration)]
#[repr(i32)]
pub enum ConnectionQuality {
    /// Below GOOD the robot aborts an overlay.
    Poor = 0,
    /// See [`ConnectionQuality::Poor`].
    Fair = 1,
    /// Good enough to command.
    Good = 2,
    /// Every answer in time.
    Excellent = 3,
}

/// `SafetyState`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::prost::Enumeration)]
#[repr(i32)]
pub enum SafetyState {
    /// No stop.
    NormalOperation = 0,
    /// STOP 0 / STOP 1.
    SafetyStopLevel0 = 1,
    /// STOP 1 on path.
    SafetyStopLevel1 = 2,
    /// STOP 2.
    SafetyStopLevel2 = 3,
}

/// `OperationMode`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::prost::Enumeration)]
#[repr(i32)]
pub enum OperationMode {
    /// T1: reduced speed.
    TestMode1 = 0,
    /// T2.
    TestMode2 = 1,
    /// AUT.
    AutomaticMode = 2,
}

/// `DriveState`, one per joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::prost::Enumeration)]
#[repr(i32)]
pub enum DriveState {
    /// Off.
    Off = 0,
    /// Between off and active.
    Transitioning = 1,
    /// Active.
    Active = 2,
}

/// `ControlMode`: the robot's own controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::prost::Enumeration)]
#[repr(i32)]
pub enum ControlMode {
    /// Position control.
    PositionControlmode = 0,
    /// Cartesian impedance.
    CartesianImpedanceControlmode = 1,
    /// Joint impedance (FRI's `JOINT_IMPEDANCE`: stiffness and damping per joint).
    JointImpedanceControlmode = 2,
    /// Drives unused.
    NoControlmode = 3,
}

/// `ClientCommandMode`: what the overlay expects from the client.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::prost::Enumeration)]
#[repr(i32)]
pub enum ClientCommandMode {
    /// Nothing.
    NoCommandMode = 0,
    /// Joint positions.
    Position = 1,
    /// A Cartesian wrench (with joint positions).
    Wrench = 2,
    /// Joint torques (with joint positions).
    Torque = 3,
}

/// `OverlayType`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::prost::Enumeration)]
#[repr(i32)]
pub enum OverlayType {
    /// No overlay.
    NoOverlay = 0,
    /// A joint overlay.
    Joint = 1,
    /// A Cartesian overlay.
    Cartesian = 2,
}

/// `FriIOType`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::prost::Enumeration)]
#[repr(i32)]
pub enum FriIoType {
    /// Boolean.
    Boolean = 0,
    /// Digital (an integer).
    Digital = 1,
    /// Analog (a double).
    Analog = 2,
}

/// `FriIODirection`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, ::prost::Enumeration)]
#[repr(i32)]
pub enum FriIoDirection {
    /// Input.
    Input = 0,
    /// Output.
    Output = 1,
}

/// `JointValues`: one value per joint (rad or N·m), unpacked, always [`LBR_JOINTS`].
#[derive(Clone, PartialEq, ::prost::Message)]
pub struct JointValues {
    /// The values.
    #[prost(double, repeated, packed = "false", tag = "1")]
    pub value: Vec<f64>,
}

/// `TimeStamp`: Unix time on the controller's clock.
#[derive(Clone, Copy, PartialEq, ::prost::Message)]
pub struct TimeStamp {
    /// Seconds.
    #[prost(uint32, required, tag = "1")]
    pub sec: u32,
    /// Nanoseconds past the second.
    #[prost(uint32, required, tag = "2")]
    pub nanosec: u32,
}

/// `CartesianVector`: at most 6 values, packed (a nanopb static array).
#[derive(Clone, PartialEq, ::prost::Message)]
pub struct CartesianVector {
    /// Fx Fy Fz (N), τA τB τC (N·m).
    #[prost(double, repeated, tag = "1")]
    pub element: Vec<f64>,
}

/// `Checksum` (never set by the 1.x SDK).
#[derive(Clone, Copy, PartialEq, ::prost::Message)]
pub struct Checksum {
    /// CRC-32.
    #[prost(int32, optional, tag = "1")]
    pub crc32: Option<i32>,
}

/// `Transformation`: a named 3×4 row-major [R|t].
#[derive(Clone, PartialEq, ::prost::Message)]
pub struct Transformation {
    /// At most 64 bytes.
    #[prost(string, required, tag = "1")]
    pub name: String,
    /// 12 values, packed.
    #[prost(double, repeated, tag = "2")]
    pub matrix: Vec<f64>,
    /// When.
    #[prost(message, optional, tag = "3")]
    pub timestamp: Option<TimeStamp>,
}

/// `FriIOValue`.
#[derive(Clone, PartialEq, ::prost::Message)]
pub struct FriIoValue {
    /// "Group.IO", at most 64 bytes.
    #[prost(string, required, tag = "1")]
    pub name: String,
    /// Type.
    #[prost(enumeration = "FriIoType", required, tag = "2")]
    pub r#type: i32,
    /// Direction.
    #[prost(enumeration = "FriIoDirection", required, tag = "3")]
    pub direction: i32,
    /// A boolean's or digital value.
    #[prost(uint64, optional, tag = "4")]
    pub digital_value: Option<u64>,
    /// An analog value.
    #[prost(double, optional, tag = "5")]
    pub analog_value: Option<f64>,
}

/// `MessageHeader`.
#[derive(Clone, Copy, PartialEq, ::prost::Message)]
pub struct MessageHeader {
    /// [`LBR_MONITORING_MESSAGE_ID`] or [`LBR_COMMAND_MESSAGE_ID`].
    #[prost(uint32, required, tag = "1")]
    pub message_identifier: u32,
    /// The sender's message counter.
    #[prost(uint32, required, tag = "2")]
    pub sequence_counter: u32,
    /// The counter of the last message received from the other side.
    #[prost(uint32, required, tag = "3")]
    pub reflected_sequence_counter: u32,
}

/// `ConnectionInfo`.
#[derive(Clone, Copy, PartialEq, ::prost::Message)]
pub struct ConnectionInfo {
    /// The session's state.
    #[prost(enumeration = "SessionState", required, tag = "1")]
    pub session_state: i32,
    /// The robot's grade of the answers' timeliness.
    #[prost(enumeration = "ConnectionQuality", required, tag = "2")]
    pub quality: i32,
    /// Period of the robot's messages, ms.
    #[prost(uint32, optional, tag = "3")]
    pub send_period: Option<u32>,
    /// The client answers every this-many-th message (absent or 0: every one).
    #[prost(uint32, optional, tag = "4")]
    pub receive_multiplier: Option<u32>,
}

/// `RobotInfo`.
#[derive(Clone, PartialEq, ::prost::Message)]
pub struct RobotInfo {
    /// 7 for an LBR.
    #[prost(int32, optional, tag = "1")]
    pub number_of_joints: Option<i32>,
    /// Safety.
    #[prost(enumeration = "SafetyState", optional, tag = "2")]
    pub safety_state: Option<i32>,
    /// One per joint, unpacked (a nanopb callback field).
    #[prost(enumeration = "DriveState", repeated, packed = "false", tag = "5")]
    pub drive_state: Vec<i32>,
    /// T1, T2, AUT.
    #[prost(enumeration = "OperationMode", optional, tag = "6")]
    pub operation_mode: Option<i32>,
    /// The robot's controller.
    #[prost(enumeration = "ControlMode", optional, tag = "7")]
    pub control_mode: Option<i32>,
}

/// `MessageMonitorData`: the robot's measurements.
#[derive(Clone, PartialEq, ::prost::Message)]
pub struct MessageMonitorData {
    /// Measured joint angles, rad.
    #[prost(message, optional, tag = "1")]
    pub measured_joint_position: Option<JointValues>,
    /// Measured joint torques, N·m.
    #[prost(message, optional, tag = "2")]
    pub measured_torque: Option<JointValues>,
    /// The last commanded joint positions, rad (1.x only).
    #[prost(message, optional, tag = "3")]
    pub commanded_joint_position: Option<JointValues>,
    /// The last commanded joint torques, N·m.
    #[prost(message, optional, tag = "4")]
    pub commanded_torque: Option<JointValues>,
    /// Measured torque minus the torque the robot's model causes, N·m.
    #[prost(message, optional, tag = "5")]
    pub external_torque: Option<JointValues>,
    /// IO values (at most 10).
    #[prost(message, repeated, tag = "8")]
    pub read_io_request: Vec<FriIoValue>,
    /// Time of the state.
    #[prost(message, optional, tag = "15")]
    pub timestamp: Option<TimeStamp>,
}

/// `MessageIpoData`: the robot's own interpolator, while an overlay runs.
#[derive(Clone, PartialEq, ::prost::Message)]
pub struct MessageIpoData {
    /// The interpolator's joint positions, rad.
    #[prost(message, optional, tag = "1")]
    pub joint_position: Option<JointValues>,
    /// What the overlay expects from the client.
    #[prost(enumeration = "ClientCommandMode", optional, tag = "10")]
    pub client_command_mode: Option<i32>,
    /// Joint or Cartesian.
    #[prost(enumeration = "OverlayType", optional, tag = "11")]
    pub overlay_type: Option<i32>,
    /// 0..1: how well the robot follows the client.
    #[prost(double, optional, tag = "12")]
    pub tracking_performance: Option<f64>,
}

/// `MessageCommandData`: what the client commands.
#[derive(Clone, PartialEq, ::prost::Message)]
pub struct MessageCommandData {
    /// Absolute joint positions, rad.
    #[prost(message, optional, tag = "1")]
    pub joint_position: Option<JointValues>,
    /// [Fx, Fy, Fz, τA, τB, τC], N and N·m.
    #[prost(message, optional, tag = "2")]
    pub cartesian_wrench_feed_forward: Option<CartesianVector>,
    /// Joint torques added by the client, N·m.
    #[prost(message, optional, tag = "3")]
    pub joint_torque: Option<JointValues>,
    /// Frames the robot asked for (at most 5).
    #[prost(message, repeated, tag = "4")]
    pub commanded_transformations: Vec<Transformation>,
    /// Outputs to set (at most 10).
    #[prost(message, repeated, tag = "5")]
    pub write_io_request: Vec<FriIoValue>,
}

/// `MessageEndOf` (never set by the 1.x SDK).
#[derive(Clone, Copy, PartialEq, ::prost::Message)]
pub struct MessageEndOf {
    /// Length.
    #[prost(int32, optional, tag = "1")]
    pub message_length: Option<i32>,
    /// Checksum.
    #[prost(message, optional, tag = "2")]
    pub message_checksum: Option<Checksum>,
}

/// `FRIMonitoringMessage`: robot → client, every `sendPeriod` ms.
#[derive(Clone, PartialEq, ::prost::Message)]
pub struct FriMonitoringMessage {
    /// Header.
    #[prost(message, required, tag = "1")]
    pub header: MessageHeader,
    /// The robot.
    #[prost(message, optional, tag = "2")]
    pub robot_info: Option<RobotInfo>,
    /// Its measurements.
    #[prost(message, optional, tag = "3")]
    pub monitor_data: Option<MessageMonitorData>,
    /// The session.
    #[prost(message, optional, tag = "4")]
    pub connection_info: Option<ConnectionInfo>,
    /// The interpolator.
    #[prost(message, optional, tag = "5")]
    pub ipo_data: Option<MessageIpoData>,
    /// Frames the robot asks a transformation client for (at most 5).
    #[prost(message, repeated, tag = "6")]
    pub requested_transformations: Vec<Transformation>,
    /// Never set by the 1.x SDK.
    #[prost(message, optional, tag = "15")]
    pub end_of_message_data: Option<MessageEndOf>,
}

/// `FRICommandMessage`: client → robot, one answer per monitoring message.
#[derive(Clone, PartialEq, ::prost::Message)]
pub struct FriCommandMessage {
    /// Header.
    #[prost(message, required, tag = "1")]
    pub header: MessageHeader,
    /// The command.
    #[prost(message, optional, tag = "2")]
    pub command_data: Option<MessageCommandData>,
    /// Never set by the 1.x SDK.
    #[prost(message, optional, tag = "15")]
    pub end_of_message_data: Option<MessageEndOf>,
}
