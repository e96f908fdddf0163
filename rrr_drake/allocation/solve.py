"""``allocate``: every sign pattern solved by one backend, the choice, and the certificate."""

from __future__ import annotations

import time

import numpy as np

from rrr_drake.allocation.binding import active, binding_text, diagnose, diagnose_enumerated
from rrr_drake.allocation.certificate import certify
from rrr_drake.allocation.closed_form import Segments, closed_form_mu, segments
from rrr_drake.allocation.enumeration import reference_name, solve_enumeration
from rrr_drake.allocation.hold import hold_path
from rrr_drake.allocation.mp import MP_FEAS_REL, SOLVER_NAME, solve_mp
from rrr_drake.allocation.problem import (
    BACKENDS,
    FEAS_TOL,
    AllocationProblem,
    coords,
    objective,
    objective_scale,
    on_line,
    prepare_problem,
    trapezoid_weights,
)
from rrr_drake.allocation.result import AllocationResult, PatternSolutions
from rrr_drake.allocation.strategies import (
    TIE_RTOL,
    choose_branch,
    closed_form_key,
    closed_form_tie_tol,
    mp_key,
    mp_tie_tol,
    select,
)
from rrr_drake.description.mechanism import Mechanism
from rrr_drake.errors import AllocationError
from rrr_drake.progress import Progress


def _check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise AllocationError(f"unknown backend {backend!r} (backends: {', '.join(BACKENDS)})")


def solve_problem(
    problem: AllocationProblem,
    backend: str,
    *,
    seg: Segments | None = None,
    progress: Progress | None = None,
) -> PatternSolutions:
    """Solve every (sample, pattern, branch) with ``backend`` and pick each pattern's branch.

    'mp': the solver's verdicts and torques, ranked by the cost of its torques; 'closed-form':
    the exact segments and optima (n <= 4), or for n > 4 the exact enumeration of
    :mod:`rrr_drake.allocation.enumeration`, ranked by cost. ``progress`` advances over the
    samples (mp, and the enumeration).
    """
    _check_backend(backend)
    t0 = time.perf_counter()
    if backend == "mp":
        X, ok, failed = solve_mp(problem, progress)
        key, tol, solver = mp_key(problem, X), mp_tie_tol(problem), SOLVER_NAME
    elif problem.n > 4:
        X, ok = solve_enumeration(problem, progress)
        key = objective(problem, np.where(ok[..., None], X, 0.0))
        # exact to rounding (~1e-15 relative): ties only between equal optima
        tol, solver = TIE_RTOL * objective_scale(problem), reference_name(problem)
        failed = np.zeros_like(ok)
    else:
        seg = segments(problem) if seg is None else seg
        mu = closed_form_mu(problem, seg)
        ok = seg.ok
        X = np.where(ok[..., None], on_line(problem, mu), np.nan)
        key, tol, solver = closed_form_key(problem, mu), closed_form_tie_tol(problem), "closed form"
        failed = np.zeros_like(ok)
    key = np.where(ok, key, np.inf)
    br = choose_branch(key, ok, tol)

    def pick(a):
        return np.take_along_axis(a, br[..., None], 2)[..., 0]

    tau = np.take_along_axis(X, br[..., None, None], 2)[:, :, 0]
    feasible = pick(ok)
    return PatternSolutions(
        tau=tau,
        mu=coords(problem, tau),
        cost=np.where(feasible, objective(problem, tau), np.inf),
        key=pick(key),
        tie_tol=tol,
        feasible=feasible,
        branch=br,
        failed=failed.any(axis=2),
        tau_branches=X,
        feasible_branches=ok,
        failed_branches=failed,
        names=problem.names,
        solver=solver,
        seconds=time.perf_counter() - t0,
    )


def solve_patterns(
    mech: Mechanism,
    J: np.ndarray,
    b: np.ndarray,
    theta_dot: np.ndarray,
    *,
    backend: str = "mp",
    **settings,
) -> PatternSolutions:
    """The optimum of every sign pattern at every sample (arguments as :func:`allocate`)."""
    _check_backend(backend)
    problem = prepare_problem(mech, J, b, theta_dot, **settings)
    label = f"solve patterns ({SOLVER_NAME}, {problem.method})"
    if backend != "mp":
        return solve_problem(problem, backend)
    with Progress(problem.N, label) as bar:
        return solve_problem(problem, backend, progress=bar)


