//! What the MuJoCo engine costs per period: the iiwa7 pressing on the table (a 50 g tool
//! on a 2e4 N/m spring, friction 0.3) while joint 1 turns, at 100 Hz and 1 kHz, as mean
//! wall time per period, its 99th percentile and the largest, and their share of the period
//! (the largest is this host's worst stall as much as the engine's):
//! `cargo run --release -p tactus-plant --features mujoco --example engine_cost`.
use tactus_core::control::robot::RobotConfig;
use tactus_core::{JointVector, KinematicsWorkspace};
use tactus_plant::mujoco::MujocoPlant;
use tactus_plant::plant::{EngineKind, PlantSettings, Surface};

fn main() {
    let r = RobotConfig::load(std::path::Path::new("configs/iiwa7.toml")).expect("iiwa7 config");
    let mut q0 = JointVector::zeros();
    q0.rows_mut(0, 7).copy_from_slice(&[-0.118, 0.736, -0.004, -1.574, 0.004, 0.831, -0.909]);
    let start = KinematicsWorkspace::tcp_position_at(&r.model, &q0);
    let table = Surface::Plane { point: [0.0, 0.0, start.z + 5e-4], normal: [0.0, 0.0, 1.0] };
    let settings = PlantSettings {
        engine: EngineKind::Mujoco,
        servo_stiffness: 2e4,
        contact_damping: 6.32,
        friction: 0.3,
        ..PlantSettings::ideal(table, 2e4)
    };
    for rate in [100.0, 1000.0] {
        let period = 1.0 / rate;
        let mut p = MujocoPlant::new(&r, q0, settings, period).expect("engine");
        let mut omega = JointVector::zeros();
        omega[0] = 0.05;
        let periods = (10.0 * rate) as usize;
        let mut costs = Vec::with_capacity(periods);
        for _ in 0..periods {
            p.step(&omega, period);
            costs.push(p.cost_ns().0 as f64);
        }
        let (substeps, h) = p.substeps();
        let mean = costs.iter().sum::<f64>() / periods as f64;
        costs.sort_by(f64::total_cmp);
        let p99 = costs[periods * 99 / 100];
        let max = costs[periods - 1];
        let share = |ns: f64| 100.0 * ns * 1e-9 / period;
        println!(
            "{rate:>6.0} Hz: {substeps} sub-steps of {:.0} µs; per period mean {:.1} µs ({:.1}%), p99 {:.1} µs ({:.1}%), max {:.1} µs ({:.1}%); force {:.2} N",
            h * 1e6,
            mean / 1e3,
            share(mean),
            p99 / 1e3,
            share(p99),
            max / 1e3,
            share(max),
            -p.true_force().z
        );
    }
}
