"""Names of the constraints that bind at a solution, and why an infeasible sample is infeasible.

Constraint ids per (pattern, branch): i < n the tau_min bound of motor i + 1, n + i its tau_max
bound, 2n the lower end of the preload branch (mu >= ...), 2n + 1 its upper end (mu <= ...).
For n > 4, mu has d = n - 3 components and 2n + 2j, 2n + 2j + 1 are the ends for mu_{j+1}.
"""

from __future__ import annotations

import numpy as np

from rrr_drake.allocation.closed_form import Segments, constraint_ids, motor_bounds
from rrr_drake.allocation.enumeration import least_violation
from rrr_drake.allocation.problem import ACTIVE_TOL, AllocationProblem


def labels(problem: AllocationProblem) -> np.ndarray:
    """Constraint labels, (P, nb, 2n + 2 max(d, 1)) strings, by constraint id."""
    n, P, nb = problem.n, problem.P, len(problem.branches)
    m = max(problem.d, 1)
    L = np.empty((P, nb, 2 * n + 2 * m), dtype=object)
    for p in range(P):
        s = problem.S[p]
        for br, (mlo, mhi) in enumerate(problem.branches):
            for i in range(n):
                lo, hi = problem.tau_min[i], problem.tau_max[i]
                # + 0.0: a zero bound reads "0", not "-0", on a negative sign
                L[p, br, i] = f"tau_{i + 1}>={lo:g}" if s[i] > 0 else f"tau_{i + 1}<={-lo + 0.0:g}"
                L[p, br, n + i] = f"tau_{i + 1}<={hi:g}" if s[i] > 0 else f"tau_{i + 1}>={-hi:g}"
            for j in range(m):
                name = "mu" if m == 1 else f"mu_{j + 1}"
                L[p, br, 2 * n + 2 * j] = f"{name}>={mlo:g}"
                L[p, br, 2 * n + 2 * j + 1] = f"{name}<={mhi:g}"
    return L


def active(
    problem: AllocationProblem, tau: np.ndarray, mu: np.ndarray, p: np.ndarray, br: np.ndarray
) -> np.ndarray:
    """(N, 2n + 2 max(d, 1)) constraints whose slack at the torques is below
    ACTIVE_TOL (1 + |bound|), in :func:`labels` order.

    Measured on the returned torques themselves (the same test for both backends).
    """
    st = problem.S[p] * tau  # s_i tau_i
    N = st.shape[0]
    br_b = np.array(problem.branches)[br]  # (N, 2)
    tmin = np.broadcast_to(problem.tau_min, st.shape)
    tmax = np.broadcast_to(problem.tau_max, st.shape)
    m = mu.reshape(N, -1)  # (N, d), d = 1 for n <= 4
    d = m.shape[1]
    lo, hi = np.repeat(br_b[:, :1], d, axis=1), np.repeat(br_b[:, 1:], d, axis=1)
    pre_b = np.stack([lo, hi], axis=2).reshape(N, 2 * d)  # mu_1 lo, mu_1 hi, mu_2 lo, ...
    pre_s = np.stack([m - lo, hi - m], axis=2).reshape(N, 2 * d)
    bounds = np.concatenate([tmin, tmax, pre_b], axis=1)
    slack = np.concatenate([st - tmin, tmax - st, pre_s], axis=1)
    with np.errstate(invalid="ignore"):
        return np.isfinite(bounds) & (np.abs(slack) <= ACTIVE_TOL * (1.0 + np.abs(bounds)))


def binding_text(
    problem: AllocationProblem, act: np.ndarray, p: np.ndarray, br: np.ndarray, ok: np.ndarray
) -> np.ndarray:
    """(N,) ';'-joined labels of the active constraints ('' where none or not ``ok``)."""
    N = p.shape[0]
    L = labels(problem)
    bits = (act & ok[:, None]).astype(np.int64) << np.arange(act.shape[1])
    key = np.stack([p, br, bits.sum(axis=1)], axis=1)
    uniq, inverse = np.unique(key, axis=0, return_inverse=True)
    text = []
    for pp, bb, mask in uniq:
        ids = [c for c in range(act.shape[1]) if mask >> c & 1]
        text.append(";".join(L[pp, bb, c] for c in ids))
    return np.array(text, dtype=object)[inverse.reshape(N)]


def diagnose(problem: AllocationProblem, seg: Segments, k: int) -> str:
    """Why no pattern is feasible at sample k: the nearest-to-feasible pattern's conflict,
    from the exact segments."""
    L = labels(problem)
    gap = np.where(seg.nviol[k][:, None] > 0, np.inf, seg.lo[k] - seg.hi[k])  # (P, nb)
    excess = np.broadcast_to(seg.excess[k][:, None], gap.shape)
    order = np.lexsort((gap.ravel(), excess.ravel()))
    p, br = np.unravel_index(order[0], gap.shape)
    name = problem.names[p]
    if seg.nviol[k, p] > 0:
        n = problem.n
        _, _, _, flat, short_min, short_max = motor_bounds(
            problem, problem.tau0[k], problem.B[k], problem.S[p]
        )
        slack = seg.slack[k, 0, 0]
        ids = [i for i in range(n) if flat[i] and short_min[i] > slack]
        ids += [n + i for i in range(n) if flat[i] and short_max[i] > slack]
        parts = [f"tau_{i % n + 1}={problem.tau0[k, i % n]:.6g} breaks {L[p, br, i]}" for i in ids]
        return f"no pattern feasible; nearest {name}: " + " and ".join(parts)
    lo_id, hi_id = constraint_ids(problem, np.array(k), np.array(p), np.array(br))
    lo_l, hi_l = L[p, br, int(lo_id)], L[p, br, int(hi_id)]
    return (
        f"no pattern feasible; nearest {name}: {lo_l} conflicts with {hi_l} "
        f"(gap {gap[p, br]:.3g} N m in mu)"
    )


def diagnose_enumerated(problem: AllocationProblem, k: int) -> str:
    """Why no pattern is feasible at sample k (n > 4): the pattern nearest to feasible by the
    exact enumeration, and by how much its bounds are missed at best."""
    viol, p, _ = least_violation(problem, k)
    return (
        f"no pattern feasible; nearest {problem.names[p]}: its bounds and preload are missed "
        f"by {viol:.3g} N m at the best point of J^T tau = b"
    )
