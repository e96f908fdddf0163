"""Peak memory of a long ``rrr-drake simulate`` run: the log is streamed, so it stays bounded.

Writes the 4-RRR's rest-to-rest quintic (the ``preload`` preset) lengthened to ``--duration``
seconds as a trajectory CSV, runs ``rrr-drake simulate`` on it in a child process at
``--time-step`` (computed-torque, power allocation with the paper's preload, joint-reaction
check on: every per-step measurement), and prints the child's peak resident set size
(``ru_maxrss``), its wall time and the rows written. Not a test: nothing is asserted; the
figure to compare with is 300 MB for 120 s at h = 1e-3 s.

    python benchmarks/bench_simulation_memory.py [--duration 120] [--time-step 1e-3]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rrr_drake.bench import machine_info, versions
from rrr_drake.description.trajectory import preset, trajectory_to_csv

#: Samples of the trajectory CSV per second of motion (the run interpolates between them).
SAMPLES_PER_SECOND = 100
#: The figure to compare with, MB.
TARGET_MB = 300.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0, help="seconds of motion")
    ap.add_argument("--time-step", type=float, default=1e-3, help="plant time step, s")
    ap.add_argument("--controller", default="computed-torque")
    args = ap.parse_args()
    n = int(args.duration * SAMPLES_PER_SECOND) + 1
    traj = preset("preload", duration=args.duration, n_samples=n)
    with tempfile.TemporaryDirectory() as tmp:
        src, out = Path(tmp) / "long.csv", Path(tmp) / "run.csv"
        src.write_text(trajectory_to_csv(traj))
        cmd = [sys.executable, "-m", "rrr_drake", "simulate", "-t", str(src),
               "--allocation", "power", "--controller", args.controller,
               "--time-step", f"{args.time_step:g}", "--out", str(out)]  # fmt: skip
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
        wall = time.perf_counter() - t0
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
        rows = sum(1 for _ in out.open()) - 1 if out.exists() else 0
        size_mb = out.stat().st_size / 2**20 if out.exists() else 0.0
    m, v = machine_info(), versions()
    print(f"simulate {args.duration:g} s at h = {args.time_step:g} s ({args.controller}, power "
          f"allocation): exit {p.returncode}, {rows} rows ({size_mb:.1f} MB of CSV) in "
          f"{wall:.1f} s")  # fmt: skip
    print(f"peak RSS {peak_mb:.1f} MB (compare {TARGET_MB:g} MB)")
    print(f"machine: {m['cpu']}, {m['cores']} cores; Python {v['python']}, drake {v['drake']}")
    if p.returncode != 0:
        print(p.stderr.strip(), file=sys.stderr)
    return p.returncode


if __name__ == "__main__":
    sys.exit(main())
