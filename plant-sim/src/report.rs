//! The reproduction's outputs: a table beside the paper's figures, JSON, and PNG plots.

use crate::scenario::{Metrics, Run, Scenario};
use plotters::prelude::*;
use std::path::Path;
use tactus_core::controller::Variant;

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

const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the bundled font once; plotters' ab_glyph back end needs no system fonts.
fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .map_err(|_| "the bundled DejaVuSans.ttf is not a valid font".to_string())
    })
    .clone()
}

fn colour(v: Variant) -> RGBColor {
    match v {
        Variant::Rnn => RGBColor(0, 90, 200),
        Variant::Noopt => RGBColor(220, 40, 40),
        Variant::Jmpi => RGBColor(40, 150, 40),
    }
}

const JOINT_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
/// Named, coloured line: label, colour, (t, y) points.
type Series = (String, RGBColor, Vec<(f64, f64)>);

fn panel(
    area: &Area,
    title: &str,
    y_label: &str,
    duration: f64,
    series: &[Series],
    hlines: &[f64],
) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, _, pts) in series {
        for &(_, y) in pts {
            if y.is_finite() {
                lo = lo.min(y);
                hi = hi.max(y);
            }
        }
    }
    for &h in hlines {
        lo = lo.min(h);
        hi = hi.max(h);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..duration, (lo - pad)..(hi + pad))
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_label)
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|e| err(&e))?;
    for &h in hlines {
        chart
            .draw_series(LineSeries::new(vec![(0.0, h), (duration, h)], BLACK.mix(0.6).stroke_width(1)))
            .map_err(|e| err(&e))?;
    }
    for (name, c, pts) in series {
        let c = *c;
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(|e| err(&e))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()
        .map_err(|e| err(&e))?;
    Ok(())
}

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
