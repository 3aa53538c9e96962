//! Set-points: where the TCP should be, how hard it should press, and on what surface.
//!
//! A [`Setpoint`] is a small `Copy` value, validated once off the real-time thread with
//! [`Setpoint::validate`] and then evaluated allocation-free at any time with
//! [`Setpoint::sample`]. All vectors are in the robot's base frame, m, m/s, N, N/s; planar
//! robots use the x and y components and leave z at zero.
//!
//! Force convention: `F` is the force the tool applies to the surface. The surface normal
//! `n` points from the surface into free space, so pressing with `f > 0` newtons means
//! `F = −f n` (the paper's planar `Fd = [0, −10]` on the surface `y = 0`).

use crate::robot::TaskSpace;
use nalgebra::Vector3;
use serde::Deserialize;

/// Largest commanded TCP speed a set-point may ask for, m/s.
pub const MAX_TCP_SPEED: f64 = 1.0;
/// Largest commanded force a set-point may ask for, N.
pub const MAX_FORCE: f64 = 200.0;
/// Largest commanded force rate a set-point may ask for, N/s.
pub const MAX_FORCE_RATE: f64 = 1000.0;
/// Largest angular rate of a periodic path or force profile, rad/s: far above any motion
/// an arm makes, low enough that `ω·t` stays finite and exact enough at any valid time.
pub const MAX_OMEGA: f64 = 1e3;
/// Largest magnitude of a start time, s (about 30 years of controller time).
pub const MAX_TIME: f64 = 1e9;

/// Position part of a set-point.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Path {
    /// Hold a point.
    Hold {
        /// The point, m.
        point: [f64; 3],
    },
    /// Straight segment from `from` to `to` in `duration` seconds with minimum-jerk timing
    /// (zero speed and acceleration at both ends), then hold `to`.
    Line {
        /// Start, m.
        from: [f64; 3],
        /// End, m.
        to: [f64; 3],
        /// Travel time, s.
        duration: f64,
    },
    /// Back and forth along a line: `p = centre + amplitude·cos(omega·t + phase)·axis`
    /// (the paper's line: centre [0.25, 0], amplitude 0.1 m, omega 0.5 rad/s).
    Oscillate {
        /// Centre of the motion, m.
        centre: [f64; 3],
        /// Direction of the motion (normalised on validation).
        axis: [f64; 3],
        /// Amplitude, m.
        amplitude: f64,
        /// Angular frequency, rad/s.
        omega: f64,
        /// Phase, rad.
        #[serde(default)]
        phase: f64,
    },
    /// Circle `p = centre + radius·(cos(φ)·u + sin(φ)·v)`, `φ = omega·t + phase`, in the
    /// plane spanned by `u` and `v` (orthonormalised on validation).
    Circle {
        /// Centre, m.
        centre: [f64; 3],
        /// Radius, m.
        radius: f64,
        /// Angular speed, rad/s.
        omega: f64,
        /// Phase at t = 0, rad.
        #[serde(default)]
        phase: f64,
        /// First in-plane axis.
        #[serde(default = "default_u")]
        u: [f64; 3],
        /// Second in-plane axis.
        #[serde(default = "default_v")]
        v: [f64; 3],
    },
    /// Motion along a curved surface, a cylinder of axis `u × v` through `centre`: the TCP
    /// goes from angle `start` to `end` (rad, measured from `u` towards `v`) with
    /// minimum-jerk timing in `duration` s, and the contact normal follows the radius
    /// (outwards when `outside`, the paper's quarter arc).
    Arc {
        /// Cylinder axis point, m.
        centre: [f64; 3],
        /// Radius, m.
        radius: f64,
        /// Start angle, rad.
        start: f64,
        /// End angle, rad.
        end: f64,
        /// Travel time, s.
        duration: f64,
        /// True when free space is outside the cylinder (pressing inwards).
        #[serde(default = "default_true")]
        outside: bool,
        /// First in-plane axis.
        #[serde(default = "default_u")]
        u: [f64; 3],
        /// Second in-plane axis.
        #[serde(default = "default_v")]
        v: [f64; 3],
    },
}

