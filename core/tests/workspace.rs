//! The arm's workspace: the reach bounds every configuration's TCP and is met by a
//! stretched-out arm; paths are judged whole (circles and arcs exactly, against a dense
//! sampling); orders outside it are refused by name and a far hold point becomes a line at
//! `approach_speed`.

mod common;

use nalgebra::Vector3;
use proptest::prelude::*;
use tactus_core::control::robot::RobotConfig;
use tactus_core::control::setpoint::{ForceProfile, Path, Setpoint, MIN_JERK_PEAK_RATE};
use tactus_core::control::workspace::{CellBox, Outside, Workspace};
use tactus_core::robot::TaskSpace;
use tactus_core::task::{ArmSnapshot, OrderKind, OrderRefusal, Resolved};
use tactus_core::{JointVector, KinematicsWorkspace};

fn tcp_at(robot: &RobotConfig, q: &[f64]) -> Vector3<f64> {
    let mut ws = KinematicsWorkspace::new();
    let mut v = JointVector::zeros();
    v.rows_mut(0, q.len()).copy_from_slice(q);
    ws.compute_pose_and_jacobian(&robot.model, &v);
    ws.tcp_position()
}

#[test]
fn a_stretched_out_arm_reaches_exactly_its_reach() {
    // Both shipped arms are straight at q = 0 (the iiwa points up, the planar arm along x):
    // the bound is tight there.
    for name in ["iiwa7.toml", "iiwa14.toml", "planar4.toml"] {
        let robot = common::robot(name);
        let w = robot.limits.workspace;
        let q = vec![0.0; robot.model.dof()];
        let d = (tcp_at(&robot, &q) - w.shoulder).norm();
        assert!((d - w.reach).abs() < 1e-9, "{name}: stretched TCP {d} m from the shoulder, reach {} m", w.reach);
        eprintln!("{name}: shoulder {:?}, reach {:.4} m", w.shoulder.as_slice(), w.reach);
    }
    // The iiwa's shoulder is its joint 2, 0.34 m above the base.
    let w = common::robot("iiwa7.toml").limits.workspace;
    assert!((w.shoulder - Vector3::new(0.0, 0.0, 0.34)).norm() < 1e-9, "{:?}", w.shoulder);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    #[test]
    fn no_configuration_puts_the_tcp_beyond_the_reach(q in proptest::collection::vec(-3.2f64..3.2, 7)) {
        for name in ["iiwa7.toml", "planar4.toml"] {
            let robot = common::robot(name);
            let w = robot.limits.workspace;
            let n = robot.model.dof();
            let d = (tcp_at(&robot, &q[..n]) - w.shoulder).norm();
            prop_assert!(d <= w.reach + 1e-12, "{name} at {:?}: {d} m beyond reach {}", &q[..n], w.reach);
        }
    }

    #[test]
    fn a_circle_or_arc_is_refused_exactly_when_a_sampled_point_is_outside(
        c in proptest::collection::vec(-1.5f64..1.5, 3),
        radius in 0.01f64..1.0,
        tilt in -1.5f64..1.5,
        start in -7.0f64..7.0,
        sweep in -7.0f64..7.0,
        full in any::<bool>(),
    ) {
        let w = common::robot("iiwa7.toml")
            .limits
            .workspace
            .with_cell(Some(CellBox { min: [-0.9, -0.8, 0.02], max: [0.9, 0.7, 1.4] }));
        let (u, v) = ([1.0, 0.0, 0.0], [0.0, tilt.cos(), tilt.sin()]);
        let centre = [c[0], c[1], c[2]];
        let path = if full {
            Path::Circle { centre, radius, omega: 0.1, phase: 0.0, u, v }
        } else {
            Path::Arc { centre, radius, start, end: start + sweep, duration: 10.0, outside: true, u, v }
        };
        let sp = following(path, 0.0);
        let (a, b) = if full { (0.0, std::f64::consts::TAU) } else { (start, start + sweep) };
        let inside = |p: Vector3<f64>, slack: f64| {
            let cell = w.cell.expect("cell");
            (p - w.shoulder).norm() <= w.reach + slack
                && (0..3).all(|i| p[i] >= cell.min[i] - slack && p[i] <= cell.max[i] + slack)
        };
        let (u, v) = (Vector3::from(u), Vector3::from(v));
        let points: Vec<Vector3<f64>> = (0..=20_000)
            .map(|k| a + (b - a) * k as f64 / 20_000.0)
            .map(|phi| Vector3::from(centre) + (u * phi.cos() + v * phi.sin()) * radius)
            .collect();
        match w.check(&sp, TaskSpace::Spatial) {
            // Accepted: every sampled point is inside.
            Ok(()) => prop_assert!(points.iter().all(|&p| inside(p, 1e-9))),
            // Refused: some point is outside by more than the sampling can miss (a chord of
            // 2π·r/20000 sags by less than 1e-6 m).
            Err(e) => prop_assert!(points.iter().any(|&p| !inside(p, -2e-6)), "{e}"),
        }
    }
}

