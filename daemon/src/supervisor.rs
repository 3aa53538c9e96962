//! The supervisor: the daemon's non-real-time side.
//!
//! Serves client requests over request-response, validates each set-point fully, and hands
//! accepted ones to the real-time thread through a wait-free triple buffer; publishes the
//! real-time thread's status as telemetry at a decimated rate. It never makes the real-time
//! thread wait: both directions are wait-free, and only this thread touches the client
//! services.

use crate::notify::ServiceManager;
use crate::reload::{DaemonConfig, Retune};
use crate::rt::RtStatus;
use crate::triple;
use crate::wire::{telemetry, SupervisorCounters};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tactus_bus as bus;
use tactus_core::robot::TaskSpace;

/// Longest a request waits for tactus-rt to take the order accepted before it (a tick at
/// 100 Hz is 10 ms; this VM's host stalls a process for tens of milliseconds at times: a
/// 50 ms bound refused a `force` right after a `move` once in a clean-clone CI run).
const ORDER_TAKE_WAIT: Duration = Duration::from_millis(200);

/// tactus-rt passes its loop at least every 20 ms while it runs; the service manager's
/// watchdog is fed only while its last pass is younger than this.
const HEARTBEAT_FRESH: Duration = Duration::from_millis(100);

/// Longest the supervisor serves requests before it looks after telemetry, the watchdog
/// and signals again.
const REQUEST_PASS: Duration = Duration::from_millis(5);

/// How often the supervisor connects new subscribers of its rarely sending publishers.
const CONNECTION_UPDATE_EVERY: Duration = Duration::from_millis(20);

/// How often the supervisor reads the kernel's count of tactus-rt's voluntary switches.
const SWITCH_READ_EVERY: Duration = Duration::from_millis(20);
use tactus_core::task::{Order, OrderKind, Resolved};
use tactus_core::wire::messages::{
    service_settings, AcceptedOrder, Fault, Mode, Request, RequestKind, Response, ServiceNames, TickRecord,
    WireSetpoint, SCHEMA_VERSION,
};

/// What the supervisor needs.
pub struct Supervisor {
    /// Instance name.
    pub instance: String,
    /// Service names.
    pub names: ServiceNames,
    /// Task rows (set-point validation).
    pub task: TaskSpace,
    /// Telemetry rate, Hz.
    pub telemetry_hz: f64,
    /// Orders to the real-time thread.
    pub orders: triple::Writer<Order>,
    /// Status from the real-time thread.
    pub status: triple::Reader<RtStatus>,
    /// Number of joints.
    pub dof: usize,
    /// Tells the real-time thread to stop.
    pub stop: Arc<AtomicBool>,
    /// Advanced by the real-time thread on every pass of its loop and of its set-up retries.
    pub heartbeat: Arc<AtomicU64>,
    /// tactus-rt's counters read here, off its tick.
    pub live: Arc<crate::rt::RtLive>,
    /// The service manager (systemd), if one started us.
    pub manager: ServiceManager,
    /// Set when the real-time thread has ended (it logs why).
    pub rt_exited: Arc<AtomicBool>,
    /// The config file, read again on SIGHUP.
    pub config_path: std::path::PathBuf,
    /// The config in force.
    pub config: DaemonConfig,
    /// Live-tunable settings to the real-time thread.
    pub retunes: triple::Writer<Retune>,
    /// The control socket of `[daemon] group`, if one is configured.
    pub socket: Option<bus::access::ControlSocket>,
    /// The trace ring's consumer end (`None`: `trace_ring = 0`).
    pub trace: Option<rtrb::Consumer<TickRecord>>,
}

/// Faults on purpose for the supervisor (`[faults] supervisor_stall_*`): compiled only into
/// fault-injection builds.
mod inject {
    /// A one-time stall of the supervisor's loop.
    #[derive(Debug)]
    pub(super) struct SupervisorStall {
        #[cfg(feature = "fault-injection")]
        at: Option<(std::time::Instant, std::time::Duration)>,
    }

    impl SupervisorStall {
        #[cfg(feature = "fault-injection")]
        pub(super) fn new(plan: Option<tactus_core::config::faults::FaultPlan>) -> Self {
            let at = plan.filter(|p| p.supervisor_stall_at_s > 0).map(|p| {
                (
                    std::time::Instant::now() + std::time::Duration::from_secs(p.supervisor_stall_at_s),
                    std::time::Duration::from_millis(p.supervisor_stall_ms),
                )
            });
            SupervisorStall { at }
        }

        #[cfg(not(feature = "fault-injection"))]
        pub(super) fn new(_: Option<tactus_core::config::faults::FaultPlan>) -> Self {
            SupervisorStall {}
        }

