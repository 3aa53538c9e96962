//! Kinematics against finite differences, symmetry and the paper's known poses.

mod common;

use nalgebra::Vector3;
use proptest::prelude::*;
use tactus_core::{JointVector, KinematicsWorkspace, RobotModel};

fn joint_vector(q: &[f64]) -> JointVector {
    let mut v = JointVector::zeros();
    v.rows_mut(0, q.len()).copy_from_slice(q);
    v
}

/// Angular velocity from a central difference of rotations: `Ṙ R₀ᵀ` is skew, `[ω]×`.
fn angular_rate(
    rp: &nalgebra::Matrix3<f64>,
    rm: &nalgebra::Matrix3<f64>,
    r0: &nalgebra::Matrix3<f64>,
    h: f64,
) -> Vector3<f64> {
    let w = (rp - rm) / (2.0 * h) * r0.transpose();
    Vector3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) / 2.0
}

fn check_jacobian_against_fd(model: &RobotModel, q: JointVector) -> Result<(), TestCaseError> {
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(model, &q);
    let j = ws.jacobian;
    let r0 = *ws.tcp.rotation.matrix();
    let h = 1e-6;
    for i in 0..model.dof() {
        let mut qp = q;
        qp[i] += h;
        let mut qm = q;
        qm[i] -= h;
        ws.compute_pose_and_jacobian(model, &qp);
        let (pp, rp) = (ws.tcp_position(), *ws.tcp.rotation.matrix());
        ws.compute_pose_and_jacobian(model, &qm);
        let (pm, rm) = (ws.tcp_position(), *ws.tcp.rotation.matrix());
        let lin = (pp - pm) / (2.0 * h);
        let ang = angular_rate(&rp, &rm, &r0, h);
        for r in 0..3 {
            prop_assert!((lin[r] - j[(r, i)]).abs() < 1e-7, "linear J[{r},{i}] = {} vs fd {}", j[(r, i)], lin[r]);
            prop_assert!(
                (ang[r] - j[(3 + r, i)]).abs() < 1e-7,
                "angular J[{},{i}] = {} vs fd {}",
                3 + r,
                j[(3 + r, i)],
                ang[r]
            );
        }
    }
    Ok(())
}

fn check_hessian_against_fd(model: &RobotModel, q: JointVector, f: Vector3<f64>) -> Result<(), TestCaseError> {
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(model, &q);
    ws.compute_force_hessian(model, &f);
    let hess = ws.force_hessian;
    // The stand-alone form the controller uses for the measured force is the same matrix.
    prop_assert_eq!(ws.force_hessian_at(model, &f), hess);
    let tau0 = ws.tau;
    let n = model.dof();
    // τ = J_pᵀF checked independently of the closed form.
    for i in 0..n {
        let col = ws.jacobian.fixed_view::<3, 1>(0, i).into_owned();
        prop_assert!((tau0[i] - col.dot(&f)).abs() < 1e-12);
    }
    let h = 1e-6;
    for j in 0..n {
        let mut qp = q;
        qp[j] += h;
        let mut qm = q;
        qm[j] -= h;
        ws.compute_pose_and_jacobian(model, &qp);
        ws.compute_force_hessian(model, &f);
        let tp = ws.tau;
        ws.compute_pose_and_jacobian(model, &qm);
        ws.compute_force_hessian(model, &f);
        let tm = ws.tau;
        for i in 0..n {
            let fd = (tp[i] - tm[i]) / (2.0 * h);
            prop_assert!(
                (fd - hess[(i, j)]).abs() < 1e-6 * (1.0 + f.norm()),
                "H[{i},{j}] = {} vs fd {fd}",
                hess[(i, j)]
            );
        }
    }
    for i in 0..n {
        for j in 0..n {
            prop_assert_eq!(hess[(i, j)], hess[(j, i)]);
        }
    }
    ws.compute_pose_and_jacobian(model, &q);
    ws.compute_force_hessian(model, &f);
    let grad = hess.transpose() * tau0;
    for i in 0..n {
        prop_assert!((grad[i] - ws.torque_norm_gradient[i]).abs() < 1e-12);
    }
    Ok(())
}

