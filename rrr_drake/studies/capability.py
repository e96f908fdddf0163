"""Acceleration capability: the largest platform acceleration every direction of the plane can get.

At a pose ``x`` at rest (twist 0) with no angular acceleration, the platform wrench the chains
need at O' and the actuated accelerations are affine in the in-plane acceleration
``a = (a_x, a_y)``:

.. math:: b(a) = g + A a, \\quad \\ddot\\theta(a) = Q a,

with ``g = b(x, 0, 0)`` the wrench that holds the platform against gravity, ``A = db/da``
(3 x 2) and ``Q = d thetaddot / da`` (n x 2), from the screw inverse dynamics.

**Limits.** Motor i has the output limit ``|tau_i| <= l_i`` and, with a
``motor_torque_limit`` L_i, the limit ``|u_i| <= L_i`` on its shaft torque
``u_i = tau_i / N_i + r_i`` (:func:`rrr_drake.dynamics.drives.motor_torques`; ``r_i`` is that torque
at ``tau_i = 0``: the rotor term ``I_r N_i thetaddot_i``, friction being zero at rest). So tau_i
lies in the output box intersected with a motor box shifted by the rotor term,

.. math:: \\max(-l_i, N_i(-L_i - r_i)) \\le \\tau_i \\le \\min(l_i, N_i(L_i - r_i)),

and r is linear in a. The reachable wrenches are the zonotope ``J^T [lo, hi]``: its generators
``j_k`` (the rows of J) are fixed, only its centre and widths move with r. Its facets are
normal to pairs of generators, ``c = j_i x j_j`` (both signs), with support

.. math:: h_c = \\sum_k |s_k| \\min(l_k, N_k L_k - \\operatorname{sign}(s_k) N_k r_k),
          \\quad s_k = c^T j_k

(``s_i = s_j = 0``). The minimum of two affine terms is the minimum over which limit binds, so
with S the set of motors whose motor limit is taken, ``c^T b <= h_c`` for all b is

.. math:: c^T b + \\sum_{k \\in S} s_k N_k r_k
          \\le \\sum_{k \\notin S} |s_k| l_k + \\sum_{k \\in S} |s_k| N_k L_k
          \\quad \\text{for every } S,

linear in (b, r): ``2^m`` half-spaces per normal and sign, m <= n - 2 the motors outside the
pair that have a motor limit. S = {} is the zonotope of the output limits alone; S = every
motor is the zonotope of the joint torques ``tau + N^2 I_r thetaddot`` within ``N L`` (the
rotors' inertia added to the load). The box must not be empty: ``|N_k r_k| <= l_k + N_k L_k``.
With motor limits the wrench set is no longer one zonotope in b; it is the polytope
``{(b, r) : C b + D r <= h}`` of :func:`limit_halfspaces`, exact for generators in general
position.

**Preload** (n >= 4, every ``mu_j >= mu_min`` with ``tau = P b + N mu``, ``P = J (J^T J)^-1``
and N the allocation's null basis of :func:`rrr_drake.allocation.null_basis` against its
reference chains; for n = 4 the unit null direction B, ``mu = B^T tau``): the projection of
the preload rows to (b, r) by :mod:`rrr_drake.studies.capability_preload`, exact. For n = 4 it is,
for every motor with ``s_k = sign(B_k) != 0``,

.. math:: s_k P_k b \\le l_k - \\mu_{min} |B_k|, \\quad
          s_k P_k b + s_k N_k r_k \\le N_k L_k - \\mu_{min} |B_k|,

two more half-spaces per motor (the second only with a motor limit); for n > 4 one per circuit
of the basis rows and the preload rows and per choice of limits.

**Capability.** With ``b = g + A a`` and ``r = R a`` the half-spaces become ``E a <= f`` in
the plane of accelerations, and the capability is the radius of the largest disk ``|a| <= r``
inside them, ``r = min_m f_m / |E_m|`` exactly (0 where some ``f_m < 0``: the motors cannot
even hold the platform at rest). The half-space that attains the minimum says which limit
binds: ``output``, ``motor`` or both (``output+motor``). Everything is batched over poses.
:mod:`rrr_drake.studies.capability_certificate` checks the radius both ways with radial LPs. Units:
a in m/s^2, tau and l in N m at the output, u, r and L in N m at the motor shaft, b in
(N, N, N m).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from rrr_drake.allocation import reference_chains
from rrr_drake.description.mechanism import Mechanism
from rrr_drake.dynamics.drives import gear_ratios, motor_torque_limits, motor_torques
from rrr_drake.dynamics.screw import inverse_dynamics
from rrr_drake.errors import RRRError
from rrr_drake.studies.capability_preload import preload_row_count, preload_rows

#: A generator pair whose cross product is shorter than this fraction of |j_i| |j_j| is taken as
#: parallel: it spans no facet (its normal is round-off), so it bounds nothing.
PARALLEL_REL = 1.0e-12

#: Floats per block of the half-space computation (16 MB): a block of P poses holds
#: P m (n + 6) of them, m <= n (n - 1) 2^(n-2) + 4 n half-spaces per pose (64 for n = 4, 3616
#: for n = 8), plus with a preload at most ``preload_row_count`` (4 for n = 4 without motor
#: limits, 3818 for n = 8), so memory stays bounded in the grid size and the number of chains.
BLOCK_FLOATS = 2**21


#: Which limits a half-space is made of (:attr:`LimitHalfspaces.binds`).
BINDS = ("output", "motor", "output+motor")


@dataclass(frozen=True)
class RestDynamics:
    """The affine maps a -> b and a -> thetaddot at rest, per pose.

    Attributes:
        J: Jacobians, (N, n, 3), rad/m and rad/rad.
        A: d b / d (a_x, a_y), (N, 3, 2), kg and kg m.
        g: b at rest with a = 0 (gravity load), (N, 3), N and N m.
        Q: d thetaddot / d (a_x, a_y), (N, n, 2), rad/m (thetaddot(0) = 0 at rest).
    """

    J: np.ndarray
    A: np.ndarray
    g: np.ndarray
    Q: np.ndarray

    def take(self, k) -> RestDynamics:
        """The poses ``k`` (an index array or slice)."""
        return RestDynamics(J=self.J[k], A=self.A[k], g=self.g[k], Q=self.Q[k])


def rest_dynamics(mech: Mechanism, x: np.ndarray) -> RestDynamics:
    """J, A, g and Q at the poses ``x`` (N, 3) from the screw inverse dynamics (b and thetaddot
    are affine in a at rest).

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
    q = np.asarray(dyn.theta_ddot).reshape(3, N, mech.n)
    return RestDynamics(
        J=np.ascontiguousarray(dyn.J[:N]),
        A=np.stack((b[1] - b[0], b[2] - b[0]), axis=-1),
        g=b[0].copy(),
        Q=np.stack((q[1] - q[0], q[2] - q[0]), axis=-1),
    )


