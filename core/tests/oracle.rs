//! The converged network against an independent QP solver (Clarabel) on random states:
//! same optimal objective, every constraint met. Plus infeasible states, which must give a
//! bounded, finite answer inside the rate box and say so.

mod common;

use common::qp_oracle;
use nalgebra::{Rotation3, Vector3};
use tactus_core::control::controller::{ActiveController, Controller, ControllerSettings, TickInput};
use tactus_core::control::network::{self, Integrator, NetworkState, SolveSettings, SolveStatus, TickProblem};
use tactus_core::control::robot::RobotConfig;
use tactus_core::control::setpoint::{ForceProfile, Path, Setpoint};
use tactus_core::robot::TaskSpace;
use tactus_core::JointVector;

use common::Rng;

/// A random controller state: angles within the limits (some on a bound), a measured
/// force, a set-point near the TCP with a force ramp or sine, an orientation error.
fn random_problem(robot: &RobotConfig, settings: ControllerSettings, rng: &mut Rng) -> (ActiveController, TickProblem) {
    let n = robot.model.dof();
    let planar = robot.task == TaskSpace::Planar;
    let mut q = JointVector::zeros();
    for i in 0..n {
        q[i] = match (rng.next() * 10.0) as u32 {
            0 => robot.limits.position_max[i],
            1 => robot.limits.position_min[i] + 1e-3,
            _ => rng.range(-1.9, 1.9),
        };
    }
    let normal = rng.unit(planar);
    let force = -normal * rng.range(0.0, 12.0);
    let ctl = Controller::configure(robot, settings);
    let mut input = TickInput { time: rng.range(0.0, 5.0), q, force };
    let mut active = ctl.activate(&input, Setpoint::hold(Vector3::zeros(), 1.0, normal)).expect("activates");
    let tcp = active.kinematics().tcp_position();
    let mut offset = rng.unit(planar) * rng.range(0.0, 0.05);
    if planar {
        offset.z = 0.0;
    }
    let force_profile = if rng.next() < 0.5 {
        ForceProfile::Ramp { from: rng.range(0.0, 10.0), to: rng.range(0.0, 10.0), duration: rng.range(0.5, 5.0) }
    } else {
        ForceProfile::Sine { mean: 6.0, amplitude: rng.range(0.0, 5.0), omega: rng.range(0.0, 3.0), phase: 0.0 }
    };
    let sp = Setpoint {
        path: Path::Hold { point: (tcp + offset).into() },
        force: force_profile,
        normal: normal.into(),
        start_time: 0.0,
        force_start_time: None,
        surface_margin: None,
    };
    sp.validate(robot.task).expect("valid set-point");
    active.set_setpoint(sp);
    if !planar {
        let wobble = Rotation3::from_scaled_axis(rng.unit(false) * rng.range(0.0, 0.05));
        active.set_orientation_reference(wobble * active.kinematics().tcp.rotation);
    }
    input.time = rng.range(0.0, 5.0);
    active.tick(&input);
    let problem = *active.problem();
    (active, problem)
}

fn converge(problem: &TickProblem, max_iterations: u32) -> (NetworkState, network::SolveReport) {
    let mut state = NetworkState::new();
    let settings =
        SolveSettings { integrator: Integrator::Extragradient, max_iterations, tolerance: 1e-11, dual_bound: 1e6 };
    let report = network::solve(problem, &mut state, &settings);
    (state, report)
}

struct Tally {
    compared: usize,
    /// States Clarabel proved infeasible: there the network must not claim convergence
    /// and must keep its command in the rate box (checked, counted).
    infeasible: usize,
    /// States Clarabel could not decide (numerical trouble): skipped, counted and bounded,
    /// so the comparison cannot quietly run on a few easy states.
    skipped: usize,
    torque_active: usize,
    worst_objective: f64,
    worst_violation: f64,
}