fn arm_at(tcp: Vector3<f64>, workspace: Workspace, approach_speed: f64) -> ArmSnapshot {
    ArmSnapshot {
        time: 2.0,
        tcp,
        controlling: true,
        has_setpoint: true,
        setpoint: Setpoint::hold(tcp, 0.0, Vector3::z()),
        normal: Vector3::z(),
        force_now: 0.0,
        max_force: 50.0,
        phase: tactus_core::wire::messages::Phase::Free,
        workspace,
        approach_speed,
    }
}

/// A set-point following `path`, pressing `newtons` on a surface of normal z.
fn following(path: Path, newtons: f64) -> Setpoint {
    Setpoint { path, ..Setpoint::hold(Vector3::zeros(), newtons, Vector3::z()) }
}

/// A circle of `radius` about `centre` in the plane of x and `v`.
fn circle(centre: [f64; 3], radius: f64, v: [f64; 3]) -> Path {
    Path::Circle { centre, radius, omega: 0.2, phase: 0.0, u: [1.0, 0.0, 0.0], v }
}

fn point(p: [f64; 3]) -> OrderKind {
    OrderKind::Move(Setpoint::hold(p.into(), 0.0, Vector3::z()))
}

#[test]
fn a_target_beyond_the_reach_is_refused_naming_the_point_its_distance_and_the_reach() {
    let robot = common::robot("iiwa7.toml");
    let tcp = Vector3::new(0.56, -0.068, 0.0458);
    let arm = arm_at(tcp, robot.limits.workspace, 0.05);
    let e = point([1e9, 0.0, 0.0]).resolve(&arm, TaskSpace::Spatial).expect_err("a million kilometres away");
    assert!(matches!(e, OrderRefusal::Outside(Outside::Reach { .. })), "{e:?}");
    assert_eq!(e.to_string(), "target (1e9, 0, 0) is 1e9 m from the shoulder; iiwa7 reaches 1.121 m");
    let e = point([5.0, 5.0, 5.0]).resolve(&arm, TaskSpace::Spatial).expect_err("5 m away");
    assert!(e.to_string().starts_with("target (5, 5, 5) is 8.469 m from the shoulder"), "{e}");
    // Every kind of path is judged whole: a line's end, a circle through the far side.
    let line = following(Path::Line { from: [0.0; 3], to: [1.3, 0.0, 0.3], duration: 5.0 }, 0.0);
    let e = OrderKind::Move(line).resolve(&arm, TaskSpace::Spatial).expect_err("line beyond");
    assert!(e.to_string().starts_with("path.to (1.3, 0, 0.3) is "), "{e}");
    let far_circle = following(circle([0.5, 0.0, 0.05], 0.7, [0.0, 1.0, 0.0]), 0.0);
    let e = OrderKind::Move(far_circle).resolve(&arm, TaskSpace::Spatial).expect_err("circle beyond");
    // Its farthest point is (1.2, 0, 0.05).
    assert!(e.to_string().starts_with("circle (1.2, 0, 0.05) is 1.2"), "{e}");
    // The paper's circle is inside; so is holding where the arm is, wherever that is.
    let paper = following(circle([0.56, -0.168, 0.0458], 0.1, [0.0, 1.0, 0.0]), 5.0);
    assert!(OrderKind::Move(paper).resolve(&arm, TaskSpace::Spatial).is_ok());
    let far = arm_at(Vector3::new(3.0, 0.0, 0.0), robot.limits.workspace, 0.05);
    assert!(OrderKind::Hold.resolve(&far, TaskSpace::Spatial).is_ok(), "a hold is always a way to stop");
}

