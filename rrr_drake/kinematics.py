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

import numpy as np

from rrr_drake.errors import ConvergenceError, SingularityError, UnreachablePoseError
from rrr_drake.mechanism import Mechanism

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


def as_batch(x: np.ndarray, name: str = "x") -> np.ndarray:
    """Return ``x`` as a float array of shape (N, 3)."""
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (N, 3), got {x.shape}")
    return x


def _where(k: int, t: np.ndarray | None) -> str:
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


def inverse_kinematics(
    mech: Mechanism,
    x: np.ndarray,
    *,
    t: np.ndarray | None = None,
    continuous: bool = True,
) -> ChainPoses:
    """Closed-form inverse kinematics of every chain in its working mode.

    Args:
        mech: the mechanism.
        x: platform poses (N, 3).
        t: optional sample times, used only in error messages.
        continuous: unwrap the angles along the batch axis (for a sampled trajectory), so that
            theta_i1 is continuous; otherwise every angle lies in (-pi, pi].

    Raises:
        UnreachablePoseError: naming the chain, the sample and the distance against the reach.
    """
    x = as_batch(x)
    p_WC, s_W = platform_points(mech, x)
    d = p_WC - mech.base
    L = np.hypot(d[..., 0], d[..., 1])
    l1, l2 = mech.l1, mech.l2
    outer = l1 + l2
    inner = np.abs(l1 - l2)
    bad = (outer <= L) | (inner >= L)
    if np.any(bad):
        k, i = (int(v[0]) for v in np.nonzero(bad))
        limit = "reach" if L[k, i] >= outer[i] else "inner reach"
        bound = outer[i] if L[k, i] >= outer[i] else inner[i]
        raise UnreachablePoseError(
            f"chain {i + 1} cannot reach the pose at {_where(k, t)}: "
            f"|O_i C_i| = {L[k, i]:.6g} m, {limit} {bound:.6g} m"
        )
    cos_a = (l1**2 + L**2 - l2**2) / (2.0 * l1 * L)  # strictly inside (-1, 1) after the check
    theta1 = np.arctan2(d[..., 1], d[..., 0]) + mech.elbow * np.arccos(cos_a)
    p_WB = mech.base + l1[:, None] * np.stack((np.cos(theta1), np.sin(theta1)), -1)
    e = p_WC - p_WB
    theta2 = np.arctan2(e[..., 1], e[..., 0])
    theta1 = np.arctan2(np.sin(theta1), np.cos(theta1))
    if continuous and x.shape[0] > 1:
        theta1 = np.unwrap(theta1, axis=0)
        theta2 = np.unwrap(theta2, axis=0)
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


def screw_jacobian(mech: Mechanism, poses: ChainPoses) -> ScrewJacobian:
    """The Jacobian of Gao & Zhang (2014) Eq. 4-8 from planar screws.

    The actuation wrench of chain i is the unit force along B_i -> C_i: its line passes through
    both passive joints, so it is reciprocal to their twists, and dotting the chain's twist sum
    (Eq. 4) with it leaves only the actuated rate (Eq. 5).
    """
    p_WO = poses.x[:, None, :2]
    u = (poses.p_WC - poses.p_WB) / mech.l2[:, None]
    zeta_a = line_wrench(poses.p_WC, u, p_WO)
    xi_1 = revolute_twist(mech.base, p_WO)
    J_theta = reciprocal_product(zeta_a, xi_1)
    J = zeta_a / J_theta[..., None]
    return ScrewJacobian(zeta_a=zeta_a, xi_1=xi_1, J_x=zeta_a, J_theta=J_theta, J=J)


def condition_number(J: np.ndarray) -> np.ndarray:
    """cond(J) = sigma_max / sigma_min per sample (inf where J loses rank), (N,)."""
    sv = np.linalg.svd(J, compute_uv=False)
    with np.errstate(divide="ignore"):
        return np.where(sv[:, -1] > 0.0, sv[:, 0] / sv[:, -1], np.inf)


def check_conditioning(
    cond: np.ndarray, *, t: np.ndarray | None = None, limit: float = DEFAULT_COND_LIMIT
) -> None:
    """Raise :class:`SingularityError` at the first sample whose cond(J) exceeds ``limit``."""
    bad = ~(cond <= limit)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise SingularityError(
            f"pose at or near a singularity at {_where(k, t)}: cond(J) = {cond[k]:.3g} "
            f"> limit {limit:.3g}"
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
