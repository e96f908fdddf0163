"""Designs per second of a design sweep that retimes every design (``retime = true``).

1000 Sobol designs of the 4-RRR (the screw sweep of ``bench_sweep.py``: link lengths, platform
mass, base and platform radii) x the ``paper`` path, each with its screw metrics, workspace
maps and the two minimum times ``cycle_time`` (any torques in the limits) and
``cycle_time_preload`` (one held sign pattern), on a local Dask cluster; wall clock from the
spec to the merged results. The target is under 5 minutes on 2 workers. It also prints the
CPU time per design of the same rows computed in this process (64 designs, with and without
the retiming), which does not depend on what else the machine runs.

Not a test: nothing is asserted; the figures depend on what else the machine runs.

    python benchmarks/bench_retime.py [--designs 1000] [--workers 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from rrr_drake.bench import SWEEP_SPEC, machine_info, versions
from rrr_drake.sweep import parse_spec, run_sweep, sweep_rows

TARGET_S = 300.0  # 1000 designs x paper, retimed, 2 workers
CPU_DESIGNS = 64


def _spec(designs: int, *, retime: bool):
    text = SWEEP_SPEC.format(samples=designs, simulate="false")
    if retime:
        text = text.replace("simulate = false", "simulate = false\nretime = true", 1)
    return parse_spec(text, source="bench retime sweep")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    info, ver = machine_info(), versions()
    print(f"machine: {info['cpu']}, {info['cores']} cores; python {ver['python']}, "
          f"drake {ver['drake']}")  # fmt: skip
    spec = _spec(args.designs, retime=True)
    for retime in (False, True):
        c0 = time.process_time()
        sweep_rows(_spec(CPU_DESIGNS, retime=retime))
        cpu = (time.process_time() - c0) / CPU_DESIGNS
        print(f"in-process CPU time per design, {'with' if retime else 'without'} retime: "
              f"{1e3 * cpu:.1f} ms")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_sweep(spec, Path(tmp) / "out", workers=args.workers)
        wall = time.perf_counter() - t0
        import pyarrow.parquet as pq

        table = pq.read_table(Path(tmp) / "out" / "results.parquet")
    T = table.column("cycle_time").to_numpy(zero_copy_only=False)
    Tp = table.column("cycle_time_preload").to_numpy(zero_copy_only=False)
    print(
        f"retime sweep: {res.computed} designs x paper on {args.workers} workers: {wall:.1f} s, "
        f"{res.computed / wall:.2f} designs/s (target < {TARGET_S:g} s for 1000)"
    )
    price = 100 * (Tp / T - 1)
    print(
        f"  cycle_time {1e3 * np.nanmin(T):.2f} .. {1e3 * np.nanmax(T):.2f} ms, "
        f"held-pattern price {np.nanmin(price):.1f} .. {np.nanmax(price):.1f} % "
        f"({int(np.isnan(Tp).sum())} designs with no held pattern)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
