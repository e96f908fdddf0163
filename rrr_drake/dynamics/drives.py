"""Drive trains of a whole mechanism: gear ratios, reflected inertia, motor torques, limits.

One chain's :class:`~rrr_drake.description.drive.Drive` and the conventions (output side,
motor side, ``tau_motor``) are in :mod:`rrr_drake.description.drive`; a chain without a
drive is a direct drive (N = 1, no rotor, no play, no friction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rrr_drake.description.drive import DEFAULT_STICTION_VELOCITY

if TYPE_CHECKING:  # pragma: no cover
    from rrr_drake.description.mechanism import Mechanism


# --------------------------------------------------------------------------- per-chain arrays


def has_drives(mech: Mechanism) -> bool:
    """Whether any chain carries a drive."""
    return any(c.drive is not None for c in mech.chains)


#: A chain without a drive: N = 1, no rotor, no play, no friction (the mesh is rigid).
_DIRECT = {
    "gear_ratio": 1.0,
    "rotor_inertia": 0.0,
    "backlash": 0.0,
    "mesh_damping": 0.0,
    "coulomb": 0.0,
    "viscous": 0.0,
    "reflected_inertia": 0.0,
    "motor_speed_limit": math.inf,
    "stiction_velocity": DEFAULT_STICTION_VELOCITY,
}


def _column(mech: Mechanism, attr: str) -> np.ndarray:
    """Per-chain drive attribute (n,), the direct-drive value where a chain has no drive."""
    values = [_DIRECT[attr] if c.drive is None else getattr(c.drive, attr) for c in mech.chains]
    return np.array([_DIRECT[attr] if v is None else v for v in values], dtype=float)


def gear_ratios(mech: Mechanism) -> np.ndarray:
    """N per chain, (n,)."""
    return _column(mech, "gear_ratio")


def reflected_inertias(mech: Mechanism) -> np.ndarray:
    """N^2 I_r per chain, (n,), kg m^2 (0 for a direct drive)."""
    return _column(mech, "reflected_inertia")


def motor_speed_limits(mech: Mechanism) -> np.ndarray:
    """Per-motor shaft speed limit N |thetadot|, rad/s, inf where none is given, (n,)."""
    return _column(mech, "motor_speed_limit")


def motor_torque_limits(mech: Mechanism) -> np.ndarray:
    """Per-motor shaft torque limit, N m, inf where none is given, (n,)."""
    return np.array(
        [math.inf if c.motor_torque_limit is None else c.motor_torque_limit for c in mech.chains]
    )


# --------------------------------------------------------------------------- inverse dynamics


def friction_at_motor(omega_m, coulomb, viscous, stiction_velocity) -> np.ndarray:
    """The friction torque the motor must overcome, c tanh(omega_m / omega_s) + d omega_m, N m.

    The one friction law of a drive (the plant's rotor feels its negative).

    Args:
        omega_m: motor-shaft speed, rad/s; coulomb c (N m), viscous d (N m s/rad) and
            stiction_velocity omega_s (rad/s): scalars or arrays that broadcast with it.
    """
    omega_m = np.asarray(omega_m, dtype=float)
    return coulomb * np.tanh(omega_m / stiction_velocity) + viscous * omega_m


def motor_torques(
    mech: Mechanism, tau: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray
) -> np.ndarray:
    """Motor-shaft torques tau_i / N + I_r N thetaddot_i + friction at N thetadot_i.

    Args:
        tau: output-side torques, (N, n), N m.
        theta_dot, theta_ddot: actuated joint rates (rad/s) and accelerations (rad/s^2), (N, n)
            (the rates drive the friction, :func:`friction_at_motor` at N thetadot_i).

    Returns:
        (N, n) N m.
    """
    N, I_r = _column(mech, "gear_ratio"), _column(mech, "rotor_inertia")
    c, visc = _column(mech, "coulomb"), _column(mech, "viscous")
    w_s = _column(mech, "stiction_velocity")
    theta_dot = np.asarray(theta_dot, dtype=float)
    return (
        np.asarray(tau, dtype=float) / N
        + (I_r * N) * np.asarray(theta_ddot, dtype=float)
        + friction_at_motor(N * theta_dot, c, visc, w_s)
    )


def joint_torques(mech: Mechanism, tau: np.ndarray, theta_ddot: np.ndarray) -> np.ndarray:
    """Output-equivalent torques of frictionless drives, tau_i + N^2 I_r thetaddot_i, (N, n).

    This is what Drake's joint actuator with rotor inertia and gear ratio takes as its input.
    """
    return np.asarray(tau, dtype=float) + reflected_inertias(mech) * np.asarray(theta_ddot)


def rotor_wrench(mech: Mechanism, J: np.ndarray, theta_ddot: np.ndarray) -> np.ndarray:
    """J^T (N^2 I_r thetaddot): the platform wrench at O' that the rotors' inertia adds, (N, 3).

    With it, J^T (tau + N^2 I_r thetaddot) = b + rotor_wrench for any tau with J^T tau = b.
    """
    return np.einsum("kij,ki->kj", np.asarray(J), reflected_inertias(mech) * theta_ddot)


@dataclass(frozen=True)
class MotorTorqueViolations:
    """Where the motor-shaft torque exceeds ``motor_torque_limit``.

    Attributes:
        tau_motor: the motor torques, (N, n), N m.
        limit: per-motor limit, (n,), N m (inf where none).
        mask: (N, n), True where |tau_motor| > limit.
    """

    tau_motor: np.ndarray
    limit: np.ndarray
    mask: np.ndarray

    @property
    def any(self) -> bool:
        return bool(self.mask.any())

    def first(self, t: np.ndarray | None = None) -> str | None:
        """One line naming the first violation (sample, motor, value, limit), or None."""
        if not self.any:
            return None
        k, i = (int(a[0]) for a in np.nonzero(self.mask))
        when = f"sample {k}" if t is None else f"sample {k} (t = {t[k]:.6g} s)"
        return (
            f"motor {i + 1}: |tau_motor| = {abs(self.tau_motor[k, i]):.4g} N m exceeds "
            f"motor_torque_limit {self.limit[i]:.4g} N m at {when}"
        )


def motor_torque_violations(
    mech: Mechanism, tau: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray
) -> MotorTorqueViolations:
    """Check the motor torques of output-side ``tau`` against ``motor_torque_limit``.

    Args:
        tau, theta_dot, theta_ddot: as in :func:`motor_torques`, (N, n).
    """
    tau_m = motor_torques(mech, tau, theta_dot, theta_ddot)
    limit = motor_torque_limits(mech)
    return MotorTorqueViolations(tau_motor=tau_m, limit=limit, mask=np.abs(tau_m) > limit)


def output_torque_bounds(
    mech: Mechanism, theta_dot: np.ndarray, theta_ddot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Output-side bounds (lo, hi), (N, n) N m, equivalent to |tau_motor| <= motor_torque_limit.

    tau_motor is affine in tau_i with slope 1/N > 0, so the motor limit L is the box
    N (-L - r) <= tau_i <= N (L - r), r = the rotor and friction terms (inf where no limit).
    """
    N = gear_ratios(mech)
    r = motor_torques(mech, np.zeros_like(theta_dot, dtype=float), theta_dot, theta_ddot)
    L = motor_torque_limits(mech)
    return N * (-L - r), N * (L - r)


def drake_actuated_accelerations(ref, result) -> np.ndarray:
    """Actuated joint accelerations (N, n) from a Drake reference solve (its own vdot).

    Args:
        ref: a :class:`~rrr_drake.reference.drake_reference.DrakeReference`.
        result: its :class:`~rrr_drake.reference.drake_reference.DrakeIDResult`.
    """
    idx = [
        ref.plant.GetJointByName(ref.names.joint(i, 1), ref.model).velocity_start()
        for i in range(1, ref.mech.n + 1)
    ]
    return result.vdot[:, idx]


def without_drives(mech: Mechanism) -> Mechanism:
    """``mech`` with every chain a direct drive (the links and platform alone)."""
    from dataclasses import replace

    return replace(mech, chains=tuple(replace(c, drive=None) for c in mech.chains))
