//! The channels a Tactus run is seen through, one definition for MCAP files and the live
//! view (both are sinks of the same Foxglove context).
//!
//! | topic | schema (encoding) | rate |
//! |---|---|---|
//! | `/tactus/tick` | `tactus.Tick` (JSON schema) | every tick |
//! | `/tactus/telemetry` | `tactus.Telemetry` (JSON schema) | the daemon's telemetry rate |
//! | `/tactus/order` | `tactus.AcceptedOrder` (JSON schema) | each accepted set-point |
//! | `/tactus/description` | `tactus.Description` (JSON schema) | at start and each reload |
//! | `/robot_description` | `std_msgs/String` (JSON schema: `data` = URDF text) | with the description |
//! | `/tf` | `foxglove.FrameTransforms` (protobuf) | `visual_hz` |
//! | `/tcp`, `/target` | `foxglove.PoseInFrame` (protobuf) | `visual_hz` |
//! | `/scene` | `foxglove.SceneUpdate` (protobuf): force arrows, surface, path | `visual_hz` |
//! | `/log` | `foxglove.Log` (protobuf) | on each mode, fault and phase change |
//! | `/tactus/compare/<controller>/tick` | `tactus.Tick` (JSON schema) | a reproduction's other controllers, every tick |
//!
//! Units as on the wire: s, rad, rad/s, m, N, N·m; vectors in the robot's base link's
//! frame (the `frame_id` of poses and scene entities). Log times are Unix ns: the caller
//! maps the plant's `CLOCK_MONOTONIC` stamps (a live run) or simulated time (a
//! reproduction) onto them.