def _choose(problem: AllocationProblem, sol: PatternSolutions, hold: bool):
    """Pattern index per sample and whether one is feasible: held path or per-sample best."""
    if hold:
        path = hold_path(sol.feasible, sol.cost, trapezoid_weights(problem.t))
        return np.where(path >= 0, path, 0), path >= 0
    return select(sol.key, sol.feasible, sol.tie_tol)


def _chosen(problem: AllocationProblem, sol: PatternSolutions, hold: bool):
    p, ok = _choose(problem, sol, hold)
    rows = np.arange(problem.N)
    tau = np.where(ok[:, None], sol.tau[rows, p], np.nan)
    return tau, p, ok


def _contract(problem, tau, mu, p, br, ok):
    """Largest |J^T tau - b| and bound violation over the ``ok`` samples, and their sample."""
    if not np.any(ok):
        return 0.0, 0.0, 0
    res = np.abs(np.einsum("nij,ni->nj", problem.J, tau) - problem.b).max(axis=1)
    st = problem.S[p] * tau
    over = np.maximum(problem.tau_min - st, st - problem.tau_max).max(axis=1)
    if problem.has_preload:
        br_b = np.array(problem.branches)[br]
        m = mu.reshape(mu.shape[0], -1)  # (N, d): every component in the branch
        pre = np.maximum(br_b[:, :1] - m, m - br_b[:, 1:]).max(axis=1)
        over = np.maximum(over, pre)
    res, over = np.where(ok, res, 0.0), np.maximum(np.where(ok, over, 0.0), 0.0)
    return float(res.max()), float(over.max()), int(np.argmax(np.maximum(res, over)))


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
    reference: tuple[int, int, int] | None = None,
) -> AllocationResult:
    """Allocate motor torques with J^T tau = b along N samples.

    Args:
        mech: the mechanism (n >= 3 chains).
        J: (N, n, 3) Jacobians; b: (N, 3) platform wrenches; theta_dot: (N, n) motor rates.
        method: one of :data:`METHODS` (see the package docstring).
        tau_min: dead band, N m, scalar or (n,): tau_min <= s_i tau_i in pattern s (>= 0).
        tau_max: torque limits, N m, scalar or (n,); default ``mech.torque_limits``.
        preload_min: mu_min, N m; default 0.2 (the paper's) for 'power', none for the others;
            0 disables the preload constraint.
        preload_sign: 'positive' (mu >= mu_min), 'negative' (mu <= -mu_min) or 'either'
            (the better of the two, two solves per pattern).
        weights: diagonal W (n,) for 'weighted', 'power' and 'power-unbounded'.
        hold_pattern: keep one sign pattern along the whole batch (fewest switches, then least
            total cost, trapezoid-weighted in t) instead of the best pattern per sample.
        backend: 'mp' (Drake MathematicalProgram + Clarabel: the solver's verdicts and torques,
            certified against the closed form) or 'closed-form' (exact, batched).
        t: sample times (N,), for switch times, the hold cost weights and messages.
        tiebreak: absolute eps of the power tie-break, (rad/s)^2; default relative to the batch
            (:data:`TIEBREAK_REL`). Pass it when allocating sample by sample.
        reference: n > 4: the three chains (0-based) the null basis and mu_j are measured
            against; default the best conditioned over the batch
            (:func:`~rrr_drake.allocation.problem.reference_chains`). Pass it, like
            ``tiebreak``, when allocating a batch in parts.

    Raises:
        AllocationError: bad settings (unknown method, tau_min > tau_max, negative limits, a
            preload asked of a 3-RRR, ...). Infeasible samples are a result, not an error.
    """
    _check_backend(backend)
    problem = prepare_problem(
        mech, J, b, theta_dot, method=method, tau_min=tau_min, tau_max=tau_max,
        preload_min=preload_min, preload_sign=preload_sign, weights=weights, t=t,
        tiebreak=tiebreak, reference=reference,
    )  # fmt: skip
    N, n = problem.N, problem.n
    seg = segments(problem) if n <= 4 else None
    if backend == "mp":
        P, nb = problem.P, len(problem.branches)
        label = f"allocate {problem.method} ({SOLVER_NAME}, {P * nb} solves/sample)"
        with Progress(N, label) as bar:
            sol = solve_problem(problem, "mp", progress=bar)
    elif n > 4:
        with Progress(N, f"allocate {problem.method} ({reference_name(problem)})") as bar:
            sol = solve_problem(problem, "closed-form", progress=bar)
    else:
        sol = solve_problem(problem, "closed-form", seg=seg)
    tau, p, ok = _chosen(problem, sol, hold_pattern)
    rows = np.arange(N)
    br = sol.branch[rows, p]
    mu = coords(problem, np.where(ok[:, None], tau, 0.0))
    mu = np.where(ok.reshape((N,) + (1,) * (mu.ndim - 1)), mu, np.nan)
    cost = np.where(ok, objective(problem, np.where(ok[:, None], tau, 0.0)), np.nan)

    # The contract: J^T tau = b and every bound, to FEAS_TOL (closed form) or to the solver's
    # tolerance MP_FEAS_REL times the torque scale (MathematicalProgram).
    res, over, k = _contract(problem, np.where(ok[:, None], tau, 0.0), mu, p, br, ok)
    allowed = FEAS_TOL if backend == "closed-form" else MP_FEAS_REL * problem.scale[k]
    if max(res, over) > allowed:
        raise AllocationError(
            f"internal check failed at sample {k} (t = {problem.t[k]:.6g}): residual "
            f"{res:.3g}, bound violation {over:.3g} (allowed {allowed:.3g})"
        )

    certificate = cf_ok = cf = None
    if backend == "mp":
        t0 = time.perf_counter()
        label = f"certify ({reference_name(problem)})"
        if n > 4:
            with Progress(N, label) as bar:
                cf = solve_problem(problem, "closed-form", progress=bar)
        else:
            cf = solve_problem(problem, "closed-form", seg=seg)
        chosen_cf = _chosen(problem, cf, hold_pattern)
        cf_ok = chosen_cf[2]
        certificate = certify(
            problem, sol, cf, (tau, p, ok), chosen_cf,
            residual=res, violation=over, cf_seconds=time.perf_counter() - t0,
            reference=cf.solver,
        )  # fmt: skip

    names = np.array(problem.names, dtype=object)
    pattern = np.where(ok, names[p], "").astype(str)
    binding = binding_text(problem, active(problem, tau, mu, p, br), p, br, ok)
    for k in np.flatnonzero(~ok):
        if cf_ok is not None and cf_ok[k]:
            binding[k] = (
                "no pattern feasible by the solver's verdict (the closed form finds a feasible "
                "pattern: see the certificate)"
            )
        elif seg is not None:
            binding[k] = diagnose(problem, seg, int(k))
        else:
            binding[k] = diagnose_enumerated(problem, int(k))

    switches = []
    ch = np.flatnonzero(ok)
    for a, c in zip(ch[:-1], ch[1:]):
        if pattern[a] != pattern[c]:
            switches.append((float(problem.t[c]), str(pattern[a]), str(pattern[c])))

    return AllocationResult(
        t=problem.t,
        tau=tau,
        mu=mu if n >= 4 else np.where(ok, 0.0, np.nan),
        pattern=pattern,
        cost=cost,
        status=np.where(ok, "ok", "infeasible"),
        feasible=sol.feasible,
        binding=binding.astype(str),
        solver=sol.solver,
        method=problem.method,
        switches=switches,
        hold_pattern=bool(hold_pattern),
        B=problem.B,
        tau_min=problem.tau_min,
        tau_max=problem.tau_max,
        preload=problem.preload,
        tiebreak=problem.tiebreak,
        solver_failures=int(np.count_nonzero(sol.failed)),
        certificate=certificate,
        Nb=problem.Nb,
        reference=problem.reference,
    )
