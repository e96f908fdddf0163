"""Time the 16-pattern torque allocation: MathematicalProgram (reused) against the closed form.

Usage::

    python benchmarks/bench_allocation.py [--n-mp 601] [--n-cf 100000] [--repeats 3]

The case is the paper's power-optimal allocation (method ``power``, preload mu >= 0.2 N m,
tau_min = 0, tau_max = 20 N m) of the 4-RRR on the ``preload`` trajectory: 16 sign patterns
per sample. ``mp`` solves every (sample, pattern) with one MathematicalProgram built once and
updated in place, with Clarabel; ``closed-form`` does all samples and patterns at once in numpy
(the trajectory tiled to N samples). Times are the whole :func:`allocate` call (choice of
pattern, labels and, for ``mp``, the closed-form certificate included) per sample; best and
median of ``repeats`` runs. Other processes on the machine inflate the figures: the load
average is printed with them. The certificate's raw figures (torque and cost gaps between the
solver's answer and the closed form, feasibility disagreements) are printed too.

:func:`measure` returns the numbers as a dict (for ``rrr-drake bench``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from rrr_drake.allocation import SOLVER_NAME, allocate
from rrr_drake.bench import machine_info
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import load_trajectory
from rrr_drake.dynamics.screw import inverse_dynamics

#: The target for the 16-pattern MathematicalProgram allocation, us per sample.
MP_TARGET_US = 1000.0


def _case(n: int):
    mech = load_mechanism("4rrr")
    traj = load_trajectory("preload")
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    reps = -(-n // traj.n_samples)
    J = np.tile(dyn.J, (reps, 1, 1))[:n]
    b = np.tile(dyn.b, (reps, 1))[:n]
    thd = np.tile(dyn.theta_dot, (reps, 1))[:n]
    t = np.arange(n) * (traj.t[1] - traj.t[0])
    return mech, J, b, thd, t


def _time(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def measure(*, n_mp: int = 601, n_cf: int = 100_000, repeats: int = 3) -> dict:
    """Per-sample times (microseconds) of both backends on the 16-pattern power allocation."""
    mech, J, b, thd, t = _case(max(n_mp, n_cf))
    kw = dict(method="power")
    allocate(mech, J[:8], b[:8], thd[:8], backend="mp", t=t[:8], **kw)  # build the programme

    def mp():
        return allocate(mech, J[:n_mp], b[:n_mp], thd[:n_mp], backend="mp", t=t[:n_mp], **kw)

    def cf():
        return allocate(
            mech, J[:n_cf], b[:n_cf], thd[:n_cf], backend="closed-form", t=t[:n_cf], **kw
        )

    r_mp, r_cf = mp(), cf()
    if r_mp.n_infeasible or r_cf.n_infeasible:
        raise RuntimeError("the benchmark case has infeasible samples")
    agree = float(np.abs(r_mp.tau - r_cf.tau[:n_mp]).max())
    cert = r_mp.certificate
    t_mp = [x / n_mp * 1e6 for x in _time(mp, repeats)]
    t_cf = [x / n_cf * 1e6 for x in _time(cf, repeats)]
    return {
        "case": "4rrr, preload trajectory, method power (mu >= 0.2 N m), 16 patterns/sample",
        "solver": SOLVER_NAME,
        "n_mp": n_mp,
        "n_cf": n_cf,
        "mp_allocation_us_per_sample": min(t_mp),
        "mp_allocation_us_per_sample_median": statistics.median(t_mp),
        "mp_us_per_solve": min(t_mp) / 16,
        "closed_form_allocation_us_per_sample": min(t_cf),
        "closed_form_allocation_us_per_sample_median": statistics.median(t_cf),
        "ratio_mp_over_closed_form": min(t_mp) / min(t_cf),
        "max_abs_tau_difference_N_m": agree,
        "certificate_max_tau_gap_N_m": cert.max_tau_gap,
        "certificate_max_cost_gap": cert.max_cost_gap,
        "certificate_cost_unit": cert.cost_unit,
        "certificate_feasibility_disagreements": cert.n_disagreements,
        "certificate_subproblems": cert.n_subproblems,
        "mp_target_us_per_sample": MP_TARGET_US,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-mp", type=int, default=601, help="samples for the MP run (default 601)")
    p.add_argument("--n-cf", type=int, default=100_000, help="samples, closed form (1e5)")
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {machine_info()['cpu']}, {os.cpu_count()} cores, load average {load:.2f}")
    r = measure(n_mp=a.n_mp, n_cf=a.n_cf, repeats=a.repeats)
    print(f"case: {r['case']}")
    print(
        f"MathematicalProgram ({r['solver']}, programme reused), N = {r['n_mp']}: "
        f"{r['mp_allocation_us_per_sample']:.0f} us/sample (median "
        f"{r['mp_allocation_us_per_sample_median']:.0f}), {r['mp_us_per_solve']:.1f} us/solve; "
        f"target < {MP_TARGET_US:.0f} us/sample: "
        f"{'met' if r['mp_allocation_us_per_sample'] < MP_TARGET_US else 'NOT met'}"
    )
    print(
        f"closed form (batched numpy), N = {r['n_cf']}: "
        f"{r['closed_form_allocation_us_per_sample']:.2f} us/sample (median "
        f"{r['closed_form_allocation_us_per_sample_median']:.2f})"
    )
    print(f"ratio MP / closed form: {r['ratio_mp_over_closed_form']:.0f}")
    print(f"max |tau_mp - tau_closed_form| = {r['max_abs_tau_difference_N_m']:.2g} N m (raw)")
    print(
        f"certificate over {r['certificate_subproblems']} sub-problems: torque gap "
        f"{r['certificate_max_tau_gap_N_m']:.2g} N m, cost gap "
        f"{r['certificate_max_cost_gap']:.2g} {r['certificate_cost_unit']}, "
        f"{r['certificate_feasibility_disagreements']} feasibility disagreements"
    )


if __name__ == "__main__":
    main()
