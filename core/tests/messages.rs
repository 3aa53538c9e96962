//! Wire messages: set-points survive the round trip, bad codes are errors, names are per instance.

mod common;

use tactus_core::control::setpoint::Setpoint;
use tactus_core::wire::messages::{DecodeError, Mode, Response, ServiceNames, Telemetry, WireSetpoint, REASON_LEN};

#[test]
fn every_set_point_kind_survives_the_wire() {
    for path in common::setpoints::every_path() {
        for force in common::setpoints::every_force() {
            for (force_start_time, surface_margin) in [(None, None), (Some(3.5), Some(0.01))] {
                let sp = Setpoint {
                    path,
                    force,
                    normal: [0.0, 0.0, 1.0],
                    start_time: 1.25,
                    force_start_time,
                    surface_margin,
                };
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

mod hostile {
    use proptest::prelude::*;
    use tactus_core::control::setpoint::Setpoint;
    use tactus_core::robot::TaskSpace;
    use tactus_core::wire::messages::WireSetpoint;

    /// Numbers a hostile or broken client might send: ordinary ones, zero, huge, tiny,
    /// negative, infinite and NaN.
    fn wire_number() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -2.0f64..2.0,
            1 => Just(0.0),
            1 => Just(1e300),
            1 => Just(-1e300),
            1 => Just(1e-300),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
            1 => Just(f64::NAN),
            1 => -1e6f64..1e6,
        ]
    }

    fn wire() -> impl Strategy<Value = WireSetpoint> {
        (
            0u32..7,
            0u32..5,
            proptest::collection::vec(wire_number(), 24),
            proptest::collection::vec(wire_number(), 4),
            proptest::collection::vec(wire_number(), 3),
            wire_number(),
            wire_number(),
        )
            .prop_map(|(path_kind, force_kind, p, f, n, start, force_start)| {
                let mut w = WireSetpoint::encode(&Setpoint::hold(Default::default(), 1.0, nalgebra::Vector3::z()));
                w.path_kind = path_kind;
                w.force_kind = force_kind;
                w.path.copy_from_slice(&p);
                w.force.copy_from_slice(&f);
                w.normal.copy_from_slice(&n);
                w.start_time = start;
                w.force_start_time = force_start;
                w
            })
    }

    fn samples_are_finite(sp: &Setpoint) -> Result<(), TestCaseError> {
        for dt in [0.0, 1e-3, 0.5, 1.0, 7.3, 100.0, 1e4] {
            let s = sp.sample(sp.start_time + dt);
            let values = [s.position, s.velocity, s.force, s.force_rate, s.normal];
            prop_assert!(values.iter().all(|v| v.iter().all(|x| x.is_finite())), "{sp:?} at +{dt} s: {s:?}");
        }
        Ok(())
    }

    /// Every valid set-point with one wire slot replaced by each hostile number: the
    /// corruptions that still pass validation must sample finite.
    #[test]
    fn a_valid_set_point_with_any_one_slot_corrupted_is_rejected_or_stays_finite() {
        const HOSTILE: [f64; 8] = [0.0, 1e300, -1e300, 1e-300, f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -7.5];
        let (mut cases, mut still_valid) = (0, 0);
        for path in super::common::setpoints::every_path() {
            for force in super::common::setpoints::every_force() {
                let sp = Setpoint {
                    path,
                    force,
                    normal: [0.0, 0.0, 1.0],
                    start_time: 2.0,
                    force_start_time: None,
                    surface_margin: None,
                };
                let base = WireSetpoint::encode(&sp);
                for slot in 0..33 {
                    for x in HOSTILE {
                        let mut w = base;
                        match slot {
                            0..=23 => w.path[slot] = x,
                            24..=27 => w.force[slot - 24] = x,
                            28..=30 => w.normal[slot - 28] = x,
                            31 => w.start_time = x,
                            _ => w.force_start_time = x,
                        }
                        cases += 1;
                        let Ok(decoded) = w.decode() else { continue };
                        if decoded.validate(TaskSpace::Spatial).is_ok() {
                            still_valid += 1;
                            samples_are_finite(&decoded).unwrap_or_else(|e| panic!("slot {slot} = {x}: {e}"));
                        }
                    }
                }
            }
        }
        // Unused slots and harmless values keep many of them valid: the check above ran.
        assert!(still_valid > cases / 4 && still_valid < cases, "{still_valid} of {cases} still valid");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4000))]
        /// Whatever arrives on the wire: decoding never panics, and a set-point that passes
        /// validation (as received, and re-based on the arm as the daemon takes it) only
        /// ever commands finite positions, rates and forces.
        #[test]
        fn any_wire_set_point_decodes_or_errs_and_validated_ones_sample_finite(w in wire()) {
            let Ok(sp) = w.decode() else { return Ok(()) };
            for task in [TaskSpace::Spatial, TaskSpace::Planar] {
                if sp.validate(task).is_ok() {
                    samples_are_finite(&sp)?;
                }
                let rebased = sp.rebased(nalgebra::Vector3::new(0.5, -0.1, 0.05), 12.0, 3.0, true);
                if rebased.validate(task).is_ok() {
                    samples_are_finite(&rebased)?;
                }
            }
        }
    }
}

#[test]
fn every_wire_enum_round_trips_its_codes_and_refuses_unknown_ones() {
    use tactus_core::wire::messages::{Fault, Mode, RequestKind, TickStatus};
    fn check<T: Copy + PartialEq + std::fmt::Debug>(
        all: &[T],
        code: fn(T) -> u32,
        from: fn(u32) -> Option<T>,
        name: fn(T) -> &'static str,
    ) {
        let mut names: Vec<&str> = all.iter().map(|&v| name(v)).collect();
        for &v in all {
            assert_eq!(from(code(v)), Some(v), "{v:?}");
        }
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), all.len(), "names are unique: {names:?}");
        let highest = all.iter().map(|&v| code(v)).max().unwrap_or(0);
        assert_eq!(from(highest + 1), None);
        assert_eq!(from(u32::MAX), None);
    }
    check(Mode::ALL, Mode::code, Mode::from_code, Mode::name);
    check(Fault::ALL, Fault::code, Fault::from_code, Fault::name);
    check(RequestKind::ALL, RequestKind::code, RequestKind::from_code, RequestKind::name);
    assert_eq!(Fault::None.label(), None);
    assert_eq!(Fault::PlantSilent.label(), Some("plant-silent"));
    check(TickStatus::ALL, TickStatus::code, TickStatus::from_code, TickStatus::name);
    assert_eq!(TickStatus::None.code(), 0, "0 means no tick yet");
    assert_eq!(TickStatus::name_of(TickStatus::Tracking.code()), "tracking");
    assert_eq!(TickStatus::name_of(99), "none");
    assert_eq!(Fault::ForceLimit.label(), Some("force-limit"));
}
