//! The real-time paths allocate nothing: a counting global allocator proves it.

mod common;

use nalgebra::Vector3;
use tactus_core::alloc_counter::{count_allocations, CountingAllocator};
use tactus_core::{JointVector, KinematicsWorkspace};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn allocations_during(f: impl FnOnce()) -> u64 {
    count_allocations(f).1
}

#[test]
fn counting_allocator_sees_a_heap_allocation() {
    // Guards the guard: if counting were broken every zero below would be meaningless.
    let n = allocations_during(|| {
        let v = std::hint::black_box(vec![1u8; 64]);
        drop(v);
    });
    assert!(n >= 1);
}

#[test]
fn kinematics_and_force_hessian_allocate_nothing() {
    for name in ["iiwa7.toml", "planar4.toml", "iiwa14.toml"] {
        let cfg = common::robot(name);
        let mut ws = KinematicsWorkspace::new();
        let n = allocations_during(|| {
            for k in 0..1000 {
                let mut q = JointVector::zeros();
                for i in 0..cfg.model.dof() {
                    q[i] = ((k * 7 + i * 3) as f64 * 0.01).sin();
                }
                ws.compute_pose_and_jacobian(&cfg.model, &q);
                ws.compute_force_hessian(&cfg.model, &Vector3::new(0.0, 0.0, 5.0 + k as f64 * 1e-3));
                // The step feed-forward's look-ahead and turn.
                let omega = q * 0.5;
                std::hint::black_box(ws.tcp_position_moved(&cfg.model, &(omega * 0.01)));
                std::hint::black_box(ws.angular_drift(&cfg.model, &omega, 0.01));
                // The arm's inertia at the TCP.
                let mass = ws.mass_matrix(&cfg.model, 0.1);
                std::hint::black_box(ws.tcp_inertia_along(&mass, &Vector3::z()));
                std::hint::black_box(&ws);
            }
        });
        assert_eq!(n, 0, "{name}: {n} allocations in 1000 rounds of kinematics calls");
    }
}

