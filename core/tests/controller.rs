//! Controller lifecycle, settings validation and the meaning of each tick status.

mod common;

use nalgebra::Vector3;
use std::path::Path;
use tactus_core::config::ConfigError;
use tactus_core::control::controller::{
    ActivateError, Controller, ControllerSettings, IntegratorKind, TickInput, Variant,
};
use tactus_core::control::network::SolveStatus;
use tactus_core::control::setpoint::Setpoint;
use tactus_core::JointVector;

fn planar_input() -> TickInput {
    let mut q = JointVector::zeros();
    q.rows_mut(0, 4).copy_from_slice(&[1.57, -1.26, -0.52, -0.52]);
    TickInput { time: 0.0, q, force: Vector3::zeros() }
}

fn planar_controller(settings: ControllerSettings) -> Controller {
    Controller::configure(&common::robot("planar4.toml"), settings)
}

#[test]
fn defaults_validate_and_shipped_configs_load_their_controller_section() {
    let d = ControllerSettings::default();
    assert_eq!(d.variant, Variant::Rnn);
    // The defaults are what a file without `[controller]` gives, and already what the
    // controller takes: the rules pass them unchanged.
    assert_eq!(d.validate(Path::new("<defaults>")).expect("the defaults pass every rule"), d);
    for name in ["iiwa7.toml", "planar4.toml"] {
        let path = common::config_path(name);
        let s = ControllerSettings::load(&path).expect("valid");
        assert!(s.mu > 0.0 && s.max_iterations >= 1);
    }
}

#[test]
fn settings_reject_nan_negative_and_overshooting_euler_steps() {
    let p = Path::new("x.toml");
    let cases: Vec<(ControllerSettings, &str)> = vec![
        (ControllerSettings { alpha: f64::NAN, ..Default::default() }, "controller.alpha"),
        (ControllerSettings { k: -1.0, ..Default::default() }, "controller.k"),
        (ControllerSettings { mu: -0.1, ..Default::default() }, "controller.mu"),
        // A far hold point is approached at this speed: no faster than a set-point may ask.
        (ControllerSettings { approach_speed: 1.5, ..Default::default() }, "controller.approach_speed"),
        (ControllerSettings { max_self_motion_rate: -1.0, ..Default::default() }, "controller.max_self_motion_rate"),
        (
            ControllerSettings { limit_avoidance_gain: f64::NAN, ..Default::default() },
            "controller.limit_avoidance_gain",
        ),
        (ControllerSettings { limit_avoidance_band: 0.0, ..Default::default() }, "controller.limit_avoidance_band"),
        (ControllerSettings { limit_avoidance_band: 1.5, ..Default::default() }, "controller.limit_avoidance_band"),
        (ControllerSettings { stiffness: 0.0, ..Default::default() }, "controller.stiffness"),
        (ControllerSettings { max_iterations: 0, ..Default::default() }, "controller.max_iterations"),
        (ControllerSettings { period: 2.0, ..Default::default() }, "controller.period"),
        (ControllerSettings { max_normal_speed: f64::NAN, ..Default::default() }, "controller.max_normal_speed"),
        (ControllerSettings { max_normal_speed: 0.0, ..Default::default() }, "controller.max_normal_speed"),
        (
            ControllerSettings { cold_start_iterations: 2_000_000, ..Default::default() },
            "controller.cold_start_iterations",
        ),
        (
            ControllerSettings {
                integrator: IntegratorKind::Euler,
                epsilon: 0.001,
                max_iterations: 1,
                period: 0.01,
                ..Default::default()
            },
            "controller.epsilon",
        ),
    ];
    for (section, field) in cases {
        match section.validate(p) {
            Err(ConfigError::Invalid { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected rejection, got {other:?}"),
        }
    }
    let euler = ControllerSettings {
        integrator: IntegratorKind::Euler,
        epsilon: 0.02,
        max_iterations: 1,
        period: 0.01,
        ..Default::default()
    };
    let checked = euler.validate(p).expect("r = 0.5 is the paper's 100 Hz step");
    assert_eq!(
        checked.solve().integrator,
        tactus_core::control::network::Integrator::Euler { rate: 0.5 },
        "r = period / (max_iterations · ε)"
    );
    // A cold start gets at least the normal budget, and the catch-up at most a million.
    let budgets =
        ControllerSettings { max_iterations: 50, cold_start_iterations: 10, catch_up_iterations: u32::MAX, ..euler };
    let checked = budgets.validate(p).expect("valid");
    assert_eq!((checked.cold_start_iterations, checked.catch_up_iterations), (50, 1_000_000));
}

#[test]
fn activation_rejects_non_finite_state_and_invalid_set_points() {
    let ctl = planar_controller(ControllerSettings::default());
    let sp = Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::y());
    let mut bad = planar_input();
    bad.q[2] = f64::INFINITY;
    assert_eq!(ctl.activate(&bad, sp).err(), Some(ActivateError::NonFinite { field: "q" }));
    let mut bad = planar_input();
    bad.force.x = f64::NAN;
    assert_eq!(ctl.activate(&bad, sp).err(), Some(ActivateError::NonFinite { field: "force" }));
    let out_of_plane = Setpoint::hold(Vector3::new(0.3, 0.0, 0.2), 10.0, Vector3::y());
    assert!(matches!(ctl.activate(&planar_input(), out_of_plane), Err(ActivateError::Setpoint(_))));
    assert!(ctl.activate(&planar_input(), sp).is_ok());
}

#[test]
fn non_finite_tick_gives_a_zero_command_and_recovers() {
    let ctl = planar_controller(ControllerSettings::default());
    let sp = Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::y());
    let mut active = ctl.activate(&planar_input(), sp).expect("activates");
    let first = active.tick(&planar_input());
    assert!(first.omega.amax() > 0.1, "the arm starts moving towards the surface");
    let mut bad = planar_input();
    bad.q[1] = f64::NAN;
    let out = active.tick(&bad);
    assert_eq!(out.report.status, SolveStatus::NonFinite);
    assert_eq!(out.omega, JointVector::zeros());
    let again = active.tick(&planar_input());
    assert_ne!(again.report.status, SolveStatus::NonFinite);
    assert!(again.omega.iter().all(|x| x.is_finite()));
}

