//! One robustness cell tick by tick around its touch-down: `cargo run --release -p
//! tactus-plant --example cell -- SCENARIO 'KEY = VALUE' [EVERY]`.
use tactus_core::controller::Variant;
use tactus_plant::robustness;
use tactus_plant::scenario::Runner;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let keys = args.get(1).cloned().unwrap_or_default().replace(';', "\n");
    let every: usize = args.get(2).and_then(|x| x.parse().ok()).unwrap_or(10);
    let s = robustness::scenario(std::path::Path::new("configs/scenarios"), &args[0], &keys).expect("scenario");
    let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
    let mut touched: Option<usize> = None;
    for k in 0..s.ticks() {
        let x = runner.tick().expect("tick");
        if touched.is_none() && x.true_force.norm() > 0.0 {
            touched = Some(k);
        }
        if let Some(t0) = touched {
            if k < t0 + (3.0 / s.period) as usize && (k - t0) % every == 0 {
                let c = runner.task().controller().contact();
                println!(
                    "{:.3} {} {} true {:.3} meas {:.3} K̂ {:.3e} slope {:?} v_n {:.2e} tcp_n {:.5} {}",
                    x.t,
                    c.phase().name(),
                    x.mode.name(),
                    x.true_pressing_force,
                    x.pressing_force,
                    c.stiffness(),
                    c.surface_slope(),
                    runner.task().controller().problem().task_rate[if s.robot.task.has_orientation() { 2 } else { 1 }],
                    x.tcp.z.max(x.tcp.y),
                    x.status.name()
                );
            }
        }
    }
}
