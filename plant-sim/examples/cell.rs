//! One robustness cell tick by tick around its touch-down, then where the matrix's largest
//! force error (true force, from `AFTER_TOUCH` after the touch) fell and how the errors of
//! that window spread: `cargo run --release -p tactus-plant --example cell -- SCENARIO
//! 'PLANT_KEY = VALUE;…' [EVERY ['CONTROLLER_KEY = VALUE;…' [SECONDS]]]`.
use tactus_core::control::controller::Variant;
use tactus_plant::robustness;
use tactus_plant::scenario::Runner;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let keys = args.get(1).cloned().unwrap_or_default().replace(';', "\n");
    let every: usize = args.get(2).and_then(|x| x.parse().ok()).unwrap_or(10);
    // Controller keys over the robot config's `[controller]`, `;`-separated (e.g.
    // `contact_speed = 0.00045`).
    let set: toml::Table =
        toml::from_str(&args.get(3).cloned().unwrap_or_default().replace(';', "\n")).expect("controller keys");
    // CELL_ENGINE=1: the engine matrix's base plant (MuJoCo) under the cell's keys.
    let base = if std::env::var_os("CELL_ENGINE").is_some() { robustness::ENGINE_BASE } else { robustness::BASE };
    let mut s = robustness::scenario_on(std::path::Path::new("configs/scenarios"), &args[0], base, &keys, &set)
        .expect("scenario");
    // CELL_PERIOD=SECONDS: the plant's and the controller's period (the matrix's 1 kHz rows).
    if let Some(period) = std::env::var("CELL_PERIOD").ok().and_then(|p| p.parse().ok()) {
        s.period = period;
    }
    if let Some(seconds) = args.get(4).and_then(|x| x.parse().ok()) {
        s.duration = seconds;
    }
    // CELL_WINDOW=FROM,TO (s): every tick in it printed as those of the touch are.
    let window: Option<(f64, f64)> = std::env::var("CELL_WINDOW").ok().and_then(|w| {
        let (a, b) = w.split_once(',')?;
        Some((a.parse().ok()?, b.parse().ok()?))
    });
    let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
    let mut touched: Option<usize> = None;
    let fd = s.setpoint.force.peak();
    // The task row along the normal (z of the spatial task's position rows, y of the planar).
    let normal_row = if s.robot.task.has_orientation() { 2 } else { 1 };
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
        }
        // The window prints before any touch too (a contact detected in free space).
        let in_window = window.is_some_and(|(a, b)| x.t >= a && x.t <= b);
        let near_touch = touched.is_some_and(|t0| k < t0 + (3.0 / s.period) as usize && (k - t0) % every == 0);
        {
            if in_window || near_touch {
                let c = runner.task().controller().contact();
                println!(
                    "{:.3} {} {} d{} true {:.3} meas {:.3} bias {:.3?} off {:.2e} K̂ {:.3e} slope {:?} v_n {:.2e} tcp_n {:.8} ctl_n {:.8} lag {:.2e} r_n {:.2e} {} ω {:.3?} θ {:.4?} τ {:.2?}",
                    x.t,
                    c.phase().name(),
                    x.mode.name(),
                    runner.task().controller().state_delay(),
                    x.true_pressing_force,
                    x.pressing_force,
                    c.bias().as_slice(),
                    x.true_pos_err,
                    c.stiffness(),
                    c.surface_slope(),
                    runner.task().controller().problem().task_rate[normal_row],
                    x.tcp.z.max(x.tcp.y),
                    {
                        let c = runner.task().controller().kinematics().tcp_position();
                        c.z.max(c.y)
                    },
                    (runner.plant().q_commanded() - x.q).amax(),
                    {
                        let p = runner.task().controller().problem();
                        let r = p.task_jacobian * x.omega - p.task_rate;
                        r[normal_row]
                    },
                    x.status.name(),
                    x.omega.as_slice(),
                    x.q.as_slice(),
                    x.tau.as_slice()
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