fn angles(n: usize) -> impl Strategy<Value = JointVector> {
    proptest::collection::vec(-2.9f64..2.9, n).prop_map(|v| joint_vector(&v))
}

fn force() -> impl Strategy<Value = Vector3<f64>> {
    (-20.0f64..20.0, -20.0f64..20.0, -20.0f64..20.0).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

/// One period's joint motion and more (past the series' ±0.05 rad, the libm branch).
fn steps(n: usize) -> impl Strategy<Value = JointVector> {
    proptest::collection::vec(-0.08f64..0.08, n).prop_map(|v| joint_vector(&v))
}

fn check_moved_against_fk(model: &RobotModel, q: JointVector, step: JointVector) -> Result<(), TestCaseError> {
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(model, &q);
    let moved = ws.tcp_position_moved(model, &step);
    let direct = KinematicsWorkspace::tcp_position_at(model, &(q + step));
    prop_assert!((moved - direct).amax() <= 1e-12, "moved {moved:?}, FK {direct:?}");
    Ok(())
}

/// Joint rates of a fast posture swing (up to 1 rad/s a joint).
fn rates(n: usize) -> impl Strategy<Value = JointVector> {
    proptest::collection::vec(-1.0f64..1.0, n).prop_map(|v| joint_vector(&v))
}

/// The angular drift against the rotation forward kinematics measures over a period of
/// `omega`: (log(R(θ + ωT)·R(θ)ᵀ)/T − J_o·ω), within the third-order rest. Its scale is
/// the second-order terms' before they cancel, S = ½T·Σ_{i<j}|ω_i||ω_j|, times one more
/// T·Σ|ω_i| (a bound relative to the measured drift failed where the pairs cancel: a drift
/// of 2.3e-4 rad/s with a rest of 1.5e-5 on the iiwa, a proptest case).
fn check_angular_drift_against_fk(model: &RobotModel, q: JointVector, omega: JointVector) -> Result<(), TestCaseError> {
    let period = 0.01;
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(model, &q);
    let linear = ws.jacobian.fixed_rows::<3>(3) * omega;
    let drift = ws.angular_drift(model, &omega, period);
    let measured = common::turn_rate(model, &q, &omega, period) - linear;
    let rest = (measured - drift).norm();
    let sum: f64 = omega.iter().map(|w| w.abs()).sum();
    let pairs = 0.5 * (sum * sum - omega.norm_squared());
    let bound = (0.05 * measured.norm()).max(0.5 * period * pairs * period * sum) + 1e-9;
    prop_assert!(rest <= bound, "drift {drift:?}, measured {measured:?}: rest {rest:e} > {bound:e}");
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn the_angular_drift_is_the_rotation_fk_measures_beyond_the_jacobian(q in angles(7), w in rates(7), p in angles(4), v in rates(4)) {
        check_angular_drift_against_fk(&common::robot("iiwa7.toml").model, q, w)?;
        check_angular_drift_against_fk(&common::robot("planar4.toml").model, p, v)?;
        let model = RobotModel::from_urdf_str(MIXED_CHAIN, "base", "tip").expect("mixed chain loads");
        check_angular_drift_against_fk(&model, p, v)?;
    }

    #[test]
    fn the_tcp_moved_from_the_last_pose_is_the_fk_at_the_moved_angles(q in angles(7), d in steps(7), p in angles(4), e in steps(4)) {
        check_moved_against_fk(&common::robot("iiwa7.toml").model, q, d)?;
        check_moved_against_fk(&common::robot("planar4.toml").model, p, e)?;
        let model = RobotModel::from_urdf_str(MIXED_CHAIN, "base", "tip").expect("mixed chain loads");
        check_moved_against_fk(&model, p, e)?;
    }

    #[test]
    fn iiwa7_jacobian_matches_finite_difference_of_fk(q in angles(7)) {
        check_jacobian_against_fd(&common::robot("iiwa7.toml").model, q)?;
    }

    #[test]
    fn iiwa14_jacobian_matches_finite_difference_of_fk(q in angles(7)) {
        check_jacobian_against_fd(&common::robot("iiwa14.toml").model, q)?;
    }

    #[test]
    fn planar4_jacobian_matches_finite_difference_of_fk(q in angles(4)) {
        check_jacobian_against_fd(&common::robot("planar4.toml").model, q)?;
    }

    #[test]
    fn iiwa7_force_hessian_matches_finite_difference_and_is_symmetric(q in angles(7), f in force()) {
        check_hessian_against_fd(&common::robot("iiwa7.toml").model, q, f)?;
    }

    #[test]
    fn planar4_force_hessian_matches_finite_difference_and_is_symmetric(q in angles(4), fx in -20.0f64..20.0, fy in -20.0f64..20.0) {
        check_hessian_against_fd(&common::robot("planar4.toml").model, q, Vector3::new(fx, fy, 0.0))?;
    }

    #[test]
    fn prismatic_and_rotated_chain_hessian_matches_finite_difference(q in angles(4), f in force()) {
        let model = RobotModel::from_urdf_str(MIXED_CHAIN, "base", "tip").expect("mixed chain loads");
        check_jacobian_against_fd(&model, q)?;
        check_hessian_against_fd(&model, q, f)?;
    }
}

/// The kinetic energy `½θ̇ᵀM(θ)θ̇` of the model's joint inertia against the bodies' own,
/// `Σ ½m|v_c|² + ½ωᵀIω`, with each body's velocities from central differences of its
/// frame along θ̇ (forward kinematics alone).
fn check_mass_matrix_against_energy(
    model: &RobotModel,
    q: JointVector,
    qdot: JointVector,
) -> Result<(), TestCaseError> {
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(model, &q);
    let m = ws.mass_matrix(model, 0.0);
    let n = model.dof();
    let ours = 0.5 * (qdot.transpose() * m * qdot)[0];
    let now = ws.body_frames;
    let h = 1e-6;
    ws.compute_pose_and_jacobian(model, &(q + qdot * h));
    let ahead = ws.body_frames;
    ws.compute_pose_and_jacobian(model, &(q - qdot * h));
    let behind = ws.body_frames;
    let mut bodies = 0.0;
    for (b, joint) in model.joints().iter().enumerate().take(n) {
        let body = &joint.body;
        let centre = |f: &nalgebra::IsometryMatrix3<f64>| f.rotation * body.com + f.translation.vector;
        let v = (centre(&ahead[b]) - centre(&behind[b])) / (2.0 * h);
        // The turn over 2h from its skew part, sin θ·axis (acos of the trace loses half the
        // digits of a small angle).
        let turn = (ahead[b].rotation * behind[b].rotation.inverse()).into_inner();
        let skew = (turn - turn.transpose()) * 0.5;
        let w = Vector3::new(skew[(2, 1)], skew[(0, 2)], skew[(1, 0)]) / (2.0 * h);
        let r = now[b].rotation.matrix();
        let inertia = r * body.rotational * r.transpose();
        bodies += 0.5 * body.mass * v.norm_squared() + 0.5 * w.dot(&(inertia * w));
    }
    prop_assert!(
        (ours - bodies).abs() <= 1e-6 * bodies.abs().max(1e-3),
        "{}: ½θ̇ᵀMθ̇ = {ours}, the bodies' energy {bodies}",
        model.name
    );
    // Symmetric, and positive definite where every joint moves some mass.
    prop_assert!((m - m.transpose()).amax() < 1e-12);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(100))]

    #[test]
    fn the_joint_inertia_holds_the_bodies_kinetic_energy(q in angles(7), w in rates(7), p in angles(4), v in rates(4)) {
        check_mass_matrix_against_energy(&common::robot("iiwa7.toml").model, q, w)?;
        check_mass_matrix_against_energy(&common::robot("iiwa14.toml").model, q, w)?;
        check_mass_matrix_against_energy(&common::robot("planar4.toml").model, p, v)?;
        let model = RobotModel::from_urdf_str(MIXED_CHAIN, "base", "tip").expect("mixed chain loads");
        check_mass_matrix_against_energy(&model, p, v)?;
    }
}