use crate::frames::UrdfFrames;
use foxglove::messages::{
    log::Level, ArrowPrimitive, Color, CubePrimitive, FrameTransform, FrameTransforms, LinePrimitive, Log, Point3,
    Pose, PoseInFrame, Quaternion, SceneEntity, SceneUpdate, Timestamp, Vector3 as FgVector3,
};
use foxglove::{Channel, ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use nalgebra::{Isometry3, Rotation3, UnitQuaternion, Vector3};
use serde_json::{json, Value};
use std::collections::VecDeque;
use std::sync::Arc;
use tactus_core::wire::messages::{
    AcceptedOrder, Fault, Mode, Phase, RequestKind, Telemetry, TickRecord, TickStatus, WireSetpoint, PLANT_TRUE_FORCE,
};
use tactus_core::RobotModel;

/// Topics, defined once (tests and `tactus plot` read them back by these names).
pub mod topics {
    /// Every tick.
    pub const TICK: &str = "/tactus/tick";
    /// Decimated telemetry.
    pub const TELEMETRY: &str = "/tactus/telemetry";
    /// Accepted set-points.
    pub const ORDER: &str = "/tactus/order";
    /// The daemon's description.
    pub const DESCRIPTION: &str = "/tactus/description";
    /// The URDF text (`std_msgs/String`), for viewers' URDF layers.
    pub const ROBOT_DESCRIPTION: &str = "/robot_description";
    /// Link frames.
    pub const TF: &str = "/tf";
    /// TCP pose.
    pub const TCP: &str = "/tcp";
    /// Commanded TCP pose.
    pub const TARGET: &str = "/target";
    /// Force arrows, the surface and the path.
    pub const SCENE: &str = "/scene";
    /// Mode, fault and phase changes.
    pub const LOG: &str = "/log";
    /// Another controller's ticks of the same scenario (a reproduction's file):
    /// `/tactus/compare/<controller>/tick`.
    pub fn compare(controller: &str) -> String {
        format!("/tactus/compare/{controller}/tick")
    }
}

/// The daemon's description as published on its description service (JSON), defined
/// in `tactus-core` for both sides.
pub use tactus_core::wire::description::Description;

/// Why the channels could not be made or fed.
#[derive(Debug, thiserror::Error)]
pub enum ScopeError {
    /// The Foxglove SDK refused.
    #[error("foxglove: {0}")]
    Foxglove(#[from] foxglove::FoxgloveError),
    /// A description that does not parse.
    #[error("description: {0}")]
    Description(String),
    /// The description's URDF does not give the chain.
    #[error("the description's URDF: {0}")]
    Urdf(String),
}

fn json_channel(ctx: &Arc<Context>, topic: &str, name: &str, schema: Value) -> Result<Arc<RawChannel>, ScopeError> {
    Ok(ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", schema.to_string().into_bytes()))
        .build_raw()?)
}

fn number() -> Value {
    json!({ "type": "number" })
}

fn numbers(description: &str) -> Value {
    json!({ "type": "array", "items": { "type": "number" }, "description": description })
}

fn text(description: &str) -> Value {
    json!({ "type": "string", "description": description })
}

/// `tactus.Tick`'s JSON schema.
fn tick_schema() -> Value {
    json!({
        "title": "tactus.Tick",
        "description": "One tick of tactus-rt: what it read, commanded and how it went. Base frame; s, rad, rad/s, m, N, N·m.",
        "type": "object",
        "properties": {
            "seq": { "type": "integer", "description": "command number, consecutive from 1" },
            "state_seq": { "type": "integer" },
            "stamp_ns": { "type": "integer", "description": "CLOCK_MONOTONIC of the plant state, ns" },
            "sim_time": number(), "time": number(),
            "mode": text("idle, running, holding, fault"),
            "fault": text("none or the fault's name"),
            "phase": text("free, approach, contact, lost"),
            "solver_status": text("none, tracking, unconverged, infeasible, non-finite, saturated"),
            "iterations": { "type": "integer" },
            "q": numbers("measured joint angles, rad"),
            "qdot": numbers("measured joint velocities, rad/s"),
            "omega": numbers("joint-velocity command, rad/s"),
            "wrench": numbers("tared wrench at the TCP: force N then torque N·m"),
            "true_force": numbers("true contact force, N (null when the plant does not know it)"),
            "tcp": numbers("TCP position, m"), "target_pos": numbers("commanded TCP position, m"),
            "normal": numbers("surface normal"),
            "pos_err_m": number(), "ori_err_rad": number(), "force_n": number(), "force_err_n": number(),
            "target_force_n": number(), "true_force_n": { "type": ["number", "null"] },
            "tau_norm": number(), "residual": number(), "stiffness_n_m": number(),
            "generation": { "type": "integer" },
            "wake_us": number(), "compute_us": number()
        },
        "required": ["seq", "state_seq", "time", "q", "omega", "force_n", "mode"]
    })
}

fn name_of<T>(code: u32, from: fn(u32) -> Option<T>, name: fn(T) -> &'static str) -> &'static str {
    from(code).map_or("unknown", name)
}

fn finite_or_null(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// A tick as `tactus.Tick` JSON.
pub fn tick_json(r: &TickRecord) -> Value {
    let n = (r.dof as usize).min(r.q.len());
    json!({
        "seq": r.seq, "state_seq": r.state_seq, "stamp_ns": r.stamp_ns,
        "sim_time": r.sim_time, "time": r.time,
        "mode": name_of(r.mode, Mode::from_code, Mode::name),
        "fault": name_of(r.fault, Fault::from_code, Fault::name),
        "phase": name_of(r.phase, Phase::from_code, Phase::name),
        "solver_status": TickStatus::name_of(r.solver_status),
        "iterations": r.iterations,
        "q": &r.q[..n], "qdot": &r.qdot[..n], "omega": &r.omega[..n],
        "wrench": r.wrench,
        "true_force": if r.plant_flags & PLANT_TRUE_FORCE != 0 { json!(r.true_force) } else { Value::Null },
        "tcp": r.tcp, "target_pos": r.target_pos, "normal": r.normal,
        "pos_err_m": r.pos_err_m, "ori_err_rad": r.ori_err_rad,
        "force_n": r.force_n, "force_err_n": r.force_err_n, "target_force_n": r.target_force_n,
        "true_force_n": finite_or_null(r.true_force_n),
        "tau_norm": r.tau_norm, "residual": r.residual, "stiffness_n_m": r.stiffness_n_m,
        "generation": r.generation,
        "wake_us": r.wake_ns as f64 / 1e3, "compute_us": r.compute_ns as f64 / 1e3,
    })
}

/// Telemetry as `tactus.Telemetry` JSON (the counters a plot or a dashboard wants).
pub fn telemetry_json(t: &Telemetry) -> Value {
    json!({
        "seq": t.seq, "state_seq": t.state_seq, "time": t.time,
        "mode": name_of(t.mode, Mode::from_code, Mode::name),
        "fault": name_of(t.fault, Fault::from_code, Fault::name),
        "phase": name_of(t.phase as u32, Phase::from_code, Phase::name),
        "force_n": t.force_n, "target_force_n": t.target_force_n, "true_force_n": finite_or_null(t.true_force_n),
        "pos_err_m": t.pos_err_m, "ori_err_rad": t.ori_err_rad, "tau_norm": t.tau_norm,
        "rtt_us": { "p50": t.rtt_p50_ns as f64 / 1e3, "p99": t.rtt_p99_ns as f64 / 1e3, "max": t.rtt_max_ns as f64 / 1e3 },
        "compute_us": { "p50": t.compute_p50_ns as f64 / 1e3, "p99": t.compute_p99_ns as f64 / 1e3, "max": t.compute_max_ns as f64 / 1e3 },
        "wake_us": { "p50": t.wake_p50_ns as f64 / 1e3, "p99": t.wake_p99_ns as f64 / 1e3, "max": t.wake_max_ns as f64 / 1e3 },
        "late": t.late, "missing": t.missing, "host_stalls": t.host_stalls,
        "accepted": t.accepted, "rejected": t.rejected, "reflexes": t.reflexes,
        "unconverged_ticks": t.unconverged_ticks, "infeasible_ticks": t.infeasible_ticks,
        "rt_allocations": t.rt_allocations, "trace_dropped": t.trace_dropped, "trace_published": t.trace_published,
        "stiffness_n_m": t.stiffness_n_m,
        "link": crate::status::link_json(&t.link),
    })
}

fn setpoint_json(w: &WireSetpoint) -> Value {
    json!({
        "path_kind": w.path_kind, "force_kind": w.force_kind,
        "path": w.path, "force": w.force, "normal": w.normal,
        "start_time": finite_or_null(w.start_time),
        "force_start_time": finite_or_null(w.force_start_time),
        "surface_margin": finite_or_null(w.surface_margin),
        "decoded": w.decode().map_or_else(|e| format!("does not decode: {e}"), |s| format!("{s:?}")),
    })
}

/// An accepted order as `tactus.AcceptedOrder` JSON.
pub fn order_json(o: &AcceptedOrder) -> Value {
    json!({
        "generation": o.generation,
        "kind": RequestKind::from_code(o.kind).map_or("unknown", RequestKind::name),
        "time": o.time,
        "stamp_ns": o.stamp_ns,
        "requested": if o.has_requested != 0 { setpoint_json(&o.requested) } else { Value::Null },
        "resolved": if o.has_resolved != 0 { setpoint_json(&o.resolved) } else { Value::Null },
    })
}

fn ts(unix_ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new((unix_ns / 1_000_000_000) as u32, (unix_ns % 1_000_000_000) as u32))
}

fn v3(v: &Vector3<f64>) -> Option<FgVector3> {
    Some(FgVector3 { x: v.x, y: v.y, z: v.z })
}

fn quat(q: &UnitQuaternion<f64>) -> Option<Quaternion> {
    Some(Quaternion { x: q.i, y: q.j, z: q.k, w: q.w })
}

fn pose(p: &Isometry3<f64>) -> Option<Pose> {
    Some(Pose { position: v3(&p.translation.vector), orientation: quat(&p.rotation) })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// Arrow lengths: 1 cm per N, at most 0.3 m.
const ARROW_M_PER_N: f64 = 0.01;

/// A force arrow from `at` along `force` (foxglove arrows point along their pose's +x).
fn arrow(at: &Vector3<f64>, force: &Vector3<f64>, rgba: (f64, f64, f64)) -> Option<ArrowPrimitive> {
    let n = force.norm();
    if !(n > 1e-6) {
        return None;
    }
    let rotation = UnitQuaternion::rotation_between(&Vector3::x(), &(force / n))
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI));
    let length = (n * ARROW_M_PER_N).min(0.3);
    Some(ArrowPrimitive {
        pose: pose(&Isometry3::from_parts((*at).into(), rotation)),
        shaft_length: length * 0.8,
        shaft_diameter: 0.006,
        head_length: length * 0.2,
        head_diameter: 0.014,
        color: color(rgba.0, rgba.1, rgba.2, 1.0),
    })
}

/// Points of the commanded path kept for the scene's line.
const PATH_POINTS: usize = 1000;

/// A new point of the path's line once the target has moved this far from the last, m.
const PATH_STEP_M: f64 = 0.002;

/// The channels of one run on one Foxglove context.
pub struct Channels {
    tick: Arc<RawChannel>,
    telemetry: Arc<RawChannel>,
    order: Arc<RawChannel>,
    description: Arc<RawChannel>,
    robot_description: Arc<RawChannel>,
    tf: Channel<FrameTransforms>,
    tcp: Channel<PoseInFrame>,
    target: Channel<PoseInFrame>,
    scene: Channel<SceneUpdate>,
    log: Channel<Log>,
    frames: Option<UrdfFrames>,
    visual_period_ns: u64,
    next_visual_ns: u64,
    last_state: Option<(u32, u32, u32)>,
    path: VecDeque<[f64; 3]>,
    /// What was described last, as logged: the description and the URDF message (the
    /// live view sends them again to clients that come later).
    described: Option<(String, String)>,
    /// Other controllers' tick channels, by name, made on first use.
    compared: Vec<(String, Arc<RawChannel>)>,
    ctx: Arc<Context>,
    /// Ticks logged.
    pub ticks: u64,
}

impl std::fmt::Debug for Channels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Channels").field("ticks", &self.ticks).finish_non_exhaustive()
    }
}

