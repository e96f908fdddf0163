"""The convex formulation (Verscheure et al. 2009, IEEE TAC 54(10)) as a Drake programme.

On the same grid and the same stage constraints as TOPP-RA, with the output torques as
decision variables (no projection): u_i = s'' on interval i, x_i = s'^2 at grid point i,
tau_i the torques at stage i (i < K),

.. math::
    \\min \\sum_i 2\\Delta_i e_i \\quad\\text{s.t.}\\quad
    x_{i+1} = x_i + 2\\Delta_i u_i,\\ x_0 = x_K = 0,\\
    J_i^T \\tau_i = a_{b,i} u_i + b_{b,i} x_i + c_{b,i},\\
    E_i \\tau_i + e_{u,i} u_i + e_{x,i} x_i + e_{0,i} \\le 0,\\ x_i \\le x_{max,i},\\
    d_i^2 \\le x_i,\\ e_i (d_i + d_{i+1}) \\ge 1,

a second-order cone programme (two rotated Lorentz cones per stage) whose optimum is the same
travel time T = sum 2 Delta_i / (sqrt x_i + sqrt x_{i+1}) that TOPP-RA's profile has (the time
of constant s'' on each interval). Solved with Clarabel through MathematicalProgram.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rrr_drake.errors import AllocationError
from rrr_drake.retime.constraints import StageConstraints

#: Clarabel settings. Its static regularisation (on by default, 1e-8 on the KKT diagonal) stops
#: this programme early: on the 4rrr paper path at 400 stages it reported "Solved" at a time
#: 4e-4 above the optimum (every constraint 1e-4 slack), while without it the same programme
#: reaches the TOPP-RA time to 1e-6 in fewer iterations (19 against 33). The programme's KKT
#: systems are regular without it (the torques are pinned by J^T tau = b and their box).
SETTINGS = {"static_regularization_enable": 0}
#: Where that solve stops without a solution (InsufficientProgress: on the asymmetric 4- and
#: 5-chain test mechanisms under gravity with a preload, 60 stages), the programme is solved
#: again with Clarabel's defaults, which then reach the TOPP-RA time to 4e-7.


@dataclass(frozen=True)
class ConvexSolution:
    """The programme's optimum.

    Attributes:
        u: (K,) s'' per interval; x: (K + 1,) s'^2; tau: (K, n) torques, N m.
        time: its objective, s.
    """

    u: np.ndarray
    x: np.ndarray
    tau: np.ndarray
    time: float


def solve_convex(sc: StageConstraints, s: np.ndarray) -> ConvexSolution:
    """Solve the programme of the module docstring on grid ``s`` (K + 1,).

    Raises:
        AllocationError: the solver finds no feasible profile or fails.
    """
    import scipy.sparse as sp
    from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions

    K, n, m = sc.stages, sc.E.shape[2], sc.E.shape[1]
    delta = np.diff(s)
    d = sc.dyn
    prog = MathematicalProgram()
    u = prog.NewContinuousVariables(K, "u")
    x = prog.NewContinuousVariables(K + 1, "x")
    tau = prog.NewContinuousVariables(K, n, "tau")
    dv = prog.NewContinuousVariables(K + 1, "d")
    ev = prog.NewContinuousVariables(K, "e")
    lin = np.concatenate((u, x, tau.ravel()))  # [u (K) | x (K + 1) | tau (K n)]
    iu, ix, it = 0, K, 2 * K + 1
    k = np.arange(K)

    # x_{i+1} - x_i - 2 Delta_i u_i = 0.
    rows = np.r_[k, k, k]
    cols = np.r_[ix + k + 1, ix + k, iu + k]
    vals = np.r_[np.ones(K), -np.ones(K), -2.0 * delta]
    A_kin = sp.csc_matrix((vals, (rows, cols)), shape=(K, lin.size))
    prog.AddLinearEqualityConstraint(A_kin, np.zeros(K), lin)

    # J^T tau_i - a_b u_i - b_b x_i = c_b, three rows per stage.
    r3 = (3 * k[:, None] + np.arange(3)).ravel()  # (3K,)
    rt = np.repeat(r3, n)
    ct = it + n * np.repeat(k, 3 * n) + np.tile(np.arange(n), 3 * K)
    vt = d.J[:K].transpose(0, 2, 1).ravel()
    rows = np.r_[rt, r3, r3]
    cols = np.r_[ct, np.repeat(iu + k, 3), np.repeat(ix + k, 3)]
    vals = np.r_[vt, -d.a_b[:K].ravel(), -d.b_b[:K].ravel()]
    A_dyn = sp.csr_matrix((vals, (rows, cols)), shape=(3 * K, lin.size))
    w = 1.0 / np.maximum(abs(A_dyn).max(axis=1).toarray().ravel(), 1e-300)  # rows of unit size
    prog.AddLinearEqualityConstraint(sp.csc_matrix(sp.diags(w) @ A_dyn), w * d.c_b[:K].ravel(), lin)

    # E tau_i + e_u u_i + e_x x_i <= -e_0, m rows per stage.
    rm = (m * k[:, None] + np.arange(m)).ravel()  # (mK,)
    re = np.repeat(rm, n)
    ce = np.tile(np.arange(n), K * m) + it + n * np.repeat(k, m * n)
    ve = sc.E[:K].ravel()
    rows = np.r_[re, rm, rm]
    cols = np.r_[ce, np.repeat(iu + k, m), np.repeat(ix + k, m)]
    vals = np.r_[ve, sc.e_u[:K].ravel(), sc.e_x[:K].ravel()]
    A_ineq = sp.csr_matrix((vals, (rows, cols)), shape=(m * K, lin.size))
    w = 1.0 / np.maximum(abs(A_ineq).max(axis=1).toarray().ravel(), 1e-300)
    prog.AddLinearConstraint(
        sp.csc_matrix(sp.diags(w) @ A_ineq), np.full(m * K, -np.inf), -w * sc.e_0[:K].ravel(), lin
    )

    x_hi = np.where(np.isfinite(sc.x_max), sc.x_max, np.inf)
    x_hi[[0, -1]] = 0.0
    x_lo = np.zeros(K + 1)
    prog.AddBoundingBoxConstraint(x_lo, x_hi, x)

    # d_i^2 <= x_i * 1 and e_i (d_i + d_{i+1}) >= 1^2 (rotated Lorentz cones).
    A1 = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    b1 = np.array([0.0, 1.0, 0.0])
    for i in range(1, K):  # x_0 = x_K = 0: d_0 = d_K = 0 directly (a cone pinned to its apex
        # is degenerate for an interior-point method)
        prog.AddRotatedLorentzConeConstraint(A1, b1, np.array([x[i], dv[i]]))
    prog.AddBoundingBoxConstraint(0.0, 0.0, np.array([dv[0], dv[K]]))
    A2 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    b2 = np.array([0.0, 0.0, 1.0])
    for i in range(K):
        prog.AddRotatedLorentzConeConstraint(A2, b2, np.array([ev[i], dv[i], dv[i + 1]]))
    prog.AddLinearCost(2.0 * delta, 0.0, ev)

    solver = ClarabelSolver()
    for settings in (SETTINGS, {}):  # without the regularisation first, then Clarabel's own
        options = SolverOptions()
        for key, value in settings.items():
            options.SetOption(ClarabelSolver.id(), key, value)
        result = solver.Solve(prog, None, options)
        if result.is_success():
            break
    if not result.is_success():
        raise AllocationError(
            f"the convex programme found no time-optimal profile ({result.get_solution_result()})"
        )
    xs = np.maximum(result.GetSolution(x), 0.0)
    return ConvexSolution(
        u=result.GetSolution(u),
        x=xs,
        tau=result.GetSolution(tau).reshape(K, n),
        time=float(result.get_optimal_cost()),
    )