/// Solves `problem` both ways and asserts equal objectives (1e-6 relative) and
/// feasibility (1e-7). Returns false when Clarabel finds the problem infeasible.
fn compare(problem: &TickProblem, tally: &mut Tally, max_iterations: u32, label: &str) -> bool {
    let oracle = qp_oracle::solve(problem);
    if oracle.status != clarabel::solver::SolverStatus::Solved {
        if std::env::var("ORACLE_DEBUG").is_ok() {
            eprintln!("{label}: oracle {:?}", oracle.status);
        }
        if oracle.status == clarabel::solver::SolverStatus::PrimalInfeasible {
            tally.infeasible += 1;
            let (state, report) = converge(problem, max_iterations.min(20_000));
            assert_ne!(
                report.status,
                SolveStatus::Converged,
                "{label}: converged on a problem Clarabel proves infeasible"
            );
            for i in 0..problem.joints {
                let w = state.omega[i];
                assert!(w.is_finite(), "{label}: non-finite command on an infeasible problem");
                if !problem.box_empty {
                    assert!(
                        w >= problem.omega_min[i] - 1e-9 && w <= problem.omega_max[i] + 1e-9,
                        "{label}: joint {i} rate {w} outside its box on an infeasible problem"
                    );
                }
            }
        } else {
            tally.skipped += 1;
        }
        return false;
    }
    let (state, report) = converge(problem, max_iterations);
    assert_eq!(report.status, SolveStatus::Converged, "{label}: network did not converge: {report:?}");
    let f_net = problem.objective(&state.omega);
    let f_orc = problem.objective(&oracle.omega);
    let rel = (f_net - f_orc).abs() / f_orc.abs().max(1.0);
    let viol = problem.max_violation(&state.omega);
    assert!(rel <= 1e-6, "{label}: objective {f_net} vs oracle {f_orc} (rel {rel:.2e})");
    assert!(viol <= 1e-7, "{label}: network violates a constraint by {viol:.2e}");
    tally.compared += 1;
    tally.worst_objective = tally.worst_objective.max(rel);
    tally.worst_violation = tally.worst_violation.max(viol);
    let active_row = (0..problem.joints).any(|i| {
        problem.torque_rows.row(i).norm() > 0.0
            && (oracle.torque_slack_upper[i] < 1e-7 || oracle.torque_slack_lower[i] < 1e-7)
    });
    if active_row {
        tally.torque_active += 1;
    }
    true
}

fn robot(name: &str) -> RobotConfig {
    common::robot(name)
}

fn run_random(name: &str, seed: u64, wanted: usize, mu: f64, max_iterations: u32) -> Tally {
    let robot = robot(name);
    let settings = ControllerSettings { mu, ..common::paper_settings() };
    let mut rng = Rng(seed);
    let mut tally =
        Tally { compared: 0, infeasible: 0, skipped: 0, torque_active: 0, worst_objective: 0.0, worst_violation: 0.0 };
    let mut attempts = 0;
    while tally.compared < wanted {
        attempts += 1;
        assert!(attempts < wanted * 10, "{name}: too many infeasible random states ({attempts} tried)");
        let (_, problem) = random_problem(&robot, settings, &mut rng);
        compare(&problem, &mut tally, max_iterations, &format!("{name} state {attempts}"));
    }
    eprintln!(
        "{name} mu={mu}: {} states ({attempts} drawn; {} infeasible, checked; {} undecided by Clarabel), worst objective gap {:.1e}, worst violation {:.1e}, {} with a torque row active",
        tally.compared, tally.infeasible, tally.skipped, tally.worst_objective, tally.worst_violation, tally.torque_active
    );
    assert!(
        tally.skipped <= (attempts / 20).max(2),
        "{name}: {} of {attempts} states undecided by the oracle",
        tally.skipped
    );
    tally
}

#[test]
fn converged_network_matches_oracle_on_200_random_planar4_states() {
    run_random("planar4.toml", 1, 200, ControllerSettings::default().mu, 2_000_000);
}

#[test]
fn converged_network_matches_oracle_on_200_random_iiwa7_states() {
    run_random("iiwa7.toml", 2, 200, ControllerSettings::default().mu, 2_000_000);
}

#[test]
fn paper_network_mu_zero_matches_oracle_on_a_smaller_set() {
    run_random("planar4.toml", 3, 10, 0.0, 5_000_000);
    run_random("iiwa7.toml", 4, 10, 0.0, 5_000_000);
}