impl Channels {
    /// The channels on `ctx`; the 3D channels (`/tf`, poses, scene) at `visual_hz`.
    pub fn new(ctx: &Arc<Context>, visual_hz: f64) -> Result<Self, ScopeError> {
        let described =
            |title: &str, description: &str| json!({ "title": title, "description": description, "type": "object" });
        Ok(Channels {
            tick: json_channel(ctx, topics::TICK, "tactus.Tick", tick_schema())?,
            telemetry: json_channel(
                ctx,
                topics::TELEMETRY,
                "tactus.Telemetry",
                described("tactus.Telemetry", "The daemon's decimated status: counters, latency (µs), errors."),
            )?,
            order: json_channel(
                ctx,
                topics::ORDER,
                "tactus.AcceptedOrder",
                described(
                    "tactus.AcceptedOrder",
                    "A set-point the daemon accepted: as requested and as resolved on the arm (WireSetpoint fields).",
                ),
            )?,
            description: json_channel(
                ctx,
                topics::DESCRIPTION,
                "tactus.Description",
                described("tactus.Description", "The config file in force, the URDF, base and tip links."),
            )?,
            robot_description: json_channel(
                ctx,
                topics::ROBOT_DESCRIPTION,
                "std_msgs/String",
                json!({ "title": "std_msgs/String", "type": "object", "properties": { "data": text("URDF") } }),
            )?,
            tf: ChannelBuilder::new(topics::TF).context(ctx).build(),
            tcp: ChannelBuilder::new(topics::TCP).context(ctx).build(),
            target: ChannelBuilder::new(topics::TARGET).context(ctx).build(),
            scene: ChannelBuilder::new(topics::SCENE).context(ctx).build(),
            log: ChannelBuilder::new(topics::LOG).context(ctx).build(),
            frames: None,
            visual_period_ns: (1e9 / visual_hz.clamp(0.1, 10_000.0)) as u64,
            next_visual_ns: 0,
            last_state: None,
            path: VecDeque::new(),
            described: None,
            compared: Vec::new(),
            ctx: ctx.clone(),
            ticks: 0,
        })
    }

