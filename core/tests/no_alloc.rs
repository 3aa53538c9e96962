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
                std::hint::black_box(&ws);
            }
        });
        assert_eq!(n, 0, "{name}: {n} allocations in 1000 kinematics calls");
    }
}

#[test]
fn controller_tick_allocates_nothing_for_every_variant_with_setpoint_changes_reloads_and_the_guard() {
    use tactus_core::controller::{Controller, ControllerSettings, TickInput, Variant};
    use tactus_core::guard::guard_command;
    use tactus_core::setpoint::{ForceProfile, Path, Setpoint};
    for (name, q0, normal, period) in [
        ("iiwa7.toml", vec![-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909], Vector3::z(), 0.01),
        ("planar4.toml", vec![1.57, -1.26, -0.52, -0.52], Vector3::y(), 0.001),
    ] {
        let cfg = common::robot(name);
        for variant in [Variant::Rnn, Variant::Noopt, Variant::Jmpi] {
            let settings = ControllerSettings { variant, period, ..ControllerSettings::default() };
            let ctl = Controller::configure(&cfg, settings);
            let mut q = JointVector::zeros();
            q.rows_mut(0, q0.len()).copy_from_slice(&q0);
            let input = TickInput { time: 0.0, q, force: Vector3::zeros() };
            let mut active =
                ctl.activate(&input, Setpoint::hold(Vector3::new(0.3, 0.0, 0.0), 5.0, normal)).expect("activates");
            let tcp = active.kinematics().tcp_position();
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
            };
            circle.validate(cfg.task).expect("valid");
            let hold = Setpoint::hold(tcp, 5.0, normal);
            // What a reload hands the real-time thread: other gains, tighter rate limits.
            let mut tighter = *active.limits();
            for i in 0..cfg.model.dof() {
                tighter.velocity_min[i] = -1.0;
                tighter.velocity_max[i] = 1.0;
            }
            let retuned = ControllerSettings { mu: 0.1, k: 6.0, ..settings };
            let dof = cfg.model.dof();
            let mut guarded = 0;
            let n = allocations_during(|| {
                for k in 0..2000 {
                    if k % 500 == 250 {
                        active.set_setpoint(if k % 1000 == 250 { circle } else { hold });
                    }
                    let depth = -(active.kinematics().tcp_position() - tcp).dot(&normal);
                    let force = if depth > 0.0 { -normal * 1000.0 * depth } else { Vector3::zeros() };
                    let mut input = TickInput { time: k as f64 * period, q, force };
                    if k == 1500 {
                        input.q[0] = f64::NAN; // the non-finite path must not allocate either
                    }
                    if k == 1000 {
                        active.retune(retuned, tighter);
                    }
                    if k == 1750 {
                        // Idle → running again, as tactus-rt does for a move from idle.
                        active.reactivate(&input, hold).expect("reactivates");
                    }
                    let mut out = active.tick(&input);
                    guarded += guard_command(&mut out.omega, &input.q, active.limits(), dof, period);
                    q += out.omega * period;
                    std::hint::black_box(out);
                }
            });
            assert_eq!(n, 0, "{name} {variant:?}: {n} allocations in 2000 ticks");
            std::hint::black_box(guarded);
        }
    }
}
