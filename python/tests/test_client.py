"""The client against real tactus-sim and tactusd processes."""

import json
import math
import signal
import subprocess
import time

import pytest

from conftest import BIN, REPO, instance_name
from tactus import NoDaemon, Rejected, Tactus, ticks_to_pandas, to_numpy, to_pandas

TABLE_POINT = [0.56, -0.068, 0.0458]
UP = [0.0, 0.0, 1.0]


def settle(arm, pred, timeout=10.0):
    end = time.monotonic() + timeout
    last = None
    for s in arm.stream(timeout=2.0):
        last = s
        if pred(s):
            return s
        if time.monotonic() > end:
            break
    raise AssertionError(f"not reached within {timeout} s; last status {last}")


def test_every_call_is_accepted_and_the_arm_presses_where_it_was_sent(iiwa):
    arm = Tactus(iiwa.instance)
    iiwa.wait_connected(arm)
    s = arm.move_point(TABLE_POINT, force=5.0, normal=UP)
    assert s.accepted >= 1
    pressed = settle(arm, lambda s: s.mode == "running" and s.phase == "contact" and abs(s.force_n - 5.0) < 0.5)
    # The simulator's true force, not only the sensor's.
    assert abs(pressed.true_force_n - 5.0) < 1.0, pressed
    arm.force(8.0, ramp=0.5)
    settle(arm, lambda s: abs(s.force_n - 8.0) < 0.5 and s.target["force_n"] == pytest.approx(8.0))
    assert arm.hold().mode in ("running", "holding")
    settle(arm, lambda s: s.mode == "holding", timeout=3.0)
    arm.move_line([0.58, -0.068, 0.0458], duration=1.0)
    arm.move_circle([0.56, -0.168, 0.0458], radius=0.1, omega=0.5)
    settle(arm, lambda s: s.mode == "running" and s.pos_err_m < 5e-3, timeout=5.0)
    arm.move_arc([0.56, -0.068, 0.0], radius=0.05, start=0.0, end=0.1, duration=1.0, force=2.0, normal=UP)
    stopped = arm.stop()
    assert stopped.accepted >= 7
    settle(arm, lambda s: s.mode == "idle", timeout=3.0)


def test_rejections_carry_the_daemons_reason_and_hostile_values_move_nothing(iiwa):
    arm = Tactus(iiwa.instance)
    iiwa.wait_connected(arm)
    before = arm.status()
    with pytest.raises(Rejected, match="send a move first") as e:
        arm.force(3.0)
    assert e.value.status.mode == "idle"
    # Refused before sending: nothing reaches the daemon.
    for call, error in [
        (lambda: arm.move_point([math.nan, 0.0, 0.0], force=1.0, normal=UP), ValueError),
        (lambda: arm.move_point([0.5, 0.0, 0.1, 0.2], force=1.0, normal=UP), ValueError),
        # The iiwa's task is spatial: a missing z is never guessed.
        (lambda: arm.move_point([0.56, -0.068], force=1.0, normal=UP), ValueError),
        (lambda: arm.move_point(TABLE_POINT, force=1.0, normal=[0.0, 1.0]), ValueError),
        (lambda: arm.move_point("0.5,0,0.1", force=1.0, normal=UP), TypeError),
        (lambda: arm.move_point([0.5, "x", 0.1], force=1.0, normal=UP), TypeError),
        (lambda: arm.move_circle([0.5, 0.0, 0.05], radius=math.inf, omega=1.0, force=1.0, normal=UP), ValueError),
        (lambda: arm.force("8"), TypeError),
        (lambda: arm.move_arc([0.5, 0.0], 0.1, 0.0, 1.0, 1.0, inside="yes", force=1.0, normal=UP), TypeError),
    ]:
        with pytest.raises(error):
            call()
    # Refused by the daemon, with its reason.
    for call, reason in [
        (lambda: arm.move_point(TABLE_POINT, force=-3.0, normal=UP), "must not pull"),
        (lambda: arm.move_circle([0.5, 0.0, 0.05], radius=-0.1, omega=1.0, force=1.0, normal=UP), "radius"),
        (lambda: arm.move_point(TABLE_POINT, force=1.0, normal=[0.0, 0.0, 0.0]), "normal"),
        (lambda: arm.move_point([1e9, 0.0, 0.0], force=1.0, normal=UP),
         r"target \(1e9, 0, 0\) is 1e9 m from the shoulder; iiwa7 reaches 1.121 m"),
    ]:
        with pytest.raises(Rejected, match=reason):
            call()
    after = arm.status()
    assert after.rejected == before.rejected + 5, after
    assert after.accepted == before.accepted  # status requests are not counted
    assert after.mode == "idle"
    assert max(abs(a - b) for a, b in zip(after.q, before.q)) < 1e-9, "the arm did not move"


def test_no_daemon_is_reported_at_once():
    arm = Tactus(instance_name("nobody"))
    start = time.monotonic()
    with pytest.raises(NoDaemon, match="no tactusd serves instance"):
        arm.status()
    assert time.monotonic() - start < 1.0  # the CLI's bound; the timeout would be 2 s


