//! The iiwa7 tick of `benches/controller.rs` ("point, 1 s in"), timed as the minimum and
//! median of many short batches: on a noisy VM the minimum is what the code costs.
//! Then the same tick with the caches evicted before each. Run: `cargo run --release -p
//! tactus-core --example tick_floor`.

use nalgebra::Vector3;
use std::path::PathBuf;
use std::time::Instant;
use tactus_core::control::controller::{Controller, TickInput};
use tactus_core::control::robot::RobotConfig;
use tactus_core::control::setpoint::Setpoint;
use tactus_core::control::settings::ControllerSettings;
use tactus_core::JointVector;

fn main() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/iiwa7.toml");
    let cfg = RobotConfig::load(&path).expect("config");
    let section = ControllerSettings::load(&path).expect("section");
    let period = 0.01;
    let ctl = Controller::configure(&cfg, section.validate(&path).expect("valid"));
    let mut q = JointVector::zeros();
    q.rows_mut(0, 7).copy_from_slice(&[-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909]);
    let sp = Setpoint::hold(Vector3::new(0.56, -0.068, 0.046), 5.0, Vector3::z());
    let normal = Vector3::from(sp.normal);
    let surface = sp.sample(0.0).position;
    let mut input = TickInput { time: 0.0, q, force: Vector3::zeros() };
    let mut active = ctl.activate(&input, sp).expect("activates");
    for k in 0..100 {
        let out = active.tick(&input);
        q += out.omega * period;
        let p = active.kinematics().tcp_position();
        let depth = -(p - surface).dot(&normal);
        let force = if depth > 0.0 { -normal * (1000.0 * depth) } else { Vector3::zeros() };
        input = TickInput { time: (k + 1) as f64 * period, q, force };
    }
    let batch = 20;
    let mut copies: Vec<_> = (0..batch).map(|_| active.clone()).collect();
    let mut per_tick = Vec::new();
    for _ in 0..20_000 {
        for c in copies.iter_mut() {
            *c = active.clone();
        }
        let t = Instant::now();
        for c in copies.iter_mut() {
            std::hint::black_box(c.tick(std::hint::black_box(&input)));
        }
        per_tick.push(t.elapsed().as_secs_f64() * 1e6 / batch as f64);
    }
    println!("iiwa7 tick (point, 1 s in): {}", summary(&mut per_tick));

    // The same tick after a sweep through 64 MiB (twice this VM's L3) between
    // ticks: its code and data come from memory, as they may in a loop whose CPU ran the
    // plant and the host's other guests between ticks.
    let mut sweep = vec![0u8; 64 << 20];
    let mut cold = Vec::new();
    for round in 0..2_000 {
        let mut c = active.clone();
        for (i, b) in sweep.iter_mut().enumerate().step_by(64) {
            *b = b.wrapping_add((i ^ round) as u8);
        }
        std::hint::black_box(&sweep);
        let t = Instant::now();
        std::hint::black_box(c.tick(std::hint::black_box(&input)));
        cold.push(t.elapsed().as_secs_f64() * 1e6);
    }
    println!("the same tick, caches evicted: {}", summary(&mut cold));
}

/// `min …, p10 …, median … µs` of `samples` (µs), sorted in place.
fn summary(samples: &mut [f64]) -> String {
    samples.sort_by(f64::total_cmp);
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q) as usize];
    format!("min {:.2} µs, p10 {:.2}, median {:.2} µs", at(0.0), at(0.1), at(0.5))
}
