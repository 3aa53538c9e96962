"""The Tactus client: requests to ``tactusd`` and its telemetry, over iceoryx2, or, for a
user who is not root, over the control socket of the daemon's ``[daemon] group``
(``/run/tactus/<instance>/control.sock``, ``$TACTUS_RUNTIME_DIR``): the same messages.

Units are SI throughout (m, rad, s, N, N·m); positions, normals and forces are in the
robot's base frame. The daemon validates every set-point (the client only refuses what
cannot be encoded: a wrong length, a wrong type, a value that is not finite); a refusal
by the daemon raises :class:`Rejected` with its reason, and nothing moves.
"""

from __future__ import annotations

import ctypes
import grp
import math
import os
import socket
import time
from dataclasses import dataclass, field, fields
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple

import iceoryx2 as iox2

from . import _wire as wire

#: How long a request waits for its answer, s (as the CLI).
REQUEST_TIMEOUT = 2.0
#: How long a request waits for a daemon to appear on an instance that has none, s.
NO_DAEMON_GRACE = 0.1


class TactusError(Exception):
    """Base of the client's errors."""


class Rejected(TactusError):
    """The daemon refused the request; ``reason`` says why (as the CLI prints it)."""

    def __init__(self, reason: str, status: "Status"):
        super().__init__(reason)
        self.reason = reason
        self.status = status


class NotInGroup(TactusError):
    """The instance is served to a group this user is not in."""


def _control_socket(instance: str) -> str:
    places = wire.PLACES
    runtime = os.environ.get(places["runtime_dir_env"], places["default_runtime_dir"])
    return os.path.join(runtime, instance, places["control_socket_file"])


def _connect_socket(instance: str, timeout: float, root_too: bool = False) -> Optional[socket.socket]:
    """The instance's control socket for a user who is not root (or, with ``root_too``, for
    root), or ``None`` (no group is configured there, or this is root, who uses iceoryx2
    first)."""
    path = _control_socket(instance)
    if os.geteuid() == 0 and not root_too:
        return None
    try:
        gid = os.stat(os.path.dirname(path)).st_gid
    except OSError:
        return None
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.settimeout(timeout)
    try:
        sock.connect(path)
    except PermissionError:
        sock.close()
        try:
            group = grp.getgrgid(gid).gr_name
        except KeyError:
            group = f"gid {gid}"
        raise NotInGroup(
            f"instance `{instance}` is served to group `{group}` only ({path}): this user is not in it "
            f"(ask for `usermod -aG {group} $USER`, then log in again)"
        ) from None
    except OSError:
        sock.close()
        return None
    return sock


class NoDaemon(TactusError):
    """No daemon serves the instance, or none answered in time."""


Vector = Sequence[float]


