"""Inverse dynamics along a trajectory with either formulation, behind one result type.

``screw`` is Gao & Zhang's screw-theory Jacobian with Newton-Euler / virtual-work b
(:func:`rrr_drake.dynamics.screw.inverse_dynamics`); ``drake`` is the independent MultibodyPlant
reference (:class:`rrr_drake.reference.drake_reference.DrakeReference`). Both give the min-norm
torques tau = (J^T)^+ b (Eq. 19; for n = 3 the unique J^-T b).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.errors import InputError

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
    motor-side torques are :func:`rrr_drake.dynamics.drives.motor_torques` of these).

    Args:
        mech: the mechanism.
        traj: the trajectory (its external wrench, if any, is applied).
        formulation: ``screw`` (the paper's) or ``drake`` (the reference).

    Raises:
        UnreachablePoseError: a chain cannot reach a pose of the trajectory.
        InputError: an unknown formulation.
    """
    if formulation == "screw":
        from rrr_drake.dynamics.screw import inverse_dynamics

        dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
        return _screw_profile(dyn, traj.t)
    if formulation == "drake":
        return _drake_profile(_drake_reference(mech), traj)
    raise InputError(f"unknown formulation {formulation!r} (expected one of {FORMULATIONS})")


def _screw_profile(dyn, t: np.ndarray) -> TorqueProfile:
    from rrr_drake.dynamics.screw import min_norm_torques

    tau = min_norm_torques(dyn.J, dyn.b)
    return TorqueProfile(
        "screw",
        t,
        dyn.poses.theta1,
        dyn.theta_dot,
        dyn.theta_ddot,
        dyn.J,
        dyn.b,
        tau,
        dyn.cond,
    )


def _drake_reference(mech: Mechanism):
    from rrr_drake.dynamics.drives import without_drives
    from rrr_drake.reference.drake_reference import DrakeReference

    return DrakeReference(without_drives(mech))


def _drake_profile(ref, traj: Trajectory) -> TorqueProfile:
    from rrr_drake.dynamics.drives import drake_actuated_accelerations

    res = ref.solve_trajectory(traj)
    return TorqueProfile(
        "drake",
        traj.t,
        res.theta1,
        res.theta_dot,
        drake_actuated_accelerations(ref, res),
        res.J,
        res.b,
        res.tau,
        res.cond,
    )


#: Samples per block of :func:`torque_profile_blocks`: the arrays of a block of the 8-chain
#: Drake reference stay within tens of MB, and the per-block overhead (one batched solve) is
#: small against the block's work.
BLOCK_SAMPLES = 20_000


def torque_profile_blocks(
    mech: Mechanism,
    traj: Trajectory,
    *,
    formulation: str = "screw",
    block_samples: int | None = None,
) -> Iterator[TorqueProfile]:
    """:func:`torque_profile` over consecutive blocks of ``traj``, one TorqueProfile per block:
    memory bounded by the block, not the trajectory's length.

    theta continues across the blocks as it does along one profile (each block shifted by whole
    turns onto the previous block's last sample, what unwrapping the whole would do), and an
    unreachable pose is named by its sample index in the whole trajectory.

    Args:
        block_samples: samples per block (default :data:`BLOCK_SAMPLES`).

    Raises:
        as :func:`torque_profile`; InputError: block_samples < 1.
    """
    from rrr_drake.dynamics.kinematics import inverse_kinematics
    from rrr_drake.dynamics.screw import inverse_dynamics

    if formulation not in FORMULATIONS:
        raise InputError(f"unknown formulation {formulation!r} (expected one of {FORMULATIONS})")
    block_samples = BLOCK_SAMPLES if block_samples is None else block_samples
    if block_samples < 1:
        raise InputError(f"block_samples must be >= 1, got {block_samples}")
    ref = _drake_reference(mech) if formulation == "drake" else None
    last = None
    for start in range(0, traj.n_samples, block_samples):
        part = traj.window(start, start + block_samples)
        if ref is None:
            dyn = inverse_dynamics(
                mech, part.x, part.xi, part.xi_dot, part.wrench, t=traj.t, offset=start
            )
            prof = _screw_profile(dyn, part.t)
        else:
            # the closed-form IK first, so that an unreachable pose is named in the whole
            inverse_kinematics(mech, part.x, t=traj.t, offset=start, continuous=False)
            prof = _drake_profile(ref, part)
        if last is not None:
            turns = np.round((last - prof.theta[0]) / (2.0 * np.pi))
            if np.any(turns):
                prof = dataclasses.replace(prof, theta=prof.theta + 2.0 * np.pi * turns)
        last = prof.theta[-1]
        yield prof
