//! The robustness matrix (`tactus-sim robustness`): what holds in every cell, and what holds
//! where the targets are met (the book, docs/src/concepts/engine.md and contact-any-surface.md, shows every figure, met or not).

use std::path::PathBuf;
use std::sync::OnceLock;
use tactus_core::config::scenario::EngineKind;
use tactus_plant::robustness::{matrix, targets_missed, CellFigures, CELLS, DURATION, SCENARIOS};

fn cells() -> &'static Vec<CellFigures> {
    static CELLS_RUN: OnceLock<Vec<CellFigures>> = OnceLock::new();
    CELLS_RUN.get_or_init(|| {
        matrix(
            &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios"),
            &[],
            None,
            1,
            &toml::Table::new(),
            DURATION,
            EngineKind::Kinematic,
        )
        .expect("the matrix runs")
    })
}

fn cell(scenario: &str, name: &str) -> &'static CellFigures {
    cells().iter().find(|c| c.scenario == scenario && c.cell == name).expect("a cell")
}

#[test]
fn every_cell_runs_touches_and_never_presses_past_the_hard_limit_without_the_reflex() {
    assert_eq!(cells().len(), SCENARIOS.len() * CELLS.len());
    for c in cells() {
        assert!(c.touch_s.is_some() && c.detected_s.is_some(), "{c:?}");
        assert!(c.peak_n.is_finite() && c.stiffness_n_m.is_finite(), "{c:?}");
        // The safety of the contact issue in every cell: below max_force (50 N), or the
        // reflex retreated and holds.
        assert!(c.peak_n <= 50.0 || c.reflexes > 0, "{c:?}");
        if c.reflexes == 0 {
            assert_eq!(c.fault_ticks, 0, "{c:?}");
            assert!(c.max_force_err_n.is_finite() && c.chatter.is_finite(), "{c:?}");
        }
    }
}

#[test]
fn a_point_pressed_on_any_stiffness_from_300_to_1e6_n_per_m_settles_within_1_n() {
    for s in ["iiwa-point", "planar-point"] {
        for name in ["300 N/m (0.3×)", "1e3 N/m (1×)", "1e4 N/m (10×)", "1e5 N/m (100×)", "1e6 N/m (1000×)"] {
            let c = cell(s, name);
            assert_eq!(c.reflexes, 0, "{c:?}");
            assert!(c.max_force_err_n <= 1.0 && c.rms_force_err_n <= 0.3, "{c:?}");
            assert!(c.touch_to_settle_s.is_some_and(|t| t <= 1.5), "{c:?}");
            assert!(c.chatter <= 1e-2, "{c:?}");
            assert_eq!(c.limit_violations, 0, "{c:?}");
        }
    }
}

#[test]
fn the_surface_where_it_was_not_expected_and_a_noisy_biased_sensor_are_handled_on_a_point() {
    for s in ["iiwa-point", "planar-point"] {
        let off = cell(s, "surface 5 mm off, tilted 3°");
        assert!(off.max_force_err_n <= 1.0 && off.rms_force_err_n <= 0.3, "{off:?}");
        // The tare removed the bias: the true force, not the measured one, is on target.
        let noisy = cell(s, "noise 0.3 N, bias 0.5 N");
        assert!(noisy.max_force_err_n <= 1.0 && noisy.rms_force_err_n <= 0.5, "{noisy:?}");
    }
}

#[test]
fn the_learned_stiffness_is_the_surfaces_on_a_still_point() {
    // In series with 1e6 N·m/rad servos; the estimate is the stiffness the force loop sees.
    for (name, k) in [("300 N/m (0.3×)", 300.0), ("1e3 N/m (1×)", 1e3), ("1e4 N/m (10×)", 1e4)] {
        let c = cell("iiwa-point", name);
        assert!((c.stiffness_n_m - k).abs() <= 0.5 * k, "{c:?}");
    }
}

