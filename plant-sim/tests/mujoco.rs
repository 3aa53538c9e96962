//! The MuJoCo engine against the project's own kinematics and against physics: the same
//! TCP as the model at every pose, servos that track the integrated command, a press whose
//! true force, sensor reading and spring agree, and the same run twice to the bit.
#![cfg(feature = "mujoco")]

use std::path::PathBuf;
use tactus_core::control::robot::RobotConfig;
use tactus_core::{JointVector, KinematicsWorkspace};
use tactus_plant::mujoco::MujocoPlant;
use tactus_plant::plant::{EngineKind, PlantSettings, Surface};

fn robot(name: &str) -> RobotConfig {
    RobotConfig::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../configs/{name}.toml")))
        .expect("loads")
}

fn q(v: &[f64]) -> JointVector {
    let mut q = JointVector::zeros();
    q.rows_mut(0, v.len()).copy_from_slice(v);
    q
}

/// The engine's plant with stiff servos and a 2e4 N/m tool.
fn engine(surface: Surface) -> PlantSettings {
    PlantSettings {
        engine: EngineKind::Mujoco,
        servo_stiffness: 2e4,
        contact_damping: 6.3,
        ..PlantSettings::ideal(surface, 2e4)
    }
}

const IIWA_Q0: [f64; 7] = [-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909];

/// A scenario of the engine matrix: `name` on its base plant (MuJoCo) with the cell's
/// `[plant]` keys and these `[controller]` keys over the robot's.
fn engine_cell(name: &str, keys: &str, controller: &toml::Table) -> tactus_plant::scenario::Scenario {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    tactus_plant::robustness::scenario_on(&dir, name, tactus_plant::robustness::ENGINE_BASE, keys, controller)
        .expect("scenario")
}

/// [`engine_cell`] run at 1 kHz (the matrix's `-1k` rows) for `seconds`.
fn engine_cell_1khz(
    name: &str,
    keys: &str,
    controller: &toml::Table,
    seconds: f64,
) -> tactus_plant::scenario::Scenario {
    let mut s = engine_cell(name, keys, controller);
    s.period = 0.001;
    s.duration = seconds;
    s
}

/// No reflex, no faulted tick, no limit broken.
fn assert_unfaulted(c: &tactus_plant::robustness::CellFigures) {
    assert_eq!((c.reflexes, c.fault_ticks, c.limit_violations), (0, 0, 0), "{c:?}");
}

#[test]
fn the_engines_tcp_is_the_models_at_every_pose() {
    for (name, q0) in
        [("iiwa7", IIWA_Q0.to_vec()), ("iiwa14", IIWA_Q0.to_vec()), ("planar4", vec![1.57, -1.26, -0.52, -0.52])]
    {
        let r = robot(name);
        for k in 0..20 {
            // Poses spread over the joint ranges, deterministically.
            let pose: Vec<f64> = q0.iter().enumerate().map(|(i, x)| x + 0.6 * ((k * 7 + i * 3) as f64).sin()).collect();
            let p = MujocoPlant::new(&r, q(&pose), engine(Surface::None), 0.01).expect("engine");
            let want = KinematicsWorkspace::tcp_position_at(&r.model, &q(&pose));
            let got = p.tcp();
            assert!((got - want).norm() < 1e-9, "{name} pose {k}: engine TCP {got:?}, model {want:?}");
        }
    }
}

