//! Joint rates and torques of one robustness cell over a time window: `cargo run --release
//! -p tactus-plant --example joints -- SCENARIO 'KEY = VALUE' FROM TO [EVERY]`.
use tactus_core::control::controller::Variant;
use tactus_plant::robustness;
use tactus_plant::scenario::Runner;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let keys = args.get(1).cloned().unwrap_or_default().replace(';', "\n");
    let from: f64 = args.get(2).and_then(|x| x.parse().ok()).unwrap_or(0.0);
    let to: f64 = args.get(3).and_then(|x| x.parse().ok()).unwrap_or(f64::INFINITY);
    let every: usize = args.get(4).and_then(|x| x.parse().ok()).unwrap_or(1);
    let s = robustness::scenario(std::path::Path::new("configs/scenarios"), &args[0], &keys).expect("scenario");
    let n = s.robot.model.dof();
    let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
    for k in 0..s.ticks() {
        let x = runner.tick().expect("tick");
        if x.t >= from && x.t <= to && k % every == 0 {
            let w: Vec<String> = (0..n).map(|i| format!("{:+.3}", x.omega[i])).collect();
            let tau: Vec<String> = (0..n).map(|i| format!("{:+.2}", x.tau[i])).collect();
            println!(
                "{:.3} F {:.3} ω [{}] τ [{}] {} lin {:.2e} it {}",
                x.t,
                x.true_pressing_force,
                w.join(" "),
                tau.join(" "),
                x.status.name(),
                x.residuals.linear,
                x.iterations
            );
        }
    }
}
