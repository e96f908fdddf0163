"""Acceleration capability: the largest platform acceleration every direction of the plane can get.

At a pose ``x`` at rest (twist 0) with no angular acceleration, the platform wrench the motors
must supply is affine in the in-plane acceleration ``a = (a_x, a_y)``:

.. math:: b(a) = g + A a, \\quad A = \\partial b / \\partial (a_x, a_y) \\ (3 \\times 2),

with ``g = b(x, 0, 0)`` the wrench that holds the platform against gravity (and the external
load, none here). The motors reach every wrench of the zonotope

.. math:: Z = \\{ J^T \\tau : |\\tau_i| \\le l_i \\} = \\sum_i l_i [-1, 1] j_i,

``j_i`` the rows of ``J`` (the generators). A zonotope in R^3 with generators in general
position has its facets parallel to pairs of generators, so with ``c_ij = j_i x j_j``

.. math:: Z = \\{ b : |c_{ij}^T b| \\le h(c_{ij}) = \\sum_k l_k |c_{ij}^T j_k| \\ \\forall i<j \\}.

The capability is the radius of the largest disk ``|a| <= r`` whose image ``g + A a`` stays in
the polytope ``{b : C b <= h}``; over a disk ``max c^T (g + A a) = c^T g + r |A^T c|``, so

.. math:: r = \\min_k (h_k - c_k^T g) / |A^T c_k|

exactly (0 where ``g`` itself is outside: the motors cannot even hold the platform at rest).

With a required preload (n = 4, ``mu = B^T tau >= mu_min``, ``B`` the unit null direction of
``J^T`` of :func:`rrr_drake.allocation.null_direction`), ``tau = tau_p(b) + mu B`` with
``tau_p = J (J^T J)^-1 b``; the motor box leaves ``mu`` an interval, nonempty iff ``b`` is in
Z, and it reaches ``mu_min`` iff for every motor with ``B_i != 0``

.. math:: \\operatorname{sign}(B_i)\\, \\tau_{p,i}(b) \\le l_i - \\mu_{min} |B_i|,

``n`` more half-spaces, linear in ``b``. The same disk formula gives the capability with
preload. Everything is batched over poses. Units: a in m/s^2, tau in N m, b in (N, N, N m).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from rrr_drake.allocation import null_direction
from rrr_drake.errors import RRRError
from rrr_drake.mechanism import Mechanism
from rrr_drake.screw import inverse_dynamics

#: A generator pair whose cross product is shorter than this fraction of |j_i| |j_j| is taken as
#: parallel: it spans no facet (its normal is round-off), so it bounds nothing.
PARALLEL_REL = 1.0e-12


@dataclass(frozen=True)
class RestDynamics:
    """The affine map a -> b at rest, per pose.

    Attributes:
        J: Jacobians, (N, n, 3), rad/m and rad/rad.
        A: d b / d (a_x, a_y), (N, 3, 2), kg and kg m.
        g: b at rest with a = 0 (gravity load), (N, 3), N and N m.
    """

    J: np.ndarray
    A: np.ndarray
    g: np.ndarray


def rest_dynamics(mech: Mechanism, x: np.ndarray) -> RestDynamics:
    """J, A and g at the poses ``x`` (N, 3) from the screw inverse dynamics (b is affine in a).

    Raises:
        UnreachablePoseError: a pose that some chain cannot reach.
    """
    x = np.asarray(x, dtype=float).reshape(-1, 3)
    N = x.shape[0]
    acc = np.zeros((3 * N, 3))
    acc[N : 2 * N, 0] = 1.0
    acc[2 * N :, 1] = 1.0
    dyn = inverse_dynamics(
        mech, np.tile(x, (3, 1)), np.zeros((3 * N, 3)), acc, continuous=False, with_cond=False
    )
    b = dyn.b.reshape(3, N, 3)
    A = np.stack((b[1] - b[0], b[2] - b[0]), axis=-1)
    return RestDynamics(J=np.ascontiguousarray(dyn.J[:N]), A=A, g=b[0].copy())


def _limits(limits, n: int) -> np.ndarray:
    lim = np.broadcast_to(np.asarray(limits, dtype=float), (n,))
    if not np.all(lim > 0):
        raise RRRError(f"torque limits must be positive, got {lim.tolist()}")
    return lim


def zonotope_halfspaces(J: np.ndarray, limits) -> tuple[np.ndarray, np.ndarray]:
    """Half-space form ``C b <= h`` of the zonotope {J^T tau : |tau_i| <= l_i}.

    Args:
        J: (N, n, 3); limits: (n,) or scalar, N m (inf allowed: no bound from that motor).

    Returns:
        C (N, m, 3), h (N, m), m = n (n - 1): both signs of every pair normal j_i x j_j; a
        parallel pair has h = inf.
    """
    J = np.asarray(J, dtype=float)
    n = J.shape[1]
    lim = _limits(limits, n)
    pairs = list(combinations(range(n), 2))
    c = np.stack([np.cross(J[:, i], J[:, j]) for i, j in pairs], axis=1)  # (N, P, 3)
    size = np.stack(
        [np.linalg.norm(J[:, i], axis=-1) * np.linalg.norm(J[:, j], axis=-1) for i, j in pairs],
        axis=1,
    )
    with np.errstate(invalid="ignore"):  # inf * 0 for a motor with no limit and c^T j_k = 0
        h = np.nansum(lim * np.abs(np.einsum("npk,nik->npi", c, J)), axis=-1)
    h = np.where(np.linalg.norm(c, axis=-1) > PARALLEL_REL * size, h, np.inf)
    return np.concatenate((c, -c), axis=1), np.concatenate((h, h), axis=1)


def preload_halfspaces(J: np.ndarray, limits, mu_min: float) -> tuple[np.ndarray, np.ndarray]:
    """Half-spaces of {J^T tau : |tau_i| <= l_i, B^T tau >= mu_min} for n = 4 (see the module).

    Raises:
        AllocationError: J not 4-chain or rank deficient (from ``null_direction``).
    """
    J = np.asarray(J, dtype=float)
    n = J.shape[1]
    lim = _limits(limits, n)
    C, h = zonotope_halfspaces(J, lim)
    B = null_direction(J)  # (N, 4)
    JtJ = np.einsum("nik,nil->nkl", J, J)
    P = np.einsum("nik,nkl->nil", J, np.linalg.inv(JtJ))  # tau_p = P b, (N, n, 3)
    s = np.sign(B)
    C_mu = s[..., None] * P
    with np.errstate(invalid="ignore"):
        h_mu = np.where(s != 0, lim - float(mu_min) * np.abs(B), np.inf)
    return np.concatenate((C, C_mu), axis=1), np.concatenate((h, h_mu), axis=1)


def _disk_terms(C, h, A, g) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per half-space: the radius at which the disk reaches it, (N, m), its growth direction
    A^T c (N, m, 2) and |A^T c| (N, m). -inf where g violates a half-space nothing moves."""
    slack = h - np.einsum("nmk,nk->nm", C, g)
    w = np.einsum("nmk,nkj->nmj", C, A)
    grow = np.linalg.norm(w, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(grow > 0, slack / grow, np.where(slack >= 0, np.inf, -np.inf))
    return np.where(np.isnan(r), np.inf, r), w, grow  # NaN: inf slack over zero growth


def disk_radius(C: np.ndarray, h: np.ndarray, A: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Largest r >= 0 with ``g + A a`` in {C b <= h} for every |a| <= r, (N,).

    0 where ``g`` itself violates a half-space; inf where nothing bounds the disk.
    """
    return np.maximum(_disk_terms(C, h, A, g)[0].min(axis=1), 0.0)


def worst_direction(C: np.ndarray, h: np.ndarray, A: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The unit in-plane acceleration direction along which the disk of :func:`disk_radius`
    first touches the boundary, (N, 2) (NaN where nothing bounds it)."""
    r, w, grow = _disk_terms(C, h, A, g)
    k = np.argmin(r, axis=1)
    rows = np.arange(C.shape[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        d = w[rows, k] / grow[rows, k, None]
    return np.where(np.isfinite(r[rows, k])[:, None], d, np.nan)


def ray_length(
    C: np.ndarray, h: np.ndarray, A: np.ndarray, g: np.ndarray, u: np.ndarray
) -> np.ndarray:
    """Largest s >= 0 with ``g + s A u`` in {C b <= h}, per pose; u (2,) or (N, 2).

    0 where ``g`` is outside; inf along a direction nothing bounds.
    """
    u = np.broadcast_to(np.asarray(u, dtype=float), (C.shape[0], 2))
    slack = h - np.einsum("nmk,nk->nm", C, g)
    rate = np.einsum("nmk,nkj,nj->nm", C, A, u)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(rate > 0, slack / rate, np.inf)
    s = np.where(np.isnan(s), np.inf, s)
    out = np.maximum(s.min(axis=1), 0.0)
    return np.where(np.all(slack >= 0, axis=1), out, 0.0)


def acceleration_capability(
    mech: Mechanism, x: np.ndarray, *, limits=None, mu_min: float | None = None
) -> np.ndarray:
    """Capability (m/s^2) at the poses ``x`` (N, 3), at rest with alpha = 0, (N,).

    Args:
        mech: the mechanism.
        x: poses; each must be reachable with J of full rank.
        limits: torque limits, N m; default ``mech.torque_limits``.
        mu_min: require the preload mu >= mu_min (4 chains only); None: no preload.
    """
    rd = rest_dynamics(mech, x)
    lim = mech.torque_limits if limits is None else limits
    if mu_min is None:
        C, h = zonotope_halfspaces(rd.J, lim)
    else:
        C, h = preload_halfspaces(rd.J, lim, mu_min)
    return disk_radius(C, h, rd.A, rd.g)


# --------------------------------------------------------------------------- maps


@dataclass(frozen=True)
class CapabilityMap:
    """Workspace maps over a square grid of positions at one orientation (NaN off the map).

    Attributes:
        mechanism: its name.
        xs, ys: grid axes, m.
        phi: platform orientation, rad.
        cond: cond(J), (len(ys), len(xs)); NaN where unreachable.
        sigma_min_Jx: smallest singular value of J_x (rows: the unit actuation wrenches at O',
            force parts dimensionless, moment part in m), same shape.
        capability: acceleration capability, m/s^2, where reachable with cond(J) <= cond_limit.
        capability_preload: the same with mu >= mu_min required; NaN for 3 chains.
        cond_limit: the cond(J) above which no capability is computed.
        mu_min: the preload bound, N m.
    """

    mechanism: str
    xs: np.ndarray
    ys: np.ndarray
    phi: float
    cond: np.ndarray
    sigma_min_Jx: np.ndarray
    capability: np.ndarray
    capability_preload: np.ndarray
    cond_limit: float
    mu_min: float


def capability_map(
    mech: Mechanism,
    *,
    half_width: float = 0.15,
    resolution: int = 61,
    phi: float = 0.0,
    mu_min: float = 0.2,
    cond_limit: float = 1.0e4,
    limits=None,
) -> CapabilityMap:
    """cond(J), sigma_min(J_x) (from :func:`rrr_drake.workspace.conditioning_map`) and the
    capability with and without preload over the same grid, batched over the grid."""
    from rrr_drake.workspace import conditioning_map

    cm = conditioning_map(mech, half_width=half_width, resolution=resolution, phi=phi)
    X, Y = np.meshgrid(cm.xs, cm.ys)
    ok = (cm.cond <= cond_limit).ravel()
    cap = np.full(X.size, np.nan)
    cap_mu = np.full(X.size, np.nan)
    if np.any(ok):
        poses = np.stack((X.ravel()[ok], Y.ravel()[ok], np.full(int(ok.sum()), phi)), -1)
        rd = rest_dynamics(mech, poses)
        lim = mech.torque_limits if limits is None else limits
        cap[ok] = disk_radius(*zonotope_halfspaces(rd.J, lim), rd.A, rd.g)
        if mech.n == 4:
            cap_mu[ok] = disk_radius(*preload_halfspaces(rd.J, lim, mu_min), rd.A, rd.g)
    return CapabilityMap(
        mechanism=mech.name,
        xs=cm.xs,
        ys=cm.ys,
        phi=float(phi),
        cond=cm.cond,
        sigma_min_Jx=cm.sigma_min_Jx,
        capability=cap.reshape(X.shape),
        capability_preload=cap_mu.reshape(X.shape),
        cond_limit=float(cond_limit),
        mu_min=float(mu_min),
    )


# --------------------------------------------------------------------------- LP certificate


def lp_ray_length(
    rd: RestDynamics, k: int, u: np.ndarray, limits, *, mu_min: float | None = None
) -> float | None:
    """max s with J^T tau = g + s A u, |tau_i| <= l_i (and B^T tau >= mu_min) at pose k of
    ``rd``, solved as an LP by Drake's MathematicalProgram; None if infeasible (even at s = 0).

    An independent computation of :func:`ray_length` (no half-spaces), for certificates.
    """
    from pydrake.solvers import MathematicalProgram, Solve

    J, A, g = rd.J[k], rd.A[k], rd.g[k]
    n = J.shape[0]
    lim = _limits(limits, n)
    prog = MathematicalProgram()
    tau = prog.NewContinuousVariables(n, "tau")
    s = prog.NewContinuousVariables(1, "s")[0]
    slope = A @ np.asarray(u, dtype=float)
    prog.AddLinearEqualityConstraint(np.hstack((J.T, -slope[:, None])), g, np.append(tau, s))
    prog.AddBoundingBoxConstraint(-lim, lim, tau)
    prog.AddBoundingBoxConstraint(0.0, LP_S_MAX, s)
    if mu_min is not None:
        B = null_direction(J[None])[0]
        prog.AddLinearConstraint(B[None, :], [float(mu_min)], [np.inf], tau)
    prog.AddLinearCost(-s)
    result = Solve(prog)
    return float(result.GetSolution(s)) if result.is_success() else None


#: Upper bound on the LP's s, m/s^2 (a box keeps the LP bounded where nothing limits a).
LP_S_MAX = 1.0e6


def lp_check(
    mech: Mechanism, m: CapabilityMap, *, points: int = 5, seed: int = 0, limits=None
) -> dict:
    """Certificate of a map: at ``points`` random mapped grid points, the LP along the worst
    direction of the disk against the exact radius, with and without preload.

    Returns:
        ``{"points": k, "max_rel_diff": ..., "max_rel_diff_preload": ... or None}``.
    """
    X, Y = np.meshgrid(m.xs, m.ys)
    mapped = np.isfinite(m.capability) & (m.capability > 0)
    if mech.n == 4:
        mapped &= np.isfinite(m.capability_preload) & (m.capability_preload > 0)
    ok = np.flatnonzero(mapped.ravel())
    pick = np.random.default_rng(seed).choice(ok, size=min(points, ok.size), replace=False)
    poses = np.stack((X.ravel()[pick], Y.ravel()[pick], np.full(pick.size, m.phi)), -1)
    rd = rest_dynamics(mech, poses)
    lim = mech.torque_limits if limits is None else limits
    out = {"points": int(pick.size), "max_rel_diff": None, "max_rel_diff_preload": None}
    cases = [("max_rel_diff", None)] + ([("max_rel_diff_preload", m.mu_min)] if mech.n == 4 else [])
    for key, mu in cases:
        C, h = zonotope_halfspaces(rd.J, lim) if mu is None else preload_halfspaces(rd.J, lim, mu)
        r = disk_radius(C, h, rd.A, rd.g)
        u = worst_direction(C, h, rd.A, rd.g)
        diffs = []
        for k in range(pick.size):
            s = lp_ray_length(rd, k, u[k], lim, mu_min=mu)
            diffs.append(np.inf if s is None else abs(s - r[k]) / r[k])
        out[key] = float(max(diffs)) if diffs else None
    return out
