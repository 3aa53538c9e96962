//! One of every set-point path and force profile, shared by the set-point and wire tests.
#![allow(dead_code)]

use tactus_core::control::setpoint::{ForceProfile, Path};

/// Every path kind, arcs both convex and concave and in two planes. Durations (s): line
/// 2.0, arcs 4.0, 3.0 and 15.0 (kinks of the timing sit at those local times).
pub fn every_path() -> Vec<Path> {
    vec![
        Path::Hold { point: [0.3, 0.0, 0.0] },
        Path::Line { from: [0.2, 0.0, 0.0], to: [0.3, 0.05, 0.0], duration: 2.0 },
        Path::Oscillate { centre: [0.25, 0.0, 0.0], axis: [1.0, 0.0, 0.0], amplitude: 0.1, omega: 0.5, phase: 0.3 },
        Path::Circle {
            centre: [0.56, -0.168, 0.0458],
            radius: 0.1,
            omega: 0.5,
            phase: 1.0,
            u: [1.0, 0.0, 0.0],
            v: [0.0, 1.0, 0.0],
        },
        Path::Arc {
            centre: [0.3, 0.3, 0.0],
            radius: 0.2,
            start: -1.5,
            end: -3.0,
            duration: 4.0,
            outside: true,
            u: [1.0, 0.0, 0.0],
            v: [0.0, 1.0, 0.0],
        },
        Path::Arc {
            centre: [0.3, 0.3, 0.0],
            radius: 0.2,
            start: 0.0,
            end: 1.0,
            duration: 3.0,
            outside: false,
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
    ]
}

/// Every force profile; the ramp lasts 2.5 s.
pub fn every_force() -> Vec<ForceProfile> {
    vec![
        ForceProfile::Constant { newtons: 10.0 },
        ForceProfile::Ramp { from: 1.0, to: 6.0, duration: 2.5 },
        ForceProfile::Sine { mean: 5.0, amplitude: 2.0, omega: 3.0, phase: 0.1 },
    ]
}
