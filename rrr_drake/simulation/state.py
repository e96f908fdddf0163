"""Drake's state of the mechanism: where the coordinates sit, the Jacobian there, the start.

Drake's generalized positions are the planar joint's (x, y, phi) of the platform, theta_i1 at
joint i1 and the relative angle theta_i2 - theta_i1 at joint i2; velocities likewise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rrr_drake.allocation import null_basis, null_direction
from rrr_drake.allocation.problem import RANK_TOL
from rrr_drake.description.mechanism import Mechanism
from rrr_drake.dynamics.kinematics import ChainPoses
from rrr_drake.dynamics.screw import inverse_dynamics
from rrr_drake.errors import SimulationError, UnreachablePoseError
from rrr_drake.text import format_pose


@dataclass(frozen=True)
class StateMap:
    """Where the model's coordinates sit in the plant's q and v (found by joint name)."""

    nq: int
    nv: int
    planar_q: int
    planar_v: int
    q1: np.ndarray  # joint{i}1 positions (theta_i1), (n,)
    q2: np.ndarray  # joint{i}2 positions (theta_i2 - theta_i1), (n,)
    v1: np.ndarray
    v2: np.ndarray

    @staticmethod
    def of(plant, n: int) -> StateMap:
        from rrr_drake.reference.drake_model import ModelNames

        names = ModelNames(n)
        pj = plant.GetJointByName(names.planar_joint)
        j1 = [plant.GetJointByName(names.joint(i, 1)) for i in range(1, n + 1)]
        j2 = [plant.GetJointByName(names.joint(i, 2)) for i in range(1, n + 1)]
        return StateMap(
            nq=plant.num_positions(),
            nv=plant.num_velocities(),
            planar_q=pj.position_start(),
            planar_v=pj.velocity_start(),
            q1=np.array([j.position_start() for j in j1]),
            q2=np.array([j.position_start() for j in j2]),
            v1=np.array([j.velocity_start() for j in j1]),
            v2=np.array([j.velocity_start() for j in j2]),
        )

    def pose(self, q: np.ndarray) -> np.ndarray:
        """Platform pose (x, y, phi) from the positions."""
        return q[self.planar_q : self.planar_q + 3]

    def twist(self, v: np.ndarray) -> np.ndarray:
        """Platform twist (v_x, v_y, omega) from the velocities."""
        return v[self.planar_v : self.planar_v + 3]

    def assembled_state(self, mech: Mechanism, x: np.ndarray, xi: np.ndarray):
        """(q, v) of the mechanism assembled at pose ``x`` with platform twist ``xi``.

        Closed-form IK in the working mode, and loop-consistent joint rates from the screw
        model (theta_dot = J xi, omega_i2 from the loop), so every ball constraint starts
        closed and at rest relative to its platform point.

        Raises:
            SimulationError: a chain cannot reach ``x``.
        """
        x = np.asarray(x, dtype=float).reshape(1, 3)
        xi = np.asarray(xi, dtype=float).reshape(1, 3)
        try:
            dyn = inverse_dynamics(mech, x, xi, np.zeros((1, 3)), continuous=False)
        except UnreachablePoseError as exc:
            raise SimulationError(f"start pose {format_pose(x[0])}: {exc}") from None
        th1, th2 = dyn.poses.theta1[0], dyn.poses.theta2[0]
        q = np.zeros(self.nq)
        v = np.zeros(self.nv)
        q[self.planar_q : self.planar_q + 3] = x[0]
        q[self.q1] = th1
        q[self.q2] = np.angle(np.exp(1j * (th2 - th1)))
        v[self.planar_v : self.planar_v + 3] = xi[0]
        v[self.v1] = dyn.theta_dot[0]
        v[self.v2] = dyn.omega2[0] - dyn.theta_dot[0]
        return q, v


class ActualKinematics:
    """The screw Jacobian at the simulated configuration (Drake's state), memoised per state.

    Row i of J is the actuation wrench of chain i along link i2 as Drake has it (the line
    through B_i and the tip of link i2, at Drake's joint angles), over J_theta_i, from
    :func:`rrr_drake.dynamics.kinematics.screw_jacobian`; for 4 chains B is
    :func:`rrr_drake.allocation.null_direction` of that J (det [J B] > 0), for more the null
    basis (n, n - 3) of :func:`rrr_drake.allocation.null_basis` against ``reference``.
    """

    def __init__(
        self, mech: Mechanism, smap: StateMap, reference: tuple[int, int, int] = (0, 1, 2)
    ) -> None:
        self.mech = mech
        self.smap = smap
        self.reference = tuple(reference)
        self._l1, self._l2 = mech.l1[:, None], mech.l2[:, None]
        self._chains = [
            (float(o[0]), float(o[1]), float(a), float(b))
            for o, a, b in zip(mech.base, mech.l1, mech.l2, strict=True)
        ]
        self._key: bytes | None = None
        self._val = None

    def poses(self, q: np.ndarray) -> ChainPoses:
        """The chain poses Drake simulates at positions ``q`` (one sample); ``p_WC`` is the
        tip of link i2 (on C_i up to the loop gap) and ``s_W`` that tip less O'."""
        s, mech = self.smap, self.mech
        x = s.pose(q)
        th1 = q[s.q1]
        th2 = th1 + q[s.q2]
        p_WB = mech.base + self._l1 * np.column_stack((np.cos(th1), np.sin(th1)))
        p_tip = p_WB + self._l2 * np.column_stack((np.cos(th2), np.sin(th2)))
        return ChainPoses(
            x=x[None, :],
            theta1=th1[None, :],
            theta2=th2[None, :],
            p_WB=p_WB[None],
            p_WC=p_tip[None],
            s_W=(p_tip - x[:2])[None],
        )

    def __call__(self, q: np.ndarray):
        """(J (n, 3), J_theta (n,), B (n,) or None) at positions ``q``.

        The operations of :func:`rrr_drake.dynamics.kinematics.screw_jacobian` on :meth:`poses` and
        of :func:`rrr_drake.allocation.null_direction`, in scalar arithmetic for the one sample
        (equal to rounding; the per-step path of the controllers and the monitor).
        """
        key = q.tobytes()
        if key == self._key:
            return self._val
        s = self.smap
        X, Y = float(q[s.planar_q]), float(q[s.planar_q + 1])
        th1, dth = q[s.q1].tolist(), q[s.q2].tolist()
        J = np.empty((self.mech.n, 3))
        J_theta = np.empty(self.mech.n)
        for i, (ox, oy, l1, l2) in enumerate(self._chains):
            t1, t2 = th1[i], th1[i] + dth[i]
            bx, by = ox + l1 * math.cos(t1), oy + l1 * math.sin(t1)
            cx, cy = bx + l2 * math.cos(t2), by + l2 * math.sin(t2)
            ux, uy = (cx - bx) / l2, (cy - by) / l2
            m = (cx - X) * uy - (cy - Y) * ux  # zeta_ia = (u, (C_i - O') x u)
            jt = ux * (oy - Y) + uy * (X - ox) + m  # zeta_ia o xi_i1
            J[i] = (ux / jt, uy / jt, m / jt)
            J_theta[i] = jt
        B = None
        if self.mech.n == 4:
            B = self._null_direction(J)
        elif self.mech.n > 4:
            B = null_basis(J[None], self.reference)[0]
        self._key, self._val = key, (J, J_theta, B)
        return self._val

    @staticmethod
    def _null_direction(J: np.ndarray) -> np.ndarray:
        """:func:`rrr_drake.allocation.null_direction` of one 4x3 J (cofactors in closed form;
        a rank-deficient J is handed to it, which raises)."""
        r = J.tolist()
        C = []
        for i, sign in enumerate((-1.0, 1.0, -1.0, 1.0)):
            (a, b, c), (d, e, f), (g, h, k) = (r[j] for j in range(4) if j != i)
            C.append(sign * (a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g)))
        norm = math.sqrt(C[0] * C[0] + C[1] * C[1] + C[2] * C[2] + C[3] * C[3])
        scale = max(abs(v) for row in r for v in row) ** 3
        if not norm > RANK_TOL * scale:
            return null_direction(J[None])[0]
        return np.array(C) / norm