#[test]
fn the_cell_box_bounds_every_axis_and_a_force_change_on_a_path_outside_it() {
    let robot = common::robot("iiwa7.toml");
    let cell = CellBox { min: [0.2, -0.5, 0.04], max: [0.8, 0.5, 0.8] };
    let arm = arm_at(Vector3::new(0.56, -0.068, 0.0458), robot.limits.workspace.with_cell(Some(cell)), 0.05);
    let e = point([0.56, -0.068, 0.0]).resolve(&arm, TaskSpace::Spatial).expect_err("below the table");
    assert_eq!(e.to_string(), "target reaches z = 0 m, outside [limits] workspace [0.04, 0.8] m");
    let e = point([0.56, 0.6, 0.1]).resolve(&arm, TaskSpace::Spatial).expect_err("beyond the wall");
    assert!(e.to_string().starts_with("target reaches y = 0.6 m"), "{e}");
    assert!(point([0.56, -0.068, 0.1]).resolve(&arm, TaskSpace::Spatial).is_ok());
    // A circle that dips below the box's floor: tilted 45° about x, radius 0.1 from z = 0.1.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let tilted = following(circle([0.5, 0.0, 0.1], 0.1, [0.0, s, s]), 0.0);
    let e = OrderKind::Move(tilted).resolve(&arm, TaskSpace::Spatial).expect_err("dips below");
    assert!(e.to_string().starts_with("circle reaches z = 0.0293 m"), "{e}");
    // A half arc that stays in the upper half of the same circle is inside.
    let upper = Path::Arc {
        centre: [0.5, 0.0, 0.1],
        radius: 0.1,
        start: 0.1,
        end: 3.0,
        duration: 4.0,
        outside: true,
        u: [1.0, 0.0, 0.0],
        v: [0.0, s, s],
    };
    let arc = following(upper, 0.0);
    assert!(OrderKind::Move(arc).resolve(&arm, TaskSpace::Spatial).is_ok());
}

#[test]
fn a_far_hold_point_in_free_space_becomes_a_line_at_approach_speed_and_a_near_one_stays_a_hold() {
    let robot = common::robot("iiwa7.toml");
    let tcp = Vector3::new(0.56, -0.068, 0.0458);
    let arm = arm_at(tcp, robot.limits.workspace, 0.05);
    let Ok(Resolved::Follow { setpoint, approach_to: Some(approach_to), hold: false }) =
        point([0.56, -0.068, 0.2458]).resolve(&arm, TaskSpace::Spatial)
    else {
        panic!("a line that approaches")
    };
    let Path::Line { from, to, duration } = setpoint.path else { panic!("{:?}", setpoint.path) };
    assert_eq!(approach_to, Vector3::from(to), "the task tracks the line's end");
    assert_eq!((Vector3::from(from), to), (tcp, [0.56, -0.068, 0.2458]));
    // The commanded speed peaks at approach_speed, sampled along the line.
    let peak =
        (0..=1000).map(|k| setpoint.sample(2.0 + duration * k as f64 / 1000.0).velocity.norm()).fold(0.0, f64::max);
    assert!((peak - 0.05).abs() < 1e-6, "peak {peak} m/s");
    assert!((duration - MIN_JERK_PEAK_RATE * 0.2 / 0.05).abs() < 1e-12);
    let Ok(Resolved::Follow { setpoint, approach_to: None, .. }) =
        point([0.5605, -0.068, 0.0458]).resolve(&arm, TaskSpace::Spatial)
    else {
        panic!("a near point stays a hold")
    };
    assert!(matches!(setpoint.path, Path::Hold { .. }));
    // Under the paper's force law (approach_speed 0 in the snapshot) the hold is the paper's.
    let paper = arm_at(tcp, robot.limits.workspace, 0.0);
    let Ok(Resolved::Follow { setpoint, approach_to: None, .. }) =
        point([0.56, -0.068, 0.2458]).resolve(&paper, TaskSpace::Spatial)
    else {
        panic!("the paper's hold")
    };
    assert!(matches!(setpoint.path, Path::Hold { .. }));
    // A pressing hold keeps its guarded touch-down (a line would wait for the contact and
    // slide the tool along the surface).
    let pressing = OrderKind::Move(Setpoint::hold(Vector3::new(0.56, -0.068, 0.2458), 5.0, Vector3::z()));
    assert!(matches!(pressing.resolve(&arm, TaskSpace::Spatial), Ok(Resolved::Follow { approach_to: None, .. })));
    let f = ForceProfile::Constant { newtons: 3.0 };
    assert!(matches!(
        OrderKind::Force(f).resolve(&arm, TaskSpace::Spatial),
        Ok(Resolved::Follow { approach_to: None, .. })
    ));
}

