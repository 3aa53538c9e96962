//! Where the arm can go: the ball its links span around the shoulder, and the cell's box.
//!
//! Every set-point is checked against a [`Workspace`] before it is taken
//! ([`crate::task::OrderKind::resolve`]), so a mistyped coordinate (`1e9,0,0`) is refused
//! by name instead of driving the arm at its joint-speed limits towards a point it can
//! never reach.
//!
//! **The reach.** A revolute joint turns everything after it about an axis through its own
//! origin, so the distance from that origin to the next joint's origin never changes; a
//! prismatic joint adds at most its travel. By the triangle inequality the TCP then lies
//! within `Σ (segment lengths) + Σ (travels) + |tool|` of any point of the first joint's axis
//! from which the second joint's origin keeps a fixed distance: the point of that axis
//! nearest the second joint, the *shoulder* (the iiwa's joint 2). The bound is exact for a
//! stretched-out arm and sound for every configuration; joint limits only shrink what is
//! reachable, so a point inside the ball may still be refused later by the controller's
//! limits (it holds at the nearest point it can reach), but a point outside it is never
//! reachable.
//!
//! **The cell.** `[limits] workspace = { min = [x, y, z], max = [x, y, z] }` (m, base
//! frame): the box the TCP must stay in (a table below, a wall, a fence).
//!
//! **Paths.** Both sets are convex, so a segment lies inside when its ends do; a circle or
//! arc is bounded exactly (the extremes of `a·cos φ + b·sin φ` over the swept angle). The
//! TCP's own position is never judged: a path that starts there may lead back inside.
//! Everything here is `Copy` and allocation-free: the real-time thread checks orders too.

use crate::control::setpoint::{orthonormal, Path, Setpoint};
use crate::robot::model::{JointKind, RobotModel};
use crate::robot::TaskSpace;
use nalgebra::Vector3;

/// Longest robot name a [`Workspace`] carries (for its refusals), bytes.
pub const ROBOT_NAME_LEN: usize = 32;

/// The cell's box, m, base frame: `min[i] ≤ p[i] ≤ max[i]` for each axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellBox {
    /// Lower corner, m.
    pub min: [f64; 3],
    /// Upper corner, m.
    pub max: [f64; 3],
}

/// What the arm can reach and where it may go; see the module's documentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    /// Point of the first joint's axis the reach is measured from, m, base frame.
    pub shoulder: Vector3<f64>,
    /// Farthest the TCP can be from the shoulder, m.
    pub reach: f64,
    /// `[limits] workspace`, when set.
    pub cell: Option<CellBox>,
    /// The robot's name (from its URDF), for refusals; zero-padded UTF-8.
    name: [u8; ROBOT_NAME_LEN],
}

/// A path point outside the workspace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outside {
    /// Farther from the shoulder than the arm reaches.
    Reach {
        /// Which point (`target`, `path.to`, `circle`, ...).
        what: &'static str,
        /// The point (for a circle or arc, its point farthest from the shoulder), m.
        point: [f64; 3],
        /// Its distance from the shoulder, m.
        distance: f64,
        /// The reach, m.
        reach: f64,
        /// The robot's name.
        robot: [u8; ROBOT_NAME_LEN],
    },
    /// Outside the cell's box along one axis.
    Cell {
        /// Which point.
        what: &'static str,
        /// Axis: 0 x, 1 y, 2 z.
        axis: usize,
        /// The path's extreme coordinate on that axis, m.
        value: f64,
        /// The box's bounds on that axis, m.
        bounds: [f64; 2],
    },
}

/// Numbers as an operator reads them: 1e9, 1.27, -0.068, 2.5e-7.
struct Short(f64);

impl std::fmt::Display for Short {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let x = self.0;
        if x == 0.0 || !x.is_finite() {
            return write!(f, "{x}");
        }
        let a = x.abs();
        if !(1e-3..1e5).contains(&a) {
            // Three significant digits, trailing zeros of the mantissa dropped: 1e9, 1.23e-7.
            let exp = a.log10().floor() as i32;
            let mantissa = x / 10f64.powi(exp);
            let m = (mantissa * 100.0).round() / 100.0;
            return write!(f, "{m}e{exp}");
        }
        // Four significant digits (at most four decimals), trailing zeros dropped.
        let decimals = (3 - a.log10().floor() as i32).clamp(0, 4);
        let scale = 10f64.powi(decimals);
        write!(f, "{}", (x * scale).round() / scale)
    }
}

fn name_str(name: &[u8; ROBOT_NAME_LEN]) -> &str {
    crate::text::unpadded(name).unwrap_or("the arm")
}

