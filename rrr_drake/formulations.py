"""Inverse dynamics along a trajectory with either formulation, behind one result type.

``screw`` is Gao & Zhang's screw-theory Jacobian with Newton-Euler / virtual-work b
(:func:`rrr_drake.screw.inverse_dynamics`); ``drake`` is the independent MultibodyPlant reference
(:class:`rrr_drake.drake_reference.DrakeReference`). Both give the min-norm torques
tau = (J^T)^+ b (Eq. 19; for n = 3 the unique J^-T b).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rrr_drake.errors import InputError
from rrr_drake.mechanism import Mechanism
from rrr_drake.trajectory import Trajectory

FORMULATIONS = ("screw", "drake")


@dataclass(frozen=True)
class TorqueProfile:
    """Inverse dynamics of N samples of an n-chain mechanism.

    Attributes:
        formulation: ``screw`` or ``drake``.
        t: sample times (N,), s.
        theta: actuated angles theta_i1, continuous along the samples, (N, n), rad.
        theta_dot: actuated rates, (N, n), rad/s.
        theta_ddot: actuated accelerations, (N, n), rad/s^2.
        J: Jacobian, theta_dot = J xi_p, (N, n, 3).
        b: wrench at O' (world frame) the motors must supply, (N, 3): N, N, N m.
        tau: min-norm motor torques, J^T tau = b, (N, n), N m.
        cond: cond(J) per sample, (N,).
    """

    formulation: str
    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    J: np.ndarray
    b: np.ndarray
    tau: np.ndarray
    cond: np.ndarray

    @property
    def peak_torque(self) -> np.ndarray:
        """Peak |tau_i| per motor over the samples, (n,), N m."""
        return np.abs(self.tau).max(axis=0)


def torque_profile(
    mech: Mechanism, traj: Trajectory, *, formulation: str = "screw"
) -> TorqueProfile:
    """Inverse dynamics and min-norm torques along ``traj``.

    b and tau are output-side: the links' and the platform's, without the drives' rotors (their
    motor-side torques are :func:`rrr_drake.drive.motor_torques` of these).

    Args:
        mech: the mechanism.
        traj: the trajectory (its external wrench, if any, is applied).
        formulation: ``screw`` (the paper's) or ``drake`` (the reference).

    Raises:
        UnreachablePoseError: a chain cannot reach a pose of the trajectory.
        InputError: an unknown formulation.
    """
    if formulation == "screw":
        from rrr_drake.screw import inverse_dynamics, min_norm_torques

        dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
        tau = min_norm_torques(dyn.J, dyn.b)
        return TorqueProfile(
            formulation,
            traj.t,
            dyn.poses.theta1,
            dyn.theta_dot,
            dyn.theta_ddot,
            dyn.J,
            dyn.b,
            tau,
            dyn.cond,
        )
    if formulation == "drake":
        from rrr_drake.drake_reference import DrakeReference
        from rrr_drake.drive import drake_actuated_accelerations, without_drives

        ref = DrakeReference(without_drives(mech))
        res = ref.solve_trajectory(traj)
        return TorqueProfile(
            formulation,
            traj.t,
            res.theta1,
            res.theta_dot,
            drake_actuated_accelerations(ref, res),
            res.J,
            res.b,
            res.tau,
            res.cond,
        )
    raise InputError(f"unknown formulation {formulation!r} (expected one of {FORMULATIONS})")
