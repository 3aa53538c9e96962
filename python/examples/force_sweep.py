"""Press 2, 4, 6 and 8 N in turn where the tool is, and tabulate how well each settled.

For each force: send it (ramped over 0.5 s), wait ``--settle`` s, then record ``--window``
s of telemetry and report the largest force error (measured and, from a simulator, true)
and the mean ‖τ‖. Run against a daemon that is pressing or can press:

    python python/examples/force_sweep.py --instance lab
"""

from __future__ import annotations

import argparse
import sys
import time

from tactus import NoDaemon, Rejected, Tactus


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--instance", default="default")
    p.add_argument("--target", default="0.56,-0.068,0.0458", help="x,y,z of the point on the surface, m")
    p.add_argument("--normal", default="0,0,1", help="surface normal into free space")
    p.add_argument("--forces", default="2,4,6,8", help="forces to press, N")
    p.add_argument("--settle", type=float, default=2.0, help="s to wait after each change")
    p.add_argument("--window", type=float, default=1.0, help="s of telemetry each row is taken from")
    a = p.parse_args(argv)
    target = [float(x) for x in a.target.split(",")]
    normal = [float(x) for x in a.normal.split(",")]
    forces = [float(x) for x in a.forces.split(",")]
    try:
        arm = Tactus(a.instance)
        arm.move_point(target, force=forces[0], normal=normal)
        print(f"{'force N':>8} {'max |err| N':>12} {'max |true err| N':>17} {'mean ‖τ‖ N·m':>13} {'samples':>8}")
        for f in forces:
            arm.force(f, ramp=0.5)
            time.sleep(a.settle)
            window = arm.record(a.window)
            err = max(abs(s.force_err_n) for s in window)
            true_err = max(abs(s.true_force_n - f) for s in window)
            tau = sum(s.tau_norm for s in window) / len(window)
            print(f"{f:8.1f} {err:12.3f} {true_err:17.3f} {tau:13.3f} {len(window):8d}")
        arm.stop()
    except (NoDaemon, Rejected) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
