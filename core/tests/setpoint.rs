//! Set-points: rates match finite differences of positions and forces, rules reject bad values.

mod common;

use nalgebra::Vector3;
use tactus_core::control::setpoint::{ForceProfile, Path, Setpoint, SetpointError};
use tactus_core::robot::TaskSpace;

fn all_kinds() -> Vec<Setpoint> {
    let mut out = vec![];
    for p in common::setpoints::every_path() {
        for f in common::setpoints::every_force() {
            out.push(Setpoint {
                path: p,
                force: f,
                normal: [0.0, 1.0, 0.0],
                start_time: 0.7,
                force_start_time: None,
                surface_margin: None,
            });
        }
    }
    out
}

#[test]
fn rates_match_finite_differences_for_every_path_and_force_profile() {
    for sp in all_kinds() {
        sp.validate(TaskSpace::Spatial).unwrap_or_else(|e| panic!("{sp:?}: {e}"));
        for k in 0..60 {
            let t = 0.05 + k as f64 * 0.137;
            let h = 1e-6;
            let (a, b, s) = (sp.sample(t - h), sp.sample(t + h), sp.sample(t));
            let dp = (b.position - a.position) / (2.0 * h);
            let df = (b.force - a.force) / (2.0 * h);
            // Piecewise profiles have kinks at their ends: skip instants next to one.
            let near_kink = |t0: f64| (t - t0).abs() < 1e-3;
            if [0.7, 0.7 + 2.0, 0.7 + 2.5, 0.7 + 3.0, 0.7 + 4.0, 0.7 + 15.0].iter().any(|&k| near_kink(k)) {
                continue;
            }
            assert!((dp - s.velocity).norm() < 1e-6, "{sp:?} at {t}: ṗd {:?} vs fd {dp:?}", s.velocity);
            assert!((df - s.force_rate).norm() < 1e-5, "{sp:?} at {t}: Ḟd {:?} vs fd {df:?}", s.force_rate);
            assert!((s.normal.norm() - 1.0).abs() < 1e-12);
        }
    }
}

#[test]
fn force_presses_against_the_normal() {
    let s = Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::new(0.0, 2.0, 0.0)).sample(1.0);
    assert!((s.force - Vector3::new(0.0, -10.0, 0.0)).norm() < 1e-12, "{:?}", s.force);
}

#[test]
fn arc_normal_follows_the_radius_at_the_commanded_point() {
    let sp = Setpoint {
        path: Path::Arc {
            centre: [0.3, 0.3, 0.0],
            radius: 0.2,
            start: -std::f64::consts::FRAC_PI_2,
            end: -std::f64::consts::PI,
            duration: 15.0,
            outside: true,
            u: [1.0, 0.0, 0.0],
            v: [0.0, 1.0, 0.0],
        },
        force: ForceProfile::Constant { newtons: 10.0 },
        normal: [0.0; 3],
        start_time: 0.0,
        force_start_time: None,
        surface_margin: None,
    };
    sp.validate(TaskSpace::Planar).expect("valid");
    for t in [0.0, 5.0, 7.5, 15.0, 20.0] {
        let s = sp.sample(t);
        let radial = (s.position - Vector3::new(0.3, 0.3, 0.0)) / 0.2;
        assert!((radial.norm() - 1.0).abs() < 1e-12);
        assert!((s.normal - radial).norm() < 1e-12);
        assert!((s.force + radial * 10.0).norm() < 1e-12);
    }
    assert!((sp.sample(0.0).position - Vector3::new(0.3, 0.1, 0.0)).norm() < 1e-12);
    assert!((sp.sample(20.0).position - Vector3::new(0.1, 0.3, 0.0)).norm() < 1e-12);
    assert_eq!(sp.sample(20.0).velocity, Vector3::zeros());
}

#[test]
fn line_starts_and_ends_at_rest() {
    let sp = Setpoint {
        path: Path::Line { from: [0.2, 0.0, 0.0], to: [0.3, 0.0, 0.0], duration: 2.0 },
        force: ForceProfile::Constant { newtons: 1.0 },
        normal: [0.0, 1.0, 0.0],
        start_time: 1.0,
        force_start_time: None,
        surface_margin: None,
    };
    assert_eq!(sp.sample(0.5).position, Vector3::new(0.2, 0.0, 0.0));
    assert_eq!(sp.sample(1.0).velocity, Vector3::zeros());
    assert_eq!(sp.sample(3.0).velocity, Vector3::zeros());
    assert!((sp.sample(2.0).position.x - 0.25).abs() < 1e-12);
    assert!((sp.sample(9.0).position.x - 0.3).abs() < 1e-15);
}

fn rejected(sp: Setpoint, task: TaskSpace) -> SetpointError {
    sp.validate(task).expect_err("must be rejected")
}

