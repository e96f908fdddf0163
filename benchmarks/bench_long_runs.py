"""Peak memory of ``rrr-drake id`` and ``allocate`` on a long trajectory: both run in blocks,
so the peak stays bounded in the length.

Writes the ``preload`` move at ``--dt`` (``rrr-drake trajectory preload --dt 6e-6``: 1,000,001
rows, 96 MB of CSV), then runs each command of ``--commands`` on it in its own child process
and prints the child's peak resident set size (``ru_maxrss``, read per child through
``os.wait4``) and wall time. Not a test: nothing is asserted; the figure to compare with is
600 MB for 1e6 rows. The MathematicalProgram costs about 1 ms per sample on a 2-vCPU machine
(``rrr-drake bench``), so ``allocate-mp`` on 1e6 rows runs for a quarter of an hour: give it a
coarser ``--dt`` (its blocks are as large as the closed form's, so its peak does not grow with
the length either).

    python benchmarks/bench_long_runs.py [--dt 6e-6] [--commands id,id-drake,allocate-cf]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rrr_drake.bench import machine_info, versions

#: The figure to compare with, MB (for 1e6 rows).
TARGET_MB = 600.0

#: What each name of --commands runs, after ``rrr-drake`` (TRAJ and OUT filled in).
COMMANDS = {
    "id": ["id", "-t", "TRAJ", "-o", "OUT"],
    "id-drake": ["id", "-t", "TRAJ", "--formulation", "drake", "-o", "OUT"],
    "allocate-cf": [
        "allocate",
        "-t",
        "TRAJ",
        "--method",
        "power",
        "--backend",
        "closed-form",
        "-o",
        "OUT",
    ],  # fmt: skip
    "allocate-mp": ["allocate", "-t", "TRAJ", "--method", "power", "-o", "OUT"],
}


def _peak_of(cmd: list[str]) -> tuple[int, float, float]:
    """Run ``cmd``; its exit status, peak RSS (MB) and wall time (s)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode() if proc.stderr else ""
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        print(err.strip(), file=sys.stderr)
    return proc.returncode, usage.ru_maxrss / 1024.0, wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=6e-6, help="sample spacing of the move, s")
    ap.add_argument("--commands", default="id,allocate-cf", help=", ".join(COMMANDS))
    args = ap.parse_args()
    names = args.commands.split(",")
    unknown = [c for c in names if c not in COMMANDS]
    if unknown:
        ap.error(f"unknown command {unknown[0]!r} (choose from {', '.join(COMMANDS)})")
    rrr = [sys.executable, "-m", "rrr_drake"]
    status = 0
    with tempfile.TemporaryDirectory() as tmp:
        traj, out = Path(tmp) / "long.csv", Path(tmp) / "out.csv"
        subprocess.run([*rrr, "trajectory", "preload", "--dt", f"{args.dt:g}", "--out",
                        str(traj)], check=True, capture_output=True)  # fmt: skip
        rows = sum(1 for _ in traj.open()) - 1
        print(f"preload at dt = {args.dt:g} s: {rows} rows ({traj.stat().st_size / 2**20:.0f} MB)")
        for name in names:
            argv = [str(traj) if a == "TRAJ" else str(out) if a == "OUT" else a
                    for a in COMMANDS[name]]  # fmt: skip
            rc, peak, wall = _peak_of([*rrr, *argv])
            status = status or rc
            print(f"  {name:<12} exit {rc}, peak RSS {peak:7.1f} MB, {wall:7.1f} s "
                  f"(compare {TARGET_MB:g} MB for 1e6 rows)")  # fmt: skip
    m, v = machine_info(), versions()
    print(f"machine: {m['cpu']}, {m['cores']} cores; Python {v['python']}, drake {v['drake']}")
    return status


if __name__ == "__main__":
    sys.exit(main())