def _limits(limits, n: int, what: str = "torque limits") -> np.ndarray:
    lim = np.broadcast_to(np.asarray(limits, dtype=float), (n,))
    if not np.all(lim > 0):
        raise RRRError(f"{what} must be positive, got {lim.tolist()}")
    return lim


@dataclass(frozen=True)
class LimitHalfspaces:
    """The wrenches the motors reach within their output and motor limits, per pose:
    ``{(b, r) : C b + D r <= h}`` (the module docstring derives it).

    ``r`` is the motor-shaft torque each drive needs at zero output torque,
    ``motor_torques(mech, 0, thetadot, thetaddot)`` of :mod:`rrr_drake.description.drive` (the rotor
    inertia's ``I_r N thetaddot`` and friction), N m; for a state and an acceleration it is
    affine in thetaddot, so along a path the half-spaces stay linear in the path acceleration.

    Attributes:
        C: (N, m, 3) on b, the wrench at O' (N, N, N m).
        D: (N, m, n) on r, N m at the motor shafts (zero without motor limits).
        h: (N, m), inf for a half-space that bounds nothing (parallel pair, no limit).
        binds: (m,) which limits each half-space is made of, one of :data:`BINDS`.
    """

    C: np.ndarray
    D: np.ndarray
    h: np.ndarray
    binds: tuple[str, ...]


