//! What the daemon's controller does after the network's steps, on random states of both
//! arms: the polish makes the task rows exact without breaking a constraint, the
//! self-motion bound slows only the null-space part, the step feed-forward removes the
//! second-order motion of a held command. Judged against the QP's own rows and the arm's
//! forward kinematics, not against the code's own bookkeeping.

mod common;

use nalgebra::Vector3;
use tactus_core::control::controller::{Controller, ControllerSettings, TickInput};
use tactus_core::control::network::{self, Integrator, NetworkState, Polish, SolveSettings, TickProblem};
use tactus_core::control::robot::RobotConfig;
use tactus_core::control::setpoint::{Path, Setpoint};
use tactus_core::robot::TaskSpace;
use tactus_core::{JointVector, KinematicsWorkspace};

use common::{robot, Rng};

/// A random state of `robot`: angles inside the limits, a press along a random normal near
/// the TCP with a tangential velocity, as the daemon poses it.
fn random_problem(robot: &RobotConfig, rng: &mut Rng) -> (TickProblem, Vector3<f64>) {
    let n = robot.model.dof();
    let planar = robot.task == TaskSpace::Planar;
    let mut q = JointVector::zeros();
    for i in 0..n {
        q[i] = rng.range(-1.8, 1.8);
    }
    let normal =
        if planar { Vector3::new(rng.range(-1.0, 1.0), 1.0, 0.0) } else { Vector3::new(0.1, -0.2, 1.0) }.normalize();
    let settings = common::paper_settings();
    let ctl = Controller::configure(robot, settings);
    let input = TickInput { time: 0.0, q, force: -normal * rng.range(0.0, 8.0) };
    let mut active = ctl.activate(&input, Setpoint::hold(Vector3::zeros(), 1.0, normal)).expect("activates");
    let tcp = active.kinematics().tcp_position();
    let along = if planar { Vector3::new(1.0, -normal.x / normal.y, 0.0) } else { Vector3::new(1.0, 0.5, 0.0) };
    let along = (along - normal * normal.dot(&along)).normalize();
    let sp = Setpoint {
        path: Path::Line { from: tcp.into(), to: (tcp + along * rng.range(0.01, 0.1)).into(), duration: 1.0 },
        normal: normal.into(),
        ..Setpoint::hold(tcp, rng.range(1.0, 8.0), normal)
    };
    sp.validate(robot.task).expect("valid set-point");
    active.set_setpoint(sp);
    active.tick(&TickInput { time: 0.3, ..input });
    (*active.problem(), normal)
}

/// The network stopped after `steps` (warm start from zero): a command with row error left.
fn early(problem: &TickProblem, steps: u32) -> JointVector {
    let mut state = NetworkState::new();
    let settings =
        SolveSettings { integrator: Integrator::Extragradient, max_iterations: steps, tolerance: 0.0, dual_bound: 1e3 };
    network::solve(problem, &mut state, &settings);
    state.omega
}

fn row_error(p: &TickProblem, omega: &JointVector) -> f64 {
    (p.task_jacobian * omega - p.task_rate).rows(0, p.task_rows).amax()
}

#[test]
fn the_polish_makes_the_rows_exact_where_the_box_allows_and_never_breaks_a_constraint_further() {
    for (name, seed) in [("planar4.toml", 1u64), ("iiwa7.toml", 2)] {
        let robot = robot(name);
        let mut rng = Rng(seed);
        let (mut exact, mut applied) = (0, 0);
        for _ in 0..200 {
            let (p, normal) = random_problem(&robot, &mut rng);
            let start = early(&p, 3);
            let mut omega = start;
            let outcome = network::polish(&p, &mut omega, &normal, 1e-9);
            let (before, after) = (row_error(&p, &start), row_error(&p, &omega));
            assert!(p.inequality_violation(&omega) <= p.inequality_violation(&start) + 1e-12, "{name}: {outcome:?}");
            match outcome {
                Polish::Applied => {
                    applied += 1;
                    // Exact to the factorisation's ridge (1e-12 of the rows' scale): 1e-7 m/s.
                    exact += (after <= 1e-7) as usize;
                }
                Polish::Refused => assert_eq!(omega, start, "{name}: a refused polish changes nothing"),
                Polish::NotNeeded => assert!(before <= 1e-9, "{name}"),
            }
        }
        // Three network steps leave mm/s of row error; the polish removes it on most states
        // (the rest have joints held at their bound and too few free ones for every row).
        assert!(applied >= 150 && exact >= 120, "{name}: applied {applied}, exact {exact} of 200");
    }
}

