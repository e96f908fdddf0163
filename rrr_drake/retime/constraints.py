"""The stage constraints of time-optimal path parameterisation along a path x(s).

With u = s'' and x = s'^2 (s' = ds/dt), the chain rule gives xi = x' s' and
xi_dot = x' u + x'' x. The wrench the motors must supply is affine in xi_dot and quadratic in
xi, so along the path

.. math:: b(s) = a_b(s)\\, u + b_b(s)\\, x + c_b(s),

exactly, with the coefficients read off the screw inverse dynamics at three points per stage:
``c_b = b(xi = 0, xi_dot = 0)`` (gravity and external load), ``a_b = b(0, x') - c_b``,
``b_b = b(x', x'') - c_b``. The actuated accelerations thetaddot = J xi' + J' xi have the same
form (``thetaddot_a = J x'``, ``thetaddot_b = J x'' + J' x'``) and the rates are
thetadot = J x' s'.

At each stage the motors may supply any output torques tau with J^T tau = b(u, x) and

* |tau_i| <= (1 - F) torque_limit_i (output side);
* |tau_motor_i| <= (1 - F) motor_torque_limit_i with tau_motor = tau/N + I_r N thetaddot +
  friction (:func:`rrr_drake.dynamics.drives.motor_torques`), affine in (tau, u, x);
* N |thetadot_i| <= (1 - F) motor_speed_limit_i, that is x <= x_max(s);
* with a preload (4 chains): mu = B^T tau >= mu_min (B of
  :func:`rrr_drake.allocation.null_direction`);
* with a held sign pattern sigma: sigma_i tau_i >= tau_min.

These are the rows ``E tau + e_u u + e_x x + e_0 <= 0`` of :class:`StageConstraints`. Writing
tau = tau_p(u, x) + mu B (tau_p the min-norm solution, B = 0 for 3 chains) and eliminating mu
by Fourier-Motzkin gives the exact feasible set of (u, x) per stage as half-planes
``a u + b x + c <= 0`` (:func:`project`), the form TOPP-RA takes.

Friction: the drive's law (smooth Coulomb c tanh(omega / omega_s) plus viscous d omega at the
motor rate omega = N thetadot, :func:`rrr_drake.dynamics.drives.friction_at_motor`) is a function of
s' = sqrt(x), not affine in x, so it enters at a given velocity profile ``sd`` (zero at the two
ends, where the motion is at rest); the solvers iterate it to a fixed point
(:func:`rrr_drake.retime.solve.retime`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rrr_drake.allocation import null_direction
from rrr_drake.allocation.problem import null_basis, reference_chains
from rrr_drake.description.mechanism import Mechanism
from rrr_drake.dynamics.drives import (
    gear_ratios,
    motor_speed_limits,
    motor_torque_limits,
    motor_torques,
)
from rrr_drake.dynamics.screw import inverse_dynamics, min_norm_torques
from rrr_drake.errors import AllocationError
from rrr_drake.retime.path import Path

#: A row whose coefficient on mu is below this (|B| = 1, rows have coefficients of order 1)
#: does not involve mu; the same threshold as the allocation's (ZERO_SLOPE there).
ZERO_SLOPE = 1.0e-12


@dataclass(frozen=True)
class StageDynamics:
    """The affine dynamics of a path, per grid point (K + 1 of them).

    Attributes:
        a_b, b_b, c_b: wrench coefficients, b = a_b u + b_b x + c_b, (K + 1, 3): kg m, kg m,
            N (and N m in the moment row).
        J: Jacobians, (K + 1, n, 3).
        theta_dot_1: J x', the actuated rates per unit s', (K + 1, n), rad/m.
        theta_ddot_a, theta_ddot_b: thetaddot = theta_ddot_a u + theta_ddot_b x, (K + 1, n),
            rad/m.
        tau_p: the min-norm torques of a_b, b_b and c_b, (3, K + 1, n): tau_p(u, x) =
            tau_p[0] u + tau_p[1] x + tau_p[2] solves J^T tau = b(u, x).
    """

    a_b: np.ndarray
    b_b: np.ndarray
    c_b: np.ndarray
    J: np.ndarray
    theta_dot_1: np.ndarray
    theta_ddot_a: np.ndarray
    theta_ddot_b: np.ndarray
    tau_p: np.ndarray


def stage_dynamics(mech: Mechanism, path: Path) -> StageDynamics:
    """The coefficients of :class:`StageDynamics` from three batched inverse-dynamics calls.

    Raises:
        UnreachablePoseError: a pose of the path that some chain cannot reach.
    """
    K1 = path.s.shape[0]
    zero = np.zeros((K1, 3))
    x = np.tile(path.x, (3, 1))
    xi = np.concatenate((zero, zero, path.dx))
    xi_dot = np.concatenate((zero, path.dx, path.ddx))
    wrench = None if path.wrench is None else np.tile(path.wrench, (3, 1))
    dyn = inverse_dynamics(mech, x, xi, xi_dot, wrench, continuous=False, with_cond=False)
    b, thdd = dyn.b.reshape(3, K1, 3), dyn.theta_ddot.reshape(3, K1, mech.n)
    J = np.ascontiguousarray(dyn.jac.J[:K1])
    a_b, b_b, c_b = b[1] - b[0], b[2] - b[0], b[0].copy()
    return StageDynamics(
        a_b=a_b,
        b_b=b_b,
        c_b=c_b,
        J=J,
        theta_dot_1=np.einsum("kij,kj->ki", J, path.dx),
        theta_ddot_a=thdd[1] - thdd[0],
        theta_ddot_b=thdd[2] - thdd[0],
        tau_p=np.stack([min_norm_torques(J, v) for v in (a_b, b_b, c_b)]),
    )


@dataclass(frozen=True)
class Limits:
    """What the motors must respect (see the module docstring).

    Attributes:
        margin: F in [0, 1), the fraction of every torque and speed limit kept free.
        preload_min: mu_min >= 0, N m, or None (no preload; 4 chains only).
        pattern: held signs sigma (n,) of +-1, or None.
        tau_min: dead band of the held pattern, N m (>= 0).
    """

    margin: float = 0.0
    preload_min: float | None = None
    pattern: tuple[int, ...] | None = None
    tau_min: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.margin) and 0.0 <= self.margin < 1.0):
            raise AllocationError(f"margin {self.margin!r}: must be in [0, 1)", param="margin")
        if self.preload_min is not None and not (
            np.isfinite(self.preload_min) and self.preload_min >= 0
        ):
            raise AllocationError(
                f"preload_min {self.preload_min!r} N m: must be >= 0", param="preload_min"
            )
        if not (np.isfinite(self.tau_min) and self.tau_min >= 0):
            raise AllocationError(f"tau_min {self.tau_min!r} N m: must be >= 0", param="tau_min")
        if self.pattern is not None and any(s not in (1, -1) for s in self.pattern):
            raise AllocationError(f"pattern {self.pattern!r}: signs must be +1 or -1")


@dataclass(frozen=True)
class StageConstraints:
    """Rows ``E tau + e_u u + e_x x + e_0 <= 0`` and ``J^T tau = b(u, x)`` per grid point.

    Attributes:
        dyn: the path's dynamics.
        E: (K + 1, m, n); e_u, e_x, e_0: (K + 1, m).
        labels: what each of the m rows is (``output torque limit, motor 2``, ...).
        x_max: the speed limit on x = s'^2, (K + 1,), (m/s)^2 (inf where none).
        B: null basis of J^T, (K + 1, n, n - 3): for 4 chains the null direction B, for more
            the allocation's :func:`~rrr_drake.allocation.problem.null_basis` (its best
            conditioned reference chains); tau = tau_p + B mu.
    """

    dyn: StageDynamics
    E: np.ndarray
    e_u: np.ndarray
    e_x: np.ndarray
    e_0: np.ndarray
    labels: tuple[str, ...]
    x_max: np.ndarray
    B: np.ndarray

    @property
    def stages(self) -> int:
        return int(self.E.shape[0]) - 1


def stage_constraints(
    mech: Mechanism, dyn: StageDynamics, limits: Limits, *, sd: np.ndarray | None = None
) -> StageConstraints:
    """Assemble the rows of :class:`StageConstraints`.

    Args:
        sd: the velocity profile s' (K + 1,) at which the friction is taken (None: at rest, 0).

    Raises:
        AllocationError: a preload on a mechanism that has none (not 4 chains), a pattern of
            the wrong length, or no limit at all (the motion would take no time).
    """
    K1, n = dyn.J.shape[0], mech.n
    if n < 3:
        raise AllocationError(f"{mech.name}: retiming needs 3 or more chains, got {n}")
    keep = 1.0 - limits.margin
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    labels: list[str] = []
    eye = np.eye(n)
    zeros = np.zeros(K1)

    def add(E_row, e_u, e_x, e_0, label):
        rows.append(
            (
                np.broadcast_to(E_row, (K1, n)),
                np.broadcast_to(e_u, (K1,)),
                np.broadcast_to(e_x, (K1,)),
                np.broadcast_to(e_0, (K1,)),
            )
        )
        labels.append(label)

    T = mech.torque_limits
    for i in range(n):
        if np.isfinite(T[i]):
            for sign in (1.0, -1.0):
                add(
                    sign * eye[i], zeros, zeros, -keep * T[i], f"output torque limit, motor {i + 1}"
                )
    L = motor_torque_limits(mech)
    if np.any(np.isfinite(L)):
        # tau_motor = tau / N + r_a u + r_b x + friction, all from drive.motor_torques.
        none = np.zeros((K1, n))
        ratio = gear_ratios(mech)
        r_a = motor_torques(mech, none, none, dyn.theta_ddot_a)
        r_b = motor_torques(mech, none, none, dyn.theta_ddot_b)
        v = zeros if sd is None else np.asarray(sd, dtype=float)
        # The drive's friction law at the motor rates thetadot = J x' s' of the profile.
        friction = motor_torques(mech, none, dyn.theta_dot_1 * v[:, None], none)
        for i in range(n):
            if not np.isfinite(L[i]):
                continue
            N = ratio[i]  # tau_motor = tau / N + ..., rows scaled by N to read in N m of tau
            for sign in (1.0, -1.0):
                add(
                    sign * eye[i],
                    sign * N * r_a[:, i],
                    sign * N * r_b[:, i],
                    sign * N * friction[:, i] - N * keep * L[i],
                    f"motor torque limit, motor {i + 1}",
                )
    if not rows:
        raise AllocationError(
            f"{mech.name}: no torque limit (torque_limit or motor_torque_limit) on any chain; "
            "the time-optimal motion would be instantaneous"
        )
    B = null_space(dyn.J)
    if limits.preload_min is not None and limits.preload_min > 0:
        if n == 3:
            raise AllocationError(
                f"{mech.name}: a {n}-chain mechanism has no internal force to preload; "
                "use --preload-min 0 or --hold-pattern"
            )
        # mu = (N^T N)^-1 N^T tau (tau0 is orthogonal to the null space): mu_j >= mu_min each,
        # as the allocation's preload for n > 4.
        M_mu = np.linalg.solve(np.einsum("kni,knj->kij", B, B), B.transpose(0, 2, 1))
        d = B.shape[2]
        for j in range(d):
            name = "preload mu >= mu_min" if d == 1 else f"preload mu_{j + 1} >= mu_min"
            add(-M_mu[:, j], zeros, zeros, np.full(K1, limits.preload_min), name)
    E, e_u, e_x, e_0 = (np.stack([r[j] for r in rows], axis=1) for j in range(4))
    W = motor_speed_limits(mech)
    w1 = np.abs(dyn.theta_dot_1) * gear_ratios(mech)  # motor speed per unit s'
    with np.errstate(divide="ignore"):
        x_max = np.min(np.where(w1 > 0, (keep * W / w1) ** 2, np.inf), axis=1)
    sc = StageConstraints(
        dyn=dyn,
        E=E,
        e_u=np.ascontiguousarray(e_u),
        e_x=np.ascontiguousarray(e_x),
        e_0=np.ascontiguousarray(e_0),
        labels=tuple(labels),
        x_max=x_max,
        B=B,
    )
    if limits.pattern is None:
        return sc
    return with_pattern(sc, limits.pattern, limits.tau_min)


def with_pattern(sc: StageConstraints, pattern, tau_min: float) -> StageConstraints:
    """``sc`` plus the rows of a held sign pattern: sigma_i tau_i >= tau_min (N m)."""
    K1, n = sc.E.shape[0], sc.E.shape[2]
    if len(pattern) != n:
        raise AllocationError(f"pattern {pattern!r}: expected {n} signs")
    E = -np.asarray(pattern, dtype=float)[:, None] * np.eye(n)
    zero = np.zeros((K1, n))
    return StageConstraints(
        dyn=sc.dyn,
        E=np.concatenate((sc.E, np.broadcast_to(E, (K1, n, n))), axis=1),
        e_u=np.concatenate((sc.e_u, zero), axis=1),
        e_x=np.concatenate((sc.e_x, zero), axis=1),
        e_0=np.concatenate((sc.e_0, np.full((K1, n), float(tau_min))), axis=1),
        labels=sc.labels + tuple(f"held sign pattern, motor {i + 1}" for i in range(n)),
        x_max=sc.x_max,
        B=sc.B,
    )


def null_space(J: np.ndarray) -> np.ndarray:
    """The null basis (K + 1, n, n - 3) of J^T along the path, as the allocation writes it."""
    K1, n = J.shape[:2]
    if n == 3:
        return np.zeros((K1, 3, 0))
    if n == 4:
        return null_direction(J)[..., None]
    return null_basis(J, reference_chains(J))


@dataclass(frozen=True)
class Projection:
    """The feasible (u, x) set per stage: ``a u + b x + c <= 0`` row by row.

    Attributes:
        a, b, c: (K + 1, M) (padded rows are 0 u + 0 x - 1 <= 0).
        pair: (M, 2^d) the rows of :class:`StageConstraints` each row combines (-1: none),
            d = n - 3 the components of mu eliminated.
        x_max: the speed limit, (K + 1,).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    pair: np.ndarray
    x_max: np.ndarray


