"""Min-norm torques against the paper's power-weighted allocation with an internal preload.

Min-norm torques change sign as the load reverses, so gear backlash is crossed; the power
allocation with preload mu = B^T tau >= 0.2 N m (Gao & Zhang Sec. 3.2) keeps every motor on one
flank. Run: python examples/allocation_comparison.py
"""

import numpy as np

import rrr_drake as rd
from rrr_drake.text import listed


def main() -> None:
    mech = rd.load_mechanism("4rrr")
    traj = rd.load_trajectory("preload")  # rest-to-rest quintic, 80 mm in 6 s
    prof = rd.torque_profile(mech, traj)
    runs = {
        "min-norm": rd.allocate(mech, prof.J, prof.b, prof.theta_dot, backend="closed-form"),
        "power, preload >= 0.2 N m": rd.allocate(
            mech,
            prof.J,
            prof.b,
            prof.theta_dot,
            method="power",
            preload_min=0.2,
            tau_min=0.1,
            hold_pattern=True,
            backend="closed-form",
            t=traj.t,
        ),
    }
    for label, res in runs.items():
        summary = rd.summarize(res, prof.theta_dot, traj.t)
        residual = np.abs(np.einsum("kij,ki->kj", prof.J, res.tau) - prof.b).max()
        print(
            f"{label}: peak |tau| {max(summary['peak_abs_tau']):.4g} N m, "
            f"sign changes per motor ({listed(summary['sign_changes'])}), "
            f"energy {summary['energy_J']:.4g} J, {summary['n_infeasible']} infeasible samples, "
            f"|J^T tau - b| <= {residual:.1e} N, N m"
        )


if __name__ == "__main__":
    main()
