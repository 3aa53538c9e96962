"""Read a cell's every tick from another host, through its tactus-bridge, losing none.

The bridge publishes the trace (and the orders) with zenoh-ext's advanced publisher: every
sample numbered, the last ``[bridge] recovery_ticks`` kept. An advanced subscriber with
recovery asks the bridge again for a tick the network dropped and delivers it in order; a
tick it asks for too late (the reader stopped for longer than the bridge keeps ticks) is
reported to its miss listener, never skipped in silence. Needs ``eclipse-zenoh`` 1.10 (PyPI)
and a zenoh config that reaches the cell's router (mTLS: see docs/src/many-hosts.md, "Many robots, many
hosts"):

    python python/examples/remote_trace.py --zenoh-config room.json5 --host cell1 --instance lab

prints one line per tick (seq, the normal force in N) and one per miss. ``tests/bridge/control_room.py`` reads
the trace, the orders and the telemetry with this very class.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import zenoh
import zenoh.ext


class Stream:
    """One of the bridge's streams, a callback per sample, through zenoh-ext's advanced
    subscriber. With ``recover``, a sample missed on the way is asked for again from the
    bridge's cache (by the publisher's sequence number, helped by its heartbeat) and
    delivered in order; what the cache no longer holds is reported to ``on_miss`` (the
    publisher and how many), never skipped in silence. Without (the telemetry: drop, newest
    wins), a dropped sample is only counted. ``stall`` = (after s, for s): the callback
    blocks once, as a reader that stops reading does (the test's way to make it miss).
    """

    def __init__(self, session, key, recover, on_sample=None, keep=None, stall=None):
        # (arrival ns, what `keep` takes of the sample's JSON: by default all of it; a long
        # read at 1 kHz keeps a few numbers, or the interpreter's collector pauses the
        # callback for as long as it takes to walk 60,000 parsed ticks.)
        self.received = []
        self.keep = keep or (lambda value: value)
        self.encoding = None
        self.reported_missed = 0
        self.miss_events = []
        self.started = time.monotonic()
        self.stall = stall
        self.user_callback = on_sample
        recovery = zenoh.ext.RecoveryConfig(heartbeat=True) if recover else None
        self.sub = zenoh.ext.declare_advanced_subscriber(session, key, self.on_sample, recovery=recovery)
        self.listener = self.sub.sample_miss_listener(self.on_miss)

    def on_sample(self, sample):
        arrived = time.time_ns()
        value = json.loads(sample.payload.to_bytes())
        self.received.append((arrived, self.keep(value)))
        self.encoding = str(sample.encoding)
        if self.user_callback is not None:
            self.user_callback(value)
        if self.stall and time.monotonic() - self.started > self.stall[0]:
            time.sleep(self.stall[1])
            self.stall = None

    def on_miss(self, miss):
        # Which ones: the numbers between the last sample delivered and the next.
        self.reported_missed += miss.nb
        self.miss_events.append({"after": len(self.received), "nb": miss.nb})
        print(f"missed {miss.nb} samples after the {len(self.received)}th", file=sys.stderr, flush=True)

    def close(self):
        self.listener.undeclare()
        self.sub.undeclare()

    def rate_hz(self):
        """Samples a second over the span they arrived in."""
        if len(self.received) < 2:
            return 0.0
        return (len(self.received) - 1) / ((self.received[-1][0] - self.received[0][0]) / 1e9)

    def gaps(self, field):
        """Numbers of ``field`` between the first and the last received that never came, those
        received after a later one (out of order) or twice, and the misses reported."""
        seqs = [v[field] for _, v in self.received]
        if not seqs:
            return {"count": 0, "missing": None, "missing_at": [], "out_of_order": 0, "duplicates": 0,
                    "reported_missed": self.reported_missed, "miss_events": self.miss_events[:20]}
        missing = sorted(set(range(min(seqs), max(seqs) + 1)) - set(seqs))
        return {
            "count": len(seqs),
            "first": min(seqs),
            "last": max(seqs),
            "missing": len(missing),
            "missing_at": missing[:20],
            "missing_span": [missing[0], missing[-1]] if missing else None,
            "out_of_order": sum(1 for a, b in zip(seqs, seqs[1:]) if b < a),
            "duplicates": len(seqs) - len(set(seqs)),
            "reported_missed": self.reported_missed,
            "miss_events": self.miss_events[:20],
        }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--zenoh-config", help="zenoh's json5 config (default: zenoh's defaults)")
    p.add_argument("--host", required=True, help="the bridge's [bridge] host")
    p.add_argument("--instance", required=True)
    p.add_argument("--seconds", type=float, default=10.0)
    a = p.parse_args(argv)
    conf = zenoh.Config.from_file(a.zenoh_config) if a.zenoh_config else zenoh.Config()
    with zenoh.open(conf) as session:
        trace = Stream(
            session,
            f"tactus/{a.host}/{a.instance}/trace",
            recover=True,
            on_sample=lambda t: print(t["seq"], t["force_n"]),
        )
        time.sleep(a.seconds)
        trace.close()
        print(json.dumps(trace.gaps("seq")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
