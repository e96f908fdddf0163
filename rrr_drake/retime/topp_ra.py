"""TOPP-RA (Pham & Pham 2018, IEEE TRO 34(3)) on the projected stage constraints.

The ``toppra`` package takes the feasible (u, x) set of every stage as a canonical linear
constraint ``a_i u + b_i x + c_i = v``, ``F v <= g``; the rows of
:func:`rrr_drake.retime.constraints.project` are exactly that with F = I and g = 0. Its
backward pass computes the controllable sets, its forward pass the greedy (bang-bang) profile;
its Seidel solver handles each stage's two-variable LP in time linear in the rows.
"""

from __future__ import annotations

import contextlib
import logging

import numpy as np

from rrr_drake.errors import AllocationError, InfeasibleRetimeError
from rrr_drake.retime.constraints import Projection

#: toppra needs a finite bound on x = s'^2; this one, (10 km/s)^2 of arc parameter, is far
#: above any motion of these robots. A profile that reaches it is reported as unbounded.
X_CAP = 1.0e8


def _classes():
    """The toppra path and constraint classes (imported on first use: toppra loads slowly)."""
    import toppra
    from toppra.constraint import (
        ConstraintType,
        DiscretizationType,
        LinearConstraint,
    )
    from toppra.interpolator import AbstractGeometricPath

    class GridPath(AbstractGeometricPath):
        """A path known only by its grid (the constraint carries the dynamics)."""

        def __init__(self, s: np.ndarray) -> None:
            self._s = s

        def __call__(self, path_positions, order=0):
            raise NotImplementedError("the stage constraints are precomputed")

        @property
        def dof(self) -> int:
            return 1

        @property
        def path_interval(self):
            return np.array([self._s[0], self._s[-1]])

    class StageRows(LinearConstraint):
        """The precomputed rows a u + b x + c <= 0 as (a, b, c, F = I, g = 0)."""

        def __init__(self, proj: Projection, s: np.ndarray) -> None:
            super().__init__()
            self.constraint_type = ConstraintType.CanonicalLinear
            self.discretization_type = DiscretizationType.Collocation
            self.identical = True
            self._proj, self._s = proj, s

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            if not np.array_equal(np.asarray(gridpoints), self._s):
                raise ValueError("the stage rows were computed on another grid")
            p = self._proj
            M = p.a.shape[1]
            xbound = np.stack((np.zeros_like(p.x_max), np.minimum(p.x_max, X_CAP)), -1)
            return p.a, p.b, p.c, np.eye(M), np.zeros(M), None, xbound

    return toppra, GridPath, StageRows


@contextlib.contextmanager
def _quiet():
    log = logging.getLogger("toppra")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)


def _algorithm(proj: Projection, s: np.ndarray):
    toppra, GridPath, StageRows = _classes()
    return toppra.algorithm.TOPPRA(
        [StageRows(proj, s)], GridPath(s), gridpoints=s, solver_wrapper="seidel"
    )


def velocity_limit(proj: Projection, s: np.ndarray) -> np.ndarray:
    """The velocity limit curve: the largest s' each stage admits with some s'', (K + 1,)
    (toppra's feasible sets; inf where nothing bounds it, NaN where the stage is infeasible)."""
    with _quiet():
        X = _algorithm(proj, s).compute_feasible_sets()
    x_hi = np.asarray(X, dtype=float)[:, 1]
    return np.where(x_hi >= 0.5 * X_CAP, np.inf, np.sqrt(x_hi))


def solve_toppra(proj: Projection, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u (K,), x (K + 1,)): the time-optimal profile, rest to rest.

    Raises:
        InfeasibleRetimeError: no profile exists (a stage with no feasible (u, x) at all, for
            example the load cannot be held at rest there), naming the first such stage.
    """
    with _quiet():
        algo = _algorithm(proj, s)
        sdd, sd, _, K = algo.compute_parameterization(0.0, 0.0, return_data=True)
    if sd is None or np.any(~np.isfinite(sd)):
        bad = np.flatnonzero(~np.isfinite(K).all(axis=1)) if K is not None else []
        where = f" at s = {s[bad[-1]]:.6g} m (stage {bad[-1]})" if len(bad) else ""
        raise InfeasibleRetimeError(
            f"no motion along the path satisfies the limits{where}: the limits cannot even "
            "hold the platform at rest there"
        )
    x = np.asarray(sd, dtype=float) ** 2
    if np.any(x >= 0.5 * X_CAP):
        raise AllocationError("the path speed is unbounded: no limit binds along the path")
    return np.asarray(sdd, dtype=float), x