def _vec3(name: str, value: Any, robot: str = "", task: str = "spatial") -> List[float]:
    """A point or direction of the arm's task as three finite floats: x,y,z for a spatial
    arm, x,y for a planar one (whose task lies in the x-y plane; x,y,0 is the same point).
    A missing z is never guessed (``tactus move``'s rule)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise TypeError(f"{name} must be a sequence of numbers, not {type(value).__name__}")
    arm = f"the {robot}" if robot else "the arm"
    if task == "planar":
        if len(value) not in (2, 3):
            raise ValueError(f"{name} has {len(value)} values; {arm}'s task is planar: give x,y")
    elif len(value) != 3:
        raise ValueError(f"{name} has {len(value)} values; {arm}'s task is spatial: give x,y,z")
    out = []
    for i, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise TypeError(f"{name}[{i}] must be a number, not {type(x).__name__}")
        if not math.isfinite(x):
            raise ValueError(f"{name}[{i}] = {x}: not finite")
        out.append(float(x))
    if task == "planar" and len(out) == 3 and out[2] != 0.0:
        raise ValueError(f"{name} has z = {out[2]}; {arm}'s task is planar (the x-y plane): give x,y")
    return out + [0.0] * (3 - len(out))


def _unpadded(field: Any) -> str:
    """The text of a zero-padded UTF-8 field (``core::text::unpadded_lossy``)."""
    return bytes(field).split(b"\0", 1)[0].decode("utf-8", "replace")


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name} must be a number, not {type(value).__name__}")
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value}: not finite")
    return float(value)


def _us(ns: int) -> float:
    return ns / 1e3


def _share(part: int, whole: int) -> Optional[float]:
    return part / whole if whole > 0 else None


@dataclass
class Status:
    """The daemon's status: the fields of ``tactus status --json``, with the same names and
    units (``pos_err_m`` m, ``force_n`` N, ``tau_norm`` N·m, ``q`` rad, ``omega`` rad/s,
    ``rtt_us`` µs, ...). Nested groups (``target``, ``solver``, ``ticks``, ``tare``,
    ``rtt_us``, ``compute_us``, ``wake_us``) are dicts, as in the JSON."""

    mode: str
    fault: Optional[str]
    seq: int
    state_seq: int
    time_s: float
    pos_err_m: float
    force_n: float
    force_err_n: float
    ori_err_rad: float
    tau_norm: float
    tcp: List[float]
    target: Dict[str, Any]
    true_force_n: float
    solver: Dict[str, Any]
    ticks: Dict[str, Any]
    reflexes: int
    phase: str
    stiffness_n_m: float
    tare: Dict[str, Any]
    contact_losses: int
    rtt_us: Dict[str, float]
    misses: int
    late: int
    missing: int
    host_stalls: int
    rt_wake_stalls: int
    skipped_states: int
    unconverged_ticks: int
    compute_us: Dict[str, float]
    wake_us: Dict[str, float]
    rt_allocations: int
    rt_waits: int
    rt_voluntary_switches: int
    plant_restarts: int
    plant_reconnects: int
    guard_interventions: int
    config_generation: int
    reloads_rejected: int
    rt_reconnect_allocations: int
    refused_states: int
    non_finite_ticks: int
    trace_dropped: int
    trace_published: int
    rt_rehearsals: int
    robot: str
    task: str
    reach_m: float
    approach: Dict[str, Any]
    fault_injection: bool
    accepted: int
    rejected: int
    generation: int
    q: List[float]
    omega: List[float]
    #: The plant driver's link to a robot (``kind`` "simulator", or "kuka-fri" with the
    #: session, its quality and the datagrams dropped by reason).
    link: Dict[str, Any]
    #: Seconds since the epoch when this sample was read (not in the JSON).
    received_at: float = field(default=0.0, compare=False)

    @classmethod
    def from_telemetry(cls, t: Any) -> "Status":
        """Decodes one ``Telemetry`` message as ``ctl::status_json`` does."""
        names = wire.ENUMS
        fault = names["Fault"].get(t.fault)
        dof = int(t.dof)
        return cls(
            mode=names["Mode"].get(t.mode, "unknown"),
            fault=None if fault in (None, "none") else fault,
            seq=t.seq,
            state_seq=t.state_seq,
            time_s=t.time,
            pos_err_m=t.pos_err_m,
            force_n=t.force_n,
            force_err_n=t.force_err_n,
            ori_err_rad=t.ori_err_rad,
            tau_norm=t.tau_norm,
            tcp=list(t.tcp),
            target={"position": list(t.target_pos), "force_n": t.target_force_n, "normal": list(t.normal)},
            true_force_n=t.true_force_n,
            solver={
                "status": names["TickStatus"].get(t.solver_status, "none"),
                "iterations": t.iterations,
                "residual": t.residual,
                "residuals": {
                    "linear_m_s": t.residual_linear,
                    "angular_rad_s": t.residual_angular,
                    "joint_rate_rad_s": t.violation_joint_rate,
                    "torque_rate_nm_s": t.violation_torque_rate,
                },
            },
            ticks={
                "controlled": t.controlled_ticks,
                "tracking": t.tracking_ticks,
                "unconverged": t.unconverged_ticks,
                "infeasible": t.infeasible_ticks,
                "saturated": t.saturated_ticks,
                "tracking_share": _share(t.tracking_ticks, t.controlled_ticks),
                "unconverged_share": _share(t.unconverged_ticks, t.controlled_ticks),
                "infeasible_share": _share(t.infeasible_ticks, t.controlled_ticks),
                "saturated_share": _share(t.saturated_ticks, t.controlled_ticks),
            },
            reflexes=t.reflexes,
            phase=names["Phase"].get(int(t.phase), "free"),
            stiffness_n_m=t.stiffness_n_m,
            tare={"bias_n": list(t.tare_bias), "done": t.tares, "refused": t.tares_refused},
            contact_losses=t.contact_losses,
            rtt_us={"p50": _us(t.rtt_p50_ns), "p99": _us(t.rtt_p99_ns), "max": _us(t.rtt_max_ns)},
            misses=t.late + t.missing,
            late=t.late,
            missing=t.missing,
            host_stalls=t.host_stalls,
            rt_wake_stalls=t.rt_wake_stalls,
            skipped_states=t.skipped_states,
            unconverged_ticks=t.unconverged_ticks,
            compute_us={
                "last": _us(t.compute_last_ns),
                "p50": _us(t.compute_p50_ns),
                "p99": _us(t.compute_p99_ns),
                "max": _us(t.compute_max_ns),
            },
            wake_us={"p50": _us(t.wake_p50_ns), "p99": _us(t.wake_p99_ns), "max": _us(t.wake_max_ns)},
            rt_allocations=t.rt_allocations,
            rt_waits=t.rt_waits,
            rt_voluntary_switches=t.rt_voluntary_switches,
            plant_restarts=t.plant_restarts,
            plant_reconnects=t.plant_reconnects,
            guard_interventions=t.guard_interventions,
            config_generation=t.config_generation,
            reloads_rejected=t.reloads_rejected,
            rt_reconnect_allocations=t.rt_reconnect_allocations,
            refused_states=t.refused_states,
            non_finite_ticks=t.non_finite_ticks,
            trace_dropped=t.trace_dropped,
            trace_published=t.trace_published,
            rt_rehearsals=t.rt_rehearsals,
            robot=_unpadded(t.robot),
            task=names["TaskKind"].get(t.task_space, "unknown"),
            reach_m=t.reach_m,
            approach={"active": t.approach_remaining_m > 0.0, "remaining_m": t.approach_remaining_m},
            fault_injection=bool(t.fault_injection),
            accepted=t.accepted,
            rejected=t.rejected,
            generation=t.generation,
            q=list(t.q)[:dof],
            omega=list(t.omega)[:dof],
            link=_link(t.link),
            received_at=time.time(),
        )

    def as_dict(self) -> Dict[str, Any]:
        """The object ``tactus status --json`` prints."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "received_at"}