def test_status_has_the_fields_and_values_of_the_cli(planar):
    arm = Tactus(planar.instance)
    planar.wait_connected(arm)
    cli = json.loads(
        subprocess.run(
            [str(BIN / "tactus"), "--instance", planar.instance, "status", "--json"],
            cwd=REPO, capture_output=True, check=True, text=True,
        ).stdout
    )
    py = arm.status().as_dict()

    def shape(v):
        return {k: shape(x) for k, x in v.items()} if isinstance(v, dict) else type(v).__name__

    def keys(v):
        return {k: keys(x) for k, x in v.items()} if isinstance(v, dict) else None

    assert keys(py) == keys(cli)
    for k in ["mode", "fault", "phase", "generation", "config_generation", "rt_allocations", "link"]:
        assert py[k] == cli[k], k
    assert len(py["q"]) == len(cli["q"]) == 4
    assert max(abs(a - b) for a, b in zip(py["q"], cli["q"])) < 1e-6  # idle: the arm is still
    assert shape(py["target"]) == {"position": "list", "force_n": "float", "normal": "list"}
    assert py["link"] == {"kind": "simulator", "session": None, "quality": None}  # tactus-sim: no robot link


def test_the_stream_survives_a_daemon_restart_and_records_into_numpy_and_pandas(planar):
    arm = Tactus(planar.instance)
    planar.wait_connected(arm)
    it = arm.stream(timeout=10.0)
    first = [next(it) for _ in range(10)]
    assert all(b.seq >= a.seq for a, b in zip(first, first[1:]))
    planar.daemon.stop(signal.SIGTERM)
    planar.daemon = planar.start_daemon()
    # The restarted daemon's samples arrive on the same stream: its seq counts anew.
    old_seq = first[-1].seq
    after = None
    for s in it:
        if s.seq < old_seq:
            after = s
            break
    assert after is not None and after.state_seq > 0
    window = arm.record(0.5)
    assert len(window) >= 10  # 50 Hz
    cols = to_numpy(window)
    assert cols["time_s"].shape == (len(window),) and "q3" in cols and "tcp_y" in cols
    pd = pytest.importorskip("pandas")
    frame = to_pandas(window)
    assert isinstance(frame, pd.DataFrame) and len(frame) == len(window)
    assert list(frame["seq"]) == [s.seq for s in window]


def test_a_python_client_polling_at_100_hz_and_streaming_adds_no_miss(planar):
    import threading

    arm = Tactus(planar.instance)
    planar.wait_connected(arm)
    arm.move_line([0.3, 0.0], duration=20.0, force=1.0, normal=[0.0, 1.0])

    def counters():
        s = arm.status()
        return s.misses, s.rt_wake_stalls, s.state_seq

    def window(seconds):
        m0, w0, q0 = counters()
        time.sleep(seconds)
        m1, w1, q1 = counters()
        return m1 - m0, w1 - w0, q1 - q0

    quiet = window(4.0)
    stop = threading.Event()
    got = []

    def streaming():
        for s in Tactus(planar.instance).stream(timeout=5.0):
            got.append(s)
            if stop.is_set():
                return

    def polling():
        poller = Tactus(planar.instance)
        while not stop.is_set():
            poller.status()
            time.sleep(0.01)

    threads = [threading.Thread(target=streaming), threading.Thread(target=polling)]
    for t in threads:
        t.start()
    busy = window(4.0)
    stop.set()
    for t in threads:
        t.join(timeout=10)
    print(f"quiet: misses {quiet[0]}, daemon stalls {quiet[1]}, states {quiet[2]}; "
          f"with the client: misses {busy[0]}, daemon stalls {busy[1]}, states {busy[2]}, {len(got)} samples")
    assert busy[2] > 3000 and len(got) >= 150  # 1 kHz states, 50 Hz telemetry
    # Every miss while the client ran is explained by a stall of the host, as in a soak,
    # or by the rate the run missed at without the client (twice it, or 2 in 1000 where it
    # missed nothing: a noisy VM missed 1 of 4000 with the client and 0 without it, no
    # stall counted, and ran clean the next time), as the live view's test judges it.
    noise = max(2.0 * quiet[0] / max(quiet[2], 1), 2e-3) * busy[2]
    assert busy[0] <= busy[1] + noise, (quiet, busy)


def test_every_tick_reaches_python_in_order_and_into_pandas(planar):
    arm = Tactus(planar.instance)
    planar.wait_connected(arm)
    arm.move_point([0.3, 0.0, 0.0], force=5.0, normal=[0.0, 1.0, 0.0], surface_margin=0.005)
    before = arm.status()
    ticks = list(arm.ticks(duration=1.0))
    after = arm.status()
    # Numbered without a gap: none lost between tactus-rt and Python.
    assert all(b.seq == a.seq + 1 for a, b in zip(ticks, ticks[1:]))
    # They are the daemon's own: within what it made meanwhile, none dropped.
    assert before.seq <= ticks[0].seq and ticks[-1].seq <= after.seq
    # And most of what it made: the two status calls bracket the second of ticks (plus the
    # subscription's set-up and the calls themselves). Judged against the daemon's own
    # count, not against 1,000 a second: a host that stalls the plant (this VM's, some
    # hours: 884 ticks in a second once) makes fewer, and none of them is lost.
    made = after.seq - before.seq
    assert made >= 500, f"the stack at 1 kHz made {made} ticks in about a second"
    assert len(ticks) >= 0.8 * made, (len(ticks), made)
    assert after.trace_dropped == 0
    t = ticks[-1]
    assert t.mode == "running" and len(t.q) == 4 and len(t.omega) == 4 and t.target_force_n == 5.0
    assert t.true_force_n is not None and t.compute_us > 0.0
    pd = pytest.importorskip("pandas")
    frame = ticks_to_pandas(ticks)
    assert isinstance(frame, pd.DataFrame) and len(frame) == len(ticks)
    assert list(frame["seq"]) == [x.seq for x in ticks] and "q3" in frame and "tcp_y" in frame
