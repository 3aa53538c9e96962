//! The contact machine alone, against a one-dimensional surface: tare, guarded approach,
//! detection, the learned stiffness, loss and the bounded search.

use nalgebra::Vector3;
use tactus_core::control::contact::{ContactEvent, ContactState, StiffnessMode, TouchDown};
use tactus_core::control::settings::ControllerSettings;
use tactus_core::wire::messages::Phase;

fn settings() -> ControllerSettings {
    ControllerSettings { force_filter: 0.0, ..ControllerSettings::default() }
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

/// One tick: the reading `f` sensed, the normal speed for the press `fd` (margin 1 cm,
/// k = 8/s, at most 0.1 m/s), the tool moved by it.
fn step(
    c: &mut ContactState,
    s: &ControllerSettings,
    line: &mut Line,
    f: &Vector3<f64>,
    fd: f64,
    period: f64,
) -> tactus_core::control::contact::NormalCommand {
    c.sense(s, f, period);
    let cmd = c.normal_speed(
        s,
        &N,
        &(N * line.height),
        &Vector3::zeros(),
        line.height,
        Some(0.01),
        fd,
        0.0,
        8.0,
        0.1,
        period,
    );
    line.height += cmd.speed * period;
    cmd
}

fn run(
    c: &mut ContactState,
    s: &ControllerSettings,
    line: &mut Line,
    fd: f64,
    period: f64,
    ticks: usize,
) -> Vec<(f64, ContactEvent, f64)> {
    let mut out = Vec::new();
    for _ in 0..ticks {
        let f = line.force();
        let cmd = step(c, s, line, &f, fd, period);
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
    let far = c.normal_speed(&s, &N, &(N * 0.05), &Vector3::zeros(), 0.05, Some(0.01), 5.0, 0.0, 8.0, 0.1, 0.01);
    assert!((far.speed + s.approach_speed).abs() < 1e-12, "{far:?}");
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let near = c.normal_speed(&s, &N, &(N * 0.005), &Vector3::zeros(), 0.005, Some(0.01), 5.0, 0.0, 8.0, 0.1, 0.01);
    assert!((near.speed + s.contact_speed).abs() < 1e-12, "{near:?}");
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let gone = c.normal_speed(
        &s,
        &N,
        &(N * -(0.01 + s.max_search_depth + 1e-4)),
        &Vector3::zeros(),
        -(0.01 + s.max_search_depth + 1e-4),
        Some(0.01),
        5.0,
        0.0,
        8.0,
        0.1,
        0.01,
    );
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
        let ticks = (35.0 / period) as usize;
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
fn a_soft_surface_speeds_the_touch_up_and_a_stiff_or_noisy_one_does_not() {
    // `contact_speed` is slow enough for the rigid table (a period presses K·v·T); on 1000
    // N/m the contact force lies 1 mm deep, 2.5 s at 0.4 mm/s. Once a quiet sensor shows the
    // force rising slowly, the touch speeds up (at most 8×) while a period adds at most a
    // tenth of the contact force; on a stiff surface, or read by a noisy sensor, it does not.
    let s = settings();
    let (v, period, threshold) = (s.contact_speed, 0.01, s.contact_force);
    for (k, speeds_up) in [(300.0, true), (1e3, true), (1e4, true), (1e5, false), (1e6, false)] {
        let mut c = ContactState::new(&s);
        c.begin(&s, true, true);
        // 0.2 mm above the margin: the approach's fast stretch is one tick.
        let mut line = Line { height: 0.0102, surface: 0.0, stiffness: k };
        let trace = run(&mut c, &s, &mut line, 5.0, period, 6000);
        let touch = trace.iter().position(|(_, e, _)| *e == ContactEvent::Touched).expect("touched");
        let first = trace.iter().position(|(f, _, _)| *f > 0.0).expect("a force");
        let rise = &trace[first..touch];
        let fastest = rise.iter().map(|(_, _, speed)| -speed).fold(0.0, f64::max);
        let step = rise.windows(2).map(|w| w[1].0 - w[0].0).fold(0.0, f64::max);
        let took = (touch - first) as f64 * period;
        let slow_took = threshold / (k * v);
        println!("k {k:.0e} N/m: fastest {:.2} mm/s, largest step {step:.3} N, force to touch {took:.2} s (at contact_speed {slow_took:.2} s)", fastest * 1e3);
        assert!(fastest <= 8.0 * v * (1.0 + 1e-9), "k {k}: {fastest} m/s");
        assert!(step <= (0.1 * threshold * 1.25 * 1.25).max(k * v * period) * 1.01, "k {k}: a tick added {step} N");
        if speeds_up {
            assert!(fastest >= 2.0 * v, "k {k}: the touch kept {fastest} m/s");
            if k <= 1e3 {
                assert!(took <= 0.5 * slow_took, "k {k}: {took} s from the first force to the touch");
            }
        } else {
            assert!(fastest <= v * (1.0 + 1e-9), "k {k}: {fastest} m/s on a stiff surface");
        }
    }
    // A noisy sensor (0.3 N, filtered) keeps the slow touch on the softest surface too.
    let s = ControllerSettings { force_filter: 0.01, ..settings() };
    let mut c = ContactState::new(&s);
    c.begin(&s, true, true);
    let mut line = Line { height: 0.0102, surface: 0.0, stiffness: 1e3 };
    let mut deepest_speed = 0.0_f64;
    let mut seed = 0x2545_F491_4F6C_DD1Du64;
    for _ in 0..4000 {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        let mut f = line.force();
        f.z += 0.3 * 3f64.sqrt() * (2.0 * (seed >> 11) as f64 / (1u64 << 53) as f64 - 1.0);
        let approaching = c.phase() == Phase::Approach && line.height < 0.0099;
        let cmd = step(&mut c, &s, &mut line, &f, 5.0, period);
        if approaching && c.phase() == Phase::Approach {
            deepest_speed = deepest_speed.max(-cmd.speed);
        }
    }
    assert_eq!(c.phase(), Phase::Contact);
    assert!(deepest_speed <= v * (1.0 + 1e-9), "noisy: {deepest_speed} m/s");
}

#[test]
fn a_vanished_surface_is_searched_for_no_deeper_than_max_search_depth() {
    let s = settings();
    let mut c = ContactState::new(&s);
    c.begin(&s, true, true);
    let mut line = Line { height: 0.012, surface: 0.0, stiffness: 1e4 };
    run(&mut c, &s, &mut line, 5.0, 0.01, 3250);
    assert_eq!(c.phase(), Phase::Contact);
    // The part is taken away.
    line.surface = -1.0;
    let lost_at = line.height;
    let trace = run(&mut c, &s, &mut line, 5.0, 0.01, 7000);
    assert!(trace.iter().any(|(_, e, _)| *e == ContactEvent::Lost));
    let vanished = trace.iter().position(|(_, e, _)| *e == ContactEvent::Vanished).expect("gave up");
    assert_eq!(trace[vanished].2, 0.0);
    assert!(lost_at - line.height <= s.max_search_depth + 0.01, "searched {} m", lost_at - line.height);
}

#[test]
fn the_paper_mode_asks_for_the_force_law_from_the_first_tick() {
    let s = ControllerSettings { touch_down: TouchDown::ForceLaw, stiffness_mode: StiffnessMode::Fixed, ..settings() };
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let cmd = c.normal_speed(&s, &N, &(N * 0.02), &Vector3::zeros(), 0.02, None, 5.0, 0.0, 8.0, 0.1, 0.01);
    assert!((cmd.speed + 8.0 * 5.0 / s.stiffness).abs() < 1e-12, "{cmd:?}");
}

/// `run` against a sensor that reports the force `delay` ticks late and adds `noise` N
/// (deterministic, uniform in ±√3·noise: standard deviation `noise`), the surface drifting
/// `drift` m/s along the normal.
#[allow(clippy::too_many_arguments)]
fn run_imperfect(
    c: &mut ContactState,
    s: &ControllerSettings,
    line: &mut Line,
    fd: f64,
    period: f64,
    ticks: usize,
    delay: usize,
    noise: f64,
    drift: f64,
) -> Vec<f64> {
    let mut seen = std::collections::VecDeque::from(vec![Vector3::zeros(); delay + 1]);
    let mut seed = 0x2545_F491_4F6C_DD1Du64;
    let mut out = Vec::new();
    for _ in 0..ticks {
        seen.push_back(line.force());
        let mut f = seen.pop_front().expect("delay line");
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        f.z += noise * 3f64.sqrt() * (2.0 * (seed >> 11) as f64 / (1u64 << 53) as f64 - 1.0);
        step(c, s, line, &f, fd, period);
        line.surface += drift * period;
        out.push(-N.dot(&line.force()));
    }
    out
}

#[test]
fn a_sensor_one_or_two_periods_late_still_teaches_the_stiffness() {
    // One tick's force change against the last command is all misattribution under a
    // one-period delay (the force has not moved yet): the estimate fell to its floor and the
    // force law slammed the tool in. Over the eight-tick window it stays the surface's.
    let s = settings();
    for delay in [1, 2] {
        for k in [1e3, 1e4, 1e5] {
            let mut c = ContactState::new(&s);
            c.begin(&s, true, true);
            let mut line = Line { height: 0.012, surface: 0.0, stiffness: k };
            let trace = run_imperfect(&mut c, &s, &mut line, 5.0, 0.01, 3750, delay, 0.0, 0.0);
            let peak = trace.iter().copied().fold(0.0, f64::max);
            // Never the soft (dangerous) side; the delayed force makes the secant read stiffer
            // than the surface on the stiffest one (3× at 1e5 N/m with one period, 4× with two:
            // a slower loop, not a harder press).
            let learned = c.stiffness();
            assert!(learned >= 0.7 * k && learned <= 5.0 * k, "delay {delay}, k {k}: learned {learned}");
            assert!(peak <= 7.5, "delay {delay}, k {k}: peak {peak} N");
            assert!((trace.last().expect("ticks") - 5.0).abs() <= 0.05, "delay {delay}, k {k}");
        }
    }
}

#[test]
fn a_noisy_sensor_does_not_start_the_touch_down_secant_in_free_space() {
    // 0.3 N of noise crossed the secant's start threshold in free space: the depth counted
    // from there gave a stiffness 100× too soft. The tare measures the noise; the secant
    // starts above twice it and spans two forces.
    let s = ControllerSettings { force_filter: 0.01, ..settings() };
    for k in [1e3, 1e4, 1e5] {
        let mut c = ContactState::new(&s);
        c.begin(&s, true, true);
        let mut line = Line { height: 0.012, surface: 0.0, stiffness: k };
        let trace = run_imperfect(&mut c, &s, &mut line, 5.0, 0.01, 3750, 0, 0.3, 0.0);
        let peak = trace.iter().copied().fold(0.0, f64::max);
        // Never the soft (dangerous) side; on the softest surface the noise makes the
        // two-force secant read stiff (40× at 1e3 N/m at 0.4 mm/s) until the press-in
        // teaches the estimator the surface (0.9e3 at the target), and the motion the force
        // law answers the noise with then biases it stiff again (8.5e3 after 10 s; 5e3 at
        // 0.8 mm/s, whose informative windows were twice as fast): slower, not harder.
        let learned = c.stiffness();
        assert!(learned >= 0.5 * k && learned <= 10.0 * k, "k {k}: learned {learned}");
        assert!(peak <= 7.5, "k {k}: peak {peak} N");
        // The press settles where the tared reading says 5 N: the tare's mean of 20 noisy
        // readings is itself off by σ/√20 (0.07 N), and so is the true force.
        let tare_error = c.bias().z;
        assert!(tare_error.abs() <= 3.0 * 0.3 / (s.tare_samples as f64).sqrt(), "k {k}: tare {tare_error} N");
        let last = &trace[trace.len() - 200..];
        let mean = last.iter().sum::<f64>() / last.len() as f64;
        assert!((mean - (5.0 - tare_error)).abs() <= 0.05, "k {k}: settled at {mean} N, tare off by {tare_error} N");
    }
}

#[test]
fn the_integral_removes_the_error_a_drifting_surface_leaves_the_proportional_law() {
    // A surface receding at 1 mm/s: the proportional law alone lags it by K·d/k.
    let k = 1e4;
    let (drift, gain) = (-1e-3, 8.0);
    let mut errors = Vec::new();
    for ki in [0.0, 16.0] {
        // The stiffness fixed at the surface's: the integral alone is judged (a receding
        // surface also teaches the estimator a softer stiffness, which lowers the lag).
        let s = ControllerSettings {
            force_integral_gain: ki,
            stiffness_mode: StiffnessMode::Fixed,
            stiffness: k,
            ..settings()
        };
        let mut c = ContactState::new(&s);
        c.begin(&s, true, true);
        let mut line = Line { height: 0.012, surface: 0.0, stiffness: k };
        run_imperfect(&mut c, &s, &mut line, 5.0, 0.01, 3250, 0, 0.0, 0.0);
        let trace = run_imperfect(&mut c, &s, &mut line, 5.0, 0.01, 1000, 0, 0.0, drift);
        errors.push((trace.last().expect("ticks") - 5.0).abs());
    }
    let expected = k * drift.abs() / gain;
    assert!((errors[0] - expected).abs() <= 0.1 * expected, "proportional: {} vs K·d/k = {expected}", errors[0]);
    assert!(errors[1] <= 0.02 * expected, "with the integral: {}", errors[1]);
}

#[test]
fn sliding_over_a_surface_tilted_against_the_expected_one_keeps_the_stiffness_and_the_force() {
    // The tool slides along x at 20 mm/s over a surface that rises 3° along it. The force
    // law follows the tilt with normal motion the force does not answer; a fit of the force
    // on the commanded depth alone read that as a soft surface (K̂ fell 50-fold and the loop
    // gain k·K/K̂ rang). The surface fit finds the slope, feeds it forward and keeps K̂.
    let s = settings();
    let slope = 0.0524f64.tan();
    let k = 1e4;
    let (period, fd, speed) = (0.01, 5.0, 0.02);
    let mut c = ContactState::new(&s);
    c.begin(&s, true, true);
    let (mut height, mut x) = (0.012, 0.0);
    let mut errors = Vec::new();
    for tick in 0..3000 {
        // Height above the expected surface (z = 0); the true one is at slope·x.
        let pressing = (k * (slope * x - height)).max(0.0);
        c.sense(&s, &(-N * pressing), period);
        let moving = tick >= 1500;
        let velocity = Vector3::new(if moving { speed } else { 0.0 }, 0.0, 0.0);
        let tcp = Vector3::new(x, 0.0, height);
        let cmd = c.normal_speed(&s, &N, &tcp, &velocity, height, Some(0.01), fd, 0.0, 8.0, 0.1, period);
        height += cmd.speed * period;
        x += velocity.x * period;
        if tick >= 2000 {
            errors.push((pressing - fd).abs());
        }
    }
    let worst = errors.iter().copied().fold(0.0, f64::max);
    assert_eq!(c.phase(), Phase::Contact);
    assert!(worst <= 0.5, "largest force error sliding: {worst} N");
    assert!((c.stiffness() - k).abs() <= 0.3 * k, "learned {} N/m on {k} N/m", c.stiffness());
    let (across, along, feed) = c.surface_slope();
    let found = across.hypot(along);
    assert!((found - slope).abs() <= 0.2 * slope, "slope {found} against {slope}");
    assert!((feed.abs() - slope * speed).abs() <= 0.2 * slope * speed, "fed {feed} m/s");
}

#[test]
fn a_surface_moving_against_the_tool_through_the_touch_does_not_read_as_stiffness() {
    // The surface rises towards the tool at 3 mm/s (a tilted surface under a sliding tool)
    // while it approaches at the contact speed: through the dwell, which holds the tool
    // still, the force climbs 30 N/s. The touch-down secant counts the force over the
    // depth commanded; that climb is no depth, and counted it made the secant 2e5 N/m on
    // 1e4 (the iiwa circle at 48 s of a 60 s run). Its rate in the dwell's second half is
    // taken out.
    let s = settings();
    let (k, rising, period, fd) = (1e4, 3e-3, 0.01, 5.0);
    let mut c = ContactState::new(&s);
    c.begin(&s, true, true);
    let mut line = Line { height: 0.005, surface: 0.0, stiffness: k };
    let mut touched = None;
    for tick in 0..2000 {
        let f = line.force();
        let cmd = step(&mut c, &s, &mut line, &f, fd, period);
        line.surface += rising * period;
        if cmd.event == ContactEvent::Touched {
            touched = Some(tick);
        }
        // The dwell's end: the secant is the learned stiffness.
        if touched.is_some_and(|t| tick as f64 >= t as f64 + s.contact_dwell / period + 1.0) {
            break;
        }
    }
    assert!(touched.is_some(), "touched");
    let learned = c.stiffness();
    assert!((learned - k).abs() <= 0.5 * k, "learned {learned:.3e} N/m on {k:.0e} N/m");
}

#[test]
fn with_the_servos_stiffness_known_the_touch_goes_as_fast_as_it_can_halt_within_the_press() {
    let s = settings();
    let (fd, period, fc) = (5.0, 0.01, s.contact_force);
    let inside = |c: &mut ContactState| {
        c.normal_speed(&s, &N, &(N * 0.005), &Vector3::zeros(), 0.005, Some(0.01), fd, 0.0, 8.0, 0.1, period).speed
    };
    // Unknown: contact_speed, as before.
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    assert!((inside(&mut c) + s.contact_speed).abs() < 1e-12);
    // Known: the overtravel in the halt's periods (and half the averaged one) peaks at
    // 2·Fd, the touch-down's limit: (2·5 − 1)/(K·1.5·T) on 2e5 N/m is 3.0 mm/s.
    let k = 2e5;
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    c.set_arm_stiffness(k, 1);
    let bound = (2.0 * fd - fc) / (k * 1.5 * period);
    assert!(bound > s.contact_speed && bound < 16.0 * s.contact_speed, "the case tests the bound itself: {bound}");
    assert!((inside(&mut c) + bound).abs() < 1e-12);
    // A period of delay halts a period later: slower.
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    c.set_arm_stiffness(k, 2);
    assert!((inside(&mut c) + (2.0 * fd - fc) / (k * 2.5 * period)).abs() < 1e-12);
    // Soft servos never go past 16 × contact_speed (the arm's inertia, which the bound
    // does not know, runs it on past the halt), and a stiffer arm than the rigid table's
    // never slower than contact_speed.
    for (k, speed) in [(1e3, 16.0 * s.contact_speed), (1e9, s.contact_speed)] {
        let mut c = ContactState::new(&s);
        c.begin(&s, true, false);
        c.set_arm_stiffness(k, 1);
        assert!((inside(&mut c) + speed).abs() < 1e-12, "{k} N/m");
    }
    // At 1 kHz an impact's reading is ten times the 100 Hz one: 8 × contact_speed at most.
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    c.set_arm_stiffness(1e3, 1);
    let fast = c.normal_speed(&s, &N, &(N * 0.005), &Vector3::zeros(), 0.005, Some(0.01), fd, 0.0, 8.0, 0.1, 0.001);
    assert!((fast.speed + 8.0 * s.contact_speed).abs() < 1e-12, "{}", fast.speed);
}

/// The touch's speed inside the margin once it has settled (the approach accelerates within
/// the tool's inertia), m/s: 300 ticks at 1 kHz from 9 mm above the expected surface.
fn settled_touch_speed(c: &mut ContactState, s: &ControllerSettings, fd: f64, period: f64) -> f64 {
    let mut height = 0.009;
    let mut speed = 0.0;
    for _ in 0..300 {
        speed = c
            .normal_speed(s, &N, &(N * height), &Vector3::zeros(), height, Some(0.01), fd, 0.0, 8.0, 0.1, period)
            .speed;
        height += speed * period;
    }
    -speed
}

/// The largest force a tool spring of `k_tool` (N/m) takes from an arm of `mass` (kg) held
/// by servos of `k_arm` (N/m) to a set-point that goes on at `v` (m/s) for `halt` s from the
/// moment the arm meets the spring moving with it, and then stops: M·ÿ = K_a(s − y) − k·y,
/// integrated (RK4, 1 µs) for 0.3 s.
fn simulated_touch_press(k_tool: f64, k_arm: f64, mass: f64, v: f64, halt: f64) -> f64 {
    let dt = 1e-6;
    let accel = |t: f64, y: f64| (k_arm * (v * t.min(halt) - y) - k_tool * y) / mass;
    let (mut y, mut u, mut peak) = (0.0, v, 0.0f64);
    for i in 0..300_000 {
        let t = i as f64 * dt;
        let (k1y, k1u) = (u, accel(t, y));
        let (k2y, k2u) = (u + 0.5 * dt * k1u, accel(t + 0.5 * dt, y + 0.5 * dt * k1y));
        let (k3y, k3u) = (u + 0.5 * dt * k2u, accel(t + 0.5 * dt, y + 0.5 * dt * k2y));
        let (k4y, k4u) = (u + dt * k3u, accel(t + dt, y + dt * k3y));
        y += dt / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y);
        u += dt / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u);
        peak = peak.max(k_tool * y);
    }
    peak
}

#[test]
fn with_the_tool_and_the_arms_inertia_known_the_touch_goes_as_fast_as_what_meets_the_surface_allows() {
    let (fd, period, k_arm, arm) = (5.0, 0.001, 1.1e5, 6.6);
    // A 50 g tool on 2e4 N/m, an arm of 6.6 kg at the TCP on servos of 1.1e5 N/m (the iiwa
    // under MuJoCo): the arm's run-on into the spring, its ring undamped, presses half the
    // commanded force at the speed the touch takes, far faster than the 8 × contact_speed
    // (3.2 mm/s) it keeps at 1 kHz without the tool's stiffness.
    // At 100 Hz the spring's ring (22 Hz) turns within the halt's 15 ms, and the touch is a
    // little faster than the 16 × contact_speed it keeps there without the tool's stiffness.
    let s = ControllerSettings { tool_mass: 0.05, tool_stiffness: 2e4, ..settings() };
    for (period, faster_than) in [(0.001, 3.0 * 8.0 * s.contact_speed), (0.01, 16.0 * s.contact_speed)] {
        let mut c = ContactState::new(&s);
        c.begin(&s, true, false);
        c.set_arm_stiffness(k_arm, 1);
        c.set_touch_dynamics(arm, s.tool_stiffness, s.tool_mass);
        let v = settled_touch_speed(&mut c, &s, fd, period);
        assert!(v > faster_than, "{v} m/s at {period} s");
        let press = simulated_touch_press(2e4, k_arm, arm, v, 1.5 * period);
        assert!((press - 0.5 * fd).abs() < 0.01 * fd, "at {v} m/s ({period} s) the run-on presses {press} N");
    }
    // Unknown (no inertia, or no tool stiffness): the servos' bound, 8 × contact_speed.
    for (tool_stiffness, inertia) in [(2e4, f64::NAN), (0.0, arm)] {
        let s = ControllerSettings { tool_stiffness, ..s };
        let mut c = ContactState::new(&s);
        c.begin(&s, true, false);
        c.set_arm_stiffness(k_arm, 1);
        c.set_touch_dynamics(inertia, s.tool_stiffness, s.tool_mass);
        let v = settled_touch_speed(&mut c, &s, fd, period);
        assert!((v - 8.0 * s.contact_speed).abs() < 1e-9, "{tool_stiffness} N/m, {inertia} kg: {v} m/s");
    }
    // A rigid tool: the arm itself meets the surface, its impact over the period m·v/T at
    // most the commanded force, slower than without the inertia known.
    let s = ControllerSettings { tool_mass: 0.05, tool_stiffness: f64::INFINITY, ..settings() };
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    c.set_arm_stiffness(k_arm, 1);
    c.set_touch_dynamics(arm, s.tool_stiffness, s.tool_mass);
    let v = settled_touch_speed(&mut c, &s, fd, period);
    assert!(((arm + 0.05) * v / period - fd).abs() < 1e-6, "the rigid tool's impact at {v} m/s");
    // A soft spring rings slower than the halt: the run-on is the overtravel, and the touch
    // is never slower than the servos' bound that was safe without the dynamics.
    let s = ControllerSettings { tool_mass: 0.05, tool_stiffness: 1e5, ..settings() };
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    c.set_arm_stiffness(k_arm, 1);
    c.set_touch_dynamics(arm, s.tool_stiffness, s.tool_mass);
    let v = settled_touch_speed(&mut c, &s, fd, 0.01);
    let servos = (2.0 * fd - s.contact_force) / (k_arm * 1.5 * 0.01);
    assert!((v - servos).abs() < 1e-9, "{v} m/s, the servos' bound {servos} m/s");
}

#[test]
fn the_tips_impact_is_bounded_by_its_inertia_along_the_normal() {
    // The planar line's 2e3 N/m tool: 50 g at 63° to the normal meets the surface as 0.25 kg
    // (1e4 N/m along the normal), on an arm of 0.92 kg at the TCP on servos of 1.9e5 N/m.
    // Its impact over the period, m·v/T, stays within Fd with the tip's inertia along the
    // normal; with its bare mass the touch went five times faster.
    let (fd, period, k_arm, arm) = (1.0, 0.001, 1.9e5, 0.92);
    let s = ControllerSettings { tool_mass: 0.05, tool_stiffness: 2e3, ..settings() };
    let speed = |tip: f64| {
        let mut c = ContactState::new(&s);
        c.begin(&s, true, false);
        c.set_arm_stiffness(k_arm, 1);
        c.set_touch_dynamics(arm, 1e4, tip);
        settled_touch_speed(&mut c, &s, fd, period)
    };
    let (bare, along) = (speed(0.05), speed(0.25));
    assert!(0.25 * along / period <= fd * (1.0 + 1e-9), "the tip's impact at {along} m/s");
    assert!(bare > 2.0 * along, "{bare} m/s with the bare mass, {along} m/s along the normal");
}

#[test]
fn a_tare_takes_no_reading_under_the_tools_own_inertia_and_no_touch_goes_on_before_it() {
    let s = settings();
    let mut c = ContactState::new(&s);
    c.begin(&s, true, true);
    let inertial = Vector3::new(0.85, 0.2, 0.0);
    // The arm accelerates (0.15 N of the tool's inertia, over a tenth of the contact force,
    // or not known yet): the readings it makes are no bias, however many.
    for inertia in [f64::NAN, 0.15, 0.15, 0.15].into_iter().cycle().take(4 * s.tare_samples as usize) {
        c.set_tool_inertia(inertia);
        assert_eq!(c.sense(&s, &inertial, 0.001), ContactEvent::None);
        // Inside the margin the touch waits for the tare.
        let hold =
            c.normal_speed(&s, &N, &(N * 0.005), &Vector3::zeros(), 0.005, Some(0.01), 5.0, 0.0, 8.0, 0.1, 0.001);
        assert_eq!(hold.speed, 0.0, "the touch went on before the tare");
    }
    // Still: the tare takes its readings and ends.
    let mut last = ContactEvent::None;
    for _ in 0..s.tare_samples {
        c.set_tool_inertia(0.01);
        last = c.sense(&s, &Vector3::new(0.0, 0.0, 0.1), 0.001);
    }
    assert_eq!(last, ContactEvent::Tared);
    assert!((c.bias() - Vector3::new(0.0, 0.0, 0.1)).norm() < 1e-12, "bias {:?}", c.bias());
    let touch = c.normal_speed(&s, &N, &(N * 0.005), &Vector3::zeros(), 0.005, Some(0.01), 5.0, 0.0, 8.0, 0.1, 0.001);
    assert!(touch.speed < 0.0, "no touch after the tare: {touch:?}");
    // A tool never still: after a second's wait the tare takes the readings as they come.
    c.start_tare(&s);
    let mut ticks = 0;
    loop {
        c.set_tool_inertia(0.15);
        ticks += 1;
        if c.sense(&s, &inertial, 0.001) == ContactEvent::Tared {
            break;
        }
        assert!(ticks < 2000, "the tare never ended");
    }
    assert!((1000..=1000 + s.tare_samples as usize + 1).contains(&ticks), "{ticks} ticks");
}

#[test]
fn with_the_tools_mass_known_the_approach_changes_speed_no_faster_than_its_inertia_allows() {
    // A 1 kg tool: its inertia on the sensor stays under a tenth of the contact force (1 N),
    // so the approach accelerates at most 0.1 m/s², from rest and braking for the margin.
    let s = ControllerSettings { tool_mass: 1.0, ..settings() };
    let accel = 0.1 * s.contact_force / s.tool_mass;
    let period = 0.01;
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let (mut height, mut speed, mut fastest) = (0.02, 0.0, 0.0f64);
    for _ in 0..400 {
        let cmd =
            c.normal_speed(&s, &N, &(N * height), &Vector3::zeros(), height, Some(0.01), 5.0, 0.0, 8.0, 0.1, period);
        // Within the height loop's own correction (the reference is followed exactly here).
        assert!((cmd.speed - speed).abs() <= accel * period + 1e-9, "{} → {} m/s", speed, cmd.speed);
        speed = cmd.speed;
        fastest = fastest.max(-speed);
        height += speed * period;
    }
    assert!(fastest > 0.01, "it still approaches fast: {fastest} m/s");
    // Unknown mass: the first tick already asks for the approach speed.
    let s = settings();
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let first = c.normal_speed(&s, &N, &(N * 0.02), &Vector3::zeros(), 0.02, Some(0.01), 5.0, 0.0, 8.0, 0.1, period);
    assert!((first.speed + s.approach_speed).abs() < 1e-12, "{first:?}");
}

#[test]
fn with_the_servos_stiffness_known_no_estimate_reads_stiffer_than_the_arm() {
    // A surface of 1e6 N/m behind servos whose bound at the TCP is 2e4 N/m (the line here
    // has no servos, so its force really is that stiff): the secant, the least squares and
    // the surface fit all read it, and each is held under the bound.
    let s = settings();
    let bound = 2e4;
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let mut line = Line { height: 0.002, surface: 0.0, stiffness: 1e6 };
    let mut touched = false;
    for _ in 0..600 {
        c.set_arm_stiffness(bound, 1);
        let f = line.force();
        step(&mut c, &s, &mut line, &f, 5.0, 0.01);
        touched |= c.phase() == Phase::Contact;
        assert!(c.stiffness() <= bound, "{} N/m over the bound", c.stiffness());
    }
    assert!(touched && c.stiffness() > 0.5 * bound, "it pressed and learned: {} N/m", c.stiffness());
}

/// A reading over the contact force for `pulse` ticks at `height` in free space, then
/// nothing: the events and the last command.
fn phantom_touch(
    c: &mut ContactState,
    s: &ControllerSettings,
    height: f64,
    pulse: usize,
) -> (Vec<ContactEvent>, tactus_core::control::contact::NormalCommand) {
    let (events, _, last) = phantom_touch_phases(c, s, height, pulse);
    (events, last)
}

/// [`phantom_touch`], with the phase the machine reported after each tick.
fn phantom_touch_phases(
    c: &mut ContactState,
    s: &ControllerSettings,
    height: f64,
    pulse: usize,
) -> (Vec<ContactEvent>, Vec<Phase>, tactus_core::control::contact::NormalCommand) {
    let mut line = Line { height, surface: -1.0, stiffness: 1e4 };
    let mut events = Vec::new();
    let mut phases = Vec::new();
    let mut last = None;
    for tick in 0..40 {
        let f = if tick < pulse { -N * 2.0 } else { Vector3::zeros() };
        let cmd = step(c, s, &mut line, &f, 5.0, 0.01);
        events.push(cmd.event);
        phases.push(c.phase());
        last = Some(cmd);
        if cmd.event == ContactEvent::Lost {
            break;
        }
    }
    (events, phases, last.expect("ticks"))
}

#[test]
fn a_touch_read_above_the_margin_is_a_contact_only_once_its_dwell_confirms_it() {
    let s = settings();
    // 5 cm above the expected surface, its margin 1 cm: the tool's swing (2 N for three
    // ticks) halts the approach and falls away in the dwell; the phase never said contact
    // (the engine's planar line reported contact 4.6 cm above the surface for 30 ms).
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let (events, phases, _) = phantom_touch_phases(&mut c, &s, 0.05, 3);
    assert!(events.contains(&ContactEvent::Touched), "{events:?}");
    assert!(!phases.contains(&Phase::Contact), "{phases:?}");
    // A reading that stays through the dwell is a surface above the margin: contact once
    // the dwell ends, not before.
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let (events, phases, _) = phantom_touch_phases(&mut c, &s, 0.05, 40);
    let touched = events.iter().position(|e| *e == ContactEvent::Touched).expect("touched");
    let contact = phases.iter().position(|p| *p == Phase::Contact).expect("contact");
    let dwell = (s.contact_dwell / 0.01).round() as usize;
    assert!(contact >= touched + dwell, "contact at tick {contact}, touched at {touched}: {phases:?}");
    assert_eq!(phases.last(), Some(&Phase::Contact));
    // Within the margin a touch is a contact from the tick it is read.
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let (events, phases, _) = phantom_touch_phases(&mut c, &s, 0.005, 40);
    let touched = events.iter().position(|e| *e == ContactEvent::Touched).expect("touched");
    assert_eq!(phases[touched], Phase::Contact, "{phases:?}");
}

#[test]
fn a_touch_that_falls_away_above_the_margin_is_approached_again_and_within_it_searched_for() {
    let s = settings();
    // 5 cm above the expected surface, its margin 1 cm: a 2 N reading for three ticks (the
    // tool's swing) halts, is confirmed, falls away in the dwell, and the machine approaches
    // again at the approach's speed, the free motion's servo lag read again.
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let (events, _) = phantom_touch(&mut c, &s, 0.05, 3);
    for e in [ContactEvent::Halted, ContactEvent::Touched, ContactEvent::Lost] {
        assert!(events.contains(&e), "{e:?} not in {events:?}");
    }
    assert_eq!(c.phase(), Phase::Approach);
    assert!(c.feels_nothing());
    let next = c.normal_speed(&s, &N, &(N * 0.05), &Vector3::zeros(), 0.05, Some(0.01), 5.0, 0.0, 8.0, 0.1, 0.01);
    assert!((next.speed + s.approach_speed).abs() < 1e-12, "{next:?}");
    // Within the margin the same reading may be the surface: a loss is searched for at the
    // touch's speed, and the servos' lag is not read (the press may still be on).
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let (events, lost) = phantom_touch(&mut c, &s, 0.005, 3);
    assert_eq!(events.last(), Some(&ContactEvent::Lost), "{events:?}");
    assert_eq!(c.phase(), Phase::Lost);
    assert!(!c.feels_nothing());
    assert!((lost.speed + s.contact_speed).abs() < 1e-12, "{lost:?}");
}

/// Whether the machine felt nothing (a servo lag read then is the free motion's) at each
/// of 30 ticks at `height` (m above the expected surface, margin 1 cm) with a one-tick
/// reading of 2 N at ticks 2 and 12 and nothing between (a tool bouncing on what it
/// touched), and the ticks that halted.
fn bounce(c: &mut ContactState, s: &ControllerSettings, height: f64) -> (Vec<bool>, Vec<usize>) {
    let mut line = Line { height, surface: -1.0, stiffness: 1e4 };
    let mut free = Vec::new();
    let mut halts = Vec::new();
    for tick in 0..30 {
        let f = if tick == 2 || tick == 12 { -N * 2.0 } else { Vector3::zeros() };
        if step(c, s, &mut line, &f, 5.0, 0.01).event == ContactEvent::Halted {
            halts.push(tick);
        }
        free.push(c.feels_nothing());
    }
    (free, halts)
}

#[test]
fn after_a_halt_that_fell_away_within_the_margin_no_servo_lag_is_the_free_motions() {
    let s = settings();
    // Within the margin: the first reading halts (the lag read before it is the free
    // approach's, and the caller takes it back); it falls away, the approach goes on, and
    // the tool is bouncing on the surface it touched: from the halt on, nothing read is
    // the free motion's lag, up to the next halt.
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let (free, halts) = bounce(&mut c, &s, 0.005);
    assert_eq!(halts, [2, 12], "{free:?}");
    assert!(free[..2].iter().all(|f| *f), "free before the first halt: {free:?}");
    assert!(free[2..13].iter().all(|f| !*f), "the bounce read as free motion: {free:?}");
    // A new set-point's approach starts over.
    c.begin(&s, true, false);
    assert!(c.feels_nothing());
    // Above the margin a reading that falls away was not the surface (the tool's swing):
    // the approach after it is free motion again.
    let mut c = ContactState::new(&s);
    c.begin(&s, true, false);
    let (free, halts) = bounce(&mut c, &s, 0.05);
    assert_eq!(halts, [2, 12], "{free:?}");
    assert!(free[4..12].iter().all(|f| *f), "the approach after a swing's reading: {free:?}");
}
