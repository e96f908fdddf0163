"""The allocation problem: settings, their validation, and the prepared problem.

Conventions: torques in N m, the null direction ``B`` (N, n) of J^T (zeros for n = 3), the
minimum-norm torque ``tau0 = (J^T)^+ b`` (Eq. 19), and every torque of the balance on the line
``tau0 + mu B`` (Eq. 21). For n > 4 the torques fill the plane ``tau0 + N mu`` with the null
basis ``N`` (N, n, n - 3) of :func:`null_basis` and mu in R^(n - 3) (Muller 2005); for n = 4,
N = B[..., None]. Sign patterns are in :func:`sign_patterns` order.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.dynamics.screw import min_norm_torques
from rrr_drake.errors import AllocationError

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

#: The closed form's contract on every returned ``ok`` sample: |J^T tau - b| and every bound
#: violation are below this (N, N m); it meets it to rounding (~1e-14). The MathematicalProgram
#: answer is held to its own tolerance instead (see ``mp.MP_FEAS_REL``).
FEAS_TOL = 1.0e-9

#: A bound whose slope |s_i B_i| along the line is below this does not depend on mu (it is
#: checked on tau0 alone). |B| = 1, so this is far below any real component (~0.2-0.7 here).
ZERO_SLOPE = 1.0e-12

#: A bound met to within ROUND_TOL times the sample's torque scale counts as met (and an
#: empty segment that short of closing counts as a point): rounding in (J^T)^+ b is ~1e-15
#: relative, so e.g. tau0_3 = -3e-15 N m where the exact torque is 0 does not rule out a pattern.
ROUND_TOL = 1.0e-12

#: A constraint counts as binding (active) at the returned torques when its slack is below
#: ACTIVE_TOL * (1 + |bound|) (N m; the preload row in mu). The closed form lands on its
#: bounds to rounding; the MathematicalProgram stops ~1e-10 of the torque scale (<= 20 N m)
#: inside an active bound, so 1e-8 names the same constraints for both.
ACTIVE_TOL = 1.0e-8

#: null_direction refuses a J whose cofactor vector is below this times max |J_ik|^3 (the
#: scale of a 3x3 minor): rank deficient to rounding.
RANK_TOL = 1.0e-12

#: null_basis refuses a sample where the basis' entry on an extra chain, |det J_123| over the
#: norm of its 4-chain cofactor vector (between 0 and 1), is below this: chains 1-3 singular,
#: the columns dependent to within sqrt(RANK_TOL) (the cofactors are products of three J).
BASIS_TOL = 1.0e-6

#: Samples per block in the closed form (caps memory at a few tens of MB for any N).
CHUNK = 4096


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


#: Rows of J kept in the minor that gives cofactor i (row i deleted), and the cofactors' signs
#: (-1)^(i + 3) along the last column of the 4x4 [J B].
_MINOR_ROWS = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
_COFACTOR_SIGNS = np.array([-1.0, 1.0, -1.0, 1.0])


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
    C = _COFACTOR_SIGNS * np.linalg.det(J[:, _MINOR_ROWS, :])
    norm = np.linalg.norm(C, axis=1)
    scale = np.abs(J).max(axis=(1, 2)) ** 3
    bad = ~(norm > RANK_TOL * scale)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise AllocationError(f"null_direction: J is rank deficient at sample {k}")
    return C / norm[:, None]


def reference_chains(J: np.ndarray) -> tuple[int, int, int]:
    """The three chains (0-based) whose 3x3 Jacobian is best conditioned over the batch.

    The triple maximising min over the samples of sigma_min / sigma_max of its rows of J: the
    null basis of :func:`null_basis` is measured against it and degenerates only where it is
    singular, so the best triple keeps the mu_j coordinates well scaled along the whole move.
    Ties (e.g. a symmetric design) go to the first triple in lexicographic order.

    Args:
        J: (N, n, 3) Jacobians.
    """
    return reference_chains_over([J])


def reference_chains_over(blocks: Iterable[np.ndarray]) -> tuple[int, int, int]:
    """:func:`reference_chains` of a run given in blocks of Jacobians, (N_k, n, 3) each: the
    same triple as for the blocks put together, without holding them at once."""
    worst: dict[tuple[int, ...], float] = {}
    for J in blocks:
        J = np.asarray(J, dtype=float)
        n = J.shape[1]
        if n <= 4:
            return (0, 1, 2)
        for T in itertools.combinations(range(n), 3):
            sv = np.linalg.svd(J[:, list(T), :], compute_uv=False)
            worst[T] = min(worst.get(T, np.inf), float((sv[:, -1] / sv[:, 0]).min()))
    best, arg = -1.0, (0, 1, 2)
    for T, w in worst.items():  # insertion order: lexicographic
        if w > best * (1.0 + 1e-9):
            best, arg = w, T
    return arg


def null_basis(J: np.ndarray, reference: tuple[int, int, int] = (0, 1, 2)) -> np.ndarray:
    """Null basis N (N, n, n - 3) of J^T: one column per chain outside ``reference``.

    The column of chain c (the j-th chain not in ``reference``, in order) is
    :func:`null_direction` of the 4-chain sub-Jacobian of the reference chains and c (rows in
    ascending order), zero on the other chains: the internal force of the closed loop in which
    chain c pushes against the three reference chains. It is unit and continuous in J; for
    n = 4 it is B itself whatever the reference. The columns are independent where the
    reference chains alone are not singular (their entries on the other chains form a diagonal
    of +-det of the reference 3x3 minor).

    Args:
        J: (N, n, 3) Jacobians, n >= 4.
        reference: the three reference chains, 0-based (:func:`reference_chains`).

    Returns:
        N (N, n, n - 3), J^T N = 0, unit columns.

    Raises:
        AllocationError: a 4-chain sub-Jacobian is rank deficient, or the reference chains are
            singular (the columns are then dependent), at some sample.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim != 3 or J.shape[2] != 3 or J.shape[1] < 4:
        raise AllocationError(f"null_basis: J must be (N, n >= 4, 3), got shape {J.shape}")
    n = J.shape[1]
    ref = sorted(int(i) for i in reference)
    if len(set(ref)) != 3 or ref[0] < 0 or ref[-1] >= n:
        raise AllocationError(f"null_basis: reference chains {reference}: want 3 of 0..{n - 1}")
    others = [c for c in range(n) if c not in ref]
    out = np.zeros(J.shape[:2] + (n - 3,))
    for j, c in enumerate(others):
        rows = sorted(ref + [c])
        try:
            out[:, rows, j] = null_direction(J[:, rows, :])
        except AllocationError as exc:
            chains = ", ".join(str(r + 1) for r in rows)
            raise AllocationError(f"null_basis: chains {chains}: {exc}") from None
    diag = np.abs(out[:, others, np.arange(n - 3)]).min(axis=1)
    bad = ~(diag > BASIS_TOL)
    if np.any(bad):
        k = int(np.argmax(bad))
        chains = ", ".join(str(r + 1) for r in ref)
        raise AllocationError(
            f"null_basis: the reference chains {chains} are singular at sample {k} (the "
            "internal-force coordinates mu_j are measured against them)"
        )
    return out


def trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """Quadrature weights w with sum(w f) = trapezoid integral of f over t (ones for N = 1)."""
    t = np.asarray(t, dtype=float)
    if t.shape[0] < 2:
        return np.ones_like(t)
    dt = np.diff(t)
    w = np.zeros_like(t)
    w[:-1] += dt / 2
    w[1:] += dt / 2
    return w


@dataclass(frozen=True)
class AllocationProblem:
    """A validated allocation problem over N samples (build it with :func:`prepare_problem`).

    Attributes:
        method: one of :data:`METHODS`.
        n: number of motors (>= 3).
        names, S: the 2^n sign patterns, (P,) names and (P, n) signs.
        lb, ub: (P, n) bounds on tau in each pattern, N m.
        tau_min, tau_max: (n,) dead band and limits, N m.
        branches: mu intervals, one per preload branch, N m.
        preload: (mu_min, sign) or None.
        q: (N, n) diagonal objective weights (None for min-max).
        tiebreak: eps of the power tie-break, (rad/s)^2 (0 for other methods).
        J, b: (N, n, 3) Jacobians and (N, 3) platform wrenches.
        tau0: (N, n) Eq. 19 torques (J^T)^+ b.
        B: (N, n) null directions (n = 4; zeros for n = 3 and n > 4).
        Nb: (N, n, d) null basis, d = n - 3 (:func:`null_basis`; B[..., None] for n = 4).
        reference: the three chains (0-based) the basis is measured against
            (:func:`reference_chains`; (0, 1, 2) for n <= 4).
        Np: (N, d, n) its pseudo-inverse: mu = Np tau (Np tau0 = 0; B[:, None] for n = 4).
        t: (N,) sample times, s.
        scale: (N,) torque scale max(|tau0|_inf, mu_min, max tau_min), 1 where all are 0, N m.
        mu_star: (N,) unconstrained optimum on the line of a quadratic objective, N m
            (n = 4; zeros otherwise).
    """

    method: str
    n: int
    names: tuple[str, ...]
    S: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray
    branches: tuple[tuple[float, float], ...]
    preload: tuple | None
    q: np.ndarray | None
    tiebreak: float
    J: np.ndarray
    b: np.ndarray
    tau0: np.ndarray
    B: np.ndarray
    t: np.ndarray
    scale: np.ndarray
    mu_star: np.ndarray
    Nb: np.ndarray
    Np: np.ndarray
    reference: tuple[int, int, int] = (0, 1, 2)

    @property
    def N(self) -> int:
        return int(self.J.shape[0])

    @property
    def d(self) -> int:
        """Degree of actuation redundancy n - 3: the dimension of mu."""
        return self.n - 3

    @property
    def P(self) -> int:
        return len(self.names)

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


