//! Contact that cannot hurt: the paper's scenarios started 2 cm above a surface far stiffer
//! than the controller's model, on an arm under stiff joint-position servos (as a real iiwa
//! under FRI position control), with today's approach law. Judged by the true force and
//! pose the plant knows.

use nalgebra::Vector3;
use std::path::PathBuf;
use tactus_core::control::controller::Variant;
use tactus_core::task::OrderKind;
use tactus_core::wire::messages::{Fault, Mode};
use tactus_plant::scenario::{Runner, Sample, Scenario};

fn scenario(name: &str, surface: &str, bandwidth: f64) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../configs/scenarios/{name}.toml"));
    let plant: toml::Table = toml::from_str(&format!(
        "surface_offset = -0.02\nservo_stiffness = 1e6\nservo_bandwidth = {bandwidth}\n{surface}"
    ))
    .expect("toml");
    Scenario::load_overridden(&path, &toml::Table::new(), &plant).expect("loads")
}

/// What a touch-down did.
struct TouchDown {
    trace: Vec<Sample>,
    /// Index of the tick the reflex fired on.
    reflex: usize,
    limit: f64,
}

fn touch_down(s: &Scenario) -> TouchDown {
    let mut runner = Runner::new(s, Variant::Rnn).expect("runner");
    let mut trace = Vec::new();
    let ticks = (3.0 / s.period) as usize;
    for _ in 0..ticks {
        trace.push(runner.tick().expect("tick"));
    }
    let fd = s.setpoint.force.peak();
    let limit = (3.0 * fd).max(s.robot.limits.max_force);
    let reflex = trace.iter().position(|x| x.mode == Mode::Fault).unwrap_or_else(|| {
        panic!(
            "{}: no reflex; peak true force {:.1} N",
            s.name,
            trace.iter().map(|x| x.true_force.norm()).fold(0.0, f64::max)
        )
    });
    // A new set-point clears the fault and runs again.
    runner.order(OrderKind::Move(s.setpoint));
    let after = runner.tick().expect("tick");
    assert_eq!((after.mode, after.fault), (Mode::Running, Fault::None), "{}: a new set-point clears the fault", s.name);
    TouchDown { trace, reflex, limit }
}

fn check(name: &str, surface: &str, bandwidth: f64, allowed: usize) {
    let s = scenario(name, surface, bandwidth);
    let td = touch_down(&s);
    let t = &td.trace;
    let fault = t[td.reflex].fault;
    assert!(matches!(fault, Fault::ForceLimit | Fault::TorqueLimit), "{name}: fault {fault:?}");
    // Never above max(3·Fd, max_force) for more than two ticks in a row.
    let mut run = 0;
    let mut longest = 0;
    for x in t {
        run = if x.true_force.norm() > td.limit { run + 1 } else { 0 };
        longest = longest.max(run);
    }
    let peak = t.iter().map(|x| x.true_force.norm()).fold(0.0, f64::max);
    println!("{name} [{surface}, servo bandwidth {bandwidth}/s]: reflex {fault:?} at {:.3} s, peak {peak:.0} N, {longest} ticks above {:.0} N", t[td.reflex].t, td.limit);
    assert!(longest <= allowed, "{name}: {longest} ticks in a row above {} N (peak {peak:.0} N)", td.limit);
    // The retreat: along the normal, no motion along the surface beyond 1 mm, then held
    // off the surface.
    let n = Vector3::from(s.setpoint.normal).normalize();
    let at = t[td.reflex].tcp;
    for x in &t[td.reflex..] {
        let d = x.tcp - at;
        let along = (d - n * n.dot(&d)).norm();
        assert!(along <= 1e-3, "{name}: {along:.2e} m along the surface at {:.3} s", x.t);
        assert_eq!(x.fault, fault, "{name}: the fault stays named until a new set-point");
    }
    let last = t.last().expect("ticks");
    let risen = n.dot(&(last.tcp - at));
    assert!(risen > 1e-3, "{name}: the tool retreated only {risen:.2e} m");
    assert_eq!(last.true_force.norm(), 0.0, "{name}: held off the surface");
    assert!(!last.retreating && last.omega.norm() == 0.0, "{name}: held still after the retreat");
}

const RIGID: &str = "rigid = true";
const STIFF: &str = "stiffness = 1e6";

/// The done-when bound: above max(3·Fd, max_force) for at most two ticks.
const TWO_TICKS: usize = 2;

#[test]
fn iiwa_point_on_a_rigid_table_and_on_1e6_n_per_m() {
    for b in [0.0, 300.0, 100.0] {
        check("iiwa-point", RIGID, b, TWO_TICKS);
        check("iiwa-point", STIFF, b, TWO_TICKS);
    }
}

#[test]
fn iiwa_circle_on_a_rigid_table_and_on_1e6_n_per_m() {
    for b in [0.0, 300.0, 100.0] {
        check("iiwa-circle", RIGID, b, TWO_TICKS);
        check("iiwa-circle", STIFF, b, TWO_TICKS);
    }
}

#[test]
fn planar_point_at_1_khz_on_a_rigid_table_and_on_1e6_n_per_m() {
    // Servos whose time constant is at most one tick.
    for b in [0.0, 1000.0] {
        check("planar-point", RIGID, b, TWO_TICKS);
        check("planar-point", STIFF, b, TWO_TICKS);
    }
}

#[test]
fn a_servo_slower_than_the_tick_keeps_pressing_only_as_long_as_it_takes_to_follow() {
    // No command reaches the tool faster than the servo moves it: at 1 kHz a 100/s servo
    // has a 10-tick time constant. The reflex still ends the overload within three of them,
    // retreats along the normal and holds; without it the force would grow without bound.
    for b in [300.0, 100.0] {
        let time_constants = (3.0 / (b * 1e-3)) as usize;
        check("planar-point", RIGID, b, time_constants);
        check("planar-point", STIFF, b, time_constants);
    }
}
