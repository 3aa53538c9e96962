//! The plant: exact velocity integration, unilateral contact, seeded sensor noise.

use nalgebra::Vector3;
use std::path::PathBuf;
use tactus_core::control::robot::RobotConfig;
use tactus_core::JointVector;
use tactus_plant::plant::{Plant, PlantSettings, Surface};

fn planar() -> RobotConfig {
    RobotConfig::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/planar4.toml")).expect("loads")
}

fn settings(surface: Surface) -> PlantSettings {
    PlantSettings { seed: 7, ..PlantSettings::ideal(surface, 1000.0) }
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

fn servo(surface: Surface, stiffness: f64) -> PlantSettings {
    PlantSettings { servo_stiffness: stiffness, ..settings(surface) }
}

/// The contact Jacobian's y column of the straight planar arm: each joint's lever to the TCP.
const LEVERS: [f64; 4] = [0.4, 0.3, 0.2, 0.1];

#[test]
fn a_rigid_table_stops_the_tool_and_the_servo_deflection_sets_the_force() {
    let r = planar();
    let table = PlantSettings { rigid: true, ..servo(FLOOR, 100.0) };
    // Straight arm along x, TCP on the table; the set-point goes 0.01 rad below it.
    let mut p = Plant::new(r.model.clone(), r.task, q(&[0.0; 4]), table);
    p.step(&q(&[-1.0, 0.0, 0.0, 0.0]), 0.01);
    assert!(p.tcp().y.abs() < 1e-5, "the tool may not sink into a rigid table: y = {}", p.tcp().y);
    let f = -p.true_force().y;
    // Series compliance c = ‖J_pᵀn‖²/K with the free pose 0.4·sin(0.01) below the table.
    let c = LEVERS.iter().map(|l| l * l).sum::<f64>() / 100.0;
    let expected = 0.4 * 0.01f64.sin() / c;
    assert!((f - expected).abs() < 0.02 * expected, "force {f} N, expected {expected} N");
    // The servo's deflection balances the contact torque: K(θ − θ_set) = J_pᵀw.
    for (i, lever) in LEVERS.iter().enumerate() {
        let deflection = p.q()[i] - p.q_commanded()[i];
        assert!((100.0 * deflection - lever * f).abs() < 0.02 * f, "joint {i}: {deflection}");
    }
    assert!(p.q()[0] > p.q_commanded()[0], "in contact the measured angle parts from the commanded");
}

#[test]
fn a_compliant_surface_and_the_servo_act_in_series() {
    let r = planar();
    let (ks, kj) = (1000.0, 100.0);
    let mut p = Plant::new(r.model.clone(), r.task, q(&[0.0; 4]), servo(FLOOR, kj));
    p.step(&q(&[-1.0, 0.0, 0.0, 0.0]), 0.01);
    let f = -p.true_force().y;
    let c = LEVERS.iter().map(|l| l * l).sum::<f64>() / kj;
    let d_free = 0.4 * 0.01f64.sin();
    let expected = ks * d_free / (1.0 + ks * c);
    assert!((f - expected).abs() < 0.02 * expected, "{f} vs {expected}");
    assert!(f < ks * d_free / 2.0, "the servo yields: {f} N against {} N of a kinematic arm", ks * d_free);
    // The surface yields f/k_s.
    assert!((-p.tcp().y - f / ks).abs() < 2e-5, "depth {} against {}", -p.tcp().y, f / ks);
}

#[test]
fn delays_hold_back_whole_periods_of_state_and_command() {
    let r = planar();
    let delayed = PlantSettings { state_delay: 3, command_delay: 2, ..settings(Surface::None) };
    let mut p = Plant::new(r.model.clone(), r.task, q(&[0.0; 4]), delayed);
    let omega = q(&[1.0, 0.0, 0.0, 0.0]);
    let mut published = Vec::new();
    for k in 0..8 {
        p.step(&omega, 0.01);
        published.push(p.sample(k + 1, 0.0).q[0]);
        let moved = (k as f64 - 1.0).max(0.0) * 0.01;
        assert!((p.q()[0] - moved).abs() < 1e-12, "step {k}: the arm moves two steps after the command");
    }
    // The state of step k is what the arm was three steps earlier.
    for (k, &x) in published.iter().enumerate() {
        let then = (k as f64 - 3.0 - 1.0).max(0.0) * 0.01;
        assert!((x - then).abs() < 1e-12, "sample {k}: {x} against {then}");
    }
}

#[test]
fn the_sensor_filter_lags_a_step_of_force_by_its_time_constant() {
    let r = planar();
    let filtered = PlantSettings { force_filter: 0.02, ..settings(FLOOR) };
    let mut p = Plant::new(r.model.clone(), r.task, q(&[0.0; 4]), filtered);
    let mut unfiltered = Plant::new(r.model.clone(), r.task, q(&[0.0; 4]), settings(FLOOR));
    p.step(&q(&[-1.0, 0.0, 0.0, 0.0]), 0.01);
    unfiltered.step(&q(&[-1.0, 0.0, 0.0, 0.0]), 0.01);
    let truth = p.true_force().y;
    assert!(truth < -1.0);
    let measured = p.sample(1, 0.01).wrench[1];
    let raw = unfiltered.sample(1, 0.01).wrench[1];
    assert_eq!(raw, truth);
    let expected = truth * (1.0 - (-0.5f64).exp());
    assert!((measured - expected).abs() < 1e-9, "{measured} against {expected}");
    for _ in 0..30 {
        p.step(&q(&[0.0; 4]), 0.01);
    }
    assert!((p.sample(2, 0.3).wrench[1] - truth).abs() < 1e-5, "it settles on the true force");
}

#[test]
fn a_tilted_surface_pushes_along_its_own_normal_and_friction_opposes_sliding() {
    let r = planar();
    let tilt = 0.1;
    let tilted = PlantSettings { surface_tilt: Vector3::new(0.0, 0.0, tilt), ..settings(FLOOR) };
    let p = Plant::new(r.model.clone(), r.task, q(&[-0.05, 0.0, 0.0, 0.0]), tilted);
    let f = p.true_force();
    let n = Vector3::new(-tilt.sin(), tilt.cos(), 0.0);
    assert!(f.norm() > 0.0 && (f.normalize() + n).norm() < 1e-12, "{f:?} against −{n:?}");
    assert!((p.true_normal().unwrap() - n).norm() < 1e-12);

    // Sliding along +x pressed 1 mm into a floor: the tool feels friction μf against +x, so
    // it applies +μf along x to the surface.
    let q0 = q(&[1.57, -1.26, -0.52, -0.52]);
    let mut ws = tactus_core::KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(&r.model, &q0);
    let floor_y = ws.tcp_position().y + 0.001;
    let floor = Surface::Plane { point: [0.0, floor_y, 0.0], normal: [0.0, 1.0, 0.0] };
    let j = ws.jacobian.fixed_rows::<2>(0).into_owned();
    let jp = j.transpose() * (j * j.transpose()).try_inverse().unwrap();
    let slide = jp * nalgebra::Vector2::new(0.05, 0.0);
    let rough = PlantSettings { friction: 0.3, ..settings(floor) };
    let mut s = Plant::new(r.model.clone(), r.task, q0, rough);
    s.step(&slide, 0.001);
    let before = s.tcp();
    s.step(&slide, 0.001);
    let moved = s.tcp() - before;
    let f = s.true_force();
    assert!(moved.x > 1e-5, "{moved:?}");
    assert!(f.y < 0.0);
    assert!(f.x > 0.0, "friction {f:?} against motion {moved:?}");
    assert!((f.x - 0.3 * f.y.abs()).abs() < 0.05 * f.y.abs(), "|Ft| = μ|Fn|: {f:?}");
}

#[test]
fn every_error_at_once_is_deterministic_for_a_seed() {
    let r = planar();
    let all = PlantSettings {
        rigid: false,
        stiffness: 1e5,
        contact_damping: 50.0,
        surface_offset: 0.002,
        surface_tilt: Vector3::new(0.0, 0.0, 0.05),
        friction: 0.2,
        servo_stiffness: 200.0,
        servo_bandwidth: 60.0,
        velocity_lag: 0.01,
        state_delay: 1,
        command_delay: 1,
        force_noise: 0.3,
        force_bias: Vector3::new(0.1, 0.5, 0.0),
        force_filter: 0.005,
        ..settings(FLOOR)
    };
    let run = |s: PlantSettings| {
        let mut p = Plant::new(r.model.clone(), r.task, q(&[0.02, 0.0, 0.0, 0.0]), s);
        (0..200)
            .map(|k| {
                p.step(&q(&[-0.3, 0.1, 0.0, 0.0]), 0.001);
                let st = p.sample(k + 1, 0.0);
                (st.q, st.wrench)
            })
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (run(all), run(all), run(PlantSettings { seed: 99, ..all }));
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert!(a.iter().any(|(_, w)| w[1] < -1.0), "the run presses on the surface");
    assert!(a.iter().all(|(q, w)| q.iter().chain(w.iter()).all(|x| x.is_finite())));
}
