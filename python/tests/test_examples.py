"""The examples run through real processes."""

import csv
import subprocess
import sys

from conftest import REPO

EXAMPLES = REPO / "python" / "examples"


def run(script, *args):
    return subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=REPO, capture_output=True,
                          text=True, timeout=120)


def test_force_sweep_prints_a_settled_row_per_force(iiwa):
    from tactus import Tactus

    iiwa.wait_connected(Tactus(iiwa.instance))
    out = run("force_sweep.py", "--instance", iiwa.instance, "--settle", "2.5", "--window", "0.5")
    assert out.returncode == 0, out.stderr
    print(out.stdout)
    rows = [line.split() for line in out.stdout.splitlines()[1:] if line.strip()]
    assert [float(r[0]) for r in rows] == [2.0, 4.0, 6.0, 8.0], out.stdout
    for r in rows:
        force, err, true_err, tau, samples = float(r[0]), float(r[1]), float(r[2]), float(r[3]), int(r[4])
        assert err < 1.0 and true_err < 1.0, f"{force} N did not settle within 1 N: {r}"
        assert tau > 0.0 and samples >= 15
    # More force on the table needs more joint torque.
    taus = [float(r[3]) for r in rows]
    assert taus == sorted(taus), taus


def test_record_circle_writes_the_run_to_csv(iiwa, tmp_path):
    from tactus import Tactus

    iiwa.wait_connected(Tactus(iiwa.instance))
    path = tmp_path / "circle.csv"
    out = run("record_circle.py", "--instance", iiwa.instance, "--duration", "3", "--out", str(path))
    assert out.returncode == 0, out.stderr
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 100, len(rows)  # 50 Hz for 3 s
    assert {"time_s", "force_n", "tcp_x", "q6"} <= set(rows[0])
    xs = [float(r["tcp_x"]) for r in rows]
    assert max(xs) - min(xs) > 0.02, "the tool moved along the circle"
