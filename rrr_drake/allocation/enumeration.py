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
row set) and sorted into the patterns whose signs they fit: one pattern each, or both signs of
a motor whose torque sits on zero with tau_min = 0.

min-max: a linear programme in (mu, t), min t subject to t >= s_i tau_i, solved per sub-problem
by scipy's HiGHS (dual simplex, exact vertices), a solver independent of Clarabel.
"""

from __future__ import annotations

import itertools

import numpy as np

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

#: Samples per block: bounds the (samples x candidates x motors) arrays of one row set and the
#: (samples x patterns x motors) optima to ~10^7 entries.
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
    """Best candidate per (sample, pattern) for samples ``sl`` and preload branch ``br``.

    Returns best_tau (Nc, P, n) (NaN where no candidate fits), ok (Nc, P), and for the
    diagnosis of infeasible samples the least violation over every pattern (Nc,) N m and the
    pattern that attains it (Nc,).
    """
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
    best = np.full(Nc * P, np.inf)
    best_tau = np.full((Nc * P, n), np.nan)
    least = np.full(Nc, np.inf)
    nearest = np.zeros(Nc, dtype=np.int64)
    tmin, tmax = problem.tau_min, problem.tau_max
    bit = 2 ** np.arange(n - 1, -1, -1)  # motor i's '-' in :func:`sign_patterns` order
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
            # violation of each sign's bounds per motor, (Nc, L, n): sign + and sign -
            vp = np.maximum(tmin - tau, tau - tmax)
            vm = np.maximum(tmin + tau, -tau - tmax)
            mu_v = np.maximum(lo_mu - X, X - hi_mu).max(axis=-1) if d else np.zeros(X.shape[:2])
            mu_v = np.where(valid[:, None], mu_v, np.inf)
            # A pattern picks one sign per motor, so the least violation over all patterns is
            # per motor the better sign's: the diagnosis needs no loop over patterns.
            v_best = np.maximum(np.minimum(vp, vm).max(axis=-1), mu_v)  # (Nc, L)
            arg = np.argmin(v_best, axis=1)
            v_arg = v_best[np.arange(Nc), arg]
            closer = v_arg < least
            p_arg = ((vm < vp)[np.arange(Nc), arg] * bit).sum(-1)
            least = np.where(closer, v_arg, least)
            nearest = np.where(closer, p_arg, nearest)
            # The candidate fits the patterns whose sign of every motor it meets: one pattern,
            # or, where a motor sits on zero with tau_min = 0, both of that motor's signs.
            size = np.maximum(tol[:, None], ENUM_TOL * np.abs(tau).max(axis=-1))[..., None]
            plus, minus = vp <= size, vm <= size
            feas = (mu_v <= size[..., 0]) & (plus | minus).all(axis=-1)
            ci, li = np.nonzero(feas)
            if ci.size == 0:
                continue
            pi = ((~plus[ci, li]) * bit).sum(-1)
            amb = plus[ci, li] & minus[ci, li]
            for i in np.flatnonzero(amb.any(axis=0)):
                sel = amb[:, i]
                ci, li = np.r_[ci, ci[sel]], np.r_[li, li[sel]]
                pi, amb = np.r_[pi, pi[sel] + bit[i]], np.r_[amb, amb[sel]]
            cost = (q[ci] * tau[ci, li] ** 2).sum(-1)  # tau^T Q tau
            key = ci * P + pi
            order = np.lexsort((cost, key))
            ks = key[order]
            first = order[np.r_[True, ks[1:] != ks[:-1]]]
            better = cost[first] < best[key[first]]
            upd = first[better]
            best[key[upd]] = cost[upd]
            best_tau[key[upd]] = tau[ci[upd], li[upd]]
    ok = np.isfinite(best).reshape(Nc, P)
    return best_tau.reshape(Nc, P, n), ok, least, nearest


def least_violation(problem: AllocationProblem, k: int) -> tuple[float, int, int]:
    """At sample k: the least bound violation over every pattern and branch (N m, 0 where one
    is feasible), and the (pattern, branch) that attains it, for an infeasible sample's
    message."""
    out = []
    for br in range(len(problem.branches)):
        _, _, least, nearest = _qp_block(problem, slice(k, k + 1), br)
        out.append((float(least[0]), int(nearest[0]), br))
    return min(out)


def _lp_one(problem: AllocationProblem, k: int, p: int, br: int):
    """min-max sub-problem (k, p, br) by HiGHS: its optimal torques, or None if infeasible."""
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
        tau (N, P, nb, n) the optima (NaN where infeasible), N m; ok (N, P, nb) the verdicts.
    """
    N, P, n, nb = problem.N, problem.P, problem.n, len(problem.branches)
    X = np.full((N, P, nb, n), np.nan)
    if problem.minmax:
        for k in range(N):
            for br in range(nb):
                for p in range(P):
                    tau = _lp_one(problem, k, p, br)
                    if tau is not None:
                        X[k, p, br] = tau
            if bar is not None:
                bar.update(1)
        return X, ~np.isnan(X[..., 0])
    per_sample = (P + 4**problem.d) * n
    step = max(1, BLOCK_ENTRIES // per_sample)
    for k0 in range(0, N, step):
        sl = slice(k0, min(k0 + step, N))
        for br in range(nb):
            X[sl, :, br] = _qp_block(problem, sl, br)[0]
        if bar is not None:
            bar.update(sl.stop - sl.start)
    return X, ~np.isnan(X[..., 0])
