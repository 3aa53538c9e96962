"""The control room of the two-namespace bridge test: a zenoh client that no one here
wrote (the `eclipse-zenoh` package) and ROS 2 type definitions no one here wrote
(`rosbags`, Jazzy), run in the test's "control room" network namespace. Each command
prints one JSON object; the Rust test (tests/bridge.rs) judges it.

    control_room.py read    --seconds S   telemetry, trace, queries, ROS 2 samples
    control_room.py request --key-peer P --payload JSON
    control_room.py connect               only open a session (a rogue certificate)
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import zenoh
from rosbags.typesys import Stores, get_typestore

# The shipped example's reader: the test reads the bridge's streams the way it tells a
# user to.
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "python" / "examples"))
from remote_trace import Stream  # noqa: E402


def config(args):
    c = {
        "mode": "client",
        # 10 s: a read with the cell's link just cut once took over 3 s to reach the room's own
        # router (CI of 2026-12-21, "Unable to connect ... Timeout!"); a rogue certificate is
        # refused whatever the wait.
        "connect": {"endpoints": [args.endpoint], "timeout_ms": 10000, "exit_on_failure": True},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {
                "tls": {
                    "root_ca_certificate": args.ca,
                    "enable_mtls": True,
                    "connect_private_key": args.key,
                    "connect_certificate": args.cert,
                    "verify_name_on_connect": True,
                }
            }
        },
    }
    return zenoh.Config.from_json5(json.dumps(c))


def percentile(xs, p):
    if not xs:
        return None
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(p / 100.0 * (len(xs) - 1))))]


def get_one(session, key, timeout=3.0):
    """The first reply of a query: (ok text, None) or (None, error text) or (None, None)."""
    for reply in session.get(key, timeout=timeout):
        if reply.ok is not None:
            return reply.ok.payload.to_bytes().decode(), None, str(reply.ok.encoding)
        return None, reply.err.payload.to_bytes().decode(), None
    return None, None, None


def read(args):
    store = get_typestore(Stores.ROS2_JAZZY)
    prefix = f"tactus/{args.host}/{args.instance}"
    ros = {}
    session = zenoh.open(config(args))
    stall = (args.stall_after, args.stall_for) if args.stall_for > 0 else None
    keep = ("seq", "stamp_unix_ns", "bridge_unix_ns")
    trace = Stream(session, f"{prefix}/trace", recover=True, keep=lambda v: {k: v[k] for k in keep}, stall=stall)
    orders = Stream(session, f"{prefix}/orders", recover=True)
    # Telemetry is the newest status (drop, newest wins): what goes is counted, not asked for.
    telemetry = Stream(session, f"{prefix}/telemetry", recover=False)
    subs = []
    ros_topics = {
        "joint_states": "sensor_msgs/msg/JointState",
        "wrench": "geometry_msgs/msg/WrenchStamped",
        "tcp_pose": "geometry_msgs/msg/PoseStamped",
        "target": "geometry_msgs/msg/PointStamped",
    }
    ros_host = args.host.replace("-", "_").replace(".", "_")
    ros_inst = args.instance.replace("-", "_").replace(".", "_")
    for leaf, typename in ros_topics.items():
        # rmw_zenoh's data key: <domain>/<topic>/<dds type>/<RIHS01 hash>, the hash as
        # rosbags computes it from the Jazzy definitions.
        pkg, _, name = typename.split("/")
        key = f"{args.domain}/tactus/{ros_host}/{ros_inst}/{leaf}/{pkg}::msg::dds_::{name}_/{store.hash_rihs01(typename)}"
        ros[leaf] = {"key": key, "samples": []}
        subs.append(
            session.declare_subscriber(key, lambda s, leaf=leaf: ros[leaf]["samples"].append(s))
        )
    time.sleep(args.seconds)
    for s in subs:
        s.undeclare()
    # A heartbeat's time for the last samples' recovery, then stop.
    time.sleep(args.linger)
    for stream in (trace, orders, telemetry):
        stream.close()
    out = {}
    # Telemetry: rate and latency (the bridge stamps each sample when it sends it; the
    # namespaces share the host's clock), and the samples dropped on the way (the bridge
    # numbers them in bridge.telemetry_sent; the miss listener counts them too).
    t = [v for _, v in telemetry.received]
    lat = [(rx - v["bridge_unix_ns"]) / 1e6 for rx, v in telemetry.received]
    rate = telemetry.rate_hz()
    telemetry.received = [(None, {"n": v["bridge"]["telemetry_sent"]}) for v in t]
    out["telemetry"] = {
        "samples": len(t),
        "rate_hz": rate,
        "encoding": telemetry.encoding,
        "latency_ms": {"p50": percentile(lat, 50), "p99": percentile(lat, 99), "max": max(lat) if lat else None},
        "dropped": telemetry.gaps("n"),
        "last": t[-1] if t else None,
    }
    ticks = [v for _, v in trace.received]
    plant_lat = [(v["bridge_unix_ns"] - v["stamp_unix_ns"]) / 1e6 for v in ticks]
    out["trace"] = dict(
        trace.gaps("seq"),
        ticks=len(ticks),
        rate_hz=trace.rate_hz(),
        # From the plant's state to the bridge's put (the tick's own two stamps).
        plant_to_bridge_ms={"p50": percentile(plant_lat, 50), "p99": percentile(plant_lat, 99)},
    )
    out["orders"] = orders.gaps("generation")
    status, err, enc = get_one(session, f"{prefix}/status")
    out["status"] = {"value": json.loads(status) if status else None, "error": err, "encoding": enc}
    urdf, err, _ = get_one(session, f"{prefix}/urdf")
    out["urdf"] = {"chars": len(urdf or ""), "robot": "<robot" in (urdf or ""), "error": err}
    cfg, err, _ = get_one(session, f"{prefix}/config")
    out["config"] = {"chars": len(cfg or ""), "has_controller": "[controller]" in (cfg or ""), "error": err}
    bridge, err, _ = get_one(session, f"tactus/{args.host}/bridge")
    out["bridge"] = json.loads(bridge) if bridge else {"error": err}
    # ROS 2: every sample decodes with the Jazzy definitions; the attachment is rmw_zenoh's.
    out["ros2"] = {}
    for leaf, typename in ros_topics.items():
        samples = ros[leaf]["samples"]
        decoded, errors = [], []
        for s in samples:
            try:
                decoded.append(store.deserialize_cdr(s.payload.to_bytes(), typename))
            except Exception as e:  # noqa: BLE001 - reported to the test
                errors.append(repr(e))
        att = samples[-1].attachment.to_bytes() if samples and samples[-1].attachment is not None else b""
        entry = {"samples": len(samples), "decode_errors": errors[:3], "attachment_len": len(att)}
        if decoded:
            m = decoded[-1]
            entry["frame_id"] = m.header.frame_id
            entry["stamp"] = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            if leaf == "joint_states":
                entry["names"] = list(m.name)
                entry["position"] = [float(x) for x in m.position]
            elif leaf == "wrench":
                entry["force"] = [m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
            elif leaf == "tcp_pose":
                p, q = m.pose.position, m.pose.orientation
                entry["position"] = [p.x, p.y, p.z]
                entry["quat_norm"] = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) ** 0.5
            elif leaf == "target":
                entry["point"] = [m.point.x, m.point.y, m.point.z]
        out["ros2"][leaf] = entry
    tokens = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/**", timeout=2.0) if r.ok is not None]
    out["ros2_tokens"] = tokens
    session.close()
    return out


def request(args):
    session = zenoh.open(config(args))
    key = f"tactus/{args.host}/{args.instance}/request/{args.key_peer}"
    started = time.monotonic()
    replies = []
    # --repeat N: N queries sent at once, then their replies collected.
    pending = [session.get(key, payload=args.payload.encode(), timeout=args.timeout) for _ in range(args.repeat)]
    for handler in pending:
        for reply in handler:
            if reply.ok is not None:
                replies.append({"ok": json.loads(reply.ok.payload.to_bytes())})
            else:
                replies.append({"err": reply.err.payload.to_bytes().decode()})
    out = {"replies": replies, "seconds": time.monotonic() - started}
    session.close()
    return out


def connect(args):
    try:
        session = zenoh.open(config(args))
    except Exception as e:  # noqa: BLE001 - the refusal is what the test wants to see
        return {"connected": False, "error": str(e)}
    value, err, _ = get_one(session, f"tactus/{args.host}/{args.instance}/status", timeout=2.0)
    session.close()
    return {"connected": True, "status": value is not None, "error": err}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("command", choices=["read", "request", "connect"])
    p.add_argument("--endpoint", required=True)
    p.add_argument("--ca", required=True)
    p.add_argument("--cert", required=True)
    p.add_argument("--key", required=True)
    p.add_argument("--host", required=True)
    p.add_argument("--instance", required=True)
    p.add_argument("--domain", type=int, default=0)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--linger", type=float, default=1.0, help="after --seconds, s to let recovery finish")
    p.add_argument("--stall-after", type=float, default=0.0, help="the trace callback stalls once, after s")
    p.add_argument("--stall-for", type=float, default=0.0, help="... for s (0: never)")
    p.add_argument("--key-peer")
    p.add_argument("--payload", default="{}")
    p.add_argument("--timeout", type=float, default=3.0)
    p.add_argument("--repeat", type=int, default=1)
    args = p.parse_args()
    out = {"read": read, "request": request, "connect": connect}[args.command](args)
    json.dump(out, sys.stdout, default=str)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
