//! One robustness cell under small changes of where the surface is (the touch's phase in
//! the period): `cargo run --release -p tactus-plant --example sensitivity -- SCENARIO 'KEYS' [STEP_M [CONTACT_SPEED]]`.
use tactus_plant::robustness;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let keys = args.get(1).cloned().unwrap_or_default().replace(';', "\n");
    let dir = std::path::Path::new("configs/scenarios");
    let step: f64 = args.get(2).and_then(|x| x.parse().ok()).unwrap_or(1e-6);
    let mut cells = Vec::new();
    for k in 0..10 {
        let offset = -0.02 - step * k as f64;
        let cell = format!("{keys}\nsurface_offset = {offset}");
        let mut s = robustness::scenario(dir, &args[0], &cell).expect("scenario");
        if let Some(v) = args.get(3).and_then(|x| x.parse().ok()) {
            s.controller.contact_speed = v;
        }
        cells.push(robustness::run_cell(&s, &format!("offset {offset}")).expect("cell"));
    }
    print!("{}", robustness::table(&cells));
}
