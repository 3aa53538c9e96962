//! One instance on the network: a publishing thread (the daemon's outward services →
//! zenoh puts, ROS 2 samples) and an answering thread (queries → the supervisor's request
//! service). Both are ordinary threads of an ordinary process: the bridge reads what the
//! supervisor publishes and asks what any local client may ask; no zenoh key reaches the
//! plant's or tactus-rt's boards.

use serde_json::{json, Value};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tactus_bridge_wire::config::BridgeConfig;
use tactus_bridge_wire::keys::{schema, InstanceKeys};
use tactus_bridge_wire::recovery;
use tactus_bridge_wire::remote::{self, Gate};
use tactus_bridge_wire::ros2;
use tactus_bus::link::Link;
use tactus_bus::outward::{Event, Source, UnixClock};
use tactus_core::robot::model::RobotModel;
use tactus_core::wire::description::Description;
use tactus_core::wire::messages::TickRecord;
use tactus_scope::frames::UrdfFrames;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::Wait;
use zenoh_ext::{AdvancedPublisher, AdvancedPublisherBuilderExt, CacheConfig, MissDetectionConfig};

/// Between two polls of the daemon's services (the trace buffers seconds; this drains it
/// 500 times a second).
const POLL: Duration = Duration::from_millis(2);

/// How often a stream says its newest sequence number (zenoh-ext's periodic heartbeat,
/// which goes with `drop`): a subscriber that missed the last samples of a burst learns
/// of it within this, and asks for them. Not the sporadic heartbeat: that one goes with
/// `block`, and one reader that stopped reading then held the router's link from the
/// bridge, and every other reader with it (measured: a reader beside one stalled for 8 s
/// missed 2,512 ticks).
const HEARTBEAT: Duration = Duration::from_millis(500);

/// Orders the bridge keeps for a subscriber to take back (orders are rare: this is hours).
const ORDERS_KEPT: usize = 1000;

/// A stream every remote subscriber gets whole, through zenoh-ext's advanced publisher:
/// each sample carries the publisher's sequence number, the last `kept` stay in a cache
/// that answers an [advanced subscriber]'s recovery queries, and a heartbeat
/// announces the newest number. A subscriber that misses a sample asks for it by number;
/// one it asks for too late (older than the cache) is reported to it as missed by its
/// sample-miss listener, never silently skipped.
///
/// The samples go with congestion control `drop`: a link or a subscriber that falls behind
/// loses samples, not the bridge's time, and takes them back from the cache when it can
/// (the replies go with `block`, zenoh-ext's default: they go to a reader that is reading,
/// since it just asked). With `block`, one remote subscriber that stopped reading held the
/// router's link from the bridge, so the bridge and every other subscriber with it, until
/// zenoh closed the stalled session.
///
/// Beside the cache's queryable, a second one on the same key counts the recovery queries
/// and the samples they asked for that the cache still held (zenoh-ext answers from its own
/// cache and reports nothing): `resent` in the bridge's telemetry. It never replies, so a
/// query still gets each sample once.
///
/// [advanced subscriber]: zenoh_ext::AdvancedSubscriber
struct Recoverable {
    publisher: AdvancedPublisher<'static>,
    _counter: zenoh::query::Queryable<()>,
    resent: Arc<RecoveryCount>,
}

/// What recovery queries asked of one [`Recoverable`].
#[derive(Debug, Default)]
struct RecoveryCount {
    /// Samples put so far (the next one's sequence number).
    put: AtomicU64,
    /// Recovery queries received.
    queries: AtomicU64,
    /// Samples those queries asked for that were still in the cache (and so were sent again).
    samples: AtomicU64,
}