def _arrays(mech: Mechanism, J, b, theta_dot, t):
    n = mech.n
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
    t = np.arange(N, dtype=float) if t is None else np.asarray(t, dtype=float).reshape(-1)
    if t.shape != (N,):
        raise AllocationError(f"{mech.name}: t must have {N} samples, got {t.shape[0]}")
    return J, b, theta_dot, t


def _bounds(mech: Mechanism, method: str, tau_min, tau_max, preload_min):
    n = mech.n
    if method == "power-unbounded":
        if np.any(np.asarray(tau_min, dtype=float) != 0.0) or tau_max is not None:
            raise AllocationError("power-unbounded takes no torque bounds (use method 'power')")
        if preload_min not in (None, 0, 0.0):
            raise AllocationError("power-unbounded takes no preload (use method 'power')")
        return np.zeros(n), np.full(n, np.inf)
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
    return tmin, tmax


def _preload(mech: Mechanism, method: str, preload_min, preload_sign: str):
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
    if mu_min > 0 and mech.n == 3:
        raise AllocationError(
            f"{mech.name}: a {mech.n}-chain mechanism has no internal force to preload (no "
            "actuation redundancy); set preload_min to 0",
            mentions=("preload_min",),
        )
    if mu_min == 0:
        return None, ((-np.inf, np.inf),)
    branches = {
        "positive": ((mu_min, np.inf),),
        "negative": ((-np.inf, -mu_min),),
        "either": ((mu_min, np.inf), (-np.inf, -mu_min)),
    }[preload_sign]
    return (mu_min, preload_sign), branches


def power_tiebreak(theta_dot, weights=None) -> float:
    """eps of the power tie-break over a batch (:data:`TIEBREAK_REL`), (rad/s)^2.

    Args:
        theta_dot: actuated joint rates, (N, n) rad/s.
        weights: the cost's motor weights w_i (n,), or None for ones.

    Returns:
        TIEBREAK_REL * max_k,i (w_i thetadot_i^2), or 1.0 when the whole batch is at rest. Pass
        it as ``tiebreak`` when allocating a batch in parts, so the parts give its one-call
        answer.
    """
    theta_dot = np.asarray(theta_dot, dtype=float)
    w = np.ones(theta_dot.shape[-1]) if weights is None else np.asarray(weights, dtype=float)
    peak = float((w * theta_dot**2).max())
    return TIEBREAK_REL * peak if peak > 0 else 1.0


def _weights(method: str, weights, theta_dot: np.ndarray, tiebreak):
    N, n = theta_dot.shape
    if weights is not None and method in ("min-norm", "min-max"):
        raise AllocationError(
            f"method {method!r} takes no weights (use 'weighted' or 'power' for a weighted cost)"
        )
    w = np.ones(n) if weights is None else _limits(weights, n, "weights")
    if np.any(~np.isfinite(w)) or np.any(w <= 0):
        raise AllocationError(f"weights {w.tolist()}: must be finite and positive")
    if method == "min-max":
        return None, 0.0
    if method not in ("power", "power-unbounded"):
        return np.broadcast_to(w, (N, n)), 0.0
    p2 = w * theta_dot**2
    if tiebreak is None:
        eps = power_tiebreak(theta_dot, w)
    else:
        eps = float(tiebreak)
        if not (np.isfinite(eps) and eps > 0):
            raise AllocationError(f"tiebreak = {tiebreak!r}: must be finite and positive")
    return p2 + eps, eps