        /// Stalls once, when the time has come.
        #[cfg(feature = "fault-injection")]
        pub(super) fn maybe(&mut self) {
            if let Some((when, how_long)) = self.at {
                if std::time::Instant::now() >= when {
                    self.at = None;
                    tracing::warn!(ms = how_long.as_millis() as u64, "fault injection: the supervisor stalls now");
                    std::thread::sleep(how_long);
                }
            }
        }

        #[cfg(not(feature = "fault-injection"))]
        #[inline(always)]
        pub(super) fn maybe(&mut self) {}
    }
}

/// The supervisor's publishers beside telemetry: the trace, accepted orders, the
/// description.
struct Publishers {
    trace: iceoryx2::port::publisher::Publisher<bus::Ipc, TickRecord, ()>,
    orders: iceoryx2::port::publisher::Publisher<bus::Ipc, AcceptedOrder, ()>,
    description: iceoryx2::port::publisher::Publisher<bus::Ipc, [u8], ()>,
    /// The URDF's text, read once: `[robot]` is fixed after start (a reload that changes
    /// the model is rejected), so this is the one in force.
    urdf: String,
    // Services outlive their ports.
    _services: (bus::TraceService, bus::OrdersService, bus::DescriptionService),
}

impl Publishers {
    fn create(
        node: &iceoryx2::node::Node<bus::Ipc>,
        names: &ServiceNames,
        config: &DaemonConfig,
    ) -> Result<Self, SupervisorError> {
        let urdf_path = &config.robot.urdf_path;
        let urdf = std::fs::read_to_string(urdf_path).unwrap_or_else(|e| {
            tracing::warn!(path = %urdf_path.display(), "the URDF cannot be read for the description: {e}");
            String::new()
        });
        let bus_err = |e: bus::ServiceError| SupervisorError::Bus(e.into());
        let port_err = |what: &'static str| move |e| SupervisorError::Bus(bus::port_error(what)(e).into());
        let trace_service = bus::trace(node, names).map_err(bus_err)?;
        let orders_service = bus::orders(node, names).map_err(bus_err)?;
        let description_service = bus::description(node, names).map_err(bus_err)?;
        Ok(Publishers {
            trace: trace_service.publisher_builder().create().map_err(port_err("trace publisher"))?,
            orders: orders_service.publisher_builder().create().map_err(port_err("orders publisher"))?,
            description: description_service
                .publisher_builder()
                .initial_max_slice_len(service_settings::DESCRIPTION_MAX_BYTES)
                .create()
                .map_err(port_err("description publisher"))?,
            urdf,
            _services: (trace_service, orders_service, description_service),
        })
    }

    /// Connects subscribers that came since the last call and hands them the history
    /// (the description, the recent orders): iceoryx2 delivers it only when the publisher
    /// updates its connections, which a publisher that rarely sends would not do.
    fn connect_late_subscribers(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.description.update_connections();
        let _ = self.orders.update_connections();
    }

    /// Publishes what the ring holds (at most its size, so a pass stays bounded); the
    /// number published.
    fn drain_trace(&self, ring: &mut rtrb::Consumer<TickRecord>) -> u64 {
        let mut published = 0;
        for _ in 0..ring.buffer().capacity() {
            let Ok(record) = ring.pop() else { break };
            match self.trace.send_copy(record) {
                Ok(_) => published += 1,
                Err(e) => {
                    tracing::warn!("publishing the trace failed: {e:?}");
                    break;
                }
            }
        }
        published
    }

    /// Publishes the description of `config` (newest kept for late subscribers).
    fn describe(&self, instance: &str, config: &DaemonConfig, generation: u64) {
        let urdf_path = &config.robot.urdf_path;
        let urdf = &self.urdf;
        let description = tactus_core::wire::description::Description {
            schema: SCHEMA_VERSION,
            instance: instance.to_owned(),
            config_generation: generation,
            config: config.text().to_owned(),
            urdf_path: urdf_path.display().to_string(),
            urdf: urdf.clone(),
            base_link: config.robot.model.base_link.clone(),
            tip_link: config.robot.model.tip_link.clone(),
            dof: config.robot.model.dof(),
            period_s: config.settings.period,
        };
        let Ok(text) = serde_json::to_string(&description) else {
            tracing::warn!("the description does not serialise: recordings will lack it");
            return;
        };
        if text.len() > service_settings::DESCRIPTION_MAX_BYTES {
            tracing::warn!(
                bytes = text.len(),
                limit = service_settings::DESCRIPTION_MAX_BYTES,
                "the description (config and URDF) is too large to publish: recordings will lack them"
            );
            return;
        }
        let sent = self.description.loan_slice(text.len()).map(|mut sample| {
            sample.payload_mut().copy_from_slice(text.as_bytes());
            sample.send()
        });
        if !matches!(sent, Ok(Ok(_))) {
            tracing::warn!("publishing the description failed");
        }
    }
}

