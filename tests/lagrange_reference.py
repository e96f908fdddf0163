"""An independent reference for tests: generalized mass matrix and gravity from the closed-form
inverse kinematics by finite differences, with no screw theory and no Drake.

Body coordinates per link and platform: centre-of-mass position (2) and absolute angle (1),
all from ``inverse_kinematics`` positions only. Body Jacobians d(p_c, angle)/dx by a 5-point
central stencil; M(x) = sum J_b^T diag(m, m, I_c) J_b.
"""

from __future__ import annotations

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.dynamics.kinematics import inverse_kinematics, rotation

#: Step of the 5-point stencil in pose space (m and rad). The truncation error scales as h^4
#: (measured: halving h from 1e-3 cut the b error 16-fold, to ~2e-9 relative on awkward random
#: mechanisms); round-off ~ eps |f| / h ~ 1e-13. 2.5e-4 puts both near 1e-11.
JACOBIAN_STEP = 2.5e-4


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


def body_coordinates(mech: Mechanism, x: np.ndarray) -> np.ndarray:
    """(N, nb, 3): (p_c x, p_c y, angle) of every link (i1 then i2) and of the platform."""
    P = inverse_kinematics(mech, x, continuous=False)
    e1 = np.stack((np.cos(P.theta1), np.sin(P.theta1)), -1)
    u = np.stack((np.cos(P.theta2), np.sin(P.theta2)), -1)
    pc1 = mech.base + mech.c1[:, None] * e1
    pc2 = P.p_WB + mech.c2[:, None] * u
    pp = P.x[:, :2] + np.einsum("nij,j->ni", rotation(P.x[:, 2]), np.array(mech.platform.com))
    links = np.concatenate(
        (
            np.concatenate((pc1, P.theta1[..., None]), -1),
            np.concatenate((pc2, P.theta2[..., None]), -1),
        ),
        axis=1,
    )
    plat = np.concatenate((pp, P.x[:, 2:3]), -1)[:, None, :]
    return np.concatenate((links, plat), axis=1)


def body_masses(mech: Mechanism) -> tuple[np.ndarray, np.ndarray]:
    m = np.concatenate((mech.m1, mech.m2, [mech.platform.mass]))
    inertia = np.concatenate((mech.I1, mech.I2, [mech.platform.inertia]))
    return m, inertia


def body_jacobians(mech: Mechanism, x: np.ndarray, h: float = JACOBIAN_STEP) -> np.ndarray:
    """(N, nb, 3, 3): d(body coordinates)/dx by the 5-point stencil (angles unwrapped locally)."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    q0 = body_coordinates(mech, x)
    cols = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        qs = {s: body_coordinates(mech, x + s * d) for s in (-2, -1, 1, 2)}
        for s in qs:  # angles relative to the centre, so a branch cut does not matter
            qs[s][..., 2] = q0[..., 2] + _wrap(qs[s][..., 2] - q0[..., 2])
        cols.append((qs[-2] - 8 * qs[-1] + 8 * qs[1] - qs[2]) / (12 * h))
    return np.stack(cols, axis=-1)


def mass_matrix(mech: Mechanism, x: np.ndarray) -> np.ndarray:
    """Generalized mass matrix in platform coordinates, (N, 3, 3)."""
    Jb = body_jacobians(mech, x)
    m, inertia = body_masses(mech)
    w = np.stack((m, m, inertia), -1)  # (nb, 3)
    return np.einsum("nbki,bk,nbkj->nij", Jb, w, Jb)


def gravity_force(mech: Mechanism, x: np.ndarray) -> np.ndarray:
    """Generalized gravity force sum m J_c^T g, (N, 3)."""
    Jb = body_jacobians(mech, x)
    m, _ = body_masses(mech)
    g = mech.gravity_vector
    return np.einsum("nbki,b,k->ni", Jb[:, :, :2, :], m, g)


def power_balance_b_dot_xi(
    mech: Mechanism,
    x0: np.ndarray,
    xi: np.ndarray,
    xi_dot: np.ndarray,
    wrench: np.ndarray,
    delta: float = 1.0e-3,
) -> np.ndarray:
    """b . xi from the power balance on the path x(t) = x0 + xi t + xi_dot t^2 / 2 at t = 0.

    b . xi = dT/dt - P_gravity - P_external with T = xi(t)^T M(x(t)) xi(t) / 2 and dT/dt by a
    5-point stencil of step ``delta`` (truncation ~ delta^4, well below the test tolerance).
    """

    def T(t):
        xt = x0 + xi * t + 0.5 * xi_dot * t**2
        vt = xi + xi_dot * t
        return 0.5 * np.einsum("ni,nij,nj->n", vt, mass_matrix(mech, xt), vt)

    dT = (T(-2 * delta) - 8 * T(-delta) + 8 * T(delta) - T(2 * delta)) / (12 * delta)
    P_g = np.einsum("ni,ni->n", gravity_force(mech, x0), xi)
    P_ext = np.einsum("ni,ni->n", wrench, xi)
    return dT - P_g - P_ext


def lagrange_b(mech, x, xi, xi_dot, wrench, delta: float = 1.0e-4) -> np.ndarray:
    """The full 3-vector b = M xi_dot + c(x, xi) - g(x) - F_ext from Lagrange's equations.

    The velocity terms come from the time derivative of the momentum M(x) xi along
    x(t) = x + xi t (5-point stencil) minus dT/dx (5-point stencil per coordinate).
    """
    x = np.atleast_2d(x)
    M0 = mass_matrix(mech, x)

    def p(t):  # momentum along x + xi t with constant xi
        return np.einsum("nij,nj->ni", mass_matrix(mech, x + xi * t), xi)

    dMxi = (p(-2 * delta) - 8 * p(-delta) + 8 * p(delta) - p(2 * delta)) / (12 * delta)
    dTdx = np.zeros_like(x)
    for k in range(3):
        d = np.zeros(3)
        d[k] = delta

        def T(s, d=d):
            return 0.5 * np.einsum("ni,nij,nj->n", xi, mass_matrix(mech, x + s * d), xi)

        dTdx[:, k] = (T(-2) - 8 * T(-1) + 8 * T(1) - T(2)) / (12 * delta)
    return np.einsum("nij,nj->ni", M0, xi_dot) + dMxi - dTdx - gravity_force(mech, x) - wrench
