"""Batched kinematics of a planar n-RRR: closed-form IK, Newton FK and the screw Jacobian.

Every function works on a batch of N samples: poses ``x`` of shape (N, 3) = (x, y, phi).
Per-chain quantities have shape (N, n); points have shape (N, n, 2). Nothing loops over samples.

Planar screws (Gao & Zhang 2014, Eq. 1-3): a twist is ``xi = (v_x, v_y, omega)``, the velocity
of the reference point and the angular rate; a wrench is ``zeta = (f_x, f_y, m_z)``, the force
and the moment about the same reference point. Here the reference point is the platform origin
O' at the current pose, so ``xi_p`` is the platform twist of the trajectory files.

.. math:: \\zeta \\circ \\xi = f_x v_x + f_y v_y + m_z \\omega
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.errors import ConvergenceError, InputError, SingularityError, UnreachablePoseError

#: Default limit on cond(J) above which a pose counts as singular. J mixes 1/m (translation)
#: and 1 (rotation) columns; well-conditioned poses of the presets sit around 2-10, so 1e4
#: flags a pose whose torques are amplified thousands of times, well before numerical breakdown.
DEFAULT_COND_LIMIT = 1.0e4

#: Forward-kinematics stopping rule on the loop-closure residual | |C_i - B_i| - l_i2 |, in m.
#: Rounding puts a floor of about eps * 0.2 m ~ 4e-17 m under it; 1e-12 m is far above that floor
#: and far below any physical tolerance.
FK_TOLERANCE = 1.0e-12
FK_MAX_ITERATIONS = 50


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of the cross product of two in-plane vectors, over the last axis."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def perp(a: np.ndarray) -> np.ndarray:
    """e_z x a for in-plane vectors over the last axis (a rotation by +90 degrees)."""
    return np.stack((-a[..., 1], a[..., 0]), axis=-1)


def rotation(phi: np.ndarray) -> np.ndarray:
    """Planar rotation matrices R(phi), shape phi.shape + (2, 2)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.stack((np.stack((c, -s), -1), np.stack((s, c), -1)), -2)


def as_batch(x: np.ndarray, name: str = "x", n_samples: int | None = None) -> np.ndarray:
    """Return ``x`` as a float array of shape (N, 3) (a single (3,) row becomes (1, 3)).

    Args:
        n_samples: if given, the N that ``x`` must have.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != 3 or (n_samples is not None and x.shape[0] != n_samples):
        want = "N" if n_samples is None else str(n_samples)
        raise ValueError(f"{name}: expected shape ({want}, 3), got {x.shape}")
    return x


def sample_label(k: int, t: np.ndarray | None) -> str:
    """``sample k`` (with its time if ``t`` is given), for error messages."""
    return f"sample {k}" if t is None else f"sample {k} (t = {t[k]:.6g} s)"


# ------------------------------------------------------------------------- screws (Eq. 1-3)


def revolute_twist(p_WJ: np.ndarray, p_WR: np.ndarray) -> np.ndarray:
    """Unit twist of a revolute joint at ``p_WJ`` about e_z, referenced at ``p_WR``.

    Returns (..., 3) = (e_z x (p_WR - p_WJ), 1).
    """
    v = perp(p_WR - p_WJ)
    return np.concatenate((v, np.ones(v.shape[:-1] + (1,))), axis=-1)


def line_wrench(p_WQ: np.ndarray, f_W: np.ndarray, p_WR: np.ndarray) -> np.ndarray:
    """Wrench of a force ``f_W`` acting along a line through ``p_WQ``, referenced at ``p_WR``."""
    m = cross2(p_WQ - p_WR, f_W)
    return np.concatenate((f_W, m[..., None]), axis=-1)


def reciprocal_product(zeta: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """zeta o xi = f . v + m omega, over the last axis (zero means reciprocal)."""
    return np.einsum("...k,...k->...", zeta, xi)


# --------------------------------------------------------------------------- IK


@dataclass(frozen=True)
class ChainPoses:
    """Result of the inverse kinematics for N samples of an n-chain mechanism.

    Attributes:
        x: platform poses, (N, 3).
        theta1: absolute angles of links i1 from the world x axis, (N, n), rad.
        theta2: absolute angles of links i2, (N, n), rad.
        p_WB: passive joints B_i, (N, n, 2), m.
        p_WC: platform joints C_i, (N, n, 2), m.
        s_W: C_i - O' in W, (N, n, 2), m.
    """

    x: np.ndarray
    theta1: np.ndarray
    theta2: np.ndarray
    p_WB: np.ndarray
    p_WC: np.ndarray
    s_W: np.ndarray


def platform_points(mech: Mechanism, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Platform joints: ``(p_WC, s_W)``, each (N, n, 2)."""
    x = as_batch(x)
    R_WP = rotation(x[:, 2])
    s_W = np.einsum("nij,cj->nci", R_WP, mech.attach)
    return x[:, None, :2] + s_W, s_W