impl Recoverable {
    fn declare(session: &zenoh::Session, key: &str, schema: &str, kept: usize) -> zenoh::Result<Self> {
        let publisher = session
            .declare_publisher(key.to_owned())
            .encoding(json_encoding(schema))
            .congestion_control(CongestionControl::Drop)
            .cache(CacheConfig::default().max_samples(kept))
            .sample_miss_detection(MissDetectionConfig::default().heartbeat(HEARTBEAT))
            .publisher_detection()
            .wait()?;
        let id = publisher.id();
        let resent = Arc::new(RecoveryCount::default());
        let counting = resent.clone();
        let _counter = session
            .declare_queryable(format!("{key}/@adv/pub/{}/{}/**", id.zid(), id.eid()))
            .callback(move |query| {
                counting.queries.fetch_add(1, Ordering::Relaxed);
                let put = counting.put.load(Ordering::Relaxed);
                let held = recovery::samples_held(query.parameters().as_str(), put, kept as u64);
                counting.samples.fetch_add(held, Ordering::Relaxed);
            })
            .wait()?;
        Ok(Recoverable { publisher, _counter, resent })
    }

    /// (recovery queries, samples they were sent again) so far.
    fn recovered(&self) -> (u64, u64) {
        (self.resent.queries.load(Ordering::Relaxed), self.resent.samples.load(Ordering::Relaxed))
    }

    /// Puts one sample; false if zenoh refused it.
    fn put(&self, payload: String) -> bool {
        let ok = self.publisher.put(payload).wait().is_ok();
        self.resent.put.fetch_add(1, Ordering::Relaxed);
        ok
    }
}

/// What the daemon said about itself, with what the bridge built from it once.
#[derive(Debug)]
pub struct Described {
    /// As published.
    pub description: Description,
    /// The chain's joint names, in θ's order.
    pub joint_names: Vec<String>,
    /// The URDF's frames (TCP pose from θ).
    pub frames: UrdfFrames,
}

/// The newest description, shared by an instance's two threads.
pub type SharedDescription = Arc<Mutex<Option<Arc<Described>>>>;

fn describe(text: &str) -> Result<Described, String> {
    let description: Description = serde_json::from_str(text).map_err(|e| format!("description: {e}"))?;
    let model = RobotModel::from_urdf_str(&description.urdf, &description.base_link, &description.tip_link)
        .map_err(|e| format!("description's URDF: {e}"))?;
    let frames = UrdfFrames::new(&description.urdf, &model).map_err(|e| format!("description's URDF: {e}"))?;
    let joint_names = model.joints().iter().map(|j| j.name.clone()).collect();
    Ok(Described { description, joint_names, frames })
}

fn now_unix_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

fn json_encoding(schema: &str) -> Encoding {
    Encoding::APPLICATION_JSON.with_schema(schema)
}

/// A fixed-rate gate: `due(now)` is true at most `hz` times a second.
#[derive(Debug)]
struct Every {
    period: Duration,
    next: Instant,
}

impl Every {
    fn new(hz: f64) -> Self {
        Every { period: Duration::from_secs_f64(1.0 / hz), next: Instant::now() }
    }

    fn due(&mut self, now: Instant) -> bool {
        if now < self.next {
            return false;
        }
        self.next += self.period;
        if self.next < now {
            self.next = now + self.period;
        }
        true
    }
}

/// The ROS 2 side of one instance: publishers, their liveliness tokens, sequence numbers.
struct Ros2Side {
    joint_states: zenoh::pubsub::Publisher<'static>,
    wrench: zenoh::pubsub::Publisher<'static>,
    tcp_pose: zenoh::pubsub::Publisher<'static>,
    target: zenoh::pubsub::Publisher<'static>,
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
    gid: [u8; 16],
    sequence: u64,
    every: Every,
}

