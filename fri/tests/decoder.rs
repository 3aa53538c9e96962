//! The allocation-free decoder ([`tactus_fri::decoder`]) against prost's own decode: the
//! same message from the same bytes, whatever fields each datagram carries and whatever
//! the one before it carried; and no allocation once its buffers hold a robot's messages.

use prost::Message;
use tactus_core::alloc_counter::{count_allocations, CountingAllocator};
use tactus_fri::decoder::MonitoringDecoder;
use tactus_fri::*;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn sevens(base: f64) -> JointValues {
    joints(std::array::from_fn(|j| base + j as f64 * 0.01))
}

/// A monitoring message with the optional fields `mask` picks (bit by bit, a robot's
/// messages in every state: IDLE without data, monitoring without ipo, and so on).
fn message(mask: u32, k: u32) -> FriMonitoringMessage {
    let bit = |b: u32| mask & (1 << b) != 0;
    let x = f64::from(k) * 1e-3;
    FriMonitoringMessage {
        header: MessageHeader {
            message_identifier: LBR_MONITORING_MESSAGE_ID,
            sequence_counter: k,
            reflected_sequence_counter: 0,
        },
        robot_info: bit(0).then(|| RobotInfo {
            number_of_joints: Some(7),
            safety_state: bit(1).then_some(0),
            drive_state: if bit(2) { vec![2; 7] } else { vec![] },
            operation_mode: Some(2),
            control_mode: bit(3).then_some(0),
        }),
        monitor_data: bit(4).then(|| MessageMonitorData {
            measured_joint_position: bit(5).then(|| sevens(0.1 + x)),
            measured_torque: bit(6).then(|| sevens(-2.0 - x)),
            commanded_joint_position: bit(7).then(|| sevens(0.2 + x)),
            commanded_torque: bit(8).then(|| sevens(0.0)),
            external_torque: bit(9).then(|| sevens(0.5 * x)),
            read_io_request: vec![],
            timestamp: bit(10).then_some(TimeStamp { sec: 1_800_000_000 + k, nanosec: k * 1000 }),
        }),
        connection_info: bit(11).then_some(ConnectionInfo {
            session_state: (k % 5) as i32,
            quality: (k % 4) as i32,
            send_period: bit(12).then_some(10),
            receive_multiplier: bit(13).then_some(1),
        }),
        ipo_data: bit(14).then(|| MessageIpoData {
            joint_position: bit(15).then(|| sevens(0.3 - x)),
            client_command_mode: bit(16).then_some(1),
            overlay_type: Some(0),
            tracking_performance: bit(17).then_some(0.5),
        }),
        requested_transformations: vec![],
        end_of_message_data: None,
    }
}

/// Masks in a scrambled order, so each message follows one with other fields.
fn masks(n: u32) -> Vec<u32> {
    let mut state = 0x9e37_79b9u32;
    (0..n)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state & 0x3ffff
        })
        .collect()
}

#[test]
fn every_mix_of_fields_decodes_to_what_prost_decodes_from_the_same_bytes() {
    let mut decoder = MonitoringDecoder::new();
    let all = [masks(4000), vec![0, 0x3ffff, 1 << 4, 1 << 14, 0]].concat();
    for (k, &mask) in all.iter().enumerate() {
        let bytes = message(mask, k as u32).encode_to_vec();
        let fresh = decode_monitoring(&bytes);
        let reused = decoder.decode(&bytes).cloned();
        assert_eq!(reused, fresh, "message {k}, mask {mask:#x}");
    }
}

#[test]
fn refusals_are_the_same_and_leave_the_next_message_unharmed() {
    let mut decoder = MonitoringDecoder::new();
    let good = message(0x3ffff, 1).encode_to_vec();
    let mut eight = message(0x3ffff, 2);
    if let Some(d) = eight.monitor_data.as_mut() {
        d.external_torque = Some(JointValues { value: vec![1.0; 8] });
    }
    let mut wrong_id = message(0x3ffff, 3);
    wrong_id.header.message_identifier = LBR_COMMAND_MESSAGE_ID;
    let bad: Vec<Vec<u8>> = vec![
        good[..good.len() - 4].to_vec(),
        eight.encode_to_vec(),
        wrong_id.encode_to_vec(),
        vec![0xff; 40],
        vec![0u8; MAX_MESSAGE_BYTES + 1],
    ];
    for b in &bad {
        assert_eq!(decoder.decode(b).cloned(), decode_monitoring(b));
        assert!(decoder.decode(b).is_err());
        let bare = message(1 << 11, 9).encode_to_vec();
        assert_eq!(decoder.decode(&bare).cloned(), decode_monitoring(&bare), "after {b:?}");
        assert_eq!(decoder.decode(&good).cloned(), decode_monitoring(&good));
    }
}

#[test]
fn a_robots_messages_decode_without_allocating() {
    let mut decoder = MonitoringDecoder::new();
    let datagrams: Vec<Vec<u8>> =
        masks(200).iter().enumerate().map(|(k, &m)| message(m, k as u32).encode_to_vec()).collect();
    // A first pass, and the buffers hold every field at least once.
    for d in &datagrams {
        let _ = decoder.decode(d);
    }
    let (decoded, allocations) = count_allocations(|| datagrams.iter().filter(|d| decoder.decode(d).is_ok()).count());
    assert_eq!(decoded, datagrams.len());
    assert_eq!(allocations, 0, "{allocations} allocations in {decoded} messages");
    // prost's own decode, for scale: it allocates each vector.
    let (_, fresh) = count_allocations(|| datagrams.iter().filter(|d| decode_monitoring(d).is_ok()).count());
    assert!(fresh >= datagrams.len() as u64, "prost's decode allocated {fresh} times");
}