def reachable(mech: Mechanism, x: np.ndarray) -> np.ndarray:
    """Mask (N,) of the poses that every chain can reach strictly inside its annulus."""
    p_WC, _ = platform_points(mech, x)
    d = p_WC - mech.base
    L = np.hypot(d[..., 0], d[..., 1])
    return np.all((L < mech.l1 + mech.l2) & (L > np.abs(mech.l1 - mech.l2)), axis=1)


#: Samples per block of the batched kernels (IK, Jacobian, cond, inverse dynamics). A block's
#: temporaries are (n, BLOCK) arrays: at 2048 they stay below glibc's 128 KiB mmap threshold
#: for n <= 7 (so they are recycled from the heap instead of being mapped and page-faulted
#: afresh) and in the core's cache, while numpy's per-call overhead (~1 us) stays small against
#: the work of one call. Measured on the 4-RRR: 2048-3072 best, 1024 and 8192 up to 2x slower.
BLOCK = 2048


def _blocks(N: int) -> list[slice]:
    return [slice(j, min(j + BLOCK, N)) for j in range(0, N, BLOCK)]


class _ChainParts(NamedTuple):
    """Per-chain IK quantities as (n, N) component arrays, chain-major (the batched hot path:
    every numpy loop then runs along the samples, and per-chain constants broadcast as (n, 1)).
    """

    sx: np.ndarray  # s_W = C_i - O'
    sy: np.ndarray
    cx: np.ndarray  # p_WC
    cy: np.ndarray
    rx: np.ndarray  # p_WB - O_i = l_i1 (cos theta_i1, sin theta_i1)
    ry: np.ndarray
    wx: np.ndarray  # p_WC - p_WB = l_i2 (cos theta_i2, sin theta_i2)
    wy: np.ndarray


class _Consts(NamedTuple):
    """Per-chain constants of a mechanism as (n, 1) columns."""

    ox: np.ndarray
    oy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    l1: np.ndarray
    l2: np.ndarray
    elbow: np.ndarray


def _consts(mech: Mechanism) -> _Consts:
    def col(a):
        return np.ascontiguousarray(a, dtype=float)[:, None]

    return _Consts(
        col(mech.base[:, 0]),
        col(mech.base[:, 1]),
        col(mech.attach[:, 0]),
        col(mech.attach[:, 1]),
        col(mech.l1),
        col(mech.l2),
        col(mech.elbow),
    )


