"""What the allocation returns: per-pattern optima, the chosen torques, the certificate."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rrr_drake.allocation.problem import METHODS, sign_patterns
from rrr_drake.errors import AllocationError


@dataclass(frozen=True)
class PatternSolutions:
    """The optimum of every (sample, pattern) sub-problem as one backend found it.

    Attributes:
        tau: (N, P, n) torques of the chosen preload branch, N m (for 'mp' the solver's own
            answer), NaN where infeasible.
        mu: (N, P) B^T tau (n <= 4) or (N, P, n - 3) N^+ tau (n > 4), N m, NaN where
            infeasible.
        cost: (N, P) objective of ``tau``, inf where infeasible.
        key: (N, P) what the choice of pattern minimises (see ``strategies``), inf where
            infeasible; ties within ``tie_tol`` (N,).
        feasible: (N, P) bool, the backend's verdict (any preload branch).
        branch: (N, P) index of the preload branch used (for preload sign 'either').
        failed: (N, P) bool, solves that ended neither solved nor infeasible.
        tau_branches: (N, P, nb, n) torques of every branch; feasible_branches and
            failed_branches (N, P, nb) the verdicts per branch.
        names: pattern names; solver: 'Clarabel', 'closed form', or for n > 4
            'active-set enumeration' (quadratic methods) or 'HiGHS' (min-max).
        seconds: wall time of the solves, s.
    """

    tau: np.ndarray
    mu: np.ndarray
    cost: np.ndarray
    key: np.ndarray
    tie_tol: np.ndarray
    feasible: np.ndarray
    branch: np.ndarray
    failed: np.ndarray
    tau_branches: np.ndarray
    feasible_branches: np.ndarray
    failed_branches: np.ndarray
    names: tuple[str, ...]
    solver: str
    seconds: float = 0.0


@dataclass(frozen=True)
class Disagreement:
    """One sub-problem on which the two backends' feasibility verdicts differ."""

    pattern: str
    branch: int
    sample: int
    t: float
    mp: str  # 'feasible', 'infeasible' or 'failed'
    closed_form: str  # 'feasible' or 'infeasible'


@dataclass(frozen=True)
class Certificate:
    """The MathematicalProgram's answer checked against the exact closed form (n <= 4) or the
    exact enumeration (n > 4, ``reference``).

    Sub-problem figures compare the two backends on every (sample, pattern, branch) that both
    call feasible; chosen figures compare the returned allocation with the closed form's own.

    Attributes:
        n_subproblems: N x P x nb sub-problems compared.
        n_disagreements: sub-problems whose feasibility verdicts differ; ``disagreements``
            lists every one.
        max_tau_gap: max |tau_mp - tau_cf| over sub-problems feasible for both, N m;
            ``max_tau_gap_rel`` the same in units of the sample's torque scale, at
            ``worst_tau_gap`` (pattern, sample, t).
        max_cost_gap: max |cost_mp - cost_cf| over the same, in the objective's unit
            (``cost_unit``); ``max_cost_gap_rel`` relative to the objective's scale.
        max_chosen_tau_gap: max |tau - tau_cf_allocation| over samples both solve, N m.
        max_chosen_cost_excess: max (cost - cost_cf_allocation), objective unit (> 0: the
            solver's allocation costs more than the exact one).
        n_pattern_differs: samples where the two allocations chose different patterns.
        n_status_differs: samples feasible for one backend only.
        max_residual: max |J^T tau - b| of the returned torques, N / N m.
        max_violation: largest bound violation of the returned torques, N m (0 if none).
        agree_rel: the torque tolerance for declaring agreement, relative to the torque scale.
        mp_seconds, closed_form_seconds: wall time of each backend on this problem, s.
        reference: the exact backend compared with ('closed form'; for n > 4 'active-set
            enumeration' or 'HiGHS').
    """

    n_subproblems: int
    n_disagreements: int
    disagreements: tuple[Disagreement, ...]
    max_tau_gap: float
    max_tau_gap_rel: float
    worst_tau_gap: tuple | None
    max_cost_gap: float
    max_cost_gap_rel: float
    cost_unit: str
    max_chosen_tau_gap: float
    max_chosen_cost_excess: float
    n_pattern_differs: int
    n_status_differs: int
    max_residual: float
    max_violation: float
    agree_rel: float
    mp_seconds: float
    closed_form_seconds: float
    reference: str = "closed form"

    @property
    def agrees(self) -> bool:
        """No feasibility disagreement and every torque gap within ``agree_rel``."""
        return self.n_disagreements == 0 and self.max_tau_gap_rel <= self.agree_rel

    def as_dict(self, max_listed: int | None = None) -> dict:
        """Plain values for JSON (disagreements as dicts, at most ``max_listed`` of them)."""
        listed = self.disagreements if max_listed is None else self.disagreements[:max_listed]
        return {
            "agrees": self.agrees,
            "agree_rel": self.agree_rel,
            "n_subproblems": self.n_subproblems,
            "n_disagreements": self.n_disagreements,
            "disagreements": [vars(d) for d in listed],
            "max_tau_gap_N_m": self.max_tau_gap,
            "max_tau_gap_rel": self.max_tau_gap_rel,
            "worst_tau_gap": None if self.worst_tau_gap is None else list(self.worst_tau_gap),
            "max_cost_gap": self.max_cost_gap,
            "max_cost_gap_rel": self.max_cost_gap_rel,
            "cost_unit": self.cost_unit,
            "max_chosen_tau_gap_N_m": self.max_chosen_tau_gap,
            "max_chosen_cost_excess": self.max_chosen_cost_excess,
            "n_pattern_differs": self.n_pattern_differs,
            "n_status_differs": self.n_status_differs,
            "max_residual": self.max_residual,
            "max_violation_N_m": self.max_violation,
            "mp_seconds": self.mp_seconds,
            "closed_form_seconds": self.closed_form_seconds,
            **({} if self.reference == "closed form" else {"reference": self.reference}),
        }


