//! A press the torque limit forbids (40 N on the planar point asks ~12 N·m of joint 1):
//! `cargo run --release -p tactus-plant --example torque_press -- 'stiffness = 1e5'`.
use tactus_core::control::controller::Variant;
use tactus_core::control::setpoint::ForceProfile;
use tactus_plant::scenario::Runner;

fn main() {
    let keys = std::env::args().nth(1).unwrap_or_default().replace(';', "\n");
    let dir = std::path::Path::new("configs/scenarios");
    let mut s = tactus_plant::robustness::scenario(dir, "planar-point", &keys).expect("scenario");
    s.setpoint.force = ForceProfile::Constant { newtons: 40.0 };
    let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
    let limit = s.robot.limits.torque_max[0];
    let mut worst: f64 = 0.0;
    for k in 0..s.ticks() {
        let x = runner.tick().expect("tick");
        worst = worst.max(x.tau.amax());
        if k % 2000 == 0 || x.fault != tactus_core::wire::messages::Fault::None && k % 200 == 0 {
            println!(
                "{:.3} F {:.2} τmax {:.3} (limit {limit}) {} {}",
                x.t,
                x.true_pressing_force,
                x.tau.amax(),
                x.mode.name(),
                x.fault.name()
            );
        }
    }
    println!(
        "largest |τ| {worst:.3} N·m, {:.1}% of the limit; reflexes {}",
        100.0 * worst / limit,
        runner.task().status().reflexes
    );
}
