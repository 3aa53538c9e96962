//! One robustness cell tick by tick around its touch-down, then where the matrix's largest
//! force error (true force, from `AFTER_TOUCH` after the touch) fell and how the errors of
//! that window spread: `cargo run --release -p tactus-plant --example cell -- SCENARIO
//! 'KEY = VALUE' [EVERY]`.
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
    let fd = s.setpoint.force.peak();
    // (time, error, |ω| commanded) of every tick from AFTER_TOUCH after the first true contact.
    let mut settled: Vec<(f64, f64, f64)> = Vec::new();
    for k in 0..s.ticks() {
        let x = runner.tick().expect("tick");
        if touched.is_none() && x.true_force.norm() > 0.0 {
            touched = Some(k);
        }
        if let Some(t0) = touched {
            if k as f64 * s.period >= t0 as f64 * s.period + robustness::AFTER_TOUCH {
                settled.push((x.t, x.true_pressing_force - fd, x.omega.norm()));
            }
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
    let Some(&(worst_t, worst, _)) = settled.iter().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())) else {
        println!("no contact: nothing settled");
        return;
    };
    println!("largest error after settling {worst:+.3} N at {worst_t:.2} s; around it:");
    for (t, e, w) in settled.iter().filter(|(t, _, _)| (t - worst_t).abs() <= 0.15) {
        println!("  {t:.2} {e:+.3} N, |ω| {w:.3} rad/s");
    }
    let mut spread = [0usize; 6];
    for (_, e, _) in &settled {
        spread[((e.abs() / 0.25) as usize).min(5)] += 1;
    }
    println!("ticks by |error| in 0.25 N bins (the last: 1.25 N and more), of {}: {spread:?}", settled.len());
}
