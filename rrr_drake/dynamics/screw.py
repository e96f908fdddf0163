"""The paper's inverse dynamics: Newton-Euler wrenches projected by virtual work (Eq. 9-16).

For N samples of a platform trajectory (pose, twist ``xi_p``, acceleration ``xidot_p``) this
computes the 3-vector ``b`` with

.. math:: J^T \\tau = b,

the wrench at O' (world frame) that the motors must supply on the platform, and the min-norm
torques of Eq. 19. Everything is batched over samples, (N, ...) arrays, no Python loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.dynamics.kinematics import (
    ChainPoses,
    ScrewJacobian,
    _blocks,
    _chain_parts,
    _cond_from_normal,
    _cond_svd_fix,
    _consts,
    _jacobian_parts,
    _rows,
    _unwrap,
    as_batch,
    perp,
    rotation,
)
from rrr_drake.errors import InputError, SingularityError, UnreachablePoseError


@dataclass(frozen=True)
class InverseDynamics:
    """Inverse dynamics of N samples.

    Attributes:
        poses: the inverse kinematics.
        jac: the screw Jacobian.
        theta_dot: actuated rates J xi_p, (N, n), rad/s.
        theta_ddot: actuated accelerations, (N, n), rad/s^2.
        omega2, alpha2: angular rate and acceleration of links i2, (N, n).
        b: wrench the motors must supply on the platform at O', (N, 3) = (f_x, f_y, m_z).
        cond: cond(J) per sample, (N,).
    """

    poses: ChainPoses
    jac: ScrewJacobian
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    omega2: np.ndarray
    alpha2: np.ndarray
    b: np.ndarray
    cond: np.ndarray

    @property
    def J(self) -> np.ndarray:
        return self.jac.J


class _Out(NamedTuple):
    """Chain-major outputs (components first, samples last); the API sees transposed views."""

    theta1: np.ndarray  # (n, N)
    theta2: np.ndarray
    p_WB: np.ndarray  # (2, n, N)
    p_WC: np.ndarray
    s_W: np.ndarray
    zeta_a: np.ndarray  # (3, n, N)
    xi_1: np.ndarray
    J: np.ndarray
    J_theta: np.ndarray  # (n, N)
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    omega2: np.ndarray
    alpha2: np.ndarray
    b: np.ndarray  # (3, N)
    cond: np.ndarray  # (N,)


def _allocate(N: int, n: int) -> _Out:
    """All outputs as views of one buffer: one allocation per call (large enough for the
    kernel's transparent huge pages, so first-touch page faults are per 2 MiB, not per 4 KiB)."""
    shapes = [(n, N)] * 2 + [(2, n, N)] * 3 + [(3, n, N)] * 3 + [(n, N)] * 5 + [(3, N), (N,)]
    sizes = [int(np.prod(sh)) for sh in shapes]
    buf = np.empty(sum(sizes))
    views, start = [], 0
    for sh, size in zip(shapes, sizes):
        views.append(buf[start : start + size].reshape(sh))
        start += size
    return _Out(*views)


class _DynConsts(NamedTuple):
    """Per-chain inertial constants as (n, 1) columns."""

    inv_l2: np.ndarray
    m1c1_l1: np.ndarray
    m2: np.ndarray
    c2: np.ndarray
    m2c2: np.ndarray
    I1_O: np.ndarray
    I2_B: np.ndarray


def _dyn_consts(mech: Mechanism) -> _DynConsts:
    m1, m2, c1, c2 = mech.m1, mech.m2, mech.c1, mech.c2
    I1_O = mech.I1_proximal  # about O_i (parallel axes)
    I2_B = mech.I2_proximal  # about B_i
    cols = (1.0 / mech.l2, m1 * c1 / mech.l1, m2, c2, m2 * c2, I1_O, I2_B)
    return _DynConsts(*(np.asarray(v, dtype=float)[:, None] for v in cols))


def _id_block(
    mech, k, d, x, xi, xi_dot, wrench, t, sl: slice, out: _Out, with_cond: bool, offset: int = 0
) -> None:
    """Eq. 4-16 for the samples ``sl``, written into ``out``.

    Chain-major component arithmetic: per-chain values are (n, B) arrays (chains x samples),
    per-chain constants (n, 1) columns, per-sample values (B,) rows.
    """
    X, Y, PHI = _rows(x[sl])
    VX, VY, W = _rows(xi[sl])
    AX, AY, AL = _rows(xi_dot[sl])
    p = _chain_parts(k, X, Y, PHI, t, offset + sl.start)
    q = _jacobian_parts(k, X, Y, p)
    ux, uy, rx, ry, sx, sy = q.ux, q.uy, p.rx, p.ry, p.sx, p.sy
    l2, inv_l2 = k.l2, d.inv_l2

    # IK and Jacobian outputs.
    np.arctan2(ry, rx, out=out.theta1[:, sl])
    np.arctan2(p.wy, p.wx, out=out.theta2[:, sl])
    np.add(k.ox, rx, out=out.p_WB[0, :, sl])
    np.add(k.oy, ry, out=out.p_WB[1, :, sl])
    for arr, comps in (
        (out.p_WC, (p.cx, p.cy)),
        (out.s_W, (sx, sy)),
        (out.zeta_a, (ux, uy, q.m)),
        (out.J, (q.Jx, q.Jy, q.Jm)),
        (out.xi_1, (q.vx, q.vy, 1.0)),
    ):
        for j, c in enumerate(comps):
            arr[j, :, sl] = c
    out.J_theta[:, sl] = q.J_theta

    # Rates (Eq. 9-11): theta_dot_i1 = G_i1 xi_p (row i of J); v_B = K_i2 xi_p = om1 e_z x rho
    # with rho = B - O = l1 e1; omega_i2 = G_i2 xi_p = n2 . (v_C - v_B) / l2, n2 = e_z x u.
    om1 = out.theta_dot[:, sl]
    np.add(q.Jx * VX + q.Jy * VY, q.Jm * W, out=om1)
    om1 += 0.0  # at rest: +0, never -0 (as a sum that starts from 0 gives)
    vCx = VX - W * sy
    vCy = VY + W * sx
    om2 = out.omega2[:, sl]
    np.multiply(ux * (vCy - om1 * rx) - uy * (vCx + om1 * ry), inv_l2, out=om2)
    # Accelerations: a_C of the platform point, then the loop C = B + l2 u differentiated twice.
    W2 = W * W
    aCx = AX - AL * sy - W2 * sx
    aCy = AY + AL * sx - W2 * sy
    om1sq = om1 * om1
    om2sq = om2 * om2
    u_rho = ux * rx + uy * ry  # l1 u . e1
    al1 = out.theta_ddot[:, sl]
    np.multiply(ux * aCx + uy * aCy + om1sq * u_rho + l2 * om2sq, q.inv_J_theta, out=al1)
    aBx = -al1 * ry - om1sq * rx
    aBy = al1 * rx - om1sq * ry
    al2 = out.alpha2[:, sl]
    np.multiply(ux * (aCy - aBy) - uy * (aCx - aBx), inv_l2, out=al2)

    # D'Alembert wrenches of the links at their pivots (Eq. 12-14), gravity included:
    # link i1 about O_i: n1 = -I_O al1 + m1 c1 e1 x g;
    # link i2 at B_i: f2 = m2 (g - a_c2), nB = m2 c2 u x (g - a_B) - I_B al2.
    gx, gy = mech.gravity_vector
    c2al2 = d.c2 * al2
    c2om2sq = d.c2 * om2sq
    f2x = d.m2 * (gx - (aBx - c2al2 * uy - c2om2sq * ux))
    f2y = d.m2 * (gy - (aBy + c2al2 * ux - c2om2sq * uy))
    n1 = -d.I1_O * al1
    if gx != 0.0 or gy != 0.0:
        n1 += d.m1c1_l1 * (rx * gy - ry * gx)
    nBl = (d.m2c2 * (ux * (gy - aBy) - uy * (gx - aBx)) - d.I2_B * al2) * inv_l2  # nB / l2

    # Virtual work (Eq. 15-16): K_i2^T f2 = ((e_z x rho) . f2) G_i1 and
    # G_i2^T nB = nB / l2 (n2^T V_C - (u . rho) G_i1), V_C = [I, e_z x s] (the twist at C_i).
    cJ = (n1 + (rx * f2y - ry * f2x) - nBl * u_rho) * q.inv_J_theta
    tx = np.add.reduce(cJ * ux - nBl * uy, axis=0)
    ty = np.add.reduce(cJ * uy + nBl * ux, axis=0)
    tm = np.add.reduce(cJ * q.m + nBl * (sx * ux + sy * uy), axis=0)

    # The platform: inertial and gravity wrench at O' (Eq. 12-14 with its com offset r_p).
    pl = mech.platform
    if pl.com != (0.0, 0.0):
        c, s = np.cos(PHI), np.sin(PHI)
        rpx = c * pl.com[0] - s * pl.com[1]
        rpy = s * pl.com[0] + c * pl.com[1]
        tx += pl.mass * (gx - (AX - AL * rpy - W2 * rpx))
        ty += pl.mass * (gy - (AY + AL * rpx - W2 * rpy))
        I_pO = pl.inertia + pl.mass * (rpx * rpx + rpy * rpy)
        tm -= pl.mass * (rpx * (AY - gy) - rpy * (AX - gx)) + I_pO * AL
    else:
        tx += pl.mass * (gx - AX)
        ty += pl.mass * (gy - AY)
        tm -= pl.inertia * AL
    if wrench is not None:
        FX, FY, MZ = _rows(wrench[sl])
        tx += FX
        ty += FY
        tm += MZ
    np.negative(tx, out=out.b[0, sl])
    np.negative(ty, out=out.b[1, sl])
    np.negative(tm, out=out.b[2, sl])
    if with_cond:
        Jx, Jy, Jm = q.Jx, q.Jy, q.Jm

        def dot(a, b):
            return np.add.reduce(a * b, axis=0)

        out.cond[sl] = _cond_from_normal(
            dot(Jx, Jx), dot(Jx, Jy), dot(Jx, Jm), dot(Jy, Jy), dot(Jy, Jm), dot(Jm, Jm)
        )


def inverse_dynamics(
    mech: Mechanism,
    x: np.ndarray,
    xi: np.ndarray,
    xi_dot: np.ndarray,
    wrench: np.ndarray | None = None,
    *,
    t: np.ndarray | None = None,
    continuous: bool = True,
    with_cond: bool = True,
    offset: int = 0,
) -> InverseDynamics:
    """Gao & Zhang (2014) Eq. 9-16, batched.

    The samples are processed in blocks of :data:`rrr_drake.dynamics.kinematics.BLOCK` (no Python
    loop per sample). The (N, ...) arrays of the result may be transposed views of chain-major
    storage.

    Args:
        mech: the mechanism (gravity is taken from it).
        x: platform poses (N, 3).
        xi: platform twists xi_p = (v_x, v_y, omega) of O', (N, 3).
        xi_dot: their time derivatives (a_x, a_y, alpha), (N, 3).
        wrench: external wrench on the platform at O', world frame, (N, 3); default none.
        t: sample times for error messages (of the whole trajectory when ``offset`` is given).
        continuous: unwrap angles along the batch (see :func:`inverse_kinematics`).
        with_cond: compute cond(J) (skip it in sweeps that do not need it).
        offset: the index of the first sample in a longer trajectory ``t`` (a block of it), for
            the messages.
    """
    x = as_batch(x)
    N = x.shape[0]
    xi = np.asarray(xi, dtype=float).reshape(-1, 3)
    xi_dot = np.asarray(xi_dot, dtype=float).reshape(-1, 3)
    if wrench is not None:
        wrench = np.asarray(wrench, dtype=float).reshape(-1, 3)
    out = _allocate(N, mech.n)
    k, d = _consts(mech), _dyn_consts(mech)
    for sl in _blocks(N):
        _id_block(mech, k, d, x, xi, xi_dot, wrench, t, sl, out, with_cond, offset)
    theta1, theta2 = out.theta1.T, out.theta2.T
    if continuous:
        theta1, theta2 = _unwrap(theta1), _unwrap(theta2)

    def api(a):  # (k, n, N) -> (N, n, k)
        return a.transpose(2, 1, 0)

    zeta_a, J = api(out.zeta_a), api(out.J)
    poses = ChainPoses(
        x=x, theta1=theta1, theta2=theta2, p_WB=api(out.p_WB), p_WC=api(out.p_WC), s_W=api(out.s_W)
    )
    jac = ScrewJacobian(zeta_a=zeta_a, xi_1=api(out.xi_1), J_x=zeta_a, J_theta=out.J_theta.T, J=J)
    return InverseDynamics(
        poses=poses,
        jac=jac,
        theta_dot=out.theta_dot.T,
        theta_ddot=out.theta_ddot.T,
        omega2=out.omega2.T,
        alpha2=out.alpha2.T,
        b=out.b.T,
        cond=_cond_svd_fix(J, out.cond) if with_cond else np.full(N, np.nan),
    )


class SampleInverseDynamics:
    """:func:`inverse_dynamics` of one sample in scalar arithmetic: ``b`` and the actuated rates
    and accelerations, the same operations as the batched kernel in the same order (equal to
    rounding), without its per-call array set-up (the per-step path of a controller).

    Args:
        mech: the mechanism (its constants are read once).
    """

    def __init__(self, mech: Mechanism) -> None:
        k, d = _consts(mech), _dyn_consts(mech)
        self.mech = mech
        self._chains = [
            tuple(float(a[i, 0]) for a in (*k, *d)) for i in range(mech.n)
        ]  # (ox, oy, ax, ay, l1, l2, elbow, inv_l2, m1c1_l1, m2, c2, m2c2, I1_O, I2_B)
        gx, gy = mech.gravity_vector
        self._g = (float(gx), float(gy))
        pl = mech.platform
        self._platform = (float(pl.mass), float(pl.inertia), *map(float, pl.com))

    def __call__(self, x, xi, xi_dot, wrench=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(b (3,), theta_dot (n,), theta_ddot (n,)) at pose ``x``, twist ``xi`` and
        acceleration ``xi_dot`` (3 each), with the external ``wrench`` (3) or none.

        Raises:
            UnreachablePoseError: as :func:`inverse_dynamics` (which is called to say so).
        """
        X, Y, PHI = (float(v) for v in x)
        VX, VY, W = (float(v) for v in xi)
        AX, AY, AL = (float(v) for v in xi_dot)
        gx, gy = self._g
        c, s = math.cos(PHI), math.sin(PHI)
        W2 = W * W
        gravity = gx != 0.0 or gy != 0.0
        tx = ty = tm = 0.0
        n = len(self._chains)
        theta_dot, theta_ddot = np.empty(n), np.empty(n)
        for i, chain in enumerate(self._chains):
            ox, oy, ax, ay, l1, l2, elbow, inv_l2, m1c1_l1, m2, c2, m2c2, I1_O, I2_B = chain
            # IK (kinematics._chain_parts).
            sx = c * ax - s * ay
            sy = s * ax + c * ay
            cx = X + sx
            cy = Y + sy
            dx = cx - ox
            dy = cy - oy
            L = math.sqrt(dx * dx + dy * dy)
            if l1 + l2 <= L or abs(l1 - l2) >= L:
                rows = (np.array([v], dtype=float) for v in (x, xi, xi_dot))
                inverse_dynamics(self.mech, *rows, continuous=False, with_cond=False)
                raise UnreachablePoseError(f"chain {i + 1} cannot reach the pose {(X, Y, PHI)}")
            cos_a = (l1**2 + L * L - l2**2) / (2.0 * l1 * L)
            sin_a = math.sqrt((1.0 - cos_a) * (1.0 + cos_a))
            f = l1 / L
            ca = cos_a * f
            sa = (elbow * sin_a) * f
            rx = ca * dx - sa * dy
            ry = ca * dy + sa * dx
            wx = cx - (ox + rx)
            wy = cy - (oy + ry)
            # Jacobian (kinematics._jacobian_parts).
            ux = wx / l2
            uy = wy / l2
            m = sx * uy - sy * ux
            inv = 1.0 / (ux * (oy - Y) + uy * (X - ox) + m)
            Jx, Jy, Jm = ux * inv, uy * inv, m * inv
            # Rates and accelerations, link wrenches, virtual work (_id_block).
            om1 = Jx * VX + Jy * VY + Jm * W + 0.0
            vCx = VX - W * sy
            vCy = VY + W * sx
            om2 = (ux * (vCy - om1 * rx) - uy * (vCx + om1 * ry)) * inv_l2
            aCx = AX - AL * sy - W2 * sx
            aCy = AY + AL * sx - W2 * sy
            om1sq = om1 * om1
            u_rho = ux * rx + uy * ry
            al1 = (ux * aCx + uy * aCy + om1sq * u_rho + l2 * (om2 * om2)) * inv
            aBx = -al1 * ry - om1sq * rx
            aBy = al1 * rx - om1sq * ry
            al2 = (ux * (aCy - aBy) - uy * (aCx - aBx)) * inv_l2
            c2al2 = c2 * al2
            c2om2sq = c2 * (om2 * om2)
            f2x = m2 * (gx - (aBx - c2al2 * uy - c2om2sq * ux))
            f2y = m2 * (gy - (aBy + c2al2 * ux - c2om2sq * uy))
            n1 = -I1_O * al1
            if gravity:
                n1 += m1c1_l1 * (rx * gy - ry * gx)
            nBl = (m2c2 * (ux * (gy - aBy) - uy * (gx - aBx)) - I2_B * al2) * inv_l2
            cJ = (n1 + (rx * f2y - ry * f2x) - nBl * u_rho) * inv
            tx += cJ * ux - nBl * uy
            ty += cJ * uy + nBl * ux
            tm += cJ * m + nBl * (sx * ux + sy * uy)
            theta_dot[i], theta_ddot[i] = om1, al1
        mass, inertia, comx, comy = self._platform
        if comx != 0.0 or comy != 0.0:
            rpx = c * comx - s * comy
            rpy = s * comx + c * comy
            tx += mass * (gx - (AX - AL * rpy - W2 * rpx))
            ty += mass * (gy - (AY + AL * rpx - W2 * rpy))
            I_pO = inertia + mass * (rpx * rpx + rpy * rpy)
            tm -= mass * (rpx * (AY - gy) - rpy * (AX - gx)) + I_pO * AL
        else:
            tx += mass * (gx - AX)
            ty += mass * (gy - AY)
            tm -= inertia * AL
        if wrench is not None:
            tx += float(wrench[0])
            ty += float(wrench[1])
            tm += float(wrench[2])
        return np.array((-tx, -ty, -tm)), theta_dot, theta_ddot


def min_norm_torques(J: np.ndarray, b: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Least-effort torques solving J^T tau = b (Eq. 17-19), batched.

    With ``weights`` = diag(W1), minimises tau^T W1 tau: tau = W1^-1 J (J^T W1^-1 J)^-1 b;
    with none, tau = (J^T)^+ b = J (J^T J)^-1 b. For n = 3 both give the unique J^-T b.
    The 3x3 systems are solved in closed form (cofactors), batched.

    Args:
        J: (N, n, 3), or (n, 3) for one sample; b: (N, 3), or (3,); weights: (n,) positive.
            A one-sample batch J (1, n, 3), as ``screw_jacobian`` gives for one pose, takes
            b (3,) too.

    Returns:
        tau (N, n), or (n,) for one sample (J (n, 3)); (1, n) for J (1, n, 3).

    Raises:
        SingularityError: J^T W1^-1 J (or J for n = 3) is singular at some sample.
        InputError: J and b of other shapes, naming the shapes expected.
    """
    J = np.asarray(J, dtype=float)
    b = np.asarray(b, dtype=float)
    if J.ndim == 2 and b.ndim == 1:  # one sample
        return min_norm_torques(J[None], b[None], weights)[0]
    if J.ndim == 3 and J.shape[0] == 1 and b.shape == (3,):  # one pose's batch, one b
        b = b[None]
    if J.ndim != 3 or J.shape[2] != 3 or b.shape != (J.shape[0], 3) or J.shape[1] < 3:
        raise InputError(
            f"min_norm_torques: J of shape {J.shape} and b of shape {b.shape}; expected J "
            "(N, n, 3) with b (N, 3) for N samples, or J (n, 3) or (1, n, 3) with b (3,) for one "
            "(n >= 3)"
        )
    n = J.shape[1]
    # Chain-major columns (n, N) of J (free when J comes from inverse_dynamics) and rows of b.
    col = [np.ascontiguousarray(J[..., k].T) for k in range(3)]
    rhs = [b[:, k] for k in range(3)]
    if n == 3:
        # tau = J^-T b by Cramer's rule on M = J^T (M[k][i] = J[i, k]): tau_i = C[k][i] b_k / det.
        M = [[col[k][i] for i in range(3)] for k in range(3)]
        C = _cofactors(M)
        det = M[0][0] * C[0][0] + M[0][1] * C[0][1] + M[0][2] * C[0][2]
        _check_det(det, "J")
        tau = [(C[0][i] * rhs[0] + C[1][i] * rhs[1] + C[2][i] * rhs[2]) / det for i in range(3)]
        return np.stack(tau, axis=1)
    wcol = col if weights is None else [c / np.asarray(weights, float)[:, None] for c in col]
    A = [[np.add.reduce(col[j] * wcol[i], axis=0) for i in range(3)] for j in range(3)]
    C = _cofactors(A)
    det = A[0][0] * C[0][0] + A[0][1] * C[0][1] + A[0][2] * C[0][2]
    _check_det(det, "J^T W^-1 J")
    y = [(C[j][0] * rhs[0] + C[j][1] * rhs[1] + C[j][2] * rhs[2]) / det for j in range(3)]
    return (wcol[0] * y[0] + wcol[1] * y[1] + wcol[2] * y[2]).T


def _cofactors(M):
    """Cofactor matrix C of batched 3x3 matrices given as nested lists of (N,) arrays."""
    return [
        [
            M[1][1] * M[2][2] - M[1][2] * M[2][1],
            M[1][2] * M[2][0] - M[1][0] * M[2][2],
            M[1][0] * M[2][1] - M[1][1] * M[2][0],
        ],
        [
            M[0][2] * M[2][1] - M[0][1] * M[2][2],
            M[0][0] * M[2][2] - M[0][2] * M[2][0],
            M[0][1] * M[2][0] - M[0][0] * M[2][1],
        ],
        [
            M[0][1] * M[1][2] - M[0][2] * M[1][1],
            M[0][2] * M[1][0] - M[0][0] * M[1][2],
            M[0][0] * M[1][1] - M[0][1] * M[1][0],
        ],
    ]


def _check_det(det: np.ndarray, what: str) -> None:
    bad = ~(np.abs(det) > 0.0)
    if bad.any():
        k = int(np.argmax(bad))
        raise SingularityError(f"min-norm torques: {what} is singular at sample {k}")


def kinetic_energy(mech: Mechanism, dyn: InverseDynamics, xi: np.ndarray) -> np.ndarray:
    """Kinetic energy of the whole mechanism per sample, J (for power-balance checks)."""
    xi = np.asarray(xi, dtype=float).reshape(-1, 3)
    poses = dyn.poses
    e1 = np.stack((np.cos(poses.theta1), np.sin(poses.theta1)), -1)
    u = np.stack((np.cos(poses.theta2), np.sin(poses.theta2)), -1)
    om1, om2 = dyn.theta_dot, dyn.omega2
    T1 = 0.5 * mech.I1_proximal * om1**2
    v_B = (mech.l1 * om1)[..., None] * perp(e1)
    v_c2 = v_B + (mech.c2 * om2)[..., None] * perp(u)
    T2 = 0.5 * mech.m2 * np.einsum("nik,nik->ni", v_c2, v_c2) + 0.5 * mech.I2 * om2**2
    p = mech.platform
    r_p = np.einsum("nij,j->ni", rotation(poses.x[:, 2]), np.array(p.com))
    v_p = xi[:, :2] + xi[:, 2, None] * perp(r_p)
    Tp = 0.5 * p.mass * np.einsum("ni,ni->n", v_p, v_p) + 0.5 * p.inertia * xi[:, 2] ** 2
    return T1.sum(axis=1) + T2.sum(axis=1) + Tp