fn default_u() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}
fn default_v() -> [f64; 3] {
    [0.0, 1.0, 0.0]
}
fn default_true() -> bool {
    true
}

/// Force magnitude profile, N (positive presses).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum ForceProfile {
    /// `f(t) = newtons`.
    Constant {
        /// Force, N.
        newtons: f64,
    },
    /// Linear from `from` to `to` over `duration` s, then `to`.
    Ramp {
        /// Start force, N.
        from: f64,
        /// End force, N.
        to: f64,
        /// Ramp time, s.
        duration: f64,
    },
    /// `f(t) = mean + amplitude·sin(omega·t + phase)`.
    Sine {
        /// Mean force, N.
        mean: f64,
        /// Amplitude, N.
        amplitude: f64,
        /// Angular frequency, rad/s.
        omega: f64,
        /// Phase, rad.
        #[serde(default)]
        phase: f64,
    },
}

impl Path {
    /// The same path moved by `d`, m.
    pub fn shifted(&self, d: Vector3<f64>) -> Path {
        let add = |p: [f64; 3]| -> [f64; 3] { (Vector3::from(p) + d).into() };
        match *self {
            Path::Hold { point } => Path::Hold { point: add(point) },
            Path::Line { from, to, duration } => Path::Line { from: add(from), to: add(to), duration },
            Path::Oscillate { centre, axis, amplitude, omega, phase } => {
                Path::Oscillate { centre: add(centre), axis, amplitude, omega, phase }
            }
            Path::Circle { centre, radius, omega, phase, u, v } => {
                Path::Circle { centre: add(centre), radius, omega, phase, u, v }
            }
            Path::Arc { centre, radius, start, end, duration, outside, u, v } => {
                Path::Arc { centre: add(centre), radius, start, end, duration, outside, u, v }
            }
        }
    }
}

impl ForceProfile {
    /// The largest force the profile ever asks for, N.
    pub fn peak(&self) -> f64 {
        match *self {
            ForceProfile::Constant { newtons } => newtons.abs(),
            ForceProfile::Ramp { from, to, .. } => from.abs().max(to.abs()),
            ForceProfile::Sine { mean, amplitude, .. } => mean.abs() + amplitude.abs(),
        }
    }
}

/// A complete set-point: path, force profile, surface normal (for flat surfaces) and the
/// controller time at which it starts.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setpoint {
    /// Position part.
    pub path: Path,
    /// Force part.
    pub force: ForceProfile,
    /// Surface normal, pointing into free space (ignored by `Arc`, whose normal follows the radius).
    pub normal: [f64; 3],
    /// Controller time at which `t = 0` of the path and force profile falls, s.
    #[serde(default)]
    pub start_time: f64,
    /// Controller time at which the force profile's `t = 0` falls, when it differs from
    /// `start_time` (a force change during a motion), s.
    #[serde(default)]
    pub force_start_time: Option<f64>,
    /// Where the surface is, m: the path lies on it, give or take this much along the
    /// normal. A guarded touch-down moves fast down to this margin above the path and
    /// slowly within it; `None`: unknown, slowly all the way.
    #[serde(default)]
    pub surface_margin: Option<f64>,
}

/// Set-point evaluated at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetpointSample {
    /// Commanded TCP position `pd`, m.
    pub position: Vector3<f64>,
    /// Its rate `ṗd`, m/s.
    pub velocity: Vector3<f64>,
    /// Commanded force `Fd = −f n`, N.
    pub force: Vector3<f64>,
    /// Its rate `Ḟd`, N/s.
    pub force_rate: Vector3<f64>,
    /// Unit surface normal `n` at the commanded point (the contact frame's z axis).
    pub normal: Vector3<f64>,
}

