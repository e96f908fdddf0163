"""Torque allocation of the redundantly actuated n-RRR (Gao & Zhang 2014, Sec. 3, Eq. 17-33).

Every motor torque vector solves the platform balance

.. math:: J^T \\tau = b, \\quad \\tau = (J^T)^+ b + \\mu B, \\quad J^T B = 0,

so for the 4-RRR the torques live on a line, parametrised by the preload (internal force
parameter) ``mu = B^T tau`` along the unit null direction ``B`` of ``J^T`` (Eq. 21).

Methods (the objective; ``q`` are diagonal weights):

* ``min-norm``: tau^T tau (Eq. 17-19); ``weighted``: tau^T W tau;
* ``min-max``: max_i |tau_i| (a linear programme with an epigraph variable);
* ``power``: the paper's Eq. 23-24, tau^T Theta^2 W tau with Theta = diag(thetadot), plus the
  tie-break ``eps tau^T tau`` (see :data:`TIEBREAK_REL`), subject to Eq. 33: for every sign
  pattern s, tau_min <= s_i tau_i <= tau_max, and the preload mu >= mu_min (0.2 N m);
* ``power-unbounded``: the same objective with no bound and no preload.

Every bounded method keeps each motor inside its sign pattern and torque limit; all 2^n
patterns are solved and the feasible one of least cost is kept (``hold_pattern``: one pattern
for the whole move, by a shortest path). Sign patterns are in :func:`sign_patterns` order:
``itertools.product('+-', repeat=n)``, motor 1 the most significant bit: ``'++++'`` = 0,
``'+++-'`` = 1, ..., ``'----'`` = 15.

Backends: ``mp`` solves each (sample, pattern) with one Drake ``MathematicalProgram`` and
Clarabel; its status decides feasibility and its torques are returned as the solver found them.
The exact ``closed-form`` backend (intervals on the line, batched numpy) then certifies them
(:class:`Certificate`: the raw torque and cost gaps, every feasibility disagreement). n = 3
has a unique tau (mu = 0) and n = 4 one degree of redundancy. For n > 4 the torques fill the
plane tau = tau0 + N mu, mu in R^(n-3), with the null basis N of :func:`null_basis` (Muller
2005); the preload asks every component mu_j for the branch's bound, and the exact backend is
the enumeration of :mod:`~rrr_drake.allocation.enumeration` (every active set of the small QP;
HiGHS for min-max).

Modules: ``problem`` (settings, validation, :class:`AllocationProblem`), ``closed_form``,
``mp``, ``strategies`` (choice and ties), ``hold``, ``binding``, ``certificate``, ``solve``
(:func:`allocate`), ``summary``.
"""

from rrr_drake.allocation.certificate import AGREE_REL, certify
from rrr_drake.allocation.closed_form import Segments, segments
from rrr_drake.allocation.hold import hold_path
from rrr_drake.allocation.mp import MP_FEAS_REL, SOLVER_NAME, SOLVER_TOL
from rrr_drake.allocation.problem import (
    ACTIVE_TOL,
    BACKENDS,
    CHUNK,
    FEAS_TOL,
    METHODS,
    PAPER_PRELOAD_MIN,
    PRELOAD_SIGNS,
    ROUND_TOL,
    TIEBREAK_REL,
    AllocationProblem,
    null_basis,
    null_direction,
    objective,
    pattern_index,
    power_tiebreak,
    prepare_problem,
    reference_chains,
    reference_chains_over,
    sign_patterns,
    trapezoid_weights,
)
from rrr_drake.allocation.result import (
    AllocationResult,
    Certificate,
    Disagreement,
    PatternSolutions,
)
from rrr_drake.allocation.solve import allocate, solve_patterns, solve_problem
from rrr_drake.allocation.strategies import MP_TIE_REL, TIE_RTOL
from rrr_drake.allocation.summary import SIGN_ZERO, infeasible_ranges, sign_changes, summarize

__all__ = [
    "ACTIVE_TOL",
    "AGREE_REL",
    "BACKENDS",
    "CHUNK",
    "FEAS_TOL",
    "METHODS",
    "MP_FEAS_REL",
    "MP_TIE_REL",
    "PAPER_PRELOAD_MIN",
    "PRELOAD_SIGNS",
    "ROUND_TOL",
    "SIGN_ZERO",
    "SOLVER_NAME",
    "SOLVER_TOL",
    "TIEBREAK_REL",
    "TIE_RTOL",
    "AllocationProblem",
    "AllocationResult",
    "Certificate",
    "Disagreement",
    "PatternSolutions",
    "Segments",
    "allocate",
    "certify",
    "hold_path",
    "infeasible_ranges",
    "null_basis",
    "null_direction",
    "objective",
    "pattern_index",
    "power_tiebreak",
    "prepare_problem",
    "reference_chains",
    "reference_chains_over",
    "segments",
    "sign_changes",
    "sign_patterns",
    "solve_patterns",
    "solve_problem",
    "summarize",
    "trapezoid_weights",
]
