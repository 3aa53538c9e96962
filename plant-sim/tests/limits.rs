//! The daemon's controller on a long circle: the torque optimisation keeps the iiwa's
//! joints off their angle limits, so the tool stays on its path turn after turn.

use tactus_core::config::scenario::Scenario;
use tactus_core::control::controller::Variant;
use tactus_plant::scenario::Runner;

/// The paper's iiwa circle with the daemon's `[controller]` (configs/iiwa7.toml) and
/// `extra` keys, at 1 kHz for `seconds`.
fn long_circle(extra: &str, seconds: f64) -> Scenario {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let robot: toml::Table =
        toml::from_str(&std::fs::read_to_string(root.join("configs/iiwa7.toml")).expect("config")).expect("TOML");
    let mut controller = robot.get("controller").and_then(|c| c.as_table()).cloned().expect("[controller]");
    controller.insert("period".into(), toml::Value::Float(0.001));
    controller.extend(toml::from_str::<toml::Table>(extra).expect("keys"));
    let mut s =
        Scenario::load_overridden(&root.join("configs/scenarios/iiwa-circle.toml"), &controller, &toml::Table::new())
            .expect("scenario");
    s.period = 0.001;
    s.duration = seconds;
    s
}

/// (worst true position error after 1 s, m; closest approach to an angle limit, rad;
/// mean ‖τ‖ over the first 15 s, N·m).
fn run(s: &Scenario) -> (f64, f64, f64) {
    let mut r = Runner::new(s, Variant::Rnn).expect("runner");
    let limits = s.robot.limits;
    let n = s.robot.model.dof();
    let (mut worst, mut closest, mut tau, mut ticks) = (0.0f64, f64::MAX, 0.0, 0);
    for _ in 0..s.ticks() {
        let x = r.tick().expect("tick");
        if x.t > 1.0 {
            worst = worst.max(x.true_pos_err);
        }
        for i in 0..n {
            closest = closest.min(limits.position_max[i] - x.q[i]).min(x.q[i] - limits.position_min[i]);
        }
        if x.t <= 15.0 {
            tau += x.tau_norm;
            ticks += 1;
        }
    }
    (worst, closest, tau / ticks as f64)
}

#[test]
fn on_a_long_circle_the_joints_keep_off_their_limits_and_the_tool_on_its_path_for_the_same_torque() {
    // Two and a half turns (the circle takes 12.6 s).
    let avoided = run(&long_circle("", 32.0));
    let plain = run(&long_circle("limit_avoidance_gain = 0.0", 32.0));
    println!("(worst path error m, closest to a limit rad, mean ‖τ‖ N·m): avoided {avoided:?}, plain {plain:?}");
    // Without the push, joint 6 reaches its 2 rad limit after 15 s and the six others
    // cannot hold the task: the tool leaves its path by millimetres.
    assert!(plain.1 < 1e-3 && plain.0 > 1e-3, "the unavoided run: {plain:?}");
    // With it, no joint comes within 0.09 rad of its limit, and the path holds to 0.1 mm.
    // (The push grows with the square of the depth into the band, smooth at its edge, so a
    // joint settles deeper than under a push linear in the depth: 0.097 rad from the limit
    // against 0.115, measured.)
    assert!(avoided.1 > 0.09 && avoided.0 < 1e-4, "the avoided run: {avoided:?}");
    // The torque optimisation gives up little for it.
    assert!(avoided.2 <= plain.2 * 1.02, "mean ‖τ‖ {} against {} N·m", avoided.2, plain.2);
}
