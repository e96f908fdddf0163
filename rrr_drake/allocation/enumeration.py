"""The exact backend for n > 4: every sub-problem solved without the MathematicalProgram.

In the coordinates mu (d = n - 3) of the plane tau = tau0 + N mu (``problem.null_basis``), a
sub-problem (sample, pattern, branch) has the constraints lb_p <= tau0 + N mu <= ub_p (one row
per motor) and lo <= mu_j <= hi (the preload branch, every component).

Quadratic objectives (min-norm, weighted, power): mu^T H mu + 2 g^T mu + const with
H = N^T Q N positive definite, a strictly convex QP. Its optimum minimises the objective on the
affine set where some k <= d linearly independent constraints hold with equality (its active
set, dependent rows removed), and every feasible such point costs at least the optimum; so the
least cost over the feasible candidates of all these sets is the optimum, and a pattern is
feasible exactly when one candidate is. A motor row's level is one of +-tau_min, +-tau_max
whatever the pattern, so the candidates are computed once per sample (one KKT factorisation per
row set) and sorted into the patterns whose signs they fit.

min-max: a linear programme in (mu, t), min t subject to t >= s_i tau_i, solved per sub-problem
by scipy's HiGHS (dual simplex, exact vertices), a solver independent of Clarabel.
"""

from __future__ import annotations

import itertools

import numpy as np

from rrr_drake.allocation.closed_form import _over_patterns
from rrr_drake.allocation.problem import AllocationProblem

#: Candidates within ENUM_TOL times max(the sample's torque scale, the candidate's own largest
#: |tau_i|) of a bound count as on it. Each candidate solves a k x k system (k <= d) whose rows
#: pass RANK_REL: its rounding is below ~1e-16 / RANK_REL^2 = 1e-4 relative at worst and ~1e-15
#: for the well-conditioned sets that give nearly all optima; far candidates (|tau| >> scale,
#: where nearly parallel rows meet) carry rounding in proportion to their size, hence the max.
#: 1e-9 is ten times finer than the MathematicalProgram's own contract (``MP_FEAS_REL``).
ENUM_TOL = 1.0e-9

#: A row set is used only where its smallest singular value is above RANK_REL times its largest
#: (rows are unit or N's rows, of norm <= 1): a set closer to dependent has a dependent subset
#: that gives the same point, or no vertex of its own.
RANK_REL = 1.0e-6

#: Samples per block: bounds the (samples x candidates x patterns) masks to ~10^7 entries.
BLOCK_ENTRIES = 10_000_000

SOLVER_QP = "active-set enumeration"
SOLVER_LP = "HiGHS"


def reference_name(problem: AllocationProblem) -> str:
    """The name of the exact backend for this problem."""
    return SOLVER_LP if problem.minmax else SOLVER_QP


def _levels(problem: AllocationProblem, br: int) -> list[np.ndarray]:
    """Per constraint row (motors, then the d preload rows) the finite values it can be
    pinned at: torques for motor rows (N m), mu for preload rows (N m)."""
    rows = []
    for i in range(problem.n):
        v = [problem.tau_min[i], -problem.tau_min[i], problem.tau_max[i], -problem.tau_max[i]]
        rows.append(np.unique([x for x in v if np.isfinite(x)]))
    if problem.has_preload:
        lo, hi = problem.branches[br]
        ends = np.array([x for x in (lo, hi) if np.isfinite(x)])
        rows += [ends] * problem.d
    return rows


