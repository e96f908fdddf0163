"""Per-sample cost and agreement of the allocation for n = 4, 5, 6 chains (and more on request).

Usage::

    python benchmarks/bench_allocation_n.py [--samples 101] [--mechanisms asym4,asym5,asym6]

Each case is ``power`` with the preload mu_j >= 0.2 N m, tau_min = 0.1 N m and the held pattern
on the ``paper`` trajectory (subsampled to about ``samples`` samples), on the verification
suite's asymmetric test articles (``verify/mechanisms/NAME.toml``, or any mechanism path).
Printed per case: 2^n sign patterns, the MathematicalProgram's time per sample (every
(sample, pattern) solved by Clarabel), the exact reference's (the closed form for n = 4, the
active-set enumeration for n > 4), and the certificate's figures: feasibility disagreements,
the largest torque gap relative to the torque scale, and max |J^T tau - b|. Other processes on
the machine inflate the times: the load average is printed with them. A two-sample run before
each case keeps Drake's import and the programme's construction out of the times.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from rrr_drake.allocation import allocate
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import load_trajectory
from rrr_drake.dynamics.screw import inverse_dynamics

ROOT = Path(__file__).resolve().parents[1]


def measure(name: str, samples: int) -> dict:
    path = Path(name) if name.endswith(".toml") else ROOT / "verify/mechanisms" / f"{name}.toml"
    mech = load_mechanism(str(path))
    traj = load_trajectory("paper")
    traj = traj.subsample(max(1, (traj.n_samples - 1) // max(1, samples - 1)))
    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    kw = {"method": "power", "preload_min": 0.2, "tau_min": 0.1, "hold_pattern": True}
    # warm-up on two samples: Drake's import and the programme's construction are not timed
    allocate(mech, dyn.J[:2], dyn.b[:2], dyn.theta_dot[:2], t=traj.t[:2], **kw)
    r = allocate(mech, dyn.J, dyn.b, dyn.theta_dot, t=traj.t, **kw)
    c = r.certificate
    N = traj.n_samples
    return {
        "mechanism": mech.name,
        "n": mech.n,
        "patterns": 2**mech.n,
        "samples": N,
        "mp_us": 1e6 * c.mp_seconds / N,
        "ref_us": 1e6 * c.closed_form_seconds / N,
        "reference": c.reference,
        "disagreements": c.n_disagreements,
        "subproblems": c.n_subproblems,
        "tau_gap_rel": c.max_tau_gap_rel,
        "chosen_gap": c.max_chosen_tau_gap,
        "residual": c.max_residual,
        "infeasible": r.n_infeasible,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=101)
    ap.add_argument("--mechanisms", default="asym4,asym5,asym6")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(
        f"{'mechanism':<10}{'n':>3}{'2^n':>6}{'N':>5}{'mp us/sample':>14}{'ref us/sample':>15}"
        f"  {'reference':<24}{'disagree':>9}{'tau gap rel':>13}{'chosen N m':>12}"
        f"{'|J^T tau-b|':>13}"
    )
    for name in args.mechanisms.split(","):
        m = measure(name, args.samples)
        print(
            f"{m['mechanism']:<10}{m['n']:>3}{m['patterns']:>6}{m['samples']:>5}"
            f"{m['mp_us']:>14.4g}{m['ref_us']:>15.4g}  {m['reference']:<24}"
            f"{m['disagreements']:>9}{m['tau_gap_rel']:>13.2g}{m['chosen_gap']:>12.2g}"
            f"{m['residual']:>13.2g}"
        )


if __name__ == "__main__":
    main()
