"""Per-sample time of the Drake inverse-dynamics reference (target: under 200 us per sample).

Usage: ``python benchmarks/bench_drake_reference.py [--repeats R]``. Prints, per mechanism and
trajectory length, the best of R runs of ``DrakeReference.solve_trajectory`` (the plant and its
context built once, outside the timing) and the split between its three per-sample passes.
"""

from __future__ import annotations

import argparse
import os
import time

from rrr_drake.bench import machine_info
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import preset
from rrr_drake.reference.drake_reference import DrakeReference


def best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"machine: {machine_info()['cpu']}, {os.cpu_count()} cores")
    print(f"{'mechanism':<10} {'trajectory':<10} {'N':>6} {'us/sample':>10} {'kinematics':>11}")
    for name in ("4rrr", "3rrr"):
        ref = DrakeReference(load_mechanism(name))
        for traj_name, n in (("paper", 401), ("circle", 4001)):
            traj = preset(traj_name, n_samples=n)
            ref.solve_trajectory(traj)  # warm up
            total = best(lambda ref=ref, traj=traj: ref.solve_trajectory(traj), args.repeats)
            q = ref.positions(traj.x)
            kin = best(lambda ref=ref, q=q: ref._kinematics(q, None), args.repeats)
            print(
                f"{name:<10} {traj_name:<10} {n:>6} {1e6 * total / n:>10.1f} {1e6 * kin / n:>11.1f}"
            )
    print("target: 200 us/sample; 'kinematics' = positions, loop check and Jacobians")


if __name__ == "__main__":
    main()