def _qp_block(problem: AllocationProblem, sl: slice, br: int):
    """Best candidate per (sample, pattern) for samples ``sl`` and preload branch ``br``."""
    n, d, P = problem.n, problem.d, problem.P
    tau0, Nb = problem.tau0[sl], problem.Nb[sl]
    Nc = tau0.shape[0]
    # min-max (no q) only asks for the violations here: any positive definite H will do
    q = problem.q[sl] if problem.q is not None else np.ones((Nc, n))
    H = np.einsum("nia,ni,nib->nab", Nb, q, Nb)
    g = np.einsum("nia,ni->na", Nb, q * tau0)
    Hinv = np.linalg.inv(H)
    x_u = -np.einsum("nab,nb->na", Hinv, g)
    levels = _levels(problem, br)
    R = len(levels)
    normals = np.concatenate([Nb, np.broadcast_to(np.eye(d), (Nc, d, d))[:, : R - n]], axis=1)
    offset = np.concatenate([tau0, np.zeros((Nc, R - n))], axis=1)  # row value at mu = 0
    lo_mu, hi_mu = problem.branches[br] if problem.has_preload else (-np.inf, np.inf)
    tol = ENUM_TOL * problem.scale[sl]
    best = np.full((Nc, P), np.inf)
    best_tau = np.full((Nc, P, n), np.nan)
    least_viol = np.full((Nc, P), np.inf)
    tmin, tmax = problem.tau_min, problem.tau_max
    for k in range(d + 1):
        for S in itertools.combinations(range(R), k):
            S = list(S)
            if k == 0:
                X = x_u[:, None, :]  # (Nc, 1, d)
                valid = np.ones(Nc, dtype=bool)
            else:
                A = normals[:, S, :]  # (Nc, k, d)
                sv = np.linalg.svd(A, compute_uv=False)
                valid = sv[:, -1] > RANK_REL * sv[:, 0]
                if not valid.any():
                    continue
                M = np.einsum("nka,nab,njb->nkj", A, Hinv, A)
                M[~valid] = np.eye(k)
                K = np.einsum("nab,nkb->nak", Hinv, A) @ np.linalg.inv(M)  # (Nc, d, k)
                V = np.array(list(itertools.product(*(levels[r] for r in S))))  # (L, k)
                C = V[None] - offset[:, S][:, None, :]  # (Nc, L, k) pinned row - offset
                r = C - np.einsum("nka,na->nk", A, x_u)[:, None, :]
                X = x_u[:, None, :] + np.einsum("nak,nlk->nla", K, r)
                # one step of refinement on the pinned rows (x_u can be far from them)
                r = C - np.einsum("nka,nla->nlk", A, X)
                X = X + np.einsum("nak,nlk->nla", K, r)
            tau = tau0[:, None, :] + np.einsum("nia,nla->nli", Nb, X)  # (Nc, L, n)
            L = tau.shape[1]
            # violation of each sign's bounds per motor, (Nc, L, n, 2): + then -
            vp = np.maximum(tmin - tau, tau - tmax)
            vm = np.maximum(tmin + tau, -tau - tmax)
            v = np.stack([vp, vm], -1).reshape(Nc * L, n, 2)
            viol = _over_patterns(v, np.maximum).reshape(Nc, L, P)
            mu_v = np.maximum(lo_mu - X, X - hi_mu).max(axis=-1) if d else np.zeros((Nc, L))
            viol = np.maximum(viol, mu_v[..., None])
            viol = np.where(valid[:, None, None], viol, np.inf)
            least_viol = np.minimum(least_viol, viol.min(axis=1))
            size = np.maximum(tol[:, None], ENUM_TOL * np.abs(tau).max(axis=-1))  # (Nc, L)
            fits = viol <= size[..., None]
            cost = (q[:, None, :] * tau**2).sum(-1)  # (Nc, L), the objective tau^T Q tau
            c = np.where(fits, cost[..., None], np.inf)  # (Nc, L, P)
            arg = np.argmin(c, axis=1)  # (Nc, P)
            cmin = np.take_along_axis(c, arg[:, None, :], 1)[:, 0]
            better = cmin < best
            if better.any():
                t_arg = np.take_along_axis(tau, arg[..., None], 1)  # (Nc, P, n)
                best = np.where(better, cmin, best)
                best_tau = np.where(better[..., None], t_arg, best_tau)
    return best_tau, np.isfinite(best), least_viol


def least_violation(problem: AllocationProblem, k: int) -> np.ndarray:
    """(P, nb) the least bound violation over the QP candidates at sample k, N m (0 where
    feasible): how far each pattern is from feasible, for the message of an infeasible sample."""
    out = np.empty((problem.P, len(problem.branches)))
    for br in range(out.shape[1]):
        out[:, br] = _qp_block(problem, slice(k, k + 1), br)[2][0]
    return out


def _lp_one(problem: AllocationProblem, k: int, p: int, br: int):
    """min-max sub-problem (k, p, br) by HiGHS: (tau or None, least violation proxy)."""
    from scipy.optimize import linprog

    n, d = problem.n, problem.d
    tau0, Nb, s = problem.tau0[k], problem.Nb[k], problem.S[p]
    sc = problem.scale[k]
    lb, ub = problem.lb[p], problem.ub[p]
    lo, hi = problem.branches[br]
    # variables (mu / sc, t / sc): O(1) scaled like the MathematicalProgram's
    rows, rhs = [], []
    for i in range(n):
        if np.isfinite(ub[i]):
            rows.append(np.r_[Nb[i], 0.0])
            rhs.append((ub[i] - tau0[i]) / sc)
        if np.isfinite(lb[i]):
            rows.append(np.r_[-Nb[i], 0.0])
            rhs.append((tau0[i] - lb[i]) / sc)
        rows.append(np.r_[s[i] * Nb[i], -1.0])
        rhs.append(-s[i] * tau0[i] / sc)
    bounds = [(lo / sc if np.isfinite(lo) else None, hi / sc if np.isfinite(hi) else None)] * d
    bounds.append((None, None))
    c = np.zeros(d + 1)
    c[-1] = 1.0
    res = linprog(c, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds, method="highs")
    if res.status != 0:
        return None
    return tau0 + Nb @ (sc * res.x[:d])


def solve_enumeration(problem: AllocationProblem, bar=None):
    """Every (sample, pattern, branch) exactly (see the module docstring).

    Returns:
        tau (N, P, nb, n) the optima (NaN where infeasible), N m; ok (N, P, nb) the verdicts;
        viol (N, P, nb) the least bound violation over the QP candidates, N m (the distance of
        a feasible sub-problem is 0; 0 for min-max, which HiGHS decides).
    """
    N, P, n, nb = problem.N, problem.P, problem.n, len(problem.branches)
    X = np.full((N, P, nb, n), np.nan)
    viol = np.zeros((N, P, nb))
    if problem.minmax:
        for k in range(N):
            for br in range(nb):
                for p in range(P):
                    tau = _lp_one(problem, k, p, br)
                    if tau is not None:
                        X[k, p, br] = tau
            if bar is not None:
                bar.update(1)
        return X, ~np.isnan(X[..., 0]), viol
    per_sample = P * 4**problem.d
    step = max(1, BLOCK_ENTRIES // per_sample)
    for k0 in range(0, N, step):
        sl = slice(k0, min(k0 + step, N))
        for br in range(nb):
            X[sl, :, br], _, viol[sl, :, br] = _qp_block(problem, sl, br)
        if bar is not None:
            bar.update(sl.stop - sl.start)
    return X, ~np.isnan(X[..., 0]), viol