#[test]
fn a_force_past_the_torque_limit_stops_at_the_limit_on_a_stiff_surface() {
    use tactus_core::control::controller::Variant;
    use tactus_core::control::setpoint::ForceProfile;
    use tactus_plant::scenario::Runner;
    // 40 N on the planar point asks joint 1 for about 12 N·m of contact torque, past its
    // 10 N·m: the press stops where the limits allow (less the rows' 2% margin), no reflex.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    for cell in ["stiffness = 1e4", "stiffness = 1e5", "stiffness = 1e6", "rigid = true"] {
        let mut s = tactus_plant::robustness::scenario(&dir, "planar-point", cell).expect("scenario");
        s.setpoint.force = ForceProfile::Constant { newtons: 40.0 };
        let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
        let trace: Vec<_> = (0..s.ticks()).map(|_| runner.tick().expect("tick")).collect();
        let limit = s.robot.limits.torque_max[0];
        let worst = trace.iter().map(|x| x.tau.amax()).fold(0.0, f64::max);
        assert!(worst <= limit, "{cell}: |τ| reached {worst} N·m, limit {limit}");
        assert_eq!(runner.task().status().reflexes, 0, "{cell}");
        assert!(runner.task().controller().torque_limited(), "{cell}: the press is reported torque-limited");
        // It presses about as hard as the limit allows, not much less: within 10% of it at the
        // end (the torque rows slow the approach to (1 − margin)·τlim as it nears).
        let last = trace.last().expect("ticks");
        assert!(
            last.tau.amax() >= 0.9 * limit,
            "{cell}: ended at {} N·m, {} N",
            last.tau.amax(),
            last.true_pressing_force
        );
        assert!(last.true_pressing_force < 40.0, "{cell}");
    }
}

#[test]
fn an_approach_halting_on_a_stiff_surface_stops_the_arm_where_it_touched() {
    use tactus_core::control::contact::ContactEvent;
    use tactus_core::control::controller::Variant;
    use tactus_plant::scenario::Runner;
    // The planar line presses 1 N at 1 kHz; under 300/s servos the arm's pose trails its
    // set-point by v/300 (2.7 µm at 0.8 mm/s, 2.7 N on 1e6 N/m; 1.3 µm at the shipped 0.4). The halt takes that
    // lag back: the true force after it stays near the force at it (before: 2.8 N at the
    // halt, 4.7 N three ticks on; the filter's lag held the halt back too).
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    for cell in ["stiffness = 1e6", "rigid = true"] {
        let s = tactus_plant::robustness::scenario(&dir, "planar-line", cell).expect("scenario");
        let fd = s.setpoint.force.peak();
        let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
        let mut halted = None;
        let mut after = 0.0_f64;
        for k in 0..s.ticks() {
            let x = runner.tick().expect("tick");
            match halted {
                None if runner.task().controller().contact_event() == ContactEvent::Halted => {
                    halted = Some((k, x.true_pressing_force));
                }
                Some((at, _)) if k <= at + 30 => after = after.max(x.true_pressing_force),
                Some(_) => break,
                None => {}
            }
        }
        let (_, at_halt) = halted.unwrap_or_else(|| panic!("{cell}: the approach never halted"));
        // At the halt the touch has pressed up to K·v·T past the contact force (0.5 N here):
        // on the table (4e6 N/m) at 0.4 mm/s and 1 kHz 1.6 N, in proportion to where in the
        // period the tool met it (2.17 N at this phase; 1.19 N at 0.8 mm/s's).
        assert!(at_halt > 0.0 && at_halt <= 3.0 * fd, "{cell}: {at_halt} N at the halt");
        // The lag running on would add 2.7 N (1e6 N/m) to 16 N (rigid); what is left is the
        // last tick's motion and the dwell's hold (0.03 N on 1e6 N/m, 0.3 N on the table).
        assert!(
            after <= at_halt + 0.5 * fd && after <= 3.0 * fd,
            "{cell}: {at_halt} N at the halt, {after} N in the 30 ticks after"
        );
    }
}