impl std::fmt::Display for Outside {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Outside::Reach { what, point, distance, reach, robot } => write!(
                f,
                "{what} ({}, {}, {}) is {} m from the shoulder; {} reaches {} m",
                Short(point[0]),
                Short(point[1]),
                Short(point[2]),
                Short(*distance),
                name_str(robot),
                Short(*reach)
            ),
            Outside::Cell { what, axis, value, bounds } => write!(
                f,
                "{what} reaches {} = {} m, outside [limits] workspace [{}, {}] m",
                ["x", "y", "z"][*axis],
                Short(*value),
                Short(bounds[0]),
                Short(bounds[1])
            ),
        }
    }
}

/// Where `a·cos φ + b·sin φ` is least and greatest for `φ` from `start` to `end` (rad, either
/// order), and those values: the ends, or the peaks `±√(a²+b²)` wherever the sweep holds them.
/// Returns `((φ_min, min), (φ_max, max))`.
fn trig_extremes(a: f64, b: f64, start: f64, end: f64) -> ((f64, f64), (f64, f64)) {
    use std::f64::consts::{PI, TAU};
    let (lo, hi) = if start <= end { (start, end) } else { (end, start) };
    let at = |phi: f64| a * phi.cos() + b * phi.sin();
    let r = a.hypot(b);
    // The maximum sits at φ = atan2(b, a) + 2πk, the minimum half a turn further: the first
    // such angle at or after `lo`, if it is not past `hi`.
    let first_after = |phi0: f64| phi0 + ((lo - phi0) / TAU).ceil() * TAU;
    let peak = first_after(b.atan2(a));
    let trough = first_after(b.atan2(a) + PI);
    let end_max = if at(lo) >= at(hi) { (lo, at(lo)) } else { (hi, at(hi)) };
    let end_min = if at(lo) <= at(hi) { (lo, at(lo)) } else { (hi, at(hi)) };
    let max = if peak <= hi { (peak, r) } else { end_max };
    let min = if trough <= hi { (trough, -r) } else { end_min };
    (min, max)
}

impl Workspace {
    /// No bound at all: for tests of the other rules of an order.
    pub const UNBOUNDED: Workspace = Workspace {
        shoulder: Vector3::new(0.0, 0.0, 0.0),
        reach: f64::INFINITY,
        cell: None,
        name: [0; ROBOT_NAME_LEN],
    };

    /// The workspace of `model`, with prismatic joints travelling at most `travel[i]` (m;
    /// entries of revolute joints are ignored) and the cell's box `cell`. May allocate.
    pub fn of_model(model: &RobotModel, travel: &[f64], cell: Option<CellBox>) -> Workspace {
        let joints = model.joints();
        let first = &joints[0];
        let o1 = first.origin.translation.vector;
        let axis1 = first.origin.rotation * first.axis.into_inner();
        // The second joint's origin (or the TCP's, for a one-joint chain) with q1 = 0.
        let next_offset = joints.get(1).map_or(model.tip.translation.vector, |j| j.origin.translation.vector);
        let o2 = first.origin * nalgebra::Point3::from(next_offset);
        let (shoulder, first_segment) = if first.kind == JointKind::Prismatic {
            // The axis itself moves nothing sideways; measure from the first origin and add
            // the travel.
            (o1, next_offset.norm() + travel.first().copied().unwrap_or(0.0).abs())
        } else {
            let along = (o2.coords - o1).dot(&axis1);
            let foot = o1 + axis1 * along;
            (foot, (o2.coords - foot).norm())
        };
        let mut reach = first_segment;
        for (i, j) in joints.iter().enumerate().skip(1) {
            let seg = joints.get(i + 1).map_or(model.tip.translation.vector, |n| n.origin.translation.vector);
            reach += seg.norm();
            if j.kind == JointKind::Prismatic {
                reach += travel.get(i).copied().unwrap_or(0.0).abs();
            }
        }
        Workspace { shoulder, reach, cell, name: crate::text::padded(&model.name) }
    }

    /// The same workspace with the cell's box `cell`.
    pub fn with_cell(self, cell: Option<CellBox>) -> Workspace {
        Workspace { cell, ..self }
    }

    /// The robot's name, for messages.
    pub fn robot(&self) -> &str {
        name_str(&self.name)
    }

    /// The robot's name as the wire carries it, zero-padded.
    pub fn robot_bytes(&self) -> [u8; ROBOT_NAME_LEN] {
        self.name
    }

    fn within_reach(&self, what: &'static str, point: Vector3<f64>, distance: f64) -> Result<(), Outside> {
        // Written so that NaN fails (it cannot reach here validated, but never accept it).
        if distance <= self.reach {
            return Ok(());
        }
        Err(Outside::Reach { what, point: point.into(), distance, reach: self.reach, robot: self.name })
    }

    fn within_cell(&self, what: &'static str, axis: usize, lo: f64, hi: f64, task: TaskSpace) -> Result<(), Outside> {
        let Some(cell) = self.cell else { return Ok(()) };
        if task == TaskSpace::Planar && axis == 2 {
            return Ok(());
        }
        let bounds = [cell.min[axis], cell.max[axis]];
        if !(lo >= bounds[0]) {
            return Err(Outside::Cell { what, axis, value: lo, bounds });
        }
        if !(hi <= bounds[1]) {
            return Err(Outside::Cell { what, axis, value: hi, bounds });
        }
        Ok(())
    }