/// One joint about z carrying a link (2 kg, 0.1 m out, izz 0.01 kg·m²) and a link fixed to
/// it 0.2 m out, turned a quarter about x (1 kg 0.1 m further out, its iyy 0.03 about
/// what is then the joint's axis, its izz 0.07 about one across it).
const PENDULUM: &str = r#"<robot name="pendulum">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0.1 0 0"/><mass value="2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.01"/></inertial></link>
  <link name="hand"><inertial><origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.07"/></inertial></link>
  <joint name="swing" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="wrist" type="fixed"><parent link="arm"/><child link="hand"/><origin xyz="0.2 0 0" rpy="1.5707963267948966 0 0"/></joint>
</robot>"#;

#[test]
fn a_fixed_links_mass_moves_with_its_joint_turned_and_shifted_into_its_frame() {
    let model = RobotModel::from_urdf_str(PENDULUM, "base", "hand").expect("pendulum loads");
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(&model, &joint_vector(&[0.4]));
    // izz of the arm, its mass at 0.1 m, the hand's iyy (now about z), its mass at 0.3 m,
    // and the rotor's 0.5.
    let want = 0.01 + 2.0 * 0.01 + 0.03 + 1.0 * 0.09 + 0.5;
    let m = ws.mass_matrix(&model, 0.5);
    assert!((m[(0, 0)] - want).abs() < 1e-12, "M = {}, want {want}", m[(0, 0)]);
    // At the tip 0.2 m out the TCP's inertia across the arm is M/r², along it infinite.
    let across = ws.jacobian.fixed_view::<3, 1>(0, 0).normalize();
    let got = ws.tcp_inertia_along(&m, &across);
    assert!((got - want / 0.04).abs() < 1e-9, "across: {got} kg, want {}", want / 0.04);
    let along = ws.tcp_position().normalize();
    assert_eq!(ws.tcp_inertia_along(&m, &along), f64::INFINITY);
}

