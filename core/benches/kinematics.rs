//! Pose + Jacobian + force Hessian per call, iiwa7 and planar4.
//! Run: `cargo bench -p tactus-core --bench kinematics`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use std::path::PathBuf;
use tactus_core::control::robot::RobotConfig;
use tactus_core::{JointVector, KinematicsWorkspace};

fn config(name: &str) -> RobotConfig {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs").join(name);
    RobotConfig::load(&path).expect("shipped config loads")
}

fn bench(c: &mut Criterion) {
    for (name, q, f) in [
        ("iiwa7", vec![-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909], Vector3::new(0.0, 0.0, 5.0)),
        ("planar4", vec![1.57, -1.26, -0.52, -0.52], Vector3::new(0.0, -10.0, 0.0)),
    ] {
        let cfg = config(&format!("{name}.toml"));
        let mut qv = JointVector::zeros();
        qv.rows_mut(0, q.len()).copy_from_slice(&q);
        let mut ws = KinematicsWorkspace::new();
        c.bench_function(&format!("{name}/pose+jacobian+hessian"), |b| {
            b.iter(|| {
                ws.compute_pose_and_jacobian(&cfg.model, black_box(&qv));
                ws.compute_force_hessian(&cfg.model, black_box(&f));
                black_box(&ws.torque_norm_gradient);
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
