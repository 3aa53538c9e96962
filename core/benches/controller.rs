//! Controller tick (kinematics, H, problem set-up and the network) for iiwa7 and planar4,
//! warm-started along a closed-loop run, against the same QP solved by Clarabel.
//! Run: `cargo bench -p tactus-core --bench controller`.

#[path = "../tests/common/qp_oracle.rs"]
mod qp_oracle;

use clarabel::solver::IPSolver;
use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::Vector3;
use std::path::PathBuf;
use tactus_core::control::controller::{ActiveController, Controller, TickInput};
use tactus_core::control::robot::RobotConfig;
use tactus_core::control::setpoint::Setpoint;
use tactus_core::control::settings::ControllerSettings;
use tactus_core::JointVector;

fn config(name: &str) -> (PathBuf, RobotConfig) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs").join(name);
    let cfg = RobotConfig::load(&path).expect("shipped config loads");
    (path, cfg)
}

/// The shipped config's controller, run at `period`.
fn controller_for(name: &str, period: f64) -> Controller {
    let (path, cfg) = config(name);
    let mut section = ControllerSettings::load(&path).expect("controller section");
    section.period = period;
    Controller::configure(&cfg, section.validate(&path).expect("valid settings"))
}

fn joint_vector(q0: &[f64]) -> JointVector {
    let mut q = JointVector::zeros();
    q.rows_mut(0, q0.len()).copy_from_slice(q0);
    q
}

/// Prints what one tick of `controller` on `input` does (steps, status, residual).
fn probe(label: &str, controller: &ActiveController, input: &TickInput) {
    let r = controller.clone().tick(input).report;
    println!("{label}: {} network steps, status {}, residual {:.2e}", r.iterations, r.status.name(), r.residual);
}

/// A controller part-way through a closed loop on a kinematic plant with a flat surface,
/// so the benchmark measures warm-started ticks as the daemon runs them.
fn warmed(name: &str, q0: &[f64], setpoint: Setpoint, period: f64, ticks: usize) -> (ActiveController, TickInput) {
    let ctl = controller_for(name, period);
    let mut q = joint_vector(q0);
    let normal = Vector3::from(setpoint.normal);
    let surface = setpoint.sample(0.0).position;
    let force_at = |ctl: &ActiveController| {
        let p = ctl.kinematics().tcp_position();
        let depth = -(p - surface).dot(&normal);
        if depth > 0.0 {
            -normal * (1000.0 * depth)
        } else {
            Vector3::zeros()
        }
    };
    let mut input = TickInput { time: 0.0, q, force: Vector3::zeros() };
    let mut active = ctl.activate(&input, setpoint).expect("activates");
    for k in 0..ticks {
        let out = active.tick(&input);
        q += out.omega * period;
        input = TickInput { time: (k + 1) as f64 * period, q, force: force_at(&active) };
    }
    (active, input)
}

/// Times one tick of `controller` on `input`, from a fresh copy each time (so every
/// iteration starts from the same warm start).
fn bench_tick(c: &mut Criterion, label: &str, controller: &ActiveController, input: &TickInput) {
    c.bench_function(label, |b| {
        b.iter_batched_ref(|| controller.clone(), |a| black_box(a.tick(black_box(input))), BatchSize::SmallInput)
    });
}

fn bench(c: &mut Criterion) {
    let iiwa_q0 = [-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909];
    let iiwa_sp = Setpoint::hold(Vector3::new(0.56, -0.068, 0.046), 5.0, Vector3::z());
    let planar_q0 = [1.57, -1.26, -0.52, -0.52];
    let planar_sp = Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::y());
    for (label, name, q0, sp, period, ticks) in [
        ("iiwa7/tick (point, 1 s in)", "iiwa7.toml", &iiwa_q0[..], iiwa_sp, 0.01, 100),
        ("iiwa7/tick (point, settled)", "iiwa7.toml", &iiwa_q0[..], iiwa_sp, 0.01, 700),
        ("planar4/tick (point, 0.7 s in)", "planar4.toml", &planar_q0[..], planar_sp, 0.001, 700),
    ] {
        let (active, input) = warmed(name, q0, sp, period, ticks);
        probe(label, &active, &input);
        println!("{label}: warm step length {:.3}", active.network_state().step);
        bench_tick(c, label, &active, &input);
        // Twice the step budget: in closed loop (iiwa circle) this matches the tracking of
        // an exactly solved QP every tick (README, "Benchmarks").
        let mut doubled = active.clone();
        doubled.set_solve_budget(2 * active.settings().max_iterations);
        bench_tick(c, &format!("{label} [twice the step budget]"), &doubled, &input);
        // Equal per-tick quality: the same warm-started tick run to the 1e-8 tolerance.
        let mut converging = active.clone();
        converging.set_solve_budget(1_000_000);
        probe(&format!("{label} [converged]"), &converging, &input);
        bench_tick(c, &format!("{label} [network to 1e-8]"), &converging, &input);
        // The same QP, from the same state, by Clarabel (set-up and solve, as a tick would).
        let mut posed = active.clone();
        let out = posed.tick(&input);
        let problem = *posed.problem();
        let oracle = qp_oracle::solve(&problem);
        println!(
            "{label}: network objective {:.9}, Clarabel {:.9}, |Δω|∞ {:.2e}",
            problem.objective(&out.omega),
            problem.objective(&oracle.omega),
            (out.omega - oracle.omega).amax()
        );
        c.bench_function(&format!("{label} [Clarabel, same QP]"), |b| {
            b.iter(|| {
                let mut solver = qp_oracle::build(black_box(&problem));
                solver.solve();
                black_box(solver.solution.x[0])
            })
        });
    }
}

/// The first tick after activation: no warm start, so it may take up to
/// `cold_start_iterations` network steps. The daemon runs it in the real-time thread when a
/// set-point starts from idle; it must fit well inside one period.
fn bench_cold(c: &mut Criterion) {
    let iiwa_q0 = [-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909];
    let planar_q0 = [1.57, -1.26, -0.52, -0.52];
    for (label, name, q0, sp, period) in [
        (
            "iiwa7/first tick after activation",
            "iiwa7.toml",
            &iiwa_q0[..],
            Setpoint::hold(Vector3::new(0.56, -0.068, 0.046), 5.0, Vector3::z()),
            0.01,
        ),
        (
            "planar4/first tick after activation",
            "planar4.toml",
            &planar_q0[..],
            Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 10.0, Vector3::y()),
            0.001,
        ),
    ] {
        let input = TickInput { time: 0.0, q: joint_vector(q0), force: Vector3::zeros() };
        let active = controller_for(name, period).activate(&input, sp).expect("activates");
        probe(label, &active, &input);
        bench_tick(c, label, &active, &input);
    }
}

criterion_group!(benches, bench, bench_cold);
criterion_main!(benches);