impl Ros2Side {
    fn new(session: &zenoh::Session, cfg: &BridgeConfig, instance: &str, node_id: u32) -> zenoh::Result<Self> {
        let domain = cfg.ros2.domain_id;
        let zid = session.zid().to_string();
        let node = format!("tactus_bridge_{}", ros2::ros_token(instance));
        let mut tokens =
            vec![session.liveliness().declare_token(ros2::node_token(domain, &zid, node_id, &node)).wait()?];
        let mut declare =
            |leaf: &str, ty: &ros2::RosType, entity: u32| -> zenoh::Result<zenoh::pubsub::Publisher<'static>> {
                let topic = ros2::topic(&cfg.host, instance, leaf);
                tokens.push(
                    session
                        .liveliness()
                        .declare_token(ros2::publisher_token(domain, &zid, node_id, entity, &node, &topic, ty))
                        .wait()?,
                );
                session
                    .declare_publisher(ros2::data_key(domain, &topic, ty))
                    .encoding(Encoding::APPLICATION_CDR)
                    .congestion_control(CongestionControl::Drop)
                    .wait()
            };
        let joint_states = declare("joint_states", &ros2::JOINT_STATE, 1)?;
        let wrench = declare("wrench", &ros2::WRENCH_STAMPED, 2)?;
        let tcp_pose = declare("tcp_pose", &ros2::POSE_STAMPED, 3)?;
        let target = declare("target", &ros2::POINT_STAMPED, 4)?;
        let mut gid = [0u8; 16];
        gid[..12].copy_from_slice(&session.zid().to_le_bytes()[..12]);
        gid[12..].copy_from_slice(&node_id.to_le_bytes());
        Ok(Ros2Side {
            joint_states,
            wrench,
            tcp_pose,
            target,
            _tokens: tokens,
            gid,
            sequence: 0,
            every: Every::new(cfg.ros2.rate_hz),
        })
    }

    fn publish(&mut self, r: &TickRecord, described: &Described, stamp: u64) {
        let n = (r.dof as usize).min(r.q.len()).min(described.joint_names.len());
        let frame = described.frames.base_link().to_owned();
        let pose = described.frames.pose_in_base(described.frames.tip_link(), &r.q[..n]);
        let mut put = |p: &zenoh::pubsub::Publisher<'static>, bytes: Vec<u8>| {
            self.sequence += 1;
            let _ = p.put(bytes).attachment(ros2::attachment(self.sequence, stamp, &self.gid)).wait();
        };
        put(&self.joint_states, ros2::joint_state(stamp, &frame, &described.joint_names[..n], &r.q[..n], &r.qdot[..n]));
        put(&self.wrench, ros2::wrench_stamped(stamp, &frame, &r.wrench));
        if let Some(p) = pose {
            let q = p.rotation;
            put(&self.tcp_pose, ros2::pose_stamped(stamp, &frame, p.translation.vector.into(), [q.i, q.j, q.k, q.w]));
        }
        put(&self.target, ros2::point_stamped(stamp, &frame, r.target_pos));
    }
}