/// Tightens the torque limit of the joint whose torque rate the unconstrained optimum
/// uses most, so the torque-rate row must be active at the new optimum.
fn torque_active_states(name: &str, seed: u64, wanted: usize) {
    let base = robot(name);
    let settings = common::paper_settings();
    let mut rng = Rng(seed);
    let mut tally =
        Tally { compared: 0, infeasible: 0, skipped: 0, torque_active: 0, worst_objective: 0.0, worst_violation: 0.0 };
    let mut attempts = 0;
    while tally.torque_active < wanted {
        attempts += 1;
        assert!(attempts < wanted * 20, "{name}: could not build {wanted} torque-active states in {attempts}");
        let (active, problem) = random_problem(&base, settings, &mut rng);
        let oracle = qp_oracle::solve(&problem);
        if oracle.status != clarabel::solver::SolverStatus::Solved {
            continue;
        }
        // Torque rate the free optimum asks of each joint, N·m/s: H ω* + J_pᵀḞd.
        let hw = problem.torque_rows * oracle.omega;
        let Some(i) = (0..problem.joints)
            .filter(|&i| problem.torque_rows.row(i).norm() > 0.0)
            .max_by(|&a, &b| hw[a].abs().total_cmp(&hw[b].abs()))
        else {
            continue;
        };
        if hw[i].abs() < 1e-3 {
            continue;
        }
        // Re-pose the same state with a torque limit that allows only half that rate.
        let mut tight = problem;
        if hw[i] > 0.0 {
            tight.torque_upper[i] = 0.5 * hw[i];
        } else {
            tight.torque_lower[i] = -0.5 * hw[i];
        }
        let before = tally.torque_active;
        if compare(&tight, &mut tally, 2_000_000, &format!("{name} torque-active state {attempts}")) {
            // Halving the rate the free optimum used must make that row bind.
            assert_eq!(
                tally.torque_active,
                before + 1,
                "{name} state {attempts}: the tightened torque row is not active"
            );
        }
        let _ = active;
    }
    eprintln!(
        "{name}: {} torque-active states ({attempts} drawn; {} infeasible once tightened, checked; {} undecided by Clarabel), worst objective gap {:.1e}",
        tally.torque_active, tally.infeasible, tally.skipped, tally.worst_objective
    );
    assert!(
        tally.skipped <= (attempts / 20).max(2),
        "{name}: {} of {attempts} states undecided by the oracle",
        tally.skipped
    );
}

#[test]
fn network_matches_oracle_with_an_active_torque_rate_row_planar4() {
    torque_active_states("planar4.toml", 5, 40);
}

#[test]
fn network_matches_oracle_with_an_active_torque_rate_row_iiwa7() {
    torque_active_states("iiwa7.toml", 6, 40);
}

/// Repeats the same infeasible input and checks the answer stays finite, bounded and in
/// the rate box, and that the status says infeasible.
fn assert_infeasible_is_safe(robot: &RobotConfig, q: JointVector, force: Vector3<f64>, normal: Vector3<f64>) {
    let settings = ControllerSettings::default();
    let ctl = Controller::configure(robot, settings);
    let input = TickInput { time: 0.0, q, force };
    let mut active =
        ctl.activate(&input, Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, normal)).expect("activates");
    let mut last = None;
    for _ in 0..5000 {
        let out = active.tick(&input);
        assert!(out.omega.iter().all(|x| x.is_finite()));
        for i in 0..robot.model.dof() {
            assert!(
                out.omega[i] >= robot.limits.velocity_min[i] - 1e-12
                    && out.omega[i] <= robot.limits.velocity_max[i] + 1e-12
            );
        }
        let s = active.network_state();
        let bound = settings.dual_bound;
        assert!(s.lambda_task.amax() <= bound && s.lambda_upper.amax() <= bound && s.lambda_lower.amax() <= bound);
        last = Some(out);
    }
    let out = last.expect("ticked");
    assert_eq!(out.report.status, SolveStatus::Infeasible, "{:?}", out.report);
    assert!(out.report.residual.is_finite());
}

#[test]
fn unreachable_torque_limit_is_reported_infeasible_with_bounded_duals() {
    let robot = robot("planar4.toml");
    let mut q = JointVector::zeros();
    q.rows_mut(0, 4).copy_from_slice(&[1.57, -1.26, -0.52, -0.52]);
    // 60 N pressing puts the first joint's contact torque far beyond its 10 N·m limit;
    // bringing it back at rate β(τmax − τ) needs more joint speed than the box allows.
    assert_infeasible_is_safe(&robot, q, Vector3::new(0.0, -60.0, 0.0), Vector3::y());
}