def _link(link: Any) -> Dict[str, Any]:
    """``scope::status::link_json``."""
    names = wire.ENUMS
    kind = names["LinkKind"].get(link.kind)
    if kind == "simulator":
        return {"kind": "simulator", "session": None, "quality": None}
    return {
        "kind": kind or "unknown",
        "session": names["LinkSession"].get(link.session, "unknown"),
        "quality": names["LinkQuality"].get(link.quality, "unknown"),
        "sessions": link.sessions,
        "dropped": link.foreign + link.malformed + link.stale,
        "foreign": link.foreign,
        "malformed": link.malformed,
        "stale": link.stale,
        "period_mismatches": link.period_mismatches,
        "force_missing": link.force_missing,
    }


def _encode(path_kind: str, path: Sequence[float], force: Sequence[float], force_kind: str, normal: Sequence[float],
            surface_margin: Optional[float]) -> Any:
    """A ``WireSetpoint`` (``core::messages::WireSetpoint::encode``'s order)."""
    sp = wire.WireSetpoint()
    sp.path_kind = {"hold": 1, "line": 2, "oscillate": 3, "circle": 4, "arc": 5}[path_kind]
    sp.force_kind = {"constant": 1, "ramp": 2, "sine": 3}[force_kind]
    for i, x in enumerate(path):
        sp.path[i] = x
    for i, x in enumerate(force):
        sp.force[i] = x
    for i, x in enumerate(normal):
        sp.normal[i] = x
    sp.start_time = 0.0
    sp.force_start_time = math.nan
    sp.surface_margin = math.nan if surface_margin is None else surface_margin
    return sp