    /// Publishes the daemon's description (JSON text) and builds the link frames from
    /// its URDF.
    pub fn describe(&mut self, text: &str, log_time: u64) -> Result<Description, ScopeError> {
        let d: Description = serde_json::from_str(text).map_err(|e| ScopeError::Description(e.to_string()))?;
        let model = RobotModel::from_urdf_str(&d.urdf, &d.base_link, &d.tip_link)
            .map_err(|e| ScopeError::Urdf(e.to_string()))?;
        self.frames = Some(UrdfFrames::new(&d.urdf, &model).map_err(|e| ScopeError::Urdf(e.to_string()))?);
        let meta = PartialMetadata::with_log_time(log_time);
        self.description.log_with_meta(text.as_bytes(), meta);
        let urdf = json!({ "data": d.urdf }).to_string();
        self.robot_description.log_with_meta(urdf.as_bytes(), meta);
        self.described = Some((text.to_owned(), urdf));
        Ok(d)
    }

    /// Logs the last description and URDF again (nothing parsed or built anew).
    pub fn describe_again(&self, log_time: u64) {
        if let Some((text, urdf)) = &self.described {
            let meta = PartialMetadata::with_log_time(log_time);
            self.description.log_with_meta(text.as_bytes(), meta);
            self.robot_description.log_with_meta(urdf.as_bytes(), meta);
        }
    }