    /// A point of the path: inside the reach and the cell.
    fn check_point(&self, what: &'static str, p: Vector3<f64>, task: TaskSpace) -> Result<(), Outside> {
        let distance = (p - self.shoulder).norm();
        self.within_reach(what, p, distance)?;
        (0..3).try_for_each(|axis| self.within_cell(what, axis, p[axis], p[axis], task))
    }

    /// `centre + radius·(cos φ·u + sin φ·v)` for φ from `start` to `end`, bounded exactly.
    fn check_arc(
        &self,
        what: &'static str,
        centre: [f64; 3],
        radius: f64,
        (u, v): ([f64; 3], [f64; 3]),
        (start, end): (f64, f64),
        task: TaskSpace,
    ) -> Result<(), Outside> {
        let (u, v) = orthonormal(u, v);
        let centre = Vector3::from(centre);
        // |c + r(u cos φ + v sin φ) − s|² = |d|² + r² + 2r(d·u cos φ + d·v sin φ).
        let d = centre - self.shoulder;
        let (_, (phi, hi)) = trig_extremes(d.dot(&u), d.dot(&v), start, end);
        let farthest = centre + (u * phi.cos() + v * phi.sin()) * radius;
        let distance = (d.norm_squared() + radius * radius + 2.0 * radius * hi).max(0.0).sqrt();
        self.within_reach(what, farthest, distance)?;
        (0..3).try_for_each(|axis| {
            let ((_, lo), (_, hi)) = trig_extremes(u[axis] * radius, v[axis] * radius, start, end);
            self.within_cell(what, axis, centre[axis] + lo, centre[axis] + hi, task)
        })
    }

    /// The first point of `setpoint`'s path outside the reach or the cell, if any. A segment
    /// is inside a convex set when its ends are; the TCP a line starts from is never judged
    /// (a way back in is a way back in). The set-point must have passed
    /// [`Setpoint::validate`]. Real-time safe (`core/tests/no_alloc.rs` runs it in the tick).
    pub fn check(&self, setpoint: &Setpoint, task: TaskSpace) -> Result<(), Outside> {
        use std::f64::consts::TAU;
        match setpoint.path {
            Path::Hold { point } => self.check_point("target", point.into(), task),
            Path::Line { to, .. } => self.check_point("path.to", to.into(), task),
            Path::Oscillate { centre, axis, amplitude, .. } => {
                let a = Vector3::from(axis).normalize() * amplitude;
                self.check_point("oscillation", Vector3::from(centre) + a, task)?;
                self.check_point("oscillation", Vector3::from(centre) - a, task)
            }
            Path::Circle { centre, radius, u, v, .. } => {
                self.check_arc("circle", centre, radius, (u, v), (0.0, TAU), task)
            }
            Path::Arc { centre, radius, start, end, u, v, .. } => {
                self.check_arc("arc", centre, radius, (u, v), (start, end), task)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trig_extremes_match_a_fine_sweep() {
        let cases = [
            (1.0, 0.0, 0.0, std::f64::consts::TAU),
            (0.3, -0.7, 0.2, 1.1),
            (-0.5, 0.5, -3.0, 0.4),
            (0.2, 0.9, 5.0, 2.0),
            (1.0, 1.0, 10.0, 10.5),
            (0.0, 2.0, -20.0, -18.0),
        ];
        for (a, b, s, e) in cases {
            let ((_, min), (_, max)) = trig_extremes(a, b, s, e);
            let (mut fmin, mut fmax) = (f64::INFINITY, f64::NEG_INFINITY);
            for i in 0..=100_000 {
                let phi = s + (e - s) * i as f64 / 100_000.0;
                let x = a * phi.cos() + b * phi.sin();
                fmin = fmin.min(x);
                fmax = fmax.max(x);
            }
            assert!(
                (min - fmin).abs() < 1e-8 && (max - fmax).abs() < 1e-8,
                "{a} {b} {s} {e}: {min} {max} vs {fmin} {fmax}"
            );
        }
    }

    #[test]
    fn short_numbers_read_as_an_operator_writes_them() {
        let s = |x: f64| Short(x).to_string();
        assert_eq!(s(1e9), "1e9");
        assert_eq!(s(1.266), "1.266");
        assert_eq!(s(8.46852), "8.469");
        assert_eq!(s(0.56012), "0.5601");
        assert_eq!(s(1234.56), "1235");
        assert_eq!(s(-0.068), "-0.068");
        assert_eq!(s(0.0), "0");
        assert_eq!(s(2.5e-7), "2.5e-7");
        assert_eq!(s(123456.0), "1.23e5");
    }
}
