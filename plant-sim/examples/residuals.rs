//! Per-tick residuals of a scenario's run, in physical units: their distribution, and the
//! first ticks' statuses. `cargo run --release -p tactus-plant --example residuals -- configs/scenarios/iiwa-point.toml [rnn|noopt|jmpi]`
use tactus_core::control::controller::Variant;
use tactus_plant::scenario::{Runner, Scenario};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scenario = Scenario::load(std::path::Path::new(&args[1])).expect("scenario");
    let variant = match args.get(2).map(String::as_str) {
        Some("noopt") => Variant::Noopt,
        Some("jmpi") => Variant::Jmpi,
        _ => Variant::Rnn,
    };
    let mut runner = Runner::new(&scenario, variant).expect("runner");
    let mut rows = Vec::new();
    let mut late = Vec::new();
    for k in 0..scenario.ticks() {
        let s = runner.tick().expect("tick");
        if k < 5 {
            println!(
                "tick {k}: {:?} {:?} iters {} kkt {:.2e} mode {:?} fault {:?}",
                s.status, s.residuals, s.iterations, s.residual, s.mode, s.fault
            );
        }
        if s.t >= scenario.settle && s.status != tactus_core::wire::messages::TickStatus::Tracking {
            late.push((s.t, s.status));
        }
        rows.push(s.residuals);
    }
    println!("after settling, {} ticks not tracking: {:?}", late.len(), &late[..late.len().min(8)]);
    let pct = |f: &dyn Fn(&tactus_core::control::controller::Residuals) -> f64, name: &str| {
        let mut v: Vec<f64> = rows.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p) as usize];
        println!("{name:<12} p50 {:.2e} p90 {:.2e} p99 {:.2e} max {:.2e}", q(0.5), q(0.9), q(0.99), q(1.0));
    };
    pct(&|r| r.linear, "linear m/s");
    pct(&|r| r.angular, "angular");
    pct(&|r| r.joint_rate, "box rad/s");
    pct(&|r| r.torque_rate, "torque N·m/s");
}