#[test]
fn a_torque_limit_lowered_under_a_press_fires_the_reflex_and_the_arm_really_retreats() {
    use tactus_core::control::controller::Variant;
    use tactus_core::control::setpoint::ForceProfile;
    use tactus_core::wire::messages::Fault;
    use tactus_plant::scenario::Runner;
    // 25 N on the planar point (about 7.5 N·m on joint 1), then a reload lowers the torque
    // limit to 6 N·m: the reflex fires at once and must really retreat, along the normal only
    // (a uniform scaling of the retreat once stalled with a joint at the edge of its box).
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    let mut s = tactus_plant::robustness::scenario(&dir, "planar-point", "stiffness = 1e5").expect("scenario");
    s.setpoint.force = ForceProfile::Constant { newtons: 25.0 };
    let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
    // The touch at 26 s (the last centimetre at 0.4 mm/s), settled by 40 s.
    let settle = (40.0 / s.period) as usize;
    let mut trace: Vec<_> = (0..settle).map(|_| runner.tick().expect("tick")).collect();
    let pressed = trace.last().expect("ticks").tau.amax();
    assert!(pressed > 6.5 && runner.task().status().reflexes == 0, "pressing at {pressed} N·m");
    let settings = *runner.task().controller().settings();
    let mut limits = *runner.task().controller().limits();
    for i in 0..s.robot.model.dof() {
        limits.torque_max[i] = 6.0;
        limits.torque_min[i] = -6.0;
    }
    runner.task_mut().retune(settings, limits, 2);
    trace.extend((0..(3.0 / s.period) as usize).map(|_| runner.tick().expect("tick")));
    let fired = trace.iter().position(|x| x.fault == Fault::TorqueLimit).expect("the torque reflex fired");
    assert!(fired <= settle + 1, "fired at tick {fired}, the limit was lowered at {settle}");
    let later = (1.0 / s.period) as usize;
    let after = &trace[(fired + later).min(trace.len() - 1)];
    assert!(after.true_force.norm() < 1.0, "retreated off the surface a second later: {after:?}");
    let along = (after.tcp.x - trace[fired].tcp.x).abs();
    assert!(along <= 1e-3, "no motion along the surface: {along}");
}

#[test]
fn every_cell_meets_every_target_wherever_in_the_period_it_touches() {
    // Where in the period the tool meets the surface decides how deep the last period's
    // approach goes, and the matrix runs one phase per cell: four, a quarter of a period's
    // approach apart. On the rigid table (the servos the only compliance, 3e6 N/m on the
    // iiwa's posture) the touch presses up to K·v·T: at 0.8 mm/s and 100 Hz 24 N, over
    // 3× Fd at four of ten phases; at the shipped 0.4 mm/s at most 12 N. (A touch that
    // halted just over the contact force and settled just under it once skipped the
    // touch-down secant: the planar line on 1e5 N/m overshot 157% at one phase in four. The
    // circle's slide on the table missed by 1.2–3.0 N while the step feed-forward took off
    // the last command's curvature instead of the new one's.)
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    let runs =
        matrix(&dir, &[], None, 4, &toml::Table::new(), DURATION, EngineKind::Kinematic).expect("the phases run");
    assert_eq!(runs.len(), 4 * SCENARIOS.len() * CELLS.len());
    let failed: Vec<String> = runs
        .iter()
        .filter_map(|c| {
            let why = targets_missed(c);
            (!why.is_empty())
                .then(|| format!("{} / {}: {} (peak {:.2} N)", c.scenario, c.cell, why.join("; "), c.peak_n))
        })
        .collect();
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}

#[test]
fn every_cell_meets_every_target() {
    let failed: Vec<String> = cells()
        .iter()
        .filter_map(|c| {
            let why = targets_missed(c);
            (!why.is_empty()).then(|| format!("{} / {}: {}", c.scenario, c.cell, why.join("; ")))
        })
        .collect();
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}

#[test]
fn on_a_soft_surface_the_touch_speeds_up_once_the_force_rises() {
    // The shipped contact_speed (0.4 mm/s) is the rigid table's; on 300 N/m the contact
    // force (1 N) lies 3.3 mm deep, 8.3 s at that speed. A quiet sensor's slow rise speeds
    // the touch up; the detection follows the first force within a third of that.
    for scenario in ["iiwa-point", "planar-point"] {
        let soft = cell(scenario, "300 N/m (0.3×)");
        let (touch, detected) = (soft.touch_s.expect("touch"), soft.detected_s.expect("detected"));
        assert!(detected - touch <= (1.0 / (300.0 * 4e-4)) / 3.0, "{soft:?}");
    }
}