    /// Logs one tick: its record always; mode, fault and phase changes; the 3D channels
    /// when `visual_hz` says so.
    pub fn tick(&mut self, r: &TickRecord, log_time: u64) {
        let meta = PartialMetadata::with_log_time(log_time);
        self.tick.log_with_meta(tick_json(r).to_string().as_bytes(), meta);
        self.ticks += 1;
        let state = (r.mode, r.fault, r.phase);
        if self.last_state != Some(state) {
            let mode = name_of(r.mode, Mode::from_code, Mode::name);
            let phase = name_of(r.phase, Phase::from_code, Phase::name);
            let (level, message) = match Fault::from_code(r.fault).and_then(Fault::label) {
                Some(fault) => (Level::Error, format!("mode {mode}, fault {fault}, phase {phase} (tick {})", r.seq)),
                None => (Level::Info, format!("mode {mode}, phase {phase} (tick {})", r.seq)),
            };
            self.log.log_with_meta(
                &Log {
                    timestamp: ts(log_time),
                    level: level as i32,
                    message,
                    name: "tactusd".into(),
                    file: String::new(),
                    line: 0,
                },
                meta,
            );
            self.last_state = Some(state);
        }
        let target = Vector3::from(r.target_pos);
        let moved = self.path.back().is_none_or(|p| (Vector3::from(*p) - target).norm() >= PATH_STEP_M);
        if moved && target.norm() > 0.0 {
            if self.path.len() == PATH_POINTS {
                self.path.pop_front();
            }
            self.path.push_back(r.target_pos);
        }
        if log_time >= self.next_visual_ns {
            self.next_visual_ns = log_time.max(self.next_visual_ns) + self.visual_period_ns;
            self.visuals(r, log_time);
        }
    }

