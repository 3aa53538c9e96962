//! Plots of a recording: `tactus plot run.mcap DIR` draws what the file's channels hold,
//! read back with the `mcap` reader, so a reader sees what a run did without a viewer.

use crate::channels::{topics, Description};
use crate::read::read_file;
use plotters::prelude::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use tactus_core::RobotModel;

const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the bundled DejaVu Sans (its licence beside it in `assets/`) once:
/// plotters' ab_glyph back end needs no system fonts.
pub fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .map_err(|_| "the bundled DejaVuSans.ttf is not a valid font".to_string())
    })
    .clone()
}

/// One colour per joint.
pub const JOINT_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// A bitmap drawing area.
pub type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
/// Named, coloured line: label, colour, (t, y) points.
pub type Series = (String, RGBColor, Vec<(f64, f64)>);

/// One time-series panel over `[0, duration]` s with optional horizontal reference lines.
pub fn panel(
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

/// Numbers of `v[key]` (an array), NaN for what is not a number.
fn array(v: &Value, key: &str) -> Vec<f64> {
    v[key].as_array().map_or_else(Vec::new, |a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
}

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or(f64::NAN)
}

/// What [`plot_recording`] drew.
#[derive(Debug, Clone)]
pub struct PlotSummary {
    /// The PNG written.
    pub file: PathBuf,
    /// Ticks read from the file.
    pub ticks: usize,
    /// Their time span, s.
    pub duration: f64,
}

/// Draws `DIR/<file stem>.png` from the ticks of recording `mcap`: pressing force
/// (measured, commanded, true), tangential position error, ‖τ‖, orientation error, joint
/// angles against the URDF's limits, joint-velocity commands, and per-tick compute and
/// wake times. Fails, naming the problem, on a file with no ticks.
pub fn plot_recording(mcap: &Path, dir: &Path) -> Result<PlotSummary, String> {
    let contents = read_file(mcap)?;
    let ticks = contents.json(topics::TICK)?;
    if ticks.is_empty() {
        return Err(format!("{} has no {} messages: nothing to plot", mcap.display(), topics::TICK));
    }
    let limits = contents
        .json(topics::DESCRIPTION)?
        .into_iter()
        .next()
        .and_then(|d| serde_json::from_value::<Description>(d).ok())
        .and_then(|d| RobotModel::from_urdf_str(&d.urdf, &d.base_link, &d.tip_link).ok())
        .map(|m| m.joints().iter().map(|j| (j.limits.lower, j.limits.upper)).collect::<Vec<_>>());
    register_font()?;
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let stem = mcap.file_stem().map_or("run".into(), |s| s.to_string_lossy().into_owned());
    let file = dir.join(format!("{stem}.png"));
    let t0 = num(&ticks[0], "time");
    let t = |v: &Value| num(v, "time") - t0;
    let duration = ticks.iter().map(&t).fold(0.0, f64::max).max(1e-3);
    // At most ~4000 points a line: every tick of a 4 s run, a thinned 30 s one.
    let stride = (ticks.len() / 4000).max(1);
    let series = |name: &str, c: RGBColor, f: &dyn Fn(&Value) -> f64| -> Series {
        (name.to_owned(), c, ticks.iter().step_by(stride).map(|v| (t(v), f(v))).filter(|p| p.1.is_finite()).collect())
    };
    let dof = array(&ticks[0], "q").len();
    let joints = |key: &str| -> Vec<Series> {
        (0..dof)
            .map(|i| {
                let pts =
                    ticks.iter().step_by(stride).map(|v| (t(v), array(v, key).get(i).copied().unwrap_or(f64::NAN)));
                (format!("θ{}", i + 1), JOINT_COLOURS[i % 8], pts.filter(|p| p.1.is_finite()).collect())
            })
            .collect()
    };
    {
        let root = BitMapBackend::new(&file, (1400, 1500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let title = format!("{}: {} ticks, {:.1} s", mcap.display(), ticks.len(), duration);
        let root = root.titled(&title, ("sans-serif", 22)).map_err(|e| e.to_string())?;
        let areas = root.split_evenly((4, 2));
        let blue = RGBColor(0, 90, 200);
        let (red, green) = (RGBColor(220, 40, 40), RGBColor(40, 150, 40));
        panel(
            &areas[0],
            "pressing force: measured, commanded, true",
            "N",
            duration,
            &[
                series("measured", blue, &|v| num(v, "force_n")),
                series("commanded", green, &|v| num(v, "target_force_n")),
                series("true (plant)", red, &|v| num(v, "true_force_n")),
            ],
            &[],
        )?;
        panel(
            &areas[1],
            "tangential position error",
            "m",
            duration,
            &[series("pos err", blue, &|v| num(v, "pos_err_m"))],
            &[],
        )?;
        // A reproduction's file holds the other controllers' ticks too: ‖τ‖ with and
        // without optimisation in one panel.
        let mut taus = vec![series("‖τ‖", blue, &|v| num(v, "tau_norm"))];
        let mut others: Vec<String> = contents
            .messages
            .iter()
            .filter_map(|m| m.topic.strip_prefix("/tactus/compare/").and_then(|r| r.strip_suffix("/tick")))
            .map(str::to_owned)
            .collect();
        others.sort();
        others.dedup();
        for (k, name) in others.iter().enumerate() {
            let theirs = contents.json(&crate::channels::topics::compare(name))?;
            let pts = theirs.iter().step_by(stride).map(|v| (t(v), num(v, "tau_norm"))).filter(|p| p.1.is_finite());
            taus.push((format!("‖τ‖ {name}"), [red, green][k % 2], pts.collect()));
        }
        panel(&areas[2], "‖τ‖ = ‖J_pᵀF‖", "N·m", duration, &taus, &[])?;
        panel(
            &areas[3],
            "orientation error",
            "rad",
            duration,
            &[series("ori err", blue, &|v| num(v, "ori_err_rad"))],
            &[],
        )?;
        let angle_lines: Vec<f64> = limits
            .as_ref()
            .map(|l| l.iter().flat_map(|&(lo, hi)| [lo, hi]).filter(|x| x.is_finite()).collect())
            .unwrap_or_default();
        // The tightest pair of limits only: every joint's would hide the lines.
        let tightest = match (
            angle_lines.iter().copied().filter(|x| *x < 0.0).fold(f64::NEG_INFINITY, f64::max),
            angle_lines.iter().copied().filter(|x| *x > 0.0).fold(f64::INFINITY, f64::min),
        ) {
            (lo, hi) if lo.is_finite() && hi.is_finite() => vec![lo, hi],
            _ => Vec::new(),
        };
        panel(&areas[4], "joint angles (tightest URDF limits in black)", "rad", duration, &joints("q"), &tightest)?;
        panel(&areas[5], "joint-velocity command ω", "rad/s", duration, &joints("omega"), &[])?;
        panel(
            &areas[6],
            "per tick: compute and wake",
            "µs",
            duration,
            &[series("compute", blue, &|v| num(v, "compute_us")), series("wake", red, &|v| num(v, "wake_us"))],
            &[],
        )?;
        panel(
            &areas[7],
            "network steps per tick",
            "steps",
            duration,
            &[series("iterations", blue, &|v| num(v, "iterations"))],
            &[],
        )?;
        root.present().map_err(|e| format!("cannot write {}: {e}", file.display()))?;
    }
    Ok(PlotSummary { file, ticks: ticks.len(), duration })
}