#[test]
fn where_rows_must_give_the_polish_gives_along_the_surface_before_along_the_normal() {
    // All but three of the iiwa's joints held: six rows cannot all be met. Against the
    // unweighted least-squares correction over the same three joints (solved here
    // independently), the polish leaves less error along the normal.
    let robot = robot("iiwa7.toml");
    let mut rng = Rng(7);
    let (mut compared, mut lower) = (0, 0);
    for _ in 0..100 {
        let (mut p, normal) = random_problem(&robot, &mut rng);
        let start = early(&p, 3);
        for i in 3..robot.model.dof() {
            p.omega_min[i] = start[i];
            p.omega_max[i] = start[i];
        }
        for i in 0..3 {
            p.omega_min[i] = -1e3;
            p.omega_max[i] = 1e3;
        }
        p.torque_lower = JointVector::from_element(1e9);
        p.torque_upper = JointVector::from_element(1e9);
        let mut omega = start;
        if network::polish(&p, &mut omega, &normal, 1e-9) != Polish::Applied {
            continue;
        }
        let a = p.task_jacobian.fixed_columns::<3>(0).into_owned();
        let b = p.task_rate - p.task_jacobian * start;
        let step = a.svd(true, true).solve(&b, 1e-12).expect("least squares");
        let mut plain = start;
        plain.rows_mut(0, 3).copy_from(&step);
        let along = |w: &JointVector| {
            let r = p.task_jacobian * w - p.task_rate;
            normal.dot(&Vector3::new(r[0], r[1], r[2])).abs()
        };
        if along(&plain) > 1e-6 {
            compared += 1;
            assert!(along(&omega) <= along(&plain) + 1e-12, "normal {} vs unweighted {}", along(&omega), along(&plain));
            lower += (along(&omega) <= 0.2 * along(&plain)) as usize;
        }
    }
    assert!(compared >= 50 && lower >= compared / 2, "{lower} of {compared} states at a fifth of the unweighted error");
}

#[test]
fn the_self_motion_bound_slows_the_null_space_only() {
    for (name, seed) in [("planar4.toml", 3u64), ("iiwa7.toml", 4)] {
        let robot = robot(name);
        let mut rng = Rng(seed);
        let mut slowed = 0;
        for _ in 0..200 {
            let (p, _) = random_problem(&robot, &mut rng);
            let start = early(&p, 200);
            let mut omega = start;
            let s = network::bound_self_motion(&p, &mut omega, 0.05);
            // The task rows are exactly where they were.
            let moved = (p.task_jacobian * (omega - start)).amax();
            assert!(moved <= 1e-8, "{name}: the bound moved the task by {moved}");
            assert!(p.inequality_violation(&omega) <= p.inequality_violation(&start) + 1e-12, "{name}");
            assert!((0.0..=1.0).contains(&s), "{name}: {s}");
            if s < 1.0 {
                slowed += 1;
                assert!((omega - start).norm() > 0.0, "{name}");
            }
        }
        assert!(slowed >= 20, "{name}: the bound acted on only {slowed} of 200 states");
    }
}

#[test]
fn the_look_ahead_pose_is_the_workspaces_own() {
    for name in ["planar4.toml", "iiwa7.toml"] {
        let robot = robot(name);
        let mut rng = Rng(9);
        let mut ws = KinematicsWorkspace::new();
        for _ in 0..50 {
            let mut q = JointVector::zeros();
            for i in 0..robot.model.dof() {
                q[i] = rng.range(-2.0, 2.0);
            }
            ws.compute_pose_and_jacobian(&robot.model, &q);
            let p = KinematicsWorkspace::tcp_position_at(&robot.model, &q);
            assert!((p - ws.tcp_position()).norm() <= 1e-14, "{name}");
        }
    }
}

/// The iiwa at the paper's start, 0.25 s into a run, no force.
fn paper_start() -> (JointVector, TickInput) {
    let mut q = JointVector::zeros();
    q.rows_mut(0, 7).copy_from_slice(&[-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909]);
    (q, TickInput { time: 0.25, q, force: Vector3::zeros() })
}

