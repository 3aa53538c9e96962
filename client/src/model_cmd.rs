//! `tactus model check|fk`: load a robot config and print its kinematics.

use crate::exit;
use clap::Subcommand;
use nalgebra::Vector3;
use std::path::PathBuf;
use tactus_core::control::robot::RobotConfig;
use tactus_core::{JointKind, JointVector, KinematicsWorkspace};

#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Load a robot config and its URDF; print joints, axes, limits, base, tip and the TCP at zero.
    Check {
        /// Robot config file (TOML), e.g. configs/iiwa7.toml.
        config: PathBuf,
    },
    /// Forward kinematics at given joint values: TCP position p, rotation R, Jacobian J
    /// (6×n, base frame, linear rows first); with --force also tau = J_pᵀF, grad = Hᵀtau, H.
    Fk {
        /// Robot config file (TOML).
        config: PathBuf,
        /// Joint values, rad (m for prismatic joints), comma-separated, one per joint.
        #[arg(long, allow_hyphen_values = true)]
        q: String,
        /// Contact force at the TCP, N, base frame: fx,fy or fx,fy,fz.
        #[arg(long, allow_hyphen_values = true)]
        force: Option<String>,
        /// Print one JSON object with keys p, R, J, tau, grad, H.
        #[arg(long)]
        json: bool,
    },
}

/// Parses a comma-separated list of finite numbers; the error names the option and entry.
pub fn parse_numbers(option: &str, text: &str) -> Result<Vec<f64>, String> {
    text.split(',')
        .enumerate()
        .map(|(i, s)| {
            let s = s.trim();
            let v: f64 = s.parse().map_err(|_| format!("--{option}: entry {i} `{s}` is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("--{option}: entry {i} is {s}: values must be finite"))
            }
        })
        .collect()
}

fn load(config: &std::path::Path) -> Result<RobotConfig, u8> {
    RobotConfig::load(config).map_err(|e| {
        eprintln!("error: {e}");
        exit::CONFIG
    })
}

pub fn run(cmd: ModelCommand) -> u8 {
    match cmd {
        ModelCommand::Check { config } => match load(&config) {
            Ok(cfg) => {
                print_summary(&cfg);
                exit::OK
            }
            Err(code) => code,
        },
        ModelCommand::Fk { config, q, force, json } => {
            let cfg = match load(&config) {
                Ok(c) => c,
                Err(code) => return code,
            };
            match fk(&cfg, &q, force.as_deref(), json) {
                Ok(()) => exit::OK,
                Err(msg) => {
                    eprintln!("error: {msg}");
                    exit::BAD_VALUE
                }
            }
        }
    }
}

fn print_summary(cfg: &RobotConfig) {
    let m = &cfg.model;
    println!("robot {} from {}", m.name, cfg.urdf_path.display());
    println!("chain {} -> {} with {} movable joints, task {:?}", m.base_link, m.tip_link, m.dof(), cfg.task);
    println!(
        "{:<3} {:<18} {:<10} {:<24} {:>16} {:>14} {:>12}",
        "#", "joint", "kind", "axis (base, at zero)", "position rad", "velocity rad/s", "torque N·m"
    );
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(m, &JointVector::zeros());
    let l = &cfg.limits;
    for (i, j) in m.joints().iter().enumerate() {
        let kind = match j.kind {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
        };
        let a = ws.axes[i];
        println!(
            "{:<3} {:<18} {:<10} {:<24} {:>16} {:>14} {:>12}",
            i + 1,
            j.name,
            kind,
            format!("[{:+.3}, {:+.3}, {:+.3}]", a.x, a.y, a.z),
            format!("[{:+.3}, {:+.3}]", l.position_min[i], l.position_max[i]),
            format!("±{:.3}", l.velocity_max[i]),
            format!("±{:.1}", l.torque_max[i]),
        );
    }
    let p = ws.tcp_position();
    println!("TCP at zero: [{:.4}, {:.4}, {:.4}] m", p.x, p.y, p.z);
    for w in &cfg.warnings {
        println!("warning: {w}");
    }
    println!("ok");
}

fn fk(cfg: &RobotConfig, q_text: &str, force_text: Option<&str>, json: bool) -> Result<(), String> {
    let m = &cfg.model;
    let n = m.dof();
    let qs = parse_numbers("q", q_text)?;
    if qs.len() != n {
        return Err(format!("--q has {} values; robot {} has {n} joints", qs.len(), m.name));
    }
    let force = match force_text {
        None => None,
        Some(t) => {
            let f = parse_numbers("force", t)?;
            match f.len() {
                2 => Some(Vector3::new(f[0], f[1], 0.0)),
                3 => Some(Vector3::new(f[0], f[1], f[2])),
                k => return Err(format!("--force has {k} values; give fx,fy or fx,fy,fz")),
            }
        }
    };
    let mut q = JointVector::zeros();
    q.rows_mut(0, n).copy_from_slice(&qs);
    let mut ws = KinematicsWorkspace::new();
    ws.compute_pose_and_jacobian(m, &q);
    if let Some(f) = &force {
        ws.compute_force_hessian(m, f);
    }
    let p: Vec<f64> = ws.tcp_position().iter().copied().collect();
    let r: Vec<Vec<f64>> = (0..3).map(|i| (0..3).map(|j| ws.tcp.rotation[(i, j)]).collect()).collect();
    let jac: Vec<Vec<f64>> = (0..6).map(|i| (0..n).map(|j| ws.jacobian[(i, j)]).collect()).collect();
    let tau: Vec<f64> = ws.tau.rows(0, n).iter().copied().collect();
    let grad: Vec<f64> = ws.torque_norm_gradient.rows(0, n).iter().copied().collect();
    let h: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| ws.force_hessian[(i, j)]).collect()).collect();
    if json {
        let mut obj = serde_json::json!({ "p": p, "R": r, "J": jac });
        if force.is_some() {
            obj["tau"] = serde_json::json!(tau);
            obj["grad"] = serde_json::json!(grad);
            obj["H"] = serde_json::json!(h);
        }
        println!("{obj}");
    } else {
        let row = |v: &[f64]| v.iter().map(|x| format!("{x:+.6}")).collect::<Vec<_>>().join(" ");
        println!("p (m)     = [{}]", row(&p));
        println!("R         =");
        r.iter().for_each(|x| println!("  [{}]", row(x)));
        println!("J (6x{n}, linear rows first) =");
        jac.iter().for_each(|x| println!("  [{}]", row(x)));
        if force.is_some() {
            println!("tau (N·m) = [{}]   ‖tau‖ = {:.6}", row(&tau), ws.tau.norm());
            println!("grad      = [{}]", row(&grad));
            println!("H ({n}x{n}) =");
            h.iter().for_each(|x| println!("  [{}]", row(x)));
        }
    }
    Ok(())
}