#[test]
fn the_control_task_allocates_nothing_for_every_variant_with_orders_faults_reloads_restarts_reflexes_and_the_guard() {
    // Every method documented real-time safe runs inside the count: process, retune,
    // start, sent, stop.
    use tactus_core::control::controller::{ControllerSettings, Variant};
    use tactus_core::control::setpoint::{ForceProfile, Path, Setpoint};
    use tactus_core::task::{ControlTask, Order, OrderKind, TaskSettings};
    use tactus_core::wire::messages::PlantState;
    for (name, q0, normal, period) in [
        ("iiwa7.toml", vec![-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909], Vector3::z(), 0.01),
        ("planar4.toml", vec![1.57, -1.26, -0.52, -0.52], Vector3::y(), 0.001),
    ] {
        let cfg = common::robot(name);
        let dof = cfg.model.dof();
        for variant in [Variant::Rnn, Variant::Noopt, Variant::Jmpi] {
            // The servos' stiffness, the tool's mass and stiffness known: the touch's bound (a
            // 3×3 pseudo-inverse), the arm's inertia at the TCP (the joint inertia and its
            // Cholesky factor) and the approach's acceleration run every tick too.
            let defaults = ControllerSettings::default();
            let settings = ControllerSettings {
                variant,
                period,
                servo_stiffness: 2e4,
                tool_mass: 0.05,
                tool_stiffness: 2e4,
                joint_armature: 0.1,
                ..defaults
            };
            let mut task = ControlTask::new(&cfg, settings, TaskSettings::default(), 7).expect("task");
            let mut q = JointVector::zeros();
            q.rows_mut(0, dof).copy_from_slice(&q0);
            let mut ws = KinematicsWorkspace::new();
            ws.compute_pose_and_jacobian(&cfg.model, &q);
            let tcp = ws.tcp_position();
            let circle = Setpoint {
                path: Path::Circle {
                    centre: tcp.into(),
                    radius: 0.05,
                    omega: 0.5,
                    phase: 0.0,
                    u: [1.0, 0.0, 0.0],
                    v: [0.0, 1.0, 0.0],
                },
                force: ForceProfile::Sine { mean: 5.0, amplitude: 1.0, omega: 2.0, phase: 0.0 },
                normal: normal.into(),
                start_time: 0.0,
                force_start_time: None,
                surface_margin: None,
            };
            let orders = [
                OrderKind::Move(Setpoint::hold(tcp, 5.0, normal)),
                OrderKind::Move(circle),
                OrderKind::Force(ForceProfile::Ramp { from: 0.0, to: 8.0, duration: 0.5 }),
                OrderKind::Tare,
                OrderKind::Hold,
                OrderKind::Move(Setpoint::hold(tcp, 5.0, normal)),
                OrderKind::Stop,
            ];
            // What a reload hands the real-time thread: other gains, tighter rate limits;
            // for JMPI, which ignores the box, ranges that close on the arm so the guard acts.
            let mut tighter = *task.controller().limits();
            for (i, q0i) in q0.iter().enumerate() {
                tighter.velocity_min[i] = -1.0;
                tighter.velocity_max[i] = 1.0;
                if variant == Variant::Jmpi {
                    tighter.position_min[i] = q0i - 0.01;
                    tighter.position_max[i] = q0i + 0.01;
                }
            }
            let retuned = ControllerSettings { mu: 0.1, k: 6.0, ..settings };
            let period_ns = (period * 1e9) as u64;
            let mut epoch = 1;
            let mut seq = 0;
            let mut order = None;
            let mut commands = 0u64;
            // The servos' lag as a position-controlled arm reports it (set-point ahead of
            // the measured angles by 3 ms of the last command): a guarded approach halting
            // at the touch takes it back inside the count.
            let mut lag = JointVector::zeros();
            let mut halts = 0u32;
            let mut held = 0u32;
            let n = allocations_during(|| {
                for k in 0..2400u64 {
                    if k % 300 == 10 {
                        let kind = orders[(k / 300) as usize % orders.len()];
                        order = Some(Order { generation: k + 1, kind });
                    }
                    if k == 1000 {
                        task.retune(retuned, tighter, 1);
                    }
                    if k == 2000 {
                        (epoch, seq) = (2, 0); // the plant restarted
                    }
                    if k == 2200 {
                        task.stop();
                    }
                    seq += 1;
                    ws.compute_pose_and_jacobian(&cfg.model, &q);
                    let depth = -(ws.tcp_position() - tcp).dot(&normal);
                    let mut force = if depth > 0.0 { -normal * 1e4 * depth } else { Vector3::zeros() };
                    if (1700..1703).contains(&k) {
                        // An impact: the torque rows go infeasible (the fallback) and the
                        // force limit fires the reflex, whose retreat runs until the next move.
                        force = -normal * 200.0;
                    }
                    let mut state = PlantState::empty();
                    (state.seq, state.epoch, state.dof) = (seq, epoch, dof as u32);
                    state.stamp_ns = k * period_ns + 1;
                    state.sim_time = k as f64 * period;
                    state.q[..dof].copy_from_slice(&q.as_slice()[..dof]);
                    state.flags |= tactus_core::wire::messages::PLANT_COMMANDED_Q;
                    state.q_commanded[..dof].copy_from_slice(&(q + lag).as_slice()[..dof]);
                    state.wrench[..3].copy_from_slice(force.as_slice());
                    if (1600..1603).contains(&k) {
                        // Joint 1 beyond its range by more than the rate allows: an empty box,
                        // an infeasible tick, answered with the fallback.
                        (state.q[0], state.q_commanded[0]) = (2.5, 2.5);
                    }
                    if (1500..1503).contains(&k) {
                        state.q[0] = f64::NAN; // the malformed-state path must not allocate either
                    }
                    if k == 1200 {
                        task.start(&state, state.stamp_ns); // a new plant connection
                    }
                    let out = task.process(&state, order.as_ref(), state.stamp_ns);
                    task.sent(state.stamp_ns + 50_000);
                    if task.controller().contact_event() == tactus_core::control::contact::ContactEvent::Halted {
                        halts += 1;
                    }
                    if task.controller().contact().holds_path() {
                        held += 1;
                    }
                    if let Some(cmd) = out.command {
                        commands += 1;
                        lag = JointVector::from_column_slice(&cmd.omega) * 0.003;
                        // tactus-rt's per-tick trace record, as it makes it after each command.
                        std::hint::black_box(task.status().trace_record(7_000, 9_000));
                        q += JointVector::from_column_slice(&cmd.omega) * period;
                    }
                    std::hint::black_box(out);
                }
            });
            assert_eq!(n, 0, "{name} {variant:?}: {n} allocations in 2400 ticks");
            let status = task.status();
            assert_eq!(commands, 2400, "{name} {variant:?}: every state answered");
            assert_eq!(status.plant_restarts, 1);
            assert!(status.reflexes >= 1, "{name} {variant:?}: the reflex ran inside the count");
            assert!(halts >= 1, "{name} {variant:?}: an approach halted (and took the lag back) inside the count");
            // The path waited for the contact (`Setpoint::hold_path`) and the touch's speed
            // ran (`ContactState::touch_speed`, inside the margin) inside the count.
            assert!(held >= 1, "{name} {variant:?}: no tick held the path for the contact");
            if variant != Variant::Jmpi {
                assert!(status.infeasible_ticks >= 1, "{name} {variant:?}: the fallback ran inside the count");
            }
            assert_eq!(status.generation, 2111, "{name} {variant:?}: every order reached the task");
            if variant == Variant::Jmpi {
                assert!(status.guard_interventions > 0, "{name}: the guard acted on JMPI (its path ran)");
            } else {
                assert_eq!(status.guard_interventions, 0, "{name} {variant:?}: the network keeps its box");
            }
        }
    }
}