def limit_halfspaces(
    J: np.ndarray,
    limits,
    *,
    gear_ratio=1.0,
    motor_limits=np.inf,
    mu_min: float | None = None,
    reference: tuple[int, int, int] | None = None,
) -> LimitHalfspaces:
    """Half-spaces of {J^T tau : |tau_i| <= l_i, |tau_i / N_i + r_i| <= L_i (, N^+ tau >= mu_min)}.

    Args:
        J: (N, n, 3).
        limits: output limits l, (n,) or scalar, N m (inf: none).
        gear_ratio: N per motor, (n,) or scalar.
        motor_limits: L per motor, (n,) or scalar, N m at the shaft (inf: none).
        mu_min: require every preload mu_j >= mu_min (n >= 4); None: no preload.
        reference: the null basis' reference chains, 0-based (n > 4); None:
            ``reference_chains(J)`` of this batch.

    Raises:
        AllocationError: a preload with fewer than 4 chains, or a null basis that is singular
            at a pose (``null_basis``).
    """
    J = np.asarray(J, dtype=float)
    N_poses, n = J.shape[:2]
    lim = _limits(limits, n)
    ratio = _limits(gear_ratio, n, "gear ratios")
    L = _limits(motor_limits, n, "motor torque limits")
    motor = np.isfinite(L)
    NL = ratio * L
    C, D, h, binds = [], [], [], []

    def row(c, d, hh, bind):
        C.append(c)
        D.append(d)
        h.append(hh)
        binds.append(bind)

    zero_d = np.zeros((N_poses, n))
    for i, j in combinations(range(n), 2):
        c = np.cross(J[:, i], J[:, j])  # (N, 3)
        size = np.linalg.norm(J[:, i], axis=-1) * np.linalg.norm(J[:, j], axis=-1)
        parallel = np.linalg.norm(c, axis=-1) <= PARALLEL_REL * size
        s = np.einsum("nk,nik->ni", c, J)
        s[:, [i, j]] = 0.0  # c is orthogonal to its own generators (round-off otherwise)
        others = [k for k in range(n) if k not in (i, j)]
        choosable = [k for k in others if motor[k]]
        with np.errstate(invalid="ignore"):  # inf * 0: no limit on a motor c does not see
            out_terms = np.where(s == 0, 0.0, np.abs(s) * lim)
            mot_terms = np.where(s == 0, 0.0, np.abs(s) * NL)
        for size_S in range(len(choosable) + 1):
            for S in combinations(choosable, size_S):
                S = list(S)
                use = np.zeros(n, dtype=bool)
                use[S] = True
                hh = np.where(use, mot_terms, out_terms).sum(axis=1)
                hh = np.where(parallel, np.inf, hh)
                d = zero_d.copy()
                d[:, S] = s[:, S] * ratio[S]
                bind = "output" if not S else "motor" if len(S) == len(others) else BINDS[2]
                row(c, d, hh, bind)
                row(-c, -d, hh, bind)
    for k in np.flatnonzero(motor):  # the box is not empty: |N_k r_k| <= l_k + N_k L_k
        d = zero_d.copy()
        d[:, k] = ratio[k]
        for sign in (1.0, -1.0):
            row(np.zeros((N_poses, 3)), sign * d, np.full(N_poses, lim[k] + NL[k]), BINDS[2])
    C, D, h = [np.stack(a, axis=1) for a in (C, D, h)]
    if mu_min is not None:
        groups = list(preload_rows(J, lim, ratio, NL, motor, float(mu_min), reference=reference))
        C, D, h = (
            np.concatenate([a] + [g[i] for g in groups], axis=1) for i, a in enumerate((C, D, h))
        )
        binds += [b for g in groups for b in g[3]]
    return LimitHalfspaces(C=C, D=D, h=h, binds=tuple(binds))


