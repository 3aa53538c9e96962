//! The whole tick (`ControlTask::process`: state checks, mode machine, controller, guard,
//! command) against the controller's tick alone, on the same warm-started iiwa7 state: what
//! the task around the controller costs. Run: `cargo bench -p tactus-core --bench task`.

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::Vector3;
use std::path::PathBuf;
use tactus_core::control::controller::TickInput;
use tactus_core::control::robot::RobotConfig;
use tactus_core::control::setpoint::Setpoint;
use tactus_core::control::settings::ControllerSettings;
use tactus_core::task::{ControlTask, Order, OrderKind, TaskSettings};
use tactus_core::wire::messages::PlantState;
use tactus_core::{JointVector, KinematicsWorkspace};

fn state(q: &JointVector, n: usize, seq: u64, force: Vector3<f64>) -> PlantState {
    let mut s = PlantState::empty();
    (s.seq, s.epoch, s.dof, s.stamp_ns, s.sim_time) = (seq, 1, n as u32, seq * 10_000_000, seq as f64 * 0.01);
    s.q[..n].copy_from_slice(&q.as_slice()[..n]);
    s.wrench[..3].copy_from_slice(force.as_slice());
    s
}

fn bench(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/iiwa7.toml");
    let robot = RobotConfig::load(&path).expect("shipped config");
    let settings = ControllerSettings::load(&path).expect("settings");
    let n = robot.model.dof();
    // The same task told its tool's mass: it takes the TCP at the measured angles every
    // controlling tick too (one forward kinematics more, for the tare's inertia check). Its
    // own 100 ticks warm it up, so its state differs a little from the first's.
    let mut with_tool =
        ControlTask::new(&robot, ControllerSettings { tool_mass: 0.05, ..settings }, TaskSettings::default(), 1)
            .expect("task with the tool's mass");
    let mut task = ControlTask::new(&robot, settings, TaskSettings::default(), 1).expect("task");
    let mut q = JointVector::zeros();
    q.rows_mut(0, n).copy_from_slice(&[-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909]);
    let table = Vector3::new(0.56, -0.068, 0.046);
    let order = Order { generation: 1, kind: OrderKind::Move(Setpoint::hold(table, 5.0, Vector3::z())) };
    let mut ws = KinematicsWorkspace::new();
    let force_at = |ws: &mut KinematicsWorkspace, q: &JointVector| {
        ws.compute_pose_and_jacobian(&robot.model, q);
        let depth = table.z - ws.tcp_position().z;
        if depth > 0.0 {
            Vector3::new(0.0, 0.0, -1000.0 * depth)
        } else {
            Vector3::zeros()
        }
    };
    // 100 closed-loop ticks (1 s): warm-started, pressing on the table.
    let start = q;
    for seq in 1..=100 {
        let s = state(&q, n, seq, force_at(&mut ws, &q));
        let cmd = task.process(&s, Some(&order), s.stamp_ns).command.expect("answered");
        q += JointVector::from_column_slice(&cmd.omega) * 0.01;
    }
    let mut q_tool = start;
    for seq in 1..=100 {
        let s = state(&q_tool, n, seq, force_at(&mut ws, &q_tool));
        let cmd = with_tool.process(&s, Some(&order), s.stamp_ns).command.expect("answered");
        q_tool += JointVector::from_column_slice(&cmd.omega) * 0.01;
    }
    let next_tool = state(&q_tool, n, 101, force_at(&mut ws, &q_tool));
    let next = state(&q, n, 101, force_at(&mut ws, &q));
    let input =
        TickInput { time: next.sim_time, q, force: Vector3::new(next.wrench[0], next.wrench[1], next.wrench[2]) };
    c.bench_function("iiwa7 task process (whole tick)", |b| {
        b.iter_batched_ref(
            || task.clone(),
            |t| black_box(t.process(black_box(&next), Some(&order), next.stamp_ns)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("iiwa7 task process, the tool's mass known (whole tick)", |b| {
        b.iter_batched_ref(
            || with_tool.clone(),
            |t| black_box(t.process(black_box(&next_tool), Some(&order), next_tool.stamp_ns)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("iiwa7 controller tick alone", |b| {
        b.iter_batched_ref(
            || task.controller().clone(),
            |ctl| black_box(ctl.tick(black_box(&input))),
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