#[test]
fn the_models_joint_inertia_and_tcp_inertia_are_mujocos_at_every_pose() {
    for (name, q0) in
        [("iiwa7", IIWA_Q0.to_vec()), ("iiwa14", IIWA_Q0.to_vec()), ("planar4", vec![1.57, -1.26, -0.52, -0.52])]
    {
        let r = robot(name);
        let n = r.model.dof();
        for (k, armature) in [0.0, 0.1, 0.35].into_iter().cycle().take(12).enumerate() {
            let pose: Vec<f64> = q0.iter().enumerate().map(|(i, x)| x + 0.6 * ((k * 5 + i * 3) as f64).sin()).collect();
            // A rigid tool of no mass to speak of: the arm's links and rotors alone.
            let mut settings = PlantSettings { rigid: true, ..engine(Surface::None) };
            settings.dynamics.tool_mass = 1e-12;
            settings.dynamics.armature = armature;
            let p = MujocoPlant::new(&r, q(&pose), settings, 0.01).expect("engine");
            let theirs = p.joint_inertia().expect("mj_fullM");
            let mut ws = KinematicsWorkspace::new();
            ws.compute_pose_and_jacobian(&r.model, &q(&pose));
            let ours = ws.mass_matrix(&r.model, armature);
            let scale = (0..n).map(|i| theirs[i * n + i]).fold(0.0, f64::max);
            for i in 0..n {
                for j in 0..n {
                    let (a, b) = (ours[(i, j)], theirs[i * n + j]);
                    assert!((a - b).abs() < 1e-9 * scale, "{name} pose {k}: M[{i}][{j}] ours {a}, MuJoCo's {b}");
                }
            }
            // The TCP's inertia along a direction from MuJoCo's matrix, inverted here.
            let m = nalgebra::DMatrix::from_row_slice(n, n, &theirs);
            let direction = nalgebra::Vector3::new(0.3, -0.5, 0.8).normalize();
            let direction = if name == "planar4" { nalgebra::Vector3::new(0.6, 0.8, 0.0) } else { direction };
            let lever = ws.jacobian.fixed_rows::<3>(0).columns(0, n).transpose() * direction;
            let want = 1.0 / lever.dot(&(m.try_inverse().expect("invertible") * &lever));
            let got = ws.tcp_inertia_along(&ours, &direction);
            // (M agrees to 1e-9 of its scale; its inverse amplifies that by its condition.)
            assert!((got - want).abs() < 1e-6 * want, "{name} pose {k}: TCP inertia ours {got} kg, MuJoCo's {want} kg");
        }
        // The figure engine.md quotes: the arm at the circle's start pose with the engine's
        // rotor inertia, pressing down (planar: along y).
        let mut ws = KinematicsWorkspace::new();
        ws.compute_pose_and_jacobian(&r.model, &q(&q0));
        let down = if name == "planar4" { nalgebra::Vector3::y() } else { nalgebra::Vector3::z() };
        let inertia = ws.tcp_inertia_along(&ws.mass_matrix(&r.model, 0.1), &down);
        println!("{name} at its start pose, armature 0.1 kg·m²: {inertia:.2} kg at the TCP along the press");
    }
}

#[test]
fn the_servos_follow_the_integrated_command_in_free_space() {
    let r = robot("iiwa7");
    let mut p = MujocoPlant::new(&r, q(&IIWA_Q0), engine(Surface::None), 0.01).expect("engine");
    let omega = q(&[0.1, -0.1, 0.1, 0.1, -0.1, 0.1, 0.2]);
    for _ in 0..100 {
        p.step(&omega, 0.01);
    }
    let err = (p.q() - p.q_commanded()).amax();
    // A damped servo tracking a ramp lags by a little; well under a milliradian here.
    assert!(err < 1e-3, "the arm trails its set-point by {err} rad after 1 s");
    let moved = (p.q() - q(&IIWA_Q0)).amax();
    assert!((moved - 0.2).abs() < 2e-3, "joint 7 moved {moved} rad of the commanded 0.2");
}

#[test]
fn a_press_on_the_table_is_the_springs_force_and_the_sensor_reads_it() {
    let r = robot("iiwa7");
    let start = KinematicsWorkspace::tcp_position_at(&r.model, &q(&IIWA_Q0));
    // The table 1 mm above the tool's tip: the spring (2e4 N/m) in series with the
    // servos presses with less than 20 N, and more than zero.
    let table = Surface::Plane { point: [0.0, 0.0, start.z + 1e-3], normal: [0.0, 0.0, 1.0] };
    let mut p = MujocoPlant::new(&r, q(&IIWA_Q0), engine(table), 0.01).expect("engine");
    for _ in 0..200 {
        p.step(&JointVector::zeros(), 0.01);
    }
    let f = p.true_force();
    assert!(p.in_contact(), "the tip touches the table");
    // The tool pushes the table down (into -n).
    assert!(f.z < -1.0 && f.z > -20.0, "true force {f:?}");
    assert!(f.xy().norm() < 1e-3 * f.z.abs() + 1e-6, "a still press has no friction: {f:?}");
    let s = p.sensor_force();
    assert!((s - f).norm() < 1e-3 * f.norm(), "at rest the sensor reads the contact force: {s:?} vs {f:?}");
    // The tip stands on the table (to the contact's softness), the spring carries the rest.
    assert!((p.tcp().z - (start.z + 1e-3)).abs() < 1e-4, "tip at {} m, table at {} m", p.tcp().z, start.z + 1e-3);
}