/// Why a set-point was rejected.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SetpointError {
    /// A number is NaN or infinite.
    #[error("`{field}` is {value}: must be finite")]
    NonFinite {
        /// Field name.
        field: &'static str,
        /// Value.
        value: f64,
    },
    /// A value breaks a rule.
    #[error("`{field}` = {value}: {rule}")]
    Invalid {
        /// Field name.
        field: &'static str,
        /// Value.
        value: f64,
        /// The rule.
        rule: &'static str,
    },
    /// A planar robot was given a 3-D set-point.
    #[error("`{field}` has z = {value}: a planar robot's set-points lie in the x-y plane")]
    OutOfPlane {
        /// Field name.
        field: &'static str,
        /// The z component.
        value: f64,
    },
}

/// Minimum-jerk time scaling: `s(τ)`, `ds/dτ` for `τ ∈ [0, 1]`, clamped outside.
fn min_jerk(tau: f64) -> (f64, f64) {
    if tau <= 0.0 {
        (0.0, 0.0)
    } else if tau >= 1.0 {
        (1.0, 0.0)
    } else {
        let t2 = tau * tau;
        let t3 = t2 * tau;
        (10.0 * t3 - 15.0 * t3 * tau + 6.0 * t3 * t2, 30.0 * t2 - 60.0 * t3 + 30.0 * t2 * t2)
    }
}

/// Peak of `ds/dτ` of minimum-jerk timing: a segment of length `d` travelled in `T`
/// seconds peaks at `1.875·d/T`.
pub const MIN_JERK_PEAK_RATE: f64 = 1.875;

/// `u` normalised and `v` made orthogonal to it and normalised: a path's plane axes.
pub(crate) fn orthonormal(u: [f64; 3], v: [f64; 3]) -> (Vector3<f64>, Vector3<f64>) {
    let u = Vector3::from(u).normalize();
    let v = Vector3::from(v);
    let v = (v - u * u.dot(&v)).normalize();
    (u, v)
}

fn finite(field: &'static str, x: f64) -> Result<f64, SetpointError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(SetpointError::NonFinite { field, value: x })
    }
}

fn finite3(field: &'static str, v: &[f64; 3]) -> Result<(), SetpointError> {
    v.iter().try_for_each(|&x| finite(field, x).map(|_| ()))
}

fn positive(field: &'static str, x: f64) -> Result<(), SetpointError> {
    if finite(field, x)? > 0.0 {
        Ok(())
    } else {
        Err(SetpointError::Invalid { field, value: x, rule: "must be greater than zero" })
    }
}

fn at_most(field: &'static str, x: f64, max: f64, rule: &'static str) -> Result<(), SetpointError> {
    if x <= max {
        Ok(())
    } else {
        Err(SetpointError::Invalid { field, value: x, rule })
    }
}

impl Setpoint {
    /// Holds `point` pressing with `newtons` on a flat surface of normal `normal`.
    pub fn hold(point: Vector3<f64>, newtons: f64, normal: Vector3<f64>) -> Self {
        Setpoint {
            path: Path::Hold { point: point.into() },
            force: ForceProfile::Constant { newtons },
            normal: normal.into(),
            start_time: 0.0,
            force_start_time: None,
            surface_margin: None,
        }
    }

    /// A force change: only `force` counts (a `Force` request keeps the active path and
    /// normal; the rest is a placeholder the daemon ignores).
    pub fn force_change(force: ForceProfile) -> Self {
        Setpoint { force, ..Setpoint::hold(Vector3::zeros(), 0.0, Vector3::z()) }
    }

