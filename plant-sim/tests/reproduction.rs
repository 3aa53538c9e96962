//! The reproduction's physics (not the paper's exact figures), run in-process.

use std::path::PathBuf;
use std::sync::OnceLock;
use tactus_core::control::controller::Variant;
use tactus_core::control::setpoint::ForceProfile;
use tactus_core::KinematicsWorkspace;
use tactus_plant::scenario::{run, Metrics, Scenario};

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios").join(format!("{name}.toml"));
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Every scenario × controller, run once for all tests of this file.
fn all() -> &'static Vec<Metrics> {
    static RUNS: OnceLock<Vec<Metrics>> = OnceLock::new();
    RUNS.get_or_init(|| {
        let mut out = vec![];
        for name in ["planar-point", "planar-line", "planar-arc", "iiwa-point", "iiwa-circle"] {
            let s = scenario(name);
            for &v in &s.controllers {
                out.push(run(&s, v).unwrap_or_else(|e| panic!("{name} {v:?}: {e}")).metrics);
            }
        }
        out
    })
}

fn metrics(name: &str, v: Variant) -> &'static Metrics {
    all().iter().find(|m| m.scenario == name && m.controller == v).unwrap_or_else(|| panic!("no run {name} {v:?}"))
}

fn reduction(name: &str) -> f64 {
    1.0 - metrics(name, Variant::Rnn).j_tau / metrics(name, Variant::Noopt).j_tau
}

#[test]
fn the_network_breaks_no_limit_in_any_scenario() {
    for m in all().iter().filter(|m| m.controller == Variant::Rnn) {
        assert_eq!(m.limit_violations, 0, "{}: {:?}", m.scenario, m.worst_violation);
    }
}

#[test]
fn planar_point_touches_down_in_time_and_settles_at_lower_torque() {
    let rnn = metrics("planar-point", Variant::Rnn);
    let noopt = metrics("planar-point", Variant::Noopt);
    let touch = rnn.touch_s.expect("touches the surface");
    assert!((0.4..=0.7).contains(&touch), "touch-down at {touch} s");
    assert!(rnn.tau_final <= 3.85, "rnn settles at {}", rnn.tau_final);
    assert!(noopt.tau_final >= 4.2, "noopt settles at {}", noopt.tau_final);
    assert!(rnn.max_pos_err_m < 1e-4 && rnn.max_force_err_n < 0.1, "{rnn:?}");
}

#[test]
fn iiwa_point_lowers_torque_from_the_start_posture() {
    let rnn = metrics("iiwa-point", Variant::Rnn);
    let noopt = metrics("iiwa-point", Variant::Noopt);
    assert!((noopt.tau_final - 3.19).abs() < 0.05, "noopt holds the start posture: {}", noopt.tau_final);
    assert!(rnn.tau_final <= 2.9, "rnn ends at {}", rnn.tau_final);
}

#[test]
fn optimisation_lowers_j_tau_by_ten_percent_or_more() {
    for name in ["planar-point", "planar-line", "iiwa-point", "iiwa-circle"] {
        let r = reduction(name);
        assert!(r >= 0.10, "{name}: Jτ lowered by only {:.1}%", 100.0 * r);
    }
}

#[test]
fn iiwa_circle_tracks_position_force_and_orientation_after_settling() {
    let m = metrics("iiwa-circle", Variant::Rnn);
    assert!(m.max_pos_err_m <= 1e-3, "{}", m.max_pos_err_m);
    assert!(m.max_force_err_n <= 1.0, "{}", m.max_force_err_n);
    assert!(m.max_ori_err_rad.expect("spatial") <= 2e-3, "{:?}", m.max_ori_err_rad);
}

#[test]
fn iiwa_circle_start_stays_on_its_path_while_the_posture_swings() {
    // From 0.3 s after the start (the force settled), through the posture swing of the first
    // second that the paper's network alone pays for with 2.0 mm, 4.1 mrad and 1.3 N.
    let s = scenario("iiwa-circle");
    let r = run(&s, Variant::Rnn).expect("runs");
    let from = r.trace.iter().filter(|x| x.t >= 0.3);
    let worst = from.fold((0.0f64, 0.0f64, 0.0f64), |(p, o, f), x| {
        (p.max(x.true_pos_err), o.max(x.ori_err), f.max((x.true_pressing_force - x.target_force).abs()))
    });
    assert!(worst.0 <= 1e-3 && worst.1 <= 2e-3 && worst.2 <= 1.0, "position m, orientation rad, force N: {worst:?}");
    // The same run with the paper's network alone breaks those bounds: the test sees the swing.
    let mut paper = s.clone();
    paper.controller.polish = false;
    paper.controller.step_feedforward = false;
    paper.controller.max_self_motion_rate = 0.0;
    let r = run(&paper, Variant::Rnn).expect("runs");
    let swing = r.trace.iter().filter(|x| x.t >= 0.3).map(|x| x.true_pos_err).fold(0.0, f64::max);
    assert!(swing > 1e-3, "the paper's network left its path by only {swing} m");
}

