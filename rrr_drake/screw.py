"""The paper's inverse dynamics: Newton-Euler wrenches projected by virtual work (Eq. 9-16).

For N samples of a platform trajectory (pose, twist ``xi_p``, acceleration ``xidot_p``) this
computes the 3-vector ``b`` with

.. math:: J^T \\tau = b,

the wrench at O' (world frame) that the motors must supply on the platform, and the min-norm
torques of Eq. 19. Everything is batched over samples, (N, ...) arrays, no Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rrr_drake.kinematics import (
    ChainPoses,
    ScrewJacobian,
    condition_number,
    cross2,
    inverse_kinematics,
    perp,
    rotation,
    screw_jacobian,
)
from rrr_drake.mechanism import Mechanism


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
) -> InverseDynamics:
    """Gao & Zhang (2014) Eq. 9-16, batched.

    Args:
        mech: the mechanism (gravity is taken from it).
        x: platform poses (N, 3).
        xi: platform twists xi_p = (v_x, v_y, omega) of O', (N, 3).
        xi_dot: their time derivatives (a_x, a_y, alpha), (N, 3).
        wrench: external wrench on the platform at O', world frame, (N, 3); default none.
        t: sample times for error messages.
        continuous: unwrap angles along the batch (see :func:`inverse_kinematics`).
        with_cond: compute cond(J) (an SVD per sample; skip it in sweeps that do not need it).
    """
    poses = inverse_kinematics(mech, x, t=t, continuous=continuous)
    jac = screw_jacobian(mech, poses)
    J = jac.J
    xi = np.asarray(xi, dtype=float).reshape(-1, 3)
    xi_dot = np.asarray(xi_dot, dtype=float).reshape(-1, 3)
    g = mech.gravity_vector
    l1, l2 = mech.l1, mech.l2

    v, w = xi[:, None, :2], xi[:, 2, None]
    a, al = xi_dot[:, None, :2], xi_dot[:, 2, None]
    s = poses.s_W
    e1 = np.stack((np.cos(poses.theta1), np.sin(poses.theta1)), -1)
    u = np.stack((np.cos(poses.theta2), np.sin(poses.theta2)), -1)
    n2 = perp(u)

    # Rates (Eq. 9-11): G_i1 = row i of J; v_B = K_i2 xi_p; omega_i2 = G_i2 xi_p.
    om1 = np.einsum("nij,nj->ni", J, xi)
    v_B = (l1 * om1)[..., None] * perp(e1)
    v_C = v + w[..., None] * perp(s)
    om2 = np.einsum("nik,nik->ni", n2, v_C - v_B) / l2

    # Accelerations: differentiate the loop v_C = v_B + l2 omega_i2 n2 once more.
    a_C = a + al[..., None] * perp(s) - (w**2)[..., None] * s
    J_theta = l1 * cross2(e1, u)
    al1 = (
        np.einsum("nik,nik->ni", u, a_C)
        + l1 * om1**2 * np.einsum("nik,nik->ni", u, e1)
        + l2 * om2**2
    ) / J_theta
    a_B = (l1 * al1)[..., None] * perp(e1) - (l1 * om1**2)[..., None] * e1
    al2 = np.einsum("nik,nik->ni", n2, a_C - a_B) / l2

    # Wrenches of inertia and gravity at the pivot points (Eq. 12-14).
    m1, m2, c1, c2 = mech.m1, mech.m2, mech.c1, mech.c2
    I1_O = mech.I1 + m1 * c1**2
    I2_B = mech.I2 + m2 * c2**2
    n1 = -I1_O * al1 + m1 * cross2(c1[:, None] * e1, g)  # link i1 about O_i (K_i1 = 0)
    r2 = c2[:, None] * u
    a_c2 = a_B + (c2 * al2)[..., None] * n2 - (c2 * om2**2)[..., None] * u
    f2 = -m2[:, None] * a_c2 + m2[:, None] * g
    nB = -(m2 * cross2(r2, a_B) + I2_B * al2) + m2 * cross2(r2, g)

    # Virtual work (Eq. 15-16): project with K_ij^T and G_ij^T.
    # K_i2^T f = (l1 perp(e1) . f) G_i1;  G_i2^T n = n / l2 (n2^T V_C - l1 (n2 . perp(e1)) G_i1)
    kf = l1 * np.einsum("nik,nik->ni", perp(e1), f2)
    n2_Vc = np.concatenate((n2, cross2(s, n2)[..., None]), axis=-1)
    n2_pe1 = l1 * np.einsum("nik,nik->ni", n2, perp(e1))
    coef_J = n1 + kf - nB / l2 * n2_pe1
    proj = coef_J[..., None] * J + (nB / l2)[..., None] * n2_Vc
    total = proj.sum(axis=1)

    p = mech.platform
    r_p = np.einsum("nij,j->ni", rotation(poses.x[:, 2]), np.array(p.com))
    a_p = xi_dot[:, :2] + xi_dot[:, 2, None] * perp(r_p) - (xi[:, 2, None] ** 2) * r_p
    f_p = -p.mass * a_p + p.mass * g
    I_pO = p.inertia + p.mass * np.einsum("ni,ni->n", r_p, r_p)
    n_p = -(p.mass * cross2(r_p, xi_dot[:, :2]) + I_pO * xi_dot[:, 2]) + p.mass * cross2(r_p, g)
    total[:, :2] += f_p
    total[:, 2] += n_p
    if wrench is not None:
        total += np.asarray(wrench, dtype=float).reshape(-1, 3)
    b = -total
    cond = condition_number(J) if with_cond else np.full(J.shape[0], np.nan)
    return InverseDynamics(
        poses=poses,
        jac=jac,
        theta_dot=om1,
        theta_ddot=al1,
        omega2=om2,
        alpha2=al2,
        b=b,
        cond=cond,
    )


def min_norm_torques(J: np.ndarray, b: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Least-effort torques solving J^T tau = b (Eq. 17-19), batched.

    With ``weights`` = diag(W1), minimises tau^T W1 tau: tau = W1^-1 J (J^T W1^-1 J)^-1 b;
    with none, tau = (J^T)^+ b = J (J^T J)^-1 b. For n = 3 both give the unique J^-T b.

    Args:
        J: (N, n, 3); b: (N, 3); weights: (n,) positive.
    """
    J = np.asarray(J, dtype=float)
    b = np.asarray(b, dtype=float)
    if J.shape[1] == 3:
        return np.linalg.solve(np.swapaxes(J, 1, 2), b[..., None])[..., 0]
    Wi_J = J if weights is None else J / np.asarray(weights, dtype=float)[None, :, None]
    A = np.einsum("nij,nik->njk", J, Wi_J)
    y = np.linalg.solve(A, b[..., None])[..., 0]
    return np.einsum("nij,nj->ni", Wi_J, y)