/// Publishes one instance until `stop`: telemetry at `telemetry_hz`, every tick, each
/// order, the ROS 2 topics; keeps the description for the answering thread.
pub fn publish(
    session: zenoh::Session,
    cfg: Arc<BridgeConfig>,
    instance: String,
    node_id: u32,
    described: SharedDescription,
    stop: Arc<AtomicBool>,
) -> Result<(), String> {
    let source = Source::open(&instance, "bridge")?;
    let keys = InstanceKeys::new(&cfg.host, &instance);
    let z = |e: zenoh::Error| format!("zenoh: {e}");
    // Telemetry is the newest status: under congestion a sample may go (Drop), and a
    // subscriber's sample-miss listener counts what went (sequence numbers, no cache). The
    // trace promises every tick and the orders every order: what is lost past the bridge is
    // sent again from the cache on the subscriber's request, or reported to it as missed
    // (Recoverable). Before the bridge, the trace service buffers 4096 ticks for this
    // subscriber (4 s at 1 kHz); what overflows it is counted in ticks_lost_before_bridge.
    let telemetry = session
        .declare_publisher(keys.telemetry.clone())
        .encoding(json_encoding(schema::STATUS))
        .congestion_control(CongestionControl::Drop)
        .sample_miss_detection(MissDetectionConfig::default())
        .wait()
        .map_err(z)?;
    let trace = if cfg.trace {
        Some(Recoverable::declare(&session, &keys.trace, schema::TICK, cfg.recovery_ticks).map_err(z)?)
    } else {
        None
    };
    let orders = Recoverable::declare(&session, &keys.orders, schema::ORDER, ORDERS_KEPT).map_err(z)?;
    let mut ros =
        if cfg.ros2.enabled { Some(Ros2Side::new(&session, &cfg, &instance, node_id).map_err(z)?) } else { None };
    let clock = UnixClock::now();
    let mut telemetry_every = Every::new(cfg.telemetry_hz);
    let mut last_tick: Option<TickRecord> = None;
    let mut sent = (0u64, 0u64, 0u64);
    // Ticks missing between two the bridge received (dropped before it: the daemon's ring
    // or this subscriber's buffer), and puts zenoh refused.
    let (mut last_seq, mut lost, mut put_errors) = (None::<u64>, 0u64, 0u64);
    tracing::info!(instance, prefix = keys.prefix, trace = cfg.trace, ros2 = cfg.ros2.enabled, "publishing");
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        source.poll(|event| match event {
            Event::Description(text) => match describe(&text) {
                Ok(d) => {
                    tracing::info!(
                        instance,
                        robot = d.description.tip_link,
                        generation = d.description.config_generation,
                        "description"
                    );
                    if let Ok(mut slot) = described.lock() {
                        *slot = Some(Arc::new(d));
                    }
                }
                Err(e) => tracing::warn!(instance, "{e}"),
            },
            Event::Tick(r) => {
                if let Some(last) = last_seq {
                    lost += r.seq.saturating_sub(last + 1);
                }
                last_seq = Some(r.seq);
                if let Some(p) = &trace {
                    let mut v = tactus_scope::channels::tick_json(&r);
                    v["stamp_unix_ns"] = json!(clock.unix(r.stamp_ns));
                    v["bridge_unix_ns"] = json!(now_unix_ns());
                    if !p.put(v.to_string()) {
                        put_errors += 1;
                    }
                    sent.1 += 1;
                }
                last_tick = Some(r);
            }
            Event::Telemetry(t) => {
                if telemetry_every.due(now) {
                    sent.0 += 1;
                    let mut v = status_payload(&t, &instance, &cfg.host);
                    v["bridge_unix_ns"] = json!(now_unix_ns());
                    let (trace_queries, ticks_resent) = trace.as_ref().map_or((0, 0), Recoverable::recovered);
                    let (order_queries, orders_resent) = orders.recovered();
                    v["bridge"] = json!({
                        "ticks_sent": sent.1,
                        "ticks_lost_before_bridge": lost,
                        "put_errors": put_errors,
                        "telemetry_sent": sent.0,
                        "recovery_queries": trace_queries + order_queries,
                        "ticks_resent": ticks_resent,
                        "orders_resent": orders_resent,
                    });
                    let _ = telemetry.put(v.to_string()).wait();
                }
            }
            Event::Order(o) => {
                if !orders.put(tactus_scope::channels::order_json(&o).to_string()) {
                    put_errors += 1;
                }
                sent.2 += 1;
            }
        });
        // Only ticks that came since the last ROS 2 sample: a daemon that stopped is not
        // reported as a robot standing still.
        if let (Some(ros), Some(r)) = (ros.as_mut(), last_tick.take()) {
            if ros.every.due(now) {
                let d = described.lock().ok().and_then(|d| d.clone());
                if let Some(d) = d {
                    ros.publish(&r, &d, clock.unix(r.stamp_ns));
                }
            } else {
                last_tick = Some(r);
            }
        }
        let _ = source.node.wait(POLL);
    }
    tracing::info!(
        instance,
        telemetry = sent.0,
        ticks = sent.1,
        ticks_lost_before_bridge = lost,
        put_errors,
        orders = sent.2,
        "stopped publishing"
    );
    Ok(())
}

/// `tactus.status.v1`: `tactus status --json`'s object with the instance and host it is of
/// (one shape for the status query and the telemetry).
fn status_payload(t: &tactus_core::wire::messages::Telemetry, instance: &str, host: &str) -> Value {
    let mut v = tactus_scope::status::status_json(t);
    v["instance"] = json!(instance);
    v["host"] = json!(host);
    v
}

/// The answer to a request, as `tactus.answer.v1`.
fn answer(accepted: bool, reason: Option<String>, peer: &str, status: Option<Value>) -> String {
    json!({ "accepted": accepted, "reason": reason, "peer": peer, "status": status }).to_string()
}

