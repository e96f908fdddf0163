"""What is measured at every step, from Drake's context (physics only: no logging, no stopping).

* the loop-closure gap |p(tip of link i2) - p(C_i)| from Drake's frame poses;
* cond(J) and the sign of J_theta (the working mode) at Drake's joint angles;
* the preload present mu = B(x)^T u: the commanded torques projected on the null direction
  of J^T at the simulated pose;
* the motor torques rebuilt from Drake's joint reactions (link i1's equation of motion about
  O_i, with the reaction of joint i2 and the acceleration of joint i1 that the SAP step
  solved), for the joint-reaction consistency check;
* the kinetic and potential energy of the plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.errors import SimulationError
from rrr_drake.simulation.state import ActualKinematics


def _coords(B: np.ndarray, u: np.ndarray):
    """The preload of torques u: B^T u (a float) for a null direction B (n,), the
    coordinates N^+ u (n - 3,) for a null basis N (n, n - 3)."""
    if B.ndim == 1:
        return float(B @ u)
    return np.linalg.lstsq(B, u, rcond=None)[0]


@dataclass(frozen=True)
class StepMeasurement:
    """One step's measurements.

    Attributes:
        q: Drake's generalized positions, (nq,).
        x: platform pose, (3,).
        gap: largest loop gap, m.
        cond: cond(J) at the simulated pose (inf if singular).
        mode: sign of J_theta per chain (the working mode), (n,) bool.
        mu: B(x)^T u, N m (0 for n = 3); for n > 4 the coordinates N(x)^+ u in the null
            basis, (n - 3,).
        tau_reaction: motor torques rebuilt from Drake's joint reactions, (n,), or None.
        mu_reaction: B(x)^T tau_reaction, N m (NaN without the reactions or for n = 3).
        passive: largest |moment about z| at a passive joint in Drake's reactions, N m, or NaN.
        kinetic, potential: the plant's energies, J.
    """

    q: np.ndarray
    x: np.ndarray
    gap: float
    cond: float
    mode: np.ndarray
    mu: float | np.ndarray
    tau_reaction: np.ndarray | None
    mu_reaction: float | np.ndarray
    passive: float
    kinetic: float
    potential: float


class StepMeasurements:
    """Evaluate :class:`StepMeasurement` from the plant's context and the applied torques."""

    def __init__(self, plant, mech: Mechanism, kinematics: ActualKinematics, *, reactions: bool):
        from rrr_drake.reference.drake_model import ModelNames

        names = ModelNames(mech.n)
        self.plant, self.mech, self.kinematics = plant, mech, kinematics
        self.reactions = reactions
        self._reaction_port = plant.get_reaction_forces_output_port()
        self._vdot_port = plant.get_generalized_acceleration_output_port()
        self._world = plant.world_frame()
        self._tip_frames = [
            plant.GetBodyByName(names.link(i, 2)).body_frame() for i in range(1, mech.n + 1)
        ]
        self._tip_points = [np.array([mech.l2[i], 0.0, 0.0]) for i in range(mech.n)]
        self._platform_frame = plant.GetBodyByName(names.platform).body_frame()
        self._C_P = np.concatenate((mech.attach, np.zeros((mech.n, 1))), axis=1).T.copy()
        joints2 = [plant.GetJointByName(names.joint(i, 2)) for i in range(1, mech.n + 1)]
        for j in joints2:  # the reaction is expressed in the joint's child frame: link i2's
            X = j.frame_on_child().GetFixedPoseInBodyFrame()
            if not np.allclose(X.GetAsMatrix4(), np.eye(4)):
                raise SimulationError(f"{j.name()}: child frame is not link i2's body frame")
        self._j2 = [int(j.index()) for j in joints2]
        self._I_O1 = mech.I1_proximal
        grav = mech.m1 * mech.c1 * np.array(mech.gravity)[:, None]  # m1 c1 g, (2, n)
        self._chain_consts = [
            (j, float(I), float(l1), float(gx), float(gy))
            for j, I, l1, gx, gy in zip(self._j2, mech.I1_proximal, mech.l1, *grav, strict=True)
        ]

    def loop_gap(self, pc) -> float:
        """Largest |p(tip of link i2) - p(C_i)| over the chains, from Drake's frame poses, m."""
        p_WC = self.plant.CalcPointsPositions(pc, self._platform_frame, self._C_P, self._world)
        gap = 0.0
        for i, frame in enumerate(self._tip_frames):
            d = self.plant.CalcPointsPositions(pc, frame, self._tip_points[i], self._world)[:, 0]
            gap = max(gap, math.dist(d, p_WC[:, i]))
        return gap

    def reaction_torques(self, pc, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Motor torques rebuilt from Drake's joint reactions, and the largest passive moment.

        Link i1 turns about the fixed O_i; at B_i it feels minus the reaction F on link i2 at
        joint i2, which carries the loop's constraint force; so
        tau_i = I_O1 alpha_i1 + l1 e_i1 x F - m1 c1 e_i1 x g, with alpha from Drake's
        acceleration port. A frictionless revolute transmits no moment about z, so the
        largest such moment at joint i2 is zero up to the solve.
        """
        s = self.kinematics.smap
        F = self._reaction_port.Eval(pc)
        alpha = self._vdot_port.Eval(pc)[s.v1].tolist()
        th1, dth = q[s.q1].tolist(), q[s.q2].tolist()
        tau = np.empty(len(self._j2))
        moments = []
        for i, (j, I_O1, l1, gx, gy) in enumerate(self._chain_consts):
            r = F[j]
            f0, f1, _ = r.translational().tolist()  # in link i2's frame
            moments.append(abs(float(r.rotational()[2])))
            c2, s2 = math.cos(th1[i] + dth[i]), math.sin(th1[i] + dth[i])
            fx = c2 * f0 - s2 * f1
            fy = s2 * f0 + c2 * f1
            c1, s1 = math.cos(th1[i]), math.sin(th1[i])
            tau[i] = I_O1 * alpha[i] + l1 * (c1 * fy - s1 * fx) - (c1 * gy - s1 * gx)
        return tau, max(moments)

    def __call__(self, pc, u: np.ndarray) -> StepMeasurement:
        plant = self.plant
        q = plant.GetPositions(pc)
        J, J_theta, B = self.kinematics(q)
        # cond(J) = sqrt(lambda_max / lambda_min) of J^T J (3x3, symmetric): the squared
        # ratio stays far inside double precision up to the stop limits (1e4 -> 1e8).
        lam = np.linalg.eigvalsh(J.T @ J) if np.all(np.isfinite(J)) else None
        cond = math.sqrt(lam[-1] / lam[0]) if lam is not None and lam[0] > 0 else math.inf
        tau_r, passive = (None, math.nan)
        if self.reactions:
            tau_r, passive = self.reaction_torques(pc, q)
        return StepMeasurement(
            q=q,
            x=self.kinematics.smap.pose(q).copy(),
            gap=self.loop_gap(pc),
            cond=cond,
            mode=J_theta > 0,
            mu=_coords(B, u) if B is not None else 0.0,
            tau_reaction=tau_r,
            mu_reaction=_coords(B, tau_r) if B is not None and tau_r is not None else math.nan,
            passive=passive,
            kinetic=plant.CalcKineticEnergy(pc),
            potential=plant.CalcPotentialEnergy(pc),
        )