def prepare_problem(
    mech: Mechanism,
    J,
    b,
    theta_dot,
    *,
    method: str = "min-norm",
    tau_min=0.0,
    tau_max=None,
    preload_min: float | None = None,
    preload_sign: str = "positive",
    weights=None,
    t=None,
    tiebreak: float | None = None,
    reference: tuple[int, int, int] | None = None,
) -> AllocationProblem:
    """Validate the settings and arrays and build the problem (arguments as ``allocate``).

    Raises:
        AllocationError: bad settings or arrays, with one line naming what and where.
    """
    if method not in METHODS:
        raise AllocationError(
            f"unknown allocation method {method!r} (methods: {', '.join(METHODS)})"
        )
    if preload_sign not in PRELOAD_SIGNS:
        raise AllocationError(
            f"preload sign {preload_sign!r}: expected one of {', '.join(PRELOAD_SIGNS)}"
        )
    n = mech.n
    J, b, theta_dot, t = _arrays(mech, J, b, theta_dot, t)
    N = J.shape[0]
    tmin, tmax = _bounds(mech, method, tau_min, tau_max, preload_min)
    preload, branches = _preload(mech, method, preload_min, preload_sign)
    q, eps = _weights(method, weights, theta_dot, tiebreak)
    names, S = sign_patterns(n)
    tau0 = min_norm_torques(J, b)
    B = null_direction(J) if n == 4 else np.zeros((N, n))
    if n == 4:
        Nb, Np = B[:, :, None], B[:, None, :]
    elif n > 4:
        if reference is None:
            reference = reference_chains(J)
        Nb = null_basis(J, reference)
        Np = np.linalg.pinv(Nb)
    else:
        Nb, Np = np.zeros((N, n, 0)), np.zeros((N, 0, n))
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
    return AllocationProblem(
        method=method,
        n=n,
        names=names,
        S=S,
        lb=np.where(S > 0, tmin, -tmax),
        ub=np.where(S > 0, tmax, -tmin),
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
        Nb=Nb,
        Np=Np,
        reference=tuple(sorted(reference)) if (n > 4 and reference is not None) else (0, 1, 2),
    )


def expand(a: np.ndarray, ndim: int) -> np.ndarray:
    """(N, ...) per-sample data with singleton axes up to ``ndim`` (before its own axes)."""
    return a.reshape(a.shape[:1] + (1,) * (ndim - 1) + a.shape[1:])


def objective(problem: AllocationProblem, tau: np.ndarray) -> np.ndarray:
    """The objective of torques ``tau`` (N, ..., n): tau^T Q tau, or max_i |tau_i| (min-max)."""
    if problem.minmax:
        return np.abs(tau).max(axis=-1)
    q = problem.q.reshape(problem.q.shape[:1] + (1,) * (tau.ndim - 2) + problem.q.shape[1:])
    return (q * tau**2).sum(axis=-1)


def coords(problem: AllocationProblem, tau: np.ndarray) -> np.ndarray:
    """The preload mu of torques tau (N, ..., n): B^T tau (N, ...) for n <= 4, N^+ tau
    (N, ..., n - 3) for n > 4."""
    if problem.n <= 4:
        return np.einsum("n...i,ni->n...", tau, problem.B)
    return np.einsum("n...i,nji->n...j", tau, problem.Np)


def on_line(problem: AllocationProblem, mu: np.ndarray) -> np.ndarray:
    """tau0 + mu B for mu (N, ...), shape (N, ..., n)."""
    return expand(problem.tau0, mu.ndim) + mu[..., None] * expand(problem.B, mu.ndim)


def objective_scale(problem: AllocationProblem) -> np.ndarray:
    """(N,) the unit of the objective at the torque scale s: max_i q_i s^2 (N^2 m^2 or W^2),
    or s (min-max, N m). Costs are compared relative to it."""
    s = problem.scale
    return s if problem.minmax else problem.q.max(axis=1) * s**2