def kinetic_energy(mech: Mechanism, dyn: InverseDynamics, xi: np.ndarray) -> np.ndarray:
    """Kinetic energy of the whole mechanism per sample, J (for power-balance checks)."""
    xi = np.asarray(xi, dtype=float).reshape(-1, 3)
    poses = dyn.poses
    e1 = np.stack((np.cos(poses.theta1), np.sin(poses.theta1)), -1)
    u = np.stack((np.cos(poses.theta2), np.sin(poses.theta2)), -1)
    om1, om2 = dyn.theta_dot, dyn.omega2
    T1 = 0.5 * (mech.I1 + mech.m1 * mech.c1**2) * om1**2
    v_B = (mech.l1 * om1)[..., None] * perp(e1)
    v_c2 = v_B + (mech.c2 * om2)[..., None] * perp(u)
    T2 = 0.5 * mech.m2 * np.einsum("nik,nik->ni", v_c2, v_c2) + 0.5 * mech.I2 * om2**2
    p = mech.platform
    r_p = np.einsum("nij,j->ni", rotation(poses.x[:, 2]), np.array(p.com))
    v_p = xi[:, :2] + xi[:, 2, None] * perp(r_p)
    Tp = 0.5 * p.mass * np.einsum("ni,ni->n", v_p, v_p) + 0.5 * p.inertia * xi[:, 2] ** 2
    return T1.sum(axis=1) + T2.sum(axis=1) + Tp