def project(sc: StageConstraints) -> Projection:
    """Eliminate tau: tau = tau_p(u, x) + B mu, then mu_1, .., mu_d by Fourier-Motzkin (exact).

    Every row r reads ``p_r u + q_r x + k_r + z_r . mu <= 0`` with z_r = E_r B. Eliminating
    one component of mu keeps the rows without it and adds, for every pair with opposite
    coefficients, their positive combination that cancels it; rows no stage forms are dropped.
    For 4 chains that is one elimination (at most m + m^2 / 4 rows); each further component
    can square the count, so :data:`MAX_PROJECTED_FLOATS` bounds what is built. Rows are
    normalised to |(a, b)| = 1 where that is not 0.

    Raises:
        AllocationError: the projection would exceed MAX_PROJECTED_FLOATS.
    """
    P = sc.dyn.tau_p  # tau_p = P0 u + P1 x + P2
    p = np.einsum("kmn,kn->km", sc.E, P[0]) + sc.e_u
    q = np.einsum("kmn,kn->km", sc.E, P[1]) + sc.e_x
    k = np.einsum("kmn,kn->km", sc.E, P[2]) + sc.e_0
    z = np.einsum("kmn,knd->kmd", sc.E, sc.B)
    K1, m = p.shape
    pair = np.arange(m)[:, None]
    for j in range(z.shape[2]):
        p, q, k, z, pair = _eliminate(p, q, k, z, pair, j, sc.E.shape[2])
    # TOPP-RA's constraint takes the rows through an (M, M) matrix (topp_ra.StageRows).
    M = p.shape[1]
    _check_size(M * M, f"{M} rows per stage, an {M} x {M} matrix in its solver", sc.E.shape[2])
    norm = np.hypot(p, q)
    scale = np.where(norm > 0, 1.0 / np.where(norm > 0, norm, 1.0), 1.0)
    return Projection(a=p * scale, b=q * scale, c=k * scale, pair=pair, x_max=sc.x_max)


