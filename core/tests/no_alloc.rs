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