#[test]
fn runs_are_deterministic() {
    let s = scenario("iiwa-point");
    let a = run(&s, Variant::Rnn).expect("runs");
    let b = run(&s, Variant::Rnn).expect("runs");
    assert_eq!(a.trace.len(), b.trace.len());
    for (x, y) in a.trace.iter().zip(&b.trace) {
        assert_eq!(x.q, y.q);
        assert_eq!(x.omega, y.omega);
    }
}

/// Largest speed of the TCP along the surface normal (+y) before the first contact, m/s.
fn approach_speed(s: &Scenario) -> f64 {
    let out = run(s, Variant::Rnn).expect("runs");
    let mut ws = KinematicsWorkspace::new();
    let mut fastest = 0.0f64;
    for sample in out.trace.iter().take_while(|x| x.true_force.norm() == 0.0) {
        ws.compute_pose_and_jacobian(&s.robot.model, &sample.q);
        let v = ws.jacobian.fixed_rows::<3>(0) * sample.omega;
        fastest = fastest.max(-v.y);
    }
    fastest
}

#[test]
fn touch_down_speed_is_bounded_whatever_the_force_set_point() {
    // 25 N on the planar floor asks for k·f/kf = 0.2 m/s before contact.
    let mut s = scenario("planar-point");
    s.setpoint.force = ForceProfile::Constant { newtons: 25.0 };
    s.duration = 1.0;
    let bound = s.controller.max_normal_speed;
    let bounded = approach_speed(&s);
    // The bound is on the commanded normal rate; the network, at its step budget, tracks
    // the task rows to within a few hundredths of a metre per second while the joints slew.
    assert!(bounded <= 1.25 * bound, "approached at {bounded} m/s, bound {bound}");
    assert!(bounded >= 0.9 * bound, "the bound, not something else, sets the speed: {bounded}");
    s.controller.max_normal_speed = 1.0;
    let unbounded = approach_speed(&s);
    assert!(unbounded > 0.15, "without the bound the force law approaches at {unbounded} m/s");
}

#[test]
fn the_command_guard_never_touches_the_networks_commands_but_holds_jmpi_at_the_limit() {
    // The reproduction runs the daemon's tick, guard included.
    for name in ["planar-point", "planar-line", "planar-arc", "iiwa-point", "iiwa-circle"] {
        let m = metrics(name, Variant::Rnn);
        assert_eq!(m.guard_interventions, 0, "{name}: the guard changed a network command");
    }
    // JMPI ignores the box and would break joint 4's angle in the arc (by 0.50 rad before
    // the guard was in the reproduction's loop): the guard cuts its commands at the limit.
    let jmpi = metrics("planar-arc", Variant::Jmpi);
    assert!(jmpi.guard_interventions > 0, "{jmpi:?}");
    assert_eq!(jmpi.limit_violations, 0, "the guard kept JMPI inside the range: {:?}", jmpi.worst_violation);
}

#[test]
fn a_nan_figure_fails_the_run_by_name() {
    let mut m = metrics("planar-point", Variant::Rnn).clone();
    assert_eq!(m.first_nan(), None, "the paper's run has no NaN figure");
    m.max_true_force_err_n = f64::NAN;
    assert_eq!(m.first_nan(), Some("max_true_force_err_n"));
}

#[test]
fn every_paper_scenario_tracks_on_95_percent_of_its_ticks_and_is_judged_by_the_true_force() {
    for s in ["planar-point", "planar-line", "planar-arc", "iiwa-point", "iiwa-circle"] {
        let m = metrics(s, Variant::Rnn);
        let ticks = (m.tracking_ticks + m.saturated_ticks + m.unconverged_ticks + m.infeasible_ticks) as f64;
        assert!(m.tracking_ticks as f64 >= 0.95 * ticks, "{s}: {} of {ticks} ticks tracking", m.tracking_ticks);
        assert_eq!((m.infeasible_ticks, m.reflexes), (0, 0), "{s}");
        // A perfect sensor: the true and the measured force error agree.
        assert!((m.max_true_force_err_n - m.max_force_err_n).abs() < 1e-9, "{s}: {m:?}");
        assert!(m.touch_to_settle_s.is_some_and(|t| t < 1.5), "{s}: {m:?}");
        assert_eq!(m.contact_losses, 0, "{s}");
    }
}