#[test]
fn the_path_waits_for_the_contact_and_runs_from_where_the_tool_touched() {
    use tactus_core::control::controller::Variant;
    use tactus_core::wire::messages::Phase;
    use tactus_plant::scenario::Runner;
    // The planar line slides at up to 5 cm/s (from rest: 1.2 cm in its first second); with the guarded touch-down its clock stands
    // still until the dwell at the touch ends, so the tool comes down where the path starts
    // and presses before it slides. `path_waits_for_contact = false` is the path on the
    // clock: it had run 0.2 m of its line by the touch at 13.6 s, and the tool began to
    // press 1.5 cm from where the path starts.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    for waits in [true, false] {
        let mut set = toml::Table::new();
        set.insert("path_waits_for_contact".into(), toml::Value::Boolean(waits));
        let s = tactus_plant::robustness::scenario_set(&dir, "planar-line", "", &set).expect("scenario");
        let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
        runner.tick().expect("tick");
        let start = *runner.task().controller().last_sample();
        let mut path_moved = 0.0_f64;
        let mut pressing_at = None;
        for k in 1..s.ticks() {
            let x = runner.tick().expect("tick");
            let c = runner.task().controller();
            let sample = c.last_sample();
            if c.contact().phase() == Phase::Contact && !c.contact().holds_path() {
                // Where the tool is along the surface when it begins to press, against where
                // the path starts.
                let off = x.tcp - start.position;
                let along = (off - start.normal * start.normal.dot(&off)).norm();
                let (at, _, _) = *pressing_at.get_or_insert((k, x.true_pressing_force, along));
                if k > at + 1000 {
                    // A second of the path after the dwell: the line is under way.
                    let moved = (sample.position - start.position).norm();
                    assert!(moved > 0.005, "waits = {waits}: the path moved {moved} m a second into the press");
                    break;
                }
                continue;
            }
            path_moved = path_moved.max((sample.position - start.position).norm());
        }
        let (k, force, along) = pressing_at.expect("pressing");
        if waits {
            assert_eq!(path_moved, 0.0, "the held path moved");
            assert!(along < 1e-5, "the tool began to press {along} m along the surface from the path's start");
            assert!(force > 0.25, "pressing began at {force} N (tick {k})");
        } else {
            assert!(path_moved > 0.05 && along > 1e-3, "the path on the clock: {path_moved} m, the tool {along} m");
        }
    }
}

#[test]
fn a_hard_touch_at_the_torque_rows_bound_is_met_by_holding_still_not_by_a_posture_swing() {
    use tactus_core::control::contact::ContactEvent;
    use tactus_core::control::controller::Variant;
    use tactus_plant::scenario::Runner;
    // The iiwa point on the rigid table at the matrix's phase: the touch reads 23.6 N with
    // joint 2 at its torque rows' bound. Rows that took the prior 1000 N/m (or none) for
    // the press found no cheaper way down than a self-motion of 3.9 rad/s, which pressed on
    // to 33 N, broke joint 2's torque limit and fired the reflex; with the touch's own
    // force step (3e6 N/m) the arm holds still and the force law then lets go.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    let s = tactus_plant::robustness::scenario(&dir, "iiwa-point", "rigid = true").expect("scenario");
    let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
    let (mut halted, mut fastest, mut peak) = (None, 0.0_f64, 0.0_f64);
    for k in 0..s.ticks() {
        let x = runner.tick().expect("tick");
        if halted.is_none() && runner.task().controller().contact_event() == ContactEvent::Halted {
            halted = Some(k);
        }
        if let Some(at) = halted {
            if k > at + 100 {
                break;
            }
            fastest = fastest.max(x.omega.amax());
            peak = peak.max(x.true_pressing_force);
        }
    }
    assert!(halted.is_some(), "the approach never halted");
    assert!(fastest < 0.05, "a joint moved at {fastest} rad/s in the second after the touch");
    assert_eq!(runner.task().status().reflexes, 0, "the reflex fired (peak {peak} N)");
    assert!(peak < 25.0, "the touch pressed on to {peak} N");
}

#[test]
fn a_velocity_lag_is_not_taken_for_a_state_delay_and_a_delay_still_is() {
    use tactus_core::control::controller::Variant;
    use tactus_plant::scenario::Runner;
    // A first-order lag of τ is exactly a delay of τ for a command that changes linearly
    // (the approach at constant speed): the 20 ms lag read as two periods there, and kept,
    // put the iiwa circle 1 mm (2·T·v) behind its path. The delay that stops matching is
    // dropped; a true delay matches at every tick and stays.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    for (cell, delay) in [("velocity_lag = 0.02", 0), ("state_delay = 2", 2)] {
        let s = tactus_plant::robustness::scenario(&dir, "iiwa-circle", cell).expect("scenario");
        let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
        let mut identified = Vec::new();
        for k in 0..s.ticks() {
            runner.tick().expect("tick");
            if k % 100 == 0 && k as f64 * s.period > 20.0 {
                identified.push(runner.task().controller().state_delay());
            }
        }
        assert!(identified.iter().all(|&d| d == delay), "{cell}: identified {identified:?}");
    }
}
