"""Designs per second of ``rrr-drake sweep`` on a local Dask cluster.

Two cases, each one run (wall clock from the spec to the merged results, including the start
and stop of the local cluster):

* ``screw``: 1000 Sobol designs of the 4-RRR (link lengths, platform mass, base and platform
  radii) x the ``paper`` trajectory, screw metrics and workspace maps, no simulation; the
  target is under a minute on 2 cores;
* ``simulate``: 16 designs x ``paper`` with ``simulate = true`` (a computed-torque Drake run
  per design at the default time step), on 2 workers.

Not a test: nothing is asserted; the figures depend on what else the machine runs.

    python benchmarks/bench_sweep.py [--case screw simulate] [--designs 1000] [--workers 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from rrr_drake.bench import machine_info, sweep_spec, versions
from rrr_drake.sweep import run_sweep

TARGET_S = 60.0  # 1000 designs x paper, screw metrics, 2 cores


def run_case(samples: int, simulate: bool, workers: int) -> tuple[float, int]:
    spec = sweep_spec(samples, simulate=simulate)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_sweep(spec, Path(tmp) / "out", workers=workers)
        wall = time.perf_counter() - t0
    return wall, res.computed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", nargs="+", choices=("screw", "simulate"), default=["screw"])
    ap.add_argument("--designs", type=int, default=1000, help="designs of the screw case")
    ap.add_argument("--sim-designs", type=int, default=16, help="designs of the simulate case")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    info, ver = machine_info(), versions()
    print(f"machine: {info['cpu']}, {info['cores']} cores; python {ver['python']}, "
          f"drake {ver['drake']}")  # fmt: skip
    for case in args.case:
        sim = case == "simulate"
        n = args.sim_designs if sim else args.designs
        wall, computed = run_case(n, sim, args.workers)
        extra = "" if sim else f" (target < {TARGET_S:g} s for 1000)"
        print(
            f"{case}: {computed} designs x paper on {args.workers} workers: {wall:.1f} s, "
            f"{computed / wall:.1f} designs/s{extra}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