impl std::fmt::Debug for Supervisor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Supervisor").field("instance", &self.instance).finish_non_exhaustive()
    }
}

/// Why the supervisor stopped serving other than by a termination signal.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    /// A client-side service could not be set up.
    #[error(transparent)]
    Bus(#[from] bus::BusError),
    /// The real-time thread ended while the daemon was meant to run.
    #[error("tactus-rt ended unexpectedly (its reason is logged above): stopping so the service manager can restart tactusd")]
    RealTimeEnded,
    /// The real-time thread made no progress for `[daemon] rt_hang_exit_ms`.
    #[error("tactus-rt made no progress for {ms} ms (hung): exiting so the service manager can restart tactusd; the plant holds the arm")]
    RealTimeHung {
        /// How long it had been silent, ms.
        ms: u64,
    },
}

/// Counters the supervisor keeps.
#[derive(Debug, Default)]
struct Counters {
    wire: SupervisorCounters,
    generation: u64,
    reloads: u64,
}

impl Supervisor {
    /// Serves until SIGINT/SIGTERM; then stops the real-time thread.
    pub fn run(mut self) -> Result<(), SupervisorError> {
        let bus_err = |e: bus::ServiceError| SupervisorError::Bus(e.into());
        let node = bus::node(&format!("tactusd-{}", self.instance)).map_err(|e| SupervisorError::Bus(e.into()))?;
        let control = bus::control(&node, &self.names).map_err(bus_err)?;
        let server = control
            .server_builder()
            .create()
            .map_err(|e| SupervisorError::Bus(bus::port_error("request server")(e).into()))?;
        let telemetry_service = bus::telemetry(&node, &self.names).map_err(bus_err)?;
        let publisher = telemetry_service
            .publisher_builder()
            .create()
            .map_err(|e| SupervisorError::Bus(bus::port_error("telemetry publisher")(e).into()))?;
        let publishers = Publishers::create(&node, &self.names, &self.config)?;
        publishers.describe(&self.instance, &self.config, 0);
        let mut trace = self.trace.take();
        let mut next_connection_update = Instant::now();
        let mut stall = inject::SupervisorStall::new(self.config.faults);
        let period = Duration::from_secs_f64(1.0 / self.telemetry_hz);
        let mut next_telemetry = Instant::now();
        let mut counters = Counters::default();
        counters.wire.fault_injection = self.config.faults.is_some();
        let mut last_logged = (Mode::Idle.code(), Fault::None.code());
        let mut plant_restarts_logged = 0;
        let mut socket = self.socket.take();
        if let Some(s) = &socket {
            tracing::info!(path = %s.path().display(), group = s.group(), "serving group members on the control socket");
        }
        tracing::info!(instance = %self.instance, "supervisor serving requests");
        self.manager.ready(&format!("serving instance {}; mode idle", self.instance));
        let watchdog = self.manager.watchdog_interval();
        let mut next_watchdog = Instant::now();
        let mut heartbeat_seen = self.heartbeat.load(Ordering::Relaxed);
        let mut heartbeat_at = Instant::now();
        let hang_exit = Duration::from_millis(self.config.daemon.rt_hang_exit_ms);
        let mut hang_logged = 0;
        let mut next_switch_read = Instant::now();
        while !bus::termination_requested() {
            if self.rt_exited.load(Ordering::SeqCst) {
                self.manager.stopping();
                return Err(SupervisorError::RealTimeEnded);
            }
            let rt_status = self.status.latest();
            if Instant::now() >= next_switch_read {
                // The kernel's count costs a file read: at most every SWITCH_READ_EVERY.
                next_switch_read = Instant::now() + SWITCH_READ_EVERY;
                if let Some((switches, waits)) = self.live.read() {
                    (counters.wire.rt_voluntary_switches, counters.wire.rt_waits) = (switches, waits);
                }
            }
            let latest = telemetry(&rt_status, &counters.wire, self.dof, self.task);
            if bus::take_reload_request() && self.reload(&mut counters) {
                publishers.describe(&self.instance, &self.config, counters.reloads);
            }
            stall.maybe();
            if let Some(ring) = &mut trace {
                counters.wire.trace_published += publishers.drain_trace(ring);
            }
            if Instant::now() >= next_connection_update {
                next_connection_update = Instant::now() + CONNECTION_UPDATE_EVERY;
                publishers.connect_late_subscribers();
            }
            // The real-time thread cannot log; its mode and fault changes are logged here.
            if (latest.mode, latest.fault) != last_logged {
                let mode = Mode::from_code(latest.mode).map_or("unknown", |m| m.name());
                match Fault::from_code(latest.fault).and_then(Fault::label) {
                    Some(fault) => tracing::warn!(mode, fault, state_seq = latest.state_seq, "fault"),
                    None => tracing::info!(mode, state_seq = latest.state_seq, "mode"),
                }
                last_logged = (latest.mode, latest.fault);
                let fault = Fault::from_code(latest.fault).and_then(Fault::label).unwrap_or("none");
                self.manager.status(&format!("serving instance {}; mode {mode}; fault {fault}", self.instance));
            }
            let heartbeat = self.heartbeat.load(Ordering::Relaxed);
            if heartbeat != heartbeat_seen {
                (heartbeat_seen, heartbeat_at) = (heartbeat, Instant::now());
            }
            let injected_hang = self.live.injected_hang_ns.load(Ordering::Acquire);
            if injected_hang != hang_logged {
                hang_logged = injected_hang;
                tracing::warn!(at_ns = injected_hang, "fault injection: tactus-rt hangs now");
                self.manager.status(&format!("serving instance {}; injected hang of tactus-rt", self.instance));
            }
            if let Some(interval) = watchdog {
                // Confirm liveness only while the real-time thread makes progress: a hung
                // tactus-rt lets the manager's watchdog expire and restart the daemon.
                if Instant::now() >= next_watchdog && heartbeat_at.elapsed() < HEARTBEAT_FRESH {
                    self.manager.watchdog();
                    next_watchdog = Instant::now() + interval;
                }
            }
            if !hang_exit.is_zero() && heartbeat_at.elapsed() >= hang_exit {
                let ms = heartbeat_at.elapsed().as_millis() as u64;
                self.manager.stopping();
                return Err(SupervisorError::RealTimeHung { ms });
            }
            if latest.plant_restarts != plant_restarts_logged {
                tracing::warn!(
                    restarts = latest.plant_restarts,
                    reconnect_allocations = latest.rt_reconnect_allocations,
                    "the plant restarted: idle until a new set-point"
                );
                plant_restarts_logged = latest.plant_restarts;
            }
            // Bounded per pass, in number and time: clients sending as fast as answers come
            // must not starve telemetry, the watchdog or a SIGTERM (they did: 8 clients kept
            // this loop busy for good). What waits stays in the service's bounded queue.
            let pass = Instant::now();
            for _ in 0..bus::MAX_CLIENTS * bus::MAX_REQUESTS_IN_FLIGHT {
                if pass.elapsed() >= REQUEST_PASS {
                    break;
                }
                match server.receive() {
                    Ok(Some(active)) => {
                        let request = *active.payload();
                        let response = self.answer(&request, &mut counters, &publishers);
                        if active.send_copy(response).is_err() {
                            tracing::warn!("a client left before its answer");
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        tracing::warn!("receiving a request failed: {e:?}");
                        break;
                    }
                }
            }
            if let Some(socket) = &mut socket {
                // The group's operators: the same requests, the same answers.
                socket.serve(|request| self.answer(request, &mut counters, &publishers));
            }
            if Instant::now() >= next_telemetry {
                next_telemetry += period;
                if next_telemetry < Instant::now() {
                    next_telemetry = Instant::now() + period;
                }
                if let Err(e) = publisher.send_copy(latest) {
                    tracing::warn!("publishing telemetry failed: {e:?}");
                }
            }
            std::thread::sleep(Duration::from_millis(2).min(period));
        }
        tracing::info!(signal = bus::termination_signal(), "termination requested: stopping");
        self.manager.stopping();
        self.stop.store(true, Ordering::SeqCst);
        Ok(())
    }

    /// SIGHUP: read and validate the config file again; hand its live-tunable part to the
    /// real-time thread, or keep the running settings and say why not.
    /// True when the new config is in force.
    fn reload(&mut self, counters: &mut Counters) -> bool {
        self.manager.reloading();
        let applied = match self.config.reload(&self.config_path) {
            Ok((new, changes)) => {
                counters.reloads += 1;
                for w in &new.robot.warnings {
                    tracing::warn!("{w}");
                }
                self.retunes.write(Retune {
                    generation: counters.reloads,
                    settings: new.settings,
                    limits: new.robot.limits,
                });
                let summary = if changes.is_empty() { "nothing changed".to_owned() } else { changes.join(", ") };
                tracing::info!(generation = counters.reloads, "config reloaded: {summary}");
                self.config = new;
                true
            }
            Err(e) => {
                counters.wire.reloads_rejected += 1;
                tracing::warn!("config reload rejected, the running settings stay: {e}");
                false
            }
        };
        self.manager.ready(&format!("serving instance {}; {} reloads", self.instance, counters.reloads));
        applied
    }

    /// One request's answer, from either transport (iceoryx2 or the group's socket), on
    /// the arm the last accepted order made.
    fn answer(&mut self, request: &Request, counters: &mut Counters, publishers: &Publishers) -> Response {
        let rt_status = self.taken(counters.generation);
        let (response, accepted) = self.handle(request, &rt_status, counters);
        if let Some(order) = accepted {
            if let Err(e) = publishers.orders.send_copy(order) {
                tracing::warn!("publishing an accepted order failed: {e:?}");
            }
        }
        response
    }

    /// The newest status once tactus-rt has taken order `generation` (or after
    /// ORDER_TAKE_WAIT, with a plant that does not tick): a request that follows an accepted
    /// one is resolved on the arm that order made (a `force` right after a `move` refers to
    /// the move), not on the arm before it.
    fn taken(&mut self, generation: u64) -> RtStatus {
        let mut status = self.status.latest();
        let start = Instant::now();
        while status.task.generation < generation && start.elapsed() < ORDER_TAKE_WAIT {
            std::thread::sleep(Duration::from_micros(200));
            status = self.status.latest();
        }
        status
    }

    /// Validates and answers one request with the task's own [`OrderKind::resolve`] on the
    /// arm the real-time thread last reported, so an accepted order is one the task takes
    /// (unless the arm moves in between; such refusals are counted as `rt_refused`).
    /// Every request gets an answer; an accepted order comes with it, as requested and
    /// as resolved, for the orders service.
    fn handle(
        &mut self,
        request: &Request,
        status: &RtStatus,
        counters: &mut Counters,
    ) -> (Response, Option<AcceptedOrder>) {
        let reject = |counters: &mut Counters, reason: String| {
            counters.wire.rejected += 1;
            tracing::info!(%reason, "request rejected");
            (Response::reject(&reason, telemetry(status, &counters.wire, self.dof, self.task)), None)
        };
        if request.schema != SCHEMA_VERSION {
            return reject(
                counters,
                format!("request schema {} but this daemon speaks {SCHEMA_VERSION}", request.schema),
            );
        }
        let Some(kind) = RequestKind::from_code(request.kind) else {
            return reject(counters, format!("unknown request kind {}", request.kind));
        };
        if status.task.state_seq == 0 && !matches!(kind, RequestKind::Stop | RequestKind::Status) {
            return reject(
                counters,
                format!("no plant state yet: is tactus-sim running on instance `{}`?", self.instance),
            );
        }
        let order = match kind {
            RequestKind::Status => {
                return (Response::accept(telemetry(status, &counters.wire, self.dof, self.task)), None)
            }
            RequestKind::Stop => OrderKind::Stop,
            RequestKind::Hold => OrderKind::Hold,
            RequestKind::Tare => OrderKind::Tare,
            RequestKind::Move | RequestKind::Force => match request.setpoint.decode() {
                Ok(sp) if kind == RequestKind::Move => OrderKind::Move(sp),
                Ok(sp) => OrderKind::Force(sp.force),
                Err(e) => return reject(counters, format!("set-point: {e}")),
            },
        };
        let resolved = match order.resolve(&status.task.arm, self.task) {
            Ok(resolved) => resolved,
            Err(e) => return reject(counters, e.to_string()),
        };
        counters.generation += 1;
        self.orders.write(Order { generation: counters.generation, kind: order });
        counters.wire.accepted += 1;
        let resolved_setpoint = match resolved {
            Resolved::Follow { setpoint, .. } => Some(WireSetpoint::encode(&setpoint)),
            Resolved::Stop | Resolved::Tare => None,
        };
        let has_requested = matches!(kind, RequestKind::Move | RequestKind::Force);
        let accepted = AcceptedOrder {
            schema: SCHEMA_VERSION,
            kind: kind.code(),
            generation: counters.generation,
            time: status.task.arm.time,
            stamp_ns: bus::monotonic_ns(),
            has_requested: u32::from(has_requested),
            has_resolved: u32::from(resolved_setpoint.is_some()),
            requested: request.setpoint,
            resolved: resolved_setpoint.unwrap_or(request.setpoint),
        };
        (Response::accept(telemetry(status, &counters.wire, self.dof, self.task)), Some(accepted))
    }
}