/// Answers one instance's queries until `stop`: status (from the daemon, now), config
/// and URDF (from the description), requests (allow-list, rate, then the daemon).
pub fn answer_queries(
    session: zenoh::Session,
    cfg: Arc<BridgeConfig>,
    instance: String,
    described: SharedDescription,
    stop: Arc<AtomicBool>,
) -> Result<(), String> {
    let keys = InstanceKeys::new(&cfg.host, &instance);
    let z = |e: zenoh::Error| format!("zenoh: {e}");
    let status_q = session.declare_queryable(keys.status.clone()).wait().map_err(z)?;
    let config_q = session.declare_queryable(keys.config.clone()).wait().map_err(z)?;
    let urdf_q = session.declare_queryable(keys.urdf.clone()).wait().map_err(z)?;
    let mut gate = Gate::new(cfg.remote.clone());
    // Read-only by default: without a listed peer no request key is even declared.
    let request_q =
        if gate.commands() { Some(session.declare_queryable(keys.requests.clone()).wait().map_err(z)?) } else { None };
    let link = Link::open(&instance).map_err(|e| e.to_string())?;
    tracing::info!(instance, commands = ?cfg.remote.command, "answering queries");
    let description = || described.lock().ok().and_then(|d| d.clone());
    while !stop.load(Ordering::Relaxed) {
        let mut busy = false;
        while let Ok(Some(q)) = status_q.try_recv() {
            busy = true;
            let _ = match link.status() {
                Ok(t) => q
                    .reply(q.key_expr().clone(), status_payload(&t, &instance, &cfg.host).to_string())
                    .encoding(json_encoding(schema::STATUS))
                    .wait(),
                Err(e) => q.reply_err(e.to_string()).wait(),
            };
        }
        // The config and the URDF: texts of the description, or why there is none yet.
        for (queryable, text, encoding) in [
            (
                &config_q,
                (|d: &Described| d.description.config.clone()) as fn(&Described) -> String,
                Encoding::TEXT_PLAIN,
            ),
            (&urdf_q, |d: &Described| d.description.urdf.clone(), Encoding::APPLICATION_XML),
        ] {
            while let Ok(Some(q)) = queryable.try_recv() {
                busy = true;
                let _ = match description() {
                    Some(d) => q.reply(q.key_expr().clone(), text(&d)).encoding(encoding.clone()).wait(),
                    None => q.reply_err(format!("no tactusd has described instance `{instance}` yet")).wait(),
                };
            }
        }
        if let Some(request_q) = &request_q {
            while let Ok(Some(q)) = request_q.try_recv() {
                busy = true;
                let key = q.key_expr().as_str().to_owned();
                let Some(peer) = keys.peer_of(&key) else {
                    let _ = q.reply_err(format!("not a request key: {key}")).wait();
                    continue;
                };
                let payload = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                let text = handle_request(&mut gate, &link, &instance, peer, &payload);
                let _ = q.reply(q.key_expr().clone(), text).encoding(json_encoding(schema::ANSWER)).wait();
            }
        }
        if !busy {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    Ok(())
}

/// One remote request: allow-list and rate first, then the daemon's own validation.
/// Every request is logged with its peer and outcome.
fn handle_request(gate: &mut Gate, link: &Link, instance: &str, peer: &str, payload: &[u8]) -> String {
    if let Err(refusal) = gate.admit(peer, Instant::now()) {
        tracing::warn!(instance, peer, reason = %refusal, "remote request refused");
        return answer(false, Some(refusal.to_string()), peer, None);
    }
    let request = match remote::decode(payload) {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!(instance, peer, reason = e, "remote request refused");
            return answer(false, Some(e), peer, None);
        }
    };
    let kind = request.kind.name();
    match link.request(request.kind, request.setpoint.as_ref()) {
        Ok(r) => {
            let status = Some(tactus_scope::status::status_json(&r.telemetry));
            if r.accepted == 1 {
                tracing::info!(instance, peer, kind, "remote request accepted");
                answer(true, None, peer, status)
            } else {
                let reason = r.reason_text();
                tracing::warn!(instance, peer, kind, reason, "remote request rejected by tactusd");
                answer(false, Some(reason), peer, status)
            }
        }
        Err(e) => {
            tracing::warn!(instance, peer, kind, reason = %e, "remote request not delivered");
            answer(false, Some(e.to_string()), peer, None)
        }
    }
}
