"""The capability certificate: radial LPs that bound the disk radius from both sides.

The capability r of :mod:`rrr_drake.studies.capability` is the radius of the largest disk inside the
convex set F of accelerations reachable at rest. Along a unit direction d the radial LP gives
the ray length

.. math:: t(d) = \\max \\{ t : J^T \\tau = g + t A d,\\ |\\tau_i| \\le l_i,\\
          |u_i| \\le L_i\\ (,\\ N^+ \\tau \\ge \\mu_{min}) \\},

with ``u = motor_torques(mech, tau, 0, t Q d)`` (:mod:`rrr_drake.description.drive`, the rotor
inertia included) and, with a preload, ``mu = N^+ tau`` in the allocation's null basis N
(:func:`rrr_drake.allocation.null_basis` against the same reference chains as the radius; for
n = 4 ``mu = B^T tau``), every component >= mu_min: tau and t are its variables, no
half-space of the exact method enters it. It bounds r both ways:

* **Lower.** The disk lies in F, so ``t(d) >= r`` along every direction. An r that is too
  large (a facet missed, a limit forgotten) fails along the directions that leave F through
  what was missed.
* **Upper.** The disk touches the boundary of F at ``r u*``, on an edge of F whose line is at
  distance r with normal ``u*``; F lies on one side of that line, so along a direction at angle
  delta from ``u*``, ``t(d) <= r / cos(delta)``. Of K equally spaced directions one is within
  ``pi / K`` of ``u*``, so

  .. math:: \\min_j t(d_j) \\le r \\sec(\\pi / K) = r (1 + c / K^2),\\quad
            c = K^2 (\\sec(\\pi / K) - 1) \\to \\pi^2 / 2,

  c = 4.93496 at K = 360 and 4.93484 at K = 720 (:func:`certificate_c`). An r that is too small
  fails this.

The K rays of one pose are one sparse LP of K independent blocks (its objective, the sum of the
t_j, separates, so its optimum is each block's own), solved by scipy's HiGHS (dual simplex:
vertex solutions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.dynamics.drives import motor_torque_limits, motor_torques
from rrr_drake.errors import ConvergenceError, InputError
from rrr_drake.studies.capability import (
    CapabilityMap,
    RestDynamics,
    capability_at,
    rest_dynamics,
)
from rrr_drake.studies.capability_preload import preload_basis

#: Directions of the workspace command's certificate (K >= 360 for the bound to be tight).
DIRECTIONS = 720
#: Upper bound on an LP's t, m/s^2 (a box keeps the LP bounded where nothing limits a).
LP_T_MAX = 1.0e6
#: Relative accuracy of the LP's t: HiGHS ends on a vertex, feasible to its primal tolerance
#: 1e-7 (absolute, on torques of 0.1-50 N m with slopes of >= 1e-2 N m per m/s^2 along a ray),
#: so t is within ~1e-5 m/s^2 of the vertex, below 1e-6 of capabilities of 10-1000 m/s^2;
#: measured 1e-13-1e-10 against the exact radius along its own worst direction.
LP_RTOL = 1.0e-6


def certificate_c(K: int) -> float:
    """c = K^2 (sec(pi / K) - 1): the upper bound is r (1 + c / K^2) (module docstring)."""
    return K**2 * (1.0 / math.cos(math.pi / K) - 1.0)


def radial_ray_lengths(
    mech: Mechanism,
    rd: RestDynamics,
    k: int,
    directions: np.ndarray,
    *,
    limits=None,
    motor_limits=None,
    mu_min: float | None = None,
    reference: tuple[int, int, int] = (0, 1, 2),
) -> np.ndarray | None:
    """t(d_j) (K,) at pose ``k`` of ``rd`` for unit directions (K, 2), m/s^2; None if even a = 0
    is infeasible (the motors cannot hold the platform).

    ``limits`` and ``motor_limits`` as in
    :func:`rrr_drake.studies.capability.acceleration_capability`; ``reference``: the preload's
    reference chains (0-based, n > 4; ``CapabilityMap.reference``).
    """
    import scipy.optimize
    import scipy.sparse as sp

    J, A, g, Q = rd.J[k], rd.A[k], rd.g[k], rd.Q[k]
    n = J.shape[0]
    d = np.asarray(directions, dtype=float).reshape(-1, 2)
    K = d.shape[0]
    lim = np.broadcast_to(mech.torque_limits if limits is None else limits, (n,)).astype(float)
    L = motor_torque_limits(mech) if motor_limits is None else motor_limits
    L = np.broadcast_to(np.asarray(L, dtype=float), (n,))
    # u = u0 + M tau + t m_j: motor_torques is affine in tau and thetaddot (thetadot = 0)
    zero = np.zeros((1, n))
    u0 = motor_torques(mech, zero, zero, zero)[0]
    M = motor_torques(mech, np.eye(n), np.zeros((n, n)), np.zeros((n, n))) - u0  # row i: e_i
    m = motor_torques(mech, np.zeros((K, n)), np.zeros((K, n)), d @ Q.T) - u0  # (K, n)
    blocks_eq, blocks_ub, rhs_ub = [], [], []
    motor = np.flatnonzero(np.isfinite(L))
    # the preload rows -N^+ tau <= -mu_min (for n = 4, N^+ = B^T)
    Npinv = None if mu_min is None else np.linalg.pinv(preload_basis(J[None], reference)[0])
    for j in range(K):
        blocks_eq.append(np.hstack((J.T, -(A @ d[j])[:, None])))
        rows, rhs = [], []
        if motor.size:
            Mu = np.hstack((M[:, motor].T, m[j, motor, None]))  # u_i - u0_i in (tau, t)
            rows += [Mu, -Mu]
            rhs += [L[motor] - u0[motor], L[motor] + u0[motor]]
        if mu_min is not None:
            rows.append(np.hstack((-Npinv, np.zeros((Npinv.shape[0], 1)))))
            rhs.append(np.full(Npinv.shape[0], -float(mu_min)))
        if rows:
            blocks_ub.append(np.vstack(rows))
            rhs_ub.append(np.concatenate(rhs))
    bounds = [(-lim[i], lim[i]) if np.isfinite(lim[i]) else (None, None) for i in range(n)]
    res = scipy.optimize.linprog(
        np.tile(np.append(np.zeros(n), -1.0), K),
        A_ub=sp.block_diag(blocks_ub, format="csr") if blocks_ub else None,
        b_ub=np.concatenate(rhs_ub) if rhs_ub else None,
        A_eq=sp.block_diag(blocks_eq, format="csr"),
        b_eq=np.tile(g, K),
        bounds=(bounds + [(0.0, LP_T_MAX)]) * K,
        method="highs-ds",
    )
    if res.status == 2:  # infeasible: no tau even at t = 0
        return None
    if res.status != 0:
        raise ConvergenceError(f"radial LP at pose {k}: {res.message}")
    return res.x.reshape(K, n + 1)[:, -1]


def unit_directions(K: int) -> np.ndarray:
    """K equally spaced unit directions (K, 2), the first along +x."""
    angle = 2.0 * np.pi * np.arange(K) / K
    return np.stack((np.cos(angle), np.sin(angle)), -1)


@dataclass(frozen=True)
class RadialCertificate:
    """The radial-LP certificate of radii r at a set of poses.

    Attributes:
        directions: K.
        r: the radii checked, (P,), m/s^2.
        t_min: the smallest ray length over the K directions per pose, (P,) (0 where the
            platform cannot be held).
        c: :func:`certificate_c` of K.
    """

    directions: int
    r: np.ndarray
    t_min: np.ndarray
    c: float

    @property
    def excess(self) -> np.ndarray:
        """t_min / r - 1 per pose (0 where r = t_min = 0; inf where only one is 0)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            e = self.t_min / self.r - 1.0
        both0 = (self.r == 0) & (self.t_min == 0)
        return np.where(both0, 0.0, np.where(self.r == 0, np.inf, e))

    @property
    def bound(self) -> float:
        """c / K^2: the largest excess the upper side allows."""
        return self.c / self.directions**2

    @property
    def lower_ok(self) -> bool:
        """Every ray reaches r (r not an over-estimate)."""
        return bool(np.all(self.excess >= -LP_RTOL))

    @property
    def upper_ok(self) -> bool:
        """The shortest ray is within r (1 + c / K^2) (r not an under-estimate)."""
        return bool(np.all(self.excess <= self.bound + LP_RTOL))

    @property
    def ok(self) -> bool:
        return self.lower_ok and self.upper_ok