/// The paper's controller ([`common::paper_settings`]).
fn paper() -> ControllerSettings {
    common::paper_settings()
}

/// The paper's settings with a network budget large enough to converge every tick.
fn converging_settings() -> ControllerSettings {
    ControllerSettings { max_iterations: 100_000, tolerance: 1e-12, ..paper() }
}

#[test]
fn first_tick_approaches_the_surface_at_k_fd_over_kf() {
    // Before contact F = 0, so the force row asks for a normal speed of k·f/kf.
    let settings = converging_settings();
    let ctl = planar_controller(settings);
    let sp = Setpoint::hold(Vector3::new(0.268, 0.0, 0.0), 1.0, Vector3::y());
    let mut active = ctl.activate(&planar_input(), sp).expect("activates");
    let out = active.tick(&planar_input());
    assert_eq!(out.report.status, SolveStatus::Converged);
    let tcp_velocity = active.kinematics().jacobian.fixed_rows::<3>(0) * out.omega;
    let expected = -settings.k * 1.0 / settings.stiffness;
    assert!((tcp_velocity.y - expected).abs() < 1e-8, "normal speed {} vs {expected}", tcp_velocity.y);
}

#[test]
fn a_large_force_set_point_approaches_no_faster_than_max_normal_speed() {
    // 100 N would ask for k·f/kf = 0.8 m/s towards the surface; the approach policy caps it.
    let settings = converging_settings();
    assert!(settings.k * 100.0 / settings.stiffness > 5.0 * settings.max_normal_speed);
    let ctl = planar_controller(settings);
    let sp = Setpoint::hold(Vector3::new(0.268, 0.0, 0.0), 100.0, Vector3::y());
    let mut active = ctl.activate(&planar_input(), sp).expect("activates");
    active.tick(&planar_input());
    // The task row asks for exactly the bound along the normal (towards the surface).
    let asked = active.problem().task_rate[1];
    assert!((asked + settings.max_normal_speed).abs() < 1e-12, "normal rate asked {asked}");
}

#[test]
fn first_tick_after_activation_or_reset_converges_then_ticks_keep_their_budget() {
    let settings = paper();
    assert!(settings.cold_start_iterations > settings.max_iterations);
    let ctl = planar_controller(settings);
    let sp = Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::y());
    let mut active = ctl.activate(&planar_input(), sp).expect("activates");
    let first = active.tick(&planar_input());
    assert_eq!(first.report.status, SolveStatus::Converged, "{:?}", first.report);
    assert!(first.report.iterations > settings.max_iterations, "{:?}", first.report);
    // The same state again: warm, within the ordinary budget, and the same answer.
    let second = active.tick(&planar_input());
    assert!(second.report.iterations <= settings.max_iterations, "{:?}", second.report);
    assert!((second.omega - first.omega).amax() < 1e-6);
    // A non-finite tick clears the warm start; the next tick is cold again.
    let mut bad = planar_input();
    bad.q[0] = f64::NAN;
    active.tick(&bad);
    let after_reset = active.tick(&planar_input());
    assert_eq!(after_reset.report.status, SolveStatus::Converged, "{:?}", after_reset.report);
    assert!((after_reset.omega - first.omega).amax() < 1e-6);
}

#[test]
fn noopt_has_zero_cost_and_rnn_does_not() {
    for (variant, zero) in [(Variant::Noopt, true), (Variant::Rnn, false)] {
        let ctl = planar_controller(ControllerSettings { variant, ..ControllerSettings::default() });
        let sp = Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::y());
        let mut active = ctl.activate(&planar_input(), sp).expect("activates");
        active.tick(&planar_input());
        assert_eq!(active.problem().cost == JointVector::zeros(), zero, "{variant:?}");
    }
}