#: The projected rows (K + 1) x M x 3 floats are refused above this (about 0.8 GB): with more
#: than 4 chains each eliminated component of mu can square the row count.
MAX_PROJECTED_FLOATS = 100_000_000


def _check_size(floats: int, need: str, n_chains: int) -> None:
    """Refuse, before building them, arrays above MAX_PROJECTED_FLOATS (``need``: what)."""
    if floats > MAX_PROJECTED_FLOATS:
        raise AllocationError(
            f"{n_chains} chains: the projection for TOPP-RA needs {need} ({floats:.3g} floats, "
            f"more than {MAX_PROJECTED_FLOATS:.0e}); retime handles fewer chains with this "
            "allocation (6 at most on the mechanisms tested)"
        )


def _rows_size(K1: int, rows: int, n_chains: int, least: bool = False) -> None:
    need = f"{'at least ' if least else ''}{rows} rows per stage on {K1} grid points"
    _check_size(3 * K1 * rows, need, n_chains)


def _eliminate(p, q, k, z, pair, j, n_chains):
    """One Fourier-Motzkin step on mu_j; padded rows are 0 u + 0 x - 1 <= 0."""
    K1, m = p.shape
    zj = z[:, :, j]
    flat = np.abs(zj) <= ZERO_SLOPE
    keep = flat.any(axis=0)
    parts = [
        (
            np.where(flat, p, 0.0)[:, keep],
            np.where(flat, q, 0.0)[:, keep],
            np.where(flat, k, -1.0)[:, keep],
            np.where(flat[..., None], z, 0.0)[:, keep],
            np.concatenate((pair, np.full_like(pair, -1)), axis=1)[keep],
        )
    ]
    if not np.all(flat):
        pos, neg = zj > ZERO_SLOPE, zj < -ZERO_SLOPE
        # Every stage forms npos * nneg pairs: at least the most of them are built.
        most = int(keep.sum() + (pos.sum(axis=1) * neg.sum(axis=1)).max())
        _rows_size(K1, most, n_chains, least=True)
        cp, cn = np.flatnonzero(pos.any(axis=0)), np.flatnonzero(neg.any(axis=0))
        _check_size(cp.size * cn.size, f"{cp.size} x {cn.size} candidate pairs", n_chains)
        formed = pos[:, cp].T.astype(float) @ neg[:, cn].astype(float)  # pairs some stage forms
        ip, iq = np.nonzero(formed)
        ip, iq = cp[ip], cn[iq]
        _rows_size(K1, int(keep.sum()) + ip.size, n_chains)
        ok = (zj[:, ip] > ZERO_SLOPE) & (zj[:, iq] < -ZERO_SLOPE)
        with np.errstate(divide="ignore", invalid="ignore"):
            wp = np.where(ok, 1.0 / zj[:, ip], 0.0)
            wq = np.where(ok, -1.0 / zj[:, iq], 0.0)
        parts.append(
            (
                wp * p[:, ip] + wq * p[:, iq],
                wp * q[:, ip] + wq * q[:, iq],
                np.where(ok, wp * k[:, ip] + wq * k[:, iq], -1.0),
                wp[..., None] * z[:, ip] + wq[..., None] * z[:, iq],
                np.concatenate((pair[ip], pair[iq]), axis=1),
            )
        )
    cols = zip(*parts, strict=True)
    p, q, k, z, pair = (np.concatenate(v, axis=1 if i < 4 else 0) for i, v in enumerate(cols))
    z[:, :, j] = 0.0
    return p, q, k, z, pair
