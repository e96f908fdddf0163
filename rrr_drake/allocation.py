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

Constraints: every method except ``power-unbounded`` keeps each motor inside its sign pattern
and its torque limit, ``tau_min <= s_i tau_i <= tau_max``; all 2^n patterns are solved and the
feasible one of least cost is kept (ties: see :data:`TIE_RTOL`). ``power-unbounded`` solves the
same 2^n patterns with tau_min = 0 and no limit, whose union is the whole line. With the default
``tau_min = 0`` the union of the patterns is the box ``|tau_i| <= tau_max``, so min-norm inside
the limits is Eq. 19 exactly. ``tau_min > 0``
is the backlash dead band (no motor torque may come nearer to zero than that). The preload
constraint applies to ``power`` by default (``preload_min`` = 0.2 N m, the paper's value) and to
any other bounded method when ``preload_min`` is given.

Sign patterns are in :func:`sign_patterns` order: ``itertools.product('+-', repeat=n)``, so
pattern index p has s_i = -1 exactly where bit (n - i) of p is set (motor 1 is the most
significant bit): ``'++++'`` = 0, ``'+++-'`` = 1, ..., ``'----'`` = 15.

Backends: ``mp`` solves each (sample, pattern) with one Drake ``MathematicalProgram`` built once
and updated in place (coefficients per sample, bounds per pattern), with Clarabel, in torques
scaled to O(1) per sample; the ``closed-form`` backend intersects, on the line tau0 + mu B, one
interval in mu per bound and clamps the 1-D optimum into it, batched in numpy. Both give the
same answer to solver tolerance (tested on every sample and pattern). The solver decides which
patterns are feasible and where their optimum is; its answer is then put exactly on the segment
of its pattern (mu clipped to the segment, and onto an end within :data:`ACTIVE_TOL`), so that the
returned torques meet J^T tau = b and the bounds to rounding. Only n = 3 (tau is unique, mu = 0)
and n = 4 (one degree of redundancy) are supported. The cached programmes make ``mp`` calls
not thread-safe.

Infeasible samples (no pattern feasible) are a result: status 'infeasible', tau NaN, and
``binding`` names the pattern nearest to feasible and the two constraints that conflict.
"""

from __future__ import annotations

import itertools
import logging
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from rrr_drake.errors import AllocationError
from rrr_drake.mechanism import Mechanism
from rrr_drake.progress import Progress
from rrr_drake.screw import min_norm_torques

METHODS = ("min-norm", "weighted", "min-max", "power", "power-unbounded")
BACKENDS = ("mp", "closed-form")
PRELOAD_SIGNS = ("positive", "negative", "either")

#: The paper's lower bound on the internal force parameter, N m (Sec. 3.2, Eq. 33).
PAPER_PRELOAD_MIN = 0.2

#: Power tie-break: eps = TIEBREAK_REL * max_k,i (w_i thetadot_i^2) over the batch ((rad/s)^2).
#: Since B is orthogonal to tau0, eps tau^T tau adds eps mu^2 + const, so where the motors move
#: the unconstrained optimum mu* = -c / a becomes -c / (a + eps): a relative shift eps / a, below
#: 1e-6 of the peak; it decides only where every w_i thetadot_i^2 is below ~1e-6 of the peak
#: (rest-to-rest ends), where it makes the optimum unique (the min-norm point of the segment)
#: and continuous in t. When the whole batch is at rest, eps = 1 (rad/s)^2: plain min-norm.
TIEBREAK_REL = 1.0e-6

#: The contract on every returned ``ok`` sample: |J^T tau - b| and every bound violation are
#: below this (N, N m). The closed form meets it to rounding (~1e-14); MathematicalProgram
#: solutions are snapped onto the exact segment of their pattern (a move below the solver
#: tolerance, reported as ``max_snap``) so that they meet it too.
FEAS_TOL = 1.0e-9

#: Clarabel's stopping tolerances (tol_gap_abs, tol_gap_rel, tol_feas). The programmes are
#: scaled to O(1) (unit-norm objective weights, |tau| ~ 0.01-20 N m), so the torques come out
#: within ~1e-10 N m of the exact optimum (measured 4e-11 on the ``preload`` case).
SOLVER_TOL = 1.0e-10

#: A bound whose slope |s_i B_i| along the line is below this does not depend on mu (it is
#: checked on tau0 alone). |B| = 1, so this is far below any real component (~0.2-0.7 here).
ZERO_SLOPE = 1.0e-12

#: Patterns (and preload branches) whose selection keys (see :func:`_selection_key`: the
#: distance |mu - mu*| for quadratic objectives, the cost for min-max) differ by less than
#: TIE_RTOL times the sample's torque scale are tied, and the first in pattern order (then
#: branch order: positive before negative) wins. 1e-9 is ten times the relative error of a
#: Clarabel solution here (1e-10), so solver noise cannot flip a choice, e.g. between
#: mu = +0.2 and -0.2 at rest with preload sign 'either', or among the 16 patterns that all
#: contain tau = 0 at rest; the cost of a tie is below 1e-9 relative in mu.
TIE_RTOL = 1.0e-9

#: A constraint counts as binding (active) at the returned solution when its slack in mu is
#: below ACTIVE_TOL * (1 + |bound|) N m.
ACTIVE_TOL = 1.0e-8

#: A bound met to within ROUND_TOL times the sample's torque scale counts as met (and an
#: empty segment that short of closing counts as a point): rounding in (J^T)^+ b is ~1e-15
#: relative, so e.g. tau0_3 = -3e-15 N m where the exact torque is 0 does not rule out a pattern.
ROUND_TOL = 1.0e-12

#: Samples per block in the closed form (caps memory at a few tens of MB for any N).
CHUNK = 4096

SOLVER_NAME = "Clarabel"


# --------------------------------------------------------------------------- helpers


def sign_patterns(n: int) -> tuple[tuple[str, ...], np.ndarray]:
    """All 2^n sign patterns in the documented order: (names like '-+-+', S (2^n, n) of +-1)."""
    names = tuple("".join(p) for p in itertools.product("+-", repeat=n))
    S = np.array([[1.0 if c == "+" else -1.0 for c in p] for p in names])
    return names, S


def pattern_index(pattern: str) -> int:
    """Index of a pattern string in :func:`sign_patterns` order."""
    if not pattern or any(c not in "+-" for c in pattern):
        raise AllocationError(f"sign pattern {pattern!r}: expected a string of '+' and '-'")
    return int("".join("1" if c == "-" else "0" for c in pattern), 2)


def null_direction(J: np.ndarray) -> np.ndarray:
    """Unit null direction B of J^T per sample, sign fixed by det([J B]) > 0.

    B_i is the cofactor of the last column of [J B] (the signed 3x3 minor of J without row i),
    normalised, so ``det([J B]) = |cofactor vector| > 0`` and B is continuous in J.

    Args:
        J: (N, 4, 3) Jacobians (theta_dot = J xi_p).

    Returns:
        B (N, 4), J^T B = 0, |B| = 1.

    Raises:
        AllocationError: J is not (N, 4, 3) or is rank deficient at a sample.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim == 2:
        J = J[None]
    if J.ndim != 3 or J.shape[2] != 3:
        raise AllocationError(f"null_direction: J must be (N, n, 3), got shape {J.shape}")
    n = J.shape[1]
    if n != 4:
        raise AllocationError(
            f"null_direction: J^T has a one-dimensional null space only for n = 4 chains, "
            f"got n = {n}"
        )
    C = np.stack(
        [(-1.0) ** (i + n - 1) * np.linalg.det(np.delete(J, i, axis=1)) for i in range(n)],
        axis=-1,
    )
    norm = np.linalg.norm(C, axis=1)
    scale = np.abs(J).max(axis=(1, 2)) ** 3
    bad = ~(norm > 1e-12 * scale)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise AllocationError(f"null_direction: J is rank deficient at sample {k}")
    return C / norm[:, None]


def _trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """Quadrature weights w with sum(w f) = trapezoid integral of f over t."""
    if t.shape[0] < 2:
        return np.ones_like(t)
    dt = np.diff(t)
    w = np.zeros_like(t)
    w[:-1] += dt / 2
    w[1:] += dt / 2
    return w


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class AllocationResult:
    """Allocated torques along N samples.

    Attributes:
        t: sample times (N,), s (the sample index when none was given).
        tau: motor torques (N, n), N m; NaN at infeasible samples.
        mu: preload mu = B^T tau (N,), N m (0 for n = 3, which has no null direction).
        pattern: chosen sign pattern per sample, e.g. '-+-+' ('' where infeasible).
        cost: the minimised objective at tau (N,): N^2 m^2 (min-norm, weighted), N m (min-max),
            W^2 (power, including the tie-break term); NaN where infeasible.
        status: 'ok' or 'infeasible' per sample.
        feasible: (N, 2^n) which patterns (in :func:`sign_patterns` order) are feasible.
        binding: per sample; 'ok' samples: the constraints active at tau ('' if none);
            infeasible samples: the pattern nearest to feasible and the constraints that conflict.
        solver: the solver name ('Clarabel', or 'closed form').
        method: the allocation method.
        switches: hold mode: (t, from_pattern, to_pattern) at each pattern change (t = first
            sample of the new pattern); per-sample mode: the pattern changes of the choice.
        hold_pattern: whether one pattern was held (fewest switches) rather than chosen per sample.
        B: null directions (N, n) (zeros for n = 3).
        tau_min, tau_max: the bounds used (n,), N m (0 and inf for power-unbounded).
        preload: the preload constraint used: (mu_min, sign), or None.
        tiebreak: eps of the power tie-break, (rad/s)^2 (0 for other methods).
        max_snap: largest move of a solver solution onto the exact segment of its pattern, N m.
        solver_failures: number of (sample, pattern) solves that ended neither solved nor
            infeasible (after a retry with default settings); counted as infeasible.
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
    max_snap: float = 0.0
    solver_failures: int = 0

    def __post_init__(self) -> None:
        N = self.t.shape[0]
        n = self.tau.shape[1] if self.tau.ndim == 2 else -1
        checks = {
            "tau": (self.tau, (N, n)),
            "mu": (self.mu, (N,)),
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


@dataclass(frozen=True)
class PatternSolutions:
    """The optimum of every (sample, pattern) sub-problem, before the choice of pattern.

    Attributes:
        tau: (N, P, n) torques as the backend returned them (raw solver output for 'mp'),
            NaN where infeasible.
        mu: (N, P) B^T tau, NaN where infeasible.
        mu_exact: (N, P) mu clipped onto the exact segment of the pattern (what is returned).
        cost: (N, P) objective of ``tau``, inf where infeasible.
        feasible: (N, P) bool, the backend's verdict.
        usable: (N, P) bool, feasible and the exact segment is not empty.
        branch: (N, P) index of the preload branch used (for preload sign 'either').
        failed: (N, P) bool, solves that ended neither solved nor infeasible.
        names: pattern names.
        solver: solver name.
    """

    tau: np.ndarray
    mu: np.ndarray
    mu_exact: np.ndarray
    cost: np.ndarray
    feasible: np.ndarray
    usable: np.ndarray
    branch: np.ndarray
    failed: np.ndarray
    names: tuple[str, ...]
    solver: str


# --------------------------------------------------------------------------- set-up


@dataclass(frozen=True)
class _Setup:
    method: str
    n: int
    names: tuple[str, ...]
    S: np.ndarray  # (P, n)
    lb: np.ndarray  # (P, n) bounds on tau in each pattern
    ub: np.ndarray
    tau_min: np.ndarray  # (n,)
    tau_max: np.ndarray
    branches: tuple[tuple[float, float], ...]  # mu intervals, one per preload branch
    preload: tuple | None
    q: np.ndarray | None  # (N, n) diagonal objective weights; None for min-max
    tiebreak: float
    J: np.ndarray
    b: np.ndarray
    tau0: np.ndarray
    B: np.ndarray
    t: np.ndarray
    scale: np.ndarray  # (N,) torque scale, see torque_scale
    mu_star: np.ndarray  # (N,) unconstrained optimum of a quadratic objective on the line

    @property
    def minmax(self) -> bool:
        return self.method == "min-max"

    @property
    def has_preload(self) -> bool:
        return self.preload is not None


def _limits(value, n: int, what: str) -> np.ndarray:
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise AllocationError(f"{what}: expected a number or {n} numbers, got {value!r}") from None
    if np.any(np.isnan(a)):
        raise AllocationError(f"{what}: NaN given")
    return a


def _prepare(
    mech: Mechanism,
    J,
    b,
    theta_dot,
    *,
    method: str,
    tau_min,
    tau_max,
    preload_min,
    preload_sign: str,
    weights,
    t,
    tiebreak,
) -> _Setup:
    if method not in METHODS:
        raise AllocationError(
            f"unknown allocation method {method!r} (methods: {', '.join(METHODS)})"
        )
    if preload_sign not in PRELOAD_SIGNS:
        raise AllocationError(
            f"preload sign {preload_sign!r}: expected one of {', '.join(PRELOAD_SIGNS)}"
        )
    n = mech.n
    if n not in (3, 4):
        raise AllocationError(
            f"{mech.name}: allocation supports 3 or 4 chains (at most one degree of actuation "
            f"redundancy), got {n}"
        )
    # C order: the per-sample rows handed to the MathematicalProgram bindings must be
    # contiguous, or every coefficient update copies through a strided view (2x slower).
    J = np.ascontiguousarray(J, dtype=float)
    b = np.ascontiguousarray(b, dtype=float)
    theta_dot = np.ascontiguousarray(theta_dot, dtype=float)
    if J.ndim != 3 or J.shape[1:] != (n, 3):
        raise AllocationError(f"{mech.name}: J must be (N, {n}, 3), got shape {J.shape}")
    N = J.shape[0]
    if N < 1:
        raise AllocationError(f"{mech.name}: no samples to allocate")
    if b.shape != (N, 3):
        raise AllocationError(f"{mech.name}: b must be ({N}, 3), got shape {b.shape}")
    if theta_dot.shape != (N, n):
        raise AllocationError(
            f"{mech.name}: theta_dot must be ({N}, {n}), got shape {theta_dot.shape}"
        )
    for name, a in (("J", J), ("b", b), ("theta_dot", theta_dot)):
        bad = np.flatnonzero(~np.isfinite(a.reshape(N, -1)).all(axis=1))
        if bad.size:
            raise AllocationError(f"{mech.name}: {name} is not finite at sample {bad[0]}")
    if t is None:
        t = np.arange(N, dtype=float)
    t = np.asarray(t, dtype=float).reshape(-1)
    if t.shape != (N,):
        raise AllocationError(f"{mech.name}: t must have {N} samples, got {t.shape[0]}")

    # Bounds.
    unbounded = method == "power-unbounded"
    if unbounded:
        if np.any(np.asarray(tau_min, dtype=float) != 0.0) or tau_max is not None:
            raise AllocationError("power-unbounded takes no torque bounds (use method 'power')")
        if preload_min not in (None, 0, 0.0):
            raise AllocationError("power-unbounded takes no preload (use method 'power')")
        tmin = np.zeros(n)
        tmax = np.full(n, np.inf)
    else:
        tmin = _limits(tau_min, n, "tau_min")
        tmax = _limits(mech.torque_limits if tau_max is None else tau_max, n, "tau_max")
        if np.any(tmin < 0):
            raise AllocationError(
                f"tau_min = {tmin.min():g} N m: must be >= 0 (it is a magnitude: the dead band "
                "kept from zero torque)"
            )
        if np.any(tmax <= 0):
            raise AllocationError(f"tau_max = {tmax.min():g} N m: torque limits must be positive")
        if np.any(tmin > tmax):
            i = int(np.argmax(tmin > tmax))
            raise AllocationError(
                f"motor {i + 1}: tau_min = {tmin[i]:g} N m exceeds tau_max = {tmax[i]:g} N m"
            )

    # Preload.
    if preload_min is None:
        mu_min = PAPER_PRELOAD_MIN if method == "power" else 0.0
    else:
        try:
            mu_min = float(preload_min)
        except (TypeError, ValueError):
            raise AllocationError(f"preload_min: expected a number, got {preload_min!r}") from None
        if not np.isfinite(mu_min) or mu_min < 0:
            raise AllocationError(
                f"preload_min = {preload_min!r} N m: must be a finite number >= 0 "
                "(use preload_sign for the direction)"
            )
    if mu_min > 0 and n == 3:
        raise AllocationError(
            f"{mech.name}: a {n}-chain mechanism has no internal force to preload (no actuation "
            "redundancy); use preload_min = 0 (--preload-min 0)"
        )
    if mu_min > 0:
        preload = (mu_min, preload_sign)
        branches = {
            "positive": ((mu_min, np.inf),),
            "negative": ((-np.inf, -mu_min),),
            "either": ((mu_min, np.inf), (-np.inf, -mu_min)),
        }[preload_sign]
    else:
        preload = None
        branches = ((-np.inf, np.inf),)

    # Objective weights.
    if weights is not None and method in ("min-norm", "min-max"):
        raise AllocationError(
            f"method {method!r} takes no weights (use 'weighted' or 'power' for a weighted cost)"
        )
    w = np.ones(n) if weights is None else _limits(weights, n, "weights")
    if np.any(~np.isfinite(w)) or np.any(w <= 0):
        raise AllocationError(f"weights {w.tolist()}: must be finite and positive")
    eps = 0.0
    if method in ("power", "power-unbounded"):
        p2 = w * theta_dot**2
        if tiebreak is None:
            peak = float(p2.max())
            eps = TIEBREAK_REL * peak if peak > 0 else 1.0
        else:
            eps = float(tiebreak)
            if not (np.isfinite(eps) and eps > 0):
                raise AllocationError(f"tiebreak = {tiebreak!r}: must be finite and positive")
        q = p2 + eps
    elif method == "min-max":
        q = None
    else:
        q = np.broadcast_to(w, (N, n))

    names, S = sign_patterns(n)
    lb = np.where(S > 0, tmin, -tmax)
    ub = np.where(S > 0, tmax, -tmin)
    tau0 = min_norm_torques(J, b)
    B = null_direction(J) if n == 4 else np.zeros((N, n))
    # Torque scale: max(|tau0|_inf, mu_min, max tau_min), 1 where all are 0.
    floor = max(preload[0] if preload else 0.0, float(tmin.max()))
    scale = np.maximum(np.abs(tau0).max(axis=1), floor)
    scale = np.where(scale > 0, scale, 1.0)
    # On the line a quadratic objective is a (mu - mu*)^2 + const, a = B^T Q B,
    # mu* = -B^T Q tau0 / a (0 for n = 3, where B = 0).
    mu_star = np.zeros(N)
    if q is not None:
        a = (q * B * B).sum(-1)
        c = (q * B * tau0).sum(-1)
        mu_star = np.divide(-c, a, out=mu_star, where=a > 0)
    return _Setup(
        method=method,
        n=n,
        names=names,
        S=S,
        lb=lb,
        ub=ub,
        tau_min=tmin,
        tau_max=tmax,
        branches=branches,
        preload=preload,
        q=q,
        tiebreak=eps,
        J=J,
        b=b,
        tau0=tau0,
        B=B,
        t=t,
        scale=scale,
        mu_star=mu_star,
    )


def _cost(setup: _Setup, tau: np.ndarray) -> np.ndarray:
    """The objective of ``tau`` (N, ..., n)."""
    if setup.minmax:
        return np.abs(tau).max(axis=-1)
    q = setup.q.reshape(setup.q.shape[:1] + (1,) * (tau.ndim - 2) + setup.q.shape[1:])
    return (q * tau**2).sum(axis=-1)


def _cost_on_line(setup: _Setup, mu: np.ndarray) -> np.ndarray:
    """A quadratic objective at tau0 + mu B for mu (N, ...): c0 + 2 c1 mu + c2 mu^2."""
    q, B, tau0 = setup.q, setup.B, setup.tau0
    c0, c1, c2 = ((q * tau0 * tau0).sum(-1), (q * B * tau0).sum(-1), (q * B * B).sum(-1))
    c0, c1, c2 = (_expand(c, mu.ndim) for c in (c0, c1, c2))
    return c0 + mu * (2 * c1 + mu * c2)


# --------------------------------------------------------------------------- the exact segments


@dataclass(frozen=True)
class _Segments:
    """Feasible mu-interval per (sample, pattern, branch) on the line tau0 + mu B."""

    lo: np.ndarray  # (N, P, nb)
    hi: np.ndarray
    nviol: np.ndarray  # (N, P) bounds that do not depend on mu and fail on tau0
    excess: np.ndarray  # (N, P) by how much in total, N m
    slack: np.ndarray  # (N, 1, 1) rounding allowance, N m

    @property
    def ok(self) -> np.ndarray:
        return (self.nviol == 0)[..., None] & (self.lo <= self.hi + self.slack)


def _motor_bounds(setup: _Setup, tau0: np.ndarray, B: np.ndarray, S: np.ndarray):
    """Per motor, the interval in mu of tau_min <= s_i (tau0_i + mu B_i) <= tau_max.

    Args broadcast to (..., n), or (N, n, 1) with S = (+1, -1) for both signs of every motor
    (then the outputs are (N, n, 2)). Returns lower, upper (..., n) (the lower end comes from the
    tau_min bound where s_i B_i > 0 and from tau_max where s_i B_i < 0), the mask ``pos`` of
    s_i B_i > 0, the mask ``flat`` of |s_i B_i| <= ZERO_SLOPE, and the shortfalls of the two
    bounds on tau0 (used where flat).
    """
    alpha = tau0 * S  # s_i tau0_i
    beta = B * S  # s_i B_i
    pos = beta > ZERO_SLOPE
    neg = beta < -ZERO_SLOPE
    flat = ~(pos | neg)
    per_sign = tau0.ndim == 3  # (N, n, 1) data against S = (+1, -1): motors on axis 1
    tmin = setup.tau_min[:, None] if per_sign else setup.tau_min
    tmax = setup.tau_max[:, None] if per_sign else setup.tau_max
    short_min = tmin - alpha
    short_max = alpha - tmax
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / beta
        r_min = short_min * inv  # where s_i tau_i = tau_min
        r_max = -short_max * inv  # where s_i tau_i = tau_max
    lower = np.where(pos, r_min, np.where(neg, r_max, -np.inf))
    upper = np.where(pos, r_max, np.where(neg, r_min, np.inf))
    return lower, upper, pos, flat, short_min, short_max


def _over_patterns(X: np.ndarray, op) -> np.ndarray:
    """Combine per-motor, per-sign values X (N, n, 2) into (N, 2^n) over the sign patterns.

    Pattern p takes sign index (0 = '+', 1 = '-') of motor i from bit n - 1 - i of p, so the
    outer combination in C order is :func:`sign_patterns` order.
    """
    N, n, _ = X.shape
    out = X[:, 0, :].reshape((N, 2) + (1,) * (n - 1))
    for i in range(1, n):
        shape = [N] + [1] * n
        shape[1 + i] = 2
        out = op(out, X[:, i, :].reshape(shape))
    return out.reshape(N, 2**n)


def _segments_block(setup: _Setup, sl: slice) -> _Segments:
    # A motor's bound on mu depends on its own sign only: compute (N, n, 2), then combine.
    sgn = np.array([1.0, -1.0])
    lower, upper, _, flat, short_min, short_max = _motor_bounds(
        setup, setup.tau0[sl, :, None], setup.B[sl, :, None], sgn
    )
    lo_m, hi_m = _over_patterns(lower, np.maximum), _over_patterns(upper, np.minimum)
    lo = np.stack([np.maximum(lo_m, mlo) for mlo, _ in setup.branches], -1)
    hi = np.stack([np.minimum(hi_m, mhi) for _, mhi in setup.branches], -1)
    slack = ROUND_TOL * setup.scale[sl, None, None]
    ex = np.where(flat, np.maximum(short_min, 0.0) + np.maximum(short_max, 0.0), 0.0)
    ex = np.where(ex > slack, ex, 0.0)  # (N, n, 2), at most one of the two bounds fails
    return _Segments(
        lo=lo,
        hi=hi,
        nviol=_over_patterns((ex > 0).astype(np.int64), np.add),
        excess=_over_patterns(ex, np.add),
        slack=slack,
    )


def _segments(setup: _Setup) -> _Segments:
    """The exact segments of every (sample, pattern, branch), in blocks of CHUNK samples."""
    N = setup.J.shape[0]
    parts = [_segments_block(setup, slice(k, min(k + CHUNK, N))) for k in range(0, N, CHUNK)]
    if len(parts) == 1:
        return parts[0]
    return _Segments(
        *(np.concatenate([getattr(p, f) for p in parts]) for f in _Segments.__dataclass_fields__)
    )


def _constraint_ids(setup: _Setup, k: np.ndarray, p: np.ndarray, br: np.ndarray):
    """Which constraint sets each end of the segment of (sample k, pattern p, branch br).

    Ids: i < n the tau_min bound of motor i + 1, n + i its tau_max bound, 2n mu >= lower end of
    the preload branch, 2n + 1 mu <= its upper end. Returns (lo_id, hi_id), arrays like k.
    """
    n = setup.n
    lower, upper, pos, _, _, _ = _motor_bounds(setup, setup.tau0[k], setup.B[k], setup.S[p])
    i_lo, i_hi = np.argmax(lower, -1), np.argmin(upper, -1)
    lo_m = np.take_along_axis(lower, i_lo[..., None], -1)[..., 0]
    hi_m = np.take_along_axis(upper, i_hi[..., None], -1)[..., 0]
    pos_lo = np.take_along_axis(pos, i_lo[..., None], -1)[..., 0]
    pos_hi = np.take_along_axis(pos, i_hi[..., None], -1)[..., 0]
    br_b = np.array(setup.branches)[br]  # (..., 2)
    lo_id = np.where(br_b[..., 0] > lo_m, 2 * n, np.where(pos_lo, i_lo, n + i_lo))
    hi_id = np.where(br_b[..., 1] < hi_m, 2 * n + 1, np.where(pos_hi, n + i_hi, i_hi))
    return lo_id, hi_id


def torque_scale(setup: _Setup) -> np.ndarray:
    """Torque scale per sample, N m: max(|tau0|_inf, mu_min, max tau_min), 1 where all are 0.

    The MathematicalProgram is solved in tau / scale; ties are judged relative to it.
    """
    return setup.scale


def _expand(a: np.ndarray, ndim: int) -> np.ndarray:
    """(N, ...) per-sample data with singleton axes up to ``ndim`` (before its own axes)."""
    return a.reshape(a.shape[:1] + (1,) * (ndim - 1) + a.shape[1:])


def _selection_key(setup: _Setup, mu: np.ndarray) -> np.ndarray:
    """What the choice of pattern minimises, for mu (N, ...) on the exact segments.

    On the line every quadratic objective is a (mu - mu*)^2 + const with the same a and mu*, so
    ordering by cost is ordering by |mu - mu*|, which is first order in mu (cost differences
    are second order and would resolve torques only to sqrt(rounding)). For min-max the key
    is the cost itself, max_i |tau0_i + mu B_i| (first order already).
    """
    if not setup.minmax:
        return np.abs(mu - _expand(setup.mu_star, mu.ndim))
    return np.abs(_on_line(setup, mu)).max(axis=-1)


def _on_line(setup: _Setup, mu: np.ndarray) -> np.ndarray:
    """tau0 + mu B for mu (N, ...), shape (N, ..., n)."""
    return _expand(setup.tau0, mu.ndim) + mu[..., None] * _expand(setup.B, mu.ndim)


def _candidates(setup: _Setup, mu: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Mask of the best entries along the last axis: least key, keys within TIE_RTOL * scale."""
    key = np.where(ok, _selection_key(setup, np.where(ok, mu, 0.0)), np.inf)
    kmin = key.min(axis=-1, keepdims=True)
    return ok & (key <= kmin + TIE_RTOL * _expand(setup.scale, mu.ndim))


def _select(setup: _Setup, mu: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best index along the last axis (:func:`_candidates`); among ties the first wins."""
    cand = _candidates(setup, mu, ok)
    return np.argmax(cand, axis=-1), cand.any(axis=-1)


def _continue_ties(setup: _Setup, mu: np.ndarray, ok: np.ndarray, br: np.ndarray) -> np.ndarray:
    """Preload sign 'either': where both branches tie (mu* = 0 at rest), take the branch of
    the nearest sample without a tie, so that mu does not jump from +mu_min to -mu_min between
    a rest sample and its neighbour. (N, P) branch indices in, the same out."""
    cand = _candidates(setup, mu, ok)
    tie = cand.sum(axis=-1) > 1
    if not tie.any() or tie.all():
        return br
    N = br.shape[0]
    idx = np.where(~tie, np.arange(N)[:, None], -1)
    prev = np.maximum.accumulate(idx, axis=0)  # last untied sample at or before k
    nxt = np.where(~tie, np.arange(N)[:, None], N)
    nxt = np.minimum.accumulate(nxt[::-1], axis=0)[::-1]  # first untied at or after k
    k = np.arange(N)[:, None]
    use_prev = (prev >= 0) & ((nxt >= N) | (k - prev <= nxt - k))
    src = np.where(use_prev, prev, np.where(nxt < N, nxt, k))
    cols = np.arange(br.shape[1])[None, :]
    filled = br[src, cols]
    # keep a filled branch only where it is one of the tied candidates of this sample
    usable_fill = np.take_along_axis(cand, filled[..., None], -1)[..., 0]
    return np.where(tie & usable_fill, filled, br)


def _closed_form_block(setup: _Setup, seg: _Segments, sl: slice) -> np.ndarray:
    """Closed-form optimal mu of every (sample, pattern, branch) for the samples ``sl``."""
    lo, hi = seg.lo[sl], seg.hi[sl]
    if setup.minmax:
        # In pattern s, |tau_i| = s_i tau_i = alpha_i + beta_i mu on the segment (tau_min >= 0);
        # the minimum of this max of lines over [lo, hi] is at a crossing of two lines or an end.
        alpha = setup.tau0[sl, None, :] * setup.S[None]
        beta = setup.B[sl, None, :] * setup.S[None]
        cands = [np.zeros(alpha.shape[:2])]
        for i, j in itertools.combinations(range(setup.n), 2):
            d = beta[..., i] - beta[..., j]
            with np.errstate(divide="ignore", invalid="ignore"):
                cands.append(
                    np.where(np.abs(d) > ZERO_SLOPE, (alpha[..., j] - alpha[..., i]) / d, 0.0)
                )
        C = np.stack(cands, -1)[:, :, None, :]  # (N, P, 1, c)
        ends = [np.where(np.isfinite(x), x, 0.0)[..., None] for x in (lo, hi)]
        C = np.concatenate([np.broadcast_to(C, lo.shape + C.shape[-1:])] + ends, -1)
        with np.errstate(invalid="ignore"):
            C = np.clip(C, lo[..., None], hi[..., None])  # (N, P, nb, c), all on the segment
        g = (alpha[:, :, None, None, :] + beta[:, :, None, None, :] * C[..., None]).max(-1)
        return np.take_along_axis(C, np.argmin(g, axis=-1)[..., None], -1)[..., 0]
    with np.errstate(invalid="ignore"):
        return np.clip(setup.mu_star[sl, None, None], lo, hi)


def _solve_closed_form(setup: _Setup, seg: _Segments) -> np.ndarray:
    """mu (N, P, nb) of every sub-problem (NaN where the segment is empty)."""
    N = setup.J.shape[0]
    mu = np.concatenate(
        [_closed_form_block(setup, seg, slice(k, min(k + CHUNK, N))) for k in range(0, N, CHUNK)]
    )
    return np.where(seg.ok, mu, np.nan)


# --------------------------------------------------------------------------- MathematicalProgram


class _Program:
    """One MathematicalProgram for a (n, objective, preload) shape, reused for every solve.

    Decision variables tau (n) (and the epigraph t for min-max). Bindings, updated in place:
    ``eq`` J^T tau = b (per sample), ``cost`` 0.5 tau^T Q tau (per sample), ``pre`` the preload
    row B^T tau in [lo, hi] (per sample and branch) and ``box`` the pattern bounds (per pattern).
    """

    def __init__(self, n: int, minmax: bool, preload: bool) -> None:
        from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions

        prog = MathematicalProgram()
        tau = prog.NewContinuousVariables(n, "tau")
        self.eq = prog.AddLinearEqualityConstraint(np.zeros((3, n)), np.zeros(3), tau).evaluator()
        self.box = prog.AddBoundingBoxConstraint(-np.ones(n), np.ones(n), tau).evaluator()
        self.pre = None
        if preload:
            self.pre = prog.AddLinearConstraint(np.ones((1, n)), [0.0], [np.inf], tau).evaluator()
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
        for key in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
            self.options.SetOption(sid, key, SOLVER_TOL)
        # The KKT systems are 4-8 dimensional and O(1)-scaled: iterative refinement changed
        # no digit of the torques here and costs a quarter of the time; retried with it on
        # (Clarabel's defaults) whenever a solve ends neither solved nor infeasible.
        self.options.SetOption(sid, "iterative_refinement_enable", 0)
        self.fallback = SolverOptions()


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


def _solve_mp(setup: _Setup) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (sample, pattern, branch) with the reused MathematicalProgram: tau, ok, failed."""
    from pydrake.solvers import SolutionResult

    success = SolutionResult.kSolutionFound
    infeasible = (SolutionResult.kInfeasibleConstraints, SolutionResult.kInfeasibleOrUnbounded)
    N, n = setup.J.shape[0], setup.n
    P, nb = len(setup.names), len(setup.branches)
    prg = _program(n, setup.minmax, setup.has_preload)
    solve, prog, opts = prg.solver.Solve, prg.prog, prg.options
    box = prg.box
    X = np.full((N, P, nb, n), np.nan)
    failed = np.zeros((N, P, nb), dtype=bool)
    # Torques are scaled to O(1) per sample (tau = s tau'), so that Clarabel's absolute
    # tolerances and the multipliers of active bounds are O(1) too; the Hessian is scaled to
    # max 1 (same minimiser). Everything per sample is prepared here, outside the loop.
    s = setup.scale
    Jt = np.ascontiguousarray(np.swapaxes(setup.J, 1, 2))
    bs = setup.b / s[:, None]
    LB = setup.lb[None] / s[:, None, None]  # (N, P, n)
    UB = setup.ub[None] / s[:, None, None]
    BR = np.array(setup.branches)[None] / s[:, None, None]  # (N, nb, 2)
    BRlo, BRhi = BR[..., :1].copy(), BR[..., 1:].copy()
    Brow = setup.B[:, None, :].copy()  # (N, 1, n)
    zeros = np.zeros(n)
    per_sample_q = prg.cost is not None and setup.method not in ("min-norm", "weighted")
    if prg.cost is not None:
        qn = setup.q / setup.q.max(axis=1, keepdims=True)
        Q = qn[:, :, None] * np.eye(n)  # (N, n, n)
        if not per_sample_q:
            prg.cost.UpdateCoefficients(Q[0], zeros, 0.0, True)
    eq_update = prg.eq.UpdateCoefficients
    set_box = box.set_bounds
    pre = prg.pre
    with _quiet_drake(), Progress(N, f"allocate ({SOLVER_NAME}, {P * nb} solves/sample)") as bar:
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
                    if status == success:
                        X[k, p, br] = sk * r.get_x_val()[:n]
                    elif status not in infeasible:
                        r = solve(prog, None, prg.fallback)
                        status = r.get_solution_result()
                        failed[k, p, br] = status != success and status not in infeasible
                        if status == success:
                            X[k, p, br] = sk * r.get_x_val()[:n]
            if k % 64 == 63:
                bar.update(64)
        bar.update(N % 64)
    return X, ~np.isnan(X[..., 0]), failed


def solve_patterns(
    mech: Mechanism,
    J: np.ndarray,
    b: np.ndarray,
    theta_dot: np.ndarray,
    *,
    method: str = "min-norm",
    tau_min=0.0,
    tau_max=None,
    preload_min: float | None = None,
    preload_sign: str = "positive",
    weights=None,
    backend: str = "mp",
    t=None,
    tiebreak: float | None = None,
) -> PatternSolutions:
    """The optimum of every sign pattern at every sample (arguments as :func:`allocate`)."""
    setup = _prepare(
        mech, J, b, theta_dot, method=method, tau_min=tau_min, tau_max=tau_max,
        preload_min=preload_min, preload_sign=preload_sign, weights=weights, t=t,
        tiebreak=tiebreak,
    )  # fmt: skip
    return _solve(setup, backend)


def _solve(setup: _Setup, backend: str, seg: _Segments | None = None) -> PatternSolutions:
    """Solve every pattern with ``backend``, snap onto the exact segments, pick the branch."""
    seg = _segments(setup) if seg is None else seg
    if backend == "mp":
        X, ok, failed = _solve_mp(setup)
        mu = np.einsum("npbi,ni->npb", np.where(ok[..., None], X, 0.0), setup.B)
        mu = np.where(ok, mu, np.nan)
        solver = SOLVER_NAME
    elif backend == "closed-form":
        mu = _solve_closed_form(setup, seg)
        ok = seg.ok
        failed = np.zeros_like(ok)
        X = None
        solver = "closed form"
    else:
        raise AllocationError(f"unknown backend {backend!r} (backends: {', '.join(BACKENDS)})")
    usable = ok & seg.ok
    with np.errstate(invalid="ignore"):
        mu_exact = np.where(usable, np.clip(mu, seg.lo, seg.hi), np.nan)
    br, _ = _select(setup, mu_exact, usable)
    if len(setup.branches) > 1:
        br = _continue_ties(setup, mu_exact, usable, br)
    take = br[..., None]

    def pick(a):
        return np.take_along_axis(a, take, 2)[..., 0]

    mu_p = pick(mu)
    ok_p = pick(ok)
    if X is None:
        tau = _on_line(setup, mu_p)
        cost = _cost_on_line(setup, mu_p) if not setup.minmax else _cost(setup, tau)
    else:
        tau = np.take_along_axis(X, take[..., None], 2)[:, :, 0]
        cost = _cost(setup, tau)
    return PatternSolutions(
        tau=tau,
        mu=mu_p,
        mu_exact=pick(mu_exact),
        cost=np.where(ok_p, cost, np.inf),
        feasible=ok.any(axis=2),
        usable=pick(usable),
        branch=br,
        failed=failed.any(axis=2),
        names=setup.names,
        solver=solver,
    )


# --------------------------------------------------------------------------- choice of pattern


def _hold_path(ok: np.ndarray, cost: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Fewest pattern switches, then least total sum_k w_k cost_k, over samples x patterns.

    Samples where no pattern is feasible are skipped (a change across them counts as a switch).
    Returns the pattern index per sample (-1 where none is feasible).
    """
    N, P = ok.shape
    rows = np.flatnonzero(ok.any(axis=1))
    path = np.full(N, -1)
    if rows.size == 0:
        return path
    big = N + 1
    wc = np.where(ok, cost * w[:, None], np.inf)
    sw = np.where(ok[rows[0]], 0, big)
    tot = wc[rows[0]].copy()
    back = np.zeros((rows.size, P), dtype=int)
    stay = 1 - np.eye(P, dtype=int)
    for j in range(1, rows.size):
        k = rows[j]
        cand_sw = sw[:, None] + stay  # (from, to)
        best = cand_sw.min(axis=0)
        cand_tot = np.where(cand_sw == best, tot[:, None], np.inf)
        arg = np.argmin(cand_tot, axis=0)
        back[j] = arg
        sw = np.where(ok[k], best, big)
        tot = np.where(ok[k], cand_tot[arg, np.arange(P)] + wc[k], np.inf)
    end_sw = sw.min()
    p = int(np.argmin(np.where(sw == end_sw, tot, np.inf)))
    for j in range(rows.size - 1, -1, -1):
        path[rows[j]] = p
        p = int(back[j, p])
    return path


def _labels(setup: _Setup) -> np.ndarray:
    """Constraint labels, (P, nb, 2n + 2) strings, by constraint id (see :class:`_Segments`)."""
    n, P, nb = setup.n, len(setup.names), len(setup.branches)
    L = np.empty((P, nb, 2 * n + 2), dtype=object)
    for p in range(P):
        s = setup.S[p]
        for br, (mlo, mhi) in enumerate(setup.branches):
            for i in range(n):
                lo, hi = setup.tau_min[i], setup.tau_max[i]
                L[p, br, i] = f"tau_{i + 1}>={lo:g}" if s[i] > 0 else f"tau_{i + 1}<={-lo:g}"
                L[p, br, n + i] = f"tau_{i + 1}<={hi:g}" if s[i] > 0 else f"tau_{i + 1}>={-hi:g}"
            L[p, br, 2 * n] = f"mu>={mlo:g}"
            L[p, br, 2 * n + 1] = f"mu<={mhi:g}"
    return L


def _diagnose(setup: _Setup, seg: _Segments, k: int, L: np.ndarray) -> str:
    """Why no pattern is feasible at sample k: the nearest-to-feasible pattern's conflict."""
    gap = np.where(seg.nviol[k][:, None] > 0, np.inf, seg.lo[k] - seg.hi[k])  # (P, nb)
    excess = np.broadcast_to(seg.excess[k][:, None], gap.shape)
    order = np.lexsort((gap.ravel(), excess.ravel()))
    p, br = np.unravel_index(order[0], gap.shape)
    name = setup.names[p]
    if seg.nviol[k, p] > 0:
        n = setup.n
        _, _, _, flat, short_min, short_max = _motor_bounds(
            setup, setup.tau0[k], setup.B[k], setup.S[p]
        )
        slack = seg.slack[k, 0, 0]
        ids = [i for i in range(n) if flat[i] and short_min[i] > slack]
        ids += [n + i for i in range(n) if flat[i] and short_max[i] > slack]
        parts = [f"tau_{i % n + 1}={setup.tau0[k, i % n]:.6g} breaks {L[p, br, i]}" for i in ids]
        return f"no pattern feasible; nearest {name}: " + " and ".join(parts)
    lo_id, hi_id = _constraint_ids(setup, np.array(k), np.array(p), np.array(br))
    lo_l, hi_l = L[p, br, int(lo_id)], L[p, br, int(hi_id)]
    return (
        f"no pattern feasible; nearest {name}: {lo_l} conflicts with {hi_l} "
        f"(gap {gap[p, br]:.3g} N m in mu)"
    )


def allocate(
    mech: Mechanism,
    J: np.ndarray,
    b: np.ndarray,
    theta_dot: np.ndarray,
    *,
    method: str = "min-norm",
    tau_min=0.0,
    tau_max=None,
    preload_min: float | None = None,
    preload_sign: str = "positive",
    weights=None,
    hold_pattern: bool = False,
    backend: str = "mp",
    t=None,
    tiebreak: float | None = None,
) -> AllocationResult:
    """Allocate motor torques with J^T tau = b along N samples.

    Args:
        mech: the mechanism (n = 3 or 4 chains).
        J: (N, n, 3) Jacobians; b: (N, 3) platform wrenches; theta_dot: (N, n) motor rates.
        method: one of :data:`METHODS` (see the module docstring).
        tau_min: dead band, N m, scalar or (n,): tau_min <= s_i tau_i in pattern s (>= 0).
        tau_max: torque limits, N m, scalar or (n,); default ``mech.torque_limits``.
        preload_min: mu_min, N m; default 0.2 (the paper's) for 'power', none for the others;
            0 disables the preload constraint.
        preload_sign: 'positive' (mu >= mu_min), 'negative' (mu <= -mu_min) or 'either'
            (the better of the two, two solves per pattern).
        weights: diagonal W (n,) for 'weighted', 'power' and 'power-unbounded'.
        hold_pattern: keep one sign pattern along the whole batch (fewest switches, then least
            total cost, trapezoid-weighted in t) instead of the best pattern per sample.
        backend: 'mp' (Drake MathematicalProgram + Clarabel) or 'closed-form' (exact, batched).
        t: sample times (N,), for switch times, the hold cost weights and messages.
        tiebreak: absolute eps of the power tie-break, (rad/s)^2; default relative to the batch
            (:data:`TIEBREAK_REL`). Pass it when allocating sample by sample.

    Raises:
        AllocationError: bad settings (unknown method, tau_min > tau_max, negative limits, a
            preload asked of a 3-RRR, ...). Infeasible samples are a result, not an error.
    """
    setup = _prepare(
        mech, J, b, theta_dot, method=method, tau_min=tau_min, tau_max=tau_max,
        preload_min=preload_min, preload_sign=preload_sign, weights=weights, t=t,
        tiebreak=tiebreak,
    )  # fmt: skip
    seg = _segments(setup)
    sol = _solve(setup, backend, seg)
    N, n = setup.J.shape[0], setup.n
    rows = np.arange(N)
    usable = sol.usable
    if hold_pattern:
        cost_exact = np.where(usable, _cost(setup, _on_line(setup, sol.mu_exact)), np.inf)
        path = _hold_path(usable, cost_exact, _trapezoid_weights(setup.t))
        chosen_ok = path >= 0
        p = np.where(chosen_ok, path, 0)
    else:
        p, chosen_ok = _select(setup, sol.mu_exact, usable)
    br = sol.branch[rows, p]
    lo, hi = seg.lo[rows, p, br], seg.hi[rows, p, br]
    mu = np.where(chosen_ok, sol.mu_exact[rows, p], np.nan)
    if backend == "mp":  # a solver answer within ACTIVE_TOL of a segment end is put on it
        for end in (lo, hi):
            near = np.isfinite(end) & (np.abs(mu - end) <= ACTIVE_TOL * (1.0 + np.abs(end)))
            mu = np.where(near, end, mu)
    tau = _on_line(setup, mu)
    snap = np.abs(tau[chosen_ok] - sol.tau[rows, p][chosen_ok])
    max_snap = float(snap.max()) if snap.size else 0.0
    cost = np.where(chosen_ok, _cost(setup, tau), np.nan)

    # The contract: J^T tau = b and every bound, to FEAS_TOL.
    if np.any(chosen_ok):
        res = np.abs(np.einsum("nij,ni->nj", setup.J, tau) - setup.b)[chosen_ok].max(axis=1)
        st = (setup.S[p] * tau)[chosen_ok]
        over = np.maximum(setup.tau_min - st, st - setup.tau_max).max(axis=1)
        if setup.has_preload:
            mlo = np.array([setup.branches[j][0] for j in br[chosen_ok]])
            mhi = np.array([setup.branches[j][1] for j in br[chosen_ok]])
            m = mu[chosen_ok]
            over = np.maximum(over, np.maximum(mlo - m, m - mhi))
        bad = (res > FEAS_TOL) | (over > FEAS_TOL)
        if np.any(bad):
            k = int(np.flatnonzero(chosen_ok)[np.argmax(bad)])
            raise AllocationError(
                f"internal check failed at sample {k} (t = {setup.t[k]:.6g}): residual "
                f"{res[np.argmax(bad)]:.3g}, bound violation {over[np.argmax(bad)]:.3g}"
            )

    names = np.array(setup.names, dtype=object)
    pattern = np.where(chosen_ok, names[p], "").astype(str)
    status = np.where(chosen_ok, "ok", "infeasible")

    # Binding constraints.
    L = _labels(setup)
    tol = ACTIVE_TOL * (1.0 + np.abs(np.where(np.isfinite(lo), lo, 0.0)))
    at_lo = chosen_ok & np.isfinite(lo) & (np.abs(mu - lo) <= tol)
    tol = ACTIVE_TOL * (1.0 + np.abs(np.where(np.isfinite(hi), hi, 0.0)))
    at_hi = chosen_ok & np.isfinite(hi) & (np.abs(mu - hi) <= tol)
    lo_id, hi_id = _constraint_ids(setup, rows, p, br)
    none = 2 * n + 2  # code for "no constraint at this end"
    lo_c, hi_c = np.where(at_lo, lo_id, none), np.where(at_hi, hi_id, none)
    key = ((p * len(setup.branches) + br) * (none + 1) + lo_c) * (none + 1) + hi_c
    uniq, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    text = []
    for j in first:  # one string per distinct (pattern, branch, active ends)
        parts = [L[p[j], br[j], c] for c in (lo_c[j], hi_c[j]) if c != none]
        text.append(";".join(parts))
    binding = np.array(text, dtype=object)[inverse.reshape(-1)]
    for k in np.flatnonzero(~chosen_ok):
        binding[k] = _diagnose(setup, seg, int(k), L)
    binding = binding.astype(str)

    switches = []
    ch = np.flatnonzero(chosen_ok)
    for a, c in zip(ch[:-1], ch[1:]):
        if pattern[a] != pattern[c]:
            switches.append((float(setup.t[c]), str(pattern[a]), str(pattern[c])))

    return AllocationResult(
        t=setup.t,
        tau=tau,
        mu=np.where(chosen_ok, mu, np.nan) if n == 4 else np.where(chosen_ok, 0.0, np.nan),
        pattern=pattern,
        cost=cost,
        status=status,
        feasible=sol.feasible,
        binding=binding,
        solver=sol.solver,
        method=setup.method,
        switches=switches,
        hold_pattern=bool(hold_pattern),
        B=setup.B,
        tau_min=setup.tau_min,
        tau_max=setup.tau_max,
        preload=setup.preload,
        tiebreak=setup.tiebreak,
        max_snap=max_snap,
        solver_failures=int(np.count_nonzero(sol.failed)),
    )


# --------------------------------------------------------------------------- summary

#: |tau| at or below this (N m) counts as zero when counting sign changes (the contract
#: tolerance: a torque that small is a bound touched, not a crossing).
SIGN_ZERO = FEAS_TOL


def sign_changes(tau: np.ndarray) -> np.ndarray:
    """Sign changes per motor along the samples, (n,) ints; zeros (|tau| <= SIGN_ZERO) skipped."""
    out = []
    for col in np.asarray(tau, dtype=float).T:
        s = np.sign(col[np.isfinite(col) & (np.abs(col) > SIGN_ZERO)])
        out.append(int(np.count_nonzero(s[1:] != s[:-1])))
    return np.array(out, dtype=int)


def summarize(result: AllocationResult, theta_dot: np.ndarray, t: np.ndarray | None = None) -> dict:
    """Figures of merit of an allocation, over its feasible samples.

    Integrals use the trapezoid rule over the feasible samples. ``energy_J`` is the mechanical
    energy at the motor shafts with no credit for regeneration, sum_i of the integral of
    |tau_i thetadot_i| dt (J); ``rms_tau`` is sqrt(integral tau^2 dt / duration).

    Returns:
        A dict of plain Python values: peak_abs_tau, t_peak, rms_tau, energy_J (total and
        energy_per_motor_J), min_abs_tau (the smallest |tau|, the backlash margin), limit_margin
        (smallest tau_max - |tau|), sign_changes, mu_min / mu_max, n_samples, n_infeasible,
        infeasible_t, n_switches, patterns (counts of each chosen pattern).
    """
    t = result.t if t is None else np.asarray(t, dtype=float)
    theta_dot = np.asarray(theta_dot, dtype=float)
    ok = result.ok
    tau, thd, tt = result.tau[ok], theta_dot[ok], t[ok]
    n = result.n
    out: dict = {
        "method": result.method,
        "solver": result.solver,
        "hold_pattern": result.hold_pattern,
        "n_samples": int(ok.size),
        "n_infeasible": int(np.count_nonzero(~ok)),
        "infeasible_t": [float(x) for x in t[~ok]],
        "n_switches": len(result.switches),
    }
    if tau.shape[0] == 0:
        out.update({k: None for k in ("peak_abs_tau", "rms_tau", "energy_J", "mu_min", "mu_max")})
        return out
    a = np.abs(tau)
    kp = np.argmax(a, axis=0)
    w = _trapezoid_weights(tt)
    duration = float(w.sum())
    rms = np.sqrt((w[:, None] * tau**2).sum(0) / duration) if duration > 0 else a[0]
    e = (w[:, None] * np.abs(tau * thd)).sum(0)
    lim = result.tau_max if result.tau_max is not None else np.full(n, np.inf)
    vals, counts = np.unique(result.pattern[ok], return_counts=True)
    out.update(
        {
            "peak_abs_tau": a.max(0).tolist(),
            "t_peak": [float(tt[k]) for k in kp],
            "rms_tau": rms.tolist(),
            "energy_J": float(e.sum()),
            "energy_per_motor_J": e.tolist(),
            "min_abs_tau": a.min(0).tolist(),
            "limit_margin": (lim - a.max(0)).tolist(),
            "sign_changes": sign_changes(tau).tolist(),
            "mu_min": float(np.min(result.mu[ok])),
            "mu_max": float(np.max(result.mu[ok])),
            "patterns": {str(v): int(c) for v, c in zip(vals, counts)},
        }
    )
    return out


def infeasible_ranges(result: AllocationResult) -> list[tuple[float, float, int, str]]:
    """Runs of consecutive infeasible samples: (t_first, t_last, count, binding of the first)."""
    bad = np.flatnonzero(~result.ok)
    runs = []
    if bad.size == 0:
        return runs
    start = prev = int(bad[0])
    for k in list(bad[1:]) + [None]:
        if k is not None and k == prev + 1:
            prev = int(k)
            continue
        runs.append(
            (float(result.t[start]), float(result.t[prev]), prev - start + 1, result.binding[start])
        )
        if k is not None:
            start = prev = int(k)
    return runs
