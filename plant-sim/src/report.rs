//! The reproduction's outputs: a table beside the paper's figures, JSON, and PNG plots.

use crate::scenario::{Metrics, Run, Scenario};
use plotters::prelude::*;
use std::path::Path;
use tactus_core::control::controller::Variant;

/// Relative reduction of `j_tau` of `m` against the `noopt` run of the same scenario.
pub fn reduction(m: &Metrics, runs: &[Run]) -> Option<f64> {
    let base = runs.iter().find(|r| r.metrics.controller == Variant::Noopt)?;
    if m.controller == Variant::Noopt || base.metrics.j_tau <= 0.0 {
        return None;
    }
    Some(1.0 - m.j_tau / base.metrics.j_tau)
}

/// One JSON object per scenario and controller, with the documented keys.
pub fn json(m: &Metrics, runs: &[Run]) -> serde_json::Value {
    serde_json::json!({
        "scenario": m.scenario,
        "controller": m.controller.name(),
        "touch_s": m.touch_s,
        "tau_initial": m.tau_initial,
        "tau_final": m.tau_final,
        "tau_mean": m.tau_mean,
        "j_tau": m.j_tau,
        "reduction": reduction(m, runs),
        "max_pos_err_m": m.max_pos_err_m,
        "max_force_err_n": m.max_force_err_n,
        "max_true_force_err_n": m.max_true_force_err_n,
        "peak_force_n": m.peak_force_n,
        "overshoot_n": m.overshoot_n,
        "touch_to_settle_s": m.touch_to_settle_s,
        "contact_losses": m.contact_losses,
        "reflexes": m.reflexes,
        "max_ori_err_rad": m.max_ori_err_rad,
        "limit_violations": m.limit_violations,
        "worst_violation": m.worst_violation.map(|v| serde_json::json!({
            "joint": v.joint + 1, "kind": v.kind, "excess": v.excess, "t": v.t
        })),
        "chatter": m.chatter,
        "mean_iterations": m.mean_iterations,
        "max_iterations": m.max_iterations,
        "tracking_ticks": m.tracking_ticks,
        "unconverged_ticks": m.unconverged_ticks,
        "infeasible_ticks": m.infeasible_ticks,
        "saturated_ticks": m.saturated_ticks,
        "guard_interventions": m.guard_interventions,
    })
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".to_string(), |v| format!("{v:.digits$}"))
}

/// The table for one scenario, with the paper's figures beneath.
pub fn table(scenario: &Scenario, runs: &[Run]) -> String {
    let mut s = String::new();
    s += &format!(
        "\n== {} — {} ({} ticks of {} ms; errors after t = {} s)\n",
        scenario.name,
        scenario.description,
        scenario.ticks(),
        scenario.period * 1e3,
        scenario.settle
    );
    s += &format!(
        "{:<10} {:>7} {:>8} {:>8} {:>8} {:>7} {:>10} {:>9} {:>10} {:>6} {:>26} {:>6} {:>9} {:>6}\n",
        "controller",
        "touch s",
        "τ0 N·m",
        "τend",
        "τmean",
        "Jτ",
        "ΔJτ/noopt",
        "pos m",
        "force N",
        "viol",
        "worst violation",
        "guard",
        "chatter",
        "steps"
    );
    for r in runs {
        let m = &r.metrics;
        let worst = m
            .worst_violation
            .map_or("-".to_string(), |v| format!("j{} {} +{:.3} at {:.2}s", v.joint + 1, v.kind, v.excess, v.t));
        s += &format!(
            "{:<10} {:>7} {:>8.3} {:>8.3} {:>8.3} {:>7.2} {:>10} {:>9.2e} {:>10.2e} {:>6} {:>26} {:>6} {:>9.2e} {:>6.1}\n",
            m.controller.name(),
            opt(m.touch_s, 3),
            m.tau_initial,
            m.tau_final,
            m.tau_mean,
            m.j_tau,
            reduction(m, runs).map_or("-".into(), |x| format!("{:+.1}%", -100.0 * x)),
            m.max_pos_err_m,
            m.max_force_err_n,
            m.limit_violations,
            worst,
            m.guard_interventions,
            m.chatter,
            m.mean_iterations,
        );
        if let Some(o) = m.max_ori_err_rad {
            s += &format!("{:<10} orientation error after settling {:.2e} rad\n", "", o);
        }
        let ticks = r.trace.len().max(1) as f64;
        s += &format!(
            "{:<10} true force: error after settling {:.2e} N (measured {:.2e}), peak {:.3} N (+{:.3} over target), touch to settled {} s, contact lost {}×; reflexes {}; ticks tracking {:.1}%, saturated {:.1}%, unconverged {:.1}%, infeasible {:.1}%\n",
            "",
            m.max_true_force_err_n,
            m.max_force_err_n,
            m.peak_force_n,
            m.overshoot_n,
            opt(m.touch_to_settle_s, 3),
            m.contact_losses,
            m.reflexes,
            100.0 * m.tracking_ticks as f64 / ticks,
            100.0 * m.saturated_ticks as f64 / ticks,
            100.0 * m.unconverged_ticks as f64 / ticks,
            100.0 * m.infeasible_ticks as f64 / ticks,
        );
    }
    let p = &scenario.paper;
    s += &format!(
        "paper:     touch {} s, τend {} (opt) vs {} (no opt), Jτ {} vs {}, reduction {}, errors {} m / {} N / {} rad; {}\n",
        opt(p.touch_s, 2),
        opt(p.tau_final_rnn, 2),
        opt(p.tau_final_noopt, 2),
        opt(p.j_tau_rnn, 1),
        opt(p.j_tau_noopt, 1),
        p.reduction.map_or("-".into(), |x| format!("-{:.1}%", 100.0 * x)),
        opt(p.max_pos_err_m, 4),
        opt(p.max_force_err_n, 1),
        opt(p.max_ori_err_rad, 4),
        p.notes
    );
    s
}

