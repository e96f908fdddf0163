"""The MathematicalProgram backend: every (sample, pattern, branch) solved by Clarabel.

One Drake ``MathematicalProgram`` per problem shape is built once and updated in place
(coefficients per sample, bounds per pattern). The solver's verdict (its ``SolutionResult``)
decides which sub-problems are feasible and its answer (``get_x_val``, at its tolerance) is the
returned torque: nothing here uses the closed form. The cached programmes make calls not
thread-safe.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager
from functools import lru_cache

import numpy as np

from rrr_drake.allocation.problem import AllocationProblem

SOLVER_NAME = "Clarabel"

#: Clarabel's stopping tolerances (tol_gap_abs, tol_gap_rel, tol_feas). The programmes are
#: scaled to O(1) (torques in units of the sample's torque scale s, Hessian scaled to max 1),
#: so the primal residual, the bound violations and the duality gap come out below ~1e-10 in
#: those units. 1e-10 is two orders above the accuracy the 4-8 dimensional KKT solves reach in
#: double precision (~1e-13 after equilibration) and two orders below Clarabel's default 1e-8:
#: tight enough that the torques agree with an exact solution to ~1e-10 s where a bound is
#: active with an O(1) multiplier; at a degenerate optimum (zero multiplier, e.g. tau = 0 at
#: rest) an interior-point answer is only fixed to ~sqrt(1e-10) = 1e-5 s.
SOLVER_TOL = 1.0e-10

#: The MathematicalProgram's contract on every returned ``ok`` sample: |J^T tau - b| and every
#: bound violation below MP_FEAS_REL times the sample's torque scale (N, N m). Clarabel stops at
#: SOLVER_TOL in scaled units (measured at most 3.6e-11 N m, ~3e-12 of s, on the presets away
#: from feasibility boundaries, 1.5e-9 of s at one); 1e-8 keeps a margin over that and still
#: flags an answer that is not a solution of its sub-problem.
MP_FEAS_REL = 1.0e-8

#: Clarabel settings besides the tolerances: the KKT systems are 4-8 dimensional and O(1)
#: scaled, iterative refinement changed no digit of the torques here and costs a quarter of
#: the time, so it is off; a solve that ends neither solved nor infeasible is retried once with
#: Clarabel's defaults (refinement on, tolerances 1e-8), and if that ends the same way once more
#: with equilibration off (RETRY_NO_EQUILIBRATION). Infeasibility is detected with Clarabel's
#: default tol_infeas_abs = tol_infeas_rel = 1e-8 (in scaled units).
SETTINGS = {
    "tol_gap_abs": SOLVER_TOL,
    "tol_gap_rel": SOLVER_TOL,
    "tol_feas": SOLVER_TOL,
    "iterative_refinement_enable": 0,
}


#: The last retry: Clarabel's defaults with Ruiz equilibration off. Seen on a 6-RRR (the
#: power objective's weights spread 30:1, two tau_min bounds active): with equilibration the
#: solve stalls at the iteration limit 0.5 N m from the optimum, with defaults and with 1000
#: iterations alike; without it it converges in 12 iterations to the exact enumeration's
#: optimum. The programmes are already O(1) scaled, so equilibration has little to add.
RETRY_NO_EQUILIBRATION = {"equilibrate_enable": 0}


class _Program:
    """One MathematicalProgram for a (n, objective, preload) shape, reused for every solve.

    Decision variables tau (n) (and the epigraph t for min-max). Bindings, updated in place:
    ``eq`` J^T tau = b (per sample), ``cost`` 0.5 tau^T Q tau (per sample), ``pre`` the preload
    rows mu = N^+ tau in [lo, hi] (B^T tau for n = 4; per sample and branch) and ``box`` the
    pattern bounds (per pattern).
    """

    def __init__(self, n: int, minmax: bool, preload: bool) -> None:
        from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions

        prog = MathematicalProgram()
        tau = prog.NewContinuousVariables(n, "tau")
        self.eq = prog.AddLinearEqualityConstraint(np.zeros((3, n)), np.zeros(3), tau).evaluator()
        self.box = prog.AddBoundingBoxConstraint(-np.ones(n), np.ones(n), tau).evaluator()
        self.pre = None
        if preload:
            d = max(n - 3, 1)
            self.pre = prog.AddLinearConstraint(
                np.ones((d, n)), np.zeros(d), np.full(d, np.inf), tau
            ).evaluator()
        self.cost = None
        if minmax:
            t = prog.NewContinuousVariables(1, "t")
            A = np.hstack([np.vstack([np.eye(n), -np.eye(n)]), -np.ones((2 * n, 1))])
            prog.AddLinearConstraint(A, np.full(2 * n, -np.inf), np.zeros(2 * n), np.r_[tau, t])
            prog.AddLinearCost(np.r_[np.zeros(n), 1.0], 0.0, np.r_[tau, t])
        else:
            self.cost = prog.AddQuadraticCost(
                np.eye(n), np.zeros(n), tau, is_convex=True
            ).evaluator()
        self.prog = prog
        self.n = n
        self.solver = ClarabelSolver()
        sid = ClarabelSolver.id()
        self.options = SolverOptions()
        for key, value in SETTINGS.items():
            self.options.SetOption(sid, key, value)
        self.fallback = SolverOptions()
        self.last_resort = SolverOptions()
        for key, value in RETRY_NO_EQUILIBRATION.items():
            self.last_resort.SetOption(sid, key, value)


@lru_cache(maxsize=16)
def _program(n: int, minmax: bool, preload: bool) -> _Program:
    return _Program(n, minmax, preload)


@contextmanager
def _quiet_drake():
    """Clarabel reports some instances at INFO through the 'drake' logger; silence it here."""
    log = logging.getLogger("drake")
    level = log.level
    log.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        log.setLevel(level)


def solve_mp(problem: AllocationProblem, bar=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (sample, pattern, branch) with the reused MathematicalProgram.

    Args:
        problem: the prepared problem.
        bar: a :class:`rrr_drake.progress.Progress` over the N samples, or None.

    Returns:
        tau (N, P, nb, n) the solver's torques (NaN where it did not find a solution), N m;
        ok (N, P, nb) its verdict (``kSolutionFound``); failed (N, P, nb) solves that ended
        neither solved nor infeasible after the retry (counted infeasible).
    """
    from pydrake.solvers import SolutionResult

    success = SolutionResult.kSolutionFound
    infeasible = (SolutionResult.kInfeasibleConstraints, SolutionResult.kInfeasibleOrUnbounded)
    N, n, P, nb = problem.N, problem.n, problem.P, len(problem.branches)
    prg = _program(n, problem.minmax, problem.has_preload)
    solve, prog, opts = prg.solver.Solve, prg.prog, prg.options
    X = np.full((N, P, nb, n), np.nan)
    failed = np.zeros((N, P, nb), dtype=bool)
    # Torques are scaled to O(1) per sample (tau = s tau'), so that Clarabel's absolute
    # tolerances and the multipliers of active bounds are O(1) too; the Hessian is scaled to
    # max 1 (same minimiser). Everything per sample is prepared here, outside the loop.
    s = problem.scale
    Jt = np.ascontiguousarray(np.swapaxes(problem.J, 1, 2))
    bs = problem.b / s[:, None]
    LB = problem.lb[None] / s[:, None, None]  # (N, P, n)
    UB = problem.ub[None] / s[:, None, None]
    BR = np.array(problem.branches)[None] / s[:, None, None]  # (N, nb, 2)
    d = max(n - 3, 1)  # preload rows: every component of mu in the branch's interval
    BRlo = np.repeat(BR[..., :1], d, axis=2)  # (N, nb, d)
    BRhi = np.repeat(BR[..., 1:], d, axis=2)
    Brow = np.ascontiguousarray(problem.Np)  # (N, d, n): mu = N^+ tau (B^T tau for n = 4)
    zeros = np.zeros(n)
    per_sample_q = prg.cost is not None and problem.method not in ("min-norm", "weighted")
    if prg.cost is not None:
        qn = problem.q / problem.q.max(axis=1, keepdims=True)
        Q = qn[:, :, None] * np.eye(n)  # (N, n, n)
        if not per_sample_q:
            prg.cost.UpdateCoefficients(Q[0], zeros, 0.0, True)
    eq_update = prg.eq.UpdateCoefficients
    set_box = prg.box.set_bounds
    pre = prg.pre
    with _quiet_drake():
        for k in range(N):
            eq_update(Jt[k], bs[k])
            if per_sample_q:
                prg.cost.UpdateCoefficients(Q[k], zeros, 0.0, True)
            if pre is not None:
                pre.UpdateCoefficients(Brow[k], BRlo[k, 0], BRhi[k, 0])
            LBk, UBk, sk = LB[k], UB[k], s[k]
            for br in range(nb):
                if br > 0:
                    pre.set_bounds(BRlo[k, br], BRhi[k, br])
                for p in range(P):
                    set_box(LBk[p], UBk[p])
                    r = solve(prog, None, opts)
                    status = r.get_solution_result()
                    for retry in (prg.fallback, prg.last_resort):
                        if status in infeasible or status == success:
                            break
                        r = solve(prog, None, retry)
                        status = r.get_solution_result()
                    failed[k, p, br] = status != success and status not in infeasible
                    if status == success:
                        X[k, p, br] = sk * r.get_x_val()[:n]
            if bar is not None and k % 64 == 63:
                bar.update(64)
        if bar is not None:
            bar.update(N % 64)
    return X, ~np.isnan(X[..., 0]), failed