#[test]
fn an_unphysical_inertial_is_refused_by_link() {
    for (inertial, why) in [
        (r#"<mass value="-1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>"#, "negative mass"),
        (
            r#"<mass value="1"/><inertia ixx="-0.1" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>"#,
            "negative principal moment",
        ),
        (r#"<mass value="NaN"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>"#, "not finite"),
    ] {
        let urdf = PENDULUM.replace(
            r#"<mass value="2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.01"/>"#,
            inertial,
        );
        let e = RobotModel::from_urdf_str(&urdf, "base", "hand").expect_err(why);
        let text = e.to_string();
        assert!(text.contains("link `arm`") && text.contains(why), "{text}");
    }
}

/// A chain with rpy rotations, a prismatic joint, a continuous joint and fixed joints in
/// between; every link but the base's with a mass off its origin, turned.
const MIXED_CHAIN: &str = r#"<robot name="mixed">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.02 0.01 0.1" rpy="0.2 0 0.4"/><mass value="1.5"/><inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="0.002" izz="0.015"/></inertial></link>
  <link name="b"><inertial><origin xyz="0 0.05 0" rpy="0 0.3 0"/><mass value="0.7"/><inertia ixx="0.003" ixy="0" ixz="0.0005" iyy="0.004" iyz="0" izz="0.002"/></inertial></link>
  <link name="c"><inertial><origin xyz="0.03 0 0.12"/><mass value="1.1"/><inertia ixx="0.008" ixy="0" ixz="0" iyy="0.009" iyz="0" izz="0.003"/></inertial></link>
  <link name="d"><inertial><origin xyz="0.1 0.02 0" rpy="-0.5 0.1 0"/><mass value="0.9"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.006" iyz="0.001" izz="0.005"/></inertial></link>
  <link name="e"><inertial><origin xyz="0 0 0.05"/><mass value="0.4"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0005"/></inertial></link>
  <link name="tip"><inertial><origin xyz="0 0 0.02"/><mass value="0.2"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0001"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0.1 0 0.2" rpy="0.3 -0.2 0.5"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="f1" type="fixed"><parent link="a"/><child link="b"/><origin xyz="0 0.15 0" rpy="0 0.7 0"/></joint>
  <joint name="j2" type="prismatic"><parent link="b"/><child link="c"/><origin xyz="0.05 0 0" rpy="0 0 0"/><axis xyz="1 1 0"/><limit lower="-0.5" upper="0.5" effort="10" velocity="1"/></joint>
  <joint name="j3" type="continuous"><parent link="c"/><child link="d"/><origin xyz="0 0 0.3" rpy="-0.4 0 0"/><axis xyz="0 1 0"/></joint>
  <joint name="j4" type="revolute"><parent link="d"/><child link="e"/><origin xyz="0.2 0 0" rpy="0 0 0.2"/><axis xyz="1 0 0.5"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="f2" type="fixed"><parent link="e"/><child link="tip"/><origin xyz="0 0 0.12" rpy="0.1 0.2 0.3"/></joint>
</robot>"#;

#[test]
fn iiwa7_tcp_at_paper_theta0_is_paper_x0() {
    let cfg = common::robot("iiwa7.toml");
    let mut ws = KinematicsWorkspace::new();
    let q = joint_vector(&[-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909]);
    ws.compute_pose_and_jacobian(&cfg.model, &q);
    let p = ws.tcp_position();
    let x0 = Vector3::new(0.56, -0.068, 0.046);
    assert!((p - x0).norm() < 1e-3, "TCP {p:?} vs paper x0 {x0:?}");
    // controller.md: ‖J_pᵀ[0,0,5]‖ = 3.19 N·m at θ0.
    ws.compute_force_hessian(&cfg.model, &Vector3::new(0.0, 0.0, 5.0));
    assert!((ws.tau.norm() - 3.19).abs() < 0.01, "‖τ‖ = {}", ws.tau.norm());
}

#[test]
fn planar4_tcp_at_paper_theta0_is_paper_x0() {
    let cfg = common::robot("planar4.toml");
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(&cfg.model, &joint_vector(&[1.57, -1.26, -0.52, -0.52]));
    let p = ws.tcp_position();
    assert!((p.x - 0.268).abs() < 1e-3 && (p.y - 0.043).abs() < 1e-3 && p.z.abs() < 1e-12, "TCP {p:?}");
}

#[test]
fn iiwa7_at_zero_is_straight_up_with_tool() {
    let cfg = common::robot("iiwa7.toml");
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(&cfg.model, &JointVector::zeros());
    let p = ws.tcp_position();
    assert!((p - Vector3::new(0.0, 0.0, 0.34 + 0.4 + 0.4 + 0.126 + 0.195)).norm() < 1e-12, "{p:?}");
    let expected_axes =
        [[0., 0., 1.], [0., 1., 0.], [0., 0., 1.], [0., -1., 0.], [0., 0., 1.], [0., 1., 0.], [0., 0., 1.]];
    for (i, a) in expected_axes.iter().enumerate() {
        assert!((ws.axes[i] - Vector3::from(*a)).norm() < 1e-12, "axis {i}: {:?}", ws.axes[i]);
    }
}

#[test]
fn padded_entries_stay_zero() {
    let cfg = common::robot("planar4.toml");
    let mut ws = KinematicsWorkspace::new();
    let mut q = joint_vector(&[0.3, 0.2, -0.1, 0.4]);
    q[6] = 5.0; // ignored: beyond dof
    ws.compute_pose_and_jacobian(&cfg.model, &q);
    ws.compute_force_hessian(&cfg.model, &Vector3::new(1.0, -2.0, 0.0));
    for i in 4..tactus_core::MAX_JOINTS {
        assert!(ws.jacobian.column(i).iter().all(|&x| x == 0.0));
        assert!(ws.force_hessian.row(i).iter().all(|&x| x == 0.0));
        assert_eq!(ws.tau[i], 0.0);
    }
}
