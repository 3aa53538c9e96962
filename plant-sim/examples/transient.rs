//! The iiwa circle's start: largest errors of the true pose and force from 1 s on, and the
//! torque reduction, with `[controller]` overrides: `cargo run --release -p tactus-plant
//! --example transient -- 'polish = true' 'max_self_motion_rate = 0.5'`.
use tactus_core::control::controller::Variant;
use tactus_plant::scenario::{run, Scenario};

fn main() {
    let keys = std::env::args().skip(1).collect::<Vec<_>>().join("\n");
    let overrides: toml::Table = toml::from_str(&keys).expect("KEY = VALUE arguments");
    let path = std::path::Path::new("configs/scenarios/iiwa-circle.toml");
    let s = Scenario::load_overridden(path, &overrides, &toml::Table::new()).expect("scenario");
    let rnn = run(&s, Variant::Rnn).expect("rnn");
    let noopt = run(&s, Variant::Noopt).expect("noopt");
    let after = |t0: f64| rnn.trace.iter().filter(move |x| x.t >= t0);
    let max = |t0: f64, f: &dyn Fn(&tactus_plant::scenario::Sample) -> f64| after(t0).map(f).fold(0.0, f64::max);
    for t0 in [0.3, 0.5, 1.0] {
        println!(
            "from {t0} s: position {:.2e} m (true {:.2e}), orientation {:.2e} rad, true force {:.3} N",
            max(t0, &|x| x.pos_err),
            max(t0, &|x| x.true_pos_err),
            max(t0, &|x| x.ori_err),
            max(t0, &|x| (x.true_pressing_force - x.target_force).abs())
        );
    }
    println!(
        "Jτ {:.2} vs noopt {:.2}: reduction {:.1}%",
        rnn.metrics.j_tau,
        noopt.metrics.j_tau,
        100.0 * (1.0 - rnn.metrics.j_tau / noopt.metrics.j_tau)
    );
}