def _chain_parts(
    k: _Consts,
    X: np.ndarray,
    Y: np.ndarray,
    PHI: np.ndarray,
    t: np.ndarray | None = None,
    offset: int = 0,
) -> _ChainParts:
    """Closed-form IK of N samples (X, Y, PHI each (N,)) in chain-major components.

    ``offset`` is the index of the first sample, for the messages.
    """
    c, s = np.cos(PHI), np.sin(PHI)
    sx = c * k.ax - s * k.ay
    sy = s * k.ax + c * k.ay
    cx = X + sx
    cy = Y + sy
    dx = cx - k.ox
    dy = cy - k.oy
    L = np.sqrt(dx * dx + dy * dy)
    outer = k.l1 + k.l2
    inner = np.abs(k.l1 - k.l2)
    bad = (outer <= L) | (inner >= L)
    if bad.any():
        j = int(np.argmax(bad.any(axis=0)))  # the first sample, then its first chain
        i = int(np.argmax(bad[:, j]))
        far = L[i, j] >= outer[i, 0]
        # one pose without times (a simulation step's): there is no sample to name
        single = t is None and offset == 0 and bad.shape[1] == 1
        where = "" if single else f" at {sample_label(j + offset, t)}"
        raise UnreachablePoseError(
            f"chain {i + 1} cannot reach the pose{where}: "
            f"|O_i C_i| = {L[i, j]:.6g} m, {'reach' if far else 'inner reach'} "
            f"{(outer if far else inner)[i, 0]:.6g} m"
        )
    # The angle a at O_i between O_i -> C_i and O_i -> B_i (law of cosines), on the side of the
    # working mode: B_i - O_i = l_i1 (cos a d + elbow sin a e_z x d), d = (C_i - O_i) / L.
    cos_a = (k.l1**2 + L * L - k.l2**2) / (2.0 * k.l1 * L)  # inside (-1, 1) after the check
    sin_a = np.sqrt((1.0 - cos_a) * (1.0 + cos_a))
    f = k.l1 / L
    ca = cos_a * f
    sa = (k.elbow * sin_a) * f
    rx = ca * dx - sa * dy
    ry = ca * dy + sa * dx
    wx = cx - (k.ox + rx)
    wy = cy - (k.oy + ry)
    return _ChainParts(sx, sy, cx, cy, rx, ry, wx, wy)


def _rows(x: np.ndarray) -> np.ndarray:
    """(N, 3) -> contiguous (3, N): the components as rows."""
    return np.ascontiguousarray(x.T)


