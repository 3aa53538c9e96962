"""Draw the paper's circle on the table pressing 5 N and save the telemetry.

Writes one row per telemetry sample (``--out``: ``.csv``, or ``.parquet`` with pandas and
pyarrow installed):

    python python/examples/record_circle.py --instance lab --duration 15 --out circle.csv
"""

from __future__ import annotations

import argparse
import csv
import sys

from tactus import NoDaemon, Rejected, Tactus
from tactus.client import _rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--instance", default="default")
    p.add_argument("--duration", type=float, default=15.0, help="s to record")
    p.add_argument("--force", type=float, default=5.0, help="N")
    p.add_argument("--out", default="circle.csv")
    a = p.parse_args(argv)
    try:
        arm = Tactus(a.instance)
        arm.move_circle([0.56, -0.168, 0.0458], radius=0.1, omega=0.5, force=a.force, normal=[0, 0, 1])
        samples = arm.record(a.duration)
        arm.stop()
    except (NoDaemon, Rejected) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if a.out.endswith(".parquet"):
        from tactus import to_pandas

        to_pandas(samples).to_parquet(a.out)
    else:
        cols = _rows(samples)
        with open(a.out, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols.keys())
            w.writerows(zip(*cols.values()))
    print(f"wrote {len(samples)} samples to {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
