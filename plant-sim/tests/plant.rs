//! The plant: exact velocity integration, unilateral contact, seeded sensor noise.

use nalgebra::Vector3;
use std::path::PathBuf;
use tactus_core::config::RobotConfig;
use tactus_core::JointVector;
use tactus_plant::plant::{Plant, PlantSettings, Surface};

fn planar() -> RobotConfig {
    RobotConfig::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/planar4.toml")).expect("loads")
}

fn settings(surface: Surface) -> PlantSettings {
    PlantSettings {
        surface,
        stiffness: 1000.0,
        surface_offset: 0.0,
        velocity_lag: 0.0,
        force_noise: 0.0,
        force_bias: Vector3::zeros(),
        seed: 7,
    }
}

fn q(v: &[f64]) -> JointVector {
    let mut q = JointVector::zeros();
    q.rows_mut(0, v.len()).copy_from_slice(v);
    q
}

const FLOOR: Surface = Surface::Plane { point: [0.0, 0.0, 0.0], normal: [0.0, 1.0, 0.0] };

#[test]
fn plane_pushes_back_in_proportion_to_depth_and_never_pulls() {
    let r = planar();
    // Straight arm along x, rotated down by a small angle: TCP below y = 0.
    let mut p = Plant::new(r.model.clone(), r.task, q(&[-0.05, 0.0, 0.0, 0.0]), settings(FLOOR));
    let depth = -p.tcp().y;
    assert!(depth > 0.0);
    assert!((p.true_force() - Vector3::new(0.0, -1000.0 * depth, 0.0)).norm() < 1e-9);
    let p_above = Plant::new(r.model.clone(), r.task, q(&[0.05, 0.0, 0.0, 0.0]), settings(FLOOR));
    assert_eq!(p_above.true_force(), Vector3::zeros());
    // Surface offset: the real surface 1 cm higher touches earlier.
    let shifted = Plant::new(
        r.model.clone(),
        r.task,
        q(&[0.01, 0.0, 0.0, 0.0]),
        PlantSettings { surface_offset: 0.01, ..settings(FLOOR) },
    );
    assert!(shifted.true_force().y < 0.0);
    p.step(&q(&[0.0; 4]), 0.01);
    assert!(p.true_force().y < 0.0);
}

#[test]
fn cylinder_force_points_into_the_surface() {
    let r = planar();
    let cyl = Surface::Cylinder { centre: [0.3, 0.3, 0.0], axis: [0.0, 0.0, 1.0], radius: 0.2, outside: true };
    let p = Plant::new(r.model.clone(), r.task, q(&[0.9, 0.0, 0.0, 0.0]), settings(cyl));
    let tcp = p.tcp();
    let radial = tcp - Vector3::new(0.3, 0.3, 0.0);
    let depth = 0.2 - radial.norm();
    assert!(depth > 0.0, "TCP {tcp:?} is inside the cylinder");
    let expected = -radial.normalize() * 1000.0 * depth;
    assert!((p.true_force() - expected).norm() < 1e-9);
}

#[test]
fn velocity_commands_integrate_exactly_without_lag_and_smoothly_with_it() {
    let r = planar();
    let mut p = Plant::new(r.model.clone(), r.task, q(&[0.1, 0.2, 0.3, 0.4]), settings(Surface::None));
    p.step(&q(&[1.0, -1.0, 0.5, 0.0]), 0.01);
    assert!((p.q() - q(&[0.11, 0.19, 0.305, 0.4])).norm() < 1e-15);
    let mut lagged = Plant::new(
        r.model.clone(),
        r.task,
        q(&[0.0; 4]),
        PlantSettings { velocity_lag: 0.05, ..settings(Surface::None) },
    );
    lagged.step(&q(&[1.0, 0.0, 0.0, 0.0]), 0.01);
    let v = lagged.qdot()[0];
    assert!((v - (1.0 - (-0.2f64).exp())).abs() < 1e-12, "{v}");
    assert!(lagged.q()[0] > 0.0 && lagged.q()[0] < 0.01);
}

#[test]
fn sensor_noise_is_reproducible_from_the_seed_and_bias_adds() {
    let r = planar();
    let noisy = PlantSettings { force_noise: 0.5, force_bias: Vector3::new(0.1, -0.2, 9.0), ..settings(Surface::None) };
    let mut a = Plant::new(r.model.clone(), r.task, q(&[0.0; 4]), noisy);
    let mut b = Plant::new(r.model.clone(), r.task, q(&[0.0; 4]), noisy);
    let mut c = Plant::new(r.model.clone(), r.task, q(&[0.0; 4]), PlantSettings { seed: 8, ..noisy });
    let xs: Vec<Vector3<f64>> = (0..2000).map(|_| a.measure_force()).collect();
    let ys: Vec<Vector3<f64>> = (0..2000).map(|_| b.measure_force()).collect();
    assert_eq!(xs, ys);
    assert_ne!(xs[0], c.measure_force());
    let mean = xs.iter().sum::<Vector3<f64>>() / 2000.0;
    assert!((mean.x - 0.1).abs() < 0.05 && (mean.y + 0.2).abs() < 0.05, "{mean:?}");
    assert_eq!(mean.z, 0.0, "a planar sensor reports no z force");
    let sd = (xs.iter().map(|f| (f.x - mean.x).powi(2)).sum::<f64>() / 2000.0).sqrt();
    assert!((sd - 0.5).abs() < 0.05, "{sd}");
}