    /// Checks every number and rule; call once before handing the set-point to the
    /// real-time thread. `task` rejects out-of-plane set-points for planar robots.
    pub fn validate(&self, task: TaskSpace) -> Result<(), SetpointError> {
        let time_rule = "must lie within ±MAX_TIME (1e9 s)";
        at_most("start_time", finite("start_time", self.start_time)?.abs(), MAX_TIME, time_rule)?;
        if let Some(t) = self.force_start_time {
            at_most("force_start_time", finite("force_start_time", t)?.abs(), MAX_TIME, time_rule)?;
        }
        if let Some(m) = self.surface_margin {
            at_most("surface_margin", finite("surface_margin", m)?, 1.0, "must lie in [0, 1] m")?;
            if m < 0.0 {
                return Err(SetpointError::Invalid { field: "surface_margin", value: m, rule: "must lie in [0, 1] m" });
            }
        }
        let omega_rule = "must lie within ±MAX_OMEGA (1000 rad/s)";
        finite3("normal", &self.normal)?;
        let needs_normal = !matches!(self.path, Path::Arc { .. });
        if needs_normal && Vector3::from(self.normal).norm() < 1e-9 {
            return Err(SetpointError::Invalid { field: "normal", value: 0.0, rule: "must be a non-zero vector" });
        }
        let planar = task == TaskSpace::Planar;
        let in_plane = |field: &'static str, v: &[f64; 3]| -> Result<(), SetpointError> {
            if planar && v[2] != 0.0 {
                Err(SetpointError::OutOfPlane { field, value: v[2] })
            } else {
                Ok(())
            }
        };
        if needs_normal {
            in_plane("normal", &self.normal)?;
        }
        let speed_rule = "asks for a TCP speed above MAX_TCP_SPEED (1 m/s)";
        match self.path {
            Path::Hold { point } => {
                finite3("path.point", &point)?;
                in_plane("path.point", &point)?;
            }
            Path::Line { from, to, duration } => {
                finite3("path.from", &from)?;
                finite3("path.to", &to)?;
                in_plane("path.from", &from)?;
                in_plane("path.to", &to)?;
                positive("path.duration", duration)?;
                let peak = (Vector3::from(to) - Vector3::from(from)).norm() * MIN_JERK_PEAK_RATE / duration;
                at_most("peak speed", peak, MAX_TCP_SPEED, speed_rule)?;
            }
            Path::Oscillate { centre, axis, amplitude, omega, phase } => {
                finite3("path.centre", &centre)?;
                finite3("path.axis", &axis)?;
                in_plane("path.centre", &centre)?;
                in_plane("path.axis", &axis)?;
                if Vector3::from(axis).norm() < 1e-9 {
                    return Err(SetpointError::Invalid {
                        field: "path.axis",
                        value: 0.0,
                        rule: "must be a non-zero vector",
                    });
                }
                if !(finite("path.amplitude", amplitude)? >= 0.0) {
                    return Err(SetpointError::Invalid {
                        field: "path.amplitude",
                        value: amplitude,
                        rule: "must be ≥ 0",
                    });
                }
                at_most("path.omega", finite("path.omega", omega)?.abs(), MAX_OMEGA, omega_rule)?;
                finite("path.phase", phase)?;
                at_most("peak speed", amplitude * omega.abs(), MAX_TCP_SPEED, speed_rule)?;
            }
            Path::Circle { centre, radius, omega, phase, u, v } => {
                finite3("path.centre", &centre)?;
                in_plane("path.centre", &centre)?;
                positive("path.radius", radius)?;
                at_most("path.omega", finite("path.omega", omega)?.abs(), MAX_OMEGA, omega_rule)?;
                finite("path.phase", phase)?;
                Self::check_plane_axes(planar, &u, &v)?;
                at_most("peak speed", radius * omega.abs(), MAX_TCP_SPEED, speed_rule)?;
            }
            Path::Arc { centre, radius, start, end, duration, u, v, .. } => {
                finite3("path.centre", &centre)?;
                in_plane("path.centre", &centre)?;
                positive("path.radius", radius)?;
                finite("path.start", start)?;
                finite("path.end", end)?;
                positive("path.duration", duration)?;
                Self::check_plane_axes(planar, &u, &v)?;
                let peak = radius * (end - start).abs() * MIN_JERK_PEAK_RATE / duration;
                at_most("peak speed", peak, MAX_TCP_SPEED, speed_rule)?;
            }
        }
        let force_rule = "asks for a force above MAX_FORCE (200 N)";
        let rate_rule = "asks for a force rate above MAX_FORCE_RATE (1000 N/s)";
        let nonneg = "a force profile must not pull (the contact is unilateral)";
        match self.force {
            ForceProfile::Constant { newtons } => {
                if !(finite("force.newtons", newtons)? >= 0.0) {
                    return Err(SetpointError::Invalid { field: "force.newtons", value: newtons, rule: nonneg });
                }
                at_most("force.newtons", newtons, MAX_FORCE, force_rule)?;
            }
            ForceProfile::Ramp { from, to, duration } => {
                for (field, x) in [("force.from", from), ("force.to", to)] {
                    if !(finite(field, x)? >= 0.0) {
                        return Err(SetpointError::Invalid { field, value: x, rule: nonneg });
                    }
                    at_most(field, x, MAX_FORCE, force_rule)?;
                }
                positive("force.duration", duration)?;
                at_most("force rate", (to - from).abs() / duration, MAX_FORCE_RATE, rate_rule)?;
            }
            ForceProfile::Sine { mean, amplitude, omega, phase } => {
                finite("force.mean", mean)?;
                finite("force.amplitude", amplitude)?;
                at_most("force.omega", finite("force.omega", omega)?.abs(), MAX_OMEGA, omega_rule)?;
                finite("force.phase", phase)?;
                if mean - amplitude.abs() < 0.0 {
                    return Err(SetpointError::Invalid { field: "force.amplitude", value: amplitude, rule: nonneg });
                }
                at_most("force.mean", mean + amplitude.abs(), MAX_FORCE, force_rule)?;
                at_most("force rate", amplitude.abs() * omega.abs(), MAX_FORCE_RATE, rate_rule)?;
            }
        }
        Ok(())
    }

    fn check_plane_axes(planar: bool, u: &[f64; 3], v: &[f64; 3]) -> Result<(), SetpointError> {
        finite3("path.u", u)?;
        finite3("path.v", v)?;
        let (uu, vv) = (Vector3::from(*u), Vector3::from(*v));
        if uu.norm() < 1e-9 || uu.cross(&vv).norm() < 1e-9 * vv.norm().max(1e-300) || vv.norm() < 1e-9 {
            return Err(SetpointError::Invalid { field: "path.v", value: 0.0, rule: "u and v must span a plane" });
        }
        if planar && (u[2] != 0.0 || v[2] != 0.0) {
            return Err(SetpointError::OutOfPlane { field: "path.u", value: if u[2] != 0.0 { u[2] } else { v[2] } });
        }
        Ok(())
    }

    /// Holds the path still for `seconds` more: its clock starts that much later, the force
    /// profile's clock runs on (a force change keeps its own start). Real-time safe.
    pub fn hold_path(&mut self, seconds: f64) {
        if self.force_start_time.is_none() {
            self.force_start_time = Some(self.start_time);
        }
        self.start_time += seconds;
    }

    /// Evaluates the set-point at controller time `t` (s). Real-time safe: no allocation;
    /// meaningful only for a set-point that passed [`validate`](Self::validate).
    pub fn sample(&self, t: f64) -> SetpointSample {
        let tl = t - self.start_time;
        let mut normal = Vector3::from(self.normal).normalize();
        let (position, velocity) = match self.path {
            Path::Hold { point } => (Vector3::from(point), Vector3::zeros()),
            Path::Line { from, to, duration } => {
                let (s, ds) = min_jerk(tl / duration);
                let d = Vector3::from(to) - Vector3::from(from);
                (Vector3::from(from) + d * s, d * (ds / duration))
            }
            Path::Oscillate { centre, axis, amplitude, omega, phase } => {
                let a = Vector3::from(axis).normalize();
                let ph = omega * tl + phase;
                (Vector3::from(centre) + a * (amplitude * ph.cos()), a * (-amplitude * omega * ph.sin()))
            }
            Path::Circle { centre, radius, omega, phase, u, v } => {
                let (u, v) = orthonormal(u, v);
                let ph = omega * tl + phase;
                let (s, c) = ph.sin_cos();
                (Vector3::from(centre) + (u * c + v * s) * radius, (v * c - u * s) * (radius * omega))
            }
            Path::Arc { centre, radius, start, end, duration, outside, u, v } => {
                let (u, v) = orthonormal(u, v);
                let (s, ds) = min_jerk(tl / duration);
                let phi = start + (end - start) * s;
                let phi_rate = (end - start) * ds / duration;
                let (sn, cs) = phi.sin_cos();
                let radial = u * cs + v * sn;
                let tangent = v * cs - u * sn;
                normal = if outside { radial } else { -radial };
                // The normal turns with the commanded point: ṅ = ±φ̇·tangent.
                let normal_rate = tangent * if outside { phi_rate } else { -phi_rate };
                let (f, df) = self.force_magnitude(self.force_local_time(t));
                return SetpointSample {
                    position: Vector3::from(centre) + radial * radius,
                    velocity: tangent * (radius * phi_rate),
                    force: -normal * f,
                    force_rate: -normal * df - normal_rate * f,
                    normal,
                };
            }
        };
        let (f, df) = self.force_magnitude(self.force_local_time(t));
        SetpointSample { position, velocity, force: -normal * f, force_rate: -normal * df, normal }
    }

    fn force_local_time(&self, t: f64) -> f64 {
        t - self.force_start_time.unwrap_or(self.start_time)
    }

    /// Force magnitude and its rate at local time `tl`, N and N/s.
    fn force_magnitude(&self, tl: f64) -> (f64, f64) {
        match self.force {
            ForceProfile::Constant { newtons } => (newtons, 0.0),
            ForceProfile::Ramp { from, to, duration } => {
                if tl <= 0.0 {
                    (from, 0.0)
                } else if tl >= duration {
                    (to, 0.0)
                } else {
                    (from + (to - from) * tl / duration, (to - from) / duration)
                }
            }
            ForceProfile::Sine { mean, amplitude, omega, phase } => {
                let ph = omega * tl + phase;
                (mean + amplitude * ph.sin(), amplitude * omega * ph.cos())
            }
        }
    }
}