def radial_certificate(
    mech: Mechanism,
    rd: RestDynamics,
    r: np.ndarray,
    *,
    directions: int = DIRECTIONS,
    limits=None,
    motor_limits=None,
    mu_min: float | None = None,
    reference: tuple[int, int, int] = (0, 1, 2),
) -> RadialCertificate:
    """Check radii ``r`` (P,) at the poses of ``rd`` against K radial LPs each (``reference``
    as in :func:`radial_ray_lengths`)."""
    if directions < 3:
        raise InputError(f"directions {directions}: need at least 3")
    d = unit_directions(directions)
    t_min = np.empty(len(r))
    for k in range(len(r)):
        t = radial_ray_lengths(
            mech, rd, k, d, limits=limits, motor_limits=motor_limits, mu_min=mu_min,
            reference=reference,
        )  # fmt: skip
        t_min[k] = 0.0 if t is None else float(t.min())
    return RadialCertificate(
        directions=directions,
        r=np.asarray(r, dtype=float),
        t_min=t_min,
        c=certificate_c(directions),
    )


def lp_check(
    mech: Mechanism,
    m: CapabilityMap,
    *,
    points: int = 5,
    seed: int = 0,
    directions: int = DIRECTIONS,
    limits=None,
    motor_limits=None,
) -> dict:
    """Certificate of a map at ``points`` random mapped grid points (and the centre when it is
    mapped), with and without preload.

    Returns:
        ``{"points", "directions", "c", "bound", "ok", "capability": {...}, "preload": {...}
        or None}``, each part ``{"min_excess", "max_excess", "ok"}`` (excess = t_min / r - 1).
    """
    X, Y = np.meshgrid(m.xs, m.ys)
    mapped = np.isfinite(m.capability)
    if mech.n >= 4:
        mapped &= np.isfinite(m.capability_preload)
    ok = np.flatnonzero(mapped.ravel())
    pick = np.random.default_rng(seed).choice(ok, size=min(points, ok.size), replace=False)
    centre = int(np.argmin(np.abs(m.ys))) * m.xs.size + int(np.argmin(np.abs(m.xs)))
    if centre in ok and centre not in pick and pick.size:
        pick = np.append(pick, centre)
    poses = np.stack((X.ravel()[pick], Y.ravel()[pick], np.full(pick.size, m.phi)), -1)
    rd = rest_dynamics(mech, poses)
    out = {
        "points": int(pick.size),
        "directions": int(directions),
        "c": certificate_c(directions),
        "bound": certificate_c(directions) / directions**2,
        "capability": None,
        "preload": None,
    }
    cases = [("capability", None)] + ([("preload", m.mu_min)] if mech.n >= 4 else [])
    kw = {"limits": limits, "motor_limits": motor_limits}
    ref = m.reference or (0, 1, 2)
    for key, mu in cases:
        r = capability_at(mech, rd, mu_min=mu, reference=ref, **kw).radius
        cert = radial_certificate(
            mech, rd, r, directions=directions, mu_min=mu, reference=ref, **kw
        )
        e = cert.excess
        out[key] = {
            "min_excess": float(e.min()) if e.size else None,
            "max_excess": float(e.max()) if e.size else None,
            "ok": cert.ok,
        }
    out["ok"] = all(out[k]["ok"] for k, _ in cases)
    return out
