"""The closed form as a certificate of the MathematicalProgram's answer.

The two backends share the problem data (J, b, the bounds, the objective) and nothing else: the
solver decides feasibility by its status and returns its own torques; the closed form
intersects intervals on the null-space line. :func:`certify` reports the raw gaps between them
and lists every sub-problem on which their verdicts differ.
"""

from __future__ import annotations

import numpy as np

from rrr_drake.allocation.mp import SOLVER_TOL
from rrr_drake.allocation.problem import AllocationProblem, objective, objective_scale
from rrr_drake.allocation.result import Certificate, Disagreement, PatternSolutions

#: Agreement, relative to the sample's torque scale: sqrt(SOLVER_TOL) = 1e-5. An interior-point
#: answer at gap / feasibility tolerance eps is within ~eps / lambda of the optimum when the
#: nearest bound has multiplier lambda, and within ~sqrt(eps / a) where the optimum is
#: degenerate (a zero multiplier on an active bound, e.g. tau = 0 at rest, curvature a <= 1 in
#: scaled units); sqrt(eps) is the worst the solver's own tolerance allows, so a larger gap is
#: an error of another kind (a wrong pattern, a wrong bound), not solver precision.
AGREE_REL = float(np.sqrt(SOLVER_TOL))

COST_UNITS = {
    "min-norm": "N^2 m^2",
    "weighted": "N^2 m^2",
    "min-max": "N m",
    "power": "W^2",
    "power-unbounded": "W^2",
}


def _verdict(ok: bool, failed: bool) -> str:
    return "feasible" if ok else ("failed" if failed else "infeasible")


def certify(
    problem: AllocationProblem,
    mp: PatternSolutions,
    cf: PatternSolutions,
    chosen: tuple[np.ndarray, np.ndarray, np.ndarray],
    chosen_cf: tuple[np.ndarray, np.ndarray, np.ndarray],
    *,
    residual: float,
    violation: float,
    cf_seconds: float,
    reference: str = "closed form",
) -> Certificate:
    """Compare the MathematicalProgram's solutions with the closed form's.

    Args:
        problem: the prepared problem.
        mp, cf: every sub-problem solved by each backend.
        chosen, chosen_cf: (tau (N, n), pattern index (N,), ok (N,)) of the allocation each
            backend returns.
        residual, violation: max |J^T tau - b| and bound violation of the returned torques.
        cf_seconds: wall time of the closed-form allocation, s.
    """
    ok_m, ok_c = mp.feasible_branches, cf.feasible_branches
    both = ok_m & ok_c
    s = problem.scale
    gap = np.where(both, np.abs(mp.tau_branches - cf.tau_branches).max(axis=-1), 0.0)
    unit = s[:, None, None]
    if problem.n > 4:
        # n > 4 with open torque limits: a sub-problem's optimum can lie far beyond the scale of
        # tau0 (where two nearly parallel bounds meet), and both solvers reach it only to their
        # tolerance relative to its own size
        size = np.abs(np.where(both[..., None], cf.tau_branches, 0.0)).max(axis=-1)
        unit = np.maximum(unit, size)
    gap_rel = gap / unit
    max_gap = float(gap.max()) if gap.size else 0.0
    worst = None
    if both.any():
        k, p, _ = np.unravel_index(int(np.argmax(gap_rel)), gap.shape)
        worst = (problem.names[p], int(k), float(problem.t[k]))
    cost_m = objective(problem, np.where(both[..., None], mp.tau_branches, 0.0))
    cost_c = objective(problem, np.where(both[..., None], cf.tau_branches, 0.0))
    cgap = np.where(both, np.abs(cost_m - cost_c), 0.0)
    cgap_rel = cgap / objective_scale(problem)[:, None, None]
    if problem.n > 4:
        cgap_rel = cgap / np.maximum(objective_scale(problem)[:, None, None], np.abs(cost_c))

    differ = ok_m != ok_c
    listed = []
    for k, p, br in zip(*np.nonzero(differ)):
        listed.append(
            Disagreement(
                pattern=problem.names[p],
                branch=int(br),
                sample=int(k),
                t=float(problem.t[k]),
                mp=_verdict(bool(ok_m[k, p, br]), bool(mp.failed_branches[k, p, br])),
                closed_form=_verdict(bool(ok_c[k, p, br]), False),
            )
        )

    tau, p_m, okc_m = chosen
    tau_c, p_c, okc_c = chosen_cf
    both_s = okc_m & okc_c
    ch_gap = np.abs(tau - tau_c).max(axis=1)[both_s]
    excess = (objective(problem, tau) - objective(problem, tau_c))[both_s]
    return Certificate(
        n_subproblems=int(ok_m.size),
        n_disagreements=len(listed),
        disagreements=tuple(listed),
        max_tau_gap=max_gap,
        max_tau_gap_rel=float(gap_rel.max()) if gap.size else 0.0,
        worst_tau_gap=worst,
        max_cost_gap=float(cgap.max()) if cgap.size else 0.0,
        max_cost_gap_rel=float(cgap_rel.max()) if cgap.size else 0.0,
        cost_unit=COST_UNITS[problem.method],
        max_chosen_tau_gap=float(ch_gap.max()) if ch_gap.size else 0.0,
        max_chosen_cost_excess=float(excess.max()) if excess.size else 0.0,
        n_pattern_differs=int(np.count_nonzero(both_s & (p_m != p_c))),
        n_status_differs=int(np.count_nonzero(okc_m != okc_c)),
        max_residual=float(residual),
        max_violation=float(violation),
        agree_rel=AGREE_REL,
        mp_seconds=float(mp.seconds),
        closed_form_seconds=float(cf_seconds),
        reference=reference,
    )