#[test]
fn bad_values_are_rejected_with_the_field_named() {
    let base = Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::y());
    let cases: Vec<(Setpoint, &str)> = vec![
        (Setpoint { path: Path::Hold { point: [f64::NAN, 0.0, 0.0] }, ..base }, "path.point"),
        (Setpoint { normal: [0.0; 3], ..base }, "normal"),
        (Setpoint { path: Path::Line { from: [0.0; 3], to: [0.1, 0.0, 0.0], duration: 0.0 }, ..base }, "path.duration"),
        (Setpoint { path: Path::Line { from: [0.0; 3], to: [1.0, 0.0, 0.0], duration: 0.5 }, ..base }, "peak speed"),
        (
            Setpoint {
                path: Path::Circle {
                    centre: [0.0; 3],
                    radius: -0.1,
                    omega: 1.0,
                    phase: 0.0,
                    u: [1.0, 0.0, 0.0],
                    v: [0.0, 1.0, 0.0],
                },
                ..base
            },
            "path.radius",
        ),
        (
            Setpoint {
                path: Path::Circle {
                    centre: [0.0; 3],
                    radius: 0.1,
                    omega: 1.0,
                    phase: 0.0,
                    u: [1.0, 0.0, 0.0],
                    v: [2.0, 0.0, 0.0],
                },
                ..base
            },
            "path.v",
        ),
        (
            Setpoint {
                path: Path::Circle {
                    centre: [0.0; 3],
                    radius: 0.5,
                    omega: 3.0,
                    phase: 0.0,
                    u: [1.0, 0.0, 0.0],
                    v: [0.0, 1.0, 0.0],
                },
                ..base
            },
            "peak speed",
        ),
        (Setpoint { force: ForceProfile::Constant { newtons: -1.0 }, ..base }, "force.newtons"),
        (Setpoint { force: ForceProfile::Constant { newtons: 1e4 }, ..base }, "force.newtons"),
        (
            Setpoint { force: ForceProfile::Ramp { from: 0.0, to: 10.0, duration: f64::INFINITY }, ..base },
            "force.duration",
        ),
        (Setpoint { force: ForceProfile::Ramp { from: 0.0, to: 100.0, duration: 0.01 }, ..base }, "force rate"),
        (
            Setpoint { force: ForceProfile::Sine { mean: 1.0, amplitude: 2.0, omega: 1.0, phase: 0.0 }, ..base },
            "force.amplitude",
        ),
        (Setpoint { start_time: f64::NAN, ..base }, "start_time"),
    ];
    for (sp, field) in cases {
        let e = rejected(sp, TaskSpace::Spatial);
        let named = match &e {
            SetpointError::NonFinite { field, .. }
            | SetpointError::Invalid { field, .. }
            | SetpointError::OutOfPlane { field, .. } => *field,
        };
        assert_eq!(named, field, "{sp:?}: {e}");
    }
}

#[test]
fn planar_robots_reject_out_of_plane_set_points() {
    let sp = Setpoint::hold(Vector3::new(0.3, 0.0, 0.1), 10.0, Vector3::y());
    assert!(matches!(rejected(sp, TaskSpace::Planar), SetpointError::OutOfPlane { field: "path.point", .. }));
    assert!(sp.validate(TaskSpace::Spatial).is_ok());
    let tilted = Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::new(0.0, 1.0, 0.5));
    assert!(matches!(rejected(tilted, TaskSpace::Planar), SetpointError::OutOfPlane { field: "normal", .. }));
}

/// Found by the hostile-wire property test: a tiny amplitude at an enormous rate, started
/// at an enormous time, passed every rule and sampled NaN (`ω·t` overflowed).
#[test]
fn enormous_rates_and_times_are_refused_by_name() {
    use tactus_core::control::setpoint::{ForceProfile, Path, Setpoint, SetpointError};
    let mut sp = Setpoint {
        path: Path::Hold { point: [0.0; 3] },
        force: ForceProfile::Sine { mean: 1.77, amplitude: 1e-300, omega: 1e300, phase: 0.0 },
        normal: [0.0, 0.0, -0.77],
        start_time: 0.0,
        force_start_time: Some(1e300),
        surface_margin: Some(-0.01),
    };
    let field = |sp: &Setpoint| match sp.validate(tactus_core::robot::TaskSpace::Spatial) {
        Err(SetpointError::Invalid { field, .. }) => field,
        other => panic!("{sp:?} must be refused: {other:?}"),
    };
    assert_eq!(field(&sp), "force_start_time");
    sp.force_start_time = None;
    assert_eq!(field(&sp), "surface_margin");
    sp.surface_margin = Some(f64::NAN);
    assert!(
        matches!(
            sp.validate(tactus_core::robot::TaskSpace::Spatial),
            Err(SetpointError::NonFinite { field: "surface_margin", .. })
        ),
        "a NaN margin is refused by name"
    );
    sp.surface_margin = Some(0.01);
    assert_eq!(field(&sp), "force.omega");
    sp.force = ForceProfile::Constant { newtons: 5.0 };
    sp.path = Path::Circle {
        centre: [0.0; 3],
        radius: 1e-300,
        omega: 1e300,
        phase: 0.0,
        u: [1.0, 0.0, 0.0],
        v: [0.0, 1.0, 0.0],
    };
    assert_eq!(field(&sp), "path.omega");
    sp.path = Path::Hold { point: [0.0; 3] };
    sp.start_time = -2e9;
    assert_eq!(field(&sp), "start_time");
    sp.start_time = 1e8;
    assert!(sp.validate(tactus_core::robot::TaskSpace::Spatial).is_ok());
}