#[test]
fn orders_refused_outside_the_workspace_and_a_far_point_approached_allocate_nothing() {
    use tactus_core::control::controller::ControllerSettings;
    use tactus_core::control::setpoint::Setpoint;
    use tactus_core::task::{ControlTask, Order, OrderKind, OrderOutcome, OrderRefusal, TaskSettings};
    use tactus_core::wire::messages::PlantState;
    let cfg = common::robot("iiwa7.toml");
    let dof = cfg.model.dof();
    let mut task = ControlTask::new(&cfg, ControllerSettings::default(), TaskSettings::default(), 7).expect("task");
    let mut q = JointVector::zeros();
    q.rows_mut(0, dof).copy_from_slice(&[-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909]);
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(&cfg.model, &q);
    let tcp = ws.tcp_position();
    let orders = [
        OrderKind::Move(Setpoint::hold(Vector3::new(1e9, 0.0, 0.0), 0.0, Vector3::z())),
        OrderKind::Move(Setpoint::hold(tcp + Vector3::new(0.0, 0.0, 0.05), 0.0, Vector3::z())),
    ];
    let (mut refused, mut approaching, mut seq, mut order) = (0, 0, 0u64, None);
    let n = allocations_during(|| {
        for k in 0..400u64 {
            if k % 200 == 5 {
                order = Some(Order { generation: k + 1, kind: orders[(k / 200) as usize] });
            }
            seq += 1;
            let mut state = PlantState::empty();
            (state.seq, state.epoch, state.dof) = (seq, 1, dof as u32);
            state.stamp_ns = k * 10_000_000 + 1;
            state.sim_time = k as f64 * 0.01;
            state.q[..dof].copy_from_slice(&q.as_slice()[..dof]);
            let out = task.process(&state, order.as_ref(), state.stamp_ns);
            if matches!(out.order, OrderOutcome::Refused(OrderRefusal::Outside(_))) {
                refused += 1;
            }
            if task.status().approach_remaining_m > 0.0 {
                approaching += 1;
            }
            if let Some(cmd) = out.command {
                q += JointVector::from_column_slice(&cmd.omega) * 0.01;
            }
        }
    });
    assert_eq!(n, 0, "{n} allocations");
    assert_eq!(refused, 1, "the far target was refused on the real-time thread");
    // 5 cm at 0.05 m/s peak: 1.875 s of line, inside the count.
    assert!(approaching > 150, "the approach ran inside the count ({approaching} ticks)");
}
