//! Wire messages: set-points survive the round trip, bad codes are errors, names are per instance.

use tactus_core::messages::{DecodeError, Mode, Response, ServiceNames, Telemetry, WireSetpoint, REASON_LEN};
use tactus_core::setpoint::{ForceProfile, Path, Setpoint};

#[test]
fn every_set_point_kind_survives_the_wire() {
    let paths = [
        Path::Hold { point: [0.1, 0.2, 0.3] },
        Path::Line { from: [0.1, 0.2, 0.3], to: [0.4, 0.5, 0.6], duration: 2.0 },
        Path::Oscillate { centre: [0.25, 0.0, 0.0], axis: [1.0, 0.0, 0.0], amplitude: 0.1, omega: 0.5, phase: 0.2 },
        Path::Circle {
            centre: [0.56, -0.168, 0.0458],
            radius: 0.1,
            omega: 0.5,
            phase: 1.5,
            u: [1.0, 0.0, 0.0],
            v: [0.0, 1.0, 0.0],
        },
        Path::Arc {
            centre: [0.3, 0.3, 0.0],
            radius: 0.2,
            start: -1.5,
            end: -3.1,
            duration: 15.0,
            outside: false,
            u: [1.0, 0.0, 0.0],
            v: [0.0, 0.0, 1.0],
        },
    ];
    let forces = [
        ForceProfile::Constant { newtons: 5.0 },
        ForceProfile::Ramp { from: 1.0, to: 6.0, duration: 0.5 },
        ForceProfile::Sine { mean: 5.0, amplitude: 1.0, omega: 2.0, phase: 0.3 },
    ];
    for path in paths {
        for force in forces {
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