#[test]
fn jmpi_meets_the_task_rows_exactly_and_ignores_the_box() {
    let ctl = planar_controller(ControllerSettings { variant: Variant::Jmpi, ..ControllerSettings::default() });
    let sp = Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::y());
    let mut active = ctl.activate(&planar_input(), sp).expect("activates");
    let out = active.tick(&planar_input());
    let p = active.problem();
    assert!((p.task_jacobian * out.omega - p.task_rate).amax() < 1e-9);
    // The paper's start asks for more than 2 rad/s of one joint: JMPI does not clip it.
    assert!(out.omega.amax() > 2.0, "{:?}", out.omega);
}

/// Runs the planar arm along a line at 1 kHz for `ticks`, the states `delay` periods late;
/// `measured` reports a servo with a 5 ms lag instead of its set-point. Returns the
/// controller and the largest distance between the tool (at the set-point now) and the
/// path over the last half.
fn run_delayed(
    delay: usize,
    measured: bool,
    ticks: usize,
) -> (tactus_core::control::controller::ActiveController, f64) {
    let settings = ControllerSettings { period: 0.001, ..ControllerSettings::default() };
    let input = planar_input();
    let start = {
        let mut ws = tactus_core::robot::kinematics::KinematicsWorkspace::new();
        ws.compute_pose_and_jacobian(planar_controller(settings).model(), &input.q);
        ws.tcp_position()
    };
    let to = start + Vector3::new(0.0, 0.05, 0.0);
    let sp = Setpoint {
        path: tactus_core::control::setpoint::Path::Line { from: start.into(), to: to.into(), duration: 2.0 },
        ..Setpoint::hold(start, 0.0, Vector3::x())
    };
    let mut active = planar_controller(settings).activate(&input, sp).expect("activates");
    let (mut q_set, mut q_lagging) = (input.q, input.q);
    let mut reported = vec![input.q; delay + 1];
    let mut worst: f64 = 0.0;
    for k in 0..ticks {
        let seen = reported[0];
        let out = active.tick(&TickInput { time: k as f64 * 0.001, q: seen, force: Vector3::zeros() });
        q_set += out.omega * 0.001;
        q_lagging += (q_set - q_lagging) * (0.001 / 0.005);
        reported.remove(0);
        reported.push(if measured { q_lagging } else { q_set });
        if k > ticks / 2 {
            let mut ws = tactus_core::robot::kinematics::KinematicsWorkspace::new();
            ws.compute_pose_and_jacobian(active.model(), &q_set);
            let target = sp.sample((k + 1) as f64 * 0.001).position;
            worst = worst.max((ws.tcp_position() - target).norm());
        }
    }
    (active, worst)
}

#[test]
fn a_state_some_periods_late_is_recognised_and_the_tool_keeps_its_path() {
    let (_, on_time) = run_delayed(0, false, 1500);
    for delay in 0..=3 {
        let (active, worst) = run_delayed(delay, false, 1500);
        assert_eq!(active.state_delay(), delay);
        assert!(worst <= on_time + 1e-6, "delay {delay}: {worst} m off the path (on time {on_time} m)");
    }
    // Measured angles lag their set-point and never match a command exactly: no delay.
    let (active, _) = run_delayed(2, true, 1500);
    assert_eq!(active.state_delay(), 0);
}

#[test]
fn with_the_servos_stiffness_known_a_planar_arm_touches_at_its_bound() {
    // A guarded press from inside the margin: the first tick asks the touch's speed along
    // the normal. With the servos' stiffness known it is the speed whose overtravel in 1.5
    // periods peaks at 1.5·Fd on the stiffest push-back the servos allow, computed here on
    // the arm's plane alone (the planar arm's J_p has no z row: a 3×3 inverse is singular,
    // and the bound was lost).
    let (fd, ks) = (5.0, 2e4);
    // Without the step feed-forward the normal row asks the contact machine's speed alone
    // (with it, the found command's curvature is taken off the row too).
    let defaults = ControllerSettings::default();
    let settings = ControllerSettings { servo_stiffness: ks, step_feedforward: false, ..defaults };
    let ctl = planar_controller(settings);
    let input = planar_input();
    let mut ws = tactus_core::KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(ctl.model(), &input.q);
    let mut sp = Setpoint::hold(ws.tcp_position(), fd, Vector3::y());
    sp.surface_margin = Some(0.01);
    let mut active = ctl.activate(&input, sp).expect("activates");
    active.tick(&input);
    let asked = active.problem().task_rate[1];
    let plane = ws.jacobian.fixed_rows::<2>(0).into_owned();
    let stiffness = (plane * plane.transpose() / ks).try_inverse().expect("the plane's compliance")[(1, 1)];
    let c = &settings;
    let threshold = c.contact_force.min(0.5 * fd);
    let bound = (2.0 * fd - threshold) / (stiffness * 1.5 * settings.period);
    // At 100 Hz the bound may go up to 16 × contact_speed.
    assert_eq!(settings.period, 0.01);
    assert!(bound > c.contact_speed && bound < 16.0 * c.contact_speed, "the case tests the bound: {bound}");
    assert!((asked + bound).abs() < 1e-9, "normal rate asked {asked}, bound {bound}");
}
