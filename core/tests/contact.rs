//! The contact machine alone, against a one-dimensional surface: tare, guarded approach,
//! detection, the learned stiffness, loss and the bounded search.

use nalgebra::Vector3;
use tactus_core::contact::{ContactEvent, ContactSettings, ContactState, StiffnessMode, TouchDown};
use tactus_core::controller::ControllerSettings;
use tactus_core::messages::Phase;

fn settings() -> ContactSettings {
    ContactSettings { force_filter: 0.0, ..ControllerSettings::default().contact }
}

const N: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);

/// A tool at `height` above a surface at `surface` (m) of stiffness `k` (N/m), moved at the
/// commanded speed each tick; returns the pressing forces seen and the final state.
struct Line {
    height: f64,
    surface: f64,
    stiffness: f64,
}

impl Line {
    fn force(&self) -> Vector3<f64> {
        // The force the tool applies: −n·f, f pressing.
        -N * (self.stiffness * (self.surface - self.height)).max(0.0)
    }
}

fn run(
    c: &mut ContactState,
    s: &ContactSettings,
    line: &mut Line,
    fd: f64,
    period: f64,
    ticks: usize,
) -> Vec<(f64, ContactEvent, f64)> {
    let mut out = Vec::new();
    for _ in 0..ticks {
        let f = line.force();
        c.sense(s, &f, period);
        let cmd = c.normal_speed(s, &N, line.height, Some(0.01), fd, 0.0, 8.0, 0.1, period);
        line.height += cmd.speed * period;
        out.push((-N.dot(&f), cmd.event, cmd.speed));
    }
    out
}

#[test]
fn a_tare_removes_the_free_space_bias_and_a_loaded_sensor_refuses() {
    let s = settings();
    let mut c = ContactState::new(&s);
    let bias = Vector3::new(0.3, -0.2, 0.5);
    c.start_tare(&s);
    let mut events = Vec::new();
    for _ in 0..s.tare_samples {
        events.push(c.sense(&s, &bias, 0.01));
    }
    assert_eq!(events.last(), Some(&ContactEvent::Tared));
    assert!(events[..events.len() - 1].iter().all(|e| *e == ContactEvent::None));
    assert!((c.bias() - bias).norm() < 1e-12 && c.force().norm() < 1e-12);
    c.start_tare(&s);
    let loaded = Vector3::new(0.0, 0.0, -(s.max_free_force + 1.0));
    let last = (0..s.tare_samples).map(|_| c.sense(&s, &loaded, 0.01)).last();
    assert_eq!(last, Some(ContactEvent::SensorLoaded));
    assert!((c.bias() - bias).norm() < 1e-12, "a refused tare keeps the old bias");
}

#[test]
fn the_approach_is_fast_to_the_margin_then_slow_and_never_deeper_than_the_search() {
    let s = settings();
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let far = c.normal_speed(&s, &N, 0.05, Some(0.01), 5.0, 0.0, 8.0, 0.1, 0.01);
    assert!((far.speed + s.approach_speed).abs() < 1e-12, "{far:?}");
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let near = c.normal_speed(&s, &N, 0.005, Some(0.01), 5.0, 0.0, 8.0, 0.1, 0.01);
    assert!((near.speed + s.contact_speed).abs() < 1e-12, "{near:?}");
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let gone = c.normal_speed(&s, &N, -(0.01 + s.max_search_depth + 1e-4), Some(0.01), 5.0, 0.0, 8.0, 0.1, 0.01);
    assert_eq!((gone.event, gone.speed), (ContactEvent::Vanished, 0.0));
}

#[test]
fn on_any_stiffness_the_touch_down_is_gentle_and_the_learned_loop_settles() {
    let s = settings();
    for (period, k) in [(0.01, 300.0), (0.01, 1e3), (0.01, 1e4), (0.01, 1e5), (0.01, 1e6), (0.001, 1e6), (0.001, 300.0)]
    {
        let mut c = ContactState::new(&s);
        c.begin(&s, true, true);
        let mut line = Line { height: 0.02, surface: 0.0, stiffness: k };
        let fd = 5.0;
        let ticks = (20.0 / period) as usize;
        let trace = run(&mut c, &s, &mut line, fd, period, ticks);
        let touch = trace.iter().position(|(_, e, _)| *e == ContactEvent::Touched).expect("touched");
        assert_eq!(c.phase(), Phase::Contact, "k {k}");
        let peak = trace.iter().map(|(f, _, _)| *f).fold(0.0, f64::max);
        let settle = touch + (1.5 / period) as usize;
        let worst = trace[settle..].iter().map(|(f, _, _)| (f - fd).abs()).fold(0.0, f64::max);
        println!("T {period} s, k {k:.0e} N/m: touch at {:.2} s, peak {peak:.2} N, error after 1.5 s {worst:.2e} N, K̂ {:.3e}", touch as f64 * period, c.stiffness());
        assert!(worst < 0.05, "k {k}: settled within 1.5 s of the touch: {worst} N");
        assert!((c.stiffness() - k).abs() < 0.3 * k, "k {k}: learned {}", c.stiffness());
        // One period at the contact speed presses k·v·T beyond the detection force.
        let bound = s.contact_force + 2.0 * k * s.contact_speed * period;
        assert!(peak <= fd.max(bound) * 1.05, "k {k}: peak {peak} N");
    }
}

#[test]
fn a_vanished_surface_is_searched_for_no_deeper_than_max_search_depth() {
    let s = settings();
    let mut c = ContactState::new(&s);
    c.begin(&s, true, true);
    let mut line = Line { height: 0.012, surface: 0.0, stiffness: 1e4 };
    run(&mut c, &s, &mut line, 5.0, 0.01, 2000);
    assert_eq!(c.phase(), Phase::Contact);
    // The part is taken away.
    line.surface = -1.0;
    let lost_at = line.height;
    let trace = run(&mut c, &s, &mut line, 5.0, 0.01, 4000);
    assert!(trace.iter().any(|(_, e, _)| *e == ContactEvent::Lost));
    let vanished = trace.iter().position(|(_, e, _)| *e == ContactEvent::Vanished).expect("gave up");
    assert_eq!(trace[vanished].2, 0.0);
    assert!(lost_at - line.height <= s.max_search_depth + 0.01, "searched {} m", lost_at - line.height);
}

#[test]
fn the_paper_mode_asks_for_the_force_law_from_the_first_tick() {
    let s = ContactSettings { touch_down: TouchDown::ForceLaw, stiffness_mode: StiffnessMode::Fixed, ..settings() };
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let cmd = c.normal_speed(&s, &N, 0.02, None, 5.0, 0.0, 8.0, 0.1, 0.01);
    assert!((cmd.speed + 8.0 * 5.0 / s.stiffness).abs() < 1e-12, "{cmd:?}");
}
