//! The iiwa circle with the daemon's controller (configs/iiwa7.toml) at 1 kHz for 40 s,
//! second by second: network steps (mean, max), tick status counts, tick time, the joint
//! nearest its angle limit, the true position error and the mean ‖τ‖:
//! `cargo run --release -p tactus-plant --example long_circle -- ['KEY = VALUE' ...]`
//! (controller keys, e.g. `'limit_avoidance_gain = 0.0'` to see the joint reach its limit;
//! `SCENARIO=iiwa-point` for the point instead of the circle).
use tactus_core::control::controller::Variant;
use tactus_plant::scenario::Runner;

fn main() {
    let scenario = std::env::var("SCENARIO").unwrap_or_else(|_| "iiwa-circle".into());
    let path = std::path::PathBuf::from(format!("configs/scenarios/{scenario}.toml"));
    let path = path.as_path();
    let robot_text = std::fs::read_to_string("configs/iiwa7.toml").expect("configs/iiwa7.toml");
    let robot: toml::Table = toml::from_str(&robot_text).expect("TOML");
    let mut controller = robot.get("controller").and_then(|c| c.as_table()).cloned().expect("[controller]");
    controller.insert("period".into(), toml::Value::Float(0.001));
    for kv in std::env::args().skip(1) {
        let extra: toml::Table = toml::from_str(&kv).expect("KEY = VALUE");
        controller.extend(extra);
    }
    let mut s = tactus_core::config::scenario::Scenario::load_overridden(path, &controller, &toml::Table::new())
        .expect("scenario");
    s.period = 0.001;
    s.duration = 40.0;
    let mut r = Runner::new(&s, Variant::Rnn).expect("runner");
    let per = 1000;
    let (mut it_sum, mut it_max, mut n) = (0u64, 0u32, 0);
    let mut tau_sum = 0.0;
    let mut statuses = std::collections::BTreeMap::new();
    let mut times = Vec::new();
    for k in 0..s.ticks() {
        let t0 = std::time::Instant::now();
        let x = r.tick().expect("tick");
        times.push(t0.elapsed().as_nanos() as u64);
        let it = r.task().status().solve.map_or(0, |r| r.iterations);
        it_sum += it as u64;
        tau_sum += x.tau_norm;
        it_max = it_max.max(it);
        n += 1;
        *statuses.entry(x.status.name()).or_insert(0) += 1;
        if (k + 1) % per == 0 {
            times.sort();
            let q = x.q;
            let (j, margin) =
                (0..7).map(|i| (i, 2.0 - q[i].abs())).fold((0, f64::MAX), |a, b| if b.1 < a.1 { b } else { a });
            println!("t {:5.1} it mean {:6.1} max {:4} {:?} tick p50 {:.1} p99 {:.1} max {:.1} us; nearest limit j{} {:.4} rad; pos_err {:.2e} tau {:.3}",
                x.t, it_sum as f64 / n as f64, it_max, statuses, times[times.len()/2] as f64/1e3, times[times.len()*99/100] as f64/1e3, *times.last().expect("a tick") as f64/1e3, j, margin, x.true_pos_err, tau_sum / n as f64);
            it_sum = 0;
            it_max = 0;
            tau_sum = 0.0;
            n = 0;
            statuses.clear();
            times.clear();
        }
    }
}
