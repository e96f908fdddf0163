"""Time-optimal retiming of a trajectory's path: settings, the solve, the retimed trajectory.

TOPP-RA (``toppra``, :mod:`rrr_drake.retime.topp_ra`) is the main algorithm: its stage
problems are two-variable LPs, milliseconds for a path, which is what design sweeps need. The
convex programme (:mod:`rrr_drake.retime.convex`) solves the same discretised problem with the
torques as decision variables, without the projection TOPP-RA needs, and certifies the time.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from rrr_drake.allocation import PAPER_PRELOAD_MIN
from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.errors import AllocationError, ConvergenceError, InfeasibleRetimeError
from rrr_drake.progress import Progress
from rrr_drake.retime.constraints import (
    Limits,
    Projection,
    StageConstraints,
    project,
    stage_constraints,
    stage_dynamics,
    with_pattern,
)
from rrr_drake.retime.path import GRID_DEFAULT, Path, path_from_trajectory
from rrr_drake.retime.shaping import SHAPERS, Shaped, shape_result
from rrr_drake.retime.topp_ra import solve_toppra

ALLOCATIONS = ("feasible", "power")

#: The dead band of a held pattern when none is given, N m: the paper's preload bound
#: (Sec. 3.2), kept here as the least torque every motor holds in its sign.
HOLD_TAU_MIN = PAPER_PRELOAD_MIN

#: The two algorithms must agree on the time to this fraction (the contract: 0.5 %).
AGREE_REL = 5.0e-3

#: The friction (a function of s', not affine in x) is iterated to a fixed point: stop when s'
#: moves by less than this fraction of its peak (far below anything the time can see), or
#: after VISCOUS_ITERATIONS rounds (the law saturates within a few rpm of rest and the viscous
#: term is 1e-3 of the motor torques here, so a few rounds suffice).
VISCOUS_REL = 1.0e-9
VISCOUS_ITERATIONS = 8

#: A row a u + b x + c <= 0 counts as active when its slack is below this fraction of the
#: size of its terms (|a u| + |b x| + |c|); a speed limit when x is within this fraction of
#: x_max. TOPP-RA's forward pass keeps each x 1e-4 below its controllable bound (toppra's
#: guard against round-off), so a bound it follows shows a slack of that order: 1e-3 names it
#: and still separates it from a constraint that does not bind (slack of order 1).
ACTIVE_TOL = 1.0e-3


@dataclass(frozen=True)
class RetimeSettings:
    """What ``rrr-drake retime`` is asked.

    Attributes:
        allocation: ``feasible`` (any torques in the limits) or ``power`` (with the preload:
            mu >= preload_min, or with ``hold_pattern`` one held sign pattern).
        preload_min: mu_min, N m; None: PAPER_PRELOAD_MIN under ``power`` without a held
            pattern, none otherwise.
        tau_min: the held pattern's dead band, N m; None: HOLD_TAU_MIN.
        hold_pattern: hold one sign pattern along the whole path (the fastest one).
        margin: F in [0, 1), the fraction of every limit kept free.
        grid: the number of stages.
        shape: None, or ``zv`` / ``zvd``: convolve the optimum with zero-vibration shapers
            on the mesh modes of the drives (:mod:`rrr_drake.retime.shaping`); the result then
            also holds the shaped motion, longer by the shapers' half periods.
    """

    allocation: str = "feasible"
    preload_min: float | None = None
    tau_min: float | None = None
    hold_pattern: bool = False
    margin: float = 0.0
    grid: int = GRID_DEFAULT
    shape: str | None = None

    def __post_init__(self) -> None:
        if self.allocation not in ALLOCATIONS:
            raise AllocationError(
                f"allocation {self.allocation!r}: expected one of {', '.join(ALLOCATIONS)}"
            )
        if self.allocation == "feasible" and (
            self.hold_pattern or self.preload_min is not None or self.tau_min is not None
        ):
            raise AllocationError(
                "--preload-min, --tau-min and --hold-pattern need --allocation power"
            )
        if self.tau_min is not None and not self.hold_pattern:
            raise AllocationError(
                "--tau-min is the dead band of a held pattern: add --hold-pattern"
            )
        if self.shape is not None and self.shape not in SHAPERS:
            raise AllocationError(f"shape {self.shape!r}: expected one of {', '.join(SHAPERS)}")

    def limits(self, n: int, pattern: tuple[int, ...] | None = None) -> Limits:
        mu = self.preload_min
        if mu is None and self.allocation == "power" and not self.hold_pattern:
            mu = PAPER_PRELOAD_MIN
        tau_min = HOLD_TAU_MIN if self.tau_min is None else self.tau_min
        return Limits(margin=self.margin, preload_min=mu, pattern=pattern, tau_min=tau_min)


@dataclass(frozen=True)
class RetimeResult:
    """A time-optimal profile along a path.

    Attributes:
        path: the path.
        constraints: the stage constraints of the profile (viscous friction at its s').
        projection: their (u, x) half-planes.
        u: s'' per stage (K + 1,), the last one the final stage's (at rest).
        x: s'^2 per grid point (K + 1,).
        t: times of the grid points (K + 1,), s.
        time: the minimum time (TOPP-RA), s.
        pattern: the held sign pattern, or None.
        trajectory: the retimed trajectory at the grid points.
        shaped: the motion shaped for the mesh modes (``RetimeSettings.shape``), or None.
    """

    path: Path
    constraints: StageConstraints
    projection: Projection
    u: np.ndarray
    x: np.ndarray
    t: np.ndarray
    time: float
    pattern: tuple[int, ...] | None
    trajectory: Trajectory
    shaped: Shaped | None = None

    @property
    def sd(self) -> np.ndarray:
        return np.sqrt(self.x)


def travel_time(s: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Times (K + 1,) of the grid points: 2 Delta / (sqrt x_i + sqrt x_{i+1}) per interval,
    exact for constant s'' on each interval."""
    sd = np.sqrt(np.maximum(x, 0.0))
    with np.errstate(divide="ignore"):
        dt = 2.0 * np.diff(s) / (sd[1:] + sd[:-1])
    return np.r_[0.0, np.cumsum(dt)]


def _rest_interval(proj: Projection, k: int) -> tuple[float, float]:
    """The s'' interval stage ``k`` admits at rest (x = 0); (inf, -inf) when none."""
    a, c = proj.a[k], proj.c[k]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = -c / a
    hi = float(np.min(np.where(a > 0, bound, np.inf)))
    lo = float(np.max(np.where(a < 0, bound, -np.inf)))
    if lo > hi or np.any((a == 0) & (c > 0)):
        return np.inf, -np.inf
    return lo, hi


def _final_u(proj: Projection, u_last: float) -> float:
    """An s'' for the final grid point at rest: the last interval's, moved into the final
    stage's feasible interval at x = 0 (the acceleration where the motion stops)."""
    lo, hi = _rest_interval(proj, -1)
    if lo > hi:
        raise InfeasibleRetimeError(
            "the limits cannot hold the platform at rest at the end of the path"
        )
    return float(np.clip(u_last, lo, hi))


def _can_start_and_stop(sc: StageConstraints) -> bool:
    """Whether the platform can leave the first pose (some s'' > 0 at rest) and rest at the
    last: necessary for any profile, checked on the two end stages before a full solve."""
    k = [0, -1]
    d = sc.dyn
    ends = dataclasses.replace(
        sc, E=sc.E[k], e_u=sc.e_u[k], e_x=sc.e_x[k], e_0=sc.e_0[k], x_max=sc.x_max[k],
        B=sc.B[k], dyn=dataclasses.replace(d, tau_p=d.tau_p[:, k]),
    )  # fmt: skip
    proj = project(ends)
    lo0, hi0 = _rest_interval(proj, 0)
    lo1, hi1 = _rest_interval(proj, 1)
    return hi0 > 0 and hi0 >= lo0 and hi1 >= lo1


def _profile(mech, dyn, limits: Limits, s: np.ndarray, first: StageConstraints | None = None):
    """TOPP-RA with the friction iterated to its fixed point (``first``: the stage
    constraints at s' = 0, if already built)."""
    sd, change = None, np.inf
    for _ in range(VISCOUS_ITERATIONS):
        if sd is None and first is not None:
            sc = first
        else:
            sc = stage_constraints(mech, dyn, limits, sd=sd)
        proj = project(sc)
        u, x = solve_toppra(proj, s)
        new = np.sqrt(x)
        if sd is not None:
            change = float(np.abs(new - sd).max())
        if not _has_friction(mech) or change <= VISCOUS_REL * new.max():
            return sc, proj, u, x
        sd = new
    raise ConvergenceError(
        f"{mech.name}: the friction did not settle in {VISCOUS_ITERATIONS} rounds "
        f"(s' still moves by {change:.3g} m/s)"
    )


def _has_friction(mech: Mechanism) -> bool:
    return any(
        c.drive is not None and (c.drive.viscous > 0 or c.drive.coulomb > 0) for c in mech.chains
    )


def patterns(n: int) -> list[tuple[int, ...]]:
    """All 2^n sign patterns, in the allocation's order (+ before -)."""
    from rrr_drake.allocation import sign_patterns

    return [tuple(int(v) for v in row) for row in sign_patterns(n)[1]]


def retime(mech: Mechanism, traj: Trajectory, settings: RetimeSettings) -> RetimeResult:
    """The time-optimal profile of ``traj``'s path under ``settings`` (TOPP-RA).

    Raises:
        TrajectoryError: a bad grid or path.
        AllocationError: bad settings.
        InfeasibleRetimeError: no motion satisfies the limits.
        UnreachablePoseError: a pose of the path that some chain cannot reach.
    """
    path = path_from_trajectory(traj, grid=settings.grid)
    return retime_path(mech, path, settings)


def retime_path(mech: Mechanism, path: Path, settings: RetimeSettings) -> RetimeResult:
    """:func:`retime` on a :class:`Path`."""
    if settings.shape and not any(c.drive is not None for c in mech.chains):
        raise AllocationError(f"{mech.name}: no geared drive, so no mesh mode to shape for")
    dyn = stage_dynamics(mech, path)
    s = path.s
    if settings.hold_pattern:
        best = None
        base = stage_constraints(mech, dyn, settings.limits(mech.n))  # rows without a pattern
        tau_min = settings.limits(mech.n).tau_min
        with Progress(2**mech.n, "sign patterns") as bar:
            for sigma in patterns(mech.n):
                bar.update(1)
                first = with_pattern(base, sigma, tau_min)
                if not _can_start_and_stop(first):
                    continue
                try:
                    sc, proj, u, x = _profile(mech, dyn, settings.limits(mech.n, sigma), s, first)
                except AllocationError:
                    continue
                T = float(travel_time(s, x)[-1])
                if best is None or T < best[0]:
                    best = (T, sigma, sc, proj, u, x)
        if best is None:
            raise InfeasibleRetimeError(
                f"{mech.name}: no sign pattern can be held along the whole path with |tau_i| >= "
                f"{settings.limits(mech.n).tau_min:g} N m"
            )
        _, pattern, sc, proj, u, x = best
    else:
        pattern = None
        limits = settings.limits(mech.n)
        try:
            sc, proj, u, x = _profile(mech, dyn, limits, s)
        except InfeasibleRetimeError as exc:
            if not limits.preload_min:
                raise
            try:  # is the preload what makes it infeasible?
                _profile(mech, dyn, dataclasses.replace(limits, preload_min=None), s)
            except InfeasibleRetimeError:
                raise exc from None
            where = str(exc).partition(": the limits cannot")[0]
            raise InfeasibleRetimeError(
                f"{where}: the preload mu >= {limits.preload_min:g} N m is the cause (without "
                "it a motion exists); ask a smaller --preload-min"
            ) from None
    u_all = np.r_[u, _final_u(proj, u[-1])]
    t = travel_time(s, x)
    sd = np.sqrt(x)
    retimed = Trajectory(
        t=t,
        x=path.x.copy(),
        xi=path.dx * sd[:, None],
        xi_dot=path.dx * u_all[:, None] + path.ddx * x[:, None],
        wrench=None if path.wrench is None else path.wrench.copy(),
        name=f"{path.name}-retimed",
    )
    result = RetimeResult(
        path=path,
        constraints=sc,
        projection=proj,
        u=u_all,
        x=x,
        t=t,
        time=float(t[-1]),
        pattern=pattern,
        trajectory=retimed,
    )
    if not settings.shape:
        return result
    shaped = shape_result(mech, result, settings.limits(mech.n, pattern), settings.shape)
    return dataclasses.replace(result, shaped=shaped)


def certify(result: RetimeResult):
    """The convex programme on the same stage constraints: (its time, s; relative gap)."""
    import pydrake.solvers  # noqa: F401  (importing pydrake sets the drake logger's level)

    from rrr_drake.allocation.mp import _quiet_drake
    from rrr_drake.retime.convex import solve_convex

    with _quiet_drake():  # Clarabel reports some instances at INFO through the drake logger
        sol = solve_convex(result.constraints, result.path.s)
    T = float(travel_time(result.path.s, sol.x)[-1])
    return T, abs(T - result.time) / result.time


# --------------------------------------------------------------------------- what binds


def _family(label: str) -> tuple[str, str]:
    head, _, motor = label.partition(", motor ")
    return head, motor


def active_labels(result: RetimeResult) -> list[str]:
    """Per grid point, the constraint(s) that bind at the profile (``""`` where none)."""
    p, sc = result.projection, result.constraints
    r = p.a * result.u[:, None] + p.b * result.x[:, None] + p.c
    out = []
    for k in range(r.shape[0]):
        names: dict[str, set[str]] = {}
        size = np.abs(p.a[k] * result.u[k]) + np.abs(p.b[k] * result.x[k]) + np.abs(p.c[k])
        on = np.flatnonzero(r[k] > -ACTIVE_TOL * size)
        for row in on:
            for j in p.pair[row]:
                if j >= 0:
                    head, motor = _family(sc.labels[j])
                    names.setdefault(head, set()).add(motor)
        if np.isfinite(p.x_max[k]) and result.x[k] >= (1.0 - ACTIVE_TOL) * p.x_max[k]:
            names.setdefault("motor speed limit", set())
        parts = []
        for head in sorted(names):
            motors = sorted(m for m in names[head] if m)
            parts.append(head + (f" (motor {', '.join(motors)})" if motors else ""))
        out.append("; ".join(parts))
    return out


def active_runs(result: RetimeResult) -> list[tuple[float, float, str]]:
    """Runs (s_start, s_end, label) of the same binding constraint along the path, m."""
    labels = active_labels(result)
    s = result.path.s
    runs, start = [], 0
    for k in range(1, len(labels) + 1):
        if k == len(labels) or labels[k] != labels[start]:
            runs.append((float(s[start]), float(s[k - 1]), labels[start] or "none"))
            start = k
    return runs
