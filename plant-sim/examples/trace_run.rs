//! Prints a scenario run tick by tick (time, mode, fault, true and measured pressing force,
//! TCP, command norm): `cargo run --release -p tactus-plant --example trace_run -- FILE
//! [--set KEY=VALUE]... [--plant KEY=VALUE]... [--every N]`.
use tactus_core::control::controller::Variant;
use tactus_plant::scenario::{Runner, Scenario};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mut set, mut plant, mut every) = (toml::Table::new(), toml::Table::new(), 1usize);
    let mut i = 1;
    while i + 1 < args.len() {
        match args[i].as_str() {
            "--set" => set.extend(toml::from_str::<toml::Table>(&args[i + 1]).expect("KEY=VALUE")),
            "--plant" => plant.extend(toml::from_str::<toml::Table>(&args[i + 1]).expect("KEY=VALUE")),
            "--every" => every = args[i + 1].parse().expect("N"),
            other => panic!("unknown argument {other}"),
        }
        i += 2;
    }
    let scenario = Scenario::load_overridden(std::path::Path::new(&args[0]), &set, &plant).expect("scenario");
    let mut runner = Runner::new(&scenario, Variant::Rnn).expect("runner");
    println!(
        "t_s mode fault retreating true_n measured_n target_n tcp_x tcp_y tcp_z omega_norm status phase stiffness v_z"
    );
    for k in 0..scenario.ticks() {
        let s = runner.tick().expect("tick");
        if k % every == 0 {
            println!(
                "{:.3} {} {} {} {:.3} {:.3} {:.3} {:.5} {:.5} {:.5} {:.4} {} {} {:.3e} {:.2e}",
                s.t,
                s.mode.name(),
                s.fault.name(),
                s.retreating,
                s.true_pressing_force,
                s.pressing_force,
                s.target_force,
                s.tcp.x,
                s.tcp.y,
                s.tcp.z,
                s.omega.norm(),
                s.status.name(),
                runner.task().controller().contact().phase().name(),
                runner.task().controller().contact().stiffness(),
                runner.task().controller().problem().task_rate[2]
            );
        }
    }
}