#[test]
fn angle_far_outside_its_limit_gives_full_rate_return_and_infeasible() {
    let robot = robot("planar4.toml");
    let mut q = JointVector::zeros();
    q.rows_mut(0, 4).copy_from_slice(&[2.5, -1.26, -0.52, -0.52]);
    assert_infeasible_is_safe(&robot, q, Vector3::zeros(), Vector3::y());
    let ctl = Controller::configure(&robot, ControllerSettings::default());
    let input = TickInput { time: 0.0, q, force: Vector3::zeros() };
    let mut active =
        ctl.activate(&input, Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::y())).expect("activates");
    let out = active.tick(&input);
    // Empty box: back towards the range at the full permitted rate, not faster.
    assert_eq!(out.omega[0], robot.limits.velocity_min[0]);
    assert!(active.problem().box_empty);
}

#[test]
fn angle_slightly_outside_its_limit_is_driven_back() {
    let robot = robot("planar4.toml");
    let mut q = JointVector::zeros();
    q.rows_mut(0, 4).copy_from_slice(&[2.05, -1.26, -0.52, -0.52]);
    let ctl = Controller::configure(&robot, ControllerSettings::default());
    let input = TickInput { time: 0.0, q, force: Vector3::zeros() };
    let mut active =
        ctl.activate(&input, Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::y())).expect("activates");
    let out = active.tick(&input);
    // ω ≤ α(θmax − θ) = −0.5 rad/s.
    assert!(out.omega[0] <= -0.5 + 1e-9 && out.omega[0] >= -2.0, "{}", out.omega[0]);
}

/// The torque-violated state of controller.md section 11: the measured force puts the
/// contact torque far past its limit, the QP is infeasible, and the command must not be the
/// clipped-dual compromise: no motion of the tool along the surface, none into it.
fn infeasible_command_stays_off_the_surface(
    robot: &RobotConfig,
    q: JointVector,
    force: Vector3<f64>,
    normal: Vector3<f64>,
) {
    use tactus_core::wire::messages::TickStatus;
    let ctl = Controller::configure(robot, ControllerSettings::default());
    let input = TickInput { time: 0.0, q, force };
    let mut ws = tactus_core::KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(&robot.model, &q);
    let mut active = ctl.activate(&input, Setpoint::hold(ws.tcp_position(), 5.0, normal)).expect("activates");
    let mut infeasible = 0;
    for tick in 0..200 {
        let out = active.tick(&input);
        if out.status != TickStatus::Infeasible {
            continue;
        }
        infeasible += 1;
        let jp = ws.jacobian.fixed_rows::<3>(0).into_owned();
        let v = jp * out.omega;
        let along = (v - normal * normal.dot(&v)).norm();
        assert!(along < 1e-6, "tick {tick}: the fallback moves the tool {along:.2e} m/s along the surface");
        assert!(normal.dot(&v) >= -1e-9, "tick {tick}: the fallback presses further in: {v:?}");
        if robot.task.has_orientation() {
            let w = ws.jacobian.fixed_rows::<3>(3).into_owned() * out.omega;
            assert!(w.norm() < 1e-6, "tick {tick}: the fallback turns the tool at {w:?}");
        }
        for i in 0..robot.model.dof() {
            assert!(out.omega[i].abs() <= robot.limits.velocity_max[i] + 1e-12);
        }
    }
    assert!(infeasible > 100, "the state is infeasible on most ticks ({infeasible} of 200)");
}

#[test]
fn an_infeasible_tick_never_moves_the_tool_along_the_surface_planar4() {
    let robot = robot("planar4.toml");
    let mut q = JointVector::zeros();
    q.rows_mut(0, 4).copy_from_slice(&[1.57, -1.26, -0.52, -0.52]);
    infeasible_command_stays_off_the_surface(&robot, q, Vector3::new(0.0, -60.0, 0.0), Vector3::y());
}

#[test]
fn an_infeasible_tick_never_moves_the_tool_along_the_surface_iiwa7() {
    let robot = robot("iiwa7.toml");
    let mut q = JointVector::zeros();
    q.rows_mut(0, 7).copy_from_slice(&[-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909]);
    // 1800 N on the table, as the physics engine measured with the paper's controller.
    infeasible_command_stays_off_the_surface(&robot, q, Vector3::new(0.0, 0.0, -1800.0), Vector3::z());
}