#[test]
fn two_runs_are_the_same_to_the_bit() {
    let r = robot("iiwa7");
    let start = KinematicsWorkspace::tcp_position_at(&r.model, &q(&IIWA_Q0));
    let table = Surface::Plane { point: [0.0, 0.0, start.z + 1e-3], normal: [0.0, 0.0, 1.0] };
    let run = || {
        let mut p =
            MujocoPlant::new(&r, q(&IIWA_Q0), PlantSettings { friction: 0.3, ..engine(table) }, 0.01).expect("engine");
        let omega = q(&[0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        for _ in 0..100 {
            p.step(&omega, 0.01);
        }
        (*p.q(), p.true_force(), p.sensor_force())
    };
    assert_eq!(run(), run());
}

#[test]
fn at_rest_in_free_space_the_sensor_reads_nothing_on_every_arm() {
    for (name, q0) in
        [("iiwa7", IIWA_Q0.to_vec()), ("iiwa14", IIWA_Q0.to_vec()), ("planar4", vec![1.57, -1.26, -0.52, -0.52])]
    {
        let r = robot(name);
        let mut p = MujocoPlant::new(&r, q(&q0), engine(Surface::None), 0.001).expect("engine");
        let mut worst = 0.0f64;
        for _ in 0..500 {
            p.step(&JointVector::zeros(), 0.001);
            worst = worst.max(p.sensor_force().norm());
        }
        assert!(worst < 1e-6, "{name}: the still arm's sensor read {worst} N");
        assert!((p.q() - q(&q0)).amax() < 1e-9, "{name}: the still arm moved");
    }
}

#[test]
fn a_rigid_tool_presses_through_the_servos_alone() {
    let r = robot("iiwa7");
    let start = KinematicsWorkspace::tcp_position_at(&r.model, &q(&IIWA_Q0));
    let table = Surface::Plane { point: [0.0, 0.0, start.z + 1e-4], normal: [0.0, 0.0, 1.0] };
    let mut p =
        MujocoPlant::new(&r, q(&IIWA_Q0), PlantSettings { rigid: true, ..engine(table) }, 0.01).expect("engine");
    for _ in 0..100 {
        p.step(&JointVector::zeros(), 0.01);
    }
    let f = p.true_force();
    // 0.1 mm into the table against servos of 2e4 N·m/rad: a force of some newtons, the
    // arm deflected away from its set-point by it.
    assert!(f.z < -0.5, "true force {f:?}");
    assert!((p.q() - p.q_commanded()).amax() > 1e-6, "the servos yield to the contact");
    assert!((p.sensor_force() - f).norm() < 1e-3 * f.norm(), "sensor {:?} vs {f:?}", p.sensor_force());
}

#[test]
fn the_daemons_controller_holds_a_press_on_the_engine() {
    use tactus_plant::robustness::run_cell;
    let s = engine_cell("iiwa-point", "", &toml::Table::new());
    let c = run_cell(&s, "base").expect("the cell runs");
    assert_eq!(c.engine, "mujoco");
    assert_unfaulted(&c);
    // The true force after settling, on an arm with mass, a tool on its spring, friction.
    assert!(c.max_force_err_n <= 0.1 && c.rms_force_err_n <= 0.05, "{c:?}");
    assert!(c.force_step_rms_n <= 0.01, "a still press has no limit cycle: {c:?}");
}

#[test]
fn a_rigid_tool_on_the_servos_touches_down_and_presses() {
    use tactus_plant::robustness::run_cell;
    // The servos' stiffness unknown to the controller, the touch at contact_speed (0.4 mm/s):
    // before the lag taken back at the halt was the free approach's alone, this touch cycled
    // 0.05 → 0.6 → 1.1 N every three ticks and never confirmed a contact.
    let unknown: toml::Table = toml::from_str("servo_stiffness = 0.0").expect("keys");
    let mut s = engine_cell("iiwa-point", "rigid = true", &unknown);
    s.duration = 32.0;
    let slow = run_cell(&s, "rigid, servos unknown").expect("the cell runs");
    // Known (the matrix's premise), the touch goes at the speed the servos' stiffness allows:
    // the last centimetre took 25 s before.
    let mut s = engine_cell("iiwa-point", "rigid = true", &toml::Table::new());
    s.duration = 8.0;
    let fast = run_cell(&s, "rigid").expect("the cell runs");
    assert!(slow.descent_s.is_some_and(|d| d > 20.0), "{slow:?}");
    assert!(fast.descent_s.is_some_and(|d| d < 4.0), "from 1 cm to settled: {fast:?}");
    // The peak: at contact_speed barely over Fd (5.15 N); at the servos' bound within the
    // issue's touch-down limit of 2 × Fd (7.46 N on a pyramidal friction cone, 7.64 N on the
    // elliptic one the engine takes now: the overtravel of the halt's periods on a tool with
    // no spring).
    assert!(slow.peak_n <= 1.5 * slow.force_n, "{slow:?}");
    assert!(fast.peak_n <= 2.0 * fast.force_n, "{fast:?}");
    for c in [&slow, &fast] {
        assert_unfaulted(c);
        assert!(c.max_force_err_n <= 0.2, "{c:?}");
    }
}

#[test]
fn the_iiwa_circle_on_the_engine_meets_every_target_of_the_matrix() {
    use tactus_plant::robustness::{run_cell, targets_missed};
    // The base cell: a 50 g tool on 2e4 N/m, friction 0.3, servos of 2e4 N·m/rad. With the
    // limit avoidance's push linear in the depth, the posture swing stopped at the band's
    // edge pressed the tool 1.66 N over 5 N; the touch-down took 3.4 s from 1 cm at 8 ×
    // contact_speed. That was at μ = 0.05, where the self-motion runs twice as fast as at
    // the config's 0.1 (at 0.1 the linear push meets the targets too): the cell runs at
    // both, so the push's shape is judged on the faster swing.
    for keys in ["", "mu = 0.05"] {
        let set: toml::Table = toml::from_str(keys).expect("keys");
        let s = engine_cell("iiwa-circle", "", &set);
        let c = run_cell(&s, "tool 2e4 N/m").expect("the cell runs");
        assert_eq!(targets_missed(&c), Vec::<String>::new(), "{keys}: {c:?}");
    }
}

#[test]
fn a_sliding_tip_stays_on_the_surface_at_1_khz() {
    use tactus_plant::robustness::run_cell;
    // The base tool (50 g on 2e4 N/m, friction 0.3) drawn round the circle at 1 kHz: each
    // period's mean contact force is ten sub-steps' mean. When MuJoCo's friction drove the
    // slip to rest in the normal's two sub-steps, the solver bought that friction with normal
    // force and threw the tip off every 4–5 sub-steps, and the period mean alternated 4.1 /
    // 6.2 N (tick-to-tick change 1.9 N RMS, error 2.1 N) while the flange read 5.1 N steady.
    // At 20 ms friction 0.3 slid clean, 0.6 still bounced in the posture's fast swings
    // (0.35 N tick to tick); at 50 ms both are clean.
    for friction in ["friction = 0.3", "friction = 0.6"] {
        let s = engine_cell_1khz("iiwa-circle", friction, &toml::Table::new(), 25.0);
        let c = run_cell(&s, &format!("tool 2e4 N/m at 1 kHz, {friction}")).expect("the cell runs");
        assert_unfaulted(&c);
        assert!(c.force_step_rms_n <= 0.05, "the tip bounces: {c:?}");
        assert!(c.max_force_err_n <= 1.0 && c.rms_force_err_n <= 0.3, "{c:?}");
    }
}

#[test]
fn a_touch_that_knows_its_tool_and_arm_meets_the_surface_within_a_second_at_1_khz() {
    use tactus_plant::robustness::{run_cell, targets_missed};
    // The base cell at 1 kHz. Told the tool's 2e4 N/m and the drives' rotor inertia, the
    // touch goes at what the arm's run-on into the spring allows (about 15 mm/s): 1 cm to
    // settled in under 1 s, every target met. Not told them (tool_stiffness 0), it keeps
    // 8 × contact_speed (3.2 mm/s): 3.4 s.
    let known = engine_cell_1khz("iiwa-circle", "", &toml::Table::new(), 12.0);
    let c = run_cell(&known, "tool 2e4 N/m at 1 kHz").expect("the cell runs");
    assert_eq!(targets_missed(&c), Vec::<String>::new(), "{c:?}");
    assert!(c.descent_s.is_some_and(|d| d <= 1.0), "{c:?}");
    let unknown: toml::Table = toml::from_str("tool_stiffness = 0.0").expect("keys");
    let s = engine_cell_1khz("iiwa-circle", "", &unknown, 12.0);
    let c = run_cell(&s, "tool unknown at 1 kHz").expect("the cell runs");
    assert!(c.descent_s.is_some_and(|d| d > 2.0), "as fast with the tool unknown: {c:?}");
}

#[test]
fn soft_servos_press_after_a_lost_touch_at_1_khz() {
    use tactus_plant::robustness::run_cell;
    // Servos of 2e3 N·m/rad: the first touch's reading (1.2 N, the arm's momentum) is more
    // than the halted set-point presses, and the dwell loses it. The search's servo lag,
    // read while the press was still on under the release force and taken back at the next
    // halt, unloaded every touch after (0.2–1.2 N for the whole run, RMS error 4.5 N).
    let s = engine_cell_1khz("iiwa-circle", "servo_stiffness = 2e3", &toml::Table::new(), 12.0);
    let c = run_cell(&s, "soft servos at 1 kHz").expect("the cell runs");
    assert_unfaulted(&c);
    assert!(c.touch_to_settle_s.is_some_and(|t| t <= 3.0), "never pressed: {c:?}");
    assert!(c.rms_force_err_n <= 0.3, "{c:?}");
}

#[test]
fn a_rigid_tool_that_bounces_off_the_table_at_1_khz_settles_on_it() {
    use tactus_plant::robustness::run_cell;
    // The rigid tool meets the table with the arm's momentum and springs back off it. The
    // first halt took the free approach's servo lag back; every halt after took back the
    // bounce's (the set-point had run on 5–11 µm while the arm sprang back) and lifted the
    // set-point off the table again: one-tick readings of 1.3–6.9 N every five to nine
    // ticks for 50 s, never a confirmed touch.
    let s = engine_cell_1khz("iiwa-circle", "rigid = true", &toml::Table::new(), 16.0);
    let c = run_cell(&s, "rigid tool at 1 kHz").expect("the cell runs");
    assert_unfaulted(&c);
    assert!(c.detected_s.is_some(), "the touch was never confirmed: {c:?}");
    assert!(c.touch_to_settle_s.is_some(), "never settled: {c:?}");
}

#[test]
fn the_tare_reads_the_arms_acceleration_not_the_set_points() {
    use tactus_core::control::controller::Variant;
    use tactus_plant::scenario::Runner;
    // The planar line starts 8 cm off its path: the set-point's joints step to their
    // 2 rad/s limit in one tick and then move at constant rate, while the flange follows
    // through the servos at about 20 m/s² for 30 ms. Judged by the set-point's acceleration
    // the tare took those ticks' readings, and the 50 g tool's inertia, 0.88 N, became the
    // sensor's bias (the press then sat 0.15–0.25 N under its 1 N for the whole run).
    let mut s = engine_cell("planar-line", "", &toml::Table::new());
    s.duration = 1.5;
    let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
    for _ in 0..s.ticks() {
        runner.tick().expect("tick");
    }
    let contact = runner.task().controller().contact();
    assert!(!contact.taring(), "the tare never ended");
    let bias = contact.bias();
    assert!(bias.norm() < 0.1, "the tare read the tool's inertia as a bias: {bias:?} N");
}

#[test]
fn a_tip_at_an_angle_to_the_normal_meets_the_surface_with_more_than_its_mass() {
    use tactus_plant::robustness::run_cell;
    // The planar line's 2e3 N/m tool: 50 g on a spring along an axis 63° off the normal. The
    // tip moves only along its axis, so the surface stops it as 0.05 / cos² = 0.25 kg; at the
    // 20 mm/s its mass alone allowed (impact m·v/T within Fd = 1 N) it read 7.4 N over the
    // period it touched in and bounced off three times.
    let mut s = engine_cell("planar-line", "stiffness = 2e3\ncontact_damping = 0.632", &toml::Table::new());
    s.duration = 5.0;
    let c = run_cell(&s, "tool 2e3 N/m").expect("the cell runs");
    assert!(c.touch_s.is_some(), "never touched: {c:?}");
    assert!(c.peak_n <= 2.0 * c.force_n, "the tip's impact: peak {} N: {c:?}", c.peak_n);
    assert_unfaulted(&c);
}

#[test]
fn a_touch_read_above_the_margin_that_falls_away_is_approached_again() {
    use tactus_plant::robustness::run_cell;
    // The planar line starts 8 cm off its path with its joints at their 2 rad/s limit, and
    // the 50 g tool's swing reads 1.5 N on the sensor 4.6 cm above the surface (0.04 s in):
    // a touch, halted, that falls away in the dwell. Searched for as a lost surface at the
    // touch's speed from there, the search gave up at max_search_depth and the tool never
    // touched in 60 s; approached again, it touches the real surface. Read above the
    // surface's margin, that touch is no contact until its dwell confirms it: the contact is
    // detected at the real touch (it was at 0.04 s, the swing's).
    let mut s = engine_cell("planar-line", "", &toml::Table::new());
    s.duration = 8.0;
    let c = run_cell(&s, "tool 2e4 N/m").expect("the cell runs");
    assert!(c.touch_s.is_some_and(|t| t < 5.0), "never touched: {c:?}");
    let (touch, detected) = (c.touch_s.unwrap_or(f64::NAN), c.detected_s.unwrap_or(f64::NAN));
    assert!((detected - touch).abs() < 0.1, "the contact detected at {detected} s, the touch at {touch} s: {c:?}");
    assert_unfaulted(&c);
}