def mechanism_halfspaces(
    mech: Mechanism, J: np.ndarray, *, limits=None, motor_limits=None, mu_min=None,
    reference=None,
) -> LimitHalfspaces:  # fmt: skip
    """:func:`limit_halfspaces` with the mechanism's limits and gear ratios.

    Args:
        limits: output limits, N m; default ``mech.torque_limits``.
        motor_limits: motor-shaft limits, N m; default each chain's ``motor_torque_limit``
            (inf where none; pass ``np.inf`` for the output limits alone).
    """
    return limit_halfspaces(
        J,
        mech.torque_limits if limits is None else limits,
        gear_ratio=gear_ratios(mech),
        motor_limits=motor_torque_limits(mech) if motor_limits is None else motor_limits,
        mu_min=mu_min,
        reference=reference,
    )


def rotor_terms(mech: Mechanism, rd: RestDynamics) -> tuple[np.ndarray, np.ndarray]:
    """r at a = 0 (N, n) and R = dr/da (N, n, 2) at rest, from :func:`drive.motor_torques`
    at zero output torque (N m at the motor shafts per m/s^2)."""
    zero = np.zeros(rd.Q.shape[:2])
    r0 = motor_torques(mech, zero, zero, zero)
    R = np.stack([motor_torques(mech, zero, zero, rd.Q[..., j]) - r0 for j in (0, 1)], -1)
    return r0, R


@dataclass(frozen=True)
class AccelerationHalfspaces:
    """The accelerations a = (a_x, a_y) reachable at rest: ``{a : E a <= f}`` per pose.

    Attributes:
        E: (N, m, 2), f: (N, m) (f in the units of the limit, E per m/s^2).
        binds: (m,) which limits each half-space is made of, one of :data:`BINDS`.
    """

    E: np.ndarray
    f: np.ndarray
    binds: tuple[str, ...]


def acceleration_halfspaces(
    mech: Mechanism, rd: RestDynamics, *, limits=None, motor_limits=None, mu_min=None,
    reference=None,
) -> AccelerationHalfspaces:  # fmt: skip
    """The polytope of accelerations at rest with output and motor limits (b = g + A a and
    r = r0 + R a substituted into :func:`mechanism_halfspaces`)."""
    hs = mechanism_halfspaces(
        mech, rd.J, limits=limits, motor_limits=motor_limits, mu_min=mu_min, reference=reference
    )
    r0, R = rotor_terms(mech, rd)
    E = np.einsum("nmk,nkj->nmj", hs.C, rd.A) + np.einsum("nmk,nkj->nmj", hs.D, R)
    f = hs.h - np.einsum("nmk,nk->nm", hs.C, rd.g) - np.einsum("nmk,nk->nm", hs.D, r0)
    return AccelerationHalfspaces(E=E, f=f, binds=hs.binds)


