"""Samples per second of the batched screw-theory inverse dynamics of the 4-RRR.

Prints one row per batch size N: ``inverse_dynamics`` with and without cond(J), the min-norm
torques alone, and the full ``rrr-drake id`` pipeline (inverse dynamics with cond(J) and the
min-norm torques). Each figure is the best of several runs (wall clock, one process), so it
measures the code, not a busy machine. The project targets >= 1e6 samples/s for the inverse
dynamics on 2 cores. Not a test: nothing is asserted.

The process is warmed up by one call at the largest N first, as in a long sweep: glibc's
malloc raises its mmap threshold only after it has freed a large block, and until then every
output array of a call is mapped and page-faulted afresh, which makes small-N calls in a fresh
process up to 3x slower (``--cold`` skips the warm-up to show it).

    python benchmarks/bench_id.py [--mechanism 4rrr] [--sizes 1000 10000 100000]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from rrr_drake.bench import machine_info
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.dynamics.kinematics import BLOCK
from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques

TARGET = 1.0e6  # samples/s, the project target for the batched kernel


def best_time(fn, *, repeats: int = 7, min_total: float = 0.3) -> float:
    """Best wall time of ``fn()`` over at least ``repeats`` runs and ``min_total`` seconds."""
    best, total, k = np.inf, 0.0, 0
    while k < repeats or (total < min_total and k < 200):
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        best, total, k = min(best, dt), total + dt, k + 1
    return best


def samples(n: int, seed: int = 0):
    """N reachable, well-conditioned states of the presets (|x|, |y| <= 40 mm, |phi| <= 0.2)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 3)) * [0.04, 0.04, 0.2]
    xi = rng.normal(size=(n, 3)) * [0.5, 0.5, 2.0]
    xi_dot = rng.normal(size=(n, 3)) * [50.0, 50.0, 200.0]
    return x, xi, xi_dot


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mechanism", default="4rrr")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000, 10_000, 100_000])
    ap.add_argument("--cold", action="store_true", help="no warm-up call (see the docstring)")
    args = ap.parse_args(argv)
    mech = load_mechanism(args.mechanism)
    if not args.cold:
        inverse_dynamics(mech, *samples(max(args.sizes)), continuous=False)
    print(
        f"machine: {machine_info()['cpu']}, {os.cpu_count()} cores; numpy {np.__version__}, "
        f"Python {platform.python_version()}"
    )
    print(
        f"mechanism {mech.name} ({mech.n} chains), block {BLOCK} samples, best-of wall time, "
        + ("cold process" if args.cold else "after one warm-up call")
    )
    print(f"samples/s (target >= {TARGET:.0e} for the inverse dynamics):")
    head = ("N", "id", "id no cond", "tau only", "id + tau")
    print(f"{head[0]:>8} {head[1]:>12} {head[2]:>12} {head[3]:>12} {head[4]:>12}")
    for n in args.sizes:
        x, xi, xi_dot = samples(n)

        def id_cond(x=x, xi=xi, xi_dot=xi_dot):
            return inverse_dynamics(mech, x, xi, xi_dot, continuous=False)

        def id_fast(x=x, xi=xi, xi_dot=xi_dot):
            return inverse_dynamics(mech, x, xi, xi_dot, continuous=False, with_cond=False)

        dyn = id_cond()
        J, b = dyn.J, dyn.b

        def pipeline(x=x, xi=xi, xi_dot=xi_dot):
            d = inverse_dynamics(mech, x, xi, xi_dot, continuous=False)
            return min_norm_torques(d.J, d.b)

        rates = [
            n / best_time(f)
            for f in (id_cond, id_fast, lambda J=J, b=b: min_norm_torques(J, b), pipeline)
        ]
        print(f"{n:>8} " + " ".join(f"{r:>12.3g}" for r in rates))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