/// A controller activated at `input` on a 7 cm line along the table from its TCP in 0.5 s.
fn sliding_from(
    robot: &RobotConfig,
    settings: ControllerSettings,
    input: &TickInput,
) -> tactus_core::control::controller::ActiveController {
    let mut active = Controller::configure(robot, settings)
        .activate(input, Setpoint::hold(Vector3::zeros(), 0.0, Vector3::z()))
        .expect("activates");
    let tcp = active.kinematics().tcp_position();
    let sp = Setpoint {
        path: Path::Line { from: tcp.into(), to: (tcp + Vector3::new(0.05, 0.05, 0.0)).into(), duration: 0.5 },
        ..Setpoint::hold(tcp, 0.0, Vector3::z())
    };
    active.set_setpoint(sp);
    active
}

#[test]
fn the_step_feed_forward_puts_the_held_command_on_the_rows_to_second_order() {
    // Two ticks at the same state with the last command held: with the feed-forward the
    // second tick's rows ask the first-order motion less exactly the curvature a period of
    // that command makes, which forward kinematics measures independently.
    let robot = robot("iiwa7.toml");
    let plain = ControllerSettings { step_feedforward: false, ..common::paper_settings() };
    let fed = ControllerSettings { step_feedforward: true, ..plain };
    let (q, input) = paper_start();
    let mut rates = Vec::new();
    for settings in [plain, fed] {
        let mut active = sliding_from(&robot, settings, &input);
        let first = active.tick(&input);
        active.tick(&input);
        rates.push((first.omega, active.problem().task_rate));
    }
    let (omega, plain_rate) = rates[0];
    let (_, fed_rate) = rates[1];
    let t = plain.period;
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(&robot.model, &q);
    let moved = KinematicsWorkspace::tcp_position_at(&robot.model, &(q + omega * t)) - ws.tcp_position();
    let curvature = (moved - ws.jacobian.fixed_rows::<3>(0) * omega * t) / t;
    assert!(curvature.norm() > 1e-6, "the command bends the path: {curvature}");
    for r in 0..3 {
        let taken = plain_rate[r] - fed_rate[r];
        assert!((taken - curvature[r]).abs() <= 1e-12, "row {r}: took {taken}, curvature {}", curvature[r]);
    }
}

#[test]
fn the_step_feed_forward_is_of_the_command_the_tick_found_not_only_of_the_last() {
    // The first tick after activation follows no command (the last is zero, no curvature to
    // take off), so the rows ask the first-order motion alone; the tick then redoes the
    // feed-forward for the command it found. Forward kinematics over a period of that
    // command meets the rows' target (the plain controller's rows at the same tick) where
    // the plain command misses it by its own curvature.
    let robot = robot("iiwa7.toml");
    let plain = ControllerSettings { step_feedforward: false, polish: true, ..common::paper_settings() };
    let fed = ControllerSettings { step_feedforward: true, ..plain };
    let (q, input) = paper_start();
    let mut runs = Vec::new();
    for settings in [plain, fed] {
        let mut active = sliding_from(&robot, settings, &input);
        let out = active.tick(&input);
        runs.push((out.omega, active.problem().task_rate));
    }
    let target = runs[0].1;
    let t = plain.period;
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(&robot.model, &q);
    let true_rate = |omega: &JointVector| {
        (KinematicsWorkspace::tcp_position_at(&robot.model, &(q + omega * t)) - ws.tcp_position()) / t
    };
    // Largest miss of a true rate against the rows from `first` on.
    let miss =
        |rate: Vector3<f64>, first: usize| (0..3).map(|r| (rate[r] - target[first + r]).abs()).fold(0.0, f64::max);
    let (plain_miss, fed_miss) = (miss(true_rate(&runs[0].0), 0), miss(true_rate(&runs[1].0), 0));
    println!("position rows: plain command misses by {plain_miss:e} m/s, refined by {fed_miss:e}");
    assert!(plain_miss > 1e-5, "the plain command's curvature: {plain_miss} m/s");
    assert!(fed_miss <= 1e-6, "the refined command's own period meets the rows: {fed_miss} m/s (plain {plain_miss})");
    // The orientation rows likewise: the rotation over the period (forward kinematics)
    // against the rows' angular rate, to the angular drift's third-order rest.
    let turn = |omega: &JointVector| common::turn_rate(&robot.model, &q, omega, t);
    let (plain_miss, fed_miss) = (miss(turn(&runs[0].0), 3), miss(turn(&runs[1].0), 3));
    println!("orientation rows: plain command misses by {plain_miss:e} rad/s, refined by {fed_miss:e}");
    assert!(plain_miss > 5e-5, "the plain command's turn: {plain_miss} rad/s");
    assert!(fed_miss <= 0.02 * plain_miss, "the refined command's turn: {fed_miss} rad/s (plain {plain_miss})");
}