def _put2(out: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Write chain-major components a, b (n, N) into out (N, n, 2)."""
    out[..., 0] = a.T
    out[..., 1] = b.T
    return out


def _unwrap(theta: np.ndarray) -> np.ndarray:
    """np.unwrap along the samples (axis 0)."""
    return np.unwrap(theta, axis=0) if theta.shape[0] > 1 else theta


def inverse_kinematics(
    mech: Mechanism,
    x: np.ndarray,
    *,
    t: np.ndarray | None = None,
    continuous: bool = True,
    offset: int = 0,
) -> ChainPoses:
    """Closed-form inverse kinematics of every chain in its working mode.

    Args:
        mech: the mechanism.
        x: platform poses (N, 3).
        t: optional sample times, used only in error messages.
        continuous: unwrap the angles along the batch axis (for a sampled trajectory), so that
            theta_i1 is continuous; otherwise every angle lies in (-pi, pi].
        offset: the index of the first sample in a longer trajectory ``t`` (a block of it), for
            the messages.

    Raises:
        UnreachablePoseError: naming the chain, the sample and the distance against the reach.
    """
    x = as_batch(x)
    N, n = x.shape[0], mech.n
    k = _consts(mech)
    theta1, theta2 = np.empty((N, n)), np.empty((N, n))
    p_WB, p_WC, s_W = np.empty((N, n, 2)), np.empty((N, n, 2)), np.empty((N, n, 2))
    for sl in _blocks(N):
        p = _chain_parts(k, *_rows(x[sl]), t, offset + sl.start)
        theta1[sl] = np.arctan2(p.ry, p.rx).T
        theta2[sl] = np.arctan2(p.wy, p.wx).T
        _put2(p_WB[sl], k.ox + p.rx, k.oy + p.ry)
        _put2(p_WC[sl], p.cx, p.cy)
        _put2(s_W[sl], p.sx, p.sy)
    if continuous:
        theta1, theta2 = _unwrap(theta1), _unwrap(theta2)
    return ChainPoses(x=x, theta1=theta1, theta2=theta2, p_WB=p_WB, p_WC=p_WC, s_W=s_W)


# --------------------------------------------------------------------------- Jacobian (Eq. 4-8)


@dataclass(frozen=True)
class ScrewJacobian:
    """The screw-theory Jacobian, thetadot = J xi_p (Eq. 8).

    Attributes:
        zeta_a: actuation wrenches zeta_ia referenced at O', (N, n, 3).
        xi_1: unit twists of the actuated joints referenced at O', (N, n, 3).
        J_x: rows zeta_ia^T, (N, n, 3).
        J_theta: diagonal of J_theta, zeta_ia o xi_i1, (N, n).
        J: J_theta^-1 J_x, (N, n, 3).
    """

    zeta_a: np.ndarray
    xi_1: np.ndarray
    J_x: np.ndarray
    J_theta: np.ndarray
    J: np.ndarray


class _JacobianParts(NamedTuple):
    """The screw Jacobian in chain-major (n, N) components: zeta_ia = (ux, uy, m),
    xi_i1 = (vx, vy, 1), J_theta = zeta_ia o xi_i1 and J = zeta_ia / J_theta = (Jx, Jy, Jm)."""

    ux: np.ndarray
    uy: np.ndarray
    m: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    J_theta: np.ndarray
    inv_J_theta: np.ndarray
    Jx: np.ndarray
    Jy: np.ndarray
    Jm: np.ndarray


def _jacobian_parts(k: _Consts, X: np.ndarray, Y: np.ndarray, p: _ChainParts) -> _JacobianParts:
    # zeta_ia: the unit force along B_i -> C_i, its moment about O' (the line passes C_i).
    ux = p.wx / k.l2
    uy = p.wy / k.l2
    m = p.sx * uy - p.sy * ux
    # xi_i1: unit twist of the revolute at O_i referenced at O': (e_z x (O' - O_i), 1).
    vx = k.oy - Y
    vy = X - k.ox
    J_theta = ux * vx + uy * vy + m  # zeta_ia o xi_i1 (Eq. 5)
    inv = 1.0 / J_theta
    return _JacobianParts(ux, uy, m, vx, vy, J_theta, inv, ux * inv, uy * inv, m * inv)


def screw_jacobian(mech: Mechanism, poses: ChainPoses) -> ScrewJacobian:
    """The Jacobian of Gao & Zhang (2014) Eq. 4-8 from planar screws, written as the paper does.

    The actuation wrench of chain i is the unit force along B_i -> C_i: its line passes through
    both passive joints, so it is reciprocal to their twists, and dotting the chain's twist sum
    (Eq. 4) with it leaves only the actuated rate (Eq. 5). Every screw is referenced at O'.
    :func:`rrr_drake.dynamics.screw.inverse_dynamics` evaluates the same quantities in a fused,
    blocked kernel; the tests hold the two to rounding.

    Args:
        poses: the chains' poses (:func:`inverse_kinematics`), or platform poses x, (N, 3) or
            (3,), whose inverse kinematics is taken here.

    Raises:
        InputError: ``poses`` is neither.
    """
    if not isinstance(poses, ChainPoses):
        try:
            x = as_batch(np.asarray(poses, dtype=float))
        except (ValueError, TypeError) as exc:
            raise InputError(
                f"screw_jacobian: poses must be ChainPoses (from inverse_kinematics) or platform "
                f"poses x of shape (N, 3) or (3,): {exc}"
            ) from None
        poses = inverse_kinematics(mech, x, continuous=False)
    p_WO = poses.x[:, None, :2]
    u = (poses.p_WC - poses.p_WB) / mech.l2[:, None]
    zeta_a = line_wrench(poses.p_WC, u, p_WO)  # zeta_ia, reciprocal to the joints at B_i, C_i
    xi_1 = revolute_twist(mech.base, p_WO)  # xi_i1, the actuated joint's unit twist
    J_theta = reciprocal_product(zeta_a, xi_1)  # Eq. 5: zeta_ia o xi_i1
    J = zeta_a / J_theta[..., None]  # Eq. 8: J = J_theta^-1 J_x
    return ScrewJacobian(zeta_a=zeta_a, xi_1=xi_1, J_x=zeta_a, J_theta=J_theta, J=J)


#: cond(J) comes from a closed form on J^T J (below) whose relative error is ~eps cond^2; above
#: this value (2e-10 relative error) it is recomputed by an SVD of J, as are non-finite values.
_COND_CLOSED_FORM_MAX = 1.0e3


def _sym3_extreme_eigenvalues(a00, a01, a02, a11, a12, a22):
    """(largest, smallest) eigenvalues of symmetric 3x3 matrices from their entries, batched.

    The eigenvalue that stands apart from the other two comes from the trigonometric solution
    of the characteristic cubic (accurate there); the other two are the Rayleigh-Ritz values on
    the plane orthogonal to its eigenvector (a 2x2 problem), accurate to eps ||A|| even where
    they nearly coincide and the roots of the cubic (or of any quadratic built from its
    coefficients) lose half the digits. Degenerate input gives equal or non-finite values.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        q = (a00 + a11 + a22) / 3.0
        d0, d1, d2 = a00 - q, a11 - q, a22 - q
        p2 = (d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0
        p = np.sqrt(p2)
        det = (
            d0 * (d1 * d2 - a12 * a12) - a01 * (a01 * d2 - a12 * a02) + a02 * (a01 * a12 - d1 * a02)
        )
        r = np.where(p > 0.0, np.clip(det / (2.0 * p2 * p), -1.0, 1.0), 0.0)
        top = r >= 0.0  # the largest eigenvalue stands apart; else the smallest does
        phi = np.arccos(r) / 3.0
        ls = q + 2.0 * p * np.cos(np.where(top, phi, phi + 2.0 * np.pi / 3.0))
        lo, hi = _ritz_pair(a00, a01, a02, a11, a12, a22, ls, q)
        return np.where(top, ls, hi), np.where(top, lo, ls)


def _ritz_pair(a00, a01, a02, a11, a12, a22, ls, q):
    """The two eigenvalues other than ``ls`` (isolated, eigenvalue of A): Rayleigh-Ritz values
    of A on the plane orthogonal to the eigenvector of ``ls``; (lo, hi)."""
    # Its eigenvector: the largest cross product of two rows of A - ls I.
    b00, b11, b22 = a00 - ls, a11 - ls, a22 - ls
    c = (
        (a01 * a12 - a02 * b11, a02 * a01 - b00 * a12, b00 * b11 - a01 * a01),  # row0 x row1
        (a01 * b22 - a02 * a12, a02 * a02 - b00 * b22, b00 * a12 - a01 * a02),  # row0 x row2
        (b11 * b22 - a12 * a12, a12 * a02 - a01 * b22, a01 * a12 - b11 * a02),  # row1 x row2
    )
    n2 = [ci[0] * ci[0] + ci[1] * ci[1] + ci[2] * ci[2] for ci in c]
    pick1 = n2[1] > n2[0]
    best = np.where(pick1, n2[1], n2[0])
    pick2 = n2[2] > best
    best = np.where(pick2, n2[2], best)
    inv = 1.0 / np.sqrt(best)
    v = [np.where(pick2, c[2][k], np.where(pick1, c[1][k], c[0][k])) * inv for k in range(3)]
    # An orthonormal basis (e, f) of the plane orthogonal to v: e = v x (the axis along which v
    # is smallest, |v_k| <= 1/sqrt(3)), normalised; f = v x e.
    ax0 = np.abs(v[0]) <= np.abs(v[1])
    axk = np.where(ax0, np.abs(v[0]) <= np.abs(v[2]), np.abs(v[1]) <= np.abs(v[2]))
    zero = np.zeros_like(q)
    # v x e_0 = (0, v2, -v1); v x e_1 = (-v2, 0, v0); v x e_2 = (v1, -v0, 0).
    e = [
        np.where(ax0 & axk, zero, np.where(axk, -v[2], v[1])),
        np.where(ax0 & axk, v[2], np.where(axk, zero, -v[0])),
        np.where(ax0 & axk, -v[1], np.where(axk, v[0], zero)),
    ]
    inv = 1.0 / np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    e = [ek * inv for ek in e]
    f = [v[1] * e[2] - v[2] * e[1], v[2] * e[0] - v[0] * e[2], v[0] * e[1] - v[1] * e[0]]

    def A(z):
        return (
            a00 * z[0] + a01 * z[1] + a02 * z[2],
            a01 * z[0] + a11 * z[1] + a12 * z[2],
            a02 * z[0] + a12 * z[1] + a22 * z[2],
        )

    Ae, Af = A(e), A(f)
    m_ee = e[0] * Ae[0] + e[1] * Ae[1] + e[2] * Ae[2]
    m_ef = f[0] * Ae[0] + f[1] * Ae[1] + f[2] * Ae[2]
    m_ff = f[0] * Af[0] + f[1] * Af[1] + f[2] * Af[2]
    mean = 0.5 * (m_ee + m_ff)
    half = np.hypot(0.5 * (m_ee - m_ff), m_ef)
    # A = q I (p = 0) or a vanishing cross product: all eigenvalues equal.
    iso = ~(best > 0.0)
    return np.where(iso, q, mean - half), np.where(iso, q, mean + half)


def _cond_from_normal(a00, a01, a02, a11, a12, a22) -> np.ndarray:
    """sqrt(lambda_max / lambda_min) of J^T J given its entries; inf where lambda_min <= 0."""
    lmax, lmin = _sym3_extreme_eigenvalues(a00, a01, a02, a11, a12, a22)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(lmin > 0.0, np.sqrt(lmax / lmin), np.inf)


def svd_condition_number(J: np.ndarray) -> np.ndarray:
    """sigma_max / sigma_min of each matrix of a batch (N, r, c) by numpy's SVD (inf where the
    matrix loses rank), (N,)."""
    sv = np.linalg.svd(J, compute_uv=False)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sv[:, -1] > 0.0, sv[:, 0] / sv[:, -1], np.inf)


def _cond_svd_fix(J: np.ndarray, cond: np.ndarray) -> np.ndarray:
    """Recompute by SVD the samples whose closed-form cond is large or not finite."""
    redo = ~(cond <= _COND_CLOSED_FORM_MAX)
    if redo.any():
        cond[redo] = svd_condition_number(J[redo])
    return cond


def condition_number(J: np.ndarray | ScrewJacobian) -> np.ndarray:
    """cond(J) = sigma_max / sigma_min per sample (inf where J loses rank), (N,).

    For 3 columns, sigma^2 are the eigenvalues of J^T J, found in closed form (batched, several
    times faster than an SVD per sample); samples with cond > 1e3 fall back to the SVD.

    Args:
        J: (N, n, 3), or a :class:`ScrewJacobian` (its ``J``).
    """
    if isinstance(J, ScrewJacobian):
        J = J.J
    J = np.asarray(J, dtype=float)
    if J.ndim != 3 or J.shape[2] != 3:
        return svd_condition_number(J)
    cond = np.empty(J.shape[0])
    for sl in _blocks(J.shape[0]):
        c = [J[sl, :, k].T for k in range(3)]  # (n, B) views

        def dot(a, b):
            return np.add.reduce(a * b, axis=0)

        cond[sl] = _cond_from_normal(
            dot(c[0], c[0]), dot(c[0], c[1]), dot(c[0], c[2]),
            dot(c[1], c[1]), dot(c[1], c[2]), dot(c[2], c[2]),
        )  # fmt: skip
    return _cond_svd_fix(J, cond)


def check_conditioning(
    cond: np.ndarray,
    *,
    t: np.ndarray | None = None,
    limit: float = DEFAULT_COND_LIMIT,
    offset: int = 0,
) -> None:
    """Raise :class:`SingularityError` at the first sample whose cond(J) exceeds ``limit``.

    ``offset``: ``cond`` is a block of a longer trajectory starting at that sample, and ``t``
    the whole trajectory's times (for the message).
    """
    bad = ~(cond <= limit)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise SingularityError(
            f"pose at or near a singularity at {sample_label(k + offset, t)}: cond(J) = "
            f"{cond[k]:.3g} > limit {limit:.3g}"
        )


# --------------------------------------------------------------------------- FK


def forward_kinematics(
    mech: Mechanism,
    theta1: np.ndarray,
    *,
    x0: np.ndarray | None = None,
    tol: float = FK_TOLERANCE,
    max_iterations: int = FK_MAX_ITERATIONS,
) -> np.ndarray:
    """Platform poses from the actuated angles, by Gauss-Newton on the loop-closure equations.

    Solves g_i(x) = |C_i(x) - B_i|^2 - l_i2^2 = 0 with B_i fixed by theta_i1; its Jacobian is
    2 l_i2 J_x (the actuation wrenches), so one step is a batched least-squares solve.

    Args:
        theta1: (N, n) actuated angles.
        x0: (N, 3) or (3,) initial guess, default the home pose (0, 0, 0).

    Raises:
        ConvergenceError: naming the samples that did not converge or that converged to a
            pose in another working mode.
    """
    theta1 = np.atleast_2d(np.asarray(theta1, dtype=float))
    N = theta1.shape[0]
    x = np.zeros((N, 3)) if x0 is None else np.broadcast_to(as_batch(x0), (N, 3)).copy()
    p_WB = mech.base + mech.l1[:, None] * np.stack((np.cos(theta1), np.sin(theta1)), -1)
    l2 = mech.l2
    for _ in range(max_iterations):
        p_WC, s_W = platform_points(mech, x)
        e = p_WC - p_WB
        g = np.einsum("nck,nck->nc", e, e) - l2**2
        if np.all(np.max(np.abs(np.sqrt(g + l2**2) - l2), axis=1) <= tol):
            break
        A = np.concatenate((2.0 * e, 2.0 * cross2(s_W, e)[..., None]), axis=-1)
        AtA = np.einsum("nci,ncj->nij", A, A)
        Atg = np.einsum("nci,nc->ni", A, g)
        try:
            dx = np.linalg.solve(AtA, Atg[..., None])[..., 0]
        except np.linalg.LinAlgError:
            raise ConvergenceError(
                "forward kinematics: singular loop-closure Jacobian during Newton"
            ) from None
        x = x - dx
    p_WC, _ = platform_points(mech, x)
    e = p_WC - p_WB
    g = np.abs(np.sqrt(np.einsum("nck,nck->nc", e, e)) - l2).max(axis=1)
    bad = ~(g <= tol)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ConvergenceError(
            f"forward kinematics did not converge at sample {k} in {max_iterations} "
            f"iterations: loop residual {g[k]:.3g} m (tolerance {tol:.3g} m)"
        )
    side = np.sign(cross2(p_WC - mech.base, p_WB - mech.base))
    wrong = np.any(side != mech.elbow, axis=1)
    if np.any(wrong):
        k = int(np.argmax(wrong))
        i = int(np.argmax(side[k] != mech.elbow))
        raise ConvergenceError(
            f"forward kinematics at sample {k} converged to a pose in which chain {i + 1} is "
            f"in the other working mode; give a closer initial guess x0"
        )
    return x