    fn visuals(&mut self, r: &TickRecord, log_time: u64) {
        let Some(frames) = &self.frames else { return };
        let meta = PartialMetadata::with_log_time(log_time);
        let q = &r.q[..(r.dof as usize).min(r.q.len())];
        let transforms = frames
            .transforms(q)
            .into_iter()
            .map(|t| FrameTransform {
                timestamp: ts(log_time),
                parent_frame_id: t.parent,
                child_frame_id: t.child,
                translation: v3(&t.pose.translation.vector),
                rotation: quat(&t.pose.rotation),
            })
            .collect();
        self.tf.log_with_meta(&FrameTransforms { transforms }, meta);
        let base = frames.base_link().to_owned();
        let tcp_pose = frames.pose_in_base(frames.tip_link(), q).unwrap_or_else(Isometry3::identity);
        self.tcp.log_with_meta(
            &PoseInFrame { timestamp: ts(log_time), frame_id: base.clone(), pose: pose(&tcp_pose) },
            meta,
        );
        let target = Vector3::from(r.target_pos);
        let target_pose = Isometry3::from_parts(target.into(), tcp_pose.rotation);
        self.target.log_with_meta(
            &PoseInFrame { timestamp: ts(log_time), frame_id: base.clone(), pose: pose(&target_pose) },
            meta,
        );
        let tcp = Vector3::from(r.tcp);
        let normal = Vector3::from(r.normal);
        let measured = Vector3::new(r.wrench[0], r.wrench[1], r.wrench[2]);
        let arrows = [
            arrow(&tcp, &measured, (0.9, 0.2, 0.1)),
            // The force the tool is to apply: into the surface, against its normal.
            arrow(&tcp, &(-normal * r.target_force_n), (0.1, 0.7, 0.2)),
        ]
        .into_iter()
        .flatten()
        .collect();
        let mut cubes = Vec::new();
        if normal.norm() > 0.5 {
            // The surface as the set-point has it: a thin slab through the target point.
            let rotation = Rotation3::rotation_between(&Vector3::z(), &normal).unwrap_or_else(Rotation3::identity);
            cubes.push(CubePrimitive {
                pose: pose(&Isometry3::from_parts(target.into(), UnitQuaternion::from_rotation_matrix(&rotation))),
                size: Some(FgVector3 { x: 0.6, y: 0.6, z: 0.002 }),
                color: color(0.5, 0.55, 0.6, 0.35),
            });
        }
        let lines = if self.path.len() >= 2 {
            vec![LinePrimitive {
                r#type: 0,
                pose: pose(&Isometry3::identity()),
                thickness: 0.003,
                scale_invariant: false,
                points: self.path.iter().map(|p| Point3 { x: p[0], y: p[1], z: p[2] }).collect(),
                color: color(0.2, 0.4, 0.9, 0.9),
                colors: Vec::new(),
                indices: Vec::new(),
            }]
        } else {
            Vec::new()
        };
        let entity = SceneEntity {
            timestamp: ts(log_time),
            frame_id: base,
            id: "contact".into(),
            frame_locked: false,
            arrows,
            cubes,
            lines,
            ..Default::default()
        };
        self.scene.log_with_meta(&SceneUpdate { deletions: Vec::new(), entities: vec![entity] }, meta);
    }

    /// Logs another controller's tick of the same scenario on
    /// [`topics::compare`]`(controller)` (the `tactus.Tick` schema).
    pub fn compare_tick(&mut self, controller: &str, r: &TickRecord, log_time: u64) -> Result<(), ScopeError> {
        let channel = match self.compared.iter().find(|(name, _)| name == controller) {
            Some((_, c)) => c.clone(),
            None => {
                let c = json_channel(&self.ctx, &topics::compare(controller), "tactus.Tick", tick_schema())?;
                self.compared.push((controller.to_owned(), c.clone()));
                c
            }
        };
        channel.log_with_meta(tick_json(r).to_string().as_bytes(), PartialMetadata::with_log_time(log_time));
        Ok(())
    }

    /// Logs a telemetry sample.
    pub fn telemetry(&mut self, t: &Telemetry, log_time: u64) {
        self.telemetry
            .log_with_meta(telemetry_json(t).to_string().as_bytes(), PartialMetadata::with_log_time(log_time));
    }

    /// Logs an accepted order.
    pub fn order(&mut self, o: &AcceptedOrder, log_time: u64) {
        self.order.log_with_meta(order_json(o).to_string().as_bytes(), PartialMetadata::with_log_time(log_time));
    }
}