fn colour(v: Variant) -> RGBColor {
    match v {
        Variant::Rnn => RGBColor(0, 90, 200),
        Variant::Noopt => RGBColor(220, 40, 40),
        Variant::Jmpi => RGBColor(40, 150, 40),
    }
}

use tactus_scope::plot::{panel, register_font, Series, JOINT_COLOURS};

/// Writes `DIR/<scenario>.png`: position error, contact force, ‖τ‖ per controller, and
/// joint angles (against their limits) and velocities of the network and of JMPI.
pub fn plot(scenario: &Scenario, runs: &[Run], dir: &Path) -> Result<std::path::PathBuf, String> {
    register_font()?;
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let file = dir.join(format!("{}.png", scenario.name));
    let n = scenario.robot.model.dof();
    let limits = scenario.robot.limits;
    {
        let root = BitMapBackend::new(&file, (1400, 1500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let root = root
            .titled(&format!("{}: {}", scenario.name, scenario.description), ("sans-serif", 22))
            .map_err(|e| e.to_string())?;
        let areas = root.split_evenly((4, 2));
        let d = scenario.duration;
        // Thin the traces: at most ~2000 points per line.
        let stride = |r: &Run| (r.trace.len() / 2000).max(1);
        let per_controller = |f: &dyn Fn(&crate::scenario::Sample) -> f64| -> Vec<Series> {
            runs.iter()
                .map(|r| {
                    let pts = r.trace.iter().step_by(stride(r)).map(|s| (s.t, f(s))).collect();
                    (r.metrics.controller.name().to_string(), colour(r.metrics.controller), pts)
                })
                .collect()
        };
        panel(&areas[0], "(a) tangential position error", "m", d, &per_controller(&|s| s.pos_err), &[])?;
        panel(&areas[1], "(b) pressing force", "N", d, &per_controller(&|s| s.pressing_force), &[])?;
        panel(&areas[2], "(c) ‖τ‖ with and without optimisation", "N·m", d, &per_controller(&|s| s.tau_norm), &[])?;
        if scenario.robot.task.has_orientation() {
            panel(&areas[3], "(d) orientation error", "rad", d, &per_controller(&|s| s.ori_err), &[])?;
        } else {
            panel(&areas[3], "(d) pressing-force error", "N", d, &per_controller(&|s| s.force_err), &[])?;
        }
        let joints = |r: &Run, f: &dyn Fn(&crate::scenario::Sample, usize) -> f64| -> Vec<Series> {
            (0..n)
                .map(|i| {
                    let pts = r.trace.iter().step_by(stride(r)).map(|s| (s.t, f(s, i))).collect();
                    (format!("θ{}", i + 1), JOINT_COLOURS[i % 8], pts)
                })
                .collect()
        };
        let angle_lines = [limits.position_min[0], limits.position_max[0]];
        let rate_lines = [limits.velocity_min[0], limits.velocity_max[0]];
        let slots = [(Variant::Rnn, 4, 5), (Variant::Jmpi, 6, 7)];
        for (v, a_slot, w_slot) in slots {
            if let Some(r) = runs.iter().find(|r| r.metrics.controller == v) {
                panel(
                    &areas[a_slot],
                    &format!("joint angles, {} (limits in black)", v.name()),
                    "rad",
                    d,
                    &joints(r, &|s, i| s.q[i]),
                    &angle_lines,
                )?;
                panel(
                    &areas[w_slot],
                    &format!("joint velocities, {}", v.name()),
                    "rad/s",
                    d,
                    &joints(r, &|s, i| s.omega[i]),
                    &rate_lines,
                )?;
            }
        }
        root.present().map_err(|e| format!("cannot write {}: {e}", file.display()))?;
    }
    Ok(file)
}