@dataclass(frozen=True)
class AllocationResult:
    """Allocated torques along N samples.

    Attributes:
        t: sample times (N,), s (the sample index when none was given).
        tau: motor torques (N, n), N m; NaN at infeasible samples.
        mu: preload mu = B^T tau (N,), N m (0 for n = 3, which has no null direction); for
            n > 4 its coordinates in the null basis, mu = N^+ tau (N, n - 3) (mu_1..mu_{n-3}).
        pattern: chosen sign pattern per sample, e.g. '-+-+' ('' where infeasible).
        cost: the minimised objective at tau (N,): N^2 m^2 (min-norm, weighted), N m (min-max),
            W^2 (power, including the tie-break term); NaN where infeasible.
        status: 'ok' or 'infeasible' per sample.
        feasible: (N, 2^n) which patterns (in :func:`sign_patterns` order) are feasible, by
            the backend's own verdict.
        binding: per sample; 'ok' samples: the constraints active at tau ('' if none);
            infeasible samples: the pattern nearest to feasible and the constraints that conflict.
        solver: the solver name ('Clarabel', or 'closed form').
        method: the allocation method.
        switches: hold mode: (t, from_pattern, to_pattern) at each pattern change (t = first
            sample of the new pattern); per-sample mode: the pattern changes of the choice.
        hold_pattern: whether one pattern was held (fewest switches) rather than chosen per sample.
        B: null directions (N, n) (zeros for n = 3 and n > 4, see ``Nb``).
        tau_min, tau_max: the bounds used (n,), N m (0 and inf for power-unbounded).
        preload: the preload constraint used: (mu_min, sign), or None.
        tiebreak: eps of the power tie-break, (rad/s)^2 (0 for other methods).
        solver_failures: number of (sample, pattern) solves that ended neither solved nor
            infeasible (after a retry with default settings); counted as infeasible.
        certificate: for the 'mp' backend, its answer checked against the closed form
            (:class:`Certificate`); None for the closed form.
        Nb: null basis (N, n, n - 3) (:func:`rrr_drake.allocation.null_basis`): tau =
            (J^T)^+ b + Nb mu.
    """

    t: np.ndarray
    tau: np.ndarray
    mu: np.ndarray
    pattern: np.ndarray
    cost: np.ndarray
    status: np.ndarray
    feasible: np.ndarray
    binding: np.ndarray
    solver: str
    method: str
    switches: list = field(default_factory=list)
    hold_pattern: bool = False
    B: np.ndarray | None = None
    tau_min: np.ndarray | None = None
    tau_max: np.ndarray | None = None
    preload: tuple | None = None
    tiebreak: float = 0.0
    solver_failures: int = 0
    certificate: Certificate | None = None
    Nb: np.ndarray | None = None
    reference: tuple[int, int, int] = (0, 1, 2)

    def __post_init__(self) -> None:
        N = self.t.shape[0]
        n = self.tau.shape[1] if self.tau.ndim == 2 else -1
        checks = {
            "tau": (self.tau, (N, n)),
            "mu": (self.mu, (N,) if n <= 4 else (N, n - 3)),
            "pattern": (self.pattern, (N,)),
            "cost": (self.cost, (N,)),
            "status": (self.status, (N,)),
            "feasible": (self.feasible, (N, 2**n)),
            "binding": (self.binding, (N,)),
        }
        for key, (a, shape) in checks.items():
            if np.shape(a) != shape:
                raise AllocationError(f"AllocationResult.{key}: shape {np.shape(a)}, want {shape}")
        if self.method not in METHODS:
            raise AllocationError(f"AllocationResult.method: unknown method {self.method!r}")

    @property
    def n(self) -> int:
        return int(self.tau.shape[1])

    @property
    def ok(self) -> np.ndarray:
        """(N,) bool, samples with a solution."""
        return self.status == "ok"

    @property
    def n_infeasible(self) -> int:
        return int(np.count_nonzero(self.status != "ok"))

    @property
    def patterns(self) -> tuple[str, ...]:
        """Pattern names in the column order of ``feasible``."""
        return sign_patterns(self.n)[0]