#[test]
fn the_planar_arm_is_judged_in_its_plane() {
    let robot = common::robot("planar4.toml");
    let w = robot.limits.workspace;
    let arm = ArmSnapshot { normal: Vector3::y(), ..arm_at(Vector3::new(0.27, 0.04, 0.0), w, 0.05) };
    let planar_point = |p: [f64; 3]| OrderKind::Move(Setpoint::hold(p.into(), 0.0, Vector3::y()));
    let e = planar_point([3.0, 0.0, 0.0]).resolve(&arm, TaskSpace::Planar).expect_err("beyond");
    assert!(e.to_string().starts_with("target (3, 0, 0) is 3 m from the shoulder; planar4 reaches"), "{e}");
    assert!(planar_point([0.3, 0.0, 0.0]).resolve(&arm, TaskSpace::Planar).is_ok());
}

#[test]
fn a_cell_box_in_the_config_is_validated_with_the_field_named() {
    let dir = std::env::temp_dir().join(format!("tactus-workspace-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let urdf = common::config_path("iiwa7.urdf");
    let write = |limits_extra: &str| {
        let text = format!(
            "[robot]\nurdf = \"{}\"\nbase_link = \"iiwa7_link_0\"\ntip_link = \"iiwa7_tool\"\ntask = \"spatial\"\n\
             [limits]\nposition = 2.0\nvelocity = 2.0\ntorque = 10.0\n{limits_extra}\n",
            urdf.display()
        );
        let p = dir.join("robot.toml");
        std::fs::write(&p, text).expect("write");
        RobotConfig::load(&p)
    };
    let ok = write("workspace = { min = [-1.0, -1.0, 0.04], max = [1.0, 1.0, 1.2] }").expect("a valid box");
    assert_eq!(ok.limits.workspace.cell, Some(CellBox { min: [-1.0, -1.0, 0.04], max: [1.0, 1.0, 1.2] }));
    assert!(write("").expect("no box").limits.workspace.cell.is_none());
    let e = write("workspace = { min = [-1.0, -1.0], max = [1.0, 1.0, 1.2] }").expect_err("2 values").to_string();
    assert!(e.contains("`limits.workspace.min`") && e.contains("the task is spatial"), "{e}");
    let e = write("workspace = { min = [-1.0, 1.0, 0.0], max = [1.0, 0.5, 1.2] }").expect_err("inverted").to_string();
    assert!(e.contains("`limits.workspace.max[1]` = 0.5: must be greater than limits.workspace.min[1] = 1"), "{e}");
    let e = write("workspace = { min = [-1.0, -1.0, 0.0], max = [1.0, 1.0, 1.2], maximum = 3 }")
        .expect_err("unknown")
        .to_string();
    assert!(e.contains("maximum"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