impl Setpoint {
    /// The set-point re-based at controller time `t` on the arm's current TCP position
    /// `tcp` (m) and commanded pressing force `force_now` (N), so that taking it causes
    /// no jump: it starts now, a line starts at the TCP, a circle starts at its point
    /// nearest the TCP, and a ramp with `ramp_from_current` starts at `force_now`.
    /// Real-time safe.
    pub fn rebased(mut self, tcp: Vector3<f64>, t: f64, force_now: f64, ramp_from_current: bool) -> Setpoint {
        self.start_time = t;
        self.force_start_time = None;
        match &mut self.path {
            Path::Line { from, .. } => *from = tcp.into(),
            Path::Circle { centre, phase, u, v, .. } => {
                let (uu, vv) = orthonormal(*u, *v);
                let d = tcp - Vector3::from(*centre);
                *phase = d.dot(&vv).atan2(d.dot(&uu));
            }
            _ => {}
        }
        if ramp_from_current {
            if let ForceProfile::Ramp { from, .. } = &mut self.force {
                *from = force_now;
            }
        }
        self
    }

    /// Commanded pressing force at controller time `t`, N.
    pub fn force_at(&self, t: f64) -> f64 {
        self.force_magnitude(self.force_local_time(t)).0
    }

    /// This set-point with its force profile replaced by `force`, starting at controller
    /// time `t` (a ramp from `force_now`, the force commanded at `t`); the path keeps its
    /// timing. Real-time safe.
    pub fn with_force_from(mut self, force: ForceProfile, t: f64, force_now: f64) -> Setpoint {
        self.force = match force {
            ForceProfile::Ramp { to, duration, .. } => ForceProfile::Ramp { from: force_now, to, duration },
            other => other,
        };
        self.force_start_time = Some(t);
        self
    }
}
