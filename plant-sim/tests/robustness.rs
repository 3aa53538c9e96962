//! The robustness matrix (`tactus-sim robustness`): what holds in every cell, and what holds
//! where the targets are met (the README shows every figure, met or not).

use std::path::PathBuf;
use std::sync::OnceLock;
use tactus_plant::robustness::{matrix, CellFigures, CELLS, SCENARIOS};

fn cells() -> &'static Vec<CellFigures> {
    static CELLS_RUN: OnceLock<Vec<CellFigures>> = OnceLock::new();
    CELLS_RUN.get_or_init(|| {
        matrix(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios"), &[], None)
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
fn a_force_past_the_torque_limit_ends_in_the_torque_reflex_and_a_real_retreat() {
    use tactus_core::controller::Variant;
    use tactus_core::messages::Fault;
    use tactus_core::setpoint::ForceProfile;
    use tactus_plant::scenario::Runner;
    // 40 N on the planar point asks joint 1 for about 12 N·m of contact torque, past its
    // 10 N·m. The torque rows slow the press near the limit but one step still crosses it
    // (not yet the "stops at the limit"); the reflex must then really retreat even
    // with a joint at the edge of its box (a uniform scaling of the retreat stalled there,
    // holding 34 N).
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/scenarios");
    let mut s = tactus_plant::robustness::scenario(&dir, "planar-point", "stiffness = 1e5").expect("scenario");
    s.setpoint.force = ForceProfile::Constant { newtons: 40.0 };
    let mut runner = Runner::new(&s, Variant::Rnn).expect("runner");
    let trace: Vec<_> = (0..s.ticks()).map(|_| runner.tick().expect("tick")).collect();
    let fired = trace.iter().position(|x| x.fault == Fault::TorqueLimit).expect("the torque reflex fired");
    let worst = trace[..fired].iter().map(|x| x.tau.amax()).fold(0.0, f64::max);
    assert!(worst <= 1.05 * s.robot.limits.torque_max[0], "the rows held it near the limit: {worst}");
    let later = (1.0 / s.period) as usize;
    let after = &trace[(fired + later).min(trace.len() - 1)];
    assert!(after.true_force.norm() < 1.0, "retreated off the surface a second later: {after:?}");
    let along = (after.tcp.x - trace[fired].tcp.x).abs();
    assert!(along <= 1e-3, "no motion along the surface: {along}");
}
