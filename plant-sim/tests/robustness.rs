//! The robustness matrix (`tactus-sim robustness`): what holds in every cell, and what holds
//! where the targets are met (the README shows every figure, met or not).

use std::path::PathBuf;
use std::sync::OnceLock;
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
    use tactus_core::controller::Variant;
    use tactus_core::setpoint::ForceProfile;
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
    use tactus_core::contact::ContactEvent;
    use tactus_core::controller::Variant;
    use tactus_plant::scenario::Runner;
    // The planar line presses 1 N at 1 kHz; under 300/s servos the arm's pose trails its
    // set-point by 2.7 µm at contact_speed, which on 1e6 N/m is 2.7 N. The halt takes that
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
        assert!(at_halt > 0.0 && at_halt <= 1.5 * fd, "{cell}: {at_halt} N at the halt");
        // The lag running on would add 2.7 N (1e6 N/m) to 16 N (rigid); what is left is the
        // last tick's motion and the dwell's hold (0.03 N on 1e6 N/m, 0.3 N on the table).
        assert!(
            after <= at_halt + 0.5 * fd && after <= 2.0 * fd,
            "{cell}: {at_halt} N at the halt, {after} N in the 30 ticks after"
        );
    }
}

#[test]
fn a_torque_limit_lowered_under_a_press_fires_the_reflex_and_the_arm_really_retreats() {
    use tactus_core::controller::Variant;
    use tactus_core::messages::Fault;
    use tactus_core::setpoint::ForceProfile;
    use tactus_plant::scenario::Runner;
    // 25 N on the planar point (about 7.5 N·m on joint 1), then a reload lowers the torque
    // limit to 6 N·m: the reflex fires at once and must really retreat, along the normal only
    // (a uniform scaling of the retreat once stalled with a joint at the edge of its box).
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    let mut s = tactus_plant::robustness::scenario(&dir, "planar-point", "stiffness = 1e5").expect("scenario");
    s.setpoint.force = ForceProfile::Constant { newtons: 25.0 };
    let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
    let settle = (20.0 / s.period) as usize;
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
fn every_cell_off_the_rigid_table_meets_every_target_wherever_in_the_period_it_touches_and_on_it_where_the_touch_is_gentle(
) {
    // Where in the period the tool meets the surface decides how deep the last period's
    // approach goes, and the matrix runs one phase per cell: four, a quarter of a period's
    // approach apart. (A touch that halted just over the contact force and settled just
    // under it once skipped the touch-down secant: the planar line on 1e5 N/m overshot 157%
    // at one phase in four.) The rigid table's cells are judged in the next test.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    let runs = matrix(&dir, &[], None, 4, &toml::Table::new(), DURATION).expect("the phases run");
    assert_eq!(runs.len(), 4 * SCENARIOS.len() * CELLS.len());
    for c in &runs {
        // The rigid table's too: never past the hard limit without the reflex.
        assert!(c.peak_n <= 50.0 || c.reflexes > 0, "{c:?}");
    }
    // On the rigid table the phase decides the touch (next test), and only the touch: a run
    // whose touch stayed under 3× Fd meets every target on the slide too. (The circle's
    // slide missed by 1.2–3.0 N at gentle touches while the step feed-forward took off the
    // last command's curvature instead of the new one's, and the torque rows counted the
    // feed-forward's normal motion as pressing into the table.)
    for scenario in SCENARIOS {
        let gentle = runs
            .iter()
            .filter(|c| c.scenario == scenario && c.cell.contains("rigid") && c.peak_n <= 3.0 * c.force_n)
            .collect::<Vec<_>>();
        assert!(!gentle.is_empty(), "{scenario}: no rigid touch under 3×Fd at four phases");
        for c in gentle {
            let why = targets_missed(c);
            assert!(why.is_empty(), "{} / {}: {} (peak {:.2} N)", c.scenario, c.cell, why.join("; "), c.peak_n);
        }
    }
    let failed: Vec<String> = runs
        .iter()
        .filter(|c| !c.cell.contains("rigid"))
        .filter_map(|c| {
            let why = targets_missed(c);
            (!why.is_empty())
                .then(|| format!("{} / {}: {} (peak {:.2} N)", c.scenario, c.cell, why.join("; "), c.peak_n))
        })
        .collect();
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}

#[test]
fn every_cell_but_the_rigid_touches_that_the_phase_decides_meets_every_target() {
    // On a rigid table the servos are the only compliance (3e6 to 1e7 N/m along the normal):
    // the touch presses K·v·δ, δ how far into its period the tool meets the table, so
    // these cells meet every target at some phases and not at others (README, `--phases
    // 10`: the iiwa point and circle at 6, the planar line at 5 of 10; the safety test
    // above holds at all). Any other cell missing a target is a regression.
    let phase_bound = [("iiwa-point", "rigid"), ("iiwa-circle", "rigid"), ("planar-line", "rigid")];
    let mut unexpected = Vec::new();
    for c in cells() {
        let why = targets_missed(c);
        if !why.is_empty() && !phase_bound.contains(&(c.scenario.as_str(), c.cell.as_str())) {
            unexpected.push(format!("{} / {}: {}", c.scenario, c.cell, why.join("; ")));
        }
    }
    assert!(unexpected.is_empty(), "{}", unexpected.join("\n"));
}
