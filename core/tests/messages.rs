//! Wire messages: set-points survive the round trip, bad codes are errors, names are per instance.

mod common;

use tactus_core::messages::{DecodeError, Mode, Response, ServiceNames, Telemetry, WireSetpoint, REASON_LEN};
use tactus_core::setpoint::Setpoint;

#[test]
fn every_set_point_kind_survives_the_wire() {
    for path in common::setpoints::every_path() {
        for force in common::setpoints::every_force() {
            for force_start_time in [None, Some(3.5)] {
                let sp = Setpoint { path, force, normal: [0.0, 0.0, 1.0], start_time: 1.25, force_start_time };
                assert_eq!(WireSetpoint::encode(&sp).decode(), Ok(sp));
            }
        }
    }
}

#[test]
fn unknown_kind_codes_are_errors_not_garbage() {
    let mut w = WireSetpoint::encode(&Setpoint::hold(Default::default(), 1.0, nalgebra::Vector3::z()));
    w.path_kind = 99;
    assert_eq!(w.decode(), Err(DecodeError::UnknownKind { what: "path kind", code: 99 }));
    w.path_kind = 1;
    w.force_kind = 0;
    assert_eq!(w.decode(), Err(DecodeError::UnknownKind { what: "force kind", code: 0 }));
    assert_eq!(Mode::from_code(7), None);
}

#[test]
fn rejection_reasons_are_cut_at_a_character_boundary() {
    let long = "é".repeat(REASON_LEN);
    let r = Response::reject(&long, Telemetry::empty());
    let text = r.reason_text();
    assert!(text.len() <= REASON_LEN && text.chars().all(|c| c == 'é'), "{text}");
    assert_eq!(Response::reject("too fast", Telemetry::empty()).reason_text(), "too fast");
    assert_eq!(Response::accept(Telemetry::empty()).accepted, 1);
}

#[test]
fn service_names_carry_the_instance_and_reject_bad_ones() {
    let a = ServiceNames::for_instance("lab-1").expect("valid");
    let b = ServiceNames::for_instance("lab_2").expect("valid");
    assert!(a.state_board.contains("/lab-1/") && a.command_event.contains("/lab-1/"));
    assert_ne!(a.state_board, b.state_board);
    for bad in ["", "a/b", "x y", &"z".repeat(41)] {
        assert!(ServiceNames::for_instance(bad).is_err(), "{bad:?}");
    }
}