class Tactus:
    """A connection to the daemon of ``instance`` (``tactusd --instance NAME``).

    Every command returns the daemon's :class:`Status` at acceptance, or raises
    :class:`Rejected` (with the daemon's reason) or :class:`NoDaemon`.
    """

    def __init__(self, instance: str = "default", timeout: float = REQUEST_TIMEOUT):
        self.instance = instance
        self._arm: Optional[Tuple[str, str]] = None
        self.timeout = timeout
        self._telemetry = None
        self._trace = None
        # Not root: the group's control socket, when the instance has one.
        self._socket = _connect_socket(instance, timeout)
        if self._socket is not None:
            return
        iox2.set_log_level(iox2.LogLevel.Error)
        builder = iox2.NodeBuilder.new()
        if os.geteuid() != 0:
            # As every Tactus process of a user who is not root (bus::domain): that user's
            # own iceoryx2 domain, since iceoryx2's files are their owner's alone.
            uid = str(os.geteuid())
            config = iox2.config.default()
            config.global_cfg.root_path = iox2.Path.new(wire.PLACES["user_domain_root"].replace("UID", uid))
            config.global_cfg.prefix = iox2.FileName.new(wire.PLACES["user_domain_prefix"].replace("UID", uid))
            builder = builder.config(config)
        self._node = builder.create(iox2.ServiceType.Ipc)
        # Opened with the same settings as every Tactus process (core's service_settings).
        c = wire.SERVICE_SETTINGS["control"]
        self._control = (
            self._node.service_builder(iox2.ServiceName.new(wire.service_name("control", instance)))
            .request_response(wire.Request, wire.Response)
            .max_servers(1)
            .max_clients(c["max_clients"])
            .max_nodes(c["max_nodes"])
            .max_active_requests_per_client(c["max_active_requests_per_client"])
            .max_response_buffer_size(c["max_response_buffer_size"])
            .open_or_create()
        )
        self._client = self._control.client_builder().create()
        if os.geteuid() == 0 and not self._daemon_present():
            # Root's own iceoryx2 domain has no such daemon: one run by the service user
            # (tactusd@ runs as `tactus`) serves root through its group's socket as well.
            self._socket = _connect_socket(instance, timeout, root_too=True)

    # -- requests -------------------------------------------------------------------------

    def _daemon_present(self) -> bool:
        return self._control.dynamic_config.number_of_servers > 0

    def _request(self, kind: str, setpoint: Any = None) -> "Status":
        request = wire.Request()
        request.schema = wire.SCHEMA_VERSION
        request.kind = wire.CODES["RequestKind"][kind]
        if setpoint is None:
            setpoint = _encode("hold", [0.0, 0.0, 0.0], [0.0], "constant", [0.0, 0.0, 1.0], None)
        request.setpoint = setpoint
        if self._socket is not None:
            return self._answer(self._socket_request(request))
        start = time.monotonic()
        if not self._daemon_present():
            while not self._daemon_present():
                if time.monotonic() - start >= NO_DAEMON_GRACE:
                    raise NoDaemon(
                        f"no tactusd serves instance `{self.instance}`: none is running there "
                        f"(start one with `tactusd --config FILE --instance {self.instance}`)"
                    )
                time.sleep(0.005)
        # As the CLI: resend to a server that is not connected yet, never twice to one that
        # has the request (a move taken twice would restart its trajectory).
        while time.monotonic() - start < self.timeout:
            pending = self._client.send_copy(request)
            delivered = pending.number_of_server_connections > 0
            resend_at = start + self.timeout if delivered else time.monotonic() + 0.25
            while time.monotonic() < resend_at:
                response = pending.receive()
                if response is not None:
                    return self._answer(response.payload().contents)
                time.sleep(0.001)
        raise NoDaemon(f"no answer from tactusd on instance `{self.instance}` within {self.timeout} s: is it running?")

    def _socket_request(self, request: Any) -> Any:
        """One request over the control socket: its bytes out, the answer's bytes back."""
        size = ctypes.sizeof(wire.Response)
        try:
            self._socket.sendall(bytes(request))
            data = b""
            while len(data) < size:
                chunk = self._socket.recv(size - len(data))
                if not chunk:
                    raise NoDaemon(f"instance `{self.instance}`: the daemon closed the control socket")
                data += chunk
        except socket.timeout:
            raise NoDaemon(f"no answer from tactusd on instance `{self.instance}` within {self.timeout} s") from None
        return wire.Response.from_buffer_copy(data)

    @staticmethod
    def _answer(r: Any) -> "Status":
        status = Status.from_telemetry(r.telemetry)
        if r.accepted != 1:
            reason = _unpadded(r.reason)
            raise Rejected(reason, status)
        return status

    def status(self) -> Status:
        """The daemon's status now."""
        return self._request("status")

    def _vec3(self, name: str, value: Any) -> List[float]:
        """``value`` as a point of this daemon's arm (x,y,z spatial, x,y planar)."""
        if self._arm is None:
            st = self.status()
            self._arm = (st.robot, st.task)
        return _vec3(name, value, *self._arm)

    def _setpoint(self, path_kind: str, path: List[float], force: Optional[float], normal: Optional[Vector],
                  surface_margin: Optional[float]) -> Any:
        now = None
        if normal is None or force is None:
            now = self.status()
        if normal is None:
            n = now.target["normal"]
            if math.sqrt(sum(x * x for x in n)) < 0.5:
                raise ValueError("no active set-point to take the surface normal from: give normal=")
            n3 = list(n)
        else:
            n3 = self._vec3("normal", normal)
        newtons = max(now.target["force_n"], 0.0) if force is None else _number("force", force)
        margin = None if surface_margin is None else _number("surface_margin", surface_margin)
        return _encode(path_kind, path, [newtons], "constant", n3, margin)

    def move_point(self, target: Vector, force: Optional[float] = None, normal: Optional[Vector] = None,
                   surface_margin: Optional[float] = None) -> Status:
        """Hold the TCP at ``target`` (x,y[,z], m), pressing ``force`` N along ``normal``
        (the surface normal into free space; default: keep the current ones).
        ``surface_margin`` (m): the surface lies on the path give or take this much."""
        return self._request("move", self._setpoint("hold", self._vec3("target", target), force, normal, surface_margin))

    def move_line(self, target: Vector, duration: float, force: Optional[float] = None,
                  normal: Optional[Vector] = None, surface_margin: Optional[float] = None) -> Status:
        """Straight line from where the TCP is to ``target`` (m) in ``duration`` s,
        minimum-jerk timed."""
        tcp = self.status().tcp
        path = list(tcp) + self._vec3("target", target) + [_number("duration", duration)]
        return self._request("move", self._setpoint("line", path, force, normal, surface_margin))

    def move_circle(self, centre: Vector, radius: float, omega: float, force: Optional[float] = None,
                    normal: Optional[Vector] = None, surface_margin: Optional[float] = None) -> Status:
        """Circle of ``radius`` m about ``centre`` in the base x-y plane at ``omega``
        rad/s, starting at its point nearest the TCP."""
        path = self._vec3("centre", centre) + [_number("radius", radius), _number("omega", omega), 0.0]
        path += [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        return self._request("move", self._setpoint("circle", path, force, normal, surface_margin))

    def move_arc(self, centre: Vector, radius: float, start: float, end: float, duration: float,
                 inside: bool = False, force: Optional[float] = None, normal: Optional[Vector] = None,
                 surface_margin: Optional[float] = None) -> Status:
        """Along a cylinder of axis z through ``centre`` from angle ``start`` to ``end``
        (rad) in ``duration`` s; the normal follows the radius (``inside``: free space
        is inside the cylinder)."""
        if not isinstance(inside, bool):
            raise TypeError(f"inside must be a bool, not {type(inside).__name__}")
        path = self._vec3("centre", centre) + [
            _number("radius", radius),
            _number("start", start),
            _number("end", end),
            _number("duration", duration),
            0.0 if inside else 1.0,
        ]
        path += [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        return self._request("move", self._setpoint("arc", path, force, normal, surface_margin))

    def force(self, newtons: float, ramp: Optional[float] = None) -> Status:
        """Press with ``newtons`` N along the current normal, ramping over ``ramp`` s."""
        n = _number("newtons", newtons)
        if ramp is None:
            sp = _encode("hold", [0.0, 0.0, 0.0], [n], "constant", [0.0, 0.0, 1.0], None)
        else:
            sp = _encode("hold", [0.0, 0.0, 0.0], [0.0, n, _number("ramp", ramp)], "ramp", [0.0, 0.0, 1.0], None)
        return self._request("force", sp)

    def hold(self) -> Status:
        """Hold the TCP where it is, with the current force."""
        return self._request("hold")

    def stop(self) -> Status:
        """Stop controlling: zero command, mode idle."""
        return self._request("stop")

    def tare(self, timeout: float = 5.0) -> List[float]:
        """Zero the force sensor in free space; returns the bias removed (N). Raises
        :class:`Rejected` when refused (the sensor reads force: loaded, or touching)."""
        before = self.status()
        self._request("tare")
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            now = self.status()
            if now.tare["done"] > before.tare["done"]:
                return now.tare["bias_n"]
            if now.tare["refused"] > before.tare["refused"]:
                raise Rejected("tare refused: the sensor reads force in free space beyond max_free_force", now)
            time.sleep(0.01)
        raise NoDaemon(f"tare: no result within {timeout} s (is the plant publishing?)")

    # -- telemetry ------------------------------------------------------------------------

    def _subscribe(self, key: str, message: Any) -> Any:
        """The service ``key`` (``telemetry``, ``trace``) opened with core's settings, and a
        subscriber of it."""
        t = wire.SERVICE_SETTINGS[key]
        service = (
            self._node.service_builder(iox2.ServiceName.new(wire.service_name(key, self.instance)))
            .publish_subscribe(message)
            .max_publishers(1)
            .max_subscribers(t["max_subscribers"])
            .max_nodes(t["max_nodes"])
            .history_size(t["history_size"])
            .subscriber_max_buffer_size(t["subscriber_max_buffer_size"])
            .enable_safe_overflow(True)
            .open_or_create()
        )
        return (service, service.subscriber_builder().create())

    def _subscriber(self) -> Any:
        if self._telemetry is None:
            self._telemetry = self._subscribe("telemetry", wire.Telemetry)
        return self._telemetry[1]

    def stream(self, timeout: float = 2.0, duration: Optional[float] = None) -> Iterator[Status]:
        """Telemetry samples from now on as they come (``[daemon] telemetry_hz``).
        Ends after ``duration`` s (if given); raises :class:`NoDaemon` when none arrives for
        ``timeout`` s. A restarted daemon's samples continue the same stream."""
        if self._socket is not None:
            # Over the control socket: the status at the telemetry rate.
            start = time.monotonic()
            while duration is None or time.monotonic() - start < duration:
                yield self.status()
                time.sleep(0.02)
            return
        sub = self._subscriber()
        # From now on: samples buffered since an earlier stream are old.
        while sub.receive() is not None:
            pass
        start = last = time.monotonic()
        while duration is None or time.monotonic() - start < duration:
            sample = sub.receive()
            if sample is not None:
                last = time.monotonic()
                yield Status.from_telemetry(sample.payload().contents)
                continue
            if time.monotonic() - last > timeout:
                raise NoDaemon(f"no telemetry from instance `{self.instance}` for {timeout} s")
            time.sleep(0.002)

    def record(self, duration: float, timeout: float = 2.0) -> List[Status]:
        """Every telemetry sample of the next ``duration`` s."""
        return list(self.stream(timeout=timeout, duration=duration))

    # -- every tick -----------------------------------------------------------------------

    def _trace_subscriber(self) -> Any:
        if self._trace is None:
            self._trace = self._subscribe("trace", wire.MESSAGES["TickRecord"])
        return self._trace[1]

    def ticks(self, duration: Optional[float] = None, timeout: float = 2.0) -> Iterator[Tick]:
        """Every tick of ``tactus-rt`` from now on (the trace service: 1,000 a second at
        1 kHz, the same records ``tactus record`` writes), as :class:`Tick`. Ends after
        ``duration`` s (if given); raises :class:`NoDaemon` when none arrives for
        ``timeout`` s. A subscriber that falls 4 s behind loses the oldest: ``seq`` shows
        the gap. Needs the daemon's iceoryx2 domain (not the group's socket)."""
        if self._socket is not None:
            raise TactusError("every tick needs the daemon's iceoryx2 domain: run as the user that runs tactusd")
        sub = self._trace_subscriber()
        start = last = time.monotonic()
        while duration is None or time.monotonic() - start < duration:
            sample = sub.receive()
            if sample is not None:
                last = time.monotonic()
                yield Tick.from_record(sample.payload().contents)
                continue
            if time.monotonic() - last > timeout:
                raise NoDaemon(f"no ticks from instance `{self.instance}` for {timeout} s")
            time.sleep(0.001)


#: Scalar fields of :class:`Status` that :func:`to_numpy` and :func:`to_pandas` take
#: (plus ``tcp_x``..``tcp_z`` and ``q0``.. ``qN``).
COLUMNS = ("time_s", "seq", "pos_err_m", "force_n", "force_err_n", "ori_err_rad", "tau_norm", "true_force_n",
           "stiffness_n_m")


@dataclass(frozen=True)
class Tick:
    """One tick of ``tactus-rt`` (core's ``TickRecord``): base frame; s, rad, rad/s, m, N,
    N·m, µs. Joint lists hold ``dof`` entries."""

    seq: int
    state_seq: int
    time_s: float
    sim_time_s: float
    mode: str
    fault: Optional[str]
    phase: str
    solver_status: str
    iterations: int
    q: List[float]
    qdot: List[float]
    omega: List[float]
    wrench: List[float]
    tcp: List[float]
    target_pos: List[float]
    pos_err_m: float
    ori_err_rad: float
    force_n: float
    force_err_n: float
    target_force_n: float
    true_force_n: Optional[float]
    tau_norm: float
    residual: float
    stiffness_n_m: float
    generation: int
    wake_us: float
    compute_us: float

    @classmethod
    def from_record(cls, r: Any) -> "Tick":
        dof = r.dof
        names = wire.ENUMS
        fault = names["Fault"].get(r.fault, "unknown")
        return cls(
            seq=r.seq,
            state_seq=r.state_seq,
            time_s=r.time,
            sim_time_s=r.sim_time,
            mode=names["Mode"].get(r.mode, "unknown"),
            fault=None if fault == "none" else fault,
            phase=names["Phase"].get(r.phase, "unknown"),
            solver_status=names["TickStatus"].get(r.solver_status, "none"),
            iterations=r.iterations,
            q=list(r.q)[:dof],
            qdot=list(r.qdot)[:dof],
            omega=list(r.omega)[:dof],
            wrench=list(r.wrench),
            tcp=list(r.tcp),
            target_pos=list(r.target_pos),
            pos_err_m=r.pos_err_m,
            ori_err_rad=r.ori_err_rad,
            force_n=r.force_n,
            force_err_n=r.force_err_n,
            target_force_n=r.target_force_n,
            true_force_n=r.true_force_n if math.isfinite(r.true_force_n) else None,
            tau_norm=r.tau_norm,
            residual=r.residual,
            stiffness_n_m=r.stiffness_n_m,
            generation=r.generation,
            wake_us=_us(r.wake_ns),
            compute_us=_us(r.compute_ns),
        )


def ticks_to_pandas(ticks: Sequence[Tick]) -> Any:
    """Ticks as a pandas DataFrame, one row per tick; joint and vector fields split into
    columns (``q0``.., ``tcp_x``..) (needs pandas)."""
    import pandas as pd

    rows = []
    for t in ticks:
        row = {k: v for k, v in t.__dict__.items() if not isinstance(v, list)}
        for name in ("q", "qdot", "omega"):
            row.update({f"{name}{i}": x for i, x in enumerate(getattr(t, name))})
        for name in ("tcp", "target_pos"):
            row.update({f"{name}_{a}": x for a, x in zip("xyz", getattr(t, name))})
        row.update({f"wrench{i}": x for i, x in enumerate(t.wrench)})
        rows.append(row)
    return pd.DataFrame(rows)


def _rows(samples: Sequence[Status]) -> Dict[str, List[float]]:
    cols: Dict[str, List[float]] = {c: [] for c in COLUMNS}
    for c in ("tcp_x", "tcp_y", "tcp_z", "target_force_n"):
        cols[c] = []
    dof = len(samples[0].q) if samples else 0
    for i in range(dof):
        cols[f"q{i}"] = []
    for s in samples:
        for c in COLUMNS:
            cols[c].append(float(getattr(s, c)))
        for i, c in enumerate(("tcp_x", "tcp_y", "tcp_z")):
            cols[c].append(s.tcp[i])
        cols["target_force_n"].append(s.target["force_n"])
        for i in range(dof):
            cols[f"q{i}"].append(s.q[i])
    return cols


def to_numpy(samples: Sequence[Status]) -> Dict[str, Any]:
    """The samples as one numpy array per column (needs numpy)."""
    import numpy as np

    return {k: np.asarray(v) for k, v in _rows(samples).items()}


def to_pandas(samples: Sequence[Status]) -> Any:
    """The samples as a pandas DataFrame, one row per sample (needs pandas)."""
    import pandas as pd

    return pd.DataFrame(_rows(samples))


def as_ctypes_bytes(message: Any) -> bytes:
    """The raw bytes of a message (for tests and debugging)."""
    return ctypes.string_at(ctypes.addressof(message), ctypes.sizeof(message))