def _disk_terms(E: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per half-space: the radius at which the disk reaches it (N, m) and |E| (N, m);
    -inf where a = 0 violates a half-space nothing moves."""
    grow = np.linalg.norm(E, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(grow > 0, f / grow, np.where(f >= 0, np.inf, -np.inf))
    return np.where(np.isnan(r), np.inf, r), grow  # NaN: inf slack over zero growth


def disk_radius(E: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Largest r >= 0 with every |a| <= r in {E a <= f}, (N,).

    0 where a = 0 itself violates a half-space; inf where nothing bounds the disk.
    """
    return np.maximum(_disk_terms(E, f)[0].min(axis=1), 0.0)


def binding_halfspace(E: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Index of the half-space the disk of :func:`disk_radius` touches first, (N,)."""
    return np.argmin(_disk_terms(E, f)[0], axis=1)


def worst_direction(E: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The unit acceleration direction along which the disk of :func:`disk_radius` first
    touches the boundary, (N, 2) (NaN where nothing bounds it)."""
    r, grow = _disk_terms(E, f)
    k = np.argmin(r, axis=1)
    rows = np.arange(E.shape[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        d = E[rows, k] / grow[rows, k, None]
    return np.where(np.isfinite(r[rows, k])[:, None], d, np.nan)


def ray_length(E: np.ndarray, f: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Largest s >= 0 with ``s u`` in {E a <= f}, per pose; u (2,) or (N, 2).

    0 where a = 0 is outside; inf along a direction nothing bounds.
    """
    u = np.broadcast_to(np.asarray(u, dtype=float), (E.shape[0], 2))
    rate = np.einsum("nmj,nj->nm", E, u)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(rate > 0, f / rate, np.inf)
    s = np.where(np.isnan(s), np.inf, s)
    out = np.maximum(s.min(axis=1), 0.0)
    return np.where(np.all(f >= 0, axis=1), out, 0.0)


@dataclass(frozen=True)
class Capability:
    """Capability at a batch of poses.

    Attributes:
        radius: m/s^2, (N,).
        binds: (N,) which limits bind at each pose (:data:`BINDS`; "" where nothing bounds).
    """

    radius: np.ndarray
    binds: np.ndarray


def capability_at(
    mech: Mechanism, rd: RestDynamics, *, limits=None, motor_limits=None, mu_min=None,
    reference=None,
) -> Capability:  # fmt: skip
    """The capability at the poses of ``rd`` and which limit binds, in blocks of poses of at
    most :data:`BLOCK_FLOATS` floats (memory bounded in the number of poses).

    ``reference``: the null basis' reference chains of the preload (0-based); None:
    ``reference_chains(rd.J)`` over all the poses, one triple for every block.
    """
    N, n = rd.J.shape[:2]
    rows = n * (n - 1) * 2 ** max(n - 2, 0) + 4 * n
    if mu_min is not None:
        L = motor_torque_limits(mech) if motor_limits is None else motor_limits
        rows += preload_row_count(n, np.isfinite(np.broadcast_to(L, (n,))))
        if reference is None and n > 4:
            reference = reference_chains(rd.J)
    block = max(1, BLOCK_FLOATS // (rows * (n + 6)))
    radius, binds = np.empty(N), np.empty(N, dtype=object)
    for start in range(0, N, block):
        sl = slice(start, min(N, start + block))
        hs = acceleration_halfspaces(
            mech, rd.take(sl), limits=limits, motor_limits=motor_limits, mu_min=mu_min,
            reference=reference,
        )  # fmt: skip
        r = disk_radius(hs.E, hs.f)
        k = binding_halfspace(hs.E, hs.f)
        radius[sl] = r
        binds[sl] = np.where(np.isfinite(r), np.asarray(hs.binds, dtype=object)[k], "")
    return Capability(radius=radius, binds=binds.astype(str))


def acceleration_capability(
    mech: Mechanism,
    x: np.ndarray,
    *,
    limits=None,
    motor_limits=None,
    mu_min: float | None = None,
    reference: tuple[int, int, int] | None = None,
) -> np.ndarray:
    """Capability (m/s^2) at the poses ``x`` (N, 3), at rest with alpha = 0, (N,).

    Args:
        mech: the mechanism.
        x: poses; each must be reachable with J of full rank.
        limits: output torque limits, N m; default ``mech.torque_limits``.
        motor_limits: motor-shaft limits, N m; default the chains' ``motor_torque_limit``
            (``np.inf``: the output limits alone).
        mu_min: require every preload mu_j >= mu_min (n >= 4); None: no preload.
        reference: the preload's reference chains (0-based, n > 4); None:
            ``reference_chains`` over the poses ``x``.
    """
    rd = rest_dynamics(mech, x)
    return capability_at(
        mech, rd, limits=limits, motor_limits=motor_limits, mu_min=mu_min, reference=reference
    ).radius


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
        capability: acceleration capability, m/s^2, where reachable with cond(J) <= cond_limit,
            within the output and the motor torque limits.
        capability_preload: the same with every mu_j >= mu_min required; NaN for 3 chains.
        binds, binds_preload: which limits bind at each point (:data:`BINDS`; "" off the map).
        cond_limit: the cond(J) above which no capability is computed.
        mu_min: the preload bound, N m.
        motor_limited: whether any motor-shaft limit entered.
        reference: the preload's reference chains (0-based; :func:`rrr_drake.allocation.
            reference_chains` over the mapped points), None for 3 chains.
    """

    mechanism: str
    xs: np.ndarray
    ys: np.ndarray
    phi: float
    cond: np.ndarray
    sigma_min_Jx: np.ndarray
    capability: np.ndarray
    capability_preload: np.ndarray
    binds: np.ndarray
    binds_preload: np.ndarray
    cond_limit: float
    mu_min: float
    motor_limited: bool
    reference: tuple[int, int, int] | None = None


def capability_map(
    mech: Mechanism,
    *,
    half_width: float = 0.15,
    resolution: int = 61,
    phi: float = 0.0,
    mu_min: float = 0.2,
    cond_limit: float = 1.0e4,
    limits=None,
    motor_limits=None,
    reference: tuple[int, int, int] | None = None,
) -> CapabilityMap:
    """cond(J), sigma_min(J_x) (from :func:`rrr_drake.studies.workspace.conditioning_map`) and the
    capability with and without preload over the same grid, batched over the grid.

    ``limits`` and ``motor_limits`` as in :func:`acceleration_capability`; ``reference``: the
    preload's reference chains (0-based, n > 4); None: ``reference_chains`` over the mapped
    points.
    """
    from rrr_drake.studies.workspace import conditioning_map

    cm = conditioning_map(mech, half_width=half_width, resolution=resolution, phi=phi)
    X, Y = np.meshgrid(cm.xs, cm.ys)
    ok = (cm.cond <= cond_limit).ravel()
    cap, cap_mu = np.full(X.size, np.nan), np.full(X.size, np.nan)
    binds, binds_mu = np.full(X.size, "", dtype=object), np.full(X.size, "", dtype=object)
    kw = {"limits": limits, "motor_limits": motor_limits}
    if mech.n < 4:
        reference = None
    if np.any(ok):
        poses = np.stack((X.ravel()[ok], Y.ravel()[ok], np.full(int(ok.sum()), phi)), -1)
        rd = rest_dynamics(mech, poses)
        free = capability_at(mech, rd, **kw)
        cap[ok], binds[ok] = free.radius, free.binds
        if mech.n >= 4:
            if reference is None:
                reference = reference_chains(rd.J)
            pre = capability_at(mech, rd, mu_min=mu_min, reference=reference, **kw)
            cap_mu[ok], binds_mu[ok] = pre.radius, pre.binds
    L = motor_torque_limits(mech) if motor_limits is None else motor_limits
    return CapabilityMap(
        mechanism=mech.name,
        xs=cm.xs,
        ys=cm.ys,
        phi=float(phi),
        cond=cm.cond,
        sigma_min_Jx=cm.sigma_min_Jx,
        capability=cap.reshape(X.shape),
        capability_preload=cap_mu.reshape(X.shape),
        binds=binds.astype(str).reshape(X.shape),
        binds_preload=binds_mu.astype(str).reshape(X.shape),
        cond_limit=float(cond_limit),
        mu_min=float(mu_min),
        motor_limited=bool(np.any(np.isfinite(np.broadcast_to(L, (mech.n,))))),
        reference=reference,
    )
